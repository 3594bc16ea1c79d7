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
pub use lanes::MAX_LANES;
use lanes::{Lanes, Lanes9, LANES};
use std::ops::Range;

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

    /// Number of states n. The default builds [`System::states`] (names and units) to count
    /// them: the integrators and the NLP ask at every residual, so every built-in model gives its
    /// count directly (no allocation); a model must keep the two consistent.
    fn n_states(&self) -> usize {
        self.states().len()
    }
    /// Number of controls m (the default builds [`System::controls`]; see [`System::n_states`]).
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

/// The lanes one dual evaluation of a chunk of `k` directions computes: num-dual's scalar dual
/// for one, a [`Lanes`] of nine for nine and of eight (the unused ones zero) otherwise. Its cost
/// is about a fixed part plus a part per lane computed (ODIN's rhs alone, callgrind: 1,485 Ir
/// with the scalar dual, 4,805 with 8 lanes, 5,089 with 9, 8,374 with 16, 9,021 with 17).
pub fn lanes_computed(k: usize) -> usize {
    match k {
        1 => 1,
        MAX_LANES => MAX_LANES,
        _ => LANES,
    }
}

/// `count` directions (0..count) in consecutive chunks of at most [`MAX_LANES`], one dual
/// evaluation each: the fewest evaluations (ceil(count / 9), at least one, which gives F), and
/// among the plans with that many the fewest lanes computed ([`lanes_computed`]): the nines
/// first, then the chunks of 2..=8 (as even as can be), then those of one. E.g. ODIN's 17
/// integrated directions as 9 + 8, its 9 columns of A in one, 16 as 8 + 8, 10 as 9 + 1, 20 as
/// 7 + 7 + 6. Every lane is computed on its own, so any plan gives bitwise the same columns.
pub fn lane_chunks(count: usize) -> impl Iterator<Item = Range<usize>> + Clone {
    let chunks = count.div_ceil(MAX_LANES).max(1);
    // (nines, chunks of 2..=8, ones) with the fewest lanes computed; count = 0: one empty chunk.
    let mut plan = (0, 1, 0);
    let mut fewest = usize::MAX;
    for nines in 0..=chunks {
        for ones in 0..=chunks - nines {
            let eights = chunks - nines - ones;
            let Some(rest) = count.checked_sub(MAX_LANES * nines + ones) else {
                continue;
            };
            let fits = if eights == 0 {
                rest == 0
            } else {
                (2 * eights..=LANES * eights).contains(&rest)
            };
            let lanes = MAX_LANES * nines + LANES * eights + ones;
            if fits && lanes < fewest {
                (plan, fewest) = ((nines, eights, ones), lanes);
            }
        }
    }
    let (nines, eights, _) = plan;
    let rest = count.saturating_sub(MAX_LANES * nines + plan.2);
    let width = move |c: usize| match c.checked_sub(nines) {
        None => MAX_LANES,
        Some(e) if e < eights => rest / eights + usize::from(e < rest % eights),
        Some(_) => 1,
    };
    (0..chunks).scan(0, move |start, c| {
        let r = *start..*start + width(c);
        *start = r.end;
        Some(r)
    })
}

/// A dual number whose tangent is a fixed number of f64 lanes: num-dual's scalar dual (one) and
/// [`Lanes`], the types of the chunks of [`lane_chunks`].
trait LaneDual: Scalar {
    /// The value and the lanes.
    fn parts(&self) -> (f64, &[f64]);
    /// The value and the lanes, to seed in place (a fresh dual per entry cost as much as the
    /// model's own arithmetic on ODIN).
    fn parts_mut(&mut self) -> (&mut f64, &mut [f64]);
}

impl LaneDual for Dual64 {
    fn parts(&self) -> (f64, &[f64]) {
        (self.re, std::slice::from_ref(&self.eps))
    }
    fn parts_mut(&mut self) -> (&mut f64, &mut [f64]) {
        (&mut self.re, std::slice::from_mut(&mut self.eps))
    }
}

