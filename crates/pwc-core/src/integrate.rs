//! Numerical integration of x' = F(x, u(t), t) under zero-order-hold controls, and exact
//! sensitivities of the final state of a PWC control.
//!
//! Integration runs segment by segment between the knots of the control (PWC switching times and
//! reference breakpoints), so no step ever crosses a discontinuity of u. Two methods:
//! fixed-step classical RK4 (steps on the global grid k * step_s, cut at the knots; the default,
//! and the one the NLP uses because the discrete map is then continuous in the switching times),
//! and adaptive Dormand-Prince 5(4) with step-size control (written here: the crates with DOPRI
//! either pull a second nalgebra or cannot restart cleanly at every control knot with our augmented
//! sensitivity state; the method is 40 lines).
//!
//! Sensitivities (for the NLP of Section III.B): on piece i with constant u_i the state transition
//! matrix Phi' = A Phi and the control sensitivity Psi' = A Psi + B (A = dF/dx, B = dF/du exact, by
//! dual numbers) are integrated with the state. Then
//!   dx(T)/du_i = Phi(T, t_{i+1}) Psi_i(t_{i+1}),
//!   dx(T)/dt_i = Phi(T, t_i) (F(x(t_i), u_{i-1}, t_i) - F(x(t_i), u_i, t_i)).
//! Integrated by the same Runge-Kutta scheme as the state, these are the exact derivatives of the
//! discrete map with respect to the values (internal differentiation), and accurate to the
//! integration error with respect to the times.
//!
//! Models with rate-limited controls ([`System::rate_limits`], e.g. the float's vertical speed)
//! are integrated under the applied control, continuous and piecewise affine, with its kinks as
//! knots: [`rate_limited`].

use crate::error::{Error, Result};
use crate::signal::{Pwc, Signal};
use crate::system::{eval, System};
use nalgebra::{DMatrix, DMatrixView, DVector};

mod directions;
mod grid;
pub mod linear;
pub mod rate_limited;
mod variational;

pub(crate) use grid::Rk4Grid;

/// Integration method (solver settings, kept apart from problem data).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Method {
    /// Classical RK4 with steps of at most `step_s` seconds inside each control segment.
    Rk4 { step_s: f64 },
    /// Dormand-Prince 5(4), relative and absolute tolerances, first step and maximum step (s).
    Dopri {
        rtol: f64,
        atol: f64,
        max_step_s: f64,
    },
}

impl Method {
    /// Checks the settings.
    pub fn check(&self) -> Result<()> {
        match *self {
            Method::Rk4 { step_s } if !(step_s > 0.0 && step_s.is_finite()) => Err(Error::input(
                "integrator.step_s",
                format!("must be a positive number of seconds, got {step_s}"),
            )),
            Method::Dopri {
                rtol,
                atol,
                max_step_s,
            } if !(rtol > 0.0 && atol > 0.0 && max_step_s > 0.0) => Err(Error::input(
                "integrator",
                "rtol, atol and max_step_s must be positive",
            )),
            _ => Ok(()),
        }
    }
}

/// A trajectory: the state at every step point, with F there for cubic-Hermite dense output.
#[derive(Debug, Clone, Default)]
pub struct Trajectory {
    /// Step points (s), strictly increasing; every control knot up to the end is one of them.
    pub t: Vec<f64>,
    /// States at `t`.
    pub x: Vec<Vec<f64>>,
    /// F at `t[k]` with the control of the step that starts there (the last entry: of the step that ends there).
    pub f_start: Vec<Vec<f64>>,
    /// F at `t[k]` with the control of the step that ends there (the first entry: of the step that starts there).
    pub f_end: Vec<Vec<f64>>,
}

impl Trajectory {
    /// The final state.
    pub fn final_state(&self) -> &[f64] {
        self.x.last().unwrap()
    }

