//! Level of detail for flat ground. A block of the mesh whose vertices all lie at one height
//! (sea, lakes, plains whose heights are stored as whole metres) is drawn by the eye pass as a
//! fan of `4 * BLOCK - 2` triangles instead of its `2 * BLOCK^2`. The fan runs from one corner
//! through every vertex of the block's rim, so each rim edge is the very edge of the
//! neighbouring cell, snapped alike, and no crack can open between them (the fan's triangles
//! along the two rims through its corner have no area in space, only the sliver that snapping
//! leaves). The G-buffer then finds the mesh's own triangle under each pixel, so nothing after
//! the eye pass changes.

use glam::Vec3;
use rayon::prelude::*;

/// Cells per side of a block.
pub const BLOCK: usize = 16;
/// Triangles in the fan of one block.
pub const FAN_TRIANGLES: usize = 4 * BLOCK - 2;
/// Heights (in metres, before exaggeration) that differ by no more than this are one height:
/// the B-spline reproduces a constant only up to rounding.
const TOLERANCE: f64 = 1e-4;

/// Which blocks of a mesh's grid are flat.
#[derive(Clone, Debug, Default)]
pub struct FlatBlocks {
    /// Whole blocks per grid row and per column (a partial block at an edge is never flat).
    across: usize,
    down: usize,
    flat: Vec<bool>,
    /// Flat blocks in all.
    pub count: usize,
}

impl FlatBlocks {
    /// The flat blocks of a `cols` x `rows` grid of vertices whose heights were scaled by
    /// `exaggeration`.
    pub fn find(cols: usize, rows: usize, positions: &[Vec3], exaggeration: f64) -> FlatBlocks {
        let (across, down) = (
            cols.saturating_sub(1) / BLOCK,
            rows.saturating_sub(1) / BLOCK,
        );
        let flat: Vec<bool> = (0..across * down)
            .into_par_iter()
            .map(|b| {
                let (i0, j0) = ((b % across) * BLOCK, (b / across) * BLOCK);
                let z0 = positions[j0 * cols + i0].z;
                // A few units in the last place too: f32 heights of thousands of metres.
                let tolerance =
                    (TOLERANCE * exaggeration.abs()) as f32 + z0.abs() * 4.0 * f32::EPSILON;
                (j0..=j0 + BLOCK).all(|j| {
                    let row = j * cols + i0;
                    positions[row..=row + BLOCK]
                        .iter()
                        .all(|p| (p.z - z0).abs() <= tolerance)
                })
            })
            .collect();
        let count = flat.iter().filter(|f| **f).count();
        FlatBlocks {
            across,
            down,
            flat,
            count,
        }
    }

    /// The flat block that holds grid cell (i, j), if any.
    #[inline]
    pub fn block_of_cell(&self, i: usize, j: usize) -> Option<usize> {
        let (bi, bj) = (i / BLOCK, j / BLOCK);
        if bi >= self.across || bj >= self.down {
            return None;
        }
        let b = bj * self.across + bi;
        self.flat[b].then_some(b)
    }

    /// Grid cell (column, row) at the north-west corner of block `b`.
    #[inline]
    pub fn origin(&self, b: usize) -> (usize, usize) {
        ((b % self.across) * BLOCK, (b / self.across) * BLOCK)
    }

    /// Triangle k of block `b`'s fan, as vertex indices of a grid `cols` vertices wide,
    /// counter-clockwise seen from above like the mesh's own triangles: from the north-west
    /// corner to the k-th pair of neighbouring vertices on the rim, which runs south down the
    /// west side, east along the south side, north up the east side and west along the north
    /// side back toward the corner.
    #[inline]
    pub fn fan_triangle(&self, b: usize, k: usize, cols: usize) -> [u32; 3] {
        let (i0, j0) = self.origin(b);
        let vertex = |(i, j): (usize, usize)| ((j0 + j) * cols + i0 + i) as u32;
        // Rim vertex r, counted from the corner, as (east, south) offsets in the block.
        let rim = |r: usize| match r / BLOCK {
            0 => (0, r),
            1 => (r - BLOCK, BLOCK),
            2 => (BLOCK, 3 * BLOCK - r),
            _ => (4 * BLOCK - r, 0),
        };
        [vertex((0, 0)), vertex(rim(k + 1)), vertex(rim(k + 2))]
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
    pub fn blocks(&self) -> usize {
        self.across * self.down
    }

    /// Cells of the grid that lie in flat blocks.
    pub fn cells(&self) -> usize {
        self.count * BLOCK * BLOCK
    }
}

/// The mesh triangle of cell (i, j) under a point at (fu, fv) within it (fractions of the cell
/// east and south of its north-west corner): 0 or 1, as in `Mesh::cell_triangles`.
#[inline]
pub fn half_of_cell(fu: f64, fv: f64) -> usize {
    // Triangle 0 holds the north-west, south-west and south-east corners.
    if fv >= fu { 0 } else { 1 }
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
        // 2 x 2 blocks of 8 cells and a partial one; a bump in the south-east block.
        let (cols, rows) = (2 * BLOCK + 4, 2 * BLOCK + 1);
        let bump = (BLOCK + 3, BLOCK + 5);
        let positions = grid(cols, rows, |i, j| if (i, j) == bump { 1.0 } else { 0.0 });
        let blocks = FlatBlocks::find(cols, rows, &positions, 1.0);
        assert_eq!(blocks.count, 3);
        assert_eq!(blocks.block_of_cell(0, 0), Some(0));
        assert_eq!(blocks.block_of_cell(BLOCK + 1, 1), Some(1));
        assert_eq!(blocks.block_of_cell(BLOCK + 1, BLOCK + 1), None);
        assert_eq!(
            blocks.block_of_cell(2 * BLOCK + 1, 0),
            None,
            "partial block"
        );
    }

    #[test]
    fn a_fan_covers_its_block_once_with_the_mesh_winding() {
        let cols = BLOCK + 1;
        let positions = grid(cols, BLOCK + 1, |_, _| 0.0);
        let blocks = FlatBlocks::find(cols, BLOCK + 1, &positions, 1.0);
        let mut edges = std::collections::HashSet::new();
        let mut area = 0.0;
        for k in 0..FAN_TRIANGLES {
            let t = blocks.fan_triangle(0, k, cols);
            let [a, b, c] = t.map(|v| positions[v as usize]);
            let cross = (b - a).cross(c - a).z / 2.0;
            assert!(cross >= 0.0, "counter-clockwise from above");
            area += cross;
            edges.insert((t[1], t[2]));
        }
        assert!((area - (BLOCK * BLOCK) as f32).abs() < 1e-3);
        // Every edge of the rim's cells, but the two at the corner, is an edge of the fan.
        assert_eq!(edges.len(), 4 * BLOCK - 2);
        let v = |i: usize, j: usize| (j * cols + i) as u32;
        assert!(edges.contains(&(v(0, 1), v(0, 2))), "down the west side");
        assert!(
            edges.contains(&(v(BLOCK, 0), v(BLOCK - 1, 0))),
            "along the north side"
        );
    }

    #[test]
    fn each_half_of_a_cell_is_its_triangle() {
        assert_eq!(half_of_cell(0.1, 0.9), 0);
        assert_eq!(half_of_cell(0.9, 0.1), 1);
    }
}
