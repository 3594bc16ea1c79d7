//! The problem file's `[ensemble]` section checked into an [`EnsembleSpec`] (keys, types,
//! signs); the members are built from it by [`super::members`].

use crate::error::{Error, Result};
use crate::limits::check_members;
use pwc_ocean::perturb::ForecastError;

/// The keys of `[ensemble]`.
pub const ENSEMBLE_KEYS: &[&str] = &[
    "members",
    "perturb",
    "count",
    "seed",
    "currents",
    "current_error",
    "ensemble_dimension",
    "nominal",
];
const CURRENT_ERROR_KEYS: &[&str] = &[
    "std_m_s",
    "length_km",
    "time_h",
    "depth_m",
    "count",
    "seed",
    "modes",
];

/// A checked `[ensemble]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct EnsembleSpec {
    /// Explicit parameter sets (each a partial `[model]` table).
    pub members: Vec<toml::Table>,
    /// Relative half-widths of the sampled parameters.
    pub perturb: Vec<(String, f64)>,
    /// Number of sampled members.
    pub count: usize,
    pub seed: u64,
    /// Float: one member per current file (paths as written, resolved against the problem's folder).
    pub currents: Vec<String>,
    /// Float: the CF ensemble dimension of the current files (`currents`, else the `[model]`'s)
    /// whose every index is one member; None: found by name or standard_name where a file has one.
    pub ensemble_dimension: Option<String>,
    /// Float: generated forecast errors, their count and first seed.
    pub current_error: Option<(ForecastError, usize, u64)>,
    pub nominal: Option<usize>,
}

