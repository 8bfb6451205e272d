//! End-to-end tests of the `phongrt` binary.
//!
//! Every test gets a fresh folder under the system temp dir and runs the real binary in it.
//!
//! The bad-input contract: exit code 2; a short message on stderr (a few lines at most) that names the
//! file and the problem (with the TOML line where there is one); no panic and no backtrace; and nothing
//! on disk changes. Output files that already exist keep their bytes, and no new files appear in the
//! folder, hidden temp files included.
//!
//! Successful runs write the EXR (and PNG), may replace existing outputs, and print one line of
//! statistics on stderr.

mod common;

use common::TestDir;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use phongrt::film::{ExrData, read_exr};

// ---------------------------------------------------------------------------------------------------
// Harness
// ---------------------------------------------------------------------------------------------------

/// Bytes put in the output files before a failing run; they must still be there afterwards.
const KNOWN_EXR: &[u8] = b"known bytes: this is not an EXR and must not be touched\n";
const KNOWN_PNG: &[u8] = b"known bytes: this is not a PNG and must not be touched\n";

/// `out.exr` and `out.png` with known bytes.
fn known_outputs(dir: &TestDir) -> (PathBuf, PathBuf) {
    (
        dir.write("out.exr", KNOWN_EXR),
        dir.write("out.png", KNOWN_PNG),
    )
}

fn s(p: &Path) -> &str {
    p.to_str().expect("temp paths are UTF-8")
}

/// Runs the binary with `args` in `cwd`, without any backtrace setting inherited from the test run.
fn phongrt(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .output()
        .expect("cannot run the phongrt binary")
}

#[derive(Debug, PartialEq)]
enum Entry {
    Dir,
    /// The bytes, or `None` when the file cannot be read.
    File(Option<Vec<u8>>),
}

/// Every file and folder under `root` (hidden ones included), by relative path, with contents.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Entry> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        for e in entries {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(root).unwrap().to_path_buf();
            if p.is_dir() {
                stack.push(p);
                out.insert(rel, Entry::Dir);
            } else {
                out.insert(rel, Entry::File(std::fs::read(&p).ok()));
            }
        }
    }
    out
}

/// Asserts that nothing under the folder appeared, disappeared or changed.
fn assert_unchanged(
    before: &BTreeMap<PathBuf, Entry>,
    after: &BTreeMap<PathBuf, Entry>,
    ctx: &str,
) {
    let added: Vec<_> = after.keys().filter(|k| !before.contains_key(*k)).collect();
    let removed: Vec<_> = before.keys().filter(|k| !after.contains_key(*k)).collect();
    let changed: Vec<_> = before
        .iter()
        .filter(|(k, v)| after.get(*k).is_some_and(|w| w != *v))
        .map(|(k, _)| k)
        .collect();
    assert!(
        added.is_empty() && removed.is_empty() && changed.is_empty(),
        "a failing run must not touch the disk: added {added:?}, removed {removed:?}, changed {changed:?}\n{ctx}"
    );
}

/// Runs a command that must fail as bad input, and checks the whole contract. `needles` must each
/// appear in stderr (case-insensitively). Returns stderr.
fn expect_bad_input(dir: &TestDir, args: &[&str], needles: &[&str]) -> String {
    let before = snapshot(&dir.path);
    let out = phongrt(&dir.path, args);
    let after = snapshot(&dir.path);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let ctx = format!(
        "command: phongrt {args:?}\nexit: {:?}\nstderr:\n{stderr}",
        out.status.code()
    );
    assert_eq!(
        out.status.code(),
        Some(2),
        "bad input must exit with code 2\n{ctx}"
    );
    assert!(!stderr.contains("panicked"), "must not panic\n{ctx}");
    assert!(
        !stderr.contains("RUST_BACKTRACE"),
        "must not suggest a backtrace\n{ctx}"
    );
    let lines = stderr.lines().filter(|l| !l.trim().is_empty()).count();
    assert!(lines >= 1, "must explain the error on stderr\n{ctx}");
    assert!(
        lines <= 3,
        "the message must be short, got {lines} lines\n{ctx}"
    );
    let lower = stderr.to_lowercase();
    for n in needles {
        assert!(
            lower.contains(&n.to_lowercase()),
            "stderr must mention {n:?}\n{ctx}"
        );
    }
    assert_unchanged(&before, &after, &ctx);
    stderr
}

/// Writes `text` as `<case>.toml` (plus `extra` files, e.g. OBJs) into a fresh folder that also holds
/// `out.exr` and `out.png` with known bytes, renders it to those, and checks the bad-input contract.
/// The message must mention every needle (the file it names is among them: the scene or the OBJ).
fn bad_scene_with(case: &str, text: &str, extra: &[(&str, &[u8])], needles: &[&str]) -> String {
    let dir = TestDir::new(case);
    let scene = dir.write(&format!("{case}.toml"), text);
    for (rel, bytes) in extra {
        dir.write(rel, bytes);
    }
    let (exr, png) = known_outputs(&dir);
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&exr), "--png", s(&png)],
        needles,
    )
}

