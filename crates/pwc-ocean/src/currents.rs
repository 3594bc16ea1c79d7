//! Ocean currents for the profiling float (paper, Section IV.B, eqs. (21)-(22); spec `float.md`).
//!
//! The float's horizontal velocity H(b3, t) of eq. (21) is the ocean current at its depth. This
//! module reads it from a CF NetCDF file (NetCDF-3 or NetCDF-4, via `netcdf-reader`) and
//! interpolates it linearly in time, depth and both horizontal coordinates (what OceanParcels
//! calls 'linear'):
//!
//! - velocities `u`, `v` (m/s) on (time, depth, y, x), found by CF `standard_name`
//!   (`x_sea_water_velocity`, `eastward_sea_water_velocity`, ...) unless [`VariableNames`] names
//!   them; `scale_factor`/`add_offset` applied, `_FillValue`/`missing_value` turned into NaN;
//! - time from its CF `units` ("seconds since 1970-01-01 00:00:00", "days since ...", ...),
//!   parsed here ([`parse_cf_time_units`]); depth positive down (m);
//! - two grid kinds ([`GridKind`]): a regular longitude/latitude grid (1-D `lon`, `lat`, deg;
//!   velocities east/north) and a projected grid (1-D `X`, `Y` in metres, with 2-D
//!   `longitude(Y,X)`, `latitude(Y,X)` arrays; velocities grid-relative, as in the shipped MET
//!   Norway file). Positions on a projected grid are grid metres; lon/lat are mapped to X/Y by
//!   Newton's method on the bilinear interpolation of the 2-D arrays, and back by bilinear
//!   interpolation (the `proj4_string` attribute is never used: for the shipped file it disagrees
//!   with the arrays by about 10 km). East/north velocities on a projected grid are rotated to
//!   the grid axes at read time, with the axis directions taken from the lon/lat arrays.
//!
//! Missing data is never invented: a point where any of the 16 interpolation corners is missing
//! (land, below the seafloor), outside the grid, the time span or the depth range gives
//! [`Error::Model`] naming the position (lon/lat), depth (m) and time (UTC).
//!
//! Distances ([`CurrentField::distance_m`]) are grid metres on projected grids (for the shipped
//! polar-stereographic grid true metres are about 3.5% shorter at 69 N) and haversine metres
//! (R = 6371 km) on lon/lat grids.
//!
//! Interpolation is generic over [`Scalar`] in the position and depth: the cell comes from the
//! real part, the weights from the dual values, so the Jacobians of the float's rhs are exact
//! (piecewise-linear field: exact inside a cell).
//!
//! The module is split by what each part owns:
//! - `time`: the calendar, ISO-8601 times and CF time units;
//! - `grid`: the gridded model's axes, its 2-D lon/lat arrays, their inverse and the axis
//!   directions;
//! - `interp`: the linear interpolation behind [`CurrentField`] for [`OceanModel`];
//! - `ncfile`: one NetCDF file: opening, truncation, variable look-up, reading;
//! - `read_cf`: the CF z-level NetCDF reader;
//! - `analytic`: [`ShearedCurrent`], an analytic field for tests.

use pwc_core::error::Result;
use pwc_core::system::Scalar;
use serde::Deserialize;

mod analytic;
mod grid;
mod interp;
mod ncfile;
mod read_cf;
mod time;

pub use analytic::ShearedCurrent;
pub use grid::{Horizontal, OceanModel};
pub use time::{format_utc, parse_cf_time_units, parse_duration_s, parse_utc};

/// Earth radius (m) for haversine distances and m/s to deg/s conversion (spec `float.md`).
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Explicit variable names in a currents file (problem-file keys `model.u`, `model.v`, ...); a
/// `None` is found from CF `standard_name` / `axis` attributes.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, serde::Serialize)]
pub struct VariableNames {
    /// x / eastward velocity (m/s), dimensions (time, depth, y, x).
    pub u: Option<String>,
    /// y / northward velocity (m/s), same dimensions as `u`.
    pub v: Option<String>,
    /// Time coordinate (CF units `"<unit> since <date>"`).
    pub time: Option<String>,
    /// Depth coordinate (m; `positive = "up"` is turned positive down).
    pub depth: Option<String>,
    /// Projected x coordinate (m or km) or 1-D longitude (deg).
    pub x: Option<String>,
    /// Projected y coordinate (m or km) or 1-D latitude (deg).
    pub y: Option<String>,
    /// 2-D longitude (deg) on a projected grid, or the 1-D longitude of a regular grid.
    pub lon: Option<String>,
    /// 2-D latitude (deg) on a projected grid, or the 1-D latitude of a regular grid.
    pub lat: Option<String>,
}

/// The two horizontal grid kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum GridKind {
    /// Regular longitude/latitude grid: positions (lon, lat) in degrees, velocities east/north (m/s).
    LonLat,
    /// Projected grid: positions (X, Y) in grid metres, velocities along the grid axes (m/s).
    Projected,
}

/// A horizontal current field u(p, depth, t), the H(b3, t) of eq. (21).
///
/// Positions `p` are grid coordinates: (X, Y) in metres on a [`GridKind::Projected`] field,
/// (lon, lat) in degrees on a [`GridKind::LonLat`] field. Times are UTC seconds since
/// 1970-01-01 00:00:00 (s). Depths are metres, positive down.
pub trait CurrentField: Sync + Send {
    /// The grid kind (decides the state of the float model).
    fn grid_kind(&self) -> GridKind;
    /// Velocity (m/s) along the grid axes (east/north on a lon/lat grid) at grid position `p`,
    /// depth (m) and time (UTC s since 1970). Linear in time, depth and both coordinates.
    /// Fails with [`Error::Model`] where there is no data.
    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t_unix_s: f64) -> Result<[D; 2]>;
    /// The deepest depth (m) at which the velocity can be interpolated at `p` at every time
    /// (the depth level just above the seafloor); depths below it have no data.
    fn deepest_valid_depth(&self, p: [f64; 2]) -> Result<f64>;
    /// The model's depth levels (m, increasing).
    fn depth_levels(&self) -> Vec<f64>;
    /// First and last time (UTC s since 1970).
    fn time_span(&self) -> (f64, f64);
    /// Grid position to (lon, lat) in degrees.
    fn grid_to_lonlat(&self, p: [f64; 2]) -> Result<[f64; 2]>;
    /// (lon, lat) in degrees to grid position.
    fn lonlat_to_grid(&self, lonlat: [f64; 2]) -> Result<[f64; 2]>;
    /// Distance (m) between two grid positions: grid metres on projected grids, haversine on lon/lat grids.
    fn distance_m(&self, a: [f64; 2], b: [f64; 2]) -> f64;
    /// Which distance [`CurrentField::distance_m`] measures, for reports.
    fn distance_kind(&self) -> &'static str {
        match self.grid_kind() {
            GridKind::Projected => "grid metres",
            GridKind::LonLat => "haversine metres (R = 6371 km)",
        }
    }
    /// A one-line description (source, grid, time span).
    fn describe(&self) -> String;
}

/// Haversine distance (m) between two (lon, lat) points in degrees, R = 6371 km.
pub fn haversine_m(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (la1, la2) = (a[1].to_radians(), b[1].to_radians());
    let dla = la2 - la1;
    let dlo = (b[0] - a[0]).to_radians();
    let h = (0.5 * dla).sin().powi(2) + la1.cos() * la2.cos() * (0.5 * dlo).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}
