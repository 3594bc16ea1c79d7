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

use crate::error::{Error, Result};
use crate::system::{Quantity, Scalar, System};
use std::collections::BTreeMap;

/// One-argument functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Func {
    Sin,
    Cos,
    Tan,
    Exp,
    Log,
    Sqrt,
    Abs,
    Tanh,
}

impl Func {
    fn from_name(s: &str) -> Option<Func> {
        Some(match s {
            "sin" => Func::Sin,
            "cos" => Func::Cos,
            "tan" => Func::Tan,
            "exp" => Func::Exp,
            "log" | "ln" => Func::Log,
            "sqrt" => Func::Sqrt,
            "abs" => Func::Abs,
            "tanh" => Func::Tanh,
            _ => return None,
        })
    }
    #[inline(always)]
    fn apply<D: Scalar>(self, a: D) -> D {
        match self {
            Func::Sin => a.sin(),
            Func::Cos => a.cos(),
            Func::Tan => a.tan(),
            Func::Exp => a.exp(),
            Func::Log => a.ln(),
            Func::Sqrt => a.sqrt(),
            Func::Abs => a.abs(),
            Func::Tanh => a.tanh(),
        }
    }
}

const FUNCS1: &str = "sin, cos, tan, exp, log, sqrt, abs, tanh";

/// One operation of a tape. Operands are slot indices: slots `0..n` hold the states,
/// `n..n + m` the controls, `n + m` the time t, and operation k writes slot `n + m + 1 + k`.
/// Constant operands are fused into the operation (`AddC`, `MulC`, ...) where possible.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    Const(f64),
    Neg(u32),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
    /// a + c.
    AddC(u32, f64),
    /// a * c.
    MulC(u32, f64),
    /// a / c.
    DivC(u32, f64),
    /// c - a.
    RSubC(f64, u32),
    /// c / a.
    RDivC(f64, u32),
    /// Integer power with a constant exponent.
    Powi(u32, i32),
    /// Real power with a constant exponent.
    Powf(u32, f64),
    /// Power with a variable exponent.
    Pow(u32, u32),
    F1(Func, u32),
    Min(u32, u32),
    Max(u32, u32),
}

impl Op {
    fn operands(&self) -> (Option<u32>, Option<u32>) {
        match *self {
            Op::Const(_) => (None, None),
            Op::Neg(a)
            | Op::AddC(a, _)
            | Op::MulC(a, _)
            | Op::DivC(a, _)
            | Op::RSubC(_, a)
            | Op::RDivC(_, a)
            | Op::Powi(a, _)
            | Op::Powf(a, _)
            | Op::F1(_, a) => (Some(a), None),
            Op::Add(a, b)
            | Op::Sub(a, b)
            | Op::Mul(a, b)
            | Op::Div(a, b)
            | Op::Pow(a, b)
            | Op::Min(a, b)
            | Op::Max(a, b) => (Some(a), Some(b)),
        }
    }
    fn remap(self, f: impl Fn(u32) -> u32) -> Op {
        match self {
            Op::Const(c) => Op::Const(c),
            Op::Neg(a) => Op::Neg(f(a)),
            Op::Add(a, b) => Op::Add(f(a), f(b)),
            Op::Sub(a, b) => Op::Sub(f(a), f(b)),
            Op::Mul(a, b) => Op::Mul(f(a), f(b)),
            Op::Div(a, b) => Op::Div(f(a), f(b)),
            Op::AddC(a, c) => Op::AddC(f(a), c),
            Op::MulC(a, c) => Op::MulC(f(a), c),
            Op::DivC(a, c) => Op::DivC(f(a), c),
            Op::RSubC(c, a) => Op::RSubC(c, f(a)),
            Op::RDivC(c, a) => Op::RDivC(c, f(a)),
            Op::Powi(a, n) => Op::Powi(f(a), n),
            Op::Powf(a, p) => Op::Powf(f(a), p),
            Op::Pow(a, b) => Op::Pow(f(a), f(b)),
            Op::F1(g, a) => Op::F1(g, f(a)),
            Op::Min(a, b) => Op::Min(f(a), f(b)),
            Op::Max(a, b) => Op::Max(f(a), f(b)),
        }
    }
}

