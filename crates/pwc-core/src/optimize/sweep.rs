//! Solves over a range of switching counts sigma (the paper's Section IV studies of the final
//! error against sigma): [`sweep`] solves every count of a list, [`sweep_until`] goes up a range a
//! few counts at a time and stops at the first count whose solution meets a criterion (the fewest
//! switchings that meet a tolerance, `switchings = "auto"`). Both give each count the same
//! solution.
//!
//! One pass, no repeated work: a solve for sigma takes its coarsened starts from the best control
//! of a nested solve for sigma + 1 (the best screened start of that count's own starts, continued:
//! [`super::nlp`]). A pass solves its counts downward from the largest, so that sigma + 1 is
//! always done first, and the racing of each count continues that same start too
//! ([`super::race::Race::own`]): its result is exactly the nested solve's, reused. Each count
//! therefore has the same starts as a solve of its own. Then every count is also tried from the
//! result of the count below, refined (its longest piece split), and, in increasing sigma, a
//! count still worse than the one below is re-solved from that one refined, so that the best
//! error never increases with sigma.
//!
//! Scheduling (the results do not depend on it): within a count the starts run in parallel, and
//! the own starts of a count are screened while the count above it is solved (the NLP of
//! sigma + 1 is the source of sigma's coarsened starts, found while sigma's list is screened), so
//! that the screenings of the lower counts fill the cores while the chain of counts is solved;
//! each refined try starts as soon as the count below is solved (while the counts under it are);
//! each count's bounds start as soon as the count is final (every count below it is), while the
//! counts above are still re-solved. [`sweep_apriori`] gives every count eq. (16) before
//! solving, from the reference alone ([`crate::bound::apriori`]).

use super::{refine, solve_nlp, Progress, PwcProblem, Solution, SolveSettings, Solved};
use crate::bound::{eq16_apriori, Eq16Apriori, ScalingSettings};
use crate::error::Result;
use crate::guess::enforce_dwell;
use crate::integrate::simulate;
use crate::signal::Pwc;
use crate::system::System;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// One count's result.
type Counted = (usize, Result<Solution>);

/// The count below a pass: its count, the best control of its NLP (before the refinements) and
/// its final control with that one's cost.
type Below = (usize, Pwc, Pwc, f64);

/// Each count's NLP and its problem, by index in the pass's `counts`.
type Slots = [Mutex<Option<(PwcProblem, Result<Solved>)>>];

/// The NLP of every count of `counts[k..]` (sorted) into `slots`, downward: the NLP of a count
/// takes its coarsened starts from the best own control of the count above (sigma + 1), and that
/// count's NLP is found while the own starts of this one are screened (the source of its
/// coarsened starts, [`super::nlp`]), so that the screenings of all counts fill the cores while
/// the chain of counts is solved. `solved(k, result)` is called as each count's NLP is done, so
/// that work on it can start while the counts below are solved.
fn nlps_downward<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    counts: &[usize],
    k: usize,
    settings: &SolveSettings,
    slots: &Slots,
    solved: &(dyn Fn(usize, &Result<Solved>) + Sync),
) {
    let Some(&s) = counts.get(k) else { return };
    let p = PwcProblem {
        sigma: s,
        ..problem.clone()
    };
    let above = || nlps_downward(sys, problem, counts, k + 1, settings, slots, solved);
    // The reuse reproduces the nested solve only with one coarsening level.
    let reuse = counts.get(k + 1) == Some(&(s + 1)) && settings.coarsen_levels == 1;
    let r = if reuse {
        let nested = || {
            above();
            let slot = slots[k + 1].lock().unwrap();
            slot.as_ref()
                .and_then(|(_, r)| r.as_ref().ok())
                .and_then(|x| x.best_own())
        };
        let r = solve_nlp(sys, &p, settings, Some(&nested), &|_| {});
        // An NLP without coarsened starts did not ask for them: the counts above still count.
        if slots[k + 1].lock().unwrap().is_none() {
            above();
        }
        r
    } else {
        rayon::join(|| solve_nlp(sys, &p, settings, None, &|_| {}), above).0
    };
    solved(k, &r);
    *slots[k].lock().unwrap() = Some((p, r));
}

