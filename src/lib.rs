//! # pwc: piecewise-constant controls with few switchings
//!
//! Given a control system x' = F(x, u, t), a reference control u* that no actuator can follow and
//! a number of switchings sigma, pwc computes a piecewise-constant control with sigma switchings
//! whose final state is as close as possible to the reference's, with the error bounds of
//! Theorem 1 (eq. 3) and eq. (16) of "Reducing Actuator Switchings for Motion Control of
//! Autonomous Underwater Vehicles".
//!
//! Modules follow the paper: [`system`] (eq. 1), [`signal`] (u*, u~), [`integrate`]
//! (trajectories and exact sensitivities).

pub mod cli;
pub mod error;
pub mod integrate;
pub mod models;
pub mod output;
pub mod plot;
pub mod problem;
pub mod signal;
pub mod system;

pub use error::{Error, Result};
