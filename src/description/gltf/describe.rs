//! A glTF file as a phongrt description: the TOML that `phongrt describe` prints and that
//! `phongrt render FILE.gltf` compiles (so the two render the same bits). The mapping, field by field,
//! is docs/gltf.md; every formula of it is here.

use glam::{DMat3, DMat4, DVec3, DVec4};
use std::fmt::Write;

use super::{GltfFile, gltf_error};
use crate::error::Result;
use gltf::texture::WrappingMode;

/// The scale from glTF light intensities (candela for point and spot lights, lux for directional
/// ones) to the equation's light colours: with it, GL's diffuse term kd·Ld·max(n·l, 0)·att equals the
/// glTF BRDF's Lambert term (base·(1 − metallic)/π)·E·max(n·l, 0), E = intensity/d² or intensity.
pub const LIGHT_SCALE: f64 = 1.0 / std::f64::consts::PI;

/// GL's largest shininess (`GL_SHININESS` is clamped to [0, 128]).
pub const MAX_SHININESS: f64 = 128.0;

/// The default image height of a glTF scene; the width follows the camera's aspect ratio.
pub const DEFAULT_HEIGHT: u32 = 480;

/// Samples per pixel of a glTF scene (stratified supersampling is the anti-aliasing).
pub const DEFAULT_SAMPLES: u32 = 4;

/// The framing camera's vertical field of view, degrees.
pub const FRAMING_FOV_Y: f64 = 45.0;

/// Options a glTF scene takes before its description is made (`--set gltf.camera=...`).
#[derive(Clone, Debug, Default)]
pub struct Options {
    /// A camera by index (`/cameras/N`), by its or its node's name, or `frame` for the framing camera.
    pub camera: Option<String>,
}

/// A material in the equation's terms, f64 (rounded to f32 when compiled).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Phong {
    pub emission: [f64; 3],
    pub ambient: [f64; 3],
    pub diffuse: [f64; 3],
    pub specular: [f64; 3],
    pub shininess: f64,
}

/// GL shininess from glTF roughness r: the Blinn-Phong exponent whose lobe matches GGX with
/// α = r² near its peak, 2/α² − 2 = 2/r⁴ − 2, clamped to GL's [0, 128].
pub fn shininess_from_roughness(r: f64) -> f64 {
    let r = r.clamp(0.0, 1.0);
    if r == 0.0 {
        return MAX_SHININESS;
    }
    (2.0 / (r * r * r * r) - 2.0).clamp(0.0, MAX_SHININESS)
}

/// The Phong fit of a glTF material (docs/gltf.md, "Materials").
pub fn phong(m: &gltf::Material) -> Phong {
    let strength = m.emissive_strength().unwrap_or(1.0) as f64;
    let emission = m.emissive_factor().map(|e| e as f64 * strength);
    let rgb = |c: [f32; 4]| [c[0] as f64, c[1] as f64, c[2] as f64];
    if m.unlit() {
        // Unlit: the base colour is the colour, whatever the lights.
        let base = rgb(m.pbr_metallic_roughness().base_color_factor());
        return Phong {
            emission: base,
            ambient: [0.0; 3],
            diffuse: [0.0; 3],
            specular: [0.0; 3],
            shininess: 0.0,
        };
    }
    if let Some(sg) = m.pbr_specular_glossiness() {
        // Specular-glossiness is Phong's own split: kd and ks as given.
        let kd = rgb(sg.diffuse_factor());
        let ks = sg.specular_factor().map(f64::from);
        return Phong {
            emission,
            ambient: kd,
            diffuse: kd,
            specular: ks,
            shininess: shininess_from_roughness(1.0 - sg.glossiness_factor() as f64),
        };
    }
    let pbr = m.pbr_metallic_roughness();
    let base = rgb(pbr.base_color_factor());
    let metallic = (pbr.metallic_factor() as f64).clamp(0.0, 1.0);
    let roughness = pbr.roughness_factor() as f64;
    // The dielectric F0: 0.04 (IOR 1.5), times KHR_materials_specular's colour and factor.
    let (spec, spec_colour) = match m.specular() {
        Some(s) => (
            s.specular_factor() as f64,
            s.specular_color_factor().map(f64::from),
        ),
        None => (1.0, [1.0; 3]),
    };
    let mut kd = [0.0; 3];
    let mut ks = [0.0; 3];
    for c in 0..3 {
        let f0 = (0.04 * spec_colour[c]).min(1.0) * spec;
        kd[c] = base[c] * (1.0 - metallic);
        ks[c] = f0 + (base[c] - f0) * metallic;
    }
    Phong {
        emission,
        ambient: kd,
        diffuse: kd,
        specular: ks,
        shininess: shininess_from_roughness(roughness),
    }
}

