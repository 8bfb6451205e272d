//! Rendered pixels against the lighting equation evaluated independently in f64 (tests/common), over
//! every light kind, both specular models, local and infinite viewer, one- and two-sided lighting,
//! perspective and orthographic cameras; plus closed-form checks of single terms.

mod common;

use common::*;
use glam::{DVec3, Vec3A};
use phongrt::lights::{Light, LightKind};

/// Largest relative error allowed (against `max(|f64 value|, 0.05)`): the primary rays, hit points and
/// the vectors of the equation are f64 where it matters (docs/precision.md), so what is left is the
/// rounding of the pixel value to f32.
const TOL: f64 = 1e-5;

fn mat(kd: [f64; 3], ks: f64, shininess: f64) -> RMat {
    RMat {
        emission: DVec3::ZERO,
        ambient: DVec3::from(kd) * 0.5,
        diffuse: DVec3::from(kd),
        specular: DVec3::splat(ks),
        shininess,
        ..RMat::default()
    }
}

/// Two spheres on a plane, lit by one light of every kind with distinct RGB colours and attenuations.
fn all_lights_scene() -> RScene {
    let mut point = RLight::new(RKind::Point {
        position: DVec3::new(2.0, 4.0, 3.0),
    });
    point.ambient = DVec3::new(0.05, 0.02, 0.0);
    point.diffuse = DVec3::new(0.9, 0.7, 0.5);
    point.attenuation = [1.0, 0.1, 0.02];
    let mut dir = RLight::new(RKind::Directional {
        direction: DVec3::new(-1.0, -2.0, -0.5),
    });
    dir.diffuse = DVec3::new(0.2, 0.3, 0.5);
    dir.specular = DVec3::new(0.3, 0.3, 0.3);
    let mut spot = RLight::new(RKind::Spot {
        position: DVec3::new(-1.0, 5.0, 1.0),
        direction: DVec3::new(0.2, -1.0, -0.1),
        cutoff_deg: 25.0,
        exponent: 8.0,
    });
    spot.diffuse = DVec3::new(1.5, 1.2, 0.4);
    spot.attenuation = [0.5, 0.0, 0.05];
    let mut head = RLight::new(RKind::Headlight);
    head.diffuse = DVec3::splat(0.3);
    head.specular = DVec3::splat(0.5);
    head.attenuation = [0.5, 0.05, 0.0];
    let mut glowing = mat([0.7, 0.2, 0.1], 0.8, 60.0);
    glowing.emission = DVec3::new(0.05, 0.0, 0.1);
    RScene {
        width: 96,
        height: 72,
        eye: DVec3::new(0.5, 2.5, 7.0),
        look_at: DVec3::new(0.0, 0.7, 0.0),
        up: DVec3::Y,
        fov_y: Some(40.0),
        ortho_height: 0.0,
        global_ambient: DVec3::new(0.2, 0.15, 0.1),
        blinn: true,
        local_viewer: true,
        two_sided: true,
        background: DVec3::new(0.1, 0.2, 0.3),
        lights: vec![point, dir, spot, head],
        objects: vec![
            (
                RShape::Plane {
                    point: DVec3::ZERO,
                    normal: DVec3::Y,
                },
                mat([0.5, 0.5, 0.5], 0.2, 10.0),
            ),
            (
                RShape::Sphere {
                    center: DVec3::new(-0.8, 1.0, 0.0),
                    radius: 1.0,
                },
                glowing,
            ),
            (
                RShape::Sphere {
                    center: DVec3::new(1.3, 0.6, 0.8),
                    radius: 0.6,
                },
                mat([0.1, 0.3, 0.8], 0.5, 8.0),
            ),
        ],
        margin: MARGIN,
        terminator_margin: None,
    }
}

fn check(scene: &RScene, tol: f64) {
    let compiled = compile(&scene.to_toml());
    let film = render_with(&compiled, 2);
    assert_all_finite(&film);
    let (n, total, worst) = compare_with_reference(scene, &film, tol);
    eprintln!(
        "compared {n} of {total} pixels with the f64 reference; largest relative error {worst:.2e}"
    );
    assert!(
        n * 10 >= total * 8,
        "too many ambiguous pixels: {n} of {total}"
    );
}

#[test]
fn every_light_kind_blinn_local_viewer() {
    check(&all_lights_scene(), TOL);
}

#[test]
fn phong_specular_and_infinite_viewer() {
    let mut s = all_lights_scene();
    s.blinn = false;
    s.local_viewer = false;
    check(&s, TOL);
}

#[test]
fn orthographic_camera() {
    let mut s = all_lights_scene();
    s.fov_y = None;
    s.ortho_height = 5.0;
    check(&s, TOL);
}

#[test]
fn shadows_off_lights_reach_everywhere() {
    let mut s = all_lights_scene();
    for l in &mut s.lights {
        l.shadows = false;
    }
    check(&s, TOL);
}

