//! Control systems x' = F(x, u, t) (paper, eq. 1 and its non-affine generalisation).
//!
//! A model is written once, generic over the scalar type [`Scalar`] (f64 or a forward-mode dual
//! number of `num-dual`), so that the Jacobians dF/dx and dF/du come exactly from automatic
//! differentiation ([`jacobians`]), never from finite differences. A control-affine system
//! x' = f(x) + g(x) u (eq. 1) says so with [`System::is_control_affine`]; then g(x) = dF/du(x, u) for
//! every u, which is what eqs. (14)-(19) use ([`input_matrix`]). A model may also declare the
//! states F does not depend on and a constant g (ODIN: its positions, and G = [0; M^-1 B]), which
//! spare the sensitivities of [`crate::integrate::final_sensitivities`] work; [`check_structure`]
//! verifies such declarations at a point.

use crate::error::{Error, Result};
use nalgebra::{DMatrix, DVector};
use num_dual::{Dual64, DualNum};

pub mod lanes;
use lanes::{Lanes, Tangent, LANES};

/// The scalar types a model is evaluated with: `f64`, the dual numbers used for Jacobians and
/// the interval enclosures of [`crate::interval`].
pub trait Scalar: DualNum<Primitive = f64> + Copy + Send + Sync + Ranged {}
impl<T: DualNum<Primitive = f64> + Copy + Send + Sync + Ranged> Scalar for T {}

/// What a model defined piece by piece (data interpolated on a grid: linear inside each cell)
/// needs to be enclosed over a box: the range of values a scalar stands for, the scalar
/// restricted to one piece, and the hull of the results on the pieces the box touches. For
/// floats and dual numbers the range is the point `re()`, which lies in one piece: `restrict` and
/// `join` leave them unchanged. For an interval enclosure ([`crate::interval::Enclosure`]) the
/// range is its interval; evaluating every piece the range touches on the restricted scalar and
/// joining the results encloses the function and its (Clarke) derivatives over the whole box.
pub trait Ranged: Sized {
    /// The interval [lo, hi] of values this scalar stands for.
    fn range(&self) -> (f64, f64);
    /// This scalar restricted to its values in [lo, hi] (one piece of a piecewise function; the
    /// derivatives stay enclosures over the box).
    fn restrict(self, _lo: f64, _hi: f64) -> Self {
        self
    }
    /// The hull of a piecewise function's results on two pieces: values and first derivatives;
    /// second derivatives become unknown (the kink between the pieces has no second derivative).
    fn join(self, _other: Self) -> Self {
        self
    }
}

impl Ranged for f64 {
    fn range(&self) -> (f64, f64) {
        (*self, *self)
    }
}

impl Ranged for num_dual::Dual64 {
    fn range(&self) -> (f64, f64) {
        (self.re, self.re)
    }
}

impl<const N: usize> Ranged for num_dual::DualSVec64<N> {
    fn range(&self) -> (f64, f64) {
        (self.re, self.re)
    }
}

impl<const L: usize> Ranged for Lanes<f64, L> {
    fn range(&self) -> (f64, f64) {
        (self.re, self.re)
    }
}

/// A named quantity with its unit, e.g. `b1` in `m`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Quantity {
    pub name: String,
    pub unit: String,
}

impl Quantity {
    pub fn new(name: impl Into<String>, unit: impl Into<String>) -> Self {
        Quantity {
            name: name.into(),
            unit: unit.into(),
        }
    }
}

