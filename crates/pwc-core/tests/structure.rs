//! The structure a model declares to the sensitivities ([`System::states_absent_from_rhs`],
//! [`System::constant_input_matrix`]): every built-in declaration holds at many pseudo-random
//! points ([`check_structure`]), wrong declarations are caught, and the sensitivities that use
//! the structure equal the plain ones (bitwise where the columns are integrated, to 1e-13 where
//! formed) and finite differences.
use nalgebra::DMatrix;
use pwc::error::Result;
use pwc::integrate::{final_sensitivities, Method};
use pwc::models::odin::Odin;
use pwc::models::{Linear, Pendulum};
use pwc::signal::Pwc;
use pwc::system::{check_structure, Quantity, Scalar, System};
use pwc_core as pwc;

/// A model with its rhs and its declarations replaced by `absent` and `input` (None: none).
struct Declared<S> {
    sys: S,
    absent: Vec<usize>,
    input: Option<DMatrix<f64>>,
}

/// `sys` declaring nothing.
fn plain<S>(sys: S) -> Declared<S> {
    Declared {
        sys,
        absent: vec![],
        input: None,
    }
}

impl<S: System> System for Declared<S> {
    fn name(&self) -> String {
        self.sys.name()
    }
    fn states(&self) -> Vec<Quantity> {
        self.sys.states()
    }
    fn controls(&self) -> Vec<Quantity> {
        self.sys.controls()
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.sys.control_bounds()
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
        self.sys.rhs(x, u, t, dx)
    }
    fn states_absent_from_rhs(&self) -> Vec<usize> {
        self.absent.clone()
    }
    fn constant_input_matrix(&self) -> Option<DMatrix<f64>> {
        self.input.clone()
    }
}

/// x1' = x2 + x3 u, x2' = -x1, x3' = 0: dF/du = (x3, 0, 0) depends on the state.
struct Bilinear;

impl System for Bilinear {
    fn name(&self) -> String {
        "bilinear".into()
    }
    fn states(&self) -> Vec<Quantity> {
        ["x1", "x2", "x3"].map(|n| Quantity::new(n, "")).to_vec()
    }
    fn controls(&self) -> Vec<Quantity> {
        vec![Quantity::new("u", "")]
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-1.0], vec![1.0])
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], _t: f64, dx: &mut [D]) -> Result<()> {
        dx[0] = x[1] + x[2] * u[0];
        dx[1] = -x[0];
        dx[2] = D::from(0.0);
        Ok(())
    }
}

/// Deterministic pseudo-random numbers in [-1, 1) (xorshift64).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
    fn vec(&mut self, len: usize, scale: f64) -> Vec<f64> {
        (0..len).map(|_| scale * self.next()).collect()
    }
}

/// [`check_structure`] at `points` pseudo-random states (components in [-scale, scale)),
/// controls in the box and times in [0, 10) s; the first failure.
fn check_at_random_points<S: System>(sys: &S, scale: f64, points: usize) -> Result<()> {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let (lo, hi) = sys.control_bounds();
    for _ in 0..points {
        let x = rng.vec(sys.n_states(), scale);
        let u: Vec<f64> = lo
            .iter()
            .zip(&hi)
            .map(|(l, h)| l + (h - l) * 0.5 * (rng.next() + 1.0))
            .collect();
        check_structure(sys, &x, &u, 5.0 * (rng.next() + 1.0))?;
    }
    Ok(())
}

#[test]
fn built_in_declarations_hold_at_random_points() {
    check_at_random_points(&Odin::default(), 1.0, 200).unwrap();
    check_at_random_points(&odin_with_g(), 1.0, 200).unwrap();
    check_at_random_points(&Pendulum::default(), 3.0, 200).unwrap();
    check_at_random_points(&Linear::double_integrator(), 10.0, 200).unwrap();
    assert_eq!(Odin::default().states_absent_from_rhs(), vec![0, 1, 2]);
    assert_eq!(
        Linear::double_integrator().states_absent_from_rhs(),
        vec![0]
    );
}

