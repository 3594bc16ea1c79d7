//! Tests of the ocean currents (crates/pwc-ocean/src/currents.rs), the float model (crates/pwc-ocean/src/float.rs, eqs. 21-22)
//! (the planner: tests/planner.rs), on the shipped MET Norway file and on small
//! NetCDF-3 files written with tests/common/cdf.rs.

use pwc::assets::ARCTIC20_BYTES;
use pwc::error::Error;
use pwc::integrate::{simulate, Method};
use pwc::models::float::Float;
use pwc::ocean::*;
use pwc::planner::*;
use pwc::signal::Signal;
use pwc::system::{eval, jacobians};

mod common;
use common::cdf::*;

fn arctic() -> OceanModel {
    pwc::assets::arctic20().expect("the shipped file reads")
}

// ---------------------------------------------------------------------------------------------

#[test]
fn interpolation_is_exact_on_a_linear_field() {
    let m = OceanModel::from_bytes(
        &linear_file(false, true),
        "linear.nc",
        &VariableNames::default(),
    )
    .unwrap();
    assert_eq!(m.grid_kind(), GridKind::LonLat);
    assert_eq!(
        m.times()[1],
        EPOCH + 6.0 * 3600.0,
        "CF units 'hours since' parsed"
    );
    let mut s = 0.123f64;
    let mut rnd = || {
        s = (s * 9301.0 + 49297.0) % 233280.0;
        s / 233280.0
    };
    for _ in 0..200 {
        let (lon, lat, z, t) = (
            10.0 + rnd(),
            68.0 + 1.5 * rnd(),
            100.0 * rnd(),
            EPOCH + 86_400.0 * rnd(),
        );
        let w = m.velocity([lon, lat], z, t).unwrap();
        assert!(
            (w[0] - lin_u(lon, lat, z, t)).abs() < 1e-12,
            "u at {lon} {lat} {z} {t}: {} vs {}",
            w[0],
            lin_u(lon, lat, z, t)
        );
        assert!(
            (w[1] - lin_v(lon, lat, z, t)).abs() < 1e-4,
            "v (int16, scale 1e-4) at {lon} {lat} {z} {t}"
        );
    }
    // Exact derivative in depth through the dual numbers: du/dz = 0.001 (m/s per m).
    let zd = num_dual::Dual64::new(37.0, 1.0);
    let w = m
        .velocity(
            [num_dual::Dual64::from(10.3), num_dual::Dual64::from(68.7)],
            zd,
            EPOCH + 1000.0,
        )
        .unwrap();
    assert!(
        (w[0].eps - 0.001).abs() < 1e-12 && (w[1].eps + 0.0005).abs() < 1e-6,
        "{:?}",
        w
    );
    // Outside the depth range, the grid or the time span: an error, never an extrapolation.
    assert!(matches!(
        m.velocity([10.3, 68.7], 101.0, EPOCH),
        Err(Error::Model(_))
    ));
    assert!(matches!(
        m.velocity([11.01, 68.7], 5.0, EPOCH),
        Err(Error::Model(_))
    ));
    assert!(matches!(
        m.velocity([10.3, 68.7], 5.0, EPOCH + 25.0 * 3600.0),
        Err(Error::Model(_))
    ));
}

#[test]
fn analytic_sheared_current_turns_with_depth() {
    let c = ShearedCurrent::default();
    let w0 = c.velocity([0.0f64, 0.0], 0.0, c.t0).unwrap();
    let w1 = c.velocity([0.0f64, 0.0], 1000.0, c.t0).unwrap();
    assert!(
        (w0[0] - 0.25).abs() < 1e-12 && w0[1].abs() < 1e-12,
        "{w0:?}"
    );
    assert!(
        w1[0] < 0.0 && w1[1].abs() < 1e-9,
        "half a turn at 1000 m: {w1:?}"
    );
    assert!(c.velocity([0.0f64, 0.0], 2500.0, c.t0).is_err());
    // The float integrates it exactly: held at 0 m for 1 h it moves 0.25 * 3600 m along x.
    let f = Float::new(c, ShearedCurrent::default().t0).unwrap();
    let s = Signal::new(vec!["depth".into()], vec![0.0, 3600.0], vec![vec![0.0]]).unwrap();
    let tr = simulate(&f, &[0.0, 0.0], &s, 3600.0, Method::Rk4 { step_s: 600.0 }).unwrap();
    assert!((tr.final_state()[0] - 900.0).abs() < 1e-9 && tr.final_state()[1].abs() < 1e-9);
}

