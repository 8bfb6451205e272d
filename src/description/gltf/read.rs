//! The bytes of a glTF file: the container (JSON or `.glb`), the crate's validation as JSON pointers,
//! the buffers (the `.glb` chunk, `data:` URIs, files beside the glTF) and the accessors of triangle
//! primitives, every read checked against the bytes that exist.

use glam::{DVec3, Vec3A};
use std::path::Path;

use crate::error::{Error, Result};
use gltf::json;

/// One triangle primitive: its vertices as read (f32 data widened to f64), its normals (empty when
/// the file gives none: then the faces are flat, as the glTF specification requires), its triangles
/// after strips and fans are unrolled, and its material (`None`: glTF's default material).
#[derive(Clone, Debug, Default)]
pub struct Primitive {
    pub positions: Vec<DVec3>,
    pub normals: Vec<Vec3A>,
    /// `TEXCOORD_n`, one per position, n the set the material's base-colour (else emissive)
    /// texture names (0 without one); empty where the primitive has no such attribute.
    pub texcoords: Vec<[f32; 2]>,
    pub triangles: Vec<[u32; 3]>,
    pub material: Option<usize>,
}

/// An error in glTF file `path` at JSON pointer `ptr` (empty: the file as a whole).
pub fn gltf_error(path: &Path, ptr: &str, msg: String) -> Error {
    if ptr.is_empty() {
        Error::input(path, msg)
    } else {
        Error::input(path, format!("{ptr}: {msg}"))
    }
}

pub use crate::util::hash::Fnv1a64;

/// The JSON root and, for a `.glb`, its binary chunk.
pub(super) fn container(path: &Path, bytes: &[u8]) -> Result<(json::Root, Option<Vec<u8>>)> {
    let (text, blob): (&[u8], Option<Vec<u8>>);
    let glb;
    if bytes.starts_with(b"glTF") {
        glb = gltf::binary::Glb::from_slice(bytes).map_err(|e| {
            gltf_error(
                path,
                "",
                format!(
                    "not a readable .glb (truncated or malformed): {}",
                    glb_message(&e)
                ),
            )
        })?;
        text = &glb.json;
        blob = glb.bin.as_ref().map(|b| b.to_vec());
    } else {
        text = bytes;
        blob = None;
    }
    let root: json::Root = json::deserialize::from_slice(text).map_err(|e| {
        gltf_error(
            path,
            "",
            format!(
                "not glTF 2.0 JSON: {e} (line {}, column {})",
                e.line(),
                e.column()
            ),
        )
    })?;
    if !root.asset.version.starts_with("2.") {
        return Err(gltf_error(
            path,
            "/asset/version",
            format!("glTF version {} is not 2.x", root.asset.version),
        ));
    }
    Ok((root, blob))
}

fn glb_message(e: &gltf::Error) -> String {
    match e {
        gltf::Error::Binary(b) => match b {
            gltf::binary::Error::Length {
                length,
                length_read,
            } => format!("the header says {length} bytes, the file has {length_read}"),
            gltf::binary::Error::ChunkLength {
                ty,
                length,
                length_read,
            } => format!("the {ty:?} chunk says {length} bytes, {length_read} are there"),
            other => format!("{other:?}"),
        },
        other => other.to_string(),
    }
}

/// The crate's checks of indices, enums and required fields, the first failure as a JSON pointer.
/// (Required extensions were checked before, with phongrt's own list.)
pub(super) fn validate(path: &Path, root: &json::Root) -> Result<()> {
    use json::validation::Validate;
    let mut errors = Vec::new();
    root.validate(root, json::Path::new, &mut |p, e| errors.push((p(), e)));
    let first = errors.into_iter().find(|(p, e)| {
        !(matches!(e, json::validation::Error::Unsupported)
            && p.as_str().starts_with("extensionsRequired"))
    });
    match first {
        None => Ok(()),
        Some((p, e)) => {
            let what = match e {
                json::validation::Error::IndexOutOfBounds => "index out of range",
                json::validation::Error::Invalid => "invalid value",
                json::validation::Error::Missing => "missing",
                json::validation::Error::Oversize => "too large",
                json::validation::Error::Unsupported => "not supported",
            };
            Err(gltf_error(path, &pointer(p.as_str()), what.to_string()))
        }
    }
}

