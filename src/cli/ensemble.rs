//! `pwc solve` / `pwc simulate` with an `[ensemble]`, and `pwc demo ... --ensemble`.

use super::*;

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

/// An ensemble and one or two schedules evaluated on it: the report block and what the plots need.
pub(super) struct EnsembleRun {
    pub(super) members: Vec<pwc::ensemble::Member<AnyModel>>,
    pub(super) block: Value,
    pub(super) robust: pwc::ensemble::Evaluation,
    pub(super) nominal: Option<pwc::ensemble::Evaluation>,
    pub(super) robust_errors: Vec<f64>,
    pub(super) nominal_errors: Option<Vec<f64>>,
}

/// The errors per member as the report counts them (miss in m for the float aimed at its goal).
pub(super) fn block_errors(block: &Value, key: Option<&str>) -> Vec<f64> {
    let b = match key {
        Some(k) => &block[k],
        None => block,
    };
    let goal = block["target"] == "goal";
    b["members"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|m| {
                    let v = if goal && m.get("miss_m").is_some() {
                        &m["miss_m"]
                    } else {
                        &m["final_error_norm"]
                    };
                    v.as_f64().unwrap_or(f64::NAN)
                })
                .collect()
        })
        .unwrap_or_default()
}

/// The problem as the nominal member sees it (its x0, aim and weights) and a `Problem` whose
/// model is that member (for the float's report keys and map).
pub(super) fn nominal_view(
    p: &Problem,
    problem: &PwcProblem,
    mb: &pwc::ensemble::Member<AnyModel>,
) -> (Problem, PwcProblem) {
    let mut np = problem.clone();
    if let Some(x0) = &mb.x0 {
        np.x0 = x0.clone();
    }
    if let Some(t) = &mb.target {
        np.target = Some(t.clone());
    }
    let mut q = p.clone();
    q.model = mb.model.clone();
    q.x0 = np.x0.clone();
    (q, np)
}

/// `pwc simulate` with an [ensemble]: the given schedule on every member.
pub(super) fn ensemble_evaluation(
    p: &Problem,
    spec: &pwc::ensemble::EnsembleSpec,
    problem: &PwcProblem,
    pwc: &Pwc,
    settings: &SolveSettings,
) -> pwc::Result<EnsembleRun> {
    let (members, infos, nominal) = pwc::ensemble::members(p, spec)?;
    let ep = pwc::ensemble::EnsembleProblem {
        base: problem.clone(),
        objective: p.ensemble_objective,
        nominal,
    };
    let (ev, _) = pwc::ensemble::evaluate_ensemble(&members, &ep, pwc, settings)
        .map_err(|e| blame_expr(p, e))?;
    let (block, _, _) =
        pwc::ensemble::report_block(p, &members, &infos, p.ensemble_objective, &ev, None)?;
    Ok(EnsembleRun {
        robust_errors: block_errors(&block, None),
        nominal_errors: None,
        members,
        block,
        robust: ev,
        nominal: None,
    })
}

