//! Ensembles and NetCDF (issues 11, 12): trajectory.nc holds one trajectory per member, equal
//! to separate simulations of the same schedule on each member's own model.

mod common;
use common::{examples, run, scratch_in, stderr};
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> common::Scratch {
    scratch_in("ensnc", name)
}

/// trajectory.nc read back: the trajectory names and each variable as rows (trajectory, obs).
struct Nc {
    names: Vec<String>,
    file: netcdf_reader::NcFile,
}

impl Nc {
    fn open(p: &Path) -> Nc {
        let bytes = std::fs::read(p).unwrap();
        let file = netcdf_reader::NcFile::from_bytes(&bytes).unwrap();
        let names = file.read_variable_as_strings("trajectory").unwrap();
        Nc { names, file }
    }
    fn rows(&self, var: &str) -> Vec<Vec<f64>> {
        let v: Vec<f64> = self
            .file
            .read_variable_as_f64(var)
            .unwrap()
            .iter()
            .copied()
            .collect();
        let n = v.len() / self.names.len();
        v.chunks(n).map(|c| c.to_vec()).collect()
    }
    fn string_attr(&self, var: &str, a: &str) -> String {
        self.file
            .variable(var)
            .unwrap()
            .attribute(a)
            .unwrap()
            .value
            .as_string()
            .unwrap()
    }
}

fn close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}: lengths");
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * (1.0 + y.abs()),
            "{what}[{k}]: {x} vs {y}"
        );
    }
}

