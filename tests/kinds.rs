//! A model kind defined outside the library: registered, parsed from a problem file with its own
//! keys (unknown ones get a hint from its list), solved, and its report keys added.

use pwc::error::Result;
use pwc::kinds::{BuildContext, ModelKind, Registry, Run};
use pwc::models::{AnyModel, Linear};
use pwc::optimize::{solve, SolveSettings};
use pwc::problem::Problem;
use serde_json::{json, Map, Value};
use std::path::Path;

/// x'' = -k x + u (a spring of stiffness k, 1/s^2, per unit mass), as a linear model.
#[derive(Debug)]
struct Spring;

impl ModelKind for Spring {
    fn name(&self) -> &'static str {
        "spring"
    }
    fn keys(&self) -> Vec<String> {
        vec!["k".into()]
    }
    fn build(&self, table: &toml::Table, _ctx: &BuildContext) -> Result<AnyModel> {
        let k = table.get("k").and_then(|v| v.as_float()).unwrap_or(1.0);
        let a = nalgebra::DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -k, 0.0]);
        let b = nalgebra::DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        Ok(Linear::new(a, b)?.into())
    }
    fn report_keys(&self, run: &Run) -> Result<Map<String, Value>> {
        let x = &run.solution.final_state;
        let mut m = Map::new();
        m.insert("spring_energy".into(), json!(0.5 * x[1] * x[1]));
        Ok(m)
    }
}

const FILE: &str = r#"
[model]
kind = "spring"
k = 4.0
[problem]
x0 = [1.0, 0.0]
horizon = 2.0
switchings = 1
[reference]
csv = "bang_bang.csv"
"#;

#[test]
fn a_kind_defined_here_is_registered_parsed_and_solved() {
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    let registry = Registry::builtin().register(Spring);
    assert!(registry.names().contains(&"spring"));
    // Unknown to the built-in registry ...
    let e = Problem::from_str(FILE, "spring.toml", &examples).unwrap_err();
    assert!(e.to_string().contains("unknown model kind 'spring'"), "{e}");
    // ... known to this one, with its own keys and hints.
    let p = Problem::from_str_with(FILE, "spring.toml", &examples, &registry).unwrap();
    assert_eq!(p.model_kind, "spring");
    let AnyModel::Linear(lin) = &p.model else {
        panic!("a linear model")
    };
    assert_eq!(lin.a[(1, 0)], -4.0);
    let typo = FILE.replace("k = 4.0", "kk = 4.0");
    let e = Problem::from_str_with(&typo, "spring.toml", &examples, &registry).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("model.kk") && msg.contains("did you mean `k`"),
        "{msg}"
    );

    let reference = p.reference(&|_| {}).unwrap();
    let problem = pwc::optimize::PwcProblem::new(
        &p.model,
        p.x0.clone(),
        p.horizon_s,
        reference.signal.clone(),
        1,
    );
    let sol = solve(&p.model, &problem, &SolveSettings::default(), &|_| {}).unwrap();
    let run = Run {
        problem: &p,
        reference: &reference,
        pwc_problem: &problem,
        solution: &sol,
    };
    let keys = p.kind.report_keys(&run).unwrap();
    let v = sol.final_state[1];
    assert_eq!(keys["spring_energy"], json!(0.5 * v * v));
}