#[test]
fn wrong_declarations_are_caught() {
    let g = Some(Odin::default().input_matrix());
    // phi enters the rotation: not absent.
    let phi = Declared {
        sys: Odin::default(),
        absent: vec![0, 3],
        input: g.clone(),
    };
    let e = check_at_random_points(&phi, 1.0, 5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("odin declares state phi absent"), "{e}");
    // A wrong entry of G.
    let mut g2 = g.clone().unwrap();
    g2[(10, 4)] *= 1.01;
    let wrong_g = Declared {
        sys: Odin::default(),
        absent: vec![],
        input: Some(g2),
    };
    let e = check_at_random_points(&wrong_g, 1.0, 5)
        .unwrap_err()
        .to_string();
    assert!(e.contains("dF/du[10][4] (state w2, control 4)"), "{e}");
    // The wrong shape, and an index beyond the states, are caught before any integration too.
    let pwc = Pwc::new(vec![0.5], vec![vec![0.3], vec![-0.2]], 1.0).unwrap();
    let shape = Declared {
        sys: Pendulum::default(),
        absent: vec![],
        input: Some(DMatrix::zeros(1, 2)),
    };
    assert!(check_at_random_points(&shape, 1.0, 1).is_err());
    let beyond = Declared {
        sys: Pendulum::default(),
        absent: vec![2],
        input: None,
    };
    assert!(check_at_random_points(&beyond, 1.0, 1).is_err());
    let method = Method::Rk4 { step_s: 0.1 };
    for e in [
        final_sensitivities(&shape, &[0.1, 0.0], &pwc, method).unwrap_err(),
        final_sensitivities(&beyond, &[0.1, 0.0], &pwc, method).unwrap_err(),
    ] {
        assert!(e.to_string().contains("pendulum declares"), "{e}");
    }
    // G of a bilinear model right at x3 = 1 only: caught at random states.
    let at_one = Declared {
        sys: Bilinear,
        absent: vec![],
        input: Some(DMatrix::from_column_slice(3, 1, &[1.0, 0.0, 0.0])),
    };
    assert!(check_structure(&at_one, &[0.0, 0.0, 1.0], &[0.2], 0.0).is_ok());
    let e = check_at_random_points(&at_one, 1.0, 5)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("bilinear declares a constant input matrix"),
        "{e}"
    );
}

/// ODIN declaring its constant input matrix too (T4 and T8 formed from the others).
fn odin_with_g() -> Declared<Odin> {
    Declared {
        sys: Odin::default(),
        absent: vec![0, 1, 2],
        input: Some(Odin::default().input_matrix()),
    }
}

/// ODIN's eight thrusters over 3 s with three switchings (two close).
fn odin_pwc() -> Pwc {
    let v = |k: f64| (1..=8).map(|j| (0.7 * j as f64 + k).sin() * 4.0).collect();
    Pwc::new(
        vec![0.4, 0.43, 1.7],
        vec![v(0.0), v(1.0), v(2.0), v(3.0)],
        3.0,
    )
    .unwrap()
}

/// ODIN from a state that moves every component.
fn odin_x0() -> Vec<f64> {
    vec![
        1.0, -2.0, 0.5, 0.1, -0.2, 0.3, 0.2, -0.1, 0.05, 0.1, 0.2, -0.3,
    ]
}

fn columns_bitwise_equal(a: &DMatrix<f64>, b: &DMatrix<f64>, cols: impl Iterator<Item = usize>) {
    for j in cols {
        assert_eq!(a.column(j), b.column(j), "column {j}");
    }
}

