//! A good citizen on shared machines and clusters, run as the real binary on tiny scenes:
//!
//! - `summary` joins only shards of one batch (a batch id: a hash of the sorted item list and the
//!   settings) and calls outputs listed twice incomplete;
//! - a write error on stdout or stderr (`> /dev/full`, a closed pipe) is exit code 1, never a panic,
//!   and `batch` has written its summary files before its table;
//! - `--skip-existing` hashes every override as a field of its own;
//! - a live writer's temporary is kept whatever its name says (its lock proves it alive), a dead
//!   one's removed;
//! - the stale scan reads each folder once and a signal during start-up is honoured at once;
//! - an interrupted batch prints counts and the command that resumes it; `batch -o x.exr`, a job list
//!   given to `render`, `--spp` and a PNG-only render get messages that say what to do;
//! - the docs install with `cargo install --locked`.

mod common;

use common::TestDir;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_phongrt")
}

fn phongrt(dir: &Path, args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run phongrt")
}

fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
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
    assert_eq!(code(&o), 0, "{}", show(&o));
    o
}

/// A tiny scene; `variant` moves the light so that scenes differ.
fn scene(size: u32, samples: u32, variant: u32) -> String {
    format!(
        "[image]\nwidth = {size}\nheight = {size}\nsamples = {samples}\n\n[camera]\neye = [0, 1.5, 5]\nlook_at = [0, 0.6, 0]\nfov_y = 40\n\n[[light]]\nkind = \"point\"\nposition = [{}, 4, 3]\n\n[[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\n\n[[object]]\nkind = \"sphere\"\ncenter = [0, 0.8, 0]\nradius = 0.8\n",
        -2.0 + 0.5 * variant as f64
    )
}

fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The status of `output` in a summary.json.
fn status(summary: &Path, output: &str) -> String {
    let v = json(summary);
    let items = v["items"].as_array().expect("items");
    let it = items
        .iter()
        .find(|it| it["output"] == output)
        .unwrap_or_else(|| panic!("{output} not in {v}"));
    it["status"].as_str().unwrap().to_string()
}

// ---------------------------------------------------------------------------------------------------
// summary: one batch, every item once
// ---------------------------------------------------------------------------------------------------

/// A summary item as `batch` writes it.
fn item_json(output: &str) -> String {
    format!(
        "{{\"scene\": \"s/{output}.toml\", \"output\": \"{output}\", \"status\": \"rendered\", \"width\": 8, \"height\": 8, \"samples\": 1, \"tile\": null, \"seconds\": 0.5, \"rays\": 64, \"mrays_per_s\": 1.0, \"nonfinite_pixels\": 0, \"hash\": \"0123456789abcdef\", \"error\": null}}"
    )
}

/// A shard's summary.json written by hand, as a version without batch ids wrote it.
fn legacy_shard(index: u32, count: u32, batch_items: u32, outputs: &[&str]) -> String {
    let items: Vec<String> = outputs.iter().map(|o| item_json(o)).collect();
    format!(
        "{{\"phongrt_version\": \"{}\", \"shard\": {{\"index\": {index}, \"count\": {count}}}, \"batch_items\": {batch_items}, \"tiles\": null, \"interrupted\": false, \"items\": [{}]}}\n",
        env!("CARGO_PKG_VERSION"),
        items.join(",\n")
    )
}

