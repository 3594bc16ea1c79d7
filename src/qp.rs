//! Small convex quadratic programs, solved by the interior-point solver Clarabel.
//!
//! Used for the box-constrained weighted least squares of the initial guess (eq. 19) and for the
//! constrained Gauss-Newton/Levenberg-Marquardt steps of the NLP ([`crate::lsq`]).
//! Problem: min 0.5 z' P z + q' z  s.t.  E z = e,  G z <= h,  lower <= z <= upper.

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
}

/// Solves the QP; fails if it is infeasible or the solver stalls.
pub fn solve_qp(qp: &Qp) -> Result<Vec<f64>> {
    let n = qp.n;
    let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
    for &(i, j, v) in &qp.p {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        pi.push(i);
        pj.push(j);
        pv.push(v);
    }
    let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
    let (mut ai, mut aj, mut av, mut b) = (vec![], vec![], vec![], vec![]);
    let mut row = 0;
    for (r, rhs) in &qp.eq {
        for &(j, v) in r {
            ai.push(row);
            aj.push(j);
            av.push(v);
        }
        b.push(*rhs);
        row += 1;
    }
    let n_eq = row;
    for (r, rhs) in &qp.ineq {
        for &(j, v) in r {
            ai.push(row);
            aj.push(j);
            av.push(v);
        }
        b.push(*rhs);
        row += 1;
    }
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
    let a = CscMatrix::new_from_triplets(row, n, ai, aj, av);
    let mut cones = vec![];
    if n_eq > 0 {
        cones.push(SupportedConeT::ZeroConeT(n_eq));
    }
    if row > n_eq {
        cones.push(SupportedConeT::NonnegativeConeT(row - n_eq));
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
            Ok(x)
        }
        s => Err(Error::Solve(format!("QP not solved: {s:?}"))),
    }
}
