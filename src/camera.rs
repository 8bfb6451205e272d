//! The pinhole (perspective) or orthographic camera: pixel (x, y, sample) → primary ray.
//!
//! ```toml
//! [camera]
//! eye = [0, 1, 5]
//! look_at = [0, 0, 0]
//! up = [0, 1, 0]                # default
//! fov_y = 40                    # full vertical angle in degrees, (0, 180); perspective
//! # projection = "orthographic" # then: height = 4 (world units of the view's height)
//! ```
//!
//! Pixel (0, 0) is the top-left one. A film position `(fx, fy)` in pixels (the centre of pixel (x, y) is
//! `(x + 0.5, y + 0.5)`) maps to `ndc = (2·fx/W − 1, 1 − 2·fy/H)`; perspective rays leave the eye toward
//! `forward + ndc.x·tan(fov_y/2)·aspect·right + ndc.y·tan(fov_y/2)·up`, orthographic rays leave
//! `eye + ndc.x·(height/2)·aspect·right + ndc.y·(height/2)·up` along `forward`.

use glam::Vec3A;

use crate::geometry::Ray;

/// The least sine of the angle between `up` and the view direction (about 0.057°): nearer, the
/// rounding error of the cross product (≈ 1e-7) would turn the image by more than 1e-4 rad.
pub const MIN_UP_ANGLE_SIN: f32 = 1e-3;

/// Projection with its cached half extents.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// `tan(fov_y / 2)`
    Perspective { tan_half_fov: f32 },
    /// Half the view height in world units.
    Orthographic { half_height: f32 },
}

/// A compiled camera with an orthonormal frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: Vec3A,
    /// Unit view direction.
    pub forward: Vec3A,
    pub right: Vec3A,
    pub up: Vec3A,
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// Frame from eye, look-at and up. An error if eye = look_at, up is zero, or up lies within
    /// [`MIN_UP_ANGLE_SIN`] of the view direction.
    pub fn new(
        eye: Vec3A,
        look_at: Vec3A,
        up: Vec3A,
        projection: Projection,
        width: u32,
        height: u32,
    ) -> Result<Camera, String> {
        let forward = (look_at - eye)
            .try_normalize()
            .ok_or("eye and look_at must differ (the view direction would be zero)")?;
        let up_length = up.length();
        if !(up_length > 0.0) {
            return Err("up must not be zero-length".into());
        }
        // |forward × up| / |up| = sin of the angle between them. Rounding leaves a tiny non-zero cross
        // product for an up exactly along the view, whose direction (the image's roll) is noise.
        let side = forward.cross(up);
        let sin = side.length() / up_length;
        if !(sin >= MIN_UP_ANGLE_SIN) {
            return Err(format!(
                "up must not be parallel to the view direction (look_at − eye): the angle between them is {:.2e}°, at least {:.3}° is needed",
                sin.min(1.0).asin().to_degrees(),
                MIN_UP_ANGLE_SIN.asin().to_degrees()
            ));
        }
        let right = side
            .try_normalize()
            .ok_or("up must not be parallel to the view direction")?;
        let up = right.cross(forward);
        Ok(Camera {
            eye,
            forward,
            right,
            up,
            projection,
            width,
            height,
        })
    }

    /// The ray through film position `(fx, fy)`, in pixels from the top-left corner.
    #[inline]
    pub fn ray(&self, fx: f32, fy: f32) -> Ray {
        let aspect = self.width as f32 / self.height as f32;
        let nx = 2.0 * fx / self.width as f32 - 1.0;
        let ny = 1.0 - 2.0 * fy / self.height as f32;
        match self.projection {
            Projection::Perspective { tan_half_fov } => {
                let d = self.forward
                    + self.right * (nx * tan_half_fov * aspect)
                    + self.up * (ny * tan_half_fov);
                Ray {
                    origin: self.eye,
                    dir: d.normalize(),
                }
            }
            Projection::Orthographic { half_height } => {
                let o = self.eye
                    + self.right * (nx * half_height * aspect)
                    + self.up * (ny * half_height);
                Ray {
                    origin: o,
                    dir: self.forward,
                }
            }
        }
    }

    /// The viewer direction OpenGL uses with `local_viewer = false`: the camera's backward axis.
    pub fn backward(&self) -> Vec3A {
        -self.forward
    }
}
