//! The `phongrt` binary: parse arguments, run, map errors to exit codes (2 = bad input, 1 = other,
//! 130 = stopped by a signal).

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    exit_1_on_abort();
    let cli = match phongrt::cmd::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            if let Some(msg) = other_tools_flag(&e) {
                phongrt::util::ui::print_err(&format!("phongrt: error: {msg}"));
                return ExitCode::from(2);
            }
            e.exit()
        }
    };
    // A bad PHONGRT_KERNEL is bad input: say so before any work (the library would panic on it).
    // The same for the developer switch PHONGRT_BVH.
    let env_checks = [
        phongrt::accel::Kernel::from_env().map(|_| ()),
        phongrt::accel::build_params_from_env().map(|_| ()),
    ];
    for check in env_checks {
        if let Err(msg) = check {
            phongrt::util::ui::print_err(&format!("phongrt: error: {msg}"));
            return ExitCode::from(2);
        }
    }
    // Messages go through print_err: a closed or full stderr must not panic (exit code 101).
    use phongrt::util::ui::{print_err, stderr_failed};
    match phongrt::cmd::run(cli) {
        // The command did its work, but what it had to say was lost.
        Ok(()) if stderr_failed() => ExitCode::from(1),
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ phongrt::error::Error::Threshold(_)) => {
            print_err(&format!("phongrt: {e}"));
            ExitCode::from(e.exit_code())
        }
        Err(e) => {
            print_err(&format!("phongrt: error: {e}"));
            ExitCode::from(e.exit_code())
        }
    }
}

/// Flags other renderers use, and phongrt's word for them.
const OTHER_TOOLS_FLAGS: [(&str, &str); 5] = [
    ("--spp", "--samples"),
    ("--samples-per-pixel", "--samples"),
    ("--resolution", "--size"),
    ("--res", "--size"),
    ("--out", "--output"),
];

/// clap's message for an unknown flag that another renderer would take (`--spp`) suggests passing it
/// as a value (`-- --spp`), which is never what is meant: say phongrt's name for it instead.
fn other_tools_flag(e: &clap::Error) -> Option<String> {
    use clap::error::{ContextKind, ContextValue, ErrorKind};
    if e.kind() != ErrorKind::UnknownArgument {
        return None;
    }
    let Some(ContextValue::String(arg)) = e.get(ContextKind::InvalidArg) else {
        return None;
    };
    let flag = arg.split('=').next().unwrap_or(arg);
    let (_, ours) = OTHER_TOOLS_FLAGS
        .iter()
        .find(|(theirs, _)| *theirs == flag)?;
    Some(format!(
        "unexpected argument '{arg}'; did you mean {ours}? (see phongrt help)"
    ))
}

/// The last line of defence behind the up-front memory estimates (`limits.rs`): an allocation that
/// still fails makes Rust print "memory allocation of N bytes failed" and abort (SIGABRT, exit 134,
/// a core dump). This handler turns that into exit code 1 with a message, as for any other failure
/// that is not the input's fault. It only writes and exits (both async-signal-safe).
fn exit_1_on_abort() {
    extern "C" fn on_abort(_: libc::c_int) {
        const MSG: &[u8] = b"phongrt: error: out of memory or an internal failure (see above); stopped without writing\n";
        // SAFETY: write(2) and _exit(2) may be called from a signal handler.
        unsafe {
            libc::write(2, MSG.as_ptr().cast(), MSG.len());
            libc::_exit(1);
        }
    }
    // SAFETY: installs a handler that calls only async-signal-safe functions.
    unsafe {
        libc::signal(
            libc::SIGABRT,
            on_abort as extern "C" fn(libc::c_int) as libc::sighandler_t,
        );
    }
}
