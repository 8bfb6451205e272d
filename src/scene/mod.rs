//! The compiled render scene: immutable once compiled (by `scene_compile.rs`, [`Scene::compile`]),
//! `Send + Sync`; its BVHs live in [`crate::accel`]. Every position in it is in render coordinates
//! ([`Scene::origin`]).
//!
//! Two query verbs, as in Embree, each for one ray or a slice of rays: closest hit
//! ([`Scene::intersect`], [`Scene::intersect_all`]) and occluded ([`Scene::occluder_ignoring_exits`],
//! [`Scene::occluders`]; bounded, early exit, and they say which object blocked). A hit becomes a
//! shading point through [`Scene::surface`]; primary rays come from [`Scene::primary_ray`]
//! (`primary.rs`).
//!
//! The BVH's index space never leaves this module and `primitives.rs`: triangles (and their shading
//! data) are stored in BVH order, so the traversal callback indexes them directly, and a
//! [`Prim::Triangle`] index is that order.
//!
//! The fields are readable inside the crate; outside it, through the accessors. Only
//! `scene_compile.rs` writes them, apart from the two switches [`Scene::set_kernel`] and
//! [`Scene::set_terminator_fix`].

pub mod compile;
pub mod gltf_mesh;
pub mod lint;
pub mod mesh;
mod primary;
mod primitives;

use glam::{DVec3, Vec3A};

/// The rows the scene's row queries answer in and read from ([`Scene::triangle_rows`]; the lean
/// path's shadow rays).
pub use crate::accel::{HitRows, RayBlock};
use crate::accel::{Kernel, PacketScratch, Triangles};
use crate::aov::Aov;
use crate::camera::Camera;
use crate::fog::Fog;
pub use crate::geometry::ShadowQuery;
use crate::geometry::{self, Hit, Prim, Ray, SurfacePoint, gamma};
use crate::lights::Light;
use crate::lights::Lighting;
use crate::material::{Material, ShadingMode};
use crate::scene::primitives::Primitives;

/// Buffers reused by [`Scene::intersect_all`] and [`Scene::occluders`].
#[derive(Default)]
pub struct OccluderScratch {
    packets: PacketScratch,
    /// The triangles' hits of [`Scene::intersect_rows`].
    rows: HitRows,
    /// Queries left for the triangle packets.
    todo: Vec<u32>,
}

/// A triangle hit as a scene hit.
fn triangle_hit(h: crate::accel::TriHit) -> Hit {
    Hit {
        t: h.t,
        prim: Prim::Triangle {
            index: h.index,
            b: h.b,
        },
    }
}

/// A primary ray starts nearer the scene where the first thing it can meet is more than this many
/// bounds-sizes away (then the eye's rounding, not the scene's, would dominate the ray's).
pub(crate) const FAR_EYE: f64 = 8.0;

/// Image settings from `[image]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageSettings {
    pub width: u32,
    pub height: u32,
    pub samples: u32,
    pub background: Vec3A,
    pub output: Option<std::path::PathBuf>,
    /// The default shading method for meshes.
    pub shading: ShadingMode,
    /// Extra layers from `[image] aovs`.
    pub aovs: Vec<Aov>,
}

/// A triangle's corners (world space) with their vertex indices and normals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TriangleData {
    pub positions: [Vec3A; 3],
    pub vertices: [u32; 3],
    pub normals: [Vec3A; 3],
    /// The unit face normal, turned to the side of the vertex normals.
    pub n_face: Vec3A,
    pub object: u32,
    pub material: u32,
}

pub use crate::scene::primitives::SceneStats;

/// A point on a triangle before its normals are normalised ([`Scene::triangle_point`]).
#[derive(Clone, Copy, Debug)]
pub(crate) struct TrianglePoint {
    pub(crate) p: Vec3A,
    pub(crate) p_error: Vec3A,
    /// The vertex normals interpolated, not yet normalised.
    pub(crate) n_sum: Vec3A,
    /// The unit winding normal (v1−v0)×(v2−v0).
    pub(crate) n_face: Vec3A,
    pub(crate) object: u32,
    pub(crate) material: u32,
}

