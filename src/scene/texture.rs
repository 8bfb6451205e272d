//! Textures: PNG and JPEG images decoded once (through `image`) to linear RGB, and their sampling
//! rule: glTF's (and GL's) wrap modes and nearest or bilinear magnification, evaluated in f64.
//!
//! Base-colour and emissive textures hold sRGB values (glTF says so; OBJ's `map_Kd`/`map_Ke` are
//! read the same way); each 8- or 16-bit channel value c/(2^n − 1) is decoded with the sRGB transfer
//! function (≤ 0.04045: c/12.92, else ((c + 0.055)/1.055)^2.4) and stored as f32. Alpha is ignored.
//!
//! Texture coordinates are glTF's: (0, 0) is the top-left corner of the image, v grows downward
//! (OBJ's `vt` are flipped to this when read). There are no mipmaps: minification samples the same
//! way as magnification, and the render's supersampling (`samples`) is the anti-aliasing.

use glam::Vec3A;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

use crate::description::gltf::{GltfFile, gltf_error};
use crate::description::{MaterialDesc, TextureRef};
use crate::error::{Error, Result};

pub use crate::description::{FilterDesc as Filter, WrapDesc as Wrap};

/// A decoded image: linear RGB texels, row by row from the top.
#[derive(Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[f32; 3]>,
}

/// The sRGB transfer function inverted: an encoded value in [0, 1] to linear.
pub fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

impl Image {
    /// Decodes PNG or JPEG bytes (the format from the bytes themselves), sRGB to linear. Errors
    /// say why, without naming the source (the caller does).
    pub fn decode(bytes: &[u8]) -> std::result::Result<Image, String> {
        let format = image::guess_format(bytes)
            .map_err(|_| "the image is neither PNG nor JPEG".to_string())?;
        if !matches!(format, image::ImageFormat::Png | image::ImageFormat::Jpeg) {
            return Err(format!(
                "the image is {format:?}; textures are read from PNG and JPEG"
            ));
        }
        let decoded = image::load_from_memory_with_format(bytes, format)
            .map_err(|e| format!("the {format:?} image does not decode: {e}"))?;
        let (width, height) = (decoded.width(), decoded.height());
        if width == 0 || height == 0 {
            return Err("the image is empty".into());
        }
        // Every depth through 16 bits: 8-bit c becomes 257·c, and 257·c/65535 = c/255 exactly.
        let rgb = decoded.into_rgb16();
        let mut lut = std::collections::HashMap::new();
        let texels = rgb
            .pixels()
            .map(|p| {
                p.0.map(|c| {
                    *lut.entry(c)
                        .or_insert_with(|| srgb_to_linear(c as f64 / 65535.0) as f32)
                })
            })
            .collect();
        Ok(Image {
            width,
            height,
            texels,
        })
    }

    /// Reads and decodes a PNG or JPEG file; errors name it.
    pub fn load(path: &std::path::Path) -> Result<Image> {
        let bytes = crate::util::limits::read_regular(path, crate::util::limits::Kind::Image)?;
        Image::decode(&bytes).map_err(|m| Error::input(path, m))
    }

    #[inline]
    fn texel(&self, i: i64, j: i64) -> [f64; 3] {
        self.texels[j as usize * self.width as usize + i as usize].map(f64::from)
    }
}

/// How a texture is sampled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct Sampler {
    pub wrap_s: Wrap,
    pub wrap_t: Wrap,
    pub filter: Filter,
}

/// Texel index `i` of a row or column of `n` texels under `wrap`.
#[inline]
pub fn wrap_index(i: i64, n: i64, wrap: Wrap) -> i64 {
    match wrap {
        Wrap::Repeat => i.rem_euclid(n),
        Wrap::ClampToEdge => i.clamp(0, n - 1),
        Wrap::MirroredRepeat => {
            let m = i.rem_euclid(2 * n);
            if m >= n { 2 * n - 1 - m } else { m }
        }
    }
}

/// An image with its sampler.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub image: Arc<Image>,
    pub sampler: Sampler,
}

impl Texture {
    /// The linear RGB value at texture coordinates (u, v): NEAREST takes texel
    /// (⌊u·W⌋, ⌊v·H⌋), LINEAR weighs the four texels around (u·W − ½, v·H − ½) bilinearly; indices
    /// are wrapped per axis. A coordinate that is not finite reads as 0.
    pub fn sample(&self, u: f64, v: f64) -> Vec3A {
        let (u, v) = (
            if u.is_finite() { u } else { 0.0 },
            if v.is_finite() { v } else { 0.0 },
        );
        let im = &*self.image;
        let (w, h) = (im.width as i64, im.height as i64);
        let s = &self.sampler;
        // `as i64` saturates; far coordinates wrap or clamp like any other.
        let c = match s.filter {
            Filter::Nearest => {
                let i = wrap_index((u * w as f64).floor() as i64, w, s.wrap_s);
                let j = wrap_index((v * h as f64).floor() as i64, h, s.wrap_t);
                im.texel(i, j)
            }
            Filter::Linear => {
                let x = u * w as f64 - 0.5;
                let y = v * h as f64 - 0.5;
                let (x0, y0) = (x.floor(), y.floor());
                let (a, b) = (x - x0, y - y0);
                let (x0, y0) = (x0 as i64, y0 as i64);
                let i0 = wrap_index(x0, w, s.wrap_s);
                let i1 = wrap_index(x0.saturating_add(1), w, s.wrap_s);
                let j0 = wrap_index(y0, h, s.wrap_t);
                let j1 = wrap_index(y0.saturating_add(1), h, s.wrap_t);
                let (t00, t10, t01, t11) = (
                    im.texel(i0, j0),
                    im.texel(i1, j0),
                    im.texel(i0, j1),
                    im.texel(i1, j1),
                );
                let mut c = [0.0; 3];
                for k in 0..3 {
                    let top = t00[k] * (1.0 - a) + t10[k] * a;
                    let bottom = t01[k] * (1.0 - a) + t11[k] * a;
                    c[k] = top * (1.0 - b) + bottom * b;
                }
                c
            }
        };
        Vec3A::new(c[0] as f32, c[1] as f32, c[2] as f32)
    }
}

