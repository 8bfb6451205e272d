//! Where a pixel's samples lie: a stratified grid, one jittered sample per cell
//! ([`SampleGrid::position`], and [`SampleGrid::positions`] for the lean path's lanes).

use super::lanes::{LANES, SampleLanes};

/// Stratified sample positions within a pixel.
#[derive(Clone, Copy, Debug)]
pub struct SampleGrid {
    pub n: u32,
    pub(super) rows: u32,
    pub(super) cols: u32,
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
    pub(super) fn positions(
        &self,
        lanes: &SampleLanes,
        fx: &mut [f32; LANES],
        fy: &mut [f32; LANES],
    ) {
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
pub(super) fn hash3(x: u32, y: u32, s: u32) -> u64 {
    let mut z = ((x as u64) << 32 | y as u64) ^ (s as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}
