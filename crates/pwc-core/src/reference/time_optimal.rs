//! The time-optimal reference control u* (paper, Section IV.A): the minimum time T* to steer
//! x' = F(x, u) (for ODIN, eq. (20) with the box of `docs/models.md`) from x0 to a target state, and
//! a control that does it.
//!
//! Direct method. The control is a zero-order hold on a grid of N equal intervals of [0, T]
//! (N m values in the box U). For a fixed horizon T the *miss*
//!
//! ```text
//!   miss(T) = min over the grid values p in U^N of || W (x(T; p) - target) ||
//! ```
//!
//! is a box-constrained nonlinear least squares ([`crate::lsq::solve_lsq`], Jacobian
//! W dx(T)/dp exact from [`crate::integrate::final_sensitivities`]). miss(T) is positive for
//! T < T* and zero for T >= T*, so T* is a root-bracketing problem on T:
//!
//! - the bracket (T_lo, T_hi] holds the largest horizon found infeasible and the smallest found
//!   feasible (final-state error norm <= `reach_tol`);
//! - from T_lo a Newton step on miss(T) predicts T*; its slope comes for free from the envelope
//!   theorem, d miss/dT = r . W dx(T)/dT / |r| at the optimal p, with dx(T)/dT (the grid stretched
//!   with T) = F(x(T), u_N) + sum_k (k/N) dx(T)/dt_k from the switching-time sensitivities;
//! - probes just below T_hi (and bisection as a safeguard) pull T_lo up, until
//!   T_hi - T_lo <= rel_tol T_hi;
//! - every solve is warm-started from the best-miss solution at T_lo (the closest to the bang
//!   structure of the time-optimal control), or from the feasible one before there is a T_lo;
//! - a trial point of a solve pays x(T) alone (a plain simulation, bit-identical to the
//!   sensitivities' x(T)), an accepted point the sensitivities too ([`crate::lsq::Split`]).
//!
//! The returned control is the solution at T_hi: it reaches the target to `reach_tol`, and since
//! the time-optimal control has bang arcs (thrusters at +-tmax), singular arcs and many switchings
//! (the paper's Fig. 1), so does this grid control.
//!
//! Measured on the paper's manoeuvre with the spec's model (N = 80, 4 RK4 steps per interval,
//! first guess 15 s): T* = 17.16 s, 1.3% below the paper's 17.39 s, final-state error 2e-6 under
//! an independent adaptive integration, 7.96e9 instructions (1.04e10 before the merge of the
//! sens branch, 2.03e10 before the trial points paid the plain simulation alone). The miss is not convex
//! and this is a local method: other grids and first guesses end in other local optima between
//! 17.06 s and 17.66 s. The faster ones roll and pitch the vehicle by up to ~45 deg so that the
//! vertical thrusters (4 tmax = 23.3 N) add to the horizontal ones (at most 16.5 N): the spec's
//! model admits controls faster than the 17.39 s (17.405 s by collocation) it was calibrated to.
//!
//! Where the cost goes (callgrind, 7.96e9 instructions, today's path): the three infeasible solves
//! run to `max_iter` (300 of the 308 LM iterations; the two feasible ones converge in 4 each);
//! 68% of the instructions are the accepted points' sensitivities (on the rayon workers), 14% the
//! LM steps and 11% the trial simulations (both on the calling thread, which waits for the
//! workers during the sensitivities): 0.61 s wall on 2 threads (0.86 s CPU, median of 10). The
//! calling thread alone (LM steps and trial simulations, 2.5e9; 2.2e9 since the trial
//! simulations evaluate the model by [`crate::system::lanes::Primal`], 7.60e9 in all, 0.57 s) is
//! ~0.25 s: the floor of this path whatever the sensitivities cost. Built for the machine's CPU
//! (`-C target-cpu=native`, AVX2 and FMA: the same bits) it takes 0.55 s. An inexact Jacobian
//! (`jacobian_substeps = 1`) cuts the instructions to 5.65e9 (0.53 s wall) and finds T* =
//! 17.1545 s, but stays opt-in: that shorter reference is harder to follow (the ODIN PWC figures
//! on it: sigma = 10 0.0374 against 0.0277; sweep counts 4-9 worse, 10-12 better); its calling
//! thread (3.1e9: more LM iterations, 409) is then the critical path. Capping the iterations
//! below 100 (20..90 for every solve, or 30..60 for the first one or two) gives T* between 17.154
//! and 18.146 s, worse than today's but at 80 and 90 (17.154, 17.157 s, by chance: 70 gives
//! 17.170 s); more give better T* at a higher cost (120: 17.058 s, 150: 17.052 s). The hybrid
//! (BFGS) LM takes 34 s (dense 640 x 640 steps).
//!
//! Why not a free-final-time NLP: the bisection only needs the box-constrained least squares the
//! rest of pwc already uses, each feasible solve is a certificate that T_hi is achievable, and
//! the target is met to the least-squares tolerance, not to an NLP's constraint tolerance.

