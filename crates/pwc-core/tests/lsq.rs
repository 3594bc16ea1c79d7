//! The constrained Levenberg-Marquardt solver on problems with known minima.
use nalgebra::{DMatrix, DVector};
use pwc::lsq::{
    box_step, box_step_by, box_step_qp, solve_lsq, Bounds, BoxMethod, LinearConstraint, LmRun,
    LsqSettings,
};
use pwc_core as pwc;

fn rosenbrock(p: &[f64]) -> pwc::Result<(DVector<f64>, DMatrix<f64>)> {
    let r = DVector::from_vec(vec![10.0 * (p[1] - p[0] * p[0]), 1.0 - p[0]]);
    let j = DMatrix::from_row_slice(2, 2, &[-20.0 * p[0], 10.0, -1.0, 0.0]);
    Ok((r, j))
}

#[test]
fn rosenbrock_unconstrained_minimum() {
    let b = Bounds {
        lower: vec![-5.0; 2],
        upper: vec![5.0; 2],
        constraints: vec![],
    };
    let out = solve_lsq(rosenbrock, &[-1.2, 1.0], &b, &LsqSettings::default()).unwrap();
    assert!(
        (out.p[0] - 1.0).abs() < 1e-8 && (out.p[1] - 1.0).abs() < 1e-8,
        "{:?}",
        out.p
    );
    assert!(out.cost < 1e-20);
}

#[test]
fn rosenbrock_with_active_bound() {
    // With x <= 0.5 the minimum of (1-x)^2 + 100 (y-x^2)^2 is at x = 0.5, y = 0.25.
    let b = Bounds {
        lower: vec![-5.0; 2],
        upper: vec![0.5, 5.0],
        constraints: vec![],
    };
    let out = solve_lsq(rosenbrock, &[-1.2, 1.0], &b, &LsqSettings::default()).unwrap();
    assert!(
        (out.p[0] - 0.5).abs() < 1e-7 && (out.p[1] - 0.25).abs() < 1e-6,
        "{:?}",
        out.p
    );
}

#[test]
fn linear_constraint_is_respected() {
    // min (x-2)^2 + (y-2)^2 s.t. x + y <= 1: the projection (0.5, 0.5).
    let f = |p: &[f64]| {
        Ok((
            DVector::from_vec(vec![p[0] - 2.0, p[1] - 2.0]),
            DMatrix::identity(2, 2),
        ))
    };
    let b = Bounds {
        lower: vec![-10.0; 2],
        upper: vec![10.0; 2],
        constraints: vec![LinearConstraint {
            coeffs: vec![(0, 1.0), (1, 1.0)],
            rhs: 1.0,
        }],
    };
    let out = solve_lsq(f, &[0.0, 0.0], &b, &LsqSettings::default()).unwrap();
    assert!(
        (out.p[0] - 0.5).abs() < 1e-7 && (out.p[1] - 0.5).abs() < 1e-7,
        "{:?}",
        out.p
    );
}

#[test]
fn more_parameters_than_residuals_reaches_zero() {
    // One residual sum(p) - 3 over 50 parameters in [0, 0.05]: 3 is out of reach, the best is all at 0.05.
    let f = |p: &[f64]| {
        let r = DVector::from_vec(vec![p.iter().sum::<f64>() - 3.0]);
        Ok((r, DMatrix::from_element(1, p.len(), 1.0)))
    };
    let b = Bounds {
        lower: vec![0.0; 50],
        upper: vec![0.05; 50],
        constraints: vec![],
    };
    let out = solve_lsq(f, &vec![0.0; 50], &b, &LsqSettings::default()).unwrap();
    assert!(out.p.iter().all(|&v| (v - 0.05).abs() < 1e-7));
    // And within reach: sum = 3 over [0, 1].
    let b = Bounds {
        lower: vec![0.0; 50],
        upper: vec![1.0; 50],
        constraints: vec![],
    };
    let out = solve_lsq(f, &vec![0.0; 50], &b, &LsqSettings::default()).unwrap();
    assert!(out.residual.norm() < 1e-10);
}

/// SplitMix64: reproducible random problems without a dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Uniform in [a, b).
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