/// A control system x' = F(x, u, t) with x in R^n and u in a box U of R^m.
///
/// `rhs` is generic over the scalar so one piece of code gives F, dF/dx and dF/du.
/// Time `t` is in seconds from the start of the problem.
pub trait System: Sync {
    /// Short model name as the report shows it (`odin`, `float`, `linear`, ...).
    fn name(&self) -> String;
    /// The states, in order, with units.
    fn states(&self) -> Vec<Quantity>;
    /// The controls, in order, with units.
    fn controls(&self) -> Vec<Quantity>;
    /// The default control box U = [lower, upper] (componentwise).
    fn control_bounds(&self) -> (Vec<f64>, Vec<f64>);
    /// Writes F(x, u, t) into `dx`. Fails where the model has no value (e.g. no ocean data).
    fn rhs<D: Scalar>(&self, x: &[D], u: &[D], t: f64, dx: &mut [D]) -> Result<()>;
    /// F(x, v_k, t) in f64 for several control values v_k at one state and time, as `rhs` gives
    /// them, bit for bit: `controls` holds the values one after another (m each), `out`
    /// receives F at each (n each), `has_value[k]` is false where `rhs` fails at v_k (e.g. no
    /// ocean data at that depth). For the eq. (19) guess, which scans hundreds of values at each
    /// sample of the reference. The default calls `rhs` once per value; a model whose cost lies
    /// in x and t (the float: the current's horizontal and time interpolation) shares that work.
    fn rhs_controls(
        &self,
        x: &[f64],
        controls: &[f64],
        t: f64,
        out: &mut [f64],
        has_value: &mut [bool],
    ) {
        let (n, k) = (x.len(), has_value.len());
        let m = controls.len().checked_div(k).unwrap_or(0);
        for (j, ok) in has_value.iter_mut().enumerate() {
            let dx = &mut out[j * n..(j + 1) * n];
            dx.fill(0.0);
            *ok = self.rhs(x, &controls[j * m..(j + 1) * m], t, dx).is_ok();
        }
    }
    /// True if F(x, u, t) = f(x, t) + g(x, t) u (eq. 1).
    fn is_control_affine(&self) -> bool {
        false
    }
    /// True if `rhs` evaluated with the interval scalar of [`crate::interval`] encloses F over
    /// a box: it uses only arithmetic and the elementary functions on its arguments (no lookups
    /// through `re()`, no data). Only then can a bound built on interval enclosures be rigorous.
    fn interval_exact(&self) -> bool {
        false
    }
    /// Bounded rates of change of the applied controls (actuators that cannot jump, e.g. the
    /// float's vertical speed): the applied control follows the commanded PWC control at these
    /// rates ([`crate::integrate::rate_limited`]). None (the default): it changes instantaneously,
    /// as the paper assumes.
    fn rate_limits(&self) -> Option<RateLimits> {
        None
    }
    /// Upper limits on the applied controls that depend on the state (e.g. the float's sea floor
    /// under its position): u_j(t) <= ceiling_j(x(t), t), enforced by the NLP
    /// ([`crate::ceiling`]). None (the default): no such limits. An error where the state
    /// admits no control at all (e.g. on land).
    fn control_ceiling(&self, _x: &[f64], _t: f64) -> Option<Result<Vec<f64>>> {
        None
    }
    /// The constant matrices (A, B) of a linear time-invariant model x' = A x + B u (A n x n in
    /// 1/s, B n x m), for the exact sensitivities of [`crate::integrate::linear`] (no dual
    /// numbers, O(n^2) per step and parameter). None (the default): any other model.
    fn lti_matrices(&self) -> Option<(&DMatrix<f64>, &DMatrix<f64>)> {
        None
    }

    /// The states F does not depend on (indices into [`System::states`]): F(x, u, t) is the same
    /// whatever these components of x are (ODIN's positions b1, b2, b3, which enter eq. 20
    /// nowhere). Their columns of the state transition matrix Phi (Phi' = A Phi, A e_j = 0) are
    /// then exactly the unit vectors, which [`crate::integrate::final_sensitivities`] does not
    /// integrate. Empty (the default): none declared. [`check_structure`] verifies a declaration.
    fn states_absent_from_rhs(&self) -> Vec<usize> {
        vec![]
    }
    /// The input matrix G = dF/du (n x m) where it is the same at every (x, u, t): a
    /// control-affine model (eq. 1) whose g(x, t) is constant (ODIN's [0; M^-1 B], a linear
    /// model's B). Then on every piece Psi' = A Psi + G, so a control whose column of G is a
    /// combination of other controls' columns has its column of Psi the same combination, which
    /// [`crate::integrate::final_sensitivities`] forms instead of integrating it (ODIN: 8
    /// thrusters, rank G = 6). None (the default): not declared. [`check_structure`] verifies a
    /// declaration.
    fn constant_input_matrix(&self) -> Option<DMatrix<f64>> {
        None
    }

    /// Number of states n.
    fn n_states(&self) -> usize {
        self.states().len()
    }
    /// Number of controls m.
    fn n_controls(&self) -> usize {
        self.controls().len()
    }
}

/// Rate limits of the applied controls ([`System::rate_limits`]).
#[derive(Debug, Clone, PartialEq)]
pub struct RateLimits {
    /// The largest rate of change of each control (control units per second), finite and > 0.
    pub rates: Vec<f64>,
    /// The applied control at t = 0; None: the first commanded value (no transit at the start).
    pub start: Option<Vec<f64>>,
    /// Per control, values where F has a kink in u (e.g. the depth levels of the float's
    /// currents, between which they are linear): a ramp gets a knot where it crosses one.
    pub breakpoints: Vec<Vec<f64>>,
}