    /// The state at time `t` by cubic Hermite interpolation inside the step holding it
    /// (accurate to O(h^4)); clamped to the ends.
    pub fn sample(&self, t: f64) -> Vec<f64> {
        let k = self.t.partition_point(|&s| s <= t);
        if k == 0 {
            return self.x[0].clone();
        }
        if k >= self.t.len() {
            return self.final_state().to_vec();
        }
        let (t0, t1) = (self.t[k - 1], self.t[k]);
        let h = t1 - t0;
        let s = (t - t0) / h;
        let (s2, s3) = (s * s, s * s * s);
        let (h00, h10, h01, h11) = (
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        );
        (0..self.x[0].len())
            .map(|i| {
                h00 * self.x[k - 1][i]
                    + h10 * h * self.f_start[k - 1][i]
                    + h01 * self.x[k][i]
                    + h11 * h * self.f_end[k][i]
            })
            .collect()
    }

    /// States on a time grid.
    pub fn sample_grid(&self, times: &[f64]) -> Vec<Vec<f64>> {
        times.iter().map(|&t| self.sample(t)).collect()
    }
}

/// The segments [a, b] of [0, t_end] between consecutive knots of the given signals. Knots
/// closer than 1e-12 max(t_end, 1) s to each other or to the ends are merged; the ends 0 and
/// `t_end` are always kept, so there is at least one segment even for a horizon below that
/// tolerance.
pub fn segments(t_end: f64, knot_sets: &[&[f64]]) -> Vec<(f64, f64)> {
    let tol = 1e-12 * t_end.max(1.0);
    let mut inner: Vec<f64> = knot_sets
        .iter()
        .flat_map(|k| k.iter().copied())
        .filter(|&t| t > tol && t < t_end - tol)
        .collect();
    inner.sort_by(|a, b| a.total_cmp(b));
    inner.dedup_by(|a, b| (*a - *b).abs() <= tol);
    let mut ts = Vec::with_capacity(inner.len() + 2);
    ts.push(0.0);
    ts.extend(inner);
    ts.push(t_end);
    ts.windows(2).map(|w| (w[0], w[1])).collect()
}

fn check_finite(
    y: &[f64],
    n: usize,
    t: f64,
    names: &dyn Fn(usize) -> String,
    previous: &[f64],
) -> Result<()> {
    if let Some(i) = y[..n].iter().position(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            t_s: t,
            state: names(i),
            value: y[i],
            previous: previous.get(i).copied().unwrap_or(f64::NAN),
        });
    }
    Ok(())
}

/// The buffers of [`integrate_segment`] (OpEn's cache pattern): built once per simulation (or
/// per chunk of the variational equations) and reused by every segment and step, so the
/// per-step work allocates nothing once they have the state's size. `f` is F at the current
/// step point, `next` the state at the step's end (swapped with the caller's state after each
/// step, which keeps the state at its start for the caller's checks without a copy), and
/// `k2`, `k3`, `k4`, `tmp` the stages of [`rk4_step`].
#[derive(Debug, Default)]
pub(crate) struct SegmentWork {
    f: Vec<f64>,
    next: Vec<f64>,
    k2: Vec<f64>,
    k3: Vec<f64>,
    k4: Vec<f64>,
    tmp: Vec<f64>,
}

impl SegmentWork {
    /// Every buffer of length `d` (allocates only when `d` grows past the buffers' capacity).
    fn fit(&mut self, d: usize) {
        for v in [
            &mut self.f,
            &mut self.next,
            &mut self.k2,
            &mut self.k3,
            &mut self.k4,
            &mut self.tmp,
        ] {
            v.resize(d, 0.0);
        }
    }
}

/// The stage buffers of one RK4 step (borrowed from a [`SegmentWork`]).
struct Rk4Stages<'a> {
    k2: &'a mut [f64],
    k3: &'a mut [f64],
    k4: &'a mut [f64],
    tmp: &'a mut [f64],
}

