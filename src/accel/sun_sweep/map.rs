//! The map's sweeps over a row-major height grid: which points lie in shadow, a block of
//! lines at a time, so that a grid of any size needs a few megabytes besides the answer.

use glam::DVec3;

use super::lines::Walk;
use super::sweep::{Cleared, LineSweep};

/// A row-major grid of heights as the sweeps read it: `cols` x `rows` points (row 0 north),
/// `cell_size` metres east and south between them, each height times `scale`.
#[derive(Clone, Copy)]
pub struct HeightGrid<'a> {
    pub cols: usize,
    pub rows: usize,
    pub cell_size: [f64; 2],
    pub heights: &'a [f32],
    pub scale: f64,
}

impl HeightGrid<'_> {
    /// How a sweep walks the grid away from a sun in `sun`; None for a sun overhead.
    pub(super) fn walk(&self, sun: DVec3) -> Option<Walk> {
        Walk::away_from(self.cols, self.rows, self.cell_size, sun)
    }
}

/// Whether each point of `grid` lies more than `graze` metres under the shadow a sun in `sun`
/// casts on it: the sweep's recurrence, run by [`blockwise`], so that besides the answer (a
/// byte a point) it needs a few megabytes whatever the grid's size.
pub fn shadowed(grid: &HeightGrid, sun: DVec3, graze: f64) -> Vec<bool> {
    let Some(walk) = grid.walk(sun) else {
        return vec![false; grid.cols * grid.rows]; // the sun overhead
    };
    let darkness = Darkness {
        sweep: LineSweep::new(&walk, sun.z / sun.x.hypot(sun.y), false),
        answers: vec![Cleared::OPEN; walk.lines.shape().1],
        graze,
    };
    blockwise(&walk, grid.heights, grid.scale, darkness)
}

/// A sweep from one line to the next that answers for every point of a line.
pub(super) trait LineStepper {
    type Answer: Copy + Default + Send + Sync;

    /// Sweeps the next line, whose heights are `z_line` (`first`: the first line visited, the
    /// nearest the sun), writing its points' answers into `out`.
    fn line(&mut self, first: bool, z_line: &[f64], out: &mut [Self::Answer]);
}

/// [`LineSweep`] answering whether a point lies more than `graze` under its shadow.
struct Darkness {
    sweep: LineSweep,
    answers: Vec<Cleared>,
    graze: f64,
}

impl LineStepper for Darkness {
    type Answer = bool;

    fn line(&mut self, first: bool, z_line: &[f64], out: &mut [bool]) {
        self.sweep.line(first, z_line, &mut self.answers);
        for (dark, a) in out.iter_mut().zip(&self.answers) {
            *dark = (a.clearance as f64) < -self.graze;
        }
    }
}

