//! The ODIN solve (or sweep) with every start's outcome, for profiling the NLP (e.g. under
//! `valgrind --tool=callgrind`): `cargo run --release -p pwc-core --example odin_solve -- 2`
//! solves sigma = 2, `-- sweep 1 12` sweeps 1..=12. Prints per start: label, initial error,
//! screened cost, final error, iterations, whether continued (C) and dropped by the racing (d),
//! seconds. Env knobs: PWC_SCREEN, PWC_MAXITER, PWC_KEEP, PWC_FTOL, PWC_ROUND, PWC_DROP, PWC_CHECKS (the
//! `SolveSettings` fields), PWC_QP=updated (`lsq::StepQp::Updated`).

use pwc_core::integrate::Method;
use pwc_core::models::odin::Odin;
use pwc_core::optimize::{solve, sweep, PwcProblem, ScreenCheck, Solution, SolveSettings};
use pwc_core::reference::odin_paper_reference;
use std::time::Instant;

fn print(s: &Solution, verbose: bool) {
    let its: usize = s.starts.iter().map(|o| o.iterations).sum();
    println!(
        "sigma {:2}: error {:.16e} best {} ({} it), starts {} total iterations {its}, phases {:?}",
        s.pwc.sigma(),
        s.final_error_norm,
        s.best_start,
        s.iterations,
        s.starts.len(),
        s.phase_seconds
            .iter()
            .map(|(n, t)| format!("{n} {t:.3}"))
            .collect::<Vec<_>>()
    );
    if verbose {
        for o in &s.starts {
            println!(
                "   {:24} init {:.3e} screened {:.4e} final {:.6e} it {:3} {}{} {:.3} s",
                o.label,
                o.initial_error_norm,
                (2.0 * o.screened_cost).sqrt(),
                o.final_error_norm,
                o.iterations,
                if o.continued { "C" } else { " " },
                if o.dropped { "d" } else { " " },
                o.seconds
            );
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let odin = Odin::default();
    let r = odin_paper_reference(&odin, None, &|_| ()).expect("reference");
    let env = |k: &str, d: usize| std::env::var(k).ok().map_or(d, |v| v.parse().unwrap());
    let d = SolveSettings::default();
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.2 },
        screen_iter: env("PWC_SCREEN", d.screen_iter),
        max_iter: env("PWC_MAXITER", d.max_iter),
        keep: env("PWC_KEEP", d.keep),
        race_round: env("PWC_ROUND", d.race_round),
        // PWC_CHECKS="5:15,10:5:o": the screening's checks as iteration:ratio, ":o" for a check
        // with the other starts ("": none).
        screen_checks: std::env::var("PWC_CHECKS")
            .ok()
            .map_or(d.screen_checks.clone(), |v| {
                (v.split(',').filter(|c| !c.is_empty()))
                    .map(|c| {
                        let f: Vec<&str> = c.split(':').collect();
                        ScreenCheck {
                            iter: f[0].parse().unwrap(),
                            ratio: f[1].parse().unwrap(),
                            with_others: f.get(2) == Some(&"o"),
                        }
                    })
                    .collect()
            }),
        drop_ratio: std::env::var("PWC_DROP")
            .ok()
            .map_or(d.drop_ratio, |v| v.parse().unwrap()),
        nlp: pwc_core::lsq::LevenbergMarquardt(pwc_core::lsq::LsqSettings {
            ftol: std::env::var("PWC_FTOL")
                .ok()
                .map_or(d.nlp.0.ftol, |v| v.parse().unwrap()),
            step_qp: match std::env::var("PWC_QP").as_deref() {
                Ok("updated") => pwc_core::lsq::StepQp::Updated,
                _ => d.nlp.0.step_qp,
            },
            ..d.nlp.0.clone()
        }),
        ..d.clone()
    };
    let verbose = std::env::var("VERBOSE").is_ok();
    let clock = Instant::now();
    if args.first().map(String::as_str) == Some("sweep") {
        let a: usize = args[1].parse().unwrap();
        let b: usize = args[2].parse().unwrap();
        let p = PwcProblem::new(&odin, vec![0.0; 12], r.t_min_s, r.signal.clone(), a);
        let sigmas: Vec<usize> = (a..=b).collect();
        let out = sweep(&odin, &p, &sigmas, &settings, &|_| {});
        let secs = clock.elapsed().as_secs_f64();
        for (_, s) in &out {
            print(s.as_ref().unwrap(), verbose);
        }
        println!("sweep {secs:.3} s");
    } else {
        let sigma: usize = args.first().map_or(2, |s| s.parse().unwrap());
        let p = PwcProblem::new(&odin, vec![0.0; 12], r.t_min_s, r.signal.clone(), sigma);
        let s = solve(&odin, &p, &settings, &|_| {}).unwrap();
        let secs = clock.elapsed().as_secs_f64();
        print(&s, true);
        println!("solve {secs:.3} s");
    }
}
