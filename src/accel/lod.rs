//! Level of detail for the eye pass: no more triangles than the image can resolve.
//!
//! The grid is cut into blocks of `BLOCK` x `BLOCK` cells. Each frame, a block lying so far
//! from the eye that a grid of every 2nd, 4th or 8th vertex would move none of its points by
//! more than the error allowed (in pixels) is drawn at that coarser stride, and a block at one
//! height (sea, lakes, plains stored in whole metres) at stride 16, whatever its distance.
//!
//! No crack can open between blocks drawn at different strides: each side of a block takes the
//! finer stride of the two blocks it joins, and a ring of triangles zips the block's coarse
//! inside to the vertices of its sides, so neighbours share every vertex of the side between
//! them and each of its edges, snapped alike. The G-buffer then finds the mesh's own triangle
//! under each pixel, so nothing after the eye pass changes but which pixels a silhouette
//! covers, by less than the error allowed.

use std::sync::OnceLock;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::pipeline::camera::{Ray, View, box_corners};

/// Cells per side of a block.
pub const BLOCK: usize = 16;
/// The most triangles a block is drawn with at a stride coarser than 1 (stride 2 with every
/// side at stride 1).
pub const BLOCK_PRIMITIVES: usize = 160;
/// Heights (in metres, before exaggeration) that differ by no more than this are one height:
/// the B-spline reproduces a constant only up to rounding.
const TOLERANCE: f64 = 1e-4;
/// Level L draws a block at a stride of 2^L cells.
const LEVELS: usize = 5;
/// The coarsest level for a block that is not flat: stride 8, a fan around its centre.
const COARSEST_UNEVEN: u8 = 3;
/// A flat block's level: stride 16, a fan from its north-west corner.
const FLAT: u8 = 4;

impl crate::stage::Bytes for Blocks {
    fn bytes(&self) -> usize {
        use crate::stage::bytes_of;
        bytes_of(&self.flat) + bytes_of(&self.coarse_error) + bytes_of(&self.z_range)
    }
}

/// What the blocks of a mesh's grid are like, found once per mesh.
#[derive(Clone, Debug, Default)]
pub struct Blocks {
    /// Whole blocks per grid row and per column (cells beyond them are always drawn whole).
    across: usize,
    down: usize,
    /// Whether the grid has cells east of and south of the whole blocks.
    ragged: [bool; 2],
    flat: Vec<bool>,
    /// Per block, the most any vertex lies above or below the grid of every 2nd, 4th and 8th
    /// vertex (metres, heights exaggerated).
    coarse_error: Vec<[f32; 3]>,
    /// Per block, its lowest and highest vertex.
    z_range: Vec<[f32; 2]>,
    /// Flat blocks in all.
    pub flat_count: usize,
}

impl Blocks {
    /// The blocks of a `cols` x `rows` grid of vertices whose heights were scaled by
    /// `exaggeration`.
    pub fn find(cols: usize, rows: usize, positions: &[Vec3], exaggeration: f64) -> Blocks {
        let (cells_x, cells_y) = (cols.saturating_sub(1), rows.saturating_sub(1));
        let (across, down) = (cells_x / BLOCK, cells_y / BLOCK);
        let found: Vec<(bool, [f32; 3], [f32; 2])> = (0..across * down)
            .into_par_iter()
            .map(|b| {
                let (i0, j0) = ((b % across) * BLOCK, (b / across) * BLOCK);
                let z = |i: usize, j: usize| positions[(j0 + j) * cols + i0 + i].z;
                let z0 = z(0, 0);
                // A few units in the last place too: f32 heights of thousands of metres.
                let tolerance =
                    (TOLERANCE * exaggeration.abs()) as f32 + z0.abs() * 4.0 * f32::EPSILON;
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                let mut coarse_error = [0.0f32; 3];
                for j in 0..=BLOCK {
                    for i in 0..=BLOCK {
                        let h = z(i, j);
                        (lo, hi) = (lo.min(h), hi.max(h));
                        for (level, error) in coarse_error.iter_mut().enumerate() {
                            let s = 2 << level;
                            // The coarse cell's two triangles split it as the mesh's cells.
                            let (ci, cj) = (
                                (i / s).min(BLOCK / s - 1) * s,
                                (j / s).min(BLOCK / s - 1) * s,
                            );
                            let (fu, fv) = ((i - ci) as f32 / s as f32, (j - cj) as f32 / s as f32);
                            let (nw, sw, se, ne) =
                                (z(ci, cj), z(ci, cj + s), z(ci + s, cj + s), z(ci + s, cj));
                            // Split along either diagonal: the ring that joins a block's
                            // inside to its sides splits its cells either way.
                            let along_mesh = if fv >= fu {
                                nw + (sw - nw) * fv + (se - sw) * fu
                            } else {
                                nw + (ne - nw) * fu + (se - ne) * fv
                            };
                            let across = if fu + fv <= 1.0 {
                                nw + (ne - nw) * fu + (sw - nw) * fv
                            } else {
                                se + (sw - se) * (1.0 - fu) + (ne - se) * (1.0 - fv)
                            };
                            let coarse = (h - along_mesh).abs().max((h - across).abs());
                            *error = error.max(coarse);
                        }
                    }
                }
                let flat = hi - z0 <= tolerance && z0 - lo <= tolerance;
                (flat, coarse_error, [lo, hi])
            })
            .collect();
        let flat: Vec<bool> = found.iter().map(|f| f.0).collect();
        Blocks {
            across,
            down,
            ragged: [cells_x % BLOCK != 0, cells_y % BLOCK != 0],
            flat_count: flat.iter().filter(|f| **f).count(),
            flat,
            coarse_error: found.iter().map(|f| f.1).collect(),
            z_range: found.iter().map(|f| f.2).collect(),
        }
    }

