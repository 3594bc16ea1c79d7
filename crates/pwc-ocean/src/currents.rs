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

use pwc_core::error::{Error, Result};
use pwc_core::system::Scalar;
use serde::Deserialize;
use std::path::Path;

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

// ---------------------------------------------------------------------------------------------
// Time: CF units and ISO-8601.

fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = if z >= 0 { z } else { z - 146_096 } / 146_097;
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        _ => 28,
    }
}

/// Parses a date-time "YYYY-MM-DD[(T| )hh[:mm[:ss[.fff]]]][ ][Z|UTC|GMT|+hh[:mm]|-hh[:mm]]" to
/// UTC seconds since 1970-01-01 00:00:00 (s). None if malformed.
fn parse_datetime(s: &str) -> Option<f64> {
    let s = s.trim();
    let date_end = s
        .find(|c: char| c == 'T' || c == 't' || c.is_whitespace())
        .unwrap_or(s.len());
    let date = &s[..date_end];
    let mut rest = s[date_end..].trim_start_matches(['T', 't']).trim_start();
    let (neg_year, date_body) = match date.strip_prefix('-') {
        Some(d) => (true, d),
        None => (false, date),
    };
    let parts: Vec<&str> = date_body.split('-').collect();
    if parts.len() != 3
        || parts
            .iter()
            .any(|p| p.is_empty() || !p.chars().all(|c| c.is_ascii_digit()))
    {
        return None;
    }
    let mut y: i64 = parts[0].parse().ok()?;
    if neg_year {
        y = -y;
    }
    let m: i64 = parts[1].parse().ok()?;
    let d: i64 = parts[2].parse().ok()?;
    if !(1..=12).contains(&m) || d < 1 || d > days_in_month(y, m) {
        return None;
    }
    let mut secs = days_from_civil(y, m, d) as f64 * 86_400.0;
    // Time of day.
    let tend = rest
        .find(|c: char| !(c.is_ascii_digit() || c == ':' || c == '.'))
        .unwrap_or(rest.len());
    let time = &rest[..tend];
    if !time.is_empty() {
        let f: Vec<&str> = time.split(':').collect();
        if f.len() > 3 || f.iter().any(|p| p.is_empty()) {
            return None;
        }
        let hh: f64 = f[0].parse().ok()?;
        let mm: f64 = if f.len() > 1 { f[1].parse().ok()? } else { 0.0 };
        let ss: f64 = if f.len() > 2 { f[2].parse().ok()? } else { 0.0 };
        if !(0.0..=24.0).contains(&hh)
            || !(0.0..60.0).contains(&mm)
            || !(0.0..61.0).contains(&ss)
            || hh.fract() != 0.0
            || mm.fract() != 0.0
        {
            return None;
        }
        secs += hh * 3600.0 + mm * 60.0 + ss;
    }
    rest = rest[tend..].trim();
    // Time zone.
    if rest.is_empty()
        || rest.eq_ignore_ascii_case("z")
        || rest.eq_ignore_ascii_case("utc")
        || rest.eq_ignore_ascii_case("gmt")
    {
        return Some(secs);
    }
    let (sign, tz) = match rest.as_bytes()[0] {
        b'+' => (1.0, &rest[1..]),
        b'-' => (-1.0, &rest[1..]),
        // An unsigned offset ("... 00:00:00 00:00", written by some tools) is east of UTC.
        c if c.is_ascii_digit() => (1.0, rest),
        _ => return None,
    };
    let tz = tz.trim();
    let (th, tm): (f64, f64) = if let Some((a, b)) = tz.split_once(':') {
        (a.parse().ok()?, b.parse().ok()?)
    } else if tz.len() == 4 && tz.chars().all(|c| c.is_ascii_digit()) {
        (tz[..2].parse().ok()?, tz[2..].parse().ok()?)
    } else if !tz.is_empty() && tz.len() <= 2 && tz.chars().all(|c| c.is_ascii_digit()) {
        (tz.parse().ok()?, 0.0)
    } else {
        return None;
    };
    Some(secs - sign * (th * 3600.0 + tm * 60.0))
}

/// Parses a duration: a number of seconds ("3600", "3600s") or with a unit suffix "90min",
/// "72h", "3d" (also "m" for minutes). Returns seconds (s); errors name `field`.
pub fn parse_duration_s(s: &str, field: &str) -> Result<f64> {
    let t = s.trim().to_ascii_lowercase();
    let split = t.find(|c: char| c.is_ascii_alphabetic()).unwrap_or(t.len());
    let (num, unit) = (t[..split].trim(), t[split..].trim());
    let scale = match unit {
        "" | "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
        "m" | "min" | "mins" | "minute" | "minutes" => 60.0,
        "h" | "hr" | "hrs" | "hour" | "hours" => 3600.0,
        "d" | "day" | "days" => 86_400.0,
        _ => {
            return Err(Error::input(
                field,
                format!("'{s}': unknown unit '{unit}' (use s, min, h or d, e.g. \"72h\")"),
            ))
        }
    };
    match num.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v * scale),
        _ => Err(Error::input(
            field,
            format!("'{s}' is not a positive duration (e.g. \"72h\" or 259200)"),
        )),
    }
}

/// Parses an ISO-8601 UTC time such as "2016-02-01T12:00:00Z" (also "2016-02-01 12:00",
/// offsets "+01:00") to seconds since 1970-01-01 00:00:00 UTC (s).
pub fn parse_utc(s: &str) -> Result<f64> {
    parse_datetime(s).ok_or_else(|| {
        Error::input(
            "start_time",
            format!("'{s}' is not an ISO-8601 UTC time; write it like \"2016-02-01T12:00:00Z\""),
        )
    })
}

/// Formats UTC seconds since 1970 (s) as "YYYY-MM-DDThh:mm:ssZ" (rounded to the second).
pub fn format_utc(t_unix_s: f64) -> String {
    if !t_unix_s.is_finite() {
        return format!("{t_unix_s} s since 1970");
    }
    let t = t_unix_s.round() as i64;
    let (days, sod) = (t.div_euclid(86_400), t.rem_euclid(86_400));
    let (y, m, d) = civil_from_days(days);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        sod / 3600,
        (sod % 3600) / 60,
        sod % 60
    )
}

