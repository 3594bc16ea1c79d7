//! PWC synthesis (Section III): recovery of a PWC reference, brute force on a linear system,
//! monotonicity in sigma, bounds that hold, bad input.
use nalgebra::{DMatrix, DVector};
use pwc::bound::theorem1;
use pwc::integrate::{simulate, Method};
use pwc::lognorm::Norm;
use pwc::models::{Linear, Pendulum};
use pwc::optimize::{solve, sweep, PwcProblem, SolveSettings};
use pwc::qp::{solve_qp, Qp};
use pwc::signal::{Pwc, Signal};
use pwc_core as pwc;

fn quiet(_: pwc::optimize::Progress) {}

/// A 6-state chain with one input: enough states that a 2-switching PWC control is identifiable.
fn chain() -> Linear {
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(6, 6, &[
        -0.2, 1.0, 0.0, 0.0, 0.0, 0.0,
        -1.0, -0.1, 0.0, 0.0, 0.0, 0.0,
        0.5, 0.0, -0.3, 2.0, 0.0, 0.0,
        0.0, 0.0, -2.0, -0.3, 0.0, 0.0,
        0.0, 0.3, 0.0, 0.0, -0.5, 0.0,
        0.0, 0.0, 0.0, 1.0, 0.0, -1.0,
    ]);
    let b = DMatrix::from_row_slice(6, 1, &[0.0, 1.0, 0.0, 1.0, 0.5, 0.0]);
    Linear::new(a, b).unwrap()
}

#[test]
fn a_pwc_reference_is_recovered() {
    let sys = chain();
    let truth = Pwc::new(vec![1.3, 2.9], vec![vec![0.8], vec![-0.6], vec![0.3]], 4.0).unwrap();
    let reference = truth.to_signal(&["u1".to_string()]);
    let problem = PwcProblem::new(&sys, vec![0.1, 0.0, -0.2, 0.0, 0.0, 0.3], 4.0, reference, 2);
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.01 },
        ..Default::default()
    };
    let sol = solve(&sys, &problem, &settings, &quiet).unwrap();
    assert!(
        sol.final_error_norm < 1e-8,
        "error {:e} from {}",
        sol.final_error_norm,
        sol.best_start
    );
    for (a, b) in sol.pwc.switching_times.iter().zip(&truth.switching_times) {
        assert!((a - b).abs() < 1e-6, "times {:?}", sol.pwc.switching_times);
    }
    for (a, b) in sol.pwc.values.iter().zip(&truth.values) {
        assert!((a[0] - b[0]).abs() < 1e-6, "values {:?}", sol.pwc.values);
    }
    // Recovered from a start that is not the truth: the zero start alone.
    let far = SolveSettings {
        random_starts: 0,
        only_starts: vec!["zero".into()],
        ..settings
    };
    let sol = solve(&sys, &problem, &far, &quiet).unwrap();
    let zero = sol.starts.iter().find(|s| s.label == "zero").unwrap();
    assert!(
        zero.initial_error_norm > 0.1 && zero.final_error_norm < 1e-8,
        "{zero:?}"
    );
}

