//! The `pwc` binary: parses the command line, runs [`cli::run`] and maps errors to exit
//! codes (0 success, 2 bad input, 1 solve failed; clap's own usage errors also exit with 2).

mod cli;

use clap::Parser;
use std::io::Write;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match cli::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return clap_exit(&e),
    };
    // Ctrl-C / SIGTERM remove the temporaries of the outputs being written.
    pwc::output::install_signal_cleanup();
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            cli::note(&format!("error: {e:#}\n"));
            ExitCode::from(cli::exit_code(&e))
        }
    }
}

/// clap's help, version or usage error printed, with its exit code (0 for help and version, 2
/// for a usage error), or 2 if it could not be written: clap's own `exit` ignores a failed
/// write, so `pwc --help > /dev/full` used to exit 0 with nothing written. A closed pipe
/// (`pwc --help | head -1`) is not an error.
fn clap_exit(e: &clap::Error) -> ExitCode {
    let code = ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2));
    let stream = if e.use_stderr() {
        "standard error"
    } else {
        "standard output"
    };
    match e.print().and_then(|()| std::io::stdout().flush()) {
        Ok(()) => code,
        Err(w) if w.kind() == std::io::ErrorKind::BrokenPipe => code,
        Err(w) => {
            cli::note(&format!("error: {stream} could not be written: {w}\n"));
            ExitCode::from(2)
        }
    }
}
