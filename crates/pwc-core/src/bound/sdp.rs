//! Full-matrix weightings of Theorem 1 (eq. 3): the norm ||x||_P = ||L x||_2, P = L'L, chosen per
//! time segment to make mu_P(dF/dx) small over the segment's Jacobians, with the coordinate
//! change between segments accounted for. Opt-in ([`super::ScalingSettings::full_matrix_segments`]).
//!
//! mu_P(A) = lambda_max((M + M') / 2), M = L A L^-1 (the weighted 2-norm's logarithmic norm, eq. 2);
//! for a diagonalisable A, P from its eigenvectors gives the spectral abscissa max Re lambda(A),
//! the smallest mu in any norm. Minimising max_i mu_P(A_i) over P is a quasi-convex generalised
//! eigenvalue problem (the LMIs A_i' P + P A_i <= 2 t P), an SDP per value of t. Clarabel's PSD
//! cones need its `sdp` feature, which links BLAS and LAPACK (system libraries, not allowed here),
//! so the minimum is found directly over L: BFGS on a soft maximum (temperature 1e-4 of the
//! largest ||A_i||) of mu_{L'L}(A_i) with the exact gradient
//!   d mu / dL = v (L^-1 M v)' - (M' v)(L^-1 v)',  v the top eigenvector of (M + M') / 2,
//! from the segment's diagonal scaling (the best point seen is kept, so it never ends above it),
//! with Armijo backtracking.
//! mu_P is invariant under L -> c L; L is normalised to its smallest singular value 1, so that
//! ||e||_2 <= ||L e||_2 and the bound is on the Euclidean error.
//!
//! The bound ([`theorem1_full_matrix`]): Theorem 1 in ||.||_{P_k} on segment k, exactly as the
//! sampled bound of [`super::theorem1`] (l the largest mu_{P_k} of the 15 Jacobians of each grid
//! interval, delta its largest ||L_k (F(x~, u*) - F(x~, u~))||), and at the change from segment k
//! to k + 1 the error bound is multiplied by the norm-equivalence constant
//! ||L_{k+1} L_k^-1||_2 (||L_{k+1} e|| <= ||L_{k+1} L_k^-1|| ||L_k e||). Like that bound it is a
//! sampled estimate, not a proof (the a-posteriori bound is the rigorous one). The segmentation:
//! `segments` equal groups of grid intervals, and one segment (a constant full P); the smaller
//! bound is kept.

use super::theorem1::Theorem1Samples;
use super::{e_bar, scaling::normalised};
use crate::lognorm::symmetric_max_eigenvalue;
use nalgebra::DMatrix;

/// mu_P(A) for P = L'L (`linv` = L^-1) and its gradient with respect to L.
fn mu_with_gradient(
    l: &DMatrix<f64>,
    linv: &DMatrix<f64>,
    a: &DMatrix<f64>,
) -> (f64, DMatrix<f64>) {
    let m = l * a * linv;
    let s = (&m + m.transpose()) * 0.5;
    let eig = s.symmetric_eigen();
    let k = eig.eigenvalues.imax();
    let v = eig.eigenvectors.column(k).into_owned();
    let g = &v * (linv * (&m * &v)).transpose() - (m.transpose() * &v) * (linv * &v).transpose();
    (eig.eigenvalues[k], g)
}

/// The soft maximum tau ln sum exp(mu_i / tau) of mu_{L'L}(A_i), its gradient, and the true max.
fn soft_max(l: &DMatrix<f64>, a: &[DMatrix<f64>], tau: f64) -> Option<(f64, DMatrix<f64>, f64)> {
    let linv = l.clone().try_inverse()?;
    let parts: Vec<(f64, DMatrix<f64>)> =
        a.iter().map(|ai| mu_with_gradient(l, &linv, ai)).collect();
    let top = parts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
    if !top.is_finite() {
        return None;
    }
    let w: Vec<f64> = parts.iter().map(|p| ((p.0 - top) / tau).exp()).collect();
    let sum: f64 = w.iter().sum();
    let mut g = DMatrix::zeros(l.nrows(), l.ncols());
    for (wi, p) in w.iter().zip(&parts) {
        g += &p.1 * (wi / sum);
    }
    Some((top + tau * sum.ln(), g, top))
}

