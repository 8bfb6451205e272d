//! `phongrt explain`: its terms add up to the pixel the renderer writes, for every bundled scene at
//! several pixels; a cast shadow names the object that casts it; the JSON carries every documented
//! key; bad pixels are exit code 2.

mod common;

use common::*;
use glam::Vec3A;
use phongrt::cmd::explain::{self, Explanation};
use phongrt::description::SceneFile;
use phongrt::render::{RenderOptions, render};
use phongrt::scene::Scene;
use phongrt::shadows::ShadowClass;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bundled_scenes() -> Vec<PathBuf> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|e| e == "toml") {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes"),
        &mut out,
    );
    out.sort();
    out
}

/// The scene, compiled as `explain` compiles it; the 1080p timing scenes of scenes/bench at a tenth of
/// their size (the same overrides `--size` gives), to keep the test short.
fn load(path: &Path) -> (Scene, Vec<&'static str>) {
    let mut small = phongrt::description::Overrides::default();
    if path.parent().is_some_and(|d| d.ends_with("bench")) {
        small.size(192, 108);
    }
    let file = SceneFile::load_with(path, &small).unwrap();
    let kinds = explain::light_kinds(&file);
    (explain::compile_one_sample(file).unwrap(), kinds)
}

fn close(a: Vec3A, b: Vec3A) -> bool {
    (a - b).abs().max_element() <= 1e-6 + 1e-6 * b.abs().max_element()
}

/// Every bundled scene (the timing scenes at a tenth of their size), a 4×4 grid of pixels plus one on the centre: `rgb` is bit for bit the pixel
/// of a full 1-spp render, and emission + global_ambient + Σ(ambient + diffuse + specular) (fogged
/// where there is fog) equals it to float rounding.
#[test]
fn explain_sums_to_the_pixel_for_every_bundled_scene() {
    let scenes = bundled_scenes();
    assert!(scenes.len() >= 20, "found {} scenes", scenes.len());
    let (mut checked, mut hits, mut cast) = (0, 0, 0);
    for path in &scenes {
        let (scene, kinds) = load(path);
        let (film, _) = render(&scene, &RenderOptions::default()).unwrap();
        let (w, h) = (scene.image().width, scene.image().height);
        let mut pixels: Vec<(u32, u32)> = (0..4)
            .flat_map(|j| (0..4).map(move |i| ((2 * i + 1) * w / 8, (2 * j + 1) * h / 8)))
            .collect();
        pixels.push((w / 2, h / 2));
        for (x, y) in pixels {
            let e: Explanation = explain::explain(&scene, &kinds, x, y).unwrap();
            let name = path.display();
            assert_eq!(
                e.rgb.to_array().map(f32::to_bits),
                film.rgb(x, y).to_array().map(f32::to_bits),
                "{name} ({x},{y}): explain's rgb is not the rendered pixel"
            );
            assert!(
                close(e.sum(), e.rgb),
                "{name} ({x},{y}): terms sum to {} but the pixel is {}",
                e.sum(),
                e.rgb
            );
            if let Some(s) = &e.surface {
                hits += 1;
                assert_eq!(s.lights.len(), scene.lights().len());
                for l in &s.lights {
                    // A cast shadow has an occluder and no diffuse or specular; other classes none.
                    assert_eq!(l.occluder.is_some(), l.shadow == ShadowClass::Cast);
                    if l.shadow == ShadowClass::Cast {
                        cast += 1;
                        assert_eq!(l.diffuse + l.specular, Vec3A::ZERO);
                        assert_eq!(l.visibility, 0.0);
                    }
                    if l.shadow == ShadowClass::SelfShadow {
                        assert!(l.n_dot_l <= 0.0);
                    }
                }
            }
            checked += 1;
        }
    }
    eprintln!(
        "{checked} pixels of {} scenes explained ({hits} hits, {cast} cast-shadow light terms)",
        scenes.len()
    );
    assert!(hits * 2 > checked && cast > 0);
}

