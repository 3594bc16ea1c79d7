//! Constrained nonlinear least squares: min 0.5 ||r(p)||^2 over a box and linear inequalities.
//!
//! This is the NLP of the paper's Section III.B in the form that fits it: the final-state error has
//! n residuals (12 for ODIN, 2 for the float) with an exact Jacobian (from
//! [`crate::integrate::final_sensitivities`]), so a Levenberg-Marquardt method uses the problem's
//! structure better than a general NLP solver. Each step solves
//!   min 0.5 ||J dp + r||^2 + 0.5 lambda ||D dp||^2   s.t. the constraints at p + dp,
//! first without constraints through the n x n "push-through" form
//! dp = -D^-2 J' (J D^-2 J' + lambda I)^-1 r when parameters outnumber residuals (else the normal
//! equations (J'J + lambda D^2) dp = -J'r), and, if that
//! step leaves the feasible set: with a box only, exactly by [`box_step`] (a semismooth Newton
//! method on the n-dimensional dual, then a primal active-set method; O(n^2 p) per iteration, a
//! few iterations), with linear constraints too (or should [`box_step`] not finish) as a QP
//! (Clarabel) in a lifted form with e = J dp + r, scaled by ||r|| so that tiny residuals are still
//! solved to full relative accuracy. On the ODIN time-optimal reference (p = 640, n = 12) the box
//! step takes ~0.2 ms where the QP took ~14 ms.
//! lambda follows the gain ratio (Nielsen's rule); D is Moré's running column scaling.

mod box_step;
mod steps;

pub use box_step::{box_step, box_step_by, BoxMethod};
pub use steps::box_step_qp;

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use steps::{dense_step, lm_step, StructuredModel};

/// A linear inequality sum_j c_j p_j <= rhs.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearConstraint {
    pub coeffs: Vec<(usize, f64)>,
    pub rhs: f64,
}

/// The feasible set: a box and linear inequalities.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub constraints: Vec<LinearConstraint>,
}

impl Bounds {
    /// The linear rows hold at p, to a relative 1e-9 (the box is enforced by clamping).
    fn satisfies_rows(&self, p: &[f64]) -> bool {
        self.constraints.iter().all(|c| {
            let (ap, size) = c.coeffs.iter().fold((0.0, 0.0), |(s, m), &(j, a)| {
                (s + a * p[j], m + (a * p[j]).abs())
            });
            ap <= c.rhs + 1e-9 * (1.0 + c.rhs.abs() + size)
        })
    }

    fn feasible(&self, p: &[f64], tol: f64) -> bool {
        p.iter()
            .enumerate()
            .all(|(j, &v)| v >= self.lower[j] - tol && v <= self.upper[j] + tol)
            && self
                .constraints
                .iter()
                .all(|c| c.coeffs.iter().map(|&(j, a)| a * p[j]).sum::<f64>() <= c.rhs + tol)
    }
}

/// Solver settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LsqSettings {
    /// Maximum number of iterations (trial points).
    pub max_iter: usize,
    /// Stop when the actual and predicted relative cost reductions are below this.
    pub ftol: f64,
    /// Stop when the step is below xtol (||p|| + xtol) (in the scaled norm).
    pub xtol: f64,
    /// Initial damping relative to max(diag(J'J)).
    pub lambda0: f64,
    /// Hybrid Gauss-Newton / BFGS (Fletcher and Xu): the model Hessian is J'J after a step that
    /// cut the cost by 20% or more, otherwise a BFGS update of the previous one. For problems whose
    /// optimum keeps a residual (a PWC control cannot reach the reference's final state), where
    /// plain Gauss-Newton ignores the curvature that decides the optimum and crawls. The steps are
    /// dense in the parameters: meant for tens, not thousands, of parameters.
    ///
    /// With at least as many residuals as parameters (e.g. a linear model of 64 states and 14
    /// parameters) the quasi-Newton part is instead the structured secant of Dennis, Gay and
    /// Welsch (NL2SOL): the model is J'J of the current Jacobian plus a secant estimate S of the
    /// second-order term sum_i r_i Hess(r_i) alone (reset after a 20% cut; Gauss-Newton where
    /// J'J + S is not positive definite). There the full BFGS matrix keeps a stale J'J and
    /// crawled into the 300-iteration cap (n = 16: 0.3 s per start for a 5x larger error).
    pub hybrid: bool,
    /// How a hybrid step's QP is solved when the unconstrained step leaves the feasible set.
    pub step_qp: StepQp,
}

