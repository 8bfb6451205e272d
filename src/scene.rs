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

use glam::{DAffine3, DMat3, DQuat, DVec3, Mat3A, Vec3, Vec3A};
use std::collections::{HashMap, HashSet};
use std::time::{Duration, Instant};

use crate::accel::{Boxes, Kernel, PacketScratch, Triangles};
use crate::aov::Aov;
use crate::camera::{Camera, Projection};
use crate::error::{Error, Result};
use crate::fog::Fog;
use crate::geometry::{self, ExactRay, Hit, Prim, Ray, SurfacePoint, gamma};
use crate::lights::{Light, LightExact, LightKind};
use crate::material::{Material, ShadingMode};
use crate::mesh::{NO_MATERIAL, TriMesh};
use crate::scene_file::{
    Finite, LightDesc, LightKindDesc, MaterialDesc, ObjectDesc, ObjectKindDesc, ProjectionDesc,
    ScaleDesc, SceneFile, Vec3Desc,
};
use crate::shading::Lighting;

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
    /// Centre and radius in f64 (render coordinates), for hit points and normals.
    center64: DVec3,
    radius64: f64,
}

#[derive(Clone, Copy, Debug)]
struct Plane {
    point: Vec3A,
    normal: Vec3A,
    object: u32,
    material: u32,
    /// Point and unit normal in f64 (render coordinates), for hit points.
    point64: DVec3,
    normal64: DVec3,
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
    /// The render origin: world coordinates = render coordinates + `origin`. Every position inside
    /// the compiled scene (camera, lights, primitives, hit points) is in render coordinates.
    pub origin: DVec3,
    /// Bounds of the spheres and mesh vertices in render coordinates (f64), where a far camera's
    /// primary rays start ([`Scene::primary_ray`]).
    finite_bounds: Option<(DVec3, DVec3)>,
    /// Whether primary rays may need moving: the eye is farther than [`FAR_EYE`] bounds-sizes from
    /// the bounds (always checked per ray for orthographic cameras).
    far_eye: bool,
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
        let (projection, half_extent) = match cam.projection {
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
                (
                    Projection::Perspective {
                        tan_half_fov: (fov.to_radians() * 0.5).tan() as f32,
                    },
                    (fov.to_radians() * 0.5).tan(),
                )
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
                if !((h as f32) > 0.0) {
                    return Err(cam_err(format!("height must be > 0, got {h}")));
                }
                (
                    Projection::Orthographic {
                        half_height: (0.5 * h) as f32,
                    },
                    0.5 * h,
                )
            }
        };
        let mut camera = Camera::new_f64(
            v3d(cam.eye),
            v3d(cam.look_at),
            v3d(cam.up),
            projection,
            im.width,
            im.height,
        )
        .map_err(cam_err)?;
        camera.set_exact_extent(half_extent);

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
                compile_light(l.get_ref(), camera.exact.eye)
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

        // Objects, in world coordinates and f64 first: the render origin depends on all of them.
        let mut b = Builder::default();
        let mut stats = SceneStats::default();
        let mut world_objects: Vec<WorldObject> = Vec::with_capacity(d.objects.len());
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
                    let center = v3d(desc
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
                    let (center, radius) = (xf.m.transform_point3(center), radius * s.x);
                    if !((center.abs() + radius).max_element() <= MAX_COORD) {
                        return Err(e(out_of_range()));
                    }
                    if !((radius as f32) > 0.0) {
                        return Err(e(format!(
                            "radius {radius:e} (after scale) is too small for 32-bit floats"
                        )));
                    }
                    world_objects.push(WorldObject::Sphere {
                        center,
                        radius,
                        material: material.unwrap_or(0),
                    });
                }
                ObjectKindDesc::Plane => {
                    only(desc, &["point", "normal"]).map_err(e)?;
                    let point = v3d(desc.point.ok_or_else(|| e("missing key `point`".into()))?);
                    let normal = v3d(desc
                        .normal
                        .ok_or_else(|| e("missing key `normal`".into()))?)
                    .try_normalize()
                    .ok_or_else(|| e("normal must not be zero-length".into()))?;
                    let normal = (xf.normal_matrix * normal)
                        .try_normalize()
                        .filter(|n| n.as_vec3a().try_normalize().is_some())
                        .ok_or_else(|| e("transformed normal is degenerate".into()))?;
                    let point = xf.m.transform_point3(point);
                    world_objects.push(WorldObject::Plane {
                        point,
                        normal,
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
                    let world: Vec<DVec3> = mesh
                        .exact
                        .iter()
                        .map(|&p| xf.m.transform_point3(p))
                        .collect();
                    if !world.iter().all(|p| p.abs().max_element() <= MAX_COORD) {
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
                    world_objects.push(WorldObject::Mesh {
                        mesh,
                        world,
                        normal_matrix: xf.normal_matrix.as_mat3().into(),
                        material,
                        first_mtl,
                    });
                }
            }
        }

        // The render origin, and everything moved to render coordinates (in f64, then rounded).
        let bounds = finite_bounds(&world_objects);
        let origin = render_origin(bounds);
        camera.rebase(origin);
        for light in &mut lights {
            rebase_light(light, origin);
        }
        for (i, wo) in world_objects.into_iter().enumerate() {
            match wo {
                WorldObject::Sphere {
                    center,
                    radius,
                    material,
                } => {
                    let center = center - origin;
                    b.spheres.push(Sphere {
                        center: center.as_vec3a(),
                        radius: radius as f32,
                        object: i as u32,
                        material,
                        center64: center,
                        radius64: radius,
                    });
                }
                WorldObject::Plane {
                    point,
                    normal,
                    material,
                } => {
                    let point = point - origin;
                    b.planes.push(Plane {
                        point: point.as_vec3a(),
                        normal: normal.as_vec3a(),
                        object: i as u32,
                        material,
                        point64: point,
                        normal64: normal,
                    });
                }
                WorldObject::Mesh {
                    mesh,
                    world,
                    normal_matrix,
                    material,
                    first_mtl,
                } => {
                    let pick = |id: u32| match material {
                        Some(m) => m,
                        None if id == NO_MATERIAL => 0,
                        None => first_mtl + id,
                    };
                    let world: Vec<Vec3A> =
                        world.iter().map(|&p| (p - origin).as_vec3a()).collect();
                    b.add_mesh(&mesh, &world, normal_matrix, i as u32, pick, &mut stats);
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
        scene.origin = origin;
        scene.finite_bounds = bounds.map(|(lo, hi)| (lo - origin, hi - origin));
        scene.far_eye = match (scene.finite_bounds, scene.camera.projection) {
            (None, _) => false,
            (Some(_), Projection::Orthographic { .. }) => true,
            (Some((lo, hi)), Projection::Perspective { .. }) => {
                let e = scene.camera.exact.eye;
                let outside = (lo - e).max(e - hi).max(DVec3::ZERO);
                outside.length() > FAR_EYE * (hi - lo).length()
            }
        };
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

    /// The surface point of a hit, with its error bound and both normals. The point comes from the
    /// primitive, in f64: barycentric interpolation of the triangle's vertices, or the f32 ray met
    /// with the f64 sphere or plane; `p` is its rounding.
    pub fn surface(&self, ray: &Ray, hit: &Hit) -> SurfacePoint {
        match hit.prim {
            Prim::Triangle { index, b } => {
                let [v0, v1, v2] = self.tri(index);
                let info = &self.tri_info[index as usize];
                // Barycentric interpolation: error bounded by γ7 Σ|b_i v_i| (pbrt-v4, §6.8). In f32:
                // the f32 barycentrics bound what f64 could add, and this is the hot path of meshes.
                let p = v0 * b[0] + v1 * b[1] + v2 * b[2];
                let p64 = p.as_dvec3();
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
                    p64,
                    n_shade64: n_shade.as_dvec3(),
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
                let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
                let t = sphere_t64(o, d, s.center64, s.radius64, hit.t as f64);
                let n64 = (o + d * t - s.center64).try_normalize().unwrap_or(DVec3::Y);
                // On the f64 sphere; the f32 sphere the shadow rays meet is a few ulps of |c| + r
                // away from it, which the bound covers.
                let p64 = s.center64 + n64 * s.radius64;
                let p = p64.as_vec3a();
                let n = n64.as_vec3a();
                let p_error = (s.center.abs() + (n * s.radius).abs()) * (2.0 * gamma(6));
                SurfacePoint {
                    p,
                    p64,
                    n_shade64: n64,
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
                let (o, d) = (ray.origin.as_dvec3(), ray.dir.as_dvec3());
                let den = pl.normal64.dot(d);
                let t = if den != 0.0 {
                    pl.normal64.dot(pl.point64 - o) / den
                } else {
                    hit.t as f64
                };
                let q = o + d * t;
                // Projected onto the f64 plane (drops what is left of the error along the normal).
                let p64 = q - pl.normal64 * pl.normal64.dot(q - pl.point64);
                let p = p64.as_vec3a();
                let p_error = (p.abs() + pl.point.abs()) * (2.0 * gamma(6));
                SurfacePoint {
                    p,
                    p64,
                    n_shade64: pl.normal64,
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

    /// The primary ray through film position `(fx, fy)`: [`Camera::ray64`], and where the eye is far
    /// from the scene (more than 8 times the size of the bounds of its spheres and meshes), its origin
    /// moved in f64 up to one bounds-size before the first thing the ray can meet (the bounds or a
    /// plane), then rounded once. Starting there, the f32 ray's rounding is that of a point near the
    /// scene, not of the far eye. The distance skipped is [`Scene::primary_offset`].
    #[inline]
    pub fn primary_ray(&self, fx: f32, fy: f32) -> Ray {
        self.primary_ray_exact(fx, fy).0
    }

    /// [`Scene::primary_ray`] and the f64 ray it is the rounding of.
    #[inline]
    pub fn primary_ray_exact(&self, fx: f32, fy: f32) -> (Ray, ExactRay) {
        let (o, d) = self.camera.ray64(fx, fy);
        let t0 = self.primary_start(o, d);
        let o = if t0 > 0.0 { o + d * t0 } else { o };
        let ray = Ray {
            origin: o.as_vec3a(),
            dir: d.as_vec3a(),
        };
        (ray, (o, d))
    }

    /// Moves a sphere or plane point to where the f64 ray `exact` (of which the hit's f32 ray is
    /// the rounding) meets the f64 primitive, with its normal; triangles are left as they are.
    #[inline]
    pub fn refine_surface(&self, sp: &mut SurfacePoint, exact: &ExactRay) {
        let (o, d) = *exact;
        match sp.prim {
            Prim::Triangle { .. } => {}
            Prim::Sphere { index } => {
                let s = &self.spheres[index as usize];
                let t = sphere_t64(o, d, s.center64, s.radius64, (sp.p64 - o).dot(d));
                let Some(n64) = (o + d * t - s.center64).try_normalize() else {
                    return;
                };
                sp.p64 = s.center64 + n64 * s.radius64;
                sp.p = sp.p64.as_vec3a();
                sp.n_shade64 = n64;
                sp.n_geom = n64.as_vec3a();
                sp.n_shade = sp.n_geom;
            }
            Prim::Plane { index } => {
                let pl = &self.planes[index as usize];
                let den = pl.normal64.dot(d);
                if den == 0.0 {
                    return;
                }
                let q = o + d * (pl.normal64.dot(pl.point64 - o) / den);
                sp.p64 = q - pl.normal64 * pl.normal64.dot(q - pl.point64);
                sp.p = sp.p64.as_vec3a();
            }
        }
    }

    /// The distance from the camera (the eye, or the film plane of an orthographic camera) to the
    /// origin of a primary ray from [`Scene::primary_ray`]: add it to `t` for distances from the eye.
    #[inline]
    pub fn primary_offset(&self, ray: &Ray) -> f64 {
        if !self.far_eye {
            return 0.0; // the rays leave the (f32) eye itself
        }
        let e = &self.camera.exact;
        let along = match self.camera.projection {
            Projection::Perspective { .. } => ray.dir.as_dvec3(),
            Projection::Orthographic { .. } => e.forward,
        };
        // From the f32 eye, so that a ray that was not moved has offset 0 exactly.
        (ray.origin.as_dvec3() - self.camera.eye.as_dvec3()).dot(along)
    }

    /// Where [`Scene::primary_ray`] starts the ray `o + t·d`: 0, or a `t` short of the scene.
    #[inline]
    fn primary_start(&self, o: DVec3, d: DVec3) -> f64 {
        if !self.far_eye {
            return 0.0;
        }
        let Some((lo, hi)) = self.finite_bounds else {
            return 0.0;
        };
        let size = (hi - lo).length();
        // The slab test against the bounds.
        let inv = d.recip();
        let (a, b) = ((lo - o) * inv, (hi - o) * inv);
        let t_near = a.min(b).max_element();
        let t_far = a.max(b).min_element();
        let mut t_first = if t_near <= t_far && t_far > 0.0 {
            t_near
        } else {
            f64::INFINITY
        };
        for pl in &self.planes {
            let den = pl.normal64.dot(d);
            if den != 0.0 {
                let t = pl.normal64.dot(pl.point64 - o) / den;
                if t > 0.0 && t < t_first {
                    t_first = t;
                }
            }
        }
        if t_first.is_finite() && t_first > FAR_EYE * size {
            t_first - size
        } else {
            0.0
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

/// A primary ray starts nearer the scene where the first thing it can meet is more than this many
/// bounds-sizes away (then the eye's rounding, not the scene's, would dominate the ray's).
const FAR_EYE: f64 = 8.0;

/// Largest world coordinate of a sphere's bounds or a mesh vertex: far inside f32's range, so that
/// extents, differences and squares stay finite (obvhs's CWBVH build panics on infinite bounds).
const MAX_COORD: f64 = 1e18;

fn out_of_range() -> String {
    "world-space coordinates must lie within ±1e18 (after scale, rotate, translate)".into()
}

/// Object-to-world transform with its normal matrix, in f64 (so that a translation to survey
/// coordinates loses nothing before the render origin is subtracted).
struct Transform {
    m: DAffine3,
    normal_matrix: DMat3,
    scale: DVec3,
}

fn transform(o: &ObjectDesc) -> std::result::Result<Transform, String> {
    let scale = match o.scale {
        None => DVec3::ONE,
        Some(ScaleDesc::Uniform(s)) => DVec3::splat(s),
        Some(ScaleDesc::PerAxis(s)) => DVec3::from(s),
    };
    let scale32 = scale.as_vec3();
    if !scale32.is_finite() || scale32.cmpeq(Vec3::ZERO).any() {
        return Err(format!("scale must be finite and non-zero, got {scale32}"));
    }
    let r = o.rotate.map(v3d).unwrap_or(DVec3::ZERO);
    let rotation = DQuat::from_rotation_z(r.z.to_radians())
        * DQuat::from_rotation_y(r.y.to_radians())
        * DQuat::from_rotation_x(r.x.to_radians());
    let translation = o.translate.map(v3d).unwrap_or(DVec3::ZERO);
    let m = DAffine3::from_scale_rotation_translation(scale, rotation, translation);
    let normal_matrix = m.matrix3.inverse().transpose();
    Ok(Transform {
        m,
        normal_matrix,
        scale,
    })
}

/// An object in world coordinates (f64), before the render origin is known.
enum WorldObject {
    Sphere {
        center: DVec3,
        radius: f64,
        material: u32,
    },
    Plane {
        point: DVec3,
        normal: DVec3,
        material: u32,
    },
    Mesh {
        mesh: TriMesh,
        /// The mesh's vertices in world coordinates.
        world: Vec<DVec3>,
        normal_matrix: Mat3A,
        material: Option<u32>,
        first_mtl: u32,
    },
}

/// The world bounds (f64) of the spheres and mesh vertices; `None` without finite geometry.
fn finite_bounds(objects: &[WorldObject]) -> Option<(DVec3, DVec3)> {
    let mut lo = DVec3::INFINITY;
    let mut hi = DVec3::NEG_INFINITY;
    for o in objects {
        match o {
            WorldObject::Sphere { center, radius, .. } => {
                lo = lo.min(center - *radius);
                hi = hi.max(center + *radius);
            }
            WorldObject::Plane { .. } => {}
            WorldObject::Mesh { world, .. } => {
                for &p in world {
                    lo = lo.min(p);
                    hi = hi.max(p);
                }
            }
        }
    }
    (lo.cmple(hi).all()).then_some((lo, hi))
}

/// The render origin: the centre of the finite geometry's bounds where that centre lies farther from
/// the world origin than the bounds' half extent (a scene placed away from the origin, say in survey
/// coordinates), else the world origin itself (then nothing moves, and a scene built around the
/// origin renders in the coordinates it was written in).
fn render_origin(bounds: Option<(DVec3, DVec3)>) -> DVec3 {
    let Some((lo, hi)) = bounds else {
        return DVec3::ZERO;
    };
    let centre = (lo + hi) * 0.5;
    let half = ((hi - lo) * 0.5).max_element();
    if centre.abs().max_element() <= half {
        DVec3::ZERO
    } else {
        centre
    }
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

fn compile_light(l: &LightDesc, eye: DVec3) -> std::result::Result<Light, String> {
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
        v.map(v3d)
            .ok_or_else(|| format!("kind = \"{kind_name}\" needs `{key}`"))
    };
    let unit = |v: DVec3, key: &str| {
        v.try_normalize()
            .filter(|u| u.as_vec3a().try_normalize().is_some())
            .ok_or_else(|| format!("`{key}` must not be zero-length"))
    };
    let attenuation = match l.attenuation {
        None => [1.0, 0.0, 0.0],
        Some(a) => {
            let a = [a[0].f32(), a[1].f32(), a[2].f32()];
            if a.iter().any(|&x| x < 0.0) || a.iter().all(|&x| x == 0.0) {
                return Err(format!(
                    "attenuation [constant, linear, quadratic] must be ≥ 0 and not all 0, got {a:?}"
                ));
            }
            a
        }
    };
    let (kind, exact) = match l.kind {
        LightKindDesc::Directional => {
            let to_light = -unit(need(l.direction, "direction")?, "direction")?;
            (
                LightKind::Directional {
                    to_light: to_light.as_vec3a(),
                },
                LightExact {
                    position: to_light,
                    axis: DVec3::ZERO,
                },
            )
        }
        LightKindDesc::Point | LightKindDesc::Headlight => {
            let position = match l.kind {
                LightKindDesc::Point => need(l.position, "position")?,
                _ => eye,
            };
            (
                LightKind::Point {
                    position: position.as_vec3a(),
                },
                LightExact {
                    position,
                    axis: DVec3::ZERO,
                },
            )
        }
        LightKindDesc::Spot => {
            let cutoff = l.spot_cutoff.unwrap_or(Finite(180.0)).0;
            if !((cutoff > 0.0 && cutoff <= 90.0) || cutoff == 180.0) {
                return Err(format!(
                    "spot_cutoff must be in (0, 90] degrees or exactly 180, got {cutoff}"
                ));
            }
            let exponent = l.spot_exponent.unwrap_or(Finite(0.0)).f32();
            if exponent < 0.0 {
                return Err(format!("spot_exponent must be ≥ 0, got {exponent}"));
            }
            let position = need(l.position, "position")?;
            let axis = unit(need(l.direction, "direction")?, "direction")?;
            (
                LightKind::Spot {
                    position: position.as_vec3a(),
                    axis: axis.as_vec3a(),
                    cos_cutoff: cutoff.to_radians().cos() as f32,
                    exponent,
                    cone: cutoff != 180.0,
                },
                LightExact { position, axis },
            )
        }
    };
    Ok(Light {
        kind,
        ambient: l.ambient.map(v3).unwrap_or(Vec3A::ZERO),
        diffuse: l.diffuse.map(v3).unwrap_or(Vec3A::ONE),
        specular: l.specular.map(v3).unwrap_or(Vec3A::ONE),
        attenuation,
        shadows: l.shadows.unwrap_or(true),
        exact: Some(exact),
    })
}

/// Moves a light into render coordinates: its f64 position by `-origin`, then the f32 one rounded.
fn rebase_light(light: &mut Light, origin: DVec3) {
    let Some(exact) = &mut light.exact else {
        return;
    };
    match &mut light.kind {
        LightKind::Directional { .. } => {}
        LightKind::Point { position } | LightKind::Spot { position, .. } => {
            exact.position -= origin;
            *position = exact.position.as_vec3a();
        }
    }
}

fn compile_material(m: &MaterialDesc) -> std::result::Result<Material, String> {
    if m.name.is_empty() {
        return Err("name must not be empty".into());
    }
    let d = Material::default();
    let shininess = m.shininess.map_or(d.shininess, |s| s.f32());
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

fn v3d(v: Vec3Desc) -> DVec3 {
    DVec3::new(v[0].0, v[1].0, v[2].0)
}

fn v3(v: Vec3Desc) -> Vec3A {
    v3d(v).as_vec3a()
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
    /// Adds `mesh` with its vertices already in render coordinates (`world`, one per position).
    fn add_mesh(
        &mut self,
        mesh: &TriMesh,
        world: &[Vec3A],
        normal_matrix: Mat3A,
        object: u32,
        material: impl Fn(u32) -> u32,
        stats: &mut SceneStats,
    ) {
        self.seen.reserve(mesh.triangles.len());
        let base = self.normals.len() as u32;
        self.normals.extend(
            mesh.normals
                .iter()
                .map(|&n| (normal_matrix * n).try_normalize().unwrap_or(Vec3A::Y)),
        );
        self.positions.extend_from_slice(world);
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
            origin: DVec3::ZERO,
            finite_bounds: None,
            far_eye: false,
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
