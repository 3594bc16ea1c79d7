//! The exact box-constrained damped step of the Levenberg-Marquardt method ([`box_step`]): a
//! semismooth Newton method on the n-dimensional dual, finished by a primal active-set method.

use nalgebra::{DMatrix, DVector};

/// The exact solution of the box-constrained damped step
///   min_dp 0.5 ||J dp + r||^2 + 0.5 lambda sum_c d2_c dp_c^2   s.t.  lo <= dp <= hi
/// (lambda > 0, d2 > 0, lo <= hi; infinite bounds allowed), or `None` if the methods below did
/// not finish (the caller then solves the QP). Meant for few residuals n and many parameters p:
/// O(n^2 p) per iteration (O(n p min(n, p)) when n > p).
///
/// Method: the dual in the n multipliers z of e = J dp + r. With
/// dp(z) = clamp(-D^-2 J' z, lo, hi), the dual function
///   psi(z) = lambda/2 |z|^2 - r'z - sum_c [ (J_c'z) dp_c(z) + d2_c/2 dp_c(z)^2 ]
/// is strongly convex, piecewise quadratic and C^1, with gradient lambda z - r - J dp(z); its
/// minimiser gives the primal solution dp(z*) (then J dp + r = lambda z*). Semismooth Newton on
/// psi with the generalised Hessian lambda I + J_F D_F^-2 J_F' (F: the parameters strictly inside
/// their bounds at z, i.e. the push-through system of the free variables), an Armijo line search
/// for global convergence, and finite termination: when the full Newton step stays in the same
/// piece (same free set, the others at the same bounds) it is the exact minimiser. Where this
/// crawls (many pieces crossed per step, seen with small lambda and ~100 free parameters) or
/// n > p, a primal active-set method finishes from its last iterate (see `primal_active_set`):
/// finite, one change of the active set per iteration, capped at 3p + 100 iterations.
/// The result satisfies the KKT conditions to ~1e-13 relative to the size of the gradient's terms.
pub fn box_step(
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    lo: &[f64],
    hi: &[f64],
) -> Option<DVector<f64>> {
    box_step_warm(BoxMethod::Auto, j, r, d2, lambda, lo, hi, None)
}

/// The methods of [`box_step`], to test them one by one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoxMethod {
    /// The dual Newton method (when n <= p), then the primal active-set method from its last
    /// iterate if it has not finished in 30 steps.
    Auto,
    /// Only the dual Newton method: `None` when it does not finish in 30 steps.
    Dual,
    /// Only the primal active-set method (from the active set at dp = 0).
    Primal,
}

/// [`box_step`] by one `method`.
#[allow(clippy::too_many_arguments)]
pub fn box_step_by(
    method: BoxMethod,
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    lo: &[f64],
    hi: &[f64],
) -> Option<DVector<f64>> {
    box_step_warm(method, j, r, d2, lambda, lo, hi, None)
}

/// The dual of [`box_step`] at one point z.
struct DualPoint {
    z: Vec<f64>,
    psi: f64,
    grad: Vec<f64>,
    dp: Vec<f64>,
    /// The piece of psi: per parameter -1 at its lower bound, 1 at its upper bound, 0 free.
    piece: Vec<i8>,
    /// |r| + lambda |z| + | |J| |dp| |: the size of the terms of the gradient.
    scale: f64,
}

struct BoxDual<'a> {
    n: usize,
    p: usize,
    /// J column-major.
    jc: &'a [f64],
    /// J row-major (J' column-major), for the products J'z of all p columns at once.
    jt: Vec<f64>,
    r: &'a [f64],
    d2: &'a [f64],
    lambda: f64,
    lo: &'a [f64],
    hi: &'a [f64],
}