/// Parses CF time units `"<unit> since <date-time>"` into (seconds per unit, epoch as UTC seconds
/// since 1970). Units: seconds, minutes, hours, days, weeks (and their abbreviations); months and
/// years are ambiguous in CF and refused.
pub fn parse_cf_time_units(units: &str) -> Result<(f64, f64)> {
    let bad = |m: String| Error::input("model.time units", m);
    let lower = units.to_ascii_lowercase();
    let idx = lower
        .find(" since ")
        .ok_or_else(|| bad(format!("'{units}' is not CF time units of the form '<unit> since <date>' (e.g. 'seconds since 1970-01-01 00:00:00')")))?;
    let unit = lower[..idx].trim();
    let scale = match unit {
        "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
        "min" | "mins" | "minute" | "minutes" => 60.0,
        "h" | "hr" | "hrs" | "hour" | "hours" => 3600.0,
        "d" | "day" | "days" => 86_400.0,
        "week" | "weeks" => 604_800.0,
        "month" | "months" | "year" | "years" | "yr" | "yrs" => {
            return Err(bad(format!("'{units}': '{unit}' are not a fixed length of time; the file must use seconds, minutes, hours or days")))
        }
        _ => return Err(bad(format!("'{units}': unknown time unit '{unit}' (use seconds, minutes, hours or days)"))),
    };
    let epoch = parse_datetime(&units[idx + 7..]).ok_or_else(|| {
        bad(format!(
            "'{units}': cannot read the reference date '{}'",
            units[idx + 7..].trim()
        ))
    })?;
    Ok((scale, epoch))
}

// ---------------------------------------------------------------------------------------------
// Gridded currents.

/// Horizontal grid of an [`OceanModel`] built from arrays.
#[derive(Debug, Clone, PartialEq)]
pub enum Horizontal {
    /// Regular grid: longitudes and latitudes (deg), strictly monotonic.
    LonLat { lon: Vec<f64>, lat: Vec<f64> },
    /// Projected grid: X and Y (m), strictly monotonic, with longitude and latitude (deg) of
    /// every node, row-major (Y, X): `lon[j * nx + i]` at (`x_m[i]`, `y_m[j]`).
    Projected {
        x_m: Vec<f64>,
        y_m: Vec<f64>,
        lon: Vec<f64>,
        lat: Vec<f64>,
    },
}

/// Gridded ocean currents read from a CF NetCDF file (or built from arrays), linearly interpolated.
#[derive(Debug, Clone)]
pub struct OceanModel {
    kind: GridKind,
    /// Grid x axis (m on projected grids, deg longitude on lon/lat grids), increasing.
    x: Vec<f64>,
    /// Grid y axis (m or deg latitude), increasing.
    y: Vec<f64>,
    /// Node longitudes/latitudes (deg), (ny, nx) row-major, projected grids only.
    lon2d: Vec<f64>,
    lat2d: Vec<f64>,
    /// Depth levels (m, positive down, increasing).
    depths: Vec<f64>,
    /// Times (UTC s since 1970, increasing).
    times: Vec<f64>,
    /// (u, v) in m/s at (time, depth, y, x), row-major; NaN where missing.
    /// Shared, so that clones of the model (one per float, per thread) are cheap.
    uv: std::sync::Arc<Vec<[f64; 2]>>,
    /// Per horizontal node: index of the deepest level valid at all times with all levels above
    /// it valid; -1 if the surface has no data (land).
    kmax: Vec<i32>,
    /// Where the data came from.
    source: String,
}

fn is_increasing(a: &[f64]) -> bool {
    a.windows(2).all(|w| w[1] > w[0]) && a.iter().all(|v| v.is_finite())
}
fn is_decreasing(a: &[f64]) -> bool {
    a.windows(2).all(|w| w[1] < w[0]) && a.iter().all(|v| v.is_finite())
}

/// Cell index i with axis[i] <= p <= axis[i+1], preferring the lower cell at a node; None outside.
#[inline]
fn locate(axis: &[f64], p: f64) -> Option<usize> {
    let n = axis.len();
    if !(p >= axis[0] && p <= axis[n - 1]) {
        return None;
    }
    let k = axis.partition_point(|&a| a < p);
    Some(k.saturating_sub(1).min(n - 2))
}

/// Fractional index of p on a monotonic increasing axis, extrapolating linearly outside.
fn frac_index(axis: &[f64], p: f64) -> f64 {
    let n = axis.len();
    let i = if p <= axis[0] {
        0
    } else if p >= axis[n - 1] {
        n - 2
    } else {
        locate(axis, p).unwrap_or(0)
    };
    i as f64 + (p - axis[i]) / (axis[i + 1] - axis[i])
}

/// Axis value at a fractional index (linear, extrapolating at the ends).
fn axis_at(axis: &[f64], f: f64) -> f64 {
    let n = axis.len();
    let i = (f.floor().max(0.0) as usize).min(n - 2);
    axis[i] + (f - i as f64) * (axis[i + 1] - axis[i])
}