use crate::error::{Error, Result};
use crate::integrate::{
    final_point, final_sensitivities, final_sensitivities_with, simulate, Method,
};
use crate::lsq::{solve_lsq, Bounds, LsqSettings, Split};
use crate::models::odin::Odin;
use crate::signal::{Pwc, Signal};
use crate::system::{check_box, eval, System};
use nalgebra::{DMatrix, DVector};
use std::cell::RefCell;
use std::time::Instant;

/// The paper's manoeuvre: eta = (5 m, 4 m, 1.3 m, 0, 0, 0 rad) at rest (nu = 0), from rest at
/// the origin.
pub const ODIN_PAPER_TARGET: [f64; 12] =
    [5.0, 4.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];

/// The paper's minimum time of that manoeuvre (s).
pub const ODIN_PAPER_TIME_S: f64 = 17.39;

/// Solver settings of [`time_optimal`] (kept apart from the problem data x0, target, box).
#[derive(Debug, Clone)]
pub struct TimeOptimalSettings {
    /// Number N of equal control intervals on [0, T]; the grid has N m values.
    pub intervals: usize,
    /// Classical RK4 steps per control interval.
    pub substeps: usize,
    /// RK4 steps per control interval of the Jacobian's discretisation; `None`: `substeps`
    /// (the exact Jacobian of the discrete map). Fewer make each accepted point's sensitivities
    /// that much cheaper (their cost is proportional to the steps) at the price of an inexact
    /// Jacobian (an inexact Levenberg-Marquardt method): the residuals, so the miss and the
    /// reach verdict, and the slope of the miss in T stay those of `substeps`.
    pub jacobian_substeps: Option<usize>,
    /// First horizon tried (s).
    pub t_guess_s: f64,
    /// Horizon cap (s): a target not reached by then counts as unreachable.
    pub t_cap_s: f64,
    /// Relative width of the final bracket: T_hi - T_lo <= rel_tol T_hi.
    pub rel_tol: f64,
    /// A horizon is feasible when the final-state error norm (state units, unweighted) is at most
    /// this.
    pub reach_tol: f64,
    /// Weights W of the final-state error, one per state; `None`: 1 for every state whose unit
    /// is not a rate, `rate_weight_s` for rates (units ending in `/s`).
    pub weights: Option<Vec<f64>>,
    /// Weight of rate states (s): a velocity error of 1 m/s counts like a position error of this
    /// many metres.
    pub rate_weight_s: f64,
    /// At most this many least-squares solves (bracketing steps).
    pub max_solves: usize,
    /// Settings of each least-squares solve.
    pub lsq: LsqSettings,
}

impl Default for TimeOptimalSettings {
    fn default() -> Self {
        TimeOptimalSettings {
            intervals: 80,
            substeps: 4,
            jacobian_substeps: None,
            t_guess_s: 10.0,
            t_cap_s: 1000.0,
            rel_tol: 1e-3,
            reach_tol: 1e-5,
            weights: None,
            rate_weight_s: 2.0,
            max_solves: 40,
            lsq: LsqSettings::default(),
        }
    }
}