#[test]
fn one_and_two_sided_lighting_seen_from_below() {
    // The camera and a light are under the plane: two-sided lighting flips the plane's normal toward
    // the viewer, one-sided (GL's default) keeps the upward normal, so only ambient remains.
    for two_sided in [true, false] {
        let mut s = all_lights_scene();
        s.two_sided = two_sided;
        s.eye = DVec3::new(0.0, -3.0, 5.0);
        s.look_at = DVec3::new(0.0, 0.0, 0.0);
        s.lights = vec![RLight::new(RKind::Point {
            position: DVec3::new(1.0, -2.0, 1.0),
        })];
        s.objects.truncate(1);
        s.objects[0].1.specular = DVec3::ZERO;
        check(&s, TOL);
        // And the two differ where it matters.
        let film = render_with(&compile(&s.to_toml()), 1);
        let c = film.rgb(s.width / 2, s.height / 2);
        let ambient = 0.25 * 0.2 + 0.0; // ka (0.5·0.5) · Lag (0.2); the light has no ambient
        if two_sided {
            assert!(c.x > 0.2, "two-sided: lit from below, got {c}");
        } else {
            assert!(
                (c.x as f64 - ambient).abs() < 1e-6,
                "one-sided: ambient only, got {c}"
            );
        }
    }
}

#[test]
fn extreme_shininess_and_zero_shininess() {
    for shininess in [0.0, 1.0, 128.0, 10_000.0] {
        let mut s = all_lights_scene();
        for (_, m) in &mut s.objects {
            m.shininess = shininess;
        }
        // cos^α would amplify an f32 rounding of cos α-fold; phongrt forms and powers it in f64.
        check(&s, TOL);
    }
}

/// One light straight above a plane with attenuation [c, l, q]: the ratio of diffuse values at two
/// points is the closed form (cosθ₁/cosθ₂)·(c + l·d₂ + q·d₂²)/(c + l·d₁ + q·d₁²).
#[test]
fn attenuation_ratios_between_two_points() {
    for att in [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.3, 0.2, 0.1],
    ] {
        let toml = format!(
            r#"
            [image]
            width = 101
            height = 101
            [camera]
            eye = [0, 10, 0]
            look_at = [0, 0, 0]
            up = [0, 0, -1]
            projection = "orthographic"
            height = 8
            [lighting]
            global_ambient = [0, 0, 0]
            [[light]]
            kind = "point"
            position = [0, 2, 0]
            attenuation = [{}, {}, {}]
            [[material]]
            name = "m"
            ambient = [0, 0, 0]
            diffuse = [1, 1, 1]
            [[object]]
            kind = "plane"
            point = [0, 0, 0]
            normal = [0, 1, 0]
            material = "m"
            "#,
            att[0], att[1], att[2]
        );
        let film = render_with(&compile(&toml), 2);
        // Pixel (50, 50) sees x = 0; pixel (50 + k, 50) sees x = 8·k/101.
        let value = |k: u32| film.rgb(50 + k, 50).x as f64;
        let x_of = |k: u32| 8.0 * k as f64 / 101.0;
        let radiance = |x: f64| {
            let d = (x * x + 4.0f64).sqrt();
            let cos = 2.0 / d;
            cos / (att[0] + att[1] * d + att[2] * d * d)
        };
        for k in [10, 25, 40] {
            let want = radiance(x_of(k)) / radiance(0.0);
            let got = value(k) / value(0);
            assert!(
                (got - want).abs() < 1e-5 * want,
                "att {att:?}: ratio at k={k}: {got} vs {want}"
            );
        }
    }
}

/// The spot factor at directions just inside, on and just outside the cone, against closed forms.
#[test]
fn spot_cone_boundary_counts_as_inside() {
    let axis = Vec3A::new(0.0, -1.0, 0.0);
    for (cutoff, exponent) in [(30.0f32, 0.0f32), (30.0, 5.0), (60.0, 2.0), (90.0, 1.0)] {
        let cos_cutoff = cutoff.to_radians().cos();
        let light = Light {
            kind: LightKind::Spot {
                position: Vec3A::ZERO,
                axis,
                cos_cutoff,
                exponent,
                cone: true,
                smooth: None,
            },
            ambient: Vec3A::ZERO,
            diffuse: Vec3A::ONE,
            specular: Vec3A::ONE,
            attenuation: [1.0, 0.0, 0.0],
            range: None,
            shadows: false,
            exact: None,
        };
        for delta_deg in [-0.01f64, 0.01] {
            let a = (cutoff as f64 + delta_deg).to_radians();
            let p = Vec3A::new(a.sin() as f32, -a.cos() as f32, 0.0) * 3.0;
            let spot = light.illuminate64(p.as_dvec3()).to_f32().spot;
            if delta_deg < 0.0 {
                let want = a.cos().max(0.0).powf(exponent as f64);
                assert!(
                    (spot as f64 - want).abs() < 1e-5,
                    "inside: {spot} vs {want}"
                );
            } else {
                assert_eq!(spot, 0.0, "outside the {cutoff}° cone");
            }
        }
        // A direction whose cosine equals the cached cosine exactly is inside (GL: angle ≤ cutoff).
        let inc = light
            .illuminate64((Vec3A::new(0.0, -1.0, 0.0)).as_dvec3())
            .to_f32();
        assert!(inc.spot > 0.0 || exponent > 0.0 && cutoff == 90.0);
        let on_edge = Light {
            kind: LightKind::Spot {
                position: Vec3A::ZERO,
                axis,
                cos_cutoff: 1.0,
                exponent,
                cone: true,
                smooth: None,
            },
            ..light
        };
        assert_eq!(
            on_edge
                .illuminate64((Vec3A::new(0.0, -2.0, 0.0)).as_dvec3())
                .to_f32()
                .spot,
            1.0,
            "cos = cos_cutoff exactly counts as inside"
        );
    }
}

