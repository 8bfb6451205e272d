//! `phongrt explain SCENE --pixel X,Y [--json] [--figure OUT.png]`: why a pixel has its value, term by
//! term.
//!
//! The scene is compiled with `samples = 1` (set on the description, before compiling), so the pixel
//! is one primary ray through its centre. Its value and its terms come from
//! [`Frame::inspect_pixel`], a one-pixel slice of the per-pixel path the image is rendered with
//! (its general variant, which also fills the per-light results): nothing here evaluates the
//! lighting equation a second time. The geometric quantities shown with the terms (l, d, att, spot from
//! [`Light::illuminate64`](crate::lights::Light::illuminate64), h or r and S from
//! [`shading::specular_factor64`], W(θ) from [`Material::specular_at64`]) are the same f64 functions
//! the equation calls, at the same f64 point, normal and viewer (rounded to f32 for display). Without fog, `rgb = emission + global_ambient + Σ_i (ambient_i + diffuse_i +
//! specular_i)`; with fog, `rgb = f·(that sum) + (1 − f)·C_fog`.
//!
//! Under flat shading the terms, and the geometry shown with them (l, att, spot, h/r, S, the face
//! normal, v), are the face centroid's, where the image evaluated them; the shadow decision's l and
//! n·l are the pixel's own. Under Gouraud shading each vertex's geometry and terms are shown, and the
//! pixel's terms are their barycentric blend. Every number is printed exactly (the shortest decimal
//! that reads back as the same f32), so the printed numbers alone give the pixel.

pub mod figure;
mod run;
pub use run::run;

use glam::{DVec3, Vec3A};
use std::fmt::Write;
use std::path::Path;

use crate::description::{LightKindDesc, SceneFile, SpecularModel};
use crate::error::{Error, Result};
use crate::geometry::Prim;
use crate::integrator::vertex_shading::VertexShading;
use crate::integrator::{Frame, LightSample};
use crate::material::{Material, ShadingMode};
use crate::scene::Scene;
use crate::shading;
use crate::shadows::ShadowClass;

/// One pixel, explained.
#[derive(Clone, Debug, PartialEq)]
pub struct Explanation {
    pub x: u32,
    pub y: u32,
    /// The 1-spp pixel as the renderer writes it.
    pub rgb: Vec3A,
    /// `None` where the ray hits nothing (the pixel is the background, fogged if asked).
    pub surface: Option<Surface>,
    pub background: Vec3A,
    /// `None` without `[fog]`.
    pub fog: Option<FogTerm>,
    pub specular_model: SpecularModel,
    /// What the scene calls its objects and materials ([`names`]); `None`: numbers only.
    pub names: Option<Names>,
}

/// What the scene file calls its objects (their kind, and a mesh's file) and materials (their
/// `name`; 0 is GL's default material, meshes' own materials follow the file's).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Names {
    pub objects: Vec<String>,
    pub materials: Vec<String>,
}

impl Names {
    /// Object `i`'s name, e.g. `sphere` or `mesh meshes/torus.obj`.
    pub fn object(&self, i: u32) -> Option<&str> {
        self.objects.get(i as usize).map(String::as_str)
    }

    /// Material `i`'s name; a mesh's MTL or glTF material (after the file's) is named so.
    pub fn material(&self, i: u32) -> String {
        match self.materials.get(i as usize) {
            Some(n) => n.clone(),
            None => "a material of the mesh's own file".to_string(),
        }
    }
}

/// The objects' and materials' names as the scene file writes them.
pub fn names(file: &SceneFile) -> Names {
    use crate::description::ObjectKindDesc;
    let objects = file
        .desc
        .objects
        .iter()
        .map(|o| {
            let o = o.get_ref();
            let file = o.file.as_deref().unwrap_or("");
            match o.kind {
                ObjectKindDesc::Sphere => "sphere".to_string(),
                ObjectKindDesc::Plane => "plane".to_string(),
                ObjectKindDesc::Mesh => format!("mesh {file}"),
                ObjectKindDesc::Gltf => format!("gltf {file}"),
            }
        })
        .collect();
    let materials = std::iter::once("GL's default".to_string())
        .chain(file.desc.materials.iter().map(|m| m.get_ref().name.clone()))
        .collect();
    Names { objects, materials }
}

/// `rgb = f·I + color`, with `color = (1 − f)·C_fog`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FogTerm {
    pub factor: f32,
    pub color: Vec3A,
}

