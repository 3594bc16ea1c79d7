//! The error bounds of the paper: Theorem 1 (eq. 3) along a pair of trajectories, and the
//! a-priori bound (16) for given switching times, each in the problem's norm and, for the
//! 2-norm, in the best diagonally scaled 2-norm (the paper's "future work: the most suitable norm").
//! [`bounds`] also computes the a-posteriori bound of [`crate::aposteriori`] (rigorous, and within
//! ~70x of the error on ODIN where these two are 1e4-1e5x above it), and [`BoundFigures`] is
//! what a solve reports of all of them: `bound_best` is the smallest bound on the returned
//! control's error and `bound_rigorous` says whether it is proven.
//!
//! # Theorem 1, eq. (3)
//! With (x*, u*) the reference and (x~, u~) the PWC pair,
//! l(t) >= mu(dF/dx(xi, u*(t), t)) for xi on the segment [x*(t), x~(t)],
//! delta(t) = ||F(x~, u*, t) - F(x~, u~, t)|| and rho = ||x*(0) - x~(0)||,
//! ||x*(t) - x~(t)|| <= gamma(t), gamma' = l gamma + delta, gamma(0) = rho.
//! Here l(t) is the maximum of mu over 5 points of the segment and delta(t) is evaluated exactly;
//! on every grid interval (the grid contains every control knot, so both controls are constant
//! on it) l and delta are replaced by their maxima at the interval's ends and middle (15 values
//! of mu, 3 of delta), and gamma is propagated exactly for those constants. Because the segment
//! and the interval are sampled, this is a careful *estimate* of the theorem's bound, not a
//! proof; the tests check it against the actual error at every grid time.
//!
//! # The optimal diagonal scaling
//! The theorem holds in any norm. For the weighted 2-norm ||x||_D = ||D x||_2, D = diag(d) > 0,
//! mu_D(A) = mu_2(D A D^-1), delta_D = ||D (F(x~, u*) - F(x~, u~))||_2, rho_D = ||D e(0)||_2,
//! and since ||e||_2 <= ||e||_D / min_i d_i, gamma_D(t) / min(d) bounds the *Euclidean* error at
//! every t, for every fixed D. So the Euclidean bound reported for a problem in the 2-norm is
//! min_D gamma_D(T) / min(d), found by a pattern search in log d ([`ScalingSettings`]): first one
//! weight per group of states with the same unit (ODIN: m, rad, m/s, rad/s), then every weight.
//! The search runs on a cheap version of the sampled bound (intervals grouped, one Jacobian per
//! group); the reported value is the full sampled bound of the theorem at the chosen D (all 15
//! Jacobians of every interval), and never more than the unscaled one
//! (D = I is where the search starts and is kept if nothing beats it). Why it matters: for ODIN
//! the kinematics eta' = J(eta) nu give dF/dx an off-diagonal block J of norm ~1, whose symmetric
//! part makes mu_2 >= ~0.5 everywhere (e^{0.5 T} ~ 5000 over the 17 s); weighting the angles,
//! velocities and rates ~5 times more than the positions (the restoring moment makes angles and
//! rates an oscillator, nearly skew in its energy norm) brings the mean of l from ~0.7 to ~0.3.
//! For the 1-, inf- and a user-weighted norm nothing is searched: the bounds are in that norm.
//!
//! What is left is structural, not a matter of weights: the positions are pure integrators (dF/dx
//! has zero eigenvalues, so mu >= 0 in *every* norm), the large attitude excursions of the
//! time-optimal manoeuvre (theta ~ -0.8 rad) make the Euler-rate matrix far from orthogonal, and
//! int delta cannot see that u~ - u* averages out, which is what the NLP exploits. Measured on
//! ODIN with 2 switchings (error 0.21, max over time 2.2): Theorem 1 4.3e5 -> ~3e3; eq. (16)
//! ~1e8 (before the fixes below) -> ~6e4, and `bound_direct` ~2e3. Pointwise min_D mu(A(t))
//! averages ~0.12 against ~0.29 at the best constant D, so a time-varying D(t) (with its
//! D' D^-1 term) could gain at most e^{0.17 T} ~ 20 more, with weights of extreme ratios. The
//! grid density matters little (400 -> 1600 steps: -5%).
//!
//! # Eq. (16), as read here
//! For switching times t_0 = 0 < t_1 < ... < t_sigma < T and piece k = [t_k, t_{k+1}] of length
//! Delta_k, the bound is about the *midrange* PWC control u~_k = (max + min) / 2 of u* on piece k,
//! componentwise (the control of eq. (12); the bound is not about the NLP's optimised values):
//! eps(T) <= sum_k ||delta u_k|| e(Delta_k, l_k) prod_{i > k} exp(L_i), e(D, l) = (e^{l D} - 1) / l.
//! - ||delta u_k|| = (k_g / 2) ||hi_k - lo_k|| with hi/lo the componentwise max/min of u* on the
//!   piece (control norm: the 2-norm for the 2- and the scaled norms). The paper prints
//!   (k_g / 2) max_{t,s} ||u*(t) - u*(s)||: for a vector control no single value is within half the
//!   diameter of every u*(t) (an equilateral triangle's circumradius exceeds half its side), so the
//!   componentwise range, which does bound 2 ||u*(t) - u~_k||, is used.
//! - k_g >= ||dF/du|| = ||g(x)|| (eq. 14, induced from the control norm): the maximum over the
//!   reference trajectory on the piece. For a model that is not control affine (the float),
//!   dF/du also depends on u, and ||F(x, u*) - F(x, u~)|| <= max_v ||dF/du(x, v)|| ||u* - u~|| for v
//!   on the control segment [u~, u*]: 5 points of that segment are sampled, together with the
//!   secant ||F(x, u*) - F(x, u~)|| / ||u* - u~|| (so k_g ||u* - u~|| is never below the actual
//!   delta at the sample).
//! - l_k is eq. (13)'s l-bar: max over tau of the mean of l on [tau, t_{k+1}], with l(t) the
//!   sampled mu(dF/dx(x*(t), u*(t))) taken as constant = the larger end value between samples.
//!   It is at most the maximum of l, which is what was used before.
//! - The propagation factor through piece i: the paper prints prod {l_i Delta_i}; iterating (15)
//!   through Theorem 1 (rho of piece i = the error at its start) multiplies by exp(L_i) with
//!   L_i = int_{piece i} l, which is used (<= exp(l_i Delta_i); the literal product would shrink
//!   errors whenever l_i Delta_i < 1 and is not a bound).
//!
//! The bound is a-priori: x~ is unknown, so l and k_g should hold for all states (the paper:
//! ||g(x)|| <= k_g for all x); they are sampled on the reference trajectory, which is exact for
//! constant g (ODIN, linear systems, the pendulum) and an estimate otherwise, like l.
//!
//! [`Eq16::bound_direct`] drops the relaxations (13)-(14): it is Theorem 1 along the reference
//! for the midrange control, gamma' = l(t) gamma + delta(t) over the sample intervals, with the
//! same l(t) and delta(t) = ||F(x*(t), u*(t)) - F(x*(t), u~_k)|| (the integrand of eq. 14 itself,
//! larger end value per sample interval) instead of the constants ||delta u_k|| and l-bar_k. It
//! is never larger than the (16) value (delta(t) <= ||delta u_k|| and
//! int_tau^b l <= l-bar_k (b - tau)); on ODIN with 2 switchings it is ~30 times smaller.