/// Several expressions compiled into one tape; `outputs[i]` is the slot of expression i.
#[derive(Debug, Clone, PartialEq)]
pub struct Tape {
    ops: Vec<Op>,
    outputs: Vec<u32>,
    n_states: usize,
    n_controls: usize,
}

impl Tape {
    /// Checks the invariants `eval` relies on (operands before their use, outputs in range).
    fn new(ops: Vec<Op>, outputs: Vec<u32>, n_states: usize, n_controls: usize) -> Tape {
        let base = (n_states + n_controls + 1) as u32;
        for (k, op) in ops.iter().enumerate() {
            let own = base + k as u32;
            let (a, b) = op.operands();
            assert!(
                a.is_none_or(|a| a < own) && b.is_none_or(|b| b < own),
                "invalid tape operation {k}: {op:?}"
            );
        }
        assert!(
            outputs.iter().all(|&o| o < base + ops.len() as u32),
            "invalid tape output"
        );
        Tape {
            ops,
            outputs,
            n_states,
            n_controls,
        }
    }

    /// The operations.
    pub fn ops(&self) -> &[Op] {
        &self.ops
    }

    /// Number of slots: states, controls, time and one per operation.
    pub fn n_slots(&self) -> usize {
        self.n_states + self.n_controls + 1 + self.ops.len()
    }

    /// Evaluates every output into `out` (length = number of outputs). The slots live on the
    /// stack for up to 64 slots (in a size class just above the need, so short tapes clear
    /// little memory), on the heap beyond.
    #[inline]
    pub fn eval<D: Scalar>(&self, x: &[D], u: &[D], t: f64, out: &mut [D]) {
        assert!(
            x.len() == self.n_states
                && u.len() == self.n_controls
                && out.len() == self.outputs.len(),
            "tape evaluated with the wrong number of states, controls or outputs"
        );
        let n = self.n_slots();
        if n <= 16 {
            let mut buf = [D::from(0.0); 16];
            self.eval_into(x, u, t, &mut buf, out);
        } else if n <= 64 {
            let mut buf = [D::from(0.0); 64];
            self.eval_into(x, u, t, &mut buf, out);
        } else {
            let mut buf = vec![D::from(0.0); n];
            self.eval_into(x, u, t, &mut buf, out);
        }
    }

    #[inline(always)]
    fn eval_into<D: Scalar>(&self, x: &[D], u: &[D], t: f64, s: &mut [D], out: &mut [D]) {
        let (nx, nu) = (self.n_states, self.n_controls);
        let base = nx + nu + 1;
        assert!(s.len() >= base + self.ops.len());
        s[..nx].copy_from_slice(x);
        s[nx..nx + nu].copy_from_slice(u);
        s[nx + nu] = D::from(t);
        // SAFETY: `Tape::new` checked that every operand slot is below the slot of the
        // operation reading it, hence below `base + ops.len() <= s.len()` (asserted above), and
        // that every output slot is below `base + ops.len()`.
        unsafe {
            for (k, op) in self.ops.iter().enumerate() {
                let g = |i: u32| *s.get_unchecked(i as usize);
                let v = match *op {
                    Op::Const(c) => D::from(c),
                    Op::Neg(a) => -g(a),
                    Op::Add(a, b) => g(a) + g(b),
                    Op::Sub(a, b) => g(a) - g(b),
                    Op::Mul(a, b) => g(a) * g(b),
                    Op::Div(a, b) => g(a) / g(b),
                    Op::AddC(a, c) => g(a) + c,
                    Op::MulC(a, c) => g(a) * c,
                    Op::DivC(a, c) => g(a) / c,
                    Op::RSubC(c, a) => -g(a) + c,
                    Op::RDivC(c, a) => g(a).recip() * c,
                    Op::Powi(a, n) => g(a).powi(n),
                    Op::Powf(a, p) => g(a).powf(p),
                    Op::Pow(a, b) => g(a).powd(g(b)),
                    Op::F1(f, a) => f.apply(g(a)),
                    Op::Min(a, b) => {
                        let (va, vb) = (g(a), g(b));
                        if vb.re() < va.re() {
                            vb
                        } else {
                            va
                        }
                    }
                    Op::Max(a, b) => {
                        let (va, vb) = (g(a), g(b));
                        if vb.re() > va.re() {
                            vb
                        } else {
                            va
                        }
                    }
                };
                *s.get_unchecked_mut(base + k) = v;
            }
            for (o, &slot) in out.iter_mut().zip(&self.outputs) {
                *o = *s.get_unchecked(slot as usize);
            }
        }
    }

