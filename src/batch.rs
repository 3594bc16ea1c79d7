//! Batch runs (`pwc batch`, the Python package's `pwc.batch` and `pwc.load_manifest`): a manifest
//! lists jobs, each one solve of a problem file (eqs. (1)-(3) per job, as `pwc solve`); a shard of
//! a job array runs every COUNT-th job; each job's result is one JSON line; shards' lines merge
//! back in job order.
//!
//! ```toml
//! problems = ["a.toml", "b.toml"]        # jobs 0, 1 (paths relative to the manifest's folder)
//! [grid]                                 # then one job per combination (the keys in
//!                                        # alphabetical order, the last varying fastest):
//! problem = "float.toml"
//! start = [[10.6, 68.7], [10.7, 68.8]]   # any [problem] key, as a list of values
//! switchings = [4, 8]
//! ```
//!
//! A line is `{"job", "jobs", "problem", "params", "report"}` or, for a job that failed,
//! `{"job", "jobs", "problem", "params", "error", "exit_code"}` (2 bad input, 1 solve failed):
//! a failing job never stops the others. Shards: job `i` belongs to shard `i % COUNT`; INDEX/COUNT
//! come from `--shard`, else `SLURM_ARRAY_TASK_ID` (minus `SLURM_ARRAY_TASK_MIN`) and
//! `SLURM_ARRAY_TASK_COUNT`, else `JOB_COMPLETION_INDEX` (a Kubernetes indexed job) with
//! `--shard-count`.

use crate::error::{Error, Result};
use crate::output::folder_of;
use crate::problem::{did_you_mean, Problem, PROBLEM_KEYS};
use rayon::prelude::*;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// One job: a problem file and the `[problem]` keys that override its own.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// Position in the manifest (0-based); lines are merged in this order.
    pub index: usize,
    /// The problem file as the manifest names it.
    pub name: String,
    /// The problem file, resolved against the manifest's folder.
    pub file: PathBuf,
    /// `[problem]` keys set for this job (from `[grid]`).
    pub params: toml::Table,
}

/// A checked manifest: its jobs in order.
#[derive(Debug, Clone, PartialEq)]
pub struct Manifest {
    pub jobs: Vec<Job>,
}

fn bad(field: impl Into<String>, msg: impl Into<String>) -> Error {
    Error::input(field, msg)
}

fn read_text(path: &Path, what: &str) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::Io {
        path: path.display().to_string(),
        message: if e.kind() == std::io::ErrorKind::NotFound {
            format!("no such {what}")
        } else {
            e.to_string()
        },
    })
}

/// A problem file of the manifest (`field` names it in errors), which must exist.
fn problem_file(name: &str, dir: &Path, field: &str) -> Result<PathBuf> {
    let path = Path::new(name);
    let path = if path.is_absolute() {
        path.to_path_buf()
    } else {
        dir.join(path)
    };
    if !path.is_file() {
        return Err(bad(
            field,
            format!("{}: no such problem file", path.display()),
        ));
    }
    Ok(path)
}

impl Manifest {
    /// Reads and checks a manifest file.
    pub fn load(path: &Path) -> Result<Manifest> {
        let text = read_text(path, "manifest file")?;
        Manifest::from_str(&text, &path.display().to_string(), &folder_of(path))
    }

    /// Parses manifest text (`file` names it in errors; `dir` resolves the problem files).
    pub fn from_str(text: &str, file: &str, dir: &Path) -> Result<Manifest> {
        let table: toml::Table = toml::from_str(text).map_err(|e| {
            bad(
                "manifest",
                format!("{file}: not valid TOML: {}", e.message()),
            )
        })?;
        const TOP: &[&str] = &["problems", "grid"];
        for key in table.keys() {
            if !TOP.contains(&key.as_str()) {
                let hint = did_you_mean(key, TOP)
                    .map(|k| format!("did you mean `{k}`? "))
                    .unwrap_or_default();
                return Err(bad(
                    key.clone(),
                    format!("unknown key in the manifest; {hint}known keys: problems, [grid]"),
                ));
            }
        }
        let mut jobs = vec![];
        match table.get("problems") {
            None => {}
            Some(toml::Value::Array(list)) => {
                for (i, v) in list.iter().enumerate() {
                    let field = format!("problems[{i}]");
                    let toml::Value::String(name) = v else {
                        return Err(bad(field, format!("must be a file name, got {v}")));
                    };
                    jobs.push(Job {
                        index: jobs.len(),
                        name: name.clone(),
                        file: problem_file(name, dir, &field)?,
                        params: toml::Table::new(),
                    });
                }
            }
            Some(v) => {
                return Err(bad(
                    "problems",
                    format!("must be a list of problem files, got {v}"),
                ))
            }
        }
        match table.get("grid") {
            None => {}
            Some(toml::Value::Table(grid)) => jobs.extend(grid_jobs(grid, dir, jobs.len())?),
            Some(_) => return Err(bad("grid", "must be a table: write it as a [grid] section")),
        }
        if jobs.is_empty() {
            return Err(bad(
                "problems",
                format!("{file}: no jobs: give problems = [\"a.toml\", ...] and/or a [grid] with problem = \"x.toml\""),
            ));
        }
        Ok(Manifest { jobs })
    }
}

