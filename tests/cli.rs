//! End-to-end tests of the `pwc` binary: the examples solve, simulate and sweep with the
//! interface's report keys and files (bad input: tests/cli_errors.rs).

use serde_json::Value;

mod common;
use common::{bin, examples, read_json, run, stderr};

/// A fresh scratch folder per test.
fn scratch(name: &str) -> common::Scratch {
    common::scratch_in("cli", name)
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn help_has_examples() {
    let o = run(&["--help"]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    for cmd in [
        "pwc solve",
        "pwc reference",
        "pwc simulate",
        "pwc sweep",
        "pwc demo",
    ] {
        assert!(s.contains(cmd), "{cmd} missing in --help");
    }
    for sub in ["demo", "solve", "reference", "simulate", "sweep"] {
        let o = run(&[sub, "--help"]);
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("Example:"),
            "{sub} --help has no example"
        );
    }
}

// ---- the examples ---------------------------------------------------------------------------

fn check_report(r: &Value, sigma: usize, horizon: f64, lower: f64, upper: f64) {
    for key in [
        "model",
        "horizon_s",
        "switchings",
        "switching_times_s",
        "values",
        "control_names",
        "x0",
        "reference_final_state",
        "final_state",
        "final_error",
        "final_error_norm",
        "bound_theorem1",
        "bound_eq16",
        "bound_best",
        "bound_best_kind",
        "bound_rigorous",
        "reference_switchings",
        "solve_seconds",
        "iterations",
        "starts",
    ] {
        assert!(r.get(key).is_some(), "report key {key} missing");
    }
    assert_eq!(r["switchings"].as_u64(), Some(sigma as u64));
    assert_eq!(r["horizon_s"].as_f64(), Some(horizon));
    let ts = nums(&r["switching_times_s"]);
    assert_eq!(ts.len(), sigma);
    assert!(
        ts.windows(2).all(|w| w[0] < w[1]) && ts.iter().all(|&t| t > 0.0 && t < horizon),
        "{ts:?}"
    );
    let values = r["values"].as_array().unwrap();
    assert_eq!(values.len(), sigma + 1);
    for v in values {
        assert!(
            nums(v)
                .iter()
                .all(|&x| x >= lower - 1e-9 && x <= upper + 1e-9),
            "{v}"
        );
    }
    let (xf, xr, e) = (
        nums(&r["final_state"]),
        nums(&r["reference_final_state"]),
        nums(&r["final_error"]),
    );
    for i in 0..xf.len() {
        assert!((e[i] - (xf[i] - xr[i])).abs() < 1e-12);
    }
    let norm = e.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!((norm - r["final_error_norm"].as_f64().unwrap()).abs() < 1e-12);
}

#[test]
fn solve_double_integrator_example_writes_everything() {
    let d = scratch("solve-di");
    let out = d.join("out");
    let o = run(&[
        "solve",
        examples().join("double_integrator.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read_json(&out.join("report.json"));
    check_report(&r, 2, 4.0, -1.0, 1.0);
    // 2 switchings, 3 values: 5 unknowns for 2 final states: the reference's final state is reached.
    assert!(
        r["final_error_norm"].as_f64().unwrap() < 1e-6,
        "{}",
        r["final_error_norm"]
    );
    assert!(r["bound_theorem1"].as_f64().unwrap() >= r["final_error_norm"].as_f64().unwrap());
    // A linear model: the validated and the a-posteriori bound are the error itself (to
    // rounding) and proven.
    let err = r["final_error_norm"].as_f64().unwrap();
    for key in ["bound_best", "bound_validated", "bound_aposteriori"] {
        let b = r[key].as_f64().unwrap();
        assert!(b >= err && b <= err + 1e-9, "{key} {b} vs {err}");
    }
    assert_eq!(r["bound_best_kind"].as_str(), Some("validated"));
    assert_eq!(r["bound_rigorous"].as_bool(), Some(true));
    assert_eq!(
        nums(&r["reference_switchings"]),
        vec![0.5, 0.8, 1.5, 2.5, 3.0]
    );
    // The bang-bang reference of examples/bang_bang.csv ends at x = 0.99 m, v = -0.6 m/s.
    let xr = nums(&r["reference_final_state"]);
    assert!(
        (xr[0] - 0.99).abs() < 1e-9 && (xr[1] + 0.6).abs() < 1e-9,
        "{xr:?}"
    );
    for f in [
        "report.json",
        "pwc.csv",
        "reference.csv",
        "trajectory.csv",
        "controls.svg",
        "controls.png",
        "states.svg",
        "states.png",
        "bound.svg",
        "bound.png",
    ] {
        let m = std::fs::metadata(out.join(f)).unwrap_or_else(|_| panic!("{f} missing"));
        assert!(m.len() > 50, "{f} is nearly empty");
    }
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(
        traj.starts_with("t,x,v,u,ref_x,ref_v,ref_u\n"),
        "{}",
        &traj[..60]
    );
    // simulate the written control: the same final state.
    let o = run(&[
        "simulate",
        examples().join("double_integrator.toml").to_str().unwrap(),
        "--control",
        out.join("pwc.csv").to_str().unwrap(),
        "--json",
        "-",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: Value = serde_json::from_slice(&o.stdout).unwrap();
    check_report(&s, 2, 4.0, -1.0, 1.0);
    let (a, b) = (nums(&r["final_state"]), nums(&s["final_state"]));
    assert!(
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-9),
        "{a:?} vs {b:?}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn solve_linear_example_json_to_stdout_and_override() {
    let o = run(&[
        "solve",
        examples().join("linear.toml").to_str().unwrap(),
        "--switchings",
        "1",
        "--json",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).expect("stdout is only the JSON report");
    check_report(&r, 1, 4.0, -1.0, 1.0);
    assert_eq!(r["model"], "linear");
    assert!(
        stderr(&o).contains("sigma = 1"),
        "summary on stderr: {}",
        stderr(&o)
    );
}

#[test]
fn solve_pendulum_example() {
    let o = run(&[
        "solve",
        examples().join("pendulum.toml").to_str().unwrap(),
        "--json",
        "-",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    check_report(&r, 2, 3.0, -2.0, 2.0);
    assert_eq!(r["model"], "pendulum");
    assert!(
        r["final_error_norm"].as_f64().unwrap() < 1e-4,
        "{}",
        r["final_error_norm"]
    );
}

#[test]
fn reference_command() {
    let d = scratch("reference");
    let out = d.join("ref");
    let o = run(&[
        "reference",
        examples().join("drag.toml").to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read_json(&out.join("report.json"));
    assert_eq!(r["model"], "expr");
    assert_eq!(nums(&r["reference_switchings"]).len(), 5);
    for f in [
        "reference.csv",
        "trajectory.csv",
        "controls.png",
        "states.svg",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn sweep_command() {
    let d = scratch("sweep");
    let out = d.join("sw");
    let o = run(&[
        "sweep",
        examples().join("linear.toml").to_str().unwrap(),
        "--switchings",
        "0..2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("sigma") && table.contains("final error"),
        "{table}"
    );
    let r = read_json(&out.join("sweep.json"));
    let results = r["results"].as_array().unwrap();
    assert_eq!(results.len(), 3);
    let errs: Vec<f64> = results
        .iter()
        .map(|x| x["final_error_norm"].as_f64().unwrap())
        .collect();
    // sigma = 0 (one constant value, 1 unknown for 2 states) cannot reach the final state; sigma = 2 does.
    assert!(errs[0] > 0.1 && errs[2] < 1e-6, "{errs:?}");
    // Eq. (16) a priori (from the reference alone) for every count, above the errors reached.
    for (x, e) in results.iter().zip(&errs) {
        let a = x["bound_eq16_apriori"].as_f64().unwrap();
        assert!(a.is_finite() && a >= *e, "a priori {a} < error {e}");
    }
    assert_eq!(r["apriori"].as_array().unwrap().len(), 3);
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert!(csv.lines().next().unwrap().ends_with(",bound_eq16_apriori"));
    for f in ["sweep.csv", "sweep.svg", "sweep.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn float_example_reaches_the_goal_with_few_switchings() {
    let d = scratch("float");
    let out = d.join("out");
    let o = run(&[
        "solve",
        examples().join("float.toml").to_str().unwrap(),
        "--switchings",
        "6",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read_json(&out.join("report.json"));
    check_report(&r, 6, 72.0 * 3600.0, 0.0, 2000.0);
    assert_eq!(r["model"], "float");
    for key in [
        "start_lonlat",
        "goal_lonlat",
        "final_lonlat",
        "miss_m",
        "reference_miss_m",
        "reference_final_lonlat",
        "depths_m",
    ] {
        assert!(r.get(key).is_some(), "float key {key} missing");
    }
    assert!(
        r["miss_m"].as_f64().unwrap() < 400.0,
        "miss {}",
        r["miss_m"]
    );
    assert!(r["reference_switching_count"].as_u64().unwrap() > 20);
    assert_eq!(nums(&r["depths_m"]).len(), 7);
    assert!(out.join("track.png").exists() && out.join("track.svg").exists());
    std::fs::remove_dir_all(&d).unwrap();
}

/// The ODIN demo end to end (a few seconds in release, as CI runs the tests; minutes in debug).
#[test]
fn demo_odin_end_to_end() {
    let d = scratch("odin");
    let out = d.join("out");
    let o = run(&["demo", "odin", "--out", out.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read_json(&out.join("report.json"));
    let t = r["horizon_s"].as_f64().unwrap();
    check_report(&r, 2, t, -5.83, 5.83);
    assert!((t - r["reference_time_optimal_s"].as_f64().unwrap()).abs() < 1e-12);
    assert!(t > 16.0 && t < 18.5, "T* = {t}");
    assert_eq!(r["generalized_forces"].as_array().unwrap().len(), 3);
    assert!(r["final_error_norm"].as_f64().unwrap() < 1.0);
    // The whole experiment: sigma = 2 and 10, the opposite guesses; the plots of Figs. 1-4.
    let x = &r["experiment"];
    assert_eq!(x["solves"].as_array().unwrap().len(), 2);
    assert!(
        x["solves"][1]["final_error_norm"].as_f64().unwrap()
            < r["final_error_norm"].as_f64().unwrap()
    );
    assert!(x["opposite_guesses"]["relative_difference_percent"]
        .as_f64()
        .unwrap()
        .is_finite());
    for f in [
        "controls.png",
        "controls.svg",
        "forces.png",
        "states.png",
        "bound.png",
        "experiment.json",
        "pwc.csv",
        "reference.csv",
        "trajectory.csv",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn demo_float_runs_on_embedded_defaults() {
    // From an empty folder: nothing outside the binary is read.
    let d = scratch("demo-float");
    let o = bin()
        .current_dir(&d)
        .args([
            "demo",
            "float",
            "--switchings",
            "3",
            "--json",
            "-",
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    check_report(&r, 3, 72.0 * 3600.0, 0.0, 2000.0);
    assert!(r["miss_m"].as_f64().is_some());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn the_time_optimal_target_miss_is_the_reported_final_states_distance_from_the_target() {
    // docs/report.md: reference_target_miss is the distance of reference_final_state (on the
    // solve's step_s grid) from the target; the construction's own miss (its finer grid) is
    // reference_target_miss_construction. They used to be one number, the construction's.
    let d = scratch("to-miss");
    let text = std::fs::read_to_string(examples().join("double_integrator.toml"))
        .unwrap()
        .replace(
            "csv = \"bang_bang.csv\"",
            "kind = \"time-optimal\"\ntarget = [1.0, 0.0]",
        )
        .replace("step_s = 0.01", "step_s = 0.3");
    assert!(text.contains("time-optimal") && text.contains("step_s = 0.3"));
    let p = d.join("to.toml");
    std::fs::write(&p, text).unwrap();
    for cmd in ["reference", "solve"] {
        let j = d.join(format!("{cmd}.json"));
        let o = run(&[
            cmd,
            p.to_str().unwrap(),
            "--json",
            j.to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(0), "{cmd}: {}", stderr(&o));
        let r = read_json(&j);
        let (x, target) = (
            nums(&r["reference_final_state"]),
            nums(&r["reference_target"]),
        );
        let distance = x
            .iter()
            .zip(&target)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let miss = r["reference_target_miss"].as_f64().unwrap();
        assert!(
            (miss - distance).abs() <= 1e-12 * (1.0 + distance),
            "{cmd}: {miss} vs {distance}"
        );
        let own = r["reference_target_miss_construction"].as_f64().unwrap();
        assert!(
            own <= 1e-5,
            "{cmd}: the construction reached its target to {own}"
        );
    }
}
