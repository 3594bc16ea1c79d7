//! [`Enclosure`]: the interval scalar with derivative lanes, its constructors, the chain rule and
//! the arithmetic and comparison traits the models' scalar needs (module doc of [`super`]).

use super::scalar::Interval;
use super::{down, undecided, up};
use num_dual::DualNum;
use num_traits::{FromPrimitive, Inv, Num, One, Signed, Zero};
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// An interval scalar with `N` derivative lanes: the value's enclosure and enclosures of its
/// partial derivatives with respect to N seeded inputs, over the box of the inputs. `Enclosure<0>`
/// is a plain interval scalar. Implements the models' `Scalar` trait.
///
/// With `S = 1` it also carries the derivative along one direction e of the inputs (`s`) and
/// the derivatives of that with respect to the N inputs (`ds`, the second derivatives
/// D^2 f [e, .]): what the second-order mean-value form of [`crate::aposteriori`] needs.
#[derive(Clone, Copy, Debug)]
pub struct Enclosure<const N: usize, const S: usize = 0> {
    pub v: Interval,
    pub d: [Interval; N],
    pub s: [Interval; S],
    pub ds: [[Interval; N]; S],
}

/// The second-order variant: N lanes and one direction.
pub type Enclosure2<const N: usize> = Enclosure<N, 1>;

impl<const N: usize, const S: usize> Enclosure<N, S> {
    /// A constant (all derivatives 0).
    pub fn constant(v: Interval) -> Self {
        Enclosure {
            v,
            d: [Interval::ZERO; N],
            s: [Interval::ZERO; S],
            ds: [[Interval::ZERO; N]; S],
        }
    }

    /// Input `k` of the seeded ones, ranging over `v` (derivative lane k = 1), with derivative
    /// `dir` along the direction (ignored for S = 0).
    pub fn variable(v: Interval, k: usize, dir: Interval) -> Self {
        let mut e = Self::constant(v);
        if k < N {
            e.d[k] = Interval::point(1.0);
        }
        for x in e.s.iter_mut() {
            *x = dir;
        }
        e
    }

    /// An input outside the seeded lanes with derivative `dir` along the direction.
    pub fn along(v: Interval, dir: Interval) -> Self {
        Self::variable(v, N, dir)
    }

    /// The chain rule: f(x) with f(v), f'(v) and f''(v) enclosed by `f0`, `f1`, `f2` (f2 is
    /// used only for S = 1).
    pub(super) fn chain(&self, f0: Interval, f1: Interval, f2: Interval) -> Self {
        let mut out = Self::constant(f0);
        for k in 0..N {
            out.d[k] = self.d[k].mul(f1);
        }
        for q in 0..S {
            out.s[q] = self.s[q].mul(f1);
            let f2s = f2.mul(self.s[q]);
            for k in 0..N {
                out.ds[q][k] = f2s.mul(self.d[k]).add(f1.mul(self.ds[q][k]));
            }
        }
        out
    }

    #[inline]
    fn lanewise(&self, o: &Self, v: Interval, op: impl Fn(Interval, Interval) -> Interval) -> Self {
        let mut out = Self::constant(v);
        for k in 0..N {
            out.d[k] = op(self.d[k], o.d[k]);
        }
        for q in 0..S {
            out.s[q] = op(self.s[q], o.s[q]);
            for k in 0..N {
                out.ds[q][k] = op(self.ds[q][k], o.ds[q][k]);
            }
        }
        out
    }

    fn add_e(&self, o: &Self) -> Self {
        self.lanewise(o, self.v.add(o.v), Interval::add)
    }

    fn sub_e(&self, o: &Self) -> Self {
        self.lanewise(o, self.v.sub(o.v), Interval::sub)
    }

