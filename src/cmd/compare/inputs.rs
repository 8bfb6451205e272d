//! The two images `phongrt compare` reads: the reference (a phongrt EXR with its layers, or a scene
//! rendered here with the layers the comparison needs) and the test image (an EXR layer, or a PNG or
//! JPEG decoded from sRGB or taken as linear), plus the optional mask.

use std::path::{Path, PathBuf};

use crate::aov::Aov;
use crate::description::Overrides;
use crate::error::{Error, Result};
use crate::film;
use crate::render::{Hooks, Region, RenderOptions, render_region};
use crate::scene::Scene;

pub type Rgb = [f32; 3];

/// One light's layers in the reference.
#[derive(Clone, Debug)]
pub struct RefLight {
    pub index: u32,
    /// `light<i>`: the contribution as rendered (fogged).
    pub rendered: Vec<Rgb>,
    /// `light<i>.unshadowed`: as if nothing blocked it.
    pub unshadowed: Vec<Rgb>,
    /// `light<i>.ambient`: what it gives where blocked.
    pub ambient: Vec<Rgb>,
    /// `light<i>.shadow`: 0 lit, 1 self, 2 cast, 3 none.
    pub class: Vec<u8>,
}

/// The reference image and what it knows.
#[derive(Clone, Debug)]
pub struct Reference {
    pub path: PathBuf,
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<Rgb>,
    /// `object.id`, when present.
    pub object: Option<Vec<f32>>,
    /// The lights with all four layers, in index order.
    pub lights: Vec<RefLight>,
    /// Lights that have some but not all of the four layers (named in the report).
    pub incomplete_lights: Vec<u32>,
}

/// The layers a scene reference is rendered with: the object index and, per light, the four layers
/// the shadow breakdown reads.
pub fn layers_for(lights: usize) -> Vec<Aov> {
    let mut v = vec![Aov::Object];
    for i in 0..lights as u32 {
        v.extend([
            Aov::Light(i),
            Aov::LightUnshadowed(i),
            Aov::LightAmbient(i),
            Aov::LightShadow(i),
        ]);
    }
    v
}

fn is_exr(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"))
}

fn is_scene(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
}

/// Reads or renders the reference. `overrides` apply to a scene only.
pub fn reference(path: &Path, overrides: &Overrides, threads: Option<usize>) -> Result<Reference> {
    if is_scene(path) {
        return render_reference(path, overrides, threads);
    }
    if !overrides.is_empty() {
        return Err(Error::Usage(format!(
            "--size, --samples and --set apply to a scene reference (.toml), not to {}",
            path.display()
        )));
    }
    if !is_exr(path) {
        return Err(Error::input(
            path,
            "the reference must be a phongrt EXR (.exr) or a scene (.toml)",
        ));
    }
    let exr = film::read_exr(path)?;
    let get = |name: &str| exr.channel(name).map(<[f32]>::to_vec);
    let rgb = rgb_planes(&exr, "", path)?;
    check_finite(path, "reference", &rgb, exr.width)?;
    let mut lights = Vec::new();
    let mut incomplete = Vec::new();
    let mut indices: Vec<u32> = exr
        .channels
        .iter()
        .filter_map(|(n, _)| {
            let rest = n.strip_prefix("light")?;
            let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
            digits.parse().ok()
        })
        .collect();
    indices.sort_unstable();
    indices.dedup();
    for i in indices {
        let rgb_of = |layer: &str| rgb_planes(&exr, layer, path).ok();
        let parts = (
            rgb_of(&format!("light{i}")),
            rgb_of(&format!("light{i}.unshadowed")),
            rgb_of(&format!("light{i}.ambient")),
            get(&format!("light{i}.shadow")),
        );
        match parts {
            (Some(rendered), Some(unshadowed), Some(ambient), Some(class)) => {
                lights.push(RefLight {
                    index: i,
                    rendered,
                    unshadowed,
                    ambient,
                    class: class.iter().map(|&c| c.clamp(0.0, 3.0) as u8).collect(),
                })
            }
            _ => incomplete.push(i),
        }
    }
    Ok(Reference {
        path: path.to_path_buf(),
        width: exr.width,
        height: exr.height,
        rgb,
        object: get("object.id"),
        lights,
        incomplete_lights: incomplete,
    })
}

fn render_reference(
    path: &Path,
    overrides: &Overrides,
    threads: Option<usize>,
) -> Result<Reference> {
    crate::util::interrupt::install();
    let scene = Scene::load_with(path, overrides)?;
    crate::render::check_threads(threads)?;
    let aovs = layers_for(scene.lights.len());
    let channels: usize = aovs.iter().map(|a| a.channels().len()).sum();
    crate::util::limits::check_memory(
        path,
        &format!(
            "rendering {}x{} with {channels} layer channels",
            scene.image.width, scene.image.height
        ),
        crate::util::limits::image_bytes(scene.image.width, scene.image.height, channels, false),
    )?;
    let opts = RenderOptions {
        threads,
        progress: false,
        aovs,
        illustrate: None,
    };
    let full = Region::full(scene.image.width, scene.image.height);
    let hooks = Hooks {
        cancel: Some(&crate::util::interrupt::CANCEL),
        on_row: None,
    };
    let (film, _) = render_region(&scene, &opts, full, hooks)
        .map_err(|e| Error::Usage(format!("cannot start worker threads: {e}")))?
        .ok_or_else(|| Error::Interrupted("interrupted: nothing was written".into()))?;
    let (w, h) = (film.width as usize, film.height as usize);
    let plane = |name: &str| film.layer(name).expect("rendered layer").to_vec();
    let rgb3 = |layer: &str| -> Vec<Rgb> {
        let [r, g, b] = ["R", "G", "B"].map(|c| plane(&format!("{layer}.{c}")));
        (0..w * h).map(|i| [r[i], g[i], b[i]]).collect()
    };
    let rgb: Vec<Rgb> = film.rgba.iter().map(|p| [p[0], p[1], p[2]]).collect();
    check_finite(path, "reference", &rgb, w)?;
    let lights = (0..scene.lights.len() as u32)
        .map(|i| RefLight {
            index: i,
            rendered: rgb3(&format!("light{i}")),
            unshadowed: rgb3(&format!("light{i}.unshadowed")),
            ambient: rgb3(&format!("light{i}.ambient")),
            class: plane(&format!("light{i}.shadow"))
                .iter()
                .map(|&c| c as u8)
                .collect(),
        })
        .collect();
    Ok(Reference {
        path: path.to_path_buf(),
        width: w,
        height: h,
        rgb,
        object: Some(plane("object.id")),
        lights,
        incomplete_lights: Vec::new(),
    })
}

