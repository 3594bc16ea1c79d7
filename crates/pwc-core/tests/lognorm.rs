//! Logarithmic norms (eq. 2): closed forms against hand-computed values and the limit definition.
use nalgebra::DMatrix;
use pwc::lognorm::{log_norm_quotient, Norm};
use pwc_core as pwc;

fn a() -> DMatrix<f64> {
    DMatrix::from_row_slice(3, 3, &[-2.0, 1.0, 0.5, -3.0, -1.0, 2.0, 0.0, 4.0, -5.0])
}

#[test]
fn closed_forms_match_hand_computed_values() {
    let a = a();
    // 1-norm: columns: -2 + 3 + 0 = 1; -1 + 1 + 4 = 4; -5 + 0.5 + 2 = -2.5 -> 4.
    assert!((Norm::One.log_norm(&a) - 4.0).abs() < 1e-14);
    // inf-norm: rows: -2 + 1 + 0.5 = -0.5; -1 + 3 + 2 = 4; -5 + 0 + 4 = -1 -> 4.
    assert!((Norm::Inf.log_norm(&a) - 4.0).abs() < 1e-14);
    // 2-norm of a symmetric matrix: its largest eigenvalue.
    let s = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
    assert!((Norm::Two.log_norm(&s) - 3.0).abs() < 1e-14);
    // A skew-symmetric matrix has mu_2 = 0 (rotations preserve the 2-norm).
    let k = DMatrix::from_row_slice(2, 2, &[0.0, 5.0, -5.0, 0.0]);
    assert!(Norm::Two.log_norm(&k).abs() < 1e-14);
    // Weighted: D A D^-1 for a triangular A removes the coupling as the weight ratio falls.
    let t = DMatrix::from_row_slice(2, 2, &[-1.0, 10.0, 0.0, -1.0]);
    assert!(Norm::Two.log_norm(&t) > 3.9);
    let w = Norm::Weighted2(vec![0.01, 1.0]);
    assert!(
        (w.log_norm(&t) - (-1.0 + 0.05)).abs() < 1e-12,
        "{}",
        w.log_norm(&t)
    );
}

#[test]
fn closed_forms_match_the_limit_definition() {
    let a = a();
    for norm in [
        Norm::One,
        Norm::Two,
        Norm::Inf,
        Norm::Weighted2(vec![2.0, 0.5, 1.5]),
    ] {
        let mu = norm.log_norm(&a);
        // (||I + h A|| - 1) / h decreases to mu as h -> 0+, with an O(h) gap.
        let q1 = log_norm_quotient(&norm, &a, 1e-4);
        let q2 = log_norm_quotient(&norm, &a, 1e-6);
        assert!(
            q1 >= mu - 1e-9 && q2 >= mu - 1e-9,
            "{norm:?}: {q1} {q2} vs {mu}"
        );
        assert!((q2 - mu).abs() < 1e-4, "{norm:?}: {q2} vs {mu}");
        assert!((q2 - mu).abs() <= (q1 - mu).abs() + 1e-8);
    }
}

#[test]
fn induced_norms_bound_the_vector_norms() {
    let a = a();
    let x = [0.3, -1.2, 0.7];
    for norm in [Norm::One, Norm::Two, Norm::Inf] {
        let ax: Vec<f64> = (0..3)
            .map(|i| (0..3).map(|j| a[(i, j)] * x[j]).sum())
            .collect();
        assert!(norm.vector(&ax) <= norm.matrix(&a) * norm.vector(&x) + 1e-12);
    }
    assert!(Norm::parse("3")
        .unwrap_err()
        .to_string()
        .contains("objective.norm"));
    assert_eq!(Norm::parse("inf").unwrap(), Norm::Inf);
}
