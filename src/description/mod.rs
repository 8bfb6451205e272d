//! The scene description exactly as the user wrote it: TOML, OpenGL's parameter names and defaults,
//! angles in degrees, paths relative to the scene file.
//!
//! ```toml
//! [image]     width = 320, height = 240, samples = 1, background = [0, 0, 0], output = "out.exr"
//! [camera]    eye = [0, 1, 5], look_at = [0, 0, 0], up = [0, 1, 0], fov_y = 40
//!             # or: projection = "orthographic", height = 4
//! [lighting]  global_ambient = [0.2, 0.2, 0.2], specular_model = "blinn", local_viewer = true, two_sided = true
//! [[light]]   kind = "point", position = [2, 4, 3], diffuse = [1, 1, 1], attenuation = [1, 0, 0]
//! [[material]] name = "red", diffuse = [0.8, 0.1, 0.1], specular = [0.5, 0.5, 0.5], shininess = 32
//! [[object]]  kind = "sphere", center = [0, 0, 0], radius = 1, material = "red"
//! ```
//!
//! Unknown keys are errors. Every number must be finite. Range checks that need more than one value
//! (a cutoff on a spot, a radius on a sphere) happen in [`crate::scene::Scene::compile`] (`scene_compile.rs`), which reports
//! the file, the line of the table and the key.

pub mod diagnostics;
pub mod gltf;
pub mod overrides;

use glam::{DVec3, Vec3A};
use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use std::fmt;
use std::path::{Path, PathBuf};
use toml::Spanned;
use toml::de::DeTable;

pub use crate::description::overrides::Overrides;
use crate::error::{Error, Result};
use diagnostics::KeyIndex;

/// A finite number read from the scene file, kept in f64 (the precision TOML gives it) so that
/// coordinates can be rebased to the render origin before they are rounded to f32; NaN, infinities
/// and values beyond f32's range are rejected while parsing.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Default)]
pub struct Finite(pub f64);

impl Finite {
    /// The value rounded to f32 (for everything that is not a coordinate).
    #[inline]
    pub fn f32(self) -> f32 {
        self.0 as f32
    }
}

impl<'de> Deserialize<'de> for Finite {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let x = f64::deserialize(d)?;
        if !x.is_finite() {
            return Err(de::Error::custom(format!(
                "expected a finite number, found {x}"
            )));
        }
        if !(x as f32).is_finite() {
            return Err(de::Error::custom(format!(
                "{x:e} is too large for 32-bit floats"
            )));
        }
        Ok(Finite(x))
    }
}

/// Three finite numbers: a point, a direction or an RGB colour.
pub type Vec3Desc = [Finite; 3];

/// A point or direction as written, in f64 (rounded later, once it is in render coordinates).
pub fn dvec3(v: Vec3Desc) -> DVec3 {
    DVec3::new(v[0].0, v[1].0, v[2].0)
}

/// A colour (or any value that is not a coordinate) rounded to f32.
pub fn vec3a(v: Vec3Desc) -> Vec3A {
    dvec3(v).as_vec3a()
}

/// Rejects keys that belong to other kinds of the same table: `present` pairs each kind-specific key
/// with whether the table sets it; `allowed` lists those of `kind`.
pub fn check_kind_keys(
    present: &[(&str, bool)],
    allowed: &[&str],
    kind: &str,
) -> std::result::Result<(), String> {
    match present
        .iter()
        .find(|(key, is)| *is && !allowed.contains(key))
    {
        Some((key, _)) => Err(format!("key `{key}` does not apply to kind = \"{kind}\"")),
        None => Ok(()),
    }
}

/// `scale = 2` or `scale = [1, 2, 1]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ScaleDesc {
    Uniform(f64),
    PerAxis([f64; 3]),
}

