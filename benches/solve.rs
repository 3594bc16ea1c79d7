//! Speed of PWC synthesis (Section III.B) on the paper's two applications, all starts included:
//! ODIN (12 states, 8 thrusters) with 2 and 10 switchings at the reference's minimum time, and the
//! float (default scenario) with 8 switchings and the sweep 1..12. The references are computed
//! once, outside the timed loop. Targets (issues): ODIN sigma = 2 < 0.5 s, sigma = 10 < 5 s;
//! float one solve < 2 s, sweep < 20 s.

use criterion::{criterion_group, criterion_main, Criterion};
use pwc::assets::build_default;
use pwc::experiments::odin_settings;
use pwc::models::odin::Odin;
use pwc::optimize::{solve, sweep, PwcProblem, SolveSettings};
use pwc::planner::FloatScenario;
use pwc::reference::odin_paper_reference;

fn bench_solve(c: &mut Criterion) {
    let odin = Odin::default();
    let r = odin_paper_reference(&odin, None, &|_| ()).unwrap();
    let mut g = c.benchmark_group("pwc solve");
    g.sample_size(10);
    for sigma in [2usize, 10] {
        let problem = PwcProblem::new(&odin, vec![0.0; 12], r.t_min_s, r.signal.clone(), sigma);
        let sol = solve(&odin, &problem, &odin_settings(), &|_| {}).unwrap();
        let per_start: Vec<String> = sol
            .starts
            .iter()
            .map(|s| format!("{} {:.3}s", s.label, s.seconds))
            .collect();
        eprintln!(
            "odin sigma = {sigma}: error {:.4}, per start: {}",
            sol.final_error_norm,
            per_start.join(", ")
        );
        g.bench_function(format!("odin sigma = {sigma}"), |b| {
            b.iter(|| {
                solve(&odin, &problem, &odin_settings(), &|_| {})
                    .unwrap()
                    .final_error_norm
            })
        });
    }
    let (float, reference) = build_default(&|_| ()).unwrap();
    let sc = FloatScenario::default();
    let x0 = float.state_of_lonlat(sc.start_lonlat).unwrap();
    let problem = PwcProblem::new(&float, x0, sc.horizon_s, reference.depths.clone(), 8);
    g.bench_function("float sigma = 8", |b| {
        b.iter(|| {
            solve(&float, &problem, &SolveSettings::default(), &|_| {})
                .unwrap()
                .final_error_norm
        })
    });
    let sigmas: Vec<usize> = (1..=12).collect();
    g.bench_function("float sweep 1..12", |b| {
        b.iter(|| {
            sweep(
                &float,
                &problem,
                &sigmas,
                &SolveSettings::default(),
                &|_| {},
            )
            .len()
        })
    });
    g.finish();
}

criterion_group!(benches, bench_solve);
criterion_main!(benches);
