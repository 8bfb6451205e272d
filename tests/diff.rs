//! `phongrt diff`: the real binary on small EXRs with known differences, written with phongrt's own
//! EXR writers. Expected statistics are computed by hand from the definitions in README.md:
//! RMSE = sqrt(Σ(a−b)²/n) over finite pairs; max |a−b| at the first such pixel in row-major order;
//! PSNR = 20·log10(peak/RMSE) with peak = max |a| over A's channel (1 when 0), "inf" when RMSE = 0.

mod common;

use common::TestDir;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use phongrt::film::{self, Film, read_exr};

// ---------------------------------------------------------------------------------------------------
// Harness
// ---------------------------------------------------------------------------------------------------

const KNOWN_EXR: &[u8] = b"known bytes: this is not an EXR and must not be touched\n";
const KNOWN_PNG: &[u8] = b"known bytes: this is not a PNG and must not be touched\n";

fn phongrt(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .current_dir(cwd)
        .env_remove("RUST_BACKTRACE")
        .env_remove("RUST_LIB_BACKTRACE")
        .output()
        .expect("cannot run the phongrt binary")
}

/// Every file under `root` with its bytes.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut out = BTreeMap::new();
    for e in std::fs::read_dir(root).unwrap() {
        let p = e.unwrap().path();
        out.insert(p.clone(), std::fs::read(&p).unwrap());
    }
    out
}

/// Runs a command that must succeed; returns stdout.
fn expect_ok(dir: &TestDir, args: &[&str]) -> (String, String) {
    let out = phongrt(&dir.path, args);
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "phongrt {args:?}\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    (stdout, stderr)
}

/// Runs a command that must fail as bad input: exit 2, a short message containing every needle, no
/// panic, and no file in the folder added, removed or changed.
fn expect_bad_input(dir: &TestDir, args: &[&str], needles: &[&str]) -> String {
    let before = snapshot(&dir.path);
    let out = phongrt(&dir.path, args);
    let after = snapshot(&dir.path);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let ctx = format!(
        "phongrt {args:?}\nexit {:?}\nstderr:\n{stderr}",
        out.status.code()
    );
    assert_eq!(out.status.code(), Some(2), "{ctx}");
    assert!(!stderr.contains("panicked"), "{ctx}");
    let lines = stderr.lines().filter(|l| !l.trim().is_empty()).count();
    assert!(
        (1..=3).contains(&lines),
        "one short message expected\n{ctx}"
    );
    for n in needles {
        assert!(stderr.contains(n), "stderr must mention {n:?}\n{ctx}");
    }
    assert!(out.stdout.is_empty(), "no table on bad input\n{ctx}");
    assert_eq!(
        before, after,
        "a failing run must not touch the disk\n{ctx}"
    );
    stderr
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// One row of the table: RMSE, max, location, PSNR (all as printed), non-finite count.
#[derive(Debug)]
struct Row {
    rmse: String,
    max: String,
    at: String,
    psnr: String,
    non_finite: usize,
}

fn parse_table(stdout: &str) -> Vec<(String, Row)> {
    let mut lines = stdout.lines().skip_while(|l| !l.starts_with("channel"));
    let head: Vec<&str> = lines
        .next()
        .expect("table header")
        .split_whitespace()
        .collect();
    assert_eq!(
        head,
        [
            "channel",
            "RMSE",
            "max|A-B|",
            "at(x,y)",
            "PSNR(dB)",
            "non-finite"
        ],
        "{stdout}"
    );
    let mut rows = Vec::new();
    for l in lines {
        let t: Vec<&str> = l.split_whitespace().collect();
        if t.len() != 6 {
            break;
        }
        rows.push((
            t[0].to_string(),
            Row {
                rmse: t[1].into(),
                max: t[2].into(),
                at: t[3].into(),
                psnr: t[4].into(),
                non_finite: t[5].parse().unwrap(),
            },
        ));
    }
    assert_eq!(rows.last().map(|r| r.0.as_str()), Some("all"), "{stdout}");
    rows
}

fn row<'a>(rows: &'a [(String, Row)], name: &str) -> &'a Row {
    &rows
        .iter()
        .find(|r| r.0 == name)
        .unwrap_or_else(|| panic!("no row {name}"))
        .1
}

