//! One start optimised by the NLP method (the parameter packing p = (times, values) and the
//! feasible set), and the racing loop over labelled starts that the single solve and the ensemble
//! solve share: every start screened for a few iterations, the best few continued.

use super::{Progress, PwcProblem, ScreenCheck, SolveSettings, StartOutcome};
use crate::ceiling;
use crate::error::{Error, Result};
use crate::integrate::{
    final_sensitivities_with, final_state_with, has_cheap_final_state, simulate, Method,
};
use crate::lsq::{Bounds, LinearConstraint, LmRun, LsqSettings, LsqSolver, Residuals};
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

/// The objective of one start, W (x(T; p) - x*(T)): at trial points the residuals alone (a
/// plain simulation), at accepted points with the exact Jacobian W dx(T)/dp (parameters as
/// [`pack`]), each with the track for the ceilings ([`ceiling`]).
struct StartObjective<'a, S: System + ?Sized> {
    sys: &'a S,
    problem: &'a PwcProblem,
    x_ref_t: &'a DVector<f64>,
    method: Method,
    w: DVector<f64>,
    /// Where no plain simulation is cheaper than the sensitivities (linear models: their exact
    /// sensitivities are the simulation; adaptive steps: chosen on the augmented state,
    /// [`final_state`]), a trial point computes them once and keeps them for the Jacobian at
    /// the same point, which is what an accepted trial asks for next.
    no_cheap_state: bool,
    /// False where [`ceiling::minimize`] never reads the tracks (no ceilings): the simulations
    /// then keep no state per step ([`final_state_with`], [`final_sensitivities_with`]).
    track: bool,
    kept: Option<(Vec<f64>, ceiling::Evaluation)>,
}

impl<'a, S: System + ?Sized> StartObjective<'a, S> {
    fn new(sys: &'a S, problem: &'a PwcProblem, x_ref_t: &'a DVector<f64>, method: Method) -> Self {
        StartObjective {
            sys,
            problem,
            x_ref_t,
            method,
            w: DVector::from_column_slice(&problem.weights),
            no_cheap_state: !has_cheap_final_state(sys, method),
            track: ceiling::has_ceilings(sys, &problem.x0),
            kept: None,
        }
    }

    fn layout(&self) -> ceiling::Layout {
        ceiling::Layout {
            sigma: self.problem.sigma,
            m: self.problem.lower.len(),
            horizon_s: self.problem.horizon_s,
        }
    }

    fn pwc(&self, p: &[f64]) -> Pwc {
        let l = self.layout();
        unpack(p, l.sigma, l.m, l.horizon_s)
    }

    fn miss(&self, x_final: &DVector<f64>) -> DVector<f64> {
        (x_final - self.x_ref_t).component_mul(&self.w)
    }

    /// Accepted points: with the exact Jacobian W dx(T)/dp.
    fn evaluate(&self, p: &[f64]) -> Result<ceiling::Evaluation> {
        let sigma = self.problem.sigma;
        let (x0, pwc) = (&self.problem.x0, self.pwc(p));
        let s = final_sensitivities_with(self.sys, x0, &pwc, self.method, self.track)?;
        let r = self.miss(&s.x_final);
        let mut j = DMatrix::zeros(r.len(), p.len());
        j.columns_mut(0, sigma).copy_from(&s.d_times);
        j.columns_mut(sigma, (sigma + 1) * self.problem.lower.len())
            .copy_from(&s.d_values);
        for i in 0..r.len() {
            j.row_mut(i).scale_mut(self.w[i]);
        }
        Ok((r, j, s.steps))
    }

    /// Trial points: the residuals alone (a plain simulation).
    fn residual_track(&mut self, p: &[f64]) -> Result<ceiling::ResidualTrack> {
        if self.no_cheap_state {
            let e = self.evaluate(p)?;
            let out = (e.0.clone(), e.2.clone());
            self.kept = Some((p.to_vec(), e));
            return Ok(out);
        }
        let (x0, pwc) = (&self.problem.x0, self.pwc(p));
        let (x_final, steps) = final_state_with(self.sys, x0, &pwc, self.method, self.track)?;
        Ok((self.miss(&x_final), steps))
    }

