//! `phongrt report SCENE`: speed against error. Renders the scene as a sweep — shading flat / Gouraud /
//! Phong (on every mesh) × 1, 4, 16, 64 samples per pixel, plus Phong at 1 spp with every light's shadow
//! rays off — and compares each run with a reference (Phong at 256 spp, or `--reference FILE.exr`).
//!
//! Error is measured over R, G and B together with [`crate::diff::compare`], i.e. exactly `phongrt
//! diff`'s RMSE, PSNR (peak = max |reference|) and max |reference − run|; alpha is not compared.
//!
//! Outputs, all staged before any is committed (so an existing report is replaced whole or not at all):
//! `DIR/report.md` (a header and a table), `DIR/report.csv` (one row per run), `DIR/report.png` (a
//! log–log plot of render seconds against RMSE, drawn with plotters), and with `--keep-images` each
//! run's EXR (`DIR/<run>.exr`).

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::diff::{self, fmt_num};
use crate::error::{Error, Result};
use crate::film::{self, ExrData, Film, Staged};
use crate::material::ShadingMode;
use crate::render::{Hooks, Region, RenderOptions, RenderStats, render_region};
use crate::scene::Scene;
use crate::scene_file::{ObjectKindDesc, Overrides, SceneFile};

/// The shading methods of the sweep, in plot and table order.
pub const SHADINGS: [ShadingMode; 3] =
    [ShadingMode::Flat, ShadingMode::Gouraud, ShadingMode::Phong];
/// Samples per pixel of the sweep.
pub const SAMPLES: [u32; 4] = [1, 4, 16, 64];
/// Samples per pixel of the rendered reference (Phong shading, shadows as in the scene).
pub const REFERENCE_SAMPLES: u32 = 256;
/// Runs that render faster than this are repeated (see [`MAX_REPEATS`]) and the fastest time is kept:
/// on a shared machine the minimum of a few renders is far steadier than one.
pub const REPEAT_BELOW: Duration = Duration::from_secs(1);
/// At most this many renders of one run, and no more repeats once they add up to [`REPEAT_BUDGET`].
pub const MAX_REPEATS: u32 = 5;
pub const REPEAT_BUDGET: Duration = Duration::from_secs(1);
/// The plot's size in pixels.
pub const PLOT_SIZE: (u32, u32) = (900, 600);

/// What `phongrt report` was asked to do.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    pub scene: PathBuf,
    /// `--size` and `--set` (applied before the sweep's own samples and shading).
    pub overrides: crate::scene_file::Overrides,
    /// The output folder; default `./report-<scene file stem>/`.
    pub outdir: Option<PathBuf>,
    /// A reference image to compare with instead of rendering Phong at 256 spp.
    pub reference: Option<PathBuf>,
    pub threads: Option<usize>,
    /// Also write each run's EXR into the output folder.
    pub keep_images: bool,
}

/// One configuration of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSpec {
    /// Applied to every mesh (analytic spheres and planes are always Phong-shaded).
    pub shading: ShadingMode,
    pub samples: u32,
    /// false: every light's `shadows` is turned off; true: as in the scene.
    pub shadows: bool,
    /// The rendered reference.
    pub reference: bool,
}

impl RunSpec {
    /// The run's name: the CSV's `run` column and the stem of its EXR, e.g. `gouraud-16spp`,
    /// `phong-1spp-noshadows`, `reference-phong-256spp`.
    pub fn name(&self) -> String {
        let mut s = format!("{}-{}spp", shading_name(self.shading), self.samples);
        if !self.shadows {
            s.push_str("-noshadows");
        }
        if self.reference {
            s.insert_str(0, "reference-");
        }
        s
    }
}

/// The lower-case name of a shading method, as in scene files.
pub fn shading_name(m: ShadingMode) -> &'static str {
    match m {
        ShadingMode::Flat => "flat",
        ShadingMode::Gouraud => "gouraud",
        ShadingMode::Phong => "phong",
    }
}

/// The sweep, in order: every shading × samples with shadows as in the scene, then Phong at 1 spp with
/// shadows off. (The rendered reference comes before these; see [`reference_spec`].)
pub fn sweep() -> Vec<RunSpec> {
    let mut v = Vec::new();
    for shading in SHADINGS {
        for samples in SAMPLES {
            v.push(RunSpec {
                shading,
                samples,
                shadows: true,
                reference: false,
            });
        }
    }
    v.push(RunSpec {
        shading: ShadingMode::Phong,
        samples: 1,
        shadows: false,
        reference: false,
    });
    v
}

