//! Interval culling of whole packets (after Boulos et al. 2006, *Geometric and arithmetic culling
//! methods for entire ray packets*): bounds on the packet's origins and reciprocal directions give,
//! for all eight children of a node at once, an interval that holds every ray's slab distances. A
//! child whose interval proves that every ray misses it is dropped before the per-ray tests.
//!
//! The test must never drop a child that some ray's exact f32 test would enter, or the per-ray
//! results (and so the images) would change. [`Bounds::keep`] states why its margin is enough.

use glam::Vec3A;

use super::lanes::NODE_EPSILON;
use super::walk::{Lanes64, Packet};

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
    pub fn of(pk: &Packet) -> Bounds {
        let mut b = Bounds::default();
        for i in 0..pk.n {
            let lane = |a: &[Lanes64; 3]| Vec3A::new(a[0].0[i], a[1].0[i], a[2].0[i]);
            b.push(lane(&pk.o), lane(&pk.inv));
        }
        b
    }

    /// Whether the rays' directions are close enough for culling to pay: the spread of each
    /// direction component (of the unit direction, from the reciprocals of its scaled copy) is at
    /// most `SPREAD`. A wider packet would rarely prove a miss and only pay for the test.
    #[inline(always)]
    pub fn coherent(&self) -> bool {
        // Components of the unit direction, from `inv = 1 / (d · DIR_SCALE)`.
        let d = |inv: Vec3A| Vec3A::splat(super::INV_DIR_SCALE) / inv;
        let spread = (d(self.inv_lo) - d(self.inv_hi)).abs();
        spread.max_element() <= SPREAD
    }

    /// Adds a ray `(origin, inv_direction)` to the hull.
    #[inline(always)]
    pub fn push(&mut self, o: Vec3A, inv: Vec3A) {
        self.o_lo = self.o_lo.min(o);
        self.o_hi = self.o_hi.max(o);
        self.inv_lo = self.inv_lo.min(inv);
        self.inv_hi = self.inv_hi.max(inv);
        self.sum += o.abs() + inv.abs();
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
    #[inline(always)]
    pub fn keep(
        &self,
        p: Vec3A,
        e: Vec3A,
        near: &[[f32; 8]; 3],
        far: &[[f32; 8]; 3],
        occupied: u32,
        tmax_hi: f32,
    ) -> u32 {
        if !self.sum.is_finite() {
            return occupied;
        }
        let mut lb = [NODE_EPSILON; 8];
        let mut ub = [tmax_hi; 8];
        for k in 0..3 {
            let (v_lo, v_hi) = (self.inv_lo[k], self.inv_hi[k]);
            let (a_lo, a_hi) = (e[k] * v_lo, e[k] * v_hi);
            let (d_lo, d_hi) = (p[k] - self.o_hi[k], p[k] - self.o_lo[k]);
            // fl(p − o)·v at the four corners, paired with the `A` of their `v`.
            let corners = [
                (a_lo, d_lo * v_lo),
                (a_lo, d_hi * v_lo),
                (a_hi, d_lo * v_hi),
                (a_hi, d_hi * v_hi),
            ];
            let b_max = corners.iter().fold(0.0f32, |m, c| m.max(c.1.abs()));
            let s_max = 255.0 * e[k] * v_lo.abs().max(v_hi.abs()) + b_max;
            let m = s_max * (1.0 / 1_048_576.0) + f32::MIN_POSITIVE;
            if !(m < 1e30) {
                return occupied;
            }
            for c in 0..8 {
                let t = |q: f32| corners.map(|(a, b)| q * a + b);
                let tn = t(near[k][c]);
                let tf = t(far[k][c]);
                let n_lo = tn[0].min(tn[1]).min(tn[2].min(tn[3])) - m;
                let f_hi = tf[0].max(tf[1]).max(tf[2].max(tf[3])) + m;
                lb[c] = lb[c].max(n_lo);
                ub[c] = ub[c].min(f_hi);
            }
        }
        let mut keep = 0u32;
        for c in 0..8 {
            keep |= ((lb[c] <= ub[c]) as u32) << c;
        }
        occupied & keep
    }
}
