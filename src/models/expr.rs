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

/// One operation of a tape; operands are slot indices (each operation writes the slot of its own
/// index).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    Const(f64),
    State(u32),
    Control(u32),
    Time,
    Neg(u32),
    Add(u32, u32),
    Sub(u32, u32),
    Mul(u32, u32),
    Div(u32, u32),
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

/// Several expressions compiled into one tape; `outputs[i]` is the slot of expression i.
#[derive(Debug, Clone, PartialEq)]
pub struct Tape {
    pub ops: Vec<Op>,
    pub outputs: Vec<u32>,
}

/// Degree of a slot in the controls: 0 = independent, 1 = affine, 2 = nonlinear.
fn degree(ops: &[Op], deg: &[u8], op: &Op) -> u8 {
    let _ = ops;
    match *op {
        Op::Const(_) | Op::State(_) | Op::Time => 0,
        Op::Control(_) => 1,
        Op::Neg(a) => deg[a as usize],
        Op::Add(a, b) | Op::Sub(a, b) => deg[a as usize].max(deg[b as usize]),
        Op::Mul(a, b) => (deg[a as usize] + deg[b as usize]).min(2),
        Op::Div(a, b) => {
            if deg[b as usize] == 0 {
                deg[a as usize]
            } else {
                2
            }
        }
        Op::Powi(a, 1) => deg[a as usize],
        Op::Powi(a, 0) => {
            let _ = a;
            0
        }
        Op::Powi(a, _) | Op::Powf(a, _) | Op::F1(_, a) => {
            if deg[a as usize] == 0 {
                0
            } else {
                2
            }
        }
        Op::Pow(a, b) | Op::Min(a, b) | Op::Max(a, b) => {
            if deg[a as usize] == 0 && deg[b as usize] == 0 {
                0
            } else {
                2
            }
        }
    }
}

/// Slots evaluated on the stack up to this tape length (longer tapes use a heap buffer).
const STACK_SLOTS: usize = 64;

impl Tape {
    /// Evaluates every output into `out` (length = number of outputs).
    #[inline]
    pub fn eval<D: Scalar>(&self, x: &[D], u: &[D], t: f64, out: &mut [D]) {
        if self.ops.len() <= STACK_SLOTS {
            let mut buf = [D::from(0.0); STACK_SLOTS];
            self.eval_into(x, u, t, &mut buf[..self.ops.len()], out);
        } else {
            let mut buf = vec![D::from(0.0); self.ops.len()];
            self.eval_into(x, u, t, &mut buf, out);
        }
    }

    #[inline(always)]
    fn eval_into<D: Scalar>(&self, x: &[D], u: &[D], t: f64, s: &mut [D], out: &mut [D]) {
        for (k, op) in self.ops.iter().enumerate() {
            let v = match *op {
                Op::Const(c) => D::from(c),
                Op::State(i) => x[i as usize],
                Op::Control(i) => u[i as usize],
                Op::Time => D::from(t),
                Op::Neg(a) => -s[a as usize],
                Op::Add(a, b) => s[a as usize] + s[b as usize],
                Op::Sub(a, b) => s[a as usize] - s[b as usize],
                Op::Mul(a, b) => s[a as usize] * s[b as usize],
                Op::Div(a, b) => s[a as usize] / s[b as usize],
                Op::Powi(a, n) => s[a as usize].powi(n),
                Op::Powf(a, p) => s[a as usize].powf(p),
                Op::Pow(a, b) => s[a as usize].powd(s[b as usize]),
                Op::F1(f, a) => f.apply(s[a as usize]),
                Op::Min(a, b) => {
                    if s[b as usize].re() < s[a as usize].re() {
                        s[b as usize]
                    } else {
                        s[a as usize]
                    }
                }
                Op::Max(a, b) => {
                    if s[b as usize].re() > s[a as usize].re() {
                        s[b as usize]
                    } else {
                        s[a as usize]
                    }
                }
            };
            s[k] = v;
        }
        for (o, &slot) in out.iter_mut().zip(&self.outputs) {
            *o = s[slot as usize];
        }
    }

    /// True if every output is at most affine in the controls (static, conservative).
    pub fn is_control_affine(&self) -> bool {
        let mut deg = Vec::with_capacity(self.ops.len());
        for op in &self.ops {
            let d = degree(&self.ops, &deg, op);
            deg.push(d);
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

/// Builds a tape with constant folding and common-leaf reuse.
struct Builder {
    ops: Vec<Op>,
}

impl Builder {
    fn push(&mut self, op: Op) -> u32 {
        // Fold constants.
        let c = |s: u32| match self.ops[s as usize] {
            Op::Const(v) => Some(v),
            _ => None,
        };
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
            None => op,
        };
        // Reuse identical leaves and operations (cheap CSE; tapes are small).
        if let Some(k) = self.ops.iter().position(|o| same(o, &op)) {
            return k as u32;
        }
        self.ops.push(op);
        (self.ops.len() - 1) as u32
    }
}

fn same(a: &Op, b: &Op) -> bool {
    match (a, b) {
        (Op::Const(x), Op::Const(y)) => x.to_bits() == y.to_bits(),
        (Op::Powf(a, x), Op::Powf(b, y)) => a == b && x.to_bits() == y.to_bits(),
        _ => a == b,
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
            let op = match self.b.ops[e as usize] {
                Op::Const(p) if p.fract() == 0.0 && p.abs() <= 64.0 => {
                    if p == 1.0 {
                        return Ok(base);
                    }
                    if p == 2.0 {
                        Op::Mul(base, base)
                    } else {
                        Op::Powi(base, p as i32)
                    }
                }
                Op::Const(p) => Op::Powf(base, p),
                _ => Op::Pow(base, e),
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
                    return Ok(self.b.push(Op::State(i as u32)));
                }
                if let Some(i) = self.names.controls.iter().position(|n| *n == name) {
                    return Ok(self.b.push(Op::Control(i as u32)));
                }
                if let Some((_, v)) = self.names.params.iter().find(|(n, _)| *n == name) {
                    return Ok(self.b.push(Op::Const(*v)));
                }
                match name.as_str() {
                    "t" => Ok(self.b.push(Op::Time)),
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
/// e.g. "model.rhs[1]: column 7: unknown name 'vv' (states: x, v; ...)".
pub fn compile(exprs: &[String], names: &Names, field: &str) -> Result<Tape> {
    let mut b = Builder { ops: vec![] };
    let mut outputs = vec![];
    for (i, src) in exprs.iter().enumerate() {
        let r = parse_one(src, names, &mut b);
        match r {
            Ok(slot) => outputs.push(slot),
            Err(e) => {
                return Err(Error::input(
                    format!("{field}[{i}]"),
                    format!("column {}: {} in \"{src}\"", e.column, e.message),
                ))
            }
        }
    }
    Ok(Tape {
        ops: b.ops,
        outputs,
    })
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
        assert_eq!(*tape.ops.last().unwrap(), Op::Const(8.0));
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
