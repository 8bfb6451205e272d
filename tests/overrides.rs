//! Command-line overrides (`--size`, `--samples`, `--set`, `--exposure`) and scene-file messages.
//!
//! An override must render exactly what the same change written into the file renders: each case
//! below edits the TOML text (the independent reference) and compares the EXRs pixel for pixel.
//! Messages must name the key path and the key's own line (or the override), in TOML's words.

mod common;

use common::TestDir;
use std::path::Path;
use std::process::{Command, Output};

use phongrt::film::read_exr;

const BASE: &str = r#"[image]
width = 16
height = 12
background = [0, 0, 0]

[camera]
eye = [0, 1, 5]
look_at = [0, 0, 0]
fov_y = 40

[[light]]
kind = "point"
position = [2, 4, 3]
diffuse = [1, 1, 1]
specular = [1, 1, 1]

[[light]]
kind = "directional"
direction = [-1, -1, 0]
diffuse = [0.2, 0.3, 0.4]

[[material]]
name = "red"
diffuse = [0.8, 0.1, 0.1]
specular = [0.5, 0.5, 0.5]
shininess = 20

[[material]]
name = "blue"
diffuse = [0.1, 0.1, 0.8]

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

fn phongrt(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("cannot run the phongrt binary")
}

fn edit(text: &str, from: &str, to: &str) -> String {
    assert_eq!(text.matches(from).count(), 1, "test bug: {from:?}");
    text.replacen(from, to, 1)
}

fn line_of(text: &str, needle: &str) -> String {
    assert_eq!(text.matches(needle).count(), 1, "test bug: {needle:?}");
    let at = text.find(needle).unwrap();
    format!("line {}:", text[..at].matches('\n').count() + 1)
}

/// Renders `scene` (a file in `dir`) with `args`; panics unless it succeeds.
fn render(dir: &TestDir, scene: &str, out: &str, args: &[&str]) -> phongrt::film::ExrData {
    let mut all = vec!["render", scene, "-o", out];
    all.extend_from_slice(args);
    let o = phongrt(&dir.path, &all);
    assert!(
        o.status.success(),
        "phongrt {all:?} failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    read_exr(&dir.join(out)).unwrap()
}

fn same_pixels(a: &phongrt::film::ExrData, b: &phongrt::film::ExrData, what: &str) {
    assert_eq!((a.width, a.height), (b.width, b.height), "{what}: size");
    assert_eq!(a.channels.len(), b.channels.len(), "{what}: channels");
    for ((na, va), (nb, vb)) in a.channels.iter().zip(&b.channels) {
        assert_eq!(na, nb, "{what}: channel names");
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(va), bits(vb), "{what}: channel {na} differs");
    }
}

#[test]
fn each_override_renders_what_the_edited_file_renders() {
    let dir = TestDir::new("overrides-equal-edits");
    dir.write("base.toml", BASE);
    let cases: &[(&[&str], &str, &str)] = &[
        (
            &["--size", "20x10"],
            "width = 16\nheight = 12\n",
            "width = 20\nheight = 10\n",
        ),
        (
            &["--samples", "4"],
            "width = 16\n",
            "width = 16\nsamples = 4\n",
        ),
        (&["--set", "camera.fov_y=25"], "fov_y = 40", "fov_y = 25"),
        (
            &["--set", "image.shading=gouraud"],
            "width = 16\n",
            "width = 16\nshading = \"gouraud\"\n",
        ),
        (
            &["--set", "light[1].diffuse=[1,0,0]"],
            "diffuse = [0.2, 0.3, 0.4]",
            "diffuse = [1, 0, 0]",
        ),
        (
            &["--set", "object[0].material=\"blue\""],
            "material = \"red\"",
            "material = \"blue\"",
        ),
        (
            &["--set", "fog.mode=\"linear\"", "--set", "fog.end=8"],
            "[camera]",
            "[fog]\nmode = \"linear\"\nend = 8\n\n[camera]",
        ),
        // A later override wins over an earlier one, --set over --samples.
        (
            &["--samples", "2", "--set", "image.samples=3"],
            "width = 16\n",
            "width = 16\nsamples = 3\n",
        ),
    ];
    for (k, (args, from, to)) in cases.iter().enumerate() {
        let edited = format!("edited{k}.toml");
        dir.write(&edited, edit(BASE, from, to));
        let want = render(&dir, &edited, &format!("want{k}.exr"), &[]);
        let got = render(&dir, "base.toml", &format!("got{k}.exr"), args);
        same_pixels(&want, &got, &format!("{args:?}"));
    }
}

