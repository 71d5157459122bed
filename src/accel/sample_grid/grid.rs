//! The surface itself: the grid of samples a [`SampleGrid`] holds, its heights on the two
//! triangles of each cell, and the corners of the blocks of cells its rays' walks visit.

use glam::DVec3;

use crate::accel::max_mipmap::{Block, MaxMipmap};
use crate::dem::Dem;

/// The triangle surface through the DEM's samples, heights exaggerated, with the maximum
/// mipmap its rays walk (its own, or one kept by the caller).
pub struct SampleGrid<'a> {
    pub(super) width: usize,
    pub(super) height: usize,
    pub(super) heights: &'a [f32],
    pub(super) exaggeration: f64,
    pub(super) pyramid: MaxMipmap,
    pub(super) cell_size: [f64; 2],
}

/// The parameter past which a track at `p`, moving `rate` a unit of it, has left [0, hi]
/// for good (infinite where it does not move).
pub(super) fn beyond(p: f64, rate: f64, hi: f64) -> f64 {
    if rate > 0.0 {
        (hi - p) / rate
    } else if rate < 0.0 {
        -p / rate
    } else {
        f64::INFINITY
    }
}

/// The corners of the cells a block is cut into, each read once: its sample columns and
/// rows (every `step`-th, the last cell cut short at the block's edge: a block is at most
/// 2 x 2 cells, so two or three lines each way) and the local-frame points over them.
pub(super) struct BlockCorners {
    cols: [usize; 3],
    rows: [usize; 3],
    lines: (usize, usize),
    /// `points[r][c]` over column `cols[c]` and row `rows[r]`.
    points: [[DVec3; 3]; 3],
}

impl BlockCorners {
    /// The highest of the corners.
    pub(super) fn highest(&self) -> f64 {
        self.points[..self.lines.1]
            .iter()
            .flat_map(|row| &row[..self.lines.0])
            .fold(f64::NEG_INFINITY, |m, p| m.max(p.z))
    }

    /// Each cell, rows outer: its first and last columns and rows, and its corners
    /// (first column and row, then counter-clockwise seen with v down: a, b, c, d).
    pub(super) fn cells(
        &self,
    ) -> impl Iterator<Item = ((usize, usize), (usize, usize), [DVec3; 4])> + '_ {
        (0..self.lines.1 - 1).flat_map(move |r| {
            (0..self.lines.0 - 1).map(move |c| {
                let p = &self.points;
                (
                    (self.cols[c], self.cols[c + 1]),
                    (self.rows[r], self.rows[r + 1]),
                    [p[r][c], p[r][c + 1], p[r + 1][c + 1], p[r + 1][c]],
                )
            })
        })
    }
}

/// A block's sample columns and rows (see [`block_lines`]): the lines and how many, each way.
pub(super) type CornerLines = (([usize; 3], usize), ([usize; 3], usize));

/// The sample columns and rows at the corners of the cells of the block of samples `cols`
/// x `rows` cut every `step`-th.
pub(super) fn corner_lines(cols: (usize, usize), rows: (usize, usize), step: usize) -> CornerLines {
    (block_lines(cols, step), block_lines(rows, step))
}

/// The sample lines across `(lo, hi)` every `step`-th, the last cut short, and how many:
/// a block spans at most two steps.
fn block_lines((lo, hi): (usize, usize), step: usize) -> ([usize; 3], usize) {
    let mid = lo + step;
    if mid < hi {
        ([lo, mid, hi], 3)
    } else {
        ([lo, hi, hi], 2)
    }
}

/// The cell of a `width` x `height` grid (at least 2 x 2) under sample position (u, v),
/// as its first and last columns and rows, and (u, v) clamped into the grid.
pub(super) fn cell_under(width: usize, height: usize, u: f64, v: f64) -> CellAt {
    let u = u.clamp(0.0, (width - 1) as f64);
    let v = v.clamp(0.0, (height - 1) as f64);
    let (i, j) = (
        (u.floor() as usize).min(width - 2),
        (v.floor() as usize).min(height - 2),
    );
    ((i, i + 1), (j, j + 1), u, v)
}

