//! Cheap lower bounds of the scaled logarithmic norm mu_D(A) = lambda_max(sym(D A D^-1))
//! (eq. 2 in the norm ||D x||_2) from Rayleigh quotients, and the pruned search objective of the
//! diagonal-scaling searches ([`super::scaling`]) built on them.
//!
//! For every unit vector z, z' sym(D A D^-1) z = sum_ij z_i d_i a_ij z_j / d_j <= mu_D(A): an
//! O(n^2) lower bound instead of an O(n^3) eigenvalue problem. The searches' objectives (the
//! grouped Theorem 1, eq. 3, and eq. 16) are non-decreasing in every mu they take (gamma' =
//! l gamma + delta with gamma, delta >= 0; eq. 16's l-bar and int l are monotone in l), so the
//! objective evaluated with lower bounds of the mu is a lower bound of the objective. A compass
//! search only asks whether a trial point beats the current one; where the lower bound already
//! does not, the trial is rejected without an eigen-solve. The vectors z are the eigenvectors of
//! the last accepted point (the current one of the search), taken as they are and mapped to the
//! trial's coordinates (the larger quotient is used), so a small move is rejected for ~2 O(n^2)
//! products per matrix. The decisions are the same as with exact evaluations (a rejected trial's
//! exact value is at least its lower bound, which is at least the cutoff), so the search visits
//! the same points and returns the same weights.

use super::metric::{scaled_symmetric, Metric, Work};
use nalgebra::DMatrix;

/// The eigenvectors of the last accepted point, one per matrix of the objective, and its weights.
#[derive(Default)]
pub(super) struct RayleighCache {
    /// Per matrix: the unit eigenvector z of sym(D A D^-1) for the largest eigenvalue (in the
    /// scaled coordinates D x).
    vecs: Vec<Vec<f64>>,
    /// The weights D of `vecs`.
    d: Vec<f64>,
    /// Per matrix: ||A||_F, rounded up.
    frobenius: Vec<f64>,
}

/// A trial the lower bounds do not reject is evaluated exactly in this many parts, each
/// followed by a look at the objective (rejected as soon as it reaches the cutoff).
const REFINEMENTS: usize = 4;

/// The largest state dimension pruned (larger: always exact).
const MAX_N: usize = 32;

impl RayleighCache {
    /// A lower bound of mu_D(a) for the row-major n x n matrix `a` (matrix `k` of the
    /// objective) at the weights `d`: the larger Rayleigh quotient p' A q / w'w (p = w D,
    /// q = w / D) of w = the remembered z and of w = the same direction in x (z_i d_i / d0_i),
    /// less a bound on the rounding of p' A q (4 (n + 2) eps ||p|| ||A||_F ||q||).
    fn lower(&self, k: usize, a: &[f64], n: usize, d: &[f64]) -> f64 {
        let z = &self.vecs[k];
        let mut p = [[0.0f64; 2]; MAX_N];
        let mut q = [[0.0f64; 2]; MAX_N];
        let (mut ww, mut pp, mut qq) = ([0.0f64; 2], [0.0f64; 2], [0.0f64; 2]);
        for i in 0..n {
            let w = [z[i], z[i] * d[i] / self.d[i]];
            for c in 0..2 {
                p[i][c] = w[c] * d[i];
                q[i][c] = w[c] / d[i];
                ww[c] += w[c] * w[c];
                pp[c] += p[i][c] * p[i][c];
                qq[c] += q[i][c] * q[i][c];
            }
        }
        let mut num = [0.0f64; 2];
        for i in 0..n {
            let row = &a[i * n..(i + 1) * n];
            let (mut r0, mut r1) = (0.0, 0.0);
            for j in 0..n {
                r0 += row[j] * q[j][0];
                r1 += row[j] * q[j][1];
            }
            num[0] += p[i][0] * r0;
            num[1] += p[i][1] * r1;
        }
        let eps = 4.0 * (n + 2) as f64 * f64::EPSILON;
        let quotient = |c: usize| {
            let slack = eps * (pp[c] * qq[c]).sqrt() * self.frobenius[k];
            (num[c] - slack) / ww[c] * (1.0 - eps)
        };
        // NaN (a zero vector) loses against the other; both NaN: NaN (no pruning).
        quotient(0).max(quotient(1))
    }

