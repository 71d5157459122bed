//! The mean of the terrain's unit normals over each pixel's footprint: what lets a
//! single sample a pixel shade the relief as the eye sees it, the mean of the terrain under
//! the pixel, rather than one point of it drawn at random.
//!
//! Diffuse light is linear in the normal, so over a footprint the sun reaches whole, the mean
//! of n . l is the mean normal's dot l: the mean normal, not normalised, is the exact
//! prefilter of the diffuse term, as mipmapped normal maps are for textures. Where part of
//! the footprint faces away from the light, n . l is clamped at 0 there: the normals' second
//! moments (as LEAN mapping keeps them) give the spread of n . l for any light, and shading
//! takes the mean of its clamp. The mean's length, under 1 where the slopes vary, widens the
//! specular lobe (Toksvig).
//!
//! The moments' means over the DEM's cells, and over blocks of 2 x 2, 4 x 4, ... of them,
//! make a pyramid, a mipmap in f32 as a GPU would hold it. A pixel's footprint on the
//! terrain (by ray differentials against the plane of the surface there) is read as boxes
//! along its longer axis, each trilinearly from the levels of its size, as GPUs read a
//! texture anisotropically. (A summed-area table gives each box's exact mean, but needs f64,
//! which WGSL lacks, twice the bytes, and sixteen cells a box.)

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::dem::Dem;
use crate::pipeline::camera::{FootprintReach, View};
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::surface::Surface;
use crate::support::prefetch;

/// The most probes along a footprint's longer axis: a longer one is read blurrier across.
pub const MAX_PROBES: usize = 8;

/// The most texels the pyramid's finest level holds (0.8 GB with the coarser levels, and
/// within its share of the memory budget): a larger DEM's is made over blocks of 2 x 2,
/// 4 x 4, ... cells. A footprint narrower than a block reads the blocks' means, too smooth:
/// at 20000^2 blocks of 16 x 16 left the default 3.48 grey levels from the truth (8 x 8
/// samples), and 2.82 at 4 x 4 samples a pixel; blocks of 8 x 8, 2.67 and 1.23.
const MOST_TABLE_CELLS: usize = 1 << 24;

/// The bytes a cell of the finest level takes with its share of the coarser levels: 36, and
/// a third more.
pub const TABLE_CELL_BYTES: u64 = 48;

/// A normal's moments: n (x, y, z), then n n^T (xx, yy, zz, xy, xz, yz).
type Moments = [f64; 9];

fn moments(n: DVec3) -> Moments {
    [
        n.x,
        n.y,
        n.z,
        n.x * n.x,
        n.y * n.y,
        n.z * n.z,
        n.x * n.y,
        n.x * n.z,
        n.y * n.z,
    ]
}

/// The moments read over a footprint, in f32 as a GPU sums them: weighted means of a few
/// texels of f32 moments, at most 1 apiece.
type Sums = [f32; 9];

fn add(a: Moments, b: &Moments) -> Moments {
    std::array::from_fn(|k| a[k] + b[k])
}

/// The normals under a footprint: their mean (not normalised) and the second moments.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FootprintNormal {
    pub mean: Vec3,
    /// The mean of n n^T: xx, yy, zz, xy, xz, yz.
    pub second: [f32; 6],
}

impl FootprintNormal {
    /// A footprint of one normal. (The products of f32 values are exact in f64, so these
    /// are the f32 products.)
    pub fn of(n: Vec3) -> FootprintNormal {
        FootprintNormal::from_moments(&moments(n.as_dvec3()))
    }

    fn from_sums(m: &Sums) -> FootprintNormal {
        FootprintNormal {
            mean: Vec3::new(m[0], m[1], m[2]),
            second: std::array::from_fn(|k| m[k + 3]),
        }
    }

    fn from_moments(m: &Moments) -> FootprintNormal {
        FootprintNormal {
            mean: Vec3::new(m[0] as f32, m[1] as f32, m[2] as f32),
            second: std::array::from_fn(|k| m[k + 3] as f32),
        }
    }

