//! The `phongrt` binary: parse arguments, run, map errors to exit codes (2 = bad input, 1 = other).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = phongrt::cli::Cli::parse();
    // A bad PHONGRT_KERNEL is bad input: say so before any work (the library would panic on it).
    if let Err(msg) = phongrt::accel::Kernel::from_env() {
        eprintln!("phongrt: error: {msg}");
        return ExitCode::from(2);
    }
    match phongrt::cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("phongrt: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
