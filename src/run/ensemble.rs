//! The ensemble solve and the ensemble evaluation of a problem file with an `[ensemble]`
//! (issue 12), next to the single solve: one schedule shared by every member (the same
//! switching times and values), chosen by `objective.ensemble` (mean of the squared final
//! errors, worst member in epigraph form, or CVaR; [`crate::ensemble`]), with the nominal
//! member's own schedule evaluated on every member beside it. `pwc solve`/`simulate`, `pwc
//! batch` and the Python package call these through [`super::solve_problem`] and
//! [`super::simulate_problem`], so their reports are the same.
//!
//! The result is a [`Solved`] whose `problem`, `pwc_problem` and `solution` are the nominal
//! member's view of the ensemble schedule (what a single solve would report: its bounds, its
//! trajectories, the kind's report keys) and whose `ensemble` holds the members, the report's
//! `ensemble` block and every member's trajectory under both schedules. Nothing here writes
//! files.

use super::{blame, extra_keys, reference_of, settings_of, work_of, work_warning, Solved};
use crate::ensemble::{self, EnsembleProblem, EnsembleSpec, Evaluation, Member, MemberInfo, Stats};
use crate::error::{Error, Result};
use crate::models::AnyModel;
use crate::optimize::{self, Progress, PwcProblem};
use crate::problem::{Problem, TargetSpec};
use crate::report::build_report;
use crate::signal::Pwc;
use serde_json::{json, Value};

/// An ensemble and one or two schedules evaluated on it: the report's `ensemble` block and
/// what the outputs (trajectory.nc, the plots) need.
#[derive(Debug, Clone)]
pub struct EnsembleRun {
    /// The problem as written, with the reference's horizon (its `[model]`, start, goal and
    /// objective: the maps and the error plot use it).
    pub problem: Problem,
    pub members: Vec<Member<AnyModel>>,
    /// What each member is (its parameters or current source), for the report.
    pub infos: Vec<MemberInfo>,
    /// Index of the nominal member.
    pub nominal: usize,
    /// The report's `ensemble` block (`docs/report.md`).
    pub block: Value,
    /// The ensemble schedule (or the given one) on every member, with their trajectories.
    pub robust: Evaluation,
    /// Its statistics as the report counts the errors (misses in m for a float aimed at its goal).
    pub robust_stats: Stats,
    /// The nominal member's own schedule on every member (a solve; None for an evaluation).
    pub nominal_schedule: Option<Evaluation>,
    pub nominal_stats: Option<Stats>,
}

impl EnsembleRun {
    /// Per member, its error under the ensemble schedule as the report counts it.
    pub fn robust_errors(&self) -> Vec<f64> {
        block_errors(&self.block, None)
    }

    /// Per member, its error under the nominal schedule (a solve only).
    pub fn nominal_errors(&self) -> Option<Vec<f64>> {
        self.nominal_schedule
            .as_ref()
            .map(|_| block_errors(&self.block, Some("nominal")))
    }

    /// The error's unit for messages: " m" for misses to the goal, else "".
    pub fn unit(&self) -> &'static str {
        if self.problem.target == TargetSpec::Goal {
            " m"
        } else {
            ""
        }
    }
}

/// The errors per member as the report counts them (the miss in m for the float aimed at its
/// goal), from the `ensemble` block (`key`: None for the ensemble schedule, "nominal").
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

/// `switchings = "auto"` (the problem's, when `switchings` gives no count) is not available with
/// an `[ensemble]` (yet): the error naming the key.
pub fn no_auto_ensemble(p: &Problem, switchings: Option<usize>) -> Result<()> {
    match &p.ensemble {
        Some(_) if switchings.is_none() && p.switchings_auto => Err(Error::input(
            "problem.switchings",
            "\"auto\" is not available with [ensemble] yet: give a count, switchings = N",
        )),
        _ => Ok(()),
    }
}

/// `pwc sweep` solves one model: with an `[ensemble]` it would quietly sweep the nominal member
/// alone, so it is refused, naming the section and what to do instead.
pub fn no_ensemble_sweep(p: &Problem) -> Result<()> {
    match &p.ensemble {
        Some(_) => Err(Error::input(
            "ensemble",
            "`pwc sweep` is not available with [ensemble] yet: run `pwc solve --switchings N` per count (each an ensemble solve), or remove [ensemble] to sweep the nominal model",
        )),
        None => Ok(()),
    }
}

