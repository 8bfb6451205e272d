//! `specular_weight = "schlick"`: W(θ) = ks + (1 − ks)(1 − cos θ)^5 against float64 evaluations, per
//! pixel on spheres and planes, per vertex under Gouraud, and the default leaving images unchanged.

mod common;

use common::*;
use glam::{DVec3, Vec3A};
use phongrt::integrator::vertex_shading::VertexShading;
use phongrt::material::{Material, SpecularWeight};
use phongrt::scene::mesh::TriMesh;

/// The weight itself against the closed form in f64, over the whole range of cos θ and of ks.
#[test]
fn schlick_weight_matches_closed_form() {
    let mut worst = 0.0f64;
    for ks in [0.0f32, 0.04, 0.3, 0.8, 1.0] {
        let m = Material {
            specular: Vec3A::new(ks, ks * 0.5, 1.0 - ks),
            specular_weight: SpecularWeight::Schlick,
            ..Material::default()
        };
        for i in 0..=1000 {
            let c = i as f32 / 1000.0;
            let got = m.specular_at(c).as_dvec3();
            let k = m.specular.as_dvec3();
            let want = k + (DVec3::ONE - k) * (1.0 - c as f64).powi(5);
            worst = worst.max((got - want).abs().max_element());
        }
        // Constant: exactly ks at every angle.
        let constant = Material {
            specular_weight: SpecularWeight::Constant,
            ..m
        };
        assert_eq!(constant.specular_at(0.1), m.specular);
    }
    assert!(worst < 1e-6, "W(θ) off its closed form by {worst}");
}

/// Two spheres on a plane under a low (grazing) directional light and a point light; every material
/// is W(θ)-weighted.
fn grazing_scene(schlick: bool) -> RScene {
    let mut low = RLight::new(RKind::Directional {
        direction: DVec3::new(-1.0, -0.12, -0.4),
    });
    low.diffuse = DVec3::new(0.9, 0.8, 0.7);
    let mut point = RLight::new(RKind::Point {
        position: DVec3::new(-2.0, 3.0, 2.0),
    });
    point.diffuse = DVec3::splat(0.4);
    point.specular = DVec3::splat(0.6);
    point.attenuation = [1.0, 0.05, 0.01];
    let m = |kd: [f64; 3], ks: [f64; 3], shininess: f64| RMat {
        ambient: DVec3::from(kd) * 0.3,
        diffuse: DVec3::from(kd),
        specular: DVec3::from(ks),
        shininess,
        schlick,
        ..RMat::default()
    };
    RScene {
        width: 80,
        height: 60,
        eye: DVec3::new(0.0, 1.5, 6.0),
        look_at: DVec3::new(0.0, 0.6, 0.0),
        up: DVec3::Y,
        fov_y: Some(45.0),
        ortho_height: 0.0,
        global_ambient: DVec3::splat(0.1),
        blinn: true,
        local_viewer: true,
        two_sided: true,
        background: DVec3::ZERO,
        lights: vec![low, point],
        objects: vec![
            (
                RShape::Plane {
                    point: DVec3::ZERO,
                    normal: DVec3::Y,
                },
                m([0.4, 0.4, 0.4], [0.04, 0.04, 0.04], 5.0),
            ),
            (
                RShape::Sphere {
                    center: DVec3::new(-0.9, 1.0, 0.0),
                    radius: 1.0,
                },
                m([0.7, 0.2, 0.1], [0.05, 0.3, 0.6], 12.0),
            ),
            (
                RShape::Sphere {
                    center: DVec3::new(1.2, 0.6, 0.8),
                    radius: 0.6,
                },
                m([0.1, 0.3, 0.8], [0.0, 0.0, 0.0], 3.0),
            ),
        ],
        margin: MARGIN,
        terminator_margin: None,
    }
}

