//! Reference controls u* (the paper's Section IV): controls that steer a system well but that no
//! actuator can follow, which pwc then approximates with a few switchings.
//!
//! - [`time_optimal()`]: the minimum-time control between two states under the model's control box,
//!   computed by a direct method (the ODIN reference of Section IV.A, eq. (20) and `docs/models.md`:
//!   bang arcs, singular arcs, many switchings, as in the paper's Fig. 1).

pub mod time_optimal;

pub use time_optimal::{
    odin_paper_reference, odin_paper_settings, time_optimal, TimeOptimal, TimeOptimalSettings,
    ODIN_PAPER_TARGET, ODIN_PAPER_TIME_S,
};
