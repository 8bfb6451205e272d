//! OpenGL fixed-function materials.
//!
//! ```toml
//! [[material]]
//! name = "plastic"
//! emission = [0, 0, 0]        # ke, default 0
//! ambient = [0.2, 0.2, 0.2]   # ka, default 0.2
//! diffuse = [0.8, 0.8, 0.8]   # kd, default 0.8
//! specular = [0, 0, 0]        # ks, default 0
//! shininess = 0               # α ≥ 0, default 0 (no upper limit, unlike GL's 128)
//! specular_weight = "constant" # or "schlick": k_s(θ) = ks + (1 − ks)(1 − cos θ)^5, default "constant"
//! ```
//!
//! `specular_weight = "schlick"` is Watt & Watt's W(θ) (the specular reflectance rising toward grazing
//! incidence) in Schlick's approximation, per RGB channel, with θ the angle of incidence,
//! `cos θ = max(n·l, 0)`. With `ks = 0` it still reflects near grazing incidence: W(θ) = (1 − cos θ)^5.

use glam::{DVec3, Vec3A};

pub use crate::description::SpecularWeight;
use crate::description::{MaterialDesc, vec3a};

/// How a mesh is shaded: `Flat` (the equation once per face, at its centroid, with the face normal),
/// `Gouraud` (once per vertex, colours interpolated) or `Phong` (normals interpolated, the equation at
/// every hit). Analytic spheres and planes are always Phong-shaded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum ShadingMode {
    /// One normal per face; the equation once per face, at its centroid.
    Flat,
    /// The equation once per vertex; colours interpolated.
    Gouraud,
    /// Normals interpolated; the equation at every hit.
    #[default]
    Phong,
}

impl From<crate::description::ShadingDesc> for ShadingMode {
    fn from(d: crate::description::ShadingDesc) -> ShadingMode {
        use crate::description::ShadingDesc;
        match d {
            ShadingDesc::Flat => ShadingMode::Flat,
            ShadingDesc::Gouraud => ShadingMode::Gouraud,
            ShadingDesc::Phong => ShadingMode::Phong,
        }
    }
}

/// A material with OpenGL's parameter names; colours per RGB channel, unclamped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub emission: Vec3A,
    pub ambient: Vec3A,
    pub diffuse: Vec3A,
    pub specular: Vec3A,
    pub shininess: f32,
    /// Whether k_s is constant or W(θ).
    pub specular_weight: SpecularWeight,
}

impl Material {
    /// The material of a `[[material]]` table, OpenGL's defaults where a key is not set.
    pub fn compile(desc: &MaterialDesc) -> Result<Material, String> {
        if desc.name.is_empty() {
            return Err("name must not be empty".into());
        }
        let d = Material::default();
        let shininess = desc.shininess.map_or(d.shininess, |s| s.f32());
        if shininess < 0.0 {
            return Err(format!("shininess must be ≥ 0, got {shininess}"));
        }
        Ok(Material {
            emission: desc.emission.map_or(d.emission, vec3a),
            ambient: desc.ambient.map_or(d.ambient, vec3a),
            diffuse: desc.diffuse.map_or(d.diffuse, vec3a),
            specular: desc.specular.map_or(d.specular, vec3a),
            shininess,
            specular_weight: desc.specular_weight,
        })
    }

    /// The specular reflectance for incidence cosine `cos_theta` (n·l, clamped at 0 here): `ks`, or
    /// Schlick's `ks + (1 − ks)(1 − cos θ)^5` per channel.
    #[inline]
    pub fn specular_at(&self, cos_theta: f32) -> Vec3A {
        match self.specular_weight {
            SpecularWeight::Constant => self.specular,
            SpecularWeight::Schlick => {
                let x = 1.0 - cos_theta.clamp(0.0, 1.0);
                let x2 = x * x;
                self.specular + (Vec3A::ONE - self.specular) * (x2 * x2 * x)
            }
        }
    }

    /// [`Material::specular_at`] in f64: `1 − cos θ` is formed from the f64 cosine (in f32 it lost
    /// all but a few digits near normal incidence).
    #[inline]
    pub fn specular_at64(&self, cos_theta: f64) -> DVec3 {
        let ks = self.specular.as_dvec3();
        match self.specular_weight {
            SpecularWeight::Constant => ks,
            SpecularWeight::Schlick => {
                let x = 1.0 - cos_theta.clamp(0.0, 1.0);
                let x2 = x * x;
                ks + (DVec3::ONE - ks) * (x2 * x2 * x)
            }
        }
    }

    /// Whether the specular lobe can be non-zero for some angle of incidence.
    #[inline]
    pub fn has_specular(&self) -> bool {
        self.specular != Vec3A::ZERO || self.specular_weight == SpecularWeight::Schlick
    }
}

impl Default for Material {
    /// OpenGL 1.x's default material.
    fn default() -> Self {
        Material {
            emission: Vec3A::ZERO,
            ambient: Vec3A::splat(0.2),
            diffuse: Vec3A::splat(0.8),
            specular: Vec3A::ZERO,
            shininess: 0.0,
            specular_weight: SpecularWeight::Constant,
        }
    }
}
