//! Multi-page TIFF and slice-folder reading/writing.
//!
//! Reading walks every IFD first and checks each page (grayscale, one supported sample type,
//! same size as page 0, strips/tiles inside the file) and the total claimed size against the
//! file length *before* allocating the volume; then each strip or tile is decoded straight into
//! its place in the (z, y, x) array (no per-page or per-pixel copies).
//!
//! Writing (see `tiff_write`) is uncompressed and contiguous as ImageJ expects, ImageJ metadata on
//! page 0 (see `imagej`), classic TIFF below 4 GiB and BigTIFF above.

use crate::atomic::AtomicFile;
use crate::imagej;
use crate::{AnyVolume, Dtype, Spacing, Volume, VolumeError, Voxel};
use ndarray::Array3;
use std::fs::File;
use std::io::{BufReader, Cursor, Read, Seek};
use std::path::{Path, PathBuf};
use tiff::decoder::{ChunkType, Decoder, Limits};
use tiff::tags::Tag;
use tiff::TiffError;

/// Read buffer for IFD parsing (a few hundred bytes per IFD; a seek discards the buffer).
const IFD_BUF: usize = 1024;

/// Largest decoded/compressed size ratio accepted for a compressed page (deflate's limit is ~1032:1).
const MAX_COMPRESSION_RATIO: u128 = 1100;

/// Largest file that is written as classic TIFF (offsets are 32-bit); larger ones are BigTIFF.
pub const CLASSIC_TIFF_LIMIT_BYTES: u64 = u32::MAX as u64;

fn corrupt(path: &Path, e: impl std::fmt::Display) -> VolumeError {
    VolumeError::CorruptTiff { path: path.to_path_buf(), detail: e.to_string() }
}

fn tiff_err(path: &Path, page: usize, e: TiffError) -> VolumeError {
    match e {
        TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            corrupt(path, format!("page {page}: file ends early (truncated)"))
        }
        TiffError::IoError(io) => VolumeError::io(path, io),
        TiffError::UnsupportedError(u) => {
            VolumeError::Unsupported { path: path.to_path_buf(), page, what: u.to_string() }
        }
        TiffError::LimitsExceeded => {
            corrupt(path, format!("page {page}: a tag or strip claims more data than is plausible"))
        }
        other => corrupt(path, format!("page {page}: {other}")),
    }
}

/// What page `page` of a TIFF holds, checked against the file length.
#[derive(Debug, Clone, PartialEq)]
struct PageInfo {
    width: usize,
    height: usize,
    dtype: Dtype,
    chunk_type: ChunkType,
    /// (chunk width, chunk height): (width, rows per strip) for strips.
    chunk_dims: (usize, usize),
    n_chunks: usize,
    compressed: bool,
    /// Uncompressed strips of BlackIsZero samples without predictor: copied straight from the file.
    plain: bool,
    /// (file offset, byte count) of each strip/tile.
    chunks: Vec<(u64, u64)>,
}

impl PageInfo {
    fn describe(&self) -> String {
        format!("{} x {} (width x height) {}", self.width, self.height, self.dtype)
    }
}

/// Check the IFD chain (see `tiff_check`), then open the `tiff` decoder on it.
fn open_decoder<R: Read + Seek>(mut r: R, file_len: u64, path: &Path) -> Result<Decoder<R>, VolumeError> {
    crate::tiff_check::check_structure(&mut r, file_len, path)?;
    r.seek(std::io::SeekFrom::Start(0)).map_err(|e| VolumeError::io(path, e))?;
    Ok(Decoder::new(r).map_err(|e| tiff_err(path, 0, e))?.with_limits(decoder_limits()))
}

fn decoder_limits() -> Limits {
    let mut l = Limits::default();
    // Chunk sizes are checked against the file length ourselves before any decoding.
    l.intermediate_buffer_size = usize::MAX;
    l.decoding_buffer_size = usize::MAX;
    l
}