/// glTF's default material (base colour 1, metallic 1, roughness 1), for primitives without one.
pub fn default_phong() -> Phong {
    Phong {
        emission: [0.0; 3],
        ambient: [0.0; 3],
        diffuse: [0.0; 3],
        specular: [1.0; 3],
        shininess: 0.0,
    }
}

/// The file's materials in index order, then the default material, with unique names: the glTF
/// name where it is unique and not empty, else `material N` (`default` for the last).
pub fn materials(file: &GltfFile) -> Vec<(String, Phong)> {
    let mut names: Vec<String> = Vec::new();
    let all: Vec<gltf::Material> = file.doc.materials().collect();
    let count = |n: &str| all.iter().filter(|m| m.name() == Some(n)).count();
    for (i, m) in all.iter().enumerate() {
        let mut name = match m.name() {
            Some(n) if !n.is_empty() && count(n) == 1 && n != "default" => n.to_string(),
            _ => format!("material {i}"),
        };
        while names.contains(&name) {
            name.push('\'');
        }
        names.push(name);
    }
    let mut default = "default".to_string();
    while names.contains(&default) {
        default.push('\'');
    }
    let mut out: Vec<(String, Phong)> = names.into_iter().zip(all.iter().map(phong)).collect();
    out.push((default, default_phong()));
    out
}

/// A glTF material's textures as a `[[material]]` table takes them: the images (`/images/N`) of
/// its base-colour and emissive textures, and one sampler (the base colour's, else the emissive's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Textures {
    pub diffuse: Option<u32>,
    pub emission: Option<u32>,
    /// `wrapS` and `wrapT` by their glTF names (`REPEAT`, `CLAMP_TO_EDGE`, `MIRRORED_REPEAT`).
    pub wrap_s: &'static str,
    pub wrap_t: &'static str,
    /// `magFilter` NEAREST (else LINEAR: also where the file leaves it to the viewer).
    pub nearest: bool,
}

impl Default for Textures {
    fn default() -> Textures {
        Textures {
            diffuse: None,
            emission: None,
            wrap_s: "REPEAT",
            wrap_t: "REPEAT",
            nearest: false,
        }
    }
}

/// A wrap mode's glTF (and GL) name, as a `[[material]]` table's `wrap_s`/`wrap_t` take it.
pub fn wrap_name(w: WrappingMode) -> &'static str {
    match w {
        WrappingMode::Repeat => "REPEAT",
        WrappingMode::ClampToEdge => "CLAMP_TO_EDGE",
        WrappingMode::MirroredRepeat => "MIRRORED_REPEAT",
    }
}

/// The textures of glTF material `m` (docs/gltf.md, "Textures").
pub fn textures(m: &gltf::Material) -> Textures {
    let base = m
        .pbr_metallic_roughness()
        .base_color_texture()
        .map(|t| t.texture());
    let emissive = m.emissive_texture().map(|t| t.texture());
    let mut out = Textures {
        diffuse: base.as_ref().map(|t| t.source().index() as u32),
        emission: emissive.as_ref().map(|t| t.source().index() as u32),
        ..Textures::default()
    };
    if let Some(t) = base.or(emissive) {
        let s = t.sampler();
        out.wrap_s = wrap_name(s.wrap_s());
        out.wrap_t = wrap_name(s.wrap_t());
        // Without a magFilter the viewer chooses; phongrt takes LINEAR.
        out.nearest = s.mag_filter() == Some(gltf::texture::MagFilter::Nearest);
    }
    out
}

/// [`textures`] of the file's materials in index order, then none for the default material.
pub fn material_textures(file: &GltfFile) -> Vec<Textures> {
    let mut out: Vec<Textures> = file.doc.materials().map(|m| textures(&m)).collect();
    out.push(Textures::default());
    out
}

