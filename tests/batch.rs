//! `phongrt batch` and `phongrt merge`, run as the real binary on tiny scenes in temp folders:
//! shards partition the batch, merged tiles equal the untiled render bit for bit, a broken scene fails
//! alone, a signal stops the batch cleanly and `--skip-existing` resumes it to the same outputs.

mod common;

use phongrt::film::read_exr;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn phongrt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .output()
        .expect("run phongrt")
}

fn merge<P: AsRef<Path>>(tiles: &[P], out: &Path) -> Output {
    let mut args = vec!["merge".to_string()];
    args.extend(tiles.iter().map(|p| s(p.as_ref()).to_string()));
    args.extend(["-o".to_string(), s(out).to_string()]);
    phongrt(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

fn code(o: &Output) -> i32 {
    o.status.code().unwrap_or(-1)
}

fn show(o: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A small scene: a sphere on a floor under one point light; `variant` moves and tints the light so
/// that every scene's image differs.
fn scene_text(w: u32, h: u32, samples: u32, variant: u32) -> String {
    let v = variant as f32;
    format!(
        r#"[image]
width = {w}
height = {h}
samples = {samples}

[camera]
eye = [0, 1.5, 5]
look_at = [0, 0.6, 0]
fov_y = 40

[[light]]
kind = "point"
position = [{lx}, 4, 3]
diffuse = [1, {g}, 0.8]

[[material]]
name = "m"
diffuse = [0.7, 0.3, 0.2]
specular = [0.5, 0.5, 0.5]
shininess = 20

[[object]]
kind = "plane"
point = [0, 0, 0]
normal = [0, 1, 0]

[[object]]
kind = "sphere"
center = [0, 0.8, 0]
radius = 0.8
material = "m"
"#,
        lx = -2.0 + 0.5 * v,
        g = 1.0 - 0.1 * v,
    )
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

/// The R, G, B, A planes of an EXR as raw bits, and its size.
fn pixels(path: &Path) -> (usize, usize, Vec<Vec<u32>>) {
    let d = read_exr(path).unwrap_or_else(|e| panic!("{e}"));
    let planes = ["R", "G", "B", "A"]
        .iter()
        .map(|c| {
            d.channel(c)
                .unwrap_or_else(|| panic!("{} has no {c}", path.display()))
                .iter()
                .map(|x| x.to_bits())
                .collect()
        })
        .collect();
    (d.width, d.height, planes)
}

fn header(path: &Path, key: &str) -> Option<String> {
    read_exr(path)
        .unwrap()
        .attributes
        .into_iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v)
}

/// A minimal RFC 4180 reader (quoted fields may hold commas, quotes and newlines).
fn parse_csv(text: &str) -> Vec<Vec<String>> {
    let mut rows = Vec::new();
    let (mut row, mut field, mut quoted) = (Vec::new(), String::new(), false);
    let mut chars = text.chars().peekable();
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                chars.next();
                field.push('"');
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') => quoted = true,
            (false, ',') => row.push(std::mem::take(&mut field)),
            (false, '\n') => {
                row.push(std::mem::take(&mut field));
                rows.push(std::mem::take(&mut row));
            }
            (false, c) => field.push(c),
        }
    }
    assert!(
        field.is_empty() && row.is_empty(),
        "CSV does not end in a newline"
    );
    rows
}

/// summary.csv as (output → (status, error)), checking the header line.
fn summary(path: &Path) -> Vec<(String, String, String)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rows = parse_csv(&text);
    let head = &rows[0];
    let col = |name: &str| {
        head.iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name}"))
    };
    let (o, st, er) = (col("output"), col("status"), col("error"));
    rows[1..]
        .iter()
        .map(|r| (r[o].clone(), r[st].clone(), r[er].clone()))
        .collect()
}

fn status_of(rows: &[(String, String, String)], output: &str) -> String {
    rows.iter()
        .find(|r| r.0 == output)
        .unwrap_or_else(|| panic!("{output} not in summary {rows:?}"))
        .1
        .clone()
}

