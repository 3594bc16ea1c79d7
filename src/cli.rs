//! The `pwc` command line (the contract is `docs/problem-file.md` and `docs/report.md`): a module of the binary, over
//! the library's API (ripgrep's thin-binary layout), so `anyhow` stays out of the library.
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
// batch

/// `pwc batch`: the jobs of this shard ([`pwc::batch`]) or the merge of shards' results; the
/// lines go to DIR/results.jsonl (a shard's to DIR/shard-INDEX-of-COUNT/), to `--jsonl FILE`,
/// or (a merge without either) to stdout. Exit 0 when every job has its line, failed or not.
fn run_batch(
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
        ensure_dir(&dir)?;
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
        print_stdout(&text)?;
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
        if stdout {
            note(&summary);
        } else {
            print_stdout(&summary)?;
        }
    }
    Ok(())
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
// demo

/// Writes a demo's output files into a folder.
type FileWriter = Box<dyn Fn(&mut OutputBatch, &Path) -> pwc::Result<()>>;

/// `pwc demo odin|float`: the paper's experiments of [`pwc::experiments`] on embedded
/// defaults (ODIN's spec parameters and its time-optimal reference; the float's default scenario
/// on the MET Norway currents embedded in the library), written like a solve.
/// The demos run the paper's experiments ([`pwc::experiments`]): ODIN with the requested
/// sigma (default 2) and 10, the opposite-guesses check and an optional sweep; the float with the
/// requested sigma (default 8, the paper's), the initial-guess experiment (10 switchings) and an
/// optional sweep (aimed at the reference's final state and at the goal). The headline solve is
/// report.json; everything else is its `experiment` key and experiment.json.
fn run_demo(
    files: &mut OutputBatch,
    which: Demo,
    sweep_sigmas: &[usize],
    args: &SolveArgs,
) -> Result<()> {
    let pb = progress_bar(
        args.quiet,
        &format!(
            "demo {}",
            match which {
                Demo::Odin => "odin",
                Demo::Float => "float",
            }
        ),
    );
    let log = |m: &str| pb.set_message(m.to_string());
    let progress = progress_fn(&pb);
    let (name, problem, sol, mut report, extra_files, experiment, sweep_rows): (
        String,
        PwcProblem,
        Solution,
        Report,
        FileWriter,
        serde_json::Value,
        Vec<pwc::experiments::SweepRow>,
    );
    match which {
        Demo::Odin => {
            let sigma = args.switchings.unwrap_or(2);
            let sigmas: Vec<usize> = if sigma == 10 {
                vec![10]
            } else {
                vec![sigma, 10]
            };
            let e = pwc::experiments::odin(
                pwc::models::odin::Odin::default(),
                &sigmas,
                sweep_sigmas,
                true,
                &pwc::experiments::odin_settings(),
                &log,
                &progress,
            );
            pb.finish_and_clear();
            let e = e.context("demo odin")?;
            experiment = pwc::experiments::odin_summary(&e);
            sweep_rows = e.sweep.clone();
            let mut solves = e.solves.into_iter();
            let (p, s, r) = solves.next().context("demo odin: no solve")?;
            name = "odin".into();
            (problem, sol, report) = (p, s, r);
            let odin = e.odin;
            let (pp, ss) = (problem.clone(), sol.clone());
            extra_files = Box::new(move |files: &mut OutputBatch, dir: &Path| {
                write_solution_files(files, &odin, &pp, &ss, dir)?;
                pwc::kinds::forces_plot(files, &odin, &pp, &ss, dir)
            });
        }
        Demo::Float => {
            let sigma = args.switchings.unwrap_or(8);
            let e = pwc::experiments::float(
                pwc::planner::FloatScenario::default(),
                pwc::assets::arctic20()?,
                sigma,
                sweep_sigmas,
                Some(10),
                &SolveSettings::default(),
                &log,
                &progress,
            );
            pb.finish_and_clear();
            let e = e.context("demo float")?;
            experiment = pwc::experiments::float_summary(&e);
            sweep_rows = e.sweep_goal.clone();
            name = "float".into();
            (problem, sol, report) = (e.problem, e.solution, e.report);
            let (float, sc) = (e.float, e.scenario);
            let (pp, ss) = (problem.clone(), sol.clone());
            extra_files = Box::new(move |files: &mut OutputBatch, dir: &Path| {
                write_solution_files(files, &float, &pp, &ss, dir)?;
                pwc::kinds::float_map(
                    files,
                    &float,
                    Some(sc.start_lonlat),
                    Some(sc.goal_lonlat),
                    sc.tolerance_m,
                    &ss,
                    dir,
                )
            });
        }
    }
    report.extra.insert("experiment".into(), experiment.clone());
    let value = serde_json::to_value(&report).context("serialising the report")?;
    if let Some(dir) = &args.out {
        ensure_dir(dir)?;
        extra_files(files, dir)?;
        files.write_json(&dir.join("experiment.json"), &experiment)?;
        if !sweep_rows.is_empty() {
            let sigmas: Vec<usize> = sweep_rows.iter().map(|r| r.switchings).collect();
            let err: Vec<f64> = sweep_rows
                .iter()
                .map(|r| r.miss_m.unwrap_or(r.final_error_norm))
                .collect();
            let b1: Vec<f64> = sweep_rows.iter().map(|r| r.bound_theorem1).collect();
            let label = if name == "float" {
                "miss to the goal [m]"
            } else {
                "final error"
            };
            plot::sweep_plot(
                files,
                &dir.join("sweep"),
                &format!("{name}: final error against the number of switchings"),
                label,
                &sigmas,
                &[(label, &err), ("bound eq. (3)", &b1)],
            )?;
        }
    }
    if !args.quiet {
        note(&pwc::experiments::summary_text(&experiment));
    }
    write_report(files, &value, args.out.as_deref(), args.json.as_deref())?;
    let summary = format!(
        "demo {name}: sigma = {}, final error {:.4e} (bound eq. (3) {:.3e}, eq. (16) {:.3e}), horizon {}, {:.2} s{}",
        sol.pwc.sigma(),
        sol.final_error_norm,
        sol.bounds.bound_theorem1,
        sol.bounds.bound_eq16,
        fmt_duration(problem.horizon_s),
        sol.solve_seconds,
        args.out.as_ref().map(|d| format!(", outputs in {}", d.display())).unwrap_or_default()
    );
    let names: Vec<String> = report.control_names.clone();
    finish(
        args.quiet,
        args.out.as_deref(),
        args.json.as_deref(),
        &solution_text(&names, &sol),
        &summary,
    )?;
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
    files.write(
        &dir.join("trajectory.csv"),
        &trajectories_csv(model, grid, runs),
    )?;
    files.write(
        &dir.join("trajectory.nc"),
        &trajectories_nc(model, grid, runs, main)?,
    )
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

// ---------------------------------------------------------------------------------------------
// solve (and demo)

fn run_solve(files: &mut OutputBatch, p: &Problem, args: &SolveArgs) -> Result<()> {
    let sigma = p.sigma(args.switchings)?;
    if let Some(spec) = &p.ensemble {
        // Bad members are refused before the reference is computed.
        pwc::ensemble::members(p, spec)?;
        let (p, reference) = reference_of(p, args.quiet)?;
        let sigma = p.sigma(args.switchings)?;
        let problem = pwc_problem(&p, reference.signal.clone(), sigma)?;
        problem.validate(&p.model)?;
        let solvable = Some(sigma).filter(|&s| s <= optimize::MAX_SWITCHINGS);
        check_work(&p, reference.signal.values.len(), solvable, args.quiet)?;
        return run_ensemble_solve(files, &p, spec, &reference, problem, args);
    }
    let pb = progress_bar(args.quiet, &format!("solve sigma = {sigma}"));
    let solved = pwc::run::solve_problem(
        p,
        args.switchings,
        &|m: &str| pb.set_message(m.to_string()),
        &progress_fn(&pb),
    );
    pb.finish_and_clear();
    let solved =
        solved.with_context(|| format!("{}: solving with {sigma} switchings", p.file.display()))?;
    let value = solved.report_json();
    // Everything is computed: only now are files written.
    if let Some(dir) = &args.out {
        ensure_dir(dir)?;
        p.kind.plots(files, &solved.run(), dir)?;
        write_solution_files(
            files,
            &solved.problem.model,
            &solved.pwc_problem,
            &solved.solution,
            dir,
        )?;
    }
    write_report(files, &value, args.out.as_deref(), args.json.as_deref())?;
    let (p, sol) = (&solved.problem, &solved.solution);
    let details = solution_text(&p.control_names(), &sol);
    let summary = format!(
        "{}: sigma = {sigma}, final error {:.4e} (bound eq. (3) {:.3e}, eq. (16) {:.3e}), {} iterations, {:.2} s{}",
        p.model.name(),
        sol.final_error_norm,
        sol.bounds.bound_theorem1,
        sol.bounds.bound_eq16,
        sol.iterations,
        sol.solve_seconds,
        args.out.as_ref().map(|d| format!(", outputs in {}", d.display())).unwrap_or_default()
    );
    finish(
        args.quiet,
        args.out.as_deref(),
        args.json.as_deref(),
        &details,
        &summary,
    )?;
    Ok(())
}

fn solution_text(names: &[String], sol: &Solution) -> String {
    let mut s = format!(
        "switching times [s]: {}\n",
        fmt_vec(&sol.pwc.switching_times)
    );
    let knots = sol.pwc.knots();
    s.push_str(&format!(
        "{:>12} {:>12}  {}\n",
        "from [s]",
        "to [s]",
        names.join(", ")
    ));
    for (i, v) in sol.pwc.values.iter().enumerate() {
        s.push_str(&format!(
            "{:>12.6} {:>12.6}  {}\n",
            knots[i],
            knots[i + 1],
            fmt_vec(v)
        ));
    }
    s.push_str(&format!(
        "final state:           {}\n",
        fmt_vec(&sol.final_state)
    ));
    s.push_str(&format!(
        "reference final state: {}\n",
        fmt_vec(&sol.reference_final_state)
    ));
    s.push_str(&format!(
        "final error:           {}",
        fmt_vec(&sol.final_error)
    ));
    s
}

fn write_solution_files<S: System + 'static>(
    files: &mut OutputBatch,
    model: &S,
    problem: &PwcProblem,
    sol: &Solution,
    dir: &Path,
) -> pwc::Result<()> {
    let names = model.control_names();
    let up = sol.pwc.to_signal(&names);
    let ur = problem.reference.truncate(problem.horizon_s);
    files.write(&dir.join("pwc.csv"), up.to_csv().as_bytes())?;
    files.write(&dir.join("reference.csv"), ur.to_csv().as_bytes())?;
    let mut knots = up.knots.clone();
    knots.extend_from_slice(&ur.knots);
    let grid = time_grid(problem.horizon_s, 500, &knots);
    let runs = [
        ("", &sol.trajectory, &up),
        ("ref_", &sol.reference_trajectory, &ur),
    ];
    write_trajectories(files, model, &grid, &runs, "pwc", dir)?;
    draw_comparison(
        files,
        model,
        &ur,
        Some((&up, &format!("PWC, sigma = {}", sol.pwc.sigma()))),
        &sol.reference_trajectory,
        Some(&sol.trajectory),
        &grid,
        dir,
    )?;
    plot::bound_plot(
        files,
        &dir.join("bound"),
        &format!(
            "{}: Theorem-1 bound and actual error, sigma = {}",
            model.name(),
            sol.pwc.sigma()
        ),
        &format!("|x~(t) - x*(t)|, {}-norm", problem.norm.label()),
        &sol.theorem1.t,
        &sol.theorem1.bound,
        &sol.theorem1.actual,
    )?;
    Ok(())
}

