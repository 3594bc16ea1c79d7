//! Tests of the reference planner (crates/pwc-ocean/src/planner.rs) on the shipped MET Norway
//! file, the analytic sheared current and the linear lon/lat test field (tests/common/cdf.rs).

use pwc::assets::build_default;
use pwc::integrate::{simulate, Method};
use pwc::models::float::Float;
use pwc::ocean::*;
use pwc::planner::*;
use pwc::signal::Signal;

mod common;
use common::cdf::*;

#[test]
fn planner_reaches_the_default_goal_and_switches_often() {
    let t = std::time::Instant::now();
    let (f, r) = build_default(&|_| {}).unwrap();
    let secs = t.elapsed().as_secs_f64();
    let sc = FloatScenario::default();
    assert!(r.miss_m <= 400.0, "miss {} m", r.miss_m);
    assert!(r.switchings >= 15, "{} switchings", r.switchings);
    assert_eq!(r.depths.names, vec!["depth".to_string()]);
    assert_eq!(r.depths.knots.len(), 73);
    assert!(r
        .depths
        .knots
        .windows(2)
        .all(|w| (w[1] - w[0] - 3600.0).abs() < 1e-9));
    assert!(r
        .depths
        .values
        .iter()
        .all(|v| (0.0..=2000.0).contains(&v[0])));
    // Replaying the signal reproduces the reported final state and miss.
    let x0 = f.state_of_lonlat(sc.start_lonlat).unwrap();
    let tr = simulate(
        &f,
        &x0,
        &r.depths,
        sc.horizon_s,
        Method::Rk4 { step_s: 600.0 },
    )
    .unwrap();
    assert!((tr.final_state()[0] - r.final_state[0]).abs() < 1e-6);
    assert!((f.miss_m(tr.final_state(), sc.goal_lonlat).unwrap() - r.miss_m).abs() < 1e-6);
    assert!(haversine_m(r.final_lonlat, sc.goal_lonlat) < 400.0);
    eprintln!(
        "planner: {secs:.2} s, miss {:.0} m, {} switchings",
        r.miss_m, r.switchings
    );
}

#[test]
fn planner_on_the_analytic_current() {
    // Surface goes +x, 1000 m goes -x (slower), 500 m goes +y: a goal at (10 km, 5 km) after 24 h.
    let c = ShearedCurrent::default();
    let t0 = c.t0;
    let sc = FloatScenario {
        horizon_s: 24.0 * 3600.0,
        start_time: format_utc(t0),
        ..Default::default()
    };
    let f = Float::new(c, t0).unwrap();
    let r = plan(&f, [0.0, 0.0], [10_000.0, 5_000.0], &sc, &|_| {}).unwrap();
    assert!(r.miss_m < 400.0, "miss {} m", r.miss_m);
}

/// Cells far smaller than the drift's spread make the search keep every path (the nodes grow
/// with the number of depths to the power of the layer): it stops at `MAX_SEARCH_NODES` with an
/// error naming `reference.cell_m`, where it ran for hours and without bound on memory.
#[test]
fn planner_refuses_cells_that_would_keep_every_path() {
    let c = ShearedCurrent::default();
    let t0 = c.t0;
    let sc = FloatScenario {
        horizon_s: 24.0 * 3600.0,
        start_time: format_utc(t0),
        cell_m: 1e-3,
        ..Default::default()
    };
    let f = Float::new(c, t0).unwrap();
    let e = plan(&f, [0.0, 0.0], [10_000.0, 5_000.0], &sc, &|_| {}).unwrap_err();
    assert!(e.is_bad_input(), "{e}");
    let text = e.to_string();
    assert!(
        text.starts_with("reference.cell_m") && text.contains(&MAX_SEARCH_NODES.to_string()),
        "{text}"
    );
    // The default cells (1 km) plan the same problem.
    let sc = FloatScenario {
        cell_m: 1000.0,
        ..sc
    };
    assert!(plan(&f, [0.0, 0.0], [10_000.0, 5_000.0], &sc, &|_| {}).is_ok());
    // Cells so small that their indices overflow (1e-20 m merged every node into one cell and
    // planned a route 13 km off), and decision intervals that make millions of layers, are
    // refused at once, each naming its key.
    for (bad, key) in [
        (
            FloatScenario {
                cell_m: 1e-20,
                ..sc.clone()
            },
            "reference.cell_m",
        ),
        (
            FloatScenario {
                decision_interval_s: 1e-3,
                ..sc.clone()
            },
            "reference.decision_interval_s",
        ),
    ] {
        let e = plan(&f, [0.0, 0.0], [10_000.0, 5_000.0], &bad, &|_| {}).unwrap_err();
        assert!(e.is_bad_input() && e.to_string().starts_with(key), "{e}");
    }
}

#[test]
fn planner_on_a_lonlat_grid() {
    // The linear lon/lat field: from (10.2, 68.6), 12 h, to where 6 h at 0 m then 6 h at 100 m ends.
    let m = OceanModel::from_bytes(
        &linear_file(false, true),
        "linear.nc",
        &VariableNames::default(),
    )
    .unwrap();
    let f = Float::new(m, EPOCH).unwrap();
    let s = Signal::new(
        vec!["depth".into()],
        vec![0.0, 21_600.0, 43_200.0],
        vec![vec![0.0], vec![100.0]],
    )
    .unwrap();
    let tr = simulate(
        &f,
        &[10.2, 68.6],
        &s,
        43_200.0,
        Method::Rk4 { step_s: 600.0 },
    )
    .unwrap();
    let goal = [tr.final_state()[0], tr.final_state()[1]];
    let moved = haversine_m([10.2, 68.6], goal);
    assert!(moved > 3000.0, "{moved}");
    let sc = FloatScenario {
        horizon_s: 43_200.0,
        cell_m: 250.0,
        ..Default::default()
    };
    let r = plan(&f, [10.2, 68.6], goal, &sc, &|_| {}).unwrap();
    assert!(r.reached && r.miss_m < 400.0, "miss {} m", r.miss_m);
    assert!(
        (r.miss_m - haversine_m(r.final_lonlat, goal)).abs() < 1e-6,
        "lon/lat grids measure haversine metres"
    );
}
