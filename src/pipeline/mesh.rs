//! The surface cut into triangles at a precision p (vertices per DEM cell along each axis:
//! 1 puts a vertex on every DEM sample, 0.25 on every fourth, 2 subdivides each cell).
//!
//! The mesh is a regular grid, so triangles are implicit: cell (i, j) of the grid holds
//! triangles 2k and 2k + 1, k = j * (cols - 1) + i, split along the same diagonal
//! everywhere and wound counter-clockwise seen from above.

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::accel::lod::{BLOCK, BLOCK_PRIMITIVES, Blocks, half_of_cell};
use crate::dem::Dem;
use crate::pipeline::surface::{Surface, SurfacePoint};

/// The most vertices a mesh may have; checked before allocating (24 bytes each).
pub const MAX_VERTICES: usize = 64 << 20;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("precision {precision} gives {cols} x {rows} vertices, more than the limit of {limit}")]
    TooManyVertices {
        precision: f64,
        cols: usize,
        rows: usize,
        limit: usize,
    },
    #[error("precision must be a positive number, got {0}")]
    BadPrecision(f64),
}

impl crate::stage::Bytes for Mesh {
    fn bytes(&self) -> usize {
        use crate::stage::bytes_of;
        bytes_of(&self.positions) + self.blocks.get().map_or(0, Blocks::bytes)
    }
}

#[derive(Clone, Debug)]
pub struct Mesh {
    /// Vertices per grid row (east-west) and per column (north-south).
    pub cols: usize,
    pub rows: usize,
    /// Positions in the scene's local frame (metres, origin at the DEM's centre, z exaggerated).
    pub positions: Vec<Vec3>,
    /// DEM samples between neighbouring vertices: [along u, along v].
    pub step: [f64; 2],
    /// Metres between neighbouring vertices: [along x, along y].
    pub spacing: [f64; 2],
    pub precision: f64,
    pub exaggeration: f64,
    /// Axis-aligned bounds of the positions.
    pub min: DVec3,
    pub max: DVec3,
    /// The steepest triangle's gradient (tan of its slope): a sun higher than this can cast
    /// no shadow on this mesh.
    pub max_slope: f64,
    /// Its blocks, which a rasterised pass may draw coarser (see `lod`): found on first use,
    /// as a mesh that only feeds the sun's sweep needs none.
    blocks: std::sync::OnceLock<Blocks>,
}

/// The most vertices a renderer's mesh takes by default (2896^2): a larger DEM is meshed at
/// the highest precision that fits, so that memory and the passes over every vertex stay
/// bounded whatever the DEM's size. Beyond it the mesh only feeds the sun's sweep, and this
/// many is about nine vertices a pixel at 1280 x 720: twice as many (4096^2) decided 0.309 %
/// of a 20000^2 DEM's terrain differently from the exact reference where this decides
/// 0.375 %, but made and touched twice the memory, and the first frame after the load took
/// 1.6 to 2.4 s where this takes 1.0 to 1.1 s.
pub const DEFAULT_VERTEX_BUDGET: usize = 1 << 23;

/// The highest precision no higher than `precision` at which a `width` x `height` surface
/// gives at most `budget` vertices (at least 2 x 2).
pub fn precision_within(width: usize, height: usize, precision: f64, budget: usize) -> f64 {
    let fits = |p: f64| vertex_count(width, p).saturating_mul(vertex_count(height, p)) <= budget;
    if !(precision.is_finite() && precision > 0.0) || fits(precision) {
        return precision;
    }
    // The vertex counts round, so start from the area's share and step down until they fit.
    let cells = (width.max(2) - 1) as f64 * (height.max(2) - 1) as f64;
    let mut p = (budget as f64 / cells).sqrt().min(precision);
    while !fits(p) && p > 1e-9 {
        p *= 0.999;
    }
    p
}

/// Vertices along an axis of `samples` DEM samples at precision p.
fn vertex_count(samples: usize, precision: f64) -> usize {
    if samples < 2 {
        return samples;
    }
    // The cast saturates at usize::MAX for an absurd precision, so the count saturates too
    // rather than wrapping.
    ((((samples - 1) as f64) * precision).round() as usize)
        .max(1)
        .saturating_add(1)
}

