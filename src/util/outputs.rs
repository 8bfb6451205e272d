//! Output paths: what a command checks before any work (extension, an existing folder, not one of its
//! own inputs), output folders (batch's OUTDIR, report's DIR), and the hidden temporary files that
//! [`crate::film::Staged`] writes beside an output.
//!
//! Temporary names say which process on which host wrote them ([`temp_path`]), so that a cleanup can
//! tell a dead writer's files from a live one's ([`temp_is_dead`], [`remove_stale_temps`]).

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// The folder a path lies in: its parent, or `.` for a bare file name.
fn folder_of(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

/// Whether two paths name one existing file (same device and inode), however they are spelled.
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (std::fs::metadata(a), std::fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
    }
}

/// An output must not be one of the command's own inputs: the run would replace what it reads.
pub fn refuse_input_as_output(output: &Path, inputs: &[PathBuf]) -> Result<()> {
    if let Some(i) = inputs.iter().find(|i| same_file(i, output)) {
        return Err(Error::input(
            output,
            format!(
                "output is also an input ({}); write to another file",
                i.display()
            ),
        ));
    }
    Ok(())
}

/// An output path must have the expected extension and an existing folder.
pub fn check_output(path: &Path, ext: &str) -> Result<()> {
    if path
        .as_os_str()
        .to_string_lossy()
        .ends_with(std::path::MAIN_SEPARATOR)
    {
        return Err(Error::input(
            path,
            "output path ends in a path separator; give a file name",
        ));
    }
    let ok = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(ext));
    if !ok {
        return Err(Error::input(
            path,
            format!("output file must end in .{ext}"),
        ));
    }
    let dir = folder_of(path);
    if !dir.is_dir() {
        let msg = if dir.exists() {
            format!("{} is not a folder, so no output can be written in it", dir.display())
        } else {
            format!("output folder {} does not exist", dir.display())
        };
        return Err(Error::input(path, msg));
    }
    if path.is_dir() {
        return Err(Error::input(path, "output path is a folder"));
    }
    Ok(())
}

/// An output folder (batch's OUTDIR, report's DIR) may exist (a folder) or is created; its parent
/// must exist.
pub fn prepare_outdir(outdir: &Path) -> Result<()> {
    if outdir.is_dir() {
        return Ok(());
    }
    if outdir.exists() {
        return Err(Error::input(outdir, "output folder is a file"));
    }
    let parent = folder_of(outdir);
    if !parent.is_dir() {
        return Err(Error::input(
            outdir,
            format!(
                "the output folder's parent {} does not exist",
                parent.display()
            ),
        ));
    }
    // The path is fine (its parent is a folder): failing now is the file system's doing (read-only,
    // no permission, full), an I/O error.
    std::fs::create_dir(outdir).map_err(|e| Error::io(outdir, e))
}

/// The hidden temporary name used while writing `path`: `.NAME.HOST.PID.START.N.tmp` in the same
/// folder, where HOST is this machine's host name (characters other than letters, digits and `-` as
/// `_`), PID this process's id, START its start time (clock ticks since boot, from /proc/self/stat)
/// and N a counter. Host, pid and start time say whose file it is: see [`temp_is_dead`].
pub fn temp_path(path: &Path) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let me = process_id();
    path.with_file_name(format!(
        ".{name}.{}.{}.{}.{n}.tmp",
        me.host, me.pid, me.start
    ))
}

/// Who wrote a temporary file.
#[derive(Clone, Debug, PartialEq, Eq)]
struct ProcessId {
    host: String,
    pid: u32,
    start: u64,
}

fn process_id() -> &'static ProcessId {
    static ME: std::sync::OnceLock<ProcessId> = std::sync::OnceLock::new();
    ME.get_or_init(|| ProcessId {
        host: host_name(),
        pid: std::process::id(),
        start: start_time("self").unwrap_or(0),
    })
}

/// This machine's host name, reduced to `[A-Za-z0-9-_]` (so that it never holds the `.` that
/// separates the fields of a temporary name).
fn host_name() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let host: String = raw
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if host.is_empty() {
        "localhost".into()
    } else {
        host
    }
}

/// Start time of a process (field 22 of /proc/PID/stat, after the parenthesised command name).
fn start_time(pid: &str) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let after = &stat[stat.rfind(')')? + 1..];
    after.split_whitespace().nth(19)?.parse().ok()
}

/// Whether `temp` (a file name in the folder of `target`) is a temporary file that a writer of
/// `target` left behind and that is provably dead: named as by [`temp_path`], written on this host,
/// and its process is gone (no /proc/PID) or is another process (another start time). Anything else
/// (another host, an unknown pattern, a live writer, this process) is not proven dead.
pub fn temp_is_dead(temp: &str, target: &str) -> bool {
    let Some(rest) = temp
        .strip_prefix(&format!(".{target}."))
        .and_then(|r| r.strip_suffix(".tmp"))
    else {
        return false;
    };
    let parts: Vec<&str> = rest.split('.').collect();
    let [host, pid, start, n] = parts.as_slice() else {
        return false;
    };
    let (Ok(pid), Ok(start), Ok(_)) = (pid.parse::<u32>(), start.parse::<u64>(), n.parse::<u64>())
    else {
        return false;
    };
    let me = process_id();
    if *host != me.host || me.start == 0 {
        return false; // another machine, or no /proc to ask
    }
    if pid == me.pid {
        return start != me.start;
    }
    match start_time(&pid.to_string()) {
        // A missing /proc/PID proves nothing where /proc hides other users' processes (hidepid=2):
        // then even pid 1 is invisible.
        None => !Path::new(&format!("/proc/{pid}")).exists() && Path::new("/proc/1").exists(),
        Some(s) => s != start,
    }
}

/// Removes the temporary files `.NAME.*.tmp` next to `output` that a killed run left behind, and only
/// those proven dead ([`temp_is_dead`]): another live run's files are left alone.
pub fn remove_stale_temps(output: &Path) {
    let (Some(dir), Some(name)) = (output.parent(), output.file_name()) else {
        return;
    };
    let name = name.to_string_lossy();
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if temp_is_dead(&n, &name) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}
