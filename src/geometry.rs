//! Rays, hits and surface points (what the scene's queries return), ray–primitive tests, and the one
//! place where secondary rays are spawned.
//!
//! Robustness measures, each tested in `tests/robustness.rs`:
//! - Triangles use the watertight test of Woop, Benthin & Wald (JCGT 2013): rays through shared edges
//!   and vertices hit exactly one of the triangles, never neither.
//! - Hit points come from barycentric interpolation (triangles) or are projected back onto the surface
//!   (spheres, planes), each with a conservative bound on its rounding error, `p_error`.
//! - Shadow rays start at `p` moved along the geometric normal by that error bound and rounded away from
//!   the surface (the method of pbrt-v3/v4 `OffsetRayOrigin`), so the offset scales with the hit point's
//!   magnitude: no fixed epsilon, no acne at 1e-3 or 1e5 units.
//! - obvhs rays are built only by `accel::bvh_ray`, which works around obvhs 0.4 quirks (see there).

use glam::{DVec3, Vec3A};

/// A ray with a unit direction. `t` is a distance in world units.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3A,
    pub dir: Vec3A,
}

impl Ray {
    pub fn at(&self, t: f32) -> Vec3A {
        self.origin + self.dir * t
    }
}

/// γ(n) = n·u / (1 − n·u) with u = 2^-24: the classic bound on n rounded f32 operations.
#[inline]
pub fn gamma(n: i32) -> f32 {
    let nu = n as f32 * f32::EPSILON * 0.5;
    nu / (1.0 - nu)
}

/// Per-ray precomputation for the watertight ray–triangle test (Woop, Benthin & Wald 2013).
#[derive(Clone, Copy, Debug)]
pub struct WatertightRay {
    origin: Vec3A,
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
}

/// A triangle hit: distance and barycentric weights of v0, v1, v2 (they sum to 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleHit {
    pub t: f32,
    pub b0: f32,
    pub b1: f32,
    pub b2: f32,
}

impl WatertightRay {
    pub fn new(ray: &Ray) -> Self {
        let d = ray.dir;
        let a = d.abs();
        // The dimension where the direction is largest becomes z.
        let kz = if a.x > a.y {
            if a.x > a.z { 0 } else { 2 }
        } else if a.y > a.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        // Keep the winding: swap x and y when the z direction is negative.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        WatertightRay {
            origin: ray.origin,
            kx,
            ky,
            kz,
            sx: d[kx] / d[kz],
            sy: d[ky] / d[kz],
            sz: 1.0 / d[kz],
        }
    }

    /// Two-sided intersection with a triangle in `(0, t_max)`: the steps of Woop, Benthin & Wald —
    /// vertices relative to the origin, sheared so that the ray is the +z axis, 2D edge functions
    /// (decided in f64 where one is exactly 0 in f32), one sign for all three, then the distance. The
    /// code is [`WatertightRay::intersect_axes`], compiled per axis order.
    #[inline]
    pub fn intersect(&self, v0: Vec3A, v1: Vec3A, v2: Vec3A, t_max: f32) -> Option<TriangleHit> {
        crate::with_axes!(self, A => self.intersect_axes::<A>(v0, v1, v2, t_max))
    }
}

/// Nearest `t` in `(0, t_max)` where `ray` meets the sphere, or `None`.
///
/// Uses the formulation of Haines et al., "Precision Improvements for Ray/Sphere Intersection"
/// (Ray Tracing Gems, ch. 7): the discriminant from the closest-approach vector, and the smaller root
/// from c/q to avoid cancellation.
#[inline]
pub fn intersect_sphere(ray: &Ray, center: Vec3A, radius: f32, t_max: f32) -> Option<f32> {
    let f = ray.origin - center;
    let b = -f.dot(ray.dir); // distance along the ray to the closest approach
    let closest = f + b * ray.dir;
    let disc = radius * radius - closest.length_squared();
    if !(disc >= 0.0) {
        return None;
    }
    let c = f.length_squared() - radius * radius;
    let q = b + disc.sqrt().copysign(b);
    if q == 0.0 {
        return None; // grazing the sphere exactly at the origin
    }
    let (t0, t1) = {
        let (r0, r1) = (c / q, q);
        if r0 < r1 { (r0, r1) } else { (r1, r0) }
    };
    if t0 > 0.0 && t0 < t_max {
        Some(t0)
    } else if t1 > 0.0 && t1 < t_max {
        Some(t1)
    } else {
        None
    }
}

