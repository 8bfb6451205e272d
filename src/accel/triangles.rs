//! The triangle BVH: triangles stored in BVH order, the watertight test, and the two query verbs
//! for one ray and for slices of rays traced in packets.

use glam::Vec3A;

use super::bvh::{DIR_SCALE, INV_DIR_SCALE, Tree, bvh_ray};
use super::cull::Bounds;
use super::lanes::{self, Portable};
use super::packets::{
    Bits, HitRows, KeyAxes, Loaded, NO_HIT, PacketScratch, RayBlock, finish, for_each_packet,
    gather, load_blocks,
};
use super::rays::{LaneHits, Lanes64, TriHit};
use super::walk;
use crate::geometry::{Axes, Ray, WatertightRay};
use crate::util::cpu::Kernel;

/// A triangle's vertices.
#[derive(Clone, Copy, Debug)]
struct Tri {
    v0: Vec3A,
    v1: Vec3A,
    v2: Vec3A,
}

/// Mesh triangles in BVH order with their CWBVH.
pub struct Triangles {
    tree: Tree,
    tris: Vec<Tri>,
}

impl Triangles {
    /// Builds the BVH over `tris`; returns it with the BVH order (BVH slot `i` holds `tris[order[i]]`).
    pub fn build(tris: Vec<[Vec3A; 3]>) -> (Triangles, Vec<u32>) {
        let (tree, order) = Tree::triangles(&tris);
        let tris = order
            .iter()
            .map(|&i| {
                let [v0, v1, v2] = tris[i as usize];
                Tri { v0, v1, v2 }
            })
            .collect();
        (Triangles { tree, tris }, order)
    }

    pub fn set_kernel(&mut self, kernel: Kernel) {
        self.tree.set_kernel(kernel);
    }

    /// The kernel its queries run on.
    pub fn kernel(&self) -> Kernel {
        self.tree.kernel
    }

    pub fn len(&self) -> usize {
        self.tris.len()
    }

    pub fn is_empty(&self) -> bool {
        self.tris.is_empty()
    }

    /// The corners of triangle `i` (BVH order).
    #[inline]
    pub fn vertices(&self, i: usize) -> [Vec3A; 3] {
        let t = &self.tris[i];
        [t.v0, t.v1, t.v2]
    }

    /// The closest triangle along `ray` in `(0, t_max)`.
    pub fn closest(&self, ray: &Ray, t_max: f32) -> Option<TriHit> {
        let watertight = WatertightRay::new(ray);
        let node_ray = bvh_ray(ray, t_max);
        let tris = &self.tris;
        let mut bary = [0.0f32; 3];
        let (index, t) = crate::with_axes!(watertight, A => dispatch!(self.tree.kernel, L => walk::closest::<L>(&self.tree.bvh, &node_ray, |tmax, id| {
            let t = &tris[id];
            match watertight.intersect_axes::<A>(t.v0, t.v1, t.v2, tmax * DIR_SCALE) {
                Some(h) => {
                    bary = [h.b0, h.b1, h.b2];
                    h.t * INV_DIR_SCALE
                }
                None => f32::INFINITY,
            }
        })))?;
        // `bary` is from the last accepted hit, which is the closest one.
        Some(TriHit {
            index,
            t: t * DIR_SCALE,
            b: bary,
        })
    }

    /// A triangle that blocks `ray` in `(0, t_max)`: `blocker(i)` decides for each triangle `i` the
    /// ray meets whether it counts, and names the blocker. Stops at the first that counts.
    pub fn any(
        &self,
        ray: &Ray,
        t_max: f32,
        mut blocker: impl FnMut(usize) -> Option<u32>,
    ) -> Option<u32> {
        let watertight = WatertightRay::new(ray);
        let node_ray = bvh_ray(ray, t_max);
        let tris = &self.tris;
        let mut who = None;
        crate::with_axes!(watertight, A => dispatch!(self.tree.kernel, L => walk::any::<L>(&self.tree.bvh, &node_ray, |tmax, id| {
            let t = &tris[id];
            match watertight.intersect_axes::<A>(t.v0, t.v1, t.v2, tmax * DIR_SCALE) {
                Some(h) => match blocker(id) {
                    Some(o) => {
                        who = Some(o);
                        h.t * INV_DIR_SCALE
                    }
                    None => f32::INFINITY,
                },
                None => f32::INFINITY,
            }
        })));
        who
    }

