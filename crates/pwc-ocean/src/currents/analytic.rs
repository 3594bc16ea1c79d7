//! [`ShearedCurrent`]: an analytic depth-sheared current on a flat plane, for tests of the
//! float model (eqs. (21)-(22)) where every velocity is known in closed form.

use super::grid::wrap180;
use super::time::format_utc;
use super::{CurrentField, GridKind, EARTH_RADIUS_M};
use pwc_core::error::{Error, Result};
use pwc_core::system::Scalar;

/// An analytic depth-sheared current on a flat plane (grid metres), for tests:
/// speed(z) = `surface_speed` e^(-z / `decay_depth`) + `deep_speed` (m/s), direction (rad from the
/// x axis) phi(z, t) = `phi0` + pi z / `half_turn_depth` + `omega` (t - t0); so the velocity
/// rotates with depth (half a turn every `half_turn_depth` m) and, if `omega` != 0 (rad/s), in time.
/// Valid for depths in [0, `max_depth`] (m) and times in [t0, t1] (UTC s), everywhere in the plane;
/// lon/lat are an equirectangular tangent plane at (`origin_lon`, `origin_lat`) (deg).
/// With a [`Bank`] the sea floor rises from `max_depth` to the bank's top, and there is no
/// current below it.
#[derive(Debug, Clone, PartialEq)]
pub struct ShearedCurrent {
    pub surface_speed: f64,
    pub deep_speed: f64,
    pub decay_depth: f64,
    pub half_turn_depth: f64,
    pub phi0: f64,
    pub omega: f64,
    pub max_depth: f64,
    pub t0: f64,
    pub t1: f64,
    pub origin_lon: f64,
    pub origin_lat: f64,
    /// A shallow bank on the otherwise flat sea floor at `max_depth`.
    pub bank: Option<Bank>,
}

/// A Gaussian bank: the sea floor at grid position p is
/// h(p) = max_depth - (max_depth - `top_m`) exp(-|p - (`x_m`, `y_m`)|^2 / `radius_m`^2) (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bank {
    pub x_m: f64,
    pub y_m: f64,
    pub radius_m: f64,
    pub top_m: f64,
}

impl ShearedCurrent {
    /// The sea floor depth (m) at grid position `p` (m).
    fn floor_m(&self, p: [f64; 2]) -> f64 {
        match self.bank {
            None => self.max_depth,
            Some(b) => {
                let r2 = ((p[0] - b.x_m).powi(2) + (p[1] - b.y_m).powi(2)) / b.radius_m.powi(2);
                self.max_depth - (self.max_depth - b.top_m) * (-r2).exp()
            }
        }
    }
}

impl Default for ShearedCurrent {
    /// 0.25 m/s at the surface (0.2 m/s decaying over 500 m, plus 0.05 m/s), half a turn per 1000 m, steady,
    /// depths 0..2000 m, times 2016-02-01 12:00 UTC + 10 days, origin (10.637 E, 68.746 N).
    fn default() -> Self {
        let t0 = 1_454_328_000.0;
        ShearedCurrent {
            surface_speed: 0.2,
            deep_speed: 0.05,
            decay_depth: 500.0,
            half_turn_depth: 1000.0,
            phi0: 0.0,
            omega: 0.0,
            max_depth: 2000.0,
            t0,
            t1: t0 + 10.0 * 86_400.0,
            origin_lon: 10.637,
            origin_lat: 68.746,
            bank: None,
        }
    }
}

impl CurrentField for ShearedCurrent {
    fn grid_kind(&self) -> GridKind {
        GridKind::Projected
    }
    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t: f64) -> Result<[D; 2]> {
        let z = depth.re();
        let floor = self.floor_m([p[0].re(), p[1].re()]);
        if !(0.0..=floor).contains(&z)
            || !(self.t0..=self.t1).contains(&t)
            || !p[0].re().is_finite()
            || !p[1].re().is_finite()
        {
            return Err(Error::Model(format!(
                "no analytic current at X {:.1} m, Y {:.1} m, depth {z:.1} m, {} (depths 0..{floor:.1} m, times {} .. {})",
                p[0].re(),
                p[1].re(),
                format_utc(t),
                format_utc(self.t0),
                format_utc(self.t1)
            )));
        }
        let speed =
            (depth * (-1.0 / self.decay_depth)).exp() * self.surface_speed + self.deep_speed;
        let phi = depth * (std::f64::consts::PI / self.half_turn_depth)
            + self.phi0
            + self.omega * (t - self.t0);
        Ok([speed * phi.cos(), speed * phi.sin()])
    }
    fn deepest_valid_depth(&self, p: [f64; 2]) -> Result<f64> {
        Ok(self.floor_m(p))
    }
    fn depth_levels(&self) -> Vec<f64> {
        (0..=20).map(|k| self.max_depth * k as f64 / 20.0).collect()
    }
    fn time_span(&self) -> (f64, f64) {
        (self.t0, self.t1)
    }
    fn grid_to_lonlat(&self, p: [f64; 2]) -> Result<[f64; 2]> {
        let k = 180.0 / std::f64::consts::PI / EARTH_RADIUS_M;
        Ok([
            self.origin_lon + p[0] * k / self.origin_lat.to_radians().cos(),
            self.origin_lat + p[1] * k,
        ])
    }
    fn lonlat_to_grid(&self, ll: [f64; 2]) -> Result<[f64; 2]> {
        let k = std::f64::consts::PI / 180.0 * EARTH_RADIUS_M;
        Ok([
            wrap180(ll[0] - self.origin_lon) * k * self.origin_lat.to_radians().cos(),
            (ll[1] - self.origin_lat) * k,
        ])
    }
    fn distance_m(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }
    fn describe(&self) -> String {
        "analytic depth-sheared current".into()
    }
    /// The formula is arithmetic and elementary functions of the depth (the position enters
    /// only the check that the depth is above the sea floor).
    fn interval_exact(&self) -> bool {
        true
    }
}
