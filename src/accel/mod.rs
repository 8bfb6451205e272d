//! Ray acceleration: BVH builds, the workarounds obvhs's rays need ([`bvh_ray`]), the traversal
//! kernels, and the grouping of rays into packets.
//!
//! This file is the only one in the crate that uses obvhs: it builds the trees and imports the few
//! obvhs items the module's other files need (the tree and node types, its ray, and its one-ray
//! `traverse!` macro), which they take from here as `super::…`.
//!
//! Two structures: [`Triangles`] (the mesh triangles in BVH order with the watertight test) and
//! [`Boxes`] (a BVH over boxes whose primitives the caller tests, for spheres). Each answers the two
//! query verbs, closest hit and any hit, for one ray and for a slice of rays traced in packets.
//!
//! The node test runs on one of four [`Kernel`]s, chosen once per process from the CPU (or forced
//! with `PHONGRT_KERNEL`): portable Rust, SSE2 (4 rays per instruction), AVX2 (8) and AVX-512 (16).
//! They give bit-identical answers: the same operations on the same values (see [`lanes`]).

mod cull;
mod lanes;

use glam::Vec3A;
use obvhs::BvhBuildParams;
use std::sync::OnceLock;
use std::time::Duration;

use crate::geometry::Ray;
use lanes::Portable;

// The obvhs items the module's other files use (private imports: visible to the submodules only).
use obvhs::cwbvh::{CwBvh, node::CwBvhNode};
use obvhs::ray::Ray as BvhRay;
use obvhs::traverse;

/// The length of the direction handed to obvhs: 2^-24 (exact in binary floating point).
///
/// obvhs 0.4's CWBVH node test clamps the entry distance to a hard-coded 1e-4 *in units of the ray
/// direction's length*, so with unit directions anything nearer than 1e-4 world units is missed (a contact
/// shadow at 1e-3 scene scale, say). With this length the blind zone shrinks to 6e-12 world units, and
/// because the factor is a power of two, `t_bvh = t_world / DIR_SCALE` is exact.
pub const DIR_SCALE: f32 = 1.0 / 16_777_216.0;
/// `1 / DIR_SCALE`.
pub const INV_DIR_SCALE: f32 = 16_777_216.0;

/// The largest reciprocal we hand obvhs; see [`bvh_ray`].
const MAX_INV_DIR: f32 = 1e30;

/// Builds the obvhs ray for `ray`, searching `(0, t_max)` world units.
///
/// Works around three obvhs 0.4 behaviours:
/// 1. CWBVH picks the child order from `direction < 0` but computes slabs from `1/direction`; for a
///    `-0.0` component the two disagree and the ray misses everything. Adding `+0.0` turns `-0.0` into `+0.0`.
/// 2. The direction is scaled by [`DIR_SCALE`] (see there) to move the 1e-4 blind zone out of the way.
/// 3. `Ray::new` replaces reciprocals of components below `f32::EPSILON` by ±2^23, which is wrong for
///    scaled directions and too small for near-parallel rays; we compute exact reciprocals, capped at
///    1e30 so that quantised node extents times the reciprocal stay finite (no inf·0 = NaN).
#[inline]
fn bvh_ray(ray: &Ray, t_max: f32) -> BvhRay {
    let direction = ray.dir * DIR_SCALE + Vec3A::ZERO;
    // Per component: 1/x, or ±MAX_INV_DIR (the sign of x) where that is larger in magnitude.
    let r = Vec3A::ONE / direction;
    let cap = Vec3A::splat(MAX_INV_DIR);
    let inv_direction = Vec3A::select(r.abs().cmpgt(cap), cap.copysign(direction), r);
    BvhRay {
        origin: ray.origin,
        direction,
        inv_direction,
        tmin: 0.0,
        tmax: t_max * INV_DIR_SCALE,
    }
}

/// An implementation of the node test.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Plain Rust, every target (8 rays per step, no SIMD intrinsics).
    Portable,
    /// x86_64 baseline: 4 rays per instruction.
    Sse2,
    /// 8 rays per instruction.
    Avx2,
    /// AVX-512F/BW/VL: 16 rays per instruction.
    Avx512,
}

impl Kernel {
    pub const ALL: [Kernel; 4] = [Kernel::Portable, Kernel::Sse2, Kernel::Avx2, Kernel::Avx512];

