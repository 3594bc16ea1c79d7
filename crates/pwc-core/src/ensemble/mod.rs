//! Robust PWC synthesis over an ensemble (one schedule for many plausible models): M members
//! share the state and control dimensions and ONE PWC control (the same switching times and
//! values, the parameters of the paper's Section III.B NLP), but each has its own model (vehicle
//! parameters, ocean currents), initial state and aim. This module owns the ensemble problem, its
//! objectives and their solvers, the per-member evaluation of a schedule and the seeded Latin
//! hypercube used to sample members.
//!
//! Each member i has the weighted final error e_i = ||W (x_i(T; u~) - a_i)||_2, where a_i, the
//! member's aim, is its own x*_i(T) (the reference u* simulated on member i: the paper's target of
//! eq. (5) per member), a given state (`member.target` or `base.target`), e.g. the float's goal.
//! The objectives:
//! - [`Objective::Mean`]: (1/M) sum_i e_i^2. A least-squares problem in the stacked residuals
//!   r_i / sqrt(M), r_i = W (x_i(T) - a_i), solved by the Levenberg-Marquardt method of
//!   [`crate::lsq`] unchanged.
//! - [`Objective::Worst`]: max_i e_i, solved as such, in epigraph form, by sequential convex
//!   programming: each iteration linearises r_i(p + d) ~ r_i + J_i d with the exact sensitivities of
//!   [`crate::integrate::final_sensitivities`] and solves the second-order cone program
//!   min t  s.t.  ||r_i + J_i d||_2 <= t (every member), p + d in the NLP's feasible set (values in
//!   the box, switching times ordered with the dwell: [`crate::optimize::nlp_bounds`]) and a trust
//!   region |d_j| <= Delta range_j (Clarabel); a step is accepted by the true max (ratio test).
//!   The model is the exact convex composite of the linearised residuals, so this is a
//!   Gauss-Newton method for minimax (no smoothing: the worst member reaches its optimum).
//! - [`Objective::Cvar`] at level beta (Rockafellar and Uryasev): min alpha + 1/((1-beta) M)
//!   sum_i z_i, z_i >= ||r_i + J_i d|| - alpha, z_i >= 0, by the same machinery: the mean of the
//!   worst (1 - beta) M members' errors (beta >= 1 - 1/M: the worst member, beta = 0: the mean
//!   error).
//!
//! State-dependent ceilings (the float's sea floor, [`crate::ceiling`]): each member's per-piece
//! ceilings along its own track, the shallowest per piece over the members (the schedule is
//! shared), re-tightened as in the single solve ([`crate::ceiling::tighten`]), every trial point
//! of either method admissible for every member.
//!
//! Starts: those of [`crate::optimize::starts`] on the nominal member (eq. (19) against its
//! reference, the segmentation, the naive and the opposite guesses, seeded random values, the
//! warm start of the settings), plus the schedule solved on the nominal member alone (which the
//! report also evaluates on every member, so the gain of the ensemble is visible). Screening as in
//! [`crate::optimize`], shorter (each iteration costs M sensitivities): every start runs
//! [`ENSEMBLE_SCREEN_ITER`] iterations, the best [`ENSEMBLE_KEEP`] go on. Members
//! are simulated in parallel (rayon), the starts too.

mod members;
mod scp;

use members::{in_member, member_problem, prepare};
pub use scp::scp;

use crate::error::{Error, Result};
use crate::integrate::Trajectory;
use crate::optimize::{
    evaluate, nlp_bounds, pack, solve, starts, unpack, Progress, PwcProblem, Race, Solution,
    SolveSettings, SplitMix, StartOutcome,
};
use crate::signal::Pwc;
use crate::system::System;
use std::time::Instant;

/// What the ensemble solve minimises over the members' errors e_i (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Objective {
    /// The mean of the squared errors (the default).
    Mean,
    /// The worst member's error (minimax).
    Worst,
    /// The conditional value at risk at `level` in [0, 1): the mean error of the worst
    /// (1 - level) fraction of the members.
    Cvar { level: f64 },
}

