//! Ocean currents for the profiling float (paper, Section IV.B, eqs. (21)-(22); spec `float.md`).
//!
//! The float's horizontal velocity H(b3, t) of eq. (21) is the ocean current at its depth. This
//! module reads it from NetCDF files (NetCDF-3 or NetCDF-4, via the pure-Rust `netcdf-reader`)
//! of two layouts, and interpolates it linearly in time, depth and both horizontal coordinates
//! (what OceanParcels calls 'linear'): CF z-level files (below) and ROMS/CROCO native output on
//! its staggered C-grid with s-levels ([`RomsModel`], module `roms`). One file or many files
//! of one time series ([`OceanModel::open_files`], module `series`). A CF z-level file has:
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
//! - `nodes`: the grid's nodes (land, sea-floor depth) for maps and the distance to land;
//! - `packing`: CF packing and masking by attribute type;
//! - `read_cf`: the CF z-level NetCDF reader;
//! - `roms`, `read_roms`: ROMS/CROCO native currents and their reader;
//! - `series`: many files as one time series (sorted, checked for gaps and overlaps);
//! - `analytic`: [`ShearedCurrent`], an analytic field for tests;
//! - this file: the [`CurrentField`] trait and [`OceanModel`], the field read from files.
//!
//! Georeferencing: positions always come from the files' longitude/latitude arrays (2-D
//! `longitude`/`latitude` of a projected CF grid, `lon_rho`/`lat_rho` of a ROMS grid), never
//! from projection attributes (`proj4_string`, `grid_mapping`): for the shipped Arctic-20km
//! file its proj4 string puts the points about one 20 km cell away from the arrays. The
//! report's `currents` description says so ([`CurrentField::describe`]).

use pwc_core::error::{Error, Result};
use pwc_core::system::Scalar;
use serde::Deserialize;
use std::path::{Path, PathBuf};

mod analytic;
mod grid;
mod interp;
mod ncfile;
mod nodes;
mod packing;
mod read_cf;
mod read_roms;
mod roms;
mod series;
mod time;
mod window;

pub use analytic::{Bank, ShearedCurrent};
pub use grid::{Horizontal, ZLevelModel};
pub use nodes::GridNode;
pub use roms::{RomsModel, SLevels};
pub use series::expand_paths;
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
    /// [`CurrentField::velocity`] (m/s, f64) at grid position `p` and time `t_unix_s` (UTC s)
    /// at each of `depths` (m), into `out`; `has_value[k]` is false where it fails (no data).
    /// The same numbers, bit for bit; fields whose cost lies in the horizontal and time
    /// interpolation share that work across the depths (the eq. (19) guess asks for hundreds
    /// of depths at each point of the reference). The default: one call per depth.
    fn velocity_profile(
        &self,
        p: [f64; 2],
        depths: &[f64],
        t_unix_s: f64,
        out: &mut [[f64; 2]],
        has_value: &mut [bool],
    ) {
        for ((&d, w), ok) in depths.iter().zip(out).zip(has_value) {
            match self.velocity(p, d, t_unix_s) {
                Ok(v) => (*w, *ok) = (v, true),
                Err(_) => *ok = false,
            }
        }
    }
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
    /// A one-line description (source, grid, time span, georeferencing).
    fn describe(&self) -> String;
    /// True if [`CurrentField::velocity`] evaluated with the interval scalar of
    /// `pwc_core::interval` encloses the field and its derivatives over a box of positions and
    /// depths (every cell the box touches: `currents/interp.rs`), so that the float's bound can be
    /// rigorous (`System::interval_exact`). False (the default) where the lookup reads the
    /// midpoint only (ROMS: its sigma levels are interpolated at the midpoint's water column).
    fn interval_exact(&self) -> bool {
        false
    }
    /// Depth of the sea floor h (m, positive down, below mean sea level) at grid position `p`;
    /// files without bathymetry give [`CurrentField::deepest_valid_depth`].
    fn sea_floor_depth_m(&self, p: [f64; 2]) -> Result<f64> {
        self.deepest_valid_depth(p)
    }
    /// True if grid position `p` is on land (ROMS: mask_rho; z-level files: no data at the
    /// surface at a neighbouring node). An error outside the grid.
    fn is_land(&self, p: [f64; 2]) -> Result<bool> {
        match self.deepest_valid_depth(p) {
            Ok(_) => Ok(false),
            Err(Error::Model(m)) if m.contains("on land") => Ok(true),
            Err(e) => Err(e),
        }
    }
}

