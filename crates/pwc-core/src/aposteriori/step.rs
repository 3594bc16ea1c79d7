//! The step map Psi_k of the a-posteriori bound ([`super`]): one RK4 step of the reference in
//! any scalar (floats, dual numbers, interval enclosures), with the reference's control at the
//! stage times (held, or the applied ramp under rate limits), and its enclosures at a point,
//! of its Jacobian over a box, and of its second derivative along a segment.

use crate::error::Result;
use crate::integrate::rate_limited::{applied, cut};
use crate::interval::{Enclosure, Enclosure2, Interval};
use crate::signal::Signal;
use crate::system::{Scalar, System};

/// Derivative lanes per evaluation of the interval Jacobian (ODIN's 12 states in one pass).
const LANES: usize = 12;

/// The control at the three stage times t, t + h / 2, t + h of an RK4 step: one value for a
/// held control, the applied ramp's values for a rate-limited one ([`reference_controls`]).
pub type StageControls<'a> = [&'a [f64]; 3];

/// One classical RK4 step of x' = F(x, u(t), t) from (t, x) with step h, in any scalar (the same
/// stages and float constants as [`crate::integrate`]'s step), the control at the stage times
/// given by `u`: x + [`rk4_increment`], the same floating-point operations.
pub fn rk4_step<S: System + ?Sized, D: Scalar>(
    sys: &S,
    x: &[D],
    u: StageControls,
    t: f64,
    h: f64,
) -> Result<Vec<D>> {
    let inc = rk4_increment(sys, x, u, t, h)?;
    Ok(x.iter().zip(inc).map(|(&xi, di)| xi + di).collect())
}

/// The increment Psi(x) - x = (k1 + 2 k2 + 2 k3 + k4) h / 6 of [`rk4_step`]: enclosed apart
/// from x, its rounding is that of the increment, not of the state's size.
pub fn rk4_increment<S: System + ?Sized, D: Scalar>(
    sys: &S,
    x: &[D],
    u: StageControls,
    t: f64,
    h: f64,
) -> Result<Vec<D>> {
    let lift = |v: &[f64]| -> Vec<D> { v.iter().map(|&c| D::from(c)).collect() };
    let (u0, u1, u2) = (lift(u[0]), lift(u[1]), lift(u[2]));
    let n = x.len();
    let zero = D::from(0.0);
    let (mut k1, mut k2, mut k3, mut k4) =
        (vec![zero; n], vec![zero; n], vec![zero; n], vec![zero; n]);
    sys.rhs(x, &u0, t, &mut k1)?;
    let half = 0.5 * h;
    let mut tmp: Vec<D> = (0..n).map(|i| x[i] + k1[i] * half).collect();
    sys.rhs(&tmp, &u1, t + half, &mut k2)?;
    for i in 0..n {
        tmp[i] = x[i] + k2[i] * half;
    }
    sys.rhs(&tmp, &u1, t + half, &mut k3)?;
    for i in 0..n {
        tmp[i] = x[i] + k3[i] * h;
    }
    sys.rhs(&tmp, &u2, t + h, &mut k4)?;
    let sixth = h / 6.0;
    Ok((0..n)
        .map(|i| (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * sixth)
        .collect())
}

/// The RK4 increment in derivative lanes, LANES states at a time: state j is
/// `seed(j, Some(lane))` when it is a variable of the current chunk (`seed(j, None)`
/// otherwise), and `take(i, j, out_i, lane)` reads output i's derivative lane for column j
/// (the step's derivative is the increment's plus the identity: [`with_identity`]). One loop
/// for the Jacobian enclosures of first and second order.
fn by_lane_chunks<S: System + ?Sized, D: Scalar>(
    sys: &S,
    n: usize,
    (u, t, h): (StageControls, f64, f64),
    seed: impl Fn(usize, Option<usize>) -> D,
    mut take: impl FnMut(usize, usize, &D, usize),
) -> Result<()> {
    for c in 0..n.div_ceil(LANES) {
        let xe: Vec<D> = (0..n)
            .map(|j| seed(j, (j / LANES == c).then_some(j % LANES)))
            .collect();
        let out = rk4_increment(sys, &xe, u, t, h)?;
        for (i, o) in out.iter().enumerate() {
            for l in 0..LANES {
                let j = c * LANES + l;
                if j < n {
                    take(i, j, o, l);
                }
            }
        }
    }
    Ok(())
}

/// dPsi_i/dx_j from the increment's derivative `d`: the lane x_i + increment_i of
/// [`rk4_step`] (the same interval addition, so the same enclosure to the bit).
fn with_identity(i: usize, j: usize, d: Interval) -> Interval {
    let x = if i == j {
        Interval::point(1.0)
    } else {
        Interval::ZERO
    };
    x.add(d)
}

/// An enclosure of the RK4 increment Psi(x) - x at the point `x` (exact arithmetic, float
/// constants).
pub fn increment_enclosure<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: StageControls,
    t: f64,
    h: f64,
) -> Result<Vec<Interval>> {
    at_point(x, |xe| rk4_increment(sys, xe, u, t, h))
}

