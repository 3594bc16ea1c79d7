//! Batch runs (`pwc batch`, the Python package's `pwc.batch` and `pwc.load_manifest`): a manifest
//! lists jobs, each one solve of a problem file (eqs. (1)-(3) per job, as `pwc solve`; with an
//! `[ensemble]` the ensemble solve, [`crate::run::solve_ensemble`]); a shard of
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
//! A line is `{"job", "jobs", "problem", "params", "report"}` (with an `[ensemble]` also
//! `"ensemble"`, its summary: [`ensemble_summary`]) or, for a job that failed,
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

mod shard;
pub use shard::Shard;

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
    if total > MAX_JOBS {
        return Err(bad(
            "grid",
            format!("{total} combinations: at most {MAX_JOBS} jobs"),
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
                let report = s.report_json();
                if let Some(summary) = ensemble_summary(&report) {
                    line.insert("ensemble".into(), summary);
                }
                line.insert("report".into(), report);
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

/// The line's `ensemble` key for a job with an `[ensemble]`: the report's ensemble figures
/// (`objective`, `target`, `error_unit`, `member_count`, `mean_error`, `worst_error`,
/// `p90_error`, `worst_member`, `worst_member_label`) and the nominal schedule's
/// (`nominal_mean_error`, `nominal_worst_error`, `nominal_p90_error`, `worst_error_reduction`),
/// copied from `report.ensemble`; None for a plain problem.
pub fn ensemble_summary(report: &Value) -> Option<Value> {
    let e = report.get("ensemble")?;
    let mut m = serde_json::Map::new();
    for k in [
        "objective",
        "target",
        "error_unit",
        "member_count",
        "mean_error",
        "worst_error",
        "p90_error",
        "worst_member",
        "worst_member_label",
        "worst_error_reduction",
    ] {
        if let Some(v) = e.get(k) {
            m.insert(k.into(), v.clone());
        }
    }
    if let Some(n) = e.get("nominal") {
        for k in ["mean_error", "worst_error", "p90_error"] {
            if let Some(v) = n.get(k) {
                m.insert(format!("nominal_{k}"), v.clone());
            }
        }
    }
    Some(Value::Object(m))
}

/// Runs jobs in parallel (rayon); the lines in the jobs' order.
pub fn run_jobs(jobs: &[&Job], total: usize) -> Vec<Value> {
    jobs.par_iter().map(|j| j.run(total)).collect()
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

/// The most jobs a batch may have (a manifest's grid, a merge's `jobs`).
pub const MAX_JOBS: usize = 1_000_000;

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
            if jobs as usize > MAX_JOBS || job >= jobs {
                return Err(bad(
                    "--merge",
                    format!(
                        "{}: job {job} of {jobs}: a batch has at most {MAX_JOBS} jobs, numbered from 0: not a line pwc batch wrote",
                        field()
                    ),
                ));
            }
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
