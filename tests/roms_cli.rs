//! ROMS native currents from the command line: a float held at constant depth in the shipped
//! Nordic-4km crop (one file, per-day NetCDF-3 files through a glob, a separate grid file), its
//! trajectory.nc read back, and every bad input of the ROMS reader as a clear exit 2.

use std::path::{Path, PathBuf};
use std::process::Output;

#[path = "../crates/pwc-ocean/tests/common/nc3.rs"]
mod nc3;
use nc3::{write_nc3, write_nc3_with, Edit};

const NORDIC: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/ocean/Nordic4km_crop_2to4Feb_2016.nc"
);

mod common;
use common::{bin, stderr};

fn scratch(name: &str) -> common::Scratch {
    common::scratch_in("roms-cli", name)
}

/// A float problem on `currents` (a TOML value) with an optional grid file, 24 h from
/// 2016-02-02T12:00Z, and a control CSV holding 50 m then 200 m.
fn setup(d: &Path, currents: &str, grid: Option<&str>) -> (PathBuf, PathBuf) {
    let grid = grid.map_or(String::new(), |g| format!("grid = \"{g}\"\n"));
    let p = d.join("p.toml");
    std::fs::write(
        &p,
        format!(
            "[model]\nkind = \"float\"\ncurrents = {currents}\n{grid}\n[problem]\nstart = [10.637, 68.746]\nstart_time = \"2016-02-02T12:00:00Z\"\ngoal = [10.9, 68.85]\nhorizon = \"24h\"\n\n[control]\nlower = [0.0]\nupper = [1000.0]\n"
        ),
    )
    .unwrap();
    let c = d.join("c.csv");
    std::fs::write(&c, "t,depth\n0,50\n43200,200\n86400,200\n").unwrap();
    (p, c)
}

