//! Speed of the ensemble solve (issue 12), all starts and the nominal member's own solve
//! included: the float demo's ensemble (Arctic-20km and 15 generated forecast errors, 8
//! switchings, worst member), ODIN's (16 vehicles with +-10 % mass, added mass and drag, 2
//! switchings, worst member), and the cost against the number of members M = 1, 4, 16, 64 on a
//! pendulum ensemble (worst member, 3 switchings). References are computed outside the timed
//! loop. Targets (issue 12): float < 3 s, ODIN < 5 s on 2 cores; cost linear in M or better.

use criterion::{criterion_group, criterion_main, Criterion};
use pwc::ensemble::{latin_hypercube, members, solve_ensemble, EnsembleProblem, Member, Objective};
use pwc::models::Pendulum;
use pwc::optimize::{PwcProblem, SolveSettings};
use pwc::problem::Problem;
use pwc::signal::Signal;
use pwc::system::System;
use std::path::Path;

/// The ensemble problem of an example file, its settings as `pwc solve` makes them.
fn from_file(
    text: &str,
) -> (
    Vec<Member<pwc::models::AnyModel>>,
    EnsembleProblem,
    SolveSettings,
) {
    let p = Problem::from_str(text, "bench", Path::new(".")).unwrap();
    let r = p.reference(&|_| ()).unwrap();
    let (ms, _, nominal) = members(&p, p.ensemble.as_ref().unwrap()).unwrap();
    let mut base = PwcProblem::new(
        &p.model,
        p.x0.clone(),
        r.horizon_s,
        r.signal.clone(),
        p.switchings.unwrap(),
    );
    base.lower = p.lower.clone();
    base.upper = p.upper.clone();
    base.min_dwell_s = p.min_dwell_s;
    if let pwc::problem::TargetSpec::State(v) = &p.target {
        base.target = Some(v.clone());
    }
    let mut settings = SolveSettings::default();
    if let Some(h) = p.solver.step_s {
        settings.method = pwc::integrate::Method::Rk4 { step_s: h };
    }
    (
        ms,
        EnsembleProblem {
            base,
            objective: p.ensemble_objective,
            nominal,
        },
        settings,
    )
}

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
    let reference = Signal::new(
        vec!["u".into()],
        vec![0.0, 0.6, 1.4, 2.1, 3.0],
        vec![vec![2.0], vec![-2.0], vec![1.5], vec![-0.5]],
    )
    .unwrap();
    let nominal = Pendulum::default();
    let base = PwcProblem::new(&nominal, vec![0.3, 0.0], 3.0, reference, 3);
    let settings = SolveSettings {
        method: pwc::integrate::Method::Rk4 { step_s: 0.01 },
        ..Default::default()
    };
    for m in [1usize, 4, 16, 64] {
        let mut ms = vec![Member::new("nominal", nominal.clone())];
        for (k, s) in latin_hypercube(m - 1, 2, 1).iter().enumerate() {
            ms.push(Member::new(
                format!("sample {k}"),
                Pendulum {
                    g_over_l: nominal.g_over_l * (0.8 + 0.4 * s[0]),
                    damping: nominal.damping * (0.8 + 0.4 * s[1]),
                    ..nominal.clone()
                },
            ));
        }
        assert_eq!(ms.len(), m);
        assert_eq!(ms[0].model.n_states(), 2);
        let ep = EnsembleProblem {
            base: base.clone(),
            objective: Objective::Worst,
            nominal: 0,
        };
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
