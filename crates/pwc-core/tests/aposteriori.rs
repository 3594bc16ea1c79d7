//! The a-posteriori bound and the interval scalar it is built on: enclosures hold where samples
//! miss (a narrow spike), contain the model's values and Jacobians over boxes, the bound equals
//! the exact error for linear systems (to rounding) and is never below the actual error on
//! randomised linear and nonlinear systems (proptest).
use nalgebra::DMatrix;
use proptest::prelude::*;
use pwc_core::aposteriori::{
    allocate, aposteriori, aposteriori_with, reference_controls, step_enclosure,
};
use pwc_core::integrate::{simulate, Method};
use pwc_core::interval::{Enclosure, Interval};
use pwc_core::lognorm::Norm;
use pwc_core::models::odin::Odin;
use pwc_core::models::{Linear, Pendulum};
use pwc_core::signal::Signal;
use pwc_core::system::{jacobians, System};

/// A bump of height 1 and half-width w at c: 1 / (1 + ((x - c) / w)^2), in any scalar.
fn spike<D: pwc_core::system::Scalar>(x: D, c: f64, w: f64) -> D {
    let z = (x - c) / w;
    (z * z + 1.0).recip()
}

#[test]
fn an_interval_enclosure_holds_the_maximum_that_samples_miss() {
    let (c, w) = (0.41372, 1e-5);
    // 101 samples on [0, 1]: the nearest is 0.0037 from the spike, so they see ~1e-5 of it.
    let samples: Vec<f64> = (0..=100).map(|k| spike(k as f64 / 100.0, c, w)).collect();
    let sampled_max = samples.iter().cloned().fold(0.0, f64::max);
    assert!(sampled_max < 1e-4, "{sampled_max}");
    // The enclosure over [0, 1] contains every sample and the true maximum 1.
    let x = Enclosure::<0>::constant(Interval::new(0.0, 1.0));
    let f = spike(x, c, w).v;
    assert!(f.hi >= 1.0 && f.lo <= sampled_max, "{f:?}");
    assert!(samples.iter().all(|&s| f.contains(s)));
    // Split into 1000 boxes: the box holding c encloses 1, the others stay far below it.
    let mut top = 0.0f64;
    for k in 0..1000 {
        let b = Interval::new(k as f64 / 1000.0, (k + 1) as f64 / 1000.0);
        let v = spike(Enclosure::<0>::constant(b), c, w).v;
        assert!(v.contains(spike(b.mid(), c, w)));
        if b.contains(c) {
            assert!(v.hi >= 1.0);
        } else {
            top = top.max(v.hi);
        }
    }
    // The neighbours of that box reach 1.3e-3 at their ends next to c (true values).
    assert!(top < 2e-3, "{top}");
}

#[test]
fn outward_rounding_contains_the_exact_result() {
    // 0.1 + 0.2 is not 0.3 in floats; the enclosure of the sum of the (exact) floats holds it.
    let s = Interval::point(0.1).add(Interval::point(0.2));
    assert!(s.lo < s.hi && s.contains(0.1 + 0.2));
    // 1/3 * 3 encloses 1 although neither factor is exact.
    let t = Interval::point(1.0).div(Interval::point(3.0)).scale(3.0);
    assert!(t.contains(1.0));
    // sin over a range through pi/2 reaches 1; cos over [-0.1, 0.1] reaches 1 at 0.
    assert_eq!(Interval::new(1.0, 2.0).sin().hi, 1.0);
    assert_eq!(Interval::new(-0.1, 0.1).cos().hi, 1.0);
    // |x| over an interval holding 0, and x^2 (not x * x) is non-negative.
    assert_eq!(Interval::new(-2.0, 1.0).abs(), Interval::new(0.0, 2.0));
    assert!(Interval::new(-2.0, 1.0).sqr().lo == 0.0);
    // Division by an interval holding 0 gives the whole line, never a wrong finite result.
    assert_eq!(
        Interval::point(1.0).div(Interval::new(-1.0, 1.0)),
        Interval::ENTIRE
    );
}

