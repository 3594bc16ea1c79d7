//! [`RomsModel`]: ROMS/CROCO native currents on a staggered Arakawa C-grid with terrain-following
//! s-levels, interpolated for the float's H(b3, t) of the paper's eq. (21).
//!
//! Geometry. Positions are (lon, lat) in degrees ([`GridKind::LonLat`]); velocities come out
//! east/north (m/s). Only `lon_rho`/`lat_rho` locate the grid: a point's fractional rho index
//! (i along xi, j along eta) comes from Newton's method on the bilinear map of those arrays.
//! u\[j, i\] sits between rho (j, i) and (j, i+1), v\[j, i\] between rho (j, i) and (j+1, i), so
//! u is interpolated bilinearly at (j, i - 1/2) on its own points and v at (j - 1/2, i) on
//! its own, which at a rho point is the C-grid average u_rho = (u\[j,i-1\] + u\[j,i\]) / 2
//! (`lon_u`, `lat_u`, `lon_v`, `lat_v` are never read: some files, Nordic-4km among them, lost
//! them to packing). The grid-axis components are rotated by `angle` (rad, the angle between
//! the xi axis and east, interpolated as cos and sin at the point):
//! east = u cos a - v sin a, north = u sin a + v cos a.
//!
//! Vertical. At the point, h (m) and zeta (m, linear in time) are interpolated bilinearly on
//! the rho grid and give the water column's s-level heights z_k (m, positive up, CF
//! `ocean_s_coordinate_g1` / `_g2`):
//! - Vtransform 1: z0 = hc s_k + (h - hc) C_k, z_k = z0 + zeta (1 + z0 / h);
//! - Vtransform 2: z0 = (hc s_k + h C_k) / (hc + h), z_k = zeta + (zeta + h) z0.
//!
//! A depth d (m, positive down, below the moving surface zeta) is the height z = zeta - d; its
//! fractional level between the two s-levels around it is the vertical coordinate of u and v.
//! Above the top s-level the top value is used, between the bottom s-level and the sea floor
//! the bottom one; below the sea floor (d > h + zeta) there is no data.
//!
//! Land. Velocity points with mask_u / mask_v <= 0.5 hold 0 (the C-grid's closed faces: the
//! stored values there are packing offsets, not data); a point whose bilinear mask_rho is
//! below 0.5 is on land and has no current.

use super::grid::{invert_bilinear_lonlat, wrap180, NodeBins};
use super::time::format_utc;
use super::{haversine_m, CurrentField, GridKind};
use pwc_core::error::{Error, Result};
use pwc_core::system::Scalar;
use std::sync::Arc;

/// The s-coordinate of a ROMS file: the transform, s_rho and Cs_r per level (bottom first),
/// and the critical depth hc (m).
#[derive(Debug, Clone, PartialEq)]
pub struct SLevels {
    /// 1 (ROMS original) or 2 (ROMS UCLA / CROCO new).
    pub vtransform: u8,
    /// s at rho levels, in (-1, 0), increasing (bottom to top).
    pub s: Vec<f64>,
    /// Stretching C(s) at rho levels, in [-1, 0].
    pub c: Vec<f64>,
    /// Critical depth hc (m).
    pub hc: f64,
}

impl SLevels {
    /// Height (m, positive up) of level k in a column of depth `h` (m) and surface `zeta` (m).
    #[inline]
    pub fn z<D: Scalar>(&self, k: usize, h: D, zeta: D) -> D {
        let (s, c, hc) = (self.s[k], self.c[k], self.hc);
        if self.vtransform == 1 {
            let z0 = h * c + hc * s - hc * c;
            z0 + zeta * (z0 / h + 1.0)
        } else {
            let z0 = (h * c + hc * s) / (h + hc);
            zeta + (zeta + h) * z0
        }
    }
}

/// One staggered velocity component on its own points: values (m/s) on (time, level, eta, xi)
/// row-major, 0 on land faces, and the offset (eta, xi) of its points in rho indices.
#[derive(Debug, Clone)]
pub(super) struct Staggered {
    pub data: Arc<Vec<f32>>,
    pub ny: usize,
    pub nx: usize,
    pub offset: [f64; 2],
}