/// One classical RK4 step of y' = rhs(t, y) from (t, y) with step h: `k1` is rhs(t, y)
/// already computed; `out` becomes y(t + h) (the arithmetic of y += h/6 (k1 + 2 k2 + 2 k3 + k4)
/// written into `out`). No allocation (the stages live in `w`).
#[inline(always)]
fn rk4_step<R>(
    rhs: &mut R,
    t: f64,
    y: &[f64],
    k1: &[f64],
    h: f64,
    w: Rk4Stages<'_>,
    out: &mut [f64],
) -> Result<()>
where
    R: FnMut(f64, &[f64], &mut [f64]) -> Result<()>,
{
    let Rk4Stages { k2, k3, k4, tmp } = w;
    for i in 0..y.len() {
        tmp[i] = y[i] + 0.5 * h * k1[i];
    }
    rhs(t + 0.5 * h, tmp, k2)?;
    for i in 0..y.len() {
        tmp[i] = y[i] + 0.5 * h * k2[i];
    }
    rhs(t + 0.5 * h, tmp, k3)?;
    for i in 0..y.len() {
        tmp[i] = y[i] + h * k3[i];
    }
    rhs(t + h, tmp, k4)?;
    for i in 0..y.len() {
        out[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    Ok(())
}

// Dormand-Prince 5(4) tableau.
const DP_C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const DP_A: [[f64; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
// 5th-order weights are DP_A[6] (FSAL); error weights = b5 - b4.
const DP_E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// One Dormand-Prince attempt: returns (y_new, f_new, error norm scaled by the tolerances).
fn dopri_try<R>(
    rhs: &mut R,
    t: f64,
    y: &[f64],
    k1: &[f64],
    h: f64,
    rtol: f64,
    atol: f64,
) -> Result<(Vec<f64>, Vec<f64>, f64)>
where
    R: FnMut(f64, &[f64], &mut [f64]) -> Result<()>,
{
    let d = y.len();
    let mut k: Vec<Vec<f64>> = vec![k1.to_vec()];
    let mut tmp = vec![0.0; d];
    for s in 1..7 {
        for i in 0..d {
            let mut acc = y[i];
            for (j, kj) in k.iter().enumerate() {
                acc += h * DP_A[s][j] * kj[i];
            }
            tmp[i] = acc;
        }
        let mut ks = vec![0.0; d];
        rhs(t + DP_C[s] * h, &tmp, &mut ks)?;
        k.push(ks);
    }
    // tmp now holds the 5th-order solution (stage 7 is evaluated at it: FSAL).
    let mut err = 0.0;
    for i in 0..d {
        let e: f64 = h * (0..7).map(|s| DP_E[s] * k[s][i]).sum::<f64>();
        let sc = atol + rtol * y[i].abs().max(tmp[i].abs());
        err += (e / sc).powi(2);
    }
    let err = (err / d as f64).sqrt();
    Ok((tmp, k.pop().unwrap(), err))
}

/// Integrates y' = rhs(t, y) over [a, b] (one control segment) with `method` from y = y(a),
/// in place (y becomes y(b)), the buffers in `work`, calling `record(t, y, f_end_of_step,
/// y_at_step_start)` after every step. RK4 allocates nothing once `work` has y's size.
/// Compiled for AVX2 too, and run so where the processor has it (the stages' loops 4 to an
/// instruction; the same numbers, as for [`crate::models::odin::Odin`]'s rhs).
fn integrate_segment<R, C>(
    rhs: &mut R,
    a: f64,
    b: f64,
    y: &mut Vec<f64>,
    method: Method,
    work: &mut SegmentWork,
    record: C,
) -> Result<()>
where
    R: FnMut(f64, &[f64], &mut [f64]) -> Result<()>,
    C: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the processor has AVX2 (tested just above).
        return unsafe { integrate_segment_avx2(rhs, a, b, y, method, work, record) };
    }
    integrate_segment_portable(rhs, a, b, y, method, work, record)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn integrate_segment_avx2<R, C>(
    rhs: &mut R,
    a: f64,
    b: f64,
    y: &mut Vec<f64>,
    method: Method,
    work: &mut SegmentWork,
    record: C,
) -> Result<()>
where
    R: FnMut(f64, &[f64], &mut [f64]) -> Result<()>,
    C: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    integrate_segment_portable(rhs, a, b, y, method, work, record)
}

#[inline(always)]
fn integrate_segment_portable<R, C>(
    rhs: &mut R,
    a: f64,
    b: f64,
    y: &mut Vec<f64>,
    method: Method,
    work: &mut SegmentWork,
    mut record: C,
) -> Result<()>
where
    R: FnMut(f64, &[f64], &mut [f64]) -> Result<()>,
    C: FnMut(f64, &[f64], &[f64], &[f64]) -> Result<()>,
{
    work.fit(y.len());
    rhs(a, y, &mut work.f)?;
    match method {
        Method::Rk4 { step_s } => {
            // Steps on the global grid k * step_s, cut at the segment's ends: as a knot moves,
            // the two steps beside it change length continuously (a step shrinking to zero
            // vanishes), so the discrete map is continuous in the switching times; equal steps
            // per segment would jump whenever their count changed.
            let SegmentWork {
                f,
                next,
                k2,
                k3,
                k4,
                tmp,
            } = work;
            for (t, t1) in Rk4Grid::new(a, b, step_s) {
                let stages = Rk4Stages { k2, k3, k4, tmp };
                rk4_step(rhs, t, y, f, t1 - t, stages, next)?;
                std::mem::swap(y, next);
                rhs(t1, y, f)?;
                record(t1, y, f, next)?;
            }
        }
        Method::Dopri {
            rtol,
            atol,
            max_step_s,
        } => {
            let mut t = a;
            let mut h = (b - a).min(max_step_s).min(0.01 * (b - a).max(1e-3));
            let mut rejects = 0usize;
            while t < b {
                let last = t + h >= b - 1e-12 * b.abs().max(1.0);
                let hh = if last { b - t } else { h };
                let (yn, fnew, err) = dopri_try(rhs, t, y, &work.f, hh, rtol, atol)?;
                let fac = if !err.is_finite() {
                    0.2
                } else if err > 0.0 {
                    (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
                } else {
                    5.0
                };
                if (err.is_finite() && err <= 1.0) || hh < 1e-12 * (b - a).max(1.0) {
                    t = if last { b } else { t + hh };
                    let previous = std::mem::replace(y, yn);
                    work.f = fnew;
                    record(t, y, &work.f, &previous)?;
                    h = (hh * fac).min(max_step_s);
                    rejects = 0;
                } else {
                    h = hh * fac;
                    rejects += 1;
                    if rejects > 50 {
                        return Err(Error::Solve(format!(
                            "adaptive integration could not meet its tolerance at t = {t} s"
                        )));
                    }
                }
            }
        }
    }
    Ok(())
}

/// The name of component i of a state (beyond the model's states: "sensitivity component i"),
/// for an error message: the model's names are built only when one is asked for, not at every
/// simulation.
fn state_namer<S: System + ?Sized>(sys: &S) -> impl Fn(usize) -> String + '_ {
    move |i| {
        sys.states()
            .into_iter()
            .nth(i)
            .map(|q| q.name)
            .unwrap_or_else(|| format!("sensitivity component {i}"))
    }
}

/// Simulates x' = F(x, u(t), t) from x(0) = x0 on [0, t_end] under the zero-order-hold control `u`
/// (the applied control of [`rate_limited`] where the model has [`System::rate_limits`]).
pub fn simulate<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    u: &Signal,
    t_end: f64,
    method: Method,
) -> Result<Trajectory> {
    method.check()?;
    if !(t_end > 0.0 && t_end.is_finite()) {
        return Err(Error::input(
            "horizon",
            format!("must be a positive number of seconds, got {t_end}"),
        ));
    }
    u.check_covers(t_end, "control")?;
    let n = sys.n_states();
    if x0.len() != n {
        return Err(Error::input(
            "x0",
            format!("has {} entries, the model has {n} states", x0.len()),
        ));
    }
    check_finite(x0, n, 0.0, &state_namer(sys), x0)?;
    if let Some(limits) = sys.rate_limits() {
        let (knots, values) = rate_limited::cut(&u.knots, &u.values, t_end);
        let ap = rate_limited::applied(&knots, &values, &limits);
        let spans: Vec<(f64, f64)> = ap.stretches.iter().map(|s| (s.a, s.b)).collect();
        return simulate_spans(sys, x0, &spans, method, |k, t, v| ap.stretches[k].at(t, v));
    }
    let spans = segments(t_end, &[&u.knots]);
    let held: Vec<Vec<f64>> = spans
        .iter()
        .map(|&(a, b)| u.value_at(0.5 * (a + b)).to_vec())
        .collect();
    simulate_spans(sys, x0, &spans, method, |k, _, v| {
        v.copy_from_slice(&held[k])
    })
}

/// Integrates from x0 over consecutive spans [a, b], the control on span k at time t given by
/// `control(k, t, u)`, recording every step.
fn simulate_spans<S, U>(
    sys: &S,
    x0: &[f64],
    spans: &[(f64, f64)],
    method: Method,
    control: U,
) -> Result<Trajectory>
where
    S: System + ?Sized,
    U: Fn(usize, f64, &mut [f64]),
{
    let (n, m) = (sys.n_states(), sys.n_controls());
    let names = state_namer(sys);
    let mut tr = Trajectory::default();
    let mut x = x0.to_vec();
    let mut uv = vec![0.0; m];
    let mut work = SegmentWork::default();
    for (k, &(a, b)) in spans.iter().enumerate() {
        let mut rhs = |t: f64, y: &[f64], dy: &mut [f64]| {
            control(k, t, &mut uv);
            sys.rhs(y, &uv, t, dy)
        };
        let mut f0 = vec![0.0; n];
        rhs(a, &x, &mut f0)?;
        if tr.t.is_empty() {
            tr.t.push(a);
            tr.x.push(x.clone());
            tr.f_end.push(f0.clone());
            tr.f_start.push(f0);
        } else {
            *tr.f_start.last_mut().unwrap() = f0;
        }
        let mut failed_step = None;
        let ran = integrate_segment(
            &mut rhs,
            a,
            b,
            &mut x,
            method,
            &mut work,
            |t, y, f, previous| {
                let t0 = *tr.t.last().expect("x0 recorded");
                check_finite(y, n, t, &names, previous)
                    .inspect_err(|_| failed_step = Some((t0, t, previous.to_vec())))?;
                tr.t.push(t);
                tr.x.push(y.to_vec());
                tr.f_start.push(f.to_vec());
                tr.f_end.push(f.to_vec());
                Ok(())
            },
        );
        match (ran, failed_step) {
            (Err(e @ Error::NonFinite { .. }), Some((t0, t1, y0))) => {
                // Name the state whose own derivative failed, not the first one it spread to
                // (`x`: the state at the step's end).
                let rk4 = matches!(method, Method::Rk4 { .. });
                let origin = rk4.then(|| nonfinite_origin(&mut rhs, t0, t1 - t0, &y0, n));
                return Err(match origin.flatten() {
                    Some(i) if !x[i].is_finite() => Error::NonFinite {
                        t_s: t1,
                        state: names(i),
                        value: x[i],
                        previous: y0[i],
                    },
                    _ => e,
                });
            }
            (ran, _) => ran?,
        }
    }
    Ok(tr)
}

/// The state whose derivative became NaN or infinite first in the RK4 step from `y0` at `t0`
/// over `h`, its stages replayed in order, if one did from a finite stage point: the one whose
/// expression divided by zero or left its domain. The step's end spreads that to the states
/// that read it (x' = v makes x infinite with v, and x comes first). For error messages only.
fn nonfinite_origin<R>(rhs: &mut R, t0: f64, h: f64, y0: &[f64], n: usize) -> Option<usize>
where
    R: FnMut(f64, &[f64], &mut [f64]) -> Result<()>,
{
    let mut k = vec![0.0; y0.len()];
    let mut point = y0.to_vec();
    for (dt, weight) in [(0.0, 0.0), (0.5, 0.5), (0.5, 0.5), (1.0, 1.0)] {
        if weight > 0.0 {
            for ((p, y), d) in point.iter_mut().zip(y0).zip(&k) {
                *p = y + weight * h * d;
            }
        }
        if point.iter().any(|v| !v.is_finite()) {
            return None;
        }
        rhs(t0 + dt * h, &point, &mut k).ok()?;
        if let Some(i) = k[..n].iter().position(|v| !v.is_finite()) {
            return Some(i);
        }
    }
    None
}

/// The final state x(T) of a PWC control and its exact derivatives.
#[derive(Debug, Clone)]
pub struct Sensitivity {
    /// x(T).
    pub x_final: DVector<f64>,
    /// dx(T)/dt_i, n x sigma (column i: switching time i).
    pub d_times: DMatrix<f64>,
    /// dx(T)/du_{i,j}, n x ((sigma + 1) m) (column i m + j: component j of value i).
    pub d_values: DMatrix<f64>,
    /// The state at each knot 0, t_1, ..., t_sigma, T.
    pub x_knots: Vec<DVector<f64>>,
    /// (t, x(t)) at every integration step point, from (0, x0) to (T, x(T)).
    pub steps: Vec<(f64, Vec<f64>)>,
}

/// The checks of [`final_sensitivities`] and [`final_state`]: the method, x0 and the values
/// against the model.
fn check_pwc_inputs<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
) -> Result<()> {
    method.check()?;
    let n = sys.n_states();
    let m = sys.n_controls();
    if x0.len() != n {
        return Err(Error::input(
            "x0",
            format!("has {} entries, the model has {n} states", x0.len()),
        ));
    }
    if let Some(i) = pwc.values.iter().position(|v| v.len() != m) {
        return Err(Error::input(
            format!("values[{i}]"),
            format!(
                "has {} components, the model has {m} controls",
                pwc.values[i].len()
            ),
        ));
    }
    Ok(())
}

