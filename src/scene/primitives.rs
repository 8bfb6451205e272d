//! The compiled scene's primitives in render coordinates — triangles (with their shading data and
//! mesh vertices), spheres and planes — and how they are collected and built into two CWBVHs
//! ([`crate::accel`]); planes are tested one by one.
//!
//! The triangles and spheres are stored in BVH order, so the traversal callback indexes them
//! directly; this order is the index of [`crate::geometry::Prim`] and never needs translating.

use glam::{DVec3, Mat3A, Vec3A};
use std::collections::HashSet;
use std::time::Duration;

use crate::accel::{Boxes, Kernel, Triangles};
use crate::geometry;
use crate::scene::mesh::TriMesh;

/// What the shader needs of a triangle besides its vertices.
#[derive(Clone, Copy, Debug)]
pub(crate) struct TriInfo {
    /// Indices into [`Primitives::positions`] and [`Primitives::normals`].
    pub(crate) vertices: [u32; 3],
    pub(crate) object: u32,
    pub(crate) material: u32,
    /// The winding normal (v1−v0)×(v2−v0) points away from the vertex normals' side.
    pub(crate) flipped: bool,
    /// The triangle's index within its mesh (the mesh's triangles in file order, polygons
    /// fan-triangulated), for the `primitive` layer.
    pub(crate) in_mesh: u32,
}

#[derive(Clone, Copy, Debug)]
pub(crate) struct Sphere {
    pub(crate) center: Vec3A,
    pub(crate) radius: f32,
    pub(crate) object: u32,
    pub(crate) material: u32,
    /// Centre and radius in f64 (render coordinates), for hit points and normals.
    pub(crate) center64: DVec3,
    pub(crate) radius64: f64,
}

#[derive(Clone, Copy, Debug)]
pub(crate) struct Plane {
    pub(crate) point: Vec3A,
    pub(crate) normal: Vec3A,
    pub(crate) object: u32,
    pub(crate) material: u32,
    /// Point and unit normal in f64 (render coordinates), for hit points.
    pub(crate) point64: DVec3,
    pub(crate) normal64: DVec3,
}

/// The primitives and their BVHs, in render coordinates; triangles and spheres in BVH order.
pub(crate) struct Primitives {
    pub(crate) tri_info: Vec<TriInfo>,
    /// Per triangle: the unit winding normal (v1−v0)×(v2−v0).
    pub(crate) tri_winding: Vec<Vec3A>,
    /// Mesh vertices and their unit normals (indices as in [`TriInfo::vertices`]).
    pub(crate) positions: Vec<Vec3A>,
    pub(crate) normals: Vec<Vec3A>,
    pub(crate) tri_bvh: Option<Triangles>,
    pub(crate) spheres: Vec<Sphere>,
    pub(crate) sphere_bvh: Option<Boxes>,
    pub(crate) planes: Vec<Plane>,
    /// Per triangle (BVH order), its corners' texture coordinates; empty unless an object has a
    /// textured material (then zero for the others).
    pub(crate) tri_uv: Vec<[[f32; 2]; 3]>,
}

impl Sphere {
    /// The unit normal where the f64 ray `o + t·d` meets the f64 sphere, at the root nearest
    /// `t_hint` (the f32 test's distance); `None` where that point is the centre.
    #[inline]
    pub(crate) fn normal64_at(&self, o: DVec3, d: DVec3, t_hint: f64) -> Option<DVec3> {
        let t = sphere_t64(o, d, self.center64, self.radius64, t_hint);
        (o + d * t - self.center64).try_normalize()
    }

    /// The point of the f64 sphere with unit normal `n64`.
    #[inline]
    pub(crate) fn point64(&self, n64: DVec3) -> DVec3 {
        self.center64 + n64 * self.radius64
    }

    /// The rounding bound of a point of this sphere computed in f64 ([`geometry::rounding_error`]):
    /// the point's own f32 rounding, not the sphere's size (shadow rays meet spheres in f64, and
    /// their own sphere only at its far side).
    #[inline]
    pub(crate) fn rounding_error(&self, p64: DVec3) -> Vec3A {
        geometry::rounding_error(p64, self.center64.abs().max_element() + self.radius64)
    }
}

impl Plane {
    /// Where the f64 ray `o + t·d` meets the f64 plane; `None` for a ray parallel to it.
    #[inline]
    pub(crate) fn t64(&self, o: DVec3, d: DVec3) -> Option<f64> {
        let den = self.normal64.dot(d);
        (den != 0.0).then(|| self.normal64.dot(self.point64 - o) / den)
    }

