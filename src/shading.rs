//! The lighting equation, evaluated at one surface point, returning its named terms.
//!
//! OpenGL 1.x fixed-function lighting (GL 1.5 spec §2.14.1), per RGB channel, without clamping, plus a
//! shadow-ray verdict `V_i` per light:
//!
//! ```text
//! I = ke + ka·Lag + Σ_i spot_i · att_i · [ ka·La_i + V_i · ( kd·Ld_i·max(n·l_i, 0) + ks·Ls_i·S_i ) ]
//! S_i = max(n·h_i, 0)^α, h_i = normalize(l_i + v)      (specular_model = "blinn", GL's choice)
//! S_i = max(r_i·v, 0)^α, r_i = 2(n·l_i)n − l_i         (specular_model = "phong")
//! S_i = 0 where n·l_i ≤ 0;  0^0 = 1 (shininess 0 gives S = 1 wherever n·l > 0)
//! ks = ks(θ_i) = ks + (1 − ks)(1 − n·l_i)^5           (specular_weight = "schlick"; else constant)
//! ```
//!
//! The terms are returned apart — emission (ke), ambient (ka·Lag + Σ spot·att·ka·La), diffuse and
//! specular — and add up to the pixel's value.

use glam::Vec3A;

use crate::lights::{Incident, Light};
use crate::material::Material;
use crate::scene::Lighting;
use crate::scene_file::SpecularModel;

/// The terms of the equation at one point; `total()` is the radiance written to the image.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Terms {
    pub emission: Vec3A,
    pub ambient: Vec3A,
    pub diffuse: Vec3A,
    pub specular: Vec3A,
}

impl Terms {
    pub fn total(&self) -> Vec3A {
        self.emission + self.ambient + self.diffuse + self.specular
    }
}

/// One light's unshadowed terms at a point, each already multiplied by `spot·att`:
/// ambient `ka·La`, diffuse `kd·Ld·max(n·l, 0)`, specular `ks(θ)·Ls·S`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LightTerms {
    pub ambient: Vec3A,
    pub diffuse: Vec3A,
    pub specular: Vec3A,
}

impl LightTerms {
    /// The light's contribution with shadow-ray verdict `vis`: ambient is never shadowed.
    #[inline]
    pub fn with_visibility(&self, vis: f32) -> Vec3A {
        self.ambient + (self.diffuse + self.specular) * vis
    }

    /// Weighted sum, for interpolating cached vertex values.
    #[inline]
    pub fn blend(t: [&LightTerms; 3], b: [f32; 3]) -> LightTerms {
        LightTerms {
            ambient: t[0].ambient * b[0] + t[1].ambient * b[1] + t[2].ambient * b[2],
            diffuse: t[0].diffuse * b[0] + t[1].diffuse * b[1] + t[2].diffuse * b[2],
            specular: t[0].specular * b[0] + t[1].specular * b[1] + t[2].specular * b[2],
        }
    }
}

/// A light evaluated at a point: what arrives, the cosine, and the unshadowed terms.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightEval {
    pub incident: Incident,
    /// `n·l` with the shading normal.
    pub n_dot_l: f32,
    /// False where the light sends nothing here (spot·att = 0, or no diffuse and no specular colour).
    pub reaches: bool,
    pub terms: LightTerms,
}

/// Evaluates one light at `p` with unit shading normal `n` and unit viewer direction `v`, unshadowed.
#[inline]
pub fn eval_light(
    lighting: &Lighting,
    light: &Light,
    m: &Material,
    p: Vec3A,
    n: Vec3A,
    v: Vec3A,
) -> LightEval {
    // 1. Direction, distance, attenuation and spot factor of this light at p.
    let incident = light.illuminate(p);
    let k = incident.spot * incident.attenuation;
    let n_dot_l = n.dot(incident.l);
    let reaches = k != 0.0 && (light.diffuse != Vec3A::ZERO || light.specular != Vec3A::ZERO);
    let mut terms = LightTerms::default();
    if k == 0.0 {
        return LightEval {
            incident,
            n_dot_l,
            reaches,
            terms,
        };
    }
    // 2. The light's ambient term, never shadowed.
    terms.ambient = m.ambient * light.ambient * k;
    // 3. Lambert's cosine; facing away: no diffuse, no specular (self shadow).
    if n_dot_l > 0.0 {
        terms.diffuse = m.diffuse * light.diffuse * (n_dot_l * k);
        // 4. The specular lobe, weighted by ks or W(θ).
        if m.has_specular() {
            let s = specular_factor(
                lighting.specular_model,
                n,
                incident.l,
                v,
                n_dot_l,
                m.shininess,
            );
            terms.specular = m.specular_at(n_dot_l) * light.specular * (s * k);
        }
    }
    LightEval {
        incident,
        n_dot_l,
        reaches,
        terms,
    }
}