/// What a scene's primitives and BVHs are built from (`compile.rs`, [`Scene::recompile`]): the
/// objects as described, the names of the file's materials in order (objects name them; meshes' MTL
/// materials are numbered after them), and the folder that mesh paths are relative to.
#[derive(Debug, PartialEq)]
pub(crate) struct GeometryKey {
    pub(crate) objects: Vec<crate::description::ObjectDesc>,
    pub(crate) material_names: Vec<String>,
    pub(crate) folder: Option<std::path::PathBuf>,
}

/// The part of a compiled scene that [`Scene::recompile`] takes over besides the primitives: what
/// they were built from, and the meshes' MTL materials (appended after the file's materials).
#[derive(Debug)]
pub(crate) struct Geometry {
    pub(crate) key: GeometryKey,
    pub(crate) mesh_materials: Vec<Material>,
}

/// The compiled scene.
pub struct Scene {
    pub(crate) image: ImageSettings,
    pub(crate) camera: Camera,
    pub(crate) lighting: Lighting,
    pub(crate) lights: Vec<Light>,
    /// Index 0 is OpenGL's default material.
    pub(crate) materials: Vec<Material>,
    /// How many `[[object]]` tables the file has (object ids are their indices).
    pub(crate) object_count: usize,
    pub(crate) stats: SceneStats,
    /// Shading method per object (always phong for spheres and planes).
    pub(crate) object_shading: Vec<ShadingMode>,
    pub(crate) fog: Option<Fog>,
    /// See [`Scene::set_terminator_fix`].
    pub(crate) terminator_fix: bool,
    /// The render origin: world coordinates = render coordinates + `origin`.
    pub(crate) origin: DVec3,
    /// Bounds of the spheres and mesh vertices in render coordinates (f64), where a far camera's
    /// primary rays start ([`Scene::primary_ray`]).
    pub(crate) finite_bounds: Option<(DVec3, DVec3)>,
    /// Whether primary rays may need moving: the eye is farther than [`FAR_EYE`] bounds-sizes from
    /// the bounds (always checked per ray for orthographic cameras).
    pub(crate) far_eye: bool,
    /// Shared with the scenes [`Scene::recompile`] makes from this one.
    pub(crate) prims: std::sync::Arc<Primitives>,
    /// What the primitives were built from (`scene_compile.rs`).
    pub(crate) geometry: std::sync::Arc<Geometry>,
    /// Header attributes about the scene's source (a glTF file's name, hash and camera).
    pub(crate) provenance: Vec<(String, String)>,
}

// Reading the compiled scene from outside the crate (tests, benches, tools).
impl Scene {
    pub fn provenance(&self) -> &[(String, String)] {
        &self.provenance
    }

    pub fn image(&self) -> &ImageSettings {
        &self.image
    }

    /// The camera, in render coordinates.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    pub fn lighting(&self) -> &Lighting {
        &self.lighting
    }

    /// The lights, in render coordinates, in file order.
    pub fn lights(&self) -> &[Light] {
        &self.lights
    }

    /// Index 0 is OpenGL's default material; then the file's, then meshes' MTL materials.
    pub fn materials(&self) -> &[Material] {
        &self.materials
    }

    /// How many `[[object]]` tables the file has.
    pub fn object_count(&self) -> usize {
        self.object_count
    }

    /// Shading method per object (always Phong for spheres and planes).
    pub fn object_shading(&self) -> &[ShadingMode] {
        &self.object_shading
    }

    pub fn fog(&self) -> Option<&Fog> {
        self.fog.as_ref()
    }

    pub fn stats(&self) -> &SceneStats {
        &self.stats
    }

    /// The render origin: world coordinates = render coordinates + `origin()`. Every position inside
    /// the compiled scene (camera, lights, primitives, hit points) is in render coordinates.
    pub fn origin(&self) -> DVec3 {
        self.origin
    }

    /// Whether `other` shares this scene's primitives and BVHs ([`Scene::recompile`]).
    pub fn shares_bvh(&self, other: &Scene) -> bool {
        std::sync::Arc::ptr_eq(&self.prims, &other.prims)
    }

    /// Whether shadow rays of smooth meshes' terminator band are spawned past their own facet.
    pub fn terminator_fix(&self) -> bool {
        self.terminator_fix
    }

    /// Test switch: `false` spawns shadow rays the naive way in the terminator band of smooth meshes
    /// (see `shadows::shadow_query`), to show what the fix does. A setter rather than a scene key
    /// because no scene should render the artefact; it changes nothing that was compiled.
    pub fn set_terminator_fix(&mut self, on: bool) {
        self.terminator_fix = on;
    }
}

