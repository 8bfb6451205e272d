//! Triangle meshes: OBJ (+MTL) loading via tobj (its only user), vertex normals, and generated meshes.
//! The one place that reads OBJ files, also for others: [`mtl_paths`] lists the material libraries an
//! OBJ names (the batch hash covers them).
//!
//! ```toml
//! [[object]]
//! kind = "mesh"
//! file = "meshes/torus.obj"   # relative to the scene file; its MTL materials apply unless `material` is set
//! ```
//!
//! A file whose name ends in `.gz` (e.g. `models/stanford-dragon.obj.gz`) is gunzipped first; its MTL,
//! if any, is read uncompressed from beside it.
//!
//! Vertex normals: taken from the file where it has them; where it has none, or a normal is zero-length
//! or not finite, the vertex gets the area-weighted sum of the face normals around its *position* (so
//! vertices split by texture seams still share one smooth normal).

use glam::{DVec3, Vec3A};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::material::Material;

/// An indexed triangle mesh in object space.
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    /// The vertices rounded to f32 (for normals and the mesh's own checks).
    pub positions: Vec<Vec3A>,
    /// The same vertices as read (f64 from an OBJ file), which the scene transforms and moves to its
    /// render origin before rounding: a model in survey or CAD coordinates keeps its digits.
    pub exact: Vec<DVec3>,
    /// One unit normal per position.
    pub normals: Vec<Vec3A>,
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle: an index into `materials`, or `u32::MAX` for "no material from the file".
    pub material_ids: Vec<u32>,
    /// Materials from the OBJ's MTL file.
    pub materials: Vec<Material>,
}

/// No material given by the file for this triangle.
pub const NO_MATERIAL: u32 = u32::MAX;

