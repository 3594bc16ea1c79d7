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
//! Starts: those of [`crate::optimize::starts`] on the nominal member (eq. (19) against its
//! reference, the segmentation, the naive and the opposite guesses, seeded random values, the
//! warm start of the settings), plus the schedule solved on the nominal member alone (which the
//! report also evaluates on every member, so the gain of the ensemble is visible). Screening as in
//! [`crate::optimize`], shorter (each iteration costs M sensitivities): every start runs
//! [`ENSEMBLE_SCREEN_ITER`] iterations, the best [`ENSEMBLE_KEEP`] go on. Members
//! are simulated in parallel (rayon), the starts too.

use crate::error::{Error, Result};
use crate::integrate::{final_sensitivities, simulate, Method, Trajectory};
use crate::lsq::{solve_lsq, Bounds, LsqSettings};
use crate::optimize::{
    evaluate, nlp_bounds, pack, solve, starts, unpack, Progress, PwcProblem, Race, Solution,
    SolveSettings, SplitMix, StartOutcome,
};
use crate::qp::{solve_qp_duals, Qp, Row};
use crate::signal::Pwc;
use crate::system::System;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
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
    if i + 1 < s.len() {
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

/// The checked ensemble: per member its x0 and aim, the integration method.
struct Prepared<'a, S> {
    members: &'a [Member<S>],
    problem: &'a EnsembleProblem,
    x0s: Vec<Vec<f64>>,
    aims: Vec<DVector<f64>>,
    refs: Vec<Trajectory>,
    /// Per member its weights W.
    ws: Vec<DVector<f64>>,
    method: Method,
}

/// Prefixes an error with the member that caused it.
fn in_member(i: usize, label: &str, e: Error) -> Error {
    let who = format!("ensemble member {i} ('{label}')");
    match e {
        Error::Input { field, message } => Error::input(field, format!("{who}: {message}")),
        Error::Model(m) => Error::Model(format!("{who}: {m}")),
        Error::NonFinite {
            t_s, state, value, ..
        } => Error::Model(format!(
            "{who}: state '{state}' became {value} at t = {t_s} s"
        )),
        e => e,
    }
}

/// The base problem as member i sees it (its x0, the base target).
fn member_problem<S>(problem: &EnsembleProblem, m: &Member<S>) -> PwcProblem {
    let mut p = problem.base.clone();
    if let Some(x0) = &m.x0 {
        p.x0 = x0.clone();
    }
    if let Some(t) = &m.target {
        p.target = Some(t.clone());
    }
    if let Some(w) = &m.weights {
        p.weights = w.clone();
    }
    p
}

/// Checks the ensemble (non-empty, same dimensions, the nominal index, every member's problem)
/// and integrates the reference on every member (in parallel).
fn prepare<'a, S: System>(
    members: &'a [Member<S>],
    problem: &'a EnsembleProblem,
    settings: &SolveSettings,
) -> Result<Prepared<'a, S>> {
    let first = members.first().ok_or_else(|| {
        Error::input(
            "ensemble",
            "has no members: give members = [...], perturb with count, currents = [...] or current_error",
        )
    })?;
    let (n, m) = (first.model.n_states(), first.model.n_controls());
    for (i, mb) in members.iter().enumerate() {
        let (ni, mi) = (mb.model.n_states(), mb.model.n_controls());
        if (ni, mi) != (n, m) {
            return Err(Error::input(
                format!("ensemble.members[{i}]"),
                format!(
                    "'{}' has {ni} states and {mi} controls, member 0 ('{}') has {n} and {m}: every member needs the same states and controls",
                    mb.label, first.label
                ),
            ));
        }
    }
    if problem.nominal >= members.len() {
        return Err(Error::input(
            "ensemble.nominal",
            format!(
                "is member {}, the ensemble has {} members (0 .. {})",
                problem.nominal,
                members.len(),
                members.len() - 1
            ),
        ));
    }
    problem.objective.check()?;
    let method = settings.method_for(problem.base.horizon_s);
    method.check()?;
    type MemberStart = (Vec<f64>, DVector<f64>, Trajectory, DVector<f64>);
    let per: Vec<Result<MemberStart>> = members
        .par_iter()
        .enumerate()
        .map(|(i, mb)| {
            let p = member_problem(problem, mb);
            p.validate(&mb.model)
                .map_err(|e| in_member(i, &mb.label, e))?;
            let xr = simulate(&mb.model, &p.x0, &p.reference, p.horizon_s, method)
                .map_err(|e| in_member(i, &mb.label, e))?;
            let aim = DVector::from_column_slice(p.target.as_deref().unwrap_or(xr.final_state()));
            Ok((p.x0, aim, xr, DVector::from_column_slice(&p.weights)))
        })
        .collect();
    let (mut x0s, mut aims, mut refs, mut ws) = (vec![], vec![], vec![], vec![]);
    for r in per {
        let (x0, aim, xr, w) = r?;
        x0s.push(x0);
        aims.push(aim);
        refs.push(xr);
        ws.push(w);
    }
    Ok(Prepared {
        members,
        problem,
        x0s,
        aims,
        refs,
        ws,
        method,
    })
}