impl Scene {
    /// Whether every primitive is a triangle (no spheres, no planes): then every hit is a triangle's
    /// and no surface point needs refining from the f64 ray.
    pub(crate) fn triangles_only(&self) -> bool {
        self.prims.spheres.is_empty() && self.prims.planes.is_empty()
    }

    /// Triangles in the BVH (after skipping degenerate and duplicate ones).
    pub fn triangle_count(&self) -> usize {
        self.prims.tri_bvh.as_ref().map_or(0, Triangles::len)
    }

    /// Runs every ray query on `kernel` (which this CPU must support); by default the process's
    /// [`Kernel::current`]. Every kernel gives the same answers. A test switch, for a scene of its
    /// own: it panics on one whose BVHs are shared with a scene from [`Scene::recompile`].
    pub fn set_kernel(&mut self, kernel: Kernel) {
        std::sync::Arc::get_mut(&mut self.prims)
            .expect("set_kernel on a scene whose BVHs are shared with a recompiled scene")
            .set_kernel(kernel);
    }

    /// The kernel the ray queries run on ([`Scene::set_kernel`]).
    pub fn kernel(&self) -> Kernel {
        self.prims.kernel()
    }

    /// The corners of triangle `index` (BVH order).
    #[inline]
    fn tri(&self, index: u32) -> [Vec3A; 3] {
        self.prims
            .tri_bvh
            .as_ref()
            .expect("a triangle index implies a triangle BVH")
            .vertices(index as usize)
    }

    /// Triangle `index` (BVH order, as in [`Prim::Triangle`]): its corners and what they carry.
    pub fn triangle(&self, index: u32) -> TriangleData {
        let [v0, v1, v2] = self.tri(index);
        let info = &self.prims.tri_info[index as usize];
        let winding = self.prims.tri_winding[index as usize];
        TriangleData {
            positions: [v0, v1, v2],
            vertices: info.vertices,
            normals: info.vertices.map(|i| self.prims.normals[i as usize]),
            n_face: if info.flipped { -winding } else { winding },
            object: info.object,
            material: info.material,
        }
    }

    /// What the `primitive` layer says of a hit: a triangle's index within its mesh, −1 for spheres
    /// and planes.
    #[inline]
    pub fn primitive_in_mesh(&self, prim: &Prim) -> i32 {
        match *prim {
            Prim::Triangle { index, .. } => self.prims.tri_info[index as usize].in_mesh as i32,
            _ => -1,
        }
    }

    /// World position and unit normal of mesh vertex `i` (indices as in [`TriangleData::vertices`]).
    pub fn vertex(&self, i: u32) -> (Vec3A, Vec3A) {
        (
            self.prims.positions[i as usize],
            self.prims.normals[i as usize],
        )
    }

    /// [`Scene::intersect`] with `t_max = ∞` for each of `rays`, hits in `out` (cleared first, one
    /// per ray, in order): the same hit for each. The triangles are traced in packets
    /// ([`Triangles::closest_all`]).
    pub fn intersect_all(
        &self,
        rays: &[Ray],
        out: &mut Vec<Option<Hit>>,
        scratch: &mut OccluderScratch,
    ) {
        out.clear();
        out.resize(rays.len(), None);
        if let Some(tris) = &self.prims.tri_bvh {
            tris.closest_all(rays, &mut scratch.packets, |k, h| {
                out[k] = Some(triangle_hit(h))
            });
        }
        for (ray, best) in rays.iter().zip(out.iter_mut()) {
            self.intersect_rest(ray, f32::INFINITY, best);
        }
    }

