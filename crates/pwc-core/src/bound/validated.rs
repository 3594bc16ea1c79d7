//! The validated bound: a rigorous enclosure of the final error of the model *as integrated*,
//! ~1.0x the computed error wherever that error is above the rounding of the two trajectories.
//!
//! # What is enclosed
//! Both trajectories are fixed-step RK4 on their own step grids ([`crate::integrate`]: the
//! reference x* under u*, the PWC trajectory x~ under u~, each with its control at the stage
//! times as flown: held, or the applied ramp under rate limits). Let Y_k be the PWC trajectory's
//! RK4 iterates *in exact arithmetic* (the same step map Psi_k, float step lengths and
//! constants, [`crate::aposteriori::rk4_step`]) and y_k its computed floats, X_k and x_k the
//! same for the reference. The error of the model as integrated is Y_K - X_K; the reported one
//! is y_K - x_K. Writing D_k = Y_k - y_k (the trajectory's own accumulated rounding),
//!   Y_K - X_K = (y_K - x_K) + D^y_K - D^x_K,
//! and each D is enclosed from its trajectory alone, step by step: no tube between the two
//! trajectories, so no second-order remainder of their distance (the tube bound of
//! [`crate::aposteriori`] pays that; here the remainder is of the size of the rounding squared).
//!
//! # One trajectory's rounding
//! D_0 = 0 (both start at the given x0) and, by the mean value theorem,
//!   D_{k+1} = r_k + M_k D_k,  r_k = Psi_k(y_k) - y_{k+1},  M_k = int_0^1 DPsi_k(y_k + s D_k) ds.
//! r_k is enclosed as (y_k - y_{k+1}) + [Delta_k(y_k)]: the difference of two neighbouring floats
//! (exact) plus the RK4 increment Delta_k(y) = Psi_k(y) - y evaluated at the point y_k in
//! interval arithmetic ([`crate::aposteriori::rk4_increment`]), so its width is the rounding of
//! the increment (e.g. 60 m of the float's 1e5 m position: ~1e-14 m), not of the state; r_k
//! itself is the float's rounding of y_k + Delta_k, now known. D_k is carried forward: with the
//! box B_k = y_k + D_k (it holds Y_k and y_k, so the segment between them) and
//! [M_k] = [DPsi_k(B_k)] (the interval Jacobian of the step over a box of rounding width),
//!   D_{k+1} in (r_k + [M_k] D_k) meet ((y_k - y_{k+1}) + D_k + [Delta_k(B_k)])
//! (the mean-value form, met with the plain interval step: both hold D_{k+1}). That forward
//! enclosure suffers the wrapping effect (its width grows like the product of |M_k|),
//! so the final D_K is taken from the backward sum instead, as in the tube bound
//! ([`crate::aposteriori::propagate`]): with J_k = mid [M_k],
//!   D_K = sum_k Phi(K, k+1) g_k,  g_k = r_k + (M_k - J_k) D_k in [r_k] + ([M_k] - J_k)(B_k - y_k),
//!   Phi(K, j) = J_{K-1} ... J_j (interval products of float matrices),
//! which grows like the actual products of step Jacobians, not their magnitudes. (M_k - J_k) D_k
//! is of the size rad [M_k] |D_k| ~ |Psi''| |D_k|^2: nothing. The enclosure is the backward sum
//! met with the forward D_K. Cost per step: one interval increment at a point and one interval step
//! Jacobian (once per step length for a linear time-invariant model), and an n^3 product.
//!
//! # The bound and what it proves
//! The enclosure of e_K = Y_K - X_K is (y_K - x_K) + [D^y_K] - [D^x_K]; the bound is the norm
//! of the magnitudes of its hull with the reported error fl(y_K - x_K) (outward-rounded), so it
//! is at least both the error of the model as integrated and the reported error. It certifies
//! the reported final error against rounding: that the trajectories are their RK4 iterates to
//! within their propagated rounding. It says nothing about the RK4 discretisation error against
//! the continuous ODE, nor about the model against the real system (the real ocean). It is
//! `rigorous` when the model's `rhs` is exact in interval arithmetic
//! (`System::interval_exact`: not ROMS or perturbed fields), no branch on an interval was
//! undecided ([`crate::interval::take_undecided`]) and the bound is finite; it is computed only
//! for fixed-step RK4 (an adaptive Dormand-Prince trajectory is not these iterates).
//! `step_ulps` is the largest |r_k| over both trajectories in units of the rounding of one
//! step (ulps of the states and the increment, plus the radius of the increment's enclosure,
//! which holds the ulps of stages that cancel): a few for the integrator's own floats, and
//! `consistent` says it is at most [`CONSISTENT_ULPS`]. A trajectory that is not the
//! integrator's (e.g. a perturbed final state) is not consistent, and its reported error lies
//! outside the enclosure of the model's error (which does not move: it depends on y_0 and y_K
//! only through D).
//!
use crate::aposteriori::{
    increment_and_jacobian, increment_enclosure, lti_step_jacobians, norm_upper, propagate,
    reference_controls, StepTerms,
};
use crate::error::Result;
use crate::integrate::{Method, Trajectory};
use crate::interval::{take_undecided, Interval};
use crate::lognorm::Norm;
use crate::signal::Signal;
use crate::system::System;

