//! The compiled render scene: immutable, `Send + Sync`; its BVHs live in [`crate::accel`].
//!
//! [`Scene::compile`] turns a [`SceneFile`] into render objects in one fixed order (image, camera,
//! lighting, lights, materials, objects), checking every value and naming the file, the line of the
//! table and the key on error. Objects are transformed to world space (scale, then rotate about x, y,
//! z, then translate); triangles and spheres go into two CWBVHs, infinite planes are tested one by one.
//!
//! The BVH's index space never leaves this module: triangles (and their shading data) are stored in
//! BVH order, so the traversal callback indexes them directly.
//!
//! Two queries, as in Embree: [`Scene::intersect`] (closest hit) and [`Scene::occluder`] (any hit,
//! early exit, bounded; says which object blocked).

use glam::{Affine3A, Mat3A, Quat, Vec3, Vec3A};
use std::collections::{HashMap, HashSet};
use std::time::{Duration, Instant};

use crate::accel::{Boxes, Kernel, PacketScratch, Triangles};
use crate::aov::Aov;
use crate::camera::{Camera, Projection};
use crate::error::{Error, Result};
use crate::fog::Fog;
use crate::geometry::{self, Ray, gamma};
use crate::lights::{Light, LightKind};
use crate::material::{Material, ShadingMode};
use crate::mesh::{NO_MATERIAL, TriMesh};
use crate::scene_file::{
    Finite, LightDesc, LightKindDesc, MaterialDesc, ObjectDesc, ObjectKindDesc, ProjectionDesc,
    ScaleDesc, SceneFile, SpecularModel, Vec3Desc,
};

/// One shadow ray for [`Scene::occluders`]: the arguments of [`Scene::occluder_ignoring_exits`].
#[derive(Clone, Copy, Debug)]
pub struct ShadowQuery {
    pub ray: Ray,
    pub t_max: f32,
    pub exits_of: Option<u32>,
}

/// Buffers reused by [`Scene::intersect_all`] and [`Scene::occluders`].
#[derive(Default)]
pub struct OccluderScratch {
    packets: PacketScratch,
    /// Queries left for the triangle packets.
    todo: Vec<u32>,
    tri_hits: Vec<Option<crate::accel::TriHit>>,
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

/// Scene-wide lighting settings from `[lighting]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    pub global_ambient: Vec3A,
    pub specular_model: SpecularModel,
    pub local_viewer: bool,
    pub two_sided: bool,
}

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

/// What the shader needs of a triangle besides its vertices.
#[derive(Clone, Copy, Debug)]
struct TriInfo {
    /// Indices into `Scene::positions` and `Scene::normals`.
    vertices: [u32; 3],
    object: u32,
    material: u32,
    /// The winding normal (v1−v0)×(v2−v0) points away from the vertex normals' side.
    flipped: bool,
}

#[derive(Clone, Copy, Debug)]
struct Sphere {
    center: Vec3A,
    radius: f32,
    object: u32,
    material: u32,
}

#[derive(Clone, Copy, Debug)]
struct Plane {
    point: Vec3A,
    normal: Vec3A,
    object: u32,
    material: u32,
}

/// Which primitive a ray hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Prim {
    /// A triangle (BVH-order index) with the barycentric weights of its three vertices.
    Triangle {
        index: u32,
        b: [f32; 3],
    },
    Sphere {
        index: u32,
    },
    Plane {
        index: u32,
    },
}

/// A closest hit: the distance along the (unit) ray and what was hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    pub prim: Prim,
}

/// A point on a surface, ready for shading and for spawning shadow rays.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfacePoint {
    pub p: Vec3A,
    /// Per-axis bound on the rounding error in `p`.
    pub p_error: Vec3A,
    /// The true surface normal (unit), turned to the hemisphere of `n_shade`.
    pub n_geom: Vec3A,
    /// The shading normal (unit): interpolated vertex normals for meshes, `n_geom` otherwise.
    pub n_shade: Vec3A,
    pub object: u32,
    pub material: u32,
    /// What was hit (triangle index and barycentrics for meshes).
    pub prim: Prim,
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

