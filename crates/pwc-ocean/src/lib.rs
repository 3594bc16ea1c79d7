//! # pwc-ocean: currents, the profiling float and its planner
//!
//! The paper's second application (Section IV.B): a float that can only choose its depth and
//! drifts with the currents of that depth (eqs. 21-22).
//! - [`currents`]: ocean-model currents from CF NetCDF (z-levels) and ROMS/CROCO native output
//!   (C-grid, s-levels), one file or a time series of many, interpolated in time, depth and the
//!   horizontal, and analytic fields for tests;
//! - [`float`]: the float model x' = c(x, y, d, t) as a [`pwc_core::system::System`];
//! - [`perturb`]: generated forecast errors (correlated random velocity perturbations) for
//!   ensembles;
//! - [`planner`]: the float's reference planner (the paper's ref. \[22\]): A* over cells and
//!   depth choices;
//! - [`trajectory_nc`]: trajectories as a CF discrete-sampling-geometry NetCDF-3 file.
//!
//! It embeds no data: `pwc` ships the Arctic-20km file and opens it with
//! [`currents::OceanModel::from_bytes`].
//!
//! ```
//! use pwc_ocean::currents::{CurrentField, ShearedCurrent};
//! // An analytic field: its velocity at the surface, the origin, at the field's first time.
//! let field = ShearedCurrent::default();
//! let (t0, _) = field.time_span();
//! let w = field.velocity([0.0_f64, 0.0], 0.0, t0).unwrap();
//! assert!(w.iter().all(|c| c.is_finite()));
//! ```

pub mod currents;
pub mod float;
pub mod perturb;
pub mod planner;
pub mod trajectory_nc;
