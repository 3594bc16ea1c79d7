//! The known keys of a problem file and the "did you mean" hints for unknown ones: the top-level
//! sections, each section's keys, the `[model]` table and its `kind`.

use crate::error::{Error, Result};
use crate::kinds::Registry;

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
const OBJECTIVE_KEYS: &[&str] = &[
    "weights",
    "norm",
    "target",
    "ensemble",
    "cvar_level",
    "tolerance",
];
const SOLVER_KEYS: &[&str] = &[
    "step_s",
    "starts",
    "max_iter",
    "seed",
    "bound_full_matrix",
    "bound_tube_pieces",
    "step_qp",
];

/// Checks the top-level keys and the sections' keys; returns the `[model]` table.
pub(super) fn check_sections(table: &toml::Table) -> Result<toml::Table> {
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
pub(super) fn kind_name(model_table: &toml::Table, registry: &Registry) -> Result<String> {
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
