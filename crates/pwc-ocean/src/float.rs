//! The profiling float of the paper's Section IV.B (eqs. (21)-(22); spec `float.md`).
//!
//! The float drifts with the horizontal ocean current at its depth; its only control is the
//! depth b3 = u(t) (m, positive down, in [0, 2000] m by default), changed instantaneously;
//! vertical currents are ignored (h = 0 in eq. (21)). With the depth as the control, eq. (22):
//!
//!   b1' = f(b1, b2, u, t),   b2' = g(b1, b2, u, t),
//!
//! where (f, g) is the current of a [`CurrentField`] linearly interpolated in time, depth and both
//! horizontal coordinates. The state is the horizontal position:
//! - on a projected grid, (X, Y) in the grid's own metres, with the grid-relative velocities (m/s);
//! - on a regular lon/lat grid, (lon, lat) in degrees, with lon' = u / (R cos(lat)) and
//!   lat' = v / R (rad/s, then deg/s; R = 6371 km).
//!
//! Time t (s) counts from the problem's start time, `epoch_unix_s` (UTC s since 1970).
//! The system is not control-affine (the current is piecewise linear in depth).

use crate::currents::{CurrentField, GridKind, OceanModel, EARTH_RADIUS_M};
use pwc_core::error::{Error, Result};
use pwc_core::system::{Quantity, Scalar, System};

/// The float model x' = F(x, u, t) of eq. (22) over a current field `C`.
#[derive(Debug, Clone)]
pub struct Float<C: CurrentField = OceanModel> {
    /// The ocean currents.
    pub currents: C,
    /// UTC time of t = 0 (s since 1970-01-01 00:00:00).
    pub epoch_unix_s: f64,
    /// Depth box [lower, upper] (m).
    pub depth_min_m: f64,
    pub depth_max_m: f64,
}

impl<C: CurrentField> Float<C> {
    /// A float over `currents` with t = 0 at `epoch_unix_s` (UTC s since 1970) and depths in
    /// [0, 2000] m limited to the model's depth levels.
    pub fn new(currents: C, epoch_unix_s: f64) -> Result<Self> {
        let levels = currents.depth_levels();
        let (lo, hi) = (
            levels[0].max(0.0),
            levels.last().copied().unwrap_or(0.0).min(2000.0),
        );
        Self::with_depths(currents, epoch_unix_s, lo, hi)
    }

    /// As [`Float::new`] with an explicit depth box [depth_min_m, depth_max_m] (m).
    pub fn with_depths(
        currents: C,
        epoch_unix_s: f64,
        depth_min_m: f64,
        depth_max_m: f64,
    ) -> Result<Self> {
        if !epoch_unix_s.is_finite() {
            return Err(Error::input("problem.start_time", "must be a finite time"));
        }
        let levels = currents.depth_levels();
        let (zl, zh) = (levels[0], *levels.last().unwrap());
        if !(depth_min_m.is_finite() && depth_max_m.is_finite() && depth_min_m <= depth_max_m) {
            return Err(Error::input(
                "control.lower/upper",
                format!("depth box [{depth_min_m}, {depth_max_m}] m is not an interval"),
            ));
        }
        if depth_min_m < zl - 1e-9 || depth_max_m > zh + 1e-9 {
            return Err(Error::input(
                "control.lower/upper",
                format!("depth box [{depth_min_m}, {depth_max_m}] m is outside the model's depths [{zl}, {zh}] m"),
            ));
        }
        let (t0, t1) = currents.time_span();
        if epoch_unix_s < t0 || epoch_unix_s > t1 {
            return Err(Error::input(
                "problem.start_time",
                format!(
                    "{} is outside the currents' time span {} .. {}",
                    crate::currents::format_utc(epoch_unix_s),
                    crate::currents::format_utc(t0),
                    crate::currents::format_utc(t1)
                ),
            ));
        }
        Ok(Float {
            currents,
            epoch_unix_s,
            depth_min_m,
            depth_max_m,
        })
    }

    /// The state (grid X/Y in m, or lon/lat in deg) of a (lon, lat) position (deg).
    pub fn state_of_lonlat(&self, lonlat: [f64; 2]) -> Result<Vec<f64>> {
        Ok(self.currents.lonlat_to_grid(lonlat)?.to_vec())
    }

    /// (lon, lat) in degrees of a state.
    pub fn lonlat_of_state(&self, x: &[f64]) -> Result<[f64; 2]> {
        self.currents.grid_to_lonlat([x[0], x[1]])
    }

    /// Distance (m) from the state `x` to the goal (lon, lat in deg): grid metres on projected
    /// grids, haversine metres on lon/lat grids ([`CurrentField::distance_m`]).
    pub fn miss_m(&self, x: &[f64], goal_lonlat: [f64; 2]) -> Result<f64> {
        let g = self.currents.lonlat_to_grid(goal_lonlat)?;
        Ok(self.currents.distance_m([x[0], x[1]], g))
    }

    /// The velocity of the state (m/s, or deg/s on lon/lat grids) at depth `depth` (m), time t (s from the epoch).
    pub fn drift<D: Scalar>(&self, x: &[D], depth: D, t: f64) -> Result<[D; 2]> {
        let w = self
            .currents
            .velocity([x[0], x[1]], depth, self.epoch_unix_s + t)?;
        Ok(match self.currents.grid_kind() {
            GridKind::Projected => w,
            GridKind::LonLat => {
                let k = 180.0 / std::f64::consts::PI / EARTH_RADIUS_M;
                let coslat = (x[1] * (std::f64::consts::PI / 180.0)).cos();
                [w[0] * k / coslat, w[1] * k]
            }
        })
    }
}

impl<C: CurrentField> System for Float<C> {
    fn name(&self) -> String {
        "float".into()
    }
    fn states(&self) -> Vec<Quantity> {
        match self.currents.grid_kind() {
            GridKind::Projected => vec![Quantity::new("x", "m"), Quantity::new("y", "m")],
            GridKind::LonLat => vec![Quantity::new("lon", "deg"), Quantity::new("lat", "deg")],
        }
    }
    fn controls(&self) -> Vec<Quantity> {
        vec![Quantity::new("depth", "m")]
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![self.depth_min_m], vec![self.depth_max_m])
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
        let w = self.drift(x, u[0], t)?;
        dx[0] = w[0];
        dx[1] = w[1];
        Ok(())
    }
}