impl BoxDual<'_> {
    /// out = J'z (out_c = J_c'z, each summed over the rows in order from -0.0, the bits of
    /// `J_c.iter().zip(z).map(|(a, b)| a * b).sum()`), with `abs`: |J|'z. By rows of J, so that
    /// the p sums advance together in vector registers instead of one latency-bound sum per
    /// column (the dual evaluations and the active-set multipliers of the time-optimal
    /// reference's 640 parameters: most of its box steps' time).
    fn jt_mul(&self, z: &[f64], abs: bool, out: &mut Vec<f64>) {
        out.clear();
        out.resize(self.p, -0.0);
        for (i, &zi) in z.iter().enumerate().take(self.n) {
            let row = &self.jt[i * self.p..(i + 1) * self.p];
            if abs {
                for (o, a) in out.iter_mut().zip(row) {
                    *o += a.abs() * zi;
                }
            } else {
                for (o, a) in out.iter_mut().zip(row) {
                    *o += a * zi;
                }
            }
        }
    }

    fn eval(&self, z: Vec<f64>) -> DualPoint {
        let n = self.n;
        let mut grad: Vec<f64> = (0..n).map(|i| self.lambda * z[i] - self.r[i]).collect();
        let mut absj = vec![0.0; n];
        let mut psi = 0.5 * self.lambda * z.iter().map(|v| v * v).sum::<f64>()
            - (0..n).map(|i| self.r[i] * z[i]).sum::<f64>();
        let mut dp = vec![0.0; self.p];
        let mut piece = vec![0i8; self.p];
        let mut jtz = Vec::new();
        self.jt_mul(&z, false, &mut jtz);
        for c in 0..self.p {
            let col = &self.jc[c * n..(c + 1) * n];
            let t = jtz[c];
            let u = -t / self.d2[c];
            let v = if u <= self.lo[c] {
                piece[c] = -1;
                self.lo[c]
            } else if u >= self.hi[c] {
                piece[c] = 1;
                self.hi[c]
            } else {
                u
            };
            dp[c] = v;
            psi -= t * v + 0.5 * self.d2[c] * v * v;
            if v != 0.0 {
                for i in 0..n {
                    grad[i] -= col[i] * v;
                    absj[i] += (col[i] * v).abs();
                }
            }
        }
        let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let scale = norm(self.r) + self.lambda * norm(&z) + norm(&absj);
        DualPoint {
            z,
            psi,
            grad,
            dp,
            piece,
            scale,
        }
    }

    /// lambda I + sum over the free c (piece 0) of J_c J_c' / d2_c.
    fn hessian(&self, piece: &[i8]) -> DMatrix<f64> {
        let fi: Vec<usize> = (0..self.p).filter(|&c| piece[c] == 0).collect();
        self.hessian_of(&fi)
    }

    /// lambda I + sum over c in `fi` of J_c J_c' / d2_c.
    fn hessian_of(&self, fi: &[usize]) -> DMatrix<f64> {
        let n = self.n;
        // Column-major n x n, the lower triangle accumulated column by column (slices: no
        // index checks in the O(n^2 |fi|) loop).
        let mut k = vec![0.0; n * n];
        for &c in fi {
            let col = &self.jc[c * n..(c + 1) * n];
            let w = 1.0 / self.d2[c];
            for (b, kb) in k.chunks_exact_mut(n).enumerate() {
                let cb = col[b] * w;
                if cb != 0.0 {
                    for (ka, ca) in kb[b..].iter_mut().zip(&col[b..]) {
                        *ka += ca * cb;
                    }
                }
            }
        }
        for b in 0..n {
            k[b * n + b] += self.lambda;
            for a in b + 1..n {
                k[a * n + b] = k[b * n + a];
            }
        }
        DMatrix::from_vec(n, n, k)
    }
}

