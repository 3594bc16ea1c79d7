//! Rate-limited controls: the applied control follows the commanded PWC control at bounded
//! rates (the float's vertical speed w_max), and the exact sensitivities of the final state.
//!
//! A model says so with [`System::rate_limits`]: rates w_j > 0 (control units per second) and
//! the applied control z_0 at t = 0 (default: the first commanded value). On the commanded
//! piece i, [k_i, k_{i+1}] with value v_i, component j of the applied control starts at
//! z_ij (its value at k_i), ramps toward v_ij at w_j in the direction s_ij = sign(v_ij - z_ij)
//! and then holds:
//!   u_j(t) = z_ij + s_ij w_j (t - k_i) on [k_i, r_ij],  u_j(t) = v_ij on [r_ij, k_{i+1}],
//! with the ramp end r_ij = k_i + |v_ij - z_ij| / w_j. A ramp may not finish within its piece
//! (r_ij >= k_{i+1}); then z_{i+1,j} = z_ij + s_ij w_j (k_{i+1} - k_i), else z_{i+1,j} = v_ij.
//! The applied control is continuous and piecewise affine in t ([`applied`]); its kinks (the
//! ramp ends r_ij) are integration knots like the switching times, and so are the instants a
//! ramp crosses a value where F has a kink in u ([`RateLimits::breakpoints`]: the depth levels
//! of the float's currents, linear in depth between them), so no Runge-Kutta step crosses a
//! kink of the rhs ([`Stretch`]). Accuracy: a ramp shorter than a step is one step, whose
//! Simpson rule over the ramp's range of u is exact where F is linear in u between breakpoints
//! (the float) and otherwise limits the accuracy of the times' derivatives.
//!
//! Sensitivities (for the NLP of the paper's Section III.B, extending its eqs. (9)-(10)): as u is
//! continuous in t, the final state's derivative with respect to any parameter p (switching times
//! and values) is
//!   dx(T)/dp = integral_0^T Phi(T, s) B(s) du(s)/dp ds,
//! with no jump terms: moving a knot k_i or a ramp end r_ij moves a kink, not a jump, so the
//! boundary terms of Leibniz's rule cancel (the integrand is continuous there). On the ramp
//! du_j/dp = dz_ij/dp - s_ij w_j dk_i/dp, on the hold du_j/dp = dv_ij/dp. So on each piece
//! the state transition Phi' = A Phi and two sensitivities per component are integrated:
//! Psiz_j' = A Psiz_j + B e_j on the ramp (0 on the hold), Psiu_j' = A Psiu_j + B e_j on the hold,
//! and
//!   dx(T)/dp = sum_i Phi(T, k_{i+1}) sum_j [Psiz_ij (dz_ij/dp - s_ij w_j dk_i/dp) + Psiu_ij dv_ij/dp],
//! where the chain rule runs through the applied control at each piece's start:
//! dz_{i+1,j} = dv_ij if the ramp finished, else dz_ij + s_ij w_j (dk_{i+1} - dk_i). These are
//! exact derivatives of the continuous-time map, evaluated by the same Runge-Kutta scheme as the
//! state (exact in the values on the hold; to the integration error elsewhere, like the switching
//! times of the instantaneous model).

use super::{check_finite, integrate_segment, state_namer, Method, SegmentWork, Sensitivity};
use crate::error::Result;
use crate::signal::Pwc;
use crate::system::{tangents_in, RateLimits, System, TangentWork};
use nalgebra::{DMatrix, DVector};

/// A stretch [a, b] of the applied control inside commanded piece `piece`, on which every
/// component is affine in t: u_j(t) = value_j + slope_j (t - a) while `ramping[j]`, else value_j.
#[derive(Debug, Clone, PartialEq)]
pub struct Stretch {
    /// Start and end (s).
    pub a: f64,
    pub b: f64,
    /// The commanded piece the stretch lies in.
    pub piece: usize,
    /// The applied control at `a` (control units).
    pub value: Vec<f64>,
    /// Its rate of change (control units per second), 0 where holding.
    pub slope: Vec<f64>,
    /// True for the components still ramping on this stretch.
    pub ramping: Vec<bool>,
}

impl Stretch {
    /// The applied control at time `t` (s) of the stretch, into `u`.
    pub fn at(&self, t: f64, u: &mut [f64]) {
        for (j, uj) in u.iter_mut().enumerate() {
            *uj = if self.ramping[j] {
                self.value[j] + self.slope[j] * (t - self.a)
            } else {
                self.value[j]
            };
        }
    }
}

/// The applied control of a zero-order-hold command under rate limits (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Applied {
    /// The command's knots k_0 < ... < k_P (s).
    pub knots: Vec<f64>,
    /// z_i: the applied control at each knot (P + 1 entries; the last at the end).
    pub piece_start: Vec<Vec<f64>>,
    /// s_ij: +1 ramping up, -1 down, 0 already there.
    pub direction: Vec<Vec<f64>>,
    /// r_ij (s): where the ramp ends, possibly beyond the piece's end k_{i+1}.
    pub ramp_end: Vec<Vec<f64>>,
    /// The stretches, in time order, covering [k_0, k_P].
    pub stretches: Vec<Stretch>,
}

