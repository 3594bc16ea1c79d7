//! The ODIN 6-DOF AUV of the paper's Section IV.A, eq. (20), in Fossen's form, exactly as
//! `docs/models.md` fixes it:
//!
//! ```text
//!   eta' = J(eta) nu,                      J = blockdiag(R_zyx(phi, theta, psi), T_zyx(phi, theta))
//!   M nu' + C(nu) nu + D(nu) nu + g(eta) = B T
//! ```
//!
//! - state x = (eta, nu) in R^12: eta = (b1, b2, b3 in m; phi, theta, psi in rad) in an inertial NED
//!   frame (z down), nu = (v1, v2, v3 in m/s; w1, w2, w3 in rad/s) in the body frame;
//! - control: the eight thruster forces T = (T1..T8) in N, in the box `[-tmax, tmax]^8`; the
//!   generalized forces of eq. (20) are u = B T ([`Odin::thruster_matrix`], 6x8);
//! - M = diag(m + ma, m + ma, m + ma, ixx, iyy, izz) (a sphere has no rotational added inertia);
//! - C(nu) nu = [(m + ma) w x v; w x (I w)] ([`coriolis`]);
//! - D(nu) nu = [(dl + dq |v_i|) v_i; (dwl + dwq |w_i|) w_i] ([`damping`]);
//! - g(eta): Fossen's restoring vector with r_G = 0, r_B = (0, 0, zb) ([`restoring`]).
//!
//! The model is control-affine, x' = f(x) + G T with the constant G = [0_{6x8}; M^-1 B] of rank 6
//! (T4 and T8 are combinations of T1..T3 and T5..T7: [`Odin::input_matrix`]), and f does not
//! depend on the positions b1, b2, b3, which it declares to the sensitivities
//! ([`System::states_absent_from_rhs`]; why not G: see the comment there).
//! The functions are small and generic over [`Scalar`] (f64 or a dual number), in the manner of
//! Fossen's Python vehicle simulator, so that the Jacobians of [`crate::system::jacobians`] are exact.
//!
//! Parameters marked *assumed* in the spec (damping, thrust limit, thruster layout) are named
//! defaults of [`OdinParams`] that a problem file may override by name.

use crate::error::{Error, Result};
use crate::system::{Quantity, Scalar, System};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Every parameter of `docs/models.md`, by its spec name, with the spec's defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdinParams {
    /// Rigid-body mass m (kg). Paper, Table I: 123.8 kg.
    pub m: f64,
    /// Added mass Ma of each translational axis (kg). Table I: 70 kg.
    pub ma: f64,
    /// Roll inertia Ixx (kg m^2). Table I: 5.46.
    pub ixx: f64,
    /// Pitch inertia Iyy (kg m^2). Table I: 5.29.
    pub iyy: f64,
    /// Yaw inertia Izz (kg m^2). Table I: 5.72.
    pub izz: f64,
    /// Quadratic translational drag dq = 0.5 rho Cd A (kg/m); *assumed*: a sphere with
    /// rho = 1025 kg/m^3, Cd = 0.5, A = pi 0.32^2 m^2 gives 82.435 kg/m.
    pub dq: f64,
    /// Linear translational drag dl (kg/s = N s/m); *assumed* 0.
    pub dl: f64,
    /// Linear rotational drag dwl (N m s/rad); *assumed* 1.0.
    pub dwl: f64,
    /// Quadratic rotational drag dwq (N m s^2/rad^2); *assumed* 1.0.
    pub dwq: f64,
    /// Weight W = m g (N). Table I: 1214.5 N.
    pub w: f64,
    /// Buoyancy B = rho g V (N). Table I: 1215.8 N.
    pub b: f64,
    /// z coordinate of the centre of buoyancy in the body frame (m, z down). Table I: -0.007 m.
    pub zb: f64,
    /// Radius of the thruster circle on the equator (m); *assumed* 0.32 m (the hull radius).
    pub r: f64,
    /// Thrust limit per thruster (N), box [-tmax, tmax]; *assumed* 5.83 N (calibrated so that the
    /// paper's manoeuvre takes the paper's 17.39 s).
    pub tmax: f64,
}

