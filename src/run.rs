//! From a checked [`Problem`] to a result and its report (`docs/report.md`): the one place where a
//! problem file becomes a [`PwcProblem`] (the reference of eqs. (1)-(2) and its horizon, the box,
//! the weights, the norm of eq. (3)), its [`SolveSettings`] and, after the solve or the evaluation
//! of a given control, the report JSON with the kind's own keys. The command line
//! (`pwc solve/simulate/sweep/batch`), [`crate::batch`] and the Python package call these, so
//! their report.json are the same.
//!
//! Nothing here writes files or draws progress bars: `log` gets one-line status messages (the
//! reference's construction), `progress` the solver's progress.

use crate::error::{Error, Result};
use crate::integrate::{simulate as integrate, Method, Trajectory};
use crate::kinds::Run;
use crate::lognorm::Norm;
use crate::optimize::{self, Progress, PwcProblem, Solution, SolveSettings};
use crate::problem::{NormKind, Problem, Reference, TargetSpec};
use crate::report::{build_report, Report};
use crate::signal::{Pwc, Signal};
use crate::system::System;
use serde_json::{json, Value};
use std::time::Instant;

mod auto;
mod ensemble;
pub use auto::{auto_cap, auto_criterion, solve_auto, AutoCriterion, AUTO_MAX_SWITCHINGS};
pub use ensemble::{
    evaluate_ensemble, no_auto_ensemble, no_ensemble_sweep, solve_ensemble, EnsembleRun,
};

/// A solve or an evaluation with everything its outputs need.
#[derive(Debug, Clone)]
pub struct Solved {
    /// The problem with the reference's horizon (T* for a time-optimal reference).
    pub problem: Problem,
    pub reference: Reference,
    pub pwc_problem: PwcProblem,
    pub solution: Solution,
    /// report.json (with the kind's and the reference's keys).
    pub report: Report,
    /// With an `[ensemble]`: the members and both schedules on each ([`solve_ensemble`]); the
    /// fields above are then the nominal member's view of the ensemble schedule.
    pub ensemble: Option<Box<EnsembleRun>>,
}

impl Solved {
    /// The report as JSON.
    pub fn report_json(&self) -> Value {
        serde_json::to_value(&self.report).expect("a report serialises")
    }

    /// The finished run, as the kind's report keys and plots see it.
    pub fn run(&self) -> Run<'_> {
        Run {
            problem: &self.problem,
            reference: &self.reference,
            pwc_problem: &self.pwc_problem,
            solution: &self.solution,
        }
    }
}

/// A given control simulated without a reference: its trajectory and final state only.
#[derive(Debug, Clone)]
pub struct Simulated {
    pub problem: Problem,
    pub pwc: Pwc,
    /// The control as a signal with the model's control names.
    pub signal: Signal,
    pub trajectory: Trajectory,
    pub report: Value,
}

/// What `simulate` gives: an evaluation against the reference when the problem has one, else the
/// plain simulation.
#[derive(Debug, Clone)]
pub enum Simulation {
    Evaluated(Box<Solved>),
    Plain(Box<Simulated>),
}

/// Where a given control comes from.
#[derive(Debug, Clone)]
pub enum Control<'a> {
    /// A CSV file (header `t,<controls>`), checked against the problem (`field` names it in errors).
    Csv {
        path: &'a std::path::Path,
        field: &'a str,
    },
    /// Switching times (s) and sigma + 1 values; the horizon is the problem's.
    Pwc {
        switching_times: Vec<f64>,
        values: Vec<Vec<f64>>,
    },
}

/// A failed integration's error as the problem's kind words it
/// ([`crate::kinds::ModelKind::blame`]).
pub fn blame(p: &Problem, e: Error) -> Error {
    let step_s = match settings_of(p).method_for(p.horizon_s) {
        Method::Rk4 { step_s } => step_s,
        _ => f64::NAN,
    };
    p.kind.blame(e, step_s)
}

/// The report of a simulation without a reference: the control and the final state (state
/// units of the model).
pub fn final_state_report(p: &Problem, pwc: &Pwc, final_state: &[f64]) -> Value {
    let names = p.control_names();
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
        "final_state": final_state,
    })
}

