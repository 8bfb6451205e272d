//! The cluster path, run for real where it can be:
//!
//! - `slurm_array_equals_local_batch_and_resumes_after_scancel`: starts a private one-node Slurm
//!   cluster with deploy/slurm/local-cluster.sh (a state folder in the test's temporary folder, its own
//!   munge key and socket, two free ports: the machine's /etc/slurm and /etc/munge, checked before and
//!   after, are never touched), checks the script's --help, refusal and death reports, submits deploy/slurm/phongrt-array.sbatch over scenes/ and over
//!   one large tiled scene, and checks every output against a single-machine batch pixel for pixel;
//!   then cancels one array task mid-render, resubmits, and checks that `--skip-existing` finishes the
//!   rest (and the merge job the tiles) with identical outputs. It needs root and Debian's slurm-wlm
//!   and munge; without them it is skipped with the reason printed, unless PHONGRT_REQUIRE_SLURM is set
//!   (`.ci/run` sets it after installing them), when it fails instead.
//! - `phongrt summary` joins shards' summaries and names missing, failed and interrupted shards.
//! - deploy/k8s/indexed-job.yaml is consistent: completions = shards, the shard from
//!   JOB_COMPLETION_INDEX, threads = CPU limit, memory request ≥ phongrt's memory estimate for the
//!   scenes the image carries.

mod common;

use common::TestDir;
use phongrt::film::read_exr;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_phongrt")
}

fn run(cmd: &mut Command) -> Output {
    cmd.output()
        .unwrap_or_else(|e| panic!("cannot run {cmd:?}: {e}"))
}

fn show(o: &Output) -> String {
    format!(
        "exit {:?}\nstdout:\n{}\nstderr:\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn ok(o: Output) -> Output {
    assert!(o.status.success(), "{}", show(&o));
    o
}

/// Every `.exr` below `dir` (relative paths), with its channels as raw bits.
/// The `.toml` files below `dir` (hidden entries skipped, as `batch` does).
fn scene_files(dir: &Path) -> usize {
    let mut n = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            if e.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                n += 1;
            }
        }
    }
    n
}

fn exrs(dir: &Path) -> BTreeMap<String, Vec<(String, Vec<u32>)>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "exr") {
                let data = read_exr(&p).unwrap_or_else(|e| panic!("{e}"));
                let mut ch: Vec<(String, Vec<u32>)> = data
                    .channels
                    .iter()
                    .map(|(n, v)| (n.clone(), v.iter().map(|x| x.to_bits()).collect()))
                    .collect();
                ch.sort();
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.insert(rel, ch);
            }
        }
    }
    out
}