/// `[grid]`: one job per combination of the listed `[problem]` values (keys in alphabetical
/// order, the last varying fastest).
fn grid_jobs(grid: &toml::Table, dir: &Path, first: usize) -> Result<Vec<Job>> {
    let name = match grid.get("problem") {
        Some(toml::Value::String(s)) => s.clone(),
        Some(v) => return Err(bad("grid.problem", format!("must be a file name, got {v}"))),
        None => {
            return Err(bad(
                "grid.problem",
                "missing: the problem file the grid varies",
            ))
        }
    };
    let file = problem_file(&name, dir, "grid.problem")?;
    let mut axes: Vec<(&str, &Vec<toml::Value>)> = vec![];
    for (key, v) in grid.iter().filter(|(k, _)| k.as_str() != "problem") {
        if !PROBLEM_KEYS.contains(&key.as_str()) {
            let hint = did_you_mean(key, PROBLEM_KEYS)
                .map(|k| format!("did you mean `{k}`? "))
                .unwrap_or_default();
            return Err(bad(
                format!("grid.{key}"),
                format!(
                    "not a [problem] key; {hint}the grid varies [problem] keys: {}",
                    PROBLEM_KEYS.join(", ")
                ),
            ));
        }
        match v {
            toml::Value::Array(a) if !a.is_empty() => axes.push((key, a)),
            _ => {
                return Err(bad(
                    format!("grid.{key}"),
                    format!("must be a non-empty list of values, one per job, got {v}"),
                ))
            }
        }
    }
    let total: usize = axes.iter().map(|(_, a)| a.len()).product();
    if total > 1_000_000 {
        return Err(bad(
            "grid",
            format!("{total} combinations: at most 1000000 jobs"),
        ));
    }
    Ok((0..total)
        .map(|n| {
            let mut params = toml::Table::new();
            let mut rest = n;
            for (key, values) in axes.iter().rev() {
                params.insert(key.to_string(), values[rest % values.len()].clone());
                rest /= values.len();
            }
            Job {
                index: first + n,
                name: name.clone(),
                file: file.clone(),
                params,
            }
        })
        .collect())
}

impl Job {
    /// The problem file's text with this job's `[problem]` keys set.
    pub fn problem_text(&self) -> Result<String> {
        let text = read_text(&self.file, "problem file")?;
        if self.params.is_empty() {
            return Ok(text);
        }
        let mut table: toml::Table = toml::from_str(&text).map_err(|e| {
            bad(
                "problem",
                format!("{}: not valid TOML: {}", self.file.display(), e.message()),
            )
        })?;
        let section = table
            .entry("problem")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        let toml::Value::Table(section) = section else {
            return Err(bad(
                "problem",
                format!("{}: must be a table", self.file.display()),
            ));
        };
        for (k, v) in &self.params {
            section.insert(k.clone(), v.clone());
        }
        toml::to_string(&table).map_err(|e| bad("grid", e.to_string()))
    }

    /// The folder the problem's relative paths are resolved against.
    pub fn dir(&self) -> PathBuf {
        folder_of(&self.file)
    }

    /// The problem of this job (checked like `pwc solve`'s).
    pub fn problem(&self) -> Result<Problem> {
        Problem::from_str(
            &self.problem_text()?,
            &self.file.display().to_string(),
            &self.dir(),
        )
    }

    /// The job's JSON line without its result.
    fn head(&self, total: usize) -> serde_json::Map<String, Value> {
        let mut m = serde_json::Map::new();
        m.insert("job".into(), json!(self.index));
        m.insert("jobs".into(), json!(total));
        m.insert("problem".into(), json!(self.name));
        m.insert(
            "params".into(),
            serde_json::to_value(&self.params).unwrap_or(Value::Null),
        );
        m
    }

    /// Solves the job (as `pwc solve` would) and gives its JSON line: the report, or the error.
    pub fn run(&self, total: usize) -> Value {
        let mut line = self.head(total);
        let r = self
            .problem()
            .and_then(|p| crate::run::solve_problem(&p, None, &|_| {}, &|_| {}));
        match r {
            Ok(s) => {
                line.insert("report".into(), s.report_json());
            }
            Err(e) => {
                line.insert("error".into(), json!(e.to_string()));
                line.insert(
                    "exit_code".into(),
                    json!(if e.is_bad_input() { 2 } else { 1 }),
                );
            }
        }
        Value::Object(line)
    }
}