/// `t` in `(0, t_max)` where `ray` meets the plane through `point` with unit `normal`.
/// A ray parallel to the plane never hits it (no NaN, no infinity).
#[inline]
pub fn intersect_plane(ray: &Ray, point: Vec3A, normal: Vec3A, t_max: f32) -> Option<f32> {
    let denom = normal.dot(ray.dir);
    if denom == 0.0 {
        return None;
    }
    let t = normal.dot(point - ray.origin) / denom;
    (t > 0.0 && t < t_max).then_some(t)
}

/// Moves `p` off the surface along `n_geom`, to the side of `toward`, by the error bound `p_error`,
/// and rounds each component away from the surface, so that a ray leaving the result toward `toward`
/// cannot re-hit the surface it starts on.
#[inline]
pub fn offset_ray_origin(p: Vec3A, p_error: Vec3A, n_geom: Vec3A, toward: Vec3A) -> Vec3A {
    let d = n_geom.abs().dot(p_error);
    let mut offset = n_geom * d;
    if toward.dot(n_geom) < 0.0 {
        offset = -offset;
    }
    let po = p + offset;
    let round = |x: f32, o: f32| {
        if o > 0.0 {
            x.next_up()
        } else if o < 0.0 {
            x.next_down()
        } else {
            x
        }
    };
    Vec3A::new(
        round(po.x, offset.x),
        round(po.y, offset.y),
        round(po.z, offset.z),
    )
}

/// How far short of a point light a shadow segment ends, per unit of the light's largest
/// coordinate plus the segment's length: 8 f32 roundings (2⁻²¹). The f32 segment (its origin, its
/// rounded direction, the f32 tests along it) cannot tell a surface closer to the light than that
/// from one through the light itself, so a light lying on a surface is not blocked by it.
pub const SHADOW_END: f64 = 1.0 / (1u64 << 21) as f64;

/// Where a shadow segment of length `dist` toward a light whose largest coordinate is `light_scale`
/// ends: `dist − SHADOW_END·(dist + light_scale)` (not positive: no segment, nothing can block).
#[inline(always)]
pub fn shadow_t_max(dist: f64, light_scale: f64) -> f64 {
    dist - SHADOW_END * (dist + light_scale)
}

/// The shadow ray from surface point `p` (rounding error bound `p_error`, geometric normal `n_geom`)
/// toward a light in direction `l`, and how far it may go: it starts at [`offset_ray_origin`] on the
/// light's side; toward a directional light (`light_position` `None`) it runs along `l` without end,
/// toward a point or spot light it aims at the light's f64 position (in f64, rounded once) and ends
/// [`shadow_t_max`] short of it. `None` where the segment is empty (the light within rounding of
/// the origin: nothing can block it).
#[inline]
pub fn shadow_ray(
    p: Vec3A,
    p_error: Vec3A,
    n_geom: Vec3A,
    l: Vec3A,
    light_position: Option<DVec3>,
) -> Option<(Ray, f32)> {
    let origin = offset_ray_origin(p, p_error, n_geom, l);
    let Some(pos) = light_position else {
        return Some((Ray { origin, dir: l }, f32::INFINITY));
    };
    let to = pos - origin.as_dvec3();
    let dist = to.length();
    let t_max = shadow_t_max(dist, pos.abs().max_element());
    if !(t_max > 0.0) {
        return None;
    }
    let dir = (to / dist).as_vec3a();
    Some((Ray { origin, dir }, t_max as f32))
}

/// The bound on the rounding of `p64` to f32 (per axis), with the f64 error of a point computed
/// from values of magnitude `scale` (a sphere's |c| + r, a plane's |p| + |point|): what a point
/// computed in f64 on the exact surface carries into the f32 shadow ray, however large the
/// primitive it lies on.
#[inline]
pub fn rounding_error(p64: DVec3, scale: f64) -> Vec3A {
    // 2⁻²⁴ (half an ulp, relative) with a margin for the product's own rounding; 2⁻⁴⁸ for f64.
    let u = 1.0 / (1u64 << 24) as f64 * (1.0 + 1.0 / 1024.0);
    (p64.abs() * u + DVec3::splat(scale / (1u64 << 48) as f64)).as_vec3a()
}

