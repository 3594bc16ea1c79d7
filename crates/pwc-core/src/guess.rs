//! The initial guess of Section III.B (eqs. 17-19): switching-time placements and, per piece,
//! the constant value that best reproduces the reference's effect on the dynamics.
//!
//! **Values (eq. 19).** On a piece [a, b], with samples t_k of the reference trajectory x*(t_k)
//! and control u*_k, and weights w_k = e^{-L(t_k)} (L(t) = int_a^t l, l = mu(dF/dx) along the
//! reference: an error made early in the piece grows the longest),
//! - control-affine systems: v = argmin_{v in U} sum_k w_k ||g(x_k)(u*_k - v)||^2, a convex QP in
//!   m variables, solved exactly by Clarabel (the box makes a plain normal-equation solve wrong as
//!   soon as a bound is active, and an active-set method would be more code for no gain);
//! - other systems (the float): v = argmin_{v in U} sum_k w_k ||F(x_k, u*_k, t_k) - F(x_k, v, t_k)||^2,
//!   not convex (the current is piecewise linear in depth): for one control a global search on a
//!   fine grid of U (every grid value at once at each sample, [`System::rhs_controls`], which the
//!   float answers from one horizontal and time interpolation) refined by golden section; for several controls Levenberg-Marquardt from the
//!   weighted mean. Candidates where the model has no value (no ocean data there) are skipped.
//!
//! The squared weighted 2-norm is used whatever the bound norm (eq. 19 as printed).
//!
//! **Switching times.** Evenly spaced; at the reference's largest jumps; and the optimal
//! segmentation: the times that minimise the sum over pieces of the eq. (19) misfit (box ignored,
//! g frozen along the reference), found exactly over a candidate grid by dynamic programming.

use crate::error::{Error, Result};
use crate::integrate::Trajectory;
use crate::lognorm::Norm;
use crate::lsq::{solve_lsq, Bounds, LsqSettings};
use crate::qp::{solve_qp, Qp};
use crate::signal::{Pwc, Signal};
use crate::system::{eval, input_matrix, state_jacobian, System};
use nalgebra::{DMatrix, DVector};

/// One sample of the reference on a piece.
struct Sample {
    t: f64,
    x: Vec<f64>,
    u: Vec<f64>,
    w: f64,
}

/// Samples of the reference on [a, b]: `n` equal sub-intervals' midpoints, with weights
/// (sub-interval length) x e^{-L(t)}.
fn samples<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    a: f64,
    b: f64,
    n: usize,
) -> Result<Vec<Sample>> {
    let h = (b - a) / n as f64;
    let mut out = Vec::with_capacity(n);
    let mut big_l = 0.0;
    let mut l_prev: Option<f64> = None;
    for k in 0..n {
        let t = a + (k as f64 + 0.5) * h;
        let x = xr.sample(t);
        let u = ur.value_at(t).to_vec();
        let l = norm.log_norm(&state_jacobian(sys, &x, &u, t)?);
        big_l += match l_prev {
            None => l * 0.5 * h,
            Some(lp) => 0.5 * (l + lp) * h,
        };
        l_prev = Some(l);
        out.push(Sample {
            t,
            x,
            u,
            w: h * (-big_l).exp(),
        });
    }
    Ok(out)
}

fn weights_of(norm: &Norm, n: usize) -> Vec<f64> {
    match norm {
        Norm::Weighted2(d) => d.clone(),
        _ => vec![1.0; n],
    }
}

