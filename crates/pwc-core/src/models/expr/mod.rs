//! User-defined models from expressions (`kind = "expr"` in a problem file).
//!
//! ```toml
//! [model]
//! kind = "expr"
//! states = ["x", "v"]
//! controls = ["u"]
//! rhs = ["v", "u - k*v*abs(v)"]
//! params = { k = 0.5 }
//! units = { x = "m", v = "m/s", u = "m/s^2" }   # optional
//! lower = [-1.0]                                 # optional default box (else [-1, 1])
//! upper = [1.0]
//! ```
//!
//! Grammar: numbers (`1`, `2.5`, `1e-3`), names (states, controls, params and `t`, the time in s
//! since the start), `+ - * / ^` (`^` is right-associative and binds tighter than unary minus,
//! so `-x^2 = -(x^2)`), parentheses, and the functions `sin cos tan exp log sqrt abs tanh`
//! (one argument) and `min max` (two arguments). `log` is the natural logarithm.
//!
//! Each expression is parsed once into a compact tape ([`Tape`]): a vector of operations whose
//! operands are slot indices of earlier operations. Parameters and constant sub-expressions are
//! folded at parse time. Evaluation walks the tape generically over the scalar type
//! ([`crate::system::Scalar`]), with no string work, so dual numbers give exact Jacobians through
//! the same code path as built-in models.
//!
//! Control affinity ([`System::is_control_affine`]) is *detected statically* on the tape: each
//! slot carries its polynomial degree in the controls (0, 1 or "nonlinear"); a model is
//! control-affine when every right-hand side has degree <= 1. The detection is conservative
//! (e.g. `u*u - u*u + u` is reported as not affine), never wrong in the other direction.
//!
//! Division by zero or the logarithm of a negative number is not caught here: the NaN or infinity
//! propagates to the integrator, which stops with [`crate::Error::NonFinite`] naming the time
//! and the state.
//!
//! One step a file: `lex` (text to tokens), `parse` (tokens to operations, [`compile`]), `build`
//! (folding and sharing into a [`Tape`]), `tape` (the operations and their evaluation); the model
//! itself is here.

mod build;
mod lex;
mod parse;
mod tape;

pub use lex::ParseError;
pub use parse::{compile, Names};
pub use tape::{Func, Op, Tape};

use crate::error::{Error, Result};
use crate::system::{Quantity, Scalar, System};
use parse::list_or_none;
use std::collections::BTreeMap;

/// A model x' = F(x, u, t) whose right-hand side is given by expressions.
#[derive(Debug, Clone)]
pub struct ExprModel {
    states: Vec<Quantity>,
    controls: Vec<Quantity>,
    /// Source expressions (one per state).
    pub rhs_src: Vec<String>,
    tape: Tape,
    lower: Vec<f64>,
    upper: Vec<f64>,
    affine: bool,
}

fn check_ident(name: &str, field: &str) -> Result<()> {
    let mut ch = name.chars();
    let ok = ch.next().is_some_and(|c| c.is_alphabetic() || c == '_')
        && ch.all(|c| c.is_alphanumeric() || c == '_');
    if !ok {
        return Err(Error::input(
            field,
            format!("'{name}' is not a valid name (letters, digits and _, starting with a letter)"),
        ));
    }
    if name == "t"
        || name == "pi"
        || Func::from_name(name).is_some()
        || name == "min"
        || name == "max"
    {
        return Err(Error::input(
            field,
            format!("'{name}' is reserved (time t, pi and the function names)"),
        ));
    }
    Ok(())
}

