//! End-to-end tests of ensembles (issue 12): a linear ensemble whose minimax optimum is known in
//! closed form, solved and simulated from a problem file (the generic parameter override
//! `"b[0][0]"`), the report's `ensemble` keys; the demos' robust schedule beats the nominal one
//! on the worst member; bad ensembles exit with 2 and name the field.

use serde_json::Value;
use std::path::{Path, PathBuf};

mod common;
use common::{read_json, run, stderr};

fn scratch(name: &str) -> common::Scratch {
    common::scratch_in("ens", name)
}

/// x' = b u, u in [0, 2], T = 1 s, members b = 1 (nominal), 0.5, 2, all aiming at x(T) = 1:
/// the minimax optimum has worst error 0.6; the nominal member's own schedule (x(T) = 1 for
/// b = 1) leaves b = 2 at error 1.
fn integrator_file(dir: &Path, objective: &str, ensemble: &str) -> PathBuf {
    std::fs::write(dir.join("ref.csv"), "t,u\n0,1\n1,1\n").unwrap();
    let text = format!(
        r#"
[model]
kind = "linear"
a = [[0.0]]
b = [[1.0]]
lower = [0.0]
upper = [2.0]
[problem]
x0 = [0.0]
horizon = 1.0
switchings = 1
[reference]
csv = "ref.csv"
[objective]
target = [1.0]
{objective}
[solver]
step_s = 0.01
[ensemble]
{ensemble}
"#
    );
    let f = dir.join("p.toml");
    std::fs::write(&f, text).unwrap();
    f
}