/// L / its smallest singular value.
fn normalise(l: DMatrix<f64>) -> DMatrix<f64> {
    let s = l.singular_values().min();
    if s > 0.0 && s.is_finite() {
        l / s
    } else {
        l
    }
}

/// The weighting L (P = L'L, smallest singular value 1) minimising max_i mu_P(A_i) by BFGS on
/// the soft maximum from `start` (module doc), and that maximum. At most `iterations` steps.
pub fn full_matrix_weighting(
    a: &[DMatrix<f64>],
    start: &DMatrix<f64>,
    iterations: usize,
) -> (DMatrix<f64>, f64) {
    let n = start.nrows();
    let Some((_, _, m0)) = soft_max(start, a, 1.0) else {
        return (start.clone(), f64::INFINITY);
    };
    // Temperature: a small fraction of the scale of the values (the soft max is within
    // tau ln(count) of the max).
    let spread = a.iter().map(|x| x.norm()).fold(0.0, f64::max).max(1e-12);
    let tau = 1e-4 * spread / (a.len().max(2) as f64).ln();
    let (mut l, mut best_l, mut best) = (start.clone(), start.clone(), m0);
    let Some((mut f, mut g, _)) = soft_max(&l, a, tau) else {
        return (normalise(start.clone()), m0);
    };
    let dim = n * n;
    let scale0 = 1.0 / g.norm().max(1e-300);
    let mut h = DMatrix::<f64>::identity(dim, dim) * scale0;
    let vec_of = |m: &DMatrix<f64>| nalgebra::DVector::from_column_slice(m.as_slice());
    for _ in 0..iterations {
        let gv = vec_of(&g);
        let mut p = -(&h * &gv);
        if gv.dot(&p) >= 0.0 {
            h = DMatrix::identity(dim, dim) * scale0;
            p = -&gv * scale0;
        }
        let slope = gv.dot(&p);
        if -slope <= 1e-30 * (1.0 + f.abs()) {
            break;
        }
        let dir = DMatrix::from_column_slice(n, n, p.as_slice());
        let mut t = 1.0;
        let mut next = None;
        for _ in 0..40 {
            let trial = &l + &dir * t;
            if let Some((ft, gt, mt)) = soft_max(&trial, a, tau) {
                if ft <= f + 1e-4 * t * slope {
                    next = Some((trial, ft, gt, mt));
                    break;
                }
            }
            t *= 0.5;
        }
        let Some((trial, ft, gt, mt)) = next else {
            break;
        };
        let sv = vec_of(&(&trial - &l));
        let yv = vec_of(&gt) - &gv;
        let sy = sv.dot(&yv);
        if sy > 1e-12 * sv.norm() * yv.norm() {
            // H <- (I - rho s y') H (I - rho y s') + rho s s'.
            let rho = 1.0 / sy;
            let hy = &h * &yv;
            let yhy = yv.dot(&hy);
            h += (&sv * sv.transpose()) * (rho * (1.0 + rho * yhy))
                - (&hy * sv.transpose() + &sv * hy.transpose()) * rho;
        }
        (l, f, g) = (trial, ft, gt);
        if mt < best {
            (best, best_l) = (mt, l.clone());
        }
    }
    (normalise(best_l), best)
}

/// mu_P(A) for the row-major n x n matrix `a`: lambda_max of the symmetric part of L A L^-1.
fn mu_rows(l: &DMatrix<f64>, linv: &DMatrix<f64>, a: &[f64], n: usize, work: &mut [f64]) -> f64 {
    let m = l * DMatrix::from_row_slice(n, n, a) * linv;
    for i in 0..n {
        for j in 0..n {
            work[i * n + j] = 0.5 * (m[(i, j)] + m[(j, i)]);
        }
    }
    symmetric_max_eigenvalue(&mut work[..n * n], n)
}

/// ||L v||_2.
fn weighted(l: &DMatrix<f64>, v: &[f64]) -> f64 {
    (l * nalgebra::DVector::from_column_slice(v)).norm()
}

/// Theorem 1 with one full-matrix weighting per segment (module doc).
#[derive(Debug, Clone, serde::Serialize)]
pub struct FullMatrixTheorem1 {
    /// The bound on the Euclidean final error.
    pub bound: f64,
    /// The number of segments of the kept bound (1: a constant P).
    pub segments: usize,
    /// Its segments' start times (s).
    pub segment_starts_s: Vec<f64>,
    /// The norm-equivalence constants ||L_{k+1} L_k^-1||_2 at its segment changes.
    pub changes: Vec<f64>,
}