/// The rendered reference: Phong, [`REFERENCE_SAMPLES`] spp, shadows as in the scene.
pub fn reference_spec() -> RunSpec {
    RunSpec {
        shading: ShadingMode::Phong,
        samples: REFERENCE_SAMPLES,
        shadows: true,
        reference: true,
    }
}

/// One row of the report.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    pub spec: RunSpec,
    /// Seconds of the render loop (the fastest of the repeats, see [`REPEAT_BELOW`]).
    pub render_s: f64,
    /// How many times the run was rendered.
    pub repeats: u32,
    pub primary_rays: u64,
    pub shadow_rays: u64,
    /// Error against the reference over R, G, B (`None` when no finite sample pair exists).
    pub rmse: Option<f64>,
    /// dB; infinite when RMSE is 0.
    pub psnr: Option<f64>,
    pub max_abs: f64,
}

impl RunResult {
    pub fn rays(&self) -> u64 {
        self.primary_rays + self.shadow_rays
    }

    pub fn mrays_per_s(&self) -> f64 {
        self.rays() as f64 / self.render_s.max(1e-9) / 1e6
    }
}

/// What the report says about the scene and the setup.
#[derive(Clone, Debug)]
pub struct ReportInfo {
    pub scene: PathBuf,
    pub width: u32,
    pub height: u32,
    pub triangles: usize,
    pub meshes: usize,
    pub lights: usize,
    pub shadow_lights: usize,
    /// The scene file's own samples and default mesh shading (the report overrides both).
    pub scene_samples: u32,
    pub scene_shading: ShadingMode,
    /// Threads the machine offers, and the threads each render used.
    pub machine_threads: usize,
    pub threads: usize,
    /// `None`: rendered (Phong, 256 spp); `Some(path)`: read from this file.
    pub reference_file: Option<PathBuf>,
}

/// The R, G, B planes of an image as an [`ExrData`] (what the error is measured over).
fn rgb_of_film(film: &Film) -> ExrData {
    let plane = |c: usize| film.rgba.iter().map(|p| p[c]).collect::<Vec<f32>>();
    ExrData {
        width: film.width as usize,
        height: film.height as usize,
        channels: vec![
            ("B".to_string(), plane(2)),
            ("G".to_string(), plane(1)),
            ("R".to_string(), plane(0)),
        ],
        attributes: Vec::new(),
    }
}

/// Reads a reference EXR: it must have channels R, G and B and the scene's size.
fn read_reference(path: &Path, width: u32, height: u32, scene: &Path) -> Result<ExrData> {
    let data = film::read_exr(path)?;
    let mut channels = Vec::new();
    for name in ["B", "G", "R"] {
        match data.channel(name) {
            Some(p) => channels.push((name.to_string(), p.to_vec())),
            None => {
                let names: Vec<&str> = data.channels.iter().map(|(n, _)| n.as_str()).collect();
                return Err(Error::input(
                    path,
                    format!(
                        "--reference needs channels R, G and B; this image has {}",
                        if names.is_empty() {
                            "none".to_string()
                        } else {
                            names.join(", ")
                        }
                    ),
                ));
            }
        }
    }
    if (data.width, data.height) != (width as usize, height as usize) {
        return Err(Error::input(
            path,
            format!(
                "--reference is {}x{}, but the scene {} renders {}x{}",
                data.width,
                data.height,
                scene.display(),
                width,
                height
            ),
        ));
    }
    Ok(ExrData {
        width: data.width,
        height: data.height,
        channels,
        attributes: Vec::new(),
    })
}

/// The default output folder: `report-<scene file stem>` in the current folder.
pub fn default_outdir(scene: &Path) -> PathBuf {
    let stem = scene
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "scene".to_string());
    PathBuf::from(format!("report-{stem}"))
}

/// The progress display: an indicatif bar (work = samples × rows) when stderr is a terminal, plain
/// lines (one per finished run) otherwise.
struct Ui {
    bar: Option<indicatif::ProgressBar>,
}

