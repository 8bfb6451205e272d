//! phongrt: an offline ray tracer for OpenGL-style Phong local illumination with cast and self
//! shadows, writing HDR EXR. See README.md and docs/ (docs/scene-format.md, docs/architecture.md).
//!
//! The modules, bottom-up (each imports only modules listed before it; tests/architecture.rs checks
//! it): utilities ([`util`]), ray geometry ([`geometry`]), the scene as written ([`description`]),
//! the lecture's concepts ([`camera`], [`lights`], [`material`], [`fog`], [`shading`],
//! [`shadows`], [`aov`]), ray acceleration ([`accel`]), the compiled scene ([`scene`]), the
//! per-pixel path ([`integrator`]), the film ([`film`]), the render loop ([`render`]) and the
//! commands ([`cmd`]).

// `!(x > 0.0)` is how this crate says "not positive, or NaN": deliberate, not a style slip.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod error;
pub mod util;

pub mod geometry;

pub mod description;

pub mod aov;
pub mod camera;
pub mod fog;
pub mod lights;
pub mod material;
pub mod shading;
pub mod shadows;

pub mod accel;
pub mod integrator;
pub mod scene;

pub mod film;
pub mod render;

pub mod cmd;
