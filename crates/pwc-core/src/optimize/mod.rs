//! PWC synthesis with a fixed number of switchings (paper, Section III.B): from the initial
//! guesses of [`crate::guess`], nonlinear programming over all switching times and constant values
//! together, minimising the weighted final-state error ||W (x~(T) - x*(T))||, then the bounds of
//! [`crate::bound`] for the result.
//!
//! The NLP is a least-squares problem with n residuals and exact Jacobians
//! ([`crate::integrate::final_sensitivities`]), solved by the constrained Levenberg-Marquardt
//! method of [`crate::lsq`]: values in the box U, switching times ordered with a minimum dwell
//! (linear inequalities t_1 >= d, t_{i+1} - t_i >= d, t_sigma <= T - d), and under the model's
//! state-dependent ceilings where it has them ([`crate::ceiling`]: the float's sea floor). Several deterministic
//! starts run in parallel (rayon): eq. (19) values on evenly spaced times, on the optimal
//! segmentation and on the reference's largest jumps; the sampled reference (the paper's naive
//! guess); the paper's "opposite" guesses (zero and full actuation); seeded random values; and an
//! optional warm start. The best is kept, all are reported. [`stages`] schedules the screening,
//! the nested solve and the racing so that no core waits on another; inside one start the
//! sensitivities' lane chunks run in parallel too ([`crate::integrate`]), so a core left without
//! a start of its own helps the last ones. The results do not depend on the number of threads.

mod problem;
mod race;
mod settings;
mod stages;
mod starts;
mod sweep;

pub use problem::PwcProblem;
pub(crate) use race::Race;
pub use race::{nlp_bounds, pack, unpack};
pub use settings::{Progress, ScreenCheck, SolveSettings, StartOutcome, BOUND_GRID};
pub use starts::{coarsen, refine, starts, SplitMix};
pub use sweep::{sweep, sweep_apriori, sweep_until};

use crate::bound::{
    bounds, trajectory_rounding, BoundFigures, BoundSettings, Eq16, ScalingSettings, Theorem1,
    TrajectoryRounding,
};
use crate::error::{Error, Result};
use crate::integrate::{simulate, Method, Trajectory};
use crate::lognorm::Norm;
use crate::signal::Pwc;
use crate::system::System;
use nalgebra::DVector;
use stages::{nlp, Staged};
use std::time::Instant;

/// The result of [`solve`].
#[derive(Debug, Clone)]
pub struct Solution {
    pub pwc: Pwc,
    pub final_state: Vec<f64>,
    pub reference_final_state: Vec<f64>,
    /// final_state - reference_final_state.
    pub final_error: Vec<f64>,
    /// Euclidean norm of final_error (unweighted).
    pub final_error_norm: f64,
    /// ||W final_error||_2 (against the reference's final state).
    pub weighted_error_norm: f64,
    /// ||W (final_state - aim)||_2, aim = problem.target or the reference's final state: the
    /// NLP's objective.
    pub objective_norm: f64,
    /// Every bound figure of the returned control (Theorem 1, eq. 16, the a-posteriori bound,
    /// the best of them, ratios and timing), exactly as the report prints them.
    pub bounds: BoundFigures,
    /// Theorem 1 over time (Euclidean with the scaling for the 2-norm).
    pub theorem1: Theorem1,
    /// Eq. (16) piece by piece (same norm as `bound_eq16`).
    pub eq16: Eq16,
    pub starts: Vec<StartOutcome>,
    pub best_start: String,
    /// Iterations of the best start.
    pub iterations: usize,
    pub solve_seconds: f64,
    /// Wall-clock seconds per phase: reference, nlp (with the guesses), bounds.
    pub phase_seconds: Vec<(String, f64)>,
    pub reference_trajectory: Trajectory,
    pub trajectory: Trajectory,
}

/// More pieces than integration steps over the horizon cannot be resolved (and the NLP's cost
/// grows with the cube of sigma): such a count is refused, naming the fix.
fn check_resolution(sigma: usize, horizon_s: f64, method: Method) -> Result<()> {
    let max_sigma = match method {
        Method::Rk4 { step_s } => ((horizon_s / step_s).floor() as usize)
            .saturating_sub(1)
            .min(MAX_SWITCHINGS),
        Method::Dopri { .. } => MAX_SWITCHINGS,
    };
    if sigma > max_sigma {
        return Err(Error::input(
            "problem.switchings",
            format!(
                "{sigma} switchings are more than this problem resolves (at most {max_sigma}: one per integration step of solver.step_s, and never more than {MAX_SWITCHINGS}): use fewer switchings or a smaller solver.step_s"
            ),
        ));
    }
    Ok(())
}