fn wrap180(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

impl OceanModel {
    /// Builds a model from arrays: `u`, `v` (m/s) row-major on (time, depth, y, x) with NaN where
    /// missing; depths (m, positive down) and times (UTC s since 1970) strictly monotonic;
    /// decreasing axes are reversed. `source` names the data in messages.
    pub fn new(
        horizontal: Horizontal,
        depths_m: Vec<f64>,
        times_unix_s: Vec<f64>,
        u: Vec<f64>,
        v: Vec<f64>,
        source: &str,
    ) -> Result<Self> {
        let (kind, mut x, mut y, mut lon2d, mut lat2d) = match horizontal {
            Horizontal::LonLat { lon, lat } => (GridKind::LonLat, lon, lat, vec![], vec![]),
            Horizontal::Projected { x_m, y_m, lon, lat } => {
                (GridKind::Projected, x_m, y_m, lon, lat)
            }
        };
        let mut depths = depths_m;
        let times = times_unix_s;
        let names = match kind {
            GridKind::LonLat => ["longitude", "latitude"],
            GridKind::Projected => ["x", "y"],
        };
        for (axis, name, key) in [
            (&x, names[0], "model.x"),
            (&y, names[1], "model.y"),
            (&depths, "depth", "model.depth"),
            (&times, "time", "model.time"),
        ] {
            if axis.len() < 2 {
                return Err(Error::input(
                    key,
                    format!(
                        "{source}: the {name} axis has {} value(s), interpolation needs at least 2",
                        axis.len()
                    ),
                ));
            }
            if !(is_increasing(axis) || is_decreasing(axis)) {
                return Err(Error::input(
                    key,
                    format!("{source}: the {name} values must be finite and strictly monotonic"),
                ));
            }
        }
        if !is_increasing(&times) {
            return Err(Error::input(
                "model.time",
                format!("{source}: times must be strictly increasing"),
            ));
        }
        let (nt, nz, ny, nx) = (times.len(), depths.len(), y.len(), x.len());
        let n = nt * nz * ny * nx;
        if u.len() != n || v.len() != n {
            return Err(Error::input(
                "model.u",
                format!("{source}: u and v need {nt} x {nz} x {ny} x {nx} = {n} values (time, depth, y, x), got {} and {}", u.len(), v.len()),
            ));
        }
        if kind == GridKind::Projected {
            if lon2d.len() != ny * nx || lat2d.len() != ny * nx {
                return Err(Error::input(
                    "model.lon",
                    format!("{source}: longitude and latitude need {ny} x {nx} values (y, x)"),
                ));
            }
            if lon2d.iter().chain(lat2d.iter()).any(|v| !v.is_finite()) {
                return Err(Error::input(
                    "model.lon",
                    format!("{source}: longitude/latitude arrays must be finite at every node"),
                ));
            }
        }
        let clean = |w: f64| {
            if w.is_finite() && w.abs() < 1e3 {
                w
            } else {
                f64::NAN
            }
        };
        let mut uv: Vec<[f64; 2]> = u
            .iter()
            .zip(v.iter())
            .map(|(&a, &b)| [clean(a), clean(b)])
            .collect();
        // Reverse decreasing axes.
        let flip_x = is_decreasing(&x);
        let flip_y = is_decreasing(&y);
        let flip_z = is_decreasing(&depths);
        if flip_x || flip_y || flip_z {
            let old = uv.clone();
            for it in 0..nt {
                for iz in 0..nz {
                    for iy in 0..ny {
                        for ix in 0..nx {
                            let sz = if flip_z { nz - 1 - iz } else { iz };
                            let sy = if flip_y { ny - 1 - iy } else { iy };
                            let sx = if flip_x { nx - 1 - ix } else { ix };
                            uv[((it * nz + iz) * ny + iy) * nx + ix] =
                                old[((it * nz + sz) * ny + sy) * nx + sx];
                        }
                    }
                }
            }
            if kind == GridKind::Projected {
                let (ol, oa) = (lon2d.clone(), lat2d.clone());
                for iy in 0..ny {
                    for ix in 0..nx {
                        let sy = if flip_y { ny - 1 - iy } else { iy };
                        let sx = if flip_x { nx - 1 - ix } else { ix };
                        lon2d[iy * nx + ix] = ol[sy * nx + sx];
                        lat2d[iy * nx + ix] = oa[sy * nx + sx];
                    }
                }
            }
            if flip_x {
                x.reverse();
            }
            if flip_y {
                y.reverse();
            }
            if flip_z {
                depths.reverse();
            }
        }
        let mut kmax = vec![-1i32; ny * nx];
        for node in 0..ny * nx {
            let mut k = -1;
            'levels: for iz in 0..nz {
                for it in 0..nt {
                    let w = uv[(it * nz + iz) * ny * nx + node];
                    if w[0].is_nan() || w[1].is_nan() {
                        break 'levels;
                    }
                }
                k = iz as i32;
            }
            kmax[node] = k;
        }
        Ok(OceanModel {
            kind,
            x,
            y,
            lon2d,
            lat2d,
            depths,
            times,
            uv: std::sync::Arc::new(uv),
            kmax,
            source: source.to_string(),
        })
    }

    /// Reads a CF NetCDF file (see the module doc); `names` overrides the variables found.
    pub fn open(path: &Path, names: &VariableNames) -> Result<Self> {
        let label = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| Error::Io {
            path: label.clone(),
            message: format!("cannot read the currents file: {e}"),
        })?;
        Self::from_bytes(&bytes, &label, names)
    }

    /// Reads a CF NetCDF file held in memory; `label` names it in messages.
    pub fn from_bytes(bytes: &[u8], label: &str, names: &VariableNames) -> Result<Self> {
        // The reader returns errors for malformed files; the catch is a last line of defence so
        // that user input can never abort the program.
        match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            read_netcdf(bytes, label, names)
        })) {
            Ok(r) => r,
            Err(_) => Err(Error::Io {
                path: label.to_string(),
                message: "malformed NetCDF file (the reader failed on it)".into(),
            }),
        }
    }

    /// Grid x axis: metres (projected) or degrees longitude, increasing.
    pub fn x_axis(&self) -> &[f64] {
        &self.x
    }
    /// Grid y axis: metres (projected) or degrees latitude, increasing.
    pub fn y_axis(&self) -> &[f64] {
        &self.y
    }
    /// Times (UTC s since 1970).
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    fn nodes(&self) -> (usize, usize, usize, usize) {
        (
            self.times.len(),
            self.depths.len(),
            self.y.len(),
            self.x.len(),
        )
    }

    /// A readable position for messages: lon/lat (deg) and, on projected grids, X/Y (km).
    fn where_str(&self, p: [f64; 2]) -> String {
        match self.kind {
            GridKind::LonLat => format!("lon {:.4} E, lat {:.4} N", p[0], p[1]),
            GridKind::Projected => {
                let ll = self.bilinear_lonlat(frac_index(&self.x, p[0]), frac_index(&self.y, p[1]));
                format!(
                    "lon {:.4} E, lat {:.4} N (grid X {:.3} km, Y {:.3} km)",
                    ll[0],
                    ll[1],
                    p[0] / 1e3,
                    p[1] / 1e3
                )
            }
        }
    }

    fn bilinear_lonlat(&self, fi: f64, fj: f64) -> [f64; 2] {
        let nx = self.x.len();
        let i = (fi.floor().max(0.0) as usize).min(nx - 2);
        let j = (fj.floor().max(0.0) as usize).min(self.y.len() - 2);
        let (s, r) = (fi - i as f64, fj - j as f64);
        let k = j * nx + i;
        let l0 = self.lon2d[k];
        let lo = |kk: usize| l0 + wrap180(self.lon2d[kk] - l0);
        let lon = (1.0 - r) * ((1.0 - s) * l0 + s * lo(k + 1))
            + r * ((1.0 - s) * lo(k + nx) + s * lo(k + nx + 1));
        let la = &self.lat2d;
        let lat = (1.0 - r) * ((1.0 - s) * la[k] + s * la[k + 1])
            + r * ((1.0 - s) * la[k + nx] + s * la[k + nx + 1]);
        [wrap180(lon), lat]
    }

    /// Unit vectors (east, north components) of the grid's +X and +Y axes at grid position `p`
    /// (m), from the derivatives of the bilinear lon/lat map. Lon/lat grids: east and north.
    fn axes_at(&self, p: [f64; 2]) -> [[f64; 2]; 2] {
        if self.kind == GridKind::LonLat {
            return [[1.0, 0.0], [0.0, 1.0]];
        }
        let (hx, hy) = (
            1e-3 * (self.x[1] - self.x[0]).abs(),
            1e-3 * (self.y[1] - self.y[0]).abs(),
        );
        let ll = |q: [f64; 2]| {
            self.bilinear_lonlat(frac_index(&self.x, q[0]), frac_index(&self.y, q[1]))
        };
        let c = ll(p);
        let k = EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
        let dir = |q: [f64; 2]| {
            let d = ll(q);
            let e = [
                wrap180(d[0] - c[0]) * k * c[1].to_radians().cos(),
                (d[1] - c[1]) * k,
            ];
            let n = (e[0] * e[0] + e[1] * e[1]).sqrt();
            [e[0] / n, e[1] / n]
        };
        // One-sided differences towards the inside of the grid.
        let sx = if p[0] + hx <= *self.x.last().unwrap() {
            1.0
        } else {
            -1.0
        };
        let sy = if p[1] + hy <= *self.y.last().unwrap() {
            1.0
        } else {
            -1.0
        };
        let ex = dir([p[0] + sx * hx, p[1]]);
        let ey = dir([p[0], p[1] + sy * hy]);
        [[sx * ex[0], sx * ex[1]], [sy * ey[0], sy * ey[1]]]
    }

    /// A grid-relative velocity `w` (m/s along +X, +Y) at grid position `p` as (east, north) (m/s);
    /// the identity on lon/lat grids. The axes come from the 2-D lon/lat arrays.
    pub fn grid_to_east_north(&self, p: [f64; 2], w: [f64; 2]) -> [f64; 2] {
        let [ex, ey] = self.axes_at(p);
        [w[0] * ex[0] + w[1] * ey[0], w[0] * ex[1] + w[1] * ey[1]]
    }

    /// An (east, north) velocity (m/s) at grid position `p` as grid-relative (m/s along +X, +Y).
    pub fn east_north_to_grid(&self, p: [f64; 2], w: [f64; 2]) -> [f64; 2] {
        let [ex, ey] = self.axes_at(p);
        let det = ex[0] * ey[1] - ey[0] * ex[1];
        [
            (w[0] * ey[1] - ey[0] * w[1]) / det,
            (ex[0] * w[1] - w[0] * ex[1]) / det,
        ]
    }

    /// Turns east/north velocities read on a projected grid into grid-relative ones, node by node.
    fn rotate_east_north_to_grid(&mut self) {
        let (nt, nz, ny, nx) = self.nodes();
        for iy in 0..ny {
            for ix in 0..nx {
                let p = [self.x[ix], self.y[iy]];
                for it in 0..nt {
                    for iz in 0..nz {
                        let k = ((it * nz + iz) * ny + iy) * nx + ix;
                        let w = self.east_north_to_grid(p, self.uv[k]);
                        std::sync::Arc::make_mut(&mut self.uv)[k] = w;
                    }
                }
            }
        }
    }

    fn no_data(&self, p: [f64; 2], depth: f64, t: f64, why: &str) -> Error {
        Error::Model(format!(
            "no ocean current at {}, depth {:.1} m, {}: {why} ({})",
            self.where_str(p),
            depth,
            format_utc(t),
            self.source
        ))
    }
}

