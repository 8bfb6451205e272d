//! Interval culling of whole packets (after Boulos et al. 2006, *Geometric and arithmetic culling
//! methods for entire ray packets*): bounds on the packet's origins and reciprocal directions give,
//! for all eight children of a node at once, an interval that holds every ray's slab distances. A
//! child whose interval proves that every ray misses it is dropped before the per-ray tests.
//!
//! The test must never drop a child that some ray's exact f32 test would enter, or the per-ray
//! results (and so the images) would change. [`Bounds::keep_lanes`] states why its margin is enough.

use glam::Vec3A;

use super::lanes::Lanes;
use super::lanes::NODE_EPSILON;
#[cfg(test)]
use super::rays::Lanes64;
use super::rays::Packet;

/// [`Bounds::keep_lanes`]' lane signs: the eight near planes, then the eight far ones.
static SIGNS: [f32; 16] = [
    1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0,
];

/// The widest spread of a direction component for which [`Bounds::coherent`] holds.
const SPREAD: f32 = 0.25;

/// Per axis, the hull of a packet's origins and of its reciprocal directions (which share a sign).
#[derive(Clone, Copy, Debug)]
pub struct Bounds {
    o_lo: Vec3A,
    o_hi: Vec3A,
    inv_lo: Vec3A,
    inv_hi: Vec3A,
    /// The sum of the magnitudes of all the values: finite only if they all are (which the margin
    /// argument needs; `min`/`max` would pass over a NaN). If not, nothing is culled.
    sum: Vec3A,
}

impl Default for Bounds {
    /// The hull of no rays.
    fn default() -> Bounds {
        let inf = Vec3A::splat(f32::INFINITY);
        Bounds {
            o_lo: inf,
            o_hi: -inf,
            inv_lo: inf,
            inv_hi: -inf,
            sum: Vec3A::ZERO,
        }
    }
}

impl Bounds {
    /// The hull of the rays of `pk`.
    #[cfg(test)]
    pub fn of(pk: &Packet) -> Bounds {
        let mut b = Bounds::default();
        for i in 0..pk.n {
            let lane = |a: &[Lanes64; 3]| Vec3A::new(a[0].0[i], a[1].0[i], a[2].0[i]);
            b.push(lane(&pk.o), lane(&pk.inv));
        }
        b
    }

    /// [`Bounds::of`], `L::W` rays at a time: the same bounds (`min` and `max` are exact), and a
    /// sum that is finite only if every value is (the values themselves, added in some order: an
    /// infinity or a NaN makes it non-finite, and an overflow only turns the culling off).
    ///
    /// # Safety
    /// Kernel `L` must be available.
    #[inline(always)]
    pub unsafe fn of_lanes<L: Lanes>(pk: &Packet) -> Bounds {
        // SAFETY: the caller's kernel is available; loads stay inside the 64-lane arrays.
        unsafe {
            let (inf, zero) = (L::splat(f32::INFINITY), L::splat(0.0));
            let ninf = L::splat(f32::NEG_INFINITY);
            // Origins then reciprocals, per axis.
            let mut lo = [inf; 6];
            let mut hi = [ninf; 6];
            let mut sum = zero;
            let mut g = 0;
            while g < pk.n {
                // The lanes of this group that hold rays (those after `n` are stale).
                let valid = if pk.n - g >= L::W {
                    u64::MAX
                } else {
                    (1u64 << (pk.n - g)) - 1
                };
                for k in 0..6 {
                    let row = if k < 3 { &pk.o[k] } else { &pk.inv[k - 3] };
                    let x = L::load(row.0.as_ptr().add(g));
                    // `min`/`max` pass over a NaN lane; the sum does not (and a sum of finite
                    // values that overflows only stops the culling).
                    if valid == u64::MAX {
                        lo[k] = L::min(x, lo[k]);
                        hi[k] = L::max(x, hi[k]);
                        sum = L::add(sum, x);
                    } else {
                        lo[k] = L::min(L::select(valid, x, inf), lo[k]);
                        hi[k] = L::max(L::select(valid, x, ninf), hi[k]);
                        sum = L::add(sum, L::select(valid, x, zero));
                    }
                }
                g += L::W;
            }
            let (lo, hi) = (lo.map(|v| L::hmin(v)), hi.map(|v| L::hmax(v)));
            let sum = L::hsum(sum);
            Bounds {
                o_lo: Vec3A::new(lo[0], lo[1], lo[2]),
                o_hi: Vec3A::new(hi[0], hi[1], hi[2]),
                inv_lo: Vec3A::new(lo[3], lo[4], lo[5]),
                inv_hi: Vec3A::new(hi[3], hi[4], hi[5]),
                sum: Vec3A::splat(sum),
            }
        }
    }

