//! glTF 2.0 scenes: files from two writers that are not phongrt (pygltflib and trimesh,
//! tests/data/gltf/make.py) and one of Khronos' sample assets, checked against independent readings:
//!
//! - depth and normal layers against an f64 ray cast over the triangles as **trimesh** reads the same
//!   file (its own glTF reader and node transforms), away from silhouettes and edges;
//! - node transforms, both camera kinds and all three `KHR_lights_punctual` kinds against an f64
//!   evaluation of docs/gltf.md's formulas from the file's JSON (read here with serde_json);
//! - the glTF spot falloff against the specification's formula;
//! - `phongrt describe` round-trips bit-identically; `.gltf` and `.glb` give the same pixels;
//! - bad files: exit 2, the file and the JSON path named, nothing written.
//!
//! trimesh (pip) is installed by .ci/run, which sets PHONGRT_REQUIRE_GLTF_TOOLS=1; elsewhere the
//! tests that need it are skipped with the reason printed.

mod common;

use common::TestDir;
use glam::{DMat3, DMat4, DQuat, DVec3};
use phongrt::film::{ExrData, read_exr};
use serde_json::Value;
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

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "phongrt failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Renders `scene` at `w`×`h`, 1 sample (the pixel centre), with `aovs`, plus `extra` arguments.
fn render(dir: &TestDir, scene: &Path, w: u32, h: u32, aovs: &str, extra: &[&str]) -> ExrData {
    let out = dir.join(&format!(
        "r{}.exr",
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_nanos()
    ));
    let size = format!("{w}x{h}");
    let mut args = vec![
        "render",
        scene.to_str().unwrap(),
        "--size",
        &size,
        "--samples",
        "1",
        "-o",
        out.to_str().unwrap(),
    ];
    if !aovs.is_empty() {
        args.extend(["--aov", aovs]);
    }
    args.extend(extra);
    ok(&phongrt(&args));
    read_exr(&out).expect("read the render")
}

// ---------------------------------------------------------------------------------------------
// The independent reading: trimesh's triangles, an f64 ray cast, the JSON's nodes.

struct Tri {
    geom: String,
    v: [DVec3; 3],
}

/// The world-space triangles of `file` as trimesh reads them (None: python3 or trimesh missing).
fn trimesh_triangles(file: &Path) -> Option<Vec<Tri>> {
    const SCRIPT: &str = r#"
import json, sys
import numpy as np
import trimesh
s = trimesh.load(sys.argv[1], force="scene")
out = []
for node in s.graph.nodes_geometry:
    T, gname = s.graph[node]
    g = s.geometry[gname]
    if not hasattr(g, "faces"):
        continue
    v = trimesh.transformations.transform_points(np.asarray(g.vertices, dtype=np.float64), T)
    for f in g.faces:
        out.append([gname, v[f].tolist()])
print(json.dumps(out))
"#;
    let out = Command::new("python3")
        .args(["-c", SCRIPT, file.to_str().unwrap()])
        .output();
    let why = match &out {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(String::from_utf8_lossy(&o.stderr).into_owned()),
        Err(e) => Some(e.to_string()),
    };
    if let Some(why) = why {
        assert!(
            std::env::var_os("PHONGRT_REQUIRE_GLTF_TOOLS").is_none(),
            "trimesh is required (PHONGRT_REQUIRE_GLTF_TOOLS is set): {why}"
        );
        common::skip(
            "gltf",
            &format!("python3 with trimesh is not available: {why}"),
        );
        return None;
    }
    let v: Value = serde_json::from_slice(&out.unwrap().stdout).expect("trimesh's JSON");
    let p = |x: &Value| {
        DVec3::new(
            x[0].as_f64().unwrap(),
            x[1].as_f64().unwrap(),
            x[2].as_f64().unwrap(),
        )
    };
    let mut tris: Vec<Tri> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|t| Tri {
            geom: t[0].as_str().unwrap().to_string(),
            v: [p(&t[1][0]), p(&t[1][1]), p(&t[1][2])],
        })
        .collect();
    // trimesh does not read triangle fans: scene.gltf's fan is make.py's hexagon (centre, then 7 rim
    // points 0.6·(cos kπ/3, sin kπ/3, 0), stored as f32) at its node's translation, fanned as the
    // specification says: (v[i], v[i+1], v[0]).
    if file.file_stem().is_some_and(|s| s == "scene") {
        let at = DVec3::new(1.0, 1.8f32 as f64, -1.5);
        let rim = |k: usize| {
            let a = k as f64 * std::f64::consts::PI / 3.0;
            DVec3::new(
                (0.6 * a.cos()) as f32 as f64,
                (0.6 * a.sin()) as f32 as f64,
                0.0,
            ) + at
        };
        for i in 1..7 {
            tris.push(Tri {
                geom: "fan".into(),
                v: [rim(i - 1), rim(i), at],
            });
        }
    }
    Some(tris)
}

/// The nearest hit (t along unit `d`, triangle index), f64 Möller–Trumbore, both sides.
fn cast(tris: &[Tri], o: DVec3, d: DVec3) -> Option<(f64, usize)> {
    let mut best: Option<(f64, usize)> = None;
    for (i, t) in tris.iter().enumerate() {
        let e1 = t.v[1] - t.v[0];
        let e2 = t.v[2] - t.v[0];
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-300 {
            continue;
        }
        let inv = 1.0 / det;
        let s = o - t.v[0];
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            continue;
        }
        let q = s.cross(e1);
        let v = d.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            continue;
        }
        let tt = e2.dot(q) * inv;
        if tt > 1e-9 && best.is_none_or(|(b, _)| tt < b) {
            best = Some((tt, i));
        }
    }
    best
}

