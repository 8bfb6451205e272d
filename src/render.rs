//! The render loop: options, statistics, regions, and the loop over bands of rows, run in parallel
//! ([`crate::util::parallel`], in a pool built once per render), that hands tiles of pixels to the
//! per-pixel path ([`crate::integrator`]).
//!
//! Deterministic: each pixel depends only on its (x, y) and the scene. Sample positions come from a
//! hash of (x, y, sample index), rows are rendered in parallel but each pixel is summed in sample
//! order, and ray counts are integers, so the image is bit-identical for every thread count.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::aov::Aov;
use crate::error::Error;
use crate::film::Film;
use crate::integrator::variants::RenderPath;
use crate::integrator::{Frame, TileScratch};
use crate::scene::Scene;
use crate::shadows::Illustrate;
use crate::util::parallel::{self, PoolError};
use crate::util::ui::RowProgress;

/// How to run a render.
#[derive(Clone, Debug, Default)]
pub struct RenderOptions {
    /// Worker threads; `None` uses all cores.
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
pub fn render(scene: &Scene, opts: &RenderOptions) -> Result<(Film, RenderStats), PoolError> {
    render_with_path(scene, opts, RenderPath::from_env())
}

/// [`render`] with the per-pixel code chosen explicitly (the general path, or the variant
/// specialised to the scene), regardless of `PHONGRT_GENERAL_PATH`. Both give identical films.
pub fn render_with_path(
    scene: &Scene,
    opts: &RenderOptions,
    path: RenderPath,
) -> Result<(Film, RenderStats), PoolError> {
    let full = Region::full(scene.image.width, scene.image.height);
    let (r, _complete) = parallel::in_pool(opts.threads, || {
        render_rows(scene, opts, full, Hooks::default(), path)
    })?;
    Ok(r.into_film())
}

/// A render as the loop leaves it: the film's RGBA (without layers) and the layer samples
/// interleaved, pixel by pixel.
pub struct Rendered {
    /// R, G, B, A; the film has no layers (they are in `layers`).
    pub film: Film,
    pub layers: InterleavedLayers,
    pub stats: RenderStats,
}

/// Layer samples as the render loop writes them: `channels` values per pixel, row 0 first, in the
/// order of `names` (the EXR channel names); `groups` are the layers asked for, each its name (as
/// `--aov` takes it), its first channel and its channel count.
#[derive(Clone, Debug, Default)]
pub struct InterleavedLayers {
    pub names: Vec<String>,
    pub channels: usize,
    pub groups: Vec<(String, usize, usize)>,
    pub data: Vec<f32>,
}

impl InterleavedLayers {
    /// One plane per EXR channel, as [`Film::layers`] lists them.
    pub fn planes(&self) -> Vec<(String, Vec<f32>)> {
        let nch = self.channels;
        self.names
            .iter()
            .enumerate()
            .map(|(c, name)| {
                (
                    name.clone(),
                    self.data.iter().skip(c).step_by(nch).copied().collect(),
                )
            })
            .collect()
    }
}

impl Rendered {
    /// The film with its layers as planes, and the statistics (what [`render`] returns).
    pub fn into_film(self) -> (Film, RenderStats) {
        let mut film = self.film;
        for (name, plane) in self.layers.planes() {
            film.add_layer(&name, plane)
                .expect("a layout's channel names are unique (Aov::parse_list dedups the layers)");
        }
        (film, self.stats)
    }
}

/// [`render_region`] of the whole image, returning the layers interleaved as computed (no plane per
/// channel is made): for callers that hand the buffers on as they are, such as the Python module.
pub fn render_interleaved(
    scene: &Scene,
    opts: &RenderOptions,
    hooks: Hooks,
) -> Result<Option<Rendered>, PoolError> {
    let full = Region::full(scene.image.width, scene.image.height);
    let (r, complete) = parallel::in_pool(opts.threads, || {
        render_rows(scene, opts, full, hooks, RenderPath::from_env())
    })?;
    Ok(complete.then_some(r))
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
/// (x0 + i, y0 + j), computed by the same per-pixel path as [`render`], so tiles rendered separately
/// join into exactly the untiled image. Returns `Ok(None)` when `hooks.cancel` stopped it early.
/// The region must lie inside the image.
pub fn render_region(
    scene: &Scene,
    opts: &RenderOptions,
    region: Region,
    hooks: Hooks,
) -> Result<Option<(Film, RenderStats)>, PoolError> {
    assert!(
        region.x0 as u64 + region.width as u64 <= scene.image.width as u64
            && region.y0 as u64 + region.height as u64 <= scene.image.height as u64,
        "region {region:?} outside the {}x{} image",
        scene.image.width,
        scene.image.height
    );
    let (r, complete) = parallel::in_pool(opts.threads, || {
        render_rows(scene, opts, region, hooks, RenderPath::from_env())
    })?;
    Ok(complete.then(|| r.into_film()))
}

/// The render loop over the rows of a region; the flag says whether every row was rendered.
fn render_rows(
    scene: &Scene,
    opts: &RenderOptions,
    region: Region,
    hooks: Hooks,
    path: RenderPath,
) -> (Rendered, bool) {
    let start = Instant::now();
    // 1. Per-render work: flat faces and Gouraud vertices, the layer layout, the feature set.
    let frame = Frame::with_path(scene, &opts.aovs, opts.illustrate, path);
    let nch = frame.layout.channels;
    let w = region.width as usize;
    let mut film = Film::new(region.width, region.height);
    film.camera = Some(crate::film::FilmCamera::of(scene));
    // Interleaved layer samples, one chunk per row (at least one element, so rows zip even without layers).
    let row_stride = (w * nch).max(1);
    let mut aov = vec![0.0f32; row_stride * region.height as usize];
    let primary = AtomicU64::new(0);
    let shadow = AtomicU64::new(0);
    let skipped = AtomicBool::new(false);
    let progress = RowProgress::new(opts.progress, region.height as u64, start);
    // 2. Bands of TILE rows in parallel; inside a band, TILE×TILE tiles, so that neighbouring rays
    //    (and their shadow rays) run one after another and find the BVH nodes they share in cache.
    //    Every pixel is still computed on its own: the order changes no bit of the image.
    let band_h = TILE.min(region.height.max(1) as usize);
    parallel::for_each_chunk_pair(
        &mut film.rgba,
        (w * band_h).max(1),
        &mut aov,
        row_stride * band_h,
        |band, rows, aov_rows| {
            if hooks.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
                skipped.store(true, Ordering::Relaxed);
                return;
            }
            let rows_here = rows.len() / w.max(1);
            let mut scratch = TileScratch::new(scene.lights.len());
            let mut coords = Vec::with_capacity(TILE * TILE);
            for x_start in (0..w).step_by(TILE) {
                let x_end = (x_start + TILE).min(w);
                coords.clear();
                for j in 0..rows_here {
                    let y = region.y0 + (band * band_h + j) as u32;
                    for i in x_start..x_end {
                        coords.push((region.x0 + i as u32, y));
                    }
                }
                frame.pixels(&coords, &mut scratch);
                let (rgba, layers) = (scratch.rgba(), scratch.layers());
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
            primary.fetch_add(scratch.counts.primary, Ordering::Relaxed);
            shadow.fetch_add(scratch.counts.shadow, Ordering::Relaxed);
            for _ in 0..rows_here {
                progress.row_done();
                if let Some(f) = hooks.on_row {
                    f();
                }
            }
        },
    );
    progress.finish();
    // 3. The interleaved layer samples (the callers make one plane per EXR channel of them).
    aov.truncate(w * nch * region.height as usize);
    let layers = InterleavedLayers {
        names: frame.layout.names.clone(),
        channels: nch,
        groups: frame
            .layout
            .aovs
            .iter()
            .map(|&(a, first)| (a.name(), first, a.channels().len()))
            .collect(),
        data: aov,
    };
    let stats = RenderStats {
        primary_rays: primary.into_inner(),
        shadow_rays: shadow.into_inner(),
        render_time: start.elapsed(),
    };
    (
        Rendered {
            film,
            layers,
            stats,
        },
        !skipped.into_inner(),
    )
}

/// Side of the square tiles the render loop walks (and the height of the bands it runs in parallel).
const TILE: usize = 8;

/// The most worker threads a command accepts: far beyond any machine's cores, low enough that a typo
/// (`--threads 20000`) cannot spend minutes starting threads that have no rows to render.
pub const MAX_THREADS: usize = parallel::MAX_THREADS;

/// `--threads` must be in 1..=[`MAX_THREADS`].
pub fn check_threads(threads: Option<usize>) -> crate::error::Result<()> {
    match threads {
        Some(0) => Err(Error::Usage("--threads must be at least 1".into())),
        Some(n) if n > MAX_THREADS => Err(Error::Usage(format!(
            "--threads must be at most {MAX_THREADS}, got {n}"
        ))),
        _ => Ok(()),
    }
}
