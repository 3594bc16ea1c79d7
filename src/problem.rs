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
//! ```
//!
//! [`Problem::load`] reads, checks and resolves a file: unknown keys are errors with a
//! "did you mean" hint, vector lengths are checked against the model (the message names the key
//! and the expected length), relative paths are resolved against the problem file's folder and
//! missing values take the model's defaults. Every error is an [`Error::Input`] naming the field.
//!
//! Models of kind `odin` and `float` keep their `[model]` table as written
//! ([`Problem::model_table`]) and are built by [`build_model`], the hook their owners complete.

use crate::error::{Error, Result};
use crate::kinds::{BuildContext, ModelKind, Registry};
use crate::models::AnyModel;
use crate::signal::Signal;
use crate::system::System;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Where the reference control u* comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// A CSV file (header `t,<control names>`), path resolved against the problem file's folder.
    Csv(PathBuf),
    /// Given in the file (`t = [...]`, `u = [[...], ...]`; what `pwc.Problem(reference=(t, u))`
    /// writes): knots t_0 < ... < t_K (s) and one row of control values per piece [t_k, t_k+1)
    /// (a K+1-th row, the CSV's end row, may follow and is ignored). Checked like a CSV reference.
    Inline { t: Vec<f64>, u: Vec<Vec<f64>> },
    /// The time-optimal control to `target` (odin, linear, expr).
    TimeOptimal { target: Option<Vec<f64>> },
    /// The float's graph-search + depth-choice planner, with its decision interval (s) and
    /// search cell size (m) if given.
    Planner {
        decision_interval_s: Option<f64>,
        cell_m: Option<f64>,
    },
}

/// The final state the NLP aims at (`[objective] target`).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum TargetSpec {
    /// The reference's x*(T) (the paper; with an ensemble each member's own).
    #[default]
    Reference,
    /// The float's goal (`problem.goal`), on each member's grid.
    Goal,
    /// A given final state (state units).
    State(Vec<f64>),
}

impl TargetSpec {
    /// "reference", "goal" or "state".
    pub fn label(&self) -> &'static str {
        match self {
            TargetSpec::Reference => "reference",
            TargetSpec::Goal => "goal",
            TargetSpec::State(_) => "state",
        }
    }
}

/// A reference control with its horizon and what its construction reports.
#[derive(Debug, Clone)]
pub struct Reference {
    /// u* on [0, horizon_s], the model's control names.
    pub signal: Signal,
    /// The horizon (s): `problem.horizon`, or T* for a time-optimal reference.
    pub horizon_s: f64,
    /// Report keys about the reference (e.g. `reference_time_optimal_s`, `reference_miss_m`).
    pub extra: serde_json::Map<String, serde_json::Value>,
    /// The time-optimal solve, for `kind = "time-optimal"`.
    pub time_optimal: Option<crate::reference::TimeOptimal>,
    /// The scenario and the planner's result, for `kind = "planner"`.
    pub planner: Option<(
        crate::planner::FloatScenario,
        crate::planner::FloatReference,
    )>,
}

/// The norm of the logarithmic norm and the bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormKind {
    One,
    #[default]
    Two,
    Inf,
}

impl NormKind {
    /// "1", "2" or "inf".
    pub fn as_str(&self) -> &'static str {
        match self {
            NormKind::One => "1",
            NormKind::Two => "2",
            NormKind::Inf => "inf",
        }
    }
}

/// Optional `[solver]` settings (missing: the solver's defaults).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSection {
    /// RK4 step (s).
    pub step_s: Option<f64>,
    /// Number of random starts.
    pub starts: Option<usize>,
    /// Maximum NLP iterations.
    pub max_iter: Option<usize>,
    /// Seed of the random starts.
    pub seed: Option<u64>,
}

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
    /// The ensemble objective (`objective.ensemble`, `objective.cvar_level`).
    pub ensemble_objective: crate::ensemble::Objective,
    /// The `[ensemble]` section, if any.
    pub ensemble: Option<crate::ensemble::EnsembleSpec>,
}

