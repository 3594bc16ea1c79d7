//! Vector norms, induced matrix norms and logarithmic norms mu(A) (paper, Definition 1, eq. 2).
//!
//! mu(A) = lim_{h -> 0+} (||I + h A|| - 1) / h, in closed form (Söderlind, ref. \[12\]):
//! - 1-norm: max_j (a_jj + sum_{i != j} |a_ij|)  (column sums),
//! - 2-norm: the largest eigenvalue of (A + A') / 2,
//! - inf-norm: max_i (a_ii + sum_{j != i} |a_ij|)  (row sums),
//! - weighted 2-norm ||x||_D = ||D x||_2 with D diagonal: mu_2(D A D^-1).
//!
//! The norm chosen in a problem file (`objective.norm`) is used for l(t), delta(t), rho and k_g of
//! Theorem 1 and eq. (16), so the bounds are bounds on the error measured in that norm. For "2",
//! [`crate::bound`] also searches the best diagonal scaling ||D x||_2 (min d = 1, so that it bounds
//! the Euclidean error too) and reports that bound.
//!
//! The 2-norm logarithmic norms go through [`symmetric_max_eigenvalue`] (Householder
//! tridiagonalisation, bisection and monotone Newton from above), which returns an upper value of
//! the largest eigenvalue to ~1e-9 relative, at about half the cost of a full eigen-decomposition.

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
    let n = a.nrows();
    let mut s = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            s[i * n + j] = 0.5 * (a[(i, j)] + a[(j, i)]);
        }
    }
    symmetric_max_eigenvalue(&mut s, n)
}