/// Whether every count of `sigmas` can be resolved with `settings`' integration (the check
/// every solve makes first, [`check_resolution`]) and fits its pieces of at least the dwell in
/// the horizon, before a sweep spends its work on the others.
pub fn check_counts(
    problem: &PwcProblem,
    settings: &SolveSettings,
    sigmas: &[usize],
) -> Result<()> {
    let method = settings.method_for(problem.horizon_s);
    sigmas.iter().try_for_each(|&sigma| {
        check_resolution(sigma, problem.horizon_s, method)?;
        problem.check_dwell(sigma)
    })
}

/// The largest number of switchings pwc accepts.
pub const MAX_SWITCHINGS: usize = 1000;

/// Error unless `pwc` fits the problem as it is: its horizon, ordered times inside (0, T),
/// pieces of at least min_dwell, values in the box.
pub(crate) fn check_fits(problem: &PwcProblem, pwc: &Pwc) -> Result<()> {
    let pwc = &Pwc::new(pwc.switching_times.clone(), pwc.values.clone(), pwc.horizon)?;
    if (pwc.horizon - problem.horizon_s).abs() > 1e-9 * problem.horizon_s {
        return Err(Error::input(
            "control",
            format!(
                "ends at {} s, the problem's horizon is {} s",
                pwc.horizon, problem.horizon_s
            ),
        ));
    }
    if pwc.values[0].len() != problem.lower.len() {
        return Err(Error::input(
            "control",
            format!(
                "has {} components, the model has {} controls",
                pwc.values[0].len(),
                problem.lower.len()
            ),
        ));
    }
    pwc.check_in_box(&problem.lower, &problem.upper)?;
    let knots = pwc.knots();
    if let Some(i) = (0..pwc.values.len()).find(|&i| knots[i + 1] - knots[i] < problem.min_dwell_s)
    {
        return Err(Error::input(
            format!("control: piece {i}"),
            format!(
                "lasts {} s, less than control.min_dwell = {} s",
                knots[i + 1] - knots[i],
                problem.min_dwell_s
            ),
        ));
    }
    Ok(())
}

/// Checks the problem and the settings, and integrates the reference: what every solve needs.
fn prepare<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
) -> Result<(Method, Trajectory)> {
    problem.validate(sys)?;
    let method = settings.method_for(problem.horizon_s);
    method.check()?;
    check_resolution(problem.sigma, problem.horizon_s, method)?;
    let xr = simulate(
        sys,
        &problem.x0,
        &problem.reference,
        problem.horizon_s,
        method,
    )?;
    Ok((method, xr))
}

/// Solves the PWC problem: all starts, the best kept, with its bounds.
pub fn solve<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Solution> {
    solve_nlp(sys, problem, settings, true, progress)?.finish(sys, problem, settings, None)
}

/// A solve up to its NLP's outcomes (the bounds still to come: [`Solved::finish`]).
struct Solved {
    method: Method,
    xr: Trajectory,
    outcomes: Vec<StartOutcome>,
    best: usize,
    /// Seconds so far, and per phase.
    seconds: f64,
    phases: Vec<(String, f64)>,
    /// The reference's enclosed rounding for the validated bound, computed while the NLP ran
    /// (None: by the bounds).
    reference_rounding: Option<Result<TrajectoryRounding>>,
}

/// The reference and the NLP of a solve (`enclose_reference`: the reference's part of the
/// validated bound too, alongside the NLP).
fn solve_nlp<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    enclose_reference: bool,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Solved> {
    let clock = Instant::now();
    let (method, xr) = prepare(sys, problem, settings)?;
    let x_aim = DVector::from_column_slice(problem.target.as_deref().unwrap_or(xr.final_state()));
    let mut phases = vec![("reference".to_string(), clock.elapsed().as_secs_f64())];
    // The reference's part of the validated bound depends on the reference alone: enclosed
    // beside the NLP's continued starts, it fills the cores they leave idle.
    let (nlp, reference_rounding) = nlp(
        sys,
        problem,
        settings,
        &xr,
        &x_aim,
        method,
        progress,
        || {
            enclose_reference
                .then(|| trajectory_rounding(sys, method, &xr, &problem.reference))
                .flatten()
        },
    );
    let (outcomes, best) = nlp?;
    phases.push(("nlp".into(), clock.elapsed().as_secs_f64() - phases[0].1));
    Ok(Solved {
        method,
        xr,
        outcomes,
        best,
        seconds: clock.elapsed().as_secs_f64(),
        phases,
        reference_rounding,
    })
}

impl Solved {
    /// The solution of the best start, with its bounds (`reference_rounding`: the reference's
    /// part of the validated bound if enclosed already, else this solve's own or none).
    fn finish<S: System + ?Sized>(
        self,
        sys: &S,
        problem: &PwcProblem,
        settings: &SolveSettings,
        reference_rounding: Option<&Result<TrajectoryRounding>>,
    ) -> Result<Solution> {
        let b = &self.outcomes[self.best];
        let (pwc, label, iterations) = (b.pwc.clone().unwrap(), b.label.clone(), b.iterations);
        finish(
            sys,
            problem,
            settings,
            self.method,
            (
                self.xr,
                reference_rounding.or(self.reference_rounding.as_ref()),
            ),
            pwc,
            self.outcomes,
            label,
            iterations,
            self.seconds,
            self.phases,
        )
    }

