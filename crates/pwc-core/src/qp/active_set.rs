//! Dense strictly convex QPs with a box and a few sparse inequality rows,
//!   min 0.5 x' H x + g' x  s.t.  lo <= x <= hi,  a_k' x <= b_k,
//! by the primal active-set method (Nocedal and Wright, Alg. 16.3). [`super::box_qp`] (the box
//! alone) is the hybrid NLP step's QP ([`crate::lsq`]); with `lsq::StepQp::Updated` the rows
//! (the switching times' order with the dwell) are solved here too, exactly, where by default
//! the interior-point QP (Clarabel) takes them. The free block's Cholesky factor is either
//! rebuilt at every change of the working set or updated ([`Factor`]).
//!
//! Measured on the ODIN NLP with 10 switchings (98 parameters; callgrind, one thread): the
//! step QPs were 77% of the solve's 23.8e9 instructions, Clarabel 57% (its LDL factorizations
//! of the lifted KKT system 24%), this method with a new factorization per change 18%. Both
//! together by this method with factor updates: 1.45 -> 0.71 s. The steps differ from the
//! default's in the last digits, which sends the multi-start NLP to other local minima (on the
//! ODIN sweep 1..12 most counts end better, two worse: docs/method.md), so it is opt-in. On the
//! float (8 switchings) the interior-point QP is ~5e6 instructions a call (39% of the NLP's)
//! against ~5e4 for this method on the box alone.
//!
//! Each iteration solves the equality-constrained QP of the working set (bounds held fix their
//! variables; active rows by the Schur complement S = A_F H_FF^-1 A_F' of the free block), steps
//! to the first blocking bound or row, or, at the subspace minimum, drops the bound or row with
//! the most wrong-signed multiplier. Exact and finite.

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// A sparse row a' x (pairs of index and coefficient).
type SparseRow = [(usize, f64)];

/// Where a variable stands in the working set.
#[derive(Clone, Copy, PartialEq)]
enum Held {
    Free,
    Lower,
    Upper,
}