    /// The variance of n . l over the footprint.
    pub fn variance_along(&self, l: Vec3) -> f32 {
        let [xx, yy, zz, xy, xz, yz] = self.second;
        let second = xx * l.x * l.x
            + yy * l.y * l.y
            + zz * l.z * l.z
            + 2.0 * (xy * l.x * l.y + xz * l.x * l.z + yz * l.y * l.z);
        (second - self.mean.dot(l).powi(2)).max(0.0)
    }

    fn lerp(self, other: FootprintNormal, t: f32) -> FootprintNormal {
        FootprintNormal {
            mean: self.mean.lerp(other.mean, t),
            second: std::array::from_fn(|k| {
                self.second[k] + (other.second[k] - self.second[k]) * t
            }),
        }
    }
}

pub struct MeanNormals {
    width: usize,
    height: usize,
    cell: [f64; 2],
    /// The finest level's texels are blocks of 2^base x 2^base of the DEM's cells.
    base: u32,
    /// The mean moments over each texel, finest first, each level's texel the mean of the
    /// (at most) 2 x 2 below it, down to one texel.
    levels: Vec<Level>,
}

/// A level of the pyramid: its texels' mean moments (n, then xx, yy, zz, xy, xz, yz), in
/// f32 (moments of unit vectors, whose means need no more), row by row.
pub struct Level {
    pub cols: usize,
    pub rows: usize,
    pub texels: Vec<[f32; 9]>,
}

impl crate::stage::Bytes for MeanNormals {
    fn bytes(&self) -> usize {
        self.levels
            .iter()
            .map(|l| crate::stage::bytes_of(&l.texels))
            .sum()
    }
}

impl MeanNormals {
    /// The pyramid of the normals of `dem` at `exaggeration`, in at most `most_bytes` (and
    /// 2^24 finest texels): of `surface`, its fit, where the finest level holds the DEM's
    /// own cells (each cell the mean of the surface's normals at its four Gauss points), else
    /// of the cells' mean slopes.
    pub fn build(dem: &Dem, surface: &Surface, exaggeration: f64, most_bytes: u64) -> MeanNormals {
        let [cells_x, cells_y] = [dem.width.max(2) - 1, dem.height.max(2) - 1];
        let most_cells = MOST_TABLE_CELLS.min((most_bytes / TABLE_CELL_BYTES) as usize);
        let mut base = 0;
        while base < 62 && (cells_x >> base).max(1) * (cells_y >> base).max(1) > most_cells {
            base += 1;
        }
        // The DEM's cells under texel i of a level of blocks `block` wide, along a side of n.
        let span = |i: usize, block: usize, n: usize| i * block..((i + 1) * block).min(n);
        let block = 1usize << base;
        let (cols, rows) = (cells_x.div_ceil(block), cells_y.div_ceil(block));
        let mut texels = vec![[0.0f32; 9]; cols * rows];
        texels
            .par_chunks_mut(cols.max(1))
            .enumerate()
            .for_each(|(j, row)| {
                for (i, texel) in row.iter_mut().enumerate() {
                    let mut sum = [0.0f64; 9];
                    for r in span(j, block, cells_y) {
                        for c in span(i, block, cells_x) {
                            sum = add(sum, &cell_moments(surface, dem, exaggeration, base, c, r));
                        }
                    }
                    let area = span(i, block, cells_x).len() * span(j, block, cells_y).len();
                    *texel = sum.map(|m| (m / area as f64) as f32);
                }
            });
        let mut levels = vec![Level { cols, rows, texels }];
        while let Some(below) = levels.last().filter(|l| l.cols > 1 || l.rows > 1) {
            // Each texel the mean of those below it, weighted by the cells each covers (a
            // texel cut by the DEM's edge covers fewer).
            let k = levels.len();
            let (below_block, block) = (
                1usize << (base as usize + k - 1),
                1usize << (base as usize + k),
            );
            let (cols, rows) = (below.cols.div_ceil(2), below.rows.div_ceil(2));
            let mut texels = vec![[0.0f32; 9]; cols * rows];
            texels
                .par_chunks_mut(cols)
                .enumerate()
                .for_each(|(j, row)| {
                    for (i, texel) in row.iter_mut().enumerate() {
                        let mut sum = [0.0f64; 9];
                        for bj in (2 * j)..(2 * j + 2).min(below.rows) {
                            for bi in (2 * i)..(2 * i + 2).min(below.cols) {
                                let cells = span(bi, below_block, cells_x).len()
                                    * span(bj, below_block, cells_y).len();
                                let m = &below.texels[bj * below.cols + bi];
                                for (s, m) in sum.iter_mut().zip(m) {
                                    *s += *m as f64 * cells as f64;
                                }
                            }
                        }
                        let area = span(i, block, cells_x).len() * span(j, block, cells_y).len();
                        *texel = sum.map(|m| (m / area as f64) as f32);
                    }
                });
            levels.push(Level { cols, rows, texels });
        }
        MeanNormals {
            width: dem.width,
            height: dem.height,
            cell: dem.cell_size,
            base,
            levels,
        }
    }