/// F(x, u, t) in f64.
pub fn eval<S: System + ?Sized>(sys: &S, x: &[f64], u: &[f64], t: f64) -> Result<DVector<f64>> {
    let mut dx = vec![0.0; x.len()];
    sys.rhs(x, u, t, &mut dx)?;
    Ok(DVector::from_vec(dx))
}

/// The dual number of [`jacobians`] and [`tangents`]: [`LANES`] directions at once.
type Lanes8 = Lanes<f64, LANES>;

/// F(x, u, t) and its exact Jacobians A = dF/dx (n x n) and B = dF/du (n x m), by forward-mode
/// vector dual numbers: one evaluation per 8 input directions (ceil((n + m) / 8) evaluations,
/// against n + m with scalar duals: 3 instead of 20 for ODIN).
pub fn jacobians<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
) -> Result<(DVector<f64>, DMatrix<f64>, DMatrix<f64>)> {
    jacobian_columns(sys, x, u, t, 0..x.len() + u.len())
}

/// F(x, u, t) and the columns `dirs` of [A B] (input j < n: column j of A = dF/dx, else column
/// j - n of B = dF/du), the others zero (a linear time-invariant model gives all, free): the
/// requested inputs packed 8 to a dual evaluation (A alone for ODIN: 2 evaluations instead of
/// the 3 of [`jacobians`]). Every lane is computed independently, so each column is bitwise the
/// one [`jacobians`] gives.
pub fn jacobian_columns<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
    dirs: std::ops::Range<usize>,
) -> Result<(DVector<f64>, DMatrix<f64>, DMatrix<f64>)> {
    if let Some((a, b)) = sys.lti_matrices() {
        // Linear time-invariant: the Jacobians are the model's matrices.
        let f = a * DVector::from_column_slice(x) + b * DVector::from_column_slice(u);
        return Ok((f, a.clone(), b.clone()));
    }
    let (n, m) = (x.len(), u.len());
    let dirs = dirs.start.min(n + m)..dirs.end.min(n + m);
    let mut f = DVector::zeros(n);
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, m);
    let mut xd: Vec<Lanes8> = x.iter().map(|&v| Lanes8::from_re(v)).collect();
    let mut ud: Vec<Lanes8> = u.iter().map(|&v| Lanes8::from_re(v)).collect();
    let mut out = vec![Lanes8::from_re(0.0); n];
    let chunks = dirs.len().div_ceil(LANES).max(1);
    for c in 0..chunks {
        // Input j is lane (j - dirs.start) % LANES of chunk (j - dirs.start) / LANES.
        let first = dirs.start + c * LANES;
        let seed = |j: usize| Tangent(std::array::from_fn(|l| f64::from(j == first + l)));
        for (j, v) in xd.iter_mut().enumerate() {
            v.eps = seed(j);
        }
        for (j, v) in ud.iter_mut().enumerate() {
            v.eps = seed(n + j);
        }
        sys.rhs(&xd, &ud, t, &mut out)?;
        for i in 0..n {
            f[i] = out[i].re;
            let d = &out[i].eps.0;
            for (k, dk) in d.iter().enumerate() {
                let j = first + k;
                if j >= dirs.end {
                    break;
                }
                if j < n {
                    a[(i, j)] = *dk;
                } else {
                    b[(i, j - n)] = *dk;
                }
            }
        }
    }
    Ok((f, a, b))
}

/// F(x, u, t) and the directional derivatives A dx_k + B du_k for k directions, by the same
/// 8-lane dual numbers as [`jacobians`] but seeded with the directions themselves, so the
/// variational equations Phi' = A Phi, Psi' = A Psi + B need no Jacobian and no matrix product.
/// `dx` is n x k and `du` is m x k, both column-major; `out` receives n x k, column-major.
#[allow(clippy::too_many_arguments)]
pub fn tangents<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
    dx: &[f64],
    du: &[f64],
    f: &mut [f64],
    out: &mut [f64],
) -> Result<()> {
    tangents_in(&mut TangentWork::default(), sys, x, u, t, dx, du, f, out)
}

/// The dual-number buffers of [`tangents_in`], allocated on first use and reused by every call
/// (the integrators' stages call it four times per step).
#[derive(Default)]
pub struct TangentWork {
    xd: Vec<Lanes8>,
    ud: Vec<Lanes8>,
    res: Vec<Lanes8>,
    // One direction ([`tangents_lanes`] with k = 1): num-dual's scalar dual, the same rounding
    // as one lane of [`Lanes8`] at a fraction of its cost.
    x1: Vec<Dual64>,
    u1: Vec<Dual64>,
    res1: Vec<Dual64>,
}

