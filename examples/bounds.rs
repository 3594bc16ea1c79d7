//! Measures the Theorem-1 and eq. (16) bounds on the paper's two examples (ODIN with 2 switchings,
//! the float with 8), with their timings. The solved PWC controls are cached in
//! `$PWC_BOUNDS_CACHE` (default `pwc-bounds-cache` in the system's temporary folder) so that re-runs only time the bounds.
//!
//!     cargo run --release --example bounds [odin|float]
//!
//! `PWC_CPU=reps` prints the CPU time (all threads, median of reps runs) of each part instead;
//! `PWC_SEARCH_INTERVALS`, `PWC_MAX_EVALS` and `PWC_ROUNDS` override the scaling search's settings,
//! `PWC_FULL_MATRIX=segments` adds the full-matrix Theorem 1 (`bound::sdp`).

use pwc::assets::build_default;
use pwc::bound::{bounds, eq16, theorem1, BoundFigures, BoundSettings, ScalingSettings};
use pwc::integrate::simulate;
use pwc::lognorm::Norm;
use pwc::models::odin::Odin;
use pwc::optimize::{solve, PwcProblem, SolveSettings};
use pwc::planner::FloatScenario;
use pwc::reference::odin_paper_reference;
use pwc::signal::{Pwc, Signal};
use pwc::system::System;
use std::path::PathBuf;
use std::time::Instant;

