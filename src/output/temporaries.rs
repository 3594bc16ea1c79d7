//! pwc's temporaries: their names, the process-wide registry of those on disk (emptied by the
//! signal handler), their creation and filling, and the removal of stale ones of killed runs.

use super::io_err;
use super::targets::folder_of;
use crate::error::{Error, Result};
use std::collections::BTreeSet;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The marker in the names of pwc's temporaries (see the module doc).
pub(super) const TMP_MARK: &str = ".pwc-tmp-";

/// Temporaries on disk right now (see the module doc: the signal handler removes them).
static LIVE: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());

pub(super) fn live() -> std::sync::MutexGuard<'static, BTreeSet<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// Installs a handler for SIGINT, SIGTERM and SIGHUP (Ctrl-C and friends on Windows) that
/// removes every temporary of this process and exits with 130. A commit in progress finishes
/// first (it holds the registry), so an interrupted run leaves either its complete outputs or
/// none. Call once, from the binary.
pub fn install_signal_cleanup() {
    let _ = ctrlc::set_handler(|| {
        let mut files = live();
        for f in files.iter() {
            let _ = std::fs::remove_file(f);
        }
        files.clear();
        let _ = std::io::stderr().write_all(b"pwc: interrupted, no output written\n");
        std::process::exit(130);
    });
}

/// A temporary file on disk, in the registry while it exists; deleted when dropped.
pub(super) struct Temporary(pub(super) Option<tempfile::TempPath>);

impl Temporary {
    pub(super) fn path(&self) -> &Path {
        self.0
            .as_deref()
            .expect("a temporary that was not persisted")
    }
}

impl Drop for Temporary {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            live().remove(&p.to_path_buf());
            // Dropping the TempPath deletes the file.
        }
    }
}

/// A new temporary for `dest` in its folder (see the module doc for the name), entered in the
/// registry `files` (held by the caller).
fn temporary_for(files: &mut BTreeSet<PathBuf>, dest: &Path, target: &Path) -> Result<Temporary> {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let suffix = match dest.extension().and_then(|e| e.to_str()) {
        Some(ext @ ("png" | "svg")) => format!(".{ext}"),
        _ => String::new(),
    };
    let prefix = format!(".{name}{TMP_MARK}{}-", std::process::id());
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(&suffix);
    // Outputs get the permissions of a file the user creates (0666 less the umask), not the
    // private 0600 of a temporary.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let folder = folder_of(dest);
    if !folder.is_dir() {
        let what = if folder.exists() {
            "is not a folder"
        } else {
            "does not exist"
        };
        return Err(Error::input(
            target.display().to_string(),
            format!(
                "its folder {} {what}: create it first, or give a path in a folder that exists",
                folder.display()
            ),
        ));
    }
    let f = builder.tempfile_in(&folder).map_err(|e| {
        // The temporary's name says nothing to the user: the target and the reason.
        io_err(target, std::io::Error::new(e.kind(), e.kind().to_string()))
    })?;
    let p = f.into_temp_path();
    files.insert(p.to_path_buf());
    Ok(Temporary(Some(p)))
}

/// A new temporary for `dest` filled by `fill`, which gets its path. The registry is held
/// meanwhile, so a signal arriving during the write waits for it and then removes the file
/// (without that, a writer opening the path again could re-create it after the removal).
pub(super) fn filled<T>(
    dest: &Path,
    target: &Path,
    fill: impl FnOnce(&Path) -> std::io::Result<T>,
) -> Result<(Temporary, T)> {
    let mut files = live();
    let tmp = temporary_for(&mut files, dest, target)?;
    let r = fill(tmp.path());
    // Released before `tmp` can be dropped (its Drop takes the registry).
    drop(files);
    let v = r.map_err(|e| io_err(target, e))?;
    Ok((tmp, v))
}

/// True if `name` is a temporary of a pwc process that no longer runs (Linux: no `/proc/<pid>`;
/// elsewhere: older than a day).
pub(super) fn is_stale(name: &str, modified: Option<std::time::SystemTime>) -> bool {
    let Some(rest) = name.split(TMP_MARK).nth(1) else {
        return false;
    };
    if !name.starts_with('.') {
        return false;
    }
    let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
        return false;
    };
    if pid == std::process::id() {
        return false;
    }
    if Path::new("/proc/self").exists() {
        return !Path::new(&format!("/proc/{pid}")).exists();
    }
    modified
        .and_then(|m| m.elapsed().ok())
        .is_some_and(|age| age > std::time::Duration::from_secs(24 * 3600))
}

/// Removes the stale temporaries of earlier pwc runs in `dir` (see `is_stale`).
pub fn remove_stale_temporaries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.contains(TMP_MARK)
            && is_stale(&name, e.metadata().ok().and_then(|m| m.modified().ok()))
        {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
