//! The `pwc` binary: parses the command line, runs [`cli::run`] and maps errors to exit
//! codes (0 success, 2 bad input, 1 solve failed; clap's own usage errors also exit with 2).

mod cli;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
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
