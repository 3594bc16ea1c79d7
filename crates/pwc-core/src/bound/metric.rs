//! The norm in which the sampled bounds (Theorem 1, eq. 3, and eq. 16) evaluate mu (eq. 2),
//! delta and k_g (eq. 14): a general [`Norm`], or the diagonally weighted 2-norm on a fast path.

use crate::lognorm::{symmetric_max_eigenvalue, Norm};
use nalgebra::DMatrix;

/// The norm in which mu, delta and k_g are evaluated: a general [`Norm`], or ||D x||_2 on the
/// fast path (D = 1 for the plain 2-norm).
pub(super) enum Metric<'a> {
    General(&'a Norm),
    Diag(&'a [f64]),
}

impl<'a> Metric<'a> {
    pub(super) fn of(norm: &'a Norm, ones: &'a [f64]) -> Metric<'a> {
        match norm {
            Norm::Two => Metric::Diag(ones),
            Norm::Weighted2(w) => Metric::Diag(w),
            other => Metric::General(other),
        }
    }

    /// mu of the row-major n x n matrix `a` (the last one's is remembered in `work`: along the
    /// trajectory of a linear time-invariant model every Jacobian is the same matrix, and its
    /// eigenvalue problem, O(n^3), is solved once per metric instead of once per sample).
    pub(super) fn mu(&self, a: &[f64], n: usize, work: &mut Work) -> f64 {
        let weights: &[f64] = match self {
            Metric::Diag(d) => d,
            Metric::General(_) => &[],
        };
        let same = work.key.len() == a.len() + weights.len()
            && work.key[..a.len()] == *a
            && work.key[a.len()..] == *weights;
        if !same {
            work.key.clear();
            work.key.extend_from_slice(a);
            work.key.extend_from_slice(weights);
            work.mu = self.mu_of(a, n, &mut work.buf);
        }
        work.mu
    }

    fn mu_of(&self, a: &[f64], n: usize, work: &mut [f64]) -> f64 {
        match self {
            Metric::Diag(d) => {
                for i in 0..n {
                    for j in 0..=i {
                        work[i * n + j] = scaled_symmetric(a, n, d, i, j);
                    }
                }
                symmetric_max_eigenvalue(&mut work[..n * n], n)
            }
            Metric::General(norm) => norm.log_norm(&DMatrix::from_row_slice(n, n, a)),
        }
    }

    pub(super) fn vector(&self, v: &[f64]) -> f64 {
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
    pub(super) fn control(&self, v: &[f64]) -> f64 {
        match self {
            Metric::Diag(_) => Norm::Two.vector(v),
            Metric::General(norm) => norm.control_vector(v),
        }
    }

    /// The induced norm of the row-major n x m matrix `g` (controls -> states).
    pub(super) fn matrix(&self, g: &[f64], n: usize, m: usize, work: &mut Work) -> f64 {
        let work = &mut work.buf;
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

/// Entry (i, j) of sym(D A D^-1) = (D A D^-1 + (D A D^-1)') / 2 for the row-major n x n
/// matrix `a` and the diagonal weights `d`: the matrix whose largest eigenvalue is mu_D(A).
#[inline(always)]
pub(super) fn scaled_symmetric(a: &[f64], n: usize, d: &[f64], i: usize, j: usize) -> f64 {
    0.5 * (a[i * n + j] * d[i] / d[j] + a[j * n + i] * d[j] / d[i])
}

/// Scratch space of [`Metric`] for matrices of up to `len` entries, with the memo of
/// [`Metric::mu`] (the last matrix and weights, and their mu).
pub(super) struct Work {
    buf: Vec<f64>,
    key: Vec<f64>,
    mu: f64,
}

impl Work {
    pub(super) fn new(len: usize) -> Work {
        Work {
            buf: vec![0.0; len],
            key: vec![],
            mu: f64::NAN,
        }
    }
}

/// Row-major copy of a matrix.
pub(super) fn row_major(a: &DMatrix<f64>) -> Vec<f64> {
    let mut out = Vec::with_capacity(a.len());
    for i in 0..a.nrows() {
        for j in 0..a.ncols() {
            out.push(a[(i, j)]);
        }
    }
    out
}
