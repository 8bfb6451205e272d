//! The compiled render scene: immutable once compiled (by `scene_compile.rs`, [`Scene::compile`]),
//! `Send + Sync`; its BVHs live in [`crate::accel`]. Every position in it is in render coordinates
//! ([`Scene::origin`]).
//!
//! Two query verbs, as in Embree, over one ray-set type ([`Rays`], one ray or many): closest hit
//! ([`Scene::intersect`]) and occluded ([`Scene::occluded`]; bounded, early exit, and it says which
//! object blocked). A hit becomes a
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
pub mod texture;

use glam::{DVec3, Vec3A};

/// The rows [`Scene::intersect`] answers in ([`Hits`]) and the blocks [`Scene::occluded`] reads.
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

/// Buffers reused by [`Scene::intersect`] and [`Scene::occluded`].
#[derive(Default)]
pub struct OccluderScratch {
    packets: PacketScratch,
    /// Rays left for the triangle packets.
    todo: Vec<u32>,
}

/// A set of rays, the one input of both query verbs (Embree's `RTCRayN`): ray `k` leaves
/// `origin[..][k]` along the unit direction `dir[..][k]` up to `t_max[k]`; as a shadow ray, it
/// ignores where it leaves object `exits_of[k]` ([`Scene::occluded`]). Stored as rows, each padded
/// to whole blocks of 32 rays, so that a packet loads a run of rays or a block's named lanes row by
/// row.
#[derive(Clone, Debug, Default)]
pub struct Rays {
    n: usize,
    pub(crate) origin: [Vec<f32>; 3],
    pub(crate) dir: [Vec<f32>; 3],
    pub(crate) t_max: Vec<f32>,
    pub(crate) exits_of: Vec<u32>,
}

impl Rays {
    /// An entry of `exits_of`: the ray ignores no object's exits.
    pub const NO_OBJECT: u32 = u32::MAX;

    /// One ray (`exits_of`: see [`Rays::push`]).
    pub fn one(ray: &Ray, t_max: f32, exits_of: Option<u32>) -> Rays {
        let mut rays = Rays::default();
        rays.push(ray, t_max, exits_of);
        rays
    }

