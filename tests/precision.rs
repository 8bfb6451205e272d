//! Precision that does not depend on where a scene sits or how sharp its highlight is: whole
//! one-sample images against the f64 reference of tests/common, which evaluates camera, shapes and
//! equation in f64 from the scene description itself (never from phongrt's f32 vectors).
//!
//! Every compared pixel must be within 1e-5 relative (pixels the reference calls ambiguous, at
//! silhouettes, shadow and cone edges and terminators, are skipped); per-light shadow class maps of a
//! translated scene must equal the untranslated scene's except on at most 0.1 % of the pixels; no
//! image holds NaN or infinity.

mod common;

use common::*;
use glam::DVec3;
use phongrt::film::Film;

/// Largest relative error allowed on a compared pixel.
const TOL: f64 = 1e-5;

/// Relative errors are taken against `max(|want|, FLOOR · brightest)`: a channel a million times
/// darker than the image's brightest value is compared to that floor instead of to itself.
const FLOOR: f64 = 1e-6;

/// Renders `scene` with one layer `light<i>.shadow` per light.
fn render_classes(scene: &RScene) -> Film {
    let layers: Vec<String> = (0..scene.lights.len())
        .map(|i| format!("\"light{i}.shadow\""))
        .collect();
    let toml = scene.to_toml().replacen(
        "[image]\n",
        &format!("[image]\naovs = [{}]\n", layers.join(", ")),
        1,
    );
    let film = render_with(&compile(&toml), 2);
    assert_all_finite(&film);
    for (name, values) in film.layers() {
        assert!(values.iter().all(|v| v.is_finite()), "layer {name}");
    }
    film
}

/// (pixels compared, largest relative error, where) of a one-sample render against the reference.
fn compare(scene: &RScene, film: &Film) -> (usize, f64, String) {
    let mut wants = Vec::new();
    let mut brightest = 0.0f64;
    for y in 0..scene.height {
        for x in 0..scene.width {
            let r = scene.shade(x as f64 + 0.5, y as f64 + 0.5);
            if let RPixel::Hit(c) = r {
                brightest = brightest.max(c.max_element());
            }
            wants.push(r);
        }
    }
    let (mut compared, mut worst, mut at) = (0, 0.0f64, String::new());
    for y in 0..scene.height {
        for x in 0..scene.width {
            let got = film.pixel(x, y);
            match wants[(y * scene.width + x) as usize] {
                RPixel::Ambiguous => continue,
                RPixel::Miss => assert_eq!(got[3], 0.0, "pixel ({x},{y}) should be background"),
                RPixel::Hit(want) => {
                    assert_eq!(got[3], 1.0, "pixel ({x},{y}) should be covered");
                    for c in 0..3 {
                        let den = want[c].abs().max(FLOOR * brightest);
                        let e = (got[c] as f64 - want[c]).abs() / den;
                        if e > worst {
                            worst = e;
                            at = format!("({x},{y}) ch {c}: {} vs f64 {}", got[c], want[c]);
                        }
                    }
                }
            }
            compared += 1;
        }
    }
    (compared, worst, at)
}

fn mat(kd: [f64; 3], ks: f64, shininess: f64) -> RMat {
    RMat {
        emission: DVec3::ZERO,
        ambient: DVec3::from(kd) * 0.3,
        diffuse: DVec3::from(kd),
        specular: DVec3::splat(ks),
        shininess,
        schlick: false,
    }
}