/// A time-optimal reference control and how it was found.
#[derive(Debug, Clone)]
pub struct TimeOptimal {
    /// The control u* (zero-order hold, the model's control names, N + 1 knots on [0, T*]).
    pub signal: Signal,
    /// The minimum time T* (s): the smallest horizon found feasible (T_hi).
    pub t_min_s: f64,
    /// The largest horizon found infeasible (s), 0 if none: T* lies in (lower_bound_s, t_min_s]
    /// for the local optimum the method follows (infeasibility is a local verdict of the LSQ).
    pub lower_bound_s: f64,
    /// The target state (state units).
    pub target: Vec<f64>,
    /// x(T*) under `signal` (state units), by RK4 on the solve's own grid (`substeps` steps per
    /// control interval, T* / (intervals substeps) each).
    pub final_state: Vec<f64>,
    /// || x(T*) - target || (state units, unweighted) on that grid: a trajectory on another
    /// grid (a solve's `step_s`) misses by its own distance, larger by the integration error
    /// ([`TimeOptimal::miss_of`]).
    pub miss: f64,
    /// The RK4 step of that grid (s).
    pub step_s: f64,
    /// Number of bracketing steps (one least-squares solve each).
    pub iterations: usize,
    /// Levenberg-Marquardt iterations over all solves.
    pub lsq_iterations: usize,
    /// Wall-clock time of the whole solve (s).
    pub seconds: f64,
}

/// One least-squares solve at a fixed horizon.
struct Trial {
    t: f64,
    p: Vec<f64>,
    /// Weighted miss |W (x(T) - target)|.
    miss_w: f64,
    /// Unweighted miss |x(T) - target|.
    miss: f64,
    /// d miss_w / dT (envelope theorem), NaN when miss_w = 0.
    slope: f64,
    iterations: usize,
}

struct Problem<'a, S: System> {
    sys: &'a S,
    x0: &'a [f64],
    target: &'a [f64],
    weights: Vec<f64>,
    bounds: Bounds,
    n_int: usize,
    substeps: usize,
    /// RK4 steps per interval of the Jacobian ([`TimeOptimalSettings::jacobian_substeps`]).
    jacobian_substeps: usize,
    lsq: &'a LsqSettings,
}

