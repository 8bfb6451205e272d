//! Pixel planes and image files: EXR (the only user of `exr`) and PNG (the only user of `image`).
//!
//! Every file is written atomically: to a hidden temporary file in the target's folder (named by
//! [`crate::util::outputs::temp_path`]), flushed, then renamed over the target ([`Staged`]). A failed or
//! interrupted write never leaves a truncated file and never touches an existing one.
//!
//! EXR files are byte-reproducible: header attributes in name order, pixel blocks in increasing order,
//! text attributes as UTF-8 (any string, not only Latin-1). Every phongrt EXR's header starts from
//! [`header`]; [`read_place`] reads a header back (windows and typed attributes) without the pixels.

use exr::prelude::{
    AnyChannel, AnyChannels, AttributeValue, Encoding, FlatSamples, Image as ExrImage,
    ImageAttributes, IntegerBounds, Layer, LayerAttributes, ReadChannels, ReadLayers, Text,
    WritableImage,
};
use glam::{DMat4, DVec3, Vec3A};
use std::path::{Path, PathBuf};

use crate::camera::{Camera, Projection};
use crate::error::{Error, Result};

/// An RGBA float image, row-major from the top-left pixel. A = coverage.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f32; 4]>,
    /// Extra channels (AOV layers) by EXR channel name, each a row-major plane; names unique and
    /// none of R, G, B, A ([`Film::add_layer`] refuses the rest).
    layers: Vec<(String, Vec<f32>)>,
    /// The camera the image was rendered with (written into the EXR header), if any.
    pub camera: Option<FilmCamera>,
}

/// A render's camera and the scene's render origin (the camera's frame is in render coordinates):
/// what the EXR header's camera attributes are computed from ([`camera_attributes`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FilmCamera {
    pub camera: Camera,
    pub origin: DVec3,
}

impl FilmCamera {
    /// The camera `scene` renders with, in its render coordinates.
    pub fn of(scene: &crate::scene::Scene) -> FilmCamera {
        FilmCamera {
            camera: scene.camera,
            origin: scene.origin,
        }
    }
}

impl Film {
    pub fn new(width: u32, height: u32) -> Film {
        Film {
            width,
            height,
            rgba: vec![[0.0; 4]; width as usize * height as usize],
            layers: Vec::new(),
            camera: None,
        }
    }

    /// Adds the layer `name` with its row-major plane. Refuses a name the film already has (or R, G,
    /// B, A, the beauty's channels) and a plane of another size than the image's.
    pub fn add_layer(&mut self, name: &str, plane: Vec<f32>) -> std::result::Result<(), String> {
        if ["R", "G", "B", "A"].contains(&name) || self.layer(name).is_some() {
            return Err(format!("the film already has a channel named {name}"));
        }
        let pixels = self.width as usize * self.height as usize;
        if plane.len() != pixels {
            return Err(format!(
                "layer {name} has {} values for {pixels} pixels",
                plane.len()
            ));
        }
        self.layers.push((name.to_string(), plane));
        Ok(())
    }

    /// The layers in the order they were added: (EXR channel name, plane).
    pub fn layers(&self) -> &[(String, Vec<f32>)] {
        &self.layers
    }

    /// The layers' planes, to write pixels into (names and sizes stay as they are).
    pub fn layer_planes_mut(&mut self) -> impl Iterator<Item = &mut [f32]> {
        self.layers.iter_mut().map(|(_, v)| v.as_mut_slice())
    }

    /// The same image without its layers.
    pub fn beauty(&self) -> Film {
        Film {
            width: self.width,
            height: self.height,
            rgba: self.rgba.clone(),
            layers: Vec::new(),
            camera: self.camera,
        }
    }

    /// An extra channel's plane, by EXR channel name.
    pub fn layer(&self, name: &str) -> Option<&[f32]> {
        self.layers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }

    /// Pixels with an infinite or NaN value in R, G, B or A. (Layers are not counted: `depth` is
    /// infinite where nothing was hit, by definition.)
    pub fn nonfinite_pixels(&self) -> usize {
        self.rgba
            .iter()
            .filter(|p| p.iter().any(|c| !c.is_finite()))
            .count()
    }

    pub fn pixel(&self, x: u32, y: u32) -> [f32; 4] {
        self.rgba[(y * self.width + x) as usize]
    }

