//! Description → compiled scene: [`Scene::compile`] checks every value of a [`SceneFile`] and builds
//! the render objects in one fixed order, each step a function or a block below:
//!
//! 1. image (size, samples, memory);
//! 2. camera; 3. lighting; 4. lights; 5. layers (they need the light count); 6. fog; 7. materials;
//! 8. objects in world coordinates (f64);
//! 9. the render origin, to which the camera, lights and primitives move (in f64, then rounded once);
//! 10. the radiance range; 11. the BVHs ([`crate::scene::primitives`]).
//!
//! Errors name the file, the line of the table and the key. Objects are transformed to world space
//! (scale, then rotate about x, y, z, then translate); triangles and spheres go into two CWBVHs,
//! infinite planes are tested one by one. Triangles (and their shading data) are stored in BVH order,
//! so the traversal callback indexes them directly and no caller sees another order.

use glam::{DAffine3, DMat3, DQuat, DVec3, Mat3A, Vec3, Vec3A};
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use crate::aov::Aov;
use crate::camera::{Camera, Projection};
use crate::description::gltf::GltfFile;
use crate::description::{
    NormalsDesc, ObjectDesc, ObjectKindDesc, Overrides, ScaleDesc, SceneFile, check_kind_keys,
    dvec3, vec3a,
};
use crate::error::{Error, Result};
use crate::fog::Fog;
use crate::lights::{Light, LightKind, Lighting};
use crate::material::{Material, ShadingMode};
use crate::scene::mesh::{NO_MATERIAL, NormalsMode, TriMesh};
use crate::scene::primitives::Builder;
use crate::scene::texture::{ImageCache, MaterialTextures};
use crate::scene::{FAR_EYE, Geometry, GeometryKey, ImageSettings, Scene, SceneStats};
use crate::util::limits;

/// Largest world coordinate of a sphere's bounds or a mesh vertex: far inside f32's range, so that
/// extents, differences and squares stay finite (obvhs's CWBVH build panics on infinite bounds).
const MAX_COORD: f64 = 1e18;

impl Scene {
    /// Loads and compiles a scene file.
    pub fn load(path: &std::path::Path) -> Result<Scene> {
        Scene::load_with(path, &Overrides::default())
    }

    /// Loads a scene file, applies `overrides` to its description, and compiles it.
    pub fn load_with(path: &std::path::Path, overrides: &Overrides) -> Result<Scene> {
        let t0 = Instant::now();
        let file = SceneFile::load_with(path, overrides)?;
        let mut scene = Scene::compile(&file)?;
        scene.stats.load_time = t0.elapsed() - scene.stats.build_time;
        Ok(scene)
    }

    /// Checks every value of the description and builds the render scene.
    pub fn compile(file: &SceneFile) -> Result<Scene> {
        Scene::compile_reusing(file, None)
    }

    /// [`Scene::compile`] for a description that may differ from the one `self` was compiled from:
    /// where its objects (and the material names they use, and the folder their paths are relative
    /// to) are the same, the new scene shares `self`'s primitives and BVHs, and meshes are neither
    /// read nor built again (a mesh is taken as it was read for `self`). Camera, lights, lighting,
    /// materials' values, fog and `[image]` are compiled from `file` as [`Scene::compile`] does, in
    /// the same operations, so the image is the same bit for bit.
    pub fn recompile(&self, file: &SceneFile) -> Result<Scene> {
        Scene::compile_reusing(file, Some(self))
    }

    /// Whether [`Scene::recompile`] of `file` would share this scene's primitives.
    pub fn same_geometry(&self, file: &SceneFile) -> bool {
        self.geometry.key == GeometryKey::of(file)
    }

