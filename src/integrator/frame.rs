//! What the per-pixel path shares: the frame (what stays fixed during one render), a tile's scratch
//! space, and the records of one sample and one light.

use glam::Vec3A;

use super::hits::{BatchScratch, PointLights};
use super::lanes::Wide;
use super::sampling::SampleGrid;
use super::variants::Features;
use super::vertex_shading::VertexShading;
use crate::aov::{LayerSums, Layout};
use crate::scene::{Hits, OccluderScratch, Rays, Scene};
use crate::shading::{LightTerms, Terms};
use crate::shadows::{Illustrate, ShadowClass};

/// What stays fixed during one render.
pub struct Frame<'a> {
    pub scene: &'a Scene,
    /// Where the samples of a pixel lie (`[image] samples`).
    pub grid: SampleGrid,
    pub vertex: VertexShading,
    pub layout: Layout,
    pub illustrate: Option<Illustrate>,
    /// What of the model this render evaluates; picks the compiled variant of the per-pixel code.
    pub features: Features,
    /// What the lanes read of the lights without a cone.
    pub(super) points: PointLights,
    /// Whether such lights are lit in lanes (else every light goes through the term functions one
    /// hit at a time: the general path).
    pub(super) lanes: bool,
    /// The instruction set of the lanes.
    pub(super) wide: Wide,
}

/// Rays cast while rendering some pixels.
#[derive(Clone, Copy, Debug, Default)]
pub struct RayCounts {
    pub primary: u64,
    pub shadow: u64,
}

/// One light at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    /// spot·att·(ka·La + V·(diffuse + specular)).
    pub contribution: Vec3A,
    /// The same with V = 1: as if nothing blocked the light.
    pub unshadowed: Vec3A,
    pub class: ShadowClass,
    /// The object that blocked the shadow ray (class `Cast`).
    pub occluder: Option<u32>,
    /// The contribution's three terms apart, visibility applied: spot·att·ka·La, V·(diffuse), V·(specular).
    pub terms: LightTerms,
    /// n·l with the normal that decides "self" (the face normal under flat shading).
    pub n_dot_l: f32,
}

impl Default for LightSample {
    fn default() -> Self {
        LightSample {
            contribution: Vec3A::ZERO,
            unshadowed: Vec3A::ZERO,
            class: ShadowClass::None,
            occluder: None,
            terms: LightTerms::default(),
            n_dot_l: 0.0,
        }
    }
}

/// One primary sample that hit a surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SampleHit {
    /// The equation's terms, unfogged.
    pub terms: Terms,
    /// The distance from the eye (from the film plane for orthographic cameras), in f64.
    pub t: f64,
    pub p: Vec3A,
    /// The normal the point was shaded with (the face normal under flat shading, else the shading
    /// normal), facing the viewer when lighting is two-sided: the `normal` layer.
    pub n: Vec3A,
    /// The shading normal (interpolated vertex normals for meshes), facing the viewer when lighting
    /// is two-sided: the shade of the shadow illustration.
    pub n_shade: Vec3A,
    pub v: Vec3A,
    /// The object hit.
    pub object: u32,
    /// The triangle's index within its mesh (−1 for spheres and planes, and where the render has no
    /// layers) and the material, for the id layers.
    pub primitive: i32,
    pub material: u32,
}

/// Per-thread scratch space of the path, reused from tile to tile, with the rays counted so far and
/// the last [`Frame::pixels`] call's results.
pub struct TileScratch {
    pub counts: RayCounts,
    /// Per pixel: RGBA, and `layout.channels` interleaved layer samples.
    pub(super) rgba: Vec<[f32; 4]>,
    pub(super) layers: Vec<f32>,
    /// The current sample's per-light results.
    pub(super) lights: Vec<LightSample>,
    /// The current pixel's layer sums.
    pub(super) sums: LayerSums,
    /// The primary rays, their hits, the shadow rays (named `(batch · lights + light) · LANES +
    /// lane`) and the blockers found for them.
    pub(super) primary: Rays,
    pub(super) hits: Hits,
    pub(super) shadow: Rays,
    pub(super) answers: Vec<Option<u32>>,
    pub(super) occluders: OccluderScratch,
    pub(super) batch: BatchScratch,
}

impl TileScratch {
    /// The last [`Frame::pixels`] call's pixels, in order: the box-filtered average of the samples,
    /// coverage in alpha.
    pub fn rgba(&self) -> &[[f32; 4]] {
        &self.rgba
    }

    /// The last call's layer samples, `layout.channels` per pixel, interleaved as in the layout.
    pub fn layers(&self) -> &[f32] {
        &self.layers
    }

    pub fn new(lights: usize) -> TileScratch {
        TileScratch {
            counts: RayCounts::default(),
            rgba: Vec::new(),
            layers: Vec::new(),
            lights: vec![LightSample::default(); lights],
            sums: LayerSums::new(lights),
            primary: Rays::default(),
            hits: Hits::default(),
            shadow: Rays::default(),
            answers: Vec::new(),
            occluders: OccluderScratch::default(),
            batch: BatchScratch::default(),
        }
    }
}
