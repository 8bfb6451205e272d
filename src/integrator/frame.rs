//! What the per-pixel path shares: the frame (what stays fixed during one render), a tile's scratch
//! space, and the records of one sample and one light.

use glam::Vec3A;
use smallvec::SmallVec;

use super::hits::{LeanLights, LeanScratch};
use super::lanes::Wide;
use super::sampling::SampleGrid;
use super::variants::Features;
use super::vertex_shading::VertexShading;
use crate::aov::{LayerSums, Layout};
use crate::geometry::{ExactRay, Hit, Ray};
use crate::scene::{OccluderScratch, Scene, ShadowQuery};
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
    /// Where [`Frame::pixels`] runs the lean path (`lean.rs`; a beauty-only render of triangles
    /// without specular lobes or flat/Gouraud tables): what it reads of the lights.
    pub(super) lean: Option<LeanLights>,
    /// The instruction set of the lean path's lanes.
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
    /// The distance from the eye (from the film plane for orthographic cameras).
    pub t: f32,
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

/// A primary sample shaded up to its shadow rays ([`Frame::prepare`]).
#[derive(Clone, Copy, Debug)]
pub(super) struct PendingHit {
    /// The material's own terms; the lights' are added by [`Frame::finish`].
    pub(super) terms: Terms,
    pub(super) t: f32,
    pub(super) p: Vec3A,
    pub(super) n: Vec3A,
    pub(super) n_shade: Vec3A,
    pub(super) v: Vec3A,
    pub(super) object: u32,
    pub(super) primitive: i32,
    pub(super) material: u32,
}

/// One light at a [`PendingHit`].
#[derive(Clone, Copy, Debug)]
pub(super) struct PendingLight {
    pub(super) lt: LightTerms,
    pub(super) reaches: bool,
    pub(super) n_dot_l: f32,
    /// Index of its shadow ray in the queries, or [`NO_QUERY`].
    pub(super) query: u32,
}

pub(super) const NO_QUERY: u32 = u32::MAX;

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
    pub(super) pending: Vec<Option<PendingHit>>,
    pub(super) plights: SmallVec<[PendingLight; 4]>,
    pub(super) queries: SmallVec<[ShadowQuery; 4]>,
    pub(super) answers: Vec<Option<u32>>,
    pub(super) occluders: OccluderScratch,
    pub(super) rays: Vec<Ray>,
    /// Each ray in f64 before rounding ([`Scene::primary_ray_exact`]).
    pub(super) exact: Vec<ExactRay>,
    pub(super) hits: Vec<Option<Hit>>,
    pub(super) lean: LeanScratch,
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
            pending: Vec::new(),
            plights: SmallVec::new(),
            queries: SmallVec::new(),
            answers: Vec::new(),
            occluders: OccluderScratch::default(),
            rays: Vec::new(),
            exact: Vec::new(),
            hits: Vec::new(),
            lean: LeanScratch::default(),
        }
    }
}
