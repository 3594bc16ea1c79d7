//! Problem files (TOML), as `docs/problem-file.md` defines them.
//!
//! ```toml
//! [model]
//! kind = "expr"                       # odin | float | linear | expr | pendulum | double_integrator
//! states = ["x", "v"]
//! controls = ["u"]
//! rhs = ["v", "u"]
//! [problem]
//! x0 = [0.0, 0.0]                     # state units of the model
//! horizon = 4.0                       # s, or a string "72h", "30min", "90s", "2d"
//! switchings = 2                      # interior switching instants (pieces = switchings + 1)
//! [control]
//! lower = [-1.0]                      # default: the model's box
//! upper = [1.0]
//! min_dwell = 0.0                     # s
//! [reference]
//! csv = "ref.csv"                     # relative to this file's folder
//! [objective]
//! weights = [1.0, 1.0]                # default all ones
//! norm = "2"                          # "1" | "2" | "inf"
//! [solver]                            # optional
//! step_s = 0.01                       # RK4 step (s)
//! starts = 2                          # random starts added to the fixed ones (default 2)
//! max_iter = 300                      # Levenberg-Marquardt iterations per start (default)
//! seed = 1
//! bound_full_matrix = 4                # Theorem 1 also with a full weighting P on 4 segments
//! bound_tube_pieces = 32               # the tube bound refined (default 1: its first pass)
//! step_qp = "updated"                  # the NLP steps' QP by factor updates (default "refactored")
//! ```
//!
//! [`Problem::load`] reads, checks and resolves a file: unknown keys are errors with a
//! "did you mean" hint, vector lengths are checked against the model (the message names the key
//! and the expected length), relative paths are resolved against the problem file's folder and
//! missing values take the model's defaults. Every error is an [`Error::Input`] naming the field.
//!
//! Models of kind `odin` and `float` keep their `[model]` table as written
//! ([`Problem::model_table`]) and are built by [`build_model`], the hook their owners complete.
//!
//! The steps live one to a file: `read` (TOML to raw sections), `keys` (the known keys and their
//! hints), `model` (the model's build), `fields` (the `[problem]` and `[solver]` values),
//! `control`, `reference` and `objective` (those sections).

mod control;
mod fields;
mod keys;
mod model;
mod objective;
mod read;
mod reference;

pub(crate) use fields::check_len;
pub(crate) use keys::check_keys;
pub use keys::{did_you_mean, PROBLEM_KEYS};
pub use model::build_model;
pub use objective::{NormKind, TargetSpec};
pub(crate) use read::plain_types;
pub use read::SolverSection;
pub use reference::{build_reference, time_optimal_keys, Reference, ReferenceSpec};

use crate::error::{Error, Result};
use crate::kinds::{BuildContext, ModelKind, Registry};
use crate::models::AnyModel;
use control::control_box;
use fields::{check_finite, horizon, initial_state, solver_section};
use keys::{check_sections, kind_name};
use model::{build_with, Names};
use objective::aims;
use read::{toml_error, RawFile};
use reference::reference_spec;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// A checked, resolved problem file.
#[derive(Debug, Clone)]
pub struct Problem {
    /// The file it was read from (or `"<text>"`).
    pub file: PathBuf,
    /// The folder relative paths are resolved against.
    pub dir: PathBuf,
    /// `model.kind`.
    pub model_kind: String,
    /// The kind itself (its keys, build, references, report keys, plots).
    pub kind: Arc<dyn ModelKind>,
    /// The `[model]` table as written (odin/float parameters are read from it by their hooks).
    pub model_table: toml::Table,
    /// The model.
    pub model: AnyModel,
    /// Initial state (state units of the model); for the float, `start` if `x0` is absent.
    pub x0: Vec<f64>,
    /// Horizon T (s).
    pub horizon_s: f64,
    /// Number of switchings sigma, if the file gives it (`--switchings` overrides).
    pub switchings: Option<usize>,
    /// `switchings = "auto"`: the fewest switchings that meet the tolerance
    /// ([`crate::run::solve_problem`]); `switchings` is then None.
    pub switchings_auto: bool,
    /// Float only: start (lon, lat) in degrees.
    pub start: Option<Vec<f64>>,
    /// Float only: start time (ISO 8601, UTC).
    pub start_time: Option<String>,
    /// Float only: goal (lon, lat) in degrees.
    pub goal: Option<Vec<f64>>,
    /// Float only: tolerance radius around the goal (m).
    pub tolerance_m: Option<f64>,
    /// Control box U (control units).
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Minimum length of each piece (s).
    pub min_dwell_s: f64,
    /// The reference control.
    pub reference: Option<ReferenceSpec>,
    /// Final-state error weights (one per state).
    pub weights: Vec<f64>,
    /// Norm of the bounds.
    pub norm: NormKind,
    /// Solver settings.
    pub solver: SolverSection,
    /// What the NLP aims at (`objective.target`).
    pub target: TargetSpec,
    /// `objective.tolerance`: the final-error norm (state units) `switchings = "auto"` must meet
    /// (models other than the float, whose tolerance is `problem.tolerance_m`).
    pub tolerance: Option<f64>,
    /// The ensemble objective (`objective.ensemble`, `objective.cvar_level`).
    pub ensemble_objective: crate::ensemble::Objective,
    /// The `[ensemble]` section, if any.
    pub ensemble: Option<crate::ensemble::EnsembleSpec>,
}