/// How a join must end.
#[derive(Debug)]
enum Joins {
    /// Exit 0, complete.
    Complete,
    /// Exit 1, `complete: false` in the joined file, and this in the message.
    Incomplete(&'static str),
    /// Exit 2 naming both files; nothing written.
    Refused,
}

#[test]
fn summary_joins_only_one_batch_with_every_item_once() {
    let dir = TestDir::new("citizen-summary");
    for (i, n) in ["a", "b", "c"].iter().enumerate() {
        dir.write(&format!("sc/{n}.toml"), scene(8, 1, i as u32));
        dir.write(&format!("other/{n}.toml"), scene(8, 1, i as u32));
    }
    dir.write("other/d.toml", scene(8, 1, 3));
    std::fs::remove_file(dir.join("other/c.toml")).unwrap();
    let shard = |input: &str, out: &str, k: u32, extra: &[&str]| {
        let k = format!("{k}/2");
        let mut args = vec!["batch", input, "-o", out, "--shard", &k];
        args.extend_from_slice(extra);
        ok(phongrt(&dir.path, &args));
    };
    // The same batch, both shards: complete.
    shard("sc", "same", 0, &[]);
    shard("sc", "same", 1, &[]);
    // Shard 1 run after a scene was renamed (c -> d, an equal count): c was rendered by shard 0
    // under the old list, b by shard 1 under the new one; d never.
    shard("sc", "renamed", 0, &[]);
    std::fs::rename(dir.join("sc/c.toml"), dir.join("sc/d.toml")).unwrap();
    shard("sc", "renamed", 1, &[]);
    std::fs::rename(dir.join("sc/d.toml"), dir.join("sc/c.toml")).unwrap();
    // Two batches of one size: sc/ and other/ (a, b, d).
    shard("other", "other", 1, &[]);
    // The same scenes under other settings.
    shard("sc", "set", 1, &["--samples", "2"]);
    // Legacy summaries (no batch id): one output in both shards, and a short one.
    dir.write(
        "legacy/dup-0.json",
        legacy_shard(0, 2, 3, &["a.exr", "c.exr"]),
    );
    dir.write("legacy/dup-1.json", legacy_shard(1, 2, 3, &["a.exr"]));
    dir.write("legacy/short-0.json", legacy_shard(0, 2, 3, &["a.exr"]));
    dir.write("legacy/short-1.json", legacy_shard(1, 2, 3, &["b.exr"]));

    let s0 = "same/summary.shard-0-of-2.json";
    let cases: [(&str, [&str; 2], Joins); 6] = [
        (
            "one batch",
            [s0, "same/summary.shard-1-of-2.json"],
            Joins::Complete,
        ),
        (
            "scene list changed at an equal count",
            [
                "renamed/summary.shard-0-of-2.json",
                "renamed/summary.shard-1-of-2.json",
            ],
            Joins::Refused,
        ),
        (
            "two batches",
            [s0, "other/summary.shard-1-of-2.json"],
            Joins::Refused,
        ),
        (
            "other settings",
            [s0, "set/summary.shard-1-of-2.json"],
            Joins::Refused,
        ),
        (
            "an output listed twice",
            ["legacy/dup-0.json", "legacy/dup-1.json"],
            Joins::Incomplete("outputs listed twice: a.exr"),
        ),
        (
            "fewer items than the batch",
            ["legacy/short-0.json", "legacy/short-1.json"],
            Joins::Incomplete("the batch has 3 items"),
        ),
    ];
    for (i, (what, files, want)) in cases.iter().enumerate() {
        let joined = format!("joined-{i}.json");
        let o = phongrt(&dir.path, &["summary", files[0], files[1], "-o", &joined]);
        let err = String::from_utf8_lossy(&o.stderr);
        match want {
            Joins::Complete => {
                assert_eq!(code(&o), 0, "{what}: {}", show(&o));
                assert_eq!(json(&dir.join(&joined))["complete"], true, "{what}");
            }
            Joins::Incomplete(msg) => {
                assert_eq!(code(&o), 1, "{what}: {}", show(&o));
                assert_eq!(json(&dir.join(&joined))["complete"], false, "{what}");
                assert!(err.contains(msg), "{what}: {}", show(&o));
            }
            Joins::Refused => {
                assert_eq!(code(&o), 2, "{what}: {}", show(&o));
                assert!(
                    err.contains(files[0]) && err.contains(files[1]) && err.contains("batch id"),
                    "{what}: the message must name both files: {}",
                    show(&o)
                );
                assert!(!dir.join(&joined).exists(), "{what}: nothing written");
            }
        }
    }
    // Every shard of one batch carries the same id, 16 hex digits.
    let id = |p: &str| json(&dir.join(p))["batch_id"].as_str().unwrap().to_string();
    assert_eq!(id(s0), id("same/summary.shard-1-of-2.json"));
    assert_eq!(id(s0).len(), 16);
}

// ---------------------------------------------------------------------------------------------------
// Write errors on stdout and stderr
// ---------------------------------------------------------------------------------------------------

/// Where a stream goes.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Sink {
    /// `> /dev/full`: every write fails with ENOSPC.
    Full,
    /// A pipe whose reader is gone before the command starts: EPIPE.
    ClosedPipe,
}