/// The QP of the module doc from the feasible start `x0` (inside the box and the rows; the
/// bounds it lies on start in the working set), the free block's factor kept as `how` says.
/// Returns None if H is not positive definite on a free block, the start is infeasible or the
/// iteration limit is reached.
pub fn dense_qp(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
    rows: &[(&SparseRow, f64)],
    x0: &[f64],
    how: Factor,
) -> Option<Vec<f64>> {
    let n = g.len();
    let mut x = x0.to_vec();
    let mut held: Vec<Held> = (0..n)
        .map(|i| {
            if x[i] <= lo[i] {
                Held::Lower
            } else if x[i] >= hi[i] {
                Held::Upper
            } else {
                Held::Free
            }
        })
        .collect();
    let dot = |r: &SparseRow, v: &[f64]| r.iter().map(|&(j, a)| a * v[j]).sum::<f64>();
    let slack_tol = |k: usize| 1e-12 * (1.0 + rows[k].1.abs());
    if rows
        .iter()
        .enumerate()
        .any(|(k, (r, b))| dot(r, &x) > b + slack_tol(k))
    {
        return None;
    }
    let mut active = vec![false; rows.len()];
    let scale = (0..n)
        .map(|i| h[(i, i)].abs())
        .fold(0.0, f64::max)
        .max(1e-300);
    let gscale = g.amax().max(1e-300);
    let free = (0..n).filter(|&i| held[i] == Held::Free).collect();
    let mut factor = FreeFactor::new(h, free, how)?;
    for _ in 0..(10 * (n + rows.len()) + 50) {
        let w: Vec<usize> = (0..rows.len()).filter(|&k| active[k]).collect();
        let (target, lambda) = subspace_minimum(h, g, &x, &held, &factor, rows, &w)?;
        let free = &factor.free;
        // Step towards the subspace minimum, stopping at the first blocking bound or row.
        let mut d = vec![0.0; n];
        for (a, &i) in free.iter().enumerate() {
            d[i] = target[a] - x[i];
        }
        let mut alpha = 1.0;
        let mut block: Option<Block> = None;
        for &i in free {
            if d[i] < 0.0 && x[i] + d[i] < lo[i] {
                let s = (lo[i] - x[i]) / d[i];
                if s < alpha {
                    (alpha, block) = (s, Some(Block::Bound(i, Held::Lower)));
                }
            } else if d[i] > 0.0 && x[i] + d[i] > hi[i] {
                let s = (hi[i] - x[i]) / d[i];
                if s < alpha {
                    (alpha, block) = (s, Some(Block::Bound(i, Held::Upper)));
                }
            }
        }
        for (k, (r, b)) in rows.iter().enumerate() {
            let ad = dot(r, &d);
            if !active[k] && ad > 0.0 {
                let s = ((b - dot(r, &x)) / ad).max(0.0);
                if s < alpha {
                    (alpha, block) = (s, Some(Block::Row(k)));
                }
            }
        }
        for &i in free {
            x[i] += alpha * d[i];
        }
        match block {
            Some(Block::Bound(i, side)) => {
                x[i] = if side == Held::Lower { lo[i] } else { hi[i] };
                held[i] = side;
                factor.remove(h, i)?;
                continue;
            }
            Some(Block::Row(k)) => {
                active[k] = true;
                continue;
            }
            None => {}
        }
        // At the subspace minimum: the multipliers of the rows and bounds held.
        let mut worst: Option<(Drop, f64)> = None;
        let mut consider = |what: Drop, wrong: f64, size: f64| {
            if wrong > 1e-13 * (gscale + scale * size) && worst.is_none_or(|(_, v)| wrong > v) {
                worst = Some((what, wrong));
            }
        };
        for i in 0..n {
            if held[i] == Held::Free {
                continue;
            }
            let mut lag = g[i] + (0..n).map(|j| h[(i, j)] * x[j]).sum::<f64>();
            for (a, &k) in w.iter().enumerate() {
                lag += rows[k]
                    .0
                    .iter()
                    .filter(|e| e.0 == i)
                    .map(|e| lambda[a] * e.1)
                    .sum::<f64>();
            }
            // At a lower bound the Lagrangian's gradient must be >= 0, at an upper one <= 0.
            let wrong = if held[i] == Held::Lower { -lag } else { lag };
            consider(Drop::Bound(i), wrong, x[i].abs());
        }
        for (a, &k) in w.iter().enumerate() {
            consider(Drop::Row(k), -lambda[a], x_scale(&x));
        }
        match worst {
            Some((Drop::Bound(i), _)) => {
                held[i] = Held::Free;
                factor.insert(h, i)?;
            }
            Some((Drop::Row(k), _)) => active[k] = false,
            None => return Some(x),
        }
    }
    None
}

/// How [`dense_qp`] keeps the Cholesky factor of the free block H_FF through the working set's
/// changes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Factor {
    /// A new factorization at every change, to the bit (nalgebra's `cholesky` of the new free
    /// block), computed from the column where the free set changed on ([`factor_from`]; the
    /// columns before it are the old factor's): O(n^3) at worst, about half of it on average.
    /// ODIN's 10 switchings (98 parameters), one thread: these factorizations 8% -> 4.5% of
    /// the solve; the sweep 1..12 1.07x faster (median of 6 alternating pairs, CPU too).
    Refactored,
    /// Updated (O(n^2) per change): a variable fixed at a bound removes its row and column, a
    /// freed one inserts them (nalgebra's `Cholesky::remove_column`, `insert_column`). The same
    /// minimiser, other rounding.
    Updated,
}

/// The Cholesky factor of H_FF over the free variables `free` (ascending), as [`Factor`] says.
/// An update that loses positive definiteness falls back on a new factorization; None if that
/// fails too.
struct FreeFactor {
    free: Vec<usize>,
    chol: Option<Cholesky<f64, Dyn>>,
    how: Factor,
}

