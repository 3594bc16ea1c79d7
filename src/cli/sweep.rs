//! `pwc sweep`: one solve per switching count, the table and its plot.

use super::*;

pub(super) fn run_sweep(
    files: &mut OutputBatch,
    p: &Problem,
    sigmas: &[usize],
    out: Option<&Path>,
    json_out: Option<&Path>,
    quiet: bool,
) -> Result<()> {
    pwc::run::no_ensemble_sweep(p)?;
    for &s in sigmas {
        p.sigma(Some(s))?;
    }
    let (p, reference) = reference_of(p, quiet)?;
    let p = &p;
    for &s in sigmas {
        p.sigma(Some(s))?;
    }
    let problem = pwc_problem(p, reference.signal.clone(), sigmas[0])?;
    problem.validate(&p.model)?;
    let settings = settings_of(p);
    optimize::check_counts(&problem, &settings, sigmas)?;
    // (check_counts refused counts beyond optimize::MAX_SWITCHINGS.)
    let largest = sigmas.iter().copied().max();
    check_work(p, reference.signal.values.len(), largest, quiet)?;
    let pb = progress_bar(quiet, "sweep");
    pb.set_length(sigmas.len() as u64);
    let results: Vec<(usize, pwc::Result<Solution>)> =
        optimize::sweep(&p.model, &problem, sigmas, &settings, &progress_fn(&pb))
            .into_iter()
            .map(|(s, r)| (s, r.map_err(|e| blame_expr(p, e))))
            .collect();
    pb.finish_and_clear();
    // Eq. (16) for every count from the reference alone (what the sweep could be planned with).
    let apriori = optimize::sweep_apriori(&p.model, &problem, sigmas, &settings)
        .map_err(|e| blame_expr(p, e))
        .context("sweep: eq. (16) a priori")?;
    let apriori_of = |s: usize| apriori.iter().find(|a| a.switchings == s);

    let mut table = format!(
        "{:>6} {:>14} {:>14} {:>14} {:>14} {:>10}\n",
        "sigma", "final error", "bound (3)", "bound (16)", "a priori (16)", "seconds"
    );
    let csv_header: Vec<String> = [
        "sigma",
        "final_error_norm",
        "bound_theorem1",
        "bound_eq16",
        "solve_seconds",
        "iterations",
        "error",
        "bound_eq16_apriori",
    ]
    .map(String::from)
    .to_vec();
    let mut csv_rows: Vec<Vec<String>> = vec![];
    let mut reports = vec![];
    let (mut ok_s, mut err_v, mut b1, mut b16) = (vec![], vec![], vec![], vec![]);
    let a16: Vec<f64> = results
        .iter()
        .filter(|(_, r)| r.is_ok())
        .map(|(s, _)| apriori_of(*s).map_or(f64::NAN, |a| a.bound))
        .collect();
    let mut failed = vec![];
    for (s, r) in &results {
        let a = apriori_of(*s);
        let a_bound = a.map_or(f64::NAN, |a| a.bound);
        // The CSV cell: empty where the count has no a-priori figure (docs/report.md).
        let a_cell = a.map_or(String::new(), |a| format!("{:?}", a.bound));
        match r {
            Ok(sol) => {
                table.push_str(&format!(
                    "{s:>6} {:>14.6e} {:>14.6e} {:>14.6e} {:>14.6e} {:>10.2}\n",
                    sol.final_error_norm,
                    sol.bounds.bound_theorem1,
                    sol.bounds.bound_eq16,
                    a_bound,
                    sol.solve_seconds
                ));
                csv_rows.push(vec![
                    s.to_string(),
                    format!("{:?}", sol.final_error_norm),
                    format!("{:?}", sol.bounds.bound_theorem1),
                    format!("{:?}", sol.bounds.bound_eq16),
                    format!("{:?}", sol.solve_seconds),
                    sol.iterations.to_string(),
                    String::new(),
                    a_cell.clone(),
                ]);
                let pr = PwcProblem {
                    sigma: *s,
                    ..problem.clone()
                };
                let mut report = build_report(&p.model, &pr, sol);
                model_extras(files, p, &reference, &pr, sol, &mut report, None)?;
                let mut value = serde_json::to_value(&report).context("serialising a report")?;
                if let (Some(a), Some(obj)) = (a, value.as_object_mut()) {
                    obj.insert("bound_eq16_apriori".into(), json!(a.bound));
                    obj.insert("bound_eq16_apriori_direct".into(), json!(a.bound_direct));
                    obj.insert(
                        "bound_eq16_apriori_switching_times_s".into(),
                        json!(a.switching_times_s),
                    );
                    obj.insert("bound_eq16_apriori_times".into(), json!(a.times_kind));
                }
                reports.push(value);
                ok_s.push(*s);
                err_v.push(sol.final_error_norm);
                b1.push(sol.bounds.bound_theorem1);
                b16.push(sol.bounds.bound_eq16);
            }
            Err(e) => {
                table.push_str(&format!("{s:>6}  failed: {e}\n"));
                let mut row = vec![String::new(); 8];
                row[0] = s.to_string();
                row[6] = e.to_string();
                row[7] = a_cell.clone();
                csv_rows.push(row);
                failed.push((*s, e.clone()));
            }
        }
    }
    let value = json!({
        "model": p.model.name(),
        "horizon_s": p.horizon_s,
        "switchings": results.iter().map(|(s, _)| *s).collect::<Vec<_>>(),
        "results": reports,
        "apriori": apriori,
        "failed": failed.iter().map(|(s, e)| json!({"switchings": s, "error": e.to_string()})).collect::<Vec<_>>(),
    });
    if let Some(dir) = out {
        files.ensure_dir(dir)?;
        files.write(&dir.join("sweep.csv"), &csv_table(&csv_header, &csv_rows))?;
        files.write_json(&dir.join("sweep.json"), &value)?;
        if !ok_s.is_empty() {
            plot::sweep_plot(
                files,
                &dir.join("sweep"),
                &format!(
                    "{}: final error against the number of switchings",
                    p.model.name()
                ),
                "final error |x~(T) - x*(T)|",
                &ok_s,
                &[
                    ("final error", &err_v),
                    ("bound eq. (3)", &b1),
                    ("bound eq. (16)", &b16),
                    ("eq. (16) a priori", &a16),
                ],
            )?;
        }
    }
    if let Some(j) = json_out {
        files.write_json(j, &value)?;
    }
    let best = ok_s
        .iter()
        .zip(&err_v)
        .min_by(|a, b| a.1.partial_cmp(b.1).unwrap());
    let summary = format!(
        "{}: sweep of {} counts, {} solved{}{}",
        p.model.name(),
        results.len(),
        ok_s.len(),
        best.map(|(s, e)| format!(", smallest final error {e:.4e} at sigma = {s}"))
            .unwrap_or_default(),
        out.map(|d| format!(", outputs in {}", d.display()))
            .unwrap_or_default()
    );
    if !quiet && !to_stdout(json_out) {
        say_after_commit(false, table);
    }
    finish(quiet, out, json_out, "", &summary);
    if let Some((s, e)) = failed.into_iter().next() {
        // The solved counts' results are written all the same (and the summary said).
        let e = anyhow::Error::new(e)
            .context(format!("sweep: the solve with {} failed", switchings(s)));
        return Err(AfterOutputs(e).into());
    }
    Ok(())
}
