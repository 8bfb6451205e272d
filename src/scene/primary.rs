//! The compiled scene's primary rays ([`Scene::primary_ray`]): the camera's f64 ray, its origin moved
//! up to the scene where the eye is far from it (so that the f32 ray's rounding is the scene's, not
//! the far eye's), and the f64 refinement of sphere and plane hits along it.

use glam::DVec3;

use crate::camera::Projection;
use crate::geometry::{ExactRay, Prim, Ray, SurfacePoint};
use crate::scene::{FAR_EYE, Scene};

impl Scene {
    /// The primary ray through film position `(fx, fy)`: [`Camera::ray64`](crate::camera::Camera::ray64), and where the eye is far
    /// from the scene (more than 8 times the size of the bounds of its spheres and meshes), its origin
    /// moved in f64 up to one bounds-size before the first thing the ray can meet (the bounds or a
    /// plane), then rounded once. Starting there, the f32 ray's rounding is that of a point near the
    /// scene, not of the far eye. The distance skipped is [`Scene::primary_offset`].
    #[inline]
    pub fn primary_ray(&self, fx: f32, fy: f32) -> Ray {
        self.primary_ray_exact(fx, fy).0
    }

    /// [`Scene::primary_ray`] and the f64 ray it is the rounding of.
    #[inline]
    pub fn primary_ray_exact(&self, fx: f32, fy: f32) -> (Ray, ExactRay) {
        let (o, d) = self.camera.ray64(fx, fy);
        let t0 = self.primary_start(o, d);
        let o = if t0 > 0.0 { o + d * t0 } else { o };
        let ray = Ray {
            origin: o.as_vec3a(),
            dir: d.as_vec3a(),
        };
        (ray, (o, d))
    }

    /// Whether every primary ray leaves the eye of a perspective camera, so that
    /// [`Scene::primary_ray`] is the eye and [`Camera::perspective_dirs`](crate::camera::Camera::perspective_dirs)'s direction.
    #[inline]
    pub(crate) fn primary_rays_from_eye(&self) -> bool {
        !self.far_eye && matches!(self.camera.projection, Projection::Perspective { .. })
    }

    /// Moves a sphere or plane point to where the f64 ray `exact` (of which the hit's f32 ray is
    /// the rounding) meets the f64 primitive, with its normal; triangles are left as they are.
    #[inline]
    pub fn refine_surface(&self, sp: &mut SurfacePoint, exact: &ExactRay) {
        let (o, d) = *exact;
        match sp.prim {
            Prim::Triangle { .. } => {}
            Prim::Sphere { index } => {
                let s = &self.prims.spheres[index as usize];
                let Some(n64) = s.normal64_at(o, d, (sp.p64 - o).dot(d)) else {
                    return;
                };
                sp.p64 = s.point64(n64);
                sp.p = sp.p64.as_vec3a();
                sp.p_error = s.rounding_error(sp.p64);
                sp.n_shade64 = n64;
                sp.n_geom = n64.as_vec3a();
                sp.n_shade = sp.n_geom;
            }
            Prim::Plane { index } => {
                let pl = &self.prims.planes[index as usize];
                let Some(t) = pl.t64(o, d) else {
                    return;
                };
                sp.p64 = pl.project64(o + d * t);
                sp.p = sp.p64.as_vec3a();
                sp.p_error = pl.rounding_error(sp.p64);
            }
        }
    }

    /// The distance from the camera (the eye, or the film plane of an orthographic camera) to the
    /// surface point `sp` that the primary ray `ray` hit at `t` (f64, for the fog and the `depth`
    /// layer): for spheres and planes the refined point's ([`Scene::refine_surface`]), for
    /// triangles `t` plus [`Scene::primary_offset`].
    #[inline]
    pub fn hit_distance(&self, sp: &SurfacePoint, t: f32, ray: &Ray) -> f64 {
        match sp.prim {
            Prim::Triangle { .. } => t as f64 + self.primary_offset(ray),
            Prim::Sphere { .. } | Prim::Plane { .. } => {
                let e = &self.camera.exact;
                match self.camera.projection {
                    Projection::Perspective { .. } => (sp.p64 - e.eye).length(),
                    Projection::Orthographic { .. } => (sp.p64 - e.eye).dot(e.forward),
                }
            }
        }
    }

    /// The distance from the camera (the eye, or the film plane of an orthographic camera) to the
    /// origin of a primary ray from [`Scene::primary_ray`]: add it to `t` for distances from the eye.
    #[inline]
    pub fn primary_offset(&self, ray: &Ray) -> f64 {
        if !self.far_eye {
            return 0.0; // the rays leave the (f32) eye itself
        }
        let e = &self.camera.exact;
        let along = match self.camera.projection {
            Projection::Perspective { .. } => ray.dir.as_dvec3(),
            Projection::Orthographic { .. } => e.forward,
        };
        // From the f32 eye, so that a ray that was not moved has offset 0 exactly.
        (ray.origin.as_dvec3() - self.camera.eye.as_dvec3()).dot(along)
    }

    /// Where [`Scene::primary_ray`] starts the ray `o + t·d`: 0, or a `t` short of the scene.
    #[inline]
    fn primary_start(&self, o: DVec3, d: DVec3) -> f64 {
        if !self.far_eye {
            return 0.0;
        }
        let Some((lo, hi)) = self.finite_bounds else {
            return 0.0;
        };
        let size = (hi - lo).length();
        // The slab test against the bounds.
        let inv = d.recip();
        let (a, b) = ((lo - o) * inv, (hi - o) * inv);
        let t_near = a.min(b).max_element();
        let t_far = a.max(b).min_element();
        let mut t_first = if t_near <= t_far && t_far > 0.0 {
            t_near
        } else {
            f64::INFINITY
        };
        for pl in &self.prims.planes {
            if let Some(t) = pl.t64(o, d)
                && t > 0.0
                && t < t_first
            {
                t_first = t;
            }
        }
        if t_first.is_finite() && t_first > FAR_EYE * size {
            t_first - size
        } else {
            0.0
        }
    }
}
