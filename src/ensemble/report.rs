//! The report's `ensemble` block: per member its final state, error and (float) final position
//! and miss, the statistics over the members, and the nominal schedule's figures beside them.
//! For the float also each member's `min_clearance_m` (the least sea-floor depth minus the
//! float's depth along that member's track, m) and the block's `min_clearance_m`, the least over
//! the members. A schedule that could not be flown on a member (the nominal member's schedule
//! below another member's sea floor) marks that member `stranded` (the message says where and
//! when) and lists it in `stranded_members`; its error counts as +inf (null in JSON).

use super::{Evaluation, Member, MemberInfo, Objective, Stats};
use crate::error::Result;
use crate::models::AnyModel;
use crate::problem::{Problem, TargetSpec};
use crate::system::System;
use serde_json::{json, Map, Value};

/// Per member: its figures under one schedule (final state and error, for the float the final
/// position and the miss to the goal).
fn member_rows(
    p: &Problem,
    members: &[Member<AnyModel>],
    infos: &[MemberInfo],
    ev: &Evaluation,
) -> Result<(Vec<Value>, Vec<f64>, Option<f64>)> {
    let goal = p.goal.as_ref().map(|g| [g[0], g[1]]);
    let mut rows = vec![];
    let mut errors = vec![];
    let mut least: Option<f64> = None;
    let names: Vec<String> = members
        .first()
        .map(|mb| mb.model.controls().into_iter().map(|q| q.name).collect())
        .unwrap_or_default();
    let u = ev.pwc.to_signal(&names);
    for ((mb, info), o) in members.iter().zip(infos).zip(&ev.members) {
        let mut row = Map::new();
        row.insert("label".into(), json!(o.label));
        for (k, v) in &info.info {
            row.insert(k.clone(), v.clone());
        }
        row.insert("final_state".into(), json!(o.final_state));
        row.insert("final_error_norm".into(), json!(o.final_error_norm));
        if let Some(why) = &o.stranded {
            // Not flown to the end: no final position, miss or clearance; the error is +inf
            // in the statistics (null in JSON).
            row.insert("stranded".into(), json!(why));
            rows.push(Value::Object(row));
            errors.push(f64::INFINITY);
            continue;
        }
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
        if let Some(c) = mb.model.min_clearance_m(&u, &o.trajectory) {
            let c = c?;
            row.insert("min_clearance_m".into(), json!(c));
            least = Some(least.map_or(c, |l: f64| l.min(c)));
        }
        rows.push(Value::Object(row));
        errors.push(err);
    }
    Ok((rows, errors, least))
}

/// The statistics' keys; `stranded_members` (indices) where the schedule could not be flown on
/// some members, whose errors count as +inf (null in JSON: worst, mean, ...).
fn stats_json(s: &Stats, members: &[Member<AnyModel>], ev: &Evaluation) -> Map<String, Value> {
    let mut m = Map::new();
    let stranded: Vec<usize> = (0..ev.members.len())
        .filter(|&i| ev.members[i].stranded.is_some())
        .collect();
    if !stranded.is_empty() {
        m.insert("stranded_members".into(), json!(stranded));
    }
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
    let (rows, e, least) = member_rows(p, members, infos, robust)?;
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
    if let Some(c) = least {
        block.insert("min_clearance_m".into(), json!(c));
    }
    block.extend(stats_json(&rs, members, robust));
    let mut ns_out = None;
    if let Some((nev, nominal_index)) = nominal {
        let (nrows, ne, nleast) = member_rows(p, members, infos, nev)?;
        let ns = Stats::of(&ne, objective);
        let mut nb = Map::new();
        nb.insert("member".into(), json!(nominal_index));
        nb.insert("label".into(), json!(members[nominal_index].label));
        nb.insert("switching_times_s".into(), json!(nev.pwc.switching_times));
        nb.insert("values".into(), json!(nev.pwc.values));
        nb.insert("members".into(), Value::Array(nrows));
        if let Some(c) = nleast {
            nb.insert("min_clearance_m".into(), json!(c));
        }
        nb.extend(stats_json(&ns, members, nev));
        block.insert("nominal".into(), Value::Object(nb));
        block.insert(
            "worst_error_reduction".into(),
            json!(ns.worst_error - rs.worst_error),
        );
        ns_out = Some(ns);
    }
    Ok((Value::Object(block), rs, ns_out))
}
