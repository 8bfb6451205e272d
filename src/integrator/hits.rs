//! The per-pixel path's hits: the primary rays' hits compacted in sample order ([`HitList`]), then
//! completed into surface points in batches of [`LANES`] ([`HitBatch`], `Scene::triangle_point`'s
//! values for each triangle hit, `Scene::surface`'s for spheres and planes).

use glam::Vec3A;

use super::lanes::{
    BatchTerms, LANES, LightLanes, MaterialLanes, NormalLanes, PointLight, SurfLanes, Wide,
    set_lane3,
};
use crate::geometry::{Prim, SurfacePoint};
use crate::scene::{HitRows, Hits, Scene};

/// A tile's hits in sample order: triangle (or `Hits::OTHER`), barycentrics, ray direction and
/// the ray's number as rows.
#[derive(Default)]
pub(super) struct HitList {
    pub(super) n: usize,
    tri: Vec<u32>,
    ray: Vec<u32>,
    b: [Vec<f32>; 3],
    dir: [Vec<f32>; 3],
}

impl HitList {
    /// The hits of `rows` (rays with directions `dirs`) in order; `hit_of[k]` the number of ray
    /// `k`'s hit, or `miss` where it has none. With AVX-512 (`wide`), 16 rays at a time by
    /// compress instructions.
    pub(super) fn compact(
        &mut self,
        wide: Wide,
        rows: &HitRows,
        dirs: &[Vec<f32>; 3],
        hit_of: &mut Vec<u32>,
        miss: u32,
    ) {
        let ns = rows.tri.len();
        assert!(rows.b.iter().all(|r| r.len() == ns) && dirs.iter().all(|r| r.len() >= ns));
        // Room for a whole group of 16 written at the last hit (each group's or ray's entries are
        // written whether or not they hit, and the next hits overwrite the misses), and for a
        // whole batch read from the last hit (`load`).
        self.tri.resize(ns + LANES, 0);
        self.ray.resize(ns + LANES, 0);
        for row in self.b.iter_mut().chain(self.dir.iter_mut()) {
            row.resize(ns + LANES, 0.0);
        }
        hit_of.clear();
        hit_of.resize(ns, miss);
        let mut done = (0, 0);
        #[cfg(target_arch = "x86_64")]
        if wide == Wide::Avx512 {
            // SAFETY: `Wide::Avx512` is picked only where the CPU has the features; the rows
            // hold `ns` entries and the list's `ns + LANES` (at least 16 more).
            done = unsafe { self.compact_avx512(rows, dirs, hit_of, miss) };
        }
        #[cfg(not(target_arch = "x86_64"))]
        let _ = wide;
        let (mut k, mut n) = done;
        let (tri, ray) = (&mut self.tri, &mut self.ray);
        let ([b0, b1, b2], [d0, d1, d2]) = (&mut self.b, &mut self.dir);
        while k < ns {
            let t = rows.tri[k];
            let hit = t != HitRows::MISS;
            tri[n] = t;
            ray[n] = k as u32;
            (b0[n], b1[n], b2[n]) = (rows.b[0][k], rows.b[1][k], rows.b[2][k]);
            (d0[n], d1[n], d2[n]) = (dirs[0][k], dirs[1][k], dirs[2][k]);
            hit_of[k] = if hit { n as u32 } else { miss };
            n += hit as usize;
            k += 1;
        }
        self.n = n;
    }

    /// [`HitList::compact`]'s rays in whole groups of 16; returns how many rays and hits it did.
    ///
    /// # Safety
    /// The CPU must have the target features; the rows hold `rows.tri.len()` entries each, the
    /// list's rows 16 more, and `hit_of` as many.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq,avx2")]
    unsafe fn compact_avx512(
        &mut self,
        rows: &HitRows,
        dirs: &[Vec<f32>; 3],
        hit_of: &mut [u32],
        miss: u32,
    ) -> (usize, usize) {
        use std::arch::x86_64::*;
        let ns = rows.tri.len();
        let from = [
            &rows.b[0], &rows.b[1], &rows.b[2], &dirs[0], &dirs[1], &dirs[2],
        ];
        let [b0, b1, b2] = &mut self.b;
        let [d0, d1, d2] = &mut self.dir;
        let to = [b0, b1, b2, d0, d1, d2].map(|row| row.as_mut_ptr());
        let (mut k, mut n) = (0, 0);
        // SAFETY: loads read rays `k..k + 16 <= ns`; stores write the list's entries
        // `n..n + 16 <= k + 16 <= ns + 16` and `hit_of[k..k + 16]`.
        unsafe {
            let rank = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
            while k + 16 <= ns {
                let t = _mm512_loadu_si512(rows.tri.as_ptr().add(k) as *const __m512i);
                let hit = _mm512_cmpneq_epi32_mask(t, _mm512_set1_epi32(HitRows::MISS as i32));
                let at = self.tri.as_mut_ptr().add(n) as *mut __m512i;
                _mm512_storeu_si512(at, _mm512_maskz_compress_epi32(hit, t));
                let ks = _mm512_add_epi32(_mm512_set1_epi32(k as i32), rank);
                let at = self.ray.as_mut_ptr().add(n) as *mut __m512i;
                _mm512_storeu_si512(at, _mm512_maskz_compress_epi32(hit, ks));
                for (from, to) in from.iter().zip(to.iter()) {
                    let v = _mm512_loadu_ps(from.as_ptr().add(k));
                    _mm512_storeu_ps(to.add(n), _mm512_maskz_compress_ps(hit, v));
                }
                // Hit `i` of the group is number `n + i`.
                let numbers = _mm512_add_epi32(_mm512_set1_epi32(n as i32), rank);
                let of = _mm512_mask_expand_epi32(_mm512_set1_epi32(miss as i32), hit, numbers);
                _mm512_storeu_si512(hit_of.as_mut_ptr().add(k) as *mut __m512i, of);
                n += hit.count_ones() as usize;
                k += 16;
            }
        }
        (k, n)
    }

