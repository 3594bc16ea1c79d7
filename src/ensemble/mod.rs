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
use pwc_ocean::perturb::Perturbed;
use serde_json::{json, Map, Value};

mod params;
mod report;
mod spec;
pub use params::{get_parameter, set_parameter};
pub use report::report_block;
use spec::number;
pub use spec::{EnsembleSpec, ENSEMBLE_KEYS};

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
    let sources = current_sources(p, spec)?;
    if !sources.is_empty() {
        for src in sources {
            let m = build_model(kind, &src.table, &p.dir, start_time)
                .map_err(|e| remap(e, &src.field))?;
            out.push((src.label, m, src.info));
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

/// One float member's current source: its `[model]` table, label, report info and the field
/// its errors are named by.
struct CurrentSource {
    table: toml::Table,
    label: String,
    info: Map<String, Value>,
    field: String,
}

/// The float's current sources: each file of `ensemble.currents` (or, with only
/// `ensemble_dimension`, the [model]'s currents), one member per file, and one per index of
/// its CF ensemble dimension where it has one (`ensemble_dimension`, else found by name).
fn current_sources(p: &Problem, spec: &EnsembleSpec) -> Result<Vec<CurrentSource>> {
    let dim = spec.ensemble_dimension.as_deref();
    let files: Vec<(toml::Value, String)> = if !spec.currents.is_empty() {
        spec.currents
            .iter()
            .enumerate()
            .map(|(i, c)| {
                (
                    toml::Value::from(c.clone()),
                    format!("ensemble.currents[{i}]"),
                )
            })
            .collect()
    } else if dim.is_some() {
        match p.model_table.get("currents") {
            Some(c) => vec![(c.clone(), "ensemble.ensemble_dimension".to_string())],
            None => {
                return Err(Error::input(
                    "ensemble.ensemble_dimension",
                    "takes its members from a CF ensemble file: set model.currents = \"<file>.nc\" (or ensemble.currents = [\"<file>.nc\"])",
                ))
            }
        }
    } else {
        return Ok(vec![]);
    };
    if p.model_kind != "float" {
        return Err(Error::input(
            &files[0].1,
            format!(
                "one member per current source is for kind = \"float\", the model is \"{}\"",
                p.model_kind
            ),
        ));
    }
    let mut names = pwc_ocean::currents::VariableNames::default();
    for (k, slot) in [("u", &mut names.u), ("v", &mut names.v)] {
        *slot = p
            .model_table
            .get(k)
            .and_then(|v| v.as_str())
            .map(String::from);
    }
    let mut out = vec![];
    for (c, field) in files {
        let specs: Vec<String> = match &c {
            toml::Value::String(s) => vec![s.clone()],
            toml::Value::Array(a) => a
                .iter()
                .filter_map(|v| v.as_str().map(String::from))
                .collect(),
            _ => vec![],
        };
        let mut table = p.model_table.clone();
        table.insert("currents".into(), c.clone());
        if let Some(b) = specs.first().and_then(|s| crate::assets::builtin(s)) {
            let (path, _) = b.map_err(|e| remap(e, &field))?;
            let name = path.rsplit('/').next().unwrap_or(path).to_string();
            let mut info = Map::new();
            info.insert("currents".into(), json!(name));
            out.push(CurrentSource {
                table,
                label: format!("currents: {name}"),
                info,
                field,
            });
            continue;
        }
        let paths =
            pwc_ocean::currents::expand_paths(&specs, &p.dir).map_err(|e| remap(e, &field))?;
        let first = paths
            .first()
            .ok_or_else(|| Error::input(&field, "names no file"))?;
        let name = first
            .file_name()
            .map(|s| s.to_string_lossy().to_string())
            .unwrap_or_else(|| first.display().to_string());
        let members = pwc_ocean::currents::OceanModel::ensemble_members(first, &names, dim)
            .map_err(|e| match e {
                Error::Input { field: f, message } if f == "ensemble_dimension" => {
                    Error::input("ensemble.ensemble_dimension", message)
                }
                e => remap(e, &field),
            })?;
        let mut info = Map::new();
        info.insert("currents".into(), json!(name));
        match members {
            None => out.push(CurrentSource {
                table,
                label: format!("currents: {name}"),
                info,
                field,
            }),
            Some((d, n)) => {
                // Refused before one member of the file is read.
                crate::limits::check_members(out.len() + n, None, "ensemble.ensemble_dimension")?;
                for k in 0..n {
                    let mut t = table.clone();
                    t.insert("ensemble_dimension".into(), d.clone().into());
                    t.insert("realization".into(), (k as i64).into());
                    let mut info = info.clone();
                    info.insert("ensemble_dimension".into(), json!(d));
                    info.insert("realization".into(), json!(k));
                    out.push(CurrentSource {
                        table: t,
                        label: format!("currents: {name} {d} {k}"),
                        info,
                        field: format!("{field} ({d} {k})"),
                    });
                }
            }
        }
    }
    Ok(out)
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
