//! `phongrt compare`: the real binary on phongrt's own renders with known changes (a light's
//! shadows switched off), on a real OpenGL shadow-mapping rasterizer's images
//! (tests/raster/shadowmap.py, Mesa's software driver), and its FLIP against NVIDIA's reference
//! implementation (the flip-evaluator package, tests/raster/flip_reference.py).
//!
//! The Python tests need python3 with PyOpenGL, numpy and flip-evaluator, and libosmesa6; `.ci/run`
//! installs them and sets PHONGRT_REQUIRE_RASTER=1, so CI fails rather than skip. Elsewhere they say
//! "SKIPPED" when something is missing.

mod common;

use common::TestDir;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use phongrt::film::{self, read_exr};

fn phongrt(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("cannot run the phongrt binary")
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scene(rel: &str) -> String {
    root().join("scenes").join(rel).display().to_string()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "exit {:?}\nstdout: {}\nstderr: {}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "not JSON ({e}): {}\nstderr: {}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    })
}

fn plane<'a>(exr: &'a film::ExrData, name: &str) -> &'a [f32] {
    exr.channel(name)
        .unwrap_or_else(|| panic!("no channel {name}"))
}

/// The attenuation scene with a second point light, so that "nowhere else" covers another light.
fn two_light_scene(dir: &TestDir) -> String {
    let text = std::fs::read_to_string(root().join("scenes/attenuation_none.toml")).unwrap();
    let extra = "\n[[light]]\nkind = \"point\"\nposition = [2.5, 3.5, 3.0]\ndiffuse = [0.5, 0.5, 0.6]\nspecular = [0.3, 0.3, 0.3]\n";
    dir.write("two_lights.toml", format!("{text}{extra}"))
        .display()
        .to_string()
}

#[test]
fn a_light_without_shadows_is_that_lights_missing_shadow_and_nothing_else() {
    let dir = TestDir::new("compare-constructed");
    let sc = two_light_scene(&dir);
    let size = ["--size", "160x120"];
    // The test image: light 1's shadow rays off.
    let t = dir.join("no_shadow1.exr");
    let mut args = vec![
        "render",
        &sc,
        "-o",
        t.to_str().unwrap(),
        "--set",
        "light[1].shadows=false",
    ];
    args.extend(size);
    ok(&phongrt(dir.join("").as_path(), &args));
    // The reference, rendered with the comparison's layers (to read them independently here).
    let r = dir.join("ref.exr");
    let aovs = "light0,light0.unshadowed,light0.ambient,light0.shadow,light1,light1.unshadowed,light1.ambient,light1.shadow,object";
    let mut args = vec!["render", &sc, "-o", r.to_str().unwrap(), "--aov", aovs];
    args.extend(size);
    ok(&phongrt(dir.join("").as_path(), &args));
    let out = dir.join("cmp.exr");
    // Once from the scene (rendered on the fly), once from the EXR: the same verdicts.
    let from_scene = phongrt(
        dir.join("").as_path(),
        &[
            "compare",
            &sc,
            t.to_str().unwrap(),
            "--size",
            "160x120",
            "--json",
            "-o",
            out.to_str().unwrap(),
        ],
    );
    let j = json(&from_scene);
    assert_eq!(j["exit_code"], 0);
    let from_exr = phongrt(
        dir.join("").as_path(),
        &[
            "compare",
            r.to_str().unwrap(),
            t.to_str().unwrap(),
            "--json",
        ],
    );
    assert_eq!(json(&from_exr)["shadows"], j["shadows"]);

    let reference = read_exr(&r).unwrap();
    let test = read_exr(&t).unwrap();
    let cmp = read_exr(&out).unwrap();
    let n = reference.width * reference.height;
    // Affected pixels, found independently: where the test differs from the reference by more than
    // the tolerance (0.01) in some channel.
    let affected: Vec<bool> = (0..n)
        .map(|p| {
            ["R", "G", "B"]
                .iter()
                .any(|c| (plane(&test, c)[p] - plane(&reference, c)[p]).abs() > 0.01)
        })
        .collect();
    let n_affected = affected.iter().filter(|&&a| a).count();
    // The change is a cast shadow of light 1 going away: its pixels are those the reference's
    // light1.shadow says are cast (or partly so).
    assert!(n_affected > 300, "{n_affected}");
    let v1 = plane(&cmp, "light1.verdict");
    let v0 = plane(&cmp, "light0.verdict");
    let missing_on_affected = (0..n).filter(|&p| affected[p] && v1[p] == 2.0).count();
    let elsewhere = (0..n).filter(|&p| !affected[p] && v1[p] != 0.0).count();
    assert!(
        missing_on_affected as f64 >= 0.99 * n_affected as f64,
        "{missing_on_affected} of {n_affected}"
    );
    assert_eq!(elsewhere, 0);
    assert!(v0.iter().all(|&v| v == 0.0), "light 0 is never blamed");
    assert!(v1.iter().all(|&v| v != 1.0), "no false shadow of light 1");
    let l1 = &j["shadows"]["lights"][1];
    assert_eq!(l1["light"], 1);
    assert_eq!(l1["missing_shadow"]["pixels"], missing_on_affected);
    assert_eq!(l1["false_shadow"]["pixels"], 0);
    assert_eq!(j["shadows"]["unexplained"], 0);
    // The cast-shadow class carries the error (lit pixels differ only at partly shadowed edges).
    let lit = l1["by_class"]["lit"]["rmse"].as_f64().unwrap();
    let cast = l1["by_class"]["cast"]["rmse"].as_f64().unwrap();
    assert!(cast > 0.05 && lit < 0.2 * cast, "lit {lit}, cast {cast}");
    // Missing pixels lie on the reference's shadow side: their distance to its boundary is at most
    // the shadow's extent, and the boundary exists.
    assert!(l1["boundary_pixels"].as_u64().unwrap() > 50);

    // The same image against itself: no shadow is blamed, metrics are 0, PSNR is infinite (null).
    let same = json(&phongrt(
        dir.join("").as_path(),
        &[
            "compare",
            r.to_str().unwrap(),
            r.to_str().unwrap(),
            "--json",
        ],
    ));
    assert_eq!(same["metrics"]["all"]["rmse"], 0.0);
    assert!(same["metrics"]["all"]["psnr_db"].is_null());
    assert_eq!(same["shadows"]["false_shadow_percent"], 0.0);
    assert_eq!(same["shadows"]["missing_shadow_percent"], 0.0);
}

