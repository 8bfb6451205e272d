//! CWBVH traversal: one ray at a time, and packets of up to [`MAX_PACKET`] rays of one octant.
//!
//! The tree, its layout and the traversal order are obvhs's (its `traverse!` macro for one ray); the
//! node tests are ours ([`super::lanes`]), operation for operation obvhs's (including its 1e-4 entry
//! clamp), so the same children are visited in the same order and every query returns what obvhs's
//! would.
//!
//! A packet walks the union of its rays' trees depth first in obvhs's child order (which depends on
//! the octant only), testing each node's child boxes against `Lanes::W` rays at once. The compare
//! gives each child slot the mask of the rays that enter it, and a child is visited with exactly
//! those rays, so each ray meets the nodes and primitives it would meet alone, in the same order,
//! with the same `tmax`: every per-ray result equals the one-ray result.

// `UVec2` is named by obvhs's `traverse!` expansion.
use glam::{UVec2, Vec3A};

use super::bvh::{BvhRay, CwBvh, CwBvhNode, traverse};
use super::cull::Bounds;
use super::lanes::{Lanes, NODE_EPSILON, NodeRay, OneRay};
use super::rays::{Lanes64, Packet};

/// The one-ray walk in obvhs's order: `f(tmax, id)` tests primitive `id` (BVH order), may lower
/// `tmax` (the nodes after it are then tested against the lower value), and returns true to stop.
#[inline(always)]
unsafe fn walk_one<K: OneRay>(bvh: &CwBvh, ray: &BvhRay, mut f: impl FnMut(&mut f32, u32) -> bool) {
    let r = NodeRay::new(ray);
    let mut tmax = ray.tmax;
    let mut state = bvh.new_traversal(ray.direction);
    let mut node;
    'walk: {
        traverse!(
            bvh,
            node,
            state,
            // SAFETY: the caller's kernel is available.
            node_hits(
                node,
                unsafe { K::child_mask(node, &r, tmax) },
                state.oct_inv4
            ),
            {
                if f(&mut tmax, state.primitive_id) {
                    break 'walk;
                }
            }
        );
    }
}

/// Closest hit of one ray: `f(tmax, id)` tests primitive `id` (BVH order) against the current
/// `tmax` and returns its distance (∞ on a miss); a distance below `tmax` is kept and shrinks it.
/// Returns the id and distance of the closest accepted primitive (obvhs `ray_traverse` semantics).
#[inline(always)]
pub unsafe fn closest<K: OneRay>(
    bvh: &CwBvh,
    ray: &BvhRay,
    mut f: impl FnMut(f32, usize) -> f32,
) -> Option<(u32, f32)> {
    let mut best = None;
    // SAFETY: the caller's kernel is available.
    unsafe {
        walk_one::<K>(bvh, ray, |tmax, id| {
            let t = f(*tmax, id as usize);
            if t < *tmax {
                *tmax = t;
                best = Some((id, t));
            }
            false
        })
    };
    best
}

/// Any hit of one ray: true when some primitive `f(tmax, id)` returns a distance below the ray's
/// `tmax` (`!ray_traverse_miss` semantics); stops at the first.
#[inline(always)]
pub unsafe fn any<K: OneRay>(
    bvh: &CwBvh,
    ray: &BvhRay,
    mut f: impl FnMut(f32, usize) -> f32,
) -> bool {
    let mut hit = false;
    // SAFETY: the caller's kernel is available.
    unsafe {
        walk_one::<K>(bvh, ray, |tmax, id| {
            hit = f(*tmax, id as usize) < *tmax;
            hit
        })
    };
    hit
}

