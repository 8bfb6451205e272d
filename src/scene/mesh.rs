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
//!
//! ```toml
//! normals = "file"       # "file" (default): the file's normals, computed where it has none;
//!                        # "smooth": always computed; "flat": each face's own normal
//! crease_angle = 180     # degrees in [0, 180], for computed normals: a corner sums only the faces
//!                        # around its position within this angle of its own face (default 180: all)
//! ```
//!
//! With a crease angle below 180, a vertex whose faces meet at a sharper edge is split into one
//! vertex per distinct normal ([`TriMesh::apply_normals`]), as DCC tools' "auto smooth" does: a
//! hand-written cube with `crease_angle = 30` keeps its six face normals, a scanned model stays
//! smooth wherever its faces meet at less than the angle.

use glam::{DVec3, Vec3A};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::material::Material;
use crate::scene::texture::{Image, MaterialTextures, Sampler, Texture};
use crate::util::limits;

/// tobj's options: one index per vertex, points and lines dropped, polygons kept as written (and
/// triangulated by [`polygon_triangles`]). The vertices come out numbered as with tobj's own
/// triangulation (in order of first use).
const LOAD_OPTIONS: tobj::LoadOptions = tobj::LoadOptions {
    single_index: true,
    triangulate: false,
    ignore_points: true,
    ignore_lines: true,
};

/// Polygons up to this many vertices become a fan from their first vertex, as tobj triangulates;
/// larger ones are halved ([`polygon_triangles`]).
pub const FAN_MAX_VERTICES: usize = 16;

/// The triangles of tobj's faces: `indices` holds each face's vertices in turn, `arities` their
/// counts (empty: all triangles). A face of up to [`FAN_MAX_VERTICES`] vertices becomes the fan
/// `(v0, v_i, v_i+1)`, exactly as tobj's own triangulation makes it. A larger one is halved: the
/// triangle (first, middle, last) of its vertex chain, then each half the same way. For a convex
/// polygon both cover the same area with the winding of the polygon, but a fan of n vertices is n
/// long slivers that all overlap one another (which makes the BVH build quadratic: 100k vertices
/// took a minute), while halving gives log2(n) rows of triangles that shrink toward the outline.
pub fn polygon_triangles(indices: &[u32], arities: &[u32]) -> Vec<[u32; 3]> {
    if arities.is_empty() {
        return indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
    }
    let mut out = Vec::with_capacity(indices.len());
    let mut at = 0usize;
    for &n in arities {
        let n = n as usize;
        let Some(face) = indices.get(at..at + n) else {
            break;
        };
        at += n;
        if n < 3 {
            continue;
        }
        if n <= FAN_MAX_VERTICES {
            out.extend((1..n - 1).map(|i| [face[0], face[i], face[i + 1]]));
        } else {
            let mut chains = vec![(0usize, n - 1)];
            while let Some((i, j)) = chains.pop() {
                let m = (i + j) / 2;
                out.push([face[i], face[m], face[j]]);
                if m - i >= 2 {
                    chains.push((i, m));
                }
                if j - m >= 2 {
                    chains.push((m, j));
                }
            }
        }
    }
    out
}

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
    /// Per position: whether its normal came from the file (empty: every normal was given, as for
    /// generated meshes).
    pub file_normals: Vec<bool>,
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle: an index into `materials`, or `u32::MAX` for "no material from the file".
    pub material_ids: Vec<u32>,
    /// Materials from the OBJ's MTL file.
    pub materials: Vec<Material>,
    /// Texture coordinates, one per position (glTF's convention: v down), or none.
    pub texcoords: Vec<[f32; 2]>,
    /// Per material of `materials`, its textures; empty when none has any.
    pub textures: Vec<MaterialTextures>,
}

/// No material given by the file for this triangle.
pub const NO_MATERIAL: u32 = u32::MAX;