pub(super) type CellAt = ((usize, usize), (usize, usize), f64, f64);

/// The height at (u, v) of the two triangles between samples `cols` x `rows` whose heights
/// `at` gives, split along the diagonal from (cols.0, rows.0) to (cols.1, rows.1).
pub(super) fn cell_height(
    at: impl Fn(usize, usize) -> f64,
    cols: (usize, usize),
    rows: (usize, usize),
    u: f64,
    v: f64,
) -> f64 {
    let span = |(lo, hi): (usize, usize), x: f64| {
        ((x - lo as f64) / (hi - lo).max(1) as f64).clamp(0.0, 1.0)
    };
    let (fu, fv) = (span(cols, u), span(rows, v));
    let a = at(cols.0, rows.0);
    let c = at(cols.1, rows.1);
    if fv >= fu {
        // Triangle (a, d, c): below the diagonal in v-down coordinates.
        let d = at(cols.0, rows.1);
        a + fv * (d - a) + fu * (c - d)
    } else {
        let b = at(cols.1, rows.0);
        a + fu * (b - a) + fv * (c - b)
    }
}

impl<'a> SampleGrid<'a> {
    pub fn new(dem: &'a Dem, exaggeration: f64) -> SampleGrid<'a> {
        SampleGrid::over(
            dem,
            MaxMipmap::build(dem.width, dem.height, &dem.heights, exaggeration),
        )
    }

    /// The surface of `dem` at `exaggeration`, walked through `pyramid`, which must have been
    /// built from `dem`'s heights for the exaggeration's sign (a pyramid kept between frames).
    pub fn with_pyramid(dem: &'a Dem, pyramid: &MaxMipmap, exaggeration: f64) -> SampleGrid<'a> {
        assert_eq!(
            pyramid.size(),
            [dem.width, dem.height],
            "the pyramid is not this DEM's"
        );
        let pyramid = pyramid
            .at_exaggeration(exaggeration)
            .expect("the pyramid is built for the exaggeration's sign");
        SampleGrid::over(dem, pyramid)
    }

    /// The surface of `dem` at the exaggeration `pyramid` is read at.
    fn over(dem: &'a Dem, pyramid: MaxMipmap) -> SampleGrid<'a> {
        SampleGrid {
            width: dem.width,
            height: dem.height,
            heights: &dem.heights,
            // Kept beside the pyramid: every height read scales by it.
            exaggeration: pyramid.exaggeration(),
            pyramid,
            cell_size: dem.cell_size,
        }
    }

    /// Metres between samples, east and north.
    pub fn cell_size(&self) -> [f64; 2] {
        self.cell_size
    }

    /// Cells across and down.
    pub fn cells(&self) -> [usize; 2] {
        [self.width.saturating_sub(1), self.height.saturating_sub(1)]
    }

    /// The factor the heights are scaled by.
    pub fn exaggeration(&self) -> f64 {
        self.exaggeration
    }

    /// Sample coordinates (u east, v south) of a point of the scene's local frame, whose
    /// origin is the grid's centre (as the mesh's).
    pub fn sample_position(&self, p: DVec3) -> (f64, f64) {
        let (half_u, half_v) = self.half();
        (
            p.x / self.cell_size[0] + half_u,
            half_v - p.y / self.cell_size[1],
        )
    }

    /// The local-frame point of sample (c, r) on the surface.
    pub(super) fn corner(&self, c: usize, r: usize) -> DVec3 {
        let (half_u, half_v) = self.half();
        DVec3::new(
            (c as f64 - half_u) * self.cell_size[0],
            (half_v - r as f64) * self.cell_size[1],
            self.at(c, r),
        )
    }

    fn half(&self) -> (f64, f64) {
        (
            (self.width.max(1) - 1) as f64 / 2.0,
            (self.height.max(1) - 1) as f64 / 2.0,
        )
    }

    /// Asks for the samples at a block's corners to be brought into the cache.
    pub(super) fn prefetch_corners(&self, ((cols, n_cols), (rows, n_rows)): CornerLines) {
        for &r in &rows[..n_rows] {
            for &c in &cols[..n_cols] {
                crate::support::prefetch::line_of(&self.heights[r * self.width + c]);
            }
        }
    }

    /// The corners of the cells `block` is cut into.
    pub(super) fn block_corners(&self, block: &Block) -> BlockCorners {
        let ((cols, n_cols), (rows, n_rows)) = corner_lines(block.cols, block.rows, block.step);
        let mut points = [[DVec3::ZERO; 3]; 3];
        for (row, &r) in points.iter_mut().zip(&rows).take(n_rows) {
            for (point, &c) in row.iter_mut().zip(&cols).take(n_cols) {
                *point = self.corner(c, r);
            }
        }
        BlockCorners {
            cols,
            rows,
            lines: (n_cols, n_rows),
            points,
        }
    }

    /// The height at sample position (u, v) of the cells `block` is cut into.
    pub(super) fn block_height(&self, block: &Block, u: f64, v: f64) -> f64 {
        let within = |x: f64, (lo, hi): (usize, usize)| {
            let last = ((hi - lo).div_ceil(block.step).max(1) - 1) as f64;
            let k = ((x - lo as f64) / block.step as f64)
                .floor()
                .clamp(0.0, last);
            let first = lo + k as usize * block.step;
            (first, (first + block.step).min(hi))
        };
        let (cols, rows) = (within(u, block.cols), within(v, block.rows));
        cell_height(|c, r| self.at(c, r), cols, rows, u, v)
    }

    #[inline]
    pub(super) fn at(&self, c: usize, r: usize) -> f64 {
        self.heights[r * self.width + c] as f64 * self.exaggeration
    }

    /// The surface's height at sample coordinates (u, v), clamped into the grid.
    pub fn height(&self, u: f64, v: f64) -> f64 {
        let (cols, rows, u, v) = cell_under(self.width, self.height, u, v);
        cell_height(|c, r| self.at(c, r), cols, rows, u, v)
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    #[test]
    fn a_block_is_cut_every_step_and_its_last_cell_short() {
        assert_eq!(block_lines((0, 8), 4), ([0, 4, 8], 3));
        assert_eq!(block_lines((8, 14), 4), ([8, 12, 14], 3));
        assert_eq!(block_lines((8, 10), 4), ([8, 10, 10], 2));
        assert_eq!(block_lines((6, 8), 1), ([6, 7, 8], 3));
        assert_eq!(block_lines((6, 7), 1), ([6, 7, 7], 2));
    }

    /// A wall one cell thick across the middle of a flat grid, `high` metres tall.
    pub(crate) fn wall(w: usize, h: usize, high: f32) -> Dem {
        let heights = (0..w * h)
            .map(|i| if i % w == w / 2 { high } else { 0.0 })
            .collect();
        Dem::from_heights(w, h, heights, [10.0, 10.0])
    }

    #[test]
    fn the_surface_passes_through_the_samples_and_splits_cells_on_the_diagonal() {
        let dem = Dem::from_heights(2, 2, vec![0.0, 10.0, 20.0, 40.0], [1.0, 1.0]);
        let tin = SampleGrid::new(&dem, 1.0);
        assert_eq!((tin.height(0.0, 0.0), tin.height(1.0, 1.0)), (0.0, 40.0));
        // On the diagonal: the mean of its ends, not of all four corners.
        assert_eq!(tin.height(0.5, 0.5), 20.0);
        assert_eq!(tin.height(0.75, 0.25), 0.75 * 10.0 + 0.25 * 30.0);
    }
}
