//! `phongrt compare REFERENCE TEST`: another renderer's image judged against a phongrt reference
//! (see docs/compare.md). The steps: read both images (rendering a scene reference with the
//! layers needed), choose the compared pixels (mask, silhouettes), measure (pixel metrics, FLIP),
//! break the difference down by shadows, check the thresholds, then print and write.
//!
//! Exit codes: 0 the comparison ran and no `--fail` threshold was crossed (warnings may have
//! been); 3 it ran and a `--fail` threshold was crossed (nothing else gives 3); 2 bad input; 1
//! another failure (e.g. writing an output).

pub mod flip;
pub mod inputs;
pub mod metrics;
mod options;
mod outputs;
pub mod shadows;

use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

use crate::error::{Error, Result};
use metrics::Metrics;
pub use options::{CompareOptions, Silhouettes};
use outputs::Maps;
use shadows::Breakdown;

#[derive(Clone, Debug, Serialize)]
struct CheckResult {
    kind: &'static str,
    check: String,
    /// The metric's value (null when the metric is infinite, e.g. PSNR of equal images).
    value: f64,
    triggered: bool,
}

#[derive(Clone, Debug, Serialize)]
struct Exposures {
    start: f32,
    stop: f32,
    count: usize,
}

/// The whole result, as `--json` prints it.
#[derive(Clone, Debug, Serialize)]
struct Report {
    reference: String,
    test: String,
    width: usize,
    height: usize,
    tolerance: f64,
    exposure: f32,
    ppd: f32,
    silhouettes: Silhouettes,
    /// Pixels left out by the mask.
    masked_out: usize,
    silhouette_pixels: Option<usize>,
    flip_hdr_exposures: Exposures,
    metrics: Metrics,
    /// With `--silhouettes apart`: the silhouette pixels' own figures.
    silhouette: Option<Metrics>,
    /// Absent when the reference has no per-light layers.
    shadows: Option<Breakdown>,
    /// Lights whose layers were incomplete in the reference EXR (left out of the breakdown).
    lights_without_layers: Vec<u32>,
    checks: Vec<CheckResult>,
    verdict: &'static str,
    exit_code: u8,
}