fn assert_same_images(
    want: &BTreeMap<String, Vec<(String, Vec<u32>)>>,
    got: &BTreeMap<String, Vec<(String, Vec<u32>)>>,
    what: &str,
) {
    assert_eq!(
        want.keys().collect::<Vec<_>>(),
        got.keys().collect::<Vec<_>>(),
        "{what}: the sets of outputs differ"
    );
    for (name, w) in want {
        let g = &got[name];
        assert_eq!(w.len(), g.len(), "{what}: {name}: channels");
        for ((wn, wv), (gn, gv)) in w.iter().zip(g) {
            assert_eq!(wn, gn, "{what}: {name}: channel names");
            let differ = wv.iter().zip(gv).filter(|(a, b)| a != b).count();
            assert!(
                wv.len() == gv.len() && differ == 0,
                "{what}: {name}: channel {wn}: {differ} of {} samples differ from the local batch",
                wv.len()
            );
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// Slurm
// ---------------------------------------------------------------------------------------------------

/// The test's private cluster: its state folder (slurm.conf, munge key and socket, pid files, spool,
/// logs) and ports, so that it never touches the machine's /etc/slurm, /etc/munge or a cluster that
/// runs there.
struct Private {
    dir: PathBuf,
    ports: String,
}

impl Private {
    /// `local-cluster.sh` for this cluster.
    fn script(&self) -> Command {
        let mut c = Command::new(repo().join("deploy/slurm/local-cluster.sh"));
        c.env("LOCAL_SLURM_DIR", &self.dir)
            .env("LOCAL_SLURM_PORTS", &self.ports)
            .env("LOCAL_SLURM_INSTALL", "0");
        c
    }

    /// A Slurm client command (sbatch, squeue, scancel) talking to this cluster.
    fn client(&self, program: &str) -> Command {
        let mut c = Command::new(program);
        c.env("SLURM_CONF", self.dir.join("slurm.conf"));
        c
    }

    /// The daemons that are up (`local-cluster.sh --running`).
    fn daemons_up(&self) -> Vec<String> {
        self.script()
            .arg("--running")
            .output()
            .map(|o| {
                String::from_utf8_lossy(&o.stdout)
                    .lines()
                    .map(str::to_string)
                    .collect()
            })
            .unwrap_or_default()
    }
}

/// The private cluster [`start_slurm`] started; dropped (at the test's end, or when it panics), it
/// stops every daemon of it again.
struct SlurmStarted(Private);

impl Drop for SlurmStarted {
    fn drop(&mut self) {
        match self.0.script().arg("--stop").output() {
            Ok(o) if o.status.success() => {}
            other => eprintln!(
                "could not stop the cluster in {}: {other:?}",
                self.0.dir.display()
            ),
        }
    }
}

/// Two TCP ports on 127.0.0.1 that nothing listens on now (the kernel's choice).
fn free_ports() -> (u16, u16) {
    let a = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let b = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    (
        a.local_addr().unwrap().port(),
        b.local_addr().unwrap().port(),
    )
}

/// The machine's Slurm and munge configuration: every file below /etc/slurm and /etc/munge with its
/// FNV-1a 64 hash, mode and size (absent files are absent).
fn machine_config() -> BTreeMap<String, (u64, u32, u64)> {
    use std::os::unix::fs::MetadataExt;
    let mut out = BTreeMap::new();
    let mut stack = vec![PathBuf::from("/etc/slurm"), PathBuf::from("/etc/munge")];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            let Ok(m) = std::fs::symlink_metadata(&p) else {
                continue;
            };
            if m.is_dir() {
                stack.push(p);
                continue;
            }
            let mut h = phongrt::util::hash::Fnv1a64::default();
            h.bytes(&std::fs::read(&p).unwrap_or_default());
            out.insert(p.display().to_string(), (h.0, m.mode(), m.len()));
        }
    }
    out
}

/// Starts the test's private cluster in `dir`, or says why it cannot (then the test is skipped, or
/// fails where PHONGRT_REQUIRE_SLURM is set). The guard stops it.
fn start_slurm(dir: &Path) -> Result<SlurmStarted, String> {
    let uid = Command::new("id")
        .arg("-u")
        .output()
        .map_err(|e| format!("cannot run id: {e}"))?;
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        return Err(
            "not root: local-cluster.sh starts munged, slurmctld and slurmd as root".into(),
        );
    }
    for tool in [
        "sbatch",
        "scancel",
        "squeue",
        "slurmctld",
        "slurmd",
        "munged",
    ] {
        let found = Command::new("sh")
            .args(["-c", &format!("command -v {tool}")])
            .output()
            .is_ok_and(|o| o.status.success());
        if !found {
            return Err(format!(
                "{tool} not installed (Debian: apt-get install slurm-wlm munge)"
            ));
        }
    }
    let (a, b) = free_ports();
    let cluster = Private {
        dir: dir.to_path_buf(),
        ports: format!("{a} {b}"),
    };
    let o = cluster
        .script()
        .output()
        .map_err(|e| format!("cannot run local-cluster.sh: {e}"))?;
    let started = SlurmStarted(cluster);
    if !o.status.success() {
        return Err(format!("local-cluster.sh failed: {}", show(&o)));
    }
    Ok(started)
}

/// sbatch with the array script's environment; logs go to `dir`.
fn sbatch(cluster: &Private, dir: &Path, env: &[(&str, String)], args: &[&str]) -> Command {
    let mut c = cluster.client("sbatch");
    c.current_dir(dir)
        .env("PHONGRT", bin())
        .envs(env.iter().map(|(k, v)| (*k, v.as_str())))
        .args(args)
        .arg(repo().join("deploy/slurm/phongrt-array.sbatch"));
    c
}

