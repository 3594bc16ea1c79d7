//! `[reference]`: where the reference control u* comes from (a CSV file, rows in the file, a
//! time-optimal solve, the float's planner), checked; and the reference computed or read.

use super::fields::check_finite;
use super::model::Names;
use super::read::{RawReference, RawRow};
use super::{check_len, did_you_mean, Problem};
use crate::error::{Error, Result};
use crate::signal::Signal;
use std::path::{Path, PathBuf};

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

/// `[reference]`: a CSV file, a time-optimal solve or the planner.
pub(super) fn reference_spec(r: RawReference, dir: &Path, names: &Names) -> Result<ReferenceSpec> {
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
pub(super) fn inline_reference(r: RawReference) -> Result<ReferenceSpec> {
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

impl Problem {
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

/// Computed references: one of the kind's own (the float's `planner`:
/// [`crate::kinds::ModelKind::reference`]), or `kind = "time-optimal"` (any model;
/// `problem.horizon` is the first guess of the minimum time T*, which becomes the horizon; the
/// model's control box is used; the target defaults to the kind's, e.g. ODIN's paper target).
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

/// The report keys of a time-optimal reference `r` (docs/report.md) whose trajectory, as the
/// report integrates it (the solve's `step_s` grid), ends at `final_state`:
/// `reference_target_miss` is that end's distance from the target (state units, unweighted),
/// `reference_target_miss_construction` the time-optimal solve's own, on its finer grid.
pub fn time_optimal_keys(
    r: &crate::reference::TimeOptimal,
    final_state: &[f64],
) -> serde_json::Map<String, serde_json::Value> {
    use serde_json::json;
    let miss = r.miss_of(final_state);
    let mut keys = serde_json::Map::new();
    keys.insert("reference_time_optimal_s".into(), json!(r.t_min_s));
    keys.insert(
        "reference_time_optimal_lower_bound_s".into(),
        json!(r.lower_bound_s),
    );
    keys.insert("reference_target".into(), json!(r.target));
    keys.insert("reference_target_miss".into(), json!(miss));
    keys.insert("reference_target_miss_construction".into(), json!(r.miss));
    keys
}

/// `[reference] kind = "time-optimal"`: the minimum-time control to the target (the file's or the
/// kind's default), with `reference_time_optimal_s` and friends as report keys.
fn time_optimal_reference(
    p: &Problem,
    target: Option<&[f64]>,
    progress: &dyn Fn(&str),
) -> Result<Reference> {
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
    // The search gives up beyond 10 times the first guess (at least the library's 1000 s).
    let defaults = crate::reference::TimeOptimalSettings::default();
    let t_cap_s = defaults.t_cap_s.max(10.0 * p.horizon_s);
    if !t_cap_s.is_finite() {
        return Err(Error::input(
            "problem.horizon",
            format!(
                "with a time-optimal reference it is the first guess of the minimum time, and the search ends at 10 times it, which overflows: give a smaller guess (s), got {:e}",
                p.horizon_s
            ),
        ));
    }
    let settings = crate::reference::TimeOptimalSettings {
        t_guess_s: p.horizon_s,
        t_cap_s,
        ..defaults
    };
    let r = crate::reference::time_optimal(&p.model, &p.x0, &target, &settings, progress)?;
    // The miss on the solve's grid replaces this one once the reference is integrated there
    // (crate::run::reference_of).
    let extra = time_optimal_keys(&r, &r.final_state);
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