/// What part of the files to read: a time window and a lon/lat box (with a margin in grid
/// cells), so that a forecast of many gigabytes need not fit in memory. `None` reads all.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadWindow {
    /// [first, last] UTC s since 1970; the records around it are read too.
    pub time_s: Option<[f64; 2]>,
    /// [lon_min, lon_max, lat_min, lat_max] (deg) the scenario covers.
    pub lonlat_box: Option<[f64; 4]>,
    /// Grid cells read beyond the box on every side.
    pub margin_cells: usize,
    /// CF z-level files with an ensemble dimension: the member read (index along it).
    pub member: usize,
    /// The ensemble dimension's name; None: found by name (`realization`, `ensemble_member`,
    /// ...) or by its coordinate's `standard_name = "realization"`.
    pub ensemble_dimension: Option<String>,
}

impl Default for ReadWindow {
    fn default() -> Self {
        ReadWindow {
            time_s: None,
            lonlat_box: None,
            margin_cells: 3,
            member: 0,
            ensemble_dimension: None,
        }
    }
}

/// How to open currents files: variable names, the ROMS grid file, the window to read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct OpenOptions {
    pub names: VariableNames,
    /// A ROMS grid file (`model.grid`), when the history files lack the grid.
    pub grid: Option<PathBuf>,
    pub window: ReadWindow,
}

/// Currents read from files: a CF z-level field or ROMS/CROCO native output.
#[derive(Debug, Clone)]
pub struct OceanModel(Source);

#[derive(Debug, Clone)]
enum Source {
    ZLevel(ZLevelModel),
    Roms(Box<RomsModel>),
}

impl From<ZLevelModel> for OceanModel {
    fn from(m: ZLevelModel) -> Self {
        OceanModel(Source::ZLevel(m))
    }
}

impl From<RomsModel> for OceanModel {
    fn from(m: RomsModel) -> Self {
        OceanModel(Source::Roms(Box::new(m)))
    }
}

/// Runs `f`, turning a panic of the NetCDF reader on a malformed file into an error: user
/// input can never abort the program.
fn guarded<T>(label: &str, f: impl FnOnce() -> Result<T>) -> Result<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(_) => Err(Error::Io {
            path: label.to_string(),
            message: "malformed NetCDF file (the reader failed on it)".into(),
        }),
    }
}

impl OceanModel {
    /// A CF z-level model from arrays (see [`ZLevelModel::new`]).
    pub fn new(
        horizontal: Horizontal,
        depths_m: Vec<f64>,
        times_unix_s: Vec<f64>,
        u: Vec<f64>,
        v: Vec<f64>,
        source: &str,
    ) -> Result<Self> {
        Ok(ZLevelModel::new(horizontal, depths_m, times_unix_s, u, v, source)?.into())
    }

    /// Reads one currents file, CF z-level or ROMS native (told apart by the ROMS dimensions);
    /// `names` overrides the variables found.
    pub fn open(path: &Path, names: &VariableNames) -> Result<Self> {
        Self::open_files(
            &[path.to_path_buf()],
            &OpenOptions {
                names: names.clone(),
                ..OpenOptions::default()
            },
        )
    }

    /// Reads a currents file held in memory, all of it; `label` names it in messages.
    pub fn from_bytes(bytes: &[u8], label: &str, names: &VariableNames) -> Result<Self> {
        Self::from_bytes_in(bytes, label, names, &ReadWindow::default())
    }

    /// Reads the `window` of a currents file held in memory, as [`OceanModel::open_files`]
    /// reads a file's (so the same data in memory and on disk give the same model).
    pub fn from_bytes_in(
        bytes: &[u8],
        label: &str,
        names: &VariableNames,
        window: &ReadWindow,
    ) -> Result<Self> {
        guarded(label, || {
            let nc = ncfile::Nc::from_bytes(bytes, label)?;
            Self::read(&nc, None, names, window)
        })
    }

    /// The CF ensemble dimension (name, number of members) of a currents file, if it has one
    /// (a 5-D velocity; see [`ReadWindow::ensemble_dimension`]); `wanted` names it, an error
    /// naming the file's dimensions if the velocity lacks it.
    pub fn ensemble_members(
        path: &Path,
        names: &VariableNames,
        wanted: Option<&str>,
    ) -> Result<Option<(String, usize)>> {
        let label = path.display().to_string();
        guarded(&label, || {
            let nc = ncfile::Nc::from_path(path, &label)?;
            if read_roms::is_roms(&nc) {
                return match wanted {
                    None => Ok(None),
                    Some(w) => Err(Error::input(
                        "ensemble_dimension",
                        format!(
                            "'{w}': {label} is ROMS native output, which has no ensemble dimension"
                        ),
                    )),
                };
            }
            read_cf::ensemble_size(&nc, names, wanted)
        })
    }

    /// Reads several files as one time series (sorted by time; all on one grid; gaps and
    /// overlaps refused, naming the files and times), only the window of `options`.
    pub fn open_files(paths: &[PathBuf], options: &OpenOptions) -> Result<Self> {
        series::open_series(paths, options)
    }