/// A material's textures (GL_MODULATE): the base colour's multiplies ka and kd, the emission's ke.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MaterialTextures {
    pub diffuse: Option<Texture>,
    pub emission: Option<Texture>,
}

impl MaterialTextures {
    pub fn is_empty(&self) -> bool {
        self.diffuse.is_none() && self.emission.is_none()
    }
}

/// Decoded images by source (a file, or a glTF file's image), so that one image used by several
/// materials is decoded once per compile.
#[derive(Default)]
pub struct ImageCache {
    images: HashMap<(PathBuf, Option<u32>), Arc<Image>>,
    gltf: HashMap<PathBuf, Arc<GltfFile>>,
}

impl ImageCache {
    /// A cache that knows `file` (a glTF file already read) without reading it again.
    pub fn with_gltf(file: Option<&Arc<GltfFile>>) -> ImageCache {
        let mut c = ImageCache::default();
        if let Some(f) = file {
            c.gltf.insert(f.path.clone(), f.clone());
        }
        c
    }

    /// Image `image` of glTF file `gltf`, decoded; an image that does not decode is an error naming
    /// the file and its JSON path (`/images/N`).
    pub fn gltf_image(&mut self, gltf: &GltfFile, image: u32) -> Result<Arc<Image>> {
        let key = (gltf.path.clone(), Some(image));
        if let Some(i) = self.images.get(&key) {
            return Ok(i.clone());
        }
        let (bytes, ptr) = gltf
            .image_bytes(image)
            .map_err(|m| Error::input(&gltf.path, m))?;
        let decoded = Image::decode(bytes).map_err(|m| gltf_error(&gltf.path, &ptr, m))?;
        let i = Arc::new(decoded);
        self.images.insert(key, i.clone());
        Ok(i)
    }

    /// A texture reference of a `[[material]]` table: a file via `resolve`, or a glTF file's image.
    fn image(&mut self, r: &TextureRef, resolve: &dyn Fn(&str) -> PathBuf) -> Result<Arc<Image>> {
        match r {
            TextureRef::File(rel) => {
                let path = resolve(rel);
                let key = (path.clone(), None);
                if let Some(i) = self.images.get(&key) {
                    return Ok(i.clone());
                }
                let i = Arc::new(Image::load(&path)?);
                self.images.insert(key, i.clone());
                Ok(i)
            }
            TextureRef::Gltf { file, image } => {
                let path = resolve(file);
                let g = match self.gltf.get(&path) {
                    Some(g) => g.clone(),
                    None => {
                        let g = Arc::new(GltfFile::load(&path)?);
                        self.gltf.insert(path, g.clone());
                        g
                    }
                };
                self.gltf_image(&g, *image)
            }
        }
    }

    /// The textures of a `[[material]]` table, with its sampler keys (`resolve` places file paths).
    pub fn material(
        &mut self,
        desc: &MaterialDesc,
        resolve: &dyn Fn(&str) -> PathBuf,
    ) -> Result<MaterialTextures> {
        let sampler = Sampler {
            wrap_s: desc.wrap_s.unwrap_or_default(),
            wrap_t: desc.wrap_t.unwrap_or_default(),
            filter: desc.filter.unwrap_or_default(),
        };
        let mut texture = |r: &Option<TextureRef>| -> Result<Option<Texture>> {
            Ok(match r {
                None => None,
                Some(r) => Some(Texture {
                    image: self.image(r, resolve)?,
                    sampler,
                }),
            })
        };
        Ok(MaterialTextures {
            diffuse: texture(&desc.diffuse_texture)?,
            emission: texture(&desc.emission_texture)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_modes_by_their_definitions() {
        for i in -9..9i64 {
            assert_eq!(wrap_index(i, 3, Wrap::Repeat), ((i % 3) + 3) % 3);
            // Clamp: the edge texel beyond either end.
            let edge = [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 2, 2, 2, 2, 2, 2, 2];
            assert_eq!(wrap_index(i, 3, Wrap::ClampToEdge), edge[(i + 9) as usize]);
            // Mirrored: 0 1 2 2 1 0 0 1 2 ... from 0, and the mirror image below 0.
            let period = [0, 1, 2, 2, 1, 0];
            assert_eq!(
                wrap_index(i, 3, Wrap::MirroredRepeat),
                period[i.rem_euclid(6) as usize]
            );
        }
    }

    #[test]
    fn srgb_decode_matches_the_transfer_function() {
        assert_eq!(srgb_to_linear(0.0), 0.0);
        assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-15);
        assert!((srgb_to_linear(0.5) - 0.214041140).abs() < 1e-8);
        assert!((srgb_to_linear(0.04) - 0.04 / 12.92).abs() < 1e-15);
    }
}
