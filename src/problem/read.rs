//! Reading problem-file text into its raw sections (serde: types checked, values not yet), and
//! a TOML parse error as an input error naming the file.

use crate::error::Error;
use serde::Deserialize;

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
    /// Full-matrix weightings of Theorem 1 on this many time segments (0 or absent: none).
    pub bound_full_matrix: Option<usize>,
    /// The tube bound refined with at most this many pieces per step (absent, 0 or 1: first
    /// pass only).
    pub bound_tube_pieces: Option<usize>,
    /// How the NLP's constrained steps solve their QP (`"refactored"`, the default, or
    /// `"updated"`: [`crate::lsq::StepQp`]).
    pub step_qp: Option<crate::lsq::StepQp>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(
    untagged,
    expecting = "a duration must be a number of seconds or a string with a unit, e.g. 4.0 or \"72h\""
)]
pub(super) enum Horizon {
    Seconds(f64),
    Text(String),
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawProblem {
    pub(super) x0: Option<Vec<f64>>,
    pub(super) horizon: Option<Horizon>,
    pub(super) switchings: Option<RawSwitchings>,
    pub(super) start: Option<Vec<f64>>,
    pub(super) start_time: Option<String>,
    pub(super) goal: Option<Vec<f64>>,
    pub(super) tolerance_m: Option<f64>,
}

/// `problem.switchings`: a count or `"auto"`.
#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "problem.switchings must be a whole number of switchings >= 0 or \"auto\""
)]
pub(super) enum RawSwitchings {
    Count(i64),
    Word(String),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawControl {
    pub(super) lower: Option<Vec<f64>>,
    pub(super) upper: Option<Vec<f64>>,
    pub(super) min_dwell: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawReference {
    pub(super) csv: Option<String>,
    pub(super) t: Option<Vec<f64>>,
    pub(super) u: Option<Vec<RawRow>>,
    pub(super) kind: Option<String>,
    pub(super) target: Option<Vec<f64>>,
    pub(super) decision_interval_s: Option<f64>,
    pub(super) cell_m: Option<f64>,
}

/// A row of `reference.u`: the values of all controls, or a number for a single control.
#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "reference.u must have a number per row for one control, else a row of numbers [u1, u2, ...]"
)]
pub(super) enum RawRow {
    One(f64),
    Row(Vec<f64>),
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawObjective {
    pub(super) weights: Option<Vec<f64>>,
    pub(super) norm: Option<String>,
    pub(super) target: Option<toml::Value>,
    pub(super) ensemble: Option<String>,
    pub(super) cvar_level: Option<f64>,
    pub(super) tolerance: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFile {
    #[allow(dead_code)] // checked through the untyped table (kind-dependent keys)
    pub(super) model: toml::Table,
    pub(super) problem: RawProblem,
    pub(super) control: Option<RawControl>,
    pub(super) reference: Option<RawReference>,
    pub(super) objective: Option<RawObjective>,
    pub(super) solver: Option<SolverSection>,
    #[allow(dead_code)] // checked by crate::ensemble::EnsembleSpec::parse
    pub(super) ensemble: Option<toml::Value>,
}

pub(super) fn toml_error(file: &str, text: &str, e: &toml::de::Error) -> Error {
    use pwc_core::error::{excerpt_at, ECHO_MAX_CHARS};
    let msg = plain_types(&e.to_string());
    let msg = msg.trim_end();
    if msg.lines().all(|l| l.chars().count() <= ECHO_MAX_CHARS) {
        return Error::input(file, msg.replace("TOML parse error", "TOML error"));
    }
    // A long line (garbage, a minified table): the toml crate echoes it whole with a caret line
    // as wide; say where instead, with an excerpt around that place.
    let at = e.span().map_or(0, |s| s.start.min(text.len()));
    let at = (0..=at)
        .rev()
        .find(|&i| text.is_char_boundary(i))
        .unwrap_or(0);
    let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[at..].find('\n').map_or(text.len(), |i| at + i);
    let line = text[..at].matches('\n').count() + 1;
    let column = text[line_start..at].chars().count() + 1;
    Error::input(
        file,
        format!(
            "TOML error at line {line}, column {column}: {} (near {:?})",
            plain_types(e.message().trim_end()),
            excerpt_at(&text[line_start..line_end], column)
        ),
    )
}

/// serde's words for Rust types in a message ("expected usize") as a problem file's reader says
/// them ("expected a whole number >= 0").
pub(crate) fn plain_types(msg: &str) -> String {
    [
        ("expected usize", "expected a whole number >= 0"),
        ("expected u64", "expected a whole number >= 0"),
        ("expected i64", "expected a whole number"),
        ("expected f64", "expected a number"),
    ]
    .iter()
    .fold(msg.to_string(), |m, (a, b)| m.replace(a, b))
}