/// [`bad_scene_with`] for a scene whose error is in the scene file: the message must name it.
fn bad_scene(case: &str, text: &str, needles: &[&str]) -> String {
    let name = format!("{case}.toml");
    let mut all = vec![name.as_str()];
    all.extend_from_slice(needles);
    bad_scene_with(case, text, &[], &all)
}

/// Runs a command that must succeed; returns stderr.
fn expect_ok(cwd: &Path, args: &[&str]) -> String {
    let out = phongrt(cwd, args);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "command: phongrt {args:?}\nstderr:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

// ---------------------------------------------------------------------------------------------------
// Scenes
// ---------------------------------------------------------------------------------------------------

/// A red sphere on a plane under a point light, 16x12.
const BASE: &str = r#"[image]
width = 16
height = 12
background = [0, 0, 0]

[camera]
eye = [0, 1, 5]
look_at = [0, 0, 0]
fov_y = 40

[lighting]
global_ambient = [0.2, 0.2, 0.2]

[[light]]
kind = "point"
position = [2, 4, 3]
diffuse = [1, 1, 1]

[[material]]
name = "red"
diffuse = [0.8, 0.1, 0.1]

[[object]]
kind = "sphere"
center = [0, 0, 0]
radius = 1
material = "red"

[[object]]
kind = "plane"
point = [0, -1, 0]
normal = [0, 1, 0]
"#;

/// The point light's kind and position lines in [`BASE`], for swapping in other light kinds.
const POINT_LIGHT: &str = "kind = \"point\"\nposition = [2, 4, 3]\n";

/// Replaces the only occurrence of `from` in `text`.
fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(
        text.matches(from).count(),
        1,
        "test bug: {from:?} must occur exactly once in the scene"
    );
    text.replacen(from, to, 1)
}

/// `"line N:"` for the line holding the only occurrence of `needle`.
fn line_of(text: &str, needle: &str) -> String {
    assert_eq!(
        text.matches(needle).count(),
        1,
        "test bug: {needle:?} must occur exactly once in the scene"
    );
    line_of_nth(text, needle, 0)
}

/// `"line N:"` for the line holding occurrence `k` (0-based) of `needle`.
fn line_of_nth(text: &str, needle: &str, k: usize) -> String {
    let (at, _) = text
        .match_indices(needle)
        .nth(k)
        .expect("test bug: needle not found");
    format!("line {}:", text[..at].matches('\n').count() + 1)
}

/// The `[[light]]` header line (where errors about a missing light key point).
fn light_line(text: &str) -> String {
    line_of(text, "[[light]]")
}

/// The `[[object]]` header line of object `k` (0 = the sphere, 1 = the plane).
fn object_line(text: &str, k: usize) -> String {
    line_of_nth(text, "[[object]]", k)
}

/// `BASE` plus a mesh object that loads `file`.
fn with_mesh(file: &str) -> String {
    format!("{BASE}\n[[object]]\nkind = \"mesh\"\nfile = \"{file}\"\n")
}

// ---------------------------------------------------------------------------------------------------
// Output checks
// ---------------------------------------------------------------------------------------------------

/// Reads an EXR and checks its size, its channel set (exactly A, B, G, R) and that every value is finite.
fn read_checked(path: &Path, width: usize, height: usize) -> ExrData {
    let exr = read_exr(path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((exr.width, exr.height), (width, height), "EXR size");
    let names: Vec<&str> = exr.channels.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["A", "B", "G", "R"], "EXR channels");
    for (name, values) in &exr.channels {
        assert_eq!(values.len(), width * height, "channel {name} length");
        assert!(
            values.iter().all(|v| v.is_finite()),
            "channel {name} has non-finite values"
        );
    }
    exr
}

fn at(exr: &ExrData, channel: &str, x: usize, y: usize) -> f32 {
    exr.channel(channel).unwrap()[y * exr.width + x]
}

/// The width and height from a PNG's IHDR, after checking the signature.
fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "not a PNG");
    assert_eq!(&bytes[12..16], b"IHDR", "PNG must start with IHDR");
    let be = |r: std::ops::Range<usize>| u32::from_be_bytes(bytes[r].try_into().unwrap());
    (be(16..20), be(20..24))
}

/// The one stderr line of a successful render: "... render 0.012 s, 3.45 Mrays/s".
fn check_stats_line(stderr: &str) {
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "exactly one stderr line expected:\n{stderr}"
    );
    let line = lines[0];
    let i = line
        .find("render ")
        .unwrap_or_else(|| panic!("no \"render \" in {line:?}"));
    let rest = &line[i + "render ".len()..];
    let len = rest
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(rest.len());
    let num = &rest[..len];
    let (int, frac) = num
        .split_once('.')
        .unwrap_or_else(|| panic!("render time {num:?} has no decimals in {line:?}"));
    assert!(
        !int.is_empty() && int.bytes().all(|b| b.is_ascii_digit()),
        "render time {num:?} in {line:?}"
    );
    assert!(
        frac.len() == 3 && frac.bytes().all(|b| b.is_ascii_digit()),
        "render time {num:?} needs 3 decimals in {line:?}"
    );
    assert!(
        rest[len..].starts_with(" s"),
        "render time must be followed by \" s\" in {line:?}"
    );
    assert!(line.contains("Mrays/s"), "no Mrays/s in {line:?}");
}

