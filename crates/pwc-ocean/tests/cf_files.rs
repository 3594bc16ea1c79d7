//! CF z-level files as users have them (issues 11, 12): a CF ensemble dimension in one file
//! (each member equal to the same field written alone), and the read window in time and space
//! (only the records and the lon/lat box the scenario needs, with the values of the whole file).
//! The files are written here as NetCDF-3 (`common::cf3`).

use pwc_ocean::currents::{CurrentField, OceanModel, OpenOptions, ReadWindow, VariableNames};
use std::path::Path;

mod common;
use common::cf3::{arctic_path, linear_uv, write_arctic_members, write_lonlat_linear};

/// A folder for the test's files, removed when the test ends (also when it fails).
fn scratch(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("pwc-cf-{name}-"))
        .tempdir()
        .unwrap()
}

fn open(path: &Path, window: ReadWindow) -> pwc_core::error::Result<OceanModel> {
    OceanModel::open_files(
        &[path.to_path_buf()],
        &OpenOptions {
            window,
            ..OpenOptions::default()
        },
    )
}

/// 2016-02-01T12:00Z .. 02-05T12:00Z, the Arctic file's span (UTC s).
const ARCTIC_T0: f64 = 1_454_328_000.0;

/// Velocities of `a` and `b` at grid points around the float scenario, 5 depths, 4 times.
fn same_field(a: &OceanModel, b: &OceanModel, scale: f64) {
    let p0 = a.lonlat_to_grid([10.637, 68.746]).unwrap();
    for (dx, dy) in [(0.0, 0.0), (15e3, -7e3), (-31e3, 22e3)] {
        let p = [p0[0] + dx, p0[1] + dy];
        for z in [0.0, 12.0, 150.0, 700.0, 1500.0] {
            for h in [0.0, 30.0, 61.5, 95.0] {
                let t = ARCTIC_T0 + 3600.0 * h;
                let (wa, wb) = (a.velocity(p, z, t).unwrap(), b.velocity(p, z, t).unwrap());
                for k in 0..2 {
                    assert!(
                        (wa[k] - scale * wb[k]).abs() <= 1e-6 * (1.0 + wa[k].abs()),
                        "at {p:?}, {z} m, +{h} h: {wa:?} vs {scale} x {wb:?}"
                    );
                }
            }
        }
    }
}

