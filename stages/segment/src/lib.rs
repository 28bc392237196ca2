//! `bbm-segment`: from a raw micro-CT volume of sand to one label per grain, the way the
//! reference paper did it in Avizo ("Image Analysis"): edge-preserving diffusion, an edge
//! check, thresholding, clean-up, an exact distance transform, h-maxima markers and a
//! marker-controlled watershed, then per-grain measurements (docs/segment.md).
//!
//! Every step is one function on flat z-y-x buffers (x fastest), parallel with rayon where
//! the algorithm allows, deterministic for a given thread count (and in fact for any).

// Voxel loops index several buffers with the same index: ranges read better than zips.
#![allow(clippy::needless_range_loop)]

pub mod accuracy;
pub mod diffusion;
pub mod distance;
pub mod edge_check;
pub mod error;
pub mod failure;
pub mod grid;
pub mod measure;
pub mod morphology;
pub mod pipeline;
pub mod synth;
pub mod threshold;
pub mod watershed;

pub use error::{Result, SegmentError};
pub use grid::{Connectivity, Dims, Grey};
pub use pipeline::{segment, Observer, SegmentOutput, SegmentParams, Silent};
