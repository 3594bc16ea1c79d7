//! The paper's two applications end to end (Section IV), as library functions that the
//! `pwc demo` commands, the benchmarks and the tests share.
//!
//! - [`odin`]: ODIN (Section IV.A): the time-optimal reference, PWC controls with a few
//!   switchings at the reference's minimum time, a sweep over sigma, and the paper's claim that
//!   "opposite" initial guesses (zero thrust, full thrust) end within about 9.3% of each other.
//! - [`float`]: the profiling float (Section IV.B): the planner's reference, a PWC depth
//!   schedule, a sweep over sigma (aimed at the reference's final state as in the paper, and at the
//!   goal itself to find the fewest switchings that reach 400, 200 and 100 m), and the paper's
//!   initial-guess experiment (the evenly sampled reference against the eq. (19) guess).

use crate::error::Result;
use crate::integrate::Method;
use crate::models::float::Float;
use crate::models::odin::Odin;
use crate::ocean::OceanModel;
use crate::optimize::{solve, sweep, Progress, PwcProblem, Solution, SolveSettings};
use crate::planner::{FloatReference, FloatScenario};
use crate::reference::time_optimal::{odin_paper_reference, TimeOptimal, ODIN_PAPER_TIME_S};
use crate::report::{build_report, Report};
use serde_json::{json, Value};

/// One row of a sweep over the number of switchings.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SweepRow {
    pub switchings: usize,
    /// Euclidean final-state error against the aim (reference final state or goal).
    pub final_error_norm: f64,
    /// For the float: distance (m) from the final position to the goal.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub miss_m: Option<f64>,
    pub bound_theorem1: f64,
    pub bound_eq16: f64,
    /// Eq. (16) from the reference alone, before solving ([`crate::bound::apriori`]; NaN if it
    /// failed).
    pub bound_eq16_apriori: f64,
    pub solve_seconds: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

fn sweep_rows<S: crate::system::System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    sigmas: &[usize],
    settings: &SolveSettings,
    miss: &dyn Fn(&Solution) -> Option<f64>,
    progress: &(dyn Fn(Progress) + Sync),
) -> Vec<(SweepRow, Option<Solution>)> {
    let apriori = crate::optimize::sweep_apriori(sys, problem, sigmas, settings).ok();
    let apriori_of = |s: usize| {
        apriori
            .iter()
            .flatten()
            .find(|a| a.switchings == s)
            .map_or(f64::NAN, |a| a.bound)
    };
    sweep(sys, problem, sigmas, settings, progress)
        .into_iter()
        .map(|(s, r)| match r {
            Ok(sol) => (
                SweepRow {
                    switchings: s,
                    final_error_norm: sol.final_error_norm,
                    miss_m: miss(&sol),
                    bound_theorem1: sol.bounds.bound_theorem1,
                    bound_eq16: sol.bounds.bound_eq16,
                    bound_eq16_apriori: apriori_of(s),
                    solve_seconds: sol.solve_seconds,
                    error: None,
                },
                Some(sol),
            ),
            Err(e) => (
                SweepRow {
                    switchings: s,
                    final_error_norm: f64::NAN,
                    miss_m: None,
                    bound_theorem1: f64::NAN,
                    bound_eq16: f64::NAN,
                    bound_eq16_apriori: apriori_of(s),
                    solve_seconds: 0.0,
                    error: Some(e.to_string()),
                },
                None,
            ),
        })
        .collect()
}

/// What the paper's "opposite initial guesses" claim gives here.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OppositeGuesses {
    pub switchings: usize,
    /// Final error norm of the optimised control from zero thrust, and from full thrust.
    pub zero_final_error_norm: f64,
    pub full_final_error_norm: f64,
    /// |zero - full| / min(zero, full), in percent (the paper: 9.3%).
    pub relative_difference_percent: f64,
}

/// Everything `pwc demo odin` computes.
pub struct OdinExperiment {
    pub odin: Odin,
    pub reference: TimeOptimal,
    /// (problem, solution, report) for each requested sigma, the first one the headline.
    pub solves: Vec<(PwcProblem, Solution, Report)>,
    pub sweep: Vec<SweepRow>,
    pub opposite: Option<OppositeGuesses>,
}

