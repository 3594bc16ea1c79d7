//! Speed of the ODIN time-optimal reference (paper, Section IV.A): the whole bracketing solve
//! (N = 80 intervals of 8 thrusters, 4 RK4 steps each), and one right-hand side with its exact
//! Jacobians (the inner loop of every sensitivity pass).

use criterion::{criterion_group, criterion_main, Criterion};
use pwc::models::odin::Odin;
use pwc::reference::odin_paper_reference;
use pwc::system::jacobians;
use pwc_core as pwc;
use std::hint::black_box;

fn bench_odin(c: &mut Criterion) {
    let odin = Odin::default();
    let x = [
        0.3, -0.2, 1.1, 0.2, -0.3, 0.7, 0.4, -0.25, 0.1, 0.05, -0.08, 0.12,
    ];
    let u = [1.0, -2.0, 3.0, -4.0, 5.0, -0.5, 0.25, 2.5];
    c.bench_function("odin rhs + jacobians", |b| {
        b.iter(|| jacobians(&odin, black_box(&x), black_box(&u), 0.0).unwrap())
    });
    let mut g = c.benchmark_group("odin time-optimal");
    g.sample_size(10);
    g.bench_function("paper manoeuvre, N = 80", |b| {
        b.iter(|| odin_paper_reference(&odin, None, &|_| ()).unwrap().t_min_s)
    });
    g.finish();
}

criterion_group!(benches, bench_odin);
criterion_main!(benches);
