//! bbm's own TIFF writer: the layout ImageJ expects of a stack.
//!
//! ImageJ/Fiji read an `ImageJ=` stack from its *first* IFD only and take the N images to be
//! contiguous from the first strip on; a general TIFF encoder that interleaves data and IFDs
//! (data0, IFD0, data1, IFD1, ...) would be read as garbage. So bbm writes, like ImageJ itself:
//!
//! `header | page 0 .. page N-1 voxels (contiguous) | IFD 0 + its values | IFD 1 | ... | IFD N-1`
//!
//! Little-endian, uncompressed, classic TIFF (32-bit offsets) or BigTIFF (64-bit), one strip per
//! page unless a page is over 64 MiB. Every IFD is fully described by the tags below.

use crate::imagej;
use crate::{Volume, VolumeError, Voxel};
use std::io::Write;
use std::path::Path;

/// Bytes per strip when writing; one strip per page unless a page is larger than this.
pub(crate) const MAX_STRIP_BYTES: usize = 64 << 20;

const SHORT: u16 = 3;
const LONG: u16 = 4;
const RATIONAL: u16 = 5;
const ASCII: u16 = 2;
const LONG8: u16 = 16;

/// One IFD entry before layout: tag, type, count, value bytes (little-endian).
struct Entry {
    tag: u16,
    ty: u16,
    count: u64,
    bytes: Vec<u8>,
}

fn short(tag: u16, v: u16) -> Entry {
    Entry { tag, ty: SHORT, count: 1, bytes: v.to_le_bytes().to_vec() }
}
fn long(tag: u16, v: u32) -> Entry {
    Entry { tag, ty: LONG, count: 1, bytes: v.to_le_bytes().to_vec() }
}
fn rational(tag: u16, (n, d): (u32, u32)) -> Entry {
    let mut b = n.to_le_bytes().to_vec();
    b.extend_from_slice(&d.to_le_bytes());
    Entry { tag, ty: RATIONAL, count: 1, bytes: b }
}
fn offsets(tag: u16, big: bool, v: &[u64]) -> Entry {
    if big {
        Entry { tag, ty: LONG8, count: v.len() as u64, bytes: v.iter().flat_map(|x| x.to_le_bytes()).collect() }
    } else {
        // The caller checked that the whole file fits in 32-bit offsets.
        Entry {
            tag,
            ty: LONG,
            count: v.len() as u64,
            bytes: v.iter().flat_map(|&x| (x as u32).to_le_bytes()).collect(),
        }
    }
}

/// Serialise one IFD placed at file offset `at`, its out-of-line values right after it.
/// Returns the bytes (padded to even length) and the offset of the next-IFD field inside them.
fn ifd_bytes(mut entries: Vec<Entry>, at: u64, big: bool) -> (Vec<u8>, usize) {
    entries.sort_by_key(|e| e.tag);
    let (count_len, entry_len, off_len) = if big { (8, 20, 8) } else { (2, 12, 4) };
    let ifd_len = count_len + entries.len() * entry_len + off_len;
    let mut out = Vec::with_capacity(ifd_len + 256);
    let mut extra: Vec<u8> = Vec::new();
    if big {
        out.extend_from_slice(&(entries.len() as u64).to_le_bytes());
    } else {
        out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    }
    for e in &entries {
        out.extend_from_slice(&e.tag.to_le_bytes());
        out.extend_from_slice(&e.ty.to_le_bytes());
        if big {
            out.extend_from_slice(&e.count.to_le_bytes());
        } else {
            out.extend_from_slice(&(e.count as u32).to_le_bytes());
        }
        if e.bytes.len() <= off_len {
            let mut v = e.bytes.clone();
            v.resize(off_len, 0);
            out.extend_from_slice(&v);
        } else {
            let pos = at + ifd_len as u64 + extra.len() as u64;
            if big {
                out.extend_from_slice(&pos.to_le_bytes());
            } else {
                out.extend_from_slice(&(pos as u32).to_le_bytes());
            }
            extra.extend_from_slice(&e.bytes);
            if extra.len() % 2 == 1 {
                extra.push(0);
            }
        }
    }
    let next_at = out.len();
    out.extend(std::iter::repeat_n(0u8, off_len));
    out.extend_from_slice(&extra);
    (out, next_at)
}

/// Bytes of tags and values bbm writes per page, as an upper bound (for the 4 GiB decision).
pub(crate) fn ifd_overhead_bytes(n_strips: usize, desc_len: usize) -> u128 {
    // 14 entries x 20 bytes (BigTIFF), counts/next, 2 rationals, two strip arrays, description.
    (8 + 14 * 20 + 8 + 16 + 2 * 8 * n_strips + desc_len + 2) as u128
}

