//! The sweep over switching counts: one solve per count, then a pass that keeps the best error
//! non-increasing in sigma.

use super::{refine, solve, Progress, PwcProblem, Solution, SolveSettings};
use crate::error::Result;
use crate::guess::enforce_dwell;
use crate::system::System;
use rayon::prelude::*;

/// One solve per switching count, in parallel, then a pass in increasing sigma that re-solves a
/// count from the refined solution of sigma - 1 whenever that is better, so that the best error
/// never increases with sigma.
pub fn sweep<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    sigmas: &[usize],
    settings: &SolveSettings,
    progress: &(dyn Fn(Progress) + Sync),
) -> Vec<(usize, Result<Solution>)> {
    let mut sorted = sigmas.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let total = sorted.len();
    let inner = SolveSettings {
        parallel: false,
        ..settings.clone()
    };
    let mut results: Vec<(usize, Result<Solution>)> = sorted
        .par_iter()
        .map(|&s| {
            let p = PwcProblem {
                sigma: s,
                ..problem.clone()
            };
            let r = solve(sys, &p, &inner, &|_| {});
            let k = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            progress(Progress {
                done: k,
                total,
                message: format!(
                    "sigma = {s}: {}",
                    r.as_ref()
                        .map(|x| format!("final error {:.4e}", x.final_error_norm))
                        .unwrap_or_else(|e| e.to_string())
                ),
            });
            (s, r)
        })
        .collect();
    for k in 1..results.len() {
        let (prev_s, cur_s) = (results[k - 1].0, results[k].0);
        let prev = match &results[k - 1].1 {
            Ok(p) => p.clone(),
            Err(_) => continue,
        };
        let worse = match &results[k].1 {
            Ok(c) => c.objective_norm > prev.objective_norm,
            Err(_) => true,
        };
        if worse {
            let mut w = prev.pwc.clone();
            for _ in prev_s..cur_s {
                w = refine(&w);
            }
            if let Some(()) = enforce_dwell(&mut w.switching_times, w.horizon, problem.min_dwell_s)
            {
                let p = PwcProblem {
                    sigma: cur_s,
                    ..problem.clone()
                };
                // The refined control alone (the other starts gave results[k] already).
                let st = SolveSettings {
                    warm_start: Some(w),
                    only_starts: vec!["warm-start".into()],
                    ..inner.clone()
                };
                if let Ok(sol) = solve(sys, &p, &st, &|_| {}) {
                    if results[k]
                        .1
                        .as_ref()
                        .map(|c| sol.objective_norm < c.objective_norm)
                        .unwrap_or(true)
                    {
                        results[k].1 = Ok(sol);
                    }
                }
            }
        }
    }
    results
}
