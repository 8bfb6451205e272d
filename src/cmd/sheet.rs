//! `phongrt sheet DIR -o SHEET.png [--columns N] [--diff A,B]...`: a labelled contact sheet of the EXRs
//! under a folder (e.g. what `phongrt batch scenes/lecture/deck.txt -o deck` wrote).
//!
//! Tiles are the EXRs found below DIR (recursively, hidden entries skipped), sorted by their path
//! relative to DIR, each shown as its R, G, B in 8-bit sRGB (clamped to [0, 1], as `--png`), shrunk
//! (nearest pixel) to fit a cell of `--tile-width` × ¾ of it, and labelled (with [`crate::util::plot`]) with
//! its path without `.exr` (underscores as spaces). `--diff A,B` adds a tile after the later of A and
//! B: mean(R, G, B) of A minus that of B in `phongrt diff`'s diverging colour map, scaled by
//! 1 / max |A − B|.

use std::path::{Path, PathBuf};

use crate::cmd::diff::colormap;
use crate::error::{Error, Result};
use crate::film::{self, ExrData, read_exr};
use crate::util::plot::{self, Rgb};

/// What `phongrt sheet` was asked for.
#[derive(Clone, Debug)]
pub struct SheetOptions {
    pub dir: PathBuf,
    pub output: PathBuf,
    pub columns: u32,
    pub tile_width: u32,
    /// Pairs of tile names (paths relative to DIR without `.exr`).
    pub diffs: Vec<(String, String)>,
}

/// One tile: 8-bit sRGB pixels and a label.
struct Tile {
    label: String,
    width: u32,
    height: u32,
    rgb: Vec<u8>,
}

/// Height of the label strip under each tile, in pixels.
const LABEL_H: u32 = 22;
const GAP: u32 = 6;

/// Every `.exr` below `dir` (hidden entries skipped), as (name relative to `dir` without `.exr`, path).
fn find_exrs(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<(String, PathBuf)>) -> Result<()> {
        let entries = std::fs::read_dir(dir)
            .map_err(|e| Error::input(dir, format!("cannot read folder: {e}")))?;
        for e in entries {
            let e = e.map_err(|e| Error::input(dir, format!("cannot read folder: {e}")))?;
            let p = e.path();
            if e.file_name().to_string_lossy().starts_with('.') {
                continue;
            }
            if p.is_dir() {
                walk(root, &p, out)?;
            } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("exr")) {
                let rel = p.strip_prefix(root).unwrap_or(&p).with_extension("");
                out.push((rel.to_string_lossy().replace('\\', "/"), p));
            }
        }
        Ok(())
    }
    if !dir.is_dir() {
        return Err(Error::input(dir, "not a folder"));
    }
    let mut out = Vec::new();
    walk(dir, dir, &mut out)?;
    out.sort();
    Ok(out)
}

fn rgb_planes<'a>(e: &'a ExrData, path: &Path) -> Result<[&'a [f32]; 3]> {
    let get = |c: &str| {
        e.channel(c)
            .ok_or_else(|| Error::input(path, format!("no {c} channel")))
    };
    Ok([get("R")?, get("G")?, get("B")?])
}

fn label_of(name: &str) -> String {
    name.replace('_', " ")
}

/// A name's leading number where it has one ("22_shading_phong" → "22"), else the whole name.
fn short(name: &str) -> String {
    let stem = name.rsplit('/').next().unwrap_or(name);
    let digits: String = stem.chars().take_while(|c| c.is_ascii_digit()).collect();
    if digits.is_empty() {
        label_of(name)
    } else {
        digits
    }
}

/// The label cut to about `width` pixels of 15-px text.
fn fit(label: &str, width: u32) -> String {
    let max = (width / 8).max(4) as usize;
    if label.chars().count() <= max {
        label.to_string()
    } else {
        let mut s: String = label.chars().take(max - 1).collect();
        s.push('…');
        s
    }
}

