//! Pixel planes and image files: EXR (the only user of `exr`) and PNG (the only user of `image`).
//!
//! Every file is written atomically: to a hidden temporary file in the target's folder, flushed, then
//! renamed over the target ([`Staged`]). A failed or interrupted write never leaves a truncated file and never
//! touches an existing one.

use exr::prelude::{
    AnyChannel, AnyChannels, AttributeValue, Encoding, FlatSamples, Image as ExrImage,
    ImageAttributes, IntegerBounds, Layer, LayerAttributes, Text, WritableImage,
};
use glam::Vec3A;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};

/// An RGBA float image, row-major from the top-left pixel. A = coverage.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<[f32; 4]>,
    /// Extra channels (AOV layers) by EXR channel name, each a row-major plane.
    pub layers: Vec<(String, Vec<f32>)>,
}

impl Film {
    pub fn new(width: u32, height: u32) -> Film {
        Film {
            width,
            height,
            rgba: vec![[0.0; 4]; width as usize * height as usize],
            layers: Vec::new(),
        }
    }

    /// An extra channel's plane, by EXR channel name.
    pub fn layer(&self, name: &str) -> Option<&[f32]> {
        self.layers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_slice())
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
    Staged::write(path, |tmp| {
        let plane = |c: usize| FlatSamples::F32(film.rgba.iter().map(|p| p[c]).collect());
        let mut list: smallvec::SmallVec<[AnyChannel<FlatSamples>; 4]> = smallvec::smallvec![
            AnyChannel::new("R", plane(0)),
            AnyChannel::new("G", plane(1)),
            AnyChannel::new("B", plane(2)),
            AnyChannel::new("A", plane(3)),
        ];
        for (name, data) in &film.layers {
            list.push(AnyChannel::new(
                name.as_str(),
                FlatSamples::F32(data.clone()),
            ));
        }
        let channels = AnyChannels::sort(list);
        let origin = exr::math::Vec2(place.origin.0 as i32, place.origin.1 as i32);
        let mut layer = Layer::new(
            (film.width as usize, film.height as usize),
            LayerAttributes {
                layer_position: origin,
                ..LayerAttributes::default()
            },
            Encoding::FAST_LOSSLESS,
            channels,
        );
        for (k, v) in header {
            layer.attributes.other.insert(
                Text::from(k.as_str()),
                AttributeValue::Text(Text::from(v.as_str())),
            );
        }
        for (k, v) in &place.ints {
            layer
                .attributes
                .other
                .insert(Text::from(k.as_str()), AttributeValue::I32(*v));
        }
        let display = match place.full {
            Some((w, h)) => IntegerBounds::from_dimensions((w as usize, h as usize)),
            None => IntegerBounds::new(origin, layer.size),
        };
        ExrImage::new(ImageAttributes::new(display), layer)
            .write()
            .to_file(tmp)
            .map_err(|e| std::io::Error::other(e.to_string()))
    })
}

/// Writes an 8-bit sRGB PNG preview of the RGB channels (clamped to [0, 1], alpha ignored).
pub fn write_png(path: &Path, film: &Film) -> Result<()> {
    stage_png(path, film)?.commit()
}

/// Stages the PNG preview; see [`stage_exr`].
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
}

impl Staged {
    fn write(path: &Path, write: impl FnOnce(&Path) -> std::io::Result<()>) -> Result<Staged> {
        let staged = Staged {
            tmp: temp_path(path),
            path: path.to_path_buf(),
            done: false,
        };
        write(&staged.tmp)
            .and_then(|()| std::fs::File::open(&staged.tmp)?.sync_all())
            .map_err(|e| Error::io(path, e))?;
        Ok(staged)
    }

    /// Moves the file into place (atomically on one file system).
    pub fn commit(mut self) -> Result<()> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| Error::io(&self.path, e))?;
        self.done = true;
        Ok(())
    }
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

/// The hidden temporary name used while writing `path`: `.NAME.PID.N.tmp` in the same folder.
pub fn temp_path(path: &Path) -> PathBuf {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    path.with_file_name(format!(".{name}.{}.{n}.tmp", std::process::id()))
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

/// Reads the first layer of an EXR file, every channel as f32.
pub fn read_exr(path: &Path) -> Result<ExrData> {
    let image = exr::prelude::read_first_flat_layer_from_file(path)
        .map_err(|e| Error::input(path, format!("cannot read EXR: {e}")))?;
    let layer = image.layer_data;
    let size = layer.size;
    let channels = layer
        .channel_data
        .list
        .iter()
        .map(|c| (c.name.to_string(), c.sample_data.values_as_f32().collect()))
        .collect();
    let attributes = layer
        .attributes
        .other
        .iter()
        .filter_map(|(k, v)| match v {
            AttributeValue::Text(t) => Some((k.to_string(), t.to_string())),
            _ => None,
        })
        .collect();
    Ok(ExrData {
        width: size.0,
        height: size.1,
        channels,
        attributes,
    })
}

/// Writes channels of any names (e.g. `R`, `diffuse.R`, `depth.Z`) as one float32 EXR layer; each plane
/// is row-major with `width * height` samples. [`Staged::commit`] moves it into place. Header values that
/// EXR text cannot hold (characters above U+00FF) are written with `?` in their place.
pub fn stage_exr_channels(
    path: &Path,
    width: usize,
    height: usize,
    channels: &[(String, Vec<f32>)],
    header: &Header,
) -> Result<Staged> {
    let text = |s: &str| {
        Text::new_or_none(s).unwrap_or_else(|| {
            let lossy: String = s
                .chars()
                .map(|c| if (c as u32) < 256 { c } else { '?' })
                .collect();
            Text::new_or_panic(lossy)
        })
    };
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
        list.push(AnyChannel::new(name, FlatSamples::F32(plane.clone())));
    }
    Staged::write(path, |tmp| {
        let mut layer = Layer::new(
            (width, height),
            LayerAttributes::default(),
            Encoding::FAST_LOSSLESS,
            AnyChannels::sort(list),
        );
        for (k, v) in header {
            layer
                .attributes
                .other
                .insert(text(k), AttributeValue::Text(text(v)));
        }
        ExrImage::from_layer(layer)
            .write()
            .to_file(tmp)
            .map_err(|e| std::io::Error::other(e.to_string()))
    })
}