    /// [`Triangles::closest`] with `t_max = ∞` for each of `rays`, the hit of ray `k` handed to
    /// `hit(k, ..)` (rays without a hit are passed over). Traced in packets of up to 64 rays that
    /// share an octant and axis order: each run of 64 consecutive rays that shares them (the rays of
    /// a tile nearly always do) as it comes, the other rays grouped.
    pub fn closest_all(
        &self,
        rays: &[Ray],
        s: &mut PacketScratch,
        mut hit: impl FnMut(usize, TriHit),
    ) {
        let ray = |k: usize| (rays[k], f32::INFINITY);
        for_each_packet(
            s,
            self.tree.kernel,
            rays.len(),
            |i| i as u32,
            &ray,
            |p, tmax, lanes| gather(p, tmax, lanes.map(|i| i as u32), &ray),
            |s, key| {
                crate::with_axes!(KeyAxes(key), A => dispatch!(self.tree.kernel, L => self.closest_packet::<L, A>(s, key)));
                s.hand_back(&mut hit);
            },
        );
    }

    /// [`Triangles::closest_all`] for rays given as rows: ray `k` leaves
    /// `(origin[0][k], origin[1][k], origin[2][k])` along the unit direction
    /// `(dir[0][k], dir[1][k], dir[2][k])` up to `t_max[k]`. A run of rays is loaded into a packet
    /// as whole rows (the same values as from [`Ray`]s, so the same hits), and the hits are written
    /// as rows too: `out` holds one entry per ray.
    pub fn closest_rows(
        &self,
        origin: [&[f32]; 3],
        dir: [&[f32]; 3],
        t_max: &[f32],
        s: &mut PacketScratch,
        out: &mut HitRows,
    ) {
        let n = dir[0].len();
        assert!(
            [origin[0], origin[1], origin[2], dir[1], dir[2], t_max]
                .iter()
                .all(|r| r.len() >= n)
        );
        out.clear(n);
        let ray = |k: usize| {
            let ray = Ray {
                origin: Vec3A::new(origin[0][k], origin[1][k], origin[2][k]),
                dir: Vec3A::new(dir[0][k], dir[1][k], dir[2][k]),
            };
            (ray, t_max[k])
        };
        let load_run = |p: &mut Loaded, tmax: &mut Lanes64, lanes: std::ops::Range<usize>| {
            let m = lanes.len();
            for (i, k) in p.ks[..m].iter_mut().zip(lanes.clone()) {
                *i = k as u32;
            }
            for c in 0..3 {
                p.packet.o[c].0[..m].copy_from_slice(&origin[c][lanes.clone()]);
                p.dir[c].0[..m].copy_from_slice(&dir[c][lanes.clone()]);
            }
            for (to, t) in tmax.0[..m].iter_mut().zip(&t_max[lanes]) {
                *to = t * INV_DIR_SCALE;
            }
            p.packet.n = m;
        };
        for_each_packet(
            s,
            self.tree.kernel,
            n,
            |i| i as u32,
            &ray,
            load_run,
            |s, key| {
                crate::with_axes!(KeyAxes(key), A => dispatch!(self.tree.kernel, L => self.closest_packet::<L, A>(s, key)));
                s.store_rows(out);
            },
        );
    }

    /// Traces the gathered packet of group `key` (whose axis order is `A`), leaving each ray's
    /// closest hit in `s` (`best`, `tmax`, `bary`; see [`PacketScratch::hand_back`]).
    #[inline(always)]
    unsafe fn closest_packet<L: lanes::Lanes, A: Axes>(&self, s: &mut PacketScratch, key: usize) {
        // SAFETY: the caller runs on kernel `L`.
        let Some(cull) = (unsafe { set_up::<L, A>(&mut s.p, key) }) else {
            // The same answers one ray at a time, left where the packet leaves them.
            for i in 0..s.p.packet.n {
                let (ray, t_max) = s.p.segment(i, &s.tmax);
                match self.closest(&ray, t_max) {
                    Some(h) => {
                        s.best.0[i] = f32::from_bits(h.index);
                        s.tmax.0[i] = h.t * INV_DIR_SCALE;
                        for (row, b) in s.bary.iter_mut().zip(h.b) {
                            row.0[i] = b;
                        }
                    }
                    None => s.best.0[i] = f32::from_bits(NO_HIT),
                }
            }
            return;
        };
        let PacketScratch {
            p,
            tmax,
            lanes,
            best,
            bary,
            ..
        } = s;
        let n = p.packet.n;
        best.0[..n].fill(f32::from_bits(NO_HIT));
        // SAFETY: the caller runs on kernel `L`.
        unsafe {
            walk::closest_packet::<L>(
                &self.tree.bvh,
                &p.packet,
                &cull,
                tmax,
                #[inline(always)]
                |tmax, rays, id| {
                    let tri = &self.tris[id];
                    let hits = tri_lanes::<L, A>(tri, p, tmax, rays, lanes);
                    if hits != 0 {
                        keep_closer::<L>(hits, id as u32, n, lanes, tmax, best, bary);
                    }
                },
            )
        };
    }

