//! The dense active-set box QP against the interior-point QP on random problems.
use nalgebra::{DMatrix, DVector};
use pwc::qp::{box_qp, solve_qp, Qp};
use pwc_core as pwc;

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
            let x = box_qp(&h, &g, &lo, &hi).expect("box_qp failed");
            let mut qp = Qp {
                n,
                q: g.as_slice().to_vec(),
                lower: lo.clone(),
                upper: hi.clone(),
                ..Default::default()
            };
            for i in 0..n {
                for j in i..n {
                    qp.p.push((i, j, h[(i, j)]));
                }
            }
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
