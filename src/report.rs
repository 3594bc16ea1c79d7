//! The solve report (JSON), with the keys of `docs/report.md` (extended, never renamed).
//!
//! Model-specific keys (the float's lon/lat and miss distances, ODIN's generalized forces) go in
//! `extra`, flattened into the same JSON object.

use crate::bound::BoundFigures;
use crate::optimize::{PwcProblem, Solution, StartOutcome};
use crate::system::System;
use serde::Serialize;

/// The report of one solve.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub model: String,
    pub horizon_s: f64,
    pub switchings: usize,
    /// Strictly increasing, inside (0, horizon) (s).
    pub switching_times_s: Vec<f64>,
    /// `[sigma + 1][m]`: the constant control on each piece, inside the box.
    pub values: Vec<Vec<f64>>,
    pub control_names: Vec<String>,
    pub control_units: Vec<String>,
    pub state_names: Vec<String>,
    pub state_units: Vec<String>,
    pub x0: Vec<f64>,
    pub reference_final_state: Vec<f64>,
    pub final_state: Vec<f64>,
    /// final_state - reference_final_state.
    pub final_error: Vec<f64>,
    /// Euclidean norm of final_error (unweighted, as the paper reports it).
    pub final_error_norm: f64,
    /// ||W final_error||_2: the NLP's objective.
    pub weighted_final_error_norm: f64,
    /// ||W (final_state - aim)||_2 with aim = target_state or reference_final_state: what the NLP
    /// minimised.
    pub objective_norm: f64,
    /// Every bound figure (bound_norm, bound_theorem1, bound_eq16, bound_aposteriori, bound_best,
    /// bound_best_kind, bound_rigorous, their ratios, ...): the solution's, keys flattened.
    #[serde(flatten)]
    pub bounds: BoundFigures,
    /// Instants (s) where some reference component jumps by more than 1% of its range.
    pub reference_switchings: Vec<f64>,
    pub reference_switching_count: usize,
    pub solve_seconds: f64,
    /// Seconds per phase of the solve: reference, nlp (with the guesses), bounds.
    pub phase_seconds: serde_json::Map<String, serde_json::Value>,
    /// Levenberg-Marquardt iterations of the best start.
    pub iterations: usize,
    /// Every start: label, error before and after, iterations, seconds.
    pub starts: Vec<StartOutcome>,
    /// The start that won.
    pub best_start: String,
    pub min_dwell_s: f64,
    pub weights: Vec<f64>,
    /// The final state aimed at when it is not the reference's (objective.target).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_state: Option<Vec<f64>>,
    #[serde(flatten)]
    pub extra: serde_json::Map<String, serde_json::Value>,
}

/// Builds the report of a solution.
pub fn build_report<S: System + ?Sized>(sys: &S, problem: &PwcProblem, sol: &Solution) -> Report {
    let states = sys.states();
    let controls = sys.controls();
    let sw = problem
        .reference
        .truncate(problem.horizon_s)
        .switchings(&problem.lower, &problem.upper);
    Report {
        model: sys.name(),
        horizon_s: problem.horizon_s,
        switchings: sol.pwc.sigma(),
        switching_times_s: sol.pwc.switching_times.clone(),
        values: sol.pwc.values.clone(),
        control_names: controls.iter().map(|q| q.name.clone()).collect(),
        control_units: controls.iter().map(|q| q.unit.clone()).collect(),
        state_names: states.iter().map(|q| q.name.clone()).collect(),
        state_units: states.iter().map(|q| q.unit.clone()).collect(),
        x0: problem.x0.clone(),
        reference_final_state: sol.reference_final_state.clone(),
        final_state: sol.final_state.clone(),
        final_error: sol.final_error.clone(),
        final_error_norm: sol.final_error_norm,
        weighted_final_error_norm: sol.weighted_error_norm,
        objective_norm: sol.objective_norm,
        bounds: sol.bounds.clone(),
        reference_switching_count: sw.len(),
        reference_switchings: sw,
        solve_seconds: sol.solve_seconds,
        phase_seconds: sol
            .phase_seconds
            .iter()
            .map(|(k, v)| (k.clone(), serde_json::json!(v)))
            .collect(),
        iterations: sol.iterations,
        starts: sol.starts.clone(),
        best_start: sol.best_start.clone(),
        min_dwell_s: problem.min_dwell_s,
        weights: problem.weights.clone(),
        target_state: problem.target.clone(),
        extra: serde_json::Map::new(),
    }
}

impl Report {
    /// Pretty JSON. Non-finite numbers (an infinite ratio) become null, as JSON requires.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
    }
}
