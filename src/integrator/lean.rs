//! The lean path of [`Frame::pixels`]: a beauty-only render of triangles without specular lobes or
//! flat/Gouraud tables (both bench scenes are such renders). The same operations on the same values
//! as the general path in `mod.rs`, in lanes of hits ([`super::lanes`]), without what such a render
//! never reads (layers, the viewer direction, f64 primary rays, per-sample pending records).
//! tests/lean_path.rs holds it to the general path bit for bit.

use glam::{DVec3, Vec3A};

use super::frame::{Frame, RayCounts, TileScratch};
use super::hits::{HitBatch, hit_points};
use super::hits::{LeanLights, LeanScratch};
use super::lanes::{BatchTerms, LANES, LightLanes, fill3, lane3, set_lane3};
use crate::geometry::{Ray, SurfacePoint};
use crate::scene::ShadowQuery;
use crate::scene::{HitRows, RayBlock};
use crate::shading::eval_light64;
use crate::shadows::shadow_query;

/// No hit: the sample's primary ray missed.
const NO_HIT: u32 = u32::MAX;

impl Frame<'_> {
    /// [`Frame::pixels`] for a beauty-only render of triangles without specular lobes or
    /// flat/Gouraud tables, with fog (`FOG`) as the features say and the shadow rays `lights` asks
    /// for: the same operations on the same values as the general path, without what such a render
    /// never reads.
    pub(super) fn pixels_lean<const FOG: bool>(
        &self,
        lights: &LeanLights,
        pixels: &[(u32, u32)],
        ts: &mut TileScratch,
    ) {
        let scene = self.scene;
        let grid = &self.grid;
        let nl = scene.lights.len();
        ts.rays.clear();
        let eye = scene.camera.exact.eye.as_vec3a();
        let from_eye = scene.primary_rays_from_eye();
        // Taken for the call (the rest of the scratch is borrowed beside it), put back at the end.
        let mut dirs = std::mem::take(&mut ts.lean.dirs);
        for row in dirs.iter_mut() {
            row.clear();
        }
        let mut rows = std::mem::take(&mut ts.lean.rows);
        if from_eye {
            // Film positions and directions in lanes of samples, kept as rows that go into the
            // packets whole.
            self.wide.primary_rays(scene, grid, pixels, &mut dirs);
            let [x, y, z] = dirs.each_ref().map(|row| row.as_slice());
            scene.triangle_rows(eye, [x, y, z], &mut rows, &mut ts.occluders);
        } else {
            for &(x, y) in pixels {
                for s in 0..grid.n {
                    let (fx, fy) = grid.position(x, y, s);
                    ts.rays.push(scene.primary_ray(fx, fy));
                }
            }
            for ray in &ts.rays {
                for (row, d) in dirs.iter_mut().zip(ray.dir.to_array()) {
                    row.push(d);
                }
            }
            scene.triangle_hits(&ts.rays, &mut rows, &mut ts.occluders);
        }
        let ns = rows.tri.len();
        ts.counts.primary += ns as u64;
        let lean = &mut ts.lean;
        lean.list
            .compact(self.wide, &rows, &dirs, &mut lean.hit_of, NO_HIT);
        if FOG {
            // Primary ray `k`, from the rows or the list.
            let ray_of = |k: usize| {
                if from_eye {
                    Ray {
                        origin: eye,
                        dir: Vec3A::new(dirs[0][k], dirs[1][k], dirs[2][k]),
                    }
                } else {
                    ts.rays[k]
                }
            };
            lean.t.clear();
            lean.t.resize(ns, 0.0);
            for k in 0..ns {
                if rows.tri[k] != HitRows::MISS {
                    lean.t[k] = (rows.t[k] as f64 + scene.primary_offset(&ray_of(k))) as f32;
                }
            }
        }
        lean.todo.clear();
        // The hits in batches of LANES, in sample order.
        let mut batch = lean.batch.take().unwrap_or_default();
        for (nb, start) in (0..lean.list.n).step_by(LANES).enumerate() {
            lean.list.load(start, &mut batch);
            hit_points(scene, &mut batch);
            self.shade_batch(lights, &batch, nb, lean, &mut ts.counts);
        }
        lean.batch = Some(batch);
        // The shadow rays, each read from its batch's lanes.
        ts.answers.clear();
        ts.answers.resize(lean.lights.len() * LANES, None);
        let (batches, lights) = (&lean.batches, &lean.lights);
        let query = |q: usize| {
            let (l, j) = (q / LANES, q % LANES);
            let ll = &lights[l];
            ShadowQuery {
                ray: Ray {
                    origin: lane3(&ll.origin, j),
                    dir: lane3(&ll.dir, j),
                },
                t_max: ll.t_max[j],
                exits_of: ll.band[j].then(|| batches[l / nl].object[j]),
            }
        };
        let block = |l: usize| {
            let ll = &lights[l];
            RayBlock {
                origin: ll.origin.each_ref(),
                dir: ll.dir.each_ref(),
                t_max: &ll.t_max,
            }
        };
        scene.triangle_occluders(&lean.todo, block, query, &mut ts.answers, &mut ts.occluders);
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
                let h = lean.hit_of[k];
                if h == NO_HIT {
                    beauty += miss;
                    continue;
                }
                covered += 1;
                let (b, j) = (h as usize / LANES, h as usize % LANES);
                let mut diffuse = Vec3A::ZERO;
                for (i, ll) in lean.lights[b * nl..(b + 1) * nl].iter().enumerate() {
                    // Not asked or no ray: nothing blocks it (its answer stays `None`).
                    let blocked = ts.answers[(b * nl + i) * LANES + j].is_some();
                    let vis = if blocked { 0.0 } else { 1.0 };
                    diffuse += lane3(&ll.diffuse, j) * vis;
                }
                let total = lane3(&lean.batches[b].pre, j) + diffuse + Vec3A::ZERO;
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
        ts.lean.dirs = dirs;
        ts.lean.rows = rows;
    }

    /// The lean path's shading of batch `b` of the hits, in lanes: normals, then each point light
    /// at every lane ([`shade_lanes`]); then the terms without the shadow rays' verdicts (other
    /// lights evaluated one hit at a time, as [`Frame::prepare`] does) and the shadow rays to trace.
    pub(super) fn shade_batch(
        &self,
        consts: &LeanLights,
        batch: &HitBatch,
        b: usize,
        lean: &mut LeanScratch,
        counts: &mut RayCounts,
    ) {
        let scene = self.scene;
        let nl = scene.lights.len();
        if lean.batches.len() <= b {
            lean.batches.resize_with(b + 1, BatchTerms::default);
            lean.lights.resize_with((b + 1) * nl, LightLanes::default);
        }
        let LeanScratch {
            batches,
            lights,
            todo,
            normals,
            mat,
            ..
        } = lean;
        let terms = &mut batches[b];
        let out = &mut lights[b * nl..(b + 1) * nl];
        self.wide.shade_lanes(
            &batch.lanes,
            scene.lighting.two_sided,
            &consts.point_lights,
            normals,
            out,
        );
        terms.object = batch.object;
        // The materials' constants in lanes (`shading::base_terms`: emission, ka·Ga), and per light
        // ka·La and kd·Ld, broadcast where the batch has one material.
        let m0 = batch.material[0];
        let uniform = batch.material[..batch.n].iter().all(|&m| m == m0);
        let material_of = |j: usize| batch.material[j.min(batch.n - 1)] as usize;
        let ga = scene.lighting.global_ambient;
        if uniform {
            let m = &scene.materials[m0 as usize];
            fill3(&mut mat.emission, m.emission);
            fill3(&mut terms.pre, m.ambient * ga);
        } else {
            for j in 0..LANES {
                let m = &scene.materials[material_of(j)];
                set_lane3(&mut mat.emission, j, m.emission);
                set_lane3(&mut terms.pre, j, m.ambient * ga);
            }
        }
        // Each light's ambient term added to `pre` in light order, and its diffuse term.
        for (i, light) in scene.lights.iter().enumerate() {
            let ll = &mut out[i];
            if consts.point_lights[i].is_some() {
                if uniform {
                    let mi = m0 as usize * nl + i;
                    fill3(&mut mat.ka_la, consts.ka_la[mi]);
                    fill3(&mut mat.kd_ld, consts.kd_ld[mi]);
                } else {
                    for j in 0..LANES {
                        let mi = material_of(j) * nl + i;
                        set_lane3(&mut mat.ka_la, j, consts.ka_la[mi]);
                        set_lane3(&mut mat.kd_ld, j, consts.kd_ld[mi]);
                    }
                }
                self.wide.point_terms(mat, ll, &mut terms.pre);
                for j in 0..batch.n {
                    if ll.ask[j] {
                        counts.shadow += 1;
                        if ll.has_ray[j] {
                            todo.push(((b * nl + i) * LANES + j) as u32);
                        }
                    }
                }
                continue;
            }
            // Other lights one hit at a time, as `Frame::prepare` does.
            for j in 0..batch.n {
                let material = &scene.materials[batch.material[j] as usize];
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
                    prim: batch.prim(j),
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
                let pre = lane3(&terms.pre, j) + e.terms.ambient;
                set_lane3(&mut terms.pre, j, pre);
                set_lane3(&mut ll.diffuse, j, e.terms.diffuse);
                // The test of `shadows::classify`: a shadow ray where the light reaches a point
                // that does not face away from it (a NaN cosine asks too).
                let n_dot_l = n_shade.dot(inc.l);
                if self.features.shadows && light.shadows && e.reaches && !(n_dot_l <= 0.0) {
                    counts.shadow += 1;
                    if let Some(q) =
                        shadow_query(scene.terminator_fix(), &sp, light.position(), &inc)
                    {
                        set_lane3(&mut ll.origin, j, q.ray.origin);
                        set_lane3(&mut ll.dir, j, q.ray.dir);
                        ll.t_max[j] = q.t_max;
                        ll.band[j] = q.exits_of.is_some();
                        todo.push(((b * nl + i) * LANES + j) as u32);
                    }
                }
            }
        }
        // emission + ambient in that order (`Terms::total`), as NaNs' payloads depend on the order.
        for (pre, emission) in terms.pre.iter_mut().zip(&mat.emission) {
            for (p, e) in pre.iter_mut().zip(emission) {
                // (Not `+=`: that would add them the other way round.)
                #[allow(clippy::assign_op_pattern)]
                {
                    *p = e + *p;
                }
            }
        }
    }
}
