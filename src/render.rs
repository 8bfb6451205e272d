//! The render loop (the only user of rayon): pixels → samples → primary ray → shading with shadow rays.
//!
//! Deterministic: each pixel depends only on its (x, y) and the scene. Sample positions come from a
//! hash of (x, y, sample index), rows are rendered in parallel but each pixel is summed in sample
//! order, and ray counts are integers, so the image is bit-identical for every thread count.
//!
//! Sampling: `samples = n` places one sample in each cell of a `rows × cols = n` grid over the pixel
//! (`rows` the largest divisor of n not above √n; a prime n gives 1 × n strips), jittered within its
//! cell, and averages them (a box filter). With n = 1 the sample is the pixel centre.

use glam::Vec3A;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::aov::Aov;
use crate::film::Film;
use crate::geometry::{ExactRay, Hit, Prim, Ray, SurfacePoint, offset_ray_origin};
use crate::lights::Incident;
use crate::material::ShadingMode;
use crate::scene::{OccluderScratch, Scene, ShadowQuery};
use crate::shading::{self, LightTerms, Terms};
use crate::shadows::{self, ShadowClass};
use crate::vertex_shading::VertexShading;
use smallvec::SmallVec;

/// How to run a render.
#[derive(Clone, Debug, Default)]
pub struct RenderOptions {
    /// Worker threads; `None` uses rayon's default (all cores).
    pub threads: Option<usize>,
    /// Show a progress bar on stderr (only drawn once the render has taken a second).
    pub progress: bool,
    /// Layers to add to those in `[image] aovs`.
    pub aovs: Vec<Aov>,
    /// Write a shadow illustration instead of radiance into R, G, B.
    pub illustrate: Option<Illustrate>,
}

/// What a render did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RenderStats {
    pub primary_rays: u64,
    pub shadow_rays: u64,
    pub render_time: Duration,
}

impl RenderStats {
    pub fn rays(&self) -> u64 {
        self.primary_rays + self.shadow_rays
    }

    pub fn mrays_per_s(&self) -> f64 {
        self.rays() as f64 / self.render_time.as_secs_f64().max(1e-9) / 1e6
    }
}

/// Renders the scene into an RGBA film (A = fraction of samples that hit a surface).
pub fn render(
    scene: &Scene,
    opts: &RenderOptions,
) -> Result<(Film, RenderStats), rayon::ThreadPoolBuildError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()?;
    Ok(pool.install(|| render_in_pool(scene, opts)))
}

/// [`render`] with the per-pixel code chosen explicitly (the general path, or the variant
/// specialised to the scene), regardless of `PHONGRT_GENERAL_PATH`. Both give identical films.
pub fn render_with_path(
    scene: &Scene,
    opts: &RenderOptions,
    path: RenderPath,
) -> Result<(Film, RenderStats), rayon::ThreadPoolBuildError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()?;
    let full = Region::full(scene.image.width, scene.image.height);
    Ok(pool.install(|| {
        let (film, stats, _complete) = render_rows(scene, opts, full, Hooks::default(), Some(path));
        (film, stats)
    }))
}

fn render_in_pool(scene: &Scene, opts: &RenderOptions) -> (Film, RenderStats) {
    let full = Region::full(scene.image.width, scene.image.height);
    let (film, stats, _complete) = render_rows(scene, opts, full, Hooks::default(), None);
    (film, stats)
}

/// A rectangle of the image: pixels `x0..x0 + width` × `y0..y0 + height`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Region {
    pub x0: u32,
    pub y0: u32,
    pub width: u32,
    pub height: u32,
}

impl Region {
    /// The whole `width × height` image.
    pub fn full(width: u32, height: u32) -> Region {
        Region {
            x0: 0,
            y0: 0,
            width,
            height,
        }
    }
}

/// Cancellation and progress hooks for [`render_region`].
#[derive(Clone, Copy, Default)]
pub struct Hooks<'a> {
    /// Checked before each row: once it is true, the remaining rows are skipped.
    pub cancel: Option<&'a AtomicBool>,
    /// Called (from worker threads) after each finished row.
    pub on_row: Option<&'a (dyn Fn() + Sync)>,
}

