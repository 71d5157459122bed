//! The order a sweep walks a grid in: lines across the axis nearer the sun's azimuth, each
//! line's points contiguous, visited away from the sun.

use glam::DVec3;
use rayon::prelude::*;

use crate::pipeline::mesh::Mesh;

/// The order the sweep keeps a grid in: lines across the walk, each contiguous.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Lines {
    pub(super) cols: usize,
    pub(super) rows: usize,
    /// Lines are columns (the walk runs east or west), else rows.
    pub(super) columns: bool,
}

impl Lines {
    /// Lines, and points along a line.
    pub(super) fn shape(&self) -> (usize, usize) {
        if self.columns {
            (self.cols, self.rows)
        } else {
            (self.rows, self.cols)
        }
    }

    /// Where grid point (column i, row j) is kept.
    #[inline]
    pub(super) fn index(&self, i: usize, j: usize) -> usize {
        if self.columns {
            i * self.rows + j
        } else {
            j * self.cols + i
        }
    }

    /// Where the answer of grid cell (i, j) is kept: cells between two lines in a line of
    /// their own, as the points are.
    #[inline]
    pub(super) fn cell_index(&self, i: usize, j: usize) -> usize {
        if self.columns {
            i * (self.rows - 1) + j
        } else {
            j * (self.cols - 1) + i
        }
    }

    /// Grid values (row-major) in line order, or back when `back`: for lines that are
    /// columns, a transpose by tiles that stay in the cache, blocks of lines in parallel.
    pub(super) fn reorder<T: Copy + Default + Send>(
        &self,
        n: usize,
        value: impl Fn(usize) -> T + Sync,
        back: bool,
    ) -> Vec<T> {
        if !self.columns {
            return (0..n).into_par_iter().map(&value).collect();
        }
        const TILE: usize = 64;
        // The answer's lines (outer) of `inner` values each, read across from the other order.
        let (outer, inner) = if back {
            (self.rows, self.cols)
        } else {
            (self.cols, self.rows)
        };
        let mut out = vec![T::default(); n];
        out.par_chunks_mut(TILE * inner)
            .enumerate()
            .for_each(|(block, lines)| {
                let o0 = block * TILE;
                for k0 in (0..inner).step_by(TILE) {
                    for o in o0..(o0 + TILE).min(outer) {
                        for k in k0..(k0 + TILE).min(inner) {
                            lines[(o - o0) * inner + k] = value(k * outer + o);
                        }
                    }
                }
            });
        out
    }
}

/// How the sweep walks toward the sun, in grid steps.
#[derive(Clone, Copy, Debug)]
pub(super) struct Walk {
    pub(super) lines: Lines,
    /// Lines are visited from the last to the first (the sun lies toward higher indices).
    pub(super) backward: bool,
    /// The shift along a line per line toward the sun, in points (at most one).
    pub(super) offset: f64,
    /// The ground one line's step covers, in metres.
    pub(super) step: f64,
}

impl Walk {
    /// The walk away from a sun in `sun` over a `cols` x `rows` grid, or None when the sun
    /// is overhead or the grid is empty.
    pub(super) fn away_from(
        cols: usize,
        rows: usize,
        cell_size: [f64; 2],
        sun: DVec3,
    ) -> Option<Walk> {
        let ground = sun.x.hypot(sun.y);
        if ground <= 1e-12 || cols == 0 || rows == 0 || cell_size.iter().any(|c| *c <= 0.0) {
            return None; // the sun overhead casts no shadow
        }
        // Grid steps per metre of ground toward the sun; rows run south.
        let (du, dv) = (
            sun.x / ground / cell_size[0],
            -sun.y / ground / cell_size[1],
        );
        let columns = du.abs() >= dv.abs();
        let (d_major, d_minor) = if columns { (du, dv) } else { (dv, du) };
        Some(Walk {
            lines: Lines {
                cols,
                rows,
                columns,
            },
            backward: d_major > 0.0,
            offset: d_minor / d_major.abs(),
            step: 1.0 / d_major.abs(),
        })
    }
}

/// Whether a sweep's lines are the grid's columns (a sun more east or west than north or
/// south, in cells) or its rows: what a [`super::SweepGrid`] is made for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LineOrder {
    pub columns: bool,
}

impl LineOrder {
    /// The order a sweep under `sun` walks `mesh` in (rows for a sun overhead, which is not
    /// swept).
    pub fn of(mesh: &Mesh, sun: DVec3) -> LineOrder {
        LineOrder {
            columns: Walk::away_from(mesh.cols, mesh.rows, mesh.spacing, sun)
                .is_some_and(|w| w.lines.columns),
        }
    }
}