struct BoxProblem {
    j: DMatrix<f64>,
    r: DVector<f64>,
    d2: Vec<f64>,
    lambda: f64,
    lo: Vec<f64>,
    hi: Vec<f64>,
}

/// A step subproblem as the LM sees it: p at its bounds for most parameters (lo = 0 or hi = 0),
/// a residual that pushes many of them against those bounds, a few tight boxes.
fn random_box_problem(rng: &mut Rng, n: usize, p: usize) -> BoxProblem {
    let j = DMatrix::from_fn(n, p, |_, _| rng.uniform(-1.0, 1.0));
    let r = DVector::from_fn(n, |_, _| {
        rng.uniform(-1.0, 1.0) * 10f64.powf(rng.uniform(-3.0, 1.0))
    });
    let d2: Vec<f64> = (0..p)
        .map(|c| j.column(c).norm_squared() * rng.uniform(1.0, 3.0))
        .collect();
    let lambda = 10f64.powf(rng.uniform(-8.0, 0.0)) * d2.iter().cloned().fold(0.0, f64::max);
    let (mut lo, mut hi) = (vec![0.0; p], vec![0.0; p]);
    for c in 0..p {
        let w = rng.uniform(0.0, 2.0) * r.norm() / p as f64 * 5.0;
        match (rng.next() * 4.0) as usize {
            0 => hi[c] = w,  // at the lower bound
            1 => lo[c] = -w, // at the upper bound
            2 => {
                let s = rng.next();
                (lo[c], hi[c]) = (-s * w, (1.0 - s) * w); // inside
            }
            _ => {
                (lo[c], hi[c]) = (-w * 1e-3, w * 1e-3); // tight box
            }
        }
    }
    BoxProblem {
        j,
        r,
        d2,
        lambda,
        lo,
        hi,
    }
}

/// max_c of the KKT violation of the step, relative to the size of the gradient's terms: stationarity in the free
/// parameters, the sign of the gradient at the bounds, feasibility.
fn kkt_violation(b: &BoxProblem, dp: &DVector<f64>) -> f64 {
    let e = &b.j * dp + &b.r;
    let g = b.j.transpose() * e;
    // The size of the terms of the gradient J'(J dp + r) + lambda D^2 dp: its rounding floor.
    let (ja, dpa) = (b.j.abs(), dp.abs());
    let ea = &ja * &dpa + b.r.abs();
    let terms = ja.transpose() * ea;
    let scale = (0..dp.len())
        .map(|c| terms[c] + b.lambda * b.d2[c] * dpa[c])
        .fold(0.0, f64::max)
        .max(1e-300);
    let mut worst: f64 = 0.0;
    for c in 0..dp.len() {
        let gc = g[c] + b.lambda * b.d2[c] * dp[c];
        let v = if dp[c] < b.lo[c] || dp[c] > b.hi[c] {
            f64::INFINITY
        } else if b.lo[c] == b.hi[c] {
            0.0
        } else if dp[c] == b.lo[c] {
            (-gc).max(0.0) // at the lower bound the gradient must point up
        } else if dp[c] == b.hi[c] {
            gc.max(0.0)
        } else {
            gc.abs()
        };
        worst = worst.max(v / scale);
    }
    worst
}

/// The free parameters `fi` of the box step with the others fixed at their values in `dp`: the
/// primal normal equations (J_F'J_F + lambda D_F^2) dp_F = -J_F'(J_B dp_B + r).
fn free_step(b: &BoxProblem, fi: &[usize], dp: &DVector<f64>) -> DVector<f64> {
    let mut rb = b.r.clone();
    for c in (0..dp.len()).filter(|c| !fi.contains(c)) {
        rb += b.j.column(c) * dp[c];
    }
    let jf = b.j.select_columns(fi);
    let mut h = jf.transpose() * &jf;
    for (k, &c) in fi.iter().enumerate() {
        h[(k, k)] += b.lambda * b.d2[c];
    }
    h.cholesky().unwrap().solve(&(-(jf.transpose() * rb)))
}