    fn evaluation(&mut self, p: &[f64]) -> Result<ceiling::Evaluation> {
        match self.kept.take() {
            Some((q, e)) if q == p => Ok(e),
            _ => self.evaluate(p),
        }
    }
}

impl<S: System + ?Sized> Residuals for StartObjective<'_, S> {
    fn residuals(&mut self, p: &[f64]) -> Result<DVector<f64>> {
        self.residual_track(p).map(|(r, _)| r)
    }
    fn jacobian(&mut self, p: &[f64]) -> Result<(DVector<f64>, DMatrix<f64>)> {
        self.evaluation(p).map(|(r, j, _)| (r, j))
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
    let objective = RefCell::new(StartObjective::new(sys, problem, x_ref_t, method));
    let layout = objective.borrow().layout();
    let bounds = nlp_bounds(problem, layout.m);
    // The values under the model's state-dependent ceilings (the float's sea floor), if any.
    let out = ceiling::minimize(
        sys,
        &problem.x0,
        nlp,
        |p: &[f64]| objective.borrow_mut().residual_track(p),
        |p: &[f64]| objective.borrow_mut().evaluation(p),
        &pack(start),
        &bounds,
        layout,
        max_iter,
    )?;
    let pwc = objective.borrow().pwc(&out.p);
    Ok((pwc, out.cost, out.iterations))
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
    /// The best own start is never dropped by the racing (a sweep reuses its result as the
    /// nested solve of the count below: [`super::sweep`]).
    protect_own: bool,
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
            protect_own: false,
        }
    }

    /// The racing never drops the best own start (see the field).
    pub fn protecting_own(self) -> Self {
        Racer {
            protect_own: true,
            ..self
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
            Ok((pwc, cost, it)) => self.record(o, pwc, cost, it),
            // A failed continuation keeps what screening found (and its cost).
            Err(e) => o.error = Some(e.to_string()),
        }
        o.seconds += t0.elapsed().as_secs_f64();
    }

    /// A phase's result in the start's outcome: its control, cost and error, and `iterations`
    /// more.
    fn record(&self, o: &mut StartOutcome, pwc: Pwc, cost: f64, iterations: usize) {
        o.final_error_norm =
            error_norm(self.sys, self.problem, self.x_ref_t, &pwc, self.method).unwrap_or(f64::NAN);
        o.cost = cost;
        o.iterations += iterations;
        o.pwc = Some(pwc);
    }

    /// The error of a start before optimisation.
    fn initial(&self, st: &Pwc) -> f64 {
        error_norm(self.sys, self.problem, self.x_ref_t, st, self.method).unwrap_or(f64::NAN)
    }

    /// Every start of `list` screened ([`Race::screen`]; `done` of `total` for the progress),
    /// with the checks of `SolveSettings::screen_checks` ([`Racer::screen_paused`]), comparing
    /// its starts with one another only.
    pub fn screen(
        &self,
        list: &[(String, Result<Pwc>)],
        done: (&AtomicUsize, usize),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Vec<StartOutcome> {
        let paused = self.screen_paused(list, done, progress);
        self.resume(paused, &[], done, progress)
    }

    /// The screening's checks that apply: those after 1 .. `screen_iter` - 1 iterations with a
    /// finite ratio, in order, once each; none for models with ceilings (screened in one go).
    fn checks(&self) -> Vec<ScreenCheck> {
        if self.sys.control_ceiling(&self.problem.x0, 0.0).is_some() {
            return vec![];
        }
        let mut checks: Vec<ScreenCheck> = (self.settings.screen_checks.iter())
            .filter(|c| c.iter > 0 && c.iter < self.race.screen && c.ratio.is_finite())
            .copied()
            .collect();
        checks.sort_by_key(|c| c.iter);
        checks.dedup_by_key(|c| c.iter);
        checks
    }

    /// The screening of `list` in stages between its checks, paused before the first check
    /// that also compares with the solve's other starts ([`ScreenCheck::with_others`]), to be
    /// finished by [`Racer::resume`] once those are screened. At each check a start whose cost
    /// then exceeds ratio^2 times the `keep`-th least cost of the list's starts still
    /// screening (and, `with_others`, of the other starts' screened costs) stops there (its
    /// outcome is where it stood, `dropped`). The others go on to the next check, and after
    /// the last to `screen_iter`, taking exactly the steps of one uninterrupted screening
    /// ([`LmRun`]). A start so dropped is never continued (at least `keep` starts end
    /// screening below its cost); the checks change a result only where a start that far
    /// behind would have ended screening among the `keep` best.
    pub fn screen_paused(
        &self,
        list: &[(String, Result<Pwc>)],
        (done, total): (&AtomicUsize, usize),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> PausedScreening {
        let checks = self.checks();
        if checks.is_empty() {
            let (initial, phase) = (
                |st: &Pwc| self.initial(st),
                |o: &mut _, f: &_, i| self.phase(o, f, i),
            );
            let outcomes = self
                .race
                .screen(list, &initial, &phase, (done, total), progress);
            return PausedScreening::ended(outcomes);
        }
        let bounds = nlp_bounds(self.problem, self.problem.lower.len());
        let lsq = &self.settings.nlp.0;
        // Up to the first check; a start that cannot be evaluated ends there (its run is None
        // from then on, as is every ended start's).
        let first = |(label, start): &(String, Result<Pwc>)| -> Lap<S> {
            let mut lap = self.lap(StartOutcome::new(label), None);
            match start {
                Ok(from) => {
                    lap.outcome.initial_error_norm = self.initial(from);
                    lap.outcome.pwc = Some(from.clone());
                    lap.advance(&bounds, lsq, checks[0].iter);
                }
                Err(e) => lap.outcome.error = Some(e.to_string()),
            }
            if lap.run.is_none() {
                self.end_screening(&mut lap, false, (done, total), progress);
            }
            lap
        };
        let mut laps: Vec<Lap<S>> = if self.race.parallel {
            list.par_iter().map(first).collect()
        } else {
            list.iter().map(first).collect()
        };
        let pause = checks
            .iter()
            .position(|c| c.with_others)
            .unwrap_or(checks.len());
        for k in 0..pause {
            self.screening_stage(&mut laps, &checks, k, &[], (done, total), progress);
        }
        PausedScreening {
            laps: laps.into_iter().map(|l| (l.outcome, l.run)).collect(),
            checks: checks[pause..].to_vec(),
        }
    }

    /// A [`Racer::screen_paused`] screening finished: its remaining checks, those
    /// `with_others` also comparing with the `others`' screened costs (the solve's other
    /// starts, e.g. the coarsened ones); the outcomes in the list's order.
    pub fn resume(
        &self,
        paused: PausedScreening,
        others: &[f64],
        done: (&AtomicUsize, usize),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Vec<StartOutcome> {
        let checks = paused.checks;
        let mut laps: Vec<Lap<S>> = (paused.laps.into_iter())
            .map(|(outcome, run)| self.lap(outcome, run))
            .collect();
        for k in 0..checks.len() {
            self.screening_stage(&mut laps, &checks, k, others, done, progress);
        }
        laps.into_iter().map(|l| l.outcome).collect()
    }

    /// A lap of the screening: `outcome` so far, `run` paused (None: not started or ended).
    fn lap(&self, outcome: StartOutcome, run: Option<LmRun>) -> Lap<'a, S> {
        Lap {
            index: 0,
            outcome,
            objective: StartObjective::new(self.sys, self.problem, self.x_ref_t, self.method),
            run,
            protected: false,
            stopped: false,
        }
    }

    /// Check `k` of `checks` on the screening `laps` (see [`Racer::screen_paused`]), then the
    /// starts it keeps advanced to the next check or, after the last, to `screen_iter` and
    /// ended.
    fn screening_stage(
        &self,
        laps: &mut [Lap<S>],
        checks: &[ScreenCheck],
        k: usize,
        others: &[f64],
        done: (&AtomicUsize, usize),
        progress: &(dyn Fn(Progress) + Sync),
    ) {
        let bounds = nlp_bounds(self.problem, self.problem.lower.len());
        let lsq = &self.settings.nlp.0;
        let until = checks.get(k + 1).map_or(self.race.screen, |c| c.iter);
        let others = if checks[k].with_others { others } else { &[] };
        let bar = self.screening_bar(laps, checks[k].ratio, others);
        let stage = |l: &mut Lap<S>| {
            if l.run.is_none() {
                return;
            }
            let behind = !l.protected && l.cost() > bar;
            if !behind {
                l.advance(&bounds, lsq, until);
            }
            if behind || k + 1 == checks.len() {
                self.end_screening(l, behind, done, progress);
            }
        };
        if self.race.parallel {
            laps.par_iter_mut().for_each(stage);
        } else {
            laps.iter_mut().for_each(stage);
        }
    }

    /// A start's screening ended: its outcome where it stands (`behind`: dropped at a check).
    fn end_screening(
        &self,
        l: &mut Lap<S>,
        behind: bool,
        (done, total): (&AtomicUsize, usize),
        progress: &(dyn Fn(Progress) + Sync),
    ) {
        if l.run.is_none() {
            // Not evaluable at its start: no control, as `Racer::phase` leaves it.
            l.outcome.pwc = None;
        }
        l.close(self);
        let o = &mut l.outcome;
        o.continued = false;
        o.dropped = behind;
        o.screened_cost = o.cost;
        let k = done.fetch_add(1, Ordering::SeqCst) + 1;
        progress(Progress {
            done: k,
            total,
            message: format!(
                "screened start {}: {} {:.4e}{}",
                o.label,
                self.race.what,
                o.final_error_norm,
                if behind {
                    " (dropped behind the best)"
                } else {
                    ""
                }
            ),
        });
    }

    /// At a check of [`Racer::screen_paused`]: the cost above which a start still screening
    /// stops (`ratio`^2 times the `keep`-th least of their costs and the `others`; infinite
    /// with `keep` or fewer in all), and the best own start among them protected (see
    /// `Race::own`). With `others`, also never below `ratio`^2 times the best own start's
    /// cost: the others may all be far ahead, and the best own start at the end of screening
    /// is continued whatever they are (and is the nested solve that a sweep hands the count
    /// below, [`super::sweep`], which that count's own nested solve finds checking its own
    /// starts alone, against the best of them), so a start only that far behind the best own
    /// one may stop.
    fn screening_bar(&self, laps: &mut [Lap<S>], ratio: f64, others: &[f64]) -> f64 {
        let keep = self.race.keep.max(1);
        let mut costs: Vec<f64> = (laps.iter().filter(|l| l.run.is_some()))
            .map(Lap::cost)
            .chain(others.iter().copied().filter(|c| c.is_finite()))
            .collect();
        costs.sort_by(f64::total_cmp);
        let ratio = ratio.max(1.0);
        let mut bar = costs
            .get(keep)
            .map_or(f64::INFINITY, |_| ratio * ratio * costs[keep - 1]);
        for l in laps.iter_mut() {
            l.protected = false;
        }
        if let Some(own) = self.race.own {
            let best = (0..laps.len())
                .filter(|&i| own(&laps[i].outcome.label) && laps[i].run.is_some())
                .min_by(|&a, &b| laps[a].cost().total_cmp(&laps[b].cost()));
            if let Some(i) = best {
                laps[i].protected = true;
                if !others.is_empty() {
                    bar = bar.max(ratio * ratio * laps[i].cost());
                }
            }
        }
        bar
    }

    /// The best screened starts continued ([`Race::chosen`]), in rounds with the poor ones
    /// dropped between them (`SolveSettings::race_round`; in one go as [`Race::finish`] where
    /// that is off or the model has ceilings): every outcome and the best's index.
    pub fn finish(
        &self,
        mut outcomes: Vec<StartOutcome>,
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<(Vec<StartOutcome>, usize)> {
        let st = self.settings;
        let rest = self.race.max_iter.saturating_sub(self.race.screen);
        let ceilings = self.sys.control_ceiling(&self.problem.x0, 0.0).is_some();
        if st.race_round == 0 || st.drop_ratio.is_nan() || ceilings || rest == 0 {
            let phase = |o: &mut _, f: &_, i| self.phase(o, f, i);
            return self.race.finish(outcomes, &phase, progress);
        }
        let order = self.race.chosen(&outcomes);
        let protected = if self.protect_own {
            best_own(&outcomes, is_own)
        } else {
            None
        };
        let mut laps: Vec<Lap<S>> = order
            .iter()
            .map(|&i| Lap {
                index: i,
                outcome: outcomes[i].clone(),
                objective: StartObjective::new(self.sys, self.problem, self.x_ref_t, self.method),
                run: None,
                protected: Some(i) == protected,
                stopped: false,
            })
            .collect();
        let bounds = nlp_bounds(self.problem, self.problem.lower.len());
        let lsq = &st.nlp.0;
        let mut k = 0;
        while k < rest && laps.iter().any(|l| !l.stopped) {
            k = (k + st.race_round).min(rest);
            let lap = |l: &mut Lap<S>| l.advance(&bounds, lsq, k);
            if self.race.parallel {
                laps.par_iter_mut().filter(|l| !l.stopped).for_each(lap);
            } else {
                laps.iter_mut().filter(|l| !l.stopped).for_each(lap);
            }
            // A ratio below 1 would drop the best too.
            let ratio = st.drop_ratio.max(1.0);
            drop_behind(&mut laps, ratio * ratio);
        }
        let close = |mut l: Lap<S>| -> (usize, StartOutcome) {
            l.close(self);
            let o = &l.outcome;
            progress(self.race.finished(o, outcomes.len()));
            (l.index, l.outcome)
        };
        let closed: Vec<(usize, StartOutcome)> = if self.race.parallel {
            laps.into_par_iter().map(close).collect()
        } else {
            laps.into_iter().map(close).collect()
        };
        for (i, o) in closed {
            outcomes[i] = o;
        }
        let best = Race::best(&outcomes)?;
        Ok((outcomes, best))
    }
}

/// A list's screening paused by [`Racer::screen_paused`]: each start's outcome so far with its
/// paused run (None: ended), and the checks still to come ([`Racer::resume`]).
pub(super) struct PausedScreening {
    laps: Vec<(StartOutcome, Option<LmRun>)>,
    checks: Vec<ScreenCheck>,
}

impl PausedScreening {
    /// A screening already over: these outcomes.
    pub fn ended(outcomes: Vec<StartOutcome>) -> Self {
        PausedScreening {
            laps: outcomes.into_iter().map(|o| (o, None)).collect(),
            checks: vec![],
        }
    }
}

/// One continued start of [`Racer::finish`] (or a start of a screening): its outcome so far,
/// objective and paused run.
struct Lap<'a, S: System + ?Sized> {
    index: usize,
    outcome: StartOutcome,
    objective: StartObjective<'a, S>,
    /// None before the first round (or if the start could not be evaluated).
    run: Option<LmRun>,
    protected: bool,
    /// Converged, failed or dropped.
    stopped: bool,
}

impl<S: System + ?Sized> Lap<'_, S> {
    /// The run resumed (started in the first round) up to `until` iterations of this phase.
    fn advance(&mut self, bounds: &Bounds, lsq: &LsqSettings, until: usize) {
        let t0 = Instant::now();
        if self.run.is_none() {
            self.outcome.continued = true;
            let Some(from) = &self.outcome.pwc else {
                self.stopped = true;
                return;
            };
            match LmRun::new(&mut self.objective, &pack(from), bounds, lsq) {
                Ok(run) => self.run = Some(run),
                // A failed continuation keeps what screening found (and its cost).
                Err(e) => {
                    self.outcome.error = Some(e.to_string());
                    self.stopped = true;
                }
            }
        }
        if let Some(run) = &mut self.run {
            run.advance(&mut self.objective, bounds, until);
            // Short of `until` only when done.
            self.stopped |= run.done();
        }
        self.outcome.seconds += t0.elapsed().as_secs_f64();
    }

    /// The weighted cost where the run stands (the screened one before it started).
    fn cost(&self) -> f64 {
        self.run.as_ref().map_or(self.outcome.cost, |r| r.cost())
    }

    /// The outcome of the run where it stands, with its final error.
    fn close<T: System + ?Sized>(&mut self, racer: &Racer<T>) {
        let t0 = Instant::now();
        if let Some(run) = self.run.take() {
            let out = run.outcome();
            let pwc = self.objective.pwc(&out.p);
            racer.record(&mut self.outcome, pwc, out.cost, out.iterations);
        }
        self.outcome.seconds += t0.elapsed().as_secs_f64();
    }
}