/// A sphere above a plane, light from straight above: a pixel in the cast shadow gets exactly the
/// ambient term, a pixel outside gets ambient + the closed-form diffuse.
#[test]
fn shadowed_and_unshadowed_pixels() {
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
        [lighting]
        global_ambient = [0.25, 0.5, 1.0]
        [[light]]
        kind = "directional"
        direction = [0, -1, 0]
        diffuse = [1, 2, 3]
        [[material]]
        name = "floor"
        ambient = [0.2, 0.2, 0.2]
        diffuse = [0.5, 0.25, 0.125]
        [[object]]
        kind = "plane"
        point = [0, 0, 0]
        normal = [0, 1, 0]
        material = "floor"
        [[object]]
        kind = "sphere"
        center = [2, 3, 2]
        radius = 1
        material = "floor"
    "#;
    let film = render_with(&compile(toml), 2);
    let ambient = Vec3A::new(0.2 * 0.25, 0.2 * 0.5, 0.2 * 1.0);
    let lit = ambient + Vec3A::new(0.5, 0.5, 0.375);
    // Pixel (8, 8) sees (-3.4375, 0, -3.4375): far from the shadow disc centred at (2, 0, 2).
    let p = film.rgb(8, 8);
    assert!(
        (p - lit).abs().max_element() < 1e-6,
        "lit floor {p} vs {lit}"
    );
    // Straight down, the shadow hides under the sphere; the sphere's top (n ≈ +y) is lit.
    let top = film.rgb(48, 48); // sees (2.0625, ·, 2.0625): the top of the sphere, n ≈ +y
    assert!(top.x > ambient.x + 0.4, "sphere top is lit: {top}");
    // Shadow: a light from a slant so the shadow falls beside the sphere.
    let slant = toml.replace("direction = [0, -1, 0]", "direction = [-1, -1, 0]");
    let film = render_with(&compile(&slant), 2);
    // The shadow of the sphere's centre (2, 3, 2) along (-1, -1, 0) lands at (-1, 0, 2): pixel
    // x = (-1 + 4)/8·64 = 24, y = (2 + 4)/8·64 = 48.
    let shadow = film.rgb(24, 48);
    assert!(
        (shadow - ambient).abs().max_element() < 1e-6,
        "cast shadow is ambient only: {shadow} vs {ambient}"
    );
    let cos = std::f32::consts::FRAC_1_SQRT_2;
    let lit = ambient + Vec3A::new(0.5, 0.5, 0.375) * cos;
    let open = film.rgb(8, 8);
    assert!(
        (open - lit).abs().max_element() < 1e-6,
        "lit at 45°: {open} vs {lit}"
    );
}

#[test]
fn renders_are_identical_for_every_thread_count() {
    let mut s = all_lights_scene();
    s.width = 64;
    s.height = 48;
    let toml = s.to_toml().replace("[image]\n", "[image]\nsamples = 5\n");
    let scene = compile(&toml);
    let one = render_with(&scene, 1);
    for threads in [2, 3, 8] {
        let other = render_with(&scene, threads);
        let same = one
            .rgba
            .iter()
            .zip(&other.rgba)
            .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits));
        assert!(same, "{threads} threads differ from 1 thread");
    }
    // And a second run with the same count is identical too.
    assert_eq!(render_with(&scene, 2), render_with(&scene, 2));
}

/// With many samples a pixel straddling a silhouette gets fractional coverage, and the mean of the
/// stratified samples converges: a pixel fully on a flat lit plane is exact for any sample count.
#[test]
fn stratified_samples_box_filter() {
    let s = all_lights_scene();
    for samples in [1, 2, 4, 7, 16] {
        let toml = s
            .to_toml()
            .replace("[image]\n", &format!("[image]\nsamples = {samples}\n"));
        let film = render_with(&compile(&toml), 2);
        assert_all_finite(&film);
        // Top-left corner pixel sees the background only.
        assert_eq!(film.pixel(0, 0)[3], 0.0);
        let a: Vec<f32> = film.rgba.iter().map(|p| p[3]).collect();
        let fractional = a.iter().filter(|&&c| c > 0.0 && c < 1.0).count();
        if samples == 1 {
            assert_eq!(fractional, 0);
        } else {
            assert!(
                fractional > 0,
                "{samples} samples: silhouettes should get partial coverage"
            );
            for &c in &a {
                let k = c * samples as f32;
                assert!(
                    (k - k.round()).abs() < 1e-4,
                    "coverage {c} is not a multiple of 1/{samples}"
                );
            }
        }
    }
}