fn num(text: &str) -> f64 {
    text.parse()
        .unwrap_or_else(|_| panic!("not a number: {text}"))
}

/// Printed with 6 significant digits.
fn assert_close(text: &str, want: f64, what: &str) {
    let got = num(text);
    assert!(
        (got - want).abs() <= 1e-5 * want.abs().max(1e-12),
        "{what}: got {text}, want {want}"
    );
}

/// A 4x4 RGBA film whose pixel (x, y) is [0.1 + 0.05x, 0.2 + 0.01y, 0.3, 1].
/// PSNR is printed in dB with 3 decimals.
fn assert_psnr(text: &str, want: f64, what: &str) {
    let got = num(text);
    assert!(
        (got - want).abs() <= 5.1e-4,
        "{what}: got {text} dB, want {want}"
    );
    assert_eq!(
        text.split('.').nth(1).map(str::len),
        Some(3),
        "{what}: {text}"
    );
}

fn base_film() -> Film {
    let mut f = Film::new(4, 4);
    for y in 0..4 {
        for x in 0..4 {
            f.rgba[y * 4 + x] = [0.1 + 0.05 * x as f32, 0.2 + 0.01 * y as f32, 0.3, 1.0];
        }
    }
    f
}

fn decode_png(p: &Path) -> image::RgbImage {
    image::open(p).unwrap().to_rgb8()
}

const NEUTRAL: [u8; 3] = [242, 242, 242];

// ---------------------------------------------------------------------------------------------------
// Statistics and outputs
// ---------------------------------------------------------------------------------------------------

#[test]
fn an_image_against_itself_is_exactly_zero() {
    let dir = TestDir::new("self");
    let a = dir.join("a.exr");
    film::write_exr(&a, &base_film(), &vec![]).unwrap();
    let (d, png) = (dir.join("d.exr"), dir.join("d.png"));
    let (stdout, stderr) = expect_ok(&dir, &["diff", s(&a), s(&a), "-o", s(&d), "--png", s(&png)]);
    assert!(stderr.is_empty(), "{stderr}");
    let rows = parse_table(&stdout);
    let names: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(
        names,
        ["R", "G", "B", "A", "all"],
        "the beauty in R, G, B, A order first"
    );
    for (name, r) in &rows {
        assert_eq!(
            (
                r.rmse.as_str(),
                r.max.as_str(),
                r.at.as_str(),
                r.psnr.as_str(),
                r.non_finite
            ),
            ("0", "0", "-", "inf", 0),
            "row {name}\n{stdout}"
        );
    }
    let exr = read_exr(&d).unwrap();
    assert_eq!((exr.width, exr.height), (4, 4));
    let mut chans: Vec<&str> = exr.channels.iter().map(|c| c.0.as_str()).collect();
    chans.sort();
    assert_eq!(chans, ["A", "B", "G", "R"]);
    for (name, plane) in &exr.channels {
        assert!(
            plane.iter().all(|v| v.to_bits() == 0),
            "{name} must be all +0: {plane:?}"
        );
    }
    let img = decode_png(&png);
    assert_eq!(img.dimensions(), (4, 4));
    assert!(img.pixels().all(|p| p.0 == NEUTRAL));
}

/// A and B differ in two samples: A.R(2,1) is 0.5 above B's, A.G(0,3) is 0.25 below B's; R also holds
/// -1.5 (equal in both) at (3,3), so R's peak is 1.5.
fn offset_pair(dir: &TestDir) -> (PathBuf, PathBuf) {
    let mut fb = base_film();
    fb.rgba[3 * 4 + 3][0] = -1.5;
    let mut fa = fb.clone();
    fa.rgba[4 + 2][0] += 0.5;
    fa.rgba[3 * 4][1] -= 0.25;
    let (a, b) = (dir.join("a.exr"), dir.join("b.exr"));
    film::write_exr(&a, &fa, &vec![]).unwrap();
    film::write_exr(&b, &fb, &vec![]).unwrap();
    (a, b)
}