    /// True if every output is at most affine in the controls (static, conservative).
    pub fn is_control_affine(&self) -> bool {
        let (nx, nu) = (self.n_states, self.n_controls);
        // Degree in the controls per slot: 0 = independent, 1 = affine, 2 = nonlinear.
        let mut deg: Vec<u8> = (0..nx + nu + 1)
            .map(|i| u8::from(i >= nx && i < nx + nu))
            .collect();
        let nonlin = |d: u8| if d == 0 { 0 } else { 2 };
        for op in &self.ops {
            let d = |i: u32| deg[i as usize];
            let v = match *op {
                Op::Const(_) => 0,
                Op::Neg(a) | Op::AddC(a, _) | Op::MulC(a, _) | Op::DivC(a, _) | Op::RSubC(_, a) => {
                    d(a)
                }
                Op::Add(a, b) | Op::Sub(a, b) => d(a).max(d(b)),
                Op::Mul(a, b) => (d(a) + d(b)).min(2),
                Op::Div(a, b) => {
                    if d(b) == 0 {
                        d(a)
                    } else {
                        2
                    }
                }
                Op::Powi(a, _) | Op::Powf(a, _) | Op::F1(_, a) | Op::RDivC(_, a) => nonlin(d(a)),
                Op::Pow(a, b) | Op::Min(a, b) | Op::Max(a, b) => nonlin(d(a).max(d(b))),
            };
            deg.push(v);
        }
        self.outputs.iter().all(|&o| deg[o as usize] <= 1)
    }
}

// ---------------------------------------------------------------------------------------------
// Parsing

/// The names an expression may use.
#[derive(Debug, Clone, Default)]
pub struct Names {
    pub states: Vec<String>,
    pub controls: Vec<String>,
    /// Parameters with their values (folded into constants).
    pub params: Vec<(String, f64)>,
}

impl Names {
    fn describe(&self) -> String {
        let p: Vec<&str> = self.params.iter().map(|(n, _)| n.as_str()).collect();
        format!(
            "states: {}; controls: {}; params: {}; time: t",
            list_or_none(&self.states),
            list_or_none(&self.controls),
            if p.is_empty() {
                "none".to_string()
            } else {
                p.join(", ")
            }
        )
    }
}

fn list_or_none(v: &[String]) -> String {
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Num(f64),
    Name(String),
    Op(char),
    LParen,
    RParen,
    Comma,
    End,
}

fn describe_tok(t: &Tok) -> String {
    match t {
        Tok::Num(v) => format!("number {v}"),
        Tok::Name(n) => format!("name '{n}'"),
        Tok::Op(c) => format!("'{c}'"),
        Tok::LParen => "'('".into(),
        Tok::RParen => "')'".into(),
        Tok::Comma => "','".into(),
        Tok::End => "end of expression".into(),
    }
}

/// A parse error: 1-based character column and message.
#[derive(Debug, Clone, PartialEq)]
pub struct ParseError {
    pub column: usize,
    pub message: String,
}

fn perr<T>(column: usize, message: impl Into<String>) -> std::result::Result<T, ParseError> {
    Err(ParseError {
        column,
        message: message.into(),
    })
}

