//! Dense strictly convex QPs with a box and a few sparse inequality rows,
//!   min 0.5 x' H x + g' x  s.t.  lo <= x <= hi,  a_k' x <= b_k,
//! by the primal active-set method (Nocedal and Wright, Alg. 16.3). [`super::box_qp`] (the box
//! alone) is the hybrid NLP step's QP ([`crate::lsq`]). With the rows (the switching times' order
//! with the dwell) it is exact where the interior-point solve of that step is approximate and
//! ~3x faster on ODIN with 10 switchings (98 variables), but the step it gives differs from the
//! interior-point one in the last digits, which sends the multi-start NLP to other local minima:
//! on the ODIN sweep 1..12 five counts ended 1-7% worse (and 10 switchings alone 5% better), so
//! the NLP does not use it yet. Re-measured on session 6's main (d737bf3, the rows by this method
//! before the interior-point fall-back): the same five counts, 7, 9, 10, 11 and 12 switchings,
//! ended 0.9%, 2.2%, 4.5%, 3.2% and 6.7% worse (0.075702 against 0.075057, 0.026242 / 0.025689,
//! 0.025097 / 0.024024, 0.024118 / 0.023379, 0.016547 / 0.015515), the other seven equal, at
//! 26% less CPU for the sweep (under load); ODIN 10 switchings alone 0.026472 (4.6% better), 2
//! equal; the float's errors (~1e-8 m, solver noise) moved both ways. On the float (8 switchings) the interior-point QP is ~5e6
//! instructions a call (39% of the NLP's) against ~5e4 for this method on the box alone.
//!
//! Each iteration solves the equality-constrained QP of the working set (bounds held fix their
//! variables; active rows by the Schur complement S = A_F H_FF^-1 A_F' of the free block), steps
//! to the first blocking bound or row, or, at the subspace minimum, drops the bound or row with
//! the most wrong-signed multiplier. Exact and finite.

use nalgebra::{DMatrix, DVector};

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
/// bounds it lies on start in the working set). Returns None if H is not positive definite on a
/// free block, the start is infeasible or the iteration limit is reached.
pub fn dense_qp(
    h: &DMatrix<f64>,
    g: &DVector<f64>,
    lo: &[f64],
    hi: &[f64],
    rows: &[(&SparseRow, f64)],
    x0: &[f64],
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
    for _ in 0..(10 * (n + rows.len()) + 50) {
        let free: Vec<usize> = (0..n).filter(|&i| held[i] == Held::Free).collect();
        let w: Vec<usize> = (0..rows.len()).filter(|&k| active[k]).collect();
        let (target, lambda) = subspace_minimum(h, g, &x, &held, &free, rows, &w)?;
        // Step towards the subspace minimum, stopping at the first blocking bound or row.
        let mut d = vec![0.0; n];
        for (a, &i) in free.iter().enumerate() {
            d[i] = target[a] - x[i];
        }
        let mut alpha = 1.0;
        let mut block: Option<Block> = None;
        for &i in &free {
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
        for &i in &free {
            x[i] += alpha * d[i];
        }
        match block {
            Some(Block::Bound(i, side)) => {
                x[i] = if side == Held::Lower { lo[i] } else { hi[i] };
                held[i] = side;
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
            Some((Drop::Bound(i), _)) => held[i] = Held::Free,
            Some((Drop::Row(k), _)) => active[k] = false,
            None => return Some(x),
        }
    }
    None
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
    free: &[usize],
    rows: &[(&SparseRow, f64)],
    w: &[usize],
) -> Option<(Vec<f64>, Vec<f64>)> {
    let (n, nf) = (x.len(), free.len());
    if nf == 0 {
        return Some((vec![], vec![0.0; w.len()]));
    }
    let hff = DMatrix::from_fn(nf, nf, |a, b| h[(free[a], free[b])]);
    let rhs = DVector::from_fn(nf, |a, _| {
        let i = free[a];
        -(g[i]
            + (0..n)
                .filter(|&j| held[j] != Held::Free)
                .map(|j| h[(i, j)] * x[j])
                .sum::<f64>())
    });
    let ch = hff.cholesky()?;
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
