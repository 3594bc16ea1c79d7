//! The validated bound (`bound::validated`): at least the actual final error and within 1e-6 of
//! it (plus rounding) on linear systems (against the closed form of the matrix exponential, and
//! exactly where every float is exact), on the pendulum and ODIN, on randomised linear and
//! nonlinear systems (proptest); a trajectory that is not the integrator's (a perturbed state)
//! is not enclosed; no bound for an adaptive method; not rigorous for a model that is not
//! interval-exact. The reference's rounding enclosed beforehand (`validated_with`) gives the
//! same bound to the bit.
use nalgebra::DMatrix;
use proptest::prelude::*;
use pwc_core::bound::{trajectory_rounding, validated, validated_with};
use pwc_core::integrate::{simulate, Method, Trajectory};
use pwc_core::lognorm::Norm;
use pwc_core::models::odin::Odin;
use pwc_core::models::{Linear, Pendulum};
use pwc_core::signal::Signal;
use pwc_core::system::System;

/// A zero-order-hold signal on [0, t] with equal pieces of the given values (one control).
fn zoh(values: &[f64], m: usize, t: f64, names: &[String]) -> Signal {
    let pieces = values.len() / m;
    let knots: Vec<f64> = (0..=pieces).map(|k| t * k as f64 / pieces as f64).collect();
    let vals: Vec<Vec<f64>> = values.chunks(m).map(|c| c.to_vec()).collect();
    Signal::new(names.to_vec(), knots, vals).unwrap()
}

fn error(a: &[f64], b: &[f64], norm: &Norm) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    norm.vector(&d)
}

/// The largest magnitude of any state along both trajectories (the rounding's scale).
fn scale(trs: &[&Trajectory]) -> f64 {
    trs.iter()
        .flat_map(|t| t.x.iter().flatten())
        .fold(1.0, |m: f64, v| m.max(v.abs()))
}

/// Simulates both controls and returns (actual error, validated bound, state scale), checking
/// that the bound holds, is rigorous and consistent, and is the error to within 1e-6 of it plus
/// `ulps_per_step` times the rounding of a step (the states' scale times 2^-52) per step.
fn check<S: System>(
    sys: &S,
    x0: &[f64],
    (ur, up): (&Signal, &Signal),
    horizon: f64,
    step: f64,
    norm: &Norm,
    ulps_per_step: f64,
) -> Result<(f64, f64), TestCaseError> {
    let method = Method::Rk4 { step_s: step };
    let xr = simulate(sys, x0, ur, horizon, method).unwrap();
    let xp = simulate(sys, x0, up, horizon, method).unwrap();
    let actual = error(xp.final_state(), xr.final_state(), norm);
    let v = validated(sys, norm, method, (&xr, ur), (&xp, up)).unwrap();
    prop_assert!(v.rigorous && v.consistent, "{v:?}");
    // The reference's rounding enclosed beforehand (as a solve does during its NLP and a sweep
    // once for all counts) gives the same bound to the bit.
    let reference = trajectory_rounding(sys, method, &xr, ur).unwrap();
    let w = validated_with(sys, norm, method, (&xr, ur, Some(&reference)), (&xp, up)).unwrap();
    prop_assert_eq!(w.bound.to_bits(), v.bound.to_bits());
    prop_assert_eq!(format!("{:?}", w.enclosure), format!("{:?}", v.enclosure));
    prop_assert!(v.bound >= actual, "{} < {actual}", v.bound);
    let rounding = ulps_per_step * (v.steps as f64) * scale(&[&xr, &xp]) * f64::EPSILON;
    prop_assert!(
        v.bound <= actual * (1.0 + 1e-6) + rounding,
        "{} against {actual} (rounding {rounding:e})",
        v.bound
    );
    Ok((actual, v.bound))
}

#[test]
fn where_every_float_is_exact_the_bound_is_the_error() {
    // x' = u with dyadic steps and values: every RK4 step is exact in floats; the closed form
    // x(2) = 0.5 * 2 = 1 against 1 * 1 - 0.25 * 1 = 0.75.
    let sys = Linear::new(DMatrix::zeros(1, 1), DMatrix::from_element(1, 1, 1.0)).unwrap();
    let names = vec!["u".to_string()];
    let (ur, up) = (
        zoh(&[0.5], 1, 2.0, &names),
        zoh(&[1.0, -0.25], 1, 2.0, &names),
    );
    let (actual, bound) = check(&sys, &[0.0], (&ur, &up), 2.0, 0.125, &Norm::Two, 4.0).unwrap();
    assert_eq!(actual, 0.25);
    assert!(bound <= 0.25 + 1e-14, "{bound}");
}

