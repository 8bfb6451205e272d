//! `phongrt report`: the real binary on a tiny mesh scene (a low-poly UV sphere over a plane, 48x32,
//! bright background so that antialiasing matters). The expected values are computed here, from the
//! EXRs the report writes with `--keep-images`, with the README's definitions: RMSE over R, G and B
//! together = sqrt(Σ(ref − run)² / n), max = max |ref − run|, PSNR = 20·log10(max |ref| / RMSE).

mod common;

use common::TestDir;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output};

use phongrt::film::{self, Film};
use phongrt::scene::mesh::TriMesh;

const W: usize = 48;
const H: usize = 32;

fn phongrt(cwd: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .current_dir(cwd)
        .args(args)
        .output()
        .expect("run phongrt")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Writes the mesh and the scene into `dir`; returns the scene's file name.
fn write_scene(dir: &TestDir) -> &'static str {
    let mesh = TriMesh::uv_sphere(6, 10);
    std::fs::write(dir.join("sphere.obj"), mesh.to_obj("report test")).unwrap();
    let toml = format!(
        r#"
[image]
width = {W}
height = {H}
samples = 2
background = [0.9, 0.9, 1.0]

[camera]
eye = [0, 0.8, 3.4]
look_at = [0, 0.3, 0]
fov_y = 40

[[light]]
kind = "point"
position = [2, 4, 3]

[[material]]
name = "red"
diffuse = [0.8, 0.2, 0.1]
specular = [0.8, 0.8, 0.8]
shininess = 30

[[object]]
kind = "mesh"
file = "sphere.obj"
material = "red"
translate = [0, 0.5, 0]

[[object]]
kind = "plane"
point = [0, -0.5, 0]
normal = [0, 1, 0]
"#
    );
    std::fs::write(dir.join("tiny.toml"), toml).unwrap();
    "tiny.toml"
}

/// The CSV's columns as docs/diff-and-report.md lists them for users ("columns `run, shading, …`").
fn documented_columns() -> Vec<String> {
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/diff-and-report.md"),
    )
    .unwrap();
    let intro = "`report.csv`: one row per run, columns `";
    let list = &doc[doc.find(intro).expect("the report.csv columns in the docs") + intro.len()..];
    let list = &list[..list.find('`').unwrap()];
    list.split(',').map(|c| c.trim().to_string()).collect()
}

/// The CSV as a header and rows of column → value.
fn read_csv(path: &Path) -> (Vec<String>, Vec<BTreeMap<String, String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            assert_eq!(cells.len(), header.len(), "row {l:?}");
            header
                .iter()
                .cloned()
                .zip(cells.iter().map(|c| c.to_string()))
                .collect()
        })
        .collect();
    (header, rows)
}

fn num(row: &BTreeMap<String, String>, col: &str) -> f64 {
    row[col]
        .parse()
        .unwrap_or_else(|e| panic!("{col} = {:?}: {e}", row[col]))
}

/// R, G, B of an EXR as f64, channel by channel.
fn rgb(path: &Path) -> Vec<Vec<f64>> {
    let d = film::read_exr(path).unwrap();
    assert_eq!((d.width, d.height), (W, H), "{}", path.display());
    ["R", "G", "B"]
        .iter()
        .map(|c| {
            d.channel(c)
                .unwrap()
                .iter()
                .map(|&v| f64::from(v))
                .collect()
        })
        .collect()
}

/// (RMSE, max |a − b|, PSNR) over all three channels, from the definitions.
fn errors(a: &[Vec<f64>], b: &[Vec<f64>]) -> (f64, f64, f64) {
    let (mut sum, mut n, mut max, mut peak) = (0.0, 0usize, 0.0f64, 0.0f64);
    for (pa, pb) in a.iter().zip(b) {
        for (x, y) in pa.iter().zip(pb) {
            sum += (x - y) * (x - y);
            n += 1;
            max = max.max((x - y).abs());
            peak = peak.max(x.abs());
        }
    }
    let rmse = (sum / n as f64).sqrt();
    (rmse, max, 20.0 * (peak / rmse).log10())
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1e-300)
}

fn expected_names() -> Vec<String> {
    let mut v = vec!["reference-phong-256spp".to_string()];
    for s in ["flat", "gouraud", "phong"] {
        for n in [1, 4, 16, 64] {
            v.push(format!("{s}-{n}spp"));
        }
    }
    v.push("phong-1spp-noshadows".to_string());
    v
}

