//! `phongrt explain`'s text, read as a student would: every pixel is recomputed from the printed
//! numbers alone (n, l, v, att, spot, the light's and material's colours, V, and for Gouraud the
//! vertices' terms and barycentric weights), for every shading method (flat, Gouraud, Phong), every
//! light kind (directional, point, spot, headlight) and both specular models. Each printed cosine,
//! half vector, S, term, the sum and the pixel must follow from the printed inputs within 1e-6
//! (relative above 1).

mod common;

use common::TestDir;
use glam::DVec3;
use phongrt::cmd::explain;
use phongrt::description::SceneFile;
use std::path::Path;

const LIGHTS: [(&str, &str); 4] = [
    (
        "directional",
        "kind = \"directional\"\ndirection = [-0.6, -1, -0.4]",
    ),
    (
        "point",
        "kind = \"point\"\nposition = [2.5, 3, 2]\nattenuation = [1, 0.1, 0.05]",
    ),
    (
        "spot",
        "kind = \"spot\"\nposition = [1.5, 3, 2]\ndirection = [-1.5, -2.5, -2]\nspot_cutoff = 30\nspot_exponent = 4",
    ),
    (
        "headlight",
        "kind = \"headlight\"\nattenuation = [1, 0.05, 0]",
    ),
];

fn scene_text(shading: &str, light: &str, model: &str, sphere: &Path) -> String {
    format!(
        r#"
[image]
width = 48
height = 36
shading = "{shading}"
[camera]
eye = [0, 1.6, 4.5]
look_at = [0, 0.8, 0]
fov_y = 40
[lighting]
global_ambient = [0.1, 0.12, 0.15]
specular_model = "{model}"
[[light]]
{light}
diffuse = [0.9, 0.8, 0.7]
specular = [1, 1, 0.9]
ambient = [0.05, 0.05, 0.05]
[[light]]
kind = "point"
position = [-3, 2, 1]
diffuse = [0.3, 0.3, 0.4]
[[material]]
name = "red"
ambient = [0.8, 0.2, 0.1]
diffuse = [0.8, 0.2, 0.1]
specular = [0.7, 0.7, 0.7]
shininess = 12
[[material]]
name = "floor"
diffuse = [0.6, 0.6, 0.6]
[[object]]
kind = "plane"
point = [0, 0, 0]
normal = [0, 1, 0]
material = "floor"
[[object]]
kind = "mesh"
file = "{}"
material = "red"
translate = [0, 1, 0]
"#,
        sphere.display()
    )
}

/// The value after `name = ` on `line`: a number, or a vector `(x, y, z)`.
fn value(line: &str, name: &str) -> Option<Vec<f64>> {
    let key = format!("{name} = ");
    let mut from = 0;
    // The key must start the line (after spaces or a "label:") or follow ", ".
    let at = loop {
        let i = from + line[from..].find(&key)?;
        let before = &line[..i];
        if before.trim().is_empty()
            || before.ends_with(", ")
            || before.ends_with(": ")
            || before.ends_with("; ")
        {
            break i + key.len();
        }
        from = i + key.len();
    };
    parse_value(&line[at..], line)
}

/// A number or a vector `(x, y, z)` at the start of `rest` (a part of `line`).
fn parse_value(rest: &str, line: &str) -> Option<Vec<f64>> {
    if let Some(r) = rest.strip_prefix('(') {
        let end = r.find(')')?;
        Some(
            r[..end]
                .split(", ")
                .map(|x| x.parse().unwrap_or_else(|_| panic!("{x} in {line}")))
                .collect(),
        )
    } else {
        let end = rest.find([',', ' ']).unwrap_or(rest.len());
        let x = &rest[..end];
        Some(vec![
            x.parse().unwrap_or_else(|_| panic!("'{x}' in {line}")),
        ])
    }
}

fn v3(line: &str, name: &str) -> DVec3 {
    let v = value(line, name).unwrap_or_else(|| panic!("no {name} in: {line}"));
    assert_eq!(v.len(), 3, "{name} in {line}");
    DVec3::new(v[0], v[1], v[2])
}

fn num(line: &str, name: &str) -> f64 {
    let v = value(line, name).unwrap_or_else(|| panic!("no {name} in: {line}"));
    assert_eq!(v.len(), 1, "{name} in {line}");
    v[0]
}

#[track_caller]
fn same(what: &str, printed: f64, recomputed: f64, ctx: &str) {
    let tol = 1e-6 * printed.abs().max(1.0);
    assert!(
        (printed - recomputed).abs() <= tol,
        "{what}: printed {printed}, recomputed from the printed numbers {recomputed}\n{ctx}"
    );
}

