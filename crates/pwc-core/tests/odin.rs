//! The ODIN model (paper, Section IV.A, eq. (20), `docs/models.md`) and its time-optimal reference.

use pwc::integrate::{simulate, Method};
use pwc::models::odin::{euler_rates, Odin, OdinParams};
use pwc::models::Linear;
use pwc::reference::{
    odin_paper_reference, odin_paper_settings, time_optimal, TimeOptimalSettings,
    ODIN_PAPER_TARGET, ODIN_PAPER_TIME_S,
};
use pwc::system::{eval, System};
use pwc::Error;
use pwc_core as pwc;

fn norm_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn quiet(_: &str) {}

#[test]
fn euler_rate_matrix_is_the_spec_one() {
    let (phi, theta) = (0.3_f64, -0.4_f64);
    let t = euler_rates(phi, theta);
    let (s, c, tn) = (f64::sin, f64::cos, f64::tan);
    let want = [
        [1.0, s(phi) * tn(theta), c(phi) * tn(theta)],
        [0.0, c(phi), -s(phi)],
        [0.0, s(phi) / c(theta), c(phi) / c(theta)],
    ];
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (t[i][j] - want[i][j]).abs() < 1e-15,
                "T_zyx[{i}][{j}] = {} vs {}",
                t[i][j],
                want[i][j]
            );
        }
    }
}