impl<'de> Deserialize<'de> for ScaleDesc {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        struct ScaleVisitor;
        impl<'de> Visitor<'de> for ScaleVisitor {
            type Value = ScaleDesc;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or an array of three numbers")
            }
            fn visit_f64<E: de::Error>(self, x: f64) -> std::result::Result<ScaleDesc, E> {
                if !x.is_finite() {
                    return Err(E::custom(format!("expected a finite number, found {x}")));
                }
                Ok(ScaleDesc::Uniform(x))
            }
            fn visit_i64<E: de::Error>(self, x: i64) -> std::result::Result<ScaleDesc, E> {
                Ok(ScaleDesc::Uniform(x as f64))
            }
            fn visit_u64<E: de::Error>(self, x: u64) -> std::result::Result<ScaleDesc, E> {
                Ok(ScaleDesc::Uniform(x as f64))
            }
            fn visit_seq<A: SeqAccess<'de>>(
                self,
                seq: A,
            ) -> std::result::Result<ScaleDesc, A::Error> {
                let v: [Finite; 3] =
                    Deserialize::deserialize(de::value::SeqAccessDeserializer::new(seq))?;
                Ok(ScaleDesc::PerAxis([v[0].0, v[1].0, v[2].0]))
            }
        }
        d.deserialize_any(ScaleVisitor)
    }
}

/// The whole scene file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneDesc {
    pub image: ImageDesc,
    pub camera: Spanned<CameraDesc>,
    #[serde(default)]
    pub lighting: LightingDesc,
    #[serde(default, rename = "light")]
    pub lights: Vec<Spanned<LightDesc>>,
    #[serde(default, rename = "material")]
    pub materials: Vec<Spanned<MaterialDesc>>,
    #[serde(default, rename = "object")]
    pub objects: Vec<Spanned<ObjectDesc>>,
    pub fog: Option<Spanned<FogDesc>>,
}

/// `[image]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageDesc {
    pub width: u32,
    pub height: u32,
    #[serde(default = "one")]
    pub samples: u32,
    #[serde(default)]
    pub background: Vec3Desc,
    pub output: Option<String>,
    /// Shading method for meshes (default phong); objects may override it.
    #[serde(default)]
    pub shading: ShadingDesc,
    /// Extra EXR layers to write (see `aov.rs`); `--aov` adds to them.
    #[serde(default)]
    pub aovs: Vec<String>,
}

/// `shading = "flat" | "gouraud" | "phong"`
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ShadingDesc {
    /// One normal per face; the equation once per face, at its centroid.
    Flat,
    /// The equation once per vertex; colours interpolated.
    Gouraud,
    /// Normals interpolated; the equation at every hit.
    #[default]
    Phong,
}

/// `mode = "linear" | "exp" | "exp2"`
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FogModeDesc {
    Linear,
    /// GL's default.
    #[default]
    Exp,
    Exp2,
}

/// `[fog]`, with OpenGL's names and defaults. `start` and `end` belong to linear fog, `density` to
/// exp and exp2; a key of the other mode is refused when the scene is compiled.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FogDesc {
    #[serde(default)]
    pub mode: FogModeDesc,
    #[serde(default)]
    pub color: Vec3Desc,
    /// Default 0.
    pub start: Option<Finite>,
    /// Default 1.
    pub end: Option<Finite>,
    /// Default 1.
    pub density: Option<Finite>,
    /// Fog the background as if at infinite distance.
    #[serde(default)]
    pub background: bool,
}

fn one() -> u32 {
    1
}

/// `projection = "perspective" | "orthographic"`
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ProjectionDesc {
    #[default]
    Perspective,
    Orthographic,
}

/// `[camera]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraDesc {
    pub eye: Vec3Desc,
    pub look_at: Vec3Desc,
    #[serde(default = "y_up")]
    pub up: Vec3Desc,
    #[serde(default)]
    pub projection: ProjectionDesc,
    /// Full vertical field of view in degrees (perspective only).
    pub fov_y: Option<Finite>,
    /// World-space height of the view (orthographic only).
    pub height: Option<Finite>,
}

fn y_up() -> Vec3Desc {
    [Finite(0.0), Finite(1.0), Finite(0.0)]
}

/// `specular_model = "blinn" | "phong"`
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpecularModel {
    /// max(n·h, 0)^α with h = normalize(l + v) (OpenGL's fixed function).
    #[default]
    Blinn,
    /// max(r·v, 0)^α with r = 2(n·l)n − l (Phong 1975).
    Phong,
}

/// `specular_weight = "constant" | "schlick"` in `[[material]]`: how k_s depends on the angle of
/// incidence θ (`cos θ = max(n·l, 0)`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpecularWeight {
    /// k_s as given (OpenGL).
    #[default]
    Constant,
    /// Watt & Watt's W(θ) in Schlick's approximation: per channel `ks + (1 − ks)(1 − cos θ)^5`.
    Schlick,
}