    pub fn rgb(&self, x: u32, y: u32) -> Vec3A {
        let p = self.pixel(x, y);
        Vec3A::new(p[0], p[1], p[2])
    }
}

/// Extra header attributes written into the EXR (strings).
pub type Header = Vec<(String, String)>;

/// The header attributes every phongrt EXR starts with: `phongrt.version`; for a render also
/// `phongrt.scene` (the scene file as given) and `phongrt.samples`.
pub fn header(scene: Option<&Path>, samples: Option<u32>) -> Header {
    let mut h = vec![(
        "phongrt.version".to_string(),
        format!("phongrt {}", env!("CARGO_PKG_VERSION")),
    )];
    if let Some(scene) = scene {
        h.push(("phongrt.scene".to_string(), scene.display().to_string()));
    }
    if let Some(n) = samples {
        h.push(("phongrt.samples".to_string(), n.to_string()));
    }
    h
}

/// The largest EXR header phongrt writes (and reads back whole to put its attributes in order).
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// Room kept in a header for the attributes every EXR has (channels, windows, compression) and a
/// tile's placement.
const HEADER_RESERVE: usize = 64 << 10;

/// Whether `header`'s text attributes fit an EXR header of [`MAX_HEADER_BYTES`] (checked before a
/// render, so that 30,000 `--set` flags fail at once, not after the pixels are computed). The
/// message is for [`Error::Usage`].
pub fn check_header(header: &Header) -> std::result::Result<(), String> {
    // Each attribute: name NUL, type name NUL ("string"), a 4-byte size, the value.
    let bytes: usize = header
        .iter()
        .map(|(k, v)| k.len() + 1 + "string".len() + 1 + 4 + v.len())
        .sum();
    if bytes + HEADER_RESERVE > MAX_HEADER_BYTES {
        return Err(format!(
            "the EXR header would hold {bytes} bytes of text attributes, more than the {} an EXR header of phongrt's may have (fewer or shorter --set overrides?)",
            MAX_HEADER_BYTES - HEADER_RESERVE
        ));
    }
    Ok(())
}

/// Writes `film` as a float32 EXR with channels R, G, B, A, plus the header strings.
pub fn write_exr(path: &Path, film: &Film, header: &Header) -> Result<()> {
    stage_exr(path, film, header)?.commit()
}

/// Writes the EXR to a temporary file next to `path`; [`Staged::commit`] moves it into place.
pub fn stage_exr(path: &Path, film: &Film, header: &Header) -> Result<Staged> {
    stage_exr_placed(path, film, header, &Placement::default())
}

/// Where an EXR's pixels lie in a larger image, as standard EXR windows, plus header numbers written as
/// typed `int` attributes: a tile's data window is its rectangle and its display window the full image,
/// so OpenEXR's tools, oiiotool and compositors place it without knowing phongrt's keys.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Placement {
    /// The data window's top-left pixel in the full image.
    pub origin: (u32, u32),
    /// The display window's size (the full image); `None`: the display window is the data window.
    pub full: Option<(u32, u32)>,
    /// Header attributes of EXR type `int`.
    pub ints: Vec<(String, i32)>,
}

/// [`stage_exr`] with the film placed in a larger image (see [`Placement`]).
pub fn stage_exr_placed(
    path: &Path,
    film: &Film,
    header: &Header,
    place: &Placement,
) -> Result<Staged> {
    let n = film.rgba.len();
    let plane = |c: usize| -> Result<FlatSamples> {
        let mut v = try_vec(path, n)?;
        v.extend(film.rgba.iter().map(|p| p[c]));
        Ok(FlatSamples::F32(v))
    };
    let mut list: smallvec::SmallVec<[AnyChannel<FlatSamples>; 4]> = smallvec::smallvec![
        AnyChannel::new("R", plane(0)?),
        AnyChannel::new("G", plane(1)?),
        AnyChannel::new("B", plane(2)?),
        AnyChannel::new("A", plane(3)?),
    ];
    for (name, data) in film.layers() {
        let mut v = try_vec(path, data.len())?;
        v.extend_from_slice(data);
        list.push(AnyChannel::new(name.as_str(), FlatSamples::F32(v)));
    }
    write_layer(
        path,
        film.width as usize,
        film.height as usize,
        list,
        header,
        place,
        film.camera.as_ref(),
    )
}

