//! `[objective]`: the final-state weights, the norm of the bounds, what the NLP aims at (`target`)
//! and the ensemble objective (`ensemble`, `cvar_level`) with its `[ensemble]` section.

use super::fields::check_finite;
use super::model::Names;
use super::read::RawObjective;
use super::{check_len, did_you_mean};
use crate::error::{Error, Result};

/// `objective.tolerance`: a positive final-error norm, not for the float (its tolerance is
/// `problem.tolerance_m`, in metres).
pub(super) fn objective_tolerance(t: Option<f64>, kind: &str) -> Result<Option<f64>> {
    match t {
        Some(_) if kind == "float" => Err(Error::input(
            "objective.tolerance",
            "the float's tolerance is problem.tolerance_m (metres around the goal): set that instead",
        )),
        Some(t) if !(t.is_finite() && t > 0.0) => Err(Error::input(
            "objective.tolerance",
            format!("must be a positive final-error norm (state units), got {t}"),
        )),
        t => Ok(t),
    }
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

/// `[objective]`: the final-state weights (default all ones) and the norm of the bounds.
pub(super) fn objective(o: RawObjective, names: &Names) -> Result<(Vec<f64>, NormKind)> {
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
pub(super) fn aims(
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
    let target = target(o, kind, has_goal, names)?;
    let (ensemble_objective, ensemble) = ensemble_aims(o, table)?;
    Ok((target, ensemble_objective, ensemble))
}

/// `[objective] target`: the reference's final state, the float's goal or a state vector.
fn target(o: &RawObjective, kind: &str, has_goal: bool, names: &Names) -> Result<TargetSpec> {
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
    Ok(target)
}

/// `[objective] ensemble` and `cvar_level`, and the `[ensemble]` section they need.
fn ensemble_aims(
    o: &RawObjective,
    table: &toml::Table,
) -> Result<(
    crate::ensemble::Objective,
    Option<crate::ensemble::EnsembleSpec>,
)> {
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

    Ok((ensemble_objective, ensemble))
}
