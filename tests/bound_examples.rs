//! Every bound against the actual error on every shipped example (examples/*.toml, solved from
//! the command line at 1 or 2 switchings): the validated bound, the a-posteriori (tube) bound
//! and Theorem 1 (scaled and unscaled) are never below the final error, `bound_best` is the
//! smallest of them, and it is rigorous on every example (all their models are interval-exact,
//! the float's z-level currents included): the validated one, within 1e-6 of the error (or of
//! rounding size). The float where the error is real (the planner's goal as the target, so
//! that the PWC control does not land on the reference's end point): `bound_best` within 10x,
//! and the tube bound refined (`[solver] bound_tube_pieces = 32`) too.
//! Eq. (16) is about the midrange control of the returned switching times, not the returned
//! control (`tests/bound.rs` checks it against that control).

mod common;

use common::{examples, ok, read_json, run, scratch_in};
use serde_json::Value;
use std::path::Path;

/// Solves `file` at `switchings` into a scratch folder and returns its report.
fn solve(file: &Path, switchings: usize, name: &str) -> Value {
    let out = scratch_in("bound_examples", name);
    let o = run(&[
        "solve",
        file.to_str().unwrap(),
        "--switchings",
        &switchings.to_string(),
        "--out",
        out.to_str().unwrap(),
    ]);
    ok(&o);
    read_json(&out.join("report.json"))
}

fn num(r: &Value, key: &str) -> f64 {
    r[key]
        .as_f64()
        .unwrap_or_else(|| panic!("report lacks the number {key}"))
}

/// The bounds of a report against its final error (both in the bound norm); returns
/// bound_best / error.
fn check_bounds(name: &str, r: &Value) -> f64 {
    let error = num(r, "final_error_in_bound_norm");
    let mut smallest = f64::INFINITY;
    for key in [
        "bound_validated",
        "bound_aposteriori",
        "bound_theorem1",
        "bound_theorem1_unscaled",
    ] {
        let b = num(r, key);
        assert!(b >= error, "{name}: {key} {b} < the final error {error}");
        smallest = smallest.min(b);
    }
    let best = num(r, "bound_best");
    assert_eq!(best, smallest, "{name}: bound_best is not the smallest");
    assert!(
        r["bound_rigorous"].as_bool() == Some(true) && r["bound_best_kind"] == "validated",
        "{name}: bound_best {best} ({}) is not rigorous",
        r["bound_best_kind"]
    );
    // The validated bound: the error to within its rounding (the states' size times ~1e-13).
    let scale = r["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap().abs())
        .fold(1.0, f64::max);
    assert!(
        best <= error * (1.0 + 1e-6) + 1e-11 * scale,
        "{name}: bound_validated {best} against the error {error}"
    );
    best / error
}

fn example(name: &str, switchings: usize) -> f64 {
    let r = solve(&examples().join(format!("{name}.toml")), switchings, name);
    check_bounds(name, &r)
}

#[test]
fn linear_examples() {
    for name in ["linear", "double_integrator"] {
        // The a-posteriori bound of a linear system is its error to rounding.
        let ratio = example(name, 2);
        assert!(ratio.is_finite(), "{name}: {ratio}");
    }
}

#[test]
fn nonlinear_examples() {
    for name in ["pendulum", "drag", "odin"] {
        example(name, 2);
    }
}

#[test]
fn ensemble_examples() {
    for name in ["odin_ensemble", "float_ensemble", "float_two_models"] {
        example(name, 1);
    }
}

#[test]
fn the_float_examples_and_where_the_error_is_real() {
    // At 2 switchings against the planner's end point the PWC track lands on it (an error of
    // rounding size, 1e-8 m): the bound is rigorous and holds, but is second order in the
    // 8.7 km the two tracks part on the way, so no ratio is asked of it.
    example("float", 2);
    // With vertical transit (w_max) both tracks fly the ramps; aiming at the goal, the error
    // is the reference's own miss.
    let transit = example("float_transit", 2);
    assert!(transit <= 10.0, "float_transit: {transit}x");
    // The float of float.toml aiming at the goal: the error is the planner's miss (174 m).
    let dir = scratch_in("bound_examples", "float_goal");
    let file = dir.join("float_goal.toml");
    let text = std::fs::read_to_string(examples().join("float.toml")).unwrap();
    let text = if text.contains("[solver]") {
        text.replace("[solver]", "[solver]\nbound_tube_pieces = 32")
    } else {
        format!("{text}\n[solver]\nbound_tube_pieces = 32\n")
    };
    std::fs::write(&file, format!("{text}\n[objective]\ntarget = \"goal\"\n")).unwrap();
    let r = solve(&file, 2, "float_goal_run");
    let ratio = check_bounds("float aiming at the goal", &r);
    assert!(num(&r, "final_error_in_bound_norm") > 100.0);
    assert!(ratio <= 10.0, "float aiming at the goal: {ratio}x");
    let tube = num(&r, "bound_aposteriori_ratio");
    assert!(
        tube <= 10.0,
        "float aiming at the goal, tube bound refined: {tube}x"
    );
}
