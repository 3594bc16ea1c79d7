//! PWC synthesis with a fixed number of switchings (paper, Section III.B): from the initial
//! guesses of [`crate::guess`], nonlinear programming over all switching times and constant values
//! together, minimising the weighted final-state error ||W (x~(T) - x*(T))||, then the bounds of
//! [`crate::bound`] for the result.
//!
//! The NLP is a least-squares problem with n residuals and exact Jacobians
//! ([`crate::integrate::final_sensitivities`]), solved by the constrained Levenberg-Marquardt
//! method of [`crate::lsq`]: values in the box U, switching times ordered with a minimum dwell
//! (linear inequalities t_1 >= d, t_{i+1} - t_i >= d, t_sigma <= T - d). Several deterministic
//! starts run in parallel (rayon): eq. (19) values on evenly spaced times, on the optimal
//! segmentation and on the reference's largest jumps; the sampled reference (the paper's naive
//! guess); the paper's "opposite" guesses (zero and full actuation); seeded random values; and an
//! optional warm start. The best is kept, all are reported.

use crate::bound::{bounds, BoundFigures, Eq16, ScalingSettings, Theorem1};
use crate::ceiling;
use crate::error::{Error, Result};
use crate::guess::{
    enforce_dwell, even_times, largest_jump_times, sampled_reference, segmentation_times,
    values_for_times,
};
use crate::integrate::{final_sensitivities, simulate, Method, Trajectory};
use crate::lognorm::Norm;
use crate::lsq::{Bounds, LevenbergMarquardt, LinearConstraint, LsqSettings, LsqSolver};
use crate::signal::{Pwc, Signal};
use crate::system::{check_box, System};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use std::time::Instant;

/// Problem data: what to approximate, over which horizon, with how many switchings.
#[derive(Debug, Clone)]
pub struct PwcProblem {
    /// Initial state (model units).
    pub x0: Vec<f64>,
    /// Horizon T (s).
    pub horizon_s: f64,
    /// The reference control u* (ZOH), covering [0, T].
    pub reference: Signal,
    /// Number of switchings sigma (the PWC control has sigma + 1 pieces).
    pub sigma: usize,
    /// The control box U.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Minimum length of each piece (s).
    pub min_dwell_s: f64,
    /// Final-state error weights W (one per state, >= 0, not all zero).
    pub weights: Vec<f64>,
    /// The norm of the bounds.
    pub norm: Norm,
    /// The final state to aim at in place of the reference's x*(T) (e.g. the float's goal);
    /// None: x*(T), as in the paper. The bounds always compare with the reference trajectory.
    pub target: Option<Vec<f64>>,
}

impl PwcProblem {
    /// A problem with the model's box, unit weights, the 2-norm and no dwell constraint.
    pub fn new<S: System + ?Sized>(
        sys: &S,
        x0: Vec<f64>,
        horizon_s: f64,
        reference: Signal,
        sigma: usize,
    ) -> Self {
        let (lower, upper) = sys.control_bounds();
        PwcProblem {
            weights: vec![1.0; x0.len()],
            x0,
            horizon_s,
            reference,
            sigma,
            lower,
            upper,
            min_dwell_s: 0.0,
            norm: Norm::Two,
            target: None,
        }
    }