impl Applied {
    /// The applied control at time `t` (s), clamped to [k_0, k_P].
    pub fn at(&self, t: f64) -> Vec<f64> {
        let k = self
            .stretches
            .partition_point(|s| s.b < t)
            .min(self.stretches.len() - 1);
        let s = &self.stretches[k];
        let mut u = vec![0.0; s.value.len()];
        s.at(t.clamp(s.a, s.b), &mut u);
        u
    }
}

/// The applied control of the command with knots `knots` (s, `values.len() + 1` of them) and
/// `values` under `limits`. Ramp ends closer than 1e-12 max(k_P, 1) s to a knot are merged
/// with it (as [`super::segments`] merges knots).
pub fn applied(knots: &[f64], values: &[Vec<f64>], limits: &RateLimits) -> Applied {
    let m = limits.rates.len();
    let w = &limits.rates;
    let tol = 1e-12 * knots.last().map_or(1.0, |t| t.abs().max(1.0));
    let mut z = limits.start.clone().unwrap_or_else(|| values[0].clone());
    let mut out = Applied {
        knots: knots.to_vec(),
        piece_start: Vec::with_capacity(values.len() + 1),
        direction: Vec::with_capacity(values.len()),
        ramp_end: Vec::with_capacity(values.len()),
        stretches: Vec::with_capacity(2 * values.len()),
    };
    for (i, v) in values.iter().enumerate() {
        let (k0, k1) = (knots[i], knots[i + 1]);
        let dir: Vec<f64> = (0..m)
            .map(|j| {
                if v[j] > z[j] {
                    1.0
                } else if v[j] < z[j] {
                    -1.0
                } else {
                    0.0
                }
            })
            .collect();
        let rend: Vec<f64> = (0..m).map(|j| k0 + (v[j] - z[j]).abs() / w[j]).collect();
        // Knots: the ramp ends, and where a ramp crosses a breakpoint of its component.
        let mut ts: Vec<f64> = rend.clone();
        for j in 0..m {
            let (lo, hi) = (z[j].min(v[j]), z[j].max(v[j]));
            if let Some(bp) = limits.breakpoints.get(j) {
                ts.extend(
                    bp.iter()
                        .filter(|&&b| b > lo && b < hi)
                        .map(|&b| k0 + (b - z[j]).abs() / w[j]),
                );
            }
        }
        ts.retain(|&r| r > k0 + tol && r < k1 - tol);
        ts.sort_by(f64::total_cmp);
        ts.dedup_by(|a, b| (*a - *b).abs() <= tol);
        ts.insert(0, k0);
        ts.push(k1);
        for ab in ts.windows(2) {
            let (a, b) = (ab[0], ab[1]);
            let ramping: Vec<bool> = (0..m).map(|j| 0.5 * (a + b) < rend[j]).collect();
            out.stretches.push(Stretch {
                a,
                b,
                piece: i,
                value: (0..m)
                    .map(|j| {
                        if ramping[j] {
                            z[j] + dir[j] * w[j] * (a - k0)
                        } else {
                            v[j]
                        }
                    })
                    .collect(),
                slope: (0..m)
                    .map(|j| if ramping[j] { dir[j] * w[j] } else { 0.0 })
                    .collect(),
                ramping,
            });
        }
        let next = (0..m)
            .map(|j| {
                if rend[j] <= k1 {
                    v[j]
                } else {
                    z[j] + dir[j] * w[j] * (k1 - k0)
                }
            })
            .collect();
        out.piece_start.push(std::mem::replace(&mut z, next));
        out.direction.push(dir);
        out.ramp_end.push(rend);
    }
    out.piece_start.push(z);
    out
}

/// The command's knots and values cut to [0, t_end] (pieces starting before t_end; the last
/// one ends at t_end).
pub fn cut(knots: &[f64], values: &[Vec<f64>], t_end: f64) -> (Vec<f64>, Vec<Vec<f64>>) {
    let pieces = knots[1..]
        .iter()
        .position(|&k| k >= t_end)
        .map_or(values.len(), |p| p + 1)
        .min(values.len());
    let mut k = knots[..pieces].to_vec();
    k.push(t_end);
    (k, values[..pieces].to_vec())
}