#[track_caller]
fn same3(what: &str, printed: DVec3, recomputed: DVec3, ctx: &str) {
    for k in 0..3 {
        same(what, printed[k], recomputed[k], ctx);
    }
}

/// One evaluation point's geometry, as printed.
struct At {
    l: DVec3,
    att: f64,
    spot: f64,
    n_dot_l: f64,
    h_or_r: DVec3,
    cos: f64,
    s: f64,
    ks: DVec3,
}

fn at(line: &str, sname: &str) -> At {
    At {
        l: v3(line, "l"),
        att: num(line, "att"),
        spot: num(line, "spot"),
        n_dot_l: num(line, "n·l"),
        h_or_r: v3(line, sname),
        cos: num(line, if sname == "h" { "n·h" } else { "r·v" }),
        s: num(line, "S"),
        ks: v3(line, "ks"),
    }
}

struct Material {
    ka: DVec3,
    kd: DVec3,
    ks: DVec3,
    alpha: f64,
}

/// Checks n·l, h (or r), S and ks at one evaluation point from its printed n, v; returns
/// (spot·att·ka·La, spot·att·kd·Ld·max(n·l, 0), spot·att·ks·Ls·S), unshadowed.
fn recompute_at(
    a: &At,
    n: DVec3,
    v: DVec3,
    m: &Material,
    colours: [DVec3; 3],
    phong_model: bool,
    ctx: &str,
) -> [DVec3; 3] {
    let nl = n.dot(a.l);
    same("n·l = dot(n, l)", a.n_dot_l, nl, ctx);
    let (hr, cos) = if phong_model {
        let r = n * (2.0 * nl) - a.l;
        (r, r.dot(v))
    } else {
        let h = (a.l + v).normalize();
        (h, n.dot(h))
    };
    same3("h = normalize(l + v) or r = 2(n·l)n − l", a.h_or_r, hr, ctx);
    same("the specular cosine n·h or r·v", a.cos, cos, ctx);
    // S from the printed cosine (printed to f64 precision, as S raises it to the α-th power).
    let s = if nl > 0.0 {
        a.cos.max(0.0).powf(m.alpha)
    } else {
        0.0
    };
    same("S = max(cos, 0)^α", a.s, s, ctx);
    same3("ks (constant)", a.ks, m.ks, ctx);
    let k = a.spot * a.att;
    [
        m.ka * colours[0] * k,
        m.kd * colours[1] * (k * nl.max(0.0)),
        a.ks * colours[2] * (k * s),
    ]
}