/// x(T) of x' = A x + B u from x0 under the ZOH control `u`, by the matrix exponential of the
/// augmented matrix [[A, B u], [0, 0]] on each piece.
fn closed_form(a: &DMatrix<f64>, b: &DMatrix<f64>, x0: &[f64], u: &Signal, t_end: f64) -> Vec<f64> {
    let n = a.nrows();
    let mut x = nalgebra::DVector::from_column_slice(x0);
    for (k, w) in u.knots.windows(2).enumerate() {
        let (t0, t1) = (w[0], w[1].min(t_end));
        let bu = b * nalgebra::DVector::from_column_slice(&u.values[k]);
        let mut m = DMatrix::zeros(n + 1, n + 1);
        m.view_mut((0, 0), (n, n)).copy_from(&(a * (t1 - t0)));
        m.view_mut((0, n), (n, 1)).copy_from(&(bu * (t1 - t0)));
        let e = m.exp();
        let mut y = nalgebra::DVector::from_element(n + 1, 1.0);
        y.rows_mut(0, n).copy_from(&x);
        x = (e * y).rows(0, n).into_owned();
    }
    x.iter().copied().collect()
}

#[test]
fn on_a_damped_oscillator_the_bound_is_the_closed_form_error_to_the_rk4_error() {
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -4.0, -0.3]);
    let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
    let sys = Linear::new(a.clone(), b.clone()).unwrap();
    let names = vec!["u".to_string()];
    let horizon = 5.0;
    let (ur, up) = (
        zoh(&[1.0, -0.5, 0.8, 0.2, -1.0], 1, horizon, &names),
        zoh(&[0.7, -0.9, 0.1], 1, horizon, &names),
    );
    let x0 = [0.3, -0.2];
    let (actual, bound) = check(&sys, &x0, (&ur, &up), horizon, 1e-3, &Norm::Two, 8.0).unwrap();
    let exact = error(
        &closed_form(&a, &b, &x0, &up, horizon),
        &closed_form(&a, &b, &x0, &ur, horizon),
        &Norm::Two,
    );
    // RK4 with h = 1e-3 on |lambda| = 2: a relative error ~ (2h)^4 T ~ 1e-10.
    assert!((bound - exact).abs() <= 1e-9 * exact, "{bound} vs {exact}");
    assert!(
        (actual - exact).abs() <= 1e-9 * exact,
        "{actual} vs {exact}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60, .. ProptestConfig::default() })]

    #[test]
    fn on_random_linear_systems_the_bound_is_the_error(
        n in 1usize..4,
        a in proptest::collection::vec(-1.0f64..1.0, 9),
        b in proptest::collection::vec(-1.0f64..1.0, 3),
        r in proptest::collection::vec(-1.0f64..1.0, 1..12),
        p in proptest::collection::vec(-1.0f64..1.0, 1..4),
        horizon in 0.5f64..4.0,
        steps in 20usize..120,
    ) {
        let sys = Linear::new(
            DMatrix::from_row_slice(n, n, &a[..n * n]),
            DMatrix::from_row_slice(n, 1, &b[..n]),
        )
        .unwrap();
        let names = vec!["u1".to_string()];
        let (ur, up) = (zoh(&r, 1, horizon, &names), zoh(&p, 1, horizon, &names));
        for norm in [Norm::Two, Norm::One, Norm::Inf] {
            check(&sys, &vec![0.1; n], (&ur, &up), horizon, horizon / steps as f64, &norm, 16.0)?;
        }
    }

    #[test]
    fn on_random_pendulums_the_bound_is_the_error(
        g_over_l in 0.5f64..20.0,
        damping in 0.0f64..1.0,
        r in proptest::collection::vec(-3.0f64..3.0, 1..12),
        p in proptest::collection::vec(-3.0f64..3.0, 1..4),
        x0 in proptest::collection::vec(-2.0f64..2.0, 2),
        horizon in 0.5f64..6.0,
    ) {
        let sys = Pendulum { g_over_l, damping, umax: 3.0 };
        let names = vec!["u".to_string()];
        let (ur, up) = (zoh(&r, 1, horizon, &names), zoh(&p, 1, horizon, &names));
        check(&sys, &x0, (&ur, &up), horizon, horizon / 100.0, &Norm::Two, 16.0)?;
    }
}

#[test]
fn on_odin_the_bound_is_the_error() {
    let odin = Odin::default();
    let names: Vec<String> = odin.controls().into_iter().map(|q| q.name).collect();
    let horizon = 6.0;
    let r: Vec<f64> = (0..24)
        .map(|k| 12.0 * ((k * 7 % 11) as f64 / 5.0 - 1.0))
        .collect();
    let p: Vec<f64> = (0..16)
        .map(|k| 10.0 * ((k * 5 % 9) as f64 / 4.0 - 1.0))
        .collect();
    let (ur, up) = (zoh(&r, 8, horizon, &names), zoh(&p, 8, horizon, &names));
    let (actual, bound) = check(
        &odin,
        &[0.0; 12],
        (&ur, &up),
        horizon,
        0.03,
        &Norm::Two,
        16.0,
    )
    .unwrap();
    assert!(actual > 1e-3, "{actual}");
    assert!(bound <= actual * (1.0 + 1e-9), "{bound} vs {actual}");
}

