//! The command line: `phongrt render SCENE -o OUT.exr [--png OUT.png]`.

use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::film;
use crate::render::{RenderOptions, render};
use crate::scene::Scene;

/// phongrt: OpenGL-style Phong local illumination with cast and self shadows, ray traced, HDR output.
#[derive(Debug, Parser)]
#[command(name = "phongrt", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a scene file to a float32 EXR (and optionally an sRGB PNG preview).
    Render {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Output EXR; overrides `[image] output`.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Also write an 8-bit sRGB PNG preview here.
        #[arg(long)]
        png: Option<PathBuf>,
        /// Worker threads (default: all cores). The image is identical for every count.
        #[arg(long)]
        threads: Option<usize>,
    },
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render {
            scene,
            output,
            png,
            threads,
        } => render_command(&scene, output, png, threads),
    }
}

fn render_command(
    scene_path: &Path,
    output: Option<PathBuf>,
    png: Option<PathBuf>,
    threads: Option<usize>,
) -> Result<()> {
    // 1. Load and compile (all input errors surface here, before anything is written).
    let scene = Scene::load(scene_path)?;
    let output = output
        .or_else(|| scene.image.output.clone())
        .ok_or_else(|| {
            Error::input(
                scene_path,
                "no output file: pass -o OUT.exr or set [image] output",
            )
        })?;
    check_output(&output, "exr")?;
    if let Some(p) = &png {
        check_output(p, "png")?;
    }
    if threads == Some(0) {
        return Err(Error::Usage("--threads must be at least 1".into()));
    }
    // 2. Render.
    let opts = RenderOptions {
        threads,
        progress: std::io::stderr().is_terminal(),
    };
    let (film, stats) = render(&scene, &opts)
        .map_err(|e| Error::Usage(format!("cannot start worker threads: {e}")))?;
    // 3. Write.
    let header = vec![
        (
            "phongrt.version".to_string(),
            format!("phongrt {}", env!("CARGO_PKG_VERSION")),
        ),
        (
            "phongrt.scene".to_string(),
            scene_path.display().to_string(),
        ),
        (
            "phongrt.samples".to_string(),
            scene.image.samples.to_string(),
        ),
    ];
    let staged_exr = film::stage_exr(&output, &film, &header)?;
    let staged_png = png
        .as_deref()
        .map(|p| film::stage_png(p, &film))
        .transpose()?;
    staged_exr.commit()?;
    if let Some(p) = staged_png {
        p.commit()?;
    }
    // 4. One line of statistics.
    let s = &scene.stats;
    let mut skipped = String::new();
    if s.degenerate_skipped + s.duplicates_skipped > 0 {
        skipped = format!(
            " ({} degenerate, {} duplicate skipped)",
            s.degenerate_skipped, s.duplicates_skipped
        );
    }
    eprintln!(
        "phongrt: {}x{}, {} spp, {} rays ({} primary, {} shadow), {} triangles{skipped}, load {:.3} s, build {:.3} s, render {:.3} s, {:.2} Mrays/s",
        scene.image.width,
        scene.image.height,
        scene.image.samples,
        stats.rays(),
        stats.primary_rays,
        stats.shadow_rays,
        s.triangles,
        s.load_time.as_secs_f64(),
        s.build_time.as_secs_f64(),
        stats.render_time.as_secs_f64(),
        stats.mrays_per_s(),
    );
    Ok(())
}

/// An output path must have the expected extension and an existing folder.
fn check_output(path: &Path, ext: &str) -> Result<()> {
    if path
        .as_os_str()
        .to_string_lossy()
        .ends_with(std::path::MAIN_SEPARATOR)
    {
        return Err(Error::input(
            path,
            "output path ends in a path separator; give a file name",
        ));
    }
    let ok = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case(ext));
    if !ok {
        return Err(Error::input(
            path,
            format!("output file must end in .{ext}"),
        ));
    }
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(Error::input(
            path,
            format!("output folder {} does not exist", dir.display()),
        ));
    }
    if path.is_dir() {
        return Err(Error::input(path, "output path is a folder"));
    }
    Ok(())
}
