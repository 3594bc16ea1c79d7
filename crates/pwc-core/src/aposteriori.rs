//! The a-posteriori bound on the final error of a PWC control: the first-order term through the
//! state-transition matrix, which keeps the cancellation inside the integral that Theorem 1
//! (eq. 3) and eq. (16) lose by taking norms first, plus a second-order remainder enclosed by
//! interval arithmetic over the tube between the two trajectories ([`crate::interval`]).
//!
//! # The identity
//! Let t_0 = 0 < t_1 < ... < t_K = T be the steps of the reference trajectory x* as integrated
//! (the reference control u* is constant on each), Psi_k the RK4 step t_k -> t_{k+1} under u*
//! (the integration step of [`crate::integrate`], written generically here so that it runs on
//! intervals), y_k = x~(t_k) the PWC trajectory and e_k = y_k - x*_k. For *any* matrices J_k,
//!   e_{k+1} = J_k e_k + c_k + (M_k - J_k) e_k,
//!   c_k = (y_{k+1} - Psi_k(y_k)) + (Psi_k(x*_k) - x*_{k+1}),
//!   M_k = int_0^1 DPsi_k(x*_k + s e_k) ds,
//! because Psi_k(y_k) - Psi_k(x*_k) = M_k e_k (mean value theorem). The first bracket of c_k is
//! what the PWC control does differently over the step (the control difference delta of
//! Theorem 1, integrated over the step); the second is the reference's own rounding against the
//! step map (zero in exact arithmetic). Unrolled,
//!   e_K = Phi(K, 0) e_0 + sum_k Phi(K, k+1) (c_k + q_k),  Phi(K, j) = J_{K-1} ... J_j,
//!   q_k = (M_k - J_k) e_k.
//! z = Phi(K, 0) e_0 + sum_k Phi(K, k+1) c_k is the first-order term: the variational equation
//! along the tube, and exactly e_K for a linear system (M_k = J_k). q_k is second order: M_k
//! lies in the interval Jacobian [DPsi_k(B_k)] over the box B_k = hull(y_k, x*_k) (it contains
//! the segment), so with J_k = mid [DPsi_k(B_k)], |M_k - J_k| <= rad [DPsi_k(B_k)] =
//! O(|e_k| h), and |q_k| = O(|e_k|^2 h).
//!
//! # The bound
//! Everything above is evaluated in interval arithmetic with outward rounding: the steps
//! Psi_k(y_k), Psi_k(x*_k) at points, the Jacobian over B_k (through the models' generic `rhs`
//! with [`crate::interval::Enclosure`] lanes), the products Phi (interval matrices, backward),
//! and the sums. The result is an interval vector containing e_K; the bound is the norm of its
//! magnitudes, in any of the problem's norms (componentwise enclosures need no logarithmic norm).
//! For a linear system the enclosure is e_K's rounding; in general the excess over the actual
//! error is the propagated radius of the q_k, second order in the error along the way.
//!
//! # Tightening: pieces of the segment
//! The radius of [DPsi_k(B_k)] is first order in |e_k|, and interval arithmetic over a box that
//! holds a whole segment overestimates it (on ODIN ~18x per step, and |Phi| another ~4x).
//! Splitting the segment into p pieces, M_k = sum_p L_p mean_p, each mean in the Jacobian over
//! its own (p times smaller) box, divides the radius by ~p (first-order form); the second-order
//! form encloses a piece's mean as DPsi(x_m) + [-1, 1] L rad\[G\] / 4 with G = D^2 Psi \[e, .\]
//! ([`crate::interval::Enclosure2`]: the first-order variation integrates to zero over the
//! piece) and falls like 1 / p^2, third order in |e|, at ~4 times the cost per piece. A first
//! pass with one first-order piece per step gives each step's contribution c_k to the final
//! radius; the refinement then gives step k p_k ~ sqrt(c_k) pieces ([`allocate`]: the radius
//! sum c_k / p_k for the fewest pieces sum p_k), scaled so that the predicted radius is [`TAIL`]
//! of the first pass's. Measured on ODIN with 2 switchings (actual error 0.215, max 2.2 over time,
//! 240 steps): 1 piece 139 (650x); the former allocation (12 pieces on the steps holding 98% of
//! the radius, ~2300 step Jacobians) 14.7 (68x); this one at the same cost (2251) 12.7 (59x),
//! 1576 Jacobians for 19.2 (89x). Second-order pieces cost ~4 times as much and give 11.9 (55x)
//! for 4036: where the error is this large, first-order pieces are the cheaper way; the
//! second-order form wins as the error shrinks (`tests/aposteriori.rs`: halving the error
//! divides its excess by ~8 instead of ~4).
//!
//! # What it proves (`rigorous`)
//! The identity holds for *any* sequence y_1 .. y_{K-1}: only y_0 = x~(0) and y_K = x~(T) must be
//! the PWC trajectory's own values (they are: both are step points). So reading the PWC
//! trajectory at the reference's steps through its cubic-Hermite dense output (where its steps
//! differ: around its switching times, and wherever the reference has knots off the step grid)
//! cannot break the bound; an interpolation error there enters c_k and is cancelled by the next
//! step's J_k to first order (exactly for a linear system). x* are the reference's RK4 steps and
//! Psi_k its step map, with the control of that step at the RK4 stage times: the held value, or
//! with rate limits ([`System::rate_limits`], the float's w_max) the applied ramp, so that both
//! trajectories are the ones flown and c_k's second bracket is rounding only. The enclosure
//! therefore bounds the reported final error of the model as integrated. It is `rigorous` when
//! the model declares its `rhs` exact in interval arithmetic (`System::interval_exact`: every
//! value it takes over a box enclosed, e.g. the float's gridded currents evaluated on every cell
//! a box touches, not looked up at the box's midpoint), no branch on an interval was undecided
//! ([`crate::interval::take_undecided`]) and the result is finite (a tube that leaves the
//! model's domain, e.g. a box of float positions touching land, gives an infinite bound). The RK4
//! discretisation error against the exact ODE solutions is not part of it (the error of the
//! model as integrated is bounded, not that of the continuous model; for the 400-step default
//! grid on ODIN that error is ~1e-6 of the final error). Not sampled anywhere: no maximum can
//! hide between samples, which is what Theorem 1's sampled l(t) can miss.
//!
//! # When it cannot be tight
//! The remainder is second order in the distance between the trajectories *along the way*,
//! not in the final error. When a PWC control lands on the reference's end point after parting
//! from it (the float at 2 switchings against the planner's end point: 1e-8 m at T, 8.7 km
//! apart at mid-horizon), the bound certifies only that the two end points agree to within the
//! remainder of that tube (383 m there). Where the final error is of the size of the tube
//! (the float aiming at the planner's goal: 174 m, bound 510 m, 2.9x) it is tight.
//!
//! The step map Psi_k and its enclosures are in [`step`]; here the terms of each step, the
//! backward pass and the refinement.

