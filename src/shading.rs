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
//!
//! The vectors of the equation are formed, normalised and dotted in f64 ([`eval_light64`]): the point
//! and the light's position are f64, so `l` is right even a micrometre above a surface, and `cos^α`
//! (specular) or `cos^e` (spot) do not multiply the f32 rounding of unit vectors' lengths α-fold.
//! The terms are rounded to f32 at the end.

use glam::{DVec3, Vec3A};

use crate::camera::{Camera, Projection};
use crate::description::SpecularModel;
use crate::lights::{Incident, Light, Lighting};
use crate::material::Material;

/// The terms of the equation at one point; `total()` is the radiance written to the image.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Terms {
    pub emission: Vec3A,
    pub ambient: Vec3A,
    pub diffuse: Vec3A,
    pub specular: Vec3A,
}

impl Terms {
    /// The sum of the terms, ((emission + ambient) + diffuse) + specular, each partial sum
    /// saturated at ±`f32::MAX` (finite terms never sum to an infinity).
    pub fn total(&self) -> Vec3A {
        saturate(saturate(saturate(self.emission + self.ambient) + self.diffuse) + self.specular)
    }

    /// Adds light terms `lt` with shadow-ray verdict `vis`: ambient always, diffuse and specular
    /// weighted by `vis`, each sum saturated.
    #[inline]
    pub fn add_light(&mut self, lt: &LightTerms, vis: f32) {
        self.ambient = saturate(self.ambient + lt.ambient);
        self.diffuse = saturate(self.diffuse + lt.diffuse * vis);
        self.specular = saturate(self.specular + lt.specular * vis);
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

/// Evaluates one light at `p` with unit shading normal `n` and unit viewer direction `v`, unshadowed:
/// [`eval_light64`] with the f32 point and vectors widened.
#[inline]
pub fn eval_light(
    lighting: &Lighting,
    light: &Light,
    m: &Material,
    p: Vec3A,
    n: Vec3A,
    v: Vec3A,
) -> LightEval {
    eval_light64::<true>(lighting, light, m, p.as_dvec3(), n.as_dvec3(), v.as_dvec3())
}

/// `x` rounded to f32, saturated at ±`f32::MAX`: a finite f64 never becomes an infinity (whose
/// product with a zero colour would be NaN).
#[inline(always)]
pub fn to_f32_saturated(x: f64) -> f32 {
    x.clamp(-(f32::MAX as f64), f32::MAX as f64) as f32
}

/// A colour product saturated at ±`f32::MAX` per channel (an f32 product of finite values can
/// overflow to an infinity). On finite values and infinities the same as [`saturate1`] per channel
/// (no NaN reaches it: every input is finite, and saturated sums never meet an ∞ − ∞).
#[inline(always)]
pub fn saturate(c: Vec3A) -> Vec3A {
    c.clamp(Vec3A::splat(-f32::MAX), Vec3A::splat(f32::MAX))
}

/// One channel of [`saturate`].
#[inline(always)]
pub fn saturate1(x: f32) -> f32 {
    x.clamp(-f32::MAX, f32::MAX)
}

/// Evaluates one light at the point `p64` (f64) with shading normal `n` and viewer direction `v`
/// (unit to f32 precision at least; the specular lobe renormalises them), unshadowed, in f64; the
/// terms are rounded to f32, saturated (a light 1e-25 from a surface with 1/d² gives a factor of
/// 1e50: the largest f32, not an infinity, and never 0·∞).
///
/// `SPEC = false` leaves the specular lobe out of the compiled code: the same values for a material
/// whose specular colour is zero ([`Material::has_specular`] false), which skips the lobe anyway.
#[inline]
pub fn eval_light64<const SPEC: bool>(
    lighting: &Lighting,
    light: &Light,
    m: &Material,
    p64: DVec3,
    n: DVec3,
    v: DVec3,
) -> LightEval {
    debug_assert!(SPEC || !m.has_specular());
    // 1. Direction, distance, attenuation and spot factor of this light at p.
    let inc = light.illuminate64(p64);
    let incident = inc.to_f32();
    let k = inc.spot * inc.attenuation;
    let n_dot_l = n.dot(inc.l);
    let reaches = light.reaches(k);
    let mut terms = LightTerms::default();
    if k != 0.0 {
        let kf = to_f32_saturated(k);
        // 2. The light's ambient term, never shadowed.
        terms.ambient = saturate(m.ambient * light.ambient * kf);
        // 3. Lambert's cosine; facing away: no diffuse, no specular (self shadow).
        if n_dot_l > 0.0 {
            terms.diffuse = saturate(m.diffuse * light.diffuse * to_f32_saturated(n_dot_l * k));
            // 4. The specular lobe, weighted by ks or W(θ) (W from the f64 cosine).
            if SPEC && m.has_specular() {
                terms.specular = specular_term(lighting, light, m, n, inc.l, v, n_dot_l, k);
            }
        }
    }
    LightEval {
        incident,
        n_dot_l: n_dot_l as f32,
        reaches,
        terms,
    }
}

/// A light's specular term `ks(θ)·Ls·S·(spot·att)` at a point with shading normal `n`, unit `l`
/// toward the light and `v` toward the viewer, where `n·l` (`n_dot_l`) is positive and
/// `spot·att = k` is not 0, saturated ([`eval_light64`]'s step 4, W(θ) from the f64 cosine; the per-pixel path's lanes call it for the
/// lights they light).
#[inline]
#[allow(clippy::too_many_arguments)]
pub fn specular_term(
    lighting: &Lighting,
    light: &Light,
    m: &Material,
    n: DVec3,
    l: DVec3,
    v: DVec3,
    n_dot_l: f64,
    k: f64,
) -> Vec3A {
    let s = specular_factor64(lighting.specular_model, n, l, v, m.shininess);
    let ks = m.specular_at64(n_dot_l).as_vec3a();
    saturate(ks * light.specular * to_f32_saturated(s * k))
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

/// The viewer direction `v` at a shaded point (unit, toward the viewer), in f32 and in f64.
///
/// With `local_viewer` and a perspective camera it points toward the eye: `toward_eye()` gives it, as
/// the caller has it (the primary ray reversed at a pixel, `eye − p` normalised at a flat face or
/// Gouraud vertex). Otherwise it is OpenGL's infinite viewer, the camera's backward axis: an
/// orthographic camera's eye is at infinity, and its primary rays all run along the forward axis,
/// so reversing them gives these same bits.
#[inline]
pub fn viewer(
    lighting: &Lighting,
    camera: &Camera,
    toward_eye: impl FnOnce() -> (Vec3A, DVec3),
) -> (Vec3A, DVec3) {
    if lighting.local_viewer && matches!(camera.projection, Projection::Perspective { .. }) {
        toward_eye()
    } else {
        (camera.backward(), -camera.exact.forward)
    }
}

/// `S` for a light with `n·l > 0`, Blinn's `max(n·h, 0)^α` or Phong's `max(r·v, 0)^α`, in f64 from
/// `n`, `l`, `v` unit to f32 precision at least: each is renormalised in f64 first,
/// because cos^α multiplies a relative error of the cosine α-fold, and an f32 unit vector's length is
/// off by up to 6e-8 (4e-3 relative at α = 10000 in Phong's r·v).
#[inline]
pub fn specular_factor64(
    model: SpecularModel,
    n: DVec3,
    l: DVec3,
    v: DVec3,
    shininess: f32,
) -> f64 {
    let (n, l, v) = (
        n.normalize_or_zero(),
        l.normalize_or_zero(),
        v.normalize_or_zero(),
    );
    let cos = match model {
        SpecularModel::Blinn => n.dot((l + v).normalize_or_zero()),
        SpecularModel::Phong => (n * (2.0 * n.dot(l)) - l).dot(v),
    };
    cos.max(0.0).powf(shininess as f64)
}