    /// Adds `weight` times the mean moments over the box of sample coordinates centred on
    /// (u, v) with half-sides (hu, hv) to `acc`: read, as a texture is, bilinearly (the
    /// edge's texels held beyond it) from the two levels whose texels are nearest the box's
    /// shorter half-side, so that the tent of a bilinear read spans the box across. (The
    /// probes along a footprint cut its longer side.) On the bundled tile's default frame,
    /// against 8 x 8 exact samples over the whole image, that read is 2.08 grey levels RMSE;
    /// levels by the longer half-side 2.18, by the whole longer side 3.33; the exact box
    /// means of a summed-area table 2.22.
    fn add_box_mean(&self, acc: &mut Sums, centre: (f64, f64), half: (f64, f64), weight: f32) {
        for (l, texels, weights) in self.box_reads(centre, half, weight).into_iter().flatten() {
            for (k, w) in texels.into_iter().zip(weights) {
                for (sum, m) in acc.iter_mut().zip(&self.levels[l].texels[k]) {
                    *sum += w * m;
                }
            }
        }
    }

    /// Asks for the texels [`Self::add_box_mean`] reads to be brought into the cache.
    fn prefetch_box(&self, centre: (f64, f64), half: (f64, f64)) {
        for (l, texels, _) in self.box_reads(centre, half, 1.0).iter().flatten() {
            for &k in texels {
                prefetch::run(&self.levels[*l].texels[k][..]);
            }
        }
    }

    /// The bilinear reads of [`Self::add_box_mean`]: of the finer level, and of the coarser
    /// where the box lies between the two.
    fn box_reads(
        &self,
        (u, v): (f64, f64),
        (hu, hv): (f64, f64),
        weight: f32,
    ) -> [Option<BilinearRead>; 2] {
        let finest = self.finest_texel();
        let shorter = hu.min(hv);
        // Within the finest texels (as nearly every footprint of a one-sample frame of a DEM
        // of the image's size): no level to choose. (A NaN side, of a degenerate box, reads
        // the finest level.)
        if shorter.is_nan() || shorter <= finest {
            return [Some(self.bilinear(0, finest, (u, v), weight)), None];
        }
        let top = (self.levels.len() - 1) as f64;
        let lod = (shorter / finest).log2().min(top);
        let level = lod as usize;
        let t = (lod - level as f64) as f32;
        let finer = self.bilinear(
            level,
            finest * (1u64 << level) as f64,
            (u, v),
            (1.0 - t) * weight,
        );
        let coarser = (t > 0.0).then(|| {
            self.bilinear(
                level + 1,
                finest * (2u64 << level) as f64,
                (u, v),
                t * weight,
            )
        });
        [Some(finer), coarser]
    }