/// The validated bound of a PWC trajectory against the reference (module doc).
#[derive(Debug, Clone)]
pub struct Validated {
    /// An upper bound on ||e_K|| in the norm it was computed in, for both the error of the
    /// model as integrated (exact-arithmetic RK4 iterates) and the reported error.
    pub bound: f64,
    /// The enclosure of e_K = Y_K - X_K, per state.
    pub enclosure: Vec<Interval>,
    /// Norm upper bounds of the enclosed rounding D_K of the reference and of the PWC
    /// trajectory at T.
    pub rounding: (f64, f64),
    /// The largest distance of a computed step from its exact RK4 step, in units of the
    /// rounding of one step (module doc: a few for the integrator's own floats).
    pub step_ulps: f64,
    /// True when `step_ulps` <= [`CONSISTENT_ULPS`]: the trajectories are the integrator's.
    pub consistent: bool,
    /// True where the bound provably holds (module doc).
    pub rigorous: bool,
    /// RK4 steps of both trajectories.
    pub steps: usize,
    /// Interval step Jacobians evaluated.
    pub evaluations: usize,
}

/// The enclosed rounding D_K = Y_K - y_K of one trajectory, and what it took: for the
/// reference, a function of the reference alone, so a solve encloses it while its NLP runs and a
/// sweep once for all its counts ([`trajectory_rounding`], [`validated_with`]).
#[derive(Debug, Clone)]
pub struct TrajectoryRounding {
    d: Vec<Interval>,
    undecided: bool,
    evaluations: usize,
    /// max over steps and states of |r_k| / (eps (|y_k| + |y_{k+1}| + |increment|) + the
    /// increment's radius).
    step_ulps: f64,
}

/// The enclosed rounding of the trajectory `tr` integrated by `method` under `u` (None unless
/// `method` is fixed-step RK4; an error where a step's box leaves the model's domain): what
/// [`validated_with`] takes for the reference.
pub fn trajectory_rounding<S: System + ?Sized>(
    sys: &S,
    method: Method,
    tr: &Trajectory,
    u: &Signal,
) -> Option<Result<TrajectoryRounding>> {
    matches!(method, Method::Rk4 { .. }).then(|| rounding(sys, tr, u))
}

/// Encloses the rounding of the trajectory `tr` integrated under `u` (module doc: forward
/// boxes, then the backward sum).
fn rounding<S: System + ?Sized>(
    sys: &S,
    tr: &Trajectory,
    u: &Signal,
) -> Result<TrajectoryRounding> {
    let ts = &tr.t;
    let n = tr.x[0].len();
    let k_steps = ts.len() - 1;
    let controls = reference_controls(sys, u, ts);
    let lti = match sys.lti_matrices() {
        Some(_) => Some(lti_step_jacobians(sys, ts, &controls)?),
        None => None,
    };
    let mut undecided = lti.as_ref().is_some_and(|l| l.1);
    let (mut evaluations, mut step_ulps) = (0, 0.0f64);
    let mut d = vec![Interval::ZERO; n];
    let mut terms = Vec::with_capacity(k_steps);
    for k in 0..k_steps {
        let (t, h) = (ts[k], ts[k + 1] - ts[k]);
        let u = &controls[k];
        let stage = [&u[0][..], &u[1][..], &u[2][..]];
        let (y, y1) = (&tr.x[k], &tr.x[k + 1]);
        // B_k = y_k + D_k holds Y_k and y_k, so the segment between them.
        let bk: Vec<Interval> = (0..n).map(|i| Interval::point(y[i]).add(d[i])).collect();
        // The flag is read right after the evaluations: nothing else runs on this thread between.
        take_undecided();
        let inc = increment_enclosure(sys, y, stage, t, h)?;
        let (image, m) = match &lti {
            Some((js, _)) => {
                let j = js.iter().find(|(bits, _)| *bits == h.to_bits());
                (None, j.expect("every step length enclosed").1.clone())
            }
            None => {
                evaluations += 1;
                let (image, m) = increment_and_jacobian(sys, &bk, stage, t, h)?;
                (Some(image), m)
            }
        };
        undecided |= take_undecided();
        // y_k - y_{k+1} (exact for neighbouring floats), and r_k = Psi(y_k) - y_{k+1}.
        let back: Vec<Interval> = (0..n).map(|i| diff(y[i], y1[i])).collect();
        let r: Vec<Interval> = (0..n).map(|i| back[i].add(inc[i])).collect();
        for i in 0..n {
            // The float rounding of one step: ulps of the states and the increment, and where
            // the increment's stages cancel, ulps of the stages (what its enclosure's width holds).
            let size = f64::EPSILON * (y[i].abs() + y1[i].abs() + inc[i].mag()) + inc[i].rad();
            if r[i].mag() > 0.0 {
                step_ulps = step_ulps.max(r[i].mag() / size);
            }
        }
        let j: Vec<f64> = m.iter().map(|v| v.mid()).collect();
        let mut next = Vec::with_capacity(n);
        let mut g = Vec::with_capacity(n);
        for i in 0..n {
            let (mut md, mut q) = (Interval::ZERO, Interval::ZERO);
            for c in 0..n {
                let mic = m[i * n + c];
                md = md.add(mic.mul(d[c]));
                q = q.add(mic.sub(Interval::point(j[i * n + c])).mul(d[c]));
            }
            // The mean-value form, met with the plain interval step (y_k + D_k) + [Delta(B_k)].
            let mean_value = r[i].add(md);
            next.push(match &image {
                Some(im) => mean_value.intersect(back[i].add(d[i]).add(im[i])),
                None => mean_value,
            });
            g.push(r[i].add(q));
        }
        d = next;
        terms.push(StepTerms {
            g,
            c: r,
            j,
            undecided: false,
        });
    }
    let (sum, _, _) = propagate(&terms, &vec![Interval::ZERO; n]);
    Ok(TrajectoryRounding {
        d: (0..n).map(|i| sum[i].intersect(d[i])).collect(),
        undecided,
        evaluations,
        step_ulps,
    })
}

