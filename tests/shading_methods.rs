//! Flat, Gouraud and Phong shading; cast versus self shadows; layers; fog; the shadow illustration.

mod common;

use common::*;
use glam::{DVec3, Vec3A};
use phongrt::aov::Aov;
use phongrt::film::Film;
use phongrt::geometry::Prim;
use phongrt::integrator::vertex_shading::VertexShading;
use phongrt::render::{RenderOptions, render};
use phongrt::scene::Scene;
use phongrt::scene::mesh::TriMesh;
use phongrt::shadows::Illustrate;
use std::path::Path;

fn render_opts(scene: &Scene, aovs: &[&str], illustrate: Option<Illustrate>) -> Film {
    let aovs = Aov::parse_list(aovs.iter().copied(), scene.lights().len()).unwrap();
    render(
        scene,
        &RenderOptions {
            threads: Some(2),
            progress: false,
            aovs,
            illustrate,
        },
    )
    .unwrap()
    .0
}

/// A scene around one mesh file `m.obj` in `dir`.
fn mesh_scene(dir: &Path, mesh: &TriMesh, shading: &str, lights: &str, extra: &str) -> Scene {
    let camera = "eye = [0, 0.5, 4]\nlook_at = [0, 0, 0]\nfov_y = 40";
    mesh_scene_seen_by(dir, mesh, shading, camera, lights, extra)
}

/// [`mesh_scene`] with the keys of its `[camera]` table given.
fn mesh_scene_seen_by(
    dir: &Path,
    mesh: &TriMesh,
    shading: &str,
    camera: &str,
    lights: &str,
    extra: &str,
) -> Scene {
    std::fs::write(dir.join("m.obj"), mesh.to_obj("test")).unwrap();
    let toml = format!(
        r#"
        [image]
        width = 96
        height = 96
        shading = "{shading}"
        [camera]
        {camera}
        [lighting]
        global_ambient = [0.1, 0.1, 0.1]
        {lights}
        [[material]]
        name = "m"
        ambient = [0.3, 0.2, 0.1]
        diffuse = [0.7, 0.5, 0.3]
        specular = [0.6, 0.6, 0.6]
        shininess = 20
        [[object]]
        kind = "mesh"
        file = "m.obj"
        material = "m"
        {extra}
        "#
    );
    compile_in(dir, &toml)
}

const POINT_LIGHT: &str = r#"
    [[light]]
    kind = "point"
    position = [2, 2, 3]
    attenuation = [1, 0.1, 0.02]
"#;

/// Flat shading: every pixel of a face has exactly the same value (the sphere is convex, so no face
/// is partly in cast shadow).
#[test]
fn flat_faces_are_exactly_constant() {
    let dir = temp_dir("flat");
    let scene = mesh_scene(&dir, &TriMesh::uv_sphere(6, 12), "flat", POINT_LIGHT, "");
    let film = render_opts(&scene, &[], None);
    let mut by_face: std::collections::HashMap<u32, [u32; 3]> = Default::default();
    let mut pixels = 0;
    for y in 0..film.height {
        for x in 0..film.width {
            let ray = scene.camera().ray(x as f32 + 0.5, y as f32 + 0.5);
            let Some(hit) = closest(&scene, &ray, f32::INFINITY) else {
                continue;
            };
            let Prim::Triangle { index, .. } = hit.prim else {
                panic!()
            };
            let v = film.pixel(x, y);
            let bits = [v[0].to_bits(), v[1].to_bits(), v[2].to_bits()];
            pixels += 1;
            let first = *by_face.entry(index).or_insert(bits);
            assert_eq!(first, bits, "face {index} is not constant at ({x},{y})");
        }
    }
    eprintln!(
        "{pixels} pixels on {} faces, each face one value",
        by_face.len()
    );
    assert!(by_face.len() > 20);
}