    /// The shadow rays of `queries`, in order.
    pub fn of_queries(queries: &[ShadowQuery]) -> Rays {
        let mut rays = Rays::default();
        for q in queries {
            rays.push(&q.ray, q.t_max, q.exits_of);
        }
        rays
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// No rays (the rows keep their room).
    pub fn clear(&mut self) {
        self.n = 0;
    }

    /// `n` rays, each to be written ([`Rays::set`]) before it is traced; the rows are padded to
    /// whole blocks of 32.
    pub fn resize(&mut self, n: usize) {
        let padded = n.div_ceil(32) * 32;
        for row in self.origin.iter_mut().chain(self.dir.iter_mut()) {
            row.resize(padded, 0.0);
        }
        self.t_max.resize(padded, 0.0);
        self.exits_of.resize(padded, Rays::NO_OBJECT);
        self.n = n;
    }

    /// The direction rows, emptied, for rays to be appended as rows ([`Rays::rows_from`]).
    pub(crate) fn dir_rows(&mut self) -> &mut [Vec<f32>; 3] {
        self.n = 0;
        for row in &mut self.dir {
            row.clear();
        }
        &mut self.dir
    }

    /// The rays whose directions were appended to [`Rays::dir_rows`], each from `origin` up to
    /// `t_max`.
    pub(crate) fn rows_from(&mut self, origin: Vec3A, t_max: f32) {
        let n = self.dir[0].len();
        assert!(self.dir.iter().all(|row| row.len() == n));
        self.resize(n);
        for (row, o) in self.origin.iter_mut().zip(origin.to_array()) {
            row[..n].fill(o);
        }
        self.t_max[..n].fill(t_max);
        self.exits_of[..n].fill(Rays::NO_OBJECT);
    }

    /// Adds `ray` up to `t_max`; as a shadow ray it ignores where it leaves object `exits_of`.
    pub fn push(&mut self, ray: &Ray, t_max: f32, exits_of: Option<u32>) {
        let k = self.n;
        self.resize(k + 1);
        self.set(k, ray, t_max, exits_of);
    }

    /// Ray `k` is `ray` up to `t_max`, ignoring the exits of `exits_of`.
    #[inline]
    pub fn set(&mut self, k: usize, ray: &Ray, t_max: f32, exits_of: Option<u32>) {
        for c in 0..3 {
            self.origin[c][k] = ray.origin[c];
            self.dir[c][k] = ray.dir[c];
        }
        self.t_max[k] = t_max;
        self.exits_of[k] = exits_of.unwrap_or(Rays::NO_OBJECT);
    }

    /// Ray `k`.
    #[inline]
    pub fn ray(&self, k: usize) -> Ray {
        Ray {
            origin: Vec3A::new(self.origin[0][k], self.origin[1][k], self.origin[2][k]),
            dir: self.dir(k),
        }
    }

    #[inline]
    fn dir(&self, k: usize) -> Vec3A {
        Vec3A::new(self.dir[0][k], self.dir[1][k], self.dir[2][k])
    }

    /// The object whose exits ray `k` ignores.
    #[inline]
    fn exits_of(&self, k: usize) -> Option<u32> {
        let o = self.exits_of[k];
        (o != Rays::NO_OBJECT).then_some(o)
    }

    /// Rays `32·b .. 32·b + 32` as a block of rows.
    #[inline(always)]
    fn block<'a>(&'a self, b: usize) -> RayBlock<'a> {
        let at = b * 32..b * 32 + 32;
        fn block<'a>(row: &'a [f32], at: &std::ops::Range<usize>) -> &'a [f32; 32] {
            row[at.clone()].try_into().unwrap()
        }
        let block = |row: &'a [f32]| block(row, &at);
        RayBlock {
            origin: [
                block(&self.origin[0]),
                block(&self.origin[1]),
                block(&self.origin[2]),
            ],
            dir: [
                block(&self.dir[0]),
                block(&self.dir[1]),
                block(&self.dir[2]),
            ],
            t_max: block(&self.t_max),
        }
    }

    /// Rays `32·b .. 32·b + 32`, to be written in place, for a set filled a block at a time.
    #[inline(always)]
    pub(crate) fn block_mut(&mut self, b: usize) -> BlockMut<'_> {
        let at = b * 32..b * 32 + 32;
        let [o0, o1, o2] = &mut self.origin;
        let [d0, d1, d2] = &mut self.dir;
        fn rows<'a, T>(row: &'a mut [T], at: &std::ops::Range<usize>) -> &'a mut [T; 32] {
            (&mut row[at.clone()]).try_into().unwrap()
        }
        BlockMut {
            origin: [rows(o0, &at), rows(o1, &at), rows(o2, &at)],
            dir: [rows(d0, &at), rows(d1, &at), rows(d2, &at)],
            t_max: rows(&mut self.t_max, &at),
            exits_of: rows(&mut self.exits_of, &at),
        }
    }
}

