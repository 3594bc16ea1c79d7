//! One start optimised by the NLP method (the parameter packing p = (times, values) and the
//! feasible set), and the racing loop over labelled starts that the single solve and the ensemble
//! solve share: every start screened for a few iterations, the best few continued.

use super::{Progress, PwcProblem, SolveSettings, StartOutcome};
use crate::ceiling;
use crate::error::{Error, Result};
use crate::integrate::{final_sensitivities, final_state, has_cheap_final_state, simulate, Method};
use crate::lsq::{Bounds, LinearConstraint, LsqSolver};
use crate::signal::Pwc;
use crate::system::System;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use std::cell::RefCell;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

/// Packs a PWC control as NLP parameters p = (t_1..t_sigma, u_0, ..., u_sigma).
pub fn pack(pwc: &Pwc) -> Vec<f64> {
    let mut p = pwc.switching_times.clone();
    for v in &pwc.values {
        p.extend_from_slice(v);
    }
    p
}

/// The inverse of [`pack`].
pub fn unpack(p: &[f64], sigma: usize, m: usize, horizon: f64) -> Pwc {
    let values = (0..=sigma)
        .map(|i| p[sigma + i * m..sigma + (i + 1) * m].to_vec())
        .collect();
    Pwc {
        switching_times: p[..sigma].to_vec(),
        values,
        horizon,
    }
}

/// The NLP's feasible set: times ordered with the dwell, values in the box (parameters as
/// [`pack`]); also the feasible set of the ensemble NLP ([`crate::ensemble`]).
pub fn nlp_bounds(problem: &PwcProblem, m: usize) -> Bounds {
    let (s, t, d) = (
        problem.sigma,
        problem.horizon_s,
        problem.min_dwell_s.max(1e-9 * problem.horizon_s),
    );
    let mut lower = vec![d; s];
    let mut upper = vec![t - d; s];
    for _ in 0..=s {
        lower.extend_from_slice(&problem.lower);
        upper.extend_from_slice(&problem.upper);
    }
    debug_assert_eq!(lower.len(), s + (s + 1) * m);
    let constraints = (1..s)
        .map(|i| LinearConstraint {
            coeffs: vec![(i - 1, 1.0), (i, -1.0)],
            rhs: -d,
        })
        .collect();
    Bounds {
        lower,
        upper,
        constraints,
    }
}

/// Optimises one start. Returns the optimised control, its weighted cost and iterations.
fn optimise_start<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    x_ref_t: &DVector<f64>,
    start: &Pwc,
    method: Method,
    nlp: &dyn LsqSolver,
    max_iter: usize,
) -> Result<(Pwc, f64, usize)> {
    let (sigma, m) = (problem.sigma, problem.lower.len());
    let w = DVector::from_column_slice(&problem.weights);
    let bounds = nlp_bounds(problem, m);
    let miss = |x_final: &DVector<f64>| (x_final - x_ref_t).component_mul(&w);
    // Accepted points: with the exact Jacobian W dx(T)/dp.
    let evaluate = |p: &[f64]| -> Result<ceiling::Evaluation> {
        let pwc = unpack(p, sigma, m, problem.horizon_s);
        let s = final_sensitivities(sys, &problem.x0, &pwc, method)?;
        let r = miss(&s.x_final);
        let mut j = DMatrix::zeros(r.len(), p.len());
        j.columns_mut(0, sigma).copy_from(&s.d_times);
        j.columns_mut(sigma, (sigma + 1) * m).copy_from(&s.d_values);
        for i in 0..r.len() {
            j.row_mut(i).scale_mut(w[i]);
        }
        Ok((r, j, s.steps))
    };
    // Where no plain simulation is cheaper than the sensitivities (linear models: their exact
    // sensitivities are the simulation; adaptive steps: chosen on the augmented state,
    // [`final_state`]), a trial point computes them once and keeps them for the Jacobian at
    // the same point, which is what an accepted trial asks for next.
    let no_cheap_state = !has_cheap_final_state(sys, method);
    let kept: RefCell<Option<(Vec<f64>, ceiling::Evaluation)>> = RefCell::new(None);
    // Trial points: the residuals alone (a plain simulation).
    let fr = |p: &[f64]| -> Result<ceiling::ResidualTrack> {
        if no_cheap_state {
            let e = evaluate(p)?;
            let out = (e.0.clone(), e.2.clone());
            *kept.borrow_mut() = Some((p.to_vec(), e));
            return Ok(out);
        }
        let pwc = unpack(p, sigma, m, problem.horizon_s);
        let (x_final, steps) = final_state(sys, &problem.x0, &pwc, method)?;
        Ok((miss(&x_final), steps))
    };
    let fj = |p: &[f64]| -> Result<ceiling::Evaluation> {
        match kept.borrow_mut().take() {
            Some((q, e)) if q == p => Ok(e),
            _ => evaluate(p),
        }
    };
    // The values under the model's state-dependent ceilings (the float's sea floor), if any.
    let layout = ceiling::Layout {
        sigma,
        m,
        horizon_s: problem.horizon_s,
    };
    let out = ceiling::minimize(
        sys,
        &problem.x0,
        nlp,
        fr,
        fj,
        &pack(start),
        &bounds,
        layout,
        max_iter,
    )?;
    Ok((
        unpack(&out.p, sigma, m, problem.horizon_s),
        out.cost,
        out.iterations,
    ))
}

