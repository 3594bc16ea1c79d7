//! End-to-end tests of the `pwc` binary on bad input: every kind of malformed problem file,
//! reference, control or command line exits with 2, names the field and leaves no report
//! behind (the well-formed runs: tests/cli.rs; hostile files and targets: tests/hostile.rs).

use std::path::PathBuf;

mod common;
use common::{examples, run, stderr};

/// A fresh scratch folder per test.
fn scratch(name: &str) -> common::Scratch {
    common::scratch_in("cli-errors", name)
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
fn problem(name: &str, text: &str) -> (common::Scratch, PathBuf) {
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
fn unknown_step_qp_lists_the_choices() {
    bad_input(
        "step-qp",
        &DI.replace("step_s = 0.02", "step_s = 0.02\nstep_qp = \"fast\""),
        &[
            "step_qp",
            "unknown variant `fast`",
            "`refactored` or `updated`",
        ],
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
    // u/0 is infinite from the first step on, and x' = v makes x infinite in the same step:
    // the state named is v, whose expression divides (x, the first state, was named).
    bad_input(
        "div0-first-step",
        &DI.replace("rhs = [\"v\", \"u\"]", "rhs = [\"v\", \"u/0\"]"),
        &["model.rhs", "state 'v' became", "divides by zero"],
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
    // Positions that are not degrees and clearances deeper than any ocean (1e308 went on to
    // messages of its 309 digits).
    bad_input(
        "float-lon",
        &text.replace("start = [10.637, 68.746]", "start = [1e308, 68.746]"),
        &[
            "problem.start",
            "[1e308, 68.746] is not [lon, lat] in degrees",
        ],
    );
    bad_input(
        "float-clearance",
        &text.replace(
            "kind = \"float\"",
            "kind = \"float\"\nfloor_clearance_m = 1e308",
        ),
        &["model.floor_clearance_m", "11000 m", "got 1e308"],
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
    // The demo's sweep refuses such counts too, before its solves (it reported each as an
    // error row with an a-priori bound of 0).
    let o = run(&[
        "demo",
        "odin",
        "--sweep",
        "85..86",
        "--out",
        d.join("demo").to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("85 switchings") && !d.join("demo").exists(),
        "{}",
        stderr(&o)
    );
    // Random starts by the hundred million (14.7 GB in a minute): refused.
    let text = std::fs::read_to_string(examples().join("double_integrator.toml"))
        .unwrap()
        .replace("step_s = 0.01", "step_s = 0.01\nstarts = 100000000");
    std::fs::write(
        d.join("bang_bang.csv"),
        std::fs::read(examples().join("bang_bang.csv")).unwrap(),
    )
    .unwrap();
    std::fs::write(d.join("starts.toml"), text).unwrap();
    let o = run(&["solve", d.join("starts.toml").to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("solver.starts") && stderr(&o).contains("at most 1000"),
        "{}",
        stderr(&o)
    );
    // A sweep with such a count among others: refused before solving any, nothing written
    // (it solved the others, then failed on it and wrote nothing).
    let o = run(&[
        "sweep",
        examples().join("double_integrator.toml").to_str().unwrap(),
        "--switchings",
        "1,2,400",
        "--out",
        d.join("sweep").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("400 switchings"), "{}", stderr(&o));
    assert!(
        o.stdout.is_empty() && !d.join("sweep").exists(),
        "{}",
        stderr(&o)
    );
    // A float whose planner would integrate 2.6e8 steps: `pwc solve` refuses it as `pwc
    // reference` does (it ran the planner for hours).
    let text = std::fs::read_to_string(examples().join("float.toml"))
        .unwrap()
        .replace("[reference]", "[solver]\nstep_s = 0.001\n\n[reference]");
    std::fs::write(d.join("tiny_step.toml"), text).unwrap();
    let o = run(&[
        "solve",
        d.join("tiny_step.toml").to_str().unwrap(),
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("solver.step_s"), "{}", stderr(&o));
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

/// `[solver] step_qp = "updated"` (the active-set QP with factor updates, rows included) runs
/// from the command line and ends on an easy problem where the default does.
#[test]
fn step_qp_updated_solves_what_the_default_solves() {
    let mut errors = vec![];
    for (name, extra) in [
        ("qp-refactored", ""),
        ("qp-updated", "\nstep_qp = \"updated\""),
    ] {
        let (d, p) = problem(
            name,
            &DI.replace("step_s = 0.02", &format!("step_s = 0.02{extra}")),
        );
        let json = d.join("report.json");
        let o = run(&[
            "solve",
            p.to_str().unwrap(),
            "--json",
            json.to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(o.status.code(), Some(0), "{name}: {}", stderr(&o));
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        errors.push(r["final_error_norm"].as_f64().unwrap());
        std::fs::remove_dir_all(&d).unwrap();
    }
    // Both reach the target (to 1e-12 here): equal to 1e-6 relative, or both below 1e-9 (the
    // rounding of a reached target differs with the QP and with which starts go on).
    let (a, b) = (errors[0], errors[1]);
    assert!(
        (a - b).abs() <= 1e-6 * a.max(b) || a.max(b) <= 1e-9,
        "refactored {a} vs updated {b}"
    );
}
