//! Hostile cases of the third round, through the real binary: a degenerate-but-legal mesh, stop
//! signals during loading and building, memory estimates that follow the real size of an input,
//! file-size quotas, thread pools under a hostile environment, `sheet`'s arguments and folders,
//! deep `--set` keys, commands writing over their own inputs, outputs committed together, file
//! modes, and the small input checks. Each test is a table where there is more than one case; each
//! outcome is computed independently of phongrt's code (closed forms, the file system, exit codes).

mod common;

use common::TestDir;
use std::ffi::OsStr;
use std::io::Write;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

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
        "[image]\nwidth = 8\nheight = 6\n[camera]\neye = [0, 0, 3]\nlook_at = [0, 0, 0]\nfov_y = 50\n\
         [[light]]\nkind = \"point\"\nposition = [0, 0, 3]\n\
         [[object]]\nkind = \"mesh\"\nfile = \"{obj}\"\n"
    )
}

fn os(s: &str) -> &OsStr {
    OsStr::new(s)
}

fn cmd(cwd: &Path, args: &[&OsStr]) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_phongrt"));
    c.args(args)
        .current_dir(cwd)
        .env_remove("RUST_BACKTRACE")
        .env_remove("RAYON_NUM_THREADS")
        .env_remove("PHONGRT_BVH")
        .stdin(Stdio::null());
    c
}