/// [`eval_light`] for a material without a specular lobe ([`Material::has_specular`] false): the same
/// values, without the lobe (which [`eval_light`] skips for such materials as well).
#[inline]
pub fn eval_light_diffuse(light: &Light, m: &Material, p: Vec3A, n: Vec3A) -> LightEval {
    debug_assert!(!m.has_specular());
    let incident = light.illuminate(p);
    let k = incident.spot * incident.attenuation;
    let n_dot_l = n.dot(incident.l);
    let reaches = k != 0.0 && (light.diffuse != Vec3A::ZERO || light.specular != Vec3A::ZERO);
    let mut terms = LightTerms::default();
    if k != 0.0 {
        terms.ambient = m.ambient * light.ambient * k;
        if n_dot_l > 0.0 {
            terms.diffuse = m.diffuse * light.diffuse * (n_dot_l * k);
        }
    }
    LightEval {
        incident,
        n_dot_l,
        reaches,
        terms,
    }
}

/// The light-independent terms: emission `ke` and the global ambient `ka·Lag`.
#[inline]
pub fn base_terms(lighting: &Lighting, m: &Material) -> Terms {
    Terms {
        emission: m.emission,
        ambient: m.ambient * lighting.global_ambient,
        ..Terms::default()
    }
}

/// Evaluates the equation at `p` with unit shading normal `n` and unit viewer direction `v`.
///
/// `visibility(i, incident)` is asked for light `i` only where its diffuse or specular term can be
/// non-zero (spot·att > 0 and n·l > 0), so shadow rays are cast only where they matter; it returns
/// `V_i` ∈ [0, 1].
#[inline]
pub fn shade(
    lighting: &Lighting,
    lights: &[Light],
    m: &Material,
    p: Vec3A,
    n: Vec3A,
    v: Vec3A,
    mut visibility: impl FnMut(usize, &Incident) -> f32,
) -> Terms {
    let mut terms = base_terms(lighting, m);
    for (i, light) in lights.iter().enumerate() {
        let e = eval_light(lighting, light, m, p, n, v);
        terms.ambient += e.terms.ambient;
        if e.n_dot_l <= 0.0 || (e.terms.diffuse == Vec3A::ZERO && e.terms.specular == Vec3A::ZERO) {
            continue;
        }
        let vis = visibility(i, &e.incident);
        terms.diffuse += e.terms.diffuse * vis;
        terms.specular += e.terms.specular * vis;
    }
    terms
}

/// `S` for a light with `n·l > 0`: Blinn's `max(n·h, 0)^α` or Phong's `max(r·v, 0)^α`.
#[inline]
pub fn specular_factor(
    model: SpecularModel,
    n: Vec3A,
    l: Vec3A,
    v: Vec3A,
    n_dot_l: f32,
    shininess: f32,
) -> f32 {
    // In f64: cos^α multiplies the f32 rounding of cos (≈ 6e-8) α-fold, 7e-5 relative at α = 10000;
    // in f64 the result is within 2e-6 of exact for every bundled and hard scene (tests/hard_cases.rs).
    let (n, l, v) = (n.as_dvec3(), l.as_dvec3(), v.as_dvec3());
    let cos = match model {
        SpecularModel::Blinn => n.dot((l + v).normalize_or_zero()),
        SpecularModel::Phong => (n * (2.0 * n_dot_l as f64) - l).dot(v),
    };
    cos.max(0.0).powf(shininess as f64) as f32
}