#[test]
fn a_known_offset_gives_the_hand_computed_table() {
    let dir = TestDir::new("offset");
    let (a, b) = offset_pair(&dir);
    let (stdout, _) = expect_ok(&dir, &["diff", s(&a), s(&b)]);
    let rows = parse_table(&stdout);

    // R: one sample off by 0.5 among 16.
    let r = row(&rows, "R");
    assert_close(&r.rmse, (0.25f64 / 16.0).sqrt(), "R rmse"); // 0.125
    assert_close(&r.max, 0.5, "R max");
    assert_eq!(r.at, "2,1");
    assert_psnr(&r.psnr, 20.0 * (1.5f64 / 0.125).log10(), "R psnr"); // 21.584 dB
    // G: one sample off by 0.25; A's largest |G| is 0.23 (row 3, where A.G(0,3) is 0.23 - 0.25).
    let g = row(&rows, "G");
    assert_close(&g.rmse, 0.0625, "G rmse");
    assert_close(&g.max, 0.25, "G max");
    assert_eq!(g.at, "0,3");
    let g_peak = 0.2f32 + 0.01 * 3.0;
    assert_psnr(
        &g.psnr,
        20.0 * (f64::from(g_peak) / 0.0625).log10(),
        "G psnr",
    );
    for ch in ["A", "B"] {
        let r = row(&rows, ch);
        assert_eq!(
            (r.rmse.as_str(), r.max.as_str(), r.psnr.as_str()),
            ("0", "0", "inf")
        );
    }
    // All: 64 samples, two of them off; A's largest |sample| over every channel is R's -1.5.
    let all = row(&rows, "all");
    let rmse_all = ((0.25f64 + 0.0625) / 64.0).sqrt();
    assert_close(&all.rmse, rmse_all, "all rmse");
    assert_close(&all.max, 0.5, "all max");
    assert_eq!(all.at, "2,1:R");
    assert_psnr(&all.psnr, 20.0 * (1.5 / rmse_all).log10(), "all psnr");
    assert!(rows.iter().all(|r| r.1.non_finite == 0));
}

#[test]
fn the_difference_exr_is_signed_a_minus_b() {
    let dir = TestDir::new("signed");
    let (a, b) = offset_pair(&dir);
    let d = dir.join("d.exr");
    expect_ok(&dir, &["diff", s(&a), s(&b), "-o", s(&d)]);
    let exr = read_exr(&d).unwrap();
    let r = exr.channel("R").unwrap();
    let g = exr.channel("G").unwrap();
    for i in 0..16 {
        let want_r = if i == 4 + 2 { 0.5 } else { 0.0 };
        let want_g = if i == 3 * 4 { -0.25 } else { 0.0 };
        assert!((r[i] - want_r).abs() < 1e-6, "R[{i}] = {}", r[i]);
        assert!((g[i] - want_g).abs() < 1e-6, "G[{i}] = {}", g[i]);
    }
    assert!(r[6] > 0.0 && g[12] < 0.0);
    assert!(exr.channel("B").unwrap().iter().all(|&v| v == 0.0));
    assert!(exr.channel("A").unwrap().iter().all(|&v| v == 0.0));
    // B − A is the negation.
    let d2 = dir.join("d2.exr");
    expect_ok(&dir, &["diff", s(&b), s(&a), "-o", s(&d2)]);
    let back = read_exr(&d2).unwrap();
    assert_eq!(back.channel("R").unwrap()[6], -r[6]);
    assert_eq!(back.channel("G").unwrap()[12], -g[12]);
}