/// The QP solution with its active set made exact: parameters within 1e-6 |dp|_inf of a bound
/// (and a quarter of their box) are put on it, the others solve the primal p x p system
/// (J_F'J_F + lambda D_F^2) dp_F = -J_F'(J_B dp_B + r); where Clarabel stopped early with a wrong
/// active set, free parameters that leave their box are put on the bound and fixed ones with a
/// wrong-signed gradient freed, until the active set is consistent (or `None`).
fn polish(b: &BoxProblem, qp: &DVector<f64>) -> Option<DVector<f64>> {
    let p = qp.len();
    let mut dp = qp.clone();
    let mut free = vec![false; p];
    for c in 0..p {
        let tol = (1e-6 * qp.amax()).min(0.25 * (b.hi[c] - b.lo[c]));
        if dp[c] <= b.lo[c] + tol {
            dp[c] = b.lo[c];
        } else if dp[c] >= b.hi[c] - tol {
            dp[c] = b.hi[c];
        } else {
            free[c] = true;
        }
    }
    for _ in 0..100 {
        let fi: Vec<usize> = (0..p).filter(|&c| free[c]).collect();
        let x = free_step(b, &fi, &dp);
        let mut changed = false;
        for (k, &c) in fi.iter().enumerate() {
            dp[c] = x[k];
            if x[k] < b.lo[c] || x[k] > b.hi[c] {
                dp[c] = x[k].clamp(b.lo[c], b.hi[c]);
                free[c] = false;
                changed = true;
            }
        }
        if changed {
            continue;
        }
        if kkt_violation(b, &dp) > 1e-12 {
            let g = b.j.transpose() * (&b.j * &dp + &b.r);
            for c in 0..p {
                let gc = g[c] + b.lambda * b.d2[c] * dp[c];
                if !free[c]
                    && b.lo[c] < b.hi[c]
                    && (dp[c] == b.lo[c] && gc < 0.0 || dp[c] == b.hi[c] && gc > 0.0)
                {
                    free[c] = true;
                    changed = true;
                }
            }
        }
        if !changed {
            return Some(dp);
        }
    }
    None
}

#[test]
fn box_step_matches_the_qp_and_satisfies_kkt() {
    let mut rng = Rng(20261213);
    let mut active_total = 0;
    let mut total = 0;
    let (mut worst, mut worst_raw): (f64, f64) = (0.0, 0.0);
    let (mut dual_done, mut dual_failed) = (0, 0);
    for &(n, p) in &[(3, 5), (3, 50), (3, 640), (12, 5), (12, 50), (12, 640)] {
        for trial in 0..8 {
            let b = random_box_problem(&mut rng, n, p);
            let dp = box_step(&b.j, &b.r, &b.d2, b.lambda, &b.lo, &b.hi)
                .unwrap_or_else(|| panic!("n = {n}, p = {p}, trial {trial}: no box step"));
            // Each method alone: the primal active-set method always finishes, the dual Newton
            // method (n <= p only) mostly; where they do, they agree with the combination.
            let primal = box_step_by(BoxMethod::Primal, &b.j, &b.r, &b.d2, b.lambda, &b.lo, &b.hi)
                .unwrap_or_else(|| panic!("n = {n}, p = {p}, trial {trial}: no primal step"));
            let mut others = vec![("primal", primal)];
            match box_step_by(BoxMethod::Dual, &b.j, &b.r, &b.d2, b.lambda, &b.lo, &b.hi) {
                Some(d) => {
                    dual_done += 1;
                    others.push(("dual", d));
                }
                None => dual_failed += 1,
            }
            for (name, other) in &others {
                let diff = (&dp - other).amax() / dp.amax().max(1e-300);
                assert!(
                    diff <= 1e-9,
                    "n = {n}, p = {p}, trial {trial}: {name} differs by {diff:.2e}"
                );
                let kkt = kkt_violation(&b, other);
                assert!(
                    kkt <= 1e-12,
                    "n = {n}, p = {p}, trial {trial}: {name} KKT violation {kkt:.2e}"
                );
            }
            let kkt = kkt_violation(&b, &dp);
            assert!(
                kkt <= 1e-12,
                "n = {n}, p = {p}, trial {trial}: KKT violation {kkt:.2e}"
            );
            let qp = box_step_qp(&b.j, &b.r, &b.d2, b.lambda, &b.lo, &b.hi).unwrap();
            // Clarabel stops at ~1e-8: compare to it loosely, and tightly to its polished
            // solution (its active set, the free parameters from the primal p x p system).
            worst_raw = worst_raw.max((&dp - &qp).amax() / dp.amax().max(1e-300));
            let pol = polish(&b, &qp).expect("the polished QP step");
            let diff = (&dp - &pol).amax() / dp.amax().max(1e-300);
            worst = worst.max(diff);
            assert!(
                diff <= 1e-9,
                "n = {n}, p = {p}, trial {trial}: box step differs from the polished QP by {diff:.2e} (KKT {kkt:.2e}, polished QP KKT {:.2e})",
                kkt_violation(&b, &pol)
            );
            let active = (0..p)
                .filter(|&c| dp[c] == b.lo[c] || dp[c] == b.hi[c])
                .count();
            active_total += active;
            total += p;
            // Objective not above the QP's (it is the exact minimiser).
            let obj = |x: &DVector<f64>| {
                0.5 * (&b.j * x + &b.r).norm_squared()
                    + 0.5 * b.lambda * (0..p).map(|c| b.d2[c] * x[c] * x[c]).sum::<f64>()
            };
            let (fb, fq) = (obj(&dp), obj(&qp));
            assert!(
                fb <= fq + 1e-12 * fq.abs(),
                "objective {fb} above the QP's {fq}"
            );
        }
    }
    eprintln!(
        "box step vs polished QP: worst relative difference {worst:.2e} (vs the raw QP {worst_raw:.2e}); dual Newton alone finished {dual_done}, not {dual_failed}"
    );
    assert!(
        dual_done >= 10,
        "the dual Newton method finished only {dual_done} times"
    );
    // Many bounds active, as in the LM steps of the time-optimal reference.
    assert!(
        active_total * 3 >= total,
        "only {active_total} of {total} at bounds"
    );
}

