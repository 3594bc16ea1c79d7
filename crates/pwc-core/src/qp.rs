//! Small convex quadratic programs, solved by the interior-point solver Clarabel, and dense
//! strictly convex ones with a box and a few rows by an exact active-set method ([`dense_qp`]).
//!
//! Used for the box-constrained weighted least squares of the initial guess (eq. 19) and for the
//! constrained Gauss-Newton/Levenberg-Marquardt steps of the NLP ([`crate::lsq`]).
//! Problem: min 0.5 z' P z + q' z  s.t.  E z = e,  G z <= h,  lower <= z <= upper, and
//! second-order cones ||(a_k' z + c_k)_{k >= 1}||_2 <= a_0' z + c_0 (the epigraph steps of the
//! robust ensemble objectives, [`crate::ensemble`]).

mod active_set;

pub use active_set::{dense_qp, Factor};

use crate::error::{Error, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// A sparse row a' z (pairs of index and coefficient).
pub type Row = Vec<(usize, f64)>;

/// QP data. `p` holds entries of the upper triangle (i <= j) of P; repeated entries add.
#[derive(Debug, Clone, Default)]
pub struct Qp {
    pub n: usize,
    pub p: Vec<(usize, usize, f64)>,
    pub q: Vec<f64>,
    pub eq: Vec<(Row, f64)>,
    pub ineq: Vec<(Row, f64)>,
    /// Box; infinite entries are no bound.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Second-order cones: each a list of affine rows (a_k, c_k) meaning s_k = a_k' z + c_k,
    /// with s_0 >= ||(s_1, ..., s_K)||_2.
    pub socs: Vec<Vec<(Row, f64)>>,
}

/// Solves the QP; fails if it is infeasible or the solver stalls.
pub fn solve_qp(qp: &Qp) -> Result<Vec<f64>> {
    solve_qp_duals(qp).map(|(x, _)| x)
}

/// [`solve_qp`] with the dual variables of the second-order cones (one vector per cone, in the
/// order of [`Qp::socs`]): P z + q = sum_k a_k y_k over each cone's rows, y in the (self-dual)
/// cone.
pub fn solve_qp_duals(qp: &Qp) -> Result<(Vec<f64>, Vec<Vec<f64>>)> {
    let n = qp.n;
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    for &(i, j, v) in &qp.p {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        pi.push(i);
        pj.push(j);
        pv.push(v);
    }
    let p = csc_from_triplets(n, n, &pi, &pj, &pv);
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    let mut row = 0;
    // Equalities first (the zero cone), then inequalities (the nonnegative cone).
    for (r, rhs) in qp.eq.iter().chain(&qp.ineq) {
        for &(j, v) in r {
            ai.push(row);
            aj.push(j);
            av.push(v);
        }
        b.push(*rhs);
        row += 1;
    }
    let n_eq = qp.eq.len();
    for j in 0..n {
        if qp.upper.get(j).is_some_and(|u| u.is_finite()) {
            ai.push(row);
            aj.push(j);
            av.push(1.0);
            b.push(qp.upper[j]);
            row += 1;
        }
        if qp.lower.get(j).is_some_and(|l| l.is_finite()) {
            ai.push(row);
            aj.push(j);
            av.push(-1.0);
            b.push(-qp.lower[j]);
            row += 1;
        }
    }
    let n_lin = row;
    // Clarabel's rows are s = b - A z: a cone row s_k = a_k' z + c_k is A = -a_k, b = c_k.
    for cone in &qp.socs {
        for (r, c) in cone {
            for &(j, v) in r {
                ai.push(row);
                aj.push(j);
                av.push(-v);
            }
            b.push(*c);
            row += 1;
        }
    }
    let a = csc_from_triplets(row, n, &ai, &aj, &av);
    let mut cones = vec![];
    if n_eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(n_eq));
    }
    if n_lin > n_eq {
        cones.push(SupportedConeT::NonnegativeConeT(n_lin - n_eq));
    }
    for cone in &qp.socs {
        cones.push(SupportedConeT::SecondOrderConeT(cone.len()));
    }
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(200)
        .tol_gap_abs(1e-11)
        .tol_gap_rel(1e-11)
        .tol_feas(1e-11)
        .build()
        .map_err(|e| Error::Solve(format!("QP settings: {e:?}")))?;
    let mut solver = DefaultSolver::new(&p, &qp.q, &a, &b, &cones, settings)
        .map_err(|e| Error::Solve(format!("QP setup: {e:?}")))?;
    solver.solve();
    match solver.solution.status {
        SolverStatus::Solved
        | SolverStatus::AlmostSolved
        | SolverStatus::MaxIterations
        | SolverStatus::InsufficientProgress
            if solver.solution.x.iter().all(|v| v.is_finite()) =>
        {
            let mut x = solver.solution.x.clone();
            for j in 0..n {
                if let Some(&l) = qp.lower.get(j) {
                    x[j] = x[j].max(l);
                }
                if let Some(&u) = qp.upper.get(j) {
                    x[j] = x[j].min(u);
                }
            }
            let mut at = n_lin;
            let duals = qp
                .socs
                .iter()
                .map(|c| {
                    let d = solver.solution.z[at..at + c.len()].to_vec();
                    at += c.len();
                    d
                })
                .collect();
            Ok((x, duals))
        }
        s => Err(Error::Solve(format!("QP not solved: {s:?}"))),
    }
}

