//! The compiled variants of the per-pixel path: which parts of the lighting model a render needs
//! ([`Features`], one bit each), which code it runs ([`RenderPath`]), and `with_features!`, the one
//! dispatch from a render's bits to the variant compiled for them.

use crate::aov::Layout;
use crate::integrator::vertex_shading::VertexShading;
use crate::scene::Scene;
use crate::shadows::Illustrate;

/// The parts of the lighting model a render needs, decided once per render from the scene and the
/// options, so that the per-pixel code does no work for what the scene does not use. Each flag that
/// is off selects a compiled variant of the path that leaves that part out; [`Features::ALL`] is the
/// general path. Every variant gives bit-identical pixels and layers to the general path: a part is
/// left out only where the general path computes exact zeros or unused values with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Features {
    /// Some material has a non-zero specular colour (else the specular lobe is never evaluated).
    pub specular: bool,
    /// `[fog]` is set.
    pub fog: bool,
    /// Layers or an illustration are asked for (else no per-sample bookkeeping of terms, normals,
    /// depth and per-light classes).
    pub layers: bool,
    /// Some mesh is flat- or Gouraud-shaded (else no lookup in the per-face/per-vertex tables).
    pub vertex: bool,
    /// Some light casts shadows (else no shadow-ray setup at all).
    pub shadows: bool,
}

impl Features {
    /// Everything: the general path.
    pub const ALL: Features = Features {
        specular: true,
        fog: true,
        layers: true,
        vertex: true,
        shadows: true,
    };

    /// What `scene` rendered with these layers and illustration needs.
    /// Attenuation `[1, 0, 0]` and lights without a spot cone need no flag: `Light::illuminate64`
    /// already skips both per light.
    pub fn of(
        scene: &Scene,
        layout: &Layout,
        illustrate: Option<Illustrate>,
        vertex: &VertexShading,
    ) -> Features {
        Features {
            specular: scene.materials.iter().any(|m| m.has_specular()),
            fog: scene.fog.is_some(),
            layers: !layout.aovs.is_empty() || illustrate.is_some(),
            vertex: vertex.any(),
            shadows: scene.lights.iter().any(|l| l.shadows),
        }
    }

    /// The variant's index: one bit per flag.
    pub(crate) fn bits(self) -> u8 {
        self.specular as u8
            | (self.fog as u8) << 1
            | (self.layers as u8) << 2
            | (self.vertex as u8) << 3
            | (self.shadows as u8) << 4
    }
}

/// Feature-flag bits of the compiled variants (see [`Features::bits`]).
pub(crate) const F_SPEC: u8 = 1;
pub(crate) const F_FOG: u8 = 2;
pub(crate) const F_LAYERS: u8 = 4;
pub(crate) const F_VERTEX: u8 = 8;
pub(crate) const F_SHADOWS: u8 = 16;
pub(crate) const F_ALL: u8 = F_SPEC | F_FOG | F_LAYERS | F_VERTEX | F_SHADOWS;

/// Evaluates `$body` with the constant `$f` set to the feature bits `$bits`, so that the generic
/// code in `$body` is compiled once per variant and picked once per call.
macro_rules! with_features {
    ($bits:expr, $f:ident => $body:expr) => {
        with_features!(@variants $bits, $f, $body;
            0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31)
    };
    (@variants $bits:expr, $f:ident, $body:expr; $($b:literal)*) => {
        match $bits {
            $($b => {
                const $f: u8 = $b;
                $body
            })*
            _ => unreachable!("feature bits above {}", $crate::integrator::variants::F_ALL),
        }
    };
}
pub(crate) use with_features;

/// Which per-pixel code a render runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RenderPath {
    /// The variant specialised to what the scene uses (the default).
    #[default]
    Specialised,
    /// The general path with every part of the model evaluated (for A/B timing and for the test
    /// that both give identical images). The environment variable `PHONGRT_GENERAL_PATH=1` selects
    /// it for every render.
    General,
}

impl RenderPath {
    /// `General` when `PHONGRT_GENERAL_PATH` is set to anything but "" or "0", else `Specialised`.
    pub fn from_env() -> RenderPath {
        match std::env::var_os("PHONGRT_GENERAL_PATH") {
            Some(v) if !v.is_empty() && v != "0" => RenderPath::General,
            _ => RenderPath::Specialised,
        }
    }
}
