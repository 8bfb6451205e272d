//! Packets of rays for the triangle queries: grouping rays that share an octant and a watertight
//! axis order (the runs of a tile as they come, the rest sorted), loading them SoA, the lane-wise
//! set-up of their reciprocals and shears, and handing the closest hits back (one by one, or as
//! rows).

use glam::Vec3A;

use super::bvh::{DIR_SCALE, INV_DIR_SCALE, MAX_INV_DIR};
use super::lanes::{self, Portable};
use super::rays::{LaneHits, Lanes64, MAX_PACKET, Packet, TriHit};
use super::walk;
use crate::geometry::{Axes, Ray};
use crate::util::cpu::Kernel;
#[cfg(debug_assertions)]
use {super::bvh::bvh_ray, crate::geometry::WatertightRay};

/// Buffers reused by the packet queries.
pub struct PacketScratch {
    /// The caller's indices of the rays left for grouping (those of runs that mix groups).
    rest: Vec<u32>,
    /// The rays being grouped: the caller's index and the ray's packet group.
    keyed: Vec<(u32, u8)>,
    /// The caller's indices, grouped by packet group (group `g` is `order[starts[g]..starts[g + 1]]`),
    /// in the order given within each group.
    order: Vec<u32>,
    starts: [u32; KEYS + 1],
    /// The packets of the grouped rays: their group and their range of `order` (at most
    /// [`MAX_PACKET`] rays each).
    packets: Vec<(usize, std::ops::Range<usize>)>,
    /// The packet being traced.
    pub(super) p: Box<Loaded>,
    /// The packet rays' `tmax` (BVH units).
    pub(super) tmax: Box<Lanes64>,
    pub(super) lanes: Box<LaneHits>,
    /// Per packet ray: the BVH order index of the closest hit so far (as the bits of an f32;
    /// `NO_HIT`: none yet) and the barycentrics of its last hit, SoA (its distance is its `tmax`).
    pub(super) best: Box<Lanes64>,
    pub(super) bary: Box<[Lanes64; 3]>,
}

/// The number of packet groups: 6 watertight axis orders × 8 octants.
const KEYS: usize = 48;

/// [`PacketScratch::best`] of a ray without a hit.
pub(super) const NO_HIT: u32 = u32::MAX;

/// A packet's rays as its traversal and triangle tests read them (unchanged while it is traced).
pub(super) struct Loaded {
    /// The caller's indices of the packet's rays.
    pub(super) ks: [u32; MAX_PACKET],
    pub(super) packet: Packet,
    /// The packet rays' unit directions, SoA (with `packet.o`, the rays themselves, for the one-ray
    /// test of lanes on an exact edge).
    pub(super) dir: [Lanes64; 3],
    /// The packet's watertight shears `sx, sy, sz`, SoA.
    pub(super) shear: [Lanes64; 3],
}

impl Default for PacketScratch {
    fn default() -> Self {
        let z = Lanes64([0.0; MAX_PACKET]);
        PacketScratch {
            rest: Vec::new(),
            keyed: Vec::new(),
            order: Vec::new(),
            starts: [0; KEYS + 1],
            packets: Vec::new(),
            p: Box::new(Loaded {
                ks: [0; MAX_PACKET],
                packet: Packet::default(),
                dir: [z; 3],
                shear: [z; 3],
            }),
            tmax: Box::new(z),
            lanes: Box::default(),
            best: Box::new(z),
            bary: Box::new([z; 3]),
        }
    }
}

