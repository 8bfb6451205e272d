//! Pixel metrics of a test image against the reference over a set of pixels, and the pass/fail
//! checks (`--fail METRIC>VALUE`, `--warn ...`).
//!
//! Over the n pixels of the set, with reference r and test t per channel, in f64:
//! RMSE = sqrt(Σ(t − r)²/n); relative MSE = Σ (t − r)²/(r² + 0.01) / n (pbrt's and Mitsuba's
//! form, the 0.01 keeping black pixels finite); max |t − r| and its first pixel in row-major order;
//! PSNR = 20·log10(peak/RMSE) with peak = max |r| over the set (1 when 0), as `phongrt diff`;
//! over = the percentage of pixels whose largest channel difference exceeds the tolerance.

use serde::Serialize;

use super::inputs::Rgb;

/// One channel's (or all channels') figures.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Stats {
    pub rmse: f64,
    pub relmse: f64,
    pub max_abs: f64,
    /// (x, y) of the first pixel reaching `max_abs`; `None` when it is 0.
    pub max_at: Option<[usize; 2]>,
    /// Infinite (JSON: null) when RMSE is 0.
    pub psnr_db: f64,
}

/// The metrics over one set of pixels.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Metrics {
    pub pixels: usize,
    pub r: Stats,
    pub g: Stats,
    pub b: Stats,
    pub all: Stats,
    /// Pixels whose largest channel |t − r| exceeds the tolerance, and their percentage of `pixels`.
    pub over_tolerance: usize,
    pub over_tolerance_percent: f64,
    /// Mean LDR-FLIP and HDR-FLIP over the set.
    pub flip_ldr: f64,
    pub flip_hdr: f64,
}

struct Acc {
    se: f64,
    rel: f64,
    max: f64,
    at: Option<[usize; 2]>,
    peak: f64,
}

impl Acc {
    fn new() -> Acc {
        Acc {
            se: 0.0,
            rel: 0.0,
            max: 0.0,
            at: None,
            peak: 0.0,
        }
    }

    fn add(&mut self, r: f64, t: f64, x: usize, y: usize) {
        let d = t - r;
        self.se += d * d;
        self.rel += d * d / (r * r + 0.01);
        if d.abs() > self.max {
            self.max = d.abs();
            self.at = Some([x, y]);
        }
        self.peak = self.peak.max(r.abs());
    }

    fn stats(&self, n: usize) -> Stats {
        if n == 0 {
            return Stats::default();
        }
        let rmse = (self.se / n as f64).sqrt();
        let peak = if self.peak > 0.0 { self.peak } else { 1.0 };
        Stats {
            rmse,
            relmse: self.rel / n as f64,
            max_abs: self.max,
            max_at: self.at,
            psnr_db: if rmse == 0.0 {
                f64::INFINITY
            } else {
                20.0 * (peak / rmse).log10()
            },
        }
    }
}

/// The metrics over the pixels where `set` is true.
#[allow(clippy::too_many_arguments)]
pub fn measure(
    reference: &[Rgb],
    test: &[Rgb],
    width: usize,
    set: &[bool],
    tolerance: f64,
    flip_ldr: &[f32],
    flip_hdr: &[f32],
) -> Metrics {
    let mut ch = [Acc::new(), Acc::new(), Acc::new()];
    let mut all = Acc::new();
    let (mut n, mut over) = (0usize, 0usize);
    let (mut fl, mut fh) = (0.0f64, 0.0f64);
    for (i, (r, t)) in reference.iter().zip(test).enumerate() {
        if !set[i] {
            continue;
        }
        let (x, y) = (i % width, i / width);
        n += 1;
        let mut worst = 0.0f64;
        for c in 0..3 {
            let (rv, tv) = (r[c] as f64, t[c] as f64);
            ch[c].add(rv, tv, x, y);
            all.add(rv, tv, x, y);
            worst = worst.max((tv - rv).abs());
        }
        if worst > tolerance {
            over += 1;
        }
        fl += flip_ldr[i] as f64;
        fh += flip_hdr[i] as f64;
    }
    let all_stats = {
        // The "all" row pools the three channels: 3n samples.
        let mut s = all.stats(3 * n);
        if n == 0 {
            s = Stats::default();
        }
        s
    };
    let nf = n.max(1) as f64;
    Metrics {
        pixels: n,
        r: ch[0].stats(n),
        g: ch[1].stats(n),
        b: ch[2].stats(n),
        all: all_stats,
        over_tolerance: over,
        over_tolerance_percent: 100.0 * over as f64 / nf,
        flip_ldr: fl / nf,
        flip_hdr: fh / nf,
    }
}