/// Waits for `child`; kills it and fails the test when it runs past `limit` (a hang).
fn wait_bounded(mut child: Child, limit: Duration, what: &str) -> Output {
    let t0 = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().unwrap();
            panic!(
                "{what}: still running after {limit:?}; stderr: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn spawn(mut c: Command) -> Child {
    c.stdout(Stdio::piped()).stderr(Stdio::piped());
    c.spawn().expect("cannot start phongrt")
}

fn run_bounded(c: Command, limit: Duration, what: &str) -> Output {
    wait_bounded(spawn(c), limit, what)
}

fn run(cwd: &Path, args: &[&OsStr]) -> Output {
    run_bounded(cmd(cwd, args), Duration::from_secs(60), "phongrt")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `c` with a resource limit set in the child before it starts.
fn with_rlimit(mut c: Command, resource: libc::__rlimit_resource_t, limit: u64) -> Command {
    use std::os::unix::process::CommandExt;
    // SAFETY: setrlimit is async-signal-safe; nothing else runs between fork and exec.
    unsafe {
        c.pre_exec(move || {
            let lim = libc::rlimit {
                rlim_cur: limit as libc::rlim_t,
                rlim_max: limit as libc::rlim_t,
            };
            if libc::setrlimit(resource, &lim) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    c
}

/// Hidden temporary files (`.NAME...tmp`) anywhere under `dir`.
fn temps(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let n = e.file_name().to_string_lossy().into_owned();
        if e.path().is_dir() {
            out.extend(temps(&e.path()));
        } else if n.starts_with('.') && n.ends_with(".tmp") {
            out.push(n);
        }
    }
    out
}

/// The vertices of a regular `n`-gon of radius 1 in the z = 0 plane, as OBJ `v` lines.
fn ngon_vertices(n: usize) -> String {
    let mut s = String::with_capacity(n * 30);
    for i in 0..n {
        let a = std::f64::consts::TAU * i as f64 / n as f64;
        s.push_str(&format!("v {} {} 0\n", a.cos(), a.sin()));
    }
    s
}

fn gzip(path: &Path, chunk: &[u8], times: usize) {
    let f = std::fs::File::create(path).unwrap();
    let mut gz = flate2::write::GzEncoder::new(f, flate2::Compression::fast());
    for _ in 0..times {
        gz.write_all(chunk).unwrap();
    }
    gz.finish().unwrap();
}

// ---------------------------------------------------------------------------------------------------
// A degenerate-but-legal mesh; stop signals during loading and building
// ---------------------------------------------------------------------------------------------------

/// One OBJ face of 400,000 vertices (a regular polygon: as a fan, 400k overlapping slivers, a BVH
/// build of 37 s to minutes) loads and builds in a time comparable with a normal mesh of as many
/// triangles (a grid), and its triangles cover exactly the polygon: their areas sum to the closed
/// form n/2·sin(2π/n), every triangle keeps the polygon's winding (+z), and there are n − 2.
#[test]
fn one_huge_polygon_builds_like_a_normal_mesh() {
    let dir = TestDir::new("huge-polygon");
    let n = 400_000usize;
    let mut face = String::from("f");
    for i in 1..=n {
        face.push_str(&format!(" {i}"));
    }
    let polygon = dir.write("polygon.obj", ngon_vertices(n) + &face + "\n");
    // The normal mesh: a 500 x 400 grid of quads, 400,000 triangles.
    let (gx, gy) = (500usize, 400usize);
    let mut grid = String::new();
    for j in 0..=gy {
        for i in 0..=gx {
            grid.push_str(&format!(
                "v {} {} 0\n",
                i as f64 / gx as f64,
                j as f64 / gy as f64
            ));
        }
    }
    for j in 0..gy {
        for i in 0..gx {
            let a = j * (gx + 1) + i + 1;
            grid.push_str(&format!(
                "f {} {} {} {}\n",
                a,
                a + 1,
                a + gx + 2,
                a + gx + 1
            ));
        }
    }
    dir.write("grid.obj", grid);

    // The triangulation, checked with the library's loader.
    let mesh = phongrt::scene::mesh::TriMesh::load_obj(&polygon).unwrap();
    assert_eq!(mesh.triangles.len(), n - 2);
    let mut area = 0.0f64;
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| mesh.exact[i as usize]);
        let cross = (b - a).cross(c - a);
        assert!(cross.z >= 0.0 && cross.x == 0.0 && cross.y == 0.0, "{t:?}");
        area += 0.5 * cross.z;
    }
    let want = n as f64 / 2.0 * (std::f64::consts::TAU / n as f64).sin();
    assert!(
        (area - want).abs() < 1e-9 * want,
        "area {area}, polygon {want}"
    );

    // Both renders through the binary; the polygon within 5× the grid's time (+2 s for noise).
    let mut seconds = Vec::new();
    for obj in ["grid.obj", "polygon.obj"] {
        let scene = dir.write(&format!("{obj}.toml"), mesh_scene(obj));
        let t0 = Instant::now();
        let o = run_bounded(
            cmd(
                &dir.path,
                &[os("render"), scene.as_os_str(), os("-o"), os("out.exr")],
            ),
            Duration::from_secs(120),
            obj,
        );
        assert_eq!(o.status.code(), Some(0), "{obj}: {}", stderr(&o));
        seconds.push(t0.elapsed().as_secs_f64());
    }
    assert!(
        seconds[1] < 5.0 * seconds[0] + 2.0,
        "the polygon took {:.2} s, the grid of as many triangles {:.2} s",
        seconds[1],
        seconds[0]
    );
}

/// SIGTERM while an OBJ is being decompressed and parsed, and while a BVH is being built (100k
/// separate sliver triangles of a fan, which obvhs builds for a minute), ends the render within a
/// second with exit code 130 and no output.
#[test]
fn stop_signals_end_loading_and_building_promptly() {
    let dir = TestDir::new("stop-long-phases");
    // 100 MB of vertex lines, gzipped: decompressing and parsing them takes seconds.
    gzip(
        &dir.join("long.obj.gz"),
        &b"v 0.5 0.25 0.125\n".repeat(1 << 16),
        96,
    );
    let n = 100_000usize;
    let mut slivers = ngon_vertices(n);
    for i in 2..n {
        slivers.push_str(&format!("f 1 {i} {}\n", i + 1));
    }
    dir.write("slivers.obj", slivers);
    // (case, the OBJ, how long after the start the signal is sent)
    let cases = [
        ("loading a gzipped OBJ", "long.obj.gz", 400u64),
        ("building the BVH of slivers", "slivers.obj", 2500),
    ];
    for (case, obj, delay) in cases {
        let scene = dir.write("scene.toml", mesh_scene(obj));
        let child = spawn(cmd(
            &dir.path,
            &[os("render"), scene.as_os_str(), os("-o"), os("stop.exr")],
        ));
        std::thread::sleep(Duration::from_millis(delay));
        let pid = child.id() as libc::pid_t;
        // SAFETY: kill(2) on the child this test started.
        unsafe { libc::kill(pid, libc::SIGTERM) };
        let t0 = Instant::now();
        let o = wait_bounded(child, Duration::from_secs(20), case);
        let took = t0.elapsed();
        assert_eq!(o.status.code(), Some(130), "{case}: {}", stderr(&o));
        assert!(
            took < Duration::from_millis(1500),
            "{case}: exited {took:?} after SIGTERM"
        );
        assert!(stderr(&o).contains("interrupted"), "{case}: {}", stderr(&o));
        assert!(
            !dir.join("stop.exr").exists() && temps(&dir.path).is_empty(),
            "{case}"
        );
    }
}

// ---------------------------------------------------------------------------------------------------
// Memory estimates from the real size
// ---------------------------------------------------------------------------------------------------

/// Inputs whose memory the file size does not tell, under `ulimit -v`: a gzipped OBJ that expands
/// 180 times, an OBJ of a million one-triangle groups (some 50 times its text), and a 400-byte tile
/// that claims a 30000² image. Each is a clear error naming the file (the limit for the first two,
/// exit code 1; the tiles that cannot cover their image for the third, exit code 2), not an
/// allocator abort; nothing is written.
#[test]
fn memory_estimates_follow_the_real_size() {
    let dir = TestDir::new("memory-real-size");
    gzip(&dir.join("bomb.obj.gz"), &b"v 0 0 0\n".repeat(1 << 20), 40);
    let mut groups = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
    for i in 0..1_000_000 {
        groups.push_str(&format!("g g{i}\nf 1 2 3\n"));
    }
    dir.write("groups.obj", groups);
    // A tile of a 30000x30000 image in a 30000x30000 grid: one pixel of data.
    let mut film = phongrt::film::Film::new(1, 1);
    film.rgba[0] = [0.5, 0.5, 0.5, 1.0];
    let ints = [
        ("phongrt.tile.rows", 30000),
        ("phongrt.tile.cols", 30000),
        ("phongrt.tile.row", 0),
        ("phongrt.tile.col", 0),
    ];
    let place = phongrt::film::Placement {
        origin: (0, 0),
        full: Some((30000, 30000)),
        ints: ints.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    };
    phongrt::film::stage_exr_placed(&dir.join("tile.exr"), &film, &Vec::new(), &place)
        .unwrap()
        .commit()
        .unwrap();
    let mib = 1u64 << 20;
    // (case, arguments, RLIMIT_AS, exit code, words the message must hold)
    type Case<'a> = (&'a str, Vec<&'a str>, u64, i32, [&'a str; 2]);
    let cases: [Case; 3] = [
        (
            "a gzipped OBJ that expands to 320 MB",
            vec!["render", "bomb.toml", "-o", "out.exr"],
            700 * mib,
            1,
            ["bomb.obj.gz", "RLIMIT_AS"],
        ),
        (
            "an OBJ of a million tiny groups",
            vec!["render", "groups.toml", "-o", "out.exr"],
            700 * mib,
            1,
            ["groups.obj", "RLIMIT_AS"],
        ),
        (
            "merge of a 400-byte tile claiming 30000x30000",
            vec!["merge", "tile.exr", "-o", "out.exr"],
            2048 * mib,
            2,
            ["tile.exr", "cannot cover"],
        ),
    ];
    dir.write("bomb.toml", mesh_scene("bomb.obj.gz"));
    dir.write("groups.toml", mesh_scene("groups.obj"));
    for (case, args, limit, code, words) in cases {
        let args: Vec<&OsStr> = args.iter().map(|a| os(a)).collect();
        let c = with_rlimit(cmd(&dir.path, &args), libc::RLIMIT_AS, limit);
        let o = run_bounded(c, Duration::from_secs(60), case);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{case}: {err}");
        for w in words {
            assert!(err.contains(w), "{case}: no `{w}` in: {err}");
        }
        assert!(
            !err.contains("memory allocation") && !err.contains("internal failure"),
            "{case}: {err}"
        );
        assert!(
            !dir.join("out.exr").exists() && temps(&dir.path).is_empty(),
            "{case}"
        );
    }
}