/// Waits until squeue lists no job matching `args` (e.g. `-j 12` or `-n name`).
fn wait_gone(cluster: &Private, args: &[&str], limit: Duration) {
    let start = Instant::now();
    loop {
        let o = run(cluster.client("squeue").arg("-h").args(args));
        if o.status.success() && o.stdout.iter().all(u8::is_ascii_whitespace) {
            return;
        }
        assert!(
            start.elapsed() < limit,
            "squeue {args:?} still lists jobs after {limit:?}:\n{}",
            show(&o)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn summary(out: &Path, join: &Path) -> (Output, serde_json::Value) {
    let mut files: Vec<PathBuf> = std::fs::read_dir(out)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| {
            let n = p.file_name().unwrap().to_string_lossy();
            n.starts_with("summary.shard-") && n.ends_with(".json")
        })
        .collect();
    files.sort();
    let o = run(Command::new(bin())
        .arg("summary")
        .args(&files)
        .arg("-o")
        .arg(join));
    let v = serde_json::from_str(&std::fs::read_to_string(join).unwrap_or_default())
        .unwrap_or(serde_json::Value::Null);
    (o, v)
}

#[test]
fn slurm_array_equals_local_batch_and_resumes_after_scancel() {
    let machine_before = machine_config();
    let dir = TestDir::new("slurm");
    let guard = match start_slurm(&dir.join("cluster")) {
        Ok(started) => started,
        Err(why) => {
            assert!(
                std::env::var_os("PHONGRT_REQUIRE_SLURM").is_none(),
                "PHONGRT_REQUIRE_SLURM is set but the local Slurm cluster cannot start: {why}"
            );
            eprintln!("skipped: {why}");
            return;
        }
    };
    let cluster = &guard.0;
    assert_eq!(
        cluster.daemons_up(),
        ["slurmd", "slurmctld", "munged"],
        "local-cluster.sh --running"
    );
    local_cluster_refuses_and_reports(cluster, &dir);
    let name = format!("phongrt-test-{}", std::process::id());
    let scenes = repo().join("scenes");
    // The large tiled scene: bunny-plane (1920x1080, 69k triangles) with 4 samples per pixel.
    let big = dir.write(
        "big.jobs",
        format!(
            "{} samples=4 output=big.exr\n",
            scenes.join("bench/bunny-plane.toml").display()
        ),
    );

    // 1. Single-machine reference batches.
    ok(run(Command::new(bin())
        .args(["batch", scenes.to_str().unwrap(), "-o"])
        .arg(dir.join("ref-scenes"))));
    ok(run(Command::new(bin())
        .args(["batch", big.to_str().unwrap(), "-o"])
        .arg(dir.join("ref-big"))));
    let ref_scenes = exrs(&dir.join("ref-scenes"));
    let ref_big = exrs(&dir.join("ref-big"));
    // One output per scene file under scenes/ (counted here from the folder itself).
    let scene_count = scene_files(&scenes);
    assert_eq!(ref_scenes.len(), scene_count, "{:?}", ref_scenes.keys());

    // 2. The array over scenes/, exactly as the README shows it, with sbatch --wait.
    let out_scenes = dir.join("out-scenes");
    let env = [
        ("INPUTS", scenes.display().to_string()),
        ("OUTDIR", out_scenes.display().to_string()),
    ];
    ok(run(&mut sbatch(
        cluster,
        &dir.path,
        &env,
        &[
            "--wait",
            "--array=0-2",
            &format!("--job-name={name}-scenes"),
        ],
    )));
    assert_same_images(&ref_scenes, &exrs(&out_scenes), "array over scenes/");
    let (o, joined) = summary(&out_scenes, &dir.join("scenes-all.json"));
    assert!(o.status.success(), "{}", show(&o));
    assert_eq!(joined["counts"]["rendered"], scene_count, "{joined}");
    assert_eq!(joined["shards"]["present"], serde_json::json!([0, 1, 2]));

    // 3. The tiled scene: 4x4 tiles over 3 tasks; task 1 (tiles 1, 4, 7, 10, 13 in row-major order)
    //    is cancelled once its first tile is written.
    let out_big = dir.join("out-big");
    let env = [
        ("INPUTS", big.display().to_string()),
        ("OUTDIR", out_big.display().to_string()),
        ("TILES", "4x4".to_string()),
    ];
    let job = format!("{name}-big");
    let o = ok(run(&mut sbatch(
        cluster,
        &dir.path,
        &env,
        &["--parsable", "--array=0-2", &format!("--job-name={job}")],
    )));
    let id = String::from_utf8_lossy(&o.stdout)
        .trim()
        .split(';')
        .next()
        .unwrap()
        .to_string();
    let first = out_big.join("big.tile-0-1.exr");
    let start = Instant::now();
    while !first.exists() {
        assert!(
            start.elapsed() < Duration::from_secs(180),
            "task 1 wrote no tile in 180 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    ok(run(cluster.client("scancel").arg(format!("{id}_1"))));
    wait_gone(cluster, &["-j", &id], Duration::from_secs(300));
    // The merge job depends on every task succeeding: Slurm cancels it (kill-on-invalid-dep).
    wait_gone(
        cluster,
        &["-n", &format!("{job}-merge")],
        Duration::from_secs(60),
    );
    assert!(
        !out_big.join("big.exr").exists(),
        "merged despite the cancel"
    );
    let shard1 = ["0-1", "1-0", "1-3", "2-2", "3-1"];
    let before: BTreeMap<String, Vec<u8>> = std::fs::read_dir(&out_big)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".exr"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    let missing: Vec<&str> = shard1
        .iter()
        .filter(|t| !before.contains_key(&format!("big.tile-{t}.exr")))
        .copied()
        .collect();
    assert!(
        !missing.is_empty(),
        "task 1 finished all its tiles before scancel took effect"
    );
    assert_eq!(before.len(), 16 - missing.len(), "{:?}", before.keys());
    let (o, joined) = summary(&out_big, &dir.join("big-cancelled.json"));
    assert_eq!(o.status.code(), Some(1), "{}", show(&o));
    assert_eq!(joined["shards"]["interrupted"], serde_json::json!([1]));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("interrupted shards: 1"),
        "{}",
        show(&o)
    );

    // 4. Resubmitted as is: --skip-existing renders only the missing tiles, the merge job joins them.
    ok(run(&mut sbatch(
        cluster,
        &dir.path,
        &env,
        &["--wait", "--array=0-2", &format!("--job-name={job}")],
    )));
    wait_gone(
        cluster,
        &["-n", &format!("{job}-merge")],
        Duration::from_secs(120),
    );
    let (o, joined) = summary(&out_big, &dir.join("big-all.json"));
    assert!(o.status.success(), "{}", show(&o));
    assert_eq!(
        joined["counts"]["rendered"],
        missing.len(),
        "only the cancelled task's missing tiles are rendered again: {joined}"
    );
    assert_eq!(joined["counts"]["skipped"], 16 - missing.len());
    for (file, bytes) in &before {
        assert!(
            std::fs::read(out_big.join(file)).unwrap() == *bytes,
            "{file} was rewritten"
        );
    }
    let merged: BTreeMap<_, _> = exrs(&out_big)
        .into_iter()
        .filter(|(k, _)| k == "big.exr")
        .collect();
    assert_same_images(
        &ref_big,
        &merged,
        "tiled array, cancelled and resumed, merged",
    );

    // 5. Stopped, the machine is as it was: no daemon of the test left, /etc/slurm and /etc/munge
    //    byte for byte (and mode) as before.
    let state = cluster.dir.clone();
    let ports = cluster.ports.clone();
    drop(guard);
    let after = Private { dir: state, ports };
    assert!(after.daemons_up().is_empty(), "{:?}", after.daemons_up());
    assert_eq!(
        machine_config(),
        machine_before,
        "the test changed /etc/slurm or /etc/munge"
    );
}

/// local-cluster.sh's own contract, around the running private `cluster`: `--help` is help; a second
/// cluster on the same ports is refused (a cluster it did not start runs there) and starts nothing;
/// a daemon that dies at once after its start is reported, not called "up".
fn local_cluster_refuses_and_reports(cluster: &Private, dir: &TestDir) {
    let script = repo().join("deploy/slurm/local-cluster.sh");
    let o = run(Command::new(&script).arg("--help"));
    assert!(o.status.success(), "{}", show(&o));
    let help = String::from_utf8_lossy(&o.stdout);
    assert!(
        help.contains("--stop") && help.contains("LOCAL_SLURM_DIR"),
        "{help}"
    );
    let o = run(Command::new(&script).arg("--start-please"));
    assert_eq!(o.status.code(), Some(2), "{}", show(&o));

    // Someone else's cluster on the ports: refused, nothing started or written for it.
    let other = Private {
        dir: dir.join("other"),
        ports: cluster.ports.clone(),
    };
    let o = run(&mut other.script());
    assert_eq!(o.status.code(), Some(1), "{}", show(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("refusing to take it over"),
        "{}",
        show(&o)
    );
    assert!(other.daemons_up().is_empty());
    assert!(!other.dir.join("slurm.conf").exists());
    assert_eq!(cluster.daemons_up(), ["slurmd", "slurmctld", "munged"]);

    // A slurmd that registers and dies at once (a wrapper kills it right after its start).
    let shim = dir.mkdir("shim");
    let real =
        String::from_utf8_lossy(&run(Command::new("sh").args(["-c", "command -v slurmd"])).stdout)
            .trim()
            .to_string();
    let wrapper = format!(
        "#!/bin/sh\nif [ \"$1\" = -C ]; then exec {real} \"$@\"; fi\n{real} \"$@\" || exit $?\nsleep 1\nkill -9 \"$(cat \"$LOCAL_SLURM_DIR/run/slurmd.pid\")\"\n"
    );
    let path = dir.write("shim/slurmd", wrapper);
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
    let (a, b) = free_ports();
    let dying = Private {
        dir: dir.join("dying"),
        ports: format!("{a} {b}"),
    };
    let path_var = format!(
        "{}:{}",
        shim.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let o = run(dying.script().env("PATH", &path_var));
    let stopped = run(dying.script().arg("--stop"));
    assert!(stopped.status.success(), "{}", show(&stopped));
    assert_eq!(o.status.code(), Some(1), "{}", show(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("slurmd is not running") && !err.contains("up: node"),
        "{}",
        show(&o)
    );
    assert!(dying.daemons_up().is_empty());
}

// ---------------------------------------------------------------------------------------------------
// phongrt summary
// ---------------------------------------------------------------------------------------------------

fn tiny_scene(variant: u32) -> String {
    format!(
        "[image]\nwidth = 12\nheight = 8\nsamples = 1\n[camera]\neye = [0, 1, 4]\nlook_at = [0, 0.5, 0]\nfov_y = 40\n[[light]]\nkind = \"point\"\nposition = [{}, 3, 2]\n[[object]]\nkind = \"sphere\"\ncenter = [0, 0.5, 0]\nradius = 0.5\n",
        variant as f32 * 0.5
    )
}

#[test]
fn summary_joins_shards_and_names_missing_and_failed_ones() {
    let dir = TestDir::new("summary-join");
    for k in 0..5 {
        dir.write(&format!("scenes/s{k}.toml"), tiny_scene(k));
    }
    // s3 fails at render time: its mesh is missing.
    dir.write(
        "scenes/s3.toml",
        tiny_scene(3) + "[[object]]\nkind = \"mesh\"\nfile = \"missing.obj\"\n",
    );
    let batch = |k: u32| {
        run(Command::new(bin())
            .args(["batch", "scenes", "-o", "out", "--shard", &format!("{k}/3")])
            .current_dir(&dir.path))
    };
    // Items sorted by output: s0..s4; shard k has items k, k+3: {s0, s3}, {s1, s4}, {s2}.
    assert_eq!(batch(0).status.code(), Some(1));
    assert_eq!(batch(1).status.code(), Some(0));
    let shard = |k: u32| format!("out/summary.shard-{k}-of-3.json");
    let join = |files: &[String], out: &str| {
        run(Command::new(bin())
            .arg("summary")
            .args(files)
            .args(["-o", out])
            .current_dir(&dir.path))
    };

    // Shard 2 not run yet: missing; shard 0 has a failed item.
    let o = join(&[shard(0), shard(1)], "part.json");
    assert_eq!(o.status.code(), Some(1), "{}", show(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("part.json")).unwrap()).unwrap();
    assert_eq!(v["shards"]["missing"], serde_json::json!([2]));
    assert_eq!(v["shards"]["failed"], serde_json::json!([0]));
    assert_eq!(v["complete"], false);
    assert_eq!(v["batch_items"], 5);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("missing shards: 2") && stderr.contains("shards with failed items: 0"),
        "{stderr}"
    );

    // All three: every item once, with its shard (item i of the sorted batch is in shard i mod 3).
    assert_eq!(batch(2).status.code(), Some(0));
    let o = join(&[shard(2), shard(0), shard(1)], "all.json");
    assert_eq!(o.status.code(), Some(1), "s3 still failed: {}", show(&o));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("all.json")).unwrap()).unwrap();
    let items = v["items"].as_array().unwrap();
    let got: Vec<(String, u64, String)> = items
        .iter()
        .map(|it| {
            (
                it["output"].as_str().unwrap().to_string(),
                it["shard"].as_u64().unwrap(),
                it["status"].as_str().unwrap().to_string(),
            )
        })
        .collect();
    let want: Vec<(String, u64, String)> = (0..5u64)
        .map(|i| {
            let status = if i == 3 { "failed" } else { "rendered" };
            (format!("s{i}.exr"), i % 3, status.to_string())
        })
        .collect();
    assert_eq!(got, want);
    assert_eq!(v["counts"]["rendered"], 4);
    assert_eq!(v["counts"]["failed"], 1);
    assert_eq!(v["shards"]["missing"], serde_json::json!([]));

    // Fix s3, rerun shard 0 with --skip-existing: complete, exit 0.
    dir.write("scenes/s3.toml", tiny_scene(3));
    let o = run(Command::new(bin())
        .args([
            "batch",
            "scenes",
            "-o",
            "out",
            "--shard",
            "0/3",
            "--skip-existing",
        ])
        .current_dir(&dir.path));
    assert!(o.status.success(), "{}", show(&o));
    let o = join(&[shard(0), shard(1), shard(2)], "all.json");
    assert!(o.status.success(), "{}", show(&o));
    // s1, s2, s4 rendered by shards 1 and 2; shard 0 now skips s0 and renders the fixed s3.
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        "3 of 3 shards, 5 items (4 rendered, 1 skipped)",
        "{}",
        show(&o)
    );

    // Not one batch: a shard of a 2-way split, or the same shard twice: exit 2, nothing written.
    assert!(
        run(Command::new(bin())
            .args(["batch", "scenes", "-o", "out2", "--shard", "1/2"])
            .current_dir(&dir.path))
        .status
        .success()
    );
    for (files, expect) in [
        (
            vec![shard(0), "out2/summary.shard-1-of-2.json".to_string()],
            "shard count",
        ),
        (vec![shard(0), shard(0)], "given twice"),
        (vec!["scenes/s0.toml".to_string()], "not a JSON summary"),
    ] {
        let o = join(&files, "bad.json");
        assert_eq!(o.status.code(), Some(2), "{}", show(&o));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(expect),
            "{}",
            show(&o)
        );
        assert!(!dir.join("bad.json").exists());
    }
}

// ---------------------------------------------------------------------------------------------------
// Signals: merge and summary
// ---------------------------------------------------------------------------------------------------

/// The hidden temporary files in `dir`.
fn temp_files(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.to_string_lossy().ends_with(".tmp"))
        .collect()
}