    /// [`Triangles::any`] for the segments `segment(k) = (ray, t_max)` of the indices `ks`, the
    /// blocker found for `k` written to `out[k]`, with `blocker(k, i)` deciding triangle `i` for
    /// segment `k`. Traced in packets as in [`Triangles::closest_all`].
    pub fn any_all(
        &self,
        ks: &[u32],
        segment: impl Fn(usize) -> (Ray, f32),
        mut blocker: impl FnMut(usize, usize) -> Option<u32>,
        out: &mut [Option<u32>],
        s: &mut PacketScratch,
    ) {
        for_each_packet(
            s,
            self.tree.kernel,
            ks.len(),
            |i| ks[i],
            &segment,
            |p, tmax, lanes| gather(p, tmax, lanes.map(|i| ks[i]), &segment),
            |s, key| crate::with_axes!(KeyAxes(key), A => dispatch!(self.tree.kernel, L => self.any_packet::<L, A>(s, key, &mut blocker, out))),
        );
    }

    /// [`Triangles::any_all`] for segments stored as rows in blocks of 32: `k` names lane `k % 32`
    /// of `block(k / 32)`, and `ks` ascend. A run of segments is loaded into a packet a block at a
    /// time, its named lanes taken in order (the same values, so the same answers).
    pub fn any_blocks<'a>(
        &self,
        ks: &[u32],
        block: impl Fn(usize) -> RayBlock<'a>,
        mut blocker: impl FnMut(usize, usize) -> Option<u32>,
        out: &mut [Option<u32>],
        s: &mut PacketScratch,
    ) {
        let segment = |k: usize| block(k / 32).segment(k % 32);
        let kernel = self.tree.kernel;
        for_each_packet(
            s,
            kernel,
            ks.len(),
            |i| ks[i],
            &segment,
            |p, tmax, lanes| load_blocks(p, tmax, &ks[lanes], &block, kernel),
            |s, key| crate::with_axes!(KeyAxes(key), A => dispatch!(self.tree.kernel, L => self.any_packet::<L, A>(s, key, &mut blocker, out))),
        );
    }

    /// Traces the gathered packet of group `key` (whose axis order is `A`).
    #[inline(always)]
    unsafe fn any_packet<L: lanes::Lanes, A: Axes>(
        &self,
        s: &mut PacketScratch,
        key: usize,
        blocker: &mut impl FnMut(usize, usize) -> Option<u32>,
        out: &mut [Option<u32>],
    ) {
        // SAFETY: the caller runs on kernel `L`.
        let Some(cull) = (unsafe { set_up::<L, A>(&mut s.p, key) }) else {
            // The same answers one ray at a time.
            for i in 0..s.p.packet.n {
                let (ray, t_max) = s.p.segment(i, &s.tmax);
                let k = s.p.ks[i] as usize;
                if let Some(who) = self.any(&ray, t_max, |id| blocker(k, id)) {
                    out[k] = Some(who);
                }
            }
            return;
        };
        let PacketScratch { p, tmax, lanes, .. } = s;
        // SAFETY: the caller runs on kernel `L`.
        unsafe {
            walk::any_packet::<L>(
                &self.tree.bvh,
                &p.packet,
                &cull,
                tmax,
                #[inline(always)]
                |tmax, rays, id| {
                    let tri = &self.tris[id];
                    let hits = tri_lanes::<L, A>(tri, p, tmax, rays, lanes);
                    let mut accepted = 0u64;
                    for i in Bits(hits) {
                        let k = p.ks[i] as usize;
                        if let Some(who) = blocker(k, id) {
                            // Set on every accepted triangle, as the one-ray query sets it.
                            out[k] = Some(who);
                            if lanes.hit(i).t * INV_DIR_SCALE < tmax.0[i] {
                                accepted |= 1 << i;
                            }
                        }
                    }
                    accepted
                },
            )
        };
    }
}

