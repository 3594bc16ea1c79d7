//! The error bounds of the paper: Theorem 1 (eq. 3) along a pair of trajectories, and the
//! a-priori bound (16) for given switching times.
//!
//! **Theorem 1, eq. (3).** With (x*, u*) the reference and (x~, u~) the PWC pair,
//! l(t) >= mu(dF/dx(xi, u*(t), t)) for xi on the segment [x*(t), x~(t)],
//! delta(t) = ||F(x~, u*, t) - F(x~, u~, t)|| and rho = ||x*(0) - x~(0)||,
//! ||x*(t) - x~(t)|| <= gamma(t), gamma' = l gamma + delta, gamma(0) = rho.
//! Here l(t) is the maximum of mu over 5 points of the segment and delta(t) is evaluated exactly;
//! on every grid interval (the grid contains every control knot, so both controls are constant
//! on it) l and delta are replaced by their maxima at the interval's ends and middle, and gamma is
//! propagated exactly for those constants. Because the segment and the interval are sampled,
//! this is a careful *estimate* of the theorem's bound, not a proof; the tests check it against
//! the actual error at every grid time.
//!
//! **Eq. (16).** For switching times t_0 = 0 < t_1 < ... < t_sigma < T and piece lengths Delta_k,
//! eps(T) <= sum_k ||delta u_k|| e(Delta_k, l_k) prod_{i > k} exp(l_i Delta_i),
//! with ||delta u_k|| = (k_g / 2) ||range of u* on piece k|| (the error of the midrange PWC value),
//! k_g = max ||dF/du|| (= ||g(x)||, eq. 14) and l_k = max mu(dF/dx) over the reference trajectory on
//! piece k, and e(Delta, l) = (e^{l Delta} - 1) / l. The paper prints the propagation factor as
//! {l_i Delta_i}; iterating (15) through Theorem 1 gives exp(l_i Delta_i), which is what is used
//! (the literal product would shrink errors whenever l_i Delta_i < 1 and is not a bound).

use crate::error::Result;
use crate::integrate::Trajectory;
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::{eval, input_matrix, state_jacobian, System};

/// (e^{l d} - 1) / l, continuous at l = 0 (= d).
pub fn e_bar(d: f64, l: f64) -> f64 {
    if (l * d).abs() < 1e-8 {
        d * (1.0 + 0.5 * l * d)
    } else {
        (l * d).exp_m1() / l
    }
}

/// The Theorem-1 bound over time.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Theorem1 {
    /// Grid times (s).
    pub t: Vec<f64>,
    /// gamma(t): the bound on ||x*(t) - x~(t)||.
    pub bound: Vec<f64>,
    /// The actual ||x*(t) - x~(t)|| in the same norm.
    pub actual: Vec<f64>,
    /// l(t) and delta(t) sampled at the grid times (right limits).
    pub l: Vec<f64>,
    pub delta: Vec<f64>,
}

impl Theorem1 {
    /// The bound at the horizon.
    pub fn final_bound(&self) -> f64 {
        *self.bound.last().unwrap()
    }
}

/// The time grid: every knot of both controls plus `n_uniform` equal steps on [0, T].
fn grid(horizon: f64, a: &Signal, b: &Signal, n_uniform: usize) -> Vec<f64> {
    let mut ts: Vec<f64> = (0..=n_uniform)
        .map(|k| horizon * k as f64 / n_uniform as f64)
        .collect();
    ts.extend(
        a.knots
            .iter()
            .chain(b.knots.iter())
            .copied()
            .filter(|&t| t > 0.0 && t < horizon),
    );
    ts.sort_by(|x, y| x.partial_cmp(y).unwrap());
    ts.dedup_by(|x, y| (*x - *y).abs() <= 1e-12 * horizon);
    ts
}

/// mu(dF/dx) maximised over 5 points of the segment [xa, xb], with control u at time t.
fn l_on_segment<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xa: &[f64],
    xb: &[f64],
    u: &[f64],
    t: f64,
) -> Result<f64> {
    let mut l = f64::NEG_INFINITY;
    for s in [0.0, 0.25, 0.5, 0.75, 1.0] {
        let xi: Vec<f64> = xa.iter().zip(xb).map(|(a, b)| a + s * (b - a)).collect();
        l = l.max(norm.log_norm(&state_jacobian(sys, &xi, u, t)?));
    }
    Ok(l)
}

