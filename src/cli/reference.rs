//! `pwc reference`: the reference control only, with its trajectory and plots.

use super::*;

pub(super) fn run_reference(
    files: &mut OutputBatch,
    p: &Problem,
    out: Option<&Path>,
    json_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    let clock = Instant::now();
    let (p, reference) = reference_of(p, quiet)?;
    let p = &p;
    let ur = reference.signal.clone();
    check_work(p, ur.values.len(), None, quiet)?;
    let settings = settings_of(p);
    let method = settings.method_for(p.horizon_s);
    let xr = integrate(&p.model, &p.x0, &ur, p.horizon_s, method).map_err(|e| blame_expr(p, e))?;
    let switchings = ur.switchings(&p.lower, &p.upper);
    let states = p.model.states();
    let controls = p.model.controls();
    let mut report = json!({
        "model": p.model.name(),
        "horizon_s": p.horizon_s,
        "control_names": controls.iter().map(|q| q.name.clone()).collect::<Vec<_>>(),
        "control_units": controls.iter().map(|q| q.unit.clone()).collect::<Vec<_>>(),
        "state_names": states.iter().map(|q| q.name.clone()).collect::<Vec<_>>(),
        "state_units": states.iter().map(|q| q.unit.clone()).collect::<Vec<_>>(),
        "x0": p.x0,
        "reference_final_state": xr.final_state(),
        "reference_switchings": switchings,
        "reference_switching_count": switchings.len(),
        "reference_knots_s": ur.knots,
        "reference_values": ur.values,
        "seconds": clock.elapsed().as_secs_f64(),
    });
    // What the reference's construction reports (the planner's predicted miss, ...).
    if let Value::Object(m) = &mut report {
        for (k, v) in &reference.extra {
            m.entry(k.clone()).or_insert_with(|| v.clone());
        }
    }
    if let Some(dir) = out {
        files.ensure_dir(dir)?;
        files.write(&dir.join("reference.csv"), ur.to_csv().as_bytes())?;
        let grid = time_grid(p.horizon_s, 500, &ur.knots);
        write_trajectories(files, &p.model, &grid, &[("", &xr, &ur)], "reference", dir)?;
        draw_comparison(files, &p.model, &ur, None, &xr, None, &grid, dir)?;
    }
    write_report(files, &report, out, json_out)?;
    let details = format!(
        "reference final state: {}\nreference switchings ({}): {}",
        fmt_vec(xr.final_state()),
        switchings.len(),
        fmt_vec(&switchings)
    );
    let summary = format!(
        "{}: reference with {} pieces, {} switchings, final state {}",
        p.model.name(),
        ur.values.len(),
        switchings.len(),
        fmt_vec(xr.final_state())
    );
    finish(quiet, out, json_out, &details, &summary);
    Ok(())
}