    /// The whole block that holds grid cell (i, j), if any.
    #[inline]
    pub fn block_of_cell(&self, i: usize, j: usize) -> Option<usize> {
        let (bi, bj) = (i / BLOCK, j / BLOCK);
        (bi < self.across && bj < self.down).then_some(bj * self.across + bi)
    }

    /// Whether all of block `b` lies at one height.
    #[inline]
    pub fn is_flat(&self, b: usize) -> bool {
        self.flat[b]
    }

    /// Grid cell (column, row) at the north-west corner of block `b`.
    #[inline]
    pub fn origin(&self, b: usize) -> (usize, usize) {
        ((b % self.across) * BLOCK, (b / self.across) * BLOCK)
    }

    /// The north-west, south-west and south-east corners of block `b` (vertex indices of a
    /// grid `cols` vertices wide), counter-clockwise from above.
    pub fn corners(&self, b: usize, cols: usize) -> [u32; 3] {
        let (i0, j0) = self.origin(b);
        let vertex = |i: usize, j: usize| (j * cols + i) as u32;
        [
            vertex(i0, j0),
            vertex(i0, j0 + BLOCK),
            vertex(i0 + BLOCK, j0 + BLOCK),
        ]
    }

    /// Blocks in all, flat or not.
    pub fn count(&self) -> usize {
        self.across * self.down
    }

    /// Cells of the grid that lie in flat blocks.
    pub fn flat_cells(&self) -> usize {
        self.flat_count * BLOCK * BLOCK
    }

    /// The level each block is drawn at in `view`: the coarsest whose error stays within
    /// `max_error_px` pixels where the block comes nearest the eye (flat blocks always at
    /// stride 16). `positions` are the mesh's, `cols` vertices a row.
    pub fn levels(
        &self,
        view: &View,
        max_error_px: f64,
        positions: &[Vec3],
        cols: usize,
    ) -> Levels {
        let near = view.near();
        // A vertical error moves a point across the image by its size over the pixel's
        // footprint, and by as much again times the point's offset from the line of sight
        // (its depth changes too): at most half the image's diagonal.
        let offset = view.footprint(1.0) * (view.width as f64).hypot(view.height as f64) / 2.0;
        let level: Vec<u8> = (0..self.count())
            .into_par_iter()
            .map(|b| {
                if self.flat[b] {
                    return FLAT;
                }
                let (i0, j0) = self.origin(b);
                let (nw, se) = (
                    positions[j0 * cols + i0],
                    positions[(j0 + BLOCK) * cols + i0 + BLOCK],
                );
                let [lo, hi] = self.z_range[b];
                let (lo, hi) = (Vec3::new(nw.x, se.y, lo), Vec3::new(se.x, nw.y, hi));
                let nearest = box_corners(lo.as_dvec3(), hi.as_dvec3())
                    .iter()
                    .map(|c| view.to_eye(*c).z)
                    .fold(f64::INFINITY, f64::min);
                // Reaching the near plane (or a NaN): every triangle.
                if nearest.is_nan() || nearest <= near {
                    return 0;
                }
                let pixels_per_metre = (1.0 + offset) / view.footprint(nearest);
                (1..=COARSEST_UNEVEN)
                    .rev()
                    .find(|l| {
                        self.coarse_error[b][*l as usize - 1] as f64 * pixels_per_metre
                            <= max_error_px
                    })
                    .unwrap_or(0)
            })
            .collect();
        Levels { level }
    }

