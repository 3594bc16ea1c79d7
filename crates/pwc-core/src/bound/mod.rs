//! The error bounds of the paper: Theorem 1 (eq. 3) along a pair of trajectories, and the
//! a-priori bound (16) for given switching times, each in the problem's norm and, for the
//! 2-norm, in the best diagonally scaled 2-norm (the paper's "future work: the most suitable norm").
//! [`bounds`] also computes the a-posteriori bound of [`crate::aposteriori`] (rigorous, and within
//! ~70x of the error on ODIN where these two are 1e4-1e5x above it), and [`BoundFigures`] is
//! what a solve reports of all of them: `bound_best` is the smallest bound on the returned
//! control's error and `bound_rigorous` says whether it is proven.
//!
//! [`validated`] encloses the final error of the model as integrated against the rounding of the
//! two trajectories (~1.0x the error; the tightest rigorous bound, usually `bound_best`).
//!
//! One file per concept: [`mod@theorem1`] (eq. 3 along the two trajectories), [`validated`] (the
//! validated enclosure of the final error), [`mod@eq16`] (the a-priori
//! bound for given switching times), [`apriori`] (eq. 16 for a number of switchings from the
//! reference alone, before solving: the sweep's a-priori curve), [`scaling`] (the diagonal weighting searched for the 2-norm
//! bounds), `rayleigh` (the lower bounds of mu that let the searches reject trials cheaply), [`sdp`] (full-matrix weightings per time segment, opt-in), [`metric`] (mu, delta and k_g in one norm), and here what a solve computes and
//! reports of them all ([`bounds`], [`BoundFigures`]).

pub mod apriori;
pub mod eq16;
pub mod metric;
mod rayleigh;
pub mod scaling;
pub mod sdp;
pub mod theorem1;
pub mod validated;

pub use apriori::{eq16_apriori, Eq16Apriori};
pub use eq16::{eq16, Eq16, Eq16Piece, Eq16Samples, ScaledEq16};
pub use scaling::ScalingSettings;
pub use sdp::{full_matrix_weighting, theorem1_full_matrix, FullMatrixTheorem1};
pub use theorem1::{theorem1, ScaledTheorem1, Theorem1, Theorem1Samples};
pub use validated::{
    trajectory_rounding, validated, validated_with, TrajectoryRounding, Validated,
};

use crate::aposteriori::{aposteriori_with, Aposteriori, SECOND, TAIL};
use crate::error::Result;
use crate::integrate::{Method, Trajectory};
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::System;

/// (e^{l d} - 1) / l, continuous at l = 0 (= d).
pub fn e_bar(d: f64, l: f64) -> f64 {
    if (l * d).abs() < 1e-8 {
        d * (1.0 + 0.5 * l * d)
    } else {
        (l * d).exp_m1() / l
    }
}

/// Both bounds of a solve.
#[derive(Debug, Clone)]
pub struct Bounds {
    /// Theorem 1: in the problem's norm, or (2-norm) Euclidean with the optimal scaling.
    pub theorem1: Theorem1,
    /// Theorem 1 at the horizon in the problem's norm, unscaled.
    pub theorem1_unscaled: f64,
    /// Eq. (16): in the problem's norm, or (2-norm) Euclidean with the optimal scaling.
    pub eq16: Eq16,
    /// Eq. (16) in the problem's norm, unscaled.
    pub eq16_unscaled: Eq16,
    /// The a-posteriori bound of [`crate::aposteriori`] in the problem's norm.
    pub aposteriori: Aposteriori,
    /// The validated bound of [`validated`] in the problem's norm (None: not fixed-step RK4,
    /// or no method given).
    pub validated: Option<Validated>,
    /// Theorem 1 with full-matrix weightings ([`sdp`]), when asked for (2-norm only).
    pub theorem1_full_matrix: Option<FullMatrixTheorem1>,
    /// Wall-clock time of all three (s).
    pub seconds: f64,
}

/// What [`bounds`] computes beyond the problem: the scaling searches, how far the tube bound is
/// refined, and the integration method of the trajectories (for the validated bound).
#[derive(Debug, Clone, Default)]
pub struct BoundSettings {
    /// The diagonal (and optional full-matrix) weighting searches of the 2-norm bounds.
    pub scaling: ScalingSettings,
    /// The tube bound ([`crate::aposteriori`]) with at most this many pieces per refined step;
    /// 0 or 1: its first pass only (the default: the validated bound is the tight one, and the
    /// refinement costs ~10 first passes).
    pub tube_pieces: usize,
    /// The method both trajectories were integrated by; the validated bound is computed for
    /// fixed-step RK4 only (None: not computed).
    pub method: Option<Method>,
}

