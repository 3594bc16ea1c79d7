//! Foundation: integration accuracy, analytic linear solutions, exact sensitivities, signal I/O,
//! and bad input.
use nalgebra::{DMatrix, DVector};
use pwc::integrate::{final_sensitivities, simulate, Method};
use pwc::models::{Linear, Pendulum};
use pwc::signal::{Pwc, Signal};
use pwc::system::{jacobians, Quantity, Scalar, System};
use pwc::Error;
use pwc_core as pwc;

/// x' = u - x^2 (scalar Riccati): for constant u = c^2 > 0, x(t) = c tanh(c t + atanh(x0 / c)).
struct Riccati;
impl System for Riccati {
    fn name(&self) -> String {
        "riccati".into()
    }
    fn states(&self) -> Vec<Quantity> {
        vec![Quantity::new("x", "")]
    }
    fn controls(&self) -> Vec<Quantity> {
        vec![Quantity::new("u", "")]
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![0.0], vec![4.0])
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], _t: f64, dx: &mut [D]) -> pwc::Result<()> {
        dx[0] = u[0] - x[0] * x[0];
        Ok(())
    }
}

fn constant(names: &[&str], value: Vec<f64>, t_end: f64) -> Signal {
    Signal::new(
        names.iter().map(|s| s.to_string()).collect(),
        vec![0.0, t_end],
        vec![value],
    )
    .unwrap()
}

#[test]
fn rk4_error_falls_16_fold_when_step_halves() {
    let (c, x0, t_end) = (1.5f64, 0.2f64, 3.0);
    let exact = c * (c * t_end + (x0 / c).atanh()).tanh();
    let u = constant(&["u"], vec![c * c], t_end);
    let err = |h: f64| {
        (simulate(&Riccati, &[x0], &u, t_end, Method::Rk4 { step_s: h })
            .unwrap()
            .final_state()[0]
            - exact)
            .abs()
    };
    let (e1, e2, e3) = (err(0.05), err(0.025), err(0.0125));
    for ratio in [e1 / e2, e2 / e3] {
        assert!(
            (14.5..17.5).contains(&ratio),
            "ratio {ratio} (errors {e1:e} {e2:e} {e3:e})"
        );
    }
    // The adaptive method meets a tight tolerance too.
    let tr = simulate(
        &Riccati,
        &[x0],
        &u,
        t_end,
        Method::Dopri {
            rtol: 1e-11,
            atol: 1e-13,
            max_step_s: 1.0,
        },
    )
    .unwrap();
    assert!((tr.final_state()[0] - exact).abs() < 1e-9);
}

/// x(T) of x' = A x + B u under a PWC control, by augmented matrix exponentials.
fn linear_exact(a: &DMatrix<f64>, b: &DMatrix<f64>, x0: &[f64], pwc: &Pwc) -> DVector<f64> {
    let n = a.nrows();
    let knots = pwc.knots();
    let mut x = DVector::from_column_slice(x0);
    for (i, v) in pwc.values.iter().enumerate() {
        let dt = knots[i + 1] - knots[i];
        let mut aug = DMatrix::zeros(n + 1, n + 1);
        aug.view_mut((0, 0), (n, n)).copy_from(a);
        let bu = b * DVector::from_column_slice(v);
        aug.view_mut((0, n), (n, 1)).copy_from(&bu);
        let e = (aug * dt).exp();
        let mut xa = DVector::zeros(n + 1);
        xa.rows_mut(0, n).copy_from(&x);
        xa[n] = 1.0;
        x = (e * xa).rows(0, n).into_owned();
    }
    x
}

fn test_linear() -> Linear {
    // Lightly damped oscillator plus an integrator, two inputs.
    let a = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, -2.0, -0.3, 0.0, 1.0, 0.0, -0.1]);
    let b = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 0.5, 0.0, 1.0]);
    Linear::new(a, b).unwrap()
}

fn test_pwc() -> Pwc {
    Pwc::new(
        vec![0.7, 1.9, 1.9001, 3.1],
        vec![
            vec![1.0, -0.5],
            vec![-1.0, 0.3],
            vec![0.2, 0.9],
            vec![0.6, -1.0],
            vec![-0.4, 0.1],
        ],
        4.0,
    )
    .unwrap()
}

