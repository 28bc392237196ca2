//! Flat (z, y, x) indexing shared by every step: data are contiguous with x fastest,
//! as `bbm_volume::Volume` stores them.

use ndarray::{Array3, ArrayView3};
use std::borrow::Cow;

/// Shape of a volume, in array-axis order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    pub nz: usize,
    pub ny: usize,
    pub nx: usize,
}

impl Dims {
    pub fn new(nz: usize, ny: usize, nx: usize) -> Self {
        Dims { nz, ny, nx }
    }
    /// Shape of an ndarray volume.
    pub fn of<T>(a: &ArrayView3<T>) -> Self {
        let s = a.shape();
        Dims { nz: s[0], ny: s[1], nx: s[2] }
    }
    pub fn len(&self) -> usize {
        self.nz * self.ny * self.nx
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Voxels per z-plane.
    pub fn plane(&self) -> usize {
        self.ny * self.nx
    }
    pub fn idx(&self, z: usize, y: usize, x: usize) -> usize {
        (z * self.ny + y) * self.nx + x
    }
    /// (z, y, x) of a flat index.
    pub fn zyx(&self, i: usize) -> (usize, usize, usize) {
        let x = i % self.nx;
        let r = i / self.nx;
        (r / self.ny, r % self.ny, x)
    }
    pub fn shape(&self) -> [usize; 3] {
        [self.nz, self.ny, self.nx]
    }
}

/// Division by a fixed u32 divisor with one 128-bit multiply (Lemire, Kaser & Kurz 2019,
/// "Faster remainder by direct computation"), for flat-index → (z, y, x) in hot loops.
#[derive(Debug, Clone, Copy)]
pub struct FastDiv {
    m: u64,
    d: u64,
}

impl FastDiv {
    pub fn new(d: usize) -> Self {
        assert!(d > 0 && d <= u32::MAX as usize);
        FastDiv { m: (u64::MAX / d as u64).wrapping_add(1), d: d as u64 }
    }
    /// (n / d, n % d) for n < 2³².
    #[inline(always)]
    pub fn divmod(&self, n: usize) -> (usize, usize) {
        let q = if self.d == 1 { n as u64 } else { ((self.m as u128 * n as u128) >> 64) as u64 };
        (q as usize, n - (q * self.d) as usize)
    }
}

/// Fast (z, y, x) of flat indices below 2³² of one volume.
#[derive(Debug, Clone, Copy)]
pub struct Unravel {
    nx: FastDiv,
    ny: FastDiv,
}

impl Unravel {
    pub fn new(dims: Dims) -> Self {
        Unravel { nx: FastDiv::new(dims.nx.max(1)), ny: FastDiv::new(dims.ny.max(1)) }
    }
    #[inline(always)]
    pub fn zyx(&self, i: usize) -> (usize, usize, usize) {
        let (t, x) = self.nx.divmod(i);
        let (z, y) = self.ny.divmod(t);
        (z, y, x)
    }
}

/// Voxel types the segmentation reads as grey values.
pub trait Grey: Copy + Send + Sync + 'static {
    fn to_f32(self) -> f32;
}
impl Grey for u8 {
    fn to_f32(self) -> f32 {
        self as f32
    }
}
impl Grey for u16 {
    fn to_f32(self) -> f32 {
        self as f32
    }
}
impl Grey for u32 {
    fn to_f32(self) -> f32 {
        self as f32
    }
}
impl Grey for f32 {
    fn to_f32(self) -> f32 {
        self
    }
}

/// The voxels of `a` as one contiguous z-y-x slice (borrowed when already standard layout).
pub fn contiguous<'a, T: Clone>(a: &'a ArrayView3<'_, T>) -> Cow<'a, [T]> {
    match a.as_slice() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(a.iter().cloned().collect()),
    }
}

/// Wrap a flat buffer as an owned (z, y, x) array.
pub fn to_array<T>(dims: Dims, data: Vec<T>) -> Array3<T> {
    Array3::from_shape_vec((dims.nz, dims.ny, dims.nx), data).expect("buffer length matches dims")
}

/// Neighbourhood used for connectivity (face neighbours, or faces + edges + corners).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Connectivity {
    /// 6 face neighbours.
    Six,
    /// 26 neighbours (faces, edges, corners).
    TwentySix,
}

