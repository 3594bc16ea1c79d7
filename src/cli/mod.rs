//! The `pwc` command line (the contract is `docs/problem-file.md` and `docs/report.md`): a
//! module of the binary over the library's API (ripgrep's thin-binary layout), so `anyhow`
//! stays out of the library. This file holds the arguments, the dispatch and the helpers the
//! commands share; each command has its own file beside it (solve, simulate, reference, sweep,
//! ensemble, demo, batch).
//!
//! ```text
//! pwc demo odin|float [--switchings N] [--sweep RANGE] [--out DIR] [--json FILE] [--quiet]
//! pwc solve PROBLEM.toml [--switchings N] [--out DIR] [--json FILE] [--quiet]
//! pwc reference PROBLEM.toml [--out DIR] [--json FILE]
//! pwc simulate PROBLEM.toml --control FILE [--json FILE]
//! pwc sweep PROBLEM.toml --switchings 1..12 [--out DIR]
//! ```
//!
//! Exit codes: 0 success, 2 bad input (the message names the field), 1 a solve that failed.
//! Outputs are written only after the computation succeeded, each file atomically
//! ([`pwc::output`]), so a failed run leaves no report behind.
//!
//! Streams: progress bars (indicatif) on stderr, hidden with `--quiet` or when stderr is not a
//! terminal; a human-readable result on stdout (unless `--json -` puts the report there) ending
//! with a one-line summary (on stderr when stdout carries JSON). `anyhow` is used here and in
//! `main.rs` only; the library returns [`pwc::Error`].

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use pwc::error::Error;
use pwc::integrate::{simulate as integrate, Trajectory};
use pwc::kinds::Run;
use pwc::models::AnyModel;
use pwc::optimize::{self, Progress, PwcProblem, Solution, SolveSettings};
use pwc::output::{csv_table, ensure_dir, time_grid, trajectory_csv, OutputBatch};
use pwc::plot;
use pwc::problem::{Problem, Reference, TargetSpec};
use pwc::report::{build_report, Report};
use pwc::run::{pwc_problem, settings_of};
use pwc::signal::{Pwc, Signal};
use pwc::system::System;
use serde_json::{json, Value};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod batch;
mod demo;
mod ensemble;
mod reference;
mod simulate;
mod solve;
mod sweep;

use batch::*;
use demo::*;
use ensemble::*;
use reference::*;
use simulate::*;
use solve::*;
use sweep::*;

const ABOUT: &str =
    "Piecewise-constant controls with few switchings that track a reference control";

const LONG_ABOUT: &str = "\
Computes a piecewise-constant (PWC) control with a given number of switchings whose final state \
is as close as possible to that of a reference control u* which no actuator can follow, with \
the error bounds of Theorem 1 (eq. 3) and eq. (16) of \"Reducing Actuator Switchings for \
Motion Control of Autonomous Underwater Vehicles\".