// ---------------------------------------------------------------------------------------------------
// File-size quota; thread pools
// ---------------------------------------------------------------------------------------------------

/// Under `ulimit -f` (RLIMIT_FSIZE) too small for the output, the write fails as an ordinary I/O
/// error (exit code 1, a message naming the file) instead of SIGXFSZ killing the process; the
/// temporary is removed and an existing output is left as it was.
#[test]
fn a_file_size_quota_is_an_ordinary_error() {
    let dir = TestDir::new("fsize");
    let scene = dir.write(
        "s.toml",
        SCENE.replace("width = 16\nheight = 12", "width = 64\nheight = 48"),
    );
    let old = dir.write("out.exr", "old bytes");
    let c = cmd(
        &dir.path,
        &[os("render"), scene.as_os_str(), os("-o"), os("out.exr")],
    );
    let o = run_bounded(
        with_rlimit(c, libc::RLIMIT_FSIZE, 4096),
        Duration::from_secs(60),
        "fsize",
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err} (signal {:?})", {
        use std::os::unix::process::ExitStatusExt;
        o.status.signal()
    });
    assert!(
        err.contains("out.exr") && err.contains("too large"),
        "{err}"
    );
    assert_eq!(std::fs::read(&old).unwrap(), b"old bytes");
    assert!(temps(&dir.path).is_empty(), "{:?}", temps(&dir.path));
}