/// The camera the description uses: where it came from (for the header), the `[camera]` and
/// `[image]` size.
struct ChosenCamera {
    origin: String,
    table: String,
    width: u32,
    height: u32,
}

/// The description of `file` as TOML text, and the camera's provenance.
pub fn describe(file: &GltfFile, opts: &Options) -> Result<(String, String)> {
    let name = file
        .path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let cam = camera(file, opts)?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# The phongrt description of {name} (glTF 2.0, fnv1a64 {:016x}; docs/gltf.md has the mapping).",
        file.hash
    );
    let _ = writeln!(
        s,
        "# `file` keys are relative to this description: keep it beside {name}."
    );
    let _ = writeln!(s, "\n[image]");
    let _ = writeln!(s, "width = {}\nheight = {}", cam.width, cam.height);
    let _ = writeln!(s, "samples = {DEFAULT_SAMPLES}");
    let _ = writeln!(s, "\n[camera]  # {}", cam.origin);
    s.push_str(&cam.table);
    let _ = writeln!(s, "\n[lighting]  # glTF has no ambient light");
    let _ = writeln!(s, "global_ambient = [0.0, 0.0, 0.0]");
    lights(file, &mut s);
    let materials = materials(file);
    let textures = material_textures(file);
    let file_name = name.clone();
    for (i, (name, m)) in materials.iter().enumerate() {
        let from = if i + 1 == materials.len() {
            "glTF's default material".to_string()
        } else {
            format!("/materials/{i}")
        };
        let _ = writeln!(s, "\n[[material]]  # {from}");
        let _ = writeln!(s, "name = {}", quote(name));
        let _ = writeln!(s, "emission = {}", vec3(m.emission));
        let _ = writeln!(s, "ambient = {}", vec3(m.ambient));
        let _ = writeln!(s, "diffuse = {}", vec3(m.diffuse));
        let _ = writeln!(s, "specular = {}", vec3(m.specular));
        let _ = writeln!(s, "shininess = {}", num(m.shininess));
        let t = &textures[i];
        let image = |k: u32| format!("{{ file = {}, image = {k} }}", quote(&file_name));
        if let Some(k) = t.diffuse {
            let _ = writeln!(s, "diffuse_texture = {}", image(k));
        }
        if let Some(k) = t.emission {
            let _ = writeln!(s, "emission_texture = {}", image(k));
        }
        if t.diffuse.is_some() || t.emission.is_some() {
            let filter = if t.nearest { "NEAREST" } else { "LINEAR" };
            let (ws, wt) = (t.wrap_s, t.wrap_t);
            let _ = writeln!(s, "wrap_s = \"{ws}\"\nwrap_t = \"{wt}\"");
            let _ = writeln!(s, "filter = \"{filter}\"");
        }
    }
    let nodes: Vec<gltf::Node> = file.doc.nodes().collect();
    for placed in &file.nodes {
        let Some(mesh) = nodes[placed.node].mesh() else {
            continue;
        };
        for (p, prim) in file.meshes[mesh.index()].iter().enumerate() {
            let Some(prim) = prim else { continue };
            let material = prim.material.unwrap_or(materials.len() - 1);
            let _ = writeln!(
                s,
                "\n[[object]]  # /nodes/{}{} mesh {}{} primitive {p}",
                placed.node,
                named(nodes[placed.node].name()),
                mesh.index(),
                named(mesh.name())
            );
            let _ = writeln!(s, "kind = \"gltf\"");
            let _ = writeln!(s, "file = {}", quote(&name));
            let _ = writeln!(s, "mesh = {}\nprimitive = {p}", mesh.index());
            let _ = writeln!(s, "matrix = {}", matrix(placed.world));
            let _ = writeln!(s, "material = {}", quote(&materials[material].0));
        }
    }
    Ok((s, cam.origin))
}

fn named(n: Option<&str>) -> String {
    match n {
        Some(n) if !n.is_empty() => format!(" '{n}'"),
        _ => String::new(),
    }
}

/// A TOML basic string.
fn quote(s: &str) -> String {
    toml::Value::String(s.to_string()).to_string()
}

/// f64 as TOML: Rust's shortest representation that reads back to the same bits.
fn num(x: f64) -> String {
    let x = if x == 0.0 { 0.0 } else { x };
    format!("{x:?}")
}