impl BoxDual<'_> {
    /// The primal active-set method (a feasible-point method, as in Stark and Parker's BVLS) in
    /// the free parameters F, each subproblem by the push-through system (lambda I + J_F D_F^-2
    /// J_F') z = r + J_B dp_B, dp_F = -D_F^-2 J_F' z: from the active set of `state` (-1 at the
    /// lower bound, 1 at the upper, 0 free) at dp = clamp(0), it frees one parameter whose
    /// multiplier has the wrong sign at a time, or fixes the first free one to hit a bound on the
    /// way to the subproblem's solution. The cost decreases strictly at every change of the
    /// active set but in degenerate steps, so cycling can only come from rounding: capped.
    fn primal_active_set(
        &self,
        mut dp: Vec<f64>,
        mut state: Vec<i8>,
        max_iter: usize,
    ) -> Option<Vec<f64>> {
        let (n, p) = (self.n, self.p);
        for c in 0..p {
            dp[c] = dp[c].clamp(self.lo[c], self.hi[c]);
            if state[c] < 0 {
                dp[c] = self.lo[c];
            } else if state[c] > 0 {
                dp[c] = self.hi[c];
            }
        }
        let col = |c: usize| &self.jc[c * n..(c + 1) * n];
        let mut x = vec![0.0; p];
        let (mut jtw, mut jtwa, mut jtz) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..max_iter {
            let fi: Vec<usize> = (0..p).filter(|&c| state[c] == 0).collect();
            let mut rt = DVector::from_column_slice(self.r);
            for c in (0..p).filter(|&c| state[c] != 0 && dp[c] != 0.0) {
                for (i, a) in col(c).iter().enumerate() {
                    rt[i] += a * dp[c];
                }
            }
            self.solve_free(&fi, &rt, &mut x, &mut jtz)?;
            let mut alpha = 1.0;
            let mut hit = None;
            for &c in &fi {
                let (lo, hi) = (self.lo[c], self.hi[c]);
                let a = if x[c] < lo {
                    (lo - dp[c]) / (x[c] - dp[c])
                } else if x[c] > hi {
                    (hi - dp[c]) / (x[c] - dp[c])
                } else {
                    continue;
                };
                if hit.is_none() || a < alpha {
                    alpha = a.clamp(0.0, 1.0);
                    hit = Some(c);
                }
            }
            if let Some(h) = hit {
                // Move to the first bound on the way and fix it.
                for &c in &fi {
                    dp[c] = (dp[c] + alpha * (x[c] - dp[c])).clamp(self.lo[c], self.hi[c]);
                }
                if x[h] < self.lo[h] {
                    (dp[h], state[h]) = (self.lo[h], -1);
                } else {
                    (dp[h], state[h]) = (self.hi[h], 1);
                }
                continue;
            }
            for &c in &fi {
                dp[c] = x[c];
            }
            // The multipliers of the fixed ones: the gradient J_c'(J dp + r) + lambda d2_c dp_c,
            // against the rounding of its terms.
            let mut w = self.r.to_vec();
            let mut wa: Vec<f64> = self.r.iter().map(|v| v.abs()).collect();
            for c in (0..p).filter(|&c| dp[c] != 0.0) {
                for (i, a) in col(c).iter().enumerate() {
                    w[i] += a * dp[c];
                    wa[i] += (a * dp[c]).abs();
                }
            }
            let mut worst = 0.0;
            let mut release = None;
            self.jt_mul(&w, false, &mut jtw);
            self.jt_mul(&wa, true, &mut jtwa);
            for c in (0..p).filter(|&c| state[c] != 0 && self.lo[c] < self.hi[c]) {
                let damp = self.lambda * self.d2[c] * dp[c];
                let g = jtw[c] + damp;
                let size = jtwa[c];
                let v = f64::from(state[c]) * g; // > 0: the cost falls moving inward
                if v > 1e-13 * (size + damp.abs()) {
                    let v = v / self.d2[c].sqrt();
                    if v > worst {
                        worst = v;
                        release = Some(c);
                    }
                }
            }
            match release {
                Some(c) => state[c] = 0,
                None => return Some(dp),
            }
        }
        None
    }

    /// The minimiser x_F of 0.5 |J_F x + rt|^2 + 0.5 lambda |D_F x|^2 into `x`, by the smaller of
    /// the push-through system (lambda I + J_F D_F^-2 J_F') z = rt, x = -D_F^-2 J_F' z and the
    /// normal equations (J_F'J_F + lambda D_F^2) x = -J_F' rt, with one step of refinement.
    fn solve_free(
        &self,
        fi: &[usize],
        rt: &DVector<f64>,
        x: &mut [f64],
        jtz: &mut Vec<f64>,
    ) -> Option<()> {
        let n = self.n;
        let col = |c: usize| &self.jc[c * n..(c + 1) * n];
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        if fi.len() >= n {
            let ch = self.hessian_of(fi).cholesky()?;
            let mut z = ch.solve(rt);
            for _ in 0..2 {
                // The residual of K z = rt is rt + J_F x(z) - lambda z.
                let mut res = rt - &z * self.lambda;
                self.jt_mul(z.as_slice(), false, jtz);
                for &c in fi {
                    let u = -jtz[c] / self.d2[c];
                    for (i, a) in col(c).iter().enumerate() {
                        res[i] += a * u;
                    }
                }
                z += ch.solve(&res);
            }
            self.jt_mul(z.as_slice(), false, jtz);
            for &c in fi {
                x[c] = -jtz[c] / self.d2[c];
            }
        } else {
            let m = fi.len();
            let mut h = DMatrix::<f64>::zeros(m, m);
            for a in 0..m {
                for b in 0..=a {
                    h[(a, b)] = dot(col(fi[a]), col(fi[b]));
                    h[(b, a)] = h[(a, b)];
                }
                h[(a, a)] += self.lambda * self.d2[fi[a]];
            }
            let ch = h.cholesky()?;
            let rhs = DVector::from_fn(m, |a, _| -dot(col(fi[a]), rt.as_slice()));
            let mut y = ch.solve(&rhs);
            for _ in 0..2 {
                let mut e = rt.clone();
                for a in 0..m {
                    for (i, v) in col(fi[a]).iter().enumerate() {
                        e[i] += v * y[a];
                    }
                }
                let res = DVector::from_fn(m, |a, _| {
                    -dot(col(fi[a]), e.as_slice()) - self.lambda * self.d2[fi[a]] * y[a]
                });
                y += ch.solve(&res);
            }
            for a in 0..m {
                x[fi[a]] = y[a];
            }
        }
        Some(())
    }
}