impl CurrentField for OceanModel {
    fn grid_kind(&self) -> GridKind {
        self.kind
    }

    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t: f64) -> Result<[D; 2]> {
        let (pr, zr) = ([p[0].re(), p[1].re()], depth.re());
        let ix = locate(&self.x, pr[0]);
        let iy = locate(&self.y, pr[1]);
        let (ix, iy) = match (ix, iy) {
            (Some(a), Some(b)) => (a, b),
            _ => return Err(self.no_data(pr, zr, t, "outside the model grid")),
        };
        let Some(it) = locate(&self.times, t) else {
            return Err(self.no_data(
                pr,
                zr,
                t,
                &format!(
                    "outside the model's time span {} .. {}",
                    format_utc(self.times[0]),
                    format_utc(*self.times.last().unwrap())
                ),
            ));
        };
        let Some(iz) = locate(&self.depths, zr) else {
            return Err(self.no_data(
                pr,
                zr,
                t,
                &format!(
                    "outside the model's depth range {} .. {} m",
                    self.depths[0],
                    self.depths.last().unwrap()
                ),
            ));
        };
        let (_, nz, ny, nx) = self.nodes();
        let wt = (t - self.times[it]) / (self.times[it + 1] - self.times[it]);
        // Time interpolation first (f64), 8 spatial corners for u and v.
        let mut c = [[0.0f64; 2]; 8];
        for dz in 0..2 {
            for dy in 0..2 {
                for dx in 0..2 {
                    let base = ((iz + dz) * ny + iy + dy) * nx + ix + dx;
                    let a = self.uv[it * nz * ny * nx + base];
                    let b = self.uv[(it + 1) * nz * ny * nx + base];
                    if a[0].is_nan() || a[1].is_nan() || b[0].is_nan() || b[1].is_nan() {
                        let floor = self.deepest_valid_depth(pr).ok();
                        let why = match floor {
                            Some(f) if zr > f => {
                                format!("below the seafloor (deepest valid depth here {f} m)")
                            }
                            None => "on land".to_string(),
                            _ => "on land or below the seafloor at a neighbouring grid node"
                                .to_string(),
                        };
                        return Err(self.no_data(pr, zr, t, &why));
                    }
                    c[dz * 4 + dy * 2 + dx] =
                        [(1.0 - wt) * a[0] + wt * b[0], (1.0 - wt) * a[1] + wt * b[1]];
                }
            }
        }
        let wx = (p[0] - self.x[ix]) / (self.x[ix + 1] - self.x[ix]);
        let wy = (p[1] - self.y[iy]) / (self.y[iy + 1] - self.y[iy]);
        let wz = (depth - self.depths[iz]) / (self.depths[iz + 1] - self.depths[iz]);
        let one = D::from(1.0);
        let mut out = [D::from(0.0); 2];
        for (k, out_k) in out.iter_mut().enumerate() {
            let lerp = |a: f64, b: f64, w: D| (w * (b - a)) + a;
            let mut zs = [D::from(0.0); 2];
            for (dz, z) in zs.iter_mut().enumerate() {
                let b = dz * 4;
                let y0 = lerp(c[b][k], c[b + 1][k], wx);
                let y1 = lerp(c[b + 2][k], c[b + 3][k], wx);
                *z = y0 * (one - wy) + y1 * wy;
            }
            *out_k = zs[0] * (one - wz) + zs[1] * wz;
        }
        Ok(out)
    }

    fn deepest_valid_depth(&self, p: [f64; 2]) -> Result<f64> {
        let (Some(ix), Some(iy)) = (locate(&self.x, p[0]), locate(&self.y, p[1])) else {
            return Err(Error::Model(format!(
                "{} is outside the model grid ({})",
                self.where_str(p),
                self.source
            )));
        };
        let nx = self.x.len();
        let k = [
            iy * nx + ix,
            iy * nx + ix + 1,
            (iy + 1) * nx + ix,
            (iy + 1) * nx + ix + 1,
        ]
        .iter()
        .map(|&n| self.kmax[n])
        .min()
        .unwrap();
        if k < 0 {
            return Err(Error::Model(format!(
                "{} is on land or next to land: no ocean current ({})",
                self.where_str(p),
                self.source
            )));
        }
        Ok(self.depths[k as usize])
    }

    fn depth_levels(&self) -> Vec<f64> {
        self.depths.clone()
    }

    fn time_span(&self) -> (f64, f64) {
        (self.times[0], *self.times.last().unwrap())
    }

    fn grid_to_lonlat(&self, p: [f64; 2]) -> Result<[f64; 2]> {
        match self.kind {
            GridKind::LonLat => Ok(p),
            GridKind::Projected => {
                let (fi, fj) = (frac_index(&self.x, p[0]), frac_index(&self.y, p[1]));
                let (nx, ny) = (self.x.len() as f64, self.y.len() as f64);
                let tol = 1e-9;
                if !(fi >= -tol && fj >= -tol && fi <= nx - 1.0 + tol && fj <= ny - 1.0 + tol) {
                    return Err(Error::Model(format!(
                        "grid position X {:.3} km, Y {:.3} km is outside the model grid ({})",
                        p[0] / 1e3,
                        p[1] / 1e3,
                        self.source
                    )));
                }
                Ok(self.bilinear_lonlat(fi, fj))
            }
        }
    }

    fn lonlat_to_grid(&self, ll: [f64; 2]) -> Result<[f64; 2]> {
        if !(ll[0].is_finite() && ll[1].is_finite() && ll[1].abs() <= 90.0) {
            return Err(Error::input(
                "position",
                format!(
                    "({}, {}) is not a longitude/latitude in degrees",
                    ll[0], ll[1]
                ),
            ));
        }
        match self.kind {
            GridKind::LonLat => {
                // Use the longitude convention of the grid (e.g. 0..360).
                let mut lon = ll[0];
                let (a, b) = (self.x[0], *self.x.last().unwrap());
                for shift in [0.0, 360.0, -360.0] {
                    if lon + shift >= a && lon + shift <= b {
                        lon += shift;
                        break;
                    }
                }
                Ok([lon, ll[1]])
            }
            GridKind::Projected => {
                let (nx, ny) = (self.x.len(), self.y.len());
                let coslat = ll[1].to_radians().cos().max(1e-6);
                // Nearest node.
                let mut best = (f64::INFINITY, 0usize);
                for k in 0..nx * ny {
                    let d = (wrap180(self.lon2d[k] - ll[0]) * coslat).powi(2)
                        + (self.lat2d[k] - ll[1]).powi(2);
                    if d < best.0 {
                        best = (d, k);
                    }
                }
                let (mut fi, mut fj) = ((best.1 % nx) as f64, (best.1 / nx) as f64);
                let mut converged = false;
                for _ in 0..60 {
                    let i = (fi.floor().max(0.0) as usize).min(nx - 2);
                    let j = (fj.floor().max(0.0) as usize).min(ny - 2);
                    let (s, r) = (fi - i as f64, fj - j as f64);
                    let k = j * nx + i;
                    let lo = |kk: usize| ll[0] + wrap180(self.lon2d[kk] - ll[0]);
                    let la = &self.lat2d;
                    let (a00, a10, a01, a11) = (lo(k), lo(k + 1), lo(k + nx), lo(k + nx + 1));
                    let (b00, b10, b01, b11) = (la[k], la[k + 1], la[k + nx], la[k + nx + 1]);
                    let lon =
                        (1.0 - r) * ((1.0 - s) * a00 + s * a10) + r * ((1.0 - s) * a01 + s * a11);
                    let lat =
                        (1.0 - r) * ((1.0 - s) * b00 + s * b10) + r * ((1.0 - s) * b01 + s * b11);
                    let f = [(lon - ll[0]) * coslat, lat - ll[1]];
                    let j11 = ((1.0 - r) * (a10 - a00) + r * (a11 - a01)) * coslat;
                    let j12 = ((1.0 - s) * (a01 - a00) + s * (a11 - a10)) * coslat;
                    let j21 = (1.0 - r) * (b10 - b00) + r * (b11 - b01);
                    let j22 = (1.0 - s) * (b01 - b00) + s * (b11 - b10);
                    let det = j11 * j22 - j12 * j21;
                    if det.abs() < 1e-300 || !det.is_finite() {
                        break;
                    }
                    let di = (f[0] * j22 - f[1] * j12) / det;
                    let dj = (-f[0] * j21 + f[1] * j11) / det;
                    fi -= di.clamp(-2.0, 2.0);
                    fj -= dj.clamp(-2.0, 2.0);
                    if di.abs() < 1e-10 && dj.abs() < 1e-10 {
                        converged = true;
                        break;
                    }
                }
                let tol = 1e-9;
                let inside = fi >= -tol
                    && fj >= -tol
                    && fi <= (nx - 1) as f64 + tol
                    && fj <= (ny - 1) as f64 + tol;
                if !converged || !inside {
                    return Err(Error::Model(format!(
                        "lon {:.4} E, lat {:.4} N is outside the model grid ({})",
                        ll[0], ll[1], self.source
                    )));
                }
                Ok([
                    axis_at(&self.x, fi.clamp(0.0, (nx - 1) as f64)),
                    axis_at(&self.y, fj.clamp(0.0, (ny - 1) as f64)),
                ])
            }
        }
    }

    fn distance_m(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        match self.kind {
            GridKind::Projected => ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt(),
            GridKind::LonLat => haversine_m(a, b),
        }
    }

    fn describe(&self) -> String {
        let (nt, nz, ny, nx) = self.nodes();
        format!(
            "{}: {} grid {nx} x {ny}, {nz} depths {}..{} m, {nt} times {} .. {}",
            self.source,
            match self.kind {
                GridKind::Projected => "projected",
                GridKind::LonLat => "lon/lat",
            },
            self.depths[0],
            self.depths.last().unwrap(),
            format_utc(self.times[0]),
            format_utc(*self.times.last().unwrap())
        )
    }
}

