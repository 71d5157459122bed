//! The 3-D view's sweeps over the mesh: each vertex's clearance under a sun (under a disc,
//! along its lowest and highest rays), the marks that settle whole cells, and the readings
//! the shadow stage interpolates or hands to an exact ray.

use std::sync::atomic::AtomicU32;

use glam::DVec3;

use super::lines::{LineOrder, Lines, Walk};
use super::sweep::{CLEAR, DARK, Marks, Swept, sweep};
use crate::pipeline::mesh::Mesh;

/// The highest altitude a disc's top ray is swept at, and looked at by exact decisions:
/// short of the zenith, where the walk would have no direction and a ray's slope no bound.
pub(crate) const HIGHEST_SWEPT_ALTITUDE: f64 = 89.9 * std::f64::consts::PI / 180.0;

impl crate::stage::Bytes for SunSweep {
    fn bytes(&self) -> usize {
        let swept =
            |s: &Swept| crate::stage::bytes_of(&s.points) + crate::stage::bytes_of(&s.cells);
        swept(&self.low)
            + self.high.as_ref().map_or(0, swept)
            + crate::stage::bytes_of(&self.margins)
    }
}

impl crate::stage::Bytes for SweepGrid {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.heights)
    }
}

/// The clearance of a mesh's vertices under a sun, and what it takes to read it anywhere.
pub struct SunSweep {
    pub(super) cols: usize,
    pub(super) rows: usize,
    /// Where each vertex's answers are kept (None: the sun overhead, nothing swept).
    pub(super) lines: Option<Lines>,
    /// The clearance under a point sun; under a disc, along its lowest ray, with the reaches.
    pub(super) low: Swept,
    /// Under a disc, the clearances and reaches along its highest ray.
    pub(super) high: Option<Swept>,
    /// The sun's altitude and the slopes of the rays swept (lowest, highest), for a disc.
    pub(super) altitude: f64,
    pub(super) slopes: (f64, f64),
    /// How far a sun ray climbs across one mesh spacing (the larger one).
    pub(super) climb_per_spacing: f64,
    /// Under a disc, each vertex's margin estimate once asked for, as f32 bits (see
    /// [`SunSweep::margin_estimates`]).
    pub(super) margins: Vec<AtomicU32>,
}

/// The share of a cell's climb that a clearance must exceed to be trusted.
const TOLERANCE_SHARE: f64 = 0.05;

/// See [`SunSweep::tolerance`].
fn tolerance(climb_per_spacing: f64, z: f64) -> f64 {
    TOLERANCE_SHARE * climb_per_spacing + 1e-3 + z.abs() * 1e-6
}

/// What a sweep can say of a point, or of every point in a cell: clear of the shadow (under
/// a disc, along its lowest ray), under it (along the highest ray), or neither.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Certainty {
    Lit,
    Shadowed,
    #[default]
    Unsure,
}

/// Where a point falls in the grid: its cell's corner (i, j) and the fractions across it.
#[derive(Clone, Copy, Debug)]
pub struct CellPosition {
    pub i: usize,
    pub j: usize,
    pub fu: f64,
    pub fv: f64,
}

impl CellPosition {
    /// Values at the cell's corners ((i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1))
    /// interpolated bilinearly at the position.
    pub fn across(&self, v: [f64; 4]) -> f64 {
        let (fu, fv) = (self.fu, self.fv);
        (v[0] * (1.0 - fu) + v[1] * fu) * (1.0 - fv) + (v[2] * (1.0 - fu) + v[3] * fu) * fv
    }
}

/// A mesh's heights in the order a sweep walks them, each line contiguous: they depend on
/// the mesh and the [`LineOrder`] alone, so a sun that moves without changing the order
/// reuses them rather than transposing the grid again.
pub struct SweepGrid {
    lines: Lines,
    /// As the mesh holds them: f32, read as f64.
    heights: Vec<f32>,
}

impl SweepGrid {
    pub fn of_mesh(mesh: &Mesh, order: LineOrder) -> SweepGrid {
        let lines = Lines {
            cols: mesh.cols,
            rows: mesh.rows,
            columns: order.columns,
        };
        let heights = lines.reorder(mesh.cols * mesh.rows, |i| mesh.positions[i].z, false);
        SweepGrid { lines, heights }
    }
}

impl SunSweep {
    /// The clearances under a sun of no size.
    pub fn of_mesh(mesh: &Mesh, sun: DVec3) -> SunSweep {
        let grid = SweepGrid::of_mesh(mesh, LineOrder::of(mesh, sun));
        SunSweep::sweep_mesh(mesh, &grid, sun, 0.0, None)
    }

