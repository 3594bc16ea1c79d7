//! The problem file's `[ensemble]` and the report's `ensemble` block (issue 12; the keys are
//! `specs/interface.md`'s Additions). The method is [`pwc_core::ensemble`]; this module builds
//! its members from a problem file:
//!
//! - the nominal member: the `[model]` as written (unless `currents = [...]` lists the sources);
//! - `members = [ { m = 130.0 }, { m = 118.0, dq = 90.0 } ]`: explicit parameter sets, each the
//!   `[model]` table with those parameters replaced (any model kind: ODIN's parameters by name,
//!   `g_over_l` of the pendulum, `a[0][1]` of a linear model, an expression model's `params`
//!   by name or `params.k`);
//! - `perturb = { m = 0.1, dq = 0.1 }`, `count`, `seed`: `count` members whose parameters are
//!   the nominal ones times (1 + rel (2 s - 1)), s from a seeded Latin hypercube
//!   ([`pwc_core::ensemble::latin_hypercube`]): uniform within +-rel;
//! - float: `currents = ["a.nc", "b.nc"]`: one member per current source (each file's own grid;
//!   every member's start and goal are placed on its grid, its errors in metres);
//! - float: `current_error = { std_m_s, length_km, time_h, depth_m, count, seed }`: `count`
//!   members over the nominal currents plus generated forecast errors
//!   ([`pwc_ocean::perturb`]: the stated covariance model, one seed per member);
//! - `nominal = k`: the member whose schedule alone is the comparison (default 0).
//!
//! Every member is built by the same [`crate::problem::build_model`] as the nominal model, so
//! every model kind gets parameter ensembles for free. The core's API is re-exported here, so
//! `pwc::ensemble` is the one place for both.

pub use pwc_core::ensemble::*;

use crate::error::{Error, Result};
use crate::models::AnyModel;
use crate::problem::{build_model, Problem, TargetSpec};
use pwc_ocean::perturb::{ForecastError, Perturbed};
use serde_json::{json, Map, Value};

/// The keys of `[ensemble]`.
pub const ENSEMBLE_KEYS: &[&str] = &[
    "members",
    "perturb",
    "count",
    "seed",
    "currents",
    "current_error",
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
    /// Float: generated forecast errors, their count and first seed.
    pub current_error: Option<(ForecastError, usize, u64)>,
    pub nominal: Option<usize>,
}

fn number(v: &toml::Value) -> Option<f64> {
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
    /// [`members`] (they need the model).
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
            && current_error.is_none()
        {
            return Err(Error::input(
                "ensemble",
                "has no members: give members = [...], perturb = {...} with count, currents = [...] (float) or current_error = {...} (float)",
            ));
        }
        Ok(EnsembleSpec {
            members,
            perturb,
            count,
            seed,
            currents,
            current_error,
            nominal,
        })
    }
}

/// The parameter defaults of a model kind that a `[model]` table may leave out.
fn kind_defaults(kind: &str) -> toml::Table {
    match kind {
        "odin" => {
            toml::Table::try_from(crate::models::odin::OdinParams::default()).unwrap_or_default()
        }
        "pendulum" => {
            let d = crate::models::Pendulum::default();
            let mut t = toml::Table::new();
            t.insert("g_over_l".into(), d.g_over_l.into());
            t.insert("damping".into(), d.damping.into());
            t.insert("umax".into(), d.umax.into());
            t
        }
        _ => toml::Table::new(),
    }
}

/// A parameter's path in a `[model]` table: `name`, `name[i]`, `name[i][j]`, `params.name`
/// (for expression models a bare `name` that is not a top-level key means `params.name`).
fn param_path(table: &toml::Table, kind: &str, key: &str) -> (Vec<String>, Vec<usize>) {
    let (head, idx) = match key.find('[') {
        Some(k) => (&key[..k], &key[k..]),
        None => (key, ""),
    };
    let mut path: Vec<String> = head.split('.').map(|s| s.to_string()).collect();
    if kind == "expr" && path.len() == 1 && !table.contains_key(&path[0]) {
        path.insert(0, "params".into());
    }
    let indices = idx
        .split(['[', ']'])
        .filter(|s| !s.is_empty())
        .filter_map(|s| s.trim().parse().ok())
        .collect();
    (path, indices)
}

fn lookup_mut<'a>(
    t: &'a mut toml::Table,
    path: &[String],
    indices: &[usize],
) -> Option<&'a mut toml::Value> {
    let (last, dirs) = path.split_last()?;
    let mut cur = t;
    for d in dirs {
        cur = cur.get_mut(d)?.as_table_mut()?;
    }
    let mut v = cur.get_mut(last)?;
    for &i in indices {
        v = v.as_array_mut()?.get_mut(i)?;
    }
    Some(v)
}