/// x(T) of a PWC control with the track (t, x(t)) at every integration step point, from (0, x0)
/// to (T, x(T)).
pub type FinalState = (DVector<f64>, Vec<(f64, Vec<f64>)>);

/// True where [`final_state`] is cheaper than [`final_sensitivities`]: fixed-step RK4 on a model
/// that is not linear time-invariant (otherwise it calls [`final_sensitivities`] itself).
pub fn has_cheap_final_state<S: System + ?Sized>(sys: &S, method: Method) -> bool {
    sys.lti_matrices().is_none() && matches!(method, Method::Rk4 { .. })
}

/// x(T) of the PWC control `pwc` from x0 and its track, without derivatives: what the NLP needs
/// at a trial point (the Jacobian only at an accepted one). The same steps and the same
/// arithmetic as the state part of [`final_sensitivities`] (the model evaluated with the dual
/// number of no tangent lanes, [`crate::system::lanes::Primal`]: num-dual's rounding, e.g. a / b
/// as a * (1 / b), without computing any derivative), so x(T) and the track are bit-identical to
/// its `x_final` and `steps`, at a fraction of the cost (one evaluation of F's values per stage
/// against the ceil((n + m) / 9) dual evaluations of [`crate::system::lane_chunks`]; ODIN's trial
/// point: 1.78e6 instructions, 2.76e6 with num-dual's scalar dual and a zero tangent). With RK4 only:
/// adaptive steps ([`Method::Dopri`]) are chosen on the error of the whole augmented state, and
/// linear time-invariant models take their own path ([`linear`]); both go through
/// [`final_sensitivities`] itself.
pub fn final_state<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
) -> Result<FinalState> {
    final_state_with(sys, x0, pwc, method, true)
}

