//! Output files of a command: written atomically, appearing together, never clobbering what
//! they should write into.
//!
//! A command creates one [`OutputBatch`] and passes it down to every function that writes a file
//! (reports, CSVs, plots); at the end it calls [`OutputBatch::commit`] (all files appear) or drops
//! the batch (none does: a run that fails after writing some plots leaves neither them nor a
//! report next to an older run's files).
//!
//! - Regular files (and new ones) are written to a temporary file with a unique name in the
//!   target's folder (`tempfile`, named `.<name>.pwc-tmp-<pid>-<random>[.png|.svg]`: the PNG
//!   encoder picks the format from the extension), flushed to disk and renamed over the target
//!   at the commit ("persist"), so no reader ever sees a half-written file.
//! - A symlink to a regular file is followed: the file it points to is replaced, the link stays.
//! - A target that exists and is not a regular file (a FIFO, a device such as `/dev/null`, a
//!   symlink to one, or the `/dev/stdout`, `/dev/fd/N`, `/proc/...` aliases of open descriptors)
//!   is written through: opened and written into, never replaced. `-` is stdout.
//! - The commit holds an advisory lock on each target folder (the folder itself on Unix, a
//!   `.pwc.lock` file elsewhere), so two runs into one `--out` commit one after the other: the
//!   folder always holds one run's complete files (the last to commit wins), and their unique
//!   temporaries never collide. `report.json` is renamed last (an older one removed first).
//! - Temporaries of a run killed by SIGINT, SIGTERM or SIGHUP are removed by the handler that
//!   [`install_signal_cleanup`] sets; those of a run killed harder (SIGKILL, power loss) are
//!   removed by the next commit into the same folder (their process no longer runs). This
//!   registry of live temporaries is the one process-wide state here: a signal handler cannot
//!   reach the batches on the stack.
//!
//! CSV layouts (all written through the `csv` crate, so names with commas or quotes stay one
//! cell): `trajectory.csv` has `t,<states>,<controls>` (time in s, state and control units of
//! the model) on a time grid of at most [`MAX_GRID_ROWS`] + 1 rows plus the knots that fit;
//! `pwc.csv` and `reference.csv` are zero-order-hold signals in the format of
//! [`crate::signal::Signal::to_csv`].
//!
//! Files: `temporaries` (names, registry, signal cleanup, stale ones), `targets` (where bytes
//! go, folder locks, writes through), `tables` (CSV bytes, time grid); the batch is here.

mod tables;
mod targets;
mod temporaries;

pub use tables::{csv_table, time_grid, trajectory_csv, MAX_GRID_ROWS};
pub use targets::folder_of;
pub use temporaries::{install_signal_cleanup, remove_stale_temporaries};

use crate::error::{Error, Result};
use std::collections::BTreeSet;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use targets::{destination, write_through, FolderLock};
use temporaries::{filled, live, Temporary};

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// What a staged file becomes at the commit.
enum Content {
    /// A temporary renamed over the target.
    Replace(Temporary),
    /// Bytes written into the existing target (or stdout for `-`).
    Through(Vec<u8>),
}

struct Staged {
    /// What the user named (messages).
    target: PathBuf,
    /// Where the bytes go: the target, or the regular file a symlink points to.
    dest: PathBuf,
    content: Content,
}

/// The output files of one command (see the module doc): staged by the `write*` methods,
/// made visible by [`OutputBatch::commit`], removed if the batch is dropped uncommitted.
#[derive(Default)]
pub struct OutputBatch {
    staged: Vec<Staged>,
    /// The files the command reads that no output may replace ([`OutputBatch::protect`]),
    /// canonical.
    inputs: Vec<PathBuf>,
    /// The folders [`OutputBatch::ensure_dir`] created, deepest first: removed again (if
    /// empty) when the batch is dropped uncommitted.
    created: Vec<PathBuf>,
}

