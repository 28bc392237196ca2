//! The one error type of `bbm-volume`: each message names the file, what is wrong and what to do.

use std::path::{Path, PathBuf};

/// Everything that can go wrong reading or writing a volume file.
#[derive(Debug, thiserror::Error)]
pub enum VolumeError {
    /// The path does not exist.
    #[error("{path}: no such file or folder; check the path (relative paths are taken from the current directory)", path = .path.display())]
    NotFound { path: PathBuf },

    /// Any other operating-system error while reading or writing.
    #[error("{path}: {source}; check that the path is readable/writable and the disk is not full", path = .path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },

    /// The extension is not one bbm reads.
    #[error("{path}: unknown volume format; give a .tif/.tiff multi-page TIFF, a folder of single-slice TIFFs, or NAME.raw with a NAME.json sidecar", path = .path.display())]
    UnknownFormat { path: PathBuf },

    /// Not a TIFF, or a TIFF whose structure is damaged (truncated, bad offsets, bad compression stream).
    #[error("{path}: not a readable TIFF: {detail}; the file is truncated or corrupt, re-export it (uncompressed grayscale multi-page TIFF)", path = .path.display())]
    CorruptTiff { path: PathBuf, detail: String },

    /// A page that is not single-channel grayscale (RGB, palette, CMYK, with alpha, ...).
    #[error("{path}: page {page} is {what}, but bbm needs single-channel grayscale; convert it (Fiji: Image > Type > 8-bit/16-bit/32-bit)", path = .path.display())]
    NotGrayscale { path: PathBuf, page: usize, what: String },

    /// A grayscale sample type bbm does not handle (signed, 64-bit, 1-bit, ...).
    #[error("{path}: page {page} has samples of type {what}; bbm reads u8, u16, u32 and f32 only, convert the file to one of these", path = .path.display())]
    UnsupportedSampleType { path: PathBuf, page: usize, what: String },

    /// A TIFF feature this reader does not implement (e.g. JPEG-compressed grayscale).
    #[error("{path}: page {page} uses {what}, which bbm cannot read; re-save it uncompressed", path = .path.display())]
    Unsupported { path: PathBuf, page: usize, what: String },

    /// Pages (or slice files) of one volume disagree in size or sample type.
    #[error("{path}: page {page} is {got}, but page 0 is {expected}; every z slice of a volume must have the same size and sample type", path = .path.display())]
    InconsistentPages { path: PathBuf, page: usize, got: String, expected: String },

    /// A folder given as a slice stack holds no TIFF files.
    #[error("{path}: folder holds no .tif/.tiff files; give a folder of single-slice TIFFs (sorted by name = z order)", path = .path.display())]
    EmptyFolder { path: PathBuf },

    /// The volume has a zero-length axis.
    #[error("{path}: volume shape {shape:?} (z, y, x) is empty; every axis needs at least one voxel", path = .path.display())]
    EmptyVolume { path: PathBuf, shape: [usize; 3] },

    /// The file claims more voxels than it can hold (or than this machine can address).
    #[error("{path}: header claims {claimed_bytes} bytes of voxels but the file has only {file_bytes} bytes; the header is corrupt or the file truncated", path = .path.display())]
    ClaimsTooMuch { path: PathBuf, claimed_bytes: u128, file_bytes: u64 },

    /// A raw file whose length does not match its sidecar.
    #[error("{path}: file has {actual_bytes} bytes but the sidecar says shape {shape_zyx:?} (z, y, x) of {dtype} = {expected_bytes} bytes; fix shape_zyx/dtype in the sidecar or the file was truncated", path = .path.display())]
    RawSizeMismatch {
        path: PathBuf,
        shape_zyx: [usize; 3],
        dtype: crate::Dtype,
        expected_bytes: u128,
        actual_bytes: u64,
    },

    /// The raw file's sidecar is missing.
    #[error("{path}: raw voxels need a sidecar {sidecar} (shape_zyx, dtype, byte_order, spacing); write one, or read it with read_raw_with(path, shape, dtype, byte order, spacing)", path = .path.display(), sidecar = .sidecar.display())]
    MissingSidecar { path: PathBuf, sidecar: PathBuf },

    /// The sidecar JSON is malformed or has bad values.
    #[error("{path}: bad raw sidecar: {detail}; see docs/contracts.d/volume.md for the schema", path = .path.display())]
    BadSidecar { path: PathBuf, detail: String },

    /// Voxel size missing, zero, negative or not finite.
    #[error("{path}: invalid voxel size {spacing:?}; every edge must be a finite number > 0 µm", path = .path.display())]
    InvalidSpacing { path: PathBuf, spacing: crate::Spacing },

    /// A volume too large for the chosen file kind.
    #[error("{path}: {bytes} bytes is over the 4 GiB classic TIFF limit; write BigTIFF (TiffKindChoice::Auto or Big) or raw instead", path = .path.display())]
    TooLargeForClassicTiff { path: PathBuf, bytes: u128 },

    /// A page wider or taller than TIFF can describe (2³²-1 pixels).
    #[error("{path}: slice of {ny} x {nx} voxels is too large for TIFF (each side must be < 2^32)", path = .path.display())]
    SliceTooLarge { path: PathBuf, ny: usize, nx: usize },

    /// Float voxels that are not whole non-negative numbers, where labels were wanted.
    #[error("volume is not a label image: {detail}; labels must be whole numbers 0..=4294967295 (give the u8/u16/u32 label file, not a grayscale one)")]
    NotLabels { detail: String },

    /// Failure inside a caller's writer closure of [`crate::atomic::write_file_atomic`].
    #[error("{path}: writing failed: {detail}; nothing was written", path = .path.display())]
    Write { path: PathBuf, detail: String },
}

impl VolumeError {
    /// An OS error on `path`, mapping "not found" to [`VolumeError::NotFound`].
    pub fn io(path: &Path, e: std::io::Error) -> Self {
        if e.kind() == std::io::ErrorKind::NotFound {
            VolumeError::NotFound { path: path.to_path_buf() }
        } else {
            VolumeError::Io { path: path.to_path_buf(), source: e }
        }
    }
    /// The file the error is about, if any.
    pub fn path(&self) -> Option<&Path> {
        use VolumeError::*;
        match self {
            NotFound { path }
            | Io { path, .. }
            | UnknownFormat { path }
            | CorruptTiff { path, .. }
            | NotGrayscale { path, .. }
            | UnsupportedSampleType { path, .. }
            | Unsupported { path, .. }
            | InconsistentPages { path, .. }
            | EmptyFolder { path }
            | EmptyVolume { path, .. }
            | ClaimsTooMuch { path, .. }
            | RawSizeMismatch { path, .. }
            | MissingSidecar { path, .. }
            | BadSidecar { path, .. }
            | InvalidSpacing { path, .. }
            | TooLargeForClassicTiff { path, .. }
            | SliceTooLarge { path, .. }
            | Write { path, .. } => Some(path),
            NotLabels { .. } => None,
        }
    }
}