    /// Remembers the eigenvectors of the matrices `mats` at the weights `d` (their mu: `mus`),
    /// by inverse iteration with the shift just above mu (a Cholesky factorisation of
    /// sigma I - S, positive definite there); consecutive equal matrices share one.
    fn remember(&mut self, mats: &[&[f64]], n: usize, d: &[f64], mus: &[f64]) {
        let mut vecs: Vec<Vec<f64>> = Vec::with_capacity(mats.len());
        for (k, a) in mats.iter().enumerate() {
            if k > 0 && mats[k - 1] == *a {
                let prev = vecs[k - 1].clone();
                vecs.push(prev);
                continue;
            }
            let start = self
                .vecs
                .get(k)
                .filter(|v| v.iter().all(|x| x.is_finite()))
                .cloned()
                .unwrap_or_else(|| vec![1.0; n]);
            vecs.push(top_eigenvector(a, n, d, mus[k], start));
        }
        self.vecs = vecs;
        self.d = d.to_vec();
        if self.frobenius.len() != mats.len() {
            self.frobenius = mats
                .iter()
                .map(|a| a.iter().map(|v| v * v).sum::<f64>().sqrt() * (1.0 + 1e-12))
                .collect();
        }
    }
}

/// The unit eigenvector of S = sym(D A D^-1) for its largest eigenvalue `mu` (an upper value):
/// two steps of inverse iteration from `start` with the shift sigma slightly above mu. Any
/// unit vector is a valid Rayleigh vector, so a poor one (a near-double eigenvalue) only
/// prunes less.
fn top_eigenvector(a: &[f64], n: usize, d: &[f64], mu: f64, start: Vec<f64>) -> Vec<f64> {
    let s = DMatrix::from_fn(n, n, |i, j| scaled_symmetric(a, n, d, i, j));
    let scale = (0..n)
        .map(|i| s.row(i).iter().map(|v| v.abs()).sum::<f64>())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let mut w = nalgebra::DVector::from_vec(start);
    if !mu.is_finite() {
        return w.as_slice().to_vec();
    }
    for shift in [1e-10, 1e-7, 1e-4] {
        let m = DMatrix::identity(n, n) * (mu + shift * scale) - &s;
        if let Some(c) = m.cholesky() {
            for _ in 0..2 {
                w = c.solve(&w);
                let norm = w.norm();
                if !(norm.is_finite() && norm > 0.0) {
                    break;
                }
                w /= norm;
            }
            break;
        }
    }
    let norm = w.norm();
    if norm > 0.0 {
        w /= norm;
    }
    w.as_slice().to_vec()
}

