//! The interval enclosure of the gridded currents (`currents/interp.rs`) and of the float's RK4
//! step over boxes: it contains every densely sampled value and derivative, and the true
//! extremum of a narrow spike (one grid node) that the samples step over; on a box inside one
//! cell it is close to the sampled range; a box touching land has no enclosure.

// Lanes, components and axes are indices into several arrays at once.
#![allow(clippy::needless_range_loop)]

use num_dual::Dual64;
use pwc_core::aposteriori::{rk4_step, step_jacobian_enclosure};
use pwc_core::interval::{Enclosure, Interval};
use pwc_core::system::System;
use pwc_ocean::currents::{CurrentField, Horizontal, ZLevelModel};
use pwc_ocean::float::Float;

const T0: f64 = 1_454_328_000.0;
const LON: [f64; 11] = [
    10.0, 10.1, 10.2, 10.3, 10.4, 10.5, 10.6, 10.7, 10.8, 10.9, 11.0,
];
const DEPTHS: [f64; 3] = [0.0, 100.0, 500.0];
/// The spike's node: lon 10.4, lat 68.6, depth 100 m.
const SPIKE: (usize, usize, usize) = (4, 6, 1);

/// A lon/lat field on 11 x 11 nodes (0.1 deg), 3 depths, 2 times one hour apart: smooth
/// background currents and, at one node, u 2 m/s above them (NaN at the nodes in `land`).
fn field(land: &[(usize, usize)]) -> ZLevelModel {
    let lat: Vec<f64> = (0..11).map(|j| 68.0 + 0.1 * j as f64).collect();
    let (mut u, mut v) = (vec![], vec![]);
    for it in 0..2 {
        for (iz, _) in DEPTHS.iter().enumerate() {
            for iy in 0..11 {
                for ix in 0..11 {
                    let wet = !land.contains(&(ix, iy));
                    let spike = if (ix, iy, iz) == SPIKE { 2.0 } else { 0.0 };
                    let base = 0.1 + 0.01 * ix as f64 - 0.02 * iz as f64 + 0.03 * it as f64;
                    u.push(if wet { base + spike } else { f64::NAN });
                    v.push(if wet {
                        -0.05 + 0.004 * (iy * ix) as f64 - 0.01 * iz as f64
                    } else {
                        f64::NAN
                    });
                }
            }
        }
    }
    let horizontal = Horizontal::LonLat {
        lon: LON.to_vec(),
        lat,
    };
    ZLevelModel::new(
        horizontal,
        DEPTHS.to_vec(),
        vec![T0, T0 + 3600.0],
        u,
        v,
        "test field",
    )
    .unwrap()
}

/// The box's enclosure with lanes d/dlon, d/dlat, d/ddepth.
fn enclose(f: &ZLevelModel, b: [Interval; 3], t: f64) -> [Enclosure<3>; 2] {
    let p = [
        Enclosure::<3>::variable(b[0], 0, Interval::ZERO),
        Enclosure::<3>::variable(b[1], 1, Interval::ZERO),
    ];
    let z = Enclosure::<3>::variable(b[2], 2, Interval::ZERO);
    f.velocity(p, z, t).unwrap()
}

/// The velocity and its three partial derivatives at a point, by dual numbers.
fn sample(f: &ZLevelModel, x: [f64; 3], t: f64) -> ([f64; 2], [[f64; 3]; 2]) {
    let mut d = [[0.0; 3]; 2];
    let mut w = [0.0; 2];
    for k in 0..3 {
        let s = |i: usize| Dual64::new(x[i], if i == k { 1.0 } else { 0.0 });
        let r = f.velocity([s(0), s(1)], s(2), t).unwrap();
        for c in 0..2 {
            w[c] = r[c].re;
            d[c][k] = r[c].eps;
        }
    }
    (w, d)
}

