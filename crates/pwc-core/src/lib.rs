//! # pwc-core: piecewise-constant controls with few switchings
//!
//! Given a control system x' = F(x, u, t), a reference control u* that no actuator can follow and
//! a number of switchings sigma, this crate computes a piecewise-constant control with sigma
//! switchings whose final state is as close as possible to the reference's, with the error bounds
//! of Theorem 1 (eq. 3) and eq. (16) of "Reducing Actuator Switchings for Motion Control of
//! Autonomous Underwater Vehicles". It reads no files of its own and has no command line: the
//! `pwc` crate builds problems from TOML, writes reports and plots; `pwc-ocean` adds currents,
//! the profiling float and its planner.
//!
//! Modules follow the paper:
//! - [`system`]: control systems x' = F(x, u, t), eq. (1), with exact dual-number Jacobians;
//! - [`signal`]: the reference u* and the PWC control u~ (zero-order-hold signals, CSV/JSON);
//! - [`integrate`]: trajectories and exact final-state sensitivities;
//! - [`limits`]: caps on the files read and estimates of the work a problem asks for;
//! - [`lognorm`]: logarithmic norms, eq. (2);
//! - [`bound`]: Theorem 1 (eq. 3) and the a-priori bound (16), and the validated enclosure of
//!   the final error against the trajectories' rounding ([`bound::validated`]); [`aposteriori`]:
//!   the a-posteriori (tube) bound (first order through the transition matrix, enclosed
//!   remainder) with the interval scalar of [`interval`];
//! - [`guess`]: the initial guess, eq. (19), and switching-time placements;
//! - [`optimize`]: the NLP over switching times and values (multi-start), sweeps over sigma;
//!   [`lsq`] and [`qp`] are its solvers;
//! - [`ensemble`]: one PWC control for many members (models, currents, initial states): the mean,
//!   worst-member (minimax) and CVaR objectives;
//! - [`reference`](mod@reference): time-optimal references (a direct method, bracketing on the horizon);
//! - [`models`]: the built-in systems that need no data: linear, pendulum, ODIN (Section IV.A),
//!   user expressions.
//!
//! ```
//! use pwc_core::models::Linear;
//! use pwc_core::optimize::{solve, PwcProblem, SolveSettings};
//! use pwc_core::signal::Signal;
//!
//! // The double integrator driven by a bang-bang reference that switches at t = 1 s:
//! // a PWC control with one switching recovers it (final error ~ 0).
//! let model = Linear::double_integrator();
//! let reference = Signal::new(vec!["u1".into()], vec![0.0, 1.0, 2.0], vec![vec![1.0], vec![-1.0]]).unwrap();
//! let problem = PwcProblem::new(&model, vec![0.0, 0.0], 2.0, reference, 1);
//! let sol = solve(&model, &problem, &SolveSettings::default(), &|_| {}).unwrap();
//! assert!((sol.pwc.switching_times[0] - 1.0).abs() < 1e-6);
//! assert!(sol.final_error_norm < 1e-8);
//! ```

pub mod aposteriori;
pub mod bound;
pub mod ceiling;
pub mod duration;
pub mod ensemble;
pub mod error;
pub mod guess;
pub mod integrate;
pub mod interval;
pub mod limits;
pub mod lognorm;
pub mod lsq;
pub mod models;
pub mod optimize;
pub mod qp;
pub mod reference;
pub mod signal;
pub mod system;

pub use error::{Error, Result};