/// The packet group of a ray: the axis order of its watertight test (the dominant axis `kz` and the
/// sign along it, which fix `kx` and `ky`; as in [`WatertightRay::new`](crate::geometry::WatertightRay::new)) and the octant of its obvhs
/// ray (the signs of the scaled direction, as in [`bvh_ray`](super::bvh_ray)); [`KEYS`] groups.
#[inline(always)]
pub(super) fn packet_key(d: Vec3A) -> usize {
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

/// The watertight axis order `(kx, ky, kz)` of the rays of packet group `key`, as
/// [`WatertightRay::new`](crate::geometry::WatertightRay::new) picks it from a direction of that
/// group (for `with_axes!`).
#[derive(Clone, Copy)]
pub(super) struct KeyAxes(pub(super) usize);

impl KeyAxes {
    #[inline(always)]
    pub(super) fn axes(self) -> (usize, usize, usize) {
        let kz = self.0 / 16;
        let (kx, ky) = ((kz + 1) % 3, (kz + 2) % 3);
        if self.0 / 8 % 2 == 1 {
            (ky, kx, kz)
        } else {
            (kx, ky, kz)
        }
    }

    /// The signs of the scaled directions (`bvh_ray`'s, so never -0.0) of the group, per axis.
    #[inline(always)]
    fn neg(self) -> [bool; 3] {
        [self.0 & 4 != 0, self.0 & 2 != 0, self.0 & 1 != 0]
    }
}

/// Closest hits as rows, one entry per ray
/// ([`Triangles::closest_rows`](super::Triangles::closest_rows)): where `tri[k]` is not
/// [`HitRows::MISS`], ray `k` hit that triangle (BVH order) at distance `t[k]` with barycentrics
/// `b[..][k]` (the values [`TriHit`] carries; the other rows are unset where it missed).
#[derive(Default)]
pub struct HitRows {
    pub tri: Vec<u32>,
    pub t: Vec<f32>,
    pub b: [Vec<f32>; 3],
}

impl HitRows {
    /// [`HitRows::tri`] of a ray that missed.
    pub const MISS: u32 = NO_HIT;

    /// `n` misses.
    pub fn clear(&mut self, n: usize) {
        self.tri.clear();
        self.tri.resize(n, NO_HIT);
        self.t.resize(n, 0.0);
        for row in &mut self.b {
            row.resize(n, 0.0);
        }
    }

    /// Ray `k`'s hit is `h`.
    #[inline(always)]
    pub fn set(&mut self, k: usize, h: TriHit) {
        self.tri[k] = h.index;
        self.t[k] = h.t;
        for (row, b) in self.b.iter_mut().zip(h.b) {
            row[k] = b;
        }
    }

    /// The hit of ray `k`, if it hit.
    pub fn get(&self, k: usize) -> Option<TriHit> {
        (self.tri[k] != NO_HIT).then(|| TriHit {
            index: self.tri[k],
            t: self.t[k],
            b: [self.b[0][k], self.b[1][k], self.b[2][k]],
        })
    }
}

impl Loaded {
    /// Lane `i`'s ray and `t_max` as loaded (before [`finish`]).
    #[inline(always)]
    pub(super) fn segment(&self, i: usize, tmax: &Lanes64) -> (Ray, f32) {
        let lane = |r: &[Lanes64; 3]| Vec3A::new(r[0].0[i], r[1].0[i], r[2].0[i]);
        let ray = Ray {
            origin: lane(&self.packet.o),
            dir: lane(&self.dir),
        };
        (ray, tmax.0[i] * DIR_SCALE)
    }
}

impl PacketScratch {
    /// Hands each hit of the traced packet to `hit(k, ..)`, `k` the ray's index.
    #[inline(always)]
    pub(super) fn hand_back(&self, hit: &mut impl FnMut(usize, TriHit)) {
        let (p, tmax, best, bary) = (&self.p, &self.tmax, &self.best, &self.bary);
        for r in 0..p.packet.n {
            let index = best.0[r].to_bits();
            if index != NO_HIT {
                hit(
                    p.ks[r] as usize,
                    TriHit {
                        index,
                        t: tmax.0[r] * DIR_SCALE,
                        b: [bary[0].0[r], bary[1].0[r], bary[2].0[r]],
                    },
                );
            }
        }
    }

    /// [`PacketScratch::hand_back`] into rows: whole lanes where the packet's rays are consecutive
    /// (a run), one entry at a time otherwise.
    #[inline(always)]
    pub(super) fn store_rows(&self, out: &mut HitRows) {
        let (p, tmax, best, bary) = (&self.p, &self.tmax, &self.best, &self.bary);
        let n = p.packet.n;
        if n == 0 {
            return;
        }
        let k0 = p.ks[0] as usize;
        // The indices of a packet increase, so equal spans mean consecutive indices.
        debug_assert!(p.ks[..n].windows(2).all(|w| w[0] < w[1]));
        if p.ks[n - 1] as usize - k0 == n - 1 {
            let at = k0..k0 + n;
            for (o, b) in out.tri[at.clone()].iter_mut().zip(&best.0[..n]) {
                *o = b.to_bits();
            }
            for (o, t) in out.t[at.clone()].iter_mut().zip(&tmax.0[..n]) {
                *o = t * DIR_SCALE;
            }
            for (row, b) in out.b.iter_mut().zip(bary.iter()) {
                row[at.clone()].copy_from_slice(&b.0[..n]);
            }
        } else {
            self.hand_back(&mut |k, h| out.set(k, h));
        }
    }

    /// Sorts the rays `(k, direction)` into packet groups (a counting sort): rays that share the
    /// axis order of their watertight test and their octant, in the order given.
    fn group(&mut self, rays: impl Iterator<Item = (u32, Vec3A)>) {
        self.keyed.clear();
        let mut count = [0u32; KEYS];
        for (k, d) in rays {
            let key = packet_key(d);
            count[key] += 1;
            self.keyed.push((k, key as u8));
        }
        let n = self.keyed.len() as u32;
        let mut at = 0;
        for (g, &c) in count.iter().enumerate() {
            self.starts[g] = at;
            at += c;
        }
        self.starts[KEYS] = at;
        self.packets.clear();
        for g in 0..KEYS {
            let (lo, hi) = (self.starts[g] as usize, self.starts[g + 1] as usize);
            for a in (lo..hi).step_by(MAX_PACKET) {
                self.packets.push((g, a..(a + MAX_PACKET).min(hi)));
            }
        }
        self.order.clear();
        self.order.resize(n as usize, 0);
        let mut next = self.starts;
        for &(k, key) in &self.keyed {
            let g = key as usize;
            self.order[next[g] as usize] = k;
            next[g] += 1;
        }
    }
}

/// Gathers the rays `ray(k)` of the caller's indices `k = ks(i)`, `i < n`, into packets one after
/// another, calling `trace(s, key)` for each (its group `key`): every run of [`MAX_PACKET`]
/// consecutive rays that share a group as it comes (the rays of a tile nearly always do; `load_run`
/// loads the run `i..j` as [`gather`] would), then the rays of the other runs, grouped. (One call
/// site of `trace`, so that the kernels' closures inside it are inlined into the function compiled
/// for their instruction set.)
#[inline(always)]
pub(super) fn for_each_packet(
    s: &mut PacketScratch,
    kernel: Kernel,
    n: usize,
    ks: impl Fn(usize) -> u32,
    ray: &impl Fn(usize) -> (Ray, f32),
    load_run: impl Fn(&mut Loaded, &mut Lanes64, std::ops::Range<usize>),
    mut trace: impl FnMut(&mut PacketScratch, usize),
) {
    s.rest.clear();
    let mut run = 0;
    // The next grouped packet, once the runs are done and the rest grouped.
    let mut grouped: Option<usize> = None;
    loop {
        let key = if run < n {
            let lanes = run..(run + MAX_PACKET).min(n);
            run = lanes.end;
            load_run(&mut s.p, &mut s.tmax, lanes.clone());
            match dispatch!(kernel, L => common_key::<L>(&s.p)) {
                Some(key) => key,
                None => {
                    s.rest.extend(lanes.map(&ks));
                    continue;
                }
            }
        } else {
            let pi = match grouped {
                Some(pi) => pi,
                None => {
                    if s.rest.is_empty() {
                        return;
                    }
                    let rest = std::mem::take(&mut s.rest);
                    s.group(rest.iter().map(|&k| (k, ray(k as usize).0.dir)));
                    s.rest = rest;
                    0
                }
            };
            let Some((key, range)) = s.packets.get(pi).cloned() else {
                return;
            };
            grouped = Some(pi + 1);
            gather(&mut s.p, &mut s.tmax, s.order[range].iter().copied(), ray);
            key
        };
        trace(s, key);
    }
}

/// Copies the rays `ray(k) = (ray, t_max)` of the caller's indices `ks` (at most [`MAX_PACKET`])
/// into the packet `p`, SoA, their `tmax` in BVH units into `tmax`.
#[inline(always)]
pub(super) fn gather(
    p: &mut Loaded,
    tmax: &mut Lanes64,
    ks: impl Iterator<Item = u32>,
    ray: &impl Fn(usize) -> (Ray, f32),
) {
    let mut n = 0;
    for k in ks {
        let (r, t_max) = ray(k as usize);
        p.ks[n] = k;
        for c in 0..3 {
            p.packet.o[c].0[n] = r.origin[c];
            p.dir[c].0[n] = r.dir[c];
        }
        tmax.0[n] = t_max * INV_DIR_SCALE;
        n += 1;
    }
    p.packet.n = n;
}

/// Up to 32 segments stored as rows, as [`Triangles::any_blocks`](super::Triangles::any_blocks)
/// reads them: lane `j`'s origin, unit direction and `t_max`.
#[derive(Clone, Copy)]
pub struct RayBlock<'a> {
    pub origin: [&'a [f32; 32]; 3],
    pub dir: [&'a [f32; 32]; 3],
    pub t_max: &'a [f32; 32],
}

impl RayBlock<'_> {
    /// Lane `j`'s segment: its ray and `t_max`.
    #[inline(always)]
    pub fn segment(&self, j: usize) -> (Ray, f32) {
        let lane = |r: [&[f32; 32]; 3]| Vec3A::new(r[0][j], r[1][j], r[2][j]);
        let ray = Ray {
            origin: lane(self.origin),
            dir: lane(self.dir),
        };
        (ray, self.t_max[j])
    }
}

/// Loads the segments named `ks` (at most [`MAX_PACKET`]; each `block · 32 + lane`, ascending)
/// into `p` as [`gather`] would: per block, its named lanes in lane order. With AVX-512, 16 lanes
/// of a row at a time by compress instructions.
#[inline(always)]
pub(super) fn load_blocks<'a>(
    p: &mut Loaded,
    tmax: &mut Lanes64,
    ks: &[u32],
    block: &impl Fn(usize) -> RayBlock<'a>,
    kernel: Kernel,
) {
    assert!(ks.len() <= MAX_PACKET);
    let mut n = 0;
    let mut i = 0;
    while i < ks.len() {
        let b = ks[i] / 32;
        let start = i;
        let mut lanes = 0u32;
        while i < ks.len() && ks[i] / 32 == b {
            lanes |= 1 << (ks[i] % 32);
            i += 1;
        }
        debug_assert_eq!(
            lanes.count_ones() as usize,
            i - start,
            "names not ascending"
        );
        p.ks[n..n + i - start].copy_from_slice(&ks[start..i]);
        let r = block(b as usize);
        let rows = [
            r.origin[0],
            r.origin[1],
            r.origin[2],
            r.dir[0],
            r.dir[1],
            r.dir[2],
            r.t_max,
        ];
        let Loaded { packet, dir, .. } = p;
        let [o0, o1, o2] = &mut packet.o;
        let [d0, d1, d2] = dir;
        let to = [o0, o1, o2, d0, d1, d2, &mut *tmax].map(|row| &mut row.0[n..]);
        copy_lanes(&rows, lanes, to, kernel);
        n += i - start;
    }
    for t in &mut tmax.0[..n] {
        *t *= INV_DIR_SCALE;
    }
    p.packet.n = n;
}