/// Where the light terms of a pixel were evaluated, by shading method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Evaluated {
    /// Phong shading (and every sphere and plane): at the pixel's point P, with the shading normal.
    Point,
    /// Flat shading: once per face, at its centroid with the face normal; every pixel of the face
    /// takes that value.
    Face { centroid: Vec3A },
    /// Gouraud shading: at the triangle's three vertices with their normals; the pixel takes the
    /// vertices' terms blended with its barycentric weights `b` (colours are interpolated, not
    /// normals).
    Vertices { b: [f32; 3], corners: [Corner; 3] },
}

/// One vertex of a Gouraud-shaded triangle, as its terms were evaluated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corner {
    pub point: Vec3A,
    /// The vertex normal (toward the viewer's side when lighting is two-sided).
    pub normal: Vec3A,
    pub v: Vec3A,
}

/// The surface the pixel's ray hits, and the terms of the equation there.
#[derive(Clone, Debug, PartialEq)]
pub struct Surface {
    /// Object index, numbered from 0 in file order.
    pub object: u32,
    /// "sphere", "plane" or "mesh".
    pub object_kind: &'static str,
    pub material_index: u32,
    pub material: Material,
    pub shading: ShadingMode,
    /// Distance along the primary ray.
    pub t: f32,
    /// The pixel's point (world coordinates).
    pub point: Vec3A,
    /// The normal the image was shaded with, toward the viewer when lighting is two-sided: the
    /// shading normal at P (Phong), the face normal (flat), the interpolated vertex normal at P
    /// (Gouraud, where it decides only "self"; the terms come from the vertices' own normals).
    pub normal: Vec3A,
    /// The viewer direction the terms used: at P (Phong, Gouraud's shadow decision), at the
    /// centroid (flat).
    pub v: Vec3A,
    /// Where the light terms were evaluated.
    pub evaluated: Evaluated,
    /// ke
    pub emission: Vec3A,
    /// ka·Lag
    pub global_ambient: Vec3A,
    pub lights: Vec<LightTerm>,
}

/// One light's geometry and unshadowed terms at one evaluation point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightAt {
    pub l: Vec3A,
    /// `None` for directional lights (infinitely far).
    pub distance: Option<f32>,
    pub attenuation: f32,
    pub spot: f32,
    /// n·l with the evaluation point's normal: the cosine of the diffuse term.
    pub n_dot_l: f32,
    /// Blinn's h = normalize(l + v) or Phong's r = 2(n·l)n − l.
    pub h_or_r: Vec3A,
    /// The specular cosine n·h (Blinn) or r·v (Phong) of unit n, l, v in f64, as S raises it to
    /// the α-th power (an f32 rounding would be amplified α-fold).
    pub cos_specular: f64,
    /// S = max(n·h, 0)^α or max(r·v, 0)^α; 0 where n·l ≤ 0.
    pub specular_base: f32,
    /// ks, or W(θ) with `specular_weight = "schlick"`.
    pub ks: Vec3A,
}

/// One vertex's share of a Gouraud-shaded pixel: its geometry and unshadowed terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VertexLight {
    pub at: LightAt,
    /// spot·att·ka·La, spot·att·kd·Ld·max(n·l, 0), spot·att·ks·Ls·S (no visibility).
    pub ambient: Vec3A,
    pub diffuse: Vec3A,
    pub specular: Vec3A,
}

/// One light at the point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightTerm {
    pub light: u32,
    /// "directional", "point", "spot" or "headlight", as written in the scene.
    pub kind: &'static str,
    /// The light's colours La, Ld, Ls.
    pub colors: [Vec3A; 3],
    /// The geometry at the evaluation point (P, or the face's centroid; at P for Gouraud, where
    /// the terms come from `vertices`).
    pub l: Vec3A,
    pub distance: Option<f32>,
    pub attenuation: f32,
    pub spot: f32,
    /// The diffuse term's cosine (Phong, flat); for Gouraud the one that decides "self".
    pub n_dot_l: f32,
    pub h_or_r: Vec3A,
    pub cos_specular: f64,
    pub specular_base: f32,
    pub ks: Vec3A,
    /// The shadow decision at the pixel's point P: the direction toward the light there and n·l
    /// with the shading method's normal (the face normal under flat shading); n·l ≤ 0 is "self".
    pub self_l: Vec3A,
    pub self_n_dot_l: f32,
    /// Gouraud: the three vertices' shares.
    pub vertices: Option<[VertexLight; 3]>,
    /// V_i as the equation uses it: 0 in a cast shadow, else 1.
    pub visibility: f32,
    pub shadow: ShadowClass,
    pub occluder: Option<u32>,
    /// spot·att·ka·La
    pub ambient: Vec3A,
    /// spot·att·V·kd·Ld·max(n·l, 0)
    pub diffuse: Vec3A,
    /// spot·att·V·ks·Ls·S
    pub specular: Vec3A,
}

