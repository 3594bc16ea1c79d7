//! End-to-end tests of the `pwc` binary: the examples solve, simulate and sweep with the
//! interface's report keys and files; every kind of bad input exits with 2, names the field and
//! leaves no report behind.

use serde_json::Value;
use std::path::PathBuf;

mod common;
use common::{bin, examples, read_json, run, stderr};

/// A fresh scratch folder per test.
fn scratch(name: &str) -> PathBuf {
    common::scratch_in("cli", name)
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

const DI: &str = r#"
[model]
kind = "expr"
states = ["x", "v"]
controls = ["u"]
rhs = ["v", "u"]
[problem]
x0 = [0.0, 0.0]
horizon = 4.0
switchings = 2
[reference]
csv = "ref.csv"
[solver]
step_s = 0.02
"#;

const REF: &str = "t,u\n0,1\n0.5,-1\n0.8,1\n1.5,-1\n2.5,1\n3,-1\n4,-1\n";

/// Writes a problem file (and the reference CSV beside it) into a scratch folder.
fn problem(name: &str, text: &str) -> (PathBuf, PathBuf) {
    let d = scratch(name);
    std::fs::write(d.join("ref.csv"), REF).unwrap();
    let p = d.join("p.toml");
    std::fs::write(&p, text).unwrap();
    (d, p)
}

/// Runs `solve` on a bad problem: exit code 2, message contains every `needles`, no report.
fn bad_input(name: &str, text: &str, needles: &[&str]) {
    let (d, p) = problem(name, text);
    let out = d.join("out");
    let json = d.join("report.json");
    let o = run(&[
        "solve",
        p.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
        "--quiet",
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "exit code for {name}: {err}");
    for n in needles {
        assert!(err.contains(n), "{name}: '{n}' not in: {err}");
    }
    assert!(!json.exists(), "{name}: a report was left behind");
    assert!(
        !out.join("report.json").exists(),
        "{name}: a report was left behind in --out"
    );
    let leftovers: Vec<_> = std::fs::read_dir(&d)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".tmp"))
        .collect();
    assert!(
        leftovers.is_empty(),
        "{name}: temporary files left: {leftovers:?}"
    );
    std::fs::remove_dir_all(&d).unwrap();
}

// ---- bad input ------------------------------------------------------------------------------