/// An enclosure of the RK4 step map at the point `x` (exact arithmetic, float constants).
pub fn step_enclosure<S: System + ?Sized>(
    sys: &S,
    x: &[f64],
    u: StageControls,
    t: f64,
    h: f64,
) -> Result<Vec<Interval>> {
    at_point(x, |xe| rk4_step(sys, xe, u, t, h))
}

/// `f` evaluated in interval arithmetic at the point `x` (no derivative lanes): its values.
fn at_point(
    x: &[f64],
    f: impl FnOnce(&[Enclosure<0>]) -> Result<Vec<Enclosure<0>>>,
) -> Result<Vec<Interval>> {
    let xe: Vec<Enclosure<0>> = x.iter().map(|&v| Enclosure::from(v)).collect();
    Ok(f(&xe)?.into_iter().map(|e| e.v).collect())
}

/// An enclosure of the Jacobian of the RK4 step map over the box `b` (row-major n x n): every
/// entry contains dPsi_i/dx_j at every point of the box.
pub fn step_jacobian_enclosure<S: System + ?Sized>(
    sys: &S,
    b: &[Interval],
    u: StageControls,
    t: f64,
    h: f64,
) -> Result<Vec<Interval>> {
    Ok(increment_and_jacobian(sys, b, u, t, h)?.1)
}

/// Enclosures of the increment Psi(x) - x over the box `b` (in plain interval arithmetic, the
/// value lanes of every chunk intersected) and of the step's Jacobian over it (row-major
/// n x n), from the same evaluations.
pub fn increment_and_jacobian<S: System + ?Sized>(
    sys: &S,
    b: &[Interval],
    u: StageControls,
    t: f64,
    h: f64,
) -> Result<(Vec<Interval>, Vec<Interval>)> {
    let n = b.len();
    let mut jac = vec![Interval::ZERO; n * n];
    let mut image = vec![Interval::ENTIRE; n];
    by_lane_chunks(
        sys,
        n,
        (u, t, h),
        |j, lane| match lane {
            Some(l) => Enclosure::<LANES>::variable(b[j], l, Interval::ZERO),
            None => Enclosure::constant(b[j]),
        },
        |i, j, o, l| {
            jac[i * n + j] = with_identity(i, j, o.d[l]);
            if l == 0 {
                image[i] = image[i].intersect(o.v);
            }
        },
    )?;
    Ok((image, jac))
}

/// Over the box `b` and along the direction `dir` (the segment x(s) = x* + s e, dir = e):
/// enclosures of the step's Jacobian [DPsi(b)] and of its derivative along the segment,
/// `[G] = [d/ds DPsi(x(s))] = [D^2 Psi(b)[e, .]]` (both row-major n x n).
pub fn step_second_order<S: System + ?Sized>(
    sys: &S,
    b: &[Interval],
    dir: &[Interval],
    u: StageControls,
    t: f64,
    h: f64,
) -> Result<(Vec<Interval>, Vec<Interval>)> {
    let n = b.len();
    let mut jac = vec![Interval::ZERO; n * n];
    let mut g = vec![Interval::ZERO; n * n];
    by_lane_chunks(
        sys,
        n,
        (u, t, h),
        |j, lane| match lane {
            Some(l) => Enclosure2::<LANES>::variable(b[j], l, dir[j]),
            None => Enclosure2::along(b[j], dir[j]),
        },
        |i, j, o, l| {
            jac[i * n + j] = with_identity(i, j, o.d[l]);
            // The state's own second-derivative lane is 0: added as rk4_step adds it.
            g[i * n + j] = Interval::ZERO.add(o.ds[0][l]);
        },
    )?;
    Ok((jac, g))
}

/// The reference's control at the stage times of each of its steps `ts` (s): the held value of
/// `ur` in the step, or with rate limits the applied ramp of [`crate::integrate::rate_limited`]
/// at t, t + h / 2 and t + h, evaluated as the integrator evaluates it (the stretch holding
/// the step: the steps are cut at the stretches' ends), so that the step map Psi_k is the
/// reference's own step and c_k's second bracket is its rounding only.
pub fn reference_controls<S: System + ?Sized>(
    sys: &S,
    ur: &Signal,
    ts: &[f64],
) -> Vec<[Vec<f64>; 3]> {
    let t_end = *ts.last().unwrap_or(&0.0);
    let applied = sys.rate_limits().map(|limits| {
        let (k, v) = cut(&ur.knots, &ur.values, t_end);
        applied(&k, &v, &limits)
    });
    ts.windows(2)
        .map(|w| {
            let (a, h) = (w[0], w[1] - w[0]);
            let mid = 0.5 * (w[0] + w[1]);
            match &applied {
                None => {
                    let u = ur.value_at(mid).to_vec();
                    [u.clone(), u.clone(), u]
                }
                Some(ap) => {
                    let k = ap
                        .stretches
                        .partition_point(|s| s.b < mid)
                        .min(ap.stretches.len() - 1);
                    let s = &ap.stretches[k];
                    let at = |t: f64| {
                        let mut u = vec![0.0; s.value.len()];
                        s.at(t, &mut u);
                        u
                    };
                    [at(a), at(a + 0.5 * h), at(a + h)]
                }
            }
        })
        .collect()
}