impl Ui {
    fn new(total: u64) -> Ui {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(total);
            if let Ok(style) =
                indicatif::ProgressStyle::with_template("{bar:40} {percent:>3}% {msg} (ETA {eta})")
            {
                bar.set_style(style);
            }
            bar
        });
        Ui { bar }
    }

    fn start(&self, msg: String) {
        if let Some(b) = &self.bar {
            b.set_message(msg);
        }
    }

    fn inc(&self, n: u64) {
        if let Some(b) = &self.bar {
            b.inc(n);
        }
    }

    fn line(&self, s: String) {
        match &self.bar {
            Some(b) => b.println(s),
            None => eprintln!("{s}"),
        }
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

/// The scene of one run: the user's overrides, then the run's settings, applied to the description
/// (samples; shading of `[image]` and of every mesh object; every light's shadows when they are off;
/// no layers), and compiled.
fn configure(
    file: &SceneFile,
    base: &Overrides,
    spec: &RunSpec,
    meshes: &[usize],
) -> Result<Scene> {
    let mut ov = base.clone();
    let origin = format!("report run {}", spec.name());
    let shading = shading_name(spec.shading);
    let mut add = |key: String, value: &str| {
        ov.add(&origin, &key, value)
            .map_err(|m| Error::input(&file.path, m))
    };
    add("image.samples".into(), &spec.samples.to_string())?;
    add("image.shading".into(), &format!("\"{shading}\""))?;
    add("image.aovs".into(), "[]")?;
    for &o in meshes {
        add(format!("object[{o}].shading"), &format!("\"{shading}\""))?;
    }
    if !spec.shadows {
        for i in 0..file.desc.lights.len() {
            add(format!("light[{i}].shadows"), "false")?;
        }
    }
    Scene::compile(&SceneFile::parse_with(&file.path, file.text.clone(), &ov)?)
}

/// Renders the scene as configured, reporting finished rows to `on_row`.
fn render_once(
    scene: &Scene,
    threads: Option<usize>,
    on_row: Option<&(dyn Fn() + Sync)>,
) -> Result<(Film, RenderStats)> {
    let opts = RenderOptions {
        threads,
        progress: false,
        ..Default::default()
    };
    let full = Region::full(scene.image.width, scene.image.height);
    let hooks = Hooks {
        cancel: None,
        on_row,
    };
    render_region(scene, &opts, full, hooks)
        .map_err(|e| Error::Usage(format!("cannot start worker threads: {e}")))?
        .ok_or_else(|| Error::Usage("render was cancelled".into()))
}

/// Runs `phongrt report`.
pub fn run(opts: &ReportOptions) -> Result<()> {
    if opts.threads == Some(0) {
        return Err(Error::Usage("--threads must be at least 1".into()));
    }
    // 1. Inputs: the scene, the reference file, the output folder (all checked before rendering).
    let file = SceneFile::load_with(&opts.scene, &opts.overrides)?;
    let scene = Scene::compile(&file)?;
    let (width, height) = (scene.image.width, scene.image.height);
    let reference_file = opts
        .reference
        .as_deref()
        .map(|p| read_reference(p, width, height, &opts.scene))
        .transpose()?;
    let outdir = opts
        .outdir
        .clone()
        .unwrap_or_else(|| default_outdir(&opts.scene));
    crate::outputs::prepare_outdir(&outdir)?;

    // Mesh objects take the run's shading; spheres and planes keep Phong shading.
    let meshes: Vec<usize> = (file.desc.objects.iter().enumerate())
        .filter(|(_, o)| o.get_ref().kind == ObjectKindDesc::Mesh)
        .map(|(i, _)| i)
        .collect();
    let shadows: Vec<bool> = scene.lights.iter().map(|l| l.shadows).collect();
    let machine_threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let info = ReportInfo {
        scene: opts.scene.clone(),
        width,
        height,
        triangles: scene.triangle_count(),
        meshes: meshes.len(),
        lights: scene.lights.len(),
        shadow_lights: shadows.iter().filter(|&&s| s).count(),
        scene_samples: scene.image.samples,
        scene_shading: scene.image.shading,
        machine_threads,
        threads: opts.threads.unwrap_or(machine_threads),
        reference_file: opts.reference.clone(),
    };
    // 2. Renders: the reference first (when rendered), then the sweep.
    let mut specs = Vec::new();
    if reference_file.is_none() {
        specs.push(reference_spec());
    }
    specs.extend(sweep());
    let total: u64 = specs
        .iter()
        .map(|s| u64::from(s.samples) * u64::from(height))
        .sum();
    let ui = Ui::new(total);
    let mut staged: Vec<Staged> = Vec::new();
    let mut reference = reference_file;
    let mut results = Vec::with_capacity(specs.len());
    for (k, spec) in specs.iter().enumerate() {
        let scene = configure(&file, &opts.overrides, spec, &meshes)?;
        ui.start(spec.name());
        let samples = u64::from(spec.samples);
        let on_row = || ui.inc(samples);
        let (film, first) = render_once(&scene, opts.threads, Some(&on_row))?;
        let mut best = first.render_time;
        let mut spent = first.render_time;
        let mut repeats = 1;
        while best < REPEAT_BELOW && spent < REPEAT_BUDGET && repeats < MAX_REPEATS {
            let (_, s) = render_once(&scene, opts.threads, None)?;
            best = best.min(s.render_time);
            spent += s.render_time;
            repeats += 1;
        }
        let image = rgb_of_film(&film);
        if opts.keep_images {
            let mut header = film::header(Some(&opts.scene), None);
            header.push(("phongrt.report.run".to_string(), spec.name()));
            let path = outdir.join(format!("{}.exr", spec.name()));
            staged.push(film::stage_exr(&path, &film, &header)?);
        }
        drop(film);
        let reference = reference.get_or_insert_with(|| image.clone());
        let cmp = diff::compare(reference, &image);
        let result = RunResult {
            spec: *spec,
            render_s: best.as_secs_f64(),
            repeats,
            primary_rays: first.primary_rays,
            shadow_rays: first.shadow_rays,
            rmse: cmp.all.rmse,
            psnr: cmp.all.psnr,
            max_abs: cmp.all.max_abs,
        };
        ui.line(format!(
            "phongrt report: {}/{} {}: render {:.4} s, {:.2} Mrays/s, RMSE {}",
            k + 1,
            specs.len(),
            spec.name(),
            result.render_s,
            result.mrays_per_s(),
            result.rmse.map_or("n/a".to_string(), fmt_num),
        ));
        results.push(result);
    }
    ui.finish();

    // 3. Outputs: stage all, then commit all.
    let md = markdown(&info, &results);
    let md_path = outdir.join("report.md");
    let csv_path = outdir.join("report.csv");
    let png_path = outdir.join("report.png");
    let csv_text = csv(&results);
    let png_bytes =
        plot(&info, &results).map_err(|m| Error::io(&png_path, std::io::Error::other(m)))?;
    staged.push(film::stage_bytes(&md_path, md.as_bytes())?);
    staged.push(film::stage_bytes(&csv_path, csv_text.as_bytes())?);
    staged.push(film::stage_png_rgb8(
        &png_path,
        PLOT_SIZE.0,
        PLOT_SIZE.1,
        &png_bytes,
    )?);
    for s in staged {
        s.commit()?;
    }
    print!("{md}");
    eprintln!(
        "phongrt report: wrote {}, {} and {}",
        md_path.display(),
        csv_path.display(),
        png_path.display()
    );
    Ok(())
}

/// PSNR for tables: "inf" when the images are equal, else two decimals.
fn fmt_psnr(p: Option<f64>) -> String {
    match p {
        None => "n/a".to_string(),
        Some(p) if p.is_infinite() => "inf".to_string(),
        Some(p) => format!("{p:.2}"),
    }
}

/// The CSV columns.
pub const CSV_COLUMNS: [&str; 14] = [
    "run",
    "shading",
    "samples",
    "shadows",
    "reference",
    "render_s",
    "repeats",
    "rays",
    "primary_rays",
    "shadow_rays",
    "mrays_per_s",
    "rmse",
    "psnr_db",
    "max_abs_error",
];

/// `report.csv`: a header line, then one line per run; numbers in full precision (Rust's shortest
/// round-trip form), PSNR `inf` for equal images, empty where a value does not exist.
pub fn csv(results: &[RunResult]) -> String {
    let mut s = CSV_COLUMNS.join(",");
    s.push('\n');
    for r in results {
        let opt = |v: Option<f64>| match v {
            None => String::new(),
            Some(x) if x.is_infinite() => "inf".to_string(),
            Some(x) => x.to_string(),
        };
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            r.spec.name(),
            shading_name(r.spec.shading),
            r.spec.samples,
            r.spec.shadows,
            r.spec.reference,
            r.render_s,
            r.repeats,
            r.rays(),
            r.primary_rays,
            r.shadow_rays,
            r.mrays_per_s(),
            opt(r.rmse),
            opt(r.psnr),
            r.max_abs,
        );
    }
    s
}