/// The compiled scene.
pub struct Scene {
    pub image: ImageSettings,
    pub camera: Camera,
    pub lighting: Lighting,
    pub lights: Vec<Light>,
    /// Index 0 is OpenGL's default material.
    pub materials: Vec<Material>,
    /// Object names for messages ("object[3]").
    pub object_count: usize,
    pub stats: SceneStats,
    /// Shading method per object (always phong for spheres and planes).
    pub object_shading: Vec<ShadingMode>,
    pub fog: Option<Fog>,
    /// Test switch: false spawns shadow rays the naive way in the terminator band of smooth meshes
    /// (see `render::shadow_occluder`), to show what the fix does.
    pub terminator_fix: bool,
    tri_info: Vec<TriInfo>,
    /// Per triangle (BVH order): the unit winding normal (v1−v0)×(v2−v0), computed once here
    /// instead of at every hit.
    tri_winding: Vec<Vec3A>,
    positions: Vec<Vec3A>,
    normals: Vec<Vec3A>,
    tri_bvh: Option<Triangles>,
    spheres: Vec<Sphere>,
    sphere_bvh: Option<Boxes>,
    planes: Vec<Plane>,
}

impl Scene {
    /// Loads and compiles a scene file.
    pub fn load(path: &std::path::Path) -> Result<Scene> {
        Scene::load_with(path, &crate::scene_file::Overrides::default())
    }

    /// Loads a scene file, applies `overrides` to its description, and compiles it.
    pub fn load_with(
        path: &std::path::Path,
        overrides: &crate::scene_file::Overrides,
    ) -> Result<Scene> {
        let t0 = Instant::now();
        let file = SceneFile::load_with(path, overrides)?;
        let mut scene = Scene::compile(&file)?;
        scene.stats.load_time = t0.elapsed() - scene.stats.build_time;
        Ok(scene)
    }

