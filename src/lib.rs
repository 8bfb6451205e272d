//! phongrt: an offline ray tracer for OpenGL-style Phong local illumination with cast and self
//! shadows, writing HDR EXR. See README.md and docs/ (docs/scene-format.md, docs/architecture.md).
//!
//! Data flows one way: scene file → description ([`scene_file`]) → compiled scene with BVHs
//! ([`scene`]) → render loop ([`render`]) → lighting equation ([`shading`], [`lights`]) → film
//! ([`film`]) → EXR/PNG, with the command line ([`cli`]) on top.

// `!(x > 0.0)` is how this crate says "not positive, or NaN": deliberate, not a style slip.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod accel;
pub mod aov;
pub mod batch;
pub mod camera;
pub mod cli;
pub mod diagnostics;
pub mod diff;
pub mod error;
pub mod explain;
pub mod figure;
pub mod film;
pub mod fog;
pub mod geometry;
pub mod integrator;
pub mod interrupt;
pub mod joblist;
pub mod lights;
pub mod limits;
pub mod lint;
pub mod material;
pub mod mesh;
pub mod outputs;
pub mod overrides;
pub mod parallel;
pub mod plot;
mod primary;
mod primitives;
pub mod render;
pub mod report;
pub mod report_outputs;
pub mod report_sweep;
pub mod scene;
mod scene_compile;
pub mod scene_file;
pub mod shading;
pub mod shadows;
pub mod sheet;
pub mod summary;
pub mod summary_join;
pub mod tiles;
pub mod ui;
pub mod variants;
pub mod vertex_shading;
pub mod worklist;