/// The unit scene: two spheres touching a plane, a grazing directional light (5° above the horizon)
/// and a point light with attenuation, all scaled by `s` about the origin and then moved by `offset`.
fn unit_scene(s: f64, offset: DVec3) -> RScene {
    let at = |p: DVec3| p * s + offset;
    let mut grazing = RLight::new(RKind::Directional {
        direction: DVec3::new(-1.0, -(5.0f64.to_radians().tan()), -0.4),
    });
    grazing.diffuse = DVec3::new(0.6, 0.5, 0.4);
    grazing.specular = DVec3::splat(0.4);
    let mut point = RLight::new(RKind::Point {
        position: at(DVec3::new(1.2, 1.8, 1.4)),
    });
    point.diffuse = DVec3::new(0.5, 0.6, 0.8);
    point.ambient = DVec3::splat(0.05);
    // 1/(1 + d/s + (d/s)²): the same falloff in scene units at every scale.
    point.attenuation = [1.0, 1.0 / s, 1.0 / (s * s)];
    RScene {
        width: 80,
        height: 60,
        eye: at(DVec3::new(0.6, 1.4, 3.4)),
        look_at: at(DVec3::new(0.1, 0.3, 0.0)),
        up: DVec3::Y,
        fov_y: Some(40.0),
        ortho_height: 0.0,
        global_ambient: DVec3::splat(0.1),
        blinn: true,
        local_viewer: true,
        two_sided: true,
        background: DVec3::new(0.1, 0.2, 0.3),
        lights: vec![grazing, point],
        objects: vec![
            (
                RShape::Plane {
                    point: at(DVec3::ZERO),
                    normal: DVec3::Y,
                },
                mat([0.5, 0.5, 0.5], 0.0, 0.0),
            ),
            (
                RShape::Sphere {
                    center: at(DVec3::new(0.0, 0.5, 0.0)),
                    radius: 0.5 * s,
                },
                mat([0.8, 0.2, 0.1], 0.6, 40.0),
            ),
            (
                RShape::Sphere {
                    center: at(DVec3::new(0.85, 0.3, 0.45)),
                    radius: 0.3 * s,
                },
                mat([0.1, 0.6, 0.3], 0.3, 200.0),
            ),
        ],
        margin: MARGIN,
        terminator_margin: None,
    }
}

/// Pixels whose shadow class differs between two renders, over all lights.
fn class_differences(a: &Film, b: &Film, lights: usize) -> usize {
    (0..lights)
        .map(|i| {
            let name = format!("light{i}.shadow");
            let (la, lb) = (a.layer(&name).unwrap(), b.layer(&name).unwrap());
            la.iter().zip(lb).filter(|(x, y)| x != y).count()
        })
        .sum()
}

/// Renders the scene at each offset, compares with the reference and with the class maps of the
/// first offset (which must be the untranslated scene).
fn translated(name: &str, s: f64, offsets: &[DVec3]) -> f64 {
    let base = unit_scene(s, offsets[0]);
    let base_film = render_classes(&base);
    let pixels = (base.width * base.height) as usize;
    let mut overall = 0.0f64;
    for &o in offsets {
        let scene = unit_scene(s, o);
        let film = render_classes(&scene);
        let (compared, worst, at) = compare(&scene, &film);
        let diff = class_differences(&base_film, &film, scene.lights.len());
        eprintln!(
            "{name} at offset {o}: {compared} px compared, largest rel. error {worst:.2e} [{at}], \
             {diff} shadow-class pixels differ from the untranslated scene"
        );
        assert!(compared > pixels / 2, "too few pixels compared: {compared}");
        assert!(worst <= TOL, "{name} at offset {o}: {worst:e} at {at}");
        assert!(
            diff * 1000 <= pixels * scene.lights.len(),
            "{name} at offset {o}: {diff} class pixels differ"
        );
        overall = overall.max(worst);
    }
    overall
}

#[test]
fn unit_scene_translated_up_to_1e6_along_each_axis() {
    let mut offsets = vec![DVec3::ZERO];
    for axis in [DVec3::X, DVec3::Y, DVec3::Z] {
        for d in [1e3, 1e4, 1e5, 1e6] {
            offsets.push(axis * d);
        }
    }
    let worst = translated("unit scene", 1.0, &offsets);
    eprintln!("unit scene, all offsets: largest rel. error {worst:.2e}");
}

#[test]
fn small_scenes_away_from_the_origin() {
    // A 1e-3-size scene at offset 10 and a 1e-5-size scene at offset 1 (each against itself at 0).
    let w1 = translated(
        "1e-3 scene",
        1e-3,
        &[DVec3::ZERO, DVec3::splat(10.0), DVec3::new(10.0, 0.0, 0.0)],
    );
    let w2 = translated(
        "1e-5 scene",
        1e-5,
        &[DVec3::ZERO, DVec3::splat(1.0), DVec3::new(0.0, 1.0, 0.0)],
    );
    eprintln!("small scenes: largest rel. error {:.2e}", w1.max(w2));
}