#[test]
fn fill_values_give_an_error_naming_position_depth_and_time() {
    let m = OceanModel::from_bytes(
        &linear_file(true, true),
        "holes.nc",
        &VariableNames::default(),
    )
    .unwrap();
    // Far from the hole: fine.
    assert!(m.velocity([10.2, 68.2], 50.0, EPOCH + 3600.0).is_ok());
    // Shallow near the hole: the cell above 10 m is complete.
    assert!(m.velocity([10.8, 69.3], 5.0, EPOCH + 3600.0).is_ok());
    // A cell with the hole as a corner.
    let err = m.velocity([10.8, 69.3], 50.0, EPOCH + 3600.0).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, Error::Model(_)), "{msg}");
    for part in [
        "lon 10.8000 E",
        "lat 69.3000 N",
        "depth 50.0 m",
        "2016-02-01T13:00:00Z",
    ] {
        assert!(msg.contains(part), "'{part}' missing in: {msg}");
    }
    assert_eq!(m.deepest_valid_depth([10.8, 69.3]).unwrap(), 10.0);
    assert_eq!(m.deepest_valid_depth([10.2, 68.2]).unwrap(), 100.0);
}

#[test]
fn cf_time_units_and_iso_times() {
    assert_eq!(
        parse_cf_time_units("seconds since 1970-01-01 00:00:00").unwrap(),
        (1.0, 0.0)
    );
    assert_eq!(
        parse_cf_time_units("days since 2016-02-01T12:00:00Z").unwrap(),
        (86_400.0, EPOCH)
    );
    assert_eq!(
        parse_cf_time_units("hours since 2016-2-1 12:00").unwrap(),
        (3600.0, EPOCH)
    );
    assert_eq!(
        parse_cf_time_units("minutes since 2016-02-01 13:00:00 +01:00").unwrap(),
        (60.0, EPOCH)
    );
    assert_eq!(
        parse_cf_time_units("seconds since 2016-02-01").unwrap().1,
        EPOCH - 43_200.0
    );
    assert_eq!(
        parse_cf_time_units("seconds since 2016-02-01 12:00:00 00:00")
            .unwrap()
            .1,
        EPOCH
    );
    assert!(parse_cf_time_units("months since 2016-02-01").is_err());
    assert!(parse_cf_time_units("seconds after 2016-02-01").is_err());
    assert!(parse_cf_time_units("seconds since 2016-13-01").is_err());
    assert_eq!(parse_utc("2016-02-01T12:00:00Z").unwrap(), EPOCH);
    assert!(parse_utc("2016-02-01T25:00:00Z").is_err());
    assert_eq!(
        format_utc(EPOCH + 86_400.0 * 3.0 + 61.0),
        "2016-02-04T12:01:01Z"
    );
    // The shipped file: 5 daily times from 2016-02-01 12:00 UTC.
    let m = arctic();
    assert_eq!(m.times().len(), 5);
    assert_eq!(m.time_span(), (EPOCH, EPOCH + 4.0 * 86_400.0));
}