/// Recomputes one explained pixel from its text; returns the shading method's word.
fn recompute(text: &str) -> Option<String> {
    let lines: Vec<&str> = text.lines().collect();
    let find = |prefix: &str| {
        lines
            .iter()
            .find(|l| l.trim_start().starts_with(prefix))
            .copied()
    };
    let rgb = v3(lines[1], "rgb");
    let hit = find("hit:")?;
    let method = hit.rsplit("shading: ").next().unwrap().to_string();
    let n = v3(find("n = ").unwrap(), "n");
    let v = v3(find("v = ").unwrap(), "v");
    let mline = find("ke = ").unwrap();
    let ke = v3(mline, "ke");
    let m = Material {
        ka: v3(mline, "ka"),
        kd: v3(mline, "kd"),
        ks: v3(mline, "ks"),
        alpha: num(mline, "α"),
    };
    let phong_model = find("I = ke").unwrap().contains("(Phong specular");
    let sname = if phong_model { "r" } else { "h" };
    let vertices: Vec<(DVec3, DVec3, f64)> = lines
        .iter()
        .filter(|l| l.starts_with("  vertex "))
        .map(|l| (v3(l, "n"), v3(l, "v"), num(l, "b")))
        .collect();
    assert_eq!(
        vertices.len(),
        if method == "Gouraud" { 3 } else { 0 },
        "{text}"
    );
    let lag = v3(find("ka·Lag = ").unwrap(), "ka·Lag");
    let mut sum = ke + lag;
    let starts: Vec<usize> = (0..lines.len())
        .filter(|&i| lines[i].starts_with("light "))
        .collect();
    assert!(!starts.is_empty(), "{text}");
    for (j, &i0) in starts.iter().enumerate() {
        let i1 = starts.get(j + 1).copied().unwrap_or(lines.len());
        let block = &lines[i0..i1];
        let ctx = format!("{}\n--- in ---\n{text}", block.join("\n"));
        let head = block[0];
        let colours = [v3(head, "La"), v3(head, "Ld"), v3(head, "Ls")];
        let vis = num(block.iter().find(|l| l.contains("shadow: ")).unwrap(), "V");
        // "    ambient  spot·att·ka·La  = (…)": the vector after the last "= ".
        let term = |name: &str| {
            let l = block
                .iter()
                .find(|l| l.starts_with(&format!("    {name} ")))
                .unwrap();
            let v = parse_value(&l[l.rfind("= ").unwrap() + 2..], l).unwrap();
            DVec3::new(v[0], v[1], v[2])
        };
        let printed = [term("ambient"), term("diffuse"), term("specular")];
        // The shadow decision at P uses the method's normal (the face normal under flat shading).
        if let Some(sl) = block.iter().find(|l| l.contains("shadow ray from P:")) {
            same(
                "shadow n·l = dot(n, l at P)",
                num(sl, "n·l"),
                n.dot(v3(sl, "l")),
                &ctx,
            );
        }
        let unshadowed = if method == "Gouraud" {
            let rows: Vec<usize> = (0..block.len())
                .filter(|&i| block[i].starts_with("    vertex "))
                .collect();
            assert_eq!(rows.len(), 3, "{ctx}");
            let mut blended = [DVec3::ZERO; 3];
            for (k, &r) in rows.iter().enumerate() {
                let (nk, vk, bk) = vertices[k];
                let terms =
                    recompute_at(&at(block[r], sname), nk, vk, &m, colours, phong_model, &ctx);
                let tl = block[r + 1];
                let vt = [v3(tl, "ambient"), v3(tl, "diffuse"), v3(tl, "specular")];
                for t in 0..3 {
                    same3("a vertex's term", vt[t], terms[t], &ctx);
                    blended[t] += vt[t] * bk;
                }
            }
            blended
        } else {
            let line = block
                .iter()
                .position(|l| l.contains(" l = ") && !l.contains("shadow ray"))
                .unwrap();
            // l, d, att, spot, n·l on one line and h/r, S, ks on the next.
            let joined = format!("{}, {}", block[line], block[line + 1].trim());
            recompute_at(&at(&joined, sname), n, v, &m, colours, phong_model, &ctx)
        };
        let with_v = [unshadowed[0], unshadowed[1] * vis, unshadowed[2] * vis];
        for t in 0..3 {
            same3(
                ["ambient", "diffuse", "specular"][t],
                printed[t],
                with_v[t],
                &ctx,
            );
        }
        sum += printed[0] + printed[1] + printed[2];
    }
    let last = lines.last().unwrap();
    let i = v3(last, "I");
    same3("I = ke + ka·Lag + Σ terms", i, sum, text);
    same3("the pixel is I", rgb, i, text);
    Some(method)
}

#[test]
fn every_printed_pixel_follows_from_its_printed_numbers() {
    let dir = TestDir::new("explain-numbers");
    let sphere = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/lowpoly_sphere.obj");
    let mut checked = std::collections::BTreeMap::<String, usize>::new();
    for model in ["blinn", "phong"] {
        for shading in ["flat", "gouraud", "phong"] {
            for (kind, light) in LIGHTS {
                let path = dir.write(
                    &format!("{shading}-{kind}-{model}.toml"),
                    scene_text(shading, light, model, &sphere),
                );
                let file = SceneFile::load(&path).unwrap();
                let kinds = explain::light_kinds(&file);
                let scene = explain::compile_one_sample(file).unwrap();
                for y in (2..36).step_by(3) {
                    for x in (2..48).step_by(3) {
                        let e = explain::explain(&scene, &kinds, x, y).unwrap();
                        let text = explain::text(&e, &path);
                        if let Some(method) = recompute(&text) {
                            *checked.entry(format!("{method} {kind}")).or_default() += 1;
                        }
                    }
                }
            }
        }
    }
    // Every method met every light kind on the sphere.
    for method in ["flat", "Gouraud", "Phong"] {
        for (kind, _) in LIGHTS {
            let k = format!("{method} {kind}");
            assert!(
                checked.get(&k).copied().unwrap_or(0) >= 10,
                "{k}: {checked:?}"
            );
        }
    }
    eprintln!("{checked:?}");
}

