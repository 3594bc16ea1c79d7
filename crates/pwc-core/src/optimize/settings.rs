//! The solver's settings (kept apart from the problem data) and what a solve reports per start.

use crate::integrate::Method;
use crate::lsq::{LevenbergMarquardt, LsqSettings};
use crate::signal::Pwc;

/// A check of the screening ([`SolveSettings::screen_checks`]): after `iter` iterations a start
/// whose weighted final error exceeds `ratio` times the `keep`-th best of its list's starts
/// still screening stops there (a ratio below 1 counts as 1). `with_others`: the `keep`-th
/// best of those and of the solve's other starts that have ended screening, where a solve has
/// them when its list gets there (its own starts against its coarsened ones), and never less
/// than `ratio` times the best own start (which is always continued).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScreenCheck {
    pub iter: usize,
    pub ratio: f64,
    pub with_others: bool,
}

/// The Theorem-1 bound's uniform grid steps ([`SolveSettings::bound_grid`]); the memory
/// estimate counts its samples ([`crate::limits::Work::estimate`]).
pub const BOUND_GRID: usize = 400;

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
    /// Screening checks every start after some of its iterations ([`ScreenCheck`]; none where
    /// the list is empty or `screen_iter` or more, or the ratio is infinite or NaN): a start
    /// whose weighted final error then exceeds the check's ratio times the `keep`-th best of its
    /// list's starts still screening (and of the solve's coarsened starts, `with_others`, but
    /// never less than the ratio times the best own start) stops there, dropped (its outcome is
    /// where it stood). The others take exactly the steps of one
    /// uninterrupted screening ([`crate::lsq::LmRun`]). Models with state-dependent ceilings
    /// (the float) screen in one go. The default: 15 after 5 iterations within the list, and 5
    /// after 10 against the coarsened starts too. Measured on the ODIN solves of 2, 3, 5, 10 and
    /// 12 switchings and the sweep 1..12 (nested solves included), of the starts that ended
    /// screening among the 3 best: at iteration 5 the one furthest behind was 9.1x the 3rd best
    /// error of its list there (sigma = 3, the eq. 19 start that ended first); at 10, 1.5x the
    /// 3rd best of its list and the coarsened starts (sigma = 3, the same start), and 1.0x over
    /// the sweeps 1..8 of examples/pendulum, linear, double_integrator and drag.toml. Against
    /// the coarsened starts at 5 instead it would be unsafe: where a target is reached to
    /// rounding their costs end near 1e-30 while a start that also gets there is still
    /// 1e3x behind at 5. See docs/method.md. Checks run in the order of their iterations; of
    /// two at the same iteration only the first in this list runs, and checks at 0, at
    /// `screen_iter` or beyond, or with a ratio that is not finite are none.
    pub screen_checks: Vec<ScreenCheck>,
    /// How many starts go on after screening.
    pub keep: usize,
    /// The continued starts race in rounds of this many iterations (0: each in one go); after
    /// each round a start whose weighted final error exceeds `drop_ratio` times the best one's
    /// (among the continued starts, at the same iteration count) is dropped: it keeps where it
    /// stands and stops. The others take exactly the steps they would have taken uninterrupted
    /// ([`crate::lsq::LmRun`]), so a drop changes a result only where the dropped start would
    /// have overtaken the best by more than that factor. Models with state-dependent ceilings
    /// (the float) continue in one go.
    pub race_round: usize,
    /// See `race_round` (a ratio of weighted error norms; below 1 it counts as 1, infinite or
    /// NaN drops none).
    /// Measured on the ODIN sweep 1..12 and solves of 2 and 10 switchings: the start that ended
    /// best was never more than 1.06x the best error after any round of 10 (cost ratio 1.12).
    pub drop_ratio: f64,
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
    /// Theorem 1 also with full-matrix weightings on this many time segments
    /// ([`crate::bound::sdp`]; 0: not computed, the default).
    pub bound_full_matrix: usize,
    /// The tube bound (`bound_aposteriori`, [`crate::aposteriori`]) refined with at most this
    /// many pieces per step (0 or 1: its first pass only, the default; 32: the refinement of
    /// earlier versions, ~10x the cost, a ~10x smaller tube bound on ODIN).
    pub bound_tube_pieces: usize,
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
            screen_checks: vec![
                ScreenCheck {
                    iter: 5,
                    ratio: 15.0,
                    with_others: false,
                },
                ScreenCheck {
                    iter: 10,
                    ratio: 5.0,
                    with_others: true,
                },
            ],
            keep: 3,
            race_round: 10,
            drop_ratio: 1.25,
            coarsen_levels: 1,
            random_starts: 2,
            seed: 1,
            warm_start: None,
            guess_samples: 40,
            bound_grid: BOUND_GRID,
            bound_full_matrix: 0,
            bound_tube_pieces: 1,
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

impl StartOutcome {
    /// A start labelled `label` before anything ran (no control, infinite cost, NaN errors).
    pub fn new(label: &str) -> Self {
        StartOutcome {
            label: label.into(),
            initial_error_norm: f64::NAN,
            final_error_norm: f64::NAN,
            iterations: 0,
            seconds: 0.0,
            error: None,
            pwc: None,
            cost: f64::INFINITY,
            screened_cost: f64::INFINITY,
            continued: false,
            dropped: false,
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
    /// ... after screening (the racing's ranking).
    #[serde(skip)]
    pub screened_cost: f64,
    /// True if the start survived screening and was optimised to the end.
    pub continued: bool,
    /// True if it was dropped by the racing, at one of the screening's checks
    /// (`SolveSettings::screen_checks`) or while continued (`SolveSettings::race_round`):
    /// it stopped where it stood, behind the best.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub dropped: bool,
}