/// Where A > B the PNG shows the positive hue (orange/red: R > G > B), where A < B the negative hue
/// (blue: B > G > R), and neutral grey where they are equal.
#[test]
fn the_png_shows_the_sign_in_two_hues() {
    let dir = TestDir::new("png");
    let (a, b) = offset_pair(&dir);
    let png = dir.join("d.png");
    let (stdout, _) = expect_ok(&dir, &["diff", s(&a), s(&b), "--png", s(&png)]);
    // Mean of R, G, B: +0.5/3 at (2,1), -0.25/3 at (0,3); the default scale saturates the largest.
    assert!(stdout.contains("scale k = 6 "), "{stdout}");
    let img = decode_png(&png);
    for y in 0..4 {
        for x in 0..4 {
            let p = img.get_pixel(x, y).0;
            match (x, y) {
                (2, 1) => assert_eq!(p, [200, 40, 25], "fully saturated positive end"),
                (0, 3) => assert_eq!(p, [120, 165, 225], "half-way negative stop"),
                _ => assert_eq!(p, NEUTRAL, "pixel {x},{y}"),
            }
        }
    }
    let pos = img.get_pixel(2, 1).0;
    assert!(pos[0] > pos[1] && pos[1] > pos[2]);
    let neg = img.get_pixel(0, 3).0;
    assert!(neg[2] > neg[1] && neg[1] > neg[0]);

    // An explicit scale: t = 3·(0.5/3) = 0.5 → the orange middle stop; t = -0.25 → lighter blue.
    expect_ok(
        &dir,
        &["diff", s(&a), s(&b), "--png", s(&png), "--scale", "3"],
    );
    let img = decode_png(&png);
    assert_eq!(img.get_pixel(2, 1).0, [245, 165, 85]);
    let n = img.get_pixel(0, 3).0;
    assert!(n[2] > n[0] && n[0] > 120 && n[0] < 242, "{n:?}");
    assert_eq!(img.get_pixel(3, 3).0, NEUTRAL);
}

#[test]
fn layer_channels_are_compared_by_name() {
    let dir = TestDir::new("layers");
    let n = 2 * 3;
    let plane = |v: f32| vec![v; n];
    let mut depth = plane(4.0);
    let chans_b = vec![
        ("R".to_string(), plane(0.5)),
        ("G".to_string(), plane(0.5)),
        ("B".to_string(), plane(0.5)),
        ("diffuse.R".to_string(), plane(0.25)),
        ("depth.Z".to_string(), depth.clone()),
    ];
    depth[5] = 6.0; // pixel (1, 2) of a 2x3 image, 2 farther in A
    let mut chans_a = chans_b.clone();
    chans_a[4].1 = depth;
    let (a, b) = (dir.join("a.exr"), dir.join("b.exr"));
    film::stage_exr_channels(&a, 2, 3, &chans_a, &vec![])
        .unwrap()
        .commit()
        .unwrap();
    film::stage_exr_channels(&b, 2, 3, &chans_b, &vec![])
        .unwrap()
        .commit()
        .unwrap();
    let d = dir.join("d.exr");
    let (stdout, _) = expect_ok(&dir, &["diff", s(&a), s(&b), "-o", s(&d)]);
    let rows = parse_table(&stdout);
    let names: Vec<&str> = rows.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(names, ["R", "G", "B", "depth.Z", "diffuse.R", "all"]);
    let z = row(&rows, "depth.Z");
    assert_close(&z.rmse, (4.0f64 / 6.0).sqrt(), "depth rmse");
    assert_eq!((z.max.as_str(), z.at.as_str()), ("2", "1,2"));
    assert_psnr(
        &z.psnr,
        20.0 * (6.0 / (4.0f64 / 6.0).sqrt()).log10(),
        "depth psnr",
    );
    assert_eq!(row(&rows, "all").at, "1,2:depth.Z");
    let exr = read_exr(&d).unwrap();
    let mut got: Vec<&str> = exr.channels.iter().map(|c| c.0.as_str()).collect();
    got.sort();
    assert_eq!(got, ["B", "G", "R", "depth.Z", "diffuse.R"]);
    assert_eq!(
        exr.channel("depth.Z").unwrap(),
        &[0.0, 0.0, 0.0, 0.0, 0.0, 2.0]
    );
}

