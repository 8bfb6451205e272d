//! Rays in packets and their hits, in SoA rows of 64 lanes: what the culling, the traversal, the
//! packet loading and the triangle tests share.

#[cfg(test)]
use super::bvh::BvhRay;
use crate::geometry::TriangleHit;

/// The most rays a packet holds.
pub const MAX_PACKET: usize = 64;

/// 64 floats, aligned for the widest loads.
#[derive(Clone, Copy)]
#[repr(C, align(64))]
pub struct Lanes64(pub [f32; MAX_PACKET]);

/// The rays of a packet in SoA layout (the obvhs rays' origin and reciprocal direction; their
/// `tmax` lives beside it, as the one part that changes during a traversal).
pub struct Packet {
    pub n: usize,
    pub oct_inv4: u32,
    /// Direction signs, the same for every ray of the packet.
    pub neg: [bool; 3],
    pub o: [Lanes64; 3],
    pub inv: [Lanes64; 3],
}

impl Default for Packet {
    fn default() -> Self {
        let z = Lanes64([0.0; MAX_PACKET]);
        Packet {
            n: 0,
            oct_inv4: 0,
            neg: [false; 3],
            o: [z; 3],
            inv: [z; 3],
        }
    }
}

impl Packet {
    /// Empties the packet for rays of octant `oct_inv4`.
    #[cfg(test)]
    pub fn clear(&mut self, oct_inv4: u32, neg: [bool; 3]) {
        self.n = 0;
        self.oct_inv4 = oct_inv4;
        self.neg = neg;
    }

    /// Appends `r` (its `tmax` goes to `tmax[i]` for the returned `i`).
    #[cfg(test)]
    pub fn push(&mut self, r: &BvhRay) -> usize {
        let i = self.n;
        debug_assert!(i < MAX_PACKET);
        debug_assert_eq!(
            [
                r.direction.x < 0.0,
                r.direction.y < 0.0,
                r.direction.z < 0.0
            ],
            self.neg
        );
        for k in 0..3 {
            self.o[k].0[i] = r.origin[k];
            self.inv[k].0[i] = r.inv_direction[k];
        }
        self.n = i + 1;
        i
    }

    pub(super) fn all(&self) -> u64 {
        if self.n == MAX_PACKET {
            u64::MAX
        } else {
            (1u64 << self.n) - 1
        }
    }
}

/// A triangle hit: BVH-order index, distance along the unit ray, barycentric weights of v0, v1, v2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub index: u32,
    pub t: f32,
    pub b: [f32; 3],
}

/// Per-lane values of the triangle test in lanes: distance, scaled barycentrics and the determinant's reciprocal
/// (for a lane the one-ray test decided: its barycentrics and 1, which gives them back exactly).
pub(super) struct LaneHits {
    pub(super) v: [Lanes64; 5],
}

impl Default for LaneHits {
    fn default() -> Self {
        LaneHits {
            v: [Lanes64([0.0; MAX_PACKET]); 5],
        }
    }
}

impl LaneHits {
    /// The hit of lane `i`, as the one-ray test computes it from the same values.
    #[inline(always)]
    pub(super) fn hit(&self, i: usize) -> TriangleHit {
        let [t, u, v, w, rcp] = &self.v;
        let r = rcp.0[i];
        TriangleHit {
            t: t.0[i],
            b0: u.0[i] * r,
            b1: v.0[i] * r,
            b2: w.0[i] * r,
        }
    }

    /// Stores the one-ray test's hit for lane `i`, so that [`LaneHits::hit`] returns it.
    #[inline(always)]
    pub(super) fn set(&mut self, i: usize, h: TriangleHit) {
        for (r, x) in self.v.iter_mut().zip([h.t, h.b0, h.b1, h.b2, 1.0]) {
            r.0[i] = x;
        }
    }
}
