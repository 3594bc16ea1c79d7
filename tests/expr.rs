//! Expression models against the built-in ones (same trajectories, same exact Jacobians), and
//! property tests: the expression, problem-file and CSV parsers never panic on arbitrary input.

use nalgebra::DMatrix;
use proptest::prelude::*;
use pwc::integrate::{final_sensitivities, simulate, Method};
use pwc::models::expr::{compile, ExprModel, Names};
use pwc::models::{Linear, Pendulum};
use pwc::problem::Problem;
use pwc::signal::{Pwc, Signal};
use pwc::system::{jacobians, System};
use std::collections::BTreeMap;
use std::path::Path;

fn expr(
    states: &[&str],
    controls: &[&str],
    rhs: &[&str],
    params: &[(&str, f64)],
    lower: f64,
    upper: f64,
) -> ExprModel {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let m = controls.len();
    ExprModel::new(
        s(states),
        s(controls),
        s(rhs),
        params.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        BTreeMap::new(),
        Some(vec![lower; m]),
        Some(vec![upper; m]),
    )
    .unwrap()
}

fn bang_bang() -> Signal {
    Signal::new(
        vec!["u".into()],
        vec![0.0, 0.5, 0.8, 1.5, 2.5, 3.0, 4.0],
        vec![
            vec![1.0],
            vec![-1.0],
            vec![1.0],
            vec![-1.0],
            vec![1.0],
            vec![-1.0],
        ],
    )
    .unwrap()
}

#[test]
fn expr_double_integrator_matches_linear_to_1e_12() {
    let lin = Linear::double_integrator();
    let ex = expr(&["x", "v"], &["u"], &["v", "u"], &[], -1.0, 1.0);
    assert!(ex.is_control_affine());
    let u = bang_bang();
    for method in [
        Method::Rk4 { step_s: 0.01 },
        Method::Dopri {
            rtol: 1e-10,
            atol: 1e-12,
            max_step_s: 0.1,
        },
    ] {
        let a = simulate(&lin, &[0.3, -0.2], &u, 4.0, method).unwrap();
        let b = simulate(&ex, &[0.3, -0.2], &u, 4.0, method).unwrap();
        assert_eq!(a.t.len(), b.t.len());
        for (xa, xb) in a.x.iter().zip(&b.x) {
            for i in 0..2 {
                assert!((xa[i] - xb[i]).abs() <= 1e-12, "{xa:?} vs {xb:?}");
            }
        }
    }
    // Sensitivities (dual-number Jacobians through the tape) agree too.
    let pwc = Pwc::new(vec![1.2, 2.9], vec![vec![0.7], vec![-0.4], vec![0.1]], 4.0).unwrap();
    let sa = final_sensitivities(&lin, &[0.0, 0.0], &pwc, Method::Rk4 { step_s: 0.01 }).unwrap();
    let sb = final_sensitivities(&ex, &[0.0, 0.0], &pwc, Method::Rk4 { step_s: 0.01 }).unwrap();
    assert!((sa.x_final - sb.x_final).amax() <= 1e-12);
    assert!((sa.d_times - sb.d_times).amax() <= 1e-12);
    assert!((sa.d_values - sb.d_values).amax() <= 1e-12);
}

#[test]
fn expr_pendulum_matches_builtin_with_exact_jacobians() {
    let p = Pendulum::default();
    let ex = expr(
        &["theta", "omega"],
        &["u"],
        &["omega", "-g*sin(theta) - c*omega + u"],
        &[("g", p.g_over_l), ("c", p.damping)],
        -p.umax,
        p.umax,
    );
    assert!(ex.is_control_affine());
    for &(x, u, t) in &[([0.3, -1.0], [0.5], 0.0), ([2.0, 0.1], [-2.0], 1.5)] {
        let (fa, aa, ba) = jacobians(&p, &x, &u, t).unwrap();
        let (fb, ab, bb) = jacobians(&ex, &x, &u, t).unwrap();
        assert!(
            (fa - fb).amax() <= 1e-14 && (aa - ab).amax() <= 1e-14 && (ba - bb).amax() <= 1e-14
        );
    }
    let u = Signal::new(
        vec!["u".into()],
        vec![0.0, 0.6, 1.1, 3.0],
        vec![vec![2.0], vec![-2.0], vec![2.0]],
    )
    .unwrap();
    let a = simulate(&p, &[0.5, 0.0], &u, 3.0, Method::Rk4 { step_s: 0.005 }).unwrap();
    let b = simulate(&ex, &[0.5, 0.0], &u, 3.0, Method::Rk4 { step_s: 0.005 }).unwrap();
    for (xa, xb) in a.x.iter().zip(&b.x) {
        assert!((xa[0] - xb[0]).abs() <= 1e-12 && (xa[1] - xb[1]).abs() <= 1e-12);
    }
}