/// Runs jobs in parallel (rayon); the lines in the jobs' order.
pub fn run_jobs(jobs: &[&Job], total: usize) -> Vec<Value> {
    jobs.par_iter().map(|j| j.run(total)).collect()
}

/// A shard of a job array: jobs `i` with `i % count == index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Checks index < count, count >= 1 (`field` names the source in errors).
    pub fn new(index: usize, count: usize, field: &str) -> Result<Shard> {
        if count == 0 || index >= count {
            return Err(bad(
                field,
                format!("shard {index} of {count}: the index must be 0 <= INDEX < COUNT"),
            ));
        }
        Ok(Shard { index, count })
    }

    /// Parses `INDEX/COUNT` (0-based index).
    pub fn parse(s: &str) -> Result<Shard> {
        let err = || {
            bad(
                "--shard",
                format!("'{s}' is not INDEX/COUNT (e.g. 0/4; INDEX from 0 to COUNT - 1)"),
            )
        };
        let (i, n) = s.split_once('/').ok_or_else(err)?;
        let (i, n) = (
            i.trim().parse().map_err(|_| err())?,
            n.trim().parse().map_err(|_| err())?,
        );
        Shard::new(i, n, "--shard")
    }

    /// The shard of this process: `--shard` (`arg`), else the job array's environment (`env`
    /// looks a variable up; see the module doc); None: not sharded.
    pub fn resolve(
        arg: Option<&str>,
        shard_count: Option<usize>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<Option<Shard>> {
        if let Some(s) = arg {
            if shard_count.is_some() {
                return Err(bad(
                    "--shard-count",
                    "goes with JOB_COMPLETION_INDEX only: --shard INDEX/COUNT gives the count",
                ));
            }
            return Shard::parse(s).map(Some);
        }
        let num =
            |name: &str| -> Result<Option<usize>> {
                match env(name) {
                    None => Ok(None),
                    Some(v) if v.trim().is_empty() => Ok(None),
                    Some(v) => v.trim().parse().map(Some).map_err(|_| {
                        bad(name, format!("'{v}' is not a non-negative whole number"))
                    }),
                }
            };
        if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
            let count = match (num("SLURM_ARRAY_TASK_COUNT")?, shard_count) {
                (_, Some(c)) | (Some(c), None) => c,
                (None, None) => {
                    return Err(bad(
                        "SLURM_ARRAY_TASK_COUNT",
                        "missing beside SLURM_ARRAY_TASK_ID: give --shard-count COUNT",
                    ))
                }
            };
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let index = id.checked_sub(min).ok_or_else(|| {
                bad(
                    "SLURM_ARRAY_TASK_ID",
                    format!("{id} is below SLURM_ARRAY_TASK_MIN = {min}"),
                )
            })?;
            return Shard::new(index, count, "SLURM_ARRAY_TASK_ID").map(Some);
        }
        if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = shard_count.ok_or_else(|| {
                bad(
                    "--shard-count",
                    "missing: JOB_COMPLETION_INDEX is set, give the job's completions as --shard-count COUNT",
                )
            })?;
            return Shard::new(index, count, "JOB_COMPLETION_INDEX").map(Some);
        }
        if shard_count.is_some() {
            return Err(bad(
                "--shard-count",
                "given, but neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID is set: use --shard INDEX/COUNT",
            ));
        }
        Ok(None)
    }

    /// This shard's jobs.
    pub fn select<'a>(&self, jobs: &'a [Job]) -> Vec<&'a Job> {
        jobs.iter()
            .filter(|j| j.index % self.count == self.index)
            .collect()
    }

    /// The shard's folder inside `--out`: `shard-INDEX-of-COUNT`.
    pub fn folder(&self) -> String {
        format!("shard-{}-of-{}", self.index, self.count)
    }
}

/// JSON lines as text (one compact object per line).
pub fn to_jsonl(lines: &[Value]) -> String {
    let mut s = String::new();
    for l in lines {
        s.push_str(&serde_json::to_string(l).expect("JSON serialises"));
        s.push('\n');
    }
    s
}

/// Reads a results.jsonl.
pub fn read_jsonl(path: &Path) -> Result<Vec<Value>> {
    let text = read_text(path, "results file")?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            serde_json::from_str(l).map_err(|e| {
                bad(
                    "--merge",
                    format!("{} line {}: not JSON: {e}", path.display(), i + 1),
                )
            })
        })
        .collect()
}

