//! Model kinds: what a problem file's `model.kind` names.
//!
//! Each kind owns, in one file of this folder, everything the application knows about it: its
//! `[model]` keys and their build from TOML, an initial state from other `[problem]` keys (the
//! float's `start`), a computed reference of its own (the float's planner) or a default
//! time-optimal target (ODIN's), its report keys and its plots. The kinds are listed once, in
//! [`Registry::builtin`]; a problem file is parsed against a [`Registry`], so a program (or a
//! test) can register a kind of its own with [`Registry::register`].
//!
//! Adding a vehicle: its model (a [`crate::system::System`], in `pwc-core` or its own crate), one
//! line in the [`crate::models::AnyModel`] list, and its kind file here.

mod double_integrator;
mod expr;
mod float;
mod float_map;
mod linear;
mod odin;
mod pendulum;

pub use float::{float_map, float_report_keys, Float};
pub use float_map::{longest_held_depth_m, map_file, tolerance_ellipse};
pub use odin::{forces_plot, odin_report_keys};

use crate::error::{Error, Result};
use crate::models::AnyModel;
use crate::optimize::{PwcProblem, Solution};
use crate::output::OutputBatch;
use crate::problem::{Problem, Reference, ReferenceSpec};
use serde_json::{Map, Value};
use std::path::Path;
use std::sync::Arc;

/// What a kind's build gets besides its `[model]` table.
#[derive(Debug, Clone, Copy)]
pub struct BuildContext<'a> {
    /// The problem file's folder: relative paths (the float's `currents`) are resolved against it.
    pub dir: &'a Path,
    /// `problem.start_time` as written (ISO 8601 UTC), if given.
    pub start_time: Option<&'a str>,
    /// `problem.horizon` (s), if given and valid (the problem checks it later).
    pub horizon_s: Option<f64>,
    /// `problem.start` and `problem.goal` ([lon, lat], deg) where given: with the horizon, the
    /// region and time a model needs to read from its data files.
    pub positions: &'a [[f64; 2]],
}

/// A finished solve or evaluation, as the kind's report keys and plots see it.
#[derive(Debug, Clone, Copy)]
pub struct Run<'a> {
    pub problem: &'a Problem,
    pub reference: &'a Reference,
    pub pwc_problem: &'a PwcProblem,
    pub solution: &'a Solution,
}

/// One model kind (see the module doc). Only [`ModelKind::name`], [`ModelKind::keys`] and
/// [`ModelKind::build`] are required.
pub trait ModelKind: std::fmt::Debug + Send + Sync {
    /// The name a problem file gives as `model.kind`.
    fn name(&self) -> &'static str;
    /// The keys its `[model]` table may hold besides `kind` (unknown keys are errors with a
    /// did-you-mean hint drawn from this list).
    fn keys(&self) -> Vec<String>;
    /// Builds the model from its `[model]` table (the keys are checked before).
    fn build(&self, table: &toml::Table, ctx: &BuildContext) -> Result<AnyModel>;
    /// The initial state when `[problem]` has no `x0`, from `problem.start` (the float: lon, lat).
    /// None: this kind needs `x0`.
    fn initial_state(&self, _model: &AnyModel, _start: &[f64]) -> Option<Result<Vec<f64>>> {
        None
    }
    /// The target of `[reference] kind = "time-optimal"` when the file gives none.
    fn default_time_optimal_target(&self) -> Option<Vec<f64>> {
        None
    }
    /// A reference this kind computes itself (the float's `planner`); None: not one of its own.
    fn reference(
        &self,
        _problem: &Problem,
        _spec: &ReferenceSpec,
        _progress: &dyn Fn(&str),
    ) -> Option<Result<Reference>> {
        None
    }
    /// Report keys of its own (interface.md: the float's lon/lat and misses, ODIN's forces).
    fn report_keys(&self, _run: &Run) -> Result<Map<String, Value>> {
        Ok(Map::new())
    }
    /// Plots of its own into `dir`, written through the command's batch of output files (the
    /// float's map, ODIN's generalized forces).
    fn plots(&self, _files: &mut OutputBatch, _run: &Run, _dir: &Path) -> Result<()> {
        Ok(())
    }
    /// The tolerance `switchings = "auto"` must meet when this kind measures its results itself
    /// (the float: `problem.tolerance_m` on the miss to the goal, [`ModelKind::goal_miss_m`]);
    /// None: the final-error norm against `[objective] tolerance`. An error names what is missing.
    fn auto_tolerance_m(&self, _problem: &Problem) -> Option<Result<f64>> {
        None
    }
    /// The distance (m) from a solution's final state to the problem's goal, for kinds with a
    /// goal (the float); None otherwise.
    fn goal_miss_m(&self, _problem: &Problem, _solution: &Solution) -> Option<Result<f64>> {
        None
    }
    /// Rewrites a failed integration's error for this kind (expr: a non-finite state is the
    /// expressions' doing, reported as bad input naming `model.rhs`); `step_s` is the RK4 step
    /// that was used (s; NaN for an adaptive method), for the message.
    fn blame(&self, e: Error, _step_s: f64) -> Error {
        e
    }
}

/// The model kinds a problem file may name.
#[derive(Debug, Clone)]
pub struct Registry {
    kinds: Vec<Arc<dyn ModelKind>>,
}

impl Default for Registry {
    fn default() -> Self {
        Registry::builtin()
    }
}

impl Registry {
    /// The kinds pwc ships: odin, float, linear, expr, pendulum, double_integrator.
    pub fn builtin() -> Self {
        Registry {
            kinds: vec![
                Arc::new(odin::Odin),
                Arc::new(float::Float::default()),
                Arc::new(linear::Linear),
                Arc::new(expr::Expr),
                Arc::new(pendulum::Pendulum),
                Arc::new(double_integrator::DoubleIntegrator),
            ],
        }
    }

    /// Adds a kind (replacing a kind of the same name).
    pub fn register(mut self, kind: impl ModelKind + 'static) -> Self {
        self.kinds.retain(|k| k.name() != kind.name());
        self.kinds.push(Arc::new(kind));
        self
    }

    /// The kind of this name.
    pub fn get(&self, name: &str) -> Option<Arc<dyn ModelKind>> {
        self.kinds.iter().find(|k| k.name() == name).cloned()
    }

    /// The kind of this name, or an error for `model.kind` listing the kinds (with a hint).
    pub fn lookup(&self, name: &str) -> Result<Arc<dyn ModelKind>> {
        self.get(name).ok_or_else(|| {
            let names = self.names();
            let hint = crate::problem::did_you_mean(name, &names)
                .map(|k| format!("did you mean \"{k}\"? "))
                .unwrap_or_default();
            Error::input(
                "model.kind",
                format!(
                    "unknown model kind '{name}'; {hint}kinds: {}",
                    names.join(", ")
                ),
            )
        })
    }

    /// The names, in registration order.
    pub fn names(&self) -> Vec<&'static str> {
        self.kinds.iter().map(|k| k.name()).collect()
    }
}

/// A typed `[model]` table (serde), with the kind-independent error shape.
pub(crate) fn typed<T: serde::de::DeserializeOwned>(table: &toml::Table) -> Result<T> {
    toml::Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| {
            Error::input("model", crate::problem::plain_types(e.message()))
        })
}

/// A list of key names.
pub(crate) fn names(keys: &[&str]) -> Vec<String> {
    keys.iter().map(|k| k.to_string()).collect()
}