impl TriMesh {
    /// Loads an OBJ file (and its MTL, if any). Polygons are fan-triangulated.
    pub fn load_obj(path: &Path) -> Result<TriMesh> {
        use std::io::Read;
        let (file, len) = crate::util::limits::open_regular(path, crate::util::limits::Kind::Obj)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        // A bad value inside an MTL file is an error; tobj's loader callback can only say "parse
        // error", so the message travels beside it.
        let mtl_error: std::cell::RefCell<Option<String>> = std::cell::RefCell::new(None);
        let load_mtl_beside = |mtl: &Path| load_mtl(&dir.join(mtl), &mtl_error);
        let (parsed, usemtl_names) = if is_gzip_name(path) {
            let text = gunzip_capped(file, MAX_GUNZIPPED_OBJ_BYTES)
                .map_err(|msg| Error::input(path, msg))?;
            let mut reader = UsemtlNames::new(text.as_slice());
            let parsed = tobj::load_obj_buf(
                &mut std::io::BufReader::new(&mut reader),
                &tobj::GPU_LOAD_OPTIONS,
                |m| load_mtl_beside(m),
            );
            (parsed, reader.names)
        } else {
            let mut reader = UsemtlNames::new(std::io::BufReader::new(file.take(len)));
            let parsed = tobj::load_obj_buf(
                &mut std::io::BufReader::new(&mut reader),
                &tobj::GPU_LOAD_OPTIONS,
                |m| load_mtl_beside(m),
            );
            (parsed, reader.names)
        };
        let (models, materials) =
            parsed.map_err(|e| Error::input(path, format!("cannot parse OBJ: {e}")))?;
        if let Some(m) = mtl_error.into_inner() {
            return Err(Error::input(path, m));
        }
        let materials = match materials {
            Ok(m) => {
                // A usemtl that names no material of the libraries: said once per name.
                for name in &usemtl_names {
                    if !m.iter().any(|mat| mat.name == *name) {
                        crate::util::ui::print_err(&format!(
                            "phongrt: warning: {}: usemtl '{name}': no material of that name in the material libraries; its faces get the default material",
                            path.display()
                        ));
                    }
                }
                m.iter().map(material_from_mtl).collect()
            }
            Err(e) => {
                crate::util::ui::print_err(&format!(
                    "phongrt: warning: {}: material library: {e}; using the default material",
                    path.display()
                ));
                Vec::new()
            }
        };
        let mut mesh = TriMesh {
            materials,
            ..TriMesh::default()
        };
        let mut given_normals: Vec<Option<Vec3A>> = Vec::new();
        for model in &models {
            let m = &model.mesh;
            if m.indices.is_empty() {
                continue; // points or lines only
            }
            let base = mesh.positions.len() as u32;
            let nverts = m.positions.len() / 3;
            for (i, p) in m.positions.chunks_exact(3).enumerate() {
                let exact = DVec3::new(p[0], p[1], p[2]);
                let v = exact.as_vec3a();
                if !v.is_finite() {
                    return Err(Error::input(
                        path,
                        format!("object '{}': vertex {} is not finite", model.name, i + 1),
                    ));
                }
                mesh.positions.push(v);
                mesh.exact.push(exact);
            }
            let has_normals = m.normals.len() == m.positions.len();
            for i in 0..nverts {
                given_normals.push(if has_normals {
                    DVec3::new(m.normals[3 * i], m.normals[3 * i + 1], m.normals[3 * i + 2])
                        .as_vec3a()
                        .try_normalize()
                } else {
                    None
                });
            }
            let material = match m.material_id {
                Some(id) if id < mesh.materials.len() => id as u32,
                _ => NO_MATERIAL,
            };
            for tri in m.indices.chunks_exact(3) {
                if tri.iter().any(|&i| i as usize >= nverts) {
                    return Err(Error::input(
                        path,
                        format!("object '{}': face index out of range", model.name),
                    ));
                }
                mesh.triangles
                    .push([base + tri[0], base + tri[1], base + tri[2]]);
                mesh.material_ids.push(material);
            }
        }
        if mesh.triangles.is_empty() {
            return Err(Error::input(path, "OBJ has no triangles"));
        }
        mesh.normals = if given_normals.iter().all(Option::is_some) {
            given_normals.into_iter().flatten().collect()
        } else {
            let smooth = area_weighted_normals(&mesh.positions, &mesh.triangles);
            given_normals
                .iter()
                .zip(smooth)
                .map(|(g, s)| g.unwrap_or(s))
                .collect()
        };
        Ok(mesh)
    }