/// Every file below `dir` (relative paths), except the summaries.
fn outputs(dir: &Path) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p
                    .strip_prefix(dir)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                if !rel.starts_with("summary") {
                    out.insert(rel);
                }
            }
        }
    }
    out
}

#[test]
fn shards_partition_the_batch() {
    let root = common::temp_dir("batch-shards");
    let scenes = root.join("scenes");
    // Seven scenes, in nested folders, written in an order unlike the sorted one.
    let rels = [
        "sub/deep/g.toml",
        "b.toml",
        "sub/e.toml",
        "a.toml",
        "sub/f.toml",
        "d.toml",
        "c.toml",
    ];
    for (i, r) in rels.iter().enumerate() {
        write(&scenes.join(r), &scene_text(24, 16, 1, i as u32));
    }
    std::fs::write(scenes.join("notes.txt.bak"), "not a scene").unwrap();
    // Expected item list: outputs sorted by name; item i belongs to shard i mod N.
    let mut expected: Vec<String> = rels.iter().map(|r| r.replace(".toml", ".exr")).collect();
    expected.sort();
    assert_eq!(
        expected,
        [
            "a.exr",
            "b.exr",
            "c.exr",
            "d.exr",
            "sub/deep/g.exr",
            "sub/e.exr",
            "sub/f.exr"
        ]
    );

    let whole = root.join("whole");
    let o = phongrt(&["batch", s(&scenes), "-o", s(&whole)]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    assert_eq!(
        outputs(&whole),
        expected.iter().cloned().collect::<BTreeSet<_>>()
    );
    let rows = summary(&whole.join("summary.csv"));
    assert_eq!(
        rows.iter().map(|r| r.0.clone()).collect::<Vec<_>>(),
        expected,
        "summary rows in batch order"
    );
    assert!(rows.iter().all(|r| r.1 == "rendered"), "{rows:?}");

    for n in [1usize, 2, 3, 5] {
        let dir = root.join(format!("n{n}"));
        let mut union = BTreeSet::new();
        for k in 0..n {
            let o = phongrt(&[
                "batch",
                s(&scenes),
                "-o",
                s(&dir),
                "--shard",
                &format!("{k}/{n}"),
            ]);
            assert_eq!(code(&o), 0, "{}", show(&o));
            let name = if n == 1 {
                "summary.csv".to_string()
            } else {
                format!("summary.shard-{k}-of-{n}.csv")
            };
            let mine: Vec<String> = summary(&dir.join(name)).into_iter().map(|r| r.0).collect();
            let want: Vec<String> = expected
                .iter()
                .enumerate()
                .filter(|(i, _)| i % n == k)
                .map(|(_, e)| e.clone())
                .collect();
            assert_eq!(mine, want, "shard {k}/{n}");
            for m in mine {
                assert!(union.insert(m.clone()), "{m} rendered by two shards of {n}");
            }
        }
        assert_eq!(union, expected.iter().cloned().collect(), "shards of {n}");
        assert_eq!(outputs(&dir), union);
        for e in &expected {
            assert_eq!(
                pixels(&dir.join(e)),
                pixels(&whole.join(e)),
                "{e}: shard output differs from the whole batch"
            );
        }
    }
    // Bad shard specs are usage errors.
    for bad in ["3/3", "0/0", "1", "-1/2"] {
        let o = phongrt(&[
            "batch",
            s(&scenes),
            "-o",
            s(&root.join("bad")),
            "--shard",
            bad,
        ]);
        assert_eq!(code(&o), 2, "--shard {bad}: {}", show(&o));
    }
}

#[test]
fn merged_tiles_equal_the_untiled_render() {
    let root = common::temp_dir("batch-tiles");
    let scene = root.join("big.toml");
    // 4 jittered samples, and a 3x5 grid that divides neither 16 rows nor 24 columns evenly.
    write(&scene, &scene_text(24, 16, 4, 3));
    let full = root.join("full.exr");
    let o = phongrt(&["render", s(&scene), "-o", s(&full)]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let (w, h, want) = pixels(&full);
    assert_eq!((w, h), (24, 16));
    let distinct: BTreeSet<u32> = want[0].iter().copied().collect();
    assert!(
        distinct.len() > 20,
        "the image must not be flat ({} distinct R values)",
        distinct.len()
    );

    let tiles = root.join("tiles");
    for k in 0..3 {
        let o = phongrt(&[
            "batch",
            s(&scene),
            "-o",
            s(&tiles),
            "--tiles",
            "3x5",
            "--shard",
            &format!("{k}/3"),
        ]);
        assert_eq!(code(&o), 0, "{}", show(&o));
    }
    let mut tile_files: Vec<PathBuf> = Vec::new();
    for r in 0..3 {
        for c in 0..5 {
            let p = tiles.join(format!("big.tile-{r}-{c}.exr"));
            // Tile (r, c) spans rows ⌊16r/3⌋..⌊16(r+1)/3⌋ and columns ⌊24c/5⌋..⌊24(c+1)/5⌋.
            let (tw, th, _) = pixels(&p);
            assert_eq!(
                (tw, th),
                (24 * (c + 1) / 5 - 24 * c / 5, 16 * (r + 1) / 3 - 16 * r / 3),
                "{}",
                p.display()
            );
            // Placed as a standard EXR: data window = the tile, display window = the image.
            let place = phongrt::film::read_place(&p).unwrap();
            assert_eq!(
                place.data_origin,
                ((24 * c / 5) as i32, (16 * r / 3) as i32)
            );
            assert_eq!(
                (place.display_origin, place.display_size),
                ((0, 0), (24, 16))
            );
            assert_eq!(place.int("phongrt.tile.row"), Some(r as i32));
            assert_eq!(place.int("phongrt.tile.col"), Some(c as i32));
            tile_files.push(p);
        }
    }
    assert_eq!(outputs(&tiles).len(), 15);
    // Merge in a scrambled order.
    tile_files.reverse();
    tile_files.swap(0, 7);
    let merged = root.join("merged.exr");
    let o = merge(&tile_files, &merged);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let (mw, mh, got) = pixels(&merged);
    assert_eq!((mw, mh), (24, 16));
    for (c, (g, e)) in got.iter().zip(&want).enumerate() {
        let diff = g.iter().zip(e).filter(|(a, b)| a != b).count();
        assert_eq!(
            diff, 0,
            "channel {c}: {diff} pixels differ from the untiled render"
        );
    }

    // A missing tile or a tile given twice: exit 2, nothing written.
    let bad = root.join("bad.exr");
    let o = merge(&tile_files[1..], &bad);
    assert_eq!(code(&o), 2, "{}", show(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("missing"),
        "{}",
        show(&o)
    );
    let twice: Vec<&PathBuf> = tile_files.iter().chain(&tile_files[..1]).collect();
    let o = merge(&twice, &bad);
    assert_eq!(code(&o), 2, "{}", show(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("overlaps"),
        "{}",
        show(&o)
    );
    // A tile of another image (different scene text, same size) is refused.
    let other = root.join("other.toml");
    write(&other, &scene_text(24, 16, 4, 4));
    let o = phongrt(&[
        "batch",
        s(&other),
        "-o",
        s(&root.join("othertiles")),
        "--tiles",
        "3x5",
    ]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    // Every tile but (0, 0), then tile (0, 0) of the other image.
    let mut mixed: Vec<PathBuf> = tile_files
        .iter()
        .filter(|p| !s(p).ends_with("tile-0-0.exr"))
        .cloned()
        .collect();
    mixed.push(root.join("othertiles/other.tile-0-0.exr"));
    let o = merge(&mixed, &bad);
    assert_eq!(code(&o), 2, "{}", show(&o));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("different image"),
        "{}",
        show(&o)
    );
    // A plain (untiled) EXR is not a tile.
    let o = phongrt(&["merge", s(&full), "-o", s(&bad)]);
    assert_eq!(code(&o), 2, "{}", show(&o));
    assert!(!bad.exists());
}

#[test]
fn a_broken_scene_fails_alone() {
    let root = common::temp_dir("batch-faults");
    let scenes = root.join("scenes");
    write(&scenes.join("a.toml"), &scene_text(24, 16, 1, 0));
    write(&scenes.join("b_syntax.toml"), "[image]\nwidth = = 3\n");
    write(&scenes.join("c.toml"), &scene_text(24, 16, 1, 1));
    write(
        &scenes.join("d_material.toml"),
        &scene_text(24, 16, 1, 2).replace("material = \"m\"", "material = \"nope\""),
    );
    write(
        &scenes.join("e_mesh.toml"),
        &format!(
            "{}\n[[object]]\nkind = \"mesh\"\nfile = \"missing.obj\"\n",
            scene_text(24, 16, 1, 3)
        ),
    );
    write(&scenes.join("f.toml"), &scene_text(24, 16, 1, 4));
    let out = root.join("out");
    let o = phongrt(&["batch", s(&scenes), "-o", s(&out)]);
    assert_eq!(code(&o), 1, "{}", show(&o));
    let rows = summary(&out.join("summary.csv"));
    assert_eq!(rows.len(), 6);
    for good in ["a.exr", "c.exr", "f.exr"] {
        assert_eq!(status_of(&rows, good), "rendered");
        assert_eq!(pixels(&out.join(good)).0, 24);
    }
    for (bad, needle) in [
        ("b_syntax", "line 2"),
        ("d_material", "nope"),
        ("e_mesh", "missing.obj"),
    ] {
        let row = rows.iter().find(|r| r.0 == format!("{bad}.exr")).unwrap();
        assert_eq!(row.1, "failed", "{row:?}");
        // The error names the file at fault (the scene, or the OBJ it names) and the problem.
        let file = if bad == "e_mesh" {
            "missing.obj".to_string()
        } else {
            format!("{bad}.toml")
        };
        assert!(row.2.contains(&file) && row.2.contains(needle), "{row:?}");
        assert!(!out.join(format!("{bad}.exr")).exists());
    }
    // The table on stdout lists every scene with its status; the JSON agrees on the counts.
    let table = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        table.lines().filter(|l| l.ends_with("failed")).count(),
        3,
        "{table}"
    );
    assert_eq!(
        table.lines().filter(|l| l.ends_with("rendered")).count(),
        3,
        "{table}"
    );
    let json = std::fs::read_to_string(out.join("summary.json")).unwrap();
    assert!(json.contains(r#""counts": {"rendered": 3, "skipped": 0, "failed": 3, "interrupted": 0, "not-started": 0}"#), "{json}");

    // Usage errors are exit 2 and render nothing.
    let o = phongrt(&["batch", s(&scenes), "-o", s(&root.join("no/such/parent"))]);
    assert_eq!(code(&o), 2, "{}", show(&o));
    let o = phongrt(&[
        "batch",
        s(&root.join("nothing-here")),
        "-o",
        s(&root.join("o2")),
    ]);
    assert_eq!(code(&o), 2, "{}", show(&o));
}

#[test]
fn job_lists_apply_overrides_and_reject_bad_lines() {
    let root = common::temp_dir("batch-jobs");
    write(&root.join("scenes/a.toml"), &scene_text(24, 16, 1, 0));
    write(&root.join("scenes/b c.toml"), &scene_text(24, 16, 1, 1));
    let list = root.join("jobs.txt");
    write(
        &list,
        "# figures\nscenes/a.toml width=12 height=10 samples=2\n\"scenes/b c.toml\"   # defaults\nscenes/a.toml samples=3 output=hq/a3.exr\n\n",
    );
    let out = root.join("out");
    let o = phongrt(&["batch", s(&list), "-o", s(&out)]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    assert_eq!(
        outputs(&out),
        ["hq/a3.exr", "scenes/a.exr", "scenes/b c.exr"]
            .iter()
            .map(|x| x.to_string())
            .collect()
    );
    assert_eq!(pixels(&out.join("scenes/a.exr")).0, 12);
    assert_eq!(pixels(&out.join("scenes/a.exr")).1, 10);
    assert_eq!(
        header(&out.join("scenes/a.exr"), "phongrt.samples").unwrap(),
        "2"
    );
    assert_eq!(
        header(&out.join("hq/a3.exr"), "phongrt.samples").unwrap(),
        "3"
    );
    assert_eq!(pixels(&out.join("scenes/b c.exr")).0, 24);

    let cases = [
        ("scenes/a.toml shading=smooth\n", "shading"),
        ("scenes/a.toml aovs=depth,colour\n", "aovs"),
        ("scenes/a.toml colour=red\n", "unknown override"),
        ("scenes/a.toml width=0\n", "width"),
        ("scenes/a.toml samples=2 samples=3\n", "twice"),
        ("scenes/a.toml output=../x.exr\n", "output"),
        ("scenes/a.toml\nscenes/a.toml\n", "collides"),
    ];
    for (text, needle) in cases {
        write(&list, text);
        let o = phongrt(&["batch", s(&list), "-o", s(&root.join("bad"))]);
        assert_eq!(code(&o), 2, "{text}: {}", show(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(needle), "{text}: {err}");
        assert!(
            err.contains("jobs.txt") || err.contains("a.toml"),
            "names the file: {err}"
        );
        assert!(
            !root.join("bad").join("scenes").exists(),
            "{text}: nothing rendered"
        );
    }
}

/// Starts a batch, waits for `first` to appear, sends `signal`, and returns the exit code.
#[cfg(unix)]
fn interrupt_batch(args: &[&str], first: &Path, signal: &str) -> (i32, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !first.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "{} never appeared",
            first.display()
        );
        if let Some(st) = child.try_wait().unwrap() {
            panic!("batch ended ({st}) before {} appeared", first.display());
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let ok = Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let o = child.wait_with_output().unwrap();
    (code(&o), show(&o))
}

#[cfg(unix)]
#[test]
fn interrupted_batch_resumes_to_identical_outputs() {
    let root = common::temp_dir("batch-resume");
    let scenes = root.join("scenes");
    // s0 is tiny; s1 takes long enough (~0.2 s) for the signal to land while it renders.
    write(&scenes.join("s0.toml"), &scene_text(24, 16, 1, 0));
    write(&scenes.join("s1.toml"), &scene_text(480, 360, 16, 1));
    write(&scenes.join("s2.toml"), &scene_text(24, 16, 4, 2));
    let out = root.join("out");
    let args = ["batch", s(&scenes), "-o", s(&out)];
    let (rc, log) = interrupt_batch(&args, &out.join("s0.exr"), "-INT");
    assert_eq!(rc, 130, "{log}");
    let rows = summary(&out.join("summary.csv"));
    assert_eq!(status_of(&rows, "s0.exr"), "rendered");
    // The signal lands while s1 renders (stopped within a row) or, rarely, just before it starts.
    let s1 = status_of(&rows, "s1.exr");
    assert!(s1 == "interrupted" || s1 == "not-started", "{s1}: {log}");
    assert_eq!(status_of(&rows, "s2.exr"), "not-started");
    // Nothing partial: only the finished output, no temporary files.
    assert_eq!(outputs(&out), ["s0.exr".to_string()].into_iter().collect());

    // Resume: the finished scene is skipped, the rest rendered.
    let o = phongrt(&["batch", s(&scenes), "-o", s(&out), "--skip-existing"]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let rows = summary(&out.join("summary.csv"));
    assert_eq!(status_of(&rows, "s0.exr"), "skipped");
    assert_eq!(status_of(&rows, "s1.exr"), "rendered");
    assert_eq!(status_of(&rows, "s2.exr"), "rendered");

    // Same outputs as an uninterrupted run.
    let reference = root.join("reference");
    let o = phongrt(&["batch", s(&scenes), "-o", s(&reference)]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    for name in ["s0.exr", "s1.exr", "s2.exr"] {
        assert_eq!(
            pixels(&out.join(name)),
            pixels(&reference.join(name)),
            "{name}"
        );
    }

    // A changed scene text is re-rendered; the unchanged ones are skipped.
    let before = pixels(&out.join("s2.exr"));
    write(&scenes.join("s2.toml"), &scene_text(24, 16, 4, 5));
    let o = phongrt(&["batch", s(&scenes), "-o", s(&out), "--skip-existing"]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let rows = summary(&out.join("summary.csv"));
    assert_eq!(status_of(&rows, "s0.exr"), "skipped");
    assert_eq!(status_of(&rows, "s1.exr"), "skipped");
    assert_eq!(status_of(&rows, "s2.exr"), "rendered");
    let after = pixels(&out.join("s2.exr"));
    assert_eq!((after.0, after.1), (before.0, before.1));
    assert_ne!(after.2, before.2, "the new light must change the image");

    // A truncated output (e.g. copied in by hand) is not taken as finished.
    let bytes = std::fs::read(out.join("s0.exr")).unwrap();
    std::fs::write(out.join("s0.exr"), &bytes[..bytes.len() / 2]).unwrap();
    let o = phongrt(&["batch", s(&scenes), "-o", s(&out), "--skip-existing"]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    assert_eq!(
        status_of(&summary(&out.join("summary.csv")), "s0.exr"),
        "rendered"
    );
    assert_eq!(
        pixels(&out.join("s0.exr")),
        pixels(&reference.join("s0.exr"))
    );
}

#[cfg(unix)]
#[test]
fn sigterm_stops_cleanly() {
    let root = common::temp_dir("batch-term");
    let scenes = root.join("scenes");
    write(&scenes.join("t0.toml"), &scene_text(24, 16, 1, 0));
    write(&scenes.join("t1.toml"), &scene_text(480, 360, 16, 1));
    let out = root.join("out");
    let (rc, log) = interrupt_batch(
        &["batch", s(&scenes), "-o", s(&out)],
        &out.join("t0.exr"),
        "-TERM",
    );
    assert_eq!(rc, 130, "{log}");
    assert!(log.contains("interrupted"), "{log}");
    assert_eq!(outputs(&out), ["t0.exr".to_string()].into_iter().collect());
    let t1 = status_of(&summary(&out.join("summary.csv")), "t1.exr");
    assert!(t1 == "interrupted" || t1 == "not-started", "{t1}: {log}");
}

#[test]
fn skip_existing_rerenders_when_a_mesh_changes() {
    let root = common::temp_dir("batch-mesh");
    let obj = "v -1 0 0\nv 1 0 0\nv 0 1.5 0\nf 1 2 3\n";
    write(&root.join("scenes/tri.obj"), obj);
    write(
        &root.join("scenes/m.toml"),
        &format!(
            "{}\n[[object]]\nkind = \"mesh\"\nfile = \"tri.obj\"\n",
            scene_text(24, 16, 1, 0)
        ),
    );
    let out = root.join("out");
    let run = || {
        let o = phongrt(&[
            "batch",
            s(&root.join("scenes")),
            "-o",
            s(&out),
            "--skip-existing",
        ]);
        assert_eq!(code(&o), 0, "{}", show(&o));
        status_of(&summary(&out.join("summary.csv")), "m.exr")
    };
    assert_eq!(run(), "rendered");
    assert_eq!(run(), "skipped");
    let hash = header(&out.join("m.exr"), "phongrt.batch.hash").unwrap();
    write(&root.join("scenes/tri.obj"), &obj.replace("1.5", "1.2"));
    assert_eq!(run(), "rendered");
    assert_ne!(
        header(&out.join("m.exr"), "phongrt.batch.hash").unwrap(),
        hash
    );
    assert_eq!(run(), "skipped");
}

/// `shading=` and `aovs=` overrides reach the renderer: the layers appear in the output, the
/// overrides are part of the hash, and a bad layer for the scene fails that scene alone.
#[test]
fn job_list_shading_and_aov_overrides() {
    let root = common::temp_dir("batch-aovs");
    write(&root.join("scenes/a.toml"), &scene_text(24, 16, 1, 0));
    let list = root.join("jobs.txt");
    write(
        &list,
        "scenes/a.toml aovs=depth,light0.shadow shading=flat output=a_layers.exr\nscenes/a.toml output=a_plain.exr\n",
    );
    let out = root.join("out");
    let o = phongrt(&["batch", s(&list), "-o", s(&out)]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let layered = phongrt::film::read_exr(&out.join("a_layers.exr")).unwrap();
    let plain = phongrt::film::read_exr(&out.join("a_plain.exr")).unwrap();
    let names = |d: &phongrt::film::ExrData| {
        d.channels
            .iter()
            .map(|(n, _)| n.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(
        names(&layered),
        ["A", "B", "G", "R", "depth.Z", "light0.shadow"]
    );
    assert_eq!(names(&plain), ["A", "B", "G", "R"]);
    let depth = layered.channel("depth.Z").unwrap();
    assert!(depth.iter().any(|&z| z > 0.0), "depth is filled");
    assert_ne!(
        header(&out.join("a_layers.exr"), "phongrt.batch.hash"),
        header(&out.join("a_plain.exr"), "phongrt.batch.hash")
    );
    // light5 does not exist in this scene: that scene fails, exit 1.
    write(
        &list,
        "scenes/a.toml aovs=light5 output=bad.exr\nscenes/a.toml output=good.exr\n",
    );
    let o = phongrt(&["batch", s(&list), "-o", s(&root.join("out2"))]);
    assert_eq!(code(&o), 1, "{}", show(&o));
    assert!(root.join("out2/good.exr").exists() && !root.join("out2/bad.exr").exists());
}

/// Layers (AOVs) survive tiling: tiles rendered with `[image] aovs` and merged carry every layer,
/// bit-identical to the untiled render with the same layers.
#[test]
fn merged_tiles_keep_their_layers() {
    let root = common::temp_dir("batch-tiles-layers");
    let scene = root.join("big.toml");
    let text = scene_text(24, 16, 4, 3).replacen(
        "[image]\n",
        "[image]\naovs = [\"depth\", \"light0.shadow\", \"normal\"]\n",
        1,
    );
    assert!(text.contains("aovs"), "scene_text starts with [image]");
    write(&scene, &text);
    let full = root.join("full.exr");
    let o = phongrt(&["render", s(&scene), "-o", s(&full)]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let tiles = root.join("tiles");
    let o = phongrt(&["batch", s(&scene), "-o", s(&tiles), "--tiles", "2x3"]);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let mut tile_files: Vec<PathBuf> = std::fs::read_dir(&tiles)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "exr"))
        .collect();
    tile_files.sort();
    assert_eq!(tile_files.len(), 6);
    let merged = root.join("merged.exr");
    let o = merge(&tile_files, &merged);
    assert_eq!(code(&o), 0, "{}", show(&o));
    let a = phongrt::film::read_exr(&full).unwrap();
    let b = phongrt::film::read_exr(&merged).unwrap();
    let names: Vec<&str> = a.channels.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "A",
            "B",
            "G",
            "R",
            "depth.Z",
            "light0.shadow",
            "normal.X",
            "normal.Y",
            "normal.Z"
        ]
    );
    for (ca, cb) in a.channels.iter().zip(&b.channels) {
        assert_eq!(ca.0, cb.0);
        let same =
            ca.1.iter()
                .zip(&cb.1)
                .all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(same, "channel {} differs after merging", ca.0);
    }
}
