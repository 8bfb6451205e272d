//! OpenGL fog, applied to the beauty image by the distance `z` along the primary ray.
//!
//! ```toml
//! [fog]
//! mode = "exp"          # "linear" | "exp" (default) | "exp2"
//! color = [0, 0, 0]     # default black
//! start = 0             # linear: f = (end − z)/(end − start), clamped to [0, 1]
//! end = 1
//! density = 1           # exp: f = e^(−density·z); exp2: f = e^(−(density·z)²)
//! background = false    # true: the background is fogged as at infinite distance (f = 0)
//! ```
//!
//! The fogged colour is `f·C + (1 − f)·fog_color` (GL 1.x spec §3.10). `start` and `end` are for linear
//! fog only, `density` for exp and exp2 only: a key that the chosen mode ignores is an error, since it
//! means the file does not do what its writer thought.
//!
//! In f64 throughout: the parameters as written, the distance `z` (the f64 hit's), the factor, `1 − f`
//! and the blend, rounded to f32 once ([`Fog::blend`]). A linear band of 1e-6 at z = 1000 or a density
//! of 1e-9 then shades as written, where f32 made a hard disc of the one and lost half the digits of
//! `1 − f` in the other.

use glam::{DVec3, Vec3A};

use crate::description::{FogDesc, FogModeDesc};

/// GL's fog factor f of the eye distance z: linear (end − z)/(end − start), exp e^(−density·z),
/// exp2 e^(−(density·z)²).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FogMode {
    Linear,
    Exp,
    Exp2,
}

impl From<FogModeDesc> for FogMode {
    fn from(d: FogModeDesc) -> FogMode {
        match d {
            FogModeDesc::Linear => FogMode::Linear,
            FogModeDesc::Exp => FogMode::Exp,
            FogModeDesc::Exp2 => FogMode::Exp2,
        }
    }
}

/// Compiled fog settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fog {
    pub mode: FogMode,
    pub color: Vec3A,
    pub start: f64,
    pub end: f64,
    pub density: f64,
    pub background: bool,
}

impl Fog {
    /// Checks `[fog]` and caches its values; the message names the offending key.
    pub fn compile(desc: &FogDesc) -> Result<Fog, String> {
        let mode_name = match desc.mode {
            FogModeDesc::Linear => "linear",
            FogModeDesc::Exp => "exp",
            FogModeDesc::Exp2 => "exp2",
        };
        let foreign: &[(&str, bool)] = match desc.mode {
            FogModeDesc::Linear => &[("density", desc.density.is_some())],
            FogModeDesc::Exp | FogModeDesc::Exp2 => {
                &[("start", desc.start.is_some()), ("end", desc.end.is_some())]
            }
        };
        if let Some((key, _)) = foreign.iter().find(|(_, given)| *given) {
            let hint = if *key == "density" {
                "density is for mode = \"exp\" or \"exp2\""
            } else {
                "start and end are for mode = \"linear\" (the default mode is \"exp\")"
            };
            return Err(format!(
                "key `{key}` does not apply to mode = \"{mode_name}\" ({hint})"
            ));
        }
        let start = desc.start.map_or(0.0, |x| x.0);
        let end = desc.end.map_or(1.0, |x| x.0);
        let density = desc.density.map_or(1.0, |x| x.0);
        if desc.mode == FogModeDesc::Linear && end == start {
            return Err("linear fog needs end ≠ start".into());
        }
        if density < 0.0 {
            return Err(format!("density must be ≥ 0, got {density}"));
        }
        Ok(Fog {
            mode: desc.mode.into(),
            color: Vec3A::new(
                desc.color[0].f32(),
                desc.color[1].f32(),
                desc.color[2].f32(),
            ),
            start,
            end,
            density,
            background: desc.background,
        })
    }

    /// The blend factor f ∈ [0, 1] at distance `z` (f = 1: no fog); `z = ∞` gives 0.
    #[inline]
    pub fn factor(&self, z: f64) -> f64 {
        let f = match self.mode {
            FogMode::Linear => {
                if z.is_infinite() {
                    0.0
                } else {
                    (self.end - z) / (self.end - self.start)
                }
            }
            FogMode::Exp => (-self.density * z).exp(),
            FogMode::Exp2 => {
                let dz = self.density * z;
                (-(dz * dz)).exp()
            }
        };
        if f.is_nan() { 0.0 } else { f.clamp(0.0, 1.0) }
    }

    /// `f·c + (1 − f)·color` for a surface colour `c` (f64) and factor `f`, rounded once.
    #[inline]
    pub fn blend(&self, c: DVec3, f: f64) -> Vec3A {
        (c * f + self.color.as_dvec3() * (1.0 - f)).as_vec3a()
    }

    /// `(1 − f)·color`, the fog's own share (the `fog` layer), rounded once.
    #[inline]
    pub fn share(&self, f: f64) -> Vec3A {
        (self.color.as_dvec3() * (1.0 - f)).as_vec3a()
    }
}