    /// Checks every value of the description and builds the render scene.
    pub fn compile(file: &SceneFile) -> Result<Scene> {
        let d = &file.desc;
        let err_at = |offset: usize, what: &str, msg: String| {
            Error::input(
                &file.path,
                format!("{}: {what}: {msg}", file.place_in_table(offset, &msg)),
            )
        };

        // Image.
        let im = &d.image;
        let image_err = |key: &str, msg: String| {
            let place = file
                .key_place(&format!("image.{key}"))
                .unwrap_or_else(|| "[image]".to_string());
            Error::input(&file.path, format!("{place}: `image.{key}`: {msg}"))
        };
        for (key, v) in [("width", im.width), ("height", im.height)] {
            if v == 0 {
                return Err(image_err(key, format!("must be at least 1, got {v}")));
            }
        }
        if im.samples == 0 || im.samples > 65_536 {
            return Err(image_err(
                "samples",
                format!("must be in 1..=65536, got {}", im.samples),
            ));
        }
        crate::limits::check_scene_memory(file)?;
        let mut image = ImageSettings {
            width: im.width,
            height: im.height,
            samples: im.samples,
            background: v3(im.background),
            output: im.output.as_deref().map(|o| file.resolve(o)),
            shading: im.shading,
            aovs: Vec::new(),
        };

        // Camera.
        let cam = d.camera.get_ref();
        let cam_err = |msg: String| err_at(d.camera.span().start, "[camera]", msg);
        let projection = match cam.projection {
            ProjectionDesc::Perspective => {
                if cam.height.is_some() {
                    return Err(cam_err("`height` is for orthographic cameras; use `fov_y` or set projection = \"orthographic\"".into()));
                }
                let fov = cam
                    .fov_y
                    .ok_or_else(|| {
                        cam_err("missing key `fov_y` (full vertical angle in degrees)".into())
                    })?
                    .0;
                if !(fov > 0.0 && fov < 180.0) {
                    return Err(cam_err(format!(
                        "fov_y must be in (0, 180) degrees, got {fov}"
                    )));
                }
                Projection::Perspective {
                    tan_half_fov: (fov.to_radians() * 0.5).tan(),
                }
            }
            ProjectionDesc::Orthographic => {
                if cam.fov_y.is_some() {
                    return Err(cam_err(
                        "`fov_y` is for perspective cameras; orthographic cameras take `height`"
                            .into(),
                    ));
                }
                let h = cam
                    .height
                    .ok_or_else(|| {
                        cam_err("missing key `height` (world units of the view's height)".into())
                    })?
                    .0;
                if !(h > 0.0) {
                    return Err(cam_err(format!("height must be > 0, got {h}")));
                }
                Projection::Orthographic {
                    half_height: 0.5 * h,
                }
            }
        };
        let camera = Camera::new(
            v3(cam.eye),
            v3(cam.look_at),
            v3(cam.up),
            projection,
            im.width,
            im.height,
        )
        .map_err(cam_err)?;

        // Lighting.
        let lighting = Lighting {
            global_ambient: v3(d.lighting.global_ambient),
            specular_model: d.lighting.specular_model,
            local_viewer: d.lighting.local_viewer,
            two_sided: d.lighting.two_sided,
        };

        // Lights.
        let mut lights = Vec::with_capacity(d.lights.len());
        for (i, l) in d.lights.iter().enumerate() {
            let what = format!("light[{i}]");
            lights.push(
                compile_light(l.get_ref(), camera.eye)
                    .map_err(|m| err_at(l.span().start, &what, m))?,
            );
        }

        // Layers asked for in the file (they need the light count).
        image.aovs = Aov::parse_list(im.aovs.iter().map(String::as_str), lights.len())
            .map_err(|m| Error::input(&file.path, format!("[image] aovs: {m}")))?;

        // Fog.
        let fog = match &d.fog {
            None => None,
            Some(f) => {
                Some(Fog::compile(f.get_ref()).map_err(|m| err_at(f.span().start, "[fog]", m))?)
            }
        };

        // Materials.
        let mut materials = vec![Material::default()];
        let mut by_name: HashMap<&str, u32> = HashMap::new();
        for (i, m) in d.materials.iter().enumerate() {
            let what = format!("material[{i}]");
            let desc = m.get_ref();
            let mat = compile_material(desc).map_err(|msg| err_at(m.span().start, &what, msg))?;
            if by_name
                .insert(desc.name.as_str(), materials.len() as u32)
                .is_some()
            {
                return Err(err_at(
                    m.span().start,
                    &what,
                    format!("a material named '{}' is defined twice", desc.name),
                ));
            }
            materials.push(mat);
        }

        // Objects.
        let mut b = Builder::default();
        let mut stats = SceneStats::default();
        for (i, o) in d.objects.iter().enumerate() {
            let what = format!("object[{i}]");
            let desc = o.get_ref();
            let e = |m: String| err_at(o.span().start, &what, m);
            let material = match &desc.material {
                None => None,
                Some(name) => Some(
                    *by_name
                        .get(name.as_str())
                        .ok_or_else(|| e(format!("unknown material '{name}'")))?,
                ),
            };
            let xf = transform(desc).map_err(e)?;
            if desc.shading.is_some() && desc.kind != ObjectKindDesc::Mesh {
                return Err(e(
                    "`shading` applies to meshes only: spheres and planes are always Phong-shaded"
                        .into(),
                ));
            }
            b.object_shading.push(match desc.kind {
                ObjectKindDesc::Mesh => desc.shading.unwrap_or(image.shading),
                _ => ShadingMode::Phong,
            });
            match desc.kind {
                ObjectKindDesc::Sphere => {
                    only(desc, &["center", "radius"]).map_err(e)?;
                    let center = v3(desc
                        .center
                        .ok_or_else(|| e("missing key `center`".into()))?);
                    let radius = desc
                        .radius
                        .ok_or_else(|| e("missing key `radius`".into()))?
                        .0;
                    if !(radius > 0.0) {
                        return Err(e(format!("radius must be > 0, got {radius}")));
                    }
                    let s = xf.scale.abs();
                    if s.x != s.y || s.y != s.z {
                        return Err(e("a sphere takes only a uniform scale".into()));
                    }
                    let (center, radius) = (xf.m.transform_point3a(center), radius * s.x);
                    if !((center.abs() + radius).max_element() <= MAX_COORD) {
                        return Err(e(out_of_range()));
                    }
                    b.spheres.push(Sphere {
                        center,
                        radius,
                        object: i as u32,
                        material: material.unwrap_or(0),
                    });
                }
                ObjectKindDesc::Plane => {
                    only(desc, &["point", "normal"]).map_err(e)?;
                    let point = v3(desc.point.ok_or_else(|| e("missing key `point`".into()))?);
                    let normal = v3(desc
                        .normal
                        .ok_or_else(|| e("missing key `normal`".into()))?)
                    .try_normalize()
                    .ok_or_else(|| e("normal must not be zero-length".into()))?;
                    let normal = (xf.normal_matrix * normal)
                        .try_normalize()
                        .ok_or_else(|| e("transformed normal is degenerate".into()))?;
                    b.planes.push(Plane {
                        point: xf.m.transform_point3a(point),
                        normal,
                        object: i as u32,
                        material: material.unwrap_or(0),
                    });
                }
                ObjectKindDesc::Mesh => {
                    only(desc, &["file"]).map_err(e)?;
                    let rel = desc
                        .file
                        .as_ref()
                        .ok_or_else(|| e("missing key `file` (an OBJ path)".into()))?;
                    let mesh = TriMesh::load_obj(&file.resolve(rel)).map_err(|err| match err {
                        Error::Input { file: obj, msg } => Error::input(
                            obj,
                            format!(
                                "{msg} (the mesh of {what}, {} line {})",
                                file.path.display(),
                                file.line_of(o.span().start)
                            ),
                        ),
                        other => other,
                    })?;
                    if !mesh
                        .positions
                        .iter()
                        .all(|&p| xf.m.transform_point3a(p).abs().max_element() <= MAX_COORD)
                    {
                        return Err(Error::input(
                            file.resolve(rel),
                            format!(
                                "{} (the mesh of {what}, {} line {})",
                                out_of_range(),
                                file.path.display(),
                                file.line_of(o.span().start)
                            ),
                        ));
                    }
                    let first_mtl = materials.len() as u32;
                    if material.is_none() {
                        materials.extend_from_slice(&mesh.materials);
                    }
                    let pick = |id: u32| match material {
                        Some(m) => m,
                        None if id == NO_MATERIAL => 0,
                        None => first_mtl + id,
                    };
                    b.add_mesh(&mesh, &xf, i as u32, pick, &mut stats);
                }
            }
        }

        // Values whose products leave f32's range (refused before the expensive build).
        crate::limits::check_radiance(
            &file.path,
            &lights,
            &materials,
            lighting.global_ambient,
            image.samples,
        )?;

        // Acceleration structures.
        let t_build = Instant::now();
        let mut scene = b.build(
            image,
            camera,
            lighting,
            lights,
            materials,
            d.objects.len(),
            stats,
        );
        scene.fog = fog;
        scene.stats.build_time = t_build.elapsed();
        Ok(scene)
    }

