//! The damped steps of [`super::solve_lsq`]: the Levenberg-Marquardt step with its push-through
//! form and constrained fall-backs, the lifted QP step (Clarabel), the hybrid method's dense
//! step and its structured quasi-Newton model ([`StructuredModel`], for problems with at least as
//! many residuals as parameters).

use super::box_step::{box_step_warm, BoxMethod};
use super::{Bounds, StepQp};
use crate::error::Result;
use crate::qp::{box_qp, dense_qp, solve_qp, Factor, Qp, Row};
use nalgebra::{DMatrix, DVector};

/// The constrained LM step (see the module doc).
pub(super) fn lm_step(
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    p: &[f64],
    b: &Bounds,
) -> Result<DVector<f64>> {
    let (nr, np) = (j.nrows(), j.ncols());
    let mut z0 = None;
    let unconstrained = if nr <= np {
        // Unconstrained: dp = -D^-2 J' (J D^-2 J' + lambda I)^-1 r.
        let mut jd = j.clone();
        for c in 0..np {
            jd.column_mut(c).scale_mut(1.0 / d2[c]);
        }
        let mut k = &jd * j.transpose();
        for i in 0..nr {
            k[(i, i)] += lambda;
        }
        k.cholesky().map(|ch| {
            let y = ch.solve(r);
            let dp = -(jd.transpose() * &y);
            z0 = Some(y);
            dp
        })
    } else {
        // More residuals than parameters: the same step by the normal equations
        // (J'J + lambda D^2) dp = -J'r.
        let mut h = j.transpose() * j;
        for c in 0..np {
            h[(c, c)] += lambda * d2[c];
        }
        h.cholesky().map(|ch| -ch.solve(&(j.transpose() * r)))
    };
    if let Some(dp) = unconstrained {
        let trial: Vec<f64> = (0..np).map(|c| p[c] + dp[c]).collect();
        if b.feasible(&trial, 1e-12) {
            return Ok(dp);
        }
    }
    let lo: Vec<f64> = (0..np).map(|c| b.lower[c] - p[c]).collect();
    let hi: Vec<f64> = (0..np).map(|c| b.upper[c] - p[c]).collect();
    if b.constraints.is_empty() {
        if let Some(dp) = box_step_warm(BoxMethod::Auto, j, r, d2, lambda, &lo, &hi, z0.as_ref()) {
            return Ok(dp);
        }
    }
    lifted_qp_step(j, r, d2, lambda, &lo, &hi, &rows_for_step(b, p))
}

/// The linear rows a'p <= rhs of `b` written for the step from p: a'dp <= rhs - a'p.
fn rows_for_step(b: &Bounds, p: &[f64]) -> Vec<(Row, f64)> {
    b.constraints
        .iter()
        .map(|c| {
            let ap: f64 = c.coeffs.iter().map(|&(jj, a)| a * p[jj]).sum();
            (c.coeffs.clone(), c.rhs - ap)
        })
        .collect()
}

/// The damped step by Clarabel:
///   min 0.5 ||J dp + r||^2 + 0.5 lambda ||D dp||^2  s.t.  lo <= dp <= hi,  a' dp <= c (`ineq`),
/// in the lifted variables z = (y, e) with dp = s y, e = (J dp + r)/s, s = ||r||.
fn lifted_qp_step(
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    lo: &[f64],
    hi: &[f64],
    ineq: &[(Row, f64)],
) -> Result<DVector<f64>> {
    let (nr, np) = (j.nrows(), j.ncols());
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
        qp.lower[c] = lo[c] / s;
        qp.upper[c] = hi[c] / s;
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
    for (row, rhs) in ineq {
        qp.ineq.push((row.clone(), rhs / s));
    }
    let z = solve_qp(&qp)?;
    Ok(DVector::from_iterator(np, z[..np].iter().map(|v| v * s)))
}

/// The box-constrained damped step by the interior-point QP (Clarabel), as `lm_step` uses it for
/// linear constraints: the reference for [`super::box_step`].
pub fn box_step_qp(
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    lo: &[f64],
    hi: &[f64],
) -> Result<DVector<f64>> {
    lifted_qp_step(j, r, d2, lambda, lo, hi, &[])
}

