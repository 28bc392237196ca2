//! `bbm-sim`: explicit DEM of rigid convex blocks with linear contacts and
//! linear-parallel bonds (PFC-style), walls and loading plates.
//!
//! Equations, units and choices: docs/sim.md. Contracts (scene.json, summary.json and the
//! output files): docs/contracts.d/sim.md.

pub mod body;
pub mod bond;
pub mod error;
pub mod fracture;
pub mod geom;
pub mod integrate;

pub use error::SimError;