impl Problem {
    /// The files this problem reads that a command's outputs must not replace: the problem file
    /// and a CSV reference (resolved).
    pub fn input_files(&self) -> Vec<PathBuf> {
        let mut files = vec![self.file.clone()];
        if let Some(ReferenceSpec::Csv(c)) = &self.reference {
            files.push(c.clone());
        }
        files
    }

    /// Reads and checks a problem file.
    pub fn load(path: &Path) -> Result<Problem> {
        let text = crate::limits::read_text_capped(
            path,
            crate::limits::MAX_PROBLEM_FILE_BYTES,
            "problem file",
        )?;
        let dir = crate::output::folder_of(path);
        Problem::from_str(&text, &path.display().to_string(), &dir)
    }

    /// Parses and checks problem-file text of the built-in kinds; `file` names it in errors, `dir`
    /// resolves relative paths.
    pub fn from_str(text: &str, file: &str, dir: &Path) -> Result<Problem> {
        Problem::from_str_with(text, file, dir, &Registry::builtin())
    }

    /// Parses and checks problem-file text whose `model.kind` is one of `registry`'s.
    pub fn from_str_with(
        text: &str,
        file: &str,
        dir: &Path,
        registry: &Registry,
    ) -> Result<Problem> {
        let table: toml::Table = toml::from_str(text).map_err(|e| toml_error(file, text, &e))?;
        let mut model_table = check_sections(&table)?;
        // `[ensemble] ensemble_dimension` names the dimension in the [model]'s own file too.
        if let Some(d) = table
            .get("ensemble")
            .and_then(|e| e.get("ensemble_dimension"))
        {
            if model_table.contains_key("currents")
                && !model_table.contains_key("ensemble_dimension")
            {
                model_table.insert("ensemble_dimension".into(), d.clone());
            }
        }
        let raw: RawFile = toml::from_str(text).map_err(|e| toml_error(file, text, &e))?;

        let kind = registry.lookup(&kind_name(&model_table, registry)?)?;
        let start_time = match table.get("problem").and_then(|p| p.get("start_time")) {
            Some(toml::Value::String(s)) => Some(s.as_str()),
            _ => None,
        };
        // Where and when the scenario goes, so that a model reads only that part of its data.
        let positions: Vec<[f64; 2]> = [&raw.problem.start, &raw.problem.goal]
            .into_iter()
            .flatten()
            .filter(|p| p.len() == 2)
            .map(|p| [p[0], p[1]])
            .collect();
        let ctx = BuildContext {
            dir,
            start_time,
            horizon_s: horizon(raw.problem.horizon.clone()).ok(),
            positions: &positions,
        };
        let model = build_with(kind.as_ref(), &model_table, &ctx)?;
        let names = Names::of(&model);

        let p = raw.problem;
        let x0 = initial_state(kind.as_ref(), &model, p.x0, p.start.as_deref(), &names)?;
        let horizon_s = horizon(p.horizon)?;
        let (switchings, switchings_auto) = fields::switchings(p.switchings)?;
        for (field, v) in [("problem.start", &p.start), ("problem.goal", &p.goal)] {
            if let Some(v) = v {
                check_len(v, 2, field, "lon, lat in degrees")?;
                check_finite(v, field)?;
            }
        }
        if let Some(tol) = p.tolerance_m {
            if !(tol.is_finite() && tol > 0.0) {
                return Err(Error::input(
                    "problem.tolerance_m",
                    format!("must be a positive number of metres, got {tol}"),
                ));
            }
        }
        let (lower, upper, min_dwell_s) =
            control_box(raw.control.unwrap_or_default(), &model, &names, horizon_s)?;
        let reference = match raw.reference {
            None => None,
            Some(r) => Some(reference_spec(r, dir, &names)?),
        };
        let o = raw.objective.unwrap_or_default();
        let (target, ensemble_objective, ensemble) =
            aims(&o, kind.name(), p.goal.is_some(), &names, &table)?;
        let tolerance = objective::objective_tolerance(o.tolerance, kind.name())?;
        let (weights, norm) = objective::objective(o, &names)?;
        let solver = solver_section(raw.solver.unwrap_or_default())?;

        Ok(Problem {
            file: PathBuf::from(file),
            dir: dir.to_path_buf(),
            model_kind: kind.name().to_string(),
            kind,
            model_table,
            model,
            x0,
            horizon_s,
            switchings,
            switchings_auto,
            start: p.start,
            start_time: p.start_time,
            goal: p.goal,
            tolerance_m: p.tolerance_m,
            lower,
            upper,
            min_dwell_s,
            reference,
            weights,
            norm,
            solver,
            target,
            tolerance,
            ensemble_objective,
            ensemble,
        })
    }

