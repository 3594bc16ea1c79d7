//! Hostile inputs to the `pwc` binary (issue 9): outputs into links, FIFOs and devices; two runs
//! into one folder; closed and full stdout; files without end; steps that cannot fit in memory;
//! horizons below 1e-12 s in every command; interrupted runs; messages that say what to do;
//! and a property test over problem files with extreme numbers. Never a panic (exit 101).

use proptest::prelude::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

mod common;
use common::{bin, examples, read_json, run, stderr};

/// A fresh scratch folder per test.
fn scratch(name: &str) -> common::Scratch {
    common::scratch_in("hostile", name)
}

/// The double integrator of examples/ with the given replacements, written into `d`.
fn di(d: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(examples().join("double_integrator.toml")).unwrap();
    for (a, b) in edits {
        assert!(text.contains(a), "{a}");
        text = text.replace(a, b);
    }
    std::fs::copy(examples().join("bang_bang.csv"), d.join("bang_bang.csv")).unwrap();
    let p = d.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn temporaries(d: &Path) -> Vec<String> {
    std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .filter(|n| n.contains(".pwc-tmp-"))
        .collect()
}

fn no_panic(o: &Output) {
    assert_ne!(o.status.code(), Some(101), "{}", stderr(o));
    assert!(!stderr(o).contains("panicked"), "{}", stderr(o));
}

#[test]
fn horizons_of_1e_12_s_and_less_in_every_command() {
    let d = scratch("tiny");
    for h in ["1e-12", "1e-13", "1e-300"] {
        let p = di(
            &d,
            "tiny.toml",
            &[("horizon = 4.0", &format!("horizon = {h}"))],
        );
        let p = p.to_str().unwrap();
        let ctl = d.join("bang_bang.csv");
        let ctl = ctl.to_str().unwrap();
        for args in [
            vec!["solve", p, "--switchings", "0", "--quiet"],
            vec!["solve", p, "--quiet"],
            vec!["reference", p, "--quiet"],
            vec!["simulate", p, "--control", ctl, "--quiet"],
            vec!["sweep", p, "--switchings", "0..2", "--quiet"],
        ] {
            let o = run(&args);
            no_panic(&o);
            assert!(
                matches!(o.status.code(), Some(0 | 2)),
                "{args:?}: {}",
                stderr(&o)
            );
        }
        // A control with no switchings over the horizon solves exactly.
        let o = run(&["solve", p, "--switchings", "0", "--json", "-", "--quiet"]);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        let r: Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(r["horizon_s"].as_f64().unwrap(), h.parse::<f64>().unwrap());
        assert!(r["final_error_norm"].as_f64().unwrap() <= 1e-15);
    }
}

#[cfg(unix)]
#[test]
fn links_fifos_and_devices_are_written_into_not_replaced() {
    let d = scratch("links");
    let p = di(&d, "p.toml", &[]);
    let p = p.to_str().unwrap();
    // A symlink to a regular file: the file is replaced atomically, the link stays.
    let real = d.join("real.json");
    std::fs::write(&real, "old").unwrap();
    std::os::unix::fs::symlink(&real, d.join("link.json")).unwrap();
    // A FIFO with a reader.
    let fifo = d.join("fifo.json");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let reader = std::thread::spawn({
        let fifo = fifo.clone();
        move || std::fs::read_to_string(fifo).unwrap()
    });
    // An --out folder whose report.json is a link to /dev/null.
    let out = d.join("out");
    std::fs::create_dir_all(&out).unwrap();
    std::os::unix::fs::symlink("/dev/null", out.join("report.json")).unwrap();
    for json in [d.join("link.json"), fifo.clone()] {
        let mut args = vec!["solve", p, "--quiet", "--json", json.to_str().unwrap()];
        if json == fifo {
            args.extend(["--out", out.to_str().unwrap()]);
        }
        let o = run(&args);
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    let r = read_json(&real);
    assert_eq!(r["switchings"], 2);
    assert!(std::fs::symlink_metadata(d.join("link.json"))
        .unwrap()
        .file_type()
        .is_symlink());
    let through: Value = serde_json::from_str(&reader.join().unwrap()).unwrap();
    assert_eq!(through["switchings"], 2);
    use std::os::unix::fs::FileTypeExt;
    assert!(std::fs::symlink_metadata(&fifo)
        .unwrap()
        .file_type()
        .is_fifo());
    assert!(std::fs::symlink_metadata(out.join("report.json"))
        .unwrap()
        .file_type()
        .is_symlink());
    assert!(out.join("pwc.csv").exists());
    assert!(temporaries(&d).is_empty() && temporaries(&out).is_empty());
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn two_runs_into_one_folder_leave_one_complete_result() {
    let d = scratch("two");
    let p = di(&d, "p.toml", &[]);
    let out = d.join("out");
    let spawn = |sigma: &str| {
        bin()
            .args([
                "solve",
                p.to_str().unwrap(),
                "--quiet",
                "--switchings",
                sigma,
            ])
            .args(["--out", out.to_str().unwrap()])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    for _ in 0..3 {
        let (a, b) = (spawn("1"), spawn("3"));
        for c in [a, b] {
            let o = c.wait_with_output().unwrap();
            assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        }
        // The report and the control in the folder come from the same run.
        let r = read_json(&out.join("report.json"));
        let sigma = r["switchings"].as_u64().unwrap() as usize;
        let rows = std::fs::read_to_string(out.join("pwc.csv"))
            .unwrap()
            .lines()
            .count();
        assert_eq!(rows, sigma + 3, "header, sigma + 1 pieces, the end row");
        assert!(temporaries(&out).is_empty());
    }
    std::fs::remove_dir_all(&d).unwrap();
}

#[cfg(unix)]
#[test]
fn closed_and_full_stdout() {
    let d = scratch("stdout");
    let p = di(&d, "p.toml", &[]);
    // A reader that goes away at once: a clean exit, no panic.
    for args in [
        vec!["solve", p.to_str().unwrap()],
        vec!["solve", p.to_str().unwrap(), "--json", "-"],
        vec!["reference", p.to_str().unwrap()],
        vec!["--help"],
    ] {
        let mut c = bin()
            .args(&args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        drop(c.stdout.take());
        let o = c.wait_with_output().unwrap();
        no_panic(&o);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    }
    // A full device: exit 2 with the reason (clap's help and version too, whose own exit
    // ignored the failed write and gave 0).
    for args in [
        vec!["solve", p.to_str().unwrap()],
        vec!["solve", p.to_str().unwrap(), "--json", "-"],
        vec!["--help"],
        vec!["demo", "--help"],
        vec!["--version"],
    ] {
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let o = bin().args(&args).stdout(full).output().unwrap();
        no_panic(&o);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(stderr(&o).contains("No space left"), "{}", stderr(&o));
    }
    // --json into /dev/full: the same, no file of the run appears, nor the --out folder it
    // created (it stayed behind, empty), and no summary says "outputs in" (it waits for the
    // outputs).
    let out = d.join("out").join("deeper");
    let o = run(&[
        "solve",
        p.to_str().unwrap(),
        "--json",
        "/dev/full",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(!d.join("out").exists(), "{}", stderr(&o));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(!said.contains("outputs in"), "{said}");
    std::fs::remove_dir_all(&d).unwrap();
}

#[cfg(unix)]
#[test]
fn endless_files_and_steps_beyond_memory_are_refused_with_figures() {
    let o = run(&["solve", "/dev/zero"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("larger than 64 MiB"), "{}", stderr(&o));
    let d = scratch("caps");
    let p = di(&d, "nano.toml", &[("step_s = 0.01", "step_s = 1e-9")]);
    for cmd in ["solve", "reference"] {
        let o = run(&[cmd, p.to_str().unwrap(), "--quiet"]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.contains("solver.step_s") && e.contains("4.0e9 integration steps"),
            "{e}"
        );
    }
    // A reference of 50 000 pieces: trajectory.csv and the plots are thinned.
    let mut csv = String::from("t,u\n");
    for k in 0..50_000 {
        csv.push_str(&format!(
            "{},{}\n",
            k as f64 * 4.0 / 50_000.0,
            if k % 2 == 0 { 1 } else { -1 }
        ));
    }
    csv.push_str("4.0,1\n");
    std::fs::write(d.join("many.csv"), csv).unwrap();
    let p = di(&d, "many.toml", &[("bang_bang.csv", "many.csv")]);
    let out = d.join("out");
    let o = run(&[
        "reference",
        p.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let rows = std::fs::read_to_string(out.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(
        rows,
        pwc::output::MAX_GRID_ROWS + 2,
        "header and the thinned grid"
    );
    assert!(std::fs::metadata(out.join("controls.svg")).unwrap().len() < 2_000_000);
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn messages_say_what_to_do() {
    let d = scratch("messages");
    // Extreme weights: a message with content, naming the weight.
    let p = di(
        &d,
        "w.toml",
        &[("weights = [1.0, 1.0]", "weights = [1e160, 1]")],
    );
    let o = run(&["solve", p.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("objective.weights[0]"),
        "{}",
        stderr(&o)
    );
    // A stiff model: the state grew without bound, with the step to change.
    let p = di(
        &d,
        "stiff.toml",
        &[
            ("rhs = [\"v\", \"u\"]", "rhs = [\"v\", \"u - 1e4*v\"]"),
            ("x0 = [0.0, 0.0]", "x0 = [0.0, 1.0]"),
        ],
    );
    let o = run(&["solve", p.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("grew without bound at t = ") && e.contains("smaller solver.step_s"),
        "{e}"
    );
    // --sweep blames --sweep.
    let o = run(&["demo", "odin", "--sweep", "5..1", "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("--sweep: range 5..1 is empty"),
        "{}",
        stderr(&o)
    );
    // A 200 000-character expression is not echoed whole.
    let long = vec!["x"; 100_000].join("+") + "+y";
    let p = di(
        &d,
        "long.toml",
        &[(
            "rhs = [\"v\", \"u\"]",
            &format!("rhs = [\"v\", \"u + {long}\"]"),
        )],
    );
    let o = run(&["solve", p.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("unknown name 'y'") && stderr(&o).len() < 2000,
        "{}",
        stderr(&o)
    );
    // A box too wide to subtract: the reference's jumps are still switchings.
    let p = di(
        &d,
        "wide.toml",
        &[
            ("lower = [-1.0]", "lower = [-1e308]"),
            ("upper = [1.0]", "upper = [1e308]"),
        ],
    );
    let o = run(&["reference", p.to_str().unwrap(), "--json", "-", "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        r["reference_switching_count"], 5,
        "{}",
        r["reference_switchings"]
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// Waits until `d` holds a temporary of a run (at most 30 s).
#[cfg(unix)]
fn wait_for_temporaries(d: &Path) {
    for _ in 0..3000 {
        if d.exists() && !temporaries(d).is_empty() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    panic!("no temporaries appeared in {}", d.display());
}

#[cfg(unix)]
#[test]
fn interrupted_runs_leave_no_temporaries() {
    let d = scratch("signals");
    let p = di(&d, "p.toml", &[]);
    // --json into a FIFO nobody reads: the run waits at its commit, temporaries on disk.
    let fifo = d.join("fifo.json");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    let out = d.join("out");
    let spawn = || {
        bin()
            .args([
                "solve",
                p.to_str().unwrap(),
                "--quiet",
                "--out",
                out.to_str().unwrap(),
            ])
            .args(["--json", fifo.to_str().unwrap()])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    // SIGTERM: the handler removes them.
    let c = spawn();
    wait_for_temporaries(&out);
    assert!(Command::new("kill")
        .args(["-TERM", &c.id().to_string()])
        .status()
        .unwrap()
        .success());
    let o = c.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));
    assert!(!out.join("report.json").exists());
    // SIGKILL leaves them; the next run into the folder removes them.
    let mut c = spawn();
    wait_for_temporaries(&out);
    c.kill().unwrap();
    c.wait().unwrap();
    assert!(!temporaries(&out).is_empty());
    let o = run(&[
        "solve",
        p.to_str().unwrap(),
        "--quiet",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));
    assert!(out.join("report.json").exists());
    std::fs::remove_dir_all(&d).unwrap();
}

/// Numbers at the edges of f64 and of sense.
fn extreme() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0.0".to_string()),
        Just("1.0".to_string()),
        Just("-1.0".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("1e-308".to_string()),
        Just("5e-324".to_string()),
        Just("1e-12".to_string()),
        Just("1e12".to_string()),
        Just("inf".to_string()),
        Just("nan".to_string()),
        (-1e6f64..1e6).prop_map(|v| format!("{v:e}")),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 160, ..ProptestConfig::default() })]

    /// Problem files with extreme numbers in every numeric key: a result or an error, never a
    /// panic and never an endless run (every case is one short process).
    #[test]
    fn extreme_numbers_never_panic(
        x0 in extreme(), v0 in extreme(), horizon in extreme(), lower in extreme(),
        upper in extreme(), w in extreme(), step in extreme(), k in extreme(), r in extreme(),
    ) {
        let d = scratch("prop");
        std::fs::write(d.join("r.csv"), format!("t,u\n0,{r}\n0.5,-1\n4,1\n")).unwrap();
        let text = format!(r#"
[model]
kind = "expr"
states = ["x", "v"]
controls = ["u"]
rhs = ["v", "u + k*x"]
params = {{ k = {k} }}
[problem]
x0 = [{x0}, {v0}]
horizon = {horizon}
switchings = 1
[control]
lower = [{lower}]
upper = [{upper}]
[reference]
csv = "r.csv"
[objective]
weights = [{w}, 1.0]
[solver]
step_s = {step}
max_iter = 20
starts = 0
"#);
        std::fs::write(d.join("p.toml"), text).unwrap();
        let o = run(&["solve", d.join("p.toml").to_str().unwrap(), "--quiet"]);
        prop_assert!(matches!(o.status.code(), Some(0..=2)), "{}", stderr(&o));
        prop_assert!(!stderr(&o).contains("panicked"), "{}", stderr(&o));
    }
}

#[test]
fn a_long_line_of_garbage_gets_a_short_message() {
    // 4 MB of base64 on one line: the toml crate would echo it whole with a caret line as wide.
    let d = scratch("garbage-line");
    let line: String = (0..4_000_000u32)
        .map(|i| char::from(b"abcdefghijklmnopqrstuvwxyz0123456789+/"[(i * 7919 % 38) as usize]))
        .collect();
    let p = d.join("g.toml");
    std::fs::write(&p, &line).unwrap();
    let o = run(&["solve", p.to_str().unwrap(), "--quiet"]);
    no_panic(&o);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let msg = stderr(&o);
    assert!(
        msg.len() < 600,
        "{} bytes: {}",
        msg.len(),
        msg.chars().take(600).collect::<String>()
    );
    assert!(msg.contains("line 1, column"), "{msg}");
}

#[test]
fn an_output_onto_the_problem_file_or_the_control_is_refused_and_leaves_it_as_it_was() {
    let d = scratch("onto-input");
    let p = di(&d, "self.toml", &[]);
    let before = std::fs::read(&p).unwrap();
    let link = d.join("link.json");
    #[cfg(unix)]
    std::os::unix::fs::symlink(&p, &link).unwrap();
    let ctl = d.join("bang_bang.csv");
    let ctl_before = std::fs::read(&ctl).unwrap();
    let (ps, cs) = (p.to_str().unwrap(), ctl.to_str().unwrap());
    let dotted = d.join(".").join("self.toml");
    let mut cases = vec![
        vec!["solve", ps, "--json", ps, "--quiet"],
        vec!["solve", ps, "--json", dotted.to_str().unwrap(), "--quiet"],
        vec!["sweep", ps, "--switchings", "1..2", "--json", ps, "--quiet"],
        vec!["reference", ps, "--json", ps, "--quiet"],
        vec!["simulate", ps, "--control", cs, "--json", cs, "--quiet"],
    ];
    if cfg!(unix) {
        cases.push(vec![
            "solve",
            ps,
            "--json",
            link.to_str().unwrap(),
            "--quiet",
        ]);
    }
    for args in cases {
        let o = run(&args);
        no_panic(&o);
        let msg = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {msg}");
        assert!(msg.contains("is the input file"), "{args:?}: {msg}");
        assert_eq!(std::fs::read(&p).unwrap(), before, "{args:?}");
        assert_eq!(std::fs::read(&ctl).unwrap(), ctl_before, "{args:?}");
        assert!(temporaries(&d).is_empty(), "{args:?}");
    }
}

#[test]
fn a_solves_pwc_csv_simulated_into_the_same_folder_is_written_again() {
    // docs/report.md's workflow: pwc.csv passed back to simulate, --out the same folder; the
    // control it rewrites is the one it read, so the protection of inputs lets it through.
    let d = scratch("resimulate");
    let p = di(&d, "p.toml", &[]);
    let out = d.join("out");
    let (ps, os) = (p.to_str().unwrap(), out.to_str().unwrap());
    let o = run(&["solve", ps, "--out", os, "--quiet"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let ctl = out.join("pwc.csv");
    let before = std::fs::read(&ctl).unwrap();
    let o = run(&[
        "simulate",
        ps,
        "--control",
        ctl.to_str().unwrap(),
        "--out",
        os,
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert_eq!(std::fs::read(&ctl).unwrap(), before);
    // A CSV reference is an input too: a solve whose reference is an earlier run's
    // reference.csv may not replace it with its own.
    let q = di(
        &d,
        "q.toml",
        &[("csv = \"bang_bang.csv\"", "csv = \"out/pwc.csv\"")],
    );
    let o = run(&[
        "solve",
        q.to_str().unwrap(),
        "--switchings",
        "1",
        "--out",
        os,
        "--quiet",
    ]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(msg.contains("is the input file"), "{msg}");
    assert_eq!(std::fs::read(&ctl).unwrap(), before);
}

#[test]
fn a_time_optimal_guess_above_1000_s_is_searched_down_from() {
    // The search's cap was a fixed 1000 s, and a larger first guess was refused naming a key
    // (reference.t_cap_s) that no problem file has; the cap is now 10 times the guess.
    let d = scratch("to-guess");
    let p = di(
        &d,
        "to.toml",
        &[
            ("horizon = 4.0", "horizon = 2000.0"),
            (
                "csv = \"bang_bang.csv\"",
                "kind = \"time-optimal\"\ntarget = [1.0, 0.0]",
            ),
        ],
    );
    let j = d.join("r.json");
    let o = run(&[
        "reference",
        p.to_str().unwrap(),
        "--json",
        j.to_str().unwrap(),
        "--quiet",
    ]);
    no_panic(&o);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    // Rest to rest over 1 m with |u| <= 1 m/s^2: T* = 2 s.
    let t = read_json(&j)["reference_time_optimal_s"].as_f64().unwrap();
    assert!((t - 2.0).abs() < 2e-3 * 2.0, "T* = {t}");
}

#[test]
fn a_sweep_whose_a_priori_times_cannot_keep_the_dwell_still_reports_every_count() {
    // The reference's 0.5 .. 0.8 s piece holds no 0.5 s dwell: no segmentation for 5 or more
    // switchings; pwc solve of such a count works, so the sweep must too (the count's a-priori
    // figure from even times, or none).
    let d = scratch("sweep-dwell");
    let p = di(
        &d,
        "dwell.toml",
        &[("[control]\n", "[control]\nmin_dwell = 0.5\n")],
    );
    let j = d.join("sweep.json");
    let o = run(&[
        "sweep",
        p.to_str().unwrap(),
        "--switchings",
        "4..7",
        "--json",
        j.to_str().unwrap(),
        "--quiet",
    ]);
    no_panic(&o);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r = read_json(&j);
    let apriori = r["apriori"].as_array().unwrap();
    let counts: Vec<u64> = apriori
        .iter()
        .map(|a| a["switchings"].as_u64().unwrap())
        .collect();
    assert_eq!(counts, vec![4, 5, 6, 7], "{apriori:?}");
    for a in apriori {
        let times: Vec<f64> = a["switching_times_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_f64().unwrap())
            .collect();
        let mut knots = vec![0.0];
        knots.extend(&times);
        knots.push(4.0);
        assert!(
            knots.windows(2).all(|w| w[1] - w[0] >= 0.5 - 1e-9),
            "{a}: pieces shorter than the dwell"
        );
    }
}

#[test]
fn an_output_into_a_folder_that_does_not_exist_names_the_folder_not_a_temporary() {
    let d = scratch("no-folder");
    let p = di(&d, "p.toml", &[]);
    let target = d.join("missing").join("r.json");
    let o = run(&[
        "solve",
        p.to_str().unwrap(),
        "--json",
        target.to_str().unwrap(),
        "--quiet",
    ]);
    no_panic(&o);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains("does not exist") && msg.contains("missing"),
        "{msg}"
    );
    assert!(!msg.contains(".pwc-tmp-"), "{msg}");
    assert!(!d.join("missing").exists());
}
