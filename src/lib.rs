//! # pwc: the application crate
//!
//! Problem files (TOML), the JSON report, atomic output files, plots, the paper's demos and the
//! embedded data, over the two libraries [`pwc_core`] (the method) and [`pwc_ocean`] (currents,
//! the float, its planner). The `pwc` binary's command line lives in `src/cli/`.
//!
//! The libraries' modules are re-exported here under their old names, so `pwc::optimize`,
//! `pwc::ocean` (= `pwc_ocean::currents`) and `pwc::models::float` keep working.
//!
//! ```
//! // The embedded Arctic-20km currents open without any file.
//! let ocean = pwc::assets::arctic20().unwrap();
//! assert_eq!(ocean.times().len(), 5);
//! ```

pub mod assets;
pub mod batch;
pub mod ensemble;
pub mod experiments;
pub mod kinds;
pub mod models;
pub mod output;
pub mod plot;
pub mod problem;
pub mod report;
pub mod run;

pub use pwc_core::{
    aposteriori, bound, duration, error, guess, integrate, interval, limits, lognorm, lsq,
    optimize, qp, reference, signal, system,
};
pub use pwc_core::{Error, Result};
pub use pwc_ocean::currents as ocean;
pub use pwc_ocean::planner;
