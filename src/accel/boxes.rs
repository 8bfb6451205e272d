//! [`Boxes`]: a BVH over boxes whose primitives the caller tests (the spheres).

use glam::Vec3A;

use super::bvh::{DIR_SCALE, INV_DIR_SCALE, Tree, bvh_ray};
use super::lanes::Portable;
#[cfg(target_arch = "x86_64")]
use super::lanes::{self};
use super::walk;
use crate::geometry::Ray;
use crate::util::cpu::Kernel;

/// A CWBVH over boxes (`[min, max]`), whose primitives the caller tests.
pub struct Boxes {
    pub(super) tree: Tree,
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