// ---------------------------------------------------------------------------------------------------
// Successful runs
// ---------------------------------------------------------------------------------------------------

#[test]
fn valid_scene_renders_exr_and_png() {
    let dir = TestDir::new("valid");
    let scene = dir.write("scene.toml", BASE);
    let exr_path = dir.join("out.exr");
    let png_path = dir.join("preview.png");
    let stderr = expect_ok(
        &dir.path,
        &[
            "render",
            s(&scene),
            "-o",
            s(&exr_path),
            "--png",
            s(&png_path),
        ],
    );
    check_stats_line(&stderr);

    // Exactly the two outputs are new: no temp files left behind.
    let names: Vec<PathBuf> = snapshot(&dir.path).into_keys().collect();
    assert_eq!(
        names,
        [
            PathBuf::from("out.exr"),
            PathBuf::from("preview.png"),
            PathBuf::from("scene.toml")
        ]
    );

    let exr = read_checked(&exr_path, 16, 12);
    // The sphere fills the middle of the image: full coverage there, and red.
    for y in 5..=7 {
        for x in 7..=9 {
            assert_eq!(at(&exr, "A", x, y), 1.0, "A at sphere pixel ({x}, {y})");
        }
    }
    let (r, g, b) = (
        at(&exr, "R", 8, 6),
        at(&exr, "G", 8, 6),
        at(&exr, "B", 8, 6),
    );
    assert!(
        r > g && r > b && r > 0.0,
        "sphere pixel should be red, got ({r}, {g}, {b})"
    );
    // The top-left corner looks above the horizon: background, no coverage.
    assert_eq!(at(&exr, "A", 0, 0), 0.0, "A above the horizon");
    assert_eq!(
        [
            at(&exr, "R", 0, 0),
            at(&exr, "G", 0, 0),
            at(&exr, "B", 0, 0)
        ],
        [0.0; 3],
        "background colour"
    );
    // Every coverage value is a fraction.
    assert!(
        exr.channel("A")
            .unwrap()
            .iter()
            .all(|&a| (0.0..=1.0).contains(&a))
    );

    let png = std::fs::read(&png_path).unwrap();
    assert_eq!(png_size(&png), (16, 12));
}

#[test]
fn render_replaces_existing_outputs() {
    let dir = TestDir::new("overwrite");
    let scene = dir.write("scene.toml", BASE);
    let (exr_path, png_path) = known_outputs(&dir);
    let stderr = expect_ok(
        &dir.path,
        &[
            "render",
            s(&scene),
            "-o",
            s(&exr_path),
            "--png",
            s(&png_path),
        ],
    );
    check_stats_line(&stderr);
    read_checked(&exr_path, 16, 12);
    let png = std::fs::read(&png_path).unwrap();
    assert_ne!(png, KNOWN_PNG);
    assert_eq!(png_size(&png), (16, 12));
    let names: Vec<PathBuf> = snapshot(&dir.path).into_keys().collect();
    assert_eq!(
        names,
        [
            PathBuf::from("out.exr"),
            PathBuf::from("out.png"),
            PathBuf::from("scene.toml")
        ]
    );
}

