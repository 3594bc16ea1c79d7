//! A forward-mode vector dual number with dense tangent lanes (eight by default, nine:
//! [`Lanes9`]), [`Lanes`]: what
//! [`super::jacobians`] and [`super::tangents`] evaluate models with (the Jacobians A = dF/dx and
//! B = dF/du of eq. 1 and the variational equations of [`crate::integrate`]).
//!
//! num-dual's own vector dual keeps its tangent as an `Option` of a matrix (absent for constants),
//! so every operation branches and copies through a call that the compiler does not inline; on
//! the ODIN right-hand side that cost ~15 times the f64 evaluation for 8 lanes. Here the tangent
//! is a plain `[T; 8]` (constants carry zeros), every operation is an inlined loop over the lanes
//! that the compiler vectorises, and num-dual's exported macros supply the `DualNum` interface
//! (the same chain rules as its own duals), so models need no change.
//!
//! [`Primal`] is the same type with no lanes: a model evaluated with it computes its values by
//! exactly the operations of the dual numbers (bit for bit their `re`), and nothing else: the
//! plain simulations of [`crate::integrate::final_state`], which must match the sensitivities'
//! states to the last bit.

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

/// Number of tangent lanes of [`Lanes`] by default.
pub const LANES: usize = 8;

/// Number of tangent lanes of [`Lanes9`], the widest chunk of [`crate::system::lane_chunks`].
pub const MAX_LANES: usize = 9;

/// The tangent part of [`Lanes`]: one derivative per lane (L lanes; [`Primal`]: none).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tangent<T, const L: usize = LANES>(pub [T; L]);

impl<T: DualNum, const L: usize> Tangent<T, L> {
    #[inline(always)]
    fn zip(&self, o: &Self, f: impl Fn(&T, &T) -> T) -> Self {
        Tangent(std::array::from_fn(|l| f(&self.0[l], &o.0[l])))
    }
    #[inline(always)]
    fn map(&self, f: impl Fn(&T) -> T) -> Self {
        Tangent(std::array::from_fn(|l| f(&self.0[l])))
    }
}

impl<T: DualNum, const L: usize> Add<&Tangent<T, L>> for Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn add(self, o: &Tangent<T, L>) -> Tangent<T, L> {
        self.zip(o, |a, b| a.clone() + b)
    }
}
impl<T: DualNum, const L: usize> Sub<&Tangent<T, L>> for Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn sub(self, o: &Tangent<T, L>) -> Tangent<T, L> {
        self.zip(o, |a, b| a.clone() - b)
    }
}
impl<T: DualNum, const L: usize> Add for Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn add(self, o: Tangent<T, L>) -> Tangent<T, L> {
        self + &o
    }
}
impl<T: DualNum, const L: usize> Sub for Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn sub(self, o: Tangent<T, L>) -> Tangent<T, L> {
        self - &o
    }
}
impl<T: DualNum, const L: usize> Neg for Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn neg(self) -> Tangent<T, L> {
        self.map(|a| -a.clone())
    }
}
impl<T: DualNum, const L: usize> Mul<T> for Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn mul(self, f: T) -> Tangent<T, L> {
        self.map(|a| a.clone() * &f)
    }
}
impl<T: DualNum, const L: usize> Mul<&T> for Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn mul(self, f: &T) -> Tangent<T, L> {
        self.map(|a| a.clone() * f)
    }
}
impl<T: DualNum, const L: usize> Mul<T> for &Tangent<T, L> {
    type Output = Tangent<T, L>;
    #[inline(always)]
    fn mul(self, f: T) -> Tangent<T, L> {
        self.map(|a| a.clone() * &f)
    }
}
impl<T: DualNum, const L: usize> AddAssign for Tangent<T, L> {
    #[inline(always)]
    fn add_assign(&mut self, o: Tangent<T, L>) {
        for l in 0..L {
            self.0[l] += o.0[l].clone();
        }
    }
}
impl<T: DualNum, const L: usize> SubAssign for Tangent<T, L> {
    #[inline(always)]
    fn sub_assign(&mut self, o: Tangent<T, L>) {
        for l in 0..L {
            self.0[l] -= o.0[l].clone();
        }
    }
}
impl<T: DualNum, const L: usize> MulAssign<T> for Tangent<T, L> {
    #[inline(always)]
    fn mul_assign(&mut self, f: T) {
        for l in 0..L {
            self.0[l] *= f.clone();
        }
    }
}
impl<T: DualNum, const L: usize> DivAssign<T> for Tangent<T, L> {
    #[inline(always)]
    fn div_assign(&mut self, f: T) {
        for l in 0..L {
            self.0[l] /= f.clone();
        }
    }
}

/// A dual number with L dense tangent lanes (see the module doc); with L = 0 lanes
/// ([`Primal`]) the value alone, computed by the same operations.
#[derive(Clone, Copy, Debug)]
pub struct Lanes<T, const L: usize = LANES> {
    /// The value.
    pub re: T,
    /// The derivatives, one per lane.
    pub eps: Tangent<T, L>,
}