/// e^{A d} and int_0^d e^{A s} B ds, by one augmented matrix exponential.
fn exp_pair(a: &DMatrix<f64>, b: &DMatrix<f64>, d: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut aug = DMatrix::zeros(n + m, n + m);
    aug.view_mut((0, 0), (n, n)).copy_from(a);
    aug.view_mut((0, n), (n, m)).copy_from(b);
    let e = (aug * d).exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// Brute force for sigma = 1 on a linear system: for each t1 on a fine grid, x(T) = Phi x0 + M(t1) v
/// is linear in the values v, so the best v in the box is a QP; keep the best t1.
fn brute_force_sigma1(
    sys: &Linear,
    x0: &[f64],
    t_end: f64,
    target: &[f64],
    lo: f64,
    hi: f64,
) -> (f64, f64) {
    let n = sys.a.nrows();
    let mut best = (f64::INFINITY, 0.0);
    let steps = 3000;
    for k in 1..steps {
        let t1 = t_end * k as f64 / steps as f64;
        let (e0, g0) = exp_pair(&sys.a, &sys.b, t1);
        let (e1, g1) = exp_pair(&sys.a, &sys.b, t_end - t1);
        let mut m = DMatrix::zeros(n, 2);
        m.set_column(0, &(&e1 * &g0).column(0));
        m.set_column(1, &g1.column(0));
        let free = &e1 * &e0 * DVector::from_column_slice(x0) - DVector::from_column_slice(target);
        let mtm = m.transpose() * &m;
        let q = m.transpose() * &free;
        let qp = Qp {
            n: 2,
            p: vec![
                (0, 0, mtm[(0, 0)]),
                (0, 1, mtm[(0, 1)]),
                (1, 1, mtm[(1, 1)]),
            ],
            q: q.as_slice().to_vec(),
            lower: vec![lo; 2],
            upper: vec![hi; 2],
            ..Default::default()
        };
        let v = solve_qp(&qp).unwrap();
        let r = &m * DVector::from_row_slice(&v) + free;
        if r.norm() < best.0 {
            best = (r.norm(), t1);
        }
    }
    best
}

#[test]
fn sigma1_optimum_matches_brute_force_on_a_linear_system() {
    // A chain of four integrators with one input: one switching cannot reach a generic target.
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -0.5]);
    let sys = Linear::new(a, DMatrix::from_row_slice(4, 1, &[0.0, 0.0, 0.0, 1.0])).unwrap();
    let n = 300;
    let t_end = 3.0;
    let knots: Vec<f64> = (0..=n).map(|k| t_end * k as f64 / n as f64).collect();
    let values: Vec<Vec<f64>> = (0..n)
        .map(|k| vec![if (k / 40) % 2 == 0 { 1.0 } else { -0.6 }])
        .collect();
    let reference = Signal::new(vec!["u1".into()], knots, values).unwrap();
    let x0 = vec![0.0, 0.5, 0.0, 0.0];
    let mut problem = PwcProblem::new(&sys, x0.clone(), t_end, reference.clone(), 1);
    problem.lower = vec![-0.8];
    problem.upper = vec![0.9];
    let method = Method::Rk4 { step_s: 0.002 };
    let settings = SolveSettings {
        method,
        random_starts: 4,
        ..Default::default()
    };
    let sol = solve(&sys, &problem, &settings, &quiet).unwrap();
    let target = simulate(&sys, &x0, &reference, t_end, method)
        .unwrap()
        .final_state()
        .to_vec();
    let (bf, bf_t1) = brute_force_sigma1(&sys, &x0, t_end, &target, -0.8, 0.9);
    assert!(
        bf > 1e-3,
        "the test needs an unreachable target, brute force reached {bf}"
    );
    let v = &sol.pwc.values;
    assert!(
        (v[0][0] - v[1][0]).abs() > 0.1,
        "degenerate test: both values equal {v:?}"
    );
    assert!(
        sol.final_error_norm <= bf * (1.0 + 1e-4) + 1e-9,
        "solve {} vs brute force {bf} at t1 = {bf_t1}",
        sol.final_error_norm
    );
    assert!(
        sol.final_error_norm >= bf * (1.0 - 1e-3),
        "solve {} beat brute force {bf}: the brute force is wrong",
        sol.final_error_norm
    );
    assert!(
        (sol.pwc.switching_times[0] - bf_t1).abs() < 2.0 * t_end / 3000.0,
        "t1 {:?} vs {bf_t1}",
        sol.pwc.switching_times
    );
}