/// The eq. (19) value on one piece.
fn piece_value<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    smp: &[Sample],
    lower: &[f64],
    upper: &[f64],
) -> Result<Vec<f64>> {
    let m = lower.len();
    let n = sys.n_states();
    let dw = weights_of(norm, n);
    if sys.is_control_affine() {
        // P = sum w G'G, q = -sum w G'G u*.
        let mut p = DMatrix::<f64>::zeros(m, m);
        let mut q = DVector::<f64>::zeros(m);
        for s in smp {
            let mut g = input_matrix(sys, &s.x, &s.u, s.t)?;
            for i in 0..n {
                g.row_mut(i).scale_mut(dw[i]);
            }
            let gtg = g.transpose() * &g;
            q -= &gtg * DVector::from_column_slice(&s.u) * s.w;
            p += gtg * s.w;
        }
        let scale = p.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-300);
        let mut qp = Qp {
            n: m,
            q: q.iter().map(|v| v / scale).collect(),
            lower: lower.to_vec(),
            upper: upper.to_vec(),
            ..Default::default()
        };
        for i in 0..m {
            for j in i..m {
                // A tiny ridge keeps directions g does not see at the box centre's side.
                let ridge = if i == j { 1e-12 } else { 0.0 };
                qp.p.push((i, j, p[(i, j)] / scale + ridge));
            }
        }
        return solve_qp(&qp);
    }
    // Not control-affine: sum_k w_k ||F(x_k, u*_k) - F(x_k, v)||^2.
    let targets: Vec<DVector<f64>> = smp
        .iter()
        .map(|s| eval(sys, &s.x, &s.u, s.t))
        .collect::<Result<_>>()?;
    // The misfit of each of the candidate values `vs` (m each, one after another; None where
    // the model has no value at some sample), all candidates at once per sample
    // ([`System::rhs_controls`]).
    let misfits = |vs: &[f64]| -> Vec<Option<f64>> {
        let k = vs.len() / m;
        let mut cost = vec![Some(0.0); k];
        let (mut fv, mut has_value) = (vec![0.0; k * n], vec![false; k]);
        for (s, f) in smp.iter().zip(&targets) {
            sys.rhs_controls(&s.x, vs, s.t, &mut fv, &mut has_value);
            for (j, c) in cost.iter_mut().enumerate() {
                let fj = &fv[j * n..(j + 1) * n];
                *c = c.filter(|_| has_value[j]).map(|c| {
                    c + s.w
                        * (0..n)
                            .map(|i| ((f[i] - fj[i]) * dw[i]).powi(2))
                            .sum::<f64>()
                });
            }
        }
        cost
    };
    if m == 1 {
        let grid = 400;
        let at = |k: usize| lower[0] + (upper[0] - lower[0]) * k as f64 / grid as f64;
        let candidates: Vec<f64> = (0..=grid).map(at).collect();
        let mut best: Option<(f64, usize)> = None;
        for (k, c) in misfits(&candidates).into_iter().enumerate() {
            if let Some(c) = c {
                if best.is_none_or(|(bc, _)| c < bc) {
                    best = Some((c, k));
                }
            }
        }
        let (_, k) = best.ok_or_else(|| {
            Error::Model(
                "no control value in the box has model data along this piece of the reference"
                    .into(),
            )
        })?;
        // Golden section on the bracket around the best grid point.
        let (mut lo, mut hi) = (at(k.saturating_sub(1)), at((k + 1).min(grid)));
        let g = 0.5 * (5f64.sqrt() - 1.0);
        // Both candidates of a step at once.
        let f = |v: [f64; 2]| {
            let c = misfits(&v);
            [0, 1].map(|i| c[i].unwrap_or(f64::INFINITY))
        };
        for _ in 0..40 {
            let (c, d) = (hi - g * (hi - lo), lo + g * (hi - lo));
            let [fc, fd] = f([c, d]);
            if fc < fd {
                hi = d;
            } else {
                lo = c;
            }
        }
        let v = 0.5 * (lo + hi);
        let [fv, fk] = f([v, at(k)]);
        return Ok(vec![if fv <= fk { v } else { at(k) }]);
    }
    // Several controls: LM from the weighted mean of u*.
    let wsum: f64 = smp.iter().map(|s| s.w).sum();
    let mut v0: Vec<f64> = (0..m)
        .map(|j| smp.iter().map(|s| s.w * s.u[j]).sum::<f64>() / wsum)
        .collect();
    for j in 0..m {
        v0[j] = v0[j].clamp(lower[j], upper[j]);
    }
    let res = |v: &[f64]| -> Result<(DVector<f64>, DMatrix<f64>)> {
        let mut r = DVector::zeros(smp.len() * n);
        let mut jac = DMatrix::zeros(smp.len() * n, m);
        for (k, (s, f)) in smp.iter().zip(&targets).enumerate() {
            let fv = eval(sys, &s.x, v, s.t)?;
            let b = input_matrix(sys, &s.x, v, s.t)?;
            for i in 0..n {
                let c = s.w.sqrt() * dw[i];
                r[k * n + i] = c * (fv[i] - f[i]);
                for j in 0..m {
                    jac[(k * n + i, j)] = c * b[(i, j)];
                }
            }
        }
        Ok((r, jac))
    };
    let out = solve_lsq(
        res,
        &v0,
        &Bounds {
            lower: lower.to_vec(),
            upper: upper.to_vec(),
            constraints: vec![],
        },
        &LsqSettings::default(),
    )?;
    Ok(out.p)
}

