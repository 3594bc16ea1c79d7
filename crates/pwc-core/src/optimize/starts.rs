//! The starts of the NLP (see [`super`]): eq. (19) values on even, segmented and largest-jump
//! times, the sampled reference, the opposite guesses, seeded random values and the warm start;
//! and the two maps between switching counts, [`coarsen`] (sigma + 1 -> sigma) and [`refine`]
//! (sigma -> sigma + 1).

use super::{check_fits, PwcProblem, SolveSettings};
use crate::error::Result;
use crate::guess::{
    enforce_dwell, even_times, largest_jump_times, sampled_reference, segmentation_times,
    values_for_times,
};
use crate::integrate::Trajectory;
use crate::signal::Pwc;
use crate::system::System;
use rayon::prelude::*;

/// SplitMix64: a tiny deterministic generator for the seeded random starts and the ensembles'
/// seeded samples (a dependency for ten lines was not worth it). `SplitMix(seed)`.
pub struct SplitMix(pub u64);
impl SplitMix {
    /// The next number, uniform in [0, 1).
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E3779B97F4A7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58476D1CE4E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D049BB133111EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A start computed on demand.
type Make<'a> = Box<dyn Fn() -> Result<Pwc> + Sync + 'a>;

/// The labelled starts of a solve (see the module doc), in a fixed order. Only those that
/// `settings.only_starts` names are computed (all if it is empty): a sweep's refined try wants
/// its warm start alone, and the eq. (19) starts cost about as much as screening them (the
/// float: a global search per piece). The deterministic starts are computed in parallel if
/// `settings.parallel`; the random ones always draw from the one seeded sequence in order, so
/// each is the same whichever are kept.
pub fn starts<S: System + ?Sized>(
    sys: &S,
    problem: &PwcProblem,
    settings: &SolveSettings,
    xr: &Trajectory,
) -> Vec<(String, Result<Pwc>)> {
    let (s, t, d) = (problem.sigma, problem.horizon_s, problem.min_dwell_s);
    let (lo, hi) = (&problem.lower, &problem.upper);
    let ur = &problem.reference;
    let wanted = |label: &str| {
        settings.only_starts.is_empty() || settings.only_starts.iter().any(|l| l == label)
    };
    let mut even = even_times(s, t);
    let _ = enforce_dwell(&mut even, t, d);
    let even = &even;
    let eq19 = move |times: &[f64]| {
        values_for_times(
            sys,
            &problem.norm,
            xr,
            ur,
            times,
            t,
            lo,
            hi,
            settings.guess_samples,
        )
    };
    let constant = move |v: Vec<f64>| Pwc::new(even.clone(), vec![v; s + 1], t);
    let deterministic: Vec<(&str, Make)> = vec![
        ("eq19-even", Box::new(move || eq19(even))),
        (
            "eq19-segmentation",
            Box::new(move || {
                segmentation_times(sys, &problem.norm, xr, ur, s, t, d).and_then(|ts| eq19(&ts))
            }),
        ),
        (
            "eq19-largest-jumps",
            Box::new(move || eq19(&largest_jump_times(ur, s, t, lo, hi, d))),
        ),
        (
            "sampled-reference",
            Box::new(move || {
                sampled_reference(ur, s, t, lo, hi).map(|mut p| {
                    let _ = enforce_dwell(&mut p.switching_times, t, d);
                    p
                })
            }),
        ),
        (
            "zero",
            Box::new(move || constant((0..lo.len()).map(|j| 0.0f64.clamp(lo[j], hi[j])).collect())),
        ),
        ("full", Box::new(move || constant(hi.clone()))),
    ];
    let chosen: Vec<(&str, Make)> = deterministic
        .into_iter()
        .filter(|(label, _)| wanted(label))
        .collect();
    let make = |(label, f): &(&str, Make)| (label.to_string(), f());
    let mut out: Vec<(String, Result<Pwc>)> = if settings.parallel {
        chosen.par_iter().map(make).collect()
    } else {
        chosen.iter().map(make).collect()
    };
    let mut rng = SplitMix(settings.seed);
    for k in 0..settings.random_starts {
        let values = (0..=s)
            .map(|_| {
                (0..lo.len())
                    .map(|j| lo[j] + (hi[j] - lo[j]) * rng.next_f64())
                    .collect()
            })
            .collect();
        // Every other random start also draws its switching times (sorted, with the dwell).
        let times = if k % 2 == 0 {
            even.clone()
        } else {
            let mut ts: Vec<f64> = (0..s).map(|_| t * rng.next_f64()).collect();
            ts.sort_by(|a, b| a.partial_cmp(b).unwrap());
            let _ = enforce_dwell(&mut ts, t, d.max(1e-3 * t / (s + 1) as f64));
            ts
        };
        let label = format!("random-{}", k + 1);
        if wanted(&label) {
            out.push((label, Pwc::new(times, values, t)));
        }
    }
    if let Some(w) = &settings.warm_start {
        if w.sigma() == s && (w.horizon - t).abs() <= 1e-9 * t && wanted("warm-start") {
            // Used as it is, so it must fit the problem.
            let fits = check_fits(problem, w);
            out.push(("warm-start".into(), fits.map(|_| w.clone())));
        }
    }
    out
}

/// Every way of removing one switching from `p`: pieces i and i + 1 merged, with the
/// duration-weighted mean of their values. Starts for sigma from a solution for sigma + 1.
pub fn coarsen(p: &Pwc) -> Vec<Pwc> {
    let k = p.knots();
    (0..p.sigma())
        .map(|i| {
            let (d0, d1) = (k[i + 1] - k[i], k[i + 2] - k[i + 1]);
            let mut values = p.values.clone();
            values[i] = p.values[i]
                .iter()
                .zip(&p.values[i + 1])
                .map(|(a, b)| (a * d0 + b * d1) / (d0 + d1))
                .collect();
            values.remove(i + 1);
            let mut times = p.switching_times.clone();
            times.remove(i);
            Pwc {
                switching_times: times,
                values,
                horizon: p.horizon,
            }
        })
        .collect()
}

/// A control with one more switching and the same trajectory: the longest piece split in two.
pub fn refine(pwc: &Pwc) -> Pwc {
    let k = pwc.knots();
    let i = (0..pwc.values.len())
        .max_by(|&a, &b| (k[a + 1] - k[a]).partial_cmp(&(k[b + 1] - k[b])).unwrap())
        .unwrap();
    let mut times = pwc.switching_times.clone();
    times.insert(i, 0.5 * (k[i] + k[i + 1]));
    let mut values = pwc.values.clone();
    values.insert(i, pwc.values[i].clone());
    Pwc {
        switching_times: times,
        values,
        horizon: pwc.horizon,
    }
}