/// x(T) of the PWC control `pwc` from x0 under `limits`, with dx(T)/d(switching times) and
/// dx(T)/d(values) (see the module doc). `x0` and the values' lengths are checked by the caller.
pub fn final_sensitivities<S: System + ?Sized>(
    sys: &S,
    x0: &[f64],
    pwc: &Pwc,
    method: Method,
    limits: &RateLimits,
) -> Result<Sensitivity> {
    let (n, m) = (sys.n_states(), sys.n_controls());
    let knots = pwc.knots();
    let ap = applied(&knots, &pwc.values, limits);
    let pieces = pwc.values.len();
    let names = state_namer(sys);
    let d = n + n * n + 2 * n * m;
    let mut x = x0.to_vec();
    let mut x_knots = vec![DVector::from_column_slice(x0)];
    let mut steps = vec![(0.0, x.clone())];
    let mut transfer = Vec::with_capacity(pieces);
    let mut stretches = ap.stretches.iter().peekable();
    let mut work = TangentWork::default();
    let mut segment = SegmentWork::default();
    for _ in 0..pieces {
        // Augmented state y = (x, Phi, Psiz, Psiu), column-major, restarted at each piece.
        let mut y = vec![0.0; d];
        y[..n].copy_from_slice(&x);
        for k in 0..n {
            y[n + k * n + k] = 1.0;
        }
        let piece = stretches.peek().map_or(0, |s| s.piece);
        while let Some(st) = stretches.next_if(|s| s.piece == piece) {
            // Directions: Phi's columns (0 in u), then e_j for Psiz_j on a ramp or Psiu_j on a hold.
            let mut du = vec![0.0; m * (n + 2 * m)];
            for j in 0..m {
                let col = if st.ramping[j] { n + j } else { n + m + j };
                du[col * m + j] = 1.0;
            }
            let mut u = vec![0.0; m];
            let mut rhs = |t: f64, y: &[f64], dy: &mut [f64]| -> Result<()> {
                st.at(t, &mut u);
                let (head, tail) = dy.split_at_mut(n);
                tangents_in(&mut work, sys, &y[..n], &u, t, &y[n..], &du, head, tail)
            };
            integrate_segment(
                &mut rhs,
                st.a,
                st.b,
                &mut y,
                method,
                &mut segment,
                |t, y, _, previous| {
                    check_finite(y, d, t, &names, previous)?;
                    steps.push((t, y[..n].to_vec()));
                    Ok(())
                },
            )?;
        }
        x.copy_from_slice(&y[..n]);
        x_knots.push(DVector::from_column_slice(&x));
        transfer.push((
            DMatrix::from_column_slice(n, n, &y[n..n + n * n]),
            DMatrix::from_column_slice(n, m, &y[n + n * n..n + n * n + n * m]),
            DMatrix::from_column_slice(n, m, &y[n + n * n + n * m..]),
        ));
    }
    let dp = chain(&ap, &transfer, limits, pwc.sigma(), n, m);
    Ok(Sensitivity {
        x_final: DVector::from_column_slice(&x),
        d_times: dp.columns(0, pwc.sigma()).into_owned(),
        d_values: dp.columns(pwc.sigma(), pieces * m).into_owned(),
        x_knots,
        steps,
    })
}

/// dx(T)/dp (n x (sigma + pieces m), parameters as `optimize::pack`) from each piece's
/// (Phi, Psiz, Psiu) by the chain rule of the module doc.
fn chain(
    ap: &Applied,
    transfer: &[(DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)],
    limits: &RateLimits,
    sigma: usize,
    n: usize,
    m: usize,
) -> DMatrix<f64> {
    let pieces = transfer.len();
    let np = sigma + pieces * m;
    let unit = |q: usize| DVector::<f64>::from_fn(np, |r, _| if r == q { 1.0 } else { 0.0 });
    // d k_i / dp: k_0 = 0 and k_{sigma+1} = T are fixed.
    let dk = |i: usize| {
        if (1..=sigma).contains(&i) {
            unit(i - 1)
        } else {
            DVector::zeros(np)
        }
    };
    let value = |i: usize, j: usize| sigma + i * m + j;
    let mut dz: Vec<DVector<f64>> = (0..m)
        .map(|j| match limits.start {
            Some(_) => DVector::zeros(np),
            None => unit(value(0, j)),
        })
        .collect();
    let mut local = Vec::with_capacity(pieces);
    for (i, (_, psiz, psiu)) in transfer.iter().enumerate() {
        let mut zc = DMatrix::zeros(m, np);
        let mut vs = DMatrix::zeros(m, np);
        for j in 0..m {
            let slope = ap.direction[i][j] * limits.rates[j];
            zc.set_row(j, &(&dz[j] - &dk(i) * slope).transpose());
            vs[(j, value(i, j))] = 1.0;
            dz[j] = if ap.ramp_end[i][j] <= ap.knots[i + 1] {
                unit(value(i, j))
            } else {
                &dz[j] + (dk(i + 1) - dk(i)) * slope
            };
        }
        local.push(psiz * zc + psiu * vs);
    }
    let mut p = DMatrix::<f64>::identity(n, n);
    let mut dp = DMatrix::zeros(n, np);
    for i in (0..pieces).rev() {
        dp += &p * &local[i];
        p = &p * &transfer[i].0;
    }
    dp
}