    fn compile_reusing(file: &SceneFile, base: Option<&Scene>) -> Result<Scene> {
        let d = &file.desc;
        let mut image = compile_image(file)?;
        let mut camera = Camera::compile(d.camera.get_ref(), image.width, image.height)
            .map_err(|m| table_error(file, d.camera.span().start, "[camera]", m))?;
        let lighting = Lighting {
            global_ambient: vec3a(d.lighting.global_ambient),
            specular_model: d.lighting.specular_model,
            local_viewer: d.lighting.local_viewer,
            two_sided: d.lighting.two_sided,
        };
        let mut lights = compile_lights(file, camera.exact.eye)?;
        image.aovs = Aov::parse_list(d.image.aovs.iter().map(String::as_str), lights.len())
            .map_err(|m| Error::input(&file.path, format!("[image] aovs: {m}")))?;
        let fog = match &d.fog {
            None => None,
            Some(f) => Some(
                Fog::compile(f.get_ref())
                    .map_err(|m| table_error(file, f.span().start, "[fog]", m))?,
            ),
        };
        let (mut materials, mut textures, by_name) = compile_materials(file)?;
        let key = GeometryKey::of(file);
        // Step 8, unless the base has the same objects: they are then taken as compiled there.
        let file_materials = materials.len();
        let (objects, object_shading) = match base.filter(|b| b.geometry.key == key) {
            Some(base) => {
                materials.extend_from_slice(&base.geometry.mesh_materials);
                textures.extend_from_slice(&base.geometry.mesh_textures);
                let shading = d
                    .objects
                    .iter()
                    .map(|o| shading_of(o.get_ref(), image.shading))
                    .collect();
                (Objects::Reused(base), shading)
            }
            None => {
                let (world_objects, shading) =
                    compile_objects(file, &by_name, &mut materials, &mut textures, image.shading)?;
                let bounds = finite_bounds(&world_objects);
                (Objects::Fresh(world_objects, bounds), shading)
            }
        };

        // The render origin, and everything moved to render coordinates (in f64, then rounded).
        let origin = match &objects {
            Objects::Reused(base) => base.origin,
            Objects::Fresh(_, Some(bounds)) => render_origin(*bounds, 1.0),
            // Planes only: moved only where the view lies far away for its size, so that a
            // scene of planes around the world origin keeps the coordinates it was written in.
            Objects::Fresh(world_objects, None) => infinite_bounds(world_objects, camera.exact.eye)
                .map_or(DVec3::ZERO, |b| render_origin(b, FAR_EYE)),
        };
        camera.rebase(origin);
        for light in &mut lights {
            light.rebase(origin);
        }

        // Values whose products leave f32's range (refused before the expensive build).
        check_radiance(
            &file.path,
            &lights,
            &materials,
            lighting.global_ambient,
            image.samples,
        )?;

        // Step 11: the primitives and their BVHs, built, or shared with the base.
        let (prims, finite_bounds, stats, geometry) = match objects {
            Objects::Reused(base) => {
                let stats = SceneStats {
                    load_time: Default::default(),
                    build_time: Default::default(),
                    ..base.stats.clone()
                };
                (
                    base.prims.clone(),
                    base.finite_bounds,
                    stats,
                    base.geometry.clone(),
                )
            }
            Objects::Fresh(world_objects, bounds) => {
                let mut stats = SceneStats::default();
                let mut builder = Builder::default();
                place(&mut builder, world_objects, origin, &mut stats);
                let t_build = Instant::now();
                let prims = builder.build(&mut stats);
                stats.build_time = t_build.elapsed();
                // A stop signal abandons the BVH build (accel::bvh): no scene then.
                if crate::util::interrupt::requested() {
                    return Err(Error::Interrupted(
                        "interrupted: nothing was written".into(),
                    ));
                }
                let geometry = Geometry {
                    key,
                    mesh_materials: materials[file_materials..].to_vec(),
                    mesh_textures: textures[file_materials..].to_vec(),
                };
                let bounds = bounds.map(|(lo, hi)| (lo - origin, hi - origin));
                (Arc::new(prims), bounds, stats, Arc::new(geometry))
            }
        };
        let far_eye = is_far_eye(&camera, finite_bounds);
        Ok(Scene {
            image,
            camera,
            lighting,
            lights,
            materials,
            // Kept only where a material has a texture: untextured scenes take no texture branch.
            textures: match textures.iter().all(MaterialTextures::is_empty) {
                true => Vec::new(),
                false => textures,
            },
            object_count: d.objects.len(),
            stats,
            object_shading,
            fog,
            terminator_fix: true,
            origin,
            finite_bounds,
            far_eye,
            prims,
            provenance: file.provenance.clone(),
            geometry,
        })
    }
}