impl FreeFactor {
    fn new(h: &DMatrix<f64>, free: Vec<usize>, how: Factor) -> Option<FreeFactor> {
        let mut f = FreeFactor {
            free,
            chol: None,
            how,
        };
        f.refactor(h)?;
        Some(f)
    }

    fn refactor(&mut self, h: &DMatrix<f64>) -> Option<()> {
        self.chol = if self.free.is_empty() {
            None
        } else {
            Some(factor_from(h, &self.free, 0, None)?)
        };
        Some(())
    }

    /// Whether the factor's diagonal is positive and finite (else it is rebuilt).
    fn sound(&self) -> bool {
        self.chol.as_ref().is_none_or(|c| {
            let l = c.l_dirty();
            (0..l.nrows()).all(|a| l[(a, a)].is_finite() && l[(a, a)] > 0.0)
        })
    }

    fn remove(&mut self, h: &DMatrix<f64>, i: usize) -> Option<()> {
        let a = self.free.binary_search(&i).ok()?;
        self.free.remove(a);
        self.chol = match (self.chol.take(), self.how) {
            (Some(c), Factor::Updated) if c.l_dirty().nrows() > 1 => Some(c.remove_column(a)),
            // The columns before a stay (row a left out): the rest as a new factorization.
            (Some(c), Factor::Refactored) if !self.free.is_empty() => {
                let kept = Kept::Removed(c.unpack_dirty(), a);
                Some(factor_from(h, &self.free, a, Some(kept))?)
            }
            _ => None,
        };
        if self.chol.is_none() || !self.sound() {
            self.refactor(h)?;
        }
        Some(())
    }

    fn insert(&mut self, h: &DMatrix<f64>, i: usize) -> Option<()> {
        let a = self.free.binary_search(&i).err()?;
        self.free.insert(a, i);
        let free = &self.free;
        self.chol = match (self.chol.take(), self.how) {
            (Some(c), Factor::Updated) => {
                let col = DVector::from_fn(free.len(), |b, _| h[(free[b], i)]);
                // insert_column needs a positive pivot: h_ii > |l_i|^2 (else it takes a NaN root).
                Some(c.insert_column(a, col))
            }
            // The columns before a stay (with the new row a): the rest as a new factorization.
            (Some(c), Factor::Refactored) => {
                let kept = Kept::Inserted(c.unpack_dirty(), a);
                Some(factor_from(h, free, a, Some(kept))?)
            }
            _ => None,
        };
        if self.chol.is_none() || !self.sound() {
            self.refactor(h)?;
        }
        Some(())
    }
}

/// The columns of the old free block's factor that the new one keeps ([`factor_from`]): the
/// old factor and the position at which the free set lost or gained a variable.
enum Kept {
    Removed(DMatrix<f64>, usize),
    Inserted(DMatrix<f64>, usize),
}

