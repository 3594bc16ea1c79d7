//! The damped steps of [`super::solve_lsq`]: the Levenberg-Marquardt step with its push-through
//! form and constrained fall-backs, the lifted QP step (Clarabel) and the hybrid method's dense
//! step.

use super::box_step::{box_step_warm, BoxMethod};
use super::Bounds;
use crate::error::Result;
use crate::qp::{box_qp, solve_qp, Qp, Row};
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
    let ineq: Vec<(Row, f64)> = b
        .constraints
        .iter()
        .map(|c| {
            let ap: f64 = c.coeffs.iter().map(|&(jj, a)| a * p[jj]).sum();
            (c.coeffs.clone(), c.rhs - ap)
        })
        .collect();
    lifted_qp_step(j, r, d2, lambda, &lo, &hi, &ineq)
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
/// feasible set at p + dp.
pub(super) fn dense_step(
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