#[test]
fn expr_jacobian_of_a_nonlinear_model_is_exact() {
    // F = (v, u - k v |v| + sin(x) t + max(x, 0)^2, exp(u) x) : hand-derived Jacobians.
    let ex = expr(
        &["x", "v", "w"],
        &["u"],
        &["v", "u - k*v*abs(v) + sin(x)*t + max(x, 0)^2", "exp(u)*x"],
        &[("k", 0.5)],
        -1.0,
        1.0,
    );
    assert!(!ex.is_control_affine());
    let (x, v, u, t) = (0.7, -1.3, 0.2, 2.0);
    let (f, a, b) = jacobians(&ex, &[x, v, 0.0], &[u], t).unwrap();
    assert!((f[1] - (u - 0.5 * v * v.abs() + x.sin() * t + x * x)).abs() < 1e-14);
    let a_exp = DMatrix::from_row_slice(
        3,
        3,
        &[
            0.0,
            1.0,
            0.0,
            x.cos() * t + 2.0 * x,
            -0.5 * 2.0 * v.abs(),
            0.0,
            u.exp(),
            0.0,
            0.0,
        ],
    );
    let b_exp = DMatrix::from_row_slice(3, 1, &[0.0, 1.0, u.exp() * x]);
    assert!((&a - a_exp).amax() < 1e-14, "{a}");
    assert!((&b - b_exp).amax() < 1e-14, "{b}");
}

#[test]
fn expr_model_construction_errors() {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let e = ExprModel::new(
        s(&["x"]),
        s(&["u"]),
        s(&["u", "x"]),
        BTreeMap::new(),
        BTreeMap::new(),
        None,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("model.rhs") && e.contains("expected 1"), "{e}");
    let e = ExprModel::new(
        s(&["x", "x"]),
        s(&["u"]),
        s(&["u", "x"]),
        BTreeMap::new(),
        BTreeMap::new(),
        None,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("used twice"), "{e}");
    let e = ExprModel::new(
        s(&["t"]),
        s(&["u"]),
        s(&["u"]),
        BTreeMap::new(),
        BTreeMap::new(),
        None,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("reserved"), "{e}");
    let e = ExprModel::new(
        s(&["x"]),
        s(&["u"]),
        s(&["u"]),
        BTreeMap::new(),
        BTreeMap::new(),
        Some(vec![1.0]),
        Some(vec![-1.0]),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("model.lower[0]"), "{e}");
}

fn names() -> Names {
    Names {
        states: vec!["x".into(), "v".into()],
        controls: vec!["u".into()],
        params: vec![("k".into(), 1.0)],
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]

    #[test]
    fn expression_parser_never_panics(s in "\\PC{0,60}") {
        let _ = compile(&[s], &names(), "e");
    }

    #[test]
    fn expression_parser_never_panics_on_near_expressions(
        parts in proptest::collection::vec(prop_oneof![
            Just("x"), Just("v"), Just("u"), Just("k"), Just("t"), Just("1.5"), Just("2"), Just("+"), Just("-"),
            Just("*"), Just("/"), Just("^"), Just("("), Just(")"), Just(","), Just("sin"), Just("max"), Just("abs"), Just("e3"), Just(" ")
        ], 0..40)
    ) {
        let s: String = parts.concat();
        if let Ok(tape) = compile(&[s], &names(), "e") {
            let mut o = [0.0];
            tape.eval(&[0.3, -0.2], &[0.1], 0.5, &mut o);
        }
    }

    #[test]
    fn csv_parser_never_panics(s in "\\PC{0,200}") {
        let _ = Signal::from_csv(&s, "x.csv");
    }

    #[test]
    fn csv_parser_never_panics_on_near_csv(rows in proptest::collection::vec(proptest::collection::vec(prop_oneof![
        Just("t".to_string()), Just("u".to_string()), Just("".to_string()), Just("nan".to_string()), Just("1e400".to_string()),
        (-5.0f64..5.0).prop_map(|v| format!("{v}"))
    ], 0..4), 0..8)) {
        let text: String = rows.iter().map(|r| r.join(",") + "\n").collect();
        let _ = Signal::from_csv(&text, "x.csv");
    }

    #[test]
    fn problem_parser_never_panics(s in "\\PC{0,300}") {
        let _ = Problem::from_str(&s, "p.toml", Path::new("."));
    }

    #[test]
    fn problem_parser_never_panics_on_near_files(
        kind in prop_oneof![Just("expr"), Just("linear"), Just("pendulum"), Just("odin"), Just("double_integrator"), Just("x")],
        x0 in proptest::collection::vec(-1e3f64..1e3, 0..4),
        horizon in prop_oneof![Just("4.0".to_string()), Just("-1".to_string()), Just("\"72h\"".to_string()), Just("\"h\"".to_string()), Just("nan".to_string()), Just("0".to_string())],
        sw in -3i64..5,
        rhs in prop_oneof![Just("[\"v\", \"u\"]"), Just("[\"v\"]"), Just("[\"(\", \"u\"]"), Just("[]")],
        extra in prop_oneof![Just(""), Just("[control]\nlower = [1.0]\nupper = [-1.0]\n"), Just("[objective]\nnorm = \"3\"\n"), Just("[solver]\nstep_s = 0\n"), Just("[reference]\nkind = \"time-optimal\"\n"), Just("[reference]\n"), Just("[control]\nmin_dwell = 100.0\n")],
    ) {
        let x0s: Vec<String> = x0.iter().map(|v| format!("{v:?}")).collect();
        let text = format!("[model]\nkind = \"{kind}\"\nstates = [\"x\", \"v\"]\ncontrols = [\"u\"]\nrhs = {rhs}\na = [[0.0, 1.0], [0.0, 0.0]]\nb = [[0.0], [1.0]]\n[problem]\nx0 = [{}]\nhorizon = {horizon}\nswitchings = {sw}\n{extra}", x0s.join(", "));
        if let Ok(p) = Problem::from_str(&text, "p.toml", Path::new(".")) {
            let _ = p.sigma(None);
            let _ = p.reference(&|_| {});
        }
    }
}
