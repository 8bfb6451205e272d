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
//! Under flat and Gouraud shading the light terms are interpolated from the faces' or vertices'
//! values (as in the image); h/r and S are then shown at the pixel's point for reference only.

pub mod figure;
mod run;
pub use run::run;

use glam::Vec3A;
use std::fmt::Write;
use std::path::Path;

use crate::description::{LightKindDesc, SceneFile, SpecularModel};
use crate::error::{Error, Result};
use crate::geometry::Prim;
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
}

/// `rgb = f·I + color`, with `color = (1 − f)·C_fog`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FogTerm {
    pub factor: f32,
    pub color: Vec3A,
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
    pub point: Vec3A,
    /// The shading normal, toward the viewer when lighting is two-sided.
    pub normal: Vec3A,
    /// Toward the viewer.
    pub v: Vec3A,
    /// ke
    pub emission: Vec3A,
    /// ka·Lag
    pub global_ambient: Vec3A,
    pub lights: Vec<LightTerm>,
}

/// One light at the point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightTerm {
    pub light: u32,
    /// "directional", "point", "spot" or "headlight", as written in the scene.
    pub kind: &'static str,
    pub l: Vec3A,
    /// `None` for directional lights (infinitely far).
    pub distance: Option<f32>,
    pub attenuation: f32,
    pub spot: f32,
    /// n·l with the normal that decides "self" (the face normal under flat shading).
    pub n_dot_l: f32,
    /// Blinn's h = normalize(l + v) or Phong's r = 2(n·l)n − l.
    pub h_or_r: Vec3A,
    /// S = max(n·h, 0)^α or max(r·v, 0)^α; 0 where n·l ≤ 0.
    pub specular_base: f32,
    /// ks, or W(θ) with `specular_weight = "schlick"`.
    pub ks: Vec3A,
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
        let mut i = s.emission + s.global_ambient;
        for l in &s.lights {
            i += l.ambient + l.diffuse + l.specular;
        }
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
    let (ray, exact) = scene.primary_ray_exact(fx, fy);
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
    };
    let mut closest = crate::scene::Hits::default();
    let one = crate::scene::Rays::one(&ray, f32::INFINITY, None);
    scene.intersect(&one, &mut closest, &mut Default::default());
    let (Some(sh), Some(closest)) = (hit, closest.get(0)) else {
        return Ok(e);
    };
    // 3. What was hit (the same closest-hit query), and the material's own terms.
    let mut sp = scene.surface(&ray, &closest);
    scene.refine_surface(&mut sp, &exact);
    // The f64 normal and viewer the equation used (the normal turned as the sample's was).
    let n64 = if sh.n.dot(sp.n_shade) < 0.0 {
        -sp.n_shade64
    } else {
        sp.n_shade64
    };
    let (_, v64) = shading::viewer(&scene.lighting, &scene.camera, || (-ray.dir, -exact.1));
    let object_kind = match sp.prim {
        Prim::Triangle { .. } => "mesh",
        Prim::Sphere { .. } => "sphere",
        Prim::Plane { .. } => "plane",
    };
    let m = scene.materials[sp.material as usize];
    let base = shading::base_terms(&scene.lighting, &m);
    // 4. Per light: what arrives, the specular base, and the sample's own terms and verdict.
    let lights = scene
        .lights
        .iter()
        .zip(&samples)
        .enumerate()
        .map(|(i, (light, s))| {
            let inc64 = light.illuminate64(sp.p64);
            let inc = inc64.to_f32();
            let n_dot_l = s.n_dot_l;
            let l64 = inc64.l;
            let h_or_r = match scene.lighting.specular_model {
                SpecularModel::Blinn => (l64 + v64).normalize_or_zero(),
                SpecularModel::Phong => n64 * (2.0 * n64.dot(l64)) - l64,
            }
            .as_vec3a();
            let n_dot_l_shade = n64.dot(l64);
            let specular_base = if n_dot_l_shade > 0.0 {
                shading::specular_factor64(
                    scene.lighting.specular_model,
                    n64,
                    l64,
                    v64,
                    m.shininess,
                ) as f32
            } else {
                0.0
            };
            LightTerm {
                light: i as u32,
                kind: kinds.get(i).copied().unwrap_or("point"),
                l: inc.l,
                distance: inc.distance.is_finite().then_some(inc.distance),
                attenuation: inc.attenuation,
                spot: inc.spot,
                n_dot_l,
                h_or_r,
                specular_base,
                ks: m.specular_at64(n_dot_l_shade).as_vec3a(),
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
        shading: scene.object_shading[sp.object as usize],
        t: sh.t as f32,
        // World coordinates: the render origin added back.
        point: (sh.p.as_dvec3() + scene.origin).as_vec3a(),
        normal: sh.n,
        v: sh.v,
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

fn v3(v: Vec3A) -> String {
    format!("({:.6}, {:.6}, {:.6})", v.x, v.y, v.z)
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
                "fog at infinite distance: f = {:.6}, rgb = f·background + (1 − f)·C_fog = {}",
                f.factor,
                v3(e.sum())
            );
        }
        return s;
    };
    let m = &sf.material;
    let shading = match sf.shading {
        ShadingMode::Flat => "flat (terms from the face's centroid)",
        ShadingMode::Gouraud => "Gouraud (terms interpolated from the vertices)",
        ShadingMode::Phong => "Phong (the equation at this point)",
    };
    let _ = writeln!(
        s,
        "hit: object {} ({}), material {}, t = {:.6}, shading: {}",
        sf.object, sf.object_kind, sf.material_index, sf.t, shading
    );
    let _ = writeln!(
        s,
        "  P = {}\n  n = {}\n  v = {}",
        v3(sf.point),
        v3(sf.normal),
        v3(sf.v)
    );
    let _ = writeln!(
        s,
        "  ke = {}, ka = {}, kd = {}, ks = {}, α = {}{}",
        v3(m.emission),
        v3(m.ambient),
        v3(m.diffuse),
        v3(m.specular),
        m.shininess,
        if m.has_specular() && m.specular_weight == crate::material::SpecularWeight::Schlick {
            ", ks(θ) = W(θ) = ks + (1 − ks)(1 − cos θ)^5"
        } else {
            ""
        }
    );
    let (sname, sdef) = match e.specular_model {
        SpecularModel::Blinn => ("h", "h = normalize(l + v), S = max(n·h, 0)^α"),
        SpecularModel::Phong => ("r", "r = 2(n·l)n − l, S = max(r·v, 0)^α"),
    };
    let _ = writeln!(
        s,
        "\nI = ke + ka·Lag + Σ_i spot_i·att_i·[ka·La_i + V_i·(kd·Ld_i·max(n·l_i, 0) + ks·Ls_i·S_i)]   ({sdef})"
    );
    let _ = writeln!(s, "  ke     = {}", v3(sf.emission));
    let _ = writeln!(s, "  ka·Lag = {}", v3(sf.global_ambient));
    for l in &sf.lights {
        let d = l
            .distance
            .map_or("∞ (directional)".to_string(), |d| format!("{d:.6}"));
        let _ = writeln!(s, "light {} ({}):", l.light, l.kind);
        let _ = writeln!(
            s,
            "    l = {}, d = {d}, att = {:.6}, spot = {:.6}, n·l = {:.6}",
            v3(l.l),
            l.attenuation,
            l.spot,
            l.n_dot_l
        );
        let _ = writeln!(
            s,
            "    {sname} = {}, S = {:.6}, ks = {}",
            v3(l.h_or_r),
            l.specular_base,
            v3(l.ks)
        );
        let verdict = match l.shadow {
            ShadowClass::Lit => "lit: the shadow ray is free".to_string(),
            ShadowClass::SelfShadow => "self: the surface faces away (n·l ≤ 0)".to_string(),
            ShadowClass::Cast => match l.occluder {
                Some(o) => format!("cast: the shadow ray is blocked by object {o}"),
                None => "cast".to_string(),
            },
            ShadowClass::None => "none: no light arrives (spot·att = 0 or no colour)".to_string(),
        };
        let _ = writeln!(s, "    shadow: {verdict}; V = {}", l.visibility);
        let _ = writeln!(
            s,
            "    ambient  spot·att·ka·La                = {}",
            v3(l.ambient)
        );
        let _ = writeln!(
            s,
            "    diffuse  spot·att·V·kd·Ld·max(n·l, 0)  = {}",
            v3(l.diffuse)
        );
        let _ = writeln!(
            s,
            "    specular spot·att·V·ks·Ls·S            = {}",
            v3(l.specular)
        );
    }
    match e.fog {
        None => {
            let _ = writeln!(s, "\nI = {} (the pixel: {})", v3(e.sum()), v3(e.rgb));
        }
        Some(f) => {
            let _ = writeln!(
                s,
                "\nfog: f = {:.6}, rgb = f·I + (1 − f)·C_fog = {} (the pixel: {})",
                f.factor,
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
    let _ = writeln!(s, "  \"object_kind\": \"{}\",", sf.object_kind);
    let _ = writeln!(s, "  \"material\": {},", sf.material_index);
    let _ = writeln!(s, "  \"shading\": \"{shading}\",");
    let _ = writeln!(s, "  \"t\": {},", jnum(sf.t));
    let _ = writeln!(s, "  \"point\": {},", jv3(sf.point));
    let _ = writeln!(s, "  \"normal\": {},", jv3(sf.normal));
    let _ = writeln!(s, "  \"v\": {},", jv3(sf.v));
    let _ = writeln!(s, "  \"emission\": {},", jv3(sf.emission));
    let _ = writeln!(s, "  \"global_ambient\": {},", jv3(sf.global_ambient));
    s.push_str("  \"lights\": [");
    for (k, l) in sf.lights.iter().enumerate() {
        if k > 0 {
            s.push(',');
        }
        let hr = match e.specular_model {
            SpecularModel::Blinn => "h",
            SpecularModel::Phong => "r",
        };
        let _ = write!(
            s,
            "\n    {{\"light\": {}, \"kind\": \"{}\", \"l\": {}, \"distance\": {}, \"attenuation\": {}, \"spot\": {}, \"n_dot_l\": {}, \"{hr}\": {}, \"specular_base\": {}, \"ks\": {}, \"visibility\": {}, \"shadow\": \"{}\", \"occluder\": {}, \"ambient\": {}, \"diffuse\": {}, \"specular\": {}}}",
            l.light,
            l.kind,
            jv3(l.l),
            l.distance.map_or("null".into(), jnum),
            jnum(l.attenuation),
            jnum(l.spot),
            jnum(l.n_dot_l),
            jv3(l.h_or_r),
            jnum(l.specular_base),
            jv3(l.ks),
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