#[test]
fn exposure_scales_the_png_by_two_to_the_ev_and_leaves_the_exr() {
    let dir = TestDir::new("overrides-exposure");
    dir.write("s.toml", BASE);
    let plain = render(&dir, "s.toml", "a.exr", &["--png", "a.png"]);
    let exposed = render(
        &dir,
        "s.toml",
        "b.exr",
        &["--png", "b.png", "--exposure", "1.5"],
    );
    same_pixels(&plain, &exposed, "the EXR ignores --exposure");
    let png = image::open(dir.join("b.png")).unwrap().to_rgb8();
    let (r, g, b) = (
        exposed.channel("R").unwrap(),
        exposed.channel("G").unwrap(),
        exposed.channel("B").unwrap(),
    );
    let gain = 2f64.powf(1.5);
    // The sRGB encoding, in f64, of the exposed linear value.
    let srgb = |x: f32| {
        let v = (x as f64 * gain).clamp(0.0, 1.0);
        let s = if v <= 0.003_130_8 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        };
        s * 255.0
    };
    let mut brighter = 0;
    for (i, px) in png.pixels().enumerate() {
        for (c, lin) in [r[i], g[i], b[i]].into_iter().enumerate() {
            let want = srgb(lin);
            assert!(
                (px[c] as f64 - want).abs() <= 0.5 + 1e-3,
                "pixel {i} channel {c}: {} vs {want}",
                px[c]
            );
            if lin > 0.0 && lin * (gain as f32) < 1.0 {
                brighter += 1;
            }
        }
    }
    assert!(
        brighter > 100,
        "the test scene must have unclipped lit pixels"
    );
    // Negative stops darken.
    let o = phongrt(
        &dir.path,
        &[
            "render",
            "s.toml",
            "-o",
            "c.exr",
            "--png",
            "c.png",
            "--exposure",
            "-2",
        ],
    );
    assert!(o.status.success());
}