impl<S: System> Problem<'_, S> {
    /// The residuals' integration: `substeps` RK4 steps per interval.
    fn method(&self, t: f64) -> Method {
        self.method_with(t, self.substeps)
    }

    /// RK4 with `substeps` steps per interval of horizon `t` (s).
    fn method_with(&self, t: f64, substeps: usize) -> Method {
        Method::Rk4 {
            step_s: t / (self.n_int * substeps) as f64,
        }
    }

    fn pwc(&self, t: f64, p: &[f64]) -> Pwc {
        let m = self.sys.n_controls();
        let h = t / self.n_int as f64;
        Pwc {
            switching_times: (1..self.n_int).map(|k| k as f64 * h).collect(),
            values: p.chunks(m).map(|c| c.to_vec()).collect(),
            horizon: t,
        }
    }

    /// W (x(T) - target) and W dx(T)/dp, both from the sensitivities of `substeps` RK4 steps
    /// per interval (the residuals' `self.substeps`: the exact Jacobian).
    fn residual_and_jacobian(
        &self,
        t: f64,
        p: &[f64],
        substeps: usize,
    ) -> Result<(DVector<f64>, DMatrix<f64>)> {
        let pwc = self.pwc(t, p);
        let method = self.method_with(t, substeps);
        let s = final_sensitivities_with(self.sys, self.x0, &pwc, method, false)?;
        let n = self.x0.len();
        let r = self.weighted_error(&s.x_final);
        let mut jac = s.d_values;
        for i in 0..n {
            jac.row_mut(i).scale_mut(self.weights[i]);
        }
        Ok((r, jac))
    }

    /// The weighted final-state error alone, by a plain simulation ([`final_point`]: the same
    /// x(T), bit for bit, as [`Self::residual_and_jacobian`]'s sensitivities, at a fraction of
    /// their cost): what a trial point of the least squares needs.
    fn residual(&self, t: f64, p: &[f64]) -> Result<DVector<f64>> {
        let x_final = final_point(self.sys, self.x0, &self.pwc(t, p), self.method(t))?;
        Ok(self.weighted_error(&x_final))
    }

    /// W (x(T) - target).
    fn weighted_error(&self, x_final: &DVector<f64>) -> DVector<f64> {
        DVector::from_fn(self.x0.len(), |i, _| {
            self.weights[i] * (x_final[i] - self.target[i])
        })
    }

    fn solve_at(&self, t: f64, p0: &[f64]) -> Result<Trial> {
        // Trial points pay the plain simulation, accepted ones the sensitivities too. With an
        // inexact Jacobian the residuals of an accepted point are still the plain simulation's:
        // those of its trial (the LM asks for the Jacobian at the trial point it accepted, the
        // same bits), else simulated again.
        let exact = self.jacobian_substeps == self.substeps;
        let last_trial: RefCell<Option<(Vec<f64>, DVector<f64>)>> = RefCell::new(None);
        let residual = |p: &[f64]| {
            let r = self.residual(t, p)?;
            if !exact {
                *last_trial.borrow_mut() = Some((p.to_vec(), r.clone()));
            }
            Ok(r)
        };
        let jacobian = |p: &[f64]| {
            let (r, jac) = self.residual_and_jacobian(t, p, self.jacobian_substeps)?;
            if exact {
                return Ok((r, jac));
            }
            let trial = last_trial.borrow_mut().take();
            let r = match trial {
                Some((q, r)) if q == p => r,
                _ => self.residual(t, p)?,
            };
            Ok((r, jac))
        };
        let out = solve_lsq(Split(residual, jacobian), p0, &self.bounds, self.lsq)?;
        // Miss and its slope in T at the solution (one more sensitivity pass).
        let pwc = self.pwc(t, &out.p);
        let s = final_sensitivities(self.sys, self.x0, &pwc, self.method(t))?;
        let n = self.x0.len();
        let x_final: Vec<f64> = s.x_final.iter().copied().collect();
        let err: Vec<f64> = (0..n).map(|i| x_final[i] - self.target[i]).collect();
        let miss = err.iter().map(|e| e * e).sum::<f64>().sqrt();
        let r: Vec<f64> = (0..n).map(|i| self.weights[i] * err[i]).collect();
        let miss_w = r.iter().map(|e| e * e).sum::<f64>().sqrt();
        let last = pwc.values.last().expect("at least one interval");
        let mut dxdt = eval(self.sys, &x_final, last, t)?;
        for k in 1..self.n_int {
            dxdt += s.d_times.column(k - 1) * (k as f64 / self.n_int as f64);
        }
        let slope = if miss_w > 0.0 {
            (0..n)
                .map(|i| r[i] * self.weights[i] * dxdt[i])
                .sum::<f64>()
                / miss_w
        } else {
            f64::NAN
        };
        Ok(Trial {
            t,
            p: out.p,
            miss_w,
            miss,
            slope,
            iterations: out.iterations,
        })
    }
}

