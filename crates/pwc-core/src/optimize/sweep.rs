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
//! error never increases with sigma. Within a count the starts run in parallel, and the counts
//! are pipelined: a count's own starts are screened while the count above it is raced to the end
//! (its coarsened and continued starts); each refined try starts as soon as the count below is
//! solved (while the counts under it are); a re-solve of the upward pass starts as soon as the
//! results it depends on are known, provisionally (while the counts below are solved; `Ahead`);
//! each count's bounds start as soon as the upward pass has passed it (while the counts above are
//! re-solved). Every schedule gives the same results,
//! whatever the number of threads. [`sweep_apriori`] gives every count eq. (16) before
//! solving, from the reference alone ([`crate::bound::apriori`]).

use super::race::join_if;
use super::{refine, solve_nlp, Progress, PwcProblem, Solution, SolveSettings, Solved, Staged};
use crate::bound::{eq16_apriori, trajectory_rounding, Eq16Apriori, ScalingSettings};
use crate::error::Result;
use crate::guess::enforce_dwell;
use crate::integrate::simulate;
use crate::signal::Pwc;
use crate::system::System;
use rayon::prelude::*;
use std::sync::{Mutex, OnceLock};

/// One count's result.
type Counted = (usize, Result<Solution>);

/// The count below a pass: its count, the best control of its NLP (before the refinements) and
/// its final control with that one's cost.
type Below = (usize, Pwc, Pwc, f64);

/// The NLP of every count of `counts` (sorted), downward; `done` counts reported before.
/// `solved(k, sigma, best)` is called as each count's NLP is done (index k in `counts`, its
/// best control and that one's cost), so that work on it can start while the counts below are
/// solved.
///
/// Pipelined: a count's own starts are screened while the count above it is raced to the end
/// (its coarsened starts and its continued starts, which need the count above that), so that
/// neither the few continued starts nor the few coarsened ones leave a core idle.
fn nlps_downward<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    counts: &[usize],
    settings: &SolveSettings,
    (done, total): (usize, usize),
    progress: &(dyn Fn(Progress) + Sync),
    solved_one: &mut dyn FnMut(usize, usize, &Pwc, f64),
) -> Vec<(usize, PwcProblem, Result<Solved>)> {
    let mut solved = Vec::with_capacity(counts.len());
    let problem_of = |s: usize| PwcProblem {
        sigma: s,
        ..problem.clone()
    };
    // Count k takes its nested control from the count above it (solved first); the reuse
    // reproduces the nested solve only with one coarsening level.
    let reuses =
        |k: usize| settings.coarsen_levels == 1 && counts.get(k + 1) == Some(&(counts[k] + 1));
    // The best own control of the count just solved (sigma + 1 of the next one).
    let mut above: Option<(usize, Pwc)> = None;
    // The count whose own starts are screened, still to be raced.
    let mut pending: Option<(usize, PwcProblem, Result<Staged>)> = None;
    for next in (0..counts.len()).rev().map(Some).chain([None]) {
        let nested = match (&above, &pending) {
            (Some((t, pwc)), Some((_, p, _)))
                if *t == p.sigma + 1 && settings.coarsen_levels == 1 =>
            {
                Some(pwc.clone())
            }
            _ => None,
        };
        let (raced, staged) = join_if(
            settings.parallel,
            || {
                pending.take().map(|(k, p, st)| {
                    let r = st.and_then(|st| st.solve(sys, &p, settings, nested.as_ref()));
                    (k, p, r)
                })
            },
            || {
                next.map(|k| {
                    let p = problem_of(counts[k]);
                    let st = Staged::own(sys, &p, settings, !reuses(k));
                    (k, p, st)
                })
            },
        );
        if let Some((k, p, r)) = raced {
            let s = p.sigma;
            above = r
                .as_ref()
                .ok()
                .and_then(|x| x.best_own())
                .map(|pwc| (s, pwc));
            if let Ok(x) = &r {
                solved_one(k, s, x.best_pwc(), x.best_cost());
            }
            progress(Progress {
                done: done + counts.len() - k,
                total,
                message: format!(
                    "sigma = {s}: {}",
                    r.as_ref()
                        .map(|x| format!("final cost {:.4e}", x.best_cost()))
                        .unwrap_or_else(|e| e.to_string())
                ),
            });
            solved.push((s, p, r));
        }
        pending = staged;
    }
    solved.reverse();
    solved
}

