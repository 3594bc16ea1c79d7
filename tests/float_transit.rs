//! The float's vertical transit (`model.w_max`) and sea floor (`model.floor_clearance_m`):
//! infinite w_max is the instantaneous model bit for bit; a ramp through an analytic
//! depth-sheared flow moves the float by the closed-form integral; exact sensitivities against
//! finite differences; a schedule tempted below a shallow bank is kept above it; a track that
//! strands is an error; bad keys exit 2.
mod common;
use common::{examples, run, stderr};
use pwc::integrate::{final_sensitivities, simulate, Method};
use pwc::models::float::Float;
use pwc::ocean::{Bank, ShearedCurrent};
use pwc::optimize::{pack, solve, unpack, PwcProblem, SolveSettings};
use pwc::signal::{Pwc, Signal};

fn sheared() -> ShearedCurrent {
    ShearedCurrent {
        omega: 2e-5,
        ..ShearedCurrent::default()
    }
}

fn schedule() -> Pwc {
    Pwc::new(
        vec![3600.0, 12_000.0, 15_000.0],
        vec![vec![100.0], vec![900.0], vec![300.0], vec![450.0]],
        21_600.0,
    )
    .unwrap()
}

#[test]
fn infinite_w_max_is_the_instantaneous_model_bit_for_bit() {
    let c = sheared();
    let plain = Float::new(c.clone(), c.t0).unwrap();
    let inf = Float::new(c.clone(), c.t0)
        .unwrap()
        .with_transit(f64::INFINITY, None)
        .unwrap();
    let m = Method::Rk4 { step_s: 600.0 };
    let (a, b) = (
        final_sensitivities(&plain, &[0.0, 0.0], &schedule(), m).unwrap(),
        final_sensitivities(&inf, &[0.0, 0.0], &schedule(), m).unwrap(),
    );
    assert_eq!(a.x_final.as_slice(), b.x_final.as_slice());
    assert_eq!(a.d_times.as_slice(), b.d_times.as_slice());
    assert_eq!(a.d_values.as_slice(), b.d_values.as_slice());
    let u = schedule().to_signal(&["depth".into()]);
    let (ta, tb) = (
        simulate(&plain, &[0.0, 0.0], &u, 21_600.0, m).unwrap(),
        simulate(&inf, &[0.0, 0.0], &u, 21_600.0, m).unwrap(),
    );
    assert_eq!(ta.x, tb.x);
    assert_eq!(ta.t, tb.t);
}

/// A complex number (re, im): the horizontal velocity u + i v.
#[derive(Debug, Clone, Copy)]
struct Complex64 {
    re: f64,
    im: f64,
}
impl Complex64 {
    fn new(re: f64, im: f64) -> Self {
        Complex64 { re, im }
    }
    fn from_polar(r: f64, phi: f64) -> Self {
        Complex64::new(r * phi.cos(), r * phi.sin())
    }
    fn exp(self) -> Self {
        Complex64::from_polar(self.re.exp(), self.im)
    }
}
impl std::ops::Add for Complex64 {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Complex64::new(self.re + o.re, self.im + o.im)
    }
}
impl std::ops::Sub for Complex64 {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Complex64::new(self.re - o.re, self.im - o.im)
    }
}
impl std::ops::Sub<f64> for Complex64 {
    type Output = Self;
    fn sub(self, o: f64) -> Self {
        Complex64::new(self.re - o, self.im)
    }
}
impl std::ops::Mul for Complex64 {
    type Output = Self;
    fn mul(self, o: Self) -> Self {
        Complex64::new(
            self.re * o.re - self.im * o.im,
            self.re * o.im + self.im * o.re,
        )
    }
}
impl std::ops::Mul<f64> for Complex64 {
    type Output = Self;
    fn mul(self, o: f64) -> Self {
        Complex64::new(self.re * o, self.im * o)
    }
}
impl std::ops::Div for Complex64 {
    type Output = Self;
    fn div(self, o: Self) -> Self {
        let d = o.re * o.re + o.im * o.im;
        Complex64::new(
            (self.re * o.re + self.im * o.im) / d,
            (self.im * o.re - self.re * o.im) / d,
        )
    }
}
impl std::ops::Div<f64> for Complex64 {
    type Output = Self;
    fn div(self, o: f64) -> Self {
        Complex64::new(self.re / o, self.im / o)
    }
}
impl std::fmt::Display for Complex64 {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{} + {} i", self.re, self.im)
    }
}