/// One block of 32 rays of a [`Rays`], writable ([`Rays::block_mut`]).
pub(crate) struct BlockMut<'a> {
    pub(crate) origin: [&'a mut [f32; 32]; 3],
    pub(crate) dir: [&'a mut [f32; 32]; 3],
    pub(crate) t_max: &'a mut [f32; 32],
    pub(crate) exits_of: &'a mut [u32; 32],
}

/// The answers of [`Scene::intersect`], one per ray: triangles as rows ([`HitRows`]), spheres
/// and planes apart.
#[derive(Default)]
pub struct Hits {
    pub(crate) rows: HitRows,
    /// Where the scene has spheres or planes: per ray, the hit where it is one of theirs
    /// (`rows.tri[k]` is then [`Hits::OTHER`]).
    other: Vec<Option<Hit>>,
}

impl Hits {
    /// `rows.tri[k]` of a ray whose closest hit is a sphere or a plane.
    pub(crate) const OTHER: u32 = u32::MAX - 1;

    /// The closest hit of ray `k`.
    #[inline]
    pub fn get(&self, k: usize) -> Option<Hit> {
        match self.rows.tri[k] {
            HitRows::MISS => None,
            Hits::OTHER => self.other[k],
            _ => self.rows.get(k).map(triangle_hit),
        }
    }

    pub fn len(&self) -> usize {
        self.rows.tri.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rows.tri.is_empty()
    }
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
    /// The meshes' materials' textures, one per mesh material.
    pub(crate) mesh_textures: Vec<texture::MaterialTextures>,
}

/// The compiled scene.
pub struct Scene {
    pub(crate) image: ImageSettings,
    pub(crate) camera: Camera,
    pub(crate) lighting: Lighting,
    pub(crate) lights: Vec<Light>,
    /// Index 0 is OpenGL's default material.
    pub(crate) materials: Vec<Material>,
    /// Per material, its textures; empty when no material has one.
    pub(crate) textures: Vec<texture::MaterialTextures>,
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

    /// Whether a material has a texture.
    #[inline]
    pub fn has_textures(&self) -> bool {
        !self.textures.is_empty()
    }

    /// GL_MODULATE's factors at a point of triangle `index` (barycentrics `b`): the base-colour
    /// texel (multiplying the ambient and diffuse terms) and the emission texel (multiplying the
    /// emission), linear RGB; `None` where the triangle's material has no texture. The texture
    /// coordinates are interpolated in f64.
    pub fn texel_factors(&self, index: u32, b: [f32; 3]) -> Option<(Vec3A, Vec3A)> {
        let material = self.prims.tri_info.get(index as usize)?.material;
        let tex = self.textures.get(material as usize)?;
        if tex.is_empty() {
            return None;
        }
        let uv = self.prims.tri_uv.get(index as usize)?;
        let at = |c: usize| (0..3).map(|k| b[k] as f64 * uv[k][c] as f64).sum::<f64>();
        let (u, v) = (at(0), at(1));
        let sample =
            |t: &Option<texture::Texture>| t.as_ref().map_or(Vec3A::ONE, |t| t.sample(u, v));
        Some((sample(&tex.diffuse), sample(&tex.emission)))
    }

    /// World position and unit normal of mesh vertex `i` (indices as in [`TriangleData::vertices`]).
    pub fn vertex(&self, i: u32) -> (Vec3A, Vec3A) {
        (
            self.prims.positions[i as usize],
            self.prims.normals[i as usize],
        )
    }

    /// The closest hit of every ray of `rays` in `(0, t_max)` (unit directions), into `out` (one
    /// entry per ray): the first of the two query verbs. The triangles are traced in packets of
    /// consecutive rays loaded row by row ([`Triangles::closest_rows`]; fewer than a few rays, or
    /// rays too far apart, one at a time), then spheres and planes one ray at a time.
    pub fn intersect(&self, rays: &Rays, out: &mut Hits, scratch: &mut OccluderScratch) {
        let n = rays.len();
        match &self.prims.tri_bvh {
            Some(tris) => {
                fn rows(r: &[Vec<f32>; 3], n: usize) -> [&[f32]; 3] {
                    [&r[0][..n], &r[1][..n], &r[2][..n]]
                }
                let (o, d) = (rows(&rays.origin, n), rows(&rays.dir, n));
                tris.closest_rows(o, d, &rays.t_max[..n], &mut scratch.packets, &mut out.rows);
            }
            None => out.rows.clear(n),
        }
        out.other.clear();
        if self.triangles_only() {
            return;
        }
        out.other.resize(n, None);
        for k in 0..n {
            let mut best = out.rows.get(k).map(triangle_hit);
            self.intersect_rest(&rays.ray(k), rays.t_max[k], &mut best);
            if let Some(h) = best
                && !matches!(h.prim, Prim::Triangle { .. })
            {
                out.rows.tri[k] = Hits::OTHER;
                out.rows.t[k] = h.t;
                out.other[k] = best;
            }
        }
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

    /// Which object blocks each ray `k` of `which` (ascending) in `(0, t_max)`: its index in the
    /// scene file written to `out[k]` (left as it is where the segment is free): the second query
    /// verb. Stops at the first blocker found for a ray (which need not be the nearest): planes,
    /// then spheres, then triangles. Triangles of mesh object `exits_of` (see [`Rays::push`]) count
    /// only where the ray enters that object (meets a facet from the side its vertex normals point
    /// to); where it leaves the object they are ignored: shadow rays that start behind their own
    /// facet (the terminator band of a smooth mesh) would otherwise hit their own object's far
    /// side. The triangles are traced in packets loaded from the rows a block of 32 at a time
    /// ([`Triangles::any_blocks`]).
    pub fn occluded(
        &self,
        rays: &Rays,
        which: &[u32],
        out: &mut [Option<u32>],
        scratch: &mut OccluderScratch,
    ) {
        let mut todo = std::mem::take(&mut scratch.todo);
        let ks = if self.triangles_only() {
            which
        } else {
            todo.clear();
            for &k in which {
                let (ray, t_max) = (rays.ray(k as usize), rays.t_max[k as usize]);
                let own = rays.exits_of(k as usize);
                let found = self.plane_occluder(&ray, t_max, own);
                match found.or_else(|| self.sphere_occluder(&ray, t_max, own)) {
                    Some(o) => out[k as usize] = Some(o),
                    None => todo.push(k),
                }
            }
            &todo[..]
        };
        if let Some(tris) = &self.prims.tri_bvh {
            tris.any_blocks(
                ks,
                |b| rays.block(b),
                |k, id| self.blocks(id, rays.dir(k), rays.exits_of(k)),
                out,
                &mut scratch.packets,
            );
        }
        scratch.todo = todo;
    }

    /// The first sphere found that blocks `ray` in `(0, t_max)`, in f64 along the f32 ray (the
    /// ray's own rounding is then all the error there is, not a few ulps of the sphere's centre,
    /// however large the sphere beside it); the sphere of object `own` (the ray starts on it) only
    /// at its far side.
    #[inline]
    fn sphere_occluder(&self, ray: &Ray, t_max: f32, own: Option<u32>) -> Option<u32> {
        let bvh = self.prims.sphere_bvh.as_ref()?;
        let spheres = &self.prims.spheres;
        let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
        let mut who = None;
        bvh.any(ray, t_max, |t_max, id| {
            let s = &spheres[id];
            let own = own == Some(s.object);
            let t = geometry::intersect_sphere64(o, d, s.center64, s.radius64, t_max as f64, own)
                .map(|_| 0.0); // any hit blocks: 0 is below every t_max
            if t.is_some() {
                who = Some(s.object);
            }
            t
        });
        who
    }

    /// The first plane that blocks `ray` in `(0, t_max)`, in f64 along the f32 ray; the plane of
    /// object `own` (the ray starts on it) never does.
    #[inline]
    fn plane_occluder(&self, ray: &Ray, t_max: f32, own: Option<u32>) -> Option<u32> {
        if self.prims.planes.is_empty() {
            return None;
        }
        let (o, d, t_max) = (ray.origin.as_dvec3(), ray.dir.as_dvec3(), t_max as f64);
        self.prims
            .planes
            .iter()
            .find(|pl| {
                own != Some(pl.object)
                    && geometry::intersect_plane64(o, d, pl.point64, pl.normal64, t_max).is_some()
            })
            .map(|pl| pl.object)
    }

    /// Whether triangle `id`, met by a ray along `dir`, blocks it: always, except where the ray
    /// leaves object `exits_of` through it (see [`Scene::occluded`]). Names the object.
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
                // On the f64 sphere, which shadow rays meet in f64 (their own only at its far
                // side): the bound is the point's own rounding.
                let n = n64.as_vec3a();
                let p64 = s.point64(n64);
                analytic(p64, n64, n, s.rounding_error(p64), s.object, s.material)
            }
            Prim::Plane { index } => {
                let pl = &self.prims.planes[index as usize];
                let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
                let t = pl.t64(o, d).unwrap_or(hit.t as f64);
                // Projected onto the f64 plane (drops what is left of the error along the normal).
                let p64 = pl.project64(o + d * t);
                let p_error = pl.rounding_error(p64);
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