impl GeometryKey {
    fn of(file: &SceneFile) -> GeometryKey {
        GeometryKey {
            objects: file
                .desc
                .objects
                .iter()
                .map(|o| o.get_ref().clone())
                .collect(),
            material_names: file
                .desc
                .materials
                .iter()
                .map(|m| m.get_ref().name.clone())
                .collect(),
            folder: file.path.parent().map(|p| p.to_path_buf()),
        }
    }
}

/// An object's shading method: a mesh's own or the image's default; spheres and planes are Phong.
fn shading_of(desc: &ObjectDesc, default_shading: ShadingMode) -> ShadingMode {
    match desc.kind {
        ObjectKindDesc::Mesh | ObjectKindDesc::Gltf => {
            desc.shading.map_or(default_shading, ShadingMode::from)
        }
        _ => ShadingMode::Phong,
    }
}

/// An error in the table that starts at `offset`: "file: line N: `what`: msg", the key's own line
/// where `msg` names one.
fn table_error(file: &SceneFile, offset: usize, what: &str, msg: String) -> Error {
    Error::input(
        &file.path,
        format!("{}: {what}: {msg}", file.place_in_table(offset, &msg)),
    )
}

/// Step 1: `[image]`, and whether the scene fits in memory. The layers are added in step 5.
fn compile_image(file: &SceneFile) -> Result<ImageSettings> {
    let im = &file.desc.image;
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
    check_scene_memory(file)?;
    Ok(ImageSettings {
        width: im.width,
        height: im.height,
        samples: im.samples,
        background: vec3a(im.background),
        output: im.output.as_deref().map(|o| file.resolve(o)),
        shading: im.shading.into(),
        aovs: Vec::new(),
    })
}

/// Step 4: the `[[light]]` tables, in world coordinates (a headlight sits at `eye`).
fn compile_lights(file: &SceneFile, eye: DVec3) -> Result<Vec<Light>> {
    let lights = &file.desc.lights;
    let mut out = Vec::with_capacity(lights.len());
    for (i, l) in lights.iter().enumerate() {
        out.push(
            Light::compile(l.get_ref(), eye)
                .map_err(|m| table_error(file, l.span().start, &format!("light[{i}]"), m))?,
        );
    }
    Ok(out)
}

/// Step 7: the `[[material]]` tables after OpenGL's default material (index 0), and their indices by
/// name. Meshes append their MTL materials in step 8.
#[allow(clippy::type_complexity)]
fn compile_materials(
    file: &SceneFile,
) -> Result<(Vec<Material>, Vec<MaterialTextures>, HashMap<&str, u32>)> {
    let mut materials = vec![Material::default()];
    let mut textures = vec![MaterialTextures::default()];
    let mut images = ImageCache::with_gltf(file.gltf.as_ref());
    let mut by_name: HashMap<&str, u32> = HashMap::new();
    for (i, m) in file.desc.materials.iter().enumerate() {
        let what = format!("material[{i}]");
        let desc = m.get_ref();
        let mat =
            Material::compile(desc).map_err(|msg| table_error(file, m.span().start, &what, msg))?;
        if by_name
            .insert(desc.name.as_str(), materials.len() as u32)
            .is_some()
        {
            return Err(table_error(
                file,
                m.span().start,
                &what,
                format!("a material named '{}' is defined twice", desc.name),
            ));
        }
        materials.push(mat);
        textures.push(images.material(desc, &|rel| file.resolve(rel))?);
    }
    Ok((materials, textures, by_name))
}

/// An object in world coordinates (f64), before the render origin is known.
#[allow(clippy::large_enum_variant)] // a few per scene, moved once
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
        /// Where the mesh's MTL materials start in the scene's materials.
        first_mtl: u32,
        /// Whether a material of its triangles has a texture (its texture coordinates are kept).
        textured: bool,
    },
}

/// A compile's objects: a base scene's, whose primitives it shares, or its own in world coordinates
/// with their finite bounds.
enum Objects<'a> {
    Reused(&'a Scene),
    Fresh(Vec<WorldObject>, Option<(DVec3, DVec3)>),
}