    /// The four texels of `level`, each `size` samples wide, around (u, v) in sample
    /// coordinates, with their bilinear weights times `weight`.
    fn bilinear(&self, level: usize, size: f64, (u, v): (f64, f64), weight: f32) -> BilinearRead {
        let Level { cols, rows, .. } = self.levels[level];
        let at = |c: f64, n: usize| {
            let x = (c / size - 0.5).clamp(0.0, (n - 1) as f64);
            let i = (x as usize).min(n.saturating_sub(2));
            (i, (i + 1).min(n - 1), (x - i as f64) as f32)
        };
        let (i0, i1, fx) = at(u, cols);
        let (j0, j1, fy) = at(v, rows);
        (
            level,
            [
                j0 * cols + i0,
                j0 * cols + i1,
                j1 * cols + i0,
                j1 * cols + i1,
            ],
            [
                (1.0 - fx) * (1.0 - fy) * weight,
                fx * (1.0 - fy) * weight,
                (1.0 - fx) * fy * weight,
                fx * fy * weight,
            ],
        )
    }

    /// The levels, finest first, for a GPU to read as [`Self::under_pixels`] does.
    pub fn levels(&self) -> &[Level] {
        &self.levels
    }

    /// The finest level's texel side, in samples.
    pub fn finest_texel(&self) -> f64 {
        (1u64 << self.base) as f64
    }

    /// Metres between samples, east and north.
    pub fn cell(&self) -> [f64; 2] {
        self.cell
    }

    /// The most samples a footprint spans along either axis.
    pub fn longest_footprint(&self) -> f64 {
        (self.width + self.height) as f64
    }

    /// Where a point of the local frame lies in sample coordinates (u east, v south).
    pub fn sample_coordinates(&self, p: DVec3) -> (f64, f64) {
        let (half_u, half_v) = (
            (self.width.max(1) - 1) as f64 / 2.0,
            (self.height.max(1) - 1) as f64 / 2.0,
        );
        (p.x / self.cell[0] + half_u, half_v - p.y / self.cell[1])
    }

    /// The boxes to read over the footprint, on the plane through `p` of the surface's own
    /// normal there, `exact`, of the region of `view`'s image around pixel centre (sx, sy)
    /// `scale` pixels wide, whose sides `reach` bounds; none where the footprint is within a
    /// sample, `exact` its normal.
    fn footprint_boxes(
        &self,
        view: &View,
        reach: &FootprintReach,
        (sx, sy): (f64, f64),
        p: DVec3,
        scale: f64,
        exact: Vec3,
    ) -> Option<Boxes> {
        // Within a sample for certain (with room for the f32 normal's rounding): the rays
        // need not be traced, as for most pixels of a still's narrowed samples.
        let reach = reach.at(p, exact.as_dvec3()) * (1.0 + 1e-4);
        if reach < self.cell[0].min(self.cell[1]) {
            return None;
        }
        // Ray differentials in samples (v south); edge-on, or behind, the footprint is as long
        // as the terrain.
        let most = self.longest_footprint();
        let in_samples = |d: Option<DVec3>| match d {
            Some(d) => (
                (d.x / self.cell[0]).clamp(-most, most),
                (-d.y / self.cell[1]).clamp(-most, most),
            ),
            None => (most, 0.0),
        };
        let [a, b] = view
            .footprint_on_plane((sx, sy), p, exact.as_dvec3(), scale)
            .map(in_samples);
        // (Clamped above, so no square overflows.)
        let length = |(x, y): (f64, f64)| (x * x + y * y).sqrt();
        let (la, lb) = (length(a), length(b));
        let (major, minor, major_len) = if la >= lb { (a, b, la) } else { (b, a, lb) };
        if major_len <= 1.0 {
            return None;
        }
        // Boxes along the longer axis, each bounding its slice of the parallelogram.
        let count = ((major_len / la.min(lb).max(1e-9)).ceil() as usize).clamp(1, MAX_PROBES);
        let n = count as f64;
        Some(Boxes {
            centre: self.sample_coordinates(p),
            major,
            half: (
                (major.0.abs() / n + minor.0.abs()) / 2.0,
                (major.1.abs() / n + minor.1.abs()) / 2.0,
            ),
            count,
            // From the exact normal at a sample's width to the filtered one at two.
            blend: ((major_len - 1.0) as f32).min(1.0),
        })
    }

