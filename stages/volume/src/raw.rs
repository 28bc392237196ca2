//! Raw voxels (`NAME.raw`, C order: x fastest, then y, then z; no header) with a JSON sidecar
//! `NAME.json` giving shape, dtype, byte order and voxel size (schema: [`RawSidecar`]).
//!
//! The file length is checked against the sidecar's shape before anything is allocated.

use crate::atomic::AtomicFile;
use crate::{with_ext, AnyVolume, Dtype, Origin, Spacing, Volume, VolumeError, Voxel};
use ndarray::Array3;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Byte order of multi-byte samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ByteOrder {
    #[default]
    Little,
    Big,
}

impl ByteOrder {
    /// The byte order of this machine.
    pub fn native() -> ByteOrder {
        if cfg!(target_endian = "big") {
            ByteOrder::Big
        } else {
            ByteOrder::Little
        }
    }
}

/// The `NAME.json` sidecar of a raw volume.
///
/// ```json
/// {
///   "shape_zyx": [100, 200, 200],
///   "dtype": "u16",
///   "byte_order": "little",
///   "spacing": { "x_um": 4.95, "y_um": 4.95, "z_um": 4.95 },
///   "origin": { "x_um": 0.0, "y_um": 0.0, "z_um": 0.0 }
/// }
/// ```
/// `origin` may be omitted (zero); `byte_order` may be omitted (little); unknown keys are ignored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RawSidecar {
    /// (nz, ny, nx).
    pub shape_zyx: [usize; 3],
    /// "u8", "u16", "u32" or "f32".
    pub dtype: Dtype,
    #[serde(default)]
    pub byte_order: ByteOrder,
    /// Voxel size in µm.
    pub spacing: Spacing,
    #[serde(default)]
    pub origin: Origin,
}

/// Largest sidecar read (a sidecar is a few hundred bytes; anything huge is not one).
const MAX_SIDECAR_BYTES: u64 = 1 << 20;

fn parse_sidecar(path: &Path, text: &[u8]) -> Result<RawSidecar, VolumeError> {
    let sc: RawSidecar = serde_json::from_slice(text)
        .map_err(|e| VolumeError::BadSidecar { path: path.to_path_buf(), detail: e.to_string() })?;
    if !sc.spacing.is_valid() {
        return Err(VolumeError::InvalidSpacing { path: path.to_path_buf(), spacing: sc.spacing });
    }
    let o = sc.origin;
    if ![o.x_um, o.y_um, o.z_um].iter().all(|v| v.is_finite()) {
        return Err(VolumeError::BadSidecar {
            path: path.to_path_buf(),
            detail: format!("origin {o:?} is not finite"),
        });
    }
    Ok(sc)
}

/// The raw data path and sidecar path for `path` (either of the two).
fn pair(path: &Path) -> (PathBuf, PathBuf) {
    let is_json = path.extension().and_then(|e| e.to_str()).is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if is_json {
        (with_ext(path, "raw"), path.to_path_buf())
    } else {
        (path.to_path_buf(), with_ext(path, "json"))
    }
}

/// Read `NAME.raw` using its `NAME.json` sidecar (`path` may name either file).
pub fn read_raw(path: &Path) -> Result<AnyVolume, VolumeError> {
    let (raw, side) = pair(path);
    if !raw.exists() {
        return Err(VolumeError::NotFound { path: raw });
    }
    let f = match File::open(&side) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(VolumeError::MissingSidecar { path: raw, sidecar: side })
        }
        Err(e) => return Err(VolumeError::io(&side, e)),
    };
    let mut text = Vec::new();
    f.take(MAX_SIDECAR_BYTES + 1).read_to_end(&mut text).map_err(|e| VolumeError::io(&side, e))?;
    if text.len() as u64 > MAX_SIDECAR_BYTES {
        return Err(VolumeError::BadSidecar { path: side, detail: "over 1 MiB, not a sidecar".into() });
    }
    let sc = parse_sidecar(&side, &text)?;
    let mut v = read_raw_with(&raw, sc.shape_zyx, sc.dtype, sc.byte_order, sc.spacing)?;
    v.set_origin(sc.origin);
    Ok(v)
}

fn check_len(path: &Path, shape: [usize; 3], dtype: Dtype, len: u64) -> Result<usize, VolumeError> {
    if shape.contains(&0) {
        return Err(VolumeError::EmptyVolume { path: path.to_path_buf(), shape });
    }
    let expected = shape.iter().map(|&n| n as u128).product::<u128>() * dtype.size_bytes() as u128;
    if expected != len as u128 {
        return Err(VolumeError::RawSizeMismatch {
            path: path.to_path_buf(),
            shape_zyx: shape,
            dtype,
            expected_bytes: expected,
            actual_bytes: len,
        });
    }
    // expected == len <= u64::MAX; on 64-bit this fits usize.
    usize::try_from(expected / dtype.size_bytes() as u128).map_err(|_| VolumeError::ClaimsTooMuch {
        path: path.to_path_buf(),
        claimed_bytes: expected,
        file_bytes: len,
    })
}

