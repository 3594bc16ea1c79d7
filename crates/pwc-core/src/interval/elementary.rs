//! The elementary functions on intervals, each an enclosure of the function's range over the
//! interval: libm results widened by [`LIBM_ULPS`], extrema included for the non-monotone ones.

use super::scalar::Interval;
use super::{down_n, up, up_n, LIBM_ULPS};
use std::f64::consts::PI;

#[allow(clippy::should_implement_trait)]
impl Interval {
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
