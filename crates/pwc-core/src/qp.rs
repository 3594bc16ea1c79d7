//! Small convex quadratic programs, solved by the interior-point solver Clarabel.
//!
//! Used for the box-constrained weighted least squares of the initial guess (eq. 19) and for the
//! constrained Gauss-Newton/Levenberg-Marquardt steps of the NLP ([`crate::lsq`]).
//! Problem: min 0.5 z' P z + q' z  s.t.  E z = e,  G z <= h,  lower <= z <= upper, and
//! second-order cones ||(a_k' z + c_k)_{k >= 1}||_2 <= a_0' z + c_0 (the epigraph steps of the
//! robust ensemble objectives, [`crate::ensemble`]).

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
    let p = CscMatrix::new_from_triplets(n, n, pi, pj, pv);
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
    let a = CscMatrix::new_from_triplets(row, n, ai, aj, av);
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

/// min 0.5 x' H x + g' x  s.t.  lo <= x <= hi, for a dense symmetric positive definite H, by the
/// primal active-set method (Nocedal and Wright, Alg. 16.3) on bound constraints: each iteration
/// solves the free variables' Newton system by Cholesky, steps to the first blocking bound or
/// frees the bound with the most wrong-signed multiplier. Exact and finite; much faster than an
/// interior-point solve for the tens-to-hundreds of variables of the PWC NLP's steps.
/// Returns None if H is not positive definite on a free set or the iteration limit is reached.
pub fn box_qp(
    h: &nalgebra::DMatrix<f64>,
    g: &nalgebra::DVector<f64>,
    lo: &[f64],
    hi: &[f64],
) -> Option<Vec<f64>> {
    let n = g.len();
    // 0 free, -1 at lower, +1 at upper.
    let mut w = vec![0i8; n];
    let mut x: Vec<f64> = (0..n).map(|i| 0.0f64.clamp(lo[i], hi[i])).collect();
    for i in 0..n {
        if x[i] <= lo[i] {
            w[i] = -1;
        } else if x[i] >= hi[i] {
            w[i] = 1;
        }
    }
    let scale = (0..n)
        .map(|i| h[(i, i)].abs())
        .fold(0.0, f64::max)
        .max(1e-300);
    let gscale = g.amax().max(1e-300);
    for _ in 0..(10 * n + 50) {
        let free: Vec<usize> = (0..n).filter(|&i| w[i] == 0).collect();
        // Newton point of the free variables with the others fixed.
        let mut target = vec![0.0; free.len()];
        if !free.is_empty() {
            let hff =
                nalgebra::DMatrix::from_fn(free.len(), free.len(), |a, b| h[(free[a], free[b])]);
            let rhs = nalgebra::DVector::from_fn(free.len(), |a, _| {
                let i = free[a];
                -(g[i]
                    + (0..n)
                        .filter(|&j| w[j] != 0)
                        .map(|j| h[(i, j)] * x[j])
                        .sum::<f64>())
            });
            let sol = hff.cholesky()?.solve(&rhs);
            target.copy_from_slice(sol.as_slice());
        }
        // Step towards it, stopping at the first bound.
        let mut alpha = 1.0;
        let mut block: Option<(usize, i8)> = None;
        for (a, &i) in free.iter().enumerate() {
            let d = target[a] - x[i];
            if d < 0.0 && x[i] + d < lo[i] {
                let s = (lo[i] - x[i]) / d;
                if s < alpha {
                    alpha = s;
                    block = Some((i, -1));
                }
            } else if d > 0.0 && x[i] + d > hi[i] {
                let s = (hi[i] - x[i]) / d;
                if s < alpha {
                    alpha = s;
                    block = Some((i, 1));
                }
            }
        }
        for (a, &i) in free.iter().enumerate() {
            x[i] += alpha * (target[a] - x[i]);
        }
        if let Some((i, side)) = block {
            x[i] = if side < 0 { lo[i] } else { hi[i] };
            w[i] = side;
            continue;
        }
        // At the subspace minimum: check the multipliers of the bounds held.
        let mut worst: Option<(usize, f64)> = None;
        for i in 0..n {
            if w[i] == 0 {
                continue;
            }
            let grad = g[i] + (0..n).map(|j| h[(i, j)] * x[j]).sum::<f64>();
            // At a lower bound the gradient must be >= 0, at an upper bound <= 0.
            let wrong = if w[i] < 0 { -grad } else { grad };
            if wrong > 1e-13 * (gscale + scale * x[i].abs()) && worst.is_none_or(|(_, v)| wrong > v)
            {
                worst = Some((i, wrong));
            }
        }
        match worst {
            Some((i, _)) => w[i] = 0,
            None => return Some(x),
        }
    }
    None
}
