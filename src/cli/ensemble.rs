//! The outputs of `pwc solve` / `pwc simulate` with an `[ensemble]` (the solve itself is
//! [`pwc::run::solve_ensemble`]), and `pwc demo ... --ensemble`.

use super::*;
use pwc::run::EnsembleRun;

/// The problems of `pwc demo odin|float --ensemble`: examples/odin_ensemble.toml and
/// examples/float_ensemble.toml, embedded in the binary.
pub(super) fn ensemble_demo_problem(which: Demo) -> pwc::Result<Problem> {
    let (text, name) = match which {
        Demo::Odin => (
            include_str!("../../examples/odin_ensemble.toml"),
            "demo odin --ensemble (examples/odin_ensemble.toml)",
        ),
        Demo::Float => (
            include_str!("../../examples/float_ensemble.toml"),
            "demo float --ensemble (examples/float_ensemble.toml)",
        ),
    };
    Problem::from_str(text, name, Path::new("."))
}

/// The two-model problem of `pwc demo float --ensemble`: examples/float_two_models.toml on the
/// embedded copies of its two files.
fn two_models_problem() -> pwc::Result<Problem> {
    let text = include_str!("../../examples/float_two_models.toml")
        .replace(
            "../assets/ocean/Arctic20_1to5Feb_2016.nc",
            "builtin:arctic20",
        )
        .replace(
            "../assets/ocean/Nordic4km_crop_2to4Feb_2016.nc",
            "builtin:nordic4km",
        );
    Problem::from_str(
        &text,
        "demo float --ensemble (examples/float_two_models.toml)",
        Path::new("."),
    )
}

/// `pwc demo odin|float --ensemble`. The float's runs two ensembles: the two ocean models
/// (Arctic-20km and Nordic-4km, 48 h; its outputs in `<out>/two_models/`, its figures in the
/// report's `two_models` key) and the generated forecast errors (the report itself).
pub(super) fn run_ensemble_demo(
    files: &mut OutputBatch,
    which: Demo,
    args: &SolveArgs,
) -> Result<()> {
    let p = ensemble_demo_problem(which)?;
    if which == Demo::Odin || args.switchings == Some(Switchings::Auto) {
        // (run_solve refuses "auto" with an [ensemble], naming the key.)
        return run_solve(files, &p, args);
    }
    let two = two_models_problem()?;
    let two_args = SolveArgs {
        switchings: None,
        out: args.out.as_ref().map(|d| d.join("two_models")),
        json: None,
        quiet: args.quiet || to_stdout(args.json.as_deref()),
    };
    let clock = Instant::now();
    let report = solve_and_write(files, &two, &two_args, vec![])?;
    let block = two_models_block(&report, &two, clock.elapsed().as_secs_f64());
    solve_and_write(files, &p, args, vec![("two_models".into(), block)]).map(|_| ())
}

/// The report's `two_models` key: the two-model ensemble's worst miss under its own schedule
/// and under the nominal (Arctic-20km) schedule, per model, with the goal and how it was chosen.
fn two_models_block(report: &Value, p: &Problem, seconds: f64) -> Value {
    let e = &report["ensemble"];
    let misses = |b: &Value| -> Vec<Value> {
        b["members"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|m| json!({"currents": m["currents"], "miss_m": m["miss_m"]}))
                    .collect()
            })
            .unwrap_or_default()
    };
    json!({
        "problem": "examples/float_two_models.toml",
        "start": p.start,
        "goal": p.goal,
        "start_time": p.start_time,
        "horizon_s": p.horizon_s,
        "goal_choice": "the midpoint of the closest pair of 48-h constant-depth endpoints of the two models (depths 0..1500 m every 50 m): both models' reachable sets come within half that distance of it; see docs/data.md",
        "switchings": report["switchings"],
        "objective": e["objective"],
        "worst_miss_m": e["worst_error"],
        "nominal_worst_miss_m": e["nominal"]["worst_error"],
        "worst_miss_reduction_m": e["worst_error_reduction"],
        "members": misses(e),
        "nominal_members": misses(&e["nominal"]),
        "switching_times_s": report["switching_times_s"],
        "values": report["values"],
        "seconds": seconds,
        "outputs": "two_models/ in the --out folder",
    })
}

/// The one-line summary of an ensemble solve (`sigma` switchings, `seconds` of solving).
pub(super) fn ensemble_summary(
    e: &EnsembleRun,
    sigma: usize,
    seconds: f64,
    outputs: &str,
) -> String {
    let p = &e.problem;
    let (rs, unit) = (&e.robust_stats, e.unit());
    let nominal = e
        .nominal_stats
        .map(|ns| {
            let stranded = e.nominal_schedule.as_ref().map_or(0, |nev| {
                nev.members.iter().filter(|o| o.stranded.is_some()).count()
            });
            if stranded > 0 {
                format!(
                    "; the nominal schedule alone strands on {stranded} member(s) (report: ensemble.nominal.stranded_members)"
                )
            } else {
                format!(
                    "; the nominal schedule alone: worst {:.4e}{unit}, mean {:.4e}{unit}",
                    ns.worst_error, ns.mean_error
                )
            }
        })
        .unwrap_or_default();
    format!(
        "{} ensemble of {} members, objective {}: worst error {:.4e}{unit} (member '{}'), mean {:.4e}{unit}, p90 {:.4e}{unit}{nominal}; sigma = {sigma}, {seconds:.2} s{outputs}",
        p.model.name(),
        e.members.len(),
        p.ensemble_objective.label(),
        rs.worst_error,
        e.members[rs.worst_member].label,
        rs.mean_error,
        rs.p90_error,
    )
}

