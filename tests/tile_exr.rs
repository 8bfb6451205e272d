//! Tile EXRs are standard EXR: each tile's data window is its rectangle and its display window the
//! full image, its grid and index typed `int` attributes. Checked with OpenEXR's `exrheader` (Debian
//! package openexr) and by placing the tiles with OpenImageIO's `oiiotool` (openimageio-tools), whose
//! image must equal `phongrt merge`'s and the untiled render. `.ci/run` installs both tools and sets
//! PHONGRT_REQUIRE_OPENEXR=1 / PHONGRT_REQUIRE_OIIO=1; elsewhere a missing tool skips its test with a
//! note. `phongrt merge` refuses tiles whose data window is not the rectangle their header names.

mod common;

use common::TestDir;
use phongrt::cmd::batch::tiles;
use phongrt::film::{self, Film, Placement};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const W: u32 = 37;
const H: u32 = 23;
const ROWS: u32 = 3;
const COLS: u32 = 4;

fn scene_text() -> String {
    format!(
        r#"[image]
width = {W}
height = {H}
samples = 2

[camera]
eye = [0, 1.5, 5]
look_at = [0, 0.6, 0]
fov_y = 40

[[light]]
kind = "point"
position = [-2, 4, 3]

[[material]]
name = "m"
diffuse = [0.7, 0.3, 0.2]
specular = [0.5, 0.5, 0.5]
shininess = 20

[[object]]
kind = "plane"
point = [0, 0, 0]
normal = [0, 1, 0]

[[object]]
kind = "sphere"
center = [0, 0.8, 0]
radius = 0.8
material = "m"
"#
    )
}