/// Splits into (token, 1-based column).
fn lex(src: &str) -> std::result::Result<Vec<(Tok, usize)>, ParseError> {
    let chars: Vec<char> = src.chars().collect();
    let mut out = vec![];
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let col = i + 1;
        if c.is_whitespace() {
            i += 1;
        } else if c.is_ascii_digit()
            || (c == '.' && chars.get(i + 1).is_some_and(|d| d.is_ascii_digit()))
        {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    while j < chars.len() && chars[j].is_ascii_digit() {
                        j += 1;
                    }
                    i = j;
                }
            }
            let text: String = chars[start..i].iter().collect();
            match text.parse::<f64>() {
                Ok(v) => out.push((Tok::Num(v), col)),
                Err(_) => return perr(col, format!("'{text}' is not a number")),
            }
        } else if c.is_alphabetic() || c == '_' {
            let start = i;
            while i < chars.len() && (chars[i].is_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push((Tok::Name(chars[start..i].iter().collect()), col));
        } else {
            let tok = match c {
                '+' | '-' | '*' | '/' | '^' => Tok::Op(c),
                '(' => Tok::LParen,
                ')' => Tok::RParen,
                ',' => Tok::Comma,
                _ => return perr(col, format!("unexpected character '{c}' (expected a number, a name, an operator + - * / ^ or a parenthesis)")),
            };
            out.push((tok, col));
            i += 1;
        }
    }
    out.push((Tok::End, chars.len() + 1));
    Ok(out)
}

/// Builds a tape: leaves are fixed slots, constants are folded and fused into operations,
/// identical operations are shared (through a hash map of the operations already built, so
/// parsing stays linear in the length of the expressions), and unused operations are dropped at
/// the end.
struct Builder {
    ops: Vec<Op>,
    /// Slot of each operation built so far, keyed by [`OpKey`].
    index: std::collections::HashMap<OpKey, u32>,
    n_states: u32,
    n_controls: u32,
}

/// An operation as a hashable key: the discriminant, the operand slots and the constants' bits
/// (so two operations are shared exactly when they are bit-for-bit identical).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct OpKey(u8, u64, u64);

impl OpKey {
    fn of(op: &Op) -> OpKey {
        let b = |x: f64| x.to_bits();
        let s = |a: u32| u64::from(a);
        match *op {
            Op::Const(c) => OpKey(0, b(c), 0),
            Op::Neg(a) => OpKey(1, s(a), 0),
            Op::Add(a, c) => OpKey(2, s(a), s(c)),
            Op::Sub(a, c) => OpKey(3, s(a), s(c)),
            Op::Mul(a, c) => OpKey(4, s(a), s(c)),
            Op::Div(a, c) => OpKey(5, s(a), s(c)),
            Op::AddC(a, c) => OpKey(6, s(a), b(c)),
            Op::MulC(a, c) => OpKey(7, s(a), b(c)),
            Op::DivC(a, c) => OpKey(8, s(a), b(c)),
            Op::RSubC(c, a) => OpKey(9, s(a), b(c)),
            Op::RDivC(c, a) => OpKey(10, s(a), b(c)),
            Op::Powi(a, n) => OpKey(11, s(a), n as u64),
            Op::Powf(a, p) => OpKey(12, s(a), b(p)),
            Op::Pow(a, c) => OpKey(13, s(a), s(c)),
            Op::F1(f, a) => OpKey(14 + f as u8, s(a), 0),
            Op::Min(a, c) => OpKey(30, s(a), s(c)),
            Op::Max(a, c) => OpKey(31, s(a), s(c)),
        }
    }
}

impl Builder {
    fn base(&self) -> u32 {
        self.n_states + self.n_controls + 1
    }
    fn state(&self, i: usize) -> u32 {
        i as u32
    }
    fn control(&self, j: usize) -> u32 {
        self.n_states + j as u32
    }
    fn time(&self) -> u32 {
        self.n_states + self.n_controls
    }
    /// The value of a slot holding a constant.
    fn konst(&self, s: u32) -> Option<f64> {
        let base = self.base();
        if s < base {
            return None;
        }
        match self.ops[(s - base) as usize] {
            Op::Const(v) => Some(v),
            _ => None,
        }
    }