#[test]
fn report_rows_errors_and_plot() {
    let dir = TestDir::new("full");
    let scene = write_scene(&dir);
    let o = phongrt(
        &dir.path,
        &[
            "report",
            scene,
            "-o",
            "out",
            "--keep-images",
            "--threads",
            "2",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));

    // One row per run, the right columns, in sweep order.
    let (header, rows) = read_csv(&dir.join("out/report.csv"));
    assert_eq!(header, documented_columns());
    let names: Vec<String> = rows.iter().map(|r| r["run"].clone()).collect();
    assert_eq!(names, expected_names());

    let reference = rgb(&dir.join("out/reference-phong-256spp.exr"));
    let mut phong_rmse = Vec::new();
    for row in &rows {
        let name = &row["run"];
        let spp = num(row, "samples");
        // Every sample casts one primary ray; shadow rays only where a light can matter.
        assert_eq!(num(row, "primary_rays"), (W * H) as f64 * spp, "{name}");
        assert_eq!(
            num(row, "rays"),
            num(row, "primary_rays") + num(row, "shadow_rays"),
            "{name}"
        );
        let t = num(row, "render_s");
        assert!(t > 0.0, "{name}");
        let mrays = num(row, "mrays_per_s");
        let expect = num(row, "rays") / t / 1e6;
        assert!(
            (mrays - expect).abs() <= 1e-9 * expect,
            "{name}: {mrays} vs {expect}"
        );

        let img = rgb(&dir.join(&format!("out/{name}.exr")));
        if row["reference"] == "true" {
            // The reference against itself: exactly 0.
            assert_eq!(row["rmse"], "0", "{name}");
            assert_eq!(row["max_abs_error"], "0", "{name}");
            assert_eq!(row["psnr_db"], "inf", "{name}");
            assert_eq!(img, reference);
            continue;
        }
        let (rmse, max, psnr) = errors(&reference, &img);
        assert!(rmse > 0.0, "{name}: the sweep differs from the reference");
        assert!(
            close(num(row, "rmse"), rmse),
            "{name}: csv {} vs {rmse}",
            row["rmse"]
        );
        assert!(
            close(num(row, "max_abs_error"), max),
            "{name}: csv {} vs {max}",
            row["max_abs_error"]
        );
        assert!(
            (num(row, "psnr_db") - psnr).abs() < 1e-9,
            "{name}: csv {} vs {psnr}",
            row["psnr_db"]
        );
        if row["shading"] == "phong" && row["shadows"] == "true" {
            phong_rmse.push((spp, rmse));
        }
        if row["shadows"] == "false" {
            assert_eq!(num(row, "shadow_rays"), 0.0, "{name}");
        } else {
            assert!(num(row, "shadow_rays") > 0.0, "{name}");
        }
    }
    // Antialiasing matters here: the error at phong does not grow with samples 1 → 64.
    assert_eq!(
        phong_rmse.iter().map(|p| p.0).collect::<Vec<_>>(),
        [1.0, 4.0, 16.0, 64.0]
    );
    for w in phong_rmse.windows(2) {
        assert!(w[1].1 <= w[0].1, "phong RMSE grew: {phong_rmse:?}");
    }
    assert!(phong_rmse[3].1 < 0.5 * phong_rmse[0].1, "{phong_rmse:?}");

    // The shading override reaches the mesh: flat, Gouraud and Phong images differ at 64 spp.
    let flat = rgb(&dir.join("out/flat-64spp.exr"));
    let gouraud = rgb(&dir.join("out/gouraud-64spp.exr"));
    let phong = rgb(&dir.join("out/phong-64spp.exr"));
    assert_ne!(flat, phong);
    assert_ne!(gouraud, phong);
    // Turning shadows off changes the picture (the sphere shadows the plane).
    assert_ne!(
        rgb(&dir.join("out/phong-1spp-noshadows.exr")),
        rgb(&dir.join("out/phong-1spp.exr"))
    );

    // report.png decodes as a PNG of the documented size, and is not blank.
    let png = image::open(dir.join("out/report.png")).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), phongrt::cmd::report::outputs::PLOT_SIZE);
    let non_white = png.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(non_white > 1000, "{non_white} non-white pixels");

    // report.md: the header names the scene and the size; one table row per run.
    let md = std::fs::read_to_string(dir.join("out/report.md")).unwrap();
    assert!(md.contains("tiny.toml") && md.contains("48x32"), "{md}");
    assert!(
        md.contains("Left out") && md.contains("reference-phong-256spp"),
        "{md}"
    );
    for n in expected_names() {
        assert_eq!(
            md.lines()
                .filter(|l| l.starts_with(&format!("| {n} |")))
                .count(),
            1,
            "{n}\n{md}"
        );
    }
    // No temporary files are left behind.
    for e in std::fs::read_dir(dir.join("out")).unwrap() {
        let name = e.unwrap().file_name().to_string_lossy().into_owned();
        assert!(!name.ends_with(".tmp"), "{name}");
    }

    // --reference with the rendered reference: no reference row, and the same errors (renders are
    // deterministic).
    let o = phongrt(
        &dir.path,
        &[
            "report",
            scene,
            "-o",
            "out2",
            "--reference",
            "out/reference-phong-256spp.exr",
        ],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let (_, rows2) = read_csv(&dir.join("out2/report.csv"));
    assert_eq!(rows2.len(), rows.len() - 1);
    for (a, b) in rows[1..].iter().zip(&rows2) {
        assert_eq!(a["run"], b["run"]);
        assert_eq!(a["rmse"], b["rmse"], "{}", a["run"]);
        assert_eq!(a["max_abs_error"], b["max_abs_error"], "{}", a["run"]);
    }
    assert!(
        !dir.join("out2/phong-1spp.exr").exists(),
        "images only with --keep-images"
    );
}