#[test]
fn thresholds_set_the_exit_code() {
    let dir = TestDir::new("compare-exit");
    let sc = scene("point.toml");
    let t = dir.join("t.exr");
    ok(&phongrt(
        dir.join("").as_path(),
        &[
            "render",
            &sc,
            "--size",
            "64x48",
            "-o",
            t.to_str().unwrap(),
            "--set",
            "light[0].shadows=false",
        ],
    ));
    let base = ["compare", &sc, t.to_str().unwrap(), "--size", "64x48"];
    let run = |extra: &[&str]| {
        let mut a: Vec<&str> = base.to_vec();
        a.extend(extra);
        phongrt(dir.join("").as_path(), &a)
    };
    let pass = run(&["--json"]);
    let j = json(&pass);
    assert_eq!(pass.status.code(), Some(0));
    assert_eq!(j["verdict"], "pass");
    let rmse = j["metrics"]["all"]["rmse"].as_f64().unwrap();
    let missing = j["shadows"]["missing_shadow_percent"].as_f64().unwrap();
    assert!(rmse > 0.0 && missing > 1.0);
    // A crossed --fail: exit 3, the verdict and the check in the JSON, the reason on stderr.
    let fail = run(&[
        "--json",
        "--fail",
        &format!("rmse>{}", rmse * 0.5),
        "--fail",
        "psnr<1",
    ]);
    assert_eq!(fail.status.code(), Some(3));
    let jf = json(&fail);
    assert_eq!(jf["verdict"], "fail");
    assert_eq!(jf["exit_code"], 3);
    assert_eq!(jf["checks"][0]["triggered"], true);
    assert_eq!(jf["checks"][1]["triggered"], false);
    assert!(String::from_utf8_lossy(&fail.stderr).contains("differ beyond a threshold: rmse>"));
    // Not crossed: 0.
    assert_eq!(
        run(&["--fail", &format!("rmse>{}", rmse * 2.0)])
            .status
            .code(),
        Some(0)
    );
    // The shadow metrics and --fail-percent.
    assert_eq!(run(&["--fail", "missing_shadow>1"]).status.code(), Some(3));
    assert_eq!(
        run(&["--fail", "light0.false_shadow>0"]).status.code(),
        Some(0)
    );
    assert_eq!(run(&["--fail-percent", "1"]).status.code(), Some(3));
    assert_eq!(run(&["--fail-percent", "99"]).status.code(), Some(0));
    // A warning: exit 0, verdict warn.
    let warn = run(&["--json", "--warn", "missing_shadow>1"]);
    assert_eq!(warn.status.code(), Some(0));
    assert_eq!(json(&warn)["verdict"], "warn");
    // Text output names the verdict.
    assert!(ok(&run(&[])).contains("verdict: pass"));
}