impl Surface {
    /// emission + global_ambient + Σ (ambient + diffuse + specular), before fog.
    pub fn unfogged(&self) -> Vec3A {
        let mut i = self.emission + self.global_ambient;
        for l in &self.lights {
            i += l.ambient + l.diffuse + l.specular;
        }
        i
    }
}

impl Explanation {
    /// emission + global_ambient + Σ (ambient + diffuse + specular), fogged where there is fog; the
    /// background on a miss.
    pub fn sum(&self) -> Vec3A {
        let Some(s) = &self.surface else {
            return match self.fog {
                Some(f) => self.background * f.factor + f.color,
                None => self.background,
            };
        };
        let i = s.unfogged();
        match self.fog {
            Some(f) => i * f.factor + f.color,
            None => i,
        }
    }
}

/// Parses `X,Y`.
pub fn parse_pixel(s: &str) -> std::result::Result<(u32, u32), String> {
    let bad = || format!("--pixel: expected X,Y (two whole numbers, e.g. 120,80), got '{s}'");
    let (x, y) = s.split_once(',').ok_or_else(bad)?;
    Ok((
        x.trim().parse().map_err(|_| bad())?,
        y.trim().parse().map_err(|_| bad())?,
    ))
}

/// Compiles the scene file with one sample per pixel, as `explain` evaluates it.
pub fn compile_one_sample(mut file: SceneFile) -> Result<Scene> {
    file.desc.image.samples = 1;
    Scene::compile(&file)
}

