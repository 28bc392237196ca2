//! `bbm-blocks`: fill closed grain surfaces with bonded convex blocks that tile them exactly
//! (our own 3D Delaunay, boundary recovery, sliver removal), and write blocks.json/blocks.vtu.

pub mod delaunay;
pub mod error;
pub mod fill;
pub mod geom;
pub mod quality;

pub use error::BlocksError;
pub use fill::{fill, FillOptions, TetMesh};