/// The problem as the nominal member sees it (its x0, aim and weights) and a `Problem` whose
/// model is that member (for the kind's report keys and plots).
fn nominal_view(p: &Problem, problem: &PwcProblem, mb: &Member<AnyModel>) -> (Problem, PwcProblem) {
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

/// The ensemble problem over the synthesis problem `problem` (x0 and aim the members' defaults).
fn ensemble_problem(p: &Problem, problem: &PwcProblem, nominal: usize) -> EnsembleProblem {
    EnsembleProblem {
        base: problem.clone(),
        objective: p.ensemble_objective,
        nominal,
    }
}

/// Refuses an ensemble of `members` members whose trajectories (of `pieces` control pieces
/// each) cannot fit in memory together, or that has more members than pwc allows
/// ([`crate::limits::check_members`], naming `ensemble`).
fn check_members_memory(p: &Problem, members: usize, pieces: usize) -> Result<()> {
    let one = work_of(p, pieces, None);
    crate::limits::check_members(members, Some(&one), "ensemble")
}

/// `pwc simulate` with an `[ensemble]`: the schedule `pwc` on every member of `p` (which
/// carries the reference's horizon; `problem` is its synthesis problem).
pub fn evaluate_ensemble(
    p: &Problem,
    spec: &EnsembleSpec,
    problem: &PwcProblem,
    pwc: &Pwc,
) -> Result<EnsembleRun> {
    let (members, infos, nominal) = ensemble::members(p, spec)?;
    check_members_memory(p, members.len(), pwc.values.len())?;
    let ep = ensemble_problem(p, problem, nominal);
    let settings = settings_of(p);
    let (ev, _) =
        ensemble::evaluate_ensemble(&members, &ep, pwc, &settings).map_err(|e| blame(p, e))?;
    let (block, rs, _) =
        ensemble::report_block(p, &members, &infos, p.ensemble_objective, &ev, None)?;
    Ok(EnsembleRun {
        problem: p.clone(),
        members,
        infos,
        nominal: ep.nominal,
        block,
        robust: ev,
        robust_stats: rs,
        nominal_schedule: None,
        nominal_stats: None,
    })
}

/// `pwc solve` with an `[ensemble]` and `switchings` (default: the problem's): bad members are
/// refused before the reference is computed; `log` gets status lines (the reference's, the
/// work warning), `progress` the ensemble NLP's progress.
pub fn solve_ensemble(
    p: &Problem,
    spec: &EnsembleSpec,
    switchings: Option<usize>,
    log: &dyn Fn(&str),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Solved> {
    no_auto_ensemble(p, switchings)?;
    p.sigma(switchings)?;
    let (members, infos, nominal) = ensemble::members(p, spec)?;
    // A step that cannot fit in memory is refused before any integration, for one member and
    // for all of them.
    work_warning(p, 0, None)?;
    check_members_memory(p, members.len(), 0)?;
    let (p, reference) = reference_of(p, log)?;
    let sigma = p.sigma(switchings)?;
    let problem = super::pwc_problem(&p, reference.signal.clone(), sigma)?;
    problem.validate(&p.model)?;
    let solvable = Some(sigma).filter(|&s| s <= optimize::MAX_SWITCHINGS);
    if let Some(warning) = work_warning(&p, reference.signal.values.len(), solvable)? {
        log(&format!("warning: {warning}"));
    }
    let ep = ensemble_problem(&p, &problem, nominal);
    let settings = settings_of(&p);
    log(&format!(
        "ensemble of {} ({}), sigma = {sigma}",
        members.len(),
        p.ensemble_objective.label()
    ));
    let sol =
        ensemble::solve_ensemble(&members, &ep, &settings, progress).map_err(|e| blame(&p, e))?;
    let (q, np) = nominal_view(&p, &problem, &members[nominal]);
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
    let (block, rs, ns) = ensemble::report_block(
        &p,
        &members,
        &infos,
        p.ensemble_objective,
        &sol.robust,
        Some((&sol.nominal, nominal)),
    )?;
    report
        .extra
        .extend(extra_keys(&q, &reference, &np, &sol.on_nominal)?);
    report.extra.insert("ensemble".into(), block.clone());
    let run = EnsembleRun {
        problem: p,
        members,
        infos,
        nominal,
        block,
        robust: sol.robust,
        robust_stats: rs,
        nominal_schedule: Some(sol.nominal),
        nominal_stats: ns,
    };
    Ok(Solved {
        problem: q,
        reference,
        pwc_problem: np,
        solution: sol.on_nominal,
        report,
        ensemble: Some(Box::new(run)),
    })
}
