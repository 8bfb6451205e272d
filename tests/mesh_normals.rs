//! Mesh normals where the OBJ has none: `normals = "file" | "smooth" | "flat"` and `crease_angle`.
//! A hand-written cube (8 vertices, 6 quads, no `vn`) keeps its face normals exactly with a crease
//! angle below 90° or flat normals, and is one smooth blob at the default 180°; a UV sphere without
//! normals stays smooth (the same normals, bit for bit, at 30° as at 180°).

mod common;

use common::TestDir;
use glam::Vec3A;
use phongrt::description::SceneFile;
use phongrt::scene::Scene;

const CUBE: &str = "# a unit cube, 8 vertices, 6 quads, no normals
v -1 -1 -1
v 1 -1 -1
v 1 1 -1
v -1 1 -1
v -1 -1 1
v 1 -1 1
v 1 1 1
v -1 1 1
f 1 4 3 2
f 5 6 7 8
f 1 2 6 5
f 4 8 7 3
f 1 5 8 4
f 2 3 7 6
";

/// A UV sphere of radius 1 without normals: `stacks` × `slices`, shared vertices, poles as one
/// vertex each, outward winding.
fn sphere_obj(stacks: u32, slices: u32) -> String {
    let mut s = String::from("v 0 1 0\n");
    for i in 1..stacks {
        let th = std::f64::consts::PI * i as f64 / stacks as f64;
        for j in 0..slices {
            let ph = 2.0 * std::f64::consts::PI * j as f64 / slices as f64;
            s += &format!(
                "v {} {} {}\n",
                th.sin() * ph.cos(),
                th.cos(),
                -th.sin() * ph.sin()
            );
        }
    }
    s += "v 0 -1 0\n";
    let ring = |i: u32, j: u32| 2 + (i - 1) * slices + j % slices; // 1-based
    let south = 2 + (stacks - 1) * slices;
    for j in 0..slices {
        s += &format!("f 1 {} {}\n", ring(1, j), ring(1, j + 1));
        for i in 1..stacks - 1 {
            s += &format!(
                "f {} {} {} {}\n",
                ring(i, j),
                ring(i + 1, j),
                ring(i + 1, j + 1),
                ring(i, j + 1)
            );
        }
        s += &format!(
            "f {} {south} {}\n",
            ring(stacks - 1, j),
            ring(stacks - 1, j + 1)
        );
    }
    s
}

fn scene(dir: &TestDir, obj: &str, keys: &str) -> Result<Scene, String> {
    dir.write("mesh.obj", obj);
    let text = format!(
        "[image]\nwidth = 8\nheight = 8\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
         [[light]]\nkind = \"point\"\nposition = [3, 4, 5]\n\
         [[object]]\nkind = \"mesh\"\nfile = \"mesh.obj\"\n{keys}\n"
    );
    let path = dir.write("scene.toml", text);
    SceneFile::load(&path)
        .and_then(|f| Scene::compile(&f))
        .map_err(|e| e.to_string())
}

/// The axis normal of a cube face: the coordinate all three corners share, with its sign.
fn cube_face_normal(p: [Vec3A; 3]) -> Vec3A {
    for axis in 0..3 {
        if p[0][axis] == p[1][axis] && p[1][axis] == p[2][axis] {
            let mut n = Vec3A::ZERO;
            n[axis] = p[0][axis].signum();
            return n;
        }
    }
    panic!("not a cube face: {p:?}");
}

#[test]
fn a_hand_written_cube_keeps_its_face_normals() {
    let dir = TestDir::new("mesh-normals-cube");
    for keys in [
        "crease_angle = 30",
        "crease_angle = 89",
        "normals = \"flat\"",
        "normals = \"smooth\"\ncrease_angle = 45",
    ] {
        let s = scene(&dir, CUBE, keys).unwrap();
        assert_eq!(s.triangle_count(), 12, "{keys}");
        for i in 0..12 {
            let t = s.triangle(i);
            let n = cube_face_normal(t.positions);
            assert_eq!(
                t.normals, [n; 3],
                "{keys}: triangle {i} at {:?}",
                t.positions
            );
            assert_eq!(t.n_face, n, "{keys}: triangle {i}");
        }
    }
    // The default (180°): one smooth normal per position, pointing out of the corner between the
    // face normals (area-weighted over the fan-triangulated quads), so no face keeps its own.
    let s = scene(&dir, CUBE, "").unwrap();
    for i in 0..12 {
        let t = s.triangle(i);
        for (p, n) in t.positions.iter().zip(t.normals) {
            assert!(
                n.dot(t.n_face) < 0.9,
                "{p}: {n} is near the face normal {}",
                t.n_face
            );
            assert!(
                n.dot(p.normalize()) > 0.9,
                "{p}: {n} does not point out of the corner"
            );
        }
    }
}

#[test]
fn a_sphere_without_normals_stays_smooth() {
    let dir = TestDir::new("mesh-normals-sphere");
    let obj = sphere_obj(16, 32);
    let smooth = scene(&dir, &obj, "").unwrap();
    for keys in [
        "crease_angle = 30",
        "normals = \"smooth\"\ncrease_angle = 30",
    ] {
        let creased = scene(&dir, &obj, keys).unwrap();
        assert_eq!(creased.triangle_count(), smooth.triangle_count());
        for i in 0..smooth.triangle_count() as u32 {
            assert_eq!(
                creased.triangle(i),
                smooth.triangle(i),
                "{keys}: triangle {i}"
            );
        }
    }
    // Smooth: each vertex normal within 2° of the sphere's own normal there.
    for i in 0..smooth.triangle_count() as u32 {
        let t = smooth.triangle(i);
        for (p, n) in t.positions.iter().zip(t.normals) {
            assert!(n.dot(p.normalize()) > 2f32.to_radians().cos(), "{p} {n}");
        }
    }
    // Flat normals: every corner has its face's normal, vertices split per face.
    let flat = scene(&dir, &obj, "normals = \"flat\"").unwrap();
    for i in 0..flat.triangle_count() as u32 {
        let t = flat.triangle(i);
        for n in t.normals {
            assert!((n - t.n_face).length() < 1e-6, "{n} {}", t.n_face);
        }
    }
}

#[test]
fn bad_normals_keys_are_errors() {
    let dir = TestDir::new("mesh-normals-errors");
    let e = scene(&dir, CUBE, "crease_angle = 200").err().unwrap();
    assert!(
        e.contains("crease_angle must be in [0, 180] degrees, got 200"),
        "{e}"
    );
    let e = scene(&dir, CUBE, "normals = \"flat\"\ncrease_angle = 30")
        .err()
        .unwrap();
    assert!(
        e.contains("`crease_angle` does not apply to normals = \"flat\""),
        "{e}"
    );
    let e = scene(&dir, CUBE, "normals = \"round\"").err().unwrap();
    assert!(e.contains("round"), "{e}");
    let path = dir.write(
        "sphere.toml",
        "[image]\nwidth = 8\nheight = 8\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\
         [[object]]\nkind = \"sphere\"\ncenter = [0, 0, 0]\nradius = 1\ncrease_angle = 30\n",
    );
    let e = SceneFile::load(&path)
        .and_then(|f| Scene::compile(&f))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("key `crease_angle` does not apply to kind = \"sphere\""),
        "{e}"
    );
}