/// The racing's rule after a round: every start still running, not protected, whose cost
/// exceeds `cost_ratio` times the least cost of the round's starts (running or not) stops.
fn drop_behind<S: System + ?Sized>(laps: &mut [Lap<S>], cost_ratio: f64) {
    let least = laps.iter().map(Lap::cost).fold(f64::INFINITY, f64::min);
    for l in laps.iter_mut() {
        if !l.stopped && !l.protected && l.cost() > cost_ratio * least {
            l.stopped = true;
            l.outcome.dropped = true;
        }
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
            let mut o = StartOutcome::new(label);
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

    /// The starts that go on after screening: the best `keep` by cost (and the best own, see
    /// [`Race::own`]), best first.
    pub fn chosen(&self, outcomes: &[StartOutcome]) -> Vec<usize> {
        let mut order: Vec<usize> = (0..outcomes.len())
            .filter(|&i| outcomes[i].cost.is_finite())
            .collect();
        order.sort_by(|&a, &b| outcomes[a].cost.total_cmp(&outcomes[b].cost));
        order.truncate(self.keep.max(1));
        if let Some(own) = self.own {
            if let Some(i) = best_own(outcomes, own) {
                if !order.contains(&i) {
                    order.push(i);
                }
            }
        }
        order
    }

    /// The racing of [`Race::run`] after screening: the [`Race::chosen`] go on to `max_iter`;
    /// every outcome and the index of the best.
    pub fn finish(
        &self,
        mut outcomes: Vec<StartOutcome>,
        phase: &(dyn Fn(&mut StartOutcome, &Pwc, usize) + Sync),
        progress: &(dyn Fn(Progress) + Sync),
    ) -> Result<(Vec<StartOutcome>, usize)> {
        let total = outcomes.len();
        let order = self.chosen(&outcomes);
        let rest = self.max_iter.saturating_sub(self.screen);
        if rest > 0 {
            let finish = |mut o: StartOutcome| -> StartOutcome {
                let from = o.pwc.clone().unwrap();
                o.continued = true;
                phase(&mut o, &from, rest);
                progress(self.finished(&o, total));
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
        let best = Race::best(&outcomes)?;
        Ok((outcomes, best))
    }

    /// The progress message of a start that went on, once it ended (of `total` starts).
    fn finished(&self, o: &StartOutcome, total: usize) -> Progress {
        Progress {
            done: total,
            total,
            message: format!(
                "start {}: final {} {:.4e} ({} iterations{})",
                o.label,
                self.what,
                o.final_error_norm,
                o.iterations,
                if o.dropped {
                    ", dropped behind the best"
                } else {
                    ""
                }
            ),
        }
    }

    /// The index of the outcome of least cost (the first of equals); an error if every start
    /// failed.
    pub fn best(outcomes: &[StartOutcome]) -> Result<usize> {
        (0..outcomes.len())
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
            })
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