impl Objective {
    /// "mean", "worst" or "cvar" (the problem file's `objective.ensemble`).
    pub fn label(&self) -> &'static str {
        match self {
            Objective::Mean => "mean",
            Objective::Worst => "worst",
            Objective::Cvar { .. } => "cvar",
        }
    }

    /// The objective's value for the members' errors `e` (same unit as e): the root mean square
    /// for Mean, the max for Worst, the CVaR for Cvar.
    pub fn value(&self, e: &[f64]) -> f64 {
        match *self {
            Objective::Mean => (e.iter().map(|v| v * v).sum::<f64>() / e.len() as f64).sqrt(),
            Objective::Worst => e.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            Objective::Cvar { level } => cvar(e, level),
        }
    }

    fn check(&self) -> Result<()> {
        if let Objective::Cvar { level } = *self {
            if !(level.is_finite() && (0.0..1.0).contains(&level)) {
                return Err(Error::input(
                    "objective.cvar_level",
                    format!("must be in [0, 1) (e.g. 0.9: the mean of the worst 10 % of the members), got {level}"),
                ));
            }
        }
        Ok(())
    }
}

/// CVaR_beta of the empirical distribution of `e` (each value weight 1/M): the mean of its upper
/// (1 - beta) tail, the last atom counted fractionally (Rockafellar-Uryasev's minimum over alpha of
/// alpha + sum (e_i - alpha)_+ / ((1 - beta) M)).
pub fn cvar(e: &[f64], beta: f64) -> f64 {
    let k = (1.0 - beta) * e.len() as f64;
    let mut sorted = e.to_vec();
    sorted.sort_by(|a, b| b.partial_cmp(a).unwrap_or(std::cmp::Ordering::Equal));
    if k <= 1.0 {
        return sorted[0];
    }
    let (mut acc, mut rest) = (0.0, k);
    for v in sorted {
        let w = rest.min(1.0);
        acc += w * v;
        rest -= w;
        if rest <= 0.0 {
            break;
        }
    }
    acc / k
}

/// The q-quantile (0..1) of `e` with linear interpolation between order statistics.
pub fn quantile(e: &[f64], q: f64) -> f64 {
    let mut s = e.to_vec();
    s.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    let pos = q * (s.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos - pos.floor());
    // f = 0 takes s[i] alone, so that an infinite s[i + 1] (a stranded member) does not give
    // inf * 0 = NaN.
    if i + 1 < s.len() && f > 0.0 {
        s[i] * (1.0 - f) + s[i + 1] * f
    } else {
        s[i]
    }
}

/// One member: a model with its label, and optionally its own initial state and aim.
#[derive(Debug, Clone)]
pub struct Member<S> {
    /// Name in reports ("nominal", "mass=190", "currents: b.nc", ...).
    pub label: String,
    pub model: S,
    /// Initial state (state units); None: the problem's x0.
    pub x0: Option<Vec<f64>>,
    /// Final state to aim at; None: the problem's target, or else this member's own x*(T).
    pub target: Option<Vec<f64>>,
    /// Final-error weights W of this member; None: the problem's. Members whose states are in
    /// different units (a float on a lon/lat grid beside one on a projected grid) are made
    /// comparable by these (e.g. metres per degree).
    pub weights: Option<Vec<f64>>,
}

impl<S> Member<S> {
    /// A member with the problem's x0 and aim.
    pub fn new(label: impl Into<String>, model: S) -> Self {
        Member {
            label: label.into(),
            model,
            x0: None,
            target: None,
            weights: None,
        }
    }
}

/// An ensemble problem: the shared problem data (reference, horizon, sigma, box, dwell,
/// weights; x0 and target as defaults for the members), the objective and the nominal member.
#[derive(Debug, Clone)]
pub struct EnsembleProblem {
    pub base: PwcProblem,
    pub objective: Objective,
    /// Index of the nominal member (its schedule alone is the comparison in the report).
    pub nominal: usize,
}

/// A schedule on one member.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MemberOutcome {
    pub label: String,
    /// x_i(T) (state units).
    pub final_state: Vec<f64>,
    /// The member's aim a_i (its x*_i(T) or the target).
    pub aim: Vec<f64>,
    /// final_state - aim.
    pub final_error: Vec<f64>,
    /// e_i = ||W (final_state - aim)||_2 (with unit weights the Euclidean distance; for the
    /// float on a projected grid metres).
    pub final_error_norm: f64,
    #[serde(skip)]
    pub trajectory: Trajectory,
    /// Set where the schedule could not be flown on this member (the simulation left the
    /// member's data: below its sea floor, on land, outside its grid or time span): the error's
    /// message. The member's final state and error are then NaN and +inf, its trajectory empty.
    /// Only evaluations of schedules that are not the ensemble's own solution tolerate this
    /// (the nominal member's schedule, `pwc simulate`); the ensemble NLP keeps every member in
    /// its data.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub stranded: Option<String>,
}

