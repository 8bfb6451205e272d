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
//!
//! Files, bottom-up: `bvh.rs` (obvhs's only `use` site, the builds, the obvhs ray), `lanes.rs` (the
//! lane operations per instruction set and the kernel dispatch), `rays.rs` (packets of rays and
//! their hit records in SoA rows), `cull.rs`, `walk.rs`, `packets.rs`, `triangles.rs`, `boxes.rs`.

mod bvh;
#[macro_use]
mod lanes;
mod boxes;
mod cull;
mod packets;
mod rays;
mod triangles;
mod walk;

pub use crate::util::cpu::Kernel;
pub use boxes::Boxes;
pub use bvh::{DIR_SCALE, INV_DIR_SCALE, build_params_from_env};
pub use packets::{HitRows, PacketScratch, RayBlock};
pub use rays::TriHit;
pub use triangles::Triangles;