    /// Whether the rays' directions are close enough for a packet walk and its culling to pay: the
    /// spread of each direction component (of the unit direction, from the reciprocals of its
    /// scaled copy) is at most `SPREAD`. A wider packet would rarely prove a miss and would visit
    /// the union of its rays' nodes: it is traced one ray at a time.
    #[inline(always)]
    pub fn coherent(&self) -> bool {
        // Components of the unit direction, from `inv = 1 / (d · DIR_SCALE)`.
        let d = |inv: Vec3A| Vec3A::splat(super::bvh::INV_DIR_SCALE) / inv;
        let spread = (d(self.inv_lo) - d(self.inv_hi)).abs();
        spread.max_element() <= SPREAD
    }

    /// The hull's corners: origins low and high, reciprocals low and high.
    #[cfg(test)]
    pub fn hull(&self) -> [Vec3A; 4] {
        [self.o_lo, self.o_hi, self.inv_lo, self.inv_hi]
    }

    /// Whether its sum is finite.
    #[cfg(test)]
    pub fn finite(&self) -> bool {
        self.sum.is_finite()
    }

    /// Adds a ray `(origin, inv_direction)` to the hull.
    #[cfg(test)]
    #[inline(always)]
    pub fn push(&mut self, o: Vec3A, inv: Vec3A) {
        self.o_lo = self.o_lo.min(o);
        self.o_hi = self.o_hi.max(o);
        self.inv_lo = self.inv_lo.min(inv);
        self.inv_hi = self.inv_hi.max(inv);
        self.sum += o.abs() + inv.abs();
    }

    /// [`Bounds::keep_lanes`] one child and one axis at a time, as the scalar reference the tests
    /// hold the lanes to.
    #[cfg(test)]
    pub fn keep(
        &self,
        p: Vec3A,
        e: Vec3A,
        planes: &[[f32; 16]; 3],
        occupied: u32,
        tmax_hi: f32,
    ) -> u32 {
        if !self.sum.is_finite() {
            return occupied;
        }
        // Per axis: the four corners' `A` and `fl(p − o)·v`, and the margin. All finite here (the
        // margin check bounds every `q·A + B` below 1e36), so `min`/`max` may be spelled as
        // comparisons.
        let mut a = [[0.0f32; 4]; 3];
        let mut b = [[0.0f32; 4]; 3];
        let mut margin = [0.0f32; 3];
        for k in 0..3 {
            let (v_lo, v_hi) = (self.inv_lo[k], self.inv_hi[k]);
            let (a_lo, a_hi) = (e[k] * v_lo, e[k] * v_hi);
            let (d_lo, d_hi) = (p[k] - self.o_hi[k], p[k] - self.o_lo[k]);
            a[k] = [a_lo, a_lo, a_hi, a_hi];
            b[k] = [d_lo * v_lo, d_hi * v_lo, d_lo * v_hi, d_hi * v_hi];
            let b_max = b[k].iter().fold(0.0f32, |m, c| m.max(c.abs()));
            let s_max = 255.0 * e[k] * v_lo.abs().max(v_hi.abs()) + b_max;
            margin[k] = s_max * (1.0 / 1_048_576.0) + f32::MIN_POSITIVE;
            if !(margin[k] < 1e30) {
                return occupied;
            }
        }
        let min = |x: f32, y: f32| if x < y { x } else { y };
        let max = |x: f32, y: f32| if x > y { x } else { y };
        let mut lb = [NODE_EPSILON; 8];
        let mut ub = [tmax_hi; 8];
        for k in 0..3 {
            let ([a0, a1, a2, a3], [b0, b1, b2, b3], m) = (a[k], b[k], margin[k]);
            for c in 0..8 {
                let (qn, qf) = (planes[k][c], planes[k][8 + c]);
                let n_lo = min(
                    min(qn * a0 + b0, qn * a1 + b1),
                    min(qn * a2 + b2, qn * a3 + b3),
                ) - m;
                let f_hi = max(
                    max(qf * a0 + b0, qf * a1 + b1),
                    max(qf * a2 + b2, qf * a3 + b3),
                ) + m;
                lb[c] = max(lb[c], n_lo);
                ub[c] = min(ub[c], f_hi);
            }
        }
        let mut keep = 0u32;
        for c in 0..8 {
            keep |= ((lb[c] <= ub[c]) as u32) << c;
        }
        occupied & keep
    }

