//! Integration speed: the pendulum with and without exact sensitivities (RK4 steps per second).
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use pwc::integrate::{final_sensitivities, simulate, Method};
use pwc::models::Pendulum;
use pwc::signal::Pwc;
use pwc_core as pwc;

fn bench(c: &mut Criterion) {
    let sys = Pendulum::default();
    let pwc = Pwc::new(
        vec![1.0, 2.5, 3.3],
        vec![vec![1.5], vec![-2.0], vec![0.5], vec![-1.0]],
        5.0,
    )
    .unwrap();
    let method = Method::Rk4 { step_s: 0.005 };
    let steps = 1000u64;
    let mut g = c.benchmark_group("pendulum_rk4");
    g.throughput(Throughput::Elements(steps));
    g.bench_function("simulate", |b| {
        b.iter(|| {
            simulate(
                &sys,
                &[0.5, 0.0],
                &pwc.to_signal(&["u".into()]),
                5.0,
                method,
            )
            .unwrap()
        })
    });
    g.bench_function("final_sensitivities", |b| {
        b.iter(|| final_sensitivities(&sys, &[0.5, 0.0], &pwc, method).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