/// The exact box step by brute force: every assignment of each parameter to its lower bound,
/// its upper bound or free (3^p of them), the free ones from the primal normal equations
/// (J_F'J_F + lambda D_F^2) dp_F = -J_F'(J_B dp_B + r); the best feasible candidate is the
/// minimiser (the objective is strictly convex, so exactly one assignment gives it).
fn brute_force_box_step(b: &BoxProblem) -> DVector<f64> {
    let p = b.d2.len();
    let obj = |x: &DVector<f64>| {
        0.5 * (&b.j * x + &b.r).norm_squared()
            + 0.5 * b.lambda * (0..p).map(|c| b.d2[c] * x[c] * x[c]).sum::<f64>()
    };
    let mut best: Option<(f64, DVector<f64>)> = None;
    for code in 0..3usize.pow(p as u32) {
        let mut dp = DVector::zeros(p);
        let mut fi = vec![];
        let mut k = code;
        for c in 0..p {
            match k % 3 {
                0 => dp[c] = b.lo[c],
                1 => dp[c] = b.hi[c],
                _ => fi.push(c),
            }
            k /= 3;
        }
        if !fi.is_empty() {
            let x = free_step(b, &fi, &dp);
            if fi
                .iter()
                .enumerate()
                .any(|(k, &c)| x[k] < b.lo[c] || x[k] > b.hi[c])
            {
                continue;
            }
            for (k, &c) in fi.iter().enumerate() {
                dp[c] = x[k];
            }
        }
        let f = obj(&dp);
        if best.as_ref().is_none_or(|(bf, _)| f < *bf) {
            best = Some((f, dp));
        }
    }
    best.expect("the all-at-lower-bound assignment is feasible")
        .1
}

