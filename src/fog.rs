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
//! The fogged colour is `f·C + (1 − f)·fog_color` (GL 1.x spec §3.10).

use glam::Vec3A;

use crate::scene_file::FogModeDesc;

/// Compiled fog settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fog {
    pub mode: FogModeDesc,
    pub color: Vec3A,
    pub start: f32,
    pub end: f32,
    pub density: f32,
    pub background: bool,
}

impl Fog {
    /// The blend factor f ∈ [0, 1] at distance `z` (f = 1: no fog); `z = ∞` gives 0.
    #[inline]
    pub fn factor(&self, z: f32) -> f32 {
        let f = match self.mode {
            FogModeDesc::Linear => {
                if z.is_infinite() {
                    0.0
                } else {
                    (self.end - z) / (self.end - self.start)
                }
            }
            FogModeDesc::Exp => (-self.density * z).exp(),
            FogModeDesc::Exp2 => {
                let dz = self.density * z;
                (-(dz * dz)).exp()
            }
        };
        if f.is_nan() { 0.0 } else { f.clamp(0.0, 1.0) }
    }
}