/// obvhs's node hit mask from the mask of child slots hit: per slot, the child's traversal bit
/// (24 + priority) for an inner node, its primitives' bits for a leaf.
#[inline(always)]
fn node_hits(node: &CwBvhNode, slots: u32, oct_inv4: u32) -> u32 {
    if slots == 0 {
        return 0;
    }
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(oct_inv4);
    let mut m = slots;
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

/// A node's child planes as floats in near/far order for one octant, and its hit bits.
struct Decoded {
    /// Per axis: the near planes of the eight child slots, then their far planes.
    planes: [[f32; 16]; 3],
    p: Vec3A,
    extent: Vec3A,
    /// Slots that hold a child.
    occupied: u32,
}

impl Decoded {
    #[inline(always)]
    fn new(node: &CwBvhNode, neg: [bool; 3]) -> Decoded {
        let (near_w, far_w) = super::lanes::plane_words(node, neg);
        let mut occupied = 0;
        for (c, &m) in node.child_meta.iter().enumerate() {
            occupied |= ((m != 0) as u32) << c;
        }
        let mut d = Decoded {
            planes: [[0.0; 16]; 3],
            p: Vec3A::from(node.p),
            extent: node.compute_extent(),
            occupied,
        };
        // Written in place (built apart and moved in, the planes were a 192-byte `memcpy` call per
        // node on the baseline instruction set).
        for (k, row) in d.planes.iter_mut().enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                let w = if i < 8 { near_w[k] } else { far_w[k] };
                *v = ((w >> (8 * (i % 8))) & 0xff) as u8 as f32;
            }
        }
        d
    }
}

/// Per child slot of `d` among `candidates`, the rays of `active` whose ray meets that child in
/// `[1e-4, tmax]`: the one-ray test of each ray, `L::W` rays at a time.
#[inline(always)]
unsafe fn slot_rays<L: Lanes>(
    d: &Decoded,
    candidates: u32,
    pk: &Packet,
    tmax: &Lanes64,
    active: u64,
) -> [u64; 8] {
    let mut out = [0u64; 8];
    let lane_mask = if L::W == 64 {
        u64::MAX
    } else {
        (1u64 << L::W) - 1
    };
    // SAFETY: the caller's kernel is available; every load reads W floats inside a 64-float array.
    unsafe {
        let eps = L::splat(NODE_EPSILON);
        let mut g = 0;
        while g < pk.n {
            let act = (active >> g) & lane_mask;
            if act != 0 {
                let mut adj_inv = [L::splat(0.0); 3];
                let mut adj_o = [L::splat(0.0); 3];
                for k in 0..3 {
                    let inv = L::load(pk.inv[k].0.as_ptr().add(g));
                    let o = L::load(pk.o[k].0.as_ptr().add(g));
                    adj_inv[k] = L::mul(L::splat(d.extent[k]), inv);
                    adj_o[k] = L::mul(L::sub(L::splat(d.p[k]), o), inv);
                }
                let tm = L::load(tmax.0.as_ptr().add(g));
                let mut slots = candidates;
                while slots != 0 {
                    let c = slots.trailing_zeros() as usize;
                    slots &= slots - 1;
                    let t = |q: f32, k: usize| L::add(L::mul(L::splat(q), adj_inv[k]), adj_o[k]);
                    let tmin = L::max(
                        t(d.planes[0][c], 0),
                        L::max(t(d.planes[1][c], 1), t(d.planes[2][c], 2)),
                    );
                    let tmx = L::min(
                        t(d.planes[0][8 + c], 0),
                        L::min(t(d.planes[1][8 + c], 1), t(d.planes[2][8 + c], 2)),
                    );
                    let tmin = L::max(tmin, eps);
                    let tmx = L::min(tmx, tm);
                    out[c] |= (L::le(tmin, tmx) & act) << g;
                }
            }
            g += L::W;
        }
    }
    out
}

/// The largest of the first `n` lanes of `a` rounded up to whole groups of `L::W` (`a > b ? a : b`,
/// so NaN lanes are passed over unless all are NaN).
#[inline(always)]
unsafe fn lanes_max<L: Lanes>(a: &Lanes64, n: usize) -> f32 {
    // SAFETY: the caller's kernel is available; loads stay inside the 64 lanes.
    unsafe {
        let mut m = L::splat(f32::NEG_INFINITY);
        let mut g = 0;
        while g < n {
            m = L::max(L::load(a.0.as_ptr().add(g)), m);
            g += L::W;
        }
        // (No NaN lane is left in `m`.)
        L::hmax(m)
    }
}

/// A node's children still to visit, with the rays that reached each.
#[derive(Clone, Copy)]
struct Entry {
    child_base: u32,
    imask: u32,
    /// Child traversal bits (bit `c` for obvhs's hit bit `24 + c`) not visited yet.
    bits: u32,
    rays: [u64; 8],
}

