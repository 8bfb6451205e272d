//! The camera in every rendered EXR: OpenEXR's standard `worldToCamera`, `worldToNDC` (m44f),
//! `screenWindowWidth` and `screenWindowCenter`, and phongrt's own f64 camera. The `position` layer
//! of a 1-spp render, reprojected through the header's matrices, lands on the pixel centres; the
//! screen window is the one the scene's field of view gives; OpenEXR's `exrheader` reads them.

mod common;

use common::TestDir;
use exr::prelude::{AttributeValue, Text, read_first_flat_layer_from_file};
use glam::{DMat4, DVec3, DVec4};
use std::process::Command;

const SCENE: &str = r#"
[image]
width = 64
height = 48
samples = 1
[camera]
eye = [EX, 2.5, EZ]
look_at = [OX, 0.5, 0]
up = [0.1, 1, 0]
PROJECTION
[[light]]
kind = "directional"
direction = [-1, -2, -1]
[[object]]
kind = "plane"
point = [OX, 0, 0]
normal = [0, 1, 0]
[[object]]
kind = "sphere"
center = [OX, 1, 0]
radius = 1
"#;

struct Rendered {
    width: usize,
    height: usize,
    alpha: Vec<f32>,
    position: [Vec<f32>; 3],
    attrs: exr::meta::header::LayerAttributes,
}

fn render(dir: &TestDir, name: &str, offset: f64, projection: &str) -> Rendered {
    let text = SCENE
        .replace("EX", &format!("{}", offset + 3.0))
        .replace("EZ", "6")
        .replace("OX", &format!("{offset}"))
        .replace("PROJECTION", projection);
    let scene = dir.write(&format!("{name}.toml"), text);
    let out = dir.join(&format!("{name}.exr"));
    let st = Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .arg("render")
        .arg(&scene)
        .arg("-o")
        .arg(&out)
        .args(["--aov", "position"])
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let img = read_first_flat_layer_from_file(&out).unwrap();
    let layer = img.layer_data;
    let ch = |n: &str| -> Vec<f32> {
        layer
            .channel_data
            .list
            .iter()
            .find(|c| c.name == Text::from(n))
            .unwrap_or_else(|| panic!("no channel {n}"))
            .sample_data
            .values_as_f32()
            .collect()
    };
    Rendered {
        width: layer.size.0,
        height: layer.size.1,
        alpha: ch("A"),
        position: [ch("position.X"), ch("position.Y"), ch("position.Z")],
        attrs: layer.attributes.clone(),
    }
}

/// An m44f as OpenEXR stores it (rows of the row-vector matrix) → the column-vector matrix.
fn m44f(m: &[f32; 16]) -> DMat4 {
    DMat4::from_cols_array(&m.map(|x| x as f64))
}

/// A custom attribute of kind `m44d` or `v3d`: its little-endian doubles.
fn doubles(attrs: &exr::meta::header::LayerAttributes, name: &str, kind: &str) -> Vec<f64> {
    match attrs.other.get(&Text::from(name)) {
        Some(AttributeValue::Custom { kind: k, bytes }) if *k == Text::from(kind) => bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().unwrap()))
            .collect(),
        other => panic!("{name}: expected a {kind} attribute, got {other:?}"),
    }
}

/// The largest distance in pixels between a hit pixel's centre and its `position` reprojected
/// through `m` (world → NDC, then × (W, H)).
fn reprojection_error(r: &Rendered, m: DMat4) -> f64 {
    let mut worst: f64 = 0.0;
    let mut hits = 0;
    for y in 0..r.height {
        for x in 0..r.width {
            let i = y * r.width + x;
            if r.alpha[i] != 1.0 {
                continue;
            }
            hits += 1;
            let p = DVec3::new(
                r.position[0][i] as f64,
                r.position[1][i] as f64,
                r.position[2][i] as f64,
            );
            let q = m * DVec4::new(p.x, p.y, p.z, 1.0);
            let (px, py) = (q.x / q.w * r.width as f64, q.y / q.w * r.height as f64);
            let e = (px - (x as f64 + 0.5)).hypot(py - (y as f64 + 0.5));
            worst = worst.max(e);
        }
    }
    assert!(hits > r.width * r.height / 2, "{hits} hits");
    worst
}