/// The Cholesky factor of the free block H_FF (`free` sorted) as nalgebra's `cholesky` computes
/// it, but from column `from` on, the columns before it taken from `kept`. nalgebra works by
/// columns, left-looking: column j gets the updates -L_jk L_ik of the columns k < j in
/// increasing k (its `axpy`, y = a x + y: the sums below add in that order, and IEEE addition
/// is commutative), then its square root (None where that is not positive) and the
/// division of the entries below it. Entry (i, j) therefore depends only on H and on the rows i
/// and j of the columns before j, so the columns before the position where one variable left
/// or joined the free set are those of the old factor (without that row, or with the new row
/// computed by the same updates), and repeating nalgebra's operations, in its order, for the
/// other columns gives its factor to the bit (the tests below check this) at the cost of those
/// columns alone: on average about half a factorization per change of the working set.
fn factor_from(
    h: &DMatrix<f64>,
    free: &[usize],
    from: usize,
    kept: Option<Kept>,
) -> Option<Cholesky<f64, Dyn>> {
    let f = free.len();
    let mut m = DMatrix::zeros(f, f);
    let from = if kept.is_some() { from.min(f) } else { 0 };
    match &kept {
        Some(Kept::Removed(old, a)) => {
            for j in 0..from {
                for i in j..f {
                    m[(i, j)] = old[(if i < *a { i } else { i + 1 }, j)];
                }
            }
        }
        Some(Kept::Inserted(old, a)) => {
            for j in 0..from {
                for i in j..f {
                    if i != *a {
                        m[(i, j)] = old[(if i < *a { i } else { i - 1 }, j)];
                    }
                }
            }
            // The new row a of the kept columns, by the updates nalgebra gives it.
            for j in 0..from {
                let mut v = h[(free[*a], free[j])];
                for k in 0..j {
                    v += -m[(j, k)] * m[(*a, k)];
                }
                m[(*a, j)] = v / m[(j, j)];
            }
        }
        None => {}
    }
    for j in from..f {
        for i in j..f {
            m[(i, j)] = h[(free[i], free[j])];
        }
    }
    // Column-major: column j is data[j f .. (j + 1) f]; rows j.. of columns k < j update it.
    let data = m.as_mut_slice();
    for j in from..f {
        let (before, rest) = data.split_at_mut(j * f);
        let col_j = &mut rest[j..f];
        for k in 0..j {
            let col_k = &before[k * f + j..(k + 1) * f];
            let factor = -col_k[0];
            for (y, &x) in col_j.iter_mut().zip(col_k) {
                *y += factor * x;
            }
        }
        let diag = col_j[0];
        // nalgebra's test: a zero diagonal, or one without a real square root (negative, NaN).
        if diag.is_nan() || diag <= 0.0 {
            return None;
        }
        let denom = diag.sqrt();
        col_j[0] = denom;
        for y in &mut col_j[1..] {
            *y /= denom;
        }
    }
    Some(Cholesky::pack_dirty(m))
}

/// What blocks a step.
#[derive(Clone, Copy)]
enum Block {
    Bound(usize, Held),
    Row(usize),
}

/// What leaves the working set.
#[derive(Clone, Copy)]
enum Drop {
    Bound(usize),
    Row(usize),
}

