//! The error bounds of `pwc::bound`: the optimal diagonal scaling of Theorem 1 and eq. (16), the
//! eq. (16) bound against the midrange PWC control it is about, and the fast largest eigenvalue.

use nalgebra::DMatrix;
use pwc::bound::{
    bounds, full_matrix_weighting, theorem1_full_matrix, BoundSettings, Eq16Samples,
    ScalingSettings, Theorem1Samples,
};
use pwc::integrate::{simulate, Method, Trajectory};
use pwc::lognorm::{symmetric_max_eigenvalue, Norm};
use pwc::models::{Linear, Pendulum};
use pwc::optimize::{solve, sweep, sweep_apriori, PwcProblem, SolveSettings};
use pwc::signal::{Pwc, Signal};
use pwc::system::System;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn euclid(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// x' = A x + B u with mu_2(A) = -1 + 5 = 4 > 0, but diag(1, 10) A diag(1, 10)^-1 has
/// mu_2 = -1 + 0.5 < 0: the plain 2-norm bound grows like e^{4 t}, the scaled one decays.
fn skewed_linear() -> Linear {
    Linear::new(
        DMatrix::from_row_slice(2, 2, &[-1.0, 10.0, 0.0, -1.0]),
        DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
    )
    .unwrap()
}

/// A fast-switching reference on [0, t_end]: 2 sign(sin(3 t)) (t / t_end) on `n` knots.
fn chattering_reference(t_end: f64, n: usize, amp: f64) -> Signal {
    let knots: Vec<f64> = (0..=n).map(|k| t_end * k as f64 / n as f64).collect();
    let values: Vec<Vec<f64>> = (0..n)
        .map(|k| {
            let t = knots[k] + 0.5 * t_end / n as f64;
            vec![amp * (3.0 * t + 0.3).sin().signum() * (0.3 + t / t_end)]
        })
        .collect();
    Signal::new(vec!["u".into()], knots, values).unwrap()
}

fn units<S: System>(sys: &S) -> Vec<String> {
    sys.states().into_iter().map(|q| q.unit).collect()
}

/// Random 2-switching PWC controls (and a perturbed start): the optimised Euclidean bound holds
/// at every grid time and is never above the unscaled one; the same for eq. (16).
fn check_random_controls<S: System>(
    sys: &S,
    reference: &Signal,
    x0: &[f64],
    t_end: f64,
    umax: f64,
    seed: u64,
) -> Vec<(f64, f64)> {
    let m = Method::Rk4 {
        step_s: t_end / 600.0,
    };
    let xr = simulate(sys, x0, reference, t_end, m).unwrap();
    let mut rng = Rng(seed);
    let mut ratios = vec![];
    let settings = ScalingSettings::default();
    for _ in 0..4 {
        let mut ts = vec![
            0.1 + 0.8 * t_end * rng.next(),
            0.1 + 0.8 * t_end * rng.next(),
        ];
        ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
        if ts[1] - ts[0] < 1e-3 {
            ts[1] += 0.05;
        }
        let values = (0..3)
            .map(|_| vec![umax * (2.0 * rng.next() - 1.0)])
            .collect();
        let up = Pwc::new(ts.clone(), values, t_end)
            .unwrap()
            .to_signal(&["u".into()]);
        let x0p: Vec<f64> = x0.iter().map(|v| v + 0.05 * (rng.next() - 0.5)).collect();
        let xp = simulate(sys, &x0p, &up, t_end, m).unwrap();
        let samples = Theorem1Samples::new(sys, &xr, reference, &xp, &up, t_end, 300).unwrap();
        let opt = samples.optimal(&units(sys), &settings);
        let th = &opt.theorem1;
        let w = th.weights.as_ref().expect("weights of the scaled bound");
        assert!((w.iter().cloned().fold(f64::INFINITY, f64::min) - 1.0).abs() < 1e-12);
        for (k, (b, a)) in th.bound.iter().zip(&th.actual).enumerate() {
            // actual is the Euclidean error, recomputed here at the grid time.
            let t = th.t[k];
            let e = euclid(&xr.sample(t), &xp.sample(t));
            assert!((a - e).abs() <= 1e-12 * (1.0 + e), "actual {a} vs {e}");
            assert!(
                b.is_finite() && *b >= e * (1.0 - 1e-9),
                "t = {t}: scaled bound {b} < error {e} (weights {w:?})"
            );
        }
        assert!(
            th.final_bound() <= opt.unscaled_bound * (1.0 + 1e-12),
            "{} > {}",
            th.final_bound(),
            opt.unscaled_bound
        );
        // The unscaled bound is the plain 2-norm one.
        let plain = samples.evaluate(&Norm::Two).final_bound();
        assert!((plain - opt.unscaled_bound).abs() <= 1e-12 * plain);
        // Eq. (16) for these switching times: scaled <= unscaled, direct <= k_g form.
        let e16 = Eq16Samples::new(sys, &xr, reference, &ts, t_end, 60)
            .unwrap()
            .optimal(&units(sys), &settings);
        assert!(e16.eq16.bound <= e16.unscaled.bound * (1.0 + 1e-12));
        assert!(e16.eq16.bound_direct <= e16.eq16.bound * (1.0 + 1e-12));
        assert!(e16.unscaled.bound_direct <= e16.unscaled.bound * (1.0 + 1e-12));
        ratios.push((th.final_bound(), opt.unscaled_bound));
    }
    ratios
}

#[test]
fn scaled_theorem1_holds_for_random_pendulum_controls() {
    let sys = Pendulum::default();
    let t_end = 3.0;
    let reference = Pwc::new(
        vec![0.4, 0.9, 1.7, 2.2],
        vec![vec![2.0], vec![-2.0], vec![1.0], vec![-0.5], vec![2.0]],
        t_end,
    )
    .unwrap()
    .to_signal(&["u".into()]);
    check_random_controls(&sys, &reference, &[0.5, -0.2], t_end, 2.0, 11);
}

#[test]
fn scaled_theorem1_holds_for_random_linear_controls_and_is_much_smaller() {
    let sys = skewed_linear();
    let a = sys.a.clone();
    // mu_2(A) > 0, but negative after the diagonal similarity diag(1, 10).
    assert!(Norm::Two.log_norm(&a) > 3.9);
    assert!(Norm::Weighted2(vec![1.0, 10.0]).log_norm(&a) < -0.4);
    let t_end = 3.0;
    let reference = chattering_reference(t_end, 60, 1.0);
    let ratios = check_random_controls(&sys, &reference, &[0.2, -0.1], t_end, 1.0, 5);
    for (scaled, unscaled) in ratios {
        // e^{4 T} = 1.6e5 against a decaying bound times the weight ratio (~10).
        assert!(
            scaled * 1e3 < unscaled,
            "scaled {scaled} vs unscaled {unscaled}"
        );
    }
}

/// The midrange PWC control of eq. (12): (max + min) / 2 of u* on each piece.
fn midrange(reference: &Signal, times: &[f64], t_end: f64) -> Pwc {
    let mut knots = vec![0.0];
    knots.extend_from_slice(times);
    knots.push(t_end);
    let m = reference.dim();
    let values = knots
        .windows(2)
        .map(|w| {
            let (mut lo, mut hi) = (vec![f64::INFINITY; m], vec![f64::NEG_INFINITY; m]);
            for (k, v) in reference.values.iter().enumerate() {
                let (a, b) = (reference.knots[k], reference.knots[k + 1]);
                // (Overlaps of rounding size, e.g. 0.1 * 3 against the knot 9 / 30 * 3, do not count.)
                if b.min(w[1]) - a.max(w[0]) > 1e-9 {
                    for j in 0..m {
                        lo[j] = lo[j].min(v[j]);
                        hi[j] = hi[j].max(v[j]);
                    }
                }
            }
            (0..m).map(|j| 0.5 * (lo[j] + hi[j])).collect()
        })
        .collect();
    Pwc::new(times.to_vec(), values, t_end).unwrap()
}

fn check_eq16_midrange<S: System>(sys: &S, reference: &Signal, x0: &[f64], t_end: f64) {
    let m = Method::Rk4 {
        step_s: t_end / 800.0,
    };
    let xr: Trajectory = simulate(sys, x0, reference, t_end, m).unwrap();
    let names = reference.names.clone();
    for times in [
        vec![t_end / 3.0, 2.0 * t_end / 3.0],
        vec![0.37 * t_end],
        vec![0.1 * t_end, 0.45 * t_end, 0.8 * t_end],
    ] {
        let pwc = midrange(reference, &times, t_end);
        let xp = simulate(sys, x0, &pwc.to_signal(&names), t_end, m).unwrap();
        let e: Vec<f64> = xp
            .final_state()
            .iter()
            .zip(xr.final_state())
            .map(|(a, b)| a - b)
            .collect();
        let samples = Eq16Samples::new(sys, &xr, reference, &times, t_end, 80).unwrap();
        let opt = samples.optimal(&units(sys), &ScalingSettings::default());
        let err2 = Norm::Two.vector(&e);
        assert!(err2 > 0.0);
        for (what, b) in [
            ("scaled", opt.eq16.bound),
            ("scaled direct", opt.eq16.bound_direct),
            ("unscaled", opt.unscaled.bound),
            ("unscaled direct", opt.unscaled.bound_direct),
        ] {
            assert!(
                b.is_finite() && b >= err2,
                "{times:?} {what}: eq16 {b} < error {err2}"
            );
        }
        // The midrange values are the ones the bound is about.
        for (p, v) in opt.eq16.pieces.iter().zip(&pwc.values) {
            assert!(
                euclid(&p.midrange, v) < 1e-12,
                "{times:?}: piece [{}, {}] midrange {:?} vs {v:?}",
                p.start_s,
                p.end_s,
                p.midrange
            );
        }
        for norm in [Norm::One, Norm::Inf, Norm::Weighted2(vec![2.0, 0.5])] {
            let b = samples.evaluate(&norm);
            assert!(
                b.bound >= norm.vector(&e),
                "{norm:?}: {} < {}",
                b.bound,
                norm.vector(&e)
            );
            assert!(b.weights.is_none());
        }
    }
}

#[test]
fn eq16_bounds_the_midrange_control() {
    let sys = Pendulum::default();
    let reference = chattering_reference(3.0, 90, 2.0);
    check_eq16_midrange(&sys, &reference, &[0.3, 0.0], 3.0);
    let sys = skewed_linear();
    let reference = chattering_reference(3.0, 90, 1.0);
    check_eq16_midrange(&sys, &reference, &[0.0, 0.0], 3.0);
}

#[test]
fn eq16_a_priori_bounds_its_own_control_and_the_sweep_errors() {
    // Eq. (16) from the reference alone, for each count of a sweep: it bounds the error of the
    // midrange control at its own switching times (what it claims), and therefore, since the
    // NLP does at least as well, the sweep's errors; it is the smaller of its two placements.
    let sys = Pendulum::default();
    let t_end = 3.0;
    let reference = chattering_reference(t_end, 90, 2.0);
    let x0 = vec![0.3, 0.0];
    let problem = PwcProblem::new(&sys, x0.clone(), t_end, reference.clone(), 0);
    let settings = SolveSettings::default();
    let counts = [0, 1, 2, 3];
    let apriori = sweep_apriori(&sys, &problem, &counts, &settings).unwrap();
    let solved = sweep(&sys, &problem, &counts, &settings, &|_| {});
    let m = settings.method_for(t_end);
    let xr = simulate(&sys, &x0, &reference, t_end, m).unwrap();
    for (a, (s, r)) in apriori.iter().zip(&solved) {
        assert_eq!(a.switchings, *s);
        assert_eq!(a.switching_times_s.len(), *s);
        let sol = r.as_ref().unwrap();
        assert!(
            a.bound.is_finite() && a.bound >= sol.final_error_norm,
            "sigma {s}: a priori {} < solved error {}",
            a.bound,
            sol.final_error_norm
        );
        assert!(a.bound_direct <= a.bound * (1.0 + 1e-12));
        let pwc = midrange(&reference, &a.switching_times_s, t_end);
        let xp = simulate(&sys, &x0, &pwc.to_signal(&reference.names), t_end, m).unwrap();
        let own = euclid(xp.final_state(), xr.final_state());
        assert!(a.bound >= own, "sigma {s}: a priori {} < {own}", a.bound);
        // Never above eq. (16) at evenly spaced times (one of the two placements tried).
        let even: Vec<f64> = (1..=*s)
            .map(|i| t_end * i as f64 / (*s + 1) as f64)
            .collect();
        let per_piece = settings.guess_samples.max(settings.bound_grid / (s + 1));
        let e = Eq16Samples::new(&sys, &xr, &reference, &even, t_end, per_piece)
            .unwrap()
            .optimal(&units(&sys), &ScalingSettings::default());
        assert!(
            a.bound <= e.eq16.bound,
            "sigma {s}: {} > {}",
            a.bound,
            e.eq16.bound
        );
    }
}

#[test]
fn eq16_a_priori_keeps_a_pwc_references_own_times_for_more_switchings_than_it_has() {
    // A reference of 4 pieces (3 switchings): for 3 switchings and more the a-priori times are
    // the reference's own switchings (plus splits of its pieces), where u* is constant on every
    // piece, so eq. (16) is 0, and they are labelled as the segmentation they are (they used to
    // be evenly spaced, labelled "segmentation", with bounds above the fewer count's 0).
    let sys = Pendulum::default();
    let t_end = 3.0;
    let reference = Signal::new(
        vec!["u".into()],
        vec![0.0, 0.4, 1.1, 2.0, 3.0],
        vec![vec![1.0], vec![-1.5], vec![0.5], vec![-0.5]],
    )
    .unwrap();
    let problem = PwcProblem::new(&sys, vec![0.3, 0.0], t_end, reference, 0);
    let counts = [3, 4, 5, 8];
    let apriori = sweep_apriori(&sys, &problem, &counts, &SolveSettings::default()).unwrap();
    assert_eq!(apriori.len(), counts.len());
    for a in &apriori {
        assert_eq!(a.times_kind, "segmentation", "sigma {}", a.switchings);
        assert!(a.bound.abs() < 1e-12, "sigma {}: {}", a.switchings, a.bound);
        for t in [0.4, 1.1, 2.0] {
            assert!(
                a.switching_times_s.iter().any(|&s| (s - t).abs() < 1e-12),
                "sigma {}: {:?} lacks the reference's switching at {t}",
                a.switchings,
                a.switching_times_s
            );
        }
        assert!(a.switching_times_s.windows(2).all(|w| w[0] < w[1]));
    }
    // By increasing count, each once, whatever order the counts are asked in.
    let again = sweep_apriori(&sys, &problem, &[8, 3, 3], &SolveSettings::default()).unwrap();
    let order: Vec<usize> = again.iter().map(|a| a.switchings).collect();
    assert_eq!(order, vec![3, 8]);
}

#[test]
fn eq16_lbar_is_the_mean_of_a_constant_l_and_factors_are_exponential() {
    // Linear: dF/dx = A everywhere, so l-bar = int l / Delta = mu(A) on every piece, k_g = ||B||.
    let sys = skewed_linear();
    let reference = chattering_reference(2.0, 40, 1.0);
    let xr = simulate(
        &sys,
        &[0.0, 0.0],
        &reference,
        2.0,
        Method::Rk4 { step_s: 0.005 },
    )
    .unwrap();
    let s = Eq16Samples::new(&sys, &xr, &reference, &[0.5, 1.2], 2.0, 30).unwrap();
    let e = s.evaluate(&Norm::Two);
    let mu = Norm::Two.log_norm(&sys.a);
    let mut want = 0.0;
    for p in &e.pieces {
        let d = p.end_s - p.start_s;
        assert!((p.l_bar - mu).abs() < 1e-9, "{} vs {mu}", p.l_bar);
        assert!((p.l_integral - mu * d).abs() < 1e-9);
        assert!((p.k_g - 1.0).abs() < 1e-12);
        want = (mu * d).exp() * want + p.delta_u * (mu * d).exp_m1() / mu;
    }
    assert!(
        (e.bound - want).abs() <= 1e-12 * want,
        "{} vs {want}",
        e.bound
    );
}

#[test]
fn fast_largest_eigenvalue_matches_nalgebra_from_above() {
    let mut rng = Rng(3);
    for n in [1usize, 2, 3, 5, 12, 20] {
        for _ in 0..50 {
            let scale = 10f64.powf(4.0 * rng.next() - 2.0);
            let a = DMatrix::from_fn(n, n, |_, _| scale * (rng.next() - 0.5));
            let s = (&a + a.transpose()) * 0.5;
            let exact = s.symmetric_eigenvalues().max();
            let mut v: Vec<f64> = s.iter().copied().collect();
            let fast = symmetric_max_eigenvalue(&mut v, n);
            let tol = 1e-12 * scale * n as f64;
            assert!(fast >= exact - tol, "n {n}: {fast} < {exact}");
            assert!(
                fast <= exact + 1e-7 * scale * n as f64,
                "n {n}: {fast} >> {exact}"
            );
        }
    }
    // Repeated eigenvalues and a zero matrix.
    let mut eye: Vec<f64> = DMatrix::<f64>::identity(6, 6).iter().copied().collect();
    let l = symmetric_max_eigenvalue(&mut eye, 6);
    assert!((l - 1.0).abs() < 1e-12 && l >= 1.0);
    assert_eq!(symmetric_max_eigenvalue(&mut [0.0; 9], 3), 0.0);
}

#[test]
fn solve_reports_scaled_and_unscaled_bounds() {
    let sys = Pendulum::default();
    let t_end = 3.0;
    let reference = chattering_reference(t_end, 60, 2.0);
    let settings = SolveSettings {
        method: Method::Rk4 { step_s: 0.01 },
        max_iter: 30,
        random_starts: 0,
        ..Default::default()
    };
    let problem = PwcProblem::new(&sys, vec![0.3, 0.0], t_end, reference.clone(), 2);
    let sol = solve(&sys, &problem, &settings, &|_| {}).unwrap();
    assert!(sol.bounds.bound_theorem1 >= sol.final_error_norm);
    assert!(sol.bounds.bound_theorem1 <= sol.bounds.bound_theorem1_unscaled * (1.0 + 1e-12));
    assert!(sol.bounds.bound_eq16 <= sol.bounds.bound_eq16_unscaled * (1.0 + 1e-12));
    assert!(sol.bounds.bound_eq16_direct <= sol.bounds.bound_eq16);
    assert_eq!(sol.bounds.bound_theorem1_weights.as_ref().unwrap().len(), 2);
    assert_eq!(sol.bounds.bound_eq16_weights.as_ref().unwrap().len(), 2);
    let report = pwc::report::build_report(&sys, &problem, &sol);
    let json: serde_json::Value = serde_json::from_str(&report.to_json()).unwrap();
    for key in [
        "bound_theorem1",
        "bound_eq16",
        "bound_theorem1_unscaled",
        "bound_eq16_unscaled",
        "bound_eq16_direct",
        "bound_theorem1_weights",
        "bound_eq16_weights",
        "bound_seconds",
        "bound_norm",
        "final_error_in_bound_norm",
        "bound_theorem1_ratio",
        "bound_eq16_ratio",
        "bound_aposteriori",
        "bound_aposteriori_first_order",
        "bound_aposteriori_rigorous",
        "bound_aposteriori_ratio",
        "bound_validated",
        "bound_validated_rigorous",
        "bound_validated_ratio",
        "bound_best",
        "bound_best_kind",
        "bound_rigorous",
        "bound_best_ratio",
    ] {
        assert!(json.get(key).is_some(), "report lacks {key}");
    }
    // The best bound: the smallest rigorous bound on the returned control's error (the
    // pendulum is interval-exact): the validated one, never above the others.
    let b = &sol.bounds;
    let v = b.bound_validated.unwrap();
    assert!(b.bound_best >= sol.final_error_norm);
    assert!(b.bound_best <= b.bound_aposteriori && b.bound_best <= b.bound_theorem1);
    assert!(b.bound_aposteriori >= sol.final_error_norm && b.bound_aposteriori_rigorous);
    assert!(v >= sol.final_error_norm && b.bound_validated_rigorous);
    assert_eq!(b.bound_best_kind, "validated");
    assert_eq!((b.bound_best, b.bound_rigorous), (v, true));
    assert_eq!(json["bound_best"].as_f64(), Some(b.bound_best));
    assert_eq!(json["bound_rigorous"].as_bool(), Some(b.bound_rigorous));
    // Other norms: no search, the bound is the unscaled one in that norm.
    let p1 = PwcProblem {
        norm: Norm::Inf,
        ..problem
    };
    let sol1 = solve(&sys, &p1, &settings, &|_| {}).unwrap();
    assert!(
        sol1.bounds.bound_theorem1_weights.is_none() && sol1.bounds.bound_eq16_weights.is_none()
    );
    assert_eq!(
        sol1.bounds.bound_theorem1,
        sol1.bounds.bound_theorem1_unscaled
    );
    assert_eq!(sol1.bounds.bound_eq16, sol1.bounds.bound_eq16_unscaled);
    assert!(sol1.bounds.bound_theorem1 >= Norm::Inf.vector(&sol1.final_error));
    // And bounds() directly: the 2-norm bound is the scaled one.
    let m = Method::Rk4 { step_s: 0.01 };
    let xr = simulate(&sys, &[0.3, 0.0], &reference, t_end, m).unwrap();
    let up = sol.pwc.to_signal(&["u".into()]);
    let xp = simulate(&sys, &[0.3, 0.0], &up, t_end, m).unwrap();
    let b = bounds(
        &sys,
        &Norm::Two,
        (&xr, &reference, None),
        &xp,
        &up,
        &sol.pwc.switching_times,
        t_end,
        200,
        40,
        &BoundSettings::default(),
    )
    .unwrap();
    assert!(b.theorem1.weights.is_some() && b.theorem1.final_bound() <= b.theorem1_unscaled);
    let off = BoundSettings {
        scaling: ScalingSettings {
            enabled: false,
            ..Default::default()
        },
        ..Default::default()
    };
    let b0 = bounds(
        &sys,
        &Norm::Two,
        (&xr, &reference, None),
        &xp,
        &up,
        &sol.pwc.switching_times,
        t_end,
        200,
        40,
        &off,
    )
    .unwrap();
    assert_eq!(b0.theorem1.final_bound(), b0.theorem1_unscaled);
    assert_eq!(b0.eq16.bound, b0.eq16_unscaled.bound);
}

/// mu_P(A) = lambda_max of the symmetric part of L A L^-1, P = L'L.
fn mu_full(l: &DMatrix<f64>, a: &DMatrix<f64>) -> f64 {
    let m = l * a * l.clone().try_inverse().unwrap();
    ((&m + m.transpose()) * 0.5).symmetric_eigenvalues().max()
}

#[test]
fn the_full_matrix_weighting_finds_the_spectral_abscissa_of_a_non_normal_matrix() {
    // A = V B V^-1 with V far from orthogonal: mu_2(A) is large and positive, but in the norm
    // ||V^-1 x|| mu is the spectral abscissa of A (the smallest mu in any norm): -1 for real
    // eigenvalues -1, -3, and for the rotation block [[-1, 2], [-2, -1]] (eigenvalues -1 +- 2i).
    let v = DMatrix::from_row_slice(3, 3, &[1.0, 4.0, 0.0, 0.0, 1.0, 3.0, 0.0, 0.0, 0.2]);
    let vinv = v.clone().try_inverse().unwrap();
    for b in [
        DMatrix::from_row_slice(3, 3, &[-1.0, 0.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0, -2.0]),
        DMatrix::from_row_slice(3, 3, &[-1.0, 2.0, 0.0, -2.0, -1.0, 0.0, 0.0, 0.0, -4.0]),
    ] {
        let a = &v * &b * &vinv;
        let mu2 = Norm::Two.log_norm(&a);
        assert!(mu2 > 1.0, "{mu2}");
        let (l, mu) = full_matrix_weighting(&[a.clone()], &DMatrix::identity(3, 3), 400);
        // The optimum is -1 (the known P = V^-T V^-1 attains it, no norm does better).
        assert!((mu_full(&vinv, &a) + 1.0).abs() < 1e-9);
        assert!(mu >= -1.0 - 1e-9 && mu < -1.0 + 2e-2, "{mu} (mu_2 {mu2})");
        assert!((mu_full(&l, &a) - mu).abs() < 1e-9);
        // Normalised: the smallest singular value of L is 1, so ||e||_2 <= ||L e||_2.
        assert!((l.singular_values().min() - 1.0).abs() < 1e-9);
    }
}

#[test]
fn the_full_matrix_theorem1_bound_holds_and_beats_the_diagonal_one() {
    // x' = A x + B u with A = V R V^-1, R = [[-1, 2], [-2, -1]], V = [[1, 2], [0, 1]]:
    // A = [[-5, 10], [-2, 3]]. A diagonal scaling at best cancels the off-diagonal part of the
    // symmetric part, mu = max(a_11, a_22) = 3 > 0; the full P = V^-T V^-1 gives -1 < 0.
    let a = DMatrix::from_row_slice(2, 2, &[-5.0, 10.0, -2.0, 3.0]);
    let sys = Linear::new(a, DMatrix::from_row_slice(2, 1, &[0.0, 1.0])).unwrap();
    let t_end = 3.0;
    let reference = chattering_reference(t_end, 60, 1.0);
    let m = Method::Rk4 {
        step_s: t_end / 600.0,
    };
    let xr = simulate(&sys, &[0.0, 0.0], &reference, t_end, m).unwrap();
    for times in [vec![1.0, 2.0], vec![0.7]] {
        let pwc = midrange(&reference, &times, t_end);
        let up = pwc.to_signal(&reference.names);
        let xp = simulate(&sys, &[0.0, 0.0], &up, t_end, m).unwrap();
        let err = euclid(xp.final_state(), xr.final_state());
        let th = Theorem1Samples::new(&sys, &xr, &reference, &xp, &up, t_end, 200).unwrap();
        let diag = th
            .optimal(&units(&sys), &ScalingSettings::default())
            .theorem1;
        let w = diag.weights.clone().unwrap();
        for segments in [1, 4] {
            let full = theorem1_full_matrix(&th, &w, segments, 200);
            assert!(full.bound >= err, "{segments}: {} < {err}", full.bound);
            assert!(
                full.bound < 0.5 * diag.final_bound(),
                "{segments}: full {} vs diagonal {}",
                full.bound,
                diag.final_bound()
            );
            assert_eq!(full.changes.len() + 1, full.segments);
            assert!(full.changes.iter().all(|c| *c >= 1.0 - 1e-12));
        }
    }
}