/// Inspect the current IFD of `dec`.
fn scan_page<R: Read + Seek>(
    dec: &mut Decoder<R>,
    file_len: u64,
    path: &Path,
    page: usize,
) -> Result<PageInfo, VolumeError> {
    let te = |e| tiff_err(path, page, e);
    let photometric: u16 = dec.find_tag_unsigned(Tag::PhotometricInterpretation).map_err(te)?.unwrap_or(1);
    let samples: u16 = dec.find_tag_unsigned(Tag::SamplesPerPixel).map_err(te)?.unwrap_or(1);
    let bits: Vec<u16> = dec.find_tag_unsigned_vec(Tag::BitsPerSample).map_err(te)?.unwrap_or_else(|| vec![1]);
    let formats: Vec<u16> = dec.find_tag_unsigned_vec(Tag::SampleFormat).map_err(te)?.unwrap_or_else(|| vec![1]);
    let compression: u16 = dec.find_tag_unsigned(Tag::Compression).map_err(te)?.unwrap_or(1);
    let not_gray = |what: String| VolumeError::NotGrayscale { path: path.to_path_buf(), page, what };
    match photometric {
        0 | 1 => {}
        2 => return Err(not_gray(format!("an RGB colour image ({samples} samples per pixel)"))),
        3 => return Err(not_gray("a palette (indexed colour) image".into())),
        4 => return Err(not_gray("a transparency mask".into())),
        5 => return Err(not_gray("a CMYK image".into())),
        6 => return Err(not_gray("a YCbCr colour image".into())),
        p => return Err(not_gray(format!("photometric interpretation {p}"))),
    }
    if samples != 1 {
        return Err(not_gray(format!("grayscale with {samples} samples per pixel (alpha or extra channels)")));
    }
    let b = bits.first().copied().unwrap_or(1);
    let f = formats.first().copied().unwrap_or(1);
    let dtype = match (f, b) {
        (1, 8) => Dtype::U8,
        (1, 16) => Dtype::U16,
        (1, 32) => Dtype::U32,
        (3, 32) => Dtype::F32,
        (1, n) => return Err(unsupported_type(path, page, format!("unsigned {n}-bit"))),
        (2, n) => return Err(unsupported_type(path, page, format!("signed {n}-bit integer"))),
        (3, n) => return Err(unsupported_type(path, page, format!("{n}-bit float"))),
        (f, n) => return Err(unsupported_type(path, page, format!("sample format {f}, {n}-bit"))),
    };
    match compression {
        1 | 5 | 8 | 32946 | 32773 => {}
        7 => {
            return Err(VolumeError::Unsupported {
                path: path.to_path_buf(),
                page,
                what: "JPEG compression (lossy, not for CT)".into(),
            })
        }
        c => {
            return Err(VolumeError::Unsupported {
                path: path.to_path_buf(),
                page,
                what: format!("compression scheme {c}"),
            })
        }
    }
    let (w, h) = dec.dimensions().map_err(te)?;
    let (width, height) = (w as usize, h as usize);
    if width == 0 || height == 0 {
        return Err(corrupt(path, format!("page {page} is {width} x {height} pixels")));
    }
    let chunk_type = dec.get_chunk_type();
    let (offsets_tag, counts_tag) = match chunk_type {
        ChunkType::Strip => (Tag::StripOffsets, Tag::StripByteCounts),
        ChunkType::Tile => (Tag::TileOffsets, Tag::TileByteCounts),
    };
    let offsets: Vec<u64> = dec
        .find_tag_unsigned_vec(offsets_tag)
        .map_err(te)?
        .ok_or_else(|| corrupt(path, format!("page {page} has no strip/tile offsets")))?;
    let counts: Vec<u64> = dec
        .find_tag_unsigned_vec(counts_tag)
        .map_err(te)?
        .ok_or_else(|| corrupt(path, format!("page {page} has no strip/tile byte counts")))?;
    let chunk_dims = match chunk_type {
        ChunkType::Strip => {
            let rps: u64 = dec.find_tag_unsigned(Tag::RowsPerStrip).map_err(te)?.unwrap_or(u64::from(h));
            (width, rps.clamp(1, h as u64) as usize)
        }
        ChunkType::Tile => {
            let tw: u64 = dec.find_tag_unsigned(Tag::TileWidth).map_err(te)?.unwrap_or(0);
            let tl: u64 = dec.find_tag_unsigned(Tag::TileLength).map_err(te)?.unwrap_or(0);
            if tw == 0 || tl == 0 || tw > u64::from(u32::MAX) || tl > u64::from(u32::MAX) {
                return Err(corrupt(path, format!("page {page} has tile size {tw} x {tl}")));
            }
            (tw as usize, tl as usize)
        }
    };
    let across = width.div_ceil(chunk_dims.0);
    let down = height.div_ceil(chunk_dims.1);
    let n_chunks = across * down;
    if offsets.len() < n_chunks || counts.len() < n_chunks {
        return Err(corrupt(
            path,
            format!(
                "page {page} needs {n_chunks} strips/tiles but lists {} offsets and {} byte counts",
                offsets.len(),
                counts.len()
            ),
        ));
    }
    let size = dtype.size_bytes() as u128;
    // Uncompressed, the page's samples must fit in the file: reject impossible headers before
    // looking at single strips (and long before allocating anything).
    let page_bytes = width as u128 * height as u128 * size;
    if compression == 1 && page_bytes > file_len as u128 {
        return Err(VolumeError::ClaimsTooMuch {
            path: path.to_path_buf(),
            claimed_bytes: page_bytes,
            file_bytes: file_len,
        });
    }
    for i in 0..n_chunks {
        let (cx, cy) = (i % across, i / across);
        let dw = chunk_dims.0.min(width - cx * chunk_dims.0) as u128;
        let dh = chunk_dims.1.min(height - cy * chunk_dims.1) as u128;
        // Uncompressed: every sample that will be read must lie inside the chunk's byte range.
        let needed = match chunk_type {
            ChunkType::Strip => dw * dh * size,
            ChunkType::Tile => ((dh - 1) * chunk_dims.0 as u128 + dw) * size,
        };
        if compression != 1 && needed > (counts[i] as u128).max(1) * MAX_COMPRESSION_RATIO {
            return Err(VolumeError::ClaimsTooMuch {
                path: path.to_path_buf(),
                claimed_bytes: needed,
                file_bytes: counts[i],
            });
        }
        let end = offsets[i] as u128 + counts[i] as u128;
        if end > file_len as u128 {
            return Err(corrupt(
                path,
                format!(
                    "page {page} strip/tile {i} spans bytes {}..{end} but the file has {file_len} bytes (truncated)",
                    offsets[i]
                ),
            ));
        }
        if compression == 1 && (counts[i] as u128) < needed {
            return Err(corrupt(
                path,
                format!("page {page} strip/tile {i} has {} bytes but needs {needed}", counts[i]),
            ));
        }
    }
    let compressed = compression != 1;
    let predictor: u16 = dec.find_tag_unsigned(Tag::Predictor).map_err(te)?.unwrap_or(1);
    let plain = !compressed && photometric == 1 && predictor == 1 && chunk_type == ChunkType::Strip;
    let chunks = offsets.iter().zip(&counts).take(n_chunks).map(|(&o, &c)| (o, c)).collect();
    Ok(PageInfo { width, height, dtype, chunk_type, chunk_dims, n_chunks, compressed, plain, chunks })
}