/// [`tangents`] with the buffers of `work`: no allocation once they have the model's sizes.
#[allow(clippy::too_many_arguments)]
pub fn tangents_in<S: System + ?Sized>(
    work: &mut TangentWork,
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
    dx: &[f64],
    du: &[f64],
    f: &mut [f64],
    out: &mut [f64],
) -> Result<()> {
    let (n, m) = (x.len(), u.len());
    let k = dx.len().checked_div(n).unwrap_or(0);
    let TangentWork { xd, ud, res, .. } = work;
    for (buf, v) in [(&mut *xd, x), (&mut *ud, u)] {
        buf.resize(v.len(), Lanes8::from_re(0.0));
        for (d, &vi) in buf.iter_mut().zip(v) {
            d.re = vi;
        }
    }
    res.resize(n, Lanes8::from_re(0.0));
    for c in 0..k.div_ceil(LANES).max(1) {
        let first = c * LANES;
        let lanes = (k - first.min(k)).min(LANES);
        // Direction first + l is lane l; written in place (a fresh dual per entry cost as much
        // as the model's own arithmetic on ODIN).
        seed_lanes(xd, dx, n, first, lanes);
        seed_lanes(ud, du, m, first, lanes);
        sys.rhs(xd, ud, t, res)?;
        for (i, r) in res.iter().enumerate() {
            f[i] = r.re;
            for (l, &e) in r.eps.0[..lanes].iter().enumerate() {
                out[(first + l) * n + i] = e;
            }
        }
    }
    Ok(())
}

impl TangentWork {
    /// Seeds the controls of the following [`tangents_lanes`] calls: the value u and k <= [`LANES`]
    /// directions du, lane-major (`du[j * k + l]`: control j in direction l), the other lanes 0.
    /// Set once per piece of a PWC control, where u and the directions stay the same.
    pub fn set_controls(&mut self, u: &[f64], du: &[f64], k: usize) {
        if k == 1 {
            self.u1 = u.iter().zip(du).map(|(&v, &e)| Dual64::new(v, e)).collect();
            return;
        }
        self.ud.resize(u.len(), Lanes8::from_re(0.0));
        for (j, d) in self.ud.iter_mut().enumerate() {
            *d = Lanes8::new(u[j], lanes_of(&du[j * k..(j + 1) * k]));
        }
    }
}

/// A tangent from k <= [`LANES`] values, the other lanes 0.
#[inline(always)]
fn lanes_of(v: &[f64]) -> Tangent<f64> {
    let mut e = [0.0; LANES];
    e[..v.len()].copy_from_slice(v);
    Tangent(e)
}

/// F(x, u, t) into `f` and the k = `dx.len() / n` <= [`LANES`] directional derivatives
/// A dx_l + B du_l into `out`, the directions lane-major (`dx[i * k + l]`, `out[i * k + l]`:
/// component i of direction l), with u and du from [`TangentWork::set_controls`]. The same
/// dual-number evaluation as [`tangents_in`] (bitwise the same results), without its strided
/// gathers and scatters: each component's lanes are contiguous, for the variational equations
/// of [`crate::integrate::final_sensitivities`]. One direction (k = 1) is evaluated with
/// num-dual's scalar dual, whose rounding is that of one lane (the same chain rules).
pub fn tangents_lanes<S: System + ?Sized>(
    work: &mut TangentWork,
    sys: &S,
    x: &[f64],
    t: f64,
    dx: &[f64],
    f: &mut [f64],
    out: &mut [f64],
) -> Result<()> {
    let n = x.len();
    let k = dx.len().checked_div(n).unwrap_or(0);
    debug_assert!(k <= LANES);
    if k == 1 {
        let TangentWork { x1, u1, res1, .. } = work;
        x1.clear();
        x1.extend(x.iter().zip(dx).map(|(&v, &e)| Dual64::new(v, e)));
        res1.resize(n, Dual64::from(0.0));
        sys.rhs(x1, u1, t, res1)?;
        for (i, r) in res1.iter().enumerate() {
            (f[i], out[i]) = (r.re, r.eps);
        }
        return Ok(());
    }
    let TangentWork { xd, ud, res, .. } = work;
    xd.resize(n, Lanes8::from_re(0.0));
    for (i, d) in xd.iter_mut().enumerate() {
        *d = Lanes8::new(x[i], lanes_of(&dx[i * k..(i + 1) * k]));
    }
    res.resize(n, Lanes8::from_re(0.0));
    sys.rhs(xd, ud, t, res)?;
    for (i, r) in res.iter().enumerate() {
        f[i] = r.re;
        out[i * k..(i + 1) * k].copy_from_slice(&r.eps.0[..k]);
    }
    Ok(())
}

