//! The shadow-aware breakdown: which visibility pattern over the lights best explains the test
//! image, pixel by pixel, and what that says about each light's shadows.
//!
//! The reference knows, per pixel and light i, its contribution as rendered C_i (`light<i>`), as if
//! unblocked U_i (`light<i>.unshadowed`) and as if blocked A_i (`light<i>.ambient`). Giving light i
//! one of three states changes the reference's pixel B by δ_i: 0 to keep it, U_i − C_i for lit,
//! A_i − C_i for blocked. A pattern (one state per light) predicts B + Σ_i δ_i. The pattern chosen is the one whose
//! prediction is nearest the test pixel T (squared distance over R, G, B), each light not kept
//! costing tol² more so that a change is taken only when it explains the difference; a state whose
//! change is at most the tolerance in every channel is the same as keeping. Exhaustive over all
//! patterns for up to 6 lights with a possible change at the pixel, coordinate descent beyond.
//!
//! A light chosen *blocked* where the reference gave it light (|A_i − C_i| > tol) is a **false
//! shadow** (acne, an over-wide shadow); chosen *lit* where the reference blocked it
//! (|U_i − C_i| > tol) is a **missing shadow** (a leak, peter-panning). A pixel whose difference
//! the best pattern leaves above the tolerance is **unexplained** (another kind of error).
//!
//! The reference's cast-shadow boundary of light i is the set of pixels of class cast with a lit
//! 4-neighbour and of class lit with a cast 4-neighbour; the exact Euclidean distance transform
//! of it (Felzenszwalb and Huttenlocher's two-pass parabola envelope) gives each pixel's distance
//! in pixels, and its statistics over the false and missing pixels say how far the test's
//! boundary lies from the reference's.

use serde::Serialize;

use super::inputs::{RefLight, Reference, Rgb};

/// A light's state in a pattern.
pub const KEEP: u8 = 0;
pub const LIT: u8 = 1;
pub const BLOCKED: u8 = 2;

/// Per pixel and light: 0 agrees, 1 false shadow, 2 missing shadow.
pub const AGREE: u8 = 0;
pub const FALSE_SHADOW: u8 = 1;
pub const MISSING_SHADOW: u8 = 2;

/// Distances (pixels) from the reference's cast-shadow boundary over a set of pixels; null in JSON
/// where the set is empty or the reference has no boundary.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Distance {
    pub mean: Option<f64>,
    pub median: Option<f64>,
    pub max: Option<f64>,
}

/// False or missing shadow pixels of one light.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Wrong {
    pub pixels: usize,
    /// Of the compared pixels where the reference gives the light (false) or blocks it (missing).
    pub percent_of_candidates: f64,
    /// Of all compared pixels.
    pub percent_of_image: f64,
    pub distance_px: Distance,
}