/// Where a mesh's heights come from.
#[derive(Clone, Copy)]
pub enum Heights<'a> {
    /// The B-spline surface, as the paper cuts it.
    Surface(&'a Surface),
    /// The DEM's samples themselves, by cubic convolution (Keys' kernel, GDAL's "cubic"),
    /// for a mesh that only feeds a sun's sweep where the rays from the eye and the sun meet
    /// the samples: sixteen samples read a vertex where the surface would decode sixteen
    /// coefficients. Like the surface it passes through the samples and keeps a ridge's
    /// crest between them, which straight lines between samples would cut, shortening the
    /// shadows it casts.
    Samples(&'a Dem),
}

/// The cubic convolution of `dem`'s samples at sample position (u, v) (Keys 1981, a = -1/2),
/// the edge samples repeated beyond the grid.
fn cubic_convolution(dem: &Dem, u: f64, v: f64) -> f64 {
    let weights = |t: f64| {
        let (t2, t3) = (t * t, t * t * t);
        [
            (-t3 + 2.0 * t2 - t) / 2.0,
            (3.0 * t3 - 5.0 * t2 + 2.0) / 2.0,
            (-3.0 * t3 + 4.0 * t2 + t) / 2.0,
            (t3 - t2) / 2.0,
        ]
    };
    let first = |x: f64, n: usize| (x.floor() as isize).clamp(0, n as isize - 1);
    let (i, j) = (first(u, dem.width), first(v, dem.height));
    let (wu, wv) = (weights(u - i as f64), weights(v - j as f64));
    let clamped = |k: isize, n: usize| k.clamp(0, n as isize - 1) as usize;
    let mut height = 0.0;
    for (b, wb) in wv.iter().enumerate() {
        let row = clamped(j - 1 + b as isize, dem.height) * dem.width;
        let mut across = 0.0;
        for (a, wa) in wu.iter().enumerate() {
            across += wa * dem.heights[row + clamped(i - 1 + a as isize, dem.width)] as f64;
        }
        height += wb * across;
    }
    height
}

impl Heights<'_> {
    fn size(&self) -> (usize, usize) {
        match self {
            Heights::Surface(s) => (s.width(), s.height()),
            Heights::Samples(d) => (d.width, d.height),
        }
    }

    fn cell_size(&self) -> [f64; 2] {
        match self {
            Heights::Surface(s) => s.cell_size,
            Heights::Samples(d) => d.cell_size,
        }
    }
}

impl Mesh {
    /// Samples `surface` at `precision` with heights scaled by `exaggeration`.
    pub fn build(surface: &Surface, precision: f64, exaggeration: f64) -> Result<Mesh, MeshError> {
        Mesh::of(Heights::Surface(surface), precision, exaggeration)
    }