/// ROMS/CROCO native currents (see the module doc).
#[derive(Debug, Clone)]
pub struct RomsModel {
    pub(super) source: String,
    /// rho grid size (eta, xi).
    pub(super) ny: usize,
    pub(super) nx: usize,
    /// rho longitudes / latitudes (deg), (eta, xi) row-major.
    pub(super) lon: Vec<f64>,
    pub(super) lat: Vec<f64>,
    pub(super) bins: NodeBins,
    /// Bathymetry h (m, positive down) at rho points.
    pub(super) h: Vec<f64>,
    /// mask_rho (1 water, 0 land).
    pub(super) mask: Vec<f64>,
    /// cos and sin of `angle` at rho points.
    pub(super) cos_a: Vec<f64>,
    pub(super) sin_a: Vec<f64>,
    pub(super) levels: SLevels,
    /// Times (UTC s since 1970, increasing).
    pub(super) times: Vec<f64>,
    /// zeta (m) on (time, eta, xi).
    pub(super) zeta: Arc<Vec<f32>>,
    pub(super) u: Staggered,
    pub(super) v: Staggered,
}

/// A fractional index split into cell and weight: cell in [0, n-2], any weight.
#[inline]
fn cell(f: f64, n: usize) -> usize {
    (f.floor().max(0.0) as usize).min(n.saturating_sub(2))
}

/// Bilinear interpolation of a (ny, nx) field at fractional index (fj, fi) (D for derivatives).
#[inline]
fn bilinear<D: Scalar>(a: &[f64], nx: usize, ny: usize, fj: D, fi: D) -> D {
    let (j, i) = (cell(fj.re(), ny), cell(fi.re(), nx));
    let (wy, wx) = (fj - j as f64, fi - i as f64);
    let k = j * nx + i;
    let y0 = wx * (a[k + 1] - a[k]) + a[k];
    let y1 = wx * (a[k + nx + 1] - a[k + nx]) + a[k + nx];
    (y1 - y0) * wy + y0
}

/// As [`bilinear`] on a time slice of an f32 field.
#[inline]
fn bilinear32<D: Scalar>(a: &[f32], nx: usize, ny: usize, fj: D, fi: D) -> D {
    let (j, i) = (cell(fj.re(), ny), cell(fi.re(), nx));
    let (wy, wx) = (fj - j as f64, fi - i as f64);
    let k = j * nx + i;
    let g = |m: usize| f64::from(a[m]);
    let y0 = wx * (g(k + 1) - g(k)) + g(k);
    let y1 = wx * (g(k + nx + 1) - g(k + nx)) + g(k + nx);
    (y1 - y0) * wy + y0
}

impl Staggered {
    /// Value (m/s) at fractional level `fk` and rho index (fj, fi), linear in time between
    /// records `it` and `it + 1` with weight `wt`; None outside its points.
    fn at<D: Scalar>(&self, nz: usize, it: usize, wt: f64, fk: D, fj: D, fi: D) -> Option<D> {
        let (gj, gi) = (fj - self.offset[0], fi - self.offset[1]);
        let tol = 1e-9;
        let inside = |g: f64, n: usize| g >= -tol && g <= (n - 1) as f64 + tol;
        if !(inside(gj.re(), self.ny) && inside(gi.re(), self.nx)) {
            return None;
        }
        let k = cell(fk.re(), nz);
        let wk = fk - k as f64;
        let plane = self.ny * self.nx;
        let mut out = D::from(0.0);
        for (dt, w_t) in [(0usize, 1.0 - wt), (1, wt)] {
            if w_t == 0.0 {
                continue;
            }
            let base = ((it + dt) * nz + k) * plane;
            let lo = bilinear32(&self.data[base..base + plane], self.nx, self.ny, gj, gi);
            let hi = bilinear32(
                &self.data[base + plane..base + 2 * plane],
                self.nx,
                self.ny,
                gj,
                gi,
            );
            out += ((hi - lo) * wk + lo) * w_t;
        }
        Some(out)
    }
}

impl RomsModel {
    /// The source label and grid size, for messages.
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Times (UTC s since 1970).
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The s-coordinate.
    pub fn s_levels(&self) -> &SLevels {
        &self.levels
    }

    /// Fractional rho index [fi (xi), fj (eta)] of (lon, lat) (deg); an error outside the grid.
    pub fn rho_index(&self, ll: [f64; 2]) -> Result<[f64; 2]> {
        let start = self.bins.near(&self.lon, &self.lat, ll);
        invert_bilinear_lonlat(&self.lon, &self.lat, self.nx, self.ny, ll, Some(start))
            .or_else(|| invert_bilinear_lonlat(&self.lon, &self.lat, self.nx, self.ny, ll, None))
            .ok_or_else(|| {
                Error::Model(format!(
                    "lon {:.4} E, lat {:.4} N is outside the model grid ({})",
                    ll[0], ll[1], self.source
                ))
            })
    }

