//! `segment.json`: the report `bbm-segment` writes beside `labels.tif`
//! (docs/contracts.d/segment.md). Read by bbm-mesh for the grain table and contacts.
//!
//! Conventions: triples named `*_xyz` or `*_um` are (x, y, z) by physical axis; lengths
//! ending `_um` are micrometres, `_vox` are voxels (of the smallest voxel edge).

use crate::ToolHeader;
use serde::{Deserialize, Serialize};

/// Current value of [`SegmentReport::format_version`].
pub const SEGMENT_FORMAT_VERSION: u32 = 1;

/// The whole segment.json file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentReport {
    /// Tool name ("bbm-segment") and version.
    #[serde(flatten)]
    pub header: ToolHeader,
    pub format_version: u32,
    pub input: InputRecord,
    /// Every parameter actually used (defaults resolved), enough to repeat the run.
    pub parameters: SegmentParameters,
    /// Robust noise σ of the input, grey values.
    pub noise_sigma: f32,
    pub threshold: ThresholdRecord,
    pub edge_check: EdgeCheckRecord,
    pub cleanup: CleanupRecord,
    /// Number of h-maxima markers (= grains found).
    pub markers: u32,
    pub grains_found: u32,
    /// "u16" or "u32": sample type of labels.tif.
    pub label_dtype: String,
    /// Order of the labels: "marker first voxel, z-y-x raster order".
    pub label_order: String,
    pub grains: Vec<GrainRecord>,
    pub steps: Vec<StepRecord>,
    pub total_wall_s: f64,
    /// Peak resident memory of the process (VmHWM), MiB.
    pub peak_rss_mib: f64,
    /// Present when a truth label volume was given.
    pub accuracy: Option<AccuracyRecord>,
    pub warnings: Vec<WarningRecord>,
}

/// What was read.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputRecord {
    pub path: String,
    /// "u8", "u16", "u32" or "f32".
    pub dtype: String,
    /// (nz, ny, nx).
    pub shape_zyx: [usize; 3],
    /// Voxel edge (x, y, z), µm.
    pub spacing_um: [f64; 3],
    /// Centre of voxel (0, 0, 0), (x, y, z), µm.
    pub origin_um: [f64; 3],
}

/// Parameters used, defaults resolved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentParameters {
    pub iterations: u32,
    /// Conductance K, grey values.
    pub conductance: f32,
    /// Whether K was derived from the noise estimate (true) or given.
    pub conductance_auto: bool,
    pub dt: f32,
    /// "auto", "2" or "3".
    pub phases: String,
    /// User sand range [lo, hi] in grey values, if given.
    pub threshold_range: Option<[f32; 2]>,
    pub fill_cavities: bool,
    pub min_voxels: u64,
    /// h of the h-maxima markers, voxels.
    pub marker_h_vox: f32,
    /// 6 or 26: watershed flooding connectivity.
    pub connectivity: u32,
    /// Worker threads used.
    pub threads: usize,
}

/// The binarisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ThresholdRecord {
    /// "otsu", "otsu3" or "range".
    pub method: String,
    /// Phases assumed (2 or 3).
    pub phases: u8,
    /// Automatic threshold(s), grey values of the filtered image, ascending.
    pub thresholds: Vec<f32>,
    /// Sand is sand_lo <= value (<= sand_hi when present).
    pub sand_lo: f32,
    pub sand_hi: Option<f32>,
    /// Three phases: the lower sand bound used inside the mold zone (sand/mold midpoint).
    pub mold_sand_lo: Option<f32>,
    /// Sand fraction of the volume after binarisation.
    pub sand_fraction: f64,
}

/// How far filtering moved the material boundary (the paper's filtered − unfiltered check).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EdgeCheckRecord {
    /// Grey level of the boundary iso-surface.
    pub mid_level: f32,
    /// Boundary voxels sampled.
    pub samples: u64,
    /// Mean |shift| of the iso-level, voxels.
    pub mean_shift_vox: f32,
    /// 95th percentile of |shift|, voxels.
    pub p95_shift_vox: f32,
}

/// Clean-up of the binary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CleanupRecord {
    pub cavity_voxels_filled: u64,
    /// Sand components before speck removal.
    pub components: u64,
    pub specks_removed: u64,
    pub speck_voxels_removed: u64,
}