fn vec3(v: [f64; 3]) -> String {
    format!("[{}, {}, {}]", num(v[0]), num(v[1]), num(v[2]))
}

/// A 4×4 matrix as its 16 numbers in column-major order (glTF's and OpenGL's).
fn matrix(m: DMat4) -> String {
    let parts: Vec<String> = m.to_cols_array().iter().map(|&x| num(x)).collect();
    format!("[{}]", parts.join(", "))
}

/// The node's origin, its −Z and its +Y in world coordinates (the last two unit), as a camera or a
/// light is placed (glTF: cameras and lights look down their node's −Z, +Y up).
pub fn node_frame(world: DMat4) -> (DVec3, DVec3, DVec3) {
    let eye = (world * DVec4::W).truncate();
    let m3 = DMat3::from_mat4(world);
    let forward = (m3 * DVec3::NEG_Z).normalize_or_zero();
    let up = (m3 * DVec3::Y).normalize_or_zero();
    (eye, forward, up)
}

fn camera(file: &GltfFile, opts: &Options) -> Result<ChosenCamera> {
    let nodes: Vec<gltf::Node> = file.doc.nodes().collect();
    let placed: Vec<(&super::Placed, gltf::Camera)> = file
        .nodes
        .iter()
        .filter_map(|p| nodes[p.node].camera().map(|c| (p, c)))
        .collect();
    let want = opts
        .camera
        .as_deref()
        .map(|s| s.trim().trim_matches('"').to_string());
    let chosen = match want.as_deref() {
        Some("frame") => None,
        None => placed.first(),
        Some(w) => {
            let found = placed.iter().find(|(p, c)| match w.parse::<usize>() {
                Ok(i) => c.index() == i,
                Err(_) => c.name() == Some(w) || nodes[p.node].name() == Some(w),
            });
            if found.is_none() {
                let have: Vec<String> = placed
                    .iter()
                    .map(|(p, c)| {
                        format!(
                            "{}{} on node {}{}",
                            c.index(),
                            named(c.name()),
                            p.node,
                            named(nodes[p.node].name())
                        )
                    })
                    .collect();
                return Err(gltf_error(
                    &file.path,
                    "/cameras",
                    format!(
                        "gltf.camera={w}: no camera of the default scene has that index or name (cameras: {}; or `frame`)",
                        if have.is_empty() {
                            "none".to_string()
                        } else {
                            have.join(", ")
                        }
                    ),
                ));
            }
            found
        }
    };
    let Some((p, cam)) = chosen else {
        return Ok(framing_camera(file));
    };
    let (eye, forward, up) = node_frame(p.world);
    let ptr = format!("/cameras/{}", cam.index());
    if forward == DVec3::ZERO || up == DVec3::ZERO {
        return Err(gltf_error(
            &file.path,
            &format!("/nodes/{}", p.node),
            "the camera's node matrix is singular".into(),
        ));
    }
    let origin = format!(
        "/cameras/{}{} on /nodes/{}{}",
        cam.index(),
        named(cam.name()),
        p.node,
        named(nodes[p.node].name())
    );
    let mut t = String::new();
    let _ = writeln!(t, "eye = {}", vec3(eye.to_array()));
    let _ = writeln!(t, "look_at = {}", vec3((eye + forward).to_array()));
    let _ = writeln!(t, "up = {}", vec3(up.to_array()));
    let (aspect, table_end) = match cam.projection() {
        gltf::camera::Projection::Perspective(pp) => {
            let fov = (pp.yfov() as f64).to_degrees();
            if !(fov > 0.0 && fov < 180.0) {
                return Err(gltf_error(
                    &file.path,
                    &format!("{ptr}/perspective/yfov"),
                    format!("yfov must be in (0, π), got {}", pp.yfov()),
                ));
            }
            (
                pp.aspect_ratio().map(|a| a as f64),
                format!("fov_y = {}\n", num(fov)),
            )
        }
        gltf::camera::Projection::Orthographic(o) => {
            let (xmag, ymag) = (o.xmag() as f64, o.ymag() as f64);
            if !(ymag > 0.0) {
                return Err(gltf_error(
                    &file.path,
                    &format!("{ptr}/orthographic/ymag"),
                    format!("ymag must be > 0, got {ymag}"),
                ));
            }
            (
                (xmag > 0.0).then_some(xmag / ymag),
                format!(
                    "projection = \"orthographic\"\nheight = {}\n",
                    num(2.0 * ymag)
                ),
            )
        }
    };
    t.push_str(&table_end);
    let (width, height) = match aspect {
        Some(a) if a > 0.0 && a.is_finite() => (
            ((DEFAULT_HEIGHT as f64 * a).round() as u32).clamp(1, 16384),
            DEFAULT_HEIGHT,
        ),
        _ => (640, DEFAULT_HEIGHT),
    };
    Ok(ChosenCamera {
        origin,
        table: t,
        width,
        height,
    })
}

