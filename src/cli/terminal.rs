//! What a command shows on the terminal: progress bars on stderr, the result and the one-line
//! summary on stdout (or stderr), notes, and the number formats they use.

use super::*;
use std::sync::Mutex;

pub(super) fn with_unit(q: &pwc::system::Quantity) -> String {
    if q.unit.is_empty() {
        q.name.clone()
    } else {
        format!("{} [{}]", q.name, q.unit)
    }
}

/// A progress bar on stderr, hidden when quiet or when stderr is not a terminal.
pub(super) fn progress_bar(quiet: bool, what: &str) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::with_draw_target(Some(1), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template(
            "{spinner} {prefix} [{bar:30}] {pos}/{len} {elapsed_precise} {msg}",
        )
        .unwrap()
        .progress_chars("=> "),
    );
    pb.set_prefix(what.to_string());
    pb.enable_steady_tick(std::time::Duration::from_millis(150));
    pb
}

pub(super) fn progress_fn(pb: &ProgressBar) -> impl Fn(Progress) + Sync + '_ {
    move |p: Progress| {
        pb.set_length(p.total as u64);
        pb.set_position(p.done as u64);
        pb.set_message(p.message);
    }
}

/// The library's status lines ([`pwc::run`]'s `log`): warnings on stderr (unless `quiet`), the
/// others as the bar's message.
pub(super) fn log_fn(pb: &ProgressBar, quiet: bool) -> impl Fn(&str) + '_ {
    move |m: &str| {
        if !m.starts_with("warning:") {
            pb.set_message(m.to_string());
        } else if !quiet {
            pb.suspend(|| note(&format!("{m}\n")));
        }
    }
}

pub(super) fn to_stdout(json: Option<&Path>) -> bool {
    json == Some(Path::new("-"))
}

/// Prints the human-readable block (stdout) and the one-line summary (last line; on stderr if
/// stdout carries JSON).
/// Ends a command on the terminal: the `details` (the full result as text) only when the
/// result goes to no file, then the one-line summary (on stderr when stdout carries JSON).
pub(super) fn finish(
    quiet: bool,
    out: Option<&Path>,
    json: Option<&Path>,
    details: &str,
    summary: &str,
) {
    if quiet {
        return;
    }
    if to_stdout(json) {
        say_after_commit(true, format!("{summary}\n"));
    } else {
        let mut text = String::new();
        if !details.is_empty() && out.is_none() && json.is_none() {
            text = format!("{details}\n");
        }
        text.push_str(summary);
        text.push('\n');
        say_after_commit(false, text);
    }
}

/// What a command says once its outputs are there: the summaries name them ("outputs in
/// out/"), so they wait for [`super::run`] to commit the outputs and are dropped if that fails
/// (`--json /dev/full` printed "outputs in out/" and then failed with nothing written).
/// `(on stderr, text)`, in order.
static AFTER_COMMIT: Mutex<Vec<(bool, String)>> = Mutex::new(Vec::new());

/// Queues `text` for [`said_after_commit`] (on stderr if `stderr`, else on stdout).
pub(super) fn say_after_commit(stderr: bool, text: String) {
    let mut q = AFTER_COMMIT.lock().unwrap_or_else(|e| e.into_inner());
    q.push((stderr, text));
}

/// Says what [`say_after_commit`] queued (after the commit): stdout's part may fail as
/// [`print_stdout`] does.
pub(super) fn said_after_commit() -> pwc::Result<()> {
    let q = std::mem::take(&mut *AFTER_COMMIT.lock().unwrap_or_else(|e| e.into_inner()));
    for (stderr, text) in q {
        if stderr {
            note(&text);
        } else {
            print_stdout(&text)?;
        }
    }
    Ok(())
}

/// Prints `text` on stdout. A reader that went away (`| head`) is not an error: nobody is left
/// to read the rest. A stdout that cannot be written (`> /dev/full`) is, with the reason.
pub(super) fn print_stdout(text: &str) -> pwc::Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Error::Io {
            path: "<stdout>".into(),
            message: format!("cannot print the result: {e}"),
        }),
        Ok(()) => Ok(()),
    }
}

/// Prints `text` on stderr, ignoring a stderr that cannot be written (nothing else could say so).
pub fn note(text: &str) {
    use std::io::Write;
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
}

/// "1 switching", "2 switchings".
pub(super) fn switchings(n: usize) -> String {
    format!("{n} switching{}", if n == 1 { "" } else { "s" })
}

/// A duration in s, in hours beyond 3 h.
pub(super) fn fmt_duration(s: f64) -> String {
    if s > 3.0 * 3600.0 {
        format!("{:.2} h", s / 3600.0)
    } else {
        format!("{s:.2} s")
    }
}

pub(super) fn fmt_vec(v: &[f64]) -> String {
    let parts: Vec<String> = v.iter().map(|x| format!("{x:.6}")).collect();
    format!("[{}]", parts.join(", "))
}