/// OpenEXR's standard camera attributes and phongrt's exact (f64) camera, for a film rendered with
/// `c` (see docs/scene-format.md, "The camera as GL matrices and in the EXR header"):
///
/// - `worldToCamera`, `worldToNDC` (m44f, OpenEXR's row-vector convention: `p · M`, translation in
///   the last row), `screenWindowWidth` and `screenWindowCenter` (set on the layer by the caller);
/// - `phongrt.camera.worldToCamera`, `phongrt.camera.worldToNDC` (m44d, the same in f64),
///   `phongrt.camera.eye`, `.forward`, `.right`, `.up` (v3d, world space), `phongrt.camera.projection`
///   ("perspective" | "orthographic") and `phongrt.camera.tanHalfFovY` or `phongrt.camera.halfHeight`
///   (double).
pub fn camera_attributes(c: &FilmCamera) -> Vec<(String, AttributeValue)> {
    // A column-vector matrix's columns are the rows of OpenEXR's (Imath's) row-vector matrix, which
    // is stored row by row.
    let m44f = |m: DMat4| AttributeValue::Matrix4x4(m.to_cols_array().map(|x| x as f32));
    let custom = |kind: &str, values: &[f64]| AttributeValue::Custom {
        kind: exr_text(kind),
        bytes: values.iter().flat_map(|x| x.to_le_bytes()).collect(),
    };
    let e = &c.camera.exact;
    let to_camera = c.camera.world_to_camera(c.origin);
    let to_ndc = c.camera.world_to_ndc(c.origin);
    let v3d = |v: DVec3| custom("v3d", &v.to_array());
    let (projection, extent_key) = match c.camera.projection {
        Projection::Perspective { .. } => ("perspective", "phongrt.camera.tanHalfFovY"),
        Projection::Orthographic { .. } => ("orthographic", "phongrt.camera.halfHeight"),
    };
    vec![
        ("worldToCamera".into(), m44f(to_camera)),
        ("worldToNDC".into(), m44f(to_ndc)),
        (
            "phongrt.camera.worldToCamera".into(),
            custom("m44d", &to_camera.to_cols_array()),
        ),
        (
            "phongrt.camera.worldToNDC".into(),
            custom("m44d", &to_ndc.to_cols_array()),
        ),
        ("phongrt.camera.eye".into(), v3d(e.eye + c.origin)),
        ("phongrt.camera.forward".into(), v3d(e.forward)),
        ("phongrt.camera.right".into(), v3d(e.right)),
        ("phongrt.camera.up".into(), v3d(e.up)),
        (
            "phongrt.camera.projection".into(),
            AttributeValue::Text(exr_text(projection)),
        ),
        (extent_key.into(), AttributeValue::F64(e.half_extent)),
    ]
}

/// A `Vec` with room for `n` samples, or an out-of-memory error naming the output.
fn try_vec(path: &Path, n: usize) -> Result<Vec<f32>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| Error::Limit {
        file: path.to_path_buf(),
        msg: format!(
            "out of memory: cannot allocate {} for an image plane",
            crate::util::limits::human(n as u64 * 4)
        ),
    })?;
    Ok(v)
}

/// RLE in 64×64 tiles (fast, lossless), written in increasing order: with `LineOrder::Unspecified`
/// exr writes blocks in the order its threads finish them, so two runs would differ in their bytes.
const ENCODING: Encoding = Encoding {
    line_order: exr::meta::attribute::LineOrder::Increasing,
    ..Encoding::FAST_LOSSLESS
};

/// An EXR text attribute holding any string: its UTF-8 bytes (EXR text is a byte string; OpenEXR reads
/// it as UTF-8). exr's own `Text::from` takes Latin-1 only and panics on anything else.
fn exr_text(s: &str) -> Text {
    Text::from_slice_unchecked(s.as_bytes())
}

/// An EXR text attribute read back: UTF-8 if its bytes are, else Latin-1 (byte = code point), so text
/// written by other tools still reads.
pub fn text_string(t: &Text) -> String {
    match std::str::from_utf8(t.bytes()) {
        Ok(s) => s.to_string(),
        Err(_) => t.bytes().iter().map(|&b| b as char).collect(),
    }
}

