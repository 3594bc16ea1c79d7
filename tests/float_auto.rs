//! The float as operators fly it (issue 15): planner defaults derived from the problem, the sea
//! floor and land in the planner, `switchings = "auto"`, `[objective] target = "goal"` and the
//! report's `min_clearance_m`, `min_distance_to_land_m`, `start_time`, on a small-scale CF
//! z-level file written here (tests/common/zlevel.rs: ~800 m grid, a 2-hour drift of ~600 m).

mod common;

use common::zlevel;
use pwc::integrate::{simulate, Method};
use pwc::models::float::Float;
use pwc::ocean::{CurrentField, OceanModel, VariableNames};
use pwc::signal::Signal;
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Start (lon, lat) of the small-scale case: in deep water, south-west of the land block.
const START: [f64; 2] = [
    zlevel::LON0 + 3.2 * zlevel::DLON,
    zlevel::LAT0 + 2.5 * zlevel::DLAT,
];

/// A folder with the currents file `norkyst_like.nc`.
fn case(name: &str) -> PathBuf {
    let dir = common::scratch_in("float-auto", name);
    zlevel::write(&dir.join("norkyst_like.nc"));
    dir
}

/// Where a three-depth schedule (40 min at 0 m, 45 min at 50 m, 35 min at 100 m) ends: a goal
/// some schedule reaches; and the distance drifted along it (m).
fn reachable_goal(dir: &Path) -> ([f64; 2], f64) {
    let m = OceanModel::open(&dir.join("norkyst_like.nc"), &VariableNames::default()).unwrap();
    let f = Float::new(m, zlevel::EPOCH).unwrap();
    let u = Signal::new(
        vec!["depth".into()],
        vec![0.0, 2400.0, 5100.0, 7200.0],
        vec![vec![0.0], vec![50.0], vec![100.0]],
    )
    .unwrap();
    let tr = simulate(&f, &START, &u, 7200.0, Method::Rk4 { step_s: 60.0 }).unwrap();
    let path: f64 =
        tr.x.windows(2)
            .map(|w| {
                f.currents
                    .distance_m([w[0][0], w[0][1]], [w[1][0], w[1][1]])
            })
            .sum();
    let x = tr.final_state();
    (f.lonlat_of_state(&x).unwrap(), path)
}

/// A problem file for the case: 2 h from START to `goal`, tolerance 30 m, the planner's
/// reference with no planner keys, `extra` lines appended to [problem] and the whole file.
fn problem(dir: &Path, goal: [f64; 2], problem_extra: &str, extra: &str) -> PathBuf {
    let text = format!(
        "[model]\nkind = \"float\"\ncurrents = \"norkyst_like.nc\"\n\
         [problem]\nstart = [{}, {}]\nstart_time = \"2016-02-01T12:00:00Z\"\ngoal = [{}, {}]\n\
         tolerance_m = 30\nhorizon = \"2h\"\n{problem_extra}\n\
         [reference]\nkind = \"planner\"\n{extra}\n",
        START[0], START[1], goal[0], goal[1]
    );
    let path = dir.join("case.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn json_of(out: &std::process::Output) -> Value {
    assert!(out.status.success(), "{}", common::stderr(out));
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn derived_planner_defaults_meet_a_30_m_tolerance_on_a_small_scale_case() {
    let dir = case("defaults");
    let (goal, path) = reachable_goal(&dir);
    assert!(
        (400.0..800.0).contains(&path),
        "a drift of ~600 m: {path} m"
    );
    let p = problem(&dir, goal, "", "");
    let r = json_of(&common::run(&[
        "reference",
        p.to_str().unwrap(),
        "--json",
        "-",
        "--quiet",
    ]));
    let miss = r["reference_miss_m"].as_f64().unwrap();
    assert!(miss <= 30.0, "reference miss {miss} m");
    eprintln!("{}", serde_json::to_string_pretty(&r).unwrap());
}