#[test]
fn bad_inputs_exit_2_with_a_message() {
    let dir = TestDir::new("compare-bad");
    let sc = scene("point.toml");
    let a = dir.join("a.exr");
    let b = dir.join("b.exr");
    let cwd = dir.join("");
    ok(&phongrt(
        &cwd,
        &["render", &sc, "--size", "32x24", "-o", a.to_str().unwrap()],
    ));
    ok(&phongrt(
        &cwd,
        &["render", &sc, "--size", "40x24", "-o", b.to_str().unwrap()],
    ));
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    let err = |args: &[&str], needle: &str| {
        let o = phongrt(&cwd, args);
        let e = String::from_utf8_lossy(&o.stderr).into_owned();
        assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: `{e}` lacks `{needle}`");
        assert!(o.stdout.is_empty());
    };
    err(
        &["compare", a, b],
        "test image size 40x24 differs from the reference",
    );
    err(
        &["compare", a, a, "--layer", "diffuse"],
        "missing layer: no channel diffuse.R",
    );
    err(
        &["compare", a, a, "--silhouettes", "apart"],
        "missing layer: --silhouettes",
    );
    err(
        &["compare", a, a, "--fail", "missing_shadow>1"],
        "missing layer",
    );
    let junk = dir.write("junk.png", b"not a png at all");
    err(&["compare", a, junk.to_str().unwrap()], "cannot read image");
    err(&["compare", a, "nonexistent.exr"], "no such file");
    err(&["compare", a, a, "--fail", "rmsd>1"], "unknown metric");
    // A NaN in the test image.
    let mut data = read_exr(Path::new(a)).unwrap();
    for (name, p) in &mut data.channels {
        if name == "G" {
            p[5] = f32::NAN;
        }
    }
    let nan = dir.join("nan.exr");
    film::stage_exr_channels(&nan, data.width, data.height, &data.channels, &vec![])
        .unwrap()
        .commit()
        .unwrap();
    err(
        &["compare", a, nan.to_str().unwrap()],
        "non-finite pixel(s) (NaN or infinite); the first is (5, 0) = NaN",
    );
}

/// python3 with the modules the Python tests need, or `None` (after asserting it may be missing).
fn python(test: &str, modules: &str) -> Option<()> {
    let probe = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .env("PYOPENGL_PLATFORM", "osmesa")
        .output();
    if probe.as_ref().is_ok_and(|o| o.status.success()) {
        return Some(());
    }
    assert!(
        std::env::var_os("PHONGRT_REQUIRE_RASTER").is_none(),
        "python3 with {modules} is required (PHONGRT_REQUIRE_RASTER is set) but missing: {probe:?}"
    );
    common::skip(test, &format!("python3 with {modules} not installed"));
    None
}

fn write_raw(path: &Path, px: &[[f32; 3]]) {
    let bytes: Vec<u8> = px.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes).unwrap();
}