/// Explains pixel (x, y) of a scene compiled by [`compile_one_sample`]; `kinds` are the lights'
/// kinds as written (a headlight compiles into a point light).
pub fn explain(scene: &Scene, kinds: &[&'static str], x: u32, y: u32) -> Result<Explanation> {
    let (w, h) = (scene.image.width, scene.image.height);
    if x >= w || y >= h {
        return Err(Error::Usage(format!(
            "--pixel {x},{y}: outside the {w}x{h} image (x in 0..{w}, y in 0..{h})"
        )));
    }
    // 1. The pixel and its one sample's terms, from the per-pixel path the image is rendered with
    //    (a one-pixel slice of it, with every part of the model evaluated so that the per-light
    //    results are filled).
    let frame = Frame::new(scene, &[], None);
    let mut samples = vec![LightSample::default(); scene.lights.len()];
    let mut hit = None;
    let px = frame.inspect_pixel((x, y), |h, lights| {
        hit = h.copied();
        if h.is_some() {
            samples.copy_from_slice(lights);
        }
    });
    let rgb = Vec3A::new(px[0], px[1], px[2]);
    // 2. The same primary ray (the pixel centre), for what it hits.
    let (fx, fy) = frame.grid.position(x, y, 0);
    let (ray, _) = scene.primary_ray_exact(fx, fy);
    let world = |p: Vec3A| (p.as_dvec3() + scene.origin).as_vec3a();
    let fog = scene.fog.map(|f| {
        let factor = hit.map_or(0.0, |h| f.factor(h.t));
        if hit.is_none() && !f.background {
            FogTerm {
                factor: 1.0,
                color: Vec3A::ZERO,
            }
        } else {
            FogTerm {
                factor: factor as f32,
                color: f.share(factor),
            }
        }
    });
    let mut e = Explanation {
        x,
        y,
        rgb,
        surface: None,
        background: scene.image.background,
        fog,
        specular_model: scene.lighting.specular_model,
        names: None,
    };
    let mut closest = crate::scene::Hits::default();
    let one = crate::scene::Rays::one(&ray, f32::INFINITY, None);
    scene.intersect(&one, &mut closest, &mut Default::default());
    let (Some(sh), Some(closest)) = (hit, closest.get(0)) else {
        return Ok(e);
    };
    // 3. What was hit (the same closest-hit query), prepared as the per-pixel path prepares it: the
    //    f64 point and normal of spheres and planes, both normals toward the viewer when two-sided,
    //    the viewer direction.
    let (_, exact) = scene.primary_ray_exact(fx, fy);
    let mut sp = scene.surface(&ray, &closest);
    scene.refine_surface(&mut sp, &exact);
    let back = scene.lighting.two_sided && sp.n_geom.dot(ray.dir) > 0.0;
    if back {
        sp.n_geom = -sp.n_geom;
        sp.n_shade = -sp.n_shade;
        sp.n_shade64 = -sp.n_shade64;
    }
    let (_, v64) = shading::viewer(&scene.lighting, &scene.camera, || (-ray.dir, -exact.1));
    let object_kind = match sp.prim {
        Prim::Triangle { .. } => "mesh",
        Prim::Sphere { .. } => "sphere",
        Prim::Plane { .. } => "plane",
    };
    let m = scene.materials[sp.material as usize];
    let base = shading::base_terms(&scene.lighting, &m);
    let shading_mode = scene.object_shading[sp.object as usize];
    let side = |n: Vec3A| if back { -n } else { n };
    // 4. Where the image evaluated the light terms: at P, at the face's centroid (flat), or at the
    //    three vertices (Gouraud), read from the same tables the image was shaded from.
    let cached = match sp.prim {
        Prim::Triangle { index, b } => frame.vertex.corners(index).map(|c| (index, b, c)),
        _ => None,
    };
    let evaluated = match cached {
        None => Evaluated::Point,
        Some((_, _, c)) if shading_mode == ShadingMode::Flat => {
            Evaluated::Face { centroid: c[0].0 }
        }
        Some((_, b, c)) => Evaluated::Vertices {
            b,
            corners: c.map(|(p, n)| Corner {
                point: p,
                normal: side(n),
                v: VertexShading::viewer_at(scene, p),
            }),
        },
    };
    // The normal and viewer the terms (and, at P, the shadow decision) used.
    let (normal, v) = match evaluated {
        Evaluated::Face { centroid } => {
            let n = side(cached.map_or(sp.n_shade, |(_, _, c)| c[0].1));
            (n, VertexShading::viewer_at(scene, centroid))
        }
        _ => (sp.n_shade, sh.v),
    };
    // One light's geometry at a point (f64, as `eval_light64` forms it) and its unshadowed specular
    // base; `p64`, `n64`, `v64` as the image used them.
    let model = scene.lighting.specular_model;
    let light_at = |light: &crate::lights::Light, p64: DVec3, n64: DVec3, v64: DVec3| {
        let inc = light.illuminate64(p64);
        let n_dot_l = n64.dot(inc.l);
        let h_or_r = match model {
            SpecularModel::Blinn => (inc.l + v64).normalize_or_zero(),
            SpecularModel::Phong => n64 * (2.0 * n64.dot(inc.l)) - inc.l,
        };
        // The cosine S raises to the α-th power, of unit vectors (as `specular_factor64` forms it).
        let (nu, lu, vu) = (
            n64.normalize_or_zero(),
            inc.l.normalize_or_zero(),
            v64.normalize_or_zero(),
        );
        let cos_specular = match model {
            SpecularModel::Blinn => nu.dot((lu + vu).normalize_or_zero()),
            SpecularModel::Phong => (nu * (2.0 * nu.dot(lu)) - lu).dot(vu),
        };
        let specular_base = if n_dot_l > 0.0 {
            shading::specular_factor64(model, n64, inc.l, v64, m.shininess) as f32
        } else {
            0.0
        };
        let f = inc.to_f32();
        LightAt {
            l: f.l,
            distance: f.distance.is_finite().then_some(f.distance),
            attenuation: f.attenuation,
            spot: f.spot,
            n_dot_l: n_dot_l as f32,
            h_or_r: h_or_r.as_vec3a(),
            cos_specular,
            specular_base,
            ks: m.specular_at64(n_dot_l).as_vec3a(),
        }
    };
    // 5. Per light: what arrives where the terms were evaluated, the specular base, the shadow
    //    decision at P, and the sample's own terms and verdict.
    let lights = scene
        .lights
        .iter()
        .zip(&samples)
        .enumerate()
        .map(|(i, (light, s))| {
            let at_p = light_at(light, sp.p64, sp.n_shade64, v64);
            let main = match evaluated {
                Evaluated::Face { centroid } => {
                    light_at(light, centroid.as_dvec3(), normal.as_dvec3(), v.as_dvec3())
                }
                _ => at_p,
            };
            let vertices = match (evaluated, cached) {
                (Evaluated::Vertices { corners, .. }, Some((index, _, _))) => {
                    let terms = frame.vertex.corner_terms(index, back as usize, i);
                    Some(std::array::from_fn(|k| {
                        let c = &corners[k];
                        VertexLight {
                            at: light_at(
                                light,
                                c.point.as_dvec3(),
                                c.normal.as_dvec3(),
                                c.v.as_dvec3(),
                            ),
                            ambient: terms[k].ambient,
                            diffuse: terms[k].diffuse,
                            specular: terms[k].specular,
                        }
                    }))
                }
                _ => None,
            };
            let self_l = light.illuminate64(sp.p64).to_f32().l;
            LightTerm {
                light: i as u32,
                kind: kinds.get(i).copied().unwrap_or("point"),
                colors: [light.ambient, light.diffuse, light.specular],
                l: main.l,
                distance: main.distance,
                attenuation: main.attenuation,
                spot: main.spot,
                n_dot_l: main.n_dot_l,
                h_or_r: main.h_or_r,
                cos_specular: main.cos_specular,
                specular_base: main.specular_base,
                ks: main.ks,
                self_l,
                self_n_dot_l: s.n_dot_l,
                vertices,
                visibility: if s.class == ShadowClass::Cast {
                    0.0
                } else {
                    1.0
                },
                shadow: s.class,
                occluder: s.occluder,
                ambient: s.terms.ambient,
                diffuse: s.terms.diffuse,
                specular: s.terms.specular,
            }
        })
        .collect();
    e.surface = Some(Surface {
        object: sp.object,
        object_kind,
        material_index: sp.material,
        material: m,
        shading: shading_mode,
        t: sh.t as f32,
        // World coordinates: the render origin added back.
        point: (sh.p.as_dvec3() + scene.origin).as_vec3a(),
        normal,
        v,
        evaluated: match evaluated {
            Evaluated::Face { centroid } => Evaluated::Face {
                centroid: world(centroid),
            },
            Evaluated::Vertices { b, corners } => Evaluated::Vertices {
                b,
                corners: corners.map(|c| Corner {
                    point: world(c.point),
                    ..c
                }),
            },
            Evaluated::Point => Evaluated::Point,
        },
        emission: base.emission,
        global_ambient: base.ambient,
        lights,
    });
    Ok(e)
}

/// The lights' kinds as written in the description.
pub fn light_kinds(file: &SceneFile) -> Vec<&'static str> {
    file.desc
        .lights
        .iter()
        .map(|l| match l.get_ref().kind {
            LightKindDesc::Directional => "directional",
            LightKindDesc::Point => "point",
            LightKindDesc::Spot => "spot",
            LightKindDesc::Headlight => "headlight",
        })
        .collect()
}