/// Runs `stepper` along `walk` over a row-major grid of `heights` (times `scale`), holding
/// only a block of lines at a time: on a grid of 10^8 points, whole-grid copies in the
/// walk's order took gigabytes of fresh pages and most of the time. Lines that are columns
/// are gathered a block at a time, so that every read and write runs along rows. The answers
/// come back row-major.
pub(super) fn blockwise<S: LineStepper + Send>(
    walk: &Walk,
    heights: &[f32],
    scale: f64,
    mut stepper: S,
) -> Vec<S::Answer> {
    let (cols, rows) = (walk.lines.cols, walk.lines.rows);
    let mut answers = vec![S::Answer::default(); cols * rows];
    const BLOCK: usize = 64;
    let (line_count, n) = walk.lines.shape();
    let blocks = line_count.div_ceil(BLOCK);
    // The lines of the block visited `visited`-th: the first and how many.
    let lines_of = |visited: usize| {
        let b = if walk.backward {
            blocks - 1 - visited
        } else {
            visited
        };
        (b * BLOCK, BLOCK.min(line_count - b * BLOCK))
    };
    let gather = |visited: usize, z_block: &mut [f64]| {
        let (first, count) = lines_of(visited);
        if walk.lines.columns {
            // Eight rows at a time, so that each write fills a cache line of a block's line.
            for r0 in (0..rows).step_by(8) {
                let r1 = (r0 + 8).min(rows);
                for l in 0..count {
                    for r in r0..r1 {
                        z_block[l * n + r] = heights[r * cols + first + l] as f64 * scale;
                    }
                }
            }
        } else {
            let block = &heights[first * cols..(first + count) * cols];
            for (to, z) in z_block.iter_mut().zip(block) {
                *to = *z as f64 * scale;
            }
        }
    };
    let scatter = |visited: usize, block: &[S::Answer], answers: &mut [S::Answer]| {
        let (first, count) = lines_of(visited);
        if walk.lines.columns {
            for (r, row) in answers.chunks_exact_mut(cols).enumerate() {
                for (l, a) in row[first..first + count].iter_mut().enumerate() {
                    *a = block[l * n + r];
                }
            }
        } else {
            answers[first * cols..(first + count) * cols].copy_from_slice(&block[..count * n]);
        }
    };
    let mut sweep_block = |visited: usize, z_block: &[f64], out: &mut [S::Answer]| {
        let (_, count) = lines_of(visited);
        for k in 0..count {
            let l = if walk.backward { count - 1 - k } else { k };
            let span = l * n..(l + 1) * n;
            stepper.line(
                visited == 0 && k == 0,
                &z_block[span.clone()],
                &mut out[span],
            );
        }
    };
    // The sweep along its lines is sequential; the blocks' gathering and scattering run
    // beside it, the next block gathered and the last one scattered while this one is swept.
    let mut z_blocks = [vec![0.0f64; BLOCK * n], vec![0.0f64; BLOCK * n]];
    let mut out_blocks = [
        vec![S::Answer::default(); BLOCK * n],
        vec![S::Answer::default(); BLOCK * n],
    ];
    gather(0, &mut z_blocks[0]);
    for visited in 0..blocks {
        let [z_even, z_odd] = &mut z_blocks;
        let [o_even, o_odd] = &mut out_blocks;
        let (z_now, z_next, o_now, o_last) = if visited % 2 == 0 {
            (z_even, z_odd, o_even, o_odd)
        } else {
            (z_odd, z_even, o_odd, o_even)
        };
        rayon::join(
            || sweep_block(visited, z_now, o_now),
            || {
                if visited > 0 {
                    scatter(visited - 1, o_last, &mut answers);
                }
                if visited + 1 < blocks {
                    gather(visited + 1, z_next);
                }
            },
        );
    }
    scatter(blocks - 1, &out_blocks[(blocks - 1) % 2], &mut answers);
    answers
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::sun_sweep::sweep::clearance;

    #[test]
    fn the_blockwise_sweep_decides_as_the_whole_grid_sweep() {
        // Several blocks of lines each way, a last block part full, on unequal cells; suns
        // walking rows and columns forward and backward, and on the diagonal where the two
        // axes tie (37.57 degrees); heights scaled up, mirrored and flattened.
        let (cols, rows) = (150, 139);
        let mut state = 0x9e3779b9u32;
        let heights: Vec<f32> = (0..cols * rows)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state % 5000) as f32 / 10.0
            })
            .collect();
        let cell = [10.0, 13.0];
        for azimuth in [0.0, 37.57, 80.0, 135.0, 190.0, 260.0, 315.0] {
            for (altitude, scale) in [(5.0, 1.5), (30.0, 1.5), (20.0, -1.0), (20.0, 0.0)] {
                let sun = crate::scene::angles::direction(azimuth, altitude);
                let whole: Vec<bool> =
                    clearance(cols, rows, cell, |i| heights[i] as f64 * scale, sun)
                        .iter()
                        .map(|c| (*c as f64) < -1e-3)
                        .collect();
                let grid = HeightGrid {
                    cols,
                    rows,
                    cell_size: cell,
                    heights: &heights,
                    scale,
                };
                let blockwise = shadowed(&grid, sun, 1e-3);
                assert_eq!(blockwise, whole, "sun {azimuth}/{altitude}, scale {scale}");
                assert_eq!(blockwise.iter().any(|d| *d), scale != 0.0);
                assert!(!blockwise.iter().all(|d| *d));
            }
        }
    }
}
