//! ROMS native currents on the shipped crop of MET Norway's Nordic-4km output
//! (`assets/ocean/Nordic4km_crop_2to4Feb_2016.nc`): values at rho points against numbers
//! computed by hand from the file, a constant-depth drift against an independent computation,
//! per-day files against the single file, and the bad inputs.
//!
//! The reference numbers were computed outside pwc (numpy, float64) from the original file:
//! unpack value = raw * scale_factor + add_offset; C-grid average u_rho = (u[j,i-1] + u[j,i]) / 2,
//! v_rho = (v[j-1,i] + v[j,i]) / 2; rotate east = u cos a - v sin a, north = u sin a + v cos a;
//! s-level height (Vtransform 2) z = zeta + (zeta + h) (hc s + h C) / (hc + h), hc = 30 m.
//! The drifts (RK4 dt = 600 s on the sphere, R = 6371 km, from 10.637 E, 68.746 N at
//! 2016-02-02T12:00Z for 48 h, land faces 0, linear in time) come from two independent numpy
//! programs: one with pwc's scheme (u, v bilinear on their own staggered points, the level
//! from the local water column), one that first averages u, v to rho points and interpolates
//! each rho column in z (bilinear over 4 columns).

use pwc_ocean::currents::{CurrentField, GridKind, OceanModel, OpenOptions, VariableNames};
use std::path::{Path, PathBuf};

mod common;
use common::nc3::write_nc3;

const NORDIC: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../assets/ocean/Nordic4km_crop_2to4Feb_2016.nc"
);
/// 2016-02-02T12:00Z, 02-03T12:00Z (UTC s since 1970).
const T0: f64 = 1_454_414_400.0;
const T1: f64 = 1_454_500_800.0;

fn nordic() -> OceanModel {
    OceanModel::open(Path::new(NORDIC), &VariableNames::default()).unwrap()
}

struct Ref {
    lon: f64,
    lat: f64,
    k: usize,
    h: f64,
    zeta: f64,
    z: f64,
    east: f64,
    north: f64,
}

/// Points A (61,58) deep basin, B (51,48) slope, C (39,78) shelf (original indices), levels 34
/// (top) and 17, at 2016-02-03T12:00Z.
const REFS: [Ref; 6] = [
    Ref {
        lon: 10.59897090991702,
        lat: 68.75841262117451,
        k: 34,
        h: 2806.9680461453945,
        zeta: -0.4839005964167882,
        z: -2.099778435174802,
        east: 0.1357259090167175,
        north: 0.05723614810614576,
    },
    Ref {
        lon: 10.59897090991702,
        lat: 68.75841262117451,
        k: 17,
        h: 2806.9680461453945,
        zeta: -0.4839005964167882,
        z: -278.3113078575031,
        east: 0.22300970418765242,
        north: 0.13254396791702644,
    },
    Ref {
        lon: 10.658516568432635,
        lat: 68.23233214346166,
        k: 34,
        h: 634.0148324482695,
        zeta: -0.04693460321686871,
        z: -0.7159418130459393,
        east: 0.5544664520996715,
        north: 0.6503677575292438,
    },
    Ref {
        lon: 10.658516568432635,
        lat: 68.23233214346166,
        k: 17,
        h: 634.0148324482695,
        zeta: -0.04693460321686871,
        z: -71.6979469787625,
        east: 0.5588550850396707,
        north: 0.6661684151227638,
    },
    Ref {
        lon: 13.653536498877676,
        lat: 68.72256025505148,
        k: 34,
        h: 100.03341878776769,
        zeta: 0.17932261327587184,
        z: -0.1840552759467805,
        east: 0.27148330981533275,
        north: 0.16365947382115958,
    },
    Ref {
        lon: 13.653536498877676,
        lat: 68.72256025505148,
        k: 17,
        h: 100.03341878776769,
        zeta: 0.17932261327587184,
        z: -18.682084273999866,
        east: 0.268621315248298,
        north: 0.17043304580914595,
    },
];