/// The crate's path (`meshes[0].primitives[1].attributes["NORMAL"]`) as a JSON pointer
/// (`/meshes/0/primitives/1/attributes/NORMAL`).
fn pointer(p: &str) -> String {
    let p = p.split(" = ").next().unwrap_or(p);
    let mut out = String::from("/");
    for c in p.chars() {
        match c {
            '.' | '[' => out.push('/'),
            ']' | '"' => {}
            c => out.push(c),
        }
    }
    out.replace("//", "/")
}

/// Every buffer's bytes: the `.glb` chunk, a `data:` URI (base64) or a file beside the glTF. A
/// buffer shorter than its `byteLength` is an error. External files are hashed into `hash`.
pub(super) fn buffers(
    path: &Path,
    doc: &gltf::Document,
    blob: Option<Vec<u8>>,
    hash: &mut Fnv1a64,
) -> Result<Vec<Vec<u8>>> {
    let mut blob = blob;
    let mut out = Vec::new();
    for b in doc.buffers() {
        let ptr = format!("/buffers/{}", b.index());
        let data = match b.source() {
            gltf::buffer::Source::Bin => blob.take().ok_or_else(|| {
                gltf_error(
                    path,
                    &ptr,
                    "the buffer is the .glb's binary chunk, and there is none".into(),
                )
            })?,
            gltf::buffer::Source::Uri(uri) => uri_bytes(path, uri, &format!("{ptr}/uri"), hash)?,
        };
        if data.len() < b.length() {
            return Err(gltf_error(
                path,
                &ptr,
                format!(
                    "byteLength is {}, but the buffer has {} bytes",
                    b.length(),
                    data.len()
                ),
            ));
        }
        out.push(data);
    }
    Ok(out)
}

/// The bytes a buffer or image URI names: a `data:` URI's base64 payload, or a file relative to the
/// glTF file (percent-encoding decoded).
pub(super) fn uri_bytes(path: &Path, uri: &str, ptr: &str, hash: &mut Fnv1a64) -> Result<Vec<u8>> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let (head, payload) = rest
            .split_once(',')
            .ok_or_else(|| gltf_error(path, ptr, "a data: URI without a comma".into()))?;
        if !head.ends_with(";base64") {
            return Err(gltf_error(
                path,
                ptr,
                format!("data:{head} URI: only base64 data: URIs are read"),
            ));
        }
        return decode_base64(payload)
            .map_err(|m| gltf_error(path, ptr, format!("data: URI: {m}")));
    }
    if uri.contains("://") {
        return Err(gltf_error(
            path,
            ptr,
            format!("{uri}: only files beside the glTF and data: URIs are read"),
        ));
    }
    let rel = percent_decode(uri).map_err(|m| gltf_error(path, ptr, m))?;
    let file = path.parent().unwrap_or(Path::new(".")).join(rel);
    let bytes =
        crate::util::limits::read_regular(&file, crate::util::limits::Kind::Gltf).map_err(|e| {
            gltf_error(
                path,
                ptr,
                format!("{uri}: {}", e.to_string().trim_start_matches("error: ")),
            )
        })?;
    hash.field(&bytes);
    Ok(bytes)
}

fn percent_decode(s: &str) -> std::result::Result<String, String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' {
            let hex = s
                .get(i + 1..i + 3)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
                .ok_or_else(|| format!("{s}: a bad percent-escape at byte {i}"))?;
            out.push(hex);
            i += 3;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8(out).map_err(|_| format!("{s}: not UTF-8 after percent-decoding"))
}

/// Standard base64 (RFC 4648, `+` and `/`, `=` padding optional); anything else is an error that
/// names the first bad byte's position.
pub fn decode_base64(s: &str) -> std::result::Result<Vec<u8>, String> {
    let value = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let body = s.trim_end_matches('=');
    if s.len() - body.len() > 2 {
        return Err("not base64: too much padding".into());
    }
    let bytes = body.as_bytes();
    if bytes.len() % 4 == 1 {
        return Err("not base64: a length that no byte string encodes to".into());
    }
    let mut out = Vec::with_capacity(bytes.len() * 3 / 4);
    for (k, chunk) in bytes.chunks(4).enumerate() {
        let mut acc = 0u32;
        for (j, &c) in chunk.iter().enumerate() {
            let v = value(c)
                .ok_or_else(|| format!("not base64: byte {} is {:?}", k * 4 + j, char::from(c)))?;
            acc |= v << (18 - 6 * j);
        }
        let n = chunk.len() * 6 / 8;
        out.extend_from_slice(&acc.to_be_bytes()[1..1 + n]);
    }
    Ok(out)
}

