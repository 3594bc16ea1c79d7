//! The figures of issue 16 (solves near the machine's limit), issue 14 (the bounds of a solved
//! control alone: `bounds odin sigma=2`, `bounds float sigma=2`) and issue 12 (ensembles), each
//! timed (median wall-clock seconds of a few runs) with the quality of its result, printed with
//! the ratio against a stored baseline (`benches/baseline.json`: the main branch of the session's
//! start, measured on this machine, the load stated in the file), plus the scaling tables: time
//! against the number of switchings, the horizon length, the state dimension, the number of
//! threads and the ensemble size. Not run in CI (it takes minutes):
//!
//!     cargo bench --bench figures                       # every figure, ratios to the baseline
//!     cargo bench --bench figures -- odin               # only figures whose name has "odin"
//!     cargo bench --bench figures -- --save FILE.json   # also store the measurements
//!     cargo bench --bench figures -- --baseline FILE.json odin   # ratios against FILE.json
//!
//! "ratio" is baseline seconds / seconds now (> 1: faster), for the wall clock and for the CPU
//! time (user + system: steadier when other jobs share the cores). Each figure's errors (final-state
//! error norms; T* for the reference; the worst member's error for ensembles) are compared with
//! the baseline's, and any larger by more than 1e-4 relative plus the figure's noise level (an
//! absolute error below which results are equal: [`Noise`]) is flagged WORSE. The linear
//! figures also print each start's iterations and the sensitivities' cost per integration step
//! (the "tens of iterations" and "O(n^2) per step").

mod common;

use common::{from_file, pendulum_ensemble};
use nalgebra::DMatrix;
use pwc::assets::build_default;
use pwc::ensemble::solve_ensemble;
use pwc::experiments::odin_settings;
use pwc::integrate::{final_sensitivities, Method};
use pwc::models::odin::Odin;
use pwc::models::{Linear, Pendulum};
use pwc::optimize::{evaluate, solve, sweep, PwcProblem, Solution, SolveSettings, SplitMix};
use pwc::planner::FloatScenario;
use pwc::reference::odin_paper_reference;
use pwc::signal::Signal;
use serde_json::{json, Value};
use std::sync::OnceLock;
use std::time::Instant;

/// The absolute error (in the figure's state units) below which two results are the same: the
/// comparison with the baseline flags WORSE only errors above b (1 + 1e-4) + noise.
#[derive(Clone, Copy)]
enum Noise {
    /// Errors (or T*) far from zero, compared relatively only (ODIN: 1e-2 .. 0.3 m against a
    /// target it cannot reach with few switchings; the reference's T*; linear n >= 16; the
    /// ensembles' worst members).
    Relative,
    /// The float's final errors in metres: 1e-9 .. 1e-7 m where its aim is reachable, solver
    /// noise (the Levenberg-Marquardt stops on relative decrease, so where it stops at that
    /// level moves with any change of the optimisation path). 1e-6 m: a micrometre, 4e-10 of the
    /// planner's 400 m goal tolerance and ~1e-11 of the track; any two errors below it are
    /// equally "reached" (the baseline's largest is 9.7e-8 m, at 40 switchings).
    FloatMetres,
    /// Targets reached to rounding (the pendulum, linear n = 4: 1e-15 .. 5e-12 in rad, rad/s
    /// or the linear state's units): 1e-9, far below any error an optimisation would leave
    /// and far above the integration's rounding over the horizon.
    Reached,
}

impl Noise {
    fn absolute(self) -> f64 {
        match self {
            Noise::Relative => 1e-12,
            Noise::FloatMetres => 1e-6,
            Noise::Reached => 1e-9,
        }
    }
}

/// True if `now` is worse than the baseline's `base` beyond 1e-4 relative and the noise level.
fn worse(now: f64, base: f64, noise: Noise) -> bool {
    now > base * (1.0 + 1e-4) + noise.absolute()
}

/// One measured figure: median seconds (wall clock and CPU), the result's errors, seconds per
/// phase (of one run).
struct Figure {
    name: String,
    table: &'static str,
    seconds: f64,
    cpu_seconds: f64,
    errors: Vec<f64>,
    noise: Noise,
    phases: Vec<(String, f64)>,
}

/// CPU seconds (user + system) of this process so far, from /proc/self/stat (100 ticks/s; 0
/// where there is no /proc). On a shared machine CPU time is steadier than wall-clock time.
fn cpu_seconds() -> f64 {
    std::fs::read_to_string("/proc/self/stat")
        .ok()
        .and_then(|s| {
            // Fields after the command name (which is in parentheses): utime and stime are
            // the 12th and 13th.
            let rest = s.rsplit_once(')')?.1;
            let f: Vec<f64> = rest
                .split_whitespace()
                .skip(11)
                .take(2)
                .filter_map(|v| v.parse().ok())
                .collect();
            Some(f.iter().sum::<f64>() / 100.0)
        })
        .unwrap_or(0.0)
}

