//! The triangle surface through a DEM's samples: the mesh at precision 1, each cell split
//! along the same diagonal as [`crate::pipeline::mesh::Mesh`] (from sample (i, j) to (i + 1, j + 1)),
//! with the maximum mipmap ([`crate::accel::max_mipmap`]) its rays walk.
//!
//! [`SampleGrid`] is exact for that surface: along the ground track of a ray the surface's height is
//! linear between the places where the track crosses a column line, a row line or a cell
//! diagonal, so a shadow ray clears the terrain if and only if it clears it at every such
//! crossing, up to where it leaves the grid or climbs above the highest sample. The ray
//! walks the maximum mipmap, skipping every node whose highest sample it clears, and tests
//! the crossings only inside the 2 x 2-cell blocks it cannot skip: O(log cells) a ray over
//! open terrain. [`SampleGrid::in_shadow_cell_by_cell`] tests every crossing in turn, the same
//! crossings at the same ray parameters, and gives the same answer. A ray from the eye
//! ([`SampleGrid::first_hit`]) walks the same way and meets the triangles of the first block that
//! holds any; with a [`Footprint`] it meets coarser cells where its pixel covers them.

use glam::DVec3;

use crate::accel::max_mipmap::{Block, MaxMipmap, Track, Visit};
use crate::accel::mesh_bvh::ray_triangle;
use crate::dem::Dem;
use crate::pipeline::camera::{Ray, View};

/// A ray grazing the terrain within this many metres counts as passing (heights are stored in
/// f32, whose rounding at a few thousand metres is far smaller).
pub(crate) const GRAZE: f64 = 1e-3;

/// The sun's ray across the grid: per metre of ground, the change of (u, v) and of height.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SunTrack {
    pub(crate) du: f64,
    pub(crate) dv: f64,
    rise: f64,
}

impl SunTrack {
    pub(crate) fn new(sun: DVec3, cell_size: [f64; 2]) -> SunTrack {
        let ground = sun.x.hypot(sun.y);
        // Straight overhead nothing casts a shadow; any ground direction will do.
        let (east, north) = if ground > 1e-12 {
            (sun.x / ground, sun.y / ground)
        } else {
            (0.0, 1.0)
        };
        let rise = if ground > 1e-12 {
            sun.z / ground
        } else {
            f64::INFINITY
        };
        SunTrack {
            du: east / cell_size[0],
            dv: -north / cell_size[1],
            rise,
        }
    }
}

/// The triangle surface through the DEM's samples, heights exaggerated, with the maximum
/// mipmap its rays walk (its own, or one kept by the caller).
pub struct SampleGrid<'a> {
    width: usize,
    height: usize,
    heights: &'a [f32],
    exaggeration: f64,
    pyramid: MaxMipmap,
    cell_size: [f64; 2],
}