pub mod step;
pub use step::{
    increment_and_jacobian, increment_enclosure, reference_controls, rk4_increment, rk4_step,
    step_enclosure, step_jacobian_enclosure, step_second_order, StageControls,
};

use crate::error::Result;
use crate::integrate::Trajectory;
use crate::interval::{take_undecided, Interval};
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::System;
use rayon::prelude::*;

/// The a-posteriori bound of a PWC control against the reference.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Aposteriori {
    /// An upper bound on ||x~(T) - x*(T)|| in the norm it was computed in.
    pub bound: f64,
    /// ||z(T)||: the first-order term (the midpoint of its enclosure).
    pub first_order: f64,
    /// Norm of the enclosure's radius at T: what the remainder and the rounding add at most.
    pub radius: f64,
    /// True where the bound provably holds for the trajectories as integrated (module doc).
    pub rigorous: bool,
    /// Steps of the reference trajectory used.
    pub steps: usize,
    /// Interval Jacobians of a step evaluated in all (the cost: one per step in the first pass,
    /// one per piece of each refined step, four for a second-order piece).
    pub evaluations: usize,
}

impl Aposteriori {
    /// No bound (infinite, not rigorous): some step of the tube has no enclosure.
    fn unbounded(steps: usize) -> Self {
        Aposteriori {
            bound: f64::INFINITY,
            first_order: f64::INFINITY,
            radius: f64::INFINITY,
            rigorous: false,
            steps,
            evaluations: steps,
        }
    }
}