/// The face normals of an OBJ's triangles (positions `v`, faces `f a/../.. b c`), translated (not
/// rotated or scaled), each turned away from `centre`.
fn face_normals(obj: &str, centre: DVec3) -> Vec<DVec3> {
    let mut v = Vec::new();
    let mut out = Vec::new();
    for line in obj.lines() {
        let w: Vec<&str> = line.split_whitespace().collect();
        match w.first() {
            Some(&"v") => v.push(DVec3::new(
                w[1].parse().unwrap(),
                w[2].parse().unwrap(),
                w[3].parse().unwrap(),
            )),
            Some(&"f") => {
                let p: Vec<DVec3> = w[1..]
                    .iter()
                    .map(|c| v[c.split('/').next().unwrap().parse::<usize>().unwrap() - 1])
                    .collect();
                let n = (p[1] - p[0]).cross(p[2] - p[0]);
                if n.length() > 1e-9 {
                    let n = n.normalize();
                    out.push(if n.dot(p[0] - centre) < 0.0 { -n } else { n });
                }
            }
            _ => {}
        }
    }
    out
}

/// The `normal` layer of a flat-shaded mesh is the face normal it was lit with: every pixel of the
/// sphere holds one of its faces' normals (from the OBJ's corners, computed here), at 1 spp.
#[test]
fn the_normal_layer_of_a_flat_mesh_is_its_face_normal() {
    let dir = TestDir::new("explain-numbers-layer");
    let sphere = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/lowpoly_sphere.obj");
    let faces = face_normals(&std::fs::read_to_string(&sphere).unwrap(), DVec3::ZERO);
    let text = scene_text("flat", LIGHTS[0].1, "blinn", &sphere).replace(
        "height = 36",
        "height = 36\nsamples = 1\naovs = [\"normal\", \"object\"]",
    );
    let path = dir.write("flat.toml", text);
    let scene = phongrt::scene::Scene::compile(&SceneFile::load(&path).unwrap()).unwrap();
    let film = common::render_with(&scene, 1);
    let (nx, ny, nz) = (
        film.layer("normal.X").unwrap(),
        film.layer("normal.Y").unwrap(),
        film.layer("normal.Z").unwrap(),
    );
    let object = film.layer("object.id").unwrap();
    let mut on_sphere = 0;
    for i in 0..object.len() {
        if object[i] != 1.0 {
            continue;
        }
        on_sphere += 1;
        let n = DVec3::new(nx[i] as f64, ny[i] as f64, nz[i] as f64);
        let nearest = faces
            .iter()
            .map(|f| (*f - n).length())
            .fold(f64::INFINITY, f64::min);
        assert!(
            nearest < 1e-5,
            "pixel {i}: normal {n} is no face normal (nearest off by {nearest})"
        );
    }
    assert!(on_sphere > 100, "{on_sphere} sphere pixels");
}

/// explain names what the scene file names: the hit object (its kind and mesh file), the material
/// (its `name`), the occluder of a cast shadow; the figure's title carries each light's class.
#[test]
fn explain_names_objects_materials_and_the_shadow_class() {
    let dir = TestDir::new("explain-numbers-names");
    let sphere = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/meshes/lowpoly_sphere.obj");
    let path = dir.write(
        "names.toml",
        scene_text("phong", LIGHTS[1].1, "blinn", &sphere),
    );
    let file = SceneFile::load(&path).unwrap();
    let kinds = explain::light_kinds(&file);
    let names = explain::names(&file);
    let scene = explain::compile_one_sample(file).unwrap();
    let mut found = 0;
    for y in 0..36 {
        for x in 0..48 {
            let mut e = explain::explain(&scene, &kinds, x, y).unwrap();
            let Some(sf) = &e.surface else { continue };
            let cast = sf.lights[0].shadow == phongrt::shadows::ShadowClass::Cast;
            if sf.object != 0 || !cast || sf.lights[0].occluder != Some(1) {
                continue;
            }
            e.names = Some(names.clone());
            let text = explain::text(&e, &path);
            assert!(
                text.contains("hit: object 0 (plane), material 2 \"floor\""),
                "{text}"
            );
            let mesh = format!("object 1 (mesh {})", sphere.display());
            assert!(
                text.contains(&format!("cast: the shadow ray is blocked by {mesh}")),
                "{text}"
            );
            let title = explain::figure::title(&e);
            assert!(title.contains("light 0: cast (by object 1)"), "{title}");
            let json = explain::json(&e);
            assert!(json.contains("\"material_name\": \"floor\""), "{json}");
            found += 1;
        }
    }
    assert!(
        found > 5,
        "{found} floor pixels in the sphere's cast shadow"
    );
}