use crate::aposteriori::{aposteriori, Aposteriori};
use crate::error::Result;
use crate::integrate::Trajectory;
use crate::lognorm::{symmetric_max_eigenvalue, Norm};
use crate::signal::Signal;
use crate::system::{eval, jacobians, System};
use nalgebra::DMatrix;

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
    /// gamma(t): the bound on ||x*(t) - x~(t)|| (Euclidean when `weights` is set).
    pub bound: Vec<f64>,
    /// The actual ||x*(t) - x~(t)|| in the same norm as `bound`.
    pub actual: Vec<f64>,
    /// l(t) and delta(t) sampled at the grid times (right limits), in the norm of the theorem
    /// (the scaled one when `weights` is set).
    pub l: Vec<f64>,
    pub delta: Vec<f64>,
    /// The diagonal scaling D (min 1) when the bound is gamma_D / min(d) for the Euclidean error;
    /// `None` for a bound in the problem's own norm.
    pub weights: Option<Vec<f64>>,
}

impl Theorem1 {
    /// The bound at the horizon.
    pub fn final_bound(&self) -> f64 {
        *self.bound.last().unwrap()
    }
}

/// The search for the optimal diagonal scaling.
#[derive(Debug, Clone)]
pub struct ScalingSettings {
    /// Search at all (2-norm problems only); otherwise the scaled results equal the unscaled.
    pub enabled: bool,
    /// After the search over one weight per unit group, search every weight.
    pub per_state: bool,
    /// Rounds of (group stage, per-state stage), stopped early when a round gains < 0.1%.
    pub rounds: usize,
    /// Objective evaluations per stage of the pattern search.
    pub max_evals: usize,
    /// The search stops when its step in ln(d) is below this.
    pub tol: f64,
    /// First step in ln(d) (a quarter of it for the per-state stage and for later rounds).
    pub step: f64,
    /// The weights stay within [1, max_ratio] (after normalising min d = 1).
    pub max_ratio: f64,
    /// The Theorem-1 search objective groups the grid intervals into at most this many.
    pub search_intervals: usize,
}

impl Default for ScalingSettings {
    fn default() -> Self {
        ScalingSettings {
            enabled: true,
            per_state: true,
            rounds: 3,
            max_evals: 300,
            tol: 0.05,
            step: 2.0,
            max_ratio: 1e6,
            search_intervals: 80,
        }
    }
}

/// The norm in which mu, delta and k_g are evaluated: a general [`Norm`], or ||D x||_2 on the
/// fast path (D = 1 for the plain 2-norm).
enum Metric<'a> {
    General(&'a Norm),
    Diag(&'a [f64]),
}

impl<'a> Metric<'a> {
    fn of(norm: &'a Norm, ones: &'a [f64]) -> Metric<'a> {
        match norm {
            Norm::Two => Metric::Diag(ones),
            Norm::Weighted2(w) => Metric::Diag(w),
            other => Metric::General(other),
        }
    }

    /// mu of the row-major n x n matrix `a`.
    fn mu(&self, a: &[f64], n: usize, work: &mut [f64]) -> f64 {
        match self {
            Metric::Diag(d) => {
                for i in 0..n {
                    for j in 0..=i {
                        work[i * n + j] =
                            0.5 * (a[i * n + j] * d[i] / d[j] + a[j * n + i] * d[j] / d[i]);
                    }
                }
                symmetric_max_eigenvalue(&mut work[..n * n], n)
            }
            Metric::General(norm) => norm.log_norm(&DMatrix::from_row_slice(n, n, a)),
        }
    }

    fn vector(&self, v: &[f64]) -> f64 {
        match self {
            Metric::Diag(d) => v
                .iter()
                .zip(d.iter())
                .map(|(x, w)| (x * w) * (x * w))
                .sum::<f64>()
                .sqrt(),
            Metric::General(norm) => norm.vector(v),
        }
    }

    /// The norm of control vectors (2 for the scaled norms, see [`Norm::control_vector`]).
    fn control(&self, v: &[f64]) -> f64 {
        match self {
            Metric::Diag(_) => Norm::Two.vector(v),
            Metric::General(norm) => norm.control_vector(v),
        }
    }

    /// The induced norm of the row-major n x m matrix `g` (controls -> states).
    fn matrix(&self, g: &[f64], n: usize, m: usize, work: &mut [f64]) -> f64 {
        match self {
            Metric::Diag(d) => {
                // lambda_max((D g)' (D g)), m x m.
                for i in 0..m {
                    for j in 0..=i {
                        work[i * m + j] = (0..n)
                            .map(|k| g[k * m + i] * g[k * m + j] * d[k] * d[k])
                            .sum();
                    }
                }
                symmetric_max_eigenvalue(&mut work[..m * m], m)
                    .max(0.0)
                    .sqrt()
            }
            Metric::General(norm) => norm.matrix(&DMatrix::from_row_slice(n, m, g)),
        }
    }
}