/// a - b for floats, enclosed.
fn diff(a: f64, b: f64) -> Interval {
    Interval::point(a).sub(Interval::point(b))
}

/// The trajectories count as the integrator's (`consistent`) when every step is its exact RK4
/// step to within this many times the rounding of one step (`Validated::step_ulps`; the
/// integrator's own floats: a few on the pendulum, ODIN, the float and linear systems).
pub const CONSISTENT_ULPS: f64 = 32.0;

/// The validated bound in `norm` for the PWC trajectory `xp` (integrated under `up`) against
/// the reference trajectory `xr` (under `ur`), both integrated by `method` from the same x0
/// (module doc). None unless `method` is fixed-step RK4. The two trajectories are enclosed in
/// parallel.
pub fn validated<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    method: Method,
    (xr, ur): (&Trajectory, &Signal),
    (xp, up): (&Trajectory, &Signal),
) -> Option<Validated> {
    validated_with(sys, norm, method, (xr, ur, None), (xp, up))
}

/// [`validated`] with the reference's rounding enclosed already (`trajectory_rounding(sys,
/// method, xr, ur)`; None: enclosed here, in parallel with the PWC trajectory's): the same
/// bound to the bit.
pub fn validated_with<S: System + ?Sized>(
    sys: &S,
    norm: &Norm,
    method: Method,
    (xr, ur, reference): (&Trajectory, &Signal, Option<&Result<TrajectoryRounding>>),
    (xp, up): (&Trajectory, &Signal),
) -> Option<Validated> {
    if !matches!(method, Method::Rk4 { .. }) {
        return None;
    }
    let n = xr.x[0].len();
    let steps = xr.t.len() + xp.t.len() - 2;
    let (r, p) = match reference {
        Some(r) => (
            r.as_ref().ok().cloned().ok_or(()),
            rounding(sys, xp, up).map_err(|_| ()),
        ),
        None => {
            let (r, p) = rayon::join(|| rounding(sys, xr, ur), || rounding(sys, xp, up));
            (r.map_err(|_| ()), p.map_err(|_| ()))
        }
    };
    // A step whose box leaves the model's domain has no enclosure: no bound.
    let (Ok(r), Ok(p)) = (r, p) else {
        return Some(Validated {
            bound: f64::INFINITY,
            enclosure: vec![Interval::ENTIRE; n],
            rounding: (f64::INFINITY, f64::INFINITY),
            step_ulps: f64::INFINITY,
            consistent: false,
            rigorous: false,
            steps,
            evaluations: steps,
        });
    };
    let (y, x) = (xp.final_state(), xr.final_state());
    let computed: Vec<f64> = (0..n).map(|i| y[i] - x[i]).collect();
    let enclosure: Vec<Interval> = (0..n)
        .map(|i| {
            Interval::point(y[i])
                .sub(Interval::point(x[i]))
                .add(p.d[i])
                .sub(r.d[i])
        })
        .collect();
    let step_ulps = r.step_ulps.max(p.step_ulps);
    let mag: Vec<f64> = (0..n)
        .map(|i| enclosure[i].mag().max(computed[i].abs()))
        .collect();
    let bound = norm_upper(norm, &mag);
    let size = |d: &[Interval]| norm_upper(norm, &d.iter().map(|v| v.mag()).collect::<Vec<_>>());
    Some(Validated {
        bound,
        rounding: (size(&r.d), size(&p.d)),
        enclosure,
        step_ulps,
        consistent: step_ulps <= CONSISTENT_ULPS,
        rigorous: sys.interval_exact() && !r.undecided && !p.undecided && bound.is_finite(),
        steps,
        evaluations: r.evaluations + p.evaluations,
    })
}
