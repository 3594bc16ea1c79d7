//! The `pwc` binary: parses the command line, runs [`pwc::cli::run`] and maps errors to exit
//! codes (0 success, 2 bad input, 1 solve failed; clap's own usage errors also exit with 2).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = pwc::cli::Cli::parse();
    match pwc::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(pwc::cli::exit_code(&e))
        }
    }
}
