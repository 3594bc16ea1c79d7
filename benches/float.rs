//! Float benchmarks: reading the shipped currents file (target < 0.2 s in release), the
//! reference planner on the default scenario, and the demo's solve with vertical transit at
//! w_max = 0.1 m/s and 8 switchings (issue 15: target < 1 s), aimed at the reference's final
//! state (as `pwc demo float`) and at the goal. The setup prints how far the demo's
//! instantaneous 8-switching schedule ends from where the transit model puts it.

use criterion::{criterion_group, criterion_main, Criterion};
use pwc::assets::ARCTIC20_BYTES;
use pwc::integrate::simulate;
use pwc::ocean::{CurrentField, OceanModel, VariableNames};
use pwc::optimize::{solve, PwcProblem, SolveSettings};
use pwc::planner::{build, FloatScenario};
use std::hint::black_box;

fn read_file(c: &mut Criterion) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/ocean/Arctic20_1to5Feb_2016.nc"
    );
    c.bench_function("float/read_netcdf_file", |b| {
        b.iter(|| OceanModel::open(std::path::Path::new(path), &VariableNames::default()).unwrap())
    });
    c.bench_function("float/read_netcdf_embedded", |b| {
        b.iter(|| {
            OceanModel::from_bytes(
                black_box(ARCTIC20_BYTES),
                "embedded",
                &VariableNames::default(),
            )
            .unwrap()
        })
    });
}

fn planner(c: &mut Criterion) {
    let ocean = pwc::assets::arctic20().unwrap();
    let sc = FloatScenario::default();
    let mut g = c.benchmark_group("float");
    g.sample_size(10);
    g.bench_function("planner_default_scenario", |b| {
        b.iter(|| build(&sc, ocean.clone(), &|_| {}).unwrap())
    });
    g.finish();
}

fn transit(c: &mut Criterion) {
    let (inst, reference) = pwc::assets::build_default(&|_| ()).unwrap();
    let sc = FloatScenario::default();
    let slow = inst.clone().with_transit(0.1, None).unwrap();
    let x0 = inst.state_of_lonlat(sc.start_lonlat).unwrap();
    let goal = inst.state_of_lonlat(sc.goal_lonlat).unwrap();
    let problem = PwcProblem {
        min_dwell_s: sc.decision_interval_s,
        ..PwcProblem::new(&slow, x0.clone(), sc.horizon_s, reference.depths.clone(), 8)
    };
    let aimed = PwcProblem {
        target: Some(goal),
        ..problem.clone()
    };
    let settings = SolveSettings::default();
    let method = settings.method_for(sc.horizon_s);
    let names = vec!["depth".to_string()];
    let end = |f: &pwc::models::float::Float, pwc: &pwc::signal::Pwc| {
        simulate(f, &x0, &pwc.to_signal(&names), sc.horizon_s, method)
            .map(|t| t.final_state().to_vec())
    };
    let demo = solve(&inst, &problem, &settings, &|_| {}).unwrap();
    let a = end(&inst, &demo.pwc).unwrap();
    match end(&slow, &demo.pwc) {
        Ok(b) => eprintln!(
            "instantaneous 8-switching schedule: {:.0} m from the goal; flown at w_max = 0.1 m/s it ends {:.0} m from that point, {:.0} m from the goal",
            inst.miss_m(&a, sc.goal_lonlat).unwrap(),
            inst.currents.distance_m([a[0], a[1]], [b[0], b[1]]),
            inst.miss_m(&b, sc.goal_lonlat).unwrap()
        ),
        Err(e) => eprintln!("the instantaneous schedule cannot be flown at w_max = 0.1 m/s: {e}"),
    }
    for (label, p) in [("reference", &problem), ("goal", &aimed)] {
        let s = solve(&slow, p, &settings, &|_| {}).unwrap();
        eprintln!(
            "w_max = 0.1 m/s, 8 switchings aimed at the {label}: {:.0} m from the goal, error to the reference's x*(T) {:.1} m, {:.2} s, depths {:?}",
            slow.miss_m(&s.final_state, sc.goal_lonlat).unwrap(),
            s.final_error_norm,
            s.solve_seconds,
            s.pwc.values.iter().map(|v| v[0].round()).collect::<Vec<_>>()
        );
    }
    let mut g = c.benchmark_group("float");
    g.sample_size(10);
    g.bench_function("solve w_max = 0.1, sigma = 8 (demo)", |b| {
        b.iter(|| {
            solve(&slow, &problem, &settings, &|_| {})
                .unwrap()
                .final_error_norm
        })
    });
    g.bench_function("solve w_max = 0.1, sigma = 8, aimed at the goal", |b| {
        b.iter(|| {
            solve(&slow, &aimed, &settings, &|_| {})
                .unwrap()
                .final_error_norm
        })
    });
    g.finish();
}

criterion_group!(benches, read_file, planner, transit);
criterion_main!(benches);
