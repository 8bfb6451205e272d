//! The command line: `phongrt render SCENE -o OUT.exr [--png OUT.png]`, `phongrt batch INPUTS... -o OUTDIR`,
//! `phongrt merge TILES... -o OUT.exr`, `phongrt diff A.exr B.exr [-o D.exr] [--png D.png]` and
//! `phongrt report SCENE [-o DIR] [--reference FILE.exr]` and
//! `phongrt explain SCENE --pixel X,Y [--json] [--figure OUT.png]` and `phongrt sheet DIR -o SHEET.png`.

pub mod batch;
pub mod compare;
pub mod diff;
pub mod explain;
pub mod report;
pub mod sheet;

use clap::{Parser, Subcommand};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use crate::aov::Aov;
use crate::cmd::batch::BatchOptions;
use crate::cmd::batch::tiles::TileGrid;
use crate::cmd::batch::worklist::Shard;
use crate::description::{Overrides, SceneFile};
use crate::error::{Error, Result};
use crate::film;
use crate::render::{Hooks, Region, RenderOptions, check_threads, render_region};
use crate::scene::Scene;
use crate::shadows::Illustrate;
use crate::util::outputs::{check_output, refuse_input_as_output};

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
    ///
    /// Exit code 0 on success; 2 on bad input (scene, OBJ, arguments: nothing is written); 1 on other
    /// failures (e.g. the disk fills up while writing, not enough memory for the job; existing outputs
    /// are left as they were); 130 when stopped by SIGINT, SIGTERM or SIGHUP (nothing is written).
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
        /// Extra EXR layers, added to `[image] aovs` (repeat or separate by commas): emission, ambient,
        /// diffuse, specular, fog, normal, depth, position, object, primitive, material, light<i>,
        /// light<i>.shadow, light<i>.visibility, light<i>.occluder, light<i>.unshadowed,
        /// light<i>.ambient (see docs/layers.md).
        #[arg(long = "aov", value_name = "LAYERS")]
        aovs: Vec<String>,
        /// Write an illustration instead of radiance: `shadows` colours each pixel by its shadow
        /// class, warm yellow = lit, blue = self shadow (the surface faces away from the light),
        /// crimson = cast shadow (another surface blocks it), grey = no light arrives; each colour
        /// shaded by 0.55 + 0.45·|n·v| (see docs/shadows.md).
        #[arg(long, value_name = "WHAT")]
        illustrate: Option<IllustrateWhat>,
        /// With --illustrate: the light to illustrate (default: all lights combined).
        #[arg(long, value_name = "I", requires = "illustrate")]
        light: Option<u32>,
        #[command(flatten)]
        overrides: OverrideArgs,
        /// Exposure of the PNG preview in stops: the preview shows 2^EV × radiance (the EXR is not
        /// changed).
        #[arg(
            long,
            value_name = "EV",
            default_value_t = 0.0,
            allow_negative_numbers = true,
            requires = "png",
            value_parser = parse_exposure
        )]
        exposure: f32,
    },
    /// Render many scenes into a folder, one after another; resumable and shardable (see docs/batch.md).
    ///
    /// Exit code 0: every scene rendered or skipped; 1: a scene failed (the others still render);
    /// 2: bad arguments or inputs (nothing rendered); 130: stopped by SIGINT or SIGTERM.
    Batch {
        /// Scene files (.toml), folders (searched recursively for .toml) and job lists (any other file:
        /// one scene per line, then overrides such as `width=320 height=240 samples=4 output=a.exr`).
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
        /// Output folder (created if missing; its parent must exist). Outputs are OUTDIR/<path of the
        /// scene relative to its input, .toml → .exr>; the summary is OUTDIR/summary.json and .csv.
        #[arg(short, long, value_name = "OUTDIR")]
        output: PathBuf,
        /// Skip items whose output exists, is complete and matches (same hash of scene text, overrides,
        /// OBJ/MTL bytes and phongrt version in its header).
        #[arg(long)]
        skip_existing: bool,
        /// Render only part K of N (K is 0-based: 0..N-1). Item i of the sorted batch goes to shard i mod N.
        #[arg(long, value_name = "K/N")]
        shard: Option<Shard>,
        /// Split every scene into tiles: RxC (R rows by C columns) or N (N horizontal strips). Each tile is
        /// an item (OUTDIR/NAME.tile-ROW-COL.exr); join them with `phongrt merge`.
        #[arg(long, value_name = "RxC|N")]
        tiles: Option<TileGrid>,
        /// Worker threads per scene (default: all cores). The images are identical for every count.
        #[arg(long)]
        threads: Option<usize>,
        #[command(flatten)]
        overrides: OverrideArgs,
    },
    /// Join tile EXRs written by `phongrt batch --tiles` into the full image (bit-identical to the
    /// untiled render). The tiles must be of one image, not overlap, and cover it.
    ///
    /// Exit code 0 on success; 2 on bad input (a tile missing, overlapping or of another image); 1 on
    /// other failures; 130 when stopped by SIGINT, SIGTERM or SIGHUP (nothing is written).
    Merge {
        /// The tile EXRs (e.g. out/big.tile-*.exr).
        #[arg(required = true)]
        tiles: Vec<PathBuf>,
        /// The merged EXR.
        #[arg(short, long)]
        output: PathBuf,
        /// Also write an 8-bit sRGB PNG preview here.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Join the summary.json files of a batch's shards into one, naming missing, failed and
    /// interrupted shards (see docs/batch.md, "Beyond one machine").
    ///
    /// Exit code 0: every shard present and every item rendered or skipped; 1: the batch is incomplete
    /// (the joined summary is written all the same); 2: bad input (a file that is not a summary, shards
    /// of different batches, a shard given twice); 130: stopped by SIGINT, SIGTERM or SIGHUP (nothing
    /// is written).
    Summary {
        /// The shards' summaries (e.g. out/summary.shard-*.json).
        #[arg(required = true)]
        summaries: Vec<PathBuf>,
        /// The joined summary (JSON).
        #[arg(short, long)]
        output: PathBuf,
    },
    /// Compare two EXRs: per-channel RMSE, max |A-B| (and where) and PSNR on stdout; optionally the
    /// signed difference A - B as an EXR and a diverging colour map as a PNG (see docs/diff-and-report.md).
    ///
    /// Exit code 0 whenever the comparison ran, however different the images; 2 on bad input (a file
    /// that cannot be read, different sizes or channel names).
    Diff {
        /// The reference image (PSNR's peak is taken from it).
        a: PathBuf,
        /// The image compared with it.
        b: PathBuf,
        /// Write the signed difference A - B here (float32, A's channel names).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Write a diverging colour map of mean(R,G,B) of A minus that of B here: orange/red where A > B,
        /// blue where A < B, light grey where equal.
        #[arg(long)]
        png: Option<PathBuf>,
        /// The colour map shows t = k * difference, clamped to [-1, 1] (default: k = 1 / max |difference|).
        #[arg(long, value_name = "k", allow_negative_numbers = true)]
        scale: Option<f64>,
    },
    /// Speed against error: render the scene as a sweep (shading flat / gouraud / phong on every mesh ×
    /// 1, 4, 16, 64 spp, plus phong at 1 spp with shadow rays off), compare each run with a reference and
    /// write DIR/report.md, DIR/report.csv and DIR/report.png (see docs/diff-and-report.md).
    ///
    /// Exit code 0 on success; 2 on bad input (scene, reference, output folder); 1 on other failures.
    Report {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Output folder (created if missing; its parent must exist). Default: ./report-<scene stem>/.
        #[arg(short, long, value_name = "DIR")]
        output: Option<PathBuf>,
        /// Compare with this EXR (R, G, B; the scene's size) instead of rendering phong at 256 spp.
        #[arg(long, value_name = "FILE.exr")]
        reference: Option<PathBuf>,
        /// Worker threads per render (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Also write each run's image as DIR/<run>.exr (e.g. gouraud-16spp.exr).
        #[arg(long)]
        keep_images: bool,
        /// Image size; replaces `[image] width` and `height` (the sweep sets samples and shading).
        #[arg(long, value_name = "WxH", value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// Set any key of the scene description before the sweep, as for `render`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Print a shell completion script to stdout, e.g.
    /// `phongrt completions bash > ~/.local/share/bash-completion/completions/phongrt`.
    Completions {
        /// The shell.
        shell: CompletionShell,
    },
    /// Print the manual page (roff) to stdout, e.g. `phongrt man > phongrt.1 && man ./phongrt.1`;
    /// with a command's name, that command's page (`phongrt man render > phongrt-render.1`).
    Man {
        /// A command (render, batch, explain, …); without it, the page of phongrt itself.
        command: Option<String>,
    },
    /// Explain one pixel term by term: the ray through its centre (as a 1-spp render), the hit, and
    /// the lighting equation with every number substituted, light by light (see docs/explain.md). The numbers are the image's own.
    Explain {
        /// The scene file (TOML).
        scene: PathBuf,
        /// The pixel, `X,Y` (0,0 is the top-left one).
        #[arg(long, value_name = "X,Y", allow_hyphen_values = true)]
        pixel: String,
        /// Print one JSON object instead of the text.
        #[arg(long)]
        json: bool,
        /// Also draw the image with n, v, l_i and h_i (or r_i) at the point into this PNG.
        #[arg(long, value_name = "OUT.png")]
        figure: Option<PathBuf>,
        /// Image size; replaces `[image] width` and `height` (the pixel is of the resized image).
        #[arg(long, value_name = "WxH", value_parser = parse_size)]
        size: Option<(u32, u32)>,
        /// Set any key of the scene description first, as for `render`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Print a scene's phongrt description (TOML) to stdout: for a glTF file (.gltf, .glb) what the
    /// mapping makes of it (docs/gltf.md), which renders to the same pixels as the file itself; for a
    /// TOML file, the file.
    Describe {
        /// The scene file (.gltf, .glb or .toml).
        scene: PathBuf,
        /// glTF options only, e.g. gltf.camera=NAME|INDEX|frame (other overrides apply when rendering).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// A labelled contact sheet (PNG) of the EXRs under a folder, e.g. the lecture deck rendered by
    /// `phongrt batch scenes/lecture/deck.txt -o deck` (see docs/lecture.md).
    Sheet {
        /// The folder of EXRs (searched recursively; tiles in order of their paths).
        dir: PathBuf,
        /// The sheet PNG.
        #[arg(short, long)]
        output: PathBuf,
        /// Tiles per row.
        #[arg(long, default_value_t = 6)]
        columns: u32,
        /// Width of a tile's cell in pixels (images are shrunk to fit, never enlarged).
        #[arg(long, default_value_t = 320)]
        tile_width: u32,
        /// Add a difference tile A − B (names: paths below DIR without .exr); may be repeated.
        #[arg(long, value_name = "A,B", value_parser = crate::cmd::sheet::parse_pair)]
        diff: Vec<(String, String)>,
    },
    /// Judge another renderer's image against a phongrt reference: pixel metrics, FLIP, and which
    /// light's shadow it got wrong (false and missing shadows); thresholds for CI (see
    /// docs/compare.md).
    ///
    /// Exit code 0: compared, no --fail threshold crossed (--warn ones may be); 3: compared, and
    /// the images differ beyond a --fail threshold (nothing else gives 3); 2: bad input (a file that
    /// cannot be read, sizes that differ, a missing layer, a NaN in an image); 1: other failures.
    Compare {
        /// The reference: a phongrt EXR (its layers are used when present) or a scene (.toml),
        /// rendered here with every layer the comparison needs.
        reference: PathBuf,
        /// The image to judge: an EXR (R, G, B or --layer) or a PNG/JPEG (sRGB unless --linear).
        test: PathBuf,
        /// For an EXR test image: compare this layer (e.g. `diffuse` reads diffuse.R/G/B).
        #[arg(long, value_name = "NAME")]
        layer: Option<String>,
        /// A PNG/JPEG test image holds linear values, not sRGB.
        #[arg(long)]
        linear: bool,
        /// Multiply the test image by 2^EV before comparing.
        #[arg(
            long,
            value_name = "EV",
            default_value_t = 0.0,
            allow_negative_numbers = true
        )]
        exposure: f32,
        /// Compare only where this PNG/JPEG is white (grey value at least one half).
        #[arg(long, value_name = "MASK.png")]
        mask: Option<PathBuf>,
        /// Silhouette pixels (the reference's object index changes): include, exclude, or apart
        /// (measured on their own). exclude and apart need the object layer.
        #[arg(long, value_name = "HOW", default_value = "include")]
        silhouettes: crate::cmd::compare::Silhouettes,
        /// A pixel is over the tolerance when its largest channel |test - reference| exceeds this.
        #[arg(long, value_name = "T", default_value_t = 0.01)]
        tolerance: f64,
        /// Exit 3 when METRIC crosses VALUE, e.g. 'rmse>0.01', 'psnr<30', 'flip>0.05',
        /// 'light0.false_shadow>0.5' (repeatable; see docs/compare.md for the metrics).
        #[arg(long, value_name = "METRIC>VALUE", value_parser = crate::cmd::compare::metrics::Check::parse)]
        fail: Vec<crate::cmd::compare::metrics::Check>,
        /// Exit 3 when more than P percent of the pixels are over the tolerance ('over>P').
        #[arg(long, value_name = "P")]
        fail_percent: Option<f64>,
        /// Like --fail, but only warn (exit code unchanged).
        #[arg(long, value_name = "METRIC>VALUE", value_parser = crate::cmd::compare::metrics::Check::parse)]
        warn: Vec<crate::cmd::compare::metrics::Check>,
        /// Warn when more than P percent of the pixels are over the tolerance.
        #[arg(long, value_name = "P")]
        warn_percent: Option<f64>,
        /// FLIP's pixels per degree of visual angle (default: 67.02, a 0.7 m wide 4K monitor at 0.7 m).
        #[arg(long)]
        ppd: Option<f32>,
        /// Print every figure and the verdict as one JSON object instead of the text.
        #[arg(long)]
        json: bool,
        /// Write the per-pixel layers here (EXR): difference, FLIP, per-light verdicts and distances.
        #[arg(short, long, value_name = "OUT.exr")]
        output: Option<PathBuf>,
        /// Write the colour-coded breakdown here (PNG; legend in docs/compare.md).
        #[arg(long, value_name = "OUT.png")]
        png: Option<PathBuf>,
        /// Worker threads for a scene reference's render.
        #[arg(long)]
        threads: Option<usize>,
        #[command(flatten)]
        overrides: OverrideArgs,
    },
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    // Before any thread exists: every pool bounded by --threads (whatever RAYON_NUM_THREADS says),
    // and a write past `ulimit -f` an I/O error instead of death by SIGXFSZ.
    let threads = match &cli.command {
        Command::Render { threads, .. }
        | Command::Batch { threads, .. }
        | Command::Report { threads, .. }
        | Command::Compare { threads, .. } => *threads,
        _ => None,
    };
    crate::util::parallel::bound_pools(threads);
    crate::util::interrupt::ignore_file_size_signal();
    match cli.command {
        Command::Render {
            scene,
            output,
            png,
            threads,
            aovs,
            illustrate,
            light,
            overrides,
            exposure,
        } => render_command(
            &scene,
            &overrides.overrides()?,
            output,
            png.map(|p| (p, exposure)),
            threads,
            &aovs,
            illustrate.map(|_| light),
        ),
        Command::Batch {
            inputs,
            output,
            skip_existing,
            shard,
            tiles,
            threads,
            overrides,
        } => crate::cmd::batch::run_batch(&BatchOptions {
            inputs,
            outdir: output,
            skip_existing,
            shard: shard.unwrap_or_default(),
            tiles,
            threads,
            overrides: overrides.overrides()?,
        }),
        Command::Merge { tiles, output, png } => {
            crate::cmd::batch::tiles::run_merge(&tiles, &output, png.as_deref())
        }
        Command::Summary { summaries, output } => {
            crate::cmd::batch::join::run_summary(&summaries, &output)
        }
        Command::Report {
            scene,
            output,
            reference,
            threads,
            keep_images,
            size,
            set,
        } => {
            check_threads(threads)?;
            crate::cmd::report::run(&crate::cmd::report::ReportOptions {
                overrides: OverrideArgs {
                    samples: None,
                    size,
                    set,
                }
                .overrides()?,
                scene,
                outdir: output,
                reference,
                threads,
                keep_images,
            })
        }
        Command::Completions { shell } => print_help_file(Some(shell)),
        Command::Man { command } => print_man(command.as_deref()),
        Command::Describe { scene, set } => describe(&scene, &set),
        Command::Explain {
            scene,
            pixel,
            json,
            figure,
            size,
            set,
        } => crate::cmd::explain::run(
            &scene,
            &OverrideArgs {
                samples: None,
                size,
                set,
            }
            .overrides()?,
            &pixel,
            json,
            figure.as_deref(),
        ),
        Command::Sheet {
            dir,
            output,
            columns,
            tile_width,
            diff,
        } => crate::cmd::sheet::run(&crate::cmd::sheet::SheetOptions {
            dir,
            output,
            columns,
            tile_width,
            diffs: diff,
        }),
        Command::Compare {
            reference,
            test,
            layer,
            linear,
            exposure,
            mask,
            silhouettes,
            tolerance,
            mut fail,
            fail_percent,
            mut warn,
            warn_percent,
            ppd,
            json,
            output,
            png,
            threads,
            overrides,
        } => {
            if !(tolerance >= 0.0 && tolerance.is_finite()) {
                return Err(Error::Usage(format!(
                    "--tolerance {tolerance}: must be finite and >= 0"
                )));
            }
            if !exposure.is_finite() {
                return Err(Error::Usage(format!(
                    "--exposure {exposure}: must be finite"
                )));
            }
            let ppd = ppd.unwrap_or_else(crate::cmd::compare::flip::default_ppd);
            if !(ppd > 0.0 && ppd.is_finite()) {
                return Err(Error::Usage(format!("--ppd {ppd}: must be finite and > 0")));
            }
            for (p, list, flag) in [
                (fail_percent, &mut fail, "--fail-percent"),
                (warn_percent, &mut warn, "--warn-percent"),
            ] {
                if let Some(p) = p {
                    let c = crate::cmd::compare::metrics::Check::parse(&format!("over>{p}"))
                        .map_err(|m| Error::Usage(format!("{flag}: {m}")))?;
                    list.push(c);
                }
            }
            if let Some(p) = &output {
                check_output(p, "exr")?;
            }
            if let Some(p) = &png {
                check_output(p, "png")?;
            }
            let mut inputs = vec![reference.clone(), test.clone()];
            inputs.extend(mask.iter().cloned());
            for out in output.iter().chain(&png) {
                refuse_input_as_output(out, &inputs)?;
            }
            crate::cmd::compare::run(&crate::cmd::compare::CompareOptions {
                reference,
                overrides: overrides.overrides()?,
                threads,
                test: crate::cmd::compare::inputs::TestSpec {
                    path: test,
                    layer: layer.unwrap_or_default(),
                    linear,
                    exposure,
                },
                mask,
                silhouettes,
                tolerance,
                fail,
                warn,
                ppd,
                json,
                output,
                png,
            })
        }
        Command::Diff {
            a,
            b,
            output,
            png,
            scale,
        } => {
            if let Some(p) = &output {
                check_output(p, "exr")?;
            }
            if let Some(p) = &png {
                check_output(p, "png")?;
            }
            let inputs = [a.clone(), b.clone()];
            for out in output.iter().chain(&png) {
                refuse_input_as_output(out, &inputs)?;
            }
            crate::cmd::diff::run(&crate::cmd::diff::DiffOptions {
                a,
                b,
                output,
                png,
                scale,
            })
        }
    }
}

/// The shells `phongrt completions` writes for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum CompletionShell {
    Bash,
    Zsh,
    Fish,
}