    /// The normals over a footprint's boxes, blended from the exact normal.
    fn read_boxes(&self, boxes: &Boxes, exact: Vec3) -> FootprintNormal {
        let mut mean = [0.0; 9];
        let weight = 1.0 / boxes.count as f32;
        for centre in boxes.centres() {
            self.add_box_mean(&mut mean, centre, boxes.half, weight);
        }
        FootprintNormal::of(exact).lerp(FootprintNormal::from_sums(&mean), boxes.blend)
    }

    /// The normals under every pixel of `gbuffer` seen through regions `scale` pixels wide
    /// (1 / the samples along a pixel's side), on the plane of the surface's normal there;
    /// none at the sky.
    pub fn under_pixels(
        &self,
        gbuffer: &GBuffer,
        scale: f64,
        reuse: Option<Vec<FootprintNormal>>,
    ) -> Vec<FootprintNormal> {
        let w = gbuffer.width.max(1) as usize;
        let view = &gbuffer.view;
        let reach = view.footprint_reaches(scale);
        let mut out = reuse.unwrap_or_default();
        out.resize(gbuffer.texels.len(), FootprintNormal::default());
        // A batch of pixels' boxes first, then their reads: the texels, a cache miss each on
        // all but a small DEM, are asked for together (on the tile at 1280 x 720, the stage's
        // 71 ms fell to 62).
        out.par_chunks_mut(READ_BATCH)
            .zip(gbuffer.texels.par_chunks(READ_BATCH))
            .enumerate()
            .for_each(|(batch, (out, texels))| {
                let boxes: [Option<Boxes>; READ_BATCH] = std::array::from_fn(|k| {
                    let i = batch * READ_BATCH + k;
                    // A wall of the base is a plane: its own normal.
                    let t = texels.get(k)?.as_ref().filter(|t| !t.wall)?;
                    let centre = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
                    self.footprint_boxes(
                        view,
                        &reach,
                        centre,
                        gbuffer.point(t),
                        scale,
                        t.smooth_normal,
                    )
                });
                for boxes in boxes.iter().flatten() {
                    boxes
                        .centres()
                        .for_each(|c| self.prefetch_box(c, boxes.half));
                }
                for ((out, texel), boxes) in out.iter_mut().zip(texels).zip(&boxes) {
                    *out = match (texel, boxes) {
                        (None, _) => FootprintNormal::default(),
                        (Some(t), None) => FootprintNormal::of(t.smooth_normal),
                        (Some(t), Some(boxes)) => self.read_boxes(boxes, t.smooth_normal),
                    };
                }
            });
        out
    }
}

/// A bilinear read of the pyramid: the level, its four texels and their weights.
type BilinearRead = (usize, [usize; 4], [f32; 4]);

/// Pixels whose footprints [`MeanNormals::under_pixels`] finds before it reads them.
const READ_BATCH: usize = 32;

/// The boxes read along a footprint's longer axis, in sample coordinates.
struct Boxes {
    /// The footprint's centre, and its longer side.
    centre: (f64, f64),
    major: (f64, f64),
    /// Each box's half-sides.
    half: (f64, f64),
    count: usize,
    /// How far from the exact normal toward the boxes' mean (the footprint within two
    /// samples is read only in part).
    blend: f32,
}

impl Boxes {
    fn centres(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        let n = self.count as f64;
        (0..self.count).map(move |k| {
            let t = (k as f64 + 0.5) / n - 0.5;
            (
                self.centre.0 + self.major.0 * t,
                self.centre.1 + self.major.1 * t,
            )
        })
    }
}

