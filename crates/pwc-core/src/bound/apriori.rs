//! Eq. (16) as an a-priori estimate, before solving: for a number of switchings sigma, the
//! bound (16) at switching times chosen from the reference alone, for choosing sigma.
//!
//! Eq. (16) bounds the final error of the *midrange* PWC control of given switching times
//! ([`super::eq16`]); the NLP's optimum with sigma switchings is at least as good as the best
//! control with any such times, so the smallest (16) over the times tried estimates from above
//! what sigma switchings can achieve, without solving. Two placements are tried, both from the
//! reference alone: the eq. (19) optimal segmentation ([`crate::guess::segmentation_times`],
//! also a start of the NLP) and evenly spaced times; the smaller bound is kept. For the 2-norm
//! each is evaluated with its optimal diagonal scaling, like the report's `bound_eq16`. Like
//! (16) itself it is a sampled estimate (l and k_g sampled on the reference), not a proof.

use super::{Eq16, Eq16Samples, ScalingSettings};
use crate::error::{Error, Result};
use crate::guess::{even_times, segmentation_times};
use crate::integrate::Trajectory;
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::System;

/// Eq. (16) a priori for one number of switchings.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Eq16Apriori {
    /// The number of switchings sigma.
    pub switchings: usize,
    /// The switching times (s) the bound is for.
    pub switching_times_s: Vec<f64>,
    /// Where they come from: "segmentation" (eq. 19) or "even".
    pub times_kind: String,
    /// Eq. (16) at those times (Euclidean with the optimal scaling for the 2-norm, else in the
    /// problem's norm): a bound on the final error of their midrange control.
    pub bound: f64,
    /// Theorem 1 along the reference for that control, without the relaxations (13)-(14).
    pub bound_direct: f64,
}

/// Eq. (16) in `norm` for `times`, scaled for the 2-norm.
#[allow(clippy::too_many_arguments)]
fn eq16_at<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    times: &[f64],
    horizon: f64,
    n_samples: usize,
    scaling: &ScalingSettings,
) -> Result<Eq16> {
    let samples = Eq16Samples::new(sys, xr, ur, times, horizon, n_samples)?;
    Ok(if *norm == Norm::Two {
        let units: Vec<String> = sys.states().into_iter().map(|q| q.unit).collect();
        samples.optimal(&units, scaling).eq16
    } else {
        samples.evaluate(norm)
    })
}

/// Eq. (16) a priori for `sigma` switchings along the reference trajectory `xr` under `ur`
/// (module doc): the smaller of the bounds at the eq. (19) segmentation times (pieces at least
/// `min_dwell` s long) and at evenly spaced times (if they keep the dwell); `n_samples` eq. (16)
/// samples per piece. None where neither placement keeps the dwell (the reference's candidate
/// times hold no segmentation with pieces that long, and sigma + 1 even pieces are shorter).
#[allow(clippy::too_many_arguments)]
pub fn eq16_apriori<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    xr: &Trajectory,
    ur: &Signal,
    sigma: usize,
    horizon: f64,
    min_dwell: f64,
    n_samples: usize,
    scaling: &ScalingSettings,
) -> Result<Option<Eq16Apriori>> {
    let even = even_times(sigma, horizon);
    let segmentation = match segmentation_times(sys, norm, xr, ur, sigma, horizon, min_dwell) {
        // Where the segmentation falls back to even times they are labelled so.
        Ok(times) if times == even => None,
        Ok(times) => Some(("segmentation", times)),
        // No segmentation keeps the dwell: no such placement.
        Err(Error::Input { field, .. }) if field == "control.min_dwell" => None,
        Err(e) => return Err(e),
    };
    let even_fits = (sigma + 1) as f64 * min_dwell <= horizon * (1.0 + 1e-12);
    let even = even_fits.then_some(("even", even));
    let mut best: Option<Eq16Apriori> = None;
    for (kind, times) in segmentation.into_iter().chain(even) {
        let e = eq16_at(sys, norm, xr, ur, &times, horizon, n_samples, scaling)?;
        if best.as_ref().is_none_or(|b| e.bound < b.bound) {
            best = Some(Eq16Apriori {
                switchings: sigma,
                switching_times_s: times,
                times_kind: kind.into(),
                bound: e.bound,
                bound_direct: e.bound_direct,
            });
        }
    }
    Ok(best)
}