/// The nearest `t` in `(0, t_max)` where the ray `o + t·d` (`d` unit to f32 precision) meets the
/// sphere, in f64 (as [`intersect_sphere`]); with `own`, the ray starts on this sphere (within
/// rounding), and only the other root counts, the one away from the origin: a ray leaving a sphere
/// outward never meets it again, one leaving it inward meets its far side.
#[inline]
pub fn intersect_sphere64(
    o: DVec3,
    d: DVec3,
    c: DVec3,
    r: f64,
    t_max: f64,
    own: bool,
) -> Option<f64> {
    let a = d.length_squared();
    let f = o - c;
    let b = -f.dot(d) / a; // the closest approach
    let closest = f + d * b;
    let disc = r * r - closest.length_squared();
    if !(disc >= 0.0) {
        return None;
    }
    let q = b + (disc / a).sqrt().copysign(b);
    if own {
        return (q > 0.0 && q < t_max).then_some(q);
    }
    if q == 0.0 {
        return None;
    }
    let r0 = (f.length_squared() - r * r) / a / q;
    let (t0, t1) = if r0 < q { (r0, q) } else { (q, r0) };
    if t0 > 0.0 && t0 < t_max {
        Some(t0)
    } else if t1 > 0.0 && t1 < t_max {
        Some(t1)
    } else {
        None
    }
}

/// [`intersect_plane`] in f64.
#[inline]
pub fn intersect_plane64(
    o: DVec3,
    d: DVec3,
    point: DVec3,
    normal: DVec3,
    t_max: f64,
) -> Option<f64> {
    let denom = normal.dot(d);
    if denom == 0.0 {
        return None;
    }
    let t = normal.dot(point - o) / denom;
    (t > 0.0 && t < t_max).then_some(t)
}

/// The axis order of the watertight test as compile-time constants: `Z` is the direction's dominant
/// axis, `X` and `Y` the other two (swapped when that component is negative, to keep the winding).
/// With the lanes fixed at compile time the test reads fixed vector lanes instead of branching on a
/// run-time index for each of its 9 component reads per vertex.
pub trait Axes {
    const X: usize;
    const Y: usize;
    const Z: usize;
}

/// One of the six axis orders of [`Axes`].
pub struct Ax<const X: usize, const Y: usize, const Z: usize>;

impl<const X: usize, const Y: usize, const Z: usize> Axes for Ax<X, Y, Z> {
    const X: usize = X;
    const Y: usize = Y;
    const Z: usize = Z;
}

/// Calls `$body` with the type alias `$a` set to the [`Ax`] matching `$ray`'s axis order, so the
/// generic code in `$body` is compiled once per order and picked once per ray.
#[macro_export]
#[doc(hidden)]
macro_rules! with_axes {
    ($ray:expr, $a:ident => $body:expr) => {
        $crate::with_axes!(@orders $ray, $a, $body; (1, 2, 0) (2, 1, 0) (2, 0, 1) (0, 2, 1) (0, 1, 2); (1, 0, 2))
    };
    // One arm per order; the last order takes every other value of `axes()`.
    (@orders $ray:expr, $a:ident, $body:expr; $(($x:literal, $y:literal, $z:literal))*; ($lx:literal, $ly:literal, $lz:literal)) => {{
        use $crate::geometry::Ax;
        match $ray.axes() {
            $(($x, $y, $z) => {
                type $a = Ax<$x, $y, $z>;
                $body
            })*
            _ => {
                type $a = Ax<$lx, $ly, $lz>;
                $body
            }
        }
    }};
}

impl WatertightRay {
    /// The shear and scale `(sx, sy, sz)` that map this ray to the +z axis.
    #[inline]
    pub fn shear(&self) -> [f32; 3] {
        [self.sx, self.sy, self.sz]
    }

    /// The axis order `(kx, ky, kz)` chosen for this ray.
    #[inline]
    pub fn axes(&self) -> (usize, usize, usize) {
        (self.kx, self.ky, self.kz)
    }

