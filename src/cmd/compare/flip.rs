//! FLIP (Andersson et al., "FLIP: A Difference Evaluator for Alternating Images", HPG 2020) and
//! HDR-FLIP (Andersson et al., "Visualizing Errors in Rendered High Dynamic Range Images", 2021):
//! a per-pixel perceptual error in [0, 1].
//!
//! LDR-FLIP: both images (linear RGB, clamped to [0, 1]) go to YCxCz; a colour pipeline filters
//! them with the contrast sensitivity functions of the achromatic and two chromatic channels
//! (sums of Gaussians, applied separably), maps the result to Hunt-adjusted L*a*b* and measures the
//! HyAB distance, compressed by the paper's power and two-part ramp; a feature pipeline detects
//! edges and points (first and second derivatives of a Gaussian) in the luminance; the error is
//! colour^(1 − feature). HDR-FLIP tone-maps both images (ACES fit) at a range of exposures chosen
//! from the reference's luminance and keeps each pixel's largest LDR-FLIP.
//!
//! Written here from the papers in f32 with the same constants and the same order of
//! operations as NVIDIA's reference implementation (the `flip-evaluator` Python package, version
//! 1.7), so that the two agree to float rounding; `tests/compare.rs` checks 1e-4 on the mean and on
//! every pixel. Borders are clamped (a pixel outside the image takes the nearest edge pixel's value).

use std::f32::consts::PI;

/// Pixels per degree for the paper's default viewer: 0.7 m from a 0.7 m wide 3840-pixel monitor.
pub fn default_ppd() -> f32 {
    0.7 * (3840.0 / 0.7) * (PI / 180.0)
}

/// The paper's constants: colour exponent, the ramp's break point and value, the feature filter's
/// width in degrees, the feature exponent.
const GQC: f32 = 0.7;
const GPC: f32 = 0.4;
const GPT: f32 = 0.95;
const GW: f32 = 0.082;
const GQF: f32 = 0.5;

/// D65 white in XYZ (of linear RGB (1, 1, 1)) and its inverse.
const WHITE: [f32; 3] = [0.950_428_5, 1.0, 1.088_900_4];
const INV_WHITE: [f32; 3] = [1.052_156_9, 1.0, 0.918_357_7];

/// The contrast sensitivity functions as sums of Gaussians a·sqrt(π/b)·exp(−π²x²/b) (x in
/// degrees), per channel Y, Cx, Cz: (a1, b1, a2, b2).
const CSF: [[f32; 4]; 3] = [
    [1.0, 0.0047, 0.0, 1.0e-5],
    [1.0, 0.0053, 0.0, 1.0e-5],
    [34.1, 0.04, 13.5, 0.025],
];

/// The ACES filmic curve fit (Narkowicz) with its 0.6 pre-exposure folded in:
/// (c²·t0 + c·t1 + t2) / (c²·t3 + c·t4 + t5).
const ACES: [f32; 6] = [
    0.6 * 0.6 * 2.51,
    0.6 * 0.03,
    0.0,
    0.6 * 0.6 * 2.43,
    0.6 * 0.59,
    0.14,
];

type C3 = [f32; 3];

fn rgb_to_xyz(c: C3) -> C3 {
    let m = [
        [
            10135552.0 / 24577794.0,
            8788810.0 / 24577794.0,
            4435075.0 / 24577794.0,
        ],
        [
            2613072.0 / 12288897.0,
            8788810.0 / 12288897.0,
            887015.0 / 12288897.0,
        ],
        [
            1425312.0 / 73733382.0,
            8788810.0 / 73733382.0,
            70074185.0 / 73733382.0,
        ],
    ];
    m.map(|r: [f32; 3]| r[0] * c[0] + r[1] * c[1] + r[2] * c[2])
}

fn xyz_to_rgb(c: C3) -> C3 {
    let m = [
        [3.241_003_3, -1.537_398_9, -0.498_615_87],
        [-0.969_224_33, 1.875_930_1, 0.041_554_224],
        [0.055_639_423, -0.204_011_2, 1.057_148_9],
    ];
    m.map(|r: [f32; 3]| r[0] * c[0] + r[1] * c[1] + r[2] * c[2])
}

