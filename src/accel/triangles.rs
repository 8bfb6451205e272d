//! The triangle BVH: triangles stored in BVH order, the watertight test, and the two query verbs
//! for one ray and for slices of rays traced in packets.

use glam::Vec3A;

use super::walk::{self, Lanes64, MAX_PACKET, Packet};
use super::{DIR_SCALE, INV_DIR_SCALE, Kernel, Portable, Tree, bvh_ray, lanes};
use crate::geometry::{Axes, Ray, TriangleHit, WatertightRay};

#[cfg(target_arch = "x86_64")]
use super::{with_avx2, with_avx512};

/// A triangle's vertices.
#[derive(Clone, Copy, Debug)]
struct Tri {
    v0: Vec3A,
    v1: Vec3A,
    v2: Vec3A,
}

/// A triangle hit: BVH-order index, distance along the unit ray, barycentric weights of v0, v1, v2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriHit {
    pub index: u32,
    pub t: f32,
    pub b: [f32; 3],
}

/// Mesh triangles in BVH order with their CWBVH.
pub struct Triangles {
    tree: Tree,
    tris: Vec<Tri>,
}

/// Buffers reused by the packet queries.
pub struct PacketScratch {
    /// Ray indices by packet group: watertight axis order × octant.
    by_key: Vec<Vec<u32>>,
    /// The rays being grouped: the caller's index, the ray, its `t_max`.
    rays: Vec<(u32, Ray, f32)>,
    /// The packet being traced.
    p: Box<Loaded>,
    /// The packet rays' `tmax` (BVH units).
    tmax: Box<Lanes64>,
    lanes: Box<LaneHits>,
    /// Per packet ray: the closest hit so far (BVH order index and distance) and its barycentrics.
    best: Box<[Option<(u32, f32)>; MAX_PACKET]>,
    bary: Box<[[f32; 3]; MAX_PACKET]>,
}

/// A packet's rays as its traversal and triangle tests read them (unchanged while it is traced).
struct Loaded {
    /// The caller's indices of the packet's rays.
    ks: Vec<u32>,
    packet: Packet,
    /// The packet's rays (for the one-ray test of lanes on an exact edge).
    rays: Vec<Ray>,
    /// The watertight ray of the packet's first ray (its axis order is the packet's).
    wr0: WatertightRay,
    /// The packet's watertight shears `sx, sy, sz`, SoA.
    shear: [Lanes64; 3],
}

impl Default for PacketScratch {
    fn default() -> Self {
        PacketScratch {
            by_key: vec![Vec::new(); 48],
            rays: Vec::new(),
            p: Box::new(Loaded {
                ks: Vec::with_capacity(MAX_PACKET),
                packet: Packet::default(),
                rays: Vec::with_capacity(MAX_PACKET),
                wr0: WatertightRay::new(&Ray {
                    origin: Vec3A::ZERO,
                    dir: Vec3A::Z,
                }),
                shear: [Lanes64([0.0; MAX_PACKET]); 3],
            }),
            tmax: Box::new(Lanes64([0.0; MAX_PACKET])),
            lanes: Box::default(),
            best: Box::new([None; MAX_PACKET]),
            bary: Box::new([[0.0; 3]; MAX_PACKET]),
        }
    }
}

/// The packet group of a ray: the axis order of its watertight test (the dominant axis `kz` and the
/// sign along it, which fix `kx` and `ky`; as in [`WatertightRay::new`]) and the octant of its obvhs
/// ray (the signs of the scaled direction, as in [`bvh_ray`]); 48 groups.
#[inline(always)]
fn packet_key(d: Vec3A) -> usize {
    let a = d.abs();
    let kz = if a.x > a.y {
        if a.x > a.z { 0 } else { 2 }
    } else if a.y > a.z {
        1
    } else {
        2
    };
    let axes = kz * 2 + (d[kz] < 0.0) as usize;
    let b = d * DIR_SCALE + Vec3A::ZERO;
    let oct = ((b.x < 0.0) as usize) << 2 | ((b.y < 0.0) as usize) << 1 | (b.z < 0.0) as usize;
    axes * 8 + oct
}

impl PacketScratch {
    /// Sorts the rays `(k, ray, t_max)` into packet groups: rays that share the axis order of their
    /// watertight test and their octant, in the order given.
    fn group(&mut self, rays: impl Iterator<Item = (usize, Ray, f32)>) {
        for b in self.by_key.iter_mut() {
            b.clear();
        }
        self.rays.clear();
        for (k, ray, t_max) in rays {
            self.by_key[packet_key(ray.dir)].push(self.rays.len() as u32);
            self.rays.push((k as u32, ray, t_max));
        }
    }

    /// Fills the packet with the grouped rays `idx` (one group).
    fn load(&mut self, idx: &[u32]) {
        let p = &mut *self.p;
        p.ks.clear();
        p.rays.clear();
        let (_, ray0, t_max0) = self.rays[idx[0] as usize];
        p.wr0 = WatertightRay::new(&ray0);
        let d0 = bvh_ray(&ray0, t_max0).direction;
        p.packet
            .clear(walk::oct_inv4(d0), [d0.x < 0.0, d0.y < 0.0, d0.z < 0.0]);
        let (kx, ky, kz) = p.wr0.axes();
        for (i, &j) in idx.iter().enumerate() {
            let (k, ray, t_max) = self.rays[j as usize];
            let node_ray = bvh_ray(&ray, t_max);
            p.packet.push(&node_ray);
            self.tmax.0[i] = node_ray.tmax;
            // `WatertightRay::new`'s shear (d[kx]/d[kz], d[ky]/d[kz], 1/d[kz]): the same three
            // divisions, in one vector division. Every ray of the group has the same axes.
            let d = ray.dir;
            let shear = Vec3A::new(d[kx], d[ky], 1.0) / Vec3A::splat(d[kz]);
            debug_assert_eq!(shear.to_array(), WatertightRay::new(&ray).shear());
            for (lanes, s) in p.shear.iter_mut().zip(shear.to_array()) {
                lanes.0[i] = s;
            }
            p.rays.push(ray);
            p.ks.push(k);
        }
    }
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

