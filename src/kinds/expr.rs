//! `kind = "expr"`: a user's model written as expressions ([`crate::models::expr::ExprModel`]):
//! `states`, `controls`, `rhs` (one expression per state), `params`, `units`, `lower`, `upper`.

use super::{names, typed, BuildContext, ModelKind};
use crate::error::{Error, Result};
use crate::models::expr::ExprModel;
use crate::models::AnyModel;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Debug)]
pub struct Expr;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[allow(dead_code)]
    kind: String,
    states: Vec<String>,
    #[serde(default)]
    controls: Vec<String>,
    rhs: Vec<String>,
    #[serde(default)]
    params: BTreeMap<String, f64>,
    #[serde(default)]
    units: BTreeMap<String, String>,
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
}

impl ModelKind for Expr {
    fn name(&self) -> &'static str {
        "expr"
    }
    fn keys(&self) -> Vec<String> {
        names(&[
            "states", "controls", "rhs", "params", "units", "lower", "upper",
        ])
    }
    fn build(&self, table: &toml::Table, _ctx: &BuildContext) -> Result<AnyModel> {
        let raw: Raw = typed(table)?;
        Ok(ExprModel::new(
            raw.states,
            raw.controls,
            raw.rhs,
            raw.params,
            raw.units,
            raw.lower,
            raw.upper,
        )?
        .into())
    }
    /// A state that became NaN or infinite under a user's expression model comes from the
    /// expressions: one that went to infinity grew without bound (a stiff or unstable model, or a
    /// step too large for it); a NaN comes from the expressions' arithmetic (a division by zero,
    /// `log`/`sqrt` of a negative number). Both are reported as bad input naming `model.rhs`.
    fn blame(&self, e: Error, step_s: f64) -> Error {
        match e {
            // A state whose value one step before was already huge grew without bound (a
            // stiff or unstable model, or a step too large for it); one that became infinite or
            // NaN from a moderate value met a division by zero or a domain error.
            Error::NonFinite {
                t_s,
                ref state,
                previous,
                ..
            } if previous.is_nan() || previous.abs() >= 1e100 => Error::input(
                "model.rhs",
                format!("the state '{state}' grew without bound at t = {t_s} s: the model is unstable there or too stiff for the integration step; try a smaller solver.step_s (now {step_s} s) or check the expressions"),
            ),
            Error::NonFinite { .. } => Error::input(
                "model.rhs",
                format!("{e}: an expression divides by zero or leaves its domain (log, sqrt of a negative number) there"),
            ),
            e => e,
        }
    }
}
