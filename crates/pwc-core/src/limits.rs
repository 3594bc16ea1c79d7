//! Limits on what pwc reads and on the work a problem asks for, checked before the work starts.
//!
//! - Files are read through [`read_text_capped`]: a problem file of more than
//!   [`MAX_PROBLEM_FILE_BYTES`] or a CSV of more than [`MAX_CSV_FILE_BYTES`] (or `/dev/zero`,
//!   which never ends) is refused after reading one byte past the cap, never read to the end.
//! - [`Work::estimate`] counts the integration steps of one simulation (the RK4 grid of
//!   `solver.step_s` plus one step per control knot, Section III.B integrates piece by piece),
//!   the memory of the trajectories and of the Theorem-1 samples (eq. 3) kept for the report, and
//!   the time of a solve: the NLP's linear algebra, which grows with the square of its unknowns
//!   (sigma switching times and (sigma + 1) m values) per integration step, and its simulations
//!   and sensitivities, which grow with the steps alone. [`Work::check`] refuses what cannot fit
//!   in memory and returns a warning with the figures for what will take long.

use crate::error::{Error, Result};
use crate::integrate::Method;
use std::io::Read;
use std::path::Path;

/// The largest problem file read (bytes): 64 MiB (a 200 000-term expression is 2 MB).
pub const MAX_PROBLEM_FILE_BYTES: u64 = 64 << 20;
/// The largest CSV signal read (bytes): 512 MiB (about 40 million rows of one control).
pub const MAX_CSV_FILE_BYTES: u64 = 512 << 20;
/// The estimated peak memory above which a problem is refused (bytes): 4 GiB.
pub const MAX_MEMORY_BYTES: f64 = 4.0 * (1u64 << 30) as f64;
/// The estimated peak memory above which a warning is given (bytes): 1 GiB.
pub const WARN_MEMORY_BYTES: f64 = (1u64 << 30) as f64;
/// The estimated solve time above which a warning is given (s).
pub const WARN_SECONDS: f64 = 60.0;
/// The most members an ensemble may have: every NLP iteration simulates each of them with its
/// sensitivities, and the report keeps each one's trajectory (10 000 members of the double
/// integrator at its default step already take ~1 GB and minutes per iteration).
pub const MAX_ENSEMBLE_MEMBERS: usize = 10_000;

/// Refuses (as bad input naming `field`) an ensemble of `members` members, more than
/// [`MAX_ENSEMBLE_MEMBERS`], or whose trajectories (`work_one`: the work of simulating one)
/// would take more than [`MAX_MEMORY_BYTES`] together.
pub fn check_members(members: usize, work_one: Option<&Work>, field: &str) -> Result<()> {
    if members > MAX_ENSEMBLE_MEMBERS {
        return Err(Error::input(
            field,
            format!(
                "asks for {members} members, more than the {MAX_ENSEMBLE_MEMBERS} pwc allows in one ensemble: use fewer (a few hundred already resolve the spread of the errors), or split the study into batch runs"
            ),
        ));
    }
    if let Some(w) = work_one {
        let bytes = w.bytes * members as f64;
        if bytes.is_nan() || bytes > MAX_MEMORY_BYTES {
            return Err(Error::input(
                field,
                format!(
                    "{members} members need about {} of memory for their trajectories ({} each), more than the {} pwc allows: use fewer members, a larger solver.step_s or a shorter horizon",
                    fmt_bytes(bytes),
                    fmt_bytes(w.bytes),
                    fmt_bytes(MAX_MEMORY_BYTES)
                ),
            ));
        }
    }
    Ok(())
}