impl<S: System> Prepared<'_, S> {
    fn sigma_m(&self) -> (usize, usize) {
        (self.problem.base.sigma, self.problem.base.lower.len())
    }

    /// Per member the weighted residual r_i = W (x_i(T) - a_i) and its Jacobian J_i in the
    /// packed parameters, from the exact sensitivities (members in parallel).
    fn residuals(&self, p: &[f64]) -> Result<Vec<(DVector<f64>, DMatrix<f64>)>> {
        let (sigma, m) = self.sigma_m();
        let pwc = unpack(p, sigma, m, self.problem.base.horizon_s);
        (0..self.members.len())
            .into_par_iter()
            .map(|i| {
                let mb = &self.members[i];
                let s = final_sensitivities(&mb.model, &self.x0s[i], &pwc, self.method)
                    .map_err(|e| in_member(i, &mb.label, e))?;
                let w = &self.ws[i];
                let r = (&s.x_final - &self.aims[i]).component_mul(w);
                let mut j = DMatrix::zeros(r.len(), p.len());
                j.columns_mut(0, sigma).copy_from(&s.d_times);
                j.columns_mut(sigma, (sigma + 1) * m).copy_from(&s.d_values);
                for k in 0..r.len() {
                    j.row_mut(k).scale_mut(w[k]);
                }
                Ok((r, j))
            })
            .collect()
    }

    /// The members' errors e_i of a schedule (simulation only).
    fn errors(&self, pwc: &Pwc) -> Result<Vec<f64>> {
        Ok(self
            .outcomes(pwc)?
            .iter()
            .map(|o| o.final_error_norm)
            .collect())
    }

    /// Every member's trajectory and error under `pwc` (members in parallel).
    fn outcomes(&self, pwc: &Pwc) -> Result<Vec<MemberOutcome>> {
        let up = pwc.to_signal(&self.problem.base.reference.names);
        (0..self.members.len())
            .into_par_iter()
            .map(|i| {
                let mb = &self.members[i];
                let tr = simulate(
                    &mb.model,
                    &self.x0s[i],
                    &up,
                    self.problem.base.horizon_s,
                    self.method,
                )
                .map_err(|e| in_member(i, &mb.label, e))?;
                let final_state = tr.final_state().to_vec();
                let aim = self.aims[i].as_slice().to_vec();
                let final_error: Vec<f64> =
                    final_state.iter().zip(&aim).map(|(a, b)| a - b).collect();
                let final_error_norm = final_error
                    .iter()
                    .zip(self.ws[i].iter())
                    .map(|(e, w)| (e * w).powi(2))
                    .sum::<f64>()
                    .sqrt();
                Ok(MemberOutcome {
                    label: mb.label.clone(),
                    final_state,
                    aim,
                    final_error,
                    final_error_norm,
                    trajectory: tr,
                })
            })
            .collect()
    }

    fn evaluation(&self, pwc: &Pwc) -> Result<Evaluation> {
        let members = self.outcomes(pwc)?;
        let e: Vec<f64> = members.iter().map(|o| o.final_error_norm).collect();
        Ok(Evaluation {
            pwc: pwc.clone(),
            stats: Stats::of(&e, self.problem.objective),
            members,
            reference_trajectories: self.refs.clone(),
        })
    }

    /// Optimises one start for at most `max_iter` iterations: returns the parameters and the
    /// iterations used.
    fn optimise(&self, bounds: &Bounds, p0: &[f64], max_iter: usize) -> Result<(Vec<f64>, usize)> {
        match self.problem.objective {
            Objective::Mean => {
                let scale = 1.0 / (self.members.len() as f64).sqrt();
                let f = |p: &[f64]| -> Result<(DVector<f64>, DMatrix<f64>)> {
                    let rs = self.residuals(p)?;
                    let n = rs[0].0.len();
                    let mut r = DVector::zeros(n * rs.len());
                    let mut j = DMatrix::zeros(n * rs.len(), p.len());
                    for (i, (ri, ji)) in rs.iter().enumerate() {
                        r.rows_mut(i * n, n).copy_from(&(ri * scale));
                        j.rows_mut(i * n, n).copy_from(&(ji * scale));
                    }
                    Ok((r, j))
                };
                let out = solve_lsq(
                    f,
                    p0,
                    bounds,
                    &LsqSettings {
                        max_iter,
                        hybrid: true,
                        ftol: 1e-7,
                        ..Default::default()
                    },
                )?;
                Ok((out.p, out.iterations))
            }
            obj => scp(|p| self.residuals(p), obj, p0, bounds, max_iter),
        }
    }
}