    /// The clearances under a sun in `sun` of angular radius `radius` (radians): for a disc,
    /// the clearances and reaches along its lowest and highest rays, which its penumbrae need.
    /// `grid` holds the mesh's heights in the sweep's order (made afresh if it is another
    /// order's); `old`'s buffers are written into when given, as a sun moves.
    pub fn sweep_mesh(
        mesh: &Mesh,
        grid: &SweepGrid,
        sun: DVec3,
        radius: f64,
        old: Option<SunSweep>,
    ) -> SunSweep {
        let (old_low, old_high, old_margins) = old.map_or((None, None, Vec::new()), |o| {
            (Some(o.low), o.high, o.margins)
        });
        let (cols, rows) = (mesh.cols, mesh.rows);
        let ground = sun.x.hypot(sun.y);
        let altitude = sun.z.atan2(ground);
        let slopes = (
            (altitude - radius).tan(),
            (altitude + radius).min(HIGHEST_SWEPT_ALTITUDE).tan(),
        );
        let walk = Walk::away_from(cols, rows, mesh.spacing, sun);
        let climb_per_spacing = if ground > 1e-12 {
            sun.z / ground * mesh.spacing[0].max(mesh.spacing[1])
        } else {
            f64::INFINITY
        };
        // Cells are marked at the largest tolerance of any point of the mesh, so a mark holds
        // for every point in its cell.
        let highest = mesh.min.z.abs().max(mesh.max.z.abs());
        let marks = |clear, dark| Marks {
            tolerance: tolerance(climb_per_spacing, highest),
            clear,
            dark,
        };
        let cells = cols.saturating_sub(1) * rows.saturating_sub(1);
        let everywhere_clear = || Swept::open(cols * rows, cells);
        let (low, high) = match walk {
            None => (everywhere_clear(), (radius > 0.0).then(everywhere_clear)),
            Some(walk) => {
                let made;
                let heights = if grid.lines == walk.lines {
                    &grid.heights
                } else {
                    let order = LineOrder {
                        columns: walk.lines.columns,
                    };
                    made = SweepGrid::of_mesh(mesh, order);
                    &made.heights
                };
                if radius > 0.0 {
                    let (low, high) = rayon::join(
                        || sweep(&walk, heights, slopes.0, true, marks(true, false), old_low),
                        || sweep(&walk, heights, slopes.1, true, marks(false, true), old_high),
                    );
                    (low, Some(high))
                } else {
                    let slope = sun.z / ground;
                    let marks = marks(true, true);
                    (sweep(&walk, heights, slope, false, marks, old_low), None)
                }
            }
        };
        let mut swept = SunSweep {
            cols,
            rows,
            lines: walk.map(|w| w.lines),
            low,
            high,
            altitude,
            slopes,
            climb_per_spacing,
            margins: Vec::new(),
        };
        swept.margins = swept.unknown_margins(old_margins);
        swept
    }

    /// How far a clearance at height `z` must stand from zero to be trusted: a share of what
    /// the sun's ray climbs across a cell, plus what the heights' rounding can hide.
    pub fn tolerance(&self, z: f64) -> f64 {
        tolerance(self.climb_per_spacing, z)
    }

    /// What `cell`'s corners say of every point in it at any point's tolerance: where this
    /// is [`Certainty::Unsure`], the point's own tolerance may still decide.
    pub fn verdict(&self, cell: CellPosition) -> Certainty {
        let (i, j) = (cell.i, cell.j);
        let index = self
            .lines
            .map_or(j * (self.cols - 1) + i, |l| l.cell_index(i, j));
        let high = self.high.as_ref().unwrap_or(&self.low);
        let marked =
            |swept: &Swept, mark: u8| swept.cells.get(index).is_some_and(|m| m & mark != 0);
        if marked(&self.low, CLEAR) {
            Certainty::Lit
        } else if marked(high, DARK) {
            Certainty::Shadowed
        } else {
            Certainty::Unsure
        }
    }

    /// The clearances at the four corners of `cell`; under a disc, along its lowest ray.
    pub fn corners(&self, cell: CellPosition) -> [f64; 4] {
        self.corner_indices(cell)
            .map(|k| self.low.points[k].clearance as f64)
    }

    /// The cell that holds grid position (u, v), or None off the grid.
    pub fn cell(&self, (u, v): (f64, f64)) -> Option<CellPosition> {
        if self.cols < 2 || self.rows < 2 {
            return None;
        }
        let (cols, rows) = ((self.cols - 1) as f64, (self.rows - 1) as f64);
        // Points on the last grid line belong to the last cell; NaN fails every comparison.
        if !(u >= 0.0 && v >= 0.0 && u <= cols && v <= rows) {
            return None;
        }
        let (i, j) = (
            (u as usize).min(self.cols - 2),
            (v as usize).min(self.rows - 2),
        );
        Some(CellPosition {
            i,
            j,
            fu: u - i as f64,
            fv: v - j as f64,
        })
    }

    /// Where the answers of a cell's corners are kept: (i, j), (i + 1, j), (i, j + 1),
    /// (i + 1, j + 1).
    pub(super) fn corner_indices(&self, c: CellPosition) -> [usize; 4] {
        let at = |i, j| self.lines.map_or(j * self.cols + i, |l| l.index(i, j));
        [
            at(c.i, c.j),
            at(c.i + 1, c.j),
            at(c.i, c.j + 1),
            at(c.i + 1, c.j + 1),
        ]
    }
}