/// Eq. (19) values for the pieces of the given switching times (`n_samples` per piece).
#[allow(clippy::too_many_arguments)]
pub fn values_for_times<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    times: &[f64],
    horizon: f64,
    lower: &[f64],
    upper: &[f64],
    n_samples: usize,
) -> Result<Pwc> {
    let mut knots = vec![0.0];
    knots.extend_from_slice(times);
    knots.push(horizon);
    let mut values = vec![];
    for w in knots.windows(2) {
        let smp = samples(sys, norm, xr, ur, w[0], w[1], n_samples)?;
        values.push(piece_value(sys, norm, &smp, lower, upper)?);
    }
    Pwc::new(times.to_vec(), values, horizon)
}

/// sigma evenly spaced switching times on (0, T).
pub fn even_times(sigma: usize, horizon: f64) -> Vec<f64> {
    (1..=sigma)
        .map(|i| horizon * i as f64 / (sigma + 1) as f64)
        .collect()
}

/// The PWC control that samples u* at the start of each of sigma + 1 equal pieces (the paper's
/// naive initial guess), clamped to the box.
pub fn sampled_reference(
    ur: &Signal,
    sigma: usize,
    horizon: f64,
    lower: &[f64],
    upper: &[f64],
) -> Result<Pwc> {
    let times = even_times(sigma, horizon);
    let mut starts = vec![0.0];
    starts.extend_from_slice(&times);
    let values = starts
        .iter()
        .map(|&t| {
            ur.value_at(t)
                .iter()
                .enumerate()
                .map(|(j, v)| v.clamp(lower[j], upper[j]))
                .collect()
        })
        .collect();
    Pwc::new(times, values, horizon)
}

/// Candidate switching instants: the reference's knots, or a uniform grid of `max_candidates`
/// when it has more knots than that.
fn candidates(ur: &Signal, horizon: f64, max_candidates: usize) -> Vec<f64> {
    let inner: Vec<f64> = ur
        .knots
        .iter()
        .copied()
        .filter(|&t| t > 0.0 && t < horizon)
        .collect();
    let mut c = vec![0.0];
    if inner.len() <= max_candidates {
        c.extend(inner);
    } else {
        c.extend((1..max_candidates).map(|k| horizon * k as f64 / max_candidates as f64));
    }
    c.push(horizon);
    c
}