/// The fewest rays traced as a packet: fewer are traced one at a time. (Rays from the eye toward
/// the bunny, 1 thread, the packet queries in calls of `n`: packets of 2 ran at 0.68× the
/// one-ray queries, of 4 at 1.3×, of 8 at 2.4×.)
const MIN_PACKET: usize = 4;

/// Sets up the loaded packet of group `key` ([`finish`]) and returns its hull for interval culling,
/// or `None` for rays better traced one at a time: fewer than [`MIN_PACKET`], or too far apart to
/// share nodes ([`walk::coherent_bounds`]; random rays in calls of 64: 1.17× as fast as packets).
///
/// # Safety
/// The CPU must have kernel `L`'s instruction set.
#[inline(always)]
unsafe fn set_up<L: lanes::Lanes, A: Axes>(p: &mut Loaded, key: usize) -> Option<Bounds> {
    if p.packet.n < MIN_PACKET {
        return None;
    }
    // SAFETY: the caller's kernel is available.
    unsafe {
        finish::<L, A>(p, key);
        walk::coherent_bounds::<L>(&p.packet)
    }
}

/// The watertight test ([`WatertightRay::intersect_axes`]) of one triangle against the packet rays
/// `rays`, `L::W` at a time, each searching up to its `tmax` (BVH units). Returns the rays that hit,
/// their values in `out`.
///
/// Each lane performs the one-ray test's operations on the same values in the same order, so the
/// hits are the one-ray test's bit for bit. A lane with an edge function exactly 0 is decided by the
/// one-ray test itself (which redoes that case in f64).
#[inline(always)]
unsafe fn tri_lanes<L: lanes::Lanes, A: Axes>(
    tri: &Tri,
    p: &Loaded,
    tmax: &Lanes64,
    rays: u64,
    out: &mut LaneHits,
) -> u64 {
    let (o, n, shear) = (&p.packet.o, p.packet.n, &p.shear);
    let lane_mask = (1u64 << L::W) - 1;
    let mut ok = 0u64;
    let mut edge = 0u64;
    // SAFETY: the caller runs on kernel `L`; loads and stores stay inside the 64-lane arrays.
    unsafe {
        let zero = L::splat(0.0);
        let mut g = 0;
        while g < n {
            let act = (rays >> g) & lane_mask;
            if act != 0 {
                let ld = |a: &Lanes64| L::load(a.0.as_ptr().add(g));
                let org = [ld(&o[0]), ld(&o[1]), ld(&o[2])];
                let (sx, sy, sz) = (ld(&shear[0]), ld(&shear[1]), ld(&shear[2]));
                // 1. Vertices relative to the ray origin.
                let rel = |v: Vec3A, k: usize| L::sub(L::splat(v[k]), org[k]);
                let (az0, bz0, cz0) = (rel(tri.v0, A::Z), rel(tri.v1, A::Z), rel(tri.v2, A::Z));
                // 2. Shear and scale so that the ray becomes the +z axis.
                let ax = L::sub(rel(tri.v0, A::X), L::mul(sx, az0));
                let ay = L::sub(rel(tri.v0, A::Y), L::mul(sy, az0));
                let bx = L::sub(rel(tri.v1, A::X), L::mul(sx, bz0));
                let by = L::sub(rel(tri.v1, A::Y), L::mul(sy, bz0));
                let cx = L::sub(rel(tri.v2, A::X), L::mul(sx, cz0));
                let cy = L::sub(rel(tri.v2, A::Y), L::mul(sy, cz0));
                // 3. Scaled barycentrics as 2D edge functions.
                let u = L::sub(L::mul(cx, by), L::mul(cy, bx));
                let v = L::sub(L::mul(ax, cy), L::mul(ay, cx));
                let w = L::sub(L::mul(bx, ay), L::mul(by, ax));
                // 4. On an edge in f32: the one-ray test decides it.
                let on_edge = (L::eq(u, zero) | L::eq(v, zero) | L::eq(w, zero)) & act;
                // 5. Outside unless all three have one sign; the ray in the triangle's plane.
                let neg = L::lt(u, zero) | L::lt(v, zero) | L::lt(w, zero);
                let pos = L::gt(u, zero) | L::gt(v, zero) | L::gt(w, zero);
                let det = L::add(L::add(u, v), w);
                edge |= on_edge << g;
                // The lanes still in: most pairs of a ray and a triangle end here, before the
                // division (the lanes are tested alike either way).
                let one_sign = act & !on_edge & !(neg & pos) & !L::eq(det, zero);
                if one_sign != 0 {
                    // 6. Scaled distance, then the real one.
                    let az = L::mul(sz, az0);
                    let bz = L::mul(sz, bz0);
                    let cz = L::mul(sz, cz0);
                    let t_scaled = L::add(L::add(L::mul(u, az), L::mul(v, bz)), L::mul(w, cz));
                    let rcp = L::div(L::splat(1.0), det);
                    let t = L::mul(t_scaled, rcp);
                    let t_max = L::mul(ld(tmax), L::splat(DIR_SCALE));
                    let inside = L::gt(t, zero) & L::lt(t, t_max) & one_sign;
                    if inside != 0 {
                        ok |= inside << g;
                        // (Only the hit lanes are read.)
                        for (r, x) in out.v.iter_mut().zip([t, u, v, w, rcp]) {
                            L::store(r.0.as_mut_ptr().add(g), x);
                        }
                    }
                }
            }
            g += L::W;
        }
    }
    for i in Bits(edge) {
        let lane = |a: &[Lanes64; 3]| Vec3A::new(a[0].0[i], a[1].0[i], a[2].0[i]);
        let ray = Ray {
            origin: lane(&p.packet.o),
            dir: lane(&p.dir),
        };
        let watertight = WatertightRay::new(&ray);
        if let Some(h) =
            watertight.intersect_axes::<A>(tri.v0, tri.v1, tri.v2, tmax.0[i] * DIR_SCALE)
        {
            out.set(i, h);
            ok |= 1 << i;
        }
    }
    ok
}