/// Renders and compares one scene; returns the largest relative error.
fn check(name: &str, scene: &RScene) -> f64 {
    let film = render_classes(scene);
    let (compared, worst, at) = compare(scene, &film);
    eprintln!("{name}: {compared} px compared, largest rel. error {worst:.2e} [{at}]");
    assert!(
        compared * 4 > (scene.width * scene.height) as usize,
        "{name}: too few pixels compared ({compared})"
    );
    assert!(worst <= TOL, "{name}: {worst:e} at {at}");
    worst
}

#[test]
fn camera_far_away_with_a_narrow_field_of_view() {
    // Eye 1e5 from the scene: a unit scene seen through a 0.0012° field of view, a scene of size
    // 400 through 0.5°, and the unit scene through 0.5° from 250 away.
    for (name, s, dist, fov) in [
        ("unit scene, eye 1e5 away, fov 0.0012°", 1.0, 1e5, 0.0012),
        ("size-400 scene, eye 1e5 away, fov 0.5°", 400.0, 1e5, 0.5),
        ("unit scene, eye 250 away, fov 0.5°", 1.0, 250.0, 0.5),
    ] {
        let mut scene = unit_scene(s, DVec3::ZERO);
        let dir = (scene.eye - scene.look_at).normalize();
        scene.eye = scene.look_at + dir * dist;
        scene.fov_y = Some(fov);
        check(name, &scene);
    }
}

/// The point of a unit sphere at the origin where Blinn's highlight peaks for a point light at
/// `light` and the eye at `eye` (n = normalize(l + v), found by fixed-point iteration in f64).
fn highlight(light: DVec3, eye: DVec3) -> DVec3 {
    let mut n = (light.normalize() + eye.normalize()).normalize();
    for _ in 0..100 {
        n = ((light - n).normalize() + (eye - n).normalize()).normalize();
    }
    n
}

#[test]
fn sharp_highlights_spots_and_a_light_touching_a_surface() {
    let mut worst = 0.0f64;
    // Shininess 10000, both models, the camera zoomed onto the highlight (about 30 px wide).
    for blinn in [true, false] {
        let light = DVec3::new(2.0, 3.0, 4.0);
        let eye = DVec3::new(0.5, 0.8, 4.0);
        let peak = highlight(light, eye);
        let mut l = RLight::new(RKind::Point { position: light });
        l.diffuse = DVec3::splat(0.3);
        let scene = RScene {
            width: 64,
            height: 64,
            eye,
            look_at: peak,
            up: DVec3::Y,
            fov_y: Some(1.6),
            ortho_height: 0.0,
            global_ambient: DVec3::splat(0.05),
            blinn,
            local_viewer: true,
            two_sided: true,
            background: DVec3::ZERO,
            lights: vec![l],
            objects: vec![(
                RShape::Sphere {
                    center: DVec3::ZERO,
                    radius: 1.0,
                },
                mat([0.2, 0.3, 0.4], 1.0, 10000.0),
            )],
            margin: MARGIN,
            terminator_margin: None,
        };
        let model = if blinn { "blinn" } else { "phong" };
        worst = worst.max(check(&format!("shininess 10000 {model}"), &scene));
    }
    // Spot exponent 128 with a 5° cutoff onto a plane and a sphere, also 1e4 from the origin.
    for offset in [DVec3::ZERO, DVec3::new(1e4, 0.0, -1e4)] {
        let spot = RLight::new(RKind::Spot {
            position: DVec3::new(0.1, 3.0, 0.2) + offset,
            direction: DVec3::new(0.0, -1.0, -0.05),
            cutoff_deg: 5.0,
            exponent: 128.0,
        });
        let scene = RScene {
            width: 64,
            height: 64,
            eye: DVec3::new(0.0, 1.2, 1.2) + offset,
            look_at: DVec3::new(0.0, 0.0, 0.0) + offset,
            up: DVec3::Y,
            fov_y: Some(20.0),
            ortho_height: 0.0,
            global_ambient: DVec3::splat(0.05),
            blinn: true,
            local_viewer: true,
            two_sided: true,
            background: DVec3::ZERO,
            lights: vec![spot],
            objects: vec![
                (
                    RShape::Plane {
                        point: offset,
                        normal: DVec3::Y,
                    },
                    mat([0.6, 0.6, 0.6], 0.5, 30.0),
                ),
                (
                    RShape::Sphere {
                        center: DVec3::new(0.05, 0.06, 0.0) + offset,
                        radius: 0.06,
                    },
                    mat([0.8, 0.3, 0.2], 0.5, 60.0),
                ),
            ],
            margin: MARGIN,
            terminator_margin: None,
        };
        worst = worst.max(check(
            &format!("spot exponent 128, cutoff 5°, offset {offset}"),
            &scene,
        ));
    }
    // A point light 1e-6 above a plane, 1/d², next to spheres, at the origin and 1e3 away.
    for offset in [DVec3::ZERO, DVec3::splat(1e3)] {
        let mut light = RLight::new(RKind::Point {
            position: DVec3::new(0.2, 1e-6, 0.1) + offset,
        });
        light.attenuation = [0.0, 0.0, 1.0];
        let mut dull = mat([0.6, 0.5, 0.4], 0.3, 20.0);
        dull.ambient = DVec3::ZERO;
        let scene = RScene {
            width: 64,
            height: 48,
            eye: DVec3::new(0.3, 1.5, 2.5) + offset,
            look_at: DVec3::new(0.0, 0.2, 0.0) + offset,
            up: DVec3::Y,
            fov_y: Some(45.0),
            ortho_height: 0.0,
            global_ambient: DVec3::ZERO,
            blinn: true,
            local_viewer: true,
            two_sided: true,
            background: DVec3::ZERO,
            lights: vec![light],
            objects: vec![
                (
                    RShape::Plane {
                        point: offset,
                        normal: DVec3::Y,
                    },
                    dull,
                ),
                (
                    RShape::Sphere {
                        center: DVec3::new(-0.5, 0.4, -0.2) + offset,
                        radius: 0.4,
                    },
                    dull,
                ),
            ],
            margin: MARGIN,
            // n·l = 1e-6/d on the plane: only the sphere has a terminator.
            terminator_margin: Some(3e-7),
        };
        worst = worst.max(check(
            &format!("point light 1e-6 above a plane, offset {offset}"),
            &scene,
        ));
    }
    eprintln!("hard cases: largest rel. error {worst:.2e}");
}