    /// The levels of the four sides of block `b` (west, south, east, north): the finer of the
    /// two blocks each joins; cells beyond the whole blocks are drawn at level 0.
    fn side_levels(&self, levels: &Levels, b: usize) -> [u8; 4] {
        let own = levels.level[b];
        let (bi, bj) = (b % self.across, b / self.across);
        let neighbour = |di: isize, dj: isize, ragged: bool| -> u8 {
            let (ni, nj) = (bi as isize + di, bj as isize + dj);
            if ni < 0 || nj < 0 {
                own
            } else if ni as usize >= self.across || nj as usize >= self.down {
                if ragged { 0 } else { own }
            } else {
                own.min(levels.level[nj as usize * self.across + ni as usize])
            }
        };
        [
            neighbour(-1, 0, false),
            neighbour(0, 1, self.ragged[1]),
            neighbour(1, 0, self.ragged[0]),
            neighbour(0, -1, false),
        ]
    }

    /// The triangles of a coarse block `b` at `levels` as vertex indices of a grid `cols`
    /// vertices wide.
    pub fn triangles(
        &self,
        levels: &Levels,
        b: usize,
        cols: usize,
    ) -> impl Iterator<Item = [u32; 3]> {
        debug_assert!(levels.is_coarse(b));
        let (i0, j0) = self.origin(b);
        let pattern = pattern(levels.level[b], self.side_levels(levels, b));
        pattern
            .iter()
            .map(move |t| t.map(|[i, j]| ((j0 + j as usize) * cols + i0 + i as usize) as u32))
    }
}

/// The level of each block in one view.
#[derive(Clone, Debug, PartialEq)]
pub struct Levels {
    level: Vec<u8>,
}

impl Levels {
    /// Whether block `b` is drawn at a stride coarser than 1.
    #[inline]
    pub fn is_coarse(&self, b: usize) -> bool {
        self.level[b] > 0
    }

    /// Block `b`'s level: it is drawn at a stride of 2^level cells.
    pub fn level(&self, b: usize) -> u8 {
        self.level[b]
    }

    /// Blocks drawn at a stride coarser than 1.
    pub fn coarse(&self) -> usize {
        self.level.iter().filter(|l| **l > 0).count()
    }
}

/// Triangles in block coordinates: (east, south) vertex offsets from its north-west corner.
type Pattern = Vec<[[u8; 2]; 3]>;

/// The triangles of a block at `level` with its sides at `sides` (west, south, east, north;
/// none coarser than `level`), counter-clockwise seen from above like the mesh's own.
fn pattern(level: u8, sides: [u8; 4]) -> &'static [[[u8; 2]; 3]] {
    static PATTERNS: OnceLock<Vec<Pattern>> = OnceLock::new();
    let index = |level: usize, sides: [u8; 4]| {
        sides
            .iter()
            .fold(level, |code, side| code * LEVELS + *side as usize)
    };
    let patterns = PATTERNS.get_or_init(|| {
        let mut all = vec![Vec::new(); LEVELS.pow(5)];
        for level in 1..LEVELS as u8 {
            for sides in side_levels_up_to(level) {
                all[index(level as usize, sides)] = make_pattern(level, sides);
            }
        }
        all
    });
    &patterns[index(level as usize, sides)]
}

/// Every choice of levels for the four sides of a block at `level`, none coarser.
fn side_levels_up_to(level: u8) -> impl Iterator<Item = [u8; 4]> {
    (0..LEVELS.pow(4))
        .map(|code| std::array::from_fn(|k| ((code / LEVELS.pow(3 - k as u32)) % LEVELS) as u8))
        .filter(move |sides: &[u8; 4]| sides.iter().all(|s| *s <= level))
}

