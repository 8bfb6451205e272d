//! Output paths: what a command checks before any work (extension, an existing folder, not one of its
//! own inputs), output folders (batch's OUTDIR, report's DIR), and the hidden temporary files that
//! [`crate::film::Staged`] writes beside an output.
//!
//! Temporary names say which process on which host wrote them ([`temp_path`]), and the writer holds a
//! lock on its temporary while it lives ([`create_temp`]), so that a cleanup can tell a dead writer's
//! files from a live one's, in any PID namespace ([`temp_is_dead`], [`remove_stale_temps_of`], which
//! reads each folder once).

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
        let preview = ext == "exr"
            && path.extension().is_some_and(|e| {
                ["png", "jpg", "jpeg"]
                    .iter()
                    .any(|x| e.eq_ignore_ascii_case(x))
            });
        let why = if preview {
            " (the output is HDR float radiance, which an 8-bit image cannot hold; give -o OUT.exr and add --png for a preview)"
        } else {
            ""
        };
        return Err(Error::input(
            path,
            format!("output file must end in .{ext}{why}"),
        ));
    }
    let dir = folder_of(path);
    if !dir.is_dir() {
        let msg = if dir.exists() {
            format!(
                "{} is not a folder, so no output can be written in it",
                dir.display()
            )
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

/// Creates the hidden temporary for writing `path` ([`temp_path`]'s name) and takes an exclusive
/// lock (`flock`) on it, held for as long as the returned file lives: the writer's proof of life. A
/// lock is held by an open file, not by a process id, so it means the same in every PID namespace
/// and container on this kernel, and it goes away with the writer however the writer dies. The file
/// is created under a name the stale scan never takes (`.lock` instead of `.tmp`), locked, then
/// renamed: no scan can see it unlocked.
pub fn create_temp(path: &Path) -> std::io::Result<(PathBuf, std::fs::File)> {
    let tmp = temp_path(path);
    let mut fresh = tmp.clone().into_os_string();
    fresh.push(".lock");
    let fresh = PathBuf::from(fresh);
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&fresh)?;
    let locked = file.lock().and_then(|()| std::fs::rename(&fresh, &tmp));
    if let Err(e) = locked {
        let _ = std::fs::remove_file(&fresh);
        return Err(e);
    }
    Ok((tmp, file))
}

/// The fields of a temporary's name, `.NAME.HOST.PID.START.N.tmp`: (NAME, HOST, PID, START).
fn temp_fields(temp: &str) -> Option<(&str, &str, u32, u64)> {
    let rest = temp.strip_prefix('.')?.strip_suffix(".tmp")?;
    let mut parts = rest.rsplitn(5, '.');
    let (n, start, pid, host, name) = (
        parts.next()?,
        parts.next()?,
        parts.next()?,
        parts.next()?,
        parts.next()?,
    );
    n.parse::<u64>().ok()?;
    Some((name, host, pid.parse().ok()?, start.parse().ok()?))
}

/// Whether a temporary's name says its writer is gone: written on this host, and its process is
/// gone (no /proc/PID) or is another process (another start time). Anything else (another host, an
/// unknown pattern, a live writer, this process) is not proven dead. A PID means nothing in another
/// PID namespace (a container's PID 1 is not the host's), so this alone proves nothing there: see
/// [`temp_is_dead`].
fn name_says_dead(host: &str, pid: u32, start: u64) -> bool {
    let me = process_id();
    if host != me.host || me.start == 0 {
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

/// Whether the file `path` (named `temp`) is a temporary that a writer of `target` left behind and
/// that is provably dead: its name is [`temp_path`]'s for `target` and says so ([`name_says_dead`]),
/// and nobody holds its lock ([`create_temp`]): a live writer in another PID namespace, whose PID
/// may equal one of ours, still holds it. On success the returned file holds the lock, so that no
/// one takes the temporary while it is removed.
fn dead_temp(path: &Path, temp: &str, target: Option<&str>) -> Option<std::fs::File> {
    let (name, host, pid, start) = temp_fields(temp)?;
    if target.is_some_and(|t| t != name) || !name_says_dead(host, pid, start) {
        return None;
    }
    let file = std::fs::File::open(path).ok()?;
    file.try_lock().ok()?;
    Some(file)
}

/// Whether `temp` (a file name in the folder of `target`) is a dead writer's temporary of `target`
/// (see [`dead_temp`]).
pub fn temp_is_dead(folder: &Path, temp: &str, target: &str) -> bool {
    dead_temp(&folder.join(temp), temp, Some(target)).is_some()
}

/// Removes the temporary files `.NAME.*.tmp` next to `output` that a killed run left behind, and only
/// those proven dead ([`temp_is_dead`]): another live run's files are left alone.
pub fn remove_stale_temps(output: &Path) -> Result<()> {
    remove_stale_temps_of(std::slice::from_ref(&output.to_path_buf()))
}

/// [`remove_stale_temps`] for many outputs at once: each folder is read once (its entries looked up
/// in the set of that folder's output names), so the cost is the number of entries, not outputs ×
/// entries. SIGINT/SIGTERM/SIGHUP stop it between entries (an [`Error::Interrupted`]).
pub fn remove_stale_temps_of(outputs: &[PathBuf]) -> Result<()> {
    use std::collections::{BTreeMap, HashSet};
    let mut folders: BTreeMap<&Path, HashSet<String>> = BTreeMap::new();
    for output in outputs {
        if let Some(name) = output.file_name() {
            folders
                .entry(folder_of(output))
                .or_default()
                .insert(name.to_string_lossy().into_owned());
        }
    }
    let interrupted = || Error::Interrupted("interrupted: nothing was written".into());
    for (dir, names) in folders {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        for e in entries.flatten() {
            if crate::util::interrupt::requested() {
                return Err(interrupted());
            }
            let n = e.file_name();
            let n = n.to_string_lossy();
            let Some((target, ..)) = temp_fields(&n) else {
                continue;
            };
            if !names.contains(target) {
                continue;
            }
            let path = e.path();
            if let Some(_held) = dead_temp(&path, &n, None) {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
    if crate::util::interrupt::requested() {
        return Err(interrupted());
    }
    Ok(())
}
