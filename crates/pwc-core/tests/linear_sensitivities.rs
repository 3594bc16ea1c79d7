//! The exact-discretisation sensitivities of linear models (`integrate::linear`, used for every
//! model with `System::lti_matrices`) against the general path (state transition matrices by
//! dual numbers) and against finite differences of the plain RK4 simulation.
use nalgebra::{DMatrix, DVector};
use pwc::integrate::{final_sensitivities, simulate, Method};
use pwc::models::Linear;
use pwc::optimize::SplitMix;
use pwc::signal::Pwc;
use pwc::system::{Quantity, Scalar, System};
use pwc_core as pwc;

/// The same linear model without `lti_matrices`: the general sensitivity path.
struct General(Linear);
impl System for General {
    fn name(&self) -> String {
        "general".into()
    }
    fn states(&self) -> Vec<Quantity> {
        self.0.states()
    }
    fn controls(&self) -> Vec<Quantity> {
        self.0.controls()
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        self.0.control_bounds()
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> pwc::Result<()> {
        self.0.rhs(x, u, t, dx)
    }
}

/// A seeded dense n-state, 2-input system with eigenvalues around -1 (some oscillatory).
fn random_linear(n: usize) -> Linear {
    let mut rng = SplitMix(7);
    let mut u = |s: f64| s * (2.0 * rng.next_f64() - 1.0);
    let a = DMatrix::from_fn(n, n, |i, j| u(1.5) - if i == j { 1.0 } else { 0.0 });
    let b = DMatrix::from_fn(n, 2, |_, _| u(1.0));
    Linear::new(a, b).unwrap()
}

const STEP_S: f64 = 0.1;

/// Knots off the grid, one on a grid point (2.0), one within the grid tolerance of one (3.0 +
/// 1e-12) and a piece shorter than a step (4.23 .. 4.26).
fn awkward_pwc() -> Pwc {
    Pwc::new(
        vec![0.73, 2.0, 3.0 + 1e-12, 4.23, 4.26],
        vec![
            vec![0.4, -0.3],
            vec![-1.0, 0.8],
            vec![0.2, 0.9],
            vec![1.0, -1.0],
            vec![-0.6, 0.1],
            vec![0.3, 0.5],
        ],
        5.05,
    )
    .unwrap()
}

fn final_state_by_simulation(sys: &Linear, x0: &[f64], pwc: &Pwc) -> DVector<f64> {
    let names = vec!["u1".to_string(), "u2".to_string()];
    let tr = simulate(
        sys,
        x0,
        &pwc.to_signal(&names),
        pwc.horizon,
        Method::Rk4 { step_s: STEP_S },
    )
    .unwrap();
    DVector::from_column_slice(tr.final_state())
}

#[test]
fn lti_sensitivities_equal_the_general_path_and_the_discrete_map() {
    let sys = random_linear(7);
    let x0: Vec<f64> = (0..7).map(|i| 0.1 * i as f64 - 0.3).collect();
    let pwc = awkward_pwc();
    let method = Method::Rk4 { step_s: STEP_S };
    let fast = final_sensitivities(&sys, &x0, &pwc, method).unwrap();
    let general = final_sensitivities(&General(sys.clone()), &x0, &pwc, method).unwrap();
    let scale = fast.x_final.norm();
    // The same discrete map: x(T) and the state at every knot and step to rounding.
    let sim = final_state_by_simulation(&sys, &x0, &pwc);
    assert!((&fast.x_final - &sim).norm() <= 1e-12 * scale);
    assert!((&fast.x_final - &general.x_final).norm() <= 1e-12 * scale);
    assert_eq!(fast.x_knots.len(), general.x_knots.len());
    assert_eq!(fast.steps.len(), general.steps.len());
    for (a, b) in fast.steps.iter().zip(&general.steps) {
        assert!((a.0 - b.0).abs() <= 1e-15 * pwc.horizon);
    }
    // The value derivatives are exact for the discrete map on both paths.
    let dv = fast.d_values.norm();
    assert!(
        (&fast.d_values - &general.d_values).norm() <= 1e-11 * dv,
        "{}",
        (&fast.d_values - &general.d_values).norm()
    );
    // The time derivatives: here those of the discrete map itself (central differences of the
    // plain simulation agree to the differencing error), there the continuous ones (to the
    // integration error, O(h^4)).
    for i in 0..pwc.sigma() {
        let h = 1e-7;
        let (mut a, mut b) = (pwc.clone(), pwc.clone());
        a.switching_times[i] += h;
        b.switching_times[i] -= h;
        let fd = (final_state_by_simulation(&sys, &x0, &a)
            - final_state_by_simulation(&sys, &x0, &b))
            / (2.0 * h);
        let col = fast.d_times.column(i);
        // The knot on a grid point is a kink of the discrete map: one-sided there.
        let tol = if i == 1 || i == 2 { 1e-3 } else { 1e-7 };
        assert!(
            (&fd - col).norm() <= tol * col.norm().max(1.0),
            "time {i}: fd {fd} vs {col}"
        );
        assert!((general.d_times.column(i) - col).norm() <= 1e-2 * col.norm().max(1.0));
    }
}

#[test]
fn lti_sensitivities_of_a_large_system_match_the_general_path() {
    // 40 states: the case the fast path is for (cost O(n^2 p) per step against O(n^3)).
    let sys = random_linear(40);
    let x0 = vec![0.5; 40];
    let pwc = Pwc::new(
        vec![1.3, 2.7],
        vec![vec![1.0, -0.5], vec![-1.0, 0.2], vec![0.3, 1.0]],
        4.0,
    )
    .unwrap();
    let method = Method::Rk4 { step_s: 0.05 };
    let fast = final_sensitivities(&sys, &x0, &pwc, method).unwrap();
    let general = final_sensitivities(&General(sys), &x0, &pwc, method).unwrap();
    let scale = fast.x_final.norm();
    assert!((&fast.x_final - &general.x_final).norm() <= 1e-12 * scale);
    assert!((&fast.d_values - &general.d_values).norm() <= 1e-11 * fast.d_values.norm());
    assert!((&fast.d_times - &general.d_times).norm() <= 1e-3 * fast.d_times.norm());
}