/// Writes one layer with the header strings and numbers, placed as `place` says, then puts the
/// header's attributes in name order ([`sort_header_attributes`]): exr keeps custom attributes in a
/// `HashMap`, whose order changes from run to run.
fn write_layer(
    path: &Path,
    width: usize,
    height: usize,
    list: smallvec::SmallVec<[AnyChannel<FlatSamples>; 4]>,
    header: &Header,
    place: &Placement,
    camera: Option<&FilmCamera>,
) -> Result<Staged> {
    let origin = exr::math::Vec2(place.origin.0 as i32, place.origin.1 as i32);
    let mut layer = Layer::new(
        (width, height),
        LayerAttributes {
            layer_position: origin,
            ..LayerAttributes::default()
        },
        ENCODING,
        AnyChannels::sort(list),
    );
    for (k, v) in header {
        layer
            .attributes
            .other
            .insert(exr_text(k), AttributeValue::Text(exr_text(v)));
    }
    for (k, v) in &place.ints {
        layer
            .attributes
            .other
            .insert(exr_text(k), AttributeValue::I32(*v));
    }
    if let Some(c) = camera {
        layer.attributes.screen_window_width = c.camera.screen_window_width() as f32;
        layer.attributes.screen_window_center = exr::math::Vec2(0.0, 0.0);
        for (k, v) in camera_attributes(c) {
            match (k.as_str(), v) {
                ("worldToCamera", AttributeValue::Matrix4x4(m)) => {
                    layer.attributes.world_to_camera = Some(m)
                }
                ("worldToNDC", AttributeValue::Matrix4x4(m)) => {
                    layer.attributes.world_to_normalized_device = Some(m)
                }
                (_, v) => {
                    layer.attributes.other.insert(exr_text(&k), v);
                }
            }
        }
    }
    let display = match place.full {
        Some((w, h)) => IntegerBounds::from_dimensions((w as usize, h as usize)),
        None => IntegerBounds::new(origin, layer.size),
    };
    Staged::write(path, |tmp| {
        ExrImage::new(ImageAttributes::new(display), layer)
            .write()
            .to_file(tmp)
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        sort_header_attributes(tmp)
    })
}

/// Rewrites the attributes of a single-part EXR header in byte order of their names, in place: the
/// header keeps its length, so the offset table that follows stays valid.
pub fn sort_header_attributes(path: &Path) -> std::io::Result<()> {
    use std::io::{Read, Seek, SeekFrom, Write};
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)?;
    let len = f.metadata()?.len();
    let mut head = vec![0u8; len.min(1 << 20) as usize];
    f.read_exact(&mut head)?;
    let bad = || std::io::Error::other("EXR header could not be put in order");
    if head.len() < 8 || head[..4] != [0x76, 0x2f, 0x31, 0x01] {
        return Err(bad());
    }
    let flags = u32::from_le_bytes([head[4], head[5], head[6], head[7]]);
    if flags & 0x1000 != 0 {
        return Ok(()); // multi-part: phongrt writes none
    }
    // Each attribute: name NUL, type NUL, i32 size, value; a lone NUL ends the header.
    let mut attrs: Vec<(usize, usize, usize)> = Vec::new(); // start, name end, end
    let mut pos = 8;
    let nul = |from: usize| head[from..].iter().position(|&b| b == 0).map(|i| from + i);
    loop {
        if *head.get(pos).ok_or_else(bad)? == 0 {
            break;
        }
        let name_end = nul(pos).ok_or_else(bad)?;
        let type_end = nul(name_end + 1).ok_or_else(bad)?;
        let size_at = type_end + 1;
        let size = head.get(size_at..size_at + 4).ok_or_else(bad)?;
        let size = i32::from_le_bytes([size[0], size[1], size[2], size[3]]);
        let end = size_at + 4 + usize::try_from(size).map_err(|_| bad())?;
        if end > head.len() {
            return Err(bad());
        }
        attrs.push((pos, name_end, end));
        pos = end;
    }
    let mut sorted = attrs.clone();
    sorted.sort_by(|a, b| head[a.0..a.1].cmp(&head[b.0..b.1]));
    if sorted == attrs {
        return Ok(());
    }
    let mut out = Vec::with_capacity(pos - 8);
    for &(start, _, end) in &sorted {
        out.extend_from_slice(&head[start..end]);
    }
    f.seek(SeekFrom::Start(8))?;
    f.write_all(&out)?;
    Ok(())
}

/// Stages an 8-bit sRGB PNG preview of the RGB channels (clamped to [0, 1], alpha ignored); see
/// [`stage_exr`].
pub fn stage_png(path: &Path, film: &Film) -> Result<Staged> {
    stage_png_exposed(path, film, 0.0)
}