fn xyz_to_lab(c: C3) -> C3 {
    let delta = 6.0f32 / 29.0;
    let delta3 = delta * delta * delta;
    let factor = 1.0 / (3.0 * delta * delta);
    let term = 4.0f32 / 29.0;
    let f = |v: f32, inv: f32| {
        let v = v * inv;
        if v > delta3 {
            v.powf(1.0 / 3.0)
        } else {
            factor * v + term
        }
    };
    let (x, y, z) = (
        f(c[0], INV_WHITE[0]),
        f(c[1], INV_WHITE[1]),
        f(c[2], INV_WHITE[2]),
    );
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

fn xyz_to_ycxcz(c: C3) -> C3 {
    let (x, y, z) = (
        c[0] * INV_WHITE[0],
        c[1] * INV_WHITE[1],
        c[2] * INV_WHITE[2],
    );
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

fn ycxcz_to_xyz(c: C3) -> C3 {
    let y = (c[0] + 16.0) / 116.0;
    let cx = c[1] / 500.0;
    let cz = c[2] / 200.0;
    [(y + cx) * WHITE[0], y * WHITE[1], (y - cz) * WHITE[2]]
}

/// L*a*b* with a and b scaled by the Hunt effect (0.01·L).
fn hunt_lab(rgb: C3) -> C3 {
    let lab = xyz_to_lab(rgb_to_xyz(rgb));
    [lab[0], 0.01 * lab[0] * lab[1], 0.01 * lab[0] * lab[2]]
}

fn hyab(a: C3, b: C3) -> f32 {
    (a[0] - b[0]).abs() + ((a[1] - b[1]) * (a[1] - b[1]) + (a[2] - b[2]) * (a[2] - b[2])).sqrt()
}

fn clamp01(c: C3) -> C3 {
    c.map(|v| v.clamp(0.0, 1.0))
}

/// The one-dimensional CSF kernels: (Y, Cx) each normalised to sum 1, and the two square-rooted
/// Gaussians of Cz (its sum of two Gaussians is separable as two separable passes).
fn csf_kernels(ppd: f32) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let pi_sq = PI * PI;
    let max_b = CSF
        .iter()
        .flat_map(|c| [c[1], c[3]])
        .fold(f32::MIN, f32::max);
    let radius = (3.0 * (max_b / (2.0 * pi_sq)).sqrt() * ppd).ceil() as i32;
    let g = |x2: f32, a: f32, b: f32| a * (PI / b).sqrt() * (-pi_sq * x2 / b).exp();
    let g_sqrt = |x2: f32, a: f32, b: f32| (a * (PI / b).sqrt()).sqrt() * (-pi_sq * x2 / b).exp();
    let mut ycx = Vec::new();
    let mut cz = Vec::new();
    let (mut s_ycx, mut s_cz) = ([0.0f32; 2], [0.0f32; 2]);
    for i in -radius..=radius {
        let x = i as f32 * (1.0 / ppd);
        let x2 = x * x;
        let a = [g(x2, CSF[0][0], CSF[0][1]), g(x2, CSF[1][0], CSF[1][1])];
        let b = [
            g_sqrt(x2, CSF[2][0], CSF[2][1]),
            g_sqrt(x2, CSF[2][2], CSF[2][3]),
        ];
        for k in 0..2 {
            s_ycx[k] += a[k];
            s_cz[k] += b[k];
        }
        ycx.push(a);
        cz.push(b);
    }
    let n_ycx = [1.0 / s_ycx[0], 1.0 / s_ycx[1]];
    let n_cz = 1.0 / (s_cz[0] * s_cz[0] + s_cz[1] * s_cz[1]).sqrt();
    for w in &mut ycx {
        *w = [w[0] * n_ycx[0], w[1] * n_ycx[1]];
    }
    for w in &mut cz {
        *w = [w[0] * n_cz, w[1] * n_cz];
    }
    (ycx, cz)
}

/// The feature kernels (Gaussian, its first and second derivative), each derivative's positive
/// and negative weights normalised to sum ±1.
fn feature_kernel(ppd: f32) -> Vec<C3> {
    let sd = 0.5 * GW * ppd;
    let radius = (3.0 * sd).ceil() as i32;
    let mut k = Vec::new();
    let (mut g_sum, mut dg_pos, mut dg_neg, mut ddg_pos, mut ddg_neg) =
        (0.0f32, 0.0, 0.0, 0.0, 0.0);
    for i in -radius..=radius {
        let x = i as f32;
        let g = (-(x * x) / (2.0 * sd * sd)).exp();
        g_sum += g;
        let dg = -x * g;
        if dg > 0.0 {
            dg_pos += dg;
        } else {
            dg_neg -= dg;
        }
        let ddg = (x * x / (sd * sd) - 1.0) * g;
        if ddg > 0.0 {
            ddg_pos += ddg;
        } else {
            ddg_neg -= ddg;
        }
        k.push([g, dg, ddg]);
    }
    for w in &mut k {
        *w = [
            w[0] / g_sum,
            w[1] / if w[1] > 0.0 { dg_pos } else { dg_neg },
            w[2] / if w[2] > 0.0 { ddg_pos } else { ddg_neg },
        ];
    }
    k
}

/// LDR-FLIP of two linear-RGB images (row-major, `w`×`h`), each value clamped to [0, 1] first:
/// the per-pixel error.
pub fn ldr(reference: &[C3], test: &[C3], w: usize, h: usize, ppd: f32) -> Vec<f32> {
    let r: Vec<C3> = reference.iter().map(|&c| clamp01(c)).collect();
    let t: Vec<C3> = test.iter().map(|&c| clamp01(c)).collect();
    ldr_unclamped(&r, &t, w, h, ppd)
}

fn ldr_unclamped(reference: &[C3], test: &[C3], w: usize, h: usize, ppd: f32) -> Vec<f32> {
    assert_eq!(reference.len(), w * h);
    assert_eq!(test.len(), w * h);
    let to_ycxcz =
        |img: &[C3]| -> Vec<C3> { img.iter().map(|&c| xyz_to_ycxcz(rgb_to_xyz(c))).collect() };
    let (r, t) = (to_ycxcz(reference), to_ycxcz(test));
    let colour = colour_difference(&r, &t, w, h, ppd);
    let feature = feature_difference(&r, &t, w, h, ppd);
    colour
        .iter()
        .zip(&feature)
        .map(|(&c, &f)| c.powf(1.0 - f))
        .collect()
}

/// The colour pipeline on two YCxCz images: CSF filtering, Hunt-adjusted L*a*b*, HyAB, the ramp.
fn colour_difference(r: &[C3], t: &[C3], w: usize, h: usize, ppd: f32) -> Vec<f32> {
    let (ycx, cz) = csf_kernels(ppd);
    let half = (ycx.len() / 2) as isize;
    let cmax = hyab(hunt_lab([0.0, 1.0, 0.0]), hunt_lab([0.0, 0.0, 1.0])).powf(GQC);
    let pccmax = GPC * cmax;
    let clampi = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    // Pass 1 along x: [Y, Cx, Cz·g1, Cz·g2] per image.
    let pass_x = |img: &[C3]| -> Vec<[f32; 4]> {
        let mut out = vec![[0.0f32; 4]; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0.0f32; 4];
                for i in -half..=half {
                    let c = img[y * w + clampi(x as isize + i, w)];
                    let (a, b) = (ycx[(i + half) as usize], cz[(i + half) as usize]);
                    acc[0] += a[0] * c[0];
                    acc[1] += a[1] * c[1];
                    acc[2] += b[0] * c[2];
                    acc[3] += b[1] * c[2];
                }
                out[y * w + x] = acc;
            }
        }
        out
    };
    let (ir, it) = (pass_x(r), pass_x(t));
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut accs = [[0.0f32; 4]; 2];
            for i in -half..=half {
                let yy = clampi(y as isize + i, h);
                let (a, b) = (ycx[(i + half) as usize], cz[(i + half) as usize]);
                for (acc, img) in accs.iter_mut().zip([&ir, &it]) {
                    let v = img[yy * w + x];
                    acc[0] += a[0] * v[0];
                    acc[1] += a[1] * v[1];
                    acc[2] += b[0] * v[2];
                    acc[3] += b[1] * v[3];
                }
            }
            let lab = accs.map(|a| {
                let rgb = clamp01(xyz_to_rgb(ycxcz_to_xyz([a[0], a[1], a[2] + a[3]])));
                hunt_lab(rgb)
            });
            let mut d = hyab(lab[0], lab[1]).powf(GQC);
            d = if d < pccmax {
                d * (GPT / pccmax)
            } else {
                GPT + ((d - pccmax) / (cmax - pccmax)) * (1.0 - GPT)
            };
            out[y * w + x] = d;
        }
    }
    out
}