    /// [`Scene::intersect_all`] for rays that share an origin, given as rows: ray `k` leaves
    /// `origin` along the unit direction `(dir[0][k], dir[1][k], dir[2][k])` (the rows have one
    /// length). The same answers; the triangles' packets are loaded row by row
    /// ([`Triangles::closest_rows`]).
    pub fn intersect_rows(
        &self,
        origin: Vec3A,
        dir: [&[f32]; 3],
        out: &mut Vec<Option<Hit>>,
        scratch: &mut OccluderScratch,
    ) {
        out.clear();
        out.resize(dir[0].len(), None);
        if let Some(tris) = &self.prims.tri_bvh {
            let rows = &mut scratch.rows;
            tris.closest_rows(origin, dir, &mut scratch.packets, rows);
            for (k, out) in out.iter_mut().enumerate() {
                *out = rows.get(k).map(triangle_hit);
            }
        }
        if !self.triangles_only() {
            for (k, best) in out.iter_mut().enumerate() {
                let ray = Ray {
                    origin,
                    dir: Vec3A::new(dir[0][k], dir[1][k], dir[2][k]),
                };
                self.intersect_rest(&ray, f32::INFINITY, best);
            }
        }
    }

    /// [`Scene::intersect_rows`] for a scene of triangles only, the hits left as rows (`rows.tri[k]`
    /// is [`HitRows::MISS`] where ray `k` meets nothing; a hit's `Hit::prim` is
    /// `Prim::Triangle { index: rows.tri[k], b: [rows.b[0][k], ..] }` and its `Hit::t` is `rows.t[k]`).
    pub fn triangle_rows(
        &self,
        origin: Vec3A,
        dir: [&[f32]; 3],
        rows: &mut HitRows,
        scratch: &mut OccluderScratch,
    ) {
        assert!(
            self.triangles_only(),
            "triangle_rows needs a scene of triangles only"
        );
        match &self.prims.tri_bvh {
            Some(tris) => tris.closest_rows(origin, dir, &mut scratch.packets, rows),
            None => rows.clear(dir[0].len()),
        }
    }

    /// [`Scene::intersect_all`] for a scene of triangles only, the hits left as rows (as
    /// [`Scene::triangle_rows`] leaves them).
    pub fn triangle_hits(&self, rays: &[Ray], rows: &mut HitRows, scratch: &mut OccluderScratch) {
        assert!(
            self.triangles_only(),
            "triangle_hits needs a scene of triangles only"
        );
        rows.clear(rays.len());
        if let Some(tris) = &self.prims.tri_bvh {
            tris.closest_all(rays, &mut scratch.packets, |k, h| rows.set(k, h));
        }
    }

