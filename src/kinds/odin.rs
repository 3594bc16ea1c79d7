//! `kind = "odin"`: the ODIN 6-DOF AUV (paper, Section IV.A, eq. 20; `docs/models.md`), any
//! parameter of [`OdinParams`] by name (`tmax = 5.83`, `dq = 82.435`, ...). Its time-optimal
//! reference defaults to the paper's target; its report keys are the generalized forces
//! u = B T of each piece and the final error in the paper's units; its plot, the forces
//! (the paper's Figs. 1-2).

use super::{BuildContext, ModelKind, Run};
use crate::error::{Error, Result};
use crate::models::odin::{Odin as OdinModel, OdinParams};
use crate::models::AnyModel;
use crate::optimize::{PwcProblem, Solution};
use crate::output::OutputBatch;
use crate::plot;
use crate::reference::{TimeOptimal, ODIN_PAPER_TARGET, ODIN_PAPER_TIME_S};
use serde_json::{json, Map, Value};
use std::path::Path;

#[derive(Debug)]
pub struct Odin;

/// The generalized forces' channel names and units.
const FORCE_NAMES: [&str; 6] = ["X [N]", "Y [N]", "Z [N]", "K [N m]", "M [N m]", "N [N m]"];

impl ModelKind for Odin {
    fn name(&self) -> &'static str {
        "odin"
    }
    fn keys(&self) -> Vec<String> {
        toml::Table::try_from(OdinParams::default())
            .map(|t| t.keys().cloned().collect())
            .unwrap_or_default()
    }
    fn build(&self, table: &toml::Table, _ctx: &BuildContext) -> Result<AnyModel> {
        let mut t = table.clone();
        t.remove("kind");
        let params: OdinParams = super::typed(&t)?;
        Ok(OdinModel::new(params)?.into())
    }
    fn default_time_optimal_target(&self) -> Option<Vec<f64>> {
        Some(ODIN_PAPER_TARGET.to_vec())
    }
    fn report_keys(&self, run: &Run) -> Result<Map<String, Value>> {
        let AnyModel::Odin(odin) = &run.problem.model else {
            return Err(Error::Model("kind odin without an ODIN model".into()));
        };
        Ok(odin_report_keys(
            odin,
            run.reference.time_optimal.as_ref(),
            run.solution,
        ))
    }
    fn plots(&self, files: &mut OutputBatch, run: &Run, dir: &Path) -> Result<()> {
        match &run.problem.model {
            AnyModel::Odin(odin) => forces_plot(files, odin, run.pwc_problem, run.solution, dir),
            _ => Ok(()),
        }
    }
}

/// The ODIN keys of the report: generalized forces u = B T per piece (N, N m), the final error in
/// the paper's units (cm, deg, cm/s, deg/s) and, with a time-optimal reference, its minimum time
/// (s) against the paper's and its target miss.
pub fn odin_report_keys(
    odin: &OdinModel,
    reference: Option<&TimeOptimal>,
    sol: &Solution,
) -> Map<String, Value> {
    let e = &sol.final_error;
    let cm = |i: usize| e[i] * 100.0;
    let deg = |i: usize| e[i].to_degrees();
    let norm3 = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let mut m = Map::new();
    m.insert(
        "generalized_forces".into(),
        json!(sol
            .pwc
            .values
            .iter()
            .map(|t| odin.generalized_forces(t).to_vec())
            .collect::<Vec<_>>()),
    );
    m.insert("generalized_force_names".into(), json!(FORCE_NAMES));
    if let Some(r) = reference {
        m.extend(crate::problem::time_optimal_keys(
            r,
            &sol.reference_final_state,
        ));
        m.insert("paper_time_optimal_s".into(), json!(ODIN_PAPER_TIME_S));
    }
    m.insert(
        "final_error_paper_units".into(),
        json!({
            "position_cm": [cm(0), cm(1), cm(2)],
            "attitude_deg": [deg(3), deg(4), deg(5)],
            "velocity_cm_s": [cm(6), cm(7), cm(8)],
            "rate_deg_s": [deg(9), deg(10), deg(11)],
            "position_norm_cm": norm3([cm(0), cm(1), cm(2)]),
            "attitude_norm_deg": norm3([deg(3), deg(4), deg(5)]),
            "velocity_norm_cm_s": norm3([cm(6), cm(7), cm(8)]),
            "rate_norm_deg_s": norm3([deg(9), deg(10), deg(11)]),
        }),
    );
    m
}

/// ODIN's generalized forces u = B T of the reference and of the PWC control (the paper's
/// Figs. 1-2), as forces.svg/png in `dir`.
pub fn forces_plot(
    files: &mut OutputBatch,
    odin: &OdinModel,
    problem: &PwcProblem,
    sol: &Solution,
    dir: &Path,
) -> Result<()> {
    let ur = problem.reference.truncate(problem.horizon_s);
    let forces = |v: &[Vec<f64>]| {
        v.iter()
            .map(|t| odin.generalized_forces(t).to_vec())
            .collect::<Vec<_>>()
    };
    let up = sol.pwc.to_signal(&ur.names);
    let channels: Vec<String> = FORCE_NAMES.iter().map(|s| s.to_string()).collect();
    plot::controls_plot(
        files,
        &dir.join("forces"),
        "odin: generalized forces u = B T (paper, Figs. 1-2)",
        &channels,
        (&ur.knots, &forces(&ur.values)),
        Some((&up.knots, &forces(&up.values))),
        &format!("PWC, sigma = {}", sol.pwc.sigma()),
    )?;
    Ok(())
}