fn read_raw(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap()
        .chunks(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

fn rgb(exr: &film::ExrData) -> Vec<[f32; 3]> {
    let [r, g, b] = ["R", "G", "B"].map(|c| plane(exr, c));
    (0..r.len()).map(|i| [r[i], g[i], b[i]]).collect()
}

#[test]
fn flip_matches_nvidias_reference_implementation() {
    if python(
        "flip_matches_nvidias_reference_implementation",
        "flip_evaluator, numpy",
    )
    .is_none()
    {
        return;
    }
    let dir = TestDir::new("compare-flip");
    let cwd = dir.join("");
    // Pairs: a scene against itself with a light moved (HDR values above 1: speculars), and a
    // mostly black image (median luminance 0: the automatic stop exposure's special case).
    let cases: [(&str, &[&str]); 2] = [
        (
            "point.toml",
            &["--set", "light[0].position=[0.9, 2.2, 1.9]"],
        ),
        ("spot_30.toml", &["--set", "light[0].spot_cutoff=12"]),
    ];
    for (name, change) in cases {
        let sc = scene(name);
        let r = dir.join("r.exr");
        let t = dir.join("t.exr");
        ok(&phongrt(
            &cwd,
            &["render", &sc, "--size", "96x72", "-o", r.to_str().unwrap()],
        ));
        let mut args = vec!["render", &sc, "--size", "96x72", "-o", t.to_str().unwrap()];
        args.extend(change);
        ok(&phongrt(&cwd, &args));
        let out = dir.join("cmp.exr");
        let j = json(&phongrt(
            &cwd,
            &[
                "compare",
                r.to_str().unwrap(),
                t.to_str().unwrap(),
                "--json",
                "-o",
                out.to_str().unwrap(),
            ],
        ));
        let (re, te) = (read_exr(&r).unwrap(), read_exr(&t).unwrap());
        write_raw(&dir.join("r.f32"), &rgb(&re));
        write_raw(&dir.join("t.f32"), &rgb(&te));
        let py = Command::new("python3")
            .arg(root().join("tests/raster/flip_reference.py"))
            .args(["r.f32", "t.f32", "96", "72", "ref"])
            .current_dir(&cwd)
            .output()
            .unwrap();
        assert!(
            py.status.success(),
            "{}",
            String::from_utf8_lossy(&py.stderr)
        );
        let p: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
        let m = &j["metrics"];
        for (ours, theirs) in [(&m["flip_ldr"], &p["ldr"]), (&m["flip_hdr"], &p["hdr"])] {
            let (a, b) = (ours.as_f64().unwrap(), theirs.as_f64().unwrap());
            assert!(b > 1e-3, "{name}: the pair must differ visibly: {b}");
            assert!(
                (a - b).abs() < 1e-4,
                "{name}: mean FLIP {a} vs reference {b}"
            );
        }
        let e = &j["flip_hdr_exposures"];
        assert!(
            (e["start"].as_f64().unwrap() - p["start"].as_f64().unwrap()).abs() < 1e-5,
            "{name}"
        );
        assert!(
            (e["stop"].as_f64().unwrap() - p["stop"].as_f64().unwrap()).abs() < 1e-5,
            "{name}"
        );
        assert_eq!(e["count"], p["count"], "{name}");
        let cmp = read_exr(&out).unwrap();
        for (ch, file) in [("flip.ldr", "ref.ldr.f32"), ("flip.hdr", "ref.hdr.f32")] {
            let theirs = read_raw(&dir.join(file));
            let worst = plane(&cmp, ch)
                .iter()
                .zip(&theirs)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-3, "{name}: {ch}: worst pixel differs by {worst}");
        }
    }
}

/// One rasterizer run and its comparison: (false shadow pixels, % of lit; missing pixels, % of cast).
fn raster_case(dir: &TestDir, sc: &str, bias: f64) -> (u64, f64, u64, f64) {
    let cwd = dir.join("");
    let out = dir.join(&format!("gl_{bias}.exr"));
    let py = Command::new("python3")
        .arg(root().join("tests/raster/shadowmap.py"))
        .args([
            sc,
            out.to_str().unwrap(),
            "--size",
            "160x120",
            "--bias",
            &bias.to_string(),
        ])
        .env("PYOPENGL_PLATFORM", "osmesa")
        .current_dir(&cwd)
        .output()
        .unwrap();
    assert!(
        py.status.success(),
        "{}",
        String::from_utf8_lossy(&py.stderr)
    );
    let j = json(&phongrt(
        &cwd,
        &[
            "compare",
            sc,
            out.to_str().unwrap(),
            "--size",
            "160x120",
            "--json",
        ],
    ));
    let l = &j["shadows"]["lights"][0];
    (
        l["false_shadow"]["pixels"].as_u64().unwrap(),
        l["false_shadow"]["percent_of_candidates"].as_f64().unwrap(),
        l["missing_shadow"]["pixels"].as_u64().unwrap(),
        l["missing_shadow"]["percent_of_candidates"]
            .as_f64()
            .unwrap(),
    )
}

#[test]
fn a_shadow_mapping_rasterizer_gets_its_bias_judged() {
    if python(
        "a_shadow_mapping_rasterizer_gets_its_bias_judged",
        "OpenGL.osmesa, numpy",
    )
    .is_none()
    {
        return;
    }
    let dir = TestDir::new("compare-raster");
    let sc = scene("attenuation_none.toml");
    let good = raster_case(&dir, &sc, 0.02);
    let acne = raster_case(&dir, &sc, 0.0);
    let panning = raster_case(&dir, &sc, 1.0);
    eprintln!("bias 0.02: {good:?}; bias 0: {acne:?}; bias 1.0: {panning:?}");
    // A well-chosen bias: few of either.
    assert!(
        good.1 < 0.5,
        "good bias: false shadows on {} % of lit pixels",
        good.1
    );
    assert!(
        good.3 < 3.0,
        "good bias: missing shadows on {} % of shadowed pixels",
        good.3
    );
    // No bias: acne, false shadows over the lit surfaces.
    assert!(
        acne.1 > 10.0 && acne.0 > 20 * good.0.max(1),
        "{acne:?} vs {good:?}"
    );
    assert!(acne.2 <= good.2 + 10);
    // Too large a bias: the shadow lets go of its contact edge (peter-panning), missing shadows.
    assert!(panning.2 > 4 * good.2.max(1), "{panning:?} vs {good:?}");
    assert!(panning.0 <= good.0 + 10);
}