/// An OBJ written in survey coordinates (a 2-unit quad 1.2e6 from the origin, with millimetre
/// digits): its vertices are read in f64 and moved to the render origin before rounding, so each
/// compiled vertex plus the origin is the file's number to within f32 rounding of the *small*
/// render coordinate (about 1e-7 here), not of the file's (0.0625 at 1.2e6).
#[test]
fn obj_vertices_in_survey_coordinates_keep_their_digits() {
    let dir = TestDir::new("precision-survey-obj");
    let file_vertices = [
        [1_234_567.123, 345.678, -987_654.321],
        [1_234_569.123, 345.678, -987_654.321],
        [1_234_569.123, 345.678, -987_652.321],
        [1_234_567.123, 345.678, -987_652.321],
    ];
    let mut obj = String::new();
    for v in &file_vertices {
        obj += &format!("v {} {} {}\n", v[0], v[1], v[2]);
    }
    obj += "f 1 2 3\nf 1 3 4\n";
    dir.write("survey.obj", obj);
    let scene = compile_in(
        &dir.path,
        r#"[image]
width = 8
height = 6
[camera]
eye = [1234568.123, 350, -987650]
look_at = [1234568.123, 345.678, -987653.321]
fov_y = 40
[[light]]
kind = "point"
position = [1234568, 360, -987653]
[[object]]
kind = "mesh"
file = "survey.obj"
"#,
    );
    assert!(
        scene.origin().length() > 1e6,
        "the render origin moved to the model"
    );
    let mut checked = 0;
    for t in 0..scene.triangle_count() as u32 {
        let tri = scene.triangle(t);
        for (k, p) in tri.positions.iter().enumerate() {
            let world = p.as_dvec3() + scene.origin();
            let want = file_vertices
                .iter()
                .map(|v| DVec3::from(*v))
                .min_by(|a, b| a.distance(world).total_cmp(&b.distance(world)))
                .unwrap();
            let err = (world - want).abs().max_element();
            assert!(
                err < 1e-6,
                "triangle {t} vertex {k}: {world} vs the file's {want} ({err:e})"
            );
            checked += 1;
        }
    }
    assert_eq!(checked, 6);
}