/// Step 8: the `[[object]]` tables in world coordinates (f64: the render origin depends on all of
/// them), with each object's shading method. Meshes are loaded here; their MTL materials are appended
/// to `materials` unless the object names one.
fn compile_objects(
    file: &SceneFile,
    by_name: &HashMap<&str, u32>,
    materials: &mut Vec<Material>,
    textures: &mut Vec<MaterialTextures>,
    default_shading: ShadingMode,
) -> Result<(Vec<WorldObject>, Vec<ShadingMode>)> {
    let objects = &file.desc.objects;
    let mut world_objects = Vec::with_capacity(objects.len());
    let mut object_shading = Vec::with_capacity(objects.len());
    // Each glTF file read once per compile (the description's own file is read already).
    let mut gltf_files: HashMap<std::path::PathBuf, std::sync::Arc<GltfFile>> = HashMap::new();
    for (i, o) in objects.iter().enumerate() {
        let what = format!("object[{i}]");
        let desc = o.get_ref();
        let e = |m: String| table_error(file, o.span().start, &what, m);
        // A mesh's own file names the error's file; the scene file and the table follow.
        let in_mesh = |msg: String| {
            format!(
                "{msg} (the mesh of {what}, {} line {})",
                file.path.display(),
                file.line_of(o.span().start)
            )
        };
        let material = match &desc.material {
            None => None,
            Some(name) => Some(
                *by_name
                    .get(name.as_str())
                    .ok_or_else(|| e(format!("unknown material '{name}'")))?,
            ),
        };
        let xf = transform(desc).map_err(e)?;
        if !matches!(desc.kind, ObjectKindDesc::Mesh | ObjectKindDesc::Gltf)
            && material.is_some_and(|m| !textures[m as usize].is_empty())
        {
            return Err(e(format!(
                "material '{}' has a texture: textures apply to meshes with texture coordinates",
                desc.material.as_deref().unwrap_or_default()
            )));
        }
        let is_mesh = matches!(desc.kind, ObjectKindDesc::Mesh | ObjectKindDesc::Gltf);
        if desc.shading.is_some() && !is_mesh {
            return Err(e(
                "`shading` applies to meshes only: spheres and planes are always Phong-shaded"
                    .into(),
            ));
        }
        object_shading.push(shading_of(desc, default_shading));
        let missing = |key: &str| e(format!("missing key `{key}`"));
        match desc.kind {
            ObjectKindDesc::Sphere => {
                kind_keys(desc, &["center", "radius"]).map_err(e)?;
                let center = dvec3(desc.center.ok_or_else(|| missing("center"))?);
                let radius = desc.radius.ok_or_else(|| missing("radius"))?.0;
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
                kind_keys(desc, &["point", "normal"]).map_err(e)?;
                let point = dvec3(desc.point.ok_or_else(|| missing("point"))?);
                let normal = dvec3(desc.normal.ok_or_else(|| missing("normal"))?)
                    .try_normalize()
                    .ok_or_else(|| e("normal must not be zero-length".into()))?;
                let normal = (xf.normal_matrix * normal)
                    .try_normalize()
                    .filter(|n| n.as_vec3a().try_normalize().is_some())
                    .ok_or_else(|| e("transformed normal is degenerate".into()))?;
                world_objects.push(WorldObject::Plane {
                    point: xf.m.transform_point3(point),
                    normal,
                    material: material.unwrap_or(0),
                });
            }
            ObjectKindDesc::Gltf => {
                kind_keys(desc, &["file", "mesh", "primitive", "matrix"]).map_err(e)?;
                let rel = desc
                    .file
                    .as_ref()
                    .ok_or_else(|| e("missing key `file` (a .gltf or .glb path)".into()))?;
                let path = file.resolve(rel);
                let gltf = match gltf_files.get(&path) {
                    Some(g) => g.clone(),
                    None => {
                        let g = match &file.gltf {
                            Some(g) if g.path == path => g.clone(),
                            _ => {
                                let g = GltfFile::load(&path).map_err(|err| match err {
                                    Error::Input { file: f, msg } => Error::input(f, in_mesh(msg)),
                                    other => other,
                                })?;
                                g.warn();
                                std::sync::Arc::new(g)
                            }
                        };
                        gltf_files.insert(path.clone(), g.clone());
                        g
                    }
                };
                let mesh = crate::scene::gltf_mesh::tri_mesh(&gltf, desc.mesh, desc.primitive)
                    .map_err(|m| {
                        if m.starts_with('/') {
                            Error::input(&path, in_mesh(m))
                        } else {
                            e(m)
                        }
                    })?;
                let placed = place_mesh(mesh, &xf, material, materials, textures)
                    .ok_or_else(|| Error::input(&path, in_mesh(out_of_range())))?;
                needs_texcoords(&placed).map_err(e)?;
                world_objects.push(placed);
            }
            ObjectKindDesc::Mesh => {
                kind_keys(desc, &["file", "matrix", "normals", "crease_angle"]).map_err(e)?;
                let rel = desc
                    .file
                    .as_ref()
                    .ok_or_else(|| e("missing key `file` (an OBJ path)".into()))?;
                let (normals, crease) = mesh_normals(desc).map_err(e)?;
                let mut mesh = TriMesh::load_obj(&file.resolve(rel)).map_err(|err| match err {
                    Error::Input { file: obj, msg } => Error::input(obj, in_mesh(msg)),
                    other => other,
                })?;
                mesh.apply_normals(normals, crease);
                let placed = place_mesh(mesh, &xf, material, materials, textures)
                    .ok_or_else(|| Error::input(file.resolve(rel), in_mesh(out_of_range())))?;
                needs_texcoords(&placed).map_err(e)?;
                world_objects.push(placed);
            }
        }
    }
    Ok((world_objects, object_shading))
}