fn cache_dir() -> PathBuf {
    let d = std::env::var_os("PWC_BOUNDS_CACHE")
        .map(PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("pwc-bounds-cache"));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The reference (cached as CSV) and the solved PWC control (cached as JSON).
fn cached<S: System>(
    sys: &S,
    name: &str,
    reference: &dyn Fn() -> (Signal, f64, Vec<f64>),
    sigma: usize,
) -> (Signal, f64, Vec<f64>, Pwc) {
    let d = cache_dir();
    let (rp, pp) = (
        d.join(format!("{name}-ref.csv")),
        d.join(format!("{name}-pwc.json")),
    );
    let meta = d.join(format!("{name}-meta.json"));
    if rp.exists() && pp.exists() && meta.exists() {
        let r = Signal::read_csv(&rp).unwrap();
        let pwc: Pwc = serde_json::from_str(&std::fs::read_to_string(&pp).unwrap()).unwrap();
        let (t, x0): (f64, Vec<f64>) =
            serde_json::from_str(&std::fs::read_to_string(&meta).unwrap()).unwrap();
        return (r, t, x0, pwc);
    }
    let (r, t, x0) = reference();
    let problem = PwcProblem::new(sys, x0.clone(), t, r.clone(), sigma);
    let c = Instant::now();
    let sol = solve(sys, &problem, &SolveSettings::default(), &|_| {}).unwrap();
    eprintln!(
        "{name}: solved sigma = {sigma} in {:.1} s, final error {:.4e}",
        c.elapsed().as_secs_f64(),
        sol.final_error_norm
    );
    std::fs::write(&rp, r.to_csv()).unwrap();
    std::fs::write(&pp, serde_json::to_string(&sol.pwc).unwrap()).unwrap();
    std::fs::write(&meta, serde_json::to_string(&(t, x0.clone())).unwrap()).unwrap();
    (r, t, x0, sol.pwc)
}

/// CPU nanoseconds of all threads of this process so far (Linux: /proc/self/task/*/schedstat).
fn cpu_ns() -> u64 {
    std::fs::read_dir("/proc/self/task")
        .map(|d| {
            d.filter_map(|e| e.ok())
                .filter_map(|e| std::fs::read_to_string(e.path().join("schedstat")).ok())
                .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
                .sum()
        })
        .unwrap_or(0)
}

fn final_error(xr: &pwc::integrate::Trajectory, xp: &pwc::integrate::Trajectory) -> Vec<f64> {
    xp.final_state()
        .iter()
        .zip(xr.final_state())
        .map(|(a, b)| a - b)
        .collect()
}

fn measure<S: System>(sys: &S, name: &str, r: &Signal, t: f64, x0: &[f64], pwc: &Pwc) {
    let method = SolveSettings::default().method_for(t);
    let settings = SolveSettings::default();
    let names = r.names.clone();
    let up = pwc.to_signal(&names);
    let xr = simulate(sys, x0, r, t, method).unwrap();
    let xp = simulate(sys, x0, &up, t, method).unwrap();
    let err: f64 = xr
        .final_state()
        .iter()
        .zip(xp.final_state())
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let grid: usize = std::env::var("PWC_GRID")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(settings.bound_grid);
    let samples: usize = std::env::var("PWC_SAMPLES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(
            settings
                .guess_samples
                .max(settings.bound_grid / (pwc.sigma() + 1)),
        );
    let c = Instant::now();
    let th = theorem1(sys, &Norm::Two, &xr, r, &xp, &up, t, grid).unwrap();
    let t_th = c.elapsed().as_secs_f64();
    let c = Instant::now();
    let b16 = eq16(sys, &Norm::Two, &xr, r, &pwc.switching_times, t, samples).unwrap();
    let t_16 = c.elapsed().as_secs_f64();
    println!(
        "{name}: sigma = {}, horizon {t:.4} s, actual final error {err:.4e}",
        pwc.sigma()
    );
    println!(
        "  unscaled: theorem1 = {:.4e} ({t_th:.3} s), eq16 = {b16:.4e} ({t_16:.3} s)",
        th.final_bound()
    );
    let env = |k: &str, d: usize| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let d = ScalingSettings::default();
    let scaling = ScalingSettings {
        search_intervals: env("PWC_SEARCH_INTERVALS", d.search_intervals),
        max_evals: env("PWC_MAX_EVALS", d.max_evals),
        rounds: env("PWC_ROUNDS", d.rounds),
        full_matrix_segments: env("PWC_FULL_MATRIX", d.full_matrix_segments),
        ..d
    };
    let bound_settings = BoundSettings {
        scaling: scaling.clone(),
        tube_pieces: env("PWC_TUBE_PIECES", settings.bound_tube_pieces),
        method: Some(method),
    };
    if let Ok(reps) = std::env::var("PWC_CPU") {
        // CPU milliseconds of each part (all threads, median of `reps` runs).
        let reps: usize = reps.parse().unwrap_or(5);
        let units: Vec<String> = sys.states().into_iter().map(|q| q.unit).collect();
        let th = pwc::bound::Theorem1Samples::new(sys, &xr, r, &xp, &up, t, grid).unwrap();
        let e =
            pwc::bound::Eq16Samples::new(sys, &xr, r, &pwc.switching_times, t, samples).unwrap();
        let parts: Vec<(&str, Box<dyn Fn()>)> = vec![
            (
                "theorem1 samples",
                Box::new(|| {
                    pwc::bound::Theorem1Samples::new(sys, &xr, r, &xp, &up, t, grid).unwrap();
                }),
            ),
            (
                "theorem1 scaling search",
                Box::new(|| {
                    th.optimal(&units, &scaling);
                }),
            ),
            (
                "eq16 samples",
                Box::new(|| {
                    pwc::bound::Eq16Samples::new(sys, &xr, r, &pwc.switching_times, t, samples)
                        .unwrap();
                }),
            ),
            (
                "eq16 scaling search",
                Box::new(|| {
                    e.optimal(&units, &scaling);
                }),
            ),
            (
                "aposteriori (refined)",
                Box::new(|| {
                    pwc::aposteriori::aposteriori(sys, &Norm::Two, &xr, r, &xp).unwrap();
                }),
            ),
            (
                "aposteriori first pass",
                Box::new(|| {
                    pwc::aposteriori::aposteriori_with(sys, &Norm::Two, &xr, r, &xp, 1, false, 0.1)
                        .unwrap();
                }),
            ),
            (
                "validated",
                Box::new(|| {
                    pwc::bound::validated(sys, &Norm::Two, method, (&xr, r), (&xp, &up)).unwrap();
                }),
            ),
            (
                "bounds() total",
                Box::new(|| {
                    bounds(
                        sys,
                        &Norm::Two,
                        (&xr, r, None),
                        &xp,
                        &up,
                        &pwc.switching_times,
                        t,
                        grid,
                        samples,
                        &bound_settings,
                    )
                    .unwrap();
                }),
            ),
        ];
        for (name, f) in parts {
            let mut cpu = vec![];
            let mut wall = vec![];
            for _ in 0..reps {
                let (c0, w0) = (cpu_ns(), Instant::now());
                f();
                cpu.push((cpu_ns() - c0) as f64 * 1e-6);
                wall.push(w0.elapsed().as_secs_f64() * 1e3);
            }
            cpu.sort_by(f64::total_cmp);
            wall.sort_by(f64::total_cmp);
            println!(
                "  {name:<26} CPU {:8.2} ms (min {:8.2}), wall {:8.2} ms",
                cpu[reps / 2],
                cpu[0],
                wall[reps / 2]
            );
        }
        return;
    }
    if std::env::var("PWC_VALIDATED").is_ok() {
        let c = Instant::now();
        let v = pwc::bound::validated(sys, &Norm::Two, method, (&xr, r), (&xp, &up)).unwrap();
        println!(
            "  validated: {:.10e} (error {err:.10e}, ratio - 1 = {:.3e}, rounding {:?}, consistent {}, rigorous {}, {} Jacobians) in {:.4} s",
            v.bound,
            v.bound / err - 1.0,
            v.rounding,
            v.consistent,
            v.rigorous,
            v.evaluations,
            c.elapsed().as_secs_f64(),
        );
        return;
    }
    if std::env::var("PWC_AP_ONLY").is_ok() {
        let c = Instant::now();
        let a = pwc::aposteriori::aposteriori(sys, &Norm::Two, &xr, r, &xp).unwrap();
        println!(
            "  a-posteriori default: {:.4e} ({} evaluations) in {:.3} s, ratio {:.1}",
            a.bound,
            a.evaluations,
            c.elapsed().as_secs_f64(),
            a.bound / err
        );
        return;
    }
    let c = Instant::now();
    let b = bounds(
        sys,
        &Norm::Two,
        (&xr, r, None),
        &xp,
        &up,
        &pwc.switching_times,
        t,
        grid,
        samples,
        &bound_settings,
    )
    .unwrap();
    let t_b = c.elapsed().as_secs_f64();
    println!("  bounds() total {t_b:.3} s");
    if std::env::var("PWC_BOUNDS_ONLY").is_ok() {
        let f = BoundFigures::new(&b, &Norm::Two, &final_error(&xr, &xp));
        println!(
            "  best {:.4e} ({}, rigorous {}), theorem1 {:.4e}, eq16 {:.4e} (direct {:.4e}), aposteriori {:.4e}, theorem1 sdp {:?} ({:?} segments)",
            f.bound_best, f.bound_best_kind, f.bound_rigorous, f.bound_theorem1, f.bound_eq16,
            f.bound_eq16_direct, f.bound_aposteriori, f.bound_theorem1_sdp, f.bound_theorem1_sdp_segments
        );
        return;
    }
    for (pieces, second, tail) in [
        (0, false, 0.0),
        (16, false, 0.1),
        (32, false, 0.1),
        (32, false, 0.07),
        (64, false, 0.05),
        (8, true, 0.1),
        (8, true, 0.05),
        (12, true, 0.03),
    ] {
        let c = Instant::now();
        let a =
            pwc::aposteriori::aposteriori_with(sys, &Norm::Two, &xr, r, &xp, pieces, second, tail)
                .unwrap();
        println!(
            "  a-posteriori ({pieces} pieces, second {second}, tail {tail}): {:.4e} (first order {:.4e}, radius {:.4e}, rigorous {}, {} steps, {} evaluations) in {:.3} s, ratio {:.1}",
            a.bound,
            a.first_order,
            a.radius,
            a.rigorous,
            a.steps,
            a.evaluations,
            c.elapsed().as_secs_f64(),
            a.bound / err
        );
    }
    {
        let units: Vec<String> = sys.states().into_iter().map(|q| q.unit).collect();
        let c = Instant::now();
        let th = pwc::bound::Theorem1Samples::new(sys, &xr, r, &xp, &up, t, grid).unwrap();
        let t1 = c.elapsed().as_secs_f64();
        let c = Instant::now();
        let o = th.optimal(&units, &scaling);
        let t2 = c.elapsed().as_secs_f64();
        let c = Instant::now();
        let e =
            pwc::bound::Eq16Samples::new(sys, &xr, r, &pwc.switching_times, t, samples).unwrap();
        let t3 = c.elapsed().as_secs_f64();
        let c = Instant::now();
        let o16 = e.optimal(&units, &scaling);
        let t4 = c.elapsed().as_secs_f64();
        if std::env::var("PWC_GRIDSEARCH").is_ok() && x0.len() == 12 {
            let mut best = (f64::INFINITY, vec![]);
            for a in [1.0, 2.0, 4.0, 8.0, 16.0] {
                for v in [1.0, 2.0, 4.0, 8.0, 16.0, 32.0] {
                    for w in [1.0, 2.0, 4.0, 8.0, 16.0, 32.0] {
                        let d = vec![1.0, 1.0, 1.0, a, a, a, v, v, v, w, w, w];
                        let b = th.evaluate_scaled(&d).final_bound();
                        if a == 2.0 && v == 4.0 {
                            println!("    {d:?} -> {b:e}");
                        }
                        if b < best.0 {
                            best = (b, d.clone());
                        }
                    }
                }
            }
            println!("  grid search best theorem1 {:.4e} at {:?}", best.0, best.1);
        }
        println!("  timing: th1 samples {t1:.3} s, th1 optimal {t2:.3} s ({} evals), eq16 samples {t3:.3} s, eq16 optimal {t4:.3} s ({} evals)", o.evaluations, o16.evaluations);
    }
    println!(
        "  theorem1 scaled = {:.4e} (unscaled {:.4e}), weights {:?}",
        b.theorem1.final_bound(),
        b.theorem1_unscaled,
        b.theorem1
            .weights
            .as_ref()
            .map(|w| w.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>())
    );
    let ok = b
        .theorem1
        .bound
        .iter()
        .zip(&b.theorem1.actual)
        .all(|(x, y)| x >= y);
    println!("  theorem1 bound >= actual at every grid time: {ok}");
    let th2 = &b.theorem1;
    let amax = th2.actual.iter().cloned().fold(0.0, f64::max);
    let mut il = 0.0;
    let mut id = 0.0;
    for k in 0..th2.l.len() {
        let h = th2.t[k + 1] - th2.t[k];
        il += th2.l[k] * h;
        id += th2.delta[k] * h;
    }
    println!("  max actual Euclidean error over time {amax:.4e}; scaled: int l = {il:.3}, int delta = {id:.3e}, l range [{:.3}, {:.3}]", th2.l.iter().cloned().fold(f64::INFINITY, f64::min), th2.l.iter().cloned().fold(f64::NEG_INFINITY, f64::max));
    if let Ok(tt) = std::env::var("PWC_DIAG") {
        let tt: f64 = tt.parse().unwrap();
        diagnose(
            sys,
            &xr.sample(tt),
            r.value_at(tt),
            tt,
            th2.weights.as_ref().unwrap(),
        );
    }
    if std::env::var("PWC_MINMU").is_ok() {
        let mut acc = 0.0;
        let mut accc = 0.0;
        let mut cnt = 0.0;
        for k in (0..th2.l.len()).step_by(10) {
            let tt = th2.t[k];
            let (_, a, _) =
                pwc::system::jacobians(sys, &xr.sample(tt), r.value_at(tt), tt).unwrap();
            let (m, d) = min_mu(&a);
            let c = Norm::Weighted2(th2.weights.clone().unwrap()).log_norm(&a);
            acc += m;
            accc += c;
            cnt += 1.0;
            if k % 40 == 0 {
                println!(
                    "    t {tt:.2}: min_D mu {m:.3} (constant D {c:.3}) at {:?}",
                    d.iter()
                        .map(|v| format!(
                            "{:.2}",
                            v / d.iter().cloned().fold(f64::INFINITY, f64::min)
                        ))
                        .collect::<Vec<_>>()
                );
            }
        }
        println!(
            "  mean min_D mu {:.3}, mean mu at the constant D {:.3}",
            acc / cnt,
            accc / cnt
        );
    }
    if std::env::var("PWC_PROFILE").is_ok() {
        for k in (0..th2.l.len()).step_by(20) {
            println!(
                "    t {:.2}: l {:.3} (unscaled {:.3}) delta {:.3e} actual {:.3e} bound {:.3e}",
                th2.t[k], th2.l[k], th.l[k], th2.delta[k], th2.actual[k], th2.bound[k]
            );
        }
    }
    println!(
        "  eq16 scaled = {:.4e} (direct {:.4e}); unscaled {:.4e} (direct {:.4e}); weights {:?}",
        b.eq16.bound,
        b.eq16.bound_direct,
        b.eq16_unscaled.bound,
        b.eq16_unscaled.bound_direct,
        b.eq16
            .weights
            .as_ref()
            .map(|w| w.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>())
    );
    {
        // The control eq. (16) is about: the midrange of u* on each piece.
        let mid = Pwc::new(
            pwc.switching_times.clone(),
            b.eq16.pieces.iter().map(|p| p.midrange.clone()).collect(),
            t,
        )
        .unwrap();
        let xm = simulate(sys, x0, &mid.to_signal(&names), t, method).unwrap();
        let em: f64 = xr
            .final_state()
            .iter()
            .zip(xm.final_state())
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        println!(
            "  midrange PWC control: final error {em:.4e} (eq16 {:.3e}, direct {:.3e})",
            b.eq16.bound, b.eq16.bound_direct
        );
    }
    for p in &b.eq16.pieces {
        println!("    piece [{:.2}, {:.2}]: k_g {:.3e}, du {:.3e}, direct {:.3e}, l_bar {:.3e}, L {:.3e}", p.start_s, p.end_s, p.k_g, p.delta_u, p.delta_direct, p.l_bar, p.l_integral);
    }
}

fn main() {
    let which = std::env::args().nth(1).unwrap_or_else(|| "all".into());
    if which == "all" || which == "odin" {
        let odin = Odin::default();
        let (r, t, x0, pwc) = cached(
            &odin,
            "odin",
            &|| {
                let r = odin_paper_reference(&odin, None, &|_| {}).unwrap();
                (r.signal.truncate(r.t_min_s), r.t_min_s, vec![0.0; 12])
            },
            2,
        );
        measure(&odin, "odin", &r, t, &x0, &pwc);
    }
    if which == "solve" {
        // The report's bound keys from a full solve (ODIN sigma = 2 and the float sigma = 8).
        let odin = Odin::default();
        let r = odin_paper_reference(&odin, None, &|_| {}).unwrap();
        let p = PwcProblem::new(
            &odin,
            vec![0.0; 12],
            r.t_min_s,
            r.signal.truncate(r.t_min_s),
            2,
        );
        report_keys(&odin, &p);
        let (f, fr) = build_default(&|_| {}).unwrap();
        let sc = FloatScenario::default();
        let x0 = f.state_of_lonlat(sc.start_lonlat).unwrap();
        let p = PwcProblem::new(&f, x0, sc.horizon_s, fr.depths.clone(), 8);
        report_keys(&f, &p);
    }
    if which == "all" || which == "float" {
        let (f, fr) = build_default(&|_| {}).unwrap();
        let sc = FloatScenario::default();
        let x0 = f.state_of_lonlat(sc.start_lonlat).unwrap();
        let (r, t, x0, pwc) = cached(
            &f,
            "float",
            &|| (fr.depths.clone(), sc.horizon_s, x0.clone()),
            8,
        );
        measure(&f, "float", &r, t, &x0, &pwc);
    }
}

#[allow(dead_code)]
pub fn diagnose<S: System>(sys: &S, x: &[f64], u: &[f64], t: f64, d: &[f64]) {
    let (_, a, _) = pwc::system::jacobians(sys, x, u, t).unwrap();
    let n = x.len();
    let s = nalgebra::DMatrix::from_fn(n, n, |i, j| {
        0.5 * (a[(i, j)] * d[i] / d[j] + a[(j, i)] * d[j] / d[i])
    });
    let e = s.clone().symmetric_eigen();
    let k = (0..n)
        .max_by(|&i, &j| e.eigenvalues[i].partial_cmp(&e.eigenvalues[j]).unwrap())
        .unwrap();
    println!(
        "    x = {:?}",
        x.iter().map(|v| format!("{v:.2}")).collect::<Vec<_>>()
    );
    println!(
        "    lambda_max {:.3}, eigvec {:?}",
        e.eigenvalues[k],
        e.eigenvectors
            .column(k)
            .iter()
            .map(|v| format!("{v:.2}"))
            .collect::<Vec<_>>()
    );
    for i in 0..n {
        println!(
            "    A[{i}] {:?}",
            (0..n)
                .map(|j| format!("{:6.2}", a[(i, j)]))
                .collect::<Vec<_>>()
                .join(" ")
        );
    }
}

/// min over diagonal D of mu_D(A) by a crude coordinate search (diagnostics only).
#[allow(dead_code)]
pub fn min_mu(a: &nalgebra::DMatrix<f64>) -> (f64, Vec<f64>) {
    let n = a.nrows();
    let mut y = vec![0.0f64; n];
    let f = |y: &[f64]| Norm::Weighted2(y.iter().map(|v| v.exp()).collect()).log_norm(a);
    let mut fy = f(&y);
    let mut step = 2.0;
    while step > 1e-3 {
        let mut imp = false;
        for i in 0..n {
            for dir in [1.0, -1.0] {
                let mut z = y.clone();
                z[i] += dir * step;
                let fz = f(&z);
                if fz < fy {
                    y = z;
                    fy = fz;
                    imp = true;
                }
            }
        }
        if !imp {
            step *= 0.5;
        }
    }
    (fy, y.iter().map(|v| v.exp()).collect())
}

fn report_keys<S: System>(sys: &S, p: &PwcProblem) {
    let sol = solve(sys, p, &SolveSettings::default(), &|_| {}).unwrap();
    let rep = pwc::report::build_report(sys, p, &sol);
    let json: serde_json::Value = serde_json::from_str(&rep.to_json()).unwrap();
    println!("{} (solve {:.2} s):", sys.name(), sol.solve_seconds);
    for k in [
        "final_error_norm",
        "bound_theorem1",
        "bound_theorem1_unscaled",
        "bound_eq16",
        "bound_eq16_unscaled",
        "bound_eq16_direct",
        "bound_theorem1_ratio",
        "bound_eq16_ratio",
        "bound_seconds",
        "bound_theorem1_weights",
        "bound_eq16_weights",
    ] {
        println!("  {k}: {}", json[k]);
    }
}