    fn push(&mut self, op: Op) -> u32 {
        let c = |s: u32| self.konst(s);
        let folded = match op {
            Op::Neg(a) => c(a).map(|v| -v),
            Op::Add(a, b) => c(a).zip(c(b)).map(|(x, y)| x + y),
            Op::Sub(a, b) => c(a).zip(c(b)).map(|(x, y)| x - y),
            Op::Mul(a, b) => c(a).zip(c(b)).map(|(x, y)| x * y),
            Op::Div(a, b) => c(a).zip(c(b)).map(|(x, y)| x / y),
            Op::Powi(a, n) => c(a).map(|x| x.powi(n)),
            Op::Powf(a, p) => c(a).map(|x| x.powf(p)),
            Op::Pow(a, b) => c(a).zip(c(b)).map(|(x, y)| x.powf(y)),
            Op::F1(f, a) => c(a).map(|x| f.apply(x)),
            Op::Min(a, b) => c(a).zip(c(b)).map(|(x, y)| x.min(y)),
            Op::Max(a, b) => c(a).zip(c(b)).map(|(x, y)| x.max(y)),
            _ => None,
        };
        let op = match folded {
            Some(v) => Op::Const(v),
            None => match op {
                Op::Add(a, b) if c(b).is_some() => Op::AddC(a, c(b).unwrap()),
                Op::Add(a, b) if c(a).is_some() => Op::AddC(b, c(a).unwrap()),
                Op::Sub(a, b) if c(b).is_some() => Op::AddC(a, -c(b).unwrap()),
                Op::Sub(a, b) if c(a).is_some() => Op::RSubC(c(a).unwrap(), b),
                Op::Mul(a, b) if c(b).is_some() => Op::MulC(a, c(b).unwrap()),
                Op::Mul(a, b) if c(a).is_some() => Op::MulC(b, c(a).unwrap()),
                Op::Div(a, b) if c(b).is_some() => Op::DivC(a, c(b).unwrap()),
                Op::Div(a, b) if c(a).is_some() => Op::RDivC(c(a).unwrap(), b),
                op => op,
            },
        };
        // x + 0 and x * 1 are x.
        #[allow(clippy::redundant_guards)] // float literals in patterns read worse
        match op {
            Op::AddC(a, z) if z == 0.0 => return a,
            Op::MulC(a, o) | Op::DivC(a, o) if o == 1.0 => return a,
            _ => {}
        }
        // Share identical operations.
        let slot = self.base() + self.ops.len() as u32;
        match self.index.entry(OpKey::of(&op)) {
            std::collections::hash_map::Entry::Occupied(e) => *e.get(),
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(slot);
                self.ops.push(op);
                slot
            }
        }
    }

    /// Drops the operations no output depends on (e.g. constants fused into others).
    fn finish(self, outputs: Vec<u32>) -> Tape {
        let base = self.base();
        let mut used = vec![false; self.ops.len()];
        let mut stack: Vec<u32> = outputs.clone();
        while let Some(s) = stack.pop() {
            if s >= base && !used[(s - base) as usize] {
                used[(s - base) as usize] = true;
                let (a, b) = self.ops[(s - base) as usize].operands();
                stack.extend(a.into_iter().chain(b));
            }
        }
        let mut new_index = vec![u32::MAX; self.ops.len()];
        let mut ops = Vec::with_capacity(self.ops.len());
        let map = |s: u32, new_index: &[u32]| {
            if s < base {
                s
            } else {
                base + new_index[(s - base) as usize]
            }
        };
        for (k, op) in self.ops.iter().enumerate() {
            if used[k] {
                new_index[k] = ops.len() as u32;
                ops.push(op.remap(|s| map(s, &new_index)));
            }
        }
        let outputs = outputs.iter().map(|&s| map(s, &new_index)).collect();
        Tape::new(
            ops,
            outputs,
            self.n_states as usize,
            self.n_controls as usize,
        )
    }
}

struct Parser<'a> {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    names: &'a Names,
    b: &'a mut Builder,
    depth: usize,
}