fn x_scale(x: &[f64]) -> f64 {
    x.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

/// The minimum over the free variables of the QP with the held bounds fixed at x and the active
/// rows `w` as equalities through x, and the rows' multipliers: with y the Newton point of the
/// free block (H_FF y = -(g_F + H_FB x_B)) and Y = H_FF^-1 A_F', the minimum is y - Y lambda
/// where S lambda = A_F (y - x_F), S = A_F Y.
fn subspace_minimum(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    x: &[f64],
    held: &[Held],
    factor: &FreeFactor,
    rows: &[(&SparseRow, f64)],
    w: &[usize],
) -> Option<(Vec<f64>, Vec<f64>)> {
    let (n, free) = (x.len(), &factor.free);
    let nf = free.len();
    let Some(ch) = &factor.chol else {
        return Some((vec![], vec![0.0; w.len()]));
    };
    let rhs = DVector::from_fn(nf, |a, _| {
        let i = free[a];
        -(g[i]
            + (0..n)
                .filter(|&j| held[j] != Held::Free)
                .map(|j| h[(i, j)] * x[j])
                .sum::<f64>())
    });
    let y = ch.solve(&rhs);
    if w.is_empty() {
        return Some((y.as_slice().to_vec(), vec![]));
    }
    let mut pos = vec![usize::MAX; n];
    for (a, &i) in free.iter().enumerate() {
        pos[i] = a;
    }
    let mut at = DMatrix::zeros(nf, w.len());
    for (c, &k) in w.iter().enumerate() {
        for &(j, v) in rows[k].0 {
            if pos[j] != usize::MAX {
                at[(pos[j], c)] += v;
            }
        }
    }
    let yy = ch.solve(&at);
    let s = at.transpose() * &yy;
    let gap = DVector::from_fn(nf, |a, _| y[a] - x[free[a]]);
    let lambda = s.cholesky()?.solve(&(at.transpose() * gap));
    let target = &y - &yy * &lambda;
    Some((target.as_slice().to_vec(), lambda.as_slice().to_vec()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::SplitMix;

    /// The lower triangle of `c`'s factor, as bits.
    fn bits(c: &Cholesky<f64, Dyn>) -> Vec<u64> {
        let l = c.l_dirty();
        let n = l.nrows();
        (0..n)
            .flat_map(|j| (j..n).map(move |i| (i, j)))
            .map(|(i, j)| l[(i, j)].to_bits())
            .collect()
    }

    /// The factor of the free block by nalgebra, from scratch.
    fn fresh(h: &DMatrix<f64>, free: &[usize]) -> Option<Cholesky<f64, Dyn>> {
        DMatrix::from_fn(free.len(), free.len(), |a, b| h[(free[a], free[b])]).cholesky()
    }

    /// A symmetric matrix B B' + shift I of random entries (indefinite for a negative shift).
    fn random_symmetric(n: usize, shift: f64, rng: &mut SplitMix) -> DMatrix<f64> {
        let b = DMatrix::from_fn(n, n, |_, _| rng.next_f64() * 2.0 - 1.0);
        &b * b.transpose() + DMatrix::identity(n, n) * shift
    }

    #[test]
    fn the_kept_factor_is_nalgebras_new_factorization_to_the_bit() {
        let mut rng = SplitMix(7);
        for (n, shift) in [
            (1, 0.5),
            (2, 0.1),
            (12, 1e-3),
            (40, 1e-2),
            (30, -2.0),
            (25, -0.2),
        ] {
            let h = random_symmetric(n, shift, &mut rng);
            let mut ff = FreeFactor {
                free: (0..n).filter(|_| rng.next_f64() < 0.6).collect(),
                chol: None,
                how: Factor::Refactored,
            };
            let (mut agree, mut failed) = (0, 0);
            for _ in 0..200 {
                let i = ((rng.next_f64() * n as f64) as usize).min(n - 1);
                let outcome = if ff.free.binary_search(&i).is_ok() {
                    ff.remove(&h, i)
                } else {
                    ff.insert(&h, i)
                };
                let expected = fresh(&h, &ff.free);
                match (outcome, &ff.chol, &expected) {
                    (Some(()), Some(c), Some(e)) => {
                        assert_eq!(bits(c), bits(e), "n = {n}, free {:?}", ff.free);
                        agree += 1;
                    }
                    (Some(()), None, _) => assert!(ff.free.is_empty()),
                    (None, _, None) => {
                        // Not positive definite there, as nalgebra finds: start again.
                        failed += 1;
                        ff.free.clear();
                        ff.chol = None;
                    }
                    (o, c, e) => panic!(
                        "n = {n}: outcome {o:?}, factor {}, nalgebra's {}",
                        c.is_some(),
                        e.is_some()
                    ),
                }
            }
            assert!(agree > 20, "n = {n}: {agree} factors compared");
            if shift < 0.0 && n > 2 {
                assert!(failed > 0, "n = {n}: never indefinite");
            }
        }
    }

    #[test]
    fn a_new_factorization_is_nalgebras_to_the_bit() {
        let mut rng = SplitMix(3);
        for n in [1, 3, 17, 64] {
            let h = random_symmetric(n, 1e-6, &mut rng);
            let free: Vec<usize> = (0..n).collect();
            let ours = factor_from(&h, &free, 0, None).unwrap();
            assert_eq!(bits(&ours), bits(&fresh(&h, &free).unwrap()), "n = {n}");
        }
        let mut h = DMatrix::identity(3, 3);
        h[(1, 1)] = 0.0;
        assert!(factor_from(&h, &[0, 1, 2], 0, None).is_none());
        h[(1, 1)] = f64::NAN;
        assert!(factor_from(&h, &[0, 1, 2], 0, None).is_none());
    }
}
