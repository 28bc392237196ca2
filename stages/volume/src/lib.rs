//! `bbm-volume`: the 3D image type every bbm stage shares, and its files.
//!
//! Arrays are stored in **(z, y, x)** order (x fastest in memory, as in a TIFF stack
//! of z slices). Physical sizes are micrometres and are named by axis, never by index,
//! so the axis order cannot be confused: see [`Spacing`].
//!
//! File formats (docs/contracts.d/volume.md): multi-page grayscale TIFF (u8, u16,
//! u32, f32) with ImageJ metadata, a folder of single-slice TIFFs, and raw + JSON sidecar.
//! Every file this crate writes is written atomically ([`atomic`]): a crash or an
//! error never leaves a half-written output behind.

use ndarray::Array3;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub mod atomic;
mod error;
mod imagej;
mod raw;
mod tiff_check;
mod tiff_io;
mod tiff_write;

pub use error::VolumeError;
pub use raw::{read_raw, read_raw_bytes, read_raw_with, write_raw, ByteOrder, RawSidecar};
pub use tiff_io::{
    check_tiff_size, read_tiff, read_tiff_bytes, read_tiff_folder, tiff_kind_for_bytes, write_tiff, write_tiff_with,
    TiffKindChoice, TiffWriteOptions, CLASSIC_TIFF_LIMIT_BYTES,
};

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
    /// True when every edge is finite and strictly positive (what writers require).
    pub fn is_valid(&self) -> bool {
        [self.x_um, self.y_um, self.z_um].iter().all(|v| v.is_finite() && *v > 0.0)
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
    /// Number of voxels.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// True when any axis has length zero.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

impl<T: Voxel> Volume<T> {
    /// Same geometry, every voxel converted to f32 (exact for u8/u16; u32 above 2²⁴ rounds).
    pub fn to_f32(&self) -> Volume<f32> {
        Volume { data: self.data.mapv(Voxel::to_f32), spacing: self.spacing, origin: self.origin }
    }
}

/// Sample type of a volume on disk and in memory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dtype {
    U8,
    U16,
    U32,
    F32,
}

impl Dtype {
    /// All supported sample types.
    pub const ALL: [Dtype; 4] = [Dtype::U8, Dtype::U16, Dtype::U32, Dtype::F32];
    /// The name used in sidecars, reports and messages: "u8", "u16", "u32", "f32".
    pub fn name(self) -> &'static str {
        match self {
            Dtype::U8 => "u8",
            Dtype::U16 => "u16",
            Dtype::U32 => "u32",
            Dtype::F32 => "f32",
        }
    }
    /// Parse a dtype name; also accepts numpy spellings ("uint8", "uint16", "uint32", "float32").
    pub fn from_name(s: &str) -> Option<Dtype> {
        Some(match s.trim().to_ascii_lowercase().as_str() {
            "u8" | "uint8" => Dtype::U8,
            "u16" | "uint16" => Dtype::U16,
            "u32" | "uint32" => Dtype::U32,
            "f32" | "float32" => Dtype::F32,
            _ => return None,
        })
    }
    /// Bytes per sample.
    pub fn size_bytes(self) -> usize {
        match self {
            Dtype::U8 => 1,
            Dtype::U16 => 2,
            Dtype::U32 | Dtype::F32 => 4,
        }
    }
    /// TIFF BitsPerSample.
    pub fn bits(self) -> u16 {
        self.size_bytes() as u16 * 8
    }
    /// TIFF SampleFormat: 1 = unsigned integer, 3 = IEEE float.
    pub fn tiff_sample_format(self) -> u16 {
        match self {
            Dtype::F32 => 3,
            _ => 1,
        }
    }
}

impl std::fmt::Display for Dtype {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for u8 {}
    impl Sealed for u16 {}
    impl Sealed for u32 {}
    impl Sealed for f32 {}
}