/// The largest eigenvalue of the symmetric n x n matrix `s` (row-major, only its lower triangle
/// is read; overwritten): Householder reduction to tridiagonal form, then bisection with Sturm
/// counts. The returned value is the upper end of the final bracket, so up to rounding it is never
/// below the exact eigenvalue. For the 12 x 12 matrices of ODIN this is about 5 times faster than
/// a full symmetric eigen-decomposition, which matters because the optimal scaling of
/// [`crate::bound`] evaluates it thousands of times per search.
pub fn symmetric_max_eigenvalue(s: &mut [f64], n: usize) -> f64 {
    assert_eq!(
        s.len(),
        n * n,
        "symmetric_max_eigenvalue: {n} x {n} needs {} entries",
        n * n
    );
    match n {
        0 => return f64::NEG_INFINITY,
        1 => return s[0],
        2 => {
            let (a, b, c) = (s[0], s[2], s[3]);
            let m = 0.5 * (a + c);
            let r = (0.5 * (a - c)).hypot(b);
            return m + r + 2.0 * f64::EPSILON * (m.abs() + r);
        }
        _ => {}
    }
    // d, e, v, p on the stack up to 16 x 16 (the scaling searches call this thousands of times
    // per bound; the heap only for larger matrices).
    let mut stack = [0.0f64; 64];
    let mut heap = Vec::new();
    let scratch: &mut [f64] = if 4 * n <= stack.len() {
        &mut stack[..4 * n]
    } else {
        heap.resize(4 * n, 0.0);
        &mut heap
    };
    let (d, rest) = scratch.split_at_mut(n);
    let (e, rest) = rest.split_at_mut(n);
    let e = &mut e[..n - 1];
    let (v, p) = rest.split_at_mut(n);
    // Only the lower triangle is kept and read, row by row (contiguous). The sums of S22 v
    // below add their terms in increasing column order, as a plain sum over full rows would.
    for k in 0..n.saturating_sub(2) {
        // Householder reflector H = I - beta v v' mapping s[k+1.., k] onto -alpha e_1.
        let norm2: f64 = (k + 1..n).map(|i| s[i * n + k] * s[i * n + k]).sum();
        if norm2 == 0.0 {
            e[k] = 0.0;
            continue;
        }
        let x0 = s[(k + 1) * n + k];
        let alpha = if x0 >= 0.0 {
            -norm2.sqrt()
        } else {
            norm2.sqrt()
        };
        for i in k + 1..n {
            v[i] = s[i * n + k];
        }
        v[k + 1] -= alpha;
        let vk = &v[k + 1..n];
        let vv: f64 = vk.iter().map(|x| x * x).sum();
        e[k] = alpha;
        if vv == 0.0 {
            continue;
        }
        let beta = 2.0 / vv;
        // p = beta S22 v: row q of the lower triangle gives p_q its terms c <= q and each
        // p_c (c < q) its term c = q; rows in increasing q keep every p_r's terms in order.
        let pk = &mut p[k + 1..n];
        for (q, &vq) in vk.iter().enumerate() {
            let row = &s[(k + 1 + q) * n + k + 1..=(k + 1 + q) * n + k + 1 + q];
            let (before, own) = pk[..=q].split_at_mut(q);
            own[0] = row
                .iter()
                .zip(&vk[..=q])
                .fold(-0.0, |acc, (a, b)| acc + a * b);
            for (pc, a) in before.iter_mut().zip(&row[..q]) {
                *pc += a * vq;
            }
        }
        for pi in pk.iter_mut() {
            *pi *= beta;
        }
        // q = p - (beta / 2)(v'p) v, S22 -= v q' + q v'.
        let kk = 0.5 * beta * vk.iter().zip(pk.iter()).map(|(a, b)| a * b).sum::<f64>();
        for (pi, vi) in pk.iter_mut().zip(vk) {
            *pi -= kk * vi;
        }
        let pk = &p[k + 1..n];
        for (i, (&vi, &pi)) in vk.iter().zip(pk).enumerate() {
            let r = k + 1 + i;
            let row = &mut s[r * n + k + 1..=r * n + r];
            for ((w, &pj), &vj) in row.iter_mut().zip(&pk[..=i]).zip(&vk[..=i]) {
                *w = *w - vi * pj - pi * vj;
            }
        }
    }
    for (i, di) in d.iter_mut().enumerate() {
        *di = s[i * n + i];
    }
    e[n - 2] = s[(n - 1) * n + n - 2];
    if !d.iter().chain(e.iter()).all(|x| x.is_finite()) {
        return f64::NAN;
    }
    // Bracket: the largest diagonal entry (a Rayleigh quotient) below, Gershgorin above.
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    let mut scale = 0.0f64;
    for i in 0..n {
        let r = if i > 0 { e[i - 1].abs() } else { 0.0 } + if i + 1 < n { e[i].abs() } else { 0.0 };
        lo = lo.max(d[i]);
        hi = hi.max(d[i] + r);
        scale = scale.max(d[i].abs() + r);
    }
    if scale == 0.0 {
        return 0.0;
    }
    let tiny = f64::MIN_POSITIVE / f64::EPSILON;
    // Pivots r_i of the LDL' factorisation of x I - T: all are positive iff x > lambda_max.
    let above = |x: f64| -> bool {
        let mut r = x - d[0];
        if r <= 0.0 {
            return false;
        }
        for i in 1..n {
            r = x - d[i] - e[i - 1] * e[i - 1] / r;
            if r <= tiny {
                return false;
            }
        }
        true
    };
    // Widen the bracket by a few ulps of the scale to absorb the rounding of the reduction.
    hi += 8.0 * f64::EPSILON * scale;
    lo -= 8.0 * f64::EPSILON * scale;
    // Bisection to a coarse bracket, then Newton's method from above on det(x I - T): for a
    // polynomial with real roots the Newton iterates from the right of the largest root decrease
    // monotonically to it, so every iterate is an upper value; each one is checked (`above`).
    while hi - lo > 1e-3 * scale {
        let mid = 0.5 * (lo + hi);
        if above(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    for _ in 0..50 {
        // g = p'(x) / p(x) = sum_i r_i' / r_i.
        let (mut r, mut dr) = (hi - d[0], 1.0);
        if r <= 0.0 {
            break;
        }
        let mut g = dr / r;
        for i in 1..n {
            let e2 = e[i - 1] * e[i - 1];
            let (r_new, dr_new) = (hi - d[i] - e2 / r, 1.0 + e2 * dr / (r * r));
            r = r_new;
            dr = dr_new;
            if r <= tiny {
                break;
            }
            g += dr / r;
        }
        if !(r > tiny && g.is_finite() && g > 0.0) {
            break;
        }
        let step = 1.0 / g;
        let next = hi - step;
        if next.is_nan() || next <= lo || !above(next) {
            break;
        }
        hi = next;
        if step <= 1e-13 * scale {
            break;
        }
    }
    hi + 4.0 * f64::EPSILON * scale
}

/// Largest singular value.
fn spectral_norm(a: &DMatrix<f64>) -> f64 {
    if a.is_empty() {
        return 0.0;
    }
    let ata = a.transpose() * a;
    let m = ata.nrows();
    let mut s: Vec<f64> = ata.transpose().iter().copied().collect();
    symmetric_max_eigenvalue(&mut s, m).max(0.0).sqrt()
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
