//! Tiles of one image: the `--tiles` grid of `phongrt batch` and `phongrt merge`, which joins tile EXRs
//! back into the full image.
//!
//! A tile EXR is an ordinary RGBA EXR of the tile's size whose header says where it belongs:
//! `phongrt.tile.x` / `phongrt.tile.y` (pixel offset of its top-left corner), `phongrt.image.width` /
//! `phongrt.image.height` (the full image), `phongrt.tile.grid` ("RxC") and `phongrt.tile.index`
//! ("row,col"), next to the batch's `phongrt.batch.hash`, which identifies the image (scene, overrides,
//! meshes, phongrt version). Every pixel of a tile comes from [`crate::render::render_pixel`] with its
//! image coordinates, so the merged image is bit-identical to the untiled render.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::film::{self, Film, Header};
use crate::render::Region;

pub const TILE_X: &str = "phongrt.tile.x";
pub const TILE_Y: &str = "phongrt.tile.y";
pub const TILE_GRID: &str = "phongrt.tile.grid";
pub const TILE_INDEX: &str = "phongrt.tile.index";
pub const IMAGE_WIDTH: &str = "phongrt.image.width";
pub const IMAGE_HEIGHT: &str = "phongrt.image.height";
/// The header key of the batch hash (see [`crate::batch`]).
pub const HASH_KEY: &str = "phongrt.batch.hash";

/// `--tiles RxC` (R rows by C columns of tiles) or `--tiles N` (N horizontal strips, i.e. N×1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TileGrid {
    pub rows: u32,
    pub cols: u32,
}

impl FromStr for TileGrid {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<TileGrid, String> {
        let bad = || {
            format!(
                "expected RxC (e.g. 2x3: 2 rows by 3 columns of tiles) or N (N strips), got '{s}'"
            )
        };
        let num = |t: &str| t.trim().parse::<u32>().ok().filter(|&n| n >= 1);
        let grid = match s.split_once(['x', 'X']) {
            Some((r, c)) => TileGrid {
                rows: num(r).ok_or_else(bad)?,
                cols: num(c).ok_or_else(bad)?,
            },
            None => TileGrid {
                rows: num(s).ok_or_else(bad)?,
                cols: 1,
            },
        };
        if grid.rows as u64 * grid.cols as u64 > 1 << 20 {
            return Err(format!("{s}: at most 1048576 tiles"));
        }
        Ok(grid)
    }
}

impl std::fmt::Display for TileGrid {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "{}x{}", self.rows, self.cols)
    }
}

impl TileGrid {
    pub fn count(&self) -> u32 {
        self.rows * self.cols
    }

    /// Checks that every tile of a `width × height` image is at least one pixel.
    pub fn check(&self, width: u32, height: u32) -> std::result::Result<(), String> {
        if self.rows > height || self.cols > width {
            return Err(format!(
                "--tiles {self} does not fit the {width}x{height} image (more tile rows or columns than pixels)"
            ));
        }
        Ok(())
    }

    /// Tile (row, col): rows `⌊row·H/R⌋ .. ⌊(row+1)·H/R⌋`, columns likewise.
    pub fn region(&self, row: u32, col: u32, width: u32, height: u32) -> Region {
        let cut = |i: u32, n: u32, len: u32| (i as u64 * len as u64 / n as u64) as u32;
        let (x0, x1) = (cut(col, self.cols, width), cut(col + 1, self.cols, width));
        let (y0, y1) = (cut(row, self.rows, height), cut(row + 1, self.rows, height));
        Region {
            x0,
            y0,
            width: x1 - x0,
            height: y1 - y0,
        }
    }

    /// The header entries that place tile (row, col) in its image.
    pub fn header(&self, row: u32, col: u32, width: u32, height: u32) -> Header {
        let r = self.region(row, col, width, height);
        vec![
            (TILE_GRID.to_string(), self.to_string()),
            (TILE_INDEX.to_string(), format!("{row},{col}")),
            (TILE_X.to_string(), r.x0.to_string()),
            (TILE_Y.to_string(), r.y0.to_string()),
            (IMAGE_WIDTH.to_string(), width.to_string()),
            (IMAGE_HEIGHT.to_string(), height.to_string()),
        ]
    }
}

