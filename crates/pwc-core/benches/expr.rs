//! Expression models against the built-in ones: rhs (f64) and Jacobian (dual numbers) evaluation.
//! Target: expr within 3x of the built-in model. Parsing: a 200 000-term expression (100 000
//! distinct terms) compiles in well under a second (target 0.2 s; it took 221 s when identical
//! operations were searched linearly, see `parse/200000_terms`).
//!
//!     cargo bench --bench expr
//!
//! Measured here (2 shared cores, criterion medians): rhs double integrator expr 3.7 ns vs
//! built-in `Linear` 11.0 ns (0.3x: `Linear` loops over a dynamic matrix); rhs pendulum 13.6-15.8 ns
//! vs 6.0-6.2 ns (2.2-2.6x); Jacobian (8-lane vector duals) double integrator 121-135 ns vs
//! 108-121 ns (1.1x), pendulum 179-207 ns vs 106-112 ns (1.7-1.9x).

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use pwc::models::expr::{compile, ExprModel, Names};
use pwc::models::{Linear, Pendulum};
use pwc::system::{jacobians, System};
use pwc_core as pwc;
use std::collections::BTreeMap;

fn expr(states: &[&str], rhs: &[&str], params: &[(&str, f64)]) -> ExprModel {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    ExprModel::new(
        s(states),
        s(&["u"]),
        s(rhs),
        params.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        BTreeMap::new(),
        None,
        None,
    )
    .unwrap()
}

fn rhs_f64<S: System>(sys: &S, x: &[f64; 2], u: &[f64; 1]) -> f64 {
    let mut dx = [0.0; 2];
    sys.rhs(x, u, 0.3, &mut dx).unwrap();
    dx[0] + dx[1]
}

fn bench(c: &mut Criterion) {
    let di = Linear::double_integrator();
    let di_e = expr(&["x", "v"], &["v", "u"], &[]);
    let p = Pendulum::default();
    let p_e = expr(
        &["theta", "omega"],
        &["omega", "-g*sin(theta) - c*omega + u"],
        &[("g", p.g_over_l), ("c", p.damping)],
    );
    let (x, u) = ([0.3, -0.7], [0.4]);

    let mut g = c.benchmark_group("rhs");
    g.bench_function("double_integrator/builtin", |b| {
        b.iter(|| rhs_f64(black_box(&di), black_box(&x), black_box(&u)))
    });
    g.bench_function("double_integrator/expr", |b| {
        b.iter(|| rhs_f64(black_box(&di_e), black_box(&x), black_box(&u)))
    });
    g.bench_function("pendulum/builtin", |b| {
        b.iter(|| rhs_f64(black_box(&p), black_box(&x), black_box(&u)))
    });
    g.bench_function("pendulum/expr", |b| {
        b.iter(|| rhs_f64(black_box(&p_e), black_box(&x), black_box(&u)))
    });
    g.finish();

    let mut g = c.benchmark_group("jacobian");
    g.bench_function("double_integrator/builtin", |b| {
        b.iter(|| jacobians(black_box(&di), black_box(&x), black_box(&u), 0.3).unwrap())
    });
    g.bench_function("double_integrator/expr", |b| {
        b.iter(|| jacobians(black_box(&di_e), black_box(&x), black_box(&u), 0.3).unwrap())
    });
    g.bench_function("pendulum/builtin", |b| {
        b.iter(|| jacobians(black_box(&p), black_box(&x), black_box(&u), 0.3).unwrap())
    });
    g.bench_function("pendulum/expr", |b| {
        b.iter(|| jacobians(black_box(&p_e), black_box(&x), black_box(&u), 0.3).unwrap())
    });
    g.finish();

    let names = Names {
        states: vec!["x".into(), "v".into()],
        controls: vec!["u".into()],
        params: vec![],
    };
    let terms: Vec<String> = (1..=200_000)
        .map(|k| {
            if k % 2 == 0 {
                format!("{k}*x")
            } else {
                "sin(v)*u".into()
            }
        })
        .collect();
    let src = vec![terms.join(" + "), "v".to_string()];
    let mut g = c.benchmark_group("parse");
    g.sample_size(10);
    g.bench_function("200000_terms", |b| {
        b.iter(|| compile(black_box(&src), &names, "model.rhs").unwrap())
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
