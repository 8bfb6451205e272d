//! `phongrt diff A.exr B.exr`: per-channel error statistics of two EXRs, a signed difference EXR and a
//! diverging-colour-map PNG. The definitions (see docs/diff-and-report.md):
//!
//! - Samples are compared in f64. A pair where A's or B's sample is NaN or ±infinity is *non-finite*: it
//!   is counted, and left out of RMSE, max and PSNR (so one bad sample cannot turn a table into NaN).
//! - RMSE = sqrt(Σ (a − b)² / n) over the n finite pairs of the channel ("all": of every channel).
//! - max = max |a − b|, at the first pixel in row-major order (top-left first) that reaches it.
//! - PSNR = 20·log10(peak / RMSE) dB, peak = max |a| over A's finite samples of the channel (1 when that
//!   is 0); infinite when RMSE = 0. Not symmetric in A and B: A is the reference.
//! - The difference EXR holds A − B per channel (f32 arithmetic, so non-finite inputs give IEEE results).
//! - The PNG maps d = mean(A.R, A.G, A.B) − mean(B.R, B.G, B.B) (or the only channel of a one-channel
//!   image) through t = clamp(k·d, −1, 1) to a two-sided ramp: light grey at 0, orange then red for
//!   t > 0 (A brighter), light then deep blue for t < 0; black where d is not finite.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::film::{self, ExrData};

/// What `phongrt diff` was asked to do.
#[derive(Clone, Debug)]
pub struct DiffOptions {
    pub a: PathBuf,
    pub b: PathBuf,
    /// The signed difference EXR (A − B).
    pub output: Option<PathBuf>,
    /// The colour-map PNG.
    pub png: Option<PathBuf>,
    /// The PNG's scale k (t = k·d); default 1 / max |d|.
    pub scale: Option<f64>,
}

/// The statistics of one channel (or of all channels together).
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelStats {
    pub name: String,
    /// Number of finite pairs compared.
    pub count: usize,
    /// Number of pairs left out because A's or B's sample is NaN or infinite.
    pub non_finite: usize,
    /// `None` when no finite pair exists.
    pub rmse: Option<f64>,
    pub max_abs: f64,
    /// Pixel (x, y) of the first maximum, and its channel (for the "all" row); `None` when max is 0.
    pub max_at: Option<(usize, usize, String)>,
    /// Max |a| over A's finite samples, or 1 when that is 0.
    pub peak: f64,
    /// `f64::INFINITY` when RMSE is 0; `None` when no finite pair exists.
    pub psnr: Option<f64>,
}

/// The comparison of two images: one entry per channel, sorted by name, and the "all" entry.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub width: usize,
    pub height: usize,
    pub channels: Vec<ChannelStats>,
    pub all: ChannelStats,
}

/// Accumulates one row of the table.
struct Acc {
    sum_sq: f64,
    count: usize,
    non_finite: usize,
    max_abs: f64,
    max_at: Option<(usize, usize, String)>,
    peak: f64,
}

impl Acc {
    fn new() -> Acc {
        Acc {
            sum_sq: 0.0,
            count: 0,
            non_finite: 0,
            max_abs: 0.0,
            max_at: None,
            peak: 0.0,
        }
    }

    fn finish(self, name: &str) -> ChannelStats {
        let peak = if self.peak > 0.0 { self.peak } else { 1.0 };
        let rmse = (self.count > 0).then(|| (self.sum_sq / self.count as f64).sqrt());
        let psnr = rmse.map(|r| {
            if r == 0.0 {
                f64::INFINITY
            } else {
                20.0 * (peak / r).log10()
            }
        });
        ChannelStats {
            name: name.to_string(),
            count: self.count,
            non_finite: self.non_finite,
            rmse,
            max_abs: self.max_abs,
            max_at: self.max_at,
            peak,
            psnr,
        }
    }
}

/// Checks that two images have the same size and channel names.
pub fn check_compatible(a: &ExrData, a_path: &Path, b: &ExrData, b_path: &Path) -> Result<()> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(Error::input(
            a_path,
            format!(
                "size {}x{} differs from {}: {}x{}",
                a.width,
                a.height,
                b_path.display(),
                b.width,
                b.height
            ),
        ));
    }
    let names = |d: &ExrData| {
        let mut v: Vec<String> = d.channels.iter().map(|(n, _)| n.clone()).collect();
        v.sort();
        v
    };
    let (na, nb) = (names(a), names(b));
    if na != nb {
        let only = |x: &[String], y: &[String]| {
            let v: Vec<&str> = x
                .iter()
                .filter(|n| !y.contains(n))
                .map(String::as_str)
                .collect();
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        return Err(Error::input(
            a_path,
            format!(
                "channels differ from {}: only in {}: {}; only in {}: {}",
                b_path.display(),
                a_path.display(),
                only(&na, &nb),
                b_path.display(),
                only(&nb, &na),
            ),
        ));
    }
    Ok(())
}

