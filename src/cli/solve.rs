//! `pwc solve`: one PWC control for a problem file (with an `[ensemble]` one for all its
//! members), its report and output files.

use super::*;

pub(super) fn run_solve(files: &mut OutputBatch, p: &Problem, args: &SolveArgs) -> Result<()> {
    solve_and_write(files, p, args, vec![]).map(|_| ())
}

/// `pwc solve` ([`pwc::run::solve_problem`], with an `[ensemble]` the ensemble solve), then the
/// output files, the report (with `extra` added to its keys, which is returned) and the summary.
pub(super) fn solve_and_write(
    files: &mut OutputBatch,
    p: &Problem,
    args: &SolveArgs,
    extra: Vec<(String, Value)>,
) -> Result<Value> {
    let p = &args.apply(p);
    let auto = args.count().is_none() && p.switchings_auto;
    if auto {
        pwc::run::no_auto_ensemble(p, args.count())?;
        // A missing tolerance is refused before the reference is computed.
        pwc::run::auto_criterion(p)?;
    }
    let sigma = if auto { 0 } else { p.sigma(args.count())? };
    let what = if auto {
        "solve sigma = auto".to_string()
    } else {
        format!("solve sigma = {sigma}")
    };
    let pb = progress_bar(args.quiet, &what);
    let solved =
        pwc::run::solve_problem(p, args.count(), &log_fn(&pb, args.quiet), &progress_fn(&pb));
    pb.finish_and_clear();
    let what = match (auto, &p.ensemble) {
        (true, _) => "solving with switchings = auto".to_string(),
        (false, None) => format!("solving with {}", switchings(sigma)),
        (false, Some(_)) => format!("solving the ensemble with {}", switchings(sigma)),
    };
    let mut solved = solved.with_context(|| format!("{}: {what}", p.file.display()))?;
    let sigma = solved.solution.pwc.sigma();
    if let (Some(Value::String(n)), false) =
        (solved.report.extra.get("switchings_auto_note"), args.quiet)
    {
        // What the sweep found: the count that meets the tolerance, or how close the best came.
        note(&format!("{n}\n"));
    }
    solved.report.extra.extend(extra);
    let value = solved.report_json();
    // Everything is computed: only now are files written.
    if let Some(dir) = &args.out {
        files.ensure_dir(dir)?;
        p.kind.plots(files, &solved.run(), dir)?;
        write_solution_files(
            files,
            &solved.problem.model,
            &solved.pwc_problem,
            &solved.solution,
            dir,
        )?;
        if let Some(e) = &solved.ensemble {
            write_ensemble_outputs(files, e, &solved.pwc_problem, dir)?;
        }
    }
    write_report(files, &value, args.out.as_deref(), args.json.as_deref())?;
    let (q, sol) = (&solved.problem, &solved.solution);
    let details = solution_text(&q.control_names(), sol);
    let outputs = args
        .out
        .as_ref()
        .map(|d| format!(", outputs in {}", d.display()))
        .unwrap_or_default();
    let summary = match &solved.ensemble {
        Some(e) => ensemble_summary(e, sigma, solved.report.solve_seconds, &outputs),
        None => format!(
            "{}: sigma = {sigma}, final error {:.4e} (bound eq. (3) {:.3e}, eq. (16) {:.3e}), {} iterations, {:.2} s{outputs}",
            q.model.name(),
            sol.final_error_norm,
            sol.bounds.bound_theorem1,
            sol.bounds.bound_eq16,
            sol.iterations,
            sol.solve_seconds,
        ),
    };
    finish(
        args.quiet,
        args.out.as_deref(),
        args.json.as_deref(),
        &details,
        &summary,
    );
    Ok(value)
}