/// Error statistics over the compared pixels of one reference shadow class.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ClassStats {
    pub pixels: usize,
    pub rmse: f64,
    pub mean_abs: f64,
    pub flip_ldr: f64,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ByClass {
    pub lit: ClassStats,
    #[serde(rename = "self")]
    pub self_: ClassStats,
    pub cast: ClassStats,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LightReport {
    pub light: u32,
    pub false_shadow: Wrong,
    pub missing_shadow: Wrong,
    /// Pixels of the reference's cast-shadow boundary.
    pub boundary_pixels: usize,
    pub by_class: ByClass,
    #[serde(skip)]
    pub verdict: Vec<u8>,
    /// Distance to the reference boundary per pixel, −1 where it has none.
    #[serde(skip)]
    pub edge_distance: Vec<f32>,
    #[serde(skip)]
    pub boundary: Vec<bool>,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Breakdown {
    pub lights: Vec<LightReport>,
    /// Compared pixels with a false (missing) shadow of any light, as a percentage of those compared.
    pub false_shadow_percent: f64,
    pub missing_shadow_percent: f64,
    pub unexplained: usize,
    pub unexplained_percent: f64,
    #[serde(skip)]
    pub unexplained_map: Vec<bool>,
}

fn sub(a: Rgb, b: Rgb) -> [f64; 3] {
    [0, 1, 2].map(|c| a[c] as f64 - b[c] as f64)
}

fn max_abs(v: [f64; 3]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The breakdown over the pixels where `set` is true.
pub fn analyse(
    reference: &Reference,
    test: &[Rgb],
    set: &[bool],
    tolerance: f64,
    flip_ldr: &[f32],
) -> Breakdown {
    let (w, h) = (reference.width, reference.height);
    let n = w * h;
    let lights = &reference.lights;
    let mut states = vec![vec![KEEP; n]; lights.len()];
    let mut unexplained_map = vec![false; n];
    let penalty = tolerance * tolerance;
    // Per pixel: the candidate changes, then the best pattern.
    let mut deltas: Vec<(usize, [[f64; 3]; 3])> = Vec::with_capacity(lights.len());
    for p in 0..n {
        if !set[p] {
            continue;
        }
        let r0 = sub(test[p], reference.rgb[p]);
        deltas.clear();
        for (j, l) in lights.iter().enumerate() {
            let lit = sub(l.unshadowed[p], l.rendered[p]);
            let blocked = sub(l.ambient[p], l.rendered[p]);
            let lit_on = max_abs(lit) > tolerance;
            let blocked_on = max_abs(blocked) > tolerance;
            if lit_on || blocked_on {
                let z = [0.0; 3];
                deltas.push((
                    j,
                    [
                        z,
                        if lit_on { lit } else { z },
                        if blocked_on { blocked } else { z },
                    ],
                ));
            }
        }
        let cost = |choice: &[u8]| -> f64 {
            let mut r = r0;
            let mut changed = 0;
            for (k, &(_, d)) in deltas.iter().enumerate() {
                let s = choice[k] as usize;
                if s != KEEP as usize {
                    changed += 1;
                    for c in 0..3 {
                        r[c] -= d[s][c];
                    }
                }
            }
            r.iter().map(|x| x * x).sum::<f64>() + penalty * changed as f64
        };
        let m = deltas.len();
        let mut best = vec![KEEP; m];
        let mut best_cost = cost(&best);
        if m > 0 && m <= 6 {
            let mut choice = vec![KEEP; m];
            for code in 1..3usize.pow(m as u32) {
                let mut c = code;
                for s in choice.iter_mut() {
                    *s = (c % 3) as u8;
                    c /= 3;
                }
                // A state equal to keeping (no change) is not a change.
                if choice
                    .iter()
                    .zip(&deltas)
                    .any(|(&s, (_, d))| s != KEEP && d[s as usize] == [0.0; 3])
                {
                    continue;
                }
                let v = cost(&choice);
                if v < best_cost {
                    best_cost = v;
                    best.copy_from_slice(&choice);
                }
            }
        } else if m > 6 {
            for _round in 0..8 {
                let mut improved = false;
                for k in 0..m {
                    for s in [KEEP, LIT, BLOCKED] {
                        if s != KEEP && deltas[k].1[s as usize] == [0.0; 3] {
                            continue;
                        }
                        let old = best[k];
                        best[k] = s;
                        let v = cost(&best);
                        if v < best_cost {
                            best_cost = v;
                            improved = true;
                        } else {
                            best[k] = old;
                        }
                    }
                }
                if !improved {
                    break;
                }
            }
        }
        let mut r = r0;
        for (k, &(j, d)) in deltas.iter().enumerate() {
            states[j][p] = best[k];
            for c in 0..3 {
                r[c] -= d[best[k] as usize][c];
            }
        }
        unexplained_map[p] = max_abs(r) > tolerance;
    }

    let compared = set.iter().filter(|&&b| b).count();
    let pct = |k: usize, of: usize| {
        if of == 0 {
            0.0
        } else {
            100.0 * k as f64 / of as f64
        }
    };
    let mut any_false = vec![false; n];
    let mut any_missing = vec![false; n];
    let reports: Vec<LightReport> = lights
        .iter()
        .zip(&states)
        .map(|(l, st)| {
            let boundary = boundary(l, w, h);
            let dist = distance_transform(&boundary, w, h);
            let mut verdict = vec![AGREE; n];
            let (mut fl, mut ms) = (Vec::new(), Vec::new());
            let (mut cand_false, mut cand_missing) = (0usize, 0usize);
            for p in 0..n {
                if !set[p] {
                    continue;
                }
                let gives = max_abs(sub(l.ambient[p], l.rendered[p])) > tolerance;
                let blocks = max_abs(sub(l.unshadowed[p], l.rendered[p])) > tolerance;
                cand_false += gives as usize;
                cand_missing += blocks as usize;
                match st[p] {
                    BLOCKED => {
                        verdict[p] = FALSE_SHADOW;
                        any_false[p] = true;
                        fl.push(dist[p]);
                    }
                    LIT => {
                        verdict[p] = MISSING_SHADOW;
                        any_missing[p] = true;
                        ms.push(dist[p]);
                    }
                    _ => {}
                }
            }
            let wrong = |d: &mut Vec<f64>, cand: usize| Wrong {
                pixels: d.len(),
                percent_of_candidates: pct(d.len(), cand),
                percent_of_image: pct(d.len(), compared),
                distance_px: distances(d),
            };
            LightReport {
                light: l.index,
                false_shadow: wrong(&mut fl, cand_false),
                missing_shadow: wrong(&mut ms, cand_missing),
                boundary_pixels: boundary.iter().filter(|&&b| b).count(),
                by_class: by_class(l, reference, test, set, flip_ldr),
                verdict,
                edge_distance: dist
                    .iter()
                    .map(|&d| if d.is_finite() { d as f32 } else { -1.0 })
                    .collect(),
                boundary,
            }
        })
        .collect();
    let count = |v: &[bool]| v.iter().filter(|&&b| b).count();
    let unexplained = count(&unexplained_map);
    Breakdown {
        lights: reports,
        false_shadow_percent: pct(count(&any_false), compared),
        missing_shadow_percent: pct(count(&any_missing), compared),
        unexplained,
        unexplained_percent: pct(unexplained, compared),
        unexplained_map,
    }
}

fn distances(d: &mut [f64]) -> Distance {
    if d.is_empty() || d.iter().any(|x| !x.is_finite()) {
        return Distance::default();
    }
    d.sort_by(f64::total_cmp);
    let mid = d.len() / 2;
    let median = if d.len() % 2 == 1 {
        d[mid]
    } else {
        0.5 * (d[mid - 1] + d[mid])
    };
    Distance {
        mean: Some(d.iter().sum::<f64>() / d.len() as f64),
        median: Some(median),
        max: d.last().copied(),
    }
}

fn by_class(
    l: &RefLight,
    reference: &Reference,
    test: &[Rgb],
    set: &[bool],
    flip: &[f32],
) -> ByClass {
    let mut acc = [(0usize, 0.0f64, 0.0f64, 0.0f64); 3];
    for p in 0..set.len() {
        let c = l.class[p] as usize;
        if !set[p] || c > 2 {
            continue;
        }
        let d = sub(test[p], reference.rgb[p]);
        let a = &mut acc[c];
        a.0 += 1;
        a.1 += d.iter().map(|x| x * x).sum::<f64>();
        a.2 += d.iter().map(|x| x.abs()).sum::<f64>();
        a.3 += flip[p] as f64;
    }
    let s = |a: (usize, f64, f64, f64)| {
        let n = a.0.max(1) as f64;
        ClassStats {
            pixels: a.0,
            rmse: (a.1 / (3.0 * n)).sqrt(),
            mean_abs: a.2 / (3.0 * n),
            flip_ldr: a.3 / n,
        }
    };
    ByClass {
        lit: s(acc[0]),
        self_: s(acc[1]),
        cast: s(acc[2]),
    }
}

/// The reference's cast-shadow boundary of one light: cast pixels with a lit 4-neighbour and lit
/// pixels with a cast 4-neighbour.
fn boundary(l: &RefLight, w: usize, h: usize) -> Vec<bool> {
    const LIT_C: u8 = 0;
    const CAST_C: u8 = 2;
    let mut b = vec![false; w * h];
    for y in 0..h {
        for x in 0..w {
            let c = l.class[y * w + x];
            let other = match c {
                LIT_C => CAST_C,
                CAST_C => LIT_C,
                _ => continue,
            };
            let mut nb = [None; 4];
            if x > 0 {
                nb[0] = Some(y * w + x - 1);
            }
            if x + 1 < w {
                nb[1] = Some(y * w + x + 1);
            }
            if y > 0 {
                nb[2] = Some((y - 1) * w + x);
            }
            if y + 1 < h {
                nb[3] = Some((y + 1) * w + x);
            }
            b[y * w + x] = nb.iter().flatten().any(|&q| l.class[q] == other);
        }
    }
    b
}

/// The exact Euclidean distance (in pixels) from each pixel to the nearest `true` pixel; infinite
/// everywhere when there is none.
pub fn distance_transform(seeds: &[bool], w: usize, h: usize) -> Vec<f64> {
    const INF: f64 = 1e20;
    let mut f: Vec<f64> = seeds.iter().map(|&s| if s { 0.0 } else { INF }).collect();
    if !seeds.iter().any(|&s| s) {
        return vec![f64::INFINITY; w * h];
    }
    let mut line = Vec::new();
    let mut out = Vec::new();
    for x in 0..w {
        line.clear();
        line.extend((0..h).map(|y| f[y * w + x]));
        edt_1d(&line, &mut out);
        for y in 0..h {
            f[y * w + x] = out[y];
        }
    }
    for y in 0..h {
        line.clear();
        line.extend_from_slice(&f[y * w..(y + 1) * w]);
        edt_1d(&line, &mut out);
        f[y * w..(y + 1) * w].copy_from_slice(&out);
    }
    f.iter().map(|v| v.sqrt()).collect()
}

/// The lower envelope of parabolas (q − i)² + f(i): squared distances along one line.
fn edt_1d(f: &[f64], out: &mut Vec<f64>) {
    let n = f.len();
    out.clear();
    out.resize(n, 0.0);
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f64; n + 1];
    let mut k = 0usize;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    let inter = |q: usize, p: usize| {
        ((f[q] + (q * q) as f64) - (f[p] + (p * p) as f64)) / (2.0 * q as f64 - 2.0 * p as f64)
    };
    for q in 1..n {
        let mut s = inter(q, v[k]);
        while s <= z[k] {
            k -= 1;
            s = inter(q, v[k]);
        }
        k += 1;
        v[k] = q;
        z[k] = s;
        z[k + 1] = f64::INFINITY;
    }
    k = 0;
    for (q, o) in out.iter_mut().enumerate() {
        while z[k + 1] < q as f64 {
            k += 1;
        }
        let d = q as f64 - v[k] as f64;
        *o = d * d + f[v[k]];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_transform_is_exact() {
        // Against brute force on a scatter of seeds.
        let (w, h) = (23, 17);
        let seeds: Vec<bool> = (0..w * h).map(|i| (i * 7919) % 37 == 0).collect();
        let d = distance_transform(&seeds, w, h);
        for p in 0..w * h {
            let (x, y) = ((p % w) as f64, (p / w) as f64);
            let brute = (0..w * h)
                .filter(|&q| seeds[q])
                .map(|q| ((q % w) as f64 - x).hypot((q / w) as f64 - y))
                .fold(f64::INFINITY, f64::min);
            assert!((d[p] - brute).abs() < 1e-9, "{p}: {} vs {brute}", d[p]);
        }
        assert!(
            distance_transform(&[false; 6], 3, 2)
                .iter()
                .all(|v| v.is_infinite())
        );
    }
}
