//! The bounds of the ODIN paper manoeuvre's 2-switching solve alone, for profiling (e.g. under
//! `valgrind --tool=callgrind`): computes the reference and the solve once (cached as JSON in
//! the file named by `PWC_BOUNDS_CACHE`, default `/tmp/pwc_odin_bounds.json`), then evaluates the
//! bounds `REPS` times (default 1) and prints every bound figure with the seconds they took.
//!
//! `cargo run --release -p pwc-core --example odin_bounds`

use pwc_core::integrate::Method;
use pwc_core::models::odin::Odin;
use pwc_core::optimize::{evaluate, solve, PwcProblem, SolveSettings};
use pwc_core::reference::odin_paper_reference;
use pwc_core::signal::{Pwc, Signal};
use std::time::Instant;

fn main() {
    let odin = Odin::default();
    // The demo's and the bench's settings (pwc::experiments::odin_settings).
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.2 },
        ..Default::default()
    };
    let cache =
        std::env::var("PWC_BOUNDS_CACHE").unwrap_or_else(|_| "/tmp/pwc_odin_bounds.json".into());
    let cached: Option<(f64, Signal, Pwc)> = std::fs::read_to_string(&cache)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok());
    let (t_min_s, signal, pwc) = cached.unwrap_or_else(|| {
        let r = odin_paper_reference(&odin, None, &|_| ()).expect("reference");
        let p = PwcProblem::new(&odin, vec![0.0; 12], r.t_min_s, r.signal.clone(), 2);
        let sol = solve(&odin, &p, &settings, &|_| {}).expect("solve");
        let v = (r.t_min_s, r.signal, sol.pwc);
        std::fs::write(&cache, serde_json::to_string(&v).expect("json")).expect("cache file");
        v
    });
    let p = PwcProblem::new(&odin, vec![0.0; 12], t_min_s, signal, 2);
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1);
    let clock = Instant::now();
    let mut last = None;
    for _ in 0..reps {
        last = Some(evaluate(&odin, &p, &pwc, &settings).expect("evaluate"));
    }
    let b = &last.expect("at least one repetition").bounds;
    println!(
        "{:.4} s per evaluation; theorem1 {:?} eq16 {:?} unscaled {:?} {:?} direct {:?} \
         aposteriori {:?} validated {:?} best {:?} ({}), bound_seconds {:.4}",
        clock.elapsed().as_secs_f64() / reps as f64,
        b.bound_theorem1,
        b.bound_eq16,
        b.bound_theorem1_unscaled,
        b.bound_eq16_unscaled,
        b.bound_eq16_direct,
        b.bound_aposteriori,
        b.bound_validated,
        b.bound_best,
        b.bound_best_kind,
        b.bound_seconds
    );
}