impl Connectivity {
    /// From 6 or 26.
    pub fn from_count(n: u32) -> Option<Self> {
        match n {
            6 => Some(Connectivity::Six),
            26 => Some(Connectivity::TwentySix),
            _ => None,
        }
    }
    pub fn count(self) -> u32 {
        match self {
            Connectivity::Six => 6,
            Connectivity::TwentySix => 26,
        }
    }
    /// Neighbour offsets (dz, dy, dx), in raster order (the first half precede the centre).
    pub fn offsets(self) -> Vec<[isize; 3]> {
        let mut v = Vec::new();
        for dz in -1isize..=1 {
            for dy in -1isize..=1 {
                for dx in -1isize..=1 {
                    let n = dz.abs() + dy.abs() + dx.abs();
                    let keep = match self {
                        Connectivity::Six => n == 1,
                        Connectivity::TwentySix => n >= 1,
                    };
                    if keep {
                        v.push([dz, dy, dx]);
                    }
                }
            }
        }
        v
    }
}

/// Precomputed neighbour table for fast iteration: flat offsets for interior voxels,
/// bounds-checked (z, y, x) offsets near the border.
#[derive(Debug, Clone)]
pub struct Neighbours {
    pub dims: Dims,
    pub rel: Vec<[isize; 3]>,
    pub flat: Vec<isize>,
}

impl Neighbours {
    pub fn new(dims: Dims, conn: Connectivity) -> Self {
        let rel = conn.offsets();
        let flat = rel.iter().map(|o| (o[0] * dims.ny as isize + o[1]) * dims.nx as isize + o[2]).collect();
        Neighbours { dims, rel, flat }
    }
    /// Only the neighbours that precede the centre in raster order.
    pub fn causal(dims: Dims, conn: Connectivity) -> Self {
        let mut n = Self::new(dims, conn);
        let half = n.rel.len() / 2;
        n.rel.truncate(half);
        n.flat.truncate(half);
        n
    }
    /// Only the neighbours that follow the centre in raster order.
    pub fn anticausal(dims: Dims, conn: Connectivity) -> Self {
        let mut n = Self::new(dims, conn);
        let half = n.rel.len() / 2;
        n.rel.drain(..half);
        n.flat.drain(..half);
        n
    }
    /// Whether (z, y, x) is at least one voxel away from every face.
    #[inline(always)]
    pub fn interior(&self, z: usize, y: usize, x: usize) -> bool {
        z > 0 && y > 0 && x > 0 && z + 1 < self.dims.nz && y + 1 < self.dims.ny && x + 1 < self.dims.nx
    }
    /// Call `f(q)` for every neighbour q of voxel i = (z, y, x) inside the volume.
    #[inline(always)]
    pub fn for_each(&self, i: usize, z: usize, y: usize, x: usize, mut f: impl FnMut(usize)) {
        if self.interior(z, y, x) {
            for &o in &self.flat {
                f((i as isize + o) as usize);
            }
        } else {
            for (k, o) in self.rel.iter().enumerate() {
                let (zz, yy, xx) = (z as isize + o[0], y as isize + o[1], x as isize + o[2]);
                if zz >= 0
                    && yy >= 0
                    && xx >= 0
                    && (zz as usize) < self.dims.nz
                    && (yy as usize) < self.dims.ny
                    && (xx as usize) < self.dims.nx
                {
                    f((i as isize + self.flat[k]) as usize);
                }
            }
        }
    }
}

/// A raw pointer to a buffer that several threads write at provably disjoint indices.
/// Used by line passes whose lines are strided (the EDT's z pass), where the safe
/// chunk splitters cannot express the partition.
#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn fast_unravel_matches_division(nz in 1usize..300, ny in 1usize..300, nx in 1usize..3000, f in 0.0f64..1.0) {
            let d = Dims::new(nz, ny, nx);
            let i = ((d.len() - 1) as f64 * f) as usize;
            prop_assert_eq!(Unravel::new(d).zyx(i), d.zyx(i));
        }
    }
}

#[derive(Clone, Copy)]
pub(crate) struct SharedMut<T>(pub *mut T);
unsafe impl<T: Send> Send for SharedMut<T> {}
unsafe impl<T: Send> Sync for SharedMut<T> {}