/// Renders one region of the image into a film of the region's size: film pixel (i, j) is image pixel
/// (x0 + i, y0 + j), computed by the same [`render_pixel`] as [`render`], so tiles rendered separately
/// join into exactly the untiled image. Returns `Ok(None)` when `hooks.cancel` stopped it early.
/// The region must lie inside the image.
pub fn render_region(
    scene: &Scene,
    opts: &RenderOptions,
    region: Region,
    hooks: Hooks,
) -> Result<Option<(Film, RenderStats)>, rayon::ThreadPoolBuildError> {
    assert!(
        region.x0 as u64 + region.width as u64 <= scene.image.width as u64
            && region.y0 as u64 + region.height as u64 <= scene.image.height as u64,
        "region {region:?} outside the {}x{} image",
        scene.image.width,
        scene.image.height
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(opts.threads.unwrap_or(0))
        .build()?;
    let (film, stats, complete) = pool.install(|| render_rows(scene, opts, region, hooks, None));
    Ok(complete.then_some((film, stats)))
}

/// The render loop over the rows of a region; the flag says whether every row was rendered.
/// `path`: `None` picks it from the environment ([`RenderPath::from_env`]).
fn render_rows(
    scene: &Scene,
    opts: &RenderOptions,
    region: Region,
    hooks: Hooks,
    path: Option<RenderPath>,
) -> (Film, RenderStats, bool) {
    let start = Instant::now();
    // 1. Per-render work: flat faces and Gouraud vertices, the layer layout, the feature set.
    let frame = Frame::with_path(scene, opts, path.unwrap_or_else(RenderPath::from_env));
    let nch = frame.layout.channels;
    let w = region.width as usize;
    let mut film = Film::new(region.width, region.height);
    // Interleaved layer samples, one chunk per row (at least one element, so rows zip even without layers).
    let row_stride = (w * nch).max(1);
    let mut aov = vec![0.0f32; row_stride * region.height as usize];
    let grid = SampleGrid::new(scene.image.samples);
    let primary = AtomicU64::new(0);
    let shadow = AtomicU64::new(0);
    let skipped = AtomicBool::new(false);
    let progress = Progress::new(opts.progress, region.height as u64, start);
    // 2. Bands of TILE rows in parallel; inside a band, TILE×TILE tiles, so that neighbouring rays
    //    (and their shadow rays) run one after another and find the BVH nodes they share in cache.
    //    Every pixel is still computed on its own: the order changes no bit of the image.
    let band_h = TILE.min(region.height.max(1) as usize);
    film.rgba
        .par_chunks_mut((w * band_h).max(1))
        .zip(aov.par_chunks_mut(row_stride * band_h))
        .enumerate()
        .for_each(|(band, (rows, aov_rows))| {
            if hooks.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                skipped.store(true, Ordering::Relaxed);
                return;
            }
            let rows_here = rows.len() / w.max(1);
            let mut counts = RayCounts::default();
            let mut scratch = TileScratch::new(scene.lights.len());
            let mut coords = Vec::with_capacity(TILE * TILE);
            let mut rgba = vec![[0.0f32; 4]; TILE * TILE];
            let mut layers = vec![0.0f32; TILE * TILE * nch];
            for x_start in (0..w).step_by(TILE) {
                let x_end = (x_start + TILE).min(w);
                coords.clear();
                for j in 0..rows_here {
                    let y = region.y0 + (band * band_h + j) as u32;
                    for i in x_start..x_end {
                        coords.push((region.x0 + i as u32, y));
                    }
                }
                frame.pixels(
                    &grid,
                    &coords,
                    &mut counts,
                    &mut scratch,
                    &mut rgba,
                    &mut layers,
                );
                let tw = x_end - x_start;
                for j in 0..rows_here {
                    for i in x_start..x_end {
                        let p = j * tw + (i - x_start);
                        rows[j * w + i] = rgba[p];
                        aov_rows[j * row_stride + i * nch..j * row_stride + (i + 1) * nch]
                            .copy_from_slice(&layers[p * nch..(p + 1) * nch]);
                    }
                }
            }
            primary.fetch_add(counts.primary, Ordering::Relaxed);
            shadow.fetch_add(counts.shadow, Ordering::Relaxed);
            for _ in 0..rows_here {
                progress.row_done();
                if let Some(f) = hooks.on_row {
                    f();
                }
            }
        });
    progress.finish();
    // 3. Interleaved layer samples → one plane per EXR channel.
    for (c, name) in frame.layout.names.iter().enumerate() {
        film.layers.push((
            name.clone(),
            aov.iter().skip(c).step_by(nch).copied().collect(),
        ));
    }
    let stats = RenderStats {
        primary_rays: primary.into_inner(),
        shadow_rays: shadow.into_inner(),
        render_time: start.elapsed(),
    };
    (film, stats, !skipped.into_inner())
}

/// Side of the square tiles the render loop walks (and the height of the bands it runs in parallel).
const TILE: usize = 8;

/// Rays cast while rendering some pixels.
#[derive(Clone, Copy, Debug, Default)]
pub struct RayCounts {
    pub primary: u64,
    pub shadow: u64,
}

/// `--illustrate shadows`: the RGB channels show each pixel's shadow class for one light (or for all
/// lights combined) in fixed colours, modulated by the facing ratio |n·v| so shapes stay readable.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Illustrate {
    /// `None`: combine all lights (lit if any light reaches the point, else cast if any light is
    /// blocked, else self if any faces away, else none).
    pub light: Option<u32>,
}