/// Runs `args` in `dir` and stops it with SIGINT or SIGTERM after each of `delays_ms`: it exits 130
/// and leaves neither `outputs` nor a temporary file, or (the signal came after the commit) exits 0
/// with every output written. At least one run must have been stopped.
fn stop_at_any_moment(dir: &Path, args: &[&str], outputs: &[&str], delays_ms: &[u64]) {
    let mut seen = std::collections::BTreeSet::new();
    for &delay in delays_ms {
        for signal in [libc::SIGINT, libc::SIGTERM] {
            for o in outputs {
                let _ = std::fs::remove_file(dir.join(o));
            }
            let child = Command::new(bin())
                .args(args)
                .current_dir(dir)
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            common::wait_until_catching(child.id(), signal);
            std::thread::sleep(Duration::from_millis(delay));
            // SAFETY: signalling our own child by its pid.
            unsafe { libc::kill(child.id() as i32, signal) };
            let o = child.wait_with_output().unwrap();
            let code = o.status.code();
            let what = format!("{args:?}, signal {signal} after {delay} ms: {}", show(&o));
            assert!(code == Some(130) || code == Some(0), "{what}");
            assert!(temp_files(dir).is_empty(), "temporary files left: {what}");
            for out in outputs {
                assert_eq!(dir.join(out).exists(), code == Some(0), "{out}: {what}");
            }
            seen.insert(code);
        }
    }
    assert!(
        seen.contains(&Some(130)),
        "no run of {args:?} was stopped: {seen:?}"
    );
}

