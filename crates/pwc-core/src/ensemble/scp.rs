//! Sequential convex programming for the worst-member and CVaR objectives (see [`super`]): the
//! cone subproblem of the linearised members' errors with a structured quasi-Newton curvature.

use super::Objective;
use crate::error::Result;
use crate::lsq::Bounds;
use crate::qp::{solve_qp_duals, Qp, Row};
use nalgebra::{DMatrix, DVector};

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
