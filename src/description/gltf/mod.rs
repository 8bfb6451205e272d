//! glTF 2.0 files (`.gltf` with external or `data:` buffers, `.glb` with its binary chunk) read into
//! what the description needs: the node tree's world matrices, the cameras, the `KHR_lights_punctual`
//! lights, the materials and every triangle primitive's vertices, all checked here, so that a bad
//! file fails before anything is compiled or written. Errors name the file and the JSON path
//! (`/nodes/3/mesh`) of the value at fault.
//!
//! The `gltf` crate gives the typed JSON, its index validation and the `.glb` container; buffers,
//! `data:` URIs and accessors are read here, each access checked against the bytes that exist.
//! [`describe`] turns a file into the TOML description (docs/gltf.md has the mapping).

pub mod describe;
mod read;

use glam::{DMat4, DQuat, DVec3};
use std::path::{Path, PathBuf};

use crate::error::Result;

pub use read::{Fnv1a64, Primitive, decode_base64, gltf_error};

/// The extensions phongrt reads (or may ignore without changing the geometry): a file that requires
/// another one is refused, naming it.
pub const READ_EXTENSIONS: &[&str] = &[
    "KHR_lights_punctual",
    "KHR_materials_pbrSpecularGlossiness",
    "KHR_materials_specular",
    "KHR_materials_emissive_strength",
    "KHR_materials_unlit",
];

/// Whether `path` names a glTF file (by its extension, any case).
pub fn is_gltf_path(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gltf") || e.eq_ignore_ascii_case("glb"))
}

/// A node of the default scene that carries something, with its world matrix (f64).
#[derive(Clone, Debug)]
pub struct Placed {
    pub node: usize,
    pub world: DMat4,
}

/// A read and checked glTF file.
pub struct GltfFile {
    pub path: PathBuf,
    pub doc: gltf::Document,
    /// FNV-1a 64 of the file's bytes and of every external buffer's, in order.
    pub hash: u64,
    /// Per mesh, per primitive: the triangles, or `None` for points and lines (skipped).
    pub meshes: Vec<Vec<Option<Primitive>>>,
    /// The default scene's nodes in depth-first order (parents first, children in file order).
    pub nodes: Vec<Placed>,
    /// What the file has that phongrt does not render, said once each.
    pub warnings: Vec<String>,
    /// Per image (`/images/N`): its encoded bytes where a material's base-colour or emissive
    /// texture uses it (decoded when a scene is compiled).
    pub images: Vec<Option<Vec<u8>>>,
}

impl std::fmt::Debug for GltfFile {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.debug_struct("GltfFile")
            .field("path", &self.path)
            .field("hash", &self.hash)
            .field("meshes", &self.meshes.len())
            .finish_non_exhaustive()
    }
}

impl GltfFile {
    /// Reads, checks and decodes a glTF file.
    pub fn load(path: &Path) -> Result<GltfFile> {
        let bytes = crate::util::limits::read_regular(path, crate::util::limits::Kind::Gltf)?;
        Self::parse(path, &bytes)
    }