/// An ensemble's own outputs in `dir`: trajectory.nc with one trajectory per member (under the
/// ensemble schedule, or the given one), ensemble_errors and (float) ensemble_tracks.
pub(super) fn write_ensemble_outputs(
    files: &mut OutputBatch,
    e: &EnsembleRun,
    problem: &PwcProblem,
    dir: &Path,
) -> pwc::Result<()> {
    let ur = problem.reference.truncate(problem.horizon_s);
    write_ensemble_trajectories(files, &e.members, &e.robust, &ur, problem.horizon_s, dir)?;
    ensemble_plots(files, e, dir)
}

/// ensemble_errors.svg/png (every member's error under the ensemble schedule and the nominal
/// one) and, for the float, ensemble_tracks.svg/png (every member's track under both, on the map).
fn ensemble_plots(files: &mut OutputBatch, run: &EnsembleRun, dir: &Path) -> pwc::Result<()> {
    let p = &run.problem;
    let x: Vec<f64> = (0..run.members.len()).map(|i| i as f64).collect();
    let objective = p.ensemble_objective.label();
    let mut series = vec![plot::Series::line(
        format!("ensemble schedule ({objective})"),
        x.clone(),
        run.robust_errors(),
    )
    .with_style(plot::Style::Points)];
    if let Some(ne) = run.nominal_errors() {
        // Members on which the nominal schedule strands have no error to draw.
        let (xs, ys): (Vec<f64>, Vec<f64>) = x
            .iter()
            .zip(ne)
            .filter(|(_, e)| e.is_finite())
            .map(|(a, e)| (*a, e))
            .unzip();
        series.push(
            plot::Series::line("nominal member's schedule", xs, ys).with_style(plot::Style::Points),
        );
    }
    let y_label = if p.target == TargetSpec::Goal {
        "miss to the goal [m]"
    } else {
        "final error ||W (x(T) - aim)||"
    };
    plot::save_figure(
        files,
        &plot::Figure::new(
            format!("{}: error per ensemble member", p.model.name()),
            "member",
            vec![plot::Panel {
                y_label: y_label.into(),
                series,
                log_y: false,
            }],
        ),
        &dir.join("ensemble_errors"),
    )?;
    if run.members[0]
        .model
        .metres_per_state_unit([0.0, 0.0])
        .is_none()
    {
        return Ok(());
    }
    let mut tracks = vec![];
    let mut add = |ev: &pwc::ensemble::Evaluation, name: &str, color: usize| -> pwc::Result<()> {
        let flown = ev.members.iter().filter(|o| o.stranded.is_none()).count();
        let mut first = true;
        for (mb, o) in run.members.iter().zip(&ev.members) {
            if o.stranded.is_some() {
                continue; // not flown to the end: no track
            }
            let (mut lon, mut lat) = (vec![], vec![]);
            for xs in &o.trajectory.x {
                if let Some(ll) = mb.model.lonlat_of_state(xs) {
                    let ll = ll?;
                    lon.push(ll[0]);
                    lat.push(ll[1]);
                }
            }
            let label = if std::mem::take(&mut first) {
                let n = run.members.len();
                if flown < n {
                    format!("{name} ({flown} of {n} members; the others strand)")
                } else {
                    format!("{name} ({n} members)")
                }
            } else {
                String::new()
            };
            tracks.push(plot::Series::line(label, lon, lat).with_color(color));
        }
        Ok(())
    };
    if let Some(nev) = &run.nominal_schedule {
        add(nev, "nominal member's schedule", 1)?;
    }
    add(&run.robust, &format!("ensemble schedule ({objective})"), 0)?;
    let lonlat = |v: &Option<Vec<f64>>| v.as_ref().map(|v| [v[0], v[1]]);
    let tol = p.tolerance_m.unwrap_or(400.0);
    match &p.model {
        pwc::models::AnyModel::Float(f) => pwc::kinds::map_file(
            files,
            &dir.join("ensemble_tracks"),
            "float: every member's track",
            f,
            &tracks,
            (lonlat(&p.start), lonlat(&p.goal)),
            tol,
            pwc::kinds::longest_held_depth_m(&run.robust.pwc.knots(), &run.robust.pwc.values),
        )?,
        _ => {
            let (start, goal) = (lonlat(&p.start), lonlat(&p.goal));
            let markers = [("start", start), ("goal", goal)]
                .into_iter()
                .filter_map(|(l, at)| {
                    at.map(|a| plot::Marker {
                        label: l.into(),
                        x: a[0],
                        y: a[1],
                    })
                })
                .collect();
            let ellipses = goal
                .map(|g| pwc::kinds::tolerance_ellipse(format!("tolerance {tol:.0} m"), g, tol))
                .into_iter()
                .collect();
            plot::track_plot(
                files,
                &dir.join("ensemble_tracks"),
                "float: every member's track",
                "lon [deg E]",
                "lat [deg N]",
                tracks,
                markers,
                ellipses,
            )?;
        }
    }
    Ok(())
}