impl Default for OdinParams {
    fn default() -> Self {
        OdinParams {
            m: 123.8,
            ma: 70.0,
            ixx: 5.46,
            iyy: 5.29,
            izz: 5.72,
            dq: 82.435,
            dl: 0.0,
            dwl: 1.0,
            dwq: 1.0,
            w: 1214.5,
            b: 1215.8,
            zb: -0.007,
            r: 0.32,
            tmax: 5.83,
        }
    }
}

impl OdinParams {
    /// Checks every parameter; errors name the field as `model.<name>`.
    pub fn validate(&self) -> Result<()> {
        let all = [
            ("m", self.m),
            ("ma", self.ma),
            ("ixx", self.ixx),
            ("iyy", self.iyy),
            ("izz", self.izz),
            ("dq", self.dq),
            ("dl", self.dl),
            ("dwl", self.dwl),
            ("dwq", self.dwq),
            ("w", self.w),
            ("b", self.b),
            ("zb", self.zb),
            ("r", self.r),
            ("tmax", self.tmax),
        ];
        for (name, v) in all {
            if !v.is_finite() {
                return Err(Error::input(
                    format!("model.{name}"),
                    format!("must be a finite number, got {v}"),
                ));
            }
        }
        let positive = [
            ("m", self.m, "kg"),
            ("ixx", self.ixx, "kg m^2"),
            ("iyy", self.iyy, "kg m^2"),
            ("izz", self.izz, "kg m^2"),
            ("w", self.w, "N"),
            ("b", self.b, "N"),
            ("r", self.r, "m"),
            ("tmax", self.tmax, "N"),
        ];
        for (name, v, unit) in positive {
            if v <= 0.0 {
                return Err(Error::input(
                    format!("model.{name}"),
                    format!("must be positive, got {v} {unit}"),
                ));
            }
        }
        let nonnegative = [
            ("ma", self.ma, "kg"),
            ("dq", self.dq, "kg/m"),
            ("dl", self.dl, "kg/s"),
            ("dwl", self.dwl, "N m s/rad"),
            ("dwq", self.dwq, "N m s^2/rad^2"),
        ];
        for (name, v, unit) in nonnegative {
            if v < 0.0 {
                return Err(Error::input(
                    format!("model.{name}"),
                    format!("must not be negative, got {v} {unit}"),
                ));
            }
        }
        Ok(())
    }
}

/// The ODIN vehicle: parameters plus the derived thruster matrix B.
#[derive(Debug, Clone)]
pub struct Odin {
    params: OdinParams,
    /// B (6x8), row-major: generalized force i per newton of thruster j.
    b: [[f64; 8]; 6],
}

/// Below this |cos(theta)| the Euler kinematics T_zyx are treated as singular (pitch near +-90 deg).
const COS_PITCH_MIN: f64 = 1e-6;