/// Euclidean norm of x(T; pwc) - x*(T).
pub(super) fn error_norm<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    x_ref_t: &DVector<f64>,
    pwc: &Pwc,
    method: Method,
) -> Result<f64> {
    let names = problem.reference.names.clone();
    let tr = simulate(
        sys,
        &problem.x0,
        &pwc.to_signal(&names),
        problem.horizon_s,
        method,
    )?;
    Ok((DVector::from_column_slice(tr.final_state()) - x_ref_t).norm())
}

/// The racing of one problem's labelled starts ([`Race`] with the problem's settings): each
/// phase of a start optimises it with [`optimise_start`] and records its final error. Screening
/// and continuing are separate calls, so that a caller can overlap other work with either (the
/// nested solve of [`super::nlp`]).
pub(super) struct Racer<'a, S: System + ?Sized> {
    sys: &'a S,
    problem: &'a PwcProblem,
    settings: &'a SolveSettings,
    x_ref_t: &'a DVector<f64>,
    method: Method,
    race: Race,
}

impl<'a, S: System + ?Sized> Racer<'a, S> {
    pub fn new(
        sys: &'a S,
        problem: &'a PwcProblem,
        settings: &'a SolveSettings,
        x_ref_t: &'a DVector<f64>,
        method: Method,
    ) -> Self {
        let race = Race {
            screen: settings.screen_iter.min(settings.max_iter),
            keep: settings.keep,
            max_iter: settings.max_iter,
            parallel: settings.parallel,
            what: "error".into(),
            own: Some(is_own),
        };
        Racer {
            sys,
            problem,
            settings,
            x_ref_t,
            method,
            race,
        }
    }

    /// One phase of one start: optimise from `from` for `iters` iterations.
    fn phase(&self, o: &mut StartOutcome, from: &Pwc, iters: usize) {
        let (sys, problem, x_ref_t, method) = (self.sys, self.problem, self.x_ref_t, self.method);
        let t0 = Instant::now();
        match optimise_start(
            sys,
            problem,
            x_ref_t,
            from,
            method,
            &self.settings.nlp,
            iters,
        ) {
            Ok((pwc, cost, it)) => {
                o.final_error_norm =
                    error_norm(sys, problem, x_ref_t, &pwc, method).unwrap_or(f64::NAN);
                o.cost = cost;
                o.iterations += it;
                o.pwc = Some(pwc);
            }
            // A failed continuation keeps what screening found (and its cost).
            Err(e) => o.error = Some(e.to_string()),
        }
        o.seconds += t0.elapsed().as_secs_f64();
    }