/// `phongrt merge` and `phongrt summary` stop on SIGINT and SIGTERM as `render` does: exit 130,
/// nothing written, no temporary file left.
#[test]
fn merge_and_summary_stop_on_signals_leaving_nothing() {
    let dir = TestDir::new("join-signals");
    // Big tiles that are cheap to render: ambient light only, many layers, so merging takes a while.
    let scene = "[image]\nwidth = 1200\nheight = 900\nsamples = 1\naovs = [\"normal\", \"position\", \"depth\"]\n[camera]\neye = [0, 1, 4]\nlook_at = [0, 0.5, 0]\nfov_y = 40\n[[object]]\nkind = \"sphere\"\ncenter = [0, 0.5, 0]\nradius = 0.5\n";
    dir.write("big.toml", scene);
    ok(run(Command::new(bin())
        .args(["batch", "big.toml", "-o", "tiles", "--tiles", "2"])
        .current_dir(&dir.path)));
    stop_at_any_moment(
        &dir.path,
        &[
            "merge",
            "tiles/big.tile-0-0.exr",
            "tiles/big.tile-1-0.exr",
            "-o",
            "m.exr",
            "--png",
            "m.png",
        ],
        &["m.exr", "m.png"],
        &[0, 100, 300, 700],
    );

    // A summary of many items, so that reading and joining it takes a while.
    let item = |i: usize| {
        format!(
            "{{\"scene\": \"s/{i}.toml\", \"output\": \"{i}.exr\", \"status\": \"rendered\", \"width\": 8, \"height\": 8, \"samples\": 1, \"tile\": null, \"seconds\": 0.5, \"rays\": 64, \"mrays_per_s\": 1.0, \"nonfinite_pixels\": 0, \"hash\": \"0123456789abcdef\", \"error\": null}}"
        )
    };
    let n = 100_000;
    let items: Vec<String> = (0..n).map(item).collect();
    let text = format!(
        "{{\"phongrt_version\": \"{}\", \"shard\": {{\"index\": 0, \"count\": 1}}, \"batch_items\": {n}, \"tiles\": null, \"interrupted\": false, \"items\": [{}]}}\n",
        env!("CARGO_PKG_VERSION"),
        items.join(",\n")
    );
    dir.write("summary.json", text);
    stop_at_any_moment(
        &dir.path,
        &["summary", "summary.json", "-o", "joined.json"],
        &["joined.json"],
        &[0, 100, 300, 700],
    );
}