    /// Triangles in the BVH (after skipping degenerate and duplicate ones).
    pub fn triangle_count(&self) -> usize {
        self.tri_bvh.as_ref().map_or(0, Triangles::len)
    }

    /// Runs every ray query on `kernel` (which this CPU must support); by default the process's
    /// [`Kernel::current`]. Every kernel gives the same answers.
    pub fn set_kernel(&mut self, kernel: Kernel) {
        if let Some(b) = &mut self.tri_bvh {
            b.set_kernel(kernel);
        }
        if let Some(b) = &mut self.sphere_bvh {
            b.set_kernel(kernel);
        }
    }

    /// The corners of triangle `index` (BVH order).
    #[inline]
    fn tri(&self, index: u32) -> [Vec3A; 3] {
        self.tri_bvh
            .as_ref()
            .expect("a triangle index implies a triangle BVH")
            .vertices(index as usize)
    }

    /// Triangle `index` (BVH order, as in [`Prim::Triangle`]): its corners and what they carry.
    pub fn triangle(&self, index: u32) -> TriangleData {
        let [v0, v1, v2] = self.tri(index);
        let info = &self.tri_info[index as usize];
        let winding = self.tri_winding[index as usize];
        TriangleData {
            positions: [v0, v1, v2],
            vertices: info.vertices,
            normals: info.vertices.map(|i| self.normals[i as usize]),
            n_face: if info.flipped { -winding } else { winding },
            object: info.object,
            material: info.material,
        }
    }