fn unsupported_type(path: &Path, page: usize, what: String) -> VolumeError {
    VolumeError::UnsupportedSampleType { path: path.to_path_buf(), page, what }
}

/// Decode the current page into `out` (height * width samples, row-major).
fn decode_page<T: Voxel, R: Read + Seek>(
    dec: &mut Decoder<R>,
    info: &PageInfo,
    out: &mut [T],
    path: &Path,
    page: usize,
) -> Result<(), VolumeError> {
    let (cw, ch) = info.chunk_dims;
    let across = info.width.div_ceil(cw);
    for i in 0..info.n_chunks {
        let (cx, cy) = (i % across, i / across);
        let start = cy * ch * info.width + cx * cw;
        let end = match info.chunk_type {
            ChunkType::Strip => (start + ch * info.width).min(out.len()),
            ChunkType::Tile => out.len(),
        };
        dec.read_chunk_to_buffer(T::decoding_buffer(&mut out[start..end]), i as u32, info.width)
            .map_err(|e| tiff_err(path, page, e))?;
    }
    Ok(())
}

/// Voxel size from page 0's tags.
fn read_spacing<R: Read + Seek>(dec: &mut Decoder<R>) -> Spacing {
    let desc = match dec.find_tag(Tag::ImageDescription) {
        Ok(Some(v)) => v.into_string().ok(),
        _ => None,
    };
    let info = desc.as_deref().and_then(imagej::parse_description);
    let unit: Option<u16> = dec.find_tag_unsigned(Tag::ResolutionUnit).ok().flatten();
    let rat = |dec: &mut Decoder<R>, tag| -> Option<f64> {
        match dec.find_tag(tag) {
            Ok(Some(tiff::decoder::ifd::Value::Rational(n, d))) if d != 0 => Some(n as f64 / d as f64),
            Ok(Some(v)) => v.into_f64().ok(),
            _ => None,
        }
    };
    let xr = rat(dec, Tag::XResolution);
    let yr = rat(dec, Tag::YResolution);
    imagej::spacing_from_tags(info.as_ref(), unit, xr, yr)
}