/// The damped step of the hybrid method: min g' dp + 0.5 dp' (B + lambda D^2) dp over the
/// feasible set at p + dp, its QP solved as `qp` says.
pub(super) fn dense_step(
    bm: &DMatrix<f64>,
    g: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    p: &[f64],
    b: &Bounds,
    qp: StepQp,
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
    let factor = match qp {
        StepQp::Refactored => Factor::Refactored,
        StepQp::Updated => Factor::Updated,
    };
    if let Some(dp) = box_qp(&h, g, &lo, &hi, factor) {
        let trial: Vec<f64> = (0..np).map(|c| p[c] + dp[c]).collect();
        if b.feasible(&trial, 1e-12) {
            return Ok(DVector::from_vec(dp));
        }
    }
    if qp == StepQp::Updated && !b.constraints.is_empty() {
        // The rows too, exactly: the active-set QP from dp = 0 (feasible, since p is).
        let rows = rows_for_step(b, p);
        let rows: Vec<(&[(usize, f64)], f64)> =
            rows.iter().map(|(r, v)| (r.as_slice(), *v)).collect();
        let x0: Vec<f64> = (0..np).map(|i| 0.0f64.clamp(lo[i], hi[i])).collect();
        if let Some(dp) = dense_qp(&h, g, &lo, &hi, &rows, &x0, factor) {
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
    qp.ineq = rows_for_step(b, p);
    Ok(DVector::from_vec(solve_qp(&qp)?))
}

/// The structured model of the hybrid method when residuals are at least as many as parameters:
/// B = J'J + S, with S ~ sum_i r_i Hess(r_i) by the secant update of Dennis, Gay and Welsch
/// (NL2SOL): the secant condition B_new s = y (y = g_new - g_old, the gradient change) is asked
/// of S alone, S_new s = y# with y# = (J_new - J_old)' r_new, by the symmetric update closest to
/// S in the norm weighted by y, after sizing S by min(1, |s'y#| / |s'S s|).
pub(super) struct StructuredModel {
    s: DMatrix<f64>,
}

impl StructuredModel {
    pub(super) fn new(np: usize) -> Self {
        StructuredModel {
            s: DMatrix::zeros(np, np),
        }
    }

    /// B + lambda D^2 is positive definite (else the step takes the Gauss-Newton model).
    pub(super) fn usable(&self, bm: &DMatrix<f64>, d2: &[f64], lambda: f64) -> bool {
        let mut h = bm.clone();
        for (c, d) in d2.iter().enumerate() {
            h[(c, c)] += lambda * d;
        }
        h.cholesky().is_some()
    }

    /// After an accepted step `sv` from (J, g) to (J_new, r_new, g_new) that cut the cost by
    /// `rel_cut` (relative): S updated (reset to 0 after a cut of 20% or more, where
    /// Gauss-Newton works), and the new model J_new'J_new + S.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn update(
        &mut self,
        sv: &DVector<f64>,
        grad: &DVector<f64>,
        grad_new: &DVector<f64>,
        j: &DMatrix<f64>,
        j_new: &DMatrix<f64>,
        r_new: &DVector<f64>,
        rel_cut: f64,
    ) -> DMatrix<f64> {
        if rel_cut >= 0.2 {
            self.s.fill(0.0);
        } else {
            let y = grad_new - grad;
            let y_sharp = grad_new - j.transpose() * r_new;
            self.secant(sv, &y, &y_sharp);
        }
        j_new.transpose() * j_new + &self.s
    }

    /// The sized Dennis-Gay-Welsch update; skipped unless s'y > 0.
    fn secant(&mut self, s: &DVector<f64>, y: &DVector<f64>, y_sharp: &DVector<f64>) {
        let ys = y.dot(s);
        if ys.is_nan() || ys <= 1e-12 * y.norm() * s.norm() {
            return;
        }
        let sss = s.dot(&(&self.s * s)).abs();
        if sss > 0.0 {
            self.s *= (s.dot(y_sharp).abs() / sss).min(1.0);
        }
        let v = y_sharp - &self.s * s;
        let vs = v.dot(s);
        self.s +=
            (&v * y.transpose() + y * v.transpose()) / ys - (y * y.transpose()) * (vs / (ys * ys));
    }
}
