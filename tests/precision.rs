//! Precision that does not depend on where a scene sits or how sharp its highlight is: whole
//! one-sample images against the f64 reference of tests/common, which evaluates camera, shapes and
//! equation in f64 from the scene description itself (never from phongrt's f32 vectors).
//!
//! Every compared pixel must be within 3e-7 relative (pixels the reference calls ambiguous, at
//! silhouettes, shadow and cone edges and terminators, are skipped); per-light shadow class maps of a
//! translated scene must equal the untranslated scene's except on at most 0.1 % of the pixels; no
//! image holds NaN or infinity.

mod common;

use common::*;
use glam::DVec3;
use phongrt::film::Film;

/// Largest relative error allowed on a compared pixel (see [`TIGHT`]).
const TOL: f64 = TIGHT;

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
    check_within(name, scene, TOL)
}

/// [`check`] with tolerance `tol`.
fn check_within(name: &str, scene: &RScene, tol: f64) -> f64 {
    let film = render_classes(scene);
    let (compared, worst, at) = compare(scene, &film);
    eprintln!("{name}: {compared} px compared, largest rel. error {worst:.2e} [{at}]");
    assert!(
        compared * 4 > (scene.width * scene.height) as usize,
        "{name}: too few pixels compared ({compared})"
    );
    assert!(worst <= tol, "{name}: {worst:e} at {at}");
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

// ---------------------------------------------------------------------------------------------
// The last f32 steps: each scene below isolates one cause, and comes within TIGHT of the f64
// reference (a lit/cast or hit/miss disagreement away from edges would be off by the light's whole
// diffuse term, far above it).

/// The f32 rounding of the values written, and of the f32 material and light colours the equation
/// multiplies (each within 2⁻²⁴ of the f64 value the reference uses), with a margin.
const TIGHT: f64 = 3e-7;

/// A scene around `eye` with the given lights and objects (other settings as in the unit scene).
fn scene_at(
    eye: DVec3,
    look_at: DVec3,
    up: DVec3,
    fov: f64,
    lights: Vec<RLight>,
    objects: Vec<(RShape, RMat)>,
) -> RScene {
    RScene {
        width: 64,
        height: 48,
        eye,
        look_at,
        up,
        fov_y: Some(fov),
        ortho_height: 0.0,
        global_ambient: DVec3::splat(0.1),
        blinn: true,
        local_viewer: true,
        two_sided: true,
        background: DVec3::new(0.1, 0.2, 0.3),
        lights,
        objects,
        margin: MARGIN,
        terminator_margin: None,
    }
}

/// A room of four planes (floor and three walls) 1e7 from the origin along each axis, lit by a
/// point light inside it: nothing but planes, so the render origin comes from the camera and the
/// planes' feet. Every wall faces the light and nothing stands between: no pixel is in cast shadow.
#[test]
fn a_room_of_planes_far_from_the_origin() {
    for offset in [DVec3::ZERO, DVec3::splat(1e7), DVec3::new(-1e7, 3e6, 1e7)] {
        let at = |p: DVec3| p + offset;
        let mut light = RLight::new(RKind::Point {
            position: at(DVec3::new(0.8, 2.4, -0.5)),
        });
        light.diffuse = DVec3::new(0.7, 0.6, 0.5);
        light.specular = DVec3::splat(0.3);
        light.attenuation = [1.0, 0.1, 0.05];
        let wall = |point: DVec3, normal: DVec3, kd: [f64; 3]| {
            (
                RShape::Plane {
                    point: at(point),
                    normal,
                },
                mat(kd, 0.4, 30.0),
            )
        };
        let scene = scene_at(
            at(DVec3::new(1.5, 1.6, 2.8)),
            at(DVec3::new(-0.8, 0.6, -2.0)),
            DVec3::Y,
            70.0,
            vec![light],
            vec![
                // The file names the planes by points far along them, not their feet.
                wall(DVec3::new(40.0, 0.0, -25.0), DVec3::Y, [0.5, 0.5, 0.5]),
                wall(DVec3::new(-3.0, 7.0, 11.0), DVec3::X, [0.7, 0.3, 0.2]),
                wall(DVec3::new(3.5, -5.0, 9.0), DVec3::NEG_X, [0.2, 0.6, 0.3]),
                wall(DVec3::new(13.0, 2.0, -3.0), DVec3::Z, [0.3, 0.3, 0.8]),
            ],
        );
        check_within(&format!("room of planes at {offset}"), &scene, TIGHT);
    }
}

/// A 1e-3 sphere resting on a 1e4 sphere, near the world origin (so that the render origin stays
/// there): the big sphere's size must not set the shadow rays' offset (its |c|·2γ was fourteen
/// small radii: shadow rays started above the small sphere), and shadow rays from the small sphere
/// meet the big one in f64.
#[test]
fn a_small_sphere_resting_on_a_big_one() {
    let mut sun = RLight::new(RKind::Directional {
        direction: DVec3::new(1.0, -1.2, -0.5),
    });
    sun.diffuse = DVec3::new(0.6, 0.5, 0.4);
    sun.specular = DVec3::splat(0.5);
    let mut lamp = RLight::new(RKind::Point {
        position: DVec3::new(-2e-3, 4e-3, 3e-3),
    });
    lamp.diffuse = DVec3::new(0.3, 0.4, 0.5);
    let scene = scene_at(
        DVec3::new(4e-3, 3.5e-3, 6e-3),
        DVec3::new(1e-3, 5e-4, -1e-3),
        DVec3::Y,
        45.0,
        vec![sun, lamp],
        vec![
            (
                RShape::Sphere {
                    center: DVec3::new(0.0, -1e4, 0.0),
                    radius: 1e4,
                },
                mat([0.5, 0.5, 0.5], 0.2, 20.0),
            ),
            (
                RShape::Sphere {
                    center: DVec3::new(0.0, 1e-3, 0.0),
                    radius: 1e-3,
                },
                mat([0.8, 0.2, 0.1], 0.6, 60.0),
            ),
        ],
    );
    check_within("1e-3 sphere on a 1e4 sphere", &scene, TIGHT);
}

/// A tilted plane that the file gives by a point 1.4e4 away, under a 0.05 sphere resting on it at
/// the origin: the plane is stored by the foot of the render origin on it, and its shadow rays'
/// offset is its points' own rounding (it was (|p| + |point|)·2γ, 1e-2: the sphere's shadow leaked).
#[test]
fn a_plane_given_by_a_far_point() {
    let n = DVec3::new(0.2, 1.0, 0.1).normalize();
    let far = n.cross(DVec3::Z).normalize() * 1.4e4;
    let mut sun = RLight::new(RKind::Directional {
        direction: DVec3::new(-0.6, -1.0, -0.3),
    });
    sun.diffuse = DVec3::new(0.7, 0.6, 0.5);
    let scene = scene_at(
        n * 0.25 + DVec3::new(0.1, 0.0, 0.25),
        n * 0.03 - DVec3::new(0.03, 0.0, 0.03),
        DVec3::Y,
        50.0,
        vec![sun],
        vec![
            (
                RShape::Plane {
                    point: far,
                    normal: n,
                },
                mat([0.5, 0.5, 0.5], 0.3, 10.0),
            ),
            (
                RShape::Sphere {
                    center: n * 0.05,
                    radius: 0.05,
                },
                mat([0.8, 0.3, 0.2], 0.5, 40.0),
            ),
        ],
    );
    check_within("plane given by a point 1.4e4 away", &scene, TIGHT);
}

/// A point light 1e-9 outside a unit sphere, placed where its f32 rounding lies inside the sphere,
/// and the camera on the lit cap (4.5e-5 across): shadow rays aim at the f64 position, and a ray
/// leaving the sphere outward never meets it (aimed at the f32 position, 94 % of the cap was in
/// cast shadow). The reference itself is near its limit here: its hit points and the light are f64
/// numbers of magnitude 1 (1.1e-16 apart), and n·l = (L − p)·n/|L − p| with (L − p)·n ≈ 1e-9, so
/// each f64 evaluation's n·l is uncertain by ~1e-7 relative (measured: within 1.6e-7 all the same).
#[test]
fn a_point_light_just_outside_a_sphere() {
    let outside = 1.0 + 1e-9;
    let u = (1..40)
        .map(|i| DVec3::new(i as f64, 2.0, 2.0).normalize())
        .find(|u| (*u * outside).as_vec3().as_dvec3().length() < 1.0)
        .expect("a direction whose f32 rounding lies inside the sphere");
    let light_at = u * outside;
    let mut light = RLight::new(RKind::Point { position: light_at });
    light.diffuse = DVec3::new(0.6, 0.7, 0.8);
    light.specular = DVec3::splat(0.4);
    let tangent = u.cross(DVec3::Z).normalize();
    let mut scene = scene_at(
        u * (1.0 + 3e-5) + tangent * 1e-5,
        u,
        tangent.cross(u),
        120.0,
        vec![light],
        vec![(
            RShape::Sphere {
                center: DVec3::ZERO,
                radius: 1.0,
            },
            mat([0.6, 0.5, 0.4], 0.5, 20.0),
        )],
    );
    // Every ray passes within 3e-5 of the silhouette's radius: the reference's silhouette margin
    // (relative) is narrowed to match, and n·l falls from 1 to 0 over the 4.5e-5 of the cap (the
    // terminator band is |n·l| < 1e-6 here).
    scene.margin = 1e-9;
    scene.terminator_margin = Some(1e-6);
    check_within("point light 1e-9 outside a sphere", &scene, TIGHT);
}

/// GL fog as the reference evaluates it: the factor f of the distance z, in f64.
#[derive(Clone, Copy, Debug)]
enum RFog {
    Linear { start: f64, end: f64 },
    Exp(f64),
    Exp2(f64),
}

impl RFog {
    fn factor(self, z: f64) -> f64 {
        match self {
            RFog::Linear { start, end } => (end - z) / (end - start),
            RFog::Exp(density) => (-density * z).exp(),
            RFog::Exp2(density) => (-(density * z) * (density * z)).exp(),
        }
        .clamp(0.0, 1.0)
    }

    fn toml(self, color: DVec3) -> String {
        let c = format!("color = [{:?}, {:?}, {:?}]\n", color.x, color.y, color.z);
        match self {
            RFog::Linear { start, end } => {
                format!("[fog]\nmode = \"linear\"\nstart = {start:?}\nend = {end:?}\n{c}")
            }
            RFog::Exp(d) => format!("[fog]\nmode = \"exp\"\ndensity = {d:?}\n{c}"),
            RFog::Exp2(d) => format!("[fog]\nmode = \"exp2\"\ndensity = {d:?}\n{c}"),
        }
    }
}

/// Renders `scene` with `fog` (colour `color`) and the `fog` layer; compares the beauty image with
/// f·I + (1 − f)·C and the layer with (1 − f)·C, I and z from the f64 reference, each relative to
/// max(|value|, 1e-6 × its image's brightest). Returns (pixels in the fog's band 0 < f < 1, worst).
fn check_fog(name: &str, scene: &RScene, fog: RFog, color: DVec3, tol: f64) -> (usize, f64) {
    let toml = scene
        .to_toml()
        .replacen("[image]\n", "[image]\naovs = [\"fog\"]\n", 1)
        + &fog.toml(color);
    let film = render_with(&compile(&toml), 2);
    assert_all_finite(&film);
    let layer = ["fog.R", "fog.G", "fog.B"].map(|n| film.layer(n).unwrap());
    let mut wants = Vec::new();
    let (mut bright, mut bright_fog) = (0.0f64, 0.0f64);
    for y in 0..scene.height {
        for x in 0..scene.width {
            let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
            let want = match scene.shade(fx, fy) {
                RPixel::Hit(c) => {
                    let f = fog.factor(scene.hit_distance(fx, fy).unwrap());
                    let (beauty, share) = (c * f + color * (1.0 - f), color * (1.0 - f));
                    bright = bright.max(beauty.max_element());
                    bright_fog = bright_fog.max(share.max_element());
                    Some((beauty, share, f))
                }
                _ => None,
            };
            wants.push(want);
        }
    }
    let (mut banded, mut worst, mut at) = (0, 0.0f64, String::new());
    let mut compared = 0;
    for y in 0..scene.height {
        for x in 0..scene.width {
            let k = (y * scene.width + x) as usize;
            let Some((beauty, share, f)) = wants[k] else {
                continue;
            };
            compared += 1;
            banded += (f > 0.0 && f < 1.0) as usize;
            let got = film.pixel(x, y);
            for c in 0..3 {
                let e = (got[c] as f64 - beauty[c]).abs() / beauty[c].abs().max(FLOOR * bright);
                let ef =
                    (layer[c][k] as f64 - share[c]).abs() / share[c].abs().max(FLOOR * bright_fog);
                if e.max(ef) > worst {
                    worst = e.max(ef);
                    at = format!(
                        "({x},{y}) ch {c}: {} vs f64 {}, fog layer {} vs {} (f = {f})",
                        got[c], beauty[c], layer[c][k], share[c]
                    );
                }
            }
        }
    }
    eprintln!(
        "{name}: {compared} px compared, {banded} inside the fog's band, largest rel. error {worst:.2e} [{at}]"
    );
    assert!(
        compared * 2 > (scene.width * scene.height) as usize,
        "{name}: {compared}"
    );
    assert!(worst <= tol, "{name}: {worst:e} at {at}");
    (banded, worst)
}

/// Fog in f64: a linear band 1e-6 wide at z = 1000 (an orthographic view 4e-6 high of a plane at
/// 45°, so z runs through the band across the image; in f32, start and end were both 1000 and the
/// scene was refused, and a band a few ulps wide made a hard edge), `start = 1000 − 1e-6, end = 1000`
/// accepted, and exp fog of density 1e-9 and exp2 fog on the unit scene, whose `fog` layer
/// (1 − f)·C lost its digits when 1 − f was formed in f32 (f = 1 exactly at density 1e-9).
#[test]
fn fog_in_f64_linear_band_and_thin_fog() {
    let mut sun = RLight::new(RKind::Directional {
        direction: DVec3::new(0.3, -1.0, -0.6),
    });
    sun.diffuse = DVec3::new(0.7, 0.6, 0.5);
    let mut band = scene_at(
        DVec3::new(0.0, 0.0, 1000.0),
        DVec3::ZERO,
        DVec3::Y,
        0.0,
        vec![sun],
        vec![(
            RShape::Plane {
                point: DVec3::ZERO,
                normal: DVec3::new(0.0, 1.0, 1.0),
            },
            mat([0.6, 0.5, 0.4], 0.0, 0.0),
        )],
    );
    band.fov_y = None;
    band.ortho_height = 4e-6;
    let color = DVec3::new(0.5, 0.6, 0.7);
    let linear = RFog::Linear {
        start: 1000.0 - 5e-7,
        end: 1000.0 + 5e-7,
    };
    let (banded, _) = check_fog(
        "linear fog band 1e-6 at z = 1000",
        &band,
        linear,
        color,
        TIGHT,
    );
    assert!(banded > 400, "only {banded} pixels inside the band");
    // The check of end ≠ start is on the f64 values.
    let edge = RFog::Linear {
        start: 1000.0 - 1e-6,
        end: 1000.0,
    };
    check_fog(
        "linear fog from 1000 − 1e-6 to 1000",
        &band,
        edge,
        color,
        TIGHT,
    );
    let unit = unit_scene(1.0, DVec3::ZERO);
    check_fog(
        "exp fog, density 1e-9",
        &unit,
        RFog::Exp(1e-9),
        color,
        TIGHT,
    );
    check_fog(
        "exp2 fog, density 0.2",
        &unit,
        RFog::Exp2(0.2),
        color,
        TIGHT,
    );
}

/// A spot of 0.1° cutoff onto a plane, the camera on the lit disc: the cone test on the f64 cosine
/// (in f32, −l·s near 1 − 1.5e-6 moved the edge by ~5 % of the disc's radius: pixels lit outside).
#[test]
fn a_spot_cone_of_a_tenth_of_a_degree() {
    let mut spot = RLight::new(RKind::Spot {
        position: DVec3::new(0.0, 1.0, 0.0),
        direction: DVec3::new(0.0, -1.0, 0.0),
        cutoff_deg: 0.1,
        exponent: 2.0,
    });
    spot.specular = DVec3::splat(0.5);
    let scene = scene_at(
        DVec3::new(1e-3, 8e-3, 4e-3),
        DVec3::ZERO,
        DVec3::Y,
        40.0,
        vec![spot],
        vec![(
            RShape::Plane {
                point: DVec3::ZERO,
                normal: DVec3::Y,
            },
            mat([0.6, 0.6, 0.6], 0.5, 30.0),
        )],
    );
    check_within("spot cutoff 0.1°", &scene, TIGHT);
}

/// Schlick's weight W(θ) = (1 − cos θ)^5 alone (ks = 0, no diffuse, no ambient) on a sphere lit from
/// the eye, so that cos θ runs from 1 at the centre to 0 at the rim: 1 − cos θ from the f64 cosine
/// (in f32 it carried the cosine's rounding, 3.6e-6 relative near normal incidence).
#[test]
fn schlick_weight_near_normal_incidence() {
    let mut light = RLight::new(RKind::Directional {
        direction: DVec3::new(0.0, 0.0, -1.0),
    });
    light.specular = DVec3::new(1.0, 0.7, 0.4);
    let mut scene = scene_at(
        DVec3::new(0.0, 0.0, 4.0),
        DVec3::ZERO,
        DVec3::Y,
        32.0,
        vec![light],
        vec![(
            RShape::Sphere {
                center: DVec3::ZERO,
                radius: 1.0,
            },
            RMat {
                emission: DVec3::ZERO,
                ambient: DVec3::ZERO,
                diffuse: DVec3::ZERO,
                specular: DVec3::ZERO,
                shininess: 0.0,
                schlick: true,
            },
        )],
    );
    scene.global_ambient = DVec3::ZERO;
    check_within("Schlick's W(θ) alone", &scene, TIGHT);
}

/// A point light 1e-25 above a plane with 1/d², one of whose colours has a zero channel, in an
/// orthographic view whose centre pixel meets the plane right under the light: there spot·att is
/// 1e50, which f32 cannot hold; it saturates at the largest f32 (it was ∞, and 0·∞ made the pixel
/// NaN), and so do the terms and their sum. Every pixel is finite; at the centre, a channel whose f64
/// value exceeds f32's range is within a factor 1/(ka·La + kd·Ld) of f32::MAX (the saturated factor
/// times the colours) and the zero channel is the global ambient alone; the rest are within TIGHT of
/// f64.
#[test]
fn a_light_1e_25_from_a_surface_with_inverse_square_falloff() {
    let mut light = RLight::new(RKind::Point {
        position: DVec3::new(0.0, 1e-25, 0.0),
    });
    light.attenuation = [0.0, 0.0, 1.0];
    light.ambient = DVec3::new(0.3, 0.0, 0.1);
    light.diffuse = DVec3::new(1.0, 0.0, 0.5);
    let mut scene = scene_at(
        DVec3::new(0.0, 5.0, 0.0),
        DVec3::ZERO,
        DVec3::new(0.0, 0.0, -1.0),
        0.0,
        vec![light],
        vec![(
            RShape::Plane {
                point: DVec3::ZERO,
                normal: DVec3::Y,
            },
            mat([0.8, 0.5, 0.4], 0.0, 0.0),
        )],
    );
    (scene.width, scene.height) = (33, 33);
    scene.fov_y = None;
    scene.ortho_height = 0.033;
    // n·l = 1e-25/d: no terminator to skip.
    scene.terminator_margin = Some(0.0);
    let film = render_classes(&scene);
    let (mut compared, mut saturated, mut worst) = (0, 0, 0.0f64);
    for y in 0..33 {
        for x in 0..33 {
            let RPixel::Hit(want) = scene.shade(x as f64 + 0.5, y as f64 + 0.5) else {
                panic!("pixel ({x},{y}) should be a plain hit");
            };
            let got = film.pixel(x, y);
            for c in 0..3 {
                if want[c] > f32::MAX as f64 {
                    // ka·La + kd·Ld = 0.072 + 0.8 (red), 0.012 + 0.2 (blue) times f32::MAX.
                    let colour = [0.872, 0.0, 0.212][c];
                    let e = (got[c] as f64 - colour * f32::MAX as f64).abs()
                        / (colour * f32::MAX as f64);
                    assert!(
                        e <= TIGHT,
                        "({x},{y}) ch {c}: {} vs {colour}·f32::MAX",
                        got[c]
                    );
                    saturated += 1;
                    continue;
                }
                let e = (got[c] as f64 - want[c]).abs() / want[c].abs();
                assert!(
                    e <= TIGHT,
                    "({x},{y}) ch {c}: {} vs f64 {} ({e:e})",
                    got[c],
                    want[c]
                );
                worst = worst.max(e);
            }
            compared += 1;
        }
    }
    eprintln!(
        "light 1e-25 above a plane, 1/d²: {compared} px compared, {saturated} channels saturated, largest rel. error {worst:.2e}"
    );
    assert_eq!(saturated, 2, "the centre's red and blue");
}