/// The QP of a constrained step of the hybrid method ([`LsqSettings::hybrid`]): min g'dp +
/// 0.5 dp'(B + lambda D^2) dp over the box and the linear rows (the switching times' order).
/// Both are exact for the box; they differ in the rows and in the last digits of every step,
/// and a multi-start NLP amplifies such digits into other local minima, either way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StepQp {
    /// The box by the active-set method with the free block refactored at every change of the
    /// working set (O(n^3) each), and, should that step cross a row, the rows by the
    /// interior-point QP (Clarabel): the method of earlier versions, whose results it keeps to
    /// the bit.
    #[default]
    Refactored,
    /// Box and rows by the active-set method ([`crate::qp::dense_qp`]) with the free block's
    /// Cholesky factor updated at every change (O(n^2) each; Clarabel only if that fails):
    /// exact where the interior-point QP is approximate. ODIN with 10 switchings (98
    /// parameters), where the QP was 77% of the instructions (Clarabel 57%): 1.45 -> 0.71 s,
    /// final error 0.02775 -> 0.02697; the sweep 1..12 8.5 -> 5.7 s with counts 3, 4, 8, 10
    /// and 11 5-9% better than the default's, 5-7 and 1 within 1%, and 2, 9 and 12 worse
    /// (0.2147 -> 0.2216, 0.0257 -> 0.0516, 0.0155 -> 0.0179; see docs/method.md).
    Updated,
}

impl Default for LsqSettings {
    fn default() -> Self {
        LsqSettings {
            max_iter: 100,
            ftol: 1e-12,
            xtol: 1e-10,
            lambda0: 1e-3,
            hybrid: false,
            step_qp: StepQp::Refactored,
        }
    }
}

/// The result of [`solve_lsq`].
#[derive(Debug, Clone)]
pub struct LsqOutcome {
    pub p: Vec<f64>,
    /// 0.5 ||r(p)||^2.
    pub cost: f64,
    pub residual: DVector<f64>,
    /// Accepted and rejected iterations.
    pub iterations: usize,
    /// Evaluations: residuals at trial points and Jacobians at accepted points.
    pub evaluations: usize,
}

/// A least-squares problem: the residuals r(p) alone (what a trial point needs) and with their
/// Jacobian dr/dp (what an accepted point needs), argmin's CostFunction + Jacobian split. A
/// rejected trial step then pays only r: for the PWC problem a plain simulation instead of the
/// dual-number one of the exact sensitivities. An error at p means p is not admissible. Any
/// `FnMut(&[f64]) -> Result<(r, J)>` is one (both from one call); [`Split`] pairs two functions.
pub trait Residuals {
    /// r(p).
    fn residuals(&mut self, p: &[f64]) -> Result<DVector<f64>>;
    /// r(p) and dr/dp at p.
    fn jacobian(&mut self, p: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)>;
}

impl<F> Residuals for F
where
    F: FnMut(&[f64]) -> Result<(DVector<f64>, DMatrix<f64>)>,
{
    fn residuals(&mut self, p: &[f64]) -> Result<DVector<f64>> {
        self(p).map(|(r, _)| r)
    }
    fn jacobian(&mut self, p: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)> {
        self(p)
    }
}

/// A [`Residuals`] from two functions: `.0` gives r(p), `.1` gives (r(p), dr/dp); both must
/// give the same r.
pub struct Split<R, J>(pub R, pub J);

impl<R, J> Residuals for Split<R, J>
where
    R: FnMut(&[f64]) -> Result<DVector<f64>>,
    J: FnMut(&[f64]) -> Result<(DVector<f64>, DMatrix<f64>)>,
{
    fn residuals(&mut self, p: &[f64]) -> Result<DVector<f64>> {
        (self.0)(p)
    }
    fn jacobian(&mut self, p: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)> {
        (self.1)(p)
    }
}