#[test]
fn lonlat_and_grid_xy_round_trip_on_the_real_grid() {
    let m = arctic();
    let mut worst: f64 = 0.0;
    for i in 0..12 {
        for j in 0..12 {
            let ll = [0.0 + 3.0 * i as f64, 66.0 + 1.0 * j as f64];
            let Ok(p) = m.lonlat_to_grid(ll) else {
                continue;
            };
            let back = m.grid_to_lonlat(p).unwrap();
            worst = worst.max(haversine_m(ll, back));
            let p2 = m.lonlat_to_grid(back).unwrap();
            worst = worst.max(((p2[0] - p[0]).powi(2) + (p2[1] - p[1]).powi(2)).sqrt());
        }
    }
    assert!(worst < 1.0, "round trip error {worst} m");
    // Grid nodes map to their own lon/lat, and grid X/Y are metres (20 km spacing).
    let (x, y) = (m.x_axis(), m.y_axis());
    assert!((x[1] - x[0] - 20_000.0).abs() < 1.0 && (y[1] - y[0] - 20_000.0).abs() < 1.0);
    let start = m.lonlat_to_grid([10.637, 68.746]).unwrap();
    let ll = m.grid_to_lonlat(start).unwrap();
    assert!(haversine_m(ll, [10.637, 68.746]) < 0.01);
    assert!(m.lonlat_to_grid([10.0, 60.0]).is_err(), "south of the grid");
}

fn held(m: &OceanModel, depth: f64, hours: f64) -> pwc::Result<[f64; 2]> {
    let f = Float::new(m.clone(), EPOCH).unwrap();
    let x0 = f.state_of_lonlat([10.637, 68.746]).unwrap();
    let s = Signal::new(
        vec!["depth".into()],
        vec![0.0, hours * 3600.0],
        vec![vec![depth]],
    )
    .unwrap();
    let tr = simulate(&f, &x0, &s, hours * 3600.0, Method::Rk4 { step_s: 600.0 })?;
    Ok([
        (tr.final_state()[0] - x0[0]) / 1e3,
        (tr.final_state()[1] - x0[1]) / 1e3,
    ])
}

#[test]
fn readme_drift_check_on_the_real_file() {
    let m = arctic();
    for (z, want) in [
        (0.0, [34.0, 50.0]),
        (150.0, [9.0, 6.0]),
        (500.0, [13.0, -23.0]),
    ] {
        let d = held(&m, z, 72.0).unwrap();
        assert!(
            (d[0] - want[0]).abs() < 1.5 && (d[1] - want[1]).abs() < 1.5,
            "held at {z} m: drift {d:?} km, README says {want:?}"
        );
    }
}

/// The spec's claim, for the depths the planner uses (model levels and midpoints). Note: with depth
/// interpolated linearly, a constant 138 m (between the 100 m and 150 m levels) ends 1.73 km from
/// the goal, so the claim does not hold for every real depth.
#[test]
fn single_model_depths_miss_the_default_goal_by_6_km_or_more() {
    let m = arctic();
    let f = Float::new(m.clone(), EPOCH).unwrap();
    let x0 = f.state_of_lonlat([10.637, 68.746]).unwrap();
    let sc = FloatScenario::default();
    let mut best = f64::INFINITY;
    for z in candidate_depths(&m.depth_levels(), 0.0, 2000.0) {
        let s = Signal::new(vec!["depth".into()], vec![0.0, sc.horizon_s], vec![vec![z]]).unwrap();
        if let Ok(tr) = simulate(&f, &x0, &s, sc.horizon_s, Method::Rk4 { step_s: 600.0 }) {
            best = best.min(f.miss_m(tr.final_state(), sc.goal_lonlat).unwrap());
        }
    }
    assert!(
        best >= 6000.0 && best.is_finite(),
        "best single-depth miss {best} m"
    );
}

#[test]
fn a_file_without_u_names_the_missing_variable() {
    let err = OceanModel::from_bytes(
        &linear_file(false, false),
        "no_u.nc",
        &VariableNames::default(),
    )
    .unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("model.u") && msg.contains("no_u.nc") && msg.contains("eastward"),
        "{msg}"
    );
    // An explicit name that is not in the file is named too.
    let names = VariableNames {
        v: Some("vvel".into()),
        ..Default::default()
    };
    let msg = OceanModel::from_bytes(&linear_file(false, true), "f.nc", &names)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("model.v") && msg.contains("vvel"), "{msg}");
    // ... and explicit names that are there work.
    let names = VariableNames {
        u: Some("uo".into()),
        v: Some("vo".into()),
        time: Some("time".into()),
        ..Default::default()
    };
    assert!(OceanModel::from_bytes(&linear_file(false, true), "f.nc", &names).is_ok());
}

