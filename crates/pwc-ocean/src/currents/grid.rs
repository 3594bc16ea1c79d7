//! The gridded model [`ZLevelModel`] and its horizontal geometry (paper Section IV.B: the grid
//! on which H(b3, t) of eq. (21) is given): the 1-D axes and the cell search on them, the 2-D
//! longitude/latitude arrays of a projected grid, the map from grid metres to lon/lat
//! (bilinear) and back (Newton's method on the bilinear map, [`invert_bilinear_lonlat`]), and
//! the directions of the grid axes (for rotating velocities between grid and east/north).

use super::time::format_utc;
use super::{GridKind, EARTH_RADIUS_M};
use pwc_core::error::{Error, Result};

/// Horizontal grid of an [`ZLevelModel`] built from arrays.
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
pub struct ZLevelModel {
    pub(super) kind: GridKind,
    /// Grid x axis (m on projected grids, deg longitude on lon/lat grids), increasing.
    pub(super) x: Vec<f64>,
    /// Grid y axis (m or deg latitude), increasing.
    pub(super) y: Vec<f64>,
    /// Node longitudes/latitudes (deg), (ny, nx) row-major, projected grids only.
    pub(super) lon2d: Vec<f64>,
    pub(super) lat2d: Vec<f64>,
    /// Depth levels (m, positive down, increasing).
    pub(super) depths: Vec<f64>,
    /// Times (UTC s since 1970, increasing).
    pub(super) times: Vec<f64>,
    /// (u, v) in m/s at (time, depth, y, x), row-major; NaN where missing.
    /// Shared, so that clones of the model (one per float, per thread) are cheap.
    pub(super) uv: std::sync::Arc<Vec<[f64; 2]>>,
    /// Per horizontal node: index of the deepest level valid at all times with all levels above
    /// it valid; -1 if the surface has no data (land).
    pub(super) kmax: Vec<i32>,
    /// Where the data came from.
    pub(super) source: String,
}

pub(super) fn is_increasing(a: &[f64]) -> bool {
    a.windows(2).all(|w| w[1] > w[0]) && a.iter().all(|v| v.is_finite())
}
pub(super) fn is_decreasing(a: &[f64]) -> bool {
    a.windows(2).all(|w| w[1] < w[0]) && a.iter().all(|v| v.is_finite())
}

/// Cell index i with axis[i] <= p <= axis[i+1], preferring the lower cell at a node; None outside.
/// (`axis` increasing, at least 2 nodes.) The cell is guessed from a uniform spacing, which finds
/// it at once on the evenly spaced axes of gridded files (x, y, time), and checked (it or a
/// neighbour); otherwise (uneven axes such as depth levels) found by bisection. Both give the
/// same cell: the one with axis[i] < p <= axis[i+1] (i = 0 for p = axis[0]).
#[inline]
pub(super) fn locate(axis: &[f64], p: f64) -> Option<usize> {
    let n = axis.len();
    let (first, last) = (axis[0], axis[n - 1]);
    if !(p >= first && p <= last) {
        return None;
    }
    let fits = |i: usize| (i == 0 || axis[i] < p) && p <= axis[i + 1];
    // In [0, n - 2]: p is finite and inside the axis (a NaN guess casts to 0).
    let guess = (((p - first) / (last - first) * (n - 1) as f64) as usize).min(n - 2);
    for i in [guess, guess + 1, guess.wrapping_sub(1)] {
        if i <= n - 2 && fits(i) {
            return Some(i);
        }
    }
    bisect(axis, p)
}

/// The cell of [`locate`] by bisection alone: for uneven axes (depth levels), where the guess
/// from an even spacing misses.
#[inline]
pub(super) fn bisect(axis: &[f64], p: f64) -> Option<usize> {
    let n = axis.len();
    if !(p >= axis[0] && p <= axis[n - 1]) {
        return None;
    }
    Some(
        axis.partition_point(|&a| a < p)
            .saturating_sub(1)
            .min(n - 2),
    )
}