#[test]
fn image_output_is_used_without_dash_o_relative_to_the_scene_folder() {
    let dir = TestDir::new("image-output");
    let text = edit(
        BASE,
        "height = 12\n",
        "height = 12\noutput = \"renders/from-scene.exr\"\n",
    );
    // A mesh next to the scene file, to check that its path resolves against the scene folder too.
    let text = format!(
        "{text}\n[[object]]\nkind = \"mesh\"\nfile = \"tri.obj\"\ntranslate = [2, 0, -2]\n"
    );
    dir.write("scenes/scene.toml", &text);
    dir.write("scenes/tri.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    dir.mkdir("scenes/renders");
    let elsewhere = dir.mkdir("elsewhere");
    let expected = dir.join("scenes/renders/from-scene.exr");

    // An absolute scene path, run from an unrelated folder.
    let scene_abs = dir.join("scenes/scene.toml");
    let stderr = expect_ok(&elsewhere, &["render", s(&scene_abs)]);
    check_stats_line(&stderr);
    read_checked(&expected, 16, 12);
    assert!(
        std::fs::read_dir(&elsewhere).unwrap().next().is_none(),
        "nothing may be written to the working folder"
    );

    // A relative scene path in a subfolder of the working folder.
    std::fs::remove_file(&expected).unwrap();
    let stderr = expect_ok(&dir.path, &["render", "scenes/scene.toml"]);
    check_stats_line(&stderr);
    read_checked(&expected, 16, 12);

    let names: Vec<PathBuf> = snapshot(&dir.path).into_keys().collect();
    let want: Vec<PathBuf> = [
        "elsewhere",
        "scenes",
        "scenes/renders",
        "scenes/renders/from-scene.exr",
        "scenes/scene.toml",
        "scenes/tri.obj",
    ]
    .iter()
    .map(PathBuf::from)
    .collect();
    assert_eq!(names, want);
}

#[test]
fn dash_o_overrides_image_output() {
    let dir = TestDir::new("override");
    let text = edit(
        BASE,
        "height = 12\n",
        "height = 12\noutput = \"from-scene.exr\"\n",
    );
    let scene = dir.write("scene.toml", &text);
    let out = dir.join("override.exr");
    check_stats_line(&expect_ok(&dir.path, &["render", s(&scene), "-o", s(&out)]));
    read_checked(&out, 16, 12);
    assert!(
        !dir.join("from-scene.exr").exists(),
        "-o must replace [image] output, not add to it"
    );
}

#[test]
fn thread_count_does_not_change_the_image() {
    let dir = TestDir::new("threads");
    // Several jittered samples per pixel, so that the sample order matters.
    let text = edit(BASE, "height = 12\n", "height = 12\nsamples = 4\n");
    let scene = dir.write("scene.toml", &text);
    let one = dir.join("one.exr");
    let two = dir.join("two.exr");
    check_stats_line(&expect_ok(
        &dir.path,
        &["render", s(&scene), "-o", s(&one), "--threads", "1"],
    ));
    check_stats_line(&expect_ok(
        &dir.path,
        &["render", s(&scene), "-o", s(&two), "--threads", "2"],
    ));
    let (a, b) = (read_checked(&one, 16, 12), read_checked(&two, 16, 12));
    let bits = |e: &ExrData| -> Vec<(String, Vec<u32>)> {
        e.channels
            .iter()
            .map(|(n, v)| (n.clone(), v.iter().map(|x| x.to_bits()).collect()))
            .collect()
    };
    assert!(
        bits(&a) == bits(&b),
        "--threads 1 and --threads 2 must give bit-identical pixels"
    );
    // Antialiasing really happened: some edge pixel is partly covered.
    assert!(
        a.channel("A").unwrap().iter().any(|&x| x > 0.0 && x < 1.0),
        "expected fractional coverage at edges"
    );
}

// ---------------------------------------------------------------------------------------------------
// Bad input: the scene file itself
// ---------------------------------------------------------------------------------------------------

#[test]
fn missing_scene_file() {
    let dir = TestDir::new("missing-scene");
    let (exr, png) = known_outputs(&dir);
    let scene = dir.join("nope.toml");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&exr), "--png", s(&png)],
        &["nope.toml", "no such file"],
    );
}

#[test]
fn scene_is_a_directory() {
    let dir = TestDir::new("scene-dir");
    let (exr, png) = known_outputs(&dir);
    let scene = dir.mkdir("scene-folder.toml");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&exr), "--png", s(&png)],
        &["scene-folder.toml", "read"],
    );
}

#[test]
fn scene_is_not_utf8() {
    let dir = TestDir::new("scene-binary");
    let (exr, png) = known_outputs(&dir);
    let scene = dir.write("binary.toml", b"\xff\xfe[image]\x00\n");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&exr), "--png", s(&png)],
        &["binary.toml", "UTF-8"],
    );
}

#[test]
fn scene_without_read_permission() {
    use std::os::unix::fs::PermissionsExt;
    let dir = TestDir::new("scene-noperm");
    let (exr, png) = known_outputs(&dir);
    let scene = dir.write("locked.toml", BASE);
    std::fs::set_permissions(&scene, std::fs::Permissions::from_mode(0o000)).unwrap();
    if std::fs::read(&scene).is_ok() {
        // Running as root: permissions do not stop reads, so there is nothing to test here.
        eprintln!("skipped: file permissions are not enforced for this user");
    } else {
        expect_bad_input(
            &dir,
            &["render", s(&scene), "-o", s(&exr), "--png", s(&png)],
            &["locked.toml", "permission"],
        );
    }
    std::fs::set_permissions(&scene, std::fs::Permissions::from_mode(0o644)).unwrap();
}

#[test]
fn toml_syntax_errors_report_the_right_line() {
    // A stray `=` in a value.
    let text = edit(BASE, "fov_y = 40\n", "fov_y = = 40\n");
    bad_scene("syntax-equals", &text, &[&line_of(&text, "fov_y = = 40")]);
    // An unclosed table header.
    let text = edit(BASE, "[camera]\n", "[camera\n");
    bad_scene("syntax-header", &text, &[&line_of(&text, "[camera\n"), "]"]);
    // A key given twice: the second one is the error.
    let text = edit(BASE, "height = 12\n", "height = 12\nwidth = 3\n");
    bad_scene(
        "syntax-duplicate",
        &text,
        &[&line_of(&text, "width = 3"), "duplicate"],
    );
    // An unterminated string.
    let text = edit(BASE, "name = \"red\"\n", "name = \"red\n");
    bad_scene("syntax-string", &text, &[&line_of(&text, "name = \"red\n")]);
}