/// Checks F(p) in [F(b)] and dF/dx(p) in [dF/dx(b)] at random points p of the box b.
fn check_box<S: System>(sys: &S, lo: &[f64], hi: &[f64], u: &[f64], points: &[Vec<f64>]) {
    let n = lo.len();
    let b: Vec<Interval> = (0..n).map(|i| Interval::new(lo[i], hi[i])).collect();
    let ue: Vec<Enclosure<12>> = u.iter().map(|&v| Enclosure::from(v)).collect();
    let xe: Vec<Enclosure<12>> = (0..n)
        .map(|j| Enclosure::variable(b[j], j, Interval::ZERO))
        .collect();
    let mut out = vec![Enclosure::<12>::from(0.0); n];
    sys.rhs(&xe, &ue, 0.0, &mut out).unwrap();
    for s in points {
        let p: Vec<f64> = (0..n).map(|i| lo[i] + s[i] * (hi[i] - lo[i])).collect();
        let (f, a, _) = jacobians(sys, &p, u, 0.0).unwrap();
        for i in 0..n {
            assert!(
                out[i].v.contains(f[i]),
                "F[{i}] {} not in {:?}",
                f[i],
                out[i].v
            );
            for j in 0..n {
                assert!(
                    out[i].d[j].contains(a[(i, j)]),
                    "dF[{i}]/dx[{j}] {} not in {:?}",
                    a[(i, j)],
                    out[i].d[j]
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 60, .. ProptestConfig::default() })]

    #[test]
    fn odin_enclosures_contain_values_and_jacobians(
        centre in proptest::collection::vec(-0.6f64..0.6, 12),
        width in 1e-6f64..0.2,
        u in proptest::collection::vec(-20.0f64..20.0, 8),
        points in proptest::collection::vec(proptest::collection::vec(0.0f64..1.0, 12), 5),
    ) {
        // Velocities straddle 0 in many cases: the drag nu |nu| must still be enclosed.
        let odin = Odin::default();
        let lo: Vec<f64> = centre.iter().map(|c| c - width).collect();
        let hi: Vec<f64> = centre.iter().map(|c| c + width).collect();
        check_box(&odin, &lo, &hi, &u, &points);
    }
}

/// A random zero-order-hold signal on [0, t] with `pieces` pieces of values in [-1, 1]^m.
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

#[test]
fn for_a_large_dense_linear_system_the_midpoint_radius_products_keep_the_exact_error() {
    // 40 states: the backward pass multiplies by the step Jacobians in midpoint-radius form
    // (pwc_core::interval::matmul); the bound is still the exact error up to rounding.
    let n = 40;
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut u = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let scale = 0.8 * (3.0 / n as f64).sqrt();
    let a = DMatrix::from_fn(n, n, |i, j| scale * u() - if i == j { 1.0 } else { 0.0 });
    let b = DMatrix::from_fn(n, 1, |_, _| u());
    let sys = Linear::new(a, b).unwrap();
    let names = vec!["u1".to_string()];
    let horizon = 2.0;
    let method = Method::Rk4 { step_s: 0.05 };
    let (ur, up) = (
        zoh(&[0.5, -0.3, 0.8, 0.1], 1, horizon, &names),
        zoh(&[0.4, 0.9], 1, horizon, &names),
    );
    let x0 = vec![0.1; n];
    let xr = simulate(&sys, &x0, &ur, horizon, method).unwrap();
    let xp = simulate(&sys, &x0, &up, horizon, method).unwrap();
    for norm in [Norm::Two, Norm::Inf] {
        let actual = error(xp.final_state(), xr.final_state(), &norm);
        let ap = aposteriori(&sys, &norm, &xr, &ur, &xp).unwrap();
        assert!(ap.rigorous);
        assert!(ap.bound >= actual, "{norm:?}: {} < {actual}", ap.bound);
        assert!(
            ap.bound - actual <= 1e-9 * (1.0 + actual),
            "{norm:?}: {} vs {actual}",
            ap.bound
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 150, .. ProptestConfig::default() })]

    #[test]
    fn for_linear_systems_the_bound_is_the_exact_error(
        n in 1usize..4,
        a in proptest::collection::vec(-1.0f64..1.0, 9),
        b in proptest::collection::vec(-1.0f64..1.0, 3),
        r in proptest::collection::vec(-1.0f64..1.0, 12),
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
        let method = Method::Rk4 { step_s: horizon / steps as f64 };
        let (ur, up) = (zoh(&r, 1, horizon, &names), zoh(&p, 1, horizon, &names));
        let x0 = vec![0.1; n];
        let xr = simulate(&sys, &x0, &ur, horizon, method).unwrap();
        let xp = simulate(&sys, &x0, &up, horizon, method).unwrap();
        for norm in [Norm::Two, Norm::One, Norm::Inf] {
            let actual = error(xp.final_state(), xr.final_state(), &norm);
            let ap = aposteriori(&sys, &norm, &xr, &ur, &xp).unwrap();
            prop_assert!(ap.rigorous);
            prop_assert!(ap.bound >= actual, "{norm:?}: {} < {actual}", ap.bound);
            // The Jacobian is constant: nothing but rounding separates bound and error.
            prop_assert!(
                ap.bound - actual <= 1e-9 * (1.0 + actual),
                "{norm:?}: {} vs {actual}", ap.bound
            );
            prop_assert!((ap.first_order - actual).abs() <= 1e-9 * (1.0 + actual));
        }
    }

    #[test]
    fn for_nonlinear_systems_the_bound_holds(
        g_over_l in 0.5f64..20.0,
        damping in 0.0f64..1.0,
        r in proptest::collection::vec(-3.0f64..3.0, 1..12),
        p in proptest::collection::vec(-3.0f64..3.0, 1..4),
        x0 in proptest::collection::vec(-2.0f64..2.0, 2),
        horizon in 0.5f64..6.0,
        second in proptest::bool::ANY,
    ) {
        let sys = Pendulum { g_over_l, damping, umax: 3.0 };
        let names = vec!["u".to_string()];
        let method = Method::Rk4 { step_s: horizon / 100.0 };
        let (ur, up) = (zoh(&r, 1, horizon, &names), zoh(&p, 1, horizon, &names));
        let xr = simulate(&sys, &x0, &ur, horizon, method).unwrap();
        let xp = simulate(&sys, &x0, &up, horizon, method).unwrap();
        let norm = Norm::Two;
        let actual = error(xp.final_state(), xr.final_state(), &norm);
        let ap = aposteriori_with(&sys, &norm, &xr, &ur, &xp, 4, second, 0.02).unwrap();
        prop_assert!(ap.bound >= actual, "{} < {actual}", ap.bound);
        prop_assert!(ap.rigorous || !ap.bound.is_finite());
        // Refinement never loses (both are enclosures; the refined one is tighter here).
        let coarse = aposteriori_with(&sys, &norm, &xr, &ur, &xp, 0, false, 1.0).unwrap();
        prop_assert!(coarse.bound >= actual);
    }
}