/// Runs that cannot be drawn on the log–log plot (RMSE 0 or undefined).
fn undrawable(results: &[RunResult]) -> Vec<&RunResult> {
    results
        .iter()
        .filter(|r| !r.rmse.is_some_and(|e| e > 0.0) || r.render_s <= 0.0)
        .collect()
}

/// `report.md`: a header naming the scene, the resolution, the machine's threads and the reference,
/// notes, and the table.
pub fn markdown(info: &ReportInfo, results: &[RunResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# phongrt report: `{}`\n", info.scene.display());
    let _ = writeln!(
        s,
        "- Scene: `{}`, {}x{} pixels, {} mesh object(s) with {} triangles, {} light(s) ({} casting shadows). \
         The scene's own settings ({} spp, {} shading) are overridden by each run.",
        info.scene.display(),
        info.width,
        info.height,
        info.meshes,
        info.triangles,
        info.lights,
        info.shadow_lights,
        info.scene_samples,
        shading_name(info.scene_shading),
    );
    let _ = writeln!(
        s,
        "- Machine: {} hardware thread(s); every render used {} thread(s). phongrt {}.",
        info.machine_threads,
        info.threads,
        env!("CARGO_PKG_VERSION")
    );
    match &info.reference_file {
        None => {
            let _ = writeln!(
                s,
                "- Reference: Phong shading, {REFERENCE_SAMPLES} spp, shadows as in the scene, rendered by this \
                 report (row `{}`; its error is 0 by definition).",
                reference_spec().name()
            );
        }
        Some(p) => {
            let _ = writeln!(
                s,
                "- Reference: the image `{}` (`--reference`).",
                p.display()
            );
        }
    }
    let _ = writeln!(
        s,
        "- Error: over R, G and B together, as `phongrt diff` defines it: RMSE = sqrt(mean((ref − run)²)), \
         PSNR = 20·log10(max |ref| / RMSE) dB, max = max |ref − run|. Alpha is not compared."
    );
    let _ = writeln!(
        s,
        "- Render seconds: the render loop alone (as on `phongrt render`'s stats line); runs under {} s are \
         repeated (at most {MAX_REPEATS} renders, no more once they add up to {} s) and the fastest is kept. Mrays/s = rays / render seconds.",
        REPEAT_BELOW.as_secs_f64(),
        REPEAT_BUDGET.as_secs_f64(),
    );
    let _ = writeln!(
        s,
        "- Shading applies to every mesh (overriding per-object `shading`); analytic spheres and planes are \
         always Phong-shaded. `shadows = off`: every light's shadow rays are turned off."
    );
    if info.meshes == 0 {
        let _ = writeln!(
            s,
            "- **This scene has no meshes**, so flat, Gouraud and Phong shading render the same image: \
             their rows differ only by timing noise."
        );
    }
    if info.shadow_lights == 0 {
        let _ = writeln!(
            s,
            "- **No light casts shadows** in this scene, so the `shadows = off` run equals Phong at 1 spp."
        );
    }
    let left_out: Vec<String> = undrawable(results)
        .iter()
        .map(|r| format!("`{}`", r.spec.name()))
        .collect();
    let _ = writeln!(
        s,
        "- Plot (`report.png`): render seconds against RMSE, both logarithmic, one line per shading method \
         with a point per sample count. {}",
        if left_out.is_empty() {
            "Every run is drawn.".to_string()
        } else {
            format!(
                "Left out, because RMSE = 0 cannot be drawn on a log axis: {}.",
                left_out.join(", ")
            )
        }
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| run | shading | spp | shadows | render s | rays | Mrays/s | RMSE | PSNR dB | max abs error |"
    );
    let _ = writeln!(s, "|---|---|--:|---|--:|--:|--:|--:|--:|--:|");
    for r in results {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {:.4} | {} | {:.2} | {} | {} | {} |",
            r.spec.name(),
            shading_name(r.spec.shading),
            r.spec.samples,
            if r.spec.shadows { "on" } else { "off" },
            r.render_s,
            r.rays(),
            r.mrays_per_s(),
            r.rmse.map_or("n/a".to_string(), fmt_num),
            fmt_psnr(r.psnr),
            fmt_num(r.max_abs),
        );
    }
    s
}