#[test]
fn a_truncated_file_gives_an_error_not_a_panic() {
    let path = std::env::temp_dir().join(format!("pwc_truncated_{}.nc", std::process::id()));
    std::fs::write(&path, &ARCTIC20_BYTES[..1000]).unwrap();
    let r = OceanModel::open(&path, &VariableNames::default());
    std::fs::remove_file(&path).ok();
    let msg = r.unwrap_err().to_string();
    assert!(msg.contains("pwc_truncated"), "{msg}");
    for n in [
        0,
        3,
        4,
        100,
        6448,
        500_000,
        2_000_000,
        ARCTIC20_BYTES.len() - 100,
    ] {
        assert!(
            OceanModel::from_bytes(&ARCTIC20_BYTES[..n], "cut.nc", &VariableNames::default())
                .is_err(),
            "{n} bytes"
        );
    }
    let missing = OceanModel::open(
        std::path::Path::new("/nonexistent/currents.nc"),
        &VariableNames::default(),
    );
    assert!(matches!(missing, Err(Error::Io { .. })));
}

fn check_jacobians<C: CurrentField>(f: &Float<C>, x: &[f64], z: f64, t: f64, hx: f64) {
    let (fx, a, b) = jacobians(f, x, &[z], t).unwrap();
    let f0 = eval(f, x, &[z], t).unwrap();
    assert!((fx[0] - f0[0]).abs() < 1e-15);
    for j in 0..3 {
        let h = if j < 2 { hx } else { 0.01 };
        let (mut xp, mut xm, mut zp, mut zm) = (x.to_vec(), x.to_vec(), z, z);
        if j < 2 {
            xp[j] += h;
            xm[j] -= h;
        } else {
            zp += h;
            zm -= h;
        }
        let fp = eval(f, &xp, &[zp], t).unwrap();
        let fm = eval(f, &xm, &[zm], t).unwrap();
        for i in 0..2 {
            let fd = (fp[i] - fm[i]) / (2.0 * h);
            let ad = if j < 2 { a[(i, j)] } else { b[(i, 0)] };
            assert!(
                (fd - ad).abs() <= 1e-7 * ad.abs().max(1e-6),
                "dF{i}/d{j} at {x:?}, z {z}: dual {ad}, finite difference {fd}"
            );
        }
    }
}

#[test]
fn float_jacobians_match_finite_differences() {
    let m = arctic();
    let f = Float::new(m.clone(), EPOCH).unwrap();
    let x0 = f.state_of_lonlat([10.637, 68.746]).unwrap();
    for (dx, dy, z, t) in [
        (0.0, 0.0, 37.0, 5000.0),
        (3000.0, -7000.0, 420.0, 90_000.0),
        (12_000.0, 21_000.0, 1234.0, 200_000.0),
    ] {
        check_jacobians(&f, &[x0[0] + dx, x0[1] + dy], z, t, 1.0);
    }
    let b = jacobians(&f, &x0, &[37.0], 5000.0).unwrap().2;
    assert!(b[(0, 0)].abs() > 1e-6, "the current depends on depth: {b}");
    // On a lon/lat grid (deg/s, with the cos(lat) factor).
    let ll = OceanModel::from_bytes(
        &linear_file(false, true),
        "linear.nc",
        &VariableNames::default(),
    )
    .unwrap();
    let f = Float::new(ll, EPOCH).unwrap();
    check_jacobians(&f, &[10.3, 68.7], 42.0, 3000.0, 1e-5);
    // Analytic current.
    let c = ShearedCurrent::default();
    let f = Float::new(c.clone(), c.t0).unwrap();
    check_jacobians(&f, &[100.0, -50.0], 700.0, 10.0, 1.0);
}

