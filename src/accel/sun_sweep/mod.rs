//! Shadow clearance on a height grid by one sweep away from a sun, O(cells).
//!
//! Each grid point's *shadow height* is the lowest height a sun ray there clears all terrain
//! toward the sun at, `S(p) = max(z(p), S(q) - drop)`, where q is one grid line nearer the sun
//! along the ray and `drop` what the ray climbs between them. The *clearance* `z(p) - (S(q) -
//! drop)` is how far the point stands above the shadow cast on it: negative in shadow. S at
//! q, which falls between grid points, is interpolated linearly along its line, so the sweep
//! follows the triangle surface only approximately: the map uses it as it is, the 3-D view
//! sends an exact ray wherever the clearance is too close to zero to trust.
//!
//! The grid is walked line by line across the axis nearer the sun's azimuth, and each line's
//! heights and answers are kept contiguous (a column-wise walk transposes the heights first),
//! so the inner loop reads memory in order.
//!
//! A sun of finite size is swept twice, along the lowest and the highest ray of its disc (its
//! vertical diameter): a point whose lowest ray is clear sees the whole disc, one whose highest
//! ray is blocked none of it. Between, the sun's angular *margin* above the horizon gives the
//! share of the disc in view. Seen from a point, `F(t) = max over q (z(q) - z(p) - d(q) t)`,
//! for rays of slope t toward the sun at ground distance d, is convex and decreasing, and the
//! horizon's slope is its zero. Each sweep gives F at its ray's slope (minus the clearance)
//! and, as the *reach*, the distance d to the terrain that sets it: F's slope there. A tangent
//! of a convex function lies below it, so a Newton step from either ray bounds the horizon's
//! slope from below; the chord between the two rays lies above it and bounds it from above.
//! One ridge makes F straight and both bounds exact; where they part, the terrain's several
//! ridges compete and an exact ray decides.

use glam::DVec3;
use rayon::prelude::*;

use crate::pipeline::mesh::Mesh;

mod bounds;

pub use bounds::certain;

/// The order the sweep keeps a grid in: lines across the walk, each contiguous.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Lines {
    cols: usize,
    rows: usize,
    /// Lines are columns (the walk runs east or west), else rows.
    columns: bool,
}

impl Lines {
    /// Lines, and points along a line.
    fn shape(&self) -> (usize, usize) {
        if self.columns {
            (self.cols, self.rows)
        } else {
            (self.rows, self.cols)
        }
    }

    /// Where grid point (column i, row j) is kept.
    #[inline]
    fn index(&self, i: usize, j: usize) -> usize {
        if self.columns {
            i * self.rows + j
        } else {
            j * self.cols + i
        }
    }

    /// Where the answer of grid cell (i, j) is kept: cells between two lines in a line of
    /// their own, as the points are.
    #[inline]
    fn cell_index(&self, i: usize, j: usize) -> usize {
        if self.columns {
            i * (self.rows - 1) + j
        } else {
            j * (self.cols - 1) + i
        }
    }