/// Stages the PNG preview of 2^`ev` × the film's radiance (an exposure in stops; 0 is the film as is).
pub fn stage_png_exposed(path: &Path, film: &Film, ev: f32) -> Result<Staged> {
    let gain = ev.exp2();
    let bytes: Vec<u8> = film
        .rgba
        .iter()
        .flat_map(|p| [p[0] * gain, p[1] * gain, p[2] * gain].map(srgb8))
        .collect();
    stage_png_rgb8(path, film.width, film.height, &bytes)
}

/// Stages 8-bit RGB bytes as a PNG.
pub fn stage_png_rgb8(path: &Path, width: u32, height: u32, bytes: &[u8]) -> Result<Staged> {
    Staged::write(path, |tmp| {
        image::save_buffer_with_format(
            tmp,
            bytes,
            width,
            height,
            image::ExtendedColorType::Rgb8,
            image::ImageFormat::Png,
        )
        .map_err(|e| std::io::Error::other(e.to_string()))
    })
}

/// Stages arbitrary bytes (e.g. a Markdown or CSV report) for an atomic write; see [`stage_exr`].
pub fn stage_bytes(path: &Path, bytes: &[u8]) -> Result<Staged> {
    Staged::write(path, |tmp| std::fs::write(tmp, bytes))
}

/// A complete file written to a hidden temporary path beside its target. `commit` renames it onto the
/// target; dropping it uncommitted removes it. Staging every output of a run before committing any
/// means a run that fails leaves all existing outputs untouched.
#[derive(Debug)]
pub struct Staged {
    tmp: PathBuf,
    path: PathBuf,
    done: bool,
    /// The temporary's lock, held until the file is committed or removed (see
    /// [`crate::util::outputs::create_temp`]).
    _owner: std::fs::File,
}

impl Staged {
    fn write(path: &Path, write: impl FnOnce(&Path) -> std::io::Result<()>) -> Result<Staged> {
        let (tmp, owner) =
            crate::util::outputs::create_temp(path).map_err(|e| Error::io(path, e))?;
        let staged = Staged {
            tmp,
            path: path.to_path_buf(),
            done: false,
            _owner: owner,
        };
        write(&staged.tmp)
            .and_then(|()| std::fs::File::open(&staged.tmp)?.sync_all())
            .map_err(|e| Error::io(path, e))?;
        Ok(staged)
    }

    /// Moves the file into place (atomically on one file system). A file it replaces passes on its
    /// permission bits (a 0600 output stays 0600); one that was read-only is replaced all the same,
    /// stays read-only, and a warning says so.
    pub fn commit(mut self) -> Result<()> {
        self.keep_mode()?;
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
        self.done = true;
        Ok(())
    }

    /// Gives the temporary file the permission bits of the file it will replace, if any.
    fn keep_mode(&self) -> Result<()> {
        let Ok(old) = std::fs::metadata(&self.path) else {
            return Ok(());
        };
        if !old.is_file() {
            return Ok(());
        }
        std::fs::set_permissions(&self.tmp, old.permissions())
            .map_err(|e| Error::io(&self.path, e))?;
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = old.permissions().mode() & 0o7777;
            if mode & 0o222 == 0 {
                eprintln!(
                    "phongrt: warning: {}: the file was read-only (mode {mode:04o}); replaced, and kept read-only",
                    self.path.display()
                );
            }
        }
        Ok(())
    }
}