    /// The rounding bound of a point of this plane computed in f64 ([`geometry::rounding_error`]):
    /// the point's own f32 rounding (shadow rays meet planes in f64, never their own).
    #[inline]
    pub(crate) fn rounding_error(&self, p64: DVec3) -> Vec3A {
        geometry::rounding_error(
            p64,
            p64.abs().max_element() + self.point64.abs().max_element(),
        )
    }

    /// `q` projected onto the f64 plane.
    #[inline]
    pub(crate) fn project64(&self, q: DVec3) -> DVec3 {
        q - self.normal64 * self.normal64.dot(q - self.point64)
    }
}

impl Primitives {
    /// Runs every BVH query on `kernel`; see [`crate::scene::Scene::set_kernel`].
    /// The kernel the queries run on (the process's where the scene has no BVH).
    pub(crate) fn kernel(&self) -> Kernel {
        let tri = self.tri_bvh.as_ref().map(Triangles::kernel);
        let sphere = self.sphere_bvh.as_ref().map(Boxes::kernel);
        tri.or(sphere).unwrap_or_else(Kernel::current)
    }

    pub(crate) fn set_kernel(&mut self, kernel: Kernel) {
        if let Some(b) = &mut self.tri_bvh {
            b.set_kernel(kernel);
        }
        if let Some(b) = &mut self.sphere_bvh {
            b.set_kernel(kernel);
        }
    }
}

/// Collects the primitives in render coordinates, then builds the BVHs.
#[derive(Default)]
pub(crate) struct Builder {
    tris: Vec<[Vec3A; 3]>,
    tri_info: Vec<TriInfo>,
    positions: Vec<Vec3A>,
    normals: Vec<Vec3A>,
    seen: HashSet<[[u32; 3]; 3]>,
    spheres: Vec<Sphere>,
    planes: Vec<Plane>,
    tri_uv: Vec<[[f32; 2]; 3]>,
}

impl Builder {
    /// Adds a sphere (centre and radius in render coordinates, f64), rounded to f32 for the BVH.
    pub(crate) fn add_sphere(&mut self, center: DVec3, radius: f64, object: u32, material: u32) {
        self.spheres.push(Sphere {
            center: center.as_vec3a(),
            radius: radius as f32,
            object,
            material,
            center64: center,
            radius64: radius,
        });
    }

    /// Adds a plane (a point in render coordinates and the unit normal, f64), rounded to f32.
    pub(crate) fn add_plane(&mut self, point: DVec3, normal: DVec3, object: u32, material: u32) {
        self.planes.push(Plane {
            point: point.as_vec3a(),
            normal: normal.as_vec3a(),
            object,
            material,
            point64: point,
            normal64: normal,
        });
    }

