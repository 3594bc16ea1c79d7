//! The current's profile at one point and time (`CurrentField::velocity_profile`, what the
//! float's eq. (19) guess scans through `System::rhs_controls`) against one `velocity` call per
//! depth: the same numbers bit for bit, and no value exactly where `velocity` fails (land, below
//! the sea floor, outside the grid, the depths or the time span), for the shipped Arctic-20km
//! model, a perturbed member of it and a small lon/lat grid with land.
mod common;

use pwc_core::system::System;
use pwc_ocean::currents::{CurrentField, Horizontal, OceanModel, VariableNames, ZLevelModel};
use pwc_ocean::float::Float;
use pwc_ocean::perturb::{ForecastError, Perturbed};

/// A reproducible sequence in [0, 1).
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Depths (m) in no order: a fine scan of [lo, hi], the model's levels, and some outside.
fn depths(levels: &[f64], rnd: &mut impl FnMut() -> f64) -> Vec<f64> {
    let (lo, hi) = (levels[0], *levels.last().unwrap());
    let mut d: Vec<f64> = (0..=120)
        .map(|k| lo + (hi - lo) * k as f64 / 120.0)
        .collect();
    d.extend_from_slice(levels);
    d.extend([lo - 1.0, hi + 1.0, f64::NAN]);
    for k in (1..d.len()).rev() {
        d.swap(k, (rnd() * (k + 1) as f64) as usize);
    }
    d
}

/// Checks the profile of `c` at (p, t) against `velocity`; (depths with a value, without).
fn check<C: CurrentField>(c: &C, p: [f64; 2], depths: &[f64], t: f64) -> (usize, usize) {
    let mut out = vec![[f64::NAN; 2]; depths.len()];
    let mut has_value = vec![true; depths.len()];
    c.velocity_profile(p, depths, t, &mut out, &mut has_value);
    let mut count = (0, 0);
    for (k, &d) in depths.iter().enumerate() {
        match c.velocity(p, d, t) {
            Ok(w) => {
                assert!(has_value[k], "no value at {p:?}, depth {d} m, t {t}");
                assert_eq!(
                    w.map(f64::to_bits),
                    out[k].map(f64::to_bits),
                    "at depth {d} m"
                );
                count.0 += 1;
            }
            Err(_) => {
                assert!(!has_value[k], "a value at {p:?}, depth {d} m, t {t}");
                count.1 += 1;
            }
        }
    }
    count
}

/// Profiles at random points of the grid's box (some on land and outside) and times (some
/// outside the span); both outcomes must occur.
fn check_field<C: CurrentField>(c: &C, x: [f64; 2], y: [f64; 2], seed: u64) {
    let mut rnd = uniform(seed);
    let levels = c.depth_levels();
    let (t0, t1) = c.time_span();
    let mut total = (0, 0);
    for _ in 0..60 {
        let p = [
            x[0] + (x[1] - x[0]) * (1.1 * rnd() - 0.05),
            y[0] + (y[1] - y[0]) * (1.1 * rnd() - 0.05),
        ];
        let t = t0 + (t1 - t0) * (1.1 * rnd() - 0.05);
        let (a, b) = check(c, p, &depths(&levels, &mut rnd), t);
        total = (total.0 + a, total.1 + b);
    }
    assert!(total.0 > 1000 && total.1 > 100, "{total:?}");
}

#[test]
fn the_profile_is_velocity_at_each_depth_bit_for_bit() {
    let ocean = OceanModel::open(&common::cf3::arctic_path(), &VariableNames::default()).unwrap();
    let (x, y) = (ocean.x_axis(), ocean.y_axis());
    let (bx, by) = ([x[0], *x.last().unwrap()], [y[0], *y.last().unwrap()]);
    check_field(&ocean, bx, by, 1);
    let error = ForecastError {
        std_m_s: 0.05,
        length_m: 20e3,
        depth_m: 300.0,
        time_s: 24.0 * 3600.0,
        modes: 16,
    };
    let member = Perturbed::new(ocean, error, 7, 68.7).unwrap();
    check_field(&member, bx, by, 2);
}

/// A lon/lat grid 4 x 3 with 3 depths and 2 times, land at node (1, 1) and the deepest level
/// missing at node (2, 0).
fn lonlat_field() -> ZLevelModel {
    let (lon, lat) = (vec![10.0, 10.5, 11.0, 11.5], vec![68.0, 68.2, 68.4]);
    let (depths, times) = (vec![0.0, 100.0, 500.0], vec![0.0, 86400.0]);
    let (mut u, mut v) = (vec![], vec![]);
    for it in 0..2 {
        for (iz, &z) in depths.iter().enumerate() {
            for j in 0..3 {
                for i in 0..4 {
                    let missing = (i, j) == (1, 1) || ((i, j) == (2, 0) && iz == 2);
                    let s = (i as f64 - 1.3 * j as f64 + 0.002 * z) * (1.0 + 0.3 * it as f64);
                    u.push(if missing { f64::NAN } else { 0.1 * s.sin() });
                    v.push(if missing { f64::NAN } else { 0.2 * s.cos() });
                }
            }
        }
    }
    ZLevelModel::new(Horizontal::LonLat { lon, lat }, depths, times, u, v, "test").unwrap()
}

#[test]
fn the_floats_drift_at_many_depths_is_its_rhs_at_each() {
    let field = lonlat_field();
    check_field(&field, [10.0, 11.5], [68.0, 68.4], 3);
    let float = Float::new(field, 0.0).unwrap();
    // The counts it gives directly are those of its names.
    assert_eq!(
        (float.n_states(), float.n_controls()),
        (float.states().len(), float.controls().len())
    );
    let mut rnd = uniform(4);
    let (mut with, mut without) = (0, 0);
    for _ in 0..40 {
        let x = [10.0 + 1.5 * rnd(), 68.0 + 0.4 * rnd()];
        let t = 86400.0 * rnd();
        let us = depths(&[0.0, 100.0, 500.0], &mut rnd);
        let mut out = vec![f64::NAN; 2 * us.len()];
        let mut has_value = vec![true; us.len()];
        float.rhs_controls(&x, &us, t, &mut out, &mut has_value);
        for (k, &u) in us.iter().enumerate() {
            let mut dx = [0.0; 2];
            match float.rhs(&x, &[u], t, &mut dx) {
                Ok(()) => {
                    assert!(has_value[k]);
                    assert_eq!(
                        dx.map(f64::to_bits),
                        [out[2 * k], out[2 * k + 1]].map(f64::to_bits)
                    );
                    with += 1;
                }
                Err(_) => {
                    assert!(!has_value[k]);
                    without += 1;
                }
            }
        }
    }
    assert!(with > 1000 && without > 100, "{with} {without}");
}
