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

use crate::error::{Error, Result};
use std::collections::BTreeSet;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The marker in the names of pwc's temporaries (see the module doc).
const TMP_MARK: &str = ".pwc-tmp-";

/// Temporaries on disk right now (see the module doc: the signal handler removes them).
static LIVE: Mutex<BTreeSet<PathBuf>> = Mutex::new(BTreeSet::new());

fn live() -> std::sync::MutexGuard<'static, BTreeSet<PathBuf>> {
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
struct Temporary(Option<tempfile::TempPath>);

impl Temporary {
    fn path(&self) -> &Path {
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

/// Where the bytes for `target` go and whether they are written through (see the module doc).
fn destination(target: &Path) -> Result<(PathBuf, bool)> {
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
fn folder_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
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
    let f = builder
        .tempfile_in(folder_of(dest))
        .map_err(|e| io_err(target, e))?;
    let p = f.into_temp_path();
    files.insert(p.to_path_buf());
    Ok(Temporary(Some(p)))
}

/// A new temporary for `dest` filled by `fill`, which gets its path. The registry is held
/// meanwhile, so a signal arriving during the write waits for it and then removes the file
/// (without that, a writer opening the path again could re-create it after the removal).
fn filled<T>(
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
fn is_stale(name: &str, modified: Option<std::time::SystemTime>) -> bool {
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

/// An advisory exclusive lock on a folder, released when dropped.
struct FolderLock(#[allow(dead_code)] File);

impl FolderLock {
    fn acquire(dir: &Path) -> Result<FolderLock> {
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
fn write_through(dest: &Path, target: &Path, bytes: &[u8]) -> Result<()> {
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

/// The output files of one command (see the module doc): staged by the `write*` methods,
/// made visible by [`OutputBatch::commit`], removed if the batch is dropped uncommitted.
#[derive(Default)]
pub struct OutputBatch {
    staged: Vec<Staged>,
}

impl OutputBatch {
    /// An empty batch.
    pub fn new() -> OutputBatch {
        OutputBatch::default()
    }

    /// The targets staged so far, in order.
    pub fn targets(&self) -> Vec<&Path> {
        self.staged.iter().map(|s| s.target.as_path()).collect()
    }

    /// Stages `bytes` for `target` (replacing an earlier staging of the same target).
    pub fn write(&mut self, target: &Path, bytes: &[u8]) -> Result<()> {
        self.write_with(target, |tmp| {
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
        let r = self.write_with(target, |tmp| {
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
        fill: impl FnOnce(&Path) -> std::io::Result<()>,
    ) -> std::result::Result<(), WriteError> {
        let (dest, through) = destination(target)?;
        if through {
            return Err(WriteError::Through);
        }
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

/// CSV bytes of a table: a header and rows of cells (through the `csv` crate: cells with
/// commas, quotes or line breaks are quoted).
pub fn csv_table<R, C>(header: &[String], rows: R) -> Vec<u8>
where
    R: IntoIterator<Item = C>,
    C: IntoIterator,
    C::Item: AsRef<[u8]>,
{
    let mut w = csv::WriterBuilder::new()
        .flexible(false)
        .from_writer(vec![]);
    // Writing into memory cannot fail, and every row has the header's length by construction.
    w.write_record(header).expect("CSV into memory");
    for r in rows {
        w.write_record(r).expect("CSV into memory");
    }
    w.into_inner().expect("CSV into memory")
}

/// CSV bytes `t,<state names>,<control names>`, one row per time (numbers in the shortest form
/// that reads back exactly).
pub fn trajectory_csv(
    times: &[f64],
    state_names: &[String],
    states: &[Vec<f64>],
    control_names: &[String],
    controls: &[Vec<f64>],
) -> Vec<u8> {
    let header: Vec<String> = std::iter::once("t".to_string())
        .chain(state_names.iter().cloned())
        .chain(control_names.iter().cloned())
        .collect();
    csv_table(
        &header,
        times.iter().enumerate().map(|(k, t)| {
            std::iter::once(t)
                .chain(&states[k])
                .chain(&controls[k])
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
        }),
    )
}

/// The most knots a trajectory grid shows sharply, and the number of its uniform steps beyond
/// that: a 2-million-piece reference gives a trajectory.csv and plots of about 10 000 rows, not
/// millions.
pub const MAX_GRID_ROWS: usize = 10_000;

/// `n + 1` equally spaced times on [0, horizon] plus every knot in `knots` (so steps show
/// sharply), sorted and without duplicates. With more than [`MAX_GRID_ROWS`] knots inside, the
/// grid is thinned: [`MAX_GRID_ROWS`] uniform steps and no knots.
pub fn time_grid(horizon: f64, n: usize, knots: &[f64]) -> Vec<f64> {
    let inside = knots.iter().filter(|&&x| x > 0.0 && x < horizon).count();
    let n = if inside > MAX_GRID_ROWS {
        MAX_GRID_ROWS
    } else {
        n.max(1)
    };
    let mut t: Vec<f64> = (0..=n).map(|k| horizon * k as f64 / n as f64).collect();
    if inside <= MAX_GRID_ROWS {
        t.extend(knots.iter().copied().filter(|&x| x > 0.0 && x < horizon));
    }
    t.sort_by(|a, b| a.total_cmp(b));
    t.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * horizon);
    t
}

#[cfg(test)]
mod tests {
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

    #[test]
    fn csv_quotes_and_round_trips() {
        let t = trajectory_csv(
            &[0.0, 0.1],
            &["x,1".into()],
            &[vec![1e-300], vec![2.5]],
            &["u".into()],
            &[vec![-1.0], vec![1.0 / 3.0]],
        );
        let text = String::from_utf8(t).unwrap();
        assert_eq!(
            text,
            "t,\"x,1\",u\n0.0,1e-300,-1.0\n0.1,2.5,0.3333333333333333\n"
        );
    }

    #[test]
    fn grid_has_knots_and_is_bounded() {
        let g = time_grid(1.0, 4, &[0.3, 0.5]);
        assert_eq!(g, vec![0.0, 0.25, 0.3, 0.5, 0.75, 1.0]);
        let many: Vec<f64> = (1..2_000_000).map(|k| k as f64 * 1e-6).collect();
        let g = time_grid(2.0, 500, &many);
        assert_eq!(g.len(), MAX_GRID_ROWS + 1);
        assert_eq!((g[0], *g.last().unwrap()), (0.0, 2.0));
        // A horizon below the merge tolerance still has its two ends.
        assert_eq!(time_grid(1e-13, 4, &[]).len(), 5);
    }
}