A problem is a TOML file with the sections [model], [problem], [control], [reference], \
[objective] and optionally [solver]; see examples/*.toml.";

const EXAMPLES: &str = "\
Examples:
  pwc solve examples/double_integrator.toml --switchings 3 --out out/
  pwc solve examples/pendulum.toml --json -            # report on stdout
  pwc reference examples/double_integrator.toml --out ref/
  pwc simulate examples/double_integrator.toml --control out/pwc.csv
  pwc sweep examples/double_integrator.toml --switchings 1..8 --out sweep/
  pwc demo odin --switchings 4 --out odin/

Exit codes: 0 success, 2 bad input (the message names the field), 1 solve failed.";

/// The command line.
#[derive(Debug, Parser)]
#[command(name = "pwc", version, about = ABOUT, long_about = LONG_ABOUT, after_help = EXAMPLES)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The built-in demos of the paper's Section IV.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Demo {
    /// The ODIN AUV (Section IV.A): 6-DOF, 8 thrusters, time-optimal reference.
    Odin,
    /// The profiling float (Section IV.B): depth control in ocean currents, planner reference.
    Float,
}

/// Options shared by the solving commands.
#[derive(Debug, Clone, Args)]
pub struct SolveArgs {
    /// Number of switchings (interior switching instants); overrides problem.switchings.
    #[arg(long, value_name = "N")]
    pub switchings: Option<usize>,
    /// Folder for report.json, pwc.csv, reference.csv, trajectory.csv and the plots (SVG, PNG).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write the JSON report to FILE ("-" for stdout).
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,
    /// No progress bars and no summary.
    #[arg(long)]
    pub quiet: bool,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a built-in demo of the paper on embedded defaults.
    #[command(
        after_help = "Example:\n  pwc demo odin --switchings 4 --out odin/\n  pwc demo float --json float.json"
    )]
    Demo {
        #[arg(value_enum)]
        which: Demo,
        /// Also sweep these switching counts (e.g. 1..12) and plot the error against them.
        #[arg(long, value_name = "RANGE")]
        sweep: Option<String>,
        /// One schedule for an ensemble instead (examples/odin_ensemble.toml: 16 vehicles with
        /// mass, added mass and drag within +-10 %; examples/float_ensemble.toml: 16 oceans,
        /// Arctic-20km with generated forecast errors), against the nominal member's schedule.
        #[arg(long, conflicts_with = "sweep")]
        ensemble: bool,
        #[command(flatten)]
        args: SolveArgs,
    },
    /// Compute the PWC control of a problem file.
    #[command(
        after_help = "Example:\n  pwc solve examples/double_integrator.toml --switchings 3 --out out/ --json out/report.json"
    )]
    Solve {
        /// The problem file (TOML).
        problem: PathBuf,
        #[command(flatten)]
        args: SolveArgs,
    },
    /// Build the reference control only (and simulate it).
    #[command(
        after_help = "Example:\n  pwc reference examples/double_integrator.toml --out ref/ --json -"
    )]
    Reference {
        /// The problem file (TOML).
        problem: PathBuf,
        /// Folder for reference.csv, trajectory.csv, report.json and the plots.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Write the JSON report to FILE ("-" for stdout).
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
        /// No summary.
        #[arg(long)]
        quiet: bool,
    },
    /// Simulate a given PWC control (CSV, header t,<controls>; last row at t = horizon) and
    /// compare it with the reference.
    #[command(
        after_help = "Example:\n  pwc simulate examples/double_integrator.toml --control out/pwc.csv --json -"
    )]
    Simulate {
        /// The problem file (TOML).
        problem: PathBuf,
        /// The PWC control (CSV), e.g. the pwc.csv of a solve.
        #[arg(long, value_name = "FILE")]
        control: PathBuf,
        /// Write the JSON report to FILE ("-" for stdout).
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
        /// Folder for report.json, trajectory.csv and the plots.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// No summary.
        #[arg(long)]
        quiet: bool,
    },
    /// One solve per switching count, in parallel; a table and a plot of the final error
    /// against sigma.
    #[command(
        after_help = "Example:\n  pwc sweep examples/double_integrator.toml --switchings 1..8 --out sweep/\n\nRANGE: 1..12 (both ends included), 1..=12, or a list 1,2,4,8."
    )]
    Sweep {
        /// The problem file (TOML).
        problem: PathBuf,
        /// The switching counts.
        #[arg(long, value_name = "RANGE", default_value = "1..12")]
        switchings: String,
        /// Folder for sweep.csv, sweep.json and sweep.svg/png.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Write all reports as one JSON object to FILE ("-" for stdout).
        #[arg(long, value_name = "FILE")]
        json: Option<PathBuf>,
        /// No progress bars and no summary.
        #[arg(long)]
        quiet: bool,
    },
    /// Solve every job of a manifest (one JSON line each; a Slurm array or a Kubernetes indexed
    /// job runs a shard), or merge the shards' results in job order.
    #[command(
        after_help = "Examples:\n  pwc batch manifest.toml --out runs/\n  pwc batch manifest.toml --out runs/ --shard 0/4      # or from SLURM_ARRAY_TASK_ID/COUNT\n  pwc batch --merge runs/ --out merged/\n\nManifest: problems = [\"a.toml\", ...] and/or [grid] problem = \"x.toml\" with lists of [problem] values\n(each combination is one job). A failed job is a line with its error; the others go on."
    )]
    Batch {
        /// The manifest (TOML).
        #[arg(required_unless_present = "merge", conflicts_with = "merge")]
        manifest: Option<PathBuf>,
        /// Merge these folders' results.jsonl (or their shard-*/results.jsonl) in job order.
        #[arg(long, value_name = "DIR", num_args = 1..)]
        merge: Vec<PathBuf>,
        /// Folder for results.jsonl (a shard: DIR/shard-INDEX-of-COUNT/results.jsonl).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Run shard INDEX of COUNT (jobs i with i % COUNT == INDEX); default from
        /// SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT or JOB_COMPLETION_INDEX.
        #[arg(long, value_name = "INDEX/COUNT")]
        shard: Option<String>,
        /// The number of shards beside JOB_COMPLETION_INDEX (a Kubernetes indexed job's completions).
        #[arg(long, value_name = "COUNT")]
        shard_count: Option<usize>,
        /// Also write the JSON lines to FILE ("-" for stdout).
        #[arg(long, value_name = "FILE")]
        jsonl: Option<PathBuf>,
        /// No summary.
        #[arg(long)]
        quiet: bool,
    },
}

