//! The per-pixel path, written once: primary rays → closest hits → each light's unshadowed terms →
//! shadow rays → classes and visibility → the box-filtered pixel and its layers.
//!
//! [`Frame::pixels`] runs it for a list of pixels (the render loop's tiles); a single pixel
//! ([`Frame::inspect_pixel`], used by `explain`) and a single ray ([`shade_ray`], for tests) are
//! one-element slices of the same code. The path is compiled in variants that leave out the parts of
//! the model a render does not use ([`Features`]); every variant gives the same bits as the general
//! one.
//!
//! Sampling: `samples = n` places one sample in each cell of a `rows × cols = n` grid over the pixel
//! (`rows` the largest divisor of n not above √n; a prime n gives 1 × n strips), jittered within its
//! cell, and averages them (a box filter). With n = 1 the sample is the pixel centre.
//!
//! A sample runs in two halves so that a tile's rays are traced together: [`Frame::prepare`] shades
//! a hit up to its shadow rays, [`Frame::finish`] completes it once they are answered.

use glam::{DVec3, Vec3A};
use smallvec::SmallVec;

use crate::aov::{Aov, LayerSums, Layout};
use crate::geometry::Ray;
use crate::geometry::{ExactRay, Hit, Prim, SHADOW_T_MAX_FRACTION, SurfacePoint};
use crate::material::ShadingMode;
use crate::scene::{OccluderScratch, Scene, ShadowQuery};
use crate::shading::{self, LightTerms, Terms, eval_light64};
use crate::shadows::{self, ILLUSTRATION_COLOURS, Illustrate, ShadowClass, shadow_query};
use crate::variants::{
    F_ALL, F_FOG, F_LAYERS, F_SHADOWS, F_SPEC, F_VERTEX, Features, RenderPath, with_features,
};
use crate::vertex_shading::VertexShading;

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
    /// Whether [`Frame::pixels`] runs the lean path ([`Frame::pixels_lean`]): a beauty-only render
    /// of triangles without specular lobes or flat/Gouraud tables.
    lean: bool,
    /// The instruction set of the lean path's lanes.
    wide: Wide,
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
    /// The shading normal, facing the viewer when lighting is two-sided.
    pub n: Vec3A,
    pub v: Vec3A,
}

/// A primary sample shaded up to its shadow rays ([`Frame::prepare`]).
#[derive(Clone, Copy, Debug)]
struct PendingHit {
    /// The material's own terms; the lights' are added by [`Frame::finish`].
    terms: Terms,
    t: f32,
    p: Vec3A,
    n: Vec3A,
    v: Vec3A,
}

/// One light at a [`PendingHit`].
#[derive(Clone, Copy, Debug)]
struct PendingLight {
    lt: LightTerms,
    reaches: bool,
    n_dot_l: f32,
    /// Index of its shadow ray in the queries, or [`NO_QUERY`].
    query: u32,
}

const NO_QUERY: u32 = u32::MAX;

/// One primary sample on the lean path ([`Frame::pixels_lean`]).
#[derive(Clone, Copy, Debug, Default)]
struct LeanSample {
    /// The material's own terms; the lights' are added once their shadow rays are answered.
    terms: Terms,
    /// The distance from the eye (only computed with fog).
    t: f32,
    hit: bool,
}

/// One light at a [`LeanSample`] that hit: its unshadowed terms and its shadow query.
#[derive(Clone, Copy, Debug)]
struct LeanLight {
    lt: LightTerms,
    /// Index of its shadow ray in the queries, or [`NO_QUERY`] (then nothing can block it).
    query: u32,
}

/// The lean path's buffers, reused from tile to tile.
#[derive(Default)]
struct LeanScratch {
    samples: Vec<LeanSample>,
    /// Per hit sample, one per light, in light order.
    lights: Vec<LeanLight>,
    queries: Vec<ShadowQuery>,
    /// Per light: its constants where it is a point source (lit in lanes), else `None`.
    point_lights: Vec<Option<PointLight>>,
    /// Per light: the current batch's results where it is a point source.
    light_lanes: Vec<LightLanes>,
}

/// Hits shaded together on the lean path; their lanes' arithmetic is written so that the compiler
/// vectorises it (the same IEEE operations in the same order as the one-hit code, so the same bits).
const LANES: usize = 32;

/// Rows x, y, z of [`LANES`] values.
type Lanes3 = [[f32; LANES]; 3];

#[inline(always)]
fn lane3(v: &Lanes3, j: usize) -> Vec3A {
    Vec3A::new(v[0][j], v[1][j], v[2][j])
}

#[inline(always)]
fn set_lane3(v: &mut Lanes3, j: usize, x: Vec3A) {
    v[0][j] = x.x;
    v[1][j] = x.y;
    v[2][j] = x.z;
}

/// Up to [`LANES`] triangle hits as `Scene::triangle_point` gives them, with their rays.
#[derive(Clone, Copy, Default)]
struct SurfLanes {
    p: Lanes3,
    p_error: Lanes3,
    n_sum: Lanes3,
    n_face: Lanes3,
    ray_dir: Lanes3,
}

/// A batch of hits for [`Frame::shade_batch`]: the lanes and what the scalar part needs.
#[derive(Default)]
struct HitBatch {
    n: usize,
    lanes: SurfLanes,
    sample: [u32; LANES],
    object: [u32; LANES],
    material: [u32; LANES],
    /// The triangle index and barycentrics.
    tri: [(u32, [f32; 3]); LANES],
}

impl HitBatch {
    /// Adds the triangle hit `hit` of sample `k` along `ray`.
    #[inline(always)]
    fn push(&mut self, scene: &Scene, k: u32, ray: &Ray, hit: &Hit) {
        let Prim::Triangle { index, b } = hit.prim else {
            unreachable!("the lean path runs only on scenes of triangles");
        };
        let tp = scene.triangle_point(index, b);
        let j = self.n;
        set_lane3(&mut self.lanes.p, j, tp.p);
        set_lane3(&mut self.lanes.p_error, j, tp.p_error);
        set_lane3(&mut self.lanes.n_sum, j, tp.n_sum);
        set_lane3(&mut self.lanes.n_face, j, tp.n_face);
        set_lane3(&mut self.lanes.ray_dir, j, ray.dir);
        self.sample[j] = k;
        self.object[j] = tp.object;
        self.material[j] = tp.material;
        self.tri[j] = (index, b);
        self.n += 1;
    }
}

