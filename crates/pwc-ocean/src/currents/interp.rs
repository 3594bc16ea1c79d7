//! Linear interpolation of an [`ZLevelModel`] in time, depth and both horizontal coordinates
//! (the H(b3, t) of the paper's eq. (21)), generic over [`Scalar`] so that the float's
//! Jacobians are exact, and the rest of the [`CurrentField`] contract (deepest valid depth,
//! grid/lon-lat maps, distances, description).
//!
//! Enclosures over boxes (for the rigorous a-posteriori bound, `pwc_core::aposteriori`): with
//! the interval scalar of `pwc_core::interval`, [`CurrentField::velocity`] evaluates every cell
//! the box of positions and depths touches, each on the box restricted to the cell (where the
//! interpolant is one trilinear polynomial, enclosed with outward rounding), and joins them: the
//! hull of every value the interpolant takes over the box, and of its derivatives on every
//! cell. Time is a float (a point) in every evaluation: the interpolation in time is exact.

use super::grid::{axis_at, bisect, frac_index, invert_bilinear_lonlat, locate};
use super::time::format_utc;
use super::{haversine_m, CurrentField, GridKind, ZLevelModel};
use pwc_core::error::{Error, Result};
use pwc_core::system::Scalar;

impl CurrentField for ZLevelModel {
    fn grid_kind(&self) -> GridKind {
        self.kind
    }

    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t: f64) -> Result<[D; 2]> {
        let (pr, zr) = ([p[0].re(), p[1].re()], depth.re());
        let (ix, iy) = match (cells(&self.x, p[0].range()), cells(&self.y, p[1].range())) {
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
        let Some(iz) = cells(&self.depths, depth.range()) else {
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
        let wt = weight(&self.times, it, t);
        if [ix, iy, iz].iter().all(|c| c.0 == c.1) && [p[0], p[1], depth].iter().all(is_point) {
            // A point (floats, dual numbers): its one cell, no restriction, nothing to join.
            return self.cell_velocity(p, depth, [ix.0, iy.0, iz.0], (it, wt), t);
        }
        // Every cell the box of positions and depths touches, on the scalars restricted to it,
        // joined ([`Scalar`]'s `Ranged`).
        let mut out: Option<[D; 2]> = None;
        for kz in iz.0..=iz.1 {
            for ky in iy.0..=iy.1 {
                for kx in ix.0..=ix.1 {
                    let q = [
                        p[0].restrict(self.x[kx], self.x[kx + 1]),
                        p[1].restrict(self.y[ky], self.y[ky + 1]),
                    ];
                    let z = depth.restrict(self.depths[kz], self.depths[kz + 1]);
                    let w = self.cell_velocity(q, z, [kx, ky, kz], (it, wt), t)?;
                    out = Some(match out {
                        None => w,
                        Some(o) => [o[0].join(w[0]), o[1].join(w[1])],
                    });
                }
            }
        }
        Ok(out.expect("at least one cell"))
    }

    fn velocity_profile(
        &self,
        p: [f64; 2],
        depths: &[f64],
        t: f64,
        out: &mut [[f64; 2]],
        has_value: &mut [bool],
    ) {
        has_value.fill(false);
        let (Some(ix), Some(iy), Some(it)) = (
            locate(&self.x, p[0]),
            locate(&self.y, p[1]),
            locate(&self.times, t),
        ) else {
            return;
        };
        let wt = weight(&self.times, it, t);
        let (wx, wy) = (weight(&self.x, ix, p[0]), weight(&self.y, iy, p[1]));
        // The bilinear values (as `cell_velocity` computes them) on the two depth levels around
        // the last depth's cell, kept while the next depths fall in the same cell (the guess
        // scans depths in order); None where a corner has no data.
        let level = |l: usize| {
            let c = self.level_corners(l, [ix, iy], (it, wt));
            (!has_missing(&c)).then(|| [0, 1].map(|k| bilinear(&c, k, wx, wy)))
        };
        let mut around: Option<(usize, [Option<[f64; 2]>; 2])> = None;
        for ((&d, w), ok) in depths.iter().zip(out).zip(has_value) {
            let Some(iz) = bisect(&self.depths, d) else {
                continue;
            };
            let pair = match around {
                Some((k, pair)) if k == iz => pair,
                _ => around.insert((iz, [level(iz), level(iz + 1)])).1,
            };
            if let [Some(a), Some(b)] = pair {
                let wz = weight(&self.depths, iz, d);
                (*w, *ok) = ([0, 1].map(|k| between_levels(a[k], b[k], wz)), true);
            }
        }
    }

    fn interval_exact(&self) -> bool {
        true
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
                let Some([fi, fj]) =
                    invert_bilinear_lonlat(&self.lon2d, &self.lat2d, nx, ny, ll, None)
                else {
                    return Err(Error::Model(format!(
                        "lon {:.4} E, lat {:.4} N is outside the model grid ({})",
                        ll[0], ll[1], self.source
                    )));
                };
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
                GridKind::Projected => {
                    "projected (georeferenced by the 2-D longitude/latitude arrays, not by projection attributes)"
                }
                GridKind::LonLat => "lon/lat",
            },
            self.depths[0],
            self.depths.last().unwrap(),
            format_utc(self.times[0]),
            format_utc(*self.times.last().unwrap())
        )
    }
}