/// The feature pipeline on the luminance ((Y + 16)/116) of two YCxCz images: edges and points.
fn feature_difference(r: &[C3], t: &[C3], w: usize, h: usize, ppd: f32) -> Vec<f32> {
    let k = feature_kernel(ppd);
    let half = (k.len() / 2) as isize;
    let clampi = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    // Pass 1 along x: [d/dx, d²/dx², Gaussian] per image.
    let pass_x = |img: &[C3]| -> Vec<C3> {
        let mut out = vec![[0.0f32; 3]; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0.0f32; 3];
                for i in -half..=half {
                    let v =
                        img[y * w + clampi(x as isize + i, w)][0] * (1.0 / 116.0) + 16.0 / 116.0;
                    let kw = k[(i + half) as usize];
                    acc[0] += kw[1] * v;
                    acc[1] += kw[2] * v;
                    acc[2] += kw[0] * v;
                }
                out[y * w + x] = acc;
            }
        }
        out
    };
    let (ir, it) = (pass_x(r), pass_x(t));
    let norm = 1.0 / 2.0f32.sqrt();
    let mut out = vec![0.0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            // Per image: dx, ddx (smoothed along y), dy, ddy.
            let mut accs = [[0.0f32; 4]; 2];
            for i in -half..=half {
                let yy = clampi(y as isize + i, h);
                let kw = k[(i + half) as usize];
                for (acc, img) in accs.iter_mut().zip([&ir, &it]) {
                    let v = img[yy * w + x];
                    acc[0] += kw[0] * v[0];
                    acc[1] += kw[0] * v[1];
                    acc[2] += kw[1] * v[2];
                    acc[3] += kw[2] * v[2];
                }
            }
            let [a, b] = accs;
            let edge = |p: [f32; 4]| (p[0] * p[0] + p[2] * p[2]).sqrt();
            let point = |p: [f32; 4]| (p[1] * p[1] + p[3] * p[3]).sqrt();
            let de = (edge(a) - edge(b)).abs();
            let dp = (point(a) - point(b)).abs();
            out[y * w + x] = (norm * de.max(dp)).powf(GQF);
        }
    }
    out
}

