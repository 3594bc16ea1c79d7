//! `kind = "double_integrator"`: x1' = x2, x2' = u, |u| <= 1 ([`crate::models::Linear::double_integrator`]); no keys.

use super::{BuildContext, ModelKind};
use crate::error::Result;
use crate::models::AnyModel;

#[derive(Debug)]
pub struct DoubleIntegrator;

impl ModelKind for DoubleIntegrator {
    fn name(&self) -> &'static str {
        "double_integrator"
    }
    fn keys(&self) -> Vec<String> {
        vec![]
    }
    fn build(&self, _table: &toml::Table, _ctx: &BuildContext) -> Result<AnyModel> {
        Ok(crate::models::Linear::double_integrator().into())
    }
}
