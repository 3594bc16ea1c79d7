//! Rate-limited controls (integrate::rate_limited): the applied control by hand, the final state
//! against a closed form, exact sensitivities against finite differences with ramps that do
//! and do not finish within their piece, and the instantaneous model as the limit.
use nalgebra::DMatrix;
use pwc::integrate::rate_limited::applied;
use pwc::integrate::{final_sensitivities, final_state, simulate, Method};
use pwc::optimize::{pack, unpack};
use pwc::signal::Pwc;
use pwc::system::{Quantity, RateLimits, Scalar, System};
use pwc_core as pwc;

/// x1' = sin(u) + 0.1 x2, x2' = 0.3 cos(x1) u^2 (nonlinear in x and u), with the control's
/// rate limited to `rate` per second from `start` (None: from the first value).
struct Bent {
    rate: Option<f64>,
    start: Option<f64>,
}
impl System for Bent {
    fn name(&self) -> String {
        "bent".into()
    }
    fn states(&self) -> Vec<Quantity> {
        vec![Quantity::new("x1", ""), Quantity::new("x2", "")]
    }
    fn controls(&self) -> Vec<Quantity> {
        vec![Quantity::new("u", "")]
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-2.0], vec![2.0])
    }
    fn rate_limits(&self) -> Option<RateLimits> {
        self.rate.map(|r| RateLimits {
            rates: vec![r],
            start: self.start.map(|s| vec![s]),
            breakpoints: vec![],
        })
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], _t: f64, dx: &mut [D]) -> pwc::Result<()> {
        dx[0] = u[0].sin() + x[1] * 0.1;
        dx[1] = x[0].cos() * u[0] * u[0] * 0.3;
        Ok(())
    }
}

/// Switchings at 2, 4.5, 7 s of 10 s; at 0.8 per second from 0 the ramps last 1.25 s
/// (finishes), 3.125 s (does not: the piece lasts 2.5 s, it ends at -1), 1.875 s and 0.375 s.
fn schedule() -> Pwc {
    Pwc::new(
        vec![2.0, 4.5, 7.0],
        vec![vec![1.0], vec![-1.5], vec![0.5], vec![0.2]],
        10.0,
    )
    .unwrap()
}

#[test]
fn the_applied_control_ramps_and_holds_as_computed_by_hand() {
    let p = schedule();
    let limits = RateLimits {
        rates: vec![0.8],
        start: Some(vec![0.0]),
        breakpoints: vec![],
    };
    let ap = applied(&p.knots(), &p.values, &limits);
    let at = |t: f64| ap.at(t)[0];
    assert!((at(0.5) - 0.4).abs() < 1e-12);
    assert!((at(1.25) - 1.0).abs() < 1e-12 && (at(1.9) - 1.0).abs() < 1e-12);
    // Piece 1 ramps down from 1.0 for all of its 2.5 s and ends at 1 - 0.8 * 2.5 = -1.
    assert!((at(3.0) - 0.2).abs() < 1e-12);
    assert!((ap.piece_start[2][0] + 1.0).abs() < 1e-12);
    assert!((at(4.5) + 1.0).abs() < 1e-12);
    // Piece 2 ramps up from -1 to 0.5 over 1.875 s, then holds.
    assert!((at(5.0) + 0.6).abs() < 1e-12 && (at(6.5) - 0.5).abs() < 1e-12);
    assert!((at(7.2) - 0.34).abs() < 1e-12 && (at(9.0) - 0.2).abs() < 1e-12);
    // One stretch per ramp and per hold (the piece that never finishes has no hold).
    assert_eq!(ap.stretches.len(), 7);
    // A breakpoint at 0.5 cuts the ramps that cross it (pieces 0 and 1; piece 2 ends on it).
    let cut = applied(
        &p.knots(),
        &p.values,
        &RateLimits {
            breakpoints: vec![vec![0.5]],
            ..limits
        },
    );
    assert_eq!(cut.stretches.len(), 9);
    assert!(cut.stretches.iter().any(|s| (s.a - 0.625).abs() < 1e-12));
    assert!(cut.stretches.iter().any(|s| (s.a - 2.625).abs() < 1e-12));
    assert!((cut.at(3.0)[0] - at(3.0)).abs() < 1e-12);
}

