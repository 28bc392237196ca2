//! `blocks.json`: the rigid convex blocks that tile each grain, written by `bbm-mesh`
//! and read by `bbm-simulate` (docs/contracts.md, "Blocks file").
//!
//! Lengths are in [`BlocksFile::length_unit`] (bbm-mesh writes "um"); the simulator
//! converts to metres with [`length_unit_to_m`].

use serde::{Deserialize, Serialize};

/// Current value of [`BlocksFile::format_version`].
pub const BLOCKS_FORMAT_VERSION: u32 = 1;

/// The whole blocks file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlocksFile {
    /// Always "bbm-blocks".
    pub format: String,
    pub format_version: u32,
    /// Unit of every length in this file: "m", "mm" or "um".
    pub length_unit: String,
    pub grains: Vec<GrainRecord>,
    pub blocks: Vec<BlockRecord>,
    /// Faces shared by two blocks of the same grain, where bonds are installed.
    /// Blocks of different grains never share a face record.
    pub shared_faces: Vec<SharedFace>,
}

/// One grain: an agglomerate of blocks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrainRecord {
    /// Index into `grains` (0-based), referenced by [`BlockRecord::grain`].
    pub id: u32,
    /// Label value of the grain in labels.tif (or 1-based input surface index).
    pub label: u32,
    /// Volume enclosed by the grain's surface, length_unit³.
    pub volume: f64,
    /// Centroid (x, y, z), length_unit.
    pub centroid: [f64; 3],
    /// Surface the blocks were built from, relative to the blocks file, if any.
    pub surface_file: Option<String>,
}

/// One convex block.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlockRecord {
    /// Index into `blocks` (0-based).
    pub id: u32,
    /// Owning grain id.
    pub grain: u32,
    /// Vertex positions (x, y, z), length_unit.
    pub vertices: Vec<[f64; 3]>,
    /// Faces as vertex-index loops, counter-clockwise seen from outside (outward normal
    /// by the right-hand rule).
    pub faces: Vec<Vec<u32>>,
}

/// A face shared by blocks `a` and `b` of the same grain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SharedFace {
    pub a: u32,
    pub b: u32,
    /// Face area, length_unit².
    pub area: f64,
    /// Face centroid (x, y, z), length_unit.
    pub centroid: [f64; 3],
    /// Unit normal pointing from block `a` into block `b`.
    pub normal: [f64; 3],
}

/// Metres per `length_unit`, or `None` for an unknown unit.
pub fn length_unit_to_m(unit: &str) -> Option<f64> {
    match unit {
        "m" => Some(1.0),
        "mm" => Some(1e-3),
        "um" | "µm" => Some(1e-6),
        _ => None,
    }
}