/// GL's per-vertex lighting in f64: e + a·Lag + Σ spot·att·(a·La + max(n·l,0)·d·Ld + (n·l>0)·s·Ls·(n·h)^α).
fn gl_vertex(
    p: DVec3,
    n: DVec3,
    eye: DVec3,
    lights: &[(DVec3, [f64; 3])],
) -> [(DVec3, DVec3, DVec3); 2] {
    let (ka, kd, ks, shin) = (
        DVec3::new(0.3, 0.2, 0.1),
        DVec3::new(0.7, 0.5, 0.3),
        DVec3::splat(0.6),
        20.0,
    );
    let v = (eye - p).normalize();
    let mut out = [(DVec3::ZERO, DVec3::ZERO, DVec3::ZERO); 2];
    for (i, &(pos, att)) in lights.iter().enumerate() {
        let d = (pos - p).length();
        let l = (pos - p) / d;
        let k = 1.0 / (att[0] + att[1] * d + att[2] * d * d);
        let ndl = n.dot(l);
        let diffuse = if ndl > 0.0 { kd * ndl * k } else { DVec3::ZERO };
        let spec = if ndl > 0.0 {
            ks * n.dot((l + v).normalize()).max(0.0).powf(shin) * k
        } else {
            DVec3::ZERO
        };
        out[i] = (ka * k, diffuse, spec); // (light ambient La = 0: only diffuse and specular are compared)
    }
    out
}

/// Gouraud: the per-vertex values equal OpenGL's equation at the vertices, evaluated in f64, and a
/// pixel is their barycentric blend plus the constant terms.
#[test]
fn gouraud_vertex_colours_match_opengl() {
    let dir = temp_dir("gouraud");
    let lights = r#"
        [[light]]
        kind = "point"
        position = [2, 2, 3]
        attenuation = [1, 0.1, 0.02]
        [[light]]
        kind = "point"
        position = [-3, 1, 1]
        attenuation = [0.5, 0, 0.05]
    "#;
    let scene = mesh_scene(&dir, &TriMesh::uv_sphere(8, 16), "gouraud", lights, "");
    let vs = VertexShading::build(&scene);
    let eye = DVec3::new(0.0, 0.5, 4.0);
    let l = [
        (DVec3::new(2.0, 2.0, 3.0), [1.0, 0.1, 0.02]),
        (DVec3::new(-3.0, 1.0, 1.0), [0.5, 0.0, 0.05]),
    ];
    let mut worst = 0.0f64;
    let mut count = 0;
    for (p, n, terms) in vs.slots() {
        let want = gl_vertex(p.as_dvec3(), n.as_dvec3(), eye, &l);
        for (t, w) in terms.iter().zip(want) {
            for (got, want) in [(t.diffuse, w.1), (t.specular, w.2)] {
                let err = (got.as_dvec3() - want).abs().max_element()
                    / want.abs().max_element().max(1e-3);
                worst = worst.max(err);
            }
        }
        count += 1;
    }
    eprintln!(
        "{count} Gouraud vertices; largest relative error against f64 GL lighting {worst:.2e}"
    );
    assert!(count >= 9 * 17 - 2 * 17, "every vertex was evaluated");
    assert!(worst < 1e-5, "vertex colours differ from GL's: {worst}");
    // A pixel is the blend of its triangle's vertex values plus e + a·Lag.
    let film = render_opts(&scene, &[], None);
    let (x, y) = (48, 40);
    let ray = scene.camera().ray(x as f32 + 0.5, y as f32 + 0.5);
    let hit = closest(&scene, &ray, f32::INFINITY).unwrap();
    let Prim::Triangle { index, b } = hit.prim else {
        panic!()
    };
    let mut want = Vec3A::new(0.3, 0.2, 0.1) * 0.1;
    for i in 0..2 {
        let t = vs.terms(index, b, 0, i);
        want += t.ambient + t.diffuse + t.specular;
    }
    assert!(
        (film.rgb(x, y) - want).abs().max_element() < 1e-6,
        "{} vs {want}",
        film.rgb(x, y)
    );
}

/// Phong shading converges to what Gouraud shading approximates: the RMSE between the two falls as
/// the sphere is tessellated more finely.
#[test]
fn phong_minus_gouraud_falls_with_tessellation() {
    let dir = temp_dir("pg");
    let mut last = f64::INFINITY;
    for (stacks, slices) in [(6, 12), (12, 24), (24, 48), (48, 96)] {
        let mesh = TriMesh::uv_sphere(stacks, slices);
        let g = render_opts(
            &mesh_scene(&dir, &mesh, "gouraud", POINT_LIGHT, ""),
            &[],
            None,
        );
        let p = render_opts(
            &mesh_scene(&dir, &mesh, "phong", POINT_LIGHT, ""),
            &[],
            None,
        );
        let (mut sum, mut n) = (0.0f64, 0);
        for (a, b) in g.rgba.iter().zip(&p.rgba) {
            if a[3] == 1.0 && b[3] == 1.0 {
                for c in 0..3 {
                    sum += ((a[c] - b[c]) as f64).powi(2);
                }
                n += 3;
            }
        }
        let rmse = (sum / n as f64).sqrt();
        eprintln!("{stacks}x{slices}: RMSE(Phong − Gouraud) = {rmse:.5}");
        assert!(rmse < last, "RMSE did not fall: {rmse} after {last}");
        last = rmse;
    }
    assert!(last < 0.01);
}

