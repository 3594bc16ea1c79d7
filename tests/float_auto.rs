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
fn case(name: &str) -> common::Scratch {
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
    (f.lonlat_of_state(x).unwrap(), path)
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

/// `pwc reference FILE --json -`: the reference's report.
fn reference_report(problem: &Path) -> Value {
    json_of(&common::run(&[
        "reference",
        problem.to_str().unwrap(),
        "--json",
        "-",
        "--quiet",
    ]))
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
    let r = reference_report(&p);
    let miss = r["reference_miss_m"].as_f64().unwrap();
    assert!(miss <= 30.0, "reference miss {miss} m");
    // With the planner keys of before (1 km cells, 1 h decisions) the miss is many tolerances.
    let old = problem(&dir, goal, "", "cell_m = 1000\ndecision_interval_s = 3600");
    let r = reference_report(&old);
    assert!(
        r["reference_miss_m"].as_f64().unwrap() > 2.0 * 30.0,
        "{}",
        r["reference_miss_m"]
    );
}

/// The minimum over `trajectory.csv` (columns t, lon, lat, depth, ...) of `f(lon, lat, depth)`.
fn min_over_track(dir: &Path, f: impl Fn(f64, f64, f64) -> f64) -> f64 {
    let text = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (lo, la, de) = (col("lon"), col("lat"), col("depth"));
    lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<_>>()
        })
        .map(|r| f(r[lo], r[la], r[de]))
        .fold(f64::INFINITY, f64::min)
}

