//! The `pwc` command line (the contract is `docs/problem-file.md` and `docs/report.md`): a
//! module of the binary over the library's API (ripgrep's thin-binary layout), so `anyhow`
//! stays out of the library. This file holds the dispatch and the helpers the commands share
//! (the arguments are in `args`, the terminal output in `terminal`, the trajectory files in
//! `trajectories`); each command has its own file beside it (solve, simulate, reference, sweep,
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
//! ([`pwc::output`]), so a failed run leaves no report behind; a sweep in which some counts
//! failed writes the solved ones' results (and the failures) before it exits with the error.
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
use pwc::output::{csv_table, time_grid, trajectory_csv, OutputBatch};
use pwc::plot;
use pwc::problem::{Problem, Reference, TargetSpec};
use pwc::report::{build_report, Report};
use pwc::run::{pwc_problem, settings_of};
use pwc::signal::Signal;
use pwc::system::System;
use serde_json::{json, Value};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod args;
mod batch;
mod demo;
mod ensemble;
mod reference;
mod simulate;
mod solve;
mod sweep;
mod terminal;
mod trajectories;

use batch::*;
use demo::*;
use ensemble::*;
use reference::*;
use simulate::*;
use solve::*;
use sweep::*;
use terminal::*;
use trajectories::*;

pub use args::{parse_range, Cli, Command, Demo, SolveArgs, Switchings};
pub use terminal::note;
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
    let ran = run_command(cli, &mut files);
    conclude(files, ran)
}

/// A command's end: its outputs committed and its summaries said if it succeeded or failed
/// with complete outputs ([`AfterOutputs`], whose error it then returns); nothing written else.
fn conclude(files: OutputBatch, ran: Result<()>) -> Result<()> {
    let failed = match ran {
        Ok(()) => None,
        Err(e) => match e.downcast::<AfterOutputs>() {
            Ok(AfterOutputs(e)) => Some(e),
            Err(e) => return Err(e),
        },
    };
    // The summaries, which name the outputs, once these are there.
    let written = files.commit().and_then(|()| said_after_commit());
    match (written, failed) {
        (Ok(()), failed) => failed.map_or(Ok(()), Err),
        (Err(e), None) => Err(e.into()),
        (Err(e), Some(failed)) => {
            // Both are said: the command's own failure, then why its outputs are not there.
            note(&format!("error: {failed:#}\n"));
            Err(e.into())
        }
    }
}

/// A command's failure that comes with complete outputs, which are written before it exits with
/// the error: a sweep in which some counts failed (its files list them, `failed` in sweep.json
/// and the `error` column of sweep.csv) beside the counts that were solved.
#[derive(Debug)]
struct AfterOutputs(anyhow::Error);

impl std::fmt::Display for AfterOutputs {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:#}", self.0)
    }
}

impl std::error::Error for AfterOutputs {}

/// The problem file `path` loaded, with the files it reads protected from the command's
/// outputs ([`OutputBatch::protect`]) and the `targets` named on the command line checked
/// against them before any work.
fn load_protected(
    files: &mut OutputBatch,
    path: &Path,
    targets: &[Option<&Path>],
) -> Result<Problem> {
    files.protect(path);
    let p = Problem::load(path)?;
    for f in p.input_files() {
        files.protect(&f);
    }
    for t in targets.iter().flatten() {
        files.check_target(t)?;
    }
    Ok(p)
}

fn run_command(cli: Cli, files: &mut OutputBatch) -> Result<()> {
    match cli.command {
        Command::Demo {
            which,
            ensemble,
            args,
            ..
        } if ensemble => run_ensemble_demo(files, which, &args),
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
            let p = load_protected(files, &problem, &[args.json.as_deref()])?;
            run_solve(files, &p, &args)
        }
        Command::Reference {
            problem,
            out,
            json,
            quiet,
        } => {
            let p = load_protected(files, &problem, &[json.as_deref()])?;
            run_reference(files, &p, out.as_deref(), json.as_deref(), quiet)
        }
        Command::Simulate {
            problem,
            control,
            json,
            out,
            quiet,
        } => {
            files.protect(&control);
            let p = load_protected(files, &problem, &[json.as_deref()])?;
            run_simulate(files, &p, &control, out.as_deref(), json.as_deref(), quiet)
        }
        Command::Sweep {
            problem,
            switchings,
            out,
            json,
            quiet,
        } => {
            let p = load_protected(files, &problem, &[json.as_deref()])?;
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
        } => {
            if let Some(m) = &manifest {
                files.protect(m);
            }
            run_batch(
                files,
                manifest.as_deref(),
                &merge,
                out.as_deref(),
                (shard.as_deref(), shard_count),
                jsonl.as_deref(),
                quiet,
            )
        }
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
    let pb = progress_bar(quiet, "reference");
    let r = pwc::run::reference_of(p, &log_fn(&pb, quiet));
    pb.finish_and_clear();
    Ok(r?)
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

    /// A failure with complete outputs writes them and returns its own error (exit code
    /// included); any other failure writes nothing.
    #[test]
    fn outputs_are_written_before_a_failure_that_comes_with_them() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
        let solve_failed = || anyhow::Error::new(Error::Solve("no progress".into()));
        let mut files = OutputBatch::new();
        files.write(&a, b"sigma\n1\n").unwrap();
        let e = conclude(files, Err(AfterOutputs(solve_failed()).into())).unwrap_err();
        assert_eq!(std::fs::read(&a).unwrap(), b"sigma\n1\n");
        assert_eq!(
            (exit_code(&e), e.to_string()),
            (1, "solve failed: no progress".into())
        );
        let mut files = OutputBatch::new();
        files.write(&b, b"sigma\n1\n").unwrap();
        let e = conclude(files, Err(solve_failed())).unwrap_err();
        assert!(
            !b.exists() && std::fs::read_dir(dir.path()).unwrap().count() == 1,
            "{e}"
        );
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