/// Writes the completion script for `shell` or the man page to stdout.
fn print_help_file(what: Option<CompletionShell>) -> Result<()> {
    use clap::CommandFactory;
    use std::io::Write;
    let mut cmd = Cli::command();
    // Generated into memory first: the generators panic on a failed write (a closed pipe).
    let mut text = Vec::new();
    match what {
        Some(shell) => {
            let shell = match shell {
                CompletionShell::Bash => clap_complete::Shell::Bash,
                CompletionShell::Zsh => clap_complete::Shell::Zsh,
                CompletionShell::Fish => clap_complete::Shell::Fish,
            };
            clap_complete::generate(shell, &mut cmd, "phongrt", &mut text);
        }
        None => clap_mangen::Man::new(cmd)
            .render(&mut text)
            .map_err(|e| Error::io("<stdout>", e))?,
    }
    let mut out = std::io::stdout().lock();
    out.write_all(&text)
        .and_then(|()| out.flush())
        .map_err(|e| Error::io("<stdout>", e))
}

/// Writes the man page of phongrt, or of its command `name` (titled `phongrt-NAME`, as git's and
/// cargo's subcommand pages are), to stdout; an unknown name is a usage error listing the commands.
fn print_man(name: Option<&str>) -> Result<()> {
    use clap::CommandFactory;
    use std::io::Write;
    let Some(name) = name else {
        return print_help_file(None);
    };
    let mut cmd = Cli::command();
    cmd.build();
    let Some(sub) = cmd.find_subcommand(name) else {
        let names: Vec<&str> = cmd.get_subcommands().map(|c| c.get_name()).collect();
        return Err(Error::Usage(format!(
            "man: no command '{name}'; commands: {}",
            names.join(", ")
        )));
    };
    // Built as a subcommand of phongrt, its display name is `phongrt-NAME`: the page's title.
    let mut text = Vec::new();
    clap_mangen::Man::new(sub.clone())
        .render(&mut text)
        .map_err(|e| Error::io("<stdout>", e))?;
    let mut out = std::io::stdout().lock();
    out.write_all(&text)
        .and_then(|()| out.flush())
        .map_err(|e| Error::io("<stdout>", e))
}