/// The sea floor (m) the z-level model sees at (lon, lat): the shallowest floor of the four
/// nodes around it (the deepest level with data at all of them).
fn model_floor_m(lon: f64, lat: f64) -> f64 {
    let (fi, fj) = (
        (lon - zlevel::LON0) / zlevel::DLON,
        (lat - zlevel::LAT0) / zlevel::DLAT,
    );
    let (i, j) = (fi.floor() as usize, fj.floor() as usize);
    [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
        .iter()
        .map(|&(a, b)| zlevel::floor_m(a, b))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn aimed_at_the_goal_auto_meets_the_tolerance_and_reports_clearance_land_and_start_time() {
    let dir = case("goal");
    let (goal, _) = reachable_goal(&dir);
    let p = problem(
        &dir,
        goal,
        "switchings = \"auto\"",
        "[objective]\ntarget = \"goal\"",
    );
    let out = dir.join("out");
    let r = json_of(&common::run(&[
        "solve",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
        "-",
        "--quiet",
    ]));
    assert_eq!(r["switchings_auto_met"], true, "{}", r["switchings_auto"]);
    let rows = r["switchings_auto"].as_array().unwrap();
    let last = rows.last().unwrap();
    assert_eq!(last["meets"], true);
    assert_eq!(last["switchings"], r["switchings"]);
    assert!(r["miss_m"].as_f64().unwrap() <= 30.0, "{}", r["miss_m"]);
    assert!(rows[..rows.len() - 1]
        .iter()
        .all(|x| x["meets"] == false && x["miss_m"].as_f64().unwrap() > 30.0));
    assert_eq!(r["start_time"], "2016-02-01T12:00:00Z");
    // min_clearance_m: the sea floor minus the depth, at its least along the track.
    let clearance = r["min_clearance_m"].as_f64().unwrap();
    let sampled = min_over_track(&out, |lon, lat, d| model_floor_m(lon, lat) - d);
    assert!(
        clearance >= 0.0 && clearance <= sampled + 1e-6 && clearance > sampled - 25.0,
        "{clearance} vs {sampled}"
    );
    // min_distance_to_land_m: to the nearest land node's centre (haversine m).
    let land: Vec<[f64; 2]> = (0..zlevel::NX)
        .flat_map(|i| (0..zlevel::NY).map(move |j| (i, j)))
        .filter(|&(i, j)| zlevel::is_land(i, j))
        .map(|(i, j)| [zlevel::lon(i), zlevel::lat(j)])
        .collect();
    let to_land = min_over_track(&out, |lon, lat, _| {
        land.iter()
            .map(|&q| pwc::ocean::haversine_m([lon, lat], q))
            .fold(f64::INFINITY, f64::min)
    });
    let reported = r["min_distance_to_land_m"].as_f64().unwrap();
    assert!((reported - to_land).abs() < 5.0, "{reported} vs {to_land}");
    // The map: raster cells, tracks, arrows and the tolerance circle, start and goal.
    let svg = std::fs::read_to_string(out.join("track.svg")).unwrap();
    assert!(svg.matches("<rect").count() >= 80 * 70, "raster cells");
    assert!(
        svg.matches("<polyline").count() >= 2 + 1 + 50,
        "tracks, circle, arrows"
    );
    assert!(svg.matches("<circle").count() >= 2, "start and goal");
    for text in ["tolerance 30 m", "current at", "sea floor", "PWC, sigma"] {
        assert!(svg.contains(text), "{text}");
    }
    assert!(std::fs::metadata(out.join("track.png")).unwrap().len() > 10_000);
}

#[test]
fn a_goal_no_depth_can_reach_gives_meets_false_exit_0_and_how_close_the_best_came() {
    let dir = case("unreachable");
    // Next to the land block, 5 km away: the float drifts 600 m in the 2 h.
    let goal = [
        zlevel::lon(7) + 0.3 * zlevel::DLON,
        zlevel::lat(7) + 0.3 * zlevel::DLAT,
    ];
    // Pieces of at least 20 min: auto tries up to 5 switchings.
    let p = problem(
        &dir,
        goal,
        "switchings = \"auto\"",
        "[objective]\ntarget = \"goal\"\n[control]\nmin_dwell = 1200",
    );
    let out = dir.join("out");
    let o = common::run(&[
        "solve",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
        "-",
    ]);
    let r = json_of(&o);
    assert_eq!(r["switchings_auto_met"], false);
    let rows = r["switchings_auto"].as_array().unwrap();
    assert!(rows.iter().all(|x| x["meets"] == false));
    assert_eq!(rows.len(), 6, "0 to 5 switchings");
    let best = rows
        .iter()
        .map(|x| x["miss_m"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(
        r["miss_m"].as_f64().unwrap(),
        best,
        "the closest count is returned"
    );
    assert!(best > 3000.0, "{best}");
    let err = common::stderr(&o);
    assert!(
        err.contains("no count of switchings") && err.contains("closest"),
        "{err}"
    );
    // The map of this case shows the land the goal lies next to.
    let svg = std::fs::read_to_string(out.join("track.svg")).unwrap();
    let texts: Vec<&str> = svg
        .split('>')
        .map(|t| t.split('<').next().unwrap().trim())
        .collect();
    assert!(texts.contains(&"land"), "land in the legend");
}

#[test]
fn auto_without_a_tolerance_is_bad_input_naming_the_field() {
    let dir = case("bad");
    let (goal, _) = reachable_goal(&dir);
    let p = problem(&dir, goal, "switchings = \"auto\"", "");
    let text = std::fs::read_to_string(&p)
        .unwrap()
        .replace("tolerance_m = 30\n", "");
    std::fs::write(&p, text).unwrap();
    let o = common::run(&["solve", p.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", common::stderr(&o));
    assert!(
        common::stderr(&o).contains("problem.tolerance_m"),
        "{}",
        common::stderr(&o)
    );
    // The float's tolerance is tolerance_m, not [objective] tolerance.
    let q = problem(&dir, goal, "", "[objective]\ntolerance = 30");
    let o = common::run(&[
        "solve",
        q.to_str().unwrap(),
        "--switchings",
        "auto",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        common::stderr(&o).contains("objective.tolerance"),
        "{}",
        common::stderr(&o)
    );
    // A word other than auto names the field.
    let q = problem(&dir, goal, "switchings = \"many\"", "");
    let o = common::run(&["solve", q.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        common::stderr(&o).contains("problem.switchings"),
        "{}",
        common::stderr(&o)
    );
}

#[test]
fn the_planner_keeps_the_floor_clearance_along_the_track() {
    use pwc::planner::{plan, FloatScenario};
    let dir = case("floor");
    let (goal, _) = reachable_goal(&dir);
    let m = OceanModel::open(&dir.join("norkyst_like.nc"), &VariableNames::default()).unwrap();
    let f = Float::new(m, zlevel::EPOCH).unwrap();
    for clearance in [0.0, 45.0] {
        let sc = FloatScenario {
            start_lonlat: START,
            goal_lonlat: goal,
            horizon_s: 7200.0,
            tolerance_m: 30.0,
            depth_min_m: 0.0,
            depth_max_m: 200.0,
            decision_interval_s: 1200.0,
            cell_m: 75.0,
            step_s: 60.0,
            floor_clearance_m: clearance,
            ..FloatScenario::default()
        };
        let r = plan(
            &f,
            START,
            f.currents.lonlat_to_grid(goal).unwrap(),
            &sc,
            &|_| {},
        )
        .unwrap();
        for (t, x) in r.track_t.iter().zip(&r.track_x) {
            let z = r.depths.value_at(*t)[0];
            let ll = f.lonlat_of_state(x).unwrap();
            let floor = model_floor_m(ll[0], ll[1]);
            assert!(
                z <= floor - clearance + 1e-9,
                "{z} m at {t} s, floor {floor} m, clearance {clearance} m"
            );
        }
        if clearance > 0.0 {
            // The schedule of the goal (100 m for 35 min) is out of reach with 45 m above a 100 m floor.
            assert!(
                r.depths.values.iter().all(|v| v[0] <= 55.0),
                "{:?}",
                r.depths.values
            );
        }
    }
}

/// A linear system of six states with one control (two oscillators and two decaying modes):
/// with sigma switchings the NLP has 2 sigma + 1 unknowns for 6 final states, so the error
/// falls with sigma over several counts.
const OSCILLATORS: &str = r#"
[model]
kind = "linear"
a = [[0, 1, 0, 0, 0, 0], [-1, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, -4, 0, 0, 0], [0, 0, 0, 0, -0.5, 0], [0, 0, 0, 0, 0, -2]]
b = [[0], [1], [0], [1], [1], [1]]
[problem]
x0 = [0, 0, 0, 0, 0, 0]
horizon = 6.0
switchings = "auto"
[reference]
t = [0, 0.7, 1.5, 2.1, 2.9, 3.6, 4.4, 5.2, 6.0]
u = [1, -0.6, 0.8, -1, 0.3, 1, -0.8, 0.5]
[objective]
tolerance = 0.1
[solver]
step_s = 0.02
"#;

#[test]
fn auto_finds_the_same_count_as_a_full_sweep() {
    let dir = common::scratch_in("float-auto", "sweep");
    let p = dir.join("osc.toml");
    std::fs::write(&p, OSCILLATORS).unwrap();
    let auto = json_of(&common::run(&[
        "solve",
        p.to_str().unwrap(),
        "--json",
        "-",
        "--quiet",
    ]));
    let sweep = json_of(&common::run(&[
        "sweep",
        p.to_str().unwrap(),
        "--switchings",
        "0..7",
        "--json",
        "-",
        "--quiet",
    ]));
    let errors: Vec<f64> = sweep["results"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["final_error_norm"].as_f64().unwrap())
        .collect();
    let first = errors
        .iter()
        .position(|&e| e <= 0.1)
        .expect("some count meets 0.1");
    assert!(
        first >= 2,
        "a case where the fewest is not trivial: {errors:?}"
    );
    assert_eq!(
        auto["switchings"].as_u64().unwrap() as usize,
        first,
        "{errors:?}"
    );
    let rows = auto["switchings_auto"].as_array().unwrap();
    assert_eq!(
        rows.len(),
        first + 1,
        "the sweep stops at the first count that meets"
    );
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row["switchings"].as_u64().unwrap() as usize, k);
        // The same solve per count as the sweep's.
        let e = row["final_error_norm"].as_f64().unwrap();
        assert!(
            (e - errors[k]).abs() <= 1e-12 * errors[k].max(1.0),
            "sigma {k}: {e} vs {}",
            errors[k]
        );
        assert_eq!(row["meets"], k == first);
    }
    assert_eq!(auto["final_error_norm"].as_f64().unwrap(), errors[first]);
}
