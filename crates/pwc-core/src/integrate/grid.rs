//! The fixed-step RK4 grid of [`super`]: steps on the global grid k * step_s, cut at every
//! control knot, so that the discrete map is continuous in the switching times (a step beside a
//! moving knot changes length continuously). One iterator for the general integrator and the
//! linear models' exact sensitivities ([`super::linear`]).

/// The RK4 steps (t0, t1) of one segment [a, b]: the global grid k * step_s cut at a and b,
/// a grid point within 1e-9 step_s after a skipped and one within that before b merged into b.
pub(crate) struct Rk4Grid {
    t: f64,
    b: f64,
    k: f64,
    step_s: f64,
}

impl Rk4Grid {
    pub(crate) fn new(a: f64, b: f64, step_s: f64) -> Self {
        Rk4Grid {
            t: a,
            b,
            k: (a / step_s).floor() + 1.0,
            step_s,
        }
    }
}

impl Iterator for Rk4Grid {
    type Item = (f64, f64);

    fn next(&mut self) -> Option<(f64, f64)> {
        let tol = 1e-9 * self.step_s;
        while self.t < self.b {
            let mut t1 = (self.k * self.step_s).min(self.b);
            self.k += 1.0;
            if t1 <= self.t + tol && t1 < self.b {
                continue;
            }
            if self.b - t1 <= tol {
                t1 = self.b;
            }
            let t0 = self.t;
            self.t = t1;
            return Some((t0, t1));
        }
        None
    }
}