fn simulate(p: &Path, c: &Path, out: &Path) -> Output {
    bin()
        .args([
            "simulate",
            p.to_str().unwrap(),
            "--control",
            c.to_str().unwrap(),
        ])
        .args(["--out", out.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap()
}

/// Reads trajectory.nc: (lon, lat, depth, time) of its first trajectory, and its attributes.
fn read_nc(out: &Path) -> (Vec<[f64; 4]>, String) {
    let nc = netcdf_reader::NcFile::open(out.join("trajectory.nc")).unwrap();
    let col = |n: &str| -> Vec<f64> {
        nc.read_variable_as_f64(n)
            .unwrap()
            .iter()
            .copied()
            .collect()
    };
    let (lon, lat, depth, t) = (col("lon"), col("lat"), col("depth"), col("time"));
    let ft = nc
        .global_attribute("featureType")
        .unwrap()
        .value
        .as_string()
        .unwrap();
    let rows = (0..lon.len())
        .filter(|&k| lon[k] != -9999.0)
        .map(|k| [lon[k], lat[k], depth[k], t[k]])
        .collect();
    (rows, ft)
}

#[test]
fn roms_float_simulates_and_writes_trajectory_nc() {
    let d = scratch("ok");
    let (p, c) = setup(&d, &format!("\"{NORDIC}\""), None);
    let out = d.join("one");
    let o = simulate(&p, &c, &out);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(out.join("report.json").exists());
    let (rows, ft) = read_nc(&out);
    assert_eq!(ft, "trajectory");
    assert_eq!(rows[0][0], 10.637);
    assert_eq!(rows[0][3], 1_454_414_400.0);
    // The same track as trajectory.csv (lon, lat columns), depth from the control.
    let csv = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    let last: Vec<f64> = csv
        .lines()
        .last()
        .unwrap()
        .split(',')
        .map(|x| x.parse().unwrap())
        .collect();
    let end = rows.last().unwrap();
    assert!((end[0] - last[1]).abs() < 1e-12 && (end[1] - last[2]).abs() < 1e-12);
    assert_eq!(end[2], 200.0);
    assert_eq!(end[3], 1_454_414_400.0 + 86_400.0);
    assert!(end[0] > 10.8, "drifted east: {end:?}");

    // Per-day NetCDF-3 files through a glob, history without its grid and a grid file.
    for k in 0..3 {
        write_nc3_with(
            Path::new(NORDIC),
            k..k + 1,
            &d.join(format!("day{k}.nc")),
            0.0,
            &Edit {
                drop: &[
                    "lon_rho", "lat_rho", "h", "angle", "mask_rho", "mask_u", "mask_v",
                ],
                ..Edit::default()
            },
        );
    }
    write_nc3_with(
        Path::new(NORDIC),
        0..1,
        &d.join("grid.nc"),
        0.0,
        &Edit {
            keep_only: &[
                "lon_rho", "lat_rho", "h", "angle", "mask_rho", "mask_u", "mask_v",
            ],
            ..Edit::default()
        },
    );
    let (p, c) = setup(&d, "\"day*.nc\"", Some("grid.nc"));
    let split = d.join("split");
    let o = simulate(&p, &c, &split);
    assert!(o.status.success(), "{}", stderr(&o));
    let (rows_split, _) = read_nc(&split);
    assert_eq!(
        rows_split, rows,
        "per-day files + grid file = the single file"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// `simulate` on the files made by `make` in a scratch folder: exit 2, a message with every
/// needle, no report.
fn bad(name: &str, make: impl Fn(&Path) -> (String, Option<String>), needles: &[&str]) {
    let d = scratch(name);
    let (currents, grid) = make(&d);
    let (p, c) = setup(&d, &currents, grid.as_deref());
    let out = d.join("out");
    let o = simulate(&p, &c, &out);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{name}: {e}");
    for n in needles {
        assert!(e.contains(n), "{name}: '{n}' not in {e}");
    }
    assert!(!out.join("report.json").exists(), "{name}: report left");
    std::fs::remove_dir_all(&d).unwrap();
}

fn one(d: &Path, file: &str, edit: Edit) -> String {
    write_nc3_with(Path::new(NORDIC), 0..3, &d.join(file), 0.0, &edit);
    format!("\"{file}\"")
}

#[test]
fn roms_bad_inputs_exit_2_with_clear_messages() {
    bad(
        "grids",
        |d| {
            write_nc3(Path::new(NORDIC), 0..1, &d.join("a.nc"), 0.0);
            write_nc3_with(
                Path::new(NORDIC),
                1..3,
                &d.join("b.nc"),
                0.0,
                &Edit {
                    shift: &[("lon_rho", 40.0)],
                    ..Edit::default()
                },
            );
            ("[\"a.nc\", \"b.nc\"]".into(), None)
        },
        &["b.nc", "different grid", "model.currents"],
    );
    let no_grid = Edit {
        drop: &[
            "lon_rho", "lat_rho", "h", "angle", "mask_rho", "mask_u", "mask_v",
        ],
        ..Edit::default()
    };
    bad(
        "no-grid",
        |d| (one(d, "h.nc", Edit { ..no_grid }), None),
        &["model.grid", "h.nc"],
    );
    bad(
        "missing-grid-file",
        |d| {
            (
                one(d, "h.nc", Edit { ..no_grid }),
                Some("nothere.nc".into()),
            )
        },
        &["nothere.nc"],
    );
    bad(
        "mismatched-grid-file",
        |d| {
            // The grid of another model: a NetCDF file without lon_rho.
            std::fs::copy(
                concat!(
                    env!("CARGO_MANIFEST_DIR"),
                    "/assets/ocean/Arctic20_1to5Feb_2016.nc"
                ),
                d.join("g.nc"),
            )
            .unwrap();
            (one(d, "h.nc", Edit { ..no_grid }), Some("g.nc".into()))
        },
        &["model.grid", "g.nc", "lon_rho"],
    );
    bad(
        "gap",
        |d| {
            write_nc3(Path::new(NORDIC), 0..2, &d.join("a.nc"), 0.0);
            write_nc3(Path::new(NORDIC), 2..3, &d.join("b.nc"), 86_400.0);
            ("\"?.nc\"".into(), None)
        },
        &["time gap", "a.nc", "b.nc", "2016-02-03T12:00:00Z"],
    );
    bad(
        "overlap",
        |d| {
            write_nc3(Path::new(NORDIC), 0..2, &d.join("a.nc"), 0.0);
            write_nc3(Path::new(NORDIC), 1..3, &d.join("b.nc"), 0.0);
            ("[\"b.nc\", \"a.nc\"]".into(), None)
        },
        &["overlap", "a.nc", "b.nc"],
    );
    bad(
        "no-angle",
        |d| {
            (
                one(
                    d,
                    "h.nc",
                    Edit {
                        drop: &["angle"],
                        ..Edit::default()
                    },
                ),
                None,
            )
        },
        &["angle", "h.nc"],
    );
    bad(
        "no-s-terms",
        |d| {
            (
                one(
                    d,
                    "h.nc",
                    Edit {
                        drop: &["Cs_r", "hc"],
                        ..Edit::default()
                    },
                ),
                None,
            )
        },
        &["Cs_r", "s-level"],
    );
    bad(
        "truncated",
        |d| {
            write_nc3(Path::new(NORDIC), 0..3, &d.join("full.nc"), 0.0);
            let b = std::fs::read(d.join("full.nc")).unwrap();
            std::fs::write(d.join("cut.nc"), &b[..b.len() / 2]).unwrap();
            ("\"cut.nc\"".into(), None)
        },
        &["cut.nc", "truncated"],
    );
    bad(
        "truncated-nc4",
        |d| {
            let b = std::fs::read(NORDIC).unwrap();
            std::fs::write(d.join("cut4.nc"), &b[..b.len() * 2 / 3]).unwrap();
            ("\"cut4.nc\"".into(), None)
        },
        &["cut4.nc"],
    );
}