/// Row-major copy of a matrix.
fn row_major(a: &DMatrix<f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(a.len());
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            out.push(a[(i, j)]);
        }
    }
    out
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

/// Points of the segment [x*(t), x~(t)] where mu is sampled.
const SEGMENT: [f64; 5] = [0.0, 0.25, 0.5, 0.75, 1.0];
/// Per grid interval: 3 times (start, middle, end) x 5 segment points.
const PER_INTERVAL: usize = 3 * SEGMENT.len();
/// The Jacobian at the middle time and the middle of the segment (the search's sample).
const MIDDLE: usize = SEGMENT.len() + SEGMENT.len() / 2;

/// Everything Theorem 1 needs along a pair of trajectories, independent of the norm: the
/// Jacobians dF/dx on the segments and the control differences F(x~, u*) - F(x~, u~), sampled on
/// the grid. Evaluating the bound in a norm is then a loop of small eigenvalue problems.
#[derive(Debug, Clone)]
pub struct Theorem1Samples {
    n: usize,
    /// Grid times.
    t: Vec<f64>,
    /// Per grid interval: PER_INTERVAL row-major n x n Jacobians.
    jac: Vec<Vec<f64>>,
    /// Per grid interval: 3 vectors F(x~, u*) - F(x~, u~) (start, middle, end).
    dvec: Vec<Vec<f64>>,
    /// x*(t) - x~(t) at the grid times.
    err: Vec<Vec<f64>>,
}

