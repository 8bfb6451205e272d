//! What `phongrt compare` is asked to do.

use serde::Serialize;
use std::path::PathBuf;

use super::inputs::TestSpec;
use super::metrics::Check;
use crate::description::Overrides;

/// How silhouette pixels (where the reference's object index changes) are treated.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Silhouettes {
    /// Compared like every other pixel.
    Include,
    /// Left out of every figure.
    Exclude,
    /// Left out of the main figures and measured on their own.
    Apart,
}

/// What `phongrt compare` was asked to do.
#[derive(Clone, Debug)]
pub struct CompareOptions {
    pub reference: PathBuf,
    pub overrides: Overrides,
    pub threads: Option<usize>,
    pub test: TestSpec,
    pub mask: Option<PathBuf>,
    pub silhouettes: Silhouettes,
    /// Per-pixel tolerance on the largest channel |test − reference|.
    pub tolerance: f64,
    pub fail: Vec<Check>,
    pub warn: Vec<Check>,
    pub ppd: f32,
    pub json: bool,
    /// EXR of the per-pixel layers.
    pub output: Option<PathBuf>,
    /// The colour-coded breakdown PNG.
    pub png: Option<PathBuf>,
}