/// Pushes times apart so that every piece is at least `min_dwell` long (s); None if impossible.
pub fn enforce_dwell(times: &mut [f64], horizon: f64, min_dwell: f64) -> Option<()> {
    let s = times.len();
    if (s + 1) as f64 * min_dwell > horizon {
        return None;
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let eps = 1e-9 * horizon;
    let gap = min_dwell.max(eps);
    for i in 0..s {
        let lo = if i == 0 { gap } else { times[i - 1] + gap };
        times[i] = times[i].max(lo);
    }
    for i in (0..s).rev() {
        let hi = if i + 1 == s {
            horizon - gap
        } else {
            times[i + 1] - gap
        };
        times[i] = times[i].min(hi);
    }
    Some(())
}

/// The sigma reference knots with the largest jumps (relative to the box range), at least
/// max(min_dwell, T / (4 (sigma + 1))) apart.
pub fn largest_jump_times(
    ur: &Signal,
    sigma: usize,
    horizon: f64,
    lower: &[f64],
    upper: &[f64],
    min_dwell: f64,
) -> Vec<f64> {
    let mut jumps: Vec<(f64, f64)> = (1..ur.values.len())
        .filter(|&k| ur.knots[k] < horizon)
        .map(|k| {
            let size: f64 = (0..ur.dim())
                .map(|j| {
                    ((ur.values[k][j] - ur.values[k - 1][j]) / (upper[j] - lower[j]).max(1e-300))
                        .powi(2)
                })
                .sum();
            (size, ur.knots[k])
        })
        .collect();
    jumps.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
    let sep = min_dwell.max(horizon / (4.0 * (sigma + 1) as f64));
    let mut chosen: Vec<f64> = vec![];
    for (_, t) in &jumps {
        if chosen.len() == sigma {
            break;
        }
        if *t >= sep && *t <= horizon - sep && chosen.iter().all(|c| (c - t).abs() >= sep) {
            chosen.push(*t);
        }
    }
    // Fill up with evenly spaced times if the reference has too few jumps.
    for t in even_times(sigma, horizon) {
        if chosen.len() == sigma {
            break;
        }
        if chosen.iter().all(|c| (c - t).abs() >= 1e-6 * horizon) {
            chosen.push(t);
        }
    }
    chosen.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let _ = enforce_dwell(&mut chosen, horizon, min_dwell);
    chosen
}

/// The switching times minimising sum over pieces of the (unconstrained) eq. (19) misfit,
/// exactly over the candidate grid, by dynamic programming. Pieces shorter than `min_dwell`
/// are not allowed.
pub fn segmentation_times<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    sigma: usize,
    horizon: f64,
    min_dwell: f64,
) -> Result<Vec<f64>> {
    if sigma == 0 {
        return Ok(vec![]);
    }
    let mut c = candidates(ur, horizon, 240);
    if c.len() - 1 < sigma + 1 {
        // Fewer cells than pieces (more switchings than the reference has): the longest cells
        // are halved until there are as many as pieces, one piece each (all the dynamic
        // programme below could choose). u* is constant on a cell between its knots, so the
        // split costs no misfit and the times keep the reference's own (eq. 16 then stays 0 for
        // a PWC reference), where evenly spaced times ignore them. Should a halved cell be
        // shorter than the dwell, evenly spaced times, as before.
        while c.len() - 1 < sigma + 1 {
            let k = (0..c.len() - 1)
                .max_by(|&a, &b| (c[a + 1] - c[a]).total_cmp(&(c[b + 1] - c[b])))
                .expect("at least one cell");
            c.insert(k + 1, 0.5 * (c[k] + c[k + 1]));
        }
        if c.windows(2).any(|w| w[1] - w[0] < min_dwell) {
            return Ok(even_times(sigma, horizon));
        }
        return Ok(c[1..=sigma].to_vec());
    }
    let cells = c.len() - 1;
    let m = ur.dim();
    let n = sys.n_states();
    let dw = weights_of(norm, n);
    // Per cell: P = sum w G'G, q = sum w G'G u, r = sum w u'G'G u (3 samples per cell).
    let mut cp = vec![DMatrix::<f64>::zeros(m, m)];
    let mut cq = vec![DVector::<f64>::zeros(m)];
    let mut cr = vec![0.0];
    for k in 0..cells {
        let (a, b) = (c[k], c[k + 1]);
        let (mut p, mut q, mut r) = (DMatrix::zeros(m, m), DVector::zeros(m), 0.0);
        for s in 0..3 {
            let t = a + (b - a) * (s as f64 + 0.5) / 3.0;
            let x = xr.sample(t);
            let u = ur.value_at(t);
            let mut g = input_matrix(sys, &x, u, t)?;
            for i in 0..n {
                g.row_mut(i).scale_mut(dw[i]);
            }
            let gtg = g.transpose() * g * ((b - a) / 3.0);
            let uv = DVector::from_column_slice(u);
            let gu = &gtg * &uv;
            r += uv.dot(&gu);
            q += gu;
            p += gtg;
        }
        cp.push(&cp[k] + p);
        cq.push(&cq[k] + q);
        cr.push(cr[k] + r);
    }
    // cost(i, j): misfit of one piece over cells i..j (candidates c[i]..c[j]).
    let trace_scale = cp[cells].trace().max(1e-300) / (m as f64 * cells as f64);
    let mut cost = vec![f64::INFINITY; (cells + 1) * (cells + 1)];
    for i in 0..cells {
        for j in i + 1..=cells {
            if c[j] - c[i] < min_dwell {
                continue;
            }
            let mut p = &cp[j] - &cp[i];
            let q = &cq[j] - &cq[i];
            let r = cr[j] - cr[i];
            for d in 0..m {
                p[(d, d)] += 1e-10 * trace_scale;
            }
            let v = match p.clone().cholesky() {
                Some(ch) => r - q.dot(&ch.solve(&q)),
                None => r,
            };
            cost[i * (cells + 1) + j] = v.max(0.0);
        }
    }
    // best[k][j]: k + 1 pieces covering cells 0..j.
    let pieces = sigma + 1;
    let mut best = vec![vec![f64::INFINITY; cells + 1]; pieces];
    let mut arg = vec![vec![0usize; cells + 1]; pieces];
    for j in 1..=cells {
        best[0][j] = cost[j];
    }
    for k in 1..pieces {
        for j in k + 1..=cells {
            for i in k..j {
                let v = best[k - 1][i] + cost[i * (cells + 1) + j];
                if v < best[k][j] {
                    best[k][j] = v;
                    arg[k][j] = i;
                }
            }
        }
    }
    if !best[pieces - 1][cells].is_finite() {
        return Err(Error::input(
            "control.min_dwell",
            format!(
                "no {pieces} pieces of at least {min_dwell} s fit the reference's candidate times"
            ),
        ));
    }
    let mut times = vec![0.0; sigma];
    let mut j = cells;
    for k in (1..pieces).rev() {
        j = arg[k][j];
        times[k - 1] = c[j];
    }
    Ok(times)
}
