//! The checked ensemble (per member its initial state, aim, weights and reference trajectory)
//! and what it evaluates: every member's residual and exact Jacobian (in parallel), errors and
//! outcomes of a schedule, and one optimisation from a start by the objective's method, the
//! values kept under every member's state-dependent ceilings (the float's sea floor under each
//! member's own track: [`crate::ceiling`], the shallowest over the members per piece, since the
//! schedule is shared; every trial point admissible for every member).

use super::{scp, EnsembleProblem, Evaluation, Member, MemberOutcome, Objective, Stats, Strand};
use crate::ceiling;
use crate::error::{Error, Result};
use crate::integrate::{final_sensitivities, simulate, Method, Trajectory};
use crate::lsq::{solve_lsq, Bounds, LsqSettings};
use crate::optimize::{unpack, PwcProblem, SolveSettings};
use crate::signal::Pwc;
use crate::system::System;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

/// The checked ensemble: per member its x0 and aim, the integration method.
pub(super) struct Prepared<'a, S> {
    members: &'a [Member<S>],
    problem: &'a EnsembleProblem,
    x0s: Vec<Vec<f64>>,
    pub(super) aims: Vec<DVector<f64>>,
    pub(super) refs: Vec<Trajectory>,
    /// Per member its weights W.
    ws: Vec<DVector<f64>>,
    method: Method,
    /// Some member's model has state-dependent ceilings ([`System::control_ceiling`]).
    ceilings: bool,
}

/// Prefixes an error with the member that caused it.
pub(super) fn in_member(i: usize, label: &str, e: Error) -> Error {
    let who = format!("ensemble member {i} ('{label}')");
    match e {
        Error::Input { field, message } => Error::input(field, format!("{who}: {message}")),
        Error::Model(m) => Error::Model(format!("{who}: {m}")),
        Error::NonFinite {
            t_s, state, value, ..
        } => Error::Model(format!(
            "{who}: state '{state}' became {value} at t = {t_s} s"
        )),
        e => e,
    }
}

/// The base problem as member i sees it (its x0, the base target).
pub(super) fn member_problem<S>(problem: &EnsembleProblem, m: &Member<S>) -> PwcProblem {
    let mut p = problem.base.clone();
    if let Some(x0) = &m.x0 {
        p.x0 = x0.clone();
    }
    if let Some(t) = &m.target {
        p.target = Some(t.clone());
    }
    if let Some(w) = &m.weights {
        p.weights = w.clone();
    }
    p
}

/// Checks the ensemble (non-empty, same dimensions, the nominal index, every member's problem)
/// and integrates the reference on every member (in parallel).
pub(super) fn prepare<'a, S: System>(
    members: &'a [Member<S>],
    problem: &'a EnsembleProblem,
    settings: &SolveSettings,
) -> Result<Prepared<'a, S>> {
    let first = members.first().ok_or_else(|| {
        Error::input(
            "ensemble",
            "has no members: give members = [...], perturb with count, currents = [...] or current_error",
        )
    })?;
    let (n, m) = (first.model.n_states(), first.model.n_controls());
    for (i, mb) in members.iter().enumerate() {
        let (ni, mi) = (mb.model.n_states(), mb.model.n_controls());
        if (ni, mi) != (n, m) {
            return Err(Error::input(
                format!("ensemble.members[{i}]"),
                format!(
                    "'{}' has {ni} states and {mi} controls, member 0 ('{}') has {n} and {m}: every member needs the same states and controls",
                    mb.label, first.label
                ),
            ));
        }
    }
    if problem.nominal >= members.len() {
        return Err(Error::input(
            "ensemble.nominal",
            format!(
                "is member {}, the ensemble has {} members (0 .. {})",
                problem.nominal,
                members.len(),
                members.len() - 1
            ),
        ));
    }
    problem.objective.check()?;
    let method = settings.method_for(problem.base.horizon_s);
    method.check()?;
    type MemberStart = (Vec<f64>, DVector<f64>, Trajectory, DVector<f64>);
    let per: Vec<Result<MemberStart>> = members
        .par_iter()
        .enumerate()
        .map(|(i, mb)| {
            let p = member_problem(problem, mb);
            p.validate(&mb.model)
                .map_err(|e| in_member(i, &mb.label, e))?;
            let xr = simulate(&mb.model, &p.x0, &p.reference, p.horizon_s, method)
                .map_err(|e| in_member(i, &mb.label, e))?;
            let aim = DVector::from_column_slice(p.target.as_deref().unwrap_or(xr.final_state()));
            Ok((p.x0, aim, xr, DVector::from_column_slice(&p.weights)))
        })
        .collect();
    let (mut x0s, mut aims, mut refs, mut ws) = (vec![], vec![], vec![], vec![]);
    for r in per {
        let (x0, aim, xr, w) = r?;
        x0s.push(x0);
        aims.push(aim);
        refs.push(xr);
        ws.push(w);
    }
    let ceilings = members
        .iter()
        .zip(&x0s)
        .any(|(mb, x0)| mb.model.control_ceiling(x0, 0.0).is_some());
    Ok(Prepared {
        ceilings,
        members,
        problem,
        x0s,
        aims,
        refs,
        ws,
        method,
    })
}