/// [`load_blocks`]' copy of one block: the lanes `lanes` of each row of `from`, in order, to the
/// start of the row of `to` (each long enough); by compress instructions on AVX-512.
#[inline(always)]
fn copy_lanes(from: &[&[f32; 32]; 7], lanes: u32, to: [&mut [f32]; 7], kernel: Kernel) {
    #[cfg(target_arch = "x86_64")]
    if kernel == Kernel::Avx512 {
        // SAFETY: the kernel was checked available when it was chosen.
        return unsafe { compress_avx512(from, lanes, to) };
    }
    let _ = kernel;
    for (from, to) in from.iter().zip(to) {
        for (to, j) in to.iter_mut().zip(Bits(lanes as u64)) {
            *to = from[j];
        }
    }
}

/// [`copy_lanes`] with AVX-512 compress instructions.
///
/// # Safety
/// The CPU must have AVX-512F.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn compress_avx512(from: &[&[f32; 32]; 7], lanes: u32, to: [&mut [f32]; 7]) {
    use std::arch::x86_64::*;
    let halves = [lanes as u16, (lanes >> 16) as u16];
    let counts = halves.map(|h| h.count_ones() as usize);
    assert!(to.iter().all(|t| t.len() >= counts[0] + counts[1]));
    for (from, to) in from.iter().zip(to) {
        let mut at = 0;
        for (h, (&m, &c)) in halves.iter().zip(&counts).enumerate() {
            // SAFETY: the loads read 16 of the row's 32 floats; the masked store writes `c`
            // floats at `at`, inside `to` (checked above).
            unsafe {
                let v = _mm512_maskz_compress_ps(m, _mm512_loadu_ps(from.as_ptr().add(16 * h)));
                _mm512_mask_storeu_ps(to.as_mut_ptr().add(at), ((1u32 << c) - 1) as u16, v);
            }
            at += c;
        }
    }
}