/// The shadow class as `explain` names it.
pub fn shadow_name(c: ShadowClass) -> &'static str {
    match c {
        ShadowClass::Lit => "lit",
        ShadowClass::SelfShadow => "self",
        ShadowClass::Cast => "cast",
        ShadowClass::None => "none",
    }
}

/// A number as the image holds it: the shortest decimal that reads back as the same f32 (so that
/// every printed value is exact, and the printed factors multiply to the printed terms); -0 as 0.
fn num(x: f32) -> String {
    format!("{}", x + 0.0)
}

fn v3(v: Vec3A) -> String {
    format!("({}, {}, {})", num(v.x), num(v.y), num(v.z))
}

/// `l = …, d = …, att = …, spot = …, n·l = …, h = …, S = …, ks = …` at one evaluation point; on
/// two lines unless `one_line`.
fn light_at_text(a: &LightAt, sname: &str, one_line: bool) -> String {
    let d = a.distance.map_or("∞ (directional)".to_string(), |d| num(d));
    format!(
        "l = {}, d = {d}, att = {}, spot = {}, n·l = {}{}{sname} = {}, {} = {}, S = {}, ks = {}",
        v3(a.l),
        num(a.attenuation),
        num(a.spot),
        num(a.n_dot_l),
        if one_line { ", " } else { "\n    " },
        v3(a.h_or_r),
        if sname == "h" { "n·h" } else { "r·v" },
        a.cos_specular + 0.0,
        num(a.specular_base),
        v3(a.ks)
    )
}

/// The shading method, worded apart from the specular model (Phong *shading* interpolates normals;
/// Phong's *specular* is the r·v lobe).
pub fn shading_words(mode: ShadingMode) -> &'static str {
    match mode {
        ShadingMode::Flat => {
            "flat shading: the equation once per face, at its centroid P_c with the face normal n; \
             every pixel of the face takes that value"
        }
        ShadingMode::Gouraud => {
            "Gouraud shading: the equation at the triangle's vertices with their normals; the pixel \
             blends the vertices' colours (not their normals) with its barycentric weights b"
        }
        ShadingMode::Phong => {
            "Phong shading (normal interpolation): the equation at this point P with the shading \
             normal n"
        }
    }
}

/// The specular model, worded apart from the shading method.
pub fn specular_words(model: SpecularModel) -> &'static str {
    match model {
        SpecularModel::Blinn => "Blinn–Phong specular: h = normalize(l + v), S = max(n·h, 0)^α",
        SpecularModel::Phong => "Phong specular: r = 2(n·l)n − l, S = max(r·v, 0)^α",
    }
}