/// The numeric parameters of a `[model]` table (with the kind's defaults) by name, for messages.
fn parameter_names(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
    for (k, v) in t {
        match v {
            toml::Value::Float(_) | toml::Value::Integer(_) => out.push(format!("{prefix}{k}")),
            toml::Value::Table(s) => parameter_names(s, &format!("{prefix}{k}."), out),
            toml::Value::Array(a) if a.iter().any(|x| x.is_array() || number(x).is_some()) => {
                out.push(format!("{prefix}{k}[..]"))
            }
            _ => {}
        }
    }
}

/// `table` (a `[model]` table) with parameter `key` set to `value` (f64); Err names `field`.
pub fn set_parameter(
    table: &mut toml::Table,
    kind: &str,
    key: &str,
    value: f64,
    field: &str,
) -> Result<()> {
    let mut full = kind_defaults(kind);
    for (k, v) in table.iter() {
        full.insert(k.clone(), v.clone());
    }
    let (path, indices) = param_path(&full, kind, key);
    let is_num = lookup_mut(&mut full, &path, &indices)
        .map(|v| number(v).is_some())
        .unwrap_or(false);
    if !is_num || key == "kind" {
        let mut names = vec![];
        parameter_names(&full, "", &mut names);
        return Err(Error::input(
            field,
            format!(
                "'{key}' is not a numeric parameter of kind = \"{kind}\"; parameters: {}",
                if names.is_empty() {
                    "none".to_string()
                } else {
                    names.join(", ")
                }
            ),
        ));
    }
    *lookup_mut(&mut full, &path, &indices).expect("checked above") = toml::Value::Float(value);
    // Keep the defaults out of the table unless changed (the model's own checks name them).
    let top = &path[0];
    table.insert(top.clone(), full[top].clone());
    Ok(())
}

/// The value of numeric parameter `key` of a `[model]` table (or its kind's default).
pub fn get_parameter(table: &toml::Table, kind: &str, key: &str, field: &str) -> Result<f64> {
    set_parameter(&mut table.clone(), kind, key, 0.0, field)?;
    let mut full = kind_defaults(kind);
    full.extend(table.clone());
    let (path, indices) = param_path(&full, kind, key);
    Ok(lookup_mut(&mut full, &path, &indices)
        .and_then(|v| number(v))
        .expect("checked by set_parameter"))
}

/// Field prefix for the model errors of one member.
fn remap(e: Error, field: &str) -> Error {
    match e {
        Error::Input { field: f, message } => Error::input(format!("{field} ({f})"), message),
        e => e,
    }
}

/// A member as the report describes it.
#[derive(Debug, Clone)]
pub struct MemberInfo {
    /// "params" (the parameters changed), "currents" (the file name) or "current_error".
    pub info: Map<String, Value>,
}