#[test]
fn the_second_order_form_is_third_order_for_small_errors() {
    // Two nearby controls on the pendulum: halving the control difference shrinks the
    // enclosure's excess over the error ~8 times with the second-order form, ~4 with the first.
    let sys = Pendulum {
        g_over_l: 9.81,
        damping: 0.1,
        umax: 3.0,
    };
    let names = vec!["u".to_string()];
    let horizon = 3.0;
    let method = Method::Rk4 { step_s: 0.01 };
    let ur = zoh(&[1.0, -1.0, 0.5], 1, horizon, &names);
    let x0 = vec![0.5, 0.0];
    let xr = simulate(&sys, &x0, &ur, horizon, method).unwrap();
    let excess = |eps: f64, second: bool| {
        let up = zoh(&[1.0 + eps, -1.0 - eps, 0.5 + eps], 1, horizon, &names);
        let xp = simulate(&sys, &x0, &up, horizon, method).unwrap();
        let actual = error(xp.final_state(), xr.final_state(), &Norm::Two);
        let ap = aposteriori_with(&sys, &Norm::Two, &xr, &ur, &xp, 2, second, 0.0).unwrap();
        assert!(ap.bound >= actual && ap.rigorous);
        ap.bound - actual
    };
    let (f1, f2) = (excess(0.02, false), excess(0.01, false));
    let (s1, s2) = (excess(0.02, true), excess(0.01, true));
    assert!(
        f1 / f2 > 3.0 && f1 / f2 < 5.0,
        "first order: {f1:e} -> {f2:e}"
    );
    assert!(s1 / s2 > 6.0, "second order: {s1:e} -> {s2:e}");
    assert!(s2 < f2, "{s2:e} vs {f2:e}");
}