fn check_total(path: &Path, nz: usize, p: &PageInfo, file_len: u64, uncompressed: bool) -> Result<usize, VolumeError> {
    let bytes = nz as u128 * p.width as u128 * p.height as u128 * p.dtype.size_bytes() as u128;
    if bytes > isize::MAX as u128 || (uncompressed && bytes > file_len as u128) {
        return Err(VolumeError::ClaimsTooMuch {
            path: path.to_path_buf(),
            claimed_bytes: bytes,
            file_bytes: file_len,
        });
    }
    Ok(nz * p.width * p.height)
}

/// Read a TIFF from any seekable source of `file_len` bytes; `path` names it in errors.
fn read_tiff_from<R: Read + Seek, R2: Read + Seek>(
    r: R,
    reopen: impl FnOnce() -> std::io::Result<R2>,
    file_len: u64,
    path: &Path,
) -> Result<AnyVolume, VolumeError> {
    if file_len < 8 {
        return Err(corrupt(path, format!("only {file_len} bytes, too short for a TIFF header")));
    }
    let mut dec = open_decoder(r, file_len, path)?;
    let spacing = read_spacing(&mut dec);
    let ij = match dec.find_tag(Tag::ImageDescription) {
        Ok(Some(v)) => v.into_string().ok().and_then(|d| imagej::parse_description(&d)),
        _ => None,
    };
    if let Some(info) = &ij {
        for (name, n) in [("channels", info.channels), ("frames", info.frames)] {
            if n.unwrap_or(1) > 1 {
                return Err(VolumeError::Unsupported {
                    path: path.to_path_buf(),
                    page: 0,
                    what: format!("an ImageJ hyperstack with {name}={}; save a single-channel z stack (Fiji: Image > Hyperstacks > Reduce Dimensionality)", n.unwrap_or(1)),
                });
            }
        }
    }
    let origin = imagej::origin_from(ij.as_ref(), &spacing);
    let mut pages = vec![scan_page(&mut dec, file_len, path, 0)?];
    while dec.more_images() {
        let nz = pages.len();
        // Every IFD takes at least 18 bytes: more pages than that is a loop or garbage.
        if nz as u64 > file_len / 18 {
            return Err(corrupt(path, "more pages than the file can hold (IFD chain is corrupt)"));
        }
        dec.next_image().map_err(|e| tiff_err(path, nz, e))?;
        let p = scan_page(&mut dec, file_len, path, nz)?;
        let first = &pages[0];
        if p.width != first.width || p.height != first.height || p.dtype != first.dtype {
            return Err(VolumeError::InconsistentPages {
                path: path.to_path_buf(),
                page: nz,
                got: p.describe(),
                expected: first.describe(),
            });
        }
        pages.push(p);
    }
    // ImageJ writes stacks over 4 GiB as one IFD plus `images=N` contiguous pages (and any
    // ImageJ stack may be read that way): expand page 0 into N pages when the file has one IFD.
    let ij_images = ij.as_ref().and_then(|i| i.images).unwrap_or(1);
    if pages.len() == 1 && ij_images > 1 && pages[0].plain {
        let p0 = pages[0].clone();
        let page_bytes = (p0.width * p0.height * p0.dtype.size_bytes()) as u64;
        let contiguous = p0.chunks.windows(2).all(|w| w[0].0 + w[0].1 == w[1].0);
        let end = p0.chunks[0].0 as u128 + ij_images as u128 * page_bytes as u128;
        if !contiguous {
            return Err(corrupt(
                path,
                format!("ImageJ stack of {ij_images} images in one IFD, but page 0's strips are not contiguous"),
            ));
        }
        if end > file_len as u128 {
            return Err(VolumeError::ClaimsTooMuch {
                path: path.to_path_buf(),
                claimed_bytes: end,
                file_bytes: file_len,
            });
        }
        for z in 1..ij_images {
            let mut p = p0.clone();
            p.chunks.iter_mut().for_each(|c| c.0 += z * page_bytes);
            pages.push(p);
        }
    }
    let all_uncompressed = pages.iter().all(|p| !p.compressed);
    check_total(path, pages.len(), &pages[0], file_len, all_uncompressed)?;
    if pages.iter().all(|p| p.plain) {
        drop(dec);
        let mut r2 = reopen().map_err(|e| VolumeError::io(path, e))?;
        let mut magic = [0u8; 2];
        r2.seek(std::io::SeekFrom::Start(0))
            .and_then(|_| r2.read_exact(&mut magic))
            .map_err(|e| VolumeError::io(path, e))?;
        let big_endian = &magic == b"MM";
        let mut vol = match pages[0].dtype {
            Dtype::U8 => read_plain::<u8, R2>(r2, &pages, big_endian, spacing, path).map(AnyVolume::U8),
            Dtype::U16 => read_plain::<u16, R2>(r2, &pages, big_endian, spacing, path).map(AnyVolume::U16),
            Dtype::U32 => read_plain::<u32, R2>(r2, &pages, big_endian, spacing, path).map(AnyVolume::U32),
            Dtype::F32 => read_plain::<f32, R2>(r2, &pages, big_endian, spacing, path).map(AnyVolume::F32),
        }?;
        vol.set_origin(origin);
        return Ok(vol);
    }
    let (first, nz) = (&pages[0], pages.len());
    let mut vol = match first.dtype {
        Dtype::U8 => decode_all::<u8, R>(&mut dec, first, nz, spacing, path, file_len).map(AnyVolume::U8),
        Dtype::U16 => decode_all::<u16, R>(&mut dec, first, nz, spacing, path, file_len).map(AnyVolume::U16),
        Dtype::U32 => decode_all::<u32, R>(&mut dec, first, nz, spacing, path, file_len).map(AnyVolume::U32),
        Dtype::F32 => decode_all::<f32, R>(&mut dec, first, nz, spacing, path, file_len).map(AnyVolume::F32),
    }?;
    vol.set_origin(origin);
    Ok(vol)
}

