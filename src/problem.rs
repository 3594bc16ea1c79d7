//! Problem files (TOML), as `/work/shared/specs/interface.md` defines them.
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
//! starts = 8                          # random starts of the multi-start NLP
//! max_iter = 200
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
use crate::models::expr::ExprModel;
use crate::models::AnyModel;
use crate::models::{Linear, Pendulum};
use crate::signal::Signal;
use crate::system::System;
use nalgebra::DMatrix;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The model kinds a problem file may name.
pub const MODEL_KINDS: &[&str] = &[
    "odin",
    "float",
    "linear",
    "expr",
    "pendulum",
    "double_integrator",
];

/// Where the reference control u* comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ReferenceSpec {
    /// A CSV file (header `t,<control names>`), path resolved against the problem file's folder.
    Csv(PathBuf),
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
    /// The file it was read from (or "<text>").
    pub file: PathBuf,
    /// The folder relative paths are resolved against.
    pub dir: PathBuf,
    /// `model.kind`.
    pub model_kind: String,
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

#[derive(Debug, Deserialize)]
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
    kind: Option<String>,
    target: Option<Vec<f64>>,
    decision_interval_s: Option<f64>,
    cell_m: Option<f64>,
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

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawLinear {
    #[allow(dead_code)]
    kind: String,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
    lower: Option<Vec<f64>>,
    upper: Option<Vec<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawExpr {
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

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawPendulum {
    #[allow(dead_code)]
    kind: String,
    g_over_l: Option<f64>,
    damping: Option<f64>,
    umax: Option<f64>,
}

// ---------------------------------------------------------------------------------------------
// Key checks with hints

/// Levenshtein distance (small strings, O(len^2)).
pub fn levenshtein(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for i in 1..=a.len() {
        cur[0] = i;
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            cur[j] = (prev[j] + 1).min(cur[j - 1] + 1).min(prev[j - 1] + cost);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The closest known key, if it is close enough to be a likely typo.
pub fn did_you_mean<'a>(key: &str, known: &[&'a str]) -> Option<&'a str> {
    let lk = key.to_lowercase();
    known
        .iter()
        .map(|k| (levenshtein(&lk, k), *k))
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
const PROBLEM_KEYS: &[&str] = &[
    "x0",
    "horizon",
    "switchings",
    "start",
    "start_time",
    "goal",
    "tolerance_m",
];
const CONTROL_KEYS: &[&str] = &["lower", "upper", "min_dwell"];
const REFERENCE_KEYS: &[&str] = &["csv", "kind", "target", "decision_interval_s", "cell_m"];
const OBJECTIVE_KEYS: &[&str] = &["weights", "norm", "target", "ensemble", "cvar_level"];
const SOLVER_KEYS: &[&str] = &["step_s", "starts", "max_iter", "seed"];
const LINEAR_KEYS: &[&str] = &["kind", "a", "b", "lower", "upper"];
const EXPR_KEYS: &[&str] = &[
    "kind", "states", "controls", "rhs", "params", "units", "lower", "upper",
];
const PENDULUM_KEYS: &[&str] = &["kind", "g_over_l", "damping", "umax"];
const FLOAT_KEYS: &[&str] = &[
    "kind", "currents", "u", "v", "time", "depth", "x", "y", "lon", "lat",
];

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFloat {
    #[allow(dead_code)]
    kind: String,
    currents: Option<String>,
    #[serde(flatten)]
    names: crate::ocean::VariableNames,
}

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

fn check_len(v: &[f64], n: usize, field: &str, what: &str) -> Result<()> {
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

fn matrix(rows: &[Vec<f64>], field: &str) -> Result<DMatrix<f64>> {
    let nr = rows.len();
    let nc = rows.first().map(|r| r.len()).unwrap_or(0);
    if let Some(i) = rows.iter().position(|r| r.len() != nc) {
        return Err(Error::input(
            format!("{field}[{i}]"),
            format!(
                "has {} entries, row 0 has {nc}: all rows need the same length",
                rows[i].len()
            ),
        ));
    }
    Ok(DMatrix::from_fn(nr, nc, |i, j| rows[i][j]))
}

/// Builds the model of a `[model]` table; `dir` resolves relative paths (the float's
/// `currents`), `start_time` (ISO 8601 UTC, `problem.start_time`) is the float's t = 0.
///
/// - `odin`: any parameter of `specs/odin.md` by name (`tmax = 5.83`, `dq = 82.435`, ...);
/// - `float`: `currents = "file.nc"` (CF NetCDF; default: the shipped MET Norway Arctic-20km
///   file, 1-5 February 2016) and variable names `u v time depth x y lon lat` if not the CF
///   defaults.
pub fn build_model(
    kind: &str,
    table: &toml::Table,
    dir: &Path,
    start_time: Option<&str>,
) -> Result<AnyModel> {
    let de = |what: &str, known: &[&str]| -> Result<()> {
        check_keys(table, "model", known).map_err(|e| annotate(e, what))
    };
    let typed = |e: toml::de::Error| Error::input("model", e.message().to_string());
    match kind {
        "linear" => {
            de("linear", LINEAR_KEYS)?;
            let raw: RawLinear = toml::Value::Table(table.clone())
                .try_into()
                .map_err(typed)?;
            let mut lin = Linear::new(matrix(&raw.a, "model.a")?, matrix(&raw.b, "model.b")?)?;
            let m = lin.b.ncols();
            if let Some(l) = raw.lower {
                check_len(&l, m, "model.lower", "one per control, the columns of b")?;
                lin.lower = l;
            }
            if let Some(u) = raw.upper {
                check_len(&u, m, "model.upper", "one per control, the columns of b")?;
                lin.upper = u;
            }
            crate::system::check_box(&lin.lower, &lin.upper, m)?;
            Ok(lin.into())
        }
        "expr" => {
            de("expr", EXPR_KEYS)?;
            let raw: RawExpr = toml::Value::Table(table.clone())
                .try_into()
                .map_err(typed)?;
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
        "pendulum" => {
            de("pendulum", PENDULUM_KEYS)?;
            let raw: RawPendulum = toml::Value::Table(table.clone())
                .try_into()
                .map_err(typed)?;
            let d = Pendulum::default();
            let p = Pendulum {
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
        "double_integrator" => {
            de("double_integrator", &["kind"])?;
            Ok(Linear::double_integrator().into())
        }
        "odin" => {
            let defaults = toml::Table::try_from(crate::models::odin::OdinParams::default())
                .map_err(|e| Error::input("model", e.to_string()))?;
            let mut known: Vec<&str> = vec!["kind"];
            known.extend(defaults.keys().map(|k| k.as_str()));
            de("odin", &known)?;
            let mut t = table.clone();
            t.remove("kind");
            let params: crate::models::odin::OdinParams =
                toml::Value::Table(t).try_into().map_err(typed)?;
            Ok(crate::models::odin::Odin::new(params)?.into())
        }
        "float" => {
            de("float", FLOAT_KEYS)?;
            let raw: RawFloat = toml::Value::Table(table.clone())
                .try_into()
                .map_err(typed)?;
            let currents = match &raw.currents {
                None => crate::assets::arctic20_named(&raw.names)?,
                Some(c) => {
                    let path = Path::new(c);
                    let path = if path.is_absolute() {
                        path.to_path_buf()
                    } else {
                        dir.join(path)
                    };
                    crate::ocean::OceanModel::open(&path, &raw.names)?
                }
            };
            let start_time = start_time.ok_or_else(|| {
                Error::input(
                    "problem.start_time",
                    "missing: the float's t = 0, ISO 8601 UTC, e.g. \"2016-02-01T12:00:00Z\"",
                )
            })?;
            let epoch = crate::ocean::parse_utc(start_time)
                .map_err(|e| Error::input("problem.start_time", e.to_string()))?;
            Ok(crate::models::float::Float::new(currents, epoch)?.into())
        }
        _ => Err(unknown_kind(kind)),
    }
}

fn annotate(e: Error, kind: &str) -> Error {
    match e {
        Error::Input { field, message } => {
            Error::input(field, format!("{message} (for kind = \"{kind}\")"))
        }
        e => e,
    }
}

fn unknown_kind(kind: &str) -> Error {
    let hint = did_you_mean(kind, MODEL_KINDS)
        .map(|k| format!("did you mean \"{k}\"? "))
        .unwrap_or_default();
    Error::input(
        "model.kind",
        format!(
            "unknown model kind '{kind}'; {hint}kinds: {}",
            MODEL_KINDS.join(", ")
        ),
    )
}

impl Problem {
    /// Reads and checks a problem file.
    pub fn load(path: &Path) -> Result<Problem> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io {
            path: path.display().to_string(),
            message: if e.kind() == std::io::ErrorKind::NotFound {
                "no such problem file".into()
            } else {
                e.to_string()
            },
        })?;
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

    /// Parses and checks problem-file text; `file` names it in errors, `dir` resolves relative paths.
    pub fn from_str(text: &str, file: &str, dir: &Path) -> Result<Problem> {
        let table: toml::Table = toml::from_str(text).map_err(|e| toml_error(file, &e))?;
        check_keys(&table, "", TOP_KEYS)?;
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
        let model_table = match table.get("model") {
            Some(toml::Value::Table(t)) => t.clone(),
            _ => {
                return Err(Error::input(
                    "model",
                    "must be a table: write it as a [model] section",
                ))
            }
        };
        let raw: RawFile = toml::from_str(text).map_err(|e| toml_error(file, &e))?;

        let kind = match model_table.get("kind") {
            Some(toml::Value::String(s)) => s.clone(),
            Some(v) => {
                return Err(Error::input(
                    "model.kind",
                    format!(
                        "must be a string, got {v}; kinds: {}",
                        MODEL_KINDS.join(", ")
                    ),
                ))
            }
            None => {
                return Err(Error::input(
                    "model.kind",
                    format!("missing; kinds: {}", MODEL_KINDS.join(", ")),
                ))
            }
        };
        if !MODEL_KINDS.contains(&kind.as_str()) {
            return Err(unknown_kind(&kind));
        }
        let start_time = match table.get("problem").and_then(|p| p.get("start_time")) {
            Some(toml::Value::String(s)) => Some(s.clone()),
            _ => None,
        };
        let model = build_model(&kind, &model_table, dir, start_time.as_deref())?;
        let n = model.n_states();
        let m = model.n_controls();
        let state_names: Vec<String> = model.states().into_iter().map(|q| q.name).collect();
        let control_names: Vec<String> = model.controls().into_iter().map(|q| q.name).collect();

        // [problem]
        let p = raw.problem;
        let x0 = match (p.x0, &p.start) {
            (Some(x0), _) => x0,
            (None, Some(start)) if kind == "float" => match (&model, start.as_slice()) {
                (AnyModel::Float(f), &[lon, lat]) => f
                    .state_of_lonlat([lon, lat])
                    .map_err(|e| Error::input("problem.start", e.to_string()))?,
                _ => {
                    return Err(Error::input(
                        "problem.start",
                        "must be [lon, lat] in degrees",
                    ))
                }
            },
            (None, _) => {
                return Err(Error::input(
                    "problem.x0",
                    format!(
                        "missing: give the initial state, {n} entries ({})",
                        state_names.join(", ")
                    ),
                ))
            }
        };
        check_len(
            &x0,
            n,
            "problem.x0",
            &format!("one per state: {}", state_names.join(", ")),
        )?;
        check_finite(&x0, "problem.x0")?;
        let horizon_s = match p.horizon {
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

        // [control]
        let c = raw.control.unwrap_or_default();
        let (dl, du) = model.control_bounds();
        let lower = c.lower.unwrap_or(dl);
        let upper = c.upper.unwrap_or(du);
        check_len(
            &lower,
            m,
            "control.lower",
            &format!("one per control: {}", control_names.join(", ")),
        )?;
        check_len(
            &upper,
            m,
            "control.upper",
            &format!("one per control: {}", control_names.join(", ")),
        )?;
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

        // [reference]
        let reference = match raw.reference {
            None => None,
            Some(r) => Some(match (r.csv, r.kind.as_deref()) {
                (Some(_), Some(_)) => return Err(Error::input("reference", "give either csv = \"file.csv\" or kind = \"time-optimal\"/\"planner\", not both")),
                (Some(csv), None) => {
                    if r.decision_interval_s.is_some() || r.cell_m.is_some() {
                        return Err(Error::input("reference", "decision_interval_s and cell_m only go with kind = \"planner\""));
                    }
                    if r.target.is_some() {
                        return Err(Error::input("reference.target", "only goes with kind = \"time-optimal\""));
                    }
                    let path = Path::new(&csv);
                    ReferenceSpec::Csv(if path.is_absolute() { path.to_path_buf() } else { dir.join(path) })
                }
                (None, Some("time-optimal")) => {
                    if let Some(t) = &r.target {
                        check_len(t, n, "reference.target", &format!("one per state: {}", state_names.join(", ")))?;
                        check_finite(t, "reference.target")?;
                    }
                    ReferenceSpec::TimeOptimal { target: r.target }
                }
                (None, Some("planner")) => {
                    for (k, v) in [("reference.decision_interval_s", r.decision_interval_s), ("reference.cell_m", r.cell_m)] {
                        if let Some(v) = v {
                            if !(v.is_finite() && v > 0.0) {
                                return Err(Error::input(k, format!("must be a positive number, got {v}")));
                            }
                        }
                    }
                    ReferenceSpec::Planner { decision_interval_s: r.decision_interval_s, cell_m: r.cell_m }
                }
                (None, Some(k)) => {
                    let hint = did_you_mean(k, &["time-optimal", "planner"]).map(|k| format!("did you mean \"{k}\"? ")).unwrap_or_default();
                    return Err(Error::input("reference.kind", format!("unknown reference kind '{k}'; {hint}kinds: time-optimal, planner (or give csv = \"file.csv\")")));
                }
                (None, None) => return Err(Error::input("reference", "give csv = \"file.csv\" or kind = \"time-optimal\" / \"planner\"")),
            }),
        };

        // [objective]
        let o = raw.objective.unwrap_or_default();
        let weights = o.weights.unwrap_or_else(|| vec![1.0; n]);
        check_len(
            &weights,
            n,
            "objective.weights",
            &format!("one per state: {}", state_names.join(", ")),
        )?;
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

        let target = match &o.target {
            None => TargetSpec::Reference,
            Some(toml::Value::String(s)) if s == "reference" => TargetSpec::Reference,
            Some(toml::Value::String(s)) if s == "goal" => {
                if kind != "float" {
                    return Err(Error::input(
                        "objective.target",
                        format!("\"goal\" is the float's goal, the model is \"{kind}\": give \"reference\" or a state vector [..] ({})", state_names.join(", ")),
                    ));
                }
                if p.goal.is_none() {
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
                    n,
                    "objective.target",
                    &format!("one per state: {}", state_names.join(", ")),
                )?;
                check_finite(&v, "objective.target")?;
                TargetSpec::State(v)
            }
            Some(v) => {
                return Err(Error::input(
                    "objective.target",
                    format!(
                        "must be \"reference\", \"goal\" (float) or a state vector [..], got {v}"
                    ),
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
                    format!("unknown ensemble objective '{s}'; {hint}use \"mean\", \"worst\" or \"cvar\""),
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
                    format!("must be in [0, 1) (0.9: the mean of the worst 10 % of the members), got {l}"),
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

        // [solver]
        let solver = raw.solver.unwrap_or_default();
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

        Ok(Problem {
            file: PathBuf::from(file),
            dir: dir.to_path_buf(),
            model_kind: kind,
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
        let mut s = Signal::read_csv(path)?;
        let names = self.control_names();
        if s.dim() != names.len() {
            return Err(Error::input(
                field,
                format!(
                    "{}: has {} control column{} ({}), the model has {} ({})",
                    path.display(),
                    s.dim(),
                    if s.dim() == 1 { "" } else { "s" },
                    s.names.join(", "),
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
                    path.display(),
                    j + 2,
                    s.names[j],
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
            Some(ReferenceSpec::Csv(path)) => Ok(Reference {
                signal: self.read_control_csv(path, "reference.csv")?,
                horizon_s: self.horizon_s,
                extra: serde_json::Map::new(),
                time_optimal: None,
                planner: None,
            }),
            Some(spec) => build_reference(self, spec, progress),
        }
    }
}

/// Computed references: `kind = "time-optimal"` (any model; `problem.horizon` is the first
/// guess of the minimum time T*, which becomes the horizon; the model's control box is used)
/// and `kind = "planner"` (the float).
pub fn build_reference(
    p: &Problem,
    spec: &ReferenceSpec,
    progress: &dyn Fn(&str),
) -> Result<Reference> {
    use serde_json::json;
    let mut extra = serde_json::Map::new();
    match spec {
        ReferenceSpec::TimeOptimal { target } => {
            let target = match (target, &p.model) {
                (Some(t), _) => t.clone(),
                (None, AnyModel::Odin(_)) => crate::reference::ODIN_PAPER_TARGET.to_vec(),
                (None, _) => {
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
        ReferenceSpec::Planner {
            decision_interval_s,
            cell_m,
        } => {
            use crate::ocean::CurrentField;
            let AnyModel::Float(f) = &p.model else {
                return Err(Error::input(
                    "reference.kind",
                    "\"planner\" plans depth schedules for the float: use it with kind = \"float\"",
                ));
            };
            let (start, goal) = match (&p.start, &p.goal) {
                (Some(s), Some(g)) => ([s[0], s[1]], [g[0], g[1]]),
                (None, _) => {
                    return Err(Error::input(
                        "problem.start",
                        "missing: the planner needs start = [lon, lat]",
                    ))
                }
                (_, None) => {
                    return Err(Error::input(
                        "problem.goal",
                        "missing: the planner needs goal = [lon, lat]",
                    ))
                }
            };
            let d = crate::planner::FloatScenario::default();
            let sc = crate::planner::FloatScenario {
                start_lonlat: start,
                goal_lonlat: goal,
                start_time: p.start_time.clone().unwrap_or(d.start_time),
                horizon_s: p.horizon_s,
                tolerance_m: p.tolerance_m.unwrap_or(d.tolerance_m),
                depth_min_m: p.lower[0],
                depth_max_m: p.upper[0],
                decision_interval_s: decision_interval_s.unwrap_or(d.decision_interval_s),
                cell_m: cell_m.unwrap_or(d.cell_m),
                step_s: p.solver.step_s.unwrap_or(d.step_s),
            };
            let (t0, t1) = f.currents.time_span();
            if f.epoch_unix_s < t0 || f.epoch_unix_s + p.horizon_s > t1 {
                return Err(Error::input(
                    "problem.horizon",
                    format!(
                        "the problem runs {} .. {}, the currents cover {} .. {}",
                        crate::ocean::format_utc(f.epoch_unix_s),
                        crate::ocean::format_utc(f.epoch_unix_s + p.horizon_s),
                        crate::ocean::format_utc(t0),
                        crate::ocean::format_utc(t1)
                    ),
                ));
            }
            let s = f
                .currents
                .lonlat_to_grid(start)
                .map_err(|e| Error::input("problem.start", e.to_string()))?;
            let g = f
                .currents
                .lonlat_to_grid(goal)
                .map_err(|e| Error::input("problem.goal", e.to_string()))?;
            let r = crate::planner::plan(f, s, g, &sc, progress)?;
            extra.insert("reference_miss_m".into(), json!(r.miss_m));
            extra.insert("reference_final_lonlat".into(), json!(r.final_lonlat));
            extra.insert("reference_reached".into(), json!(r.reached));
            extra.insert(
                "reference_waypoints_lonlat".into(),
                json!(r.waypoints_lonlat),
            );
            let mut signal = r.depths.clone();
            signal.names = p.control_names();
            Ok(Reference {
                signal,
                horizon_s: p.horizon_s,
                extra,
                time_optimal: None,
                planner: Some((sc, r)),
            })
        }
        ReferenceSpec::Csv(_) => unreachable!("CSV references are read by Problem::reference"),
    }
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
}