/// The integral of the complex velocity (u + i v, m/s) of the default sheared current over
/// depth z0..z1 (m^2/s): speed (a e^(-z/L) + b), direction pi z / H.
fn depth_integral(z0: f64, z1: f64) -> Complex64 {
    let c = ShearedCurrent::default();
    let k = Complex64::new(0.0, std::f64::consts::PI / c.half_turn_depth);
    let s = k - 1.0 / c.decay_depth;
    let prim = |z: f64| {
        (s * Complex64::new(z, 0.0)).exp() * c.surface_speed / s
            + (k * Complex64::new(z, 0.0)).exp() * c.deep_speed / k
    };
    prim(z1) - prim(z0)
}

fn velocity(z: f64) -> Complex64 {
    let c = ShearedCurrent::default();
    let speed = c.surface_speed * (-z / c.decay_depth).exp() + c.deep_speed;
    Complex64::from_polar(speed, std::f64::consts::PI * z / c.half_turn_depth)
}

#[test]
fn a_ramp_through_a_sheared_flow_moves_the_float_by_the_depth_integral() {
    let c = ShearedCurrent::default();
    let pwc = Pwc::new(vec![3600.0], vec![vec![100.0], vec![700.0]], 14_400.0).unwrap();
    let u = pwc.to_signal(&["depth".into()]);
    let m = Method::Rk4 { step_s: 60.0 };
    // 0.1 m/s: the 600 m descent takes 6000 s and finishes at 9600 s, then 4800 s at 700 m.
    let f = Float::new(c.clone(), c.t0)
        .unwrap()
        .with_transit(0.1, None)
        .unwrap();
    let x = simulate(&f, &[0.0, 0.0], &u, 14_400.0, m).unwrap();
    let exact =
        velocity(100.0) * 3600.0 + depth_integral(100.0, 700.0) / 0.1 + velocity(700.0) * 4800.0;
    let got = x.final_state();
    assert!(
        (got[0] - exact.re).abs() < 1e-6 && (got[1] - exact.im).abs() < 1e-6,
        "{got:?} vs {exact}"
    );
    // 0.02 m/s: the descent does not finish; after 10800 s the float is at 100 + 216 = 316 m.
    let f = f.with_transit(0.02, None).unwrap();
    let x = simulate(&f, &[0.0, 0.0], &u, 14_400.0, m).unwrap();
    let exact = velocity(100.0) * 3600.0 + depth_integral(100.0, 316.0) / 0.02;
    let got = x.final_state();
    assert!(
        (got[0] - exact.re).abs() < 1e-6 && (got[1] - exact.im).abs() < 1e-6,
        "{got:?} vs {exact}"
    );
    // The instantaneous model differs by kilometres: the transit matters.
    let inst = Float::new(c.clone(), c.t0).unwrap();
    let xi = simulate(&inst, &[0.0, 0.0], &u, 14_400.0, m).unwrap();
    assert!((xi.final_state()[0] - got[0]).hypot(xi.final_state()[1] - got[1]) > 500.0);
}