/// An accessor's elements as f64 components (`dims` per element), normalised integers mapped as the
/// specification says; every byte read is checked to lie in the buffer view and the buffer. A sparse
/// accessor is its base (the buffer view's elements, or zeros without one) with the elements its
/// `sparse.indices` name replaced by `sparse.values`, in the specification's order.
fn read_accessor(
    path: &Path,
    buffers: &[Vec<u8>],
    acc: &gltf::Accessor,
    ptr: &str,
) -> Result<(Vec<f64>, usize)> {
    let aptr = format!("/accessors/{}", acc.index());
    let err = |m: String| gltf_error(path, ptr, format!("accessor {}: {m}", acc.index()));
    let dims = acc.dimensions().multiplicity();
    let count = acc.count();
    let ty = acc.data_type();
    let norm = acc.normalized();
    let mut out = match acc.view() {
        Some(view) => {
            let stride = view.stride().unwrap_or(ty.size() * dims);
            let src = Elements {
                view,
                offset: acc.offset(),
                stride,
                count,
                dims,
                ty,
                norm,
            };
            read_elements(path, buffers, &src, err)?
        }
        // No buffer view: all zeros (the specification's rule), before any sparse values.
        None => {
            let n = count
                .checked_mul(dims)
                .filter(|&n| n <= MAX_ZERO_ELEMENTS)
                .ok_or_else(|| {
                    err(format!(
                        "{count} elements without a buffer view are more than phongrt reads"
                    ))
                })?;
            vec![0.0; n]
        }
    };
    if let Some(sparse) = acc.sparse() {
        let sptr = format!("{aptr}/sparse");
        let serr = |what: &str, m: String| gltf_error(path, &format!("{sptr}{what}"), m);
        let n = sparse.count();
        if n == 0 || n > count {
            return Err(serr(
                "/count",
                format!(
                    "{n} substituted elements for an accessor of {count} (1 to {count} allowed)"
                ),
            ));
        }
        let ix = sparse.indices();
        let ity = match ix.index_type() {
            gltf::accessor::sparse::IndexType::U8 => gltf::accessor::DataType::U8,
            gltf::accessor::sparse::IndexType::U16 => gltf::accessor::DataType::U16,
            gltf::accessor::sparse::IndexType::U32 => gltf::accessor::DataType::U32,
        };
        let isrc = Elements {
            view: ix.view(),
            offset: ix.offset(),
            stride: ity.size(),
            count: n,
            dims: 1,
            ty: ity,
            norm: false,
        };
        let indices = read_elements(path, buffers, &isrc, |m| serr("/indices", m))?;
        let vals = sparse.values();
        let vsrc = Elements {
            view: vals.view(),
            offset: vals.offset(),
            stride: ty.size() * dims,
            count: n,
            dims,
            ty,
            norm,
        };
        let values = read_elements(path, buffers, &vsrc, |m| serr("/values", m))?;
        let mut previous: Option<f64> = None;
        for (k, &i) in indices.iter().enumerate() {
            if i >= count as f64 {
                return Err(serr(
                    "/indices",
                    format!("index {i} (element {k}) is past the accessor's count {count}"),
                ));
            }
            if previous.is_some_and(|p| i <= p) {
                return Err(serr(
                    "/indices",
                    format!(
                        "index {i} (element {k}) does not increase strictly (the specification requires it)"
                    ),
                ));
            }
            previous = Some(i);
            let i = i as usize;
            out[i * dims..(i + 1) * dims].copy_from_slice(&values[k * dims..(k + 1) * dims]);
        }
    }
    Ok((out, dims))
}

/// Accessors without a buffer view hold zeros; phongrt allocates at most this many components for
/// one (a count in the JSON costs no bytes of the file).
const MAX_ZERO_ELEMENTS: usize = 1 << 26;

/// Where a run of elements lies: a buffer view, a byte offset in it, the stride between elements,
/// and their layout.
struct Elements<'a> {
    view: gltf::buffer::View<'a>,
    offset: usize,
    stride: usize,
    count: usize,
    dims: usize,
    ty: gltf::accessor::DataType,
    norm: bool,
}

