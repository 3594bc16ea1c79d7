//! Float benchmarks: reading the shipped currents file (target < 0.2 s in release) and the
//! reference planner on the default scenario.

use criterion::{criterion_group, criterion_main, Criterion};
use pwc::assets::ARCTIC20_BYTES;
use pwc::ocean::{OceanModel, VariableNames};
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

criterion_group!(benches, read_file, planner);
criterion_main!(benches);
