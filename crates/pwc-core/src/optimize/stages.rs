//! The NLP of one problem in stages ([`nlp`]): its own starts ([`super::starts`]) and the
//! coarsenings of the best control of a nested solve for sigma + 1 switchings, screened, then
//! the best raced to the end ([`super::race`]). The stages are scheduled so that no core waits
//! on another: the problem's own starts are screened beside the nested solve (its starts
//! screened, its best continued, the coarsenings screened), pausing before their check that
//! compares with the coarsened starts; a sweep overlaps the stages of neighbouring counts
//! ([`Staged`], [`super::sweep`]). Every schedule gives the same outcomes, in the same order:
//! whatever the number of threads.

use super::race::{join_if, PausedScreening, Racer};
use super::{coarsen, prepare, starts, Progress, PwcProblem, SolveSettings, Solved, StartOutcome};
use crate::error::{Error, Result};
use crate::integrate::{Method, Trajectory};
use crate::signal::Pwc;
use crate::system::System;
use nalgebra::DVector;
use std::sync::atomic::AtomicUsize;
use std::sync::OnceLock;
use std::time::Instant;

/// The NLP of one problem: its starts, plus (with `coarsen_levels` > 0) every coarsening of the
/// best control found for sigma + 1 switchings (itself solved the same way, one level less):
/// a control with one more switching finds better basins, and merging two of its pieces keeps
/// it there (a sweep, which knows that control already, runs the stages itself: [`Staged`]).
/// Returns the outcomes and the best index, and what
/// `alongside` returns: work run beside the last stage (the few continued starts, which leave
/// cores idle), e.g. the part of the bounds that does not need the result.
#[allow(clippy::too_many_arguments)]
pub(super) fn nlp<S: System + ?Sized, R: Send>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    xr: &Trajectory,
    x_ref_t: &DVector<f64>,
    method: Method,
    progress: &(dyn Fn(Progress) + Sync),
    alongside: impl FnOnce() -> R + Send,
) -> (Result<(Vec<StartOutcome>, usize)>, R) {
    let outcomes = screened_nlp(sys, problem, settings, xr, x_ref_t, method, progress);
    join_if(
        settings.parallel,
        || {
            outcomes.and_then(|o| {
                Racer::new(sys, problem, settings, x_ref_t, method).finish(o, progress)
            })
        },
        alongside,
    )
}

/// The starts of [`nlp`] screened, before the best go on (see there), in the order: the
/// problem's own starts, then the coarsened ones. The two lists are screened side by side: the
/// own starts from the beginning, while the nested solve screens its starts, continues its best
/// and the coarsenings of that best are screened, a chain in which the own starts fill whatever
/// core it leaves idle. The own starts pause before their checks that compare with the
/// coarsened ones ([`crate::optimize::ScreenCheck::with_others`]) and finish once those are
/// screened, so the order of the work changes no outcome.
#[allow(clippy::too_many_arguments)]
fn screened_nlp<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    xr: &Trajectory,
    x_ref_t: &DVector<f64>,
    method: Method,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Vec<StartOutcome>> {
    let racer = Racer::new(sys, problem, settings, x_ref_t, method);
    let done = AtomicUsize::new(0);
    if !nests(problem, settings) {
        let list = start_list(sys, problem, settings, xr)?;
        return Ok(racer.screen(&list, (&done, list.len()), progress));
    }
    let up = Nested::new(problem, settings);
    // For the progress: the own starts' count, once known, plus the sigma + 1 coarsenings.
    let own_count = OnceLock::new();
    let total = |own: usize| own + problem.sigma + 1;
    let (own, more) = join_if(
        settings.parallel,
        || {
            start_list(sys, problem, settings, xr).map(|list| {
                let n = *own_count.get_or_init(|| list.len());
                racer.screen_paused(&list, (&done, total(n)), progress)
            })
        },
        || {
            let above = (up.screened(sys, xr, x_ref_t, method))
                .and_then(|o| up.best(sys, x_ref_t, method, o));
            let more = coarsened(above);
            let n = own_count.get().copied().unwrap_or(0);
            racer.screen(&more, (&done, total(n)), progress)
        },
    );
    let n = own_count.get().copied().unwrap_or(0);
    let others = screened_costs(&more);
    let mut outcomes = racer.resume(own?, &others, (&done, total(n)), progress);
    outcomes.extend(more);
    Ok(outcomes)
}

/// The screened costs of `outcomes`, for the checks of another list that compare with them
/// ([`crate::optimize::ScreenCheck::with_others`]).
fn screened_costs(outcomes: &[StartOutcome]) -> Vec<f64> {
    outcomes.iter().map(|o| o.screened_cost).collect()
}

/// Whether the NLP of `problem` also starts from the coarsenings of a nested solve's best
/// control (`coarsen_levels` > 0, no `only_starts`, and room for sigma + 2 pieces of the dwell).
fn nests(problem: &PwcProblem, settings: &SolveSettings) -> bool {
    settings.only_starts.is_empty()
        && settings.coarsen_levels > 0
        && (problem.sigma + 2) as f64 * problem.min_dwell_s <= problem.horizon_s
}

/// The coarsened starts: every coarsening of `above` (the best control for sigma + 1), labelled.
fn coarsened(above: Option<Pwc>) -> Vec<(String, Result<Pwc>)> {
    above.map_or(vec![], |a| {
        coarsen(&a)
            .into_iter()
            .enumerate()
            .map(|(k, c)| (format!("coarsened-{}", k + 1), Ok(c)))
            .collect()
    })
}