#[test]
fn linear_pwc_matches_matrix_exponential() {
    let sys = test_linear();
    let pwc = test_pwc();
    let x0 = [0.3, -0.2, 1.0];
    let exact = linear_exact(&sys.a, &sys.b, &x0, &pwc);
    let names: Vec<String> = vec!["u1".into(), "u2".into()];
    let tr = simulate(
        &sys,
        &x0,
        &pwc.to_signal(&names),
        4.0,
        Method::Rk4 { step_s: 1e-3 },
    )
    .unwrap();
    let got = DVector::from_column_slice(tr.final_state());
    assert!(
        (&got - &exact).norm() <= 1e-9 * exact.norm(),
        "{got} vs {exact}"
    );
    let sens = final_sensitivities(&sys, &x0, &pwc, Method::Rk4 { step_s: 1e-3 }).unwrap();
    assert!((&sens.x_final - &exact).norm() <= 1e-9 * exact.norm());
}

fn check_sensitivities<S: System>(sys: &S, x0: &[f64], pwc: &Pwc, method: Method) {
    let sens = final_sensitivities(sys, x0, pwc, method).unwrap();
    let xf = |p: &Pwc| final_sensitivities(sys, x0, p, method).unwrap().x_final;
    let scale = sens.d_times.norm().max(sens.d_values.norm());
    for i in 0..pwc.sigma() {
        let h = 1e-6;
        let (mut a, mut b) = (pwc.clone(), pwc.clone());
        a.switching_times[i] += h;
        b.switching_times[i] -= h;
        let fd = (xf(&a) - xf(&b)) / (2.0 * h);
        let err = (&fd - sens.d_times.column(i)).norm();
        assert!(
            err <= 1e-6 * scale,
            "time {i}: fd {fd} vs {} (err {err:e})",
            sens.d_times.column(i)
        );
    }
    let m = pwc.values[0].len();
    for i in 0..pwc.values.len() {
        for j in 0..m {
            let h = 1e-6;
            let (mut a, mut b) = (pwc.clone(), pwc.clone());
            a.values[i][j] += h;
            b.values[i][j] -= h;
            let fd = (xf(&a) - xf(&b)) / (2.0 * h);
            let err = (&fd - sens.d_values.column(i * m + j)).norm();
            assert!(err <= 1e-6 * scale, "value {i},{j}: err {err:e}");
        }
    }
}

#[test]
fn sensitivities_match_finite_differences_linear() {
    check_sensitivities(
        &test_linear(),
        &[0.3, -0.2, 1.0],
        &test_pwc(),
        Method::Rk4 { step_s: 0.0137 },
    );
}

#[test]
fn sensitivities_match_finite_differences_nonlinear() {
    let pwc = Pwc::new(
        vec![1.0, 1.00005, 2.5],
        vec![vec![1.5], vec![-2.0], vec![0.5], vec![-1.0]],
        4.0,
    )
    .unwrap();
    check_sensitivities(
        &Pendulum::default(),
        &[0.5, 0.0],
        &pwc,
        Method::Rk4 { step_s: 0.0137 },
    );
    check_sensitivities(
        &Pendulum::default(),
        &[0.5, 0.0],
        &pwc,
        Method::Dopri {
            rtol: 1e-12,
            atol: 1e-12,
            max_step_s: 0.1,
        },
    );
}

#[test]
fn sensitivities_match_finite_differences_in_lane_chunks() {
    // ODIN: 12 states and 8 thrusters, 20 directions per piece in three lane chunks, integrated
    // apart (and in parallel); two close switchings put pieces shorter than a step together.
    let odin = pwc::models::odin::Odin::default();
    let v = |k: f64| (1..=8).map(|j| (0.7 * j as f64 + k).sin() * 4.0).collect();
    let pwc = Pwc::new(
        vec![0.4, 0.43, 1.7],
        vec![v(0.0), v(1.0), v(2.0), v(3.0)],
        2.0,
    )
    .unwrap();
    let x0 = [
        0.1, -0.2, 0.3, 0.05, -0.1, 0.2, 0.1, 0.0, -0.1, 0.02, 0.0, 0.01,
    ];
    check_sensitivities(&odin, &x0, &pwc, Method::Rk4 { step_s: 0.01 });
    let dopri = Method::Dopri {
        rtol: 1e-12,
        atol: 1e-12,
        max_step_s: 0.1,
    };
    check_sensitivities(&odin, &x0, &pwc, dopri);
}