impl ExprModel {
    /// Builds and compiles a model. `units` maps state/control names to units (missing: "").
    /// `lower`/`upper` default to [-1, 1] per control.
    pub fn new(
        states: Vec<String>,
        controls: Vec<String>,
        rhs: Vec<String>,
        params: BTreeMap<String, f64>,
        units: BTreeMap<String, String>,
        lower: Option<Vec<f64>>,
        upper: Option<Vec<f64>>,
    ) -> Result<Self> {
        if states.is_empty() {
            return Err(Error::input(
                "model.states",
                "needs at least one state name",
            ));
        }
        let mut seen = std::collections::BTreeSet::new();
        for (field, list) in [("model.states", &states), ("model.controls", &controls)] {
            for (i, n) in list.iter().enumerate() {
                check_ident(n, &format!("{field}[{i}]"))?;
                if !seen.insert(n.clone()) {
                    return Err(Error::input(
                        format!("{field}[{i}]"),
                        format!("name '{n}' is used twice"),
                    ));
                }
            }
        }
        for (n, v) in &params {
            check_ident(n, &format!("model.params.{n}"))?;
            if seen.contains(n) {
                return Err(Error::input(
                    format!("model.params.{n}"),
                    format!("'{n}' is already a state or control name"),
                ));
            }
            if !v.is_finite() {
                return Err(Error::input(
                    format!("model.params.{n}"),
                    format!("must be a finite number, got {v}"),
                ));
            }
        }
        for n in units.keys() {
            if !seen.contains(n) {
                return Err(Error::input(
                    format!("model.units.{n}"),
                    format!(
                        "'{n}' is not a state or control (states: {}; controls: {})",
                        states.join(", "),
                        list_or_none(&controls)
                    ),
                ));
            }
        }
        if rhs.len() != states.len() {
            return Err(Error::input(
                "model.rhs",
                format!(
                    "has {} expressions, expected {} (one per state: {})",
                    rhs.len(),
                    states.len(),
                    states.join(", ")
                ),
            ));
        }
        let m = controls.len();
        let lower = lower.unwrap_or_else(|| vec![-1.0; m]);
        let upper = upper.unwrap_or_else(|| vec![1.0; m]);
        if lower.len() != m {
            return Err(Error::input(
                "model.lower",
                format!(
                    "has {} entries, expected {m} (one per control)",
                    lower.len()
                ),
            ));
        }
        if upper.len() != m {
            return Err(Error::input(
                "model.upper",
                format!(
                    "has {} entries, expected {m} (one per control)",
                    upper.len()
                ),
            ));
        }
        crate::system::check_box(&lower, &upper, m).map_err(|e| match e {
            Error::Input { field, message } => {
                Error::input(field.replace("control.", "model."), message)
            }
            e => e,
        })?;
        let names = Names {
            states: states.clone(),
            controls: controls.clone(),
            params: params.into_iter().collect(),
        };
        let tape = compile(&rhs, &names, "model.rhs")?;
        let affine = tape.is_control_affine();
        let q = |n: &String| Quantity::new(n.clone(), units.get(n).cloned().unwrap_or_default());
        Ok(ExprModel {
            states: states.iter().map(q).collect(),
            controls: controls.iter().map(q).collect(),
            rhs_src: rhs,
            tape,
            lower,
            upper,
            affine,
        })
    }

    /// The compiled tape.
    pub fn tape(&self) -> &Tape {
        &self.tape
    }
}