    /// Cuts `heights` at `precision` with heights scaled by `exaggeration`.
    pub fn of(heights: Heights, precision: f64, exaggeration: f64) -> Result<Mesh, MeshError> {
        if !(precision.is_finite() && precision > 0.0) {
            return Err(MeshError::BadPrecision(precision));
        }
        let (w, h) = heights.size();
        let (cols, rows) = (
            vertex_count(w, precision.min(1e6)),
            vertex_count(h, precision.min(1e6)),
        );
        if cols.saturating_mul(rows) > MAX_VERTICES {
            return Err(MeshError::TooManyVertices {
                precision,
                cols,
                rows,
                limit: MAX_VERTICES,
            });
        }
        let step = [
            if cols > 1 {
                (w - 1) as f64 / (cols - 1) as f64
            } else {
                0.0
            },
            if rows > 1 {
                (h - 1) as f64 / (rows - 1) as f64
            } else {
                0.0
            },
        ];
        let [cx, cy] = heights.cell_size();
        let (half_u, half_v) = ((w.max(1) - 1) as f64 / 2.0, (h.max(1) - 1) as f64 / 2.0);
        let e = if exaggeration.is_finite() {
            exaggeration
        } else {
            1.0
        };
        // Vertex (i, j) sits at sample position (i, j) * step.
        let sample_at = |i: usize, j: usize| (i as f64 * step[0], j as f64 * step[1]);
        let position = |(u, v): (f64, f64), height: f64| {
            DVec3::new((u - half_u) * cx, (half_v - v) * cy, height * e).as_vec3()
        };
        // Shading takes its normals from the surface at each pixel's own point, so the
        // vertices need none.
        let mut positions = vec![Vec3::ZERO; cols * rows];
        let rows_of = positions.par_chunks_mut(cols.max(1)).enumerate();
        match heights {
            // Row by row through the surface's separable grid.
            Heights::Surface(surface) => {
                let grid = surface.grid(cols, rows);
                rows_of.for_each_init(
                    || (Vec::new(), vec![SurfacePoint::default(); cols]),
                    |(scratch, points), (j, row)| {
                        grid.row(j, false, scratch, points);
                        for (i, (point, p)) in points.iter().zip(row.iter_mut()).enumerate() {
                            *p = position(sample_at(i, j), point.height);
                        }
                    },
                );
            }
            Heights::Samples(dem) => rows_of.for_each(|(j, row)| {
                for (i, p) in row.iter_mut().enumerate() {
                    let (u, v) = sample_at(i, j);
                    *p = position((u, v), cubic_convolution(dem, u, v));
                }
            }),
        }
        let (min, max) = positions
            .par_iter()
            .fold(
                || (DVec3::INFINITY, DVec3::NEG_INFINITY),
                |(lo, hi), p| (lo.min(p.as_dvec3()), hi.max(p.as_dvec3())),
            )
            .reduce(
                || (DVec3::INFINITY, DVec3::NEG_INFINITY),
                |a, b| (a.0.min(b.0), a.1.max(b.1)),
            );
        let (min, max) = if positions.is_empty() {
            (DVec3::ZERO, DVec3::ZERO)
        } else {
            (min, max)
        };
        let mut mesh = Mesh {
            cols,
            rows,
            positions,
            step,
            spacing: [step[0] * cx, step[1] * cy],
            precision,
            exaggeration: e,
            min,
            max,
            max_slope: 0.0,
            blocks: std::sync::OnceLock::new(),
        };
        // Compared squared, and from the faces' unnormalised normals: one root for the mesh.
        // Cell by cell along the rows, where triangle by triangle would divide its id.
        let steepest_squared = (0..rows.saturating_sub(1))
            .into_par_iter()
            .map(|j| {
                let mut steepest = 0.0f64;
                for i in 0..cols - 1 {
                    for corners in mesh.cell_triangles(i, j) {
                        let [a, b, c] = corners.map(|k| mesh.positions[k as usize].as_dvec3());
                        let n = (b - a).cross(c - a);
                        let (level, size) = (n.z * n.z, n.length_squared());
                        steepest = steepest.max(if size == 0.0 {
                            0.0 // no face, as a level one
                        } else if level < 1e-24 * size {
                            f64::INFINITY
                        } else {
                            (n.x * n.x + n.y * n.y) / level
                        });
                    }
                }
                steepest
            })
            .reduce(|| 0.0, f64::max);
        mesh.max_slope = steepest_squared.sqrt();
        Ok(mesh)
    }

    /// The mesh's blocks, found the first time they are asked for.
    pub fn blocks(&self) -> &Blocks {
        self.blocks
            .get_or_init(|| Blocks::find(self.cols, self.rows, &self.positions, self.exaggeration))
    }

    /// Its blocks where something has asked for them already.
    pub fn found_blocks(&self) -> Option<&Blocks> {
        self.blocks.get()
    }

    pub fn triangle_count(&self) -> usize {
        2 * self.cols.saturating_sub(1) * self.rows.saturating_sub(1)
    }

    /// The grid cell (column, row) that holds triangle `t`.
    #[inline]
    pub fn cell_of(&self, t: usize) -> (usize, usize) {
        let cell = t / 2;
        (cell % (self.cols - 1), cell / (self.cols - 1))
    }

    /// Vertex indices of triangle `t`, counter-clockwise seen from above.
    #[inline]
    pub fn triangle(&self, t: usize) -> [u32; 3] {
        let (i, j) = self.cell_of(t);
        self.cell_triangles(i, j)[t % 2]
    }

    /// The two triangles of grid cell (i, j): ids 2k and 2k + 1 for k = j * (cols - 1) + i.
    #[inline]
    pub fn cell_triangles(&self, i: usize, j: usize) -> [[u32; 3]; 2] {
        let a = (j * self.cols + i) as u32;
        let (b, c, d) = (a + 1, a + 1 + self.cols as u32, a + self.cols as u32);
        [[a, d, c], [a, c, b]]
    }

    #[inline]
    pub fn vertices(&self, t: usize) -> [DVec3; 3] {
        self.triangle(t)
            .map(|i| self.positions[i as usize].as_dvec3())
    }