/// a - b for floats, enclosed.
fn diff(a: f64, b: f64) -> Interval {
    Interval::point(a).sub(Interval::point(b))
}

/// An upper bound on the norm of a vector of magnitudes (outward-rounded).
pub fn norm_upper(norm: &Norm, mag: &[f64]) -> f64 {
    let p = |v: f64| Interval::point(v);
    let sum = |it: &mut dyn Iterator<Item = Interval>| it.fold(Interval::ZERO, |a, b| a.add(b));
    let v = match norm {
        Norm::One => sum(&mut mag.iter().map(|&m| p(m))),
        Norm::Inf => p(mag.iter().cloned().fold(0.0, f64::max)),
        Norm::Two => sum(&mut mag.iter().map(|&m| p(m).sqr())).sqrt(),
        Norm::Weighted2(d) => {
            sum(&mut mag.iter().zip(d).map(|(&m, &w)| p(m).scale(w).sqr())).sqrt()
        }
    };
    if mag.iter().any(|m| !m.is_finite()) {
        f64::INFINITY
    } else {
        v.hi
    }
}

/// What one step contributes: g_k = c_k + q_k, the c_k alone, and J_k (row-major, floats).
/// Also the terms of the rounding propagation of [`crate::bound::validated`].
pub(crate) struct StepTerms {
    pub(crate) g: Vec<Interval>,
    pub(crate) c: Vec<Interval>,
    pub(crate) j: Vec<f64>,
    pub(crate) undecided: bool,
}

#[allow(clippy::too_many_arguments)]
fn step_terms<S: System + ?Sized>(
    sys: &S,
    t: (f64, f64),
    u: StageControls,
    y: (&[f64], &[f64]),
    r: (&[f64], &[f64]),
    pieces: usize,
    second: bool,
    lti_jacobian: Option<&[Interval]>,
) -> Result<StepTerms> {
    let n = y.0.len();
    let h = t.1 - t.0;
    take_undecided();
    let py = step_enclosure(sys, y.0, u, t.0, h)?;
    let pr = step_enclosure(sys, r.0, u, t.0, h)?;
    // M_k = int_0^1 DPsi(x(s)) ds over the segment x(s) = x* + s e, as the mean over p equal
    // pieces. On a piece [s0, s1] of length L with midpoint x_m: DPsi(x(s)) = DPsi(x_m) +
    // int_{s_m}^{s} G, G = d/ds DPsi in [G] over the piece's box; the centre of [G] integrates
    // to 0 over the piece, so the piece's mean lies in DPsi(x_m) + [-1, 1] L rad[G] / 4
    // (third order in |e|). The first-order enclosure [DPsi(box)] holds too: intersected.
    let dir: Vec<Interval> = (0..n).map(|i| diff(y.0[i], r.0[i])).collect();
    let at = |i: usize, s: Interval| Interval::point(r.0[i]).add(dir[i].mul(s));
    let mut m = vec![Interval::ZERO; n * n];
    if !second {
        // The first-order form: M_k in the mean of the Jacobians over the boxes of `pieces`
        // (at least 1) equal pieces of the segment (the radius falls like 1 / pieces).
        let p = pieces.max(1);
        for piece in 0..p {
            let (p0, p1) = (
                Interval::point(piece as f64 / p as f64),
                Interval::point((piece + 1) as f64 / p as f64),
            );
            let b: Vec<Interval> = (0..n).map(|i| at(i, p0).hull(at(i, p1))).collect();
            let jb = match lti_jacobian {
                Some(j) => j.to_vec(),
                None => step_jacobian_enclosure(sys, &b, u, t.0, h)?,
            };
            let len = p1.sub(p0);
            for k in 0..n * n {
                m[k] = m[k].add(jb[k].mul(len));
            }
        }
    }
    let pieces = if second { pieces } else { 0 };
    for piece in 0..pieces {
        // Float ends shared by neighbouring pieces, 0 and 1 exact; lengths and midpoints enclosed.
        let (s0, s1) = (
            piece as f64 / pieces as f64,
            (piece + 1) as f64 / pieces as f64,
        );
        let (p0, p1) = (Interval::point(s0), Interval::point(s1));
        let len = p1.sub(p0);
        let b: Vec<Interval> = (0..n).map(|i| at(i, p0).hull(at(i, p1))).collect();
        let sm = p0.add(p1).mul(Interval::point(0.5));
        let xm: Vec<Interval> = (0..n).map(|i| at(i, sm)).collect();
        let jm = step_jacobian_enclosure(sys, &xm, u, t.0, h)?;
        let (jb, g) = step_second_order(sys, &b, &dir, u, t.0, h)?;
        for k in 0..n * n {
            let w = Interval::point(g[k].rad()).mul(len).scale(0.25).hi;
            let second = jm[k].add(Interval::new(-w, w));
            m[k] = m[k].add(second.intersect(jb[k]).mul(len));
        }
    }
    let undecided = take_undecided();
    let j: Vec<f64> = m.iter().map(|v| v.mid()).collect();
    let e: Vec<Interval> = (0..n).map(|i| diff(y.0[i], r.0[i])).collect();
    let c: Vec<Interval> = (0..n)
        .map(|i| {
            Interval::point(y.1[i])
                .sub(py[i])
                .add(pr[i].sub(Interval::point(r.1[i])))
        })
        .collect();
    let g = (0..n)
        .map(|i| {
            let mut q = Interval::ZERO;
            for k in 0..n {
                q = q.add(m[i * n + k].sub(Interval::point(j[i * n + k])).mul(e[k]));
            }
            c[i].add(q)
        })
        .collect();
    Ok(StepTerms { g, c, j, undecided })
}