/// The illustration colours (linear RGB), by [`ShadowClass`] code: lit, self, cast, none.
pub const ILLUSTRATION_COLOURS: [[f32; 3]; 4] = [
    [1.0, 0.82, 0.35],  // lit: warm yellow
    [0.22, 0.38, 0.85], // self shadow: blue
    [0.62, 0.08, 0.22], // cast shadow: crimson
    [0.35, 0.35, 0.35], // none: grey
];

/// What stays fixed during one render.
pub struct Frame<'a> {
    pub scene: &'a Scene,
    pub vertex: VertexShading,
    pub layout: Layout,
    pub illustrate: Option<Illustrate>,
    /// What of the model this render evaluates; picks the compiled variant of the per-pixel code.
    pub features: Features,
}

/// The parts of the lighting model a render needs, decided once per render from the scene and the
/// options (issue 5, section 2). Each flag that is off selects a compiled variant of
/// [`Frame::pixel`] / [`Frame::sample`] that leaves that part out; [`Features::ALL`] is the general
/// path. Every variant gives bit-identical pixels and layers to the general path: a part is left out
/// only where the general path computes exact zeros or unused values with it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Features {
    /// Some material has a non-zero specular colour (else the specular lobe is never evaluated).
    pub specular: bool,
    /// `[fog]` is set.
    pub fog: bool,
    /// Layers or an illustration are asked for (else no per-sample bookkeeping of terms, normals,
    /// depth and per-light classes).
    pub layers: bool,
    /// Some mesh is flat- or Gouraud-shaded (else no lookup in the per-face/per-vertex tables).
    pub vertex: bool,
    /// Some light casts shadows (else no shadow-ray setup at all).
    pub shadows: bool,
}

impl Features {
    /// Everything: the general path.
    pub const ALL: Features = Features {
        specular: true,
        fog: true,
        layers: true,
        vertex: true,
        shadows: true,
    };

    /// What `scene` rendered with these layers and illustration needs.
    /// Attenuation `[1, 0, 0]` and lights without a spot cone need no flag: `Light::illuminate`
    /// already skips both per light.
    pub fn of(
        scene: &Scene,
        layout: &Layout,
        illustrate: Option<Illustrate>,
        vertex: &VertexShading,
    ) -> Features {
        Features {
            specular: scene.materials.iter().any(|m| m.has_specular()),
            fog: scene.fog.is_some(),
            layers: !layout.aovs.is_empty() || illustrate.is_some(),
            vertex: vertex.any(),
            shadows: scene.lights.iter().any(|l| l.shadows),
        }
    }

    /// The variant's index: one bit per flag.
    fn bits(self) -> u8 {
        self.specular as u8
            | (self.fog as u8) << 1
            | (self.layers as u8) << 2
            | (self.vertex as u8) << 3
            | (self.shadows as u8) << 4
    }
}

/// Which per-pixel code a render runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum RenderPath {
    /// The variant specialised to what the scene uses (the default).
    #[default]
    Specialised,
    /// The general path with every part of the model evaluated, as before issue 5 (for A/B timing
    /// and for the test that both give identical images). The environment variable
    /// `PHONGRT_GENERAL_PATH=1` selects it for every render.
    General,
}

impl RenderPath {
    /// `General` when `PHONGRT_GENERAL_PATH` is set to anything but "" or "0", else `Specialised`.
    pub fn from_env() -> RenderPath {
        match std::env::var_os("PHONGRT_GENERAL_PATH") {
            Some(v) if !v.is_empty() && v != "0" => RenderPath::General,
            _ => RenderPath::Specialised,
        }
    }
}

/// Feature-flag bits of the compiled variants (see [`Features::bits`]).
const F_SPEC: u8 = 1;
const F_FOG: u8 = 2;
const F_LAYERS: u8 = 4;
const F_VERTEX: u8 = 8;
const F_SHADOWS: u8 = 16;

/// Where each requested layer's channels sit in a pixel's interleaved layer samples.
#[derive(Clone, Debug, Default)]
pub struct Layout {
    pub aovs: Vec<(Aov, usize)>,
    pub names: Vec<String>,
    pub channels: usize,
    /// Some layer needs per-light results.
    pub per_light: bool,
}

impl Layout {
    pub fn new(aovs: &[Aov]) -> Layout {
        let mut l = Layout::default();
        for &a in aovs {
            l.aovs.push((a, l.channels));
            let names = a.channels();
            l.channels += names.len();
            l.names.extend(names);
            l.per_light |= matches!(
                a,
                Aov::Light(_)
                    | Aov::LightShadow(_)
                    | Aov::LightVisibility(_)
                    | Aov::LightOccluder(_)
            );
        }
        l
    }
}

/// One light at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// spot·att·(ka·La + V·(diffuse + specular)).
    pub contribution: Vec3A,
    pub class: ShadowClass,
    /// The object that blocked the shadow ray (class `Cast`).
    pub occluder: Option<u32>,
    /// The contribution's three terms apart, visibility applied: spot·att·ka·La, V·(diffuse), V·(specular).
    pub terms: LightTerms,
    /// n·l with the normal that decides "self" (the face normal under flat shading).
    pub n_dot_l: f32,
}