#[test]
fn grid_axes_match_the_readme_rotation() {
    // README: east = u cos(theta) - v sin(theta), north = u sin(theta) + v cos(theta), theta = 58 deg - lon.
    let m = arctic();
    for ll in [[10.637, 68.746], [0.0, 72.0], [20.0, 76.0]] {
        let p = m.lonlat_to_grid(ll).unwrap();
        let th = (58.0 - ll[0]).to_radians();
        for w in [[1.0, 0.0], [0.0, 1.0], [0.3, -0.2]] {
            let en = m.grid_to_east_north(p, w);
            let want = [
                w[0] * th.cos() - w[1] * th.sin(),
                w[0] * th.sin() + w[1] * th.cos(),
            ];
            assert!(
                (en[0] - want[0]).abs() < 0.01 && (en[1] - want[1]).abs() < 0.01,
                "at {ll:?}: {en:?} vs {want:?}"
            );
            let back = m.east_north_to_grid(p, en);
            assert!((back[0] - w[0]).abs() < 1e-12 && (back[1] - w[1]).abs() < 1e-12);
        }
    }
}

#[test]
fn durations() {
    assert_eq!(
        parse_duration_s("72h", "problem.horizon").unwrap(),
        259_200.0
    );
    assert_eq!(parse_duration_s("3600", "h").unwrap(), 3600.0);
    assert_eq!(parse_duration_s("1.5 d", "h").unwrap(), 129_600.0);
    assert_eq!(parse_duration_s("90min", "h").unwrap(), 5400.0);
    let e = parse_duration_s("72 parsecs", "problem.horizon")
        .unwrap_err()
        .to_string();
    assert!(e.contains("problem.horizon"), "{e}");
    assert!(parse_duration_s("-3h", "h").is_err());
}