/// A sphere above a plane, light straight down, orthographic camera at 45°: the self-shadowed part
/// of the sphere (its lower hemisphere) and the cast shadow on the plane (a disc of the sphere's
/// radius) have closed-form projected areas: πr²/2·(1 − 1/√2) and πr²·cos 45°.
#[test]
fn self_and_cast_shadow_areas_match_closed_forms() {
    let toml = r#"
        [image]
        width = 400
        height = 400
        [camera]
        eye = [0, 10, 10]
        look_at = [0, 0, 0]
        projection = "orthographic"
        height = 8
        [[light]]
        kind = "directional"
        direction = [0, -1, 0]
        [[object]]
        kind = "plane"
        point = [0, 0, 0]
        normal = [0, 1, 0]
        [[object]]
        kind = "sphere"
        center = [0, 3, 0]
        radius = 1
    "#;
    let scene = compile(toml);
    let film = render_opts(&scene, &["light0.shadow", "light0.occluder"], None);
    let class = film.layer("light0.shadow").unwrap();
    let occluder = film.layer("light0.occluder").unwrap();
    let px_area = (8.0f64 / 400.0).powi(2);
    let count = |c: f32| class.iter().filter(|&&v| v == c).count() as f64;
    let pi = std::f64::consts::PI;
    let self_want = pi / 2.0 * (1.0 - std::f64::consts::FRAC_1_SQRT_2) / px_area;
    let cast_want = pi * std::f64::consts::FRAC_1_SQRT_2 / px_area;
    let (self_got, cast_got) = (count(1.0), count(2.0));
    eprintln!(
        "self: {self_got} px (closed form {self_want:.1}); cast: {cast_got} px (closed form {cast_want:.1})"
    );
    assert!((self_got - self_want).abs() < 0.02 * self_want);
    assert!((cast_got - cast_want).abs() < 0.02 * cast_want);
    // Every cast pixel names the sphere (object 1) as its occluder; others say −1.
    for (c, o) in class.iter().zip(occluder) {
        assert_eq!(*o, if *c == 2.0 { 1.0 } else { -1.0 });
    }
}

/// A smooth low-poly sphere lit from the side can never cast a shadow on itself. The naive shadow ray
/// (started behind its own facet in the terminator band) reports cast pixels; phongrt reports none.
#[test]
fn lone_convex_mesh_casts_no_shadow_on_itself() {
    let dir = temp_dir("terminator");
    let side = r#"
        [[light]]
        kind = "directional"
        direction = [-1, 0, -0.1]
    "#;
    let mut scene = mesh_scene(&dir, &TriMesh::uv_sphere(8, 16), "phong", side, "");
    let cast = |scene: &Scene| {
        let film = render_opts(scene, &["light0.shadow"], None);
        film.layer("light0.shadow")
            .unwrap()
            .iter()
            .filter(|&&c| c == 2.0)
            .count()
    };
    let fixed = cast(&scene);
    scene.set_terminator_fix(false);
    let naive = cast(&scene);
    eprintln!(
        "8x16 smooth sphere lit from the side: {fixed} cast-shadow pixels (naive shadow rays: {naive})"
    );
    assert_eq!(fixed, 0);
    assert!(naive > 20, "the naive variant should show the faceted band");
}

