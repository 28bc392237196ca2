//! The one error type of `bbm-segment`: each message says what is wrong and how to fix it.

/// Everything the segmentation library can refuse or fail at.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    /// A parameter outside its meaningful range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    InvalidParameter { name: &'static str, value: String, reason: String },
    /// A volume with a zero-length axis.
    #[error("the volume has shape {0:?} (z, y, x): every axis needs at least one voxel")]
    EmptyVolume([usize; 3]),
    /// NaN or infinite grey value.
    #[error(
        "voxel {index} (flat z-y-x index) is {value}: the input must be finite; replace NaN/inf before segmenting"
    )]
    NonFinite { index: usize, value: f32 },
    /// Every voxel has the same grey value.
    #[error("the image is constant (every voxel = {0}): there is nothing to segment")]
    Constant(f32),
    /// Thresholding found no sand.
    #[error("no sand: every voxel is air after thresholding (sand range {lo}..={hi}); check --threshold/--phases or the input contrast")]
    AllAir { lo: f32, hi: f32 },
    /// Thresholding found no air.
    #[error("no air: every voxel is sand after thresholding (sand range {lo}..={hi}); grains cannot be separated without air, check --threshold")]
    AllSand { lo: f32, hi: f32 },
    /// Speck removal left nothing.
    #[error("no grain of at least {min_voxels} voxels remains (largest sand component: {largest} voxels); lower --min-voxels")]
    NoGrain { min_voxels: u64, largest: u64 },
    /// More grains than a u32 label image can number.
    #[error("{found} grains found: more than a u32 label image can hold; segment the volume in pieces")]
    TooManyLabels { found: u64 },
    /// Two volumes that must match do not.
    #[error("{what}: shape {got:?} (z, y, x) differs from the expected {expected:?}")]
    ShapeMismatch { what: &'static str, got: [usize; 3], expected: [usize; 3] },
}

/// Result alias of this crate.
pub type Result<T, E = SegmentError> = std::result::Result<T, E>;

pub(crate) fn invalid(name: &'static str, value: impl ToString, reason: impl Into<String>) -> SegmentError {
    SegmentError::InvalidParameter { name, value: value.to_string(), reason: reason.into() }
}