/// A count's refined try once done: the count it came from and its NLP.
type TrySlot = Mutex<Option<(usize, Solved)>>;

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
    let tries: Vec<TrySlot> = counts.iter().map(|_| Mutex::new(None)).collect();
    let ahead = Ahead::new(counts, below.as_ref().map(|b| (b.0, b.2.clone(), b.3)));
    // A refined try of count k from `start` (of count b): stored, then any re-solve it decides
    // is started ahead.
    fn try_from<'s, S: System + ?Sized>(
        sc: &rayon::Scope<'s>,
        (sys, problem, settings): (&'s S, &'s PwcProblem, &'s SolveSettings),
        (tries, ahead): (&'s [TrySlot], &'s Ahead),
        (k, b, start): (usize, usize, Pwc),
    ) {
        let p = PwcProblem {
            sigma: ahead.counts[k],
            ..problem.clone()
        };
        let t = refined(sys, &p, settings, &start, b, ahead.counts[k]).map(|t| (b, t));
        let best = t
            .as_ref()
            .map(|(_, t)| (t.best_pwc().clone(), t.best_cost()));
        *tries[k].lock().unwrap() = t;
        resolve_ahead(sc, (sys, problem, settings), ahead, ahead.tried(k, best));
    }
    let (tries_ref, ahead_ref) = (&tries[..], &ahead);
    let ctx = (sys, problem, settings);
    let mut nlp_best: Vec<Option<(usize, Pwc)>> = vec![None; counts.len()];
    let mut solved = rayon::scope(|sc| {
        if let (Some(b), false) = (&below, counts.is_empty()) {
            let (b, start) = (b.0, b.1.clone());
            sc.spawn(move |sc| try_from(sc, ctx, (tries_ref, ahead_ref), (0, b, start)));
        }
        nlps_downward(
            sys,
            problem,
            counts,
            settings,
            done,
            progress,
            &mut |k, s, best, cost| {
                nlp_best[k] = Some((s, best.clone()));
                if k + 1 < counts.len() {
                    let start = best.clone();
                    sc.spawn(move |sc| {
                        try_from(sc, ctx, (tries_ref, ahead_ref), (k + 1, s, start))
                    });
                }
                resolve_ahead(sc, ctx, ahead_ref, ahead_ref.solved(k, best, cost));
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
    // Then upward: a count still worse than the one below is re-solved from that one's final
    // result, refined. A count is final once passed: its bounds run meanwhile.
    let inner = SolveSettings {
        parallel: false,
        ..settings.clone()
    };
    let slots: Vec<Mutex<Option<Counted>>> = solved.iter().map(|_| Mutex::new(None)).collect();
    let mut prev: Option<(usize, Pwc, f64)> = below.as_ref().map(|b| (b.0, b.2.clone(), b.3));
    let mut last = None;
    let n_counts = solved.len();
    // The reference's part of the validated bound, enclosed once for all the counts.
    let reference_rounding = OnceLock::new();
    rayon::scope(|sc| {
        for (i, (s, p, mut cur)) in solved.into_iter().enumerate() {
            if let Some((b, start, prev_cost)) = &prev {
                if cur.as_ref().map_or(true, |c| c.best_cost() > *prev_cost) {
                    let ran = ahead.take(i, *b, start);
                    let t = ran.unwrap_or_else(|| refined(sys, &p, settings, start, *b, s));
                    if let Some(t) = t {
                        match &mut cur {
                            Ok(c) => c.absorb(t, &format!("refined-from-{b}")),
                            Err(_) => cur = Ok(t),
                        }
                    }
                }
            }
            if let Ok(c) = &cur {
                prev = Some((s, c.best_pwc().clone(), c.best_cost()));
                if i + 1 == n_counts {
                    if let Some(Some((_, nb))) = nlp_best.last() {
                        last = Some((s, nb.clone(), c.best_pwc().clone(), c.best_cost()));
                    }
                }
            }
            let (slot, inner, rounding) = (&slots[i], &inner, &reference_rounding);
            sc.spawn(move |_| {
                let r = cur.and_then(|x| {
                    let rr = rounding
                        .get_or_init(|| trajectory_rounding(sys, x.method, &x.xr, &p.reference));
                    x.finish(sys, &p, inner, rr.as_ref())
                });
                *slot.lock().unwrap() = Some((s, r));
            });
        }
    });
    let results = slots
        .into_iter()
        .map(|m| m.into_inner().unwrap().expect("every count's bounds ran"))
        .collect();
    (results, last)
}

/// The upward pass's re-solves started ahead, during the downward pass (the same results as
/// started in turn: [`refined`] is a function of its start alone). The upward pass re-solves count
/// k from the final control of count k - 1 if k's own result (its NLP and its refined try) is
/// worse; count k - 1's final control is its NLP's or its try's best, unless count k - 1 is
/// re-solved too. So as soon as the NLPs and tries of k - 1 and k are done, the re-solve of k
/// from that provisional final control of k - 1 starts; the upward pass uses it if its start is
/// the one the pass then takes (else it runs the re-solve itself). On the ODIN sweep 1..12 the
/// re-solve of 11 switchings (~2 s, one start) ran alone after everything else.
struct Ahead {
    counts: Vec<usize>,
    state: Mutex<AheadState>,
}

/// A count's best control and its cost, once known (Some(None): known to have none).
type Known = Option<Option<(Pwc, f64)>>;

struct AheadState {
    /// Each count's NLP result, refined try, and whether its re-solve was started.
    nlp: Vec<Known>,
    tried: Vec<Known>,
    started: Vec<bool>,
    /// The final control of the count below the pass (its count, control, cost), if any.
    below: Option<(usize, Pwc, f64)>,
    /// The re-solves run ahead: count index -> (from count, start, result).
    ran: Vec<Option<(usize, Pwc, Option<Solved>)>>,
}

impl Ahead {
    fn new(counts: &[usize], below: Option<(usize, Pwc, f64)>) -> Self {
        let n = counts.len();
        let mut tried = vec![None; n];
        if below.is_none() && n > 0 {
            // The first count has no try.
            tried[0] = Some(None);
        }
        Ahead {
            counts: counts.to_vec(),
            state: Mutex::new(AheadState {
                nlp: vec![None; n],
                tried,
                started: vec![false; n],
                below,
                ran: (0..n).map(|_| None).collect(),
            }),
        }
    }

    /// Count k's NLP is done: the re-solves that can start now (count, from count, start).
    fn solved(&self, k: usize, best: &Pwc, cost: f64) -> Vec<(usize, usize, Pwc)> {
        let mut st = self.state.lock().unwrap();
        st.nlp[k] = Some(Some((best.clone(), cost)));
        self.ready(&mut st, k)
    }

    /// Count k's refined try is done (None: it failed or could not start).
    fn tried(&self, k: usize, best: Option<(Pwc, f64)>) -> Vec<(usize, usize, Pwc)> {
        let mut st = self.state.lock().unwrap();
        st.tried[k] = Some(best);
        self.ready(&mut st, k)
    }

    /// A re-solve run ahead is done.
    fn resolved(&self, k: usize, b: usize, start: &Pwc, r: Option<Solved>) {
        self.state.lock().unwrap().ran[k] = Some((b, start.clone(), r));
    }

    /// The re-solve of count k from `start` of count b, if it ran ahead (Some(None): it failed).
    fn take(&self, k: usize, b: usize, start: &Pwc) -> Option<Option<Solved>> {
        let mut st = self.state.lock().unwrap();
        match st.ran[k].take() {
            Some((b2, s2, r)) if b2 == b && &s2 == start => Some(r),
            _ => None,
        }
    }

    /// Count k's result so far: its NLP's best, or its try's if strictly better (as
    /// [`Solved::absorb`] keeps it); None until both are known.
    fn provisional(st: &AheadState, k: usize) -> Option<(Pwc, f64)> {
        let (Some(Some(n)), Some(t)) = (&st.nlp[k], &st.tried[k]) else {
            return None;
        };
        Some(match t {
            Some(t) if t.1 < n.1 => t.clone(),
            _ => n.clone(),
        })
    }

    /// The re-solves that can start after news of count k: those of k and k + 1.
    fn ready(&self, st: &mut AheadState, k: usize) -> Vec<(usize, usize, Pwc)> {
        let mut out = vec![];
        for i in [k, k + 1] {
            if i >= self.counts.len() || st.started[i] {
                continue;
            }
            let Some((_, cost)) = Self::provisional(st, i) else {
                continue;
            };
            let prev = if i == 0 {
                st.below.clone()
            } else {
                Self::provisional(st, i - 1).map(|(p, c)| (self.counts[i - 1], p, c))
            };
            if let Some((b, start, prev_cost)) = prev {
                if cost > prev_cost {
                    st.started[i] = true;
                    out.push((i, b, start));
                }
            }
        }
        out
    }
}

/// Spawns the re-solves `list` (count index, from count, start) decided by [`Ahead`].
fn resolve_ahead<'s, S: System + ?Sized>(
    sc: &rayon::Scope<'s>,
    (sys, problem, settings): (&'s S, &'s PwcProblem, &'s SolveSettings),
    ahead: &'s Ahead,
    list: Vec<(usize, usize, Pwc)>,
) {
    for (k, b, start) in list {
        let p = PwcProblem {
            sigma: ahead.counts[k],
            ..problem.clone()
        };
        sc.spawn(move |_| {
            let r = refined(sys, &p, settings, &start, b, p.sigma);
            ahead.resolved(k, b, &start, r)
        });
    }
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
    solve_nlp(sys, problem, &st, false, &|_| {}).ok()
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
/// alone (nothing is solved): the sweep's a-priori curve, by increasing count (each once, as
/// [`sweep`] returns its results), counts in parallel; a count where no placement keeps the
/// dwell ([`eq16_apriori`]) is left out. Sampled like a solve's `bound_eq16` (at least
/// `guess_samples` per piece, as dense as the Theorem-1 grid).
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
    let mut sorted = sigmas.to_vec();
    sorted.sort_unstable();
    sorted.dedup();
    let each: Vec<Option<Eq16Apriori>> = sorted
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
        .collect::<Result<_>>()?;
    Ok(each.into_iter().flatten().collect())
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