proptest! {
    #[test]
    fn the_allocation_meets_its_target_with_more_pieces_where_more_radius_is(
        c in proptest::collection::vec(0.0f64..10.0, 1..60),
        target in 0.05f64..1.0,
        order in 1i32..3,
    ) {
        let max = 64;
        let p = allocate(&c, order, max, target);
        let total: f64 = c.iter().sum();
        let predicted: f64 = c.iter().zip(&p).map(|(&ck, &pk)| ck / (pk as f64).powi(order)).sum();
        let reachable: f64 = c.iter().map(|&ck| ck / (max as f64).powi(order)).sum();
        prop_assert!(p.iter().all(|&pk| (1..=max).contains(&pk)));
        if reachable <= target * total {
            prop_assert!(predicted <= target * total * (1.0 + 1e-9) + 1e-300, "{predicted} > {}", target * total);
        }
        for i in 0..c.len() {
            for j in 0..c.len() {
                if c[i] > c[j] {
                    prop_assert!(p[i] >= p[j]);
                }
            }
        }
    }
}

#[test]
fn the_allocation_beats_equal_pieces_on_the_largest_steps() {
    // Contributions falling like 1/k: 12 pieces on the steps holding 98% (the former rule)
    // against p_k ~ sqrt(c_k) at no more pieces in all.
    let c: Vec<f64> = (1..=200).map(|k| 1.0 / k as f64).collect();
    let total: f64 = c.iter().sum();
    let (mut left, mut former) = (total, vec![1usize; c.len()]);
    for (k, ck) in c.iter().enumerate() {
        if left <= 0.02 * total {
            break;
        }
        former[k] = 12;
        left -= ck;
    }
    let radius = |p: &[usize]| {
        c.iter()
            .zip(p)
            .map(|(&ck, &pk)| ck / pk as f64)
            .sum::<f64>()
    };
    let cost: usize = former.iter().sum();
    let mut target = 1.0;
    let mut p = allocate(&c, 1, 32, target);
    while p.iter().sum::<usize>() <= cost && target > 1e-3 {
        target *= 0.98;
        p = allocate(&c, 1, 32, target);
    }
    let q = allocate(&c, 1, 32, target / 0.98);
    assert!(q.iter().sum::<usize>() <= cost);
    assert!(
        radius(&q) < radius(&former),
        "{} vs {}",
        radius(&q),
        radius(&former)
    );
}

proptest! {
    #[test]
    fn the_product_by_sign_cases_contains_every_product_of_members(
        a in -3.0f64..3.0, wa in 0.0f64..3.0, b in -3.0f64..3.0, wb in 0.0f64..3.0,
        s in 0.0f64..1.0, t in 0.0f64..1.0,
    ) {
        // Every sign combination of [a, a + wa] x [b, b + wb] (point, zero-straddling, one-sided);
        // the members' product and the four end products all lie in the enclosure.
        let (x, y) = (Interval::new(a, a + wa), Interval::new(b, b + wb));
        let p = x.mul(y);
        let (u, v) = (a + s * wa, b + t * wb);
        prop_assert!(p.contains(u * v), "{u} * {v} not in {p:?}");
        for e in [a * b, a * (b + wb), (a + wa) * b, (a + wa) * (b + wb)] {
            prop_assert!(p.contains(e));
        }
        // Tight: within an ulp or two of the exact hull of the end products.
        let hull_lo = [a * b, a * (b + wb), (a + wa) * b, (a + wa) * (b + wb)].iter().cloned().fold(f64::INFINITY, f64::min);
        prop_assert!(p.lo >= hull_lo.next_down().next_down());
        // The product by a float is the product by its point interval, and holds u * b.
        prop_assert_eq!(x.scale(b), x.mul(Interval::point(b)));
        prop_assert!(x.scale(b).contains(u * b));
    }
}

