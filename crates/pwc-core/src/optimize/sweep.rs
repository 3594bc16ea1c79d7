//! Solves over a range of switching counts sigma (the paper's Section IV studies of the final
//! error against sigma): [`sweep`] solves every count of a list, [`sweep_until`] goes up a range a
//! few counts at a time and stops at the first count whose solution meets a criterion (the fewest
//! switchings that meet a tolerance, `switchings = "auto"`). Both give each count the same
//! solution: an independent solve ([`super::solve`], its starts run one after another while the
//! counts run in parallel), then, in increasing sigma, a re-solve from the refined solution of the
//! previous count whenever that one was better, so that the best error never increases with sigma.

use super::{refine, solve, Progress, PwcProblem, Solution, SolveSettings};
use crate::error::Result;
use crate::guess::enforce_dwell;
use crate::system::System;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

/// One count's result.
type Counted = (usize, Result<Solution>);

/// The settings of one count's solve inside a sweep: its starts run sequentially (the counts are
/// the parallel work).
fn inner_settings(settings: &SolveSettings) -> SolveSettings {
    SolveSettings {
        parallel: false,
        ..settings.clone()
    }
}

/// Independent solves of `counts`, in parallel; `done` of `total` counts reported to `progress`.
fn solve_counts<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    counts: &[usize],
    inner: &SolveSettings,
    (done, total): (&AtomicUsize, usize),
    progress: &(dyn Fn(Progress) + Sync),
) -> Vec<Counted> {
    counts
        .par_iter()
        .map(|&s| {
            let p = PwcProblem {
                sigma: s,
                ..problem.clone()
            };
            let r = solve(sys, &p, inner, &|_| {});
            let k = done.fetch_add(1, Ordering::SeqCst) + 1;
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
        .collect()
}

/// The pass in increasing sigma over `results[from..]` (sorted by count): a count whose
/// solution is worse than the previous count's (or failed) is re-solved from the previous one
/// refined to its count, and keeps whichever is better.
fn carry_up<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    inner: &SolveSettings,
    results: &mut [Counted],
    from: usize,
) {
    for k in from.max(1)..results.len() {
        let (prev_s, cur_s) = (results[k - 1].0, results[k].0);
        let prev = match &results[k - 1].1 {
            Ok(p) => p.clone(),
            Err(_) => continue,
        };
        let worse = match &results[k].1 {
            Ok(c) => c.objective_norm > prev.objective_norm,
            Err(_) => true,
        };
        if !worse {
            continue;
        }
        let mut w = prev.pwc.clone();
        for _ in prev_s..cur_s {
            w = refine(&w);
        }
        if enforce_dwell(&mut w.switching_times, w.horizon, problem.min_dwell_s).is_none() {
            continue;
        }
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
            let better = results[k]
                .1
                .as_ref()
                .map(|c| sol.objective_norm < c.objective_norm)
                .unwrap_or(true);
            if better {
                results[k].1 = Ok(sol);
            }
        }
    }
}

/// One solve per switching count, in parallel, then a pass in increasing sigma that re-solves a
/// count from the refined solution of sigma - 1 whenever that is better, so that the best error
/// never increases with sigma. The results are sorted by count, duplicates removed.
pub fn sweep<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    sigmas: &[usize],
    settings: &SolveSettings,
    progress: &(dyn Fn(Progress) + Sync),
) -> Vec<Counted> {
    let mut sorted = sigmas.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let inner = inner_settings(settings);
    let done = AtomicUsize::new(0);
    let mut results = solve_counts(
        sys,
        problem,
        &sorted,
        &inner,
        (&done, sorted.len()),
        progress,
    );
    carry_up(sys, problem, &inner, &mut results, 1);
    results
}

/// The counts of `sigmas` in increasing order, `chunk` counts at a time in parallel, each with
/// the solution [`sweep`] over all of `sigmas` gives it, stopping after the first count whose
/// solution `meets` the criterion: the results up to and including that count (all of them if
/// no count meets it). `chunk` 0 means the number of rayon threads.
pub fn sweep_until<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    sigmas: &[usize],
    chunk: usize,
    settings: &SolveSettings,
    meets: &(dyn Fn(&Solution) -> bool + Sync),
    progress: &(dyn Fn(Progress) + Sync),
) -> Vec<Counted> {
    let mut sorted = sigmas.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let chunk = if chunk == 0 {
        rayon::current_num_threads().max(1)
    } else {
        chunk
    };
    let inner = inner_settings(settings);
    let done = AtomicUsize::new(0);
    let mut results: Vec<Counted> = Vec::with_capacity(sorted.len());
    for counts in sorted.chunks(chunk) {
        let from = results.len();
        results.extend(solve_counts(
            sys,
            problem,
            counts,
            &inner,
            (&done, sorted.len()),
            progress,
        ));
        carry_up(sys, problem, &inner, &mut results, from);
        let first = results[from..]
            .iter()
            .position(|(_, r)| r.as_ref().is_ok_and(meets));
        if let Some(i) = first {
            results.truncate(from + i + 1);
            break;
        }
    }
    results
}
