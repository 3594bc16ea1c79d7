//! The parser: tokens into tape operations by recursive descent (`expr`, `term`, `unary`,
//! `power`, `atom`, `call`), with the names an expression may use, and [`compile`].

use super::build::Builder;
use super::lex::{describe_tok, lex, perr, ParseError, Tok};
use super::tape::{Func, Op, Tape, FUNCS1};
use crate::error::{Error, Result};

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

pub(super) fn list_or_none(v: &[String]) -> String {
    if v.is_empty() {
        "none".into()
    } else {
        v.join(", ")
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
    let mut b = Builder::new(names.states.len(), names.controls.len());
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