/// acc += P v for the interval matrix P (row-major n x n).
fn add_product(acc: &mut [Interval], p: &[Interval], v: &[Interval]) {
    let n = acc.len();
    for i in 0..n {
        let mut s = acc[i];
        for k in 0..n {
            s = s.add(p[i * n + k].mul(v[k]));
        }
        acc[i] = s;
    }
}

/// From this many states on, [`times`] takes the midpoint-radius product of
/// [`crate::interval::matmul`] (two float GEMMs) instead of the entrywise interval products.
const MIDPOINT_RADIUS_FROM: usize = 32;

/// P J for the interval matrix P and the float matrix J (both row-major n x n): O(n^3) per step,
/// the bulk of the bound for a large dense model. From [`MIDPOINT_RADIUS_FROM`] states on by
/// float matrix products, below (and for non-finite entries) entrywise.
fn times(p: &[Interval], j: &[f64], n: usize) -> Vec<Interval> {
    if n >= MIDPOINT_RADIUS_FROM {
        if let Some(out) = crate::interval::matmul::interval_times_point(p, j, n) {
            return out;
        }
    }
    let mut out = vec![Interval::ZERO; n * n];
    let row = |(i, out): (usize, &mut [Interval])| {
        for k in 0..n {
            let pik = p[i * n + k];
            if pik == Interval::ZERO {
                continue;
            }
            for c in 0..n {
                let jkc = j[k * n + c];
                if jkc != 0.0 {
                    out[c] = out[c].add(pik.scale(jkc));
                }
            }
        }
    };
    if n >= 32 {
        out.par_chunks_mut(n).enumerate().for_each(row);
    } else {
        out.chunks_mut(n).enumerate().for_each(row);
    }
    out
}

/// At most this many pieces per refined step.
pub const PIECES: usize = 32;
/// Refine with the second-order form (radius ~ 1 / pieces^2 from 2 pieces on) rather than the
/// first-order one (radius ~ 1 / pieces, a quarter of the cost per piece).
pub const SECOND: bool = false;
/// The refinement aims at a predicted final radius of at most this fraction of the first pass's
/// ([`allocate`]).
pub const TAIL: f64 = 0.1;

/// The a-posteriori bound in `norm` for the PWC trajectory `xp` against the reference
/// trajectory `xr` under `ur` (module doc), with [`PIECES`] and [`TAIL`]. Both must start at
/// t = 0 and end at the horizon.
pub fn aposteriori<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    xp: &Trajectory,
) -> Result<Aposteriori> {
    aposteriori_with(sys, norm, xr, ur, xp, PIECES, SECOND, TAIL)
}