    fn mul_e(&self, o: &Self) -> Self {
        let mut out = Self::constant(self.v.mul(o.v));
        for k in 0..N {
            out.d[k] = self.d[k].mul(o.v).add(self.v.mul(o.d[k]));
        }
        for q in 0..S {
            out.s[q] = self.s[q].mul(o.v).add(self.v.mul(o.s[q]));
            for k in 0..N {
                out.ds[q][k] = self.ds[q][k]
                    .mul(o.v)
                    .add(self.d[k].mul(o.s[q]))
                    .add(self.s[q].mul(o.d[k]))
                    .add(self.v.mul(o.ds[q][k]));
            }
        }
        out
    }

    fn div_e(&self, o: &Self) -> Self {
        if S > 0 {
            return self.mul_e(&o.recip());
        }
        // q = a / b, q' = (a' - q b') / b.
        let q = self.v.div(o.v);
        let mut out = Self::constant(q);
        for k in 0..N {
            out.d[k] = self.d[k].sub(q.mul(o.d[k])).div(o.v);
        }
        out
    }

    pub(super) fn entire() -> Self {
        Enclosure {
            v: Interval::ENTIRE,
            d: [Interval::ENTIRE; N],
            s: [Interval::ENTIRE; S],
            ds: [[Interval::ENTIRE; N]; S],
        }
    }

    fn decided_sign(&self) -> Option<std::cmp::Ordering> {
        use std::cmp::Ordering::*;
        if self.v.lo > 0.0 {
            Some(Greater)
        } else if self.v.hi < 0.0 {
            Some(Less)
        } else if self.v == Interval::ZERO {
            Some(Equal)
        } else {
            None
        }
    }
}

/// Piecewise models ([`crate::system::Ranged`]): the value's interval is the range; a piece
/// keeps the part of it inside the piece with the derivative enclosures unchanged (they hold
/// over the whole box, so over any part of it); two pieces join as the hull of the values and
/// of the first derivatives, the second derivatives (`ds`) unknown across the kink.
impl<const N: usize, const S: usize> crate::system::Ranged for Enclosure<N, S> {
    fn range(&self) -> (f64, f64) {
        (self.v.lo, self.v.hi)
    }
    fn restrict(mut self, lo: f64, hi: f64) -> Self {
        self.v = self.v.intersect(Interval::new(lo, hi));
        self
    }
    fn join(self, o: Self) -> Self {
        let mut out = self.lanewise(&o, self.v.hull(o.v), Interval::hull);
        for q in 0..S {
            out.ds[q] = [Interval::ENTIRE; N];
        }
        out
    }
}

impl<const N: usize, const S: usize> fmt::Display for Enclosure<N, S> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "[{}, {}]", self.v.lo, self.v.hi)
    }
}

impl<const N: usize, const S: usize> PartialEq for Enclosure<N, S> {
    fn eq(&self, o: &Self) -> bool {
        self.v == o.v
    }
}

impl<const N: usize, const S: usize> PartialEq<f64> for Enclosure<N, S> {
    fn eq(&self, o: &f64) -> bool {
        self.v == Interval::point(*o)
    }
}

fn compare(a: Interval, b: Interval) -> Option<std::cmp::Ordering> {
    use std::cmp::Ordering::*;
    if a.hi < b.lo {
        Some(Less)
    } else if a.lo > b.hi {
        Some(Greater)
    } else if a.lo == a.hi && a == b {
        Some(Equal)
    } else {
        undecided();
        a.mid().partial_cmp(&b.mid())
    }
}

impl<const N: usize, const S: usize> PartialOrd for Enclosure<N, S> {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        compare(self.v, o.v)
    }
}

impl<const N: usize, const S: usize> PartialOrd<f64> for Enclosure<N, S> {
    fn partial_cmp(&self, o: &f64) -> Option<std::cmp::Ordering> {
        compare(self.v, Interval::point(*o))
    }
}

impl<const N: usize, const S: usize> From<f64> for Enclosure<N, S> {
    fn from(x: f64) -> Self {
        Enclosure::constant(Interval::point(x))
    }
}