#[test]
fn box_step_equals_the_brute_force_minimiser() {
    let mut rng = Rng(20261218);
    let mut active = 0;
    for &(n, p) in &[(1, 3), (2, 4), (3, 6), (6, 6), (8, 5)] {
        for trial in 0..6 {
            let b = random_box_problem(&mut rng, n, p);
            let want = brute_force_box_step(&b);
            let scale = want.amax().max(1e-300);
            for method in [BoxMethod::Auto, BoxMethod::Primal, BoxMethod::Dual] {
                // The dual Newton method alone may give up (None) or, for n > p, not run.
                let Some(dp) = box_step_by(method, &b.j, &b.r, &b.d2, b.lambda, &b.lo, &b.hi)
                else {
                    assert!(method == BoxMethod::Dual, "{method:?} gave no step");
                    continue;
                };
                let diff = (&dp - &want).amax() / scale;
                assert!(
                    diff <= 1e-9,
                    "n = {n}, p = {p}, trial {trial}, {method:?}: {dp} vs brute force {want} ({diff:.2e})"
                );
            }
            active += (0..p)
                .filter(|&c| want[c] == b.lo[c] || want[c] == b.hi[c])
                .count();
        }
    }
    // Not only interior minima: the bounds are what the enumeration checks.
    assert!(
        active >= 40,
        "only {active} bounds active over all problems"
    );
}

#[test]
fn box_step_edge_cases() {
    // Everything fixed (lo = hi = 0): dp = 0.
    let j = DMatrix::from_fn(3, 4, |i, c| (i + 2 * c) as f64 - 2.5);
    let r = DVector::from_vec(vec![1.0, -2.0, 0.5]);
    let d2 = vec![1.0; 4];
    let dp = box_step(&j, &r, &d2, 1e-3, &[0.0; 4], &[0.0; 4]).unwrap();
    assert_eq!(dp.amax(), 0.0);
    // No bound active: the push-through step -D^-2 J' (J D^-2 J' + lambda I)^-1 r.
    let lambda = 0.1;
    let k = &j * j.transpose() + DMatrix::identity(3, 3) * lambda;
    let want = -(j.transpose() * k.cholesky().unwrap().solve(&r));
    let dp = box_step(&j, &r, &d2, lambda, &[-1e3; 4], &[1e3; 4]).unwrap();
    assert!(
        (&dp - &want).amax() <= 1e-13 * want.amax(),
        "{dp} vs {want}"
    );
    // Infinite bounds are allowed; lambda <= 0 is refused.
    let dp = box_step(
        &j,
        &r,
        &d2,
        lambda,
        &[f64::NEG_INFINITY; 4],
        &[f64::INFINITY; 4],
    )
    .unwrap();
    assert!((&dp - &want).amax() <= 1e-13 * want.amax());
    assert!(box_step(&j, &r, &d2, 0.0, &[-1.0; 4], &[1.0; 4]).is_none());
    // r = 0: dp = 0.
    let dp = box_step(&j, &DVector::zeros(3), &d2, lambda, &[-1.0; 4], &[1.0; 4]).unwrap();
    assert_eq!(dp.amax(), 0.0);
}

#[test]
fn box_step_time_against_the_qp() {
    // Not a speed test (those live in benches/): prints the two times on the ODIN-sized step.
    let mut rng = Rng(7);
    let b = random_box_problem(&mut rng, 12, 640);
    let t0 = std::time::Instant::now();
    let dp = box_step(&b.j, &b.r, &b.d2, b.lambda, &b.lo, &b.hi).unwrap();
    let t_box = t0.elapsed();
    let t0 = std::time::Instant::now();
    let qp = box_step_qp(&b.j, &b.r, &b.d2, b.lambda, &b.lo, &b.hi).unwrap();
    let t_qp = t0.elapsed();
    eprintln!("n = 12, p = 640: box step {t_box:?}, Clarabel QP {t_qp:?}");
    assert!(kkt_violation(&b, &dp) <= 1e-12);
    assert!(kkt_violation(&b, &polish(&b, &qp).unwrap()) <= 1e-9);
}