impl<const L: usize> LaneDual for Lanes<f64, L>
where
    Lanes<f64, L>: Scalar,
{
    fn parts(&self) -> (f64, &[f64]) {
        (self.re, &self.eps.0)
    }
    fn parts_mut(&mut self) -> (&mut f64, &mut [f64]) {
        (&mut self.re, &mut self.eps.0)
    }
}

/// The dual numbers of one lane width: the state, the controls and F.
struct LaneBuffers<D> {
    x: Vec<D>,
    u: Vec<D>,
    res: Vec<D>,
}

impl<D> Default for LaneBuffers<D> {
    fn default() -> Self {
        LaneBuffers {
            x: vec![],
            u: vec![],
            res: vec![],
        }
    }
}

/// The dual-number buffers of [`tangents_in`], [`tangents_lanes`] and [`jacobian_columns`], one
/// set per lane width of [`lane_chunks`], allocated on first use and reused by every call (the
/// integrators' stages call them four times per step).
#[derive(Default)]
pub struct TangentWork {
    one: LaneBuffers<Dual64>,
    eight: LaneBuffers<Lanes<f64, LANES>>,
    nine: LaneBuffers<Lanes9<f64>>,
}

/// `$body` with `$b` the buffers of `$work` of the lane width of a chunk of `$k` directions
/// ([`lanes_computed`]): one piece of code, compiled for each width.
macro_rules! with_lanes {
    ($work:expr, $k:expr, $b:ident => $body:expr) => {
        match lanes_computed($k) {
            1 => {
                let $b = &mut $work.one;
                $body
            }
            MAX_LANES => {
                let $b = &mut $work.nine;
                $body
            }
            _ => {
                let $b = &mut $work.eight;
                $body
            }
        }
    };
}

/// F(x, u, t) and its exact Jacobians A = dF/dx (n x n) and B = dF/du (n x m), by forward-mode
/// vector dual numbers: the n + m input directions in the chunks of [`lane_chunks`], one
/// evaluation each (ceil((n + m) / 9) evaluations, against n + m with scalar duals: 3 instead
/// of 20 for ODIN).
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
/// requested inputs in the chunks of [`lane_chunks`], one dual evaluation each (A alone for
/// ODIN, 12 columns: 2 evaluations instead of the 3 of [`jacobians`]). Every lane is computed
/// independently, so each column is bitwise the one [`jacobians`] gives.
pub fn jacobian_columns<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
    dirs: Range<usize>,
) -> Result<(DVector<f64>, DMatrix<f64>, DMatrix<f64>)> {
    if let Some((a, b)) = sys.lti_matrices() {
        // Linear time-invariant: the Jacobians are the model's matrices.
        let f = a * DVector::from_column_slice(x) + b * DVector::from_column_slice(u);
        return Ok((f, a.clone(), b.clone()));
    }
    let (n, m) = (x.len(), u.len());
    let dirs = dirs.start.min(n + m)..dirs.end.min(n + m);
    let mut fab = (
        DVector::zeros(n),
        DMatrix::zeros(n, n),
        DMatrix::zeros(n, m),
    );
    let mut work = TangentWork::default();
    for c in lane_chunks(dirs.len()) {
        let inputs = dirs.start + c.start..dirs.start + c.end;
        with_lanes!(work, c.len(), b => jacobian_chunk(b, sys, x, u, t, inputs, &mut fab))?;
    }
    Ok(fab)
}

/// The columns `inputs` (at most the lanes of `D`) of [A B] into `a` and `b` of `fab` =
/// (F, A, B), and F(x, u, t) into its F: input `inputs.start + l` is lane l.
fn jacobian_chunk<D: LaneDual, S: System + ?Sized>(
    bufs: &mut LaneBuffers<D>,
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
    inputs: Range<usize>,
    (f, a, b): &mut (DVector<f64>, DMatrix<f64>, DMatrix<f64>),
) -> Result<()> {
    let n = x.len();
    let unit = |v: &mut Vec<D>, values: &[f64], offset: usize| {
        v.clear();
        v.extend(values.iter().enumerate().map(|(j, &vj)| {
            let mut d = D::from(vj);
            if inputs.contains(&(offset + j)) {
                d.parts_mut().1[offset + j - inputs.start] = 1.0;
            }
            d
        }));
    };
    unit(&mut bufs.x, x, 0);
    unit(&mut bufs.u, u, n);
    bufs.res.resize(n, D::from(0.0));
    sys.rhs(&bufs.x, &bufs.u, t, &mut bufs.res)?;
    for (i, r) in bufs.res.iter().enumerate() {
        let (re, eps) = r.parts();
        f[i] = re;
        for (j, &e) in inputs.clone().zip(eps) {
            if j < n {
                a[(i, j)] = e;
            } else {
                b[(i, j - n)] = e;
            }
        }
    }
    Ok(())
}