/// A closed loop of vertices around a square from `lo` to `hi`, counter-clockwise from above
/// starting at its north-west corner (south down the west side, east, north, west), each side
/// k at its own `steps[k]`, with each vertex's share of the way round.
fn square_loop(lo: u8, hi: u8, steps: [u8; 4]) -> Vec<([u8; 2], f64)> {
    let side = (hi - lo) as f64;
    let mut out = Vec::new();
    for (k, step) in steps.into_iter().enumerate() {
        for d in (0..hi - lo).step_by(step as usize) {
            let vertex = match k {
                0 => [lo, lo + d],
                1 => [lo + d, hi],
                2 => [hi, hi - d],
                _ => [hi - d, lo],
            };
            out.push((vertex, (k as f64 + d as f64 / side) / 4.0));
        }
    }
    out
}

fn make_pattern(level: u8, sides: [u8; 4]) -> Pattern {
    let block = BLOCK as u8;
    let stride = 1u8 << level;
    let outer = square_loop(0, block, sides.map(|s| 1 << s));
    let n = outer.len();
    let o = |k: usize| outer[k % n].0;
    if level >= FLAT {
        // No inside: a fan from the corner (its triangles along the corner's own two sides
        // have no area).
        return (1..n - 1).map(|k| [o(0), o(k), o(k + 1)]).collect();
    }
    if stride as usize * 2 == BLOCK {
        let centre = [block / 2; 2];
        return (0..n).map(|k| [o(k), o(k + 1), centre]).collect();
    }
    let inner = square_loop(stride, block - stride, [stride; 4]);
    let m = inner.len();
    let c = |k: usize| inner[k % m].0;
    let share = |ring: &[([u8; 2], f64)], k: usize| ring.get(k).map_or(1.0, |v| v.1);
    let mut triangles = Pattern::new();
    // Zip the two loops together, always stepping along the one that is further behind.
    let (mut i, mut k) = (0, 0);
    while i < n || k < m {
        if i < n && (k == m || share(&outer, i + 1) <= share(&inner, k + 1)) {
            triangles.push([o(i), o(i + 1), c(k)]);
            i += 1;
        } else {
            triangles.push([o(i), c(k + 1), c(k)]);
            k += 1;
        }
    }
    // The inside: whole coarse cells, split as the mesh's cells are.
    for cj in (stride..block - stride).step_by(stride as usize) {
        for ci in (stride..block - stride).step_by(stride as usize) {
            let (nw, sw, se, ne) = (
                [ci, cj],
                [ci, cj + stride],
                [ci + stride, cj + stride],
                [ci + stride, cj],
            );
            triangles.push([nw, sw, se]);
            triangles.push([nw, se, ne]);
        }
    }
    triangles
}

/// The mesh triangle of cell (i, j) under a point at (fu, fv) within it (fractions of the cell
/// east and south of its north-west corner): 0 or 1, as in `Mesh::cell_triangles`.
#[inline]
pub fn half_of_cell(fu: f64, fv: f64) -> usize {
    // Triangle 0 holds the north-west, south-west and south-east corners.
    if fv >= fu { 0 } else { 1 }
}

