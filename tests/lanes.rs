//! The lanes (lights without a cone at batches of triangle hits, shaded in SIMD lanes) give
//! bit-identical films and layers to the term functions evaluated one hit at a time (the general
//! path) on generated scenes: point, spot, directional and head lights with every attenuation,
//! one-sided and two-sided lighting, fog, shadows on and off, the terminator fix on and off, 1 to 5
//! samples, near and far cameras, Blinn and Phong lobes with constant and Schlick weights, local and
//! infinite viewers, with and without layers.

mod common;

use common::Rng;
use phongrt::description::SceneFile;
use phongrt::film::Film;
use phongrt::integrator::variants::RenderPath;
use phongrt::integrator::{Frame, TileScratch};
use phongrt::render::{RenderOptions, render_with_path};
use phongrt::scene::Scene;
use std::path::Path;

impl Rng {
    /// Uniform in [lo, hi).
    fn f(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn pick<'a>(&mut self, of: &[&'a str]) -> &'a str {
        of[(self.next() % of.len() as u64) as usize]
    }

    fn v3(&mut self, lo: f64, hi: f64) -> String {
        format!(
            "[{}, {}, {}]",
            self.f(lo, hi),
            self.f(lo, hi),
            self.f(lo, hi)
        )
    }
}

/// A scene of meshes only, with random materials (half of them specular), lights, lighting and fog.
fn scene_text(rng: &mut Rng, far: bool) -> String {
    let samples = 1 + rng.next() % 5;
    let eye = if far {
        // More than 8 bounds-sizes away: the primary rays start near the scene.
        format!(
            "[{}, {}, {}]",
            rng.f(-5.0, 5.0),
            rng.f(30.0, 60.0),
            rng.f(150.0, 300.0)
        )
    } else {
        format!(
            "[{}, {}, {}]",
            rng.f(-2.0, 2.0),
            rng.f(1.5, 3.5),
            rng.f(5.0, 7.0)
        )
    };
    let fov = if far { 2.0 } else { rng.f(30.0, 50.0) };
    let mut t = format!(
        "[image]\nwidth = 40\nheight = 30\nsamples = {samples}\nbackground = {}\n\n\
         [camera]\neye = {eye}\nlook_at = [0, 0.6, 0]\nfov_y = {fov}\n\n\
         [lighting]\nglobal_ambient = {}\ntwo_sided = {}\nspecular_model = \"{}\"\n\
         local_viewer = {}\n\n",
        rng.v3(0.0, 0.3),
        rng.v3(0.0, 0.2),
        rng.next().is_multiple_of(2),
        rng.pick(&["blinn", "phong"]),
        rng.next().is_multiple_of(2)
    );
    if rng.next().is_multiple_of(3) {
        let mode = rng.pick(&["linear", "exp", "exp2"]);
        t += &format!("[fog]\nmode = \"{mode}\"\ncolor = {}\n", rng.v3(0.0, 1.0));
        if mode == "linear" {
            t += &format!("start = {}\nend = {}\n", rng.f(0.0, 4.0), rng.f(6.0, 12.0));
        } else {
            t += &format!("density = {}\n", rng.f(0.02, 0.3));
        }
        t += &format!("background = {}\n\n", rng.next().is_multiple_of(2));
    }
    for _ in 0..1 + rng.next() % 3 {
        let kind = rng.pick(&["point", "point", "spot", "directional", "headlight"]);
        t += &format!(
            "[[light]]\nkind = \"{kind}\"\nambient = {}\ndiffuse = {}\nspecular = {}\nshadows = {}\n",
            rng.v3(0.0, 0.2),
            rng.v3(0.3, 1.5),
            rng.v3(0.0, 1.0),
            !rng.next().is_multiple_of(4)
        );
        if kind == "point" || kind == "spot" {
            t += &format!(
                "position = [{}, {}, {}]\n",
                rng.f(-4.0, 4.0),
                rng.f(1.0, 5.0),
                rng.f(-3.0, 4.0)
            );
        }
        if kind == "spot" {
            t += "direction = [0, -1, -0.2]\n";
            // A cutoff of 180 is a point light with a cone axis: lit in lanes too.
            let cutoff = rng.pick(&["180", "40", "70"]);
            t += &format!(
                "spot_cutoff = {cutoff}\nspot_exponent = {}\n",
                rng.f(0.0, 8.0)
            );
        }
        if kind == "directional" {
            t += &format!(
                "direction = [{}, -1, {}]\n",
                rng.f(-1.0, 1.0),
                rng.f(-1.0, 1.0)
            );
        }
        if kind != "directional" {
            let att = rng.pick(&["[1, 0, 0]", "[0, 0, 1]", "[0.5, 0.2, 0.05]", "[0, 1, 0]"]);
            t += &format!("attenuation = {att}\n");
        }
        t += "\n";
    }
    for m in ["a", "b", "floor"] {
        t += &format!(
            "[[material]]\nname = \"{m}\"\nambient = {}\ndiffuse = {}\nspecular = {}\nshininess = {}\n\
             specular_weight = \"{}\"\nemission = {}\n\n",
            rng.v3(0.0, 0.5),
            rng.v3(0.0, 1.0),
            if rng.next().is_multiple_of(2) {
                rng.v3(0.0, 0.8)
            } else {
                "[0, 0, 0]".into()
            },
            rng.f(0.0, 80.0),
            rng.pick(&["constant", "constant", "schlick"]),
            if rng.next().is_multiple_of(4) {
                rng.v3(0.0, 0.2)
            } else {
                "[0, 0, 0]".into()
            }
        );
    }
    t += "[[object]]\nkind = \"mesh\"\nfile = \"meshes/quad.obj\"\nscale = [4, 1, 4]\nmaterial = \"floor\"\n\n";
    t += &format!(
        "[[object]]\nkind = \"mesh\"\nfile = \"meshes/lowpoly_sphere.obj\"\nmaterial = \"a\"\ntranslate = [{}, 1, 0]\n\n",
        rng.f(-1.6, -0.8)
    );
    t += &format!(
        "[[object]]\nkind = \"mesh\"\nfile = \"meshes/lowpoly_torus.obj\"\nmaterial = \"b\"\nrotate = [{}, {}, 0]\ntranslate = [1.2, 1.05, 0]\n",
        rng.f(0.0, 90.0),
        rng.f(0.0, 90.0)
    );
    t
}

