//! The `[problem]` and `[solver]` values checked: the initial state, the horizon (a duration
//! with a unit), the solver settings; and the checks every section's vectors share (length,
//! finiteness).

use super::model::Names;
use super::read::{Horizon, RawSwitchings};
use super::SolverSection;
use crate::error::{Error, Result};
use crate::kinds::ModelKind;
use crate::models::AnyModel;

/// `problem.switchings`: a count (0 or more) or `"auto"` (then the count is None and the flag true).
pub(super) fn switchings(s: Option<RawSwitchings>) -> Result<(Option<usize>, bool)> {
    match s {
        None => Ok((None, false)),
        Some(RawSwitchings::Count(s)) if s < 0 => Err(Error::input(
            "problem.switchings",
            format!("must be 0 or more, got {s}"),
        )),
        Some(RawSwitchings::Count(s)) => Ok((Some(s as usize), false)),
        Some(RawSwitchings::Word(w)) if w == "auto" => Ok((None, true)),
        Some(RawSwitchings::Word(w)) => Err(Error::input(
            "problem.switchings",
            format!(
                "must be a count (0 or more) or \"auto\", got \"{}\"",
                pwc_core::error::excerpt(&w)
            ),
        )),
    }
}

pub(super) fn check_finite(v: &[f64], field: &str) -> Result<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(Error::input(
            format!("{field}[{i}]"),
            format!("must be a finite number, got {}", v[i]),
        ));
    }
    Ok(())
}

pub(crate) fn check_len(v: &[f64], n: usize, field: &str, what: &str) -> Result<()> {
    if v.len() != n {
        return Err(Error::input(
            field,
            format!("has {} entries, expected {n} ({what})", v.len()),
        ));
    }
    Ok(())
}

/// `problem.x0`, or the kind's initial state from `problem.start` (the float's lon, lat).
pub(super) fn initial_state(
    kind: &dyn ModelKind,
    model: &AnyModel,
    x0: Option<Vec<f64>>,
    start: Option<&[f64]>,
    names: &Names,
) -> Result<Vec<f64>> {
    let n = names.states.len();
    let x0 = match (x0, start.and_then(|s| kind.initial_state(model, s))) {
        (Some(x0), _) => x0,
        (None, Some(x0)) => x0?,
        (None, None) => {
            return Err(Error::input(
                "problem.x0",
                format!(
                    "missing: give the initial state, {n} entries ({})",
                    names.states.join(", ")
                ),
            ))
        }
    };
    check_len(&x0, n, "problem.x0", &names.per_state())?;
    check_finite(&x0, "problem.x0")?;
    Ok(x0)
}

/// `problem.horizon` in seconds (a number, or a string with a unit).
pub(super) fn horizon(h: Option<Horizon>) -> Result<f64> {
    let horizon_s = match h {
        None => {
            return Err(Error::input(
                "problem.horizon",
                "missing: give the horizon in s (or a string like \"72h\")",
            ))
        }
        Some(Horizon::Seconds(v)) => v,
        Some(Horizon::Text(s)) => crate::duration::parse_duration_s(&s, "problem.horizon")?,
    };
    if !(horizon_s.is_finite() && horizon_s > 0.0) {
        return Err(Error::input(
            "problem.horizon",
            format!("must be a positive, finite number of seconds, got {horizon_s}"),
        ));
    }
    Ok(horizon_s)
}

/// The most random starts a problem may ask for (`solver.starts`): 10 000 took 9 s on the
/// double integrator, and each is a start of every solve.
pub const MAX_RANDOM_STARTS: usize = 1000;

/// `[solver]`, checked.
pub(super) fn solver_section(solver: SolverSection) -> Result<SolverSection> {
    if let Some(h) = solver.step_s {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::input(
                "solver.step_s",
                format!("must be a positive number of seconds, got {h}"),
            ));
        }
    }
    match solver.starts {
        Some(0) => return Err(Error::input("solver.starts", "must be at least 1")),
        Some(n) if n > MAX_RANDOM_STARTS => {
            return Err(Error::input(
                "solver.starts",
                format!("{n} random starts: at most {MAX_RANDOM_STARTS} (each is screened, and kept in the report; a few dozen already sample the basins)"),
            ))
        }
        _ => {}
    }
    Ok(solver)
}