#[test]
fn a_trajectory_that_is_not_the_integrators_is_not_enclosed() {
    let sys = Pendulum {
        g_over_l: 9.81,
        damping: 0.1,
        umax: 3.0,
    };
    let names = vec!["u".to_string()];
    let horizon = 3.0;
    let method = Method::Rk4 { step_s: 0.01 };
    let (ur, up) = (
        zoh(&[1.0, -1.0, 0.5], 1, horizon, &names),
        zoh(&[0.9, -0.8], 1, horizon, &names),
    );
    let x0 = [0.5, 0.0];
    let xr = simulate(&sys, &x0, &ur, horizon, method).unwrap();
    let xp = simulate(&sys, &x0, &up, horizon, method).unwrap();
    let v = validated(&sys, &Norm::Two, method, (&xr, &ur), (&xp, &up)).unwrap();
    assert!(v.consistent && v.rigorous, "{v:?}");
    let k = xp.x.len() - 1;
    for (at, by) in [(k, 1e-9), (k, 1e-12), (k / 2, 1e-6)] {
        let mut moved = xp.clone();
        moved.x[at][0] += by;
        let w = validated(&sys, &Norm::Two, method, (&xr, &ur), (&moved, &up)).unwrap();
        assert!(!w.consistent, "a state moved by {by} at step {at}: {w:?}");
        // The enclosure is of the model's error, which does not move with the floats.
        for (a, b) in w.enclosure.iter().zip(&v.enclosure) {
            assert!(a.lo <= b.hi && b.lo <= a.hi, "{a:?} and {b:?} are disjoint");
        }
        let e: Vec<f64> = (0..2)
            .map(|i| moved.final_state()[i] - xr.final_state()[i])
            .collect();
        let held = w.enclosure.iter().zip(&e).all(|(iv, v)| iv.contains(*v));
        if at == k {
            // The moved final state is not the RK4 iterate: its error is not enclosed.
            assert!(
                !held,
                "a final state moved by {by} was enclosed: {:?}",
                w.enclosure
            );
        } else {
            // Only y_0 and y_K enter the identity: an intermediate state moved (the final one
            // still the iterate's) changes the enclosure by second order only.
            assert!(w.bound <= v.bound * (1.0 + 1e-9), "{w:?}");
        }
    }
}

#[test]
fn an_adaptive_method_has_no_validated_bound() {
    let sys = Pendulum {
        g_over_l: 9.81,
        damping: 0.1,
        umax: 3.0,
    };
    let names = vec!["u".to_string()];
    let method = Method::Dopri {
        rtol: 1e-8,
        atol: 1e-10,
        max_step_s: 0.1,
    };
    let u = zoh(&[1.0, -1.0], 1, 2.0, &names);
    let x = simulate(&sys, &[0.5, 0.0], &u, 2.0, method).unwrap();
    assert!(validated(&sys, &Norm::Two, method, (&x, &u), (&x, &u)).is_none());
}

#[test]
fn a_model_that_is_not_interval_exact_is_not_called_rigorous() {
    // Neither bound that rests on interval arithmetic: the validated one and the tube's.
    use pwc_core::models::expr::ExprModel;
    use std::collections::BTreeMap;
    let spec = ExprModel::new(
        vec!["p".into(), "v".into()],
        vec!["u1".into()],
        // max() picks a branch by the midpoint of an interval: not an enclosure.
        vec!["v".into(), "u1 - 0.1 * max(v, 0.2)".into()],
        BTreeMap::new(),
        BTreeMap::new(),
        None,
        None,
    )
    .unwrap();
    let horizon = 2.0;
    let names = vec!["u1".to_string()];
    let method = Method::Rk4 { step_s: 0.02 };
    let (ur, up) = (
        zoh(&[1.0, -1.0], 1, horizon, &names),
        zoh(&[0.8, -0.9], 1, horizon, &names),
    );
    let xr = simulate(&spec, &[0.0, 0.0], &ur, horizon, method).unwrap();
    let xp = simulate(&spec, &[0.0, 0.0], &up, horizon, method).unwrap();
    let e = error(xp.final_state(), xr.final_state(), &Norm::Two);
    let v = validated(&spec, &Norm::Two, method, (&xr, &ur), (&xp, &up)).unwrap();
    assert!(!v.rigorous);
    assert!(v.bound >= e);
    let ap = pwc_core::aposteriori::aposteriori(&spec, &Norm::Two, &xr, &ur, &xp).unwrap();
    assert!(!ap.rigorous);
    assert!(ap.bound >= e);
}