// ---------------------------------------------------------------------------------------------
// NetCDF reading.

const U_STANDARD_NAMES: [&str; 5] = [
    "x_sea_water_velocity",
    "sea_water_x_velocity",
    "eastward_sea_water_velocity",
    "baroclinic_eastward_sea_water_velocity",
    "surface_eastward_sea_water_velocity",
];
const V_STANDARD_NAMES: [&str; 5] = [
    "y_sea_water_velocity",
    "sea_water_y_velocity",
    "northward_sea_water_velocity",
    "baroclinic_northward_sea_water_velocity",
    "surface_northward_sea_water_velocity",
];

fn attr_str(var: &netcdf_reader::NcVariable, name: &str) -> Option<String> {
    var.attribute(name)
        .and_then(|a| a.value.as_string())
        .map(|s| s.trim().trim_end_matches('\0').to_string())
}

fn read_netcdf(bytes: &[u8], label: &str, names: &VariableNames) -> Result<OceanModel> {
    let io = |m: String| Error::Io {
        path: label.to_string(),
        message: m,
    };
    let nc = netcdf_reader::NcFile::from_bytes(bytes)
        .map_err(|e| io(format!("not a readable NetCDF file: {e}")))?;
    let vars: Vec<netcdf_reader::NcVariable> = nc
        .variables()
        .map_err(|e| io(format!("cannot list the variables: {e}")))?
        .to_vec();
    // A classic file shorter than its header declares is truncated, even if the variables read
    // here happen to be intact (the last variable's padding, < 4 bytes, may be absent).
    if nc.as_classic().is_some() {
        let need = vars
            .iter()
            .filter(|v| !v.is_record_var)
            .map(|v| v.data_offset.saturating_add(v._data_size))
            .max()
            .unwrap_or(0);
        if need > bytes.len() as u64 + 3 {
            return Err(io(format!(
                "truncated NetCDF file: its header declares {need} bytes of data, the file has {} bytes",
                bytes.len()
            )));
        }
    }
    let var_list = || {
        vars.iter()
            .map(|v| v.name.clone())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let by_name = |n: &str| vars.iter().find(|v| v.name == n);
    let explicit = |key: &str, n: &Option<String>| -> Result<Option<&netcdf_reader::NcVariable>> {
        match n {
            None => Ok(None),
            Some(n) => by_name(n).map(Some).ok_or_else(|| {
                Error::input(
                    format!("model.{key}"),
                    format!(
                        "variable '{n}' is not in {label}; its variables are: {}",
                        var_list()
                    ),
                )
            }),
        }
    };
    let find_velocity = |key: &str,
                         n: &Option<String>,
                         stds: &[&str],
                         fallback: &[&str],
                         what: &str|
     -> Result<&netcdf_reader::NcVariable> {
        if let Some(v) = explicit(key, n)? {
            return Ok(v);
        }
        for s in stds {
            if let Some(v) = vars.iter().find(|v| {
                attr_str(v, "standard_name").as_deref() == Some(*s) && v.dimensions.len() == 4
            }) {
                return Ok(v);
            }
        }
        for f in fallback {
            if let Some(v) = by_name(f).filter(|v| v.dimensions.len() == 4) {
                return Ok(v);
            }
        }
        Err(Error::input(
            format!("model.{key}"),
            format!(
                "{label} has no {what} velocity variable (a 4-D variable with standard_name {} or named {}): set model.{key} = \"<variable name>\"; its variables are: {}",
                stds[0],
                fallback.join("/"),
                var_list()
            ),
        ))
    };
    let u = find_velocity(
        "u",
        &names.u,
        &U_STANDARD_NAMES,
        &["u", "uo", "water_u", "U"],
        "x/eastward",
    )?;
    let v = find_velocity(
        "v",
        &names.v,
        &V_STANDARD_NAMES,
        &["v", "vo", "water_v", "V"],
        "y/northward",
    )?;
    // A velocity must be in m/s (CF: "m s-1"); a variable in other units (temperature, cm/s)
    // would give plausible-looking but wrong drift.
    for (key, var) in [("u", u), ("v", v)] {
        if let Some(units) = attr_str(var, "units") {
            let k = units.trim().to_ascii_lowercase().replace(['.', '*'], " ");
            if !matches!(
                k.as_str(),
                "m/s"
                    | "m s-1"
                    | "m s^-1"
                    | "meter second-1"
                    | "meters/second"
                    | "meter/second"
                    | "metre/second"
                    | "metres/second"
                    | "m/sec"
                    | "meters per second"
                    | "m s**-1"
            ) {
                return Err(Error::input(
                    format!("model.{key}"),
                    format!("variable '{}' of {label} has units '{units}', not m/s: name the velocity variable (in m/s) with model.{key}", var.name),
                ));
            }
        }
    }
    if u.dimensions.len() != 4 {
        return Err(Error::input(
            "model.u",
            format!(
                "variable '{}' must have 4 dimensions (time, depth, y, x), it has {}",
                u.name,
                u.dimensions.len()
            ),
        ));
    }
    if v.dimensions != u.dimensions {
        return Err(Error::input(
            "model.v",
            format!(
                "variable '{}' must have the same dimensions as '{}' (time, depth, y, x)",
                v.name, u.name
            ),
        ));
    }
    let dims: Vec<String> = u.dimensions.iter().map(|d| d.name.clone()).collect();
    let u_std = attr_str(u, "standard_name").unwrap_or_default();
    let eastward = u_std.contains("eastward");

    // Coordinate variable of a dimension: explicit name, a 1-D variable named like the dimension,
    // or a 1-D variable along that dimension with the expected axis/standard_name.
    let coord = |key: &str,
                 n: &Option<String>,
                 dim: &str,
                 axis: &str,
                 stds: &[&str]|
     -> Result<&netcdf_reader::NcVariable> {
        if let Some(v) = explicit(key, n)? {
            return Ok(v);
        }
        if let Some(v) = vars.iter().find(|v| v.is_coordinate_variable_for(dim)) {
            return Ok(v);
        }
        if let Some(v) = vars.iter().find(|v| {
            v.dimensions.len() == 1
                && v.dimensions[0].name == dim
                && (attr_str(v, "axis").as_deref() == Some(axis)
                    || attr_str(v, "standard_name").is_some_and(|s| stds.contains(&s.as_str())))
        }) {
            return Ok(v);
        }
        Err(Error::input(
            format!("model.{key}"),
            format!("{label}: no coordinate variable for dimension '{dim}' of '{}' (axis {axis}): set model.{key} = \"<variable name>\"; its variables are: {}", u.name, var_list()),
        ))
    };
    let read_f64 = |var: &netcdf_reader::NcVariable| -> Result<Vec<f64>> {
        let a = nc
            .read_variable_unpacked_masked(&var.name)
            .map_err(|e| io(format!("cannot read variable '{}': {e}", var.name)))?;
        Ok(a.iter().copied().collect())
    };

    // Time.
    let tvar = coord("time", &names.time, &dims[0], "T", &["time"])?;
    let units = attr_str(tvar, "units").ok_or_else(|| {
        Error::input(
            "model.time",
            format!(
                "{label}: time variable '{}' has no 'units' attribute",
                tvar.name
            ),
        )
    })?;
    let (scale, epoch) = parse_cf_time_units(&units).map_err(|e| {
        Error::input(
            "model.time",
            format!("{label}: variable '{}': {e}", tvar.name),
        )
    })?;
    if let Some(cal) = attr_str(tvar, "calendar") {
        let c = cal.to_ascii_lowercase();
        if !["gregorian", "standard", "proleptic_gregorian", ""].contains(&c.as_str()) {
            return Err(Error::input(
                "model.time",
                format!("{label}: calendar '{cal}' is not supported (only the Gregorian calendar)"),
            ));
        }
    }
    let times: Vec<f64> = read_f64(tvar)?.iter().map(|t| epoch + t * scale).collect();

    // Depth (m, positive down).
    let zvar = coord(
        "depth",
        &names.depth,
        &dims[1],
        "Z",
        &["depth", "depth_below_geoid"],
    )?;
    let mut depths = read_f64(zvar)?;
    let zunits = attr_str(zvar, "units")
        .unwrap_or_default()
        .to_ascii_lowercase();
    let zscale = match zunits.as_str() {
        "km" | "kilometer" | "kilometers" | "kilometre" | "kilometres" => 1000.0,
        "cm" => 0.01,
        _ => 1.0,
    };
    let up = attr_str(zvar, "positive").is_some_and(|s| s.eq_ignore_ascii_case("up"))
        || (attr_str(zvar, "positive").is_none()
            && depths.iter().all(|&d| d <= 0.0)
            && depths.iter().any(|&d| d < 0.0));
    for d in depths.iter_mut() {
        *d *= if up { -zscale } else { zscale };
    }

    // Horizontal grid.
    let one_d = |n: &Option<String>| {
        n.clone()
            .filter(|n| by_name(n).is_some_and(|v| v.dimensions.len() == 1))
    };
    let xname = names.x.clone().or_else(|| one_d(&names.lon));
    let yname = names.y.clone().or_else(|| one_d(&names.lat));
    let xvar = coord(
        "x",
        &xname,
        &dims[3],
        "X",
        &["projection_x_coordinate", "longitude", "grid_longitude"],
    )?;
    let yvar = coord(
        "y",
        &yname,
        &dims[2],
        "Y",
        &["projection_y_coordinate", "latitude", "grid_latitude"],
    )?;
    let is_lon = |v: &netcdf_reader::NcVariable| {
        attr_str(v, "standard_name").as_deref() == Some("longitude")
            || attr_str(v, "units").is_some_and(|u| u.to_ascii_lowercase().starts_with("degree"))
    };
    let xs = read_f64(xvar)?;
    let ys = read_f64(yvar)?;
    let (nx, ny) = (u.dimensions[3].size as usize, u.dimensions[2].size as usize);
    if xs.len() != nx || ys.len() != ny {
        return Err(Error::input("model.x", format!("{label}: coordinates '{}' ({}) and '{}' ({}) do not match the grid of '{}' ({nx} x {ny})", xvar.name, xs.len(), yvar.name, ys.len(), u.name)));
    }
    let horizontal = if is_lon(xvar) && xvar.dimensions.len() == 1 {
        Horizontal::LonLat { lon: xs, lat: ys }
    } else {
        let unit_scale = |var: &netcdf_reader::NcVariable| match attr_str(var, "units")
            .unwrap_or_default()
            .to_ascii_lowercase()
            .as_str()
        {
            "km" | "kilometer" | "kilometers" | "kilometre" | "kilometres" => 1000.0,
            "100 km" | "100km" => 100_000.0,
            _ => 1.0,
        };
        let (sx, sy) = (unit_scale(xvar), unit_scale(yvar));
        // 2-D longitude/latitude: explicit, from `coordinates`, or by standard_name on (y, x).
        let coords_attr = attr_str(u, "coordinates").unwrap_or_default();
        let find2d = |key: &str,
                      n: &Option<String>,
                      std: &str|
         -> Result<&netcdf_reader::NcVariable> {
            if let Some(v) = explicit(key, n)? {
                return Ok(v);
            }
            let on_grid = |v: &&netcdf_reader::NcVariable| v.dimensions.len() == 2;
            let std_ok = |v: &&netcdf_reader::NcVariable| {
                attr_str(v, "standard_name").as_deref() == Some(std)
                    || attr_str(v, "units").is_some_and(|u| {
                        u.to_ascii_lowercase()
                            == format!(
                                "degrees_{}",
                                if std == "longitude" { "east" } else { "north" }
                            )
                    })
            };
            coords_attr
                .split_whitespace()
                .filter_map(by_name)
                .find(|v| on_grid(v) && std_ok(v))
                .or_else(|| vars.iter().find(|v| on_grid(v) && std_ok(v)))
                .ok_or_else(|| Error::input(format!("model.{key}"), format!("{label}: projected grid without a 2-D {std}(y, x) variable: set model.{key} = \"<variable name>\"")))
        };
        let lonv = find2d("lon", &names.lon, "longitude")?;
        let latv = find2d("lat", &names.lat, "latitude")?;
        let grid2d = |var: &netcdf_reader::NcVariable| -> Result<Vec<f64>> {
            let d: Vec<&str> = var.dimensions.iter().map(|d| d.name.as_str()).collect();
            let a = read_f64(var)?;
            if d == [dims[2].as_str(), dims[3].as_str()] {
                Ok(a)
            } else if d == [dims[3].as_str(), dims[2].as_str()] {
                Ok((0..ny * nx).map(|k| a[(k % nx) * ny + k / nx]).collect())
            } else {
                Err(Error::input(
                    "model.lon",
                    format!(
                        "{label}: '{}' must have dimensions ({}, {})",
                        var.name, dims[2], dims[3]
                    ),
                ))
            }
        };
        Horizontal::Projected {
            x_m: xs.iter().map(|x| x * sx).collect(),
            y_m: ys.iter().map(|y| y * sy).collect(),
            lon: grid2d(lonv)?,
            lat: grid2d(latv)?,
        }
    };
    let uu = read_f64(u)?;
    let vv = read_f64(v)?;
    let mut model = OceanModel::new(horizontal, depths, times, uu, vv, label)?;
    if eastward && model.kind == GridKind::Projected {
        model.rotate_east_north_to_grid();
    }
    Ok(model)
}

// ---------------------------------------------------------------------------------------------
// Analytic current for tests.

/// An analytic depth-sheared current on a flat plane (grid metres), for tests:
/// speed(z) = `surface_speed` e^(-z / `decay_depth`) + `deep_speed` (m/s), direction (rad from the
/// x axis) phi(z, t) = `phi0` + pi z / `half_turn_depth` + `omega` (t - t0); so the velocity
/// rotates with depth (half a turn every `half_turn_depth` m) and, if `omega` != 0 (rad/s), in time.
/// Valid for depths in [0, `max_depth`] (m) and times in [t0, t1] (UTC s), everywhere in the plane;
/// lon/lat are an equirectangular tangent plane at (`origin_lon`, `origin_lat`) (deg).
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
        }
    }
}