#[test]
fn empty_scene_file() {
    bad_scene("empty", "", &["image"]);
}

#[test]
fn missing_required_table() {
    let text = edit(
        BASE,
        "[camera]\neye = [0, 1, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n",
        "",
    );
    bad_scene("no-camera", &text, &["camera"]);
}

// ---------------------------------------------------------------------------------------------------
// Bad input: unknown keys, wrong types, unknown kinds
// ---------------------------------------------------------------------------------------------------

#[test]
fn unknown_key_at_top_level() {
    let text = format!("renderer = \"fast\"\n{BASE}");
    bad_scene("unknown-top", &text, &["renderer", "line 1:"]);
    let text = format!("{BASE}\n[postfx]\nbloom = 1\n");
    bad_scene(
        "unknown-top-table",
        &text,
        &["postfx", &line_of(&text, "[postfx]")],
    );
}

#[test]
fn unknown_key_in_image() {
    let text = edit(BASE, "height = 12\n", "height = 12\ngamma = 2.2\n");
    bad_scene("unknown-image", &text, &["gamma", &line_of(&text, "gamma")]);
}

#[test]
fn unknown_key_in_camera() {
    let text = edit(BASE, "fov_y = 40\n", "fov_y = 40\nzoom = 2\n");
    bad_scene("unknown-camera", &text, &["zoom", &line_of(&text, "zoom")]);
}

#[test]
fn unknown_key_in_lighting() {
    let text = edit(
        BASE,
        "global_ambient = [0.2, 0.2, 0.2]\n",
        "global_ambient = [0.2, 0.2, 0.2]\nfog = true\n",
    );
    bad_scene("unknown-lighting", &text, &["fog", &line_of(&text, "fog")]);
}

#[test]
fn unknown_key_in_light() {
    let text = edit(
        BASE,
        "diffuse = [1, 1, 1]\n",
        "diffuse = [1, 1, 1]\nintensity = 5\n",
    );
    bad_scene(
        "unknown-light",
        &text,
        &["intensity", &line_of(&text, "intensity")],
    );
}

#[test]
fn unknown_key_in_material() {
    let text = edit(
        BASE,
        "name = \"red\"\n",
        "name = \"red\"\nroughness = 0.5\n",
    );
    bad_scene(
        "unknown-material",
        &text,
        &["roughness", &line_of(&text, "roughness")],
    );
}

#[test]
fn unknown_key_in_object() {
    let text = edit(BASE, "radius = 1\n", "radius = 1\ncolour = [1, 0, 0]\n");
    bad_scene(
        "unknown-object",
        &text,
        &["colour", &line_of(&text, "colour")],
    );
}

#[test]
fn wrong_types() {
    let text = edit(BASE, "width = 16\n", "width = \"big\"\n");
    bad_scene("type-width", &text, &["big", &line_of(&text, "width = ")]);
    let text = edit(BASE, "radius = 1\n", "radius = \"one\"\n");
    bad_scene("type-radius", &text, &["one", &line_of(&text, "radius = ")]);
    let text = edit(BASE, "height = 12\n", "height = 12.5\n");
    bad_scene(
        "type-height-float",
        &text,
        &["12.5", &line_of(&text, "height = 12.5")],
    );
    let text = edit(BASE, "width = 16\n", "width = -16\n");
    bad_scene(
        "type-width-negative",
        &text,
        &["-16", &line_of(&text, "width = -16")],
    );
    let text = edit(BASE, "position = [2, 4, 3]\n", "position = [2, 4]\n");
    bad_scene(
        "type-position-short",
        &text,
        &[&line_of(&text, "position = [2, 4]")],
    );
    let text = edit(
        BASE,
        "diffuse = [1, 1, 1]\n",
        "diffuse = [1, 1, 1]\nshadows = \"yes\"\n",
    );
    bad_scene("type-shadows", &text, &["yes", &line_of(&text, "shadows")]);
}

#[test]
fn unknown_light_kind() {
    let text = edit(BASE, "kind = \"point\"\n", "kind = \"area\"\n");
    bad_scene(
        "light-kind",
        &text,
        &["area", &line_of(&text, "kind = \"area\"")],
    );
}

#[test]
fn unknown_object_kind() {
    let text = edit(BASE, "kind = \"sphere\"\n", "kind = \"cube\"\n");
    bad_scene(
        "object-kind",
        &text,
        &["cube", &line_of(&text, "kind = \"cube\"")],
    );
}

// ---------------------------------------------------------------------------------------------------
// Bad input: numbers out of range
// ---------------------------------------------------------------------------------------------------