/// True if the scalar stands for one value (floats, dual numbers), not a box.
#[inline(always)]
fn is_point<D: Scalar>(s: &D) -> bool {
    let r = s.range();
    r.0 == r.1
}

/// The first and last cell of `axis` that the range [lo, hi] touches; None outside the axis.
fn cells(axis: &[f64], r: (f64, f64)) -> Option<(usize, usize)> {
    let a = locate(axis, r.0)?;
    Some(if r.1 == r.0 {
        (a, a)
    } else {
        (a, locate(axis, r.1)?)
    })
}

impl ZLevelModel {
    /// The trilinear interpolant of cell `k` = (x, y, depth) at position `p` and `depth` (inside
    /// the cell), the corners interpolated linearly in time with weight `wt` between the model's
    /// times `it` and `it + 1`; an error where a corner has no data (land, below the sea floor).
    fn cell_velocity<D: Scalar>(
        &self,
        p: [D; 2],
        depth: D,
        k: [usize; 3],
        (it, wt): (usize, f64),
        t: f64,
    ) -> Result<[D; 2]> {
        let [ix, iy, iz] = k;
        let (lower, upper) = (
            self.level_corners(iz, [ix, iy], (it, wt)),
            self.level_corners(iz + 1, [ix, iy], (it, wt)),
        );
        if has_missing(&lower) || has_missing(&upper) {
            let pr = [p[0].re(), p[1].re()];
            let zr = depth.re();
            let floor = self.deepest_valid_depth(pr).ok();
            let why = match floor {
                Some(f) if zr > f => {
                    format!("below the seafloor (deepest valid depth here {f} m)")
                }
                None => "on land".to_string(),
                _ => "on land or below the seafloor at a neighbouring grid node".to_string(),
            };
            return Err(self.no_data(pr, zr, t, &why));
        }
        let (wx, wy) = (weight(&self.x, ix, p[0]), weight(&self.y, iy, p[1]));
        let wz = weight(&self.depths, iz, depth);
        if [p[0], p[1], depth].iter().all(is_point) {
            return Ok([0, 1].map(|k| {
                between_levels(bilinear(&lower, k, wx, wy), bilinear(&upper, k, wx, wy), wz)
            }));
        }
        Ok([0, 1].map(|k| {
            let c: [f64; 8] = std::array::from_fn(|i| [lower, upper][i / 4][i % 4][k]);
            trilinear_over_box(&c, wx, wy, wz)
        }))
    }