/// Builds the ensemble's members from the problem (its `[model]`, start, goal and target):
/// the members, what each is (for the report), and the nominal index.
pub fn members(
    p: &Problem,
    spec: &EnsembleSpec,
) -> Result<(Vec<Member<AnyModel>>, Vec<MemberInfo>, usize)> {
    let kind = p.model_kind.as_str();
    let start_time = p.start_time.as_deref();
    let mut out: Vec<(String, AnyModel, Map<String, Value>)> = vec![];
    if !spec.currents.is_empty() {
        if kind != "float" {
            return Err(Error::input(
                "ensemble.currents",
                format!(
                    "one member per current file is for kind = \"float\", the model is \"{kind}\""
                ),
            ));
        }
        for (i, c) in spec.currents.iter().enumerate() {
            let mut t = p.model_table.clone();
            t.insert("currents".into(), c.clone().into());
            let field = format!("ensemble.currents[{i}]");
            let m = build_model(kind, &t, &p.dir, start_time).map_err(|e| remap(e, &field))?;
            let name = std::path::Path::new(c)
                .file_name()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or(c.clone());
            let mut info = Map::new();
            info.insert("currents".into(), json!(name));
            out.push((format!("currents: {name}"), m, info));
        }
    } else {
        let mut info = Map::new();
        info.insert("params".into(), json!({}));
        out.push(("nominal".into(), p.model.clone(), info));
    }
    for (i, set) in spec.members.iter().enumerate() {
        let mut t = p.model_table.clone();
        let mut params = Map::new();
        for (k, v) in set {
            let field = format!("ensemble.members[{i}].{k}");
            let x = number(v)
                .ok_or_else(|| Error::input(&field, format!("must be a number, got {v}")))?;
            set_parameter(&mut t, kind, k, x, &field)?;
            params.insert(k.clone(), json!(x));
        }
        let field = format!("ensemble.members[{i}]");
        let m = build_model(kind, &t, &p.dir, start_time).map_err(|e| remap(e, &field))?;
        let label = params
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect::<Vec<_>>()
            .join(", ");
        let mut info = Map::new();
        info.insert("params".into(), Value::Object(params));
        out.push((label, m, info));
    }
    if !spec.perturb.is_empty() {
        let base: Vec<f64> = spec
            .perturb
            .iter()
            .map(|(k, _)| get_parameter(&p.model_table, kind, k, &format!("ensemble.perturb.{k}")))
            .collect::<Result<_>>()?;
        let samples = latin_hypercube(spec.count, spec.perturb.len(), spec.seed);
        for (s, row) in samples.iter().enumerate() {
            let mut t = p.model_table.clone();
            let mut params = Map::new();
            for (d, (k, rel)) in spec.perturb.iter().enumerate() {
                let v = base[d] * (1.0 + rel * (2.0 * row[d] - 1.0));
                set_parameter(&mut t, kind, k, v, &format!("ensemble.perturb.{k}"))?;
                params.insert(k.clone(), json!(v));
            }
            let field = format!("ensemble.perturb (sample {s})");
            let m = build_model(kind, &t, &p.dir, start_time).map_err(|e| remap(e, &field))?;
            let mut info = Map::new();
            info.insert("params".into(), Value::Object(params));
            out.push((format!("sample {s}"), m, info));
        }
    }
    if let Some((err, count, seed)) = spec.current_error {
        let AnyModel::Float(f) = out[0].1.clone() else {
            return Err(Error::input(
                "ensemble.current_error",
                format!(
                    "generated current errors are for kind = \"float\", the model is \"{kind}\""
                ),
            ));
        };
        let lat0 = p.start.as_ref().map(|s| s[1]).unwrap_or(0.0);
        for k in 0..count {
            let s = seed.wrapping_add(k as u64);
            let cur = Perturbed::new(f.currents.clone(), err, s, lat0)?;
            let m = crate::models::float::Float::with_depths(
                cur,
                f.epoch_unix_s,
                f.depth_min_m,
                f.depth_max_m,
            )?
            .with_transit(f.w_max_m_s, f.start_depth_m)?
            .with_floor_clearance(f.floor_clearance_m)?;
            let mut info = Map::new();
            info.insert(
                "current_error".into(),
                json!({"seed": s, "std_m_s": err.std_m_s, "length_km": err.length_m / 1e3,
                       "time_h": err.time_s / 3600.0, "depth_m": err.depth_m}),
            );
            out.push((format!("current error {k} (seed {s})"), m.into(), info));
        }
    }
    let nominal = spec.nominal.unwrap_or(0);
    if nominal >= out.len() {
        return Err(Error::input(
            "ensemble.nominal",
            format!(
                "is member {nominal}, the ensemble has {} members (0 .. {})",
                out.len(),
                out.len() - 1
            ),
        ));
    }
    let mut members = vec![];
    let mut infos = vec![];
    for (i, (label, model, info)) in out.into_iter().enumerate() {
        let mut mb = Member::new(label, model);
        place_float_member(p, &mut mb, i)?;
        members.push(mb);
        infos.push(MemberInfo { info });
    }
    Ok((members, infos, nominal))
}

/// A float member's start and goal on its own grid, and weights in metres.
fn place_float_member(p: &Problem, mb: &mut Member<AnyModel>, i: usize) -> Result<()> {
    let who = |e: Error| {
        let label = mb.label.clone();
        match e {
            Error::Input { field, message } => {
                Error::input(field, format!("ensemble member {i} ('{label}'): {message}"))
            }
            e => e,
        }
    };
    let Some(mpu) = mb
        .model
        .metres_per_state_unit(p.start.as_ref().map(|s| [s[0], s[1]]).unwrap_or([0.0, 0.0]))
    else {
        return Ok(());
    };
    if let Some(s) = &p.start {
        if let Some(x0) = mb.model.state_of_lonlat([s[0], s[1]]) {
            mb.x0 = Some(x0.map_err(|e| who(Error::input("problem.start", e.to_string())))?);
        }
    }
    if p.target == TargetSpec::Goal {
        if let Some(g) = &p.goal {
            if let Some(t) = mb.model.state_of_lonlat([g[0], g[1]]) {
                mb.target = Some(t.map_err(|e| who(Error::input("problem.goal", e.to_string())))?);
            }
        }
    }
    mb.weights = Some(p.weights.iter().zip(mpu).map(|(w, k)| w * k).collect());
    Ok(())
}