/// Runs `f` `reps` times; the median wall-clock and CPU times, the errors and phases of the
/// last run.
fn measure(
    reps: usize,
    threads: usize,
    f: &mut (dyn FnMut() -> (Vec<f64>, Vec<(String, f64)>) + Send),
) -> (f64, f64, Vec<f64>, Vec<(String, f64)>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let (mut times, mut cpus) = (vec![], vec![]);
    let mut last = (vec![], vec![]);
    for _ in 0..reps.max(1) {
        let (t0, c0) = (Instant::now(), cpu_seconds());
        last = pool.install(&mut *f);
        times.push(t0.elapsed().as_secs_f64());
        cpus.push(cpu_seconds() - c0);
    }
    times.sort_by(f64::total_cmp);
    cpus.sort_by(f64::total_cmp);
    (times[times.len() / 2], cpus[cpus.len() / 2], last.0, last.1)
}

fn solved(sol: &Solution) -> (Vec<f64>, Vec<(String, f64)>) {
    (vec![sol.final_error_norm], sol.phase_seconds.clone())
}

fn swept(rows: &[(usize, pwc::error::Result<Solution>)]) -> (Vec<f64>, Vec<(String, f64)>) {
    let errors = rows
        .iter()
        .map(|(_, r)| r.as_ref().map_or(f64::NAN, |s| s.final_error_norm))
        .collect();
    (errors, vec![])
}

/// A seeded random stable linear system: A = 0.8 sqrt(3/n) U - I (U uniform in [-1, 1]: its
/// eigenvalues lie in a disc of radius ~0.8 around -1), B uniform in [-1, 1] (n x 2); the
/// reference is two sines sampled every T/50 over T = 10 s, RK4 steps of 0.05 s, 4 switchings.
fn linear_problem(n: usize) -> (Linear, PwcProblem, SolveSettings) {
    let mut rng = SplitMix(n as u64);
    let mut u = |scale: f64| scale * (2.0 * rng.next_f64() - 1.0);
    let a = DMatrix::from_fn(n, n, |i, j| {
        u(0.8 * (3.0 / n as f64).sqrt()) - if i == j { 1.0 } else { 0.0 }
    });
    let b = DMatrix::from_fn(n, 2, |_, _| u(1.0));
    let sys = Linear::new(a, b).unwrap();
    let horizon = 10.0;
    let knots: Vec<f64> = (0..=50).map(|k| horizon * k as f64 / 50.0).collect();
    let values = knots[..50]
        .iter()
        .map(|t| {
            let w = 2.0 * std::f64::consts::PI * t / horizon;
            vec![0.8 * w.sin(), 0.6 * (2.0 * w).cos()]
        })
        .collect();
    let reference = Signal::new(vec!["u1".into(), "u2".into()], knots, values).unwrap();
    let problem = PwcProblem::new(&sys, vec![0.0; n], horizon, reference, 4);
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.05 },
        ..Default::default()
    };
    (sys, problem, settings)
}

/// The pendulum tracking a square wave of period 1 s over 5 k s (4 switchings, steps 0.01 s).
fn pendulum_horizon(k: usize) -> (Pendulum, PwcProblem, SolveSettings) {
    let sys = Pendulum::default();
    let horizon = 5.0 * k as f64;
    let knots: Vec<f64> = (0..=10 * k).map(|i| 0.5 * i as f64).collect();
    let values = (0..10 * k)
        .map(|i| vec![if i % 2 == 0 { 1.5 } else { -1.5 }])
        .collect();
    let reference = Signal::new(vec!["u".into()], knots, values).unwrap();
    let problem = PwcProblem::new(&sys, vec![0.3, 0.0], horizon, reference, 4);
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.01 },
        ..Default::default()
    };
    (sys, problem, settings)
}