/// `[lighting]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightingDesc {
    #[serde(default = "gl_global_ambient")]
    pub global_ambient: Vec3Desc,
    #[serde(default)]
    pub specular_model: SpecularModel,
    #[serde(default = "yes")]
    pub local_viewer: bool,
    #[serde(default = "yes")]
    pub two_sided: bool,
}

impl Default for LightingDesc {
    fn default() -> Self {
        LightingDesc {
            global_ambient: gl_global_ambient(),
            specular_model: SpecularModel::Blinn,
            local_viewer: true,
            two_sided: true,
        }
    }
}

fn gl_global_ambient() -> Vec3Desc {
    [Finite(0.2); 3]
}

fn yes() -> bool {
    true
}

/// `kind` of a `[[light]]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LightKindDesc {
    Directional,
    Point,
    Spot,
    Headlight,
}

/// `[[light]]`. Which keys a kind accepts is checked when the scene is compiled.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightDesc {
    pub kind: LightKindDesc,
    pub position: Option<Vec3Desc>,
    pub direction: Option<Vec3Desc>,
    pub ambient: Option<Vec3Desc>,
    pub diffuse: Option<Vec3Desc>,
    pub specular: Option<Vec3Desc>,
    pub attenuation: Option<Vec3Desc>,
    pub spot_cutoff: Option<Finite>,
    pub spot_exponent: Option<Finite>,
    /// Spots: the inner cone's half angle (degrees); set, the spot factor is glTF's smooth ramp
    /// between the inner cone and `spot_cutoff` instead of GL's (s·l)^spot_exponent.
    pub spot_inner_cutoff: Option<Finite>,
    /// Point and spot lights: the distance at which the light ends, glTF's smooth window
    /// clamp(1 − (d/range)⁴, 0, 1)² on the attenuation.
    pub range: Option<Finite>,
    pub shadows: Option<bool>,
}

/// `[[material]]`
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialDesc {
    pub name: String,
    pub emission: Option<Vec3Desc>,
    pub ambient: Option<Vec3Desc>,
    pub diffuse: Option<Vec3Desc>,
    pub specular: Option<Vec3Desc>,
    pub shininess: Option<Finite>,
    #[serde(default)]
    pub specular_weight: SpecularWeight,
    /// A texture whose texels multiply ka and kd (GL_MODULATE), sRGB decoded.
    pub diffuse_texture: Option<TextureRef>,
    /// A texture whose texels multiply ke, sRGB decoded.
    pub emission_texture: Option<TextureRef>,
    /// The textures' wrap mode along u (glTF's `wrapS`), default `REPEAT`.
    pub wrap_s: Option<WrapDesc>,
    /// The textures' wrap mode along v (glTF's `wrapT`), default `REPEAT`.
    pub wrap_t: Option<WrapDesc>,
    /// The textures' magnification filter (glTF's `magFilter`), default `LINEAR`.
    pub filter: Option<FilterDesc>,
}

/// A texture image: a PNG or JPEG file relative to the scene, or image `image` of a glTF file.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(untagged)]
pub enum TextureRef {
    File(String),
    Gltf { file: String, image: u32 },
}

/// A texture's wrap mode, in glTF's (and GL's) names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Deserialize)]
pub enum WrapDesc {
    #[default]
    #[serde(rename = "REPEAT")]
    Repeat,
    #[serde(rename = "CLAMP_TO_EDGE")]
    ClampToEdge,
    #[serde(rename = "MIRRORED_REPEAT")]
    MirroredRepeat,
}

/// A texture's magnification filter, in glTF's (and GL's) names.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Deserialize)]
pub enum FilterDesc {
    #[serde(rename = "NEAREST")]
    Nearest,
    #[default]
    #[serde(rename = "LINEAR")]
    Linear,
}

/// `kind` of an `[[object]]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectKindDesc {
    Sphere,
    Plane,
    Mesh,
    /// A glTF file's default scene, or one mesh (one primitive) of it.
    Gltf,
}