    /// Reads one opened file.
    fn read(
        nc: &ncfile::Nc,
        grid: Option<&ncfile::Nc>,
        names: &VariableNames,
        window: &ReadWindow,
    ) -> Result<Self> {
        if read_roms::is_roms(nc) {
            Ok(read_roms::read_roms(nc, grid, names, window)?.into())
        } else {
            Ok(read_cf::read_netcdf(nc, names, window)?.into())
        }
    }

    /// The ROMS model inside, if the files were ROMS native output.
    pub fn as_roms(&self) -> Option<&RomsModel> {
        match &self.0 {
            Source::Roms(r) => Some(r),
            Source::ZLevel(_) => None,
        }
    }

    /// The CF z-level model inside, if the files were CF z-level files.
    pub fn as_z_level(&self) -> Option<&ZLevelModel> {
        match &self.0 {
            Source::ZLevel(z) => Some(z),
            Source::Roms(_) => None,
        }
    }

    /// Grid x axis of a z-level model: metres (projected) or degrees longitude, increasing;
    /// empty for ROMS (a curvilinear grid has no 1-D axes).
    pub fn x_axis(&self) -> &[f64] {
        self.as_z_level().map_or(&[], |z| z.x_axis())
    }
    /// Grid y axis of a z-level model (see [`OceanModel::x_axis`]).
    pub fn y_axis(&self) -> &[f64] {
        self.as_z_level().map_or(&[], |z| z.y_axis())
    }
    /// Times (UTC s since 1970).
    pub fn times(&self) -> &[f64] {
        match &self.0 {
            Source::ZLevel(z) => z.times(),
            Source::Roms(r) => r.times(),
        }
    }
    /// A grid-relative velocity `w` (m/s along +X, +Y) at grid position `p` as (east, north)
    /// (m/s); the identity on lon/lat grids and ROMS (whose velocities are east/north).
    pub fn grid_to_east_north(&self, p: [f64; 2], w: [f64; 2]) -> [f64; 2] {
        self.as_z_level().map_or(w, |z| z.grid_to_east_north(p, w))
    }
    /// An (east, north) velocity (m/s) at grid position `p` as grid-relative (m/s along +X, +Y).
    pub fn east_north_to_grid(&self, p: [f64; 2], w: [f64; 2]) -> [f64; 2] {
        self.as_z_level().map_or(w, |z| z.east_north_to_grid(p, w))
    }
}

/// Calls the same method on whichever model is inside.
macro_rules! both {
    ($self:ident, $m:ident => $e:expr) => {
        match &$self.0 {
            Source::ZLevel($m) => $e,
            Source::Roms($m) => $e,
        }
    };
}

impl CurrentField for OceanModel {
    fn grid_kind(&self) -> GridKind {
        both!(self, m => m.grid_kind())
    }
    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t_unix_s: f64) -> Result<[D; 2]> {
        both!(self, m => m.velocity(p, depth, t_unix_s))
    }
    fn velocity_profile(
        &self,
        p: [f64; 2],
        depths: &[f64],
        t_unix_s: f64,
        out: &mut [[f64; 2]],
        has_value: &mut [bool],
    ) {
        both!(self, m => m.velocity_profile(p, depths, t_unix_s, out, has_value))
    }
    fn deepest_valid_depth(&self, p: [f64; 2]) -> Result<f64> {
        both!(self, m => m.deepest_valid_depth(p))
    }
    fn depth_levels(&self) -> Vec<f64> {
        both!(self, m => m.depth_levels())
    }
    fn time_span(&self) -> (f64, f64) {
        both!(self, m => m.time_span())
    }
    fn grid_to_lonlat(&self, p: [f64; 2]) -> Result<[f64; 2]> {
        both!(self, m => m.grid_to_lonlat(p))
    }
    fn lonlat_to_grid(&self, lonlat: [f64; 2]) -> Result<[f64; 2]> {
        both!(self, m => m.lonlat_to_grid(lonlat))
    }
    fn distance_m(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        both!(self, m => m.distance_m(a, b))
    }
    fn describe(&self) -> String {
        both!(self, m => m.describe())
    }
    fn interval_exact(&self) -> bool {
        both!(self, m => m.interval_exact())
    }
    fn sea_floor_depth_m(&self, p: [f64; 2]) -> Result<f64> {
        both!(self, m => m.sea_floor_depth_m(p))
    }
    fn is_land(&self, p: [f64; 2]) -> Result<bool> {
        both!(self, m => m.is_land(p))
    }
}

/// Haversine distance (m) between two (lon, lat) points in degrees, R = 6371 km.
pub fn haversine_m(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (la1, la2) = (a[1].to_radians(), b[1].to_radians());
    let dla = la2 - la1;
    let dlo = (b[0] - a[0]).to_radians();
    let h = (0.5 * dla).sin().powi(2) + la1.cos() * la2.cos() * (0.5 * dlo).sin().powi(2);
    2.0 * EARTH_RADIUS_M * h.sqrt().min(1.0).asin()
}