/// [`Lanes`] without tangent lanes: the value of every operation exactly as a dual number
/// computes it (num-dual's rounding, e.g. a / b as a * (1 / b)), at the cost of the value alone.
pub type Primal<T> = Lanes<T, 0>;

/// [`Lanes`] with [`MAX_LANES`] lanes (num-dual's macros implement its traits for a type of the
/// one parameter T, hence one alias per lane count).
pub type Lanes9<T> = Lanes<T, MAX_LANES>;

impl<T: DualNum, const L: usize> Lanes<T, L> {
    /// A dual number from its value and derivatives.
    #[inline(always)]
    pub fn new(re: T, eps: Tangent<T, L>) -> Self {
        Lanes { re, eps }
    }

    /// A constant: zero derivatives.
    #[inline(always)]
    pub fn from_re(re: T) -> Self {
        Lanes {
            re,
            eps: Tangent(std::array::from_fn(|_| T::zero())),
        }
    }

    #[inline(always)]
    fn chain_rule(&self, f0: T, f1: T) -> Self {
        Lanes::new(f0, self.eps.map(|a| a.clone() * &f1))
    }
}

impl<T: DualNum, const L: usize> Mul<&Lanes<T, L>> for &Lanes<T, L> {
    type Output = Lanes<T, L>;
    #[inline(always)]
    fn mul(self, o: &Lanes<T, L>) -> Lanes<T, L> {
        let (a, b) = (&self.re, &o.re);
        Lanes::new(
            a.clone() * b,
            self.eps
                .zip(&o.eps, |da, db| da.clone() * b + db.clone() * a),
        )
    }
}

impl<T: DualNum, const L: usize> Div<&Lanes<T, L>> for &Lanes<T, L> {
    type Output = Lanes<T, L>;
    #[inline(always)]
    fn div(self, o: &Lanes<T, L>) -> Lanes<T, L> {
        // The same operations in the same order as num-dual's duals (identical rounding).
        let inv = o.re.recip();
        let (a, b) = (&self.re, &o.re);
        Lanes::new(
            a.clone() * &inv,
            self.eps.zip(&o.eps, |da, db| {
                (da.clone() * b - db.clone() * a) * &inv * &inv
            }),
        )
    }
}

impl<T: DualNum, const L: usize> fmt::Display for Lanes<T, L> {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "{} + {:?}ε", self.re, self.eps.0)
    }
}

impl_first_derivatives!(Lanes, [eps]);
impl_dual!(Lanes, [eps]);
impl_first_derivatives!(Lanes9, [eps]);
impl_dual!(Lanes9, [eps]);
impl_first_derivatives!(Primal, [eps]);
impl_dual!(Primal, [eps]);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::odin::Odin;
    use crate::system::System;
    use num_dual::Dual64;

    /// ODIN's F by [`Primal`], by [`Lanes`] with tangents in every lane and by num-dual's scalar
    /// dual: the same values to the last bit, at states across its range (rolls and pitches of
    /// up to ~80 deg, speeds of either sign) and controls across the box.
    #[test]
    fn primal_values_are_those_of_the_dual_numbers() {
        let odin = Odin::default();
        let tmax = odin.control_bounds().1[0];
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let x: Vec<f64> = (0..12)
                .map(|i| next() * if (3..6).contains(&i) { 1.4 } else { 3.0 })
                .collect();
            let u: Vec<f64> = (0..8).map(|_| next() * tmax).collect();
            let mut fp = vec![Primal::from_re(0.0); 12];
            let xp: Vec<Primal<f64>> = x.iter().map(|&v| Primal::from_re(v)).collect();
            let up: Vec<Primal<f64>> = u.iter().map(|&v| Primal::from_re(v)).collect();
            odin.rhs(&xp, &up, 0.0, &mut fp).unwrap();
            let mut fl = vec![Lanes::from_re(0.0); 12];
            let xl: Vec<Lanes<f64>> = x
                .iter()
                .map(|&v| Lanes::new(v, Tangent(std::array::from_fn(|_| next()))))
                .collect();
            let ul: Vec<Lanes<f64>> = u
                .iter()
                .map(|&v| Lanes::new(v, Tangent(std::array::from_fn(|_| next()))))
                .collect();
            odin.rhs(&xl, &ul, 0.0, &mut fl).unwrap();
            let mut fd = vec![Dual64::from(0.0); 12];
            let xd: Vec<Dual64> = x.iter().map(|&v| Dual64::new(v, next())).collect();
            let ud: Vec<Dual64> = u.iter().map(|&v| Dual64::from(v)).collect();
            odin.rhs(&xd, &ud, 0.0, &mut fd).unwrap();
            for i in 0..12 {
                assert_eq!(fp[i].re.to_bits(), fl[i].re.to_bits(), "F[{i}] at {x:?}");
                assert_eq!(fp[i].re.to_bits(), fd[i].re.to_bits(), "F[{i}] at {x:?}");
            }
        }
    }
}
