//! Robust PWC over an ensemble (issue 12): identical members give the single-member solution, the
//! minimax and CVaR optima of a scalar integrator with several input gains (known in closed
//! form), minimax against mean on a nonlinear ensemble, per-member states against separate
//! simulations, bad input.
use nalgebra::DMatrix;
use pwc::ensemble::{
    cvar, evaluate_ensemble, latin_hypercube, quantile, solve_ensemble, EnsembleProblem, Member,
    Objective,
};
use pwc::integrate::{simulate, Method};
use pwc::models::{Linear, Pendulum};
use pwc::optimize::{solve, PwcProblem, SolveSettings};
use pwc::signal::Signal;
use pwc_core as pwc;

fn quiet(_: pwc::optimize::Progress) {}

/// x' = b u, u in [0, 2].
fn integrator(b: f64) -> Linear {
    let mut l = Linear::new(DMatrix::zeros(1, 1), DMatrix::from_element(1, 1, b)).unwrap();
    l.lower = vec![0.0];
    l.upper = vec![2.0];
    l
}

/// Members b = 0.5, 1, 2 over T = 1 s from x = 0, all aiming at x(T) = 1: the final errors are
/// |b_i U - 1| with U the integral of u. Minimax: 1 - 0.5 U = 2 U - 1, U = 0.8, worst 0.6.
/// Mean of squares: U = sum b / sum b^2 = 2/3, errors (2/3, 1/3, 1/3). CVaR at 0 (mean absolute
/// error): the weighted median U = 0.5, errors (0.75, 0.5, 0), mean 5/12.
fn gains_problem(objective: Objective) -> (Vec<Member<Linear>>, EnsembleProblem) {
    let members: Vec<Member<Linear>> = [0.5, 1.0, 2.0]
        .iter()
        .map(|&b| Member::new(format!("b={b}"), integrator(b)))
        .collect();
    let reference = Signal::new(vec!["u".into()], vec![0.0, 1.0], vec![vec![1.0]]).unwrap();
    let mut base = PwcProblem::new(&members[1].model, vec![0.0], 1.0, reference, 1);
    base.target = Some(vec![1.0]);
    (
        members,
        EnsembleProblem {
            base,
            objective,
            nominal: 1,
        },
    )
}

fn settings() -> SolveSettings {
    SolveSettings {
        method: Method::Rk4 { step_s: 0.01 },
        ..Default::default()
    }
}

#[test]
fn the_minimax_optimum_of_an_integrator_with_several_gains_is_reached() {
    let (members, problem) = gains_problem(Objective::Worst);
    let sol = solve_ensemble(&members, &problem, &settings(), &quiet).unwrap();
    let s = sol.robust.stats;
    assert!(
        (s.worst_error - 0.6).abs() < 1e-6,
        "worst {}",
        s.worst_error
    );
    // Both extreme members are active at the optimum.
    let e: Vec<f64> = sol
        .robust
        .members
        .iter()
        .map(|m| m.final_error_norm)
        .collect();
    assert!(
        (e[0] - 0.6).abs() < 1e-6 && (e[2] - 0.6).abs() < 1e-6,
        "{e:?}"
    );
    // The nominal member alone (b = 1) is met exactly, and then b = 0.5 misses by 0.5 and
    // b = 2 by 1.
    assert!(
        sol.nominal.stats.worst_error > 0.99,
        "{:?}",
        sol.nominal.stats
    );
    assert_eq!(sol.nominal.stats.worst_member, 2);
}

