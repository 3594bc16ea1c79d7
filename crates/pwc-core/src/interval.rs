//! Interval arithmetic with outward rounding, and [`Enclosure`]: an interval scalar with `N`
//! interval derivative lanes that implements the models' [`crate::system::Scalar`] trait, so the
//! same generic model code that gives F in f64 and dF/dx by dual numbers also gives rigorous
//! enclosures of F and of dF/dx over a box of states (used by [`crate::aposteriori`] to enclose
//! the Jacobian of an integration step over the tube between two trajectories, in place of the
//! sampled logarithmic norms of Theorem 1, eq. 3).
//!
//! Written here rather than taken from a crate: `inari` is not among the crates that build here
//! (it also relies on x86 target features), no interval crate implements num-dual's `DualNum`
//! (the trait the models are generic over), and num-dual's own `Dual<T>` cannot carry intervals:
//! its `abs` returns `self` or `-self` by the sign of the real part, which is wrong for an
//! interval that contains 0 (ODIN's quadratic drag nu |nu| is such a case). One type with the
//! value and the derivative lanes together keeps the chain rule and the enclosures in one place.
//!
//! Rounding: every elementary operation (+, -, *, /, sqrt) is computed in round-to-nearest and the
//! result moved one ulp outwards (`f64::next_down` / `next_up`), which contains the exact result
//! (round-to-nearest errs by at most half an ulp). The transcendental functions (exp, ln, sin,
//! ...) come from the platform's libm, accurate to within one ulp; their results are moved
//! [`LIBM_ULPS`] ulps outwards. Non-monotone functions (sin, cos, powers, cosh) include their
//! extrema when the interval may contain a critical point. Where an enclosure cannot be formed
//! (a division by an interval containing 0, ln of a negative interval) the result is the whole
//! line, which makes every bound built on it infinite rather than wrong.
//!
//! What cannot be enclosed: a model that branches on a value (`is_positive`, a comparison) whose
//! sign or order is not decided over the box takes one branch only. Such calls set a per-thread
//! flag ([`take_undecided`]) so that the caller can refuse to call the result rigorous. A model
//! that reads `re()` (the midpoint) to look up data is not enclosed either: models say whether
//! their `rhs` is exact in interval arithmetic with `System::interval_exact`.

use num_dual::{DualNum, DualStruct, Mappable};
use num_traits::{FromPrimitive, Inv, Num, One, Signed, Zero};
use std::cell::Cell;
use std::f64::consts::PI;
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// Ulps by which the results of libm functions are widened on each side.
pub const LIBM_ULPS: usize = 2;

thread_local! {
    static UNDECIDED: Cell<bool> = const { Cell::new(false) };
}

fn undecided() {
    UNDECIDED.with(|c| c.set(true));
}

/// True if, since the last call on this thread, a branch or comparison on an interval was not
/// decided over the interval (the result of that evaluation is not an enclosure). Resets the flag.
pub fn take_undecided() -> bool {
    UNDECIDED.with(|c| c.replace(false))
}

fn down(x: f64) -> f64 {
    if x.is_nan() {
        f64::NEG_INFINITY
    } else {
        x.next_down()
    }
}

fn up(x: f64) -> f64 {
    if x.is_nan() {
        f64::INFINITY
    } else {
        x.next_up()
    }
}

fn down_n(mut x: f64, n: usize) -> f64 {
    for _ in 0..n {
        x = down(x);
    }
    x
}

fn up_n(mut x: f64, n: usize) -> f64 {
    for _ in 0..n {
        x = up(x);
    }
    x
}

/// A closed interval [lo, hi] of reals (lo <= hi; infinite ends allowed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

