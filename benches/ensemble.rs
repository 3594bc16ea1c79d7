//! Speed of the ensemble solve (issue 12), all starts and the nominal member's own solve
//! included: the float demo's ensemble (Arctic-20km and 15 generated forecast errors, 8
//! switchings, worst member), ODIN's (16 vehicles with +-10 % mass, added mass and drag, 2
//! switchings, worst member), and the cost against the number of members M = 1, 4, 16, 64 on a
//! pendulum ensemble (worst member, 3 switchings). References are computed outside the timed
//! loop. Targets (issue 12): float < 3 s, ODIN < 5 s on 2 cores; cost linear in M or better.

use criterion::{criterion_group, criterion_main, Criterion};
mod common;

use common::{from_file, pendulum_ensemble};
use pwc::ensemble::solve_ensemble;

fn bench_ensemble(c: &mut Criterion) {
    let mut g = c.benchmark_group("ensemble solve");
    g.sample_size(10);
    for (name, text) in [
        (
            "float 16 members sigma = 8",
            include_str!("../examples/float_ensemble.toml"),
        ),
        (
            "odin 16 members sigma = 2",
            include_str!("../examples/odin_ensemble.toml"),
        ),
    ] {
        let (ms, ep, st) = from_file(text);
        let sol = solve_ensemble(&ms, &ep, &st, &|_| {}).unwrap();
        eprintln!(
            "{name}: worst {:.4} (nominal schedule {:.4}), {:.2} s",
            sol.robust.stats.worst_error, sol.nominal.stats.worst_error, sol.solve_seconds
        );
        g.bench_function(name, |b| {
            b.iter(|| {
                solve_ensemble(&ms, &ep, &st, &|_| {})
                    .unwrap()
                    .robust
                    .stats
                    .worst_error
            })
        });
    }
    // Cost against M: pendulums with +-20 % in g/l and damping.
    for m in [1usize, 4, 16, 64] {
        let (ms, ep, settings) = pendulum_ensemble(m);
        g.bench_function(format!("pendulum M = {m}"), |b| {
            b.iter(|| {
                solve_ensemble(&ms, &ep, &settings, &|_| {})
                    .unwrap()
                    .robust
                    .stats
                    .worst_error
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench_ensemble);
criterion_main!(benches);