/// One grain (one label of labels.tif).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GrainRecord {
    pub label: u32,
    pub voxels: u64,
    pub volume_um3: f64,
    /// (x, y, z), µm, including the origin.
    pub centroid_um: [f64; 3],
    /// Inclusive voxel-index bounds (x, y, z).
    pub bbox_min_xyz: [u32; 3],
    pub bbox_max_xyz: [u32; 3],
    /// Diameter of the sphere of the same volume, µm.
    pub eq_diameter_um: f64,
    /// Largest distance to air inside the grain (inscribed radius), voxels.
    pub max_distance_vox: f32,
    /// Fraction of sampled chords between two grain voxels that stay inside the grain
    /// (1 = convex; see docs/segment.md, "Warnings"). NaN-free: 1.0 when not computed.
    pub convexity: f32,
    pub touches_border: bool,
    /// Grains sharing voxel faces with this one, by label ascending.
    pub contacts: Vec<ContactRecord>,
}

/// Contact between two grains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactRecord {
    pub label: u32,
    /// Voxel faces shared with that grain.
    pub faces: u64,
    /// Sum of the shared faces' areas, µm² (a staircase estimate of the contact area).
    pub area_um2: f64,
}

/// Wall time and memory of one step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub name: String,
    pub wall_s: f64,
    /// Process CPU time (all threads) spent in the step, s.
    pub cpu_s: f64,
    /// VmHWM after the step, MiB.
    pub peak_rss_mib: f64,
}

/// Comparison with a truth label volume.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccuracyRecord {
    pub truth_path: Option<String>,
    pub grains_true: u32,
    pub grains_found: u32,
    /// Pairs (truth, found) that are each other's largest overlap.
    pub matched: u32,
    pub mean_dice: f64,
    pub min_dice: f64,
    /// Adapted Rand error over the truth foreground (0 = perfect).
    pub adapted_rand_error: f64,
    /// Truth grains split: two or more found grains each lie ≥ 10 % inside it.
    pub over_segmented: u32,
    /// Found grains that merge: each holds ≥ 10 % of two or more truth grains.
    pub under_segmented: u32,
    pub pairs: Vec<MatchRecord>,
}

/// One matched pair.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatchRecord {
    pub truth: u32,
    pub found: u32,
    pub dice: f64,
}

/// Something the user should look at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarningRecord {
    /// "two-maxima", "non-convex", "touches-border-many", ...
    pub kind: String,
    pub label: Option<u32>,
    pub message: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_is_flattened_and_round_trips() {
        let r = SegmentReport {
            header: ToolHeader { tool: "bbm-segment".into(), version: "0.1.0".into() },
            format_version: SEGMENT_FORMAT_VERSION,
            input: InputRecord {
                path: "v.tif".into(),
                dtype: "u16".into(),
                shape_zyx: [1, 2, 3],
                spacing_um: [1.0; 3],
                origin_um: [0.0; 3],
            },
            parameters: SegmentParameters {
                iterations: 10,
                conductance: 1.0,
                conductance_auto: true,
                dt: 0.0625,
                phases: "auto".into(),
                threshold_range: None,
                fill_cavities: true,
                min_voxels: 100,
                marker_h_vox: 2.0,
                connectivity: 26,
                threads: 2,
            },
            noise_sigma: 1.0,
            threshold: ThresholdRecord {
                method: "otsu".into(),
                phases: 2,
                thresholds: vec![1.0],
                sand_lo: 1.0,
                sand_hi: None,
                mold_sand_lo: None,
                sand_fraction: 0.3,
            },
            edge_check: EdgeCheckRecord { mid_level: 1.0, samples: 3, mean_shift_vox: 0.1, p95_shift_vox: 0.2 },
            cleanup: CleanupRecord {
                cavity_voxels_filled: 0,
                components: 1,
                specks_removed: 0,
                speck_voxels_removed: 0,
            },
            markers: 1,
            grains_found: 1,
            label_dtype: "u16".into(),
            label_order: "marker first voxel, z-y-x raster order".into(),
            grains: vec![],
            steps: vec![],
            total_wall_s: 0.0,
            peak_rss_mib: 1.0,
            accuracy: None,
            warnings: vec![],
        };
        let s = serde_json::to_string(&r).unwrap();
        assert!(s.starts_with("{\"tool\":\"bbm-segment\""));
        let back: SegmentReport = serde_json::from_str(&s).unwrap();
        assert_eq!(back, r);
    }
}