/// controls.svg/png (reference and PWC per channel) and states.svg/png.
#[allow(clippy::too_many_arguments)] // the batch, the folder and six parts of the comparison
fn draw_comparison<S: System>(
    files: &mut OutputBatch,
    model: &S,
    ur: &Signal,
    up: Option<(&Signal, &str)>,
    xr: &Trajectory,
    xp: Option<&Trajectory>,
    grid: &[f64],
    dir: &Path,
) -> pwc::Result<()> {
    let channels: Vec<String> = model.controls().iter().map(with_unit).collect();
    let states: Vec<String> = model.states().iter().map(with_unit).collect();
    let name = model.name();
    plot::controls_plot(
        files,
        &dir.join("controls"),
        &format!("{name}: controls"),
        &channels,
        (&ur.knots, &ur.values),
        up.map(|(s, _)| (s.knots.as_slice(), s.values.as_slice())),
        up.map(|(_, l)| l).unwrap_or("PWC"),
    )?;
    let xr_g = xr.sample_grid(grid);
    let xp_g = xp.map(|x| x.sample_grid(grid));
    let mut runs: Vec<(&str, &[Vec<f64>])> = vec![("reference u*", &xr_g)];
    if let (Some(g), Some((_, l))) = (&xp_g, up) {
        runs.push((l, g));
    }
    plot::states_plot(
        files,
        &dir.join("states"),
        &format!("{name}: states"),
        &states,
        grid,
        &runs,
    )?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// reference

fn run_reference(
    files: &mut OutputBatch,
    p: &Problem,
    out: Option<&Path>,
    json_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let clock = Instant::now();
    let (p, reference) = reference_of(p, quiet)?;
    let p = &p;
    let ur = reference.signal.clone();
    check_work(p, ur.values.len(), None, quiet)?;
    let settings = settings_of(p);
    let method = settings.method_for(p.horizon_s);
    let xr = integrate(&p.model, &p.x0, &ur, p.horizon_s, method).map_err(|e| blame_expr(p, e))?;
    let switchings = ur.switchings(&p.lower, &p.upper);
    let states = p.model.states();
    let controls = p.model.controls();
    let report = json!({
        "model": p.model.name(),
        "horizon_s": p.horizon_s,
        "control_names": controls.iter().map(|q| q.name.clone()).collect::<Vec<_>>(),
        "control_units": controls.iter().map(|q| q.unit.clone()).collect::<Vec<_>>(),
        "state_names": states.iter().map(|q| q.name.clone()).collect::<Vec<_>>(),
        "state_units": states.iter().map(|q| q.unit.clone()).collect::<Vec<_>>(),
        "x0": p.x0,
        "reference_final_state": xr.final_state(),
        "reference_switchings": switchings,
        "reference_switching_count": switchings.len(),
        "reference_knots_s": ur.knots,
        "reference_values": ur.values,
        "seconds": clock.elapsed().as_secs_f64(),
    });
    if let Some(dir) = out {
        ensure_dir(dir)?;
        files.write(&dir.join("reference.csv"), ur.to_csv().as_bytes())?;
        let grid = time_grid(p.horizon_s, 500, &ur.knots);
        write_trajectories(files, &p.model, &grid, &[("", &xr, &ur)], "reference", dir)?;
        draw_comparison(files, &p.model, &ur, None, &xr, None, &grid, dir)?;
    }
    write_report(files, &report, out, json_out)?;
    let details = format!(
        "reference final state: {}\nreference switchings ({}): {}",
        fmt_vec(xr.final_state()),
        switchings.len(),
        fmt_vec(&switchings)
    );
    let summary = format!(
        "{}: reference with {} pieces, {} switchings, final state {}",
        p.model.name(),
        ur.values.len(),
        switchings.len(),
        fmt_vec(xr.final_state())
    );
    finish(quiet, out, json_out, &details, &summary)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// simulate

fn run_simulate(
    files: &mut OutputBatch,
    p: &Problem,
    control: &Path,
    out: Option<&Path>,
    json_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let clock = Instant::now();
    let (p, reference) = match &p.reference {
        Some(_) => {
            let (q, r) = reference_of(p, quiet)?;
            (q, Some(r))
        }
        None => (p.clone(), None),
    };
    let p = &p;
    let signal = p.read_control_csv(control, "--control")?;
    let pwc = Pwc::from_signal(&signal).map_err(|e| match e {
        Error::Input { field, message } => {
            Error::input(format!("--control {}: {field}", control.display()), message)
        }
        e => e,
    })?;
    let pieces = signal.values.len() + reference.as_ref().map_or(0, |r| r.signal.values.len());
    let evaluated = reference
        .as_ref()
        .map(|_| pwc.sigma())
        .filter(|&s| s <= optimize::MAX_SWITCHINGS);
    check_work(p, pieces, evaluated, quiet)?;
    let settings = settings_of(p);
    let method = settings.method_for(p.horizon_s);
    let xp =
        integrate(&p.model, &p.x0, &signal, p.horizon_s, method).map_err(|e| blame_expr(p, e))?;
    let names = p.control_names();
    let up = pwc.to_signal(&names);
    let value = match &p.reference {
        None if p.ensemble.is_some() => {
            return Err(Error::input(
                "reference",
                "missing: simulating an [ensemble] compares every member with its aim, which needs the [reference] section",
            )
            .into())
        }
        None => {
            // No reference: the final state only.
            let states = p.model.states();
            json!({
                "model": p.model.name(),
                "horizon_s": p.horizon_s,
                "switchings": pwc.sigma(),
                "switching_times_s": pwc.switching_times,
                "values": pwc.values,
                "control_names": names,
                "state_names": states.iter().map(|q| q.name.clone()).collect::<Vec<_>>(),
                "x0": p.x0,
                "final_state": xp.final_state(),
            })
        }
        Some(_) => {
            let reference = reference.expect("computed above");
            let ur = reference.signal.clone();
            let problem = pwc_problem(p, ur.clone(), pwc.sigma())?;
            // The given control evaluated (trajectories, errors, bounds), not optimised.
            let mut sol = optimize::evaluate(&p.model, &problem, &pwc, &settings)
                .map_err(|e| blame_expr(p, e))?;
            sol.best_start = "given control".into();
            sol.solve_seconds = clock.elapsed().as_secs_f64();
            let mut report = build_report(&p.model, &problem, &sol);
            report
                .extra
                .insert("control_file".into(), json!(control.display().to_string()));
            let ensemble = match &p.ensemble {
                None => None,
                Some(spec) => Some(ensemble_evaluation(p, spec, &problem, &pwc, &settings)?),
            };
            if let Some(dir) = out {
                ensure_dir(dir)?;
            }
            if let Some(e) = &ensemble {
                report.extra.insert("ensemble".into(), e.block.clone());
                if let Some(dir) = out {
                    ensemble_plots(files, p, e, dir)?;
                }
            }
            model_extras(files, p, &reference, &problem, &sol, &mut report, out)?;
            if let Some(dir) = out {
                write_solution_files(files, &p.model, &problem, &sol, dir)?;
            }
            let v = serde_json::to_value(&report).context("serialising the report")?;
            write_report(files, &v, out, json_out)?;
            let summary = format!("{}: given control with {} switchings, final error {:.4e} (bound eq. (3) {:.3e}, eq. (16) {:.3e})", p.model.name(), pwc.sigma(), sol.final_error_norm, sol.bounds.bound_theorem1, sol.bounds.bound_eq16);
            let details = solution_text(&p.control_names(), &sol);
            finish(quiet, out, json_out, &details, &summary)?;
            return Ok(());
        }
    };
    if let Some(dir) = out {
        ensure_dir(dir)?;
        let grid = time_grid(p.horizon_s, 500, &up.knots);
        write_trajectories(files, &p.model, &grid, &[("", &xp, &up)], "simulated", dir)?;
    }
    write_report(files, &value, out, json_out)?;
    let summary = format!(
        "{}: given control with {} switchings, final state {}",
        p.model.name(),
        pwc.sigma(),
        fmt_vec(xp.final_state())
    );
    finish(quiet, out, json_out, "", &summary)?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// ensembles

/// The problems of `pwc demo odin|float --ensemble`: examples/odin_ensemble.toml and
/// examples/float_ensemble.toml, embedded in the binary.
fn ensemble_demo_problem(which: Demo) -> pwc::Result<Problem> {
    let (text, name) = match which {
        Demo::Odin => (
            include_str!("../examples/odin_ensemble.toml"),
            "demo odin --ensemble (examples/odin_ensemble.toml)",
        ),
        Demo::Float => (
            include_str!("../examples/float_ensemble.toml"),
            "demo float --ensemble (examples/float_ensemble.toml)",
        ),
    };
    Problem::from_str(text, name, Path::new("."))
}

/// An ensemble and one or two schedules evaluated on it: the report block and what the plots need.
struct EnsembleRun {
    members: Vec<pwc::ensemble::Member<AnyModel>>,
    block: Value,
    robust: pwc::ensemble::Evaluation,
    nominal: Option<pwc::ensemble::Evaluation>,
    robust_errors: Vec<f64>,
    nominal_errors: Option<Vec<f64>>,
}

/// The errors per member as the report counts them (miss in m for the float aimed at its goal).
fn block_errors(block: &Value, key: Option<&str>) -> Vec<f64> {
    let b = match key {
        Some(k) => &block[k],
        None => block,
    };
    let goal = block["target"] == "goal";
    b["members"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|m| {
                    let v = if goal && m.get("miss_m").is_some() {
                        &m["miss_m"]
                    } else {
                        &m["final_error_norm"]
                    };
                    v.as_f64().unwrap_or(f64::NAN)
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The problem as the nominal member sees it (its x0, aim and weights) and a `Problem` whose
/// model is that member (for the float's report keys and map).
fn nominal_view(
    p: &Problem,
    problem: &PwcProblem,
    mb: &pwc::ensemble::Member<AnyModel>,
) -> (Problem, PwcProblem) {
    let mut np = problem.clone();
    if let Some(x0) = &mb.x0 {
        np.x0 = x0.clone();
    }
    if let Some(t) = &mb.target {
        np.target = Some(t.clone());
    }
    let mut q = p.clone();
    q.model = mb.model.clone();
    q.x0 = np.x0.clone();
    (q, np)
}

/// `pwc simulate` with an [ensemble]: the given schedule on every member.
fn ensemble_evaluation(
    p: &Problem,
    spec: &pwc::ensemble::EnsembleSpec,
    problem: &PwcProblem,
    pwc: &Pwc,
    settings: &SolveSettings,
) -> pwc::Result<EnsembleRun> {
    let (members, infos, nominal) = pwc::ensemble::members(p, spec)?;
    let ep = pwc::ensemble::EnsembleProblem {
        base: problem.clone(),
        objective: p.ensemble_objective,
        nominal,
    };
    let (ev, _) = pwc::ensemble::evaluate_ensemble(&members, &ep, pwc, settings)
        .map_err(|e| blame_expr(p, e))?;
    let (block, _, _) =
        pwc::ensemble::report_block(p, &members, &infos, p.ensemble_objective, &ev, None)?;
    Ok(EnsembleRun {
        robust_errors: block_errors(&block, None),
        nominal_errors: None,
        members,
        block,
        robust: ev,
        nominal: None,
    })
}

/// `pwc solve` with an [ensemble]: one schedule for every member (`objective.ensemble`), with
/// the nominal member's own schedule evaluated on every member beside it.
fn run_ensemble_solve(
    files: &mut OutputBatch,
    p: &Problem,
    spec: &pwc::ensemble::EnsembleSpec,
    reference: &Reference,
    problem: PwcProblem,
    args: &SolveArgs,
) -> Result<()> {
    let (members, infos, nominal) = pwc::ensemble::members(p, spec)?;
    let ep = pwc::ensemble::EnsembleProblem {
        base: problem.clone(),
        objective: p.ensemble_objective,
        nominal,
    };
    let settings = settings_of(p);
    let pb = progress_bar(
        args.quiet,
        &format!(
            "ensemble of {} ({}), sigma = {}",
            members.len(),
            p.ensemble_objective.label(),
            problem.sigma
        ),
    );
    let sol = pwc::ensemble::solve_ensemble(&members, &ep, &settings, &progress_fn(&pb))
        .map_err(|e| blame_expr(p, e));
    pb.finish_and_clear();
    let sol = sol.with_context(|| {
        format!(
            "{}: solving the ensemble with {} switchings",
            p.file.display(),
            problem.sigma
        )
    })?;
    let (q, np) = nominal_view(p, &problem, &members[nominal]);
    let mut report = build_report(&members[nominal].model, &np, &sol.on_nominal);
    report.starts = sol.starts.clone();
    report.best_start = sol.best_start.clone();
    report.iterations = sol.iterations;
    report.solve_seconds = sol.solve_seconds;
    report.phase_seconds = sol
        .phase_seconds
        .iter()
        .map(|(k, v)| (k.clone(), json!(v)))
        .collect();
    let (block, rs, ns) = pwc::ensemble::report_block(
        p,
        &members,
        &infos,
        p.ensemble_objective,
        &sol.robust,
        Some((&sol.nominal, nominal)),
    )?;
    if let Some(dir) = &args.out {
        ensure_dir(dir)?;
    }
    model_extras(
        files,
        &q,
        reference,
        &np,
        &sol.on_nominal,
        &mut report,
        args.out.as_deref(),
    )?;
    report.extra.insert("ensemble".into(), block.clone());
    let value = serde_json::to_value(&report).context("serialising the report")?;
    let run = EnsembleRun {
        robust_errors: block_errors(&block, None),
        nominal_errors: Some(block_errors(&block, Some("nominal"))),
        members,
        block,
        robust: sol.robust.clone(),
        nominal: Some(sol.nominal.clone()),
    };
    if let Some(dir) = &args.out {
        write_solution_files(
            files,
            &run.members[nominal].model,
            &np,
            &sol.on_nominal,
            dir,
        )?;
        ensemble_plots(files, p, &run, dir)?;
    }
    write_report(files, &value, args.out.as_deref(), args.json.as_deref())?;
    let unit = if p.target == TargetSpec::Goal {
        " m"
    } else {
        ""
    };
    let ns = ns.expect("a nominal schedule was given");
    let summary = format!(
        "{} ensemble of {} members, objective {}: worst error {:.4e}{unit} (member '{}'), mean {:.4e}{unit}, p90 {:.4e}{unit}; the nominal schedule alone: worst {:.4e}{unit}, mean {:.4e}{unit}; sigma = {}, {:.2} s{}",
        p.model.name(),
        run.members.len(),
        p.ensemble_objective.label(),
        rs.worst_error,
        run.members[rs.worst_member].label,
        rs.mean_error,
        rs.p90_error,
        ns.worst_error,
        ns.mean_error,
        problem.sigma,
        sol.solve_seconds,
        args.out.as_ref().map(|d| format!(", outputs in {}", d.display())).unwrap_or_default()
    );
    finish(
        args.quiet,
        args.out.as_deref(),
        args.json.as_deref(),
        &solution_text(&p.control_names(), &sol.on_nominal),
        &summary,
    )?;
    Ok(())
}

/// ensemble_errors.svg/png (every member's error under the ensemble schedule and the nominal
/// one) and, for the float, ensemble_tracks.svg/png (every member's track under both, on the map).
fn ensemble_plots(
    files: &mut OutputBatch,
    p: &Problem,
    run: &EnsembleRun,
    dir: &Path,
) -> pwc::Result<()> {
    let x: Vec<f64> = (0..run.members.len()).map(|i| i as f64).collect();
    let objective = p.ensemble_objective.label();
    let mut series = vec![plot::Series::line(
        format!("ensemble schedule ({objective})"),
        x.clone(),
        run.robust_errors.clone(),
    )
    .with_style(plot::Style::Points)];
    if let Some(ne) = &run.nominal_errors {
        series.push(
            plot::Series::line("nominal member's schedule", x.clone(), ne.clone())
                .with_style(plot::Style::Points),
        );
    }
    let y_label = if p.target == TargetSpec::Goal {
        "miss to the goal [m]"
    } else {
        "final error ||W (x(T) - aim)||"
    };
    plot::save_figure(
        files,
        &plot::Figure::new(
            format!("{}: error per ensemble member", p.model.name()),
            "member",
            vec![plot::Panel {
                y_label: y_label.into(),
                series,
                log_y: false,
            }],
        ),
        &dir.join("ensemble_errors"),
    )?;
    if run.members[0]
        .model
        .metres_per_state_unit([0.0, 0.0])
        .is_none()
    {
        return Ok(());
    }
    let mut tracks = vec![];
    let mut add = |ev: &pwc::ensemble::Evaluation, name: &str, color: usize| -> pwc::Result<()> {
        for (i, (mb, o)) in run.members.iter().zip(&ev.members).enumerate() {
            let (mut lon, mut lat) = (vec![], vec![]);
            for xs in &o.trajectory.x {
                if let Some(ll) = mb.model.lonlat_of_state(xs) {
                    let ll = ll?;
                    lon.push(ll[0]);
                    lat.push(ll[1]);
                }
            }
            let label = if i == 0 {
                format!("{name} ({} members)", run.members.len())
            } else {
                String::new()
            };
            tracks.push(plot::Series::line(label, lon, lat).with_color(color));
        }
        Ok(())
    };
    if let Some(nev) = &run.nominal {
        add(nev, "nominal member's schedule", 1)?;
    }
    add(&run.robust, &format!("ensemble schedule ({objective})"), 0)?;
    let mut markers = vec![];
    let mut ellipses = vec![];
    if let Some(s) = &p.start {
        markers.push(plot::Marker {
            label: "start".into(),
            x: s[0],
            y: s[1],
        });
    }
    if let Some(g) = &p.goal {
        markers.push(plot::Marker {
            label: "goal".into(),
            x: g[0],
            y: g[1],
        });
        let tol = p.tolerance_m.unwrap_or(400.0);
        ellipses.push(plot::Ellipse {
            label: format!("tolerance {tol:.0} m"),
            cx: g[0],
            cy: g[1],
            rx: tol / (111_320.0 * g[1].to_radians().cos()),
            ry: tol / 110_540.0,
        });
    }
    plot::track_plot(
        files,
        &dir.join("ensemble_tracks"),
        "float: every member's track",
        "lon [deg E]",
        "lat [deg N]",
        tracks,
        markers,
        ellipses,
    )?;
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// sweep

fn run_sweep(
    files: &mut OutputBatch,
    p: &Problem,
    sigmas: &[usize],
    out: Option<&Path>,
    json_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    for &s in sigmas {
        p.sigma(Some(s))?;
    }
    let (p, reference) = reference_of(p, quiet)?;
    let p = &p;
    for &s in sigmas {
        p.sigma(Some(s))?;
    }
    let problem = pwc_problem(p, reference.signal.clone(), sigmas[0])?;
    problem.validate(&p.model)?;
    let largest = sigmas.iter().copied().max().unwrap_or(0);
    let solvable = Some(largest).filter(|&s| s <= optimize::MAX_SWITCHINGS);
    check_work(p, reference.signal.values.len(), solvable, quiet)?;
    let settings = settings_of(p);
    let pb = progress_bar(quiet, "sweep");
    pb.set_length(sigmas.len() as u64);
    let results: Vec<(usize, pwc::Result<Solution>)> =
        optimize::sweep(&p.model, &problem, sigmas, &settings, &progress_fn(&pb))
            .into_iter()
            .map(|(s, r)| (s, r.map_err(|e| blame_expr(p, e))))
            .collect();
    pb.finish_and_clear();

    let mut table = format!(
        "{:>6} {:>14} {:>14} {:>14} {:>10}\n",
        "sigma", "final error", "bound (3)", "bound (16)", "seconds"
    );
    let csv_header: Vec<String> = [
        "sigma",
        "final_error_norm",
        "bound_theorem1",
        "bound_eq16",
        "solve_seconds",
        "iterations",
        "error",
    ]
    .map(String::from)
    .to_vec();
    let mut csv_rows: Vec<Vec<String>> = vec![];
    let mut reports = vec![];
    let (mut ok_s, mut err_v, mut b1, mut b16) = (vec![], vec![], vec![], vec![]);
    let mut failed = vec![];
    for (s, r) in &results {
        match r {
            Ok(sol) => {
                table.push_str(&format!(
                    "{s:>6} {:>14.6e} {:>14.6e} {:>14.6e} {:>10.2}\n",
                    sol.final_error_norm,
                    sol.bounds.bound_theorem1,
                    sol.bounds.bound_eq16,
                    sol.solve_seconds
                ));
                csv_rows.push(vec![
                    s.to_string(),
                    format!("{:?}", sol.final_error_norm),
                    format!("{:?}", sol.bounds.bound_theorem1),
                    format!("{:?}", sol.bounds.bound_eq16),
                    format!("{:?}", sol.solve_seconds),
                    sol.iterations.to_string(),
                    String::new(),
                ]);
                let pr = PwcProblem {
                    sigma: *s,
                    ..problem.clone()
                };
                let mut report = build_report(&p.model, &pr, sol);
                model_extras(files, p, &reference, &pr, sol, &mut report, None)?;
                reports.push(serde_json::to_value(&report).context("serialising a report")?);
                ok_s.push(*s);
                err_v.push(sol.final_error_norm);
                b1.push(sol.bounds.bound_theorem1);
                b16.push(sol.bounds.bound_eq16);
            }
            Err(e) => {
                table.push_str(&format!("{s:>6}  failed: {e}\n"));
                let mut row = vec![String::new(); 7];
                row[0] = s.to_string();
                row[6] = e.to_string();
                csv_rows.push(row);
                failed.push((*s, e.clone()));
            }
        }
    }
    let value = json!({
        "model": p.model.name(),
        "horizon_s": p.horizon_s,
        "switchings": results.iter().map(|(s, _)| *s).collect::<Vec<_>>(),
        "results": reports,
        "failed": failed.iter().map(|(s, e)| json!({"switchings": s, "error": e.to_string()})).collect::<Vec<_>>(),
    });
    if let Some(dir) = out {
        ensure_dir(dir)?;
        files.write(&dir.join("sweep.csv"), &csv_table(&csv_header, &csv_rows))?;
        files.write_json(&dir.join("sweep.json"), &value)?;
        if !ok_s.is_empty() {
            plot::sweep_plot(
                files,
                &dir.join("sweep"),
                &format!(
                    "{}: final error against the number of switchings",
                    p.model.name()
                ),
                "final error |x~(T) - x*(T)|",
                &ok_s,
                &[
                    ("final error", &err_v),
                    ("bound eq. (3)", &b1),
                    ("bound eq. (16)", &b16),
                ],
            )?;
        }
    }
    if let Some(j) = json_out {
        files.write_json(j, &value)?;
    }
    let best = ok_s
        .iter()
        .zip(&err_v)
        .min_by(|a, b| a.1.partial_cmp(b.1).unwrap());
    let summary = format!(
        "{}: sweep of {} counts, {} solved{}{}",
        p.model.name(),
        results.len(),
        ok_s.len(),
        best.map(|(s, e)| format!(", smallest final error {e:.4e} at sigma = {s}"))
            .unwrap_or_default(),
        out.map(|d| format!(", outputs in {}", d.display()))
            .unwrap_or_default()
    );
    if !quiet && !to_stdout(json_out) {
        print_stdout(&table)?;
    }
    finish(quiet, out, json_out, "", &summary)?;
    if let Some((s, e)) = failed.into_iter().next() {
        return Err(
            anyhow::Error::new(e).context(format!("sweep: the solve with {s} switchings failed"))
        );
    }
    Ok(())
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
                include_str!("../examples/odin.toml"),
                "demo odin (examples/odin.toml)",
            ),
            Demo::Float => (
                include_str!("../examples/float.toml"),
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