/// Both bounds for a solve: unscaled in `norm`, and for the 2-norm also with the optimal
/// diagonal scaling (the ones to report), the tube bound and the validated bound.
/// `n_uniform`: Theorem-1 grid steps; `n_samples`: eq. (16) samples per piece.
/// `reference_rounding`: the reference's enclosed rounding for the validated bound, if computed
/// already ([`trajectory_rounding`]; None: here).
#[allow(clippy::too_many_arguments)]
pub fn bounds<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    (xr, ur, reference_rounding): (&Trajectory, &Signal, Option<&Result<TrajectoryRounding>>),
    xp: &Trajectory,
    up: &Signal,
    switching_times: &[f64],
    horizon: f64,
    n_uniform: usize,
    n_samples: usize,
    settings: &BoundSettings,
) -> Result<Bounds> {
    let clock = std::time::Instant::now();
    let scaling = &settings.scaling;
    let units: Vec<String> = sys.states().into_iter().map(|q| q.unit).collect();
    let sampled = || -> Result<_> {
        let (th, e16) = rayon::join(
            || Theorem1Samples::new(sys, xr, ur, xp, up, horizon, n_uniform),
            || Eq16Samples::new(sys, xr, ur, switching_times, horizon, n_samples),
        );
        let (th, e16) = (th?, e16?);
        Ok(if *norm == Norm::Two {
            let (a, b) = rayon::join(
                || th.optimal(&units, scaling),
                || e16.optimal(&units, scaling),
            );
            let full = (scaling.full_matrix_segments > 0).then(|| {
                let w = a.theorem1.weights.clone().unwrap_or(vec![1.0; units.len()]);
                sdp::theorem1_full_matrix(
                    &th,
                    &w,
                    scaling.full_matrix_segments,
                    scaling.full_matrix_iterations,
                )
            });
            (a.theorem1, a.unscaled_bound, b.eq16, b.unscaled, full)
        } else {
            let t = th.evaluate(norm);
            let u = t.final_bound();
            let e = e16.evaluate(norm);
            (t, u, e.clone(), e, None)
        })
    };
    let tube = || aposteriori_with(sys, norm, xr, ur, xp, settings.tube_pieces, SECOND, TAIL);
    let valid = || {
        let m = settings.method?;
        validated_with(sys, norm, m, (xr, ur, reference_rounding), (xp, up))
    };
    let (s, (a, v)) = rayon::join(sampled, || rayon::join(tube, valid));
    let (theorem1, theorem1_unscaled, eq16, eq16_unscaled, theorem1_full_matrix) = s?;
    Ok(Bounds {
        theorem1,
        theorem1_unscaled,
        eq16,
        eq16_unscaled,
        aposteriori: a?,
        validated: v,
        theorem1_full_matrix,
        seconds: clock.elapsed().as_secs_f64(),
    })
}

/// The bound figures of a solve as the report prints them: one type for
/// `optimize::Solution` and the report (flattened into its JSON, so the keys are these names).
#[derive(Debug, Clone, serde::Serialize)]
pub struct BoundFigures {
    /// The norm of the bounds ("1", "2", "inf", "weighted 2").
    pub bound_norm: String,
    /// The final error (PWC minus reference) in the bound norm.
    pub final_error_in_bound_norm: f64,
    /// Eq. (3) at t = horizon for the returned control, a bound on the error in the bound norm;
    /// for "2" the Euclidean bound with the optimal diagonal scaling `bound_theorem1_weights`
    /// (never above `bound_theorem1_unscaled`). Sampled: an estimate, not a proof.
    pub bound_theorem1: f64,
    /// Eq. (16) for the returned switching times (the error of the midrange PWC control with
    /// those times, not of the returned values), scaled like `bound_theorem1` with
    /// `bound_eq16_weights`.
    pub bound_eq16: f64,
    /// Both bounds in the bound norm without any scaling (for "2": the plain 2-norm).
    pub bound_theorem1_unscaled: f64,
    pub bound_eq16_unscaled: f64,
    /// Eq. (16) without the relaxations (13)-(14): Theorem 1 along the reference for the same
    /// midrange control, time-varying l and delta (never above bound_eq16).
    pub bound_eq16_direct: f64,
    /// The diagonal state weights D (min 1) of the scaled bounds: ||e||_2 <= ||D e||_2 <= bound;
    /// null when the bound norm is not "2" (no scaling searched).
    pub bound_theorem1_weights: Option<Vec<f64>>,
    pub bound_eq16_weights: Option<Vec<f64>>,
    /// The a-posteriori bound ([`crate::aposteriori`]) in the bound norm, its first-order term
    /// ||z(T)|| and whether it provably holds for the trajectories as integrated.
    pub bound_aposteriori: f64,
    pub bound_aposteriori_first_order: f64,
    pub bound_aposteriori_rigorous: bool,
    /// Theorem 1 on the Euclidean error with a full weighting matrix P per time segment
    /// ([`sdp`]), never above `bound_theorem1`; null unless asked for (the solver setting
    /// `bound_full_matrix`) and for norms other than "2". Sampled, like `bound_theorem1`.
    pub bound_theorem1_sdp: Option<f64>,
    /// Its number of segments (1: one constant P).
    pub bound_theorem1_sdp_segments: Option<usize>,
    /// The validated bound ([`validated`]) in the bound norm: the final error of the model as
    /// integrated and the reported one, enclosed against the rounding of both trajectories
    /// (~1.0x the error); null where the trajectories are not fixed-step RK4.
    pub bound_validated: Option<f64>,
    /// Whether it provably holds (false where the model is not exact in interval arithmetic).
    pub bound_validated_rigorous: bool,
    /// bound_validated / actual error (null with it).
    pub bound_validated_ratio: Option<f64>,
    /// The smallest rigorous bound on the returned control's error (validated, a-posteriori),
    /// or where none is rigorous the smallest of all (also Theorem 1 scaled and unscaled, and
    /// with full matrices; eq. 16 is about the midrange control, so it is not a candidate).
    pub bound_best: f64,
    /// Which: "validated", "aposteriori", "theorem1", "theorem1_unscaled" or "theorem1_sdp".
    pub bound_best_kind: String,
    /// True only if `bound_best` provably holds for the model as integrated.
    pub bound_rigorous: bool,
    /// Time to compute all bounds with the scaling searches (s).
    pub bound_seconds: f64,
    /// bound / actual error (both in the bound norm): how tight each bound is.
    pub bound_theorem1_ratio: f64,
    pub bound_eq16_ratio: f64,
    pub bound_aposteriori_ratio: f64,
    pub bound_best_ratio: f64,
}