fn phongrt(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run phongrt")
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Renders the scene whole (full.exr) and as a ROWS x COLS grid of tiles (tiles/scene.tile-r-c.exr).
fn render_tiles(dir: &TestDir) -> Vec<PathBuf> {
    dir.write("scene.toml", scene_text());
    ok(&phongrt(
        &dir.path,
        &["render", "scene.toml", "-o", "full.exr"],
    ));
    ok(&phongrt(
        &dir.path,
        &[
            "batch",
            "scene.toml",
            "-o",
            "tiles",
            "--tiles",
            &format!("{ROWS}x{COLS}"),
        ],
    ));
    let mut v = Vec::new();
    for r in 0..ROWS {
        for c in 0..COLS {
            v.push(dir.join(&format!("tiles/scene.tile-{r}-{c}.exr")));
        }
    }
    v
}

/// Tile (r, c)'s rectangle, from the README's definition: rows ⌊r·H/R⌋..⌊(r+1)·H/R⌋, columns likewise.
fn rect(r: u32, c: u32) -> (u32, u32, u32, u32) {
    let (x0, x1) = (c * W / COLS, (c + 1) * W / COLS);
    let (y0, y1) = (r * H / ROWS, (r + 1) * H / ROWS);
    (x0, y0, x1, y1)
}

/// A tool that answers `--help` (or `--version`), or None (test skipped) unless `require` is set.
fn tool(name: &str, probe: &str, require: &str, install: &str) -> bool {
    if Command::new(name).arg(probe).output().is_ok() {
        return true;
    }
    assert!(
        std::env::var_os(require).is_none(),
        "{name} is required ({require} is set) but missing"
    );
    eprintln!("skipped: {name} not installed ({install})");
    false
}

#[test]
fn exrheader_sees_data_and_display_windows_and_int_attributes() {
    if !tool(
        "exrheader",
        "--help",
        "PHONGRT_REQUIRE_OPENEXR",
        "apt-get install openexr",
    ) {
        return;
    }
    let dir = TestDir::new("tile-exrheader");
    for (i, p) in render_tiles(&dir).iter().enumerate() {
        let (r, c) = (i as u32 / COLS, i as u32 % COLS);
        let out = Command::new("exrheader").arg(p).output().unwrap();
        assert!(out.status.success(), "{}", p.display());
        let text = String::from_utf8_lossy(&out.stdout);
        let (x0, y0, x1, y1) = rect(r, c);
        let want = [
            format!(
                "dataWindow (type box2i): ({x0} {y0}) - ({} {})",
                x1 - 1,
                y1 - 1
            ),
            format!("displayWindow (type box2i): (0 0) - ({} {})", W - 1, H - 1),
            format!("phongrt.tile.rows (type int): {ROWS}"),
            format!("phongrt.tile.cols (type int): {COLS}"),
            format!("phongrt.tile.row (type int): {r}"),
            format!("phongrt.tile.col (type int): {c}"),
        ];
        for line in &want {
            assert!(text.contains(line.as_str()), "{line} not in:\n{text}");
        }
    }
}

/// Equal as numbers, NaN equal to NaN (oiiotool's `--add` may turn -0 into +0; phongrt writes no NaN).
fn same(a: &[f32], b: &[f32]) -> usize {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .filter(|(x, y)| !(x == y || (x.is_nan() && y.is_nan())))
        .count()
}

#[test]
fn oiiotool_places_the_tiles_like_phongrt_merge() {
    if !tool(
        "oiiotool",
        "--help",
        "PHONGRT_REQUIRE_OIIO",
        "apt-get install openimageio-tools",
    ) {
        return;
    }
    let dir = TestDir::new("tile-oiiotool");
    let tiles = render_tiles(&dir);
    // Each tile extended to its display window (zeros outside its data window), then all summed:
    // only where every tile sits by its own header does this give the image.
    let mut args: Vec<String> = Vec::new();
    for (i, p) in tiles.iter().enumerate() {
        args.push(p.to_str().unwrap().to_string());
        args.push("--croptofull".into());
        if i > 0 {
            args.push("--add".into());
        }
    }
    args.extend(["-d", "float", "-o", "oiio.exr"].map(String::from));
    let out = Command::new("oiiotool")
        .args(&args)
        .current_dir(&dir.path)
        .output()
        .unwrap();
    ok(&out);
    let mut merge_args = vec!["merge".to_string()];
    merge_args.extend(tiles.iter().map(|p| p.to_str().unwrap().to_string()));
    merge_args.extend(["-o", "merged.exr"].map(String::from));
    ok(&phongrt(
        &dir.path,
        &merge_args.iter().map(String::as_str).collect::<Vec<_>>(),
    ));
    let oiio = film::read_exr(&dir.join("oiio.exr")).unwrap();
    let merged = film::read_exr(&dir.join("merged.exr")).unwrap();
    let full = film::read_exr(&dir.join("full.exr")).unwrap();
    assert_eq!((oiio.width, oiio.height), (W as usize, H as usize));
    for ch in ["R", "G", "B", "A"] {
        let (o, m, f) = (
            oiio.channel(ch).unwrap(),
            merged.channel(ch).unwrap(),
            full.channel(ch).unwrap(),
        );
        assert_eq!(same(o, m), 0, "{ch}: oiiotool vs phongrt merge");
        assert_eq!(same(m, f), 0, "{ch}: merge vs untiled render");
        // Not a trivially flat image: the placement would go unnoticed on one.
        let distinct: std::collections::BTreeSet<u32> = f.iter().map(|x| x.to_bits()).collect();
        assert!(ch == "A" || distinct.len() > 50, "{ch}: {}", distinct.len());
    }
}

/// `merge` checks each tile's data window against the rectangle its grid attributes name, and that
/// every tile is of one grid; tiles written with the library, one of them misplaced.
#[test]
fn merge_refuses_misplaced_tiles_and_mixed_grids() {
    let dir = TestDir::new("tile-misplaced");
    let grid = tiles::TileGrid { rows: 2, cols: 1 };
    let write = |name: &str, place: &Placement, h: u32| -> PathBuf {
        let mut film = Film::new(4, h);
        for (i, p) in film.rgba.iter_mut().enumerate() {
            *p = [i as f32, 0.5, 0.25, 1.0];
        }
        let p = dir.join(name);
        let header = vec![("phongrt.batch.hash".to_string(), "abc".to_string())];
        film::stage_exr_placed(&p, &film, &header, place)
            .unwrap()
            .commit()
            .unwrap();
        p
    };
    let top = write("top.exr", &grid.placement(0, 0, 4, 6), 3);
    let bottom = write("bottom.exr", &grid.placement(1, 0, 4, 6), 3);
    let out = dir.join("m.exr");
    tiles::merge(&[bottom.clone(), top.clone()], &out, None).unwrap();
    let m = film::read_exr(&out).unwrap();
    // Bottom tile pixel 0 (value 0) lands at row 3.
    assert_eq!(m.channel("R").unwrap()[3 * 4], 0.0);
    assert_eq!(m.channel("R").unwrap()[4], 4.0);
    std::fs::remove_file(&out).unwrap();

    // The bottom tile's header says row 1, but its data window starts at row 2.
    let mut wrong = grid.placement(1, 0, 4, 6);
    wrong.origin = (0, 2);
    let shifted = write("shifted.exr", &wrong, 3);
    let e = tiles::merge(&[top.clone(), shifted], &out, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("shifted.exr") && e.contains("data window is 4x3 at (0, 2)"),
        "{e}"
    );
    // A tile of a 3x1 grid over the same image.
    let other = tiles::TileGrid { rows: 3, cols: 1 };
    let third = write("third.exr", &other.placement(2, 0, 4, 6), 2);
    let e = tiles::merge(&[top, third], &out, None)
        .unwrap_err()
        .to_string();
    assert!(e.contains("3x1 grid") && e.contains("2x1"), "{e}");
    assert!(!out.exists());
}