#[test]
fn missing_problem_file() {
    let d = scratch("missing");
    let json = d.join("r.json");
    let o = run(&[
        "solve",
        d.join("nope.toml").to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("nope.toml") && stderr(&o).contains("no such problem file"),
        "{}",
        stderr(&o)
    );
    assert!(!json.exists());
}

#[test]
fn toml_syntax_error_has_line_and_column() {
    bad_input(
        "syntax",
        &DI.replace("horizon = 4.0", "horizon = = 4.0"),
        &["p.toml", "line 9, column"],
    );
}

#[test]
fn unknown_model_kind_lists_kinds() {
    bad_input(
        "kind",
        &DI.replace("kind = \"expr\"", "kind = \"exprr\""),
        &[
            "model.kind",
            "unknown model kind 'exprr'",
            "did you mean \"expr\"",
            "odin, float, linear, expr",
        ],
    );
}

#[test]
fn unknown_key_gets_a_hint() {
    bad_input(
        "hint",
        &DI.replace("switchings = 2", "switchngs = 2"),
        &["problem.switchngs", "did you mean `switchings`?"],
    );
    bad_input(
        "hint-model",
        &DI.replace("rhs =", "rsh ="),
        &["model.rsh", "did you mean `rhs`?"],
    );
}

#[test]
fn wrong_vector_lengths_name_key_and_length() {
    bad_input(
        "x0-len",
        &DI.replace("x0 = [0.0, 0.0]", "x0 = [0.0, 0.0, 1.0]"),
        &["problem.x0", "has 3 entries, expected 2", "x, v"],
    );
    bad_input(
        "w-len",
        &format!("{DI}[objective]\nweights = [1.0]\n"),
        &["objective.weights", "has 1 entries, expected 2"],
    );
    bad_input(
        "lower-len",
        &format!("{DI}[control]\nlower = [-1.0, -1.0]\n"),
        &["control.lower", "expected 1"],
    );
}

#[test]
fn lower_above_upper() {
    bad_input(
        "box",
        &format!("{DI}[control]\nlower = [1.0]\nupper = [-1.0]\n"),
        &["control.lower[0]", "above upper bound"],
    );
}

#[test]
fn nan_and_nonpositive_horizon() {
    bad_input(
        "nan",
        &DI.replace("x0 = [0.0, 0.0]", "x0 = [nan, 0.0]"),
        &["problem.x0[0]", "finite"],
    );
    bad_input(
        "horizon",
        &DI.replace("horizon = 4.0", "horizon = -1.0"),
        &["problem.horizon", "positive"],
    );
    bad_input(
        "horizon-unit",
        &DI.replace("horizon = 4.0", "horizon = \"4 fortnights\""),
        &["problem.horizon", "unknown time unit"],
    );
}

#[test]
fn expression_with_unknown_name() {
    bad_input(
        "expr-name",
        &DI.replace("rhs = [\"v\", \"u\"]", "rhs = [\"v\", \"u - vv\"]"),
        &[
            "model.rhs[1]",
            "column 5",
            "unknown name 'vv'",
            "states: x, v; controls: u",
        ],
    );
}

#[test]
fn expression_with_unbalanced_parenthesis() {
    bad_input(
        "expr-paren",
        &DI.replace("rhs = [\"v\", \"u\"]", "rhs = [\"v\", \"(u - v\"]"),
        &["model.rhs[1]", "column 7", "unbalanced parenthesis"],
    );
}

#[test]
fn division_by_zero_stops_naming_time_and_state() {
    // 1/(t - 0.5) is infinite at the reference knot t = 0.5 s.
    bad_input(
        "div0",
        &DI.replace("rhs = [\"v\", \"u\"]", "rhs = [\"v\", \"u + 1/(t - 0.5)\"]"),
        &[
            "model.rhs",
            "state 'v' became",
            "at t = 0.5",
            "divides by zero",
        ],
    );
}

#[test]
fn reference_csv_problems() {
    let (d, p) = problem("refcsv", DI);
    std::fs::write(d.join("ref.csv"), "t,u\n0,1\n2,1\n").unwrap();
    let o = run(&["solve", p.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("reference.csv") && stderr(&o).contains("before the horizon"),
        "{}",
        stderr(&o)
    );
    std::fs::write(d.join("ref.csv"), "t,u\n0,1\n2,x\n").unwrap();
    let o = run(&["solve", p.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("row 3") && stderr(&o).contains("'x' is not a number"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_file(d.join("ref.csv")).unwrap();
    let o = run(&["solve", p.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("ref.csv"), "{}", stderr(&o));
}

#[test]
fn bad_command_line() {
    let o = run(&["solve"]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&[
        "sweep",
        examples().join("linear.toml").to_str().unwrap(),
        "--switchings",
        "5..2",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--switchings"), "{}", stderr(&o));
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
    // A linear model: the a-posteriori bound is the error itself (to rounding) and proven.
    let (best, err) = (
        r["bound_best"].as_f64().unwrap(),
        r["final_error_norm"].as_f64().unwrap(),
    );
    assert!(best >= err && best <= err + 1e-9, "{best} vs {err}");
    assert_eq!(r["bound_best_kind"].as_str(), Some("aposteriori"));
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
    for f in ["sweep.csv", "sweep.svg", "sweep.png"] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn simulate_rejects_bad_controls() {
    let (d, p) = problem("sim-bad", DI);
    let json = d.join("r.json");
    let cases = [
        ("t,u\n0,2\n4,2\n", "outside the box"),
        ("t,u,w\n0,1,1\n4,1,1\n", "the model has 1"),
        ("t,u\n0,1\n3,1\n", "before the horizon"),
        ("t,u\n0,1\n1,x\n4,1\n", "'x' is not a number"),
    ];
    for (text, needle) in cases {
        let c = d.join("c.csv");
        std::fs::write(&c, text).unwrap();
        let o = run(&[
            "simulate",
            p.to_str().unwrap(),
            "--control",
            c.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{text}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(needle),
            "{text}: '{needle}' not in {}",
            stderr(&o)
        );
        assert!(!json.exists());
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

#[test]
fn float_bad_input() {
    let text = std::fs::read_to_string(examples().join("float.toml")).unwrap();
    bad_input(
        "float-epoch",
        &text.replace("2016-02-01T12:00:00Z", "2016-03-01T12:00:00Z"),
        &["problem.start_time", "outside the currents' time span"],
    );
    bad_input(
        "float-time",
        &text.replace("2016-02-01T12:00:00Z", "2016-02-04T00:00:00Z"),
        &["problem.horizon", "the currents cover"],
    );
    bad_input(
        "float-start",
        &text.replace("start_time = \"2016-02-01T12:00:00Z\"\n", ""),
        &["problem.start_time", "missing"],
    );
    bad_input(
        "float-key",
        &text.replace("kind = \"float\"", "kind = \"float\"\ncurrent = \"x.nc\""),
        &["model.current", "did you mean `currents`?"],
    );
    bad_input(
        "float-file",
        &text.replace(
            "kind = \"float\"",
            "kind = \"float\"\ncurrents = \"none.nc\"",
        ),
        &["none.nc"],
    );
}

#[test]
fn odin_bad_input() {
    let text = std::fs::read_to_string(examples().join("odin.toml")).unwrap();
    bad_input(
        "odin-key",
        &text.replace("kind = \"odin\"", "kind = \"odin\"\ntmx = 5.0"),
        &["model.tmx", "did you mean `tmax`?"],
    );
    bad_input(
        "odin-x0",
        &text.replace(
            "x0 = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            "x0 = [0.0, 0.0]",
        ),
        &["problem.x0", "expected 12"],
    );
    bad_input(
        "odin-target",
        &text.replace(
            "target = [5.0, 4.0, 1.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            "target = [5.0]",
        ),
        &["reference.target", "expected 12"],
    );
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

/// Review findings: each must stay fixed.
#[test]
fn too_many_switchings_a_start_on_land_and_mislabelled_columns_are_bad_input() {
    let d = scratch("review");
    // More switchings than integration steps: refused at once (it used to allocate or hang).
    let o = run(&[
        "solve",
        examples().join("double_integrator.toml").to_str().unwrap(),
        "--switchings",
        "4294967296",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("problem.switchings"), "{}", stderr(&o));
    // A float starting on land.
    let text = std::fs::read_to_string(examples().join("float.toml"))
        .unwrap()
        .replace("start = [10.637, 68.746]", "start = [18.0, 69.0]");
    std::fs::write(d.join("land.toml"), text).unwrap();
    let o = run(&["solve", d.join("land.toml").to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("problem.start") && stderr(&o).contains("land"),
        "{}",
        stderr(&o)
    );
    // A current variable that is not a velocity (the shipped file's temperature, in Celsius).
    let text = std::fs::read_to_string(examples().join("float.toml"))
        .unwrap()
        .replace("kind = \"float\"", "kind = \"float\"\nu = \"temperature\"");
    std::fs::write(d.join("temp.toml"), text).unwrap();
    let o = run(&["solve", d.join("temp.toml").to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("model.u") && stderr(&o).contains("not m/s"),
        "{}",
        stderr(&o)
    );
    // Two controls with their columns swapped in the reference CSV.
    std::fs::write(d.join("ref.csv"), "t,u2,u1\n0,1,0\n1,-1,0\n2,-1,0\n").unwrap();
    std::fs::write(
        d.join("two.toml"),
        "[model]\nkind = \"linear\"\na = [[0.0, 1.0], [0.0, 0.0]]\nb = [[1.0, 0.0], [0.0, 1.0]]\n[problem]\nx0 = [0.0, 0.0]\nhorizon = 2.0\nswitchings = 1\n[reference]\ncsv = \"ref.csv\"\n",
    )
    .unwrap();
    let o = run(&[
        "solve",
        d.join("two.toml").to_str().unwrap(),
        "--out",
        d.join("out").to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("column 2 is 'u2'") && stderr(&o).contains("t,u1,u2"),
        "{}",
        stderr(&o)
    );
    assert!(!d.join("out").exists(), "no output folder for bad input");
    std::fs::remove_dir_all(&d).unwrap();
}