const MAX_DEPTH: usize = 200;

impl Parser<'_> {
    fn peek(&self) -> &Tok {
        &self.toks[self.pos].0
    }
    fn col(&self) -> usize {
        self.toks[self.pos].1
    }
    fn next(&mut self) -> (Tok, usize) {
        let t = self.toks[self.pos].clone();
        if self.pos + 1 < self.toks.len() {
            self.pos += 1;
        }
        t
    }

    fn enter(&mut self) -> std::result::Result<(), ParseError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return perr(
                self.col(),
                format!("expression nested deeper than {MAX_DEPTH} levels"),
            );
        }
        Ok(())
    }

    // expr := term (('+' | '-') term)*
    fn expr(&mut self) -> std::result::Result<u32, ParseError> {
        self.enter()?;
        let mut lhs = self.term()?;
        while let Tok::Op(c @ ('+' | '-')) = *self.peek() {
            self.next();
            let rhs = self.term()?;
            lhs = self.b.push(if c == '+' {
                Op::Add(lhs, rhs)
            } else {
                Op::Sub(lhs, rhs)
            });
        }
        self.depth -= 1;
        Ok(lhs)
    }

    // term := unary (('*' | '/') unary)*
    fn term(&mut self) -> std::result::Result<u32, ParseError> {
        let mut lhs = self.unary()?;
        while let Tok::Op(c @ ('*' | '/')) = *self.peek() {
            self.next();
            let rhs = self.unary()?;
            lhs = self.b.push(if c == '*' {
                Op::Mul(lhs, rhs)
            } else {
                Op::Div(lhs, rhs)
            });
        }
        Ok(lhs)
    }

    // unary := ('-' | '+') unary | power
    fn unary(&mut self) -> std::result::Result<u32, ParseError> {
        match *self.peek() {
            Tok::Op('-') => {
                self.next();
                self.enter()?;
                let a = self.unary()?;
                self.depth -= 1;
                Ok(self.b.push(Op::Neg(a)))
            }
            Tok::Op('+') => {
                self.next();
                self.enter()?;
                let a = self.unary()?;
                self.depth -= 1;
                Ok(a)
            }
            _ => self.power(),
        }
    }

    // power := atom ('^' unary)?     (right-associative; the exponent may carry a sign)
    fn power(&mut self) -> std::result::Result<u32, ParseError> {
        let base = self.atom()?;
        if let Tok::Op('^') = *self.peek() {
            self.next();
            self.enter()?;
            let e = self.unary()?;
            self.depth -= 1;
            let op = match self.b.konst(e) {
                Some(p) if p.fract() == 0.0 && p.abs() <= 64.0 => {
                    if p == 1.0 {
                        return Ok(base);
                    }
                    if p == 2.0 {
                        Op::Mul(base, base)
                    } else {
                        Op::Powi(base, p as i32)
                    }
                }
                Some(p) => Op::Powf(base, p),
                None => Op::Pow(base, e),
            };
            return Ok(self.b.push(op));
        }
        Ok(base)
    }

    fn atom(&mut self) -> std::result::Result<u32, ParseError> {
        let (tok, col) = self.next();
        match tok {
            Tok::Num(v) => Ok(self.b.push(Op::Const(v))),
            Tok::LParen => {
                let e = self.expr()?;
                match self.next() {
                    (Tok::RParen, _) => Ok(e),
                    (t, c) => perr(c, format!("unbalanced parenthesis: expected ')' to close the '(' at column {col}, found {}", describe_tok(&t))),
                }
            }
            Tok::Name(name) => {
                if *self.peek() == Tok::LParen {
                    return self.call(&name, col);
                }
                if let Some(i) = self.names.states.iter().position(|n| *n == name) {
                    return Ok(self.b.state(i));
                }
                if let Some(i) = self.names.controls.iter().position(|n| *n == name) {
                    return Ok(self.b.control(i));
                }
                if let Some((_, v)) = self.names.params.iter().find(|(n, _)| *n == name) {
                    return Ok(self.b.push(Op::Const(*v)));
                }
                match name.as_str() {
                    "t" => Ok(self.b.time()),
                    "pi" => Ok(self.b.push(Op::Const(std::f64::consts::PI))),
                    _ if Func::from_name(&name).is_some() || name == "min" || name == "max" => {
                        perr(
                            col,
                            format!(
                            "function '{name}' needs its argument in parentheses, e.g. {name}(x)"
                        ),
                        )
                    }
                    _ => perr(
                        col,
                        format!("unknown name '{name}' ({})", self.names.describe()),
                    ),
                }
            }
            Tok::RParen => perr(col, "unbalanced parenthesis: ')' without a matching '('"),
            t => perr(
                col,
                format!(
                    "expected a number, a name or '(', found {}",
                    describe_tok(&t)
                ),
            ),
        }
    }

    fn call(&mut self, name: &str, col: usize) -> std::result::Result<u32, ParseError> {
        let (_, open_col) = self.next(); // '('
        let mut args = vec![self.expr()?];
        while *self.peek() == Tok::Comma {
            self.next();
            args.push(self.expr()?);
        }
        match self.next() {
            (Tok::RParen, _) => {}
            (t, c) => {
                return perr(c, format!("unbalanced parenthesis: expected ',' or ')' to close the '(' of {name} at column {open_col}, found {}", describe_tok(&t)))
            }
        }
        let arity = |n: usize| -> std::result::Result<(), ParseError> {
            if args.len() != n {
                perr(
                    col,
                    format!(
                        "function '{name}' takes {n} argument{}, got {}",
                        if n == 1 { "" } else { "s" },
                        args.len()
                    ),
                )
            } else {
                Ok(())
            }
        };
        if let Some(f) = Func::from_name(name) {
            arity(1)?;
            return Ok(self.b.push(Op::F1(f, args[0])));
        }
        match name {
            "min" => {
                arity(2)?;
                Ok(self.b.push(Op::Min(args[0], args[1])))
            }
            "max" => {
                arity(2)?;
                Ok(self.b.push(Op::Max(args[0], args[1])))
            }
            _ => perr(
                col,
                format!("unknown function '{name}' (functions: {FUNCS1}, min, max)"),
            ),
        }
    }
}