/// Sequential convex programming for the Worst and Cvar objectives (see the module doc):
/// `f(p)` gives every member's residual and Jacobian. Returns the parameters and the number of
/// evaluations of `f` after the first.
///
/// The cone model ||r_i + J_i d|| has the Gauss-Newton curvature of each ||r_i||, not that of the
/// residuals themselves (which decides the optimum when the errors stay nonzero): alone it
/// crawls along the active members' manifold. So the subproblem adds 0.5 d' S d, S a
/// structured quasi-Newton approximation of sum_i lambda_i (r_i / ||r_i||) . r_i'' (lambda: the
/// cone duals, the members' weights in the optimality condition), updated with the structured
/// secant y = sum_i lambda_i (J_i(p + d) - J_i(p))' r_i(p + d) / ||r_i(p + d)|| (Dennis, Gay and
/// Welsch's choice for nonzero-residual least squares) by Powell-damped BFGS, which keeps S
/// positive definite so the subproblem stays convex.
pub fn scp<F>(
    f: F,
    objective: Objective,
    p0: &[f64],
    bounds: &Bounds,
    max_iter: usize,
) -> Result<(Vec<f64>, usize)>
where
    F: Fn(&[f64]) -> Result<Vec<(DVector<f64>, DMatrix<f64>)>>,
{
    let np = p0.len();
    let clamp = |p: &mut [f64]| {
        for (j, v) in p.iter_mut().enumerate() {
            *v = v.clamp(bounds.lower[j], bounds.upper[j]);
        }
    };
    let mut p = p0.to_vec();
    clamp(&mut p);
    let norms = |rs: &[(DVector<f64>, DMatrix<f64>)]| -> Vec<f64> {
        rs.iter().map(|(r, _)| r.norm()).collect()
    };
    let mut rs = f(&p)?;
    let mut phi = objective.value(&norms(&rs));
    // Column scales: the parameters' ranges (switching times in s, values in control units).
    let range: Vec<f64> = (0..np)
        .map(|j| {
            let r = bounds.upper[j] - bounds.lower[j];
            if r.is_finite() && r > 0.0 {
                r
            } else {
                1.0 + p[j].abs()
            }
        })
        .collect();
    // S in the scaled step y (d = range * y), in the residuals' unit.
    let mut s_mat = DMatrix::<f64>::zeros(np, np);
    let mut delta = 0.25;
    let mut iterations = 0;
    let mut small = 0;
    // The trust region in units of each parameter's range: below 1e-6 of it (0.26 s of a 72-h
    // horizon) nothing is left to gain that the piecewise-linear ocean data could resolve.
    while iterations < max_iter && phi > 0.0 && delta > 1e-6 {
        let step = scp_step(&rs, objective, &p, &range, bounds, delta, phi, &s_mat);
        let Some((y, model, lambda)) = step else {
            delta *= 0.25;
            iterations += 1;
            continue;
        };
        let pred = phi - model;
        if pred <= 1e-10 * phi {
            break;
        }
        iterations += 1;
        let mut trial: Vec<f64> = (0..np).map(|j| p[j] + range[j] * y[j]).collect();
        clamp(&mut trial);
        let y_max = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        match f(&trial) {
            Ok(rt) => {
                let phi_t = objective.value(&norms(&rt));
                let rho = (phi - phi_t) / pred;
                update_curvature(&mut s_mat, &rs, &rt, &lambda, &p, &trial, &range);
                if rho > 0.1 {
                    let gain = (phi - phi_t) / phi;
                    p = trial;
                    rs = rt;
                    phi = phi_t;
                    if rho > 0.75 && y_max >= 0.9 * delta {
                        delta = (2.0 * delta).min(1.0);
                    }
                    // Converged: three accepted steps in a row that gain less than 1e-6.
                    small = if gain < 1e-6 { small + 1 } else { 0 };
                    if small >= 3 {
                        break;
                    }
                } else {
                    delta = 0.25 * y_max.min(delta);
                }
            }
            Err(_) => delta = 0.25 * y_max.min(delta),
        }
    }
    Ok((p, iterations))
}