/// A double integrator (x1' = x2, x2' = b u) whose members differ in the gain b.
fn double_integrator(dir: &Path, name: &str, b: f64, ensemble: &str) -> PathBuf {
    std::fs::write(dir.join("ref.csv"), "t,u1\n0,1\n0.5,-0.5\n1,-0.5\n").unwrap();
    let text = format!(
        r#"
[model]
kind = "linear"
a = [[0.0, 1.0], [0.0, 0.0]]
b = [[0.0], [{b}]]
lower = [-2.0]
upper = [2.0]
[problem]
x0 = [0.0, 0.0]
horizon = 1.0
switchings = 2
[reference]
csv = "ref.csv"
[solver]
step_s = 0.01
{ensemble}
"#
    );
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

fn ok(args: &[&str]) {
    let o = run(args);
    assert!(o.status.success(), "{:?}: {}", args, stderr(&o));
}

/// `pwc simulate PROBLEM --control CONTROL --out OUT`, which must succeed.
fn simulate_to(problem: &Path, control: &Path, out: &Path) {
    ok(&[
        "simulate",
        problem.to_str().unwrap(),
        "--control",
        control.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
}

#[test]
fn linear_ensemble_trajectory_nc_has_one_trajectory_per_member_equal_to_separate_runs() {
    let dir = scratch("linear");
    let gains = [1.0, 0.5, 2.0];
    let f = double_integrator(
        &dir,
        "p.toml",
        gains[0],
        "[objective]\nensemble = \"worst\"\n[ensemble]\nmembers = [ { \"b[1][0]\" = 0.5 }, { \"b[1][0]\" = 2.0 } ]",
    );
    let out = dir.join("out");
    ok(&[
        "solve",
        f.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ]);
    let nc = Nc::open(&out.join("trajectory.nc"));
    assert_eq!(nc.names.len(), 3, "{:?}", nc.names);
    assert_eq!(nc.names[0], "nominal");
    assert!(nc.names[1].contains("0.5"), "{:?}", nc.names);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let labels: Vec<String> = report["ensemble"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["label"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(nc.names, labels);
    let (x1, x2, u, t) = (nc.rows("x1"), nc.rows("x2"), nc.rows("u1"), nc.rows("time"));
    // The same schedule simulated on each member's model alone.
    for (i, b) in gains.iter().enumerate() {
        let g = double_integrator(&dir, &format!("m{i}.toml"), *b, "");
        let sep = dir.join(format!("sep{i}"));
        simulate_to(&g, &out.join("pwc.csv"), &sep);
        let s = Nc::open(&sep.join("trajectory.nc"));
        assert_eq!(s.names[0], "pwc");
        close(&t[i], &s.rows("time")[0], 1e-12, "time");
        close(&x1[i], &s.rows("x1")[0], 1e-9, &format!("member {i} x1"));
        close(&x2[i], &s.rows("x2")[0], 1e-9, &format!("member {i} x2"));
        close(&u[i], &s.rows("u1")[0], 1e-12, &format!("member {i} u"));
        // x2(T) = b * integral of u: the gain shows in the file.
        let last = x2[i].len() - 1;
        assert!((x2[i][last] / x2[0][last] - b).abs() < 1e-6);
    }
}

#[test]
fn two_model_float_trajectory_nc_matches_each_model_simulated_alone() {
    let dir = scratch("float");
    std::fs::write(
        dir.join("c.csv"),
        "t,depth\n0,100\n43200,600\n100000,1200\n172800,1200\n",
    )
    .unwrap();
    let text = std::fs::read_to_string(examples().join("float_two_models.toml"))
        .unwrap()
        .replace("../assets", examples().join("../assets").to_str().unwrap());
    let f = dir.join("two.toml");
    std::fs::write(&f, &text).unwrap();
    let out = dir.join("out");
    let c = dir.join("c.csv");
    simulate_to(&f, &c, &out);
    let nc = Nc::open(&out.join("trajectory.nc"));
    assert_eq!(nc.names.len(), 2, "{:?}", nc.names);
    assert!(nc.names[1].contains("Nordic4km"), "{:?}", nc.names);
    assert_eq!(
        nc.string_attr("time", "units"),
        "seconds since 1970-01-01 00:00:00"
    );
    assert_eq!(nc.string_attr("depth", "positive"), "down");
    let (lon, lat, depth, time) = (
        nc.rows("lon"),
        nc.rows("lat"),
        nc.rows("depth"),
        nc.rows("time"),
    );
    // 2016-02-02T12:00Z in s since 1970.
    assert_eq!(time[1][0], 1_454_414_400.0);
    // The Nordic-4km member alone: the same problem with that file as the model's currents.
    let nordic = examples().join("../assets/ocean/Nordic4km_crop_2to4Feb_2016.nc");
    let alone = text
        .replace(
            "kind = \"float\"                  # the nominal model",
            &format!("kind = \"float\"\ncurrents = \"{}\"\n#", nordic.display()),
        )
        .replace("ensemble = \"worst\"", "")
        .split("[ensemble]")
        .next()
        .unwrap()
        .to_string();
    let g = dir.join("nordic.toml");
    std::fs::write(&g, alone).unwrap();
    let sep = dir.join("sep");
    simulate_to(&g, &c, &sep);
    let s = Nc::open(&sep.join("trajectory.nc"));
    close(&time[1], &s.rows("time")[0], 1e-12, "time");
    close(&lon[1], &s.rows("lon")[0], 1e-9, "lon");
    close(&lat[1], &s.rows("lat")[0], 1e-9, "lat");
    close(&depth[1], &s.rows("depth")[0], 1e-12, "depth");
    // The two models end tens of km apart.
    let n = lon[0].len() - 1;
    let dx = (lon[0][n] - lon[1][n]) * 111.32 * lat[0][n].to_radians().cos();
    let dy = (lat[0][n] - lat[1][n]) * 110.54;
    assert!(dx.hypot(dy) > 10.0, "{dx} {dy} km");
}

#[path = "../crates/pwc-ocean/tests/common/cf3.rs"]
mod cf3;

/// A 24-h float problem on `currents` (from 2016-02-02T12:00Z) with the given `[ensemble]`.
fn float_problem(dir: &Path, name: &str, currents: &str, ensemble: &str) -> PathBuf {
    let text = format!(
        r#"
[model]
kind = "float"
currents = "{currents}"
[problem]
start = [10.637, 68.746]
start_time = "2016-02-02T12:00:00Z"
goal = [10.70, 68.80]
tolerance_m = 400
horizon = "24h"
switchings = 2
[control]
lower = [0.0]
upper = [1500.0]
[reference]
kind = "planner"
[objective]
target = "goal"
[ensemble]
{ensemble}
"#
    );
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

/// The members' labels and final states of `pwc simulate` with the schedule c.csv.
fn member_finals(dir: &Path, f: &Path) -> Vec<(String, Vec<f64>)> {
    let o = run(&[
        "simulate",
        f.to_str().unwrap(),
        "--control",
        dir.join("c.csv").to_str().unwrap(),
        "--json",
        "-",
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    r["ensemble"]["members"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| {
            let s = m["final_state"].as_array().unwrap();
            (
                m["label"].as_str().unwrap().to_string(),
                s.iter().map(|x| x.as_f64().unwrap()).collect(),
            )
        })
        .collect()
}

#[test]
fn a_cf_ensemble_dimension_gives_one_member_per_realization_equal_to_single_files() {
    let dir = scratch("realization");
    std::fs::write(dir.join("c.csv"), "t,depth\n0,50\n30000,400\n86400,400\n").unwrap();
    let factors = [1.0, 0.6, 1.4];
    cf3::write_arctic_members(&dir.join("ens.nc"), Some(("realization", true)), &factors);
    for (k, f) in factors.iter().enumerate() {
        cf3::write_arctic_members(&dir.join(format!("alone{k}.nc")), None, &[*f]);
    }
    let named = float_problem(
        &dir,
        "named.toml",
        "ens.nc",
        "ensemble_dimension = \"realization\"",
    );
    let listed = float_problem(&dir, "listed.toml", "ens.nc", "currents = [\"ens.nc\"]");
    let singles = float_problem(
        &dir,
        "singles.toml",
        "alone0.nc",
        "currents = [\"alone0.nc\", \"alone1.nc\", \"alone2.nc\"]",
    );
    let a = member_finals(&dir, &named);
    let b = member_finals(&dir, &listed);
    let c = member_finals(&dir, &singles);
    assert_eq!(a.len(), 3);
    assert_eq!(a[2].0, "currents: ens.nc realization 2");
    for k in 0..3 {
        assert_eq!(a[k], b[k]);
        close(&a[k].1, &c[k].1, 1e-12, &format!("member {k}"));
    }
    // Different currents, different ends.
    assert!((a[1].1[0] - a[2].1[0]).abs() > 100.0, "{a:?}");
    // An ensemble dimension that is not there: exit 2, naming it and the ones present.
    let bad = float_problem(
        &dir,
        "bad.toml",
        "ens.nc",
        "ensemble_dimension = \"member\"",
    );
    let o = run(&["solve", bad.to_str().unwrap(), "--quiet"]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    for needle in [
        "ensemble_dimension",
        "'member'",
        "ens.nc",
        "realization = 3",
        "time = 5",
    ] {
        assert!(msg.contains(needle), "{needle}: {msg}");
    }
    // A plain file named with an ensemble dimension.
    let bad = float_problem(
        &dir,
        "bad2.toml",
        "alone0.nc",
        "ensemble_dimension = \"realization\"",
    );
    let o = run(&["solve", bad.to_str().unwrap(), "--quiet"]);
    let msg = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{msg}");
    assert!(
        msg.contains("'realization'") && msg.contains("alone0.nc"),
        "{msg}"
    );
}