#[test]
fn non_finite_numbers_in_colours() {
    let cases = [
        (
            "diffuse = [0.8, 0.1, 0.1]",
            "diffuse = [0.8, nan, 0.1]",
            "nan",
        ),
        ("diffuse = [1, 1, 1]", "diffuse = [inf, 1, 1]", "inf"),
        (
            "background = [0, 0, 0]",
            "background = [0, 0, -inf]",
            "-inf",
        ),
        (
            "global_ambient = [0.2, 0.2, 0.2]",
            "global_ambient = [+nan, 0.2, 0.2]",
            "nan",
        ),
    ];
    for (i, (from, to, value)) in cases.iter().enumerate() {
        let text = edit(BASE, from, to);
        bad_scene(&format!("colour-{i}"), &text, &[value, &line_of(&text, to)]);
    }
}

#[test]
fn non_finite_numbers_in_positions() {
    let cases = [
        ("position = [2, 4, 3]", "position = [2, nan, 3]", "nan"),
        ("center = [0, 0, 0]", "center = [inf, 0, 0]", "inf"),
        ("point = [0, -1, 0]", "point = [0, -inf, 0]", "-inf"),
        ("eye = [0, 1, 5]", "eye = [0, 1, nan]", "nan"),
    ];
    for (i, (from, to, value)) in cases.iter().enumerate() {
        let text = edit(BASE, from, to);
        bad_scene(
            &format!("position-{i}"),
            &text,
            &[value, &line_of(&text, to)],
        );
    }
}

#[test]
fn non_finite_scalars() {
    let text = edit(BASE, "radius = 1\n", "radius = nan\n");
    bad_scene(
        "radius-nan",
        &text,
        &["nan", &line_of(&text, "radius = nan")],
    );
    let text = edit(BASE, "fov_y = 40\n", "fov_y = inf\n");
    bad_scene("fov-inf", &text, &["inf", &line_of(&text, "fov_y = inf")]);
}

#[test]
fn radius_must_be_positive() {
    for r in ["0", "-1"] {
        let text = edit(BASE, "radius = 1\n", &format!("radius = {r}\n"));
        bad_scene(
            &format!("radius{r}"),
            &text,
            &["radius", &line_of(&text, &format!("radius = {r}\n"))],
        );
    }
}

#[test]
fn width_and_height_must_be_positive() {
    let text = edit(BASE, "width = 16\n", "width = 0\n");
    bad_scene("width-0", &text, &["width"]);
    let text = edit(BASE, "height = 12\n", "height = 0\n");
    bad_scene("height-0", &text, &["height"]);
}

#[test]
fn fov_y_must_be_inside_0_180() {
    for fov in ["0", "180", "200", "-5"] {
        let text = edit(BASE, "fov_y = 40\n", &format!("fov_y = {fov}\n"));
        bad_scene(
            &format!("fov{fov}"),
            &text,
            &["fov_y", &line_of(&text, &format!("fov_y = {fov}\n"))],
        );
    }
}

#[test]
fn unknown_material_name() {
    let text = edit(BASE, "material = \"red\"\n", "material = \"blue\"\n");
    bad_scene(
        "unknown-material-name",
        &text,
        &["blue", &object_line(&text, 0)],
    );
}

// ---------------------------------------------------------------------------------------------------
// Bad input: meshes
// ---------------------------------------------------------------------------------------------------

#[test]
fn obj_garbage_text() {
    let obj: &[u8] = b"this is not an OBJ file\njust some words\n";
    bad_scene_with(
        "obj-words",
        &with_mesh("words.obj"),
        &[("words.obj", obj)],
        &["words.obj", "obj"],
    );
    let obj: &[u8] = b"v one two three\nf 1 2 3\n";
    bad_scene_with(
        "obj-bad-numbers",
        &with_mesh("numbers.obj"),
        &[("numbers.obj", obj)],
        &["numbers.obj", "parse"],
    );
    let obj: &[u8] = b"v 0 0 0\nv 1 0 0\nf a b c\n";
    bad_scene_with(
        "obj-bad-face",
        &with_mesh("face.obj"),
        &[("face.obj", obj)],
        &["face.obj", "parse"],
    );
    let obj: &[u8] = b"\xff\xfe\x00\x01binary\x02\x03\nv 1 2\n";
    bad_scene_with(
        "obj-binary",
        &with_mesh("binary.obj"),
        &[("binary.obj", obj)],
        &["binary.obj", "obj"],
    );
    let obj: &[u8] = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n";
    bad_scene_with(
        "obj-index",
        &with_mesh("index.obj"),
        &[("index.obj", obj)],
        &["index.obj", "index"],
    );
    let obj: &[u8] = b"v 0 0 0\nv nan 0 0\nv 0 1 0\nf 1 2 3\n";
    bad_scene_with(
        "obj-nan",
        &with_mesh("nan.obj"),
        &[("nan.obj", obj)],
        &["nan.obj", "finite"],
    );
}

