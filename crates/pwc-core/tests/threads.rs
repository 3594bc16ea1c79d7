//! Results do not depend on the number of threads: the sensitivities' lane chunks
//! ([`pwc::integrate::final_sensitivities`] on a model with more than 9 directions per piece:
//! ODIN's 17 as 9 + 8), a solve with its nested solve and racing, and a sweep's pipelined counts
//! give bitwise the same numbers on one thread and on two.
use pwc::integrate::{final_sensitivities, Method};
use pwc::models::odin::Odin;
use pwc::optimize::{solve, sweep, PwcProblem, ScreenCheck, Solution, SolveSettings};
use pwc::reference::odin_paper_reference;
use pwc::signal::{Pwc, Signal};
use pwc_core as pwc;

fn on_threads<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
        .install(f)
}

/// A control of ODIN's eight thrusters over 3 s with four switchings, two of them close (pieces
/// shorter than a step, grouped with their neighbours).
fn odin_pwc() -> Pwc {
    let v = |k: f64| (1..=8).map(|j| (0.7 * j as f64 + k).sin() * 4.0).collect();
    Pwc::new(
        vec![0.4, 0.43, 1.7, 2.2],
        vec![v(0.0), v(1.0), v(2.0), v(3.0), v(4.0)],
        3.0,
    )
    .unwrap()
}

fn odin_reference() -> Signal {
    let v = |k: f64| (1..=8).map(|j| (1.3 * j as f64 - k).cos() * 5.0).collect();
    let names = (1..=8).map(|j| format!("T{j}")).collect();
    Signal::new(
        names,
        vec![0.0, 0.7, 1.1, 2.0, 2.6, 3.0],
        vec![v(0.0), v(1.0), v(2.0), v(3.0), v(4.0)],
    )
    .unwrap()
}

/// Everything a solve reports of its result and starts but the timings, as bits (NaN equals NaN).
fn digest(s: &Solution) -> Vec<u64> {
    let mut d = vec![s.final_error_norm, s.bounds.bound_best];
    d.extend(&s.pwc.switching_times);
    d.extend(s.pwc.values.iter().flatten());
    for o in &s.starts {
        d.extend([
            o.initial_error_norm,
            o.final_error_norm,
            o.iterations as f64,
        ]);
        d.push(f64::from(u8::from(o.continued)));
        d.push(f64::from(u8::from(o.dropped)));
    }
    d.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn sensitivities_are_bitwise_the_same_on_one_and_two_threads() {
    let odin = Odin::default();
    for method in [
        Method::Rk4 { step_s: 0.05 },
        Method::Dopri {
            rtol: 1e-9,
            atol: 1e-9,
            max_step_s: 0.2,
        },
    ] {
        let run = || final_sensitivities(&odin, &[0.0; 12], &odin_pwc(), method).unwrap();
        let (a, b) = (on_threads(1, run), on_threads(2, run));
        assert_eq!(a.x_final, b.x_final);
        assert_eq!(a.d_times, b.d_times);
        assert_eq!(a.d_values, b.d_values);
        assert_eq!(a.steps, b.steps);
        assert_eq!(a.x_knots, b.x_knots);
    }
}

#[test]
fn a_solve_and_a_sweep_are_bitwise_the_same_on_one_and_two_threads() {
    let odin = Odin::default();
    let problem = PwcProblem::new(&odin, vec![0.0; 12], 3.0, odin_reference(), 2);
    // Few iterations: the schedule (nested solve, racing, pipelined counts) is what is tested.
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.1 },
        max_iter: 12,
        screen_iter: 4,
        bound_grid: 60,
        ..Default::default()
    };
    let one = || digest(&solve(&odin, &problem, &settings, &|_| {}).unwrap());
    assert_eq!(on_threads(1, one), on_threads(2, one));
    let swept = || {
        sweep(&odin, &problem, &[1, 2, 3], &settings, &|_| {})
            .iter()
            .flat_map(|(_, r)| digest(r.as_ref().unwrap()))
            .collect::<Vec<u64>>()
    };
    assert_eq!(on_threads(1, swept), on_threads(2, swept));
}

