//! `bbm-sim`: explicit DEM of rigid convex blocks with linear contacts and
//! linear-parallel bonds (PFC-style), walls and loading plates.

pub mod bond;