fn decode_all<T: Voxel, R: Read + Seek>(
    dec: &mut Decoder<R>,
    first: &PageInfo,
    nz: usize,
    spacing: Spacing,
    path: &Path,
    file_len: u64,
) -> Result<Volume<T>, VolumeError> {
    let page_len = first.width * first.height;
    let mut buf = crate::alloc_voxels::<T>(nz * page_len);
    for (z, out) in buf.chunks_exact_mut(page_len).enumerate() {
        // (`next_image` does not work after a seek in tiff 0.9: seek by index, offsets are cached.)
        dec.seek_to_image(z).map_err(|e| tiff_err(path, z, e))?;
        // Strip layout may differ between pages: take it from this page's IFD (validated in pass 1).
        let info = scan_page(dec, file_len, path, z)?;
        decode_page(dec, &info, out, path, z)?;
    }
    let data = Array3::from_shape_vec((nz, first.height, first.width), buf).expect("shape matches length");
    Ok(Volume::new(data, spacing))
}

/// Fast path for uncompressed strips: read each strip's bytes straight into its place in the
/// volume (one `read` per strip, no seek between contiguous strips), then fix the byte order.
fn read_plain<T: Voxel, R: Read + Seek>(
    r: R,
    pages: &[PageInfo],
    big_endian: bool,
    spacing: Spacing,
    path: &Path,
) -> Result<Volume<T>, VolumeError> {
    let (w, h) = (pages[0].width, pages[0].height);
    let page_len = w * h;
    let size = T::DTYPE.size_bytes();
    // Runs of strips that follow each other both in the file and in the volume are read with
    // one `read` (a bbm or ImageJ stack is a single run): no buffering, no double copy.
    let mut runs: Vec<(u64, usize, usize)> = Vec::new(); // (file offset, first voxel, voxels)
    for (z, p) in pages.iter().enumerate() {
        let rps = p.chunk_dims.1;
        for (i, &(off, _)) in p.chunks.iter().enumerate() {
            let start = z * page_len + i * rps * w;
            let n = ((i + 1) * rps * w).min(page_len) - i * rps * w;
            match runs.last_mut() {
                Some((o, s0, len)) if *o + (*len * size) as u64 == off && *s0 + *len == start => *len += n,
                _ => runs.push((off, start, n)),
            }
        }
    }
    let mut r = r;
    let mut buf = crate::alloc_voxels::<T>(pages.len() * page_len);
    for &(off, start, n) in &runs {
        r.seek(std::io::SeekFrom::Start(off)).map_err(|e| VolumeError::io(path, e))?;
        let bytes: &mut [u8] = bytemuck::cast_slice_mut(&mut buf[start..start + n]);
        r.read_exact(bytes).map_err(|e| match e.kind() {
            std::io::ErrorKind::UnexpectedEof => {
                corrupt(path, format!("file ends early (truncated) inside page {}", start / page_len))
            }
            _ => VolumeError::io(path, e),
        })?;
    }
    if size > 1 && big_endian != cfg!(target_endian = "big") {
        buf.iter_mut().for_each(|v| *v = v.swap_bytes());
    }
    let data = Array3::from_shape_vec((pages.len(), h, w), buf).expect("shape matches length");
    Ok(Volume::new(data, spacing))
}