/// What `--illustrate` can show.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum IllustrateWhat {
    /// Lit, self-shadowed and cast-shadowed regions in distinct colours.
    Shadows,
}

/// `phongrt describe`: the description's text, checked (a glTF file is read and its description
/// compiled, so that what is printed is known to render).
fn describe(scene_path: &std::path::Path, set: &[String]) -> Result<()> {
    let mut ov = Overrides::default();
    for s in set {
        ov.set(s).map_err(Error::Usage)?;
    }
    let (_, rest) = ov.split_table("gltf");
    if !rest.is_empty() {
        return Err(Error::Usage(format!(
            "describe: only gltf.* options are applied here (got {}); give the others to render",
            rest.canonical()
        )));
    }
    let file = SceneFile::load_with(scene_path, &ov)?;
    Scene::compile(&file)?;
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(file.text.as_bytes())
        .map_err(|e| Error::io("stdout", e))?;
    Ok(())
}

/// Changes to the scene description, for `render` and `batch` (see `overrides.rs`).
#[derive(Debug, Default, clap::Args)]
pub struct OverrideArgs {
    /// Samples per pixel; replaces `[image] samples`.
    #[arg(long, value_name = "N")]
    samples: Option<u32>,
    /// Image size; replaces `[image] width` and `height` (e.g. --size 64x48 for a quick preview).
    #[arg(long, value_name = "WxH", value_parser = parse_size)]
    size: Option<(u32, u32)>,
    /// Set any key of the scene description: a TOML key path and a TOML value, e.g.
    /// camera.fov_y=20, image.shading=gouraud, 'light[1].diffuse=[1,0,0]', 'object[2].material="red"'
    /// ([[table]] entries are numbered from 0 in file order). Repeatable; applied in order, after
    /// --size and --samples, and checked like the file itself.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
}

