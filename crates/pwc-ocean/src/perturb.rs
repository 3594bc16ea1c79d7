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
//! exact Jacobians stay exact. On lon/lat grids positions are measured in metres on the tangent
//! plane at the perturbation's reference latitude.
//!
//! Evaluation (the float ensemble's hot loop: 2 K angles per velocity): the sum and its exact
//! gradient in (x, y, z) are computed in f64, one [`sincos::sin_cos`] per mode, and the dual
//! number is then composed by the chain rule (value + gradient . (input - its value)), so the
//! derivative lanes of the integrator's dual numbers are touched three times per component, not
//! per mode.

mod sincos;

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
        if self.modes == 0 || self.modes > MAX_MODES {
            return Err(Error::input(
                format!("{f}.modes"),
                format!(
                    "must be from 1 to {MAX_MODES} (each evaluation of the currents sums every mode; 64, the default, resolves the spectrum), got {}",
                    self.modes
                ),
            ));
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

/// The most Fourier modes a generated forecast error may sum ([`ForecastError::modes`]).
pub const MAX_MODES: usize = 4096;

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
    modes: [Modes; 2],
}

/// The modes of one component, one array per field (the loop over them is the hot loop).
#[derive(Debug, Clone, Default)]
struct Modes {
    kx: Vec<f64>,
    ky: Vec<f64>,
    kz: Vec<f64>,
    w: Vec<f64>,
    phase: Vec<f64>,
    /// max_k |kx|, |ky|, |kz|, |w| (bounds the angles).
    max_abs: [f64; 4],
}

impl Modes {
    fn of(list: &[Mode]) -> Modes {
        let pick = |f: fn(&Mode) -> f64| list.iter().map(f).collect();
        let max = |f: fn(&Mode) -> f64| list.iter().fold(0.0f64, |a, m| a.max(f(m).abs()));
        Modes {
            max_abs: [max(|m| m.kx), max(|m| m.ky), max(|m| m.kz), max(|m| m.w)],
            kx: pick(|m| m.kx),
            ky: pick(|m| m.ky),
            kz: pick(|m| m.kz),
            w: pick(|m| m.w),
            phase: pick(|m| m.phase),
        }
    }

    /// [sum_k cos(a_k), d/dx, d/dy, d/dz] with a_k = kx x + ky y + kz z + w dt + phase: the
    /// same code compiled for AVX2 where the processor has it (4 modes per instruction instead
    /// of 2; no fused multiply-add, so both give the same numbers).
    fn sum_and_gradient(&self, x: f64, y: f64, z: f64, dt: f64) -> [f64; 4] {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (tested just above).
            return unsafe { self.sum_and_gradient_avx2(x, y, z, dt) };
        }
        self.sum_and_gradient_portable(x, y, z, dt)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn sum_and_gradient_avx2(&self, x: f64, y: f64, z: f64, dt: f64) -> [f64; 4] {
        self.sum_and_gradient_portable(x, y, z, dt)
    }

    #[inline(always)]
    fn sum_and_gradient_portable(&self, x: f64, y: f64, z: f64, dt: f64) -> [f64; 4] {
        // |a_k| <= this: within the branch-free reduction's range, the vectorisable loop.
        let bound = x.abs() * self.max_abs[0]
            + y.abs() * self.max_abs[1]
            + z.abs() * self.max_abs[2]
            + dt.abs() * self.max_abs[3]
            + std::f64::consts::TAU;
        let angle = |k: usize| {
            x * self.kx[k] + y * self.ky[k] + z * self.kz[k] + (self.w[k] * dt + self.phase[k])
        };
        let mut acc = [[0.0; LANES]; 4];
        let len = self.kx.len();
        let add = |acc: &mut [[f64; LANES]; 4], k: usize, (s, c): (f64, f64)| {
            acc[0][0] += c;
            acc[1][0] -= s * self.kx[k];
            acc[2][0] -= s * self.ky[k];
            acc[3][0] -= s * self.kz[k];
        };
        if bound <= sincos::REDUCED_RANGE {
            let full = len - len % LANES;
            for k0 in (0..full).step_by(LANES) {
                let lane = |v: &[f64]| -> [f64; LANES] { v[k0..k0 + LANES].try_into().unwrap() };
                let (kx, ky, kz, w, ph) = (
                    lane(&self.kx),
                    lane(&self.ky),
                    lane(&self.kz),
                    lane(&self.w),
                    lane(&self.phase),
                );
                let (mut s, mut c) = ([0.0; LANES], [0.0; LANES]);
                for l in 0..LANES {
                    let a = x * kx[l] + y * ky[l] + z * kz[l] + (w[l] * dt + ph[l]);
                    (s[l], c[l]) = sincos::reduced(a);
                }
                for l in 0..LANES {
                    acc[0][l] += c[l];
                    acc[1][l] -= s[l] * kx[l];
                    acc[2][l] -= s[l] * ky[l];
                    acc[3][l] -= s[l] * kz[l];
                }
            }
            for k in full..len {
                add(&mut acc, k, sincos::reduced(angle(k)));
            }
        } else {
            for k in 0..len {
                add(&mut acc, k, sincos::sin_cos(angle(k)));
            }
        }
        acc.map(|a| a.iter().sum())
    }
}

/// Modes summed side by side in [`Modes::sum_and_gradient`] (independent partial sums, so the
/// loop vectorises).
const LANES: usize = 4;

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
        let modes = [Modes::of(&draw()), Modes::of(&draw())];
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
        let (xr, yr, zr) = (x.re(), y.re(), depth.re());
        let comp = |modes: &Modes| -> D {
            let g = modes.sum_and_gradient(xr, yr, zr, dt);
            // The chain rule: the value exactly, the derivative lanes from the gradient.
            D::from(g[0] * s)
                + (x - xr) * (g[1] * s)
                + (y - yr) * (g[2] * s)
                + (depth - zr) * (g[3] * s)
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
    fn velocity_profile(
        &self,
        p: [f64; 2],
        depths: &[f64],
        t_unix_s: f64,
        out: &mut [[f64; 2]],
        has_value: &mut [bool],
    ) {
        self.base
            .velocity_profile(p, depths, t_unix_s, out, has_value);
        for ((&depth, w), _) in depths.iter().zip(out).zip(has_value).filter(|(_, ok)| **ok) {
            let d = self.perturbation(p, depth, t_unix_s);
            *w = [w[0] + d[0], w[1] + d[1]];
        }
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
    /// The perturbation is evaluated at the midpoint of a box (its value and gradient there,
    /// [`Perturbed::perturbation`]): not an enclosure over the box.
    fn interval_exact(&self) -> bool {
        false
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