#[test]
fn obj_without_triangles() {
    let obj: &[u8] = b"v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    bad_scene_with(
        "obj-points",
        &with_mesh("points.obj"),
        &[("points.obj", obj)],
        &["points.obj", "triangles"],
    );
}

#[test]
fn obj_file_missing() {
    bad_scene_with(
        "obj-missing",
        &with_mesh("missing.obj"),
        &[],
        &["missing.obj", "no such file"],
    );
}

#[test]
fn mesh_without_file_key() {
    let text = format!("{BASE}\n[[object]]\nkind = \"mesh\"\n");
    bad_scene("mesh-no-file", &text, &["file", &object_line(&text, 2)]);
}

// ---------------------------------------------------------------------------------------------------
// Bad input: directions, spot lights, attenuation, keys that do not fit the kind
// ---------------------------------------------------------------------------------------------------

#[test]
fn zero_length_directions() {
    let text = edit(
        BASE,
        POINT_LIGHT,
        "kind = \"directional\"\ndirection = [0, 0, 0]\n",
    );
    let at = line_of(&text, "direction = [0, 0, 0]");
    bad_scene("dir-directional", &text, &["direction", &at]);
    let text = edit(
        BASE,
        POINT_LIGHT,
        "kind = \"spot\"\nposition = [2, 4, 3]\ndirection = [0, 0, 0]\nspot_cutoff = 30\n",
    );
    let at = line_of(&text, "direction = [0, 0, 0]");
    bad_scene("dir-spot", &text, &["direction", &at]);
    let text = edit(BASE, "normal = [0, 1, 0]\n", "normal = [0, 0, 0]\n");
    let at = line_of(&text, "normal = [0, 0, 0]");
    bad_scene("plane-normal", &text, &["normal", &at]);
}

#[test]
fn spot_cutoff_out_of_range() {
    for c in ["95", "0", "-1"] {
        let light = format!(
            "kind = \"spot\"\nposition = [2, 4, 3]\ndirection = [-2, -4, -3]\nspot_cutoff = {c}\n"
        );
        let text = edit(BASE, POINT_LIGHT, &light);
        bad_scene(
            &format!("cutoff{c}"),
            &text,
            &[
                "spot_cutoff",
                &line_of(&text, &format!("spot_cutoff = {c}\n")),
            ],
        );
    }
}

#[test]
fn spot_exponent_negative() {
    let light = "kind = \"spot\"\nposition = [2, 4, 3]\ndirection = [-2, -4, -3]\nspot_cutoff = 30\nspot_exponent = -1\n";
    let text = edit(BASE, POINT_LIGHT, light);
    let at = line_of(&text, "spot_exponent = -1");
    bad_scene("exponent", &text, &["spot_exponent", &at]);
}

#[test]
fn attenuation_negative_or_all_zero() {
    for (i, a) in ["[1, -1, 0]", "[0, 0, 0]", "[-1, 0, 0.5]"]
        .iter()
        .enumerate()
    {
        let text = edit(
            BASE,
            "position = [2, 4, 3]\n",
            &format!("position = [2, 4, 3]\nattenuation = {a}\n"),
        );
        bad_scene(
            &format!("attenuation-{i}"),
            &text,
            &[
                "attenuation",
                &line_of(&text, &format!("attenuation = {a}")),
            ],
        );
    }
}

#[test]
fn light_key_that_does_not_apply_to_the_kind() {
    // `position` on a directional light.
    let text = edit(
        BASE,
        POINT_LIGHT,
        "kind = \"directional\"\nposition = [2, 4, 3]\ndirection = [0, -1, 0]\n",
    );
    bad_scene(
        "position-directional",
        &text,
        &[
            "position",
            "directional",
            &line_of(&text, "position = [2, 4, 3]"),
        ],
    );
    // `attenuation` on a directional light.
    let text = edit(
        BASE,
        POINT_LIGHT,
        "kind = \"directional\"\ndirection = [0, -1, 0]\nattenuation = [1, 0, 0]\n",
    );
    bad_scene(
        "attenuation-directional",
        &text,
        &[
            "attenuation",
            "directional",
            &line_of(&text, "attenuation = [1, 0, 0]"),
        ],
    );
    // `spot_cutoff` on a point light.
    let text = edit(
        BASE,
        POINT_LIGHT,
        "kind = \"point\"\nposition = [2, 4, 3]\nspot_cutoff = 30\n",
    );
    bad_scene(
        "cutoff-point",
        &text,
        &["spot_cutoff", "point", &line_of(&text, "spot_cutoff = 30")],
    );
    // `position` on a headlight (it sits at the eye).
    let text = edit(
        BASE,
        POINT_LIGHT,
        "kind = \"headlight\"\nposition = [2, 4, 3]\n",
    );
    bad_scene(
        "position-headlight",
        &text,
        &[
            "position",
            "headlight",
            &line_of(&text, "position = [2, 4, 3]"),
        ],
    );
}

