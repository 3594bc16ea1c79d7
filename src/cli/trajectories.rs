//! trajectory.csv and trajectory.nc of a run: the states and controls on a common time grid.
//! trajectory.nc is a CF discrete-sampling-geometry file (`pwc_ocean::trajectory_nc`) with one
//! trajectory per run: the PWC run and its reference for a solve, and for an `[ensemble]` one
//! per member under the ensemble schedule, named by the member's label (the `trajectory`
//! variable, `cf_role = "trajectory_id"`).
//! The controls are written as the model applies them (the float's ramps with `w_max`).

use super::*;
use pwc_ocean::trajectory_nc::{Quantity, Track, Trajectories};

/// The states and controls of each run on a common grid: `t,<states>,<controls>` for the first
/// run, then the same columns with the next run's prefix (`ref_` for the reference).
pub(super) fn trajectories_csv(
    sys: &dyn SystemNames,
    grid: &[f64],
    runs: &[(&str, &Trajectory, &Signal)],
) -> Vec<u8> {
    let (sn, cn) = (sys.state_names(), sys.control_names());
    let mut names = vec![];
    for (prefix, _, _) in runs {
        names.extend(sn.iter().chain(&cn).map(|n| format!("{prefix}{n}")));
    }
    let rows: Vec<Vec<f64>> = grid
        .iter()
        .map(|&t| {
            runs.iter()
                .flat_map(|(_, tr, u)| {
                    tr.sample(t)
                        .into_iter()
                        .chain(u.value_at(t).iter().copied())
                })
                .collect()
        })
        .collect();
    trajectory_csv(grid, &names, &rows, &[], &vec![vec![]; grid.len()])
}

/// trajectory.csv and trajectory.nc of `runs` on `grid` (s) into `dir`; `main` names the run
/// without prefix in trajectory.nc, `reference` the one with the prefix `ref_`.
pub(super) fn write_trajectories<S: System + 'static>(
    files: &mut OutputBatch,
    model: &S,
    grid: &[f64],
    runs: &[(&str, &Trajectory, &Signal)],
    main: &str,
    dir: &Path,
) -> pwc::Result<()> {
    let applied: Vec<Signal> = runs
        .iter()
        .map(|(_, _, u)| applied_on_grid(model, u, grid))
        .collect();
    let runs: Vec<(&str, &Trajectory, &Signal)> = runs
        .iter()
        .zip(&applied)
        .map(|(&(p, tr, _), u)| (p, tr, u))
        .collect();
    let runs = &runs[..];
    files.write(
        &dir.join("trajectory.csv"),
        &trajectories_csv(model, grid, runs),
    )?;
    let nc_runs: Vec<NcRun<S>> = runs
        .iter()
        .map(|(prefix, tr, u)| NcRun {
            name: if prefix.is_empty() {
                main.to_string()
            } else {
                "reference".into()
            },
            model,
            trajectory: tr,
            control: u,
        })
        .collect();
    files.write(
        &dir.join("trajectory.nc"),
        &trajectories_nc(&nc_runs, grid)?,
    )
}

/// trajectory.nc of an ensemble (replacing the nominal member's one written beside the
/// solution): every member's trajectory under the schedule `pwc`, named by its label, on the
/// time grid of the schedule's knots and `reference`'s (s).
pub(super) fn write_ensemble_trajectories(
    files: &mut OutputBatch,
    members: &[pwc::ensemble::Member<AnyModel>],
    ev: &pwc::ensemble::Evaluation,
    reference: &Signal,
    horizon_s: f64,
    dir: &Path,
) -> pwc::Result<()> {
    let names = members[0].model.control_names();
    let up = ev.pwc.to_signal(&names);
    let mut knots = up.knots.clone();
    knots.extend_from_slice(&reference.knots);
    let grid = time_grid(horizon_s, 500, &knots);
    let applied: Vec<Signal> = members
        .iter()
        .map(|mb| applied_on_grid(&mb.model, &up, &grid))
        .collect();
    let runs: Vec<NcRun<AnyModel>> = members
        .iter()
        .zip(&ev.members)
        .zip(&applied)
        .map(|((mb, o), u)| NcRun {
            name: mb.label.clone(),
            model: &mb.model,
            trajectory: &o.trajectory,
            control: u,
        })
        .collect();
    files.write(&dir.join("trajectory.nc"), &trajectories_nc(&runs, &grid)?)
}

/// The control `u` as the model applies it, sampled at the points of `grid` (s, increasing):
/// under rate limits (the float's vertical transit) the ramps, else `u` itself.
fn applied_on_grid<S: System>(model: &S, u: &Signal, grid: &[f64]) -> Signal {
    let (Some(limits), Some(&last)) = (model.rate_limits(), grid.last()) else {
        return u.clone();
    };
    let (k, v) = pwc::integrate::rate_limited::cut(&u.knots, &u.values, last);
    let ap = pwc::integrate::rate_limited::applied(&k, &v, &limits);
    let mut knots = grid.to_vec();
    knots.push(last + 1.0);
    Signal {
        names: u.names.clone(),
        values: grid.iter().map(|&t| ap.at(t)).collect(),
        knots,
    }
}