/// The racing of the continued starts in rounds (`SolveSettings::race_round`) on the paper's
/// ODIN problem with 2 switchings: without drops it changes nothing (the paused runs take the
/// uninterrupted steps); with the default drops every start that survives ends bitwise where it
/// ended without them, every dropped one stopped with fewer iterations behind the best, and the
/// outcome is the same on one thread and on two.
#[test]
fn racing_in_rounds_drops_only_starts_behind_and_keeps_the_others_bitwise() {
    let odin = Odin::default();
    let r = odin_paper_reference(&odin, None, &|_| ()).unwrap();
    let problem = PwcProblem::new(&odin, vec![0.0; 12], r.t_min_s, r.signal, 2);
    // Without the screening's check (its own test below).
    let settings = |race_round: usize, drop_ratio: f64| SolveSettings {
        method: Method::Rk4 { step_s: 0.2 },
        race_round,
        drop_ratio,
        screen_checks: vec![],
        ..Default::default()
    };
    let (odin, problem) = (&odin, &problem);
    let run = |st: SolveSettings| move || solve(odin, problem, &st, &|_| {}).unwrap();
    let whole = on_threads(2, run(settings(0, f64::INFINITY)));
    let paused = on_threads(2, run(settings(10, f64::INFINITY)));
    assert_eq!(digest(&whole), digest(&paused));
    assert!(whole.starts.iter().all(|o| !o.dropped));
    let d = SolveSettings::default();
    let raced = on_threads(2, run(settings(d.race_round, d.drop_ratio)));
    let raced_1 = on_threads(1, run(settings(d.race_round, d.drop_ratio)));
    assert_eq!(digest(&raced), digest(&raced_1));
    assert_eq!(
        raced.final_error_norm.to_bits(),
        whole.final_error_norm.to_bits()
    );
    let best = raced
        .starts
        .iter()
        .map(|o| o.cost)
        .fold(f64::INFINITY, f64::min);
    let mut dropped = 0;
    for (r, w) in raced.starts.iter().zip(&whole.starts) {
        assert_eq!(r.label, w.label);
        if r.dropped {
            dropped += 1;
            assert!(r.continued && r.iterations < w.iterations, "{}", r.label);
            assert!(r.cost > best, "{}: {} vs {best}", r.label, r.cost);
        } else {
            assert_eq!(
                (r.final_error_norm.to_bits(), r.iterations),
                (w.final_error_norm.to_bits(), w.iterations),
                "{}",
                r.label
            );
        }
    }
    assert!(dropped >= 1, "no start was dropped");
}

/// The screening's checks (`SolveSettings::screen_checks`) on the paper's ODIN problem with
/// 2 switchings: at ratios that drop none they change nothing (the paused screenings take the
/// uninterrupted steps); at the default every start they keep ends bitwise where it ended
/// without them, every dropped one stopped at one of the checks, never continued, behind the
/// `keep` best screened, and each check drops some; the same on one thread and on two.
#[test]
fn the_screening_checks_drop_only_starts_far_behind_and_keep_the_others_bitwise() {
    let odin = Odin::default();
    let r = odin_paper_reference(&odin, None, &|_| ()).unwrap();
    let problem = PwcProblem::new(&odin, vec![0.0; 12], r.t_min_s, r.signal, 2);
    let settings = |screen_checks: Vec<ScreenCheck>| SolveSettings {
        method: Method::Rk4 { step_s: 0.2 },
        screen_checks,
        ..Default::default()
    };
    let (odin, problem) = (&odin, &problem);
    let run = |st: SolveSettings| move || solve(odin, problem, &st, &|_| {}).unwrap();
    let whole = on_threads(2, run(settings(vec![])));
    let d = SolveSettings::default();
    // Finite: the checks run and pass every start.
    let lax = d
        .screen_checks
        .iter()
        .map(|c| ScreenCheck { ratio: 1e200, ..*c });
    let none = on_threads(2, run(settings(lax.collect())));
    assert_eq!(digest(&whole), digest(&none));
    let checked = on_threads(2, run(settings(d.screen_checks.clone())));
    assert_eq!(
        digest(&checked),
        digest(&on_threads(1, run(settings(d.screen_checks.clone()))))
    );
    assert_eq!(
        checked.final_error_norm.to_bits(),
        whole.final_error_norm.to_bits()
    );
    let mut screened: Vec<f64> = checked
        .starts
        .iter()
        .filter(|o| !o.dropped || o.continued)
        .map(|o| o.screened_cost)
        .collect();
    screened.sort_by(f64::total_cmp);
    let kth = screened[d.keep - 1];
    let mut dropped_at = vec![0; d.screen_checks.len()];
    for (c, w) in checked.starts.iter().zip(&whole.starts) {
        assert_eq!(c.label, w.label);
        if c.dropped && !c.continued {
            let at = d.screen_checks.iter().position(|k| k.iter == c.iterations);
            let at = at.unwrap_or_else(|| panic!("{} stopped at {}", c.label, c.iterations));
            dropped_at[at] += 1;
            assert!(c.screened_cost > kth, "{}", c.label);
            assert!(!w.continued, "{} was continued without the checks", c.label);
        } else {
            assert_eq!(
                (c.final_error_norm.to_bits(), c.iterations, c.continued),
                (w.final_error_norm.to_bits(), w.iterations, w.continued),
                "{}",
                c.label
            );
        }
    }
    assert!(
        dropped_at.iter().all(|&n| n >= 1),
        "drops at the checks: {dropped_at:?}"
    );
}