#[test]
fn roms_values_at_rho_points_match_the_hand_computation() {
    let m = nordic();
    assert_eq!(m.grid_kind(), GridKind::LonLat);
    let roms = m.as_roms().expect("read as ROMS native");
    assert_eq!(roms.s_levels().vtransform, 2);
    assert_eq!(roms.s_levels().hc, 30.0);
    assert_eq!(roms.s_levels().s.len(), 35);
    for r in &REFS {
        let ll = [r.lon, r.lat];
        // Sea floor and s-level heights.
        let h = m.sea_floor_depth_m(ll).unwrap();
        assert!((h - r.h).abs() < 1e-6, "h {h} vs {}", r.h);
        let z = roms.level_heights_m(ll, T1).unwrap();
        assert!((z[r.k] - r.z).abs() < 1e-5, "z {} vs {}", z[r.k], r.z);
        // Velocity at the level's depth below the moving surface.
        let depth = r.zeta - r.z;
        let w = m.velocity(ll, depth, T1).unwrap();
        assert!(
            (w[0] - r.east).abs() < 2e-6 && (w[1] - r.north).abs() < 2e-6,
            "({}, {}) k {}: {w:?} vs ({}, {})",
            r.lon,
            r.lat,
            r.k,
            r.east,
            r.north
        );
        assert!(!m.is_land(ll).unwrap());
    }
}

/// RK4 at a constant depth on the sphere, 48 h, dt = 600 s; returns the end (lon, lat).
fn drift(m: &impl CurrentField, start: [f64; 2], depth: f64, t0: f64, hours: f64) -> [f64; 2] {
    let k = 180.0 / std::f64::consts::PI / 6_371_000.0;
    let f = |p: [f64; 2], t: f64| {
        let w = m.velocity(p, depth, t).unwrap();
        [w[0] * k / p[1].to_radians().cos(), w[1] * k]
    };
    let (dt, n) = (600.0, (hours * 6.0) as usize);
    let mut p = start;
    for s in 0..n {
        let t = t0 + s as f64 * dt;
        let k1 = f(p, t);
        let k2 = f(
            [p[0] + 0.5 * dt * k1[0], p[1] + 0.5 * dt * k1[1]],
            t + 0.5 * dt,
        );
        let k3 = f(
            [p[0] + 0.5 * dt * k2[0], p[1] + 0.5 * dt * k2[1]],
            t + 0.5 * dt,
        );
        let k4 = f([p[0] + dt * k3[0], p[1] + dt * k3[1]], t + dt);
        for c in 0..2 {
            p[c] += dt / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
        }
    }
    p
}

#[test]
fn roms_constant_depth_drift_matches_the_independent_computations() {
    let m = nordic();
    // (depth m, end lon, end lat): [same scheme as pwc, independent numpy code on the crop],
    // [de-staggered to rho points first, on the original file].
    for (depth, native, rho) in [
        (
            0.0,
            [11.771684440331624, 69.01678102946407],
            [11.83478613975265, 69.02834183740745],
        ),
        (
            50.0,
            [11.735275765913729, 69.02552005149568],
            [11.788782044968515, 69.03375684972886],
        ),
        (
            200.0,
            [11.648441382948874, 69.00265027479358],
            [11.652525861576231, 69.00221074117582],
        ),
        (
            500.0,
            [11.535061891064844, 68.98194082756314],
            [11.530391224722345, 68.98146618799366],
        ),
    ] {
        let end = drift(&m, [10.637, 68.746], depth, T0, 48.0);
        let miss = pwc_ocean::currents::haversine_m(end, native);
        // Same interpolation: only the lon/lat -> index inverse differs (Newton on the
        // bilinear map here, a Delaunay triangulation there).
        assert!(
            miss < 50.0,
            "depth {depth} m: end {end:?}, reference {native:?}, {miss:.0} m apart"
        );
        // The other C-grid scheme averages u, v to rho points before interpolating, which
        // smooths the jet the float starts in (u 0.17 -> 0.89 m/s over 4 rows): 2.8 km apart
        // at 0 m after 57 km of drift, 0.2 km at 200 m and below.
        let miss_rho = pwc_ocean::currents::haversine_m(end, rho);
        let tol = if depth < 100.0 { 3500.0 } else { 500.0 };
        assert!(
            miss_rho < tol,
            "depth {depth} m: {miss_rho:.0} m from the rho-averaged drift"
        );
    }
}

/// A folder for the test's files, removed when the test ends.
fn tmp_dir(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pwc-roms-{name}-"))
        .tempdir()
        .unwrap()
}

