//! Meshes read from `.obj.gz`: the bench models shipped gzipped in scenes/bench/models load to exactly
//! the mesh of their decompressed text, gzip errors are clean input errors, and the shipped scenes
//! render from the repository's tracked files alone (as in a fresh clone).

mod common;

use common::TestDir;
use phongrt::scene::mesh::TriMesh;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::Command;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn gunzip(path: &Path) -> Vec<u8> {
    let mut text = Vec::new();
    flate2::read::MultiGzDecoder::new(std::fs::File::open(path).unwrap())
        .read_to_end(&mut text)
        .unwrap();
    text
}

fn gzip(members: &[&[u8]]) -> Vec<u8> {
    // Several members concatenated, as `cat a.gz b.gz` makes: `gzip -d` reads them all.
    let mut out = Vec::new();
    for m in members {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
        gz.write_all(m).unwrap();
        out.extend(gz.finish().unwrap());
    }
    out
}

fn assert_same_mesh(a: &TriMesh, b: &TriMesh, what: &str) {
    let bits = |v: &[glam::Vec3A]| -> Vec<[u32; 3]> {
        v.iter()
            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect()
    };
    assert_eq!(bits(&a.positions), bits(&b.positions), "{what}: positions");
    assert_eq!(bits(&a.normals), bits(&b.normals), "{what}: normals");
    assert_eq!(a.triangles, b.triangles, "{what}: triangles");
    assert_eq!(a.material_ids, b.material_ids, "{what}: material ids");
    assert_eq!(a.materials, b.materials, "{what}: materials");
}

/// Counts the `v` and `f` lines of OBJ text (both models hold triangles only).
fn count_lines(text: &[u8]) -> (usize, usize) {
    let text = std::str::from_utf8(text).unwrap();
    let v = text.lines().filter(|l| l.starts_with("v ")).count();
    let f = text.lines().filter(|l| l.starts_with("f ")).count();
    (v, f)
}

#[test]
fn shipped_gz_models_equal_their_obj_text() {
    let dir = TestDir::new("shipped-models");
    // (file, vertices, triangles) as counted in the sources' OBJ text (scenes/bench/models/README.md).
    for (name, vertices, triangles) in [
        ("stanford-bunny.obj.gz", 35_947, 69_451),
        ("stanford-dragon.obj.gz", 435_545, 871_306),
    ] {
        let gz = repo().join("scenes/bench/models").join(name);
        let text = gunzip(&gz);
        assert_eq!(count_lines(&text), (vertices, triangles), "{name}");
        let plain = dir.write(name.trim_end_matches(".gz"), &text);
        let from_gz = TriMesh::load_obj(&gz).unwrap_or_else(|e| panic!("{e}"));
        let from_obj = TriMesh::load_obj(&plain).unwrap_or_else(|e| panic!("{e}"));
        // tobj keeps only the vertices faces use (the bunny's file has 1,113 unused ones).
        assert!(from_gz.positions.len() <= vertices, "{name}");
        assert_eq!(from_gz.triangles.len(), triangles, "{name}");
        assert_same_mesh(&from_gz, &from_obj, name);
    }
}

#[test]
fn gz_obj_with_mtl_in_two_members_equals_the_plain_obj() {
    let dir = TestDir::new("gz-mtl");
    let head: &[u8] = b"mtllib tri.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\n";
    let tail: &[u8] = b"usemtl red\nf 1 2 3\nusemtl blue\nf 2 4 3\n";
    dir.write(
        "tri.mtl",
        "newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\nKa 0.1 0.2 0.3\n",
    );
    let plain = dir.write("tri.obj", [head, tail].concat());
    let gz = dir.write("tri.obj.gz", gzip(&[head, tail]));
    let a = TriMesh::load_obj(&plain).unwrap();
    let b = TriMesh::load_obj(&gz).unwrap();
    assert_eq!(b.materials.len(), 2);
    assert_eq!(b.material_ids, vec![0, 1]);
    assert_eq!(b.materials[0].diffuse, glam::Vec3A::new(1.0, 0.0, 0.0));
    assert_same_mesh(&a, &b, "tri.obj.gz");
}

#[test]
fn bad_gz_is_an_input_error_naming_the_file() {
    let dir = TestDir::new("gz-bad");
    let obj: &[u8] = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let full = gzip(&[obj]);
    for (name, bytes, expect) in [
        ("plain.obj.gz", obj.to_vec(), "decompress"),
        ("cut.obj.gz", full[..full.len() - 6].to_vec(), "decompress"),
        ("empty.obj.gz", gzip(&[b""]), "no triangles"),
    ] {
        dir.write(name, &bytes);
        let scene = dir.write(
            &format!("{name}.toml"),
            format!(
                "[image]\nwidth = 8\nheight = 8\n[camera]\neye = [0, 0, 3]\nlook_at = [0, 0, 0]\nfov_y = 40\n[[light]]\nkind = \"directional\"\ndirection = [0, 0, -1]\n[[object]]\nkind = \"mesh\"\nfile = \"{name}\"\n"
            ),
        );
        let out = Command::new(env!("CARGO_BIN_EXE_phongrt"))
            .args(["render", scene.to_str().unwrap(), "-o"])
            .arg(dir.join(&format!("{name}.exr")))
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(
            stderr.contains(name) && stderr.contains(expect),
            "{name}: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        assert!(!dir.join(&format!("{name}.exr")).exists());
    }
}

/// The repository's tracked files under scenes/ (what a clone has), copied to a fresh folder, render
/// with `phongrt batch scenes/ -o out`: every scene, exit 0. Catches a scene that reads a file outside
/// scenes/ or one that is not committed.
#[test]
fn every_scene_renders_from_the_tracked_files_alone() {
    let listed = Command::new("git")
        .args(["ls-files", "-z", "scenes"])
        .current_dir(repo())
        .output();
    let files = match listed {
        Ok(o) if o.status.success() && !o.stdout.is_empty() => o.stdout,
        _ => {
            eprintln!("skipped: not a git checkout or no git; cannot tell which files a clone has");
            return;
        }
    };
    let dir = TestDir::new("clean-scenes");
    let mut scenes = Vec::new();
    for rel in files.split(|&b| b == 0).filter(|r| !r.is_empty()) {
        let rel = std::str::from_utf8(rel).unwrap();
        let to = dir.join(rel);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(repo().join(rel), &to).unwrap();
        if rel.ends_with(".toml") {
            scenes.push(rel.trim_start_matches("scenes/").replace(".toml", ".exr"));
        }
    }
    assert!(scenes.contains(&"bench/dragon-plane.exr".to_string()));
    let out = Command::new(env!("CARGO_BIN_EXE_phongrt"))
        .args(["batch", "scenes", "-o", "out"])
        .current_dir(&dir.path)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for exr in &scenes {
        let p = dir.join("out").join(exr);
        let (w, h) = {
            let f = phongrt::film::read_exr(&p).unwrap_or_else(|e| panic!("{e}"));
            (f.width, f.height)
        };
        assert!(w > 0 && h > 0, "{exr}");
    }
}
