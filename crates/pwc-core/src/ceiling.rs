//! State-dependent ceilings on the applied controls, u_j(t) <= c_j(x(t), t)
//! ([`System::control_ceiling`]; the float's sea floor under its track), as constraints of the
//! NLP of the paper's Section III.B.
//!
//! Formulation: per-piece upper bounds on the values, tightened to the lowest ceiling along the
//! part of the track each value is responsible for, re-tightened on the new track after each
//! Levenberg-Marquardt run until the track is stable ([`piece_ceilings`]), with every trial
//! point whose applied control crosses a ceiling rejected ([`admissible`]). Why this one: the
//! constrained Levenberg-Marquardt method of [`crate::lsq`] handles a box (exactly, by
//! [`crate::lsq::box_step`]) and linear rows, but no nonlinear constraints; a per-piece box keeps
//! its exact projected steps, and the track-dependence (a ceiling moves when the track moves)
//! is the slow part that a fixed-point iteration on the bounds handles. The rejection makes the
//! result feasible whatever the iteration does, so a ceiling is a constraint, never a post-check.
//! Penalty residuals would have to trade the miss against the violation and leave it nonzero.
//! The rounds ([`tighten`]) take any NLP method and any number of tracks: the ensemble solve
//! ([`crate::ensemble`]) bounds each piece by the shallowest of its members' ceilings
//! ([`shallowest`]) and runs its own methods inside.
//!
//! Which value bounds the applied control at time t: with instantaneous controls the value of
//! the piece holding t (both pieces at a switching instant); with rate limits
//! ([`crate::integrate::rate_limited`]) the piece's own value while holding or ramping up, and
//! while ramping down the value that bounded it at the piece's start (the applied control then
//! lies between that and the new value), back to the applied start z_0 (no parameter: a
//! violation there is reported as such).

use crate::error::{Error, Result};
use crate::integrate::rate_limited::{applied, Applied};
use crate::lsq::{Bounds, LsqOutcome, LsqSolver, Split};
use crate::signal::Pwc;
use crate::system::System;
use nalgebra::{DMatrix, DVector};
use std::cell::RefCell;

/// Rounds of bound tightening (each one Levenberg-Marquardt run on the tightened box).
const ROUNDS: usize = 6;

/// Residuals, Jacobian and the track (t, x) at every step point of a parameter vector.
pub type Evaluation = (DVector<f64>, DMatrix<f64>, Vec<(f64, Vec<f64>)>);

/// Residuals and the track of a parameter vector, without the Jacobian (a trial point).
pub type ResidualTrack = (DVector<f64>, Vec<(f64, Vec<f64>)>);

/// The NLP's parameters (t_1..t_sigma, values) of a PWC control, as `optimize::pack`.
#[derive(Debug, Clone, Copy)]
pub struct Layout {
    pub sigma: usize,
    pub m: usize,
    pub horizon_s: f64,
}

/// True if [`minimize`] keeps the values under ceilings (the model has them at x0, t = 0);
/// otherwise it never reads the tracks its residuals give.
pub fn has_ceilings<S: System + ?Sized>(sys: &S, x0: &[f64]) -> bool {
    sys.control_ceiling(x0, 0.0).is_some()
}

/// Minimises with `nlp` from `p0` over `bounds` (parameters as [`Layout`]), the values kept
/// under the ceilings of `sys` as the module doc says; without ceilings (tested at x0, t = 0)
/// exactly `nlp.minimize`. `fr(p)` gives the residuals and the track at p, `fj(p)` the same with
/// the Jacobian (the NLP asks for it at accepted points only: [`crate::lsq::Residuals`]); the
/// ceilings and the admissibility need the track alone. The result is admissible; an error if
/// no admissible point was found from `p0` (the message says where the track meets its limit).
#[allow(clippy::too_many_arguments)]
pub fn minimize<S, R, F>(
    sys: &S,
    x0: &[f64],
    nlp: &dyn LsqSolver,
    fr: R,
    fj: F,
    p0: &[f64],
    bounds: &Bounds,
    layout: Layout,
    max_iter: usize,
) -> Result<LsqOutcome>
where
    S: System + ?Sized,
    R: FnMut(&[f64]) -> Result<ResidualTrack>,
    F: FnMut(&[f64]) -> Result<Evaluation>,
{
    let pwc_of = |p: &[f64]| crate::optimize::unpack(p, layout.sigma, layout.m, layout.horizon_s);
    let (fr, fj) = (RefCell::new(fr), RefCell::new(fj));
    if !has_ceilings(sys, x0) {
        let mut split = Split(
            |p: &[f64]| (fr.borrow_mut())(p).map(|(r, _)| r),
            |p: &[f64]| (fj.borrow_mut())(p).map(|(r, j, _)| (r, j)),
        );
        return nlp.minimize(&mut split, p0, bounds, max_iter);
    }
    let ceilings = |p: &[f64]| {
        let (_, steps) = (fr.borrow_mut())(p)?;
        piece_ceilings(sys, &pwc_of(p), &steps)
    };
    let is_admissible = |p: &[f64]| {
        let (_, steps) = (fr.borrow_mut())(p)?;
        admissible(sys, &pwc_of(p), &steps)
    };
    let run = |p: &[f64], b: &Bounds, iters: usize| {
        let mut split = Split(
            |q: &[f64]| {
                let (r, steps) = (fr.borrow_mut())(q)?;
                admissible(sys, &pwc_of(q), &steps)?;
                Ok(r)
            },
            |q: &[f64]| {
                let (r, j, steps) = (fj.borrow_mut())(q)?;
                admissible(sys, &pwc_of(q), &steps)?;
                Ok((r, j))
            },
        );
        let out = nlp.minimize(&mut split, p, b, iters)?;
        Ok((out.p.clone(), out.iterations, out))
    };
    let (_, used, mut out) = tighten(ceilings, is_admissible, run, p0, bounds, layout, max_iter)?;
    out.iterations = used;
    Ok(out)
}