/// The reference and the problem with the reference's horizon (T* for a time-optimal one).
pub fn reference_of(p: &Problem, log: &dyn Fn(&str)) -> Result<(Problem, Reference)> {
    // A step that cannot fit in memory is refused before any integration (the planner's and
    // the time-optimal construction's too: `pwc solve` of a float with step_s = 0.001 s ran
    // the planner for hours).
    work_warning(p, 0, None)?;
    let mut r = p.reference(log).map_err(|e| blame(p, e))?;
    let mut q = p.clone();
    q.horizon_s = r.horizon_s;
    if let Some(to) = &r.time_optimal {
        // The report's reference trajectory is on the solve's grid: its miss there, and a
        // warning where the target is reached only on the construction's finer grid. Only
        // where that grid fits in memory: otherwise the caller's work check refuses it.
        let method = settings_of(&q).method_for(q.horizon_s);
        let fits = work_warning(&q, r.signal.values.len(), None).is_ok();
        if let Some(xr) = fits
            .then(|| integrate(&q.model, &q.x0, &r.signal, q.horizon_s, method).ok())
            .flatten()
        {
            let keys = crate::problem::time_optimal_keys(to, xr.final_state());
            let miss = to.miss_of(xr.final_state());
            if !(miss <= TARGET_MISS_WARN) {
                log(&format!(
                    "warning: the time-optimal reference reaches its target to {:.1e} on its own grid (RK4 steps of {:.3e} s) but misses it by {miss:.3e} on the solve's (solver.step_s): use a solver.step_s of at most the former",
                    to.miss, to.step_s,
                ));
            }
            r.extra.extend(keys);
        }
    }
    Ok((q, r))
}

/// The target miss (state units, unweighted) of a time-optimal reference on the solve's grid
/// above which [`reference_of`] warns.
const TARGET_MISS_WARN: f64 = 1e-3;

/// The norm of the bounds.
pub fn norm_of(p: &Problem) -> Norm {
    match p.norm {
        NormKind::One => Norm::One,
        NormKind::Two => Norm::Two,
        NormKind::Inf => Norm::Inf,
    }
}

/// The solver settings of the problem's `[solver]` section (missing keys: the defaults).
pub fn settings_of(p: &Problem) -> SolveSettings {
    let mut s = SolveSettings::default();
    if let Some(h) = p.solver.step_s {
        s.method = Method::Rk4 { step_s: h };
    }
    if let Some(n) = p.solver.max_iter {
        s.max_iter = n;
    }
    if let Some(n) = p.solver.starts {
        s.random_starts = n;
    }
    if let Some(n) = p.solver.seed {
        s.seed = n;
    }
    if let Some(n) = p.solver.bound_full_matrix {
        s.bound_full_matrix = n;
    }
    if let Some(n) = p.solver.bound_tube_pieces {
        s.bound_tube_pieces = n;
    }
    if let Some(q) = p.solver.step_qp {
        s.nlp.0.step_qp = q;
    }
    s
}

/// The synthesis problem for `sigma` switchings against `reference`, aimed at
/// `objective.target`.
pub fn pwc_problem(p: &Problem, reference: Signal, sigma: usize) -> Result<PwcProblem> {
    Ok(PwcProblem {
        x0: p.x0.clone(),
        horizon_s: p.horizon_s,
        reference,
        sigma,
        lower: p.lower.clone(),
        upper: p.upper.clone(),
        min_dwell_s: p.min_dwell_s,
        weights: p.weights.clone(),
        norm: norm_of(p),
        target: target_of(p)?,
    })
}

/// The final state aimed at (`objective.target`): None for the reference's x*(T).
pub fn target_of(p: &Problem) -> Result<Option<Vec<f64>>> {
    Ok(match &p.target {
        TargetSpec::Reference => None,
        TargetSpec::State(v) => Some(v.clone()),
        TargetSpec::Goal => {
            let g = p.goal.as_ref().ok_or_else(|| {
                Error::input(
                    "objective.target",
                    "\"goal\" needs problem.goal = [lon, lat]",
                )
            })?;
            match p.model.state_of_lonlat([g[0], g[1]]) {
                Some(x) => Some(x.map_err(|e| Error::input("problem.goal", e.to_string()))?),
                None => {
                    return Err(Error::input(
                        "objective.target",
                        "\"goal\" is for the float",
                    ))
                }
            }
        }
    })
}

/// The report of a solve or an evaluation: [`build_report`], then the reference's own keys
/// (`reference_time_optimal_s`, `reference_miss_m`, ...) and the kind's
/// ([`crate::kinds::ModelKind::report_keys`]).
pub fn report_of(
    problem: &Problem,
    reference: &Reference,
    pwc_problem: &PwcProblem,
    solution: &Solution,
) -> Result<Report> {
    let mut report = build_report(&problem.model, pwc_problem, solution);
    report
        .extra
        .extend(extra_keys(problem, reference, pwc_problem, solution)?);
    Ok(report)
}