#[inline(always)]
fn cross<D: Scalar>(a: [D; 3], b: [D; 3]) -> [D; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn mat_vec<D: Scalar>(a: &[[D; 3]; 3], v: [D; 3]) -> [D; 3] {
    [
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    ]
}

/// R_zyx(phi, theta, psi) (angles in rad): the rotation body -> inertial (Fossen eq. 2.18).
#[inline(always)]
pub fn rotation<D: Scalar>(phi: D, theta: D, psi: D) -> [[D; 3]; 3] {
    let (sphi, cphi) = phi.sin_cos();
    let (sth, cth) = theta.sin_cos();
    let (spsi, cpsi) = psi.sin_cos();
    [
        [
            cpsi * cth,
            -spsi * cphi + cpsi * sth * sphi,
            spsi * sphi + cpsi * cphi * sth,
        ],
        [
            spsi * cth,
            cpsi * cphi + sphi * sth * spsi,
            -cpsi * sphi + sth * spsi * cphi,
        ],
        [-sth, cth * sphi, cth * cphi],
    ]
}

/// T_zyx(phi, theta) (angles in rad): body angular velocity (rad/s) -> Euler-angle rates (rad/s).
/// Singular at theta = +-90 deg (the caller checks cos(theta)).
#[inline(always)]
pub fn euler_rates<D: Scalar>(phi: D, theta: D) -> [[D; 3]; 3] {
    let (sphi, cphi) = phi.sin_cos();
    let cth = theta.cos();
    let tth = theta.tan();
    let zero = D::from(0.0);
    [
        [D::from(1.0), sphi * tth, cphi * tth],
        [zero, cphi, -sphi],
        [zero, sphi / cth, cphi / cth],
    ]
}

/// g(eta) (N, N m), Fossen's restoring forces with r_G = 0 and r_B = (0, 0, zb):
/// g1 = (W-B) s(theta), g2 = -(W-B) c(theta) s(phi), g3 = -(W-B) c(theta) c(phi),
/// g4 = -zb B c(theta) s(phi), g5 = -zb B s(theta), g6 = 0.
#[inline(always)]
pub fn restoring<D: Scalar>(p: &OdinParams, phi: D, theta: D) -> [D; 6] {
    let (sphi, cphi) = phi.sin_cos();
    let (sth, cth) = theta.sin_cos();
    let wb = p.w - p.b;
    let zbb = -p.zb * p.b;
    [
        sth * wb,
        -(cth * sphi) * wb,
        -(cth * cphi) * wb,
        cth * sphi * zbb,
        sth * zbb,
        D::from(0.0),
    ]
}

/// D(nu) nu (N, N m): [(dl + dq |v_i|) v_i; (dwl + dwq |w_i|) w_i], nu = (v [m/s], w [rad/s]).
#[inline(always)]
pub fn damping<D: Scalar>(p: &OdinParams, nu: &[D; 6]) -> [D; 6] {
    let mut out = [D::from(0.0); 6];
    for i in 0..3 {
        out[i] = nu[i] * (nu[i].abs() * p.dq + p.dl);
        out[i + 3] = nu[i + 3] * (nu[i + 3].abs() * p.dwq + p.dwl);
    }
    out
}

/// C(nu) nu (N, N m) = [(m + ma) w x v; w x (I w)]: rigid body plus isotropic added mass (the
/// added-mass moment term vanishes for a sphere), nu = (v [m/s], w [rad/s]).
#[inline(always)]
pub fn coriolis<D: Scalar>(p: &OdinParams, nu: &[D; 6]) -> [D; 6] {
    let v = [nu[0], nu[1], nu[2]];
    let w = [nu[3], nu[4], nu[5]];
    let iw = [w[0] * p.ixx, w[1] * p.iyy, w[2] * p.izz];
    let lin = cross(w, v);
    let ang = cross(w, iw);
    let mt = p.m + p.ma;
    [
        lin[0] * mt,
        lin[1] * mt,
        lin[2] * mt,
        ang[0],
        ang[1],
        ang[2],
    ]
}

/// The thruster matrix B (6x8) of the spec's layout: horizontal thrusters j = 1..4 at azimuth
/// 45 deg + 90 deg (j-1) pushing tangentially, vertical thrusters j = 5..8 at azimuth 90 deg (j-5)
/// pushing along +z; all on the equator at radius r (m). Column j is (e_j; p_j x e_j).
#[allow(clippy::needless_range_loop)]
fn thruster_columns(r: f64) -> [[f64; 8]; 6] {
    let mut b = [[0.0; 8]; 6];
    for j in 0..8 {
        let (p, e) = if j < 4 {
            let a = (45.0 + 90.0 * j as f64).to_radians();
            ([r * a.cos(), r * a.sin(), 0.0], [-a.sin(), a.cos(), 0.0])
        } else {
            let a = (90.0 * (j - 4) as f64).to_radians();
            ([r * a.cos(), r * a.sin(), 0.0], [0.0, 0.0, 1.0])
        };
        let mom = cross(p, e);
        for i in 0..3 {
            b[i][j] = e[i];
            b[i + 3][j] = mom[i];
        }
    }
    b
}

impl Odin {
    /// Validates the parameters and builds the vehicle.
    pub fn new(params: OdinParams) -> Result<Odin> {
        params.validate()?;
        let b = thruster_columns(params.r);
        Ok(Odin { params, b })
    }

    /// The parameters.
    pub fn params(&self) -> &OdinParams {
        &self.params
    }

    /// B (6x8): generalized forces (N, N m) per newton of each thruster.
    pub fn thruster_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_fn(6, 8, |i, j| self.b[i][j])
    }

    /// u = B T (N, N m) for the thruster forces T (N). `t` should hold 8 entries; missing entries
    /// count as 0 N and extra ones are ignored.
    pub fn generalized_forces(&self, t: &[f64]) -> [f64; 6] {
        let mut u = [0.0; 6];
        for (i, ui) in u.iter_mut().enumerate() {
            *ui = self.b[i].iter().zip(t).map(|(bij, tj)| bij * tj).sum();
        }
        u
    }

    /// The constant input matrix G = dF/dT = [0_{6x8}; M^-1 B] (12x8; 1/kg, 1/(kg m)): the thrusts
    /// enter only nu' = M^-1 (B T - ...). Rank 6: T4 = T1 - T2 + T3, T8 = T5 - T6 + T7.
    pub fn input_matrix(&self) -> DMatrix<f64> {
        let mdiag = self.mass_diagonal();
        DMatrix::from_fn(12, 8, |i, j| {
            if i < 6 {
                0.0
            } else {
                self.b[i - 6][j] / mdiag[i - 6]
            }
        })
    }

    /// The diagonal of M (kg, kg, kg, kg m^2, kg m^2, kg m^2).
    #[inline(always)]
    pub fn mass_diagonal(&self) -> [f64; 6] {
        let p = &self.params;
        let mt = p.m + p.ma;
        [mt, mt, mt, p.ixx, p.iyy, p.izz]
    }
}

