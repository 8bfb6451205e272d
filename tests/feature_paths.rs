//! Specialised variants: the per-pixel code specialised to what a scene uses gives bit-identical images
//! to the general path, on every bundled scene, with and without layers and illustrations.

use phongrt::aov::Aov;
use phongrt::description::SceneFile;
use phongrt::film::Film;
use phongrt::integrator::Frame;
use phongrt::integrator::variants::{Features, RenderPath};
use phongrt::render::{RenderOptions, render_with_path};
use phongrt::scene::Scene;
use phongrt::shadows::Illustrate;
use std::path::{Path, PathBuf};

fn bundled_scenes() -> Vec<PathBuf> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut v: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    assert!(
        v.len() >= 10,
        "expected the bundled scenes in {}",
        root.display()
    );
    v
}

/// A film's pixels and layers as bit patterns.
type FilmBits = (Vec<[u32; 4]>, Vec<(String, Vec<u32>)>);

fn bits(film: &Film) -> FilmBits {
    (
        film.rgba.iter().map(|p| p.map(f32::to_bits)).collect(),
        film.layers()
            .iter()
            .map(|(n, v)| (n.clone(), v.iter().map(|x| x.to_bits()).collect()))
            .collect(),
    )
}

fn both(scene: &Scene, opts: &RenderOptions, what: &str) {
    let (g, gs) = render_with_path(scene, opts, RenderPath::General).unwrap();
    let (s, ss) = render_with_path(scene, opts, RenderPath::Specialised).unwrap();
    assert!(
        bits(&g) == bits(&s),
        "{what}: specialised path differs from the general path"
    );
    assert_eq!(gs.primary_rays, ss.primary_rays, "{what}");
    assert_eq!(gs.shadow_rays, ss.shadow_rays, "{what}");
}

#[test]
fn specialised_path_is_bit_identical_on_bundled_scenes() {
    for path in bundled_scenes() {
        let file = SceneFile::load(&path).unwrap_or_else(|e| panic!("{e}"));
        let scene = Scene::compile(&file).unwrap_or_else(|e| panic!("{e}"));
        let name = path.display().to_string();
        // 1. As bundled (beauty only, the scene's own layers).
        both(
            &scene,
            &RenderOptions {
                threads: Some(2),
                ..Default::default()
            },
            &name,
        );
        // 2. Smaller, with every layer, and as a shadow illustration.
        let mut small = phongrt::description::Overrides::default();
        small.size(96, 72);
        let scene = Scene::load_with(&path, &small).unwrap_or_else(|e| panic!("{e}"));
        let mut aovs: Vec<String> = [
            "emission", "ambient", "diffuse", "specular", "fog", "normal", "depth", "position",
        ]
        .map(String::from)
        .to_vec();
        for i in 0..scene.lights().len() {
            aovs.extend([
                format!("light{i}"),
                format!("light{i}.shadow"),
                format!("light{i}.visibility"),
                format!("light{i}.occluder"),
            ]);
        }
        let aovs = Aov::parse_list(aovs.iter().map(String::as_str), scene.lights().len()).unwrap();
        both(
            &scene,
            &RenderOptions {
                threads: Some(2),
                aovs,
                ..Default::default()
            },
            &format!("{name} with layers"),
        );
        let ill = RenderOptions {
            threads: Some(1),
            illustrate: Some(Illustrate { light: None }),
            ..Default::default()
        };
        both(&scene, &ill, &format!("{name} illustrated"));
    }
}

#[test]
fn feature_set_follows_the_scene() {
    let load = |name: &str| {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenes")
            .join(name);
        Scene::compile(&SceneFile::load(&p).unwrap()).unwrap()
    };
    let opts = RenderOptions::default();
    // Diffuse-only floor with specular spheres: specular on; no fog; no layers; all Phong.
    let s = load("point.toml");
    let f = Frame::with_path(&s, &opts.aovs, opts.illustrate, RenderPath::Specialised).features;
    assert!(
        f.specular && !f.fog && !f.layers && !f.vertex && f.shadows,
        "{f:?}"
    );
    let f = Frame::with_path(&s, &opts.aovs, opts.illustrate, RenderPath::General).features;
    assert_eq!(f, Features::ALL);
    // Fog scenes turn fog on; flat/Gouraud scenes the vertex tables.
    let s = load("fog_exp.toml");
    assert!(
        Frame::with_path(&s, &opts.aovs, opts.illustrate, RenderPath::Specialised)
            .features
            .fog
    );
    let s = load("shading_flat.toml");
    assert!(
        Frame::with_path(&s, &opts.aovs, opts.illustrate, RenderPath::Specialised)
            .features
            .vertex
    );
    // Asking for a layer turns the bookkeeping on.
    let s = load("point.toml");
    let with_depth = RenderOptions {
        aovs: vec![Aov::Depth],
        ..Default::default()
    };
    assert!(
        Frame::with_path(
            &s,
            &with_depth.aovs,
            with_depth.illustrate,
            RenderPath::Specialised
        )
        .features
        .layers
    );
}
