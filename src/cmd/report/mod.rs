//! `phongrt report SCENE`: speed against error. Renders the scene as a sweep — shading flat / Gouraud /
//! Phong (on every mesh) × 1, 4, 16, 64 samples per pixel, plus Phong at 1 spp with every light's shadow
//! rays off — and compares each run with a reference (Phong at 256 spp, or `--reference FILE.exr`).
//!
//! Error is measured over R, G and B together with [`crate::cmd::diff::compare`], i.e. exactly `phongrt
//! diff`'s RMSE, PSNR (peak = max |reference|) and max |reference − run|; alpha is not compared.
//!
//! Outputs, all staged before any is committed (so an existing report is replaced whole or not at all):
//! `DIR/report.md` (a header and a table), `DIR/report.csv` (one row per run), `DIR/report.png` (a
//! log–log plot of render seconds against RMSE), and with `--keep-images` each run's EXR
//! (`DIR/<run>.exr`); their content is made in [`crate::cmd::report::outputs`]. SIGINT, SIGTERM and SIGHUP
//! stop the sweep (exit code 130): the staged files are removed, an existing report is left as it
//! was, and an output folder the report created is removed again.

pub mod outputs;
pub mod sweep;

use std::path::{Path, PathBuf};

use crate::cmd::diff::{self, fmt_num};
use crate::cmd::report::sweep::{
    MAX_REPEATS, REPEAT_BELOW, REPEAT_BUDGET, ReportInfo, RunResult, RunSpec, reference_spec,
    shading_name, sweep,
};
use crate::description::{ObjectKindDesc, Overrides, SceneFile};
use crate::error::{Error, Result};
use crate::film::{self, ExrData, Film, Staged};
use crate::render::{Hooks, Region, RenderOptions, RenderStats, render_region};
use crate::scene::Scene;
use crate::util::ui::ReportProgress;
use outputs::PLOT_SIZE;

/// What `phongrt report` was asked to do.
#[derive(Clone, Debug)]
pub struct ReportOptions {
    pub scene: PathBuf,
    /// `--size` and `--set` (applied before the sweep's own samples and shading).
    pub overrides: crate::description::Overrides,
    /// The output folder; default `./report-<scene file stem>/`.
    pub outdir: Option<PathBuf>,
    /// A reference image to compare with instead of rendering Phong at 256 spp.
    pub reference: Option<PathBuf>,
    pub threads: Option<usize>,
    /// Also write each run's EXR into the output folder.
    pub keep_images: bool,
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
        cancel: Some(&crate::util::interrupt::CANCEL),
        on_row,
    };
    render_region(scene, &opts, full, hooks)
        .map_err(|e| Error::Usage(format!("cannot start worker threads: {e}")))?
        .ok_or_else(interrupted)
}

/// A report stopped by a signal: its staged files are removed, nothing is written.
fn interrupted() -> Error {
    Error::Interrupted("interrupted: no report was written".into())
}

/// The output folder while this run is the one that created it: removed again when dropped (if still
/// empty, i.e. after the staged files are gone), so that a report that fails or is stopped leaves no
/// folder behind; [`CreatedFolder::keep`] once the report is written.
struct CreatedFolder(Option<PathBuf>);

impl CreatedFolder {
    fn keep(mut self) {
        self.0 = None;
    }
}

impl Drop for CreatedFolder {
    fn drop(&mut self) {
        if let Some(dir) = &self.0 {
            let _ = std::fs::remove_dir(dir);
        }
    }
}

/// Runs `phongrt report`.
pub fn run(opts: &ReportOptions) -> Result<()> {
    // SIGINT, SIGTERM and SIGHUP stop the sweep between image rows and before any output is committed.
    crate::util::interrupt::install();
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
    let existed = outdir.is_dir();
    crate::util::outputs::prepare_outdir(&outdir)?;
    let created = CreatedFolder((!existed).then(|| outdir.clone()));
    // No output may be one of the inputs (the scene, the reference), however it is spelled.
    let mut inputs = vec![opts.scene.clone()];
    inputs.extend(opts.reference.clone());
    let mut outputs: Vec<PathBuf> = ["report.md", "report.csv", "report.png"]
        .iter()
        .map(|n| outdir.join(n))
        .collect();
    if opts.keep_images {
        outputs.extend(
            sweep()
                .iter()
                .map(|s| outdir.join(format!("{}.exr", s.name()))),
        );
    }
    for out in &outputs {
        crate::util::outputs::refuse_input_as_output(out, &inputs)?;
    }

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
    let ui = ReportProgress::new(total);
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
            stats: RenderStats {
                render_time: best,
                ..first
            },
            repeats,
            error: cmp.all,
        };
        ui.line(format!(
            "phongrt report: {}/{} {}: render {:.4} s, {:.2} Mrays/s, RMSE {}",
            k + 1,
            specs.len(),
            spec.name(),
            result.render_s(),
            result.mrays_per_s(),
            result.error.rmse.map_or("n/a".to_string(), fmt_num),
        ));
        results.push(result);
    }
    ui.finish();

    // 3. Outputs: stage all, then commit all.
    let md = outputs::markdown(&info, &results);
    let md_path = outdir.join("report.md");
    let csv_path = outdir.join("report.csv");
    let png_path = outdir.join("report.png");
    let csv_text = outputs::csv(&results);
    let png_bytes = outputs::plot(&info, &results)
        .map_err(|m| Error::io(&png_path, std::io::Error::other(m)))?;
    staged.push(film::stage_bytes(&md_path, md.as_bytes())?);
    staged.push(film::stage_bytes(&csv_path, csv_text.as_bytes())?);
    staged.push(film::stage_png_rgb8(
        &png_path,
        PLOT_SIZE.0,
        PLOT_SIZE.1,
        &png_bytes,
    )?);
    if crate::util::interrupt::requested() {
        return Err(interrupted());
    }
    for s in staged {
        s.commit()?;
    }
    created.keep();
    crate::util::ui::print_out(&md)?;
    crate::util::ui::print_err(&format!(
        "phongrt report: wrote {}, {} and {}",
        md_path.display(),
        csv_path.display(),
        png_path.display()
    ));
    Ok(())
}
