//! The sweep of `phongrt report`: its runs (shading flat / Gouraud / Phong × 1, 4, 16, 64 spp, Phong at
//! 1 spp without shadow rays, and the Phong 256-spp reference), how often a fast run is repeated, and
//! what one run yields. Plain data, shared by the command ([`crate::cmd::report`]) and what it writes
//! ([`crate::cmd::report::outputs`]).

use std::path::PathBuf;
use std::time::Duration;

use crate::cmd::diff;
use crate::material::ShadingMode;
use crate::render::RenderStats;

/// The shading methods of the sweep, in plot and table order.
pub const SHADINGS: [ShadingMode; 3] =
    [ShadingMode::Flat, ShadingMode::Gouraud, ShadingMode::Phong];
/// Samples per pixel of the sweep.
pub const SAMPLES: [u32; 4] = [1, 4, 16, 64];
/// Samples per pixel of the rendered reference (Phong shading, shadows as in the scene).
pub const REFERENCE_SAMPLES: u32 = 256;
/// Runs that render faster than this are repeated (see [`MAX_REPEATS`]) and the fastest time is kept:
/// on a shared machine the minimum of a few renders is far steadier than one.
pub const REPEAT_BELOW: Duration = Duration::from_secs(1);
/// At most this many renders of one run, and no more repeats once they add up to [`REPEAT_BUDGET`].
pub const MAX_REPEATS: u32 = 5;
pub const REPEAT_BUDGET: Duration = Duration::from_secs(1);

/// One configuration of the sweep.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSpec {
    /// Applied to every mesh (analytic spheres and planes are always Phong-shaded).
    pub shading: ShadingMode,
    pub samples: u32,
    /// false: every light's `shadows` is turned off; true: as in the scene.
    pub shadows: bool,
    /// The rendered reference.
    pub reference: bool,
}

impl RunSpec {
    /// The run's name: the CSV's `run` column and the stem of its EXR, e.g. `gouraud-16spp`,
    /// `phong-1spp-noshadows`, `reference-phong-256spp`.
    pub fn name(&self) -> String {
        let mut s = format!("{}-{}spp", shading_name(self.shading), self.samples);
        if !self.shadows {
            s.push_str("-noshadows");
        }
        if self.reference {
            s.insert_str(0, "reference-");
        }
        s
    }
}

/// The lower-case name of a shading method, as in scene files.
pub fn shading_name(m: ShadingMode) -> &'static str {
    match m {
        ShadingMode::Flat => "flat",
        ShadingMode::Gouraud => "gouraud",
        ShadingMode::Phong => "phong",
    }
}

/// The sweep, in order: every shading × samples with shadows as in the scene, then Phong at 1 spp with
/// shadows off. (The rendered reference comes before these; see [`reference_spec`].)
pub fn sweep() -> Vec<RunSpec> {
    let mut v = Vec::new();
    for shading in SHADINGS {
        for samples in SAMPLES {
            v.push(RunSpec {
                shading,
                samples,
                shadows: true,
                reference: false,
            });
        }
    }
    v.push(RunSpec {
        shading: ShadingMode::Phong,
        samples: 1,
        shadows: false,
        reference: false,
    });
    v
}

/// The rendered reference: Phong, [`REFERENCE_SAMPLES`] spp, shadows as in the scene.
pub fn reference_spec() -> RunSpec {
    RunSpec {
        shading: ShadingMode::Phong,
        samples: REFERENCE_SAMPLES,
        shadows: true,
        reference: true,
    }
}

/// One row of the report.
#[derive(Clone, Debug, PartialEq)]
pub struct RunResult {
    pub spec: RunSpec,
    /// The rays of the run, and the fastest render loop of the repeats (see [`REPEAT_BELOW`]).
    pub stats: RenderStats,
    /// How many times the run was rendered.
    pub repeats: u32,
    /// Error against the reference over R, G and B together (`phongrt diff`'s "all" row).
    pub error: diff::ChannelStats,
}

impl RunResult {
    /// Seconds of the fastest render loop.
    pub fn render_s(&self) -> f64 {
        self.stats.render_time.as_secs_f64()
    }

    pub fn rays(&self) -> u64 {
        self.stats.rays()
    }

    pub fn mrays_per_s(&self) -> f64 {
        self.stats.mrays_per_s()
    }
}

/// What the report says about the scene and the setup.
#[derive(Clone, Debug)]
pub struct ReportInfo {
    pub scene: PathBuf,
    pub width: u32,
    pub height: u32,
    pub triangles: usize,
    pub meshes: usize,
    pub lights: usize,
    pub shadow_lights: usize,
    /// The scene file's own samples and default mesh shading (the report overrides both).
    pub scene_samples: u32,
    pub scene_shading: ShadingMode,
    /// Threads the machine offers, and the threads each render used.
    pub machine_threads: usize,
    pub threads: usize,
    /// `None`: rendered (Phong, 256 spp); `Some(path)`: read from this file.
    pub reference_file: Option<PathBuf>,
}