    /// [`GltfFile::load`] of bytes already read; `path` names the file and anchors external URIs.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<GltfFile> {
        let err = |ptr: &str, msg: String| gltf_error(path, ptr, msg);
        let (root, blob) = read::container(path, bytes)?;
        for (i, ext) in root.extensions_required.iter().enumerate() {
            if !READ_EXTENSIONS.contains(&ext.as_str()) {
                return Err(err(
                    &format!("/extensionsRequired/{i}"),
                    format!("the file requires the extension {ext}, which phongrt does not read"),
                ));
            }
        }
        read::validate(path, &root)?;
        let doc = gltf::Document::from_json_without_validation(root);
        let mut hash = Fnv1a64::default();
        hash.field(bytes);
        let buffers = read::buffers(path, &doc, blob, &mut hash)?;
        let mut warnings = Vec::new();
        let mut meshes = Vec::new();
        for mesh in doc.meshes() {
            let mut prims = Vec::new();
            for (p, prim) in mesh.primitives().enumerate() {
                let ptr = format!("/meshes/{}/primitives/{p}", mesh.index());
                prims.push(read::primitive(path, &buffers, &prim, &ptr, &mut warnings)?);
            }
            meshes.push(prims);
        }
        let nodes = scene_nodes(path, &doc)?;
        collect_warnings(&doc, &nodes, &mut warnings);
        let images = used_images(path, &doc, &buffers, &mut hash)?;
        Ok(GltfFile {
            path: path.to_path_buf(),
            doc,
            hash: hash.0,
            meshes,
            nodes,
            warnings,
            images,
        })
    }

    /// The encoded bytes of image `image`, and the JSON path of its source, when a material's
    /// texture uses it.
    pub fn image_bytes(&self, image: u32) -> std::result::Result<(&[u8], String), String> {
        match self.images.get(image as usize) {
            None => Err(format!(
                "image = {image}: the file has {} images",
                self.images.len()
            )),
            Some(None) => Err(format!(
                "image = {image}: no material's base-colour or emissive texture uses it"
            )),
            Some(Some(b)) => Ok((b, format!("/images/{image}"))),
        }
    }

    /// The mesh (`/meshes/N`) node `node` carries, if any.
    pub fn node_mesh(&self, node: usize) -> Option<usize> {
        self.doc
            .nodes()
            .nth(node)
            .and_then(|n| n.mesh())
            .map(|m| m.index())
    }

    /// Prints the file's warnings (`phongrt: warning: FILE: ...`) to stderr.
    pub fn warn(&self) {
        for w in &self.warnings {
            crate::util::ui::print_err(&format!("phongrt: warning: {}: {w}", self.path.display()));
        }
    }

    /// The world-space bounds of every triangle vertex the default scene places, `None` without any.
    pub fn bounds(&self) -> Option<(DVec3, DVec3)> {
        let mut lo = DVec3::INFINITY;
        let mut hi = DVec3::NEG_INFINITY;
        for placed in &self.nodes {
            let Some(mesh) = self.doc.nodes().nth(placed.node).and_then(|n| n.mesh()) else {
                continue;
            };
            for prim in self.meshes[mesh.index()].iter().flatten() {
                for &p in &prim.positions {
                    let w = placed.world.transform_point3(p);
                    lo = lo.min(w);
                    hi = hi.max(w);
                }
            }
        }
        lo.cmple(hi).all().then_some((lo, hi))
    }
}

/// The bytes of every image a material's base-colour or emissive texture samples: a `uri` (a file
/// beside the glTF, hashed, or a `data:` URI) or a `bufferView`.
fn used_images(
    path: &Path,
    doc: &gltf::Document,
    buffers: &[Vec<u8>],
    hash: &mut Fnv1a64,
) -> Result<Vec<Option<Vec<u8>>>> {
    let mut used = vec![false; doc.images().len()];
    for m in doc.materials() {
        let base = m
            .pbr_metallic_roughness()
            .base_color_texture()
            .map(|t| t.texture());
        for t in base
            .into_iter()
            .chain(m.emissive_texture().map(|t| t.texture()))
        {
            used[t.source().index()] = true;
        }
    }
    let mut out = Vec::with_capacity(used.len());
    for (image, used) in doc.images().zip(used) {
        if !used {
            out.push(None);
            continue;
        }
        let ptr = format!("/images/{}", image.index());
        let bytes = match image.source() {
            gltf::image::Source::Uri { uri, .. } => {
                read::uri_bytes(path, uri, &format!("{ptr}/uri"), hash)?
            }
            gltf::image::Source::View { view, .. } => {
                let data = &buffers[view.buffer().index()];
                let (start, len) = (view.offset(), view.length());
                match start.checked_add(len).filter(|&end| end <= data.len()) {
                    Some(end) => data[start..end].to_vec(),
                    None => {
                        return Err(gltf_error(
                            path,
                            &format!("{ptr}/bufferView"),
                            format!(
                                "buffer view {} ends past its buffer's {} bytes",
                                view.index(),
                                data.len()
                            ),
                        ));
                    }
                }
            }
        };
        out.push(Some(bytes));
    }
    Ok(out)
}

