//! Building the model of a `[model]` table: its keys checked against its kind's, then the kind's
//! build; and the model's state and control names, for messages.

use super::keys::check_keys;
use crate::error::{Error, Result};
use crate::kinds::{BuildContext, ModelKind, Registry};
use crate::models::AnyModel;
use crate::system::System;
use std::path::Path;

/// Builds the model of a `[model]` table of one of the built-in kinds ([`Registry::builtin`]);
/// `dir` resolves relative paths (the float's `currents`), `start_time` (ISO 8601 UTC,
/// `problem.start_time`) is the float's t = 0. The keys are checked first (unknown keys are errors
/// with a hint).
pub fn build_model(
    kind: &str,
    table: &toml::Table,
    dir: &Path,
    start_time: Option<&str>,
) -> Result<AnyModel> {
    let kind = Registry::builtin().lookup(kind)?;
    let ctx = BuildContext {
        dir,
        start_time,
        horizon_s: None,
        positions: &[],
    };
    build_with(kind.as_ref(), table, &ctx)
}

/// Checks a `[model]` table's keys against the kind's and builds its model.
pub(super) fn build_with(
    kind: &dyn ModelKind,
    table: &toml::Table,
    ctx: &BuildContext,
) -> Result<AnyModel> {
    let mut known = vec!["kind".to_string()];
    known.extend(kind.keys());
    let known: Vec<&str> = known.iter().map(|k| k.as_str()).collect();
    check_keys(table, "model", &known).map_err(|e| annotate(e, kind.name()))?;
    kind.build(table, ctx)
}

pub(super) fn annotate(e: Error, kind: &str) -> Error {
    match e {
        Error::Input { field, message } => {
            Error::input(field, format!("{message} (for kind = \"{kind}\")"))
        }
        e => e,
    }
}

/// The model's state and control names, for messages.
pub(super) struct Names {
    pub(super) states: Vec<String>,
    pub(super) controls: Vec<String>,
}

impl Names {
    pub(super) fn of(model: &AnyModel) -> Self {
        Names {
            states: model.states().into_iter().map(|q| q.name).collect(),
            controls: model.controls().into_iter().map(|q| q.name).collect(),
        }
    }
    pub(super) fn per_state(&self) -> String {
        format!("one per state: {}", self.states.join(", "))
    }
    pub(super) fn per_control(&self) -> String {
        format!("one per control: {}", self.controls.join(", "))
    }
}
