//! Theorem 1, eq. (3), along the computed reference and PWC trajectories (sampled).
//!
//! With (x*, u*) the reference and (x~, u~) the PWC pair,
//! l(t) >= mu(dF/dx(xi, u*(t), t)) for xi on the segment [x*(t), x~(t)],
//! delta(t) = ||F(x~, u*, t) - F(x~, u~, t)|| and rho = ||x*(0) - x~(0)||,
//! ||x*(t) - x~(t)|| <= gamma(t), gamma' = l gamma + delta, gamma(0) = rho.
//! Here l(t) is the maximum of mu over 5 points of the segment and delta(t) is evaluated exactly;
//! on every grid interval (the grid contains every control knot, so both controls are constant
//! on it) l and delta are replaced by their maxima at the interval's ends and middle (15 values
//! of mu, 3 of delta), and gamma is propagated exactly for those constants. Because the segment
//! and the interval are sampled, this is a careful *estimate* of the theorem's bound, not a
//! proof; the tests check it against the actual error at every grid time. An interval's start
//! samples are the previous interval's end samples where both controls are the same there
//! (sampled and evaluated once).

use super::e_bar;
use super::metric::{row_major, Metric, Work};
use super::rayleigh::{pruned_objective, RayleighCache};
use super::scaling::{finite_ln, normalised, search, weights_of, ScalingSettings};
use crate::error::Result;
use crate::integrate::Trajectory;
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::{eval, state_jacobian, System};
use rayon::prelude::*;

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
pub(super) const MIDDLE: usize = SEGMENT.len() + SEGMENT.len() / 2;

