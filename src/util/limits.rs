//! What phongrt will read and allocate: regular files only, each kind with a size cap, and memory
//! estimated up front against the process's real limit.
//!
//! Reads: every scene, job list, OBJ, MTL, EXR and batch summary is opened without blocking (`O_NONBLOCK`, so a FIFO
//! cannot hang the open), then refused unless `fstat` says it is a regular file (a folder, FIFO, device or
//! socket is named as such), and refused when larger than its kind's cap ([`Kind::cap`]). Reading stops
//! at the size `fstat` reported, so a file that grows while it is read cannot make the read endless.
//!
//! Memory: the bytes a render will hold at its peak ([`image_bytes`], [`mesh_bytes`]) are compared with
//! the smallest of: `MemAvailable` (/proc/meminfo), the headroom under the cgroup v2 `memory.max` of
//! this process's cgroup and of every cgroup above it (`memory.max − memory.current`), and the headroom
//! under `RLIMIT_AS` and `RLIMIT_DATA` (`ulimit -v`, `ulimit -d`) above what the process already maps.
//! Too much is an [`Error::Limit`] (exit code 1) before anything is allocated.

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
            Kind::Obj => 8 << 30,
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

/// Refuses a scene whose image buffers (with the layers the file asks for) and meshes (by the size of
/// their OBJ files) need more memory than the process can get. Commands that add layers or a PNG
/// check again with [`image_bytes`].
pub fn check_scene_memory(file: &crate::description::SceneFile) -> Result<()> {
    let d = &file.desc;
    let im = &d.image;
    let layer_channels: usize =
        crate::aov::Aov::parse_list(im.aovs.iter().map(String::as_str), d.lights.len())
            .map(|list| list.iter().map(|a| a.channels().len()).sum())
            .unwrap_or(0);
    let mut obj_bytes = 0u64;
    for o in &d.objects {
        if let Some(rel) = &o.get_ref().file
            && let Ok(meta) = std::fs::metadata(file.resolve(rel))
            && meta.is_file()
        {
            // A gzipped OBJ is read as text of about 3–5 times its size (the shipped models: 2.9×
            // and 4.8×).
            let gz = rel.to_ascii_lowercase().ends_with(".gz");
            let text = if gz {
                meta.len().saturating_mul(5)
            } else {
                meta.len()
            };
            obj_bytes = obj_bytes.saturating_add(text);
        }
    }
    let need = image_bytes(im.width, im.height, layer_channels, false)
        .saturating_add(mesh_bytes(obj_bytes));
    let what = if obj_bytes > 0 {
        format!(
            "[image] {}x{} with {layer_channels} layer channels and {} of OBJ files",
            im.width,
            im.height,
            human(obj_bytes)
        )
    } else {
        format!(
            "[image] {}x{} with {layer_channels} layer channels",
            im.width, im.height
        )
    };
    check_memory(&file.path, &what, need)
}

/// Refuses a scene whose lighting must overflow f32 somewhere: a light's attenuation `1/constant`
/// beyond f32's range (e.g. `attenuation = [1e-45, 0, 0]`), or a material under a light whose colour
/// products, or whose largest possible pixel sum over all samples, leave it (colours near 3e38). The
/// bound per channel, in f64, for material m: |e_m| + |a_m·a_g| + Σ_l A_l·(|a_m·a_l| + |d_m·d_l| +
/// |s_m·s_l|), with A_l = 1/constant the largest attenuation (n·l, (n·h)^s and the spot factor are at
/// most 1), times the samples summed per pixel. A light with constant = 0 has no finite bound (it
/// grows without limit near the light): its overflow cannot be predicted, and is reported after the
/// render by a count of non-finite pixels instead.
pub fn check_radiance(
    file: &Path,
    lights: &[crate::lights::Light],
    materials: &[crate::material::Material],
    global_ambient: glam::Vec3A,
    samples: u32,
) -> Result<()> {
    let max = f32::MAX as f64;
    let v = |x: glam::Vec3A| [x.x as f64, x.y as f64, x.z as f64].map(f64::abs);
    let mut peak_att = Vec::with_capacity(lights.len());
    for (i, l) in lights.iter().enumerate() {
        let [c, lin, quad] = l.attenuation.map(|x| x as f64);
        let is_directional = matches!(l.kind, crate::lights::LightKind::Directional { .. });
        let a = if is_directional || (lin == 0.0 && quad == 0.0 && c == 1.0) {
            Some(1.0)
        } else if c > 0.0 {
            Some(1.0 / c)
        } else {
            None
        };
        if let Some(a) = a
            && a > max
        {
            return Err(Error::input(
                file,
                format!(
                    "light[{i}]: attenuation constant {c:e} makes the light's factor 1/constant = {a:e}, beyond f32's range ({max:e}): every lit pixel would be infinite"
                ),
            ));
        }
        peak_att.push(a);
    }
    let g = v(global_ambient);
    for (m_index, m) in materials.iter().enumerate() {
        let (e, am, dm, sm) = (v(m.emission), v(m.ambient), v(m.diffuse), v(m.specular));
        for ch in 0..3 {
            let mut bound = e[ch] + am[ch] * g[ch];
            for (i, l) in lights.iter().enumerate() {
                let (al, dl, sl) = (v(l.ambient), v(l.diffuse), v(l.specular));
                let term = am[ch] * al[ch] + dm[ch] * dl[ch] + sm[ch] * sl[ch];
                let what = if m_index == 0 {
                    "the default material".to_string()
                } else {
                    format!("material {m_index}")
                };
                if term > max {
                    return Err(Error::input(
                        file,
                        format!(
                            "{what} lit by light[{i}]: colour products reach {term:e}, beyond f32's range ({max:e}): its pixels would be infinite"
                        ),
                    ));
                }
                bound += peak_att[i].unwrap_or(0.0) * term;
            }
            if bound * samples as f64 > max {
                return Err(Error::input(
                    file,
                    format!(
                        "material {m_index}: its pixels can reach {bound:e} per sample, {:e} summed over {samples} samples, beyond f32's range ({max:e}): lower the colours",
                        bound * samples as f64
                    ),
                ));
            }
        }
    }
    Ok(())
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

/// The least `memory.max − memory.current` over this process's cgroup v2 and its ancestors.
fn cgroup_headroom() -> Option<(u64, String)> {
    let text = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    // cgroup v2: the single line "0::/path".
    let rel = text.lines().find_map(|l| l.strip_prefix("0::"))?.trim();
    let root = Path::new("/sys/fs/cgroup");
    let mut dir = root.join(rel.trim_start_matches('/'));
    let mut best: Option<(u64, String)> = None;
    loop {
        let read = |f: &str| std::fs::read_to_string(dir.join(f)).ok();
        if let Some(max) = read("memory.max").and_then(|s| s.trim().parse::<u64>().ok()) {
            let current = read("memory.current")
                .and_then(|s| s.trim().parse::<u64>().ok())
                .unwrap_or(0);
            let room = max.saturating_sub(current);
            if best.as_ref().is_none_or(|(b, _)| room < *b) {
                best = Some((room, dir.display().to_string()));
            }
        }
        if dir == root || !dir.pop() || !dir.starts_with(root) {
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
