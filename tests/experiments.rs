//! The paper's applications end to end (Section IV): what `pwc demo` reports must hold.
use pwc::experiments;
use pwc::models::odin::Odin;
use pwc::optimize::SolveSettings;

#[test]
fn float_pwc_schedule_reaches_the_goal_with_few_switchings() {
    let e = experiments::float(
        Default::default(),
        pwc::assets::arctic20().unwrap(),
        8,
        &[1, 2, 3],
        Some(10),
        &SolveSettings::default(),
        &|_| {},
        &|_| {},
    )
    .unwrap();
    let tol = e.scenario.tolerance_m;
    // The planner's reference reaches the goal and switches often.
    assert!(
        e.reference.miss_m <= tol && e.reference.switchings >= 15,
        "{} m, {} switchings",
        e.reference.miss_m,
        e.reference.switchings
    );
    // The PWC schedule with 8 switchings (the paper's count) is within the tolerance with at
    // most 20% of the reference's switchings.
    let miss = e.report.extra["miss_m"].as_f64().unwrap();
    assert!(miss <= tol, "miss {miss} m");
    assert!(
        8 * 5 <= e.reference.switchings,
        "8 switchings are more than 20% of {}",
        e.reference.switchings
    );
    // Aimed at the reference's final state, the schedule reproduces it (m).
    assert!(
        e.solution.final_error_norm < 1.0,
        "{}",
        e.solution.final_error_norm
    );
    // The fewest switchings aimed at the goal: one is enough here, and the sweep never gets worse.
    assert_eq!(e.fewest[0], (400.0, Some(1)));
    for w in e.sweep_goal.windows(2) {
        assert!(
            w[1].miss_m.unwrap() <= w[0].miss_m.unwrap() + 1e-3,
            "{:?}",
            e.sweep_goal
        );
    }
    // The report's positions are lon/lat near the goal, depths inside [0, 2000] m.
    let fl = e.report.extra["final_lonlat"].as_array().unwrap();
    assert!(
        (fl[0].as_f64().unwrap() - 10.555).abs() < 0.05
            && (fl[1].as_f64().unwrap() - 68.886).abs() < 0.02
    );
    for d in e.report.extra["depths_m"].as_array().unwrap() {
        let d = d.as_f64().unwrap();
        assert!((0.0..=2000.0).contains(&d), "depth {d}");
    }
    let g = e.guesses.unwrap();
    assert!(g.eq19_miss_m.is_finite() && g.sampled_reference_miss_m.is_finite());
}

#[test]
fn odin_two_switchings_come_close_to_the_time_optimal_final_state() {
    let e = experiments::odin(
        Odin::default(),
        &[2],
        &[],
        true,
        &experiments::odin_settings(),
        &|_| {},
        &|_| {},
    )
    .unwrap();
    // The reference: reaches the target, within 3% of the paper's minimum time (see tests/odin.rs
    // for why this model's optimum is below the paper's 17.39 s).
    assert!(
        e.reference.miss < 1e-4 && (e.reference.t_min_s - 17.39).abs() < 0.03 * 17.39,
        "{} s",
        e.reference.t_min_s
    );
    let (_, sol, report) = &e.solves[0];
    assert_eq!(sol.pwc.sigma(), 2);
    // Measured 0.233-0.236 on this model (an interior-point peer: 0.21 with 8 starts on a
    // reference of 17.405 s); the paper: 0.084 on its own model.
    assert!(
        sol.final_error_norm < 0.25,
        "final error {}",
        sol.final_error_norm
    );
    assert!(sol.bounds.bound_theorem1 >= sol.final_error_norm && sol.bounds.bound_eq16.is_finite());
    // Report extras: generalized forces per piece and the error in the paper's units.
    assert_eq!(
        report.extra["generalized_forces"].as_array().unwrap().len(),
        3
    );
    assert!(
        report.extra["final_error_paper_units"]["position_norm_cm"]
            .as_f64()
            .unwrap()
            < 10.0
    );
    let o = e.opposite.unwrap();
    assert!(o.zero_final_error_norm.is_finite() && o.full_final_error_norm.is_finite());
    for v in sol.pwc.values.iter().flatten() {
        assert!(v.abs() <= 5.83 + 1e-9);
    }
}