/// The framing camera: looking down −Z at the centre c of the placed geometry's bounds from
/// c + (0, 0, r / sin(fov_y / 2)), r the bounds' half diagonal, so their bounding sphere fits the
/// view's height; fov_y = 45°.
fn framing_camera(file: &GltfFile) -> ChosenCamera {
    let (c, r) = match file.bounds() {
        Some((lo, hi)) => ((lo + hi) * 0.5, ((hi - lo).length() * 0.5).max(1e-6)),
        None => (DVec3::ZERO, 1.0),
    };
    let d = r / (FRAMING_FOV_Y.to_radians() * 0.5).sin();
    let eye = c + DVec3::new(0.0, 0.0, d);
    let mut t = String::new();
    let _ = writeln!(t, "eye = {}", vec3(eye.to_array()));
    let _ = writeln!(t, "look_at = {}", vec3(c.to_array()));
    let _ = writeln!(t, "up = [0.0, 1.0, 0.0]");
    let _ = writeln!(t, "fov_y = {}", num(FRAMING_FOV_Y));
    ChosenCamera {
        origin: "the framing camera (the file has no camera, or gltf.camera=frame)".into(),
        table: t,
        width: 640,
        height: DEFAULT_HEIGHT,
    }
}

/// The `KHR_lights_punctual` lights of the default scene as `[[light]]` tables; one headlight when
/// there are none.
fn lights(file: &GltfFile, s: &mut String) {
    use gltf::khr_lights_punctual::Kind;
    let nodes: Vec<gltf::Node> = file.doc.nodes().collect();
    let mut any = false;
    for p in &file.nodes {
        let Some(light) = nodes[p.node].light() else {
            continue;
        };
        any = true;
        let (position, direction, _) = node_frame(p.world);
        let colour = light
            .color()
            .map(|c| c as f64 * light.intensity() as f64 * LIGHT_SCALE);
        let _ = writeln!(
            s,
            "\n[[light]]  # KHR_lights_punctual light {}{} on /nodes/{}{}",
            light.index(),
            named(light.name()),
            p.node,
            named(nodes[p.node].name())
        );
        match light.kind() {
            Kind::Directional => {
                let _ = writeln!(s, "kind = \"directional\"");
                let _ = writeln!(s, "direction = {}", vec3(direction.to_array()));
            }
            Kind::Point => {
                let _ = writeln!(s, "kind = \"point\"");
                let _ = writeln!(s, "position = {}", vec3(position.to_array()));
            }
            Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                let _ = writeln!(s, "kind = \"spot\"");
                let _ = writeln!(s, "position = {}", vec3(position.to_array()));
                let _ = writeln!(s, "direction = {}", vec3(direction.to_array()));
                let _ = writeln!(
                    s,
                    "spot_cutoff = {}",
                    num((outer_cone_angle as f64).to_degrees())
                );
                let _ = writeln!(
                    s,
                    "spot_inner_cutoff = {}",
                    num((inner_cone_angle as f64).to_degrees())
                );
            }
        }
        let _ = writeln!(s, "diffuse = {}\nspecular = {}", vec3(colour), vec3(colour));
        if !matches!(light.kind(), Kind::Directional) {
            let _ = writeln!(s, "attenuation = [0.0, 0.0, 1.0]");
            if let Some(r) = light.range() {
                let _ = writeln!(s, "range = {}", num(r as f64));
            }
        }
    }
    if !any {
        let _ = writeln!(
            s,
            "\n[[light]]  # the file has no KHR_lights_punctual light: a white headlight\nkind = \"headlight\""
        );
    }
}