/// F(x, u, t) and the directional derivatives A dx_k + B du_k for k directions, by the same
/// dual numbers as [`jacobians`] but seeded with the directions themselves, so the variational
/// equations Phi' = A Phi, Psi' = A Psi + B need no Jacobian and no matrix product.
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

/// [`tangents`] with the buffers of `work`: no allocation once they have the model's sizes. The
/// directions in the chunks of [`lane_chunks`], one dual evaluation each.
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
    let k = dx.len().checked_div(x.len()).unwrap_or(0);
    for dirs in lane_chunks(k) {
        with_lanes!(work, dirs.len(), b => tangents_chunk(b, sys, x, u, t, (dx, du), dirs, f, out))?;
    }
    Ok(())
}

/// The chunk `dirs` of [`tangents_in`]: direction `dirs.start + l` is lane l.
#[allow(clippy::too_many_arguments)]
fn tangents_chunk<D: LaneDual, S: System + ?Sized>(
    bufs: &mut LaneBuffers<D>,
    sys: &S,
    x: &[f64],
    u: &[f64],
    t: f64,
    (dx, du): (&[f64], &[f64]),
    dirs: Range<usize>,
    f: &mut [f64],
    out: &mut [f64],
) -> Result<()> {
    let n = x.len();
    seed_column_major(&mut bufs.x, x, dx, dirs.clone());
    seed_column_major(&mut bufs.u, u, du, dirs.clone());
    bufs.res.resize(n, D::from(0.0));
    sys.rhs(&bufs.x, &bufs.u, t, &mut bufs.res)?;
    for (i, r) in bufs.res.iter().enumerate() {
        let (re, eps) = r.parts();
        f[i] = re;
        for (j, &e) in dirs.clone().zip(eps) {
            out[j * n + i] = e;
        }
    }
    Ok(())
}

/// `v[i]` = values[i] with lanes 0..dirs.len() from directions `dirs` of `dir` (dim x k,
/// column-major: `dir[j * dim + i]`), the other lanes 0.
fn seed_column_major<D: LaneDual>(v: &mut Vec<D>, values: &[f64], dir: &[f64], dirs: Range<usize>) {
    let dim = values.len();
    v.resize(dim, D::from(0.0));
    for (i, vi) in v.iter_mut().enumerate() {
        let (re, eps) = vi.parts_mut();
        *re = values[i];
        for (l, e) in eps.iter_mut().enumerate() {
            *e = if l < dirs.len() {
                dir[(dirs.start + l) * dim + i]
            } else {
                0.0
            };
        }
    }
}

/// `v[i]` = values[i] with lanes 0..k from `dir` (lane-major: `dir[i * k + l]`), the other
/// lanes 0.
#[inline(always)]
fn seed_lane_major<D: LaneDual>(v: &mut Vec<D>, values: &[f64], dir: &[f64], k: usize) {
    v.resize(values.len(), D::from(0.0));
    for (i, vi) in v.iter_mut().enumerate() {
        let (re, eps) = vi.parts_mut();
        *re = values[i];
        copy_lanes(eps, &dir[i * k..(i + 1) * k]);
    }
}

/// `lanes[..k]` = `src` (k = src.len() <= lanes.len()), the other lanes 0. A full chunk (k the
/// lanes' width, as [`lane_chunks`] mostly plans) copies a length known at compile time, which
/// the compiler inlines: `copy_from_slice` of the run-time k is a call of memcpy per component,
/// dearer than the copy itself (ODIN's `odin_solve 2`: 11.8e6 calls, 153e6 instructions).
#[inline(always)]
fn copy_lanes(lanes: &mut [f64], src: &[f64]) {
    if src.len() == lanes.len() {
        lanes.copy_from_slice(src);
    } else {
        let k = src.len();
        lanes[..k].copy_from_slice(src);
        lanes[k..].fill(0.0);
    }
}