/// What an evaluation does with a member on which the schedule leaves the data (a float
/// below its sea floor or on land, outside the grid or the time span).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strand {
    /// The error, naming the member (the ensemble's own schedules).
    Fail,
    /// The member marked [`MemberOutcome::stranded`], error +inf (schedules under comparison).
    Report,
}

/// Summary of the members' errors e_i.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    pub mean_error: f64,
    pub rms_error: f64,
    pub worst_error: f64,
    /// 90th percentile (linear interpolation).
    pub p90_error: f64,
    /// Index of the member with the largest error.
    pub worst_member: usize,
    /// The objective's value ([`Objective::value`]).
    pub objective_value: f64,
}

impl Stats {
    /// The statistics of errors `e` (non-empty) under `objective`.
    pub fn of(e: &[f64], objective: Objective) -> Stats {
        let worst_member = (0..e.len())
            .max_by(|&a, &b| e[a].partial_cmp(&e[b]).unwrap_or(std::cmp::Ordering::Equal))
            .unwrap_or(0);
        Stats {
            mean_error: e.iter().sum::<f64>() / e.len() as f64,
            rms_error: Objective::Mean.value(e),
            worst_error: e[worst_member],
            p90_error: quantile(e, 0.9),
            worst_member,
            objective_value: objective.value(e),
        }
    }
}

/// A schedule evaluated on every member.
#[derive(Debug, Clone)]
pub struct Evaluation {
    pub pwc: Pwc,
    pub members: Vec<MemberOutcome>,
    pub stats: Stats,
    /// The members' reference trajectories x*_i (u* simulated on each).
    pub reference_trajectories: Vec<Trajectory>,
}

/// Screening iterations of each ensemble start (at most; `SolveSettings::screen_iter` if fewer).
pub const ENSEMBLE_SCREEN_ITER: usize = 5;
/// Starts that go on after screening (at most; `SolveSettings::keep` if fewer).
pub const ENSEMBLE_KEEP: usize = 2;

/// The result of [`solve_ensemble`].
#[derive(Debug, Clone)]
pub struct EnsembleSolution {
    pub objective: Objective,
    /// The ensemble schedule on every member.
    pub robust: Evaluation,
    /// The ensemble schedule on the nominal member, with its bounds (what a single solve reports).
    pub on_nominal: Solution,
    /// The schedule solved on the nominal member alone ...
    pub nominal_solution: Solution,
    /// ... evaluated on every member.
    pub nominal: Evaluation,
    /// Every start of the ensemble NLP; `final_error_norm` is the objective's value.
    pub starts: Vec<StartOutcome>,
    pub best_start: String,
    /// Iterations (sensitivity evaluations) of the best start.
    pub iterations: usize,
    /// Wall-clock seconds of the whole solve (including the nominal solve).
    pub solve_seconds: f64,
    /// Seconds per phase: nominal, nlp, evaluation.
    pub phase_seconds: Vec<(String, f64)>,
}

/// A seeded Latin hypercube: `count` points in [0, 1)^dims, each coordinate's `count` strata
/// used once (a random permutation per coordinate, a uniform point in each stratum).
pub fn latin_hypercube(count: usize, dims: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix(seed);
    let mut out = vec![vec![0.0; dims]; count];
    for d in 0..dims {
        let mut perm: Vec<usize> = (0..count).collect();
        for i in (1..count).rev() {
            let k = ((rng.next_f64() * (i + 1) as f64) as usize).min(i);
            perm.swap(i, k);
        }
        for (i, row) in out.iter_mut().enumerate() {
            row[d] = (perm[i] as f64 + rng.next_f64()) / count as f64;
        }
    }
    out
}

/// The schedule `pwc` on every member: final states, errors and statistics (`pwc simulate`
/// with an ensemble). The control must fit the problem (as [`crate::optimize::evaluate`]).
pub fn evaluate_ensemble<S: System>(
    members: &[Member<S>],
    problem: &EnsembleProblem,
    pwc: &Pwc,
    settings: &SolveSettings,
) -> Result<(Evaluation, Solution)> {
    let prep = prepare(members, problem, settings)?;
    let nom = &members[problem.nominal];
    let on_nominal = evaluate(&nom.model, &member_problem(problem, nom), pwc, settings)
        .map_err(|e| in_member(problem.nominal, &nom.label, e))?;
    Ok((prep.evaluation(pwc, Strand::Report)?, on_nominal))
}

