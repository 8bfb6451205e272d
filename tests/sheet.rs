//! `phongrt sheet` and the lecture deck: the sheet's size and tiles from known EXRs, its difference
//! tile in `phongrt diff`'s colour map, bad input exit 2 with nothing written; the deck's job list
//! names every scene of scenes/lecture once, in slide order, and each compiles.

mod common;

use common::TestDir;
use phongrt::cmd::diff::colormap;
use phongrt::film::{Film, srgb8, write_exr};
use std::path::Path;
use std::process::Command;

fn phongrt(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .output()
        .unwrap()
}

/// A w×h film whose pixel (x, y) is `f(x, y)` in R, G and B.
fn exr(path: &Path, w: u32, h: u32, f: impl Fn(u32, u32) -> f32) {
    let mut film = Film::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let v = f(x, y);
            film.rgba[(y * w + x) as usize] = [v, v * 0.5, v * 0.25, 1.0];
        }
    }
    write_exr(path, &film, &Vec::new()).unwrap();
}

#[test]
fn sheet_layout_tiles_and_difference() {
    let dir = TestDir::new("sheet");
    let imgs = dir.mkdir("imgs");
    // Two 40×30 images; b is a except for a bright 5×5 block at (10..15, 10..15).
    exr(&imgs.join("01_a.exr"), 40, 30, |x, _| x as f32 / 40.0);
    exr(&imgs.join("02_b.exr"), 40, 30, |x, y| {
        if (10..15).contains(&x) && (10..15).contains(&y) {
            0.9
        } else {
            x as f32 / 40.0
        }
    });
    std::fs::write(imgs.join(".hidden.exr"), b"not read").unwrap();
    let out = dir.join("sheet.png");
    let r = phongrt(&[
        "sheet",
        imgs.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--columns",
        "2",
        "--tile-width",
        "40",
        "--diff",
        "02_b,01_a",
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let img = image::open(&out).unwrap().to_rgb8();
    // 3 tiles in 2 columns: width 6 + 2·(40 + 6), height 6 + 2·(30 + 22 + 6).
    assert_eq!((img.width(), img.height()), (6 + 2 * 46, 6 + 2 * 58));
    // Tile 0 at (6, 6), unscaled (40×30 fits the 40×30 cell): pixel (x, y) is srgb8 of its value.
    let px = |x: u32, y: u32| img.get_pixel(x, y).0;
    for (x, y) in [(0, 0), (20, 5), (39, 29)] {
        let v = x as f32 / 40.0;
        assert_eq!(
            px(6 + x, 6 + y),
            [srgb8(v), srgb8(v * 0.5), srgb8(v * 0.25)]
        );
    }
    // Tile 1 (b) at (52, 6): the block.
    assert_eq!(px(52 + 12, 6 + 12), [srgb8(0.9), srgb8(0.45), srgb8(0.225)]);
    // Tile 2 (b − a) at (6, 64): 0 outside the block, the largest difference (t = 1) inside it.
    assert_eq!(px(6 + 2, 64 + 2), colormap(0.0));
    // The largest difference is where a is darkest inside the block: x = 10.
    assert_eq!(px(6 + 10, 64 + 12), colormap(1.0));
}

#[test]
fn sheet_bad_input_is_exit_2_and_writes_nothing() {
    let dir = TestDir::new("sheet-bad");
    let imgs = dir.mkdir("imgs");
    exr(&imgs.join("a.exr"), 8, 8, |_, _| 0.5);
    exr(&imgs.join("small.exr"), 4, 4, |_, _| 0.5);
    let empty = dir.mkdir("empty");
    let out = dir.join("sheet.png");
    let o = out.to_str().unwrap();
    let i = imgs.to_str().unwrap();
    for args in [
        vec!["sheet", dir.join("missing").to_str().unwrap(), "-o", o],
        vec!["sheet", empty.to_str().unwrap(), "-o", o],
        vec!["sheet", i, "-o", o, "--diff", "a,nope"],
        vec!["sheet", i, "-o", o, "--diff", "a,small"],
        vec!["sheet", i, "-o", o, "--diff", "a"],
        vec!["sheet", i, "-o", dir.join("sheet.jpg").to_str().unwrap()],
        vec!["sheet", i, "-o", o, "--columns", "0"],
    ] {
        let r = phongrt(&args);
        assert_eq!(r.status.code(), Some(2), "{args:?}");
        assert!(!String::from_utf8_lossy(&r.stderr).contains("panicked"));
        assert!(!out.exists(), "{args:?} wrote the sheet");
    }
}

/// deck.txt lists every scene of scenes/lecture exactly once, numbered in order, and each compiles
/// and is small (the whole deck renders in seconds).
#[test]
fn the_deck_lists_every_lecture_scene_in_order() {
    let lecture = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/lecture");
    let list = std::fs::read_to_string(lecture.join("deck.txt")).unwrap();
    let listed: Vec<&str> = list
        .lines()
        .map(|l| l.split('#').next().unwrap().trim())
        .filter(|l| !l.is_empty())
        .collect();
    let mut files: Vec<String> = std::fs::read_dir(&lecture)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".toml"))
        .collect();
    files.sort();
    assert_eq!(listed, files, "deck.txt and the folder disagree");
    assert!(files.len() >= 24);
    for (i, name) in files.iter().enumerate() {
        assert!(
            name.starts_with(&format!("{:02}_", i + 1)),
            "{name} out of order"
        );
        let scene = phongrt::scene::Scene::load(&lecture.join(name)).unwrap();
        assert!(
            scene.image().width as u64 * scene.image().height as u64 * scene.image().samples as u64
                <= 320 * 240 * 4
        );
    }
}