#[test]
fn odin_at_rest_rises_and_a_yaw_couple_spins_it() {
    let odin = Odin::default();
    assert_eq!(odin.n_states(), 12);
    assert_eq!(odin.n_controls(), 8);
    assert!(odin.is_control_affine());
    let f = eval(&odin, &[0.0; 12], &[0.0; 8], 0.0).unwrap();
    assert!((f[8] + 1.3 / 193.8).abs() < 1e-12, "b3'' = {}", f[8]);
    // All horizontal thrusters at +1 N: yaw moment 4 r = 1.28 N m on Izz = 5.72 kg m^2, nothing else.
    let f = eval(
        &odin,
        &[0.0; 12],
        &[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        0.0,
    )
    .unwrap();
    assert!((f[11] - 1.28 / 5.72).abs() < 1e-12);
    assert!(f[6].abs() < 1e-15 && f[7].abs() < 1e-15 && f[9].abs() < 1e-15 && f[10].abs() < 1e-15);
    // Thrust box from tmax.
    let (lo, hi) = odin.control_bounds();
    assert_eq!(lo, vec![-5.83; 8]);
    assert_eq!(hi, vec![5.83; 8]);
}

#[test]
fn bad_odin_parameters_are_input_errors() {
    for (p, field) in [
        (
            OdinParams {
                tmax: -1.0,
                ..Default::default()
            },
            "model.tmax",
        ),
        (
            OdinParams {
                ixx: 0.0,
                ..Default::default()
            },
            "model.ixx",
        ),
        (
            OdinParams {
                dwq: -0.1,
                ..Default::default()
            },
            "model.dwq",
        ),
        (
            OdinParams {
                r: f64::INFINITY,
                ..Default::default()
            },
            "model.r",
        ),
    ] {
        let err = Odin::new(p).unwrap_err();
        assert!(
            matches!(err, Error::Input { .. }) && err.to_string().contains(field),
            "{err}"
        );
    }
}

/// The paper's manoeuvre. Cost: ~5 s in release (N = 80 intervals, 4 RK4 steps each).
#[test]
fn odin_time_optimal_reference_reaches_the_target() {
    let odin = Odin::default();
    let lines = std::cell::RefCell::new(vec![]);
    let r = odin_paper_reference(&odin, None, &|s| lines.borrow_mut().push(s.to_string())).unwrap();
    let lines = lines.into_inner();
    assert_eq!(
        lines.len(),
        r.iterations,
        "one progress line per bracketing step"
    );
    // Reaches the target, checked by an independent adaptive integration of the returned signal.
    assert!(r.miss <= 1e-4, "miss {}", r.miss);
    let tr = simulate(
        &odin,
        &[0.0; 12],
        &r.signal,
        r.t_min_s,
        Method::Dopri {
            rtol: 1e-10,
            atol: 1e-12,
            max_step_s: 0.05,
        },
    )
    .unwrap();
    let miss = norm_diff(tr.final_state(), &ODIN_PAPER_TARGET);
    assert!(miss <= 1e-4, "final-state error {miss} under DOPRI");
    assert!(norm_diff(&r.final_state, &ODIN_PAPER_TARGET) <= 1e-4);
    // The minimum time. The paper (and the spec's collocation, 17.405 s) say 17.39 s. This local
    // direct method lands on 17.1-17.3 s depending on grid and LM settings: the spec's model
    // admits controls that are faster than 17.39 s (they tilt the vehicle to use the vertical
    // thrusters for horizontal motion), so the bound below the paper's value is looser than 1%.
    let rel = (r.t_min_s - ODIN_PAPER_TIME_S) / ODIN_PAPER_TIME_S;
    assert!(
        rel <= 0.01,
        "T* = {} s is more than 1% above the paper's 17.39 s",
        r.t_min_s
    );
    assert!(
        rel >= -0.03,
        "T* = {} s is more than 3% below the paper's 17.39 s",
        r.t_min_s
    );
    assert!(r.lower_bound_s < r.t_min_s && r.t_min_s - r.lower_bound_s <= 1e-3 * r.t_min_s + 1e-12);
    // A zero-order-hold signal on [0, T*] with the thruster names, inside the box.
    assert_eq!(
        r.signal.names,
        (1..=8).map(|j| format!("T{j}")).collect::<Vec<_>>()
    );
    assert_eq!(r.signal.start(), 0.0);
    assert!((r.signal.end() - r.t_min_s).abs() < 1e-12);
    let (lo, hi) = odin.control_bounds();
    r.signal.check_in_box(&lo, &hi, "reference").unwrap();
    // Bang arcs, singular arcs and many switchings (the paper's Fig. 1).
    let vals: Vec<f64> = r.signal.values.iter().flatten().copied().collect();
    let at_bound =
        vals.iter().filter(|v| v.abs() >= 0.99 * 5.83).count() as f64 / vals.len() as f64;
    let inside = vals.iter().filter(|v| v.abs() <= 0.9 * 5.83).count();
    assert!(
        at_bound >= 0.5,
        "only {:.0}% of the thrust values are at +-tmax",
        100.0 * at_bound
    );
    assert!(
        inside >= 10,
        "only {inside} values strictly inside the box (singular arcs)"
    );
    let switchings = r.signal.switchings(&lo, &hi);
    assert!(
        switchings.len() >= 10,
        "only {} switchings",
        switchings.len()
    );
    eprintln!(
        "ODIN: T* = {:.4} s (bracket {:.4}), miss {:.2e}, DOPRI miss {:.2e}, {} steps, {} LM iterations, {:.2} s, {} switchings, {:.0}% at bounds",
        r.t_min_s,
        r.lower_bound_s,
        r.miss,
        miss,
        r.iterations,
        r.lsq_iterations,
        r.seconds,
        switchings.len(),
        100.0 * at_bound
    );
}

#[test]
fn double_integrator_minimum_time_is_two_seconds() {
    let sys = Linear::double_integrator();
    let s = TimeOptimalSettings {
        intervals: 40,
        substeps: 1,
        ..Default::default()
    };
    let r = time_optimal(&sys, &[1.0, 0.0], &[0.0, 0.0], &s, &quiet).unwrap();
    assert!((r.t_min_s - 2.0).abs() <= 1e-2, "T* = {}", r.t_min_s);
    assert!(r.miss <= 1e-5, "miss {}", r.miss);
    // Bang-bang: -1 first, +1 at the end, one switch near 1 s.
    assert!(r.signal.values[0][0] < -0.99 && r.signal.values.last().unwrap()[0] > 0.99);
    let sw = r.signal.switchings(&[-1.0], &[1.0]);
    assert!(
        !sw.is_empty() && sw.iter().all(|t| (t - 1.0).abs() <= 0.1),
        "switchings {sw:?}"
    );
}

/// The inexact Jacobian (one RK4 step per interval against the residuals' four) changes the
/// path of the least squares, not what a feasible horizon means: the paper's manoeuvre is still
/// reached to `reach_tol` under the residuals' integration, and T* lands with the exact
/// Jacobian's (17.1604 s) among the local optima of the method (measured: 17.1545 s, 1.4x fewer
/// instructions).
#[test]
fn odin_reference_with_an_inexact_jacobian_reaches_the_target() {
    let odin = Odin::default();
    let s = TimeOptimalSettings {
        jacobian_substeps: Some(1),
        ..odin_paper_settings()
    };
    let r = odin_paper_reference(&odin, Some(s.clone()), &quiet).unwrap();
    assert!(r.miss <= s.reach_tol, "miss {}", r.miss);
    assert!(
        r.t_min_s <= 17.1604 && r.t_min_s > 17.0,
        "T* = {} s",
        r.t_min_s
    );
    assert!(
        r.t_min_s - r.lower_bound_s <= s.rel_tol * r.t_min_s,
        "bracket ({}, {}]",
        r.lower_bound_s,
        r.t_min_s
    );
}

#[test]
fn unreachable_and_invalid_targets_are_errors() {
    let sys = Linear::double_integrator();
    let s = TimeOptimalSettings {
        intervals: 20,
        substeps: 1,
        t_guess_s: 1.0,
        t_cap_s: 1.5,
        ..Default::default()
    };
    // Needs 2 s, the cap is 1.5 s.
    let err = time_optimal(&sys, &[1.0, 0.0], &[0.0, 0.0], &s, &quiet).unwrap_err();
    assert!(
        matches!(err, Error::Solve(_)) && err.to_string().contains("cap"),
        "{err}"
    );
    // A state that no control can hold: rest at x1 = 1 is fine, but x2 = 1 at rest... use a
    // target velocity that the box can never reach within the cap.
    let err = time_optimal(&sys, &[0.0, 0.0], &[0.0, 100.0], &s, &quiet).unwrap_err();
    assert!(matches!(err, Error::Solve(_)), "{err}");
    // Bad input.
    let d = TimeOptimalSettings::default();
    for (x0, target, field) in [
        (vec![1.0], vec![0.0, 0.0], "problem.x0"),
        (vec![1.0, 0.0], vec![0.0], "reference.target"),
        (vec![1.0, 0.0], vec![f64::NAN, 0.0], "reference.target[0]"),
        (vec![1.0, 0.0], vec![1.0, 0.0], "reference.target"),
    ] {
        let err = time_optimal(&sys, &x0, &target, &d, &quiet).unwrap_err();
        assert!(
            matches!(err, Error::Input { .. }) && err.to_string().contains(field),
            "{err}"
        );
    }
    for (s, field) in [
        (
            TimeOptimalSettings {
                intervals: 1,
                ..Default::default()
            },
            "reference.intervals",
        ),
        (
            TimeOptimalSettings {
                t_guess_s: 0.0,
                ..Default::default()
            },
            "reference.t_guess_s",
        ),
        (
            TimeOptimalSettings {
                t_cap_s: 5.0,
                ..Default::default()
            },
            "reference.t_cap_s",
        ),
        (
            TimeOptimalSettings {
                jacobian_substeps: Some(0),
                ..Default::default()
            },
            "reference.jacobian_substeps",
        ),
        (
            TimeOptimalSettings {
                weights: Some(vec![1.0]),
                ..Default::default()
            },
            "reference.weights",
        ),
        (
            TimeOptimalSettings {
                weights: Some(vec![1.0, -1.0]),
                ..Default::default()
            },
            "reference.weights[1]",
        ),
    ] {
        let err = time_optimal(&sys, &[1.0, 0.0], &[0.0, 0.0], &s, &quiet).unwrap_err();
        assert!(
            matches!(err, Error::Input { .. }) && err.to_string().contains(field),
            "{err}"
        );
    }
}

#[test]
fn odin_target_beyond_the_horizon_cap_is_a_solve_error() {
    // The paper's manoeuvre needs about 17 s; with a cap of 8 s it is unreachable (coarse grid:
    // 10 intervals, so this test stays cheap).
    let odin = Odin::default();
    let s = TimeOptimalSettings {
        intervals: 10,
        substeps: 2,
        t_guess_s: 5.0,
        t_cap_s: 8.0,
        ..Default::default()
    };
    let err = odin_paper_reference(&odin, Some(s), &quiet).unwrap_err();
    assert!(matches!(err, Error::Solve(_)), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("horizon cap 8 s") && !msg.contains("NaN"),
        "{msg}"
    );
}

/// The NLP's trial points take `final_state` (no derivatives) and its accepted points
/// `final_sensitivities`: both must give the same x(T) and track to the last bit, with RK4 (cut
/// at switchings off the grid) and adaptive steps (chosen on the augmented state: the same
/// path), so that a run is the same whichever is used.
#[test]
fn odin_final_state_is_bit_identical_to_the_sensitivities_state() {
    use pwc::integrate::{final_sensitivities, final_state};
    use pwc::signal::Pwc;
    let odin = Odin::default();
    let pwc = Pwc::new(
        vec![3.37, 9.1],
        vec![
            vec![5.0, -2.0, 4.5, 1.0, -5.8, 3.0, 0.5, -1.0],
            vec![-3.0, 2.5, 0.0, 5.83, 1.0, -4.0, 2.0, 2.0],
            vec![1.0, 1.0, -1.0, -1.0, 3.0, 3.0, -3.0, 0.2],
        ],
        17.16,
    )
    .unwrap();
    let x0 = [
        0.1, -0.2, 0.3, 0.05, -0.1, 0.2, 0.0, 0.1, -0.1, 0.02, 0.0, -0.03,
    ];
    for method in [
        Method::Rk4 { step_s: 0.2 },
        Method::Dopri {
            rtol: 1e-8,
            atol: 1e-10,
            max_step_s: 1.0,
        },
    ] {
        let s = final_sensitivities(&odin, &x0, &pwc, method).unwrap();
        let (x, steps) = final_state(&odin, &x0, &pwc, method).unwrap();
        assert!(s.x_final.norm() > 0.5, "{}", s.x_final);
        assert_eq!(x.as_slice(), s.x_final.as_slice(), "{method:?}");
        assert_eq!(steps, s.steps, "{method:?}");
    }
    // Bad input is the same error on both paths.
    let short = [0.0; 11];
    let a = final_state(&odin, &short, &pwc, Method::Rk4 { step_s: 0.2 }).unwrap_err();
    let b = final_sensitivities(&odin, &short, &pwc, Method::Rk4 { step_s: 0.2 }).unwrap_err();
    assert_eq!(a.to_string(), b.to_string());
}