impl Drop for OutputBatch {
    fn drop(&mut self) {
        // The temporaries first (they are in those folders), then the folders left empty: a
        // failed run leaves no `--out` folder behind that it made itself.
        self.staged.clear();
        for d in std::mem::take(&mut self.created) {
            let _ = std::fs::remove_dir(d);
        }
    }
}

impl OutputBatch {
    /// An empty batch.
    pub fn new() -> OutputBatch {
        OutputBatch::default()
    }

    /// Creates the output folder `dir` (and its missing parents) for files to be staged in;
    /// those it created are removed again if the batch is not committed.
    pub fn ensure_dir(&mut self, dir: &Path) -> Result<()> {
        let missing: Vec<PathBuf> = (dir.ancestors())
            .take_while(|a| !a.as_os_str().is_empty() && !a.exists())
            .map(Path::to_path_buf)
            .collect();
        ensure_dir(dir)?;
        self.created.extend(missing);
        Ok(())
    }

    /// Refuses, from now on, any output that would replace `input` (a file the command reads:
    /// the problem file, a control CSV), however it is named (a link, a relative path). A path
    /// that does not exist protects nothing.
    pub fn protect(&mut self, input: &Path) {
        if let Ok(real) = std::fs::canonicalize(input) {
            self.inputs.push(real);
        }
    }

    /// Refuses now, before any work, a `target` that is one of the protected inputs (the
    /// staging refuses it again, whatever it would hold).
    pub fn check_target(&self, target: &Path) -> Result<()> {
        match destination(target) {
            Ok((dest, false)) => self.check_not_input(target, &dest, None),
            _ => Ok(()),
        }
    }

    /// An error if `dest` is one of the protected inputs, unless `bytes` are what it holds
    /// already (a `pwc simulate --control out/pwc.csv --out out/` writes the control it read).
    fn check_not_input(&self, target: &Path, dest: &Path, bytes: Option<&[u8]>) -> Result<()> {
        let Ok(real) = std::fs::canonicalize(dest) else {
            return Ok(());
        };
        let unchanged = || bytes.is_some_and(|b| std::fs::read(&real).is_ok_and(|old| old == b));
        match self.inputs.iter().find(|i| **i == real) {
            Some(_) if unchanged() => Ok(()),
            Some(i) => Err(Error::input(
                target.display().to_string(),
                format!(
                    "is the input file {}: writing there would replace it; give the output another name or folder",
                    i.display()
                ),
            )),
            None => Ok(()),
        }
    }

    /// The targets staged so far, in order.
    pub fn targets(&self) -> Vec<&Path> {
        self.staged.iter().map(|s| s.target.as_path()).collect()
    }

    /// Stages `bytes` for `target` (replacing an earlier staging of the same target).
    pub fn write(&mut self, target: &Path, bytes: &[u8]) -> Result<()> {
        self.write_with(target, Some(bytes), |tmp| {
            let mut f = File::create(tmp)?;
            f.write_all(bytes)?;
            Ok(())
        })
        .or_else(|e| match e {
            WriteError::Through => self.stage_through(target, bytes.to_vec()),
            WriteError::Failed(e) => Err(e),
        })
    }

    /// Stages a JSON value (pretty, with a final newline) for `target` (`-` = stdout).
    pub fn write_json(&mut self, target: &Path, value: &serde_json::Value) -> Result<()> {
        let mut text = serde_json::to_string_pretty(value).map_err(|e| io_err(target, e))?;
        text.push('\n');
        self.write(target, text.as_bytes())
    }

    /// Stages a file that `draw` writes itself into the temporary path it is given (the PNG
    /// encoder); when the target must be written through, `draw` writes a temporary that is
    /// then copied into it.
    pub fn write_file(
        &mut self,
        target: &Path,
        draw: impl FnOnce(&Path) -> std::result::Result<(), String>,
    ) -> Result<()> {
        let mut draw = Some(draw);
        let r = self.write_with(target, None, |tmp| {
            (draw.take().expect("called once"))(tmp).map_err(std::io::Error::other)
        });
        match r {
            Ok(()) => Ok(()),
            Err(WriteError::Failed(e)) => Err(e),
            Err(WriteError::Through) => {
                // Drawn into a private temporary in the system's temporary folder, then copied.
                let dest = std::env::temp_dir().join(target.file_name().unwrap_or_default());
                let bytes = filled(&dest, target, |tmp| {
                    (draw.take().expect("called once"))(tmp).map_err(std::io::Error::other)?;
                    std::fs::read(tmp)
                })?
                .1;
                self.stage_through(target, bytes)
            }
        }
    }