macro_rules! binary_ops {
    ($tr:ident, $f:ident, $atr:ident, $af:ident, $op:ident, $opf:ident) => {
        impl<const N: usize, const S: usize> $tr for Enclosure<N, S> {
            type Output = Self;
            fn $f(self, o: Self) -> Self {
                self.$op(&o)
            }
        }
        impl<const N: usize, const S: usize> $tr<&Enclosure<N, S>> for Enclosure<N, S> {
            type Output = Self;
            fn $f(self, o: &Self) -> Self {
                self.$op(o)
            }
        }
        impl<const N: usize, const S: usize> $tr<f64> for Enclosure<N, S> {
            type Output = Self;
            fn $f(self, o: f64) -> Self {
                self.$opf(o)
            }
        }
        impl<const N: usize, const S: usize> $atr for Enclosure<N, S> {
            fn $af(&mut self, o: Self) {
                *self = self.$op(&o);
            }
        }
        impl<const N: usize, const S: usize> $atr<f64> for Enclosure<N, S> {
            fn $af(&mut self, o: f64) {
                *self = self.$opf(o);
            }
        }
    };
}

binary_ops!(Add, add, AddAssign, add_assign, add_e, add_f);
binary_ops!(Sub, sub, SubAssign, sub_assign, sub_e, sub_f);
binary_ops!(Mul, mul, MulAssign, mul_assign, mul_e, mul_f);
binary_ops!(Div, div, DivAssign, div_assign, div_e, div_f);

// With a float operand only the value moves (+, -) or every lane is scaled by the same float
// (*, /): the same enclosures as with `Enclosure::from(c)`, without the products by its zero
// lanes (the models' constants are floats).
impl<const N: usize, const S: usize> Enclosure<N, S> {
    fn add_f(&self, c: f64) -> Self {
        Enclosure {
            v: self.v.add(Interval::point(c)),
            ..*self
        }
    }

    fn sub_f(&self, c: f64) -> Self {
        Enclosure {
            v: self.v.sub(Interval::point(c)),
            ..*self
        }
    }

    fn lanes_by(&self, f: impl Fn(Interval) -> Interval) -> Self {
        let mut out = Self::constant(f(self.v));
        for k in 0..N {
            out.d[k] = f(self.d[k]);
        }
        for q in 0..S {
            out.s[q] = f(self.s[q]);
            for k in 0..N {
                out.ds[q][k] = f(self.ds[q][k]);
            }
        }
        out
    }

    fn mul_f(&self, c: f64) -> Self {
        self.lanes_by(|x| x.scale(c))
    }

    fn div_f(&self, c: f64) -> Self {
        let c = Interval::point(c);
        self.lanes_by(|x| x.div(c))
    }

    fn rem_f(&self, c: f64) -> Self {
        self.rem_e(&Enclosure::from(c))
    }
}

impl<const N: usize, const S: usize> Enclosure<N, S> {
    /// Remainder: not used by any model; enclosed as the whole line (and flagged).
    fn rem_e(&self, _o: &Self) -> Self {
        undecided();
        Self::entire()
    }
}

binary_ops!(Rem, rem, RemAssign, rem_assign, rem_e, rem_f);

impl<const N: usize, const S: usize> Neg for Enclosure<N, S> {
    type Output = Self;
    fn neg(self) -> Self {
        let m1 = Interval::point(-1.0);
        self.chain(self.v.neg(), m1, Interval::ZERO)
    }
}

impl<const N: usize, const S: usize> Zero for Enclosure<N, S> {
    fn zero() -> Self {
        Enclosure::from(0.0)
    }
    fn is_zero(&self) -> bool {
        self.v == Interval::ZERO
    }
}

impl<const N: usize, const S: usize> One for Enclosure<N, S> {
    fn one() -> Self {
        Enclosure::from(1.0)
    }
}