    /// The name `PHONGRT_KERNEL` takes.
    pub fn name(self) -> &'static str {
        match self {
            Kernel::Portable => "portable",
            Kernel::Sse2 => "sse2",
            Kernel::Avx2 => "avx2",
            Kernel::Avx512 => "avx512",
        }
    }

    /// Whether this CPU can run the kernel.
    pub fn available(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            match self {
                Kernel::Portable | Kernel::Sse2 => true,
                Kernel::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
                Kernel::Avx512 => {
                    std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("avx512f")
                        && std::arch::is_x86_feature_detected!("avx512bw")
                        && std::arch::is_x86_feature_detected!("avx512vl")
                }
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Kernel::Portable
        }
    }

    /// The kernels this CPU can run, narrowest first.
    pub fn available_all() -> Vec<Kernel> {
        Kernel::ALL.into_iter().filter(|k| k.available()).collect()
    }

    /// The widest kernel this CPU can run.
    pub fn best() -> Kernel {
        *Kernel::available_all().last().unwrap_or(&Kernel::Portable)
    }

    /// The kernel named by `PHONGRT_KERNEL` (unset or empty: [`Kernel::best`]), or a message naming
    /// the variable and the kernels available when the name is unknown or this CPU cannot run it.
    pub fn from_env() -> Result<Kernel, String> {
        let name = match std::env::var("PHONGRT_KERNEL") {
            Err(std::env::VarError::NotPresent) => return Ok(Kernel::best()),
            Err(std::env::VarError::NotUnicode(v)) => v.to_string_lossy().into_owned(),
            Ok(v) => v,
        };
        if name.is_empty() {
            return Ok(Kernel::best());
        }
        let avail: Vec<&str> = Kernel::available_all().iter().map(|k| k.name()).collect();
        match Kernel::ALL.into_iter().find(|k| k.name() == name) {
            Some(k) if k.available() => Ok(k),
            Some(_) => Err(format!(
                "PHONGRT_KERNEL={name}: this CPU cannot run that kernel; available here: {}",
                avail.join(", ")
            )),
            None => Err(format!(
                "PHONGRT_KERNEL={name}: unknown kernel; known: portable, sse2, avx2, avx512; available here: {}",
                avail.join(", ")
            )),
        }
    }

    /// The process's kernel: [`Kernel::from_env`], decided once. Panics on a bad `PHONGRT_KERNEL`
    /// (the binary checks it first and exits with code 2).
    pub fn current() -> Kernel {
        static K: OnceLock<Kernel> = OnceLock::new();
        *K.get_or_init(|| Kernel::from_env().unwrap_or_else(|m| panic!("{m}")))
    }
}

/// The obvhs build preset named by the developer switch `PHONGRT_BVH` (`fastest`, `very_fast`,
/// `fast`, `medium`, `slow`, `very_slow`; unset or empty: `medium`), for measuring build quality
/// against traversal speed; an unknown name is a message (the binary checks it at start, exit 2).
pub fn build_params_from_env() -> Result<BvhBuildParams, String> {
    Ok(match std::env::var("PHONGRT_BVH").as_deref() {
        Err(_) | Ok("") | Ok("medium") => BvhBuildParams::medium_build(),
        Ok("fastest") => BvhBuildParams::fastest_build(),
        Ok("very_fast") => BvhBuildParams::very_fast_build(),
        Ok("fast") => BvhBuildParams::fast_build(),
        Ok("slow") => BvhBuildParams::slow_build(),
        Ok("very_slow") => BvhBuildParams::very_slow_build(),
        Ok(other) => {
            return Err(format!(
                "PHONGRT_BVH={other}: unknown preset; one of fastest, very_fast, fast, medium, slow, very_slow"
            ));
        }
    })
}

/// [`build_params_from_env`] for the builds (the binary has refused a bad name before any build).
fn build_params() -> BvhBuildParams {
    build_params_from_env().unwrap_or_else(|m| panic!("{m}"))
}

/// A built CWBVH and the kernel its queries run on.
struct Tree {
    bvh: CwBvh,
    kernel: Kernel,
}

impl Tree {
    /// Takes a built tree; returns it with its BVH order (slot `i` holds primitive `order[i]`).
    fn new(bvh: CwBvh) -> (Tree, Vec<u32>) {
        let order = bvh.primitive_indices.clone();
        let kernel = Kernel::current();
        (Tree { bvh, kernel }, order)
    }

    /// The CWBVH over triangles `tris`.
    fn triangles(tris: &[[Vec3A; 3]]) -> (Tree, Vec<u32>) {
        let ob: Vec<obvhs::triangle::Triangle> = tris
            .iter()
            .map(|&[v0, v1, v2]| obvhs::triangle::Triangle { v0, v1, v2 })
            .collect();
        let mut time = Duration::default();
        Tree::new(obvhs::cwbvh::builder::build_cwbvh_from_tris(
            &ob,
            build_params(),
            &mut time,
        ))
    }

    /// The CWBVH over boxes `[min, max]`.
    fn boxes(boxes: &[(Vec3A, Vec3A)]) -> (Tree, Vec<u32>) {
        let prims: Vec<BoxPrim> = boxes.iter().map(|&(lo, hi)| BoxPrim(lo, hi)).collect();
        let mut time = Duration::default();
        Tree::new(obvhs::cwbvh::builder::build_cwbvh(
            &prims,
            build_params(),
            &mut time,
        ))
    }

    fn set_kernel(&mut self, kernel: Kernel) {
        assert!(kernel.available(), "kernel {} not available", kernel.name());
        self.kernel = kernel;
    }
}

