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
//!
//! The frame is kept in f64 as well ([`Camera::exact`]): primary rays are computed in f64 and rounded
//! to f32 once ([`Camera::ray64`]), so a narrow field of view or an eye far from the scene does not
//! lose the digits that the f32 sums `forward + x·right + y·up` would drop.

use glam::{DMat4, DVec3, DVec4, Vec3A};

use crate::description::{CameraDesc, ProjectionDesc, dvec3};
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

/// The camera frame in f64, in render coordinates (relative to the scene's render origin).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExactFrame {
    pub eye: DVec3,
    pub forward: DVec3,
    pub right: DVec3,
    pub up: DVec3,
    /// `tan(fov_y / 2)` or half the orthographic height.
    pub half_extent: f64,
    /// width / height, 2 / width and 2 / height.
    pub aspect: f64,
    pub two_over_w: f64,
    pub two_over_h: f64,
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
    /// The same frame in f64; the f32 fields are its roundings.
    pub exact: ExactFrame,
}

impl Camera {
    /// The camera of `[camera]` for a `width` × `height` image, in world coordinates (the scene
    /// moves it to its render origin with [`Camera::rebase`]). Errors name the key at fault.
    pub fn compile(desc: &CameraDesc, width: u32, height: u32) -> Result<Camera, String> {
        let (projection, half_extent) = match desc.projection {
            ProjectionDesc::Perspective => {
                if desc.height.is_some() {
                    return Err("`height` is for orthographic cameras; use `fov_y` or set projection = \"orthographic\"".into());
                }
                let fov = desc
                    .fov_y
                    .ok_or("missing key `fov_y` (full vertical angle in degrees)")?
                    .0;
                if !(fov > 0.0 && fov < 180.0) {
                    return Err(format!("fov_y must be in (0, 180) degrees, got {fov}"));
                }
                let tan_half_fov = (fov.to_radians() * 0.5).tan();
                (
                    Projection::Perspective {
                        tan_half_fov: tan_half_fov as f32,
                    },
                    tan_half_fov,
                )
            }
            ProjectionDesc::Orthographic => {
                if desc.fov_y.is_some() {
                    return Err(
                        "`fov_y` is for perspective cameras; orthographic cameras take `height`"
                            .into(),
                    );
                }
                let h = desc
                    .height
                    .ok_or("missing key `height` (world units of the view's height)")?
                    .0;
                if !((h as f32) > 0.0) {
                    return Err(format!("height must be > 0, got {h}"));
                }
                (
                    Projection::Orthographic {
                        half_height: (0.5 * h) as f32,
                    },
                    0.5 * h,
                )
            }
        };
        let mut camera = Camera::new_f64(
            dvec3(desc.eye),
            dvec3(desc.look_at),
            dvec3(desc.up),
            projection,
            width,
            height,
        )?;
        // The f64 extent from the f64 angle or height, not the widening of the f32 one.
        camera.exact.half_extent = half_extent;
        Ok(camera)
    }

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
        Self::new_f64(
            eye.as_dvec3(),
            look_at.as_dvec3(),
            up.as_dvec3(),
            projection,
            width,
            height,
        )
    }

    /// [`Camera::new`] from f64 points, the frame computed in f64. `projection`'s f32 value is used
    /// for the f32 fields; its f64 value is recomputed by [`Camera::compile`] where known.
    pub fn new_f64(
        eye: DVec3,
        look_at: DVec3,
        up: DVec3,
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
        if !(sin >= MIN_UP_ANGLE_SIN as f64) {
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
        let half_extent = match projection {
            Projection::Perspective { tan_half_fov } => tan_half_fov as f64,
            Projection::Orthographic { half_height } => half_height as f64,
        };
        Ok(Camera {
            eye: eye.as_vec3a(),
            forward: forward.as_vec3a(),
            right: right.as_vec3a(),
            up: up.as_vec3a(),
            projection,
            width,
            height,
            exact: ExactFrame {
                eye,
                forward,
                right,
                up,
                half_extent,
                aspect: width as f64 / height as f64,
                two_over_w: 2.0 / width as f64,
                two_over_h: 2.0 / height as f64,
            },
        })
    }

    /// Moves the camera by `-origin` (into render coordinates), in f64, then rounds the eye.
    pub fn rebase(&mut self, origin: DVec3) {
        self.exact.eye -= origin;
        self.eye = self.exact.eye.as_vec3a();
    }

    /// The ray through film position `(fx, fy)` in f64: origin and unit direction.
    #[inline]
    pub fn ray64(&self, fx: f32, fy: f32) -> (DVec3, DVec3) {
        let e = &self.exact;
        let nx = fx as f64 * e.two_over_w - 1.0;
        let ny = 1.0 - fy as f64 * e.two_over_h;
        let (sx, sy) = (nx * e.half_extent * e.aspect, ny * e.half_extent);
        match self.projection {
            Projection::Perspective { .. } => {
                let d = e.forward + e.right * sx + e.up * sy;
                (e.eye, d.normalize())
            }
            Projection::Orthographic { .. } => (e.eye + e.right * sx + e.up * sy, e.forward),
        }
    }

    /// The directions of [`Camera::ray64`] for a perspective camera at `N` film positions, rounded
    /// to f32 (rows x, y, z): the same operations in the same order, one lane per position, with
    /// no branch, so that the compiler vectorises the loop.
    #[inline(always)]
    pub(crate) fn perspective_dirs<const N: usize>(
        &self,
        fx: &[f32; N],
        fy: &[f32; N],
        dir: &mut [[f32; N]; 3],
    ) {
        let e = &self.exact;
        for j in 0..N {
            let nx = fx[j] as f64 * e.two_over_w - 1.0;
            let ny = 1.0 - fy[j] as f64 * e.two_over_h;
            let (sx, sy) = (nx * e.half_extent * e.aspect, ny * e.half_extent);
            let dx = e.forward.x + e.right.x * sx + e.up.x * sy;
            let dy = e.forward.y + e.right.y * sx + e.up.y * sy;
            let dz = e.forward.z + e.right.z * sx + e.up.z * sy;
            // `normalize`: times the reciprocal of the length.
            let rcp = 1.0 / (dx * dx + dy * dy + dz * dz).sqrt();
            [dir[0][j], dir[1][j], dir[2][j]] =
                [(dx * rcp) as f32, (dy * rcp) as f32, (dz * rcp) as f32];
        }
    }

    /// The ray through film position `(fx, fy)`, in pixels from the top-left corner: [`Camera::ray64`]
    /// rounded to f32 once (the render loop uses `Scene::primary_ray`, which also moves the origin of
    /// a far camera up to the scene).
    #[inline]
    pub fn ray(&self, fx: f32, fy: f32) -> Ray {
        let (o, d) = self.ray64(fx, fy);
        Ray {
            origin: o.as_vec3a(),
            dir: d.as_vec3a(),
        }
    }

    /// The viewer direction OpenGL uses with `local_viewer = false`: the camera's backward axis.
    pub fn backward(&self) -> Vec3A {
        -self.forward
    }

    /// World to camera space (OpenEXR's and RenderMan's: x right, y up, z forward, left-handed; a
    /// point in front of the camera has z > 0), in f64, as a column-vector matrix (`m * p`). The
    /// camera is in render coordinates: `origin` (the scene's render origin) is added back.
    pub fn world_to_camera(&self, origin: DVec3) -> DMat4 {
        let e = &self.exact;
        let eye = e.eye + origin;
        DMat4::from_cols(
            DVec4::new(e.right.x, e.up.x, e.forward.x, 0.0),
            DVec4::new(e.right.y, e.up.y, e.forward.y, 0.0),
            DVec4::new(e.right.z, e.up.z, e.forward.z, 0.0),
            DVec4::new(-e.right.dot(eye), -e.up.dot(eye), -e.forward.dot(eye), 1.0),
        )
    }

    /// Camera space to OpenEXR's (RenderMan's) NDC, a column-vector matrix: after the homogeneous
    /// divide, x runs 0 → 1 from the image's left edge to its right edge and y 0 → 1 from its top
    /// edge to its bottom edge, so a film position (fx, fy) is (x·W, y·H). Perspective: x = ½ +
    /// ½·(x_c/z_c)/(tan(fov_y/2)·W/H), y = ½ − ½·(y_c/z_c)/tan(fov_y/2), and z = 1/z_c (w = z_c);
    /// orthographic: the same with half the view height for tan(fov_y/2)·z_c, z = z_c.
    pub fn camera_to_ndc(&self) -> DMat4 {
        let e = &self.exact;
        let (sx, sy) = (0.5 / (e.half_extent * e.aspect), -0.5 / e.half_extent);
        match self.projection {
            Projection::Perspective { .. } => DMat4::from_cols(
                DVec4::new(sx, 0.0, 0.0, 0.0),
                DVec4::new(0.0, sy, 0.0, 0.0),
                DVec4::new(0.5, 0.5, 0.0, 1.0),
                DVec4::new(0.0, 0.0, 1.0, 0.0),
            ),
            Projection::Orthographic { .. } => DMat4::from_cols(
                DVec4::new(sx, 0.0, 0.0, 0.0),
                DVec4::new(0.0, sy, 0.0, 0.0),
                DVec4::new(0.0, 0.0, 1.0, 0.0),
                DVec4::new(0.5, 0.5, 0.0, 1.0),
            ),
        }
    }

    /// World to NDC: [`Camera::camera_to_ndc`] after [`Camera::world_to_camera`].
    pub fn world_to_ndc(&self, origin: DVec3) -> DMat4 {
        self.camera_to_ndc() * self.world_to_camera(origin)
    }

    /// OpenEXR's `screenWindowWidth`: the width of the image's window in screen space, which is the
    /// plane z = 1 of camera space (x_c/z_c, y_c/z_c) for a perspective camera, 2·tan(fov_y/2)·W/H,
    /// and camera space's x itself for an orthographic one, the view's height·W/H. The window is
    /// centred on the view axis (`screenWindowCenter` = (0, 0)).
    pub fn screen_window_width(&self) -> f64 {
        2.0 * self.exact.half_extent * self.exact.aspect
    }
}