#[test]
fn more_switchings_never_increase_the_best_error() {
    let sys = Pendulum::default();
    let t_end = 4.0;
    let n = 200;
    let knots: Vec<f64> = (0..=n).map(|k| t_end * k as f64 / n as f64).collect();
    let values: Vec<Vec<f64>> = (0..n)
        .map(|k| vec![2.0 * (3.0 * knots[k]).sin().signum() * (knots[k] / t_end)])
        .collect();
    let reference = Signal::new(vec!["u".into()], knots, values).unwrap();
    let problem = PwcProblem::new(&sys, vec![0.3, 0.0], t_end, reference, 1);
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.01 },
        ..Default::default()
    };
    let res = sweep(&sys, &problem, &[0, 1, 2, 3, 4], &settings, &quiet);
    let errs: Vec<f64> = res
        .iter()
        .map(|(_, r)| r.as_ref().unwrap().final_error_norm)
        .collect();
    for w in errs.windows(2) {
        assert!(w[1] <= w[0] * (1.0 + 1e-9) + 1e-12, "errors {errs:?}");
    }
    // And the bounds hold for every count.
    for (s, r) in &res {
        let sol = r.as_ref().unwrap();
        assert!(
            sol.bounds.bound_theorem1.is_finite()
                && sol.bounds.bound_theorem1 >= sol.final_error_norm,
            "sigma {s}: {} < {}",
            sol.bounds.bound_theorem1,
            sol.final_error_norm
        );
        assert!(sol.bounds.bound_eq16.is_finite() && sol.bounds.bound_eq16 > 0.0);
    }
}

#[test]
fn theorem1_bound_holds_at_every_time_for_any_control() {
    // Property: for random PWC controls (not only optimised ones) the bound dominates the error.
    let sys = Pendulum::default();
    let t_end = 3.0;
    let reference = Pwc::new(
        vec![0.4, 0.9, 1.7, 2.2],
        vec![vec![2.0], vec![-2.0], vec![1.0], vec![-0.5], vec![2.0]],
        t_end,
    )
    .unwrap()
    .to_signal(&["u".into()]);
    let m = Method::Rk4 { step_s: 0.005 };
    let xr = simulate(&sys, &[0.5, -0.2], &reference, t_end, m).unwrap();
    let mut seed = 7u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for norm in [
        Norm::Two,
        Norm::One,
        Norm::Inf,
        Norm::Weighted2(vec![1.0, 0.3]),
    ] {
        for _ in 0..5 {
            let t1 = 0.2 + 2.5 * rnd();
            let pwc = Pwc::new(
                vec![t1],
                vec![vec![4.0 * rnd() - 2.0], vec![4.0 * rnd() - 2.0]],
                t_end,
            )
            .unwrap();
            let up = pwc.to_signal(&["u".into()]);
            // Start the PWC trajectory off the reference too (rho > 0).
            let xp = simulate(&sys, &[0.45, -0.1], &up, t_end, m).unwrap();
            let th = theorem1(&sys, &norm, &xr, &reference, &xp, &up, t_end, 300).unwrap();
            for (k, (b, a)) in th.bound.iter().zip(&th.actual).enumerate() {
                assert!(
                    b.is_finite() && *b >= *a * (1.0 - 1e-9),
                    "{norm:?} t = {}: bound {b} < actual {a}",
                    th.t[k]
                );
            }
        }
    }
}

#[test]
fn bad_problems_get_clear_errors() {
    let sys = Linear::double_integrator();
    let reference = Pwc::new(vec![1.0], vec![vec![1.0], vec![-1.0]], 2.0)
        .unwrap()
        .to_signal(&["u1".into()]);
    let base = PwcProblem::new(&sys, vec![0.0, 0.0], 2.0, reference, 1);
    let check = |p: PwcProblem, expect: &str| {
        let e = solve(&sys, &p, &SolveSettings::default(), &quiet).unwrap_err();
        assert!(e.is_bad_input() && e.to_string().contains(expect), "{e}");
    };
    check(
        PwcProblem {
            sigma: 5,
            min_dwell_s: 0.5,
            ..base.clone()
        },
        "problem.switchings",
    );
    check(
        PwcProblem {
            horizon_s: 3.0,
            ..base.clone()
        },
        "before the horizon",
    );
    check(
        PwcProblem {
            horizon_s: 0.0,
            ..base.clone()
        },
        "problem.horizon",
    );
    check(
        PwcProblem {
            horizon_s: -1.0,
            ..base.clone()
        },
        "problem.horizon",
    );
    check(
        PwcProblem {
            weights: vec![1.0],
            ..base.clone()
        },
        "objective.weights",
    );
    check(
        PwcProblem {
            weights: vec![1.0, -1.0],
            ..base.clone()
        },
        "objective.weights",
    );
    check(
        PwcProblem {
            x0: vec![0.0],
            ..base.clone()
        },
        "problem.x0",
    );
    check(
        PwcProblem {
            x0: vec![f64::NAN, 0.0],
            ..base.clone()
        },
        "problem.x0",
    );
    check(
        PwcProblem {
            lower: vec![1.0],
            upper: vec![0.0],
            ..base.clone()
        },
        "control.lower",
    );
}