impl Theorem1Samples {
    /// Samples Theorem 1 along the reference `xr` (control `ur`) and the PWC trajectory `xp`
    /// (control `up`) on a grid of the knots plus `n_uniform` steps.
    #[allow(clippy::too_many_arguments)]
    pub fn new<S: System + ?Sized>(
        sys: &S,
        xr: &Trajectory,
        ur: &Signal,
        xp: &Trajectory,
        up: &Signal,
        horizon: f64,
        n_uniform: usize,
    ) -> Result<Self> {
        let ts = grid(horizon, ur, up, n_uniform.max(1));
        let n = xr.x[0].len();
        let diff = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x - y).collect::<Vec<f64>>();
        let mut jac = Vec::with_capacity(ts.len() - 1);
        let mut dvec = Vec::with_capacity(ts.len() - 1);
        let mut err = vec![diff(&xr.sample(0.0), &xp.sample(0.0))];
        for w in ts.windows(2) {
            let (t0, t1) = (w[0], w[1]);
            let tm = 0.5 * (t0 + t1);
            // The controls of the interval (constant on it: the grid holds every knot).
            let (u_ref, u_pwc) = (ur.value_at(tm), up.value_at(tm));
            let mut js = Vec::with_capacity(PER_INTERVAL * n * n);
            let mut ds = Vec::with_capacity(3 * n);
            let mut xi = vec![0.0; n];
            for t in [t0, tm, t1] {
                let (a, b) = (xr.sample(t), xp.sample(t));
                for s in SEGMENT {
                    for i in 0..n {
                        xi[i] = a[i] + s * (b[i] - a[i]);
                    }
                    let (_, jx, _) = jacobians(sys, &xi, u_ref, t)?;
                    js.extend(row_major(&jx));
                }
                let fd = eval(sys, &b, u_ref, t)? - eval(sys, &b, u_pwc, t)?;
                ds.extend(fd.iter());
            }
            jac.push(js);
            dvec.push(ds);
            err.push(diff(&xr.sample(t1), &xp.sample(t1)));
        }
        Ok(Theorem1Samples {
            n,
            t: ts,
            jac,
            dvec,
            err,
        })
    }

    /// The bound in `norm` (the theorem in that norm, no scaling).
    pub fn evaluate(&self, norm: &Norm) -> Theorem1 {
        let ones = vec![1.0; self.n];
        let mut out = self.run(&Metric::of(norm, &ones));
        out.actual = self.err.iter().map(|e| norm.vector(e)).collect();
        out
    }

    /// The Euclidean bound gamma_D / min(d) for the diagonal scaling `weights` (all > 0).
    pub fn evaluate_scaled(&self, weights: &[f64]) -> Theorem1 {
        let d = normalised(weights);
        let mut out = self.run(&Metric::Diag(&d));
        out.actual = self.err.iter().map(|e| Norm::Two.vector(e)).collect();
        out.weights = Some(d);
        out
    }

    fn run(&self, metric: &Metric) -> Theorem1 {
        let n = self.n;
        let mut work = vec![0.0; n * n];
        let mut gamma = metric.vector(&self.err[0]);
        let mut out = Theorem1 {
            t: vec![0.0],
            bound: vec![gamma],
            actual: vec![],
            l: vec![],
            delta: vec![],
            weights: None,
        };
        for (k, w) in self.t.windows(2).enumerate() {
            let h = w[1] - w[0];
            let ls: Vec<f64> = self.jac[k]
                .chunks(n * n)
                .map(|a| metric.mu(a, n, &mut work))
                .collect();
            let ds: Vec<f64> = self.dvec[k].chunks(n).map(|v| metric.vector(v)).collect();
            let l = ls.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let d = ds.iter().cloned().fold(0.0, f64::max);
            gamma = (l * h).exp() * gamma + d * e_bar(h, l);
            out.l.push(
                ls[..SEGMENT.len()]
                    .iter()
                    .cloned()
                    .fold(f64::NEG_INFINITY, f64::max),
            );
            out.delta.push(ds[0]);
            out.t.push(w[1]);
            out.bound.push(gamma);
        }
        out
    }

    /// ln of the search objective at ln(d) = `y`: the bound propagated over groups of
    /// intervals, each with the mu of one Jacobian (the middle of its middle interval) and the
    /// largest delta of its intervals. Cheap and smooth enough to rank scalings; never reported.
    fn search_objective(&self, y: &[f64], groups: &[(usize, usize)], work: &mut [f64]) -> f64 {
        let n = self.n;
        let d = weights_of(y);
        let metric = Metric::Diag(&d);
        let mut gamma = metric.vector(&self.err[0]);
        for &(a, b) in groups {
            let h = self.t[b] - self.t[a];
            let mid = (a + b - 1) / 2;
            let l = metric.mu(
                &self.jac[mid][MIDDLE * n * n..(MIDDLE + 1) * n * n],
                n,
                work,
            );
            let mut dl = 0.0f64;
            for k in a..b {
                for v in self.dvec[k].chunks(n) {
                    dl = dl.max(metric.vector(v));
                }
            }
            gamma = (l * h).exp() * gamma + dl * e_bar(h, l);
        }
        finite_ln(gamma)
    }

    /// The Euclidean bound with the best diagonal scaling found (see the module doc), and the
    /// unscaled one. `units` (one per state) defines the groups of the first search stage.
    pub fn optimal(&self, units: &[String], settings: &ScalingSettings) -> ScaledTheorem1 {
        let unscaled = self.evaluate(&Norm::Two);
        let mut best = Theorem1 {
            weights: Some(vec![1.0; self.n]),
            ..unscaled.clone()
        };
        let mut evaluations = 0;
        if settings.enabled && self.n > 1 && !self.jac.is_empty() {
            let k = self.jac.len();
            let per = k.div_ceil(settings.search_intervals.max(1));
            let groups: Vec<(usize, usize)> =
                (0..k).step_by(per).map(|a| (a, (a + per).min(k))).collect();
            let mut work = vec![0.0; self.n * self.n];
            let mut f = |y: &[f64]| self.search_objective(y, &groups, &mut work);
            let (y, evals) = search(&mut f, self.n, units, settings);
            evaluations = evals;
            let cand = self.evaluate_scaled(&weights_of(&y));
            if cand.final_bound() < best.final_bound() {
                best = cand;
            }
        }
        ScaledTheorem1 {
            unscaled_bound: unscaled.final_bound(),
            theorem1: best,
            evaluations,
        }
    }
}

/// The result of [`Theorem1Samples::optimal`].
#[derive(Debug, Clone)]
pub struct ScaledTheorem1 {
    /// The Euclidean bound with the chosen scaling (`weights` set; all ones if none helped).
    pub theorem1: Theorem1,
    /// The plain 2-norm bound at the horizon.
    pub unscaled_bound: f64,
    /// Objective evaluations of the search.
    pub evaluations: usize,
}

/// Theorem 1 (eq. 3) in `norm` along the reference trajectory `xr` (control `ur`) and the PWC
/// trajectory `xp` (control `up`), on a grid of the knots plus `n_uniform` steps (no scaling).
#[allow(clippy::too_many_arguments)]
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
    Ok(Theorem1Samples::new(sys, xr, ur, xp, up, horizon, n_uniform)?.evaluate(norm))
}

/// d = exp(y) / min exp(y).
fn weights_of(y: &[f64]) -> Vec<f64> {
    let m = y.iter().cloned().fold(f64::INFINITY, f64::min);
    y.iter().map(|v| (v - m).exp()).collect()
}

/// weights / min(weights).
fn normalised(w: &[f64]) -> Vec<f64> {
    let m = w.iter().cloned().fold(f64::INFINITY, f64::min);
    w.iter().map(|v| v / m).collect()
}

fn finite_ln(v: f64) -> f64 {
    if v.is_finite() && v > 0.0 {
        v.ln()
    } else if v == 0.0 {
        f64::NEG_INFINITY
    } else {
        f64::INFINITY
    }
}

/// Groups of states with the same unit: the group index of every state.
fn unit_groups(units: &[String]) -> (Vec<usize>, usize) {
    let mut names: Vec<&String> = vec![];
    let idx = units
        .iter()
        .map(|u| match names.iter().position(|v| *v == u) {
            Some(i) => i,
            None => {
                names.push(u);
                names.len() - 1
            }
        })
        .collect();
    (idx, names.len())
}