    /// Hits `start..start + batch.n` into `batch` (its triangles, barycentrics and ray
    /// directions; [`hit_points`] completes it). Whole batches are copied: a fixed length is
    /// copied inline, where a variable one calls `memmove`; the lanes after `n` are never read.
    pub(super) fn load(&self, start: usize, batch: &mut HitBatch) {
        batch.n = (self.n - start).min(LANES);
        let at = start..start + LANES;
        batch.tri.copy_from_slice(&self.tri[at.clone()]);
        batch.ray.copy_from_slice(&self.ray[at.clone()]);
        for (to, from) in batch.b.iter_mut().zip(&self.b) {
            to.copy_from_slice(&from[at.clone()]);
        }
        for (to, from) in batch.lanes.ray_dir.iter_mut().zip(&self.dir) {
            to.copy_from_slice(&from[at.clone()]);
        }
    }
}

/// A batch of hits for `Frame::shade_batch`: the lanes and what the scalar part needs (lanes
/// after `n` hold an earlier batch's values, computed on and never read).
#[derive(Default)]
pub(super) struct HitBatch {
    pub(super) n: usize,
    pub(super) lanes: SurfLanes,
    pub(super) object: [u32; LANES],
    pub(super) material: [u32; LANES],
    /// Per lane: the triangle (BVH order; `Hits::OTHER` for a sphere or plane), the barycentrics
    /// and the number of the primary ray.
    pub(super) tri: [u32; LANES],
    pub(super) b: [[f32; LANES]; 3],
    pub(super) ray: [u32; LANES],
    /// The lanes that hit a sphere or a plane, with their surface points (refined along the f64
    /// ray, turned toward the viewer where lighting is two-sided).
    pub(super) others: Vec<(usize, SurfacePoint)>,
}

impl HitBatch {
    /// The primitive of lane `j`.
    pub(super) fn prim(&self, j: usize) -> Prim {
        Prim::Triangle {
            index: self.tri[j],
            b: [self.b[0][j], self.b[1][j], self.b[2][j]],
        }
    }
}

/// Completes the first `batch.n` lanes of `batch` from their triangles and barycentrics: the
/// points, their error bounds, the interpolated and winding normals, objects and materials (as
/// `Scene::triangle_point` computes them); lanes that hit a sphere or a plane are left to the
/// caller (`batch.others`).
#[inline(always)]
pub(super) fn hit_points(scene: &Scene, batch: &mut HitBatch) {
    for j in 0..batch.n {
        if batch.tri[j] == Hits::OTHER {
            continue;
        }
        let b = [batch.b[0][j], batch.b[1][j], batch.b[2][j]];
        let tp = scene.triangle_point(batch.tri[j], b);
        let s = &mut batch.lanes;
        set_lane3(&mut s.p, j, tp.p);
        set_lane3(&mut s.p_error, j, tp.p_error);
        set_lane3(&mut s.n_sum, j, tp.n_sum);
        set_lane3(&mut s.n_face, j, tp.n_face);
        batch.object[j] = tp.object;
        batch.material[j] = tp.material;
    }
}