/// Every failing case: exit code 2, nothing written, and each needle in stderr.
#[test]
fn bad_overrides_and_bad_files_name_the_key_and_its_place() {
    let dir = TestDir::new("overrides-messages");
    dir.write("s.toml", BASE);
    let file_cases: &[(&str, &str, &str, &[&str])] = &[
        // (case, from, to, needles); "@L" is replaced by the line of `to`'s first line.
        (
            "string-for-integer",
            "width = 16",
            "width = \"600\"",
            &["@L", "`image.width`", "integer", "string (\"600\")"],
        ),
        (
            "array-for-number",
            "fov_y = 40",
            "fov_y = [40]",
            &["@L", "`camera.fov_y`", "number", "found an array"],
        ),
        (
            "short-array",
            "position = [2, 4, 3]",
            "position = [2, 4]",
            &["@L", "`light[0].position`", "array of 3 numbers", "found 2"],
        ),
        (
            "misspelt-key",
            "shininess = 20",
            "shinyness = 20",
            &[
                "@L",
                "`shinyness`",
                "material[0]",
                "did you mean `shininess`",
            ],
        ),
        (
            "misspelt-value",
            "kind = \"directional\"",
            "kind = \"directionl\"",
            &["@L", "`light[1].kind`", "did you mean \"directional\""],
        ),
        (
            "duplicate-key",
            "fov_y = 40",
            "fov_y = 40\nfov_y = 41",
            &["duplicate key `fov_y`", "[camera]"],
        ),
        (
            "samples-zero",
            "width = 16",
            "samples = 0\nwidth = 16",
            &["@L", "`image.samples`", "1..=65536"],
        ),
        (
            "cutoff-on-point-light",
            "specular = [1, 1, 1]\n",
            "specular = [1, 1, 1]\nspot_cutoff = 20\n",
            &["spot_cutoff", "point", "@L2"],
        ),
    ];
    for (case, from, to, needles) in file_cases {
        let text = edit(BASE, from, to);
        let file = format!("{case}.toml");
        dir.write(&file, &text);
        let line = line_of(&text, to.lines().next().unwrap());
        let line2 = to.lines().nth(1).map(|l| line_of(&text, l));
        let o = phongrt(&dir.path, &["render", &file, "-o", "never.exr"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{case}: {err}");
        assert!(err.contains(&file), "{case}: must name the file: {err}");
        for n in *needles {
            let n = match *n {
                "@L" => line.clone(),
                "@L2" => line2.clone().unwrap(),
                other => other.to_string(),
            };
            assert!(err.contains(&n), "{case}: {n:?} missing in: {err}");
        }
    }
    let override_cases: &[(&[&str], &[&str])] = &[
        (
            &["--set", "camera.fov_y=500"],
            &["--set camera.fov_y=500", "fov_y", "(0, 180)"],
        ),
        (
            &["--set", "image.width=\"x\""],
            &["--set image.width=\"x\"", "`image.width`", "integer"],
        ),
        (
            &["--set", "light[0].difuse=[1,0,0]"],
            &["--set light[0].difuse", "did you mean `diffuse`"],
        ),
        (
            &["--set", "light[5].diffuse=[1,0,0]"],
            &["light[5]", "2 [[light]] tables"],
        ),
        (&["--set", "light.diffuse=1"], &["light[0]"]),
        (&["--set", "camera.fov_y"], &["KEY=VALUE"]),
        (&["--set", "camera..fov_y=3"], &["key path"]),
        (
            &["--size", "0x12"],
            &["--size 0x12", "`image.width`", "at least 1"],
        ),
        (&["--size", "64"], &["WIDTHxHEIGHT"]),
        (&["--samples", "0"], &["--samples 0", "1..=65536"]),
    ];
    for (args, needles) in override_cases {
        let mut all = vec!["render", "s.toml", "-o", "never.exr"];
        all.extend_from_slice(args);
        let o = phongrt(&dir.path, &all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        for n in *needles {
            assert!(err.contains(n), "{args:?}: {n:?} missing in: {err}");
        }
    }
    assert!(!dir.join("never.exr").exists());
}

#[test]
fn batch_applies_the_overrides_to_every_scene_and_hashes_them() {
    let dir = TestDir::new("overrides-batch");
    dir.write("in/a.toml", BASE);
    dir.write("in/b.toml", edit(BASE, "fov_y = 40", "fov_y = 30"));
    let o = phongrt(
        &dir.path,
        &[
            "batch",
            "in",
            "-o",
            "out",
            "--size",
            "8x6",
            "--set",
            "camera.fov_y=20",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Both scenes got both overrides: equal to a render of the edited text.
    dir.write(
        "ref.toml",
        edit(
            &edit(BASE, "width = 16\nheight = 12", "width = 8\nheight = 6"),
            "fov_y = 40",
            "fov_y = 20",
        ),
    );
    let want = render(&dir, "ref.toml", "ref.exr", &[]);
    for name in ["a", "b"] {
        let got = read_exr(&dir.join(&format!("out/{name}.exr"))).unwrap();
        same_pixels(&want, &got, name);
    }
    // --skip-existing re-renders when the overrides change, and skips when they do not.
    let again = |args: &[&str]| {
        let mut all = vec!["batch", "in", "-o", "out", "--skip-existing"];
        all.extend_from_slice(args);
        let o = phongrt(&dir.path, &all);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let json = std::fs::read_to_string(dir.join("out/summary.json")).unwrap();
        json.matches("\"status\": \"skipped\"").count()
    };
    assert_eq!(again(&["--size", "8x6", "--set", "camera.fov_y=20"]), 2);
    assert_eq!(again(&["--size", "8x6", "--set", "camera.fov_y=21"]), 0);
}
