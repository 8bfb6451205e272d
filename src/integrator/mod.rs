//! The per-pixel path, written once: primary rays → closest hits → each light's unshadowed terms →
//! shadow rays → classes and visibility → the box-filtered pixel and its layers.
//!
//! [`Frame::pixels`] runs it for a list of pixels (the render loop's tiles); a single pixel
//! ([`Frame::inspect_pixel`], used by `explain`) and a single ray ([`shade_ray`], for tests) are
//! one-element slices of the same code. The path is compiled in variants that leave out the parts of
//! the model a render does not use ([`Features`]); every variant gives the same bits as the general
//! one.
//!
//! Sampling: `samples = n` places one sample in each cell of a `rows × cols = n` grid over the pixel
//! (`rows` the largest divisor of n not above √n; a prime n gives 1 × n strips), jittered within its
//! cell, and averages them (a box filter). With n = 1 the sample is the pixel centre. Sample
//! positions are in `sampling.rs`.
//!
//! A tile runs in passes so that its rays are traced together: the primary rays (as rows, in lanes
//! where they leave the eye: `primary_lanes.rs`) are traced ([`Scene::intersect`]); their hits are
//! shaded in batches of [`LANES`] up to their shadow rays (`Frame::shade_batch`: the surface points,
//! then each light's terms, in lanes for lights without a cone (`lanes.rs`), one hit at a time
//! through the term functions otherwise); the shadow rays of every light of the tile are traced
//! together ([`Scene::occluded`]); then each sample is finished with its verdicts and summed per
//! pixel (`Frame::finish`).

use glam::{DVec3, Vec3A};

use crate::aov::{Aov, HitIds, LayerSums, Layout};
use crate::geometry::{ExactRay, Prim, Ray, SurfacePoint};
use crate::integrator::variants::{
    F_ALL, F_FOG, F_LAYERS, F_SHADOWS, F_SPEC, F_VERTEX, Features, RenderPath, with_features,
};
use crate::integrator::vertex_shading::VertexShading;
use crate::material::ShadingMode;
use crate::scene::{Hits, Rays, Scene};
use crate::shading::{self, LightTerms, Terms, eval_light64};
use crate::shadows::{self, ILLUSTRATION_COLOURS, Illustrate, shadow_query};

mod frame;
mod hits;
mod lanes;
mod primary_lanes;
mod sampling;
pub mod variants;
pub mod vertex_shading;

pub use frame::{Frame, LightSample, RayCounts, SampleHit, TileScratch};
use hits::{BatchScratch, HitBatch, PointLights, hit_points};
use lanes::{BatchTerms, LANES, LightLanes, Wide, apply_spot, fill3, lane3, set_lane3};
pub use sampling::SampleGrid;

/// No hit: the sample's primary ray missed.
const NO_HIT: u32 = u32::MAX;

impl<'a> Frame<'a> {
    /// Prepares a render with the scene's layers and `extra_aovs`, and `illustrate`: evaluates flat
    /// faces and Gouraud vertices, lays out the layers, and picks the variant of the per-pixel code
    /// (the general one when `PHONGRT_GENERAL_PATH` is set).
    pub fn new(scene: &'a Scene, extra_aovs: &[Aov], illustrate: Option<Illustrate>) -> Frame<'a> {
        Frame::with_path(scene, extra_aovs, illustrate, RenderPath::from_env())
    }

    /// [`Frame::new`] with the per-pixel code chosen by `path`.
    pub fn with_path(
        scene: &'a Scene,
        extra_aovs: &[Aov],
        illustrate: Option<Illustrate>,
        path: RenderPath,
    ) -> Frame<'a> {
        let mut aovs = scene.image.aovs.clone();
        aovs.extend_from_slice(extra_aovs);
        aovs.sort();
        aovs.dedup();
        let vertex = VertexShading::build(scene);
        let layout = Layout::new(&aovs);
        let features = match path {
            RenderPath::General => Features::ALL,
            RenderPath::Specialised => Features::of(scene, &layout, illustrate, &vertex),
        };
        Frame {
            scene,
            grid: SampleGrid::new(scene.image.samples),
            vertex,
            layout,
            illustrate,
            features,
            points: PointLights::new(scene, features.shadows),
            lanes: path == RenderPath::Specialised,
            wide: Wide::for_kernel(scene.kernel()),
        }
    }