/// The exposures HDR-FLIP evaluates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exposures {
    pub start: f32,
    pub stop: f32,
    pub count: usize,
}

impl Exposures {
    /// From the reference's luminance: the start exposure maps its brightest pixel, the stop
    /// exposure its median (or, when the median is 0, its dimmest non-zero pixel) to 0.85 after
    /// tone mapping; one exposure per stop, at least two.
    pub fn automatic(reference: &[C3]) -> Exposures {
        // Where the tone curve reaches 0.85: (t0 − 0.85·t3)x² + (t1 − 0.85·t4)x + (t2 − 0.85·t5) = 0.
        let t = 0.85f32;
        let (a, b, c) = (
            ACES[0] - t * ACES[3],
            ACES[1] - t * ACES[4],
            ACES[2] - t * ACES[5],
        );
        let x_max = if a == 0.0 {
            -c / b
        } else {
            let d1 = -0.5 * (b / a);
            d1 + (d1 * d1 - c / a).sqrt()
        };
        let mut lum: Vec<f32> = reference
            .iter()
            .map(|p| 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2])
            .collect();
        let y_max = lum.iter().copied().fold(-1e30f32, f32::max);
        let y_min = lum
            .iter()
            .copied()
            .filter(|&v| v != 0.0)
            .fold(1e30f32, f32::min);
        let mid = lum.len() / 2;
        let (_, &mut median, _) = lum.select_nth_unstable_by(mid, f32::total_cmp);
        let y_median = if median == 0.0 { y_min } else { median };
        let start = (x_max / y_max).log2();
        let stop = (x_max / y_median).log2();
        let count = 2.0f32.max((stop - start).ceil()) as usize;
        Exposures { start, stop, count }
    }
}