/// The packet group of the gathered rays of `p` when they all share one, `L::W` rays at a time:
/// [`packet_key`]'s comparisons as lane masks, each of which must be all set or all clear.
#[inline(always)]
unsafe fn common_key<L: lanes::Lanes>(p: &Loaded) -> Option<usize> {
    let n = p.packet.n;
    let lane_mask = if L::W == 64 {
        u64::MAX
    } else {
        (1u64 << L::W) - 1
    };
    // Dominant x, dominant y, the sign along the dominant axis, the signs of the scaled direction.
    let mut m = [0u64; 6];
    // SAFETY: the caller runs on kernel `L`; loads stay inside the 64-lane arrays.
    unsafe {
        let zero = L::splat(0.0);
        let mut g = 0;
        while g < n {
            // (No closures or array maps here: they may stay uninlined, outside the kernel's
            // instruction set.)
            let dx = L::load(p.dir[0].0.as_ptr().add(g));
            let dy = L::load(p.dir[1].0.as_ptr().add(g));
            let dz = L::load(p.dir[2].0.as_ptr().add(g));
            // |x| as max(x, 0 - x): ±0 may come out as -0, which compares as +0.
            let ax = L::max(dx, L::sub(zero, dx));
            let ay = L::max(dy, L::sub(zero, dy));
            let az = L::max(dz, L::sub(zero, dz));
            let gxy = L::gt(ax, ay);
            let x_dom = gxy & L::gt(ax, az);
            let y_dom = !gxy & L::gt(ay, az);
            let z_dom = !(x_dom | y_dom);
            let neg_kz =
                (x_dom & L::lt(dx, zero)) | (y_dom & L::lt(dy, zero)) | (z_dom & L::lt(dz, zero));
            let scale = L::splat(DIR_SCALE);
            let bx = L::lt(L::add(L::mul(dx, scale), zero), zero);
            let by = L::lt(L::add(L::mul(dy, scale), zero), zero);
            let bz = L::lt(L::add(L::mul(dz, scale), zero), zero);
            for (acc, x) in m.iter_mut().zip([x_dom, y_dom, neg_kz, bx, by, bz]) {
                *acc |= (x & lane_mask) << g;
            }
            g += L::W;
        }
    }
    let all = if n == MAX_PACKET {
        u64::MAX
    } else {
        (1u64 << n) - 1
    };
    if n == 0 || m.iter().any(|&x| x & all != 0 && x & all != all) {
        return None;
    }
    let key = packet_key(Vec3A::new(p.dir[0].0[0], p.dir[1].0[0], p.dir[2].0[0]));
    debug_assert!((0..n).all(|i| packet_key(Vec3A::new(
        p.dir[0].0[i],
        p.dir[1].0[i],
        p.dir[2].0[i]
    )) == key));
    Some(key)
}

