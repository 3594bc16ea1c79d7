//! Exact sensitivities of the RK4 discrete map for linear time-invariant models x' = A x + B u
//! ([`System::lti_matrices`]), without dual numbers: the Jacobian of the NLP of Section III.B
//! (dx(T)/dt_i and dx(T)/du_i, eqs. (9)-(10) of the paper's gradient, here of the discrete map)
//! in O(n^2 p) per step for p parameters, against O(n^2 (n + m)) for the state transition
//! matrices of the general path ([`super::final_sensitivities`]).
//!
//! One classical RK4 step of length h from x with constant input c = B u is exactly
//!
//! ```text
//!   x+ = R(hA) x + h P(hA) c,   R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24,
//!                               P(z) = 1 + z/2 + z^2/6 + z^3/24,
//! ```
//!
//! and its derivative in the step length is d x+/dh = R3(hA) (A x + c) = R3(hA) F(x, u) with
//! R3(z) = 1 + z + z^2/2 + z^3/6. The steps are those of the general integrator (the global grid
//! k * step_s, cut at the knots), so x(T) is the same up to rounding. Forward mode: the matrix
//! Y = [x | dx/dp] (n x (1 + p)) is stepped as one; a step whose end is a switching time t_i adds
//! R3(hA) F to column t_i, one whose start is t_i subtracts it (h = t_end - t_start). Steps
//! between two grid points (all of the same length step_s) use R(hA) and h P(hA) B formed once
//! per call (O(n^3)); the few steps that touch a knot are taken stage by stage (four products
//! A Y). The derivatives are those of the discrete map itself (the general path's time
//! derivatives are the continuous ones, accurate to the integration error).

use super::{check_finite, state_namer, Rk4Grid, Sensitivity};
use crate::error::Result;
use crate::signal::Pwc;
use crate::system::System;
use nalgebra::{DMatrix, DVector};

/// R(hA) = 1 + hA + (hA)^2/2 + (hA)^3/6 + (hA)^4/24 and h P(hA) = h (1 + hA/2 + (hA)^2/6 +
/// (hA)^3/24), by Horner's rule (O(n^3)).
fn rk4_matrices(a: &DMatrix<f64>, h: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = a.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    let ha = a * h;
    // h P = h (1 + ha (1/2 + ha (1/6 + ha / 24))).
    let mut p = &ha / 24.0 + &id / 6.0;
    p = &ha * p + &id / 2.0;
    p = &ha * p + &id;
    // R = 1 + ha P.
    let r = &ha * &p + &id;
    (r, p * h)
}

/// One RK4 step of Y' = A Y + C (C constant) of length h, stage by stage, in place.
fn rk4_stages(a: &DMatrix<f64>, y: &mut DMatrix<f64>, c: &DMatrix<f64>, h: f64) {
    let k1 = a * &*y + c;
    let k2 = a * (&*y + &k1 * (0.5 * h)) + c;
    let k3 = a * (&*y + &k2 * (0.5 * h)) + c;
    let k4 = a * (&*y + &k3 * h) + c;
    *y += (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0);
}

/// R3(hA) v = v + hA (v + hA/2 (v + hA/3 v)): the derivative of one RK4 step in its length,
/// applied to v = F(x, u).
fn rk4_length_derivative(a: &DMatrix<f64>, v: &DVector<f64>, h: f64) -> DVector<f64> {
    let w = v + a * v * (h / 3.0);
    let w = v + a * w * (h / 2.0);
    v + a * w * h
}

/// x(T) of `pwc` from x0 under x' = A x + B u with RK4 steps of at most `step_s`, and its exact
/// derivatives (see the module doc). Errors: a non-finite state (named as the model names it).
pub(crate) fn final_sensitivities<S: System + ?Sized>(
    sys: &S,
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    x0: &[f64],
    pwc: &Pwc,
    step_s: f64,
) -> Result<Sensitivity> {
    let (n, m) = (a.nrows(), b.ncols());
    let knots = pwc.knots();
    let pieces = pwc.values.len();
    let sigma = pieces - 1;
    let np = sigma + pieces * m;
    let names = state_namer(sys);
    let (r_full, hp_full) = rk4_matrices(a, step_s);
    let mut y = DMatrix::<f64>::zeros(n, 1 + np);
    y.column_mut(0).copy_from_slice(x0);
    let mut next = y.clone();
    let mut x_knots = vec![DVector::from_column_slice(x0)];
    let mut steps = vec![(0.0, x0.to_vec())];
    for i in 0..pieces {
        let (ta, tb) = (knots[i], knots[i + 1]);
        let u = DVector::from_column_slice(&pwc.values[i]);
        // The constant forcing of every column: B u for x, B e_j for the values of piece i.
        let mut c = DMatrix::<f64>::zeros(n, 1 + np);
        c.column_mut(0).copy_from(&(b * &u));
        let off = 1 + sigma + i * m;
        c.columns_mut(off, m).copy_from(b);
        let c_full = &hp_full * &c;
        // Columns of the knots at the ends of the piece (None: 0 and T, not parameters).
        let col_a = (i >= 1).then_some(i);
        let col_b = (i < sigma).then_some(i + 1);
        for (t0, t1) in Rk4Grid::new(ta, tb, step_s) {
            let (starts_at_knot, ends_at_knot) = (t0 == ta, t1 == tb);
            if !starts_at_knot && !ends_at_knot {
                next.gemm(1.0, &r_full, &y, 0.0);
                next += &c_full;
                std::mem::swap(&mut y, &mut next);
            } else {
                let h = t1 - t0;
                let f = a * y.column(0) + c.column(0);
                let df = rk4_length_derivative(a, &f, h);
                rk4_stages(a, &mut y, &c, h);
                if let (true, Some(k)) = (ends_at_knot, col_b) {
                    y.column_mut(k).axpy(1.0, &df, 1.0);
                }
                if let (true, Some(k)) = (starts_at_knot, col_a) {
                    y.column_mut(k).axpy(-1.0, &df, 1.0);
                }
            }
            let x: Vec<f64> = y.column(0).iter().copied().collect();
            check_finite(&x, n, t1, &names, &steps.last().expect("x0 recorded").1)?;
            steps.push((t1, x));
        }
        x_knots.push(y.column(0).into_owned());
    }
    Ok(Sensitivity {
        x_final: y.column(0).into_owned(),
        d_times: y.columns(1, sigma).into_owned(),
        d_values: y.columns(1 + sigma, pieces * m).into_owned(),
        x_knots,
        steps,
    })
}