impl OverrideArgs {
    /// The overrides in the order they apply: --size, --samples, then each --set.
    pub fn overrides(&self) -> Result<Overrides> {
        let mut ov = Overrides::default();
        if let Some((w, h)) = self.size {
            ov.size(w, h);
        }
        if let Some(n) = self.samples {
            ov.samples(n);
        }
        for s in &self.set {
            ov.set(s).map_err(Error::Usage)?;
        }
        Ok(ov)
    }
}

/// The most stops `--exposure` takes either way: 2^±64 keeps every preview value inside f32.
pub const MAX_EXPOSURE: f32 = 64.0;

/// `--exposure EV`: a finite number of stops within ±[`MAX_EXPOSURE`] (`nan`, `inf` and `1e39`
/// would make the preview all black or all white).
fn parse_exposure(s: &str) -> std::result::Result<f32, String> {
    let ev: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}`: expected a number of stops, e.g. 1 or -0.5"))?;
    if !ev.is_finite() || ev.abs() > MAX_EXPOSURE {
        return Err(format!(
            "`{s}`: the exposure must be a finite number of stops in [-{MAX_EXPOSURE}, {MAX_EXPOSURE}]"
        ));
    }
    Ok(ev)
}

/// `64x48` → (64, 48).
fn parse_size(s: &str) -> std::result::Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}`: expected WIDTHxHEIGHT, e.g. 64x48"))?;
    let dim = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("`{s}`: expected WIDTHxHEIGHT with whole numbers, e.g. 64x48"))
    };
    Ok((dim(w)?, dim(h)?))
}