/// Fractional index of p on a monotonic increasing axis, extrapolating linearly outside.
pub(super) fn frac_index(axis: &[f64], p: f64) -> f64 {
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
pub(super) fn axis_at(axis: &[f64], f: f64) -> f64 {
    let n = axis.len();
    let i = (f.floor().max(0.0) as usize).min(n - 2);
    axis[i] + (f - i as f64) * (axis[i + 1] - axis[i])
}

pub(super) fn wrap180(d: f64) -> f64 {
    (d + 180.0).rem_euclid(360.0) - 180.0
}

impl ZLevelModel {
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
        Ok(ZLevelModel {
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

    pub(super) fn nodes(&self) -> (usize, usize, usize, usize) {
        (
            self.times.len(),
            self.depths.len(),
            self.y.len(),
            self.x.len(),
        )
    }

    /// A readable position for messages: lon/lat (deg) and, on projected grids, X/Y (km).
    pub(super) fn where_str(&self, p: [f64; 2]) -> String {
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

    pub(super) fn bilinear_lonlat(&self, fi: f64, fj: f64) -> [f64; 2] {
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
    pub(super) fn rotate_east_north_to_grid(&mut self) {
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

    pub(super) fn no_data(&self, p: [f64; 2], depth: f64, t: f64, why: &str) -> Error {
        Error::Model(format!(
            "no ocean current at {}, depth {:.1} m, {}: {why} ({})",
            self.where_str(p),
            depth,
            format_utc(t),
            self.source
        ))
    }
}

/// Fractional node index (i along x, j along y) of the point `ll` = (lon, lat) (deg) on a grid
/// whose nodes have longitudes `lon2d` and latitudes `lat2d` (deg, (ny, nx) row-major): the
/// nearest node (or node `start`), then Newton's method on the bilinear map. None outside the grid or if Newton
/// does not converge.
pub(super) fn invert_bilinear_lonlat(
    lon2d: &[f64],
    lat2d: &[f64],
    nx: usize,
    ny: usize,
    ll: [f64; 2],
    start: Option<usize>,
) -> Option<[f64; 2]> {
    let coslat = ll[1].to_radians().cos().max(1e-6);
    // Nearest node (or the given start node).
    let mut best = (f64::INFINITY, start.unwrap_or(0));
    for k in 0..if start.is_some() { 0 } else { nx * ny } {
        let d = (wrap180(lon2d[k] - ll[0]) * coslat).powi(2) + (lat2d[k] - ll[1]).powi(2);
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
        let lo = |kk: usize| ll[0] + wrap180(lon2d[kk] - ll[0]);
        let la = &lat2d;
        let (a00, a10, a01, a11) = (lo(k), lo(k + 1), lo(k + nx), lo(k + nx + 1));
        let (b00, b10, b01, b11) = (la[k], la[k + 1], la[k + nx], la[k + nx + 1]);
        let lon = (1.0 - r) * ((1.0 - s) * a00 + s * a10) + r * ((1.0 - s) * a01 + s * a11);
        let lat = (1.0 - r) * ((1.0 - s) * b00 + s * b10) + r * ((1.0 - s) * b01 + s * b11);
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
    let inside =
        fi >= -tol && fj >= -tol && fi <= (nx - 1) as f64 + tol && fj <= (ny - 1) as f64 + tol;
    (converged && inside).then_some([fi, fj])
}

/// Nodes of a 2-D lon/lat grid binned on a regular lon/lat raster, for a near node of any
/// point in O(1) (the start of [`invert_bilinear_lonlat`] on large curvilinear grids).
#[derive(Debug, Clone)]
pub(super) struct NodeBins {
    lon0: f64,
    lat0: f64,
    dlon: f64,
    dlat: f64,
    nb: [usize; 2],
    bins: Vec<Vec<u32>>,
}

impl NodeBins {
    /// Bins the nodes (lon, lat in deg, finite).
    pub fn new(lon: &[f64], lat: &[f64]) -> Self {
        let (mut a, mut b) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for (&x, &y) in lon.iter().zip(lat) {
            a = [a[0].min(x), a[1].min(y)];
            b = [b[0].max(x), b[1].max(y)];
        }
        let side = ((lon.len() as f64).sqrt().ceil() as usize).max(1);
        let nb = [side, side];
        let dlon = ((b[0] - a[0]) / side as f64).max(1e-9);
        let dlat = ((b[1] - a[1]) / side as f64).max(1e-9);
        let mut bins = vec![Vec::new(); side * side];
        let mut me = NodeBins {
            lon0: a[0],
            lat0: a[1],
            dlon,
            dlat,
            nb,
            bins: vec![],
        };
        for (k, (&x, &y)) in lon.iter().zip(lat).enumerate() {
            let [i, j] = me.bin(x, y);
            bins[j * side + i].push(k as u32);
        }
        me.bins = bins;
        me
    }

    fn bin(&self, lon: f64, lat: f64) -> [usize; 2] {
        let f = |x: f64, x0: f64, d: f64, n: usize| {
            (((x - x0) / d).floor().max(0.0) as usize).min(n - 1)
        };
        [
            f(lon, self.lon0, self.dlon, self.nb[0]),
            f(lat, self.lat0, self.dlat, self.nb[1]),
        ]
    }

    /// A node near (lon, lat): the nearest among the nodes of the first non-empty ring of bins
    /// around its bin and the ring after it.
    pub fn near(&self, lon: &[f64], lat: &[f64], p: [f64; 2]) -> usize {
        let [bi, bj] = self.bin(p[0], p[1]);
        let coslat = p[1].to_radians().cos().max(1e-6);
        let mut best = (f64::INFINITY, 0usize);
        let mut found_at = None;
        for r in 0..self.nb[0].max(self.nb[1]) {
            if found_at.is_some_and(|f| r > f + 1) {
                break;
            }
            let (j0, j1) = (bj.saturating_sub(r), (bj + r).min(self.nb[1] - 1));
            let (i0, i1) = (bi.saturating_sub(r), (bi + r).min(self.nb[0] - 1));
            for j in j0..=j1 {
                for i in i0..=i1 {
                    if j != j0 && j != j1 && i != i0 && i != i1 {
                        continue;
                    }
                    for &k in &self.bins[j * self.nb[0] + i] {
                        let k = k as usize;
                        let d = (wrap180(lon[k] - p[0]) * coslat).powi(2) + (lat[k] - p[1]).powi(2);
                        if d < best.0 {
                            best = (d, k);
                            found_at.get_or_insert(r);
                        }
                    }
                }
            }
        }
        best.1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn locate_finds_the_cell_bisection_finds() {
        let bisect = |axis: &[f64], p: f64| {
            let n = axis.len();
            let below = axis.iter().filter(|&&a| a < p).count();
            (p >= axis[0] && p <= axis[n - 1]).then(|| below.saturating_sub(1).min(n - 2))
        };
        let even: Vec<f64> = (0..91).map(|i| -1.8e6 + 2e4 * i as f64).collect();
        let levels = [
            0.0, 3.0, 10.0, 15.0, 25.0, 50.0, 100.0, 500.0, 1000.0, 3000.0,
        ];
        for axis in [&even[..], &levels[..], &[1.0, 2.0][..]] {
            let (lo, hi) = (axis[0], axis[axis.len() - 1]);
            let mut probes: Vec<f64> = axis.to_vec();
            probes.extend(axis.windows(2).map(|w| 0.5 * (w[0] + w[1])));
            probes.extend(axis.iter().map(|&a| a + 1e-9 * (hi - lo)));
            probes.extend((0..=1000).map(|k| lo - 0.1 + (hi - lo + 0.2) * k as f64 / 1000.0));
            for p in probes {
                assert_eq!(locate(axis, p), bisect(axis, p), "{p}");
                assert_eq!(super::bisect(axis, p), bisect(axis, p), "{p}");
            }
        }
    }
}