/// The two-stage pattern search for ln(d) minimising `f` (see [`ScalingSettings`]). Returns
/// ln(d) and the number of evaluations.
fn search(
    f: &mut dyn FnMut(&[f64]) -> f64,
    n: usize,
    units: &[String],
    settings: &ScalingSettings,
) -> (Vec<f64>, usize) {
    let half = 0.5 * settings.max_ratio.max(1.0).ln();
    let mut y = vec![0.0; n];
    let mut fy = f(&y);
    let mut evals = 1;
    let (group, n_groups) = if units.len() == n {
        unit_groups(units)
    } else {
        ((0..n).collect(), n)
    };
    let per_state = settings.per_state && (n_groups < n || n_groups == 1);
    // Rounds of (group moves, single-weight moves): a valley along a group direction (e.g. all
    // angles and all rates together) is hard for single-weight moves and vice versa.
    let mut step = settings.step;
    for _round in 0..settings.rounds.max(1) {
        let before = fy;
        if n_groups > 1 {
            let base = y.clone();
            let mut g = |z: &[f64]| {
                let yy: Vec<f64> = (0..n).map(|i| base[i] + z[group[i]]).collect();
                f(&yy)
            };
            let (z, fz, e) = pattern_search(
                &mut g,
                vec![0.0; n_groups],
                step,
                settings.tol,
                settings.max_evals,
                half,
            );
            if fz < fy {
                y = (0..n).map(|i| base[i] + z[group[i]]).collect();
                fy = fz;
            }
            evals += e;
        }
        if per_state {
            let s = if n_groups > 1 { 0.25 * step } else { step };
            let (z, fz, e) =
                pattern_search(f, y.clone(), s, settings.tol, settings.max_evals, half);
            if fz < fy {
                y = z;
                fy = fz;
            }
            evals += e;
        }
        step = 0.25 * settings.step;
        if fy >= before - 1e-3 {
            break;
        }
    }
    (y, evals)
}

