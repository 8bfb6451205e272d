//! The primary rays in lanes: each batch of [`LANES`] samples' film positions and
//! directions (`SampleGrid::position` and `Camera::perspective_dirs`, the same operations as one
//! sample at a time), appended to rows, compiled for the baseline, AVX2 and AVX-512 ([`Wide`]).

use super::lanes::{LANES, Lanes3, Wide, wide_fn};
use super::sampling::{SampleGrid, SampleLanes};
use crate::scene::Scene;

impl Wide {
    wide_fn!(
        /// [`primary_rays`] compiled for this instruction set.
        primary_rays => primary_rays(
            scene: &Scene,
            grid: &SampleGrid,
            pixels: &[(u32, u32)],
            dirs: &mut [Vec<f32>; 3],
        )
    );
}

/// The primary directions of the samples in `lanes`: [`SampleGrid::position`] in lanes, then
/// `Camera::perspective_dirs`.
#[inline(always)]
pub(super) fn primary_dirs(
    scene: &Scene,
    grid: &SampleGrid,
    lanes: &SampleLanes,
    dir: &mut Lanes3,
) {
    let (mut fx, mut fy) = ([0.0f32; LANES], [0.0f32; LANES]);
    grid.positions(lanes, &mut fx, &mut fy);
    scene.camera.perspective_dirs(&fx, &fy, dir)
}

/// The directions of the primary rays of every sample of `pixels`, pixel by pixel and in sample
/// order, appended to the rows `dirs`, where they all leave the eye
/// (`Scene::primary_rays_from_eye`): `Scene::primary_ray` of [`SampleGrid::position`], in lanes of
/// [`LANES`] samples ([`primary_dirs`]).
#[inline(always)]
pub(super) fn primary_rays(
    scene: &Scene,
    grid: &SampleGrid,
    pixels: &[(u32, u32)],
    dirs: &mut [Vec<f32>; 3],
) {
    // The first `m` lanes' rays. A function, not a closure, so that it is inlined into (and
    // compiled for the instruction set of) each caller.
    #[inline(always)]
    fn flush(
        scene: &Scene,
        grid: &SampleGrid,
        m: usize,
        lanes: &SampleLanes,
        dirs: &mut [Vec<f32>; 3],
    ) {
        let mut dir: Lanes3 = [[0.0; LANES]; 3];
        primary_dirs(scene, grid, lanes, &mut dir);
        for (row, lane) in dirs.iter_mut().zip(&dir) {
            row.extend_from_slice(&lane[..m]);
        }
    }
    let mut lanes = SampleLanes::default();
    let n = grid.n as usize;
    if LANES.is_multiple_of(n) {
        // Whole pixels in every batch: each lane's sample and cell are the same from batch to
        // batch, and only the pixels are filled in.
        let mut cell = (0, 0);
        for j in 0..LANES {
            if j % n == 0 {
                cell = (0, 0);
            }
            lanes.s[j] = (j % n) as u32;
            [lanes.cx[j], lanes.cy[j]] = [cell.0, cell.1];
            cell.0 += 1;
            if cell.0 == grid.cols {
                cell = (0, cell.1 + 1);
            }
        }
        for chunk in pixels.chunks(LANES / n) {
            for (q, &(x, y)) in chunk.iter().enumerate() {
                lanes.x[q * n..(q + 1) * n].fill(x);
                lanes.y[q * n..(q + 1) * n].fill(y);
            }
            flush(scene, grid, chunk.len() * n, &lanes, dirs);
        }
        return;
    }
    let mut m = 0;
    for &(x, y) in pixels {
        // Sample s's cell, counted instead of divided.
        let (mut cx, mut cy) = (0, 0);
        for s in 0..grid.n {
            lanes.x[m] = x;
            lanes.y[m] = y;
            lanes.s[m] = s;
            lanes.cx[m] = cx;
            lanes.cy[m] = cy;
            cx += 1;
            if cx == grid.cols {
                (cx, cy) = (0, cy + 1);
            }
            m += 1;
            if m == LANES {
                flush(scene, grid, m, &lanes, dirs);
                m = 0;
            }
        }
    }
    if m > 0 {
        flush(scene, grid, m, &lanes, dirs);
    }
}