/// What one node visit found: primitive bits with their rays, and the children to queue.
struct Visit {
    prims: u32,
    prim_rays: [u64; 24],
    entry: Option<Entry>,
}

#[inline(always)]
unsafe fn visit<L: Lanes>(
    node: &CwBvhNode,
    pk: &Packet,
    tmax: &Lanes64,
    cull: &Bounds,
    tmax_hi: f32,
    active: u64,
) -> Visit {
    let d = Decoded::new(node, pk.neg);
    // Children no ray of the packet can enter are dropped before the per-ray tests.
    // SAFETY: the caller's kernel is available.
    let candidates = unsafe { cull.keep_lanes::<L>(d.p, d.extent, &d.planes, d.occupied, tmax_hi) };
    // SAFETY: the caller's kernel is available.
    let slots = unsafe { slot_rays::<L>(&d, candidates, pk, tmax, active) };
    let (child_bits8, bit_index8) = node.get_child_and_index_bits(pk.oct_inv4);
    let mut v = Visit {
        prims: 0,
        prim_rays: [0; 24],
        entry: None,
    };
    let mut kids = 0u32;
    let mut kid_rays = [0u64; 8];
    for (s, &rays) in slots.iter().enumerate() {
        if rays == 0 {
            continue;
        }
        let j = s as u64 * 8;
        let child_bits = ((child_bits8 >> j) as u32) & 0xff;
        let bit_index = ((bit_index8 >> j) as u32) & 0xff;
        let mut bits = child_bits << bit_index;
        if bits >= 1 << 24 {
            let c = (bits >> 24).trailing_zeros();
            kids |= 1 << c;
            kid_rays[c as usize] |= rays;
        } else {
            v.prims |= bits;
            while bits != 0 {
                let b = bits.trailing_zeros() as usize;
                bits &= bits - 1;
                v.prim_rays[b] |= rays;
            }
        }
    }
    if kids != 0 {
        v.entry = Some(Entry {
            child_base: node.child_base_idx,
            imask: node.imask as u32,
            bits: kids,
            rays: kid_rays,
        });
    }
    v
}

type Stack = smallvec::SmallVec<[Entry; 32]>;

/// Pops the next child to visit: its node index and the rays that reached it.
#[inline(always)]
fn next(stack: &mut Stack, oct_inv4: u32) -> Option<(usize, u64)> {
    let top = stack.last_mut()?;
    let c = 31 - top.bits.leading_zeros();
    top.bits &= !(1u32 << c);
    let rays = top.rays[c as usize];
    let (base, imask) = (top.child_base, top.imask);
    if top.bits == 0 {
        stack.pop();
    }
    let slot_index = c ^ (oct_inv4 & 0xff);
    let relative_index = (imask & !(0xffffffffu32 << slot_index)).count_ones();
    Some(((base + relative_index) as usize, rays))
}

/// The hull of a packet's rays for interval culling ([`Bounds::of_lanes`]), where the rays are
/// coherent enough for a packet walk to pay ([`Bounds::coherent`]); `None` for rays that are better
/// traced one at a time.
///
/// # Safety
/// The CPU must have kernel `L`'s instruction set.
#[inline(always)]
pub unsafe fn coherent_bounds<L: Lanes>(pk: &Packet) -> Option<Bounds> {
    // SAFETY: the caller's kernel is available.
    Some(unsafe { Bounds::of_lanes::<L>(pk) }).filter(Bounds::coherent)
}