/// x(T) of the PWC control `pwc` from x0 alone: [`final_state`] without its track (the same
/// x(T) to the bit, without a state kept per step), for a residual that needs nothing else
/// (the time-optimal reference's trial points, the NLP's where the model has no ceilings).
pub fn final_point<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
) -> Result<DVector<f64>> {
    Ok(final_state_with(sys, x0, pwc, method, false)?.0)
}

/// [`final_state`] with the track only if `track` (else empty): the same x(T) to the bit,
/// without a state kept per step where the caller needs none.
pub fn final_state_with<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
    track: bool,
) -> Result<FinalState> {
    check_pwc_inputs(sys, x0, pwc, method)?;
    if !has_cheap_final_state(sys, method) {
        let s = final_sensitivities_with(sys, x0, pwc, method, track)?;
        return Ok((s.x_final, s.steps));
    }
    let m = sys.n_controls();
    if let Some(limits) = sys.rate_limits() {
        let ap = rate_limited::applied(&pwc.knots(), &pwc.values, &limits);
        let spans: Vec<(f64, f64)> = ap.stretches.iter().map(|s| (s.a, s.b)).collect();
        return final_state_spans(sys, x0, &spans, method, track, |k, t, u| {
            ap.stretches[k].at(t, u)
        });
    }
    let spans: Vec<(f64, f64)> = pwc.knots().windows(2).map(|w| (w[0], w[1])).collect();
    debug_assert!(pwc.values.iter().all(|v| v.len() == m));
    final_state_spans(sys, x0, &spans, method, track, |k, _, u| {
        u.copy_from_slice(&pwc.values[k])
    })
}