    /// d(fi, fj)/d(lon, lat) at fractional rho index (fi, fj): the inverse Jacobian of the
    /// bilinear lon/lat map.
    fn index_jacobian(&self, fi: f64, fj: f64) -> [[f64; 2]; 2] {
        let (nx, ny) = (self.nx, self.ny);
        let (i, j) = (cell(fi, nx), cell(fj, ny));
        let (s, r) = (fi - i as f64, fj - j as f64);
        let k = j * nx + i;
        let l0 = self.lon[k];
        let lo = |m: usize| l0 + wrap180(self.lon[m] - l0);
        let la = &self.lat;
        let a = [
            (1.0 - r) * (lo(k + 1) - l0) + r * (lo(k + nx + 1) - lo(k + nx)),
            (1.0 - s) * (lo(k + nx) - l0) + s * (lo(k + nx + 1) - lo(k + 1)),
        ];
        let b = [
            (1.0 - r) * (la[k + 1] - la[k]) + r * (la[k + nx + 1] - la[k + nx]),
            (1.0 - s) * (la[k + nx] - la[k]) + s * (la[k + nx + 1] - la[k + 1]),
        ];
        let det = a[0] * b[1] - a[1] * b[0];
        [[b[1] / det, -a[1] / det], [-b[0] / det, a[0] / det]]
    }

    /// Record `it` and weight of t (UTC s) in the time axis; None outside it.
    fn time_cell(&self, t: f64) -> Option<(usize, f64)> {
        let n = self.times.len();
        if !(t >= self.times[0] && t <= self.times[n - 1]) {
            return None;
        }
        if n == 1 {
            return Some((0, 0.0));
        }
        let it = self
            .times
            .partition_point(|&a| a < t)
            .saturating_sub(1)
            .min(n - 2);
        Some((
            it,
            (t - self.times[it]) / (self.times[it + 1] - self.times[it]),
        ))
    }

    /// zeta (m) at fractional rho index (fj, fi), linear in time.
    fn zeta_at<D: Scalar>(&self, it: usize, wt: f64, fj: D, fi: D) -> D {
        let plane = self.ny * self.nx;
        let z0 = bilinear32(
            &self.zeta[it * plane..(it + 1) * plane],
            self.nx,
            self.ny,
            fj,
            fi,
        );
        if wt == 0.0 {
            return z0;
        }
        let z1 = bilinear32(
            &self.zeta[(it + 1) * plane..(it + 2) * plane],
            self.nx,
            self.ny,
            fj,
            fi,
        );
        (z1 - z0) * wt + z0
    }

    /// Heights (m, positive up) of the s-levels (bottom first) at (lon, lat) (deg) and time t
    /// (UTC s): the formula of the module doc with h and zeta interpolated there.
    pub fn level_heights_m(&self, ll: [f64; 2], t: f64) -> Result<Vec<f64>> {
        let [fi, fj] = self.rho_index(ll)?;
        let (it, wt) = self
            .time_cell(t)
            .ok_or_else(|| self.no_data(ll, 0.0, t, "outside the model's time span"))?;
        let h = bilinear(&self.h, self.nx, self.ny, fj, fi);
        let zeta = self.zeta_at(it, wt, fj, fi);
        Ok((0..self.levels.s.len())
            .map(|k| self.levels.z(k, h, zeta))
            .collect())
    }

    fn no_data(&self, ll: [f64; 2], depth: f64, t: f64, why: &str) -> Error {
        Error::Model(format!(
            "no ocean current at lon {:.4} E, lat {:.4} N, depth {depth:.1} m, {}: {why} ({})",
            ll[0],
            ll[1],
            format_utc(t),
            self.source
        ))
    }

    /// Fractional level of depth `depth` (m below the surface) in the column (h, zeta) (m).
    fn level_of_depth<D: Scalar>(&self, h: D, zeta: D, depth: D) -> Option<D> {
        let n = self.levels.s.len();
        let z = zeta - depth;
        if depth.re() < -1e-9 || z.re() < -h.re() - 1e-9 {
            return None;
        }
        let top = self.levels.z(n - 1, h, zeta);
        if z.re() >= top.re() {
            return Some(D::from((n - 1) as f64));
        }
        let mut below = self.levels.z(0, h, zeta);
        if z.re() <= below.re() {
            return Some(D::from(0.0));
        }
        for k in 0..n - 1 {
            let above = self.levels.z(k + 1, h, zeta);
            if z.re() <= above.re() {
                return Some((z - below) / (above - below) + k as f64);
            }
            below = above;
        }
        Some(D::from((n - 1) as f64))
    }

    /// The bilinear mask_rho at fractional rho index (fi, fj).
    fn mask_at(&self, fi: f64, fj: f64) -> f64 {
        bilinear(&self.mask, self.nx, self.ny, fj, fi)
    }
}

