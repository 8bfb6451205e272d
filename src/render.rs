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

use crate::film::Film;
use crate::geometry::{Ray, offset_ray_origin};
use crate::lights::Incident;
use crate::scene::{Scene, SurfacePoint};
use crate::shading::{self, Terms};

/// How to run a render.
#[derive(Clone, Debug, Default)]
pub struct RenderOptions {
    /// Worker threads; `None` uses rayon's default (all cores).
    pub threads: Option<usize>,
    /// Show a progress bar on stderr (only drawn once the render has taken a second).
    pub progress: bool,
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

fn render_in_pool(scene: &Scene, opts: &RenderOptions) -> (Film, RenderStats) {
    let full = Region::full(scene.image.width, scene.image.height);
    let (film, stats, _complete) = render_rows(scene, opts, full, Hooks::default());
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
    let (film, stats, complete) = pool.install(|| render_rows(scene, opts, region, hooks));
    Ok(complete.then_some((film, stats)))
}

/// The render loop over the rows of a region; the flag says whether every row was rendered.
fn render_rows(
    scene: &Scene,
    opts: &RenderOptions,
    region: Region,
    hooks: Hooks,
) -> (Film, RenderStats, bool) {
    let w = region.width;
    let mut film = Film::new(w, region.height);
    let grid = SampleGrid::new(scene.image.samples);
    let start = Instant::now();
    let primary = AtomicU64::new(0);
    let shadow = AtomicU64::new(0);
    let skipped = AtomicBool::new(false);
    let progress = Progress::new(opts.progress, region.height as u64, start);
    film.rgba
        .par_chunks_mut(w.max(1) as usize)
        .enumerate()
        .for_each(|(j, row)| {
            if hooks.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                skipped.store(true, Ordering::Relaxed);
                return;
            }
            let y = region.y0 + j as u32;
            let mut counts = RayCounts::default();
            for (i, px) in row.iter_mut().enumerate() {
                *px = render_pixel(scene, &grid, region.x0 + i as u32, y, &mut counts);
            }
            primary.fetch_add(counts.primary, Ordering::Relaxed);
            shadow.fetch_add(counts.shadow, Ordering::Relaxed);
            progress.row_done();
            if let Some(f) = hooks.on_row {
                f();
            }
        });
    progress.finish();
    let stats = RenderStats {
        primary_rays: primary.into_inner(),
        shadow_rays: shadow.into_inner(),
        render_time: start.elapsed(),
    };
    (film, stats, !skipped.into_inner())
}

/// Rays cast while rendering some pixels.
#[derive(Clone, Copy, Debug, Default)]
pub struct RayCounts {
    pub primary: u64,
    pub shadow: u64,
}

/// One pixel: the box-filtered average of its samples, and coverage in alpha.
pub fn render_pixel(
    scene: &Scene,
    grid: &SampleGrid,
    x: u32,
    y: u32,
    counts: &mut RayCounts,
) -> [f32; 4] {
    let mut sum = Vec3A::ZERO;
    let mut covered = 0u32;
    for s in 0..grid.n {
        let (fx, fy) = grid.position(x, y, s);
        let ray = scene.camera.ray(fx, fy);
        counts.primary += 1;
        match shade_ray(scene, &ray, counts) {
            Some(terms) => {
                sum += terms.total();
                covered += 1;
            }
            None => sum += scene.image.background,
        }
    }
    let inv = 1.0 / grid.n as f32;
    [sum.x * inv, sum.y * inv, sum.z * inv, covered as f32 * inv]
}

/// The terms of the equation for the first surface along a primary ray, or `None` on a miss.
pub fn shade_ray(scene: &Scene, ray: &Ray, counts: &mut RayCounts) -> Option<Terms> {
    // 1. Closest hit.
    let hit = scene.intersect(ray, f32::INFINITY)?;
    let mut sp = scene.surface(ray, &hit);
    // 2. Two-sided lighting: turn both normals toward the viewer (the geometric normal decides).
    if scene.lighting.two_sided && sp.n_geom.dot(ray.dir) > 0.0 {
        sp.n_geom = -sp.n_geom;
        sp.n_shade = -sp.n_shade;
    }
    // 3. Viewer direction: toward the eye, or OpenGL's infinite viewer.
    let v = if scene.lighting.local_viewer {
        -ray.dir
    } else {
        scene.camera.backward()
    };
    // 4. The equation, with one shadow ray per light where it matters.
    let material = &scene.materials[sp.material as usize];
    let terms = shading::shade(
        &scene.lighting,
        &scene.lights,
        material,
        sp.p,
        sp.n_shade,
        v,
        |i, inc| {
            if !scene.lights[i].shadows {
                return 1.0;
            }
            counts.shadow += 1;
            if shadow_occluder(scene, &sp, scene.lights[i].position(), inc).is_some() {
                0.0
            } else {
                1.0
            }
        },
    );
    Some(terms)
}

/// Traces the shadow ray from `sp` toward a light and returns the blocking object, if any.
pub fn shadow_occluder(
    scene: &Scene,
    sp: &SurfacePoint,
    light_position: Option<Vec3A>,
    inc: &Incident,
) -> Option<u32> {
    let origin = offset_ray_origin(sp.p, sp.p_error, sp.n_geom, inc.l);
    match light_position {
        // Directional: an unbounded ray along l.
        None => scene.occluder(&Ray { origin, dir: inc.l }, f32::INFINITY),
        // Point and spot: a segment that stops just short of the light.
        Some(pos) => {
            let to = pos - origin;
            let dist = to.length();
            if !(dist > 0.0) {
                return None;
            }
            scene.occluder(
                &Ray {
                    origin,
                    dir: to / dist,
                },
                dist * SHADOW_T_MAX_FRACTION,
            )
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
        while rows > 1 && n % rows != 0 {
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