/// `pwc solve` with an [ensemble]: one schedule for every member (`objective.ensemble`), with
/// the nominal member's own schedule evaluated on every member beside it.
pub(super) fn run_ensemble_solve(
    files: &mut OutputBatch,
    p: &Problem,
    spec: &pwc::ensemble::EnsembleSpec,
    reference: &Reference,
    problem: PwcProblem,
    args: &SolveArgs,
) -> Result<()> {
    let (members, infos, nominal) = pwc::ensemble::members(p, spec)?;
    let ep = pwc::ensemble::EnsembleProblem {
        base: problem.clone(),
        objective: p.ensemble_objective,
        nominal,
    };
    let settings = settings_of(p);
    let pb = progress_bar(
        args.quiet,
        &format!(
            "ensemble of {} ({}), sigma = {}",
            members.len(),
            p.ensemble_objective.label(),
            problem.sigma
        ),
    );
    let sol = pwc::ensemble::solve_ensemble(&members, &ep, &settings, &progress_fn(&pb))
        .map_err(|e| blame_expr(p, e));
    pb.finish_and_clear();
    let sol = sol.with_context(|| {
        format!(
            "{}: solving the ensemble with {} switchings",
            p.file.display(),
            problem.sigma
        )
    })?;
    let (q, np) = nominal_view(p, &problem, &members[nominal]);
    let mut report = build_report(&members[nominal].model, &np, &sol.on_nominal);
    report.starts = sol.starts.clone();
    report.best_start = sol.best_start.clone();
    report.iterations = sol.iterations;
    report.solve_seconds = sol.solve_seconds;
    report.phase_seconds = sol
        .phase_seconds
        .iter()
        .map(|(k, v)| (k.clone(), json!(v)))
        .collect();
    let (block, rs, ns) = pwc::ensemble::report_block(
        p,
        &members,
        &infos,
        p.ensemble_objective,
        &sol.robust,
        Some((&sol.nominal, nominal)),
    )?;
    if let Some(dir) = &args.out {
        ensure_dir(dir)?;
    }
    model_extras(
        files,
        &q,
        reference,
        &np,
        &sol.on_nominal,
        &mut report,
        args.out.as_deref(),
    )?;
    report.extra.insert("ensemble".into(), block.clone());
    let value = serde_json::to_value(&report).context("serialising the report")?;
    let run = EnsembleRun {
        robust_errors: block_errors(&block, None),
        nominal_errors: Some(block_errors(&block, Some("nominal"))),
        members,
        block,
        robust: sol.robust.clone(),
        nominal: Some(sol.nominal.clone()),
    };
    if let Some(dir) = &args.out {
        write_solution_files(
            files,
            &run.members[nominal].model,
            &np,
            &sol.on_nominal,
            dir,
        )?;
        ensemble_plots(files, p, &run, dir)?;
    }
    write_report(files, &value, args.out.as_deref(), args.json.as_deref())?;
    let unit = if p.target == TargetSpec::Goal {
        " m"
    } else {
        ""
    };
    let ns = ns.expect("a nominal schedule was given");
    let summary = format!(
        "{} ensemble of {} members, objective {}: worst error {:.4e}{unit} (member '{}'), mean {:.4e}{unit}, p90 {:.4e}{unit}; the nominal schedule alone: worst {:.4e}{unit}, mean {:.4e}{unit}; sigma = {}, {:.2} s{}",
        p.model.name(),
        run.members.len(),
        p.ensemble_objective.label(),
        rs.worst_error,
        run.members[rs.worst_member].label,
        rs.mean_error,
        rs.p90_error,
        ns.worst_error,
        ns.mean_error,
        problem.sigma,
        sol.solve_seconds,
        args.out.as_ref().map(|d| format!(", outputs in {}", d.display())).unwrap_or_default()
    );
    finish(
        args.quiet,
        args.out.as_deref(),
        args.json.as_deref(),
        &solution_text(&p.control_names(), &sol.on_nominal),
        &summary,
    )?;
    Ok(())
}

/// ensemble_errors.svg/png (every member's error under the ensemble schedule and the nominal
/// one) and, for the float, ensemble_tracks.svg/png (every member's track under both, on the map).
pub(super) fn ensemble_plots(
    files: &mut OutputBatch,
    p: &Problem,
    run: &EnsembleRun,
    dir: &Path,
) -> pwc::Result<()> {
    let x: Vec<f64> = (0..run.members.len()).map(|i| i as f64).collect();
    let objective = p.ensemble_objective.label();
    let mut series = vec![plot::Series::line(
        format!("ensemble schedule ({objective})"),
        x.clone(),
        run.robust_errors.clone(),
    )
    .with_style(plot::Style::Points)];
    if let Some(ne) = &run.nominal_errors {
        series.push(
            plot::Series::line("nominal member's schedule", x.clone(), ne.clone())
                .with_style(plot::Style::Points),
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
        for (i, (mb, o)) in run.members.iter().zip(&ev.members).enumerate() {
            let (mut lon, mut lat) = (vec![], vec![]);
            for xs in &o.trajectory.x {
                if let Some(ll) = mb.model.lonlat_of_state(xs) {
                    let ll = ll?;
                    lon.push(ll[0]);
                    lat.push(ll[1]);
                }
            }
            let label = if i == 0 {
                format!("{name} ({} members)", run.members.len())
            } else {
                String::new()
            };
            tracks.push(plot::Series::line(label, lon, lat).with_color(color));
        }
        Ok(())
    };
    if let Some(nev) = &run.nominal {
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