/// Read a multi-page grayscale TIFF (one page per z slice), with its voxel size.
pub fn read_tiff(path: &Path) -> Result<AnyVolume, VolumeError> {
    let f = File::open(path).map_err(|e| VolumeError::io(path, e))?;
    let len = f.metadata().map_err(|e| VolumeError::io(path, e))?.len();
    let f2 = f.try_clone().map_err(|e| VolumeError::io(path, e))?;
    // Small buffer: tag reads seek all over the header, and every seek discards the buffer.
    read_tiff_from(BufReader::with_capacity(IFD_BUF, f), || Ok(f2), len, path)
}

/// Read a TIFF held in memory (the fuzzing entry point); errors name the file `<memory>`.
pub fn read_tiff_bytes(bytes: &[u8]) -> Result<AnyVolume, VolumeError> {
    read_tiff_from(Cursor::new(bytes), || Ok(Cursor::new(bytes)), bytes.len() as u64, Path::new("<memory>"))
}

/// Compare file names so that embedded numbers sort by value ("s2" < "s10").
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let (mut a, mut b) = (a.as_bytes(), b.as_bytes());
    loop {
        match (a.first(), b.first()) {
            (None, None) => return std::cmp::Ordering::Equal,
            (None, _) => return std::cmp::Ordering::Less,
            (_, None) => return std::cmp::Ordering::Greater,
            (Some(x), Some(y)) if x.is_ascii_digit() && y.is_ascii_digit() => {
                let na = a.iter().take_while(|c| c.is_ascii_digit()).count();
                let nb = b.iter().take_while(|c| c.is_ascii_digit()).count();
                let (da, db) = (&a[..na], &b[..nb]);
                let ta = &da[da.iter().take_while(|c| **c == b'0').count()..];
                let tb = &db[db.iter().take_while(|c| **c == b'0').count()..];
                let ord = ta.len().cmp(&tb.len()).then(ta.cmp(tb)).then(na.cmp(&nb));
                if ord != std::cmp::Ordering::Equal {
                    return ord;
                }
                a = &a[na..];
                b = &b[nb..];
            }
            (Some(x), Some(y)) => {
                if x != y {
                    return x.cmp(y);
                }
                a = &a[1..];
                b = &b[1..];
            }
        }
    }
}

