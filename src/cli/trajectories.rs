//! The trajectory files of a run: `trajectory.csv` (states and controls on a common grid) and
//! `trajectory.nc` (CF trajectories; a float's as lon, lat, depth and UTC); the controls as
//! the model applies them (the float's ramps with `w_max`).

use super::*;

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
/// without prefix in trajectory.nc.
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
    files.write(
        &dir.join("trajectory.nc"),
        &trajectories_nc(model, grid, runs, main)?,
    )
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

/// trajectory.nc (CF discrete-sampling-geometry trajectories, see `pwc_ocean::trajectory_nc`):
/// one trajectory per run sampled on `grid` (s), named `main` for the run without prefix and
/// `reference` for `ref_`; a float's as lon, lat (deg), depth (m) and UTC, other models' as
/// their states and controls.
pub(super) fn trajectories_nc<S: System + 'static>(
    model: &S,
    grid: &[f64],
    runs: &[(&str, &Trajectory, &Signal)],
    main: &str,
) -> pwc::Result<Vec<u8>> {
    use pwc_ocean::trajectory_nc::{Quantity, Track, Trajectories};
    let float = as_float(model);
    let quantities: Vec<Quantity> = match float {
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
    };
    let mut tracks = Vec::new();
    for (prefix, tr, u) in runs {
        let mut values = vec![Vec::with_capacity(grid.len()); quantities.len()];
        for &t in grid {
            let (x, c) = (tr.sample(t), u.value_at(t));
            let row: Vec<f64> = match float {
                Some(f) => {
                    let ll = f.lonlat_of_state(&x)?;
                    vec![ll[0], ll[1], c[0]]
                }
                None => x.into_iter().chain(c.iter().copied()).collect(),
            };
            for (v, r) in values.iter_mut().zip(row) {
                v.push(r);
            }
        }
        tracks.push(Track {
            name: if prefix.is_empty() {
                main.to_string()
            } else {
                "reference".into()
            },
            times_s: grid.to_vec(),
            values,
        });
    }
    Trajectories {
        epoch_unix_s: float.map(|f| f.epoch_unix_s),
        quantities,
        tracks,
        title: format!("pwc {} trajectories", model.name()),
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