/// A method for min 0.5 ||r(p)||^2 over [`Bounds`] (argmin's Solver): the NLP of the PWC problem
/// is solved through this trait, so another method (e.g. a PANOC or SQP solver) has one place to
/// go. [`LevenbergMarquardt`] is the first.
pub trait LsqSolver {
    /// Minimises from `p0` with at most `max_iter` iterations.
    fn minimize(
        &self,
        problem: &mut dyn Residuals,
        p0: &[f64],
        bounds: &Bounds,
        max_iter: usize,
    ) -> Result<LsqOutcome>;
}

/// The constrained Levenberg-Marquardt method of this module ([`solve_lsq`]) with its settings.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LevenbergMarquardt(pub LsqSettings);

impl LsqSolver for LevenbergMarquardt {
    fn minimize(
        &self,
        problem: &mut dyn Residuals,
        p0: &[f64],
        bounds: &Bounds,
        max_iter: usize,
    ) -> Result<LsqOutcome> {
        let settings = LsqSettings {
            max_iter,
            ..self.0.clone()
        };
        levenberg_marquardt(problem, p0, bounds, &settings)
    }
}

/// Projects p onto the box (linear constraints are the caller's to satisfy at p0).
fn clamp(p: &mut [f64], b: &Bounds) {
    for j in 0..p.len() {
        p[j] = p[j].clamp(b.lower[j], b.upper[j]);
    }
}

/// Minimises 0.5 ||r(p)||^2 over `bounds` from `p0` (projected onto the box first).
/// `f` gives r(p) (and dr/dp: [`Residuals`]); an error at a trial point rejects that step, at p0
/// it is returned.
pub fn solve_lsq<F: Residuals>(
    mut f: F,
    p0: &[f64],
    bounds: &Bounds,
    settings: &LsqSettings,
) -> Result<LsqOutcome> {
    levenberg_marquardt(&mut f, p0, bounds, settings)
}

/// The model Hessian of the hybrid method after an accepted step `sv` from (p, J, g) to the new
/// point with (J_new, r_new, g_new) that cut the cost by `rel_cut` (see
/// [`LsqSettings::hybrid`]): J_new'J_new after a cut of 20% or more, else the BFGS update of
/// `bm` (or the structured secant model's, with at least as many residuals as parameters).
#[allow(clippy::too_many_arguments)]
fn hybrid_update(
    bm: &mut DMatrix<f64>,
    structured: Option<&mut StructuredModel>,
    sv: &DVector<f64>,
    grad: &DVector<f64>,
    grad_new: &DVector<f64>,
    j: &DMatrix<f64>,
    j_new: &DMatrix<f64>,
    r_new: &DVector<f64>,
    rel_cut: f64,
) {
    if let Some(sm) = structured {
        *bm = sm.update(sv, grad, grad_new, j, j_new, r_new, rel_cut);
    } else if rel_cut >= 0.2 {
        *bm = j_new.transpose() * j_new;
    } else {
        let yv = grad_new - grad;
        let sy = sv.dot(&yv);
        let bs = &*bm * sv;
        let sbs = sv.dot(&bs);
        if sy > 1e-12 * sv.norm() * yv.norm() && sbs > 0.0 {
            *bm += &yv * yv.transpose() / sy - &bs * bs.transpose() / sbs;
        }
    }
}

/// The method of [`solve_lsq`] run to `settings.max_iter` in one go.
fn levenberg_marquardt(
    f: &mut dyn Residuals,
    p0: &[f64],
    bounds: &Bounds,
    settings: &LsqSettings,
) -> Result<LsqOutcome> {
    let mut run = LmRun::new(f, p0, bounds, settings)?;
    run.advance(f, bounds, settings.max_iter);
    Ok(run.outcome())
}

/// A run of the method of [`solve_lsq`] that can pause after any iteration and resume
/// ([`LmRun::advance`]): the racing of [`crate::optimize`] runs its continued starts in rounds
/// and drops the poor ones between them. Paused and resumed, a run takes exactly the steps of
/// one uninterrupted run to the same iteration count (the whole state is kept: damping, scaling,
/// quasi-Newton model, the pending Jacobian). The Jacobian at an accepted point is evaluated
/// when the next iteration needs it (never after the last), every trial point pays the
/// residuals alone.
pub struct LmRun {
    settings: LsqSettings,
    p: Vec<f64>,
    r: DVector<f64>,
    j: DMatrix<f64>,
    cost: f64,
    /// Moré's running column scaling D^2.
    d2: Vec<f64>,
    /// Damping (negative: not yet set from the first Jacobian).
    lambda: f64,
    /// Nielsen's growth factor of lambda after a rejected step.
    nu: f64,
    grad: DVector<f64>,
    /// The hybrid method's model Hessian (0 x 0 without `hybrid`).
    bm: DMatrix<f64>,
    structured: Option<StructuredModel>,
    /// An accepted step (s, relative cut) whose Jacobian is still to be evaluated at p.
    pending: Option<(DVector<f64>, f64)>,
    iterations: usize,
    evaluations: usize,
    /// Converged or stopped: no further iteration would change it.
    done: bool,
}