/// The results files of a `--merge` argument: DIR/results.jsonl, else DIR/shard-*/results.jsonl.
pub fn results_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let own = dir.join("results.jsonl");
    if own.is_file() {
        return Ok(vec![own]);
    }
    let mut found = vec![];
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let p = e.path().join("results.jsonl");
            let is_shard = e.file_name().to_string_lossy().starts_with("shard-");
            if is_shard && p.is_file() {
                found.push(p);
            }
        }
    }
    if found.is_empty() {
        return Err(bad(
            "--merge",
            format!(
                "{}: no results.jsonl there nor in shard-*/ folders",
                dir.display()
            ),
        ));
    }
    found.sort();
    Ok(found)
}

/// Joins shards' lines in job order; every job of the manifest must be there exactly once.
pub fn merge(files: &[PathBuf]) -> Result<Vec<Value>> {
    let mut all: Vec<(usize, PathBuf, Value)> = vec![];
    let mut total: Option<usize> = None;
    for f in files {
        for (n, line) in read_jsonl(f)?.into_iter().enumerate() {
            let field = || format!("{} line {}", f.display(), n + 1);
            let job = line.get("job").and_then(Value::as_u64);
            let jobs = line.get("jobs").and_then(Value::as_u64);
            let (Some(job), Some(jobs)) = (job, jobs) else {
                return Err(bad(
                    "--merge",
                    format!("{}: not a pwc batch line (no job/jobs)", field()),
                ));
            };
            match total {
                None => total = Some(jobs as usize),
                Some(t) if t != jobs as usize => {
                    return Err(bad(
                        "--merge",
                        format!(
                            "{}: a manifest of {jobs} jobs, the other shards have {t}: shards of different batches",
                            field()
                        ),
                    ))
                }
                _ => {}
            }
            all.push((job as usize, f.clone(), line));
        }
    }
    all.sort_by_key(|(j, _, _)| *j);
    for w in all.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(bad(
                "--merge",
                format!(
                    "job {} appears twice ({} and {})",
                    w[0].0,
                    w[0].1.display(),
                    w[1].1.display()
                ),
            ));
        }
    }
    let total = total.unwrap_or(0);
    let missing: Vec<usize> = {
        let have: std::collections::BTreeSet<usize> = all.iter().map(|(j, _, _)| *j).collect();
        (0..total).filter(|j| !have.contains(j)).collect()
    };
    if !missing.is_empty() {
        let shown: Vec<String> = missing.iter().take(10).map(|j| j.to_string()).collect();
        return Err(bad(
            "--merge",
            format!(
                "{} of {total} jobs missing (jobs {}{}): a shard has not finished or its folder was not given",
                missing.len(),
                shown.join(", "),
                if missing.len() > 10 { ", ..." } else { "" }
            ),
        ));
    }
    Ok(all.into_iter().map(|(_, _, l)| l).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn shards_from_arguments_and_environment() {
        let none = env(&[]);
        assert_eq!(Shard::resolve(None, None, &none).unwrap(), None);
        assert_eq!(
            Shard::resolve(Some("2/4"), None, &none).unwrap(),
            Some(Shard { index: 2, count: 4 })
        );
        for bad in ["4/4", "1", "a/b", "0/0", "-1/3"] {
            assert!(Shard::resolve(Some(bad), None, &none).is_err(), "{bad}");
        }
        let slurm = env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ]);
        assert_eq!(
            Shard::resolve(None, None, &slurm).unwrap(),
            Some(Shard { index: 2, count: 4 })
        );
        let k8s = env(&[("JOB_COMPLETION_INDEX", "1")]);
        assert!(Shard::resolve(None, None, &k8s).is_err());
        assert_eq!(
            Shard::resolve(None, Some(3), &k8s).unwrap(),
            Some(Shard { index: 1, count: 3 })
        );
        assert!(Shard::resolve(None, Some(3), &none).is_err());
        // --shard wins over the environment.
        assert_eq!(
            Shard::resolve(Some("0/2"), None, &slurm).unwrap(),
            Some(Shard { index: 0, count: 2 })
        );
    }

    #[test]
    fn shards_partition_the_jobs() {
        let jobs: Vec<Job> = (0..20)
            .map(|i| Job {
                index: i,
                name: "p.toml".into(),
                file: "p.toml".into(),
                params: toml::Table::new(),
            })
            .collect();
        let mut seen: Vec<usize> = (0..4)
            .flat_map(|i| Shard { index: i, count: 4 }.select(&jobs))
            .map(|j| j.index)
            .collect();
        seen.sort();
        assert_eq!(seen, (0..20).collect::<Vec<_>>());
    }
}