#[test]
fn an_explicit_target_replaces_the_reference_final_state() {
    // Double integrator from rest: reach (1, 0) in 3 s with one switching (bang-bang in the box).
    let sys = Linear::double_integrator();
    let reference = Pwc::new(vec![], vec![vec![0.0]], 3.0)
        .unwrap()
        .to_signal(&["u1".into()]);
    let mut problem = PwcProblem::new(&sys, vec![0.0, 0.0], 3.0, reference, 1);
    problem.target = Some(vec![1.0, 0.0]);
    let sol = solve(
        &sys,
        &problem,
        &SolveSettings {
            method: Method::Rk4 { step_s: 0.01 },
            ..Default::default()
        },
        &quiet,
    )
    .unwrap();
    assert!(
        (sol.final_state[0] - 1.0).abs() < 1e-8 && sol.final_state[1].abs() < 1e-8,
        "{:?}",
        sol.final_state
    );
    // final_error still compares with the reference's final state (the origin here).
    assert!((sol.final_error_norm - 1.0).abs() < 1e-8);
    let bad = PwcProblem {
        target: Some(vec![1.0]),
        ..problem
    };
    assert!(solve(&sys, &bad, &SolveSettings::default(), &quiet)
        .unwrap_err()
        .to_string()
        .contains("objective.target"));
}

#[test]
fn a_given_control_is_evaluated_unchanged_or_rejected() {
    let sys = Linear::double_integrator();
    let reference = Pwc::new(vec![1.0], vec![vec![1.0], vec![-1.0]], 6.0)
        .unwrap()
        .to_signal(&["u1".into()]);
    let mut problem = PwcProblem::new(&sys, vec![0.0, 0.0], 6.0, reference, 1);
    problem.min_dwell_s = 0.5;
    let st = SolveSettings {
        method: Method::Rk4 { step_s: 0.01 },
        ..Default::default()
    };
    let given = Pwc::new(vec![2.5], vec![vec![0.3], vec![-0.2]], 6.0).unwrap();
    let sol = pwc::optimize::evaluate(&sys, &problem, &given, &st).unwrap();
    assert_eq!(sol.pwc, given);
    // x(6) for u = 0.3 on [0, 2.5], -0.2 on [2.5, 6]: v = 0.75 - 0.7, x = 0.9375 + 0.75 * 3.5 - 0.1 * 3.5^2.
    assert!(
        (sol.final_state[1] - 0.05).abs() < 1e-12
            && (sol.final_state[0] - (0.9375 + 2.625 - 1.225)).abs() < 1e-9,
        "{:?}",
        sol.final_state
    );
    // A piece shorter than the dwell, a value outside the box, the wrong horizon: errors, not silent changes.
    for (bad, expect) in [
        (
            Pwc::new(vec![0.2], vec![vec![0.3], vec![-0.2]], 6.0).unwrap(),
            "min_dwell",
        ),
        (
            Pwc::new(vec![2.5], vec![vec![3.0], vec![-0.2]], 6.0).unwrap(),
            "outside the box",
        ),
        (
            Pwc::new(vec![2.5], vec![vec![0.3], vec![-0.2]], 5.0).unwrap(),
            "horizon",
        ),
    ] {
        let e = pwc::optimize::evaluate(&sys, &problem, &bad, &st).unwrap_err();
        assert!(e.is_bad_input() && e.to_string().contains(expect), "{e}");
    }
    // As a warm start, a control that does not fit is reported as a failed start.
    let warm = SolveSettings {
        warm_start: Some(Pwc::new(vec![0.2], vec![vec![0.3], vec![-0.2]], 6.0).unwrap()),
        ..st
    };
    let sol = solve(&sys, &problem, &warm, &quiet).unwrap();
    let w = sol.starts.iter().find(|s| s.label == "warm-start").unwrap();
    assert!(
        w.error.as_deref().unwrap_or("").contains("min_dwell"),
        "{w:?}"
    );
}