impl<const N: usize, const S: usize> Num for Enclosure<N, S> {
    type FromStrRadixErr = std::num::ParseFloatError;
    fn from_str_radix(s: &str, _radix: u32) -> Result<Self, Self::FromStrRadixErr> {
        s.parse::<f64>().map(|x| {
            // The decimal string may not be a float: enclose it by its neighbours.
            Enclosure::constant(Interval::new(down(x), up(x)))
        })
    }
}

impl<const N: usize, const S: usize> Signed for Enclosure<N, S> {
    fn abs(&self) -> Self {
        match self.decided_sign() {
            Some(std::cmp::Ordering::Less) => -*self,
            _ if self.v.lo >= 0.0 => *self,
            // |x| over an interval holding 0: value [0, mag], slope in [-1, 1]; the slope
            // jumps, so no second derivative exists (S = 1 gets the whole line).
            _ => self.chain(self.v.abs(), Interval::new(-1.0, 1.0), Interval::ENTIRE),
        }
    }
    fn abs_sub(&self, o: &Self) -> Self {
        if *self > *o {
            *self - *o
        } else {
            Self::zero()
        }
    }
    fn signum(&self) -> Self {
        match self.decided_sign() {
            Some(std::cmp::Ordering::Greater) => Self::one(),
            Some(std::cmp::Ordering::Less) => -Self::one(),
            Some(std::cmp::Ordering::Equal) => Self::zero(),
            None => {
                // A jump inside the box: no derivative enclosure exists.
                undecided();
                let mut e = Self::entire();
                e.v = Interval::new(-1.0, 1.0);
                e
            }
        }
    }
    fn is_positive(&self) -> bool {
        match self.decided_sign() {
            Some(o) => o == std::cmp::Ordering::Greater,
            None => {
                undecided();
                self.v.mid() > 0.0
            }
        }
    }
    fn is_negative(&self) -> bool {
        match self.decided_sign() {
            Some(o) => o == std::cmp::Ordering::Less,
            None => {
                undecided();
                self.v.mid() < 0.0
            }
        }
    }
}

impl<const N: usize, const S: usize> Inv for Enclosure<N, S> {
    type Output = Self;
    fn inv(self) -> Self {
        self.recip()
    }
}

impl<const N: usize, const S: usize> Sum for Enclosure<N, S> {
    fn sum<I: Iterator<Item = Self>>(iter: I) -> Self {
        iter.fold(Self::zero(), |a, b| a + b)
    }
}

impl<'a, const N: usize, const S: usize> Sum<&'a Enclosure<N, S>> for Enclosure<N, S> {
    fn sum<I: Iterator<Item = &'a Self>>(iter: I) -> Self {
        iter.fold(Self::zero(), |a, b| a + b)
    }
}

impl<const N: usize, const S: usize> Product for Enclosure<N, S> {
    fn product<I: Iterator<Item = Self>>(iter: I) -> Self {
        iter.fold(Self::one(), |a, b| a * b)
    }
}

impl<'a, const N: usize, const S: usize> Product<&'a Enclosure<N, S>> for Enclosure<N, S> {
    fn product<I: Iterator<Item = &'a Self>>(iter: I) -> Self {
        iter.fold(Self::one(), |a, b| a * b)
    }
}

impl<const N: usize, const S: usize> FromPrimitive for Enclosure<N, S> {
    fn from_i64(n: i64) -> Option<Self> {
        let x = n as f64;
        Some(if x as i64 == n && x.abs() < 9.0e15 {
            Enclosure::from(x)
        } else {
            Enclosure::constant(Interval::new(down(x), up(x)))
        })
    }
    fn from_u64(n: u64) -> Option<Self> {
        let x = n as f64;
        Some(if n < (1u64 << 53) {
            Enclosure::from(x)
        } else {
            Enclosure::constant(Interval::new(down(x), up(x)))
        })
    }
    fn from_f64(x: f64) -> Option<Self> {
        Some(Enclosure::from(x))
    }
}