/// The pendulum with a rate-limited torque (`rate` N m/s, ramps from the first value): a
/// rate-limited model like the float with w_max.
struct RampedPendulum {
    p: Pendulum,
    rate: f64,
}

impl System for RampedPendulum {
    fn name(&self) -> String {
        "ramped pendulum".into()
    }
    fn states(&self) -> Vec<pwc_core::system::Quantity> {
        self.p.states()
    }
    fn controls(&self) -> Vec<pwc_core::system::Quantity> {
        self.p.controls()
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.p.control_bounds()
    }
    fn rhs<D: pwc_core::system::Scalar>(
        &self,
        x: &[D],
        u: &[D],
        t: f64,
        dx: &mut [D],
    ) -> pwc_core::error::Result<()> {
        self.p.rhs(x, u, t, dx)
    }
    fn interval_exact(&self) -> bool {
        self.p.interval_exact()
    }
    fn rate_limits(&self) -> Option<pwc_core::system::RateLimits> {
        Some(pwc_core::system::RateLimits {
            rates: vec![self.rate],
            start: None,
            breakpoints: vec![vec![]],
        })
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, .. ProptestConfig::default() })]

    /// With rate limits both trajectories fly the ramps; the step map of the bound is the
    /// reference's own step (the ramp at the RK4 stage times): its enclosure at x*_k holds
    /// x*_{k+1} to a few ulps on every step, and any other control's error is bounded, rigorously.
    #[test]
    fn with_rate_limits_the_bound_compares_the_ramps_flown(
        rate in 0.5f64..6.0,
        r in proptest::collection::vec(-3.0f64..3.0, 2..8),
        p in proptest::collection::vec(-3.0f64..3.0, 1..4),
        x0 in proptest::collection::vec(-1.0f64..1.0, 2),
    ) {
        let sys = RampedPendulum { p: Pendulum { g_over_l: 9.81, damping: 0.2, umax: 3.0 }, rate };
        let horizon = 3.0;
        let names = vec!["u".to_string()];
        let method = Method::Rk4 { step_s: 0.03 };
        let (ur, up) = (zoh(&r, 1, horizon, &names), zoh(&p, 1, horizon, &names));
        let xr = simulate(&sys, &x0, &ur, horizon, method).unwrap();
        let controls = reference_controls(&sys, &ur, &xr.t);
        for (k, u) in controls.iter().enumerate() {
            let h = xr.t[k + 1] - xr.t[k];
            let e = step_enclosure(&sys, &xr.x[k], [&u[0], &u[1], &u[2]], xr.t[k], h).unwrap();
            for (i, v) in e.iter().enumerate() {
                let x = xr.x[k + 1][i];
                let slack = 1e-14 * (1.0 + x.abs());
                prop_assert!(
                    v.lo - slack <= x && x <= v.hi + slack,
                    "step {k}: x*_{{k+1}} = {x} outside {v:?}"
                );
            }
        }
        let xp = simulate(&sys, &x0, &up, horizon, method).unwrap();
        let actual = error(xp.final_state(), xr.final_state(), &Norm::Two);
        let ap = aposteriori(&sys, &Norm::Two, &xr, &ur, &xp).unwrap();
        prop_assert!(ap.rigorous || !ap.bound.is_finite());
        prop_assert!(ap.bound >= actual, "{} < {actual}", ap.bound);
    }
}