#[test]
fn a_linear_ensemble_reaches_its_minimax_optimum_from_a_problem_file() {
    let dir = scratch("minimax");
    let f = integrator_file(
        &dir,
        "ensemble = \"worst\"",
        "members = [ { \"b[0][0]\" = 0.5 }, { \"b[0][0]\" = 2.0 } ]",
    );
    let out = dir.join("out");
    let o = run(&[
        "solve",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read_json(&out.join("report.json"));
    let e = &r["ensemble"];
    assert_eq!(e["objective"], "worst");
    assert_eq!(e["members"].as_array().unwrap().len(), 3);
    assert_eq!(e["members"][1]["params"]["b[0][0]"], 0.5);
    let worst = e["worst_error"].as_f64().unwrap();
    assert!((worst - 0.6).abs() < 1e-6, "{worst}");
    for k in ["mean_error", "p90_error", "worst_member"] {
        assert!(e[k].is_number(), "{k}");
    }
    let n = &e["nominal"];
    assert!(
        (n["worst_error"].as_f64().unwrap() - 1.0).abs() < 1e-6,
        "{n}"
    );
    assert!(n["switching_times_s"].is_array() && n["values"].is_array());
    assert_eq!(n["members"].as_array().unwrap().len(), 3);
    // The top-level schedule is the ensemble's; its final state is the nominal member's.
    let u: f64 = {
        let t = r["switching_times_s"][0].as_f64().unwrap();
        let v = &r["values"];
        v[0][0].as_f64().unwrap() * t + v[1][0].as_f64().unwrap() * (1.0 - t)
    };
    assert!((u - 0.8).abs() < 1e-6, "integral of u {u}");
    assert!((r["final_state"][0].as_f64().unwrap() - 0.8).abs() < 1e-6);
    assert!((e["members"][2]["final_state"][0].as_f64().unwrap() - 1.6).abs() < 1e-6);
    assert!(out.join("ensemble_errors.svg").exists());

    // The same schedule simulated on the ensemble gives the same figures.
    let o = run(&[
        "simulate",
        f.to_str().unwrap(),
        "--control",
        out.join("pwc.csv").to_str().unwrap(),
        "--json",
        dir.join("sim.json").to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = read_json(&dir.join("sim.json"));
    assert!((s["ensemble"]["worst_error"].as_f64().unwrap() - worst).abs() < 1e-9);
    assert!(s["ensemble"].get("nominal").is_none());
}

#[test]
fn sampled_members_and_the_cvar_objective() {
    let dir = scratch("cvar");
    let f = integrator_file(
        &dir,
        "ensemble = \"cvar\"\ncvar_level = 0.5",
        "perturb = { \"b[0][0]\" = 0.5 }\ncount = 7\nseed = 3",
    );
    let o = run(&["solve", f.to_str().unwrap(), "--json", "-", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    let e = &r["ensemble"];
    let b: Vec<f64> = e["members"]
        .as_array()
        .unwrap()
        .iter()
        .skip(1)
        .map(|m| m["params"]["b[0][0]"].as_f64().unwrap())
        .collect();
    assert_eq!(b.len(), 7);
    assert!(b.iter().all(|v| (0.5..1.5).contains(v)), "{b:?}");
    // CVaR at 0.5 is between the mean and the worst error, and not above the nominal schedule's.
    let c = e["objective_value"].as_f64().unwrap();
    assert!(c >= e["mean_error"].as_f64().unwrap() - 1e-12);
    assert!(c <= e["worst_error"].as_f64().unwrap() + 1e-12);
    let errs: Vec<f64> = e["nominal"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["final_error_norm"].as_f64().unwrap())
        .collect();
    let mut s = errs.clone();
    s.sort_by(|a, b| b.partial_cmp(a).unwrap());
    // 8 members, level 0.5: the mean of the worst 4.
    let nominal_cvar = (s[0] + s[1] + s[2] + s[3]) / 4.0;
    assert!(c <= nominal_cvar + 1e-9, "{c} vs {nominal_cvar}");
}

fn refused(text_objective: &str, ensemble: &str, field: &str) {
    let dir = scratch(&format!("bad-{}", field.replace(['.', ' '], "_")));
    let f = integrator_file(&dir, text_objective, ensemble);
    let out = dir.join("out");
    let o = run(&[
        "solve",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{field}: {msg}");
    assert!(msg.contains(field), "{field}: {msg}");
    assert!(!out.join("report.json").exists());
}

#[test]
fn bad_ensembles_exit_2_naming_the_field() {
    refused("", "", "ensemble: has no members");
    refused("", "perturb = { c = 0.1 }", "ensemble.perturb.c");
    refused(
        "",
        "perturb = { \"b[0][0]\" = -0.1 }",
        "ensemble.perturb.b[0][0]",
    );
    refused(
        "",
        "members = [ { lower = [1.0] } ]",
        "ensemble.members[0].lower",
    );
    refused("", "members = []", "ensemble.members");
    refused(
        "",
        "members = [ { \"b[0][0]\" = 2.0 } ]\nnominal = 5",
        "ensemble.nominal",
    );
    refused(
        "",
        "current_error = { std_m_s = 0.05, length_km = 20, time_h = 24 }",
        "ensemble.current_error",
    );
    refused(
        "ensemble = \"worts\"",
        "members = [ { \"b[0][0]\" = 2.0 } ]",
        "did you mean",
    );
    refused(
        "cvar_level = 0.9",
        "members = [ { \"b[0][0]\" = 2.0 } ]",
        "objective.cvar_level",
    );
    refused(
        "",
        "members = [ { \"b[0][0]\" = 2.0 } ]\nsize = 3",
        "ensemble.size",
    );
}

#[test]
fn a_sweep_of_an_ensemble_is_refused_not_run_on_the_nominal_member_alone() {
    let p = common::examples().join("integrator_ensemble.toml");
    let o = run(&[
        "sweep",
        p.to_str().unwrap(),
        "--switchings",
        "0..2",
        "--quiet",
    ]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains("[ensemble]") && msg.contains("pwc solve"),
        "{msg}"
    );
}

fn float_file(dir: &Path, current_error: &str) -> PathBuf {
    let text = include_str!("../examples/float_ensemble.toml").replace(
        "current_error = { std_m_s = 0.05, length_km = 20, time_h = 24, depth_m = 300, count = 15, seed = 1 }",
        current_error,
    );
    let f = dir.join("f.toml");
    std::fs::write(&f, text).unwrap();
    f
}

#[test]
fn float_currents_errors_name_the_member_position_and_time() {
    let dir = scratch("float-bad");
    let f = float_file(
        &dir,
        "current_error = { std_m_s = -0.05, length_km = 20, time_h = 24 }",
    );
    let o = run(&["solve", f.to_str().unwrap(), "--quiet"]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(msg.contains("ensemble.current_error.std_m_s"), "{msg}");
    // Forecast errors of 3 m/s carry some member off the data along the reference's track.
    let f = float_file(
        &dir,
        "current_error = { std_m_s = 3.0, length_km = 20, time_h = 24, count = 4, seed = 1 }",
    );
    let o = run(&["solve", f.to_str().unwrap(), "--quiet"]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains("ensemble member") && msg.contains("lon") && msg.contains("2016-02-"),
        "{msg}"
    );
}

#[test]
fn the_float_demo_ensemble_schedule_beats_the_nominal_one_on_the_worst_member() {
    let dir = scratch("demo-float");
    let out = dir.join("out");
    let o = run(&[
        "demo",
        "float",
        "--ensemble",
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r = read_json(&out.join("report.json"));
    let e = &r["ensemble"];
    assert_eq!(e["members"].as_array().unwrap().len(), 16);
    assert_eq!(e["target"], "goal");
    let robust = e["worst_error"].as_f64().unwrap();
    // The nominal member's schedule keeps only its own sea floor: where it strands on another
    // member, that member is listed and its error counts as +inf (null), worse than any miss.
    let stranded: Vec<usize> = e["nominal"]["stranded_members"]
        .as_array()
        .map(|a| a.iter().map(|i| i.as_u64().unwrap() as usize).collect())
        .unwrap_or_default();
    for &i in &stranded {
        let why = e["nominal"]["members"][i]["stranded"].as_str().unwrap();
        assert!(why.contains("lon") && why.contains("2016-02-"), "{why}");
        assert!(e["nominal"]["members"][i]["miss_m"].is_null());
    }
    assert!(
        e.get("stranded_members").is_none(),
        "the ensemble schedule strands"
    );
    match e["nominal"]["worst_error"].as_f64() {
        Some(nominal) => assert!(robust < nominal, "{robust} vs {nominal}"),
        None => assert!(!stranded.is_empty(), "{}", e["nominal"]),
    }
    // Misses are metres to the goal, per member with the final position.
    let m = &e["members"][3];
    assert!(m["miss_m"].as_f64().unwrap() > 0.0 && m["final_lonlat"].is_array());
    // Every member's track keeps above its sea floor (floor_clearance_m = 0), the block's
    // min_clearance_m the least of theirs.
    let least = e["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["min_clearance_m"].as_f64().unwrap())
        .fold(f64::INFINITY, f64::min);
    assert!(least >= -1e-6, "clearance {least} m");
    assert_eq!(e["min_clearance_m"].as_f64().unwrap(), least);
    assert!(out.join("ensemble_tracks.png").exists());
    // trajectory.nc: one trajectory per member (its contents: tests/ensemble_nc.rs).
    let nc = netcdf_reader::NcFile::from_bytes(&std::fs::read(out.join("trajectory.nc")).unwrap())
        .unwrap();
    assert_eq!(nc.read_variable_as_strings("trajectory").unwrap().len(), 16);
    // The two-model case beside it (Arctic-20km + the embedded Nordic-4km crop, 48 h).
    let t = &r["two_models"];
    let (robust, nominal) = (
        t["worst_miss_m"].as_f64().unwrap(),
        t["nominal_worst_miss_m"].as_f64().unwrap(),
    );
    assert!(robust < nominal, "two models: {robust} vs {nominal}");
    assert_eq!(t["members"].as_array().unwrap().len(), 2);
    assert_eq!(
        t["members"][1]["currents"],
        "Nordic4km_crop_2to4Feb_2016.nc"
    );
    let two = read_json(&out.join("two_models/report.json"));
    assert_eq!(two["ensemble"]["worst_error"].as_f64().unwrap(), robust);
}

#[test]
fn the_odin_demo_ensemble_schedule_beats_the_nominal_one_on_the_worst_member() {
    let o = run(&["demo", "odin", "--ensemble", "--json", "-", "--quiet"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: Value = serde_json::from_slice(&o.stdout).unwrap();
    let e = &r["ensemble"];
    assert_eq!(e["members"].as_array().unwrap().len(), 16);
    for m in e["members"].as_array().unwrap().iter().skip(1) {
        for k in ["m", "ma", "dq"] {
            let v = m["params"][k].as_f64().unwrap();
            let nominal = match k {
                "m" => 123.8,
                "ma" => 70.0,
                _ => 82.435,
            };
            assert!((v / nominal - 1.0).abs() <= 0.1 + 1e-12, "{k} = {v}");
        }
    }
    let (robust, nominal) = (
        e["worst_error"].as_f64().unwrap(),
        e["nominal"]["worst_error"].as_f64().unwrap(),
    );
    assert!(robust < nominal, "{robust} vs {nominal}");
}

#[test]
fn two_ocean_models_share_one_schedule_that_lowers_the_worst_miss() {
    let dir = scratch("two-models");
    let f = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/float_two_models.toml");
    let o = run(&[
        "solve",
        f.to_str().unwrap(),
        "--json",
        dir.join("r.json").to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let e = &read_json(&dir.join("r.json"))["ensemble"];
    let m = e["members"].as_array().unwrap();
    assert_eq!(m.len(), 2);
    assert_eq!(m[1]["currents"], "Nordic4km_crop_2to4Feb_2016.nc");
    let (robust, nominal) = (
        e["worst_error"].as_f64().unwrap(),
        e["nominal"]["worst_error"].as_f64().unwrap(),
    );
    assert!(robust < nominal, "{robust} vs {nominal}");
    // The models disagree by more than 30 km: neither schedule meets the tolerance in both, and
    // the minimax schedule balances the two misses.
    let miss: Vec<f64> = m.iter().map(|x| x["miss_m"].as_f64().unwrap()).collect();
    assert!(miss.iter().all(|v| *v > 400.0));
    assert!((miss[0] - miss[1]).abs() < 0.05 * robust, "{miss:?}");
}

/// The library's ensemble solve (what `pwc batch` and Python call): its typed result carries
/// the report's block, every member's trajectory under both schedules, each equal to a separate
/// simulation of that schedule on that member, and the errors the statistics count.
#[test]
fn the_library_solve_returns_every_member_and_its_trajectory() {
    let p =
        pwc::problem::Problem::load(&common::examples().join("integrator_ensemble.toml")).unwrap();
    let s = pwc::run::solve_problem(&p, None, &|_| {}, &|_| {}).unwrap();
    let e = s.ensemble.as_ref().expect("an ensemble result");
    let report = s.report_json();
    assert_eq!(e.block, report["ensemble"]);
    assert_eq!((e.members.len(), e.nominal), (3, 0));
    let method = pwc::run::settings_of(&p).method_for(p.horizon_s);
    let nominal = e
        .nominal_schedule
        .as_ref()
        .expect("a solve has the nominal schedule");
    for ev in [&e.robust, nominal] {
        let u = ev.pwc.to_signal(&p.control_names());
        for (mb, o) in e.members.iter().zip(&ev.members) {
            let alone =
                pwc::integrate::simulate(&mb.model, &p.x0, &u, p.horizon_s, method).unwrap();
            assert_eq!(o.trajectory.final_state(), o.final_state.as_slice());
            assert!(
                (alone.final_state()[0] - o.final_state[0]).abs() < 1e-12,
                "{}",
                mb.label
            );
        }
    }
    // x(T) = b U for b = 1, 0.5, 2: the minimax schedule has U = 0.8, the nominal one U = 1.
    let errors = e.robust_errors();
    for (got, want) in errors.iter().zip([0.2, 0.6, 0.6]) {
        assert!((got - want).abs() < 1e-6, "{errors:?}");
    }
    let ne = e.nominal_errors().unwrap();
    for (got, want) in ne.iter().zip([0.0, 0.5, 1.0]) {
        assert!((got - want).abs() < 1e-6, "{ne:?}");
    }
    assert_eq!(
        e.robust_stats.worst_error,
        report["ensemble"]["worst_error"]
    );
    // The top level is the nominal member under the ensemble schedule.
    assert_eq!(s.solution.final_state, e.robust.members[0].final_state);
}

#[test]
fn ensembles_too_large_for_memory_are_refused_before_any_member_is_built() {
    let dir = scratch("too-many");
    // A million sampled members, a hundred thousand generated current errors, a hundred million
    // modes: each refused at once (exit 2, the field named), where they used to run out of memory.
    let text = std::fs::read_to_string(common::examples().join("integrator_ensemble.toml"))
        .unwrap()
        .replace(
            "members = [ { \"b[0][0]\" = 0.5 }, { \"b[0][0]\" = 2.0 } ]",
            "perturb = { \"b[0][0]\" = 0.1 }\ncount = 1000000",
        );
    assert!(text.contains("count = 1000000"));
    let sampled = dir.join("sampled.toml");
    std::fs::write(&sampled, &text).unwrap();
    let generated = float_file(
        &dir,
        "current_error = { std_m_s = 0.05, length_km = 20, time_h = 24, count = 100000 }",
    );
    let g = std::fs::read_to_string(&generated).unwrap();
    let moded = dir.join("modes.toml");
    std::fs::write(
        &moded,
        g.replace("count = 100000 }", "count = 4, modes = 100000000 }"),
    )
    .unwrap();
    for (f, field) in [
        (&sampled, "ensemble.count"),
        (&generated, "ensemble.current_error.count"),
        (&moded, "ensemble.current_error.modes"),
    ] {
        let o = run(&["solve", f.to_str().unwrap(), "--quiet"]);
        let msg = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{msg}");
        assert!(msg.contains(field), "{field}: {msg}");
    }
    // Members that fit one by one but not together (a fine step): refused by their memory.
    let fine = dir.join("fine.toml");
    std::fs::write(
        &fine,
        text.replace("count = 1000000", "count = 5000")
            .replace("step_s = 0.01", "step_s = 1e-5"),
    )
    .unwrap();
    let o = run(&["solve", fine.to_str().unwrap(), "--quiet"]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(msg.contains("ensemble") && msg.contains("memory"), "{msg}");
}