// By-value arithmetic named like the operator traits on purpose: the traits are implemented
// on the scalar `Enclosure`, these are its building blocks.
#[allow(clippy::should_implement_trait)]
impl Interval {
    /// The whole real line.
    pub const ENTIRE: Interval = Interval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };
    pub const ZERO: Interval = Interval { lo: 0.0, hi: 0.0 };

    /// [lo, hi]; the whole line if either end is NaN or lo > hi.
    pub fn new(lo: f64, hi: f64) -> Interval {
        if lo <= hi {
            Interval { lo, hi }
        } else {
            Interval::ENTIRE
        }
    }

    /// The point interval [x, x].
    pub fn point(x: f64) -> Interval {
        Interval::new(x, x)
    }

    /// The smallest interval holding both.
    pub fn hull(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    /// The midpoint (a float near it).
    pub fn mid(self) -> f64 {
        if self.lo.is_finite() && self.hi.is_finite() {
            0.5 * self.lo + 0.5 * self.hi
        } else if self.lo == self.hi {
            self.lo
        } else if self.lo.is_finite() {
            f64::INFINITY
        } else if self.hi.is_finite() {
            f64::NEG_INFINITY
        } else {
            0.0
        }
    }

    /// An upper bound on max |x| over the interval.
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// An upper bound on half the width.
    pub fn rad(self) -> f64 {
        up(0.5 * up(self.hi - self.lo))
    }

    /// Widened by one ulp on each side.
    pub fn widen(self) -> Interval {
        Interval::new(down(self.lo), up(self.hi))
    }

    /// The intersection (both must contain a common point; the whole line if they do not).
    pub fn intersect(self, o: Interval) -> Interval {
        Interval::new(self.lo.max(o.lo), self.hi.min(o.hi))
    }

    pub fn contains(self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    pub fn is_finite(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    fn from_rounded(lo: f64, hi: f64) -> Interval {
        Interval::new(down(lo), up(hi))
    }

    /// An increasing libm function applied to both ends, widened by [`LIBM_ULPS`].
    fn increasing(self, f: fn(f64) -> f64) -> Interval {
        Interval::new(down_n(f(self.lo), LIBM_ULPS), up_n(f(self.hi), LIBM_ULPS))
    }

    fn clamp_to(self, lo: f64, hi: f64) -> Interval {
        Interval::new(self.lo.max(lo), self.hi.min(hi))
    }

    // Adding an exact 0 is exact: derivative lanes that are 0 stay 0 (and cheap).
    pub fn add(self, o: Interval) -> Interval {
        if o == Interval::ZERO {
            return self;
        }
        if self == Interval::ZERO {
            return o;
        }
        Interval::from_rounded(self.lo + o.lo, self.hi + o.hi)
    }

    pub fn sub(self, o: Interval) -> Interval {
        if o == Interval::ZERO {
            return self;
        }
        if self == Interval::ZERO {
            return o.neg();
        }
        Interval::from_rounded(self.lo - o.hi, self.hi - o.lo)
    }

    pub fn neg(self) -> Interval {
        Interval::new(-self.hi, -self.lo)
    }

    pub fn mul(self, o: Interval) -> Interval {
        if self == Interval::ZERO || o == Interval::ZERO {
            return Interval::ZERO;
        }
        if self.lo == self.hi && self.lo == 1.0 {
            return o;
        }
        if o.lo == o.hi && o.lo == 1.0 {
            return self;
        }
        // Sign cases for the common non-negative operands, else the four products.
        if self.lo >= 0.0 && o.lo >= 0.0 && self.hi < f64::INFINITY && o.hi < f64::INFINITY {
            return Interval::from_rounded(self.lo * o.lo, self.hi * o.hi);
        }
        let p = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        if p[0].is_nan() || p[1].is_nan() || p[2].is_nan() || p[3].is_nan() {
            return Interval::ENTIRE;
        }
        let lo = p[0].min(p[1]).min(p[2].min(p[3]));
        let hi = p[0].max(p[1]).max(p[2].max(p[3]));
        Interval::from_rounded(lo, hi)
    }

    /// x * c for a float c.
    pub fn scale(self, c: f64) -> Interval {
        self.mul(Interval::point(c))
    }

    pub fn div(self, o: Interval) -> Interval {
        if o.contains(0.0) {
            return Interval::ENTIRE;
        }
        if self == Interval::ZERO {
            return Interval::ZERO;
        }
        let p = [
            self.lo / o.lo,
            self.lo / o.hi,
            self.hi / o.lo,
            self.hi / o.hi,
        ];
        if p.iter().any(|v| v.is_nan()) {
            return Interval::ENTIRE;
        }
        let lo = p.iter().cloned().fold(f64::INFINITY, f64::min);
        let hi = p.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        Interval::from_rounded(lo, hi)
    }

    pub fn recip(self) -> Interval {
        Interval::point(1.0).div(self)
    }

    /// x^2 (not x * x: the two factors are the same number).
    pub fn sqr(self) -> Interval {
        let (a, b) = (self.lo.abs(), self.hi.abs());
        let hi = up(a.max(b) * a.max(b));
        if self.contains(0.0) {
            Interval::new(0.0, hi)
        } else {
            Interval::new(down(a.min(b) * a.min(b)).max(0.0), hi)
        }
    }

    pub fn abs(self) -> Interval {
        if self.lo >= 0.0 {
            self
        } else if self.hi <= 0.0 {
            self.neg()
        } else {
            Interval::new(0.0, self.mag())
        }
    }

    pub fn powi(self, n: i32) -> Interval {
        if n == 0 {
            return Interval::point(1.0);
        }
        if n < 0 {
            return self.powi(-n).recip();
        }
        // Binary powering: squarings are exact in the dependency sense (sqr), the products of
        // partial powers over-estimate but enclose.
        let mut base = self;
        let mut acc: Option<Interval> = None;
        let mut k = n as u32;
        while k > 0 {
            if k & 1 == 1 {
                acc = Some(match acc {
                    None => base,
                    Some(a) => a.mul(base),
                });
            }
            k >>= 1;
            if k > 0 {
                base = base.sqr();
            }
        }
        let r = acc.unwrap();
        if n % 2 == 0 {
            r.clamp_to(0.0, f64::INFINITY)
        } else {
            r
        }
    }

    pub fn sqrt(self) -> Interval {
        if self.hi < 0.0 {
            return Interval::ENTIRE;
        }
        let lo = self.lo.max(0.0);
        Interval::new(down(lo.sqrt()).max(0.0), up(self.hi.sqrt()))
    }

    pub fn exp(self) -> Interval {
        self.increasing(f64::exp).clamp_to(0.0, f64::INFINITY)
    }

    pub fn exp_m1(self) -> Interval {
        self.increasing(f64::exp_m1).clamp_to(-1.0, f64::INFINITY)
    }

    pub fn ln(self) -> Interval {
        if self.hi < 0.0 {
            return Interval::ENTIRE;
        }
        let lo = if self.lo <= 0.0 {
            f64::NEG_INFINITY
        } else {
            down_n(self.lo.ln(), LIBM_ULPS)
        };
        Interval::new(lo, up_n(self.hi.ln(), LIBM_ULPS))
    }

    pub fn ln_1p(self) -> Interval {
        self.add(Interval::point(1.0)).ln()
    }

    /// True if some c + 2 k pi lies in the interval (or within a rounding margin of it).
    fn may_contain_periodic(self, c: f64) -> bool {
        let tol = 1e-9 * (1.0 + self.lo.abs().max(self.hi.abs()));
        let k = ((self.lo - tol - c) / (2.0 * PI)).ceil();
        c + 2.0 * PI * k <= self.hi + tol
    }

    pub fn sin(self) -> Interval {
        if !self.is_finite() || self.hi - self.lo >= 2.0 * PI || self.mag() > 1e8 {
            return Interval::new(-1.0, 1.0);
        }
        let (a, b) = (self.lo.sin(), self.hi.sin());
        let mut lo = down_n(a.min(b), LIBM_ULPS);
        let mut hi = up_n(a.max(b), LIBM_ULPS);
        if self.may_contain_periodic(0.5 * PI) {
            hi = 1.0;
        }
        if self.may_contain_periodic(-0.5 * PI) {
            lo = -1.0;
        }
        Interval::new(lo, hi).clamp_to(-1.0, 1.0)
    }

    pub fn cos(self) -> Interval {
        if !self.is_finite() || self.hi - self.lo >= 2.0 * PI || self.mag() > 1e8 {
            return Interval::new(-1.0, 1.0);
        }
        let (a, b) = (self.lo.cos(), self.hi.cos());
        let mut lo = down_n(a.min(b), LIBM_ULPS);
        let mut hi = up_n(a.max(b), LIBM_ULPS);
        if self.may_contain_periodic(0.0) {
            hi = 1.0;
        }
        if self.may_contain_periodic(PI) {
            lo = -1.0;
        }
        Interval::new(lo, hi).clamp_to(-1.0, 1.0)
    }

    pub fn tan(self) -> Interval {
        // Poles at pi/2 + k pi.
        if !self.is_finite()
            || self.hi - self.lo >= PI
            || self.may_contain_periodic(0.5 * PI)
            || self.may_contain_periodic(-0.5 * PI)
        {
            return Interval::ENTIRE;
        }
        self.increasing(f64::tan)
    }

    pub fn atan(self) -> Interval {
        self.increasing(f64::atan)
            .clamp_to(-0.5 * up(PI), 0.5 * up(PI))
    }

    pub fn tanh(self) -> Interval {
        self.increasing(f64::tanh).clamp_to(-1.0, 1.0)
    }

    pub fn sinh(self) -> Interval {
        self.increasing(f64::sinh)
    }

    pub fn cosh(self) -> Interval {
        let (a, b) = (self.lo.cosh(), self.hi.cosh());
        let hi = up_n(a.max(b), LIBM_ULPS);
        if self.contains(0.0) {
            Interval::new(1.0, hi)
        } else {
            Interval::new(down_n(a.min(b), LIBM_ULPS).max(1.0), hi)
        }
    }

    pub fn asinh(self) -> Interval {
        self.increasing(f64::asinh)
    }

    fn within(self, lo: f64, hi: f64) -> Option<Interval> {
        if self.lo < lo || self.hi > hi {
            None
        } else {
            Some(self)
        }
    }

    pub fn acosh(self) -> Interval {
        self.within(1.0, f64::INFINITY)
            .map_or(Interval::ENTIRE, |x| x.increasing(f64::acosh))
    }

    pub fn atanh(self) -> Interval {
        self.within(-1.0, 1.0)
            .map_or(Interval::ENTIRE, |x| x.increasing(f64::atanh))
    }

    pub fn asin(self) -> Interval {
        self.within(-1.0, 1.0)
            .map_or(Interval::ENTIRE, |x| x.increasing(f64::asin))
    }

    pub fn acos(self) -> Interval {
        self.within(-1.0, 1.0).map_or(Interval::ENTIRE, |x| {
            Interval::new(
                down_n(x.hi.acos(), LIBM_ULPS).max(0.0),
                up_n(x.lo.acos(), LIBM_ULPS),
            )
        })
    }

    pub fn cbrt(self) -> Interval {
        self.increasing(f64::cbrt)
    }

    /// x^p for a real exponent: powi for integers, else exp(p ln x) (x >= 0).
    pub fn powf(self, p: f64) -> Interval {
        if p.fract() == 0.0 && p.abs() < 1024.0 {
            return self.powi(p as i32);
        }
        if self.hi < 0.0 {
            return Interval::ENTIRE;
        }
        let x = self.clamp_to(0.0, f64::INFINITY);
        if x.lo == 0.0 {
            // 0^p = 0 for p > 0; the ln form would give exp(-inf) = 0 too.
            if p > 0.0 {
                let hi = x.ln().scale(p).exp().hi;
                return Interval::new(0.0, hi);
            }
            return Interval::ENTIRE;
        }
        x.ln().scale(p).exp()
    }

    /// atan2(self, x) = the angle of (x, self).
    pub fn atan2(self, x: Interval) -> Interval {
        if x.lo > 0.0 {
            self.div(x).atan()
        } else {
            Interval::new(-up(PI), up(PI))
        }
    }
}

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
    fn chain(&self, f0: Interval, f1: Interval, f2: Interval) -> Self {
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

    fn lanewise(&self, o: &Self, v: Interval, op: fn(Interval, Interval) -> Interval) -> Self {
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

    fn entire() -> Self {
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
    ($tr:ident, $f:ident, $atr:ident, $af:ident, $op:ident) => {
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
                self.$op(&Enclosure::from(o))
            }
        }
        impl<const N: usize, const S: usize> $atr for Enclosure<N, S> {
            fn $af(&mut self, o: Self) {
                *self = self.$op(&o);
            }
        }
        impl<const N: usize, const S: usize> $atr<f64> for Enclosure<N, S> {
            fn $af(&mut self, o: f64) {
                *self = self.$op(&Enclosure::from(o));
            }
        }
    };
}

binary_ops!(Add, add, AddAssign, add_assign, add_e);
binary_ops!(Sub, sub, SubAssign, sub_assign, sub_e);
binary_ops!(Mul, mul, MulAssign, mul_assign, mul_e);
binary_ops!(Div, div, DivAssign, div_assign, div_e);

impl<const N: usize, const S: usize> Enclosure<N, S> {
    /// Remainder: not used by any model; enclosed as the whole line (and flagged).
    fn rem_e(&self, _o: &Self) -> Self {
        undecided();
        Self::entire()
    }
}

binary_ops!(Rem, rem, RemAssign, rem_assign, rem_e);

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

impl<const N: usize, const S: usize> DualStruct for Enclosure<N, S> {
    type Real = f64;
    type Inner = Enclosure<N, S>;
    /// The midpoint of the value (models that read it are not enclosed, see the module doc).
    fn re(&self) -> f64 {
        self.v.mid()
    }
    fn from_inner(inner: &Self::Inner) -> Self {
        *inner
    }
}

impl<const N: usize, const S: usize> Mappable<Enclosure<N, S>> for Enclosure<N, S> {
    type Output<O> = O;
    fn map_dual<M: Fn(Enclosure<N, S>) -> O, O>(self, f: M) -> O {
        f(self)
    }
}

impl<const N: usize, const S: usize> DualNum for Enclosure<N, S> {
    type Primitive = f64;
    const NDERIV: usize = 1;
    type InnerDual = Enclosure<N, S>;

    fn from_re(re: Self) -> Self {
        re
    }
    fn scale(self, factor: &Self) -> Self {
        self * *factor
    }
    fn recip(&self) -> Self {
        let r = self.v.recip();
        let r2 = r.sqr();
        self.chain(r, r2.neg(), r2.mul(r).scale(2.0))
    }
    fn powi(&self, n: i32) -> Self {
        match n {
            0 => Self::one(),
            1 => *self,
            _ => {
                let f2 = if n == 2 {
                    Interval::point(2.0)
                } else {
                    self.v.powi(n - 2).scale(n as f64 * (n - 1) as f64)
                };
                self.chain(self.v.powi(n), self.v.powi(n - 1).scale(n as f64), f2)
            }
        }
    }
    fn powf(&self, n: f64) -> Self {
        if n == 0.0 {
            return Self::one();
        }
        if n == 1.0 {
            return *self;
        }
        if n.fract() == 0.0 && n.abs() < 1024.0 {
            return self.powi(n as i32);
        }
        let f2 = self.v.powf(n - 2.0).scale(n).scale(n - 1.0);
        self.chain(self.v.powf(n), self.v.powf(n - 1.0).scale(n), f2)
    }
    fn powd(&self, n: Self) -> Self {
        (self.ln() * n).exp()
    }
    fn sqrt(&self) -> Self {
        let r = self.v.sqrt();
        let f1 = Interval::point(0.5).div(r);
        self.chain(r, f1, f1.div(self.v).scale(-0.5))
    }
    fn cbrt(&self) -> Self {
        let c = self.v.cbrt();
        let third = Interval::new(down(1.0 / 3.0), up(1.0 / 3.0));
        let f1 = third.mul(c.sqr().recip());
        let f2 = f1.div(self.v).mul(third).scale(-2.0);
        self.chain(c, f1, f2)
    }
    fn exp(&self) -> Self {
        let e = self.v.exp();
        self.chain(e, e, e)
    }
    fn exp2(&self) -> Self {
        let ln2 = Interval::new(down(std::f64::consts::LN_2), up(std::f64::consts::LN_2));
        let e = self.v.mul(ln2).exp();
        self.chain(e, e.mul(ln2), e.mul(ln2.sqr()))
    }
    fn exp_m1(&self) -> Self {
        let e = self.v.exp();
        self.chain(self.v.exp_m1(), e, e)
    }
    fn ln(&self) -> Self {
        let r = self.v.recip();
        self.chain(self.v.ln(), r, r.sqr().neg())
    }
    fn log(&self, base: f64) -> Self {
        self.ln() / Enclosure::constant(Interval::point(base).ln())
    }
    fn log2(&self) -> Self {
        self.log(2.0)
    }
    fn log10(&self) -> Self {
        self.log(10.0)
    }
    fn ln_1p(&self) -> Self {
        let r = self.v.add(Interval::point(1.0)).recip();
        self.chain(self.v.ln_1p(), r, r.sqr().neg())
    }
    fn sin(&self) -> Self {
        let s = self.v.sin();
        self.chain(s, self.v.cos(), s.neg())
    }
    fn cos(&self) -> Self {
        let c = self.v.cos();
        self.chain(c, self.v.sin().neg(), c.neg())
    }
    fn tan(&self) -> Self {
        let t = self.v.tan();
        let f1 = t.sqr().add(Interval::point(1.0));
        self.chain(t, f1, f1.mul(t).scale(2.0))
    }
    fn sin_cos(&self) -> (Self, Self) {
        (self.sin(), self.cos())
    }
    fn asin(&self) -> Self {
        let w = Interval::point(1.0).sub(self.v.sqr());
        let f1 = w.sqrt().recip();
        self.chain(self.v.asin(), f1, self.v.mul(f1).div(w))
    }
    fn acos(&self) -> Self {
        let w = Interval::point(1.0).sub(self.v.sqr());
        let f1 = w.sqrt().recip();
        self.chain(self.v.acos(), f1.neg(), self.v.mul(f1).div(w).neg())
    }
    fn atan(&self) -> Self {
        let f1 = self.v.sqr().add(Interval::point(1.0)).recip();
        self.chain(self.v.atan(), f1, self.v.mul(f1.sqr()).scale(-2.0))
    }
    fn atan2(&self, x: Self) -> Self {
        if x.v.lo > 0.0 {
            (*self / x).atan()
        } else {
            // Only the value is enclosed; the angle's derivative is not bounded without x > 0.
            undecided();
            let mut e = Self::entire();
            e.v = self.v.atan2(x.v);
            e
        }
    }
    fn sinh(&self) -> Self {
        let s = self.v.sinh();
        self.chain(s, self.v.cosh(), s)
    }
    fn cosh(&self) -> Self {
        let c = self.v.cosh();
        self.chain(c, self.v.sinh(), c)
    }
    fn tanh(&self) -> Self {
        let t = self.v.tanh();
        let f1 = Interval::point(1.0).sub(t.sqr());
        self.chain(t, f1, f1.mul(t).scale(-2.0))
    }
    fn asinh(&self) -> Self {
        let w = self.v.sqr().add(Interval::point(1.0));
        let f1 = w.sqrt().recip();
        self.chain(self.v.asinh(), f1, self.v.mul(f1).div(w).neg())
    }
    fn acosh(&self) -> Self {
        let w = self.v.sqr().sub(Interval::point(1.0));
        let f1 = w.sqrt().recip();
        self.chain(self.v.acosh(), f1, self.v.mul(f1).div(w).neg())
    }
    fn atanh(&self) -> Self {
        let f1 = Interval::point(1.0).sub(self.v.sqr()).recip();
        self.chain(self.v.atanh(), f1, self.v.mul(f1.sqr()).scale(2.0))
    }
    // The spherical Bessel functions j0, j1, j2 and their derivatives lie in [-1, 1].
    fn sph_j0(&self) -> Self {
        let b = Interval::new(-1.0, 1.0);
        self.chain(b, b, b)
    }
    fn sph_j1(&self) -> Self {
        let b = Interval::new(-1.0, 1.0);
        self.chain(b, b, b)
    }
    fn sph_j2(&self) -> Self {
        let b = Interval::new(-1.0, 1.0);
        self.chain(b, b, b)
    }
    fn mul_add(&self, a: Self, b: Self) -> Self {
        *self * a + b
    }
}