    /// [`WatertightRay::intersect`] with the axis order fixed at compile time; `A` must be this ray's
    /// order ([`WatertightRay::axes`], see `with_axes!`). Bit-identical results: the same operations
    /// on the same values, only the lane selection differs.
    #[inline(always)]
    pub fn intersect_axes<A: Axes>(
        &self,
        v0: Vec3A,
        v1: Vec3A,
        v2: Vec3A,
        t_max: f32,
    ) -> Option<TriangleHit> {
        debug_assert_eq!(self.axes(), (A::X, A::Y, A::Z));
        let lane = |v: Vec3A, k: usize| match k {
            0 => v.x,
            1 => v.y,
            _ => v.z,
        };
        // 1. Vertices relative to the ray origin.
        let a = v0 - self.origin;
        let b = v1 - self.origin;
        let c = v2 - self.origin;
        // 2. Shear and scale so that the ray becomes the +z axis.
        let (az0, bz0, cz0) = (lane(a, A::Z), lane(b, A::Z), lane(c, A::Z));
        let ax = lane(a, A::X) - self.sx * az0;
        let ay = lane(a, A::Y) - self.sy * az0;
        let bx = lane(b, A::X) - self.sx * bz0;
        let by = lane(b, A::Y) - self.sy * bz0;
        let cx = lane(c, A::X) - self.sx * cz0;
        let cy = lane(c, A::Y) - self.sy * cz0;
        // 3. Scaled barycentrics as 2D edge functions.
        let mut u = cx * by - cy * bx;
        let mut v = ax * cy - ay * cx;
        let mut w = bx * ay - by * ax;
        // 4. On an edge in f32: decide it in f64, where these products are exact.
        if u == 0.0 || v == 0.0 || w == 0.0 {
            let (ax, ay, bx, by, cx, cy) = (
                ax as f64, ay as f64, bx as f64, by as f64, cx as f64, cy as f64,
            );
            u = (cx * by - cy * bx) as f32;
            v = (ax * cy - ay * cx) as f32;
            w = (bx * ay - by * ax) as f32;
        }
        // 5. Outside unless all three have one sign (two-sided).
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None; // the ray lies in the triangle's plane, or the triangle is degenerate
        }
        // 6. Scaled distance, then the real one.
        let az = self.sz * az0;
        let bz = self.sz * bz0;
        let cz = self.sz * cz0;
        let t_scaled = u * az + v * bz + w * cz;
        let rcp = 1.0 / det;
        let t = t_scaled * rcp;
        if !(t > 0.0 && t < t_max) {
            return None;
        }
        Some(TriangleHit {
            t,
            b0: u * rcp,
            b1: v * rcp,
            b2: w * rcp,
        })
    }
}

// What the scene's queries return: a hit, and the surface point the scene computes from it.

/// A ray in f64: origin and unit direction (render coordinates).
pub type ExactRay = (DVec3, DVec3);

/// Which primitive a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Prim {
    /// A triangle (BVH-order index) with the barycentric weights of its three vertices.
    Triangle {
        index: u32,
        b: [f32; 3],
    },
    Sphere {
        index: u32,
    },
    Plane {
        index: u32,
    },
}

/// A closest hit: the distance along the (unit) ray and what was hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: Prim,
}

/// A point on a surface, ready for shading and for spawning shadow rays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    /// The point in f32 (the rounding of `p64`), where shadow rays start.
    pub p: Vec3A,
    /// The point in f64, computed from the primitive (what shading uses).
    pub p64: DVec3,
    /// `n_shade` in f64 (exact for spheres and planes, the f32 interpolation widened for meshes).
    pub n_shade64: DVec3,
    /// Per-axis bound on the rounding error in `p`.
    pub p_error: Vec3A,
    /// The true surface normal (unit), turned to the hemisphere of `n_shade`.
    pub n_geom: Vec3A,
    /// The shading normal (unit): interpolated vertex normals for meshes, `n_geom` otherwise.
    pub n_shade: Vec3A,
    pub object: u32,
    pub material: u32,
    /// What was hit (triangle index and barycentrics for meshes).
    pub prim: Prim,
}

/// One shadow ray: the segment toward the light and the object whose exits it ignores (the scene's
/// occlusion queries take it; see `shadows::shadow_query`). A sphere or plane named there is the
/// one the ray starts on: a plane is never met again, a sphere only at its far side.
#[derive(Clone, Copy, Debug)]
pub struct ShadowQuery {
    pub ray: Ray,
    pub t_max: f32,
    pub exits_of: Option<u32>,
}
