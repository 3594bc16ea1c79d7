//! Helpers shared by the command-line test files: the binary, the examples folder, scratch
//! folders, running pwc, reading its stderr and its JSON reports.
#![allow(dead_code)] // each test file uses its own subset

pub mod cdf;
pub mod zlevel;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The pwc binary of this build.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_pwc"))
}

/// The repository's examples/ folder.
pub fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("examples")
}

/// A fresh scratch folder per test, `<tmp>/pwc-<suite>-<pid>-<name>`, removed when the value
/// is dropped at the end of the test, kept (and named on stderr) when the test fails.
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("scratch folder kept for inspection: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// See [`Scratch`].
pub fn scratch_in(suite: &str, name: &str) -> Scratch {
    let d = std::env::temp_dir().join(format!("pwc-{suite}-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    Scratch(d)
}

/// Runs pwc with `args` and waits for it.
pub fn run(args: &[&str]) -> Output {
    bin().args(args).output().expect("run pwc")
}

/// Its stderr as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Asserts that pwc succeeded, with its exit code, stdout and stderr otherwise.
pub fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A JSON file (a report), parsed.
pub fn read_json(p: &Path) -> Value {
    serde_json::from_str(
        &std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
    )
    .unwrap()
}