#[test]
fn float_sensitivities_with_ramps_match_finite_differences() {
    let c = sheared();
    let m = Method::Rk4 { step_s: 300.0 };
    // 0.1 m/s: the 800 m descent of piece 1 (8000 s) finishes, the 600 m ascent in the 3000 s
    // piece 2 does not; 0.05 m/s from the surface: none of the first three finishes.
    for (w, start) in [(0.1, None), (0.05, Some(0.0))] {
        let f = Float::new(c.clone(), c.t0)
            .unwrap()
            .with_transit(w, start)
            .unwrap();
        let p = schedule();
        let s = final_sensitivities(&f, &[0.0, 0.0], &p, m).unwrap();
        let xf = |q: &[f64]| {
            let q = unpack(q, p.sigma(), 1, p.horizon);
            final_sensitivities(&f, &[0.0, 0.0], &q, m).unwrap().x_final
        };
        // Every parameter (times, then depths, as the NLP packs them), central differences.
        let q = pack(&p);
        for k in 0..q.len() {
            let (mut a, mut b) = (q.clone(), q.clone());
            a[k] += 1e-3;
            b[k] -= 1e-3;
            let fd = (xf(&a) - xf(&b)) / 2e-3;
            let exact = match k < p.sigma() {
                true => s.d_times.column(k),
                false => s.d_values.column(k - p.sigma()),
            };
            let err = (&fd - exact).norm();
            let scale = s.d_times.norm().max(s.d_values.norm());
            assert!(
                err <= 1e-6 * scale,
                "w {w}, parameter {k}: fd {fd} vs {exact}"
            );
        }
    }
}

/// A float aimed at where 10 h at 1500 m takes it (2.16 km along -y), over a bank at
/// (0, -1000) m rising to 400 m, with 50 m clearance.
fn banked(bank: Option<Bank>) -> Float<ShearedCurrent> {
    let c = ShearedCurrent {
        bank,
        ..ShearedCurrent::default()
    };
    Float::new(c.clone(), c.t0)
        .unwrap()
        .with_transit(0.1, None)
        .unwrap()
        .with_floor_clearance(50.0)
        .unwrap()
}

const BANK: Bank = Bank {
    x_m: 0.0,
    y_m: -1000.0,
    radius_m: 600.0,
    top_m: 400.0,
};

fn aimed_problem(f: &Float<ShearedCurrent>) -> PwcProblem {
    let horizon = 36_000.0;
    let surface = Signal::new(vec!["depth".into()], vec![0.0, horizon], vec![vec![0.0]]).unwrap();
    let deep = Signal::new(vec!["depth".into()], vec![0.0, horizon], vec![vec![1500.0]]).unwrap();
    let m = Method::Rk4 { step_s: 600.0 };
    let aim = simulate(&banked(None), &[0.0, 0.0], &deep, horizon, m).unwrap();
    PwcProblem {
        target: Some(aim.final_state().to_vec()),
        min_dwell_s: 1800.0,
        ..PwcProblem::new(f, vec![0.0, 0.0], horizon, surface, 2)
    }
}

#[test]
fn a_schedule_tempted_below_a_bank_is_kept_above_it() {
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 600.0 },
        ..SolveSettings::default()
    };
    let free = banked(None);
    let fenced = banked(Some(BANK));
    let unconstrained = solve(&free, &aimed_problem(&free), &settings, &|_| {}).unwrap();
    let kept = solve(&fenced, &aimed_problem(&fenced), &settings, &|_| {}).unwrap();
    let u = |s: &pwc::optimize::Solution| s.pwc.to_signal(&["depth".into()]);
    // Without the bank the best schedule runs deep across it: on the banked floor its
    // clearance would be negative.
    let over = fenced
        .min_clearance_m(&u(&unconstrained), &unconstrained.trajectory)
        .unwrap();
    assert!(
        over < 0.0,
        "the unconstrained schedule clears the bank by {over} m"
    );
    // With it the schedule keeps 50 m above the floor all along its track.
    let clearance = fenced.min_clearance_m(&u(&kept), &kept.trajectory).unwrap();
    assert!(clearance >= 50.0 - 1e-6, "clearance {clearance} m");
    assert!(kept.objective_norm > unconstrained.objective_norm);
}