/// Per member: its figures under one schedule (final state and error, for the float the final
/// position and the miss to the goal).
fn member_rows(
    p: &Problem,
    members: &[Member<AnyModel>],
    infos: &[MemberInfo],
    ev: &Evaluation,
) -> Result<(Vec<Value>, Vec<f64>)> {
    let goal = p.goal.as_ref().map(|g| [g[0], g[1]]);
    let mut rows = vec![];
    let mut errors = vec![];
    for ((mb, info), o) in members.iter().zip(infos).zip(&ev.members) {
        let mut row = Map::new();
        row.insert("label".into(), json!(o.label));
        for (k, v) in &info.info {
            row.insert(k.clone(), v.clone());
        }
        row.insert("final_state".into(), json!(o.final_state));
        row.insert("final_error_norm".into(), json!(o.final_error_norm));
        let mut err = o.final_error_norm;
        if let Some(ll) = mb.model.lonlat_of_state(&o.final_state) {
            row.insert("final_lonlat".into(), json!(ll?));
            if let Some(miss) = goal.and_then(|g| mb.model.miss_m(&o.final_state, g)) {
                let miss = miss?;
                row.insert("miss_m".into(), json!(miss));
                if p.target == TargetSpec::Goal {
                    err = miss;
                }
            }
        }
        rows.push(Value::Object(row));
        errors.push(err);
    }
    Ok((rows, errors))
}

fn stats_json(s: &Stats, members: &[Member<AnyModel>]) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("mean_error".into(), json!(s.mean_error));
    m.insert("rms_error".into(), json!(s.rms_error));
    m.insert("worst_error".into(), json!(s.worst_error));
    m.insert("p90_error".into(), json!(s.p90_error));
    m.insert("worst_member".into(), json!(s.worst_member));
    m.insert(
        "worst_member_label".into(),
        json!(members[s.worst_member].label),
    );
    m.insert("objective_value".into(), json!(s.objective_value));
    m
}

/// The report's `ensemble` block: the ensemble schedule's figures per member and overall, and
/// (when given) the nominal schedule's. Errors are the members' final-error norms, for the
/// float aimed at its goal the miss distances (m). Returns the block and the two statistics.
pub fn report_block(
    p: &Problem,
    members: &[Member<AnyModel>],
    infos: &[MemberInfo],
    objective: Objective,
    robust: &Evaluation,
    nominal: Option<(&Evaluation, usize)>,
) -> Result<(Value, Stats, Option<Stats>)> {
    let (rows, e) = member_rows(p, members, infos, robust)?;
    let rs = Stats::of(&e, objective);
    let mut block = Map::new();
    block.insert("objective".into(), json!(objective.label()));
    if let Objective::Cvar { level } = objective {
        block.insert("cvar_level".into(), json!(level));
    }
    block.insert("target".into(), json!(p.target.label()));
    block.insert(
        "error_unit".into(),
        json!(if p.target == TargetSpec::Goal
            && p.goal.is_some()
            && members[0].model.metres_per_state_unit([0.0, 0.0]).is_some()
        {
            "m (miss to the goal)"
        } else {
            "weighted final-error norm (state units)"
        }),
    );
    block.insert("member_count".into(), json!(members.len()));
    block.insert("members".into(), Value::Array(rows));
    block.extend(stats_json(&rs, members));
    let mut ns_out = None;
    if let Some((nev, nominal_index)) = nominal {
        let (nrows, ne) = member_rows(p, members, infos, nev)?;
        let ns = Stats::of(&ne, objective);
        let mut nb = Map::new();
        nb.insert("member".into(), json!(nominal_index));
        nb.insert("label".into(), json!(members[nominal_index].label));
        nb.insert("switching_times_s".into(), json!(nev.pwc.switching_times));
        nb.insert("values".into(), json!(nev.pwc.values));
        nb.insert("members".into(), Value::Array(nrows));
        nb.extend(stats_json(&ns, members));
        block.insert("nominal".into(), Value::Object(nb));
        block.insert(
            "worst_error_reduction".into(),
            json!(ns.worst_error - rs.worst_error),
        );
        ns_out = Some(ns);
    }
    Ok((Value::Object(block), rs, ns_out))
}