#[test]
fn the_mean_and_cvar_optima_of_the_integrator_are_reached() {
    let (members, problem) = gains_problem(Objective::Mean);
    let mean = solve_ensemble(&members, &problem, &settings(), &quiet).unwrap();
    let rms = (6.0f64 / 27.0).sqrt();
    assert!(
        (mean.robust.stats.objective_value - rms).abs() < 1e-6,
        "{:?}",
        mean.robust.stats
    );
    assert!((mean.robust.stats.worst_error - 2.0 / 3.0).abs() < 1e-5);
    // The minimax solution's worst member is better than the mean solution's.
    let (members, problem) = gains_problem(Objective::Worst);
    let worst = solve_ensemble(&members, &problem, &settings(), &quiet).unwrap();
    assert!(worst.robust.stats.worst_error <= mean.robust.stats.worst_error - 0.05);

    let (members, problem) = gains_problem(Objective::Cvar { level: 0.0 });
    let c = solve_ensemble(&members, &problem, &settings(), &quiet).unwrap();
    assert!(
        (c.robust.stats.objective_value - 5.0 / 12.0).abs() < 1e-6,
        "{:?}",
        c.robust.stats
    );
    assert!((c.robust.stats.mean_error - 5.0 / 12.0).abs() < 1e-6);
}

#[test]
fn identical_members_give_the_single_member_solution() {
    let sys = Pendulum::default();
    let reference = Signal::new(
        vec!["u".into()],
        vec![0.0, 0.7, 1.5, 2.2, 3.0],
        vec![vec![2.0], vec![-1.3], vec![1.1], vec![-2.0]],
    )
    .unwrap();
    let base = PwcProblem::new(&sys, vec![0.2, 0.0], 3.0, reference, 2);
    let single = solve(&sys, &base, &settings(), &quiet).unwrap();
    let members: Vec<Member<Pendulum>> = (0..3)
        .map(|i| Member::new(format!("copy {i}"), sys.clone()))
        .collect();
    for objective in [Objective::Mean, Objective::Worst] {
        let problem = EnsembleProblem {
            base: base.clone(),
            objective,
            nominal: 0,
        };
        let sol = solve_ensemble(&members, &problem, &settings(), &quiet).unwrap();
        let s = sol.robust.stats;
        assert!(
            (s.worst_error - single.objective_norm).abs() <= 1e-6 * single.objective_norm.max(1e-3),
            "{objective:?}: {} vs single {}",
            s.worst_error,
            single.objective_norm
        );
        assert!((s.worst_error - s.mean_error).abs() < 1e-12);
        assert!((sol.on_nominal.objective_norm - s.worst_error).abs() < 1e-9);
    }
}

/// Pendulums with +-20 % in g/l and damping, the reference a bang-bang torque.
fn pendulums() -> (Vec<Member<Pendulum>>, PwcProblem) {
    let reference = Signal::new(
        vec!["u".into()],
        vec![0.0, 0.6, 1.4, 2.1, 3.0],
        vec![vec![2.0], vec![-2.0], vec![1.5], vec![-0.5]],
    )
    .unwrap();
    let nominal = Pendulum::default();
    let mut members = vec![Member::new("nominal", nominal.clone())];
    for (k, p) in latin_hypercube(7, 2, 3).iter().enumerate() {
        members.push(Member::new(
            format!("sample {k}"),
            Pendulum {
                g_over_l: nominal.g_over_l * (0.8 + 0.4 * p[0]),
                damping: nominal.damping * (0.8 + 0.4 * p[1]),
                ..nominal.clone()
            },
        ));
    }
    // All aim at the nominal member's reference final state (the same target for everyone).
    let mut base = PwcProblem::new(&nominal, vec![0.3, 0.0], 3.0, reference, 2);
    let xr = simulate(
        &nominal,
        &base.x0,
        &base.reference,
        3.0,
        Method::Rk4 { step_s: 0.01 },
    )
    .unwrap();
    base.target = Some(xr.final_state().to_vec());
    (members, base)
}