/// A plane under two spheres and a slanted directional light, seen from straight above: the shadow of
/// each sphere names that sphere; a lit point has no occluder; the far side of a sphere is "self".
#[test]
fn cast_shadow_names_the_occluder() {
    let toml = r#"
        [image]
        width = 64
        height = 64
        [camera]
        eye = [0, 10, 0]
        look_at = [0, 0, 0]
        up = [0, 0, -1]
        projection = "orthographic"
        height = 8
        [[light]]
        kind = "directional"
        direction = [1, -1, 0]
        [[material]]
        name = "m"
        specular = [0.5, 0.5, 0.5]
        shininess = 10
        [[object]]
        kind = "plane"
        point = [0, 0, 0]
        normal = [0, 1, 0]
        material = "m"
        [[object]]
        kind = "sphere"
        center = [0, 2, 0]
        radius = 0.5
        material = "m"
        [[object]]
        kind = "sphere"
        center = [-2.5, 1, 2]
        radius = 0.4
        material = "m"
    "#;
    let dir = TestDir::new("explain-occluder");
    let path = dir.write("s.toml", toml);
    let (scene, kinds) = load(&path);
    // World (x, z) on the plane → the pixel above it: 8 world units over 64 pixels, z grows downward.
    let pixel = |x: f32, z: f32| {
        (
            ((x / 4.0 + 1.0) * 32.0) as u32,
            ((z / 4.0 + 1.0) * 32.0) as u32,
        )
    };
    let at =
        |x: f32, z: f32| explain::explain(&scene, &kinds, pixel(x, z).0, pixel(x, z).1).unwrap();
    // Light travels along (1, -1, 0): a sphere at height y casts its shadow y further along +x.
    for (x, z, occluder) in [(2.0, 0.0, 1), (-1.5, 2.0, 2)] {
        let e = at(x, z);
        let s = e.surface.as_ref().unwrap();
        assert_eq!(s.object, 0, "the plane is hit at ({x}, {z})");
        let l = &s.lights[0];
        assert_eq!(l.shadow, ShadowClass::Cast);
        assert_eq!(l.occluder, Some(occluder), "shadow at ({x}, {z})");
        assert_eq!(l.visibility, 0.0);
        // Only ambient light: ka·Lag = 0.2 · 0.2.
        assert!(close(e.rgb, Vec3A::splat(0.04)), "{}", e.rgb);
    }
    let lit = at(-3.0, -3.0);
    let l = &lit.surface.as_ref().unwrap().lights[0];
    assert_eq!(
        (l.shadow, l.occluder, l.visibility),
        (ShadowClass::Lit, None, 1.0)
    );
    // kd·Ld·n·l = 0.8 · cos 45°, plus the ambient; the specular lobe of a light from 45°, viewer above.
    let want_diffuse = 0.8 * std::f32::consts::FRAC_1_SQRT_2;
    assert!((l.diffuse.x - want_diffuse).abs() < 1e-6, "{}", l.diffuse);
    let far_side = at(0.45, 0.0);
    let s = far_side.surface.as_ref().unwrap();
    assert_eq!(s.object, 1);
    assert_eq!(s.lights[0].shadow, ShadowClass::SelfShadow);
    assert_eq!(s.lights[0].occluder, None);
}

fn phongrt(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .output()
        .unwrap()
}

/// `--json`: one object with the documented keys; its numbers add up to `rgb`.
#[test]
fn json_has_the_documented_keys_and_adds_up() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = root.join("scenes/shadows_cast_self.toml");
    let out = phongrt(&[
        "explain",
        scene.to_str().unwrap(),
        "--pixel",
        "300,250",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "rgb",
        "object",
        "point",
        "normal",
        "emission",
        "global_ambient",
        "fog",
        "lights",
    ] {
        assert!(j.get(key).is_some(), "missing key {key}");
    }
    assert!(j["fog"].is_null());
    let v3 = |v: &serde_json::Value| -> [f64; 3] {
        let a = v.as_array().unwrap();
        [0, 1, 2].map(|i| a[i].as_f64().unwrap())
    };
    let mut sum = v3(&j["emission"]);
    let g = v3(&j["global_ambient"]);
    for c in 0..3 {
        sum[c] += g[c];
    }
    let lights = j["lights"].as_array().unwrap();
    assert!(!lights.is_empty());
    for l in lights {
        for key in [
            "light",
            "kind",
            "l",
            "distance",
            "attenuation",
            "spot",
            "n_dot_l",
            "visibility",
            "shadow",
            "occluder",
            "ambient",
            "diffuse",
            "specular",
        ] {
            assert!(l.get(key).is_some(), "light is missing key {key}");
        }
        let shadow = l["shadow"].as_str().unwrap();
        assert!(["lit", "self", "cast", "none"].contains(&shadow));
        assert_eq!(l["occluder"].is_null(), shadow != "cast");
        for term in ["ambient", "diffuse", "specular"] {
            let t = v3(&l[term]);
            for c in 0..3 {
                sum[c] += t[c];
            }
        }
    }
    let rgb = v3(&j["rgb"]);
    for c in 0..3 {
        assert!(
            (sum[c] - rgb[c]).abs() < 1e-6,
            "channel {c}: {} vs {}",
            sum[c],
            rgb[c]
        );
    }
    // The same pixel in text names the occluder in words.
    let out = phongrt(&["explain", scene.to_str().unwrap(), "--pixel", "300,250"]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("blocked by object 1"), "{text}");
}

/// `--figure` writes a PNG (enlarged for small images); bad pixels are exit code 2 and write nothing.
#[test]
fn figure_and_bad_pixels() {
    let dir = TestDir::new("explain-cli");
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let scene = root.join("scenes/ambient_diffuse_specular.toml");
    let fig = dir.join("fig.png");
    let out = phongrt(&[
        "explain",
        scene.to_str().unwrap(),
        "--pixel",
        "320,200",
        "--figure",
        fig.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(&fig).unwrap();
    assert_eq!((img.width(), img.height()), (640, 480));
    for bad in ["640,0", "0,480", "3", "a,b", "-1,2"] {
        let f2 = dir.join("bad.png");
        let out = phongrt(&[
            "explain",
            scene.to_str().unwrap(),
            "--pixel",
            bad,
            "--figure",
            f2.to_str().unwrap(),
        ]);
        assert_eq!(out.status.code(), Some(2), "--pixel {bad}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--pixel"), "--pixel {bad}: {err}");
        assert!(err.lines().count() <= 3, "{err}");
        assert!(!f2.exists());
    }
}
