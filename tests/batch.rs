//! `pwc batch` end to end: four shards of a 20-job manifest, merged, equal one unsharded run
//! (numbers, not timings); a failing job is a line with its error in its slot and the others are
//! solved; each job's report equals `pwc solve`'s for the same problem; bad manifests and bad
//! merges exit 2 and write nothing.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{bin, examples, ok, read_json, stderr};

fn scratch(name: &str) -> common::Scratch {
    common::scratch_in("batch", name)
}

fn run(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut c = bin();
    c.args(args);
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "SLURM_ARRAY_TASK_MIN",
        "JOB_COMPLETION_INDEX",
    ] {
        c.env_remove(k);
    }
    for (k, v) in env {
        c.env(k, v);
    }
    c.output().expect("run pwc")
}

fn lines(p: &Path) -> Vec<Value> {
    std::fs::read_to_string(p)
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A value without its timings (keys ending in "seconds"), which differ from run to run.
fn numbers(v: &Value) -> Value {
    match v {
        Value::Object(m) => Value::Object(
            m.iter()
                .filter(|(k, _)| !k.ends_with("seconds"))
                .map(|(k, v)| (k.clone(), numbers(v)))
                .collect(),
        ),
        Value::Array(a) => Value::Array(a.iter().map(numbers).collect()),
        v => v.clone(),
    }
}

/// The double integrator of examples/ in a scratch folder, and a 20-job manifest over it
/// (4 switching counts x 5 initial states); with `bad`, the third x0 has 3 entries (jobs 2, 7,
/// 12, 17).
fn manifest(dir: &Path, bad: bool) -> PathBuf {
    std::fs::copy(
        examples().join("double_integrator.toml"),
        dir.join("di.toml"),
    )
    .unwrap();
    std::fs::copy(examples().join("bang_bang.csv"), dir.join("bang_bang.csv")).unwrap();
    let x0 = if bad {
        "[[0.0, 0.0], [0.1, 0.0], [0.0, 0.1, 9.0], [-0.1, 0.0], [0.0, -0.1]]"
    } else {
        "[[0.0, 0.0], [0.1, 0.0], [0.0, 0.1], [-0.1, 0.0], [0.0, -0.1]]"
    };
    let text = format!("[grid]\nproblem = \"di.toml\"\nx0 = {x0}\nswitchings = [1, 2, 3, 4]\n");
    let m = dir.join("manifest.toml");
    std::fs::write(&m, text).unwrap();
    m
}

#[test]
fn four_shards_merged_equal_one_run() {
    let d = scratch("shards");
    let m = manifest(&d, false);
    let m = m.to_str().unwrap();
    let one = d.join("one");
    ok(&run(
        &["batch", m, "--out", one.to_str().unwrap(), "--quiet"],
        &[],
    ));
    let all = lines(&one.join("results.jsonl"));
    assert_eq!(all.len(), 20);
    let shards = d.join("shards");
    let s = shards.to_str().unwrap();
    // Two shards by --shard, one from Slurm's variables (1-based array), one from Kubernetes'.
    ok(&run(
        &["batch", m, "--out", s, "--shard", "0/4", "--quiet"],
        &[],
    ));
    ok(&run(
        &["batch", m, "--out", s, "--shard", "1/4", "--quiet"],
        &[],
    ));
    ok(&run(
        &["batch", m, "--out", s, "--quiet"],
        &[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ],
    ));
    ok(&run(
        &["batch", m, "--out", s, "--shard-count", "4", "--quiet"],
        &[("JOB_COMPLETION_INDEX", "3")],
    ));
    for i in 0..4 {
        let part = lines(&shards.join(format!("shard-{i}-of-4/results.jsonl")));
        assert_eq!(part.len(), 5, "shard {i}");
        assert!(part.iter().all(|l| l["job"].as_u64().unwrap() % 4 == i));
    }
    let merged = d.join("merged");
    ok(&run(
        &[
            "batch",
            "--merge",
            s,
            "--out",
            merged.to_str().unwrap(),
            "--quiet",
        ],
        &[],
    ));
    let merged = lines(&merged.join("results.jsonl"));
    assert_eq!(merged.len(), 20);
    for (i, (a, b)) in all.iter().zip(&merged).enumerate() {
        assert_eq!(a["job"].as_u64(), Some(i as u64));
        assert_eq!(numbers(a), numbers(b), "job {i}");
        assert!(a.get("report").is_some(), "job {i}: {a}");
    }
    // Grid order: keys alphabetical (switchings, x0), the last varying fastest; each line
    // carries its parameters.
    assert_eq!(all[6]["params"]["x0"], serde_json::json!([0.1, 0.0]));
    assert_eq!(all[6]["params"]["switchings"], serde_json::json!(2));
    assert_eq!(all[6]["report"]["switchings"], serde_json::json!(2));
    // A job's report is `pwc solve`'s for that problem.
    let solo = d.join("solo.json");
    let text = std::fs::read_to_string(d.join("di.toml"))
        .unwrap()
        .replace("x0 = [0.0, 0.0]", "x0 = [0.1, 0.0]");
    std::fs::write(d.join("solo.toml"), text).unwrap();
    ok(&run(
        &[
            "solve",
            d.join("solo.toml").to_str().unwrap(),
            "--json",
            solo.to_str().unwrap(),
            "--quiet",
        ],
        &[],
    ));
    let solo = read_json(&solo);
    assert_eq!(numbers(&solo), numbers(&all[6]["report"]));
}

#[test]
fn a_failing_job_keeps_its_slot() {
    let d = scratch("failing");
    let m = manifest(&d, true);
    let out = d.join("out");
    let o = run(
        &["batch", m.to_str().unwrap(), "--out", out.to_str().unwrap()],
        &[],
    );
    ok(&o);
    assert!(String::from_utf8_lossy(&o.stdout).contains("4 failed"));
    let all = lines(&out.join("results.jsonl"));
    assert_eq!(all.len(), 20);
    for (i, l) in all.iter().enumerate() {
        assert_eq!(l["job"].as_u64(), Some(i as u64));
        if i % 5 == 2 {
            let e = l["error"].as_str().unwrap();
            assert!(e.contains("problem.x0"), "{e}");
            assert_eq!(l["exit_code"], serde_json::json!(2));
            assert!(l.get("report").is_none());
        } else {
            assert!(l["report"]["final_error_norm"].as_f64().unwrap() >= 0.0);
        }
    }
}

#[test]
fn bad_manifests_and_merges_exit_2() {
    let d = scratch("bad");
    manifest(&d, false);
    let cases = [
        ("toml", "problems = [", "manifest"),
        (
            "unknown",
            "problemz = [\"di.toml\"]",
            "did you mean `problems`?",
        ),
        ("missing", "problems = [\"nope.toml\"]", "problems[0]"),
        ("empty", "problems = []", "no jobs"),
        (
            "key",
            "[grid]\nproblem = \"di.toml\"\nhorizn = [1.0]",
            "grid.horizn",
        ),
        (
            "scalar",
            "[grid]\nproblem = \"di.toml\"\nhorizon = 1.0",
            "grid.horizon",
        ),
        ("noproblem", "[grid]\nhorizon = [1.0]", "grid.problem"),
    ];
    for (name, text, needle) in cases {
        let m = d.join(format!("{name}.toml"));
        std::fs::write(&m, text).unwrap();
        let out = d.join(format!("out-{name}"));
        let o = run(
            &["batch", m.to_str().unwrap(), "--out", out.to_str().unwrap()],
            &[],
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
        assert!(!out.exists(), "{name}: wrote {}", out.display());
    }
    let m = d.join("manifest.toml");
    let m = m.to_str().unwrap();
    let o = run(&["batch", m, "--out", "x", "--shard", "4/4"], &[]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(
        &["batch", m, "--out", "x"],
        &[("JOB_COMPLETION_INDEX", "1")],
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--shard-count"));
    // A merge with a shard missing names the missing jobs.
    let s = d.join("shards");
    ok(&run(
        &[
            "batch",
            m,
            "--out",
            s.to_str().unwrap(),
            "--shard",
            "0/4",
            "--quiet",
        ],
        &[],
    ));
    let o = run(&["batch", "--merge", s.to_str().unwrap()], &[]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("15 of 20 jobs missing"), "{err}");
    // A merge never writes onto one of its shards' files (it replaced the shard).
    let shard = std::fs::read_dir(&s)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let file = shard.join("results.jsonl");
    let before = std::fs::read(&file).unwrap();
    let o = run(
        &[
            "batch",
            "--merge",
            s.to_str().unwrap(),
            "--jsonl",
            file.to_str().unwrap(),
        ],
        &[],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("is the input file"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&file).unwrap(), before);
    // A line claiming 4e9 jobs is refused at once (the merge allocated for all of them: 20 GB).
    let forged = d.join("forged");
    std::fs::create_dir_all(forged.join("shard-0-of-2")).unwrap();
    std::fs::write(
        forged.join("shard-0-of-2/results.jsonl"),
        "{\"job\":0,\"jobs\":4000000000}\n",
    )
    .unwrap();
    let o = run(&["batch", "--merge", forged.to_str().unwrap()], &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("at most 1000000 jobs"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn an_ensemble_job_has_its_summary_and_the_solve_report() {
    let d = scratch("ensemble");
    manifest(&d, false);
    std::fs::copy(
        examples().join("integrator_ensemble.toml"),
        d.join("ens.toml"),
    )
    .unwrap();
    let m = d.join("two.toml");
    std::fs::write(&m, "problems = [\"ens.toml\", \"di.toml\"]\n").unwrap();
    let out = d.join("out");
    ok(&run(
        &[
            "batch",
            m.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--quiet",
        ],
        &[],
    ));
    let all = lines(&out.join("results.jsonl"));
    assert_eq!(all.len(), 2);
    // The plain job has no ensemble key; the ensemble job's report is `pwc solve`'s.
    assert!(all[1].get("ensemble").is_none() && all[1].get("report").is_some());
    let solo = d.join("solo.json");
    ok(&run(
        &[
            "solve",
            d.join("ens.toml").to_str().unwrap(),
            "--json",
            solo.to_str().unwrap(),
            "--quiet",
        ],
        &[],
    ));
    let solo = read_json(&solo);
    assert_eq!(numbers(&solo), numbers(&all[0]["report"]));
    // The summary: the report's figures; the minimax optimum 0.6 against the nominal's 1.
    let s = &all[0]["ensemble"];
    let e = &solo["ensemble"];
    for k in ["mean_error", "worst_error", "p90_error", "worst_member"] {
        assert_eq!(s[k], e[k], "{k}");
    }
    assert_eq!(s["nominal_worst_error"], e["nominal"]["worst_error"]);
    assert_eq!(s["member_count"], serde_json::json!(3));
    assert!(
        (s["worst_error"].as_f64().unwrap() - 0.6).abs() < 1e-6,
        "{s}"
    );
    assert!(
        (s["nominal_worst_error"].as_f64().unwrap() - 1.0).abs() < 1e-6,
        "{s}"
    );
}
