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
//!
//! Vertical transit (`model.w_max`, m/s): with a finite vertical speed the depth follows the
//! commanded depth at w_max, the float drifting with the currents of the depths it passes
//! ([`System::rate_limits`]; the ramps, their knots and the exact sensitivities are
//! [`pwc_core::integrate::rate_limited`]); it starts at `start_depth_m` (default: the first
//! commanded depth). Infinite w_max (the default) is the paper's instantaneous model.
//!
//! Sea floor and land (`model.floor_clearance_m`, m): the depth may never exceed the local sea
//! floor minus the clearance, nor the deepest depth with current data
//! ([`System::control_ceiling`], enforced by the NLP in [`pwc_core::ceiling`]); a position
//! where no depth in the box keeps the clearance (or on land) strands the track: an error.

use crate::currents::{CurrentField, GridKind, OceanModel, EARTH_RADIUS_M};
use pwc_core::error::{Error, Result};
use pwc_core::integrate::rate_limited::{applied, cut};
use pwc_core::integrate::Trajectory;
use pwc_core::signal::Signal;
use pwc_core::system::{Quantity, RateLimits, Scalar, System};

/// The deepest depth (m) a float may be at above grid position `p`: the sea floor minus
/// `clearance_m` (m), and no deeper than the current data; an error on land or outside the grid.
/// (The planner's depth choices and the NLP's ceiling, [`Float::depth_ceiling_m`].)
pub fn depth_ceiling_m<C: CurrentField>(
    currents: &C,
    p: [f64; 2],
    clearance_m: f64,
) -> Result<f64> {
    let valid = currents.deepest_valid_depth(p)?;
    Ok(valid.min(currents.sea_floor_depth_m(p)? - clearance_m))
}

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
    /// Vertical speed limit (m/s); infinite: instantaneous depth changes (the paper's model).
    pub w_max_m_s: f64,
    /// Depth (m) at t = 0 with a finite `w_max_m_s`; None: the first commanded depth.
    pub start_depth_m: Option<f64>,
    /// Least distance (m) kept above the sea floor.
    pub floor_clearance_m: f64,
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
            w_max_m_s: f64::INFINITY,
            start_depth_m: None,
            floor_clearance_m: 0.0,
        })
    }

    /// With vertical transit at `w_max_m_s` (m/s, > 0; infinite: instantaneous) from
    /// `start_depth_m` (m, inside the depth box; None: the first commanded depth).
    pub fn with_transit(mut self, w_max_m_s: f64, start_depth_m: Option<f64>) -> Result<Self> {
        if !(w_max_m_s > 0.0) {
            return Err(Error::input(
                "model.w_max",
                format!("must be a vertical speed > 0 m/s (or \"inf\" for instantaneous depth changes), got {w_max_m_s}"),
            ));
        }
        if let Some(d) = start_depth_m {
            if !(d >= self.depth_min_m && d <= self.depth_max_m) {
                return Err(Error::input(
                    "model.start_depth_m",
                    format!(
                        "{d} m is outside the depth box [{}, {}] m",
                        self.depth_min_m, self.depth_max_m
                    ),
                ));
            }
        }
        self.w_max_m_s = w_max_m_s;
        self.start_depth_m = start_depth_m;
        Ok(self)
    }

    /// With `clearance_m` (m, >= 0) kept above the sea floor.
    pub fn with_floor_clearance(mut self, clearance_m: f64) -> Result<Self> {
        if !(0.0..=11_000.0).contains(&clearance_m) {
            return Err(Error::input(
                "model.floor_clearance_m",
                format!("must be a distance of 0 .. 11000 m above the sea floor (the deepest ocean is 11 km), got {clearance_m:?}"),
            ));
        }
        self.floor_clearance_m = clearance_m;
        Ok(self)
    }

    /// The depth (m) of the float at each point of `tr` under the commanded depths `u` (the
    /// ramps of [`Float::with_transit`]; at a switching instant of instantaneous commands, the
    /// deeper of the two).
    pub fn depths_along(&self, u: &Signal, tr: &Trajectory) -> Vec<f64> {
        let t_end = *tr.t.last().unwrap_or(&0.0);
        match self.rate_limits() {
            Some(limits) => {
                let (k, v) = cut(&u.knots, &u.values, t_end);
                let ap = applied(&k, &v, &limits);
                tr.t.iter().map(|&t| ap.at(t)[0]).collect()
            }
            None => {
                tr.t.iter()
                    .map(|&t| {
                        let k = u.piece_at(t);
                        let before = if k > 0 && u.knots[k] == t {
                            u.values[k - 1][0]
                        } else {
                            f64::MIN
                        };
                        u.values[k][0].max(before)
                    })
                    .collect()
            }
        }
    }

    /// The least clearance (m) above the sea floor along `tr` flown under the commanded
    /// depths `u`: min over the track's points of sea floor depth - the float's depth.
    pub fn min_clearance_m(&self, u: &Signal, tr: &Trajectory) -> Result<f64> {
        let depths = self.depths_along(u, tr);
        tr.x.iter()
            .zip(depths)
            .try_fold(f64::INFINITY, |acc, (x, d)| {
                Ok(acc.min(self.currents.sea_floor_depth_m([x[0], x[1]])? - d))
            })
    }

    /// The deepest depth (m) the float may be at above grid position `p` at time t (s):
    /// the sea floor minus the clearance, and no deeper than the current data; an error where
    /// no depth in the box is left (the track strands) or on land.
    pub fn depth_ceiling_m(&self, p: [f64; 2], t: f64) -> Result<f64> {
        let strands = |why: String| {
            let at = self.currents.grid_to_lonlat(p).map_or_else(
                |_| format!("grid position ({:.1}, {:.1})", p[0], p[1]),
                |ll| format!("lon {:.4} E, lat {:.4} N", ll[0], ll[1]),
            );
            Error::Model(format!(
                "the track strands at {at}, {}: {why}",
                crate::currents::format_utc(self.epoch_unix_s + t)
            ))
        };
        let valid = self
            .currents
            .deepest_valid_depth(p)
            .map_err(|e| strands(e.to_string()))?;
        let floor = self.currents.sea_floor_depth_m(p)?;
        let c = (floor - self.floor_clearance_m).min(valid);
        if c < self.depth_min_m {
            return Err(strands(format!(
                "the sea floor is at {floor:.1} m, so no depth in [{}, {}] m keeps model.floor_clearance_m = {} m (and current data)",
                self.depth_min_m, self.depth_max_m, self.floor_clearance_m
            )));
        }
        Ok(c)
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
        Ok(self.state_rate(x, w))
    }

    /// The rate of change of the state at `x` under the current `w` (m/s along the grid axes):
    /// `w` itself on projected grids, (lon', lat') in deg/s on lon/lat grids.
    fn state_rate<D: Scalar>(&self, x: &[D], w: [D; 2]) -> [D; 2] {
        match self.currents.grid_kind() {
            GridKind::Projected => w,
            GridKind::LonLat => {
                let k = 180.0 / std::f64::consts::PI / EARTH_RADIUS_M;
                let coslat = (x[1] * (std::f64::consts::PI / 180.0)).cos();
                [w[0] * k / coslat, w[1] * k]
            }
        }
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
    /// The two horizontal coordinates (x, y or lon, lat).
    fn n_states(&self) -> usize {
        2
    }
    /// The depth.
    fn n_controls(&self) -> usize {
        1
    }
    fn rate_limits(&self) -> Option<RateLimits> {
        self.w_max_m_s.is_finite().then(|| RateLimits {
            rates: vec![self.w_max_m_s],
            start: self.start_depth_m.map(|d| vec![d]),
            breakpoints: vec![self.currents.depth_levels()],
        })
    }
    /// The rhs is the current field's interpolant (times a cosine of the latitude on lon/lat
    /// grids): enclosed over boxes where the field says so ([`CurrentField::interval_exact`]).
    fn interval_exact(&self) -> bool {
        self.currents.interval_exact()
    }
    fn control_ceiling(&self, x: &[f64], t: f64) -> Option<Result<Vec<f64>>> {
        Some(self.depth_ceiling_m([x[0], x[1]], t).map(|c| vec![c]))
    }
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
        let w = self.drift(x, u[0], t)?;
        dx[0] = w[0];
        dx[1] = w[1];
        Ok(())
    }
    /// The drift at each of the depths `controls` (m): the current's profile at the position
    /// ([`CurrentField::velocity_profile`]), the same numbers as `rhs`.
    fn rhs_controls(
        &self,
        x: &[f64],
        controls: &[f64],
        t: f64,
        out: &mut [f64],
        has_value: &mut [bool],
    ) {
        let (pairs, _) = out.as_chunks_mut::<2>();
        let p = [x[0], x[1]];
        self.currents
            .velocity_profile(p, controls, self.epoch_unix_s + t, pairs, has_value);
        for w in pairs.iter_mut() {
            *w = self.state_rate(x, *w);
        }
    }
}
