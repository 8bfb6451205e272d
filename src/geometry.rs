//! Rays, surface points, ray–primitive tests, and the one place where secondary rays are spawned.
//!
//! Robustness measures, each tested in `tests/robustness.rs`:
//! - Triangles use the watertight test of Woop, Benthin & Wald (JCGT 2013): rays through shared edges
//!   and vertices hit exactly one of the triangles, never neither.
//! - Hit points come from barycentric interpolation (triangles) or are projected back onto the surface
//!   (spheres, planes), each with a conservative bound on its rounding error, `p_error`.
//! - Shadow rays start at `p` moved along the geometric normal by that error bound and rounded away from
//!   the surface (the method of pbrt-v3/v4 `OffsetRayOrigin`), so the offset scales with the hit point's
//!   magnitude: no fixed epsilon, no acne at 1e-3 or 1e5 units.
//! - obvhs rays are built only by [`bvh_ray`], which works around obvhs 0.4 quirks (see there).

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

/// The length of the direction handed to obvhs: 2^-24 (exact in binary floating point).
///
/// obvhs 0.4's CWBVH node test clamps the entry distance to a hard-coded 1e-4 *in units of the ray
/// direction's length*, so with unit directions anything nearer than 1e-4 world units is missed (a contact
/// shadow at 1e-3 scene scale, say). With this length the blind zone shrinks to 6e-12 world units, and
/// because the factor is a power of two, `t_bvh = t_world / DIR_SCALE` is exact.
pub const DIR_SCALE: f32 = 1.0 / 16_777_216.0;
/// `1 / DIR_SCALE`.
pub const INV_DIR_SCALE: f32 = 16_777_216.0;

/// The largest reciprocal we hand obvhs; see [`bvh_ray`].
const MAX_INV_DIR: f32 = 1e30;