pub(super) fn number(v: &toml::Value) -> Option<f64> {
    match v {
        toml::Value::Float(f) => Some(*f),
        toml::Value::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

fn count_of(v: &toml::Value, field: &str) -> Result<usize> {
    match v {
        toml::Value::Integer(i) if *i >= 1 => Ok(*i as usize),
        _ => Err(Error::input(
            field,
            format!("must be a whole number >= 1, got {v}"),
        )),
    }
}

fn seed_of(v: &toml::Value, field: &str) -> Result<u64> {
    match v {
        toml::Value::Integer(i) if *i >= 0 => Ok(*i as u64),
        _ => Err(Error::input(
            field,
            format!("must be a whole number >= 0, got {v}"),
        )),
    }
}

impl EnsembleSpec {
    /// Checks an `[ensemble]` table (keys, types, signs); the members are built later by
    /// [`members`](super::members) (they need the model).
    pub fn parse(t: &toml::Table) -> Result<EnsembleSpec> {
        crate::problem::check_keys(t, "ensemble", ENSEMBLE_KEYS)?;
        let members = match t.get("members") {
            None => vec![],
            Some(toml::Value::Array(a)) => {
                if a.is_empty() {
                    return Err(Error::input(
                        "ensemble.members",
                        "is empty: give parameter sets, e.g. members = [ { m = 130.0 } ], or leave the key out",
                    ));
                }
                a.iter()
                    .enumerate()
                    .map(|(i, v)| match v {
                        toml::Value::Table(m) => Ok(m.clone()),
                        _ => Err(Error::input(
                            format!("ensemble.members[{i}]"),
                            "must be a table of parameters, e.g. { m = 130.0 }",
                        )),
                    })
                    .collect::<Result<Vec<_>>>()?
            }
            Some(_) => {
                return Err(Error::input(
                    "ensemble.members",
                    "must be an array of parameter tables, e.g. [ { m = 130.0 }, { dq = 90.0 } ]",
                ))
            }
        };
        let perturb = match t.get("perturb") {
            None => vec![],
            Some(toml::Value::Table(p)) => p
                .iter()
                .map(|(k, v)| match number(v) {
                    Some(r) if r.is_finite() && r >= 0.0 => Ok((k.clone(), r)),
                    _ => Err(Error::input(
                        format!("ensemble.perturb.{k}"),
                        format!("must be a relative half-width >= 0 (0.1 = +-10 %), got {v}"),
                    )),
                })
                .collect::<Result<Vec<_>>>()?,
            Some(_) => {
                return Err(Error::input(
                    "ensemble.perturb",
                    "must be a table of relative half-widths, e.g. { m = 0.1, dq = 0.1 }",
                ))
            }
        };
        let count = match t.get("count") {
            None => 16,
            Some(v) => count_of(v, "ensemble.count")?,
        };
        if !perturb.is_empty() {
            // With the nominal member.
            check_members(count + 1, None, "ensemble.count")?;
        }
        if t.contains_key("count") && perturb.is_empty() {
            return Err(Error::input(
                "ensemble.count",
                "samples perturbed parameters: give perturb = { name = rel, ... } with it",
            ));
        }
        let seed = match t.get("seed") {
            None => 1,
            Some(v) => seed_of(v, "ensemble.seed")?,
        };
        let currents = match t.get("currents") {
            None => vec![],
            Some(toml::Value::Array(a)) if !a.is_empty() => a
                .iter()
                .enumerate()
                .map(|(i, v)| match v {
                    toml::Value::String(s) => Ok(s.clone()),
                    _ => Err(Error::input(
                        format!("ensemble.currents[{i}]"),
                        "must be a file name (string)",
                    )),
                })
                .collect::<Result<Vec<_>>>()?,
            Some(_) => {
                return Err(Error::input(
                    "ensemble.currents",
                    "must be a non-empty array of current files, e.g. [\"a.nc\", \"b.nc\"]",
                ))
            }
        };
        let current_error = match t.get("current_error") {
            None => None,
            Some(toml::Value::Table(c)) => {
                crate::problem::check_keys(c, "ensemble.current_error", CURRENT_ERROR_KEYS)?;
                let get = |k: &str, default: Option<f64>| -> Result<f64> {
                    match c.get(k) {
                        None => default.ok_or_else(|| {
                            Error::input(
                                format!("ensemble.current_error.{k}"),
                                "missing (give std_m_s, length_km and time_h)",
                            )
                        }),
                        Some(v) => number(v).ok_or_else(|| {
                            Error::input(
                                format!("ensemble.current_error.{k}"),
                                format!("must be a number, got {v}"),
                            )
                        }),
                    }
                };
                let e = ForecastError {
                    std_m_s: get("std_m_s", None)?,
                    length_m: get("length_km", None)? * 1e3,
                    time_s: get("time_h", None)? * 3600.0,
                    depth_m: get("depth_m", Some(300.0))?,
                    modes: match c.get("modes") {
                        None => 64,
                        Some(v) => count_of(v, "ensemble.current_error.modes")?,
                    },
                };
                e.check()?;
                let n = match c.get("count") {
                    None => 16,
                    Some(v) => count_of(v, "ensemble.current_error.count")?,
                };
                check_members(n + 1, None, "ensemble.current_error.count")?;
                let s = match c.get("seed") {
                    None => seed,
                    Some(v) => seed_of(v, "ensemble.current_error.seed")?,
                };
                Some((e, n, s))
            }
            Some(_) => {
                return Err(Error::input(
                    "ensemble.current_error",
                    "must be a table, e.g. { std_m_s = 0.05, length_km = 20, time_h = 24, count = 16, seed = 1 }",
                ))
            }
        };
        let ensemble_dimension = match t.get("ensemble_dimension") {
            None => None,
            Some(toml::Value::String(d)) if !d.trim().is_empty() => Some(d.trim().to_string()),
            Some(v) => {
                return Err(Error::input(
                    "ensemble.ensemble_dimension",
                    format!("must be the name of the files' ensemble dimension, e.g. \"realization\", got {v}"),
                ))
            }
        };
        let nominal = match t.get("nominal") {
            None => None,
            Some(toml::Value::Integer(i)) if *i >= 0 => Some(*i as usize),
            Some(v) => {
                return Err(Error::input(
                    "ensemble.nominal",
                    format!("must be a member index >= 0, got {v}"),
                ))
            }
        };
        if members.is_empty()
            && perturb.is_empty()
            && currents.is_empty()
            && ensemble_dimension.is_none()
            && current_error.is_none()
        {
            return Err(Error::input(
                "ensemble",
                "has no members: give members = [...], perturb = {...} with count, currents = [...] (float), ensemble_dimension = \"realization\" (float, a CF ensemble file) or current_error = {...} (float)",
            ));
        }
        // Every source together (the members of an ensemble dimension are counted when its
        // file is read: they are bounded by its size).
        let sampled = if perturb.is_empty() { 0 } else { count };
        let generated = current_error.as_ref().map_or(0, |c| c.1);
        // Without `currents` the [model] as written is a member too (the nominal one).
        let as_written = usize::from(currents.is_empty());
        check_members(
            as_written + members.len() + sampled + currents.len() + generated,
            None,
            "ensemble",
        )?;
        Ok(EnsembleSpec {
            members,
            perturb,
            count,
            seed,
            currents,
            ensemble_dimension,
            current_error,
            nominal,
        })
    }
}