/// The packet walk, culling whole children by the packet's hull `cull` ([`coherent_bounds`]; on
/// bunny-plane at 16 spp it leaves 15 % of the per-ray child tests): `f(tmax, rays, id)` tests
/// primitive `id` for the rays `rays` (bits into the packet), may lower their `tmax` (only if
/// `lowers`), and returns the rays it finishes; a finished ray meets no more nodes or primitives,
/// and the walk stops once all are finished. Returns the finished rays.
#[inline(always)]
unsafe fn walk_packet<L: Lanes>(
    bvh: &CwBvh,
    pk: &Packet,
    cull: &Bounds,
    tmax: &mut Lanes64,
    lowers: bool,
    mut f: impl FnMut(&mut Lanes64, u64, usize) -> u64,
) -> u64 {
    if pk.n == 0 || bvh.nodes.is_empty() {
        return 0;
    }
    // At least every ray's `tmax`: the lanes after the last ray are set to -∞ so that they do not
    // count, and a NaN lane (whose ray enters nothing) is passed over by `L::max`.
    tmax.0[pk.n..].fill(f32::NEG_INFINITY);
    // SAFETY: the caller's kernel is available.
    let mut tmax_hi = unsafe { lanes_max::<L>(tmax, pk.n) };
    let all = pk.all();
    let mut done = 0u64;
    let mut stack = Stack::new();
    let mut todo = Some((0usize, all));
    while let Some((index, rays)) = todo {
        let active = rays & !done;
        if active != 0 {
            let node = &bvh.nodes[index];
            // SAFETY: the caller's kernel is available.
            let v = unsafe { visit::<L>(node, pk, tmax, cull, tmax_hi, active) };
            let mut prims = v.prims;
            while prims != 0 {
                let b = 31 - prims.leading_zeros();
                prims &= !(1u32 << b);
                let id = (node.primitive_base_idx + b) as usize;
                let m = v.prim_rays[b as usize] & !done;
                if m != 0 {
                    done |= f(tmax, m, id);
                }
            }
            if lowers && v.prims != 0 {
                // SAFETY: as above.
                tmax_hi = unsafe { lanes_max::<L>(tmax, pk.n) };
            }
            if let Some(e) = v.entry {
                stack.push(e);
            }
            if done == all {
                break;
            }
        }
        todo = next(&mut stack, pk.oct_inv4);
    }
    done
}

/// [`closest`] for every ray of `pk`: `f(tmax, rays, id)` tests primitive `id` for the rays `rays`
/// (bits into the packet) as [`closest`]'s callback does for each, lowering `tmax[i]` of each ray
/// `i` that it accepts. `cull` is the packet's [`coherent_bounds`].
#[inline(always)]
pub unsafe fn closest_packet<L: Lanes>(
    bvh: &CwBvh,
    pk: &Packet,
    cull: &Bounds,
    tmax: &mut Lanes64,
    mut f: impl FnMut(&mut Lanes64, u64, usize),
) {
    // SAFETY: the caller's kernel is available.
    unsafe {
        walk_packet::<L>(
            bvh,
            pk,
            cull,
            tmax,
            true,
            #[inline(always)]
            |tmax, rays, id| {
                f(tmax, rays, id);
                0
            },
        )
    };
}

/// [`any`] for every ray of `pk`, stopping each ray at its first accepted primitive and the packet
/// once all are done: `f(tmax, rays, id)` tests primitive `id` for the rays `rays` as [`any`]'s
/// callback does for each and returns those it accepts. Returns the rays that hit. `cull` is the
/// packet's [`coherent_bounds`].
#[inline(always)]
pub unsafe fn any_packet<L: Lanes>(
    bvh: &CwBvh,
    pk: &Packet,
    cull: &Bounds,
    tmax: &mut Lanes64,
    mut f: impl FnMut(&Lanes64, u64, usize) -> u64,
) -> u64 {
    // SAFETY: the caller's kernel is available.
    unsafe {
        walk_packet::<L>(
            bvh,
            pk,
            cull,
            tmax,
            false,
            #[inline(always)]
            |tmax, rays, id| f(tmax, rays, id),
        )
    }
}