/// Compiles expressions into one tape. Errors are `Error::Input` with field `{field}[i]`,
/// e.g. `"model.rhs[1]: column 7: unknown name 'vv' (states: x, v; ...)"`.
pub fn compile(exprs: &[String], names: &Names, field: &str) -> Result<Tape> {
    let mut b = Builder {
        ops: vec![],
        index: Default::default(),
        n_states: names.states.len() as u32,
        n_controls: names.controls.len() as u32,
    };
    let mut outputs = vec![];
    for (i, src) in exprs.iter().enumerate() {
        let r = parse_one(src, names, &mut b);
        match r {
            Ok(slot) => outputs.push(slot),
            Err(e) => {
                return Err(Error::input(
                    format!("{field}[{i}]"),
                    format!(
                        "column {}: {} in \"{}\"",
                        e.column,
                        e.message,
                        crate::error::excerpt_at(src, e.column)
                    ),
                ))
            }
        }
    }
    Ok(b.finish(outputs))
}

fn parse_one(src: &str, names: &Names, b: &mut Builder) -> std::result::Result<u32, ParseError> {
    let toks = lex(src)?;
    if toks.len() == 1 {
        return perr(1, "empty expression");
    }
    let mut p = Parser {
        toks,
        pos: 0,
        names,
        b,
        depth: 0,
    };
    let slot = p.expr()?;
    match p.peek().clone() {
        Tok::End => Ok(slot),
        Tok::RParen => perr(
            p.col(),
            "unbalanced parenthesis: ')' without a matching '('",
        ),
        t => perr(
            p.col(),
            format!(
                "trailing input: expected an operator or the end of the expression, found {}",
                describe_tok(&t)
            ),
        ),
    }
}

// ---------------------------------------------------------------------------------------------
// The model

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