#[test]
fn members_of_a_cf_ensemble_file_equal_the_fields_written_alone() {
    let dir = scratch("ens");
    let d = dir.path();
    let factors = [1.0, 0.5, 1.5];
    let lead = d.join("ens_leading.nc");
    write_arctic_members(&lead, Some(("realization", true)), &factors);
    // A dimension named otherwise, between time and depth, found by its coordinate's
    // standard_name.
    let mid = d.join("ens_mid.nc");
    write_arctic_members(&mid, Some(("k_member", false)), &factors);
    let names = VariableNames::default();
    assert_eq!(
        OceanModel::ensemble_members(&lead, &names, None).unwrap(),
        Some(("realization".to_string(), 3))
    );
    assert_eq!(
        OceanModel::ensemble_members(&mid, &names, None).unwrap(),
        Some(("k_member".to_string(), 3))
    );
    assert_eq!(
        OceanModel::ensemble_members(&arctic_path(), &names, None).unwrap(),
        None
    );
    let member = |p: &Path, k: usize| {
        open(
            p,
            ReadWindow {
                member: k,
                ..ReadWindow::default()
            },
        )
        .unwrap()
    };
    let original = OceanModel::open(&arctic_path(), &names).unwrap();
    for (k, f) in factors.iter().enumerate() {
        let alone = d.join(format!("alone{k}.nc"));
        write_arctic_members(&alone, None, &[*f]);
        let single = OceanModel::open(&alone, &names).unwrap();
        for file in [&lead, &mid] {
            let m = member(file, k);
            same_field(&m, &single, 1.0);
            assert!(
                m.describe().contains(&format!("member {k} of 3")),
                "{}",
                m.describe()
            );
        }
        // And the written field is the shipped one times the factor (f32 rounding).
        same_field(&single, &original, *f);
    }
    // Bad input: a dimension that is not there, a member past the end.
    let e = OceanModel::ensemble_members(&lead, &names, Some("ensemble_member"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("'ensemble_member'") && e.contains("realization = 3") && e.contains("X = 91"),
        "{e}"
    );
    let e = open(
        &lead,
        ReadWindow {
            member: 3,
            ..ReadWindow::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("realization") && e.contains("3 members"), "{e}");
}

#[test]
fn a_z_level_file_is_read_only_in_the_window_with_the_values_of_the_whole_file() {
    let dir = scratch("window");
    let d = dir.path();
    let big = d.join("big_lonlat.nc");
    // 240 x 200 nodes of 0.1 deg, 4 depths, 24 hourly records: 2 x 18 MB of f32 (ten times
    // the shipped Arctic-20km file).
    write_lonlat_linear(&big, (240, 200, 4, 24), [-10.0, 13.9, 55.0, 74.9]);
    let t0 = 1_454_371_200.0; // 2016-02-02T00:00Z
    let w = ReadWindow {
        time_s: Some([t0 + 10.0 * 3600.0, t0 + 20.0 * 3600.0]),
        lonlat_box: Some([9.95, 11.05, 67.95, 69.05]),
        ..ReadWindow::default()
    };
    let m = open(&big, w).unwrap();
    // 1 deg + 3 cells each side; the records from 10 h to 20 h.
    assert_eq!(m.x_axis().len(), 11 + 6, "{:?}", m.x_axis());
    assert_eq!(m.y_axis().len(), 11 + 6);
    assert_eq!(m.times().len(), 11);
    assert!((m.x_axis()[0] - 9.7).abs() < 1e-9 && (m.y_axis()[0] - 67.7).abs() < 1e-9);
    for (lon, lat, z, h) in [
        (10.3, 68.2, 50.0, 10.5),
        (9.8, 69.25, 280.0, 19.0),
        (11.1, 67.8, 0.0, 14.25),
    ] {
        let w = m.velocity([lon, lat], z, t0 + h * 3600.0).unwrap();
        let e = linear_uv(lon, lat, z, h * 3600.0);
        for k in 0..2 {
            assert!(
                (w[k] - e[k]).abs() < 1e-6,
                "{lon} {lat} {z} {h}: {w:?} vs {e:?}"
            );
        }
    }
    // Outside the window there is no data, and the message says where.
    assert!(m.velocity([20.0, 68.5], 0.0, t0 + 12.0 * 3600.0).is_err());
    // The shipped Arctic-20km file (projected, 2-D lon/lat) read around the float scenario.
    let whole = OceanModel::open(&arctic_path(), &VariableNames::default()).unwrap();
    let cut = open(
        &arctic_path(),
        ReadWindow {
            time_s: Some([ARCTIC_T0 + 86400.0, ARCTIC_T0 + 3.0 * 86400.0]),
            lonlat_box: Some([10.0, 11.5, 68.5, 69.0]),
            ..ReadWindow::default()
        },
    )
    .unwrap();
    assert!(
        cut.x_axis().len() < 20 && cut.y_axis().len() < 20,
        "{} x {}",
        cut.x_axis().len(),
        cut.y_axis().len()
    );
    assert_eq!(cut.times().len(), 3);
    let p = whole.lonlat_to_grid([10.637, 68.746]).unwrap();
    let q = cut.lonlat_to_grid([10.637, 68.746]).unwrap();
    assert!((q[0] - p[0]).hypot(q[1] - p[1]) < 1e-6, "{q:?} vs {p:?}");
    for z in [0.0, 150.0, 1000.0] {
        for h in [24.0, 36.0, 71.0] {
            let t = ARCTIC_T0 + h * 3600.0;
            let (a, b) = (
                cut.velocity(p, z, t).unwrap(),
                whole.velocity(p, z, t).unwrap(),
            );
            assert!(
                (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12,
                "{a:?} vs {b:?}"
            );
        }
    }
}