/// The Powell-damped BFGS update of the residual curvature S of [`scp`] from the step p -> q.
fn update_curvature(
    s_mat: &mut DMatrix<f64>,
    at_p: &[(DVector<f64>, DMatrix<f64>)],
    at_q: &[(DVector<f64>, DMatrix<f64>)],
    lambda: &[f64],
    p: &[f64],
    q: &[f64],
    range: &[f64],
) {
    let np = p.len();
    let sv = DVector::from_iterator(np, (0..np).map(|j| (q[j] - p[j]) / range[j]));
    let mut yv = DVector::zeros(np);
    for ((_, jp), ((rq, jq), &l)) in at_p.iter().zip(at_q.iter().zip(lambda)) {
        let nq = rq.norm();
        if l > 0.0 && nq > 0.0 {
            yv += (jq - jp).transpose() * (rq * (l / nq));
        }
    }
    for j in 0..np {
        yv[j] *= range[j];
    }
    let sy = sv.dot(&yv);
    let bs = &*s_mat * &sv;
    let sbs = sv.dot(&bs);
    if sbs <= 1e-300 {
        // First update: S = y y' / s'y where the curvature is positive.
        if sy > 0.0 {
            *s_mat += &yv * yv.transpose() / sy;
        }
        return;
    }
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let rv = &yv * theta + &bs * (1.0 - theta);
    let sr = sv.dot(&rv);
    if sr > 0.0 {
        *s_mat += &rv * rv.transpose() / sr - &bs * bs.transpose() / sbs;
    }
}

/// One convex subproblem of [`scp`] at p in the scaled step y (d = range * y): returns y, the
/// model's value at it (the linearised residuals' objective plus 0.5 y' S y, in the residuals'
/// unit) and the members' multipliers (the cone duals), or None if the cone program failed.
#[allow(clippy::too_many_arguments)]
fn scp_step(
    rs: &[(DVector<f64>, DMatrix<f64>)],
    objective: Objective,
    p: &[f64],
    range: &[f64],
    bounds: &Bounds,
    delta: f64,
    phi: f64,
    s_mat: &DMatrix<f64>,
) -> Option<(Vec<f64>, f64, Vec<f64>)> {
    let (np, mm) = (p.len(), rs.len());
    // Residuals scaled by the current objective: the cone program sees numbers of order 1.
    let s = phi.max(1e-300);
    let extra = match objective {
        Objective::Cvar { .. } => 1 + mm,
        _ => 1,
    };
    let nz = np + extra;
    let mut qp = Qp {
        n: nz,
        q: vec![0.0; nz],
        lower: vec![f64::NEG_INFINITY; nz],
        upper: vec![f64::INFINITY; nz],
        ..Default::default()
    };
    for j in 0..np {
        qp.lower[j] = ((bounds.lower[j] - p[j]) / range[j]).max(-delta);
        qp.upper[j] = ((bounds.upper[j] - p[j]) / range[j]).min(delta);
        // A tiny proximal term picks the shortest of equally good steps.
        qp.p.push((j, j, 1e-7));
        for k in j..np {
            if s_mat[(j, k)] != 0.0 {
                qp.p.push((j, k, s_mat[(j, k)] / s));
            }
        }
    }
    for c in &bounds.constraints {
        let ap: f64 = c.coeffs.iter().map(|&(j, a)| a * p[j]).sum();
        let row: Row = c.coeffs.iter().map(|&(j, a)| (j, a * range[j])).collect();
        qp.ineq.push((row, c.rhs - ap));
    }
    qp.q[np] = 1.0;
    if let Objective::Cvar { level } = objective {
        let kappa = 1.0 / ((1.0 - level) * mm as f64);
        for i in 0..mm {
            qp.q[np + 1 + i] = kappa;
            qp.lower[np + 1 + i] = 0.0;
        }
    }
    for (i, (r, j)) in rs.iter().enumerate() {
        let head: Row = match objective {
            Objective::Cvar { .. } => vec![(np, 1.0), (np + 1 + i, 1.0)],
            _ => vec![(np, 1.0)],
        };
        let mut cone = vec![(head, 0.0)];
        for k in 0..r.len() {
            let row: Row = (0..np)
                .filter(|&c| j[(k, c)] != 0.0)
                .map(|c| (c, j[(k, c)] * range[c] / s))
                .collect();
            cone.push((row, r[k] / s));
        }
        qp.socs.push(cone);
    }
    let (z, duals) = solve_qp_duals(&qp).ok()?;
    let y = z[..np].to_vec();
    let yv = DVector::from_column_slice(&y);
    let dp = DVector::from_iterator(np, (0..np).map(|c| range[c] * y[c]));
    let model: Vec<f64> = rs.iter().map(|(r, j)| (r + j * &dp).norm()).collect();
    let lambda = duals.iter().map(|d| d[0].max(0.0)).collect();
    Some((
        y,
        objective.value(&model) + 0.5 * yv.dot(&(s_mat * &yv)),
        lambda,
    ))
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
    Ok((prep.evaluation(pwc)?, on_nominal))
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
    let robust = prep.evaluation(&pwc)?;
    let nominal = prep.evaluation(&nominal_solution.pwc)?;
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