fn face_normal(t: &Tri) -> DVec3 {
    (t.v[1] - t.v[0]).cross(t.v[2] - t.v[0]).normalize()
}

/// A node's local matrix from the JSON: `matrix` (column-major) or T·R·S, the rotation from the
/// quaternion's closed form.
fn local(node: &Value) -> DMat4 {
    // glTF's numbers are 32-bit floats.
    let f = |x: &Value| x.as_f64().unwrap() as f32 as f64;
    if let Some(m) = node.get("matrix") {
        let a: Vec<f64> = m.as_array().unwrap().iter().map(f).collect();
        return DMat4::from_cols_slice(&a);
    }
    let get = |k: &str, d: [f64; 4]| -> [f64; 4] {
        match node.get(k) {
            Some(v) => {
                let a: Vec<f64> = v.as_array().unwrap().iter().map(f).collect();
                let mut o = d;
                o[..a.len()].copy_from_slice(&a);
                o
            }
            None => d,
        }
    };
    let t = get("translation", [0.0; 4]);
    let [x, y, z, w] = get("rotation", [0.0, 0.0, 0.0, 1.0]);
    let n = (x * x + y * y + z * z + w * w).sqrt();
    let (x, y, z, w) = (x / n, y / n, z / n, w / n);
    let r = DMat3::from_cols(
        DVec3::new(
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + z * w),
            2.0 * (x * z - y * w),
        ),
        DVec3::new(
            2.0 * (x * y - z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z + x * w),
        ),
        DVec3::new(
            2.0 * (x * z + y * w),
            2.0 * (y * z - x * w),
            1.0 - 2.0 * (x * x + y * y),
        ),
    );
    let s = get("scale", [1.0; 4]);
    let rs = r * DMat3::from_diagonal(DVec3::new(s[0], s[1], s[2]));
    DMat4::from_cols(
        rs.x_axis.extend(0.0),
        rs.y_axis.extend(0.0),
        rs.z_axis.extend(0.0),
        DVec3::new(t[0], t[1], t[2]).extend(1.0),
    )
}

/// Node `i`'s world matrix: the product of its ancestors' local matrices.
fn world(json: &Value, i: usize) -> DMat4 {
    let nodes = json["nodes"].as_array().unwrap();
    let parent = nodes.iter().position(|n| {
        n.get("children")
            .and_then(Value::as_array)
            .is_some_and(|c| c.iter().any(|x| x.as_u64() == Some(i as u64)))
    });
    let l = local(&nodes[i]);
    match parent {
        Some(p) => world(json, p) * l,
        None => l,
    }
}

fn gltf_json(name: &str) -> Value {
    let text = std::fs::read_to_string(data(name)).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn node_named(json: &Value, name: &str) -> usize {
    json["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .position(|n| n["name"] == name)
        .unwrap()
}

/// A camera as docs/gltf.md maps it: the node's origin, −Z and +Y; rays as camera.rs says.
struct Cam {
    eye: DVec3,
    forward: DVec3,
    right: DVec3,
    up: DVec3,
    /// tan(fov_y/2), or None for orthographic.
    tan_half: Option<f64>,
    half_height: f64,
}

impl Cam {
    fn new(eye: DVec3, forward: DVec3, up: DVec3, tan_half: Option<f64>, half_height: f64) -> Cam {
        let forward = forward.normalize();
        let right = forward.cross(up).normalize();
        Cam {
            eye,
            forward,
            right,
            up: right.cross(forward),
            tan_half,
            half_height,
        }
    }

    fn from_node(world: DMat4, camera: &Value) -> Cam {
        let eye = world.w_axis.truncate();
        let m3 = DMat3::from_mat4(world);
        let (forward, up) = (m3 * DVec3::NEG_Z, m3 * DVec3::Y);
        match camera["type"].as_str().unwrap() {
            "perspective" => {
                let yfov = camera["perspective"]["yfov"].as_f64().unwrap() as f32 as f64;
                Cam::new(eye, forward, up, Some((yfov / 2.0).tan()), 0.0)
            }
            _ => Cam::new(
                eye,
                forward,
                up,
                None,
                camera["orthographic"]["ymag"].as_f64().unwrap() as f32 as f64,
            ),
        }
    }

    /// The primary ray through film position (fx, fy) of a w×h image.
    fn ray(&self, fx: f64, fy: f64, w: u32, h: u32) -> (DVec3, DVec3) {
        let aspect = w as f64 / h as f64;
        let nx = 2.0 * fx / w as f64 - 1.0;
        let ny = 1.0 - 2.0 * fy / h as f64;
        match self.tan_half {
            Some(t) => (
                self.eye,
                (self.forward + self.right * (nx * t * aspect) + self.up * (ny * t)).normalize(),
            ),
            None => (
                self.eye
                    + self.right * (nx * self.half_height * aspect)
                    + self.up * (ny * self.half_height),
                self.forward,
            ),
        }
    }
}

/// Compares the depth layer (every geometry) and the normal layer (geometries named in `flat`,
/// whose shading normals are their face normals) with the ray cast, at pixels whose four corners
/// hit triangles of the centre's plane (away from silhouettes and edges); a pixel whose centre and
/// corners all miss must be empty. Returns (pixels compared, worst depth error, worst normal error).
fn compare_layers(exr: &ExrData, tris: &[Tri], cam: &Cam, flat: &[&str]) -> (usize, f64, f64) {
    let (w, h) = (exr.width as u32, exr.height as u32);
    let depth = exr.channel("depth.Z").unwrap();
    let nx = exr.channel("normal.X").unwrap();
    let ny = exr.channel("normal.Y").unwrap();
    let nz = exr.channel("normal.Z").unwrap();
    let (mut compared, mut worst_d, mut worst_n) = (0, 0.0f64, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let (o, d) = cam.ray(x as f64 + 0.5, y as f64 + 0.5, w, h);
            let centre = cast(tris, o, d);
            let corners: Vec<Option<(f64, usize)>> =
                [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)]
                    .iter()
                    .map(|&(a, b)| {
                        let (o, d) = cam.ray(x as f64 + a, y as f64 + b, w, h);
                        cast(tris, o, d)
                    })
                    .collect();
            match centre {
                None => {
                    if corners.iter().all(Option::is_none) {
                        assert_eq!(
                            depth[i], 0.0,
                            "pixel ({x}, {y}): phongrt hit, the ray cast missed"
                        );
                    }
                }
                Some((t, k)) => {
                    let n = face_normal(&tris[k]);
                    // Away from silhouettes: every corner hits the same geometry; away from
                    // edges (for normals): in the centre's plane.
                    let same_geom = corners
                        .iter()
                        .all(|c| c.is_some_and(|(_, j)| tris[j].geom == tris[k].geom));
                    let same_plane = corners.iter().all(|c| {
                        c.is_some_and(|(_, j)| {
                            let m = face_normal(&tris[j]);
                            m.dot(n).abs() > 1.0 - 1e-12
                                && (tris[j].v[0] - tris[k].v[0]).dot(n).abs() < 1e-9
                        })
                    });
                    if !same_geom {
                        continue;
                    }
                    let dd = (depth[i] as f64 - t).abs() / t;
                    assert!(
                        dd <= 1e-4,
                        "pixel ({x}, {y}): depth {} vs ray cast {t}",
                        depth[i]
                    );
                    worst_d = worst_d.max(dd);
                    if same_plane && flat.iter().any(|g| tris[k].geom.contains(g)) {
                        let n = if n.dot(d) > 0.0 { -n } else { n };
                        let got = DVec3::new(nx[i] as f64, ny[i] as f64, nz[i] as f64);
                        let dn = (got - n).length();
                        assert!(dn <= 1e-4, "pixel ({x}, {y}): normal {got} vs ray cast {n}");
                        worst_n = worst_n.max(dn);
                    }
                    compared += 1;
                }
            }
        }
    }
    (compared, worst_d, worst_n)
}