/// Solves the ensemble problem: the nominal member alone first (the comparison, and a start),
/// then the ensemble NLP from every start (see the module doc); the best by the objective.
pub fn solve_ensemble<S: System>(
    members: &[Member<S>],
    problem: &EnsembleProblem,
    settings: &SolveSettings,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<EnsembleSolution> {
    let clock = Instant::now();
    let prep = prepare(members, problem, settings)?;
    let base = &problem.base;
    let nom = &members[problem.nominal];
    let mut nominal_problem = member_problem(problem, nom);
    nominal_problem.target = Some(prep.aims[problem.nominal].as_slice().to_vec());
    let nominal_solution = solve(&nom.model, &nominal_problem, settings, &|_| {})
        .map_err(|e| in_member(problem.nominal, &nom.label, e))?;
    let mut phases = vec![("nominal".to_string(), clock.elapsed().as_secs_f64())];
    let mut list = starts(
        &nom.model,
        &nominal_problem,
        settings,
        &prep.refs[problem.nominal],
    );
    list.push(("nominal-solution".into(), Ok(nominal_solution.pwc.clone())));
    if !settings.only_starts.is_empty() {
        list.retain(|(label, _)| settings.only_starts.contains(label));
        if list.is_empty() {
            return Err(Error::input(
                "solver.starts",
                format!("no start is named {:?}", settings.only_starts),
            ));
        }
    }
    let bounds = nlp_bounds(base, base.lower.len());
    let (sigma, m) = prep.sigma_m();
    let value_of = |p: &[f64]| -> f64 {
        prep.errors(&unpack(p, sigma, m, base.horizon_s))
            .map(|e| problem.objective.value(&e))
            .unwrap_or(f64::INFINITY)
    };
    let run = |o: &mut StartOutcome, from: &Pwc, iters: usize| {
        let t0 = Instant::now();
        match prep.optimise(&bounds, &pack(from), iters) {
            Ok((p, it)) => {
                o.cost = value_of(&p);
                o.final_error_norm = o.cost;
                o.iterations += it;
                o.pwc = Some(unpack(&p, sigma, m, base.horizon_s));
            }
            Err(e) => o.error = Some(e.to_string()),
        }
        o.seconds += t0.elapsed().as_secs_f64();
    };
    // Every iteration costs M sensitivities: a shorter screening than a single solve's, and
    // fewer survivors (the nominal member's solution is usually in the best basin already).
    let race = Race {
        screen: settings
            .screen_iter
            .min(ENSEMBLE_SCREEN_ITER)
            .min(settings.max_iter),
        keep: settings.keep.min(ENSEMBLE_KEEP),
        max_iter: settings.max_iter,
        parallel: settings.parallel,
        what: format!("{} error", problem.objective.label()),
        own: None,
    };
    let (outcomes, best) = race
        .run(&list, &|st: &Pwc| value_of(&pack(st)), &run, progress)
        .map_err(|e| match e {
            Error::Solve(m) => Error::Solve(m.replacen("every start", "every ensemble start", 1)),
            e => e,
        })?;
    phases.push(("nlp".into(), clock.elapsed().as_secs_f64() - phases[0].1));
    let t_eval = clock.elapsed().as_secs_f64();
    let pwc = outcomes[best].pwc.clone().unwrap();
    let robust = prep.evaluation(&pwc, Strand::Fail)?;
    // The nominal member's schedule keeps only that member's sea floor: on another member it
    // may strand, which the report then says (instead of failing the whole solve).
    let nominal = prep.evaluation(&nominal_solution.pwc, Strand::Report)?;
    let on_nominal = evaluate(&nom.model, &nominal_problem, &pwc, settings)
        .map_err(|e| in_member(problem.nominal, &nom.label, e))?;
    phases.push(("evaluation".into(), clock.elapsed().as_secs_f64() - t_eval));
    Ok(EnsembleSolution {
        objective: problem.objective,
        robust,
        on_nominal,
        nominal_solution,
        nominal,
        best_start: outcomes[best].label.clone(),
        iterations: outcomes[best].iterations,
        starts: outcomes,
        solve_seconds: clock.elapsed().as_secs_f64(),
        phase_seconds: phases,
    })
}