/// The elements of `src` as f64 components. A byte outside the view is an error made by `err` (the
/// caller knows the JSON path); a view past its buffer's end is an error naming the view.
fn read_elements(
    path: &Path,
    buffers: &[Vec<u8>],
    src: &Elements,
    err: impl Fn(String) -> crate::error::Error,
) -> Result<Vec<f64>> {
    use gltf::accessor::DataType;
    let Elements {
        view,
        offset,
        stride,
        count,
        dims,
        ty,
        norm,
    } = src;
    let (offset, stride, count, dims, ty, norm) = (*offset, *stride, *count, *dims, *ty, *norm);
    let size = ty.size();
    let elem = size * dims;
    if stride < elem {
        return Err(err(format!(
            "byteStride {stride} is less than the element size {elem}"
        )));
    }
    let buffer = &buffers[view.buffer().index()];
    let view_end = view
        .offset()
        .checked_add(view.length())
        .filter(|&e| e <= buffer.len())
        .ok_or_else(|| {
            gltf_error(
                path,
                &format!("/bufferViews/{}", view.index()),
                format!(
                    "bytes {}..{}+{} lie past the end of buffer {} ({} bytes)",
                    view.offset(),
                    view.offset(),
                    view.length(),
                    view.buffer().index(),
                    buffer.len()
                ),
            )
        })?;
    let data = &buffer[view.offset()..view_end];
    let needed = if count == 0 {
        0
    } else {
        (count - 1)
            .checked_mul(stride)
            .and_then(|x| x.checked_add(offset))
            .and_then(|x| x.checked_add(elem))
            .unwrap_or(usize::MAX)
    };
    if needed > data.len() {
        return Err(err(format!(
            "{count} elements from byte {offset} need {needed} bytes of buffer view {}, which has {}",
            view.index(),
            data.len()
        )));
    }
    let mut out = Vec::with_capacity(count * dims);
    for i in 0..count {
        let base = offset + i * stride;
        for c in 0..dims {
            let o = base + c * size;
            let b = &data[o..o + size];
            let x = match ty {
                DataType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                DataType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
                DataType::U16 => {
                    let v = u16::from_le_bytes([b[0], b[1]]) as f64;
                    if norm { v / 65535.0 } else { v }
                }
                DataType::I16 => {
                    let v = i16::from_le_bytes([b[0], b[1]]) as f64;
                    if norm { (v / 32767.0).max(-1.0) } else { v }
                }
                DataType::U8 => {
                    let v = b[0] as f64;
                    if norm { v / 255.0 } else { v }
                }
                DataType::I8 => {
                    let v = b[0] as i8 as f64;
                    if norm { (v / 127.0).max(-1.0) } else { v }
                }
            };
            out.push(x);
        }
    }
    Ok(out)
}