/// obvhs's traversal order key of a direction (its private `ray_get_octant_inv4`; a test checks
/// that it equals `CwBvh::new_traversal(..).oct_inv4`).
#[inline(always)]
pub fn oct_inv4(d: Vec3A) -> u32 {
    (if d.x < 0.0 { 0 } else { 0x04040404 })
        | (if d.y < 0.0 { 0 } else { 0x02020202 })
        | (if d.z < 0.0 { 0 } else { 0x01010101 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::bvh::{Tree, bvh_ray};
    #[cfg(target_arch = "x86_64")]
    use crate::accel::lanes;
    use crate::accel::lanes::Portable;
    use crate::accel::rays::MAX_PACKET;
    use crate::geometry::Ray;
    use crate::util::cpu::Kernel;

    /// The packet interval test never drops a child that one of the packet's rays enters by the
    /// one-ray test, and it does drop some (or it would test nothing): every node of a BVH over
    /// random boxes, against coherent bundles (nearly parallel, nearly common origin, some with a
    /// direction component exactly 0, finite and infinite `tmax`).
    #[test]
    fn interval_culling_keeps_every_child_a_ray_enters() {
        let mut rnd = crate::accel::bvh::test_rng(0x9e3779b97f4a7c15);
        fn v3(rnd: &mut impl FnMut() -> f32, s: f32) -> Vec3A {
            (Vec3A::new(rnd(), rnd(), rnd()) * 2.0 - 1.0) * s
        }
        let boxes: Vec<(Vec3A, Vec3A)> = (0..3000)
            .map(|_| {
                let c = v3(&mut rnd, 1.0);
                let h = v3(&mut rnd, 0.03).abs() + 0.002;
                (c - h, c + h)
            })
            .collect();
        let (tree, _) = Tree::boxes(&boxes);
        let bvh = &tree.bvh;
        let (mut kept_hits, mut culled) = (0u64, 0u64);
        for trial in 0..120 {
            let o0 = v3(&mut rnd, 1.0).normalize_or(Vec3A::X) * 3.0;
            let mut d0 = (v3(&mut rnd, 0.6) - o0).normalize();
            let zero_axis = trial % 4;
            if zero_axis < 3 {
                d0[zero_axis] = 0.0;
                d0 = d0.normalize();
            }
            let (so, sd) = (
                [0.0, 1e-3, 0.05][trial % 3],
                [1e-4, 1e-2, 0.1][trial / 3 % 3],
            );
            let mut pk = Packet::default();
            let mut tmax = Lanes64([0.0; MAX_PACKET]);
            let mut rays = Vec::new();
            for i in 0..MAX_PACKET {
                let mut d = d0 + v3(&mut rnd, sd);
                if zero_axis < 3 {
                    d[zero_axis] = 0.0;
                }
                let ray = Ray {
                    origin: o0 + v3(&mut rnd, so),
                    dir: d.normalize(),
                };
                let t_max = if i % 3 == 0 {
                    f32::INFINITY
                } else {
                    2.0 + 3.0 * rnd()
                };
                let node_ray = bvh_ray(&ray, t_max);
                let neg = [0, 1, 2].map(|k| node_ray.direction[k] < 0.0);
                if pk.n == 0 {
                    pk.clear(oct_inv4(node_ray.direction), neg);
                } else if neg != pk.neg {
                    continue;
                }
                tmax.0[pk.push(&node_ray)] = node_ray.tmax;
                rays.push(node_ray);
            }
            let tmax_hi = rays.iter().fold(f32::NEG_INFINITY, |m, r| m.max(r.tmax));
            let bounds = Bounds::of(&pk);
            // The lanes' bounds are the scalar ones on every kernel.
            for kernel in Kernel::available_all() {
                let of = dispatch!(kernel, L => Bounds::of_lanes::<L>(&pk));
                assert_eq!(of.hull(), bounds.hull(), "trial {trial}, {kernel:?}");
                assert_eq!(of.finite(), bounds.finite());
            }
            for node in &bvh.nodes {
                let d = Decoded::new(node, pk.neg);
                let keep = bounds.keep(d.p, d.extent, &d.planes, d.occupied, tmax_hi);
                for kernel in Kernel::available_all() {
                    let lanes = dispatch!(kernel, L => bounds.keep_lanes::<L>(d.p, d.extent, &d.planes, d.occupied, tmax_hi));
                    assert_eq!(lanes, keep, "trial {trial}, {kernel:?}");
                }
                let mut entered = 0u32;
                for r in &rays {
                    // SAFETY: the portable kernel runs everywhere.
                    entered |= unsafe { Portable::child_mask(node, &NodeRay::new(r), r.tmax) };
                }
                let entered = entered & d.occupied;
                assert_eq!(
                    entered & !keep,
                    0,
                    "trial {trial}: a child some ray enters was culled"
                );
                kept_hits += entered.count_ones() as u64;
                culled += (d.occupied & !keep).count_ones() as u64;
            }
        }
        assert!(kept_hits > 1000 && culled > 1000, "{kept_hits} {culled}");
    }
}