/// The parameter past which a track at `p`, moving `rate` a unit of it, has left [0, hi]
/// for good (infinite where it does not move).
fn beyond(p: f64, rate: f64, hi: f64) -> f64 {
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
struct BlockCorners {
    cols: [usize; 3],
    rows: [usize; 3],
    lines: (usize, usize),
    /// `points[r][c]` over column `cols[c]` and row `rows[r]`.
    points: [[DVec3; 3]; 3],
}

impl BlockCorners {
    /// The highest of the corners.
    fn highest(&self) -> f64 {
        self.points[..self.lines.1]
            .iter()
            .flat_map(|row| &row[..self.lines.0])
            .fold(f64::NEG_INFINITY, |m, p| m.max(p.z))
    }

    /// Each cell, rows outer: its first and last columns and rows, and its corners
    /// (first column and row, then counter-clockwise seen with v down: a, b, c, d).
    fn cells(&self) -> impl Iterator<Item = ((usize, usize), (usize, usize), [DVec3; 4])> + '_ {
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
type CornerLines = (([usize; 3], usize), ([usize; 3], usize));

/// The sample columns and rows at the corners of the cells of the block of samples `cols`
/// x `rows` cut every `step`-th.
fn corner_lines(cols: (usize, usize), rows: (usize, usize), step: usize) -> CornerLines {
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
fn cell_under(width: usize, height: usize, u: f64, v: f64) -> CellAt {
    let u = u.clamp(0.0, (width - 1) as f64);
    let v = v.clamp(0.0, (height - 1) as f64);
    let (i, j) = (
        (u.floor() as usize).min(width - 2),
        (v.floor() as usize).min(height - 2),
    );
    ((i, i + 1), (j, j + 1), u, v)
}

type CellAt = ((usize, usize), (usize, usize), f64, f64);

/// The height at (u, v) of the two triangles between samples `cols` x `rows` whose heights
/// `at` gives, split along the diagonal from (cols.0, rows.0) to (cols.1, rows.1).
fn cell_height(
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

/// Enough coarser levels for any grid a `usize` can index.
const COARSE_LEVELS: usize = usize::BITS as usize;

/// How finely a ray from the eye needs the surface: where a cell of 2^k samples a side is at
/// most `max_error_px` pixels wide on the image, the triangles between every 2^k-th sample
/// stand in for the samples' own, and the ray walks no deeper into the maximum mipmap,
/// unless a sample between them stands higher than all of them by more than that many
/// pixels (a spike, a tower: detail narrower than a pixel but not lower). A point it meets
/// is within half a coarse cell, half that many pixels, of where the samples would put it,
/// and is moved onto them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// The depth (metres along the line of sight) from which cells of 2^k samples may
    /// stand in, for each k.
    depth_from: [f64; COARSE_LEVELS],
    forward: DVec3,
    /// A pixel's size in metres at depth d is `near + per_depth * d`.
    near: f64,
    per_depth: f64,
    max_error_px: f64,
}

impl Footprint {
    /// The footprint of `view`'s pixels over cells `cell_size` metres a side.
    pub fn of(view: &View, cell_size: [f64; 2], max_error_px: f64) -> Footprint {
        // A pixel's size in metres at depth d is near + per_depth * d.
        let near = view.footprint(0.0);
        let per_depth = view.footprint(1.0) - near;
        let cell = cell_size[0].abs().max(cell_size[1].abs());
        let mut depth_from = [f64::INFINITY; COARSE_LEVELS];
        let mut wide = cell / max_error_px.max(0.0);
        for from in &mut depth_from {
            let depth = if wide <= near {
                0.0
            } else {
                (wide - near) / per_depth
            };
            *from = if depth.is_nan() { f64::INFINITY } else { depth };
            wide *= 2.0;
        }
        Footprint {
            depth_from,
            forward: view.frame.forward,
            near,
            per_depth,
            max_error_px: max_error_px.max(0.0),
        }
    }

    /// The metres the error allowed spans at distance `t` along `ray`: how far coarser
    /// cells may cut a peak off.
    fn allowance(&self, ray: &Ray, t: f64) -> f64 {
        let depth = t * ray.dir.dot(self.forward).max(0.0);
        (self.near + self.per_depth * depth) * self.max_error_px
    }

    /// Along `ray`, the distance from which cells of 2^k samples may stand in, for the first
    /// `levels` k (written into `out`, which it returns).
    fn along<'o>(&self, ray: &Ray, levels: usize, out: &'o mut [f64; COARSE_LEVELS]) -> &'o [f64] {
        // Depth grows along the ray by its cosine with the line of sight; a ray that does
        // not go forward (or a NaN one) keeps every sample.
        let cosine = ray.dir.dot(self.forward);
        if cosine.is_nan() || cosine <= 0.0 {
            return &[];
        }
        let levels = levels.min(COARSE_LEVELS);
        for (from, depth) in out[..levels].iter_mut().zip(&self.depth_from) {
            *from = depth / cosine;
        }
        &out[..levels]
    }
}

/// Where a ray from the eye first meets a [`SampleGrid`], before a point met on coarser cells is
/// moved onto the samples ([`SampleGrid::settle`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Meeting {
    /// On the samples' own triangle.
    Samples(GridHit),
    /// On coarser cells, `t` along the (unit) ray at `point`.
    Coarse { t: f64, point: DVec3 },
}

impl Meeting {
    /// Distance along the ray.
    pub fn t(&self) -> f64 {
        match self {
            Meeting::Samples(hit) => hit.t,
            Meeting::Coarse { t, .. } => *t,
        }
    }

    /// The point met: over the same ground as the hit it settles to.
    pub fn point(&self) -> DVec3 {
        match self {
            Meeting::Samples(hit) => hit.point,
            Meeting::Coarse { point, .. } => *point,
        }
    }
}

/// Where a ray from the eye first meets a [`SampleGrid`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridHit {
    /// Distance along the (unit) ray.
    pub t: f64,
    /// Where: on the ray, or straight below or above it on the samples' own triangle where
    /// the ray met coarser cells.
    pub point: DVec3,
    /// The cell's column and row, and which of its triangles: 0 for (i, j), (i, j + 1),
    /// (i + 1, j + 1), 1 for (i, j), (i + 1, j + 1), (i + 1, j), as [`crate::pipeline::mesh::Mesh`]
    /// numbers them.
    pub cell: (usize, usize),
    pub half: usize,
    /// The triangle's corners in the scene's local frame, counter-clockwise from above.
    pub corners: [DVec3; 3],
}

/// One family of lines the ray crosses, `coordinate = k` for whole k, met by `start + s *
/// rate` at s = (k - start) / rate: computed afresh for each line, never accumulated, so that
/// the walk cell by cell and the pyramid's walk meet every line at the same s.
struct Crossings {
    line: f64,
    start: f64,
    rate: f64,
    step: f64,
}