/// A shadowed pixel of a Gouraud face loses exactly the blocked light's share: with two lights, a
/// point in light 0's cast shadow keeps light 1 and only light 0's ambient term (0 here).
#[test]
fn gouraud_cast_shadow_removes_one_lights_share() {
    let dir = temp_dir("gouraud-shadow");
    // A coarse floor quad (2 triangles) as the Gouraud mesh, a sphere above it.
    let floor = TriMesh::plain(
        vec![
            Vec3A::new(-3.0, 0.0, -3.0),
            Vec3A::new(3.0, 0.0, -3.0),
            Vec3A::new(3.0, 0.0, 3.0),
            Vec3A::new(-3.0, 0.0, 3.0),
        ],
        vec![Vec3A::Y; 4],
        vec![[0, 2, 1], [0, 3, 2]],
    );
    let lights = r#"
        [[light]]
        kind = "directional"
        direction = [-1, -1, 0]
        [[light]]
        kind = "directional"
        direction = [0, -1, 0]
        diffuse = [0.5, 0.5, 0.5]
    "#;
    let sphere = "[[object]]\nkind = \"sphere\"\ncenter = [0, 1.5, 0]\nradius = 0.5\n";
    // Seen from above, orthographic: the floor fills the view.
    let camera = r#"
        eye = [0, 8, 0.001]
        look_at = [0, 0, 0]
        up = [0, 0, -1]
        projection = "orthographic"
        height = 6
    "#;
    let scene = mesh_scene_seen_by(&dir, &floor, "gouraud", camera, lights, sphere);
    let film = render_opts(
        &scene,
        &[
            "emission",
            "ambient",
            "light0",
            "light1",
            "light0.shadow",
            "light1.shadow",
        ],
        None,
    );
    let (c0, c1) = (
        film.layer("light0.shadow").unwrap(),
        film.layer("light1.shadow").unwrap(),
    );
    let l0 = film.layer("light0.R").unwrap();
    let l1 = film.layer("light1.R").unwrap();
    let amb = film.layer("ambient.R").unwrap();
    let mut checked = 0;
    for i in 0..c0.len() {
        let beauty = film.rgba[i][0];
        if c0[i] == 2.0 && c1[i] == 0.0 {
            assert_eq!(l0[i], 0.0, "light 0 gives nothing in its cast shadow");
            assert!(l1[i] > 0.1);
            assert!((beauty - (amb[i] + l1[i])).abs() < 1e-6);
            checked += 1;
        }
    }
    eprintln!("{checked} floor pixels in light 0's shadow and light 1's light");
    assert!(checked > 50);
}

/// The radiance layers add up to the beauty image, with fog, several samples and a background.
#[test]
fn layers_add_up_to_the_beauty_image() {
    for mode in ["linear", "exp", "exp2"] {
        let fog_keys = if mode == "linear" {
            "start = 2\n            end = 12"
        } else {
            "density = 0.12"
        };
        let toml = format!(
            r#"
            [image]
            width = 64
            height = 48
            samples = 4
            background = [0.05, 0.1, 0.2]
            [camera]
            eye = [0, 2, 6]
            look_at = [0, 0.5, 0]
            fov_y = 45
            [fog]
            mode = "{mode}"
            color = [0.5, 0.5, 0.6]
            {fog_keys}
            background = true
            [[light]]
            kind = "point"
            position = [2, 4, 3]
            ambient = [0.1, 0.05, 0]
            [[material]]
            name = "shiny"
            emission = [0.02, 0, 0.03]
            specular = [0.8, 0.8, 0.8]
            shininess = 30
            [[object]]
            kind = "sphere"
            center = [0, 1, 0]
            radius = 1
            material = "shiny"
            [[object]]
            kind = "plane"
            point = [0, 0, 0]
            normal = [0, 1, 0]
            "#
        );
        let scene = compile(&toml);
        let film = render_opts(
            &scene,
            &["emission", "ambient", "diffuse", "specular", "fog"],
            None,
        );
        assert_all_finite(&film);
        let names = ["emission", "ambient", "diffuse", "specular", "fog"];
        let mut worst = 0.0f32;
        for (i, px) in film.rgba.iter().enumerate() {
            for (c, ch) in ["R", "G", "B"].iter().enumerate() {
                let sum: f32 = names
                    .iter()
                    .map(|n| film.layer(&format!("{n}.{ch}")).unwrap()[i])
                    .sum();
                let err = (sum - px[c]).abs() / px[c].abs().max(1e-3);
                worst = worst.max(err);
            }
        }
        eprintln!(
            "fog {mode}: largest relative difference between layer sum and beauty {worst:.1e}"
        );
        assert!(worst < 1e-5);
    }
}

