//! The lean path of [`Frame::pixels`]: a beauty-only render of triangles without specular lobes or
//! flat/Gouraud tables (both bench scenes are such renders). The same operations on the same values
//! as the general path in `mod.rs`, in lanes of hits ([`super::lanes`]), without what such a render
//! never reads (layers, the viewer direction, f64 primary rays, per-sample pending records).
//! tests/lean_path.rs holds it to the general path bit for bit.

use glam::{DVec3, Vec3A};

use super::lanes::{
    HitBatch, LANES, Lanes3, LightLanes, NormalLanes, PointLight, SampleLanes, lane3,
};
use super::{Frame, NO_QUERY, RayCounts, TileScratch};
use crate::geometry::{Prim, Ray, SurfacePoint};
use crate::scene::ShadowQuery;
use crate::shading::eval_light64;
use crate::shadows::shadow_query;

/// The lean path's buffers, reused from tile to tile. Per sample and per (sample, light) they hold
/// only what the pixel's sum reads once the shadow rays are answered, in columns.
#[derive(Default)]
pub(super) struct LeanScratch {
    /// Per sample: whether its primary ray hit.
    pub(super) hit: Vec<bool>,
    /// Per sample: the distance from the eye (only computed with fog).
    pub(super) t: Vec<f32>,
    /// Per sample that hit: emission + ambient, every light's ambient term added in light order
    /// (the part of the terms no shadow ray changes).
    pub(super) pre: Vec<Vec3A>,
    /// Per (sample, light), at `sample · lights + light`: the light's unshadowed diffuse term.
    pub(super) diffuse: Vec<Vec3A>,
    /// Per (sample, light): index of its shadow ray in the queries, or [`NO_QUERY`] (then nothing
    /// can block it).
    pub(super) query: Vec<u32>,
    pub(super) queries: Vec<ShadowQuery>,
    /// Per light: its constants where it is a point source (lit in lanes), else `None`.
    pub(super) point_lights: Vec<Option<PointLight>>,
    /// Per light: the current batch's results where it is a point source.
    pub(super) light_lanes: Vec<LightLanes>,
    /// Per (material, light), at `material · lights + light`: ka·La and kd·Ld, the products the
    /// terms start from.
    pub(super) ka_la: Vec<Vec3A>,
    pub(super) kd_ld: Vec<Vec3A>,
}

