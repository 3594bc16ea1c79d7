//! The `DualNum` implementation of [`Enclosure`]: every elementary function with the enclosures
//! of its first and second derivatives for the chain rule (module doc of [`super`]).

use super::enclosure::Enclosure;
use super::scalar::Interval;
use super::{down, undecided, up};
use num_dual::{DualNum, DualStruct, Mappable};
use num_traits::One;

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
