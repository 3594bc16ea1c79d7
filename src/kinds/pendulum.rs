//! `kind = "pendulum"`: the damped, torque-driven pendulum ([`crate::models::Pendulum`]):
//! `g_over_l` (1/s^2), `damping` (1/s), `umax` (rad/s^2), each defaulting to the built-in value.

use super::{names, typed, BuildContext, ModelKind};
use crate::error::{Error, Result};
use crate::models::AnyModel;
use serde::Deserialize;

#[derive(Debug)]
pub struct Pendulum;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[allow(dead_code)]
    kind: String,
    g_over_l: Option<f64>,
    damping: Option<f64>,
    umax: Option<f64>,
}

impl ModelKind for Pendulum {
    fn name(&self) -> &'static str {
        "pendulum"
    }
    fn keys(&self) -> Vec<String> {
        names(&["g_over_l", "damping", "umax"])
    }
    fn build(&self, table: &toml::Table, _ctx: &BuildContext) -> Result<AnyModel> {
        let raw: Raw = typed(table)?;
        let d = crate::models::Pendulum::default();
        let p = crate::models::Pendulum {
            g_over_l: raw.g_over_l.unwrap_or(d.g_over_l),
            damping: raw.damping.unwrap_or(d.damping),
            umax: raw.umax.unwrap_or(d.umax),
        };
        for (k, v) in [
            ("g_over_l", p.g_over_l),
            ("damping", p.damping),
            ("umax", p.umax),
        ] {
            if !v.is_finite() {
                return Err(Error::input(
                    format!("model.{k}"),
                    format!("must be a finite number, got {v}"),
                ));
            }
        }
        if p.umax <= 0.0 {
            return Err(Error::input(
                "model.umax",
                format!("must be positive, got {}", p.umax),
            ));
        }
        Ok(p.into())
    }
}
