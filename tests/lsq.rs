//! The constrained Levenberg-Marquardt solver on problems with known minima.
use nalgebra::{DMatrix, DVector};
use pwc::lsq::{solve_lsq, Bounds, LinearConstraint, LsqSettings};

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