    /// World position and unit normal of mesh vertex `i` (indices as in [`TriangleData::vertices`]).
    pub fn vertex(&self, i: u32) -> (Vec3A, Vec3A) {
        (self.positions[i as usize], self.normals[i as usize])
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
        if let Some(tris) = &self.tri_bvh {
            scratch.tri_hits.clear();
            scratch.tri_hits.resize(rays.len(), None);
            tris.closest_all(rays, &mut scratch.tri_hits, &mut scratch.packets);
            for (o, h) in out.iter_mut().zip(&scratch.tri_hits) {
                *o = h.map(triangle_hit);
            }
        }
        for (ray, best) in rays.iter().zip(out.iter_mut()) {
            self.intersect_rest(ray, f32::INFINITY, best);
        }
    }

    /// The closest hit along `ray` (unit direction) in `(0, t_max)`.
    pub fn intersect(&self, ray: &Ray, t_max: f32) -> Option<Hit> {
        // 1. Triangles (watertight test).
        let mut best = self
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
        if let Some(bvh) = &self.sphere_bvh {
            let spheres = &self.spheres;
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
        for (i, pl) in self.planes.iter().enumerate() {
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
        if let Some(bvh) = &self.sphere_bvh {
            let spheres = &self.spheres;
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
        let tris = self.tri_bvh.as_ref()?;
        tris.any(ray, t_max, |id| self.blocks(id, ray.dir, exits_of))
    }

    /// The first plane that blocks `ray` in `(0, t_max)`.
    #[inline]
    fn plane_occluder(&self, ray: &Ray, t_max: f32) -> Option<u32> {
        self.planes
            .iter()
            .find(|pl| geometry::intersect_plane(ray, pl.point, pl.normal, t_max).is_some())
            .map(|pl| pl.object)
    }

    /// Whether triangle `id`, met by a ray along `dir`, blocks it: always, except where the ray
    /// leaves object `exits_of` through it (see [`Scene::occluder_ignoring_exits`]). Names the object.
    #[inline(always)]
    fn blocks(&self, id: usize, dir: Vec3A, exits_of: Option<u32>) -> Option<u32> {
        let i = &self.tri_info[id];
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
        if self.sphere_bvh.is_some() {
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
        let Some(tris) = &self.tri_bvh else { return };
        tris.any_all(
            &scratch.todo,
            |k| (queries[k].ray, queries[k].t_max),
            |k, id| self.blocks(id, queries[k].ray.dir, queries[k].exits_of),
            out,
            &mut scratch.packets,
        );
    }

    /// The surface point of a hit, with its error bound and both normals.
    pub fn surface(&self, ray: &Ray, hit: &Hit) -> SurfacePoint {
        match hit.prim {
            Prim::Triangle { index, b } => {
                let [v0, v1, v2] = self.tri(index);
                let info = &self.tri_info[index as usize];
                // Barycentric interpolation: error bounded by γ7 Σ|b_i v_i| (pbrt-v4, §6.8).
                let p = v0 * b[0] + v1 * b[1] + v2 * b[2];
                let p_error = (v0 * b[0]).abs() + (v1 * b[1]).abs() + (v2 * b[2]).abs();
                let p_error = p_error * (2.0 * gamma(7));
                let n_face = self.tri_winding[index as usize];
                let [i0, i1, i2] = info.vertices.map(|i| self.normals[i as usize]);
                let n_shade = (i0 * b[0] + i1 * b[1] + i2 * b[2])
                    .try_normalize()
                    .unwrap_or(n_face);
                let n_geom = if n_face.dot(n_shade) < 0.0 {
                    -n_face
                } else {
                    n_face
                };
                SurfacePoint {
                    p,
                    p_error,
                    n_geom,
                    n_shade,
                    object: info.object,
                    material: info.material,
                    prim: hit.prim,
                }
            }
            Prim::Sphere { index } => {
                let s = &self.spheres[index as usize];
                let hit_p = ray.at(hit.t);
                let n = (hit_p - s.center).try_normalize().unwrap_or(Vec3A::Y);
                // Re-project onto the sphere; the error is then a few ulps of |c| + r.
                let p = s.center + n * s.radius;
                let p_error = (s.center.abs() + (n * s.radius).abs()) * (2.0 * gamma(6));
                SurfacePoint {
                    p,
                    p_error,
                    n_geom: n,
                    n_shade: n,
                    object: s.object,
                    material: s.material,
                    prim: hit.prim,
                }
            }
            Prim::Plane { index } => {
                let pl = &self.planes[index as usize];
                let hit_p = ray.at(hit.t);
                // Re-project onto the plane to drop the error of o + t·d along the normal.
                let p = hit_p - pl.normal * pl.normal.dot(hit_p - pl.point);
                let p_error = (p.abs() + pl.point.abs()) * (2.0 * gamma(6));
                SurfacePoint {
                    p,
                    p_error,
                    n_geom: pl.normal,
                    n_shade: pl.normal,
                    object: pl.object,
                    material: pl.material,
                    prim: hit.prim,
                }
            }
        }
    }
}

/// Largest world coordinate of a sphere's bounds or a mesh vertex: far inside f32's range, so that
/// extents, differences and squares stay finite (obvhs's CWBVH build panics on infinite bounds).
const MAX_COORD: f32 = 1e18;

fn out_of_range() -> String {
    "world-space coordinates must lie within ±1e18 (after scale, rotate, translate)".into()
}

/// Object-to-world transform with its normal matrix.
struct Transform {
    m: Affine3A,
    normal_matrix: Mat3A,
    scale: Vec3A,
}

fn transform(o: &ObjectDesc) -> std::result::Result<Transform, String> {
    let scale = match o.scale {
        None => Vec3::ONE,
        Some(ScaleDesc::Uniform(s)) => Vec3::splat(s),
        Some(ScaleDesc::PerAxis(s)) => Vec3::from(s),
    };
    if !scale.is_finite() || scale.cmpeq(Vec3::ZERO).any() {
        return Err(format!("scale must be finite and non-zero, got {scale}"));
    }
    let r = o.rotate.map(v3).unwrap_or(Vec3A::ZERO);
    let rotation = Quat::from_rotation_z(r.z.to_radians())
        * Quat::from_rotation_y(r.y.to_radians())
        * Quat::from_rotation_x(r.x.to_radians());
    let translation = o.translate.map(v3).unwrap_or(Vec3A::ZERO);
    let m = Affine3A::from_scale_rotation_translation(scale, rotation, translation.into());
    let normal_matrix = m.matrix3.inverse().transpose();
    Ok(Transform {
        m,
        normal_matrix,
        scale: scale.into(),
    })
}

/// Rejects keys that belong to other object kinds.
fn only(o: &ObjectDesc, allowed: &[&str]) -> std::result::Result<(), String> {
    let present = [
        ("center", o.center.is_some()),
        ("radius", o.radius.is_some()),
        ("point", o.point.is_some()),
        ("normal", o.normal.is_some()),
        ("file", o.file.is_some()),
    ];
    for (key, is) in present {
        if is && !allowed.contains(&key) {
            return Err(format!(
                "key `{key}` does not apply to kind = \"{}\"",
                object_kind_name(o.kind)
            ));
        }
    }
    Ok(())
}

fn object_kind_name(k: ObjectKindDesc) -> &'static str {
    match k {
        ObjectKindDesc::Sphere => "sphere",
        ObjectKindDesc::Plane => "plane",
        ObjectKindDesc::Mesh => "mesh",
    }
}

fn compile_light(l: &LightDesc, eye: Vec3A) -> std::result::Result<Light, String> {
    let kind_name = match l.kind {
        LightKindDesc::Directional => "directional",
        LightKindDesc::Point => "point",
        LightKindDesc::Spot => "spot",
        LightKindDesc::Headlight => "headlight",
    };
    let allowed: &[&str] = match l.kind {
        LightKindDesc::Directional => &["direction"],
        LightKindDesc::Point => &["position", "attenuation"],
        LightKindDesc::Spot => &[
            "position",
            "direction",
            "attenuation",
            "spot_cutoff",
            "spot_exponent",
        ],
        LightKindDesc::Headlight => &["attenuation"],
    };
    let present = [
        ("position", l.position.is_some()),
        ("direction", l.direction.is_some()),
        ("attenuation", l.attenuation.is_some()),
        ("spot_cutoff", l.spot_cutoff.is_some()),
        ("spot_exponent", l.spot_exponent.is_some()),
    ];
    for (key, is) in present {
        if is && !allowed.contains(&key) {
            return Err(format!(
                "key `{key}` does not apply to kind = \"{kind_name}\""
            ));
        }
    }
    let need = |v: Option<Vec3Desc>, key: &str| {
        v.map(v3)
            .ok_or_else(|| format!("kind = \"{kind_name}\" needs `{key}`"))
    };
    let unit = |v: Vec3A, key: &str| {
        v.try_normalize()
            .ok_or_else(|| format!("`{key}` must not be zero-length"))
    };
    let attenuation = match l.attenuation {
        None => [1.0, 0.0, 0.0],
        Some(a) => {
            let a = [a[0].0, a[1].0, a[2].0];
            if a.iter().any(|&x| x < 0.0) || a.iter().all(|&x| x == 0.0) {
                return Err(format!(
                    "attenuation [constant, linear, quadratic] must be ≥ 0 and not all 0, got {a:?}"
                ));
            }
            a
        }
    };
    let kind = match l.kind {
        LightKindDesc::Directional => LightKind::Directional {
            to_light: -unit(need(l.direction, "direction")?, "direction")?,
        },
        LightKindDesc::Point => LightKind::Point {
            position: need(l.position, "position")?,
        },
        LightKindDesc::Headlight => LightKind::Point { position: eye },
        LightKindDesc::Spot => {
            let cutoff = l.spot_cutoff.unwrap_or(Finite(180.0)).0;
            if !((cutoff > 0.0 && cutoff <= 90.0) || cutoff == 180.0) {
                return Err(format!(
                    "spot_cutoff must be in (0, 90] degrees or exactly 180, got {cutoff}"
                ));
            }
            let exponent = l.spot_exponent.unwrap_or(Finite(0.0)).0;
            if exponent < 0.0 {
                return Err(format!("spot_exponent must be ≥ 0, got {exponent}"));
            }
            LightKind::Spot {
                position: need(l.position, "position")?,
                axis: unit(need(l.direction, "direction")?, "direction")?,
                cos_cutoff: cutoff.to_radians().cos(),
                exponent,
                cone: cutoff != 180.0,
            }
        }
    };
    Ok(Light {
        kind,
        ambient: l.ambient.map(v3).unwrap_or(Vec3A::ZERO),
        diffuse: l.diffuse.map(v3).unwrap_or(Vec3A::ONE),
        specular: l.specular.map(v3).unwrap_or(Vec3A::ONE),
        attenuation,
        shadows: l.shadows.unwrap_or(true),
    })
}

fn compile_material(m: &MaterialDesc) -> std::result::Result<Material, String> {
    if m.name.is_empty() {
        return Err("name must not be empty".into());
    }
    let d = Material::default();
    let shininess = m.shininess.map_or(d.shininess, |s| s.0);
    if shininess < 0.0 {
        return Err(format!("shininess must be ≥ 0, got {shininess}"));
    }
    Ok(Material {
        emission: m.emission.map_or(d.emission, v3),
        ambient: m.ambient.map_or(d.ambient, v3),
        diffuse: m.diffuse.map_or(d.diffuse, v3),
        specular: m.specular.map_or(d.specular, v3),
        shininess,
        specular_weight: m.specular_weight,
    })
}

fn v3(v: Vec3Desc) -> Vec3A {
    Vec3A::new(v[0].0, v[1].0, v[2].0)
}

/// Collects world-space primitives, then builds the BVHs.
#[derive(Default)]
struct Builder {
    tris: Vec<[Vec3A; 3]>,
    tri_info: Vec<TriInfo>,
    positions: Vec<Vec3A>,
    normals: Vec<Vec3A>,
    seen: HashSet<[[u32; 3]; 3]>,
    object_shading: Vec<ShadingMode>,
    spheres: Vec<Sphere>,
    planes: Vec<Plane>,
}

impl Builder {
    fn add_mesh(
        &mut self,
        mesh: &TriMesh,
        xf: &Transform,
        object: u32,
        material: impl Fn(u32) -> u32,
        stats: &mut SceneStats,
    ) {
        self.seen.reserve(mesh.triangles.len());
        let base = self.normals.len() as u32;
        let world: Vec<Vec3A> = mesh
            .positions
            .iter()
            .map(|&p| xf.m.transform_point3a(p))
            .collect();
        self.normals.extend(
            mesh.normals
                .iter()
                .map(|&n| (xf.normal_matrix * n).try_normalize().unwrap_or(Vec3A::Y)),
        );
        self.positions.extend_from_slice(&world);
        for (t, &mat) in mesh.triangles.iter().zip(&mesh.material_ids) {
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
            });
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn build(
        self,
        image: ImageSettings,
        camera: Camera,
        lighting: Lighting,
        lights: Vec<Light>,
        materials: Vec<Material>,
        object_count: usize,
        mut stats: SceneStats,
    ) -> Scene {
        // Peak memory: the dedupe set is done with before the BVH build, and the triangles move
        // into obvhs's input in place and back out in BVH order, so at most one copy of them is
        // alive next to the builder's own buffers.
        let Builder {
            tris: unordered,
            tri_info: unordered_info,
            positions,
            normals,
            seen,
            object_shading,
            spheres: unordered_spheres,
            planes,
        } = self;
        drop(seen);
        let (tri_info, tri_bvh) = if unordered.is_empty() {
            (Vec::new(), None::<Triangles>)
        } else {
            // Store primitives in BVH order, so traversal ids index them directly.
            let (bvh, order) = Triangles::build(unordered);
            let info = order.iter().map(|&i| unordered_info[i as usize]).collect();
            (info, Some(bvh))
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
        let tri_winding = (0..stats.triangles)
            .map(|i| {
                let [v0, v1, v2] = tri_bvh.as_ref().map_or([Vec3A::ZERO; 3], |t| t.vertices(i));
                (v1 - v0).cross(v2 - v0).normalize()
            })
            .collect();
        stats.spheres = unordered_spheres.len();
        stats.planes = planes.len();
        Scene {
            image,
            camera,
            lighting,
            lights,
            materials,
            object_count,
            stats,
            object_shading,
            fog: None,
            terminator_fix: true,
            tri_info,
            tri_winding,
            positions,
            normals,
            tri_bvh,
            spheres,
            sphere_bvh,
            planes,
        }
    }
}
