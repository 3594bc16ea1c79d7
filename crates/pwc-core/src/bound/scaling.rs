//! The optimal diagonal scaling of the 2-norm bounds (Theorem 1, eq. 3, and eq. 16).
//!
//! The theorem holds in any norm. For the weighted 2-norm ||x||_D = ||D x||_2, D = diag(d) > 0,
//! mu_D(A) = mu_2(D A D^-1), delta_D = ||D (F(x~, u*) - F(x~, u~))||_2, rho_D = ||D e(0)||_2,
//! and since ||e||_2 <= ||e||_D / min_i d_i, gamma_D(t) / min(d) bounds the *Euclidean* error at
//! every t, for every fixed D. So the Euclidean bound reported for a problem in the 2-norm is
//! min_D gamma_D(T) / min(d), found by a pattern search in log d ([`ScalingSettings`]): first one
//! weight per group of states with the same unit (ODIN: m, rad, m/s, rad/s), then every weight.
//! The search runs on a cheap version of the sampled bound (intervals grouped, one Jacobian per
//! group); the reported value is the full sampled bound of the theorem at the chosen D (all 15
//! Jacobians of every interval), and never more than the unscaled one
//! (D = I is where the search starts and is kept if nothing beats it). Why it matters: for ODIN
//! the kinematics eta' = J(eta) nu give dF/dx an off-diagonal block J of norm ~1, whose symmetric
//! part makes mu_2 >= ~0.5 everywhere (e^{0.5 T} ~ 5000 over the 17 s); weighting the angles,
//! velocities and rates ~5 times more than the positions (the restoring moment makes angles and
//! rates an oscillator, nearly skew in its energy norm) brings the mean of l from ~0.7 to ~0.3.
//! For the 1-, inf- and a user-weighted norm nothing is searched: the bounds are in that norm.
//!
//! What is left is structural, not a matter of weights: the positions are pure integrators (dF/dx
//! has zero eigenvalues, so mu >= 0 in *every* norm), the large attitude excursions of the
//! time-optimal manoeuvre (theta ~ -0.8 rad) make the Euler-rate matrix far from orthogonal, and
//! int delta cannot see that u~ - u* averages out, which is what the NLP exploits. Measured on
//! ODIN with 2 switchings (error 0.21, max over time 2.2): Theorem 1 4.3e5 -> ~3.8e3 (the
//! default 2 rounds of at most 150 evaluations a stage; 3 rounds of 300: 3.0e3 at twice the
//! cost); eq. (16) ~1e8 (before the fixes below) -> ~6e4, and `bound_direct` ~2e3. Pointwise min_D mu(A(t))
//! averages ~0.12 against ~0.29 at the best constant D, so a time-varying D(t) (with its
//! D' D^-1 term) could gain at most e^{0.17 T} ~ 20 more, with weights of extreme ratios. The
//! grid density matters little (400 -> 1600 steps: -5%).
//!
//! Cost: the search only asks whether a trial beats the current point, so its objectives are
//! evaluated with cheap lower bounds first ([`super::rayleigh`]: Rayleigh quotients from the
//! current point's eigenvectors) and exactly only where those do not reject the trial; the
//! decisions, so the weights and the reported bounds, are the same. On ODIN with 2 switchings
//! (callgrind, one `bounds()`), of ~646 objective evaluations 429 are rejected by the lower
//! bounds alone and 84 need every eigenvalue (57 of them accepted moves): the Theorem-1 search
//! 354 -> 157 M instructions, eq. (16)'s 333 -> ~165 M.
//!

/// The search for the optimal diagonal scaling.
#[derive(Debug, Clone)]
pub struct ScalingSettings {
    /// Search at all (2-norm problems only); otherwise the scaled results equal the unscaled.
    pub enabled: bool,
    /// After the search over one weight per unit group, search every weight.
    pub per_state: bool,
    /// Rounds of (group stage, per-state stage), stopped early when a round gains < 0.1%.
    pub rounds: usize,
    /// Objective evaluations per stage of the pattern search.
    pub max_evals: usize,
    /// The search stops when its step in ln(d) is below this.
    pub tol: f64,
    /// First step in ln(d) (a quarter of it for the per-state stage and for later rounds).
    pub step: f64,
    /// The weights stay within [1, max_ratio] (after normalising min d = 1).
    pub max_ratio: f64,
    /// The search objectives group the grid intervals (Theorem 1) or thin the samples (eq. 16)
    /// into at most this many (40: on ODIN with 2 switchings the same weights as 80 at half the
    /// cost; 20 gives a Theorem-1 bound 13% higher).
    pub search_intervals: usize,
    /// Full-matrix weightings of Theorem 1 ([`super::sdp`], 2-norm only): on this many time
    /// segments (and on one); 0: not computed (the default: it costs ~10x the other bounds).
    pub full_matrix_segments: usize,
    /// Descent steps per segment of the full-matrix weighting.
    pub full_matrix_iterations: usize,
}