#[test]
fn bad_scene_exits_2_and_writes_nothing() {
    let dir = TestDir::new("bad");
    std::fs::write(
        dir.join("bad.toml"),
        "[image]\nwidth = 4\nheight = 4\nsampels = 2\n",
    )
    .unwrap();
    let o = phongrt(&dir.path, &["report", "bad.toml", "-o", "out"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("bad.toml"), "{}", stderr(&o));
    assert!(!dir.join("out").exists());

    // A missing scene file, too.
    let o = phongrt(&dir.path, &["report", "missing.toml"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("missing.toml"), "{}", stderr(&o));
    assert!(!dir.join("report-missing").exists());
}

#[test]
fn reference_of_wrong_size_exits_2_and_keeps_old_report() {
    let dir = TestDir::new("refsize");
    let scene = write_scene(&dir);
    film::write_exr(&dir.join("small.exr"), &Film::new(10, 7), &Vec::new()).unwrap();
    std::fs::create_dir(dir.join("out")).unwrap();
    std::fs::write(dir.join("out/report.md"), b"old report").unwrap();
    let o = phongrt(
        &dir.path,
        &["report", scene, "-o", "out", "--reference", "small.exr"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let err = stderr(&o);
    assert!(
        err.contains("small.exr") && err.contains("10x7") && err.contains("48x32"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(dir.join("out/report.md")).unwrap(),
        b"old report"
    );
    assert!(!dir.join("out/report.csv").exists());

    // A reference that is not an EXR.
    std::fs::write(dir.join("junk.exr"), b"not an exr").unwrap();
    let o = phongrt(
        &dir.path,
        &["report", scene, "-o", "out", "--reference", "junk.exr"],
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("junk.exr"), "{}", stderr(&o));
}

#[test]
fn scene_without_meshes_says_so_and_methods_coincide() {
    let dir = TestDir::new("nomesh");
    std::fs::write(
        dir.join("spheres.toml"),
        r#"
[image]
width = 16
height = 12
[camera]
eye = [0, 0, 4]
look_at = [0, 0, 0]
fov_y = 40
[[light]]
kind = "directional"
direction = [-1, -1, -1]
shadows = false
[[object]]
kind = "sphere"
center = [0, 0, 0]
radius = 1
"#,
    )
    .unwrap();
    let o = phongrt(&dir.path, &["report", "spheres.toml", "--threads", "1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The default folder: ./report-<scene stem>/.
    let md = std::fs::read_to_string(dir.join("report-spheres/report.md")).unwrap();
    assert!(md.contains("no meshes"), "{md}");
    assert!(md.contains("No light casts shadows"), "{md}");
    let (_, rows) = read_csv(&dir.join("report-spheres/report.csv"));
    let rmse = |name: &str| {
        rows.iter()
            .find(|r| r["run"] == name)
            .map(|r| r["rmse"].clone())
            .unwrap()
    };
    for n in [1, 4, 16, 64] {
        let phong = rmse(&format!("phong-{n}spp"));
        assert_eq!(rmse(&format!("flat-{n}spp")), phong, "{n} spp");
        assert_eq!(rmse(&format!("gouraud-{n}spp")), phong, "{n} spp");
    }
    assert_eq!(rmse("phong-1spp-noshadows"), rmse("phong-1spp"));
}

/// Every file below `dir` with its bytes (empty when `dir` does not exist).
fn contents(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return BTreeMap::new();
    };
    entries
        .map(|e| {
            let e = e.unwrap();
            let name = e.file_name().to_string_lossy().into_owned();
            (name, std::fs::read(e.path()).unwrap())
        })
        .collect()
}

/// `report` stopped by SIGINT or SIGTERM after its k-th run (k counted from its progress lines on
/// stderr, so the handler is installed by then) exits 130 and leaves the output folder as it was: no
/// staged EXR or report file, the old report untouched, a folder it created removed. Stopped after the
/// last run, while it stages and commits, it either exits 130 the same way or 0 with the whole report.
#[test]
fn report_interrupted_leaves_the_folder_as_it_was() {
    use std::io::{BufRead, BufReader};
    use std::process::Stdio;
    use std::sync::mpsc;
    use std::time::Duration;

    let dir = TestDir::new("interrupt");
    let scene = write_scene(&dir);
    let runs = expected_names().len();
    let mut seen = Vec::new();
    for (case, (after, signal, old_report)) in [
        (1, libc::SIGINT, false),
        (1, libc::SIGTERM, true),
        (7, libc::SIGTERM, false),
        (7, libc::SIGINT, true),
        (runs, libc::SIGINT, false),
        (runs, libc::SIGTERM, true),
    ]
    .into_iter()
    .enumerate()
    {
        let out = dir.join(&format!("out{case}"));
        if old_report {
            std::fs::create_dir(&out).unwrap();
            std::fs::write(out.join("report.md"), b"old report").unwrap();
        }
        let before = contents(&out);
        let mut child = Command::new(env!("CARGO_BIN_EXE_phongrt"))
            .current_dir(&dir.path)
            .args(["report", scene, "--keep-images", "--threads", "2", "-o"])
            .arg(&out)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let (tx, rx) = mpsc::channel();
        let stderr = BufReader::new(child.stderr.take().unwrap());
        std::thread::spawn(move || {
            for line in stderr.lines() {
                let _ = tx.send(line.unwrap());
            }
        });
        let mut log = Vec::new();
        let mut signalled = false;
        loop {
            match rx.recv_timeout(Duration::from_secs(60)) {
                Ok(line) => {
                    if !signalled && line.starts_with(&format!("phongrt report: {after}/{runs} ")) {
                        // SAFETY: signalling our own child by its pid.
                        unsafe { libc::kill(child.id() as i32, signal) };
                        signalled = true;
                    }
                    log.push(line);
                }
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
                Err(mpsc::RecvTimeoutError::Timeout) => {
                    let _ = child.kill();
                    panic!("report ran longer than 60 s; stderr:\n{}", log.join("\n"));
                }
            }
        }
        let code = child.wait().unwrap().code();
        let log = log.join("\n");
        assert!(
            signalled,
            "case {case}: no progress line {after}/{runs}:\n{log}"
        );
        if after < runs {
            assert_eq!(code, Some(130), "case {case}: stopped mid-sweep\n{log}");
        }
        match code {
            Some(130) => {
                assert!(log.contains("interrupted"), "case {case}: {log}");
                assert_eq!(contents(&out), before, "case {case}: the folder changed");
                assert_eq!(out.exists(), old_report, "case {case}");
            }
            Some(0) => {
                let mut names: Vec<String> = expected_names()
                    .iter()
                    .map(|n| format!("{n}.exr"))
                    .collect();
                names.extend(["report.csv", "report.md", "report.png"].map(String::from));
                names.sort();
                let found: Vec<String> = contents(&out).into_keys().collect();
                assert_eq!(found, names, "case {case}: a finished report is whole");
            }
            other => panic!("case {case}: exit {other:?}\n{log}"),
        }
        seen.push(code);
    }
    assert!(seen.contains(&Some(130)), "{seen:?}");
}