impl TangentWork {
    /// Seeds the controls of the following [`tangents_lanes`] calls: the value u and k <=
    /// [`MAX_LANES`] directions du, lane-major (`du[j * k + l]`: control j in direction l), the
    /// other lanes 0. Set once per piece of a PWC control, where u and the directions stay the
    /// same.
    pub fn set_controls(&mut self, u: &[f64], du: &[f64], k: usize) {
        with_lanes!(self, k, b => seed_lane_major(&mut b.u, u, du, k))
    }
}

/// F(x, u, t) into `f` and the k = `dx.len() / n` <= [`MAX_LANES`] directional derivatives
/// A dx_l + B du_l into `out`, the directions lane-major (`dx[i * k + l]`, `out[i * k + l]`:
/// component i of direction l), with u and du from [`TangentWork::set_controls`]: one dual
/// evaluation of the width of [`lanes_computed`] (one direction: num-dual's scalar dual, whose
/// rounding is that of one lane, the same chain rules). The same evaluation as [`tangents_in`]
/// (bitwise the same results), without its strided gathers and scatters: each component's lanes
/// are contiguous, for the variational equations of [`crate::integrate::final_sensitivities`].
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
    debug_assert!(k <= MAX_LANES);
    with_lanes!(work, k, b => lanes_chunk(b, sys, x, t, dx, k, f, out))
}