/// Clarabel's `CscMatrix::new_from_triplets(m, n, i, j, v)`, the same matrix to the bit (entries
/// by column, then row, repeated ones added in the order given), by a counting sort of the
/// columns instead of its general sort of all entries by (column, row), which was ~2% of the
/// ODIN solves (our rows come in order within each column: one pass each).
fn csc_from_triplets(m: usize, n: usize, i: &[usize], j: &[usize], v: &[f64]) -> CscMatrix<f64> {
    let mut start = vec![0usize; n + 1];
    for &c in j {
        start[c + 1] += 1;
    }
    for c in 0..n {
        start[c + 1] += start[c];
    }
    let mut order = vec![0usize; v.len()];
    let mut next = start.clone();
    for (t, &c) in j.iter().enumerate() {
        order[next[c]] = t;
        next[c] += 1;
    }
    let (mut colptr, mut rowval, mut nzval) = (vec![0; n + 1], vec![], vec![]);
    for c in 0..n {
        let col = &mut order[start[c]..start[c + 1]];
        // Stable: repeated entries keep their order.
        col.sort_by_key(|&t| i[t]);
        for &t in col.iter() {
            match nzval.last_mut() {
                Some(last) if rowval.len() > colptr[c] && rowval.last() == Some(&i[t]) => {
                    *last += v[t];
                }
                _ => {
                    rowval.push(i[t]);
                    nzval.push(v[t]);
                }
            }
        }
        colptr[c + 1] = rowval.len();
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// min 0.5 x' H x + g' x  s.t.  lo <= x <= hi, for a dense symmetric positive definite H:
/// [`dense_qp`] without rows, from the origin clamped to the box. Returns None if H is not
/// positive definite on a free set or the iteration limit is reached.
pub fn box_qp(
    h: &nalgebra::DMatrix<f64>,
    g: &nalgebra::DVector<f64>,
    lo: &[f64],
    hi: &[f64],
    factor: Factor,
) -> Option<Vec<f64>> {
    let x0: Vec<f64> = (0..g.len()).map(|i| 0.0f64.clamp(lo[i], hi[i])).collect();
    dense_qp(h, g, lo, hi, &[], &x0, factor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::SplitMix;

    #[test]
    fn triplets_give_clarabels_matrix_to_the_bit() {
        let mut rng = SplitMix(11);
        for (m, n, len) in [(1, 1, 0), (1, 1, 3), (7, 5, 40), (30, 20, 300), (5, 60, 90)] {
            let mut draw = |k: usize| ((rng.next_f64() * k as f64) as usize).min(k - 1);
            let (mut i, mut j, mut v) = (vec![], vec![], vec![]);
            for _ in 0..len {
                i.push(draw(m));
                j.push(draw(n));
                // Values whose sums round differently in another order.
                v.push((draw(1000) as f64 - 500.0) * 1e-3 + 1e16 * (draw(3) as f64 - 1.0));
            }
            let ours = csc_from_triplets(m, n, &i, &j, &v);
            let theirs = CscMatrix::new_from_triplets(m, n, i.clone(), j.clone(), v.clone());
            assert_eq!((ours.m, ours.n), (theirs.m, theirs.n));
            assert_eq!(ours.colptr, theirs.colptr, "{m} x {n}, {len}");
            assert_eq!(ours.rowval, theirs.rowval, "{m} x {n}, {len}");
            let bits = |x: &[f64]| x.iter().map(|y| y.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&ours.nzval), bits(&theirs.nzval), "{m} x {n}, {len}");
        }
    }
}