impl BoundFigures {
    /// The figures of `b` for the final error `final_error` (PWC minus reference) in `norm`.
    pub fn new(b: &Bounds, norm: &Norm, final_error: &[f64]) -> BoundFigures {
        let actual = norm.vector(final_error);
        let ratio = |v: f64| {
            if actual > 0.0 {
                v / actual
            } else {
                f64::INFINITY
            }
        };
        let a = &b.aposteriori;
        let v = b.validated.as_ref();
        let full = b.theorem1_full_matrix.as_ref();
        let candidates = [
            (
                "validated",
                v.map_or(f64::NAN, |v| v.bound),
                v.is_some_and(|v| v.rigorous),
            ),
            ("aposteriori", a.bound, a.rigorous),
            ("theorem1", b.theorem1.final_bound(), false),
            ("theorem1_unscaled", b.theorem1_unscaled, false),
            ("theorem1_sdp", full.map_or(f64::NAN, |f| f.bound), false),
        ];
        // The smallest rigorous one, else the smallest; on a tie the first.
        let any_rigorous = candidates.iter().any(|c| c.2);
        let best = candidates
            .iter()
            .filter(|c| !c.1.is_nan() && (c.2 || !any_rigorous))
            .fold(None, |m: Option<&(&str, f64, bool)>, c| match m {
                Some(m) if m.1 <= c.1 => Some(m),
                _ => Some(c),
            })
            .copied()
            .unwrap_or(("aposteriori", f64::INFINITY, false));
        BoundFigures {
            bound_norm: norm.label(),
            final_error_in_bound_norm: actual,
            bound_theorem1: b.theorem1.final_bound(),
            bound_eq16: b.eq16.bound,
            bound_theorem1_unscaled: b.theorem1_unscaled,
            bound_eq16_unscaled: b.eq16_unscaled.bound,
            bound_eq16_direct: b.eq16.bound_direct,
            bound_theorem1_weights: b.theorem1.weights.clone(),
            bound_eq16_weights: b.eq16.weights.clone(),
            bound_aposteriori: a.bound,
            bound_aposteriori_first_order: a.first_order,
            bound_aposteriori_rigorous: a.rigorous,
            bound_theorem1_sdp: full.map(|f| f.bound),
            bound_theorem1_sdp_segments: full.map(|f| f.segments),
            bound_validated: v.map(|v| v.bound),
            bound_validated_rigorous: v.is_some_and(|v| v.rigorous),
            bound_validated_ratio: v.map(|v| ratio(v.bound)),
            bound_best: best.1,
            bound_best_kind: best.0.into(),
            bound_rigorous: best.2,
            bound_seconds: b.seconds,
            bound_theorem1_ratio: ratio(b.theorem1.final_bound()),
            bound_eq16_ratio: ratio(b.eq16.bound),
            bound_aposteriori_ratio: ratio(a.bound),
            bound_best_ratio: ratio(best.1),
        }
    }
}
