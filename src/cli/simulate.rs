//! `pwc simulate`: a given PWC control evaluated (against the reference, or for its final state;
//! with an `[ensemble]` on every member), by [`pwc::run::simulate_problem`]; this file writes
//! its outputs.

use super::*;
use pwc::run::{Control, Simulation};

pub(super) fn run_simulate(
    files: &mut OutputBatch,
    p: &Problem,
    control: &Path,
    out: Option<&Path>,
    json_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    // A step that cannot fit in memory is refused before any integration.
    check_work(p, 0, None, true)?;
    let pb = progress_bar(quiet, "simulate");
    let sim = pwc::run::simulate_problem(
        p,
        &Control::Csv {
            path: control,
            field: "--control",
        },
        &log_fn(&pb, quiet),
    );
    pb.finish_and_clear();
    match sim? {
        Simulation::Plain(s) => {
            if let Some(dir) = out {
                files.ensure_dir(dir)?;
                let grid = time_grid(s.problem.horizon_s, 500, &s.signal.knots);
                let runs = [("", &s.trajectory, &s.signal)];
                write_trajectories(files, &s.problem.model, &grid, &runs, "simulated", dir)?;
            }
            write_report(files, &s.report, out, json_out)?;
            let summary = format!(
                "{}: given control with {}, final state {}",
                s.problem.model.name(),
                switchings(s.pwc.sigma()),
                fmt_vec(s.trajectory.final_state())
            );
            finish(quiet, out, json_out, "", &summary);
        }
        Simulation::Evaluated(s) => {
            let mut report = s.report.clone();
            report
                .extra
                .insert("control_file".into(), json!(control.display().to_string()));
            if let Some(dir) = out {
                files.ensure_dir(dir)?;
                s.problem.kind.plots(files, &s.run(), dir)?;
                write_solution_files(files, &s.problem.model, &s.pwc_problem, &s.solution, dir)?;
                if let Some(e) = &s.ensemble {
                    write_ensemble_outputs(files, e, &s.pwc_problem, dir)?;
                }
            }
            let v = serde_json::to_value(&report).context("serialising the report")?;
            write_report(files, &v, out, json_out)?;
            let sol = &s.solution;
            let summary = format!(
                "{}: given control with {}, final error {:.4e} (bound eq. (3) {:.3e}, eq. (16) {:.3e})",
                s.problem.model.name(),
                switchings(sol.pwc.sigma()),
                sol.final_error_norm,
                sol.bounds.bound_theorem1,
                sol.bounds.bound_eq16
            );
            let details = solution_text(&s.problem.control_names(), sol);
            finish(quiet, out, json_out, &details, &summary);
        }
    }
    Ok(())
}