/// [`box_step`] by `method`, with an optional dual start z0 (e.g. the unconstrained
/// (J D^-2 J' + lambda I)^-1 r).
#[allow(clippy::too_many_arguments)]
pub(super) fn box_step_warm(
    method: BoxMethod,
    j: &DMatrix<f64>,
    r: &DVector<f64>,
    d2: &[f64],
    lambda: f64,
    lo: &[f64],
    hi: &[f64],
    z0: Option<&DVector<f64>>,
) -> Option<DVector<f64>> {
    let (n, p) = (j.nrows(), j.ncols());
    if !(lambda > 0.0 && lambda.is_finite())
        || r.len() != n
        || d2.len() != p
        || lo.len() != p
        || hi.len() != p
        || d2.iter().any(|&v| !(v > 0.0 && v.is_finite()))
        || (0..p).any(|c| !(lo[c] <= hi[c]) || lo[c].is_nan() || hi[c].is_nan())
    {
        return None;
    }
    let dual = BoxDual {
        n,
        p,
        jc: j.as_slice(),
        jt: j.transpose().data.into(),
        r: r.as_slice(),
        d2,
        lambda,
        lo,
        hi,
    };
    // The active set now: the parameters at a bound of dp0 = clamp(0) whose gradient pushes
    // outward, held there (dp_c = 0 when p is feasible), the rest free.
    let dp0: Vec<f64> = (0..p).map(|c| 0.0f64.clamp(lo[c], hi[c])).collect();
    let e0 = j * DVector::from_column_slice(&dp0) + r;
    let state0: Vec<i8> = (0..p)
        .map(|c| {
            let g = j.column(c).dot(&e0) + lambda * d2[c] * dp0[c];
            if dp0[c] == lo[c] && (g >= 0.0 || lo[c] == hi[c]) {
                -1
            } else if dp0[c] == hi[c] && g <= 0.0 {
                1
            } else {
                0
            }
        })
        .collect();
    let (mut dp_start, mut state) = ((0..p).map(|c| 0.0f64.clamp(lo[c], hi[c])).collect(), state0);
    if method != BoxMethod::Primal && n <= p {
        match dual.newton(z0, &state, 30) {
            Ok(dp) => return Some(DVector::from_vec(dp)),
            // Continue from the last iterate: dp(z) is feasible, its piece an active set.
            Err(Some(pt)) => (dp_start, state) = (pt.dp, pt.piece),
            Err(None) => {}
        }
    }
    if method == BoxMethod::Dual {
        return None;
    }
    dual.primal_active_set(dp_start, state, 3 * p + 100)
        .map(DVector::from_vec)
}

