//! A forward-mode vector dual number with eight dense tangent lanes, [`Lanes8`]: what
//! [`super::jacobians`] and [`super::tangents`] evaluate models with (the Jacobians A = dF/dx and
//! B = dF/du of eq. 1 and the variational equations of [`crate::integrate`]).
//!
//! num-dual's own vector dual keeps its tangent as an `Option` of a matrix (absent for constants),
//! so every operation branches and copies through a call that the compiler does not inline; on
//! the ODIN right-hand side that cost ~15 times the f64 evaluation for 8 lanes. Here the tangent
//! is a plain `[T; 8]` (constants carry zeros), every operation is an inlined loop over the lanes
//! that the compiler vectorises, and num-dual's exported macros supply the `DualNum` interface
//! (the same chain rules as its own duals), so models need no change.

// The product and quotient rules use + and * inside Mul and Div: that is the arithmetic of duals.
#![allow(clippy::suspicious_arithmetic_impl)]

// The glob brings num-dual's macros, which name each other and these traits unqualified.
#[allow(unused_imports)]
use num_dual::*;
use num_traits::{FloatConst, FromPrimitive, Inv, Num, One, Signed, Zero};
use std::fmt;
use std::iter::{Product, Sum};
use std::ops::{
    Add, AddAssign, Div, DivAssign, Mul, MulAssign, Neg, Rem, RemAssign, Sub, SubAssign,
};

/// Number of tangent lanes of [`Lanes8`].
pub const LANES: usize = 8;

/// The tangent part of [`Lanes8`]: one derivative per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tangent<T>(pub [T; LANES]);

impl<T: DualNum> Tangent<T> {
    #[inline(always)]
    fn zip(&self, o: &Self, f: impl Fn(&T, &T) -> T) -> Self {
        Tangent(std::array::from_fn(|l| f(&self.0[l], &o.0[l])))
    }
    #[inline(always)]
    fn map(&self, f: impl Fn(&T) -> T) -> Self {
        Tangent(std::array::from_fn(|l| f(&self.0[l])))
    }
}

impl<T: DualNum> Add<&Tangent<T>> for Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn add(self, o: &Tangent<T>) -> Tangent<T> {
        self.zip(o, |a, b| a.clone() + b)
    }
}
impl<T: DualNum> Sub<&Tangent<T>> for Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn sub(self, o: &Tangent<T>) -> Tangent<T> {
        self.zip(o, |a, b| a.clone() - b)
    }
}
impl<T: DualNum> Add for Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn add(self, o: Tangent<T>) -> Tangent<T> {
        self + &o
    }
}
impl<T: DualNum> Sub for Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn sub(self, o: Tangent<T>) -> Tangent<T> {
        self - &o
    }
}
impl<T: DualNum> Neg for Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn neg(self) -> Tangent<T> {
        self.map(|a| -a.clone())
    }
}
impl<T: DualNum> Mul<T> for Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn mul(self, f: T) -> Tangent<T> {
        self.map(|a| a.clone() * &f)
    }
}
impl<T: DualNum> Mul<&T> for Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn mul(self, f: &T) -> Tangent<T> {
        self.map(|a| a.clone() * f)
    }
}
impl<T: DualNum> Mul<T> for &Tangent<T> {
    type Output = Tangent<T>;
    #[inline(always)]
    fn mul(self, f: T) -> Tangent<T> {
        self.map(|a| a.clone() * &f)
    }
}
impl<T: DualNum> AddAssign for Tangent<T> {
    #[inline(always)]
    fn add_assign(&mut self, o: Tangent<T>) {
        for l in 0..LANES {
            self.0[l] += o.0[l].clone();
        }
    }
}
impl<T: DualNum> SubAssign for Tangent<T> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Tangent<T>) {
        for l in 0..LANES {
            self.0[l] -= o.0[l].clone();
        }
    }
}
impl<T: DualNum> MulAssign<T> for Tangent<T> {
    #[inline(always)]
    fn mul_assign(&mut self, f: T) {
        for l in 0..LANES {
            self.0[l] *= f.clone();
        }
    }
}
impl<T: DualNum> DivAssign<T> for Tangent<T> {
    #[inline(always)]
    fn div_assign(&mut self, f: T) {
        for l in 0..LANES {
            self.0[l] /= f.clone();
        }
    }
}

/// A dual number with eight dense tangent lanes (see the module doc).
#[derive(Clone, Copy, Debug)]
pub struct Lanes8<T> {
    /// The value.
    pub re: T,
    /// The derivatives, one per lane.
    pub eps: Tangent<T>,
}

impl<T: DualNum> Lanes8<T> {
    /// A dual number from its value and derivatives.
    #[inline(always)]
    pub fn new(re: T, eps: Tangent<T>) -> Self {
        Lanes8 { re, eps }
    }

    /// A constant: zero derivatives.
    #[inline(always)]
    pub fn from_re(re: T) -> Self {
        Lanes8 {
            re,
            eps: Tangent(std::array::from_fn(|_| T::zero())),
        }
    }

    #[inline(always)]
    fn chain_rule(&self, f0: T, f1: T) -> Self {
        Lanes8::new(f0, self.eps.map(|a| a.clone() * &f1))
    }
}

impl<T: DualNum> Mul<&Lanes8<T>> for &Lanes8<T> {
    type Output = Lanes8<T>;
    #[inline(always)]
    fn mul(self, o: &Lanes8<T>) -> Lanes8<T> {
        let (a, b) = (&self.re, &o.re);
        Lanes8::new(
            a.clone() * b,
            self.eps
                .zip(&o.eps, |da, db| da.clone() * b + db.clone() * a),
        )
    }
}

impl<T: DualNum> Div<&Lanes8<T>> for &Lanes8<T> {
    type Output = Lanes8<T>;
    #[inline(always)]
    fn div(self, o: &Lanes8<T>) -> Lanes8<T> {
        // The same operations in the same order as num-dual's duals (identical rounding).
        let inv = o.re.recip();
        let (a, b) = (&self.re, &o.re);
        Lanes8::new(
            a.clone() * &inv,
            self.eps.zip(&o.eps, |da, db| {
                (da.clone() * b - db.clone() * a) * &inv * &inv
            }),
        )
    }
}

impl<T: DualNum> fmt::Display for Lanes8<T> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{} + {:?}ε", self.re, self.eps.0)
    }
}

impl_first_derivatives!(Lanes8, [eps]);
impl_dual!(Lanes8, [eps]);