/// The exit code for an error: 2 for bad input, 1 for a solve that failed.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    match e.chain().find_map(|c| c.downcast_ref::<Error>()) {
        Some(err) if err.is_bad_input() => 2,
        Some(_) => 1,
        None => 2,
    }
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    // Every output file of the command appears together at the end, or none does.
    let mut files = OutputBatch::new();
    run_command(cli, &mut files)?;
    Ok(files.commit()?)
}

fn run_command(cli: Cli, files: &mut OutputBatch) -> Result<()> {
    match cli.command {
        Command::Demo {
            which,
            ensemble,
            args,
            ..
        } if ensemble => run_solve(files, &ensemble_demo_problem(which)?, &args),
        Command::Demo {
            which, sweep, args, ..
        } => {
            let sweep = sweep
                .as_deref()
                .map(|r| parse_range(r, "--sweep"))
                .transpose()?
                .unwrap_or_default();
            run_demo(files, which, &sweep, &args)
        }
        Command::Solve { problem, args } => {
            let p = Problem::load(&problem)?;
            run_solve(files, &p, &args)
        }
        Command::Reference {
            problem,
            out,
            json,
            quiet,
        } => run_reference(
            files,
            &Problem::load(&problem)?,
            out.as_deref(),
            json.as_deref(),
            quiet,
        ),
        Command::Simulate {
            problem,
            control,
            json,
            out,
            quiet,
        } => run_simulate(
            files,
            &Problem::load(&problem)?,
            &control,
            out.as_deref(),
            json.as_deref(),
            quiet,
        ),
        Command::Sweep {
            problem,
            switchings,
            out,
            json,
            quiet,
        } => {
            let p = Problem::load(&problem)?;
            let sigmas = parse_range(&switchings, "--switchings")?;
            run_sweep(files, &p, &sigmas, out.as_deref(), json.as_deref(), quiet)
        }
        Command::Batch {
            manifest,
            merge,
            out,
            shard,
            shard_count,
            jsonl,
            quiet,
        } => run_batch(
            files,
            manifest.as_deref(),
            &merge,
            out.as_deref(),
            (shard.as_deref(), shard_count),
            jsonl.as_deref(),
            quiet,
        ),
    }
}

// ---------------------------------------------------------------------------------------------
// The model-specific report keys and plots

/// Model-specific report keys (interface.md) and plots, after every solve or simulation: the
/// reference's own keys (`reference_time_optimal_s`, `reference_miss_m`, ...), then the kind's
/// ([`pwc::kinds::ModelKind::report_keys`]) and, with `out`, its plots.
fn model_extras(
    files: &mut OutputBatch,
    problem: &Problem,
    reference: &Reference,
    pwc_problem: &PwcProblem,
    sol: &Solution,
    report: &mut Report,
    out: Option<&Path>,
) -> pwc::Result<()> {
    report
        .extra
        .extend(pwc::run::extra_keys(problem, reference, pwc_problem, sol)?);
    let run = Run {
        problem,
        reference,
        pwc_problem,
        solution: sol,
    };
    if let Some(dir) = out {
        problem.kind.plots(files, &run, dir)?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Helpers

/// A failed integration's error as the problem's kind words it ([`pwc::run::blame`]).
fn blame_expr(p: &Problem, e: Error) -> Error {
    pwc::run::blame(p, e)
}

/// The reference (with a spinner while it is computed) and the problem with the reference's
/// horizon (T* for a time-optimal reference).
fn reference_of(p: &Problem, quiet: bool) -> Result<(Problem, Reference)> {
    // A step that cannot fit in memory is refused before any integration.
    check_work(p, 0, None, true)?;
    let pb = progress_bar(quiet, "reference");
    let r = p
        .reference(&|m: &str| pb.set_message(m.to_string()))
        .map_err(|e| blame_expr(p, e));
    pb.finish_and_clear();
    let r = r?;
    let mut q = p.clone();
    q.horizon_s = r.horizon_s;
    Ok((q, r))
}

/// Refuses what cannot fit in memory ([`pwc::run::work_warning`]) and warns on stderr (unless
/// `quiet`) with the figures of what will take long.
fn check_work(p: &Problem, pieces: usize, sigma: Option<usize>, quiet: bool) -> pwc::Result<()> {
    if let Some(warning) = pwc::run::work_warning(p, pieces, sigma)? {
        if !quiet {
            note(&format!("warning: {warning}\n"));
        }
    }
    Ok(())
}

fn with_unit(q: &pwc::system::Quantity) -> String {
    if q.unit.is_empty() {
        q.name.clone()
    } else {
        format!("{} [{}]", q.name, q.unit)
    }
}

/// A progress bar on stderr, hidden when quiet or when stderr is not a terminal.
fn progress_bar(quiet: bool, what: &str) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::with_draw_target(Some(1), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} {prefix} [{bar:30}] {pos}/{len} {elapsed_precise} {msg}",
        )
        .unwrap()
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(150));
    pb
}

