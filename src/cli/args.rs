//! The command line's definition (clap): the commands, their options and their help texts; and
//! the switching-count ranges of `--switchings` and `--sweep`.

use super::*;

pub(super) const ABOUT: &str =
    "Piecewise-constant controls with few switchings that track a reference control";

pub(super) const LONG_ABOUT: &str = "\
Computes a piecewise-constant (PWC) control with a given number of switchings whose final state \
is as close as possible to that of a reference control u* which no actuator can follow, with \
the error bounds of Theorem 1 (eq. 3) and eq. (16) of \"Reducing Actuator Switchings for \
Motion Control of Autonomous Underwater Vehicles\".

A problem is a TOML file with the sections [model], [problem], [control], [reference], \
[objective] and optionally [solver]; see examples/*.toml.";

pub(super) const EXAMPLES: &str = "\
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
    /// Number of switchings (interior switching instants), or `auto` (pwc solve only; a demo
    /// takes a count): the fewest that meet the tolerance (float: problem.tolerance_m; others:
    /// [objective] tolerance); overrides problem.switchings.
    #[arg(long, value_name = "N|auto", value_parser = parse_switchings)]
    pub switchings: Option<Switchings>,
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

/// `--switchings`: a count or `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Switchings {
    Count(usize),
    Auto,
}

fn parse_switchings(s: &str) -> std::result::Result<Switchings, String> {
    match s.trim() {
        "auto" => Ok(Switchings::Auto),
        n => n
            .parse()
            .map(Switchings::Count)
            .map_err(|_| format!("'{s}' is not a number of switchings (0 or more) or \"auto\"")),
    }
}

impl SolveArgs {
    /// The count given on the command line, if any (`auto` is none).
    pub fn count(&self) -> Option<usize> {
        match self.switchings {
            Some(Switchings::Count(n)) => Some(n),
            _ => None,
        }
    }

    /// The problem with `--switchings` applied: `auto` replaces the file's count.
    pub fn apply(&self, p: &Problem) -> Problem {
        let mut q = p.clone();
        if self.switchings == Some(Switchings::Auto) {
            q.switchings = None;
            q.switchings_auto = true;
        }
        q
    }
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