impl TriMesh {
    /// Loads an OBJ file (and its MTL, if any). Polygons are triangulated by [`polygon_triangles`].
    ///
    /// The text is streamed to tobj through an [`ObjScan`], which stops the parse when a signal
    /// arrives ([`Error::Interrupted`]), when a gzipped file expands past
    /// [`MAX_GUNZIPPED_OBJ_BYTES`], or when the memory the text read so far needs (by
    /// [`limits::obj_bytes`]: its bytes and the models its `o`, `g` and `usemtl` lines start)
    /// passes what the process can get ([`Error::Limit`]): the estimate is checked again as the real
    /// size becomes known, not only from the file's size up front.
    pub fn load_obj(path: &Path) -> Result<TriMesh> {
        use std::io::Read;
        let (file, len) = limits::open_regular(path, limits::Kind::Obj)?;
        let dir = path.parent().unwrap_or(Path::new("."));
        // A bad value inside an MTL file is an error; tobj's loader callback can only say "parse
        // error", so the message travels beside it.
        let mtl_error: std::cell::RefCell<Option<String>> = std::cell::RefCell::new(None);
        let load_mtl_beside = |mtl: &Path| load_mtl(&dir.join(mtl), &mtl_error);
        let stream: Box<dyn Read> = if is_gzip_name(path) {
            Box::new(flate2::read::MultiGzDecoder::new(std::io::BufReader::new(
                file,
            )))
        } else {
            Box::new(std::io::BufReader::new(file.take(len)))
        };
        let cap = if is_gzip_name(path) {
            MAX_GUNZIPPED_OBJ_BYTES
        } else {
            u64::MAX
        };
        let mut scan = ObjScan::new(stream, "usemtl", cap, limits::available_memory());
        let parsed = tobj::load_obj_buf(
            &mut std::io::BufReader::new(&mut scan),
            &LOAD_OPTIONS,
            |m| load_mtl_beside(m),
        );
        scan.check(path)?;
        let usemtl_names = scan.found;
        let (models, materials) =
            parsed.map_err(|e| Error::input(path, format!("cannot parse OBJ: {e}")))?;
        if let Some(m) = mtl_error.into_inner() {
            return Err(Error::input(path, m));
        }
        let mut textures = Vec::new();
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
                textures = mtl_textures(path, dir, &m)?;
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
        // Texture coordinates only where a material has a texture: `vt` per vertex, v flipped.
        let want_uv = !textures.is_empty();
        mesh.textures = textures;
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
            if want_uv {
                let has_uv = m.texcoords.len() == 2 * nverts;
                mesh.texcoords.extend((0..nverts).map(|i| match has_uv {
                    true => [
                        m.texcoords[2 * i] as f32,
                        (1.0 - m.texcoords[2 * i + 1]) as f32,
                    ],
                    false => [0.0; 2],
                }));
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
            for tri in polygon_triangles(&m.indices, &m.face_arities) {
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
        mesh.file_normals = given_normals.iter().map(Option::is_some).collect();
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
            file_normals: Vec::new(),
            texcoords: Vec::new(),
            textures: Vec::new(),
        }
    }

    /// Chooses the vertex normals by `mode` and `crease_deg` (see the module's header): normals the
    /// mode keeps stay as they are; the others become, per triangle corner, the area-weighted sum of
    /// the face normals around the corner's position that lie within `crease_deg` of the corner's
    /// own face (its own face normal under [`NormalsMode::Flat`]). A vertex whose corners get
    /// different normals is split, the first normal staying with the vertex. With `File` and 180°
    /// nothing changes (the loader's smooth normals are this rule at 180°, bit for bit).
    pub fn apply_normals(&mut self, mode: NormalsMode, crease_deg: f64) {
        let n = self.positions.len();
        let keep =
            |i: usize| mode == NormalsMode::File && self.file_normals.get(i).is_none_or(|&g| g);
        if (mode == NormalsMode::File && crease_deg >= 180.0) || (0..n).all(keep) {
            return;
        }
        let keep: Vec<bool> = (0..n).map(keep).collect();
        // Face normals (length = 2 × area) and the faces around each welded position, one entry
        // per corner, in triangle order (the order the smooth sum adds them in).
        let face: Vec<Vec3A> = self
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize]);
                (b - a).cross(c - a)
            })
            .collect();
        let key = |p: Vec3A| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
        let mut weld: HashMap<[u32; 3], usize> = HashMap::with_capacity(n);
        let slot: Vec<usize> = self
            .positions
            .iter()
            .map(|&p| {
                let next = weld.len();
                *weld.entry(key(p)).or_insert(next)
            })
            .collect();
        let mut around: Vec<Vec<u32>> = vec![Vec::new(); weld.len()];
        for (t, tri) in self.triangles.iter().enumerate() {
            for &i in tri {
                around[slot[i as usize]].push(t as u32);
            }
        }
        let cos_crease = crease_deg.to_radians().cos();
        let corner_normal = |t: usize, i: usize| -> Vec3A {
            let own = face[t].as_dvec3().try_normalize();
            if mode == NormalsMode::Flat
                && let Some(own) = own
            {
                return own.as_vec3a();
            }
            let mut sum = Vec3A::ZERO;
            let mut first = None;
            for &g in &around[slot[i]] {
                let ng = face[g as usize];
                let within = match (own, ng.as_dvec3().try_normalize()) {
                    (Some(a), Some(b)) => a.dot(b) >= cos_crease,
                    _ => true, // a degenerate face has no direction to crease at
                };
                if within {
                    sum += ng;
                    if first.is_none() {
                        first = ng.try_normalize();
                    }
                }
            }
            sum.try_normalize().or(first).unwrap_or(Vec3A::Y)
        };
        // New vertex per (vertex, normal): the first normal stays at the vertex's index.
        let mut assigned: Vec<Option<Vec3A>> = vec![None; n];
        let mut split: HashMap<(u32, [u32; 3]), u32> = HashMap::new();
        let mut triangles = std::mem::take(&mut self.triangles);
        for (t, tri) in triangles.iter_mut().enumerate() {
            for corner in tri.iter_mut() {
                let i = *corner as usize;
                if keep[i] {
                    continue;
                }
                let nc = corner_normal(t, i);
                match assigned[i] {
                    None => {
                        assigned[i] = Some(nc);
                        self.normals[i] = nc;
                    }
                    Some(a) if key(a) == key(nc) => {}
                    Some(_) => {
                        let next = self.positions.len() as u32;
                        let v = *split.entry((i as u32, key(nc))).or_insert(next);
                        if v == next {
                            self.positions.push(self.positions[i]);
                            self.exact.push(self.exact[i]);
                            self.normals.push(nc);
                            if !self.file_normals.is_empty() {
                                self.file_normals.push(false);
                            }
                            if !self.texcoords.is_empty() {
                                self.texcoords.push(self.texcoords[i]);
                            }
                        }
                        *corner = v;
                    }
                }
            }
        }
        self.triangles = triangles;
    }
}