fn fill<T: Voxel>(mut r: impl Read, n: usize, order: ByteOrder, path: &Path) -> Result<Vec<T>, VolumeError> {
    let mut v = crate::alloc_voxels::<T>(n);
    r.read_exact(bytemuck::cast_slice_mut(&mut v)).map_err(|e| VolumeError::io(path, e))?;
    if order != ByteOrder::native() && T::DTYPE.size_bytes() > 1 {
        v.iter_mut().for_each(|x| *x = x.swap_bytes());
    }
    Ok(v)
}

fn build(
    r: impl Read,
    path: &Path,
    shape: [usize; 3],
    dtype: Dtype,
    order: ByteOrder,
    spacing: Spacing,
) -> Result<AnyVolume, VolumeError> {
    let n = shape[0] * shape[1] * shape[2];
    let sh = (shape[0], shape[1], shape[2]);
    fn vol<T: Voxel>(v: Vec<T>, sh: (usize, usize, usize), sp: Spacing) -> Volume<T> {
        Volume::new(Array3::from_shape_vec(sh, v).expect("length checked"), sp)
    }
    Ok(match dtype {
        Dtype::U8 => AnyVolume::U8(vol(fill(r, n, order, path)?, sh, spacing)),
        Dtype::U16 => AnyVolume::U16(vol(fill(r, n, order, path)?, sh, spacing)),
        Dtype::U32 => AnyVolume::U32(vol(fill(r, n, order, path)?, sh, spacing)),
        Dtype::F32 => AnyVolume::F32(vol(fill(r, n, order, path)?, sh, spacing)),
    })
}

/// Read headerless raw voxels whose layout is given by the caller (e.g. a raw file without a
/// sidecar, such as the pymicro sand scan). Shape is (nz, ny, nx), C order (x fastest).
pub fn read_raw_with(
    path: &Path,
    shape_zyx: [usize; 3],
    dtype: Dtype,
    byte_order: ByteOrder,
    spacing: Spacing,
) -> Result<AnyVolume, VolumeError> {
    if !spacing.is_valid() {
        return Err(VolumeError::InvalidSpacing { path: path.to_path_buf(), spacing });
    }
    let f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = f.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    check_len(path, shape_zyx, dtype, len)?;
    build(f, path, shape_zyx, dtype, byte_order, spacing)
}

/// Read a raw volume from memory (the fuzzing entry point): sidecar JSON text plus data bytes.
pub fn read_raw_bytes(sidecar_json: &[u8], data: &[u8]) -> Result<AnyVolume, VolumeError> {
    let path = Path::new("<memory>");
    if sidecar_json.len() as u64 > MAX_SIDECAR_BYTES {
        return Err(VolumeError::BadSidecar { path: path.into(), detail: "over 1 MiB, not a sidecar".into() });
    }
    let sc = parse_sidecar(path, sidecar_json)?;
    check_len(path, sc.shape_zyx, sc.dtype, data.len() as u64)?;
    let mut v = build(data, path, sc.shape_zyx, sc.dtype, sc.byte_order, sc.spacing)?;
    v.set_origin(sc.origin);
    Ok(v)
}

/// Write `vol` as `path` (little-endian, C order) plus the sidecar `path` with extension `.json`,
/// both atomically (the sidecar is renamed into place last).
pub fn write_raw<T: Voxel>(vol: &Volume<T>, path: &Path) -> Result<(), VolumeError> {
    let (raw, side) = pair(path);
    if side == path {
        return Err(VolumeError::Write {
            path: path.to_path_buf(),
            detail: "this is the sidecar name; give the NAME.raw path (NAME.json is written beside it)".into(),
        });
    }
    let shape = vol.shape_zyx();
    if shape.contains(&0) {
        return Err(VolumeError::EmptyVolume { path: raw, shape });
    }
    if !vol.spacing.is_valid() {
        return Err(VolumeError::InvalidSpacing { path: raw, spacing: vol.spacing });
    }
    let sc = RawSidecar {
        shape_zyx: shape,
        dtype: T::DTYPE,
        byte_order: ByteOrder::Little,
        spacing: vol.spacing,
        origin: vol.origin,
    };
    let std_layout;
    let data: &[T] = match vol.data.as_slice() {
        Some(s) => s,
        None => {
            std_layout = vol.data.as_standard_layout().to_owned();
            std_layout.as_slice().expect("standard layout")
        }
    };
    let mut af = AtomicFile::create(&raw)?;
    if ByteOrder::native() == ByteOrder::Little {
        af.writer().write_all(bytemuck::cast_slice(data)).map_err(|e| VolumeError::io(&raw, e))?;
    } else {
        for chunk in data.chunks(1 << 16) {
            let sw: Vec<T> = chunk.iter().map(|x| x.swap_bytes()).collect();
            af.writer().write_all(bytemuck::cast_slice(&sw)).map_err(|e| VolumeError::io(&raw, e))?;
        }
    }
    let mut sf = AtomicFile::create(&side)?;
    serde_json::to_writer_pretty(&mut *sf.writer(), &sc)
        .map_err(|e| VolumeError::Write { path: side.clone(), detail: e.to_string() })?;
    sf.writer().write_all(b"\n").map_err(|e| VolumeError::io(&side, e))?;
    af.commit()?;
    sf.commit()
}