#[test]
fn the_field_enclosure_holds_every_sample_and_the_spike_they_miss() {
    let f = field(&[]);
    assert!(f.interval_exact());
    let t = T0 + 1234.0;
    let (lo, hi) = ([10.33, 68.55, 50.0], [10.47, 68.67, 300.0]);
    let b = [0, 1, 2].map(|i| Interval::new(lo[i], hi[i]));
    let e = enclose(&f, b, t);
    // The interpolant's largest u over the box is at the spike's node (piecewise trilinear).
    let peak = f.velocity([10.4, 68.6], 100.0, t).unwrap()[0];
    assert!(peak > 2.0, "{peak}");
    assert!(e[0].v.hi >= peak, "{:?} misses the peak {peak}", e[0].v);
    // 24 x 24 x 12 samples on a lattice that steps over the node: all inside, none near the peak.
    let mut top = f64::NEG_INFINITY;
    let n = [24, 24, 12];
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let at =
                    |a: usize, q: usize| lo[a] + (hi[a] - lo[a]) * (q as f64 + 0.5) / n[a] as f64;
                let x = [at(0, i), at(1, j), at(2, k)];
                let (w, d) = sample(&f, x, t);
                top = top.max(w[0]);
                for c in 0..2 {
                    assert!(e[c].v.contains(w[c]), "{x:?}: {} not in {:?}", w[c], e[c].v);
                    for l in 0..3 {
                        assert!(
                            e[c].d[l].contains(d[c][l]),
                            "{x:?}: d{c}/dx{l} {} not in {:?}",
                            d[c][l],
                            e[c].d[l]
                        );
                    }
                }
            }
        }
    }
    assert!(top < peak - 0.05, "the samples reach {top} of {peak}");
}

#[test]
fn inside_one_cell_the_enclosure_is_close_to_the_sampled_range() {
    let f = field(&[]);
    let t = T0 + 600.0;
    let (lo, hi) = ([10.61, 68.12, 120.0], [10.68, 68.17, 400.0]);
    let e = enclose(&f, [0, 1, 2].map(|i| Interval::new(lo[i], hi[i])), t);
    for c in 0..2 {
        let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
        for i in 0..=10 {
            for j in 0..=10 {
                for k in 0..=10 {
                    let at = |q: usize, s: usize| lo[q] + (hi[q] - lo[q]) * s as f64 / 10.0;
                    let w = f.velocity([at(0, i), at(1, j)], at(2, k), t).unwrap()[c];
                    (a, b) = (a.min(w), b.max(w));
                }
            }
        }
        let (width, sampled) = (e[c].v.hi - e[c].v.lo, b - a);
        assert!(e[c].v.lo <= a && e[c].v.hi >= b);
        assert!(
            width <= 3.0 * sampled + 1e-12,
            "component {c}: width {width} vs sampled {sampled}"
        );
    }
}

#[test]
fn the_float_step_jacobian_encloses_the_sampled_ones_and_land_has_no_enclosure() {
    let float = Float::new(field(&[]), T0).unwrap();
    assert!(float.interval_exact());
    let (t, h) = (300.0, 600.0);
    let u = [100.0];
    let b = [Interval::new(10.38, 10.43), Interval::new(68.57, 68.63)];
    let jac = step_jacobian_enclosure(&float, &b, [&u, &u, &u], t, h).unwrap();
    for i in 0..=6 {
        for j in 0..=6 {
            let x = [
                b[0].lo + (b[0].hi - b[0].lo) * i as f64 / 6.0,
                b[1].lo + (b[1].hi - b[1].lo) * j as f64 / 6.0,
            ];
            for col in 0..2 {
                let xd: Vec<Dual64> = (0..2)
                    .map(|k| Dual64::new(x[k], if k == col { 1.0 } else { 0.0 }))
                    .collect();
                let out = rk4_step(&float, &xd, [&u, &u, &u], t, h).unwrap();
                for row in 0..2 {
                    assert!(
                        jac[row * 2 + col].contains(out[row].eps),
                        "{x:?}: dPsi{row}/dx{col} {} not in {:?}",
                        out[row].eps,
                        jac[row * 2 + col]
                    );
                }
            }
        }
    }
    // A box reaching a land node (no data): an error, not a wrong enclosure.
    let wet = field(&[(7, 3)]);
    let p = [
        Enclosure::<2>::variable(Interval::new(10.52, 10.58), 0, Interval::ZERO),
        Enclosure::<2>::variable(Interval::new(68.21, 68.25), 1, Interval::ZERO),
    ];
    assert!(wet.velocity(p, Enclosure::from(50.0), T0).is_ok());
    let p = [
        Enclosure::<2>::variable(Interval::new(10.55, 10.65), 0, Interval::ZERO),
        p[1],
    ];
    assert!(wet.velocity(p, Enclosure::from(50.0), T0).is_err());
}