/// A film's pixels and layers as bit patterns.
fn bits(film: &Film) -> (Vec<[u32; 4]>, Vec<(String, Vec<u32>)>) {
    (
        film.rgba.iter().map(|p| p.map(f32::to_bits)).collect(),
        film.layers()
            .iter()
            .map(|(n, v)| (n.clone(), v.iter().map(|x| x.to_bits()).collect()))
            .collect(),
    )
}

/// The frame's pixels as bit patterns, rendered in 8×8 tiles.
fn pixels_of(frame: &Frame, scene: &Scene) -> Vec<[u32; 4]> {
    let (w, h) = (scene.image().width, scene.image().height);
    let mut out = vec![[0u32; 4]; (w * h) as usize];
    let mut ts = TileScratch::new(scene.lights().len());
    for y0 in (0..h).step_by(8) {
        for x0 in (0..w).step_by(8) {
            let tile: Vec<(u32, u32)> = (y0..(y0 + 8).min(h))
                .flat_map(|y| (x0..(x0 + 8).min(w)).map(move |x| (x, y)))
                .collect();
            frame.pixels(&tile, &mut ts);
            for (&(x, y), p) in tile.iter().zip(ts.rgba()) {
                out[(y * w + x) as usize] = p.map(f32::to_bits);
            }
        }
    }
    out
}

#[test]
fn lanes_match_the_term_functions_bit_for_bit() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut rng = Rng(0x1ea4_5eed);
    let opts = RenderOptions {
        threads: Some(2),
        ..Default::default()
    };
    let mut lit = 0;
    for case in 0..200 {
        let text = scene_text(&mut rng, case % 8 == 7);
        let file = SceneFile::parse(&dir.join("lean-generated.toml"), text.clone())
            .unwrap_or_else(|e| panic!("{e}\n{text}"));
        let mut scene = Scene::compile(&file).unwrap_or_else(|e| panic!("{e}\n{text}"));
        scene.set_terminator_fix(case % 5 != 4);
        // Every third case with layers: depth, normal and each light's terms, class and occluder.
        let mut opts = opts.clone();
        if case % 3 == 0 {
            let lights = scene.lights().len();
            let mut names = vec!["depth".to_string(), "normal".to_string()];
            for i in 0..lights {
                names.extend(["", ".shadow", ".occluder"].map(|s| format!("light{i}{s}")));
            }
            opts.aovs = names
                .iter()
                .map(|n| phongrt::aov::Aov::parse(n, lights).unwrap())
                .collect();
        }
        let (g, gs) = render_with_path(&scene, &opts, RenderPath::General).unwrap();
        let (s, ss) = render_with_path(&scene, &opts, RenderPath::Specialised).unwrap();
        assert!(
            bits(&g) == bits(&s),
            "case {case}: the lanes differ from the term functions\n{text}"
        );
        if case % 3 == 0 {
            assert!(!g.layers().is_empty(), "case {case}: no layers");
        }
        // Every instruction set of the lanes, tile by tile through `Frame::pixels`.
        for set in Frame::lane_sets() {
            let mut frame = Frame::with_path(&scene, &[], None, RenderPath::Specialised);
            assert!(frame.set_lanes(set));
            assert_eq!(
                pixels_of(&frame, &scene),
                bits(&g).0,
                "case {case}, lanes {set}\n{text}"
            );
        }
        assert_eq!(gs.primary_rays, ss.primary_rays, "case {case}");
        assert_eq!(gs.shadow_rays, ss.shadow_rays, "case {case}");
        lit += g.rgba.iter().filter(|p| p[0] > 0.0 && p[3] > 0.0).count();
    }
    // The scenes are lit, not black frames that would agree trivially.
    assert!(lit > 200 * 200, "only {lit} lit pixels in 200 frames");
}

#[test]
fn lane_sets_are_named() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/bench/bunny-plane.toml");
    let bunny = Scene::compile(&SceneFile::load(&p).unwrap()).unwrap();
    let sets = Frame::lane_sets();
    assert_eq!(sets[0], "base");
    let mut frame = Frame::with_path(&bunny, &[], None, RenderPath::Specialised);
    assert!(!frame.set_lanes("avx1024"));
    for set in sets {
        assert!(frame.set_lanes(set));
    }
}
