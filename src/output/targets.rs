//! Where a target's bytes go (the target, the file a link points to, or written through into a
//! device, FIFO or stdout), the folder locks of a commit, and the writes through.

use super::io_err;
use crate::error::{Error, Result};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Where the bytes for `target` go and whether they are written through (see the module doc).
pub(super) fn destination(target: &Path) -> Result<(PathBuf, bool)> {
    if target == Path::new("-") {
        return Ok((target.to_path_buf(), true));
    }
    // Nothing under /dev or /proc is ever replaced, whatever it looks like.
    let system = |p: &Path| p.starts_with("/dev") || p.starts_with("/proc");
    if system(target) {
        return Ok((target.to_path_buf(), true));
    }
    match std::fs::symlink_metadata(target) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok((target.to_path_buf(), false)),
        Err(e) => Err(io_err(target, e)),
        Ok(m) if m.is_file() => Ok((target.to_path_buf(), false)),
        Ok(m) if m.is_dir() => Err(Error::input(
            target.display().to_string(),
            "is a folder: give a file name",
        )),
        Ok(m) if m.file_type().is_symlink() => match std::fs::metadata(target) {
            Ok(t) if t.is_dir() => Err(Error::input(
                target.display().to_string(),
                "is a link to a folder: give a file name",
            )),
            Ok(t) if t.is_file() => match std::fs::canonicalize(target) {
                Ok(real) if !system(&real) => Ok((real, false)),
                _ => Ok((target.to_path_buf(), true)),
            },
            // A FIFO, a device, a descriptor alias or a dangling link: written through.
            _ => Ok((target.to_path_buf(), true)),
        },
        Ok(_) => Ok((target.to_path_buf(), true)),
    }
}

/// The folder holding `path` ("." for a bare file name).
pub(super) fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// An advisory exclusive lock on a folder, released when dropped.
pub(super) struct FolderLock(#[allow(dead_code)] File);

impl FolderLock {
    pub(super) fn acquire(dir: &Path) -> Result<FolderLock> {
        #[cfg(unix)]
        let f = File::open(dir);
        #[cfg(not(unix))]
        let f = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(dir.join(".pwc.lock"));
        let f = f.map_err(|e| io_err(dir, format!("cannot lock the output folder: {e}")))?;
        f.lock()
            .map_err(|e| io_err(dir, format!("cannot lock the output folder: {e}")))?;
        Ok(FolderLock(f))
    }
}

/// Writes `bytes` into `dest` (an existing FIFO, device, ... or stdout for `-`). A reader that
/// went away (a closed pipe) is not an error: nobody is left to read the rest.
pub(super) fn write_through(dest: &Path, target: &Path, bytes: &[u8]) -> Result<()> {
    let r = if dest == Path::new("-") {
        let mut out = std::io::stdout().lock();
        out.write_all(bytes).and_then(|_| out.flush())
    } else {
        std::fs::OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(dest)
            .and_then(|mut f| f.write_all(bytes).and_then(|_| f.flush()))
    };
    match r {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(io_err(
            if target == Path::new("-") {
                Path::new("<stdout>")
            } else {
                target
            },
            e,
        )),
        Ok(()) => Ok(()),
    }
}