#[test]
fn eastward_velocities_on_a_projected_grid_are_rotated_to_the_grid() {
    // A 4 x 4 block of the real grid around the start, written with east/north velocities.
    let m = arctic();
    let start = m.lonlat_to_grid([10.637, 68.746]).unwrap();
    let (xa, ya) = (m.x_axis(), m.y_axis());
    let i0 = xa.partition_point(|&x| x < start[0]) - 2;
    let j0 = ya.partition_point(|&y| y < start[1]) - 2;
    let (xs, ys) = (&xa[i0..i0 + 4], &ya[j0..j0 + 4]);
    let (depths, times) = ([75.0, 100.0, 150.0], &m.times()[..2]); // consecutive levels of the file
    let (mut lon, mut lat, mut u, mut v) = (vec![], vec![], vec![], vec![]);
    for &y in ys {
        for &x in xs {
            let ll = m.grid_to_lonlat([x, y]).unwrap();
            lon.push(ll[0]);
            lat.push(ll[1]);
        }
    }
    for &t in times {
        for z in depths {
            for &y in ys {
                for &x in xs {
                    let en = m.grid_to_east_north([x, y], m.velocity([x, y], z, t).unwrap());
                    u.push(en[0]);
                    v.push(en[1]);
                }
            }
        }
    }
    let km = |a: &[f64]| a.iter().map(|x| x / 1000.0).collect::<Vec<_>>();
    let t_s = times.iter().map(|t| t - EPOCH).collect::<Vec<_>>();
    let vars = vec![
        Var {
            name: "X",
            dims: vec![0],
            atts: vec![
                ("axis", Att::Text("X")),
                ("standard_name", Att::Text("projection_x_coordinate")),
                ("units", Att::Text("km")),
            ],
            data: Data::F64(km(xs)),
        },
        Var {
            name: "Y",
            dims: vec![1],
            atts: vec![
                ("axis", Att::Text("Y")),
                ("standard_name", Att::Text("projection_y_coordinate")),
                ("units", Att::Text("km")),
            ],
            data: Data::F64(km(ys)),
        },
        Var {
            name: "depth",
            dims: vec![2],
            atts: vec![("units", Att::Text("m"))],
            data: Data::F64(depths.to_vec()),
        },
        Var {
            name: "time",
            dims: vec![3],
            atts: vec![("units", Att::Text("seconds since 2016-02-01T12:00:00Z"))],
            data: Data::F64(t_s),
        },
        Var {
            name: "longitude",
            dims: vec![1, 0],
            atts: vec![("standard_name", Att::Text("longitude"))],
            data: Data::F64(lon),
        },
        Var {
            name: "latitude",
            dims: vec![1, 0],
            atts: vec![("standard_name", Att::Text("latitude"))],
            data: Data::F64(lat),
        },
        Var {
            name: "ue",
            dims: vec![3, 2, 1, 0],
            atts: vec![("standard_name", Att::Text("eastward_sea_water_velocity"))],
            data: Data::F64(u),
        },
        Var {
            name: "vn",
            dims: vec![3, 2, 1, 0],
            atts: vec![("standard_name", Att::Text("northward_sea_water_velocity"))],
            data: Data::F64(v),
        },
    ];
    let bytes = write_cdf(&[("X", 4), ("Y", 4), ("depth", 3), ("time", 2)], &vars);
    let sub = OceanModel::from_bytes(&bytes, "east.nc", &VariableNames::default()).unwrap();
    assert_eq!(sub.grid_kind(), GridKind::Projected);
    let p = [
        0.5 * (xs[1] + xs[2]) + 1234.0,
        0.5 * (ys[1] + ys[2]) - 2345.0,
    ];
    for (z, t) in [(90.0, EPOCH + 3600.0), (120.0, EPOCH + 50_000.0)] {
        let (a, b) = (m.velocity(p, z, t).unwrap(), sub.velocity(p, z, t).unwrap());
        assert!(
            (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9,
            "{a:?} vs {b:?}"
        );
    }
}

/// The same commands on another CF file: a lon/lat grid whose velocities have no standard names,
/// named in the problem file; without the names the error says which key to set.
#[test]
fn solve_on_another_current_file_named_in_the_problem_file() {
    let dir = common::scratch_in("float", "other-nc");
    std::fs::write(dir.join("other.nc"), linear_file_named(false, true, false)).unwrap();
    std::fs::write(
        dir.join("depths.csv"),
        "t,depth\n0,0\n21600,100\n43200,100\n",
    )
    .unwrap();
    let problem = |names: &str| {
        format!(
            "[model]\nkind = \"float\"\ncurrents = \"other.nc\"\n{names}\n[problem]\nstart = [10.2, 68.6]\nstart_time = \"2016-02-01T12:00:00Z\"\ngoal = [10.3, 68.7]\nhorizon = \"12h\"\nswitchings = 1\n[control]\nlower = [0.0]\nupper = [100.0]\n[reference]\ncsv = \"depths.csv\"\n"
        )
    };
    std::fs::write(
        dir.join("named.toml"),
        problem("u = \"cur_east\"\nv = \"cur_north\""),
    )
    .unwrap();
    std::fs::write(dir.join("unnamed.toml"), problem("")).unwrap();
    let out = common::bin()
        .args([
            "solve",
            dir.join("named.toml").to_str().unwrap(),
            "--json",
            "-",
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", common::stderr(&out));
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r["model"], "float");
    // The reference is itself PWC with one switching: recovered (lon/lat degrees, error in deg).
    assert!(
        r["final_error_norm"].as_f64().unwrap() < 1e-6,
        "{}",
        r["final_error_norm"]
    );
    assert!(
        (r["switching_times_s"][0].as_f64().unwrap() - 21_600.0).abs() < 1.0,
        "{}",
        r["switching_times_s"]
    );
    assert!(r["final_lonlat"].is_array() && r["miss_m"].as_f64().unwrap().is_finite());
    let out = common::bin()
        .args([
            "solve",
            dir.join("unnamed.toml").to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    let err = common::stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("model.u"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