    /// The error of a start before optimisation.
    fn initial(&self, st: &Pwc) -> f64 {
        error_norm(self.sys, self.problem, self.x_ref_t, st, self.method).unwrap_or(f64::NAN)
    }

    /// Every start of `list` screened ([`Race::screen`]; `done` of `total` for the progress).
    pub fn screen(
        &self,
        list: &[(String, Result<Pwc>)],
        done: (&AtomicUsize, usize),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Vec<StartOutcome> {
        let (initial, phase) = (
            |st: &Pwc| self.initial(st),
            |o: &mut _, f: &_, i| self.phase(o, f, i),
        );
        self.race.screen(list, &initial, &phase, done, progress)
    }

    /// The best screened starts continued ([`Race::finish`]): every outcome and the best's index.
    pub fn finish(
        &self,
        outcomes: Vec<StartOutcome>,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<(Vec<StartOutcome>, usize)> {
        let phase = |o: &mut _, f: &_, i| self.phase(o, f, i);
        self.race.finish(outcomes, &phase, progress)
    }
}

/// `(a(), b())`, on two cores (rayon::join) if `parallel`, else one after the other.
pub(super) fn join_if<A, B, RA, RB>(parallel: bool, a: A, b: B) -> (RA, RB)
where
    A: FnOnce() -> RA + Send,
    B: FnOnce() -> RB + Send,
    RA: Send,
    RB: Send,
{
    if parallel {
        rayon::join(a, b)
    } else {
        (a(), b())
    }
}

/// A start of the problem itself, not one added from another count (coarsened) or by the caller
/// (warm start): the starts of a nested solve.
pub(super) fn is_own(label: &str) -> bool {
    !label.starts_with("coarsened-") && label != "warm-start"
}

/// Racing over labelled starts (the single solve's and the ensemble's): every start runs
/// `screen` iterations, the `keep` best by cost go on to `max_iter`; returns every outcome and
/// the index of the best.
pub(crate) struct Race {
    pub screen: usize,
    pub keep: usize,
    pub max_iter: usize,
    pub parallel: bool,
    /// What the progress messages call the start's error ("error", "worst error", ...).
    pub what: String,
    /// If set, the best screened start whose label passes goes on too (even outside the `keep`
    /// best): the choice a solve without the added starts would have made, so that a sweep can
    /// reuse this count's result as the nested solve of the count below ([`super::sweep`]).
    pub own: Option<fn(&str) -> bool>,
}

impl Race {
    /// `initial(start)` is the start's error before optimisation; `phase(outcome, from, iters)`
    /// optimises from `from` for `iters` iterations and records the result in `outcome`.
    pub fn run(
        &self,
        list: &[(String, Result<Pwc>)],
        initial: &(dyn Fn(&Pwc) -> f64 + Sync),
        phase: &(dyn Fn(&mut StartOutcome, &Pwc, usize) + Sync),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<(Vec<StartOutcome>, usize)> {
        let done = AtomicUsize::new(0);
        let outcomes = self.screen(list, initial, phase, (&done, list.len()), progress);
        self.finish(outcomes, phase, progress)
    }

    /// The screening of [`Race::run`]: every start of `list` for `screen` iterations (in
    /// parallel if set); `done` counts the starts screened of `total`, for the progress messages.
    pub fn screen(
        &self,
        list: &[(String, Result<Pwc>)],
        initial: &(dyn Fn(&Pwc) -> f64 + Sync),
        phase: &(dyn Fn(&mut StartOutcome, &Pwc, usize) + Sync),
        (done, total): (&AtomicUsize, usize),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Vec<StartOutcome> {
        let what = &self.what;
        let screened = |(label, start): &(String, Result<Pwc>)| -> StartOutcome {
            let mut o = StartOutcome {
                label: label.clone(),
                initial_error_norm: f64::NAN,
                final_error_norm: f64::NAN,
                iterations: 0,
                seconds: 0.0,
                error: None,
                pwc: None,
                cost: f64::INFINITY,
                screened_cost: f64::INFINITY,
                continued: false,
            };
            match start {
                Ok(st) => {
                    o.initial_error_norm = initial(st);
                    phase(&mut o, st, self.screen);
                }
                Err(e) => o.error = Some(e.to_string()),
            }
            o.screened_cost = o.cost;
            let k = done.fetch_add(1, Ordering::SeqCst) + 1;
            progress(Progress {
                done: k,
                total,
                message: format!("screened start {label}: {what} {:.4e}", o.final_error_norm),
            });
            o
        };
        if self.parallel {
            list.par_iter().map(screened).collect()
        } else {
            list.iter().map(screened).collect()
        }
    }

    /// The racing of [`Race::run`] after screening: the best `keep` (and the best own) go on to
    /// `max_iter`; every outcome and the index of the best.
    pub fn finish(
        &self,
        mut outcomes: Vec<StartOutcome>,
        phase: &(dyn Fn(&mut StartOutcome, &Pwc, usize) + Sync),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<(Vec<StartOutcome>, usize)> {
        let (what, total) = (&self.what, outcomes.len());
        // The best `keep` go on.
        let mut order: Vec<usize> = (0..outcomes.len())
            .filter(|&i| outcomes[i].cost.is_finite())
            .collect();
        order.sort_by(|&a, &b| outcomes[a].cost.total_cmp(&outcomes[b].cost));
        order.truncate(self.keep.max(1));
        if let Some(own) = self.own {
            if let Some(i) = best_own(&outcomes, own) {
                if !order.contains(&i) {
                    order.push(i);
                }
            }
        }
        let rest = self.max_iter.saturating_sub(self.screen);
        if rest > 0 {
            let finish = |mut o: StartOutcome| -> StartOutcome {
                let from = o.pwc.clone().unwrap();
                o.continued = true;
                phase(&mut o, &from, rest);
                progress(Progress {
                    done: total,
                    total,
                    message: format!(
                        "start {}: final {what} {:.4e} ({} iterations)",
                        o.label, o.final_error_norm, o.iterations
                    ),
                });
                o
            };
            let chosen: Vec<StartOutcome> = order.iter().map(|&i| outcomes[i].clone()).collect();
            let finished: Vec<StartOutcome> = if self.parallel {
                chosen.into_par_iter().map(finish).collect()
            } else {
                chosen.into_iter().map(finish).collect()
            };
            for (&i, o) in order.iter().zip(finished) {
                outcomes[i] = o;
            }
        }
        let best = (0..outcomes.len())
            .filter(|&i| outcomes[i].pwc.is_some() && outcomes[i].cost.is_finite())
            .min_by(|&a, &b| outcomes[a].cost.total_cmp(&outcomes[b].cost))
            .ok_or_else(|| {
                Error::Solve(format!(
                    "every start failed; first error: {}",
                    outcomes
                        .iter()
                        .find_map(|o| o.error.clone())
                        .unwrap_or_else(|| "no start reached a finite cost (the weighted final error overflowed or became NaN): check objective.weights and the scale of the states".into())
                ))
            })?;
        Ok((outcomes, best))
    }
}

/// The index of the best screened start whose label passes `own` (finite cost; the first of equals).
pub(super) fn best_own(outcomes: &[StartOutcome], own: fn(&str) -> bool) -> Option<usize> {
    (0..outcomes.len())
        .filter(|&i| own(&outcomes[i].label) && outcomes[i].screened_cost.is_finite())
        .min_by(|&a, &b| {
            outcomes[a]
                .screened_cost
                .total_cmp(&outcomes[b].screened_cost)
        })
}