/// `[[object]]`. Which keys a kind accepts is checked when the scene is compiled.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectDesc {
    pub kind: ObjectKindDesc,
    pub center: Option<Vec3Desc>,
    pub radius: Option<Finite>,
    pub point: Option<Vec3Desc>,
    pub normal: Option<Vec3Desc>,
    pub file: Option<String>,
    /// glTF objects: the mesh (`/meshes/N`) to place; without it, the file's whole default scene.
    pub mesh: Option<u32>,
    /// glTF objects with `mesh`: one primitive of it; without it, all of them.
    pub primitive: Option<u32>,
    /// Meshes and glTF objects: the object-to-world matrix, 16 numbers in column-major order
    /// (glTF's and OpenGL's), instead of scale/rotate/translate.
    pub matrix: Option<Vec<Finite>>,
    pub material: Option<String>,
    pub scale: Option<ScaleDesc>,
    pub rotate: Option<Vec3Desc>,
    pub translate: Option<Vec3Desc>,
    /// Meshes only: overrides `[image] shading`.
    pub shading: Option<ShadingDesc>,
    /// OBJ meshes: where the vertex normals come from (default "file").
    pub normals: Option<NormalsDesc>,
    /// OBJ meshes: the crease angle of computed normals, degrees in [0, 180] (default 180).
    pub crease_angle: Option<Finite>,
}

/// `normals = "file" | "smooth" | "flat"`
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum NormalsDesc {
    /// The file's vertex normals; computed with the crease angle where it has none.
    #[default]
    File,
    /// Computed from the faces with the crease angle, whatever the file has.
    Smooth,
    /// Each face's own normal.
    Flat,
}

/// A parsed scene file together with where it came from.
#[derive(Debug)]
pub struct SceneFile {
    pub path: PathBuf,
    /// The file's text as written (overrides are not in it; see `overrides`).
    pub text: String,
    pub desc: SceneDesc,
    /// The command-line overrides applied to the description (empty for a plain load).
    pub overrides: Overrides,
    keys: KeyIndex,
    /// For a description made from a glTF file: the file as read (its objects use it instead of
    /// reading it again) and what the header records of it.
    pub gltf: Option<std::sync::Arc<crate::description::gltf::GltfFile>>,
    /// Header attributes about where the description came from (source file, hash, camera).
    pub provenance: Vec<(String, String)>,
}

impl SceneFile {
    /// Reads and parses a scene file. Errors name the file and, where TOML knows it, the line.
    pub fn load(path: &Path) -> Result<SceneFile> {
        Self::load_with(path, &Overrides::default())
    }

    /// [`SceneFile::load`] with `overrides` applied to the description before it is read.
    pub fn load_with(path: &Path, overrides: &Overrides) -> Result<SceneFile> {
        if crate::description::gltf::is_gltf_path(path) {
            return Self::load_gltf(path, overrides);
        }
        let text = crate::util::limits::read_regular_text(path, crate::util::limits::Kind::Scene)?;
        Self::parse_with(path, text, overrides)
    }

    /// Parses scene text; `path` names it in errors and anchors relative paths.
    pub fn parse(path: &Path, text: String) -> Result<SceneFile> {
        Self::parse_with(path, text, &Overrides::default())
    }

    /// [`SceneFile::parse`] with `overrides` applied to the parsed TOML before it is read as a scene,
    /// so that every rule and message applies to them as to the file.
    pub fn parse_with(path: &Path, text: String, overrides: &Overrides) -> Result<SceneFile> {
        let base = text.len() + 1;
        let (desc, keys) = {
            let mut root = DeTable::parse(&text)
                .map_err(|e| Error::input(path, describe_syntax_error(&text, &e)))?;
            overrides
                .apply(root.get_mut(), base)
                .map_err(|m| Error::input(path, m))?;
            let keys = KeyIndex::new(root.get_ref());
            let desc = SceneDesc::deserialize(toml::de::Deserializer::from(root)).map_err(|e| {
                let path_at = e.span().and_then(|s| keys.path_at(s.start));
                let msg = diagnostics::describe(e.message(), path_at);
                let place = e.span().map(|s| place(&text, overrides, s.start));
                Error::input(path, prefix_place(place, msg))
            })?;
            (desc, keys)
        };
        Ok(SceneFile {
            path: path.to_path_buf(),
            text,
            desc,
            overrides: overrides.clone(),
            keys,
            gltf: None,
            provenance: Vec::new(),
        })
    }