    /// The mesh as OBJ text (positions, normals, faces), for shipping generated meshes.
    pub fn to_obj(&self, comment: &str) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        for line in comment.lines() {
            let _ = writeln!(s, "# {line}");
        }
        for p in &self.positions {
            let _ = writeln!(s, "v {} {} {}", p.x, p.y, p.z);
        }
        for n in &self.normals {
            let _ = writeln!(s, "vn {} {} {}", n.x, n.y, n.z);
        }
        for t in &self.triangles {
            let [a, b, c] = t.map(|i| i + 1);
            let _ = writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}");
        }
        s
    }

    /// A UV sphere of unit radius with `stacks` × `slices` segments, outward winding and exact unit normals.
    pub fn uv_sphere(stacks: u32, slices: u32) -> TriMesh {
        let stacks = stacks.max(2);
        let slices = slices.max(3);
        let mut positions = Vec::new();
        for i in 0..=stacks {
            let theta = std::f32::consts::PI * i as f32 / stacks as f32;
            for j in 0..=slices {
                let phi = std::f32::consts::TAU * j as f32 / slices as f32;
                let (st, ct) = theta.sin_cos();
                let (sp, cp) = phi.sin_cos();
                positions.push(Vec3A::new(st * cp, ct, -st * sp));
            }
        }
        let triangles = grid_triangles(stacks, slices, true);
        let normals = positions.iter().map(|p| p.normalize()).collect();
        Self::plain(positions, normals, triangles)
    }

    /// A torus around the y axis with radii `major` and `minor`.
    pub fn torus(major: f32, minor: f32, rings: u32, sides: u32) -> TriMesh {
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        for i in 0..=rings {
            let u = std::f32::consts::TAU * i as f32 / rings as f32;
            let (su, cu) = u.sin_cos();
            for j in 0..=sides {
                let v = std::f32::consts::TAU * j as f32 / sides as f32;
                let (sv, cv) = v.sin_cos();
                let n = Vec3A::new(cv * cu, sv, -cv * su);
                positions.push(Vec3A::new(major * cu, 0.0, -major * su) + n * minor);
                normals.push(n);
            }
        }
        Self::plain(positions, normals, grid_triangles(rings, sides, false))
    }

    /// An axis-aligned cube [-1, 1]³ with each face split into `n` × `n` quads, outward winding,
    /// and face normals (vertices are not shared between faces).
    pub fn subdivided_cube(n: u32) -> TriMesh {
        let n = n.max(1);
        let mut positions = Vec::new();
        let mut normals = Vec::new();
        let mut triangles = Vec::new();
        for axis in 0..3 {
            for sign in [-1.0f32, 1.0] {
                let mut normal = Vec3A::ZERO;
                normal[axis] = sign;
                let (ua, va) = ((axis + 1) % 3, (axis + 2) % 3);
                let base = positions.len() as u32;
                for i in 0..=n {
                    for j in 0..=n {
                        let mut p = normal;
                        p[ua] = -1.0 + 2.0 * i as f32 / n as f32;
                        p[va] = -1.0 + 2.0 * j as f32 / n as f32;
                        positions.push(p);
                        normals.push(normal);
                    }
                }
                for i in 0..n {
                    for j in 0..n {
                        let a = base + i * (n + 1) + j;
                        let b = a + n + 1;
                        // (ua × va) = axis direction; flip the winding on the negative face.
                        if sign > 0.0 {
                            triangles.push([a, b, b + 1]);
                            triangles.push([a, b + 1, a + 1]);
                        } else {
                            triangles.push([a, b + 1, b]);
                            triangles.push([a, a + 1, b + 1]);
                        }
                    }
                }
            }
        }
        Self::plain(positions, normals, triangles)
    }

    /// A mesh from positions, one unit normal per position, and triangles, with no materials.
    pub fn plain(positions: Vec<Vec3A>, normals: Vec<Vec3A>, triangles: Vec<[u32; 3]>) -> TriMesh {
        let material_ids = vec![NO_MATERIAL; triangles.len()];
        TriMesh {
            exact: positions.iter().map(|p| p.as_dvec3()).collect(),
            positions,
            normals,
            triangles,
            material_ids,
            materials: Vec::new(),
        }
    }
}

/// Two triangles per cell of a grid of `rows` × `cols` cells whose `(rows + 1)·(cols + 1)` vertices
/// are numbered row by row. With `poles`, the triangle that collapses to a point in the first row and
/// the one in the last row are left out (the poles of a sphere, where a whole row is one point).
fn grid_triangles(rows: u32, cols: u32, poles: bool) -> Vec<[u32; 3]> {
    let row = cols + 1;
    let mut triangles = Vec::new();
    for i in 0..rows {
        for j in 0..cols {
            let a = i * row + j;
            let b = a + row;
            if !(poles && i == 0) {
                triangles.push([a, b, a + 1]);
            }
            if !(poles && i == rows - 1) {
                triangles.push([a + 1, b, b + 1]);
            }
        }
    }
    triangles
}

