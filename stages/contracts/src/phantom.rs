//! `phantom.json`: the ground truth of a synthetic scan, written by `bbm-phantom` beside
//! `volume.tif` and `truth.tif` (docs/contracts.d/phantom.md).
//!
//! Lengths are µm, areas µm², volumes µm³; points are (x, y, z). Labels are the values of
//! `truth.tif` (0 = air and acrylic; grain `i` of `grains` has label `i + 1`).

use crate::ToolHeader;
use serde::{Deserialize, Serialize};

/// Current value of [`PhantomReport::format_version`].
pub const PHANTOM_FORMAT_VERSION: u32 = 1;

/// The whole phantom.json file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhantomReport {
    /// `{"tool": "bbm-phantom", "version": ...}` at the top level.
    #[serde(flatten)]
    pub header: ToolHeader,
    pub format_version: u32,
    /// "cube", "grain", "column3", "pack" or "two-grains".
    pub scene: String,
    pub seed: u64,
    /// Every parameter used (defaults filled in), so the run can be repeated.
    pub parameters: PhantomParameters,
    pub volume: VolumeInfo,
    pub grey_levels: GreyLevelsInfo,
    pub files: PhantomFiles,
    pub grains: Vec<GrainTruth>,
    /// Pairs of grains whose shapes overlap (touch), with label `a < b`.
    pub contacts: Vec<ContactTruth>,
    /// Grains touching a plate, the mold wall or the container floor.
    pub wall_contacts: Vec<WallContactTruth>,
    /// Acrylic mold (column scenes and cylindrical packs); not a grain in truth.
    pub mold: Option<MoldGeometry>,
    /// Region grains were placed in (pack and column scenes).
    pub container: Option<ContainerGeometry>,
    pub timings_s: PhantomTimings,
}

/// Parameters of the run; `None` where the scene does not use the parameter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhantomParameters {
    pub voxel_um: f64,
    /// (quartz − air) / noise σ; `None` means no noise.
    pub snr: Option<f64>,
    /// Gaussian point-spread σ, voxels.
    pub blur_sigma_vox: f64,
    pub poisson: bool,
    /// Sub-samples per axis in boundary voxels.
    pub supersample: usize,
    /// Grid edge in voxels (pack).
    pub size: Option<usize>,
    /// Number of grains asked for (pack).
    pub grains: Option<usize>,
    /// Neck radius / smaller grain radius (two-grains).
    pub neck_ratio: Option<f64>,
    /// Second radius / first radius (two-grains).
    pub radius_ratio: Option<f64>,
    /// First sphere radius (two-grains).
    pub grain_radius_um: Option<f64>,
    /// "box" or "cylinder" (pack).
    pub container: Option<String>,
    /// Vertical overlap given to each new contact when stacking, µm.
    pub contact_overlap_um: Option<f64>,
    /// Relative amplitude of the lowest roughness mode (rough grains).
    pub roughness: Option<f64>,
}

/// Geometry of volume.tif and truth.tif (identical grids).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VolumeInfo {
    /// (nz, ny, nx)
    pub shape_zyx: [usize; 3],
    /// Isotropic voxel edge, µm.
    pub voxel_um: f64,
    /// Centre of voxel (z=0, y=0, x=0) as (x, y, z), µm.
    pub origin_um: [f64; 3],
    /// "u16".
    pub dtype: String,
    /// "u16" (up to 65535 grains) or "u32".
    pub truth_dtype: String,
}

/// Grey values (16-bit) of the materials before blur and noise, and the noise σ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GreyLevelsInfo {
    pub air: f64,
    pub acrylic: f64,
    pub quartz: f64,
    /// Noise σ at the quartz level (0 without noise).
    pub noise_sigma: f64,
}

/// File names written, relative to phantom.json.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhantomFiles {
    pub volume: String,
    pub truth: String,
    /// Exact specimen surface (binary STL, µm, outward), for the cube scene.
    pub surface: Option<String>,
}

/// Exact properties of one grain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrainTruth {
    /// Value in truth.tif.
    pub label: u32,
    /// Analytic volume of the shape (contact lenses counted in both grains), µm³.
    pub volume_um3: f64,
    pub surface_area_um2: f64,
    /// Diameter of the sphere of equal volume, µm.
    pub equivalent_diameter_um: f64,
    pub centroid_um: [f64; 3],
    /// Axis-aligned box enclosing the shape, µm (tight except for rough grains).
    pub bbox_min_um: [f64; 3],
    pub bbox_max_um: [f64; 3],
    /// Voxels carrying this label in truth.tif.
    pub truth_voxels: u64,
    pub shape: ShapeParams,
}

/// Shape parameters. `rotation_rows[i]` is local axis i in world coordinates
/// (local = R (p − centre)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ShapeParams {
    Sphere {
        center_um: [f64; 3],
        radius_um: f64,
    },
    Ellipsoid {
        center_um: [f64; 3],
        semi_axes_um: [f64; 3],
        rotation_rows: [[f64; 3]; 3],
    },
    Cube {
        center_um: [f64; 3],
        edge_um: f64,
        rotation_rows: [[f64; 3]; 3],
    },
    /// r(ω) = r_ellipsoid(ω) · (1 + Σ amplitude · T_degree(ω · axis)), ω local.
    Rough {
        center_um: [f64; 3],
        semi_axes_um: [f64; 3],
        rotation_rows: [[f64; 3]; 3],
        modes: Vec<RoughModeParams>,
    },
}

/// One roughness mode of a rough grain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoughModeParams {
    pub degree: u32,
    /// Unit axis in the grain's local frame.
    pub axis: [f64; 3],
    pub amplitude: f64,
}

/// Two grains whose shapes overlap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactTruth {
    pub a: u32,
    pub b: u32,
    /// Largest penetration depth, µm.
    pub overlap_um: f64,
    /// Area of the overlap patch projected on the contact normal, µm².
    pub area_um2: f64,
    /// Deepest point, µm.
    pub point_um: [f64; 3],
    /// Unit normal from a towards b.
    pub normal: [f64; 3],
}

/// A grain touching a wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WallContactTruth {
    pub grain: u32,
    /// "bottom_plate", "top_plate", "mold_wall" or "floor".
    pub wall: String,
    pub overlap_um: f64,
    pub area_um2: f64,
    pub point_um: [f64; 3],
}

/// The acrylic mold: a tube along z closed by pistons.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MoldGeometry {
    /// "acrylic".
    pub material: String,
    pub axis_xy_um: [f64; 2],
    pub inner_radius_um: f64,
    pub outer_radius_um: f64,
    /// Top face of the bottom plate (piston), z µm.
    pub bottom_plate_z_um: f64,
    /// Bottom face of the top plate, z µm; `None` when open above.
    pub top_plate_z_um: Option<f64>,
}

/// Placement region of the grains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContainerGeometry {
    /// "box" or "cylinder".
    pub kind: String,
    pub min_um: [f64; 3],
    pub max_um: [f64; 3],
    /// Inner radius about the box's vertical centre line (cylinder only).
    pub radius_um: Option<f64>,
}

/// Wall-clock seconds of each phase.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PhantomTimings {
    pub build: f64,
    pub render: f64,
    pub write: f64,
}
