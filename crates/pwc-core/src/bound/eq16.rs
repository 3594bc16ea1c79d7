//! Eq. (16), the a-priori bound for given switching times, as read here.
//!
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

use super::e_bar;
use super::metric::{row_major, Metric, Work};
use super::rayleigh::{pruned_objective, RayleighCache};
use super::scaling::{finite_ln, normalised, search, weights_of, ScalingSettings};
use crate::error::Result;
use crate::integrate::Trajectory;
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::{eval, input_matrix, jacobians, System};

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
                        intern(&mut gs, row_major(&input_matrix(sys, &x, &v, t)?));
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
        let mut work = Work::new(n.max(m) * n.max(m));
        let ls: Vec<f64> = self
            .jacobians()
            .iter()
            .map(|a| metric.mu(a, n, &mut work))
            .collect();
        self.run_with(metric, &ls, &mut work)
    }

    /// The Jacobians of all samples, piece after piece.
    fn jacobians(&self) -> Vec<&[f64]> {
        self.pieces
            .iter()
            .flat_map(|p| p.samples.iter().map(|s| s.jac.as_slice()))
            .collect()
    }

    /// Eq. (16) in `metric` with `all_ls` the mu of [`Self::jacobians`] (or lower bounds of
    /// them: the bounds are non-decreasing in every one).
    fn run_with(&self, metric: &Metric, all_ls: &[f64], work: &mut Work) -> Eq16 {
        let (n, m) = (self.n, self.m);
        let mut pieces = vec![];
        // Theorem 1 along the reference with time-varying l and delta (bound_direct).
        let mut gamma = 0.0;
        let mut first = 0;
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
            let ls = &all_ls[first..first + samples.len()];
            first += samples.len();
            for g in gs {
                kg = kg.max(metric.matrix(g, n, m, work));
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

    /// ln of eq. (16) at ln(d) = `y`, for the search: exact below `cutoff`, else possibly a
    /// lower bound >= `cutoff` ([`super::rayleigh`]).
    fn search_objective(
        &self,
        (y, cutoff): (&[f64], f64),
        mats: &[&[f64]],
        (work, cache): (&mut Work, &mut RayleighCache),
    ) -> f64 {
        let d = weights_of(y);
        let metric = Metric::Diag(&d);
        let k = self.n.max(self.m);
        let mut inner = Work::new(k * k);
        pruned_objective(cache, mats, self.n, &d, cutoff, work, &mut |ls| {
            finite_ln(self.run_with(&metric, ls, &mut inner).bound)
        })
    }

    /// Eq. (16) for the Euclidean error with the best diagonal scaling found, and unscaled.
    /// The search minimises [`Eq16::bound`]; `bound_direct` is reported at the same scaling.
    pub fn optimal(&self, units: &[String], settings: &ScalingSettings) -> ScaledEq16 {
        // The unscaled bound and the search are independent: on two threads at once.
        let (unscaled, searched) = rayon::join(
            || self.evaluate(&Norm::Two),
            || self.searched(units, settings),
        );
        let mut best = Eq16 {
            weights: Some(vec![1.0; self.n]),
            ..unscaled.clone()
        };
        let mut evaluations = 0;
        if let Some((cand, evals)) = searched {
            evaluations = evals;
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

    /// The bound with the diagonal scaling the search finds and the search's objective
    /// evaluations (None: no search: disabled or one state).
    fn searched(&self, units: &[String], settings: &ScalingSettings) -> Option<(Eq16, usize)> {
        if !(settings.enabled && self.n > 1) {
            return None;
        }
        let coarse = self.thinned(settings.search_intervals.max(1));
        let mats = coarse.jacobians();
        let (mut work, mut cache) = (Work::new(self.n * self.n), RayleighCache::default());
        let mut f = |y: &[f64], cutoff: f64| {
            coarse.search_objective((y, cutoff), &mats, (&mut work, &mut cache))
        };
        let (y, evals) = search(&mut f, self.n, units, settings);
        Some((self.evaluate_scaled(&weights_of(&y)), evals))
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