/// Area-weighted vertex normals, summed over all vertices that share a position.
/// A vertex whose face normals cancel gets the normal of its first non-degenerate face, or +y if it has
/// none, so that every normal is a finite unit vector.
pub fn area_weighted_normals(positions: &[Vec3A], triangles: &[[u32; 3]]) -> Vec<Vec3A> {
    let key = |p: Vec3A| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
    let mut weld: HashMap<[u32; 3], usize> = HashMap::with_capacity(positions.len());
    let slot: Vec<usize> = positions
        .iter()
        .map(|&p| {
            let next = weld.len();
            *weld.entry(key(p)).or_insert(next)
        })
        .collect();
    let mut sum = vec![Vec3A::ZERO; weld.len()];
    let mut first = vec![None::<Vec3A>; weld.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| positions[i as usize]);
        let n = (b - a).cross(c - a); // length = 2 × area
        for &i in t {
            let s = slot[i as usize];
            sum[s] += n;
            if first[s].is_none() {
                first[s] = n.try_normalize();
            }
        }
    }
    slot.iter()
        .map(|&s| sum[s].try_normalize().or(first[s]).unwrap_or(Vec3A::Y))
        .collect()
}

/// A material library that an OBJ's `mtllib` line names: the name as written and the file beside the
/// OBJ it resolves to.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct MtlLibrary {
    pub name: String,
    pub path: PathBuf,
}

/// The material libraries named by the OBJ at `obj_path` that exist as files beside it, in the order
/// the file names them (a `.gz` OBJ is read decompressed, as the loader reads it). A name may contain
/// spaces, which tobj keeps, so both the whole rest of an `mtllib` line and each of its words count:
/// whichever the loader opens is listed. Errors: the OBJ itself cannot be read.
pub fn mtl_paths(obj_path: &Path) -> Result<Vec<MtlLibrary>> {
    let text = if is_gzip_name(obj_path) {
        let (file, _) =
            crate::util::limits::open_regular(obj_path, crate::util::limits::Kind::Obj)?;
        gunzip_capped(file, MAX_GUNZIPPED_OBJ_BYTES).map_err(|m| Error::input(obj_path, m))?
    } else {
        crate::util::limits::read_regular(obj_path, crate::util::limits::Kind::Obj)?
    };
    let dir = obj_path.parent().unwrap_or(Path::new(""));
    let mut libraries = Vec::new();
    for line in String::from_utf8_lossy(&text).lines() {
        let Some(rest) = line.trim_start().strip_prefix("mtllib") else {
            continue;
        };
        if !rest.starts_with(char::is_whitespace) {
            continue;
        }
        let mut names: Vec<&str> = vec![rest.trim()];
        names.extend(rest.split_whitespace());
        names.dedup();
        for name in names {
            let path = dir.join(name);
            if path.is_file() {
                libraries.push(MtlLibrary {
                    name: name.to_string(),
                    path,
                });
            }
        }
    }
    Ok(libraries)
}

/// The most bytes a gzipped OBJ may expand to. A corrupt or hostile `.obj.gz` of a few kilobytes can
/// claim gigabytes; 2 GiB of OBJ text is some 50 million triangles, far past the shipped dragon
/// (871k triangles, 34 MB of text).
pub const MAX_GUNZIPPED_OBJ_BYTES: u64 = 2 << 30;

