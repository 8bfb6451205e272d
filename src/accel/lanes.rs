//! The arithmetic of the node tests, once per instruction set: a few lane-wise f32 operations
//! ([`Lanes`]) for testing many rays against one child box, and the one-ray test of a node's eight
//! children ([`OneRay`]).
//!
//! Every implementation performs the same IEEE operations on the same values in the same order: a
//! separate multiply and add (never a fused multiply-add), and `max`/`min` with the semantics of
//! SSE's `maxps`/`minps` (`a > b ? a : b`, `a < b ? a : b`), which every x86 width shares and the
//! portable code spells out. So every kernel computes the same child masks bit for bit.

use super::bvh::{BvhRay, CwBvhNode};
use glam::Vec3A;

/// obvhs's clamp on a child's entry distance (its `cwbvh::node::EPSILON` is private): children
/// entered nearer than this, in units of the direction's length, are missed (see `bvh_ray`).
pub const NODE_EPSILON: f32 = 0.0001;

/// `W` f32 lanes and the operations the packet node test needs.
///
/// # Safety
/// The methods use instructions of the implementing kernel; they may only run where that kernel is
/// available (the dispatch in `accel::Kernel` ensures it).
pub trait Lanes {
    const W: usize;
    type V: Copy;
    unsafe fn splat(x: f32) -> Self::V;
    /// `W` floats from `p` (any alignment).
    unsafe fn load(p: *const f32) -> Self::V;
    unsafe fn add(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn sub(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn mul(a: Self::V, b: Self::V) -> Self::V;
    /// `a > b ? a : b` per lane.
    unsafe fn max(a: Self::V, b: Self::V) -> Self::V;
    /// `a < b ? a : b` per lane.
    unsafe fn min(a: Self::V, b: Self::V) -> Self::V;
    unsafe fn div(a: Self::V, b: Self::V) -> Self::V;
    /// Writes the `W` lanes to `p`.
    unsafe fn store(p: *mut f32, v: Self::V);
    /// Bit `i` set where `a[i] <= b[i]` (clear where either is NaN); likewise `<`, `>`, `==`.
    unsafe fn le(a: Self::V, b: Self::V) -> u64;
    unsafe fn lt(a: Self::V, b: Self::V) -> u64;
    unsafe fn gt(a: Self::V, b: Self::V) -> u64;
    unsafe fn eq(a: Self::V, b: Self::V) -> u64;
    /// Per lane `i`: `a[i]` where bit `i` of `mask` is set, else `b[i]` (bits moved, not computed).
    unsafe fn select(mask: u64, a: Self::V, b: Self::V) -> Self::V;
    /// The smallest lane of `v`, which holds no NaN (so the order of the comparisons is free).
    #[inline(always)]
    unsafe fn hmin(v: Self::V) -> f32 {
        let mut a = [0.0f32; 64];
        // SAFETY: as for the other methods.
        unsafe { Self::store(a.as_mut_ptr(), v) };
        a[1..Self::W]
            .iter()
            .fold(a[0], |m, &x| if x < m { x } else { m })
    }
    /// The largest lane of `v`, which holds no NaN.
    #[inline(always)]
    unsafe fn hmax(v: Self::V) -> f32 {
        let mut a = [0.0f32; 64];
        // SAFETY: as for the other methods.
        unsafe { Self::store(a.as_mut_ptr(), v) };
        a[1..Self::W]
            .iter()
            .fold(a[0], |m, &x| if x > m { x } else { m })
    }
    /// The sum of the lanes of `v` in some order (for a test of finiteness).
    #[inline(always)]
    unsafe fn hsum(v: Self::V) -> f32 {
        let mut a = [0.0f32; 64];
        // SAFETY: as for the other methods.
        unsafe { Self::store(a.as_mut_ptr(), v) };
        a[..Self::W].iter().sum()
    }
}

/// A ray prepared for the one-ray node test: origin, reciprocal direction, and which of each axis's
/// planes is near (min/max swapped on negative directions).
#[derive(Clone, Copy, Debug)]
pub struct NodeRay {
    pub origin: Vec3A,
    pub inv: Vec3A,
    pub neg: [bool; 3],
}

impl NodeRay {
    #[inline(always)]
    pub fn new(ray: &BvhRay) -> NodeRay {
        let d = ray.direction;
        NodeRay {
            origin: ray.origin,
            inv: ray.inv_direction,
            neg: [d.x < 0.0, d.y < 0.0, d.z < 0.0],
        }
    }
}

/// The quantised near and far planes of the three axes as 64-bit words (byte `i` = child slot `i`),
/// read through the node's public fields.
#[inline(always)]
pub fn plane_words(node: &CwBvhNode, neg: [bool; 3]) -> ([u64; 3], [u64; 3]) {
    let w = u64::from_le_bytes;
    let pick = |n: bool, lo: [u8; 8], hi: [u8; 8]| if n { (w(hi), w(lo)) } else { (w(lo), w(hi)) };
    let (nx, fx) = pick(neg[0], node.child_min_x, node.child_max_x);
    let (ny, fy) = pick(neg[1], node.child_min_y, node.child_max_y);
    let (nz, fz) = pick(neg[2], node.child_min_z, node.child_max_z);
    ([nx, ny, nz], [fx, fy, fz])
}

/// The one-ray test of a node's eight children.
pub trait OneRay {
    /// Bit `i` set where child slot `i`'s box meets the ray in `[NODE_EPSILON, tmax]`.
    ///
    /// # Safety
    /// As for [`Lanes`].
    unsafe fn child_mask(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32;
}

/// `a > b ? a : b`, as `maxps`.
#[inline(always)]
fn max_sse(a: f32, b: f32) -> f32 {
    if a > b { a } else { b }
}

/// `a < b ? a : b`, as `minps`.
#[inline(always)]
fn min_sse(a: f32, b: f32) -> f32 {
    if a < b { a } else { b }
}

/// Plain Rust, for every target.
#[derive(Clone, Copy)]
pub struct Portable;

impl Lanes for Portable {
    const W: usize = 8;
    type V = [f32; 8];
    #[inline(always)]
    unsafe fn splat(x: f32) -> [f32; 8] {
        [x; 8]
    }
    #[inline(always)]
    unsafe fn load(p: *const f32) -> [f32; 8] {
        // SAFETY: the caller passes 8 readable floats.
        unsafe { std::ptr::read_unaligned(p as *const [f32; 8]) }
    }
    #[inline(always)]
    unsafe fn add(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| a[i] + b[i])
    }
    #[inline(always)]
    unsafe fn sub(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| a[i] - b[i])
    }
    #[inline(always)]
    unsafe fn mul(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| a[i] * b[i])
    }
    #[inline(always)]
    unsafe fn max(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| max_sse(a[i], b[i]))
    }
    #[inline(always)]
    unsafe fn min(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| min_sse(a[i], b[i]))
    }
    #[inline(always)]
    unsafe fn div(a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| a[i] / b[i])
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: [f32; 8]) {
        // SAFETY: the caller passes room for 8 floats.
        unsafe { std::ptr::write_unaligned(p as *mut [f32; 8], v) }
    }
    #[inline(always)]
    unsafe fn le(a: [f32; 8], b: [f32; 8]) -> u64 {
        mask8(|i| a[i] <= b[i])
    }
    #[inline(always)]
    unsafe fn lt(a: [f32; 8], b: [f32; 8]) -> u64 {
        mask8(|i| a[i] < b[i])
    }
    #[inline(always)]
    unsafe fn gt(a: [f32; 8], b: [f32; 8]) -> u64 {
        mask8(|i| a[i] > b[i])
    }
    #[inline(always)]
    unsafe fn eq(a: [f32; 8], b: [f32; 8]) -> u64 {
        mask8(|i| a[i] == b[i])
    }
    #[inline(always)]
    unsafe fn select(mask: u64, a: [f32; 8], b: [f32; 8]) -> [f32; 8] {
        std::array::from_fn(|i| if mask >> i & 1 != 0 { a[i] } else { b[i] })
    }
}