/// Layer names follow the EXR layer.channel convention, exactly as documented.
#[test]
fn layer_channel_names() {
    let scene = compile(
        "[image]\nwidth = 4\nheight = 4\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 30\n\
         [[light]]\nkind = \"headlight\"\n[[light]]\nkind = \"headlight\"\n",
    );
    let all = [
        "emission",
        "ambient",
        "diffuse",
        "specular",
        "fog",
        "normal",
        "depth",
        "position",
        "light1",
        "light1.shadow",
        "light1.visibility",
        "light1.occluder",
    ];
    let film = render_opts(&scene, &all, None);
    let names: Vec<&str> = film.layers().iter().map(|(n, _)| n.as_str()).collect();
    let want = [
        "emission.R",
        "emission.G",
        "emission.B",
        "ambient.R",
        "ambient.G",
        "ambient.B",
        "diffuse.R",
        "diffuse.G",
        "diffuse.B",
        "specular.R",
        "specular.G",
        "specular.B",
        "fog.R",
        "fog.G",
        "fog.B",
        "normal.X",
        "normal.Y",
        "normal.Z",
        "depth.Z",
        "position.X",
        "position.Y",
        "position.Z",
        "light1.R",
        "light1.G",
        "light1.B",
        "light1.shadow",
        "light1.visibility",
        "light1.occluder",
    ];
    assert_eq!(names, want);
    // Nothing is allocated that was not asked for.
    assert!(render_opts(&scene, &[], None).layers().is_empty());
    assert!(Aov::parse("light2", 2).is_err());
    assert!(Aov::parse("light01", 2).is_err());
    assert!(Aov::parse("light0.colour", 2).is_err());
}

/// Fog: a plane seen straight down from height z gets f·C + (1 − f)·fog with GL's three formulas.
#[test]
fn fog_formulas() {
    let z = 5.0f32;
    for (mode, f) in [
        ("linear", (10.0 - z) / (10.0 - 1.0)),
        ("exp", (-0.2f32 * z).exp()),
        ("exp2", (-(0.2f32 * z).powi(2)).exp()),
    ] {
        let keys = if mode == "linear" {
            "start = 1\nend = 10"
        } else {
            "density = 0.2"
        };
        let toml = format!(
            "[image]\nwidth = 8\nheight = 8\n[camera]\neye = [0, {z}, 0]\nlook_at = [0, 0, 0]\nup = [0, 0, -1]\n\
             projection = \"orthographic\"\nheight = 2\n[lighting]\nglobal_ambient = [1, 1, 1]\n\
             [fog]\nmode = \"{mode}\"\ncolor = [0, 0.5, 1]\n{keys}\n\
             [[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\n"
        );
        let film = render_opts(&compile(&toml), &[], None);
        let c = 0.2f32; // ka · Lag
        let want = Vec3A::new(c * f, c * f + 0.5 * (1.0 - f), c * f + (1.0 - f));
        assert!(
            (film.rgb(3, 3) - want).abs().max_element() < 1e-6,
            "{mode}: {} vs {want}",
            film.rgb(3, 3)
        );
    }
}

/// The illustration paints each class in its colour, modulated by the facing ratio.
#[test]
fn shadow_illustration_colours() {
    let toml = r#"
        [image]
        width = 64
        height = 64
        [camera]
        eye = [0, 10, 0.001]
        look_at = [0, 0, 0]
        up = [0, 0, -1]
        projection = "orthographic"
        height = 8
        [[light]]
        kind = "directional"
        direction = [-1, -1, 0]
        [[object]]
        kind = "plane"
        point = [0, 0, 0]
        normal = [0, 1, 0]
        [[object]]
        kind = "sphere"
        center = [2, 3, 2]
        radius = 1
    "#;
    let scene = compile(toml);
    let film = render_opts(
        &scene,
        &["light0.shadow"],
        Some(Illustrate { light: Some(0) }),
    );
    let class = film.layer("light0.shadow").unwrap();
    let colours = phongrt::shadows::ILLUSTRATION_COLOURS;
    let mut seen = [0; 4];
    for (i, px) in film.rgba.iter().enumerate() {
        if px[3] == 0.0 {
            continue;
        }
        let c = class[i] as usize;
        seen[c] += 1;
        let want = Vec3A::from(colours[c]);
        let got = Vec3A::new(px[0], px[1], px[2]);
        let k = got.x / want.x;
        assert!((0.55 - 1e-6..=1.0 + 1e-6).contains(&k), "modulation {k}");
        assert!(
            (got - want * k).abs().max_element() < 1e-5,
            "pixel {i}: {got} is not class {c}'s colour"
        );
    }
    eprintln!("illustration pixels by class (lit, self, cast, none): {seen:?}");
    assert!(seen[0] > 0 && seen[1] > 0 && seen[2] > 0);
}