/// Rows per strip and number of strips for a page of `ny` rows of `row_bytes`.
pub(crate) fn strips(ny: usize, row_bytes: usize) -> (usize, usize) {
    let rps = (MAX_STRIP_BYTES / row_bytes.max(1)).clamp(1, ny);
    (rps, ny.div_ceil(rps))
}

/// Write the whole file to `w` (positioned at offset 0).
pub(crate) fn write_stack<T: Voxel>(
    w: &mut dyn Write,
    vol: &Volume<T>,
    big: bool,
    path: &Path,
) -> Result<(), VolumeError> {
    let io = |e| VolumeError::io(path, e);
    let [nz, ny, nx] = vol.shape_zyx();
    let size = T::DTYPE.size_bytes();
    let page_bytes = (nx * ny * size) as u64;
    let (rps, n_strips) = strips(ny, nx * size);
    let header_len: u64 = if big { 16 } else { 8 };
    let data_end = header_len + nz as u64 * page_bytes;
    let first_ifd = data_end + data_end % 2;

    // Header.
    if big {
        w.write_all(b"II").map_err(io)?;
        w.write_all(&43u16.to_le_bytes()).map_err(io)?;
        w.write_all(&8u16.to_le_bytes()).map_err(io)?;
        w.write_all(&0u16.to_le_bytes()).map_err(io)?;
        w.write_all(&first_ifd.to_le_bytes()).map_err(io)?;
    } else {
        w.write_all(b"II").map_err(io)?;
        w.write_all(&42u16.to_le_bytes()).map_err(io)?;
        w.write_all(&(first_ifd as u32).to_le_bytes()).map_err(io)?;
    }

    // Voxels, contiguous, little-endian.
    let std_layout;
    let data: &[T] = match vol.data.as_slice() {
        Some(s) => s,
        None => {
            std_layout = vol.data.as_standard_layout().to_owned();
            std_layout.as_slice().expect("standard layout")
        }
    };
    if cfg!(target_endian = "little") {
        w.write_all(bytemuck::cast_slice(data)).map_err(io)?;
    } else {
        for chunk in data.chunks(1 << 16) {
            let sw: Vec<T> = chunk.iter().map(|x| x.swap_bytes()).collect();
            w.write_all(bytemuck::cast_slice(&sw)).map_err(io)?;
        }
    }
    if data_end % 2 == 1 {
        w.write_all(&[0]).map_err(io)?;
    }

    // IFDs.
    let desc = imagej::description(nz, &vol.spacing, &vol.origin);
    let mut desc_bytes = desc.into_bytes();
    desc_bytes.push(0);
    let xr = imagej::resolution_for(vol.spacing.x_um);
    let yr = imagej::resolution_for(vol.spacing.y_um);
    let row_bytes = (nx * size) as u64;
    let mut at = first_ifd;
    for z in 0..nz {
        let page_start = header_len + z as u64 * page_bytes;
        let strip_offsets: Vec<u64> = (0..n_strips).map(|i| page_start + (i * rps) as u64 * row_bytes).collect();
        let strip_counts: Vec<u64> = (0..n_strips).map(|i| (rps.min(ny - i * rps)) as u64 * row_bytes).collect();
        let mut e = vec![
            long(256, nx as u32),
            long(257, ny as u32),
            short(258, T::DTYPE.bits()),
            short(259, 1),
            short(262, 1),
            offsets(273, big, &strip_offsets),
            short(277, 1),
            long(278, rps as u32),
            offsets(279, big, &strip_counts),
            rational(282, xr),
            rational(283, yr),
            short(296, 1),
            short(339, T::DTYPE.tiff_sample_format()),
        ];
        if z == 0 {
            e.push(Entry { tag: 270, ty: ASCII, count: desc_bytes.len() as u64, bytes: desc_bytes.clone() });
        }
        let (mut bytes, next_at) = ifd_bytes(e, at, big);
        let next = if z + 1 < nz { at + bytes.len() as u64 } else { 0 };
        if big {
            bytes[next_at..next_at + 8].copy_from_slice(&next.to_le_bytes());
        } else {
            bytes[next_at..next_at + 4].copy_from_slice(&(next as u32).to_le_bytes());
        }
        w.write_all(&bytes).map_err(io)?;
        at += bytes.len() as u64;
    }
    Ok(())
}