/// Solver settings for ODIN: RK4 with 0.2 s steps (the final state agrees with 0.01 s steps to
/// about 1e-5 m).
pub fn odin_settings() -> SolveSettings {
    SolveSettings {
        method: Method::Rk4 { step_s: 0.2 },
        ..Default::default()
    }
}

/// Runs the ODIN experiment: the reference, one solve per `sigmas`, the sweep over
/// `sweep_sigmas` (empty: none) and, if `opposite`, the opposite-guesses check at `sigmas[0]`.
pub fn odin(
    odin: Odin,
    sigmas: &[usize],
    sweep_sigmas: &[usize],
    opposite: bool,
    settings: &SolveSettings,
    log: &(dyn Fn(&str) + Sync),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<OdinExperiment> {
    let reference = odin_paper_reference(&odin, None, &|s| log(s))?;
    log(&format!(
        "time-optimal reference: T* = {:.3} s (paper {ODIN_PAPER_TIME_S} s), {:.2} s",
        reference.t_min_s, reference.seconds
    ));
    let base = PwcProblem::new(
        &odin,
        vec![0.0; 12],
        reference.t_min_s,
        reference.signal.clone(),
        sigmas.first().copied().unwrap_or(2),
    );
    // Every count is refused or solvable before any solve (at T*: the grid is known now).
    crate::optimize::check_counts(&base, settings, sweep_sigmas)?;
    let mut solves = vec![];
    for &s in sigmas {
        let problem = PwcProblem {
            sigma: s,
            ..base.clone()
        };
        let sol = solve(&odin, &problem, settings, progress)?;
        log(&format!(
            "sigma = {s}: final error {:.4} in {:.2} s (best start {})",
            sol.final_error_norm, sol.solve_seconds, sol.best_start
        ));
        let mut report = build_report(&odin, &problem, &sol);
        report.extra = crate::kinds::odin_report_keys(&odin, Some(&reference), &sol);
        solves.push((problem, sol, report));
    }
    let sweep = if sweep_sigmas.is_empty() {
        vec![]
    } else {
        sweep_rows(&odin, &base, sweep_sigmas, settings, &|_| None, progress)
            .into_iter()
            .map(|(r, _)| r)
            .collect()
    };
    let opposite = if opposite && !sigmas.is_empty() {
        let problem = PwcProblem {
            sigma: sigmas[0],
            ..base.clone()
        };
        let one = |label: &str| -> Result<f64> {
            let st = SolveSettings {
                only_starts: vec![label.to_string()],
                keep: 1,
                ..settings.clone()
            };
            Ok(solve(&odin, &problem, &st, &|_| {})?.final_error_norm)
        };
        let (z, f) = (one("zero")?, one("full")?);
        Some(OppositeGuesses {
            switchings: sigmas[0],
            zero_final_error_norm: z,
            full_final_error_norm: f,
            relative_difference_percent: 100.0 * (z - f).abs() / z.min(f),
        })
    } else {
        None
    };
    Ok(OdinExperiment {
        odin,
        reference,
        solves,
        sweep,
        opposite,
    })
}

/// The paper's initial-guess experiment: the evenly sampled reference against eq. (19).
#[derive(Debug, Clone, serde::Serialize)]
pub struct GuessExperiment {
    pub switchings: usize,
    /// Miss (m) to the goal after optimising from each guess alone.
    pub sampled_reference_miss_m: f64,
    pub eq19_miss_m: f64,
    /// ... and the final-state error (m) against the reference's final state.
    pub sampled_reference_error_m: f64,
    pub eq19_error_m: f64,
}

/// Everything `pwc demo float` computes.
pub struct FloatExperiment {
    pub float: Float<OceanModel>,
    pub scenario: FloatScenario,
    pub reference: FloatReference,
    pub problem: PwcProblem,
    pub solution: Solution,
    pub report: Report,
    /// Aimed at the reference's final state (the paper) and at the goal.
    pub sweep_reference: Vec<SweepRow>,
    pub sweep_goal: Vec<SweepRow>,
    /// Fewest switchings whose schedule (aimed at the goal) ends within 400, 200, 100 m.
    pub fewest: Vec<(f64, Option<usize>)>,
    pub guesses: Option<GuessExperiment>,
}

/// Runs the float experiment on a scenario: planner reference, a solve with `sigma`, sweeps over
/// `sweep_sigmas` and the initial-guess experiment with `guess_sigma` switchings.
#[allow(clippy::too_many_arguments)]
pub fn float(
    scenario: FloatScenario,
    currents: OceanModel,
    sigma: usize,
    sweep_sigmas: &[usize],
    guess_sigma: Option<usize>,
    settings: &SolveSettings,
    log: &(dyn Fn(&str) + Sync),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<FloatExperiment> {
    let (float, reference) = crate::planner::build(&scenario, currents, &|s| log(s))?;
    log(&format!(
        "planner reference: {} switchings, miss {:.0} m",
        reference.switchings, reference.miss_m
    ));
    let x0 = float.state_of_lonlat(scenario.start_lonlat)?;
    let goal = float.state_of_lonlat(scenario.goal_lonlat)?;
    // A float needs time to change depth: each depth is held for at least the planner's
    // decision interval (1 h), so no schedule has pieces of seconds.
    let problem = PwcProblem {
        min_dwell_s: scenario.decision_interval_s,
        ..PwcProblem::new(
            &float,
            x0,
            scenario.horizon_s,
            reference.depths.clone(),
            sigma,
        )
    };
    crate::optimize::check_counts(&problem, settings, sweep_sigmas)?;
    let solution = solve(&float, &problem, settings, progress)?;
    let mut report = build_report(&float, &problem, &solution);
    report.extra = crate::kinds::float_report_keys(
        &float,
        Some(scenario.start_lonlat),
        Some(scenario.goal_lonlat),
        Some(scenario.tolerance_m),
        Some(&reference),
        &solution,
    )?;
    let miss = |s: &Solution| float.miss_m(&s.final_state, scenario.goal_lonlat).ok();
    let (sweep_reference, sweep_goal) = if sweep_sigmas.is_empty() {
        (vec![], vec![])
    } else {
        let r = sweep_rows(&float, &problem, sweep_sigmas, settings, &miss, progress)
            .into_iter()
            .map(|(r, _)| r)
            .collect();
        let aimed = PwcProblem {
            target: Some(goal.clone()),
            ..problem.clone()
        };
        let g = sweep_rows(&float, &aimed, sweep_sigmas, settings, &miss, progress)
            .into_iter()
            .map(|(r, _)| r)
            .collect();
        (r, g)
    };
    // Only known from the goal-aimed sweep.
    let fewest = if sweep_goal.is_empty() {
        &[][..]
    } else {
        &[400.0, 200.0, 100.0][..]
    }
    .iter()
    .map(|&d| {
        (
            d,
            sweep_goal
                .iter()
                .filter(|r: &&SweepRow| r.miss_m.is_some_and(|m| m <= d))
                .map(|r| r.switchings)
                .min(),
        )
    })
    .collect();
    let guesses = match guess_sigma {
        Some(gs) => {
            let p = PwcProblem {
                sigma: gs,
                ..problem.clone()
            };
            let one = |label: &str| -> Result<(f64, f64)> {
                let st = SolveSettings {
                    only_starts: vec![label.to_string()],
                    keep: 1,
                    ..settings.clone()
                };
                let s = solve(&float, &p, &st, &|_| {})?;
                Ok((miss(&s).unwrap_or(f64::NAN), s.final_error_norm))
            };
            let (nm, ne) = one("sampled-reference")?;
            let (em, ee) = one("eq19-even")?;
            Some(GuessExperiment {
                switchings: gs,
                sampled_reference_miss_m: nm,
                eq19_miss_m: em,
                sampled_reference_error_m: ne,
                eq19_error_m: ee,
            })
        }
        None => None,
    };
    Ok(FloatExperiment {
        float,
        scenario,
        reference,
        problem,
        solution,
        report,
        sweep_reference,
        sweep_goal,
        fewest,
        guesses,
    })
}

/// The ODIN experiment as JSON: the reference, each solve, the sweep and the opposite guesses.
pub fn odin_summary(e: &OdinExperiment) -> Value {
    json!({
        "reference": {
            "t_min_s": e.reference.t_min_s,
            "paper_t_min_s": ODIN_PAPER_TIME_S,
            "miss": e.reference.miss,
            "switchings": e.solves.first().map(|s| s.2.reference_switching_count),
            "seconds": e.reference.seconds,
        },
        "solves": e.solves.iter().map(|(_, s, r)| json!({
            "switchings": s.pwc.sigma(),
            "final_error_norm": s.final_error_norm,
            "final_error_paper_units": r.extra.get("final_error_paper_units"),
            "bound_theorem1": s.bounds.bound_theorem1,
            "bound_eq16": s.bounds.bound_eq16,
            "solve_seconds": s.solve_seconds,
            "best_start": s.best_start,
        })).collect::<Vec<_>>(),
        "sweep": e.sweep,
        "opposite_guesses": e.opposite,
    })
}

/// The float experiment as JSON: the reference, the solve, both sweeps, the fewest switchings
/// for 400/200/100 m and the initial-guess experiment.
pub fn float_summary(e: &FloatExperiment) -> Value {
    json!({
        "reference": {
            "switchings": e.reference.switchings,
            "miss_m": e.reference.miss_m,
            "final_lonlat": e.reference.final_lonlat,
        },
        "solve": {
            "switchings": e.solution.pwc.sigma(),
            "miss_m": e.report.extra.get("miss_m"),
            "final_error_m": e.solution.final_error_norm,
            "switching_ratio": e.solution.pwc.sigma() as f64 / e.reference.switchings.max(1) as f64,
            "solve_seconds": e.solution.solve_seconds,
        },
        "sweep_aimed_at_reference": e.sweep_reference,
        "sweep_aimed_at_goal": e.sweep_goal,
        "fewest_switchings": e.fewest.iter().map(|(d, s)| json!({"within_m": d, "switchings": s})).collect::<Vec<_>>(),
        "initial_guess_experiment": e.guesses,
    })
}

/// A few human-readable lines of an experiment summary (for stderr).
pub fn summary_text(v: &Value) -> String {
    let mut out = String::new();
    if let Some(solves) = v["solves"].as_array() {
        out += &format!(
            "reference: T* = {:.3} s (paper {} s)\n",
            v["reference"]["t_min_s"].as_f64().unwrap_or(f64::NAN),
            ODIN_PAPER_TIME_S
        );
        for s in solves {
            let u = &s["final_error_paper_units"];
            out += &format!(
                "sigma = {:>2}: final error {:.4} ({:.1} cm, {:.1} deg, {:.1} cm/s, {:.1} deg/s), {:.2} s\n",
                s["switchings"],
                s["final_error_norm"].as_f64().unwrap_or(f64::NAN),
                u["position_norm_cm"].as_f64().unwrap_or(f64::NAN),
                u["attitude_norm_deg"].as_f64().unwrap_or(f64::NAN),
                u["velocity_norm_cm_s"].as_f64().unwrap_or(f64::NAN),
                u["rate_norm_deg_s"].as_f64().unwrap_or(f64::NAN),
                s["solve_seconds"].as_f64().unwrap_or(f64::NAN)
            );
        }
        if let Some(o) = v["opposite_guesses"].as_object() {
            out += &format!(
                "opposite guesses (sigma = {}): zero thrust -> {:.4}, full thrust -> {:.4}: {:.1}% apart (paper: 9.3%)\n",
                o["switchings"], o["zero_final_error_norm"].as_f64().unwrap_or(f64::NAN), o["full_final_error_norm"].as_f64().unwrap_or(f64::NAN), o["relative_difference_percent"].as_f64().unwrap_or(f64::NAN)
            );
        }
    } else {
        out += &format!(
            "reference: {} switchings, {:.0} m from the goal\n",
            v["reference"]["switchings"],
            v["reference"]["miss_m"].as_f64().unwrap_or(f64::NAN)
        );
        out += &format!(
            "PWC: {} switchings ({:.0}% of the reference's), {:.0} m from the goal\n",
            v["solve"]["switchings"],
            100.0 * v["solve"]["switching_ratio"].as_f64().unwrap_or(f64::NAN),
            v["solve"]["miss_m"].as_f64().unwrap_or(f64::NAN)
        );
        if let Some(g) = v["initial_guess_experiment"].as_object() {
            out += &format!(
                "initial guess, {} switchings: sampled reference -> {:.0} m, eq. (19) -> {:.0} m from the goal\n",
                g["switchings"], g["sampled_reference_miss_m"].as_f64().unwrap_or(f64::NAN), g["eq19_miss_m"].as_f64().unwrap_or(f64::NAN)
            );
        }
        for f in v["fewest_switchings"].as_array().into_iter().flatten() {
            out += &format!(
                "fewest switchings within {} m of the goal: {}\n",
                f["within_m"], f["switchings"]
            );
        }
    }
    out
}
