//! Constrained nonlinear least squares: min 0.5 ||r(p)||^2 over a box and linear inequalities.
//!
//! This is the NLP of the paper's Section III.B in the form that fits it: the final-state error has
//! n residuals (12 for ODIN, 2 for the float) with an exact Jacobian (from
//! [`crate::integrate::final_sensitivities`]), so a Levenberg-Marquardt method uses the problem's
//! structure better than a general NLP solver. Each step solves
//!   min 0.5 ||J dp + r||^2 + 0.5 lambda ||D dp||^2   s.t. the constraints at p + dp,
//! first without constraints through the n x n "push-through" form
//! dp = -D^-2 J' (J D^-2 J' + lambda I)^-1 r (cheap when parameters outnumber residuals), and, if that
//! step leaves the feasible set, as a QP (Clarabel) in a lifted form with e = J dp + r, scaled by
//! ||r|| so that tiny residuals are still solved to full relative accuracy.
//! lambda follows the gain ratio (Nielsen's rule); D is Moré's running column scaling.

use crate::error::{Error, Result};
use crate::qp::{box_qp, solve_qp, Qp, Row};
use nalgebra::{DMatrix, DVector};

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
    /// Maximum number of iterations (Jacobian evaluations).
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
    pub hybrid: bool,
}

impl Default for LsqSettings {
    fn default() -> Self {
        LsqSettings {
            max_iter: 100,
            ftol: 1e-12,
            xtol: 1e-10,
            lambda0: 1e-3,
            hybrid: false,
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
    /// Residual/Jacobian evaluations.
    pub evaluations: usize,
}

/// Projects p onto the box (linear constraints are the caller's to satisfy at p0).
fn clamp(p: &mut [f64], b: &Bounds) {
    for j in 0..p.len() {
        p[j] = p[j].clamp(b.lower[j], b.upper[j]);
    }
}

/// The constrained LM step (see the module doc).
fn lm_step(
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    p: &[f64],
    b: &Bounds,
) -> Result<DVector<f64>> {
    let (nr, np) = (j.nrows(), j.ncols());
    // Unconstrained: dp = -D^-2 J' (J D^-2 J' + lambda I)^-1 r.
    let mut jd = j.clone();
    for c in 0..np {
        jd.column_mut(c).scale_mut(1.0 / d2[c]);
    }
    let mut k = &jd * j.transpose();
    for i in 0..nr {
        k[(i, i)] += lambda;
    }
    if let Some(ch) = k.cholesky() {
        let y = ch.solve(r);
        let dp = -(jd.transpose() * y);
        let trial: Vec<f64> = (0..np).map(|c| p[c] + dp[c]).collect();
        if b.feasible(&trial, 1e-12) {
            return Ok(dp);
        }
    }
    // Constrained: variables z = (y, e) with dp = s y, e = (J dp + r)/s, s = ||r||.
    let s = r.norm().max(1e-300);
    let nz = np + nr;
    let mut qp = Qp {
        n: nz,
        q: vec![0.0; nz],
        lower: vec![f64::NEG_INFINITY; nz],
        upper: vec![f64::INFINITY; nz],
        ..Default::default()
    };
    for c in 0..np {
        qp.p.push((c, c, lambda * d2[c]));
        qp.lower[c] = (b.lower[c] - p[c]) / s;
        qp.upper[c] = (b.upper[c] - p[c]) / s;
    }
    for i in 0..nr {
        qp.p.push((np + i, np + i, 1.0));
        let mut row: Row = (0..np)
            .filter(|&c| j[(i, c)] != 0.0)
            .map(|c| (c, j[(i, c)]))
            .collect();
        row.push((np + i, -1.0));
        qp.eq.push((row, -r[i] / s));
    }
    for c in &b.constraints {
        let ap: f64 = c.coeffs.iter().map(|&(jj, a)| a * p[jj]).sum();
        qp.ineq.push((c.coeffs.clone(), (c.rhs - ap) / s));
    }
    let z = solve_qp(&qp)?;
    Ok(DVector::from_iterator(np, z[..np].iter().map(|v| v * s)))
}

/// The damped step of the hybrid method: min g' dp + 0.5 dp' (B + lambda D^2) dp over the
/// feasible set at p + dp.
fn dense_step(
    bm: &DMatrix<f64>,
    g: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    p: &[f64],
    b: &Bounds,
) -> Result<DVector<f64>> {
    let np = p.len();
    let mut h = bm.clone();
    for c in 0..np {
        h[(c, c)] += lambda * d2[c];
    }
    if let Some(ch) = h.clone().cholesky() {
        let dp = -ch.solve(g);
        let trial: Vec<f64> = (0..np).map(|c| p[c] + dp[c]).collect();
        if b.feasible(&trial, 1e-12) {
            return Ok(dp);
        }
    }
    // Box only (the time-ordering rows are rarely active): the exact active-set box QP.
    let lo: Vec<f64> = (0..np).map(|c| b.lower[c] - p[c]).collect();
    let hi: Vec<f64> = (0..np).map(|c| b.upper[c] - p[c]).collect();
    if let Some(dp) = box_qp(&h, g, &lo, &hi) {
        let trial: Vec<f64> = (0..np).map(|c| p[c] + dp[c]).collect();
        if b.feasible(&trial, 1e-12) {
            return Ok(DVector::from_vec(dp));
        }
    }
    let scale = (0..np)
        .map(|c| h[(c, c)].abs())
        .fold(0.0, f64::max)
        .max(1e-300);
    let mut qp = Qp {
        n: np,
        q: g.iter().map(|v| v / scale).collect(),
        lower: vec![0.0; np],
        upper: vec![0.0; np],
        ..Default::default()
    };
    for i in 0..np {
        qp.lower[i] = b.lower[i] - p[i];
        qp.upper[i] = b.upper[i] - p[i];
        for j in i..np {
            if h[(i, j)] != 0.0 {
                qp.p.push((i, j, h[(i, j)] / scale));
            }
        }
    }
    for c in &b.constraints {
        let ap: f64 = c.coeffs.iter().map(|&(jj, a)| a * p[jj]).sum();
        qp.ineq.push((c.coeffs.clone(), c.rhs - ap));
    }
    Ok(DVector::from_vec(solve_qp(&qp)?))
}

/// Minimises 0.5 ||r(p)||^2 over `bounds` from `p0` (projected onto the box first).
/// `f(p)` returns (r(p), dr/dp); an error at a trial point rejects that step, at p0 it is returned.
pub fn solve_lsq<F>(
    mut f: F,
    p0: &[f64],
    bounds: &Bounds,
    settings: &LsqSettings,
) -> Result<LsqOutcome>
where
    F: FnMut(&[f64]) -> Result<(DVector<f64>, DMatrix<f64>)>,
{
    let np = p0.len();
    if bounds.lower.len() != np || bounds.upper.len() != np {
        return Err(Error::input(
            "bounds",
            format!("need {np} lower and upper bounds"),
        ));
    }
    let mut p = p0.to_vec();
    clamp(&mut p, bounds);
    let (mut r, mut j) = f(&p)?;
    let mut evaluations = 1;
    let mut cost = 0.5 * r.norm_squared();
    let mut d2 = vec![0.0f64; np];
    let mut lambda = -1.0;
    let mut iterations = 0;
    let mut nu = 2.0;
    let mut grad = j.transpose() * &r;
    let mut bm = if settings.hybrid {
        j.transpose() * &j
    } else {
        DMatrix::zeros(0, 0)
    };
    while iterations < settings.max_iter && cost > 0.0 {
        iterations += 1;
        for c in 0..np {
            d2[c] = d2[c].max(j.column(c).norm_squared()).max(1e-12);
        }
        if lambda < 0.0 {
            lambda = settings.lambda0 * d2.iter().cloned().fold(0.0, f64::max);
        }
        let step = if settings.hybrid {
            dense_step(&bm, &grad, &d2, lambda, &p, bounds)
        } else {
            lm_step(&j, &r, &d2, lambda, &p, bounds)
        };
        let dp = match step {
            Ok(dp) => dp,
            Err(_) => {
                lambda *= 10.0;
                continue;
            }
        };
        let pred = if settings.hybrid {
            -(grad.dot(&dp) + 0.5 * dp.dot(&(&bm * &dp)))
        } else {
            cost - 0.5 * (&j * &dp + &r).norm_squared()
        };
        let mut trial: Vec<f64> = (0..np).map(|c| p[c] + dp[c]).collect();
        clamp(&mut trial, bounds);
        let step_norm = (0..np).map(|c| d2[c] * dp[c] * dp[c]).sum::<f64>().sqrt();
        let p_norm = (0..np).map(|c| d2[c] * p[c] * p[c]).sum::<f64>().sqrt();
        if pred <= 0.0 || step_norm <= settings.xtol * (p_norm + settings.xtol) {
            break;
        }
        match f(&trial) {
            Ok((rt, jt)) => {
                evaluations += 1;
                let ct = 0.5 * rt.norm_squared();
                let rho = (cost - ct) / pred;
                if rho > 1e-4 {
                    let rel_actual = (cost - ct) / cost;
                    let rel_pred = pred / cost;
                    let grad_new = jt.transpose() * &rt;
                    if settings.hybrid {
                        if rel_actual >= 0.2 {
                            bm = jt.transpose() * &jt;
                        } else {
                            let sv = DVector::from_iterator(np, (0..np).map(|c| trial[c] - p[c]));
                            let yv = &grad_new - &grad;
                            let sy = sv.dot(&yv);
                            let bs = &bm * &sv;
                            let sbs = sv.dot(&bs);
                            if sy > 1e-12 * sv.norm() * yv.norm() && sbs > 0.0 {
                                bm += &yv * yv.transpose() / sy - &bs * bs.transpose() / sbs;
                            }
                        }
                    }
                    grad = grad_new;
                    p = trial;
                    r = rt;
                    j = jt;
                    cost = ct;
                    lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                    nu = 2.0;
                    if rel_actual.abs() < settings.ftol && rel_pred < settings.ftol {
                        break;
                    }
                } else {
                    lambda *= nu;
                    nu *= 2.0;
                }
            }
            Err(_) => {
                evaluations += 1;
                lambda *= nu;
                nu *= 2.0;
            }
        }
        if !lambda.is_finite() || lambda > 1e30 {
            break;
        }
    }
    Ok(LsqOutcome {
        p,
        cost,
        residual: r,
        iterations,
        evaluations,
    })
}