/// Completes the gathered packet `p` of group `key`, whose rays share the watertight axis order
/// `A`: the obvhs rays' reciprocal directions ([`bvh_ray`](super::bvh_ray)'s, lane by lane) and the watertight
/// shears, SoA, `L::W` lanes per operation.
#[inline(always)]
pub(super) unsafe fn finish<L: lanes::Lanes, A: Axes>(p: &mut Loaded, key: usize) {
    let neg = KeyAxes(key).neg();
    let sign = Vec3A::from(neg.map(|n| if n { -1.0 } else { 1.0 }));
    let pk = &mut p.packet;
    pk.oct_inv4 = walk::oct_inv4(sign);
    pk.neg = neg;
    // `bvh_ray`'s and `WatertightRay::new`'s operations per lane (IEEE operations: the same bits),
    // over whole lane groups; the lanes after `n` hold stale rays and are never read as results.
    // The rare reciprocals beyond the cap are replaced afterwards, lane by lane.
    let mut capped = [0u64; 3];
    // SAFETY: the caller runs on kernel `L`; loads and stores stay inside the 64-lane arrays.
    unsafe {
        let (zero, one) = (L::splat(0.0), L::splat(1.0));
        let (scale, cap) = (L::splat(DIR_SCALE), L::splat(MAX_INV_DIR));
        let mut g = 0;
        while g < pk.n {
            for (c, capped) in capped.iter_mut().enumerate() {
                let b = L::add(L::mul(L::load(p.dir[c].0.as_ptr().add(g)), scale), zero);
                let r = L::div(one, b);
                // |r| as max(r, 0 - r): NaN stays NaN (not capped), ±∞ becomes +∞ (capped).
                *capped |= L::gt(L::max(r, L::sub(zero, r)), cap) << g;
                L::store(pk.inv[c].0.as_mut_ptr().add(g), r);
            }
            let dz = L::load(p.dir[A::Z].0.as_ptr().add(g));
            let sx = L::div(L::load(p.dir[A::X].0.as_ptr().add(g)), dz);
            let sy = L::div(L::load(p.dir[A::Y].0.as_ptr().add(g)), dz);
            L::store(p.shear[0].0.as_mut_ptr().add(g), sx);
            L::store(p.shear[1].0.as_mut_ptr().add(g), sy);
            L::store(p.shear[2].0.as_mut_ptr().add(g), L::div(one, dz));
            g += L::W;
        }
    }
    for (c, &m) in capped.iter().enumerate() {
        for i in Bits(m) {
            let b = p.dir[c].0[i] * DIR_SCALE + 0.0;
            pk.inv[c].0[i] = MAX_INV_DIR.copysign(b);
        }
    }
    #[cfg(debug_assertions)]
    for i in 0..pk.n {
        let lane = |a: &[Lanes64; 3]| Vec3A::new(a[0].0[i], a[1].0[i], a[2].0[i]);
        let r = Ray {
            origin: lane(&pk.o),
            dir: lane(&p.dir),
        };
        let b = bvh_ray(&r, f32::INFINITY);
        debug_assert_eq!(lane(&pk.inv), b.inv_direction);
        debug_assert_eq!(lane(&p.shear).to_array(), WatertightRay::new(&r).shear());
        debug_assert_eq!(WatertightRay::new(&r).axes(), KeyAxes(key).axes());
    }
}

/// The set bits of a mask, lowest first.
pub(super) struct Bits(pub(super) u64);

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