impl Crossings {
    fn new(start: f64, rate: f64) -> Crossings {
        let (line, step) = if rate > 0.0 {
            (start.floor() + 1.0, 1.0)
        } else {
            (start.ceil() - 1.0, -1.0)
        };
        Crossings {
            line,
            start,
            rate,
            step,
        }
    }

    /// The ray's parameter at the next line (infinite when it runs along the lines).
    fn next(&self) -> f64 {
        if self.rate == 0.0 {
            f64::INFINITY
        } else {
            (self.line - self.start) / self.rate
        }
    }

    fn advance(&mut self) {
        self.line += self.step;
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
    fn corner(&self, c: usize, r: usize) -> DVec3 {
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

    /// The nearest front face the ray from the eye meets, walking the maximum mipmap: the
    /// blocks come nearest first, so the first block with a hit holds the nearest. With a
    /// `footprint`, the ray meets coarser cells where its pixel covers them (see
    /// [`Footprint`]); without, the samples' own triangles everywhere.
    pub fn first_hit(&self, ray: &Ray, footprint: Option<&Footprint>) -> Option<GridHit> {
        self.meet(ray, footprint)
            .map(|meeting| self.settle(meeting))
    }

    /// [`SampleGrid::first_hit`] up to where a point met on coarser cells is still to be moved onto
    /// the samples, whose heights there are then a cache miss of their own on a large DEM:
    /// [`SampleGrid::prefetch_cell`] asks for them, and [`SampleGrid::settle`] moves it.
    pub fn meet(&self, ray: &Ray, footprint: Option<&Footprint>) -> Option<Meeting> {
        if self.width < 2 || self.height < 2 {
            return None;
        }
        let (u0, v0) = self.sample_position(ray.origin);
        let (du, dv, rise) = (
            ray.dir.x / self.cell_size[0],
            -ray.dir.y / self.cell_size[1],
            ray.dir.z,
        );
        let (umax, vmax) = ((self.width - 1) as f64, (self.height - 1) as f64);
        // Past the far side of the grid, or above every sample, nothing more can be met;
        // where the ray runs along a grid line the box's slabs decide.
        let above_all = if rise > 0.0 {
            (self.pyramid.highest() - ray.origin.z) / rise
        } else {
            f64::INFINITY
        };
        let track = Track {
            u0,
            v0,
            z0: ray.origin.z,
            du,
            dv,
            rise,
            reach: beyond(u0, du, umax)
                .min(beyond(v0, dv, vmax))
                .min(above_all),
        };
        // Behind the eye, or NaN from a degenerate ray.
        if track.reach.is_nan() || track.reach < 0.0 {
            return None;
        }
        let mut coarse_from = [f64::INFINITY; COARSE_LEVELS];
        let coarse_from = match footprint {
            Some(footprint) => footprint.along(ray, self.pyramid.levels(), &mut coarse_from),
            None => &[],
        };
        let mut nearest: Option<Meeting> = None;
        let mut last_step = None;
        self.pyramid.walk_coarsening(
            &track,
            0.0,
            true,
            coarse_from,
            |cols, rows, step| self.prefetch_corners(corner_lines(cols, rows, step)),
            |block| {
                let step = block.step;
                let corners = self.block_corners(&block);
                if step > 1
                    && let Some(footprint) = footprint
                    && block.highest - corners.highest() > footprint.allowance(ray, block.s_in)
                {
                    return Visit::Finer;
                }
                // A ray that leaves cells of one size above them and enters cells of
                // another below their surface has met the step between the two: a skirt,
                // as chunked terrain hangs at its seams, so that no ray slips through
                // (from finer to coarser cells, or from coarser to finer, whose samples
                // between the coarser corners may stand higher).
                if last_step.is_some_and(|last| last != step) {
                    let s = block.s_in;
                    let (u, v) = (track.u0 + s * track.du, track.v0 + s * track.dv);
                    if track.z0 + s * track.rise < self.block_height(&block, u, v) {
                        let point = ray.origin + ray.dir * s;
                        nearest = Some(Meeting::Coarse { t: s, point });
                        return Visit::Stop;
                    }
                }
                last_step = Some(step);
                for (cols, rows, [a, b, c, d]) in corners.cells() {
                    // Indexed, not an array's iterator, which copies both triangles first.
                    for half in 0..2 {
                        let corners = if half == 0 { [a, d, c] } else { [a, c, b] };
                        let Some(t) = ray_triangle(corners, ray, (0.0, f64::INFINITY), false)
                        else {
                            continue;
                        };
                        if nearest.is_none_or(|n| t < n.t()) {
                            let point = ray.origin + ray.dir * t;
                            nearest = Some(match step {
                                1 => Meeting::Samples(GridHit {
                                    t,
                                    point,
                                    cell: (cols.0, rows.0),
                                    half,
                                    corners,
                                }),
                                _ => Meeting::Coarse { t, point },
                            });
                        }
                    }
                }
                match nearest {
                    Some(_) => Visit::Stop,
                    None => Visit::Next,
                }
            },
        );
        nearest
    }

    /// Asks for the samples at a block's corners to be brought into the cache.
    fn prefetch_corners(&self, ((cols, n_cols), (rows, n_rows)): CornerLines) {
        for &r in &rows[..n_rows] {
            for &c in &cols[..n_cols] {
                crate::support::prefetch::line_of(&self.heights[r * self.width + c]);
            }
        }
    }

    /// The corners of the cells `block` is cut into.
    fn block_corners(&self, block: &Block) -> BlockCorners {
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

    /// The hit a [`Meeting`] stands for: a point met on coarser cells moved onto the samples.
    pub fn settle(&self, meeting: Meeting) -> GridHit {
        match meeting {
            Meeting::Samples(hit) => hit,
            Meeting::Coarse { t, point } => self.onto_samples(t, point),
        }
    }

    /// Asks for the heights of the cell under sample position (u, v) to be brought into the
    /// cache: what [`SampleGrid::settle`] reads there.
    pub fn prefetch_cell(&self, (u, v): (f64, f64)) {
        if self.width < 2 || self.height < 2 {
            return;
        }
        let ((i, _), (j, _), _, _) = cell_under(self.width, self.height, u, v);
        for r in [j, j + 1] {
            let first = r * self.width + i;
            crate::support::prefetch::run(&self.heights[first..first + 2]);
        }
    }

    /// The hit at distance `t` of a ray that met coarser cells at `point`, moved straight
    /// down (or up) onto the samples' own triangle there: the point whose shadow and facing
    /// the samples decide.
    fn onto_samples(&self, t: f64, point: DVec3) -> GridHit {
        let (u, v) = self.sample_position(point);
        let (cols, rows, u, v) = cell_under(self.width, self.height, u, v);
        let (i, j) = (cols.0, rows.0);
        let [a, b, c, d] =
            [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)].map(|(c, r)| self.corner(c, r));
        let half = usize::from(v - (j as f64) < u - (i as f64));
        let height = cell_height(|c, r| self.at(c, r), cols, rows, u, v);
        GridHit {
            t,
            point: DVec3::new(point.x, point.y, height),
            cell: (i, j),
            half,
            corners: [[a, d, c], [a, c, b]][half],
        }
    }

    /// The height at sample position (u, v) of the cells `block` is cut into.
    fn block_height(&self, block: &Block, u: f64, v: f64) -> f64 {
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
    fn at(&self, c: usize, r: usize) -> f64 {
        self.heights[r * self.width + c] as f64 * self.exaggeration
    }

    /// The surface's height at sample coordinates (u, v), clamped into the grid.
    pub fn height(&self, u: f64, v: f64) -> f64 {
        let (cols, rows, u, v) = cell_under(self.width, self.height, u, v);
        cell_height(|c, r| self.at(c, r), cols, rows, u, v)
    }

    /// Whether the ray from the surface point at (u, v) toward a sun in direction `sun` meets
    /// the surface again, by a walk through the maximum mipmap: O(log cells) where the
    /// terrain stays below the ray.
    pub fn in_shadow(&self, u: f64, v: f64, sun: DVec3) -> bool {
        self.blocked_toward(u, v, sun, f64::INFINITY)
    }

    /// Whether the surface stands between the surface point at (u, v) and a light `distance`
    /// metres away in direction `dir` (a unit vector): [`Self::in_shadow`] for a point light.
    pub fn blocked_toward(&self, u: f64, v: f64, dir: DVec3, distance: f64) -> bool {
        let mut track = self.track(u, v, &SunTrack::new(dir, self.cell_size));
        // The track's parameter is metres of ground.
        track.reach = track.reach.min(distance * dir.x.hypot(dir.y));
        self.pyramid.walk(
            &track,
            GRAZE,
            false,
            |cols, rows, step| self.prefetch_corners(corner_lines(cols, rows, step)),
            |block| self.blocked_in(&track, block),
        )
    }

    /// [`Self::in_shadow`] by a walk across every cell the ray crosses until it leaves the
    /// grid or rises above the highest sample: the definition the pyramid's walk is checked
    /// against, its cost the shadow's reach in cells.
    pub fn in_shadow_cell_by_cell(&self, u: f64, v: f64, sun: DVec3) -> bool {
        let t = self.track(u, v, &SunTrack::new(sun, self.cell_size));
        let mut columns = Crossings::new(t.u0, t.du);
        let mut rows = Crossings::new(t.v0, t.dv);
        let mut diagonals = Crossings::new(t.u0 - t.v0, t.du - t.dv);
        loop {
            let (sc, sr, sd) = (columns.next(), rows.next(), diagonals.next());
            let s = sc.min(sr).min(sd);
            if s > t.reach {
                return false;
            }
            let (u, v) = (t.u0 + s * t.du, t.v0 + s * t.dv);
            let terrain = if s == sc {
                columns.advance();
                Some(self.on_column(u, v))
            } else if s == sr {
                rows.advance();
                Some(self.on_row(u, v))
            } else {
                diagonals.advance();
                self.on_diagonal(u, v)
            };
            if terrain.is_some_and(|z| z > t.z0 + s * t.rise + GRAZE) {
                return true;
            }
        }
    }

    /// The ray from the surface at (u, v) (clamped into the grid) along `sun`, to where it
    /// leaves the grid or rises above every sample.
    fn track(&self, u: f64, v: f64, t: &SunTrack) -> Track {
        let (umax, vmax) = ((self.width - 1) as f64, (self.height - 1) as f64);
        let (u0, v0) = (u.clamp(0.0, umax), v.clamp(0.0, vmax));
        let z0 = self.height(u0, v0);
        let above_all = if t.rise > 0.0 {
            (self.pyramid.highest() - z0) / t.rise
        } else {
            f64::INFINITY
        };
        Track {
            u0,
            v0,
            z0,
            du: t.du,
            dv: t.dv,
            rise: t.rise,
            reach: beyond(u0, t.du, umax)
                .min(beyond(v0, t.dv, vmax))
                .min(above_all),
        }
    }

    /// Whether the ray meets the surface at a line crossing inside `block`.
    fn blocked_in(&self, t: &Track, block: Block) -> bool {
        let counts = |s: f64| s > 0.0 && s <= t.reach && s >= block.s_in && s <= block.s_out;
        let above = |s: f64, z: f64| z > t.z0 + s * t.rise + GRAZE;
        if t.du != 0.0 {
            for k in block.cols.0..=block.cols.1 {
                let s = (k as f64 - t.u0) / t.du;
                if counts(s) && above(s, self.on_column(t.u0 + s * t.du, t.v0 + s * t.dv)) {
                    return true;
                }
            }
        }
        if t.dv != 0.0 {
            for k in block.rows.0..=block.rows.1 {
                let s = (k as f64 - t.v0) / t.dv;
                if counts(s) && above(s, self.on_row(t.u0 + s * t.du, t.v0 + s * t.dv)) {
                    return true;
                }
            }
        }
        let rate = t.du - t.dv;
        if rate != 0.0 {
            let (lo, hi) = (
                block.cols.0 as isize - block.rows.1 as isize,
                block.cols.1 as isize - block.rows.0 as isize,
            );
            for k in lo..=hi {
                let s = (k as f64 - (t.u0 - t.v0)) / rate;
                if counts(s)
                    && self
                        .on_diagonal(t.u0 + s * t.du, t.v0 + s * t.dv)
                        .is_some_and(|z| above(s, z))
                {
                    return true;
                }
            }
        }
        false
    }

    /// The surface's height where the ray crosses a column line at (u, v).
    #[inline]
    fn on_column(&self, u: f64, v: f64) -> f64 {
        let k = (u.round() as usize).min(self.width - 1);
        let j = (v.floor() as usize).min(self.height - 2);
        let f = (v - j as f64).clamp(0.0, 1.0);
        self.at(k, j) + f * (self.at(k, j + 1) - self.at(k, j))
    }

    /// The surface's height where the ray crosses a row line at (u, v).
    #[inline]
    fn on_row(&self, u: f64, v: f64) -> f64 {
        let k = (v.round() as usize).min(self.height - 1);
        let i = (u.floor() as usize).min(self.width - 2);
        let f = (u - i as f64).clamp(0.0, 1.0);
        self.at(i, k) + f * (self.at(i + 1, k) - self.at(i, k))
    }

    /// The surface's height where the ray crosses a cell diagonal at (u, v), on the diagonal
    /// u - v = k of cell (i, i - k); None where that line only touches the grid at a corner
    /// sample, which the column and row crossings see.
    #[inline]
    fn on_diagonal(&self, u: f64, v: f64) -> Option<f64> {
        let (w, h) = (self.width as isize, self.height as isize);
        let k = (u - v).round() as isize;
        let (lo, hi) = (k.max(0), (w - 2).min(h - 2 + k));
        if lo > hi {
            return None;
        }
        let i = (u.floor() as isize).clamp(lo, hi);
        let j = (i - k) as usize;
        let i = i as usize;
        let f = (u - i as f64).clamp(0.0, 1.0);
        Some(self.at(i, j) + f * (self.at(i + 1, j + 1) - self.at(i, j)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::angles::direction as sun_direction;

    #[test]
    fn a_block_is_cut_every_step_and_its_last_cell_short() {
        assert_eq!(block_lines((0, 8), 4), ([0, 4, 8], 3));
        assert_eq!(block_lines((8, 14), 4), ([8, 12, 14], 3));
        assert_eq!(block_lines((8, 10), 4), ([8, 10, 10], 2));
        assert_eq!(block_lines((6, 8), 1), ([6, 7, 8], 3));
        assert_eq!(block_lines((6, 7), 1), ([6, 7, 7], 2));
    }

    /// A wall one cell thick across the middle of a flat grid, `high` metres tall.
    fn wall(w: usize, h: usize, high: f32) -> Dem {
        let heights = (0..w * h)
            .map(|i| if i % w == w / 2 { high } else { 0.0 })
            .collect();
        Dem::from_heights(w, h, heights, [10.0, 10.0])
    }

    #[test]
    fn a_wall_casts_a_shadow_as_long_as_its_height_over_the_tangent() {
        // A 35 m wall at column 10 and a sun in the east at 45 degrees: the shadow reaches
        // 35 m (3.5 cells) west of the wall's top, so u = 7, 8, 9 are dark and u = 6 is lit.
        let dem = wall(21, 5, 35.0);
        let tin = SampleGrid::new(&dem, 1.0);
        let sun = sun_direction(90.0, 45.0);
        let dark: Vec<bool> = (0..21).map(|u| tin.in_shadow(u as f64, 2.0, sun)).collect();
        assert_eq!(
            &dark[5..12],
            &[false, false, true, true, true, false, false]
        );
        // East of the wall, facing the sun, everything is lit.
        assert!(!dark[11..].iter().any(|d| *d));
        // At 60 degrees it reaches 35 / tan 60 = 20.2 m: from u = 7.98 to the wall.
        let high_sun = sun_direction(90.0, 60.0);
        assert!(tin.in_shadow(8.0, 2.0, high_sun) && !tin.in_shadow(7.95, 2.0, high_sun));
    }

    #[test]
    fn a_slope_steeper_than_the_sun_shades_itself() {
        // A plane rising 1 m per 10 m cell toward the north: 5.7 degrees.
        let heights = (0..100).map(|i| (9 - i / 10) as f32).collect();
        let dem = Dem::from_heights(10, 10, heights, [10.0, 10.0]);
        let tin = SampleGrid::new(&dem, 1.0);
        assert!(tin.in_shadow(4.5, 5.5, sun_direction(0.0, 5.0)));
        assert!(!tin.in_shadow(4.5, 5.5, sun_direction(0.0, 6.0)));
        // Facing away from a southern sun the slope is lit at any altitude.
        assert!(!tin.in_shadow(4.5, 5.5, sun_direction(180.0, 1.0)));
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

    /// Every front face the ray meets, nearest first: the definition [`SampleGrid::first_hit`]'s
    /// walk is checked against.
    fn brute_force(tin: &SampleGrid, ray: &Ray) -> Option<f64> {
        let mut nearest: Option<f64> = None;
        for j in 0..tin.height - 1 {
            for i in 0..tin.width - 1 {
                let [a, b, c, d] =
                    [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)].map(|(c, r)| tin.corner(c, r));
                for corners in [[a, d, c], [a, c, b]] {
                    if let Some(t) = ray_triangle(corners, ray, (0.0, f64::INFINITY), false) {
                        nearest = Some(nearest.map_or(t, |n: f64| n.min(t)));
                    }
                }
            }
        }
        nearest
    }

    /// Random heights of 0 to 100 m.
    fn random_heights(n: usize, seed: u32) -> Vec<f32> {
        let mut state = seed;
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state % 10_000) as f32 / 100.0
            })
            .collect()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

        #[test]
        fn the_pyramids_first_hit_is_the_nearest_of_every_triangle(
            cols in 2usize..40,
            rows in 2usize..40,
            seed in 1u32..u32::MAX,
            eye in (-1.5f64..1.5, -1.5f64..1.5, 0.0f64..3.0),
            look in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..0.3),
            cell in proptest::sample::select(vec![[30.0, 30.0], [68.5, 92.6], [1.0, 3.0]]),
            scale in proptest::sample::select(vec![1.0, 2.5, 0.3]),
        ) {
            let dem = Dem::from_heights(cols, rows, random_heights(cols * rows, seed), cell);
            let tin = SampleGrid::new(&dem, scale);
            // The eye anywhere over the grid and a little beyond it, up to three times the
            // grid's width above it.
            let (half_w, half_h) = (cols as f64 * cell[0] / 2.0, rows as f64 * cell[1] / 2.0);
            let origin = DVec3::new(eye.0 * half_w, eye.1 * half_h, eye.2 * 2.0 * half_w.max(half_h));
            let dir = DVec3::new(look.0, look.1, look.2).normalize_or(DVec3::NEG_Z);
            let ray = Ray { origin, dir };
            let walked = tin.first_hit(&ray, None).map(|h| h.t);
            let every = brute_force(&tin, &ray);
            match (walked, every) {
                (Some(a), Some(b)) => proptest::prop_assert!((a - b).abs() <= 1e-9 * b.max(1.0), "{a} {b}"),
                (a, b) => proptest::prop_assert_eq!(a, b),
            }
            if let Some(hit) = tin.first_hit(&ray, None) {
                // The hit lies on its own triangle, over the cell it names.
                let p = origin + dir * hit.t;
                let (u, v) = tin.sample_position(p);
                proptest::prop_assert!((u - hit.cell.0 as f64) > -1e-6 && (u - hit.cell.0 as f64) < 1.0 + 1e-6);
                proptest::prop_assert!((v - hit.cell.1 as f64) > -1e-6 && (v - hit.cell.1 as f64) < 1.0 + 1e-6);
                proptest::prop_assert!((tin.height(u, v) - p.z).abs() < 1e-6 * p.z.abs().max(1.0));
            }
        }

        /// Watertight at every level: coarser cells stand in for the samples at random
        /// distances, and a ray from above every sample (over the grid) toward a point below
        /// every sample cannot pass through the seams between levels without meeting the
        /// surface.
        #[test]
        fn a_ray_into_the_ground_meets_it_at_any_footprint(
            cols in 2usize..48,
            rows in 2usize..48,
            seed in 1u32..u32::MAX,
            eye in (-0.99f64..0.99, -0.99f64..0.99, 0.2f64..3.0),
            target in (0.0f64..1.0, 0.0f64..1.0),
            error_px in 0.05f64..50.0,
            cell in proptest::sample::select(vec![[30.0, 30.0], [68.5, 92.6], [1.0, 3.0]]),
        ) {
            let dem = Dem::from_heights(cols, rows, random_heights(cols * rows, seed), cell);
            let tin = SampleGrid::new(&dem, 1.0);
            // The samples span half_u cells either side of the centre.
            let (half_u, half_v) = ((cols - 1) as f64 / 2.0, (rows - 1) as f64 / 2.0);
            let (half_w, half_h) = (half_u * cell[0], half_v * cell[1]);
            let origin = DVec3::new(
                eye.0 * half_w,
                eye.1 * half_h,
                100.0 + eye.2 * 2.0 * half_w.max(half_h),
            );
            let view = View::perspective(origin, DVec3::new(0.0, 0.0, 50.0), 1.0, 0.01, 64, 64)
                .expect("a view");
            let footprint = Footprint::of(&view, cell, error_px);
            let (u, v) = (target.0 * (cols - 1) as f64, target.1 * (rows - 1) as f64);
            let below = DVec3::new((u - half_u) * cell[0], (half_v - v) * cell[1], -1.0);
            let ray = Ray { origin, dir: (below - origin).normalize() };
            let hit = tin.first_hit(&ray, Some(&footprint));
            proptest::prop_assert!(hit.is_some(), "slipped through");
            let hit = hit.unwrap();
            proptest::prop_assert!(hit.t <= (below - origin).length() + 1e-6);
            // The point is on the samples' own surface, straight under or over the ray.
            let on_ray = origin + ray.dir * hit.t;
            proptest::prop_assert!(on_ray.truncate().distance(hit.point.truncate()) < 1e-6 * hit.t.max(1.0));
            let (hu, hv) = tin.sample_position(hit.point);
            proptest::prop_assert!((tin.height(hu, hv) - hit.point.z).abs() < 1e-6 * hit.point.z.abs().max(1.0));
        }
    }

    /// Samples a side of the grids seen from afar: 257, of 10 m.
    const FAR_GRID: usize = 257;

    /// A grid of [`FAR_GRID`]^2 samples 10 m apart, sample k (row-major) at `height(k)`.
    fn far_grid(height: impl Fn(usize) -> f32) -> Dem {
        let heights = (0..FAR_GRID * FAR_GRID).map(height).collect();
        Dem::from_heights(FAR_GRID, FAR_GRID, heights, [10.0, 10.0])
    }

    /// An 80 x 60 view at f = 1 from `eye` toward the grid's centre at height `z`.
    fn far_view(eye: DVec3, z: f64) -> View {
        View::perspective(eye, DVec3::new(0.0, 0.0, z), 1.0, 0.01, 80, 60).expect("a view")
    }

    #[test]
    fn coarser_cells_of_a_plane_are_the_plane() {
        // z = 0.3 u - 0.2 v + 40 on a 257 x 257 grid of 10 m cells, seen from 4 to 8 km, where
        // cells of 2 and 4 samples stand in: every hit is where the samples' own triangles
        // put it.
        let w = FAR_GRID;
        let dem = far_grid(|i| 0.3 * (i % w) as f32 - 0.2 * (i / w) as f32 + 40.0);
        let tin = SampleGrid::new(&dem, 1.0);
        let view = far_view(DVec3::new(-4000.0, -3000.0, 2500.0), 40.0);
        let footprint = Footprint::of(&view, dem.cell_size, 0.5);
        let (mut seen, mut farthest) = (0, 0.0f64);
        for y in 0..60 {
            for x in 0..80 {
                let ray = view.ray(x as f64 + 0.5, y as f64 + 0.5);
                let exact = tin.first_hit(&ray, None);
                let stood_in = tin.first_hit(&ray, Some(&footprint));
                match (exact, stood_in) {
                    (Some(a), Some(b)) => {
                        assert!(a.point.distance(b.point) < 1e-3, "{x} {y}: {a:?} {b:?}");
                        seen += 1;
                        farthest = farthest.max(a.t);
                    }
                    (a, b) => assert_eq!(a, b, "{x} {y}"),
                }
            }
        }
        assert!(farthest > footprint.depth_from[2], "{farthest}");
        assert!(seen > 500, "{seen}");
    }

    #[test]
    fn a_wall_narrower_than_a_pixel_stays_in_view() {
        // A wall one sample thick and 600 m tall on flat ground (257 x 257 samples of 10 m),
        // seen broadside from 5 to 6 km, where a pixel spans 60 m and cells of 2 samples
        // would stand in: it stands on an odd column, between their corners, so they alone
        // would cut it off.
        let w = FAR_GRID;
        let wall = |k: usize| k % w == 127 && (78..178).contains(&(k / w));
        let dem = far_grid(|k| if wall(k) { 600.0 } else { 0.0 });
        let tin = SampleGrid::new(&dem, 1.0);
        let view = far_view(DVec3::new(-5500.0, 0.0, 2500.0), 300.0);
        let footprint = Footprint::of(&view, dem.cell_size, 0.5);
        assert!(footprint.depth_from[1] < 5000.0);
        let on_wall = |footprint: Option<&Footprint>| {
            let mut seen = 0;
            for y in 0..60 {
                for x in 0..80 {
                    let ray = view.ray(x as f64 + 0.5, y as f64 + 0.5);
                    let hit = tin.first_hit(&ray, footprint);
                    seen += usize::from(hit.is_some_and(|hit| hit.point.z > 10.0));
                }
            }
            seen
        };
        let (exact, stood_in) = (on_wall(None), on_wall(Some(&footprint)));
        assert!(exact > 20, "{exact}");
        assert!(stood_in * 10 >= exact * 9, "{stood_in} of {exact}");
    }

    #[test]
    fn a_pixel_covers_a_cell_of_2_to_the_k_samples_from_a_depth_that_doubles_with_k() {
        // 1000 pixels across at f = 1: a pixel spans depth / 1000 metres. Cells of 20 m (the
        // larger side) at most half a pixel wide: from 40 km on.
        let view = View::perspective(DVec3::ZERO, DVec3::X, 1.0, 0.01, 1000, 500).expect("a view");
        let footprint = Footprint::of(&view, [10.0, 20.0], 0.5);
        assert!((footprint.depth_from[0] - 40e3).abs() < 1e-6);
        assert!((footprint.depth_from[3] - 320e3).abs() < 1e-6);
        // Along a ray 60 degrees off the line of sight, depth grows half as fast.
        let ray = Ray {
            origin: DVec3::ZERO,
            dir: DVec3::new(0.5, 0.75f64.sqrt(), 0.0),
        };
        let mut out = [0.0; COARSE_LEVELS];
        let along = footprint.along(&ray, 2, &mut out);
        assert_eq!(along.len(), 2);
        assert!((along[1] - 160e3).abs() < 1e-6);
    }

    #[test]
    fn a_ray_straight_down_meets_the_surface_at_its_height() {
        let dem = wall(21, 5, 35.0);
        let tin = SampleGrid::new(&dem, 2.0);
        // Over the wall's top (column 10, x = 0) and beside it.
        for (x, z) in [(0.0, 70.0), (-25.0, 0.0), (5.0, 35.0)] {
            let ray = Ray {
                origin: DVec3::new(x, 0.0, 500.0),
                dir: DVec3::NEG_Z,
            };
            let hit = tin.first_hit(&ray, None).expect("the surface is below");
            assert!((500.0 - hit.t - z).abs() < 1e-9, "{x}: {}", 500.0 - hit.t);
        }
        // Looking up, or from beyond the grid away from it, nothing.
        let up = Ray {
            origin: DVec3::new(0.0, 0.0, 500.0),
            dir: DVec3::Z,
        };
        assert_eq!(tin.first_hit(&up, None), None);
        let away = Ray {
            origin: DVec3::new(500.0, 0.0, 10.0),
            dir: DVec3::X,
        };
        assert_eq!(tin.first_hit(&away, None), None);
    }
}