/// Reads the tiles (and the difference tiles) in sheet order.
fn tiles(opts: &SheetOptions) -> Result<Vec<Tile>> {
    let found = find_exrs(&opts.dir)?;
    if found.is_empty() {
        return Err(Error::input(&opts.dir, "no .exr files in this folder"));
    }
    let mut images = Vec::new();
    for (name, path) in &found {
        images.push((name.clone(), path.clone(), read_exr(path)?));
    }
    let index = |n: &str| {
        images
            .iter()
            .position(|(name, _, _)| name == n)
            .ok_or_else(|| {
                Error::Usage(format!(
                    "--diff: no image '{n}' in {} (names are paths below it without .exr)",
                    opts.dir.display()
                ))
            })
    };
    // Where each difference goes: after the later of its two images.
    let mut after: Vec<Vec<Tile>> = (0..images.len()).map(|_| Vec::new()).collect();
    for (a, b) in &opts.diffs {
        let (ia, ib) = (index(a)?, index(b)?);
        let (ea, eb) = (&images[ia].2, &images[ib].2);
        if (ea.width, ea.height) != (eb.width, eb.height) {
            return Err(Error::Usage(format!(
                "--diff {a},{b}: the images differ in size ({}x{} and {}x{})",
                ea.width, ea.height, eb.width, eb.height
            )));
        }
        let (pa, pb) = (
            rgb_planes(ea, &images[ia].1)?,
            rgb_planes(eb, &images[ib].1)?,
        );
        let mean =
            |p: &[&[f32]; 3], i: usize| (p[0][i] as f64 + p[1][i] as f64 + p[2][i] as f64) / 3.0;
        let d: Vec<f64> = (0..ea.width * ea.height)
            .map(|i| mean(&pa, i) - mean(&pb, i))
            .collect();
        let max = d
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs()));
        let k = if max > 0.0 { 1.0 / max } else { 1.0 };
        after[ia.max(ib)].push(Tile {
            label: format!("{} − {} (max {:.3})", short(a), short(b), max),
            width: ea.width as u32,
            height: ea.height as u32,
            rgb: d.iter().flat_map(|&v| colormap(k * v)).collect(),
        });
    }
    let mut out = Vec::new();
    for ((name, path, e), extra) in images.iter().zip(after) {
        let p = rgb_planes(e, path)?;
        let rgb = (0..e.width * e.height)
            .flat_map(|i| [p[0][i], p[1][i], p[2][i]].map(film::srgb8))
            .collect();
        out.push(Tile {
            label: label_of(name),
            width: e.width as u32,
            height: e.height as u32,
            rgb,
        });
        out.extend(extra);
    }
    Ok(out)
}

/// Draws the sheet; returns (width, height, RGB bytes).
fn draw(
    tiles: &[Tile],
    columns: u32,
    tile_width: u32,
) -> std::result::Result<(u32, u32, Vec<u8>), String> {
    let cell_w = tile_width;
    let cell_h = tile_width * 3 / 4;
    let columns = columns.clamp(1, tiles.len().max(1) as u32);
    let rows = (tiles.len() as u32).div_ceil(columns);
    let (w, h) = (
        GAP + columns * (cell_w + GAP),
        GAP + rows * (cell_h + LABEL_H + GAP),
    );
    let mut buf = vec![32u8; (w * h * 3) as usize];
    // The top-left corner of tile i's cell: rows of `columns` cells, each with its label strip below.
    let cell_origin = |i: usize| {
        let (col, row) = (i as u32 % columns, i as u32 / columns);
        (
            GAP + col * (cell_w + GAP),
            GAP + row * (cell_h + LABEL_H + GAP),
        )
    };
    for (i, t) in tiles.iter().enumerate() {
        let (x0, y0) = cell_origin(i);
        // Shrink (never enlarge) to fit the cell, keeping the aspect; nearest pixel.
        let s = (cell_w as f64 / t.width as f64)
            .min(cell_h as f64 / t.height as f64)
            .min(1.0);
        let (tw, th) = (
            ((t.width as f64 * s).round() as u32).max(1),
            ((t.height as f64 * s).round() as u32).max(1),
        );
        let (ox, oy) = (x0 + (cell_w - tw) / 2, y0 + (cell_h - th) / 2);
        for y in 0..th {
            let sy = ((y as f64 + 0.5) / s) as u32;
            for x in 0..tw {
                let sx = ((x as f64 + 0.5) / s) as u32;
                let src = ((sy.min(t.height - 1) * t.width + sx.min(t.width - 1)) * 3) as usize;
                let dst = (((oy + y) * w + ox + x) * 3) as usize;
                buf[dst..dst + 3].copy_from_slice(&t.rgb[src..src + 3]);
            }
        }
    }
    plot::draw_on(&mut buf, (w, h), |canvas| {
        for (i, t) in tiles.iter().enumerate() {
            let (x0, y0) = cell_origin(i);
            canvas.text(
                &fit(&t.label, cell_w),
                (x0 as i32 + 2, (y0 + cell_h + 3) as i32),
                15.0,
                Rgb(235, 235, 235),
            )?;
        }
        Ok(())
    })?;
    Ok((w, h, buf))
}

/// Runs `phongrt sheet`.
pub fn run(opts: &SheetOptions) -> Result<()> {
    crate::util::outputs::check_output(&opts.output, "png")?;
    if opts.columns == 0 || opts.tile_width < 16 {
        return Err(Error::Usage(
            "--columns must be at least 1 and --tile-width at least 16".into(),
        ));
    }
    let tiles = tiles(opts)?;
    let (w, h, bytes) =
        draw(&tiles, opts.columns, opts.tile_width).map_err(|m| Error::input(&opts.output, m))?;
    film::stage_png_rgb8(&opts.output, w, h, &bytes)?.commit()?;
    crate::util::ui::print_err(&format!(
        "phongrt: sheet of {} tiles, {w}x{h}, written to {}",
        tiles.len(),
        opts.output.display()
    ));
    Ok(())
}

/// Parses `A,B` for `--diff`.
pub fn parse_pair(s: &str) -> std::result::Result<(String, String), String> {
    match s.split_once(',') {
        Some((a, b)) if !a.trim().is_empty() && !b.trim().is_empty() => {
            Ok((a.trim().to_string(), b.trim().to_string()))
        }
        _ => Err(format!("expected A,B (two image names), got '{s}'")),
    }
}