/// [`final_state`] over consecutive spans [a, b], the control on span k at time t given by
/// `control(k, t, u)`; the track only if `track`.
fn final_state_spans<S, U>(
    sys: &S,
    x0: &[f64],
    spans: &[(f64, f64)],
    method: Method,
    track: bool,
    control: U,
) -> Result<FinalState>
where
    S: System + ?Sized,
    U: Fn(usize, f64, &mut [f64]),
{
    use crate::system::lanes::Primal;
    let (n, m) = (sys.n_states(), sys.n_controls());
    let names = state_namer(sys);
    let mut steps = if track {
        vec![(0.0, x0.to_vec())]
    } else {
        vec![]
    };
    let mut x = x0.to_vec();
    let zero = Primal::from_re(0.0);
    let (mut uv, mut ud) = (vec![0.0; m], vec![zero; m]);
    let (mut xd, mut fd) = (vec![zero; n], vec![zero; n]);
    let mut work = SegmentWork::default();
    for (k, &(a, b)) in spans.iter().enumerate() {
        let mut rhs = |t: f64, y: &[f64], dy: &mut [f64]| -> Result<()> {
            control(k, t, &mut uv);
            for (d, &v) in ud.iter_mut().zip(&uv) {
                *d = Primal::from_re(v);
            }
            for (d, &v) in xd.iter_mut().zip(y) {
                *d = Primal::from_re(v);
            }
            sys.rhs(&xd, &ud, t, &mut fd)?;
            for (o, d) in dy.iter_mut().zip(&fd) {
                *o = d.re;
            }
            Ok(())
        };
        integrate_segment(
            &mut rhs,
            a,
            b,
            &mut x,
            method,
            &mut work,
            |t, y, _, previous| {
                check_finite(y, n, t, &names, previous)?;
                if track {
                    steps.push((t, y.to_vec()));
                }
                Ok(())
            },
        )?;
    }
    Ok((DVector::from_vec(x), steps))
}