/// Evaluates `$body` with the type `$l` set to the lanes type of kernel `$k`, inside a function
/// compiled for that kernel's instruction set (so the generic code inlined into it uses those
/// instructions; the closure is forced inline, since one left out of line is compiled without
/// them and calls every intrinsic: 10-20x slower). `$body` may call the kernel's unsafe functions: the kernel was checked available
/// when it was chosen.
macro_rules! dispatch {
    ($k:expr, $l:ident => $body:expr) => {{
        match $k {
            #[cfg(target_arch = "x86_64")]
            Kernel::Sse2 => dispatch!(@arm $l = lanes::Sse2, $body),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => dispatch!(@arm $l = lanes::Avx2, with_avx2(#[inline(always)] || $body)),
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => dispatch!(@arm $l = lanes::Avx512, with_avx512(#[inline(always)] || $body)),
            _ => dispatch!(@arm $l = Portable, $body),
        }
    }};
    (@arm $l:ident = $t:ty, $e:expr) => {{
        type $l = $t;
        #[allow(unused_unsafe)]
        unsafe {
            $e
        }
    }};
}

/// Runs `f` inside a function compiled with AVX2 enabled, so that `f` (inlined) is too.
///
/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn with_avx2<R>(f: impl FnOnce() -> R) -> R {
    f()
}

/// Runs `f` inside a function compiled with AVX-512F/BW/VL enabled.
///
/// # Safety
/// The CPU must have AVX-512F, BW and VL.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512bw,avx512vl")]
#[inline]
unsafe fn with_avx512<R>(f: impl FnOnce() -> R) -> R {
    f()
}

// (After `dispatch!`, which they and their tests use.)
mod packets;
mod triangles;
mod walk;
pub use packets::{HitRows, PacketScratch, RayBlock};
pub use triangles::{TriHit, Triangles};

/// An axis-aligned box as obvhs's builder takes it.
struct BoxPrim(Vec3A, Vec3A);

impl obvhs::Boundable for BoxPrim {
    fn aabb(&self) -> obvhs::aabb::Aabb {
        obvhs::aabb::Aabb::new(self.0, self.1)
    }
}

/// A CWBVH over boxes (`[min, max]`), whose primitives the caller tests.
pub struct Boxes {
    tree: Tree,
}

impl Boxes {
    /// Builds the BVH; returns it with the BVH order (BVH slot `i` holds box `order[i]`).
    pub fn build(boxes: &[(Vec3A, Vec3A)]) -> (Boxes, Vec<u32>) {
        let (tree, order) = Tree::boxes(boxes);
        (Boxes { tree }, order)
    }

    pub fn set_kernel(&mut self, kernel: Kernel) {
        self.tree.set_kernel(kernel);
    }

    /// The kernel its queries run on.
    pub fn kernel(&self) -> Kernel {
        self.tree.kernel
    }

    /// The closest primitive along `ray` in `(0, t_max)`: `f(t_max, i)` tests primitive `i` (BVH
    /// order) for a hit nearer than `t_max` (world units). Returns its index and distance.
    pub fn closest(
        &self,
        ray: &Ray,
        t_max: f32,
        mut f: impl FnMut(f32, usize) -> Option<f32>,
    ) -> Option<(u32, f32)> {
        let node_ray = bvh_ray(ray, t_max);
        let found = dispatch!(self.tree.kernel, L => walk::closest::<L>(&self.tree.bvh, &node_ray, |tmax, id| {
            f(tmax * DIR_SCALE, id).map_or(f32::INFINITY, |t| t * INV_DIR_SCALE)
        }));
        found.map(|(i, t)| (i, t * DIR_SCALE))
    }

    /// Whether some primitive `f(t_max, i)` hits in `(0, t_max)`; stops at the first.
    pub fn any(&self, ray: &Ray, t_max: f32, mut f: impl FnMut(f32, usize) -> Option<f32>) -> bool {
        let node_ray = bvh_ray(ray, t_max);
        dispatch!(self.tree.kernel, L => walk::any::<L>(&self.tree.bvh, &node_ray, |tmax, id| {
            f(tmax * DIR_SCALE, id).map_or(f32::INFINITY, |t| t * INV_DIR_SCALE)
        }))
    }
}

/// The accel tests' random numbers: a 64-bit linear congruential generator (Knuth's MMIX
/// constants) from `seed`, each call a float in [0, 1) from the state's top 24 bits.
#[cfg(test)]
pub(crate) fn test_rng(mut seed: u64) -> impl FnMut() -> f32 {
    move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 40) as f32 / (1u64 << 24) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Our octant key is obvhs's traversal key.
    #[test]
    fn octant_key_matches_obvhs() {
        let (bvh, _) = Boxes::build(&[(Vec3A::ZERO, Vec3A::ONE)]);
        for i in 0..27 {
            let c = |k: i32| [-1.0f32, 0.0, 1.0][((i / 3i32.pow(k as u32)) % 3) as usize];
            let d = Vec3A::new(c(0), c(1), c(2));
            assert_eq!(
                walk::oct_inv4(d),
                bvh.tree.bvh.new_traversal(d).oct_inv4,
                "{d}"
            );
        }
    }
}