/// `LAYER.R/G/B` (or `R`, `G`, `B` for the empty layer name) as pixels.
fn rgb_planes(exr: &film::ExrData, layer: &str, path: &Path) -> Result<Vec<Rgb>> {
    let name = |c: &str| {
        if layer.is_empty() {
            c.to_string()
        } else {
            format!("{layer}.{c}")
        }
    };
    let mut planes = Vec::new();
    for c in ["R", "G", "B"] {
        match exr.channel(&name(c)) {
            Some(p) => planes.push(p),
            None => {
                let what = if layer.is_empty() {
                    "R, G, B".to_string()
                } else {
                    format!("layer `{layer}` ({})", name("R/G/B"))
                };
                let mut layers: Vec<&str> = exr
                    .channels
                    .iter()
                    .map(|(n, _)| n.rsplit_once('.').map_or("(beauty)", |(l, _)| l))
                    .collect();
                layers.dedup();
                return Err(Error::input(
                    path,
                    format!(
                        "missing layer: no channel {} for {what}; the file has: {}",
                        name(c),
                        layers.join(", ")
                    ),
                ));
            }
        }
    }
    Ok((0..exr.width * exr.height)
        .map(|i| [planes[0][i], planes[1][i], planes[2][i]])
        .collect())
}

/// Refuses NaN and infinite pixels, naming the first.
fn check_finite(path: &Path, what: &str, px: &[Rgb], width: usize) -> Result<()> {
    let bad: Vec<usize> = px
        .iter()
        .enumerate()
        .filter(|(_, p)| p.iter().any(|v| !v.is_finite()))
        .map(|(i, _)| i)
        .collect();
    if let Some(&i) = bad.first() {
        let v = px[i]
            .iter()
            .find(|v| !v.is_finite())
            .copied()
            .unwrap_or(f32::NAN);
        return Err(Error::input(
            path,
            format!(
                "the {what} image has {} non-finite pixel(s) (NaN or infinite); the first is ({}, {}) = {v}",
                bad.len(),
                i % width,
                i / width
            ),
        ));
    }
    Ok(())
}

/// How the test image's values are read.
#[derive(Clone, Debug)]
pub struct TestSpec {
    pub path: PathBuf,
    /// For an EXR: the layer (`diffuse` reads `diffuse.R/G/B`); empty for R, G, B.
    pub layer: String,
    /// For PNG/JPEG: take code values as linear instead of decoding sRGB.
    pub linear: bool,
    /// Multiply by 2^exposure after decoding.
    pub exposure: f32,
}

/// The test image as linear RGB.
pub fn test_image(spec: &TestSpec) -> Result<(usize, usize, Vec<Rgb>)> {
    let path = &spec.path;
    let (w, h, mut px) = if is_exr(path) {
        if spec.linear {
            return Err(Error::Usage(
                "--linear applies to PNG and JPEG test images; EXR values are linear already"
                    .into(),
            ));
        }
        let exr = film::read_exr(path)?;
        let px = rgb_planes(&exr, &spec.layer, path)?;
        (exr.width, exr.height, px)
    } else {
        if !spec.layer.is_empty() {
            return Err(Error::Usage(format!(
                "--layer {}: layers exist in EXR test images only",
                spec.layer
            )));
        }
        let (w, h, mut px) = film::read_image(path)?;
        if !spec.linear {
            for p in &mut px {
                *p = p.map(srgb_to_linear);
            }
        }
        (w, h, px)
    };
    check_finite(path, "test", &px, w)?;
    if spec.exposure != 0.0 {
        let m = spec.exposure.exp2();
        for p in &mut px {
            *p = p.map(|v| v * m);
        }
    }
    Ok((w, h, px))
}

/// The sRGB transfer function's inverse (IEC 61966-2-1), code value in [0, 1] → linear.
pub fn srgb_to_linear(s: f32) -> f32 {
    if s <= 0.04045 {
        s / 12.92
    } else {
        ((s + 0.055) / 1.055).powf(2.4)
    }
}

/// A mask image: pixels whose grey value (mean of R, G, B code values) is at least one half are
/// compared.
pub fn mask(path: &Path) -> Result<(usize, usize, Vec<bool>)> {
    let (w, h, px) = film::read_image(path)?;
    Ok((
        w,
        h,
        px.iter()
            .map(|p| (p[0] + p[1] + p[2]) / 3.0 >= 0.5)
            .collect(),
    ))
}
