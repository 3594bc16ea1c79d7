//! `pwc batch`: the jobs of a shard of a manifest, or the merge of the shards' results.

use super::*;

/// `pwc batch`: the jobs of this shard ([`pwc::batch`]) or the merge of shards' results; the
/// lines go to DIR/results.jsonl (a shard's to DIR/shard-INDEX-of-COUNT/), to `--jsonl FILE`,
/// or (a merge without either) to stdout. Exit 0 when every job has its line, failed or not.
pub(super) fn run_batch(
    files: &mut OutputBatch,
    manifest: Option<&Path>,
    merge: &[PathBuf],
    out: Option<&Path>,
    (shard, shard_count): (Option<&str>, Option<usize>),
    jsonl: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    use pwc::batch::{Manifest, Shard};
    if out.is_none() && jsonl.is_none() && manifest.is_some() {
        return Err(Error::input(
            "--out",
            "give --out DIR (and/or --jsonl FILE) for the results",
        )
        .into());
    }
    let (lines, what, folder) = match manifest {
        None => {
            let mut found = vec![];
            for d in merge {
                found.extend(pwc::batch::results_files(d)?);
            }
            // The shards' files are inputs: no output may replace one.
            for f in &found {
                files.protect(f);
            }
            if let Some(j) = jsonl.filter(|j| !to_stdout(Some(j))) {
                files.check_target(j)?;
            }
            let lines = pwc::batch::merge(&found)?;
            let what = format!("merged {} results from {} files", lines.len(), found.len());
            (lines, what, None)
        }
        Some(m) => {
            let manifest = Manifest::load(m)?;
            let total = manifest.jobs.len();
            let shard = Shard::resolve(shard, shard_count, &|k| std::env::var(k).ok())?;
            let jobs = match shard {
                Some(s) => s.select(&manifest.jobs),
                None => manifest.jobs.iter().collect(),
            };
            let lines = pwc::batch::run_jobs(&jobs, total);
            let failed = lines.iter().filter(|l| l.get("error").is_some()).count();
            let what = format!(
                "{}{} jobs of {total}, {failed} failed",
                shard
                    .map(|s| format!("shard {}/{}: ", s.index, s.count))
                    .unwrap_or_default(),
                lines.len()
            );
            (lines, what, shard.map(|s| s.folder()))
        }
    };
    let text = pwc::batch::to_jsonl(&lines);
    let stdout = to_stdout(jsonl) || (jsonl.is_none() && out.is_none());
    let mut written = vec![];
    if let Some(dir) = out {
        let dir = match &folder {
            Some(f) => dir.join(f),
            None => dir.to_path_buf(),
        };
        files.ensure_dir(&dir)?;
        let file = dir.join("results.jsonl");
        files.write(&file, text.as_bytes())?;
        written.push(file.display().to_string());
    }
    match jsonl {
        Some(j) if !to_stdout(Some(j)) => {
            files.write(j, text.as_bytes())?;
            written.push(j.display().to_string());
        }
        _ => {}
    }
    if stdout {
        // After the files are in place, as the summary that names them: a stdout of lines
        // whose files then failed to appear would be read as a finished batch.
        say_after_commit(false, text.clone());
    }
    if !quiet {
        let summary = format!(
            "batch: {what}{}\n",
            if written.is_empty() {
                String::new()
            } else {
                format!(", in {}", written.join(", "))
            }
        );
        // It names the files written: said once they are ([`say_after_commit`]).
        say_after_commit(stdout, summary);
    }
    Ok(())
}
