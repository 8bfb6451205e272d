//! Tiles of one image: the `--tiles` grid of `phongrt batch` and `phongrt merge`, which joins tile EXRs
//! back into the full image.
//!
//! A tile EXR is a standard EXR placed in its image: its data window is the tile's rectangle and its
//! display window the full image (so `exrheader`, `oiiotool` and compositors put it in place), and its
//! header has the grid as typed `int` attributes `phongrt.tile.rows`, `phongrt.tile.cols`,
//! `phongrt.tile.row`, `phongrt.tile.col`, next to the batch's text attribute `phongrt.batch.hash`,
//! which identifies the image (scene, overrides, meshes, phongrt version). A tile is rendered by the
//! same loop as the whole image, on the tile's region in image coordinates
//! ([`crate::render::render_region`]), so the merged image is bit-identical to the untiled render.
//! `phongrt merge` stops on SIGINT, SIGTERM and SIGHUP before writing anything ([`run_merge`]).

use std::path::{Path, PathBuf};
use std::str::FromStr;

use crate::error::{Error, Result};
use crate::film::{self, ExrPlace, Film, Header, Placement};
use crate::render::Region;

/// Header keys (EXR `int`) of a tile: the grid's rows and columns, and the tile's row and column.
pub const TILE_ROWS: &str = "phongrt.tile.rows";
pub const TILE_COLS: &str = "phongrt.tile.cols";
pub const TILE_ROW: &str = "phongrt.tile.row";
pub const TILE_COL: &str = "phongrt.tile.col";
/// Header key (EXR `int`) of a merged image: how many tiles it was joined from.
pub const MERGED_TILES: &str = "phongrt.merged.tiles";
/// The header key of the batch hash (see [`crate::cmd::batch`]).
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

    /// How tile (row, col) of a `width × height` image is placed in its EXR: data window = its region,
    /// display window = the image, the grid and its index as `int` attributes.
    pub fn placement(&self, row: u32, col: u32, width: u32, height: u32) -> Placement {
        let r = self.region(row, col, width, height);
        Placement {
            origin: (r.x0, r.y0),
            full: Some((width, height)),
            ints: vec![
                (TILE_ROWS.to_string(), self.rows as i32),
                (TILE_COLS.to_string(), self.cols as i32),
                (TILE_ROW.to_string(), row as i32),
                (TILE_COL.to_string(), col as i32),
            ],
        }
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

/// Whether the EXR whose header is `found` is placed as `place` says for a `width × height` film
/// (same data window origin and size, same display window, the same tile attributes, and none where
/// `place` has none).
pub fn placed_as(found: &ExrPlace, place: &Placement, width: u32, height: u32) -> bool {
    let o = (place.origin.0 as i32, place.origin.1 as i32);
    let display = match place.full {
        Some((w, h)) => ((0, 0), (w as usize, h as usize)),
        None => (o, (width as usize, height as usize)),
    };
    let tile_keys = [TILE_ROWS, TILE_COLS, TILE_ROW, TILE_COL];
    found.data_origin == o
        && found.data_size == (width as usize, height as usize)
        && (found.display_origin, found.display_size) == display
        && tile_keys
            .iter()
            .all(|k| found.int(k) == place.ints.iter().find(|(pk, _)| pk == k).map(|&(_, v)| v))
}

/// A tile file's grid, its index in it, and the image (display window) it belongs to.
struct TileOf {
    grid: TileGrid,
    row: u32,
    col: u32,
    width: u32,
    height: u32,
}

fn tile_of(path: &Path, place: &ExrPlace) -> Result<TileOf> {
    let int = |key: &str| -> Result<u32> {
        let v = place.int(key).ok_or_else(|| {
            Error::input(
                path,
                format!(
                    "not a phongrt tile: int attribute `{key}` is missing (was it rendered with --tiles?)"
                ),
            )
        })?;
        u32::try_from(v)
            .map_err(|_| Error::input(path, format!("header attribute `{key}` = {v} is negative")))
    };
    let (rows, cols, row, col) = (
        int(TILE_ROWS)?,
        int(TILE_COLS)?,
        int(TILE_ROW)?,
        int(TILE_COL)?,
    );
    if rows == 0 || cols == 0 || row >= rows || col >= cols {
        return Err(Error::input(
            path,
            format!("tile ({row}, {col}) is not in a {rows}x{cols} grid"),
        ));
    }
    let (w, h) = place.display_size;
    if place.display_origin != (0, 0)
        || w == 0
        || h == 0
        || w > u32::MAX as usize
        || h > u32::MAX as usize
    {
        return Err(Error::input(
            path,
            format!(
                "display window {}x{} at ({}, {}) is not an image with its corner at (0, 0)",
                w, h, place.display_origin.0, place.display_origin.1
            ),
        ));
    }
    Ok(TileOf {
        grid: TileGrid { rows, cols },
        row,
        col,
        width: w as u32,
        height: h as u32,
    })
}

/// `phongrt merge TILES... -o OUT.exr [--png OUT.png]`: checks the output paths (never one of the
/// tiles), then [`merge`]s. SIGINT, SIGTERM and SIGHUP stop it between tiles or before the outputs
/// are committed: nothing is written, exit code 130.
pub fn run_merge(tiles: &[PathBuf], output: &Path, png: Option<&Path>) -> Result<()> {
    crate::util::interrupt::install();
    crate::util::outputs::check_output(output, "exr")?;
    if let Some(p) = png {
        crate::util::outputs::check_output(p, "png")?;
    }
    for out in std::iter::once(output).chain(png) {
        crate::util::outputs::refuse_input_as_output(out, tiles)?;
    }
    merge(tiles, output, png)
}

/// Before any pixel of the merged image is allocated, from the tiles' headers alone: the tiles must
/// claim enough pixels to cover the image the first one names (a 400-byte file can claim a 30000²
/// image), and that image's planes must fit in the memory the process can get.
fn check_claims(tiles: &[PathBuf], png: bool) -> Result<()> {
    let Some(first_path) = tiles.first() else {
        return Ok(());
    };
    let mut full = None;
    let mut claimed = 0u64;
    // Tiles of another image or grid than the first: the merge names them (after this check).
    let mut mixed = false;
    for path in tiles {
        let place = film::read_place(path)?;
        let tile = tile_of(path, &place)?;
        let (w, h, grid) = *full.get_or_insert((tile.width, tile.height, tile.grid));
        if (tile.width, tile.height, tile.grid) == (w, h, grid) {
            let r = tile.grid.region(tile.row, tile.col, w, h);
            claimed += u64::from(r.width) * u64::from(r.height);
        } else {
            mixed = true;
        }
    }
    let Some((w, h, _)) = full else {
        return Ok(());
    };
    let pixels = u64::from(w) * u64::from(h);
    if claimed < pixels && !mixed {
        return Err(Error::input(
            first_path,
            format!(
                "the tiles given claim {claimed} of the {w}x{h} image's {pixels} pixels: {} pixels are missing, so they cannot cover it; pass every tile of the image",
                pixels - claimed
            ),
        ));
    }
    // The film and the owner of every pixel (4 bytes), as the merge holds them.
    let need = crate::util::limits::image_bytes(w, h, 0, png).saturating_add(pixels * 4);
    crate::util::limits::check_memory(first_path, &format!("merging a {w}x{h} image"), need)
}

/// Joins tile EXRs into the full image. The tiles must all belong to one image (same display window,
/// grid and batch hash), each must be the tile of the grid its header names (data window = that
/// tile's rectangle), they must not overlap, and together cover every pixel; otherwise nothing is
/// written. A stop signal ([`crate::util::interrupt`]) ends it before the next tile or before the commit.
pub fn merge(tiles: &[PathBuf], output: &Path, png: Option<&Path>) -> Result<()> {
    let first_path = tiles
        .first()
        .ok_or_else(|| Error::Usage("merge: no tile files given".into()))?;
    check_claims(tiles, png.is_some())?;
    let mut full: Option<(u32, u32, TileGrid, Option<String>)> = None;
    let mut header: Header = Vec::new();
    let mut film = Film::new(0, 0);
    let mut owner: Vec<u32> = Vec::new();
    let interrupted = || Error::Interrupted("interrupted: nothing was written".into());
    for (i, path) in tiles.iter().enumerate() {
        if crate::util::interrupt::requested() {
            return Err(interrupted());
        }
        let place = film::read_place(path)?;
        let tile = tile_of(path, &place)?;
        let (img_w, img_h) = (tile.width, tile.height);
        let data = film::read_exr(path)?;
        let hash = place.text(HASH_KEY).map(str::to_string);
        match &full {
            None => {
                full = Some((img_w, img_h, tile.grid, hash.clone()));
                film = Film::new(img_w, img_h);
                // Layers (AOVs) travel with the tiles: every channel besides R, G, B, A.
                for (n, _) in &data.channels {
                    if !["R", "G", "B", "A"].contains(&n.as_str()) {
                        film.add_layer(n, vec![0.0; img_w as usize * img_h as usize])
                            .map_err(|m| Error::input(path, m))?;
                    }
                }
                owner = vec![u32::MAX; img_w as usize * img_h as usize];
                header = place
                    .texts
                    .iter()
                    .filter(|(k, _)| !k.starts_with("phongrt.tile."))
                    .cloned()
                    .collect();
            }
            Some((w, h, grid, first_hash)) => {
                if (img_w, img_h) != (*w, *h) {
                    return Err(Error::input(
                        path,
                        format!(
                            "belongs to a {img_w}x{img_h} image, but {} belongs to a {w}x{h} image",
                            first_path.display()
                        ),
                    ));
                }
                if tile.grid != *grid {
                    return Err(Error::input(
                        path,
                        format!(
                            "is a tile of a {} grid, but {} is one of a {grid} grid",
                            tile.grid,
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
        let want = tile.grid.region(tile.row, tile.col, img_w, img_h);
        let (x0, y0) = (want.x0, want.y0);
        let (tw, th) = (data.width, data.height);
        if place.data_origin != (x0 as i32, y0 as i32)
            || (tw, th) != (want.width as usize, want.height as usize)
        {
            return Err(Error::input(
                path,
                format!(
                    "tile ({}, {}) of a {} grid over {img_w}x{img_h} is {}x{} at ({x0}, {y0}), but its data window is {tw}x{th} at ({}, {})",
                    tile.row,
                    tile.col,
                    tile.grid,
                    want.width,
                    want.height,
                    place.data_origin.0,
                    place.data_origin.1
                ),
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
        let mut want: Vec<String> = film.layers().iter().map(|(n, _)| n.clone()).collect();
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
            .layers()
            .iter()
            .map(|(n, _)| data.channel(n).unwrap_or(&[]))
            .collect();
        for ty in 0..th {
            for tx in 0..tw {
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
                let src = ty * tw + tx;
                film.rgba[at] = [
                    planes[0][src],
                    planes[1][src],
                    planes[2][src],
                    planes[3][src],
                ];
                for (plane, src_plane) in film.layer_planes_mut().zip(&layer_src) {
                    plane[at] = src_plane[src];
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
    let place = Placement {
        ints: vec![(
            MERGED_TILES.to_string(),
            tiles.len().min(i32::MAX as usize) as i32,
        )],
        ..Placement::default()
    };
    // Both files are staged first; a signal until the commit removes them (dropping a Staged does).
    let staged_exr = film::stage_exr_placed(output, &film, &header, &place)?;
    let staged_png = png.map(|p| film::stage_png(p, &film)).transpose()?;
    if crate::util::interrupt::requested() {
        return Err(interrupted());
    }
    staged_exr.commit()?;
    if let Some(p) = staged_png {
        p.commit()?;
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