/// A loaded mesh (OBJ or glTF) placed in world space: its vertices through the object's transform,
/// `None` where one lies beyond ±MAX_COORD; its own materials are appended to `materials` unless
/// the object names one.
fn place_mesh(
    mesh: TriMesh,
    xf: &Transform,
    material: Option<u32>,
    materials: &mut Vec<Material>,
    textures: &mut Vec<MaterialTextures>,
) -> Option<WorldObject> {
    let world: Vec<DVec3> = mesh
        .exact
        .iter()
        .map(|&p| xf.m.transform_point3(p))
        .collect();
    if !world.iter().all(|p| p.abs().max_element() <= MAX_COORD) {
        return None;
    }
    let first_mtl = materials.len() as u32;
    if material.is_none() {
        materials.extend_from_slice(&mesh.materials);
        textures.resize(first_mtl as usize, MaterialTextures::default());
        textures.extend_from_slice(&mesh.textures);
        textures.resize(materials.len(), MaterialTextures::default());
    }
    let has_texture = |m: u32| !textures[m as usize].is_empty();
    let textured = match material {
        Some(m) => has_texture(m),
        None => {
            !mesh.textures.is_empty()
                && mesh
                    .material_ids
                    .iter()
                    .any(|&id| id != NO_MATERIAL && has_texture(first_mtl + id))
        }
    };
    Some(WorldObject::Mesh {
        mesh,
        world,
        normal_matrix: xf.normal_matrix.as_mat3().into(),
        material,
        first_mtl,
        textured,
    })
}

/// A textured mesh must carry texture coordinates.
fn needs_texcoords(placed: &WorldObject) -> std::result::Result<(), String> {
    match placed {
        WorldObject::Mesh {
            mesh,
            textured: true,
            ..
        } if mesh.texcoords.is_empty() => Err(
            "a material of the mesh has a texture, but the mesh has no texture coordinates (OBJ `vt`, glTF `TEXCOORD_n`)"
                .into(),
        ),
        _ => Ok(()),
    }
}

fn out_of_range() -> String {
    "world-space coordinates must lie within ±1e18 (after scale, rotate, translate)".into()
}

/// Rejects keys that belong to other object kinds.
fn kind_keys(o: &ObjectDesc, allowed: &[&str]) -> std::result::Result<(), String> {
    let present = [
        ("center", o.center.is_some()),
        ("radius", o.radius.is_some()),
        ("point", o.point.is_some()),
        ("normal", o.normal.is_some()),
        ("file", o.file.is_some()),
        ("mesh", o.mesh.is_some()),
        ("primitive", o.primitive.is_some()),
        ("matrix", o.matrix.is_some()),
        ("normals", o.normals.is_some()),
        ("crease_angle", o.crease_angle.is_some()),
    ];
    let kind = match o.kind {
        ObjectKindDesc::Sphere => "sphere",
        ObjectKindDesc::Plane => "plane",
        ObjectKindDesc::Mesh => "mesh",
        ObjectKindDesc::Gltf => "gltf",
    };
    check_kind_keys(&present, allowed, kind)
}