fn check_fd(sys: &Bent, pwc: &Pwc) {
    let method = Method::Rk4 { step_s: 1e-3 };
    let x0 = [0.3, -0.2];
    let sens = final_sensitivities(sys, &x0, pwc, method).unwrap();
    let xf = |p: &[f64]| {
        let q = unpack(p, pwc.sigma(), 1, pwc.horizon);
        final_sensitivities(sys, &x0, &q, method).unwrap().x_final
    };
    // Every parameter (times, then values, as the NLP packs them) by central differences.
    let exact = DMatrix::from_fn(2, 2 * pwc.sigma() + 1, |r, c| match c < pwc.sigma() {
        true => sens.d_times[(r, c)],
        false => sens.d_values[(r, c - pwc.sigma())],
    });
    let (p, h) = (pack(pwc), 1e-6);
    for k in 0..p.len() {
        let (mut a, mut b) = (p.clone(), p.clone());
        a[k] += h;
        b[k] -= h;
        let fd = (xf(&a) - xf(&b)) / (2.0 * h);
        let err = (&fd - exact.column(k)).norm();
        assert!(
            err <= 1e-6 * exact.norm(),
            "parameter {k}: fd {fd} vs {} (err {err:e})",
            exact.column(k)
        );
    }
    // The final state agrees with the plain simulation of the same control.
    let tr = simulate(sys, &x0, &pwc.to_signal(&["u".into()]), pwc.horizon, method).unwrap();
    assert!((tr.final_state()[0] - sens.x_final[0]).abs() < 1e-12);
    assert!((tr.final_state()[1] - sens.x_final[1]).abs() < 1e-12);
}

#[test]
fn sensitivities_match_finite_differences_with_finished_and_unfinished_ramps() {
    let sys = Bent {
        rate: Some(0.8),
        start: Some(0.0),
    };
    check_fd(&sys, &schedule());
}

#[test]
fn sensitivities_match_finite_differences_from_the_first_value_and_with_slow_ramps() {
    // Starting at the first value: no ramp on piece 0, and z_0 moves with u_0.
    check_fd(
        &Bent {
            rate: Some(0.8),
            start: None,
        },
        &schedule(),
    );
    // So slow that no ramp finishes: every piece start depends on all earlier times.
    check_fd(
        &Bent {
            rate: Some(0.15),
            start: Some(-0.5),
        },
        &schedule(),
    );
}

#[test]
fn fast_ramps_approach_the_instantaneous_model() {
    // The final state and its derivatives with respect to the values.
    let method = Method::Rk4 { step_s: 1e-3 };
    let inst = final_sensitivities(
        &Bent {
            rate: None,
            start: None,
        },
        &[0.3, -0.2],
        &schedule(),
        method,
    )
    .unwrap();
    let fast = final_sensitivities(
        &Bent {
            rate: Some(1e7),
            start: None,
        },
        &[0.3, -0.2],
        &schedule(),
        method,
    )
    .unwrap();
    assert!((&inst.x_final - &fast.x_final).norm() < 1e-6);
    // (The times' derivatives need ramps resolved by the steps: a ramp of 1e-7 s is one RK4
    // step, whose Simpson rule in u over the whole jump is not the difference of F at its ends.)
    assert!((&inst.d_values - &fast.d_values).norm() < 1e-4 * inst.d_values.norm());
}

/// The residual-only path of the NLP (`final_state`) integrates the same applied control with
/// the same steps as the sensitivities: x(T) and the track to the last bit.
#[test]
fn final_state_is_bit_identical_to_the_sensitivities_state_under_rate_limits() {
    for sys in [
        Bent {
            rate: Some(0.8),
            start: Some(0.0),
        },
        Bent {
            rate: Some(0.3),
            start: None,
        },
    ] {
        let method = Method::Rk4 { step_s: 0.3 };
        let s = final_sensitivities(&sys, &[0.2, -0.1], &schedule(), method).unwrap();
        let (x, steps) = final_state(&sys, &[0.2, -0.1], &schedule(), method).unwrap();
        assert_eq!(x.as_slice(), s.x_final.as_slice());
        assert_eq!(steps, s.steps);
        assert!(steps.len() > 30);
    }
}