/// Runs the comparison; `Err(Error::Threshold)` (exit code 3) when a `--fail` check triggers.
pub fn run(opts: &CompareOptions) -> Result<()> {
    // 1. Inputs (every input error before any work).
    let test_raw = inputs::test_image(&opts.test)?;
    let mask = opts.mask.as_ref().map(|m| inputs::mask(m)).transpose()?;
    let reference = inputs::reference(&opts.reference, &opts.overrides, opts.threads)?;
    let (w, h) = (reference.width, reference.height);
    let size_err = |path: &PathBuf, what: &str, (tw, th): (usize, usize)| {
        Error::input(
            path,
            format!(
                "{what} size {tw}x{th} differs from the reference {}: {w}x{h}",
                reference.path.display()
            ),
        )
    };
    if (test_raw.0, test_raw.1) != (w, h) {
        return Err(size_err(
            &opts.test.path,
            "test image",
            (test_raw.0, test_raw.1),
        ));
    }
    if let (Some((mw, mh, _)), Some(path)) = (&mask, &opts.mask)
        && (*mw, *mh) != (w, h)
    {
        return Err(size_err(path, "mask", (*mw, *mh)));
    }
    let test = test_raw.2;
    let needs_breakdown = opts
        .fail
        .iter()
        .chain(&opts.warn)
        .any(|c| c.metric.contains("shadow") || c.metric == "unexplained");
    if needs_breakdown && reference.lights.is_empty() {
        return Err(Error::input(
            &reference.path,
            "missing layer: a shadow threshold needs light<i>, light<i>.unshadowed, light<i>.ambient \
             and light<i>.shadow for some light (render with --aov, or give the scene)",
        ));
    }
    for c in opts.fail.iter().chain(&opts.warn) {
        if let Some(i) = c
            .metric
            .strip_prefix("light")
            .and_then(|r| r.split_once('.'))
            .map(|(i, _)| i)
            && !reference.lights.iter().any(|l| l.index.to_string() == i)
        {
            return Err(Error::input(
                &reference.path,
                format!("missing layer: `{}` needs the layers of light {i}", c.text),
            ));
        }
    }
    // 2. The compared pixels.
    let n = w * h;
    let in_mask: Vec<bool> = match &mask {
        Some((_, _, m)) => m.clone(),
        None => vec![true; n],
    };
    let silhouette = match (opts.silhouettes, &reference.object) {
        (Silhouettes::Include, _) => None,
        (_, Some(obj)) => Some(silhouette_map(obj, w, h)),
        (_, None) => {
            return Err(Error::input(
                &reference.path,
                "missing layer: --silhouettes exclude/apart needs the object index (object.id; \
                 render with --aov object, or give the scene)",
            ));
        }
    };
    let set: Vec<bool> = (0..n)
        .map(|p| in_mask[p] && !silhouette.as_ref().is_some_and(|s| s[p]))
        .collect();
    // 3. Metrics: FLIP over the whole image (it is spatial), averaged over the set.
    let flip_ldr = flip::ldr(&reference.rgb, &test, w, h, opts.ppd);
    let non_negative = |img: &[inputs::Rgb]| -> Vec<inputs::Rgb> {
        img.iter().map(|p| p.map(|v| v.max(0.0))).collect()
    };
    let (ref_nn, test_nn) = (non_negative(&reference.rgb), non_negative(&test));
    let exposures = flip::Exposures::automatic(&ref_nn);
    let flip_hdr = flip::hdr(&ref_nn, &test_nn, w, h, opts.ppd, exposures);
    let m = |s: &[bool]| {
        metrics::measure(
            &reference.rgb,
            &test,
            w,
            s,
            opts.tolerance,
            &flip_ldr,
            &flip_hdr,
        )
    };
    let main = m(&set);
    let apart = match (opts.silhouettes, &silhouette) {
        (Silhouettes::Apart, Some(s)) => {
            let sset: Vec<bool> = (0..n).map(|p| in_mask[p] && s[p]).collect();
            Some(m(&sset))
        }
        _ => None,
    };
    // 4. The shadow breakdown.
    let breakdown = (!reference.lights.is_empty())
        .then(|| shadows::analyse(&reference, &test, &set, opts.tolerance, &flip_ldr));
    // 5. Checks and verdict.
    let value = |metric: &str| -> f64 {
        match metric {
            "rmse" => main.all.rmse,
            "relmse" => main.all.relmse,
            "max" => main.all.max_abs,
            "psnr" => main.all.psnr_db,
            "over" => main.over_tolerance_percent,
            "flip" => main.flip_ldr,
            "flip_hdr" => main.flip_hdr,
            _ => {
                let b = breakdown.as_ref().expect("checked above");
                match metric {
                    "false_shadow" => b.false_shadow_percent,
                    "missing_shadow" => b.missing_shadow_percent,
                    "unexplained" => b.unexplained_percent,
                    _ => {
                        let (i, what) = metric["light".len()..].split_once('.').expect("parsed");
                        let l = b
                            .lights
                            .iter()
                            .find(|l| l.light.to_string() == i)
                            .expect("checked");
                        if what == "false_shadow" {
                            l.false_shadow.percent_of_image
                        } else {
                            l.missing_shadow.percent_of_image
                        }
                    }
                }
            }
        }
    };
    let mut checks = Vec::new();
    for (kind, list) in [("fail", &opts.fail), ("warn", &opts.warn)] {
        for c in list {
            let v = value(&c.metric);
            checks.push(CheckResult {
                kind,
                check: c.text.clone(),
                value: v,
                triggered: c.triggered(v),
            });
        }
    }
    let failed = checks.iter().any(|c| c.kind == "fail" && c.triggered);
    let warned = checks.iter().any(|c| c.kind == "warn" && c.triggered);
    let verdict = if failed {
        "fail"
    } else if warned {
        "warn"
    } else {
        "pass"
    };
    let report = Report {
        reference: reference.path.display().to_string(),
        test: opts.test.path.display().to_string(),
        width: w,
        height: h,
        tolerance: opts.tolerance,
        exposure: opts.test.exposure,
        ppd: opts.ppd,
        silhouettes: opts.silhouettes,
        masked_out: in_mask.iter().filter(|&&b| !b).count(),
        silhouette_pixels: silhouette
            .as_ref()
            .map(|s| s.iter().filter(|&&b| b).count()),
        flip_hdr_exposures: Exposures {
            start: exposures.start,
            stop: exposures.stop,
            count: exposures.count,
        },
        metrics: main,
        silhouette: apart,
        shadows: breakdown,
        lights_without_layers: reference.incomplete_lights.clone(),
        checks,
        verdict,
        exit_code: if failed { 3 } else { 0 },
    };
    // 6. Outputs (staged, then committed together), then stdout.
    let staged = outputs::stage(
        opts,
        &reference,
        &test,
        &report_maps(&report, &set, silhouette.as_ref(), &flip_ldr, &flip_hdr),
    )?;
    for s in staged {
        s.commit()?;
    }
    if opts.json {
        crate::util::ui::print_out_line(
            &serde_json::to_string_pretty(&report).expect("a report serialises"),
        )?;
    } else {
        crate::util::ui::print_out(&text(&report))?;
    }
    for c in report
        .checks
        .iter()
        .filter(|c| c.kind == "warn" && c.triggered)
    {
        crate::util::ui::print_err(&format!(
            "phongrt: warning: compare: {} (value {})",
            c.check,
            num(c.value)
        ));
    }
    if failed {
        let which: Vec<String> = report
            .checks
            .iter()
            .filter(|c| c.kind == "fail" && c.triggered)
            .map(|c| format!("{} (value {})", c.check, num(c.value)))
            .collect();
        return Err(Error::Threshold(format!(
            "compare: the images differ beyond a threshold: {}",
            which.join(", ")
        )));
    }
    Ok(())
}