impl LmRun {
    /// The run at `p0` (projected onto the box): its residuals and Jacobian evaluated, no
    /// iteration taken. `settings.max_iter` is not used ([`LmRun::advance`] takes the limit).
    pub fn new(
        f: &mut dyn Residuals,
        p0: &[f64],
        bounds: &Bounds,
        settings: &LsqSettings,
    ) -> Result<LmRun> {
        let np = p0.len();
        if bounds.lower.len() != np || bounds.upper.len() != np {
            return Err(Error::input(
                "bounds",
                format!("need {np} lower and upper bounds"),
            ));
        }
        let mut p = p0.to_vec();
        clamp(&mut p, bounds);
        let (r, j) = f.jacobian(&p)?;
        let cost = 0.5 * r.norm_squared();
        let grad = j.transpose() * &r;
        let bm = if settings.hybrid {
            j.transpose() * &j
        } else {
            DMatrix::zeros(0, 0)
        };
        // At least as many residuals as parameters: the hybrid's quasi-Newton part is the
        // structured secant of the second-order term alone (see `LsqSettings::hybrid`).
        let structured = (settings.hybrid && r.len() >= np).then(|| StructuredModel::new(np));
        Ok(LmRun {
            settings: settings.clone(),
            p,
            r,
            j,
            cost,
            d2: vec![0.0f64; np],
            lambda: -1.0,
            nu: 2.0,
            grad,
            bm,
            structured,
            pending: None,
            iterations: 0,
            evaluations: 1,
            done: false,
        })
    }

    /// Iterations taken so far (accepted and rejected trial points).
    pub fn iterations(&self) -> usize {
        self.iterations
    }

    /// 0.5 ||r(p)||^2 at the current point.
    pub fn cost(&self) -> f64 {
        self.cost
    }

    /// Converged or stopped (a step too small, no decrease predicted, damping overflow): more
    /// iterations would not move it.
    pub fn done(&self) -> bool {
        self.done || self.cost <= 0.0
    }

