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
//! ```

use glam::Vec3A;

/// How a mesh is shaded: `Flat` (the equation once per face, at its centroid, with the face normal),
/// `Gouraud` (once per vertex, colours interpolated) or `Phong` (normals interpolated, the equation at
/// every hit). Analytic spheres and planes are always Phong-shaded.
pub type ShadingMode = crate::scene_file::ShadingDesc;

/// A material with OpenGL's parameter names; colours per RGB channel, unclamped.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub emission: Vec3A,
    pub ambient: Vec3A,
    pub diffuse: Vec3A,
    pub specular: Vec3A,
    pub shininess: f32,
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
        }
    }
}