/// The output name of tile (row, col) of `name` ("a/b.exr" → "a/b.tile-1-2.exr").
pub fn tile_name(name: &Path, row: u32, col: u32) -> PathBuf {
    let stem = name
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    name.with_file_name(format!("{stem}.tile-{row}-{col}.exr"))
}

fn attr<'a>(attrs: &'a [(String, String)], key: &str) -> Option<&'a str> {
    attrs
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

/// Joins tile EXRs into the full image. The tiles must all belong to one image (same full size, same
/// batch hash), lie inside it, not overlap, and cover every pixel; otherwise nothing is written.
pub fn merge(tiles: &[PathBuf], output: &Path, png: Option<&Path>) -> Result<()> {
    let first_path = tiles
        .first()
        .ok_or_else(|| Error::Usage("merge: no tile files given".into()))?;
    let mut full: Option<(u32, u32, Option<String>)> = None;
    let mut header: Header = Vec::new();
    let mut film = Film::new(0, 0);
    let mut owner: Vec<u32> = Vec::new();
    for (i, path) in tiles.iter().enumerate() {
        let data = film::read_exr(path)?;
        let attrs = &data.attributes;
        let num = |key: &str| -> Result<u32> {
            let v = attr(attrs, key).ok_or_else(|| {
                Error::input(path, format!("not a phongrt tile: header attribute `{key}` is missing (was it rendered with --tiles?)"))
            })?;
            v.parse::<u32>().map_err(|_| {
                Error::input(
                    path,
                    format!("header attribute `{key}` = '{v}' is not a pixel count"),
                )
            })
        };
        let (img_w, img_h, x0, y0) = (
            num(IMAGE_WIDTH)?,
            num(IMAGE_HEIGHT)?,
            num(TILE_X)?,
            num(TILE_Y)?,
        );
        let hash = attr(attrs, HASH_KEY).map(str::to_string);
        match &full {
            None => {
                if img_w == 0 || img_h == 0 {
                    return Err(Error::input(
                        path,
                        format!("image size {img_w}x{img_h} in the header is empty"),
                    ));
                }
                full = Some((img_w, img_h, hash.clone()));
                film = Film::new(img_w, img_h);
                // Layers (AOVs) travel with the tiles: every channel besides R, G, B, A.
                film.layers = data
                    .channels
                    .iter()
                    .filter(|(n, _)| !["R", "G", "B", "A"].contains(&n.as_str()))
                    .map(|(n, _)| (n.clone(), vec![0.0; img_w as usize * img_h as usize]))
                    .collect();
                owner = vec![u32::MAX; img_w as usize * img_h as usize];
                header = attrs
                    .iter()
                    .filter(|(k, _)| !k.starts_with("phongrt.tile."))
                    .cloned()
                    .collect();
            }
            Some((w, h, first_hash)) => {
                if (img_w, img_h) != (*w, *h) {
                    return Err(Error::input(
                        path,
                        format!(
                            "belongs to a {img_w}x{img_h} image, but {} belongs to a {w}x{h} image",
                            first_path.display()
                        ),
                    ));
                }
                if hash != *first_hash {
                    return Err(Error::input(
                        path,
                        format!(
                            "belongs to a different image than {} (batch hash {} vs {})",
                            first_path.display(),
                            hash.as_deref().unwrap_or("none"),
                            first_hash.as_deref().unwrap_or("none")
                        ),
                    ));
                }
            }
        }
        let (tw, th) = (data.width as u64, data.height as u64);
        if x0 as u64 + tw > img_w as u64 || y0 as u64 + th > img_h as u64 {
            return Err(Error::input(
                path,
                format!("a {tw}x{th} tile at ({x0}, {y0}) does not fit the {img_w}x{img_h} image"),
            ));
        }
        let planes: Vec<&[f32]> = ["R", "G", "B", "A"]
            .iter()
            .map(|c| {
                data.channel(c)
                    .ok_or_else(|| Error::input(path, format!("tile has no channel {c}")))
            })
            .collect::<Result<_>>()?;
        let names = |d: &film::ExrData| -> Vec<String> {
            let mut v: Vec<String> = d
                .channels
                .iter()
                .map(|(n, _)| n.clone())
                .filter(|n| !["R", "G", "B", "A"].contains(&n.as_str()))
                .collect();
            v.sort();
            v
        };
        let mut want: Vec<String> = film.layers.iter().map(|(n, _)| n.clone()).collect();
        want.sort();
        if names(&data) != want {
            return Err(Error::input(
                path,
                format!(
                    "has layers {:?}, but {} has {:?}",
                    names(&data),
                    first_path.display(),
                    want
                ),
            ));
        }
        let layer_src: Vec<&[f32]> = film
            .layers
            .iter()
            .map(|(n, _)| data.channel(n).unwrap_or(&[]))
            .collect();
        for ty in 0..th as usize {
            for tx in 0..tw as usize {
                let (x, y) = (x0 as usize + tx, y0 as usize + ty);
                let at = y * img_w as usize + x;
                if owner[at] != u32::MAX {
                    return Err(Error::input(
                        path,
                        format!(
                            "overlaps {} at pixel ({x}, {y})",
                            tiles[owner[at] as usize].display()
                        ),
                    ));
                }
                owner[at] = i as u32;
                let src = ty * tw as usize + tx;
                film.rgba[at] = [
                    planes[0][src],
                    planes[1][src],
                    planes[2][src],
                    planes[3][src],
                ];
                for (layer, src_plane) in film.layers.iter_mut().zip(&layer_src) {
                    layer.1[at] = src_plane[src];
                }
            }
        }
    }
    let missing = owner.iter().filter(|&&o| o == u32::MAX).count();
    if missing > 0 {
        let first = owner.iter().position(|&o| o == u32::MAX).unwrap_or(0);
        let w = film.width as usize;
        return Err(Error::Usage(format!(
            "merge: the tiles do not cover the {}x{} image: {missing} pixels are missing, the first at ({}, {}); pass every tile of the image",
            film.width,
            film.height,
            first % w,
            first / w
        )));
    }
    header.push(("phongrt.merged.tiles".to_string(), tiles.len().to_string()));
    film::write_exr(output, &film, &header)?;
    if let Some(p) = png {
        film::write_png(p, &film)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_parses_and_partitions() {
        assert_eq!(
            "2x3".parse::<TileGrid>().unwrap(),
            TileGrid { rows: 2, cols: 3 }
        );
        assert_eq!(
            "4".parse::<TileGrid>().unwrap(),
            TileGrid { rows: 4, cols: 1 }
        );
        for bad in ["0", "2x0", "x3", "a", "", "-1x2"] {
            assert!(bad.parse::<TileGrid>().is_err(), "{bad}");
        }
        // 3 rows over 16 pixels: 0..5, 5..10, 10..16; 2 columns over 25: 0..12, 12..25.
        let g = TileGrid { rows: 3, cols: 2 };
        assert_eq!(
            g.region(0, 0, 25, 16),
            Region {
                x0: 0,
                y0: 0,
                width: 12,
                height: 5
            }
        );
        assert_eq!(
            g.region(1, 1, 25, 16),
            Region {
                x0: 12,
                y0: 5,
                width: 13,
                height: 5
            }
        );
        assert_eq!(
            g.region(2, 1, 25, 16),
            Region {
                x0: 12,
                y0: 10,
                width: 13,
                height: 6
            }
        );
        assert!(g.check(2, 3).is_ok());
        assert!(g.check(1, 3).is_err());
        assert!(g.check(2, 2).is_err());
        assert_eq!(
            tile_name(Path::new("a/b.exr"), 1, 2),
            PathBuf::from("a/b.tile-1-2.exr")
        );
    }
}
