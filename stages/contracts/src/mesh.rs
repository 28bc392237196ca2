//! `mesh.json`: the report `bbm-mesh` writes beside blocks.json (docs/contracts.d/mesh.md).
//! Lengths in µm, volumes in µm³, angles in degrees, times in seconds.

use crate::ToolHeader;
use serde::{Deserialize, Serialize};

/// The whole report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshReport {
    #[serde(flatten)]
    pub header: ToolHeader,
    /// Unit of every length in blocks.json and the surface files: "um".
    pub length_unit: String,
    /// Every parameter used, by its command-line name.
    pub parameters: serde_json::Value,
    pub grains: Vec<GrainMeshReport>,
    pub totals: MeshTotals,
    /// Wall time of the whole run, s.
    pub time_s: f64,
}

/// Surface figures of one grain (from bbm-surface, or measured on the input surface).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceStats {
    pub triangles: usize,
    pub vertices: usize,
    pub area_um2: f64,
    pub enclosed_volume_um3: f64,
    /// Voxel count × voxel volume (labels input only).
    #[serde(default)]
    pub voxel_volume_um3: Option<f64>,
    pub watertight: bool,
    pub manifold: bool,
    pub euler_characteristic: i64,
    pub sphericity: f64,
    #[serde(default)]
    pub warnings: Vec<String>,
}

/// Block figures of one grain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrainMeshReport {
    pub label: u32,
    /// Surface file written, relative to the output folder.
    pub surface_file: String,
    pub surface: SurfaceStats,
    pub blocks: usize,
    /// Interior lattice spacing used, µm.
    pub spacing_um: f64,
    pub edge_min_um: f64,
    pub edge_mean_um: f64,
    pub edge_max_um: f64,
    /// Fraction of block edges within [min_edge_um, edge_um].
    pub edges_in_bounds_fraction: f64,
    /// Volume of the union of the blocks, µm³.
    pub union_volume_um3: f64,
    /// Volume enclosed by the (refined) surface the blocks fill, µm³.
    pub surface_volume_um3: f64,
    pub min_dihedral_deg: f64,
    pub max_dihedral_deg: f64,
    pub blocks_below_10deg: usize,
    /// Worst 6√2·V/l_max³ (1 = regular tetrahedron).
    pub min_volume_edge_ratio: f64,
    /// Smallest and mean tetrahedron volume, µm³ (the smallest block sets the DEM time step).
    #[serde(default)]
    pub block_volume_min_um3: f64,
    #[serde(default)]
    pub block_volume_mean_um3: f64,
    /// Messages about the blocks (e.g. a block far smaller than the rest, which sets dt).
    #[serde(default)]
    pub block_warnings: Vec<String>,
    /// What the mesher did: recovery rounds, Steiner points, perturbed vertices, ...
    pub mesher: serde_json::Value,
    /// Distributions: per-block minimum dihedral angle, volume/edge³, edge length / edge_um.
    pub histograms: serde_json::Value,
    pub time_s: f64,
}

/// Sums over grains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MeshTotals {
    pub grains: usize,
    pub blocks: usize,
    pub shared_faces: usize,
    pub union_volume_um3: f64,
    pub surface_volume_um3: f64,
    pub min_dihedral_deg: f64,
    pub blocks_below_10deg: usize,
}