#[test]
fn jacobians_are_exact() {
    let p = Pendulum::default();
    let (f, a, b) = jacobians(&p, &[0.4, -0.3], &[0.7], 0.0).unwrap();
    assert!((f[1] - (-9.81 * 0.4f64.sin() + 0.03 + 0.7)).abs() < 1e-14);
    assert!((a[(1, 0)] + 9.81 * 0.4f64.cos()).abs() < 1e-14 && (a[(1, 1)] + 0.1).abs() < 1e-15);
    assert_eq!((a[(0, 1)], b[(1, 0)], b[(0, 0)]), (1.0, 1.0, 0.0));
}

#[test]
fn csv_and_json_round_trips_are_lossless() {
    let s = Signal::new(
        vec!["u1".into(), "u2".into()],
        vec![0.0, 0.1, 1.0 / 3.0, 2.5],
        vec![
            vec![1.0, -1e-17],
            vec![0.1 + 0.2, 5.0],
            vec![-3.0, std::f64::consts::PI],
        ],
    )
    .unwrap();
    let back = Signal::from_csv(&s.to_csv(), "mem").unwrap();
    assert_eq!(s, back);
    let json = serde_json::to_string(&s).unwrap();
    assert_eq!(s, serde_json::from_str::<Signal>(&json).unwrap());
    let pwc = test_pwc();
    assert_eq!(
        pwc,
        serde_json::from_str::<Pwc>(&serde_json::to_string(&pwc).unwrap()).unwrap()
    );
    let names: Vec<String> = vec!["u1".into(), "u2".into()];
    assert_eq!(
        pwc,
        Pwc::from_signal(&Signal::from_csv(&pwc.to_signal(&names).to_csv(), "mem").unwrap())
            .unwrap()
    );
}

#[test]
fn switching_count_of_a_known_signal() {
    // Range 2: jumps above 0.02 count. Knots: 1 (jump 2), 2 (0.01: no), 3 (second component), 4 (none).
    let s = Signal::new(
        vec!["a".into(), "b".into()],
        vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
        vec![
            vec![-1.0, 0.0],
            vec![1.0, 0.0],
            vec![0.99, 0.0],
            vec![0.99, 0.5],
            vec![0.99, 0.5],
        ],
    )
    .unwrap();
    assert_eq!(s.switchings(&[-1.0, -1.0], &[1.0, 1.0]), vec![1.0, 3.0]);
}

fn csv_err(text: &str) -> Error {
    Signal::from_csv(text, "ref.csv").unwrap_err()
}