/// The per-pixel path's buffers, reused from tile to tile. Hits are numbered in sample order and shaded
/// in batches of [`LANES`]; what the pixel sums read once the shadow rays are answered stays in the
/// batches' lanes.
#[derive(Default)]
pub(super) struct BatchScratch {
    /// Per sample: the number of its hit, or [`NO_HIT`].
    pub(super) hit_of: Vec<u32>,
    /// Per batch of hits.
    pub(super) batches: Vec<BatchTerms>,
    /// Per batch and light, at `batch · lights + light`: the light at the batch's hits.
    pub(super) lights: Vec<LightLanes>,
    /// The shadow rays to trace, each named `(batch · lights + light) · LANES + lane`.
    pub(super) todo: Vec<u32>,
    /// The hits in sample order.
    pub(super) list: HitList,
    /// (Boxed: taken out for the loop over batches by moving a pointer, not 2.5 KB.)
    pub(super) batch: Option<Box<HitBatch>>,
    /// The batch being shaded: its normals and material constants (every lane is written for each
    /// batch, so they are kept rather than zeroed).
    pub(super) normals: NormalLanes,
    pub(super) mat: MaterialLanes,
    /// The batch's surface points one hit at a time, for the lights not lit in lanes.
    pub(super) surfaces: Vec<SurfacePoint>,
}

/// What the lanes read of the lights and materials, fixed for a render ([`PointLights::new`]).
pub(super) struct PointLights {
    /// Per light: its constants where it is a point source (lit in lanes), else `None`.
    pub(super) point_lights: Vec<Option<PointLight>>,
    /// Per (material, light), at `material · lights + light`: ka·La and kd·Ld, the products the
    /// terms start from.
    pub(super) ka_la: Vec<Vec3A>,
    pub(super) kd_ld: Vec<Vec3A>,
}

impl PointLights {
    /// The scene's, for a render that casts shadow rays where `shadows` (the features' switch).
    pub(super) fn new(scene: &Scene, shadows: bool) -> PointLights {
        let point_lights = scene
            .lights
            .iter()
            .map(|light| {
                // Point and spot lights without a range window.
                let position = light.range.is_none().then(|| light.position()).flatten()?;
                let position64 = light.exact.map_or(position.as_dvec3(), |e| e.position);
                Some(PointLight {
                    position64,
                    scale64: position64.abs().max_element(),
                    attenuation: light.attenuation.map(|a| a as f64),
                    unattenuated: light.attenuation == [1.0, 0.0, 0.0],
                    shadows: shadows && light.shadows,
                    colour: light.has_colour(),
                    terminator_fix: scene.terminator_fix,
                    cone: light.point_source().is_none(),
                })
            })
            .collect();
        let pairs = || {
            scene
                .materials
                .iter()
                .flat_map(|m| scene.lights.iter().map(move |l| (m, l)))
        };
        PointLights {
            point_lights,
            ka_la: pairs().map(|(m, l)| m.ambient * l.ambient).collect(),
            kd_ld: pairs().map(|(m, l)| m.diffuse * l.diffuse).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every instruction set compacts as a plain filter does: the hits in order with their rows,
    /// and each ray's number (or the miss marker), for lengths around the groups of 16, no hits,
    /// all hits and mixed runs.
    #[test]
    fn compact_is_a_filter_in_order() {
        let mut seed = 0x2545f4914f6cdd1du64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed
        };
        const MISS: u32 = 7_777;
        for ns in [0, 1, 15, 16, 17, 31, 32, 33, 100, 257] {
            for density in [0, 1, 3, 4] {
                let mut rows = HitRows::default();
                let mut dirs: [Vec<f32>; 3] = Default::default();
                for k in 0..ns {
                    let hit = density == 4 || (next() % 4) < density;
                    rows.tri.push(if hit {
                        (next() % 1000) as u32
                    } else {
                        HitRows::MISS
                    });
                    rows.t.push(k as f32);
                    for (c, row) in rows.b.iter_mut().enumerate() {
                        row.push((k * 3 + c) as f32 + 0.5);
                    }
                    for (c, row) in dirs.iter_mut().enumerate() {
                        row.push(-((k * 3 + c) as f32));
                    }
                }
                let want: Vec<usize> = (0..ns).filter(|&k| rows.tri[k] != HitRows::MISS).collect();
                for wide in Wide::available() {
                    let mut list = HitList::default();
                    let mut hit_of = vec![1; 3];
                    list.compact(wide, &rows, &dirs, &mut hit_of, MISS);
                    assert_eq!(list.n, want.len(), "{ns} {density} {wide:?}");
                    for (i, &k) in want.iter().enumerate() {
                        assert_eq!(list.tri[i], rows.tri[k]);
                        for (got, want) in list.b.iter().zip(&rows.b) {
                            assert_eq!(got[i], want[k]);
                        }
                        for (got, want) in list.dir.iter().zip(&dirs) {
                            assert_eq!(got[i], want[k]);
                        }
                    }
                    let numbers: Vec<u32> = (0..ns)
                        .map(|k| match want.iter().position(|&w| w == k) {
                            Some(i) => i as u32,
                            None => MISS,
                        })
                        .collect();
                    assert_eq!(hit_of, numbers, "{ns} {density} {wide:?}");
                }
            }
        }
    }
}