    /// The best control.
    fn best_pwc(&self) -> &Pwc {
        self.outcomes[self.best].pwc.as_ref().unwrap()
    }

    /// The best cost 0.5 ||W (x(T) - aim)||^2.
    fn best_cost(&self) -> f64 {
        self.outcomes[self.best].cost
    }

    /// Adds the outcomes of another NLP of the same problem (relabelled `label`), the best kept.
    fn absorb(&mut self, other: Solved, label: &str) {
        let offset = self.outcomes.len();
        let better = other.best_cost() < self.best_cost();
        self.seconds += other.seconds;
        for mut o in other.outcomes {
            o.label = label.to_string();
            self.outcomes.push(o);
        }
        if better {
            self.best = offset + other.best;
        }
    }

    /// The best control among the starts of the problem itself (no coarsened or warm start):
    /// what the nested solve of the count below would find ([`nested_best`]).
    fn best_own(&self) -> Option<Pwc> {
        race::best_own(&self.outcomes, race::is_own).and_then(|i| self.outcomes[i].pwc.clone())
    }
}

/// The trajectories, errors and bounds of a given PWC control (no optimisation): what
/// `pwc simulate` reports. The control must fit the problem: sigma switchings inside (0, T),
/// pieces of at least min_dwell, values in the box.
pub fn evaluate<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    pwc: &Pwc,
    settings: &SolveSettings,
) -> Result<Solution> {
    let clock = Instant::now();
    let (method, xr) = prepare(sys, problem, settings)?;
    check_fits(problem, pwc)?;
    let pwc = pwc.clone();
    let phases = vec![("reference".to_string(), clock.elapsed().as_secs_f64())];
    finish(
        sys,
        problem,
        settings,
        method,
        (xr, None),
        pwc,
        vec![],
        "given control".into(),
        0,
        clock.elapsed().as_secs_f64(),
        phases,
    )
}

/// The solution of a chosen control: its trajectory, errors and bounds.
#[allow(clippy::too_many_arguments)]
fn finish<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    method: Method,
    (xr, reference_rounding): (Trajectory, Option<&Result<TrajectoryRounding>>),
    pwc: Pwc,
    starts: Vec<StartOutcome>,
    best_start: String,
    iterations: usize,
    spent: f64,
    mut phases: Vec<(String, f64)>,
) -> Result<Solution> {
    let clock = Instant::now();
    let up = pwc.to_signal(&problem.reference.names);
    let xp = simulate(sys, &problem.x0, &up, problem.horizon_s, method)?;
    // Eq. (16) sampled as densely as the Theorem-1 grid (at least guess_samples per piece).
    let per_piece = settings
        .guess_samples
        .max(settings.bound_grid / (pwc.sigma() + 1));
    let b = bounds(
        sys,
        &problem.norm,
        (&xr, &problem.reference, reference_rounding),
        &xp,
        &up,
        &pwc.switching_times,
        problem.horizon_s,
        settings.bound_grid,
        per_piece,
        &BoundSettings {
            scaling: ScalingSettings {
                full_matrix_segments: settings.bound_full_matrix,
                ..ScalingSettings::default()
            },
            tube_pieces: settings.bound_tube_pieces,
            method: Some(method),
        },
    )?;
    let final_state = xp.final_state().to_vec();
    let reference_final_state = xr.final_state().to_vec();
    let final_error: Vec<f64> = final_state
        .iter()
        .zip(&reference_final_state)
        .map(|(a, b)| a - b)
        .collect();
    let aim = problem.target.as_deref().unwrap_or(&reference_final_state);
    let miss: Vec<f64> = final_state.iter().zip(aim).map(|(a, b)| a - b).collect();
    let weights = Norm::Weighted2(problem.weights.clone());
    phases.push(("bounds".into(), clock.elapsed().as_secs_f64()));
    Ok(Solution {
        weighted_error_norm: weights.vector(&final_error),
        objective_norm: weights.vector(&miss),
        final_error_norm: Norm::Two.vector(&final_error),
        final_state,
        reference_final_state,
        bounds: BoundFigures::new(&b, &problem.norm, &final_error),
        final_error,
        theorem1: b.theorem1,
        eq16: b.eq16,
        best_start,
        iterations,
        starts,
        solve_seconds: spent + clock.elapsed().as_secs_f64(),
        phase_seconds: phases,
        reference_trajectory: xr,
        trajectory: xp,
        pwc,
    })
}