fn render_command(
    scene_path: &Path,
    overrides: &Overrides,
    output: Option<PathBuf>,
    png: Option<(PathBuf, f32)>,
    threads: Option<usize>,
    aov_args: &[String],
    illustrate: Option<Option<u32>>,
) -> Result<()> {
    // SIGINT, SIGTERM and SIGHUP stop the render between rows and before any output is committed.
    crate::util::interrupt::install();
    // 1. Load and compile (all input errors surface here, before anything is written).
    crate::cmd::batch::joblist::refuse_job_list_as_scene(scene_path, "render")?;
    let t0 = std::time::Instant::now();
    let file = SceneFile::load_with(scene_path, overrides)?;
    let mut scene = Scene::compile(&file)?;
    scene.stats.load_time = t0.elapsed().saturating_sub(scene.stats.build_time);
    // What the render reads: the scene file and its objects' files (OBJ, glTF).
    let mut inputs = vec![scene_path.to_path_buf()];
    inputs.extend(
        file.desc
            .objects
            .iter()
            .filter_map(|o| o.get_ref().file.as_ref().map(|rel| file.resolve(rel))),
    );
    let aovs = Aov::parse_list(aov_args.iter().map(String::as_str), scene.lights.len())
        .map_err(|m| Error::Usage(format!("--aov: {m}")))?;
    for w in crate::scene::lint::warnings(&scene, &aovs) {
        crate::util::ui::print_err(&format!("phongrt: warning: {}: {w}", scene_path.display()));
    }
    if let Some(Some(i)) = illustrate
        && i as usize >= scene.lights.len()
    {
        return Err(Error::input(
            scene_path,
            format!(
                "--light {i}: the scene has {} light(s), numbered from 0",
                scene.lights.len()
            ),
        ));
    }
    let output = output
        .or_else(|| scene.image.output.clone())
        .ok_or_else(|| {
            let why = if png.is_some() {
                "no output file: the render's output is the HDR float EXR and --png is only an 8-bit preview of it; pass -o OUT.exr as well (or set [image] output)"
            } else {
                "no output file: pass -o OUT.exr or set [image] output"
            };
            Error::input(scene_path, why)
        })?;
    check_output(&output, "exr")?;
    if let Some((p, _)) = &png {
        check_output(p, "png")?;
        if crate::util::outputs::same_file(p, &output) || p == &output {
            return Err(Error::input(
                p,
                "--png names the same file as the EXR output",
            ));
        }
    }
    for out in std::iter::once(&output).chain(png.as_ref().map(|(p, _)| p)) {
        refuse_input_as_output(out, &inputs)?;
    }
    check_threads(threads)?;
    let mut header = film::header(Some(scene_path), Some(scene.image.samples));
    header.extend(scene.provenance().iter().cloned());
    if !overrides.is_empty() {
        header.push(("phongrt.overrides".to_string(), overrides.canonical()));
    }
    film::check_header(&header).map_err(|m| Error::input(scene_path, m))?;
    let layer_channels: usize = scene
        .image
        .aovs
        .iter()
        .chain(&aovs)
        .map(|a| a.channels().len())
        .sum();
    crate::util::limits::check_memory(
        scene_path,
        &format!(
            "rendering {}x{} with {layer_channels} layer channels",
            scene.image.width, scene.image.height
        ),
        crate::util::limits::image_bytes(
            scene.image.width,
            scene.image.height,
            layer_channels,
            png.is_some(),
        ),
    )?;
    // 2. Render.
    let opts = RenderOptions {
        threads,
        progress: std::io::stderr().is_terminal(),
        aovs,
        illustrate: illustrate.map(|light| Illustrate { light }),
    };
    let full = Region::full(scene.image.width, scene.image.height);
    let hooks = Hooks {
        cancel: Some(&crate::util::interrupt::CANCEL),
        on_row: None,
    };
    let interrupted = || Error::Interrupted("interrupted: nothing was written".into());
    let (film, stats) = render_region(&scene, &opts, full, hooks)
        .map_err(|e| Error::Usage(format!("cannot start worker threads: {e}")))?
        .ok_or_else(interrupted)?;
    // 3. Write: both files are staged; a signal until then removes them (dropping a Staged does).
    // They are committed together: a PNG that cannot be moved into place puts the old EXR back.
    let mut staged = vec![film::stage_exr(&output, &film, &header)?];
    if let Some((p, ev)) = &png {
        staged.push(film::stage_png_exposed(p, &film, *ev)?);
    }
    if crate::util::interrupt::requested() {
        return Err(interrupted());
    }
    film::commit_all(staged)?;
    // 4. One line of statistics, with a warning when some pixels came out infinite or NaN.
    let nonfinite = film.nonfinite_pixels();
    if nonfinite > 0 {
        crate::util::ui::print_err(&format!(
            "phongrt: warning: {}: {nonfinite} pixels are infinite or NaN (values beyond f32's range); see {}",
            scene_path.display(),
            output.display()
        ));
    }
    let s = &scene.stats;
    let mut skipped = String::new();
    if s.degenerate_skipped + s.duplicates_skipped > 0 {
        skipped = format!(
            " ({} degenerate, {} duplicate skipped)",
            s.degenerate_skipped, s.duplicates_skipped
        );
    }
    if nonfinite > 0 {
        skipped += &format!(", {nonfinite} non-finite pixels");
    }
    crate::util::ui::print_err(&format!(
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
    ));
    Ok(())
}