/// The backward pass: the enclosure of e_K, of the first-order term z_K, and each step's
/// contribution to the radius of e_K's enclosure (sum over i of (|Phi(K, k+1)| rad g_k)_i).
pub(crate) fn propagate(
    steps: &[StepTerms],
    e0: &[Interval],
) -> (Vec<Interval>, Vec<Interval>, Vec<f64>) {
    let n = e0.len();
    let mut p = vec![Interval::ZERO; n * n];
    for i in 0..n {
        p[i * n + i] = Interval::point(1.0);
    }
    let mut acc = vec![Interval::ZERO; n];
    let mut first = vec![Interval::ZERO; n];
    let mut contribution = vec![0.0; steps.len()];
    for (k, s) in steps.iter().enumerate().rev() {
        let rad: Vec<f64> = s.g.iter().map(|v| v.rad()).collect();
        contribution[k] = (0..n)
            .map(|i| (0..n).map(|j| p[i * n + j].mag() * rad[j]).sum::<f64>())
            .sum();
        add_product(&mut acc, &p, &s.g);
        add_product(&mut first, &p, &s.c);
        p = times(&p, &s.j, n);
    }
    add_product(&mut acc, &p, e0);
    add_product(&mut first, &p, e0);
    (acc, first, contribution)
}

/// Pieces per step for the refinement: the first pass's contributions `c` (radius added at T
/// with one piece) fall like c_k / p_k^order with p_k pieces, so the predicted radius
/// sum_k c_k / p_k^order at a total cost of sum_k p_k pieces is smallest with
/// p_k ~ c_k^(1 / (order + 1)) (Lagrange). The scale is the largest for which the predicted radius
/// is at most `target` of the first pass's (bisection); at most `max_pieces` per step, at least 1.
pub fn allocate(c: &[f64], order: i32, max_pieces: usize, target: f64) -> Vec<usize> {
    let total: f64 = c.iter().sum();
    let exponent = 1.0 / (order as f64 + 1.0);
    let at = |scale: f64| -> Vec<usize> {
        c.iter()
            .map(|&ck| {
                let p = (ck.max(0.0) / scale).powf(exponent).ceil();
                if p.is_finite() {
                    (p as usize).clamp(1, max_pieces.max(1))
                } else {
                    max_pieces.max(1)
                }
            })
            .collect()
    };
    let predicted = |p: &[usize]| -> f64 {
        c.iter()
            .zip(p)
            .map(|(&ck, &pk)| ck / (pk as f64).powi(order))
            .sum()
    };
    // scale = total: every p_k = 1; scale -> 0: every p_k = max_pieces.
    let (mut lo, mut hi) = (total * 1e-12, total.max(f64::MIN_POSITIVE));
    if predicted(&at(lo)) > target * total {
        return at(lo);
    }
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if predicted(&at(mid)) <= target * total {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    at(lo)
}

/// [`aposteriori`] with at most `pieces` pieces per refined step (0 or 1: the first pass only),
/// second-order pieces if `second`, and a predicted final radius of `tail` of the first pass's
/// ([`allocate`]).
/// A first pass with one first-order piece per step measures what each step's remainder adds to
/// the final radius (the contributions are concentrated where the two trajectories are far
/// apart); the steps are then redone with the pieces [`allocate`] gives them.
#[allow(clippy::too_many_arguments)]
pub fn aposteriori_with<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    xp: &Trajectory,
    pieces: usize,
    second: bool,
    tail: f64,
) -> Result<Aposteriori> {
    let n = xr.x[0].len();
    let ts = &xr.t;
    let ys: Vec<Vec<f64>> = ts.iter().map(|&t| xp.sample(t)).collect();
    let controls = reference_controls(sys, ur, ts);
    // A linear time-invariant model: the step map's Jacobian is the same at every state (the
    // same enclosure over every box, to the bit), so it is enclosed once per step length and
    // the refinement cannot shrink it (M_k = J_k: the remainder is rounding only).
    let lti = sys.lti_matrices().is_some();
    let (lti_jacobians, lti_undecided) = if lti {
        lti_step_jacobians(sys, ts, &controls)?
    } else {
        (vec![], false)
    };
    let pieces = if lti { 1 } else { pieces };
    let terms = |k: usize, p: usize, second: bool| {
        let (a, b) = (ts[k], ts[k + 1]);
        let u = &controls[k];
        let fixed = lti_jacobians
            .iter()
            .find(|(h, _)| *h == (b - a).to_bits())
            .map(|(_, j)| j.as_slice());
        step_terms(
            sys,
            (a, b),
            [&u[0], &u[1], &u[2]],
            (&ys[k], &ys[k + 1]),
            (&xr.x[k], &xr.x[k + 1]),
            p,
            second,
            fixed,
        )
    };
    let k_steps = ts.len() - 1;
    // A step whose tube leaves the model's domain (e.g. a box of the float's positions that
    // touches land, where the currents have no data) has no enclosure: no bound.
    let Ok(mut steps) = (0..k_steps)
        .into_par_iter()
        .map(|k| terms(k, 1, false))
        .collect::<Result<Vec<StepTerms>>>()
    else {
        return Ok(Aposteriori::unbounded(k_steps));
    };
    let e0: Vec<Interval> = (0..n).map(|i| diff(ys[0][i], xr.x[0][i])).collect();
    let (mut acc, mut first, contribution) = propagate(&steps, &e0);
    let total: f64 = contribution.iter().sum();
    let mut evaluations = k_steps;
    if pieces > 1 && total > 0.0 && total.is_finite() {
        let order = if second { 2 } else { 1 };
        let alloc = allocate(&contribution, order, pieces, tail);
        let redo: Vec<usize> = (0..k_steps).filter(|&k| alloc[k] > 1).collect();
        let per_piece = if second { 4 } else { 1 };
        evaluations += redo.iter().map(|&k| alloc[k] * per_piece).sum::<usize>();
        let Ok(fresh) = redo
            .par_iter()
            .map(|&k| terms(k, alloc[k], second))
            .collect::<Result<Vec<StepTerms>>>()
        else {
            return Ok(Aposteriori::unbounded(k_steps));
        };
        for (k, s) in redo.into_iter().zip(fresh) {
            steps[k] = s;
        }
        (acc, first, _) = propagate(&steps, &e0);
    }
    let mag: Vec<f64> = acc.iter().map(|v| v.mag()).collect();
    let bound = norm_upper(norm, &mag);
    let rad: Vec<f64> = acc.iter().map(|v| v.rad()).collect();
    let mid: Vec<f64> = first.iter().map(|v| v.mid()).collect();
    let undecided = lti_undecided || steps.iter().any(|s| s.undecided);
    Ok(Aposteriori {
        bound,
        first_order: norm.vector(&mid),
        radius: norm_upper(norm, &rad),
        rigorous: sys.interval_exact() && !undecided && bound.is_finite(),
        steps: steps.len(),
        evaluations,
    })
}