impl Default for LightSample {
    fn default() -> Self {
        LightSample {
            contribution: Vec3A::ZERO,
            class: ShadowClass::None,
            occluder: None,
            terms: LightTerms::default(),
            n_dot_l: 0.0,
        }
    }
}

/// One primary sample that hit a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleHit {
    /// The equation's terms, unfogged.
    pub terms: Terms,
    /// The distance from the eye (from the film plane for orthographic cameras).
    pub t: f32,
    pub p: Vec3A,
    /// The shading normal, facing the viewer when lighting is two-sided.
    pub n: Vec3A,
    pub v: Vec3A,
}

/// Per-row scratch space, reused from pixel to pixel.
pub struct PixelScratch {
    lights: Vec<LightSample>,
    class_counts: Vec<[u32; 4]>,
    contributions: Vec<Vec3A>,
    occluders: Vec<Vec<u32>>,
}

/// A primary sample shaded up to its shadow rays ([`Frame::prepare`]).
#[derive(Clone, Copy, Debug)]
struct PendingHit {
    /// The material's own terms; the lights' are added by [`Frame::finish`].
    terms: Terms,
    t: f32,
    p: Vec3A,
    n: Vec3A,
    v: Vec3A,
}

/// One light at a [`PendingHit`].
#[derive(Clone, Copy, Debug)]
struct PendingLight {
    lt: LightTerms,
    reaches: bool,
    n_dot_l: f32,
    /// Index of its shadow ray in the queries, or [`NO_QUERY`].
    query: u32,
}

const NO_QUERY: u32 = u32::MAX;

/// Per-thread scratch space of [`Frame::pixels`], reused from tile to tile.
pub struct TileScratch {
    pixel: PixelScratch,
    pending: Vec<Option<PendingHit>>,
    plights: SmallVec<[PendingLight; 4]>,
    queries: SmallVec<[ShadowQuery; 4]>,
    answers: Vec<Option<u32>>,
    occluders: OccluderScratch,
    rays: Vec<Ray>,
    /// Each ray in f64 before rounding ([`Scene::primary_ray_exact`]).
    exact: Vec<ExactRay>,
    hits: Vec<Option<Hit>>,
}

impl TileScratch {
    pub fn new(lights: usize) -> TileScratch {
        TileScratch {
            pixel: PixelScratch::new(lights),
            pending: Vec::new(),
            plights: SmallVec::new(),
            queries: SmallVec::new(),
            answers: Vec::new(),
            occluders: OccluderScratch::default(),
            rays: Vec::new(),
            exact: Vec::new(),
            hits: Vec::new(),
        }
    }
}

impl PixelScratch {
    pub fn new(lights: usize) -> PixelScratch {
        PixelScratch {
            lights: vec![LightSample::default(); lights],
            class_counts: vec![[0; 4]; lights],
            contributions: vec![Vec3A::ZERO; lights],
            occluders: vec![Vec::new(); lights],
        }
    }
}