/// [`nlps_downward`] over all of `counts`, with a progress message per count (`done` counts
/// reported before, of `total`): each count's sigma, problem and NLP, in the order of `counts`.
fn nlps<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    counts: &[usize],
    settings: &SolveSettings,
    (done, total): (usize, usize),
    progress: &(dyn Fn(Progress) + Sync),
    solved: &(dyn Fn(usize, &Result<Solved>) + Sync),
) -> Vec<(usize, PwcProblem, Result<Solved>)> {
    let slots: Vec<_> = counts.iter().map(|_| Mutex::new(None)).collect();
    let finished = AtomicUsize::new(0);
    let report = |k: usize, r: &Result<Solved>| {
        solved(k, r);
        progress(Progress {
            done: done + finished.fetch_add(1, Ordering::SeqCst) + 1,
            total,
            message: format!(
                "sigma = {}: {}",
                counts[k],
                r.as_ref()
                    .map(|x| format!("final cost {:.4e}", x.best_cost()))
                    .unwrap_or_else(|e| e.to_string())
            ),
        });
    };
    nlps_downward(sys, problem, counts, 0, settings, &slots, &report);
    counts
        .iter()
        .zip(slots)
        .map(|(&s, m)| {
            let (p, r) = m.into_inner().unwrap().unwrap();
            (s, p, r)
        })
        .collect()
}

/// One pass over `counts` (sorted; see the module doc), above the count `below` if any.
/// Returns the solutions and what the next pass needs of the last count.
fn pass<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    counts: &[usize],
    settings: &SolveSettings,
    below: Option<Below>,
    done: (usize, usize),
    progress: &(dyn Fn(Progress) + Sync),
) -> (Vec<Counted>, Option<Below>) {
    // Every count also from its lower neighbour's NLP result, refined: each try starts as soon as
    // that result exists, while the counts below are still solved.
    let tries: Vec<Mutex<Option<(usize, Solved)>>> =
        counts.iter().map(|_| Mutex::new(None)).collect();
    let try_from = &|k: usize, b: usize, start: Pwc| {
        let p = PwcProblem {
            sigma: counts[k],
            ..problem.clone()
        };
        let t = refined(sys, &p, settings, &start, b, counts[k]).map(|t| (b, t));
        *tries[k].lock().unwrap() = t;
    };
    let mut nlp_best: Vec<Mutex<Option<(usize, Pwc)>>> =
        counts.iter().map(|_| Mutex::new(None)).collect();
    let mut solved = rayon::scope(|sc| {
        if let (Some(b), false) = (&below, counts.is_empty()) {
            let (b, start) = (b.0, b.1.clone());
            sc.spawn(move |_| try_from(0, b, start));
        }
        let nlp_best = &nlp_best;
        nlps(
            sys,
            problem,
            counts,
            settings,
            done,
            progress,
            &|k, r| {
                let Ok(x) = r else { return };
                let (s, best) = (counts[k], x.best_pwc().clone());
                *nlp_best[k].lock().unwrap() = Some((s, best.clone()));
                if k + 1 < counts.len() {
                    sc.spawn(move |_| try_from(k + 1, s, best));
                }
            },
        )
    });
    for (k, t) in tries
        .into_iter()
        .map(|m| m.into_inner().unwrap())
        .enumerate()
    {
        if let (Some((b, t)), Ok(cur)) = (t, &mut solved[k].2) {
            cur.absorb(t, &format!("refined-from-{b}"));
        }
    }
    let last_best = nlp_best.pop().and_then(|m| m.into_inner().unwrap());
    upward_and_bounds(sys, settings, solved, below, last_best)
}