fn progress_fn(pb: &ProgressBar) -> impl Fn(Progress) + Sync + '_ {
    move |p: Progress| {
        pb.set_length(p.total as u64);
        pb.set_position(p.done as u64);
        pb.set_message(p.message);
    }
}

fn to_stdout(json: Option<&Path>) -> bool {
    json == Some(Path::new("-"))
}

/// Prints the human-readable block (stdout) and the one-line summary (last line; on stderr if
/// stdout carries JSON).
/// Ends a command on the terminal: the `details` (the full result as text) only when the
/// result goes to no file, then the one-line summary (on stderr when stdout carries JSON).
fn finish(
    quiet: bool,
    out: Option<&Path>,
    json: Option<&Path>,
    details: &str,
    summary: &str,
) -> pwc::Result<()> {
    if quiet {
        return Ok(());
    }
    if to_stdout(json) {
        note(&format!("{summary}\n"));
        Ok(())
    } else {
        let mut text = String::new();
        if !details.is_empty() && out.is_none() && json.is_none() {
            text = format!("{details}\n");
        }
        text.push_str(summary);
        text.push('\n');
        print_stdout(&text)
    }
}

/// Prints `text` on stdout. A reader that went away (`| head`) is not an error: nobody is left
/// to read the rest. A stdout that cannot be written (`> /dev/full`) is, with the reason.
fn print_stdout(text: &str) -> pwc::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Error::Io {
            path: "<stdout>".into(),
            message: format!("cannot print the result: {e}"),
        }),
        Ok(()) => Ok(()),
    }
}

/// Prints `text` on stderr, ignoring a stderr that cannot be written (nothing else could say so).
pub fn note(text: &str) {
    use std::io::Write;
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

/// A duration in s, in hours beyond 3 h.
fn fmt_duration(s: f64) -> String {
    if s > 3.0 * 3600.0 {
        format!("{:.2} h", s / 3600.0)
    } else {
        format!("{s:.2} s")
    }
}

fn fmt_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
    format!("[{}]", parts.join(", "))
}

/// The states and controls of each run on a common grid: `t,<states>,<controls>` for the first
/// run, then the same columns with the next run's prefix (`ref_` for the reference).
fn trajectories_csv(
    sys: &dyn SystemNames,
    grid: &[f64],
    runs: &[(&str, &Trajectory, &Signal)],
) -> Vec<u8> {
    let (sn, cn) = (sys.state_names(), sys.control_names());
    let mut names = vec![];
    for (prefix, _, _) in runs {
        names.extend(sn.iter().chain(&cn).map(|n| format!("{prefix}{n}")));
    }
    let rows: Vec<Vec<f64>> = grid
        .iter()
        .map(|&t| {
            runs.iter()
                .flat_map(|(_, tr, u)| {
                    tr.sample(t)
                        .into_iter()
                        .chain(u.value_at(t).iter().copied())
                })
                .collect()
        })
        .collect();
    trajectory_csv(grid, &names, &rows, &[], &vec![vec![]; grid.len()])
}