/// The slice files of a folder, in z order.
pub(crate) fn list_slices(dir: &Path) -> Result<Vec<PathBuf>, VolumeError> {
    let rd = std::fs::read_dir(dir).map_err(|e| VolumeError::io(dir, e))?;
    let mut files = Vec::new();
    for e in rd {
        let e = e.map_err(|e| VolumeError::io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let lower = name.to_ascii_lowercase();
        if name.starts_with('.') || !(lower.ends_with(".tif") || lower.ends_with(".tiff")) {
            continue;
        }
        if e.file_type().map(|t| t.is_file() || t.is_symlink()).unwrap_or(false) {
            files.push((name, e.path()));
        }
    }
    files.sort_by(|a, b| natural_cmp(&a.0, &b.0));
    Ok(files.into_iter().map(|(_, p)| p).collect())
}

/// Read a folder of single-page grayscale TIFFs, sorted by file name (numbers by value) = z order.
/// The voxel size comes from the first file.
pub fn read_tiff_folder(dir: &Path) -> Result<AnyVolume, VolumeError> {
    let files = list_slices(dir)?;
    if files.is_empty() {
        return Err(VolumeError::EmptyFolder { path: dir.to_path_buf() });
    }
    let mut first: Option<(PageInfo, Spacing)> = None;
    for (z, f) in files.iter().enumerate() {
        let file = File::open(f).map_err(|e| VolumeError::io(f, e))?;
        let len = file.metadata().map_err(|e| VolumeError::io(f, e))?.len();
        if len < 8 {
            return Err(corrupt(f, format!("only {len} bytes, too short for a TIFF header")));
        }
        let mut dec = open_decoder(BufReader::with_capacity(IFD_BUF, file), len, f)?;
        let p = scan_page(&mut dec, len, f, 0)?;
        if dec.more_images() {
            return Err(VolumeError::Unsupported {
                path: f.clone(),
                page: 1,
                what: "several pages in one file of a slice folder; give either one multi-page TIFF or a folder of single-page TIFFs".into(),
            });
        }
        match &first {
            None => first = Some((p, read_spacing(&mut dec))),
            Some((p0, _)) => {
                if p.width != p0.width || p.height != p0.height || p.dtype != p0.dtype {
                    return Err(VolumeError::InconsistentPages {
                        path: f.clone(),
                        page: z,
                        got: p.describe(),
                        expected: format!("{} (in {})", p0.describe(), files[0].display()),
                    });
                }
            }
        }
    }
    let (p0, spacing) = first.expect("at least one file");
    check_total(dir, files.len(), &p0, u64::MAX, false)?;
    fn all<T: Voxel>(files: &[PathBuf], p0: &PageInfo, sp: Spacing) -> Result<Volume<T>, VolumeError> {
        let page_len = p0.width * p0.height;
        let mut buf = crate::alloc_voxels::<T>(files.len() * page_len);
        for (z, (out, f)) in buf.chunks_exact_mut(page_len).zip(files).enumerate() {
            let file = File::open(f).map_err(|e| VolumeError::io(f, e))?;
            let len = file.metadata().map_err(|e| VolumeError::io(f, e))?.len();
            let mut dec = open_decoder(BufReader::with_capacity(IFD_BUF, file), len, f)?;
            let info = scan_page(&mut dec, len, f, 0)?;
            if info.width != p0.width || info.height != p0.height || info.dtype != p0.dtype {
                return Err(VolumeError::InconsistentPages {
                    path: f.clone(),
                    page: z,
                    got: info.describe(),
                    expected: p0.describe(),
                });
            }
            decode_page(&mut dec, &info, out, f, 0)?;
        }
        let data = Array3::from_shape_vec((files.len(), p0.height, p0.width), buf).expect("shape matches length");
        Ok(Volume::new(data, sp))
    }
    Ok(match p0.dtype {
        Dtype::U8 => AnyVolume::U8(all(&files, &p0, spacing)?),
        Dtype::U16 => AnyVolume::U16(all(&files, &p0, spacing)?),
        Dtype::U32 => AnyVolume::U32(all(&files, &p0, spacing)?),
        Dtype::F32 => AnyVolume::F32(all(&files, &p0, spacing)?),
    })
}

/// Classic TIFF or BigTIFF.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TiffKindChoice {
    /// Classic below [`CLASSIC_TIFF_LIMIT_BYTES`], BigTIFF above (the default).
    #[default]
    Auto,
    /// Always classic TIFF (most compatible); volumes over 4 GiB get an error.
    Classic,
    /// Always BigTIFF.
    Big,
}