/// The report keys beyond [`build_report`]'s: the reference's, then the kind's.
pub fn extra_keys(
    problem: &Problem,
    reference: &Reference,
    pwc_problem: &PwcProblem,
    solution: &Solution,
) -> Result<serde_json::Map<String, Value>> {
    let mut keys = reference.extra.clone();
    let run = Run {
        problem,
        reference,
        pwc_problem,
        solution,
    };
    keys.extend(problem.kind.report_keys(&run)?);
    Ok(keys)
}

/// The work of simulating `p` under `pieces` control pieces and (with `Some(sigma)`) of solving
/// it with sigma switchings ([`crate::limits::Work`]).
pub fn work_of(p: &Problem, pieces: usize, sigma: Option<usize>) -> crate::limits::Work {
    let settings = settings_of(p);
    crate::limits::Work::estimate(
        p.horizon_s,
        settings.method_for(p.horizon_s),
        p.model.n_states(),
        p.model.n_controls(),
        pieces,
        sigma.map(|s| (s, settings.random_starts + 3, settings.max_iter)),
    )
}

/// [`work_of`] checked: an error for what cannot fit in memory, a warning with the figures for
/// what will take long.
pub fn work_warning(p: &Problem, pieces: usize, sigma: Option<usize>) -> Result<Option<String>> {
    work_of(p, pieces, sigma).check("solver.step_s")
}