/// The iterations of each start of a linear solve and the cost of one sensitivity evaluation
/// (what an iteration costs) at its solution, per integration step: the fastest of 21 calls
/// (wall clock, one thread: the least disturbed by other jobs).
fn linear_notes(sys: &Linear, p: &PwcProblem, st: &SolveSettings, sol: &Solution) -> String {
    let iterations: Vec<String> = sol
        .starts
        .iter()
        .map(|s| format!("{} {}", s.label, s.iterations))
        .collect();
    let steps = sol.trajectory.t.len().saturating_sub(1).max(1);
    let fastest = (0..21)
        .map(|_| {
            let t0 = Instant::now();
            final_sensitivities(sys, &p.x0, &sol.pwc, st.method).unwrap();
            t0.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min);
    format!(
        "iterations per start: {}; one sensitivity evaluation {:.1} us = {:.3} us per step ({steps} steps)",
        iterations.join(", "),
        fastest * 1e6,
        fastest * 1e6 / steps as f64
    )
}

/// Every figure whose name contains `filter`, measured in order (a problem that needs a
/// solve or data of its own is built only if one of its figures is wanted).
fn figures(filter: &str) -> Vec<Figure> {
    let mut out = vec![];
    let wanted = |name: &str| name.contains(filter);
    let mut add =
        |name: String,
         table: &'static str,
         reps: usize,
         threads: usize,
         noise: Noise,
         f: &mut (dyn FnMut() -> (Vec<f64>, Vec<(String, f64)>) + Send)| {
            if !wanted(&name) {
                return;
            }
            eprintln!("measuring {name} ...");
            let (seconds, cpu_seconds, errors, phases) = measure(reps, threads, f);
            eprintln!(
                "  {seconds:.3} s (CPU {cpu_seconds:.2} s), errors {:?}",
                errors
                    .iter()
                    .map(|e| format!("{e:.4e}"))
                    .collect::<Vec<_>>()
            );
            out.push(Figure {
                name,
                table,
                seconds,
                cpu_seconds,
                errors,
                noise,
                phases,
            });
        };
    let odin = Odin::default();
    // The time-optimal reference, computed once by its own figure or on first use.
    let odin_reference = OnceLock::new();
    add(
        "odin time-optimal reference".into(),
        "issue 16",
        2,
        2,
        Noise::Relative,
        &mut || {
            let r = odin_paper_reference(&odin, None, &|_| ()).unwrap();
            let v = (vec![r.t_min_s], vec![]);
            let _ = odin_reference.set(r);
            v
        },
    );
    let odin_problem = |sigma| {
        let r = odin_reference.get_or_init(|| odin_paper_reference(&odin, None, &|_| ()).unwrap());
        PwcProblem::new(&odin, vec![0.0; 12], r.t_min_s, r.signal.clone(), sigma)
    };
    for (sigma, reps) in [(2usize, 3usize), (10, 2)] {
        for threads in [2usize, 1] {
            let name = format!("odin sigma={sigma} threads={threads}");
            if wanted(&name) {
                let p = odin_problem(sigma);
                add(
                    name,
                    "issue 16",
                    reps,
                    threads,
                    Noise::Relative,
                    &mut || solved(&solve(&odin, &p, &odin_settings(), &|_| {}).unwrap()),
                );
            }
        }
    }
    // The opt-in step QP by factor updates (`[solver] step_qp = "updated"`, lsq::StepQp): what
    // it would gain as the default (its results differ: docs/method.md).
    let updated = || {
        let mut s = odin_settings();
        s.nlp.0.step_qp = pwc::lsq::StepQp::Updated;
        s
    };
    let name = "odin sigma=10 step_qp=updated".to_string();
    if wanted(&name) {
        let p = odin_problem(10);
        add(name, "issue 16", 2, 2, Noise::Relative, &mut || {
            solved(&solve(&odin, &p, &updated(), &|_| {}).unwrap())
        });
    }
    let name = "odin sweep 1..12 step_qp=updated".to_string();
    if wanted(&name) {
        let (p, sigmas): (_, Vec<usize>) = (odin_problem(2), (1..=12).collect());
        add(name, "issue 16", 1, 2, Noise::Relative, &mut || {
            swept(&sweep(&odin, &p, &sigmas, &updated(), &|_| {}))
        });
    }
    // The bounds of a solved control alone (issue 14): `evaluate` integrates the reference and
    // the control and computes every bound; the bounds are nearly all of it.
    if wanted("bounds odin sigma=2") {
        let p = odin_problem(2);
        let sol = solve(&odin, &p, &odin_settings(), &|_| {}).unwrap();
        add(
            "bounds odin sigma=2".into(),
            "issue 14",
            5,
            2,
            Noise::Relative,
            &mut || {
                let s = evaluate(&odin, &p, &sol.pwc, &odin_settings()).unwrap();
                (vec![s.bounds.bound_best], s.phase_seconds)
            },
        );
    }
    let sigmas: Vec<usize> = (1..=12).collect();
    for threads in [2usize, 1] {
        let name = format!("odin sweep 1..12 threads={threads}");
        if wanted(&name) {
            let p = odin_problem(2);
            add(name, "issue 16", 1, threads, Noise::Relative, &mut || {
                swept(&sweep(&odin, &p, &sigmas, &odin_settings(), &|_| {}))
            });
        }
    }
    // The float's currents and planned reference, built on first use.
    let float_data = OnceLock::new();
    let sc = FloatScenario::default();
    let float_problem = |sigma| {
        let (float, reference) = float_data.get_or_init(|| build_default(&|_| ()).unwrap());
        let x0 = float.state_of_lonlat(sc.start_lonlat).unwrap();
        let p = PwcProblem::new(float, x0, sc.horizon_s, reference.depths.clone(), sigma);
        (float, p)
    };
    if wanted("bounds float sigma=2") {
        let (float, p) = float_problem(2);
        let sol = solve(float, &p, &SolveSettings::default(), &|_| {}).unwrap();
        add(
            "bounds float sigma=2".into(),
            "issue 14",
            5,
            2,
            Noise::FloatMetres,
            &mut || {
                let s = evaluate(float, &p, &sol.pwc, &SolveSettings::default()).unwrap();
                (vec![s.bounds.bound_best], s.phase_seconds)
            },
        );
    }
    if wanted("float sigma=8") {
        let (float, p) = float_problem(8);
        add(
            "float sigma=8".into(),
            "issue 16",
            3,
            2,
            Noise::FloatMetres,
            &mut || solved(&solve(float, &p, &SolveSettings::default(), &|_| {}).unwrap()),
        );
    }
    if wanted("float sweep 1..12") {
        let (float, p) = float_problem(8);
        add(
            "float sweep 1..12".into(),
            "issue 16",
            2,
            2,
            Noise::FloatMetres,
            &mut || {
                swept(&sweep(
                    float,
                    &p,
                    &sigmas,
                    &SolveSettings::default(),
                    &|_| {},
                ))
            },
        );
    }
    for sigma in [1usize, 2, 5, 10, 20, 40] {
        let name = format!("float switchings={sigma}");
        if wanted(&name) {
            let (float, p) = float_problem(sigma);
            add(
                name,
                "time against the number of switchings (float)",
                1,
                2,
                Noise::FloatMetres,
                &mut || solved(&solve(float, &p, &SolveSettings::default(), &|_| {}).unwrap()),
            );
        }
    }
    for k in [1usize, 4, 16] {
        let (sys, p, st) = pendulum_horizon(k);
        add(
            format!("pendulum horizon x{k}"),
            "time against the horizon (pendulum, 4 switchings, 500 k steps)",
            2,
            2,
            Noise::Reached,
            &mut || solved(&solve(&sys, &p, &st, &|_| {}).unwrap()),
        );
    }
    let mut notes = vec![];
    for n in [4usize, 16, 64] {
        let (sys, p, st) = linear_problem(n);
        let noise = if n == 4 {
            Noise::Reached
        } else {
            Noise::Relative
        };
        let mut last = None;
        add(
            format!("linear n={n}"),
            "time against the state dimension (random stable linear, 2 inputs, 4 switchings)",
            1,
            2,
            noise,
            &mut || {
                let sol = solve(&sys, &p, &st, &|_| {}).unwrap();
                let v = solved(&sol);
                last = Some(sol);
                v
            },
        );
        if let Some(sol) = last {
            notes.push(format!(
                "linear n={n}: {}",
                linear_notes(&sys, &p, &st, &sol)
            ));
        }
    }
    for (name, text) in [
        (
            "ensemble float 16 members sigma=8",
            include_str!("../examples/float_ensemble.toml"),
        ),
        (
            "ensemble odin 16 members sigma=2",
            include_str!("../examples/odin_ensemble.toml"),
        ),
    ] {
        if !wanted(name) {
            continue;
        }
        let (ms, ep, st) = from_file(text);
        add(name.into(), "issue 12", 2, 2, Noise::Relative, &mut || {
            let s = solve_ensemble(&ms, &ep, &st, &|_| {}).unwrap();
            (vec![s.robust.stats.worst_error], s.phase_seconds)
        });
    }
    for m in [1usize, 4, 16, 64] {
        let (ms, ep, st) = pendulum_ensemble(m);
        add(
            format!("ensemble pendulum M={m}"),
            "time against the ensemble size (pendulum, worst member, 3 switchings)",
            2,
            2,
            Noise::Reached,
            &mut || {
                let s = solve_ensemble(&ms, &ep, &st, &|_| {}).unwrap();
                (vec![s.robust.stats.worst_error], s.phase_seconds)
            },
        );
    }
    for note in notes {
        eprintln!("{note}");
    }
    out
}

fn load() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

/// The baseline's figures by name: `path`, or else `benches/baseline.json`.
fn baseline(path: Option<&str>) -> (Value, Vec<Value>) {
    let stored = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/baseline.json");
    let v: Value = std::fs::read_to_string(path.unwrap_or(stored))
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or(Value::Null);
    let figs = v["figures"].as_array().cloned().unwrap_or_default();
    (v, figs)
}

fn print(figs: &[Figure], base: &[Value], load_before: &str, load_after: &str) {
    let find = |name: &str| base.iter().find(|b| b["name"] == name);
    let mut table = "";
    for f in figs {
        if f.table != table {
            table = f.table;
            println!("\n## {table}\n");
            println!(
                "{:<40} {:>8} {:>8} {:>7} {:>7} {:>7} {:>7}  errors (baseline)",
                "figure", "wall s", "base", "ratio", "CPU s", "base", "ratio"
            );
        }
        let b = find(&f.name);
        let bs = b.and_then(|b| b["seconds"].as_f64());
        let bc = b.and_then(|b| b["cpu_seconds"].as_f64());
        let be: Vec<f64> = b
            .and_then(|b| b["errors"].as_array())
            .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
            .unwrap_or_default();
        let flagged = f
            .errors
            .iter()
            .zip(&be)
            .any(|(e, b)| worse(*e, *b, f.noise));
        let errs: Vec<String> = f.errors.iter().map(|e| format!("{e:.4e}")).collect();
        let berrs: Vec<String> = be.iter().map(|e| format!("{e:.4e}")).collect();
        let ratio = |b: Option<f64>, now: f64| b.map_or("-".into(), |s| format!("{:.2}x", s / now));
        println!(
            "{:<40} {:>8.3} {:>8} {:>7} {:>7.2} {:>7} {:>7}  {} ({}){}",
            f.name,
            f.seconds,
            bs.map_or("-".into(), |s| format!("{s:.3}")),
            ratio(bs, f.seconds),
            f.cpu_seconds,
            bc.map_or("-".into(), |s| format!("{s:.2}")),
            ratio(bc, f.cpu_seconds),
            errs.join(" "),
            berrs.join(" "),
            if flagged { "  WORSE" } else { "" }
        );
    }
    let pairs: Vec<(String, f64)> = figs
        .iter()
        .filter_map(|f| {
            let one = f.name.replace("threads=2", "threads=1");
            let g = figs.iter().find(|g| g.name == one && one != f.name)?;
            Some((f.name.replace(" threads=2", ""), g.seconds / f.seconds))
        })
        .collect();
    if !pairs.is_empty() {
        println!("\n## threads: 2 against 1\n");
        for (name, r) in pairs {
            println!("{name:<44} {r:.2}x");
        }
    }
    println!("\nload average before {load_before}, after {load_after} (1, 5, 15 min; 2 cores)");
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let value_of = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let (save, base_path) = (value_of("--save"), value_of("--baseline"));
    // The filter: the first argument that is neither a flag nor a flag's value (cargo passes
    // `--bench` itself).
    let filter = args
        .iter()
        .enumerate()
        .find(|(i, a)| {
            !a.starts_with("--")
                && (*i == 0 || !["--save", "--baseline"].contains(&args[*i - 1].as_str()))
        })
        .map(|(_, a)| a.clone())
        .unwrap_or_default();
    let load_before = load();
    let figs = figures(&filter);
    let load_after = load();
    let (bv, base) = baseline(base_path.as_deref());
    if let Some(c) = bv["commit"].as_str() {
        println!(
            "baseline: {c}, load {} .. {}",
            bv["load_before"].as_str().unwrap_or("?"),
            bv["load_after"].as_str().unwrap_or("?")
        );
    }
    print(&figs, &base, &load_before, &load_after);
    if let Some(path) = save {
        let v = json!({
            "commit": std::env::var("PWC_BENCH_COMMIT").unwrap_or_else(|_| "unknown".into()),
            "machine": "2 cores shared with other builds",
            "load_before": load_before,
            "load_after": load_after,
            "figures": figs.iter().map(|f| json!({
                "name": f.name,
                "seconds": f.seconds,
                "cpu_seconds": f.cpu_seconds,
                "errors": f.errors,
                "phases": f.phases.iter().map(|(k, v)| json!([k, v])).collect::<Vec<_>>(),
            })).collect::<Vec<_>>(),
        });
        std::fs::write(&path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        println!("saved {path}");
    }
}