/// Compass search: each coordinate by +-step, moves kept while they improve (with doubling
/// along a successful direction), step halved when none does. Coordinates stay in [-half, half].
fn pattern_search(
    f: &mut dyn FnMut(&[f64]) -> f64,
    x0: Vec<f64>,
    step0: f64,
    tol: f64,
    max_evals: usize,
    half: f64,
) -> (Vec<f64>, f64, usize) {
    let p = x0.len();
    let mut x = x0;
    let mut fx = f(&x);
    let mut evals = 1;
    let mut step = step0;
    while step > tol && evals < max_evals {
        let mut improved = false;
        for i in 0..p {
            for dir in [1.0, -1.0] {
                let mut s = step;
                let mut moved = false;
                loop {
                    if evals >= max_evals {
                        break;
                    }
                    let mut y = x.clone();
                    y[i] = (y[i] + dir * s).clamp(-half, half);
                    if y[i] == x[i] {
                        break;
                    }
                    let fy = f(&y);
                    evals += 1;
                    if fy < fx - 1e-12 * fx.abs() {
                        x = y;
                        fx = fy;
                        moved = true;
                        s *= 2.0;
                    } else {
                        break;
                    }
                }
                if moved {
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    (x, fx, evals)
}

/// One piece of eq. (16) in one norm.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Eq16Piece {
    /// Start and end of the piece (s).
    pub start_s: f64,
    pub end_s: f64,
    /// The midrange control u~_k of the piece.
    pub midrange: Vec<f64>,
    /// k_g on the piece.
    pub k_g: f64,
    /// ||delta u_k|| = (k_g / 2) ||hi - lo||.
    pub delta_u: f64,
    /// max_t ||F(x*, u*) - F(x*, u~_k)|| (the direct form).
    pub delta_direct: f64,
    /// Eq. (13)'s l-bar_k and int_piece l.
    pub l_bar: f64,
    pub l_integral: f64,
}

/// Eq. (16) for given switching times.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Eq16 {
    /// The bound (16) on the error of the midrange PWC control at the horizon.
    pub bound: f64,
    /// Theorem 1 along the reference for the midrange control, without the relaxations
    /// (13)-(14) (never larger than `bound`).
    pub bound_direct: f64,
    pub pieces: Vec<Eq16Piece>,
    /// The diagonal scaling (min 1) when the bound is for the Euclidean error via ||D x||_2.
    pub weights: Option<Vec<f64>>,
}

/// One sample of the reference on a piece of eq. (16).
#[derive(Debug, Clone)]
struct RefSample {
    /// Sample time (s).
    t: f64,
    /// Length of the sample's interval (to the next sample; 0 for the last).
    h: f64,
    /// Row-major dF/dx (n x n) at (x*(t), u*(t)).
    jac: Vec<f64>,
    /// F(x*, u*) - F(x*, u~) and u* - u~.
    dv: Vec<f64>,
    du: Vec<f64>,
}

#[derive(Debug, Clone)]
struct Piece {
    a: f64,
    b: f64,
    lo: Vec<f64>,
    hi: Vec<f64>,
    samples: Vec<RefSample>,
    /// The distinct dF/du matrices (row-major n x m) of the samples (one for constant g).
    gs: Vec<Vec<f64>>,
}

/// Index of `g` in `gs`, appended if new (only the last few are compared).
fn intern(gs: &mut Vec<Vec<f64>>, g: Vec<f64>) -> usize {
    let from = gs.len().saturating_sub(8);
    if let Some(i) = (from..gs.len()).find(|&i| gs[i] == g) {
        return i;
    }
    gs.push(g);
    gs.len() - 1
}

/// Everything eq. (16) needs along the reference, independent of the norm.
#[derive(Debug, Clone)]
pub struct Eq16Samples {
    n: usize,
    m: usize,
    /// Per piece: (start, end, lo, hi, samples, distinct row-major dF/du matrices).
    pieces: Vec<Piece>,
}

impl Eq16Samples {
    /// Samples the reference trajectory `xr` under `ur` on the pieces of `switching_times`
    /// (s) on [0, horizon]: `n_samples` equal steps per piece plus the reference's knots.
    pub fn new<S: System + ?Sized>(
        sys: &S,
        xr: &Trajectory,
        ur: &Signal,
        switching_times: &[f64],
        horizon: f64,
        n_samples: usize,
    ) -> Result<Self> {
        let n = xr.x[0].len();
        let m = ur.dim();
        let affine = sys.is_control_affine();
        let mut knots = vec![0.0];
        knots.extend_from_slice(switching_times);
        knots.push(horizon);
        let mut pieces = vec![];
        for w in knots.windows(2) {
            let (a, b) = (w[0], w[1]);
            let ns = n_samples.max(2);
            let mut ts: Vec<f64> = (0..=ns)
                .map(|k| a + (b - a) * k as f64 / ns as f64)
                .collect();
            ts.extend(ur.knots.iter().copied().filter(|&t| t > a && t < b));
            ts.sort_by(|x, y| x.partial_cmp(y).unwrap());
            ts.dedup_by(|x, y| (*x - *y).abs() <= 1e-12 * horizon);
            // The control on the side of each sample that lies inside the piece.
            let tc: Vec<f64> = (0..ts.len())
                .map(|i| {
                    if ts.len() == 1 {
                        ts[0]
                    } else if i + 1 == ts.len() {
                        0.5 * (ts[i] + ts[i - 1])
                    } else {
                        0.5 * (ts[i] + ts[i + 1])
                    }
                })
                .collect();
            let (mut lo, mut hi) = (vec![f64::INFINITY; m], vec![f64::NEG_INFINITY; m]);
            for &c in &tc {
                let u = ur.value_at(c);
                for j in 0..m {
                    lo[j] = lo[j].min(u[j]);
                    hi[j] = hi[j].max(u[j]);
                }
            }
            let mid: Vec<f64> = (0..m).map(|j| 0.5 * (lo[j] + hi[j])).collect();
            let mut samples = Vec::with_capacity(ts.len());
            let mut gs = vec![];
            for (i, &t) in ts.iter().enumerate() {
                let u = ur.value_at(tc[i]);
                let x = xr.sample(t);
                let (f_ref, jx, ju) = jacobians(sys, &x, u, t)?;
                // dF/du at (x*(t), v) for v on the control segment [u~, u*(t)] (only at u*(t)
                // for a control-affine model, where it does not depend on v).
                intern(&mut gs, row_major(&ju));
                if !affine {
                    for s in [0.0, 0.25, 0.5, 0.75] {
                        let v: Vec<f64> = (0..m).map(|j| mid[j] + s * (u[j] - mid[j])).collect();
                        intern(&mut gs, row_major(&jacobians(sys, &x, &v, t)?.2));
                    }
                }
                let dv = (f_ref - eval(sys, &x, &mid, t)?).iter().copied().collect();
                samples.push(RefSample {
                    t,
                    h: if i + 1 < ts.len() { ts[i + 1] - t } else { 0.0 },
                    jac: row_major(&jx),
                    dv,
                    du: (0..m).map(|j| u[j] - mid[j]).collect(),
                });
            }
            pieces.push(Piece {
                a,
                b,
                lo,
                hi,
                samples,
                gs,
            });
        }
        Ok(Eq16Samples { n, m, pieces })
    }

    /// Eq. (16) in `norm` (no scaling).
    pub fn evaluate(&self, norm: &Norm) -> Eq16 {
        let ones = vec![1.0; self.n];
        self.run(&Metric::of(norm, &ones))
    }

    /// Eq. (16) for the Euclidean error through ||D x||_2 / min(d).
    pub fn evaluate_scaled(&self, weights: &[f64]) -> Eq16 {
        let d = normalised(weights);
        let mut out = self.run(&Metric::Diag(&d));
        out.weights = Some(d);
        out
    }

    fn run(&self, metric: &Metric) -> Eq16 {
        let (n, m) = (self.n, self.m);
        let mut work = vec![0.0; n.max(m) * n.max(m)];
        let mut pieces = vec![];
        // Theorem 1 along the reference with time-varying l and delta (bound_direct).
        let mut gamma = 0.0;
        for Piece {
            a,
            b,
            lo,
            hi,
            samples,
            gs,
        } in &self.pieces
        {
            let mut kg = 0.0f64;
            let mut direct = 0.0f64;
            let ls: Vec<f64> = samples
                .iter()
                .map(|s| metric.mu(&s.jac, n, &mut work))
                .collect();
            for g in gs {
                kg = kg.max(metric.matrix(g, n, m, &mut work));
            }
            let mut ds = Vec::with_capacity(samples.len());
            for s in samples {
                let dv = metric.vector(&s.dv);
                let du = metric.control(&s.du);
                if du > 0.0 {
                    kg = kg.max(dv / du);
                }
                direct = direct.max(dv);
                ds.push(dv);
            }
            for i in 0..samples.len() - 1 {
                let (h, l) = (samples[i].h, ls[i].max(ls[i + 1]));
                gamma = (l * h).exp() * gamma + ds[i].max(ds[i + 1]) * e_bar(h, l);
            }
            // l(t) on each sample interval: the larger of its end values. Tail integrals give
            // eq. (13)'s l-bar = max over tau of the mean of l on [tau, b] (the mean is monotone
            // in tau inside a sample interval, so the sample times suffice).
            let k = samples.len();
            let mut tail = 0.0;
            let mut l_bar = ls[k - 1];
            for i in (0..k - 1).rev() {
                let h = samples[i].h;
                tail += ls[i].max(ls[i + 1]) * h;
                let len = b - samples[i].t;
                if len > 0.0 {
                    l_bar = l_bar.max(tail / len);
                }
            }
            let range: Vec<f64> = (0..m).map(|j| hi[j] - lo[j]).collect();
            pieces.push(Eq16Piece {
                start_s: *a,
                end_s: *b,
                midrange: (0..m).map(|j| 0.5 * (lo[j] + hi[j])).collect(),
                k_g: kg,
                delta_u: 0.5 * kg * metric.control(&range),
                delta_direct: direct,
                l_bar,
                l_integral: tail,
            });
        }
        let mut eps = 0.0;
        for p in &pieces {
            eps = p.l_integral.exp() * eps + p.delta_u * e_bar(p.end_s - p.start_s, p.l_bar);
        }
        Eq16 {
            bound: eps,
            bound_direct: gamma,
            pieces,
            weights: None,
        }
    }

    /// A copy with at most about `target` samples in all (every k-th sample of each piece and
    /// its last), for the search objective.
    fn thinned(&self, target: usize) -> Eq16Samples {
        let total: usize = self.pieces.iter().map(|p| p.samples.len()).sum();
        let stride = total.div_ceil(target).max(1);
        let pieces = self
            .pieces
            .iter()
            .map(|p| {
                let k = p.samples.len();
                let keep: Vec<usize> = (0..k).filter(|&i| i % stride == 0 || i + 1 == k).collect();
                let samples = keep
                    .iter()
                    .enumerate()
                    .map(|(j, &i)| {
                        let mut s = p.samples[i].clone();
                        s.h = keep.get(j + 1).map_or(0.0, |&next| p.samples[next].t - s.t);
                        s
                    })
                    .collect();
                Piece {
                    samples,
                    ..p.clone()
                }
            })
            .collect();
        Eq16Samples {
            n: self.n,
            m: self.m,
            pieces,
        }
    }

    /// ln of eq. (16) at ln(d) = `y`, for the search.
    fn search_objective(&self, y: &[f64], direct: bool) -> f64 {
        let d = weights_of(y);
        let e = self.run(&Metric::Diag(&d));
        finite_ln(if direct { e.bound_direct } else { e.bound })
    }

    /// Eq. (16) for the Euclidean error with the best diagonal scaling found, and unscaled.
    /// The search minimises [`Eq16::bound`]; `bound_direct` is reported at the same scaling.
    pub fn optimal(&self, units: &[String], settings: &ScalingSettings) -> ScaledEq16 {
        let unscaled = self.evaluate(&Norm::Two);
        let mut best = Eq16 {
            weights: Some(vec![1.0; self.n]),
            ..unscaled.clone()
        };
        let mut evaluations = 0;
        if settings.enabled && self.n > 1 {
            let coarse = self.thinned(settings.search_intervals.max(1));
            let mut f = |y: &[f64]| coarse.search_objective(y, false);
            let (y, evals) = search(&mut f, self.n, units, settings);
            evaluations = evals;
            let cand = self.evaluate_scaled(&weights_of(&y));
            if cand.bound < best.bound {
                best = cand;
            }
        }
        ScaledEq16 {
            unscaled,
            eq16: best,
            evaluations,
        }
    }
}

/// The result of [`Eq16Samples::optimal`].
#[derive(Debug, Clone)]
pub struct ScaledEq16 {
    pub eq16: Eq16,
    pub unscaled: Eq16,
    pub evaluations: usize,
}

/// The a-priori bound (16) for the switching times `switching_times` (s) on [0, horizon], along
/// the reference trajectory `xr` under `ur`, in `norm` (no scaling); `n_samples` samples per
/// piece plus the reference's knots.
pub fn eq16<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    switching_times: &[f64],
    horizon: f64,
    n_samples: usize,
) -> Result<f64> {
    Ok(
        Eq16Samples::new(sys, xr, ur, switching_times, horizon, n_samples)?
            .evaluate(norm)
            .bound,
    )
}

/// Both bounds of a solve.
#[derive(Debug, Clone)]
pub struct Bounds {
    /// Theorem 1: in the problem's norm, or (2-norm) Euclidean with the optimal scaling.
    pub theorem1: Theorem1,
    /// Theorem 1 at the horizon in the problem's norm, unscaled.
    pub theorem1_unscaled: f64,
    /// Eq. (16): in the problem's norm, or (2-norm) Euclidean with the optimal scaling.
    pub eq16: Eq16,
    /// Eq. (16) in the problem's norm, unscaled.
    pub eq16_unscaled: Eq16,
    /// The a-posteriori bound of [`crate::aposteriori`] in the problem's norm.
    pub aposteriori: Aposteriori,
    /// Wall-clock time of all three (s).
    pub seconds: f64,
}

/// Both bounds for a solve: unscaled in `norm`, and for the 2-norm also with the optimal
/// diagonal scaling (the ones to report). `n_uniform`: Theorem-1 grid steps; `n_samples`:
/// eq. (16) samples per piece.
#[allow(clippy::too_many_arguments)]
pub fn bounds<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    xp: &Trajectory,
    up: &Signal,
    switching_times: &[f64],
    horizon: f64,
    n_uniform: usize,
    n_samples: usize,
    scaling: &ScalingSettings,
) -> Result<Bounds> {
    let clock = std::time::Instant::now();
    let units: Vec<String> = sys.states().into_iter().map(|q| q.unit).collect();
    let sampled = || -> Result<_> {
        let th = Theorem1Samples::new(sys, xr, ur, xp, up, horizon, n_uniform)?;
        let e16 = Eq16Samples::new(sys, xr, ur, switching_times, horizon, n_samples)?;
        Ok(if *norm == Norm::Two {
            let (a, b) = rayon::join(
                || th.optimal(&units, scaling),
                || e16.optimal(&units, scaling),
            );
            (a.theorem1, a.unscaled_bound, b.eq16, b.unscaled)
        } else {
            let t = th.evaluate(norm);
            let u = t.final_bound();
            let e = e16.evaluate(norm);
            (t, u, e.clone(), e)
        })
    };
    let (s, a) = rayon::join(sampled, || aposteriori(sys, norm, xr, ur, xp));
    let (theorem1, theorem1_unscaled, eq16, eq16_unscaled) = s?;
    Ok(Bounds {
        theorem1,
        theorem1_unscaled,
        eq16,
        eq16_unscaled,
        aposteriori: a?,
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// The bound figures of a solve as the report prints them: one type for
/// `optimize::Solution` and the report (flattened into its JSON, so the keys are these names).
#[derive(Debug, Clone, serde::Serialize)]
pub struct BoundFigures {
    /// The norm of the bounds ("1", "2", "inf", "weighted 2").
    pub bound_norm: String,
    /// The final error (PWC minus reference) in the bound norm.
    pub final_error_in_bound_norm: f64,
    /// Eq. (3) at t = horizon for the returned control, a bound on the error in the bound norm;
    /// for "2" the Euclidean bound with the optimal diagonal scaling `bound_theorem1_weights`
    /// (never above `bound_theorem1_unscaled`). Sampled: an estimate, not a proof.
    pub bound_theorem1: f64,
    /// Eq. (16) for the returned switching times (the error of the midrange PWC control with
    /// those times, not of the returned values), scaled like `bound_theorem1` with
    /// `bound_eq16_weights`.
    pub bound_eq16: f64,
    /// Both bounds in the bound norm without any scaling (for "2": the plain 2-norm).
    pub bound_theorem1_unscaled: f64,
    pub bound_eq16_unscaled: f64,
    /// Eq. (16) without the relaxations (13)-(14): Theorem 1 along the reference for the same
    /// midrange control, time-varying l and delta (never above bound_eq16).
    pub bound_eq16_direct: f64,
    /// The diagonal state weights D (min 1) of the scaled bounds: ||e||_2 <= ||D e||_2 <= bound;
    /// null when the bound norm is not "2" (no scaling searched).
    pub bound_theorem1_weights: Option<Vec<f64>>,
    pub bound_eq16_weights: Option<Vec<f64>>,
    /// The a-posteriori bound ([`crate::aposteriori`]) in the bound norm, its first-order term
    /// ||z(T)|| and whether it provably holds for the trajectories as integrated.
    pub bound_aposteriori: f64,
    pub bound_aposteriori_first_order: f64,
    pub bound_aposteriori_rigorous: bool,
    /// The smallest of the bounds on the returned control's error (a-posteriori, Theorem 1
    /// scaled and unscaled; eq. 16 is about the midrange control, so it is not a candidate).
    pub bound_best: f64,
    /// Which: "aposteriori", "theorem1" or "theorem1_unscaled".
    pub bound_best_kind: String,
    /// True only if `bound_best` provably holds for the model as integrated.
    pub bound_rigorous: bool,
    /// Time to compute all bounds with the scaling searches (s).
    pub bound_seconds: f64,
    /// bound / actual error (both in the bound norm): how tight each bound is.
    pub bound_theorem1_ratio: f64,
    pub bound_eq16_ratio: f64,
    pub bound_aposteriori_ratio: f64,
    pub bound_best_ratio: f64,
}

impl BoundFigures {
    /// The figures of `b` for the final error `final_error` (PWC minus reference) in `norm`.
    pub fn new(b: &Bounds, norm: &Norm, final_error: &[f64]) -> BoundFigures {
        let actual = norm.vector(final_error);
        let ratio = |v: f64| {
            if actual > 0.0 {
                v / actual
            } else {
                f64::INFINITY
            }
        };
        let a = &b.aposteriori;
        let candidates = [
            ("aposteriori", a.bound, a.rigorous),
            ("theorem1", b.theorem1.final_bound(), false),
            ("theorem1_unscaled", b.theorem1_unscaled, false),
        ];
        // The smallest; on a tie the rigorous one (it comes first).
        let best = candidates
            .iter()
            .filter(|c| !c.1.is_nan())
            .fold(None, |m: Option<&(&str, f64, bool)>, c| match m {
                Some(m) if m.1 <= c.1 => Some(m),
                _ => Some(c),
            })
            .copied()
            .unwrap_or(("aposteriori", f64::INFINITY, false));
        BoundFigures {
            bound_norm: norm.label(),
            final_error_in_bound_norm: actual,
            bound_theorem1: b.theorem1.final_bound(),
            bound_eq16: b.eq16.bound,
            bound_theorem1_unscaled: b.theorem1_unscaled,
            bound_eq16_unscaled: b.eq16_unscaled.bound,
            bound_eq16_direct: b.eq16.bound_direct,
            bound_theorem1_weights: b.theorem1.weights.clone(),
            bound_eq16_weights: b.eq16.weights.clone(),
            bound_aposteriori: a.bound,
            bound_aposteriori_first_order: a.first_order,
            bound_aposteriori_rigorous: a.rigorous,
            bound_best: best.1,
            bound_best_kind: best.0.into(),
            bound_rigorous: best.2,
            bound_seconds: b.seconds,
            bound_theorem1_ratio: ratio(b.theorem1.final_bound()),
            bound_eq16_ratio: ratio(b.eq16.bound),
            bound_aposteriori_ratio: ratio(a.bound),
            bound_best_ratio: ratio(best.1),
        }
    }
}
