//! The lean path of [`Frame::pixels`]: a beauty-only render of triangles without specular lobes or
//! flat/Gouraud tables (both bench scenes are such renders). The same operations on the same values
//! as the general path in `mod.rs`, in lanes of hits ([`super::lanes`]), without what such a render
//! never reads (layers, the viewer direction, f64 primary rays, per-sample pending records).
//! tests/lean_path.rs holds it to the general path bit for bit.

use glam::{DVec3, Vec3A};

use super::lanes::{HitBatch, LANES, LightLanes, NormalLanes, PointLight, lane3};
use super::{Frame, NO_QUERY, RayCounts, TileScratch};
use crate::geometry::{Prim, Ray, SurfacePoint};
use crate::scene::ShadowQuery;
use crate::shading::{self, LightTerms, Terms, eval_light64};
use crate::shadows::shadow_query;

/// One primary sample on the lean path ([`Frame::pixels_lean`]).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct LeanSample {
    /// The material's own terms; the lights' are added once their shadow rays are answered.
    pub(super) terms: Terms,
    /// The distance from the eye (only computed with fog).
    pub(super) t: f32,
    pub(super) hit: bool,
}

/// One light at a [`LeanSample`] that hit: its unshadowed terms and its shadow query.
#[derive(Clone, Copy, Debug)]
pub(super) struct LeanLight {
    pub(super) lt: LightTerms,
    /// Index of its shadow ray in the queries, or [`NO_QUERY`] (then nothing can block it).
    pub(super) query: u32,
}

/// The lean path's buffers, reused from tile to tile.
#[derive(Default)]
pub(super) struct LeanScratch {
    pub(super) samples: Vec<LeanSample>,
    /// Per hit sample, one per light, in light order.
    pub(super) lights: Vec<LeanLight>,
    pub(super) queries: Vec<ShadowQuery>,
    /// Per light: its constants where it is a point source (lit in lanes), else `None`.
    pub(super) point_lights: Vec<Option<PointLight>>,
    /// Per light: the current batch's results where it is a point source.
    pub(super) light_lanes: Vec<LightLanes>,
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
            // Film positions and directions in lanes of samples.
            self.wide.primary_rays(scene, grid, pixels, &mut ts.rays);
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
        lean.samples.clear();
        lean.lights.clear();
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
        // The hits in batches of LANES, in sample order, so that lights and queries are pushed in
        // the order of the general path.
        let mut batch = HitBatch::default();
        for (k, (ray, &hit)) in ts.rays.iter().zip(&ts.hits).enumerate() {
            let Some(hit) = hit else {
                lean.samples.push(LeanSample::default());
                continue;
            };
            let t = if FOG {
                (hit.t as f64 + scene.primary_offset(ray)) as f32
            } else {
                0.0
            };
            lean.samples.push(LeanSample {
                terms: Terms::default(),
                t,
                hit: true,
            });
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
        // Each pixel: its samples' terms completed with the verdicts, summed in sample order.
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
        let mut at = 0;
        for (rgba, samples) in ts.rgba.iter_mut().zip(lean.samples.chunks_exact(n)) {
            let mut beauty = Vec3A::ZERO;
            let mut covered = 0u32;
            for sample in samples {
                if !sample.hit {
                    beauty += miss;
                    continue;
                }
                covered += 1;
                let mut terms = sample.terms;
                for ll in &lean.lights[at..at + nl] {
                    let blocked = ll.query != NO_QUERY && ts.answers[ll.query as usize].is_some();
                    let vis = if blocked { 0.0 } else { 1.0 };
                    terms.ambient += ll.lt.ambient;
                    terms.diffuse += ll.lt.diffuse * vis;
                    terms.specular += ll.lt.specular * vis;
                }
                at += nl;
                let f = fog.map_or(1.0, |fg| fg.factor(sample.t));
                let fog_part = fog.map_or(Vec3A::ZERO, |fg| fg.color * (1.0 - f));
                beauty += terms.total() * f + fog_part;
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
    /// every lane ([`shade_lanes`]); then per hit, in order, the material's terms into its sample,
    /// each light's terms and shadow query pushed (other lights evaluated one hit at a time, as
    /// [`Frame::prepare`] does).
    pub(super) fn shade_batch(
        &self,
        batch: &HitBatch,
        lean: &mut LeanScratch,
        counts: &mut RayCounts,
    ) {
        let scene = self.scene;
        let mut normals = NormalLanes::default();
        self.wide.shade_lanes(
            &batch.lanes,
            scene.lighting.two_sided,
            &lean.point_lights,
            &mut normals,
            &mut lean.light_lanes,
        );
        for j in 0..batch.n {
            let material = &scene.materials[batch.material[j] as usize];
            let k = batch.sample[j] as usize;
            lean.samples[k].terms = shading::base_terms(&scene.lighting, material);
            let n_shade = normals.n_shade(j);
            let n_geom = normals.n_geom(j);
            for (i, light) in scene.lights.iter().enumerate() {
                let mut query = NO_QUERY;
                let lt = match &lean.point_lights[i] {
                    Some(_) => {
                        let out = &lean.light_lanes[i];
                        // `eval_light64` without the specular lobe, from the lanes' values.
                        let mut lt = LightTerms::default();
                        if out.k[j] != 0.0 {
                            lt.ambient = material.ambient * light.ambient * (out.k[j] as f32);
                            if out.n_dot_l64_positive[j] {
                                lt.diffuse = material.diffuse * light.diffuse * out.diffuse_k[j];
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
                        lt
                    }
                    None => {
                        // Other lights one hit at a time, as `Frame::prepare` does.
                        let p = lane3(&batch.lanes.p, j);
                        let n_shade64 = n_shade.as_dvec3();
                        let sp = SurfacePoint {
                            p,
                            p64: p.as_dvec3(),
                            n_shade64,
                            p_error: lane3(&batch.lanes.p_error, j),
                            n_geom,
                            n_shade,
                            object: batch.object[j],
                            material: batch.material[j],
                            prim: Prim::Triangle {
                                index: batch.tri[j].0,
                                b: batch.tri[j].1,
                            },
                        };
                        let (lighting, p64) = (&scene.lighting, sp.p64);
                        // No specular lobe: the viewer direction is never read.
                        let e = eval_light64::<false>(
                            lighting,
                            light,
                            material,
                            p,
                            p64,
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
                        e.terms
                    }
                };
                lean.lights.push(LeanLight { lt, query });
            }
        }
    }
}
