//! What phongrt will read and allocate: regular files only, each kind with a size cap, and memory
//! estimated up front against the process's real limit.
//!
//! Reads: every scene, job list, OBJ, MTL, EXR and batch summary is opened without blocking (`O_NONBLOCK`, so a FIFO
//! cannot hang the open), then refused unless `fstat` says it is a regular file (a folder, FIFO, device or
//! socket is named as such), and refused when larger than its kind's cap ([`Kind::cap`]). Reading stops
//! at the size `fstat` reported, so a file that grows while it is read cannot make the read endless.
//!
//! Memory: the bytes a render will hold at its peak ([`image_bytes`], [`mesh_bytes`]) are compared with
//! the smallest of: `MemAvailable` (/proc/meminfo), the headroom under the cgroup memory limit of
//! this process's cgroup and of every cgroup above it (v2: `memory.max − memory.current`; v1:
//! `memory.limit_in_bytes − memory.usage_in_bytes`), and the headroom
//! under `RLIMIT_AS` and `RLIMIT_DATA` (`ulimit -v`, `ulimit -d`) above what the process already maps.
//! Too much is an [`Error::Limit`] (exit code 1) before anything is allocated. Where the real size is
//! known only later (a gzipped OBJ's text, the models an OBJ's groups make), the loader checks again
//! as it reads ([`obj_bytes`]).

use std::io::Read;
use std::path::Path;

use crate::error::{Error, Result};

/// The kinds of input file, each with its own size cap.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Scene,
    JobList,
    Obj,
    Mtl,
    /// A glTF file or one of its external buffers.
    Gltf,
    Exr,
    /// A batch's `summary.json`, read by `phongrt summary`.
    Summary,
    /// A PNG or JPEG image (`phongrt compare`'s test image or mask).
    Image,
}

impl Kind {
    /// The largest file of this kind phongrt reads. Scene files, job lists and MTL files are short
    /// text; an OBJ of 2 million triangles is about 150 MB; an EXR is also bounded by memory.
    pub fn cap(self) -> u64 {
        match self {
            Kind::Scene | Kind::JobList | Kind::Mtl => 64 << 20,
            Kind::Obj | Kind::Gltf => 8 << 30,
            Kind::Exr => 16 << 30,
            Kind::Summary | Kind::Image => 1 << 30,
        }
    }

    /// The name used in messages.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Scene => "scene file",
            Kind::JobList => "job list",
            Kind::Obj => "OBJ file",
            Kind::Gltf => "glTF file",
            Kind::Mtl => "MTL file",
            Kind::Exr => "EXR file",
            Kind::Summary => "batch summary",
            Kind::Image => "image file",
        }
    }
}

/// What a path that is not a regular file is, for messages.
fn describe_file_type(ft: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if ft.is_char_device() {
            return "a character device";
        }
        if ft.is_block_device() {
            return "a block device";
        }
        if ft.is_socket() {
            return "a socket";
        }
    }
    if ft.is_dir() {
        "a folder"
    } else {
        "not a file"
    }
}

/// Opens `path` for reading if it is a regular file no larger than `kind`'s cap; returns the file and
/// its size. Never blocks on a FIFO.
pub fn open_regular(path: &Path, kind: Kind) -> Result<(std::fs::File, u64)> {
    let what = kind.name();
    let not_found = |e: std::io::Error| {
        let msg = if e.kind() == std::io::ErrorKind::NotFound {
            format!("cannot open {what}: no such file")
        } else {
            format!("cannot open {what}: {e}")
        };
        Error::input(path, msg)
    };
    let file = open_nonblocking(path).map_err(not_found)?;
    let meta = file.metadata().map_err(not_found)?;
    if !meta.is_file() {
        return Err(Error::input(
            path,
            format!(
                "cannot read {what}: it is {}, not a regular file",
                describe_file_type(meta.file_type())
            ),
        ));
    }
    if meta.len() > kind.cap() {
        return Err(Error::input(
            path,
            format!(
                "{what} is {} bytes, more than the {} bytes phongrt reads for one",
                meta.len(),
                kind.cap()
            ),
        ));
    }
    Ok((file, meta.len()))
}