/// Theorem 1 (eq. 3) along the reference trajectory `xr` (control `ur`) and the PWC trajectory
/// `xp` (control `up`), on a grid of the knots plus `n_uniform` steps.
pub fn theorem1<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    xp: &Trajectory,
    up: &Signal,
    horizon: f64,
    n_uniform: usize,
) -> Result<Theorem1> {
    let ts = grid(horizon, ur, up, n_uniform.max(1));
    let diff = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x - y).collect::<Vec<f64>>();
    // l and delta at time t, with the controls of the grid interval holding t (side decides
    // which one at a knot: the interval starting at t or ending at t).
    let at = |t: f64, tc: f64| -> Result<(f64, f64)> {
        let (a, b) = (xr.sample(t), xp.sample(t));
        let (u_ref, u_pwc) = (ur.value_at(tc), up.value_at(tc));
        let l = l_on_segment(sys, norm, &a, &b, u_ref, t)?;
        let d = norm.vector(&diff(
            eval(sys, &b, u_ref, t)?.as_slice(),
            eval(sys, &b, u_pwc, t)?.as_slice(),
        ));
        Ok((l, d))
    };
    let x0r = xr.sample(0.0);
    let mut gamma = norm.vector(&diff(&x0r, &xp.sample(0.0)));
    let mut out = Theorem1 {
        t: vec![0.0],
        bound: vec![gamma],
        actual: vec![gamma],
        l: vec![],
        delta: vec![],
    };
    for w in ts.windows(2) {
        let (t0, t1) = (w[0], w[1]);
        let tm = 0.5 * (t0 + t1);
        let (la, da) = at(t0, tm)?;
        let (lm, dm) = at(tm, tm)?;
        let (lb, db) = at(t1, tm)?;
        let (l, d) = (la.max(lm).max(lb), da.max(dm).max(db));
        let h = t1 - t0;
        gamma = (l * h).exp() * gamma + d * e_bar(h, l);
        out.l.push(la);
        out.delta.push(da);
        out.t.push(t1);
        out.bound.push(gamma);
        out.actual
            .push(norm.vector(&diff(&xr.sample(t1), &xp.sample(t1))));
    }
    Ok(out)
}

/// The a-priori bound (16) for the switching times `switching_times` (s) on [0, horizon], along
/// the reference trajectory `xr` under `ur`; `n_samples` samples per piece (at least the knots).
pub fn eq16<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    switching_times: &[f64],
    horizon: f64,
    n_samples: usize,
) -> Result<f64> {
    let mut knots = vec![0.0];
    knots.extend_from_slice(switching_times);
    knots.push(horizon);
    let mut terms = vec![];
    for w in knots.windows(2) {
        let (a, b) = (w[0], w[1]);
        // Sample times: the piece's reference knots (both sides) and a uniform grid.
        let mut ts: Vec<f64> = (0..=n_samples.max(2))
            .map(|k| a + (b - a) * k as f64 / n_samples.max(2) as f64)
            .collect();
        ts.extend(ur.knots.iter().copied().filter(|&t| t > a && t < b));
        ts.sort_by(|x, y| x.partial_cmp(y).unwrap());
        let m = ur.dim();
        let (mut lo, mut hi) = (vec![f64::INFINITY; m], vec![f64::NEG_INFINITY; m]);
        let (mut kg, mut l) = (0.0f64, f64::NEG_INFINITY);
        for (i, &t) in ts.iter().enumerate() {
            // The control on the side of t that lies inside the piece.
            let tc = if i + 1 == ts.len() {
                0.5 * (t + ts[i - 1])
            } else {
                0.5 * (t + ts[i + 1])
            };
            let u = ur.value_at(tc);
            for j in 0..m {
                lo[j] = lo[j].min(u[j]);
                hi[j] = hi[j].max(u[j]);
            }
            let x = xr.sample(t);
            kg = kg.max(norm.matrix(&input_matrix(sys, &x, u, t)?));
            l = l.max(norm.log_norm(&state_jacobian(sys, &x, u, t)?));
        }
        let range: Vec<f64> = (0..m).map(|j| hi[j] - lo[j]).collect();
        let du = 0.5 * kg * norm.control_vector(&range);
        terms.push((du, b - a, l));
    }
    let mut total = 0.0;
    for k in 0..terms.len() {
        let (du, d, l) = terms[k];
        let growth: f64 = terms[k + 1..].iter().map(|&(_, di, li)| li * di).sum();
        total += du * e_bar(d, l) * growth.exp();
    }
    Ok(total)
}