#[test]
fn overdetermined_box_least_squares_is_solved() {
    // r(p) = A p - y with 30 residuals and 4 parameters, two of them pushed against their bounds:
    // the LM steps use the normal equations and the box step's p x p form. The minimum satisfies
    // KKT for the box.
    let mut rng = Rng(99);
    let a = DMatrix::from_fn(30, 4, |_, _| rng.uniform(-1.0, 1.0));
    let want = DVector::from_vec(vec![2.0, -2.0, 0.3, -0.1]);
    let y = &a * &want + DVector::from_fn(30, |_, _| 1e-3 * rng.uniform(-1.0, 1.0));
    let f = |p: &[f64]| Ok((&a * DVector::from_column_slice(p) - &y, a.clone()));
    let b = Bounds {
        lower: vec![-1.0; 4],
        upper: vec![1.0; 4],
        constraints: vec![],
    };
    let out = solve_lsq(f, &[0.0; 4], &b, &LsqSettings::default()).unwrap();
    let g = a.transpose() * (&a * DVector::from_column_slice(&out.p) - &y);
    let gs = (a.transpose() * &y).amax();
    assert!(
        (out.p[0] - 1.0).abs() < 1e-12 && g[0] <= 0.0,
        "{:?} {g}",
        out.p
    );
    assert!(
        (out.p[1] + 1.0).abs() < 1e-12 && g[1] >= 0.0,
        "{:?} {g}",
        out.p
    );
    for c in 2..4 {
        assert!(
            out.p[c].abs() < 1.0 && g[c].abs() <= 1e-9 * gs,
            "{:?} {g}",
            out.p
        );
    }
}

/// Two decaying exponentials fitted to data they cannot match (a cosine added): a large,
/// overdetermined residual (40 residuals, 4 parameters), where the hybrid method takes its
/// structured quasi-Newton model. At the minimum the gradient J'r vanishes; the hybrid solve
/// reaches it in tens of iterations and no worse than long plain Gauss-Newton runs.
#[test]
fn hybrid_structured_model_converges_on_a_large_residual_fit() {
    let ts: Vec<f64> = (0..40).map(|k| 0.1 * k as f64).collect();
    let data: Vec<f64> = ts
        .iter()
        .map(|t| 2.0 * (-0.7 * t).exp() + 0.5 * (-3.0 * t).exp() + 0.3 * (2.5 * t).cos())
        .collect();
    let f = |p: &[f64]| -> pwc::Result<(DVector<f64>, DMatrix<f64>)> {
        let r = DVector::from_fn(ts.len(), |k, _| {
            let t = ts[k];
            p[0] * (-p[1] * t).exp() + p[2] * (-p[3] * t).exp() - data[k]
        });
        let j = DMatrix::from_fn(ts.len(), 4, |k, c| {
            let t = ts[k];
            match c {
                0 => (-p[1] * t).exp(),
                1 => -p[0] * t * (-p[1] * t).exp(),
                2 => (-p[3] * t).exp(),
                _ => -p[2] * t * (-p[3] * t).exp(),
            }
        });
        Ok((r, j))
    };
    let b = Bounds {
        lower: vec![-10.0, 0.0, -10.0, 0.0],
        upper: vec![10.0, 10.0, 10.0, 10.0],
        constraints: vec![],
    };
    let p0 = [1.0, 0.3, 1.0, 2.0];
    let hybrid = LsqSettings {
        hybrid: true,
        max_iter: 200,
        ..Default::default()
    };
    let h = solve_lsq(f, &p0, &b, &hybrid).unwrap();
    let gn = solve_lsq(
        f,
        &p0,
        &b,
        &LsqSettings {
            max_iter: 2000,
            ..Default::default()
        },
    )
    .unwrap();
    let (r, j) = f(&h.p).unwrap();
    let grad = j.transpose() * &r;
    assert!(
        grad.norm() <= 1e-6 * (j.norm() * r.norm()),
        "gradient {grad} at {:?} after {} iterations",
        h.p,
        h.iterations
    );
    assert!(h.iterations <= 60, "{} iterations", h.iterations);
    assert!(
        h.cost <= gn.cost * (1.0 + 1e-9),
        "{} vs {}",
        h.cost,
        gn.cost
    );
}