    /// Grid values (row-major) in line order, or back when `back`: for lines that are
    /// columns, a transpose by tiles that stay in the cache, blocks of lines in parallel.
    fn reorder<T: Copy + Default + Send>(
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
struct Walk {
    lines: Lines,
    /// Lines are visited from the last to the first (the sun lies toward higher indices).
    backward: bool,
    /// The shift along a line per line toward the sun, in points (at most one).
    offset: f64,
    /// The ground one line's step covers, in metres.
    step: f64,
}

impl Walk {
    /// The walk away from a sun in `sun` over a `cols` x `rows` grid, or None when the sun
    /// is overhead or the grid is empty.
    fn away_from(cols: usize, rows: usize, cell_size: [f64; 2], sun: DVec3) -> Option<Walk> {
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

/// One sweep's answer at a point.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Cleared {
    clearance: f32,
    /// The point's reach (see the module's docs); infinite unless asked for.
    reach: f32,
}

impl Cleared {
    /// Nothing lies between the point and the sun.
    const OPEN: Cleared = Cleared {
        clearance: f32::INFINITY,
        reach: f32::INFINITY,
    };
}

/// One sweep's answers, in the lines' order: each point's pair kept together, so that a
/// lookup touches one cache line where two arrays would touch two.
struct Swept {
    points: Vec<Cleared>,
    /// Per cell, in the lines' order (cell k between lines o and o + 1 is o * (n - 1) + k):
    /// [`CLEAR`] where all four corners clear the shadow by more than the marks' tolerance,
    /// [`DARK`] where all four lie deeper under it. Empty where not asked for.
    cells: Vec<u8>,
}

/// A cell's marks: see [`Swept::cells`].
const CLEAR: u8 = 1;
const DARK: u8 = 2;

impl Swept {
    /// Nothing in the way anywhere: every point and every cell clear.
    fn open(len: usize, cells: usize) -> Swept {
        Swept {
            points: vec![Cleared::OPEN; len],
            cells: vec![CLEAR; cells],
        }
    }
}

/// Which cells a sweep marks as it goes, while their corners are in the cache, and the
/// tolerance it marks them at.
#[derive(Clone, Copy)]
struct Marks {
    tolerance: f64,
    clear: bool,
    dark: bool,
}

impl Marks {
    #[cfg(test)]
    const NONE: Marks = Marks {
        tolerance: 0.0,
        clear: false,
        dark: false,
    };
}

/// The clearance of every point of a `cols` x `rows` grid (row 0 north, `cell_size` metres
/// east and south between points) under a sun in `sun` (unit, x east, y north, z up).
/// Points with nothing between them and the sun get `f32::INFINITY`.
#[cfg(test)]
pub fn clearance(
    cols: usize,
    rows: usize,
    cell_size: [f64; 2],
    height: impl Fn(usize) -> f64 + Sync,
    sun: DVec3,
) -> Vec<f32> {
    let Some(walk) = Walk::away_from(cols, rows, cell_size, sun) else {
        return vec![f32::INFINITY; cols * rows];
    };
    let heights = walk.lines.reorder(cols * rows, height, false);
    let swept = sweep(
        &walk,
        &heights,
        sun.z / sun.x.hypot(sun.y),
        false,
        Marks::NONE,
        None,
    );
    walk.lines
        .reorder(cols * rows, |i| swept.points[i].clearance, true)
}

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
    fn walk(&self, sun: DVec3) -> Option<Walk> {
        Walk::away_from(self.cols, self.rows, self.cell_size, sun)
    }
}

/// Whether each point of `grid` lies more than `graze` metres under the shadow a sun in `sun`
/// casts on it: the module's sweep, run by [`blockwise`], so that besides the answer (a byte
/// a point) it needs a few megabytes whatever the grid's size.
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
trait LineStepper {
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
fn blockwise<S: LineStepper + Send>(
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

/// The clearances along rays of slope `tan_altitude` (rise over ground), and when
/// `with_reach` each point's reach: the ground distance in metres to the terrain that sets
/// its shadow height (interpolated along the grid line as the shadow height is), infinite
/// where nothing does. `heights` are in the walk's line order, and so are the answers,
/// written into `old`'s buffers when given.
fn sweep<H: Copy + Into<f64>>(
    walk: &Walk,
    heights: &[H],
    tan_altitude: f64,
    with_reach: bool,
    marks: Marks,
    old: Option<Swept>,
) -> Swept {
    let (line_count, n) = walk.lines.shape();
    let (mut points, mut cell_marks) = old.map_or_else(Default::default, |o| (o.points, o.cells));
    // Every point is written below; only a buffer of another size is filled first.
    if points.len() != heights.len() {
        points.clear();
        points.resize(heights.len(), Cleared::OPEN);
    }
    let cells = line_count.saturating_sub(1) * n.saturating_sub(1);
    cell_marks.clear();
    cell_marks.resize(if marks.clear || marks.dark { cells } else { 0 }, 0);
    let mut stepper = LineSweep::new(walk, tan_altitude, with_reach);
    for k in 0..line_count {
        let line = if walk.backward { line_count - 1 - k } else { k };
        let span = line * n..(line + 1) * n;
        stepper.line(k == 0, &heights[span.clone()], &mut points[span]);
        if k > 0 && n > 1 && (marks.clear || marks.dark) {
            let o = if walk.backward { line } else { line - 1 };
            let (a, b) = (
                &points[o * n..(o + 1) * n],
                &points[(o + 1) * n..(o + 2) * n],
            );
            let span = o * (n - 1)..(o + 1) * (n - 1);
            let corners = a.windows(2).zip(b.windows(2));
            let tolerance = marks.tolerance;
            for (mark, (a, b)) in cell_marks[span].iter_mut().zip(corners) {
                let c = [a[0], a[1], b[0], b[1]].map(|p| p.clearance);
                let lowest = c[0].min(c[1]).min(c[2]).min(c[3]) as f64;
                let highest = c[0].max(c[1]).max(c[2]).max(c[3]) as f64;
                *mark = (u8::from(marks.clear && lowest > tolerance) * CLEAR)
                    | (u8::from(marks.dark && highest < -tolerance) * DARK);
            }
        }
    }
    Swept {
        points,
        cells: cell_marks,
    }
}

/// The sweep from one line to the next: the shadow heights (and reaches) of the line swept
/// last, which are all the next line needs.
struct LineSweep {
    /// How much the ray climbs over one line's step, and the ground that step covers.
    drop: f64,
    step: f64,
    upstream_of: UpstreamOf,
    with_reach: bool,
    upstream: Vec<f64>,
    current: Vec<f64>,
    upstream_reach: Vec<f64>,
    current_reach: Vec<f64>,
}

impl LineSweep {
    fn new(walk: &Walk, tan_altitude: f64, with_reach: bool) -> LineSweep {
        let (_, n) = walk.lines.shape();
        LineSweep {
            drop: tan_altitude * walk.step,
            step: walk.step,
            upstream_of: UpstreamOf::new(walk.offset, n),
            with_reach,
            upstream: vec![0.0; n],
            current: vec![0.0; n],
            upstream_reach: vec![0.0; if with_reach { n } else { 0 }],
            current_reach: vec![0.0; if with_reach { n } else { 0 }],
        }
    }

    /// Sweeps the next line, whose heights are `z_line` (`first`: the first line visited, the
    /// nearest the sun), writing its points' answers into `out`.
    #[inline]
    fn line<H: Copy + Into<f64>>(&mut self, first: bool, z_line: &[H], out: &mut [Cleared]) {
        let n = z_line.len();
        let (drop, step) = (self.drop, self.step);
        let (upstream, current) = (&self.upstream, &mut self.current);
        let (upstream_reach, current_reach) = (&self.upstream_reach, &mut self.current_reach);
        // Points whose ray leaves the grid before the upstream line (all of the first line)
        // have nothing beyond them toward the sun: each is its own shadow height.
        let inside = if first {
            0..0
        } else {
            self.upstream_of.inside.clone()
        };
        for minor in (0..inside.start).chain(inside.end..n) {
            current[minor] = z_line[minor].into();
            out[minor] = Cleared::OPEN;
        }
        if self.with_reach {
            current_reach[..inside.start].fill(0.0);
            current_reach[inside.end..].fill(0.0);
        }
        if !inside.is_empty() {
            // The ray crosses the upstream line between its points `minor + shift` and the
            // next (weight f): the same two neighbours for every point, so the loops run over
            // slices and vectorise.
            let f = self.upstream_of.fraction;
            let first = (inside.start as isize + self.upstream_of.shift) as usize;
            let interpolate = |a: f64, b: f64| a + (b - a) * f;
            let (near, far) = (first, first + self.upstream_of.next);
            let z_inside = &z_line[inside.clone()];
            let out = &mut out[inside.clone()];
            let lines = z_inside
                .iter()
                .zip(upstream[near..].iter().zip(&upstream[far..]))
                .zip(out.iter_mut().zip(&mut current[inside.clone()]));
            if self.with_reach {
                let reaches = upstream_reach[near..]
                    .iter()
                    .zip(&upstream_reach[far..])
                    .zip(&mut current_reach[inside.clone()]);
                for (((z, (a, b)), (out, shadow)), ((ra, rb), next)) in lines.zip(reaches) {
                    let z: f64 = (*z).into();
                    let above = interpolate(*a, *b) - drop;
                    let distance = interpolate(*ra, *rb) + step;
                    *out = Cleared {
                        clearance: (z - above) as f32,
                        reach: distance as f32,
                    };
                    *shadow = z.max(above);
                    *next = if z >= above { 0.0 } else { distance };
                }
            } else {
                for ((z, (a, b)), (out, shadow)) in lines {
                    let z: f64 = (*z).into();
                    let above = interpolate(*a, *b) - drop;
                    *out = Cleared {
                        clearance: (z - above) as f32,
                        reach: f32::INFINITY,
                    };
                    *shadow = z.max(above);
                }
            }
        }
        std::mem::swap(&mut self.upstream, &mut self.current);
        std::mem::swap(&mut self.upstream_reach, &mut self.current_reach);
    }
}

/// Where a sun ray through a point of a line crosses the line one step toward the sun:
/// `offset` points along it (at most one either way), so between its points `minor + shift`
/// and `minor + shift + next`, weighted by `fraction`, the same for every point.
struct UpstreamOf {
    shift: isize,
    fraction: f64,
    /// 1, or 0 where the crossing falls on a point (no neighbour needed).
    next: usize,
    /// The points whose crossing lies on the upstream line.
    inside: std::ops::Range<usize>,
}

impl UpstreamOf {
    fn new(offset: f64, n: usize) -> UpstreamOf {
        let shift = offset.floor();
        let fraction = offset - shift;
        let shift = shift as isize;
        let next = usize::from(fraction > 0.0);
        // minor + shift >= 0 and minor + shift + next <= n - 1.
        let start = (-shift).max(0) as usize;
        let end = (n as isize - shift - next as isize).clamp(0, n as isize) as usize;
        UpstreamOf {
            shift,
            fraction,
            next,
            inside: start.min(end)..end,
        }
    }
}

/// The share of a disc of angular radius `radius` that stands above a straight horizon
/// `margin` below its centre (both in radians): the area of a circular segment.
pub fn disc_share(margin: f64, radius: f64) -> f64 {
    if radius <= 0.0 {
        return if margin > 0.0 { 1.0 } else { 0.0 };
    }
    let x = (margin / radius).clamp(-1.0, 1.0);
    0.5 + (x * (1.0 - x * x).sqrt() + x.asin()) / std::f64::consts::PI
}

/// The highest altitude a disc's top ray is swept at, and looked at by exact decisions:
/// short of the zenith, where the walk would have no direction and a ray's slope no bound.
pub(crate) const HIGHEST_SWEPT_ALTITUDE: f64 = 89.9 * std::f64::consts::PI / 180.0;

impl crate::stage::Bytes for SunSweep {
    fn bytes(&self) -> usize {
        let swept =
            |s: &Swept| crate::stage::bytes_of(&s.points) + crate::stage::bytes_of(&s.cells);
        swept(&self.low) + self.high.as_ref().map_or(0, swept)
    }
}

impl crate::stage::Bytes for SweepGrid {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.heights)
    }
}

/// The clearance of a mesh's vertices under a sun, and what it takes to read it anywhere.
pub struct SunSweep {
    cols: usize,
    rows: usize,
    /// Where each vertex's answers are kept (None: the sun overhead, nothing swept).
    lines: Option<Lines>,
    /// The clearance under a point sun; under a disc, along its lowest ray, with the reaches.
    low: Swept,
    /// Under a disc, the clearances and reaches along its highest ray.
    high: Option<Swept>,
    /// The sun's altitude and the slopes of the rays swept (lowest, highest), for a disc.
    altitude: f64,
    slopes: (f64, f64),
    /// How far a sun ray climbs across one mesh spacing (the larger one).
    climb_per_spacing: f64,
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

/// One vertex under a sun's disc: the clearance and reach along its lowest and highest ray.
#[derive(Clone, Copy, Debug)]
pub struct DiscCorner {
    pub low: f64,
    pub low_reach: f64,
    pub high: f64,
    pub high_reach: f64,
}

/// What the sweeps tell of a vertex's margin (radians, the sun's centre above the horizon):
/// its best estimate and the bounds it surely lies within.
#[derive(Clone, Copy, Debug)]
pub struct Margin {
    pub estimate: f64,
    pub least: f64,
    pub most: f64,
}

/// Whether a sweep's lines are the grid's columns (a sun more east or west than north or
/// south, in cells) or its rows: what a [`SweepGrid`] is made for.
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
        let (old_low, old_high) = old.map_or((None, None), |o| (Some(o.low), o.high));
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
        SunSweep {
            cols,
            rows,
            lines: walk.map(|w| w.lines),
            low,
            high,
            altitude,
            slopes,
            climb_per_spacing,
        }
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
    fn corner_indices(&self, c: CellPosition) -> [usize; 4] {
        let at = |i, j| self.lines.map_or(j * self.cols + i, |l| l.index(i, j));
        [
            at(c.i, c.j),
            at(c.i + 1, c.j),
            at(c.i, c.j + 1),
            at(c.i + 1, c.j + 1),
        ]
    }

    /// The corners of `cell` under a disc, or None for a point sun.
    pub fn disc_corners(&self, cell: CellPosition) -> Option<[DiscCorner; 4]> {
        let high = self.high.as_ref()?;
        Some(self.corner_indices(cell).map(|k| {
            let (low, high) = (self.low.points[k], high.points[k]);
            DiscCorner {
                low: low.clearance as f64,
                low_reach: low.reach as f64,
                high: high.clearance as f64,
                high_reach: high.reach as f64,
            }
        }))
    }

    /// The sun's margin above the horizon at a vertex, each clearance known to within
    /// `tolerance` metres: the Newton steps from both rays bound the horizon's slope from
    /// below (the larger is the estimate), the chord between them from above (see the
    /// module's docs).
    pub fn margin(&self, c: DiscCorner, tolerance: f64) -> Margin {
        let (t_low, t_high) = self.slopes;
        let newton = |t: f64, clearance: f64, reach: f64| {
            if clearance.is_finite() && reach.is_finite() && reach > 0.0 {
                t - clearance / reach
            } else {
                f64::NEG_INFINITY // nothing toward the sun along this ray
            }
        };
        let estimate = newton(t_low, c.low, c.low_reach).max(newton(t_high, c.high, c.high_reach));
        let lowest = newton(t_low, c.low + tolerance, c.low_reach).max(newton(
            t_high,
            c.high + tolerance,
            c.high_reach,
        ));
        // F's largest values at the two rays: the chord through them crosses zero past the
        // horizon's slope, if it crosses at all.
        let (f_low, f_high) = (tolerance - c.low, tolerance - c.high);
        let highest = if f_low <= 0.0 {
            t_low
        } else if f_high < 0.0 {
            t_low + (t_high - t_low) * f_low / (f_low - f_high)
        } else {
            f64::INFINITY
        };
        let margin = |slope: f64| self.altitude - slope.atan();
        Margin {
            estimate: margin(estimate),
            least: margin(highest),
            most: margin(lowest),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn a_wall_casts_its_shadow_and_the_clearance_grows_with_the_climb() {
        // A 100 m wall along column 2 of a 10 m grid, the sun due west 45 degrees up.
        let (cols, rows) = (20, 3);
        let height = |i: usize| if i % cols == 2 { 100.0 } else { 0.0 };
        let sun = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let c = clearance(cols, rows, [10.0, 10.0], height, sun);
        let at = |col: usize| c[cols + col];
        assert_eq!(at(0), f32::INFINITY); // nothing west of the first column
        for col in 3..=11 {
            let expected = -100.0 + 10.0 * (col - 2) as f32;
            assert!((at(col) - expected).abs() < 1e-3, "{col}: {}", at(col));
        }
        // Beyond the shadow (100 m at 45 degrees) the ray climbs freely above the ground.
        assert!(at(13) > 0.0);
    }

    /// The sweep's own order and answers for a grid under `sun`, with the reaches.
    fn swept(
        cols: usize,
        rows: usize,
        height: impl Fn(usize) -> f64 + Sync,
        sun: DVec3,
    ) -> (Lines, Swept) {
        let walk = Walk::away_from(cols, rows, [10.0, 10.0], sun).unwrap();
        let heights = walk.lines.reorder(cols * rows, height, false);
        (
            walk.lines,
            sweep(
                &walk,
                &heights,
                sun.z / sun.x.hypot(sun.y),
                true,
                Marks::NONE,
                None,
            ),
        )
    }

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

    #[test]
    fn the_reach_is_the_distance_to_the_wall() {
        // The same wall: east of it the horizon is the wall's top, 10 m a column away.
        let (cols, rows) = (20, 3);
        let height = |i: usize| if i % cols == 2 { 100.0 } else { 0.0 };
        let sun = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let (lines, swept) = swept(cols, rows, height, sun);
        let grid_order = lines.reorder(cols * rows, |i| swept.points[i].clearance, true);
        assert_eq!(grid_order, clearance(cols, rows, [10.0, 10.0], height, sun));
        for col in 3..=11 {
            let d = 10.0 * (col - 2) as f32;
            let reach = swept.points[lines.index(col, 1)].reach;
            assert!((reach - d).abs() < 1e-3, "{col}: {reach}");
        }
    }

    #[test]
    fn a_wall_across_the_rows_shadows_the_rows_away_from_the_sun() {
        // A 30 m wall along row 1, the sun due north 45 degrees up: rows 2 to 4 lie in shadow.
        let (cols, rows) = (4, 8);
        let height = |i: usize| if i / cols == 1 { 30.0 } else { 0.0 };
        let sun = DVec3::new(0.0, 1.0, 1.0).normalize();
        let c = clearance(cols, rows, [10.0, 10.0], height, sun);
        for row in 2..=4 {
            let expected = -30.0 + 10.0 * (row - 1) as f32;
            assert!(
                (c[row * cols + 2] - expected).abs() < 1e-3,
                "{row}: {}",
                c[row * cols + 2]
            );
        }
        assert!(c[5 * cols + 2] > 0.0);
    }

    /// A horizon that holds only what [`SunSweep::margin`] reads: a sun at `altitude` degrees
    /// with a disc of `radius` degrees.
    fn disc(altitude: f64, radius: f64) -> SunSweep {
        let (a, r) = (altitude.to_radians(), radius.to_radians());
        let none = || Swept::open(0, 0);
        SunSweep {
            cols: 0,
            rows: 0,
            lines: None,
            low: none(),
            high: None,
            altitude: a,
            slopes: ((a - r).tan(), (a + r).tan()),
            climb_per_spacing: 10.0,
        }
    }

    /// A vertex whose horizon is the highest of ridges `(height above it, distance)`, as the
    /// sweeps see it: at each ray, the ridge that stands highest above the ray.
    fn corner(h: &SunSweep, ridges: &[(f64, f64)]) -> DiscCorner {
        let along = |t: f64| {
            let (f, d) = ridges.iter().map(|(z, d)| (z - d * t, *d)).fold(
                (f64::NEG_INFINITY, 0.0),
                |a, b| if b.0 > a.0 { b } else { a },
            );
            (-f, d)
        };
        let ((low, low_reach), (high, high_reach)) = (along(h.slopes.0), along(h.slopes.1));
        DiscCorner {
            low,
            low_reach,
            high,
            high_reach,
        }
    }

    #[test]
    fn one_ridge_gives_the_margin_exactly_and_two_ridges_bound_it() {
        let h = disc(30.0, 3.0);
        // A wall 100 m up at 170 m: its top stands at atan(100 / 170) = 30.47 degrees.
        let m = h.margin(corner(&h, &[(100.0, 170.0)]), 0.0);
        let exact = h.altitude - (100.0f64 / 170.0).atan();
        for v in [m.estimate, m.least, m.most] {
            assert!((v - exact).abs() < 1e-9, "{m:?} against {exact}");
        }
        // A far ridge sets the shadow height along the lowest ray, a near one, higher in the
        // sky (31 degrees), along the highest: the bounds hold the true margin between them.
        let ridges = [(6.0, 10.0), (1000.0, 1732.0)];
        let m = h.margin(corner(&h, &ridges), 0.0);
        let horizon = ridges
            .iter()
            .map(|(z, d)| (z / d).atan())
            .fold(f64::MIN, f64::max);
        let exact = h.altitude - horizon;
        assert!(
            m.least <= exact + 1e-12 && exact <= m.most + 1e-12,
            "{m:?} against {exact}"
        );
        assert!((m.estimate - exact).abs() < 1e-9, "{m:?} against {exact}");
        // A tolerance widens the bounds.
        let loose = h.margin(corner(&h, &[(100.0, 170.0)]), 1.0);
        assert!(loose.least < loose.estimate && loose.estimate < loose.most);
    }

    #[test]
    fn the_disc_share_runs_from_none_to_all_across_its_diameter() {
        assert_eq!(disc_share(-0.01, 0.01), 0.0);
        assert_eq!(disc_share(0.0, 0.01), 0.5);
        assert_eq!(disc_share(0.01, 0.01), 1.0);
        assert!((disc_share(0.005, 0.01) - 0.8045).abs() < 1e-3);
        assert_eq!(disc_share(1e-9, 0.0), 1.0);
        assert_eq!(disc_share(0.0, 0.0), 0.0);
    }

    #[test]
    fn an_overhead_sun_clears_everything() {
        let c = clearance(4, 4, [1.0, 1.0], |i| i as f64, DVec3::Z);
        assert!(c.iter().all(|c| *c == f32::INFINITY));
    }

    /// The sweep's recurrence point by point, each crossing placed from the point's own
    /// position: the definition the sliced loops are checked against.
    fn sweep_point_by_point(walk: &Walk, heights: &[f64], tan_altitude: f64) -> Swept {
        let (line_count, n) = walk.lines.shape();
        let mut points = vec![Cleared::OPEN; heights.len()];
        let mut shadow = vec![0.0f64; heights.len()];
        let mut distance = vec![0.0f64; heights.len()];
        for k in 0..line_count {
            let line = if walk.backward { line_count - 1 - k } else { k };
            let upstream = if walk.backward {
                line + 1
            } else {
                line.wrapping_sub(1)
            };
            for minor in 0..n {
                let here = line * n + minor;
                let (z, m) = (heights[here], minor as f64 + walk.offset);
                shadow[here] = z;
                distance[here] = 0.0;
                if k == 0 || !(m >= 0.0 && m <= (n - 1) as f64) {
                    continue;
                }
                let (m0, f) = (m.floor() as usize, m - m.floor());
                let m1 = (m0 + 1).min(n - 1);
                let at = |v: &[f64]| {
                    v[upstream * n + m0] + (v[upstream * n + m1] - v[upstream * n + m0]) * f
                };
                let above = at(&shadow) - tan_altitude * walk.step;
                let d = at(&distance) + walk.step;
                points[here] = Cleared {
                    clearance: (z - above) as f32,
                    reach: d as f32,
                };
                shadow[here] = z.max(above);
                distance[here] = if z >= above { 0.0 } else { d };
            }
        }
        Swept {
            points,
            cells: Vec::new(),
        }
    }

    proptest::proptest! {
        #[test]
        fn the_sweep_follows_its_recurrence_point_by_point(
            (cols, rows, heights) in (2usize..12, 2usize..12).prop_flat_map(|(c, r)| {
                (Just(c), Just(r), prop::collection::vec(0.0f64..50.0, c * r))
            }),
            azimuth in 0.0f64..360.0,
            altitude in 1.0f64..80.0,
            cell in (0.5f64..3.0, 0.5f64..3.0),
        ) {
            let (sin_alt, cos_alt) = altitude.to_radians().sin_cos();
            let (sin_az, cos_az) = azimuth.to_radians().sin_cos();
            let sun = DVec3::new(sin_az * cos_alt, cos_az * cos_alt, sin_alt);
            let walk = Walk::away_from(cols, rows, [cell.0, cell.1], sun).unwrap();
            let ordered = walk.lines.reorder(cols * rows, |i| heights[i], false);
            let slope = sin_alt / cos_alt;
            let marks = Marks { tolerance: 2.0, clear: true, dark: true };
            let fast = sweep(&walk, &ordered, slope, true, marks, None);
            let exact = sweep_point_by_point(&walk, &ordered, slope);
            let close = |a: f32, b: f32| a == b || (a - b).abs() <= 1e-4 * (1.0 + a.abs());
            for (k, (a, b)) in fast.points.iter().zip(&exact.points).enumerate() {
                prop_assert!(close(a.clearance, b.clearance) && close(a.reach, b.reach),
                    "point {k}: {a:?} against {b:?}");
            }
            // A cell's marks say what its four corners say, found here by grid position.
            let (lines, n) = walk.lines.shape();
            for o in 0..lines - 1 {
                for k in 0..n - 1 {
                    let corners = [(o, k), (o, k + 1), (o + 1, k), (o + 1, k + 1)]
                        .map(|(line, at)| fast.points[line * n + at].clearance as f64);
                    let cell = o * (n - 1) + k;
                    prop_assert_eq!(fast.cells[cell] & CLEAR != 0, corners.iter().all(|c| *c > 2.0));
                    prop_assert_eq!(fast.cells[cell] & DARK != 0, corners.iter().all(|c| *c < -2.0));
                }
            }
        }
    }
}