    /// The child slots of `occupied` that some ray of the packet may enter, given the node's origin
    /// `p`, its extent `e` (a power of two, or 0) and its quantised near and far planes per axis in
    /// the packet's octant (as the per-ray test reads them), and `tmax_hi`, at least every ray's
    /// `tmax` (NaN lanes aside: their test fails anyway).
    ///
    /// Why it is conservative. A ray's test computes, per axis and plane `q` (an integer 0..255),
    /// `t = fl(fl(q·A) + fl(fl(p − o)·v))` with `A = e·v` exact (`e` is a power of two), where
    /// `o`, `v` are its origin and reciprocal direction, then `tmin = max(t_near.., NODE_EPSILON)`,
    /// `tmx = min(t_far.., tmax)` and enters when `tmin <= tmx`. With unit roundoff `u = 2^-24`, the
    /// computed `t` is within `3.0001·u·S` of the real `T(o, v) = q·e·v + (p − o)·v`, where
    /// `S = |q·e·v| + |(p − o)·v|` (three roundings on the second term, two on the first). `T` is
    /// bilinear in `(o, v)`, so over the box `[o_lo, o_hi] × [v_lo, v_hi]` it lies between its
    /// values at the four corners, which we compute with the same operations, each again within
    /// `3.0001·u·S` of the corner's `T`. So every ray's `t` lies within `6.0002·u·S_max` of the
    /// corners' computed min and max, with `S_max = 255·e·max|v| + max over the corners |fl(p−o)·v|`
    /// (up to its own few roundings). We widen by `M = 2^-20·S_max = 16·u·S_max` (plus
    /// `f32::MIN_POSITIVE` for subnormal results): more than twice what is needed, leaving room for
    /// the rounding of `min − M` and `max + M` (at most `u·(S_max + M)` each). Then the lower bound
    /// of every near plane and the upper bound of every far plane hold for every ray; `max` and
    /// `min` are monotone and exact, so `lb = max(lb_x, lb_y, lb_z, NODE_EPSILON) <= tmin` and
    /// `ub = min(ub_x, ub_y, ub_z, tmax_hi) >= tmx` for every ray, and `lb > ub` proves that every
    /// ray misses. All of this needs finite values: a packet with a non-finite origin or reciprocal,
    /// or an axis whose `M` is not below 1e30 (so nothing the rays compute can overflow), culls
    /// nothing.
    ///
    /// The sixteen planes of an axis (the eight near, then the eight far) are one row of lanes,
    /// `L::W` at a time: each far plane's bound is computed negated, as the near planes' are
    /// (`fl(q·(−A) + (−B)) = −fl(q·A + B)` and `min(−x..) = −max(x..)` exactly), so that every lane
    /// does the same operations.
    ///
    /// # Safety
    /// Kernel `L` must be available.
    #[inline(always)]
    pub unsafe fn keep_lanes<L: Lanes>(
        &self,
        p: Vec3A,
        e: Vec3A,
        planes: &[[f32; 16]; 3],
        occupied: u32,
        tmax_hi: f32,
    ) -> u32 {
        if !self.sum.is_finite() {
            return occupied;
        }
        // `keep`'s values for the three axes at once (the same IEEE operations per component).
        let (v_lo, v_hi) = (self.inv_lo, self.inv_hi);
        let (a_lo, a_hi) = (e * v_lo, e * v_hi);
        let (d_lo, d_hi) = (p - self.o_hi, p - self.o_lo);
        let b = [d_lo * v_lo, d_hi * v_lo, d_lo * v_hi, d_hi * v_hi];
        // (Finite, so `max` in any order gives `keep`'s value.)
        let b_max = b[0].abs().max(b[1].abs()).max(b[2].abs().max(b[3].abs()));
        let s_max = Vec3A::splat(255.0) * e * v_lo.abs().max(v_hi.abs()) + b_max;
        let margin = s_max * (1.0 / 1_048_576.0) + Vec3A::splat(f32::MIN_POSITIVE);
        if !margin.cmplt(Vec3A::splat(1e30)).all() {
            return occupied;
        }
        // Per lane: the bound so far, `lb` for a near plane and `−ub` for a far one.
        let mut acc = [0.0f32; 32];
        // SAFETY: the caller's kernel is available; loads and stores stay inside the arrays.
        unsafe {
            let mut g = 0;
            while g < 16 {
                // +1 on a near plane's lane, −1 on a far one's (multiplying by it is exact).
                let sign = L::load(SIGNS.as_ptr().add(g));
                let signed = |x: f32| L::mul(L::splat(x), sign);
                let near = L::gt(sign, L::splat(0.0));
                let mut bound = L::select(near, L::splat(NODE_EPSILON), L::splat(-tmax_hi));
                for k in 0..3 {
                    let q = L::load(planes[k].as_ptr().add(g));
                    let qa_lo = L::mul(q, signed(a_lo[k]));
                    let qa_hi = L::mul(q, signed(a_hi[k]));
                    let t0 = L::add(qa_lo, signed(b[0][k]));
                    let t1 = L::add(qa_lo, signed(b[1][k]));
                    let t2 = L::add(qa_hi, signed(b[2][k]));
                    let t3 = L::add(qa_hi, signed(b[3][k]));
                    let lo = L::min(L::min(t0, t1), L::min(t2, t3));
                    bound = L::max(bound, L::sub(lo, L::splat(margin[k])));
                }
                L::store(acc.as_mut_ptr().add(g), bound);
                g += L::W;
            }
            // `lb <= ub`, as `lb <= −(−ub)`, eight children at a time (or `L::W`).
            let mut keep = 0u64;
            let mut c = 0;
            while c < 8 {
                let lb = L::load(acc.as_ptr().add(c));
                let neg_ub = L::load(acc.as_ptr().add(8 + c));
                keep |= L::le(lb, L::sub(L::splat(0.0), neg_ub)) << c;
                c += L::W;
            }
            occupied & keep as u32 & 0xff
        }
    }
}