/// trajectory.csv and trajectory.nc of `runs` on `grid` (s) into `dir`; `main` names the run
/// without prefix in trajectory.nc.
fn write_trajectories<S: System + 'static>(
    files: &mut OutputBatch,
    model: &S,
    grid: &[f64],
    runs: &[(&str, &Trajectory, &Signal)],
    main: &str,
    dir: &Path,
) -> pwc::Result<()> {
    let applied: Vec<Signal> = runs
        .iter()
        .map(|(_, _, u)| applied_on_grid(model, u, grid))
        .collect();
    let runs: Vec<(&str, &Trajectory, &Signal)> = runs
        .iter()
        .zip(&applied)
        .map(|(&(p, tr, _), u)| (p, tr, u))
        .collect();
    let runs = &runs[..];
    files.write(
        &dir.join("trajectory.csv"),
        &trajectories_csv(model, grid, runs),
    )?;
    files.write(
        &dir.join("trajectory.nc"),
        &trajectories_nc(model, grid, runs, main)?,
    )
}

/// The control `u` as the model applies it, sampled at the points of `grid` (s, increasing):
/// under rate limits (the float's vertical transit) the ramps, else `u` itself.
fn applied_on_grid<S: System>(model: &S, u: &Signal, grid: &[f64]) -> Signal {
    let (Some(limits), Some(&last)) = (model.rate_limits(), grid.last()) else {
        return u.clone();
    };
    let (k, v) = pwc::integrate::rate_limited::cut(&u.knots, &u.values, last);
    let ap = pwc::integrate::rate_limited::applied(&k, &v, &limits);
    let mut knots = grid.to_vec();
    knots.push(last + 1.0);
    Signal {
        names: u.names.clone(),
        values: grid.iter().map(|&t| ap.at(t)).collect(),
        knots,
    }
}

/// The float inside `model`, if it is one (trajectory.nc then holds lon, lat, depth, UTC).
fn as_float<S: 'static>(model: &S) -> Option<&pwc::models::float::Float> {
    let any = model as &dyn std::any::Any;
    any.downcast_ref::<pwc::models::float::Float>().or(
        match any.downcast_ref::<pwc::models::AnyModel>() {
            Some(pwc::models::AnyModel::Float(f)) => Some(f),
            _ => None,
        },
    )
}

/// trajectory.nc (CF discrete-sampling-geometry trajectories, see `pwc_ocean::trajectory_nc`):
/// one trajectory per run sampled on `grid` (s), named `main` for the run without prefix and
/// `reference` for `ref_`; a float's as lon, lat (deg), depth (m) and UTC, other models' as
/// their states and controls.
fn trajectories_nc<S: System + 'static>(
    model: &S,
    grid: &[f64],
    runs: &[(&str, &Trajectory, &Signal)],
    main: &str,
) -> pwc::Result<Vec<u8>> {
    use pwc_ocean::trajectory_nc::{Quantity, Track, Trajectories};
    let float = as_float(model);
    let quantities: Vec<Quantity> = match float {
        Some(_) => [
            ("lon", "degrees_east", "longitude"),
            ("lat", "degrees_north", "latitude"),
            ("depth", "m", "depth"),
        ]
        .iter()
        .map(|(n, u, s)| Quantity {
            name: n.to_string(),
            units: u.to_string(),
            standard_name: Some(s.to_string()),
        })
        .collect(),
        None => model
            .states()
            .into_iter()
            .chain(model.controls())
            .map(|q| Quantity {
                // The file's own variables keep their names.
                name: if ["time", "trajectory", "obs"].contains(&q.name.as_str()) {
                    format!("{}_", q.name)
                } else {
                    q.name
                },
                units: q.unit,
                standard_name: None,
            })
            .collect(),
    };
    let mut tracks = Vec::new();
    for (prefix, tr, u) in runs {
        let mut values = vec![Vec::with_capacity(grid.len()); quantities.len()];
        for &t in grid {
            let (x, c) = (tr.sample(t), u.value_at(t));
            let row: Vec<f64> = match float {
                Some(f) => {
                    let ll = f.lonlat_of_state(&x)?;
                    vec![ll[0], ll[1], c[0]]
                }
                None => x.into_iter().chain(c.iter().copied()).collect(),
            };
            for (v, r) in values.iter_mut().zip(row) {
                v.push(r);
            }
        }
        tracks.push(Track {
            name: if prefix.is_empty() {
                main.to_string()
            } else {
                "reference".into()
            },
            times_s: grid.to_vec(),
            values,
        });
    }
    Trajectories {
        epoch_unix_s: float.map(|f| f.epoch_unix_s),
        quantities,
        tracks,
        title: format!("pwc {} trajectories", model.name()),
    }
    .to_bytes()
}