// ---------------------------------------------------------------------------------------------
// Raw sections (serde)

#[derive(Debug, Clone, Deserialize)]
#[serde(untagged)]
enum Horizon {
    Seconds(f64),
    Text(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawProblem {
    x0: Option<Vec<f64>>,
    horizon: Option<Horizon>,
    switchings: Option<i64>,
    start: Option<Vec<f64>>,
    start_time: Option<String>,
    goal: Option<Vec<f64>>,
    tolerance_m: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawControl {
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
    min_dwell: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawReference {
    csv: Option<String>,
    t: Option<Vec<f64>>,
    u: Option<Vec<RawRow>>,
    kind: Option<String>,
    target: Option<Vec<f64>>,
    decision_interval_s: Option<f64>,
    cell_m: Option<f64>,
}

/// A row of `reference.u`: the values of all controls, or a number for a single control.
#[derive(Debug, Deserialize)]
#[serde(untagged)]
enum RawRow {
    One(f64),
    Row(Vec<f64>),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObjective {
    weights: Option<Vec<f64>>,
    norm: Option<String>,
    target: Option<toml::Value>,
    ensemble: Option<String>,
    cvar_level: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFile {
    #[allow(dead_code)] // checked through the untyped table (kind-dependent keys)
    model: toml::Table,
    problem: RawProblem,
    control: Option<RawControl>,
    reference: Option<RawReference>,
    objective: Option<RawObjective>,
    solver: Option<SolverSection>,
    #[allow(dead_code)] // checked by crate::ensemble::EnsembleSpec::parse
    ensemble: Option<toml::Value>,
}

// ---------------------------------------------------------------------------------------------
// Key checks with hints

/// The closest known key, if it is close enough to be a likely typo.
pub fn did_you_mean<'a>(key: &str, known: &[&'a str]) -> Option<&'a str> {
    let lk = key.to_lowercase();
    known
        .iter()
        .map(|k| (strsim::levenshtein(&lk, k), *k))
        .filter(|(d, k)| *d <= 2.max(k.len() / 3))
        .min_by_key(|(d, _)| *d)
        .map(|(_, k)| k)
}

pub(crate) fn check_keys(table: &toml::Table, section: &str, known: &[&str]) -> Result<()> {
    for key in table.keys() {
        if !known.contains(&key.as_str()) {
            let field = if section.is_empty() {
                key.clone()
            } else {
                format!("{section}.{key}")
            };
            let hint = match did_you_mean(key, known) {
                Some(k) => format!("did you mean `{k}`? "),
                None => String::new(),
            };
            let place = if section.is_empty() {
                "at the top level".to_string()
            } else {
                format!("in [{section}]")
            };
            return Err(Error::input(
                field,
                format!(
                    "unknown key {place}; {hint}known keys: {}",
                    known.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

const TOP_KEYS: &[&str] = &[
    "model",
    "problem",
    "control",
    "reference",
    "objective",
    "solver",
    "ensemble",
];
/// The keys of `[problem]` (also the keys a batch manifest's `[grid]` may vary).
pub const PROBLEM_KEYS: &[&str] = &[
    "x0",
    "horizon",
    "switchings",
    "start",
    "start_time",
    "goal",
    "tolerance_m",
];
const CONTROL_KEYS: &[&str] = &["lower", "upper", "min_dwell"];
const REFERENCE_KEYS: &[&str] = &[
    "csv",
    "t",
    "u",
    "kind",
    "target",
    "decision_interval_s",
    "cell_m",
];
const OBJECTIVE_KEYS: &[&str] = &["weights", "norm", "target", "ensemble", "cvar_level"];
const SOLVER_KEYS: &[&str] = &["step_s", "starts", "max_iter", "seed"];

/// Parses a duration: a number of seconds, or a string with a unit `s`, `min`, `h`, `d`
/// ("72h", "30min", "90 s", "1.5d"); a string without a unit is seconds.
pub fn parse_duration_s(text: &str) -> std::result::Result<f64, String> {
    let s = text.trim();
    let split = s
        .find(|c: char| {
            !(c.is_ascii_digit() || c == '.' || c == 'e' || c == 'E' || c == '+' || c == '-')
        })
        .unwrap_or(s.len());
    let (num, unit) = s.split_at(split);
    let v: f64 = num.trim().parse().map_err(|_| format!("'{text}' is not a duration (a number of seconds, or e.g. \"72h\", \"30min\", \"90s\", \"2d\")"))?;
    let factor = match unit.trim() {
        "" | "s" | "sec" => 1.0,
        "min" | "m" => 60.0,
        "h" | "hr" | "hours" => 3600.0,
        "d" | "days" => 86400.0,
        u => {
            return Err(format!(
                "unknown time unit '{u}' in '{text}' (use s, min, h or d)"
            ))
        }
    };
    Ok(v * factor)
}

fn check_finite(v: &[f64], field: &str) -> Result<()> {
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

fn toml_error(file: &str, e: &toml::de::Error) -> Error {
    let msg = e.to_string();
    let msg = msg.trim_end();
    Error::input(file, msg.replace("TOML parse error", "TOML error"))
}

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
fn build_with(kind: &dyn ModelKind, table: &toml::Table, ctx: &BuildContext) -> Result<AnyModel> {
    let mut known = vec!["kind".to_string()];
    known.extend(kind.keys());
    let known: Vec<&str> = known.iter().map(|k| k.as_str()).collect();
    check_keys(table, "model", &known).map_err(|e| annotate(e, kind.name()))?;
    kind.build(table, ctx)
}

fn annotate(e: Error, kind: &str) -> Error {
    match e {
        Error::Input { field, message } => {
            Error::input(field, format!("{message} (for kind = \"{kind}\")"))
        }
        e => e,
    }
}

/// The model's state and control names, for messages.
struct Names {
    states: Vec<String>,
    controls: Vec<String>,
}

impl Names {
    fn of(model: &AnyModel) -> Self {
        Names {
            states: model.states().into_iter().map(|q| q.name).collect(),
            controls: model.controls().into_iter().map(|q| q.name).collect(),
        }
    }
    fn per_state(&self) -> String {
        format!("one per state: {}", self.states.join(", "))
    }
    fn per_control(&self) -> String {
        format!("one per control: {}", self.controls.join(", "))
    }
}

/// Checks the top-level keys and the sections' keys; returns the `[model]` table.
fn check_sections(table: &toml::Table) -> Result<toml::Table> {
    check_keys(table, "", TOP_KEYS)?;
    for (section, known) in [
        ("problem", PROBLEM_KEYS),
        ("control", CONTROL_KEYS),
        ("reference", REFERENCE_KEYS),
        ("objective", OBJECTIVE_KEYS),
        ("solver", SOLVER_KEYS),
    ] {
        match table.get(section) {
            Some(toml::Value::Table(t)) => check_keys(t, section, known)?,
            Some(_) => {
                return Err(Error::input(
                    section,
                    format!("must be a table: write it as a [{section}] section"),
                ))
            }
            None => {}
        }
    }
    for section in ["model", "problem"] {
        if !table.contains_key(section) {
            return Err(Error::input(
                section,
                format!("missing section [{section}]"),
            ));
        }
    }
    match table.get("model") {
        Some(toml::Value::Table(t)) => Ok(t.clone()),
        _ => Err(Error::input(
            "model",
            "must be a table: write it as a [model] section",
        )),
    }
}

/// `model.kind`, a string.
fn kind_name(model_table: &toml::Table, registry: &Registry) -> Result<String> {
    match model_table.get("kind") {
        Some(toml::Value::String(s)) => Ok(s.clone()),
        Some(v) => Err(Error::input(
            "model.kind",
            format!(
                "must be a string, got {v}; kinds: {}",
                registry.names().join(", ")
            ),
        )),
        None => Err(Error::input(
            "model.kind",
            format!("missing; kinds: {}", registry.names().join(", ")),
        )),
    }
}

/// `problem.x0`, or the kind's initial state from `problem.start` (the float's lon, lat).
fn initial_state(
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
fn horizon(h: Option<Horizon>) -> Result<f64> {
    let horizon_s = match h {
        None => {
            return Err(Error::input(
                "problem.horizon",
                "missing: give the horizon in s (or a string like \"72h\")",
            ))
        }
        Some(Horizon::Seconds(v)) => v,
        Some(Horizon::Text(s)) => {
            parse_duration_s(&s).map_err(|m| Error::input("problem.horizon", m))?
        }
    };
    if !(horizon_s.is_finite() && horizon_s > 0.0) {
        return Err(Error::input(
            "problem.horizon",
            format!("must be a positive, finite number of seconds, got {horizon_s}"),
        ));
    }
    Ok(horizon_s)
}

/// `[control]`: the box (default: the model's) and the minimum dwell (s).
fn control_box(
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

/// `[reference]`: a CSV file, a time-optimal solve or the planner.
fn reference_spec(r: RawReference, dir: &Path, names: &Names) -> Result<ReferenceSpec> {
    if r.t.is_some() || r.u.is_some() {
        return inline_reference(r);
    }
    Ok(match (r.csv, r.kind.as_deref()) {
        (Some(_), Some(_)) => {
            return Err(Error::input(
                "reference",
                "give either csv = \"file.csv\" or kind = \"time-optimal\"/\"planner\", not both",
            ))
        }
        (Some(csv), None) => {
            if r.decision_interval_s.is_some() || r.cell_m.is_some() {
                return Err(Error::input(
                    "reference",
                    "decision_interval_s and cell_m only go with kind = \"planner\"",
                ));
            }
            if r.target.is_some() {
                return Err(Error::input(
                    "reference.target",
                    "only goes with kind = \"time-optimal\"",
                ));
            }
            let path = Path::new(&csv);
            ReferenceSpec::Csv(if path.is_absolute() {
                path.to_path_buf()
            } else {
                dir.join(path)
            })
        }
        (None, Some("time-optimal")) => {
            if let Some(t) = &r.target {
                check_len(
                    t,
                    names.states.len(),
                    "reference.target",
                    &names.per_state(),
                )?;
                check_finite(t, "reference.target")?;
            }
            ReferenceSpec::TimeOptimal { target: r.target }
        }
        (None, Some("planner")) => {
            for (k, v) in [
                ("reference.decision_interval_s", r.decision_interval_s),
                ("reference.cell_m", r.cell_m),
            ] {
                if let Some(v) = v {
                    if !(v.is_finite() && v > 0.0) {
                        return Err(Error::input(
                            k,
                            format!("must be a positive number, got {v}"),
                        ));
                    }
                }
            }
            ReferenceSpec::Planner {
                decision_interval_s: r.decision_interval_s,
                cell_m: r.cell_m,
            }
        }
        (None, Some(k)) => {
            let hint = did_you_mean(k, &["time-optimal", "planner"])
                .map(|k| format!("did you mean \"{k}\"? "))
                .unwrap_or_default();
            return Err(Error::input("reference.kind", format!("unknown reference kind '{k}'; {hint}kinds: time-optimal, planner (or give csv = \"file.csv\")")));
        }
        (None, None) => {
            return Err(Error::input(
                "reference",
                "give csv = \"file.csv\" or kind = \"time-optimal\" / \"planner\"",
            ))
        }
    })
}

/// `[reference] t = [...], u = [...]`: alone (no csv, kind, target, planner keys), both given.
fn inline_reference(r: RawReference) -> Result<ReferenceSpec> {
    if r.csv.is_some() || r.kind.is_some() || r.target.is_some() {
        return Err(Error::input(
            "reference",
            "give either t = [...] and u = [...] or csv = \"file.csv\" or kind = \"time-optimal\"/\"planner\", not several",
        ));
    }
    if r.decision_interval_s.is_some() || r.cell_m.is_some() {
        return Err(Error::input(
            "reference",
            "decision_interval_s and cell_m only go with kind = \"planner\"",
        ));
    }
    let (t, u) = match (r.t, r.u) {
        (Some(t), Some(u)) => (t, u),
        (None, _) => {
            return Err(Error::input(
                "reference.t",
                "missing: the knot times (s) of u",
            ))
        }
        (_, None) => {
            return Err(Error::input(
                "reference.u",
                "missing: one row of control values per piece between the knots t",
            ))
        }
    };
    let u: Vec<Vec<f64>> = u
        .into_iter()
        .map(|r| match r {
            RawRow::One(x) => vec![x],
            RawRow::Row(v) => v,
        })
        .collect();
    if !(u.len() + 1 == t.len() || u.len() == t.len()) {
        return Err(Error::input(
            "reference.u",
            format!(
                "has {} rows for {} knots t: give one row per piece ({}), or one per knot as in a CSV",
                u.len(),
                t.len(),
                t.len().saturating_sub(1)
            ),
        ));
    }
    Ok(ReferenceSpec::Inline { t, u })
}

/// `[objective]`: the final-state weights (default all ones) and the norm of the bounds.
fn objective(o: RawObjective, names: &Names) -> Result<(Vec<f64>, NormKind)> {
    let n = names.states.len();
    let weights = o.weights.unwrap_or_else(|| vec![1.0; n]);
    check_len(&weights, n, "objective.weights", &names.per_state())?;
    check_finite(&weights, "objective.weights")?;
    if let Some(i) = weights.iter().position(|w| *w < 0.0) {
        return Err(Error::input(
            format!("objective.weights[{i}]"),
            format!("must be 0 or positive, got {}", weights[i]),
        ));
    }
    let norm = match o.norm.as_deref() {
        None | Some("2") => NormKind::Two,
        Some("1") => NormKind::One,
        Some("inf") | Some("Inf") | Some("infinity") => NormKind::Inf,
        Some(s) => {
            return Err(Error::input(
                "objective.norm",
                format!("unknown norm '{s}': use \"1\", \"2\" or \"inf\""),
            ))
        }
    };
    Ok((weights, norm))
}

/// `[objective] target`, `ensemble`, `cvar_level` and the `[ensemble]` section, checked.
fn aims(
    o: &RawObjective,
    kind: &str,
    has_goal: bool,
    names: &Names,
    table: &toml::Table,
) -> Result<(
    TargetSpec,
    crate::ensemble::Objective,
    Option<crate::ensemble::EnsembleSpec>,
)> {
    let target = match &o.target {
        None => TargetSpec::Reference,
        Some(toml::Value::String(s)) if s == "reference" => TargetSpec::Reference,
        Some(toml::Value::String(s)) if s == "goal" => {
            if kind != "float" {
                return Err(Error::input(
                    "objective.target",
                    format!("\"goal\" is the float's goal, the model is \"{kind}\": give \"reference\" or a state vector [..] ({})", names.states.join(", ")),
                ));
            }
            if !has_goal {
                return Err(Error::input(
                    "objective.target",
                    "\"goal\" needs problem.goal = [lon, lat]",
                ));
            }
            TargetSpec::Goal
        }
        Some(toml::Value::Array(a)) => {
            let v: Vec<f64> = a
                .iter()
                .map(|x| match x {
                    toml::Value::Float(f) => Ok(*f),
                    toml::Value::Integer(i) => Ok(*i as f64),
                    _ => Err(Error::input(
                        "objective.target",
                        format!("must hold numbers, got {x}"),
                    )),
                })
                .collect::<Result<_>>()?;
            check_len(
                &v,
                names.states.len(),
                "objective.target",
                &names.per_state(),
            )?;
            check_finite(&v, "objective.target")?;
            TargetSpec::State(v)
        }
        Some(v) => {
            return Err(Error::input(
                "objective.target",
                format!("must be \"reference\", \"goal\" (float) or a state vector [..], got {v}"),
            ))
        }
    };
    let ensemble_objective = match o.ensemble.as_deref() {
        None | Some("mean") => crate::ensemble::Objective::Mean,
        Some("worst") => crate::ensemble::Objective::Worst,
        Some("cvar") => crate::ensemble::Objective::Cvar {
            level: o.cvar_level.unwrap_or(0.9),
        },
        Some(s) => {
            let hint = did_you_mean(s, &["mean", "worst", "cvar"])
                .map(|k| format!("did you mean \"{k}\"? "))
                .unwrap_or_default();
            return Err(Error::input(
                "objective.ensemble",
                format!(
                    "unknown ensemble objective '{s}'; {hint}use \"mean\", \"worst\" or \"cvar\""
                ),
            ));
        }
    };
    if let Some(l) = o.cvar_level {
        if !matches!(ensemble_objective, crate::ensemble::Objective::Cvar { .. }) {
            return Err(Error::input(
                "objective.cvar_level",
                "only goes with ensemble = \"cvar\"",
            ));
        }
        if !(l.is_finite() && (0.0..1.0).contains(&l)) {
            return Err(Error::input(
                "objective.cvar_level",
                format!(
                    "must be in [0, 1) (0.9: the mean of the worst 10 % of the members), got {l}"
                ),
            ));
        }
    }
    let ensemble = match table.get("ensemble") {
        None => None,
        Some(toml::Value::Table(t)) => Some(crate::ensemble::EnsembleSpec::parse(t)?),
        Some(_) => {
            return Err(Error::input(
                "ensemble",
                "must be a table: write it as an [ensemble] section",
            ))
        }
    };
    if o.ensemble.is_some() && ensemble.is_none() {
        return Err(Error::input(
            "objective.ensemble",
            "needs an [ensemble] section (the members)",
        ));
    }

    Ok((target, ensemble_objective, ensemble))
}

/// `[solver]`, checked.
fn solver_section(solver: SolverSection) -> Result<SolverSection> {
    if let Some(h) = solver.step_s {
        if !(h.is_finite() && h > 0.0) {
            return Err(Error::input(
                "solver.step_s",
                format!("must be a positive number of seconds, got {h}"),
            ));
        }
    }
    if solver.starts == Some(0) {
        return Err(Error::input("solver.starts", "must be at least 1"));
    }
    Ok(solver)
}

impl Problem {
    /// Reads and checks a problem file.
    pub fn load(path: &Path) -> Result<Problem> {
        let text = crate::limits::read_text_capped(
            path,
            crate::limits::MAX_PROBLEM_FILE_BYTES,
            "problem file",
        )?;
        let dir = path
            .parent()
            .map(|p| {
                if p.as_os_str().is_empty() {
                    Path::new(".")
                } else {
                    p
                }
            })
            .unwrap_or(Path::new("."))
            .to_path_buf();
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
        let table: toml::Table = toml::from_str(text).map_err(|e| toml_error(file, &e))?;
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
        let raw: RawFile = toml::from_str(text).map_err(|e| toml_error(file, &e))?;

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
        let switchings = match p.switchings {
            None => None,
            Some(s) if s < 0 => {
                return Err(Error::input(
                    "problem.switchings",
                    format!("must be 0 or more, got {s}"),
                ))
            }
            Some(s) => Some(s as usize),
        };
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
        let (weights, norm) = objective(o, &names)?;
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
            ensemble_objective,
            ensemble,
        })
    }

    /// The number of switchings: `override_` (from `--switchings`) or the file's; checked against
    /// the minimum dwell time.
    pub fn sigma(&self, override_: Option<usize>) -> Result<usize> {
        let s = match override_.or(self.switchings) {
            Some(s) => s,
            None => {
                return Err(Error::input(
                    "problem.switchings",
                    "missing: give switchings = N in [problem] or --switchings N",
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

    /// The reference control u* with its horizon. CSV references are read here;
    /// `time-optimal` and `planner` are computed by [`build_reference`] (`progress` gets
    /// one-line status messages).
    pub fn reference(&self, progress: &dyn Fn(&str)) -> Result<Reference> {
        match &self.reference {
            None => Err(Error::input("reference", "missing section [reference]: give csv = \"file.csv\" or kind = \"time-optimal\" / \"planner\"")),
            Some(spec) => build_reference(self, spec, progress),
        }
    }
}

/// Computed references: one of the kind's own (the float's `planner`: [`ModelKind::reference`]),
/// or `kind = "time-optimal"` (any model; `problem.horizon` is the first guess of the minimum
/// time T*, which becomes the horizon; the model's control box is used; the target defaults to
/// the kind's, e.g. ODIN's paper target).
pub fn build_reference(
    p: &Problem,
    spec: &ReferenceSpec,
    progress: &dyn Fn(&str),
) -> Result<Reference> {
    if let Some(r) = p.kind.reference(p, spec, progress) {
        return r;
    }
    match spec {
        ReferenceSpec::TimeOptimal { target } => {
            time_optimal_reference(p, target.as_deref(), progress)
        }
        ReferenceSpec::Planner { .. } => Err(Error::input(
            "reference.kind",
            "\"planner\" plans depth schedules for the float: use it with kind = \"float\"",
        )),
        ReferenceSpec::Inline { t, u } => {
            let k = t.len().saturating_sub(1);
            let names = p.control_names();
            let signal = Signal::new(names, t.clone(), u[..k.min(u.len())].to_vec()).map_err(
                |e| match e {
                    Error::Input { field, message } => Error::input(
                        field
                            .replace("signal.t", "reference.t")
                            .replace("signal.values", "reference.u")
                            .replace("signal", "reference.u"),
                        message,
                    ),
                    e => e,
                },
            )?;
            Ok(Reference {
                signal: p.check_control_signal(signal, "reference.u", "reference t, u")?,
                horizon_s: p.horizon_s,
                extra: serde_json::Map::new(),
                time_optimal: None,
                planner: None,
            })
        }
        ReferenceSpec::Csv(path) => Ok(Reference {
            signal: p.read_control_csv(path, "reference.csv")?,
            horizon_s: p.horizon_s,
            extra: serde_json::Map::new(),
            time_optimal: None,
            planner: None,
        }),
    }
}

/// `[reference] kind = "time-optimal"`: the minimum-time control to the target (the file's or the
/// kind's default), with `reference_time_optimal_s` and friends as report keys.
fn time_optimal_reference(
    p: &Problem,
    target: Option<&[f64]>,
    progress: &dyn Fn(&str),
) -> Result<Reference> {
    use serde_json::json;
    let target = match target
        .map(|t| t.to_vec())
        .or_else(|| p.kind.default_time_optimal_target())
    {
        Some(t) => t,
        None => {
            return Err(Error::input(
                "reference.target",
                "missing: the state to reach in minimum time, one entry per state",
            ))
        }
    };
    let settings = crate::reference::TimeOptimalSettings {
        t_guess_s: p.horizon_s,
        ..Default::default()
    };
    let r = crate::reference::time_optimal(&p.model, &p.x0, &target, &settings, progress)?;
    let mut extra = serde_json::Map::new();
    extra.insert("reference_time_optimal_s".into(), json!(r.t_min_s));
    extra.insert(
        "reference_time_optimal_lower_bound_s".into(),
        json!(r.lower_bound_s),
    );
    extra.insert("reference_target".into(), json!(target));
    extra.insert("reference_target_miss".into(), json!(r.miss));
    let mut signal = r.signal.clone();
    signal.names = p.control_names();
    Ok(Reference {
        signal,
        horizon_s: r.t_min_s,
        extra,
        time_optimal: Some(r),
        planner: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn durations() {
        assert_eq!(parse_duration_s("72h").unwrap(), 72.0 * 3600.0);
        assert_eq!(parse_duration_s("30min").unwrap(), 1800.0);
        assert_eq!(parse_duration_s("1.5 d").unwrap(), 1.5 * 86400.0);
        assert_eq!(parse_duration_s("17.39").unwrap(), 17.39);
        assert!(parse_duration_s("3 weeks").is_err());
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
