//! The generated forecast error (perturb.rs): its stated statistics (variance, spatial and
//! temporal correlation) over many seeds, reproducibility, exact derivatives, bad statistics.
use num_dual::Dual64;
use pwc_ocean::currents::{CurrentField, ShearedCurrent};
use pwc_ocean::perturb::{ForecastError, Perturbed};

fn error() -> ForecastError {
    ForecastError {
        std_m_s: 0.05,
        length_m: 20e3,
        depth_m: 300.0,
        time_s: 24.0 * 3600.0,
        modes: 64,
    }
}

#[test]
fn the_perturbation_has_the_stated_variance_and_correlations() {
    let base = ShearedCurrent::default();
    let t = base.t0 + 3600.0;
    let seeds = 600;
    let (mut var, mut cov_l, mut cov_t, mut cov_z) = (0.0, 0.0, 0.0, 0.0);
    for s in 0..seeds {
        let f = Perturbed::new(base.clone(), error(), s, 68.7).unwrap();
        let a = f.perturbation([1e3, 2e3], 100.0, t)[0];
        let b = f.perturbation([1e3 + 20e3, 2e3], 100.0, t)[0];
        let c = f.perturbation([1e3, 2e3], 100.0, t + 24.0 * 3600.0)[0];
        let d = f.perturbation([1e3, 2e3], 400.0, t)[0];
        var += a * a;
        cov_l += a * b;
        cov_t += a * c;
        cov_z += a * d;
    }
    let n = seeds as f64;
    let (rl, rt, rz) = (cov_l / var, cov_t / var, cov_z / var);
    let var = var / n;
    // std 0.05 m/s: variance 2.5e-3 (m/s)^2 to sampling accuracy (600 draws: ~6 %).
    assert!((var / 2.5e-3 - 1.0).abs() < 0.2, "variance {var}");
    // One correlation length (or time, or vertical length) apart: exp(-1/2) = 0.61.
    for r in [rl, rt, rz] {
        assert!(
            (r - (-0.5f64).exp()).abs() < 0.12,
            "correlation {r} ({rl}, {rt}, {rz})"
        );
    }
}

#[test]
fn the_same_seed_gives_the_same_member_and_derivatives_are_exact() {
    let base = ShearedCurrent::default();
    let t = base.t0 + 7200.0;
    let f = Perturbed::new(base.clone(), error(), 4, 68.7).unwrap();
    let g = Perturbed::new(base.clone(), error(), 4, 68.7).unwrap();
    let h = Perturbed::new(base.clone(), error(), 5, 68.7).unwrap();
    let p = [5e3, -3e3];
    assert_eq!(
        f.velocity(p, 50.0, t).unwrap(),
        g.velocity(p, 50.0, t).unwrap()
    );
    assert_ne!(
        f.velocity(p, 50.0, t).unwrap(),
        h.velocity(p, 50.0, t).unwrap()
    );
    let nominal: [f64; 2] = base.velocity(p, 50.0, t).unwrap();
    let w: [f64; 2] = f.velocity(p, 50.0, t).unwrap();
    assert!(w.iter().zip(&nominal).all(|(a, b)| (a - b).abs() < 0.5));
    // d/dx by a dual number against a central difference.
    let xd = Dual64::from_re(p[0]).derivative();
    let wd = f
        .velocity([xd, Dual64::from_re(p[1])], Dual64::from_re(50.0), t)
        .unwrap();
    let hstep = 1.0;
    let wp = f.velocity([p[0] + hstep, p[1]], 50.0, t).unwrap();
    let wm = f.velocity([p[0] - hstep, p[1]], 50.0, t).unwrap();
    for k in 0..2 {
        let fd = (wp[k] - wm[k]) / (2.0 * hstep);
        assert!((wd[k].eps - fd).abs() < 1e-9, "{} vs {fd}", wd[k].eps);
        assert!((wd[k].re - w[k]).abs() < 1e-15);
    }
}

#[test]
fn bad_statistics_name_the_field() {
    let base = ShearedCurrent::default();
    for (e, field) in [
        (
            ForecastError {
                std_m_s: -0.1,
                ..error()
            },
            "ensemble.current_error.std_m_s",
        ),
        (
            ForecastError {
                length_m: 0.0,
                ..error()
            },
            "ensemble.current_error.length_km",
        ),
        (
            ForecastError {
                time_s: f64::NAN,
                ..error()
            },
            "ensemble.current_error.time_h",
        ),
    ] {
        match Perturbed::new(base.clone(), e, 1, 68.7) {
            Err(pwc_core::Error::Input { field: f, .. }) => assert_eq!(f, field),
            other => panic!("{field}: {other:?}"),
        }
    }
}