#[test]
fn roms_per_day_netcdf3_files_give_the_single_file_trajectory() {
    let tmp = tmp_dir("split");
    let dir = tmp.path();
    let files: Vec<PathBuf> = (0..3)
        .map(|k| {
            let p = dir.join(format!("nordic_day{k}.nc"));
            write_nc3(Path::new(NORDIC), k..k + 1, &p, 0.0);
            p
        })
        .collect();
    // Given out of order, through a glob: sorted by time.
    let paths = pwc_ocean::currents::expand_paths(&["nordic_day*.nc".into()], &dir).unwrap();
    assert_eq!(paths.len(), 3);
    let mut shuffled = vec![files[2].clone(), files[0].clone(), files[1].clone()];
    for list in [paths, std::mem::take(&mut shuffled)] {
        let split = OceanModel::open_files(&list, &OpenOptions::default()).unwrap();
        assert_eq!(split.times(), nordic().times());
        let single = nordic();
        for depth in [0.0, 200.0] {
            let a = drift(&single, [10.637, 68.746], depth, T0, 48.0);
            let b = drift(&split, [10.637, 68.746], depth, T0, 48.0);
            assert_eq!(a, b, "depth {depth} m");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn roms_series_with_a_gap_or_an_overlap_is_refused_naming_the_files() {
    let tmp = tmp_dir("gap");
    let dir = tmp.path();
    let a = dir.join("a.nc");
    let b = dir.join("b.nc");
    let c = dir.join("c.nc");
    write_nc3(Path::new(NORDIC), 0..2, &a, 0.0);
    write_nc3(Path::new(NORDIC), 2..3, &b, 86_400.0); // 2 days after the second record
    write_nc3(Path::new(NORDIC), 1..3, &c, 0.0); // overlaps a
    let e = OceanModel::open_files(&[a.clone(), b], &OpenOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("gap") && msg.contains("a.nc") && msg.contains("b.nc"),
        "{msg}"
    );
    assert!(msg.contains("2016-02-03T12:00:00Z"), "{msg}");
    let e = OceanModel::open_files(&[a, c], &OpenOptions::default()).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("overlap") && msg.contains("c.nc"), "{msg}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn roms_read_window_reads_less_and_gives_the_same_values() {
    let whole = nordic();
    let o = OpenOptions {
        window: pwc_ocean::currents::ReadWindow {
            time_s: Some([T0, T0 + 6.0 * 3600.0]),
            lonlat_box: Some([10.3, 11.0, 68.6, 68.9]),
            margin_cells: 2,
            ..Default::default()
        },
        ..OpenOptions::default()
    };
    let part = OceanModel::open_files(&[PathBuf::from(NORDIC)], &o).unwrap();
    let (a, b) = (whole.as_roms().unwrap(), part.as_roms().unwrap());
    assert_eq!(b.times(), &whole.times()[0..2]);
    let desc = b.describe();
    assert!(
        desc.contains("ROMS C-grid") && desc.contains("georeferenced by lon_rho/lat_rho"),
        "{desc}"
    );
    let (na, nb) = (a.describe(), b.describe());
    assert_ne!(na, nb);
    for p in [[10.637, 68.746], [10.5, 68.7], [10.9, 68.85]] {
        for depth in [0.0, 100.0, 1000.0] {
            for t in [T0, T0 + 3600.0 * 5.5] {
                let wa: [f64; 2] = whole.velocity(p, depth, t).unwrap();
                let wb: [f64; 2] = part.velocity(p, depth, t).unwrap();
                assert!((wa[0] - wb[0]).abs() < 1e-12 && (wa[1] - wb[1]).abs() < 1e-12);
            }
        }
    }
    // Outside the box read: a clear error, not a wrong value.
    assert!(part.velocity([13.6, 68.7], 0.0, T0).is_err());
}

#[test]
fn roms_land_and_sea_floor() {
    let m = nordic();
    // Lofoten (Vestvagoy, about 13.8 E, 68.2 N) is land in mask_rho.
    let land = [13.8, 68.2];
    assert!(m.is_land(land).unwrap());
    let e = m.velocity(land, 0.0, T0).unwrap_err().to_string();
    assert!(e.contains("on land"), "{e}");
    // Below the sea floor on the shelf (h = 100 m at C).
    let c = [13.653536498877676, 68.72256025505148];
    let e = m.velocity(c, 150.0, T0).unwrap_err().to_string();
    assert!(e.contains("below the sea floor"), "{e}");
    let floor = m.deepest_valid_depth(c).unwrap();
    assert!((floor - 100.0).abs() < 1.0, "{floor}");
    assert!(m.velocity(c, floor, T0).is_ok());
}

#[test]
fn roms_derivatives_match_finite_differences() {
    use num_dual::Dual64;
    let m = nordic();
    let p = [10.637, 68.746];
    let (depth, t) = (37.0, T0 + 7000.0);
    let f = |q: [f64; 2], z: f64| m.velocity(q, z, t).unwrap();
    // d/dlon, d/dlat, d/ddepth by dual numbers against central differences.
    let duals = [
        (
            [Dual64::new(p[0], 1.0), Dual64::from(p[1])],
            Dual64::from(depth),
        ),
        (
            [Dual64::from(p[0]), Dual64::new(p[1], 1.0)],
            Dual64::from(depth),
        ),
        (
            [Dual64::from(p[0]), Dual64::from(p[1])],
            Dual64::new(depth, 1.0),
        ),
    ];
    let steps = [[1e-5, 0.0, 0.0], [0.0, 1e-5, 0.0], [0.0, 0.0, 1e-2]];
    for (k, ((q, z), s)) in duals.into_iter().zip(steps).enumerate() {
        let w = m.velocity(q, z, t).unwrap();
        let a = f([p[0] + s[0], p[1] + s[1]], depth + s[2]);
        let b = f([p[0] - s[0], p[1] - s[1]], depth - s[2]);
        let hh = 2.0 * (s[0] + s[1] + s[2]);
        for c in 0..2 {
            let num = (a[c] - b[c]) / hh;
            assert!(
                (w[c].eps - num).abs() < 1e-4 * num.abs().max(1e-2),
                "component {c}, variable {k}: dual {} vs difference {num}",
                w[c].eps
            );
        }
    }
}

/// A raw variable of the crop unpacked by hand (raw x scale_factor + add_offset).
fn unpacked(name: &str) -> Vec<f64> {
    let nc = netcdf_reader::NcFile::open(NORDIC).unwrap();
    let v = nc.variable(name).unwrap();
    let num = |a: &str| v.attribute(a).and_then(|a| a.value.as_f64());
    let (scale, offset) = (
        num("scale_factor").unwrap_or(1.0),
        num("add_offset").unwrap_or(0.0),
    );
    nc.read_variable_as_f64(name)
        .unwrap()
        .iter()
        .map(|r| r * scale + offset)
        .collect()
}

#[test]
fn roms_vtransform_1_levels_follow_the_g1_formula() {
    // The crop rewritten as NetCDF-3 with Vtransform = 1 (ROMS's original transform).
    let tmp = tmp_dir("vt1");
    let dir = tmp.path();
    let p = dir.join("nordic_vt1.nc");
    let edit = common::nc3::Edit {
        shift: &[("Vtransform", -1.0)],
        ..Default::default()
    };
    common::nc3::write_nc3_with(Path::new(NORDIC), 0..3, &p, 0.0, &edit);
    let m = OceanModel::open(&p, &VariableNames::default()).unwrap();
    let roms = m.as_roms().unwrap();
    assert_eq!(roms.s_levels().vtransform, 1);
    assert!(m.describe().contains("Vtransform 1"), "{}", m.describe());
    let (s, c, hc) = (unpacked("s_rho"), unpacked("Cs_r"), 30.0);
    assert_eq!(unpacked("hc"), vec![hc]);
    for r in &REFS {
        let z = roms.level_heights_m([r.lon, r.lat], T1).unwrap();
        assert_eq!(z.len(), 35);
        for k in 0..35 {
            // z = hc s + (h - hc) C + zeta (1 + (hc s + (h - hc) C) / h), with the h and zeta
            // computed by hand from the file at this rho point.
            let z0 = hc * s[k] + (r.h - hc) * c[k];
            let want = z0 + r.zeta * (1.0 + z0 / r.h);
            assert!((z[k] - want).abs() < 1e-5, "k {k}: {} vs {want}", z[k]);
        }
        // The two transforms differ in the interior (they agree at the surface and the bottom).
        let z2 = nordic()
            .as_roms()
            .unwrap()
            .level_heights_m([r.lon, r.lat], T1)
            .unwrap();
        assert!((z[10] - z2[10]).abs() > 0.01, "{} vs {}", z[10], z2[10]);
        assert!((z[34] - z2[34]).abs() < 0.5 && (z[0] - z2[0]).abs() < 0.5);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