    fn write_with(
        &mut self,
        target: &Path,
        bytes: Option<&[u8]>,
        fill: impl FnOnce(&Path) -> std::io::Result<()>,
    ) -> std::result::Result<(), WriteError> {
        let (dest, through) = destination(target)?;
        if through {
            return Err(WriteError::Through);
        }
        self.check_not_input(target, &dest, bytes)?;
        let (tmp, ()) = filled(&dest, target, |tmp| {
            fill(tmp)?;
            File::open(tmp)?.sync_all()
        })?;
        self.stage(Staged {
            target: target.to_path_buf(),
            dest,
            content: Content::Replace(tmp),
        });
        Ok(())
    }

    fn stage_through(&mut self, target: &Path, bytes: Vec<u8>) -> Result<()> {
        let (dest, _) = destination(target)?;
        self.stage(Staged {
            target: target.to_path_buf(),
            dest,
            content: Content::Through(bytes),
        });
        Ok(())
    }

    fn stage(&mut self, s: Staged) {
        self.staged.retain(|o| o.dest != s.dest);
        self.staged.push(s);
    }

    /// Makes every staged file visible: first the write-through targets are written (they
    /// cannot be rolled back, so a failing one, such as a full device, leaves no file of this
    /// run); then, under the folders' locks, stale temporaries of earlier runs are removed, the
    /// temporaries renamed over their targets (`report.json` last, an older one removed first,
    /// so a commit failing half-way leaves no report beside files of another run) and the
    /// folders synced.
    pub fn commit(mut self) -> Result<()> {
        let is_report = |p: &Path| p.file_name().is_some_and(|n| n == "report.json");
        let staged = std::mem::take(&mut self.staged);
        let (mut replace, through): (Vec<Staged>, Vec<Staged>) = staged
            .into_iter()
            .partition(|s| matches!(s.content, Content::Replace(_)));
        for s in &through {
            if let Content::Through(bytes) = &s.content {
                write_through(&s.dest, &s.target, bytes)?;
            }
        }
        replace.sort_by_key(|s| is_report(&s.dest));
        let folders: BTreeSet<PathBuf> = replace.iter().map(|s| folder_of(&s.dest)).collect();
        // Sorted, so two runs never wait for each other's second folder (no deadlock).
        let _locks = folders
            .iter()
            .map(|d| FolderLock::acquire(d))
            .collect::<Result<Vec<_>>>()?;
        for d in &folders {
            remove_stale_temporaries(d);
        }
        {
            // Holding the registry: a signal arriving now waits until the renames are done.
            let mut files = live();
            for s in replace.iter().filter(|s| is_report(&s.dest)) {
                let _ = std::fs::remove_file(&s.dest);
            }
            for mut s in replace {
                let Content::Replace(ref mut tmp) = s.content else {
                    unreachable!("partitioned above")
                };
                let p = tmp.0.take().expect("not persisted yet");
                files.remove(&p.to_path_buf());
                if let Err(e) = p.persist(&s.dest) {
                    // The rest are dropped after the registry is released (their Drop needs it).
                    drop(files);
                    return Err(io_err(&s.target, e.error));
                }
            }
        }
        for d in &folders {
            if let Ok(f) = File::open(d) {
                let _ = f.sync_all();
            }
        }
        self.created.clear();
        Ok(())
    }

    /// Removes every staged temporary; nothing appears (the same as dropping the batch).
    pub fn abort(self) {}
}