impl Default for Odin {
    fn default() -> Self {
        Odin::new(OdinParams::default()).expect("the spec's defaults are valid")
    }
}

impl System for Odin {
    fn name(&self) -> String {
        "odin".into()
    }
    fn states(&self) -> Vec<Quantity> {
        let names = [
            ("b1", "m"),
            ("b2", "m"),
            ("b3", "m"),
            ("phi", "rad"),
            ("theta", "rad"),
            ("psi", "rad"),
            ("v1", "m/s"),
            ("v2", "m/s"),
            ("v3", "m/s"),
            ("w1", "rad/s"),
            ("w2", "rad/s"),
            ("w3", "rad/s"),
        ];
        names.iter().map(|(n, u)| Quantity::new(*n, *u)).collect()
    }
    fn controls(&self) -> Vec<Quantity> {
        (1..=8)
            .map(|j| Quantity::new(format!("T{j}"), "N"))
            .collect()
    }
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        (vec![-self.params.tmax; 8], vec![self.params.tmax; 8])
    }
    /// 12: positions, Euler angles, linear and angular velocities (eq. 20).
    fn n_states(&self) -> usize {
        12
    }
    /// 8 thrusters.
    fn n_controls(&self) -> usize {
        8
    }
    fn is_control_affine(&self) -> bool {
        true
    }
    /// Arithmetic and sin/cos only; the pitch check reads `re()` but only to refuse a state.
    fn interval_exact(&self) -> bool {
        true
    }
    /// The positions b1, b2, b3: eq. (20) has eta' = J(phi, theta, psi) nu and nu' free of them.
    fn states_absent_from_rhs(&self) -> Vec<usize> {
        vec![0, 1, 2]
    }
    // Not declared: G = [0_{6x8}; M^-1 B] is constant ([`Odin::input_matrix`]), and with it the
    // sensitivities integrate 15 directions in 2 lane chunks instead of 17 in 2 and a scalar dual
    // (see tests/structure.rs). But Psi's columns of T4 and T8 are then formed from T1..T3 and
    // T5..T7 (equal to rounding, not bitwise), and the multi-start NLP, whose paths follow the
    // last bits of its Jacobians, then ends some counts of the ODIN sweep in worse local minima
    // (sigma = 9: 0.0462 against 0.0257; others better): not worth it until the NLP is robust to
    // rounding in its Jacobian.
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the processor has AVX2 (tested just above).
            return unsafe { self.rhs_avx2(x, u, t, dx) };
        }
        self.rhs_portable(x, u, t, dx)
    }
}