#[test]
fn minimax_beats_the_mean_solution_on_its_worst_member_and_states_match_simulations() {
    let (members, base) = pendulums();
    let run = |objective| {
        let problem = EnsembleProblem {
            base: base.clone(),
            objective,
            nominal: 0,
        };
        solve_ensemble(&members, &problem, &settings(), &quiet).unwrap()
    };
    let worst = run(Objective::Worst);
    let mean = run(Objective::Mean);
    let (w, m) = (worst.robust.stats, mean.robust.stats);
    assert!(w.worst_error <= m.worst_error + 1e-9, "{w:?} vs {m:?}");
    assert!(m.rms_error <= w.rms_error + 1e-9, "{w:?} vs {m:?}");
    assert!(w.worst_error <= worst.nominal.stats.worst_error + 1e-9);
    // The errors at the minimax solution are balanced: several members share the worst.
    let e: Vec<f64> = worst
        .robust
        .members
        .iter()
        .map(|o| o.final_error_norm)
        .collect();
    let active = e
        .iter()
        .filter(|v| **v > w.worst_error * (1.0 - 1e-4))
        .count();
    assert!(active >= 2, "{e:?}");
    // Per-member final states are separate simulations of the same schedule.
    let up = worst.robust.pwc.to_signal(&base.reference.names);
    for (mb, o) in members.iter().zip(&worst.robust.members) {
        let tr = simulate(&mb.model, &base.x0, &up, 3.0, Method::Rk4 { step_s: 0.01 }).unwrap();
        for (a, b) in tr.final_state().iter().zip(&o.final_state) {
            assert!((a - b).abs() < 1e-12);
        }
    }
    // evaluate_ensemble gives the same figures for the same schedule.
    let problem = EnsembleProblem {
        base: base.clone(),
        objective: Objective::Worst,
        nominal: 0,
    };
    let (ev, on_nominal) =
        evaluate_ensemble(&members, &problem, &worst.robust.pwc, &settings()).unwrap();
    assert_eq!(ev.stats, w);
    assert!((on_nominal.final_state[0] - ev.members[0].final_state[0]).abs() < 1e-12);
}

#[test]
fn bad_ensembles_are_refused_with_the_field() {
    let (members, problem) = gains_problem(Objective::Worst);
    let field = |r: pwc::Result<_>| match r {
        Err(pwc::Error::Input { field, message }) => format!("{field}: {message}"),
        Err(e) => panic!("not an input error: {e}"),
        Ok(()) => panic!("accepted"),
    };
    let solve_ok = |m: &[Member<Linear>], p: &EnsembleProblem| {
        solve_ensemble(m, p, &settings(), &quiet).map(|_| ())
    };
    let e = field(solve_ok(&[], &problem));
    assert!(e.starts_with("ensemble: has no members"), "{e}");
    let mut mixed = members.clone();
    mixed.push(Member::new("2 states", Linear::double_integrator()));
    let e = field(solve_ok(&mixed, &problem));
    assert!(
        e.starts_with("ensemble.members[3]") && e.contains("same states"),
        "{e}"
    );
    let e = field(solve_ok(
        &members,
        &EnsembleProblem {
            nominal: 3,
            ..problem.clone()
        },
    ));
    assert!(e.starts_with("ensemble.nominal"), "{e}");
    let e = field(solve_ok(
        &members,
        &EnsembleProblem {
            objective: Objective::Cvar { level: 1.0 },
            ..problem.clone()
        },
    ));
    assert!(e.starts_with("objective.cvar_level"), "{e}");
    let mut wrong_x0 = members.clone();
    wrong_x0[2].x0 = Some(vec![0.0, 1.0]);
    let e = field(solve_ok(&wrong_x0, &problem));
    assert!(
        e.starts_with("problem.x0") && e.contains("ensemble member 2 ('b=2')"),
        "{e}"
    );
}

#[test]
fn sampling_and_statistics() {
    let pts = latin_hypercube(16, 3, 7);
    for d in 0..3 {
        let mut strata: Vec<usize> = pts.iter().map(|p| (p[d] * 16.0) as usize).collect();
        strata.sort_unstable();
        assert_eq!(strata, (0..16).collect::<Vec<_>>());
    }
    assert_eq!(pts, latin_hypercube(16, 3, 7));
    assert_ne!(pts, latin_hypercube(16, 3, 8));
    let e = [1.0, 5.0, 2.0, 4.0, 3.0];
    assert_eq!(cvar(&e, 0.0), 3.0);
    assert_eq!(cvar(&e, 0.8), 5.0);
    assert!((cvar(&e, 0.5) - (5.0 + 4.0 + 0.5 * 3.0) / 2.5).abs() < 1e-12);
    assert!((quantile(&e, 0.9) - 4.6).abs() < 1e-12);
}