const FLAT_GEOMS: &[&str] = &["floor", "cube", "strip", "fan", "slab", "box"];

#[test]
fn depth_and_normals_match_a_ray_cast_of_trimesh_triangles() {
    let dir = TestDir::new("gltf-layers");
    let (w, h) = (72, 48);
    for (file, camera_node) in [
        ("scene.gltf", "persp"),
        ("scene.gltf", "ortho"),
        ("scene.glb", "persp"),
    ] {
        let Some(tris) = trimesh_triangles(&data(file)) else {
            return;
        };
        let json = gltf_json("scene.gltf");
        let node = node_named(&json, camera_node);
        let cam_index = json["nodes"][node]["camera"].as_u64().unwrap() as usize;
        let cam = Cam::from_node(world(&json, node), &json["cameras"][cam_index]);
        let set = format!("gltf.camera={camera_node}");
        let exr = render(&dir, &data(file), w, h, "depth,normal", &["--set", &set]);
        let (n, wd, wn) = compare_layers(&exr, &tris, &cam, FLAT_GEOMS);
        eprintln!("{file} {camera_node}: {n} pixels, worst depth {wd:.2e}, normal {wn:.2e}");
        assert!(
            n > (w * h / 3) as usize,
            "{file} {camera_node}: only {n} pixels compared"
        );
    }
    // trimesh's own file: no camera, so the framing camera of docs/gltf.md.
    let Some(tris) = trimesh_triangles(&data("trimesh_scene.glb")) else {
        return;
    };
    let mut lo = DVec3::INFINITY;
    let mut hi = DVec3::NEG_INFINITY;
    for t in &tris {
        for v in t.v {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    let (c, r) = ((lo + hi) * 0.5, (hi - lo).length() * 0.5);
    let eye = c + DVec3::new(0.0, 0.0, r / 22.5f64.to_radians().sin());
    let cam = Cam::new(
        eye,
        c - eye,
        DVec3::Y,
        Some(22.5f64.to_radians().tan()),
        0.0,
    );
    let exr = render(&dir, &data("trimesh_scene.glb"), w, h, "depth,normal", &[]);
    let (n, wd, wn) = compare_layers(&exr, &tris, &cam, &["box"]);
    eprintln!("trimesh_scene.glb: {n} pixels, worst depth {wd:.2e}, normal {wn:.2e}");
    assert!(n > 250, "trimesh_scene.glb: only {n} pixels compared");
}

#[test]
fn khronos_cameras_sample_both_cameras() {
    let dir = TestDir::new("gltf-khronos");
    let file = data("khronos/Cameras/Cameras.gltf");
    let Some(tris) = trimesh_triangles(&file) else {
        return;
    };
    let json: Value = serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    for (cam_index, node) in [(0usize, 1usize), (1, 2)] {
        let cam = Cam::from_node(world(&json, node), &json["cameras"][cam_index]);
        let set = format!("gltf.camera={cam_index}");
        let exr = render(&dir, &file, 64, 64, "depth,normal", &["--set", &set]);
        let (n, wd, _) = compare_layers(&exr, &tris, &cam, &[]);
        eprintln!("Cameras.gltf camera {cam_index}: {n} pixels, worst depth {wd:.2e}");
        assert!(n > 300, "camera {cam_index}: only {n} pixels compared");
    }
}

/// The description's numbers against docs/gltf.md's formulas evaluated here in f64 from the JSON.
#[test]
fn describe_follows_the_mapping_formulas() {
    let json = gltf_json("scene.gltf");
    let text = ok(&phongrt(&[
        "describe",
        data("scene.gltf").to_str().unwrap(),
    ]));
    let d: toml::Table = text.parse().expect("describe prints TOML");
    let v3 = |v: &toml::Value| {
        let a = v.as_array().unwrap();
        DVec3::new(
            a[0].as_float().unwrap(),
            a[1].as_float().unwrap(),
            a[2].as_float().unwrap(),
        )
    };
    let close = |a: DVec3, b: DVec3, what: &str| {
        assert!(
            (a - b).length() <= 1e-12 * (1.0 + b.length()),
            "{what}: {a} vs {b}"
        )
    };
    // Image and camera (the first camera: persp).
    let pn = node_named(&json, "persp");
    let cam = Cam::from_node(world(&json, pn), &json["cameras"][0]);
    assert_eq!(
        d["image"]["width"].as_integer(),
        Some(720),
        "480 × aspectRatio 1.5"
    );
    assert_eq!(d["image"]["height"].as_integer(), Some(480));
    let c = &d["camera"];
    close(v3(&c["eye"]), cam.eye, "eye");
    close(v3(&c["look_at"]) - v3(&c["eye"]), cam.forward, "forward");
    close(
        v3(&c["up"]),
        DMat3::from_mat4(world(&json, pn)) * DVec3::Y,
        "up",
    );
    let fov = c["fov_y"].as_float().unwrap();
    assert!((fov - 0.8f32 as f64 * 180.0 / std::f64::consts::PI).abs() < 1e-12);
    // Objects: the node's world matrix (the cube's is the group's T·R·S times its own matrix).
    let objects = d["object"].as_array().unwrap();
    let cube = objects
        .iter()
        .find(|o| o["mesh"].as_integer() == Some(1))
        .unwrap();
    let m: Vec<f64> = cube["matrix"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_float().unwrap())
        .collect();
    let want = world(&json, node_named(&json, "cube")).to_cols_array();
    for k in 0..16 {
        assert!(
            (m[k] - want[k]).abs() <= 1e-7,
            "cube matrix[{k}] {} vs {}",
            m[k],
            want[k]
        );
    }
    assert_eq!(
        objects.len(),
        5,
        "floor, cube, strip, fan, slab (its points skipped)"
    );
    // Lights: colour·intensity/π; directions the node's −Z; positions its origin.
    let lights = d["light"].as_array().unwrap();
    let jl = json["extensions"]["KHR_lights_punctual"]["lights"]
        .as_array()
        .unwrap();
    for (i, name) in ["sun", "bulb", "spot"].iter().enumerate() {
        let l = &lights[i];
        let wm = world(&json, node_named(&json, name));
        let col: Vec<f64> = jl[i]["color"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32 as f64)
            .collect();
        let int = jl[i]["intensity"].as_f64().unwrap() as f32 as f64;
        let want = DVec3::new(col[0], col[1], col[2]) * int / std::f64::consts::PI;
        close(v3(&l["diffuse"]), want, "light colour");
        close(v3(&l["specular"]), want, "light colour");
        let dir = (DMat3::from_mat4(wm) * DVec3::NEG_Z).normalize();
        match *name {
            "sun" => close(v3(&l["direction"]), dir, "sun direction"),
            "bulb" => {
                close(v3(&l["position"]), wm.w_axis.truncate(), "bulb position");
                close(
                    v3(&l["attenuation"]),
                    DVec3::new(0.0, 0.0, 1.0),
                    "inverse square",
                );
                assert_eq!(l["range"].as_float(), Some(6.0));
            }
            _ => {
                close(v3(&l["position"]), wm.w_axis.truncate(), "spot position");
                close(v3(&l["direction"]), dir, "spot direction");
                let deg = |r: f32| r as f64 * 180.0 / std::f64::consts::PI;
                assert!((l["spot_cutoff"].as_float().unwrap() - deg(0.5)).abs() < 1e-12);
                assert!((l["spot_inner_cutoff"].as_float().unwrap() - deg(0.2)).abs() < 1e-12);
            }
        }
    }
    // Materials: the fit of docs/gltf.md.
    let mats = d["material"].as_array().unwrap();
    let mat = |name: &str| {
        mats.iter()
            .find(|m| m["name"].as_str() == Some(name))
            .unwrap()
    };
    let f = |x: f32| x as f64;
    // red: base (0.8, 0.1, 0.1), metallic 0.3, roughness 0.4, specular 0.5 × colour (1, 0.8, 0.6).
    let red = mat("red");
    let base = [f(0.8), f(0.1), f(0.1)];
    let sc = [1.0, f(0.8), f(0.6)];
    let (m, r) = (f(0.3), f(0.4));
    for k in 0..3 {
        let f0 = (0.04 * sc[k]).min(1.0) * 0.5;
        let kd = base[k] * (1.0 - m);
        let ks = f0 + (base[k] - f0) * m;
        assert!((red["diffuse"][k].as_float().unwrap() - kd).abs() < 1e-15);
        assert!((red["ambient"][k].as_float().unwrap() - kd).abs() < 1e-15);
        assert!((red["specular"][k].as_float().unwrap() - ks).abs() < 1e-15);
    }
    let alpha = (2.0 / r.powi(4) - 2.0).clamp(0.0, 128.0);
    assert!((red["shininess"].as_float().unwrap() - alpha).abs() < 1e-9);
    let gloss = mat("gloss");
    assert_eq!(gloss["diffuse"][1].as_float(), Some(f(0.5)));
    assert_eq!(gloss["specular"][0].as_float(), Some(f(0.3)));
    let unlit = mat("unlit");
    assert_eq!(unlit["emission"][0].as_float(), Some(f(0.9)));
    assert_eq!(unlit["diffuse"][0].as_float(), Some(0.0));
    let glow = mat("glow");
    assert_eq!(glow["emission"][1].as_float(), Some(0.5 * 2.5));
    assert_eq!(
        mat("floor")["specular"][0].as_float(),
        Some(0.0),
        "specularFactor 0"
    );
}

/// Each light's layer on the floor against the f64 evaluation of its mapped terms.
#[test]
fn light_layers_match_the_f64_formulas() {
    let dir = TestDir::new("gltf-lights");
    let Some(tris) = trimesh_triangles(&data("scene.gltf")) else {
        return;
    };
    let json = gltf_json("scene.gltf");
    let pn = node_named(&json, "persp");
    let cam = Cam::from_node(world(&json, pn), &json["cameras"][0]);
    let (w, h) = (72, 48);
    let exr = render(
        &dir,
        &data("scene.gltf"),
        w,
        h,
        "light0,light1,light2,light0.visibility,light1.visibility,light2.visibility",
        &[],
    );
    let jl = json["extensions"]["KHR_lights_punctual"]["lights"]
        .as_array()
        .unwrap();
    let colour = |i: usize| {
        let c: Vec<f64> = jl[i]["color"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap() as f32 as f64)
            .collect();
        DVec3::new(c[0], c[1], c[2]) * (jl[i]["intensity"].as_f64().unwrap() as f32 as f64)
            / std::f64::consts::PI
    };
    let kd = 0.8f32 as f64;
    let n = DVec3::Y;
    let frame = |name: &str| {
        let wm = world(&json, node_named(&json, name));
        (
            wm.w_axis.truncate(),
            (DMat3::from_mat4(wm) * DVec3::NEG_Z).normalize(),
        )
    };
    let (_, sun_dir) = frame("sun");
    let (bulb, _) = frame("bulb");
    let (spot, spot_axis) = frame("spot");
    let (inner, outer) = (0.2f32 as f64, 0.5f32 as f64);
    let mut counts = [0usize; 3];
    let mut worst = [0.0f64; 3];
    for y in 0..h {
        for x in 0..w {
            let (o, d) = cam.ray(x as f64 + 0.5, y as f64 + 0.5, w, h);
            let Some((t, k)) = cast(&tris, o, d) else {
                continue;
            };
            if !tris[k].geom.contains("floor") {
                continue;
            }
            let p = o + d * t;
            let expect = |i: usize| -> f64 {
                match i {
                    0 => n.dot(-sun_dir).max(0.0),
                    1 => {
                        let v = bulb - p;
                        let dist = v.length();
                        let win = (1.0 - (dist / 6.0f32 as f64).powi(4))
                            .clamp(0.0, 1.0)
                            .powi(2);
                        n.dot(v / dist).max(0.0) * win / (dist * dist)
                    }
                    _ => {
                        let v = spot - p;
                        let dist = v.length();
                        let l = v / dist;
                        let cd = spot_axis.dot(-l);
                        // The specification's formula.
                        let scale = 1.0 / (inner.cos() - outer.cos()).max(0.001);
                        let offset = -outer.cos() * scale;
                        let f = (cd * scale + offset).clamp(0.0, 1.0).powi(2);
                        let f = if cd >= outer.cos() { f } else { 0.0 };
                        n.dot(l).max(0.0) * f / (dist * dist)
                    }
                }
            };
            for i in 0..3 {
                let vis =
                    exr.channel(&format!("light{i}.visibility")).unwrap()[(y * w + x) as usize];
                if vis != 1.0 {
                    continue;
                }
                let want = colour(i) * kd * expect(i);
                let peak = colour(i).max_element() * kd;
                for (c, ch) in ["R", "G", "B"].iter().enumerate() {
                    let got = exr.channel(&format!("light{i}.{ch}")).unwrap()[(y * w + x) as usize]
                        as f64;
                    let err = (got - want[c]).abs();
                    assert!(
                        err <= 1e-4 * want[c] + 1e-5 * peak,
                        "light {i} pixel ({x}, {y}) {ch}: {got} vs {}",
                        want[c]
                    );
                    worst[i] = worst[i].max(err / want[c].max(1e-3 * peak));
                }
                counts[i] += 1;
            }
        }
    }
    eprintln!("lights: pixels {counts:?}, worst relative {worst:?}");
    assert!(
        counts.iter().all(|&c| c > 150),
        "too few lit floor pixels: {counts:?}"
    );
}

/// The spot falloff of `spot_inner_cutoff` against the specification's formula, and the range
/// window against its formula, through the light's own evaluation.
#[test]
fn spot_falloff_and_range_window_match_the_spec() {
    use phongrt::description::{Finite, LightDesc, LightKindDesc};
    use phongrt::lights::Light;
    let (inner, outer) = (12.0f64, 35.0f64);
    let desc = LightDesc {
        kind: LightKindDesc::Spot,
        position: Some([Finite(0.0), Finite(4.0), Finite(0.0)]),
        direction: Some([Finite(0.0), Finite(-1.0), Finite(0.0)]),
        ambient: None,
        diffuse: None,
        specular: None,
        attenuation: Some([Finite(0.0), Finite(0.0), Finite(1.0)]),
        spot_cutoff: Some(Finite(outer)),
        spot_exponent: None,
        spot_inner_cutoff: Some(Finite(inner)),
        range: Some(Finite(7.5)),
        shadows: None,
    };
    let light = Light::compile(&desc, DVec3::ZERO).unwrap();
    let (ci, co) = (inner.to_radians().cos(), outer.to_radians().cos());
    let mut worst = 0.0f64;
    let mut inside = 0;
    for i in 0..400 {
        let x = -4.0 + 8.0 * i as f64 / 399.0;
        let p64 = DVec3::new(x, 0.0, 0.3 * x);
        let p = p64.as_vec3a();
        let p64 = p.as_dvec3();
        let inc = light.illuminate64(p64);
        let v = DVec3::new(0.0, 4.0, 0.0) - p64;
        let d = v.length();
        let cd = -(v / d).dot(DVec3::NEG_Y);
        let scale = 1.0 / (ci - co).max(0.001);
        let offset = -co * scale;
        let want_spot = if cd >= co {
            (cd * scale + offset).clamp(0.0, 1.0).powi(2)
        } else {
            0.0
        };
        let want_att = (1.0 - (d / 7.5).powi(4)).clamp(0.0, 1.0).powi(2) / (d * d);
        worst = worst
            .max((inc.spot - want_spot).abs())
            .max((inc.attenuation - want_att).abs() / want_att);
        if want_spot > 0.0 && want_spot < 1.0 {
            inside += 1;
        }
    }
    assert!(worst <= 1e-5, "worst difference {worst:e}");
    assert!(inside > 50, "the ramp was sampled at {inside} points only");
}

/// The printed description renders to the same bits as the glTF itself (every layer).
#[test]
fn describe_round_trips_bit_identically() {
    let dir = TestDir::new("gltf-describe");
    for (file, set) in [
        ("scene.gltf", "gltf.camera=persp"),
        ("scene.glb", "gltf.camera=ortho"),
        ("trimesh_scene.glb", "gltf.camera=frame"),
        ("khronos/Cameras/Cameras.gltf", "gltf.camera=1"),
    ] {
        let src = data(file);
        let name = src.file_name().unwrap().to_str().unwrap().to_string();
        let copy = dir.join(&name);
        std::fs::copy(&src, &copy).unwrap();
        let text = ok(&phongrt(&[
            "describe",
            copy.to_str().unwrap(),
            "--set",
            set,
        ]));
        let toml = dir.write(&format!("{name}.toml"), &text);
        let layers = "depth,normal,diffuse,specular,light0";
        let a = render(&dir, &copy, 48, 32, layers, &["--set", set]);
        let b = render(&dir, &toml, 48, 32, layers, &[]);
        assert_eq!(a.channels.len(), b.channels.len());
        for ((na, va), (nb, vb)) in a.channels.iter().zip(&b.channels) {
            assert_eq!(na, nb);
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(va), bits(vb), "{file}: channel {na} differs");
        }
    }
}

#[test]
fn gltf_and_glb_give_the_same_pixels_and_the_header_records_the_source() {
    let dir = TestDir::new("gltf-glb");
    let a = render(&dir, &data("scene.gltf"), 40, 30, "", &[]);
    let b = render(&dir, &data("scene.glb"), 40, 30, "", &[]);
    assert_eq!(a.channels, b.channels);
    let attr = |e: &ExrData, k: &str| {
        e.attributes
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.clone())
    };
    assert!(attr(&a, "phongrt.source").unwrap().ends_with("scene.gltf"));
    assert_eq!(
        attr(&a, "phongrt.camera").as_deref(),
        Some("/cameras/0 'persp' on /nodes/6 'persp'")
    );
    // The hash is FNV-1a 64 of the file's bytes (length-prefixed), computed here.
    let bytes = std::fs::read(data("scene.gltf")).unwrap();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in (bytes.len() as u64).to_le_bytes().iter().chain(&bytes) {
        h ^= b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    assert_eq!(
        attr(&a, "phongrt.source.fnv1a64"),
        Some(format!("{h:016x}"))
    );
}

/// A TOML scene places a glTF file's default scene under its transform and lights it its own way.
#[test]
fn a_toml_scene_places_a_gltf_file() {
    let dir = TestDir::new("gltf-toml");
    let Some(tris) = trimesh_triangles(&data("scene.gltf")) else {
        return;
    };
    let gltf = data("scene.gltf");
    let toml = format!(
        r#"
[image]
width = 64
height = 48
[camera]
eye = [1.0, 6.0, 9.0]
look_at = [0.5, 1.0, -1.0]
fov_y = 35
[[light]]
kind = "point"
position = [2.0, 5.0, 3.0]
[[object]]
kind = "gltf"
file = "{}"
scale = 1.5
rotate = [0.0, 20.0, 0.0]
translate = [0.5, 1.0, -1.0]
"#,
        gltf.display()
    );
    let scene = dir.write("placed.toml", toml);
    let exr = render(&dir, &scene, 64, 48, "depth,normal", &[]);
    let xf = DMat4::from_scale_rotation_translation(
        DVec3::splat(1.5),
        DQuat::from_rotation_y(20f64.to_radians()),
        DVec3::new(0.5, 1.0, -1.0),
    );
    let placed: Vec<Tri> = tris
        .iter()
        .map(|t| Tri {
            geom: t.geom.clone(),
            v: t.v.map(|p| xf.transform_point3(p)),
        })
        .collect();
    let cam = Cam::new(
        DVec3::new(1.0, 6.0, 9.0),
        DVec3::new(-0.5, -5.0, -10.0),
        DVec3::Y,
        Some(17.5f64.to_radians().tan()),
        0.0,
    );
    let (n, wd, wn) = compare_layers(&exr, &placed, &cam, FLAT_GEOMS);
    eprintln!("placed: {n} pixels, worst depth {wd:.2e}, normal {wn:.2e}");
    assert!(n > 500);
}

// ---------------------------------------------------------------------------------------------
// Bad files.

/// Renders `bytes` saved as `name`: exit code 2, stderr naming the file and containing `expect`,
/// no output written.
fn refused(dir: &TestDir, name: &str, bytes: &[u8], expect: &str, extra: &[&str]) {
    let file = dir.write(name, bytes);
    let out = dir.join(&format!("{name}.exr"));
    let mut args = vec![
        "render",
        file.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    let o = phongrt(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{name}: {err}");
    assert!(
        err.contains(&file.display().to_string()),
        "{name}: the file is not named: {err}"
    );
    assert!(
        err.contains(expect),
        "{name}: expected `{expect}` in: {err}"
    );
    assert!(!err.contains("panicked"), "{name}: {err}");
    assert!(!out.exists(), "{name}: an output was written");
    // describe refuses it the same way.
    let o = phongrt(&["describe", file.to_str().unwrap()]);
    if extra.is_empty() {
        assert_eq!(o.status.code(), Some(2), "describe {name}");
        assert!(o.stdout.is_empty(), "describe {name} printed something");
    }
}

fn edited(f: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut v = gltf_json("scene.gltf");
    f(&mut v);
    serde_json::to_vec(&v).unwrap()
}

#[test]
fn bad_files_name_the_file_and_the_json_path() {
    let dir = TestDir::new("gltf-bad");
    refused(
        &dir,
        "accessor.gltf",
        &edited(|v| v["accessors"][0]["count"] = 1000.into()),
        "/meshes/0/primitives/0/attributes/POSITION: accessor 0: 1000 elements",
        &[],
    );
    refused(
        &dir,
        "cycle.gltf",
        &edited(|v| v["nodes"][2]["children"] = serde_json::json!([1])),
        "/nodes/2/children/0: node 1 is reached twice",
        &[],
    );
    refused(
        &dir,
        "draco.gltf",
        &edited(|v| v["extensionsRequired"] = serde_json::json!(["KHR_draco_mesh_compression"])),
        "/extensionsRequired/0: the file requires the extension KHR_draco_mesh_compression",
        &[],
    );
    refused(
        &dir,
        "meshopt.gltf",
        &edited(|v| {
            v["extensionsRequired"] =
                serde_json::json!(["KHR_lights_punctual", "EXT_meshopt_compression"])
        }),
        "/extensionsRequired/1: the file requires the extension EXT_meshopt_compression",
        &[],
    );
    refused(
        &dir,
        "mesh_index.gltf",
        &edited(|v| v["nodes"][3]["mesh"] = 99.into()),
        "/nodes/3/mesh: index out of range",
        &[],
    );
    refused(
        &dir,
        "data_uri.gltf",
        &edited(|v| {
            let uri =
                v["buffers"][0]["uri"]
                    .as_str()
                    .unwrap()
                    .replacen("base64,", "base64,@@@@", 1);
            v["buffers"][0]["uri"] = uri.into();
        }),
        "/buffers/0/uri: data: URI: not base64: byte 0 is '@'",
        &[],
    );
    refused(
        &dir,
        "short_buffer.gltf",
        &edited(|v| v["buffers"][0]["byteLength"] = 99999.into()),
        "/buffers/0: byteLength is 99999",
        &[],
    );
    refused(
        &dir,
        "view.gltf",
        &edited(|v| v["bufferViews"][0]["byteOffset"] = 99999.into()),
        "/bufferViews/0: bytes 99999..",
        &[],
    );
    refused(
        &dir,
        "not_json.gltf",
        b"{ \"asset\": ",
        "not glTF 2.0 JSON",
        &[],
    );
    // Indices past the vertex count: Khronos' Cameras sample with one vertex fewer.
    let cams = std::fs::read_to_string(data("khronos/Cameras/Cameras.gltf")).unwrap();
    let mut v: Value = serde_json::from_str(&cams).unwrap();
    v["accessors"][1]["count"] = 3.into();
    refused(
        &dir,
        "indices.gltf",
        &serde_json::to_vec(&v).unwrap(),
        "/meshes/0/primitives/0/indices: index 3 (element 4 of accessor 0) is past the vertex count 3",
        &[],
    );
    // A truncated .glb: its binary chunk cut short.
    let glb = std::fs::read(data("scene.glb")).unwrap();
    refused(
        &dir,
        "truncated.glb",
        &glb[..glb.len() - 100],
        "not a readable .glb (truncated or malformed)",
        &[],
    );
    refused(&dir, "header.glb", &glb[..10], "not a readable .glb", &[]);
    // Options: an unknown one, a camera that is not there.
    let good = std::fs::read(data("scene.gltf")).unwrap();
    refused(
        &dir,
        "opt.gltf",
        &good,
        "unknown glTF option `gltf.fov`",
        &["--set", "gltf.fov=3"],
    );
    refused(
        &dir,
        "cam.gltf",
        &good,
        "/cameras: gltf.camera=nope: no camera",
        &["--set", "gltf.camera=nope"],
    );
    // An override of the description is checked like one of a TOML file.
    refused(
        &dir,
        "fov.gltf",
        &good,
        "--set camera.fov_y=500",
        &["--set", "camera.fov_y=500"],
    );
}

#[test]
fn skipped_primitives_are_warned_about() {
    let dir = TestDir::new("gltf-warn");
    let out = dir.join("w.exr");
    let o = phongrt(&[
        "render",
        data("scene.gltf").to_str().unwrap(),
        "--size",
        "8x8",
        "-o",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success());
    assert!(
        err.contains("/meshes/4/primitives/1: a points primitive is skipped"),
        "{err}"
    );
    // What changes only the look is named, and the file still renders: a normal map and an
    // occlusion map on material 1 (their image is not read: it does not exist).
    let bytes = edited(|v| {
        v["images"] = serde_json::json!([{ "uri": "none.png" }]);
        v["textures"] = serde_json::json!([{ "source": 0 }]);
        v["materials"][1]["normalTexture"] = serde_json::json!({ "index": 0 });
        v["materials"][1]["occlusionTexture"] = serde_json::json!({ "index": 0 });
    });
    let file = dir.write("textured.gltf", bytes);
    let o = phongrt(&[
        "render",
        file.to_str().unwrap(),
        "--size",
        "8x8",
        "-o",
        out.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("/materials/1: ignored: normalTexture (a normal map), occlusionTexture"),
        "{err}"
    );
}

/// Sparse accessors: sparse.gltf and sparse_dense.gltf (make.py) hold the same geometry, once as a
/// flat base with substituted elements (byte indices; and a POSITION without a buffer view, all of
/// it from sparse values with short indices), once spelled out. They render to the same bits, the
/// dense file matches trimesh's triangles (trimesh does not read sparse accessors, so it checks the
/// dense one), and the sparse values matter: without them the ridge is flat. Bad sparse data is
/// refused naming the JSON path.
#[test]
fn sparse_accessors_substitute_their_elements() {
    let dir = TestDir::new("gltf-sparse");
    let (w, h) = (60, 40);
    let sparse = render(&dir, &data("sparse.gltf"), w, h, "depth,normal", &[]);
    let dense = render(&dir, &data("sparse_dense.gltf"), w, h, "depth,normal", &[]);
    assert_eq!(sparse.channels.len(), dense.channels.len());
    for ((na, a), (nb, b)) in sparse.channels.iter().zip(&dense.channels) {
        assert_eq!(na, nb);
        let same = a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        assert!(
            same,
            "channel {na} differs between sparse.gltf and sparse_dense.gltf"
        );
    }
    if let Some(tris) = trimesh_triangles(&data("sparse_dense.gltf")) {
        let json = gltf_json("sparse_dense.gltf");
        let node = node_named(&json, "persp");
        let cam = Cam::from_node(world(&json, node), &json["cameras"][0]);
        let (n, wd, wn) = compare_layers(&dense, &tris, &cam, &["ridge", "sail"]);
        eprintln!("sparse_dense.gltf: {n} pixels, worst depth {wd:.2e}, normal {wn:.2e}");
        assert!(n > (w * h / 4) as usize, "only {n} pixels compared");
    }
    // Without its sparse values the grid is flat.
    let bare = edited_file("sparse.gltf", |v| {
        v["accessors"][0].as_object_mut().unwrap().remove("sparse");
    });
    let file = dir.write("bare.gltf", &bare);
    let flat = render(&dir, &file, w, h, "depth", &[]);
    let (a, b) = (
        flat.channel("depth.Z").unwrap(),
        sparse.channel("depth.Z").unwrap(),
    );
    let changed = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.to_bits() != y.to_bits())
        .count();
    assert!(
        changed > (w * h / 10) as usize,
        "the sparse values changed only {changed} depths"
    );
    // Bad sparse data.
    let bad = |name: &str, f: &dyn Fn(&mut Value), expect: &str| {
        let bytes = edited_file("sparse.gltf", |v| f(v));
        refused(&dir, name, &bytes, expect, &[]);
    };
    bad(
        "sparse_count.gltf",
        &|v| v["accessors"][0]["sparse"]["count"] = 17.into(),
        "/accessors/0/sparse/count: 17 substituted elements for an accessor of 16",
    );
    bad(
        "sparse_past.gltf",
        &|v| v["accessors"][0]["sparse"]["indices"]["byteOffset"] = 1.into(),
        "/accessors/0/sparse/indices: 4 elements from byte 1 need 5 bytes of buffer view 1, which has 4",
    );
    // Buffer view 3 holds the shorts 0, 1, 2: read as bytes, 0, 0, 1, 0.
    bad(
        "sparse_order.gltf",
        &|v| v["accessors"][0]["sparse"]["indices"]["bufferView"] = 3.into(),
        "/accessors/0/sparse/indices: index 0 (element 1) does not increase strictly",
    );
    bad(
        "sparse_index.gltf",
        &|v| {
            v["accessors"][5]["sparse"]["indices"]["componentType"] = 5121.into();
            v["accessors"][5]["sparse"]["indices"]["bufferView"] = 2.into();
        },
        "/accessors/5/sparse/indices: index",
    );
    bad(
        "sparse_values.gltf",
        &|v| v["accessors"][0]["sparse"]["values"]["byteOffset"] = 4.into(),
        "/accessors/0/sparse/values: 4 elements from byte 4 need 52 bytes of buffer view 2, which has 48",
    );
}

/// The JSON of test file `name` edited by `f`.
fn edited_file(name: &str, f: impl FnOnce(&mut Value)) -> Vec<u8> {
    let mut v = gltf_json(name);
    f(&mut v);
    serde_json::to_vec(&v).unwrap()
}