/// NaN or infinite samples are counted and left out; the statistics stay finite.
#[test]
fn non_finite_samples_are_counted_not_averaged() {
    let dir = TestDir::new("nonfinite");
    let fb = base_film();
    let mut fa = fb.clone();
    fa.rgba[0][0] = f32::NAN; // R at (0,0)
    fa.rgba[1][0] = f32::INFINITY; // R at (1,0)
    fa.rgba[5][0] += 0.5; // R at (1,1): the one finite difference
    let mut fb = fb;
    fb.rgba[2][2] = f32::NEG_INFINITY; // B channel at (2,0), in B
    let (a, b) = (dir.join("a.exr"), dir.join("b.exr"));
    film::write_exr(&a, &fa, &vec![]).unwrap();
    film::write_exr(&b, &fb, &vec![]).unwrap();
    let d = dir.join("d.exr");
    let png = dir.join("d.png");
    let (stdout, stderr) = expect_ok(&dir, &["diff", s(&a), s(&b), "-o", s(&d), "--png", s(&png)]);
    assert!(!stdout.to_lowercase().contains("nan"), "{stdout}");
    assert!(
        stderr.contains("3 sample pairs") && stderr.contains("NaN"),
        "{stderr}"
    );
    let rows = parse_table(&stdout);
    let r = row(&rows, "R");
    assert_eq!(r.non_finite, 2);
    assert_close(
        &r.rmse,
        (0.25f64 / 14.0).sqrt(),
        "R rmse over 14 finite pairs",
    );
    assert_eq!((r.max.as_str(), r.at.as_str()), ("0.5", "1,1"));
    // A's finite R peak: the base R is 0.1 + 0.05x (at most 0.25), and A.R(1,1) = 0.15 + 0.5 = 0.65.
    let peak = f64::from(0.1f32 + 0.05 + 0.5);
    assert_psnr(
        &r.psnr,
        20.0 * (peak / (0.25f64 / 14.0).sqrt()).log10(),
        "R psnr",
    );
    let bch = row(&rows, "B");
    assert_eq!(
        (bch.non_finite, bch.rmse.as_str(), bch.psnr.as_str()),
        (1, "0", "inf")
    );
    assert_eq!(row(&rows, "all").non_finite, 3);
    // The EXR keeps IEEE A − B; the PNG paints non-finite pixels black.
    let exr = read_exr(&d).unwrap();
    assert!(exr.channel("R").unwrap()[0].is_nan());
    assert_eq!(exr.channel("R").unwrap()[1], f32::INFINITY);
    assert_eq!(exr.channel("B").unwrap()[2], f32::INFINITY);
    let img = decode_png(&png);
    for x in 0..3 {
        assert_eq!(img.get_pixel(x, 0).0, [0, 0, 0], "pixel {x},0");
    }
    assert_eq!(img.get_pixel(1, 1).0, [200, 40, 25]);
}

/// The real renderer's output: two sample counts of one scene differ, but only a little.
#[test]
fn two_renders_of_a_scene() {
    let dir = TestDir::new("render");
    let scene = |samples: u32| {
        format!(
            "[image]\nwidth = 12\nheight = 9\nsamples = {samples}\n\
             [camera]\neye = [0, 1, 5]\nlook_at = [0, 0.5, 0]\nfov_y = 40\n\
             [[light]]\nkind = \"point\"\nposition = [2, 4, 3]\n\
             [[object]]\nkind = \"sphere\"\ncenter = [0, 0.7, 0]\nradius = 0.7\n\
             [[object]]\nkind = \"plane\"\npoint = [0, 0, 0]\nnormal = [0, 1, 0]\n"
        )
    };
    std::fs::write(dir.join("s1.toml"), scene(1)).unwrap();
    std::fs::write(dir.join("s4.toml"), scene(4)).unwrap();
    expect_ok(&dir, &["render", "s1.toml", "-o", "s1.exr"]);
    expect_ok(&dir, &["render", "s4.toml", "-o", "s4.exr"]);
    let (stdout, _) = expect_ok(
        &dir,
        &["diff", "s4.exr", "s1.exr", "-o", "d.exr", "--png", "d.png"],
    );
    let rows = parse_table(&stdout);
    let all = row(&rows, "all");
    assert!(num(&all.rmse) > 0.0 && num(&all.psnr) > 10.0, "{stdout}");
    // Cross-check the R row against a direct computation from the two files.
    let (a, b) = (
        read_exr(&dir.join("s4.exr")).unwrap(),
        read_exr(&dir.join("s1.exr")).unwrap(),
    );
    let (ra, rb) = (a.channel("R").unwrap(), b.channel("R").unwrap());
    let sum: f64 = ra
        .iter()
        .zip(rb)
        .map(|(x, y)| (f64::from(*x) - f64::from(*y)).powi(2))
        .sum();
    assert_close(
        &row(&rows, "R").rmse,
        (sum / ra.len() as f64).sqrt(),
        "R rmse",
    );
}

// ---------------------------------------------------------------------------------------------------
// Bad input: exit 2, files named, nothing written
// ---------------------------------------------------------------------------------------------------