/// The bound along `samples` with the weightings `ls` on the groups `groups` of grid intervals.
fn propagate(
    samples: &Theorem1Samples,
    groups: &[(usize, usize)],
    ls: &[DMatrix<f64>],
) -> (f64, Vec<f64>) {
    let n = samples.n;
    let mut work = vec![0.0; n * n];
    let mut gamma = weighted(&ls[0], &samples.err[0]);
    let mut changes = vec![];
    for (g, &(a, b)) in groups.iter().enumerate() {
        let l = &ls[g];
        let Some(linv) = l.clone().try_inverse() else {
            return (f64::INFINITY, changes);
        };
        if g > 0 {
            let c = (l * ls[g - 1]
                .clone()
                .try_inverse()
                .unwrap_or(DMatrix::zeros(n, n)))
            .singular_values()
            .max();
            changes.push(c);
            gamma *= c;
        }
        for k in a..b {
            let h = samples.t[k + 1] - samples.t[k];
            let mu = samples.jac[k]
                .chunks(n * n)
                .map(|j| mu_rows(l, &linv, j, n, &mut work))
                .fold(f64::NEG_INFINITY, f64::max);
            let d = samples.dvec[k]
                .chunks(n)
                .map(|v| weighted(l, v))
                .fold(0.0, f64::max);
            gamma = (mu * h).exp() * gamma + d * e_bar(h, mu);
        }
    }
    // ||e||_2 <= ||L^-1||_2 ||L e||_2 (= ||L e|| after the normalisation).
    let last = ls.last().unwrap();
    let smin = last.singular_values().min();
    (
        if smin > 0.0 {
            gamma / smin
        } else {
            f64::INFINITY
        },
        changes,
    )
}

/// Theorem 1 along `samples` with full-matrix weightings on `segments` equal groups of grid
/// intervals, and with one constant weighting; the smaller (module doc). `weights`: the diagonal
/// scaling every weighting starts from (the search of [`super::scaling`]); `iterations` per
/// segment. The weightings are fitted to the middle Jacobian of every `stride`-th interval.
pub fn theorem1_full_matrix(
    samples: &Theorem1Samples,
    weights: &[f64],
    segments: usize,
    iterations: usize,
) -> FullMatrixTheorem1 {
    let n = samples.n;
    let k = samples.jac.len();
    let start = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(normalised(weights)));
    let middle = |i: usize| {
        let off = super::theorem1::MIDDLE * n * n;
        DMatrix::from_row_slice(n, n, &samples.jac[i][off..off + n * n])
    };
    let mut best: Option<FullMatrixTheorem1> = None;
    let mut counts = vec![1];
    if segments > 1 {
        counts.push(segments.min(k.max(1)));
    }
    for count in counts {
        let per = k.div_ceil(count.max(1)).max(1);
        let groups: Vec<(usize, usize)> =
            (0..k).step_by(per).map(|a| (a, (a + per).min(k))).collect();
        let ls: Vec<DMatrix<f64>> = groups
            .iter()
            .map(|&(a, b)| {
                let stride = (b - a).div_ceil(24).max(1);
                let js: Vec<DMatrix<f64>> = (a..b).step_by(stride).map(middle).collect();
                full_matrix_weighting(&js, &start, iterations).0
            })
            .collect();
        if ls.is_empty() {
            continue;
        }
        let (bound, changes) = propagate(samples, &groups, &ls);
        if best.as_ref().is_none_or(|b| bound < b.bound) {
            best = Some(FullMatrixTheorem1 {
                bound,
                segments: groups.len(),
                segment_starts_s: groups.iter().map(|g| samples.t[g.0]).collect(),
                changes,
            });
        }
    }
    // The diagonal scaling itself, for comparison (never reported above it).
    let diag = propagate(samples, &[(0, k)], std::slice::from_ref(&start)).0;
    let mut out = best.unwrap_or(FullMatrixTheorem1 {
        bound: diag,
        segments: 1,
        segment_starts_s: vec![0.0],
        changes: vec![],
    });
    if diag < out.bound {
        out = FullMatrixTheorem1 {
            bound: diag,
            segments: 1,
            segment_starts_s: vec![0.0],
            changes: vec![],
        };
    }
    out
}
