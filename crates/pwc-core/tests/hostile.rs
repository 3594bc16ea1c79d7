//! Hostile inputs to the library (issue 9): horizons below the knot-merging tolerance, huge
//! expressions, extreme weights, unbounded boxes, CSV rows with extra cells. Each must give a
//! result or a typed error naming the field, never a panic, in linear time.

use pwc_core::integrate::{segments, simulate, Method};
use pwc_core::models::expr::{compile, ExprModel, Names};
use pwc_core::models::Linear;
use pwc_core::optimize::{evaluate, solve, PwcProblem, SolveSettings};
use pwc_core::signal::{Pwc, Signal};
use std::collections::BTreeMap;

fn bang_bang() -> Signal {
    Signal::new(
        vec!["u1".into()],
        vec![0.0, 1.0, 2.0],
        vec![vec![1.0], vec![-1.0]],
    )
    .unwrap()
}

#[test]
fn horizons_below_the_merge_tolerance_keep_one_segment() {
    for t_end in [1e-12, 1e-13, 1e-300, f64::MIN_POSITIVE] {
        assert_eq!(
            segments(t_end, &[&[0.0, 0.5 * t_end, 1.0]]),
            vec![(0.0, t_end)]
        );
    }
    // Knots close to the ends merge into them; the ends stay exact.
    let s = segments(2.0, &[&[0.0, 1e-13, 1.0, 2.0 - 1e-13, 2.0]]);
    assert_eq!(s, vec![(0.0, 1.0), (1.0, 2.0)]);
}

#[test]
fn tiny_horizons_simulate_solve_and_evaluate() {
    let model = Linear::double_integrator();
    for t_end in [1e-12, 1e-13, 1e-20] {
        let u = bang_bang();
        let tr = simulate(&model, &[1.0, 2.0], &u, t_end, Method::Rk4 { step_s: 0.01 }).unwrap();
        // x' = v, v' = u = 1 over t_end: x = 1 + 2 t_end + t_end^2 / 2, v = 2 + t_end.
        let x = tr.final_state();
        assert!((x[0] - (1.0 + 2.0 * t_end)).abs() <= 1e-15, "{x:?}");
        assert!((x[1] - (2.0 + t_end)).abs() <= 1e-15, "{x:?}");
        let problem = PwcProblem::new(&model, vec![1.0, 2.0], t_end, u.clone(), 0);
        let sol = solve(&model, &problem, &SolveSettings::default(), &|_| {}).unwrap();
        assert!(sol.final_error_norm <= 1e-15);
        let pwc = Pwc::new(vec![], vec![vec![1.0]], t_end).unwrap();
        let ev = evaluate(&model, &problem, &pwc, &SolveSettings::default()).unwrap();
        assert!(ev.final_error_norm <= 1e-15 && ev.bounds.bound_theorem1.is_finite());
    }
}

#[test]
fn a_200000_term_expression_compiles_to_a_shared_tape() {
    // Distinct terms (k*x, every one a new operation) and repeated ones (shared).
    let distinct: Vec<String> = (1..=100_000).map(|k| format!("{k}*x")).collect();
    let repeated = vec!["sin(v)*u"; 100_000].join(" + ");
    let src = format!("{} + {repeated}", distinct.join(" + "));
    let names = Names {
        states: vec!["x".into(), "v".into()],
        controls: vec!["u".into()],
        params: vec![],
    };
    let tape = compile(&[src, "v".into()], &names, "model.rhs").unwrap();
    // 100 000 MulC, 200 000 - 1 Adds, and one shared sin(v)*u (sin, mul).
    assert!(tape.ops().len() < 300_010, "{}", tape.ops().len());
    let mut out = [0.0; 2];
    tape.eval(&[1.0, 0.0], &[1.0], 0.0, &mut out);
    // sum_k k * 1 = n (n + 1) / 2, and sin(0) = 0.
    assert_eq!(out[0], 100_000.0 * 100_001.0 / 2.0);
}

#[test]
fn errors_in_huge_expressions_echo_an_excerpt() {
    let src = vec!["x"; 50_000].join(" + ") + " + y";
    let e = ExprModel::new(
        vec!["x".into()],
        vec![],
        vec![src],
        BTreeMap::new(),
        BTreeMap::new(),
        None,
        None,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("unknown name 'y'") && e.contains("characters in all"),
        "{e}"
    );
    assert!(e.len() < 1000, "{} characters", e.len());
}

#[test]
fn extreme_weights_are_refused_with_the_fix() {
    let model = Linear::double_integrator();
    let mut problem = PwcProblem::new(&model, vec![0.0, 0.0], 2.0, bang_bang(), 1);
    problem.weights = vec![1e160, 1.0];
    let e = solve(&model, &problem, &SolveSettings::default(), &|_| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("objective.weights[0]") && e.contains("common factor"),
        "{e}"
    );
    // Large but safe weights solve, with the switching found.
    problem.weights = vec![1e60, 1e60];
    let sol = solve(&model, &problem, &SolveSettings::default(), &|_| {}).unwrap();
    assert!((sol.pwc.switching_times[0] - 1.0).abs() < 1e-6);
}

#[test]
fn switchings_of_an_unbounded_box_use_the_signal_span() {
    let u = Signal::new(
        vec!["u".into()],
        vec![0.0, 1.0, 2.0, 3.0, 4.0],
        vec![vec![5.0], vec![-5.0], vec![-5.0 + 1e-6], vec![5.0]],
    )
    .unwrap();
    let inf = f64::INFINITY;
    assert_eq!(u.switchings(&[-inf], &[inf]), vec![1.0, 3.0]);
    assert_eq!(u.switchings(&[-1e308], &[1e308]), vec![1.0, 3.0]);
    assert_eq!(u.switchings(&[-5.0], &[5.0]), vec![1.0, 3.0]);
}

#[test]
fn extra_csv_cells_are_not_called_truncated() {
    let e = Signal::from_csv("t,u\n0,1,7\n1,1\n", "r.csv")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("has 3 cells, the header has 2") && !e.contains("truncated"),
        "{e}"
    );
    let e = Signal::from_csv("t,u,w\n0,1\n1,1,1\n", "r.csv")
        .unwrap_err()
        .to_string();
    assert!(e.contains("truncated") && e.contains("'w'"), "{e}");
    // A header of a million columns is echoed as an excerpt.
    let header = (0..100_000)
        .map(|k| format!("c{k}"))
        .collect::<Vec<_>>()
        .join(",");
    let e = Signal::from_csv(&format!("{header}\n"), "r.csv")
        .unwrap_err()
        .to_string();
    assert!(e.len() < 1000 && e.contains("characters in all"), "{e}");
}