/// x(T) of the PWC control `pwc` from x0, with dx(T)/d(switching times) and dx(T)/d(values).
pub fn final_sensitivities<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
) -> Result<Sensitivity> {
    final_sensitivities_with(sys, x0, pwc, method, true)
}

/// [`final_sensitivities`] with the track `steps` only if `track` (else empty): the same x(T)
/// and derivatives to the bit, without a state kept per step, for a caller that needs no track
/// (the time-optimal reference's Jacobians, the NLP's where the model has no ceilings).
pub fn final_sensitivities_with<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
    track: bool,
) -> Result<Sensitivity> {
    check_pwc_inputs(sys, x0, pwc, method)?;
    let mut s = if let Some(limits) = sys.rate_limits() {
        rate_limited::final_sensitivities(sys, x0, pwc, method, &limits)?
    } else if let (Some((a, b)), Method::Rk4 { step_s }) = (sys.lti_matrices(), method) {
        linear::final_sensitivities(sys, a, b, x0, pwc, step_s)?
    } else {
        return variational_sensitivities(sys, x0, pwc, method, track);
    };
    if !track {
        s.steps = vec![];
    }
    Ok(s)
}

/// [`final_sensitivities_with`] of a general model: the variational equations piece by piece
/// ([`variational`]), then the chain of the module doc backwards from T, the products written
/// into kept matrices (nalgebra's `mul_to`, the arithmetic of its `*`).
fn variational_sensitivities<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
    track: bool,
) -> Result<Sensitivity> {
    let (n, m) = (sys.n_states(), sys.n_controls());
    let knots = pwc.knots();
    let pieces = pwc.values.len();
    let v = variational::piece_sensitivities(sys, x0, &knots, &pwc.values, method, track)?;
    // Phi_i and Psi_i: views of piece i's block (Phi | Psi).
    let block = |i: usize| &v.blocks[i * n * (n + m)..(i + 1) * n * (n + m)];
    let phi = |i: usize| DMatrixView::from_slice(&block(i)[..n * n], n, n);
    let psi = |i: usize| DMatrixView::from_slice(&block(i)[n * n..], n, m);
    let sigma = pieces - 1;
    // Column i - 1: the jump F(x(t_i), u_{i-1}, t_i) - F(x(t_i), u_i, t_i) at switching time i.
    let mut jumps = DMatrix::zeros(n, sigma);
    for (i, mut jump) in jumps.column_iter_mut().enumerate() {
        let (t, x) = (knots[i + 1], v.x_knots[i + 1].as_slice());
        jump.copy_from(&(eval(sys, x, &pwc.values[i], t)? - eval(sys, x, &pwc.values[i + 1], t)?));
    }
    let x = v.x_knots[pieces].clone();
    let (x_knots, steps) = (v.x_knots, v.steps);
    // Backward pass: P = Phi(T, t_{i+1}).
    let mut d_times = DMatrix::zeros(n, sigma);
    let mut d_values = DMatrix::zeros(n, pieces * m);
    let mut p = DMatrix::<f64>::identity(n, n);
    let mut next = DMatrix::<f64>::zeros(n, n);
    for i in (0..pieces).rev() {
        p.mul_to(&psi(i), &mut d_values.columns_mut(i * m, m));
        p.mul_to(&phi(i), &mut next);
        std::mem::swap(&mut p, &mut next);
        if i >= 1 {
            p.mul_to(&jumps.column(i - 1), &mut d_times.column_mut(i - 1));
        }
    }
    Ok(Sensitivity {
        x_final: x,
        d_times,
        d_values,
        x_knots,
        steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX2 build of [`integrate_segment`] (where the processor has it) gives the portable
    /// build's numbers to the bit, for both methods.
    #[test]
    fn integrate_segment_builds_agree_bitwise() {
        let mut rhs = |t: f64, y: &[f64], dy: &mut [f64]| -> Result<()> {
            for i in 0..y.len() {
                dy[i] = (y[(i + 1) % y.len()] * 1.3 + t).sin() - 0.1 * y[i] * y[i];
            }
            Ok(())
        };
        let y0: Vec<f64> = (0..13).map(|i| 0.1 * i as f64 - 0.4).collect();
        for method in [
            Method::Rk4 { step_s: 0.013 },
            Method::Dopri {
                rtol: 1e-9,
                atol: 1e-12,
                max_step_s: 0.5,
            },
        ] {
            let (mut ya, mut yb) = (y0.clone(), y0.clone());
            let (mut wa, mut wb) = (SegmentWork::default(), SegmentWork::default());
            let (mut seen_a, mut seen_b) = (vec![], vec![]);
            integrate_segment(
                &mut rhs,
                0.2,
                3.1,
                &mut ya,
                method,
                &mut wa,
                |t, y, _, _| {
                    seen_a.push((t, y.to_vec()));
                    Ok(())
                },
            )
            .unwrap();
            integrate_segment_portable(
                &mut rhs,
                0.2,
                3.1,
                &mut yb,
                method,
                &mut wb,
                |t, y, _, _| {
                    seen_b.push((t, y.to_vec()));
                    Ok(())
                },
            )
            .unwrap();
            assert_eq!(ya, yb);
            assert_eq!(seen_a, seen_b);
        }
    }
}