#[test]
fn a_track_that_strands_is_an_error_saying_where() {
    // A bank rising to 20 m right under the start: no depth keeps 50 m above the floor.
    let f = banked(Some(Bank {
        x_m: 0.0,
        y_m: 0.0,
        radius_m: 600.0,
        top_m: 20.0,
    }));
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 600.0 },
        ..SolveSettings::default()
    };
    let err = solve(&f, &aimed_problem(&f), &settings, &|_| {})
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("strands") && err.contains("floor_clearance_m"),
        "{err}"
    );
}

#[test]
fn bad_w_max_and_clearance_exit_2_naming_the_key() {
    let dir = common::scratch_in("float_transit", "bad");
    let base = std::fs::read_to_string(examples().join("float.toml")).unwrap();
    for (line, key) in [
        ("w_max = 0", "model.w_max"),
        ("w_max = -0.1", "model.w_max"),
        ("w_max = nan", "model.w_max"),
        ("w_max = \"fast\"", "model.w_max"),
        ("floor_clearance_m = -5", "model.floor_clearance_m"),
        ("floor_clearance_m = nan", "model.floor_clearance_m"),
        ("start_depth_m = 10", "model.start_depth_m"),
    ] {
        let file = dir.join("bad.toml");
        std::fs::write(
            &file,
            base.replace("kind = \"float\"", &format!("kind = \"float\"\n{line}")),
        )
        .unwrap();
        let o = run(&["solve", file.to_str().unwrap(), "--quiet"]);
        assert_eq!(o.status.code(), Some(2), "{line}: {}", stderr(&o));
        assert!(stderr(&o).contains(key), "{line}: {}", stderr(&o));
    }
}

#[test]
fn w_max_inf_in_a_problem_file_gives_the_same_report() {
    let dir = common::scratch_in("float_transit", "inf");
    let base = std::fs::read_to_string(examples().join("float.toml")).unwrap();
    let inf = dir.join("inf.toml");
    std::fs::write(
        &inf,
        base.replace("kind = \"float\"", "kind = \"float\"\nw_max = \"inf\""),
    )
    .unwrap();
    let control = dir.join("control.csv");
    std::fs::write(&control, "t,depth\n0,20\n40000,300\n120000,60\n259200,60\n").unwrap();
    let report = |path: &std::path::Path| -> serde_json::Value {
        let o = run(&[
            "simulate",
            path.to_str().unwrap(),
            "--control",
            control.to_str().unwrap(),
            "--json",
            "-",
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let (a, b) = (report(&examples().join("float.toml")), report(&inf));
    for key in [
        "final_state",
        "final_lonlat",
        "miss_m",
        "reference_final_state",
    ] {
        assert_eq!(a[key], b[key], "{key}");
    }
}

#[test]
fn the_transit_example_solves_and_simulates_end_to_end() {
    let dir = common::scratch_in("float_transit", "example");
    let problem = examples().join("float_transit.toml");
    let o = run(&[
        "solve",
        problem.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(r["w_max_m_s"], 0.1);
    assert!(r["miss_m"].as_f64().unwrap() < 400.0, "{}", r["miss_m"]);
    assert!(r["min_clearance_m"].as_f64().unwrap() >= 10.0 - 1e-6);
    // The trajectory's depth is the depth passed: from the surface, at most 0.1 m/s.
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').take(4).map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows[0][3], 0.0);
    for w in rows.windows(2) {
        assert!((w[1][3] - w[0][3]).abs() <= 0.1 * (w[1][0] - w[0][0]) + 1e-6);
    }
    let o = run(&[
        "simulate",
        problem.to_str().unwrap(),
        "--control",
        dir.join("pwc.csv").to_str().unwrap(),
        "--json",
        "-",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for (a, b) in s["final_state"]
        .as_array()
        .unwrap()
        .iter()
        .zip(r["final_state"].as_array().unwrap())
    {
        assert!((a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 1e-3);
    }
}