/// The lecture's equation with every number substituted.
pub fn text(e: &Explanation, scene_path: &Path) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "pixel ({}, {}) of {} (one ray through the pixel centre, as a 1-spp render)",
        e.x,
        e.y,
        scene_path.display()
    );
    let _ = writeln!(s, "rgb = {}", v3(e.rgb));
    let Some(sf) = &e.surface else {
        let _ = writeln!(
            s,
            "the ray hits nothing: the background {}",
            v3(e.background)
        );
        if let Some(f) = e.fog {
            let _ = writeln!(
                s,
                "fog at infinite distance: f = {}, rgb = f·background + (1 − f)·C_fog = {}",
                num(f.factor),
                v3(e.sum())
            );
        }
        return s;
    };
    let m = &sf.material;
    let method = match sf.shading {
        ShadingMode::Flat => "flat",
        ShadingMode::Gouraud => "Gouraud",
        ShadingMode::Phong => "Phong",
    };
    let object = |i: u32, kind: &str| match e.names.as_ref().and_then(|n| n.object(i)) {
        Some(name) => format!("object {i} ({name})"),
        None => format!("object {i} ({kind})"),
    };
    let material = match &e.names {
        Some(n) => format!(
            "material {} \"{}\"",
            sf.material_index,
            n.material(sf.material_index)
        ),
        None => format!("material {}", sf.material_index),
    };
    let _ = writeln!(
        s,
        "hit: {}, {material}, t = {}, shading: {method}",
        object(sf.object, sf.object_kind),
        num(sf.t)
    );
    let _ = writeln!(s, "  {}", shading_words(sf.shading));
    let _ = writeln!(s, "  P = {}", v3(sf.point));
    match &sf.evaluated {
        Evaluated::Point => {}
        Evaluated::Face { centroid } => {
            let _ = writeln!(s, "  P_c = {}", v3(*centroid));
        }
        Evaluated::Vertices { b, corners } => {
            for (k, c) in corners.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "  vertex {k}: P = {}, n = {}, v = {}, b = {}",
                    v3(c.point),
                    v3(c.normal),
                    v3(c.v),
                    num(b[k])
                );
            }
        }
    }
    let _ = writeln!(s, "  n = {}\n  v = {}", v3(sf.normal), v3(sf.v));
    let _ = writeln!(
        s,
        "  ke = {}, ka = {}, kd = {}, ks = {}, α = {}{}",
        v3(m.emission),
        v3(m.ambient),
        v3(m.diffuse),
        v3(m.specular),
        num(m.shininess),
        if m.has_specular() && m.specular_weight == crate::material::SpecularWeight::Schlick {
            ", ks(θ) = W(θ) = ks + (1 − ks)(1 − cos θ)^5"
        } else {
            ""
        }
    );
    let sname = match e.specular_model {
        SpecularModel::Blinn => "h",
        SpecularModel::Phong => "r",
    };
    let _ = writeln!(
        s,
        "\nI = ke + ka·Lag + Σ_i spot_i·att_i·[ka·La_i + V_i·(kd·Ld_i·max(n·l_i, 0) + ks·Ls_i·S_i)]   ({})",
        specular_words(e.specular_model)
    );
    let _ = writeln!(s, "  ke     = {}", v3(sf.emission));
    let _ = writeln!(s, "  ka·Lag = {}", v3(sf.global_ambient));
    for l in &sf.lights {
        let [la, ld, ls] = l.colors;
        let _ = writeln!(
            s,
            "light {} ({}): La = {}, Ld = {}, Ls = {}",
            l.light,
            l.kind,
            v3(la),
            v3(ld),
            v3(ls)
        );
        let own = LightAt {
            l: l.l,
            distance: l.distance,
            attenuation: l.attenuation,
            spot: l.spot,
            n_dot_l: l.n_dot_l,
            h_or_r: l.h_or_r,
            cos_specular: l.cos_specular,
            specular_base: l.specular_base,
            ks: l.ks,
        };
        match sf.shading {
            ShadingMode::Phong => {
                let _ = writeln!(s, "    {}", light_at_text(&own, sname, false));
            }
            ShadingMode::Flat => {
                let _ = writeln!(s, "    at P_c: {}", light_at_text(&own, sname, false));
                let _ = writeln!(
                    s,
                    "    shadow ray from P: l = {}, n·l = {} (n·l ≤ 0 is a self shadow)",
                    v3(l.self_l),
                    num(l.self_n_dot_l)
                );
            }
            ShadingMode::Gouraud => {
                let _ = writeln!(
                    s,
                    "    shadow ray from P: l = {}, n·l = {} (n·l ≤ 0 is a self shadow)",
                    v3(l.self_l),
                    num(l.self_n_dot_l)
                );
            }
        }
        if let Some(vs) = &l.vertices {
            for (k, vl) in vs.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "    vertex {k}: {}\n        ambient = {}, diffuse = {}, specular = {}",
                    light_at_text(&vl.at, sname, true),
                    v3(vl.ambient),
                    v3(vl.diffuse),
                    v3(vl.specular)
                );
            }
        }
        let verdict = match l.shadow {
            ShadowClass::Lit => "lit: the shadow ray is free".to_string(),
            ShadowClass::SelfShadow => "self: the surface faces away (n·l ≤ 0)".to_string(),
            ShadowClass::Cast => match l.occluder {
                Some(o) => match e.names.as_ref().and_then(|n| n.object(o)) {
                    Some(name) => format!("cast: the shadow ray is blocked by object {o} ({name})"),
                    None => format!("cast: the shadow ray is blocked by object {o}"),
                },
                None => "cast".to_string(),
            },
            ShadowClass::None => "none: no light arrives (spot·att = 0 or no colour)".to_string(),
        };
        let _ = writeln!(s, "    shadow: {verdict}; V = {}", l.visibility);
        let (ambient, diffuse, specular) = if l.vertices.is_some() {
            (
                "Σ_k b_k·ambient_k          ",
                "V·Σ_k b_k·diffuse_k        ",
                "V·Σ_k b_k·specular_k       ",
            )
        } else {
            (
                "spot·att·ka·La              ",
                "spot·att·V·kd·Ld·max(n·l, 0)",
                "spot·att·V·ks·Ls·S          ",
            )
        };
        let _ = writeln!(s, "    ambient  {ambient}  = {}", v3(l.ambient));
        let _ = writeln!(s, "    diffuse  {diffuse}  = {}", v3(l.diffuse));
        let _ = writeln!(s, "    specular {specular}  = {}", v3(l.specular));
    }
    match e.fog {
        None => {
            let _ = writeln!(s, "\nI = {} (the pixel: {})", v3(e.sum()), v3(e.rgb));
        }
        Some(f) => {
            let _ = writeln!(
                s,
                "\nI = {}\nfog: f = {}, (1 − f)·C_fog = {}, rgb = f·I + (1 − f)·C_fog = {} (the pixel: {})",
                v3(sf.unfogged()),
                num(f.factor),
                v3(f.color),
                v3(e.sum()),
                v3(e.rgb)
            );
        }
    }
    s
}