    /// Checks the problem against the model (lengths, box, horizon, reference, dwell, weights).
    pub fn validate<S: System + ?Sized>(&self, sys: &S) -> Result<()> {
        let (n, m) = (sys.n_states(), sys.n_controls());
        if self.x0.len() != n {
            return Err(Error::input(
                "problem.x0",
                format!("has {} entries, the model has {n} states", self.x0.len()),
            ));
        }
        if let Some(i) = self.x0.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                format!("problem.x0[{i}]"),
                "is not a finite number",
            ));
        }
        if !(self.horizon_s.is_finite() && self.horizon_s > 0.0) {
            return Err(Error::input(
                "problem.horizon",
                format!(
                    "must be a positive number of seconds, got {}",
                    self.horizon_s
                ),
            ));
        }
        check_box(&self.lower, &self.upper, m)?;
        if self.reference.dim() != m {
            return Err(Error::input(
                "reference",
                format!(
                    "has {} control columns, the model has {m} controls",
                    self.reference.dim()
                ),
            ));
        }
        self.reference.check_covers(self.horizon_s, "reference")?;
        if !(self.min_dwell_s >= 0.0 && self.min_dwell_s.is_finite()) {
            return Err(Error::input(
                "control.min_dwell",
                format!("must be >= 0 s, got {}", self.min_dwell_s),
            ));
        }
        if (self.sigma + 1) as f64 * self.min_dwell_s > self.horizon_s {
            return Err(Error::input(
                "problem.switchings",
                format!(
                    "{} pieces of at least {} s (control.min_dwell) do not fit in the horizon {} s: use at most {} switchings or a shorter min_dwell",
                    self.sigma + 1,
                    self.min_dwell_s,
                    self.horizon_s,
                    ((self.horizon_s / self.min_dwell_s).floor() as usize).saturating_sub(1)
                ),
            ));
        }
        if self.weights.len() != n {
            return Err(Error::input(
                "objective.weights",
                format!(
                    "has {} entries, the model has {n} states",
                    self.weights.len()
                ),
            ));
        }
        if self.weights.iter().any(|w| !(w.is_finite() && *w >= 0.0))
            || self.weights.iter().all(|w| *w == 0.0)
        {
            return Err(Error::input(
                "objective.weights",
                "must be finite, >= 0 and not all zero",
            ));
        }
        // The cost squares the weighted errors: a weight beyond 1e75 (or a nonzero one below
        // 1e-75) overflows (or underflows) it, and every start fails with an infinite cost.
        if let Some((i, w)) = self
            .weights
            .iter()
            .enumerate()
            .find(|(_, w)| **w != 0.0 && !(1e-75..=1e75).contains(*w))
        {
            return Err(Error::input(
                format!("objective.weights[{i}]"),
                format!("{w:e} is out of range: give weights between 1e-75 and 1e75 (or 0); only their ratios matter, so divide them all by a common factor"),
            ));
        }
        self.norm.check(n)?;
        if let Some(t) = &self.target {
            if t.len() != n || t.iter().any(|v| !v.is_finite()) {
                return Err(Error::input(
                    "objective.target",
                    format!("needs {n} finite numbers (one per state), got {}", t.len()),
                ));
            }
        }
        Ok(())
    }
}

/// Solver settings (kept apart from the problem data).
#[derive(Debug, Clone)]
pub struct SolveSettings {
    /// Integration method for every trajectory and sensitivity.
    pub method: Method,
    /// Maximum Levenberg-Marquardt iterations per start.
    pub max_iter: usize,
    /// Racing: every start first runs this many iterations, then only the `keep` best go on
    /// to `max_iter` (most starts end in poor local minima; screening saves their cost).
    pub screen_iter: usize,
    /// How many starts go on after screening.
    pub keep: usize,
    /// Also start from every coarsening of the best control with sigma + 1 switchings, found
    /// the same way with one level less (0: off). One level costs about one more solve.
    pub coarsen_levels: usize,
    /// Number of seeded random starts (in addition to the deterministic ones).
    pub random_starts: usize,
    /// Seed of the random starts.
    pub seed: u64,
    /// An extra start (e.g. the solution for sigma - 1, refined).
    pub warm_start: Option<Pwc>,
    /// Samples per piece for eq. (19).
    pub guess_samples: usize,
    /// Uniform grid steps for the Theorem-1 bound (plus every knot).
    pub bound_grid: usize,
    /// Run the starts in parallel.
    pub parallel: bool,
    /// Only the starts with these labels (empty: all), e.g. `["sampled-reference"]` for the
    /// paper's naive-guess experiment.
    pub only_starts: Vec<String>,
    /// The NLP method and its settings (its `max_iter` is set per phase from `screen_iter` and
    /// `max_iter` above).
    pub nlp: LevenbergMarquardt,
}

impl Default for SolveSettings {
    fn default() -> Self {
        SolveSettings {
            method: Method::Rk4 { step_s: 0.0 },
            max_iter: 300,
            screen_iter: 15,
            keep: 3,
            coarsen_levels: 1,
            random_starts: 2,
            seed: 1,
            warm_start: None,
            guess_samples: 40,
            bound_grid: 400,
            parallel: true,
            only_starts: vec![],
            nlp: LevenbergMarquardt(LsqSettings {
                hybrid: true,
                // Stop when a step gains less than 1e-7 of the cost: the error norm has then
                // converged to about 4 digits (1e-12 took 2x the time for the same ODIN result).
                ftol: 1e-7,
                ..Default::default()
            }),
        }
    }
}

impl SolveSettings {
    /// The method with an RK4 step of 0 replaced by horizon / 200.
    pub fn method_for(&self, horizon: f64) -> Method {
        match self.method {
            Method::Rk4 { step_s } if step_s <= 0.0 => Method::Rk4 {
                step_s: horizon / 200.0,
            },
            m => m,
        }
    }
}