fn check_state(v: &[f64], n: usize, field: &str) -> Result<()> {
    if v.len() != n {
        return Err(Error::input(
            field,
            format!("has {} entries, the model has {n} states", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::input(
            format!("{field}[{i}]"),
            "is not a finite number",
        ));
    }
    Ok(())
}

fn check_settings(s: &TimeOptimalSettings, n: usize) -> Result<()> {
    if !(2..=100_000).contains(&s.intervals) {
        return Err(Error::input(
            "reference.intervals",
            format!("must be between 2 and 100000, got {}", s.intervals),
        ));
    }
    if !(1..=1000).contains(&s.substeps) {
        return Err(Error::input(
            "reference.substeps",
            format!("must be between 1 and 1000, got {}", s.substeps),
        ));
    }
    if let Some(j) = s.jacobian_substeps {
        if !(1..=1000).contains(&j) {
            return Err(Error::input(
                "reference.jacobian_substeps",
                format!("must be between 1 and 1000, got {j}"),
            ));
        }
    }
    if !(s.t_guess_s > 0.0 && s.t_guess_s.is_finite()) {
        return Err(Error::input(
            "reference.t_guess_s",
            format!("must be a positive number of seconds, got {}", s.t_guess_s),
        ));
    }
    if !(s.t_cap_s.is_finite() && s.t_cap_s >= s.t_guess_s) {
        return Err(Error::input(
            "reference.t_cap_s",
            format!(
                "must be a finite number of seconds at least the first guess {} s, got {}",
                s.t_guess_s, s.t_cap_s
            ),
        ));
    }
    if !(s.rel_tol > 0.0 && s.rel_tol < 0.5) {
        return Err(Error::input(
            "reference.rel_tol",
            format!("must be in (0, 0.5), got {}", s.rel_tol),
        ));
    }
    if !(s.reach_tol > 0.0 && s.reach_tol.is_finite()) {
        return Err(Error::input(
            "reference.reach_tol",
            format!("must be a positive number, got {}", s.reach_tol),
        ));
    }
    if !(s.rate_weight_s > 0.0 && s.rate_weight_s.is_finite()) {
        return Err(Error::input(
            "reference.rate_weight_s",
            format!(
                "must be a positive number of seconds, got {}",
                s.rate_weight_s
            ),
        ));
    }
    if s.max_solves == 0 {
        return Err(Error::input("reference.max_solves", "must be at least 1"));
    }
    if let Some(w) = &s.weights {
        if w.len() != n {
            return Err(Error::input(
                "reference.weights",
                format!("has {} entries, the model has {n} states", w.len()),
            ));
        }
        if let Some(i) = w.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
            return Err(Error::input(
                format!("reference.weights[{i}]"),
                format!("must be a positive number, got {}", w[i]),
            ));
        }
    }
    Ok(())
}

/// The minimum-time control from `x0` to `target` (both in the model's state units) within the
/// model's control box, by the direct method of the module doc. `progress` gets one line per
/// bracketing step.
///
/// Errors: bad input ([`Error::Input`]: lengths, non-finite values, target = x0, bad settings);
/// [`Error::Solve`] when the target is not reached within `t_cap_s` or the bracket does not close
/// within `max_solves`; model errors from the integration.
pub fn time_optimal<S: System>(
    sys: &S,
    x0: &[f64],
    target: &[f64],
    settings: &TimeOptimalSettings,
    progress: &dyn Fn(&str),
) -> Result<TimeOptimal> {
    // A diverging trajectory while searching for T* means the target asks for more than the
    // model can do (speeds where the fixed-step integration blows up): say which input.
    time_optimal_inner(sys, x0, target, settings, progress).map_err(|e| match e {
        Error::NonFinite { .. } => Error::Solve(format!(
            "reference.target: the search for the minimum time diverged ({e}); the target is probably out of reach: bring it closer or use more intervals (finer steps)"
        )),
        e => e,
    })
}

fn time_optimal_inner<S: System>(
    sys: &S,
    x0: &[f64],
    target: &[f64],
    settings: &TimeOptimalSettings,
    progress: &dyn Fn(&str),
) -> Result<TimeOptimal> {
    let start = Instant::now();
    let m = sys.n_controls();
    check_inputs(sys, x0, target, settings)?;
    let (lower, upper) = sys.control_bounds();
    check_box(&lower, &upper, m)?;
    let n_int = settings.intervals;
    let bounds = Bounds {
        lower: (0..n_int).flat_map(|_| lower.iter().copied()).collect(),
        upper: (0..n_int).flat_map(|_| upper.iter().copied()).collect(),
        constraints: vec![],
    };
    let prob = Problem {
        sys,
        x0,
        target,
        weights: state_weights(sys, settings),
        bounds,
        n_int,
        substeps: settings.substeps,
        jacobian_substeps: settings.jacobian_substeps.unwrap_or(settings.substeps),
        lsq: &settings.lsq,
    };
    let mut bracket = Bracket::default();
    let mut t_next = settings.t_guess_s;
    let (mut iterations, mut lsq_iterations) = (0, 0);
    loop {
        if iterations >= settings.max_solves {
            return Err(bracket.exhausted(iterations, settings.rel_tol));
        }
        // Warm start from the best-miss solution below T* if there is one: it is closest to the
        // bang structure of the time-optimal control (starting from the feasible solution above
        // T* tends to end in worse local minima of the miss); else from the feasible one.
        let warm: Vec<f64> = match (&bracket.lo, &bracket.hi) {
            (Some(l), _) => l.p.clone(),
            (None, Some(h)) => h.p.clone(),
            (None, None) => (0..n_int)
                .flat_map(|_| (0..m).map(|j| 0.5 * (lower[j] + upper[j])))
                .collect(),
        };
        let trial = prob.solve_at(t_next, &warm)?;
        iterations += 1;
        lsq_iterations += trial.iterations;
        let tried_miss = trial.miss;
        let feasible = bracket.record(trial, settings.reach_tol);
        let (lo_t, hi_t) = bracket.ends();
        progress(&format!(
            "time-optimal step {iterations}: T = {t_next:.4} s, miss {:.3e} ({}), bracket ({lo_t:.4}, {}] s, {} LM iterations, {:.2} s",
            tried_miss,
            if feasible { "reached" } else { "not reached" },
            hi_t.map_or("-".to_string(), |t| format!("{t:.4}")),
            lsq_iterations,
            start.elapsed().as_secs_f64()
        ));
        match bracket.next_horizon(settings.t_cap_s, settings.rel_tol)? {
            Some(t) => t_next = t,
            None => break,
        }
    }
    let best = bracket.hi.expect("loop ends with a feasible horizon");
    let lower_bound_s = bracket.lo.as_ref().map_or(0.0, |l| l.t);
    let names: Vec<String> = sys.controls().into_iter().map(|q| q.name).collect();
    let signal = prob.pwc(best.t, &best.p).to_signal(&names);
    // Final state by plain simulation with the same integrator (it equals the solve's x(T)).
    let traj = simulate(sys, x0, &signal, best.t, prob.method(best.t))?;
    let final_state = traj.final_state().to_vec();
    let miss = distance(&final_state, target);
    debug_assert!(
        (miss - best.miss).abs() < 1e-9 + 1e-6 * best.miss,
        "{} vs {}",
        miss,
        best.miss
    );
    Ok(TimeOptimal {
        signal,
        t_min_s: best.t,
        lower_bound_s,
        target: target.to_vec(),
        final_state,
        miss,
        step_s: match prob.method(best.t) {
            Method::Rk4 { step_s } => step_s,
            _ => unreachable!("the residuals are integrated by RK4"),
        },
        iterations,
        lsq_iterations,
        seconds: start.elapsed().as_secs_f64(),
    })
}

impl TimeOptimal {
    /// The distance (state units, unweighted) of a final state of this reference, e.g. on
    /// another integration grid, from its target.
    pub fn miss_of(&self, final_state: &[f64]) -> f64 {
        distance(final_state, &self.target)
    }
}

/// Euclidean distance of two states.
fn distance(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt()
}

/// The states, the target and the settings checked: a target apart from x0.
fn check_inputs<S: System>(
    sys: &S,
    x0: &[f64],
    target: &[f64],
    settings: &TimeOptimalSettings,
) -> Result<()> {
    let n = sys.n_states();
    check_state(x0, n, "problem.x0")?;
    check_state(target, n, "reference.target")?;
    check_settings(settings, n)?;
    if distance(x0, target) <= settings.reach_tol {
        return Err(Error::input(
            "reference.target",
            "equals x0: the minimum time is 0 s, there is nothing to steer",
        ));
    }
    Ok(())
}

/// The miss weights W: the settings' own, else 1 per state and `rate_weight_s` for rates
/// (states whose unit ends in "/s").
fn state_weights<S: System>(sys: &S, settings: &TimeOptimalSettings) -> Vec<f64> {
    match &settings.weights {
        Some(w) => w.clone(),
        None => sys
            .states()
            .iter()
            .map(|q| {
                if q.unit.ends_with("/s") {
                    settings.rate_weight_s
                } else {
                    1.0
                }
            })
            .collect(),
    }
}

/// The bracket (T_lo, T_hi] around T*: the largest infeasible and the smallest feasible horizon
/// solved so far, and the growth of the probes below T_hi.
struct Bracket {
    lo: Option<Trial>,
    hi: Option<Trial>,
    /// Grows 4x while probes below T_hi keep being feasible.
    probe_scale: f64,
    last_was_probe: bool,
}

impl Default for Bracket {
    fn default() -> Self {
        Bracket {
            lo: None,
            hi: None,
            probe_scale: 1.0,
            last_was_probe: false,
        }
    }
}

impl Bracket {
    /// (T_lo or 0, T_hi if any).
    fn ends(&self) -> (f64, Option<f64>) {
        (
            self.lo.as_ref().map_or(0.0, |l| l.t),
            self.hi.as_ref().map(|h| h.t),
        )
    }

    /// Files a solve as feasible (miss <= reach_tol: a new T_hi if smaller) or not (a new T_lo
    /// if larger and below T_hi); returns whether it was feasible.
    fn record(&mut self, trial: Trial, reach_tol: f64) -> bool {
        let feasible = trial.miss <= reach_tol;
        if feasible {
            if self.last_was_probe {
                self.probe_scale *= 4.0;
            }
            if self.hi.as_ref().is_none_or(|h| trial.t < h.t) {
                // A feasible horizon below T_lo means T_lo's solve stopped at a local minimum.
                if self.lo.as_ref().is_some_and(|l| l.t >= trial.t) {
                    self.lo = None;
                }
                self.hi = Some(trial);
            }
        } else {
            self.probe_scale = 1.0;
            let below_hi = self.hi.as_ref().is_none_or(|h| trial.t < h.t);
            if below_hi && self.lo.as_ref().is_none_or(|l| trial.t > l.t) {
                self.lo = Some(trial);
            }
        }
        self.last_was_probe = false;
        feasible
    }

    /// The next horizon to solve: down from T_hi, up (Newton, else doubling) from T_lo, inside
    /// the bracket by Newton or a probe below T_hi; None once the bracket is within `tol`.
    fn next_horizon(&mut self, cap: f64, tol: f64) -> Result<Option<f64>> {
        Ok(Some(match (&self.lo, &self.hi) {
            (None, None) => unreachable!("every solve sets lo or hi"),
            (None, Some(h)) => 0.6 * h.t,
            (Some(l), None) => {
                if l.t >= cap * (1.0 - 1e-12) {
                    return Err(Error::Solve(format!(
                        "time-optimal: the target is not reached within the horizon cap {cap} s (miss {:.3e} at T = {:.4} s): it may be unreachable with this control box, or raise the cap (TimeOptimalSettings::t_cap_s; from a problem file: 10 times problem.horizon, at least 1000 s)",
                        l.miss, l.t
                    )));
                }
                let newton = newton_from(l, tol);
                let t = if newton.is_finite() {
                    newton.clamp(1.02 * l.t, 2.0 * l.t)
                } else {
                    2.0 * l.t
                };
                t.min(cap)
            }
            (Some(l), Some(h)) => {
                let width = h.t - l.t;
                if width <= tol * h.t {
                    return Ok(None);
                }
                let newton = newton_from(l, tol);
                if newton.is_finite() && newton > l.t + 0.02 * width && newton < h.t * (1.0 - tol) {
                    newton
                } else {
                    // Probe below T_hi: a step of tol/2 relative, growing 4x while probes keep
                    // being feasible, never below the midpoint of the bracket.
                    self.last_was_probe = true;
                    let step = (0.5 * tol * h.t * self.probe_scale)
                        .max(0.25 * width)
                        .min(0.5 * width);
                    h.t - step
                }
            }
        }))
    }

    /// The error after `solves` solves without closing the bracket.
    fn exhausted(&self, solves: usize, tol: f64) -> Error {
        Error::Solve(match (&self.lo, &self.hi) {
            (_, None) => format!(
                "time-optimal: no feasible horizon found in {} solves (largest tried {:.4} s): the target may be unreachable with this control box",
                solves,
                self.lo.as_ref().map_or(0.0, |l| l.t)
            ),
            (l, Some(h)) => format!(
                "time-optimal: the bracket ({:.4}, {:.4}] s did not close to rel_tol {} in {} solves: raise reference.max_solves or rel_tol",
                l.as_ref().map_or(0.0, |l| l.t),
                h.t,
                tol,
                solves
            ),
        })
    }
}

/// The Newton prediction of T* from an infeasible horizon: T + miss / (-slope), with a small
/// overshoot (tol/4 relative) so that it lands on the feasible side; NaN if the slope is useless.
fn newton_from(l: &Trial, tol: f64) -> f64 {
    if l.slope.is_finite() && l.slope < 0.0 {
        (l.t + l.miss_w / -l.slope) * (1.0 + 0.25 * tol)
    } else {
        f64::NAN
    }
}

/// The settings of [`odin_paper_reference`]: the defaults with the first guess 15 s.
pub fn odin_paper_settings() -> TimeOptimalSettings {
    TimeOptimalSettings {
        t_guess_s: 15.0,
        ..Default::default()
    }
}

/// The paper's ODIN reference (Section IV.A): minimum time from rest at the origin to
/// [`ODIN_PAPER_TARGET`] with the box of `odin`, by default with [`odin_paper_settings`].
pub fn odin_paper_reference(
    odin: &Odin,
    settings: Option<TimeOptimalSettings>,
    progress: &dyn Fn(&str),
) -> Result<TimeOptimal> {
    let settings = settings.unwrap_or_else(odin_paper_settings);
    time_optimal(odin, &[0.0; 12], &ODIN_PAPER_TARGET, &settings, progress)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The trial points' residuals (plain simulation) are bit for bit those of the sensitivity
    /// pass the accepted points pay: what makes the split of [`Problem::solve_at`] change
    /// nothing but the cost.
    #[test]
    fn plain_residuals_equal_the_sensitivities_bitwise() {
        let odin = Odin::default();
        let settings = TimeOptimalSettings::default();
        let (lower, upper) = odin.control_bounds();
        let n_int = 12;
        let prob = Problem {
            sys: &odin,
            x0: &[0.0; 12],
            target: &ODIN_PAPER_TARGET,
            weights: state_weights(&odin, &settings),
            bounds: Bounds {
                lower: (0..n_int).flat_map(|_| lower.iter().copied()).collect(),
                upper: (0..n_int).flat_map(|_| upper.iter().copied()).collect(),
                constraints: vec![],
            },
            n_int,
            substeps: 3,
            jacobian_substeps: 3,
            lsq: &settings.lsq,
        };
        // Controls across the box, some at its bounds (bang arcs), a few in between.
        let m = lower.len();
        let p: Vec<f64> = (0..n_int * m)
            .map(|k| {
                let (lo, hi) = (lower[k % m], upper[k % m]);
                match k % 5 {
                    0 => lo,
                    1 => hi,
                    _ => lo + (hi - lo) * ((k * 37 % 101) as f64 / 101.0),
                }
            })
            .collect();
        for t in [9.0, 17.160355211081686] {
            let plain = prob.residual(t, &p).unwrap();
            let (with_jacobian, jac) = prob.residual_and_jacobian(t, &p, 3).unwrap();
            assert_eq!(jac.shape(), (12, n_int * m));
            assert!(plain.norm() > 0.1, "a trajectory that misses the target");
            for i in 0..12 {
                assert_eq!(
                    plain[i].to_bits(),
                    with_jacobian[i].to_bits(),
                    "T = {t} s, residual {i}: {} vs {}",
                    plain[i],
                    with_jacobian[i]
                );
            }
        }
    }
}