/// Whether `path` names a gzip file by its extension (`.gz`, any case), e.g. `dragon.obj.gz`.
fn is_gzip_name(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// Decompresses a whole gzip stream (all members, as `gzip -d` does) into memory, refusing to go past
/// `cap` bytes. Errors are messages for [`Error::input`].
fn gunzip_capped(file: std::fs::File, cap: u64) -> std::result::Result<Vec<u8>, String> {
    use std::io::Read;
    let mut text = Vec::new();
    flate2::read::MultiGzDecoder::new(std::io::BufReader::new(file))
        .take(cap + 1)
        .read_to_end(&mut text)
        .map_err(|e| format!("cannot decompress gzipped OBJ: {e}"))?;
    if text.len() as u64 > cap {
        return Err(format!(
            "gzipped OBJ expands to more than {} MiB; refusing to read it",
            cap >> 20
        ));
    }
    Ok(text)
}

/// `tobj::load_mtl` (which `tobj::load_obj` uses) with guards found by tests/fuzz.rs and by hand: only
/// a regular file of capped size is read (`mtllib /dev/zero` would be one endless line), and every value
/// phongrt uses is checked first ([`check_mtl_line`]; tobj 4.0.5 panics on `Kd 1 2`, and takes `Kd nan`
/// or `Ns -5` without a word). A file that cannot be read (missing, not a regular file, too large) is
/// `OpenFileFailed`: a warning, and the default material. A wrong value is an error: its message,
/// naming the file, line and key, goes to `value_error`.
fn load_mtl(path: &Path, value_error: &std::cell::RefCell<Option<String>>) -> tobj::MTLLoadResult {
    let text = crate::util::limits::read_regular(path, crate::util::limits::Kind::Mtl)
        .map_err(|_| tobj::LoadError::OpenFileFailed)?;
    for (i, line) in text.split(|&b| b == b'\n').enumerate() {
        let line = String::from_utf8_lossy(line);
        if let Err(m) = check_mtl_line(&line) {
            value_error.borrow_mut().get_or_insert(format!(
                "material library {} line {}: {m}",
                path.display(),
                i + 1
            ));
            return Err(tobj::LoadError::MaterialParseError);
        }
    }
    tobj::load_mtl_buf(&mut text.as_slice())
}

/// One MTL line: a colour (`Ka`, `Kd`, `Ks`, `Ke`) needs three numbers, each finite and within f32's
/// range; `Ns` one such number ≥ 0. Other keys are not used by phongrt and pass unread.
fn check_mtl_line(line: &str) -> std::result::Result<(), String> {
    let mut words = line.split_whitespace();
    let Some(key) = words.next() else {
        return Ok(());
    };
    let count = match key {
        "Ka" | "Kd" | "Ks" | "Ke" => 3,
        "Ns" => 1,
        _ => return Ok(()),
    };
    let values: Vec<&str> = words.collect();
    if values.len() < count {
        return Err(format!(
            "{key} needs {count} number(s), got {}",
            values.len()
        ));
    }
    for v in &values[..count] {
        let x: f64 = v
            .parse()
            .map_err(|_| format!("{key}: '{v}' is not a number"))?;
        if !x.is_finite() || x.abs() > f32::MAX as f64 {
            return Err(format!("{key}: {v} is not a finite 32-bit number"));
        }
        if key == "Ns" && x < 0.0 {
            return Err(format!("Ns (shininess) must be ≥ 0, got {v}"));
        }
    }
    Ok(())
}

/// Passes an OBJ through to tobj while noting the names its `usemtl` lines ask for (tobj drops a name
/// it cannot find without a word).
struct UsemtlNames<R> {
    inner: R,
    names: Vec<String>,
    /// The current line, while it may still be a `usemtl` line (at most 4 KiB of it).
    line: Vec<u8>,
    collecting: bool,
}

impl<R: std::io::Read> UsemtlNames<R> {
    fn new(inner: R) -> Self {
        UsemtlNames {
            inner,
            names: Vec::new(),
            line: Vec::new(),
            collecting: true,
        }
    }

    fn end_line(&mut self) {
        let text = String::from_utf8_lossy(&self.line);
        if let Some(rest) = text.trim_start().strip_prefix("usemtl")
            && rest.starts_with(char::is_whitespace)
        {
            let name = rest.trim().to_string();
            if !name.is_empty() && !self.names.contains(&name) {
                self.names.push(name);
            }
        }
        self.line.clear();
        self.collecting = true;
    }
}

impl<R: std::io::Read> std::io::Read for UsemtlNames<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        for &b in &buf[..n] {
            if b == b'\n' {
                self.end_line();
            } else if self.collecting {
                // Only lines that can still become "usemtl ..." are kept.
                let keep = self.line.len() < 4096
                    && (self.line.len() >= 6
                        || b"usemtl".get(self.line.len()) == Some(&b)
                        || (self.line.is_empty() && b.is_ascii_whitespace()));
                if keep {
                    if !(self.line.is_empty() && b.is_ascii_whitespace()) {
                        self.line.push(b);
                    }
                } else {
                    self.collecting = false;
                    self.line.clear();
                }
            }
        }
        if n == 0 && !self.line.is_empty() {
            self.end_line();
        }
        Ok(n)
    }
}