/// [`tangents_lanes`] in the buffers of its width.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn lanes_chunk<D: LaneDual, S: System + ?Sized>(
    bufs: &mut LaneBuffers<D>,
    sys: &S,
    x: &[f64],
    t: f64,
    dx: &[f64],
    k: usize,
    f: &mut [f64],
    out: &mut [f64],
) -> Result<()> {
    let n = x.len();
    seed_lane_major(&mut bufs.x, x, dx, k);
    bufs.res.resize(n, D::from(0.0));
    sys.rhs(&bufs.x, &bufs.u, t, &mut bufs.res)?;
    for (i, r) in bufs.res.iter().enumerate() {
        let (re, eps) = r.parts();
        f[i] = re;
        let w = eps.len();
        if k == w {
            // A full chunk: a copy of a compile-time length ([`copy_lanes`]).
            out[i * w..(i + 1) * w].copy_from_slice(eps);
        } else {
            out[i * k..(i + 1) * k].copy_from_slice(&eps[..k]);
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::odin::Odin;

    #[test]
    fn lane_chunks_take_the_fewest_evaluations_then_the_fewest_lanes() {
        let plan = |count| lane_chunks(count).collect::<Vec<_>>();
        let widths = |count| lane_chunks(count).map(|c| c.len()).collect::<Vec<_>>();
        // ODIN: its 17 integrated directions, its 9 columns of A beyond the positions, A, [A B].
        assert_eq!(widths(17), [9, 8]);
        assert_eq!(widths(9), [9]);
        assert_eq!(widths(12), [6, 6]);
        assert_eq!(widths(20), [7, 7, 6]);
        assert_eq!(widths(16), [8, 8]);
        assert_eq!(widths(10), [9, 1]);
        assert_eq!(widths(19), [9, 9, 1]);
        assert_eq!(widths(1), [1]);
        assert_eq!(widths(0), [0]);
        for count in 0..=40 {
            let p = plan(count);
            assert_eq!(p.len(), count.div_ceil(MAX_LANES).max(1), "{count}");
            assert_eq!((p[0].start, p[p.len() - 1].end), (0, count));
            assert!(p.windows(2).all(|w| w[0].end == w[1].start));
            assert!(p.iter().all(|c| c.len() <= MAX_LANES));
            // No composition of count into as many chunks computes fewer lanes.
            let lanes = |widths: &mut dyn Iterator<Item = usize>| -> usize {
                widths.map(lanes_computed).sum()
            };
            let planned = lanes(&mut p.iter().map(|c| c.len()));
            let mut widths = vec![1; p.len()];
            loop {
                if count > 0 && widths.iter().sum::<usize>() == count {
                    assert!(
                        planned <= lanes(&mut widths.iter().copied()),
                        "{count}: {widths:?}"
                    );
                }
                let Some(i) = widths.iter().position(|&w| w < MAX_LANES) else {
                    break;
                };
                widths[..i].fill(1);
                widths[i] += 1;
            }
        }
    }

    /// A derivative is bitwise the same whatever chunk computes it: alone (num-dual's scalar
    /// dual), among 8 or 9 lanes, by [`tangents_in`], [`tangents_lanes`] or
    /// [`jacobian_columns`], at ODIN states and controls across its range.
    #[test]
    fn every_lane_width_gives_bitwise_the_same_derivatives() {
        let odin = Odin::default();
        let (n, m) = (odin.n_states(), odin.n_controls());
        let tmax = odin.control_bounds().1[0];
        let mut rng = crate::optimize::SplitMix(0x2545_f491_4f6c_dd1d);
        let mut next = move || rng.next_f64() * 2.0 - 1.0;
        let bits = |v: &[f64]| v.iter().map(|e| e.to_bits()).collect::<Vec<_>>();
        for _ in 0..50 {
            let x: Vec<f64> = (0..n)
                .map(|i| next() * if (3..6).contains(&i) { 1.4 } else { 3.0 })
                .collect();
            let u: Vec<f64> = (0..m).map(|_| next() * tmax).collect();
            // Nine directions, column-major, and each alone.
            let (dx, du): (Vec<f64>, Vec<f64>) = (
                (0..9 * n).map(|_| next()).collect(),
                (0..9 * m).map(|_| next()).collect(),
            );
            let mut alone = vec![0.0; 9 * n];
            let mut f1 = vec![0.0; n];
            for l in 0..9 {
                let (dxl, dul) = (&dx[l * n..(l + 1) * n], &du[l * m..(l + 1) * m]);
                tangents(
                    &odin,
                    &x,
                    &u,
                    0.0,
                    dxl,
                    dul,
                    &mut f1,
                    &mut alone[l * n..(l + 1) * n],
                )
                .unwrap();
            }
            for k in [8, 9] {
                let (mut f, mut out) = (vec![0.0; n], vec![0.0; k * n]);
                tangents(
                    &odin,
                    &x,
                    &u,
                    0.0,
                    &dx[..k * n],
                    &du[..k * m],
                    &mut f,
                    &mut out,
                )
                .unwrap();
                assert_eq!(
                    (bits(&f), bits(&out)),
                    (bits(&f1), bits(&alone[..k * n])),
                    "{k}"
                );
                // The same lane-major.
                let major = |d: &[f64], dim: usize| -> Vec<f64> {
                    (0..dim * k).map(|r| d[(r % k) * dim + r / k]).collect()
                };
                let mut work = TangentWork::default();
                work.set_controls(&u, &major(&du, m), k);
                tangents_lanes(&mut work, &odin, &x, 0.0, &major(&dx, n), &mut f, &mut out)
                    .unwrap();
                assert_eq!((bits(&f), bits(&out)), (bits(&f1), bits(&major(&alone, n))));
            }
            // [A B] in chunks of 7, 7, 6; the 9 columns of A beyond the positions in one;
            // each column alone.
            let (f, a, b) = jacobians(&odin, &x, &u, 0.0).unwrap();
            assert_eq!(bits(f.as_slice()), bits(&f1));
            let (_, a9, _) = jacobian_columns(&odin, &x, &u, 0.0, 3..12).unwrap();
            assert_eq!(bits(&a.as_slice()[3 * n..]), bits(&a9.as_slice()[3 * n..]));
            for j in 0..n + m {
                let (_, aj, bj) = jacobian_columns(&odin, &x, &u, 0.0, j..j + 1).unwrap();
                let (col, colj) = if j < n {
                    (a.column(j), aj.column(j))
                } else {
                    (b.column(j - n), bj.column(j - n))
                };
                assert_eq!(bits(col.as_slice()), bits(colj.as_slice()), "column {j}");
            }
        }
    }
}
