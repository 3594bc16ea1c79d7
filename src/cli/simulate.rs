//! `pwc simulate`: a given PWC control evaluated (against the reference, or for its final state).

use super::*;

pub(super) fn run_simulate(
    files: &mut OutputBatch,
    p: &Problem,
    control: &Path,
    out: Option<&Path>,
    json_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let clock = Instant::now();
    let (p, reference) = match &p.reference {
        Some(_) => {
            let (q, r) = reference_of(p, quiet)?;
            (q, Some(r))
        }
        None => (p.clone(), None),
    };
    let p = &p;
    let signal = p.read_control_csv(control, "--control")?;
    let pwc = Pwc::from_signal(&signal).map_err(|e| match e {
        Error::Input { field, message } => {
            Error::input(format!("--control {}: {field}", control.display()), message)
        }
        e => e,
    })?;
    let pieces = signal.values.len() + reference.as_ref().map_or(0, |r| r.signal.values.len());
    let evaluated = reference
        .as_ref()
        .map(|_| pwc.sigma())
        .filter(|&s| s <= optimize::MAX_SWITCHINGS);
    check_work(p, pieces, evaluated, quiet)?;
    let settings = settings_of(p);
    let method = settings.method_for(p.horizon_s);
    let xp =
        integrate(&p.model, &p.x0, &signal, p.horizon_s, method).map_err(|e| blame_expr(p, e))?;
    let names = p.control_names();
    let up = pwc.to_signal(&names);
    let value = match &p.reference {
        None if p.ensemble.is_some() => {
            return Err(Error::input(
                "reference",
                "missing: simulating an [ensemble] compares every member with its aim, which needs the [reference] section",
            )
            .into())
        }
        None => {
            // No reference: the final state only.
            pwc::run::final_state_report(p, &pwc, xp.final_state())
        }
        Some(_) => {
            let reference = reference.expect("computed above");
            let ur = reference.signal.clone();
            let problem = pwc_problem(p, ur.clone(), pwc.sigma())?;
            // The given control evaluated (trajectories, errors, bounds), not optimised.
            let mut sol = optimize::evaluate(&p.model, &problem, &pwc, &settings)
                .map_err(|e| blame_expr(p, e))?;
            sol.best_start = "given control".into();
            sol.solve_seconds = clock.elapsed().as_secs_f64();
            let mut report = build_report(&p.model, &problem, &sol);
            report
                .extra
                .insert("control_file".into(), json!(control.display().to_string()));
            let ensemble = match &p.ensemble {
                None => None,
                Some(spec) => Some(ensemble_evaluation(p, spec, &problem, &pwc, &settings)?),
            };
            if let Some(dir) = out {
                ensure_dir(dir)?;
            }
            if let Some(e) = &ensemble {
                report.extra.insert("ensemble".into(), e.block.clone());
                if let Some(dir) = out {
                    ensemble_plots(files, p, e, dir)?;
                }
            }
            model_extras(files, p, &reference, &problem, &sol, &mut report, out)?;
            if let Some(dir) = out {
                write_solution_files(files, &p.model, &problem, &sol, dir)?;
            }
            let v = serde_json::to_value(&report).context("serialising the report")?;
            write_report(files, &v, out, json_out)?;
            let summary = format!("{}: given control with {} switchings, final error {:.4e} (bound eq. (3) {:.3e}, eq. (16) {:.3e})", p.model.name(), pwc.sigma(), sol.final_error_norm, sol.bounds.bound_theorem1, sol.bounds.bound_eq16);
            let details = solution_text(&p.control_names(), &sol);
            finish(quiet, out, json_out, &details, &summary)?;
            return Ok(());
        }
    };
    if let Some(dir) = out {
        ensure_dir(dir)?;
        let grid = time_grid(p.horizon_s, 500, &up.knots);
        write_trajectories(files, &p.model, &grid, &[("", &xp, &up)], "simulated", dir)?;
    }
    write_report(files, &value, out, json_out)?;
    let summary = format!(
        "{}: given control with {} switchings, final state {}",
        p.model.name(),
        pwc.sigma(),
        fmt_vec(xp.final_state())
    );
    finish(quiet, out, json_out, "", &summary)?;
    Ok(())
}