/// Names of a model (object-safe, for the CSV helper).
trait SystemNames {
    fn state_names(&self) -> Vec<String>;
    fn control_names(&self) -> Vec<String>;
}
impl<S: System> SystemNames for S {
    fn state_names(&self) -> Vec<String> {
        self.states().into_iter().map(|q| q.name).collect()
    }
    fn control_names(&self) -> Vec<String> {
        self.controls().into_iter().map(|q| q.name).collect()
    }
}

fn write_report(
    files: &mut OutputBatch,
    report: &Value,
    out: Option<&Path>,
    json: Option<&Path>,
) -> pwc::Result<()> {
    if let Some(dir) = out {
        files.write_json(&dir.join("report.json"), report)?;
    }
    if let Some(j) = json {
        files.write_json(j, report)?;
    }
    Ok(())
}

/// Parses `1..12` (inclusive), `1..=12`, `5` or `1,2,4`; errors name `flag` (the option it came from).
pub fn parse_range(s: &str, flag: &str) -> pwc::Result<Vec<usize>> {
    let bad = || {
        Error::input(flag, format!("'{}' is not a range of switching counts: use 1..12 (both ends included), 1..=12 or 1,2,4", pwc::error::excerpt(s)))
    };
    let s = s.trim();
    let v: Vec<usize> = if let Some((a, b)) = s.split_once("..") {
        let b = b.strip_prefix('=').unwrap_or(b);
        let (a, b): (usize, usize) = (
            a.trim().parse().map_err(|_| bad())?,
            b.trim().parse().map_err(|_| bad())?,
        );
        if a > b {
            return Err(Error::input(
                flag,
                format!("range {s} is empty: the first count must not exceed the last"),
            ));
        }
        (a..=b).collect()
    } else {
        s.split(',')
            .map(|x| x.trim().parse::<usize>().map_err(|_| bad()))
            .collect::<pwc::Result<_>>()?
    };
    if v.is_empty() || v.len() > 200 {
        return Err(Error::input(
            flag,
            format!("give between 1 and 200 switching counts, got {}", v.len()),
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exit_codes() {
        let bad = anyhow::Error::new(Error::input("problem.x0", "wrong")).context("solving");
        assert_eq!(exit_code(&bad), 2);
        let failed = anyhow::Error::new(Error::Solve("no progress".into())).context("solving");
        assert_eq!(exit_code(&failed), 1);
        let nan = anyhow::Error::new(Error::NonFinite {
            t_s: 1.0,
            state: "v".into(),
            value: f64::NAN,
            previous: 1.0,
        });
        assert_eq!(exit_code(&nan), 1);
    }

    #[test]
    fn ranges() {
        let r = |s: &str| parse_range(s, "--switchings");
        assert_eq!(r("1..4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(r("1..=3").unwrap(), vec![1, 2, 3]);
        assert_eq!(r("2, 5,8").unwrap(), vec![2, 5, 8]);
        assert_eq!(r("7").unwrap(), vec![7]);
        for bad in ["", "a..b", "5..2", "1..1000", "1,,2", "-1..3"] {
            assert!(r(bad).is_err(), "{bad}");
        }
        // The error names the option the range came from.
        let e = parse_range("5..1", "--sweep").unwrap_err().to_string();
        assert!(e.starts_with("--sweep:") && e.contains("empty"), "{e}");
    }

    #[test]
    fn clap_definition_is_valid() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }

    /// The demos' problems as problem files: `examples/odin.toml` and `examples/float.toml`, embedded in the
    /// binary (the float's currents are the MET Norway file embedded in the library). `pwc demo`
    /// itself runs [`pwc::experiments`]; these are the same problems for `solve`, `sweep`, ...
    fn demo_problem(which: Demo) -> pwc::Result<Problem> {
        let (text, name) = match which {
            Demo::Odin => (
                include_str!("../../examples/odin.toml"),
                "demo odin (examples/odin.toml)",
            ),
            Demo::Float => (
                include_str!("../../examples/float.toml"),
                "demo float (examples/float.toml)",
            ),
        };
        Problem::from_str(text, name, Path::new("."))
    }

    #[test]
    fn demo_problems_parse() {
        let o = demo_problem(Demo::Odin).unwrap();
        assert_eq!((o.model.n_states(), o.model.n_controls()), (12, 8));
        let f = demo_problem(Demo::Float).unwrap();
        assert_eq!(f.model_kind, "float");
        assert_eq!(f.horizon_s, 72.0 * 3600.0);
    }
}