impl Odin {
    /// [`Odin::rhs_portable`] compiled for AVX2: the lanes of the dual numbers 4 to an
    /// instruction instead of 2. No fused multiply-add (Rust never contracts a * b + c), so both
    /// give the same numbers to the bit (tests: `avx2_rhs_is_the_portable_rhs`); 0.8x the
    /// instructions of an ODIN solve.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn rhs_avx2<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
        self.rhs_portable(x, u, t, dx)
    }

    /// Eq. (20): eta' = J(eta) nu, M nu' = B T - C(nu) nu - D(nu) nu - g(eta). Inlined into
    /// each compiled version of [`System::rhs`], with the terms' functions.
    #[inline(always)]
    fn rhs_portable<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
        if x.len() != 12 || u.len() != 8 || dx.len() != 12 {
            return Err(Error::Model(format!(
                "odin has 12 states and 8 thrusters, got {} states, {} controls, {} derivatives",
                x.len(),
                u.len(),
                dx.len()
            )));
        }
        let (phi, theta, psi) = (x[3], x[4], x[5]);
        if theta.cos().re().abs() < COS_PITCH_MIN {
            return Err(Error::Model(format!(
                "Euler kinematics singular at t = {t} s: pitch theta = {} rad is within 1e-6 of +-90 deg (|cos(theta)| < 1e-6)",
                theta.re()
            )));
        }
        let nu = [x[6], x[7], x[8], x[9], x[10], x[11]];
        // eta' = J(eta) nu
        let pos = mat_vec(&rotation(phi, theta, psi), [nu[0], nu[1], nu[2]]);
        let ang = mat_vec(&euler_rates(phi, theta), [nu[3], nu[4], nu[5]]);
        dx[..3].copy_from_slice(&pos);
        dx[3..6].copy_from_slice(&ang);
        // M nu' = B T - C(nu) nu - D(nu) nu - g(eta)
        let c = coriolis(&self.params, &nu);
        let d = damping(&self.params, &nu);
        let g = restoring(&self.params, phi, theta);
        let mdiag = self.mass_diagonal();
        for i in 0..6 {
            let mut bt = D::from(0.0);
            for (uj, bij) in u.iter().zip(&self.b[i]) {
                bt += *uj * *bij;
            }
            dx[6 + i] = (bt - c[i] - d[i] - g[i]) / mdiag[i];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::system::{eval, jacobians};

    /// ODIN with its rhs always the portable code (what a processor without AVX2 runs).
    struct Portable(Odin);

    impl System for Portable {
        fn name(&self) -> String {
            self.0.name()
        }
        fn states(&self) -> Vec<Quantity> {
            self.0.states()
        }
        fn controls(&self) -> Vec<Quantity> {
            self.0.controls()
        }
        fn control_bounds(&self) -> (Vec<f64>, Vec<f64>) {
            self.0.control_bounds()
        }
        fn states_absent_from_rhs(&self) -> Vec<usize> {
            self.0.states_absent_from_rhs()
        }
        fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()> {
            self.0.rhs_portable(x, u, t, dx)
        }
    }

    /// The rhs this processor runs (AVX2 where it has it) gives the portable code's numbers to
    /// the bit: F, its Jacobians (the lane duals) and a whole PWC solve's sensitivities.
    #[test]
    fn avx2_rhs_is_the_portable_rhs() {
        let (odin, portable) = (Odin::default(), Portable(Odin::default()));
        let mut rng = crate::optimize::SplitMix(7);
        let mut draw = |scale: f64| scale * (2.0 * rng.next_f64() - 1.0);
        for _ in 0..50 {
            let x: Vec<f64> = (0..12)
                .map(|i| draw(if i < 6 { 1.2 } else { 0.8 }))
                .collect();
            let u: Vec<f64> = (0..8).map(|_| draw(5.83)).collect();
            let t = draw(10.0).abs();
            assert_eq!(
                eval(&odin, &x, &u, t).unwrap(),
                eval(&portable, &x, &u, t).unwrap()
            );
            assert_eq!(
                jacobians(&odin, &x, &u, t).unwrap(),
                jacobians(&portable, &x, &u, t).unwrap()
            );
        }
        let values: Vec<Vec<f64>> = (0..3)
            .map(|_| (0..8).map(|_| draw(5.83)).collect())
            .collect();
        let pwc = crate::signal::Pwc::new(vec![4.0, 11.0], values, 17.0).unwrap();
        let method = crate::integrate::Method::Rk4 { step_s: 0.1 };
        let (a, b) = (
            crate::integrate::final_sensitivities(&odin, &[0.0; 12], &pwc, method).unwrap(),
            crate::integrate::final_sensitivities(&portable, &[0.0; 12], &pwc, method).unwrap(),
        );
        assert_eq!(
            (a.x_final, a.d_times, a.d_values),
            (b.x_final, b.d_times, b.d_values)
        );
    }

    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b} (tol {tol})");
    }

    #[test]
    fn restoring_at_tilted_attitude_by_hand() {
        let p = OdinParams::default();
        let (phi, theta) = (0.3_f64, -0.2_f64);
        let g = restoring(&p, phi, theta);
        // W - B = -1.3 N; -zB B = 0.007 * 1215.8 = 8.5106 N m.
        close(g[0], -1.3 * (-0.2f64).sin(), 1e-12);
        close(g[1], 1.3 * (-0.2f64).cos() * 0.3f64.sin(), 1e-12);
        close(g[2], 1.3 * (-0.2f64).cos() * 0.3f64.cos(), 1e-12);
        close(g[3], 8.5106 * (-0.2f64).cos() * 0.3f64.sin(), 1e-12);
        close(g[4], 8.5106 * (-0.2f64).sin(), 1e-12);
        assert_eq!(g[5], 0.0);
    }

    #[test]
    fn coriolis_by_hand() {
        let p = OdinParams::default();
        let nu = [1.0, 2.0, 3.0, 0.1, -0.2, 0.3];
        let c = coriolis(&p, &nu);
        // w x v = (-0.2*3 - 0.3*2, 0.3*1 - 0.1*3, 0.1*2 - (-0.2)*1) = (-1.2, 0, 0.4)
        close(c[0], -1.2 * 193.8, 1e-10);
        close(c[1], 0.0, 1e-10);
        close(c[2], 0.4 * 193.8, 1e-10);
        // I w = (0.546, -1.058, 1.716); w x Iw
        let iw = [0.546, -1.058, 1.716];
        close(c[3], -0.2 * iw[2] - 0.3 * iw[1], 1e-12);
        close(c[4], 0.3 * iw[0] - 0.1 * iw[2], 1e-12);
        close(c[5], 0.1 * iw[1] - (-0.2) * iw[0], 1e-12);
        // Coriolis forces do no work: nu . C(nu) nu = 0.
        let power: f64 = (0..6).map(|i| nu[i] * c[i]).sum();
        close(power, 0.0, 1e-10);
    }

    #[test]
    fn damping_by_hand() {
        let p = OdinParams::default();
        let d = damping(&p, &[-0.5, 0.0, 1.0, 2.0, 0.0, -1.0]);
        close(d[0], -82.435 * 0.25, 1e-12);
        close(d[2], 82.435, 1e-12);
        close(d[3], 2.0 * (1.0 + 2.0), 1e-12);
        close(d[5], -2.0, 1e-12);
    }

    #[test]
    fn rotation_is_orthonormal_and_matches_first_row() {
        let (phi, theta, psi) = (0.4_f64, -0.7_f64, 2.1_f64);
        let r = rotation(phi, theta, psi);
        let (c, s) = (f64::cos, f64::sin);
        close(r[0][0], c(psi) * c(theta), 1e-15);
        close(
            r[0][1],
            -s(psi) * c(phi) + c(psi) * s(theta) * s(phi),
            1e-15,
        );
        close(r[0][2], s(psi) * s(phi) + c(psi) * c(phi) * s(theta), 1e-15);
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| r[k][i] * r[k][j]).sum();
                close(dot, if i == j { 1.0 } else { 0.0 }, 1e-14);
            }
        }
    }

    #[test]
    fn thruster_columns_by_hand() {
        let odin = Odin::default();
        let b = odin.thruster_matrix();
        let h = std::f64::consts::FRAC_1_SQRT_2;
        // T1 at 45 deg pushes along (-sin 45, cos 45, 0); its moment p x e = (0, 0, r).
        let col1 = [-h, h, 0.0, 0.0, 0.0, 0.32];
        // T5 at 0 deg pushes along +z from p = (r, 0, 0): moment (0, -r, 0).
        let col5 = [0.0, 0.0, 1.0, 0.0, -0.32, 0.0];
        for i in 0..6 {
            close(b[(i, 0)], col1[i], 1e-15);
            close(b[(i, 4)], col5[i], 1e-15);
        }
        // The four horizontal thrusters together: pure yaw 4 r.
        let u = odin.generalized_forces(&[1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
        for (i, want) in [0.0, 0.0, 0.0, 0.0, 0.0, 1.28].iter().enumerate() {
            close(u[i], *want, 1e-14);
        }
        // The four vertical ones: pure heave 4 N.
        let u = odin.generalized_forces(&[0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]);
        for (i, want) in [0.0, 0.0, 4.0, 0.0, 0.0, 0.0].iter().enumerate() {
            close(u[i], *want, 1e-14);
        }
        assert_eq!(b.nrows(), 6);
        assert_eq!(b.ncols(), 8);
    }

    #[test]
    fn at_rest_without_thrust_it_rises_slowly() {
        let odin = Odin::default();
        let f = eval(&odin, &[0.0; 12], &[0.0; 8], 0.0).unwrap();
        for i in 0..12 {
            if i != 8 {
                close(f[i], 0.0, 1e-15);
            }
        }
        // Net buoyancy 1.3 N upwards (negative z in NED) on 193.8 kg.
        close(f[8], -1.3 / 193.8, 1e-12);
    }

    #[test]
    fn jacobians_match_central_differences() {
        let odin = Odin::default();
        let x = [
            0.3, -0.2, 1.1, 0.2, -0.3, 0.7, 0.4, -0.25, 0.1, 0.05, -0.08, 0.12,
        ];
        let u = [1.0, -2.0, 3.0, -4.0, 5.0, -0.5, 0.25, 2.5];
        let (f, a, b) = jacobians(&odin, &x, &u, 0.0).unwrap();
        let f0 = eval(&odin, &x, &u, 0.0).unwrap();
        assert!((&f - &f0).norm() < 1e-14);
        let h = 1e-6;
        for j in 0..20 {
            let (mut xp, mut xm, mut up, mut um) = (x.to_vec(), x.to_vec(), u.to_vec(), u.to_vec());
            if j < 12 {
                xp[j] += h;
                xm[j] -= h;
            } else {
                up[j - 12] += h;
                um[j - 12] -= h;
            }
            let fd = (eval(&odin, &xp, &up, 0.0).unwrap() - eval(&odin, &xm, &um, 0.0).unwrap())
                / (2.0 * h);
            for i in 0..12 {
                let exact = if j < 12 { a[(i, j)] } else { b[(i, j - 12)] };
                assert!(
                    (exact - fd[i]).abs() < 1e-7 * (1.0 + exact.abs()),
                    "d f{i} / d input{j}: exact {exact}, differences {}",
                    fd[i]
                );
            }
        }
        // Control-affine: G = [0; M^-1 B].
        let bm = odin.thruster_matrix();
        let md = odin.mass_diagonal();
        for i in 0..6 {
            for j in 0..8 {
                assert_eq!(b[(i, j)], 0.0);
                close(b[(6 + i, j)], bm[(i, j)] / md[i], 1e-15);
            }
        }
    }

    #[test]
    fn singular_pitch_is_an_error_naming_time_and_pitch() {
        let odin = Odin::default();
        let mut x = [0.0; 12];
        x[4] = std::f64::consts::FRAC_PI_2;
        let err = eval(&odin, &x, &[0.0; 8], 3.5).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, Error::Model(_)), "{msg}");
        assert!(msg.contains("t = 3.5 s") && msg.contains("pitch"), "{msg}");
    }

    #[test]
    fn invalid_parameters_name_the_field() {
        let err = Odin::new(OdinParams {
            tmax: 0.0,
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("model.tmax"), "{err}");
        assert!(err.is_bad_input());
        let err = Odin::new(OdinParams {
            m: -1.0,
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("model.m"), "{err}");
        let err = Odin::new(OdinParams {
            dq: f64::NAN,
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("model.dq"), "{err}");
    }

    #[test]
    fn params_deserialize_with_defaults_and_reject_unknown_names() {
        let p: OdinParams = toml::from_str("tmax = 10.0").unwrap();
        assert_eq!(p.tmax, 10.0);
        assert_eq!(p.m, 123.8);
        assert!(toml::from_str::<OdinParams>("tmaxx = 10.0").is_err());
    }
}