/// The number of threads of process `pid` (from /proc).
fn threads_of(pid: u32) -> Option<usize> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("Threads:"))?
        .trim()
        .parse()
        .ok()
}

/// `RAYON_NUM_THREADS=8000` starts no 8000 threads: with `--threads 1` the process has a handful
/// while it builds a BVH (rayon's global pool, which obvhs uses, is bounded too), and without
/// `--threads` no more than the CPUs it may use and a few helpers; renders finish.
#[test]
fn thread_pools_are_bounded_whatever_the_environment_says() {
    let dir = TestDir::new("threads");
    let n = 30_000usize;
    let mut slivers = ngon_vertices(n);
    for i in 2..n {
        slivers.push_str(&format!("f 1 {i} {}\n", i + 1));
    }
    dir.write("slivers.obj", slivers);
    dir.write("slow.toml", mesh_scene("slivers.obj"));
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    // (case, --threads, the most threads the process may have)
    let cases = [("--threads 1", Some("1"), 8), ("default", None, cpus + 8)];
    for (case, threads, most) in cases {
        let mut args = vec![os("render"), os("slow.toml"), os("-o"), os("t.exr")];
        if let Some(t) = threads {
            args.extend([os("--threads"), os(t)]);
        }
        let mut c = cmd(&dir.path, &args);
        c.env("RAYON_NUM_THREADS", "8000");
        let child = spawn(c);
        std::thread::sleep(Duration::from_millis(700));
        let seen = threads_of(child.id());
        // SAFETY: kill(2) on the child this test started.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let o = wait_bounded(child, Duration::from_secs(30), case);
        assert!(
            matches!(o.status.code(), Some(0 | 130)),
            "{case}: {}",
            stderr(&o)
        );
        let seen = seen.expect("the render was still running after 0.7 s");
        assert!(seen <= most, "{case}: {seen} threads (at most {most})");
    }
    // A small render under the same environment completes.
    let scene = dir.write("s.toml", SCENE);
    let mut c = cmd(
        &dir.path,
        &[
            os("render"),
            scene.as_os_str(),
            os("-o"),
            os("s.exr"),
            os("--threads"),
            os("1"),
        ],
    );
    c.env("RAYON_NUM_THREADS", "8000");
    let o = run_bounded(c, Duration::from_secs(30), "small render");
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

// ---------------------------------------------------------------------------------------------------
// sheet; deep --set keys
// ---------------------------------------------------------------------------------------------------

/// `sheet --tile-width` beyond its cap is exit code 2 with a message (it overflowed u32 and
/// panicked); a folder with a symbolic link to itself and a second link to one image lists each
/// image once (it listed one image 41 times).
#[test]
fn sheet_bounds_its_width_and_lists_each_file_once() {
    let dir = TestDir::new("sheet");
    let scene = dir.write("s.toml", SCENE);
    std::fs::create_dir_all(dir.join("deck/sub")).unwrap();
    for out in ["deck/a.exr", "deck/sub/b.exr"] {
        let o = run(
            &dir.path,
            &[os("render"), scene.as_os_str(), os("-o"), os(out)],
        );
        assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    }
    std::os::unix::fs::symlink(".", dir.join("deck/loop")).unwrap();
    std::os::unix::fs::symlink("..", dir.join("deck/sub/up")).unwrap();
    std::os::unix::fs::symlink("a.exr", dir.join("deck/again.exr")).unwrap();
    // (case, extra arguments, exit code, words of the message)
    let cases: [(&str, &[&str], i32, &str); 3] = [
        (
            "--tile-width 4294967295",
            &["--tile-width", "4294967295"],
            2,
            "--tile-width",
        ),
        (
            "--tile-width 100000",
            &["--tile-width", "100000"],
            2,
            "--tile-width",
        ),
        (
            "links to folders above and to a file",
            &[],
            0,
            "sheet of 2 tiles",
        ),
    ];
    for (case, extra, code, words) in cases {
        let mut args = vec![os("sheet"), os("deck"), os("-o"), os("sheet.png")];
        args.extend(extra.iter().map(|a| os(a)));
        let o = run_bounded(cmd(&dir.path, &args), Duration::from_secs(30), case);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(code), "{case}: {err}");
        assert!(
            err.contains(words) && !err.contains("panicked"),
            "{case}: {err}"
        );
    }
}

