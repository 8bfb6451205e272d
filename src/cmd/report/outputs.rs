//! What a finished `phongrt report` sweep is written as: `report.md` (a header on the scene, the
//! machine, the reference and the definitions, then one table row per run), `report.csv` (one line per
//! run, numbers in full precision) and the content of `report.png` (render seconds against RMSE, one
//! line per shading method), which [`crate::util::plot`] draws.

use std::fmt::Write as _;

use crate::cmd::diff::fmt_num;
use crate::cmd::report::sweep::{
    MAX_REPEATS, REFERENCE_SAMPLES, REPEAT_BELOW, REPEAT_BUDGET, ReportInfo, RunResult, SHADINGS,
    reference_spec, shading_name,
};
use crate::material::ShadingMode;
use crate::util::plot::{self, Crosses, Line, LogLogChart, Rgb};

/// The size of `report.png` in pixels.
pub const PLOT_SIZE: (u32, u32) = (900, 600);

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
            r.render_s(),
            r.repeats,
            r.rays(),
            r.stats.primary_rays,
            r.stats.shadow_rays,
            r.mrays_per_s(),
            opt(r.error.rmse),
            opt(r.error.psnr),
            r.error.max_abs,
        );
    }
    s
}

/// Whether a run can be drawn on the log–log plot (a positive RMSE and render time).
fn drawable(r: &RunResult) -> bool {
    r.error.rmse.is_some_and(|e| e > 0.0) && r.render_s() > 0.0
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
    let left_out: Vec<String> = (results.iter())
        .filter(|r| !drawable(r))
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
            r.render_s(),
            r.rays(),
            r.mrays_per_s(),
            r.error.rmse.map_or("n/a".to_string(), fmt_num),
            fmt_psnr(r.error.psnr),
            fmt_num(r.error.max_abs),
        );
    }
    s
}

/// The colour of a shading method's line.
fn colour(m: ShadingMode) -> Rgb {
    match m {
        ShadingMode::Flat => Rgb(200, 70, 40),
        ShadingMode::Gouraud => Rgb(40, 140, 70),
        ShadingMode::Phong => Rgb(40, 90, 200),
    }
}

/// A file's name without its folders (the whole path where it has no name).
fn file_name(p: &std::path::Path) -> String {
    p.file_name().map_or_else(
        || p.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Draws `report.png` as 8-bit RGB bytes of [`PLOT_SIZE`]: one line per shading method through its
/// runs with shadows (a labelled point per sample count), the run without shadows as a cross.
pub fn plot(info: &ReportInfo, results: &[RunResult]) -> std::result::Result<Vec<u8>, String> {
    let drawable: Vec<&RunResult> = results.iter().filter(|r| drawable(r)).collect();
    let x_range = plot::log_range(drawable.iter().map(|r| r.render_s())).unwrap_or((1e-3, 1.0));
    let y_range =
        plot::log_range(drawable.iter().filter_map(|r| r.error.rmse)).unwrap_or((1e-3, 1.0));
    let reference = match &info.reference_file {
        None => format!("phong, {REFERENCE_SAMPLES} spp"),
        Some(p) => file_name(p),
    };
    let lines = SHADINGS
        .iter()
        .map(|&m| Line {
            legend: shading_name(m).to_string(),
            colour: colour(m),
            points: (drawable.iter())
                .filter(|r| r.spec.shading == m && r.spec.shadows && !r.spec.reference)
                .filter_map(|r| {
                    let label = format!("{} spp", r.spec.samples);
                    r.error.rmse.map(|e| (r.render_s(), e, label))
                })
                .collect(),
        })
        .collect();
    let crosses = Crosses {
        legend: "phong 1 spp, shadow rays off".to_string(),
        label: "no shadows".to_string(),
        colour: Rgb(90, 90, 90),
        points: (drawable.iter())
            .filter(|r| !r.spec.shadows)
            .filter_map(|r| r.error.rmse.map(|e| (r.render_s(), e)))
            .collect(),
    };
    plot::log_log_chart(&LogLogChart {
        size: PLOT_SIZE,
        caption: format!(
            "{}, {}x{}: render time against error (reference: {reference})",
            file_name(&info.scene),
            info.width,
            info.height,
        ),
        x_desc: "render time (s)",
        y_desc: "RMSE against the reference (R, G, B)",
        x_range,
        y_range,
        tick: &fmt_num,
        lines,
        crosses,
        note: drawable
            .is_empty()
            .then_some("no run has a non-zero error to plot"),
    })
}
