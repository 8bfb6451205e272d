//! Where a pixel's samples lie: a stratified grid, one jittered sample per cell
//! ([`SampleGrid::position`], and [`SampleGrid::positions`] for the lanes).

use super::lanes::LANES;

/// Samples of a tile in lanes: pixel (x, y), sample index s and its cell (cx, cy) in the grid.
#[derive(Clone, Copy, Default)]
pub(super) struct SampleLanes {
    pub(super) x: [u32; LANES],
    pub(super) y: [u32; LANES],
    pub(super) s: [u32; LANES],
    pub(super) cx: [u32; LANES],
    pub(super) cy: [u32; LANES],
}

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
        let jitter = |j: usize| {
            let hsh = hash3(lanes.x[j], lanes.y[j], lanes.s[j]);
            let jx = ((hsh >> 40) as u32) as f32 * (1.0 / 16_777_216.0);
            let jy = (((hsh >> 16) & 0xff_ffff) as u32) as f32 * (1.0 / 16_777_216.0);
            (lanes.cx[j] as f32 + jx, lanes.cy[j] as f32 + jy)
        };
        if self.cols.is_power_of_two() && self.rows.is_power_of_two() {
            // Dividing by a power of two and multiplying by its (exact) reciprocal round the
            // same real number: the same bits, without the divider.
            let (rcp_cols, rcp_rows) = (1.0 / cols, 1.0 / rows);
            for j in 0..LANES {
                let (ux, uy) = jitter(j);
                fx[j] = lanes.x[j] as f32 + ux * rcp_cols;
                fy[j] = lanes.y[j] as f32 + uy * rcp_rows;
            }
        } else {
            for j in 0..LANES {
                let (ux, uy) = jitter(j);
                fx[j] = lanes.x[j] as f32 + ux / cols;
                fy[j] = lanes.y[j] as f32 + uy / rows;
            }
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

#[cfg(test)]
mod tests {
    use super::super::lanes::LANES;
    use super::SampleGrid;
    use super::SampleLanes;

    /// The lanes give [`SampleGrid::position`]'s bits in every lane, for grids with power-of-two
    /// sides (multiplied by the reciprocal) and others (divided), over a spread of pixels.
    #[test]
    fn positions_match_position() {
        for n in 1..=40u32 {
            let grid = SampleGrid::new(n);
            for round in 0..64u32 {
                let mut lanes = SampleLanes::default();
                for j in 0..LANES {
                    let k = round * LANES as u32 + j as u32;
                    let s = k.wrapping_mul(2_654_435_761) % n;
                    lanes.x[j] = k.wrapping_mul(40_503) % 8192;
                    lanes.y[j] = k.wrapping_mul(9_973) % 4096;
                    lanes.s[j] = s;
                    lanes.cx[j] = s % grid.cols;
                    lanes.cy[j] = s / grid.cols;
                }
                let (mut fx, mut fy) = ([0.0f32; LANES], [0.0f32; LANES]);
                grid.positions(&lanes, &mut fx, &mut fy);
                for j in 0..LANES {
                    let (px, py) = grid.position(lanes.x[j], lanes.y[j], lanes.s[j]);
                    assert_eq!(
                        (fx[j].to_bits(), fy[j].to_bits()),
                        (px.to_bits(), py.to_bits()),
                        "n = {n}, lane {j}"
                    );
                }
            }
        }
    }
}