#[test]
fn schlick_on_spheres_and_planes_matches_f64() {
    let scene = grazing_scene(true);
    let compiled = compile(&scene.to_toml());
    let film = render_with(&compiled, 2);
    let (n, total, worst) = compare_with_reference(&scene, &film, 1e-5);
    eprintln!("compared {n} of {total} pixels; largest relative error {worst:.2e}");
    assert!(
        n * 10 >= total * 8,
        "too many ambiguous pixels: {n} of {total}"
    );
    // And W(θ) changed the image: grazing light brightens the highlights.
    let constant = render_with(&compile(&grazing_scene(false).to_toml()), 2);
    let brighter = (0..film.height)
        .flat_map(|y| (0..film.width).map(move |x| (x, y)))
        .filter(|&(x, y)| film.rgb(x, y).x > constant.rgb(x, y).x + 1e-3)
        .count();
    assert!(brighter > 100, "W(θ) brightened only {brighter} pixels");
}

/// Gouraud: every vertex's specular term is `W(θ)·Ls·(n·h)^α·att` evaluated in f64 at that vertex,
/// with θ the vertex's own angle of incidence; flat faces likewise at their centroid.
#[test]
fn schlick_per_vertex_under_gouraud_and_flat() {
    let dir = TestDir::new("schlick-gouraud");
    dir.write("m.obj", TriMesh::uv_sphere(10, 20).to_obj("test"));
    for shading in ["gouraud", "flat"] {
        let toml = format!(
            r#"
            [image]
            width = 32
            height = 32
            shading = "{shading}"
            [camera]
            eye = [0, 0.5, 4]
            look_at = [0, 0, 0]
            fov_y = 40
            [[light]]
            kind = "point"
            position = [3, 0.2, -0.5]
            attenuation = [1, 0.1, 0.02]
            [[material]]
            name = "m"
            diffuse = [0.7, 0.5, 0.3]
            specular = [0.04, 0.2, 0.5]
            shininess = 10
            specular_weight = "schlick"
            [[object]]
            kind = "mesh"
            file = "m.obj"
            material = "m"
            "#
        );
        let scene = compile_in(&dir.path, &toml);
        let vs = VertexShading::build(&scene);
        let (eye, light) = (DVec3::new(0.0, 0.5, 4.0), DVec3::new(3.0, 0.2, -0.5));
        let ks = DVec3::new(0.04, 0.2, 0.5);
        let (mut count, mut grazing, mut worst) = (0, 0, 0.0f64);
        for (p, n, terms) in vs.slots() {
            let (p, n) = (p.as_dvec3(), n.as_dvec3().normalize());
            let d = (light - p).length();
            let l = (light - p) / d;
            let v = (eye - p).normalize();
            let att = 1.0 / (1.0 + 0.1 * d + 0.02 * d * d);
            let ndl = n.dot(l);
            let want = if ndl > 0.0 {
                let w = ks + (DVec3::ONE - ks) * (1.0 - ndl).powi(5);
                w * n.dot((l + v).normalize()).max(0.0).powf(10.0) * att
            } else {
                DVec3::ZERO
            };
            let got = terms[0].specular.as_dvec3();
            worst = worst.max((got - want).abs().max_element() / want.max_element().max(1e-3));
            count += 1;
            if ndl > 0.0 && ndl < 0.3 {
                grazing += 1;
            }
        }
        eprintln!(
            "{shading}: {count} slots ({grazing} at grazing light); largest relative error {worst:.2e}"
        );
        assert!(count > 100 && grazing > 10);
        assert!(worst < 1e-5, "{shading}: W(θ) per slot off by {worst}");
    }
}

/// The default is "constant": a scene without the key renders bit-identically to one with
/// `specular_weight = "constant"`.
#[test]
fn default_is_constant() {
    let scene = grazing_scene(false);
    let with_key = scene.to_toml();
    let without = with_key.replace("specular_weight = \"constant\"\n", "");
    assert_ne!(with_key, without);
    let a = render_with(&compile(&with_key), 2);
    let b = render_with(&compile(&without), 2);
    assert_eq!(a.rgba, b.rgba);
}