/// Where `ray`, through a pixel centre of `view`, sees a block drawn coarser than the mesh:
/// at the depth the eye pass stored, on the coarse triangle, so above or below the mesh by
/// no more than the error allowed.
pub fn seen_point(view: &View, ray: &Ray, nearness: f32) -> DVec3 {
    let depth = view.depth_of_nearness(nearness as f64);
    let along = ray.dir.dot(view.frame.forward);
    let t = depth / along;
    if t.is_finite() {
        ray.origin + ray.dir * t
    } else {
        ray.origin
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(cols: usize, rows: usize, z: impl Fn(usize, usize) -> f32) -> Vec<Vec3> {
        (0..cols * rows)
            .map(|k| {
                Vec3::new(
                    (k % cols) as f32,
                    -((k / cols) as f32),
                    z(k % cols, k / cols),
                )
            })
            .collect()
    }

    #[test]
    fn only_whole_blocks_at_one_height_are_flat() {
        // 2 x 2 blocks and a partial one; a bump in the south-east block.
        let (cols, rows) = (2 * BLOCK + 4, 2 * BLOCK + 1);
        let bump = (BLOCK + 3, BLOCK + 5);
        let positions = grid(cols, rows, |i, j| if (i, j) == bump { 1.0 } else { 0.0 });
        let blocks = Blocks::find(cols, rows, &positions, 1.0);
        assert_eq!(blocks.flat_count, 3);
        assert!(blocks.is_flat(0) && blocks.is_flat(1) && !blocks.is_flat(3));
        assert_eq!(blocks.block_of_cell(BLOCK + 1, BLOCK + 1), Some(3));
        assert_eq!(
            blocks.block_of_cell(2 * BLOCK + 1, 0),
            None,
            "partial block"
        );
        // The bump is one vertex off every coarse grid, by its whole height.
        assert_eq!(blocks.coarse_error[3], [1.0; 3]);
        assert_eq!(blocks.coarse_error[2], [0.0; 3]);
    }

    #[test]
    fn a_plane_at_a_slant_has_no_coarse_error() {
        let positions = grid(BLOCK + 1, BLOCK + 1, |i, j| 3.0 * i as f32 - 2.0 * j as f32);
        let blocks = Blocks::find(BLOCK + 1, BLOCK + 1, &positions, 1.0);
        assert!(!blocks.is_flat(0));
        assert!(blocks.coarse_error[0].iter().all(|e| *e < 1e-4));
    }

    /// Twice the signed area of a triangle in block coordinates, positive when it is
    /// counter-clockwise seen from above (south is +v).
    fn area2([a, b, c]: [[u8; 2]; 3]) -> i32 {
        let p = |v: [u8; 2]| (v[0] as i32, -(v[1] as i32));
        let ((ax, ay), (bx, by), (cx, cy)) = (p(a), p(b), p(c));
        (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    }

    #[test]
    fn every_pattern_covers_its_block_once_and_keeps_its_sides() {
        for level in 1..LEVELS as u8 {
            for sides in side_levels_up_to(level) {
                let triangles = pattern(level, sides);
                assert!(triangles.len() <= BLOCK_PRIMITIVES, "{level} {sides:?}");
                assert!(
                    triangles.iter().all(|t| area2(*t) >= 0),
                    "{level} {sides:?}"
                );
                let area: i32 = triangles.iter().map(|t| area2(*t)).sum();
                assert_eq!(area, 2 * (BLOCK * BLOCK) as i32, "{level} {sides:?}");
                // Points off every edge are covered by exactly one triangle.
                for (x, y) in [
                    (0.37, 0.61),
                    (7.13, 3.77),
                    (15.9, 15.3),
                    (8.51, 8.23),
                    (0.07, 12.4),
                ] {
                    let inside = |t: &[[u8; 2]; 3]| {
                        (0..3).all(|e| {
                            let (a, b) = (t[e], t[(e + 1) % 3]);
                            let (ax, ay) = (a[0] as f64, -(a[1] as f64));
                            let (bx, by) = (b[0] as f64, -(b[1] as f64));
                            (bx - ax) * (-y - ay) - (by - ay) * (x - ax) > 0.0
                        })
                    };
                    let hits = triangles
                        .iter()
                        .filter(|t| area2(**t) > 0 && inside(t))
                        .count();
                    assert_eq!(hits, 1, "{level} {sides:?} at ({x}, {y})");
                }
                // Each side's edges are those of its own stride, so a neighbour with that
                // side's stride shares them.
                for (k, side) in sides.iter().enumerate() {
                    let step = 1u8 << side;
                    for d in (0..BLOCK as u8).step_by(step as usize) {
                        let b = BLOCK as u8;
                        let (p, q) = match k {
                            0 => ([0, d], [0, d + step]),
                            1 => ([d, b], [d + step, b]),
                            2 => ([b, b - d], [b, b - d - step]),
                            _ => ([b - d, 0], [b - d - step, 0]),
                        };
                        let has_edge = triangles
                            .iter()
                            .any(|t| (0..3).any(|e| t[e] == p && t[(e + 1) % 3] == q));
                        assert!(has_edge, "{level} {sides:?}: side {k} lacks {p:?}-{q:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_flat_block_among_flat_blocks_is_two_triangles() {
        assert_eq!(pattern(FLAT, [FLAT; 4]).len(), 2);
        assert_eq!(pattern(FLAT, [0; 4]).len(), 4 * BLOCK - 2);
        assert_eq!(pattern(1, [0; 4]).len(), BLOCK_PRIMITIVES);
    }

    #[test]
    fn each_half_of_a_cell_is_its_triangle() {
        assert_eq!(half_of_cell(0.1, 0.9), 0);
        assert_eq!(half_of_cell(0.9, 0.1), 1);
    }
}
