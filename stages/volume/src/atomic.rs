//! Atomic file output: write to a temporary file in the destination folder, fsync, rename.
//!
//! A rename within one folder is atomic on POSIX file systems, so readers see either the old
//! file or the complete new one, never a half-written one. If writing fails (or the process
//! is interrupted before the rename), the destination is untouched; on error the temporary
//! file is removed. Temporary names are `.NAME.<pid>.<n>.tmp` (ignored by git via `*.tmp`).
//!
//! Every bbm output (volumes, JSON reports, STL, VTU, CSV) goes through this module.

use crate::VolumeError;
use serde::Serialize;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// A temporary file that becomes `path` on [`AtomicFile::commit`], and is deleted if dropped
/// uncommitted.
pub struct AtomicFile {
    dest: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Create the temporary file beside `path` (the folder must exist).
    pub fn create(path: &Path) -> Result<AtomicFile, VolumeError> {
        let name = path
            .file_name()
            .ok_or_else(|| VolumeError::Write {
                path: path.to_path_buf(),
                detail: "output path has no file name".into(),
            })?
            .to_string_lossy()
            .into_owned();
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let tmp = dir.join(format!(".{name}.{}.{n}.tmp", std::process::id()));
        // Errors name the destination (the temporary name means nothing to the user).
        let file = File::create(&tmp).map_err(|e| VolumeError::io(path, e))?;
        Ok(AtomicFile { dest: path.to_path_buf(), tmp, file: Some(BufWriter::with_capacity(1 << 20, file)) })
    }

    /// The buffered temporary file (Write + Seek).
    pub fn writer(&mut self) -> &mut BufWriter<File> {
        self.file.as_mut().expect("AtomicFile used after commit")
    }

    /// The final destination.
    pub fn dest(&self) -> &Path {
        &self.dest
    }

    /// Flush, fsync and rename onto the destination (then fsync the folder, best effort).
    pub fn commit(mut self) -> Result<(), VolumeError> {
        let w = self.file.take().expect("AtomicFile committed twice");
        let file = w.into_inner().map_err(|e| VolumeError::io(&self.dest, e.into_error()))?;
        file.sync_all().map_err(|e| VolumeError::io(&self.dest, e))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.dest).map_err(|e| VolumeError::io(&self.dest, e))?;
        if let Some(dir) = self.dest.parent() {
            let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        // Nothing left to clean up.
        self.tmp = PathBuf::new();
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if !self.tmp.as_os_str().is_empty() {
            self.file.take();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Write `path` atomically with the bytes `f` produces. If `f` fails, `path` is not touched
/// and no temporary file remains.
///
/// ```no_run
/// use std::io::Write;
/// bbm_volume::atomic::write_file_atomic("out/report.txt".as_ref(), |w| writeln!(w, "done"))?;
/// # Ok::<(), bbm_volume::VolumeError>(())
/// ```
pub fn write_file_atomic<F>(path: &Path, f: F) -> Result<(), VolumeError>
where
    F: FnOnce(&mut dyn Write) -> std::io::Result<()>,
{
    let mut af = AtomicFile::create(path)?;
    f(af.writer()).map_err(|e| VolumeError::Write { path: path.to_path_buf(), detail: e.to_string() })?;
    af.commit()
}

/// Write `value` as pretty JSON (with a final newline) to `path`, atomically.
pub fn write_json_atomic<T: Serialize + ?Sized>(path: &Path, value: &T) -> Result<(), VolumeError> {
    write_file_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value).map_err(std::io::Error::other)?;
        w.write_all(b"\n")
    })
}

/// Write `bytes` to `path`, atomically.
pub fn write_bytes_atomic(path: &Path, bytes: &[u8]) -> Result<(), VolumeError> {
    write_file_atomic(path, |w| w.write_all(bytes))
}