/// A voxel sample type bbm reads and writes: u8, u16, u32 or f32 (sealed).
pub trait Voxel:
    sealed::Sealed + bytemuck::Pod + Default + PartialEq + PartialOrd + Send + Sync + std::fmt::Debug + 'static
{
    /// The on-disk sample type.
    const DTYPE: Dtype;
    /// Value as f32.
    fn to_f32(self) -> f32;
    /// Wrap a typed volume in [`AnyVolume`].
    fn into_any(vol: Volume<Self>) -> AnyVolume;
    /// Borrow the typed volume inside an [`AnyVolume`] if it has this type.
    fn from_any(any: &AnyVolume) -> Option<&Volume<Self>>;
    /// Reverse the byte order of one sample (for big-endian files).
    fn swap_bytes(self) -> Self;
    #[doc(hidden)]
    fn decoding_buffer(buf: &mut [Self]) -> tiff::decoder::DecodingBuffer<'_>;
}

macro_rules! int_voxel {
    ($t:ty, $d:ident, $v:ident) => {
        impl Voxel for $t {
            const DTYPE: Dtype = Dtype::$d;
            fn to_f32(self) -> f32 {
                self as f32
            }
            fn into_any(vol: Volume<Self>) -> AnyVolume {
                AnyVolume::$d(vol)
            }
            fn from_any(any: &AnyVolume) -> Option<&Volume<Self>> {
                match any {
                    AnyVolume::$d(v) => Some(v),
                    _ => None,
                }
            }
            fn swap_bytes(self) -> Self {
                <$t>::swap_bytes(self)
            }
            fn decoding_buffer(buf: &mut [Self]) -> tiff::decoder::DecodingBuffer<'_> {
                tiff::decoder::DecodingBuffer::$v(buf)
            }
        }
    };
}
int_voxel!(u8, U8, U8);
int_voxel!(u16, U16, U16);
int_voxel!(u32, U32, U32);

impl Voxel for f32 {
    const DTYPE: Dtype = Dtype::F32;
    fn to_f32(self) -> f32 {
        self
    }
    fn into_any(vol: Volume<Self>) -> AnyVolume {
        AnyVolume::F32(vol)
    }
    fn from_any(any: &AnyVolume) -> Option<&Volume<Self>> {
        match any {
            AnyVolume::F32(v) => Some(v),
            _ => None,
        }
    }
    fn swap_bytes(self) -> Self {
        f32::from_bits(self.to_bits().swap_bytes())
    }
    fn decoding_buffer(buf: &mut [Self]) -> tiff::decoder::DecodingBuffer<'_> {
        tiff::decoder::DecodingBuffer::F32(buf)
    }
}

/// A volume of any supported sample type, as read from a file whose type is known only at run time.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyVolume {
    U8(Volume<u8>),
    U16(Volume<u16>),
    U32(Volume<u32>),
    F32(Volume<f32>),
}

macro_rules! each {
    ($self:expr, $v:ident => $e:expr) => {
        match $self {
            AnyVolume::U8($v) => $e,
            AnyVolume::U16($v) => $e,
            AnyVolume::U32($v) => $e,
            AnyVolume::F32($v) => $e,
        }
    };
}

