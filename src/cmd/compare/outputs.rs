//! `phongrt compare`'s files: the per-pixel layers as one EXR and the breakdown as a colour-coded
//! PNG (legend in docs/compare.md). Both are staged; the caller commits them together.

use crate::error::Result;
use crate::film::{self, Staged};

use super::inputs::{Reference, Rgb};
use super::options::CompareOptions;
use super::shadows::Breakdown;
use super::shadows::{FALSE_SHADOW, MISSING_SHADOW};

/// The per-pixel maps the outputs draw from.
pub(crate) struct Maps<'a> {
    pub compared: &'a [bool],
    pub silhouette: Option<&'a Vec<bool>>,
    pub flip_ldr: &'a [f32],
    pub flip_hdr: &'a [f32],
    pub breakdown: Option<&'a Breakdown>,
}

/// The PNG's colours (8-bit sRGB).
pub const NOT_COMPARED: [u8; 3] = [0, 0, 0];
pub const FALSE: [u8; 3] = [230, 30, 30];
pub const MISSING: [u8; 3] = [30, 120, 255];
pub const BOTH: [u8; 3] = [220, 40, 220];
pub const UNEXPLAINED: [u8; 3] = [255, 165, 0];
pub const BOUNDARY: [u8; 3] = [40, 200, 40];

pub fn stage(
    opts: &CompareOptions,
    reference: &Reference,
    test: &[Rgb],
    maps: &Maps,
) -> Result<Vec<Staged>> {
    let (w, h) = (reference.width, reference.height);
    let n = w * h;
    let mut staged = Vec::new();
    if let Some(path) = &opts.output {
        let mut ch: Vec<(String, Vec<f32>)> = Vec::new();
        for (c, name) in ["R", "G", "B"].iter().enumerate() {
            ch.push((name.to_string(), test.iter().map(|p| p[c]).collect()));
            ch.push((
                format!("difference.{name}"),
                test.iter()
                    .zip(&reference.rgb)
                    .map(|(t, r)| t[c] - r[c])
                    .collect(),
            ));
        }
        ch.push(("flip.ldr".into(), maps.flip_ldr.to_vec()));
        ch.push(("flip.hdr".into(), maps.flip_hdr.to_vec()));
        if let Some(s) = maps.silhouette {
            ch.push((
                "compare.silhouette".into(),
                s.iter().map(|&b| b as u8 as f32).collect(),
            ));
        }
        if let Some(b) = maps.breakdown {
            ch.push((
                "compare.unexplained".into(),
                b.unexplained_map.iter().map(|&b| b as u8 as f32).collect(),
            ));
            for l in &b.lights {
                let i = l.light;
                ch.push((
                    format!("light{i}.verdict"),
                    l.verdict.iter().map(|&v| v as f32).collect(),
                ));
                ch.push((format!("light{i}.edge_distance"), l.edge_distance.clone()));
                ch.push((
                    format!("light{i}.boundary"),
                    l.boundary.iter().map(|&b| b as u8 as f32).collect(),
                ));
            }
        }
        let mut header = film::header(None, None);
        header.push((
            "phongrt.compare.reference".into(),
            reference.path.display().to_string(),
        ));
        header.push((
            "phongrt.compare.test".into(),
            opts.test.path.display().to_string(),
        ));
        staged.push(film::stage_exr_channels(path, w, h, &ch, &header)?);
    }
    if let Some(path) = &opts.png {
        let mut bytes = Vec::with_capacity(n * 3);
        for p in 0..n {
            let c = if !maps.compared[p] {
                NOT_COMPARED
            } else if let Some(b) = maps.breakdown {
                let f = b.lights.iter().any(|l| l.verdict[p] == FALSE_SHADOW);
                let m = b.lights.iter().any(|l| l.verdict[p] == MISSING_SHADOW);
                match (f, m) {
                    (true, true) => BOTH,
                    (true, false) => FALSE,
                    (false, true) => MISSING,
                    _ if b.unexplained_map[p] => UNEXPLAINED,
                    _ if b.lights.iter().any(|l| l.boundary[p]) => BOUNDARY,
                    _ => grey(reference.rgb[p]),
                }
            } else {
                grey(reference.rgb[p])
            };
            bytes.extend_from_slice(&c);
        }
        staged.push(film::stage_png_rgb8(path, w as u32, h as u32, &bytes)?);
    }
    Ok(staged)
}

/// The reference's luminance as a dimmed grey (code 40 to 150), so that the colours stand out.
fn grey(p: Rgb) -> [u8; 3] {
    let y = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
    let v = 40 + (film::srgb8(y) as u32 * 110 / 255) as u8;
    [v, v, v]
}