/// Lanes 0..lanes of `v[i]` from directions first.. of `dir` (dim x k, column-major), the rest 0.
fn seed_lanes(v: &mut [Lanes8], dir: &[f64], dim: usize, first: usize, lanes: usize) {
    for (i, vi) in v.iter_mut().enumerate() {
        for (l, e) in vi.eps.0.iter_mut().enumerate() {
            *e = if l < lanes {
                dir[(first + l) * dim + i]
            } else {
                0.0
            };
        }
    }
}

/// Checks the structure a model declares ([`System::states_absent_from_rhs`],
/// [`System::constant_input_matrix`]) at the point (x, u, t): every absent state's index is a
/// state, moving it leaves F unchanged and its column of A = dF/dx is zero; the constant G has
/// the shape n x m and equals B = dF/du there (to 1e-12 of its largest entry). An
/// [`Error::Model`] naming the model, the declaration and the state or entry where it fails. The
/// declarations save work only if they are true everywhere: the tests call this at many
/// points of every built-in model, and debug builds at the start of every sensitivity
/// integration.
pub fn check_structure<S: System + ?Sized>(sys: &S, x: &[f64], u: &[f64], t: f64) -> Result<()> {
    let (n, m) = (sys.n_states(), sys.n_controls());
    let names = sys.states();
    let wrong = |what: String| Error::Model(format!("{} declares {what}", sys.name()));
    let (_, a, b) = jacobians(sys, x, u, t)?;
    let f = eval(sys, x, u, t)?;
    for j in sys.states_absent_from_rhs() {
        let Some(q) = names.get(j) else {
            return Err(wrong(format!(
                "state {j} absent from its rhs, but has {n} states"
            )));
        };
        let mut moved = x.to_vec();
        moved[j] += 0.375 * (1.0 + x[j].abs());
        let depends = eval(sys, &moved, u, t)? != f || a.column(j).iter().any(|&v| v != 0.0);
        if depends {
            return Err(wrong(format!(
                "state {} absent from its rhs, but F depends on it at t = {t} s",
                q.name
            )));
        }
    }
    if let Some(g) = sys.constant_input_matrix() {
        if g.shape() != (n, m) {
            return Err(wrong(format!(
                "a constant input matrix of {}x{}, but has {n} states and {m} controls",
                g.nrows(),
                g.ncols()
            )));
        }
        let scale = g.amax().max(b.amax()).max(f64::MIN_POSITIVE);
        if let Some((k, _)) = (&b - &g)
            .iter()
            .enumerate()
            .find(|(_, d)| d.abs() > 1e-12 * scale || !d.is_finite())
        {
            let (i, j) = (k % n, k / n);
            return Err(wrong(format!(
                "a constant input matrix, but dF/du[{i}][{j}] (state {}, control {j}) is {} at t = {t} s, not {}",
                names[i].name,
                b[(i, j)],
                g[(i, j)]
            )));
        }
    }
    Ok(())
}

/// dF/dx (n x n) at (x, u, t), exactly.
pub fn state_jacobian<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
) -> Result<DMatrix<f64>> {
    Ok(jacobian_columns(sys, x, u, t, 0..x.len())?.1)
}

/// g(x, t) = dF/du for a control-affine system (eq. 1); for other systems the local input matrix
/// at (x, u, t).
pub fn input_matrix<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
) -> Result<DMatrix<f64>> {
    Ok(jacobian_columns(sys, x, u, t, x.len()..x.len() + u.len())?.2)
}

/// Checks a control box: same length as the model's controls, finite, lower <= upper.
pub fn check_box(lower: &[f64], upper: &[f64], m: usize) -> Result<()> {
    if lower.len() != m {
        return Err(Error::input(
            "control.lower",
            format!("has {} entries, the model has {m} controls", lower.len()),
        ));
    }
    if upper.len() != m {
        return Err(Error::input(
            "control.upper",
            format!("has {} entries, the model has {m} controls", upper.len()),
        ));
    }
    for j in 0..m {
        if !lower[j].is_finite() || !upper[j].is_finite() {
            return Err(Error::input(
                format!("control.lower/upper[{j}]"),
                "must be finite numbers",
            ));
        }
        if lower[j] > upper[j] {
            return Err(Error::input(
                format!("control.lower[{j}]"),
                format!(
                    "lower bound {} is above upper bound {}: swap them",
                    lower[j], upper[j]
                ),
            ));
        }
    }
    Ok(())
}