    /// The DEM sample coordinates (u, v) of a point given by barycentric weights on triangle t.
    pub fn surface_param(&self, t: usize, bary: [f64; 3]) -> (f64, f64) {
        // The corners of the cell's triangles as offsets from its north-west vertex, in the
        // order of `cell_triangles`.
        const CORNERS: [[[f64; 2]; 3]; 2] = [
            [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
            [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0]],
        ];
        let (i, j) = self.cell_of(t);
        let (mut u, mut v) = (i as f64, j as f64);
        for (corner, b) in CORNERS[t % 2].iter().zip(bary) {
            u += b * corner[0];
            v += b * corner[1];
        }
        (u * self.step[0], v * self.step[1])
    }

    /// Triangle ids and the ids of blocks' coarser triangles after them: how many in all.
    pub fn primitive_count(&self) -> usize {
        self.triangle_count() + self.blocks().count() * BLOCK_PRIMITIVES
    }

    /// Id of triangle k of block b drawn coarser than the mesh.
    #[inline]
    pub fn block_primitive_id(&self, block: usize, k: usize) -> u32 {
        (self.triangle_count() + block * BLOCK_PRIMITIVES + k) as u32
    }

    /// The block whose coarser triangle id `id` is, or None for a triangle of the mesh.
    #[inline]
    pub fn block_of_primitive(&self, id: u32) -> Option<usize> {
        (id as usize)
            .checked_sub(self.triangle_count())
            .map(|k| k / BLOCK_PRIMITIVES)
    }

    /// Where a point of the local frame falls on the grid, in cells east and south of vertex
    /// (0, 0).
    #[inline]
    pub fn grid_position(&self, p: DVec3) -> (f64, f64) {
        let origin = self.positions.first().map_or(DVec3::ZERO, |v| v.as_dvec3());
        (
            (p.x - origin.x) / self.spacing[0].max(1e-300),
            (origin.y - p.y) / self.spacing[1].max(1e-300),
        )
    }

    /// The mesh's own triangle under a point of block `block` (the nearest in the block to
    /// a point beyond it).
    pub fn triangle_under(&self, block: usize, p: DVec3) -> usize {
        let (i0, j0) = self.blocks().origin(block);
        self.triangle_within(p, (i0, j0), (BLOCK, BLOCK))
    }

    /// The mesh's own triangle under a point (the nearest on the grid to a point beyond it).
    pub fn triangle_at(&self, p: DVec3) -> usize {
        self.triangle_within(p, (0, 0), (self.cols - 1, self.rows - 1))
    }

    /// The triangle under `p` among the `cells` from cell `first`, or the nearest of them.
    fn triangle_within(&self, p: DVec3, first: (usize, usize), cells: (usize, usize)) -> usize {
        let (u, v) = self.grid_position(p);
        // NaN (a degenerate ray) clamps to the first cell.
        let clamp = |x: f64, lo: usize, n: usize| (x - lo as f64).clamp(0.0, n as f64 - 1e-6);
        let (fu, fv) = (clamp(u, first.0, cells.0), clamp(v, first.1, cells.1));
        let (di, dj) = (fu as usize, fv as usize);
        let cell = (first.1 + dj) * (self.cols - 1) + first.0 + di;
        2 * cell + half_of_cell(fu - di as f64, fv - dj as f64)
    }

    /// The paper's per-triangle normal: the gradient from the differences of its corners.
    pub fn flat_normal(&self, t: usize) -> DVec3 {
        plane_normal(self.vertices(t))
    }

    /// Centre and radius of a sphere around every vertex.
    pub fn bounding_sphere(&self) -> (DVec3, f64) {
        let centre = (self.min + self.max) / 2.0;
        (centre, ((self.max - self.min).length() / 2.0).max(1e-3))
    }
}