pub(super) fn solution_text(names: &[String], sol: &Solution) -> String {
    let mut s = format!(
        "switching times [s]: {}\n",
        fmt_vec(&sol.pwc.switching_times)
    );
    let knots = sol.pwc.knots();
    s.push_str(&format!(
        "{:>12} {:>12}  {}\n",
        "from [s]",
        "to [s]",
        names.join(", ")
    ));
    for (i, v) in sol.pwc.values.iter().enumerate() {
        s.push_str(&format!(
            "{:>12.6} {:>12.6}  {}\n",
            knots[i],
            knots[i + 1],
            fmt_vec(v)
        ));
    }
    s.push_str(&format!(
        "final state:           {}\n",
        fmt_vec(&sol.final_state)
    ));
    s.push_str(&format!(
        "reference final state: {}\n",
        fmt_vec(&sol.reference_final_state)
    ));
    s.push_str(&format!(
        "final error:           {}",
        fmt_vec(&sol.final_error)
    ));
    s
}

pub(super) fn write_solution_files<S: System + 'static>(
    files: &mut OutputBatch,
    model: &S,
    problem: &PwcProblem,
    sol: &Solution,
    dir: &Path,
) -> pwc::Result<()> {
    let names = model.control_names();
    let up = sol.pwc.to_signal(&names);
    let ur = problem.reference.truncate(problem.horizon_s);
    files.write(&dir.join("pwc.csv"), up.to_csv().as_bytes())?;
    files.write(&dir.join("reference.csv"), ur.to_csv().as_bytes())?;
    let mut knots = up.knots.clone();
    knots.extend_from_slice(&ur.knots);
    let grid = time_grid(problem.horizon_s, 500, &knots);
    let runs = [
        ("", &sol.trajectory, &up),
        ("ref_", &sol.reference_trajectory, &ur),
    ];
    write_trajectories(files, model, &grid, &runs, "pwc", dir)?;
    draw_comparison(
        files,
        model,
        &ur,
        Some((&up, &format!("PWC, sigma = {}", sol.pwc.sigma()))),
        &sol.reference_trajectory,
        Some(&sol.trajectory),
        &grid,
        dir,
    )?;
    plot::bound_plot(
        files,
        &dir.join("bound"),
        &format!(
            "{}: Theorem-1 bound and actual error, sigma = {}",
            model.name(),
            sol.pwc.sigma()
        ),
        &format!("|x~(t) - x*(t)|, {}-norm", problem.norm.label()),
        &sol.theorem1.t,
        &sol.theorem1.bound,
        &sol.theorem1.actual,
    )?;
    Ok(())
}

/// controls.svg/png (reference and PWC per channel) and states.svg/png.
#[allow(clippy::too_many_arguments)] // the batch, the folder and six parts of the comparison
pub(super) fn draw_comparison<S: System>(
    files: &mut OutputBatch,
    model: &S,
    ur: &Signal,
    up: Option<(&Signal, &str)>,
    xr: &Trajectory,
    xp: Option<&Trajectory>,
    grid: &[f64],
    dir: &Path,
) -> pwc::Result<()> {
    let channels: Vec<String> = model.controls().iter().map(with_unit).collect();
    let states: Vec<String> = model.states().iter().map(with_unit).collect();
    let name = model.name();
    plot::controls_plot(
        files,
        &dir.join("controls"),
        &format!("{name}: controls"),
        &channels,
        (&ur.knots, &ur.values),
        up.map(|(s, _)| (s.knots.as_slice(), s.values.as_slice())),
        up.map(|(_, l)| l).unwrap_or("PWC"),
    )?;
    let xr_g = xr.sample_grid(grid);
    let xp_g = xp.map(|x| x.sample_grid(grid));
    let mut runs: Vec<(&str, &[Vec<f64>])> = vec![("reference u*", &xr_g)];
    if let (Some(g), Some((_, l))) = (&xp_g, up) {
        runs.push((l, g));
    }
    plot::states_plot(
        files,
        &dir.join("states"),
        &format!("{name}: states"),
        &states,
        grid,
        &runs,
    )?;
    Ok(())
}