/// One primitive's triangles (`None` for points and lines, with a warning).
pub(super) fn primitive(
    path: &Path,
    buffers: &[Vec<u8>],
    prim: &gltf::Primitive,
    ptr: &str,
    warnings: &mut Vec<String>,
) -> Result<Option<Primitive>> {
    use gltf::mesh::Mode;
    let mode = prim.mode();
    if matches!(
        mode,
        Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
    ) {
        warnings.push(format!(
            "{ptr}: a {} primitive is skipped (phongrt renders triangles)",
            match mode {
                Mode::Points => "points",
                _ => "lines",
            }
        ));
        return Ok(None);
    }
    let pos_ptr = format!("{ptr}/attributes/POSITION");
    let pos = prim
        .get(&gltf::Semantic::Positions)
        .ok_or_else(|| gltf_error(path, &format!("{ptr}/attributes"), "no POSITION".into()))?;
    let (p, dims) = read_accessor(path, buffers, &pos, &pos_ptr)?;
    if dims != 3 {
        return Err(gltf_error(path, &pos_ptr, "POSITION must be VEC3".into()));
    }
    let positions: Vec<DVec3> = p
        .chunks_exact(3)
        .map(|c| DVec3::new(c[0], c[1], c[2]))
        .collect();
    if let Some(i) = positions.iter().position(|v| !v.is_finite()) {
        return Err(gltf_error(
            path,
            &pos_ptr,
            format!("vertex {i} is not finite"),
        ));
    }
    let nverts = positions.len();
    let normals = match prim.get(&gltf::Semantic::Normals) {
        None => Vec::new(),
        Some(acc) => {
            let nptr = format!("{ptr}/attributes/NORMAL");
            let (n, dims) = read_accessor(path, buffers, &acc, &nptr)?;
            if dims != 3 || n.len() != p.len() {
                return Err(gltf_error(
                    path,
                    &nptr,
                    "NORMAL must be VEC3 with one normal per position".into(),
                ));
            }
            n.chunks_exact(3)
                .map(|c| DVec3::new(c[0], c[1], c[2]).as_vec3a())
                .map(|v| v.try_normalize().unwrap_or(Vec3A::ZERO))
                .collect()
        }
    };
    let material = prim.material();
    let set = material
        .pbr_metallic_roughness()
        .base_color_texture()
        .map(|t| t.tex_coord())
        .or_else(|| material.emissive_texture().map(|t| t.tex_coord()))
        .unwrap_or(0);
    let texcoords = match prim.get(&gltf::Semantic::TexCoords(set)) {
        None => Vec::new(),
        Some(acc) => {
            let tptr = format!("{ptr}/attributes/TEXCOORD_{set}");
            let float = acc.data_type() == gltf::accessor::DataType::F32;
            let normalized = acc.normalized()
                && matches!(
                    acc.data_type(),
                    gltf::accessor::DataType::U8 | gltf::accessor::DataType::U16
                );
            let (t, dims) = read_accessor(path, buffers, &acc, &tptr)?;
            if dims != 2 || t.len() != 2 * nverts || !(float || normalized) {
                return Err(gltf_error(
                    path,
                    &tptr,
                    "TEXCOORD must be VEC2 floats or normalized unsigned bytes or shorts, one per position".into(),
                ));
            }
            if t.iter().any(|x| !x.is_finite()) {
                return Err(gltf_error(
                    path,
                    &tptr,
                    "a texture coordinate is not finite".into(),
                ));
            }
            t.chunks_exact(2)
                .map(|c| [c[0] as f32, c[1] as f32])
                .collect()
        }
    };
    if prim.get(&gltf::Semantic::Colors(0)).is_some() {
        warnings.push(format!(
            "{ptr}/attributes/COLOR_0: vertex colours are ignored (the material's colour is used)"
        ));
    }
    let indices: Vec<u32> = match prim.indices() {
        None => (0..nverts as u32).collect(),
        Some(acc) => {
            let iptr = format!("{ptr}/indices");
            if !matches!(
                acc.data_type(),
                gltf::accessor::DataType::U8
                    | gltf::accessor::DataType::U16
                    | gltf::accessor::DataType::U32
            ) || acc.dimensions().multiplicity() != 1
            {
                return Err(gltf_error(
                    path,
                    &iptr,
                    "indices must be SCALAR unsigned bytes, shorts or ints".into(),
                ));
            }
            let (ix, _) = read_accessor(path, buffers, &acc, &iptr)?;
            let mut out = Vec::with_capacity(ix.len());
            for (k, &x) in ix.iter().enumerate() {
                if x as usize >= nverts {
                    return Err(gltf_error(
                        path,
                        &iptr,
                        format!(
                            "index {x} (element {k} of accessor {}) is past the vertex count {nverts}",
                            acc.index()
                        ),
                    ));
                }
                out.push(x as u32);
            }
            out
        }
    };
    let mut triangles = Vec::new();
    let mut push = |t: [u32; 3]| {
        // A triangle with a repeated vertex (strips use them as joints) has no area.
        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
            triangles.push(t);
        }
    };
    match mode {
        Mode::Triangles => {
            for t in indices.chunks_exact(3) {
                push([t[0], t[1], t[2]]);
            }
        }
        Mode::TriangleStrip => {
            for i in 0..indices.len().saturating_sub(2) {
                // Every other triangle is wound the other way, so all face the same side.
                let (a, b) = if i % 2 == 0 { (1, 2) } else { (2, 1) };
                push([indices[i], indices[i + a], indices[i + b]]);
            }
        }
        Mode::TriangleFan => {
            for i in 1..indices.len().saturating_sub(1) {
                push([indices[i], indices[i + 1], indices[0]]);
            }
        }
        _ => unreachable!("points and lines returned above"),
    }
    Ok(Some(Primitive {
        positions,
        normals,
        texcoords,
        triangles,
        material: prim.material().index(),
    }))
}