/// The normals of a batch's lanes, as `Scene::surface` and two-sided lighting make them.
#[derive(Default)]
struct NormalLanes {
    n_shade: Lanes3,
    n_geom: Lanes3,
}

impl NormalLanes {
    fn n_shade(&self, j: usize) -> Vec3A {
        lane3(&self.n_shade, j)
    }

    fn n_geom(&self, j: usize) -> Vec3A {
        lane3(&self.n_geom, j)
    }
}

/// A light without a cone at a position, as the lanes read it.
#[derive(Clone, Copy, Debug)]
struct PointLight {
    position: Vec3A,
    position64: DVec3,
    /// [constant, linear, quadratic] widened.
    attenuation: [f64; 3],
    /// Attenuation [1, 0, 0]: the factor is 1 without arithmetic.
    unattenuated: bool,
    /// The render casts shadow rays for this light.
    shadows: bool,
    /// `Light::has_colour`.
    colour: bool,
    terminator_fix: bool,
}

/// One point light at a batch's lanes: what `eval_light64` (without the specular lobe) and
/// `shadow_query` compute there. Aligned to cache lines, as are its rows, for the lanes' stores.
#[derive(Default)]
#[repr(align(64))]
struct LightLanes {
    /// spot·att (f64).
    k: [f64; LANES],
    /// (n·l · spot·att) rounded to f32, with n·l in f64.
    diffuse_k: [f32; LANES],
    n_dot_l64_positive: [bool; LANES],
    /// A shadow ray is asked for (the light reaches the point and it does not face away).
    ask: [bool; LANES],
    /// The shadow ray exists (the light does not sit on its origin).
    has_ray: [bool; LANES],
    /// The shadow ray starts in the terminator band: it ignores its own object's exits.
    band: [bool; LANES],
    origin: Lanes3,
    dir: Lanes3,
    t_max: [f32; LANES],
}

