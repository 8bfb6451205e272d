//! `Scene::recompile`: a description that differs from the compiled one in anything but its objects
//! shares the compiled scene's BVHs and gives the image a fresh compile gives, bit for bit (layers
//! too); a change to the objects (or to a material name they use) builds anew. Also the render loop's
//! interleaved layers against the film's planes.

use std::path::Path;

use phongrt::aov::Aov;
use phongrt::description::{Overrides, SceneFile};
use phongrt::film::Film;
use phongrt::render::{Hooks, RenderOptions, render, render_interleaved};
use phongrt::scene::Scene;

fn file(path: &str, sets: &[&str]) -> SceneFile {
    let mut ov = Overrides::default();
    ov.size(48, 36);
    for s in sets {
        ov.set(s).unwrap();
    }
    SceneFile::load_with(Path::new(path), &ov).unwrap()
}

fn opts() -> RenderOptions {
    RenderOptions {
        threads: Some(2),
        aovs: Aov::parse_list(["depth,normal,diffuse,light0.shadow,light0.occluder"], 1).unwrap(),
        ..Default::default()
    }
}

fn film(scene: &Scene) -> Film {
    render(scene, &opts()).unwrap().0
}

fn same_bits(a: &Film, b: &Film) -> bool {
    let px = |f: &Film| -> Vec<u32> { f.rgba.iter().flatten().map(|x| x.to_bits()).collect() };
    let layers = |f: &Film| -> Vec<(String, Vec<u32>)> {
        f.layers()
            .iter()
            .map(|(n, v)| (n.clone(), v.iter().map(|x| x.to_bits()).collect()))
            .collect()
    };
    px(a) == px(b) && layers(a) == layers(b)
}

#[test]
fn changes_outside_the_objects_share_the_bvh_and_give_the_fresh_image() {
    let path = "scenes/shadows_cast_self.toml";
    let base = Scene::compile(&file(path, &[])).unwrap();
    let before = film(&base);
    for sets in [
        &["camera.eye=[1, 3, 9]"][..],
        &[
            "light[0].diffuse=[0.2, 0.9, 0.3]",
            "light[0].position=[-3, 6, 2]",
        ],
        &[
            "material[0].diffuse=[0.1, 0.2, 0.9]",
            "material[1].shininess=3",
        ],
        &[
            "lighting.global_ambient=[0.3, 0.1, 0.1]",
            "image.shading=flat",
        ],
        &["image.width=40", "image.height=30", "image.samples=2"],
        &["fog.mode=\"linear\"", "fog.start=2", "fog.end=20"],
    ] {
        let f = file(path, sets);
        assert!(base.same_geometry(&f), "{sets:?}");
        let again = base.recompile(&f).unwrap();
        assert!(base.shares_bvh(&again), "{sets:?}");
        assert_eq!(again.stats().build_time, std::time::Duration::ZERO);
        assert_eq!(again.stats().triangles, base.stats().triangles);
        let fresh = Scene::compile(&f).unwrap();
        assert!(!base.shares_bvh(&fresh));
        let (a, b) = (film(&again), film(&fresh));
        assert!(
            same_bits(&a, &b),
            "{sets:?}: recompiled and fresh images differ"
        );
        assert!(!same_bits(&a, &before), "{sets:?} changed nothing");
    }
}

#[test]
fn changes_to_the_objects_build_anew() {
    let path = "scenes/shadows_cast_self.toml";
    let base = Scene::compile(&file(path, &[])).unwrap();
    for sets in [
        &["object[2].translate=[0.5, 0, 0]"][..],
        &["object[0].material=\"red\""],
        &["material[0].name=\"renamed\""],
    ] {
        let f = file(path, sets);
        assert!(!base.same_geometry(&f), "{sets:?}");
        match (base.recompile(&f), Scene::compile(&f)) {
            (Ok(again), Ok(fresh)) => {
                assert!(!base.shares_bvh(&again), "{sets:?}");
                assert!(same_bits(&film(&again), &film(&fresh)), "{sets:?}");
            }
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string()),
            (a, b) => panic!(
                "{sets:?}: recompile {:?} but compile {:?}",
                a.is_ok(),
                b.is_ok()
            ),
        }
    }
}

#[test]
fn recompile_checks_values_as_compile_does() {
    let base = Scene::compile(&file("scenes/spot_30.toml", &[])).unwrap();
    let bad = file("scenes/spot_30.toml", &["light[0].spot_cutoff=120"]);
    let (a, b) = (base.recompile(&bad), Scene::compile(&bad));
    assert_eq!(
        a.err().map(|e| e.to_string()),
        b.err().map(|e| e.to_string())
    );
}

#[test]
fn interleaved_layers_are_the_film_s_planes() {
    let scene = Scene::compile(&file("scenes/shadows_cast_self.toml", &[])).unwrap();
    let (f, _) = render(&scene, &opts()).unwrap();
    let r = render_interleaved(&scene, &opts(), Hooks::default())
        .unwrap()
        .unwrap();
    assert_eq!(r.layers.channels, f.layers().len());
    assert!(r.film.layers().is_empty());
    assert_eq!(r.film.rgba, f.rgba);
    assert_eq!(r.layers.planes(), f.layers());
    let names: Vec<&str> = r.layers.groups.iter().map(|g| g.0.as_str()).collect();
    assert_eq!(
        names,
        [
            "diffuse",
            "normal",
            "depth",
            "light0.shadow",
            "light0.occluder"
        ]
        .iter()
        .filter(|n| names.contains(n))
        .copied()
        .collect::<Vec<_>>()
    );
    // Each group's channels are its layer's, in the order of the film's planes.
    for (name, first, count) in &r.layers.groups {
        let aov = Aov::parse(name, 1).unwrap();
        assert_eq!(aov.name(), *name);
        assert_eq!(r.layers.names[*first..first + count], aov.channels()[..]);
    }
    assert_eq!(r.layers.groups.iter().map(|g| g.2).sum::<usize>(), 9);
}