    /// [`Triangles::closest`] with `t_max = ∞` for each of `rays`, written to `out[k]` for ray `k`
    /// (`out` as long as `rays`; entries without a hit are left as they are). Traced in packets of
    /// up to 64 rays that share an octant and axis order, in the order given.
    pub fn closest_all(&self, rays: &[Ray], out: &mut [Option<TriHit>], s: &mut PacketScratch) {
        s.group(rays.iter().enumerate().map(|(k, r)| (k, *r, f32::INFINITY)));
        let by_key = std::mem::take(&mut s.by_key);
        for bucket in &by_key {
            for idx in bucket.chunks(MAX_PACKET) {
                s.load(idx);
                let wr0 = s.p.wr0;
                crate::with_axes!(wr0, A => dispatch!(self.tree.kernel, L => self.closest_packet::<L, A>(s, out)));
            }
        }
        s.by_key = by_key;
    }

    #[inline(always)]
    unsafe fn closest_packet<L: lanes::Lanes, A: Axes>(
        &self,
        s: &mut PacketScratch,
        out: &mut [Option<TriHit>],
    ) {
        let PacketScratch {
            p,
            tmax,
            lanes,
            best,
            bary,
            ..
        } = s;
        let n = p.packet.n;
        best[..n].fill(None);
        // SAFETY: the caller runs on kernel `L`.
        unsafe {
            walk::closest_packet::<L>(&self.tree.bvh, &p.packet, tmax, |tmax, rays, id| {
                let tri = &self.tris[id];
                let hits = tri_lanes::<L, A>(tri, p, tmax, rays, lanes);
                for i in Bits(hits) {
                    let h = lanes.hit(i);
                    bary[i] = [h.b0, h.b1, h.b2];
                    let t = h.t * INV_DIR_SCALE;
                    if t < tmax.0[i] {
                        tmax.0[i] = t;
                        best[i] = Some((id as u32, t));
                    }
                }
            })
        };
        for (r, &k) in p.ks.iter().enumerate() {
            if let Some((index, t)) = best[r] {
                out[k as usize] = Some(TriHit {
                    index,
                    t: t * DIR_SCALE,
                    b: bary[r],
                });
            }
        }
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
        s.group(ks.iter().map(|&k| {
            let (ray, t_max) = segment(k as usize);
            (k as usize, ray, t_max)
        }));
        let by_key = std::mem::take(&mut s.by_key);
        for bucket in &by_key {
            for idx in bucket.chunks(MAX_PACKET) {
                s.load(idx);
                let wr0 = s.p.wr0;
                crate::with_axes!(wr0, A => dispatch!(self.tree.kernel, L => self.any_packet::<L, A>(s, &mut blocker, out)));
            }
        }
        s.by_key = by_key;
    }

    #[inline(always)]
    unsafe fn any_packet<L: lanes::Lanes, A: Axes>(
        &self,
        s: &mut PacketScratch,
        blocker: &mut impl FnMut(usize, usize) -> Option<u32>,
        out: &mut [Option<u32>],
    ) {
        let PacketScratch { p, tmax, lanes, .. } = s;
        // SAFETY: the caller runs on kernel `L`.
        unsafe {
            walk::any_packet::<L>(&self.tree.bvh, &p.packet, tmax, |tmax, rays, id| {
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
            })
        };
    }
}

/// Per-lane values of [`tri_lanes`]: distance, scaled barycentrics and the determinant's reciprocal
/// (for a lane the one-ray test decided: its barycentrics and 1, which gives them back exactly).
struct LaneHits {
    v: [Lanes64; 5],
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
    fn hit(&self, i: usize) -> TriangleHit {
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
    fn set(&mut self, i: usize, h: TriangleHit) {
        for (r, x) in self.v.iter_mut().zip([h.t, h.b0, h.b1, h.b2, 1.0]) {
            r.0[i] = x;
        }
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
                // 6. Scaled distance, then the real one.
                let az = L::mul(sz, az0);
                let bz = L::mul(sz, bz0);
                let cz = L::mul(sz, cz0);
                let t_scaled = L::add(L::add(L::mul(u, az), L::mul(v, bz)), L::mul(w, cz));
                let rcp = L::div(L::splat(1.0), det);
                let t = L::mul(t_scaled, rcp);
                let t_max = L::mul(ld(tmax), L::splat(DIR_SCALE));
                let inside = L::gt(t, zero) & L::lt(t, t_max) & !(neg & pos) & !L::eq(det, zero);
                ok |= (inside & act & !on_edge) << g;
                edge |= on_edge << g;
                for (r, x) in out.v.iter_mut().zip([t, u, v, w, rcp]) {
                    L::store(r.0.as_mut_ptr().add(g), x);
                }
            }
            g += L::W;
        }
    }
    for i in Bits(edge) {
        let watertight = WatertightRay::new(&p.rays[i]);
        if let Some(h) =
            watertight.intersect_axes::<A>(tri.v0, tri.v1, tri.v2, tmax.0[i] * DIR_SCALE)
        {
            out.set(i, h);
            ok |= 1 << i;
        }
    }
    ok
}

/// The set bits of a mask, lowest first.
struct Bits(u64);

impl Iterator for Bits {
    type Item = usize;
    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        if self.0 == 0 {
            return None;
        }
        let i = self.0.trailing_zeros() as usize;
        self.0 &= self.0 - 1;
        Some(i)
    }
}
