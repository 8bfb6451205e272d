//! The `phongrt` binary: parse arguments, run, map errors to exit codes (2 = bad input, 1 = other).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = phongrt::cli::Cli::parse();
    match phongrt::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("phongrt: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