impl Frame<'_> {
    /// [`Frame::pixels`] for a beauty-only render of triangles without specular lobes or
    /// flat/Gouraud tables, with fog (`FOG`) and shadow rays (`SHADOWS`) as the features say: the same
    /// operations on the same values as the general path, without what such a render never reads.
    pub(super) fn pixels_lean<const FOG: bool, const SHADOWS: bool>(
        &self,
        pixels: &[(u32, u32)],
        ts: &mut TileScratch,
    ) {
        let scene = self.scene;
        let grid = &self.grid;
        let nl = scene.lights.len();
        ts.rays.clear();
        if scene.primary_rays_from_eye() {
            // Film positions and directions in lanes of LANES samples.
            let origin = scene.camera.exact.eye.as_vec3a();
            let mut lanes = SampleLanes::default();
            let mut dir: Lanes3 = [[0.0; LANES]; 3];
            let mut n = 0;
            let mut flush = |n: usize, lanes: &SampleLanes, rays: &mut Vec<Ray>| {
                self.wide.primary_dirs(scene, grid, lanes, &mut dir);
                rays.extend((0..n).map(|j| Ray {
                    origin,
                    dir: lane3(&dir, j),
                }));
            };
            for &(x, y) in pixels {
                // Sample s's cell, counted instead of divided.
                let (mut cx, mut cy) = (0, 0);
                for s in 0..grid.n {
                    lanes.x[n] = x;
                    lanes.y[n] = y;
                    lanes.s[n] = s;
                    lanes.cx[n] = cx;
                    lanes.cy[n] = cy;
                    cx += 1;
                    if cx == grid.cols {
                        (cx, cy) = (0, cy + 1);
                    }
                    n += 1;
                    if n == LANES {
                        flush(n, &lanes, &mut ts.rays);
                        n = 0;
                    }
                }
            }
            if n > 0 {
                flush(n, &lanes, &mut ts.rays);
            }
        } else {
            for &(x, y) in pixels {
                for s in 0..grid.n {
                    let (fx, fy) = grid.position(x, y, s);
                    ts.rays.push(scene.primary_ray(fx, fy));
                }
            }
        }
        ts.counts.primary += ts.rays.len() as u64;
        scene.intersect_all(&ts.rays, &mut ts.hits, &mut ts.occluders);
        let lean = &mut ts.lean;
        let ns = ts.rays.len();
        lean.hit.clear();
        lean.hit.resize(ns, false);
        if FOG {
            lean.t.clear();
            lean.t.resize(ns, 0.0);
        }
        lean.pre.resize(ns, Vec3A::ZERO);
        lean.diffuse.resize(ns * nl, Vec3A::ZERO);
        lean.query.resize(ns * nl, NO_QUERY);
        lean.queries.clear();
        lean.point_lights.clear();
        lean.point_lights.extend(scene.lights.iter().map(|light| {
            light
                .point_source()
                .map(|(position, position64)| PointLight {
                    position,
                    position64,
                    attenuation: light.attenuation.map(|a| a as f64),
                    unattenuated: light.attenuation == [1.0, 0.0, 0.0],
                    shadows: SHADOWS && light.shadows,
                    colour: light.has_colour(),
                    terminator_fix: scene.terminator_fix,
                })
        }));
        lean.light_lanes.resize_with(nl, LightLanes::default);
        lean.ka_la.clear();
        lean.kd_ld.clear();
        for material in &scene.materials {
            for light in &scene.lights {
                lean.ka_la.push(material.ambient * light.ambient);
                lean.kd_ld.push(material.diffuse * light.diffuse);
            }
        }
        // The hits in batches of LANES, in sample order, so that the queries are pushed in the order
        // of the general path.
        let mut batch = HitBatch::default();
        for (k, (ray, &hit)) in ts.rays.iter().zip(&ts.hits).enumerate() {
            let Some(hit) = hit else { continue };
            lean.hit[k] = true;
            if FOG {
                lean.t[k] = (hit.t as f64 + scene.primary_offset(ray)) as f32;
            }
            batch.push(scene, k as u32, ray, &hit);
            if batch.n == LANES {
                self.shade_batch(&batch, lean, &mut ts.counts);
                batch.n = 0;
            }
        }
        if batch.n > 0 {
            self.shade_batch(&batch, lean, &mut ts.counts);
        }
        scene.occluders(&lean.queries, &mut ts.answers, &mut ts.occluders);
        // Each pixel: its samples' terms completed with the verdicts, summed in sample order. The
        // terms' sum is `Terms::total`: ((emission + ambient) + diffuse) + specular, where no lean
        // term has a specular part (each light's is +0, and so is their visibility-weighted sum).
        let fog = if FOG { scene.fog } else { None };
        let (f_miss, bg) = match fog {
            Some(fg) if fg.background => (0.0, fg.color),
            _ => (1.0, Vec3A::ZERO),
        };
        let miss = scene.image.background * f_miss + bg;
        let n = grid.n as usize;
        let inv = 1.0 / grid.n as f32;
        ts.rgba.resize(pixels.len(), [0.0; 4]);
        ts.layers.resize(pixels.len() * self.layout.channels, 0.0);
        for (p, rgba) in ts.rgba.iter_mut().enumerate() {
            let mut beauty = Vec3A::ZERO;
            let mut covered = 0u32;
            for k in p * n..(p + 1) * n {
                if !lean.hit[k] {
                    beauty += miss;
                    continue;
                }
                covered += 1;
                let mut diffuse = Vec3A::ZERO;
                let at = k * nl;
                for (d, &query) in lean.diffuse[at..at + nl]
                    .iter()
                    .zip(&lean.query[at..at + nl])
                {
                    let blocked = query != NO_QUERY && ts.answers[query as usize].is_some();
                    let vis = if blocked { 0.0 } else { 1.0 };
                    diffuse += *d * vis;
                }
                let total = lean.pre[k] + diffuse + Vec3A::ZERO;
                let t = if FOG { lean.t[k] } else { 0.0 };
                let f = fog.map_or(1.0, |fg| fg.factor(t));
                let fog_part = fog.map_or(Vec3A::ZERO, |fg| fg.color * (1.0 - f));
                beauty += total * f + fog_part;
            }
            *rgba = [
                beauty.x * inv,
                beauty.y * inv,
                beauty.z * inv,
                covered as f32 * inv,
            ];
        }
    }

    /// The lean path's shading of a batch of hits, in lanes: normals, then each point light at
    /// every lane ([`shade_lanes`]); then per hit, in order, its terms without the shadow rays'
    /// verdicts and its shadow queries pushed (other lights evaluated one hit at a time, as
    /// [`Frame::prepare`] does).
    pub(super) fn shade_batch(
        &self,
        batch: &HitBatch,
        lean: &mut LeanScratch,
        counts: &mut RayCounts,
    ) {
        let scene = self.scene;
        let nl = scene.lights.len();
        let mut normals = NormalLanes::default();
        self.wide.shade_lanes(
            &batch.lanes,
            scene.lighting.two_sided,
            &lean.point_lights,
            &mut normals,
            &mut lean.light_lanes,
        );
        for j in 0..batch.n {
            let m = batch.material[j] as usize;
            let material = &scene.materials[m];
            let k = batch.sample[j] as usize;
            // `shading::base_terms`, then each light's ambient term added in light order.
            let mut ambient = material.ambient * scene.lighting.global_ambient;
            for (i, light) in scene.lights.iter().enumerate() {
                let mut query = NO_QUERY;
                let (a, d) = match &lean.point_lights[i] {
                    Some(_) => {
                        let out = &lean.light_lanes[i];
                        // `eval_light64` without the specular lobe, from the lanes' values.
                        let (mut a, mut d) = (Vec3A::ZERO, Vec3A::ZERO);
                        if out.k[j] != 0.0 {
                            a = lean.ka_la[m * nl + i] * (out.k[j] as f32);
                            if out.n_dot_l64_positive[j] {
                                d = lean.kd_ld[m * nl + i] * out.diffuse_k[j];
                            }
                        }
                        if out.ask[j] {
                            counts.shadow += 1;
                            if out.has_ray[j] {
                                query = lean.queries.len() as u32;
                                lean.queries.push(ShadowQuery {
                                    ray: Ray {
                                        origin: lane3(&out.origin, j),
                                        dir: lane3(&out.dir, j),
                                    },
                                    t_max: out.t_max[j],
                                    exits_of: out.band[j].then_some(batch.object[j]),
                                });
                            }
                        }
                        (a, d)
                    }
                    None => {
                        // Other lights one hit at a time, as `Frame::prepare` does.
                        let p = lane3(&batch.lanes.p, j);
                        let n_shade = normals.n_shade(j);
                        let n_shade64 = n_shade.as_dvec3();
                        let sp = SurfacePoint {
                            p,
                            p64: p.as_dvec3(),
                            n_shade64,
                            p_error: lane3(&batch.lanes.p_error, j),
                            n_geom: normals.n_geom(j),
                            n_shade,
                            object: batch.object[j],
                            material: batch.material[j],
                            prim: Prim::Triangle {
                                index: batch.tri[j].0,
                                b: batch.tri[j].1,
                            },
                        };
                        // No specular lobe: the viewer direction is never read.
                        let e = eval_light64::<false>(
                            &scene.lighting,
                            light,
                            material,
                            p,
                            sp.p64,
                            n_shade64,
                            DVec3::ZERO,
                        );
                        let inc = e.incident;
                        // The test of `shadows::classify`: a shadow ray where the light reaches a
                        // point that does not face away from it (a NaN cosine asks too).
                        let n_dot_l = n_shade.dot(inc.l);
                        if self.features.shadows && light.shadows && e.reaches && !(n_dot_l <= 0.0)
                        {
                            counts.shadow += 1;
                            if let Some(q) = shadow_query(scene, &sp, light.position(), &inc) {
                                query = lean.queries.len() as u32;
                                lean.queries.push(q);
                            }
                        }
                        (e.terms.ambient, e.terms.diffuse)
                    }
                };
                ambient += a;
                lean.diffuse[k * nl + i] = d;
                lean.query[k * nl + i] = query;
            }
            lean.pre[k] = material.emission + ambient;
        }
    }
}