impl<'a> Frame<'a> {
    /// Prepares a render: evaluates flat faces and Gouraud vertices, lays out the layers, and picks
    /// the variant of the per-pixel code (the general one when `PHONGRT_GENERAL_PATH` is set).
    pub fn new(scene: &'a Scene, opts: &RenderOptions) -> Frame<'a> {
        Frame::with_path(scene, opts, RenderPath::from_env())
    }

    /// [`Frame::new`] with the per-pixel code chosen by `path`.
    pub fn with_path(scene: &'a Scene, opts: &RenderOptions, path: RenderPath) -> Frame<'a> {
        let mut aovs = scene.image.aovs.clone();
        aovs.extend_from_slice(&opts.aovs);
        aovs.sort();
        aovs.dedup();
        let vertex = VertexShading::build(scene);
        let layout = Layout::new(&aovs);
        let features = match path {
            RenderPath::General => Features::ALL,
            RenderPath::Specialised => Features::of(scene, &layout, opts.illustrate, &vertex),
        };
        Frame {
            scene,
            vertex,
            layout,
            illustrate: opts.illustrate,
            features,
        }
    }

    /// One pixel: the box-filtered average of its samples, coverage in alpha, and the requested
    /// layers written into `out` (interleaved as in `self.layout`).
    pub fn pixel(
        &self,
        grid: &SampleGrid,
        x: u32,
        y: u32,
        counts: &mut RayCounts,
        scratch: &mut PixelScratch,
        out: &mut [f32],
    ) -> [f32; 4] {
        macro_rules! variants {
            ($($b:literal)*) => {
                match self.features.bits() {
                    $($b => self.accumulate_pixel::<$b>(grid.n, scratch, out, |s, lights| {
                        let (fx, fy) = grid.position(x, y, s);
                        let (ray, exact) = self.scene.primary_ray_exact(fx, fy);
                        counts.primary += 1;
                        self.sample_with::<$b>(&ray, &exact, counts, lights)
                    }),)*
                    _ => unreachable!(),
                }
            };
        }
        variants!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31)
    }

    /// [`Frame::pixel`] compiled for the feature bits `F` (see [`Features`]), with `sample(s,
    /// lights)` shading sample `s` of the pixel.
    #[inline(always)]
    fn accumulate_pixel<const F: u8>(
        &self,
        n: u32,
        scratch: &mut PixelScratch,
        out: &mut [f32],
        mut sample: impl FnMut(u32, &mut [LightSample]) -> Option<SampleHit>,
    ) -> [f32; 4] {
        let fog_on = F & F_FOG != 0;
        let layers_on = F & F_LAYERS != 0;
        let scene = self.scene;
        let fog = if fog_on { scene.fog } else { None };
        let nl = scene.lights.len();
        let layers = layers_on && !self.layout.aovs.is_empty();
        let illustrate = if layers_on { self.illustrate } else { None };
        let mut beauty = Vec3A::ZERO;
        let mut covered = 0u32;
        let mut acc = Terms::default();
        let mut fog_sum = Vec3A::ZERO;
        let mut normal_sum = Vec3A::ZERO;
        let mut nearest: Option<(f32, Vec3A)> = None;
        if layers || illustrate.is_some() {
            for i in 0..nl {
                scratch.class_counts[i] = [0; 4];
                scratch.contributions[i] = Vec3A::ZERO;
                scratch.occluders[i].clear();
            }
        }
        for s in 0..n {
            let Some(hit) = sample(s, &mut scratch.lights) else {
                // A miss: the background, fogged as at infinite distance when asked.
                let (f, bg) = match fog {
                    Some(fg) if fg.background => (0.0, fg.color),
                    _ => (1.0, Vec3A::ZERO),
                };
                let c = scene.image.background * f + bg;
                if illustrate.is_none() {
                    beauty += c;
                }
                acc.emission += scene.image.background * f;
                fog_sum += bg;
                continue;
            };
            covered += 1;
            // Fog by the distance along the primary ray.
            let f = fog.map_or(1.0, |fg| fg.factor(hit.t));
            let fog_part = fog.map_or(Vec3A::ZERO, |fg| fg.color * (1.0 - f));
            match illustrate {
                None => beauty += hit.terms.total() * f + fog_part,
                Some(ill) => {
                    let class = illustration_class(&scratch.lights, ill.light);
                    let shade = 0.55 + 0.45 * hit.n.dot(hit.v).abs();
                    beauty += Vec3A::from(ILLUSTRATION_COLOURS[class as usize]) * shade;
                }
            }
            if !layers {
                continue;
            }
            acc.emission += hit.terms.emission * f;
            acc.ambient += hit.terms.ambient * f;
            acc.diffuse += hit.terms.diffuse * f;
            acc.specular += hit.terms.specular * f;
            fog_sum += fog_part;
            normal_sum += hit.n;
            if nearest.is_none_or(|(t, _)| hit.t < t) {
                nearest = Some((hit.t, hit.p));
            }
            if self.layout.per_light {
                for (i, ls) in scratch.lights.iter().enumerate() {
                    scratch.class_counts[i][ls.class as usize] += 1;
                    scratch.contributions[i] += ls.contribution * f;
                    if let Some(o) = ls.occluder {
                        scratch.occluders[i].push(o);
                    }
                }
            }
        }
        let inv = 1.0 / n as f32;
        if layers {
            self.write_layers(
                out, inv, covered, &acc, fog_sum, normal_sum, nearest, scratch,
            );
        }
        [
            beauty.x * inv,
            beauty.y * inv,
            beauty.z * inv,
            covered as f32 * inv,
        ]
    }

    #[allow(clippy::too_many_arguments)]
    fn write_layers(
        &self,
        out: &mut [f32],
        inv: f32,
        covered: u32,
        acc: &Terms,
        fog_sum: Vec3A,
        normal_sum: Vec3A,
        nearest: Option<(f32, Vec3A)>,
        scratch: &mut PixelScratch,
    ) {
        let put3 = |out: &mut [f32], at: usize, v: Vec3A| {
            out[at..at + 3].copy_from_slice(&[v.x, v.y, v.z])
        };
        for &(aov, at) in &self.layout.aovs {
            match aov {
                Aov::Emission => put3(out, at, acc.emission * inv),
                Aov::Ambient => put3(out, at, acc.ambient * inv),
                Aov::Diffuse => put3(out, at, acc.diffuse * inv),
                Aov::Specular => put3(out, at, acc.specular * inv),
                Aov::Fog => put3(out, at, fog_sum * inv),
                Aov::Normal => put3(out, at, normal_sum.normalize_or_zero()),
                Aov::Depth => out[at] = nearest.map_or(0.0, |(t, _)| t),
                // World coordinates: the render origin added back.
                Aov::Position => put3(
                    out,
                    at,
                    nearest.map_or(Vec3A::ZERO, |(_, p)| {
                        (p.as_dvec3() + self.scene.origin).as_vec3a()
                    }),
                ),
                Aov::Light(i) => put3(out, at, scratch.contributions[i as usize] * inv),
                Aov::LightShadow(i) => {
                    out[at] = if covered == 0 {
                        ShadowClass::None.code()
                    } else {
                        majority(&scratch.class_counts[i as usize]).code()
                    }
                }
                Aov::LightVisibility(i) => {
                    out[at] = if covered == 0 {
                        0.0
                    } else {
                        scratch.class_counts[i as usize][0] as f32 / covered as f32
                    }
                }
                Aov::LightOccluder(i) => {
                    out[at] =
                        most_frequent(&mut scratch.occluders[i as usize]).map_or(-1.0, |o| o as f32)
                }
            }
        }
    }

    /// Shades the first surface along a primary ray, filling `lights` with each light's sample;
    /// `None` on a miss.
    pub fn sample(
        &self,
        ray: &Ray,
        counts: &mut RayCounts,
        lights: &mut [LightSample],
    ) -> Option<SampleHit> {
        let exact = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
        self.sample_exact(ray, &exact, counts, lights)
    }

    /// [`Frame::sample`] for a ray that is the f32 rounding of the f64 ray `exact` (as from
    /// [`Scene::primary_ray_exact`]): the render loop's own per-sample code.
    pub fn sample_exact(
        &self,
        ray: &Ray,
        exact: &ExactRay,
        counts: &mut RayCounts,
        lights: &mut [LightSample],
    ) -> Option<SampleHit> {
        self.sample_with::<{ F_SPEC | F_FOG | F_LAYERS | F_VERTEX | F_SHADOWS }>(
            ray, exact, counts, lights,
        )
    }

    /// [`Frame::sample`] compiled for the feature bits `F`: without `F_SPEC` no specular lobe,
    /// without `F_VERTEX` no flat/Gouraud table lookup, without `F_LAYERS` no per-light samples in
    /// `lights` (only the beauty is produced), without `F_SHADOWS` no shadow rays.
    #[inline(always)]
    fn sample_with<const F: u8>(
        &self,
        ray: &Ray,
        exact: &ExactRay,
        counts: &mut RayCounts,
        lights: &mut [LightSample],
    ) -> Option<SampleHit> {
        let mut plights = SmallVec::<[PendingLight; 4]>::new();
        let mut queries = SmallVec::<[ShadowQuery; 4]>::new();
        let hit = self.scene.intersect(ray, f32::INFINITY);
        let h = self.prepare::<F>(ray, exact, hit, counts, &mut plights, &mut queries)?;
        let answers: SmallVec<[Option<u32>; 4]> = queries
            .iter()
            .map(|q| {
                self.scene
                    .occluder_ignoring_exits(&q.ray, q.t_max, q.exits_of)
            })
            .collect();
        Some(self.finish::<F>(&h, &plights, &answers, lights))
    }

    /// The first half of [`Frame::sample_with`]: the closest hit and each light's unshadowed terms,
    /// pushed to `plights` (one per light, in order), and the shadow rays the sample needs, pushed to
    /// `queries`. [`Frame::finish`] completes the sample once the shadow rays are answered.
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
        // 3. Viewer direction: toward the eye, or OpenGL's infinite viewer (f64 for the equation).
        // The f64 one from the f64 ray: -ray.dir's rounding would shift a sharp highlight.
        let (v, v64) = if scene.lighting.local_viewer {
            (-ray.dir, -exact.1)
        } else {
            (scene.camera.backward(), -scene.camera.exact.forward)
        };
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
                    let reaches = inc.spot * inc.attenuation != 0.0
                        && (light.diffuse != Vec3A::ZERO || light.specular != Vec3A::ZERO);
                    (lt, inc, reaches)
                }
                None => {
                    let e = if spec_on {
                        shading::eval_light64(
                            &scene.lighting,
                            light,
                            material,
                            sp.p,
                            sp.p64,
                            sp.n_shade64,
                            v64,
                        )
                    } else {
                        shading::eval_light_diffuse64(light, material, sp.p, sp.p64, sp.n_shade64)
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
                if let Some(q) = shadow_query(scene, &sp, light.position(), &inc) {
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
            n: sp.n_shade,
            v,
        })
    }