/// Options of [`write_tiff_with`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TiffWriteOptions {
    pub kind: TiffKindChoice,
}

/// Upper bound of the file size of a volume written by bbm: voxels plus IFD/tag overhead per page.
fn estimated_file_bytes(voxel_bytes: u128, nz: usize) -> u128 {
    let nz = nz.max(1) as u128;
    // Strips hold >= 32 MiB each unless a page is one strip (see tiff_write::strips).
    let strips_per_page = (voxel_bytes / nz / (32 << 20) + 1) as usize;
    voxel_bytes + nz * crate::tiff_write::ifd_overhead_bytes(strips_per_page, 0) + 4096
}

/// Whether a volume of `voxel_bytes` in `nz` pages needs BigTIFF (true) or fits classic TIFF.
pub fn tiff_kind_for_bytes(voxel_bytes: u128, nz: usize) -> bool {
    estimated_file_bytes(voxel_bytes, nz) > CLASSIC_TIFF_LIMIT_BYTES as u128
}

/// Decide classic (false) or BigTIFF (true) for `voxel_bytes` in `nz` pages; with
/// [`TiffKindChoice::Classic`] a volume that does not fit 4 GiB is an error, before any file is made.
pub fn check_tiff_size(path: &Path, voxel_bytes: u128, nz: usize, kind: TiffKindChoice) -> Result<bool, VolumeError> {
    Ok(match kind {
        TiffKindChoice::Auto => tiff_kind_for_bytes(voxel_bytes, nz),
        TiffKindChoice::Big => true,
        TiffKindChoice::Classic => {
            if tiff_kind_for_bytes(voxel_bytes, nz) {
                return Err(VolumeError::TooLargeForClassicTiff { path: path.to_path_buf(), bytes: voxel_bytes });
            }
            false
        }
    })
}

/// Write `vol` as a multi-page TIFF (one page per z), uncompressed, with ImageJ voxel size,
/// atomically. Classic TIFF when it fits, BigTIFF otherwise.
pub fn write_tiff<T: Voxel>(vol: &Volume<T>, path: &Path) -> Result<(), VolumeError> {
    write_tiff_with(vol, path, &TiffWriteOptions::default())
}

/// [`write_tiff`] with a choice of classic/BigTIFF.
pub fn write_tiff_with<T: Voxel>(vol: &Volume<T>, path: &Path, opts: &TiffWriteOptions) -> Result<(), VolumeError> {
    let [nz, ny, nx] = vol.shape_zyx();
    if nz == 0 || ny == 0 || nx == 0 {
        return Err(VolumeError::EmptyVolume { path: path.to_path_buf(), shape: [nz, ny, nx] });
    }
    if ny > u32::MAX as usize || nx > u32::MAX as usize {
        return Err(VolumeError::SliceTooLarge { path: path.to_path_buf(), ny, nx });
    }
    if !vol.spacing.is_valid() {
        return Err(VolumeError::InvalidSpacing { path: path.to_path_buf(), spacing: vol.spacing });
    }
    let bytes = vol.len() as u128 * T::DTYPE.size_bytes() as u128;
    let big = check_tiff_size(path, bytes, nz, opts.kind)?;
    let mut af = AtomicFile::create(path)?;
    crate::tiff_write::write_stack(af.writer(), vol, big, path)?;
    af.commit()
}
