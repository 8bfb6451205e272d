//! Textures (GL_MODULATE) against an f64 evaluation of the sampling rule, written here from
//! docs/gltf.md and docs/scene-format.md: the texture coordinate at each pixel centre's hit from the
//! known geometry (an orthographic camera over a unit quad), the texel fetch or bilinear weights with
//! the wrap modes, the sRGB decode of the texel values make.py wrote (the formula, not the PNG), and
//! the closed-form GL terms; the base-colour texel multiplies ambient and diffuse, the emission texel
//! the emission, specular unmodulated. Also: the describe round trip of a textured glTF renders
//! bit-identically, and images that do not decode are refused (exit 2, the file and the JSON path).

mod common;

use common::TestDir;
use glam::DVec3;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/gltf")
        .join(name)
}

fn phongrt(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(args)
        .output()
        .expect("run phongrt")
}

/// make.py's CHECKER (4 × 3 texels, rows from the top) and GLOW (2 × 2), 8-bit sRGB.
fn checker(i: usize, j: usize) -> [u8; 3] {
    let k = 4 * j + i;
    [
        ((37 * k + 20) % 256) as u8,
        ((91 * k + 200) % 256) as u8,
        ((53 * j + 140 * i + 7) % 256) as u8,
    ]
}
const GLOW: [[[u8; 3]; 2]; 2] = [
    [[255, 0, 128], [64, 255, 0]],
    [[0, 32, 255], [200, 200, 200]],
];

#[derive(Clone, Copy, PartialEq, Debug)]
enum Wrap {
    Repeat,
    Clamp,
    Mirror,
}

struct RefTexture {
    w: i64,
    h: i64,
    texel: fn(usize, usize) -> [u8; 3],
    wrap: (Wrap, Wrap),
    nearest: bool,
}