    /// The second half of [`Frame::sample_with`]: classes, visibility and the sum of the lights'
    /// terms (in light order), with `answers[q]` the occluder of shadow query `q`.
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
            v: h.v,
        }
    }

    /// The pixels `pixels` (x, y), in order, into `rgba` and `layers` (`layout.channels` per pixel):
    /// the same values as [`Frame::pixel`] for each. Their primary rays are traced together
    /// ([`Scene::intersect_all`]) and shaded, then their shadow rays are traced together
    /// ([`Scene::occluders`]), then the samples are finished and summed per pixel in sample order.
    pub fn pixels(
        &self,
        grid: &SampleGrid,
        pixels: &[(u32, u32)],
        counts: &mut RayCounts,
        scratch: &mut TileScratch,
        rgba: &mut [[f32; 4]],
        layers: &mut [f32],
    ) {
        macro_rules! variants {
            ($($b:literal)*) => {
                match self.features.bits() {
                    $($b => self.pixels_with::<$b>(grid, pixels, counts, scratch, rgba, layers),)*
                    _ => unreachable!(),
                }
            };
        }
        variants!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19 20 21 22 23 24 25 26 27 28 29 30 31)
    }

    #[inline(always)]
    fn pixels_with<const F: u8>(
        &self,
        grid: &SampleGrid,
        pixels: &[(u32, u32)],
        counts: &mut RayCounts,
        ts: &mut TileScratch,
        rgba: &mut [[f32; 4]],
        layers: &mut [f32],
    ) {
        let scene = self.scene;
        let nl = scene.lights.len();
        let nch = self.layout.channels;
        ts.pending.clear();
        ts.plights.clear();
        ts.queries.clear();
        ts.rays.clear();
        ts.exact.clear();
        for &(x, y) in pixels {
            for s in 0..grid.n {
                let (fx, fy) = grid.position(x, y, s);
                let (ray, exact) = scene.primary_ray_exact(fx, fy);
                ts.rays.push(ray);
                ts.exact.push(exact);
            }
        }
        counts.primary += ts.rays.len() as u64;
        scene.intersect_all(&ts.rays, &mut ts.hits, &mut ts.occluders);
        for ((ray, exact), &hit) in ts.rays.iter().zip(&ts.exact).zip(&ts.hits) {
            let h = self.prepare::<F>(ray, exact, hit, counts, &mut ts.plights, &mut ts.queries);
            ts.pending.push(h);
        }
        scene.occluders(&ts.queries, &mut ts.answers, &mut ts.occluders);
        let mut k = 0;
        let mut at = 0;
        for (p, px) in rgba.iter_mut().enumerate().take(pixels.len()) {
            let out = &mut layers[p * nch..(p + 1) * nch];
            *px = self.accumulate_pixel::<F>(grid.n, &mut ts.pixel, out, |_, lights| {
                let h = ts.pending[k].as_ref();
                k += 1;
                let h = h?;
                let pl = &ts.plights[at..at + nl];
                at += nl;
                Some(self.finish::<F>(h, pl, &ts.answers, lights))
            });
        }
    }
}