/// The channels of `d` sorted by name.
fn sorted(d: &ExrData) -> Vec<(&str, &[f32])> {
    let mut v: Vec<(&str, &[f32])> = d
        .channels
        .iter()
        .map(|(n, p)| (n.as_str(), p.as_slice()))
        .collect();
    v.sort_by(|x, y| x.0.cmp(y.0));
    v
}

/// Compares two images of the same size and channels (see [`check_compatible`]).
pub fn compare(a: &ExrData, b: &ExrData) -> Comparison {
    let (sa, sb) = (sorted(a), sorted(b));
    let mut all = Acc::new();
    let mut channels = Vec::with_capacity(sa.len());
    for ((name, pa), (_, pb)) in sa.iter().zip(&sb) {
        let mut acc = Acc::new();
        for (i, (&x, &y)) in pa.iter().zip(pb.iter()).enumerate() {
            if !(x.is_finite() && y.is_finite()) {
                acc.non_finite += 1;
                continue;
            }
            let (x, y) = (f64::from(x), f64::from(y));
            let d = x - y;
            acc.sum_sq += d * d;
            acc.count += 1;
            acc.peak = acc.peak.max(x.abs());
            if d.abs() > acc.max_abs {
                acc.max_abs = d.abs();
                acc.max_at = Some((i % a.width, i / a.width, name.to_string()));
            }
        }
        all.sum_sq += acc.sum_sq;
        all.count += acc.count;
        all.non_finite += acc.non_finite;
        all.peak = all.peak.max(acc.peak);
        // Channels come in name order, so on a tie the first channel by name wins; within a channel,
        // the first pixel in row-major order.
        let better = acc.max_abs > all.max_abs
            || (acc.max_abs == all.max_abs
                && acc.max_abs > 0.0
                && pixel_before(&acc.max_at, &all.max_at, a.width));
        if better {
            all.max_abs = acc.max_abs;
            all.max_at = acc.max_at.clone();
        }
        channels.push(acc.finish(name));
    }
    Comparison {
        width: a.width,
        height: a.height,
        channels,
        all: all.finish("all"),
    }
}

fn pixel_before(
    p: &Option<(usize, usize, String)>,
    q: &Option<(usize, usize, String)>,
    width: usize,
) -> bool {
    match (p, q) {
        (Some((px, py, _)), Some((qx, qy, _))) => py * width + px < qy * width + qx,
        _ => false,
    }
}

/// A number with 6 significant digits: plain notation for 1e-4 ≤ |x| < 1e6, else scientific.
pub fn fmt_num(x: f64) -> String {
    if x == 0.0 {
        return "0".to_string();
    }
    if !x.is_finite() {
        return if x.is_nan() {
            "nan".into()
        } else if x > 0.0 {
            "inf".into()
        } else {
            "-inf".into()
        };
    }
    let mag = x.abs().log10().floor() as i32;
    if (-4..6).contains(&mag) {
        let decimals = (5 - mag).max(0) as usize;
        let s = format!("{x:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{x:.5e}")
    }
}

