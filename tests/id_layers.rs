//! The id layers `object`, `primitive` and `material` against an analytic scene: an orthographic
//! camera looks down at a floor plane, a sphere and a square made of two triangles; which of them
//! each pixel centre sees (and which triangle, split by the square's diagonal) follows from the
//! geometry alone.

mod common;

use common::TestDir;
use phongrt::aov::Aov;
use phongrt::render::{RenderOptions, render};

const W: usize = 64;
const H: usize = 48;
const VIEW_H: f64 = 4.0;

#[test]
fn id_layers_name_what_each_pixel_shows() {
    let dir = TestDir::new("id-layers");
    // A square in z = 0.5 from (0.4, −1) to (1.8, 0.6): "f 1 2 3 4" fans into (1, 2, 3) and (1, 3, 4).
    dir.write(
        "square.obj",
        "v 0.4 -1 0.5\nv 1.8 -1 0.5\nv 1.8 0.6 0.5\nv 0.4 0.6 0.5\nf 1 2 3 4\n",
    );
    let toml = format!(
        r#"
[image]
width = {W}
height = {H}
samples = 1
[camera]
eye = [0, 0, 10]
look_at = [0, 0, 0]
projection = "orthographic"
height = {VIEW_H}
[[light]]
kind = "directional"
direction = [0, 0, -1]
[[material]]
name = "floor"
[[material]]
name = "red"
[[material]]
name = "blue"
[[object]]
kind = "plane"
point = [0, 0, 0]
normal = [0, 0, 1]
material = "floor"
[[object]]
kind = "sphere"
center = [-1, 0.2, 0]
radius = 0.8
material = "red"
[[object]]
kind = "mesh"
file = "square.obj"
material = "blue"
"#
    );
    let scene = common::compile_in(&dir.path, &toml);
    let aovs = Aov::parse_list(["object", "primitive", "material"], 1).unwrap();
    let film = render(
        &scene,
        &RenderOptions {
            threads: Some(2),
            aovs,
            ..Default::default()
        },
    )
    .unwrap()
    .0;
    let (object, primitive, material) = (
        film.layer("object.id").unwrap(),
        film.layer("primitive.id").unwrap(),
        film.layer("material.id").unwrap(),
    );
    let mut seen = [0usize; 4];
    for y in 0..H {
        for x in 0..W {
            // The pixel centre's ray, straight down at (wx, wy).
            let aspect = W as f64 / H as f64;
            let wx = (2.0 * (x as f64 + 0.5) / W as f64 - 1.0) * VIEW_H / 2.0 * aspect;
            let wy = (1.0 - 2.0 * (y as f64 + 0.5) / H as f64) * VIEW_H / 2.0;
            let d_sphere = ((wx + 1.0).powi(2) + (wy - 0.2).powi(2)).sqrt() - 0.8;
            let in_square = (0.4..1.8).contains(&wx) && (-1.0..0.6).contains(&wy);
            let edge = [wx - 0.4, 1.8 - wx, wy + 1.0, 0.6 - wy]
                .iter()
                .map(|d| d.abs())
                .fold(f64::INFINITY, f64::min);
            // The diagonal from corner 1 (0.4, −1) to corner 3 (1.8, 0.6): below it, triangle 0.
            let diag = (wy + 1.0) * 1.4 - (wx - 0.4) * 1.6;
            if d_sphere.abs() < 1e-3 || (in_square && (edge < 1e-3 || diag.abs() < 1e-3)) {
                continue; // too near an edge to call
            }
            let want: (f32, f32, f32) = if in_square {
                (2.0, if diag < 0.0 { 0.0 } else { 1.0 }, 3.0)
            } else if d_sphere < 0.0 {
                (1.0, -1.0, 2.0)
            } else {
                (0.0, -1.0, 1.0)
            };
            let i = y * W + x;
            let got = (object[i], primitive[i], material[i]);
            assert_eq!(got, want, "pixel ({x}, {y}) at ({wx:.3}, {wy:.3})");
            seen[(want.0 as usize) + (want.1 == 1.0) as usize * (want.0 == 2.0) as usize] += 1;
        }
    }
    // Every case met: floor, sphere, both triangles.
    assert!(seen.iter().all(|&n| n > 20), "{seen:?}");
}

#[test]
fn id_layers_are_minus_one_where_nothing_is_hit() {
    let scene = common::compile(
        "[image]\nwidth = 8\nheight = 8\nsamples = 1\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n",
    );
    let aovs = Aov::parse_list(["object", "primitive", "material"], 0).unwrap();
    let film = render(
        &scene,
        &RenderOptions {
            threads: Some(1),
            aovs,
            ..Default::default()
        },
    )
    .unwrap()
    .0;
    for name in ["object.id", "primitive.id", "material.id"] {
        assert!(
            film.layer(name).unwrap().iter().all(|&v| v == -1.0),
            "{name}"
        );
    }
}