/// A scaling search's objective `value(mus)` at the weights `d`, with `mus` the mu_D of the
/// matrices `mats` (row-major n x n) and `value` non-decreasing in each of them. Exact when it
/// is below `cutoff` (then `d` becomes the cache's point); otherwise possibly a lower bound that
/// is at least `cutoff` (module doc). `cutoff` = infinity: always exact.
pub(super) fn pruned_objective(
    cache: &mut RayleighCache,
    mats: &[&[f64]],
    n: usize,
    d: &[f64],
    cutoff: f64,
    work: &mut Work,
    value: &mut dyn FnMut(&[f64]) -> f64,
) -> f64 {
    let metric = Metric::Diag(d);
    let mut mus: Vec<f64>;
    if cutoff < f64::INFINITY && n <= MAX_N && cache.vecs.len() == mats.len() {
        // Lower bounds first, then exact values a quarter of the matrices at a time, until the
        // objective reaches the cutoff (rejected) or every value is exact.
        mus = (0..mats.len())
            .map(|k| cache.lower(k, mats[k], n, d))
            .collect();
        let v = value(&mus);
        if v >= cutoff {
            return v;
        }
        let chunk = mats.len().div_ceil(REFINEMENTS).max(1);
        for first in (0..mats.len()).step_by(chunk) {
            let last = (first + chunk).min(mats.len());
            for k in first..last {
                mus[k] = metric.mu(mats[k], n, work);
            }
            if last < mats.len() {
                let v = value(&mus);
                if v >= cutoff {
                    return v;
                }
            }
        }
    } else {
        mus = mats.iter().map(|a| metric.mu(a, n, work)).collect();
    }
    let v = value(&mus);
    if v < cutoff {
        cache.remember(mats, n, d, &mus);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded pseudo-random matrix.
    fn matrix(n: usize, seed: u64) -> Vec<f64> {
        let mut s = seed;
        (0..n * n)
            .map(|_| {
                s = s
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((s >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn rayleigh_bounds_are_below_mu_and_tight_at_the_remembered_point() {
        let n = 12;
        let mats: Vec<Vec<f64>> = (0..5).map(|k| matrix(n, k)).collect();
        let refs: Vec<&[f64]> = mats.iter().map(|m| m.as_slice()).collect();
        let d0: Vec<f64> = (0..n).map(|i| 1.0 + 0.3 * i as f64).collect();
        let mut work = Work::new(n * n);
        let mus0: Vec<f64> = refs
            .iter()
            .map(|a| Metric::Diag(&d0).mu(a, n, &mut work))
            .collect();
        let mut cache = RayleighCache::default();
        cache.remember(&refs, n, &d0, &mus0);
        for (k, a) in refs.iter().enumerate() {
            // At the point itself the quotient is mu to ~1e-9.
            let low = cache.lower(k, a, n, &d0);
            assert!(low <= mus0[k] && low >= mus0[k] - 1e-9 * mus0[k].abs().max(1.0));
            // Elsewhere: never above mu, and close for a small move.
            for (step, tol) in [(0.01f64, 1e-2), (1.0, f64::INFINITY)] {
                let mut d = d0.clone();
                d[k] *= step.exp();
                d[(k + 3) % n] /= (0.5 * step).exp();
                let mu = Metric::Diag(&d).mu(a, n, &mut work);
                let low = cache.lower(k, a, n, &d);
                assert!(low <= mu, "{low} > {mu}");
                assert!(mu - low <= tol, "step {step}: {low} vs {mu}");
            }
        }
    }

    #[test]
    fn pruned_objective_is_exact_below_the_cutoff_and_a_lower_bound_above() {
        let n = 6;
        let mats: Vec<Vec<f64>> = (0..4).map(|k| matrix(n, 10 + k)).collect();
        let refs: Vec<&[f64]> = mats.iter().map(|m| m.as_slice()).collect();
        let sum = |ls: &[f64]| ls.iter().sum::<f64>();
        let mut work = Work::new(n * n);
        let exact = |d: &[f64], work: &mut Work| -> f64 {
            refs.iter().map(|a| Metric::Diag(d).mu(a, n, work)).sum()
        };
        let mut cache = RayleighCache::default();
        let d0 = vec![1.0; n];
        let f0 = pruned_objective(
            &mut cache,
            &refs,
            n,
            &d0,
            f64::INFINITY,
            &mut work,
            &mut |l| sum(l),
        );
        assert_eq!(f0, exact(&d0, &mut work));
        let mut rejected = 0;
        for k in 0..n {
            let mut d = d0.clone();
            d[k] = 1.5;
            let f_exact = exact(&d, &mut work);
            let f = pruned_objective(&mut cache, &refs, n, &d, f0, &mut work, &mut |l| sum(l));
            if f_exact < f0 {
                assert_eq!(f, f_exact);
            } else {
                assert!(f >= f0 && f <= f_exact, "{f} {f_exact} {f0}");
                rejected += (f != f_exact) as usize;
            }
        }
        // Every trial was decided; the test is about the values, but some must be pruned.
        assert!(rejected > 0);
    }
}