impl CurrentField for RomsModel {
    fn grid_kind(&self) -> GridKind {
        GridKind::LonLat
    }

    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t: f64) -> Result<[D; 2]> {
        let ll = [p[0].re(), p[1].re()];
        let [fi, fj] = self
            .rho_index(ll)
            .map_err(|_| self.no_data(ll, depth.re(), t, "outside the model grid"))?;
        let Some((it, wt)) = self.time_cell(t) else {
            return Err(self.no_data(
                ll,
                depth.re(),
                t,
                &format!(
                    "outside the model's time span {} .. {}",
                    format_utc(self.times[0]),
                    format_utc(*self.times.last().unwrap())
                ),
            ));
        };
        if self.mask_at(fi, fj) < 0.5 {
            return Err(self.no_data(ll, depth.re(), t, "on land (mask_rho)"));
        }
        // Fractional indices carrying the position's derivatives.
        let jac = self.index_jacobian(fi, fj);
        let (dlon, dlat) = (p[0] - ll[0], p[1] - ll[1]);
        let fi_d = dlon * jac[0][0] + dlat * jac[0][1] + fi;
        let fj_d = dlon * jac[1][0] + dlat * jac[1][1] + fj;
        let h = bilinear(&self.h, self.nx, self.ny, fj_d, fi_d);
        let zeta = self.zeta_at(it, wt, fj_d, fi_d);
        let Some(fk) = self.level_of_depth(h, zeta, depth) else {
            let why = if depth.re() < 0.0 {
                "above the sea surface (depths are positive down)".to_string()
            } else {
                format!(
                    "below the sea floor (water depth here {:.1} m)",
                    (h + zeta).re()
                )
            };
            return Err(self.no_data(ll, depth.re(), t, &why));
        };
        let nz = self.levels.s.len();
        let (Some(u), Some(v)) = (
            self.u.at(nz, it, wt, fk, fj_d, fi_d),
            self.v.at(nz, it, wt, fk, fj_d, fi_d),
        ) else {
            return Err(self.no_data(
                ll,
                depth.re(),
                t,
                "outside the model grid (at its edge, beyond the last velocity points)",
            ));
        };
        let c = bilinear(&self.cos_a, self.nx, self.ny, fj_d, fi_d);
        let s = bilinear(&self.sin_a, self.nx, self.ny, fj_d, fi_d);
        Ok([u * c - v * s, u * s + v * c])
    }

    fn deepest_valid_depth(&self, p: [f64; 2]) -> Result<f64> {
        let [fi, fj] = self.rho_index(p)?;
        if self.mask_at(fi, fj) < 0.5 {
            return Err(Error::Model(format!(
                "lon {:.4} E, lat {:.4} N is on land: no ocean current ({})",
                p[0], p[1], self.source
            )));
        }
        let h = bilinear(&self.h, self.nx, self.ny, fj, fi);
        let zmin = (0..self.times.len())
            .map(|it| self.zeta_at(it, 0.0, fj, fi))
            .fold(f64::INFINITY, f64::min);
        Ok(h + zmin)
    }

    fn sea_floor_depth_m(&self, p: [f64; 2]) -> Result<f64> {
        let [fi, fj] = self.rho_index(p)?;
        Ok(bilinear(&self.h, self.nx, self.ny, fj, fi))
    }

    fn is_land(&self, p: [f64; 2]) -> Result<bool> {
        let [fi, fj] = self.rho_index(p)?;
        Ok(self.mask_at(fi, fj) < 0.5)
    }

    /// The surface, the s-level depths of the deepest water column at zeta = 0 (m), and its
    /// sea floor: the depths the planner chooses among.
    fn depth_levels(&self) -> Vec<f64> {
        let hmax = self
            .h
            .iter()
            .zip(&self.mask)
            .filter(|(_, &m)| m > 0.5)
            .map(|(&h, _)| h)
            .fold(0.0, f64::max);
        let mut d: Vec<f64> = (0..self.levels.s.len())
            .rev()
            .map(|k| -self.levels.z(k, hmax, 0.0))
            .collect();
        d.insert(0, 0.0);
        d.push(hmax);
        d.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
        d
    }

    fn time_span(&self) -> (f64, f64) {
        (self.times[0], *self.times.last().unwrap())
    }

    fn grid_to_lonlat(&self, p: [f64; 2]) -> Result<[f64; 2]> {
        Ok(p)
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
        self.rho_index(ll)?;
        Ok(ll)
    }

    fn distance_m(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        haversine_m(a, b)
    }

    fn describe(&self) -> String {
        format!(
            "{}: ROMS C-grid {} x {} rho points (georeferenced by lon_rho/lat_rho), {} s-levels (Vtransform {}, hc {} m), {} times {} .. {}",
            self.source,
            self.nx,
            self.ny,
            self.levels.s.len(),
            self.levels.vtransform,
            self.levels.hc,
            self.times.len(),
            format_utc(self.times[0]),
            format_utc(*self.times.last().unwrap())
        )
    }
}
