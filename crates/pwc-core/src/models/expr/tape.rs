//! The tape: a compiled list of operations ([`Op`]) over slots, its evaluation generic over the
//! scalar type (f64, dual numbers, intervals), and the static control-affinity check.

use crate::system::Scalar;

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
    pub(super) fn from_name(s: &str) -> Option<Func> {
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
    pub(super) fn apply<D: Scalar>(self, a: D) -> D {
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

pub(super) const FUNCS1: &str = "sin, cos, tan, exp, log, sqrt, abs, tanh";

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
    pub(super) fn operands(&self) -> (Option<u32>, Option<u32>) {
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
    pub(super) fn remap(self, f: impl Fn(u32) -> u32) -> Op {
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
    pub(super) fn new(ops: Vec<Op>, outputs: Vec<u32>, n_states: usize, n_controls: usize) -> Tape {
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
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (tested just above).
            return unsafe { self.eval_avx2(x, u, t, out) };
        }
        self.eval_portable(x, u, t, out)
    }

    /// [`Tape::eval_portable`] compiled for AVX2 (the lane duals' arithmetic 4 lanes to an
    /// instruction): the same numbers, as for ODIN's rhs (`models::odin`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn eval_avx2<D: Scalar>(&self, x: &[D], u: &[D], t: f64, out: &mut [D]) {
        self.eval_portable(x, u, t, out)
    }

    #[inline(always)]
    pub(super) fn eval_portable<D: Scalar>(&self, x: &[D], u: &[D], t: f64, out: &mut [D]) {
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