impl Default for ScalingSettings {
    fn default() -> Self {
        ScalingSettings {
            enabled: true,
            per_state: true,
            rounds: 2,
            max_evals: 150,
            tol: 0.1,
            step: 2.0,
            max_ratio: 1e6,
            search_intervals: 40,
            full_matrix_segments: 0,
            full_matrix_iterations: 100,
        }
    }
}

/// d = exp(y) / min exp(y).
pub(super) fn weights_of(y: &[f64]) -> Vec<f64> {
    let m = y.iter().cloned().fold(f64::INFINITY, f64::min);
    y.iter().map(|v| (v - m).exp()).collect()
}

/// weights / min(weights).
pub(super) fn normalised(w: &[f64]) -> Vec<f64> {
    let m = w.iter().cloned().fold(f64::INFINITY, f64::min);
    w.iter().map(|v| v / m).collect()
}

pub(super) fn finite_ln(v: f64) -> f64 {
    if v.is_finite() && v > 0.0 {
        v.ln()
    } else if v == 0.0 {
        f64::NEG_INFINITY
    } else {
        f64::INFINITY
    }
}

/// Groups of states with the same unit: the group index of every state.
fn unit_groups(units: &[String]) -> (Vec<usize>, usize) {
    let mut names: Vec<&String> = vec![];
    let idx = units
        .iter()
        .map(|u| match names.iter().position(|v| *v == u) {
            Some(i) => i,
            None => {
                names.push(u);
                names.len() - 1
            }
        })
        .collect();
    (idx, names.len())
}

/// The objective of a search: `f(y, cutoff)` at ln(d) = y, exact where it is below `cutoff`,
/// otherwise possibly any value >= `cutoff` (a lower bound: [`super::rayleigh`]). The search only
/// compares a trial with the current point, so it needs no more.
pub(super) type Objective<'a> = dyn FnMut(&[f64], f64) -> f64 + 'a;

/// The two-stage pattern search for ln(d) minimising `f` (see [`ScalingSettings`]). Returns
/// ln(d) and the number of evaluations.
pub(super) fn search(
    f: &mut Objective,
    n: usize,
    units: &[String],
    settings: &ScalingSettings,
) -> (Vec<f64>, usize) {
    let half = 0.5 * settings.max_ratio.max(1.0).ln();
    let mut y = vec![0.0; n];
    let mut fy = f(&y, f64::INFINITY);
    let mut evals = 1;
    let (group, n_groups) = if units.len() == n {
        unit_groups(units)
    } else {
        ((0..n).collect(), n)
    };
    let per_state = settings.per_state && (n_groups < n || n_groups == 1);
    // Rounds of (group moves, single-weight moves): a valley along a group direction (e.g. all
    // angles and all rates together) is hard for single-weight moves and vice versa.
    let mut step = settings.step;
    for _round in 0..settings.rounds.max(1) {
        let before = fy;
        if n_groups > 1 {
            let base = y.clone();
            let mut g = |z: &[f64], cutoff: f64| {
                let yy: Vec<f64> = (0..n).map(|i| base[i] + z[group[i]]).collect();
                f(&yy, cutoff)
            };
            let (z, fz, e) = pattern_search(
                &mut g,
                vec![0.0; n_groups],
                step,
                settings.tol,
                settings.max_evals,
                half,
            );
            if fz < fy {
                y = (0..n).map(|i| base[i] + z[group[i]]).collect();
                fy = fz;
            }
            evals += e;
        }
        if per_state {
            let s = if n_groups > 1 { 0.25 * step } else { step };
            let (z, fz, e) =
                pattern_search(f, y.clone(), s, settings.tol, settings.max_evals, half);
            if fz < fy {
                y = z;
                fy = fz;
            }
            evals += e;
        }
        step = 0.25 * settings.step;
        if fy >= before - 1e-3 {
            break;
        }
    }
    (y, evals)
}

/// Compass search: each coordinate by +-step, moves kept while they improve (with doubling
/// along a successful direction), step halved when none does. Coordinates stay in [-half, half].
fn pattern_search(
    f: &mut Objective,
    x0: Vec<f64>,
    step0: f64,
    tol: f64,
    max_evals: usize,
    half: f64,
) -> (Vec<f64>, f64, usize) {
    let p = x0.len();
    let mut x = x0;
    let mut fx = f(&x, f64::INFINITY);
    let mut evals = 1;
    let mut step = step0;
    while step > tol && evals < max_evals {
        let mut improved = false;
        for i in 0..p {
            for dir in [1.0, -1.0] {
                let mut s = step;
                let mut moved = false;
                loop {
                    if evals >= max_evals {
                        break;
                    }
                    let mut y = x.clone();
                    y[i] = (y[i] + dir * s).clamp(-half, half);
                    if y[i] == x[i] {
                        break;
                    }
                    // Only whether it beats the current point matters (the cutoff).
                    let cutoff = fx - 1e-12 * fx.abs();
                    let fy = f(&y, cutoff);
                    evals += 1;
                    if fy < cutoff {
                        x = y;
                        fx = fy;
                        moved = true;
                        s *= 2.0;
                    } else {
                        break;
                    }
                }
                if moved {
                    improved = true;
                    break;
                }
            }
        }
        if !improved {
            step *= 0.5;
        }
    }
    (x, fx, evals)
}