    /// Iterates until `until` iterations in all have been taken or the run is [`done`](Self::done).
    /// `f` and `bounds` must be those of [`LmRun::new`].
    pub fn advance(&mut self, f: &mut dyn Residuals, bounds: &Bounds, until: usize) {
        let np = self.p.len();
        let LmRun {
            settings,
            p,
            r,
            j,
            cost,
            d2,
            lambda,
            nu,
            grad,
            bm,
            structured,
            pending,
            iterations,
            evaluations,
            done,
        } = self;
        // The step for the damping a rejected trial leads to (lambda nu), computed on a core
        // that would otherwise idle while the trial point is evaluated: (lambda's bits, step).
        let mut ahead: Option<(u64, Result<DVector<f64>>)> = None;
        while !*done && *iterations < until && *cost > 0.0 {
            if let Some((sv, rel_cut)) = pending.take() {
                ahead = None;
                // r is that of the residuals alone (the same numbers); a Jacobian that cannot be
                // evaluated where the residuals could ends the run at this (admissible) point.
                let Ok((_, jt)) = f.jacobian(p) else {
                    *done = true;
                    break;
                };
                *evaluations += 1;
                let grad_new = jt.transpose() * &*r;
                if settings.hybrid {
                    hybrid_update(
                        bm,
                        structured.as_mut(),
                        &sv,
                        grad,
                        &grad_new,
                        j,
                        &jt,
                        r,
                        rel_cut,
                    );
                }
                *grad = grad_new;
                *j = jt;
            }
            *iterations += 1;
            for c in 0..np {
                d2[c] = d2[c].max(j.column(c).norm_squared()).max(1e-12);
            }
            if *lambda < 0.0 {
                *lambda = settings.lambda0 * d2.iter().cloned().fold(0.0, f64::max);
            }
            let gauss_newton = std::sync::OnceLock::new();
            let model_at = |lambda: f64| -> &DMatrix<f64> {
                match &*structured {
                    Some(sm) if !sm.usable(bm, d2, lambda) => {
                        gauss_newton.get_or_init(|| j.transpose() * &*j)
                    }
                    _ => &*bm,
                }
            };
            // The step at `lambda` with the model at `lambda`.
            let step_at = |model: &DMatrix<f64>, lambda: f64| {
                if settings.hybrid {
                    dense_step(model, grad, d2, lambda, p, bounds, settings.step_qp)
                } else {
                    lm_step(j, r, d2, lambda, p, bounds)
                }
            };
            let model = model_at(*lambda);
            // A step is a function of (p, J, r, the model, d2, lambda) alone, and none but lambda
            // changes after a rejected trial: the step computed ahead is the one this iteration
            // would compute, to the bit. It runs only where a core is free to take it (a job
            // left to this thread is skipped), so it never delays a busy machine; and only on a
            // thread of the pool (a call from outside would move every step into the pool).
            let (step, next) = match ahead.take() {
                Some((bits, st)) if bits == lambda.to_bits() => (st, None),
                _ if rayon::current_thread_index().is_none() => (step_at(model, *lambda), None),
                _ => {
                    let next_lambda = *lambda * *nu;
                    rayon::join_context(
                        |_| step_at(model, *lambda),
                        |ctx| {
                            ctx.migrated().then(|| {
                                let st = step_at(model_at(next_lambda), next_lambda);
                                (next_lambda.to_bits(), st)
                            })
                        },
                    )
                }
            };
            // A step that failed, or (from an inexact QP) leaves the linear constraints, is
            // rejected like a bad one: more damping.
            let dp = match step {
                Ok(dp)
                    if bounds
                        .satisfies_rows(&(0..np).map(|c| p[c] + dp[c]).collect::<Vec<f64>>()) =>
                {
                    ahead = next;
                    dp
                }
                _ => {
                    *lambda *= 10.0;
                    if !lambda.is_finite() || *lambda > 1e30 {
                        *done = true;
                        break;
                    }
                    continue;
                }
            };
            let pred = if settings.hybrid {
                -(grad.dot(&dp) + 0.5 * dp.dot(&(model * &dp)))
            } else {
                *cost - 0.5 * (&*j * &dp + &*r).norm_squared()
            };
            let mut trial: Vec<f64> = (0..np).map(|c| p[c] + dp[c]).collect();
            clamp(&mut trial, bounds);
            let step_norm = (0..np).map(|c| d2[c] * dp[c] * dp[c]).sum::<f64>().sqrt();
            let p_norm = (0..np).map(|c| d2[c] * p[c] * p[c]).sum::<f64>().sqrt();
            if pred <= 0.0 || step_norm <= settings.xtol * (p_norm + settings.xtol) {
                *done = true;
                break;
            }
            *evaluations += 1;
            match f.residuals(&trial) {
                Ok(rt) => {
                    let ct = 0.5 * rt.norm_squared();
                    let rho = (*cost - ct) / pred;
                    if rho > 1e-4 {
                        let rel_actual = (*cost - ct) / *cost;
                        let rel_pred = pred / *cost;
                        let sv = DVector::from_iterator(np, (0..np).map(|c| trial[c] - p[c]));
                        *pending = Some((sv, rel_actual));
                        *p = trial;
                        *r = rt;
                        *cost = ct;
                        *lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                        *nu = 2.0;
                        if rel_actual.abs() < settings.ftol && rel_pred < settings.ftol {
                            *done = true;
                            break;
                        }
                    } else {
                        *lambda *= *nu;
                        *nu *= 2.0;
                    }
                }
                Err(_) => {
                    *lambda *= *nu;
                    *nu *= 2.0;
                }
            }
            if !lambda.is_finite() || *lambda > 1e30 {
                *done = true;
                break;
            }
        }
    }

    /// Where the run stands: the current point and its cost.
    pub fn outcome(&self) -> LsqOutcome {
        LsqOutcome {
            p: self.p.clone(),
            cost: self.cost,
            residual: self.r.clone(),
            iterations: self.iterations,
            evaluations: self.evaluations,
        }
    }
}
