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
//! cell, and averages them (a box filter). With n = 1 the sample is the pixel centre.
//!
//! A sample runs in two halves so that a tile's rays are traced together: [`Frame::prepare`] shades
//! a hit up to its shadow rays, [`Frame::finish`] completes it once they are answered.
//!
//! Beauty-only renders of Phong-shaded triangles without specular lobes take the lean path
//! (`lean.rs`, its lanes in `lanes.rs`): the same operations in SIMD lanes of hits, holding the
//! same bits (tests/lean_path.rs). Sample positions are in `sampling.rs`.

use glam::Vec3A;
use smallvec::SmallVec;

use crate::aov::{Aov, HitIds, LayerSums, Layout};
use crate::geometry::Ray;
use crate::geometry::{ExactRay, Hit, Prim};
use crate::integrator::variants::{
    F_ALL, F_FOG, F_LAYERS, F_SHADOWS, F_SPEC, F_VERTEX, Features, RenderPath, with_features,
};
use crate::integrator::vertex_shading::VertexShading;
use crate::material::ShadingMode;
use crate::scene::{Scene, ShadowQuery};
use crate::shading::{self, LightTerms, Terms, eval_light64};
use crate::shadows::{self, ILLUSTRATION_COLOURS, Illustrate, ShadowClass, shadow_query};

mod frame;
mod hits;
mod lanes;
mod lean;
mod primary_lanes;
mod sampling;
pub mod variants;
pub mod vertex_shading;