impl<S: System> Prepared<'_, S> {
    pub(super) fn sigma_m(&self) -> (usize, usize) {
        (self.problem.base.sigma, self.problem.base.lower.len())
    }

    /// Per member the weighted residual r_i = W (x_i(T) - a_i) and its Jacobian J_i in the
    /// packed parameters, from the exact sensitivities (members in parallel).
    pub(super) fn residuals(&self, p: &[f64]) -> Result<Vec<(DVector<f64>, DMatrix<f64>)>> {
        let (sigma, m) = self.sigma_m();
        let pwc = unpack(p, sigma, m, self.problem.base.horizon_s);
        (0..self.members.len())
            .into_par_iter()
            .map(|i| {
                let mb = &self.members[i];
                let s = final_sensitivities(&mb.model, &self.x0s[i], &pwc, self.method)
                    .map_err(|e| in_member(i, &mb.label, e))?;
                if self.ceilings {
                    ceiling::admissible(&mb.model, &pwc, &s.steps)
                        .map_err(|e| in_member(i, &mb.label, e))?;
                }
                let w = &self.ws[i];
                let r = (&s.x_final - &self.aims[i]).component_mul(w);
                let mut j = DMatrix::zeros(r.len(), p.len());
                j.columns_mut(0, sigma).copy_from(&s.d_times);
                j.columns_mut(sigma, (sigma + 1) * m).copy_from(&s.d_values);
                for k in 0..r.len() {
                    j.row_mut(k).scale_mut(w[k]);
                }
                Ok((r, j))
            })
            .collect()
    }

    /// The members' errors e_i of a schedule (simulation only).
    pub(super) fn errors(&self, pwc: &Pwc) -> Result<Vec<f64>> {
        Ok(self
            .outcomes(pwc, Strand::Fail)?
            .iter()
            .map(|o| o.final_error_norm)
            .collect())
    }

    /// Every member's trajectory and error under `pwc` (members in parallel); with
    /// [`Strand::Report`] a member whose simulation leaves its data is marked `stranded`.
    pub(super) fn outcomes(&self, pwc: &Pwc, strand: Strand) -> Result<Vec<MemberOutcome>> {
        let up = pwc.to_signal(&self.problem.base.reference.names);
        (0..self.members.len())
            .into_par_iter()
            .map(|i| {
                let mb = &self.members[i];
                let tr = match simulate(
                    &mb.model,
                    &self.x0s[i],
                    &up,
                    self.problem.base.horizon_s,
                    self.method,
                ) {
                    Ok(tr) => tr,
                    Err(e) if strand == Strand::Report && e.is_bad_input() => {
                        return Ok(self.stranded(i, in_member(i, &mb.label, e)))
                    }
                    Err(e) => return Err(in_member(i, &mb.label, e)),
                };
                let final_state = tr.final_state().to_vec();
                let aim = self.aims[i].as_slice().to_vec();
                let final_error: Vec<f64> =
                    final_state.iter().zip(&aim).map(|(a, b)| a - b).collect();
                let final_error_norm = final_error
                    .iter()
                    .zip(self.ws[i].iter())
                    .map(|(e, w)| (e * w).powi(2))
                    .sum::<f64>()
                    .sqrt();
                Ok(MemberOutcome {
                    label: mb.label.clone(),
                    final_state,
                    aim,
                    final_error,
                    final_error_norm,
                    trajectory: tr,
                    stranded: None,
                })
            })
            .collect()
    }

    /// Member i's outcome where the schedule could not be flown (`e` says where and why).
    fn stranded(&self, i: usize, e: Error) -> MemberOutcome {
        let aim = self.aims[i].as_slice().to_vec();
        MemberOutcome {
            label: self.members[i].label.clone(),
            final_state: vec![f64::NAN; aim.len()],
            final_error: vec![f64::NAN; aim.len()],
            aim,
            final_error_norm: f64::INFINITY,
            trajectory: Trajectory::default(),
            stranded: Some(e.to_string()),
        }
    }

    pub(super) fn evaluation(&self, pwc: &Pwc, strand: Strand) -> Result<Evaluation> {
        let members = self.outcomes(pwc, strand)?;
        let e: Vec<f64> = members.iter().map(|o| o.final_error_norm).collect();
        Ok(Evaluation {
            pwc: pwc.clone(),
            stats: Stats::of(&e, self.problem.objective),
            members,
            reference_trajectories: self.refs.clone(),
        })
    }

    /// Member i's track (t, x) at its step points under `pwc` (simulation only).
    fn track(&self, i: usize, pwc: &Pwc) -> Result<Vec<(f64, Vec<f64>)>> {
        let mb = &self.members[i];
        let up = pwc.to_signal(&self.problem.base.reference.names);
        let tr = simulate(
            &mb.model,
            &self.x0s[i],
            &up,
            self.problem.base.horizon_s,
            self.method,
        )
        .map_err(|e| in_member(i, &mb.label, e))?;
        Ok(tr.t.into_iter().zip(tr.x).collect())
    }

    /// The lowest ceiling per piece and component along any member's track under the
    /// parameters p ([`ceiling::piece_ceilings`], the shallowest over the members; members in
    /// parallel); an error naming the member whose track strands.
    fn piece_ceilings(&self, p: &[f64]) -> Result<Option<Vec<Vec<f64>>>> {
        let (sigma, m) = self.sigma_m();
        let pwc = unpack(p, sigma, m, self.problem.base.horizon_s);
        let per: Vec<Result<Option<Vec<Vec<f64>>>>> = (0..self.members.len())
            .into_par_iter()
            .map(|i| {
                let steps = self.track(i, &pwc)?;
                ceiling::piece_ceilings(&self.members[i].model, &pwc, &steps)
                    .map_err(|e| in_member(i, &self.members[i].label, e))
            })
            .collect();
        per.into_iter()
            .try_fold(None, |acc, c| Ok(ceiling::shallowest(acc, c?)))
    }

    /// Error unless the parameters p keep every member's applied control under its ceilings
    /// ([`ceiling::admissible`]), naming the first member that crosses one.
    fn admissible(&self, p: &[f64]) -> Result<()> {
        let (sigma, m) = self.sigma_m();
        let pwc = unpack(p, sigma, m, self.problem.base.horizon_s);
        (0..self.members.len())
            .into_par_iter()
            .map(|i| {
                let steps = self.track(i, &pwc)?;
                ceiling::admissible(&self.members[i].model, &pwc, &steps)
                    .map_err(|e| in_member(i, &self.members[i].label, e))
            })
            .collect::<Result<Vec<()>>>()
            .map(|_| ())
    }

    /// Optimises one start for at most `max_iter` iterations: returns the parameters and the
    /// iterations used. With ceilings, the rounds of [`ceiling::tighten`] on the members'
    /// shallowest per-piece ceilings, each round one run of the objective's method.
    pub(super) fn optimise(
        &self,
        bounds: &Bounds,
        p0: &[f64],
        max_iter: usize,
    ) -> Result<(Vec<f64>, usize)> {
        if !self.ceilings {
            return self.minimise(bounds, p0, max_iter);
        }
        let (sigma, m) = self.sigma_m();
        let layout = ceiling::Layout {
            sigma,
            m,
            horizon_s: self.problem.base.horizon_s,
        };
        let (p, used, ()) = ceiling::tighten(
            |p| self.piece_ceilings(p),
            |p| self.admissible(p),
            |p, b, iters| self.minimise(b, p, iters).map(|(q, it)| (q, it, ())),
            p0,
            bounds,
            layout,
            max_iter,
        )?;
        Ok((p, used))
    }

    /// One run of the objective's method from p0 in `bounds` (Levenberg-Marquardt for the
    /// mean, [`scp`] otherwise); trial points outside a member's ceilings are rejected.
    fn minimise(&self, bounds: &Bounds, p0: &[f64], max_iter: usize) -> Result<(Vec<f64>, usize)> {
        match self.problem.objective {
            Objective::Mean => {
                let scale = 1.0 / (self.members.len() as f64).sqrt();
                let f = |p: &[f64]| -> Result<(DVector<f64>, DMatrix<f64>)> {
                    let rs = self.residuals(p)?;
                    let n = rs[0].0.len();
                    let mut r = DVector::zeros(n * rs.len());
                    let mut j = DMatrix::zeros(n * rs.len(), p.len());
                    for (i, (ri, ji)) in rs.iter().enumerate() {
                        r.rows_mut(i * n, n).copy_from(&(ri * scale));
                        j.rows_mut(i * n, n).copy_from(&(ji * scale));
                    }
                    Ok((r, j))
                };
                let out = solve_lsq(
                    f,
                    p0,
                    bounds,
                    &LsqSettings {
                        max_iter,
                        hybrid: true,
                        ftol: 1e-7,
                        ..Default::default()
                    },
                )?;
                Ok((out.p, out.iterations))
            }
            obj => scp(|p| self.residuals(p), obj, p0, bounds, max_iter),
        }
    }
}
