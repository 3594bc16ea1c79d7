//! `kind = "float"`: the profiling float of the paper's Section IV.B (eqs. 21-22) in ocean-model
//! currents: `currents = "file.nc"` (CF z-level NetCDF or ROMS/CROCO native output; default:
//! the shipped MET Norway Arctic-20km file, 1-5 February 2016), or a list and/or glob of files
//! of one time series (`currents = ["day1.nc", "day2.nc"]`, `currents = "nordic_*.nc"`), the
//! ROMS grid file `grid = "grid.nc"` when the output lacks its grid, and the variable names
//! `u v time depth x y lon lat` where they are not the defaults. Its t = 0 is `problem.start_time`; its initial state may be given as
//! `problem.start = [lon, lat]`; its own reference is the planner (`[reference] kind =
//! "planner"`); its report keys are positions in lon/lat degrees and miss distances in metres;
//! its plot, the map of the tracks.

use super::{names, typed, BuildContext, ModelKind, Run};
use crate::error::{Error, Result};
use crate::integrate::Trajectory;
use crate::models::AnyModel;
use crate::ocean::{
    expand_paths, format_utc, parse_utc, CurrentField, OceanModel, OpenOptions, ReadWindow,
    VariableNames,
};
use crate::optimize::Solution;
use crate::output::OutputBatch;
use crate::planner::{derived_settings, fastest_current_m_s, plan, FloatReference, FloatScenario};
use crate::plot;
use crate::problem::{Problem, Reference, ReferenceSpec};
use pwc_ocean::float::Float as FloatModel;
use serde::Deserialize;
use serde_json::{json, Map, Value};
use std::path::Path;

/// The float kind. [`Float::with_currents_bytes`] gives one whose default currents (no
/// `model.currents` key) are a NetCDF file held in memory (the Python package's
/// `xarray.Dataset`), registered in place of the built-in kind.
#[derive(Debug, Default)]
pub struct Float {
    in_memory: Option<(std::sync::Arc<[u8]>, String)>,
}

impl Float {
    /// A float kind whose currents are the NetCDF file `bytes` (CF names; `label` names it in
    /// messages) unless `model.currents` gives a file.
    pub fn with_currents_bytes(bytes: std::sync::Arc<[u8]>, label: &str) -> Self {
        Float {
            in_memory: Some((bytes, label.to_string())),
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    #[allow(dead_code)]
    kind: String,
    currents: Option<Files>,
    grid: Option<String>,
    /// CF ensemble files: the member to read (index along the ensemble dimension, default 0).
    realization: Option<usize>,
    /// CF ensemble files: the ensemble dimension's name (default: found by name/standard_name).
    ensemble_dimension: Option<String>,
    /// Vertical speed limit (m/s) or "inf".
    w_max: Option<Speed>,
    /// Depth (m) at t = 0 with a finite w_max.
    start_depth_m: Option<f64>,
    /// Least distance (m) kept above the sea floor.
    floor_clearance_m: Option<f64>,
    #[serde(flatten)]
    names: VariableNames,
}

/// `model.w_max`: a speed (m/s) or "inf".
#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "model.w_max must be a vertical speed in m/s (e.g. 0.1) or \"inf\""
)]
enum Speed {
    MetresPerSecond(f64),
    Text(String),
}

/// `model.w_max` in m/s: infinite when absent or "inf".
fn w_max_m_s(w: &Option<Speed>) -> Result<f64> {
    match w {
        None => Ok(f64::INFINITY),
        Some(Speed::MetresPerSecond(v)) => Ok(*v),
        Some(Speed::Text(t))
            if matches!(t.trim().to_ascii_lowercase().as_str(), "inf" | "infinity") =>
        {
            Ok(f64::INFINITY)
        }
        Some(Speed::Text(t)) => Err(Error::input(
            "model.w_max",
            format!(
                "\"{t}\" is not a vertical speed: give metres per second (e.g. 0.1) or \"inf\""
            ),
        )),
    }
}