    /// The 4 corners (index dy * 2 + dx) of horizontal cell (ix, iy) on depth level `level`,
    /// each interpolated linearly in time with weight `wt` between the model's times `it` and
    /// `it + 1` (f64); NaN where a corner has no data (a NaN stays NaN through the interpolation).
    #[inline(always)]
    fn level_corners(
        &self,
        level: usize,
        [ix, iy]: [usize; 2],
        (it, wt): (usize, f64),
    ) -> [[f64; 2]; 4] {
        let (_, nz, ny, nx) = self.nodes();
        let (at, bt) = (it * nz * ny * nx, (it + 1) * nz * ny * nx);
        let mut c = [[0.0; 2]; 4];
        for dy in 0..2 {
            let row = (level * ny + iy + dy) * nx + ix;
            for dx in 0..2 {
                let (a, b) = (self.uv[at + row + dx], self.uv[bt + row + dx]);
                c[dy * 2 + dx] = [(1.0 - wt) * a[0] + wt * b[0], (1.0 - wt) * a[1] + wt * b[1]];
            }
        }
        c
    }
}

/// True if a corner value is missing (NaN).
#[inline(always)]
fn has_missing(c: &[[f64; 2]; 4]) -> bool {
    c.iter()
        .fold(false, |m, w| m | w[0].is_nan() | w[1].is_nan())
}

/// The weight of `p` in cell `i` of `axis`: 0 at axis[i], 1 at axis[i + 1].
#[inline(always)]
fn weight<D: Scalar>(axis: &[f64], i: usize, p: D) -> D {
    (p - axis[i]) / (axis[i + 1] - axis[i])
}

/// The bilinear interpolant of component `k` of the corner values `c` of one depth level (index
/// y * 2 + x) at the cell weights (wx, wy) in [0, 1]: linear in x first, then in y. With
/// [`between_levels`] the trilinear interpolant: the float model's own arithmetic, for floats
/// and dual numbers (for boxes: [`trilinear_over_box`]).
#[inline(always)]
fn bilinear<D: Scalar>(c: &[[f64; 2]; 4], k: usize, wx: D, wy: D) -> D {
    let lerp = |a: f64, b: f64| (wx * (b - a)) + a;
    lerp(c[0][k], c[1][k]) * (D::from(1.0) - wy) + lerp(c[2][k], c[3][k]) * wy
}

/// Linear interpolation between the values `lower` and `upper` of two depth levels at the depth
/// weight `wz` in [0, 1].
#[inline(always)]
fn between_levels<D: Scalar>(lower: D, upper: D, wz: D) -> D {
    lower * (D::from(1.0) - wz) + upper * wz
}

/// The same real function as [`bilinear`] and [`between_levels`] (its float constants, the differences b - a of
/// each `lerp`, kept), written as the polynomial
///   z0 + wz (zs1 - z0),  zs = c0 + wx a1 + wy (dy + wx dxy) on each depth level,
/// whose other coefficients (real differences of corners and of those constants) are enclosed
/// as interval constants: each weight multiplies differences of the data, not the data, so over
/// a box of weights the interval evaluation overestimates by the box times the field's second
/// differences (small for smooth currents) rather than by the box times the speed itself, as
/// the nested form does. For boxes (interval scalars whose range is not a point).
fn trilinear_over_box<D: Scalar>(c: &[f64; 8], wx: D, wy: D, wz: D) -> D {
    // Level at corner offset b: the float a1 = c1 - c0 of the lerp, and the reals
    // dy = c2 - c0 and dxy = (c3 - c2)_float - a1, enclosed.
    let level = |b: usize| -> (f64, D, D) {
        let a1 = c[b + 1] - c[b];
        let a2 = c[b + 3] - c[b + 2];
        (a1, D::from(c[b + 2]) - c[b], D::from(a2) - a1)
    };
    let (a1, dy, dxy) = level(0);
    let (b1, ey, exy) = level(4);
    let z0 = wx * a1 + wy * (wx * dxy + dy) + c[0];
    let step =
        wx * (D::from(b1) - a1) + wy * (wx * (exy - dxy) + (ey - dy)) + (D::from(c[4]) - c[0]);
    z0 + wz * step
}