/// A threshold: METRIC OP VALUE.
#[derive(Clone, Debug, PartialEq)]
pub struct Check {
    pub metric: String,
    pub op: Op,
    pub value: f64,
    /// As written.
    pub text: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    Gt,
    Ge,
    Lt,
    Le,
}

/// The metric names a check may use; per-light shadow metrics are `light<i>.false_shadow` and
/// `light<i>.missing_shadow` besides these.
pub const METRICS: &[&str] = &[
    "rmse",
    "relmse",
    "max",
    "psnr",
    "over",
    "flip",
    "flip_hdr",
    "false_shadow",
    "missing_shadow",
    "unexplained",
];

impl Check {
    /// Parses `rmse>0.01`, `psnr<30`, `flip>=0.05`, `light1.missing_shadow>2`.
    pub fn parse(s: &str) -> Result<Check, String> {
        let t = s.trim();
        let pos = t.find(['<', '>']).ok_or_else(|| {
            format!("`{s}`: expected METRIC>VALUE or METRIC<VALUE, e.g. rmse>0.01")
        })?;
        let metric = t[..pos].trim().to_string();
        let rest = &t[pos..];
        let (op, num) = if let Some(r) = rest.strip_prefix(">=") {
            (Op::Ge, r)
        } else if let Some(r) = rest.strip_prefix("<=") {
            (Op::Le, r)
        } else if let Some(r) = rest.strip_prefix('>') {
            (Op::Gt, r)
        } else {
            (Op::Lt, &rest[1..])
        };
        let value: f64 = num
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| format!("`{s}`: `{}` is not a finite number", num.trim()))?;
        let known = METRICS.contains(&metric.as_str())
            || metric
                .strip_prefix("light")
                .and_then(|r| r.split_once('.'))
                .is_some_and(|(i, m)| {
                    !i.is_empty()
                        && i.bytes().all(|b| b.is_ascii_digit())
                        && (m == "false_shadow" || m == "missing_shadow")
                });
        if !known {
            return Err(format!(
                "`{s}`: unknown metric `{metric}`; known: {}, light<i>.false_shadow, light<i>.missing_shadow",
                METRICS.join(", ")
            ));
        }
        Ok(Check {
            metric,
            op,
            value,
            text: t.to_string(),
        })
    }

    /// Whether `v` crosses the threshold.
    pub fn triggered(&self, v: f64) -> bool {
        match self.op {
            Op::Gt => v > self.value,
            Op::Ge => v >= self.value,
            Op::Lt => v < self.value,
            Op::Le => v <= self.value,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms() {
        // Two pixels: test = reference + (0.1, 0, 0) and + (0, 0, 0.3).
        let r = vec![[0.5f32, 0.5, 0.5], [1.0, 0.0, 0.25]];
        let t = vec![[0.6f32, 0.5, 0.5], [1.0, 0.0, 0.55]];
        let z = vec![0.0f32; 2];
        let m = measure(&r, &t, 2, &[true, true], 0.2, &z, &z);
        let d0 = 0.6f32 as f64 - 0.5;
        let d1 = 0.55f32 as f64 - 0.25;
        assert!((m.r.rmse - (d0 * d0 / 2.0).sqrt()).abs() < 1e-12);
        assert_eq!(m.g.rmse, 0.0);
        assert_eq!(m.g.psnr_db, f64::INFINITY);
        assert!((m.all.rmse - ((d0 * d0 + d1 * d1) / 6.0).sqrt()).abs() < 1e-12);
        assert!((m.all.max_abs - d1).abs() < 1e-12);
        assert_eq!(m.all.max_at, Some([1, 0]));
        let rel = (d0 * d0 / (0.25 + 0.01) + d1 * d1 / (0.0625 + 0.01)) / 6.0;
        assert!((m.all.relmse - rel).abs() < 1e-12);
        assert!((m.all.psnr_db - 20.0 * (1.0 / m.all.rmse).log10()).abs() < 1e-9);
        assert_eq!(m.over_tolerance, 1);
        assert_eq!(m.over_tolerance_percent, 50.0);
    }

    #[test]
    fn checks_parse() {
        let c = Check::parse("psnr < 30").unwrap();
        assert_eq!((c.metric.as_str(), c.op, c.value), ("psnr", Op::Lt, 30.0));
        assert!(c.triggered(29.0) && !c.triggered(30.0));
        assert!(
            Check::parse("light2.missing_shadow>=1")
                .unwrap()
                .triggered(1.0)
        );
        assert!(Check::parse("rmse=1").is_err());
        assert!(
            Check::parse("rmsd>1")
                .unwrap_err()
                .contains("unknown metric")
        );
        assert!(Check::parse("rmse>nan").is_err());
    }
}