/// The instruction set the lanes are compiled for, chosen once per render: the widest this CPU has,
/// or the one `PHONGRT_KERNEL` names (as for the ray kernels). Every choice gives the same bits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Wide {
    /// The target's baseline (SSE2 on x86_64; plain Rust elsewhere).
    Base,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Wide {
    fn name(self) -> &'static str {
        match self {
            Wide::Base => "base",
            #[cfg(target_arch = "x86_64")]
            Wide::Avx2 => "avx2",
            #[cfg(target_arch = "x86_64")]
            Wide::Avx512 => "avx512",
        }
    }

    /// The sets this CPU can run, narrowest first.
    fn available() -> Vec<Wide> {
        #[allow(unused_mut)]
        let mut v = vec![Wide::Base];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                v.push(Wide::Avx2);
            }
            if Wide::has_avx512() {
                v.push(Wide::Avx512);
            }
        }
        v
    }

    #[cfg(target_arch = "x86_64")]
    fn has_avx512() -> bool {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx2")
    }

    fn detect() -> Wide {
        #[cfg(target_arch = "x86_64")]
        {
            let kernel = std::env::var("PHONGRT_KERNEL").unwrap_or_default();
            let avx512 = Wide::has_avx512();
            let avx2 = std::arch::is_x86_feature_detected!("avx2");
            match kernel.as_str() {
                "portable" | "sse2" => Wide::Base,
                "avx2" if avx2 => Wide::Avx2,
                _ if avx512 && kernel != "avx2" => Wide::Avx512,
                _ if avx2 => Wide::Avx2,
                _ => Wide::Base,
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        Wide::Base
    }

    /// [`primary_dirs`] compiled for this instruction set.
    #[inline]
    fn primary_dirs(self, scene: &Scene, grid: &SampleGrid, lanes: &SampleLanes, dir: &mut Lanes3) {
        match self {
            Wide::Base => primary_dirs(scene, grid, lanes, dir),
            // SAFETY: `detect` picks these only where the CPU has the features.
            #[cfg(target_arch = "x86_64")]
            Wide::Avx2 => unsafe { primary_dirs_avx2(scene, grid, lanes, dir) },
            #[cfg(target_arch = "x86_64")]
            Wide::Avx512 => unsafe { primary_dirs_avx512(scene, grid, lanes, dir) },
        }
    }

    /// [`shade_lanes`] compiled for this instruction set.
    #[inline]
    fn shade_lanes(
        self,
        s: &SurfLanes,
        two_sided: bool,
        lights: &[Option<PointLight>],
        normals: &mut NormalLanes,
        out: &mut [LightLanes],
    ) {
        match self {
            Wide::Base => shade_lanes(s, two_sided, lights, normals, out),
            // SAFETY: `detect` picks these only where the CPU has the features.
            #[cfg(target_arch = "x86_64")]
            Wide::Avx2 => unsafe { shade_lanes_avx2(s, two_sided, lights, normals, out) },
            #[cfg(target_arch = "x86_64")]
            Wide::Avx512 => unsafe { shade_lanes_avx512(s, two_sided, lights, normals, out) },
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn shade_lanes_avx2(
    s: &SurfLanes,
    two_sided: bool,
    lights: &[Option<PointLight>],
    normals: &mut NormalLanes,
    out: &mut [LightLanes],
) {
    shade_lanes(s, two_sided, lights, normals, out)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq,avx2")]
fn shade_lanes_avx512(
    s: &SurfLanes,
    two_sided: bool,
    lights: &[Option<PointLight>],
    normals: &mut NormalLanes,
    out: &mut [LightLanes],
) {
    shade_lanes(s, two_sided, lights, normals, out)
}

/// Samples of a tile in lanes: pixel (x, y), sample index s and its cell (cx, cy) in the grid.
#[derive(Clone, Copy, Default)]
struct SampleLanes {
    x: [u32; LANES],
    y: [u32; LANES],
    s: [u32; LANES],
    cx: [u32; LANES],
    cy: [u32; LANES],
}

/// The primary directions of the samples in `lanes`: [`SampleGrid::position`] in lanes, then
/// `Camera::perspective_dirs`.
#[inline(always)]
fn primary_dirs(scene: &Scene, grid: &SampleGrid, lanes: &SampleLanes, dir: &mut Lanes3) {
    let (mut fx, mut fy) = ([0.0f32; LANES], [0.0f32; LANES]);
    grid.positions(lanes, &mut fx, &mut fy);
    scene.camera.perspective_dirs(&fx, &fy, dir)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn primary_dirs_avx2(scene: &Scene, grid: &SampleGrid, lanes: &SampleLanes, dir: &mut Lanes3) {
    primary_dirs(scene, grid, lanes, dir)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512vl,avx512bw,avx512dq,avx2")]
fn primary_dirs_avx512(scene: &Scene, grid: &SampleGrid, lanes: &SampleLanes, dir: &mut Lanes3) {
    primary_dirs(scene, grid, lanes, dir)
}

/// `f32::next_up` as selects, so that it vectorises: the same results for every input.
#[inline(always)]
fn next_up(x: f32) -> f32 {
    let bits = x.to_bits();
    let abs = bits & 0x7fff_ffff;
    let next = if abs == 0 {
        1
    } else if bits == abs {
        bits.wrapping_add(1)
    } else {
        bits.wrapping_sub(1)
    };
    if x.is_nan() || bits == f32::INFINITY.to_bits() {
        x
    } else {
        f32::from_bits(next)
    }
}

/// `f32::next_down` as selects, so that it vectorises: the same results for every input.
#[inline(always)]
fn next_down(x: f32) -> f32 {
    let bits = x.to_bits();
    let abs = bits & 0x7fff_ffff;
    let next = if abs == 0 {
        0x8000_0001
    } else if bits == abs {
        bits.wrapping_sub(1)
    } else {
        bits.wrapping_add(1)
    };
    if x.is_nan() || bits == f32::NEG_INFINITY.to_bits() {
        x
    } else {
        f32::from_bits(next)
    }
}

/// The lanes of a batch: the normals of `Scene::surface` turned toward the viewer as
/// `Frame::prepare` does, then for each point light what `Light::illuminate64`, `eval_light64`
/// (without the specular lobe), `shadows::classify`'s test and `shadow_query` compute, written
/// operation for operation as there (glam's dot products are `(x·x' + y·y') + z·z'`), without
/// branches, so that the loops vectorise.
#[inline(always)]
fn shade_lanes(
    s: &SurfLanes,
    two_sided: bool,
    lights: &[Option<PointLight>],
    normals: &mut NormalLanes,
    out: &mut [LightLanes],
) {
    for j in 0..LANES {
        let [sx, sy, sz] = [s.n_sum[0][j], s.n_sum[1][j], s.n_sum[2][j]];
        let [fx, fy, fz] = [s.n_face[0][j], s.n_face[1][j], s.n_face[2][j]];
        // `try_normalize().unwrap_or(n_face)`.
        let rcp = 1.0 / (sx * sx + sy * sy + sz * sz).sqrt();
        let ok = rcp.is_finite() && rcp > 0.0;
        let [nx, ny, nz] = if ok {
            [sx * rcp, sy * rcp, sz * rcp]
        } else {
            [fx, fy, fz]
        };
        // The geometric normal on the shading normal's side.
        let [gx, gy, gz] = if fx * nx + fy * ny + fz * nz < 0.0 {
            [-fx, -fy, -fz]
        } else {
            [fx, fy, fz]
        };
        // Two-sided lighting: both toward the viewer (the geometric normal decides).
        let [dx, dy, dz] = [s.ray_dir[0][j], s.ray_dir[1][j], s.ray_dir[2][j]];
        let back = two_sided && gx * dx + gy * dy + gz * dz > 0.0;
        let flip = |v: f32| if back { -v } else { v };
        [
            normals.n_shade[0][j],
            normals.n_shade[1][j],
            normals.n_shade[2][j],
        ] = [flip(nx), flip(ny), flip(nz)];
        [
            normals.n_geom[0][j],
            normals.n_geom[1][j],
            normals.n_geom[2][j],
        ] = [flip(gx), flip(gy), flip(gz)];
    }
    for (pl, out) in lights.iter().zip(out.iter_mut()) {
        let Some(pl) = pl else { continue };
        point_light_lanes(s, normals, pl, out);
    }
}

/// One point light at every lane (see [`shade_lanes`]).
#[inline(always)]
fn point_light_lanes(s: &SurfLanes, normals: &NormalLanes, pl: &PointLight, out: &mut LightLanes) {
    let [c, lin, q] = pl.attenuation;
    for j in 0..LANES {
        let [px, py, pz] = [s.p[0][j], s.p[1][j], s.p[2][j]];
        // `illuminate64`: toward the light in f64 from the f64 point.
        let vx = pl.position64.x - px as f64;
        let vy = pl.position64.y - py as f64;
        let vz = pl.position64.z - pz as f64;
        let d = (vx * vx + vy * vy + vz * vz).sqrt();
        let inv = 1.0 / d;
        let [lx, ly, lz, d] = if d > 0.0 {
            [vx * inv, vy * inv, vz * inv, d]
        } else {
            [0.0; 4]
        };
        let denom = c + d * (lin + d * q);
        let att = if pl.unattenuated {
            1.0
        } else if denom > 0.0 {
            1.0 / denom
        } else {
            0.0
        };
        let k = 1.0 * att;
        // `eval_light64`: n·l in f64 with the widened shading normal.
        let [nx, ny, nz] = [
            normals.n_shade[0][j],
            normals.n_shade[1][j],
            normals.n_shade[2][j],
        ];
        let n_dot_l64 = nx as f64 * lx + ny as f64 * ly + nz as f64 * lz;
        out.k[j] = k;
        out.diffuse_k[j] = (n_dot_l64 * k) as f32;
        out.n_dot_l64_positive[j] = n_dot_l64 > 0.0;
        // `classify`'s test with the f32 cosine of the rounded l.
        let [lx, ly, lz] = [lx as f32, ly as f32, lz as f32];
        let n_dot_l = nx * lx + ny * ly + nz * lz;
        out.ask[j] = pl.shadows && k != 0.0 && pl.colour && !(n_dot_l <= 0.0);
        // `shadow_query`: the band test, `offset_ray_origin`, then `shadow_ray`'s segment.
        let [gx, gy, gz] = [
            normals.n_geom[0][j],
            normals.n_geom[1][j],
            normals.n_geom[2][j],
        ];
        let g_dot_l = gx * lx + gy * ly + gz * lz;
        out.band[j] = pl.terminator_fix && g_dot_l <= 0.0;
        let [ex, ey, ez] = [s.p_error[0][j], s.p_error[1][j], s.p_error[2][j]];
        let off = gx.abs() * ex + gy.abs() * ey + gz.abs() * ez;
        // `l·n_geom` is `n_geom·l`: the same products, summed in the same order.
        let side = |v: f32| if g_dot_l < 0.0 { -(v * off) } else { v * off };
        let [ox, oy, oz] = [side(gx), side(gy), side(gz)];
        let round = |x: f32, o: f32| {
            if o > 0.0 {
                next_up(x)
            } else if o < 0.0 {
                next_down(x)
            } else {
                x
            }
        };
        let [ax, ay, az] = [round(px + ox, ox), round(py + oy, oy), round(pz + oz, oz)];
        let [tx, ty, tz] = [pl.position.x - ax, pl.position.y - ay, pl.position.z - az];
        let dist = (tx * tx + ty * ty + tz * tz).sqrt();
        out.has_ray[j] = dist > 0.0;
        [out.origin[0][j], out.origin[1][j], out.origin[2][j]] = [ax, ay, az];
        [out.dir[0][j], out.dir[1][j], out.dir[2][j]] = [tx / dist, ty / dist, tz / dist];
        out.t_max[j] = dist * SHADOW_T_MAX_FRACTION;
    }
}

/// Per-thread scratch space of the path, reused from tile to tile, with the rays counted so far and
/// the last [`Frame::pixels`] call's results.
pub struct TileScratch {
    pub counts: RayCounts,
    /// Per pixel: RGBA, and `layout.channels` interleaved layer samples.
    rgba: Vec<[f32; 4]>,
    layers: Vec<f32>,
    /// The current sample's per-light results.
    lights: Vec<LightSample>,
    /// The current pixel's layer sums.
    sums: LayerSums,
    pending: Vec<Option<PendingHit>>,
    plights: SmallVec<[PendingLight; 4]>,
    queries: SmallVec<[ShadowQuery; 4]>,
    answers: Vec<Option<u32>>,
    occluders: OccluderScratch,
    rays: Vec<Ray>,
    /// Each ray in f64 before rounding ([`Scene::primary_ray_exact`]).
    exact: Vec<ExactRay>,
    hits: Vec<Option<Hit>>,
    lean: LeanScratch,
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

impl<'a> Frame<'a> {
    /// Prepares a render with the scene's layers and `extra_aovs`, and `illustrate`: evaluates flat
    /// faces and Gouraud vertices, lays out the layers, and picks the variant of the per-pixel code
    /// (the general one when `PHONGRT_GENERAL_PATH` is set).
    pub fn new(scene: &'a Scene, extra_aovs: &[Aov], illustrate: Option<Illustrate>) -> Frame<'a> {
        Frame::with_path(scene, extra_aovs, illustrate, RenderPath::from_env())
    }

    /// [`Frame::new`] with the per-pixel code chosen by `path`.
    pub fn with_path(
        scene: &'a Scene,
        extra_aovs: &[Aov],
        illustrate: Option<Illustrate>,
        path: RenderPath,
    ) -> Frame<'a> {
        let mut aovs = scene.image.aovs.clone();
        aovs.extend_from_slice(extra_aovs);
        aovs.sort();
        aovs.dedup();
        let vertex = VertexShading::build(scene);
        let layout = Layout::new(&aovs);
        let features = match path {
            RenderPath::General => Features::ALL,
            RenderPath::Specialised => Features::of(scene, &layout, illustrate, &vertex),
        };
        // The lean path leaves out what such a render cannot use: layers, the illustration, the
        // viewer direction (only the specular lobe reads it), the f64 primary rays (only spheres,
        // planes and a local viewer read them) and the flat/Gouraud tables.
        let lean = path == RenderPath::Specialised
            && !features.layers
            && !features.specular
            && !features.vertex
            && scene.triangles_only();
        Frame {
            scene,
            grid: SampleGrid::new(scene.image.samples),
            vertex,
            layout,
            illustrate,
            features,
            lean,
            wide: Wide::detect(),
        }
    }

    /// Whether [`Frame::pixels`] runs the lean path: a beauty-only render of triangles without
    /// specular lobes or flat/Gouraud tables, specialised (not the general path).
    pub fn runs_lean_path(&self) -> bool {
        self.lean
    }

    /// The instruction sets the lean path's lanes can be compiled for on this CPU, narrowest
    /// first: `base` (the target's baseline), `avx2`, `avx512`.
    pub fn lane_sets() -> Vec<&'static str> {
        Wide::available().into_iter().map(Wide::name).collect()
    }

    /// Runs the lean path's lanes on the instruction set `name` (one of [`Frame::lane_sets`]);
    /// false, changing nothing, for any other name. Every choice gives the same bits.
    pub fn set_lanes(&mut self, name: &str) -> bool {
        match Wide::available().into_iter().find(|w| w.name() == name) {
            Some(w) => {
                self.wide = w;
                true
            }
            None => false,
        }
    }

    /// The pixels `pixels` (x, y), in order, into `ts.rgba()` and `ts.layers()`. Their primary rays
    /// are traced together ([`Scene::intersect_all`]) and shaded, then their shadow rays are traced
    /// together ([`Scene::occluders`]), then the samples are finished and summed per pixel in sample
    /// order.
    pub fn pixels(&self, pixels: &[(u32, u32)], ts: &mut TileScratch) {
        if self.lean {
            return match (self.features.fog, self.features.shadows) {
                (false, false) => self.pixels_lean::<false, false>(pixels, ts),
                (false, true) => self.pixels_lean::<false, true>(pixels, ts),
                (true, false) => self.pixels_lean::<true, false>(pixels, ts),
                (true, true) => self.pixels_lean::<true, true>(pixels, ts),
            };
        }
        let ignore = &mut |_: Option<&SampleHit>, _: &[LightSample]| {};
        with_features!(self.features.bits(), F => self.pixels_with::<F>(pixels, ts, ignore))
    }

    /// Pixel (x, y) through the general path (every part of the model evaluated), calling
    /// `observe(hit, lights)` for each of its samples in order (`None` for a miss; the per-light
    /// results are filled only on a hit). Returns the pixel as [`Frame::pixels`] writes it.
    pub fn inspect_pixel(
        &self,
        (x, y): (u32, u32),
        mut observe: impl FnMut(Option<&SampleHit>, &[LightSample]),
    ) -> [f32; 4] {
        let mut ts = TileScratch::new(self.scene.lights.len());
        self.pixels_with::<F_ALL>(&[(x, y)], &mut ts, &mut observe);
        ts.rgba[0]
    }

    #[inline(always)]
    fn pixels_with<const F: u8>(
        &self,
        pixels: &[(u32, u32)],
        ts: &mut TileScratch,
        observe: &mut impl FnMut(Option<&SampleHit>, &[LightSample]),
    ) {
        let scene = self.scene;
        let nl = scene.lights.len();
        let nch = self.layout.channels;
        let grid = &self.grid;
        ts.rays.clear();
        ts.exact.clear();
        ts.rgba.resize(pixels.len(), [0.0; 4]);
        ts.layers.resize(pixels.len() * nch, 0.0);
        for &(x, y) in pixels {
            for s in 0..grid.n {
                let (fx, fy) = grid.position(x, y, s);
                let (ray, exact) = scene.primary_ray_exact(fx, fy);
                ts.rays.push(ray);
                ts.exact.push(exact);
            }
        }
        self.trace::<F>(ts);
        let mut k = 0;
        let mut at = 0;
        for p in 0..pixels.len() {
            let out = &mut ts.layers[p * nch..(p + 1) * nch];
            ts.rgba[p] =
                self.accumulate_pixel::<F>(grid.n, &mut ts.lights, &mut ts.sums, out, |lights| {
                    let h = ts.pending[k].as_ref();
                    k += 1;
                    let hit = h.map(|h| {
                        let pl = &ts.plights[at..at + nl];
                        at += nl;
                        self.finish::<F>(h, pl, &ts.answers, lights)
                    });
                    observe(hit.as_ref(), lights);
                    hit
                });
        }
    }

    /// [`Frame::pixels`] for a beauty-only render of triangles without specular lobes or
    /// flat/Gouraud tables, with fog (`FOG`) and shadow rays (`SHADOWS`) as the features say: the same
    /// operations on the same values as the general path, without what such a render never reads.
    fn pixels_lean<const FOG: bool, const SHADOWS: bool>(
        &self,
        pixels: &[(u32, u32)],
        ts: &mut TileScratch,
    ) {
        let scene = self.scene;
        let grid = &self.grid;
        let nl = scene.lights.len();
        ts.rays.clear();
        if scene.primary_rays_from_eye() {
            // Film positions and directions in lanes of LANES samples.
            let origin = scene.camera.exact.eye.as_vec3a();
            let mut lanes = SampleLanes::default();
            let mut dir: Lanes3 = [[0.0; LANES]; 3];
            let mut n = 0;
            let mut flush = |n: usize, lanes: &SampleLanes, rays: &mut Vec<Ray>| {
                self.wide.primary_dirs(scene, grid, lanes, &mut dir);
                rays.extend((0..n).map(|j| Ray {
                    origin,
                    dir: lane3(&dir, j),
                }));
            };
            for &(x, y) in pixels {
                // Sample s's cell, counted instead of divided.
                let (mut cx, mut cy) = (0, 0);
                for s in 0..grid.n {
                    lanes.x[n] = x;
                    lanes.y[n] = y;
                    lanes.s[n] = s;
                    lanes.cx[n] = cx;
                    lanes.cy[n] = cy;
                    cx += 1;
                    if cx == grid.cols {
                        (cx, cy) = (0, cy + 1);
                    }
                    n += 1;
                    if n == LANES {
                        flush(n, &lanes, &mut ts.rays);
                        n = 0;
                    }
                }
            }
            if n > 0 {
                flush(n, &lanes, &mut ts.rays);
            }
        } else {
            for &(x, y) in pixels {
                for s in 0..grid.n {
                    let (fx, fy) = grid.position(x, y, s);
                    ts.rays.push(scene.primary_ray(fx, fy));
                }
            }
        }
        ts.counts.primary += ts.rays.len() as u64;
        scene.intersect_all(&ts.rays, &mut ts.hits, &mut ts.occluders);
        let lean = &mut ts.lean;
        lean.samples.clear();
        lean.lights.clear();
        lean.queries.clear();
        lean.point_lights.clear();
        lean.point_lights.extend(scene.lights.iter().map(|light| {
            light
                .point_source()
                .map(|(position, position64)| PointLight {
                    position,
                    position64,
                    attenuation: light.attenuation.map(|a| a as f64),
                    unattenuated: light.attenuation == [1.0, 0.0, 0.0],
                    shadows: SHADOWS && light.shadows,
                    colour: light.has_colour(),
                    terminator_fix: scene.terminator_fix,
                })
        }));
        lean.light_lanes.resize_with(nl, LightLanes::default);
        // The hits in batches of LANES, in sample order, so that lights and queries are pushed in
        // the order of the general path.
        let mut batch = HitBatch::default();
        for (k, (ray, &hit)) in ts.rays.iter().zip(&ts.hits).enumerate() {
            let Some(hit) = hit else {
                lean.samples.push(LeanSample::default());
                continue;
            };
            let t = if FOG {
                (hit.t as f64 + scene.primary_offset(ray)) as f32
            } else {
                0.0
            };
            lean.samples.push(LeanSample {
                terms: Terms::default(),
                t,
                hit: true,
            });
            batch.push(scene, k as u32, ray, &hit);
            if batch.n == LANES {
                self.shade_batch(&batch, lean, &mut ts.counts);
                batch.n = 0;
            }
        }
        if batch.n > 0 {
            self.shade_batch(&batch, lean, &mut ts.counts);
        }
        scene.occluders(&lean.queries, &mut ts.answers, &mut ts.occluders);
        // Each pixel: its samples' terms completed with the verdicts, summed in sample order.
        let fog = if FOG { scene.fog } else { None };
        let (f_miss, bg) = match fog {
            Some(fg) if fg.background => (0.0, fg.color),
            _ => (1.0, Vec3A::ZERO),
        };
        let miss = scene.image.background * f_miss + bg;
        let n = grid.n as usize;
        let inv = 1.0 / grid.n as f32;
        ts.rgba.resize(pixels.len(), [0.0; 4]);
        ts.layers.resize(pixels.len() * self.layout.channels, 0.0);
        let mut at = 0;
        for (rgba, samples) in ts.rgba.iter_mut().zip(lean.samples.chunks_exact(n)) {
            let mut beauty = Vec3A::ZERO;
            let mut covered = 0u32;
            for sample in samples {
                if !sample.hit {
                    beauty += miss;
                    continue;
                }
                covered += 1;
                let mut terms = sample.terms;
                for ll in &lean.lights[at..at + nl] {
                    let blocked = ll.query != NO_QUERY && ts.answers[ll.query as usize].is_some();
                    let vis = if blocked { 0.0 } else { 1.0 };
                    terms.ambient += ll.lt.ambient;
                    terms.diffuse += ll.lt.diffuse * vis;
                    terms.specular += ll.lt.specular * vis;
                }
                at += nl;
                let f = fog.map_or(1.0, |fg| fg.factor(sample.t));
                let fog_part = fog.map_or(Vec3A::ZERO, |fg| fg.color * (1.0 - f));
                beauty += terms.total() * f + fog_part;
            }
            *rgba = [
                beauty.x * inv,
                beauty.y * inv,
                beauty.z * inv,
                covered as f32 * inv,
            ];
        }
    }

    /// The lean path's shading of a batch of hits, in lanes: normals, then each point light at
    /// every lane ([`shade_lanes`]); then per hit, in order, the material's terms into its sample,
    /// each light's terms and shadow query pushed (other lights evaluated one hit at a time, as
    /// [`Frame::prepare`] does).
    fn shade_batch(&self, batch: &HitBatch, lean: &mut LeanScratch, counts: &mut RayCounts) {
        let scene = self.scene;
        let mut normals = NormalLanes::default();
        self.wide.shade_lanes(
            &batch.lanes,
            scene.lighting.two_sided,
            &lean.point_lights,
            &mut normals,
            &mut lean.light_lanes,
        );
        for j in 0..batch.n {
            let material = &scene.materials[batch.material[j] as usize];
            let k = batch.sample[j] as usize;
            lean.samples[k].terms = shading::base_terms(&scene.lighting, material);
            let n_shade = normals.n_shade(j);
            let n_geom = normals.n_geom(j);
            for (i, light) in scene.lights.iter().enumerate() {
                let mut query = NO_QUERY;
                let lt = match &lean.point_lights[i] {
                    Some(_) => {
                        let out = &lean.light_lanes[i];
                        // `eval_light64` without the specular lobe, from the lanes' values.
                        let mut lt = LightTerms::default();
                        if out.k[j] != 0.0 {
                            lt.ambient = material.ambient * light.ambient * (out.k[j] as f32);
                            if out.n_dot_l64_positive[j] {
                                lt.diffuse = material.diffuse * light.diffuse * out.diffuse_k[j];
                            }
                        }
                        if out.ask[j] {
                            counts.shadow += 1;
                            if out.has_ray[j] {
                                query = lean.queries.len() as u32;
                                lean.queries.push(ShadowQuery {
                                    ray: Ray {
                                        origin: lane3(&out.origin, j),
                                        dir: lane3(&out.dir, j),
                                    },
                                    t_max: out.t_max[j],
                                    exits_of: out.band[j].then_some(batch.object[j]),
                                });
                            }
                        }
                        lt
                    }
                    None => {
                        // Other lights one hit at a time, as `Frame::prepare` does.
                        let p = lane3(&batch.lanes.p, j);
                        let n_shade64 = n_shade.as_dvec3();
                        let sp = SurfacePoint {
                            p,
                            p64: p.as_dvec3(),
                            n_shade64,
                            p_error: lane3(&batch.lanes.p_error, j),
                            n_geom,
                            n_shade,
                            object: batch.object[j],
                            material: batch.material[j],
                            prim: Prim::Triangle {
                                index: batch.tri[j].0,
                                b: batch.tri[j].1,
                            },
                        };
                        let (lighting, p64) = (&scene.lighting, sp.p64);
                        // No specular lobe: the viewer direction is never read.
                        let e = eval_light64::<false>(
                            lighting,
                            light,
                            material,
                            p,
                            p64,
                            n_shade64,
                            DVec3::ZERO,
                        );
                        let inc = e.incident;
                        // The test of `shadows::classify`: a shadow ray where the light reaches a
                        // point that does not face away from it (a NaN cosine asks too).
                        let n_dot_l = n_shade.dot(inc.l);
                        if self.features.shadows && light.shadows && e.reaches && !(n_dot_l <= 0.0)
                        {
                            counts.shadow += 1;
                            if let Some(q) = shadow_query(scene, &sp, light.position(), &inc) {
                                query = lean.queries.len() as u32;
                                lean.queries.push(q);
                            }
                        }
                        e.terms
                    }
                };
                lean.lights.push(LeanLight { lt, query });
            }
        }
    }

    /// The rays in `ts.rays` (f64 originals in `ts.exact`): closest hits, each hit prepared, the
    /// shadow rays answered.
    #[inline(always)]
    fn trace<const F: u8>(&self, ts: &mut TileScratch) {
        let scene = self.scene;
        ts.pending.clear();
        ts.plights.clear();
        ts.queries.clear();
        ts.counts.primary += ts.rays.len() as u64;
        scene.intersect_all(&ts.rays, &mut ts.hits, &mut ts.occluders);
        for ((ray, exact), &hit) in ts.rays.iter().zip(&ts.exact).zip(&ts.hits) {
            let h = self.prepare::<F>(
                ray,
                exact,
                hit,
                &mut ts.counts,
                &mut ts.plights,
                &mut ts.queries,
            );
            ts.pending.push(h);
        }
        scene.occluders(&ts.queries, &mut ts.answers, &mut ts.occluders);
    }

    /// One pixel from its `n` samples, `sample(lights)` shading the next one: the box-filtered
    /// average, coverage in alpha, and the requested layers written into `out`.
    #[inline(always)]
    fn accumulate_pixel<const F: u8>(
        &self,
        n: u32,
        lights: &mut [LightSample],
        sums: &mut LayerSums,
        out: &mut [f32],
        mut sample: impl FnMut(&mut [LightSample]) -> Option<SampleHit>,
    ) -> [f32; 4] {
        let fog_on = F & F_FOG != 0;
        let layers_on = F & F_LAYERS != 0;
        let scene = self.scene;
        let fog = if fog_on { scene.fog } else { None };
        let layers = layers_on && !self.layout.aovs.is_empty();
        let illustrate = if layers_on { self.illustrate } else { None };
        let mut beauty = Vec3A::ZERO;
        let mut covered = 0u32;
        if layers {
            sums.clear();
        }
        for _ in 0..n {
            let Some(hit) = sample(lights) else {
                // A miss: the background, fogged as at infinite distance when asked.
                let (f, bg) = match fog {
                    Some(fg) if fg.background => (0.0, fg.color),
                    _ => (1.0, Vec3A::ZERO),
                };
                let c = scene.image.background * f + bg;
                if illustrate.is_none() {
                    beauty += c;
                }
                if layers {
                    sums.add_miss(scene.image.background * f, bg);
                }
                continue;
            };
            covered += 1;
            // Fog by the distance along the primary ray.
            let f = fog.map_or(1.0, |fg| fg.factor(hit.t));
            let fog_part = fog.map_or(Vec3A::ZERO, |fg| fg.color * (1.0 - f));
            match illustrate {
                None => beauty += hit.terms.total() * f + fog_part,
                Some(ill) => {
                    let class = ill.class_at(lights.len(), |i| lights[i].class);
                    let shade = 0.55 + 0.45 * hit.n.dot(hit.v).abs();
                    beauty += Vec3A::from(ILLUSTRATION_COLOURS[class as usize]) * shade;
                }
            }
            if !layers {
                continue;
            }
            sums.add_hit(&hit.terms, f, fog_part, hit.t, hit.p, hit.n);
            if self.layout.per_light {
                for (i, ls) in lights.iter().enumerate() {
                    sums.add_light(i, ls.class, ls.contribution * f, ls.occluder);
                }
            }
        }
        let inv = 1.0 / n as f32;
        if layers {
            sums.write(&self.layout, out, inv, covered, scene.origin);
        }
        [
            beauty.x * inv,
            beauty.y * inv,
            beauty.z * inv,
            covered as f32 * inv,
        ]
    }

    /// The first half of a sample: the closest hit and each light's unshadowed terms, pushed to
    /// `plights` (one per light, in order), and the shadow rays the sample needs, pushed to
    /// `queries`; `None` on a miss. [`Frame::finish`] completes the sample once the shadow rays are
    /// answered. Without `F_SPEC` no specular lobe, without `F_VERTEX` no flat/Gouraud table lookup,
    /// without `F_SHADOWS` no shadow rays.
    #[inline(always)]
    fn prepare<const F: u8>(
        &self,
        ray: &Ray,
        exact: &ExactRay,
        hit: Option<Hit>,
        counts: &mut RayCounts,
        plights: &mut SmallVec<[PendingLight; 4]>,
        queries: &mut SmallVec<[ShadowQuery; 4]>,
    ) -> Option<PendingHit> {
        let spec_on = F & F_SPEC != 0;
        let vertex_on = F & F_VERTEX != 0;
        let shadows_on = F & F_SHADOWS != 0;
        let scene = self.scene;
        // 1. The closest hit (`scene.intersect(ray, ∞)`).
        let hit = hit?;
        let mut sp = scene.surface(ray, &hit);
        // Spheres and planes: the point and normal where the f64 ray meets them (the f32 ray's
        // rounding would otherwise shift a sharp highlight or a silhouette's shading).
        scene.refine_surface(&mut sp, exact);
        // 2. Two-sided lighting: turn both normals toward the viewer (the geometric normal decides).
        let back = scene.lighting.two_sided && sp.n_geom.dot(ray.dir) > 0.0;
        if back {
            sp.n_geom = -sp.n_geom;
            sp.n_shade = -sp.n_shade;
            sp.n_shade64 = -sp.n_shade64;
        }
        // 3. Viewer direction: the primary ray reversed, or OpenGL's infinite viewer (f64 for the
        //    equation, from the f64 ray: -ray.dir's rounding would shift a sharp highlight).
        let (v, v64) = shading::viewer(&scene.lighting, &scene.camera, || (-ray.dir, -exact.1));
        // 4. Where the light terms come from: the flat/Gouraud tables, or the equation right here.
        let cached = match sp.prim {
            Prim::Triangle { index, b } if vertex_on && self.vertex.covers(index) => {
                Some((index, b))
            }
            _ => None,
        };
        // The normal the shading method lights this point with decides "self".
        let n_class = match cached {
            Some((index, _)) if scene.object_shading[sp.object as usize] == ShadingMode::Flat => {
                let n = scene.triangle(index).n_face;
                if back { -n } else { n }
            }
            _ => sp.n_shade,
        };
        let material = &scene.materials[sp.material as usize];
        let terms = shading::base_terms(&scene.lighting, material);
        for (i, light) in scene.lights.iter().enumerate() {
            // 5. This light's unshadowed terms and what reaches the point.
            let (lt, inc, reaches) = match cached {
                Some((index, b)) => {
                    let inc = light.illuminate64(sp.p, sp.p64).to_f32();
                    let lt = self.vertex.terms(index, b, back as usize, i);
                    (lt, inc, light.reaches((inc.spot * inc.attenuation) as f64))
                }
                None => {
                    let (lighting, p, p64, n64) = (&scene.lighting, sp.p, sp.p64, sp.n_shade64);
                    let e = if spec_on {
                        eval_light64::<true>(lighting, light, material, p, p64, n64, v64)
                    } else {
                        eval_light64::<false>(lighting, light, material, p, p64, n64, v64)
                    };
                    (e.terms, e.incident, e.reaches)
                }
            };
            // 6. A shadow ray only where light can arrive (the test `finish` repeats with its verdict).
            let n_dot_l = n_class.dot(inc.l);
            let mut query = NO_QUERY;
            shadows::classify(reaches, n_dot_l, || {
                if !shadows_on || !light.shadows {
                    return false;
                }
                counts.shadow += 1;
                if let Some(q) = shadow_query(scene, &sp, light.position(), &inc) {
                    query = queries.len() as u32;
                    queries.push(q);
                }
                false
            });
            plights.push(PendingLight {
                lt,
                reaches,
                n_dot_l,
                query,
            });
        }
        Some(PendingHit {
            terms,
            // The distance from the eye: the primary ray may start nearer the scene.
            t: (hit.t as f64 + scene.primary_offset(ray)) as f32,
            p: sp.p,
            n: sp.n_shade,
            v,
        })
    }

    /// The second half of a sample: classes, visibility and the sum of the lights' terms (in light
    /// order), with `answers[q]` the occluder of shadow query `q`; without `F_LAYERS` no per-light
    /// samples in `lights`.
    #[inline(always)]
    fn finish<const F: u8>(
        &self,
        h: &PendingHit,
        plights: &[PendingLight],
        answers: &[Option<u32>],
        lights: &mut [LightSample],
    ) -> SampleHit {
        let layers_on = F & F_LAYERS != 0;
        let mut terms = h.terms;
        for (i, pl) in plights.iter().enumerate() {
            let mut occluder = None;
            let class = shadows::classify(pl.reaches, pl.n_dot_l, || {
                if pl.query == NO_QUERY {
                    return false;
                }
                occluder = answers[pl.query as usize];
                occluder.is_some()
            });
            let vis = if class == ShadowClass::Cast { 0.0 } else { 1.0 };
            // 7. Add the light's share: ambient always, diffuse and specular where visible.
            let lt = &pl.lt;
            terms.ambient += lt.ambient;
            terms.diffuse += lt.diffuse * vis;
            terms.specular += lt.specular * vis;
            if layers_on {
                lights[i] = LightSample {
                    contribution: lt.with_visibility(vis),
                    class,
                    occluder,
                    terms: LightTerms {
                        ambient: lt.ambient,
                        diffuse: lt.diffuse * vis,
                        specular: lt.specular * vis,
                    },
                    n_dot_l: pl.n_dot_l,
                };
            }
        }
        SampleHit {
            terms,
            t: h.t,
            p: h.p,
            n: h.n,
            v: h.v,
        }
    }
}

/// The unfogged terms of the first surface along `ray`, or `None` on a miss: the general path on
/// a one-ray slice (for tests; it prepares a [`Frame`] per call).
pub fn shade_ray(scene: &Scene, ray: &Ray, counts: &mut RayCounts) -> Option<Terms> {
    let frame = Frame::new(scene, &[], None);
    let mut ts = TileScratch::new(scene.lights.len());
    ts.rays.push(*ray);
    ts.exact.push((ray.origin.as_dvec3(), ray.dir.as_dvec3()));
    frame.trace::<F_ALL>(&mut ts);
    counts.primary += ts.counts.primary;
    counts.shadow += ts.counts.shadow;
    let h = ts.pending[0].as_ref()?;
    Some(
        frame
            .finish::<F_ALL>(h, &ts.plights, &ts.answers, &mut ts.lights)
            .terms,
    )
}

/// Stratified sample positions within a pixel.
#[derive(Clone, Copy, Debug)]
pub struct SampleGrid {
    pub n: u32,
    rows: u32,
    cols: u32,
}

impl SampleGrid {
    pub fn new(n: u32) -> SampleGrid {
        let n = n.max(1);
        let mut rows = (n as f64).sqrt() as u32;
        while rows > 1 && !n.is_multiple_of(rows) {
            rows -= 1;
        }
        let rows = rows.max(1);
        SampleGrid {
            n,
            rows,
            cols: n / rows,
        }
    }

    /// Film position (pixels from the top-left corner) of sample `s` of pixel (x, y).
    #[inline]
    pub fn position(&self, x: u32, y: u32, s: u32) -> (f32, f32) {
        if self.n == 1 {
            return (x as f32 + 0.5, y as f32 + 0.5);
        }
        let (cx, cy) = (s % self.cols, s / self.cols);
        let hsh = hash3(x, y, s);
        let jx = (hsh >> 40) as f32 * (1.0 / 16_777_216.0);
        let jy = ((hsh >> 16) & 0xff_ffff) as f32 * (1.0 / 16_777_216.0);
        (
            x as f32 + (cx as f32 + jx) / self.cols as f32,
            y as f32 + (cy as f32 + jy) / self.rows as f32,
        )
    }

    /// [`SampleGrid::position`] of every lane, with each sample's cell given (`s % cols`,
    /// `s / cols`): the same operations, without branches, so that the loop vectorises. The
    /// jitters are below 2^24, so converting them from u32 gives the same floats as from u64.
    #[inline(always)]
    fn positions(&self, lanes: &SampleLanes, fx: &mut [f32; LANES], fy: &mut [f32; LANES]) {
        if self.n == 1 {
            for j in 0..LANES {
                fx[j] = lanes.x[j] as f32 + 0.5;
                fy[j] = lanes.y[j] as f32 + 0.5;
            }
            return;
        }
        let (cols, rows) = (self.cols as f32, self.rows as f32);
        for j in 0..LANES {
            let hsh = hash3(lanes.x[j], lanes.y[j], lanes.s[j]);
            let jx = ((hsh >> 40) as u32) as f32 * (1.0 / 16_777_216.0);
            let jy = (((hsh >> 16) & 0xff_ffff) as u32) as f32 * (1.0 / 16_777_216.0);
            fx[j] = lanes.x[j] as f32 + (lanes.cx[j] as f32 + jx) / cols;
            fy[j] = lanes.y[j] as f32 + (lanes.cy[j] as f32 + jy) / rows;
        }
    }
}

/// A 64-bit mix of three integers (SplitMix64 finaliser over a packed key).
#[inline(always)]
fn hash3(x: u32, y: u32, s: u32) -> u64 {
    let mut z = ((x as u64) << 32 | y as u64) ^ (s as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::{next_down, next_up};

    /// The select forms agree with the standard library on every kind of float: zeros of both
    /// signs, subnormals, the largest finite values, infinities, NaNs, and a sweep of bit patterns.
    #[test]
    fn next_up_and_down_match_std() {
        let special = [
            0.0f32,
            -0.0,
            f32::from_bits(1),
            f32::from_bits(0x8000_0001),
            f32::MIN_POSITIVE,
            f32::MAX,
            f32::MIN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
            -f32::NAN,
            1.0,
            -1.0,
        ];
        let sweep = (0..=u32::MAX).step_by(4099).map(f32::from_bits);
        for x in special.into_iter().chain(sweep) {
            assert_eq!(
                next_up(x).to_bits(),
                x.next_up().to_bits(),
                "next_up({x:e})"
            );
            assert_eq!(
                next_down(x).to_bits(),
                x.next_down().to_bits(),
                "next_down({x:e})"
            );
        }
    }
}