    /// The number of switchings: `override_` (from `--switchings`) or the file's; checked against
    /// the minimum dwell time.
    pub fn sigma(&self, override_: Option<usize>) -> Result<usize> {
        let s = match override_.or(self.switchings) {
            Some(s) => s,
            None if self.switchings_auto => {
                return Err(Error::input(
                    "problem.switchings",
                    "\"auto\" is solved by `pwc solve` (and `pwc batch`); here give a count: --switchings N",
                ))
            }
            None => {
                return Err(Error::input(
                    "problem.switchings",
                    "missing: give switchings = N (or \"auto\") in [problem] or --switchings N",
                ))
            }
        };
        if self.min_dwell_s * (s as f64 + 1.0) > self.horizon_s {
            return Err(Error::input(
                "control.min_dwell",
                format!("{} pieces of at least {} s do not fit in the horizon {} s: fewer switchings or a shorter min_dwell", s + 1, self.min_dwell_s, self.horizon_s),
            ));
        }
        Ok(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::System;

    const GOOD: &str = r#"
[model]
kind = "expr"
states = ["x", "v"]
controls = ["u"]
rhs = ["v", "u"]
[problem]
x0 = [0.0, 0.0]
horizon = "2min"
switchings = 2
[reference]
csv = "ref.csv"
"#;

    #[test]
    fn good_file() {
        let p = Problem::from_str(GOOD, "p.toml", Path::new("/tmp/x")).unwrap();
        assert_eq!(p.horizon_s, 120.0);
        assert_eq!(p.lower, vec![-1.0]);
        assert_eq!(p.weights, vec![1.0, 1.0]);
        assert_eq!(
            p.reference,
            Some(ReferenceSpec::Csv(PathBuf::from("/tmp/x/ref.csv")))
        );
        assert!(p.model.is_control_affine());
    }

    #[test]
    fn hints() {
        assert_eq!(did_you_mean("switchngs", PROBLEM_KEYS), Some("switchings"));
        assert_eq!(did_you_mean("horizn", PROBLEM_KEYS), Some("horizon"));
        assert_eq!(did_you_mean("zzzzzz", PROBLEM_KEYS), None);
        let e = Problem::from_str(
            &GOOD.replace("switchings = 2", "switchngs = 2"),
            "p.toml",
            Path::new("."),
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("problem.switchngs") && e.contains("did you mean `switchings`?"),
            "{e}"
        );
    }

    #[test]
    fn inline_reference_equals_the_csv() {
        let dir = std::env::temp_dir().join(format!("pwc-inline-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("ref.csv"), "t,u\n0,1\n0.5,-1\n2,-1\n").unwrap();
        let csv = Problem::from_str(&GOOD.replace("2min", "2"), "p.toml", &dir).unwrap();
        let rows = GOOD
            .replace("2min", "2")
            .replace("csv = \"ref.csv\"", "t = [0, 0.5, 2]\nu = [1, -1]");
        let inline = Problem::from_str(&rows, "p.toml", &dir).unwrap();
        let a = csv.reference(&|_| {}).unwrap().signal;
        let b = inline.reference(&|_| {}).unwrap().signal;
        assert_eq!(a, b);
        // One row per knot (the CSV's shape) is accepted too; wrong counts and values are named.
        let per_knot = rows.replace("u = [1, -1]", "u = [[1], [-1], [-1]]");
        let c = Problem::from_str(&per_knot, "p.toml", &dir).unwrap();
        assert_eq!(c.reference(&|_| {}).unwrap().signal, a);
        for (bad, field) in [
            ("u = [1]", "reference.u"),
            ("u = [1, -3]", "reference.u"),
            ("t = [0, 0.5]\nu = [1]", "reference"),
        ] {
            let text = rows
                .replace("u = [1, -1]", bad)
                .replace("t = [0, 0.5, 2]\nt", "t");
            let e = Problem::from_str(&text, "p.toml", &dir)
                .and_then(|p| p.reference(&|_| {}))
                .unwrap_err()
                .to_string();
            assert!(e.contains(field), "{bad}: {e}");
        }
    }
}