    /// Adds `mesh` with its vertices already in render coordinates (`world`, one per position);
    /// with `textured`, its texture coordinates go to the triangles' side table.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn add_mesh(
        &mut self,
        mesh: &TriMesh,
        world: &[Vec3A],
        normal_matrix: Mat3A,
        object: u32,
        material: impl Fn(u32) -> u32,
        textured: bool,
        stats: &mut SceneStats,
    ) {
        let uvs =
            (textured && mesh.texcoords.len() == mesh.positions.len()).then_some(&mesh.texcoords);
        if uvs.is_some() && self.tri_uv.len() < self.tri_info.len() {
            self.tri_uv.resize(self.tri_info.len(), [[0.0; 2]; 3]);
        }
        self.seen.reserve(mesh.triangles.len());
        let base = self.normals.len() as u32;
        self.normals.extend(
            mesh.normals
                .iter()
                .map(|&n| (normal_matrix * n).try_normalize().unwrap_or(Vec3A::Y)),
        );
        self.positions.extend_from_slice(world);
        for (in_mesh, (t, &mat)) in mesh.triangles.iter().zip(&mesh.material_ids).enumerate() {
            let [v0, v1, v2] = t.map(|i| world[i as usize]);
            // Zero-area triangles can never be hit; leave them out of the BVH.
            let n = (v1 - v0).cross(v2 - v0);
            if !(n.length_squared() > 0.0) || !n.is_finite() {
                stats.degenerate_skipped += 1;
                continue;
            }
            // Exact duplicates add nothing and make PLOC build a chain (quadratic time).
            let mut key = [v0, v1, v2].map(|v| [v.x.to_bits(), v.y.to_bits(), v.z.to_bits()]);
            key.sort_unstable();
            if !self.seen.insert(key) {
                stats.duplicates_skipped += 1;
                continue;
            }
            self.tris.push([v0, v1, v2]);
            let vn = t.map(|i| self.normals[(base + i) as usize]);
            self.tri_info.push(TriInfo {
                vertices: t.map(|i| base + i),
                object,
                material: material(mat),
                flipped: n.dot(vn[0] + vn[1] + vn[2]) < 0.0,
                in_mesh: in_mesh as u32,
            });
            match uvs {
                Some(uv) => self.tri_uv.push(t.map(|i| uv[i as usize])),
                None if !self.tri_uv.is_empty() => self.tri_uv.push([[0.0; 2]; 3]),
                None => {}
            }
        }
    }

    /// The BVHs, with the triangles and spheres stored in BVH order; counts into `stats`.
    pub(crate) fn build(self, stats: &mut SceneStats) -> Primitives {
        // Peak memory: the dedupe set is done with before the BVH build, and the triangles move
        // into obvhs's input in place and back out in BVH order, so at most one copy of them is
        // alive next to the builder's own buffers.
        let Builder {
            tris: unordered,
            tri_info: unordered_info,
            positions,
            normals,
            seen,
            spheres: unordered_spheres,
            planes,
            tri_uv: mut unordered_uv,
        } = self;
        if !unordered_uv.is_empty() {
            unordered_uv.resize(unordered_info.len(), [[0.0; 2]; 3]);
        }
        drop(seen);
        let (tri_info, tri_uv, tri_bvh) = if unordered.is_empty() {
            (Vec::new(), Vec::new(), None::<Triangles>)
        } else {
            let (bvh, order) = Triangles::build(unordered);
            let info = order.iter().map(|&i| unordered_info[i as usize]).collect();
            let uv = match unordered_uv.is_empty() {
                true => Vec::new(),
                false => order.iter().map(|&i| unordered_uv[i as usize]).collect(),
            };
            (info, uv, Some(bvh))
        };
        let (spheres, sphere_bvh) = if unordered_spheres.is_empty() {
            (Vec::new(), None)
        } else {
            let boxes: Vec<(Vec3A, Vec3A)> = unordered_spheres
                .iter()
                .map(|s| (s.center - s.radius, s.center + s.radius))
                .collect();
            let (bvh, order) = Boxes::build(&boxes);
            (
                order
                    .iter()
                    .map(|&i| unordered_spheres[i as usize])
                    .collect(),
                Some(bvh),
            )
        };
        stats.triangles = tri_bvh.as_ref().map_or(0, Triangles::len);
        // The unit winding normal (v1−v0)×(v2−v0) per triangle, computed once here instead of at
        // every hit.
        let tri_winding = (0..stats.triangles)
            .map(|i| {
                let [v0, v1, v2] = tri_bvh.as_ref().map_or([Vec3A::ZERO; 3], |t| t.vertices(i));
                (v1 - v0).cross(v2 - v0).normalize()
            })
            .collect();
        stats.spheres = unordered_spheres.len();
        stats.planes = planes.len();
        Primitives {
            tri_info,
            tri_winding,
            positions,
            normals,
            tri_bvh,
            spheres,
            sphere_bvh,
            planes,
            tri_uv,
        }
    }
}

/// The root of `|o + t·d − c|² = r²` (unit `d`, f64) nearest to `t_hint` (the f32 test's distance).
#[inline]
fn sphere_t64(o: DVec3, d: DVec3, c: DVec3, r: f64, t_hint: f64) -> f64 {
    let f = o - c;
    let b = -f.dot(d);
    let closest = f + d * b;
    let disc = r * r - closest.length_squared();
    if !(disc >= 0.0) {
        return t_hint;
    }
    let q = b + disc.sqrt().copysign(b);
    if q == 0.0 {
        return t_hint;
    }
    let (t0, t1) = ((f.length_squared() - r * r) / q, q);
    if (t0 - t_hint).abs() < (t1 - t_hint).abs() {
        t0
    } else {
        t1
    }
}

/// What compiling found and how long it took.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SceneStats {
    pub triangles: usize,
    pub degenerate_skipped: usize,
    pub duplicates_skipped: usize,
    pub spheres: usize,
    pub planes: usize,
    pub load_time: Duration,
    pub build_time: Duration,
}
