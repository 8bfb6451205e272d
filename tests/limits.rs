//! What no input, path, signal or limit may do to phongrt: panic, hang, leave a file behind, delete
//! another run's file, abort on memory, or write bytes that differ between identical runs. Each test is
//! a table of the hostile cases of one kind, run through the real binary (or the library where the
//! binary adds nothing), with the outcome computed independently of phongrt's code.

mod common;

use common::TestDir;
use std::collections::BTreeSet;
use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use phongrt::film::read_exr;

// ---------------------------------------------------------------------------------------------------
// Harness
// ---------------------------------------------------------------------------------------------------

/// A small scene: a sphere over a plane, one point light (renders in milliseconds).
const SCENE: &str = "[image]\nwidth = 16\nheight = 12\n\
    [camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
    [[light]]\nkind = \"point\"\nposition = [2, 4, 3]\n\
    [[object]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\n\
    [[object]]\nkind = \"plane\"\npoint = [0, -1, 0]\nnormal = [0, 1, 0]\n";

/// A scene whose one object is the mesh in `obj` (a path as written in TOML).
fn mesh_scene(obj: &str) -> String {
    format!(
        "[image]\nwidth = 8\nheight = 6\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
         [[light]]\nkind = \"point\"\nposition = [1, 2, 3]\n\
         [[object]]\nkind = \"mesh\"\nfile = \"{obj}\"\n"
    )
}

const TRIANGLE_OBJ: &str = "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n";