#[test]
fn odin_sensitivities_with_structure_equal_the_plain_ones() {
    let method = Method::Rk4 { step_s: 0.05 };
    let (x0, pwc) = (odin_x0(), odin_pwc());
    let slow = final_sensitivities(&plain(Odin::default()), &x0, &pwc, method).unwrap();
    // ODIN as built: its positions absent, 17 directions (9 + 8 lanes), bit for bit the plain
    // 20 (7 + 7 + 6).
    let fast = final_sensitivities(&Odin::default(), &x0, &pwc, method).unwrap();
    assert_eq!(fast.x_final, slow.x_final);
    assert_eq!(fast.steps, slow.steps);
    assert_eq!(fast.x_knots, slow.x_knots);
    assert_eq!(fast.d_times, slow.d_times);
    assert_eq!(fast.d_values, slow.d_values);
    // With G too: 15 directions; the state, the times and the integrated thrusters bitwise, T4
    // and T8 (formed) to 1e-13 of their column.
    let g = final_sensitivities(&odin_with_g(), &x0, &pwc, method).unwrap();
    assert_eq!(g.x_final, slow.x_final);
    assert_eq!(g.steps, slow.steps);
    assert_eq!(g.d_times, slow.d_times);
    let pieces = pwc.values.len();
    let integrated = (0..pieces).flat_map(|i| [0, 1, 2, 4, 5, 6].map(|j| 8 * i + j));
    columns_bitwise_equal(&g.d_values, &slow.d_values, integrated);
    for i in 0..pieces {
        for j in [3, 7] {
            let (a, b) = (
                g.d_values.column(8 * i + j),
                slow.d_values.column(8 * i + j),
            );
            assert!(
                (a - b).norm() <= 1e-13 * b.norm() && b.norm() > 0.0,
                "piece {i} thruster {j}: {a} vs {b}"
            );
        }
    }
}

/// Central differences of x(T) in every switching time and value against the sensitivities.
fn check_against_finite_differences<S: System>(sys: &S, x0: &[f64], pwc: &Pwc, method: Method) {
    let s = final_sensitivities(sys, x0, pwc, method).unwrap();
    let xf = |p: &Pwc| final_sensitivities(sys, x0, p, method).unwrap().x_final;
    let scale = s.d_times.norm().max(s.d_values.norm());
    let h = 1e-6;
    let central = |perturb: &dyn Fn(&mut Pwc, f64)| {
        let (mut a, mut b) = (pwc.clone(), pwc.clone());
        perturb(&mut a, h);
        perturb(&mut b, -h);
        (xf(&a) - xf(&b)) / (2.0 * h)
    };
    for i in 0..pwc.sigma() {
        let fd = central(&|p, d| p.switching_times[i] += d);
        let err = (&fd - s.d_times.column(i)).norm();
        assert!(err <= 1e-6 * scale, "time {i}: err {err:e}");
    }
    let m = sys.n_controls();
    for i in 0..pwc.values.len() {
        for j in 0..m {
            let fd = central(&|p, d| p.values[i][j] += d);
            let err = (&fd - s.d_values.column(i * m + j)).norm();
            assert!(err <= 1e-6 * scale, "value {i},{j}: err {err:e}");
        }
    }
}

#[test]
fn sensitivities_with_and_without_structure_match_finite_differences() {
    let method = Method::Rk4 { step_s: 0.05 };
    check_against_finite_differences(&Odin::default(), &odin_x0(), &odin_pwc(), method);
    check_against_finite_differences(&odin_with_g(), &odin_x0(), &odin_pwc(), method);
    check_against_finite_differences(&plain(Odin::default()), &odin_x0(), &odin_pwc(), method);
    // Adaptive steps choose on the integrated columns: still the derivatives (to tolerance).
    let dopri = Method::Dopri {
        rtol: 1e-10,
        atol: 1e-10,
        max_step_s: 0.2,
    };
    let pwc = Pwc::new(vec![1.0], vec![vec![0.5], vec![-0.5]], 2.0).unwrap();
    check_against_finite_differences(&Linear::double_integrator(), &[0.3, -0.1], &pwc, dopri);
    check_against_finite_differences(&Bilinear, &[0.3, -0.1, 0.7], &pwc, method);
}