    /// A glTF file as its description ([`crate::description::gltf::describe`]): the `gltf.*`
    /// overrides choose how it is made (`gltf.camera`), the others apply to it as to a TOML file.
    pub fn load_gltf(path: &Path, overrides: &Overrides) -> Result<SceneFile> {
        use crate::description::gltf::{GltfFile, describe};
        let (options, rest) = overrides.split_table("gltf");
        let mut opts = describe::Options::default();
        for (key, value, origin) in options {
            match key.as_str() {
                "camera" => opts.camera = Some(value),
                other => {
                    return Err(Error::input(
                        path,
                        format!(
                            "{origin}: unknown glTF option `gltf.{other}` (there is `gltf.camera`)"
                        ),
                    ));
                }
            }
        }
        let file = GltfFile::load(path)?;
        file.warn();
        let (text, camera) = describe::describe(&file, &opts)?;
        let mut scene = Self::parse_with(path, text, &rest)?;
        scene.provenance = vec![
            ("phongrt.source".into(), path.display().to_string()),
            (
                "phongrt.source.fnv1a64".into(),
                format!("{:016x}", file.hash),
            ),
            ("phongrt.camera".into(), camera),
        ];
        scene.gltf = Some(std::sync::Arc::new(file));
        Ok(scene)
    }

    /// 1-based line number of a byte offset into the file.
    pub fn line_of(&self, offset: usize) -> usize {
        line_of(&self.text, offset)
    }

    /// Where byte `offset` of the description came from: `line N`, or the override (`--set K=V`)
    /// whose value it is.
    pub fn place(&self, offset: usize) -> String {
        place(&self.text, &self.overrides, offset)
    }

    /// [`SceneFile::place`] of key `path` (e.g. `image.samples`, `light[1].spot_cutoff`): the key's
    /// own line; `None` where the description does not have that key.
    pub fn key_place(&self, path: &str) -> Option<String> {
        let (key, value) = self.keys.spans(path)?;
        // An overridden value keeps the file's key but names the override.
        let from_override = value.start > self.text.len();
        Some(self.place(if from_override {
            value.start
        } else {
            key.start
        }))
    }

    /// The place of a problem that `msg` describes in the table starting at `table_offset`: the line
    /// of the key the message is about — its first `quoted` name (`` key `radius` does not apply ``),
    /// or else its first word (`spot_exponent must be ≥ 0`) — when the table has that key, else the
    /// table's own line (a missing key: `` kind = "spot" needs `position` ``).
    pub fn place_in_table(&self, table_offset: usize, msg: &str) -> String {
        let word = |s: &str| {
            s.split(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
                .next()
                .unwrap_or("")
                .to_string()
        };
        // The first `quoted` name if the message has one, else its first word.
        let key = match msg.split('`').nth(1) {
            Some(quoted) => word(quoted),
            None => word(msg),
        };
        self.keys
            .table_at(table_offset)
            .filter(|_| !key.is_empty())
            .and_then(|table| self.key_place(&format!("{table}.{key}")))
            .unwrap_or_else(|| self.place(table_offset))
    }

    /// Resolves a path written in the scene file against the file's folder.
    pub fn resolve(&self, rel: &str) -> PathBuf {
        let p = Path::new(rel);
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.path.parent().unwrap_or(Path::new(".")).join(p)
        }
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text.as_bytes()[..offset.min(text.len())]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// `line N` for an offset into `text`; the override's origin for an offset past its end (see
/// [`Overrides::apply`]).
fn place(text: &str, overrides: &Overrides, offset: usize) -> String {
    match offset.checked_sub(text.len() + 1) {
        Some(i) => overrides
            .origin(i)
            .map_or_else(|| "an override".to_string(), str::to_string),
        None => format!("line {}", line_of(text, offset)),
    }
}

fn prefix_place(place: Option<String>, msg: String) -> String {
    match place {
        Some(p) => format!("{p}: {msg}"),
        None => msg,
    }
}

/// A TOML syntax error as "line N: message"; a duplicate key is named, with the table it is in.
fn describe_syntax_error(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim().to_string();
    let Some(span) = e.span() else { return msg };
    let line = line_of(text, span.start);
    if msg == "duplicate key" {
        let key = text.get(span.clone()).unwrap_or("").trim();
        let table = text[..span.start.min(text.len())]
            .lines()
            .rev()
            .map(str::trim)
            .find(|l| l.starts_with('['))
            .map(|l| l.split('#').next().unwrap_or(l).trim().to_string());
        return match table {
            Some(t) => format!("line {line}: duplicate key `{key}` in {t}"),
            None => format!("line {line}: duplicate key `{key}`"),
        };
    }
    format!("line {line}: {msg}")
}
