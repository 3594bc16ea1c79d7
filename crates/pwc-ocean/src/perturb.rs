//! Generated forecast errors: a [`CurrentField`] wrapper that adds a seeded, spatially and
//! temporally correlated random velocity perturbation to a nominal field (the float's ensemble
//! members of issue 12; the float model is the paper's eq. (22) over the perturbed field).
//!
//! The forecast-error model: each horizontal component is an independent stationary Gaussian
//! random field with zero mean, standard deviation `std_m_s` and the separable Gaussian
//! covariance
//!
//!   E[u'(x, z, t) u'(x + r, z + h, t + s)] = std^2 exp(-|r|^2 / (2 L^2) - h^2 / (2 Lz^2) - s^2 / (2 tau^2)),
//!
//! with horizontal correlation length L (`length_m`), vertical Lz (`depth_m`) and correlation
//! time tau (`time_s`). It is sampled by random Fourier features (Rahimi and Recht; the spectral
//! representation of Bochner's theorem):
//!
//!   u'(x, z, t) = std sqrt(2 / K) sum_k cos(k_k . x + m_k z + w_k t + phi_k)
//!
//! with wave vectors k_k ~ N(0, I / L^2) (1/m), m_k ~ N(0, 1 / Lz^2), frequencies
//! w_k ~ N(0, 1 / tau^2) (rad/s) and phases phi_k ~ U(0, 2 pi), K modes per component (the
//! covariance is exact as K grows; 64 by default). All draws come from the seed (SplitMix64,
//! Box-Muller): the same seed gives the same member. The perturbation is smooth, so the float's
//! exact Jacobians stay exact (dual numbers through the cosines). On lon/lat grids positions are
//! measured in metres on the tangent plane at the perturbation's reference latitude.

use crate::currents::{CurrentField, GridKind, EARTH_RADIUS_M};
use pwc_core::error::{Error, Result};
use pwc_core::optimize::SplitMix;
use pwc_core::system::Scalar;

/// The statistics of a generated perturbation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForecastError {
    /// Standard deviation of each velocity component (m/s, >= 0).
    pub std_m_s: f64,
    /// Horizontal correlation length L (m, > 0).
    pub length_m: f64,
    /// Vertical correlation length Lz (m, > 0).
    pub depth_m: f64,
    /// Correlation time tau (s, > 0).
    pub time_s: f64,
    /// Fourier modes per component.
    pub modes: usize,
}

impl ForecastError {
    /// Checks the statistics, naming the fields of `[ensemble] current_error`.
    pub fn check(&self) -> Result<()> {
        let f = "ensemble.current_error";
        if !(self.std_m_s.is_finite() && self.std_m_s >= 0.0) {
            return Err(Error::input(
                format!("{f}.std_m_s"),
                format!(
                    "must be 0 or a positive speed in m/s (e.g. 0.05), got {}",
                    self.std_m_s
                ),
            ));
        }
        for (k, v, unit) in [
            ("length_km", self.length_m / 1e3, "km"),
            ("depth_m", self.depth_m, "m"),
            ("time_h", self.time_s / 3600.0, "h"),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::input(
                    format!("{f}.{k}"),
                    format!("must be a positive correlation scale in {unit}, got {v}"),
                ));
            }
        }
        if self.modes == 0 {
            return Err(Error::input(format!("{f}.modes"), "must be at least 1"));
        }
        Ok(())
    }
}

/// One Fourier mode: wave numbers (1/m), frequency (rad/s), phase (rad).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Mode {
    kx: f64,
    ky: f64,
    kz: f64,
    w: f64,
    phase: f64,
}

/// A nominal field plus a generated perturbation (see the module doc).
#[derive(Debug, Clone)]
pub struct Perturbed<C: CurrentField> {
    pub base: C,
    pub error: ForecastError,
    pub seed: u64,
    /// Tangent-plane latitude (deg) for lon/lat grids.
    pub lat0_deg: f64,
    /// Time origin of the phases (UTC s): the base field's first time.
    t0: f64,
    modes: [Vec<Mode>; 2],
}

