//! The tape builder: leaves are fixed slots, constant sub-expressions are folded and fused into
//! operations, identical operations are shared, unused ones dropped ([`Builder::finish`]).

use super::tape::{Op, Tape};

/// Builds a tape: leaves are fixed slots, constants are folded and fused into operations,
/// identical operations are shared (through a hash map of the operations already built, so
/// parsing stays linear in the length of the expressions), and unused operations are dropped at
/// the end.
pub(super) struct Builder {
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
    /// An empty builder for expressions over `n_states` states and `n_controls` controls.
    pub(super) fn new(n_states: usize, n_controls: usize) -> Builder {
        Builder {
            ops: vec![],
            index: Default::default(),
            n_states: n_states as u32,
            n_controls: n_controls as u32,
        }
    }
    fn base(&self) -> u32 {
        self.n_states + self.n_controls + 1
    }
    pub(super) fn state(&self, i: usize) -> u32 {
        i as u32
    }
    pub(super) fn control(&self, j: usize) -> u32 {
        self.n_states + j as u32
    }
    pub(super) fn time(&self) -> u32 {
        self.n_states + self.n_controls
    }
    /// The value of a slot holding a constant.
    pub(super) fn konst(&self, s: u32) -> Option<f64> {
        let base = self.base();
        if s < base {
            return None;
        }
        match self.ops[(s - base) as usize] {
            Op::Const(v) => Some(v),
            _ => None,
        }
    }

    pub(super) fn push(&mut self, op: Op) -> u32 {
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
    pub(super) fn finish(self, outputs: Vec<u32>) -> Tape {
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