/// The class with the most samples; ties go to the lower code.
fn majority(counts: &[u32; 4]) -> ShadowClass {
    let mut best = 0;
    for c in 1..4 {
        if counts[c] > counts[best] {
            best = c;
        }
    }
    ShadowClass::ALL[best]
}

/// The most frequent value (ties: the smallest), or `None` for an empty list.
fn most_frequent(v: &mut [u32]) -> Option<u32> {
    v.sort_unstable();
    let mut best: Option<(u32, usize)> = None;
    for run in v.chunk_by(|a, b| a == b) {
        if best.is_none_or(|(_, n)| run.len() > n) {
            best = Some((run[0], run.len()));
        }
    }
    best.map(|(x, _)| x)
}

/// The class an illustration shows at a sample.
fn illustration_class(lights: &[LightSample], light: Option<u32>) -> ShadowClass {
    match light {
        Some(i) => lights[i as usize].class,
        None => [ShadowClass::Lit, ShadowClass::Cast, ShadowClass::SelfShadow]
            .into_iter()
            .find(|c| lights.iter().any(|l| l.class == *c))
            .unwrap_or(ShadowClass::None),
    }
}

/// One pixel rendered on its own (the same code as the render loop; for tests and tools).
pub fn render_pixel(
    scene: &Scene,
    grid: &SampleGrid,
    x: u32,
    y: u32,
    counts: &mut RayCounts,
) -> [f32; 4] {
    let frame = Frame::new(scene, &RenderOptions::default());
    let mut scratch = PixelScratch::new(scene.lights.len());
    let mut out = vec![0.0; frame.layout.channels];
    frame.pixel(grid, x, y, counts, &mut scratch, &mut out)
}

/// The unfogged terms of the first surface along one primary ray, or `None` on a miss (the same code as
/// the render loop; for tests and tools: it prepares a [`Frame`] per call).
pub fn shade_ray(scene: &Scene, ray: &Ray, counts: &mut RayCounts) -> Option<Terms> {
    let frame = Frame::new(scene, &RenderOptions::default());
    let mut lights = vec![LightSample::default(); scene.lights.len()];
    frame.sample(ray, counts, &mut lights).map(|h| h.terms)
}