/// The unit normal of a counter-clockwise triangle (up for one seen so from above).
#[inline]
pub fn plane_normal([a, b, c]: [DVec3; 3]) -> DVec3 {
    (b - a).cross(c - a).normalize_or(DVec3::Z)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::Dem;

    fn surface(w: usize, h: usize) -> Surface {
        let heights = (0..w * h).map(|i| (i % w) as f32 * 2.0).collect();
        Surface::fit(&Dem::from_heights(w, h, heights, [10.0, 20.0]))
    }

    #[test]
    fn a_mesh_through_the_samples_passes_through_them_and_keeps_their_planes() {
        // Random heights: at a whole step of 2 samples each vertex is its sample, exaggerated.
        let (w, h) = (9, 7);
        let heights: Vec<f32> = (0..w * h).map(|i| ((i * 37) % 97) as f32).collect();
        let dem = Dem::from_heights(w, h, heights.clone(), [10.0, 20.0]);
        let m = Mesh::of(Heights::Samples(&dem), 0.5, 1.5).unwrap();
        assert_eq!((m.cols, m.rows), (5, 4));
        for j in 0..m.rows {
            for i in 0..m.cols {
                let z = m.positions[j * m.cols + i].z;
                assert_eq!(z, heights[2 * j * w + 2 * i] * 1.5, "({i}, {j})");
            }
        }
        // A plane: at 0.4 vertices a cell (a step of 8/3 samples across) the vertices between
        // samples stay on it, the edges' too.
        let plane = |u: f64, v: f64| 3.0 * u - 2.0 * v + 50.0;
        let heights = (0..w * h).map(|k| plane((k % w) as f64, (k / w) as f64) as f32);
        let dem = Dem::from_heights(w, h, heights.collect(), [10.0, 20.0]);
        let m = Mesh::of(Heights::Samples(&dem), 0.4, 1.0).unwrap();
        assert!((m.step[0] - 8.0 / 3.0).abs() < 1e-12);
        for j in 0..m.rows {
            for i in 0..m.cols {
                let expect = plane(i as f64 * m.step[0], j as f64 * m.step[1]);
                let z = m.positions[j * m.cols + i].z as f64;
                assert!((z - expect).abs() < 1e-4, "({i}, {j}): {z} {expect}");
            }
        }
    }

    #[test]
    fn precision_sets_the_vertex_spacing() {
        let s = surface(9, 5);
        let m = Mesh::build(&s, 1.0, 1.0).unwrap();
        assert_eq!((m.cols, m.rows, m.triangle_count()), (9, 5, 2 * 8 * 4));
        let m = Mesh::build(&s, 0.25, 1.0).unwrap();
        assert_eq!((m.cols, m.rows), (3, 2));
        let m = Mesh::build(&s, 2.0, 1.0).unwrap();
        assert_eq!((m.cols, m.rows), (17, 9));
        assert!((m.min.x + 40.0).abs() < 1e-4 && (m.max.y - 40.0).abs() < 1e-4);
    }

    #[test]
    fn triangles_face_up_and_tile_each_cell() {
        let m = Mesh::build(&surface(4, 3), 1.0, 0.0).unwrap();
        for t in 0..m.triangle_count() {
            assert!(m.flat_normal(t).z > 0.999, "triangle {t} faces down");
        }
        let area: f64 = (0..m.triangle_count())
            .map(|t| {
                let [a, b, c] = m.vertices(t);
                (b - a).cross(c - a).length() / 2.0
            })
            .sum();
        assert!((area - 30.0 * 40.0).abs() < 1e-3);
    }

    #[test]
    fn a_precision_within_a_budget_is_the_highest_that_fits() {
        // 1201 x 1201 at precision 1 is 1,442,401 vertices.
        assert_eq!(precision_within(1201, 1201, 1.0, 1_442_401), 1.0);
        assert_eq!(
            precision_within(1201, 1201, 0.5, 1000),
            precision_within(1201, 1201, 1.0, 1000)
        );
        for budget in [4, 1000, 250_000, 1_000_000] {
            let p = precision_within(1201, 1201, 1.0, budget);
            let count = |p: f64| vertex_count(1201, p) * vertex_count(1201, p);
            assert!(count(p) <= budget, "{budget}: {}", count(p));
            // A step finer no longer fits: the largest that does, to a hundredth of a cell.
            assert!(count(p * 1.01 + 0.01 / 1200.0) > budget, "{budget}: {p}");
        }
    }

    #[test]
    fn absurd_precision_is_refused_before_allocating() {
        let s = surface(100, 100);
        assert!(matches!(
            Mesh::build(&s, 1e5, 1.0),
            Err(MeshError::TooManyVertices { .. })
        ));
        assert!(matches!(
            Mesh::build(&s, f64::NAN, 1.0),
            Err(MeshError::BadPrecision(_))
        ));
    }
}