/// A standard normal number (Box-Muller).
fn normal(rng: &mut SplitMix) -> f64 {
    let u1 = rng.next_f64().max(1e-300);
    let u2 = rng.next_f64();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl<C: CurrentField> Perturbed<C> {
    /// `base` plus the perturbation of `error` drawn from `seed`; `lat0_deg` is the latitude of
    /// the tangent plane on lon/lat grids (e.g. the start's).
    pub fn new(base: C, error: ForecastError, seed: u64, lat0_deg: f64) -> Result<Self> {
        error.check()?;
        let mut rng = SplitMix(seed ^ 0x5EED_F0CA_57E2_2012);
        let mut draw = || -> Vec<Mode> {
            (0..error.modes)
                .map(|_| Mode {
                    kx: normal(&mut rng) / error.length_m,
                    ky: normal(&mut rng) / error.length_m,
                    kz: normal(&mut rng) / error.depth_m,
                    w: normal(&mut rng) / error.time_s,
                    phase: 2.0 * std::f64::consts::PI * rng.next_f64(),
                })
                .collect()
        };
        let modes = [draw(), draw()];
        let t0 = base.time_span().0;
        Ok(Perturbed {
            base,
            error,
            seed,
            lat0_deg,
            t0,
            modes,
        })
    }

    /// The perturbation (m/s along the grid axes) at grid position p, depth (m), time (UTC s).
    pub fn perturbation<D: Scalar>(&self, p: [D; 2], depth: D, t_unix_s: f64) -> [D; 2] {
        let (x, y) = match self.base.grid_kind() {
            GridKind::Projected => (p[0], p[1]),
            GridKind::LonLat => {
                let k = EARTH_RADIUS_M * std::f64::consts::PI / 180.0;
                (p[0] * (k * self.lat0_deg.to_radians().cos()), p[1] * k)
            }
        };
        let s = self.error.std_m_s * (2.0 / self.error.modes as f64).sqrt();
        let dt = t_unix_s - self.t0;
        let comp = |modes: &[Mode]| -> D {
            modes.iter().fold(D::from(0.0), |acc, m| {
                acc + (x * m.kx + y * m.ky + depth * m.kz + (m.w * dt + m.phase)).cos()
            }) * s
        };
        [comp(&self.modes[0]), comp(&self.modes[1])]
    }
}

impl<C: CurrentField> CurrentField for Perturbed<C> {
    fn grid_kind(&self) -> GridKind {
        self.base.grid_kind()
    }
    fn velocity<D: Scalar>(&self, p: [D; 2], depth: D, t_unix_s: f64) -> Result<[D; 2]> {
        let w = self.base.velocity(p, depth, t_unix_s)?;
        let d = self.perturbation(p, depth, t_unix_s);
        Ok([w[0] + d[0], w[1] + d[1]])
    }
    fn deepest_valid_depth(&self, p: [f64; 2]) -> Result<f64> {
        self.base.deepest_valid_depth(p)
    }
    fn depth_levels(&self) -> Vec<f64> {
        self.base.depth_levels()
    }
    fn time_span(&self) -> (f64, f64) {
        self.base.time_span()
    }
    fn grid_to_lonlat(&self, p: [f64; 2]) -> Result<[f64; 2]> {
        self.base.grid_to_lonlat(p)
    }
    fn lonlat_to_grid(&self, lonlat: [f64; 2]) -> Result<[f64; 2]> {
        self.base.lonlat_to_grid(lonlat)
    }
    fn distance_m(&self, a: [f64; 2], b: [f64; 2]) -> f64 {
        self.base.distance_m(a, b)
    }
    fn distance_kind(&self) -> &'static str {
        self.base.distance_kind()
    }
    fn sea_floor_depth_m(&self, p: [f64; 2]) -> Result<f64> {
        self.base.sea_floor_depth_m(p)
    }
    fn is_land(&self, p: [f64; 2]) -> Result<bool> {
        self.base.is_land(p)
    }
    /// The perturbation is a sum of cosines of the position, depth and time: exact when the
    /// base field is.
    fn interval_exact(&self) -> bool {
        self.base.interval_exact()
    }
    fn describe(&self) -> String {
        format!(
            "{} + generated error (std {} m/s, L {} km, Lz {} m, tau {} h, seed {})",
            self.base.describe(),
            self.error.std_m_s,
            self.error.length_m / 1e3,
            self.error.depth_m,
            self.error.time_s / 3600.0,
            self.seed
        )
    }
}