/// The float inside `model`, if it is one (trajectory.nc then holds lon, lat, depth, UTC).
pub(super) fn as_float<S: 'static>(model: &S) -> Option<&pwc::models::float::Float> {
    let any = model as &dyn std::any::Any;
    any.downcast_ref::<pwc::models::float::Float>().or(
        match any.downcast_ref::<pwc::models::AnyModel>() {
            Some(pwc::models::AnyModel::Float(f)) => Some(f),
            _ => None,
        },
    )
}

/// One trajectory of trajectory.nc: its name, the model it ran on, its states and its control.
pub(super) struct NcRun<'a, S> {
    pub(super) name: String,
    pub(super) model: &'a S,
    pub(super) trajectory: &'a Trajectory,
    pub(super) control: &'a Signal,
}

/// The variables of trajectory.nc for `model`: a float's lon, lat (deg) and depth (m), other
/// models' states and controls in their own units.
fn nc_quantities<S: System + 'static>(model: &S) -> Vec<Quantity> {
    match as_float(model) {
        Some(_) => [
            ("lon", "degrees_east", "longitude"),
            ("lat", "degrees_north", "latitude"),
            ("depth", "m", "depth"),
        ]
        .iter()
        .map(|(n, u, s)| Quantity {
            name: n.to_string(),
            units: u.to_string(),
            standard_name: Some(s.to_string()),
        })
        .collect(),
        None => model
            .states()
            .into_iter()
            .chain(model.controls())
            .map(|q| Quantity {
                // The file's own variables keep their names.
                name: if ["time", "trajectory", "obs"].contains(&q.name.as_str()) {
                    format!("{}_", q.name)
                } else {
                    q.name
                },
                units: q.unit,
                standard_name: None,
            })
            .collect(),
    }
}

/// One run sampled on `grid` (s from its own t = 0); a float's times are shifted by its epoch's
/// offset from `epoch0` (UTC s), so that members starting at different instants keep theirs.
fn nc_track<S: System + 'static>(
    run: &NcRun<S>,
    grid: &[f64],
    n_quantities: usize,
    epoch0: f64,
) -> pwc::Result<Track> {
    let float = as_float(run.model);
    let mut values = vec![Vec::with_capacity(grid.len()); n_quantities];
    for &t in grid {
        let (x, c) = (run.trajectory.sample(t), run.control.value_at(t));
        let row: Vec<f64> = match float {
            Some(f) => {
                let ll = f.lonlat_of_state(&x)?;
                vec![ll[0], ll[1], c[0]]
            }
            None => x.into_iter().chain(c.iter().copied()).collect(),
        };
        if row.len() != n_quantities {
            return Err(Error::input(
                "ensemble",
                format!(
                    "member '{}' has {} states and controls, the first one {n_quantities}: trajectory.nc needs members of one model",
                    run.name,
                    row.len()
                ),
            ));
        }
        for (v, r) in values.iter_mut().zip(row) {
            v.push(r);
        }
    }
    let shift = float.map_or(0.0, |f| f.epoch_unix_s - epoch0);
    Ok(Track {
        name: run.name.clone(),
        times_s: grid.iter().map(|t| t + shift).collect(),
        values,
    })
}

/// trajectory.nc (CF discrete-sampling-geometry trajectories, see `pwc_ocean::trajectory_nc`):
/// one trajectory per run sampled on `grid` (s); a float's as lon, lat (deg), depth (m) and
/// UTC, other models' as their states and controls.
pub(super) fn trajectories_nc<S: System + 'static>(
    runs: &[NcRun<S>],
    grid: &[f64],
) -> pwc::Result<Vec<u8>> {
    let first = runs
        .first()
        .ok_or_else(|| Error::input("ensemble", "no trajectory to write: the ensemble is empty"))?;
    let quantities = nc_quantities(first.model);
    let epoch = as_float(first.model).map(|f| f.epoch_unix_s);
    let tracks = runs
        .iter()
        .map(|r| nc_track(r, grid, quantities.len(), epoch.unwrap_or(0.0)))
        .collect::<pwc::Result<Vec<_>>>()?;
    Trajectories {
        epoch_unix_s: epoch,
        quantities,
        tracks,
        title: format!("pwc {} trajectories", first.model.name()),
    }
    .to_bytes()
}

/// Names of a model (object-safe, for the CSV helper).
pub(super) trait SystemNames {
    fn state_names(&self) -> Vec<String>;
    fn control_names(&self) -> Vec<String>;
}
impl<S: System> SystemNames for S {
    fn state_names(&self) -> Vec<String> {
        self.states().into_iter().map(|q| q.name).collect()
    }
    fn control_names(&self) -> Vec<String> {
        self.controls().into_iter().map(|q| q.name).collect()
    }
}