fn report_maps<'a>(
    r: &'a Report,
    compared: &'a [bool],
    silhouette: Option<&'a Vec<bool>>,
    flip_ldr: &'a [f32],
    flip_hdr: &'a [f32],
) -> Maps<'a> {
    Maps {
        compared,
        silhouette,
        flip_ldr,
        flip_hdr,
        breakdown: r.shadows.as_ref(),
    }
}

/// Pixels whose object index differs from one of their 8 neighbours' (−1, nothing hit, counts as an
/// object).
fn silhouette_map(obj: &[f32], w: usize, h: usize) -> Vec<bool> {
    let mut s = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let o = obj[y * w + x];
            'n: for dy in -1i64..=1 {
                for dx in -1i64..=1 {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                        continue;
                    }
                    if obj[ny as usize * w + nx as usize] != o {
                        s[y * w + x] = true;
                        break 'n;
                    }
                }
            }
        }
    }
    s
}

fn num(x: f64) -> String {
    crate::cmd::diff::fmt_num(x)
}

/// The text report.
fn text(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "reference = {}, test = {}: {}x{}, {} pixels compared (tolerance {})",
        r.reference,
        r.test,
        r.width,
        r.height,
        r.metrics.pixels,
        num(r.tolerance)
    );
    let table = |s: &mut String, m: &Metrics| {
        let _ = writeln!(
            s,
            "{:<8} {:>10} {:>10} {:>10} {:>9} {:>9}",
            "channel", "RMSE", "relMSE", "max|Δ|", "at(x,y)", "PSNR(dB)"
        );
        for (name, st) in [("R", &m.r), ("G", &m.g), ("B", &m.b), ("all", &m.all)] {
            let at = st
                .max_at
                .map_or("-".to_string(), |[x, y]| format!("{x},{y}"));
            let _ = writeln!(
                s,
                "{:<8} {:>10} {:>10} {:>10} {:>9} {:>9}",
                name,
                num(st.rmse),
                num(st.relmse),
                num(st.max_abs),
                at,
                if st.psnr_db.is_infinite() {
                    "inf".to_string()
                } else {
                    format!("{:.3}", st.psnr_db)
                }
            );
        }
        let _ = writeln!(
            s,
            "over tolerance: {} pixels ({:.3} %); FLIP mean: LDR {:.6}, HDR {:.6}",
            m.over_tolerance, m.over_tolerance_percent, m.flip_ldr, m.flip_hdr
        );
    };
    table(&mut s, &r.metrics);
    if let Some(m) = &r.silhouette {
        let _ = writeln!(s, "silhouettes ({} pixels, reported apart):", m.pixels);
        table(&mut s, m);
    }
    if let Some(b) = &r.shadows {
        let _ = writeln!(
            s,
            "{:<6} {:>12} {:>8} {:>14} {:>8} {:>16} {:>10}",
            "light", "false shadow", "%", "missing shadow", "%", "distance (px)", "boundary"
        );
        for l in &b.lights {
            let d = |w: &shadows::Wrong| {
                w.distance_px
                    .median
                    .map_or("-".to_string(), |m| format!("{:.1}", m))
            };
            let _ = writeln!(
                s,
                "{:<6} {:>12} {:>8.3} {:>14} {:>8.3} {:>16} {:>10}",
                l.light,
                l.false_shadow.pixels,
                l.false_shadow.percent_of_candidates,
                l.missing_shadow.pixels,
                l.missing_shadow.percent_of_candidates,
                format!("{} / {}", d(&l.false_shadow), d(&l.missing_shadow)),
                l.boundary_pixels
            );
        }
        let _ = writeln!(
            s,
            "unexplained by any shadow pattern: {} pixels ({:.3} %)",
            b.unexplained, b.unexplained_percent
        );
    }
    for c in &r.checks {
        let _ = writeln!(
            s,
            "{} {}: {} ({})",
            c.kind,
            c.check,
            num(c.value),
            if c.triggered { "crossed" } else { "ok" }
        );
    }
    let _ = writeln!(s, "verdict: {}", r.verdict);
    s
}