pub use frame::{Frame, LightSample, RayCounts, SampleHit, TileScratch};
use frame::{NO_QUERY, PendingHit, PendingLight};
use hits::LeanLights;
use lanes::Wide;
pub use sampling::SampleGrid;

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
        // The lean path leaves out what such a render cannot use: layers, the illustration, the
        // viewer direction (only the specular lobe reads it), the f64 primary rays (only spheres,
        // planes and a local viewer read them) and the flat/Gouraud tables.
        let lean = (path == RenderPath::Specialised
            && !features.layers
            && !features.specular
            && !features.vertex
            && scene.triangles_only())
        .then(|| LeanLights::new(scene, features.shadows));
        Frame {
            scene,
            grid: SampleGrid::new(scene.image.samples),
            vertex,
            layout,
            illustrate,
            features,
            lean,
            wide: Wide::for_kernel(scene.kernel()),
        }
    }

    /// Whether [`Frame::pixels`] runs the lean path: a beauty-only render of triangles without
    /// specular lobes or flat/Gouraud tables, specialised (not the general path).
    pub fn runs_lean_path(&self) -> bool {
        self.lean.is_some()
    }

    /// The instruction sets the lean path's lanes can be compiled for on this CPU, narrowest
    /// first: `base` (the target's baseline), `avx2`, `avx512`.
    pub fn lane_sets() -> Vec<&'static str> {
        Wide::available().into_iter().map(Wide::name).collect()
    }

    /// Runs the lean path's lanes on the instruction set `name` (one of [`Frame::lane_sets`]);
    /// false, changing nothing, for any other name. Every choice gives the same bits.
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
    /// are traced together ([`Scene::intersect_all`]) and shaded, then their shadow rays are traced
    /// together ([`Scene::occluders`]), then the samples are finished and summed per pixel in sample
    /// order.
    pub fn pixels(&self, pixels: &[(u32, u32)], ts: &mut TileScratch) {
        if let Some(lights) = &self.lean {
            return if self.features.fog {
                self.pixels_lean::<true>(lights, pixels, ts)
            } else {
                self.pixels_lean::<false>(lights, pixels, ts)
            };
        }
        let ignore = &mut |_: Option<&SampleHit>, _: &[LightSample]| {};
        with_features!(self.features.bits(), F => self.pixels_with::<F>(pixels, ts, ignore))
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
        self.pixels_with::<F_ALL>(&[(x, y)], &mut ts, &mut observe);
        ts.rgba[0]
    }

    #[inline(always)]
    fn pixels_with<const F: u8>(
        &self,
        pixels: &[(u32, u32)],
        ts: &mut TileScratch,
        observe: &mut impl FnMut(Option<&SampleHit>, &[LightSample]),
    ) {
        let scene = self.scene;
        let nl = scene.lights.len();
        let nch = self.layout.channels;
        let grid = &self.grid;
        ts.rays.clear();
        ts.exact.clear();
        ts.rgba.resize(pixels.len(), [0.0; 4]);
        ts.layers.resize(pixels.len() * nch, 0.0);
        for &(x, y) in pixels {
            for s in 0..grid.n {
                let (fx, fy) = grid.position(x, y, s);
                let (ray, exact) = scene.primary_ray_exact(fx, fy);
                ts.rays.push(ray);
                ts.exact.push(exact);
            }
        }
        self.trace::<F>(ts);
        let mut k = 0;
        let mut at = 0;
        for p in 0..pixels.len() {
            let out = &mut ts.layers[p * nch..(p + 1) * nch];
            ts.rgba[p] =
                self.accumulate_pixel::<F>(grid.n, &mut ts.lights, &mut ts.sums, out, |lights| {
                    let h = ts.pending[k].as_ref();
                    k += 1;
                    let hit = h.map(|h| {
                        let pl = &ts.plights[at..at + nl];
                        at += nl;
                        self.finish::<F>(h, pl, &ts.answers, lights)
                    });
                    observe(hit.as_ref(), lights);
                    hit
                });
        }
    }

    /// The rays in `ts.rays` (f64 originals in `ts.exact`): closest hits, each hit prepared, the
    /// shadow rays answered.
    #[inline(always)]
    fn trace<const F: u8>(&self, ts: &mut TileScratch) {
        let scene = self.scene;
        ts.pending.clear();
        ts.plights.clear();
        ts.queries.clear();
        ts.counts.primary += ts.rays.len() as u64;
        scene.intersect_all(&ts.rays, &mut ts.hits, &mut ts.occluders);
        for ((ray, exact), &hit) in ts.rays.iter().zip(&ts.exact).zip(&ts.hits) {
            let h = self.prepare::<F>(
                ray,
                exact,
                hit,
                &mut ts.counts,
                &mut ts.plights,
                &mut ts.queries,
            );
            ts.pending.push(h);
        }
        scene.occluders(&ts.queries, &mut ts.answers, &mut ts.occluders);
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
            // Fog by the distance along the primary ray.
            let f = fog.map_or(1.0, |fg| fg.factor(hit.t));
            let fog_part = fog.map_or(Vec3A::ZERO, |fg| fg.color * (1.0 - f));
            match illustrate {
                None => beauty += hit.terms.total() * f + fog_part,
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
            sums.add_hit(&hit.terms, f, fog_part, hit.t, hit.p, hit.n, ids);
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

    /// The first half of a sample: the closest hit and each light's unshadowed terms, pushed to
    /// `plights` (one per light, in order), and the shadow rays the sample needs, pushed to
    /// `queries`; `None` on a miss. [`Frame::finish`] completes the sample once the shadow rays are
    /// answered. Without `F_SPEC` no specular lobe, without `F_VERTEX` no flat/Gouraud table lookup,
    /// without `F_SHADOWS` no shadow rays.
    #[inline(always)]
    fn prepare<const F: u8>(
        &self,
        ray: &Ray,
        exact: &ExactRay,
        hit: Option<Hit>,
        counts: &mut RayCounts,
        plights: &mut SmallVec<[PendingLight; 4]>,
        queries: &mut SmallVec<[ShadowQuery; 4]>,
    ) -> Option<PendingHit> {
        let spec_on = F & F_SPEC != 0;
        let vertex_on = F & F_VERTEX != 0;
        let shadows_on = F & F_SHADOWS != 0;
        let scene = self.scene;
        // 1. The closest hit (`scene.intersect(ray, ∞)`).
        let hit = hit?;
        let mut sp = scene.surface(ray, &hit);
        // Spheres and planes: the point and normal where the f64 ray meets them (the f32 ray's
        // rounding would otherwise shift a sharp highlight or a silhouette's shading).
        scene.refine_surface(&mut sp, exact);
        // 2. Two-sided lighting: turn both normals toward the viewer (the geometric normal decides).
        let back = scene.lighting.two_sided && sp.n_geom.dot(ray.dir) > 0.0;
        if back {
            sp.n_geom = -sp.n_geom;
            sp.n_shade = -sp.n_shade;
            sp.n_shade64 = -sp.n_shade64;
        }
        // 3. Viewer direction: the primary ray reversed, or OpenGL's infinite viewer (f64 for the
        //    equation, from the f64 ray: -ray.dir's rounding would shift a sharp highlight).
        let (v, v64) = shading::viewer(&scene.lighting, &scene.camera, || (-ray.dir, -exact.1));
        // 4. Where the light terms come from: the flat/Gouraud tables, or the equation right here.
        let cached = match sp.prim {
            Prim::Triangle { index, b } if vertex_on && self.vertex.covers(index) => {
                Some((index, b))
            }
            _ => None,
        };
        // The normal the shading method lights this point with decides "self".
        let n_class = match cached {
            Some((index, _)) if scene.object_shading[sp.object as usize] == ShadingMode::Flat => {
                let n = scene.triangle(index).n_face;
                if back { -n } else { n }
            }
            _ => sp.n_shade,
        };
        let material = &scene.materials[sp.material as usize];
        let terms = shading::base_terms(&scene.lighting, material);
        for (i, light) in scene.lights.iter().enumerate() {
            // 5. This light's unshadowed terms and what reaches the point.
            let (lt, inc, reaches) = match cached {
                Some((index, b)) => {
                    let inc = light.illuminate64(sp.p, sp.p64).to_f32();
                    let lt = self.vertex.terms(index, b, back as usize, i);
                    (lt, inc, light.reaches((inc.spot * inc.attenuation) as f64))
                }
                None => {
                    let (lighting, p, p64, n64) = (&scene.lighting, sp.p, sp.p64, sp.n_shade64);
                    let e = if spec_on {
                        eval_light64::<true>(lighting, light, material, p, p64, n64, v64)
                    } else {
                        eval_light64::<false>(lighting, light, material, p, p64, n64, v64)
                    };
                    (e.terms, e.incident, e.reaches)
                }
            };
            // 6. A shadow ray only where light can arrive (the test `finish` repeats with its verdict).
            let n_dot_l = n_class.dot(inc.l);
            let mut query = NO_QUERY;
            shadows::classify(reaches, n_dot_l, || {
                if !shadows_on || !light.shadows {
                    return false;
                }
                counts.shadow += 1;
                if let Some(q) = shadow_query(scene.terminator_fix(), &sp, light.position(), &inc) {
                    query = queries.len() as u32;
                    queries.push(q);
                }
                false
            });
            plights.push(PendingLight {
                lt,
                reaches,
                n_dot_l,
                query,
            });
        }
        Some(PendingHit {
            terms,
            // The distance from the eye: the primary ray may start nearer the scene.
            t: (hit.t as f64 + scene.primary_offset(ray)) as f32,
            p: sp.p,
            // The normal the point was shaded with: the face normal under flat shading.
            n: n_class,
            n_shade: sp.n_shade,
            v,
            object: sp.object,
            // The id layers' primitive (a table lookup only where layers are written).
            primitive: if F & F_LAYERS != 0 {
                scene.primitive_in_mesh(&sp.prim)
            } else {
                -1
            },
            material: sp.material,
        })
    }

    /// The second half of a sample: classes, visibility and the sum of the lights' terms (in light
    /// order), with `answers[q]` the occluder of shadow query `q`; without `F_LAYERS` no per-light
    /// samples in `lights`.
    #[inline(always)]
    fn finish<const F: u8>(
        &self,
        h: &PendingHit,
        plights: &[PendingLight],
        answers: &[Option<u32>],
        lights: &mut [LightSample],
    ) -> SampleHit {
        let layers_on = F & F_LAYERS != 0;
        let mut terms = h.terms;
        for (i, pl) in plights.iter().enumerate() {
            let mut occluder = None;
            let class = shadows::classify(pl.reaches, pl.n_dot_l, || {
                if pl.query == NO_QUERY {
                    return false;
                }
                occluder = answers[pl.query as usize];
                occluder.is_some()
            });
            let vis = if class == ShadowClass::Cast { 0.0 } else { 1.0 };
            // 7. Add the light's share: ambient always, diffuse and specular where visible.
            let lt = &pl.lt;
            terms.ambient += lt.ambient;
            terms.diffuse += lt.diffuse * vis;
            terms.specular += lt.specular * vis;
            if layers_on {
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
                    n_dot_l: pl.n_dot_l,
                };
            }
        }
        SampleHit {
            terms,
            t: h.t,
            p: h.p,
            n: h.n,
            n_shade: h.n_shade,
            v: h.v,
            object: h.object,
            primitive: h.primitive,
            material: h.material,
        }
    }
}

/// The unfogged terms of the first surface along `ray`, or `None` on a miss: the general path on
/// a one-ray slice (for tests; it prepares a [`Frame`] per call).
pub fn shade_ray(scene: &Scene, ray: &Ray, counts: &mut RayCounts) -> Option<Terms> {
    let frame = Frame::new(scene, &[], None);
    let mut ts = TileScratch::new(scene.lights.len());
    ts.rays.push(*ray);
    ts.exact.push((ray.origin.as_dvec3(), ray.dir.as_dvec3()));
    frame.trace::<F_ALL>(&mut ts);
    counts.primary += ts.counts.primary;
    counts.shadow += ts.counts.shadow;
    let h = ts.pending[0].as_ref()?;
    Some(
        frame
            .finish::<F_ALL>(h, &ts.plights, &ts.answers, &mut ts.lights)
            .terms,
    )
}
