//! Golden pixels for every bundled scene: each scene in scenes/, scenes/lecture/ and scenes/bench/ is
//! rendered at 40×30 with every layer it can have, and a hash of all its values (beauty and layers,
//! with their names) is compared with the committed table tests/golden/hashes.txt. A change that
//! alters any pixel of any bundled scene fails here, naming the scene, and writes the new image and a
//! signed difference against the committed beauty image (tests/golden/<scene>.exr) into
//! target/golden-failures/.
//!
//! After an intended change, regenerate the table and the images with
//! `PHONGRT_GOLDEN_UPDATE=1 cargo test --release --test golden` and commit them.

use phongrt::aov::Aov;
use phongrt::description::SceneFile;
use phongrt::film::{self, Film};
use phongrt::render::{RenderOptions, render};
use phongrt::scene::Scene;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const WIDTH: u32 = 40;
const HEIGHT: u32 = 30;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every bundled scene, as a path relative to the repository root, sorted.
fn bundled_scenes() -> Vec<String> {
    let mut v = Vec::new();
    for dir in ["scenes", "scenes/lecture", "scenes/bench"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                v.push(format!(
                    "{dir}/{}",
                    p.file_name().unwrap().to_string_lossy()
                ));
            }
        }
    }
    v.sort();
    v
}

/// Every layer the scene can have.
fn all_layers(scene: &Scene) -> Vec<Aov> {
    let mut names: Vec<String> = [
        "emission", "ambient", "diffuse", "specular", "fog", "normal", "depth", "position",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for i in 0..scene.lights().len() {
        for suffix in ["", ".shadow", ".visibility", ".occluder"] {
            names.push(format!("light{i}{suffix}"));
        }
    }
    Aov::parse_list(names.iter().map(String::as_str), scene.lights().len()).unwrap()
}

fn render_small(rel: &str) -> Film {
    let mut file = SceneFile::load(&root().join(rel)).unwrap_or_else(|e| panic!("{e}"));
    file.desc.image.width = WIDTH;
    file.desc.image.height = HEIGHT;
    let scene = Scene::compile(&file).unwrap_or_else(|e| panic!("{e}"));
    let opts = RenderOptions {
        threads: Some(2),
        aovs: all_layers(&scene),
        ..Default::default()
    };
    render(&scene, &opts).unwrap().0
}

/// FNV-1a (64 bit) over the size, then every value's bits: beauty RGBA, then each layer's name and
/// values in order.
fn film_hash(film: &Film) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= b as u64;
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    eat(&film.width.to_le_bytes());
    eat(&film.height.to_le_bytes());
    for p in &film.rgba {
        for v in p {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    for (name, values) in film.layers() {
        eat(&(name.len() as u64).to_le_bytes());
        eat(name.as_bytes());
        eat(&(values.len() as u64).to_le_bytes());
        for v in values {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    h
}

fn golden_dir() -> PathBuf {
    root().join("tests/golden")
}

/// The committed beauty image's file name for a scene path (`scenes/lecture/02_ambient.toml` →
/// `lecture__02_ambient.exr`).
fn image_name(rel: &str) -> String {
    let stem = rel.trim_start_matches("scenes/").trim_end_matches(".toml");
    format!("{}.exr", stem.replace('/', "__"))
}

fn beauty_only(film: &Film) -> Film {
    film.beauty()
}

fn read_table() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(golden_dir().join("hashes.txt")).unwrap_or_default();
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (scene, hash) = l
                .split_once(' ')
                .expect("hashes.txt: `scene hash` per line");
            (scene.to_string(), hash.trim().to_string())
        })
        .collect()
}

/// Writes the new render (all layers) and its beauty minus the committed beauty for a failing scene.
fn write_failure(rel: &str, film: &Film) -> PathBuf {
    let out = root().join("target/golden-failures");
    std::fs::create_dir_all(&out).unwrap();
    let name = image_name(rel);
    let header = film::header(Some(Path::new(rel)), None);
    film::write_exr(&out.join(&name), film, &header).unwrap();
    if let Ok(old) = film::read_exr(&golden_dir().join(&name)) {
        let mut diff = Film::new(film.width, film.height);
        let channels = ["R", "G", "B", "A"];
        if old.width == film.width as usize && old.height == film.height as usize {
            for (i, p) in diff.rgba.iter_mut().enumerate() {
                for (c, ch) in channels.iter().enumerate() {
                    let was = old.channel(ch).map_or(0.0, |v| v[i]);
                    p[c] = film.rgba[i][c] - was;
                }
            }
            let diff_name = name.replace(".exr", ".diff.exr");
            film::write_exr(&out.join(diff_name), &diff, &header).unwrap();
        }
    }
    out.join(name)
}

#[test]
fn every_bundled_scene_matches_its_golden_hash() {
    let update = std::env::var_os("PHONGRT_GOLDEN_UPDATE").is_some();
    let table = read_table();
    let mut new_table = String::from(
        "# Golden hashes of every bundled scene (40x30, every layer): tests/golden.rs.\n\
         # Regenerate after an intended change: PHONGRT_GOLDEN_UPDATE=1 cargo test --release --test golden\n",
    );
    let mut failures = Vec::new();
    let scenes = bundled_scenes();
    for rel in &scenes {
        let film = render_small(rel);
        let hash = format!("{:016x}", film_hash(&film));
        new_table.push_str(&format!("{rel} {hash}\n"));
        if update {
            let header = film::header(Some(Path::new(rel)), None);
            film::write_exr(
                &golden_dir().join(image_name(rel)),
                &beauty_only(&film),
                &header,
            )
            .unwrap();
            continue;
        }
        match table.get(rel) {
            Some(want) if *want == hash => {}
            Some(want) => {
                let at = write_failure(rel, &film);
                failures.push(format!(
                    "{rel}: hash {hash}, golden {want}; new image and difference in {}",
                    at.parent().unwrap().display()
                ));
            }
            None => failures.push(format!("{rel}: not in tests/golden/hashes.txt")),
        }
    }
    if update {
        std::fs::create_dir_all(golden_dir()).unwrap();
        std::fs::write(golden_dir().join("hashes.txt"), new_table).unwrap();
        return;
    }
    for stale in table.keys().filter(|k| !scenes.contains(k)) {
        failures.push(format!(
            "{stale}: in tests/golden/hashes.txt but not a bundled scene"
        ));
    }
    assert!(
        failures.is_empty(),
        "{} of {} bundled scenes changed (regenerate after an intended change with \
         PHONGRT_GOLDEN_UPDATE=1 cargo test --release --test golden):\n{}",
        failures.len(),
        scenes.len(),
        failures.join("\n")
    );
}

/// The committed beauty images are the table's renders: each decodes to the size the test renders,
/// and its pixels equal a fresh render's beauty bit for bit (so the difference images written on a
/// failure are against the golden state).
#[test]
fn committed_images_are_the_golden_renders() {
    for rel in [
        "scenes/spot_30.toml",
        "scenes/lecture/01_shadows_cast_self.toml",
    ] {
        let film = render_small(rel);
        let old = film::read_exr(&golden_dir().join(image_name(rel))).unwrap();
        assert_eq!((old.width, old.height), (WIDTH as usize, HEIGHT as usize));
        for (c, ch) in ["R", "G", "B", "A"].iter().enumerate() {
            let v = old.channel(ch).unwrap();
            for (i, p) in film.rgba.iter().enumerate() {
                assert_eq!(v[i].to_bits(), p[c].to_bits(), "{rel} {ch} pixel {i}");
            }
        }
    }
}