/// `pwc solve`: the reference, then the PWC control with `switchings` (default: the problem's
/// `switchings`; with neither and `switchings = "auto"` the fewest that meet the tolerance,
/// [`solve_auto`]), and its report.
pub fn solve_problem(
    p: &Problem,
    switchings: Option<usize>,
    log: &dyn Fn(&str),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Solved> {
    if let Some(spec) = &p.ensemble {
        return solve_ensemble(p, spec, switchings, log, progress);
    }
    if switchings.is_none() && p.switchings_auto {
        return solve_auto(p, log, progress);
    }
    p.sigma(switchings)?;
    let (p, reference) = reference_of(p, log)?;
    let sigma = p.sigma(switchings)?;
    let pwc_problem = pwc_problem(&p, reference.signal.clone(), sigma)?;
    pwc_problem.validate(&p.model)?;
    // (Counts beyond what a solve accepts are refused by the solve itself, naming the fix.)
    let solvable = Some(sigma).filter(|&s| s <= optimize::MAX_SWITCHINGS);
    if let Some(warning) = work_warning(&p, reference.signal.values.len(), solvable)? {
        log(&format!("warning: {warning}"));
    }
    let settings = settings_of(&p);
    let solution =
        optimize::solve(&p.model, &pwc_problem, &settings, progress).map_err(|e| blame(&p, e))?;
    let report = report_of(&p, &reference, &pwc_problem, &solution)?;
    Ok(Solved {
        problem: p,
        reference,
        pwc_problem,
        solution,
        report,
        ensemble: None,
    })
}

/// `pwc simulate`: a given control, evaluated against the reference (errors, bounds; not
/// optimised) when the problem has one, else simulated for its final state.
pub fn simulate_problem(p: &Problem, control: &Control, log: &dyn Fn(&str)) -> Result<Simulation> {
    let clock = Instant::now();
    if p.ensemble.is_some() && p.reference.is_none() {
        return Err(Error::input(
            "reference",
            "missing: simulating an [ensemble] compares every member with its aim, which needs the [reference] section",
        ));
    }
    let (p, reference) = match &p.reference {
        Some(_) => {
            let (q, r) = reference_of(p, log)?;
            (q, Some(r))
        }
        None => (p.clone(), None),
    };
    let names = p.control_names();
    let (signal, pwc) = match control {
        Control::Csv { path, field } => {
            let signal = p.read_control_csv(path, field)?;
            let pwc = Pwc::from_signal(&signal).map_err(|e| match e {
                Error::Input { field: f, message } => {
                    Error::input(format!("{field} {}: {f}", path.display()), message)
                }
                e => e,
            })?;
            (signal, pwc)
        }
        Control::Pwc {
            switching_times,
            values,
        } => {
            let pwc = Pwc::new(switching_times.clone(), values.clone(), p.horizon_s)?;
            if let Some(v) = pwc.values.iter().find(|v| v.len() != names.len()) {
                return Err(Error::input(
                    "values",
                    format!(
                        "each value needs {} entries (one per control: {}), got {}",
                        names.len(),
                        names.join(", "),
                        v.len()
                    ),
                ));
            }
            pwc.check_in_box(&p.lower, &p.upper)?;
            (pwc.to_signal(&names), pwc)
        }
    };
    let pieces = signal.values.len() + reference.as_ref().map_or(0, |r| r.signal.values.len());
    let evaluated = reference
        .as_ref()
        .map(|_| pwc.sigma())
        .filter(|&s| s <= optimize::MAX_SWITCHINGS);
    if let Some(warning) = work_warning(&p, pieces, evaluated)? {
        log(&format!("warning: {warning}"));
    }
    let settings = settings_of(&p);
    match reference {
        None => {
            let method = settings.method_for(p.horizon_s);
            let trajectory = integrate(&p.model, &p.x0, &signal, p.horizon_s, method)
                .map_err(|e| blame(&p, e))?;
            let report = final_state_report(&p, &pwc, trajectory.final_state());
            let signal = pwc.to_signal(&names);
            Ok(Simulation::Plain(Box::new(Simulated {
                problem: p,
                pwc,
                signal,
                trajectory,
                report,
            })))
        }
        Some(reference) => {
            let pwc_problem = pwc_problem(&p, reference.signal.clone(), pwc.sigma())?;
            let mut solution = optimize::evaluate(&p.model, &pwc_problem, &pwc, &settings)
                .map_err(|e| blame(&p, e))?;
            solution.best_start = "given control".into();
            solution.solve_seconds = clock.elapsed().as_secs_f64();
            let mut report = report_of(&p, &reference, &pwc_problem, &solution)?;
            let ensemble = match &p.ensemble {
                None => None,
                Some(spec) => {
                    let run = evaluate_ensemble(&p, spec, &pwc_problem, &pwc)?;
                    report.extra.insert("ensemble".into(), run.block.clone());
                    Some(Box::new(run))
                }
            };
            Ok(Simulation::Evaluated(Box::new(Solved {
                problem: p,
                reference,
                pwc_problem,
                solution,
                report,
                ensemble,
            })))
        }
    }
}

/// `pwc sweep`: one solve per switching count (in parallel), each with its report.
#[derive(Debug, Clone)]
pub struct Swept {
    /// The problem with the reference's horizon.
    pub problem: Problem,
    pub reference: Reference,
    /// The synthesis problem of the first count (the others differ in sigma only).
    pub pwc_problem: PwcProblem,
    /// Per count: the solution and its report, or the error.
    pub results: Vec<(usize, Result<(Solution, Report)>)>,
}

impl Swept {
    /// sweep.json: `model`, `horizon_s`, `switchings`, `results` (the reports of the solved
    /// counts), `failed` (`switchings`, `error`).
    pub fn json(&self) -> Value {
        let reports: Vec<Value> = self
            .results
            .iter()
            .filter_map(|(_, r)| r.as_ref().ok())
            .map(|(_, rep)| serde_json::to_value(rep).expect("a report serialises"))
            .collect();
        let failed: Vec<Value> = self
            .results
            .iter()
            .filter_map(|(s, r)| {
                r.as_ref()
                    .err()
                    .map(|e| json!({"switchings": s, "error": e.to_string()}))
            })
            .collect();
        json!({
            "model": self.problem.model.name(),
            "horizon_s": self.problem.horizon_s,
            "switchings": self.results.iter().map(|(s, _)| *s).collect::<Vec<_>>(),
            "results": reports,
            "failed": failed,
        })
    }
}

/// Solves for each count of `sigmas` (all checked first).
pub fn sweep_problem(
    p: &Problem,
    sigmas: &[usize],
    log: &dyn Fn(&str),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Swept> {
    if sigmas.is_empty() {
        return Err(Error::input(
            "switchings",
            "give at least one switching count",
        ));
    }
    ensemble::no_ensemble_sweep(p)?;
    for &s in sigmas {
        p.sigma(Some(s))?;
    }
    let (p, reference) = reference_of(p, log)?;
    for &s in sigmas {
        p.sigma(Some(s))?;
    }
    let problem = pwc_problem(&p, reference.signal.clone(), sigmas[0])?;
    problem.validate(&p.model)?;
    let settings = settings_of(&p);
    optimize::check_counts(&problem, &settings, sigmas)?;
    let results = optimize::sweep(&p.model, &problem, sigmas, &settings, progress)
        .into_iter()
        .map(|(s, r)| {
            let r = r.map_err(|e| blame(&p, e)).and_then(|sol| {
                let pr = PwcProblem {
                    sigma: s,
                    ..problem.clone()
                };
                let rep = report_of(&p, &reference, &pr, &sol)?;
                Ok((sol, rep))
            });
            (s, r)
        })
        .collect();
    Ok(Swept {
        problem: p,
        reference,
        pwc_problem: problem,
        results,
    })
}