/// A node's local matrix in f64: its `matrix`, or T·R·S.
pub fn local_matrix(node: &gltf::Node) -> DMat4 {
    match node.transform() {
        gltf::scene::Transform::Matrix { matrix } => {
            DMat4::from_cols_array_2d(&matrix.map(|c| c.map(f64::from)))
        }
        gltf::scene::Transform::Decomposed {
            translation,
            rotation,
            scale,
        } => {
            let [x, y, z, w] = rotation.map(f64::from);
            let q = DQuat::from_xyzw(x, y, z, w);
            // glTF's quaternions are unit; normalising the f32-rounded one keeps R a rotation.
            let q = if q.length_squared() > 0.0 {
                q.normalize()
            } else {
                DQuat::IDENTITY
            };
            DMat4::from_scale_rotation_translation(
                DVec3::from(scale.map(f64::from)),
                q,
                DVec3::from(translation.map(f64::from)),
            )
        }
    }
}

/// The default scene's nodes (the first scene when `scene` is not set; every root node when the file
/// has no scenes) with their world matrices; a node reached twice (a cycle, or two parents) is an
/// error naming it.
fn scene_nodes(path: &Path, doc: &gltf::Document) -> Result<Vec<Placed>> {
    let roots: Vec<usize> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(scene) => scene.nodes().map(|n| n.index()).collect(),
        None => {
            let mut is_child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    is_child[c.index()] = true;
                }
            }
            (0..is_child.len()).filter(|&i| !is_child[i]).collect()
        }
    };
    let nodes: Vec<gltf::Node> = doc.nodes().collect();
    let mut seen = vec![false; nodes.len()];
    let mut out = Vec::new();
    // Depth first, an explicit stack: (node, parent's world matrix, the JSON pointer it came from).
    let mut stack: Vec<(usize, DMat4, String)> = roots
        .iter()
        .rev()
        .map(|&i| (i, DMat4::IDENTITY, format!("/nodes/{i}")))
        .collect();
    while let Some((i, parent, from)) = stack.pop() {
        if seen[i] {
            return Err(gltf_error(
                path,
                &from,
                format!(
                    "node {i} is reached twice (a cycle in the node tree, or a node with two parents)"
                ),
            ));
        }
        seen[i] = true;
        let world = parent * local_matrix(&nodes[i]);
        if !world.is_finite() {
            return Err(gltf_error(
                path,
                &format!("/nodes/{i}"),
                "the node's world matrix is not finite".into(),
            ));
        }
        let children: Vec<usize> = nodes[i].children().map(|c| c.index()).collect();
        for (k, &c) in children.iter().enumerate().rev() {
            stack.push((c, world, format!("/nodes/{i}/children/{k}")));
        }
        out.push(Placed { node: i, world });
    }
    Ok(out)
}

/// Warnings for what the file has that changes only the look: animations, skins, morph targets,
/// normal and occlusion maps, textures, alpha modes.
fn collect_warnings(doc: &gltf::Document, nodes: &[Placed], warnings: &mut Vec<String>) {
    if doc.animations().len() > 0 {
        warnings.push(format!(
            "/animations: {} animation(s) ignored; the nodes' static transforms are rendered",
            doc.animations().len()
        ));
    }
    for placed in nodes {
        let node = doc.nodes().nth(placed.node).expect("a validated index");
        if node.skin().is_some() {
            warnings.push(format!(
                "/nodes/{}/skin: skinning ignored; the bind pose is rendered",
                placed.node
            ));
        }
    }
    for mesh in doc.meshes() {
        for (p, prim) in mesh.primitives().enumerate() {
            if prim.morph_targets().len() > 0 {
                warnings.push(format!(
                    "/meshes/{}/primitives/{p}/targets: morph targets ignored; the base shape is rendered",
                    mesh.index()
                ));
            }
        }
    }
    for m in doc.materials() {
        let i = m.index().expect("a material of the file");
        let mut ignored = Vec::new();
        if m.normal_texture().is_some() {
            ignored.push("normalTexture (a normal map)");
        }
        if m.occlusion_texture().is_some() {
            ignored.push("occlusionTexture");
        }
        if m.pbr_metallic_roughness()
            .metallic_roughness_texture()
            .is_some()
        {
            ignored.push("pbrMetallicRoughness/metallicRoughnessTexture");
        }
        if m.alpha_mode() != gltf::material::AlphaMode::Opaque {
            ignored.push("alphaMode (rendered opaque)");
        }
        if !ignored.is_empty() {
            warnings.push(format!("/materials/{i}: ignored: {}", ignored.join(", ")));
        }
    }
}