/// `normals = "file" | "smooth" | "flat"`: where a mesh's vertex normals come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum NormalsMode {
    /// The file's normals; computed (with the crease angle) only where it has none.
    #[default]
    File,
    /// Always computed from the faces, with the crease angle.
    Smooth,
    /// Each face's own normal (a vertex is split per face).
    Flat,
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
    use std::io::Read;
    let (file, len) = limits::open_regular(obj_path, limits::Kind::Obj)?;
    let (stream, cap): (Box<dyn Read>, u64) = if is_gzip_name(obj_path) {
        (
            Box::new(flate2::read::MultiGzDecoder::new(std::io::BufReader::new(
                file,
            ))),
            MAX_GUNZIPPED_OBJ_BYTES,
        )
    } else {
        (Box::new(std::io::BufReader::new(file.take(len))), u64::MAX)
    };
    // Streamed: only the `mtllib` lines are kept, whatever the size of the text.
    let mut scan = ObjScan::new(stream, "mtllib", cap, None);
    let copied = std::io::copy(&mut scan, &mut std::io::sink());
    scan.check(obj_path)?;
    copied.map_err(|e| Error::input(obj_path, format!("cannot read OBJ: {e}")))?;
    let dir = obj_path.parent().unwrap_or(Path::new(""));
    let mut libraries = Vec::new();
    for rest in &scan.found {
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

/// Why an [`ObjScan`] stopped the stream.
#[derive(Debug)]
enum ScanStop {
    Signal,
    /// A gzipped text past its cap.
    TooLarge(u64),
    /// The memory the text read so far needs, and what the process can get.
    Memory(u64, limits::Available),
    /// The underlying read (or the decompression) failed.
    Read(String),
}

/// Passes an OBJ's text through (to tobj, or to nowhere) while noting what tobj does not say: the
/// rest of every line that starts with `keyword` (`usemtl`: the names tobj drops without a word when
/// it cannot find them; `mtllib`: the libraries), the bytes read and the tobj models the text starts
/// (each `o`, `g` and `usemtl` line may start one). It ends the stream early (an I/O error for the
/// reader, the reason kept for [`ObjScan::check`]) when a stop signal arrives, when more than `cap`
/// bytes come, or when [`limits::obj_bytes`] of what came passes `budget`.
struct ObjScan<R> {
    inner: R,
    keyword: &'static str,
    found: Vec<String>,
    /// The current line, while it may still be a `keyword` line (at most 4 KiB of it).
    line: Vec<u8>,
    collecting: bool,
    /// Bytes of the current line after its leading blanks, and its first such byte.
    column: usize,
    lead: u8,
    bytes: u64,
    models: u64,
    cap: u64,
    budget: Option<limits::Available>,
    stop: Option<ScanStop>,
}

impl<R: std::io::Read> ObjScan<R> {
    fn new(inner: R, keyword: &'static str, cap: u64, budget: Option<limits::Available>) -> Self {
        ObjScan {
            inner,
            keyword,
            found: Vec::new(),
            line: Vec::new(),
            collecting: true,
            column: 0,
            lead: 0,
            bytes: 0,
            models: 0,
            cap,
            budget,
            stop: None,
        }
    }

    fn end_line(&mut self) {
        let text = String::from_utf8_lossy(&self.line);
        if let Some(rest) = text.trim_start().strip_prefix(self.keyword)
            && rest.starts_with(char::is_whitespace)
        {
            if self.keyword == "usemtl" {
                self.models += 1;
                let name = rest.trim().to_string();
                if !name.is_empty() && !self.found.contains(&name) {
                    self.found.push(name);
                }
            } else {
                self.found.push(rest.to_string());
            }
        }
        self.line.clear();
        self.collecting = true;
        self.column = 0;
    }

    /// Counts `o NAME` and `g NAME` lines.
    fn note_model_line(&mut self, b: u8) {
        let blank = b == b' ' || b == b'\t';
        match self.column {
            0 if blank => return,
            0 => self.lead = b,
            1 if blank && (self.lead == b'o' || self.lead == b'g') => self.models += 1,
            _ => {}
        }
        self.column += 1;
    }

    /// The error for a stream this scan ended, naming `path`.
    fn check(&self, path: &Path) -> Result<()> {
        match &self.stop {
            None => Ok(()),
            Some(ScanStop::Signal) => Err(Error::Interrupted(
                "interrupted: nothing was written".into(),
            )),
            Some(ScanStop::TooLarge(cap)) => Err(Error::input(
                path,
                format!(
                    "gzipped OBJ expands to more than {} MiB; refusing to read it",
                    cap >> 20
                ),
            )),
            Some(ScanStop::Memory(need, have)) => Err(Error::Limit {
                file: path.to_path_buf(),
                msg: format!(
                    "the OBJ's first {} of text ({} models) need about {} of memory, more than the {} available ({}); stopped reading",
                    limits::human(self.bytes),
                    self.models,
                    limits::human(*need),
                    limits::human(have.bytes),
                    have.source
                ),
            }),
            Some(ScanStop::Read(e)) => Err(Error::input(
                path,
                if is_gzip_name(path) {
                    format!("cannot decompress gzipped OBJ: {e}")
                } else {
                    format!("cannot read OBJ: {e}")
                },
            )),
        }
    }
}

impl<R: std::io::Read> std::io::Read for ObjScan<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let stopped = |scan: &mut Self, why: ScanStop| {
            scan.stop.get_or_insert(why);
            Err(std::io::Error::other("stopped reading the OBJ"))
        };
        if self.stop.is_some() {
            return stopped(self, ScanStop::Signal);
        }
        if crate::util::interrupt::requested() {
            return stopped(self, ScanStop::Signal);
        }
        let n = match self.inner.read(buf) {
            Ok(n) => n,
            Err(e) => return stopped(self, ScanStop::Read(e.to_string())),
        };
        self.bytes += n as u64;
        if self.bytes > self.cap {
            return stopped(self, ScanStop::TooLarge(self.cap));
        }
        for &b in &buf[..n] {
            if b == b'\n' {
                self.end_line();
                continue;
            }
            self.note_model_line(b);
            if self.collecting {
                // Only lines that can still become "KEYWORD ..." are kept.
                let k = self.keyword.as_bytes();
                let keep = self.line.len() < 4096
                    && (self.line.len() >= k.len()
                        || k.get(self.line.len()) == Some(&b)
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
        if let Some(have) = &self.budget {
            let need = limits::obj_bytes(self.bytes, self.models);
            if need > have.bytes {
                let have = have.clone();
                return stopped(self, ScanStop::Memory(need, have));
            }
        }
        Ok(n)
    }
}

/// The MTL materials' `map_Kd` and `map_Ke` images (files relative to the OBJ's folder; no
/// options), sampled with REPEAT and LINEAR; empty when no material has one.
fn mtl_textures(
    obj: &Path,
    dir: &Path,
    materials: &[tobj::Material],
) -> Result<Vec<MaterialTextures>> {
    let mut images: HashMap<PathBuf, std::sync::Arc<Image>> = HashMap::new();
    let mut load =
        |m: &tobj::Material, key: &str, name: Option<&String>| -> Result<Option<Texture>> {
            let Some(name) = name.map(|n| n.trim()).filter(|n| !n.is_empty()) else {
                return Ok(None);
            };
            if name.starts_with('-') {
                return Err(Error::input(
                    obj,
                    format!(
                        "material '{}': {key} {name}: options of texture maps are not read",
                        m.name
                    ),
                ));
            }
            let file = dir.join(name);
            let image = match images.get(&file) {
                Some(i) => i.clone(),
                None => {
                    let i = std::sync::Arc::new(Image::load(&file).map_err(|e| match e {
                        Error::Input { file, msg } => Error::input(
                            file,
                            format!(
                                "{msg} ({key} of material '{}' of {})",
                                m.name,
                                obj.display()
                            ),
                        ),
                        other => other,
                    })?);
                    images.insert(file, i.clone());
                    i
                }
            };
            Ok(Some(Texture {
                image,
                sampler: Sampler::default(),
            }))
        };
    let mut out = Vec::with_capacity(materials.len());
    for m in materials {
        out.push(MaterialTextures {
            diffuse: load(m, "map_Kd", m.diffuse_texture.as_ref())?,
            emission: load(m, "map_Ke", m.unknown_param.get("map_Ke"))?,
        });
    }
    if out.iter().all(MaterialTextures::is_empty) {
        out.clear();
    }
    Ok(out)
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
        let read = |name: &str, len: usize| {
            let file = gzip_file(&dir, name, &vec![b'v'; len]);
            let mut scan =
                ObjScan::new(flate2::read::MultiGzDecoder::new(file), "mtllib", cap, None);
            let n = std::io::copy(&mut scan, &mut std::io::sink());
            (
                n.ok(),
                scan.check(Path::new("m.obj.gz")).map_err(|e| e.to_string()),
            )
        };
        assert_eq!(read("exact.gz", cap as usize), (Some(cap), Ok(())));
        let (n, err) = read("over.gz", cap as usize + 1);
        assert_eq!(n, None);
        let err = err.unwrap_err();
        assert!(err.contains("more than 3 MiB"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The scan counts the models tobj will make (`o`, `g`, `usemtl` lines, not `gx` or `og`) and
    /// stops the stream once their estimated memory passes the budget, with a Limit error.
    #[test]
    fn obj_scan_counts_models_and_keeps_to_its_budget() {
        let text = b"v 0 0 0\ng a\n  o b\ngx\nog c\nusemtl red\nf 1 1 1\n";
        let mut scan = ObjScan::new(&text[..], "usemtl", u64::MAX, None);
        std::io::copy(&mut scan, &mut std::io::sink()).unwrap();
        assert_eq!(
            (scan.models, scan.found.clone()),
            (3, vec!["red".to_string()])
        );
        let need = limits::obj_bytes(text.len() as u64, 3);
        let budget = |bytes| {
            Some(limits::Available {
                bytes,
                source: "test".into(),
            })
        };
        let mut ok = ObjScan::new(&text[..], "usemtl", u64::MAX, budget(need));
        assert!(std::io::copy(&mut ok, &mut std::io::sink()).is_ok());
        let mut over = ObjScan::new(&text[..], "usemtl", u64::MAX, budget(need - 1));
        assert!(std::io::copy(&mut over, &mut std::io::sink()).is_err());
        let err = over.check(Path::new("m.obj")).unwrap_err();
        assert!(matches!(err, Error::Limit { .. }), "{err}");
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
