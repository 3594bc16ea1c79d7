//! Output files, written atomically.
//!
//! Every file is written as `name.tmp` (for PNGs `name.tmp.png`, whose encoder picks the format
//! from the extension) in the same folder, flushed to disk (fsync) and renamed over `name`, so a
//! run that fails or is interrupted never leaves a half-written output. The CLI also writes its
//! outputs only after the whole computation has succeeded.
//!
//! CSV layouts: `trajectory.csv` has `t,<states>,<controls>` (time in s, state and control units of
//! the model) on a time grid; `pwc.csv` and `reference.csv` are zero-order-hold signals in the
//! format of [`crate::signal::Signal::to_csv`].

use crate::error::{Error, Result};
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// The temporary sibling of `path` used while writing it.
pub fn tmp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = match path.extension().and_then(|e| e.to_str()) {
        Some(ext @ ("png" | "svg")) => {
            format!("{}.tmp.{ext}", name.trim_end_matches(&format!(".{ext}")))
        }
        _ => format!("{name}.tmp"),
    };
    path.with_file_name(tmp)
}

/// Flushes `tmp` to disk and renames it over `path` (removing `tmp` if that fails).
pub fn commit_tmp(tmp: &Path, path: &Path) -> Result<()> {
    if let Some(batch) = BATCH.lock().unwrap_or_else(|e| e.into_inner()).as_mut() {
        // Inside a batch the rename waits for commit_batch (all files appear together).
        if let Err(e) = File::open(tmp).and_then(|f| f.sync_all()) {
            let _ = std::fs::remove_file(tmp);
            return Err(io_err(path, e));
        }
        batch.retain(|(_, p)| p != path);
        batch.push((tmp.to_path_buf(), path.to_path_buf()));
        return Ok(());
    }
    let r = (|| -> std::io::Result<()> {
        File::open(tmp)?.sync_all()?;
        std::fs::rename(tmp, path)
    })();
    if let Err(e) = r {
        let _ = std::fs::remove_file(tmp);
        return Err(io_err(path, e));
    }
    // Make the rename itself durable where the platform allows it.
    if let Some(dir) = path.parent() {
        if let Ok(d) = File::open(if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        }) {
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// Writes `bytes` to `path` atomically (tmp file in the same folder, fsync, rename).
/// Files written (as temporaries) while a batch is open, renamed into place by
/// [`commit_batch`]: a command's outputs appear together or not at all (a run that fails after
/// writing some plots leaves neither them nor a report next to an older run's files).
static BATCH: std::sync::Mutex<Option<Vec<(PathBuf, PathBuf)>>> = std::sync::Mutex::new(None);

/// Opens a batch (see [`BATCH`]); files written from now on wait for [`commit_batch`].
pub fn begin_batch() {
    *BATCH.lock().unwrap_or_else(|e| e.into_inner()) = Some(vec![]);
}

/// Renames every file of the batch into place, any `report.json` last, and closes the batch.
pub fn commit_batch() -> Result<()> {
    let mut files = BATCH
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
        .unwrap_or_default();
    let is_report = |p: &Path| p.file_name().is_some_and(|n| n == "report.json");
    files.sort_by_key(|(_, p)| is_report(p));
    // An older report goes first, so a commit that fails half-way leaves no report beside files
    // of another run.
    for (_, p) in files.iter().filter(|(_, p)| is_report(p)) {
        let _ = std::fs::remove_file(p);
    }
    for (i, (tmp, path)) in files.iter().enumerate() {
        if let Err(e) = std::fs::rename(tmp, path) {
            for (t, _) in &files[i..] {
                let _ = std::fs::remove_file(t);
            }
            return Err(io_err(path, e));
        }
    }
    Ok(())
}

/// Deletes the batch's temporaries (nothing appears) and closes it.
pub fn abort_batch() {
    for (tmp, _) in BATCH
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .take()
        .unwrap_or_default()
    {
        let _ = std::fs::remove_file(tmp);
    }
}

pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = tmp_path(path);
    let r = (|| -> std::io::Result<()> {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()
    })();
    if let Err(e) = r {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_err(path, e));
    }
    commit_tmp(&tmp, path)
}

/// Writes a JSON value (pretty, with a final newline) to `target`: a path (atomically) or `-`
/// for stdout.
pub fn write_json(target: &Path, value: &serde_json::Value) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value).map_err(|e| io_err(target, e))?;
    text.push('\n');
    if target == Path::new("-") {
        let mut out = std::io::stdout().lock();
        out.write_all(text.as_bytes())
            .and_then(|_| out.flush())
            .map_err(|e| io_err(Path::new("<stdout>"), e))
    } else {
        write_atomic(target, text.as_bytes())
    }
}

/// Creates an output folder (and its parents).
pub fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .map_err(|e| io_err(dir, format!("cannot create the output folder: {e}")))
}

/// CSV text `t,<state names>,<control names>`, one row per time.
pub fn trajectory_csv(
    times: &[f64],
    state_names: &[String],
    states: &[Vec<f64>],
    control_names: &[String],
    controls: &[Vec<f64>],
) -> String {
    let mut s = String::from("t");
    for n in state_names.iter().chain(control_names) {
        s.push(',');
        s.push_str(n);
    }
    s.push('\n');
    for (k, t) in times.iter().enumerate() {
        s.push_str(&format!("{t:?}"));
        for v in states[k].iter().chain(&controls[k]) {
            s.push_str(&format!(",{v:?}"));
        }
        s.push('\n');
    }
    s
}

/// `n + 1` equally spaced times on [0, horizon] plus every knot in `knots` (so steps show sharply),
/// sorted and without duplicates.
pub fn time_grid(horizon: f64, n: usize, knots: &[f64]) -> Vec<f64> {
    let mut t: Vec<f64> = (0..=n).map(|k| horizon * k as f64 / n as f64).collect();
    t.extend(knots.iter().copied().filter(|&x| x > 0.0 && x < horizon));
    t.sort_by(|a, b| a.partial_cmp(b).unwrap());
    t.dedup_by(|a, b| (*a - *b).abs() <= 1e-12 * horizon.max(1.0));
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_tmp() {
        let dir = std::env::temp_dir().join(format!("pwc-out-{}", std::process::id()));
        ensure_dir(&dir).unwrap();
        let p = dir.join("a.json");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "two");
        assert!(!tmp_path(&p).exists());
        assert_eq!(tmp_path(&dir.join("x.png")), dir.join("x.tmp.png"));
        assert!(write_atomic(&dir.join("no/such/dir/f"), b"x").is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn grid_has_knots() {
        let g = time_grid(1.0, 4, &[0.3, 0.5]);
        assert_eq!(g, vec![0.0, 0.25, 0.3, 0.5, 0.75, 1.0]);
    }
}