/// Residuals and Jacobian apart (`Split`): every trial point pays the residuals alone, the
/// Jacobian is evaluated only at the start and at accepted points that another iteration starts
/// from, and the run is the same as with both from one function. Rosenbrock from (-1.2, 1)
/// with little initial damping overshoots: some trial steps are rejected.
#[test]
fn split_residuals_pay_the_jacobian_only_at_accepted_points() {
    use pwc::lsq::Split;
    use std::cell::Cell;
    let b = Bounds {
        lower: vec![-5.0; 2],
        upper: vec![0.5, 5.0],
        constraints: vec![],
    };
    let mut rejected = 0;
    for (hybrid, lambda0) in [(false, 1e-3), (true, 1e-3), (false, 1e-12), (true, 1e-12)] {
        let settings = LsqSettings {
            hybrid,
            lambda0,
            ..Default::default()
        };
        let both = solve_lsq(rosenbrock, &[-1.2, 1.0], &b, &settings).unwrap();
        let (residuals, jacobians) = (Cell::new(0), Cell::new(0));
        let split = Split(
            |p: &[f64]| {
                residuals.set(residuals.get() + 1);
                rosenbrock(p).map(|(r, _)| r)
            },
            |p: &[f64]| {
                jacobians.set(jacobians.get() + 1);
                rosenbrock(p)
            },
        );
        let out = solve_lsq(split, &[-1.2, 1.0], &b, &settings).unwrap();
        assert_eq!(out.p, both.p);
        assert_eq!(out.cost, both.cost);
        assert_eq!(out.iterations, both.iterations);
        assert_eq!(out.evaluations, residuals.get() + jacobians.get());
        // One Jacobian at the start and at most one per trial point (the accepted ones).
        assert!(jacobians.get() <= residuals.get() + 1);
        rejected += residuals.get() + 1 - jacobians.get();
        assert!((out.p[0] - 0.5).abs() < 1e-6, "{:?}", out.p);
    }
    assert!(
        rejected > 0,
        "every trial point paid a Jacobian: the test shows nothing"
    );
}

/// A run paused after every few iterations and resumed (`LmRun`, the racing's rounds) takes
/// exactly the steps of one uninterrupted run: the same point, cost and counts to the bit, for
/// plain and hybrid steps, with a box and a linear row, rejected steps included.
#[test]
fn paused_runs_take_the_uninterrupted_steps() {
    // Extended Rosenbrock in 4 parameters with x1 + x2 <= 1.2 and a box that binds.
    let f = |p: &[f64]| -> pwc::Result<(DVector<f64>, DMatrix<f64>)> {
        let r = DVector::from_vec(vec![
            10.0 * (p[1] - p[0] * p[0]),
            1.0 - p[0],
            10.0 * (p[3] - p[2] * p[2]),
            1.0 - p[2],
            0.5 * (p[0] * p[3] - 0.3),
        ]);
        let mut j = DMatrix::zeros(5, 4);
        j[(0, 0)] = -20.0 * p[0];
        j[(0, 1)] = 10.0;
        j[(1, 0)] = -1.0;
        j[(2, 2)] = -20.0 * p[2];
        j[(2, 3)] = 10.0;
        j[(3, 2)] = -1.0;
        j[(4, 0)] = 0.5 * p[3];
        j[(4, 3)] = 0.5 * p[0];
        Ok((r, j))
    };
    let b = Bounds {
        lower: vec![-2.0, -2.0, -2.0, -2.0],
        upper: vec![2.0, 2.0, 0.8, 2.0],
        constraints: vec![LinearConstraint {
            coeffs: vec![(0, 1.0), (1, 1.0)],
            rhs: 1.2,
        }],
    };
    for hybrid in [false, true] {
        let settings = LsqSettings {
            hybrid,
            max_iter: 60,
            ftol: 1e-14,
            lambda0: 1e-6,
            ..Default::default()
        };
        let whole = solve_lsq(f, &[-1.2, 1.0, -0.5, 0.2], &b, &settings).unwrap();
        for every in [1, 3, 7] {
            let mut g = f;
            let mut run = LmRun::new(&mut g, &[-1.2, 1.0, -0.5, 0.2], &b, &settings).unwrap();
            let mut until = 0;
            while until < settings.max_iter && !run.done() {
                until = (until + every).min(settings.max_iter);
                run.advance(&mut g, &b, until);
                assert!(run.iterations() <= until);
            }
            let paused = run.outcome();
            assert_eq!(paused.p, whole.p, "hybrid {hybrid}, rounds of {every}");
            assert_eq!(paused.cost.to_bits(), whole.cost.to_bits());
            assert_eq!(
                (paused.iterations, paused.evaluations),
                (whole.iterations, whole.evaluations)
            );
        }
        assert!(whole.iterations > 7, "{} iterations", whole.iterations);
    }
}