    /// The closest hit along `ray` (unit direction) in `(0, t_max)`.
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        // 1. Triangles (watertight test).
        let mut best = self
            .prims
            .tri_bvh
            .as_ref()
            .and_then(|tris| tris.closest(ray, t_max))
            .map(triangle_hit);
        self.intersect_rest(ray, t_max, &mut best);
        best
    }

    /// Spheres and planes of [`Scene::intersect`], after the triangles found `best` (searching up to
    /// `t_max` when they found nothing).
    #[inline]
    fn intersect_rest(&self, ray: &Ray, t_max: f32, best: &mut Option<Hit>) {
        let mut t_best = best.map_or(t_max, |h| h.t);
        // 2. Spheres.
        if let Some(bvh) = &self.prims.sphere_bvh {
            let spheres = &self.prims.spheres;
            if let Some((index, t)) = bvh.closest(ray, t_best, |t_max, id| {
                let s = &spheres[id];
                geometry::intersect_sphere(ray, s.center, s.radius, t_max)
            }) {
                t_best = t;
                *best = Some(Hit {
                    t,
                    prim: Prim::Sphere { index },
                });
            }
        }
        // 3. Planes.
        for (i, pl) in self.prims.planes.iter().enumerate() {
            if let Some(t) = geometry::intersect_plane(ray, pl.point, pl.normal, t_best) {
                t_best = t;
                *best = Some(Hit {
                    t,
                    prim: Prim::Plane { index: i as u32 },
                });
            }
        }
    }

    /// Any object that blocks `ray` in `(0, t_max)`: its index in the scene file, or `None` when the
    /// segment is free. Stops at the first blocker found (which need not be the nearest).
    pub fn occluder(&self, ray: &Ray, t_max: f32) -> Option<u32> {
        self.occluder_ignoring_exits(ray, t_max, None)
    }

    /// Like [`Scene::occluder`], but triangles of mesh object `exits_of` count only where the ray
    /// enters that object (meets a facet from the side its vertex normals point to); where it leaves
    /// the object they are ignored. Used for shadow rays that start behind their own facet (the
    /// terminator band of a smooth mesh), which would otherwise hit their own object's far side.
    pub fn occluder_ignoring_exits(
        &self,
        ray: &Ray,
        t_max: f32,
        exits_of: Option<u32>,
    ) -> Option<u32> {
        if let Some(o) = self.plane_occluder(ray, t_max) {
            return Some(o);
        }
        if let Some(bvh) = &self.prims.sphere_bvh {
            let spheres = &self.prims.spheres;
            let mut who = None;
            bvh.any(ray, t_max, |t_max, id| {
                let s = &spheres[id];
                let t = geometry::intersect_sphere(ray, s.center, s.radius, t_max);
                if t.is_some() {
                    who = Some(s.object);
                }
                t
            });
            if who.is_some() {
                return who;
            }
        }
        let tris = self.prims.tri_bvh.as_ref()?;
        tris.any(ray, t_max, |id| self.blocks(id, ray.dir, exits_of))
    }

    /// The first plane that blocks `ray` in `(0, t_max)`.
    #[inline]
    fn plane_occluder(&self, ray: &Ray, t_max: f32) -> Option<u32> {
        self.prims
            .planes
            .iter()
            .find(|pl| geometry::intersect_plane(ray, pl.point, pl.normal, t_max).is_some())
            .map(|pl| pl.object)
    }

    /// Whether triangle `id`, met by a ray along `dir`, blocks it: always, except where the ray
    /// leaves object `exits_of` through it (see [`Scene::occluder_ignoring_exits`]). Names the object.
    #[inline(always)]
    fn blocks(&self, id: usize, dir: Vec3A, exits_of: Option<u32>) -> Option<u32> {
        let i = &self.prims.tri_info[id];
        if exits_of == Some(i.object) {
            let [v0, v1, v2] = self.tri(id as u32);
            let winding = (v1 - v0).cross(v2 - v0);
            let outward = if i.flipped { -winding } else { winding };
            if outward.dot(dir) > 0.0 {
                return None; // leaving the object
            }
        }
        Some(i.object)
    }

    /// The object blocking `query` ([`shadow_query`](crate::shadows::shadow_query)), if any; `None`
    /// for no query (a light on the point). One ray at a time, for tests and tools; the render path
    /// answers a tile's shadow rays together ([`Scene::occluders`]).
    pub fn shadow_occluder(&self, query: Option<ShadowQuery>) -> Option<u32> {
        let q = query?;
        self.occluder_ignoring_exits(&q.ray, q.t_max, q.exits_of)
    }

    /// [`Scene::occluder_ignoring_exits`] for each of `queries`, answers in `out` (cleared first,
    /// one per query, in order): the same answer for each, including which object blocked. The
    /// triangles are traced in packets ([`Triangles::any_all`]).
    pub fn occluders(
        &self,
        queries: &[ShadowQuery],
        out: &mut Vec<Option<u32>>,
        scratch: &mut OccluderScratch,
    ) {
        out.clear();
        out.resize(queries.len(), None);
        if self.prims.sphere_bvh.is_some() {
            for (o, q) in out.iter_mut().zip(queries) {
                *o = self.occluder_ignoring_exits(&q.ray, q.t_max, q.exits_of);
            }
            return;
        }
        scratch.todo.clear();
        for (k, q) in queries.iter().enumerate() {
            match self.plane_occluder(&q.ray, q.t_max) {
                Some(o) => out[k] = Some(o),
                None => scratch.todo.push(k as u32),
            }
        }
        let Some(tris) = &self.prims.tri_bvh else {
            return;
        };
        tris.any_all(
            &scratch.todo,
            |k| (queries[k].ray, queries[k].t_max),
            |k, id| self.blocks(id, queries[k].ray.dir, queries[k].exits_of),
            out,
            &mut scratch.packets,
        );
    }

    /// [`Scene::occluders`] for a scene of triangles only ([`Scene::triangles_only`]), the queries
    /// named by index and stored as rows in blocks of 32: query `k` is `query(k)`, whose ray and
    /// `t_max` are lane `k % 32` of `block(k / 32)`; the answer for each `k` of `ks` (ascending) is
    /// written to `out[k]`.
    pub(crate) fn triangle_occluders<'a>(
        &self,
        ks: &[u32],
        block: impl Fn(usize) -> RayBlock<'a>,
        query: impl Fn(usize) -> ShadowQuery,
        out: &mut [Option<u32>],
        scratch: &mut OccluderScratch,
    ) {
        debug_assert!(self.triangles_only());
        let Some(tris) = &self.prims.tri_bvh else {
            return;
        };
        tris.any_blocks(
            ks,
            block,
            |k, id| {
                let q = query(k);
                self.blocks(id, q.ray.dir, q.exits_of)
            },
            out,
            &mut scratch.packets,
        );
    }

    /// The surface point of a hit, with its error bound and both normals. The point comes from the
    /// primitive, in f64: barycentric interpolation of the triangle's vertices, or the f32 ray met
    /// with the f64 sphere or plane; `p` is its rounding.
    pub fn surface(&self, ray: &Ray, hit: &Hit) -> SurfacePoint {
        // Spheres and planes: one normal, exact in f64, for shading and geometry alike.
        let analytic = |p64: DVec3, n64: DVec3, n: Vec3A, p_error, object, material| SurfacePoint {
            p: p64.as_vec3a(),
            p64,
            n_shade64: n64,
            p_error,
            n_geom: n,
            n_shade: n,
            object,
            material,
            prim: hit.prim,
        };
        match hit.prim {
            Prim::Triangle { index, b } => {
                let tp = self.triangle_point(index, b);
                // The interpolated normal, or the facet's where it vanishes; the geometric normal
                // turned to its side.
                let n_shade = tp.n_sum.try_normalize().unwrap_or(tp.n_face);
                let n_geom = if tp.n_face.dot(n_shade) < 0.0 {
                    -tp.n_face
                } else {
                    tp.n_face
                };
                SurfacePoint {
                    p: tp.p,
                    p64: tp.p.as_dvec3(),
                    n_shade64: n_shade.as_dvec3(),
                    p_error: tp.p_error,
                    n_geom,
                    n_shade,
                    object: tp.object,
                    material: tp.material,
                    prim: hit.prim,
                }
            }
            Prim::Sphere { index } => {
                let s = &self.prims.spheres[index as usize];
                let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
                let n64 = s.normal64_at(o, d, hit.t as f64).unwrap_or(DVec3::Y);
                // On the f64 sphere; the f32 sphere the shadow rays meet is a few ulps of |c| + r
                // away from it, which the bound covers.
                let n = n64.as_vec3a();
                let p_error = (s.center.abs() + (n * s.radius).abs()) * (2.0 * gamma(6));
                analytic(s.point64(n64), n64, n, p_error, s.object, s.material)
            }
            Prim::Plane { index } => {
                let pl = &self.prims.planes[index as usize];
                let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
                let t = pl.t64(o, d).unwrap_or(hit.t as f64);
                // Projected onto the f64 plane (drops what is left of the error along the normal).
                let p64 = pl.project64(o + d * t);
                let p_error = (p64.as_vec3a().abs() + pl.point.abs()) * (2.0 * gamma(6));
                analytic(p64, pl.normal64, pl.normal, p_error, pl.object, pl.material)
            }
        }
    }

    /// The part of [`Scene::surface`] that reads triangle `index` at barycentrics `b`: the point, its
    /// error bound, the unnormalised interpolated normal and the winding normal (the batched
    /// shading of `integrator.rs` normalises and orients them as `surface` does).
    #[inline(always)]
    pub(crate) fn triangle_point(&self, index: u32, b: [f32; 3]) -> TrianglePoint {
        let [v0, v1, v2] = self.tri(index);
        let info = &self.prims.tri_info[index as usize];
        // Barycentric interpolation: error bounded by γ7 Σ|b_i v_i| (pbrt-v4, §6.8). In f32: the
        // f32 barycentrics bound what f64 could add, and this is the hot path of meshes.
        let p = v0 * b[0] + v1 * b[1] + v2 * b[2];
        let p_error = (v0 * b[0]).abs() + (v1 * b[1]).abs() + (v2 * b[2]).abs();
        let p_error = p_error * (2.0 * gamma(7));
        let [i0, i1, i2] = info.vertices.map(|i| self.prims.normals[i as usize]);
        TrianglePoint {
            p,
            p_error,
            n_sum: i0 * b[0] + i1 * b[1] + i2 * b[2],
            n_face: self.prims.tri_winding[index as usize],
            object: info.object,
            material: info.material,
        }
    }
}
