//! The closed interval [lo, hi] with outward-rounded arithmetic (module doc of [`super`]).

use super::{down, down_n, up, up_n, LIBM_ULPS};

/// min of two non-NaN floats (compiles to one instruction, unlike `f64::min`).
#[inline]
fn min(x: f64, y: f64) -> f64 {
    if x < y {
        x
    } else {
        y
    }
}

/// max of two non-NaN floats.
#[inline]
fn max(x: f64, y: f64) -> f64 {
    if x > y {
        x
    } else {
        y
    }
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
    #[inline]
    pub fn new(lo: f64, hi: f64) -> Interval {
        if lo <= hi {
            Interval { lo, hi }
        } else {
            Interval::ENTIRE
        }
    }

    /// The point interval [x, x].
    #[inline]
    pub fn point(x: f64) -> Interval {
        Interval::new(x, x)
    }

    /// The smallest interval holding both.
    #[inline]
    pub fn hull(self, o: Interval) -> Interval {
        Interval::new(self.lo.min(o.lo), self.hi.max(o.hi))
    }

    /// The midpoint (a float near it).
    #[inline]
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
    #[inline]
    pub fn mag(self) -> f64 {
        self.lo.abs().max(self.hi.abs())
    }

    /// An upper bound on half the width.
    #[inline]
    pub fn rad(self) -> f64 {
        up(0.5 * up(self.hi - self.lo))
    }

    /// Widened by one ulp on each side.
    #[inline]
    pub fn widen(self) -> Interval {
        Interval::new(down(self.lo), up(self.hi))
    }

    /// The intersection (both must contain a common point; the whole line if they do not).
    #[inline]
    pub fn intersect(self, o: Interval) -> Interval {
        Interval::new(self.lo.max(o.lo), self.hi.min(o.hi))
    }

    #[inline]
    pub fn contains(self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    #[inline]
    pub fn is_finite(self) -> bool {
        self.lo.is_finite() && self.hi.is_finite()
    }

    #[inline]
    pub(super) fn from_rounded(lo: f64, hi: f64) -> Interval {
        Interval::new(down(lo), up(hi))
    }

    /// An increasing libm function applied to both ends, widened by [`LIBM_ULPS`].
    #[inline]
    pub(super) fn increasing(self, f: fn(f64) -> f64) -> Interval {
        Interval::new(down_n(f(self.lo), LIBM_ULPS), up_n(f(self.hi), LIBM_ULPS))
    }

    #[inline]
    pub(super) fn clamp_to(self, lo: f64, hi: f64) -> Interval {
        Interval::new(self.lo.max(lo), self.hi.min(hi))
    }

    // Adding an exact 0 is exact: derivative lanes that are 0 stay 0 (and cheap).
    #[inline]
    pub fn add(self, o: Interval) -> Interval {
        if o == Interval::ZERO {
            return self;
        }
        if self == Interval::ZERO {
            return o;
        }
        Interval::from_rounded(self.lo + o.lo, self.hi + o.hi)
    }

    #[inline]
    pub fn sub(self, o: Interval) -> Interval {
        if o == Interval::ZERO {
            return self;
        }
        if self == Interval::ZERO {
            return o.neg();
        }
        Interval::from_rounded(self.lo - o.hi, self.hi - o.lo)
    }

    #[inline]
    pub fn neg(self) -> Interval {
        Interval::new(-self.hi, -self.lo)
    }

    #[inline]
    pub fn mul(self, o: Interval) -> Interval {
        let (a, b, c, d) = (self.lo, self.hi, o.lo, o.hi);
        if (a == 0.0 && b == 0.0) || (c == 0.0 && d == 0.0) {
            return Interval::ZERO;
        }
        if c == 1.0 && d == 1.0 {
            return self;
        }
        if a == 1.0 && b == 1.0 {
            return o;
        }
        // The four end products, branch-free (the signs of the operands vary from lane to
        // lane, which a sign-case split mispredicts); min and max of them are the product's ends.
        let (p, q, r, s) = (a * c, a * d, b * c, b * d);
        // 0 * inf (an unbounded operand with a zero end): the sign cases give the tight result.
        if p.is_nan() || q.is_nan() || r.is_nan() || s.is_nan() {
            return self.mul_by_signs(o);
        }
        let lo = min(min(p, q), min(r, s));
        let hi = max(max(p, q), max(r, s));
        Interval::from_rounded(lo, hi)
    }

    /// The product by the signs of the operands (one case needs all four end products): exact
    /// where an operand is unbounded with a zero end, where the four products meet 0 * inf.
    fn mul_by_signs(self, o: Interval) -> Interval {
        let (a, b, c, d) = (self.lo, self.hi, o.lo, o.hi);
        let (lo, hi) = if a >= 0.0 {
            if c >= 0.0 {
                (a * c, b * d)
            } else if d <= 0.0 {
                (b * c, a * d)
            } else {
                (b * c, b * d)
            }
        } else if b <= 0.0 {
            if c >= 0.0 {
                (a * d, b * c)
            } else if d <= 0.0 {
                (b * d, a * c)
            } else {
                (a * d, a * c)
            }
        } else if c >= 0.0 {
            (a * d, b * d)
        } else if d <= 0.0 {
            (b * c, a * c)
        } else {
            ((a * d).min(b * c), (a * c).max(b * d))
        };
        if lo.is_nan() || hi.is_nan() {
            return Interval::ENTIRE;
        }
        Interval::from_rounded(lo, hi)
    }

    /// x * c for a float c (one sign case: the same ends as [`Interval::mul`] by [c, c]).
    #[inline]
    pub fn scale(self, c: f64) -> Interval {
        if c == 0.0 || self == Interval::ZERO {
            return Interval::ZERO;
        }
        if c == 1.0 {
            return self;
        }
        let (lo, hi) = if c > 0.0 {
            (self.lo * c, self.hi * c)
        } else {
            (self.hi * c, self.lo * c)
        };
        if lo.is_nan() || hi.is_nan() {
            return self.mul_by_signs(Interval::point(c));
        }
        Interval::from_rounded(lo, hi)
    }

    #[inline]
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

    #[inline]
    pub fn recip(self) -> Interval {
        Interval::point(1.0).div(self)
    }

    /// x^2 (not x * x: the two factors are the same number).
    #[inline]
    pub fn sqr(self) -> Interval {
        let (a, b) = (self.lo.abs(), self.hi.abs());
        let hi = up(a.max(b) * a.max(b));
        if self.contains(0.0) {
            Interval::new(0.0, hi)
        } else {
            Interval::new(down(a.min(b) * a.min(b)).max(0.0), hi)
        }
    }

    #[inline]
    pub fn abs(self) -> Interval {
        if self.lo >= 0.0 {
            self
        } else if self.hi <= 0.0 {
            self.neg()
        } else {
            Interval::new(0.0, self.mag())
        }
    }

    #[inline]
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

    #[inline]
    pub fn sqrt(self) -> Interval {
        if self.hi < 0.0 {
            return Interval::ENTIRE;
        }
        let lo = self.lo.max(0.0);
        Interval::new(down(lo.sqrt()).max(0.0), up(self.hi.sqrt()))
    }
}