fn srgb(c: u8) -> f64 {
    let c = c as f64 / 255.0;
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn wrap(i: i64, n: i64, w: Wrap) -> i64 {
    match w {
        Wrap::Repeat => ((i % n) + n) % n,
        Wrap::Clamp => i.max(0).min(n - 1),
        Wrap::Mirror => {
            // Period 2n: 0 … n−1, then n−1 … 0.
            let m = ((i % (2 * n)) + 2 * n) % (2 * n);
            if m < n { m } else { 2 * n - 1 - m }
        }
    }
}

impl RefTexture {
    fn fetch(&self, i: i64, j: i64) -> DVec3 {
        let t = (self.texel)(
            wrap(i, self.w, self.wrap.0) as usize,
            wrap(j, self.h, self.wrap.1) as usize,
        );
        DVec3::new(srgb(t[0]), srgb(t[1]), srgb(t[2]))
    }

    /// The linear value at (u, v), and how close a NEAREST lookup is to a texel edge (in texels).
    fn sample(&self, u: f64, v: f64) -> (DVec3, f64) {
        let (x, y) = (u * self.w as f64, v * self.h as f64);
        if self.nearest {
            let edge = (x - x.round()).abs().min((y - y.round()).abs());
            (self.fetch(x.floor() as i64, y.floor() as i64), edge)
        } else {
            let (x, y) = (x - 0.5, y - 0.5);
            let (i, j) = (x.floor(), y.floor());
            let (a, b) = (x - i, y - j);
            let (i, j) = (i as i64, j as i64);
            let top = self.fetch(i, j) * (1.0 - a) + self.fetch(i + 1, j) * a;
            let bottom = self.fetch(i, j + 1) * (1.0 - a) + self.fetch(i + 1, j + 1) * a;
            (top * (1.0 - b) + bottom * b, 1.0)
        }
    }
}

fn checker_tex(wrap: (Wrap, Wrap), nearest: bool) -> RefTexture {
    RefTexture {
        w: 4,
        h: 3,
        texel: checker,
        wrap,
        nearest,
    }
}

/// A GL material in f64 (the values as f32 rounds them).
struct RefMaterial {
    ke: DVec3,
    ka: DVec3,
    kd: DVec3,
    ks: DVec3,
    shininess: f64,
    diffuse_tex: Option<RefTexture>,
    emission_tex: Option<RefTexture>,
}

fn f32s(v: [f64; 3]) -> DVec3 {
    DVec3::new(v[0] as f32 as f64, v[1] as f32 as f64, v[2] as f32 as f64)
}

const SIZE: u32 = 48;
const VIEW_HEIGHT: f64 = 2.4;
const LAG: [f64; 3] = [0.2, 0.15, 0.1];
const LIGHT_POS: [f64; 3] = [0.4, 0.3, 1.5];
const LA: [f64; 3] = [0.1, 0.05, 0.02];
const LD: [f64; 3] = [1.0, 0.9, 0.8];
const LS: [f64; 3] = [0.7, 0.7, 0.7];

/// The scene around `objects` (TOML): an orthographic camera looking down −Z over the quad, one
/// point light, GL's infinite viewer.
fn scene_toml(objects: &str) -> String {
    format!(
        r#"
[image]
width = {SIZE}
height = {SIZE}
samples = 1
aovs = ["emission", "ambient", "diffuse", "specular", "light0", "light0.ambient"]

[camera]
eye = [0, 0, 5]
look_at = [0, 0, 0]
projection = "orthographic"
height = {VIEW_HEIGHT}

[lighting]
global_ambient = {LAG:?}
local_viewer = false

[[light]]
kind = "point"
position = {LIGHT_POS:?}
ambient = {LA:?}
diffuse = {LD:?}
specular = {LS:?}
{objects}
"#
    )
}

/// Renders `toml` (in `dir`) and compares every pixel whose centre is on the quad with the f64
/// evaluation: uv from the hit point by `uv(x, y)`, the material `m`. Returns the pixels compared.
fn check(dir: &TestDir, toml: &str, m: &RefMaterial, uv: impl Fn(f64, f64) -> (f64, f64)) -> usize {
    let scene = common::compile_in(&dir.path, toml);
    let film = common::render_with(&scene, 2);
    let mut compared = 0;
    let mut worst = 0.0f64;
    for y in 0..SIZE {
        for x in 0..SIZE {
            // The pixel centre's ray meets z = 0 at (px, py) (docs/scene-format.md's camera).
            let nx = 2.0 * (x as f64 + 0.5) / SIZE as f64 - 1.0;
            let ny = 1.0 - 2.0 * (y as f64 + 0.5) / SIZE as f64;
            let (px, py) = (nx * VIEW_HEIGHT / 2.0, ny * VIEW_HEIGHT / 2.0);
            if px.abs() > 0.999 || py.abs() > 0.999 {
                continue;
            }
            let (u, v) = uv(px, py);
            let (t, edge_t) = m
                .diffuse_tex
                .as_ref()
                .map_or((DVec3::ONE, 1.0), |t| t.sample(u, v));
            let (e, edge_e) = m
                .emission_tex
                .as_ref()
                .map_or((DVec3::ONE, 1.0), |t| t.sample(u, v));
            if edge_t.min(edge_e) < 1e-4 {
                continue; // a NEAREST lookup on a texel edge: either side is right
            }
            let p = DVec3::new(px, py, 0.0);
            let n = DVec3::Z;
            let l = (DVec3::from(LIGHT_POS) - p).normalize();
            let ndl = n.dot(l).max(0.0);
            let h = (l + DVec3::Z).normalize();
            let s = if ndl > 0.0 {
                n.dot(h).max(0.0).powf(m.shininess)
            } else {
                0.0
            };
            // The terms (the layers), then the pixel: T multiplies ambient and diffuse, E the
            // emission; specular alone.
            let emission = m.ke * e;
            let light_ambient = t * m.ka * DVec3::from(LA);
            let ambient = t * m.ka * DVec3::from(LAG) + light_ambient;
            let diffuse = t * m.kd * DVec3::from(LD) * ndl;
            let specular = m.ks * DVec3::from(LS) * s;
            let layers = [
                ("", emission + ambient + diffuse + specular),
                ("emission", emission),
                ("ambient", ambient),
                ("diffuse", diffuse),
                ("specular", specular),
                ("light0", light_ambient + diffuse + specular),
                ("light0.ambient", light_ambient),
            ];
            let at = (y * SIZE + x) as usize;
            for (layer, want) in layers {
                for (c, ch) in ["R", "G", "B"].iter().enumerate() {
                    let got = match layer {
                        "" => film.rgb(x, y)[c] as f64,
                        _ => film.layer(&format!("{layer}.{ch}")).expect("the layer")[at] as f64,
                    };
                    let rel = (got - want[c]).abs() / want[c].abs().max(1e-2);
                    worst = worst.max(rel);
                    assert!(
                        rel < 1e-5,
                        "pixel ({x}, {y}) {layer}.{ch}: got {got}, want {} (uv {u}, {v})\n{toml}",
                        want[c]
                    );
                }
            }
            compared += 1;
        }
    }
    eprintln!("{compared} pixels, worst relative error {worst:.2e}");
    assert!(compared > 300, "only {compared} pixels compared");
    compared
}

fn gltf_phong(base: [f64; 3]) -> (DVec3, DVec3, DVec3, f64) {
    // docs/gltf.md: metallic 0 → kd = ka = base, ks = F0 = 0.04; roughness 0.5 → α = 2/r⁴ − 2 = 30.
    (f32s(base), f32s(base), DVec3::splat(0.04f32 as f64), 30.0)
}

/// glTF mesh 0: material 0's base-colour texture, NEAREST and REPEAT (uv over [-0.5, 1.5]).
#[test]
fn gltf_nearest_repeat_modulates_ambient_and_diffuse() {
    let dir = TestDir::new("tex-nearest");
    let file = data("textured.gltf");
    let toml = scene_toml(&format!(
        "[[object]]\nkind = \"gltf\"\nfile = {:?}\nmesh = 0\n",
        file.to_str().unwrap()
    ));
    let (ka, kd, ks, shininess) = gltf_phong([0.9, 0.8, 0.7]);
    let m = RefMaterial {
        ke: DVec3::ZERO,
        ka,
        kd,
        ks,
        shininess,
        diffuse_tex: Some(checker_tex((Wrap::Repeat, Wrap::Repeat), true)),
        emission_tex: None,
    };
    check(&dir, &toml, &m, |px, py| (px + 0.5, 0.5 - py));
    // Mesh 2: normalized u8 texture coordinates over [0, 1].
    let toml = scene_toml(&format!(
        "[[object]]\nkind = \"gltf\"\nfile = {:?}\nmesh = 2\n",
        file.to_str().unwrap()
    ));
    check(&dir, &toml, &m, |px, py| {
        ((px + 1.0) / 2.0, (1.0 - py) / 2.0)
    });
}

/// glTF mesh 1: material 1's base-colour texture through TEXCOORD_1, LINEAR, CLAMP_TO_EDGE along s
/// and MIRRORED_REPEAT along t, and its emissive texture (a PNG in a bufferView) times the
/// emissive factor.
#[test]
fn gltf_linear_clamp_mirror_and_emission() {
    let dir = TestDir::new("tex-linear");
    let file = data("textured.gltf");
    let toml = scene_toml(&format!(
        "[[object]]\nkind = \"gltf\"\nfile = {:?}\nmesh = 1\n",
        file.to_str().unwrap()
    ));
    let (ka, kd, ks, shininess) = gltf_phong([0.6, 0.9, 0.8]);
    let m = RefMaterial {
        ke: f32s([0.5, 0.25, 1.0]),
        ka,
        kd,
        ks,
        shininess,
        diffuse_tex: Some(checker_tex((Wrap::Clamp, Wrap::Mirror), false)),
        emission_tex: Some(RefTexture {
            w: 2,
            h: 2,
            texel: |i, j| GLOW[j][i],
            wrap: (Wrap::Clamp, Wrap::Mirror),
            nearest: false,
        }),
    };
    check(&dir, &toml, &m, |px, py| (px + 0.5, 0.5 - py));
}

/// A `[[material]]` table's keys: a glTF image as the diffuse texture, a PNG file as the emission
/// texture, MIRRORED_REPEAT / CLAMP_TO_EDGE, LINEAR.
#[test]
fn material_table_texture_keys() {
    let dir = TestDir::new("tex-table");
    let file = data("textured.gltf");
    let png = data("checker.png");
    let toml = scene_toml(&format!(
        r#"
[[material]]
name = "t"
emission = [0.2, 0.1, 0.05]
ambient = [0.3, 0.35, 0.4]
diffuse = [0.7, 0.5, 0.9]
specular = [0.25, 0.3, 0.2]
shininess = 12
diffuse_texture = {{ file = {:?}, image = 0 }}
emission_texture = {:?}
wrap_s = "MIRRORED_REPEAT"
wrap_t = "CLAMP_TO_EDGE"
filter = "LINEAR"

[[object]]
kind = "gltf"
file = {:?}
mesh = 0
material = "t"
"#,
        file.to_str().unwrap(),
        png.to_str().unwrap(),
        file.to_str().unwrap()
    ));
    let tex = || checker_tex((Wrap::Mirror, Wrap::Clamp), false);
    let m = RefMaterial {
        ke: f32s([0.2, 0.1, 0.05]),
        ka: f32s([0.3, 0.35, 0.4]),
        kd: f32s([0.7, 0.5, 0.9]),
        ks: f32s([0.25, 0.3, 0.2]),
        shininess: 12.0,
        diffuse_tex: Some(tex()),
        emission_tex: Some(tex()),
    };
    check(&dir, &toml, &m, |px, py| (px + 0.5, 0.5 - py));
}

/// OBJ/MTL: `map_Kd` with `vt` (OBJ's v up: flipped when read), REPEAT and LINEAR.
#[test]
fn obj_map_kd() {
    let dir = TestDir::new("tex-obj");
    let png = data("checker.png");
    dir.write(
        "quad.mtl",
        format!(
            "newmtl q\nKa 0.3 0.3 0.3\nKd 0.8 0.6 0.4\nKs 0.2 0.2 0.2\nNs 20\nmap_Kd {}\n",
            png.display()
        ),
    );
    // vt = (x + 0.5, 0.5 + y): glTF's v = 1 − vt.v = 0.5 − y.
    dir.write(
        "quad.obj",
        "mtllib quad.mtl\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nvt -0.5 -0.5\nvt 1.5 -0.5\nvt 1.5 1.5\nvt -0.5 1.5\nvn 0 0 1\nusemtl q\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/4/1\n",
    );
    let toml = scene_toml("[[object]]\nkind = \"mesh\"\nfile = \"quad.obj\"\n");
    let m = RefMaterial {
        ke: DVec3::ZERO,
        ka: f32s([0.3; 3]),
        kd: f32s([0.8, 0.6, 0.4]),
        ks: f32s([0.2; 3]),
        shininess: 20.0,
        diffuse_tex: Some(checker_tex((Wrap::Repeat, Wrap::Repeat), false)),
        emission_tex: None,
    };
    check(&dir, &toml, &m, |px, py| (px + 0.5, 0.5 - py));
}

/// `phongrt describe` of the textured glTF prints texture keys, and rendering the printed
/// description gives the glTF render's bits.
#[test]
fn describe_round_trip_of_a_textured_gltf() {
    let dir = TestDir::new("tex-describe");
    std::fs::copy(data("textured.gltf"), dir.join("textured.gltf")).unwrap();
    std::fs::copy(data("checker.png"), dir.join("checker.png")).unwrap();
    let gltf = dir.join("textured.gltf");
    let o = phongrt(&["describe", gltf.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    for key in [
        "diffuse_texture = { file = \"textured.gltf\", image = 0 }",
        "emission_texture = { file = \"textured.gltf\", image = 1 }",
        "wrap_s = \"CLAMP_TO_EDGE\"",
        "wrap_t = \"MIRRORED_REPEAT\"",
        "filter = \"NEAREST\"",
    ] {
        assert!(text.contains(key), "{key} not in\n{text}");
    }
    let desc = dir.write("described.toml", &text);
    let render = |scene: &Path, out: &str| {
        let out = dir.join(out);
        let o = phongrt(&[
            "render",
            scene.to_str().unwrap(),
            "--size",
            "120x40",
            "-o",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        phongrt::film::read_exr(&out).unwrap()
    };
    let a = render(&gltf, "a.exr");
    let b = render(&desc, "b.exr");
    assert_eq!(a.channels.len(), b.channels.len());
    for ((na, ca), (nb, cb)) in a.channels.iter().zip(&b.channels) {
        assert_eq!(na, nb);
        assert!(
            ca.iter().zip(cb).all(|(x, y)| x.to_bits() == y.to_bits()),
            "channel {na} differs"
        );
    }
    // The texture shows: the render is not the untextured one (the quads are not flat colours).
    let r = a.channel("R").unwrap();
    let lit: Vec<f32> = r.iter().copied().filter(|&v| v > 0.0).collect();
    assert!(lit.iter().any(|&v| (v - lit[0]).abs() > 0.01));
}

fn refused(o: &Output, out: &Path, needles: &[&str]) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
    assert!(!out.exists(), "{} written", out.display());
}

/// An image that does not decode is refused naming the file and the JSON path; an MTL's and a
/// table's bad image name the image file; a texture on a sphere is refused.
#[test]
fn bad_images_are_refused() {
    let dir = TestDir::new("tex-bad");
    let out = dir.join("out.exr");
    let render = |scene: &Path| {
        phongrt(&[
            "render",
            scene.to_str().unwrap(),
            "--size",
            "8x8",
            "-o",
            out.to_str().unwrap(),
        ])
    };
    // checker.png is not a PNG.
    std::fs::copy(data("textured.gltf"), dir.join("textured.gltf")).unwrap();
    dir.write("checker.png", "not an image");
    let gltf = dir.join("textured.gltf");
    refused(
        &render(&gltf),
        &out,
        &["textured.gltf", "/images/0", "neither PNG nor JPEG"],
    );
    // The bufferView image cut short: a truncated PNG.
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(data("textured.gltf")).unwrap()).unwrap();
    std::fs::copy(data("checker.png"), dir.join("checker.png")).unwrap();
    let view = json["images"][1]["bufferView"].as_u64().unwrap() as usize;
    let len = json["bufferViews"][view]["byteLength"].as_u64().unwrap();
    json["bufferViews"][view]["byteLength"] = serde_json::json!(len / 2);
    let cut = dir.write("cut.gltf", serde_json::to_vec(&json).unwrap());
    refused(
        &render(&cut),
        &out,
        &["cut.gltf", "/images/1", "does not decode"],
    );
    // An MTL's map_Kd that is not an image.
    dir.write("bad.txt", "plain text");
    dir.write("q.mtl", "newmtl q\nKd 1 1 1\nmap_Kd bad.txt\n");
    dir.write(
        "q.obj",
        "mtllib q.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nusemtl q\nf 1/1 2/2 3/3\n",
    );
    let base = "[image]\nwidth = 8\nheight = 8\n[camera]\neye = [0, 0, 3]\nlook_at = [0, 0, 0]\nfov_y = 40\n[[light]]\nkind = \"headlight\"\n";
    let obj = dir.write(
        "obj.toml",
        format!("{base}[[object]]\nkind = \"mesh\"\nfile = \"q.obj\"\n"),
    );
    refused(&render(&obj), &out, &["bad.txt", "map_Kd", "material 'q'"]);
    // A table's texture file that is not an image; a texture on a sphere.
    let table = |tex: &str, object: &str| {
        format!(
            "{base}[[material]]\nname = \"t\"\ndiffuse_texture = {tex:?}\n[[object]]\n{object}material = \"t\"\n"
        )
    };
    let tri = "kind = \"mesh\"\nfile = \"q.obj\"\n";
    let t = dir.write("table.toml", table("bad.txt", tri));
    refused(&render(&t), &out, &["bad.txt", "neither PNG nor JPEG"]);
    let s = dir.write(
        "sphere.toml",
        table(
            "checker.png",
            "kind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\n",
        ),
    );
    refused(&render(&s), &out, &["textures apply to meshes"]);
    // A textured mesh without texture coordinates.
    dir.write("bare.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    let b = dir.write(
        "bare.toml",
        table("checker.png", "kind = \"mesh\"\nfile = \"bare.obj\"\n"),
    );
    refused(&render(&b), &out, &["no texture coordinates"]);
}