/// Progress of a solve: `done` of `total` starts finished.
#[derive(Debug, Clone)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    pub message: String,
}

/// What one start gave.
#[derive(Debug, Clone, serde::Serialize)]
pub struct StartOutcome {
    pub label: String,
    /// Euclidean final-state error of the start before optimisation.
    pub initial_error_norm: f64,
    /// ... and after.
    pub final_error_norm: f64,
    pub iterations: usize,
    pub seconds: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    #[serde(skip)]
    pub pwc: Option<Pwc>,
    /// Weighted objective 0.5 ||W e||^2 after optimisation.
    #[serde(skip)]
    pub cost: f64,
    /// True if the start survived screening and was optimised to the end.
    pub continued: bool,
}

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

/// SplitMix64: a tiny deterministic generator for the seeded random starts and the ensembles'
/// seeded samples (a dependency for ten lines was not worth it). `SplitMix(seed)`.
pub struct SplitMix(pub u64);
impl SplitMix {
    /// The next number, uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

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
    let f = |p: &[f64]| -> Result<ceiling::Evaluation> {
        let pwc = unpack(p, sigma, m, problem.horizon_s);
        let s = final_sensitivities(sys, &problem.x0, &pwc, method)?;
        let r = (&s.x_final - x_ref_t).component_mul(&w);
        let mut j = DMatrix::zeros(r.len(), p.len());
        j.columns_mut(0, sigma).copy_from(&s.d_times);
        j.columns_mut(sigma, (sigma + 1) * m).copy_from(&s.d_values);
        for i in 0..r.len() {
            j.row_mut(i).scale_mut(w[i]);
        }
        Ok((r, j, s.steps))
    };
    let layout = ceiling::Layout {
        sigma,
        m,
        horizon_s: problem.horizon_s,
    };
    let out = ceiling::minimize(
        sys,
        &problem.x0,
        nlp,
        f,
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
fn error_norm<S: System + ?Sized>(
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

/// The labelled starts of a solve (see the module doc).
pub fn starts<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    xr: &Trajectory,
) -> Vec<(String, Result<Pwc>)> {
    let (s, t, d) = (problem.sigma, problem.horizon_s, problem.min_dwell_s);
    let (lo, hi) = (&problem.lower, &problem.upper);
    let ur = &problem.reference;
    let mut even = even_times(s, t);
    let _ = enforce_dwell(&mut even, t, d);
    let eq19 = |times: &[f64]| {
        values_for_times(
            sys,
            &problem.norm,
            xr,
            ur,
            times,
            t,
            lo,
            hi,
            settings.guess_samples,
        )
    };
    let constant = |v: Vec<f64>| Pwc::new(even.clone(), vec![v; s + 1], t);
    let mut out: Vec<(String, Result<Pwc>)> = vec![
        ("eq19-even".into(), eq19(&even)),
        (
            "eq19-segmentation".into(),
            segmentation_times(sys, &problem.norm, xr, ur, s, t, d).and_then(|ts| eq19(&ts)),
        ),
        (
            "eq19-largest-jumps".into(),
            eq19(&largest_jump_times(ur, s, t, lo, hi, d)),
        ),
        (
            "sampled-reference".into(),
            sampled_reference(ur, s, t, lo, hi).map(|mut p| {
                let _ = enforce_dwell(&mut p.switching_times, t, d);
                p
            }),
        ),
        (
            "zero".into(),
            constant((0..lo.len()).map(|j| 0.0f64.clamp(lo[j], hi[j])).collect()),
        ),
        ("full".into(), constant(hi.clone())),
    ];
    let mut rng = SplitMix(settings.seed);
    for k in 0..settings.random_starts {
        let values = (0..=s)
            .map(|_| {
                (0..lo.len())
                    .map(|j| lo[j] + (hi[j] - lo[j]) * rng.next_f64())
                    .collect()
            })
            .collect();
        // Every other random start also draws its switching times (sorted, with the dwell).
        let times = if k % 2 == 0 {
            even.clone()
        } else {
            let mut ts: Vec<f64> = (0..s).map(|_| t * rng.next_f64()).collect();
            ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let _ = enforce_dwell(&mut ts, t, d.max(1e-3 * t / (s + 1) as f64));
            ts
        };
        out.push((format!("random-{}", k + 1), Pwc::new(times, values, t)));
    }
    if let Some(w) = &settings.warm_start {
        if w.sigma() == s && (w.horizon - t).abs() <= 1e-9 * t {
            // Used as it is, so it must fit the problem.
            let fits = check_fits(problem, w);
            out.push(("warm-start".into(), fits.map(|_| w.clone())));
        }
    }
    out
}

/// Runs the labelled starts (screening, then the best `keep` to the end) and returns every
/// outcome with the index of the best.
fn run_starts<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    x_ref_t: &DVector<f64>,
    method: Method,
    list: &[(String, Result<Pwc>)],
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<(Vec<StartOutcome>, usize)> {
    let x_ref_t = x_ref_t.clone();
    // One phase of one start: optimise from `from` for `iters` iterations.
    let run = |o: &mut StartOutcome, from: &Pwc, iters: usize| {
        let t0 = Instant::now();
        match optimise_start(sys, problem, &x_ref_t, from, method, &settings.nlp, iters) {
            Ok((pwc, cost, it)) => {
                o.final_error_norm =
                    error_norm(sys, problem, &x_ref_t, &pwc, method).unwrap_or(f64::NAN);
                o.cost = cost;
                o.iterations += it;
                o.pwc = Some(pwc);
            }
            // A failed continuation keeps what screening found (and its cost).
            Err(e) => o.error = Some(e.to_string()),
        }
        o.seconds += t0.elapsed().as_secs_f64();
    };
    let initial = |st: &Pwc| error_norm(sys, problem, &x_ref_t, st, method).unwrap_or(f64::NAN);
    let race = Race {
        screen: settings.screen_iter.min(settings.max_iter),
        keep: settings.keep,
        max_iter: settings.max_iter,
        parallel: settings.parallel,
        what: "error".into(),
    };
    race.run(list, &initial, &run, progress)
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
        let total = list.len();
        let done = std::sync::atomic::AtomicUsize::new(0);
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
                continued: false,
            };
            match start {
                Ok(st) => {
                    o.initial_error_norm = initial(st);
                    phase(&mut o, st, self.screen);
                }
                Err(e) => o.error = Some(e.to_string()),
            }
            let k = done.fetch_add(1, std::sync::atomic::Ordering::SeqCst) + 1;
            progress(Progress {
                done: k,
                total,
                message: format!("screened start {label}: {what} {:.4e}", o.final_error_norm),
            });
            o
        };
        let mut outcomes: Vec<StartOutcome> = if self.parallel {
            list.par_iter().map(screened).collect()
        } else {
            list.iter().map(screened).collect()
        };
        // The best `keep` go on.
        let mut order: Vec<usize> = (0..outcomes.len())
            .filter(|&i| outcomes[i].cost.is_finite())
            .collect();
        order.sort_by(|&a, &b| outcomes[a].cost.total_cmp(&outcomes[b].cost));
        order.truncate(self.keep.max(1));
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

/// Every way of removing one switching from `p`: pieces i and i + 1 merged, with the
/// duration-weighted mean of their values. Starts for sigma from a solution for sigma + 1.
pub fn coarsen(p: &Pwc) -> Vec<Pwc> {
    let k = p.knots();
    (0..p.sigma())
        .map(|i| {
            let (d0, d1) = (k[i + 1] - k[i], k[i + 2] - k[i + 1]);
            let mut values = p.values.clone();
            values[i] = p.values[i]
                .iter()
                .zip(&p.values[i + 1])
                .map(|(a, b)| (a * d0 + b * d1) / (d0 + d1))
                .collect();
            values.remove(i + 1);
            let mut times = p.switching_times.clone();
            times.remove(i);
            Pwc {
                switching_times: times,
                values,
                horizon: p.horizon,
            }
        })
        .collect()
}

/// The NLP of one problem: its starts, plus (with `coarsen_levels` > 0) every coarsening of the
/// best control found for sigma + 1 switchings (itself solved the same way, one level less):
/// a control with one more switching finds better basins, and merging two of its pieces keeps
/// it there. Returns the outcomes and the best index.
fn nlp<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    xr: &Trajectory,
    x_ref_t: &DVector<f64>,
    method: Method,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<(Vec<StartOutcome>, usize)> {
    let mut list = starts(sys, problem, settings, xr);
    if !settings.only_starts.is_empty() {
        list.retain(|(label, _)| settings.only_starts.contains(label));
        if list.is_empty() {
            return Err(Error::input(
                "solver.starts",
                format!("no start is named {:?}", settings.only_starts),
            ));
        }
    } else if settings.coarsen_levels > 0
        && (problem.sigma + 2) as f64 * problem.min_dwell_s <= problem.horizon_s
    {
        let up = PwcProblem {
            sigma: problem.sigma + 1,
            ..problem.clone()
        };
        // Only a source of starts: its best control alone goes on to the end.
        let st = SolveSettings {
            coarsen_levels: settings.coarsen_levels - 1,
            warm_start: None,
            keep: 1,
            ..settings.clone()
        };
        if let Ok((o, i)) = nlp(sys, &up, &st, xr, x_ref_t, method, &|_| {}) {
            for (k, c) in coarsen(o[i].pwc.as_ref().unwrap()).into_iter().enumerate() {
                list.push((format!("coarsened-{}", k + 1), Ok(c)));
            }
        }
    }
    run_starts(sys, problem, settings, x_ref_t, method, &list, progress)
}

/// More pieces than integration steps over the horizon cannot be resolved (and the NLP's cost
/// grows with the cube of sigma): such a count is refused, naming the fix.
fn check_resolution(problem: &PwcProblem, method: Method) -> Result<()> {
    let max_sigma = match method {
        Method::Rk4 { step_s } => ((problem.horizon_s / step_s).floor() as usize)
            .saturating_sub(1)
            .min(MAX_SWITCHINGS),
        Method::Dopri { .. } => MAX_SWITCHINGS,
    };
    if problem.sigma > max_sigma {
        return Err(Error::input(
            "problem.switchings",
            format!(
                "{} switchings are more than this problem resolves (at most {max_sigma}: one per integration step of solver.step_s, and never more than {MAX_SWITCHINGS}): use fewer switchings or a smaller solver.step_s",
                problem.sigma
            ),
        ));
    }
    Ok(())
}

/// The largest number of switchings pwc accepts.
pub const MAX_SWITCHINGS: usize = 1000;

/// Error unless `pwc` fits the problem as it is: its horizon, ordered times inside (0, T),
/// pieces of at least min_dwell, values in the box.
fn check_fits(problem: &PwcProblem, pwc: &Pwc) -> Result<()> {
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
    check_resolution(problem, method)?;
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
    let clock = Instant::now();
    let (method, xr) = prepare(sys, problem, settings)?;
    let x_aim = DVector::from_column_slice(problem.target.as_deref().unwrap_or(xr.final_state()));
    let mut phases = vec![("reference".to_string(), clock.elapsed().as_secs_f64())];
    let (outcomes, best) = nlp(sys, problem, settings, &xr, &x_aim, method, progress)?;
    phases.push(("nlp".into(), clock.elapsed().as_secs_f64() - phases[0].1));
    let (pwc, label, iterations) = (
        outcomes[best].pwc.clone().unwrap(),
        outcomes[best].label.clone(),
        outcomes[best].iterations,
    );
    finish(
        sys, problem, settings, method, xr, pwc, outcomes, label, iterations, clock, phases,
    )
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
        xr,
        pwc,
        vec![],
        "given control".into(),
        0,
        clock,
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
    xr: Trajectory,
    pwc: Pwc,
    starts: Vec<StartOutcome>,
    best_start: String,
    iterations: usize,
    clock: Instant,
    mut phases: Vec<(String, f64)>,
) -> Result<Solution> {
    let t0 = clock.elapsed().as_secs_f64();
    let up = pwc.to_signal(&problem.reference.names);
    let xp = simulate(sys, &problem.x0, &up, problem.horizon_s, method)?;
    // Eq. (16) sampled as densely as the Theorem-1 grid (at least guess_samples per piece).
    let per_piece = settings
        .guess_samples
        .max(settings.bound_grid / (pwc.sigma() + 1));
    let b = bounds(
        sys,
        &problem.norm,
        &xr,
        &problem.reference,
        &xp,
        &up,
        &pwc.switching_times,
        problem.horizon_s,
        settings.bound_grid,
        per_piece,
        &ScalingSettings::default(),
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
    phases.push(("bounds".into(), clock.elapsed().as_secs_f64() - t0));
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
        solve_seconds: clock.elapsed().as_secs_f64(),
        phase_seconds: phases,
        reference_trajectory: xr,
        trajectory: xp,
        pwc,
    })
}

/// A control with one more switching and the same trajectory: the longest piece split in two.
pub fn refine(pwc: &Pwc) -> Pwc {
    let k = pwc.knots();
    let i = (0..pwc.values.len())
        .max_by(|&a, &b| (k[a + 1] - k[a]).partial_cmp(&(k[b + 1] - k[b])).unwrap())
        .unwrap();
    let mut times = pwc.switching_times.clone();
    times.insert(i, 0.5 * (k[i] + k[i + 1]));
    let mut values = pwc.values.clone();
    values.insert(i, pwc.values[i].clone());
    Pwc {
        switching_times: times,
        values,
        horizon: pwc.horizon,
    }
}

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