#[inline(always)]
fn mask8(f: impl Fn(usize) -> bool) -> u64 {
    let mut m = 0;
    for i in 0..8 {
        m |= (f(i) as u64) << i;
    }
    m
}

impl OneRay for Portable {
    #[inline(always)]
    unsafe fn child_mask(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32 {
        let adj_inv = node.compute_extent() * r.inv;
        let adj_o = (Vec3A::from(node.p) - r.origin) * r.inv;
        let (near, far) = plane_words(node, r.neg);
        let (ai, ao) = (adj_inv.to_array(), adj_o.to_array());
        let plane =
            |w: u64, c: usize, k: usize| ((w >> (8 * c)) & 0xff) as u8 as f32 * ai[k] + ao[k];
        let mut mask = 0u32;
        for c in 0..8 {
            let tmin = max_sse(
                plane(near[0], c, 0),
                max_sse(plane(near[1], c, 1), plane(near[2], c, 2)),
            );
            let tmx = min_sse(
                plane(far[0], c, 0),
                min_sse(plane(far[1], c, 1), plane(far[2], c, 2)),
            );
            let tmin = max_sse(tmin, NODE_EPSILON);
            let tmx = min_sse(tmx, tmax);
            mask |= ((tmin <= tmx) as u32) << c;
        }
        mask
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512, Sse2};

#[cfg(target_arch = "x86_64")]
mod x86 {
    // Every function here is an `unsafe fn` whose whole body is intrinsics (see the SAFETY note).
    #![allow(unsafe_op_in_unsafe_fn)]
    use super::{CwBvhNode, Lanes, NODE_EPSILON, NodeRay, OneRay, plane_words};
    use glam::Vec3A;
    use std::arch::x86_64::*;

    /// 4 lanes (every x86_64 CPU).
    #[derive(Clone, Copy)]
    pub struct Sse2;
    /// 8 lanes.
    #[derive(Clone, Copy)]
    pub struct Avx2;
    /// 16 lanes (AVX-512F with BW and VL); its one-ray node test is AVX2's.
    #[derive(Clone, Copy)]
    pub struct Avx512;

    // SAFETY (all blocks below): the dispatch runs these only where the kernel's features exist.
    impl Lanes for Sse2 {
        const W: usize = 4;
        type V = __m128;
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m128 {
            _mm_set1_ps(x)
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m128 {
            unsafe { _mm_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn add(a: __m128, b: __m128) -> __m128 {
            _mm_add_ps(a, b)
        }
        #[inline(always)]
        unsafe fn sub(a: __m128, b: __m128) -> __m128 {
            _mm_sub_ps(a, b)
        }
        #[inline(always)]
        unsafe fn mul(a: __m128, b: __m128) -> __m128 {
            _mm_mul_ps(a, b)
        }
        #[inline(always)]
        unsafe fn max(a: __m128, b: __m128) -> __m128 {
            _mm_max_ps(a, b)
        }
        #[inline(always)]
        unsafe fn min(a: __m128, b: __m128) -> __m128 {
            _mm_min_ps(a, b)
        }
        #[inline(always)]
        unsafe fn div(a: __m128, b: __m128) -> __m128 {
            _mm_div_ps(a, b)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m128) {
            _mm_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn le(a: __m128, b: __m128) -> u64 {
            _mm_movemask_ps(_mm_cmple_ps(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn lt(a: __m128, b: __m128) -> u64 {
            _mm_movemask_ps(_mm_cmplt_ps(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn gt(a: __m128, b: __m128) -> u64 {
            _mm_movemask_ps(_mm_cmpgt_ps(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn eq(a: __m128, b: __m128) -> u64 {
            _mm_movemask_ps(_mm_cmpeq_ps(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn select(mask: u64, a: __m128, b: __m128) -> __m128 {
            let bit = _mm_setr_epi32(1, 2, 4, 8);
            let m = _mm_and_si128(_mm_set1_epi32(mask as i32), bit);
            let m = _mm_castsi128_ps(_mm_cmpeq_epi32(m, bit));
            _mm_or_ps(_mm_and_ps(m, a), _mm_andnot_ps(m, b))
        }
    }

    impl Lanes for Avx2 {
        const W: usize = 8;
        type V = __m256;
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m256 {
            unsafe { _mm256_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m256 {
            unsafe { _mm256_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn add(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_add_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn sub(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_sub_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn mul(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_mul_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn max(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_max_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn min(a: __m256, b: __m256) -> __m256 {
            unsafe { _mm256_min_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn div(a: __m256, b: __m256) -> __m256 {
            _mm256_div_ps(a, b)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m256) {
            _mm256_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn le(a: __m256, b: __m256) -> u64 {
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn lt(a: __m256, b: __m256) -> u64 {
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LT_OQ>(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn gt(a: __m256, b: __m256) -> u64 {
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_GT_OQ>(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn eq(a: __m256, b: __m256) -> u64 {
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_EQ_OQ>(a, b)) as u64
        }
        #[inline(always)]
        unsafe fn select(mask: u64, a: __m256, b: __m256) -> __m256 {
            let bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
            let m = _mm256_and_si256(_mm256_set1_epi32(mask as i32), bit);
            _mm256_blendv_ps(b, a, _mm256_castsi256_ps(_mm256_cmpeq_epi32(m, bit)))
        }
    }

    impl Lanes for Avx512 {
        const W: usize = 16;
        type V = __m512;
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            unsafe { _mm512_set1_ps(x) }
        }
        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m512 {
            unsafe { _mm512_loadu_ps(p) }
        }
        #[inline(always)]
        unsafe fn add(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_add_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn sub(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_sub_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn mul(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_mul_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn max(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_max_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn min(a: __m512, b: __m512) -> __m512 {
            unsafe { _mm512_min_ps(a, b) }
        }
        #[inline(always)]
        unsafe fn div(a: __m512, b: __m512) -> __m512 {
            _mm512_div_ps(a, b)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m512) {
            _mm512_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn le(a: __m512, b: __m512) -> u64 {
            _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b) as u64
        }
        #[inline(always)]
        unsafe fn lt(a: __m512, b: __m512) -> u64 {
            _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b) as u64
        }
        #[inline(always)]
        unsafe fn gt(a: __m512, b: __m512) -> u64 {
            _mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, b) as u64
        }
        #[inline(always)]
        unsafe fn eq(a: __m512, b: __m512) -> u64 {
            _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(a, b) as u64
        }
        #[inline(always)]
        unsafe fn select(mask: u64, a: __m512, b: __m512) -> __m512 {
            _mm512_mask_blend_ps(mask as u16, b, a)
        }
        #[inline(always)]
        unsafe fn hmin(v: __m512) -> f32 {
            _mm512_reduce_min_ps(v)
        }
        #[inline(always)]
        unsafe fn hmax(v: __m512) -> f32 {
            _mm512_reduce_max_ps(v)
        }
        #[inline(always)]
        unsafe fn hsum(v: __m512) -> f32 {
            _mm512_reduce_add_ps(v)
        }
    }

    /// 8 quantised planes (one byte each) as two vectors of 4 floats.
    #[inline(always)]
    unsafe fn planes4(w: u64) -> [__m128; 2] {
        let zero = _mm_setzero_si128();
        let bytes = _mm_cvtsi64_si128(w as i64);
        let words = _mm_unpacklo_epi8(bytes, zero);
        [
            _mm_cvtepi32_ps(_mm_unpacklo_epi16(words, zero)),
            _mm_cvtepi32_ps(_mm_unpackhi_epi16(words, zero)),
        ]
    }

    impl OneRay for Sse2 {
        #[inline(always)]
        unsafe fn child_mask(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32 {
            let adj_inv = node.compute_extent() * r.inv;
            let adj_o = (Vec3A::from(node.p) - r.origin) * r.inv;
            let (near, far) = plane_words(node, r.neg);
            unsafe {
                let axis = |k: usize, inv: f32, o: f32| {
                    let (n, f) = (planes4(near[k]), planes4(far[k]));
                    let inv = _mm_set1_ps(inv);
                    let o = _mm_set1_ps(o);
                    (
                        _mm_add_ps(_mm_mul_ps(n[0], inv), o),
                        _mm_add_ps(_mm_mul_ps(n[1], inv), o),
                        _mm_add_ps(_mm_mul_ps(f[0], inv), o),
                        _mm_add_ps(_mm_mul_ps(f[1], inv), o),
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
    }

    /// 8 quantised planes as one vector of 8 floats.
    #[inline(always)]
    unsafe fn planes8(w: u64) -> __m256 {
        unsafe { _mm256_cvtepi32_ps(_mm256_cvtepu8_epi32(_mm_cvtsi64_si128(w as i64))) }
    }

    /// The 8-wide one-ray test shared by [`Avx2`] and [`Avx512`].
    #[inline(always)]
    unsafe fn child_mask8(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32 {
        let adj_inv = node.compute_extent() * r.inv;
        let adj_o = (Vec3A::from(node.p) - r.origin) * r.inv;
        let (near, far) = plane_words(node, r.neg);
        unsafe {
            let t = |w: u64, inv: f32, o: f32| {
                _mm256_add_ps(
                    _mm256_mul_ps(planes8(w), _mm256_set1_ps(inv)),
                    _mm256_set1_ps(o),
                )
            };
            let xn = t(near[0], adj_inv.x, adj_o.x);
            let yn = t(near[1], adj_inv.y, adj_o.y);
            let zn = t(near[2], adj_inv.z, adj_o.z);
            let xf = t(far[0], adj_inv.x, adj_o.x);
            let yf = t(far[1], adj_inv.y, adj_o.y);
            let zf = t(far[2], adj_inv.z, adj_o.z);
            let tmin = _mm256_max_ps(xn, _mm256_max_ps(yn, zn));
            let tmx = _mm256_min_ps(xf, _mm256_min_ps(yf, zf));
            let tmin = _mm256_max_ps(tmin, _mm256_set1_ps(NODE_EPSILON));
            let tmx = _mm256_min_ps(tmx, _mm256_set1_ps(tmax));
            _mm256_movemask_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(tmin, tmx)) as u32
        }
    }

    impl OneRay for Avx2 {
        #[inline(always)]
        unsafe fn child_mask(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32 {
            unsafe { child_mask8(node, r, tmax) }
        }
    }

    impl OneRay for Avx512 {
        #[inline(always)]
        unsafe fn child_mask(node: &CwBvhNode, r: &NodeRay, tmax: f32) -> u32 {
            unsafe { child_mask8(node, r, tmax) }
        }
    }
}

/// Evaluates `$body` with the type `$l` set to the lanes type of kernel `$k`, inside a function
/// compiled for that kernel's instruction set (so the generic code inlined into it uses those
/// instructions; the closure is forced inline, since one left out of line is compiled without
/// them and calls every intrinsic: 10-20x slower). `$body` may call the kernel's unsafe functions: the kernel was checked available
/// when it was chosen.
macro_rules! dispatch {
    ($k:expr, $l:ident => $body:expr) => {{
        match $k {
            #[cfg(target_arch = "x86_64")]
            Kernel::Sse2 => dispatch!(@arm $l = lanes::Sse2, $body),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => dispatch!(@arm $l = lanes::Avx2, $crate::util::cpu::with_avx2(#[inline(always)] || $body)),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => dispatch!(@arm $l = lanes::Avx512, $crate::util::cpu::with_avx512(#[inline(always)] || $body)),
            _ => dispatch!(@arm $l = Portable, $body),
        }
    }};
    (@arm $l:ident = $t:ty, $e:expr) => {{
        type $l = $t;
        #[allow(unused_unsafe)]
        unsafe {
            $e
        }
    }};
}