/// A mesh's `normals` and `crease_angle` (degrees, default 180), checked.
fn mesh_normals(o: &ObjectDesc) -> std::result::Result<(NormalsMode, f64), String> {
    let mode = match o.normals.unwrap_or_default() {
        NormalsDesc::File => NormalsMode::File,
        NormalsDesc::Smooth => NormalsMode::Smooth,
        NormalsDesc::Flat => NormalsMode::Flat,
    };
    let Some(c) = o.crease_angle else {
        return Ok((mode, 180.0));
    };
    if mode == NormalsMode::Flat {
        return Err(
            "`crease_angle` does not apply to normals = \"flat\" (every face keeps its own normal)"
                .into(),
        );
    }
    if !(0.0..=180.0).contains(&c.0) {
        return Err(format!(
            "crease_angle must be in [0, 180] degrees, got {}",
            c.0
        ));
    }
    Ok((mode, c.0))
}

/// Object-to-world transform with its normal matrix, in f64 (so that a translation to survey
/// coordinates loses nothing before the render origin is subtracted).
struct Transform {
    m: DAffine3,
    normal_matrix: DMat3,
    scale: DVec3,
}

fn transform(o: &ObjectDesc) -> std::result::Result<Transform, String> {
    if let Some(m) = &o.matrix {
        return matrix_transform(o, m);
    }
    let scale = match o.scale {
        None => DVec3::ONE,
        Some(ScaleDesc::Uniform(s)) => DVec3::splat(s),
        Some(ScaleDesc::PerAxis(s)) => DVec3::from(s),
    };
    let scale32 = scale.as_vec3();
    if !scale32.is_finite() || scale32.cmpeq(Vec3::ZERO).any() {
        return Err(format!("scale must be finite and non-zero, got {scale32}"));
    }
    let r = o.rotate.map(dvec3).unwrap_or(DVec3::ZERO);
    let rotation = DQuat::from_rotation_z(r.z.to_radians())
        * DQuat::from_rotation_y(r.y.to_radians())
        * DQuat::from_rotation_x(r.x.to_radians());
    let translation = o.translate.map(dvec3).unwrap_or(DVec3::ZERO);
    let m = DAffine3::from_scale_rotation_translation(scale, rotation, translation);
    let normal_matrix = m.matrix3.inverse().transpose();
    Ok(Transform {
        m,
        normal_matrix,
        scale,
    })
}