/// `model.currents`: one file (or pattern) or a list of them.
#[derive(Debug, Deserialize)]
#[serde(
    untagged,
    expecting = "model.currents must be a file name (or a pattern such as \"roms_*.nc\") or a list of them"
)]
enum Files {
    One(String),
    Many(Vec<String>),
}

/// The fastest current (m/s) the read region allows for: the region is the box of start and goal
/// widened by this speed times the horizon (ocean currents rarely exceed 1.5 m/s).
const MAX_DRIFT_SPEED_M_S: f64 = 1.5;

/// The part of the currents files the scenario can reach: [start_time, start_time + horizon] and
/// the start/goal box widened by [`MAX_DRIFT_SPEED_M_S`] x horizon (all of it when any is unknown).
fn read_window(ctx: &BuildContext) -> ReadWindow {
    let t0 = ctx.start_time.and_then(|s| parse_utc(s).ok());
    let (Some(t0), Some(h)) = (t0, ctx.horizon_s) else {
        return ReadWindow::default();
    };
    let mut w = ReadWindow {
        time_s: Some([t0, t0 + h]),
        ..ReadWindow::default()
    };
    if !ctx.positions.is_empty() {
        let r = MAX_DRIFT_SPEED_M_S * h / 111_195.0; // deg of latitude
        let (mut b0, mut b1) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for p in ctx.positions {
            b0 = [b0[0].min(p[0]), b0[1].min(p[1])];
            b1 = [b1[0].max(p[0]), b1[1].max(p[1])];
        }
        let lat_max = (b1[1].abs().max(b0[1].abs()) + r).min(89.0);
        let rl = r / lat_max.to_radians().cos();
        w.lonlat_box = Some([b0[0] - rl, b1[0] + rl, b0[1] - r, b1[1] + r]);
    }
    w
}