/// The problem's starts ([`starts`]), only those of `settings.only_starts` if given.
fn start_list<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    xr: &Trajectory,
) -> Result<Vec<(String, Result<Pwc>)>> {
    let mut list = starts(sys, problem, settings, xr);
    if !settings.only_starts.is_empty() {
        list.retain(|(label, _)| settings.only_starts.contains(label));
        if list.is_empty() {
            return Err(Error::input(
                "solver.starts",
                format!("no start is named {:?}", settings.only_starts),
            ));
        }
    }
    Ok(list)
}

/// The nested solve of [`nlp`]: sigma + 1 switchings, one coarsening level less, its own starts
/// only, and only the best screened start continued; its best control is the source of the
/// coarsened starts.
struct Nested {
    problem: PwcProblem,
    settings: SolveSettings,
}

impl Nested {
    fn new(problem: &PwcProblem, settings: &SolveSettings) -> Self {
        Nested {
            problem: PwcProblem {
                sigma: problem.sigma + 1,
                ..problem.clone()
            },
            // Only a source of starts: its best control alone goes on to the end.
            settings: SolveSettings {
                coarsen_levels: settings.coarsen_levels - 1,
                warm_start: None,
                keep: 1,
                ..settings.clone()
            },
        }
    }

    /// Its starts screened (None if that fails).
    fn screened<S: System + ?Sized>(
        &self,
        sys: &S,
        xr: &Trajectory,
        x_ref_t: &DVector<f64>,
        method: Method,
    ) -> Option<Vec<StartOutcome>> {
        let (p, st) = (&self.problem, &self.settings);
        screened_nlp(sys, p, st, xr, x_ref_t, method, &|_| {}).ok()
    }

    /// Its best control after the best screened start went on (None if every start failed).
    fn best<S: System + ?Sized>(
        &self,
        sys: &S,
        x_ref_t: &DVector<f64>,
        method: Method,
        screened: Vec<StartOutcome>,
    ) -> Option<Pwc> {
        let racer = Racer::new(sys, &self.problem, &self.settings, x_ref_t, method);
        let (o, i) = racer.finish(screened, &|_| {}).ok()?;
        o[i].pwc.clone()
    }
}

/// A solve's NLP in two stages, for a sweep that overlaps them across counts ([`sweep`]): the
/// reference and the screening of the problem's own starts up to its checks with the coarsened
/// starts ([`Staged::own`]), then the coarsened starts, the rest of the own starts' screening
/// and the racing ([`Staged::solve`]). The two give exactly [`solve_nlp`]'s outcomes.
pub(super) struct Staged {
    method: Method,
    xr: Trajectory,
    x_aim: DVector<f64>,
    /// The own starts' screening (paused before its checks with the coarsened starts, or
    /// over, the coarsened starts among them, when `whole`).
    own: PausedScreening,
    /// Whether the coarsened starts are among them already.
    whole: bool,
    /// Seconds so far, and of the reference.
    seconds: f64,
    reference_s: f64,
}

impl Staged {
    /// The reference and the screened own starts (`whole`: the coarsened starts too, from a
    /// nested solve, as [`solve_nlp`] without a nested control).
    pub(super) fn own<S: System + ?Sized>(
        sys: &S,
        problem: &PwcProblem,
        settings: &SolveSettings,
        whole: bool,
    ) -> Result<Staged> {
        let clock = Instant::now();
        let (method, xr) = prepare(sys, problem, settings)?;
        let x_aim =
            DVector::from_column_slice(problem.target.as_deref().unwrap_or(xr.final_state()));
        let reference_s = clock.elapsed().as_secs_f64();
        let own = if whole || !nests(problem, settings) {
            let outcomes = screened_nlp(sys, problem, settings, &xr, &x_aim, method, &|_| {})?;
            PausedScreening::ended(outcomes)
        } else {
            let list = start_list(sys, problem, settings, &xr)?;
            let racer = Racer::new(sys, problem, settings, &x_aim, method);
            racer.screen_paused(&list, (&AtomicUsize::new(0), list.len()), &|_| {})
        };
        Ok(Staged {
            method,
            xr,
            x_aim,
            own,
            whole: whole || !nests(problem, settings),
            seconds: clock.elapsed().as_secs_f64(),
            reference_s,
        })
    }

    /// The coarsened starts of `nested` (the best control for sigma + 1; None: from a nested
    /// solve) screened, unless there already, and the starts raced.
    pub(super) fn solve<S: System + ?Sized>(
        self,
        sys: &S,
        problem: &PwcProblem,
        settings: &SolveSettings,
        nested: Option<&Pwc>,
    ) -> Result<Solved> {
        let clock = Instant::now();
        let (x_aim, method) = (&self.x_aim, self.method);
        // A sweep reuses its best own start's result as the nested solve of the count below.
        let racer = Racer::new(sys, problem, settings, x_aim, method).protecting_own();
        let done = AtomicUsize::new(0);
        let outcomes = if self.whole {
            racer.resume(self.own, &[], (&done, 0), &|_| {})
        } else {
            let above = nested.cloned().or_else(|| {
                let up = Nested::new(problem, settings);
                let screened = up.screened(sys, &self.xr, x_aim, method)?;
                up.best(sys, x_aim, method, screened)
            });
            let more = racer.screen(&coarsened(above), (&done, 0), &|_| {});
            let mut outcomes = racer.resume(self.own, &screened_costs(&more), (&done, 0), &|_| {});
            outcomes.extend(more);
            outcomes
        };
        let (outcomes, best) = racer.finish(outcomes, &|_| {})?;
        let seconds = self.seconds + clock.elapsed().as_secs_f64();
        Ok(Solved {
            method,
            xr: self.xr,
            outcomes,
            best,
            seconds,
            phases: vec![
                ("reference".into(), self.reference_s),
                ("nlp".into(), seconds - self.reference_s),
            ],
            reference_rounding: None,
        })
    }
}