/// A `--set` key 30,000 levels deep is refused with a message (exit code 2), as a deeply nested file
/// is; it overflowed the stack.
#[test]
fn deep_set_keys_are_refused() {
    let dir = TestDir::new("deep-set");
    let scene = dir.write("s.toml", SCENE);
    let key = vec!["a"; 30_000].join(".");
    let set = format!("{key}=1");
    let o = run(
        &dir.path,
        &[
            os("render"),
            scene.as_os_str(),
            os("--set"),
            os(&set),
            os("-o"),
            os("d.exr"),
        ],
    );
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{}", &err[..err.len().min(400)]);
    assert!(
        err.contains("30000 levels") && err.len() < 2000,
        "{}",
        &err[..err.len().min(400)]
    );
}

// ---------------------------------------------------------------------------------------------------
// Outputs: never an input, committed together, modes kept
// ---------------------------------------------------------------------------------------------------

/// No command writes over one of its inputs, however the path names it (the same name, a symbolic
/// link, a hard link): a scene or mesh named like `render`'s output, `report --keep-images` over its
/// `--reference`, `summary -o` over one of its shards. Exit code 2, the input unchanged.
#[test]
fn commands_refuse_to_overwrite_their_inputs() {
    let dir = TestDir::new("inputs-as-outputs");
    dir.write("s.exr", SCENE);
    std::fs::hard_link(dir.join("s.exr"), dir.join("hard.exr")).unwrap();
    std::os::unix::fs::symlink("s.exr", dir.join("soft.exr")).unwrap();
    dir.write("m.exr", "v -1 -1 0\nv 1 -1 0\nv 0 1 0\nf 1 2 3\n");
    dir.write("mesh.toml", mesh_scene("m.exr"));
    dir.write("r.toml", SCENE);
    std::fs::create_dir(dir.join("rep")).unwrap();
    let o = run(
        &dir.path,
        &[
            os("render"),
            os("r.toml"),
            os("-o"),
            os("rep/phong-1spp.exr"),
        ],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let o = run(
        &dir.path,
        &[
            os("batch"),
            os("r.toml"),
            os("-o"),
            os("b"),
            os("--shard"),
            os("0/1"),
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let shard = std::fs::read_dir(dir.join("b"))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "json"))
        .expect("a shard summary");
    let shard = shard
        .strip_prefix(&dir.path)
        .unwrap()
        .to_str()
        .unwrap()
        .to_string();
    // (case, arguments, the input that must stay as it was)
    let cases: [(&str, Vec<&str>, &str); 6] = [
        (
            "render s.exr -o s.exr",
            vec!["render", "s.exr", "-o", "s.exr"],
            "s.exr",
        ),
        (
            "render s.exr -o via a symlink",
            vec!["render", "s.exr", "-o", "soft.exr"],
            "s.exr",
        ),
        (
            "render s.exr -o via a hard link",
            vec!["render", "s.exr", "-o", "hard.exr"],
            "s.exr",
        ),
        (
            "render with the mesh as the output",
            vec!["render", "mesh.toml", "-o", "m.exr"],
            "m.exr",
        ),
        (
            "report --keep-images over --reference",
            vec![
                "report",
                "r.toml",
                "-o",
                "rep",
                "--keep-images",
                "--reference",
                "rep/phong-1spp.exr",
            ],
            "rep/phong-1spp.exr",
        ),
        (
            "summary -o one of its shards",
            vec!["summary", &shard, "-o", &shard],
            &shard,
        ),
    ];
    for (case, args, input) in &cases {
        let before = std::fs::read(dir.join(input)).unwrap();
        let args: Vec<&OsStr> = args.iter().map(|a| os(a)).collect();
        let o = run(&dir.path, &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{case}: {err}");
        assert!(err.contains("also an input"), "{case}: {err}");
        assert_eq!(
            std::fs::read(dir.join(input)).unwrap(),
            before,
            "{case}: the input changed"
        );
    }
}

/// `render -o o.exr --png p.png` where the PNG cannot be moved into place (an immutable file): the
/// run fails (exit code 1) and the EXR it had already replaced is put back; no temporary or backup
/// is left. Needs `chattr +i` (skipped, saying so, where the file system or the user cannot).
#[test]
fn outputs_of_one_run_are_committed_together() {
    let dir = TestDir::new("commit-together");
    let scene = dir.write("s.toml", SCENE);
    dir.write("o.exr", "the old EXR");
    let png = dir.write("p.png", "the old PNG");
    let immutable = |on: bool| {
        Command::new("chattr")
            .arg(if on { "+i" } else { "-i" })
            .arg(&png)
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if !immutable(true) {
        eprintln!("skipped: chattr +i is not available here");
        return;
    }
    let o = run(
        &dir.path,
        &[
            os("render"),
            scene.as_os_str(),
            os("-o"),
            os("o.exr"),
            os("--png"),
            os("p.png"),
        ],
    );
    immutable(false);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(err.contains("p.png"), "{err}");
    assert_eq!(std::fs::read(dir.join("o.exr")).unwrap(), b"the old EXR");
    assert_eq!(std::fs::read(&png).unwrap(), b"the old PNG");
    assert!(temps(&dir.path).is_empty(), "{:?}", temps(&dir.path));
}

/// A replaced output keeps its permission bits (0600 stays 0600, not the umask's 0644); a read-only
/// one (0444) is replaced, stays 0444, and a warning says so.
#[test]
fn replaced_outputs_keep_their_mode() {
    let dir = TestDir::new("modes");
    let scene = dir.write("s.toml", SCENE);
    // (mode before, whether a warning names it)
    for (mode, warned) in [(0o600u32, false), (0o640, false), (0o444, true)] {
        let out = dir.write("o.exr", "old");
        std::fs::set_permissions(&out, std::fs::Permissions::from_mode(mode)).unwrap();
        let o = run(
            &dir.path,
            &[os("render"), scene.as_os_str(), os("-o"), os("o.exr")],
        );
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(0), "{mode:o}: {err}");
        assert_ne!(
            std::fs::read(&out).unwrap(),
            b"old",
            "{mode:o}: not replaced"
        );
        let now = std::fs::metadata(&out).unwrap().permissions().mode() & 0o7777;
        assert_eq!(now, mode, "{mode:o} became {now:o}");
        assert_eq!(err.contains("read-only"), warned, "{mode:o}: {err}");
        std::fs::set_permissions(&out, std::fs::Permissions::from_mode(0o644)).unwrap();
        std::fs::remove_file(&out).unwrap();
    }
}

// ---------------------------------------------------------------------------------------------------
// Small input checks
// ---------------------------------------------------------------------------------------------------

/// Each is refused before any work with exit code 2 and a message that names the problem in plain
/// words: a header over 1 MiB (30,000 legal `--set` flags), `--exposure` not finite or out of range,
/// `PHONGRT_BVH` not UTF-8, job-list outputs `x.exr` and `x.exr/y.exr`, names equal under Unicode
/// normalisation, a 20-digit integer, `--set` into an array value, an output folder that is a file.
#[test]
fn small_input_checks() {
    let dir = TestDir::new("small-checks");
    dir.write("s.toml", SCENE);
    dir.write("afile", "not a folder");
    dir.write(
        "list.txt",
        "s.toml output=x.exr\ns.toml output=x.exr/y.exr\n",
    );
    dir.write(
        "nfc.txt",
        "s.toml output=caf\u{e9}.exr\ns.toml output=cafe\u{301}.exr\n",
    );
    let many: Vec<String> = (0..30_000)
        .map(|i| format!("camera.fov_y={}.0000000000000000000000000000", 30 + i % 7))
        .collect();
    let mut header_args = vec!["render", "s.toml", "-o", "h.exr"];
    for m in &many {
        header_args.push("--set");
        header_args.push(m);
    }
    let bad_utf8 = {
        use std::os::unix::ffi::OsStrExt;
        OsStr::from_bytes(b"\xff")
    };
    // (case, arguments, PHONGRT_BVH, words of the message, words it must not hold)
    type Case<'a> = (&'a str, Vec<&'a str>, Option<&'a OsStr>, &'a str, &'a str);
    let cases: Vec<Case> = vec![
        (
            "a header over 1 MiB",
            header_args.clone(),
            None,
            "EXR header",
            "Mrays",
        ),
        (
            "--exposure nan",
            vec![
                "render",
                "s.toml",
                "-o",
                "e.exr",
                "--png",
                "e.png",
                "--exposure",
                "nan",
            ],
            None,
            "finite",
            "Mrays",
        ),
        (
            "--exposure 1e39",
            vec![
                "render",
                "s.toml",
                "-o",
                "e.exr",
                "--png",
                "e.png",
                "--exposure",
                "1e39",
            ],
            None,
            "finite",
            "Mrays",
        ),
        (
            "--exposure inf",
            vec![
                "render",
                "s.toml",
                "-o",
                "e.exr",
                "--png",
                "e.png",
                "--exposure",
                "inf",
            ],
            None,
            "finite",
            "Mrays",
        ),
        (
            "PHONGRT_BVH=\\xff",
            vec!["render", "s.toml", "-o", "b.exr"],
            Some(bad_utf8),
            "PHONGRT_BVH",
            "Mrays",
        ),
        (
            "job list x.exr and x.exr/y.exr",
            vec!["batch", "list.txt", "-o", "out"],
            None,
            "needs a folder x.exr",
            "rendered",
        ),
        (
            "job list café NFC and NFD",
            vec!["batch", "nfc.txt", "-o", "out"],
            None,
            "collides",
            "rendered",
        ),
        (
            "a 20-digit integer",
            vec![
                "render",
                "s.toml",
                "--set",
                "image.width=99999999999999999999",
                "-o",
                "i.exr",
            ],
            None,
            "beyond 64 bits",
            "i128",
        ),
        (
            "--set into an array value",
            vec!["render", "s.toml", "--set", "camera.eye.x=1", "-o", "a.exr"],
            None,
            "is a value (an array), not a table",
            "[[eye]]",
        ),
        (
            "an output folder that is a file",
            vec!["render", "s.toml", "-o", "afile/x.exr"],
            None,
            "afile is not a folder",
            "does not exist",
        ),
    ];
    for (case, args, bvh, words, not) in cases {
        let args: Vec<&OsStr> = args.iter().map(|a| os(a)).collect();
        let mut c = cmd(&dir.path, &args);
        if let Some(v) = bvh {
            c.env("PHONGRT_BVH", v);
        }
        let o = run_bounded(c, Duration::from_secs(60), case);
        let err = stderr(&o);
        let short = &err[..err.len().min(600)];
        assert_eq!(o.status.code(), Some(2), "{case}: {short}");
        assert!(err.contains(words), "{case}: no `{words}` in {short}");
        assert!(!err.contains(not), "{case}: `{not}` in {short}");
        for f in [
            "h.exr",
            "e.exr",
            "e.png",
            "b.exr",
            "i.exr",
            "a.exr",
            "out/x.exr",
            "out/café.exr",
        ] {
            assert!(!dir.join(f).exists(), "{case}: {f} was written");
        }
    }
}