    /// The instruction sets the lanes can be compiled for on this CPU, narrowest first: `base` (the
    /// target's baseline), `avx2`, `avx512`.
    pub fn lane_sets() -> Vec<&'static str> {
        Wide::available().into_iter().map(Wide::name).collect()
    }

    /// Runs the lanes on the instruction set `name` (one of [`Frame::lane_sets`]); false, changing
    /// nothing, for any other name. Every choice gives the same bits.
    pub fn set_lanes(&mut self, name: &str) -> bool {
        match Wide::available().into_iter().find(|w| w.name() == name) {
            Some(w) => {
                self.wide = w;
                true
            }
            None => false,
        }
    }

    /// The pixels `pixels` (x, y), in order, into `ts.rgba()` and `ts.layers()`. Their primary rays
    /// are traced together ([`Scene::intersect`]) and shaded in batches, then their shadow rays are
    /// traced together ([`Scene::occluded`]), then the samples are finished and summed per pixel in
    /// sample order.
    pub fn pixels(&self, pixels: &[(u32, u32)], ts: &mut TileScratch) {
        let ignore = &mut |_: Option<&SampleHit>, _: &[LightSample]| {};
        with_features!(self.features.bits(), F => self.pixels_with::<F>(pixels, ts, false, ignore))
    }

    /// Pixel (x, y) through the general path (every part of the model evaluated), calling
    /// `observe(hit, lights)` for each of its samples in order (`None` for a miss; the per-light
    /// results are filled only on a hit). Returns the pixel as [`Frame::pixels`] writes it.
    pub fn inspect_pixel(
        &self,
        (x, y): (u32, u32),
        mut observe: impl FnMut(Option<&SampleHit>, &[LightSample]),
    ) -> [f32; 4] {
        let mut ts = TileScratch::new(self.scene.lights.len());
        self.pixels_with::<F_ALL>(&[(x, y)], &mut ts, true, &mut observe);
        ts.rgba[0]
    }

    /// [`Frame::pixels`] in variant `F`; `observing`: `observe` reads the per-light samples.
    #[inline(always)]
    fn pixels_with<const F: u8>(
        &self,
        pixels: &[(u32, u32)],
        ts: &mut TileScratch,
        observing: bool,
        observe: &mut impl FnMut(Option<&SampleHit>, &[LightSample]),
    ) {
        let scene = self.scene;
        let grid = &self.grid;
        let n = grid.n as usize;
        // 1. The primary rays in sample order: in lanes where they all leave the eye.
        let rays = &mut ts.primary;
        if scene.primary_rays_from_eye() {
            self.wide.primary_rays(scene, grid, pixels, rays.dir_rows());
            rays.rows_from(scene.camera.exact.eye.as_vec3a(), f32::INFINITY);
        } else {
            rays.resize(pixels.len() * n);
            for (p, &(x, y)) in pixels.iter().enumerate() {
                for s in 0..grid.n {
                    let (fx, fy) = grid.position(x, y, s);
                    let ray = scene.primary_ray(fx, fy);
                    rays.set(p * n + s as usize, &ray, f32::INFINITY, None);
                }
            }
        }
        // The f64 ray of sample `k`, for what needs it (spheres, planes, a local viewer).
        let exact = |k: usize| {
            let (x, y) = pixels[k / n];
            let (fx, fy) = grid.position(x, y, (k % n) as u32);
            scene.primary_ray_exact(fx, fy).1
        };
        // 2. Hits, shading, shadow rays.
        self.trace::<F>(ts, &exact);
        // 3. Each pixel: its samples finished and summed in sample order.
        let nch = self.layout.channels;
        ts.rgba.resize(pixels.len(), [0.0; 4]);
        ts.layers.resize(pixels.len() * nch, 0.0);
        let TileScratch {
            rgba,
            layers,
            lights,
            sums,
            batch,
            hits,
            answers,
            ..
        } = ts;
        // Who reads the per-light samples: the per-light layers, the illustration, `observe`.
        let per_light = self.layout.per_light || self.illustrate.is_some() || observing;
        let mut k = 0;
        for (p, rgba) in rgba[..pixels.len()].iter_mut().enumerate() {
            let out = &mut layers[p * nch..(p + 1) * nch];
            *rgba = self.accumulate_pixel::<F>(grid.n, lights, sums, out, |lights| {
                let hit = self.finish::<F>(k, per_light, batch, hits, answers, lights);
                k += 1;
                observe(hit.as_ref(), lights);
                hit
            });
        }
    }

    /// The rays in `ts.primary` (`exact(k)` the f64 ray of ray `k`): closest hits, the hits shaded
    /// in batches up to their shadow rays, and the shadow rays answered.
    #[inline(always)]
    fn trace<const F: u8>(&self, ts: &mut TileScratch, exact: &impl Fn(usize) -> ExactRay) {
        let scene = self.scene;
        let nl = scene.lights.len();
        let TileScratch {
            counts,
            primary,
            hits,
            shadow,
            answers,
            occluders,
            batch: bs,
            ..
        } = ts;
        scene.intersect(primary, hits, occluders);
        counts.primary += primary.len() as u64;
        bs.list
            .compact(self.wide, &hits.rows, &primary.dir, &mut bs.hit_of, NO_HIT);
        let batches = bs.list.n.div_ceil(LANES);
        if bs.batches.len() < batches {
            bs.batches.resize_with(batches, BatchTerms::default);
            bs.lights.resize_with(batches * nl, LightLanes::default);
        }
        shadow.resize(batches * nl * LANES);
        bs.todo.clear();
        let mut batch = bs.batch.take().unwrap_or_default();
        for b in 0..batches {
            bs.list.load(b * LANES, &mut batch);
            self.shade_batch::<F>(&mut batch, b, bs, hits, primary, shadow, counts, exact);
        }
        bs.batch = Some(batch);
        answers.clear();
        answers.resize(batches * nl * LANES, None);
        scene.occluded(shadow, &bs.todo, answers, occluders);
    }

    /// Batch `b` of a tile's hits, shaded up to its shadow rays: the surface points and their
    /// normals, the material's own terms, then each light's unshadowed terms, what decides its
    /// class and its shadow ray, into `bs.batches[b]` and `bs.lights[b · lights + light]`; the
    /// shadow rays to trace are named in `bs.todo`. Lights without a cone at batches of triangles
    /// without flat/Gouraud tables are lit in lanes (their specular lobes one hit at a time); every
    /// other light one hit at a time through the term functions. Without `F_SPEC` no specular lobe, without `F_VERTEX` no
    /// flat/Gouraud table lookup, without `F_SHADOWS` no shadow rays, without `F_LAYERS` no points,
    /// normals and viewer directions kept.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn shade_batch<const F: u8>(
        &self,
        batch: &mut HitBatch,
        b: usize,
        bs: &mut BatchScratch,
        hits: &Hits,
        primary: &Rays,
        shadow: &mut Rays,
        counts: &mut RayCounts,
        exact: &impl Fn(usize) -> ExactRay,
    ) {
        let spec_on = F & F_SPEC != 0;
        let vertex_on = F & F_VERTEX != 0;
        let shadows_on = F & F_SHADOWS != 0;
        let layers_on = F & F_LAYERS != 0;
        let scene = self.scene;
        let lighting = &scene.lighting;
        let nl = scene.lights.len();
        // 1. The surface points: triangles' from their barycentrics; spheres' and planes' where the
        //    f64 ray meets them (the f32 ray's rounding would otherwise shift a sharp highlight or
        //    a silhouette's shading).
        hit_points(scene, batch);
        batch.others.clear();
        if !scene.triangles_only() {
            for j in 0..batch.n {
                if batch.tri[j] != Hits::OTHER {
                    continue;
                }
                let k = batch.ray[j] as usize;
                let hit = hits.get(k).expect("a sphere or plane hit");
                let mut sp = scene.surface(&primary.ray(k), &hit);
                scene.refine_surface(&mut sp, &exact(k));
                set_lane3(&mut batch.lanes.p, j, sp.p);
                set_lane3(&mut batch.lanes.p_error, j, sp.p_error);
                batch.object[j] = sp.object;
                batch.material[j] = sp.material;
                batch.others.push((j, sp));
            }
        }
        // The distance from the eye for the fog and the depth layer (f64): the refined point's for
        // spheres and planes, else `t` plus the primary ray's offset from the eye.
        if F & (F_FOG | F_LAYERS) != 0 {
            for j in 0..batch.n {
                let k = batch.ray[j] as usize;
                let ray = primary.ray(k);
                bs.batches[b].t[j] = match batch.others.iter().find(|o| o.0 == j) {
                    Some((_, sp)) => scene.hit_distance(sp, hits.rows.t[k], &ray),
                    None => hits.rows.t[k] as f64 + scene.primary_offset(&ray),
                };
            }
        }
        let BatchScratch {
            batches,
            lights,
            todo,
            normals,
            mat,
            surfaces,
            ..
        } = bs;
        // 2. Two-sided lighting: both normals toward the viewer (the geometric normal decides).
        self.wide
            .normal_lanes(&batch.lanes, lighting.two_sided, normals);
        for (j, sp) in batch.others.iter_mut() {
            let back = lighting.two_sided && sp.n_geom.dot(lane3(&batch.lanes.ray_dir, *j)) > 0.0;
            if back {
                sp.n_geom = -sp.n_geom;
                sp.n_shade = -sp.n_shade;
                sp.n_shade64 = -sp.n_shade64;
            }
            normals.back[*j] = back;
            set_lane3(&mut normals.n_shade, *j, sp.n_shade);
            set_lane3(&mut normals.n_geom, *j, sp.n_geom);
        }
        let terms = &mut batches[b];
        let out = &mut lights[b * nl..(b + 1) * nl];
        terms.object = batch.object;
        terms.material = batch.material;
        // 3. The material's own terms, broadcast where the batch has one material (nearly always).
        let m0 = batch.material[0];
        let uniform = batch.material[..batch.n].iter().all(|&m| m == m0);
        let material_of = |j: usize| batch.material[j.min(batch.n - 1)] as usize;
        if uniform {
            let t = shading::base_terms(lighting, &scene.materials[m0 as usize]);
            fill3(&mut terms.emission, t.emission);
            fill3(&mut terms.ambient, t.ambient);
        } else {
            for j in 0..LANES {
                let t = shading::base_terms(lighting, &scene.materials[material_of(j)]);
                set_lane3(&mut terms.emission, j, t.emission);
                set_lane3(&mut terms.ambient, j, t.ambient);
            }
        }
        // 4. Viewer direction: the primary ray reversed, or OpenGL's infinite viewer (f64 for the
        //    equation, from the f64 ray: -ray.dir's rounding would shift a sharp highlight).
        let mut v64 = [DVec3::ZERO; LANES];
        if spec_on || (layers_on && self.illustrate.is_some()) {
            for (j, v64) in v64[..batch.n].iter_mut().enumerate() {
                let k = batch.ray[j] as usize;
                let toward_eye = || (-lane3(&batch.lanes.ray_dir, j), -exact(k).1);
                let (v, v_exact) = shading::viewer(lighting, &scene.camera, toward_eye);
                *v64 = v_exact;
                set_lane3(&mut terms.v, j, v);
            }
        }
        if layers_on {
            terms.p = batch.lanes.p;
            terms.n_shade = normals.n_shade;
            for j in 0..batch.n {
                terms.primitive[j] = match batch.tri[j] {
                    Hits::OTHER => -1,
                    index => scene.primitive_in_mesh(&Prim::Triangle { index, b: [0.0; 3] }),
                };
            }
        }
        // 5. Where the light terms come from: the flat/Gouraud tables, or the equation right here.
        let cached = |j: usize| match batch.tri[j] {
            index if vertex_on && index != Hits::OTHER && self.vertex.covers(index) => {
                Some((index, [batch.b[0][j], batch.b[1][j], batch.b[2][j]]))
            }
            _ => None,
        };
        // The normal the shading method lights this point with decides "self".
        let n_class = |j: usize| match cached(j) {
            Some((index, _))
                if scene.object_shading[batch.object[j] as usize] == ShadingMode::Flat =>
            {
                let n = scene.triangle(index).n_face;
                if normals.back[j] { -n } else { n }
            }
            _ => normals.n_shade(j),
        };
        if layers_on {
            // The `normal` layer holds the normal the point was lit with.
            for j in 0..batch.n {
                set_lane3(&mut terms.n, j, n_class(j));
            }
        }
        let any_cached = vertex_on && (0..batch.n).any(|j| cached(j).is_some());
        let any_specular =
            spec_on && (0..batch.n).any(|j| scene.materials[material_of(j)].has_specular());
        let in_lanes = self.lanes && batch.others.is_empty() && !any_cached;
        // The surface points one hit at a time, for the lights not lit in lanes.
        surfaces.clear();
        if !in_lanes || self.points.point_lights.iter().any(Option::is_none) {
            surfaces.extend(
                (0..batch.n).map(|j| match batch.others.iter().find(|o| o.0 == j) {
                    Some((_, sp)) => *sp,
                    None => {
                        let (p, n_shade) = (lane3(&batch.lanes.p, j), normals.n_shade(j));
                        SurfacePoint {
                            p,
                            p64: p.as_dvec3(),
                            n_shade64: n_shade.as_dvec3(),
                            p_error: lane3(&batch.lanes.p_error, j),
                            n_geom: normals.n_geom(j),
                            n_shade,
                            object: batch.object[j],
                            material: batch.material[j],
                            prim: batch.prim(j),
                        }
                    }
                }),
            );
        }
        for (i, light) in scene.lights.iter().enumerate() {
            let ll = &mut out[i];
            let name = (b * nl + i) * LANES;
            match &self.points.point_lights[i] {
                Some(pl) if in_lanes => {
                    // 6. This light at every lane: its terms, class inputs and shadow rays.
                    let consts = &self.points;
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
                    let rays = shadow.block_mut(name / LANES);
                    self.wide
                        .point_light_lanes(&batch.lanes, normals, pl, &batch.object, ll, rays);
                    if pl.cone {
                        let (exponent, l64) = (light.spot_exponent(), ll.l64);
                        apply_spot(pl, ll, batch.n, |j| {
                            let l = DVec3::new(l64[0][j], l64[1][j], l64[2][j]);
                            light.spot64(exponent, l)
                        });
                    }
                    self.wide.point_terms(mat, ll, &mut terms.ambient);
                    // The specular lobe one hit at a time (a power and three f64 normalisations).
                    ll.specular_on = any_specular;
                    if any_specular {
                        for j in 0..batch.n {
                            let m = &scene.materials[batch.material[j] as usize];
                            let (k, cos) = (ll.k[j], ll.n_dot_l64[j]);
                            let s = if k != 0.0 && cos > 0.0 && m.has_specular() {
                                let l = DVec3::new(ll.l64[0][j], ll.l64[1][j], ll.l64[2][j]);
                                let n = normals.n_shade(j).as_dvec3();
                                shading::specular_term(lighting, light, m, n, l, v64[j], cos, k)
                            } else {
                                Vec3A::ZERO
                            };
                            set_lane3(&mut ll.specular, j, s);
                        }
                    }
                    for j in 0..batch.n {
                        counts.shadow += ll.ask[j] as u64;
                        ll.has_ray[j] &= ll.ask[j];
                        if ll.has_ray[j] {
                            todo.push((name + j) as u32);
                        }
                    }
                }
                _ => {
                    ll.specular_on = spec_on;
                    for (j, sp) in surfaces.iter().enumerate() {
                        // 6. This light's unshadowed terms and what reaches the point.
                        let material = &scene.materials[sp.material as usize];
                        let (lt, inc, reaches) = match cached(j) {
                            Some((index, bary)) => {
                                let inc = light.illuminate64(sp.p64).to_f32();
                                let side = normals.back[j] as usize;
                                let lt = self.vertex.terms(index, bary, side, i);
                                (lt, inc, light.reaches((inc.spot * inc.attenuation) as f64))
                            }
                            None => {
                                let (p64, n64, v) = (sp.p64, sp.n_shade64, v64[j]);
                                let e = if spec_on {
                                    eval_light64::<true>(lighting, light, material, p64, n64, v)
                                } else {
                                    eval_light64::<false>(lighting, light, material, p64, n64, v)
                                };
                                (e.terms, e.incident, e.reaches)
                            }
                        };
                        // 7. A shadow ray only where light can arrive (the test `finish` repeats
                        //    with its verdict).
                        let n_dot_l = n_class(j).dot(inc.l);
                        let (mut asked, mut traced) = (false, false);
                        shadows::classify(reaches, n_dot_l, || {
                            if !shadows_on || !light.shadows {
                                return false;
                            }
                            asked = true;
                            let position = light.position64();
                            if let Some(q) =
                                shadow_query(scene.terminator_fix(), sp, position, &inc)
                            {
                                shadow.set(name + j, &q.ray, q.t_max, q.exits_of);
                                todo.push((name + j) as u32);
                                traced = true;
                            }
                            false
                        });
                        counts.shadow += asked as u64;
                        (ll.reaches[j], ll.n_dot_l[j]) = (reaches, n_dot_l);
                        (ll.ask[j], ll.has_ray[j]) = (asked, traced);
                        set_lane3(&mut ll.ambient, j, lt.ambient);
                        set_lane3(&mut ll.diffuse, j, lt.diffuse);
                        set_lane3(&mut ll.specular, j, lt.specular);
                        // The ambient term is never shadowed: added here, in light order.
                        let ambient = shading::saturate(lane3(&terms.ambient, j) + lt.ambient);
                        set_lane3(&mut terms.ambient, j, ambient);
                    }
                }
            }
        }
    }

    /// Sample `k` of the tile finished: classes, visibility and the sum of the lights' terms (in
    /// light order), with `answers` the blockers of the shadow rays; `None` on a miss. Per-light
    /// samples in `lights` only with `F_LAYERS` and `per_light`.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn finish<const F: u8>(
        &self,
        k: usize,
        per_light: bool,
        bs: &BatchScratch,
        hits: &Hits,
        answers: &[Option<u32>],
        lights: &mut [LightSample],
    ) -> Option<SampleHit> {
        let spec_on = F & F_SPEC != 0;
        let layers_on = F & F_LAYERS != 0;
        let scene = self.scene;
        let nl = scene.lights.len();
        let h = bs.hit_of[k];
        if h == NO_HIT {
            return None;
        }
        let (b, j) = (h as usize / LANES, h as usize % LANES);
        let bt = &bs.batches[b];
        let mut terms = Terms {
            emission: lane3(&bt.emission, j),
            ambient: lane3(&bt.ambient, j),
            diffuse: Vec3A::ZERO,
            specular: Vec3A::ZERO,
        };
        // GL_MODULATE: the base-colour texel multiplies the ambient and diffuse terms (they are
        // linear in ka and kd), the emission texel the emission; specular is left alone (GL's
        // separate specular colour). Only scenes with a texture take this branch.
        let texel = match scene.has_textures() {
            true => self.texel_at(k, hits),
            false => None,
        };
        if let Some((base, emission)) = texel {
            terms.emission *= emission;
            terms.ambient *= base;
        }
        for (i, ll) in bs.lights[b * nl..(b + 1) * nl].iter().enumerate() {
            // A blocker is found only for a traced ray, which `classify` would have asked for.
            let occluder = answers[(b * nl + i) * LANES + j];
            let mut lt = LightTerms {
                ambient: lane3(&ll.ambient, j),
                diffuse: lane3(&ll.diffuse, j),
                specular: if spec_on && ll.specular_on {
                    lane3(&ll.specular, j)
                } else {
                    Vec3A::ZERO
                },
            };
            if let Some((base, _)) = texel {
                lt.ambient *= base;
                lt.diffuse *= base;
            }
            // 8. Add the light's share: ambient always (added while shading), diffuse and specular
            //    where visible.
            let vis = if occluder.is_some() { 0.0 } else { 1.0 };
            // (`Terms::add_light`'s saturated sums; the ambient one is summed while shading.)
            terms.diffuse = shading::saturate(terms.diffuse + lt.diffuse * vis);
            if spec_on {
                terms.specular = shading::saturate(terms.specular + lt.specular * vis);
            }
            if layers_on && per_light {
                let class = shadows::classify(ll.reaches[j], ll.n_dot_l[j], || occluder.is_some());
                lights[i] = LightSample {
                    contribution: lt.with_visibility(vis),
                    unshadowed: lt.with_visibility(1.0),
                    class,
                    occluder,
                    terms: LightTerms {
                        ambient: lt.ambient,
                        diffuse: lt.diffuse * vis,
                        specular: lt.specular * vis,
                    },
                    n_dot_l: ll.n_dot_l[j],
                };
            }
        }
        // The distance from the eye (`Scene::hit_distance`, written while shading).
        let t = if F & (F_FOG | F_LAYERS) != 0 {
            bt.t[j]
        } else {
            0.0
        };
        let lane = |v: &lanes::Lanes3| if layers_on { lane3(v, j) } else { Vec3A::ZERO };
        Some(SampleHit {
            terms,
            t,
            p: lane(&bt.p),
            n: lane(&bt.n),
            n_shade: lane(&bt.n_shade),
            // (Computed only where the specular lobe or the illustration reads it.)
            v: if spec_on || self.illustrate.is_some() {
                lane(&bt.v)
            } else {
                Vec3A::ZERO
            },
            object: bt.object[j],
            primitive: if layers_on { bt.primitive[j] } else { -1 },
            material: bt.material[j],
        })
    }

    /// The texel factors ([`Scene::texel_factors`]) at sample `k`'s hit, for triangles.
    #[cold]
    fn texel_at(&self, k: usize, hits: &Hits) -> Option<(Vec3A, Vec3A)> {
        let rows = &hits.rows;
        match rows.tri[k] {
            crate::scene::HitRows::MISS | Hits::OTHER => None,
            index => {
                let b = [rows.b[0][k], rows.b[1][k], rows.b[2][k]];
                self.scene.texel_factors(index, b)
            }
        }
    }

    /// One pixel from its `n` samples, `sample(lights)` shading the next one: the box-filtered
    /// average, coverage in alpha, and the requested layers written into `out`.
    #[inline(always)]
    fn accumulate_pixel<const F: u8>(
        &self,
        n: u32,
        lights: &mut [LightSample],
        sums: &mut LayerSums,
        out: &mut [f32],
        mut sample: impl FnMut(&mut [LightSample]) -> Option<SampleHit>,
    ) -> [f32; 4] {
        let fog_on = F & F_FOG != 0;
        let layers_on = F & F_LAYERS != 0;
        let scene = self.scene;
        let fog = if fog_on { scene.fog } else { None };
        let layers = layers_on && !self.layout.aovs.is_empty();
        let illustrate = if layers_on { self.illustrate } else { None };
        let mut beauty = Vec3A::ZERO;
        let mut covered = 0u32;
        if layers {
            sums.clear();
        }
        for _ in 0..n {
            let Some(hit) = sample(lights) else {
                // A miss: the background, fogged as at infinite distance when asked.
                let (f, bg) = match fog {
                    Some(fg) if fg.background => (0.0, fg.color),
                    _ => (1.0, Vec3A::ZERO),
                };
                let c = scene.image.background * f + bg;
                if illustrate.is_none() {
                    beauty += c;
                }
                if layers {
                    sums.add_miss(scene.image.background * f, bg);
                }
                continue;
            };
            covered += 1;
            // Fog by the distance along the primary ray (f64, blended and rounded once).
            let f64_ = fog.map_or(1.0, |fg| fg.factor(hit.t));
            let f = f64_ as f32;
            let fog_part = fog.map_or(Vec3A::ZERO, |fg| fg.share(f64_));
            match illustrate {
                None => {
                    let c = match fog {
                        None => hit.terms.total(),
                        Some(fg) => fg.blend(hit.terms.total().as_dvec3(), f64_),
                    };
                    beauty = shading::saturate(beauty + c);
                }
                Some(ill) => {
                    let class = ill.class_at(lights.len(), |i| lights[i].class);
                    let shade = 0.55 + 0.45 * hit.n_shade.dot(hit.v).abs();
                    beauty += Vec3A::from(ILLUSTRATION_COLOURS[class as usize]) * shade;
                }
            }
            if !layers {
                continue;
            }
            let ids = HitIds {
                object: hit.object,
                primitive: hit.primitive,
                material: hit.material,
            };
            sums.add_hit(&hit.terms, f, fog_part, hit.t as f32, hit.p, hit.n, ids);
            if self.layout.per_light {
                for (i, ls) in lights.iter().enumerate() {
                    let parts = [ls.contribution, ls.unshadowed, ls.terms.ambient].map(|c| c * f);
                    sums.add_light(i, ls.class, parts, ls.occluder);
                }
            }
        }
        let inv = 1.0 / n as f32;
        if layers {
            sums.write(&self.layout, out, inv, covered, scene.origin);
        }
        [
            beauty.x * inv,
            beauty.y * inv,
            beauty.z * inv,
            covered as f32 * inv,
        ]
    }
}

/// The unfogged terms of the first surface along `ray`, or `None` on a miss: the per-pixel path on
/// a one-ray slice (for tests; it prepares a [`Frame`] per call).
pub fn shade_ray(scene: &Scene, ray: &Ray, counts: &mut RayCounts) -> Option<Terms> {
    let frame = Frame::new(scene, &[], None);
    let mut ts = TileScratch::new(scene.lights.len());
    ts.primary.push(ray, f32::INFINITY, None);
    let exact = |_: usize| (ray.origin.as_dvec3(), ray.dir.as_dvec3());
    frame.trace::<F_ALL>(&mut ts, &exact);
    counts.primary += ts.counts.primary;
    counts.shadow += ts.counts.shadow;
    let TileScratch {
        batch,
        hits,
        answers,
        lights,
        ..
    } = &mut ts;
    let hit = frame.finish::<F_ALL>(0, true, batch, hits, answers, lights);
    hit.map(|h| h.terms)
}