#[test]
fn object_key_that_does_not_apply_to_the_kind() {
    // `radius` on a plane.
    let text = edit(
        BASE,
        "normal = [0, 1, 0]\n",
        "normal = [0, 1, 0]\nradius = 2\n",
    );
    bad_scene(
        "radius-plane",
        &text,
        &["radius", "plane", &line_of(&text, "radius = 2")],
    );
    // `normal` on a sphere.
    let text = edit(BASE, "radius = 1\n", "radius = 1\nnormal = [0, 1, 0]\n");
    bad_scene(
        "normal-sphere",
        &text,
        &[
            "normal",
            "sphere",
            &line_of_nth(&text, "normal = [0, 1, 0]", 0),
        ],
    );
    // `center` on a mesh.
    let text = format!("{}center = [0, 0, 0]\n", with_mesh("tri.obj"));
    let obj: &[u8] = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    bad_scene_with(
        "center-mesh",
        &text,
        &[("tri.obj", obj)],
        &[
            "center-mesh.toml",
            "center",
            "mesh",
            &line_of_nth(&text, "center = [0, 0, 0]", 1),
        ],
    );
}

#[test]
fn missing_required_light_key() {
    let text = edit(BASE, POINT_LIGHT, "kind = \"directional\"\n");
    bad_scene(
        "directional-no-direction",
        &text,
        &["direction", &light_line(&text)],
    );
}

// ---------------------------------------------------------------------------------------------------
// Bad input: output paths
// ---------------------------------------------------------------------------------------------------

#[test]
fn output_with_wrong_extension() {
    let dir = TestDir::new("wrong-ext");
    let scene = dir.write("scene.toml", BASE);
    let (exr, png) = known_outputs(&dir);
    // -o must be .exr (an existing PNG is not overwritten by mistake).
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&png)],
        &["out.png", ".exr"],
    );
    let tiff = dir.join("out.tiff");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&tiff)],
        &["out.tiff", ".exr"],
    );
    let bare = dir.join("out");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&bare)],
        &["out", ".exr"],
    );
    // --png must be .png.
    let jpg = dir.join("preview.jpg");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&exr), "--png", s(&jpg)],
        &["preview.jpg", ".png"],
    );
    // [image] output must be .exr too.
    let text = edit(
        BASE,
        "height = 12\n",
        "height = 12\noutput = \"from-scene.png\"\n",
    );
    let scene2 = dir.write("scene2.toml", &text);
    expect_bad_input(&dir, &["render", s(&scene2)], &["from-scene.png", ".exr"]);
}

#[test]
fn output_folder_does_not_exist() {
    let dir = TestDir::new("no-folder");
    let scene = dir.write("scene.toml", BASE);
    let (exr, _png) = known_outputs(&dir);
    let out = dir.join("nowhere/out.exr");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&out)],
        &["nowhere", "does not exist"],
    );
    // The EXR folder exists but the PNG folder does not: the EXR must not be written either.
    let png = dir.join("nowhere/preview.png");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&exr), "--png", s(&png)],
        &["nowhere", "does not exist"],
    );
    // The same for [image] output.
    let text = edit(
        BASE,
        "height = 12\n",
        "height = 12\noutput = \"nowhere/from-scene.exr\"\n",
    );
    let scene2 = dir.write("scene2.toml", &text);
    expect_bad_input(
        &dir,
        &["render", s(&scene2)],
        &["nowhere", "does not exist"],
    );
}

#[test]
fn output_is_an_existing_folder() {
    let dir = TestDir::new("out-folder");
    let scene = dir.write("scene.toml", BASE);
    let out = dir.mkdir("out.exr");
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&out)],
        &["out.exr", "folder"],
    );
}

#[test]
fn no_output_given() {
    let dir = TestDir::new("no-output");
    let scene = dir.write("scene.toml", BASE);
    known_outputs(&dir);
    expect_bad_input(&dir, &["render", s(&scene)], &["scene.toml", "output"]);
    // The same when run from the scene's folder with a relative path.
    expect_bad_input(
        &dir,
        &["render", "scene.toml", "--png", "out.png"],
        &["scene.toml", "output"],
    );
}

#[test]
fn output_path_with_trailing_slash() {
    let dir = TestDir::new("trailing-slash-exr");
    let scene = dir.write("scene.toml", BASE);
    let out = format!("{}/", s(&dir.join("new.exr")));
    expect_bad_input(&dir, &["render", s(&scene), "-o", &out], &["new.exr"]);
}

#[test]
fn png_path_with_trailing_slash_leaves_the_exr_alone() {
    let dir = TestDir::new("trailing-slash-png");
    let scene = dir.write("scene.toml", BASE);
    let (exr, _png) = known_outputs(&dir);
    let png = format!("{}/", s(&dir.join("new.png")));
    expect_bad_input(
        &dir,
        &["render", s(&scene), "-o", s(&exr), "--png", &png],
        &["new.png"],
    );
}