// ---------------------------------------------------------------------------------------------------
// Kubernetes
// ---------------------------------------------------------------------------------------------------

/// A Kubernetes quantity ("2Gi", "512Mi", "1G", "1500000") in bytes.
fn bytes(q: &str) -> u64 {
    let units = [
        ("Ki", 1u64 << 10),
        ("Mi", 1 << 20),
        ("Gi", 1 << 30),
        ("Ti", 1 << 40),
        ("k", 1000),
        ("M", 1_000_000),
        ("G", 1_000_000_000),
        ("T", 1_000_000_000_000),
    ];
    for (suffix, scale) in units {
        if let Some(n) = q.strip_suffix(suffix) {
            return n.parse::<u64>().unwrap_or_else(|_| panic!("quantity {q}")) * scale;
        }
    }
    q.parse().unwrap_or_else(|_| panic!("quantity {q}"))
}

#[test]
fn k8s_indexed_job_is_consistent() {
    use yaml_rust2::{Yaml, YamlLoader};
    let path = repo().join("deploy/k8s/indexed-job.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let docs = YamlLoader::load_from_str(&text).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(docs.len(), 1);
    let job = &docs[0];
    assert_eq!(job["apiVersion"].as_str(), Some("batch/v1"));
    assert_eq!(job["kind"].as_str(), Some("Job"));
    let spec = &job["spec"];
    assert_eq!(spec["completionMode"].as_str(), Some("Indexed"));
    let completions = spec["completions"].as_i64().expect("spec.completions");
    assert!(completions >= 1);
    let pod = &spec["template"]["spec"];
    assert_eq!(pod["restartPolicy"].as_str(), Some("Never"));
    let containers = pod["containers"].as_vec().expect("containers");
    assert_eq!(containers.len(), 1);
    let c = &containers[0];
    // Bad input (exit 2) fails the Job instead of retrying: podFailurePolicy names this container.
    let rules = spec["podFailurePolicy"]["rules"]
        .as_vec()
        .expect("podFailurePolicy");
    assert!(rules.iter().any(|r| {
        r["action"].as_str() == Some("FailJob")
            && r["onExitCodes"]["containerName"] == c["name"]
            && r["onExitCodes"]["values"]
                .as_vec()
                .is_some_and(|v| v.contains(&Yaml::Integer(2)))
    }));

    // The command line: sh -c "exec phongrt batch INPUT -o OUT --shard ${JOB_COMPLETION_INDEX}/N ...".
    let cmd: Vec<&str> = c["command"]
        .as_vec()
        .unwrap()
        .iter()
        .chain(c["args"].as_vec().unwrap())
        .map(|y| y.as_str().unwrap())
        .collect();
    assert_eq!(&cmd[..2], ["sh", "-c"]);
    let words: Vec<String> = cmd[2]
        .split_whitespace()
        .map(|w| w.trim_matches('"').to_string())
        .collect();
    assert_eq!(&words[..3], ["exec", "phongrt", "batch"], "{words:?}");
    let after = |flag: &str| -> &str {
        let i = words
            .iter()
            .position(|w| w == flag)
            .unwrap_or_else(|| panic!("{flag} missing: {words:?}"));
        &words[i + 1]
    };
    assert_eq!(
        after("--shard"),
        format!("${{JOB_COMPLETION_INDEX}}/{completions}"),
        "the shard count must equal spec.completions"
    );
    assert!(
        words.iter().any(|w| w == "--skip-existing"),
        "retries resume"
    );
    let res = &c["resources"];
    assert_eq!(
        after("--threads"),
        res["limits"]["cpu"].as_str().unwrap(),
        "threads = CPU limit"
    );
    let request = bytes(res["requests"]["memory"].as_str().unwrap());
    let limit = bytes(res["limits"]["memory"].as_str().unwrap());
    assert!(limit >= request);

    // The input is the image's copy of scenes/ (deploy/Dockerfile copies scenes to /opt/phongrt/scenes).
    let dockerfile = std::fs::read_to_string(repo().join("deploy/Dockerfile")).unwrap();
    assert!(dockerfile.contains("COPY scenes /opt/phongrt/scenes"));
    assert_eq!(words[3], "/opt/phongrt/scenes");

    // Memory: phongrt's own estimate of the image buffers for the largest scene, plus the peak memory
    // of loading every scene, measured in a process of its own (`scene_memory_probe`).
    let probe = run(Command::new(std::env::current_exe().unwrap()).args([
        "--ignored",
        "--exact",
        "scene_memory_probe",
        "--nocapture",
        "--test-threads=1",
    ]));
    assert!(probe.status.success(), "{}", show(&probe));
    let text = String::from_utf8_lossy(&probe.stdout).into_owned();
    let field = |key: &str| -> String {
        text.lines()
            // libtest prints "test NAME ... " before the probe's first line, on the same line.
            .find_map(|l| l.split_once(key).map(|(_, v)| v))
            .unwrap_or_else(|| panic!("{key} missing from the probe's output:\n{text}"))
            .to_string()
    };
    let image: u64 = field("image_bytes=").parse().unwrap();
    let peak: u64 = field("load_peak_bytes=").parse().unwrap();
    let worst = (image + peak, field("largest_image="));
    eprintln!(
        "memory: image buffers {} MiB ({}), peak while loading the scenes {} MiB, request {} MiB",
        image >> 20,
        worst.1,
        peak >> 20,
        request >> 20
    );
    assert!(
        request >= worst.0,
        "memory request {request} B is below the estimate {} B for {}",
        worst.0,
        worst.1
    );
}

/// Run by `k8s_indexed_job_is_consistent` in its own process: phongrt's estimate of the image buffers
/// (`limits::image_bytes`, the check `Scene::compile` makes) of the largest bundled scene,
/// and this process's peak resident size (VmHWM) after compiling every bundled scene (meshes, BVHs).
#[test]
#[ignore = "a probe run in a process of its own by k8s_indexed_job_is_consistent"]
fn scene_memory_probe() {
    let mut worst = (0u64, String::new());
    let mut stack = vec![repo().join("scenes")];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "toml") {
                let file = phongrt::description::SceneFile::load(&p).unwrap();
                let scene = phongrt::scene::Scene::compile(&file).unwrap();
                let channels = scene.image().aovs.iter().map(|a| a.channels().len()).sum();
                let image = phongrt::util::limits::image_bytes(
                    scene.image().width,
                    scene.image().height,
                    channels,
                    false,
                );
                if image > worst.0 {
                    worst = (image, p.display().to_string());
                }
            }
        }
    }
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let peak_kib: u64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap_or(0);
    println!("image_bytes={}", worst.0);
    println!("largest_image={}", worst.1);
    println!("load_peak_bytes={}", peak_kib * 1024);
}