/// The enclosed step Jacobians of a linear time-invariant model, one per distinct step length of
/// the grid `ts` (keyed by the length's bits), at the state 0 (any state gives the same), and
/// whether any evaluation took an undecided branch.
#[allow(clippy::type_complexity)]
pub(crate) fn lti_step_jacobians<S: System + ?Sized>(
    sys: &S,
    ts: &[f64],
    controls: &[[Vec<f64>; 3]],
) -> Result<(Vec<(u64, Vec<Interval>)>, bool)> {
    let n = sys.n_states();
    let mut lengths: Vec<(u64, usize)> = vec![];
    for k in 0..ts.len().saturating_sub(1) {
        let bits = (ts[k + 1] - ts[k]).to_bits();
        if !lengths.iter().any(|(b, _)| *b == bits) {
            lengths.push((bits, k));
        }
    }
    lengths
        .into_par_iter()
        .map(|(bits, k)| {
            let (a, b) = (ts[k], ts[k + 1]);
            let u = &controls[k];
            let zero = vec![Interval::ZERO; n];
            take_undecided();
            let jac = step_jacobian_enclosure(sys, &zero, [&u[0], &u[1], &u[2]], a, b - a)?;
            Ok((bits, jac, take_undecided()))
        })
        .collect::<Result<Vec<_>>>()
        .map(|v| {
            let undecided = v.iter().any(|x| x.2);
            (v.into_iter().map(|(b, j, _)| (b, j)).collect(), undecided)
        })
}
