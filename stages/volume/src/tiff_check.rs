//! Structural check of a TIFF's IFD chain before the `tiff` crate parses it.
//!
//! tiff 0.9 allocates `count` values for a tag before reading them, so a header entry claiming
//! 2⁴⁸ values makes it request petabytes (found by fuzzing, `fuzz/`). Here every IFD of the
//! chain is read with bounded buffers and refused if an entry claims more bytes than the file
//! has, if an offset points outside the file, or if the chain loops. Only then is the file
//! handed to the decoder.

use crate::VolumeError;
use std::collections::HashSet;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

fn corrupt(path: &Path, detail: String) -> VolumeError {
    VolumeError::CorruptTiff { path: path.to_path_buf(), detail }
}

fn type_size(ty: u16) -> u64 {
    match ty {
        1 | 2 | 6 | 7 => 1,
        3 | 8 => 2,
        4 | 9 | 11 | 13 => 4,
        _ => 8, // RATIONAL, SRATIONAL, DOUBLE, LONG8, SLONG8, IFD8, and unknown types (bound high)
    }
}

/// Walk the IFD chain of a TIFF of `file_len` bytes; returns the number of IFDs.
pub(crate) fn check_structure<R: Read + Seek>(r: &mut R, file_len: u64, path: &Path) -> Result<usize, VolumeError> {
    let eof = |what: &str| corrupt(path, format!("file ends inside {what} (truncated)"));
    let mut hdr = [0u8; 16];
    let n = file_len.min(16) as usize;
    r.seek(SeekFrom::Start(0)).map_err(|e| VolumeError::io(path, e))?;
    r.read_exact(&mut hdr[..n]).map_err(|_| eof("the header"))?;
    let le = match &hdr[..2] {
        b"II" => true,
        b"MM" => false,
        _ => return Err(corrupt(path, "not a TIFF (the file does not start with II or MM)".into())),
    };
    let u16_at = |b: &[u8]| if le { u16::from_le_bytes([b[0], b[1]]) } else { u16::from_be_bytes([b[0], b[1]]) };
    let u32_at = |b: &[u8]| {
        let a = [b[0], b[1], b[2], b[3]];
        if le {
            u32::from_le_bytes(a)
        } else {
            u32::from_be_bytes(a)
        }
    };
    let u64_at = |b: &[u8]| {
        let mut a = [0u8; 8];
        a.copy_from_slice(&b[..8]);
        if le {
            u64::from_le_bytes(a)
        } else {
            u64::from_be_bytes(a)
        }
    };
    let big = match u16_at(&hdr[2..4]) {
        42 => false,
        43 => true,
        v => return Err(corrupt(path, format!("not a TIFF (version {v}, expected 42 or 43 for BigTIFF)"))),
    };
    if file_len < if big { 16 } else { 8 } {
        return Err(eof("the header"));
    }
    let mut next = if big { u64_at(&hdr[8..16]) } else { u32_at(&hdr[4..8]) as u64 };
    let (count_len, entry_len, off_len) = if big { (8u64, 20u64, 8u64) } else { (2, 12, 4) };
    let mut seen = HashSet::new();
    let mut n_ifd = 0usize;
    let mut buf = Vec::new();
    while next != 0 {
        if !seen.insert(next) {
            return Err(corrupt(path, format!("IFD chain loops back to offset {next}")));
        }
        if next.saturating_add(count_len) > file_len {
            return Err(corrupt(
                path,
                format!("IFD {n_ifd} at offset {next} lies outside the file ({file_len} bytes)"),
            ));
        }
        r.seek(SeekFrom::Start(next)).map_err(|e| VolumeError::io(path, e))?;
        let mut cb = [0u8; 8];
        r.read_exact(&mut cb[..count_len as usize]).map_err(|_| eof("an IFD"))?;
        let n_entries = if big { u64_at(&cb) } else { u16_at(&cb) as u64 };
        let ifd_len = n_entries.saturating_mul(entry_len).saturating_add(off_len);
        if next.saturating_add(count_len).saturating_add(ifd_len) > file_len {
            return Err(corrupt(path, format!("IFD {n_ifd} claims {n_entries} entries, more than the file holds")));
        }
        buf.resize(ifd_len as usize, 0);
        r.read_exact(&mut buf).map_err(|_| eof("an IFD"))?;
        for e in buf[..(n_entries * entry_len) as usize].chunks_exact(entry_len as usize) {
            let tag = u16_at(&e[0..2]);
            let ty = u16_at(&e[2..4]);
            let count = if big { u64_at(&e[4..12]) } else { u32_at(&e[4..8]) as u64 };
            let bytes = count.saturating_mul(type_size(ty));
            if bytes > off_len {
                let off = if big { u64_at(&e[12..20]) } else { u32_at(&e[8..12]) as u64 };
                if off.saturating_add(bytes) > file_len {
                    return Err(corrupt(
                        path,
                        format!("IFD {n_ifd} tag {tag} claims {count} values ({bytes} bytes at offset {off}) beyond the end of the {file_len}-byte file"),
                    ));
                }
            }
        }
        let tail = &buf[(n_entries * entry_len) as usize..];
        next = if big { u64_at(tail) } else { u32_at(tail) as u64 };
        n_ifd += 1;
    }
    if n_ifd == 0 {
        return Err(corrupt(path, "no image directory (IFD offset 0)".into()));
    }
    Ok(n_ifd)
}
