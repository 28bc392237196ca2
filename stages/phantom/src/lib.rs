//! `bbm-phantom`: synthetic SMT-like volumes of sand with exact ground truth.
//!
//! The stand-in for the synchrotron micro-CT scans of Jarrar, Alshibli & Al-Raoush
//! (shared/reference): grains are analytic [`Shape`]s (sphere, ellipsoid, cube, rough
//! perturbed ellipsoid) whose volume, centroid and contacts are known exactly; a scene
//! places them (stacking by vertical drop until contact), and [`render()`] turns the scene
//! into a grey volume the way a scanner would (partial volume, point spread, noise) plus
//! a truth label volume. docs/phantom.md describes the scenes and grey levels.

pub mod contact;
pub mod geom;
pub mod output;
pub mod render;
pub mod scene;
pub mod shape;

pub use geom::{Aabb, Rotation, V3};
pub use render::{render, GreyLevels, Grid, Mold, RenderInput, Rendered, ScanParams};
pub use shape::{two_grains, two_grains_unequal, Class, RoughGrain, RoughMode, RowSpan, Shape};

/// Everything that can go wrong when building or rendering a phantom.
#[derive(Debug, thiserror::Error)]
pub enum PhantomError {
    /// A parameter is out of its valid range.
    #[error("invalid parameter {name} = {value}: {why}")]
    InvalidParameter { name: &'static str, value: String, why: String },
    /// The requested grains do not fit the container.
    #[error("only {placed} of {requested} grains fit in the container: {hint}")]
    DoesNotFit { placed: usize, requested: usize, hint: String },
    /// The volume would be too large to hold in memory.
    #[error("volume of {nx}x{ny}x{nz} voxels is too large (limit {limit} voxels): use a larger --voxel-um or a smaller --size")]
    TooLarge { nx: usize, ny: usize, nz: usize, limit: usize },
}