impl AnyVolume {
    /// The sample type.
    pub fn dtype(&self) -> Dtype {
        match self {
            AnyVolume::U8(_) => Dtype::U8,
            AnyVolume::U16(_) => Dtype::U16,
            AnyVolume::U32(_) => Dtype::U32,
            AnyVolume::F32(_) => Dtype::F32,
        }
    }
    /// Shape as (nz, ny, nx).
    pub fn shape_zyx(&self) -> [usize; 3] {
        each!(self, v => v.shape_zyx())
    }
    /// Voxel size.
    pub fn spacing(&self) -> Spacing {
        each!(self, v => v.spacing)
    }
    /// Position of voxel (0,0,0).
    pub fn origin(&self) -> Origin {
        each!(self, v => v.origin)
    }
    /// Replace the voxel size (e.g. from a command-line override).
    pub fn set_spacing(&mut self, spacing: Spacing) {
        each!(self, v => v.spacing = spacing)
    }
    /// Replace the position of voxel (0,0,0).
    pub fn set_origin(&mut self, origin: Origin) {
        each!(self, v => v.origin = origin)
    }
    /// Every voxel as f32 (grayscale processing works in f32).
    pub fn to_f32(&self) -> Volume<f32> {
        match self {
            AnyVolume::F32(v) => v.clone(),
            other => each!(other, v => v.to_f32()),
        }
    }
    /// Every voxel as a u32 label. Integer volumes convert exactly; an f32 volume converts only if
    /// every value is a whole number in 0..2³², otherwise [`VolumeError::NotLabels`].
    pub fn to_labels_u32(&self) -> Result<Volume<u32>, VolumeError> {
        let geom = |d: Array3<u32>, s: Spacing, o: Origin| Volume { data: d, spacing: s, origin: o };
        Ok(match self {
            AnyVolume::U8(v) => geom(v.data.mapv(u32::from), v.spacing, v.origin),
            AnyVolume::U16(v) => geom(v.data.mapv(u32::from), v.spacing, v.origin),
            AnyVolume::U32(v) => v.clone(),
            AnyVolume::F32(v) => {
                if let Some((i, bad)) =
                    v.data.iter().enumerate().find(|(_, x)| {
                        !(x.is_finite() && **x >= 0.0 && x.fract() == 0.0 && (**x as f64) < 4_294_967_296.0)
                    })
                {
                    let [_, ny, nx] = v.shape_zyx();
                    let (z, y, x) = (i / (ny * nx), (i / nx) % ny, i % nx);
                    return Err(VolumeError::NotLabels { detail: format!("voxel (z={z}, y={y}, x={x}) is {bad}") });
                }
                geom(v.data.mapv(|x| x as u32), v.spacing, v.origin)
            }
        })
    }
    /// Write as a multi-page TIFF (atomic; see [`write_tiff`]).
    pub fn write_tiff(&self, path: &Path) -> Result<(), VolumeError> {
        each!(self, v => write_tiff(v, path))
    }
    /// Write as raw + JSON sidecar (atomic; see [`write_raw`]).
    pub fn write_raw(&self, path: &Path) -> Result<(), VolumeError> {
        each!(self, v => write_raw(v, path))
    }
    /// The typed volume, if it is of type `T`.
    pub fn as_typed<T: Voxel>(&self) -> Option<&Volume<T>> {
        T::from_any(self)
    }
}

impl<T: Voxel> From<Volume<T>> for AnyVolume {
    fn from(v: Volume<T>) -> Self {
        T::into_any(v)
    }
}

/// Read a volume, choosing the format from the path:
/// - a folder: single-slice TIFFs sorted by name (numbers in names compare by value),
/// - `*.tif` / `*.tiff`: a multi-page TIFF, one page per z slice,
/// - `*.raw` (with `NAME.json` beside it) or the `NAME.json` sidecar itself: raw voxels.
pub fn read_volume(path: &Path) -> Result<AnyVolume, VolumeError> {
    let meta = std::fs::metadata(path).map_err(|e| VolumeError::io(path, e))?;
    if meta.is_dir() {
        return read_tiff_folder(path);
    }
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
    match ext.as_deref() {
        Some("tif") | Some("tiff") => read_tiff(path),
        Some("raw") | Some("json") => read_raw(path),
        _ => Err(VolumeError::UnknownFormat { path: path.to_path_buf() }),
    }
}

/// A zeroed buffer for `n` voxels. Large buffers ask Linux for transparent huge pages
/// (as numpy does): filling a 256 MiB volume then takes 128 page faults instead of 65 536,
/// which is most of the cost of reading an uncompressed file from the page cache.
pub(crate) fn alloc_voxels<T: Voxel>(n: usize) -> Vec<T> {
    let v = vec![T::default(); n];
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let bytes = std::mem::size_of_val(v.as_slice());
        if bytes >= 2 * HUGE {
            let start = v.as_ptr() as usize;
            let aligned = start.next_multiple_of(HUGE);
            let len = (start + bytes - aligned) / HUGE * HUGE;
            if len > 0 {
                // SAFETY: madvise is advisory: it changes how the kernel backs pages of this
                // allocation (which `v` owns and nobody else references), never their contents.
                unsafe {
                    libc::madvise(aligned as *mut libc::c_void, len, libc::MADV_HUGEPAGE);
                }
            }
        }
    }
    v
}

/// Path with its extension replaced (keeps dotted stems such as `a.b.raw` -> `a.b.json`).
pub(crate) fn with_ext(path: &Path, ext: &str) -> PathBuf {
    path.with_extension(ext)
}