impl ModelKind for Float {
    fn name(&self) -> &'static str {
        "float"
    }
    fn keys(&self) -> Vec<String> {
        names(&[
            "currents",
            "grid",
            "realization",
            "ensemble_dimension",
            "u",
            "v",
            "time",
            "depth",
            "x",
            "y",
            "lon",
            "lat",
            "w_max",
            "start_depth_m",
            "floor_clearance_m",
        ])
    }
    fn build(&self, table: &toml::Table, ctx: &BuildContext) -> Result<AnyModel> {
        let raw: Raw = typed(table)?;
        let resolve = |c: &str| {
            let path = Path::new(c);
            if path.is_absolute() {
                path.to_path_buf()
            } else {
                ctx.dir.join(path)
            }
        };
        let specs = match raw.currents {
            None if raw.grid.is_some() => {
                return Err(Error::input(
                    "model.grid",
                    "a grid file needs its currents: set model.currents = \"<ROMS output>.nc\"",
                ))
            }
            None if raw.realization.is_some() || raw.ensemble_dimension.is_some() => {
                return Err(Error::input(
                    if raw.realization.is_some() { "model.realization" } else { "model.ensemble_dimension" },
                    "picks a member of a CF ensemble file: set model.currents = \"<ensemble file>.nc\"",
                ))
            }
            None => None,
            Some(Files::One(c)) => Some(vec![c]),
            Some(Files::Many(c)) => Some(c),
        };
        let currents = match specs {
            None => match &self.in_memory {
                // Read in the scenario's window, as a file is.
                Some((bytes, label)) => {
                    OceanModel::from_bytes_in(bytes, label, &raw.names, &read_window(ctx))?
                }
                None => crate::assets::arctic20_named(&raw.names)?,
            },
            Some(specs) if specs.len() == 1 && crate::assets::builtin(&specs[0]).is_some() => {
                let (name, bytes) = crate::assets::builtin(&specs[0]).expect("checked")?;
                OceanModel::from_bytes(bytes, name, &raw.names)?
            }
            Some(specs) => {
                let options = OpenOptions {
                    names: raw.names.clone(),
                    grid: raw.grid.as_deref().map(resolve),
                    window: ReadWindow {
                        member: raw.realization.unwrap_or(0),
                        ensemble_dimension: raw.ensemble_dimension.clone(),
                        ..read_window(ctx)
                    },
                };
                OceanModel::open_files(&expand_paths(&specs, ctx.dir)?, &options)?
            }
        };
        let start_time = ctx.start_time.ok_or_else(|| {
            Error::input(
                "problem.start_time",
                "missing: the float's t = 0, ISO 8601 UTC, e.g. \"2016-02-01T12:00:00Z\"",
            )
        })?;
        let epoch =
            parse_utc(start_time).map_err(|e| Error::input("problem.start_time", e.to_string()))?;
        if raw.start_depth_m.is_some() && raw.w_max.is_none() {
            return Err(Error::input(
                "model.start_depth_m",
                "only matters with a vertical speed limit: set model.w_max (m/s) too",
            ));
        }
        Ok(FloatModel::new(currents, epoch)?
            .with_transit(w_max_m_s(&raw.w_max)?, raw.start_depth_m)?
            .with_floor_clearance(raw.floor_clearance_m.unwrap_or(0.0))?
            .into())
    }
    fn initial_state(&self, model: &AnyModel, start: &[f64]) -> Option<Result<Vec<f64>>> {
        Some(match (model, start) {
            (AnyModel::Float(f), &[lon, lat]) => {
                degrees("problem.start", [lon, lat]).and_then(|ll| {
                    f.state_of_lonlat(ll)
                        .map_err(|e| Error::input("problem.start", e.to_string()))
                })
            }
            _ => Err(Error::input(
                "problem.start",
                "must be [lon, lat] in degrees",
            )),
        })
    }
    fn reference(
        &self,
        p: &Problem,
        spec: &ReferenceSpec,
        progress: &dyn Fn(&str),
    ) -> Option<Result<Reference>> {
        match spec {
            ReferenceSpec::Planner {
                decision_interval_s,
                cell_m,
            } => Some(planner_reference(
                p,
                *decision_interval_s,
                *cell_m,
                progress,
            )),
            _ => None,
        }
    }
    fn auto_tolerance_m(&self, p: &Problem) -> Option<Result<f64>> {
        Some(match (p.tolerance_m, &p.goal) {
            (_, None) => Err(Error::input(
                "problem.goal",
                "switchings = \"auto\" measures the miss to the goal: give goal = [lon, lat]",
            )),
            (None, _) => Err(Error::input(
                "problem.tolerance_m",
                "switchings = \"auto\" needs the tolerance the miss to the goal must meet, e.g. tolerance_m = 400",
            )),
            (Some(t), Some(_)) => Ok(t),
        })
    }
    fn goal_miss_m(&self, p: &Problem, sol: &Solution) -> Option<Result<f64>> {
        match (&p.model, lonlat(&p.goal)) {
            (AnyModel::Float(f), Some(g)) => Some(f.miss_m(&sol.final_state, g)),
            _ => None,
        }
    }
    fn report_keys(&self, run: &Run) -> Result<Map<String, Value>> {
        let AnyModel::Float(f) = &run.problem.model else {
            return Err(Error::Model("kind float without a float model".into()));
        };
        let p = run.problem;
        float_report_keys(
            f,
            lonlat(&p.start),
            lonlat(&p.goal),
            p.tolerance_m,
            run.reference.planner.as_ref().map(|(_, r)| r),
            run.solution,
        )
    }
    fn plots(&self, files: &mut OutputBatch, run: &Run, dir: &Path) -> Result<()> {
        let AnyModel::Float(f) = &run.problem.model else {
            return Ok(());
        };
        let p = run.problem;
        float_map(
            files,
            f,
            lonlat(&p.start),
            lonlat(&p.goal),
            p.tolerance_m
                .unwrap_or(FloatScenario::default().tolerance_m),
            run.solution,
            dir,
        )
    }
}

fn lonlat(v: &Option<Vec<f64>>) -> Option<[f64; 2]> {
    v.as_ref().map(|v| [v[0], v[1]])
}