/// `matrix = [16 numbers]`, column-major; its last row must be 0, 0, 0, 1 and its 3×3 part
/// invertible.
fn matrix_transform(
    o: &ObjectDesc,
    m: &[crate::description::Finite],
) -> std::result::Result<Transform, String> {
    if o.scale.is_some() || o.rotate.is_some() || o.translate.is_some() {
        return Err("`matrix` replaces scale, rotate and translate; give one or the other".into());
    }
    if m.len() != 16 {
        return Err(format!(
            "matrix must have 16 numbers (column-major 4×4), got {}",
            m.len()
        ));
    }
    let a: Vec<f64> = m.iter().map(|x| x.0).collect();
    if a[3] != 0.0 || a[7] != 0.0 || a[11] != 0.0 || a[15] != 1.0 {
        return Err(
            "matrix must be affine: its last row (elements 4, 8, 12, 16) must be 0, 0, 0, 1".into(),
        );
    }
    let m4 = glam::DMat4::from_cols_slice(&a);
    let m = DAffine3::from_mat4(m4);
    let det = m.matrix3.determinant();
    if !(det.abs() > 0.0) || !(det as f32).is_normal() {
        return Err(format!(
            "matrix's 3×3 part must be invertible, its determinant is {det:e}"
        ));
    }
    let normal_matrix = m.matrix3.inverse().transpose();
    Ok(Transform {
        m,
        normal_matrix,
        scale: DVec3::new(
            m.matrix3.x_axis.length(),
            m.matrix3.y_axis.length(),
            m.matrix3.z_axis.length(),
        ),
    })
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

/// Without finite geometry, what the image shows of the planes: the bounds (f64, world coordinates)
/// of the eye and its feet on each plane, where the primary rays meet the planes nearest. `None`
/// without planes (nothing is hit, nothing to place).
fn infinite_bounds(objects: &[WorldObject], eye: DVec3) -> Option<(DVec3, DVec3)> {
    let feet = objects.iter().filter_map(|o| match o {
        WorldObject::Plane { point, normal, .. } => Some(eye - *normal * normal.dot(eye - *point)),
        _ => None,
    });
    let (mut lo, mut hi, mut any) = (eye, eye, false);
    for f in feet {
        (lo, hi, any) = (lo.min(f), hi.max(f), true);
    }
    any.then_some((lo, hi))
}

/// Step 9: the render origin: the centre of the bounds of the finite geometry (or, without any,
/// of the eye and its feet on the planes) where that centre lies farther from the world origin than
/// `far` times the bounds' half extent (a scene placed away from the origin, say in survey
/// coordinates), else the world origin itself (then nothing moves, and a scene built around the
/// origin renders in the coordinates it was written in).
fn render_origin((lo, hi): (DVec3, DVec3), far: f64) -> DVec3 {
    let centre = (lo + hi) * 0.5;
    let half = ((hi - lo) * 0.5).max_element();
    if centre.abs().max_element() <= half * far {
        DVec3::ZERO
    } else {
        centre
    }
}

/// Whether primary rays may need moving ([`Scene::primary_ray`]): the eye is farther than
/// [`FAR_EYE`] bounds-sizes from the bounds (render coordinates); always for orthographic cameras.
fn is_far_eye(camera: &Camera, bounds: Option<(DVec3, DVec3)>) -> bool {
    match (bounds, camera.projection) {
        (None, _) => false,
        (Some(_), Projection::Orthographic { .. }) => true,
        (Some((lo, hi)), Projection::Perspective { .. }) => {
            let e = camera.exact.eye;
            let outside = (lo - e).max(e - hi).max(DVec3::ZERO);
            outside.length() > FAR_EYE * (hi - lo).length()
        }
    }
}

/// Step 9 (end): moves each object by `-origin` in f64 and adds it to `builder`, which rounds it to
/// f32; object `i` keeps index `i`.
fn place(builder: &mut Builder, objects: Vec<WorldObject>, origin: DVec3, stats: &mut SceneStats) {
    for (i, wo) in objects.into_iter().enumerate() {
        let object = i as u32;
        match wo {
            WorldObject::Sphere {
                center,
                radius,
                material,
            } => {
                builder.add_sphere(center - origin, radius, object, material);
            }
            WorldObject::Plane {
                point,
                normal,
                material,
            } => {
                // Stored by the foot of the origin on it: its f32 point is then as near the
                // render origin as the plane itself, whatever point the file named.
                builder.add_plane(
                    normal * normal.dot(point - origin),
                    normal,
                    object,
                    material,
                );
            }
            WorldObject::Mesh {
                mesh,
                world,
                normal_matrix,
                material,
                first_mtl,
                textured,
            } => {
                let pick = |id: u32| match material {
                    Some(m) => m,
                    None if id == NO_MATERIAL => 0,
                    None => first_mtl + id,
                };
                let world: Vec<Vec3A> = world.iter().map(|&p| (p - origin).as_vec3a()).collect();
                builder.add_mesh(&mesh, &world, normal_matrix, object, pick, textured, stats);
            }
        }
    }
}

/// Refuses a scene whose image buffers (with the layers the file asks for) and meshes (by the size of
/// their OBJ files) need more memory than the process can get. Commands that add layers or a PNG
/// check again with [`image_bytes`].
fn check_scene_memory(file: &SceneFile) -> Result<()> {
    let d = &file.desc;
    let im = &d.image;
    let layer_channels: usize = Aov::parse_list(im.aovs.iter().map(String::as_str), d.lights.len())
        .map(|list| list.iter().map(|a| a.channels().len()).sum())
        .unwrap_or(0);
    let mut obj_bytes = 0u64;
    for o in &d.objects {
        if let Some(rel) = &o.get_ref().file
            && let Ok(meta) = std::fs::metadata(file.resolve(rel))
            && meta.is_file()
        {
            // A gzipped OBJ is read as text of about 3–5 times its size (the shipped models: 2.9×
            // and 4.8×).
            let gz = rel.to_ascii_lowercase().ends_with(".gz");
            let text = if gz {
                meta.len().saturating_mul(5)
            } else {
                meta.len()
            };
            obj_bytes = obj_bytes.saturating_add(text);
        }
    }
    let need = limits::image_bytes(im.width, im.height, layer_channels, false)
        .saturating_add(limits::mesh_bytes(obj_bytes));
    let what = if obj_bytes > 0 {
        format!(
            "[image] {}x{} with {layer_channels} layer channels and {} of OBJ files",
            im.width,
            im.height,
            limits::human(obj_bytes)
        )
    } else {
        format!(
            "[image] {}x{} with {layer_channels} layer channels",
            im.width, im.height
        )
    };
    limits::check_memory(&file.path, &what, need)
}

/// Refuses a scene whose lighting must overflow f32 somewhere: a light's attenuation `1/constant`
/// beyond f32's range (e.g. `attenuation = [1e-45, 0, 0]`), or a material under a light whose colour
/// products, or whose largest possible pixel sum over all samples, leave it (colours near 3e38). The
/// bound per channel, in f64, for material m: |e_m| + |a_m·a_g| + Σ_l A_l·(|a_m·a_l| + |d_m·d_l| +
/// |s_m·s_l|), with A_l = 1/constant the largest attenuation (n·l, (n·h)^s and the spot factor are at
/// most 1), times the samples summed per pixel. A light with constant = 0 has no finite bound (it
/// grows without limit near the light): its overflow cannot be predicted, and is reported after the
/// render by a count of non-finite pixels instead.
fn check_radiance(
    file: &Path,
    lights: &[Light],
    materials: &[Material],
    global_ambient: glam::Vec3A,
    samples: u32,
) -> Result<()> {
    let max = f32::MAX as f64;
    let v = |x: glam::Vec3A| [x.x as f64, x.y as f64, x.z as f64].map(f64::abs);
    let mut peak_att = Vec::with_capacity(lights.len());
    for (i, l) in lights.iter().enumerate() {
        let [c, lin, quad] = l.attenuation.map(|x| x as f64);
        let is_directional = matches!(l.kind, LightKind::Directional { .. });
        let a = if is_directional || (lin == 0.0 && quad == 0.0 && c == 1.0) {
            Some(1.0)
        } else if c > 0.0 {
            Some(1.0 / c)
        } else {
            None
        };
        if let Some(a) = a
            && a > max
        {
            return Err(Error::input(
                file,
                format!(
                    "light[{i}]: attenuation constant {c:e} makes the light's factor 1/constant = {a:e}, beyond f32's range ({max:e}): every lit pixel would be infinite"
                ),
            ));
        }
        peak_att.push(a);
    }
    let g = v(global_ambient);
    for (m_index, m) in materials.iter().enumerate() {
        let (e, am, dm, sm) = (v(m.emission), v(m.ambient), v(m.diffuse), v(m.specular));
        for ch in 0..3 {
            let mut bound = e[ch] + am[ch] * g[ch];
            for (i, l) in lights.iter().enumerate() {
                let (al, dl, sl) = (v(l.ambient), v(l.diffuse), v(l.specular));
                let term = am[ch] * al[ch] + dm[ch] * dl[ch] + sm[ch] * sl[ch];
                let what = if m_index == 0 {
                    "the default material".to_string()
                } else {
                    format!("material {m_index}")
                };
                if term > max {
                    return Err(Error::input(
                        file,
                        format!(
                            "{what} lit by light[{i}]: colour products reach {term:e}, beyond f32's range ({max:e}): its pixels would be infinite"
                        ),
                    ));
                }
                bound += peak_att[i].unwrap_or(0.0) * term;
            }
            if bound * samples as f64 > max {
                return Err(Error::input(
                    file,
                    format!(
                        "material {m_index}: its pixels can reach {bound:e} per sample, {:e} summed over {samples} samples, beyond f32's range ({max:e}): lower the colours",
                        bound * samples as f64
                    ),
                ));
            }
        }
    }
    Ok(())
}