impl CurrentField for ShearedCurrent {
    fn grid_kind(&self) -> GridKind {
        GridKind::Projected
    }
    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t: f64) -> Result<[D; 2]> {
        let z = depth.re();
        if !(0.0..=self.max_depth).contains(&z)
            || !(self.t0..=self.t1).contains(&t)
            || !p[0].re().is_finite()
            || !p[1].re().is_finite()
        {
            return Err(Error::Model(format!(
                "no analytic current at X {:.1} m, Y {:.1} m, depth {z:.1} m, {} (depths 0..{} m, times {} .. {})",
                p[0].re(),
                p[1].re(),
                format_utc(t),
                self.max_depth,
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
    fn deepest_valid_depth(&self, _p: [f64; 2]) -> Result<f64> {
        Ok(self.max_depth)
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ocean_time_units() {
        let (s, e) = parse_cf_time_units("seconds since 1970-01-01 00:00:00").unwrap();
        assert_eq!((s, e), (1.0, 0.0));
        let (s, e) = parse_cf_time_units("days since 2016-02-01T12:00:00Z").unwrap();
        assert_eq!((s, e), (86_400.0, 1_454_328_000.0));
        let (s, e) = parse_cf_time_units("hours since 1950-01-01 00:00:00 +01:00").unwrap();
        assert_eq!(s, 3600.0);
        assert_eq!(e, days_from_civil(1950, 1, 1) as f64 * 86_400.0 - 3600.0);
        assert!(parse_cf_time_units("months since 2000-01-01").is_err());
        assert!(parse_cf_time_units("seconds since 2016-02-30").is_err());
        assert_eq!(parse_utc("2016-02-01T12:00:00Z").unwrap(), 1_454_328_000.0);
        assert_eq!(format_utc(1_454_328_000.0), "2016-02-01T12:00:00Z");
        for d in [-800_000i64, -1, 0, 1, 16_832, 2_000_000] {
            let (y, m, dd) = civil_from_days(d);
            assert_eq!(days_from_civil(y, m, dd), d);
        }
    }

    #[test]
    fn ocean_locate() {
        let a = [0.0, 1.0, 3.0];
        assert_eq!(locate(&a, 0.0), Some(0));
        assert_eq!(locate(&a, 1.0), Some(0));
        assert_eq!(locate(&a, 1.5), Some(1));
        assert_eq!(locate(&a, 3.0), Some(1));
        assert_eq!(locate(&a, 3.1), None);
        assert_eq!(locate(&a, f64::NAN), None);
    }

    #[test]
    fn ocean_arctic20_reads() {
        let bytes = include_bytes!(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../assets/ocean/Arctic20_1to5Feb_2016.nc"
        ));
        let m = OceanModel::from_bytes(bytes, "Arctic20", &VariableNames::default()).unwrap();
        assert_eq!(m.grid_kind(), GridKind::Projected);
        assert_eq!(m.depth_levels().len(), 17);
        assert_eq!(m.time_span().0, 1_454_328_000.0);
        let p = m.lonlat_to_grid([10.637, 68.746]).unwrap();
        let f = m.deepest_valid_depth(p).unwrap();
        assert!(f >= 2000.0, "{f}");
        let w = m.velocity(p, 0.0, m.time_span().0).unwrap();
        assert!(w[0].abs() < 2.0 && w[1].abs() < 2.0);
    }
}
