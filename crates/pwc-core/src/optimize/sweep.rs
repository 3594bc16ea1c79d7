//! The sweep over switching counts: one solve per count, then a pass that keeps the best error
//! non-increasing in sigma.
//!
//! One pass, no repeated work: a solve for sigma takes its coarsened starts from the best control
//! of a nested solve for sigma + 1 (the best screened start of that count's own starts, continued:
//! [`super::nlp`]). The sweep solves the counts downward from the largest, so that sigma + 1 is
//! always done first, and the racing of each count continues that same start too
//! ([`super::race::Race::own`]): its result is exactly the nested solve's, reused. Each count
//! therefore has the same starts as a solve of its own, and the same result. Within a count the
//! starts run in parallel; the bounds of all counts run in parallel at the end.

use super::{refine, solve_nlp, Progress, PwcProblem, Solution, SolveSettings, Solved};
use crate::error::Result;
use crate::guess::enforce_dwell;
use crate::signal::Pwc;
use crate::system::System;
use rayon::prelude::*;

/// One solve per switching count (see the module doc); each count also tried from the refined
/// result of the count below, then a pass in increasing sigma that re-solves a count from the
/// refined final result of the count below whenever that is better, so that the best error never
/// increases with sigma.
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
    let total = sorted.len();
    let mut solved = Vec::with_capacity(total);
    // The best own control of the count just solved (sigma + 1 of the next one).
    let mut above: Option<(usize, Pwc)> = None;
    for (k, &s) in sorted.iter().rev().enumerate() {
        let p = PwcProblem {
            sigma: s,
            ..problem.clone()
        };
        // The reuse reproduces the nested solve only with one coarsening level.
        let nested = match &above {
            Some((t, pwc)) if *t == s + 1 && settings.coarsen_levels == 1 => Some(pwc),
            _ => None,
        };
        let r = solve_nlp(sys, &p, settings, nested, &|_| {});
        above = r
            .as_ref()
            .ok()
            .and_then(|x| x.best_own())
            .map(|pwc| (s, pwc));
        progress(Progress {
            done: k + 1,
            total,
            message: format!(
                "sigma = {s}: {}",
                r.as_ref()
                    .map(|x| format!("final cost {:.4e}", x.outcomes[x.best].cost))
                    .unwrap_or_else(|e| e.to_string())
            ),
        });
        solved.push((s, p, r));
    }
    solved.reverse();
    // Every count also from its lower neighbour's result, refined (in parallel): a control with
    // one more piece and the same trajectory, often in a better basin than the count's own starts.
    let tries: Vec<Option<Solved>> = (0..solved.len())
        .into_par_iter()
        .map(|k| {
            let (below, _, prev) = solved.get(k.checked_sub(1)?)?;
            let (s, p, _) = &solved[k];
            refined(sys, p, settings, prev.as_ref().ok()?.best_pwc(), *below, *s)
        })
        .collect();
    for (k, t) in tries.into_iter().enumerate() {
        let label = format!("refined-from-{}", solved[k.saturating_sub(1)].0);
        if let (Some(t), Ok(cur)) = (t, &mut solved[k].2) {
            cur.absorb(t, &label);
        }
    }
    // Then upward, so that the best error never increases with sigma: a count still worse than
    // the one below is re-solved from that one's (final) result, refined.
    for k in 1..solved.len() {
        let (below, _, prev) = &solved[k - 1];
        let Ok(prev) = prev else { continue };
        let (prev_cost, start, below) = (prev.best_cost(), prev.best_pwc().clone(), *below);
        let (s, p, cur) = &mut solved[k];
        if cur.as_ref().map_or(true, |c| c.best_cost() > prev_cost) {
            if let Some(t) = refined(sys, p, settings, &start, below, *s) {
                match cur {
                    Ok(c) => c.absorb(t, &format!("refined-from-{below}")),
                    Err(_) => *cur = Ok(t),
                }
            }
        }
    }
    // The bounds of every count, in parallel.
    let inner = SolveSettings {
        parallel: false,
        ..settings.clone()
    };
    solved
        .into_par_iter()
        .map(|(s, p, r)| (s, r.and_then(|x| x.finish(sys, &p, &inner))))
        .collect()
}

/// The NLP of count `s` from the control `pwc` of count `below` (< s), refined to s switchings,
/// alone; None if that cannot keep the dwell or the NLP fails.
fn refined<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    pwc: &Pwc,
    below: usize,
    s: usize,
) -> Option<Solved> {
    let mut w = pwc.clone();
    for _ in below..s {
        w = refine(&w);
    }
    enforce_dwell(&mut w.switching_times, w.horizon, problem.min_dwell_s)?;
    let st = SolveSettings {
        warm_start: Some(w),
        only_starts: vec!["warm-start".into()],
        ..settings.clone()
    };
    solve_nlp(sys, problem, &st, None, &|_| {}).ok()
}