/// The font every text of the plot is drawn with (DejaVu Sans, shipped in assets/fonts with its licence).
static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");

pub(crate) fn register_font() -> std::result::Result<(), String> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| {
        plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT)
            .is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err("cannot load the plot font".to_string())
    }
}

/// The colour of a shading method's line.
fn colour(m: ShadingMode) -> plotters::style::RGBColor {
    match m {
        ShadingMode::Flat => plotters::style::RGBColor(200, 70, 40),
        ShadingMode::Gouraud => plotters::style::RGBColor(40, 140, 70),
        ShadingMode::Phong => plotters::style::RGBColor(40, 90, 200),
    }
}

/// `[lo, hi]` widened by a factor on both sides in log space (and made non-empty).
fn log_range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for v in values {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && lo > 0.0) {
        return None;
    }
    if hi / lo < 10.0 {
        // At least one decade, so the axis gets labels.
        let mid = (lo * hi).sqrt();
        lo = mid / 10f64.sqrt();
        hi = mid * 10f64.sqrt();
    }
    Some((lo / 1.5, hi * 1.5))
}

/// Draws `report.png` as 8-bit RGB bytes of [`PLOT_SIZE`].
pub fn plot(info: &ReportInfo, results: &[RunResult]) -> std::result::Result<Vec<u8>, String> {
    use plotters::prelude::*;
    register_font()?;
    let e = |e: &dyn std::fmt::Display| e.to_string();
    let (w, h) = PLOT_SIZE;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(|x| e(&x))?;
        let drawable: Vec<&RunResult> = results
            .iter()
            .filter(|r| r.rmse.is_some_and(|e| e > 0.0) && r.render_s > 0.0)
            .collect();
        let xr = log_range(drawable.iter().map(|r| r.render_s)).unwrap_or((1e-3, 1.0));
        let yr = log_range(drawable.iter().filter_map(|r| r.rmse)).unwrap_or((1e-3, 1.0));
        let name = info.scene.file_name().map_or_else(
            || info.scene.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        let caption = format!(
            "{name}, {}x{}: render time against error (reference: {})",
            info.width,
            info.height,
            match &info.reference_file {
                None => format!("phong, {REFERENCE_SAMPLES} spp"),
                Some(p) => p.file_name().map_or_else(
                    || p.display().to_string(),
                    |n| n.to_string_lossy().into_owned()
                ),
            }
        );
        let mut chart = ChartBuilder::on(&root)
            .caption(caption, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(72)
            .build_cartesian_2d((xr.0..xr.1).log_scale(), (yr.0..yr.1).log_scale())
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .x_desc("render time (s)")
            .y_desc("RMSE against the reference (R, G, B)")
            .x_label_formatter(&|v| fmt_num(*v))
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style(("sans-serif", 14))
            .axis_desc_style(("sans-serif", 16))
            .light_line_style(RGBColor(235, 235, 235))
            .bold_line_style(RGBColor(210, 210, 210))
            .draw()
            .map_err(|x| e(&x))?;
        for m in SHADINGS {
            let pts: Vec<(f64, f64, u32)> = drawable
                .iter()
                .filter(|r| r.spec.shading == m && r.spec.shadows && !r.spec.reference)
                .filter_map(|r| r.rmse.map(|e| (r.render_s, e, r.spec.samples)))
                .collect();
            let c = colour(m);
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|&(x, y, _)| (x, y)),
                    c.stroke_width(2),
                ))
                .map_err(|x| e(&x))?
                .label(shading_name(m))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|&(x, y, spp)| {
                    EmptyElement::at((x, y))
                        + Circle::new((0, 0), 4, c.filled())
                        + Text::new(
                            format!("{spp} spp"),
                            (6, -16),
                            ("sans-serif", 13).into_font().color(&c),
                        )
                }))
                .map_err(|x| e(&x))?;
        }
        let off: Vec<(f64, f64)> = drawable
            .iter()
            .filter(|r| !r.spec.shadows)
            .filter_map(|r| r.rmse.map(|e| (r.render_s, e)))
            .collect();
        if !off.is_empty() {
            let grey = RGBColor(90, 90, 90);
            chart
                .draw_series(off.iter().map(|&p| {
                    EmptyElement::at(p)
                        + Cross::new((0, 0), 6, grey.stroke_width(2))
                        + Text::new(
                            "no shadows",
                            (8, 4),
                            ("sans-serif", 13).into_font().color(&grey),
                        )
                }))
                .map_err(|x| e(&x))?
                .label("phong 1 spp, shadow rays off")
                .legend(move |(x, y)| Cross::new((x + 10, y), 5, grey.stroke_width(2)));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .label_font(("sans-serif", 14))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .draw()
            .map_err(|x| e(&x))?;
        if drawable.is_empty() {
            root.draw(&Text::new(
                "no run has a non-zero error to plot",
                (w as i32 / 2 - 150, h as i32 / 2),
                ("sans-serif", 18).into_font(),
            ))
            .map_err(|x| e(&x))?;
        }
        root.present().map_err(|x| e(&x))?;
    }
    Ok(buf)
}