#[test]
fn the_position_layer_reprojects_onto_the_pixel_centres() {
    let dir = TestDir::new("camera-header");
    let fov_y: f64 = 40.0;
    for (name, offset, projection, tol_f32, tol_f64) in [
        ("persp", 0.0, format!("fov_y = {fov_y}"), 1e-4, 1e-4),
        (
            "ortho",
            0.0,
            "projection = \"orthographic\"\nheight = 5".to_string(),
            1e-4,
            1e-4,
        ),
        // Far from the world origin: the f64 matrices keep their digits (the m44f does not).
        ("far", 1e4, format!("fov_y = {fov_y}"), f64::INFINITY, 0.05),
    ] {
        let r = render(&dir, name, offset, &projection);
        let a = &r.attrs;
        let to_ndc = m44f(a.world_to_normalized_device.as_ref().expect("worldToNDC"));
        let to_camera = m44f(a.world_to_camera.as_ref().expect("worldToCamera"));
        let e32 = reprojection_error(&r, to_ndc);
        assert!(
            e32 <= tol_f32,
            "{name}: worldToNDC reprojects within {e32} px"
        );
        let exact = DMat4::from_cols_array(
            &doubles(a, "phongrt.camera.worldToNDC", "m44d")
                .try_into()
                .unwrap(),
        );
        let e64 = reprojection_error(&r, exact);
        assert!(
            e64 <= tol_f64,
            "{name}: phongrt.camera.worldToNDC reprojects within {e64} px"
        );
        // Camera space: the eye at its origin, looking along +z (OpenEXR's left-handed frame).
        let eye: Vec<f64> = doubles(a, "phongrt.camera.eye", "v3d");
        let eye = DVec3::new(eye[0], eye[1], eye[2]);
        assert!(
            (eye - DVec3::new(offset + 3.0, 2.5, 6.0)).length() < 1e-9,
            "{name}: {eye}"
        );
        let m = DMat4::from_cols_array(
            &doubles(a, "phongrt.camera.worldToCamera", "m44d")
                .try_into()
                .unwrap(),
        );
        assert!(m.transform_point3(eye).length() < 1e-9, "{name}");
        let ahead = m.transform_point3(DVec3::new(offset, 0.5, 0.0));
        assert!(
            ahead.x.abs() < 1e-9 && ahead.y.abs() < 1e-9 && ahead.z > 0.0,
            "{name}: {ahead}"
        );
        if offset == 0.0 {
            assert!((to_camera.transform_point3(eye)).length() < 1e-5, "{name}");
        }
        // The screen window: the image plane z = 1 (perspective) or the view (orthographic).
        let width = if name == "ortho" {
            5.0 * 64.0 / 48.0
        } else {
            2.0 * (fov_y / 2.0).to_radians().tan() * 64.0 / 48.0
        };
        assert!(
            (a.screen_window_width as f64 - width).abs() < 1e-6,
            "{name}: screenWindowWidth {}, expected {width}",
            a.screen_window_width
        );
        assert_eq!(
            (a.screen_window_center.0, a.screen_window_center.1),
            (0.0, 0.0)
        );
        eprintln!(
            "{name}: worldToNDC within {e32:.2e} px, phongrt.camera.worldToNDC within {e64:.2e} px"
        );
    }
}

#[test]
fn openexr_reads_the_camera_attributes() {
    if Command::new("exrheader").arg("--help").output().is_err() {
        assert!(
            std::env::var_os("PHONGRT_REQUIRE_OPENEXR").is_none(),
            "exrheader is required (PHONGRT_REQUIRE_OPENEXR is set) but missing"
        );
        common::skip(
            "openexr_reads_the_camera_attributes",
            "exrheader not installed (apt-get install openexr)",
        );
        return;
    }
    let dir = TestDir::new("camera-header-exrheader");
    render(&dir, "persp", 0.0, "fov_y = 40");
    let out = Command::new("exrheader")
        .arg(dir.join("persp.exr"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    let width = 2.0 * 20f64.to_radians().tan() * 64.0 / 48.0;
    for needle in [
        "worldToCamera (type m44f)".to_string(),
        "worldToNDC (type m44f)".to_string(),
        "screenWindowCenter (type v2f): (0 0)".to_string(),
        format!(
            "screenWindowWidth (type float): {}",
            &format!("{width:.6}")[..7]
        ),
        "phongrt.camera.worldToNDC (type m44d)".to_string(),
        "phongrt.camera.worldToCamera (type m44d)".to_string(),
        "phongrt.camera.eye (type v3d)".to_string(),
        "phongrt.camera.projection (type string): \"perspective\"".to_string(),
    ] {
        assert!(
            text.contains(&needle),
            "exrheader lacks `{needle}`:\n{text}"
        );
    }
}