/// The rounds of bound tightening of [`minimize`] for any NLP method and any number of tracks
/// (the ensemble's members share one schedule: [`crate::ensemble`]): `ceilings(p)` gives the
/// lowest ceiling per piece and component along the track(s) of p (None: no ceilings; the
/// shallowest over the members for an ensemble), `admissible(p)` tests p's tracks, and
/// `run(p, bounds, max_iter)` minimises from p in `bounds`, rejecting every trial point that
/// is not admissible, and returns (p, iterations, its outcome). Returns the last run's
/// (p, total iterations, outcome); an error if no admissible point was found from `p0`.
#[allow(clippy::too_many_arguments)]
pub fn tighten<O, C, A, R>(
    mut ceilings: C,
    mut admissible: A,
    mut run: R,
    p0: &[f64],
    bounds: &Bounds,
    layout: Layout,
    max_iter: usize,
) -> Result<(Vec<f64>, usize, O)>
where
    C: FnMut(&[f64]) -> Result<Option<Vec<Vec<f64>>>>,
    A: FnMut(&[f64]) -> Result<()>,
    R: FnMut(&[f64], &Bounds, usize) -> Result<(Vec<f64>, usize, O)>,
{
    let mut b = bounds.clone();
    let mut p = p0.to_vec();
    let (mut best, mut left, mut used) = (None::<O>, max_iter, 0);
    let mut last_error = None;
    for round in 0..ROUNDS {
        let c = ceilings(&p)?.unwrap_or_default();
        let mut changed = false;
        for (i, ci) in c.iter().enumerate() {
            for (j, &cij) in ci.iter().enumerate() {
                let q = layout.sigma + i * layout.m + j;
                let upper = bounds.upper[q].min(cij).max(bounds.lower[q]);
                // A moved bound matters only where it is (or was) active at p.
                let tol = 1e-9 * (1.0 + upper.abs());
                changed |= (upper - b.upper[q]).abs() > tol && p[q] >= upper.min(b.upper[q]) - tol;
                b.upper[q] = upper;
                p[q] = p[q].min(upper);
            }
        }
        if round > 0 && (!changed || left == 0) && best.is_some() {
            break;
        }
        if let Err(e) = admissible(&p) {
            last_error = Some(e);
            continue;
        }
        let (q, iterations, out) = run(&p, &b, left.max(1))?;
        left = left.saturating_sub(iterations);
        used += iterations;
        p = q;
        best = Some(out);
    }
    match best {
        Some(out) => Ok((p, used, out)),
        None => Err(last_error
            .unwrap_or_else(|| Error::Solve("no start under the model's limits was found".into()))),
    }
}

/// The elementwise minimum of per-piece ceilings (None: no ceilings), the ceilings of a schedule
/// shared by several tracks.
pub fn shallowest(a: Option<Vec<Vec<f64>>>, b: Option<Vec<Vec<f64>>>) -> Option<Vec<Vec<f64>>> {
    match (a, b) {
        (Some(mut a), Some(b)) => {
            for (ai, bi) in a.iter_mut().zip(&b) {
                for (x, y) in ai.iter_mut().zip(bi) {
                    *x = x.min(*y);
                }
            }
            Some(a)
        }
        (a, None) => a,
        (None, b) => b,
    }
}

/// The applied control of `pwc` on `sys` (rate limits or none) with, for each component, the
/// piece whose value bounds it (None: the applied start), for the stretches of the control.
struct Owners {
    /// (a, b, owner per component) per stretch: the commanded pieces without rate limits.
    stretches: Vec<(f64, f64, Vec<Option<usize>>)>,
    rate_limited: Option<Applied>,
}