/// `[lon, lat]` of `field` if they are degrees (lon in [-360, 360], lat in [-90, 90]): 1e308
/// went on to a message of its 309 digits, "outside the model grid".
fn degrees(field: &str, [lon, lat]: [f64; 2]) -> Result<[f64; 2]> {
    if (-360.0..=360.0).contains(&lon) && (-90.0..=90.0).contains(&lat) {
        return Ok([lon, lat]);
    }
    Err(Error::input(
        field,
        format!("[{lon:?}, {lat:?}] is not [lon, lat] in degrees (lon -360 .. 360, lat -90 .. 90)"),
    ))
}

/// The planner's reference (`[reference] kind = "planner"`): the scenario from `[problem]`
/// (start, goal, start time, horizon, tolerance), the depth box from `[control]`, the floor
/// clearance from `model.floor_clearance_m` (m, default 0), the planner's decision interval (s)
/// and cell size (m) where given, else derived from the problem ([`derived_settings`]).
fn planner_reference(
    p: &Problem,
    decision_interval_s: Option<f64>,
    cell_m: Option<f64>,
    progress: &dyn Fn(&str),
) -> Result<Reference> {
    let AnyModel::Float(f) = &p.model else {
        return Err(Error::input(
            "reference.kind",
            "\"planner\" plans depth schedules for the float: use it with kind = \"float\"",
        ));
    };
    let (start, goal) = match (lonlat(&p.start), lonlat(&p.goal)) {
        (Some(s), Some(g)) => (degrees("problem.start", s)?, degrees("problem.goal", g)?),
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
    let d = FloatScenario::default();
    let tolerance_m = p.tolerance_m.unwrap_or(d.tolerance_m);
    let s = f
        .currents
        .lonlat_to_grid(start)
        .map_err(|e| Error::input("problem.start", e.to_string()))?;
    let derived = derived_settings(
        tolerance_m,
        p.horizon_s,
        f.currents.grid_spacing_m(),
        fastest_current_m_s(f, s, &f.currents.depth_levels()),
    );
    let sc = FloatScenario {
        start_lonlat: start,
        goal_lonlat: goal,
        start_time: p.start_time.clone().unwrap_or(d.start_time),
        horizon_s: p.horizon_s,
        tolerance_m,
        depth_min_m: p.lower[0],
        depth_max_m: p.upper[0],
        decision_interval_s: decision_interval_s.unwrap_or(derived.0),
        cell_m: cell_m.unwrap_or(derived.1),
        step_s: p.solver.step_s.unwrap_or(d.step_s),
        floor_clearance_m: f.floor_clearance_m,
    };
    let (t0, t1) = f.currents.time_span();
    if f.epoch_unix_s < t0 || f.epoch_unix_s + p.horizon_s > t1 {
        return Err(Error::input(
            "problem.horizon",
            format!(
                "the problem runs {} .. {}, the currents cover {} .. {}",
                format_utc(f.epoch_unix_s),
                format_utc(f.epoch_unix_s + p.horizon_s),
                format_utc(t0),
                format_utc(t1)
            ),
        ));
    }
    let g = f
        .currents
        .lonlat_to_grid(goal)
        .map_err(|e| Error::input("problem.goal", e.to_string()))?;
    let r = plan(f, s, g, &sc, progress)?;
    let extra = planner_keys(&r);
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

/// The planner reference's report keys (docs/report.md): its miss (m, the field's distance),
/// final position and waypoints (lon, lat in degrees) and whether it reached the goal.
fn planner_keys(r: &FloatReference) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("reference_miss_m".into(), json!(r.miss_m));
    m.insert("reference_final_lonlat".into(), json!(r.final_lonlat));
    m.insert("reference_reached".into(), json!(r.reached));
    m.insert(
        "reference_waypoints_lonlat".into(),
        json!(r.waypoints_lonlat),
    );
    m
}

/// The float keys of the report (interface.md): `start_lonlat`, `goal_lonlat`, `final_lonlat`,
/// `reference_final_lonlat` (degrees), `miss_m`, `reference_miss_m`, `tolerance_m` (metres, in
/// the field's distance: see `distance_kind`), `depths_m` (= values), `currents` (the source),
/// `min_clearance_m` (least sea-floor depth minus the float's depth along the PWC track, m),
/// `floor_clearance_m` and, when finite, `w_max_m_s` (the model's keys).
/// With the planner's reference its own final point and miss are reported.
pub fn float_report_keys(
    float: &FloatModel<OceanModel>,
    start: Option<[f64; 2]>,
    goal: Option<[f64; 2]>,
    tolerance_m: Option<f64>,
    planner: Option<&FloatReference>,
    sol: &Solution,
) -> Result<Map<String, Value>> {
    let mut m = Map::new();
    if let Some(s) = start {
        m.insert("start_lonlat".into(), json!(s));
    }
    if let Some(g) = goal {
        m.insert("goal_lonlat".into(), json!(g));
    }
    m.insert(
        "final_lonlat".into(),
        json!(float.lonlat_of_state(&sol.final_state)?),
    );
    if let Some(g) = goal {
        m.insert("miss_m".into(), json!(float.miss_m(&sol.final_state, g)?));
    }
    match planner {
        Some(r) => m.extend(planner_keys(r)),
        None => {
            if let Some(g) = goal {
                m.insert(
                    "reference_miss_m".into(),
                    json!(float.miss_m(&sol.reference_final_state, g)?),
                );
            }
            m.insert(
                "reference_final_lonlat".into(),
                json!(float.lonlat_of_state(&sol.reference_final_state)?),
            );
        }
    }
    if let Some(t) = tolerance_m {
        m.insert("tolerance_m".into(), json!(t));
    }
    // The least clearance above the sea floor along the PWC track, at the depths the float
    // actually passes (with w_max, the ramps).
    let u = sol.pwc.to_signal(&["depth".to_string()]);
    m.insert(
        "min_clearance_m".into(),
        json!(float.min_clearance_m(&u, &sol.trajectory)?),
    );
    m.insert("floor_clearance_m".into(), json!(float.floor_clearance_m));
    if float.w_max_m_s.is_finite() {
        m.insert("w_max_m_s".into(), json!(float.w_max_m_s));
    }
    m.insert(
        "depths_m".into(),
        json!(sol.pwc.values.iter().map(|v| v[0]).collect::<Vec<_>>()),
    );
    m.insert(
        "distance_kind".into(),
        json!(float.currents.distance_kind()),
    );
    m.insert("currents".into(), json!(float.currents.describe()));
    m.insert("start_time".into(), json!(format_utc(float.epoch_unix_s)));
    let track: Vec<[f64; 2]> = sol.trajectory.x.iter().map(|x| [x[0], x[1]]).collect();
    m.insert(
        "min_distance_to_land_m".into(),
        json!(float.currents.min_distance_to_land_m(&track)),
    );
    Ok(m)
}

/// The float map `track.svg/png` in `dir` ([`super::map_file`]): land, the sea floor and the
/// current at the depth the PWC holds longest under the reference and PWC tracks (lon/lat),
/// start, goal and the tolerance circle (m).
pub fn float_map(
    files: &mut OutputBatch,
    f: &FloatModel<OceanModel>,
    start: Option<[f64; 2]>,
    goal: Option<[f64; 2]>,
    tolerance_m: f64,
    sol: &Solution,
    dir: &Path,
) -> Result<()> {
    let track = |tr: &Trajectory| -> Result<(Vec<f64>, Vec<f64>)> {
        let mut lon = Vec::with_capacity(tr.x.len());
        let mut lat = Vec::with_capacity(tr.x.len());
        for x in &tr.x {
            let ll = f.lonlat_of_state(x)?;
            lon.push(ll[0]);
            lat.push(ll[1]);
        }
        Ok((lon, lat))
    };
    let (rx, ry) = track(&sol.reference_trajectory)?;
    let (px, py) = track(&sol.trajectory)?;
    let sigma = sol.pwc.sigma();
    super::map_file(
        files,
        &dir.join("track"),
        &format!("float: tracks, sigma = {sigma}"),
        f,
        &[
            plot::Series::line("reference (planner)", rx, ry).with_style(plot::Style::Dashed),
            plot::Series::line(format!("PWC, sigma = {sigma}"), px, py),
        ],
        (start, goal),
        tolerance_m,
        super::longest_held_depth_m(&sol.pwc.knots(), &sol.pwc.values),
    )
}