/// HDR-FLIP of two linear-RGB HDR images (non-negative): per pixel the largest LDR-FLIP over the
/// exposures, each image scaled by 2^exposure, tone-mapped (ACES) and clamped.
pub fn hdr(
    reference: &[C3],
    test: &[C3],
    w: usize,
    h: usize,
    ppd: f32,
    exp: Exposures,
) -> Vec<f32> {
    let mut best = vec![0.0f32; w * h];
    let step = (exp.stop - exp.start) / (exp.count as f32 - 1.0);
    for i in 0..exp.count {
        let e = exp.start + i as f32 * step;
        let m = 2.0f32.powf(e);
        let tone = |img: &[C3]| -> Vec<C3> {
            img.iter()
                .map(|&p| {
                    clamp01(p.map(|v| {
                        let c = v * m;
                        ((c * c) * ACES[0] + c * ACES[1] + ACES[2])
                            / (c * c * ACES[3] + c * ACES[4] + ACES[5])
                    }))
                })
                .collect()
        };
        let err = ldr_unclamped(&tone(reference), &tone(test), w, h, ppd);
        for (b, e) in best.iter_mut().zip(err) {
            if e > *b {
                *b = e;
            }
        }
    }
    best
}

/// The mean of an error map, summed in f64.
pub fn mean(map: &[f32]) -> f64 {
    if map.is_empty() {
        return 0.0;
    }
    map.iter().map(|&v| v as f64).sum::<f64>() / map.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identical_images_have_zero_error() {
        let img: Vec<C3> = (0..64)
            .map(|i| [i as f32 / 64.0, 0.5, 1.0 - i as f32 / 64.0])
            .collect();
        assert!(
            ldr(&img, &img, 8, 8, default_ppd())
                .iter()
                .all(|&e| e == 0.0)
        );
    }

    #[test]
    fn kernels_are_normalised() {
        let (ycx, _) = csf_kernels(default_ppd());
        for k in 0..2 {
            let s: f32 = ycx.iter().map(|w| w[k]).sum();
            assert!((s - 1.0).abs() < 1e-5, "{s}");
        }
        let f = feature_kernel(default_ppd());
        let pos: f32 = f.iter().map(|w| w[1].max(0.0)).sum();
        let neg: f32 = f.iter().map(|w| w[1].min(0.0)).sum();
        assert!((pos - 1.0).abs() < 1e-5 && (neg + 1.0).abs() < 1e-5);
        // ceil(3 · 0.5 · 0.082 · 67.02) = 9: 19 taps.
        assert_eq!(f.len(), 19);
    }

    #[test]
    fn black_against_white_is_near_one() {
        // The largest colour difference the ramp allows for black/white is below cmax (green/blue),
        // and no features on flat fields: colour^1.
        let b = vec![[0.0f32; 3]; 100];
        let wht = vec![[1.0f32; 3]; 100];
        let e = ldr(&b, &wht, 10, 10, default_ppd());
        assert!(e.iter().all(|&v| v > 0.8 && v <= 1.0), "{:?}", &e[..3]);
    }
}
