//! `pwc demo odin|float`: the paper's experiments on embedded defaults, written like a solve.

use super::*;

/// Writes a demo's output files into a folder.
pub(super) type FileWriter = Box<dyn Fn(&mut OutputBatch, &Path) -> pwc::Result<()>>;

/// `pwc demo odin|float`: the paper's experiments of [`pwc::experiments`] on embedded
/// defaults (ODIN's spec parameters and its time-optimal reference; the float's default scenario
/// on the MET Norway currents embedded in the library), written like a solve.
/// The demos run the paper's experiments ([`pwc::experiments`]): ODIN with the requested
/// sigma (default 2) and 10, the opposite-guesses check and an optional sweep; the float with the
/// requested sigma (default 8, the paper's), the initial-guess experiment (10 switchings) and an
/// optional sweep (aimed at the reference's final state and at the goal). The headline solve is
/// report.json; everything else is its `experiment` key and experiment.json.
pub(super) fn run_demo(
    files: &mut OutputBatch,
    which: Demo,
    sweep_sigmas: &[usize],
    args: &SolveArgs,
) -> Result<()> {
    if args.switchings == Some(Switchings::Auto) {
        return Err(Error::input(
            "--switchings",
            "\"auto\" is for `pwc solve`: e.g. pwc solve examples/float.toml --switchings auto (the demo's problem file); the demo takes a count",
        )
        .into());
    }
    let pb = progress_bar(
        args.quiet,
        &format!(
            "demo {}",
            match which {
                Demo::Odin => "odin",
                Demo::Float => "float",
            }
        ),
    );
    let log = |m: &str| pb.set_message(m.to_string());
    let progress = progress_fn(&pb);
    let (name, problem, sol, mut report, extra_files, experiment, sweep_rows): (
        String,
        PwcProblem,
        Solution,
        Report,
        FileWriter,
        serde_json::Value,
        Vec<pwc::experiments::SweepRow>,
    );
    match which {
        Demo::Odin => {
            let sigma = args.count().unwrap_or(2);
            let sigmas: Vec<usize> = if sigma == 10 {
                vec![10]
            } else {
                vec![sigma, 10]
            };
            let e = pwc::experiments::odin(
                pwc::models::odin::Odin::default(),
                &sigmas,
                sweep_sigmas,
                true,
                &pwc::experiments::odin_settings(),
                &log,
                &progress,
            );
            pb.finish_and_clear();
            let e = e.context("demo odin")?;
            experiment = pwc::experiments::odin_summary(&e);
            sweep_rows = e.sweep.clone();
            let mut solves = e.solves.into_iter();
            let (p, s, r) = solves.next().context("demo odin: no solve")?;
            name = "odin".into();
            (problem, sol, report) = (p, s, r);
            let odin = e.odin;
            let (pp, ss) = (problem.clone(), sol.clone());
            extra_files = Box::new(move |files: &mut OutputBatch, dir: &Path| {
                write_solution_files(files, &odin, &pp, &ss, dir)?;
                pwc::kinds::forces_plot(files, &odin, &pp, &ss, dir)
            });
        }
        Demo::Float => {
            let sigma = args.count().unwrap_or(8);
            let e = pwc::experiments::float(
                pwc::planner::FloatScenario::default(),
                pwc::assets::arctic20()?,
                sigma,
                sweep_sigmas,
                Some(10),
                &SolveSettings::default(),
                &log,
                &progress,
            );
            pb.finish_and_clear();
            let e = e.context("demo float")?;
            experiment = pwc::experiments::float_summary(&e);
            sweep_rows = e.sweep_goal.clone();
            name = "float".into();
            (problem, sol, report) = (e.problem, e.solution, e.report);
            let (float, sc) = (e.float, e.scenario);
            let (pp, ss) = (problem.clone(), sol.clone());
            extra_files = Box::new(move |files: &mut OutputBatch, dir: &Path| {
                write_solution_files(files, &float, &pp, &ss, dir)?;
                pwc::kinds::float_map(
                    files,
                    &float,
                    Some(sc.start_lonlat),
                    Some(sc.goal_lonlat),
                    sc.tolerance_m,
                    &ss,
                    dir,
                )
            });
        }
    }
    report.extra.insert("experiment".into(), experiment.clone());
    let value = serde_json::to_value(&report).context("serialising the report")?;
    if let Some(dir) = &args.out {
        files.ensure_dir(dir)?;
        extra_files(files, dir)?;
        files.write_json(&dir.join("experiment.json"), &experiment)?;
        if !sweep_rows.is_empty() {
            let sigmas: Vec<usize> = sweep_rows.iter().map(|r| r.switchings).collect();
            let err: Vec<f64> = sweep_rows
                .iter()
                .map(|r| r.miss_m.unwrap_or(r.final_error_norm))
                .collect();
            let b1: Vec<f64> = sweep_rows.iter().map(|r| r.bound_theorem1).collect();
            let a16: Vec<f64> = sweep_rows.iter().map(|r| r.bound_eq16_apriori).collect();
            let label = if name == "float" {
                "miss to the goal [m]"
            } else {
                "final error"
            };
            plot::sweep_plot(
                files,
                &dir.join("sweep"),
                &format!("{name}: final error against the number of switchings"),
                label,
                &sigmas,
                &[
                    (label, &err),
                    ("bound eq. (3)", &b1),
                    ("eq. (16) a priori", &a16),
                ],
            )?;
        }
    }
    if !args.quiet {
        note(&pwc::experiments::summary_text(&experiment));
    }
    write_report(files, &value, args.out.as_deref(), args.json.as_deref())?;
    let summary = format!(
        "demo {name}: sigma = {}, final error {:.4e} (bound eq. (3) {:.3e}, eq. (16) {:.3e}), horizon {}, {:.2} s{}",
        sol.pwc.sigma(),
        sol.final_error_norm,
        sol.bounds.bound_theorem1,
        sol.bounds.bound_eq16,
        fmt_duration(problem.horizon_s),
        sol.solve_seconds,
        args.out.as_ref().map(|d| format!(", outputs in {}", d.display())).unwrap_or_default()
    );
    let names: Vec<String> = report.control_names.clone();
    finish(
        args.quiet,
        args.out.as_deref(),
        args.json.as_deref(),
        &solution_text(&names, &sol),
        &summary,
    );
    Ok(())
}