impl System for ExprModel {
    fn name(&self) -> String {
        "expr".into()
    }
    fn states(&self) -> Vec<Quantity> {
        self.states.clone()
    }
    fn controls(&self) -> Vec<Quantity> {
        self.controls.clone()
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (self.lower.clone(), self.upper.clone())
    }
    #[inline]
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
        self.tape.eval(x, u, t, dx);
        Ok(())
    }
    /// Detected statically from the tape (see the module doc).
    fn is_control_affine(&self) -> bool {
        self.affine
    }
    /// min and max choose by the midpoint (`re()`); everything else encloses.
    fn interval_exact(&self) -> bool {
        !self
            .tape
            .ops()
            .iter()
            .any(|op| matches!(op, Op::Min(..) | Op::Max(..)))
    }
    fn n_states(&self) -> usize {
        self.states.len()
    }
    fn n_controls(&self) -> usize {
        self.controls.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Names {
        Names {
            states: vec!["x".into(), "v".into()],
            controls: vec!["u".into()],
            params: vec![("k".into(), 2.0)],
        }
    }

    fn ev(src: &str, x: &[f64], u: &[f64], t: f64) -> f64 {
        let tape = compile(&[src.to_string()], &names(), "e").unwrap();
        let mut o = [0.0];
        tape.eval(x, u, t, &mut o);
        o[0]
    }

    /// The AVX2 build of the tape (where the processor has it) gives the portable build's
    /// numbers to the bit, in f64 and in the sensitivities' lane duals.
    #[test]
    fn avx2_tape_is_the_portable_tape() {
        use crate::system::lanes::{Lanes, Tangent};
        let src = ["v * cos(x) - k * x^3 / (1 + exp(-u)) + sqrt(abs(v) + t)".to_string()];
        let tape = compile(&src, &names(), "e").unwrap();
        let mut rng = crate::optimize::SplitMix(3);
        let mut draw = || 4.0 * rng.next_f64() - 2.0;
        for _ in 0..40 {
            let (x, u, t) = ([draw(), draw()], [draw()], draw().abs());
            let (mut a, mut b) = ([0.0], [0.0]);
            tape.eval(&x, &u, t, &mut a);
            tape.eval_portable(&x, &u, t, &mut b);
            assert_eq!(a[0].to_bits(), b[0].to_bits());
            let dual = |v: f64, l: usize| {
                let mut eps = Tangent([0.0; 9]);
                eps.0[l] = 1.0;
                Lanes::new(v, eps)
            };
            let (xd, ud) = ([dual(x[0], 0), dual(x[1], 1)], [dual(u[0], 2)]);
            let zero = Lanes::<f64, 9>::from_re(0.0);
            let (mut a, mut b) = ([zero], [zero]);
            tape.eval(&xd, &ud, t, &mut a);
            tape.eval_portable(&xd, &ud, t, &mut b);
            assert_eq!(format!("{:?}", a[0]), format!("{:?}", b[0]));
        }
    }

    #[test]
    fn precedence_and_assoc() {
        assert_eq!(ev("1 + 2 * 3", &[0.0, 0.0], &[0.0], 0.0), 7.0);
        assert_eq!(ev("2^3^2", &[0.0, 0.0], &[0.0], 0.0), 512.0);
        assert_eq!(ev("-2^2", &[0.0, 0.0], &[0.0], 0.0), -4.0);
        assert_eq!(ev("2^-1", &[0.0, 0.0], &[0.0], 0.0), 0.5);
        assert_eq!(ev("8 / 4 / 2", &[0.0, 0.0], &[0.0], 0.0), 1.0);
        assert_eq!(ev("10 - 4 - 3", &[0.0, 0.0], &[0.0], 0.0), 3.0);
        assert_eq!(ev("k*x + v*t - u", &[3.0, 2.0], &[1.0], 5.0), 15.0);
        assert_eq!(ev("max(x, v) + min(x, v)", &[3.0, 2.0], &[1.0], 0.0), 5.0);
        assert!(
            (ev(
                "sqrt(abs(-x))*exp(0)*cos(0) + tanh(0) + log(1) + sin(0) + tan(0)",
                &[4.0, 0.0],
                &[0.0],
                0.0
            ) - 2.0)
                .abs()
                < 1e-15
        );
        assert!((ev("x^0.5 + x^v", &[4.0, 2.0], &[0.0], 0.0) - 18.0).abs() < 1e-12);
        assert_eq!(ev("1.5e1 + .5", &[0.0, 0.0], &[0.0], 0.0), 15.5);
    }

    #[test]
    fn params_are_folded() {
        let tape = compile(&["2*k*k".to_string()], &names(), "e").unwrap();
        assert_eq!(*tape.ops().last().unwrap(), Op::Const(8.0));
    }

    #[test]
    fn constants_are_fused_and_dead_ops_dropped() {
        let tape = compile(
            &["k*x + 2 - 3/v".to_string(), "x".to_string()],
            &names(),
            "e",
        )
        .unwrap();
        // k*x -> MulC, + 2 -> AddC, 3/v -> RDivC, - -> Sub: no Const left.
        assert_eq!(tape.ops().len(), 4, "{:?}", tape.ops());
        assert!(tape.ops().iter().all(|o| !matches!(o, Op::Const(_))));
        let mut o = [0.0; 2];
        tape.eval(&[1.5, 2.0], &[0.0], 0.0, &mut o);
        assert_eq!(o, [2.0 * 1.5 + 2.0 - 1.5, 1.5]);
    }

    #[test]
    fn affinity() {
        let aff = |s: &str| {
            compile(&[s.to_string()], &names(), "e")
                .unwrap()
                .is_control_affine()
        };
        assert!(aff("u - 0.5*v*abs(v)"));
        assert!(aff("sin(x)*u + u/k"));
        assert!(!aff("u*u"));
        assert!(!aff("sin(u)"));
        assert!(!aff("x/u"));
        assert!(aff("u^1"));
    }

    #[test]
    fn errors_name_column() {
        let err = |s: &str| {
            compile(&["v".into(), s.to_string()], &names(), "model.rhs")
                .unwrap_err()
                .to_string()
        };
        let e = err("u - vv");
        assert!(
            e.contains("model.rhs[1]")
                && e.contains("column 5")
                && e.contains("unknown name 'vv'")
                && e.contains("states: x, v"),
            "{e}"
        );
        let e = err("(u - v");
        assert!(
            e.contains("column 7") && e.contains("unbalanced parenthesis"),
            "{e}"
        );
        let e = err("u - v)");
        assert!(e.contains("column 6") && e.contains("unbalanced"), "{e}");
        let e = err("u v");
        assert!(
            e.contains("trailing input") && e.contains("column 3"),
            "{e}"
        );
        let e = err("u +");
        assert!(
            e.contains("column 4") && e.contains("end of expression"),
            "{e}"
        );
        let e = err("max(u)");
        assert!(e.contains("takes 2 arguments"), "{e}");
        let e = err("foo(u)");
        assert!(e.contains("unknown function 'foo'"), "{e}");
        let e = err("");
        assert!(e.contains("empty"), "{e}");
        let e = err("u $ 2");
        assert!(
            e.contains("column 3") && e.contains("unexpected character"),
            "{e}"
        );
    }

    #[test]
    fn deep_nesting_is_an_error_not_a_crash() {
        let s = "(".repeat(5000) + "x" + &")".repeat(5000);
        assert!(compile(&[s], &names(), "e").is_err());
        let s = "-".repeat(5000) + "x";
        assert!(compile(&[s], &names(), "e").is_err());
    }
}
