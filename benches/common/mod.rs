//! What the benchmarks share: the ensemble problem of an example file, set up as `pwc solve`
//! sets it up.

use pwc::ensemble::{latin_hypercube, members, EnsembleProblem, Member, Objective};
use pwc::models::Pendulum;
use pwc::optimize::{PwcProblem, SolveSettings};
use pwc::problem::Problem;
use pwc::signal::Signal;
use std::path::Path;

/// The ensemble problem of an example file, its settings as `pwc solve` makes them.
pub fn from_file(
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

/// `m` damped pendulums (the nominal one and m - 1 Latin-hypercube samples with +-20 % in g/l
/// and damping), 3 switchings, the worst member: the ensemble of the cost-against-M figures.
pub fn pendulum_ensemble(m: usize) -> (Vec<Member<Pendulum>>, EnsembleProblem, SolveSettings) {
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
    let ep = EnsembleProblem {
        base,
        objective: Objective::Worst,
        nominal: 0,
    };
    (ms, ep, settings)
}