/// Commits the outputs of one run together: either every file is moved into place, or (when a move
/// fails) the ones already moved are put back as they were, the rest removed, and the error
/// returned. Files being replaced are first hard-linked to hidden backups beside them, so putting one
/// back is a rename too. (Only a crash in the middle of the commit can leave some files new and
/// others old.)
pub fn commit_all(staged: Vec<Staged>) -> Result<()> {
    if staged.len() <= 1 {
        return staged.into_iter().try_for_each(Staged::commit);
    }
    // The backups of existing targets (None: there was no file).
    let mut backups: Vec<Option<PathBuf>> = Vec::with_capacity(staged.len());
    let remove_backups = |backups: &[Option<PathBuf>]| {
        for b in backups.iter().flatten() {
            let _ = std::fs::remove_file(b);
        }
    };
    for s in &staged {
        let backup = if std::fs::symlink_metadata(&s.path).is_ok_and(|m| m.is_file()) {
            let b = crate::util::outputs::temp_path(&s.path);
            if let Err(e) = std::fs::hard_link(&s.path, &b) {
                remove_backups(&backups);
                return Err(Error::io(&s.path, e));
            }
            Some(b)
        } else {
            None
        };
        backups.push(backup);
    }
    let mut moved: Vec<(PathBuf, Option<PathBuf>)> = Vec::new();
    for (s, backup) in staged.into_iter().zip(backups.iter()) {
        let path = s.path.clone();
        if let Err(e) = s.commit() {
            // Put back what this run replaced, newest first; remove what it added.
            for (p, b) in moved.iter().rev() {
                match b {
                    Some(b) => {
                        let _ = std::fs::rename(b, p);
                    }
                    None => {
                        let _ = std::fs::remove_file(p);
                    }
                }
            }
            remove_backups(&backups);
            return Err(e);
        }
        moved.push((path, backup.clone()));
    }
    remove_backups(&backups);
    Ok(())
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Linear value → 8-bit sRGB code (IEC 61966-2-1 transfer function).
pub fn srgb8(x: f32) -> u8 {
    let x = if x.is_nan() { 0.0 } else { x.clamp(0.0, 1.0) };
    let s = if x <= 0.003_130_8 {
        12.92 * x
    } else {
        1.055 * x.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

/// Runs `write` on a temporary path next to `path`, then renames it onto `path`.
pub fn atomic_write(path: &Path, write: impl FnOnce(&Path) -> std::io::Result<()>) -> Result<()> {
    Staged::write(path, write)?.commit()
}

/// An EXR read back: its size, its channels by name (row-major f32 planes) and its string attributes.
#[derive(Clone, Debug, PartialEq)]
pub struct ExrData {
    pub width: usize,
    pub height: usize,
    pub channels: Vec<(String, Vec<f32>)>,
    pub attributes: Vec<(String, String)>,
}

impl ExrData {
    pub fn channel(&self, name: &str) -> Option<&[f32]> {
        self.channels
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
    }
}

/// Reads the first layer of an EXR file, every channel as f32. Only a regular file is read (see
/// [`crate::util::limits`]), and only when the planes its header declares fit in memory.
pub fn read_exr(path: &Path) -> Result<ExrData> {
    use std::io::{Seek, SeekFrom};
    let (file, _) = crate::util::limits::open_regular(path, crate::util::limits::Kind::Exr)?;
    let mut reader = std::io::BufReader::new(file);
    let bad = |e: exr::error::Error| Error::input(path, format!("cannot read EXR: {e}"));
    let meta = exr::meta::MetaData::read_from_buffered(&mut reader, false).map_err(bad)?;
    // Every channel is read as f32: 4 bytes a sample, plus the decoder's copy of the file's blocks.
    let samples: u64 = meta
        .headers
        .iter()
        .map(|h| h.layer_size.area() as u64 * h.channels.list.len() as u64)
        .sum();
    crate::util::limits::check_memory(path, "reading this EXR", samples.saturating_mul(8))?;
    reader
        .seek(SeekFrom::Start(0))
        .map_err(|e| Error::io(path, e))?;
    let image = exr::prelude::read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(reader)
        .map_err(bad)?;
    let layer = image.layer_data;
    let size = layer.size;
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    let mut attributes = layer
        .attributes
        .other
        .iter()
        .filter_map(|(k, v)| match v {
            AttributeValue::Text(t) => Some((text_string(k), text_string(t))),
            _ => None,
        })
        .collect::<Vec<_>>();
    attributes.sort();
    Ok(ExrData {
        width: size.0,
        height: size.1,
        channels,
        attributes,
    })
}

/// Reads a PNG or JPEG image (the format from its contents) as RGB in [0, 1]: each channel's code
/// value over its maximum (255 for 8 bits, 65535 for 16), not decoded from sRGB; grey images give
/// R = G = B, alpha is dropped. Returns (width, height, pixels row-major).
pub fn read_image(path: &Path) -> Result<(usize, usize, Vec<[f32; 3]>)> {
    let (file, _) = crate::util::limits::open_regular(path, crate::util::limits::Kind::Image)?;
    let reader = image::ImageReader::new(std::io::BufReader::new(file))
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    if !matches!(
        reader.format(),
        Some(image::ImageFormat::Png | image::ImageFormat::Jpeg)
    ) {
        return Err(Error::input(
            path,
            "cannot read image: not a PNG or JPEG file",
        ));
    }
    let img = reader
        .decode()
        .map_err(|e| Error::input(path, format!("cannot read image: {e}")))?;
    let rgb = img.to_rgb32f();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let px = rgb.pixels().map(|p| p.0).collect();
    Ok((w, h, px))
}

/// Writes channels of any names (e.g. `R`, `diffuse.R`, `depth.Z`) as one float32 EXR layer; each plane
/// is row-major with `width * height` samples. [`Staged::commit`] moves it into place. Header values
/// are written as UTF-8, whatever characters they hold.
pub fn stage_exr_channels(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[(String, Vec<f32>)],
    header: &Header,
) -> Result<Staged> {
    let mut list = smallvec::SmallVec::new();
    for (name, plane) in channels {
        if plane.len() != width * height {
            return Err(Error::input(
                path,
                format!(
                    "channel {name} has {} samples, expected {width}x{height}",
                    plane.len()
                ),
            ));
        }
        let Some(name) = Text::new_or_none(name) else {
            return Err(Error::input(
                path,
                format!("channel name {name:?} cannot be written to EXR"),
            ));
        };
        let mut v = try_vec(path, plane.len())?;
        v.extend_from_slice(plane);
        list.push(AnyChannel::new(name, FlatSamples::F32(v)));
    }
    write_layer(
        path,
        width,
        height,
        list,
        header,
        &Placement::default(),
        None,
    )
}

/// An EXR's windows and attributes, read from its header alone.
#[derive(Clone, Debug, PartialEq)]
pub struct ExrPlace {
    /// Data window: top-left pixel and size.
    pub data_origin: (i32, i32),
    pub data_size: (usize, usize),
    /// Display window: top-left pixel and size.
    pub display_origin: (i32, i32),
    pub display_size: (usize, usize),
    /// The `int` attributes of the (first) layer.
    pub ints: Vec<(String, i32)>,
    /// The text attributes of the (first) layer.
    pub texts: Vec<(String, String)>,
}

impl ExrPlace {
    pub fn int(&self, key: &str) -> Option<i32> {
        self.ints.iter().find(|(k, _)| k == key).map(|&(_, v)| v)
    }

    pub fn text(&self, key: &str) -> Option<&str> {
        self.texts
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }
}

/// Reads the header of an EXR: windows and typed attributes.
pub fn read_place(path: &Path) -> Result<ExrPlace> {
    let (file, _) = crate::util::limits::open_regular(path, crate::util::limits::Kind::Exr)?;
    let meta = exr::meta::MetaData::read_from_buffered(std::io::BufReader::new(file), false)
        .map_err(|e| Error::input(path, format!("cannot read EXR header: {e}")))?;
    let h = meta
        .headers
        .first()
        .ok_or_else(|| Error::input(path, "EXR has no header"))?;
    let data = h.data_window();
    let display = h.shared_attributes.display_window;
    let mut ints = Vec::new();
    let mut texts = Vec::new();
    for (k, v) in &h.own_attributes.other {
        match v {
            AttributeValue::I32(i) => ints.push((k.to_string(), *i)),
            AttributeValue::Text(t) => texts.push((text_string(k), text_string(t))),
            _ => {}
        }
    }
    ints.sort();
    texts.sort();
    Ok(ExrPlace {
        data_origin: (data.position.0, data.position.1),
        data_size: (data.size.0, data.size.1),
        display_origin: (display.position.0, display.position.1),
        display_size: (display.size.0, display.size.1),
        ints,
        texts,
    })
}

#[cfg(test)]
mod layer_tests {
    use super::Film;

    /// Layers are held by name: a second layer of the same name, one named like a beauty channel,
    /// and a plane of the wrong size are refused, and nothing is added.
    #[test]
    fn the_film_refuses_duplicate_and_misfit_layers() {
        let mut f = Film::new(3, 2);
        assert_eq!(f.add_layer("depth", vec![1.0; 6]), Ok(()));
        assert!(f.add_layer("depth", vec![2.0; 6]).is_err());
        assert!(f.add_layer("R", vec![2.0; 6]).is_err());
        assert!(f.add_layer("normal.X", vec![2.0; 5]).is_err());
        assert_eq!(f.layers().len(), 1);
        assert_eq!(f.layer("depth"), Some(&[1.0f32; 6][..]));
        assert!(f.beauty().layers().is_empty());
    }
}
