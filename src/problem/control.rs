//! `[control]`: the control box U and the minimum dwell time; and control signals (CSV files,
//! inline references) checked against the problem's model, horizon and box.

use super::model::Names;
use super::read::RawControl;
use super::{check_len, Problem};
use crate::error::{Error, Result};
use crate::models::AnyModel;
use crate::signal::Signal;
use crate::system::System;
use std::path::Path;

/// `[control]`: the box (default: the model's) and the minimum dwell (s).
pub(super) fn control_box(
    c: RawControl,
    model: &AnyModel,
    names: &Names,
    horizon_s: f64,
) -> Result<(Vec<f64>, Vec<f64>, f64)> {
    let m = names.controls.len();
    let (dl, du) = model.control_bounds();
    let lower = c.lower.unwrap_or(dl);
    let upper = c.upper.unwrap_or(du);
    check_len(&lower, m, "control.lower", &names.per_control())?;
    check_len(&upper, m, "control.upper", &names.per_control())?;
    crate::system::check_box(&lower, &upper, m)?;
    let min_dwell_s = c.min_dwell.unwrap_or(0.0);
    if !(min_dwell_s.is_finite() && min_dwell_s >= 0.0) {
        return Err(Error::input(
            "control.min_dwell",
            format!("must be 0 or a positive number of seconds, got {min_dwell_s}"),
        ));
    }
    if min_dwell_s >= horizon_s {
        return Err(Error::input(
            "control.min_dwell",
            format!("{min_dwell_s} s is not shorter than the horizon {horizon_s} s"),
        ));
    }
    Ok((lower, upper, min_dwell_s))
}

impl Problem {
    /// Control names of the model.
    pub fn control_names(&self) -> Vec<String> {
        self.model.controls().into_iter().map(|q| q.name).collect()
    }

    /// Reads a control CSV for this problem's model: as many columns as controls (renamed to the
    /// model's control names), covering [0, horizon] (cut there), inside the box. `field` names
    /// it in errors.
    pub fn read_control_csv(&self, path: &Path, field: &str) -> Result<Signal> {
        let s = Signal::read_csv(path)?;
        self.check_control_signal(s, field, &path.display().to_string())
    }

    /// Checks a control signal for this problem (see [`Problem::read_control_csv`]); `what` names
    /// its source in messages.
    pub fn check_control_signal(&self, mut s: Signal, field: &str, what: &str) -> Result<Signal> {
        let names = self.control_names();
        if s.dim() != names.len() {
            return Err(Error::input(
                field,
                format!(
                    "{}: has {} control column{} ({}), the model has {} ({})",
                    what,
                    s.dim(),
                    if s.dim() == 1 { "" } else { "s" },
                    pwc_core::error::excerpt(&s.names.join(", ")),
                    names.len(),
                    names.join(", ")
                ),
            ));
        }
        // With several controls the columns must carry the model's names in its order (a
        // thruster column in the wrong place would silently drive the wrong thruster); a single
        // column cannot be misplaced and may have any name.
        if let Some(j) = (0..names.len()).find(|&j| names.len() > 1 && s.names[j] != names[j]) {
            return Err(Error::input(
                field,
                format!(
                    "{}: column {} is '{}', the model's control there is '{}': use the header t,{}",
                    what,
                    j + 2,
                    pwc_core::error::excerpt(&s.names[j]),
                    names[j],
                    names.join(",")
                ),
            ));
        }
        s.names = names;
        s.check_covers(self.horizon_s, field)?;
        let s = if s.end() > self.horizon_s {
            s.truncate(self.horizon_s)
        } else {
            s
        };
        s.check_in_box(&self.lower, &self.upper, field)?;
        Ok(s)
    }
}