fn jnum(x: f32) -> String {
    if x.is_finite() {
        format!("{x:?}")
    } else {
        "null".into()
    }
}

/// A JSON string: quotes, backslashes and control characters escaped.
fn jstr(t: &str) -> String {
    let mut o = String::from("\"");
    for c in t.chars() {
        match c {
            '"' => o.push_str("\\\""),
            '\\' => o.push_str("\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(o, "\\u{:04x}", c as u32);
            }
            c => o.push(c),
        }
    }
    o.push('"');
    o
}

fn jv3(v: Vec3A) -> String {
    format!("[{}, {}, {}]", jnum(v.x), jnum(v.y), jnum(v.z))
}

/// One JSON object; see docs/explain.md for the keys.
pub fn json(e: &Explanation) -> String {
    let mut s = String::from("{\n");
    let _ = writeln!(s, "  \"pixel\": [{}, {}],", e.x, e.y);
    let _ = writeln!(s, "  \"rgb\": {},", jv3(e.rgb));
    let fog = match e.fog {
        None => "null".to_string(),
        Some(f) => format!(
            "{{\"factor\": {}, \"color\": {}}}",
            jnum(f.factor),
            jv3(f.color)
        ),
    };
    let _ = writeln!(s, "  \"fog\": {fog},");
    let model = match e.specular_model {
        SpecularModel::Blinn => "blinn",
        SpecularModel::Phong => "phong",
    };
    let _ = writeln!(s, "  \"specular_model\": \"{model}\",");
    let Some(sf) = &e.surface else {
        let _ = writeln!(
            s,
            "  \"object\": null,\n  \"point\": null,\n  \"normal\": null,\n  \"background\": {},\n  \"emission\": [0.0, 0.0, 0.0],\n  \"global_ambient\": [0.0, 0.0, 0.0],\n  \"lights\": []\n}}",
            jv3(e.background)
        );
        return s;
    };
    let shading = match sf.shading {
        ShadingMode::Flat => "flat",
        ShadingMode::Gouraud => "gouraud",
        ShadingMode::Phong => "phong",
    };
    let _ = writeln!(s, "  \"object\": {},", sf.object);
    if let Some(n) = &e.names {
        let _ = writeln!(
            s,
            "  \"object_name\": {},",
            jstr(n.object(sf.object).unwrap_or(""))
        );
        let _ = writeln!(
            s,
            "  \"material_name\": {},",
            jstr(&n.material(sf.material_index))
        );
    }
    let _ = writeln!(s, "  \"object_kind\": \"{}\",", sf.object_kind);
    let _ = writeln!(s, "  \"material\": {},", sf.material_index);
    let _ = writeln!(s, "  \"shading\": \"{shading}\",");
    let _ = writeln!(s, "  \"t\": {},", jnum(sf.t));
    let _ = writeln!(s, "  \"point\": {},", jv3(sf.point));
    let _ = writeln!(s, "  \"normal\": {},", jv3(sf.normal));
    let _ = writeln!(s, "  \"v\": {},", jv3(sf.v));
    let evaluated = match &sf.evaluated {
        Evaluated::Point => "{\"at\": \"point\"}".to_string(),
        Evaluated::Face { centroid } => {
            format!("{{\"at\": \"centroid\", \"point\": {}}}", jv3(*centroid))
        }
        Evaluated::Vertices { b, corners } => {
            let list: Vec<String> = corners
                .iter()
                .zip(b)
                .map(|(c, &w)| {
                    format!(
                        "{{\"point\": {}, \"normal\": {}, \"v\": {}, \"b\": {}}}",
                        jv3(c.point),
                        jv3(c.normal),
                        jv3(c.v),
                        jnum(w)
                    )
                })
                .collect();
            format!(
                "{{\"at\": \"vertices\", \"vertices\": [{}]}}",
                list.join(", ")
            )
        }
    };
    let _ = writeln!(s, "  \"evaluated\": {evaluated},");
    let _ = writeln!(s, "  \"emission\": {},", jv3(sf.emission));
    let _ = writeln!(s, "  \"global_ambient\": {},", jv3(sf.global_ambient));
    s.push_str("  \"lights\": [");
    for (k, l) in sf.lights.iter().enumerate() {
        if k > 0 {
            s.push(',');
        }
        let (hr, cos) = match e.specular_model {
            SpecularModel::Blinn => ("h", "n_dot_h"),
            SpecularModel::Phong => ("r", "r_dot_v"),
        };
        let at = |a: &LightAt| {
            format!(
                "\"l\": {}, \"distance\": {}, \"attenuation\": {}, \"spot\": {}, \"n_dot_l\": {}, \"{hr}\": {}, \"{cos}\": {}, \"specular_base\": {}, \"ks\": {}",
                jv3(a.l),
                a.distance.map_or("null".into(), jnum),
                jnum(a.attenuation),
                jnum(a.spot),
                jnum(a.n_dot_l),
                jv3(a.h_or_r),
                if a.cos_specular.is_finite() {
                    format!("{:?}", a.cos_specular)
                } else {
                    "null".into()
                },
                jnum(a.specular_base),
                jv3(a.ks)
            )
        };
        let own = LightAt {
            l: l.l,
            distance: l.distance,
            attenuation: l.attenuation,
            spot: l.spot,
            n_dot_l: l.n_dot_l,
            h_or_r: l.h_or_r,
            cos_specular: l.cos_specular,
            specular_base: l.specular_base,
            ks: l.ks,
        };
        let vertices = match &l.vertices {
            None => "null".to_string(),
            Some(vs) => {
                let list: Vec<String> = vs
                    .iter()
                    .map(|v| {
                        format!(
                            "{{{}, \"ambient\": {}, \"diffuse\": {}, \"specular\": {}}}",
                            at(&v.at),
                            jv3(v.ambient),
                            jv3(v.diffuse),
                            jv3(v.specular)
                        )
                    })
                    .collect();
                format!("[{}]", list.join(", "))
            }
        };
        let _ = write!(
            s,
            "\n    {{\"light\": {}, \"kind\": \"{}\", \"La\": {}, \"Ld\": {}, \"Ls\": {}, {}, \"self_l\": {}, \"self_n_dot_l\": {}, \"vertices\": {vertices}, \"visibility\": {}, \"shadow\": \"{}\", \"occluder\": {}, \"ambient\": {}, \"diffuse\": {}, \"specular\": {}}}",
            l.light,
            l.kind,
            jv3(l.colors[0]),
            jv3(l.colors[1]),
            jv3(l.colors[2]),
            at(&own),
            jv3(l.self_l),
            jnum(l.self_n_dot_l),
            l.visibility as u32,
            shadow_name(l.shadow),
            l.occluder.map_or("null".into(), |o| o.to_string()),
            jv3(l.ambient),
            jv3(l.diffuse),
            jv3(l.specular),
        );
    }
    s.push_str(if sf.lights.is_empty() {
        "]\n}\n"
    } else {
        "\n  ]\n}\n"
    });
    s
}