/// Why a staging did not produce a temporary.
enum WriteError {
    /// The target must be written through.
    Through,
    Failed(Error),
}

impl From<Error> for WriteError {
    fn from(e: Error) -> Self {
        WriteError::Failed(e)
    }
}

/// Creates an output folder (and its parents).
pub fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| io_err(dir, format!("cannot create the output folder: {e}")))
}

#[cfg(test)]
mod tests {
    use super::temporaries::{is_stale, TMP_MARK};
    use super::*;

    fn scratch(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("pwc-out-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        ensure_dir(&dir).unwrap();
        dir
    }

    fn no_temporaries(dir: &Path) -> bool {
        std::fs::read_dir(dir)
            .unwrap()
            .all(|e| !e.unwrap().file_name().to_string_lossy().contains(TMP_MARK))
    }

    #[test]
    fn batch_appears_together_and_leaves_no_tmp() {
        let dir = scratch("batch");
        let p = dir.join("a.json");
        let mut b = OutputBatch::new();
        b.write(&p, b"one").unwrap();
        b.write(&dir.join("report.json"), b"{}").unwrap();
        assert!(!p.exists(), "nothing appears before the commit");
        b.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "one");
        let mut b = OutputBatch::new();
        b.write(&p, b"two").unwrap();
        b.write(&p, b"three").unwrap();
        assert_eq!(b.targets().len(), 1);
        b.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "three");
        // An aborted batch leaves the old file and no temporary.
        let mut b = OutputBatch::new();
        b.write(&p, b"four").unwrap();
        assert!(!no_temporaries(&dir));
        b.abort();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "three");
        assert!(no_temporaries(&dir));
        // The registry is the process's: other tests may have live temporaries of their own.
        assert!(!live().iter().any(|t| t.starts_with(&dir)));
        assert!(OutputBatch::new()
            .write(&dir.join("no/such/dir/f"), b"x")
            .is_err());
        assert!(OutputBatch::new().write(&dir, b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[cfg(unix)]
    #[test]
    fn links_are_followed_and_devices_written_through() {
        let dir = scratch("links");
        let real = dir.join("real.json");
        std::fs::write(&real, "old").unwrap();
        let link = dir.join("link.json");
        std::os::unix::fs::symlink(&real, &link).unwrap();
        let mut b = OutputBatch::new();
        b.write(&link, b"new").unwrap();
        // A link into /dev is written through (here /dev/null, whatever it is on this machine:
        // the test must not depend on it, nor ever replace it).
        let dev = dir.join("dev.json");
        std::os::unix::fs::symlink("/dev/null", &dev).unwrap();
        b.write(&dev, b"into the void").unwrap();
        assert!(destination(&dev).unwrap().1);
        assert!(destination(Path::new("/dev/stdout")).unwrap().1);
        b.commit().unwrap();
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert!(std::fs::symlink_metadata(&dev)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_eq!(std::fs::read_to_string(&real).unwrap(), "new");
        assert!(no_temporaries(&dir));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn stale_temporaries_are_recognised() {
        let me = std::process::id();
        assert!(!is_stale(&format!(".a.csv{TMP_MARK}{me}-xyz"), None));
        assert!(!is_stale("a.csv", None));
        assert!(
            !is_stale(&format!("a.csv{TMP_MARK}1-xyz"), None),
            "not hidden"
        );
        if Path::new("/proc/self").exists() {
            // No process has pid 4294967295.
            assert!(is_stale(
                &format!(".a.csv{TMP_MARK}4294967295-xyz.png"),
                None
            ));
            let dir = scratch("stale");
            let f = dir.join(format!(".r.json{TMP_MARK}4294967295-abc"));
            std::fs::write(&f, "half").unwrap();
            let mut b = OutputBatch::new();
            b.write(&dir.join("r.json"), b"{}").unwrap();
            b.commit().unwrap();
            assert!(!f.exists() && no_temporaries(&dir));
            std::fs::remove_dir_all(&dir).unwrap();
        }
    }
}
