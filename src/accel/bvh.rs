//! obvhs's only `use` site: the tree, node and ray types the other accel files take from here, the
//! BVH builds ([`Tree`]), and the workarounds obvhs's rays need ([`bvh_ray`]).

use glam::Vec3A;
use obvhs::BvhBuildParams;
use std::time::Duration;

use crate::geometry::Ray;
use crate::util::cpu::Kernel;

// The obvhs items the module's other files use.
pub(super) use obvhs::cwbvh::{CwBvh, node::CwBvhNode};
pub(super) use obvhs::ray::Ray as BvhRay;
pub(super) use obvhs::traverse;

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
pub(super) const MAX_INV_DIR: f32 = 1e30;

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
pub(super) fn bvh_ray(ray: &Ray, t_max: f32) -> BvhRay {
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

/// The obvhs build preset named by the developer switch `PHONGRT_BVH` (`fastest`, `very_fast`,
/// `fast`, `medium`, `slow`, `very_slow`; unset or empty: `medium`), for measuring build quality
/// against traversal speed; an unknown name is a message (the binary checks it at start, exit 2).
pub fn build_params_from_env() -> Result<BvhBuildParams, String> {
    let name = match std::env::var("PHONGRT_BVH") {
        Err(std::env::VarError::NotPresent) => String::new(),
        // Not UTF-8 is no preset's name: refused like any unknown name, not taken as the default.
        Err(std::env::VarError::NotUnicode(v)) => v.to_string_lossy().into_owned(),
        Ok(v) => v,
    };
    Ok(match name.as_str() {
        "" | "medium" => BvhBuildParams::medium_build(),
        "fastest" => BvhBuildParams::fastest_build(),
        "very_fast" => BvhBuildParams::very_fast_build(),
        "fast" => BvhBuildParams::fast_build(),
        "slow" => BvhBuildParams::slow_build(),
        "very_slow" => BvhBuildParams::very_slow_build(),
        other => {
            return Err(format!(
                "PHONGRT_BVH={other}: unknown preset; one of fastest, very_fast, fast, medium, slow, very_slow"
            ));
        }
    })
}

/// [`build_params_from_env`] for the builds (the binary has refused a bad name before any build).
pub(super) fn build_params() -> BvhBuildParams {
    build_params_from_env().unwrap_or_else(|m| panic!("{m}"))
}

/// A built CWBVH and the kernel its queries run on.
pub(super) struct Tree {
    pub(super) bvh: CwBvh,
    pub(super) kernel: Kernel,
}

impl Tree {
    /// Takes a built tree; returns it with its BVH order (slot `i` holds primitive `order[i]`).
    pub(super) fn new(bvh: CwBvh) -> (Tree, Vec<u32>) {
        let order = bvh.primitive_indices.clone();
        let kernel = Kernel::current();
        (Tree { bvh, kernel }, order)
    }

    /// The CWBVH over triangles `tris`. The build runs while the stop flag is polled (see
    /// [`Tree::stoppable`]).
    pub(super) fn triangles(tris: &[[Vec3A; 3]]) -> (Tree, Vec<u32>) {
        let ob: Vec<obvhs::triangle::Triangle> = tris
            .iter()
            .map(|&[v0, v1, v2]| obvhs::triangle::Triangle { v0, v1, v2 })
            .collect();
        let params = build_params();
        Tree::stoppable(move || {
            let mut time = Duration::default();
            obvhs::cwbvh::builder::build_cwbvh_from_tris(&ob, params, &mut time)
        })
    }

    /// The CWBVH over boxes `[min, max]`.
    pub(super) fn boxes(boxes: &[(Vec3A, Vec3A)]) -> (Tree, Vec<u32>) {
        let prims: Vec<BoxPrim> = boxes.iter().map(|&(lo, hi)| BoxPrim(lo, hi)).collect();
        let params = build_params();
        Tree::stoppable(move || {
            let mut time = Duration::default();
            obvhs::cwbvh::builder::build_cwbvh(&prims, params, &mut time)
        })
    }

    /// Runs an obvhs build (which cannot be stopped from outside) on a helper thread while this
    /// thread polls the stop flag ([`crate::util::interrupt`]) every 50 ms. When a signal arrives
    /// first, the build is abandoned (its thread finishes unseen while the command winds up) and the
    /// tree returned is empty, with no primitives: the scene's compilation, which checks the flag
    /// after its build step, then returns the interruption instead of a scene.
    fn stoppable(build: impl FnOnce() -> CwBvh + Send + 'static) -> (Tree, Vec<u32>) {
        match crate::util::interrupt::unless_stopped(build) {
            Some(bvh) => Tree::new(bvh),
            None => {
                let mut time = Duration::default();
                let empty: [BoxPrim; 0] = [];
                Tree::new(obvhs::cwbvh::builder::build_cwbvh(
                    &empty,
                    BvhBuildParams::fastest_build(),
                    &mut time,
                ))
            }
        }
    }

    pub(super) fn set_kernel(&mut self, kernel: Kernel) {
        assert!(kernel.available(), "kernel {} not available", kernel.name());
        self.kernel = kernel;
    }
}

/// An axis-aligned box as obvhs's builder takes it.
struct BoxPrim(Vec3A, Vec3A);

impl obvhs::Boundable for BoxPrim {
    fn aabb(&self) -> obvhs::aabb::Aabb {
        obvhs::aabb::Aabb::new(self.0, self.1)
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