#[test]
fn a_sweep_gives_every_count_at_least_its_own_solve() {
    // The sweep reuses each count's result as the nested solve of the count below (one pass
    // downward): the same starts as separate solves, so no count may end worse than its own solve.
    let sys = Pendulum::default();
    let t_end = 4.0;
    let n = 80;
    let knots: Vec<f64> = (0..=n).map(|k| t_end * k as f64 / n as f64).collect();
    let values: Vec<Vec<f64>> = (0..n)
        .map(|k| vec![1.8 * (2.3 * knots[k]).sin() + 0.4 * (7.0 * knots[k]).cos()])
        .collect();
    let reference = Signal::new(vec!["u".into()], knots, values).unwrap();
    let problem = PwcProblem::new(&sys, vec![0.3, 0.0], t_end, reference, 1);
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.02 },
        ..Default::default()
    };
    let counts = [1, 2, 3, 4, 5, 6];
    let res = sweep(&sys, &problem, &counts, &settings, &quiet);
    for (s, r) in res {
        let swept = r.unwrap().objective_norm;
        let p = PwcProblem {
            sigma: s,
            ..problem.clone()
        };
        let own = solve(&sys, &p, &settings, &quiet).unwrap().objective_norm;
        eprintln!("sigma {s}: sweep {swept:e}, own solve {own:e}");
        // A reached target (both errors at rounding, e.g. 3e-12 against 5e-14 at sigma 2) is
        // no worse: the screening check (optimize/race.rs) may drop a different start at rounding
        // level in the sweep's lists than in the count's own.
        assert!(
            swept <= own * (1.0 + 1e-9) + 1e-15 || swept <= 1e-10,
            "sigma {s}: sweep {swept} > solve {own}"
        );
    }
}

#[test]
fn a_sweep_gives_the_same_result_on_one_thread_and_on_three() {
    // The sweep overlaps its counts' screenings, refined tries and bounds (optimize/sweep.rs):
    // the scheduling must not change any count's result, a gap in the counts included (that count
    // solves its nested sigma + 1 itself, alongside the counts above).
    let sys = Pendulum::default();
    let t_end = 3.0;
    let n = 60;
    let knots: Vec<f64> = (0..=n).map(|k| t_end * k as f64 / n as f64).collect();
    let values: Vec<Vec<f64>> = (0..n)
        .map(|k| vec![1.5 * (2.9 * knots[k]).sin() - 0.5 * (6.1 * knots[k]).cos()])
        .collect();
    let reference = Signal::new(vec!["u".into()], knots, values).unwrap();
    let problem = PwcProblem::new(&sys, vec![0.2, 0.1], t_end, reference, 1);
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.02 },
        ..Default::default()
    };
    let counts = [1, 2, 3, 5, 6];
    let on = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| sweep(&sys, &problem, &counts, &settings, &quiet))
    };
    let (one, three) = (on(1), on(3));
    assert_eq!(one.len(), counts.len());
    for ((s, a), (t, b)) in one.iter().zip(&three) {
        let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
        assert_eq!(s, t);
        assert_eq!(a.pwc.switching_times, b.pwc.switching_times, "sigma {s}");
        assert_eq!(a.pwc.values, b.pwc.values, "sigma {s}");
        assert_eq!(a.best_start, b.best_start, "sigma {s}");
        let labels = |x: &pwc::optimize::Solution| -> Vec<String> {
            x.starts.iter().map(|o| o.label.clone()).collect()
        };
        assert_eq!(labels(a), labels(b), "sigma {s}");
        assert_eq!(
            a.bounds.bound_theorem1, b.bounds.bound_theorem1,
            "sigma {s}"
        );
    }
}
