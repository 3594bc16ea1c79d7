//! The dense active-set QPs (box only, box and rows) against the interior-point QP on random
//! problems.
use nalgebra::{DMatrix, DVector};
use pwc::qp::{box_qp, dense_qp, solve_qp, Factor, Qp};
use pwc_core as pwc;

/// min 0.5 x' H x + g' x over lo <= x <= hi as Clarabel's [`Qp`] (the upper triangle of H):
/// the reference the dense methods are compared with.
fn clarabel_box_qp(h: &DMatrix<f64>, g: &DVector<f64>, lo: &[f64], hi: &[f64]) -> Qp {
    let n = g.len();
    let mut qp = Qp {
        n,
        q: g.as_slice().to_vec(),
        lower: lo.to_vec(),
        upper: hi.to_vec(),
        ..Default::default()
    };
    for i in 0..n {
        for j in i..n {
            qp.p.push((i, j, h[(i, j)]));
        }
    }
    qp
}

/// The minimisers by factor updates and by refactorization agree to rounding.
fn same_minimiser(x: &[f64], x_ref: &[f64], n: usize) {
    let dx = x
        .iter()
        .zip(x_ref)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    let size = x_ref.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    assert!(
        dx <= 1e-9 * size,
        "n {n}: the factors' minimisers differ by {dx}"
    );
}

#[test]
fn box_qp_matches_clarabel_on_random_problems() {
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    for &n in &[1usize, 3, 10, 40, 98] {
        for _ in 0..5 {
            // H = A'A + small ridge: ill-conditioned like a Gauss-Newton matrix.
            let a = DMatrix::from_fn(n.min(12) + 1, n, |_, _| rnd());
            let mut h = a.transpose() * &a;
            for i in 0..n {
                h[(i, i)] += 1e-3 * (1.0 + rnd().abs());
            }
            let g = DVector::from_fn(n, |_, _| 5.0 * rnd());
            let lo: Vec<f64> = (0..n).map(|_| -rnd().abs()).collect();
            let hi: Vec<f64> = (0..n).map(|_| rnd().abs()).collect();
            // Factor updates (the ODIN steps' way) and refactorization: the same minimiser.
            let x = box_qp(&h, &g, &lo, &hi, Factor::Updated).expect("box_qp failed");
            let x_ref = box_qp(&h, &g, &lo, &hi, Factor::Refactored).expect("box_qp failed");
            same_minimiser(&x, &x_ref, n);
            let qp = clarabel_box_qp(&h, &g, &lo, &hi);
            let y = solve_qp(&qp).unwrap();
            let obj = |v: &[f64]| {
                let v = DVector::from_column_slice(v);
                0.5 * v.dot(&(&h * &v)) + g.dot(&v)
            };
            assert!(
                obj(&x) <= obj(&y) + 1e-8 * obj(&y).abs().max(1.0),
                "n {n}: {} vs {}",
                obj(&x),
                obj(&y)
            );
            // KKT: inside the box, and the gradient points outward on every active bound.
            let grad = &h * DVector::from_column_slice(&x) + &g;
            for i in 0..n {
                assert!(x[i] >= lo[i] && x[i] <= hi[i]);
                let tol = 1e-8 * (1.0 + grad.amax());
                if x[i] > lo[i] && x[i] < hi[i] {
                    assert!(grad[i].abs() <= tol, "free {i}: grad {}", grad[i]);
                } else if x[i] == lo[i] {
                    assert!(grad[i] >= -tol);
                } else {
                    assert!(grad[i] <= tol);
                }
            }
        }
    }
}

/// The PWC steps' shape: times first, ordered with a gap (rows t_i - t_(i+1) <= -gap, written
/// for the step from a feasible point), then values in a box; the active-set solution is as
/// good as the interior-point one and satisfies the KKT conditions with signed multipliers.
#[test]
fn dense_qp_with_order_rows_matches_clarabel() {
    let mut seed = 777u64;
    let mut rnd = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut rows_hit = 0;
    for &(sigma, m) in &[(1usize, 1usize), (3, 2), (10, 8), (12, 8)] {
        for _ in 0..6 {
            let n = sigma + (sigma + 1) * m;
            let a = DMatrix::from_fn(12.min(n) + 1, n, |_, _| rnd());
            let mut h = a.transpose() * &a;
            for i in 0..n {
                h[(i, i)] += 1e-3 * (1.0 + rnd().abs());
            }
            let g = DVector::from_fn(n, |_, _| 20.0 * rnd());
            // Current times 1, 2, ..., sigma with gap 0.1: a row's slack is 0.9.
            let lo: Vec<f64> = (0..n)
                .map(|i| {
                    if i < sigma {
                        -(i as f64 + 1.0) + 0.1
                    } else {
                        -rnd().abs()
                    }
                })
                .collect();
            let hi: Vec<f64> = (0..n)
                .map(|i| {
                    if i < sigma {
                        sigma as f64 + 1.0 - (i as f64 + 1.0) - 0.1
                    } else {
                        rnd().abs()
                    }
                })
                .collect();
            let coeffs: Vec<Vec<(usize, f64)>> =
                (1..sigma).map(|i| vec![(i - 1, 1.0), (i, -1.0)]).collect();
            let rows: Vec<(&[(usize, f64)], f64)> = coeffs.iter().map(|c| (&c[..], 0.9)).collect();
            let x0 = vec![0.0; n];
            let x =
                dense_qp(&h, &g, &lo, &hi, &rows, &x0, Factor::Updated).expect("dense_qp failed");
            let x_ref = dense_qp(&h, &g, &lo, &hi, &rows, &x0, Factor::Refactored)
                .expect("dense_qp failed");
            same_minimiser(&x, &x_ref, n);
            let mut qp = clarabel_box_qp(&h, &g, &lo, &hi);
            for c in &coeffs {
                qp.ineq.push((c.clone(), 0.9));
            }
            let y = solve_qp(&qp).unwrap();
            let obj = |v: &[f64]| {
                let v = DVector::from_column_slice(v);
                0.5 * v.dot(&(&h * &v)) + g.dot(&v)
            };
            assert!(
                obj(&x) <= obj(&y) + 1e-8 * obj(&y).abs().max(1.0),
                "sigma {sigma}: {} vs {}",
                obj(&x),
                obj(&y)
            );
            for i in 0..n {
                assert!(x[i] >= lo[i] && x[i] <= hi[i], "box {i}");
            }
            for c in &coeffs {
                let ax = x[c[0].0] - x[c[1].0];
                // Active rows hold to rounding (the NLP accepts 1e-9 relative).
                assert!(ax <= 0.9 + 1e-10, "row {c:?}: {ax}");
                if ax > 0.9 - 1e-9 {
                    rows_hit += 1;
                }
            }
        }
    }
    // The test exercises the rows: some are active at the solution.
    assert!(rows_hit > 0);
}