fn sink(s: Sink) -> Stdio {
    match s {
        Sink::Full => std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full")
            .into(),
        Sink::ClosedPipe => {
            use std::os::fd::FromRawFd;
            let mut fds = [0; 2];
            // SAFETY: pipe(2) fills both descriptors; the read end is closed at once, the write end
            // is owned by the Stdio.
            unsafe {
                assert_eq!(libc::pipe(fds.as_mut_ptr()), 0);
                libc::close(fds[0]);
                Stdio::from(std::os::fd::OwnedFd::from_raw_fd(fds[1]))
            }
        }
    }
}

#[test]
fn write_errors_on_stdout_and_stderr_are_exit_1_not_panics() {
    let dir = TestDir::new("citizen-writes");
    dir.write("sc/a.toml", scene(8, 1, 0));
    dir.write("b.toml", scene(8, 1, 1));
    ok(phongrt(&dir.path, &["render", "sc/a.toml", "-o", "a.exr"]));
    ok(phongrt(&dir.path, &["render", "b.toml", "-o", "b.exr"]));
    ok(phongrt(&dir.path, &["batch", "sc", "-o", "done"]));
    // Each command, and the files it must have written even when its stdout fails.
    let commands: [(&str, Vec<&str>, &[&str]); 6] = [
        (
            "batch",
            vec!["batch", "sc", "-o", "out"],
            &["out/summary.json", "out/summary.csv"],
        ),
        ("diff", vec!["diff", "a.exr", "b.exr"], &[]),
        (
            "explain",
            vec!["explain", "sc/a.toml", "--pixel", "4,4"],
            &[],
        ),
        (
            "summary",
            vec!["summary", "done/summary.json", "-o", "joined.json"],
            &["joined.json"],
        ),
        (
            "report",
            vec!["report", "sc/a.toml", "-o", "rep"],
            &["rep/report.md"],
        ),
        (
            "render",
            vec!["render", "sc/a.toml", "-o", "r.exr"],
            &["r.exr"],
        ),
    ];
    for (name, args, files) in &commands {
        // A normal run: what it prints where.
        let normal = ok(phongrt(&dir.path, args));
        for (stream, s) in [
            ("stdout", Sink::Full),
            ("stdout", Sink::ClosedPipe),
            ("stderr", Sink::Full),
            ("stderr", Sink::ClosedPipe),
        ] {
            for f in *files {
                let _ = std::fs::remove_file(dir.join(f));
            }
            let mut cmd = Command::new(bin());
            cmd.args(args).current_dir(&dir.path);
            let o = if stream == "stdout" {
                cmd.stdout(sink(s)).stderr(Stdio::piped()).output().unwrap()
            } else {
                cmd.stdout(Stdio::null()).stderr(sink(s)).output().unwrap()
            };
            let err = String::from_utf8_lossy(&o.stderr);
            let case = format!("{name} with {stream} {s:?}");
            assert!(!err.contains("panicked"), "{case}: {}", show(&o));
            let printed = if stream == "stdout" {
                !normal.stdout.is_empty()
            } else {
                !normal.stderr.is_empty()
            };
            // Lost output is a failure (exit 1); a command with nothing to say there succeeds.
            let want = if printed { 1 } else { 0 };
            assert_eq!(code(&o), want, "{case}: {}", show(&o));
            if stream == "stdout" && printed {
                assert!(
                    err.contains("standard output"),
                    "{case}: the message names stdout: {}",
                    show(&o)
                );
            }
            for f in *files {
                assert!(dir.join(f).is_file(), "{case}: {f} must be written");
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------------
// --skip-existing: overrides hashed field by field
// ---------------------------------------------------------------------------------------------------

#[test]
fn skip_existing_tells_one_set_with_a_space_from_two_sets() {
    let dir = TestDir::new("citizen-hash");
    dir.write("s.toml", scene(8, 4, 0));
    let one = ["--set", "image.output=x.exr image.samples=16"];
    let two = ["--set", "image.output=x.exr", "--set", "image.samples=16"];
    // (first run, second run with --skip-existing, the second run's status, its samples)
    let cases: [(&[&str], &[&str], &str, u64); 4] = [
        (&one, &two, "rendered", 16),
        (&two, &one, "rendered", 4),
        (&one, &one, "skipped", 4),
        (&two, &two, "skipped", 16),
    ];
    for (i, (first, second, want, spp)) in cases.iter().enumerate() {
        let out = format!("out{i}");
        let mut args = vec!["batch", "s.toml", "-o", &out];
        args.extend_from_slice(first);
        ok(phongrt(&dir.path, &args));
        let mut args = vec!["batch", "s.toml", "-o", &out, "--skip-existing"];
        args.extend_from_slice(second);
        ok(phongrt(&dir.path, &args));
        let summary = dir.join(&out).join("summary.json");
        assert_eq!(
            status(&summary, "s.exr"),
            *want,
            "case {i}: {first:?} then {second:?}"
        );
        let v = json(&summary);
        assert_eq!(v["items"][0]["samples"], *spp, "case {i}");
        // The file on disk is the render the summary describes.
        let data = phongrt::film::read_exr(&dir.join(&out).join("s.exr")).unwrap();
        let hash = data
            .attributes
            .iter()
            .find(|(k, _)| k == "phongrt.batch.hash");
        assert_eq!(
            hash.map(|(_, v)| v.as_str()),
            v["items"][0]["hash"].as_str(),
            "case {i}"
        );
    }
}

// ---------------------------------------------------------------------------------------------------
// Temporaries: a live writer's are kept, in any PID namespace
// ---------------------------------------------------------------------------------------------------

/// This machine's host name as temporary names spell it.
fn host() -> String {
    let raw = std::fs::read_to_string("/proc/sys/kernel/hostname").unwrap_or_default();
    let h: String = raw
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
    if h.is_empty() { "localhost".into() } else { h }
}

/// Start time of a process (field 22 of /proc/PID/stat).
fn start_time(pid: u32) -> u64 {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
    let after = &stat[stat.rfind(')').unwrap() + 1..];
    after.split_whitespace().nth(19).unwrap().parse().unwrap()
}

#[cfg(target_os = "linux")]
#[test]
fn a_live_writers_temporary_is_kept_whatever_its_pid_says() {
    use phongrt::util::outputs::remove_stale_temps;
    let dir = TestDir::new("citizen-temps");
    let out = dir.join("a.exr");
    let me = std::process::id();
    let wrong_start = start_time(me) + 12345;
    // Named as if written by this very process in another life (our PID, another start time), as a
    // container's PID 1 looks from the host: the name says "dead". Another live process holds it.
    let held = format!(".a.exr.{}.{me}.{wrong_start}.0.tmp", host());
    dir.write(&held, b"partial");
    // sh opens the file as fd 9, flock(1) locks it, and sh becomes `sleep` keeping fd 9: killing
    // it releases the lock and leaves nothing behind.
    let mut holder = Command::new("sh")
        .args([
            "-c",
            "exec 9<\"$1\" && flock --exclusive 9 && exec sleep 60",
            "sh",
        ])
        .arg(dir.join(&held))
        .spawn()
        .expect("sh and flock(1) from util-linux");
    // Wait until the lock is taken.
    let f = std::fs::File::open(dir.join(&held)).unwrap();
    let t0 = Instant::now();
    while f.try_lock().is_ok() {
        f.unlock().unwrap();
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "flock never took the lock"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // The same name pattern, nobody holding it: dead, removed.
    let dead = format!(".a.exr.{}.{me}.{wrong_start}.1.tmp", host());
    dir.write(&dead, b"partial");
    let _ = remove_stale_temps(&out);
    let kept_here = dir.join(&held).exists();
    let dead_removed = !dir.join(&dead).exists();
    // The same through a batch (another process again, with another PID).
    dir.write("a.toml", scene(8, 1, 0));
    let batch = phongrt(&dir.path, &["batch", "a.toml", "-o", "."]);
    let kept_by_batch = dir.join(&held).exists();
    holder.kill().unwrap();
    holder.wait().unwrap();
    assert!(kept_here, "a live writer's temporary was removed");
    assert!(dead_removed, "a dead writer's temporary was kept");
    ok(batch);
    assert!(kept_by_batch, "batch removed a live writer's temporary");
    // Once its writer is gone, it is removed.
    let _ = remove_stale_temps(&out);
    assert!(!dir.join(&held).exists(), "the writer is gone: removed");
}

// ---------------------------------------------------------------------------------------------------
// Start-up: one read of each folder, and a signal honoured during it
// ---------------------------------------------------------------------------------------------------

#[cfg(unix)]
#[test]
fn batch_start_up_reads_each_folder_once_and_stops_on_a_signal() {
    let dir = TestDir::new("citizen-startup");
    dir.write("s.toml", scene(4, 1, 0));
    // 2,000 items in one folder that holds 20,000 other files (an earlier batch's outputs).
    let items = 2_000;
    let list: String = (0..items)
        .map(|i| format!("s.toml output=o{i:05}.exr\n"))
        .collect();
    dir.write("list.txt", list);
    let out = dir.mkdir("out");
    for i in 0..20_000 {
        std::fs::write(out.join(format!("x{i:05}.exr")), b"").unwrap();
    }
    // Time from the start to the first item's line, then a SIGTERM: it stops at once.
    let t0 = Instant::now();
    let mut child = Command::new(bin())
        .args(["batch", "list.txt", "-o", "out"])
        .current_dir(&dir.path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    loop {
        line.clear();
        let n = std::io::BufRead::read_line(&mut err, &mut line).unwrap();
        assert!(n > 0, "batch ended before its first item");
        if line.contains("[1/2000]") {
            break;
        }
    }
    let first = t0.elapsed();
    if first >= Duration::from_secs(8) {
        let _ = child.kill();
        let _ = child.wait();
    }
    // Items × entries would be 40 million directory entries read (tens of seconds); one read is
    // 20,000 (milliseconds). The bound leaves room for a busy machine.
    assert!(
        first < Duration::from_secs(8),
        "the first item started after {first:?}"
    );
    // SIGTERM before the batch is done: the rest are counted, not listed.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut err, &mut rest).unwrap();
    let st = child.wait().unwrap();
    assert_eq!(st.code(), Some(130), "{rest}");
    assert!(rest.contains("not started"), "{rest}");

    // A signal during the start-up itself (here: reading the folder and the job list) is honoured
    // within a second, with nothing rendered.
    let big: String = (0..items * 10)
        .map(|i| format!("s.toml output=p{i:06}.exr\n"))
        .collect();
    dir.write("big.txt", big);
    let mut child = Command::new(bin())
        .args(["batch", "big.txt", "-o", "out"])
        .current_dir(&dir.path)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(150));
    let t1 = Instant::now();
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
    let st = child.wait().unwrap();
    assert!(
        t1.elapsed() < Duration::from_secs(3),
        "SIGTERM took {:?} ({st})",
        t1.elapsed()
    );
}

// ---------------------------------------------------------------------------------------------------
// Messages that say what to do
// ---------------------------------------------------------------------------------------------------

#[cfg(unix)]
#[test]
fn an_interrupted_batch_prints_counts_and_the_command_that_resumes_it() {
    let dir = TestDir::new("citizen-resume");
    dir.write("sc/a00.toml", scene(8, 1, 0));
    // Long enough (~0.5 s) for the signal to land while it renders.
    dir.write("sc/a01.toml", scene(600, 16, 1));
    for i in 2..30 {
        dir.write(&format!("sc/a{i:02}.toml"), scene(8, 1, i));
    }
    let out = dir.join("my out");
    let child = Command::new(bin())
        .args(["batch", "sc", "-o", "my out"])
        .current_dir(&dir.path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !out.join("a00.exr").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "a00.exr never appeared"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    unsafe {
        libc::kill(child.id() as i32, libc::SIGINT);
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(code(&o), 130, "{}", show(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    // The table lists what started; the rest is a count.
    assert!(!stdout.contains("not-started"), "{}", show(&o));
    assert!(stdout.contains("a00.exr"), "{}", show(&o));
    let v = json(&out.join("summary.json"));
    let not_started = v["counts"]["not-started"].as_u64().unwrap();
    assert!(not_started >= 28, "{v}");
    assert!(
        stderr.contains(&format!("{not_started} not started")),
        "{}",
        show(&o)
    );
    // The resume command, exactly: run as printed, it finishes the batch.
    let cmd = stderr
        .lines()
        .find_map(|l| l.strip_prefix("phongrt: resume with: "))
        .unwrap_or_else(|| panic!("no resume command: {}", show(&o)));
    assert_eq!(
        cmd,
        format!("{} batch sc -o 'my out' --skip-existing", bin()),
        "{}",
        show(&o)
    );
    let o = Command::new("sh")
        .args(["-c", cmd])
        .current_dir(&dir.path)
        .output()
        .unwrap();
    assert_eq!(code(&o), 0, "{}", show(&o));
    let v = json(&out.join("summary.json"));
    assert_eq!(v["counts"]["skipped"], 1, "{v}");
    assert_eq!(v["counts"]["rendered"], 29, "{v}");
}

#[test]
fn mistakes_get_messages_that_say_what_to_do() {
    let dir = TestDir::new("citizen-messages");
    dir.write("s.toml", scene(8, 1, 0));
    dir.write("list.txt", "s.toml samples=2\n");
    // (arguments, the message's words, a file that must not be created)
    let cases: [(&[&str], &str, Option<&str>); 4] = [
        (
            &["batch", "s.toml", "-o", "x.exr"],
            "looks like a file name; give a folder",
            Some("x.exr"),
        ),
        (
            &["render", "list.txt", "-o", "o.exr"],
            "this is a job list (1 scenes), not a scene: use `phongrt batch list.txt -o OUTDIR`",
            Some("o.exr"),
        ),
        (
            &["render", "s.toml", "--spp", "4", "-o", "o.exr"],
            "did you mean --samples?",
            Some("o.exr"),
        ),
        (
            &["render", "s.toml", "--png", "o.png"],
            "--png is only an 8-bit preview of it; pass -o OUT.exr as well",
            Some("o.png"),
        ),
    ];
    for (args, words, absent) in cases {
        let o = phongrt(&dir.path, args);
        assert_eq!(code(&o), 2, "{args:?}: {}", show(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(words), "{args:?}: {}", show(&o));
        assert!(!err.contains("-- --spp"), "{args:?}: {}", show(&o));
        if let Some(f) = absent {
            assert!(!dir.join(f).exists(), "{args:?}: {f} was created");
        }
    }
    let o = phongrt(&dir.path, &["render", "s.toml", "-o", "o.png"]);
    assert_eq!(code(&o), 2);
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("an 8-bit image cannot hold"),
        "{}",
        show(&o)
    );
}

#[test]
fn docs_install_the_tested_dependency_versions() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![root.join("README.md")];
    for e in std::fs::read_dir(root.join("docs")).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "md") {
            files.push(e.path());
        }
    }
    files.push(root.join("deploy/Dockerfile"));
    let mut found = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            if line.contains("cargo install") && !line.contains("cargo install --help") {
                found += 1;
                assert!(
                    line.contains("--locked"),
                    "{}:{}: `cargo install` without --locked resolves dependency versions the tests never saw: {line}",
                    f.display(),
                    n + 1
                );
            }
        }
    }
    assert!(found > 0, "the README says how to install");
}

/// What the README's tour and the docs' examples write (every `-o` / `--png` / `--figure` of a
/// `$ phongrt` line) and the Slurm array's task logs, at the top of a clone, are ignored by git.
#[test]
fn tour_outputs_and_task_logs_are_ignored() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let git = Command::new("git")
        .args(["rev-parse", "--show-toplevel"])
        .current_dir(root)
        .output();
    match git {
        Ok(o) if o.status.success() => {}
        _ => {
            common::skip(
                "tour_outputs_and_task_logs_are_ignored",
                "not a git checkout",
            );
            return;
        }
    }
    let mut names = vec![
        "phongrt-array-1234_0.out".to_string(),
        "phongrt-array-merge-1235.out".to_string(),
    ];
    let mut docs = vec![root.join("README.md")];
    for e in std::fs::read_dir(root.join("docs")).unwrap().flatten() {
        if e.path().extension().is_some_and(|x| x == "md") {
            docs.push(e.path());
        }
    }
    for f in &docs {
        for line in std::fs::read_to_string(f).unwrap().lines() {
            let Some(cmd) = line.strip_prefix("$ phongrt ") else {
                continue;
            };
            let words: Vec<&str> = cmd.split_whitespace().collect();
            for w in words.windows(2) {
                if ["-o", "--png", "--figure"].contains(&w[0]) {
                    names.push(w[1].trim_end_matches('/').to_string());
                }
            }
        }
    }
    assert!(names.len() > 10, "{names:?}");
    for name in &names {
        let o = Command::new("git")
            .args(["check-ignore", "-q", "--no-index", name])
            .current_dir(root)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{name}, written at the top of a clone, is not in .gitignore"
        );
    }
}