/// The end of a pass: upward, a count still worse than the one below is re-solved from that
/// one's final result, refined; each count's bounds start as soon as the count is final (all
/// below it are), while the counts above are still re-solved. `nlp_best`: the best NLP control
/// of the last count. Returns the solutions and what the next pass needs of the last count.
fn upward_and_bounds<S: System + ?Sized>(
    sys: &S,
    settings: &SolveSettings,
    solved: Vec<(usize, PwcProblem, Result<Solved>)>,
    below: Option<Below>,
    nlp_best: Option<(usize, Pwc)>,
) -> (Vec<Counted>, Option<Below>) {
    let inner = &SolveSettings {
        parallel: false,
        ..settings.clone()
    };
    let n = solved.len();
    let slots: Vec<Mutex<Option<Counted>>> = (0..n).map(|_| Mutex::new(None)).collect();
    let mut prev: Option<(usize, Pwc, f64)> = below.as_ref().map(|b| (b.0, b.2.clone(), b.3));
    rayon::scope(|sc| {
        for ((s, p, mut cur), slot) in solved.into_iter().zip(&slots) {
            if let Some((b, start, prev_cost)) = &prev {
                if cur.as_ref().map_or(true, |c| c.best_cost() > *prev_cost) {
                    if let Some(t) = refined(sys, &p, settings, start, *b, s) {
                        match &mut cur {
                            Ok(c) => c.absorb(t, &format!("refined-from-{b}")),
                            Err(_) => cur = Ok(t),
                        }
                    }
                }
            }
            if let Ok(c) = &cur {
                prev = Some((s, c.best_pwc().clone(), c.best_cost()));
            }
            sc.spawn(move |_| {
                let r = cur.and_then(|x| x.finish(sys, &p, inner));
                *slot.lock().unwrap() = Some((s, r));
            });
        }
    });
    let results: Vec<Counted> = slots
        .into_iter()
        .map(|m| m.into_inner().unwrap().unwrap())
        .collect();
    // What the next pass needs: the last count's NLP best and final control (if it was solved).
    let last = match (results.last(), nlp_best, prev) {
        (Some((s, _)), Some((_, nb)), Some((ps, pwc, cost))) if ps == *s => {
            Some((*s, nb, pwc, cost))
        }
        _ => None,
    };
    (results, last)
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

/// One solve per switching count (see the module doc). The results are sorted by count,
/// duplicates removed.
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
    let total = sorted.len();
    pass(sys, problem, &sorted, settings, None, (0, total), progress).0
}

/// Eq. (16) a priori ([`crate::bound::apriori`]) for every count of `sigmas`, from the reference
/// alone (nothing is solved): the sweep's a-priori curve, in the order of `sigmas`, counts in
/// parallel. Sampled like a solve's `bound_eq16` (at least `guess_samples` per piece, as dense
/// as the Theorem-1 grid).
pub fn sweep_apriori<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    sigmas: &[usize],
    settings: &SolveSettings,
) -> Result<Vec<Eq16Apriori>> {
    let t = problem.horizon_s;
    let xr = simulate(
        sys,
        &problem.x0,
        &problem.reference,
        t,
        settings.method_for(t),
    )?;
    sigmas
        .par_iter()
        .map(|&s| {
            let per_piece = settings.guess_samples.max(settings.bound_grid / (s + 1));
            eq16_apriori(
                sys,
                &problem.norm,
                &xr,
                &problem.reference,
                s,
                t,
                problem.min_dwell_s,
                per_piece,
                &ScalingSettings::default(),
            )
        })
        .collect()
}

/// The counts of `sigmas` in increasing order, `chunk` counts at a time (one pass each), each with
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
    let mut results: Vec<Counted> = Vec::with_capacity(sorted.len());
    let mut below = None;
    for counts in sorted.chunks(chunk) {
        let from = results.len();
        let (r, last) = pass(
            sys,
            problem,
            counts,
            settings,
            below,
            (from, sorted.len()),
            progress,
        );
        results.extend(r);
        below = last;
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
