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
//!
//! One file per concept: [`scalar`] (the interval type and its arithmetic), [`elementary`] (the
//! elementary functions on intervals), [`enclosure`] (the interval scalar with derivative lanes
//! and its arithmetic traits), [`dual`] (its `DualNum` implementation: the chain rule for every
//! elementary function), [`matmul`] (interval times float matrices by float products, for large
//! dense models); here the rounding steps and the undecided-branch flag.

pub mod dual;
pub mod elementary;
pub mod enclosure;
pub mod matmul;
pub mod scalar;

pub use enclosure::{Enclosure, Enclosure2};
pub use scalar::Interval;

use std::cell::Cell;

/// Ulps by which the results of libm functions are widened on each side.
pub const LIBM_ULPS: usize = 2;

thread_local! {
    static UNDECIDED: Cell<bool> = const { Cell::new(false) };
}

pub(crate) fn undecided() {
    UNDECIDED.with(|c| c.set(true));
}

/// True if, since the last call on this thread, a branch or comparison on an interval was not
/// decided over the interval (the result of that evaluation is not an enclosure). Resets the flag.
pub fn take_undecided() -> bool {
    UNDECIDED.with(|c| c.replace(false))
}

#[inline]
pub(crate) fn down(x: f64) -> f64 {
    if x.is_nan() {
        f64::NEG_INFINITY
    } else {
        x.next_down()
    }
}

#[inline]
pub(crate) fn up(x: f64) -> f64 {
    if x.is_nan() {
        f64::INFINITY
    } else {
        x.next_up()
    }
}

#[inline]
pub(crate) fn down_n(mut x: f64, n: usize) -> f64 {
    for _ in 0..n {
        x = down(x);
    }
    x
}

#[inline]
pub(crate) fn up_n(mut x: f64, n: usize) -> f64 {
    for _ in 0..n {
        x = up(x);
    }
    x
}
