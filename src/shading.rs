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
    // 1. Emission and the global ambient term.
    let mut terms = Terms {
        emission: m.emission,
        ambient: m.ambient * lighting.global_ambient,
        ..Terms::default()
    };
    let has_specular = m.specular != Vec3A::ZERO;
    for (i, light) in lights.iter().enumerate() {
        // 2. Direction, distance, attenuation and spot factor of this light at p.
        let inc = light.illuminate(p);
        let k = inc.spot * inc.attenuation;
        if k == 0.0 {
            continue;
        }
        // 3. The light's ambient term, never shadowed.
        terms.ambient += m.ambient * light.ambient * k;
        // 4. Lambert's cosine; facing away: no diffuse, no specular (self shadow).
        let n_dot_l = n.dot(inc.l);
        if n_dot_l <= 0.0 {
            continue;
        }
        // 5. The shadow ray's verdict.
        let vis = visibility(i, &inc);
        if vis == 0.0 {
            continue;
        }
        let kv = k * vis;
        terms.diffuse += m.diffuse * light.diffuse * (n_dot_l * kv);
        // 6. The specular lobe.
        if has_specular {
            let s = specular_factor(lighting.specular_model, n, inc.l, v, n_dot_l, m.shininess);
            terms.specular += m.specular * light.specular * (s * kv);
        }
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
    let cos = match model {
        SpecularModel::Blinn => n.dot((l + v).normalize_or_zero()),
        SpecularModel::Phong => (n * (2.0 * n_dot_l) - l).dot(v),
    };
    cos.max(0.0).powf(shininess)
}