fn owners<S: System + ?Sized>(sys: &S, pwc: &Pwc) -> Owners {
    let knots = pwc.knots();
    let m = pwc.values[0].len();
    match sys.rate_limits() {
        None => Owners {
            stretches: (0..pwc.values.len())
                .map(|i| (knots[i], knots[i + 1], vec![Some(i); m]))
                .collect(),
            rate_limited: None,
        },
        Some(limits) => {
            let ap = applied(&knots, &pwc.values, &limits);
            let mut end_owner: Vec<Option<usize>> = vec![None; m];
            let mut start_owner = end_owner.clone();
            let mut piece = usize::MAX;
            let mut out = Vec::with_capacity(ap.stretches.len());
            for st in &ap.stretches {
                if st.piece != piece {
                    piece = st.piece;
                    start_owner.clone_from(&end_owner);
                }
                let own: Vec<Option<usize>> = (0..m)
                    .map(|j| {
                        if st.ramping[j] && st.slope[j] < 0.0 {
                            start_owner[j]
                        } else {
                            Some(st.piece)
                        }
                    })
                    .collect();
                end_owner.clone_from(&own);
                out.push((st.a, st.b, own));
            }
            Owners {
                stretches: out,
                rate_limited: Some(ap),
            }
        }
    }
}

/// Visits every step point (t, x) with, for each stretch holding t, the applied control there,
/// its owners and the ceiling c(x, t). Returns false if the model has no ceiling.
fn scan<S, V>(sys: &S, pwc: &Pwc, steps: &[(f64, Vec<f64>)], mut visit: V) -> Result<bool>
where
    S: System + ?Sized,
    V: FnMut(f64, &[f64], &[Option<usize>], &[f64]) -> Result<()>,
{
    let Some(first) = steps.first() else {
        return Ok(false);
    };
    if sys.control_ceiling(&first.1, first.0).is_none() {
        return Ok(false);
    }
    let ow = owners(sys, pwc);
    let tol = 1e-12 * pwc.horizon.max(1.0);
    let mut k = 0;
    for (t, x) in steps {
        let ceiling = sys.control_ceiling(x, *t).unwrap()?;
        while k + 1 < ow.stretches.len() && ow.stretches[k].1 < t - tol {
            k += 1;
        }
        let mut s = k;
        while s < ow.stretches.len() && ow.stretches[s].0 <= t + tol {
            let owner = &ow.stretches[s].2;
            let u = match &ow.rate_limited {
                Some(ap) => {
                    let st = &ap.stretches[s];
                    let mut u = vec![0.0; owner.len()];
                    st.at(t.clamp(st.a, st.b), &mut u);
                    u
                }
                None => pwc.values[owner[0].unwrap_or(0)].clone(),
            };
            visit(*t, &u, owner, &ceiling)?;
            s += 1;
        }
    }
    Ok(true)
}

/// The lowest ceiling (control units) along the part of the track each piece's value bounds,
/// per piece and component (infinite where none), at the track `steps` of `pwc`
/// ([`crate::integrate::Sensitivity::steps`]); None if the model has no ceiling. An error if
/// the applied start is above a ceiling, or where the model admits no control.
pub fn piece_ceilings<S: System + ?Sized>(
    sys: &S,
    pwc: &Pwc,
    steps: &[(f64, Vec<f64>)],
) -> Result<Option<Vec<Vec<f64>>>> {
    let m = pwc.values[0].len();
    let mut out = vec![vec![f64::INFINITY; m]; pwc.values.len()];
    let any = scan(sys, pwc, steps, |t, u, owner, c| {
        for j in 0..m {
            match owner[j] {
                Some(i) => out[i][j] = out[i][j].min(c[j]),
                None if u[j] > c[j] => {
                    return Err(Error::Model(format!(
                        "the applied {} starts at {} at t = {t} s, beyond the model's limit {} there: no schedule can keep it",
                        control_name(sys, j),
                        u[j],
                        c[j]
                    )))
                }
                None => {}
            }
        }
        Ok(())
    })?;
    Ok(any.then_some(out))
}

/// Error unless the applied control of `pwc` stays within the ceilings at every step point of
/// its track `steps` (to 1e-9 of the ceiling's scale): the NLP's test of a trial point.
pub fn admissible<S: System + ?Sized>(sys: &S, pwc: &Pwc, steps: &[(f64, Vec<f64>)]) -> Result<()> {
    scan(sys, pwc, steps, |t, u, _, c| {
        match (0..u.len()).find(|&j| u[j] > c[j] + 1e-9 * (1.0 + c[j].abs())) {
            Some(j) => Err(Error::Model(format!(
                "the applied {} {} at t = {t} s is beyond the model's limit {} there",
                control_name(sys, j),
                u[j],
                c[j]
            ))),
            None => Ok(()),
        }
    })
    .map(|_| ())
}

fn control_name<S: System + ?Sized>(sys: &S, j: usize) -> String {
    sys.controls().get(j).map_or_else(
        || format!("control {j}"),
        |q| format!("{} ({})", q.name, q.unit),
    )
}
