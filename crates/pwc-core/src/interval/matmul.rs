//! The product P J of an interval matrix P and a float matrix J (both row-major n x n) in
//! midpoint-radius form by two float matrix products (Rump, "Fast and parallel interval
//! arithmetic", BIT 39, 1999), for the backward passes of [`crate::aposteriori::propagate`]
//! over large dense models: O(n^3) per step in optimised float GEMMs instead of interval
//! operations with branches and a rounding step each (64 states: ~40x fewer instructions).
//!
//! With P in [M - R, M + R] entrywise (M = mid P, R an upper bound on its radius) and J a point
//! matrix, P J lies in [M J - R |J|, M J + R |J|] exactly. M J is computed in floating point as
//! C = fl(M J); for any order of summation (and with fused multiply-adds)
//! |C - M J| <= gamma_n |M| |J| + n eta, gamma_n = n u / (1 - n u), u = 2^-53, eta the smallest
//! subnormal (Higham, "Accuracy and Stability of Numerical Algorithms", eq. 3.13). So
//! |P J - C| <= (R + gamma_n |M|) |J| + n eta =: W |J| + n eta. W is rounded upwards entrywise
//! (W' >= W), and the float product D = fl(W' |J|) of the non-negative matrices satisfies
//! W' |J| <= (D + n eta) / (1 - gamma_n) <= D (1 + 2 gamma_n) + 2 n eta. The radius
//! up(up(D (1 + 2 gamma_n)) + 2 n MIN_POSITIVE) (every operation moved one ulp up, so each is at
//! least its exact value; MIN_POSITIVE, the smallest normal float, is 2^52 eta) therefore bounds
//! |P J - C| <= D (1 + 2 gamma_n) + 3 n eta, and the result is [down(C - rad),
//! up(C + rad)] (`interval` module doc: one ulp outwards contains round-to-nearest's result).
//!
//! Not for non-finite entries (a P with an infinite end has no midpoint form): the caller keeps
//! the entrywise product there.

use super::{down, up, Interval};
use nalgebra::DMatrix;

/// P J (row-major n x n each) in midpoint-radius form (module doc); None if some entry of P or
/// J is not finite.
pub fn interval_times_point(p: &[Interval], j: &[f64], n: usize) -> Option<Vec<Interval>> {
    if !p.iter().all(|v| v.is_finite()) || !j.iter().all(|v| v.is_finite()) {
        return None;
    }
    let nf = n as f64;
    let u = f64::EPSILON / 2.0;
    // gamma_n rounded up (n u < 1e-10 for any n a dense model has).
    let gamma = up(up(nf * u) / down(1.0 - nf * u));
    let mid: Vec<f64> = p.iter().map(|v| v.mid()).collect();
    // W = R + gamma |M| with R >= the radius of [lo, hi] about mid, every term rounded up.
    let w: Vec<f64> = p
        .iter()
        .zip(&mid)
        .map(|(v, &m)| {
            let r = up(v.hi - m).max(up(m - v.lo));
            up(r + up(gamma * m.abs()))
        })
        .collect();
    let abs_j: Vec<f64> = j.iter().map(|v| v.abs()).collect();
    // A row-major n x n buffer read column-major is the transpose: (P J)^T = J^T P^T, so the
    // column-major product of the buffers J and P is the row-major buffer of P J.
    let col = |v: &[f64]| DMatrix::from_column_slice(n, n, v);
    let c = col(j) * col(&mid);
    let d = col(&abs_j) * col(&w);
    let factor = up(1.0 + 2.0 * gamma);
    let floor = up(2.0 * nf * f64::MIN_POSITIVE);
    Some(
        c.iter()
            .zip(d.iter())
            .map(|(&c, &d)| {
                let rad = up(up(d * factor) + floor);
                Interval::new(down(c - rad), up(c + rad))
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::SplitMix;

    /// The dot product of a and b, compensated (two-product by fma, two-sum: as if computed in
    /// twice the precision, then rounded once), far closer to the exact one than the enclosure's
    /// rounding term.
    fn dot_exactish(a: &[f64], b: &[f64]) -> f64 {
        let (mut s, mut comp) = (0.0f64, 0.0f64);
        for (&x, &y) in a.iter().zip(b) {
            let p = x * y;
            let e = x.mul_add(y, -p);
            let t = s + p;
            let z = t - s;
            comp += (s - (t - z)) + (p - z) + e;
            s = t;
        }
        s + comp
    }

    fn random(n: usize, seed: u64) -> (Vec<Interval>, Vec<f64>) {
        let mut rng = SplitMix(seed);
        let mut r = || 2.0 * rng.next_f64() - 1.0;
        let p = (0..n * n)
            .map(|k| {
                let m = r() * 10f64.powi((k % 7) as i32 - 3);
                let rad = if k % 3 == 0 { 0.0 } else { 1e-9 * r().abs() };
                Interval::new(m - rad, m + rad)
            })
            .collect();
        let j = (0..n * n).map(|_| r()).collect();
        (p, j)
    }

    #[test]
    fn encloses_products_of_points_of_p() {
        for (n, seed) in [(1usize, 1u64), (5, 2), (33, 3), (64, 4)] {
            let (p, j) = random(n, seed);
            let c = interval_times_point(&p, &j, n).unwrap();
            let mut rng = SplitMix(seed + 100);
            // The corners lo, hi and random points of every entry of P.
            for trial in 0..4 {
                let pt: Vec<f64> = p
                    .iter()
                    .map(|v| match trial {
                        0 => v.lo,
                        1 => v.hi,
                        _ => v.lo + (v.hi - v.lo) * rng.next_f64(),
                    })
                    .collect();
                for i in 0..n {
                    for col in 0..n {
                        let row = &pt[i * n..(i + 1) * n];
                        let column: Vec<f64> = (0..n).map(|k| j[k * n + col]).collect();
                        let exact = dot_exactish(row, &column);
                        let e = c[i * n + col];
                        assert!(
                            e.lo <= exact && exact <= e.hi,
                            "n {n} ({i}, {col}): {exact} outside [{}, {}]",
                            e.lo,
                            e.hi
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn as_tight_as_the_entrywise_product() {
        // Against the interval loop (every product and sum rounded outwards): the radius from
        // P's own radius is the same, the rounding term within a small factor.
        let n = 40;
        let (p, j) = random(n, 7);
        let c = interval_times_point(&p, &j, n).unwrap();
        for i in 0..n {
            for col in 0..n {
                let mut s = Interval::ZERO;
                for k in 0..n {
                    s = s.add(p[i * n + k].scale(j[k * n + col]));
                }
                let (a, b) = (c[i * n + col].rad(), s.rad());
                assert!(
                    a <= 2.0 * b + 1e-300,
                    "({i}, {col}): radius {a} against {b}"
                );
            }
        }
    }

    #[test]
    fn exact_products_stay_nearly_points_and_infinite_ends_are_refused() {
        // Small integers: every product and sum is exact, the radius only the rounding term.
        let n = 3;
        let p: Vec<Interval> = (0..9).map(|k| Interval::point(k as f64)).collect();
        let j: Vec<f64> = (0..9).map(|k| (k as f64) - 4.0).collect();
        let c = interval_times_point(&p, &j, n).unwrap();
        // Row 1 of P (3, 4, 5) times column 0 of J (-4, -1, 2): -12 - 4 + 10 = -6.
        assert!(c[3].contains(-6.0) && c[3].rad() < 1e-13);
        let mut q = p.clone();
        q[4] = Interval::new(0.0, f64::INFINITY);
        assert!(interval_times_point(&q, &j, n).is_none());
    }
}
