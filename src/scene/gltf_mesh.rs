//! A glTF object's triangles as a [`TriMesh`]: one primitive, one mesh, or the file's whole default
//! scene (each node's world matrix applied in f64), with the file's materials mapped to GL's.
//!
//! Normals: the file's `NORMAL` (through each node's normal matrix), unit; a zero one gets the
//! area-weighted normal of the faces around its position. A primitive without `NORMAL` is flat, as
//! the glTF specification requires: its triangles get their own vertices carrying the face normal.

use glam::{DMat3, DMat4, DVec3, Vec3A};

use crate::description::gltf::{GltfFile, Primitive, describe};
use crate::description::{Finite, MaterialDesc, SpecularWeight};
use crate::error::Error;
use crate::material::Material;
use crate::scene::mesh::{TriMesh, area_weighted_normals};
use crate::scene::texture::{Filter, ImageCache, MaterialTextures, Sampler, Texture, Wrap};

/// The triangles of `mesh` (its primitive `primitive`, or all), or of the whole default scene when
/// `mesh` is `None`. Errors: a message for the object's table, or (starting with `/`) one about a
/// place in the file.
pub fn tri_mesh(
    file: &GltfFile,
    mesh: Option<u32>,
    primitive: Option<u32>,
) -> Result<TriMesh, String> {
    let mut parts: Vec<(&Primitive, Option<DMat4>)> = Vec::new();
    match mesh {
        Some(m) => {
            let prims = file
                .meshes
                .get(m as usize)
                .ok_or_else(|| format!("mesh = {m}: the file has {} meshes", file.meshes.len()))?;
            match primitive {
                Some(p) => {
                    let prim = prims.get(p as usize).ok_or_else(|| {
                        format!("primitive = {p}: mesh {m} has {} primitives", prims.len())
                    })?;
                    let prim = prim.as_ref().ok_or_else(|| {
                        format!("primitive = {p}: primitive {p} of mesh {m} is points or lines")
                    })?;
                    parts.push((prim, None));
                }
                None => parts.extend(prims.iter().flatten().map(|p| (p, None))),
            }
        }
        None => {
            if primitive.is_some() {
                return Err("`primitive` needs `mesh`".into());
            }
            for placed in &file.nodes {
                if let Some(m) = file.node_mesh(placed.node) {
                    parts.extend(
                        file.meshes[m]
                            .iter()
                            .flatten()
                            .map(|p| (p, Some(placed.world))),
                    );
                }
            }
        }
    }
    // Through the description's type, as the printed `[[material]]` tables are compiled.
    let descs = describe::materials(file);
    let default = (descs.len() - 1) as u32;
    let materials = descs
        .iter()
        .map(|(name, m)| {
            let v = |c: [f64; 3]| Some(c.map(Finite));
            Material::compile(&MaterialDesc {
                name: name.clone(),
                emission: v(m.emission),
                ambient: v(m.ambient),
                diffuse: v(m.diffuse),
                specular: v(m.specular),
                shininess: Some(Finite(m.shininess)),
                specular_weight: SpecularWeight::Constant,
                diffuse_texture: None,
                emission_texture: None,
                wrap_s: None,
                wrap_t: None,
                filter: None,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    // The textures, as the printed tables' `diffuse_texture = { file, image }` compile them.
    let mut cache = ImageCache::default();
    let mut textures = Vec::new();
    for t in describe::material_textures(file) {
        let wrap = |w: &str| match w {
            "CLAMP_TO_EDGE" => Wrap::ClampToEdge,
            "MIRRORED_REPEAT" => Wrap::MirroredRepeat,
            _ => Wrap::Repeat,
        };
        let sampler = Sampler {
            wrap_s: wrap(t.wrap_s),
            wrap_t: wrap(t.wrap_t),
            filter: if t.nearest {
                Filter::Nearest
            } else {
                Filter::Linear
            },
        };
        let mut texture = |image: Option<u32>| -> Result<Option<Texture>, String> {
            image
                .map(|k| {
                    let image = cache.gltf_image(file, k).map_err(|e| match e {
                        Error::Input { msg, .. } => msg,
                        other => other.to_string(),
                    })?;
                    Ok(Texture { image, sampler })
                })
                .transpose()
        };
        textures.push(MaterialTextures {
            diffuse: texture(t.diffuse)?,
            emission: texture(t.emission)?,
        });
    }
    if textures.iter().all(MaterialTextures::is_empty) {
        textures.clear();
    }
    let mut out = TriMesh {
        materials,
        textures,
        ..TriMesh::default()
    };
    let mut given: Vec<bool> = Vec::new();
    for (prim, world) in parts {
        let material = prim.material.map_or(default, |m| m as u32);
        let normal_matrix = world.map(|w| DMat3::from_mat4(w).inverse().transpose());
        let place = |p: DVec3| world.map_or(p, |w| w.transform_point3(p));
        let base = out.exact.len() as u32;
        // Texture coordinates stay one per vertex: zero for primitives without them.
        if !prim.texcoords.is_empty() {
            out.texcoords.resize(out.exact.len(), [0.0; 2]);
        }
        if prim.normals.is_empty() {
            // Flat: three vertices of its own per triangle, with the face normal.
            for t in &prim.triangles {
                let [a, b, c] = t.map(|i| place(prim.positions[i as usize]));
                let n = (b - a).cross(c - a).normalize_or_zero().as_vec3a();
                let n = n.try_normalize();
                let k = out.exact.len() as u32;
                for (corner, p) in [a, b, c].into_iter().enumerate() {
                    if !prim.texcoords.is_empty() {
                        out.texcoords.push(prim.texcoords[t[corner] as usize]);
                    }
                    out.exact.push(p);
                    out.positions.push(p.as_vec3a());
                    out.normals.push(n.unwrap_or(Vec3A::ZERO));
                    given.push(n.is_some());
                }
                out.triangles.push([k, k + 1, k + 2]);
                out.material_ids.push(material);
            }
            continue;
        }
        if !prim.texcoords.is_empty() {
            out.texcoords.extend_from_slice(&prim.texcoords);
        }
        for (i, &p) in prim.positions.iter().enumerate() {
            let p = place(p);
            out.exact.push(p);
            out.positions.push(p.as_vec3a());
            let n = prim.normals[i];
            let n = match normal_matrix {
                Some(nm) => (nm * n.as_dvec3()).as_vec3a(),
                None => n,
            };
            let n = n.try_normalize();
            out.normals.push(n.unwrap_or(Vec3A::ZERO));
            given.push(n.is_some());
        }
        for t in &prim.triangles {
            out.triangles.push(t.map(|i| base + i));
            out.material_ids.push(material);
        }
    }
    if out.triangles.is_empty() {
        return Err(match mesh {
            Some(m) => format!("mesh = {m}: no triangles"),
            None => "the file's default scene has no triangles".into(),
        });
    }
    if !out.texcoords.is_empty() {
        out.texcoords.resize(out.exact.len(), [0.0; 2]);
    }
    if given.iter().any(|g| !g) {
        let smooth = area_weighted_normals(&out.positions, &out.triangles);
        for (i, g) in given.iter().enumerate() {
            if !g {
                out.normals[i] = smooth[i];
            }
        }
    }
    Ok(out)
}
