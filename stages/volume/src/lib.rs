//! `bbm-volume`: the 3D image type every bbm stage shares, and its files.
//!
//! Arrays are stored in **(z, y, x)** order (x fastest in memory, as in a TIFF stack
//! of z slices). Physical sizes are micrometres and are named by axis, never by index,
//! so the axis order cannot be confused: see [`Spacing`].
//!
//! File formats (docs/contracts.md, "Volume"): multi-page grayscale TIFF (u8, u16,
//! u32, f32) with ImageJ metadata, a folder of single-slice TIFFs, and raw + JSON sidecar.

use ndarray::Array3;
use serde::{Deserialize, Serialize};

/// Voxel edge lengths in micrometres, by physical axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Spacing {
    pub x_um: f64,
    pub y_um: f64,
    pub z_um: f64,
}

impl Spacing {
    /// Cubic voxels of edge `um` micrometres.
    pub fn isotropic(um: f64) -> Self {
        Spacing { x_um: um, y_um: um, z_um: um }
    }
    /// Volume of one voxel in µm³.
    pub fn voxel_volume_um3(&self) -> f64 {
        self.x_um * self.y_um * self.z_um
    }
    /// Spacing in array-axis order (z, y, x), for index arithmetic.
    pub fn zyx(&self) -> [f64; 3] {
        [self.z_um, self.y_um, self.x_um]
    }
}

impl Default for Spacing {
    fn default() -> Self {
        Spacing::isotropic(1.0)
    }
}

/// Position of the centre of voxel (0, 0, 0) in micrometres, by physical axis.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Origin {
    pub x_um: f64,
    pub y_um: f64,
    pub z_um: f64,
}

/// A 3D image: voxels in (z, y, x) order plus its physical geometry.
#[derive(Debug, Clone, PartialEq)]
pub struct Volume<T> {
    /// Voxel values, shape (nz, ny, nx).
    pub data: Array3<T>,
    pub spacing: Spacing,
    pub origin: Origin,
}

impl<T> Volume<T> {
    /// Wrap an array with the given spacing and a zero origin.
    pub fn new(data: Array3<T>, spacing: Spacing) -> Self {
        Volume { data, spacing, origin: Origin::default() }
    }
    /// Shape as (nz, ny, nx).
    pub fn shape_zyx(&self) -> [usize; 3] {
        let s = self.data.shape();
        [s[0], s[1], s[2]]
    }
}