/// The closest-hit bookkeeping of the one-ray query for the lanes `hits` that hit triangle `id`
/// (values in `lanes`), `L::W` lanes at a time: each such lane takes the hit's barycentrics, and
/// where the hit is nearer than its `tmax` (BVH units) also its distance as `tmax` and `id` as
/// `best`.
#[inline(always)]
unsafe fn keep_closer<L: lanes::Lanes>(
    hits: u64,
    id: u32,
    n: usize,
    lanes: &LaneHits,
    tmax: &mut Lanes64,
    best: &mut Lanes64,
    bary: &mut [Lanes64; 3],
) {
    let lane_mask = if L::W == 64 {
        u64::MAX
    } else {
        (1u64 << L::W) - 1
    };
    let [t, u, v, w, rcp] = &lanes.v;
    // SAFETY: the caller runs on kernel `L`; loads and stores stay inside the 64-lane arrays.
    unsafe {
        let id = L::splat(f32::from_bits(id));
        let inv_scale = L::splat(INV_DIR_SCALE);
        let mut g = 0;
        while g < n {
            let h = (hits >> g) & lane_mask;
            if h != 0 {
                let r = L::load(rcp.0.as_ptr().add(g));
                for (b, x) in bary.iter_mut().zip([u, v, w]) {
                    let at = b.0.as_mut_ptr().add(g);
                    let x = L::mul(L::load(x.0.as_ptr().add(g)), r);
                    L::store(at, L::select(h, x, L::load(at)));
                }
                let t = L::mul(L::load(t.0.as_ptr().add(g)), inv_scale);
                let tm = L::load(tmax.0.as_ptr().add(g));
                let nearer = h & L::lt(t, tm);
                L::store(tmax.0.as_mut_ptr().add(g), L::select(nearer, t, tm));
                let at = best.0.as_mut_ptr().add(g);
                L::store(at, L::select(nearer, id, L::load(at)));
            }
            g += L::W;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::packets::packet_key;
    use super::*;

    /// A packet's set-up gives each ray `bvh_ray`'s reciprocals and `WatertightRay`'s shears bit
    /// for bit on every kernel: unit directions, and degenerate ones (zeros of both signs, tiny and
    /// subnormal components along the dominant axis, infinities, NaN), which take the caps.
    #[test]
    fn packet_set_up_is_the_one_ray_set_up() {
        let mut next = crate::accel::bvh::test_rng(0x853c49e6748fea9b);
        let mut rnd = move || next() * 2.0 - 1.0;
        let mut dirs: Vec<Vec3A> = (0..400)
            .map(|_| Vec3A::new(rnd(), rnd(), rnd()).normalize())
            .collect();
        for x in [
            0.0,
            -0.0,
            1e-20,
            -1e-25,
            3e-31,
            1e-38,
            f32::from_bits(5),
            f32::INFINITY,
        ] {
            for (a, b) in [
                (0.0, 0.0),
                (-0.0, 0.0),
                (x * 0.5, -0.0),
                (0.25 * x, 0.5 * x),
            ] {
                dirs.push(Vec3A::new(x, a, b));
                dirs.push(Vec3A::new(a, -x, b));
                dirs.push(Vec3A::new(b, a, x));
            }
        }
        dirs.push(Vec3A::new(f32::NAN, 0.5, 0.25));
        dirs.push(Vec3A::new(0.1, 0.2, f32::NAN));
        let origin = Vec3A::new(0.5, -1.0, 2.0);
        for kernel in Kernel::available_all() {
            for &d in &dirs {
                let r = Ray { origin, dir: d };
                let key = packet_key(d);
                let mut s = PacketScratch::default();
                gather(&mut s.p, &mut s.tmax, [0u32].into_iter(), &|_| {
                    (r, f32::INFINITY)
                });
                crate::with_axes!(KeyAxes(key), A => dispatch!(kernel, L => finish::<L, A>(&mut s.p, key)));
                let bits = |a: &[Lanes64; 3]| [0, 1, 2].map(|c| a[c].0[0].to_bits());
                let want = bvh_ray(&r, f32::INFINITY).inv_direction.to_array();
                assert_eq!(
                    bits(&s.p.packet.inv),
                    want.map(f32::to_bits),
                    "{d:?} {kernel:?}"
                );
                let shear = WatertightRay::new(&r).shear();
                assert_eq!(
                    bits(&s.p.shear),
                    shear.map(f32::to_bits),
                    "{d:?} {kernel:?}"
                );
            }
        }
    }

    /// Segments loaded block by block (`any_blocks`, AVX-512 compress where the kernel is
    /// AVX-512) get the one-ray query's answers on every kernel: a random subset of each block's
    /// lanes named, short and long segments among random triangles.
    #[test]
    fn block_loading_gives_the_one_ray_answers() {
        let mut rnd = crate::accel::bvh::test_rng(0x9e3779b97f4a7c15);
        fn v3(rnd: &mut impl FnMut() -> f32, s: f32) -> Vec3A {
            Vec3A::new(rnd(), rnd(), rnd()) * 2.0 * s - s
        }
        let tris: Vec<[Vec3A; 3]> = (0..2000)
            .map(|_| {
                let c = v3(&mut rnd, 1.0);
                [
                    c + v3(&mut rnd, 0.08),
                    c + v3(&mut rnd, 0.08),
                    c + v3(&mut rnd, 0.08),
                ]
            })
            .collect();
        let (mut t, _) = Triangles::build(tris);
        // Eight blocks of 32 segments into the triangles.
        let mut blocks = vec![[[[0.0f32; 32]; 3]; 2]; 8];
        let mut t_maxes = vec![[0.0f32; 32]; 8];
        let mut names = Vec::new();
        for (b, (rows, t_max)) in blocks.iter_mut().zip(&mut t_maxes).enumerate() {
            for j in 0..32 {
                // One packet group (+z dominant, every sign positive), so that runs are loaded
                // from the blocks rather than grouped and gathered.
                let o = Vec3A::new(2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0, -1.6);
                let d = (Vec3A::new(0.3, 0.2, 1.0) + v3(&mut rnd, 0.2)).normalize();
                for c in 0..3 {
                    rows[0][c][j] = o[c];
                    rows[1][c][j] = d[c];
                }
                t_max[j] = 0.5 + 3.0 * rnd();
                if rnd() < 0.7 {
                    names.push((b * 32 + j) as u32);
                }
            }
        }
        let block = |b: usize| RayBlock {
            origin: blocks[b][0].each_ref(),
            dir: blocks[b][1].each_ref(),
            t_max: &t_maxes[b],
        };
        let segment = |k: usize| block(k / 32).segment(k % 32);
        let mut blocked = 0;
        for kernel in Kernel::available_all() {
            t.set_kernel(kernel);
            let mut out = vec![None; 8 * 32];
            let mut s = PacketScratch::default();
            t.any_blocks(&names, block, |_, id| Some(id as u32), &mut out, &mut s);
            for &k in &names {
                let (ray, t_max) = segment(k as usize);
                let want = t.any(&ray, t_max, |id| Some(id as u32));
                assert_eq!(out[k as usize], want, "segment {k}, {kernel:?}");
                blocked += want.is_some() as usize;
            }
        }
        let asked = names.len() * Kernel::available_all().len();
        assert!(
            blocked > asked / 10 && blocked < asked * 9 / 10,
            "{blocked} of {asked}"
        );
    }
}