impl BoxDual<'_> {
    /// Semismooth Newton on the dual (see [`box_step`]) from the better of z0 and the
    /// multipliers of the active set `state`; `None` if it does not finish in `max_iter` steps.
    fn newton(
        &self,
        z0: Option<&DVector<f64>>,
        state: &[i8],
        max_iter: usize,
    ) -> std::result::Result<Vec<f64>, Option<DualPoint>> {
        let n = self.n;
        let mut cur: Option<DualPoint> = None;
        let mut keep_best = |pt: DualPoint| {
            if pt.psi.is_finite() && cur.as_ref().is_none_or(|c| pt.psi < c.psi) {
                cur = Some(pt);
            }
        };
        if let Some(z) = z0 {
            keep_best(self.eval(z.as_slice().to_vec()));
        }
        let mut rt = DVector::from_column_slice(self.r);
        for c in (0..self.p).filter(|&c| state[c] != 0) {
            let v = if state[c] < 0 { self.lo[c] } else { self.hi[c] };
            if v != 0.0 {
                for i in 0..n {
                    rt[i] += self.jc[c * n + i] * v;
                }
            }
        }
        if let Some(ch) = self.hessian(state).cholesky() {
            keep_best(self.eval(ch.solve(&rt).as_slice().to_vec()));
        }
        let Some(mut cur) = cur else {
            return Err(None);
        };
        let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut refinements = 0;
        for _ in 0..max_iter {
            let gnorm = norm(&cur.grad);
            if gnorm <= 1e-15 * cur.scale {
                return Ok(cur.dp);
            }
            let Some(ch) = self.hessian(&cur.piece).cholesky() else {
                return Err(Some(cur));
            };
            let d = -ch.solve(&DVector::from_column_slice(&cur.grad));
            let slope: f64 = d.iter().zip(&cur.grad).map(|(a, b)| a * b).sum();
            if !(slope < 0.0) {
                return Err(Some(cur));
            }
            let mut t = 1.0;
            let next = loop {
                let zt: Vec<f64> = (0..n).map(|i| cur.z[i] + t * d[i]).collect();
                let pt = self.eval(zt);
                if t == 1.0 && pt.piece == cur.piece {
                    // Same piece (same free set, same bounds): the Newton step minimised its
                    // quadratic, which is psi there. Up to rounding: else refine once or twice.
                    let g = norm(&pt.grad);
                    if g <= 1e-13 * pt.scale {
                        return Ok(pt.dp);
                    }
                    if refinements >= 2 {
                        return Err(Some(pt));
                    }
                    refinements += 1;
                    break pt;
                }
                if pt.psi <= cur.psi + 1e-4 * t * slope {
                    break pt;
                }
                // No decrease left to resolve in floating point: accept a stationary point.
                if t < 1e-12 {
                    return if gnorm <= 1e-13 * cur.scale {
                        Ok(cur.dp)
                    } else {
                        Err(Some(cur))
                    };
                }
                t *= 0.5;
            };
            cur = next;
        }
        Err(Some(cur))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::SplitMix;

    /// J'z by rows has the bits of the per-column sums it replaced (in order from -0.0), with
    /// signed zeros, subnormal and huge entries among the data.
    #[test]
    fn products_by_rows_are_the_column_sums_to_the_bit() {
        let mut g = SplitMix(7);
        for (n, p) in [(1, 1), (3, 7), (12, 640), (13, 5)] {
            let mut v = |k: usize| -> f64 {
                match k % 11 {
                    0 => -0.0,
                    1 => 0.0,
                    2 => 1e-310 * (g.next_f64() - 0.5),
                    3 => 1e300 * (g.next_f64() - 0.5),
                    _ => g.next_f64() * 4.0 - 2.0,
                }
            };
            let j = DMatrix::from_fn(n, p, |i, c| v(i * 31 + c * 7));
            let z: Vec<f64> = (0..n).map(|i| v(i * 5 + 3)).collect();
            let (r, d2, lo, hi) = (vec![0.0; n], vec![1.0; p], vec![-1.0; p], vec![1.0; p]);
            let dual = BoxDual {
                n,
                p,
                jc: j.as_slice(),
                jt: j.transpose().as_slice().to_vec(),
                r: &r,
                d2: &d2,
                lambda: 1.0,
                lo: &lo,
                hi: &hi,
            };
            let (mut plain, mut abs) = (vec![], vec![]);
            dual.jt_mul(&z, false, &mut plain);
            dual.jt_mul(&z, true, &mut abs);
            for c in 0..p {
                let col = &j.as_slice()[c * n..(c + 1) * n];
                let want: f64 = col.iter().zip(&z).map(|(a, b)| a * b).sum();
                let want_abs: f64 = col.iter().zip(&z).map(|(a, b)| a.abs() * b).sum();
                assert_eq!(plain[c].to_bits(), want.to_bits(), "n {n} p {p} column {c}");
                assert_eq!(
                    abs[c].to_bits(),
                    want_abs.to_bits(),
                    "n {n} p {p} column {c}"
                );
            }
        }
    }
}