/// The moments of the normals over cell (col, row) of the table's level: of `surface`'s unit
/// normals at the cell's 2 x 2 Gauss points for the DEM's own cells, else of the cell's mean
/// slope.
fn cell_moments(
    surface: &Surface,
    dem: &Dem,
    exaggeration: f64,
    level: u32,
    col: usize,
    row: usize,
) -> Moments {
    const GAUSS: [f64; 2] = [0.211_324_865_405_187_1, 0.788_675_134_594_812_9];
    if level > 0 {
        return moments(cell_normal(dem, exaggeration, col, row));
    }
    let mut sum = [0.0; 9];
    for dv in GAUSS {
        for du in GAUSS {
            let (_, [gx, gy]) = surface.height_and_gradient(col as f64 + du, row as f64 + dv);
            let n = DVec3::new(-exaggeration * gx, -exaggeration * gy, 1.0).normalize_or(DVec3::Z);
            sum = add(sum, &moments(if n.is_finite() { n } else { DVec3::Z }));
        }
    }
    sum.map(|m| m / 4.0)
}

/// The unit normal of cell (col, row) of `dem` at `exaggeration`, between samples col..col + 1
/// and row..row + 1: of its mean gradient, from the differences of its corners' heights.
fn cell_normal(dem: &Dem, exaggeration: f64, col: usize, row: usize) -> DVec3 {
    let at = |c: usize, r: usize| {
        dem.heights[r.min(dem.height - 1) * dem.width + c.min(dem.width - 1)] as f64
    };
    let west = at(col, row) + at(col, row + 1);
    let east = at(col + 1, row) + at(col + 1, row + 1);
    let north = at(col, row) + at(col + 1, row);
    let south = at(col, row + 1) + at(col + 1, row + 1);
    // x east along a row, y north: against the rows' order.
    let gx = (east - west) / (2.0 * dem.cell_size[0]);
    let gy = (north - south) / (2.0 * dem.cell_size[1]);
    let n = DVec3::new(-exaggeration * gx, -exaggeration * gy, 1.0).normalize_or(DVec3::Z);
    if n.is_finite() { n } else { DVec3::Z }
}

#[cfg(test)]
mod tests {
    use super::*;

    impl MeanNormals {
        fn box_mean(&self, centre: (f64, f64), half: (f64, f64)) -> FootprintNormal {
            let mut mean = [0.0; 9];
            self.add_box_mean(&mut mean, centre, half, 1.0);
            FootprintNormal::from_sums(&mean)
        }
    }

    /// A ridge-and-furrow field: rising and falling by `rise` every sample along x.
    fn furrows(w: usize, h: usize, rise: f32) -> Dem {
        let heights = (0..w * h)
            .map(|i| if (i % w).is_multiple_of(2) { 0.0 } else { rise })
            .collect();
        Dem::from_heights(w, h, heights, [10.0, 10.0])
    }

    #[test]
    fn a_plane_has_its_normal_over_any_box() {
        // A plane rising 1 in 10 to the east and 1 in 20 to the north (up the rows).
        let (w, h) = (37, 20);
        let heights = (0..w * h)
            .map(|i| (i % w) as f32 + 0.5 * (h - 1 - i / w) as f32)
            .collect();
        let dem = Dem::from_heights(w, h, heights, [10.0, 10.0]);
        let surface = Surface::fit(&dem);
        let n = DVec3::new(-0.1, -0.05, 1.0).normalize().as_vec3();
        // Over the DEM's cells, and over blocks of 2 x 2.
        for most_bytes in [u64::MAX, 18 * 9 * TABLE_CELL_BYTES] {
            let normals = MeanNormals::build(&dem, &surface, 1.0, most_bytes);
            for half in [0.3, 1.0, 2.7, 9.0, 40.0] {
                let m = normals.box_mean((17.3, 8.6), (half, half * 0.5));
                let level = normals.base;
                assert!(
                    (m.mean - n).length() < 1e-5,
                    "level {level}, half side {half}: {m:?}"
                );
                // One normal: n . l does not spread.
                assert!(m.variance_along(Vec3::new(0.6, 0.0, 0.8)) < 1e-5);
            }
        }
    }

