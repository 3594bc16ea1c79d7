//! The sea floor in ensemble solves (issue 12): the schedule that every member flies is kept
//! `floor_clearance_m` above the floor under every member's own track (the shallowest of the
//! members' per-piece ceilings), for the worst-member (cone programs) and the mean
//! (Levenberg-Marquardt) objectives, checked on separate simulations of each member; a member
//! whose track strands is an error naming it.
use pwc::ensemble::{solve_ensemble, EnsembleProblem, Member, Objective};
use pwc::integrate::{simulate, Method};
use pwc::models::float::Float;
use pwc::ocean::{Bank, ShearedCurrent};
use pwc::optimize::{PwcProblem, SolveSettings};
use pwc::signal::{Pwc, Signal};

const HORIZON_S: f64 = 36_000.0;
const CLEARANCE_M: f64 = 50.0;

/// A float over the sheared flow with 50 m clearance, over a bank rising to `top_m` at `at`
/// (grid m) if given, with a vertical speed of 0.1 m/s.
fn float(bank: Option<([f64; 2], f64)>) -> Float<ShearedCurrent> {
    let c = ShearedCurrent {
        bank: bank.map(|(at, top_m)| Bank {
            x_m: at[0],
            y_m: at[1],
            radius_m: 600.0,
            top_m,
        }),
        ..ShearedCurrent::default()
    };
    Float::new(c.clone(), c.t0)
        .unwrap()
        .with_transit(0.1, None)
        .unwrap()
        .with_floor_clearance(CLEARANCE_M)
        .unwrap()
}

fn method() -> Method {
    Method::Rk4 { step_s: 600.0 }
}

/// Aimed at where 10 h at 1500 m takes the float (2.16 km along -y, across the bank at
/// (0, -1000) m), 2 switchings.
fn problem(objective: Objective) -> EnsembleProblem {
    let flat = float(None);
    let surface = Signal::new(vec!["depth".into()], vec![0.0, HORIZON_S], vec![vec![0.0]]).unwrap();
    let deep = Signal::new(
        vec!["depth".into()],
        vec![0.0, HORIZON_S],
        vec![vec![1500.0]],
    )
    .unwrap();
    let aim = simulate(&flat, &[0.0, 0.0], &deep, HORIZON_S, method()).unwrap();
    EnsembleProblem {
        base: PwcProblem {
            target: Some(aim.final_state().to_vec()),
            min_dwell_s: 1800.0,
            ..PwcProblem::new(&flat, vec![0.0, 0.0], HORIZON_S, surface, 2)
        },
        objective,
        nominal: 0,
    }
}

fn settings() -> SolveSettings {
    SolveSettings {
        method: method(),
        ..SolveSettings::default()
    }
}

/// The least clearance (m) above the floor of `floor` of `pwc` flown by `f`, from a separate
/// simulation.
fn clearance(f: &Float<ShearedCurrent>, floor: &Float<ShearedCurrent>, pwc: &Pwc) -> f64 {
    let u = pwc.to_signal(&["depth".into()]);
    let tr = simulate(f, &[0.0, 0.0], &u, HORIZON_S, method()).unwrap();
    floor.min_clearance_m(&u, &tr).unwrap()
}

#[test]
fn one_members_bank_keeps_the_shared_schedule_above_it_for_every_member() {
    let bank = ([0.0, -1000.0], 400.0);
    for objective in [Objective::Worst, Objective::Mean] {
        let free = vec![
            Member::new("flat", float(None)),
            Member::new("flat too", float(None)),
        ];
        // The banked member is the nominal one: the schedule solved on it alone (the report's
        // comparison) can be flown by the flat member too. (The flat member's own schedule
        // could not be flown by the banked one: below its floor there are no currents.)
        let fenced = vec![
            Member::new("banked", float(Some(bank))),
            Member::new("flat", float(None)),
        ];
        let ep = problem(objective);
        let unconstrained = solve_ensemble(&free, &ep, &settings(), &|_| {}).unwrap();
        let kept = solve_ensemble(&fenced, &ep, &settings(), &|_| {}).unwrap();
        // Without the bank the schedule runs deep across it: below the banked member's floor.
        // (The flat track, with the banked floor: below it the banked member has no currents.)
        let over = clearance(&free[0].model, &fenced[0].model, &unconstrained.robust.pwc);
        assert!(
            over < 0.0,
            "{objective:?}: unconstrained clearance {over} m"
        );
        // With it every member keeps the clearance all along its own track.
        for mb in &fenced {
            let c = clearance(&mb.model, &mb.model, &kept.robust.pwc);
            assert!(
                c >= CLEARANCE_M - 1e-6,
                "{objective:?} '{}': {c} m",
                mb.label
            );
        }
        assert!(
            kept.robust.stats.worst_error > unconstrained.robust.stats.worst_error,
            "{objective:?}: the floor costs accuracy"
        );
    }
}

#[test]
fn a_member_whose_track_strands_is_an_error_naming_it() {
    // A bank rising to 20 m right under the second member's start: no depth keeps 50 m.
    let members = vec![
        Member::new("flat", float(None)),
        Member::new("on the bank", float(Some(([0.0, 0.0], 20.0)))),
    ];
    let err = solve_ensemble(&members, &problem(Objective::Worst), &settings(), &|_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("ensemble member 1 ('on the bank')") && err.contains("strands"),
        "{err}"
    );
}
