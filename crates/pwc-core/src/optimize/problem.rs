//! The PWC problem data of Section III.B (what to approximate, over which horizon, with how many
//! switchings) and its checks against the model.

use crate::error::{Error, Result};
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::{check_box, System};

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

    /// Whether `sigma` + 1 pieces of at least the dwell fit in the horizon.
    pub(crate) fn check_dwell(&self, sigma: usize) -> Result<()> {
        if (sigma + 1) as f64 * self.min_dwell_s > self.horizon_s {
            return Err(Error::input(
                "problem.switchings",
                format!(
                    "{} pieces of at least {} s (control.min_dwell) do not fit in the horizon {} s: use at most {} switchings or a shorter min_dwell",
                    sigma + 1,
                    self.min_dwell_s,
                    self.horizon_s,
                    ((self.horizon_s / self.min_dwell_s).floor() as usize).saturating_sub(1)
                ),
            ));
        }
        Ok(())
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
        self.check_dwell(self.sigma)?;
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