/// Traces the shadow ray from `sp` toward a light and returns the blocking object, if any.
///
/// The ray starts at `sp.p` moved off the surface to the light's side of the geometric normal. In the
/// terminator band of a smooth mesh (the shading normal faces the light, the facet does not) that side
/// is behind the facet, inside the object; there the object's own facets count only where the ray
/// enters it, not where it leaves, so a convex object never shadows itself while a torus still shadows
/// its own far side (`Scene::occluder_ignoring_exits`).
pub fn shadow_occluder(
    scene: &Scene,
    sp: &SurfacePoint,
    light_position: Option<Vec3A>,
    inc: &Incident,
) -> Option<u32> {
    let q = shadow_query(scene, sp, light_position, inc)?;
    scene.occluder_ignoring_exits(&q.ray, q.t_max, q.exits_of)
}

/// The shadow ray of [`shadow_occluder`], or `None` where the light sits on the point (no ray, not
/// blocked).
pub fn shadow_query(
    scene: &Scene,
    sp: &SurfacePoint,
    light_position: Option<Vec3A>,
    inc: &Incident,
) -> Option<ShadowQuery> {
    let origin = offset_ray_origin(sp.p, sp.p_error, sp.n_geom, inc.l);
    let band = scene.terminator_fix
        && matches!(sp.prim, Prim::Triangle { .. })
        && sp.n_geom.dot(inc.l) <= 0.0;
    let exits_of = band.then_some(sp.object);
    match light_position {
        // Directional: an unbounded ray along l.
        None => Some(ShadowQuery {
            ray: Ray { origin, dir: inc.l },
            t_max: f32::INFINITY,
            exits_of,
        }),
        // Point and spot: a segment that stops just short of the light.
        Some(pos) => {
            let to = pos - origin;
            let dist = to.length();
            if !(dist > 0.0) {
                return None;
            }
            Some(ShadowQuery {
                ray: Ray {
                    origin,
                    dir: to / dist,
                },
                t_max: dist * SHADOW_T_MAX_FRACTION,
                exits_of,
            })
        }
    }
}

/// Shadow segments toward point lights end this fraction of the way to the light (1 − 2^-16), so that a
/// light lying on a surface is not blocked by that surface itself.
pub const SHADOW_T_MAX_FRACTION: f32 = 1.0 - 1.0 / 65_536.0;

/// Stratified sample positions within a pixel.
#[derive(Clone, Copy, Debug)]
pub struct SampleGrid {
    pub n: u32,
    rows: u32,
    cols: u32,
}

impl SampleGrid {
    pub fn new(n: u32) -> SampleGrid {
        let n = n.max(1);
        let mut rows = (n as f64).sqrt() as u32;
        while rows > 1 && !n.is_multiple_of(rows) {
            rows -= 1;
        }
        let rows = rows.max(1);
        SampleGrid {
            n,
            rows,
            cols: n / rows,
        }
    }

    /// Film position (pixels from the top-left corner) of sample `s` of pixel (x, y).
    #[inline]
    pub fn position(&self, x: u32, y: u32, s: u32) -> (f32, f32) {
        if self.n == 1 {
            return (x as f32 + 0.5, y as f32 + 0.5);
        }
        let (cx, cy) = (s % self.cols, s / self.cols);
        let hsh = hash3(x, y, s);
        let jx = (hsh >> 40) as f32 * (1.0 / 16_777_216.0);
        let jy = ((hsh >> 16) & 0xff_ffff) as f32 * (1.0 / 16_777_216.0);
        (
            x as f32 + (cx as f32 + jx) / self.cols as f32,
            y as f32 + (cy as f32 + jy) / self.rows as f32,
        )
    }
}

/// A 64-bit mix of three integers (SplitMix64 finaliser over a packed key).
#[inline]
fn hash3(x: u32, y: u32, s: u32) -> u64 {
    let mut z = ((x as u64) << 32 | y as u64) ^ (s as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A progress bar on stderr that appears only once a render has run for a second.
struct Progress {
    bar: Option<indicatif::ProgressBar>,
    shown: AtomicBool,
    start: Instant,
}

impl Progress {
    fn new(enabled: bool, rows: u64, start: Instant) -> Progress {
        let bar = enabled.then(|| {
            let bar = indicatif::ProgressBar::with_draw_target(
                Some(rows),
                indicatif::ProgressDrawTarget::hidden(),
            );
            if let Ok(style) =
                indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% rows, ETA {eta}")
            {
                bar.set_style(style);
            }
            bar
        });
        Progress {
            bar,
            shown: AtomicBool::new(false),
            start,
        }
    }

    fn row_done(&self) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
            if self.start.elapsed() > Duration::from_secs(1)
                && !self.shown.swap(true, Ordering::Relaxed)
            {
                bar.set_draw_target(indicatif::ProgressDrawTarget::stderr());
            }
        }
    }

    fn finish(&self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}