    #[test]
    fn a_box_is_the_mean_of_its_cells_normals_and_their_spread() {
        // Beyond the cells the bytes allowed hold, so that a cell's normal is its mean slope:
        // cells slope up and down by 1 in 1 in turn along x.
        let dem = furrows(129, 65, 10.0);
        let most_bytes = 64 * 32 * TABLE_CELL_BYTES;
        let normals =
            MeanNormals::build(&dem, &Surface::fit(&furrows(8, 8, 10.0)), 1.0, most_bytes);
        assert_eq!(normals.base, 1);
        // Blocks of 2 x 2 cells: one up, one down. Their mean normal points up, shortened to
        // cos 45 degrees, where either leans by 45 degrees.
        let m = normals.box_mean((60.0, 30.0), (4.0, 4.0));
        let cos = 0.5f32.sqrt();
        assert!((m.mean - Vec3::new(0.0, 0.0, cos)).length() < 1e-6, "{m:?}");
        // n . l for a light from the east at 45 degrees is 1 or 0 in turn: variance 1/4.
        let l = Vec3::new(cos, 0.0, cos);
        assert!(
            (m.variance_along(l) - 0.25).abs() < 1e-5,
            "{}",
            m.variance_along(l)
        );
        // Straight down from above it is cos 45 everywhere: no spread.
        assert!(m.variance_along(Vec3::Z) < 1e-6);
    }

    #[test]
    fn each_level_is_the_mean_of_the_cells_it_covers() {
        // 36 x 19 cells of rough ground: blocks cut by the edge at every level.
        let (w, h) = (37, 20);
        let heights = (0..w * h)
            .map(|i| ((i * 7919) % 97) as f32 * 0.4 + (i % w) as f32)
            .collect();
        let dem = Dem::from_heights(w, h, heights, [10.0, 10.0]);
        let surface = Surface::fit(&dem);
        let normals = MeanNormals::build(&dem, &surface, 1.0, u64::MAX);
        let cells: Vec<Moments> = (0..h - 1)
            .flat_map(|r| (0..w - 1).map(move |c| (c, r)))
            .map(|(c, r)| cell_moments(&surface, &dem, 1.0, 0, c, r))
            .collect();
        let mean_of = |texel: &[f32; 9], block: usize, (i, j): (usize, usize)| {
            let mut sum = [0.0; 9];
            let mut n = 0;
            for r in j * block..((j + 1) * block).min(h - 1) {
                for c in i * block..((i + 1) * block).min(w - 1) {
                    sum = add(sum, &cells[r * (w - 1) + c]);
                    n += 1;
                }
            }
            (0..9).all(|k| (sum[k] / n as f64 - texel[k] as f64).abs() < 1e-5)
        };
        assert_eq!(
            normals.levels.len(),
            7,
            "36 x 19 cells halve to one in six steps"
        );
        for (k, level) in normals.levels.iter().enumerate() {
            for j in 0..level.rows {
                for i in 0..level.cols {
                    let texel = &level.texels[j * level.cols + i];
                    assert!(
                        mean_of(texel, 1 << k, (i, j)),
                        "level {k}, texel ({i}, {j})"
                    );
                }
            }
        }
    }

    #[test]
    fn a_dem_beyond_the_table_s_cells_is_summed_over_blocks() {
        // 4096 x 4098 cells, just over the table's 2^24: blocks of 2 x 2.
        let dem = Dem::from_heights(4097, 4099, vec![0.0; 4097 * 4099], [1.0, 1.0]);
        let surface = Surface::fit(&Dem::from_heights(8, 8, vec![0.0; 64], [1.0, 1.0]));
        let normals = MeanNormals::build(&dem, &surface, 1.0, u64::MAX);
        assert_eq!(
            (normals.base, normals.levels[0].cols, normals.levels[0].rows),
            (1, 2048, 2049)
        );
        let m = normals.box_mean((100.0, 100.0), (3.0, 3.0));
        // (Read in f32: a few roundings of the bilinear weights.)
        assert!((m.mean - Vec3::Z).length() < 1e-6, "{m:?}");
    }
}
