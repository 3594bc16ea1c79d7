//! `switchings = "auto"` (`--switchings auto`): the fewest switchings whose result meets the
//! problem's tolerance. The float measures the miss to its goal (m) against
//! `problem.tolerance_m`; other models the final-error norm (Euclidean, unweighted, as the
//! report's `final_error_norm`) against `[objective] tolerance`. The counts 0, 1, 2, ... up to a
//! cap ([`auto_cap`]) are solved by [`crate::optimize::sweep_until`], a few at a time in
//! parallel, each exactly as `pwc sweep` would solve it, stopping at the first count that meets
//! the tolerance. No count meeting it is a result, not an error: the best count's solution with
//! `meets: false` in the table.

use super::{blame, reference_of, report_of, settings_of, Solved};
use crate::error::{Error, Result};
use crate::optimize::{self, Progress, PwcProblem, Solution};
use crate::problem::{Problem, TargetSpec};
use serde_json::{json, Value};

/// The largest count `auto` tries (fewer when the minimum dwell or the reference allows fewer).
pub const AUTO_MAX_SWITCHINGS: usize = 24;

/// What a count's solution is measured by: the report key and the tolerance it must meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AutoCriterion {
    /// `"miss_m"` (the float, m) or `"final_error_norm"` (state units).
    pub key: &'static str,
    pub tolerance: f64,
}

/// The criterion of `p`, or the error naming the missing tolerance.
pub fn auto_criterion(p: &Problem) -> Result<AutoCriterion> {
    if let Some(t) = p.kind.auto_tolerance_m(p) {
        return Ok(AutoCriterion {
            key: "miss_m",
            tolerance: t?,
        });
    }
    match p.tolerance {
        Some(t) => Ok(AutoCriterion {
            key: "final_error_norm",
            tolerance: t,
        }),
        None => Err(Error::input(
            "objective.tolerance",
            "switchings = \"auto\" needs the final-error norm to meet: give [objective] tolerance = 0.01 (state units), or a count: switchings = N",
        )),
    }
}

/// A solution's figure for the criterion (m or state units).
fn measure(p: &Problem, c: &AutoCriterion, sol: &Solution) -> Result<f64> {
    match (c.key, p.kind.goal_miss_m(p, sol)) {
        ("miss_m", Some(m)) => m,
        _ => Ok(sol.final_error_norm),
    }
}

/// The largest count tried: [`AUTO_MAX_SWITCHINGS`], no more pieces than the minimum dwell
/// fits in the horizon, and, when the NLP aims at the reference's final state, no more than the
/// reference's own switchings (with as many the reference itself is a candidate).
pub fn auto_cap(p: &Problem, reference_switchings: usize) -> usize {
    let mut cap = AUTO_MAX_SWITCHINGS;
    if p.min_dwell_s > 0.0 {
        let pieces = (p.horizon_s / p.min_dwell_s + 1e-9).floor() as usize;
        cap = cap.min(pieces.saturating_sub(1));
    }
    if p.target == TargetSpec::Reference {
        cap = cap.min(reference_switchings.max(1));
    }
    cap
}

/// One row of the `switchings_auto` table.
fn row(c: &AutoCriterion, s: usize, r: &Result<f64>) -> Value {
    match r {
        Ok(v) => json!({"switchings": s, c.key: v, "meets": *v <= c.tolerance}),
        Err(e) => json!({"switchings": s, "error": e.to_string(), "meets": false}),
    }
}

/// `pwc solve` with `switchings = "auto"`: the sweep upward, the returned solution that of the
/// first count meeting the tolerance (else of the count that came closest), its report with
/// `switchings_auto` (the table), `switchings_auto_tolerance`, `switchings_auto_met` and
/// `switchings_auto_note` (one line: the count found, or how close the best came).
pub fn solve_auto(
    p: &Problem,
    log: &dyn Fn(&str),
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<Solved> {
    let c = auto_criterion(p)?;
    let (p, reference) = reference_of(p, log)?;
    let cap = auto_cap(&p, reference.signal.switchings(&p.lower, &p.upper).len());
    let problem = super::pwc_problem(&p, reference.signal.clone(), 0)?;
    problem.validate(&p.model)?;
    if let Some(warning) = super::work_warning(&p, reference.signal.values.len(), Some(cap))? {
        log(&format!("warning: {warning}"));
    }
    let settings = settings_of(&p);
    let meets = |sol: &Solution| measure(&p, &c, sol).is_ok_and(|v| v <= c.tolerance);
    let counts: Vec<usize> = (0..=cap).collect();
    let results =
        optimize::sweep_until(&p.model, &problem, &counts, 0, &settings, &meets, progress);
    let figures: Vec<(usize, Result<f64>)> = results
        .iter()
        .map(|(s, r)| {
            let v = r
                .as_ref()
                .map_err(|e| blame(&p, e.clone()))
                .and_then(|sol| measure(&p, &c, sol));
            (*s, v)
        })
        .collect();
    let table: Vec<Value> = figures.iter().map(|(s, v)| row(&c, *s, v)).collect();
    let met = figures
        .last()
        .is_some_and(|(_, v)| v.as_ref().is_ok_and(|v| *v <= c.tolerance));
    // The first count that meets (the last one solved), else the closest.
    let chosen = if met {
        figures.len() - 1
    } else {
        match (0..figures.len())
            .filter(|&i| figures[i].1.is_ok())
            .min_by(|&a, &b| {
                let (x, y) = (&figures[a].1, &figures[b].1);
                x.as_ref().unwrap().total_cmp(y.as_ref().unwrap())
            }) {
            Some(i) => i,
            None => {
                let e = results.into_iter().find_map(|(_, r)| r.err());
                return Err(blame(
                    &p,
                    e.unwrap_or_else(|| Error::Solve("no switching count was solved".into())),
                ));
            }
        }
    };
    let (sigma, solution) = results.into_iter().nth(chosen).expect("a count");
    let solution = solution.expect("a measured count was solved");
    let value = *figures[chosen].1.as_ref().expect("measured");
    let note = if met {
        format!(
            "auto: sigma = {sigma} is the fewest switchings that meet the tolerance ({} {value:.4e} <= {:.4e})",
            c.key, c.tolerance
        )
    } else {
        format!(
            "auto: no count of switchings up to {cap} meets the tolerance {:.4e}; the closest, sigma = {sigma}, has {} {value:.4e}",
            c.tolerance, c.key
        )
    };
    log(&note);
    let pwc_problem = PwcProblem { sigma, ..problem };
    let mut report = report_of(&p, &reference, &pwc_problem, &solution)?;
    report.extra.insert("switchings_auto".into(), json!(table));
    report.extra.insert(
        "switchings_auto_tolerance".into(),
        json!({"key": c.key, "tolerance": c.tolerance, "max_switchings": cap}),
    );
    report
        .extra
        .insert("switchings_auto_met".into(), json!(met));
    report
        .extra
        .insert("switchings_auto_note".into(), json!(note));
    Ok(Solved {
        problem: p,
        reference,
        pwc_problem,
        solution,
        report,
        ensemble: None,
    })
}
