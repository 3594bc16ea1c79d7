//! # pwc: piecewise-constant controls with few switchings
//!
//! Given a control system x' = F(x, u, t), a reference control u* that no actuator can follow and
//! a number of switchings sigma, pwc computes a piecewise-constant control with sigma switchings
//! whose final state is as close as possible to the reference's, with the error bounds of
//! Theorem 1 (eq. 3) and eq. (16) of "Reducing Actuator Switchings for Motion Control of
//! Autonomous Underwater Vehicles".
//!
//! Modules follow the paper:
//! - [`system`]: control systems x' = F(x, u, t), eq. (1), with exact dual-number Jacobians;
//! - [`signal`]: the reference u* and the PWC control u~ (zero-order-hold signals, CSV/JSON);
//! - [`integrate`]: trajectories and exact final-state sensitivities;
//! - [`lognorm`]: logarithmic norms, eq. (2);
//! - [`bound`]: Theorem 1 (eq. 3) and the a-priori bound (16);
//! - [`guess`]: the initial guess, eq. (19), and switching-time placements;
//! - [`optimize`]: the NLP over switching times and values (multi-start), sweeps over sigma;
//!   [`lsq`] and [`qp`] are its solvers;
//! - [`report`]: the JSON report of `specs/interface.md`;
//! - [`models`]: the built-in systems, ODIN (Section IV.A) and the float (Section IV.B);
//! - [`ocean`]: ocean-model currents from CF NetCDF (eqs. 21-22), [`planner`]: the float's
//!   reference planner (the paper's ref. [22]).

pub mod bound;
pub mod error;
pub mod experiments;
pub mod guess;
pub mod integrate;
pub mod lognorm;
pub mod lsq;
pub mod models;
pub mod ocean;
pub mod optimize;
pub mod output;
pub mod planner;
pub mod plot;
pub mod problem;
pub mod qp;
pub mod reference;
pub mod report;
pub mod signal;
pub mod system;

pub use error::{Error, Result};