/// The table printed on stdout: a header line, then one row per channel and the "all" row.
pub fn table(c: &Comparison) -> String {
    let row = |s: &ChannelStats, all: bool| -> [String; 6] {
        let at = match &s.max_at {
            Some((x, y, ch)) if all => format!("{x},{y}:{ch}"),
            Some((x, y, _)) => format!("{x},{y}"),
            None => "-".to_string(),
        };
        [
            s.name.clone(),
            s.rmse.map_or("n/a".to_string(), fmt_num),
            if s.count == 0 {
                "n/a".to_string()
            } else {
                fmt_num(s.max_abs)
            },
            at,
            s.psnr.map_or("n/a".to_string(), |p| {
                if p.is_infinite() {
                    "inf".to_string()
                } else {
                    format!("{p:.3}")
                }
            }),
            s.non_finite.to_string(),
        ]
    };
    let head = [
        "channel".to_string(),
        "RMSE".to_string(),
        "max|A-B|".to_string(),
        "at(x,y)".to_string(),
        "PSNR(dB)".to_string(),
        "non-finite".to_string(),
    ];
    let mut rows = vec![head];
    rows.extend(c.channels.iter().map(|s| row(s, false)));
    rows.push(row(&c.all, true));
    let mut widths = [0usize; 6];
    for r in &rows {
        for (w, cell) in widths.iter_mut().zip(r) {
            *w = (*w).max(cell.chars().count());
        }
    }
    let mut out = String::new();
    for r in &rows {
        let mut line = String::new();
        for (i, (cell, w)) in r.iter().zip(widths).enumerate() {
            if i == 0 {
                let _ = write!(line, "{cell:<w$}");
            } else {
                let _ = write!(line, "  {cell:>w$}");
            }
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    out
}

/// The signed difference A − B of every channel (f32 arithmetic), in name order.
pub fn difference(a: &ExrData, b: &ExrData) -> Vec<(String, Vec<f32>)> {
    sorted(a)
        .iter()
        .zip(sorted(b))
        .map(|((name, pa), (_, pb))| {
            (
                name.to_string(),
                pa.iter().zip(pb).map(|(x, y)| x - y).collect(),
            )
        })
        .collect()
}

/// The per-pixel value the PNG shows: the mean of R, G and B, or the only channel of a one-channel
/// image. Errors (naming `path`) when neither applies.
fn display_value(d: &ExrData, path: &Path) -> Result<Vec<f64>> {
    if let (Some(r), Some(g), Some(b)) = (d.channel("R"), d.channel("G"), d.channel("B")) {
        return Ok(r
            .iter()
            .zip(g)
            .zip(b)
            .map(|((&r, &g), &b)| (f64::from(r) + f64::from(g) + f64::from(b)) / 3.0)
            .collect());
    }
    if let [(_, only)] = d.channels.as_slice() {
        return Ok(only.iter().map(|&v| f64::from(v)).collect());
    }
    let names: Vec<&str> = d.channels.iter().map(|(n, _)| n.as_str()).collect();
    Err(Error::input(
        path,
        format!(
            "--png needs channels R, G and B (or a single channel); this image has {}",
            names.join(", ")
        ),
    ))
}

/// Light grey: zero difference.
pub const NEUTRAL: [f64; 3] = [242.0, 242.0, 242.0];
/// t = +0.5 and t = +1 (A > B): orange, then red.
pub const POSITIVE: [[f64; 3]; 2] = [[245.0, 165.0, 85.0], [200.0, 40.0, 25.0]];
/// t = −0.5 and t = −1 (A < B): light blue, then deep blue.
pub const NEGATIVE: [[f64; 3]; 2] = [[120.0, 165.0, 225.0], [33.0, 70.0, 180.0]];

/// The diverging colour map, t in [−1, 1] → 8-bit sRGB. Each side is the quadratic Bézier curve from
/// [`NEUTRAL`] (u = 0) through its middle stop (u = ½) to its end stop (u = 1), u = |t|: smooth, and
/// exactly the stops at u = 0, ½, 1. NaN → black.
pub fn colormap(t: f64) -> [u8; 3] {
    if t.is_nan() {
        return [0, 0, 0];
    }
    let t = t.clamp(-1.0, 1.0);
    let [mid, end] = if t >= 0.0 { POSITIVE } else { NEGATIVE };
    let u = t.abs();
    let mut out = [0u8; 3];
    for c in 0..3 {
        // The control point that puts the curve through `mid` at u = ½.
        let ctrl = 2.0 * mid[c] - 0.5 * (NEUTRAL[c] + end[c]);
        let v = (1.0 - u) * (1.0 - u) * NEUTRAL[c] + 2.0 * u * (1.0 - u) * ctrl + u * u * end[c];
        out[c] = v.round().clamp(0.0, 255.0) as u8;
    }
    out
}

/// The PNG's bytes and the scale k used. `dv_a`, `dv_b`: the per-pixel display values.
fn colour_image(dv_a: &[f64], dv_b: &[f64], scale: Option<f64>) -> (Vec<u8>, f64) {
    let d: Vec<f64> = dv_a.iter().zip(dv_b).map(|(x, y)| x - y).collect();
    let k = scale.unwrap_or_else(|| {
        let max = d
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        if max > 0.0 { 1.0 / max } else { 1.0 }
    });
    let bytes = d
        .iter()
        .flat_map(|&v| colormap(if v.is_finite() { k * v } else { f64::NAN }))
        .collect();
    (bytes, k)
}

/// Runs `phongrt diff`: reads both files, checks them, writes the requested outputs (all staged before
/// any is committed) and prints the table on stdout. Output paths are checked by the caller.
pub fn run(opts: &DiffOptions) -> Result<()> {
    if let Some(k) = opts.scale
        && !(k.is_finite() && k > 0.0)
    {
        return Err(Error::Usage(format!(
            "--scale must be a finite number > 0, got {k}"
        )));
    }
    let a = film::read_exr(&opts.a)?;
    let b = film::read_exr(&opts.b)?;
    check_compatible(&a, &opts.a, &b, &opts.b)?;
    let display = match &opts.png {
        Some(_) => Some((display_value(&a, &opts.a)?, display_value(&b, &opts.b)?)),
        None => None,
    };
    let cmp = compare(&a, &b);

    let mut header = film::header(None, None);
    header.push(("phongrt.diff.a".to_string(), opts.a.display().to_string()));
    header.push(("phongrt.diff.b".to_string(), opts.b.display().to_string()));
    let staged_exr = match &opts.output {
        Some(p) => Some(film::stage_exr_channels(
            p,
            a.width,
            a.height,
            &difference(&a, &b),
            &header,
        )?),
        None => None,
    };
    let mut scale_used = None;
    let staged_png = match (&opts.png, &display) {
        (Some(p), Some((da, db))) => {
            let (bytes, k) = colour_image(da, db, opts.scale);
            scale_used = Some(k);
            Some(film::stage_png_rgb8(
                p,
                a.width as u32,
                a.height as u32,
                &bytes,
            )?)
        }
        _ => None,
    };
    if let Some(s) = staged_exr {
        s.commit()?;
    }
    if let Some(s) = staged_png {
        s.commit()?;
    }

    crate::util::ui::print_out(&format!(
        "A = {}, B = {}: {}x{}, {} channels\n{}",
        opts.a.display(),
        opts.b.display(),
        cmp.width,
        cmp.height,
        cmp.channels.len(),
        table(&cmp)
    ))?;
    if let Some(k) = scale_used {
        crate::util::ui::print_out_line(&format!(
            "png: mean(R,G,B) of A minus of B, scale k = {} (|d| >= {} saturates)",
            fmt_num(k),
            fmt_num(1.0 / k)
        ))?;
    }
    if cmp.all.non_finite > 0 {
        crate::util::ui::print_err(&format!(
            "phongrt: warning: {} sample pairs have a NaN or infinite sample in A or B; they are left out of RMSE, max and PSNR",
            cmp.all.non_finite
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colormap_stops() {
        assert_eq!(colormap(0.0), [242, 242, 242]);
        assert_eq!(colormap(1.0), [200, 40, 25]);
        assert_eq!(colormap(0.5), [245, 165, 85]);
        assert_eq!(colormap(-0.5), [120, 165, 225]);
        assert_eq!(colormap(-1.0), [33, 70, 180]);
        assert_eq!(colormap(7.0), colormap(1.0));
        assert_eq!(colormap(f64::NAN), [0, 0, 0]);
    }

    #[test]
    fn a_channel_without_finite_pairs_is_not_available() {
        let img = |v: f32| ExrData {
            width: 2,
            height: 1,
            channels: vec![("R".into(), vec![v, v]), ("Z".into(), vec![1.0, 2.0])],
            attributes: vec![],
        };
        let c = compare(&img(f32::NAN), &img(f32::INFINITY));
        assert_eq!((c.channels[0].rmse, c.channels[0].psnr), (None, None));
        assert_eq!(c.channels[0].non_finite, 2);
        assert_eq!(c.all.rmse, Some(0.0));
        let t = table(&c);
        let r: Vec<&str> = t.lines().nth(1).unwrap().split_whitespace().collect();
        assert_eq!(r, ["R", "n/a", "n/a", "-", "n/a", "2"]);
    }

    #[test]
    fn numbers() {
        assert_eq!(fmt_num(0.125), "0.125");
        assert_eq!(fmt_num(0.0698771242), "0.0698771");
        assert_eq!(fmt_num(1.0), "1");
        assert_eq!(fmt_num(123456.0), "123456");
        assert_eq!(fmt_num(1.5e-7), "1.50000e-7");
        assert_eq!(fmt_num(-0.25), "-0.25");
    }
}