/// Reads the text of `path`, refusing (as bad input naming `field`) a file larger than
/// `max_bytes` without reading past the cap.
pub fn read_text_capped(path: &Path, max_bytes: u64, field: &str) -> Result<String> {
    let io = |message: String| Error::Io {
        path: path.display().to_string(),
        message,
    };
    let f = std::fs::File::open(path).map_err(|e| {
        io(if e.kind() == std::io::ErrorKind::NotFound {
            format!("no such {field}")
        } else {
            e.to_string()
        })
    })?;
    let mut bytes = vec![];
    f.take(max_bytes + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| io(e.to_string()))?;
    if bytes.len() as u64 > max_bytes {
        return Err(Error::input(
            field,
            format!(
                "{}: larger than {} MiB, the most pwc reads for it (is it the right file?)",
                path.display(),
                max_bytes >> 20
            ),
        ));
    }
    String::from_utf8(bytes).map_err(|e| {
        Error::input(
            field,
            format!(
                "{}: not UTF-8 text (byte {} is invalid)",
                path.display(),
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// Stored bytes per integration step of a trajectory of `n` states (time, state and F twice,
/// each a vector with its header and allocation).
fn bytes_per_step(n: usize) -> f64 {
    8.0 + 3.0 * (24.0 + 16.0 + 8.0 * n as f64)
}

/// Microseconds per unit of NLP work: one iteration's dense linear algebra over the unknowns
/// (squared) times the integration steps of the augmented state (per component), summed over
/// the starts and iterations of a typical solve. Fitted on the double integrator with
/// step_s = 1e-3 s: sigma = 50 in 1.7 s, sigma = 100 in 5.2 s (1000 in about 10 min).
const US_PER_NLP_UNIT: f64 = 0.031 / 8.0;
/// Microseconds per unit of the rest of a solve's work, which does not grow with the unknowns:
/// its simulations and sensitivity runs, per integration step and per component of the
/// augmented state, summed over the starts and iterations of a typical solve. Fitted on the
/// double integrator with sigma = 2 at step_s = 1e-5 s (4e5 steps: 11.2 s, which the first term
/// alone put at 0.3 s); with both terms ODIN's 2 and 10 switchings (86 steps of 252
/// components) come out at 0.13 and 1.0 s against 0.11-0.2 and 1.15 s on one thread, the
/// double integrator at step_s = 1e-4 s at 1.3 and 1.7 s against 1.1 and 1.1 s.
const US_PER_STEP_UNIT: f64 = 3.5;
/// Microseconds per reference piece of a solve (the reference trajectory, the Theorem-1 samples
/// of eq. (3) on every piece, the report): a 2-million-piece reference takes about 30 s.
const US_PER_PIECE_SOLVED: f64 = 15.0;
/// Microseconds per piece and per state of a simulation only.
const US_PER_PIECE_SIMULATED: f64 = 1.0;

/// The work of a problem (see the module doc).
#[derive(Debug, Clone, PartialEq)]
pub struct Work {
    /// Integration steps of one simulation over the horizon.
    pub steps: f64,
    /// Estimated peak memory (bytes).
    pub bytes: f64,
    /// NLP unknowns (0 without a solve).
    pub unknowns: usize,
    /// Estimated solve time (s; 0 without a solve).
    pub seconds: f64,
}

impl Work {
    /// The work of simulating `n` states and `m` controls over `horizon_s` with `method`, under a
    /// reference of `pieces` pieces, and (with `solve = Some((sigma, starts, max_iter))`) of a
    /// solve with sigma switchings from `starts` starts of at most `max_iter` iterations.
    pub fn estimate(
        horizon_s: f64,
        method: Method,
        n: usize,
        m: usize,
        pieces: usize,
        solve: Option<(usize, usize, usize)>,
    ) -> Work {
        let grid = match method {
            Method::Rk4 { step_s } if step_s > 0.0 => (horizon_s / step_s).ceil(),
            Method::Rk4 { .. } => 200.0,
            // The adaptive method takes at least ~100 steps per segment it is asked for.
            Method::Dopri { max_step_s, .. } => (horizon_s / max_step_s).ceil().max(100.0),
        };
        let steps = grid + pieces as f64;
        // The reference trajectory and, with a solve, the PWC one and the Theorem-1 samples
        // (15 Jacobians of n x n and 4 vectors per interval of its grid: BOUND_GRID steps and
        // every knot; 300 states took 5 GB where this counted the knots alone, 95 MB).
        let sample = 8.0 * (15.0 * (n * n) as f64 + 4.0 * n as f64) + 3.0 * 40.0;
        let signal = pieces as f64 * (8.0 + 40.0 + 8.0 * m as f64);
        let mut bytes = steps * bytes_per_step(n) + signal;
        let mut unknowns = 0;
        let mut seconds = 1e-6 * US_PER_PIECE_SIMULATED * (steps * n as f64);
        if let Some((sigma, starts, max_iter)) = solve {
            let intervals = (crate::optimize::BOUND_GRID + pieces + sigma) as f64;
            bytes += 2.0 * steps * bytes_per_step(n) + intervals * sample;
            unknowns = sigma + (sigma + 1) * m;
            let components = (n + n * n + n * m) as f64;
            // The fit is for the default starts and iterations; scaled by the settings given.
            let effort = (starts.max(1) * max_iter.max(1)) as f64 / (5.0 * 300.0);
            seconds += 1e-6
                * ((US_PER_NLP_UNIT * (unknowns as f64).powi(2) + US_PER_STEP_UNIT)
                    * (grid + sigma as f64)
                    * components
                    * effort
                    + US_PER_PIECE_SOLVED * pieces as f64);
        }
        Work {
            steps,
            bytes,
            unknowns,
            seconds,
        }
    }

    /// Refuses (as bad input naming `step_field`, the setting that decides the step count) work
    /// whose memory is above [`MAX_MEMORY_BYTES`]; returns a warning with the figures when the
    /// memory is above [`WARN_MEMORY_BYTES`] or the solve time above [`WARN_SECONDS`].
    pub fn check(&self, step_field: &str) -> Result<Option<String>> {
        let figures = format!(
            "about {:.1e} integration steps per simulation and {} of memory{}",
            self.steps,
            fmt_bytes(self.bytes),
            if self.unknowns > 0 {
                format!(
                    ", an NLP of {} unknowns, roughly {} to solve",
                    self.unknowns,
                    fmt_seconds(self.seconds)
                )
            } else {
                String::new()
            }
        );
        if self.bytes.is_nan() || self.bytes > MAX_MEMORY_BYTES {
            return Err(Error::input(
                step_field,
                format!(
                    "this problem needs {figures}, more than the {} pwc allows: use a larger {step_field}, a shorter horizon or a reference with fewer pieces",
                    fmt_bytes(MAX_MEMORY_BYTES)
                ),
            ));
        }
        if self.bytes > WARN_MEMORY_BYTES || self.seconds > WARN_SECONDS {
            return Ok(Some(format!(
                "this problem needs {figures}; fewer switchings, a larger {step_field} or a coarser reference would be faster"
            )));
        }
        Ok(None)
    }
}

fn fmt_bytes(b: f64) -> String {
    if b >= 1e12 {
        format!("{:.1} TB", b / 1e12)
    } else if b >= 1e9 {
        format!("{:.1} GB", b / 1e9)
    } else if b >= 1e6 {
        format!("{:.0} MB", b / 1e6)
    } else {
        format!("{:.0} kB", b / 1e3)
    }
}

fn fmt_seconds(s: f64) -> String {
    if s >= 3600.0 {
        format!("{:.1} h", s / 3600.0)
    } else if s >= 60.0 {
        format!("{:.0} min", s / 60.0)
    } else {
        format!("{s:.0} s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiny_steps_are_refused_with_the_figures() {
        let w = Work::estimate(
            4.0,
            Method::Rk4 { step_s: 1e-9 },
            2,
            1,
            5,
            Some((2, 5, 300)),
        );
        assert!(w.steps >= 4e9);
        let e = w.check("solver.step_s").unwrap_err().to_string();
        assert!(
            e.contains("solver.step_s") && e.contains("4.0e9") && e.contains("TB"),
            "{e}"
        );
        let ok = Work::estimate(
            4.0,
            Method::Rk4 { step_s: 0.01 },
            2,
            1,
            5,
            Some((2, 5, 300)),
        );
        assert_eq!(ok.check("solver.step_s").unwrap(), None);
    }

    /// The Theorem-1 samples (15 n x n Jacobians per interval of the bound's grid) decide the
    /// memory of a large state: a linear model of 150 states, 4 s at step_s = 0.01 s, 2
    /// switchings, peaked at 1.26 GB (RSS); 300 states at 5.0 GB, which the estimate (counting
    /// the knots' intervals only) put at 95 MB.
    #[test]
    fn the_memory_follows_the_bounds_samples_of_a_large_state() {
        let at = |n: usize| {
            Work::estimate(
                4.0,
                Method::Rk4 { step_s: 0.01 },
                n,
                1,
                7,
                Some((2, 5, 300)),
            )
        };
        let gb = |n: usize| at(n).bytes / 1e9;
        assert!((0.9..1.6).contains(&gb(150)), "{}", gb(150));
        assert!(at(300).check("solver.step_s").is_err(), "{}", gb(300));
    }

    /// The solve time of the double integrator (2 states, 1 control, 5 starts of 300
    /// iterations) at small steps, where the steps and not the unknowns decide it: measured
    /// 11.2 s for sigma = 2 at step_s = 1e-5 s (4e5 steps), ten times that at 1e-6 s; the
    /// estimate must not put them at a tenth, as it did without `US_PER_STEP_UNIT`.
    #[test]
    fn the_solve_time_follows_the_steps_at_few_switchings() {
        let at = |step_s: f64| {
            Work::estimate(4.0, Method::Rk4 { step_s }, 2, 1, 5, Some((2, 5, 300))).seconds
        };
        assert!((5.0..25.0).contains(&at(1e-5)), "{}", at(1e-5));
        assert!((50.0..250.0).contains(&at(1e-6)), "{}", at(1e-6));
        let w = Work::estimate(
            4.0,
            Method::Rk4 { step_s: 1e-6 },
            2,
            1,
            5,
            Some((2, 5, 300)),
        );
        let warning = w.check("solver.step_s").unwrap().expect("a warning");
        assert!(warning.contains("min to solve"), "{warning}");
    }

    #[test]
    fn capped_reads_stop_at_the_cap() {
        #[cfg(unix)]
        {
            let e = read_text_capped(Path::new("/dev/zero"), 1 << 20, "problem file")
                .unwrap_err()
                .to_string();
            assert!(e.contains("larger than 1 MiB"), "{e}");
        }
        let e = read_text_capped(Path::new("/no/such/file.toml"), 10, "problem file").unwrap_err();
        assert!(e.to_string().contains("no such problem file"), "{e}");
    }
}
