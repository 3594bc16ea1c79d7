//! ROMS benchmarks on the shipped Nordic-4km crop: opening it (target < 0.3 s) and 1e6 velocity
//! interpolations at random positions, depths and times inside it (C-grid, s-levels, rotation).

use criterion::{criterion_group, criterion_main, Criterion};
use pwc_ocean::currents::{CurrentField, OceanModel, VariableNames};
use std::hint::black_box;
use std::path::Path;

const NORDIC: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../assets/ocean/Nordic4km_crop_2to4Feb_2016.nc"
);

/// 1e6 (lon, lat, depth, t) inside the crop's open sea near the float scenario's start.
fn points(m: &OceanModel) -> Vec<([f64; 2], f64, f64)> {
    let (t0, t1) = m.time_span();
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let mut r = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..1_000_000)
        .map(|_| {
            (
                [10.2 + 0.8 * r(), 68.5 + 0.4 * r()],
                1500.0 * r(),
                t0 + (t1 - t0) * r(),
            )
        })
        .collect()
}

fn roms(c: &mut Criterion) {
    let mut g = c.benchmark_group("roms");
    g.sample_size(10);
    g.bench_function("open_nordic4km_crop", |b| {
        b.iter(|| OceanModel::open(Path::new(NORDIC), &VariableNames::default()).unwrap())
    });
    let m = OceanModel::open(Path::new(NORDIC), &VariableNames::default()).unwrap();
    let pts = points(&m);
    g.bench_function("interpolate_1e6_points", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for (p, z, t) in &pts {
                if let Ok(w) = m.velocity(*p, *z, *t) {
                    acc += w[0] + w[1];
                }
            }
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, roms);
criterion_main!(benches);