/// `out.exr` and `out.png` with known bytes, as the outputs of every failing run.
fn known_outputs(dir: &TestDir) -> (PathBuf, PathBuf) {
    let (e, p) = (dir.join("out.exr"), dir.join("out.png"));
    std::fs::write(&e, KNOWN_EXR).unwrap();
    std::fs::write(&p, KNOWN_PNG).unwrap();
    (e, p)
}

#[test]
fn mismatched_sizes_are_refused() {
    let dir = TestDir::new("size");
    let (a, b) = (dir.join("four.exr"), dir.join("five.exr"));
    film::write_exr(&a, &Film::new(4, 4), &vec![]).unwrap();
    film::write_exr(&b, &Film::new(5, 4), &vec![]).unwrap();
    let (e, p) = known_outputs(&dir);
    expect_bad_input(
        &dir,
        &["diff", s(&a), s(&b), "-o", s(&e), "--png", s(&p)],
        &["four.exr", "five.exr", "4x4", "5x4"],
    );
}

#[test]
fn mismatched_channels_are_refused() {
    let dir = TestDir::new("chans");
    let (a, b) = (dir.join("rgba.exr"), dir.join("layers.exr"));
    film::write_exr(&a, &Film::new(2, 2), &vec![]).unwrap();
    let chans: Vec<(String, Vec<f32>)> = ["A", "B", "G", "R", "depth.Z"]
        .iter()
        .map(|n| (n.to_string(), vec![0.0; 4]))
        .collect();
    film::stage_exr_channels(&b, 2, 2, &chans, &vec![])
        .unwrap()
        .commit()
        .unwrap();
    let (e, p) = known_outputs(&dir);
    let err = expect_bad_input(
        &dir,
        &["diff", s(&a), s(&b), "-o", s(&e), "--png", s(&p)],
        &["rgba.exr", "layers.exr", "depth.Z"],
    );
    assert!(err.contains("only in"), "{err}");
}

#[test]
fn missing_and_unreadable_files_are_refused() {
    let dir = TestDir::new("missing");
    let a = dir.join("a.exr");
    film::write_exr(&a, &Film::new(2, 2), &vec![]).unwrap();
    let (e, p) = known_outputs(&dir);
    let missing = dir.join("missing.exr");
    expect_bad_input(
        &dir,
        &["diff", s(&a), s(&missing), "-o", s(&e)],
        &["missing.exr"],
    );
    expect_bad_input(
        &dir,
        &["diff", s(&missing), s(&a), "--png", s(&p)],
        &["missing.exr"],
    );
    // Not an EXR at all (the known bytes of out.png).
    expect_bad_input(&dir, &["diff", s(&a), s(&p), "-o", s(&e)], &["out.png"]);
}

#[test]
fn bad_options_are_refused() {
    let dir = TestDir::new("options");
    let a = dir.join("a.exr");
    film::write_exr(&a, &Film::new(2, 2), &vec![]).unwrap();
    let (e, p) = known_outputs(&dir);
    for k in ["0", "-1", "nan", "inf"] {
        expect_bad_input(
            &dir,
            &["diff", s(&a), s(&a), "--png", s(&p), "--scale", k],
            &["--scale"],
        );
    }
    expect_bad_input(&dir, &["diff", s(&a), s(&a), "-o", s(&p)], &[".exr"]);
    expect_bad_input(&dir, &["diff", s(&a), s(&a), "--png", s(&e)], &[".png"]);
    let nodir = dir.join("nope/d.exr");
    expect_bad_input(
        &dir,
        &["diff", s(&a), s(&a), "-o", s(&nodir)],
        &["does not exist"],
    );
    // --png on images without R, G, B: refused before the EXR is written.
    let two = dir.join("two.exr");
    let chans = vec![
        ("X".to_string(), vec![0.0; 4]),
        ("Y".to_string(), vec![0.0; 4]),
    ];
    film::stage_exr_channels(&two, 2, 2, &chans, &vec![])
        .unwrap()
        .commit()
        .unwrap();
    expect_bad_input(
        &dir,
        &["diff", s(&two), s(&two), "-o", s(&e), "--png", s(&p)],
        &["two.exr", "R, G and B"],
    );
}