/// Builds the obvhs ray for `ray`, searching `(0, t_max)` world units.
///
/// Works around three obvhs 0.4 behaviours:
/// 1. CWBVH picks the child order from `direction < 0` but computes slabs from `1/direction`; for a
///    `-0.0` component the two disagree and the ray misses everything. Adding `+0.0` turns `-0.0` into `+0.0`.
/// 2. The direction is scaled by [`DIR_SCALE`] (see there) to move the 1e-4 blind zone out of the way.
/// 3. `Ray::new` replaces reciprocals of components below `f32::EPSILON` by ±2^23, which is wrong for
///    scaled directions and too small for near-parallel rays; we compute exact reciprocals, capped at
///    1e30 so that quantised node extents times the reciprocal stay finite (no inf·0 = NaN).
#[inline]
pub fn bvh_ray(ray: &Ray, t_max: f32) -> obvhs::ray::Ray {
    let direction = ray.dir * DIR_SCALE + Vec3A::ZERO;
    let inv = |x: f32| {
        let r = 1.0 / x;
        if r.abs() > MAX_INV_DIR {
            MAX_INV_DIR.copysign(x)
        } else {
            r
        }
    };
    obvhs::ray::Ray {
        origin: ray.origin,
        direction,
        inv_direction: Vec3A::new(inv(direction.x), inv(direction.y), inv(direction.z)),
        tmin: 0.0,
        tmax: t_max * INV_DIR_SCALE,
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

/// Widens a vector to f64 (tests evaluate the equation in f64 to check the f32 path).
pub fn to_dvec3(v: Vec3A) -> DVec3 {
    DVec3::new(v.x as f64, v.y as f64, v.z as f64)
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

/// Calls `$body` with the type alias `$a` set to the [`Ax`] matching `$wr`'s axis order, so the
/// generic code in `$body` is compiled once per order and picked once per ray.
#[macro_export]
#[doc(hidden)]
macro_rules! with_axes {
    ($wr:expr, $a:ident => $body:expr) => {{
        use $crate::geometry::Ax;
        match $wr.axes() {
            (1, 2, 0) => {
                type $a = Ax<1, 2, 0>;
                $body
            }
            (2, 1, 0) => {
                type $a = Ax<2, 1, 0>;
                $body
            }
            (2, 0, 1) => {
                type $a = Ax<2, 0, 1>;
                $body
            }
            (0, 2, 1) => {
                type $a = Ax<0, 2, 1>;
                $body
            }
            (0, 1, 2) => {
                type $a = Ax<0, 1, 2>;
                $body
            }
            _ => {
                type $a = Ax<1, 0, 2>;
                $body
            }
        }
    }};
}

impl WatertightRay {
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

/// CWBVH traversal with our own node test (the tree, its layout and the traversal order are obvhs's).
///
/// obvhs 0.4's SSE node test converts each of the 48 quantised child planes with its own scalar
/// int→float conversion; this one widens 8 bytes at a time with SSE2 unpacks and tests all 8 children
/// in two 4-wide halves, and picks the near/far planes of each axis once per ray instead of per node.
/// The arithmetic is obvhs's, operation for operation (including its 1e-4 entry clamp), so the same
/// children are visited in the same order and every query returns what obvhs's would.
pub mod cwbvh_traverse {
    use glam::{UVec2, Vec3A};
    use obvhs::cwbvh::{CwBvh, node::CwBvhNode};

    /// obvhs's clamp on a child's entry distance (`cwbvh::node::EPSILON`, which is private).
    const NODE_EPSILON: f32 = 0.0001;

    /// Byte offsets of the six plane arrays inside a `CwBvhNode` (repr(C), 80 bytes).
    const MIN_X: usize = 32;
    const MAX_X: usize = 40;
    const MIN_Y: usize = 48;
    const MAX_Y: usize = 56;
    const MIN_Z: usize = 64;
    const MAX_Z: usize = 72;

    const _: () = assert!(std::mem::size_of::<CwBvhNode>() == 80);

    /// A ray prepared for node tests.
    #[derive(Clone, Copy, Debug)]
    pub struct NodeRay {
        origin: Vec3A,
        inv: Vec3A,
        /// Offsets of the near and far planes of x, y, z (min/max swapped on negative directions).
        near: [usize; 3],
        far: [usize; 3],
    }

    impl NodeRay {
        #[inline(always)]
        pub fn new(ray: &obvhs::ray::Ray) -> NodeRay {
            let d = ray.direction;
            let pick = |neg: bool, lo: usize, hi: usize| if neg { (hi, lo) } else { (lo, hi) };
            let (nx, fx) = pick(d.x < 0.0, MIN_X, MAX_X);
            let (ny, fy) = pick(d.y < 0.0, MIN_Y, MAX_Y);
            let (nz, fz) = pick(d.z < 0.0, MIN_Z, MAX_Z);
            NodeRay {
                origin: ray.origin,
                inv: ray.inv_direction,
                near: [nx, ny, nz],
                far: [fx, fy, fz],
            }
        }
    }

    /// The hit mask of `node`'s children for a ray searching up to `tmax` (obvhs's `intersect_ray`).
    #[inline(always)]
    pub fn intersect_node(node: &CwBvhNode, r: &NodeRay, tmax: f32, oct_inv4: u32) -> u32 {
        let mask = child_mask(node, r, tmax);
        if mask == 0 {
            return 0;
        }
        let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
        let mut m = mask;
        let mut hit_mask = 0u32;
        while m != 0 {
            let j = m.trailing_zeros() as u64 * 8;
            m &= m - 1;
            let child_bits = ((child_bits8 >> j) as u32) & 0xff;
            let bit_index = ((bit_index8 >> j) as u32) & 0xff;
            hit_mask |= child_bits << bit_index;
        }
        hit_mask
    }

    /// Bit `i` set where child slot `i`'s box meets the ray in `[1e-4, tmax]`.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[inline(always)]
    fn child_mask(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32 {
        use std::arch::x86_64::*;
        let adj_inv = node.compute_extent() * r.inv;
        let adj_o = (Vec3A::from(node.p) - r.origin) * r.inv;
        let base = node as *const CwBvhNode as *const u8;
        // SAFETY: every offset + 8 ≤ 80 = size_of::<CwBvhNode>(); unaligned 8-byte loads; SSE2 is
        // enabled at compile time (cfg above).
        unsafe {
            let zero = _mm_setzero_si128();
            let planes = |off: usize| {
                let bytes = _mm_loadl_epi64(base.add(off) as *const __m128i);
                let words = _mm_unpacklo_epi8(bytes, zero);
                (
                    _mm_cvtepi32_ps(_mm_unpacklo_epi16(words, zero)),
                    _mm_cvtepi32_ps(_mm_unpackhi_epi16(words, zero)),
                )
            };
            let axis = |k: usize, inv: f32, o: f32| {
                let (n_lo, n_hi) = planes(r.near[k]);
                let (f_lo, f_hi) = planes(r.far[k]);
                let inv = _mm_set1_ps(inv);
                let o = _mm_set1_ps(o);
                (
                    _mm_add_ps(_mm_mul_ps(n_lo, inv), o),
                    _mm_add_ps(_mm_mul_ps(n_hi, inv), o),
                    _mm_add_ps(_mm_mul_ps(f_lo, inv), o),
                    _mm_add_ps(_mm_mul_ps(f_hi, inv), o),
                )
            };
            let (xn0, xn1, xf0, xf1) = axis(0, adj_inv.x, adj_o.x);
            let (yn0, yn1, yf0, yf1) = axis(1, adj_inv.y, adj_o.y);
            let (zn0, zn1, zf0, zf1) = axis(2, adj_inv.z, adj_o.z);
            let eps = _mm_set1_ps(NODE_EPSILON);
            let tm = _mm_set1_ps(tmax);
            let half = |xn, yn, zn, xf, yf, zf| {
                let tmin = _mm_max_ps(xn, _mm_max_ps(yn, zn));
                let tmx = _mm_min_ps(xf, _mm_min_ps(yf, zf));
                let tmin = _mm_max_ps(tmin, eps);
                let tmx = _mm_min_ps(tmx, tm);
                _mm_movemask_ps(_mm_cmple_ps(tmin, tmx)) as u32
            };
            half(xn0, yn0, zn0, xf0, yf0, zf0) | half(xn1, yn1, zn1, xf1, yf1, zf1) << 4
        }
    }

    /// What [`child_mask`] reads of a node that is the same for every ray of one octant: the six
    /// planes of each axis, converted to f32, in near/far order, and the node's origin and extent.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[derive(Clone, Copy)]
    pub struct NodePlanes {
        near: [[std::arch::x86_64::__m128; 2]; 3],
        far: [[std::arch::x86_64::__m128; 2]; 3],
        extent: Vec3A,
        p: Vec3A,
        child_bits8: u64,
        bit_index8: u64,
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    impl NodePlanes {
        /// `node` seen by rays with the plane order of `r` and octant `oct_inv4`.
        #[inline(always)]
        pub fn new(node: &CwBvhNode, r: &NodeRay, oct_inv4: u32) -> NodePlanes {
            use std::arch::x86_64::*;
            let base = node as *const CwBvhNode as *const u8;
            // SAFETY: as in `child_mask`.
            let planes = |off: usize| unsafe {
                let zero = _mm_setzero_si128();
                let bytes = _mm_loadl_epi64(base.add(off) as *const __m128i);
                let words = _mm_unpacklo_epi8(bytes, zero);
                [
                    _mm_cvtepi32_ps(_mm_unpacklo_epi16(words, zero)),
                    _mm_cvtepi32_ps(_mm_unpackhi_epi16(words, zero)),
                ]
            };
            let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
            NodePlanes {
                near: [planes(r.near[0]), planes(r.near[1]), planes(r.near[2])],
                far: [planes(r.far[0]), planes(r.far[1]), planes(r.far[2])],
                extent: node.compute_extent(),
                p: Vec3A::from(node.p),
                child_bits8,
                bit_index8,
            }
        }
    }

    /// [`intersect_node`] for a ray of the octant and plane order `planes` was made for: the same
    /// operations on the same values, with the per-node part done once.
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[inline(always)]
    pub fn intersect_planes(np: &NodePlanes, r: &obvhs::ray::Ray, tmax: f32) -> u32 {
        use std::arch::x86_64::*;
        let adj_inv = np.extent * r.inv_direction;
        let adj_o = (np.p - r.origin) * r.inv_direction;
        // SAFETY: SSE2 is enabled at compile time (cfg above).
        let mask = unsafe {
            let axis = |k: usize, inv: f32, o: f32| {
                let inv = _mm_set1_ps(inv);
                let o = _mm_set1_ps(o);
                (
                    _mm_add_ps(_mm_mul_ps(np.near[k][0], inv), o),
                    _mm_add_ps(_mm_mul_ps(np.near[k][1], inv), o),
                    _mm_add_ps(_mm_mul_ps(np.far[k][0], inv), o),
                    _mm_add_ps(_mm_mul_ps(np.far[k][1], inv), o),
                )
            };
            let (xn0, xn1, xf0, xf1) = axis(0, adj_inv.x, adj_o.x);
            let (yn0, yn1, yf0, yf1) = axis(1, adj_inv.y, adj_o.y);
            let (zn0, zn1, zf0, zf1) = axis(2, adj_inv.z, adj_o.z);
            let eps = _mm_set1_ps(NODE_EPSILON);
            let tm = _mm_set1_ps(tmax);
            let half = |xn, yn, zn, xf, yf, zf| {
                let tmin = _mm_max_ps(xn, _mm_max_ps(yn, zn));
                let tmx = _mm_min_ps(xf, _mm_min_ps(yf, zf));
                let tmin = _mm_max_ps(tmin, eps);
                let tmx = _mm_min_ps(tmx, tm);
                _mm_movemask_ps(_mm_cmple_ps(tmin, tmx)) as u32
            };
            half(xn0, yn0, zn0, xf0, yf0, zf0) | half(xn1, yn1, zn1, xf1, yf1, zf1) << 4
        };
        let mut m = mask;
        let mut hit_mask = 0u32;
        while m != 0 {
            let j = m.trailing_zeros() as u64 * 8;
            m &= m - 1;
            let child_bits = ((np.child_bits8 >> j) as u32) & 0xff;
            let bit_index = ((np.bit_index8 >> j) as u32) & 0xff;
            hit_mask |= child_bits << bit_index;
        }
        hit_mask
    }

    /// Portable fallback: the node itself.
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    pub struct NodePlanes<'a>(&'a CwBvhNode, u32);

    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    impl<'a> NodePlanes<'a> {
        #[inline(always)]
        pub fn new(node: &'a CwBvhNode, _r: &NodeRay, oct_inv4: u32) -> NodePlanes<'a> {
            NodePlanes(node, oct_inv4)
        }
    }

    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    #[inline(always)]
    pub fn intersect_planes(np: &NodePlanes, r: &obvhs::ray::Ray, tmax: f32) -> u32 {
        intersect_node(np.0, &NodeRay::new(r), tmax, np.1)
    }

    /// Portable fallback: obvhs's own node test.
    #[cfg(not(all(target_arch = "x86_64", target_feature = "sse2")))]
    #[inline(always)]
    fn child_mask(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32 {
        let _ = (node, r, tmax);
        unreachable!("use obvhs traversal on this target")
    }

    /// Closest hit: `f(tmax, id)` tests primitive `id` (BVH order) against the current `tmax` and
    /// returns its distance (∞ on a miss); a distance below `tmax` is kept and shrinks it. Returns the
    /// id and distance of the closest accepted primitive (`ray_traverse` semantics).
    #[inline(always)]
    pub fn closest(
        bvh: &CwBvh,
        ray: &obvhs::ray::Ray,
        mut f: impl FnMut(f32, usize) -> f32,
    ) -> Option<(u32, f32)> {
        let r = NodeRay::new(ray);
        let mut tmax = ray.tmax;
        let mut best = None;
        let mut state = bvh.new_traversal(ray.direction);
        let mut node;
        obvhs::traverse!(
            bvh,
            node,
            state,
            intersect_node(node, &r, tmax, state.oct_inv4),
            {
                let t = f(tmax, state.primitive_id as usize);
                if t < tmax {
                    tmax = t;
                    best = Some((state.primitive_id, t));
                }
            }
        );
        best
    }

    /// Any hit: true when some primitive `f(tmax, id)` returns a distance below the ray's `tmax`
    /// (`!ray_traverse_miss` semantics); stops at the first.
    #[inline(always)]
    pub fn any(bvh: &CwBvh, ray: &obvhs::ray::Ray, mut f: impl FnMut(f32, usize) -> f32) -> bool {
        let r = NodeRay::new(ray);
        let tmax = ray.tmax;
        let mut state = bvh.new_traversal(ray.direction);
        let mut node;
        let mut hit = false;
        'outer: {
            obvhs::traverse!(
                bvh,
                node,
                state,
                intersect_node(node, &r, tmax, state.oct_inv4),
                {
                    if f(tmax, state.primitive_id as usize) < tmax {
                        hit = true;
                        break 'outer;
                    }
                }
            );
        }
        hit
    }

    /// The most rays [`any_packet`] takes at once.
    pub const MAX_PACKET: usize = 64;

    /// A node's children still to visit in [`any_packet`], with the rays that hit each.
    #[derive(Clone, Copy)]
    struct PacketEntry {
        child_base: u32,
        imask: u32,
        /// Child hit bits (bit `c` for obvhs's hit bit `24 + c`) not visited yet.
        bits: u32,
        /// Per child hit bit: the rays that hit it.
        rays: [u64; 8],
    }

    /// What both packet traversals start from: the packet's plane order (it depends on the
    /// direction's signs only, the same for every ray of one octant), each ray's `tmax`, and the mask
    /// of all its rays; `None` for an empty packet or an empty BVH.
    #[inline(always)]
    fn packet_start(
        bvh: &CwBvh,
        rays: &[obvhs::ray::Ray],
        oct_inv4: u32,
    ) -> Option<(NodeRay, [f32; MAX_PACKET], u64)> {
        let n = rays.len();
        debug_assert!(n <= MAX_PACKET);
        if n == 0 || bvh.nodes.is_empty() {
            return None;
        }
        let order = NodeRay::new(&rays[0]);
        let mut tmax = [0.0f32; MAX_PACKET];
        for (i, r) in rays.iter().enumerate() {
            debug_assert_eq!(bvh.new_traversal(r.direction).oct_inv4, oct_inv4);
            tmax[i] = r.tmax;
        }
        let all = if n == 64 { u64::MAX } else { (1u64 << n) - 1 };
        Some((order, tmax, all))
    }

    /// Tests the rays `active` (bits into `rays`) against one node's children: `hm[i]` gets ray i's
    /// hit mask; returns the union of the primitive bits, the union of the child bits, and per child
    /// bit the rays that reached that child. Shared by [`any_packet`] and [`closest_packet`].
    #[inline(always)]
    fn packet_node_hits(
        np: &NodePlanes,
        active: u64,
        rays: &[obvhs::ray::Ray],
        tmax: &[f32; MAX_PACKET],
        hm: &mut [u32; MAX_PACKET],
    ) -> (u32, u32, [u64; 8]) {
        let mut prims = 0u32;
        let mut kids = 0u32;
        let mut kid_rays = [0u64; 8];
        let mut m = active;
        while m != 0 {
            let i = m.trailing_zeros() as usize;
            m &= m - 1;
            let h = intersect_planes(np, &rays[i], tmax[i]);
            hm[i] = h;
            prims |= h & 0x00ff_ffff;
            let mut c = h >> 24;
            kids |= c;
            while c != 0 {
                let b = c.trailing_zeros() as usize;
                c &= c - 1;
                kid_rays[b] |= 1u64 << i;
            }
        }
        (prims, kids, kid_rays)
    }

    /// [`any`] for up to [`MAX_PACKET`] rays of one octant (the same `oct_inv4`) at once: each node
    /// is fetched once and tested against every ray of the packet that reached it. Each ray sees the
    /// nodes and primitives it would see on its own, in the same order (obvhs orders children by
    /// octant only, and this walks the union of the rays' trees depth first in that order), so each
    /// verdict — and the primitive that decides it — is the one [`any`] gives. `f(ray, tmax, id)`
    /// tests primitive `id` for ray `ray` (an index into `rays`).
    #[inline(always)]
    pub fn any_packet(
        bvh: &CwBvh,
        rays: &[obvhs::ray::Ray],
        oct_inv4: u32,
        mut f: impl FnMut(usize, f32, usize) -> f32,
    ) {
        let Some((order, tmax, all)) = packet_start(bvh, rays, oct_inv4) else {
            return;
        };
        let mut done = 0u64;
        let mut stack: smallvec::SmallVec<[PacketEntry; 32]> = smallvec::SmallVec::new();
        let mut hm = [0u32; MAX_PACKET];
        // Visits `node` with the rays `active`: its primitives, then queues its children.
        let mut visit =
            |node: &CwBvhNode,
             active: u64,
             done: &mut u64,
             stack: &mut smallvec::SmallVec<[PacketEntry; 32]>| {
                let np = NodePlanes::new(node, &order, oct_inv4);
                let (mut prims, kids, kid_rays) =
                    packet_node_hits(&np, active, rays, &tmax, &mut hm);
                while prims != 0 {
                    let b = obvhs::cwbvh::firstbithigh(prims);
                    prims &= !(1u32 << b);
                    let id = (node.primitive_base_idx + b) as usize;
                    let mut m = active & !*done;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if hm[i] & (1u32 << b) != 0 && f(i, tmax[i], id) < tmax[i] {
                            *done |= 1u64 << i;
                        }
                    }
                }
                if kids != 0 {
                    stack.push(PacketEntry {
                        child_base: node.child_base_idx,
                        imask: node.imask as u32,
                        bits: kids,
                        rays: kid_rays,
                    });
                }
            };
        visit(&bvh.nodes[0], all, &mut done, &mut stack);
        while let Some(top) = stack.last_mut() {
            if done == all {
                return;
            }
            let c = 31 - top.bits.leading_zeros();
            top.bits &= !(1u32 << c);
            let active = top.rays[c as usize] & !done;
            let (base, imask) = (top.child_base, top.imask);
            if top.bits == 0 {
                stack.pop();
            }
            if active == 0 {
                continue;
            }
            let slot_index = c ^ (oct_inv4 & 0xff);
            let relative_index = (imask & !(0xffffffffu32 << slot_index)).count_ones();
            visit(
                &bvh.nodes[(base + relative_index) as usize],
                active,
                &mut done,
                &mut stack,
            );
        }
    }

    /// [`closest`] for up to [`MAX_PACKET`] rays of one octant at once, as [`any_packet`] does for
    /// [`any`]: each ray meets its nodes and primitives in the order [`closest`] takes them, with the
    /// same shrinking `tmax`, so it finds the same primitive at the same distance. `f(ray, tmax, id)`
    /// tests primitive `id` for ray `ray` and returns its distance (∞ on a miss); the result for ray
    /// `i` is written to `best[i]`.
    #[inline(always)]
    pub fn closest_packet(
        bvh: &CwBvh,
        rays: &[obvhs::ray::Ray],
        oct_inv4: u32,
        best: &mut [Option<(u32, f32)>],
        mut f: impl FnMut(usize, f32, usize) -> f32,
    ) {
        let Some((order, mut tmax, all)) = packet_start(bvh, rays, oct_inv4) else {
            return;
        };
        let mut stack: smallvec::SmallVec<[PacketEntry; 32]> = smallvec::SmallVec::new();
        let mut hm = [0u32; MAX_PACKET];
        let mut visit =
            |node: &CwBvhNode, active: u64, stack: &mut smallvec::SmallVec<[PacketEntry; 32]>| {
                let np = NodePlanes::new(node, &order, oct_inv4);
                let (mut prims, kids, kid_rays) =
                    packet_node_hits(&np, active, rays, &tmax, &mut hm);
                while prims != 0 {
                    let b = obvhs::cwbvh::firstbithigh(prims);
                    prims &= !(1u32 << b);
                    let id = node.primitive_base_idx + b;
                    let mut m = active;
                    while m != 0 {
                        let i = m.trailing_zeros() as usize;
                        m &= m - 1;
                        if hm[i] & (1u32 << b) != 0 {
                            let t = f(i, tmax[i], id as usize);
                            if t < tmax[i] {
                                tmax[i] = t;
                                best[i] = Some((id, t));
                            }
                        }
                    }
                }
                if kids != 0 {
                    stack.push(PacketEntry {
                        child_base: node.child_base_idx,
                        imask: node.imask as u32,
                        bits: kids,
                        rays: kid_rays,
                    });
                }
            };
        visit(&bvh.nodes[0], all, &mut stack);
        while let Some(top) = stack.last_mut() {
            let c = 31 - top.bits.leading_zeros();
            top.bits &= !(1u32 << c);
            let active = top.rays[c as usize];
            let (base, imask) = (top.child_base, top.imask);
            if top.bits == 0 {
                stack.pop();
            }
            let slot_index = c ^ (oct_inv4 & 0xff);
            let relative_index = (imask & !(0xffffffffu32 << slot_index)).count_ones();
            visit(
                &bvh.nodes[(base + relative_index) as usize],
                active,
                &mut stack,
            );
        }
    }
}