fn cmd(cwd: &Path, args: &[&OsStr]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_phongrt"));
    c.args(args)
        .current_dir(cwd)
        .env_remove("RUST_BACKTRACE")
        .stdin(Stdio::null());
    c
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

/// Runs the binary; fails the test if it runs longer than `limit` (a hang), killing it.
fn run_bounded(mut c: Command, limit: Duration) -> Output {
    c.stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = c.spawn().expect("cannot start phongrt");
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "phongrt ran longer than {limit:?} (hang?); stderr:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn run(cwd: &Path, args: &[&OsStr]) -> Output {
    run_bounded(cmd(cwd, args), Duration::from_secs(60))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The names of every file under `dir`, hidden ones included.
fn files(dir: &Path) -> BTreeSet<PathBuf> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if e.file_type().unwrap().is_dir() {
                stack.push(p);
            } else {
                out.insert(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out
}

fn temps(dir: &Path) -> Vec<PathBuf> {
    files(dir)
        .into_iter()
        .filter(|p| p.to_string_lossy().ends_with(".tmp"))
        .collect()
}

fn mkfifo(path: &Path) {
    let c = std::ffi::CString::new(path.as_os_str().as_bytes()).unwrap();
    // SAFETY: a NUL-terminated path and a mode.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0, "mkfifo");
}

fn attr<'a>(attrs: &'a [(String, String)], key: &str) -> Option<&'a str> {
    attrs
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

// ---------------------------------------------------------------------------------------------------
// 1. Scene paths outside Latin-1
// ---------------------------------------------------------------------------------------------------

/// Scene names with characters beyond U+00FF (and an invalid UTF-8 byte): `render` writes the EXR with
/// the path in `phongrt.scene` (UTF-8; the invalid byte as U+FFFD), and `batch` renders them all, writes
/// its summary, and skips them all on a `--skip-existing` rerun.
#[test]
fn scene_paths_outside_latin1() {
    let names: [&[u8]; 5] = [
        "skygge–1.toml".as_bytes(),
        "Ω.toml".as_bytes(),
        "影子.toml".as_bytes(),
        "é-latin1.toml".as_bytes(),
        b"bad-\xff-byte.toml",
    ];
    let dir = TestDir::new("unicode-paths");
    let scenes = dir.mkdir("scenes");
    for name in names {
        let path = scenes.join(OsStr::from_bytes(name));
        std::fs::write(&path, SCENE).unwrap();
        let out = dir.join("out.exr");
        let o = run(
            &dir.path,
            &[os("render"), path.as_os_str(), os("-o"), out.as_os_str()],
        );
        let label = String::from_utf8_lossy(name);
        assert_eq!(o.status.code(), Some(0), "{label}: {}", stderr(&o));
        let data = read_exr(&out).unwrap();
        assert_eq!(
            attr(&data.attributes, "phongrt.scene"),
            Some(path.to_string_lossy().as_ref()),
            "{label}"
        );
    }
    let outdir = dir.join("batch");
    for (pass, status) in [("first", "rendered"), ("second", "skipped")] {
        let o = run(
            &dir.path,
            &[
                os("batch"),
                scenes.as_os_str(),
                os("-o"),
                outdir.as_os_str(),
                os("--skip-existing"),
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{pass} batch: {}", stderr(&o));
        let csv = std::fs::read_to_string(outdir.join("summary.csv")).unwrap();
        let rows: Vec<&str> = csv.lines().skip(1).collect();
        assert_eq!(rows.len(), names.len(), "{csv}");
        assert!(
            rows.iter().all(|r| r.contains(&format!(",{status},"))),
            "{pass} batch: every scene {status}:\n{csv}"
        );
    }
}

// ---------------------------------------------------------------------------------------------------
// 2. Another run's temporary files
// ---------------------------------------------------------------------------------------------------

/// This machine's host name as phongrt writes it into temporary names (README: letters, digits and
/// `-` kept, anything else `_`).
fn host_field() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap();
    raw.trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Field 22 of /proc/PID/stat.
fn start_time(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 1..];
    after.split_whitespace().nth(19).unwrap().parse().unwrap()
}

/// A batch starting in a folder removes only the temporary files it can prove dead (written on this
/// host by a process that is gone, or by another process under a reused pid); a live writer's files,
/// another host's, and names it does not know are left alone. Summary temporaries are cleaned too.
#[test]
fn batch_removes_only_provably_dead_temps() {
    let dir = TestDir::new("dead-temps");
    dir.write("a.toml", SCENE);
    let outdir = dir.mkdir("out");
    let host = host_field();
    // A live process (kept alive for the test), and one that has exited.
    let mut live: Child = Command::new("sleep").arg("60").spawn().unwrap();
    let live_start = start_time(live.id());
    let mut gone = Command::new("true").spawn().unwrap();
    let gone_pid = gone.id();
    let gone_start = start_time(std::process::id()); // any value: the pid is gone
    gone.wait().unwrap();
    let cases = [
        // (name, removed?)
        (
            format!(".a.exr.{host}.{}.{live_start}.0.tmp", live.id()),
            false,
        ),
        (
            format!(".a.exr.{host}.{}.{}.3.tmp", live.id(), live_start + 1),
            true,
        ),
        (format!(".a.exr.{host}.{gone_pid}.{gone_start}.0.tmp"), true),
        (
            format!(".a.exr.other-host.{gone_pid}.{gone_start}.0.tmp"),
            false,
        ),
        (format!(".a.exr.{}.0.tmp", live.id()), false),
        (format!(".a.exr.{gone_pid}.0.tmp"), false),
        (
            format!(".summary.json.{host}.{gone_pid}.{gone_start}.1.tmp"),
            true,
        ),
        (
            format!(".summary.csv.{host}.{}.{live_start}.2.tmp", live.id()),
            false,
        ),
        (
            format!(".b.exr.{host}.{gone_pid}.{gone_start}.0.tmp"),
            false,
        ),
    ];
    for (name, _) in &cases {
        std::fs::write(outdir.join(name), b"partial").unwrap();
    }
    let o = run(
        &dir.path,
        &[
            os("batch"),
            dir.join("a.toml").as_os_str(),
            os("-o"),
            outdir.as_os_str(),
        ],
    );
    let _ = live.kill();
    let _ = live.wait();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    for (name, removed) in &cases {
        assert_eq!(
            !outdir.join(name).exists(),
            *removed,
            "{name}: expected {}",
            if *removed { "removed" } else { "kept" }
        );
    }
}

// ---------------------------------------------------------------------------------------------------
// 3. Memory
// ---------------------------------------------------------------------------------------------------

/// Runs the binary under `ulimit -v` (RLIMIT_AS) of `limit` bytes.
fn run_with_address_limit(cwd: &Path, args: &[&OsStr], limit: u64) -> Output {
    use std::os::unix::process::CommandExt;
    let mut c = cmd(cwd, args);
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        c.pre_exec(move || {
            let lim = libc::rlimit {
                rlim_cur: limit as libc::rlim_t,
                rlim_max: limit as libc::rlim_t,
            };
            if libc::setrlimit(libc::RLIMIT_AS, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    run_bounded(c, Duration::from_secs(60))
}

/// Jobs too large for the memory the process may use exit with code 1 and a message naming the limit,
/// before allocating (no abort, no file): the layers count, `--aov` counts, and the limit is
/// the real one (`ulimit -v`), not only the machine's free memory.
#[test]
fn memory_limits_are_exit_1_with_a_message() {
    let dir = TestDir::new("memory");
    let gib: u64 = 1 << 30;
    let with_size = |w: u32, h: u32, aovs: &str| {
        SCENE.replace(
            "width = 16\nheight = 12\n",
            &format!("width = {w}\nheight = {h}\naovs = [{aovs}]\n"),
        )
    };
    // (case, scene text, extra arguments, RLIMIT_AS, the limit the message must name)
    type Case<'a> = (&'a str, String, &'a [&'a str], Option<u64>, &'a str);
    let cases: [Case; 3] = [
        (
            "2000000² for the machine",
            with_size(2_000_000, 2_000_000, ""),
            &[],
            None,
            "available",
        ),
        (
            "8192² with 17 layer channels under ulimit -v 1 GiB",
            with_size(
                8192,
                8192,
                "\"diffuse\", \"specular\", \"normal\", \"depth\", \"position\", \"light0\", \"light0.shadow\"",
            ),
            &[],
            Some(gib),
            "RLIMIT_AS",
        ),
        (
            "4096² plain but 13 --aov channels under ulimit -v 1 GiB",
            with_size(4096, 4096, ""),
            &["--aov", "diffuse,specular,normal,depth,position"],
            Some(gib),
            "RLIMIT_AS",
        ),
    ];
    for (name, text, extra, limit, source) in cases {
        let scene = dir.write("big.toml", &text);
        let mut args = vec![os("render"), scene.as_os_str(), os("-o"), os("out.exr")];
        args.extend(extra.iter().map(|a| os(a)));
        let before = files(&dir.path);
        let o = match limit {
            Some(l) => run_with_address_limit(&dir.path, &args, l),
            None => run(&dir.path, &args),
        };
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name}: {err}");
        assert!(
            err.contains("memory") && err.contains(source) && err.contains("big.toml"),
            "{name}: {err}"
        );
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{name}: {err}"
        );
        assert_eq!(files(&dir.path), before, "{name}: no file may appear");
    }
    // The same limit leaves room for a small render.
    let scene = dir.write("small.toml", SCENE);
    let o = run_with_address_limit(
        &dir.path,
        &[os("render"), scene.as_os_str(), os("-o"), os("small.exr")],
        gib,
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

// ---------------------------------------------------------------------------------------------------
// 4. Byte-identical files
// ---------------------------------------------------------------------------------------------------

/// The same scene rendered twice with 1 and twice with 2 threads (with layers, so that many channels
/// and attributes are written; and through `batch`, which writes more attributes) gives four
/// byte-identical files.
#[test]
fn exr_files_are_byte_identical_across_runs_and_threads() {
    let dir = TestDir::new("bytes");
    let text = SCENE.replace(
        "height = 12\n",
        "height = 12\nsamples = 4\naovs = [\"diffuse\", \"depth\", \"light0.shadow\"]\n",
    );
    let scene = dir.write("s.toml", &text);
    let mut render_bytes = Vec::new();
    let mut batch_bytes = Vec::new();
    for (i, threads) in ["1", "1", "2", "2"].iter().enumerate() {
        let out = dir.join(&format!("r{i}.exr"));
        let o = run(
            &dir.path,
            &[
                os("render"),
                scene.as_os_str(),
                os("-o"),
                out.as_os_str(),
                os("--threads"),
                os(threads),
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        render_bytes.push(std::fs::read(&out).unwrap());
        let outdir = dir.join(&format!("b{i}"));
        let o = run(
            &dir.path,
            &[
                os("batch"),
                scene.as_os_str(),
                os("-o"),
                outdir.as_os_str(),
                os("--threads"),
                os(threads),
            ],
        );
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
        batch_bytes.push(std::fs::read(outdir.join("s.exr")).unwrap());
    }
    for (what, all) in [("render", &render_bytes), ("batch", &batch_bytes)] {
        for (i, b) in all.iter().enumerate() {
            assert!(
                b == &all[0],
                "{what}: run {i} differs from run 0 ({} vs {} bytes)",
                b.len(),
                all[0].len()
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// 5 and 10. Special files
// ---------------------------------------------------------------------------------------------------

/// A scene, OBJ, MTL, job list or EXR that is a FIFO, a folder, a character device or too large is
/// refused at once (exit 2, naming what it is); nothing blocks, nothing grows.
#[test]
fn special_files_are_refused_without_blocking() {
    let dir = TestDir::new("special");
    let fifo = dir.join("fifo");
    mkfifo(&fifo);
    let folder = dir.mkdir("folder.toml");
    // A regular file just over the scene cap (sparse: no disk used).
    let huge = dir.join("huge.toml");
    std::fs::File::create(&huge)
        .unwrap()
        .set_len((64 << 20) + 1)
        .unwrap();
    let good = dir.write("good.toml", SCENE);
    let o = run(
        &dir.path,
        &[os("render"), good.as_os_str(), os("-o"), os("good.exr")],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let good_exr = dir.join("good.exr");
    for (name, target) in [
        ("fifo-obj", "fifo"),
        ("folder-obj", "folder.toml"),
        ("zero-obj", "/dev/zero"),
    ] {
        dir.write(&format!("{name}.toml"), mesh_scene(target));
    }
    let s = |p: &Path| p.as_os_str().to_owned();
    let cases: Vec<(&str, Vec<std::ffi::OsString>, &str)> = vec![
        (
            "scene /dev/zero",
            vec![s(Path::new("/dev/zero"))],
            "character device",
        ),
        ("scene FIFO", vec![s(&fifo)], "FIFO"),
        ("scene folder", vec![s(&folder)], "folder"),
        ("scene over 64 MiB", vec![s(&huge)], "bytes"),
        ("OBJ FIFO", vec![s(&dir.join("fifo-obj.toml"))], "FIFO"),
        (
            "OBJ folder",
            vec![s(&dir.join("folder-obj.toml"))],
            "folder",
        ),
        (
            "OBJ /dev/zero",
            vec![s(&dir.join("zero-obj.toml"))],
            "character device",
        ),
    ];
    for (name, scene, needle) in cases {
        let mut args = vec![os("render")];
        args.extend(scene.iter().map(|x| x.as_os_str()));
        args.extend([os("-o"), os("out.exr")]);
        let o = run_bounded(cmd(&dir.path, &args), Duration::from_secs(10));
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(needle),
            "{name}: expected '{needle}' in: {err}"
        );
    }
    // diff, merge and batch inputs.
    let cases: Vec<(&str, Vec<&OsStr>, &str)> = vec![
        (
            "diff FIFO",
            vec![os("diff"), fifo.as_os_str(), good_exr.as_os_str()],
            "FIFO",
        ),
        (
            "diff /dev/zero",
            vec![os("diff"), good_exr.as_os_str(), os("/dev/zero")],
            "character device",
        ),
        (
            "merge FIFO",
            vec![os("merge"), fifo.as_os_str(), os("-o"), os("m.exr")],
            "FIFO",
        ),
        (
            "batch job list /dev/zero",
            vec![os("batch"), os("/dev/zero"), os("-o"), os("bo")],
            "/dev/zero",
        ),
    ];
    for (name, args, needle) in cases {
        let o = run_bounded(cmd(&dir.path, &args), Duration::from_secs(10));
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains(needle),
            "{name}: expected '{needle}' in: {err}"
        );
    }
    // An MTL library that is a FIFO: a warning, the default material, no hang.
    dir.write("m.obj", format!("mtllib fifo\nusemtl a\n{TRIANGLE_OBJ}"));
    let scene = dir.write("mtl-fifo.toml", mesh_scene("m.obj"));
    let o = run_bounded(
        cmd(
            &dir.path,
            &[os("render"), scene.as_os_str(), os("-o"), os("m.exr")],
        ),
        Duration::from_secs(10),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("warning"), "{}", stderr(&o));
}

// ---------------------------------------------------------------------------------------------------
// 6. Signals and temporary files
// ---------------------------------------------------------------------------------------------------

/// `render` stopped by SIGINT or SIGTERM at any moment (while rendering, while writing) exits 130 and
/// leaves nothing (no output, no temporary file), or, if the signal came after the commit, exits 0 with
/// the complete file; never a killed process and a temporary file left behind.
#[test]
fn render_interrupted_leaves_nothing_behind() {
    let dir = TestDir::new("interrupt");
    // Big enough that writing takes a while, cheap to render: ambient only, many layers.
    let text = SCENE
        .replace(
            "width = 16\nheight = 12\n",
            "width = 1200\nheight = 900\naovs = [\"diffuse\", \"specular\", \"normal\", \"position\", \"depth\"]\n",
        );
    let scene = dir.write("s.toml", &text);
    let mut seen = BTreeSet::new();
    for (i, delay_ms) in [0u64, 50, 150, 300, 500, 800].iter().enumerate() {
        for signal in [libc::SIGINT, libc::SIGTERM] {
            let out = dir.join(&format!("o{i}-{signal}.exr"));
            let mut c = cmd(
                &dir.path,
                &[
                    os("render"),
                    scene.as_os_str(),
                    os("-o"),
                    out.as_os_str(),
                    os("--png"),
                    os("p.png"),
                ],
            );
            c.stdout(Stdio::null()).stderr(Stdio::piped());
            let child = c.spawn().unwrap();
            common::wait_until_catching(child.id(), signal);
            std::thread::sleep(Duration::from_millis(*delay_ms));
            // SAFETY: signalling our own child by its pid.
            unsafe { libc::kill(child.id() as i32, signal) };
            let o = child.wait_with_output().unwrap();
            let code = o.status.code();
            assert!(
                code == Some(130) || code == Some(0),
                "signal {signal} after {delay_ms} ms: exit {:?} ({:?}); stderr: {}",
                code,
                o.status,
                stderr(&o)
            );
            assert!(
                temps(&dir.path).is_empty(),
                "temporary files left: {:?}",
                temps(&dir.path)
            );
            if code == Some(130) {
                assert!(
                    !out.exists(),
                    "an interrupted render wrote {}",
                    out.display()
                );
            } else {
                read_exr(&out).unwrap();
            }
            seen.insert(code);
        }
    }
    assert!(
        seen.contains(&Some(130)),
        "no run was interrupted: {seen:?}"
    );
}

// ---------------------------------------------------------------------------------------------------
// 7. Degenerate cameras
// ---------------------------------------------------------------------------------------------------

/// `up` along the view direction, exactly (where rounding leaves a tiny cross product) or within
/// 1e-4 rad, is refused naming `[camera]`; 0.01 rad off is accepted.
#[test]
fn up_parallel_to_view_is_refused_with_a_tolerance() {
    // eye − look_at = (0, 2, 6.5); angle offsets in the plane x = 0 and out of it.
    let view = glam::DVec3::new(0.0, -2.0, -6.5);
    let tilted = |angle: f64| {
        // Rotate the view direction about the x axis by `angle`.
        let (s, c) = angle.sin_cos();
        glam::DVec3::new(view.x, c * view.y - s * view.z, s * view.y + c * view.z)
    };
    let cases = [
        ("up = view direction", view, false),
        ("up = −view direction", -view, false),
        ("up = 2 × view direction", 2.0 * view, false),
        ("up 1e-4 rad from the view", tilted(1e-4), false),
        ("up 0.01 rad from the view", tilted(1e-2), true),
        ("up = +y", glam::DVec3::Y, true),
    ];
    for (name, up, ok) in cases {
        let text = SCENE.replace(
            "eye = [0, 1, 5]\nlook_at = [0, 0, 0]\n",
            &format!(
                "eye = [0, 2.6, 6.5]\nlook_at = [0, 0.6, 0]\nup = [{:e}, {:e}, {:e}]\n",
                up.x, up.y, up.z
            ),
        );
        let file = phongrt::description::SceneFile::parse(Path::new("cam.toml"), text).unwrap();
        match phongrt::scene::Scene::compile(&file) {
            Ok(_) => assert!(ok, "{name}: accepted"),
            Err(e) => {
                let msg = e.to_string();
                assert!(!ok, "{name}: refused: {msg}");
                assert!(
                    msg.contains("[camera]") && msg.contains("parallel"),
                    "{name}: {msg}"
                );
                assert_eq!(e.exit_code(), 2);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// 8. Non-finite results
// ---------------------------------------------------------------------------------------------------

/// Inputs whose lighting must overflow f32 are refused before rendering, naming the light or material;
/// an overflow the input does not predict (attenuation without a constant term) is counted: the
/// stats line and the batch summary give the number of non-finite pixels, equal to the count in the
/// EXR read back.
#[test]
fn non_finite_results_are_refused_or_reported() {
    let dir = TestDir::new("nonfinite");
    let refused = [
        (
            "attenuation constant 1e-45",
            SCENE.replace(
                "position = [2, 4, 3]\n",
                "position = [2, 4, 3]\nattenuation = [1e-45, 0, 0]\n",
            ),
            "light[0]",
        ),
        (
            "material diffuse 3e38 under a light of 3e38",
            SCENE.replace(
                "position = [2, 4, 3]\n",
                "position = [2, 4, 3]\ndiffuse = [3e38, 3e38, 3e38]\n",
            ) + "[[material]]\nname = \"hot\"\ndiffuse = [3e38, 1, 1]\n"
                + "[[object]]\nkind = \"sphere\"\ncenter = [3, 0, 0]\nradius = 1\nmaterial = \"hot\"\n",
            "material 1",
        ),
        (
            "emission 2e38 summed over 4 samples",
            SCENE.replace("height = 12\n", "height = 12\nsamples = 4\n")
                + "[[material]]\nname = \"glow\"\nemission = [2e38, 0, 0]\n"
                + "[[object]]\nkind = \"sphere\"\ncenter = [3, 0, 0]\nradius = 1\nmaterial = \"glow\"\n",
            "samples",
        ),
    ];
    for (name, text, needle) in refused {
        let scene = dir.write("bad.toml", &text);
        let o = run(
            &dir.path,
            &[os("render"), scene.as_os_str(), os("-o"), os("bad.exr")],
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle) && err.contains("f32"), "{name}: {err}");
        assert!(!dir.join("bad.exr").exists());
    }
    // Quadratic attenuation 1e-30 with no constant term: 1/(1e-30·d²) ≈ 1e29 near the light, times a
    // diffuse of 1e10: beyond f32 on the lit side, not predictable from the values alone. The terms
    // and their sums saturate at the largest f32 (docs/precision.md), so no pixel is inf or NaN:
    // the lit side reads f32::MAX, and the non-finite count (stderr, summary) stays 0.
    let text = SCENE.replace(
        "position = [2, 4, 3]\n",
        "position = [2, 4, 3]\nattenuation = [0, 0, 1e-30]\ndiffuse = [1e10, 1e10, 1e10]\n",
    );
    let scene = dir.write("inf.toml", &text);
    let o = run(
        &dir.path,
        &[os("render"), scene.as_os_str(), os("-o"), os("inf.exr")],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    let data = read_exr(&dir.join("inf.exr")).unwrap();
    let n = data.width * data.height;
    let channel = |c: &str| data.channel(c).unwrap();
    let nonfinite = (0..n)
        .filter(|&i| {
            ["R", "G", "B", "A"]
                .iter()
                .any(|c| !channel(c)[i].is_finite())
        })
        .count();
    let saturated = (0..n).filter(|&i| channel("R")[i] == f32::MAX).count();
    assert_eq!(nonfinite, 0, "{err}");
    assert!(saturated > 0, "the scene was meant to overflow f32");
    assert!(!err.contains("non-finite"), "{err}");
    let o = run(
        &dir.path,
        &[os("batch"), scene.as_os_str(), os("-o"), os("bout")],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let json = std::fs::read_to_string(dir.join("bout/summary.json")).unwrap();
    assert!(json.contains("\"nonfinite_pixels\": 0"), "{json}");
    let csv = std::fs::read_to_string(dir.join("bout/summary.csv")).unwrap();
    assert!(
        csv.lines().next().unwrap().ends_with(",nonfinite_pixels"),
        "{csv}"
    );
    assert!(csv.lines().nth(1).unwrap().ends_with(",0"), "{csv}");
}

// ---------------------------------------------------------------------------------------------------
// 9. Bad MTL values
// ---------------------------------------------------------------------------------------------------

/// Every wrong value phongrt would use from an MTL file is an error naming the MTL file and its line
/// (exit 2); a `usemtl` that names no material is a warning naming it (exit 0). None passes silently.
#[test]
fn bad_mtl_values_are_errors_and_unknown_names_warnings() {
    let dir = TestDir::new("mtl");
    let cases = [
        ("Kd nan", "newmtl a\nKd nan 0.5 0.5\n", "line 2"),
        ("Kd 1e300", "newmtl a\nKd 1e300 0 0\n", "line 2"),
        ("Ns -5", "newmtl a\nKd 1 1 1\nNs -5\n", "line 3"),
        ("Ka inf", "newmtl a\nKa 0 inf 0\n", "line 2"),
        ("Kd short", "newmtl a\nKd 1 2\n", "line 2"),
        ("Ks word", "newmtl a\nKs 1 x 1\n", "line 2"),
    ];
    dir.write("m.obj", format!("mtllib m.mtl\nusemtl a\n{TRIANGLE_OBJ}"));
    let scene = dir.write("s.toml", mesh_scene("m.obj"));
    for (name, mtl, line) in cases {
        dir.write("m.mtl", mtl);
        let o = run(
            &dir.path,
            &[os("render"), scene.as_os_str(), os("-o"), os("o.exr")],
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        let key = name.split(' ').next().unwrap();
        assert!(
            err.contains("m.mtl")
                && err.contains(line)
                && err.contains(key)
                && err.contains("m.obj"),
            "{name}: {err}"
        );
    }
    dir.write("m.mtl", "newmtl a\nKd 0.5 0.5 0.5\nNs 10\n");
    dir.write(
        "m.obj",
        format!("mtllib m.mtl\nusemtl nowhere\n{TRIANGLE_OBJ}"),
    );
    let o = run(
        &dir.path,
        &[os("render"), scene.as_os_str(), os("-o"), os("o.exr")],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(0), "{err}");
    assert!(
        err.contains("warning") && err.contains("usemtl 'nowhere'"),
        "{err}"
    );
    // A defined one gives no warning.
    dir.write("m.obj", format!("mtllib m.mtl\nusemtl a\n{TRIANGLE_OBJ}"));
    let o = run(
        &dir.path,
        &[os("render"), scene.as_os_str(), os("-o"), os("o.exr")],
    );
    assert_eq!(o.status.code(), Some(0));
    assert!(!stderr(&o).contains("warning"), "{}", stderr(&o));
}

// ---------------------------------------------------------------------------------------------------
// 10. Smaller cases: OUTDIR on a read-only file system, --threads, fog keys, outputs that are inputs
// ---------------------------------------------------------------------------------------------------

/// OUTDIR whose parent exists but cannot take a folder (a read-only or pseudo file system) is an
/// I/O failure, exit 1, not bad input.
#[test]
fn outdir_that_cannot_be_created_is_exit_1() {
    let dir = TestDir::new("outdir");
    let scene = dir.write("a.toml", SCENE);
    // /proc refuses new folders for everyone, root included.
    let o = run(
        &dir.path,
        &[
            os("batch"),
            scene.as_os_str(),
            os("-o"),
            os("/proc/phongrt-test-outdir"),
        ],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("/proc/phongrt-test-outdir"), "{err}");
}

/// `--threads` above 1024 is refused at once (exit 2) by every command that takes it.
#[test]
fn threads_have_an_upper_bound() {
    let dir = TestDir::new("threads");
    let scene = dir.write("a.toml", SCENE);
    let s = scene.as_os_str();
    let cases: [(&str, Vec<&OsStr>); 3] = [
        (
            "render",
            vec![
                os("render"),
                s,
                os("-o"),
                os("o.exr"),
                os("--threads"),
                os("20000"),
            ],
        ),
        (
            "batch",
            vec![
                os("batch"),
                s,
                os("-o"),
                os("out"),
                os("--threads"),
                os("1025"),
            ],
        ),
        (
            "report",
            vec![
                os("report"),
                s,
                os("-o"),
                os("rep"),
                os("--threads"),
                os("20000"),
            ],
        ),
    ];
    for (name, args) in cases {
        let o = run_bounded(cmd(&dir.path, &args), Duration::from_secs(10));
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(
            err.contains("--threads") && err.contains("1024"),
            "{name}: {err}"
        );
    }
    assert_eq!(files(&dir.path), BTreeSet::from([PathBuf::from("a.toml")]));
}

/// A `[fog]` key that the chosen mode ignores is refused, naming the key and the mode.
#[test]
fn fog_keys_must_apply_to_the_mode() {
    let cases = [
        (
            "mode = \"linear\"\nstart = 1\nend = 5\ndensity = 0.3\n",
            Some("density"),
        ),
        ("mode = \"exp\"\nstart = 1\n", Some("start")),
        ("mode = \"exp2\"\nend = 5\ndensity = 0.3\n", Some("end")),
        ("start = 1\nend = 5\n", Some("start")),
        ("mode = \"linear\"\nstart = 1\nend = 5\n", None),
        ("mode = \"exp2\"\ndensity = 0.3\n", None),
        ("density = 0.3\ncolor = [1, 1, 1]\n", None),
    ];
    for (keys, bad) in cases {
        let text = format!("{SCENE}[fog]\n{keys}");
        let file = phongrt::description::SceneFile::parse(Path::new("fog.toml"), text).unwrap();
        match (phongrt::scene::Scene::compile(&file), bad) {
            (Ok(_), None) => {}
            (Err(e), Some(key)) => {
                let msg = e.to_string();
                assert!(
                    msg.contains("[fog]")
                        && msg.contains(&format!("`{key}`"))
                        && msg.contains("mode"),
                    "{keys:?}: {msg}"
                );
            }
            (r, _) => panic!("{keys:?}: {:?}", r.map(|_| ()).map_err(|e| e.to_string())),
        }
    }
}

/// `merge -o` and `diff -o`/`--png` naming one of their own inputs (by any spelling) are refused, and
/// the input keeps its bytes.
#[test]
fn outputs_that_are_inputs_are_refused() {
    let dir = TestDir::new("own-input");
    let scene = dir.write("a.toml", SCENE);
    let o = run(
        &dir.path,
        &[
            os("batch"),
            scene.as_os_str(),
            os("-o"),
            os("out"),
            os("--tiles"),
            os("2"),
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let t0 = dir.join("out/a.tile-0-0.exr");
    let t1 = dir.join("out/a.tile-1-0.exr");
    let (b0, b1) = (std::fs::read(&t0).unwrap(), std::fs::read(&t1).unwrap());
    let cases: [(&str, Vec<&OsStr>); 3] = [
        (
            "merge -o a tile",
            vec![
                os("merge"),
                t0.as_os_str(),
                t1.as_os_str(),
                os("-o"),
                os("out/./a.tile-1-0.exr"),
            ],
        ),
        (
            "diff -o A",
            vec![
                os("diff"),
                t0.as_os_str(),
                t1.as_os_str(),
                os("-o"),
                t0.as_os_str(),
            ],
        ),
        (
            "diff -o B by another path",
            vec![
                os("diff"),
                t0.as_os_str(),
                t1.as_os_str(),
                os("-o"),
                os("out/../out/a.tile-1-0.exr"),
            ],
        ),
    ];
    for (name, args) in cases {
        let o = run(&dir.path, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains("also an input"), "{name}: {err}");
        assert_eq!(std::fs::read(&t0).unwrap(), b0, "{name}");
        assert_eq!(std::fs::read(&t1).unwrap(), b1, "{name}");
    }
}