#[test]
fn bad_signals_get_their_own_errors() {
    let cases = [
        ("", "header"),
        ("t,u\n", "at least two rows"),
        ("t,u\n0,1\n1", "truncated"),
        ("t,u\n0,abc\n1,1\n", "'abc' is not a number"),
        ("t,u\n0,NaN\n1,1\n", "not a finite number"),
        ("t,u\n0,1\n2,1\n1,1\n", "strictly increasing"),
        ("x,u\n0,1\n1,1\n", "must be 't,"),
    ];
    for (text, expect) in cases {
        let e = csv_err(text).to_string();
        assert!(e.contains(expect) && e.contains("ref.csv"), "{text:?}: {e}");
    }
    let e = csv_err("t,u\n0,1\n1,oops\n").to_string();
    assert!(e.contains("row 3") && e.contains("'u'"), "{e}");
    // One data row: the error is at that row (2), the last there is.
    let e = csv_err("t,u\n0,1\n").to_string();
    assert!(
        e.contains("row 2") && e.contains("at least two rows"),
        "{e}"
    );
    // A value outside the box: its piece, time and CSV row.
    let two = Signal::new(
        vec!["u".into()],
        vec![0.0, 1.0, 2.0],
        vec![vec![0.1], vec![0.9]],
    )
    .unwrap();
    let e = two
        .check_in_box(&[-0.5], &[0.5], "reference.csv")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("piece 1, from t = 1 s") && e.contains("row 3") && e.contains("'u'"),
        "{e}"
    );
    // A reference that ends before the horizon.
    let s = constant(&["u"], vec![1.0], 2.0);
    let e = s.check_covers(3.0, "reference").unwrap_err().to_string();
    assert!(e.contains("before the horizon"), "{e}");
    // A control outside the box.
    assert!(s
        .check_in_box(&[-0.5], &[0.5], "reference")
        .unwrap_err()
        .to_string()
        .contains("outside the box"));
    // lower > upper.
    assert!(pwc::system::check_box(&[1.0], &[0.0], 1)
        .unwrap_err()
        .to_string()
        .contains("control.lower[0]"));
    // Switching times outside (0, T) or out of order.
    assert!(Pwc::new(vec![0.0], vec![vec![1.0], vec![0.0]], 1.0)
        .unwrap_err()
        .to_string()
        .contains("outside (0, 1)"));
    assert!(Pwc::new(vec![1.5], vec![vec![1.0], vec![0.0]], 1.0)
        .unwrap_err()
        .to_string()
        .contains("outside"));
    assert!(
        Pwc::new(vec![0.6, 0.4], vec![vec![1.0], vec![0.0], vec![0.0]], 1.0)
            .unwrap_err()
            .to_string()
            .contains("strictly increasing")
    );
    assert!(Pwc::new(vec![0.5], vec![vec![1.0]], 1.0)
        .unwrap_err()
        .to_string()
        .contains("needs 2 values"));
    assert!(Pwc::new(vec![], vec![vec![1.0]], -1.0)
        .unwrap_err()
        .to_string()
        .contains("horizon"));
}

#[test]
fn non_finite_state_names_time_and_state() {
    // x' = u - x^2 from x0 = -2 with u = 0 blows up at t = 0.5.
    let u = constant(&["u"], vec![0.0], 2.0);
    match simulate(&Riccati, &[-2.0], &u, 2.0, Method::Rk4 { step_s: 0.01 }) {
        Err(Error::NonFinite { t_s, state, .. }) => {
            assert!(state == "x" && t_s > 0.4 && t_s < 0.7, "{t_s}")
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

/// x' = -100 (x - 0.5) + 1e-3 sqrt(x): a large trial step leaves the domain (NaN error
/// estimate); the adaptive method must shrink the step, not grow it.
struct SqrtDecay;
impl System for SqrtDecay {
    fn name(&self) -> String {
        "sqrt-decay".into()
    }
    fn states(&self) -> Vec<Quantity> {
        vec![Quantity::new("x", "")]
    }
    fn controls(&self) -> Vec<Quantity> {
        vec![Quantity::new("u", "")]
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![0.0], vec![1.0])
    }
    fn rhs<D: Scalar>(&self, x: &[D], _u: &[D], _t: f64, dx: &mut [D]) -> pwc::Result<()> {
        dx[0] = (x[0] - 0.5) * -100.0 + x[0].sqrt() * 1e-3;
        Ok(())
    }
}

#[test]
fn adaptive_steps_shrink_after_a_nan_error_estimate() {
    let u = constant(&["u"], vec![0.0], 10.0);
    let tr = simulate(
        &SqrtDecay,
        &[1.0],
        &u,
        10.0,
        Method::Dopri {
            rtol: 1e-6,
            atol: 1e-9,
            max_step_s: 10.0,
        },
    )
    .unwrap();
    let rk4 = simulate(&SqrtDecay, &[1.0], &u, 10.0, Method::Rk4 { step_s: 0.001 }).unwrap();
    assert!(
        (tr.final_state()[0] - rk4.final_state()[0]).abs() < 1e-6,
        "{} vs {}",
        tr.final_state()[0],
        rk4.final_state()[0]
    );
}