fn material_from_mtl(m: &tobj::Material) -> Material {
    // Every value was checked in `check_mtl_line`.
    let d = Material::default();
    // tobj reads f64 (for the vertices); colours and shininess are f32 in the equation.
    let c = |v: Option<[f64; 3]>, def: Vec3A| v.map(|v| DVec3::from(v).as_vec3a()).unwrap_or(def);
    Material {
        emission: c(m.emissive, d.emission),
        ambient: c(m.ambient, d.ambient),
        diffuse: c(m.diffuse, d.diffuse),
        specular: c(m.specular, d.specular),
        shininess: m.shininess.map_or(d.shininess, |x| x as f32),
        specular_weight: d.specular_weight,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn gzip_file(dir: &Path, name: &str, bytes: &[u8]) -> std::fs::File {
        let p = dir.join(name);
        let mut gz =
            flate2::write::GzEncoder::new(std::fs::File::create(&p).unwrap(), Default::default());
        gz.write_all(bytes).unwrap();
        gz.finish().unwrap();
        std::fs::File::open(&p).unwrap()
    }

    /// The cap is inclusive: a stream of exactly `cap` bytes is read whole, one byte more is refused
    /// with a message giving the cap.
    #[test]
    fn gunzip_stops_at_the_cap() {
        let dir = std::env::temp_dir().join(format!("phongrt-gunzip-cap-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let cap = 3u64 << 20;
        let exact = vec![b'v'; cap as usize];
        let text = gunzip_capped(gzip_file(&dir, "exact.gz", &exact), cap).unwrap();
        assert_eq!(text.len() as u64, cap);
        let over = vec![b'v'; cap as usize + 1];
        let err = gunzip_capped(gzip_file(&dir, "over.gz", &over), cap).unwrap_err();
        assert!(err.contains("more than 3 MiB"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `mtl_paths` lists the libraries that exist beside the OBJ, in file order, a name with a space
    /// both whole and by word, and reads a gzipped OBJ decompressed; a missing OBJ is an error.
    #[test]
    fn mtl_paths_lists_existing_libraries() {
        let dir = std::env::temp_dir().join(format!("phongrt-mtl-paths-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        for name in ["a.mtl", "b c.mtl", "c.mtl"] {
            std::fs::write(dir.join(name), "newmtl m\nKd 1 0 0\n").unwrap();
        }
        let obj =
            "v 0 0 0\nmtllib a.mtl\n  mtllib   b c.mtl \nmtllibx a.mtl\nmtllib gone.mtl\nf 1 1 1\n";
        std::fs::write(dir.join("m.obj"), obj).unwrap();
        let names = |libs: Vec<MtlLibrary>| -> Vec<(String, PathBuf)> {
            libs.into_iter().map(|l| (l.name, l.path)).collect()
        };
        let want: Vec<(String, PathBuf)> = ["a.mtl", "b c.mtl", "c.mtl"]
            .iter()
            .map(|n| (n.to_string(), dir.join(n)))
            .collect();
        assert_eq!(names(mtl_paths(&dir.join("m.obj")).unwrap()), want);
        drop(gzip_file(&dir, "m.obj.gz", obj.as_bytes()));
        assert_eq!(names(mtl_paths(&dir.join("m.obj.gz")).unwrap()), want);
        assert!(mtl_paths(&dir.join("absent.obj")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
