//! Vector norms, induced matrix norms and logarithmic norms mu(A) (paper, Definition 1, eq. 2).
//!
//! mu(A) = lim_{h -> 0+} (||I + h A|| - 1) / h, in closed form (Söderlind, ref. [12]):
//! - 1-norm: max_j (a_jj + sum_{i != j} |a_ij|)  (column sums),
//! - 2-norm: the largest eigenvalue of (A + A') / 2,
//! - inf-norm: max_i (a_ii + sum_{j != i} |a_ij|)  (row sums),
//! - weighted 2-norm ||x||_D = ||D x||_2 with D diagonal: mu_2(D A D^-1).
//!
//! The norm chosen in a problem file (`objective.norm`) is used for l(t), delta(t), rho and k_g of
//! Theorem 1 and eq. (16), so the bounds are bounds on the error measured in that norm.

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// The norm of the error estimates.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Norm {
    One,
    Two,
    Inf,
    /// ||x|| = ||D x||_2 with D = diag(weights), all weights > 0.
    Weighted2(Vec<f64>),
}

impl Norm {
    /// Parses "1", "2", "inf" (the problem file's `objective.norm`).
    pub fn parse(s: &str) -> Result<Norm> {
        match s.trim().to_ascii_lowercase().as_str() {
            "1" => Ok(Norm::One),
            "2" => Ok(Norm::Two),
            "inf" | "infinity" | "max" => Ok(Norm::Inf),
            other => Err(Error::input(
                "objective.norm",
                format!("'{other}' is not a norm: use \"1\", \"2\" or \"inf\""),
            )),
        }
    }

    /// A short name for reports.
    pub fn label(&self) -> String {
        match self {
            Norm::One => "1".into(),
            Norm::Two => "2".into(),
            Norm::Inf => "inf".into(),
            Norm::Weighted2(_) => "weighted 2".into(),
        }
    }

    /// ||v||.
    pub fn vector(&self, v: &[f64]) -> f64 {
        match self {
            Norm::One => v.iter().map(|x| x.abs()).sum(),
            Norm::Two => v.iter().map(|x| x * x).sum::<f64>().sqrt(),
            Norm::Inf => v.iter().fold(0.0, |m, x| m.max(x.abs())),
            Norm::Weighted2(d) => v
                .iter()
                .zip(d)
                .map(|(x, w)| (x * w).powi(2))
                .sum::<f64>()
                .sqrt(),
        }
    }

    /// The norm used on control vectors alongside this state norm: the same for 1, 2 and inf,
    /// the plain 2-norm for a weighted state norm (see [`Norm::matrix`]).
    pub fn control_vector(&self, v: &[f64]) -> f64 {
        match self {
            Norm::Weighted2(_) => Norm::Two.vector(v),
            other => other.vector(v),
        }
    }

    /// The induced norm of an n x m matrix A as a map from (R^m, 2-norm on controls for the
    /// weighted case) to (R^n, this norm). For 1 and inf the same norm is used on both sides.
    pub fn matrix(&self, a: &DMatrix<f64>) -> f64 {
        match self {
            Norm::One => (0..a.ncols())
                .map(|j| a.column(j).iter().map(|x| x.abs()).sum::<f64>())
                .fold(0.0, f64::max),
            Norm::Inf => (0..a.nrows())
                .map(|i| a.row(i).iter().map(|x| x.abs()).sum::<f64>())
                .fold(0.0, f64::max),
            Norm::Two => spectral_norm(a),
            Norm::Weighted2(d) => {
                let mut da = a.clone();
                for i in 0..a.nrows() {
                    da.row_mut(i).scale_mut(d[i]);
                }
                spectral_norm(&da)
            }
        }
    }

    /// The logarithmic norm mu(A) of a square matrix.
    pub fn log_norm(&self, a: &DMatrix<f64>) -> f64 {
        let n = a.nrows();
        match self {
            Norm::One => (0..n)
                .map(|j| {
                    a[(j, j)]
                        + (0..n)
                            .filter(|&i| i != j)
                            .map(|i| a[(i, j)].abs())
                            .sum::<f64>()
                })
                .fold(f64::NEG_INFINITY, f64::max),
            Norm::Inf => (0..n)
                .map(|i| {
                    a[(i, i)]
                        + (0..n)
                            .filter(|&j| j != i)
                            .map(|j| a[(i, j)].abs())
                            .sum::<f64>()
                })
                .fold(f64::NEG_INFINITY, f64::max),
            Norm::Two => sym_max_eigenvalue(a),
            Norm::Weighted2(d) => {
                let mut s = a.clone();
                for i in 0..n {
                    for j in 0..n {
                        s[(i, j)] *= d[i] / d[j];
                    }
                }
                sym_max_eigenvalue(&s)
            }
        }
    }

    /// Checks the weights of a weighted norm.
    pub fn check(&self, n: usize) -> Result<()> {
        if let Norm::Weighted2(d) = self {
            if d.len() != n || d.iter().any(|w| !(*w > 0.0 && w.is_finite())) {
                return Err(Error::input(
                    "objective.weights",
                    format!("a weighted norm needs {n} positive weights"),
                ));
            }
        }
        Ok(())
    }
}

/// Largest eigenvalue of (A + A') / 2.
fn sym_max_eigenvalue(a: &DMatrix<f64>) -> f64 {
    let s = (a + a.transpose()) * 0.5;
    s.symmetric_eigenvalues()
        .iter()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Largest singular value.
fn spectral_norm(a: &DMatrix<f64>) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    let ata = a.transpose() * a;
    ata.symmetric_eigenvalues()
        .iter()
        .cloned()
        .fold(0.0, f64::max)
        .max(0.0)
        .sqrt()
}

/// The difference quotient (||I + h A|| - 1) / h of eq. (2), for tests and for users who want
/// to check a closed form.
pub fn log_norm_quotient(norm: &Norm, a: &DMatrix<f64>, h: f64) -> f64 {
    let n = a.nrows();
    let m = DMatrix::identity(n, n) + a * h;
    let induced = match norm {
        Norm::Weighted2(d) => {
            let dm = DMatrix::from_diagonal(&DVector::from_column_slice(d));
            let dinv =
                DMatrix::from_diagonal(&DVector::from_iterator(n, d.iter().map(|w| 1.0 / w)));
            spectral_norm(&(&dm * m * dinv))
        }
        _ => norm.matrix(&m),
    };
    (induced - 1.0) / h
}
