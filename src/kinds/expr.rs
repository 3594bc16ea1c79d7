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
    /// expressions (a division by zero, `log`/`sqrt` of a negative number): reported as bad
    /// input naming `model.rhs`, with the time and the state.
    fn blame(&self, e: Error) -> Error {
        match e {
            Error::NonFinite { .. } => Error::input(
                "model.rhs",
                format!("{e}: an expression divides by zero or leaves its domain (log, sqrt of a negative number) there"),
            ),
            e => e,
        }
    }
}