#[cfg(unix)]
fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt;
    use std::os::unix::io::AsRawFd;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    // Back to blocking reads (for a regular file the flag changes nothing, but leave no surprise).
    // SAFETY: fcntl on a descriptor this function owns, with plain integer arguments.
    unsafe {
        let fd = file.as_raw_fd();
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags >= 0 {
            libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK);
        }
    }
    Ok(file)
}

#[cfg(not(unix))]
fn open_nonblocking(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::File::open(path)
}

/// Reads a whole regular file of `kind` (see [`open_regular`]).
pub fn read_regular(path: &Path, kind: Kind) -> Result<Vec<u8>> {
    let (file, len) = open_regular(path, kind)?;
    let mut bytes = Vec::new();
    bytes
        .try_reserve_exact(len as usize)
        .map_err(|_| Error::Limit {
            file: path.to_path_buf(),
            msg: format!("out of memory reading {} ({len} bytes)", kind.name()),
        })?;
    file.take(len)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::input(path, format!("cannot read {}: {e}", kind.name())))?;
    Ok(bytes)
}

/// Reads a whole regular text file of `kind` as UTF-8.
pub fn read_regular_text(path: &Path, kind: Kind) -> Result<String> {
    let bytes = read_regular(path, kind)?;
    String::from_utf8(bytes).map_err(|e| {
        Error::input(
            path,
            format!(
                "cannot read {}: not UTF-8 text (invalid byte at offset {})",
                kind.name(),
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// Bytes a render of `width × height` pixels with `layer_channels` extra float channels holds at its
/// peak, with a quarter more for what the estimate leaves out, plus 64 MiB for the program itself.
/// While rendering: the RGBA film (16 B a pixel) and, per layer channel, the render loop's interleaved
/// buffer and the film's plane (8 B); while writing the EXR: the film and the writer's copy of every
/// plane (2 × (16 + 4 B a channel)); a PNG preview adds its 8-bit RGB bytes and the encoder's rows.
/// Measured peak resident size (`/usr/bin/time -v`, 2048², 40 layer channels): 1.46 GB, estimate
/// (without the quarter) 1.48 GB.
pub fn image_bytes(width: u32, height: u32, layer_channels: usize, png: bool) -> u64 {
    let pixels = width as u64 * height as u64;
    let ch = layer_channels as u64;
    let render_phase = 16 + 8 * ch;
    let write_phase = 2 * (16 + 4 * ch);
    let png_bytes = if png { 6 } else { 0 };
    let per_pixel = render_phase.max(write_phase) + png_bytes;
    (pixels.saturating_mul(per_pixel)).saturating_mul(5) / 4 + (64 << 20)
}

/// Bytes a mesh read from `obj_bytes` of OBJ text may take while it is parsed and its BVH built:
/// tobj's arrays, phongrt's world-space copies and the BVH. Measured: the dragon (33.7 MB of text,
/// 871k triangles) peaks at 274 MB resident, 8.1 bytes per byte of text; 10 are allowed for.
pub fn mesh_bytes(obj_bytes: u64) -> u64 {
    obj_bytes.saturating_mul(10)
}

/// Bytes each model of tobj's costs besides its text (a model per `o`, `g` or `usemtl` line: its
/// mesh's arrays, name and allocations). Measured (`/usr/bin/time -v`): 300,000 groups of one
/// triangle each (5.3 MB of text) peak at 232 MB resident, 2,000,000 (37 MB) at 1.5 GB: 750–770
/// bytes a group in all, of which [`mesh_bytes`] allows 140 for its 14 bytes of text; 768 more are
/// allowed for.
pub const OBJ_MODEL_BYTES: u64 = 768;

/// Bytes a mesh needs for `text` bytes of OBJ text that start `models` tobj models:
/// [`mesh_bytes`] plus [`OBJ_MODEL_BYTES`] a model (an OBJ of many tiny groups costs some 60 times
/// its text, not 10).
pub fn obj_bytes(text: u64, models: u64) -> u64 {
    mesh_bytes(text).saturating_add(models.saturating_mul(OBJ_MODEL_BYTES))
}

/// Refuses a job that needs more than the memory this process can get.
pub fn check_memory(file: &Path, what: &str, need: u64) -> Result<()> {
    let Some(have) = available_memory() else {
        return Ok(());
    };
    if need > have.bytes {
        return Err(Error::Limit {
            file: file.to_path_buf(),
            msg: format!(
                "{what} needs about {} of memory, more than the {} available ({})",
                human(need),
                human(have.bytes),
                have.source
            ),
        });
    }
    Ok(())
}

/// Bytes in GiB/MiB for messages.
pub fn human(b: u64) -> String {
    if b >= 1 << 30 {
        format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
    } else {
        format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
    }
}

/// The memory this process can still allocate, and which limit sets it.
#[derive(Clone, Debug, PartialEq)]
pub struct Available {
    pub bytes: u64,
    pub source: String,
}

/// The smallest of the limits in the module docs; `None` when none can be read.
pub fn available_memory() -> Option<Available> {
    let mut best: Option<Available> = None;
    let mut consider = |bytes: Option<u64>, source: String| {
        if let Some(b) = bytes
            && best.as_ref().is_none_or(|a| b < a.bytes)
        {
            best = Some(Available { bytes: b, source });
        }
    };
    consider(meminfo_available(), "MemAvailable in /proc/meminfo".into());
    if let Some((b, dir)) = cgroup_headroom() {
        consider(Some(b), format!("cgroup memory.max of {dir}"));
    }
    #[cfg(unix)]
    {
        let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
        let vm = |key: &str| -> u64 {
            status
                .lines()
                .find_map(|l| l.strip_prefix(key))
                .and_then(|r| r.split_whitespace().next()?.parse::<u64>().ok())
                .map_or(0, |kb| kb * 1024)
        };
        consider(
            rlimit_headroom(libc::RLIMIT_AS, vm("VmSize:")),
            "RLIMIT_AS (ulimit -v)".into(),
        );
        consider(
            rlimit_headroom(libc::RLIMIT_DATA, vm("VmData:")),
            "RLIMIT_DATA (ulimit -d)".into(),
        );
    }
    best
}

fn meminfo_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The least headroom under a cgroup memory limit over this process's cgroup and its ancestors:
/// `memory.max − memory.current` (cgroup v2) or `memory.limit_in_bytes − memory.usage_in_bytes`
/// (cgroup v1's memory controller).
fn cgroup_headroom() -> Option<(u64, String)> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    cgroup_headroom_in(&text, Path::new("/sys/fs/cgroup"))
}

/// [`cgroup_headroom`] for the lines of `/proc/self/cgroup` (`text`) under the cgroup mount `root`.
/// cgroup v2 is the single line `0::/PATH` and its files are under `root/PATH`; a v1 line
/// `ID:CONTROLLERS:/PATH` whose controllers include `memory` has them under `root/memory/PATH` (or
/// `root/CONTROLLERS/PATH` where the controllers share one mount).
fn cgroup_headroom_in(text: &str, root: &Path) -> Option<(u64, String)> {
    let mut best: Option<(u64, String)> = None;
    let mut consider = |found: Option<(u64, String)>| {
        if let Some((room, dir)) = found
            && best.as_ref().is_none_or(|(b, _)| room < *b)
        {
            best = Some((room, dir));
        }
    };
    for line in text.lines() {
        let mut parts = line.splitn(3, ':');
        let (Some(_), Some(controllers), Some(rel)) = (parts.next(), parts.next(), parts.next())
        else {
            continue;
        };
        let rel = rel.trim().trim_start_matches('/');
        if controllers.is_empty() {
            consider(walk_up(
                root,
                &root.join(rel),
                "memory.max",
                "memory.current",
            ));
        } else if controllers.split(',').any(|c| c == "memory") {
            let mount = [root.join("memory"), root.join(controllers)]
                .into_iter()
                .find(|m| m.join(rel).is_dir());
            if let Some(mount) = mount {
                consider(walk_up(
                    &mount,
                    &mount.join(rel),
                    "memory.limit_in_bytes",
                    "memory.usage_in_bytes",
                ));
            }
        }
    }
    best
}

/// The least `limit − usage` from `dir` up to `top`, reading the two named files of each folder.
fn walk_up(top: &Path, dir: &Path, limit: &str, usage: &str) -> Option<(u64, String)> {
    let mut dir = dir.to_path_buf();
    let mut best: Option<(u64, String)> = None;
    loop {
        let read = |f: &str| std::fs::read_to_string(dir.join(f)).ok();
        if let Some(max) = read(limit).and_then(|s| s.trim().parse::<u64>().ok()) {
            let current = read(usage)
                .and_then(|s| s.trim().parse::<u64>().ok())
                .unwrap_or(0);
            let room = max.saturating_sub(current);
            if best.as_ref().is_none_or(|(b, _)| room < *b) {
                best = Some((room, dir.display().to_string()));
            }
        }
        if dir == top || !dir.pop() || !dir.starts_with(top) {
            break;
        }
    }
    best
}

#[cfg(all(unix, target_env = "gnu"))]
type Resource = libc::__rlimit_resource_t;
#[cfg(all(unix, not(target_env = "gnu")))]
type Resource = libc::c_int;

#[cfg(unix)]
fn rlimit_headroom(resource: Resource, used: u64) -> Option<u64> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes into the struct it is given.
    if unsafe { libc::getrlimit(resource, &mut lim) } != 0 || lim.rlim_cur == libc::RLIM_INFINITY {
        return None;
    }
    Some(lim.rlim_cur.saturating_sub(used))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// cgroup v2 and v1 (its own mount, or one shared with other controllers) are read, every
    /// ancestor counts, the least headroom wins, and a line of no memory controller is ignored.
    #[test]
    fn cgroup_limits_of_v1_and_v2() {
        let root = std::env::temp_dir().join(format!("phongrt-cgroup-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let put = |dir: &str, file: &str, value: &str| {
            let d = root.join(dir);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join(file), value).unwrap();
        };
        put("a/b", "memory.max", "1000\n");
        put("a/b", "memory.current", "400\n");
        put("a", "memory.max", "max\n");
        put("memory/job/step", "memory.limit_in_bytes", "5000\n");
        put("memory/job/step", "memory.usage_in_bytes", "1000\n");
        put("memory/job", "memory.limit_in_bytes", "4500\n");
        put("memory/job", "memory.usage_in_bytes", "1000\n");
        put("cpu,memory/x", "memory.limit_in_bytes", "300\n");
        let dir = |d: &str| root.join(d).display().to_string();
        let cases: [(&str, Option<(u64, String)>); 5] = [
            ("0::/a/b\n", Some((600, dir("a/b")))),
            (
                "4:memory:/job/step\n1:cpu:/\n",
                Some((3500, dir("memory/job"))),
            ),
            ("4:cpu,memory:/x\n", Some((300, dir("cpu,memory/x")))),
            ("4:memory:/job/step\n0::/a/b\n", Some((600, dir("a/b")))),
            ("3:cpu:/job\n", None),
        ];
        for (text, want) in cases {
            assert_eq!(cgroup_headroom_in(text, &root), want, "{text:?}");
        }
        std::fs::remove_dir_all(&root).unwrap();
    }
}