/// Everything Theorem 1 needs along a pair of trajectories, independent of the norm: the
/// Jacobians dF/dx on the segments and the control differences F(x~, u*) - F(x~, u~), sampled on
/// the grid. Evaluating the bound in a norm is then a loop of small eigenvalue problems.
#[derive(Debug, Clone)]
pub struct Theorem1Samples {
    pub(super) n: usize,
    /// Grid times.
    pub(super) t: Vec<f64>,
    /// Per grid interval: PER_INTERVAL row-major n x n Jacobians.
    pub(super) jac: Vec<Vec<f64>>,
    /// Per grid interval: 3 vectors F(x~, u*) - F(x~, u~) (start, middle, end).
    pub(super) dvec: Vec<Vec<f64>>,
    /// x*(t) - x~(t) at the grid times.
    pub(super) err: Vec<Vec<f64>>,
    /// Per grid interval: its start samples are the previous interval's end samples (the same
    /// time and controls), so their mu are too.
    pub(super) shared: Vec<bool>,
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
        // The controls of each interval (constant on it: the grid holds every knot). The samples
        // at an interval's end are those at the next one's start where both controls are the
        // same there (they are functions of t and the controls): evaluated once, copied after.
        let controls: Vec<(&[f64], &[f64])> = ts
            .windows(2)
            .map(|w| {
                let tm = 0.5 * (w[0] + w[1]);
                (ur.value_at(tm), up.value_at(tm))
            })
            .collect();
        let shared: Vec<bool> = (0..controls.len())
            .map(|k| k > 0 && controls[k - 1] == controls[k])
            .collect();
        // Every interval's own samples, on all cores (the first error by interval, as in order).
        let own: Vec<Result<(Vec<f64>, Vec<f64>)>> = ts
            .par_windows(2)
            .enumerate()
            .with_min_len(8)
            .map(|(k, w)| {
                let (t0, t1) = (w[0], w[1]);
                let tm = 0.5 * (t0 + t1);
                let (u_ref, u_pwc) = controls[k];
                let mut js = Vec::with_capacity(PER_INTERVAL * n * n);
                let mut ds = Vec::with_capacity(3 * n);
                let mut xi = vec![0.0; n];
                for (which, t) in [t0, tm, t1].into_iter().enumerate() {
                    if which == 0 && shared[k] {
                        continue;
                    }
                    let (a, b) = (xr.sample(t), xp.sample(t));
                    for s in SEGMENT {
                        for i in 0..n {
                            xi[i] = a[i] + s * (b[i] - a[i]);
                        }
                        js.extend(row_major(&state_jacobian(sys, &xi, u_ref, t)?));
                    }
                    let fd = eval(sys, &b, u_ref, t)? - eval(sys, &b, u_pwc, t)?;
                    ds.extend(fd.iter());
                }
                Ok((js, ds))
            })
            .collect();
        let mut jac: Vec<Vec<f64>> = Vec::with_capacity(own.len());
        let mut dvec: Vec<Vec<f64>> = Vec::with_capacity(own.len());
        for (k, o) in own.into_iter().enumerate() {
            let (js, ds) = o?;
            let (js, ds) = if shared[k] {
                let (pj, pd) = (&jac[k - 1], &dvec[k - 1]);
                let per = SEGMENT.len() * n * n;
                (
                    [&pj[pj.len() - per..], &js[..]].concat(),
                    [&pd[pd.len() - n..], &ds[..]].concat(),
                )
            } else {
                (js, ds)
            };
            jac.push(js);
            dvec.push(ds);
        }
        let err = std::iter::once(0.0)
            .chain(ts[1..].iter().copied())
            .map(|t| diff(&xr.sample(t), &xp.sample(t)))
            .collect();
        Ok(Theorem1Samples {
            n,
            t: ts,
            jac,
            dvec,
            err,
            shared,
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
        // The mu of every interval's samples (but the start samples it shares with the previous
        // interval's end): independent small eigenvalue problems, on all cores; the recursion
        // below is sequential and cheap.
        let mus: Vec<Vec<f64>> = self
            .jac
            .par_iter()
            .enumerate()
            .with_min_len(16)
            .map_init(
                || Work::new(n * n),
                |work, (k, js)| {
                    let skip = if self.shared[k] { SEGMENT.len() } else { 0 };
                    js.chunks(n * n)
                        .skip(skip)
                        .map(|a| metric.mu(a, n, work))
                        .collect()
                },
            )
            .collect();
        let mut gamma = metric.vector(&self.err[0]);
        let mut out = Theorem1 {
            t: vec![0.0],
            bound: vec![gamma],
            actual: vec![],
            l: vec![],
            delta: vec![],
            weights: None,
        };
        let mut ls: Vec<f64> = Vec::with_capacity(PER_INTERVAL);
        for (k, w) in self.t.windows(2).enumerate() {
            let h = w[1] - w[0];
            // The start's samples are the previous end's where they are shared.
            let per = SEGMENT.len();
            let start: Vec<f64> = if self.shared[k] {
                ls[PER_INTERVAL - per..].to_vec()
            } else {
                vec![]
            };
            ls.clear();
            ls.extend_from_slice(&start);
            ls.extend_from_slice(&mus[k]);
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
    /// intervals, each with the mu of one Jacobian (`mats`: the middle of its middle interval)
    /// and the largest delta of its intervals. Cheap and smooth enough to rank scalings; never
    /// reported. Exact below `cutoff`, else possibly a lower bound >= `cutoff`
    /// ([`super::rayleigh`]).
    fn search_objective(
        &self,
        (y, cutoff): (&[f64], f64),
        groups: &[(usize, usize)],
        mats: &[&[f64]],
        (work, cache): (&mut Work, &mut RayleighCache),
    ) -> f64 {
        let n = self.n;
        let d = weights_of(y);
        let metric = Metric::Diag(&d);
        let gamma0 = metric.vector(&self.err[0]);
        let deltas: Vec<f64> = groups
            .iter()
            .map(|&(a, b)| {
                let mut dl = 0.0f64;
                for k in a..b {
                    for v in self.dvec[k].chunks(n) {
                        dl = dl.max(metric.vector(v));
                    }
                }
                dl
            })
            .collect();
        pruned_objective(cache, mats, n, &d, cutoff, work, &mut |ls| {
            let mut gamma = gamma0;
            for (g, &(a, b)) in groups.iter().enumerate() {
                let h = self.t[b] - self.t[a];
                gamma = (ls[g] * h).exp() * gamma + deltas[g] * e_bar(h, ls[g]);
            }
            finite_ln(gamma)
        })
    }

    /// The Euclidean bound with the best diagonal scaling found (see the module doc), and the
    /// unscaled one. `units` (one per state) defines the groups of the first search stage.
    pub fn optimal(&self, units: &[String], settings: &ScalingSettings) -> ScaledTheorem1 {
        // The unscaled bound and the search are independent: on two threads at once.
        let (unscaled, searched) = rayon::join(
            || self.evaluate(&Norm::Two),
            || self.searched(units, settings),
        );
        let mut best = Theorem1 {
            weights: Some(vec![1.0; self.n]),
            ..unscaled.clone()
        };
        let mut evaluations = 0;
        if let Some((cand, evals)) = searched {
            evaluations = evals;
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

    /// The bound with the diagonal scaling the search finds and the search's objective
    /// evaluations (None: no search: disabled, one state or no samples).
    fn searched(&self, units: &[String], settings: &ScalingSettings) -> Option<(Theorem1, usize)> {
        if settings.enabled && self.n > 1 && !self.jac.is_empty() {
            let k = self.jac.len();
            let per = k.div_ceil(settings.search_intervals.max(1));
            let groups: Vec<(usize, usize)> =
                (0..k).step_by(per).map(|a| (a, (a + per).min(k))).collect();
            let nn = self.n * self.n;
            let mats: Vec<&[f64]> = groups
                .iter()
                .map(|&(a, b)| &self.jac[(a + b - 1) / 2][MIDDLE * nn..(MIDDLE + 1) * nn])
                .collect();
            let (mut work, mut cache) = (Work::new(nn), RayleighCache::default());
            let mut f = |y: &[f64], cutoff: f64| {
                self.search_objective((y, cutoff), &groups, &mats, (&mut work, &mut cache))
            };
            let (y, evals) = search(&mut f, self.n, units, settings);
            Some((self.evaluate_scaled(&weights_of(&y)), evals))
        } else {
            None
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
