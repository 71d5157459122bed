//! The digital elevation model: a grid of heights with its ground scale and void mask.
//!
//! Rules of use: heights are always finite. Cells that were nodata in the file are marked
//! invalid in [`Dem::valid`] and hold heights filled from their surroundings (see
//! [`fill_voids`]), so every later stage can sample the grid without special cases, while the
//! viewer and the statistics can still tell data from fill.

pub mod format;
mod mask;

pub use mask::Mask;

use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Why a DEM could not be loaded. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum DemError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: unsupported file: {reason}")]
    Unsupported { path: PathBuf, reason: String },
    #[error("{path}: malformed file: {reason}")]
    Malformed { path: PathBuf, reason: String },
    #[error(
        "{path}: {width} x {height} cells is too large: loading it takes {bytes} bytes \
         ({:.1} GiB at {LOAD_BYTES_PER_CELL} bytes a cell), over the memory budget of \
         {budget} bytes ({:.1} GiB)",
        *bytes as f64 / GIB,
        *budget as f64 / GIB
    )]
    TooLarge {
        path: PathBuf,
        width: u64,
        height: u64,
        /// What the load would take, [`LOAD_BYTES_PER_CELL`] per cell.
        bytes: u64,
        budget: u64,
    },
    #[error("{path}: {width} x {height} cells is too small: a DEM needs at least 2 x 2 cells")]
    TooSmall {
        path: PathBuf,
        width: u64,
        height: u64,
    },
    #[error("{path}: no height in the file: every cell is nodata")]
    AllVoid { path: PathBuf },
    #[error("{path}: not enough memory for the grid ({bytes} bytes)")]
    OutOfMemory { path: PathBuf, bytes: u64 },
    #[error("{path}: loading was cancelled")]
    Cancelled { path: PathBuf },
}

impl DemError {
    pub fn malformed(path: &Path, reason: impl Into<String>) -> Self {
        DemError::Malformed {
            path: path.to_owned(),
            reason: reason.into(),
        }
    }
    pub fn unsupported(path: &Path, reason: impl Into<String>) -> Self {
        DemError::Unsupported {
            path: path.to_owned(),
            reason: reason.into(),
        }
    }
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        DemError::Io {
            path: path.to_owned(),
            source,
        }
    }
}

/// The most pixels a map image may have (32k x 32k), checked before it is allocated.
pub const MAX_CELLS: u64 = 32768 * 32768;

/// Cells per task in whole-grid passes: large enough that a task's overhead vanishes, small
/// enough for a grid of a few million cells to spread over every thread.
pub(crate) const PAR_CHUNK: usize = 1 << 16;

const GIB: f64 = (1u64 << 30) as f64;

impl crate::stage::Bytes for Dem {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.heights) + crate::stage::Bytes::bytes(&self.valid)
    }
}

/// Bytes a DEM holds per cell at the peak of its load: 4 for the height, 1 for the valid
/// flag, and up to 8/3 for the void-filling pyramid (8 bytes per coarse cell, a third of the
/// cells over all levels), rounded up. Chunk buffers are per thread and small.
pub const LOAD_BYTES_PER_CELL: u64 = 8;

/// The share of the machine's physical memory a DEM may take by default: half, leaving the
/// rest for the stages that follow a load and for everything else running.
const DEFAULT_BUDGET_SHARE: u64 = 2;

/// Where the machine's memory cannot be found: 4 GiB, a DEM of 23k x 23k cells.
const FALLBACK_BUDGET: u64 = 4 << 30;

/// The default memory budget in bytes: half the machine's physical memory (read once), or
/// 4 GiB where it cannot be found.
pub fn default_memory_budget() -> u64 {
    static BUDGET: std::sync::OnceLock<u64> = std::sync::OnceLock::new();
    *BUDGET.get_or_init(|| physical_memory().map_or(FALLBACK_BUDGET, |m| m / DEFAULT_BUDGET_SHARE))
}

#[cfg(unix)]
fn physical_memory() -> Option<u64> {
    // SAFETY: sysconf only reads system constants.
    let (pages, page_size) = unsafe {
        (
            libc::sysconf(libc::_SC_PHYS_PAGES),
            libc::sysconf(libc::_SC_PAGESIZE),
        )
    };
    (pages > 0 && page_size > 0).then(|| pages as u64 * page_size as u64)
}

#[cfg(not(unix))]
fn physical_memory() -> Option<u64> {
    None
}

/// Checks a header's size against the memory budget (bytes) before anything is allocated
/// for it: a DEM takes [`LOAD_BYTES_PER_CELL`] bytes a cell while it loads.
pub fn check_size(path: &Path, width: u64, height: u64, budget: u64) -> Result<(), DemError> {
    if width < 2 || height < 2 {
        return Err(DemError::TooSmall {
            path: path.to_owned(),
            width,
            height,
        });
    }
    let bytes = width
        .checked_mul(height)
        .and_then(|cells| cells.checked_mul(LOAD_BYTES_PER_CELL))
        .unwrap_or(u64::MAX);
    if bytes > budget {
        return Err(DemError::TooLarge {
            path: path.to_owned(),
            width,
            height,
            bytes,
            budget,
        });
    }
    Ok(())
}

/// What kind of coordinates the file's georeferencing uses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Crs {
    /// Latitude and longitude in degrees (EPSG code where known, 4326 for SRTM).
    Geographic { epsg: Option<u16> },
    /// Projected, with the linear unit's size in metres (1 for metres, 0.3048 for feet).
    Projected {
        epsg: Option<u16>,
        metres_per_unit: f64,
    },
    /// No georeferencing: the cell size is the user's (or a documented default).
    None,
}

impl Crs {
    /// The same kind of CRS, with the same EPSG code where both name one (and the same
    /// linear unit): what two files must share to lie on one another unresampled.
    pub fn same_as(&self, other: &Crs) -> bool {
        let same_code = |x: &Option<u16>, y: &Option<u16>| x.is_none() || y.is_none() || x == y;
        match (self, other) {
            (Crs::Geographic { epsg: x }, Crs::Geographic { epsg: y }) => same_code(x, y),
            (
                Crs::Projected {
                    epsg: x,
                    metres_per_unit: ux,
                },
                Crs::Projected {
                    epsg: y,
                    metres_per_unit: uy,
                },
            ) => same_code(x, y) && ux == uy,
            (Crs::None, Crs::None) => true,
            _ => false,
        }
    }
}

/// Where the grid lies in its CRS, as GDAL's affine geotransform: the CRS position of the
/// top-left *corner* of cell (col, row) is
/// `(t[0] + col * t[1] + row * t[2], t[3] + col * t[4] + row * t[5])`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeoRef {
    pub crs: Crs,
    pub transform: [f64; 6],
    /// The raw GeoKeyDirectory of a GeoTIFF (34735: the header and the (key, location, count,
    /// value) entries), kept so that exports carry the same CRS.
    pub geo_keys: Option<Vec<u16>>,
    /// The GeoTIFF's other georeferencing tags, which its keys and transform came from
    /// (`None` for other formats).
    pub geotiff: Option<GeoTiffTags>,
}

/// A GeoTIFF's georeferencing tags as stored in the file.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GeoTiffTags {
    /// GeoDoubleParamsTag (34736), which double-valued keys point into.
    pub double_params: Vec<f64>,
    /// GeoAsciiParamsTag (34737), which text-valued keys point into.
    pub ascii_params: String,
    /// ModelPixelScaleTag (33550): (sx, sy, sz).
    pub pixel_scale: Vec<f64>,
    /// ModelTiepointTag (33922): (i, j, k, x, y, z) per tie point.
    pub tiepoints: Vec<f64>,
    /// ModelTransformationTag (34264): a row-major 4 x 4 matrix.
    pub transformation: Vec<f64>,
}

impl GeoRef {
    /// The CRS position of the centre of the grid.
    pub fn centre(&self, width: usize, height: usize) -> (f64, f64) {
        let t = &self.transform;
        let (c, r) = (width as f64 / 2.0, height as f64 / 2.0);
        (t[0] + c * t[1] + r * t[2], t[3] + c * t[4] + r * t[5])
    }

    /// Ground distance in metres between neighbouring cells, [along a row, along a column].
    /// Degrees become metres at the grid's centre latitude; `None` without a CRS.
    pub fn cell_size_metres(&self, width: usize, height: usize) -> Option<[f64; 2]> {
        let t = &self.transform;
        let (along_row, along_column) = (t[1].hypot(t[4]), t[2].hypot(t[5]));
        match self.crs {
            Crs::Geographic { .. } => {
                let (m_lat, m_lon) = metres_per_degree(self.centre(width, height).1);
                Some([along_row * m_lon, along_column * m_lat])
            }
            Crs::Projected {
                metres_per_unit, ..
            } => Some([along_row * metres_per_unit, along_column * metres_per_unit]),
            Crs::None => None,
        }
    }
}

/// The rows or columns a coarse copy keeps of `n`: about every `step`-th, the first and the
/// last included, so that the copy spans the grid's first to last sample centres.
pub(crate) fn spread(n: usize, step: usize) -> Vec<usize> {
    let count = (n - 1).div_ceil(step.max(1)) + 1;
    (0..count)
        .map(|i| (i as f64 * (n - 1) as f64 / (count - 1) as f64).round() as usize)
        .collect()
}

/// The values of a row-major grid `width` wide at the given rows and columns.
fn pick<T: Copy>(values: &[T], width: usize, rows: &[usize], cols: &[usize]) -> Vec<T> {
    rows.iter()
        .flat_map(|r| cols.iter().map(move |c| values[r * width + c]))
        .collect()
}

/// [`pick`] for flags.
fn pick_flags(flags: &Mask, width: usize, rows: &[usize], cols: &[usize]) -> Mask {
    Mask::from_fn(rows.len() * cols.len(), |i| {
        flags[rows[i / cols.len()] * width + cols[i % cols.len()]]
    })
}

/// The step between the samples a coarse copy of a `width` x `height` grid keeps for at most
/// `side` samples along its longer side.
pub(crate) fn coarse_step(width: usize, height: usize, side: usize) -> usize {
    (width.max(height) - 1).div_ceil(side.max(2) - 1)
}

/// The cell size and georeferencing of a coarse copy, `coarse` samples across where the full
/// grid has `full`, spanning the same first to last sample centres: each axis's step grows by
/// its stretch, and the corner moves so that the first sample's centre stays where it was.
pub(crate) fn stretch_to_coarse(
    cell_size: &mut [f64; 2],
    georef: Option<&mut GeoRef>,
    full: [usize; 2],
    coarse: [usize; 2],
) {
    let stretch = [0, 1].map(|a| (full[a] - 1) as f64 / (coarse[a].max(2) - 1) as f64);
    *cell_size = [cell_size[0] * stretch[0], cell_size[1] * stretch[1]];
    if let Some(georef) = georef {
        let t = &mut georef.transform;
        let [sc, sr] = stretch;
        t[0] += 0.5 * (t[1] * (1.0 - sc) + t[2] * (1.0 - sr));
        t[3] += 0.5 * (t[4] * (1.0 - sc) + t[5] * (1.0 - sr));
        (t[1], t[4]) = (t[1] * sc, t[4] * sc);
        (t[2], t[5]) = (t[2] * sr, t[5] * sr);
    }
}

/// A height grid. Row 0 is the northern edge, column 0 the western edge.
#[derive(Clone, Debug)]
pub struct Dem {
    pub width: usize,
    pub height: usize,
    /// Heights in metres above the datum, row-major, always finite.
    pub heights: Vec<f32>,
    /// `false` where the file had nodata (the height there is filled).
    pub valid: Mask,
    /// Ground distance between neighbouring samples in metres: [along x (east), along y (north)].
    pub cell_size: [f64; 2],
    pub georef: Option<GeoRef>,
    /// The file it came from, for messages and titles.
    pub source: String,
    /// The format it was read as ("SRTM hgt", "GeoTIFF", ...).
    pub format: String,
    /// The lowest and highest valid height, found on first use (the viewer asks every frame).
    height_range: std::sync::OnceLock<(f32, f32)>,
}

impl Dem {
    /// A DEM from heights where non-finite values are voids; voids are filled.
    pub fn from_heights(
        width: usize,
        height: usize,
        mut heights: Vec<f32>,
        cell_size: [f64; 2],
    ) -> Dem {
        assert_eq!(
            heights.len(),
            width * height,
            "heights do not match the grid size"
        );
        let valid = Mask::from_fn(heights.len(), |i| heights[i].is_finite());
        fill_voids(width, height, &mut heights, &valid);
        Dem {
            width,
            height,
            heights,
            valid,
            cell_size,
            georef: None,
            source: String::new(),
            format: String::new(),
            height_range: std::sync::OnceLock::new(),
        }
    }

    /// This DEM's height range, for a copy or a window of it to report: colours by height
    /// then match across them and the whole.
    fn same_height_range(&self) -> std::sync::OnceLock<(f32, f32)> {
        let range = std::sync::OnceLock::new();
        let _ = range.set(self.height_range());
        range
    }

    /// A coarse copy at most `side` samples along the longer side, made of every k-th sample
    /// of every k-th row as [`format::load_coarse`] makes one from a file (the same extent to
    /// the metre; its height range is this DEM's); `None` where the DEM is no larger.
    pub fn decimated(&self, side: usize) -> Option<Dem> {
        if self.width.max(self.height) <= side {
            return None;
        }
        let step = coarse_step(self.width, self.height, side);
        let (cols, rows) = (spread(self.width, step), spread(self.height, step));
        let heights = pick(&self.heights, self.width, &rows, &cols);
        let valid = pick_flags(&self.valid, self.width, &rows, &cols);
        let mut cell_size = self.cell_size;
        let mut georef = self.georef.clone();
        stretch_to_coarse(
            &mut cell_size,
            georef.as_mut(),
            [self.width, self.height],
            [cols.len(), rows.len()],
        );
        Some(Dem {
            width: cols.len(),
            height: rows.len(),
            heights,
            valid,
            cell_size,
            georef,
            source: self.source.clone(),
            format: format!("{}, a coarse copy", self.format),
            height_range: self.same_height_range(),
        })
    }

    /// The samples of columns `cols` and rows `rows` (inclusive, clamped into the grid), every
    /// `step`-th from the first: a window on the terrain at its own scale, with this DEM's
    /// height range.
    pub fn window(&self, cols: [usize; 2], rows: [usize; 2], step: usize) -> Dem {
        let step = step.max(1);
        let last = [self.width - 1, self.height - 1];
        let picks = |[from, to]: [usize; 2], last: usize| -> Vec<usize> {
            let from = from.min(last);
            (from..=to.clamp(from, last)).step_by(step).collect()
        };
        let (c, r) = (picks(cols, last[0]), picks(rows, last[1]));
        let heights = pick(&self.heights, self.width, &r, &c);
        let valid = pick_flags(&self.valid, self.width, &r, &c);
        let georef = self.georef.clone().map(|mut g| {
            let t = &mut g.transform;
            let (x, y) = (c[0] as f64, r[0] as f64);
            (t[0], t[3]) = (t[0] + x * t[1] + y * t[2], t[3] + x * t[4] + y * t[5]);
            let k = step as f64;
            (t[1], t[2], t[4], t[5]) = (t[1] * k, t[2] * k, t[4] * k, t[5] * k);
            g
        });
        Dem {
            width: c.len(),
            height: r.len(),
            heights,
            valid,
            cell_size: self.cell_size.map(|s| s * step as f64),
            georef,
            source: self.source.clone(),
            format: format!("{}, a window", self.format),
            height_range: self.same_height_range(),
        }
    }

    pub fn at(&self, col: usize, row: usize) -> f32 {
        self.heights[row * self.width + col]
    }

    pub fn void_count(&self) -> usize {
        self.valid.len() - self.valid.count()
    }

    /// The lowest and highest valid height in metres ((0, 0) when all are void). Heights are
    /// not to change once the DEM is made: this is found once.
    pub fn height_range(&self) -> (f32, f32) {
        *self.height_range.get_or_init(|| {
            let range = self.fold_valid(
                (f32::INFINITY, f32::NEG_INFINITY),
                // Valid heights are finite, so plain comparisons do what `min` and `max` do,
                // without their NaN handling, which took longer than reading the file.
                |(lo, hi), h| (if h < lo { h } else { lo }, if h > hi { h } else { hi }),
                |a, b| (a.0.min(b.0), a.1.max(b.1)),
            );
            if range.0 <= range.1 {
                range
            } else {
                (0.0, 0.0)
            }
        })
    }

    /// Mean over valid cells (0 when all are void).
    pub fn mean_height(&self) -> f64 {
        let (sum, n) = self.fold_valid(
            (0.0f64, 0usize),
            |(s, n), h| (s + h as f64, n + 1),
            |a, b| (a.0 + b.0, a.1 + b.1),
        );
        if n == 0 { 0.0 } else { sum / n as f64 }
    }

    /// Folds the valid heights on every thread: `fold` within a chunk from `identity`,
    /// `merge` across chunks.
    fn fold_valid<T: Copy + Send + Sync>(
        &self,
        identity: T,
        fold: impl Fn(T, f32) -> T + Sync,
        merge: impl Fn(T, T) -> T + Send + Sync,
    ) -> T {
        self.heights
            .par_chunks(PAR_CHUNK)
            .enumerate()
            .map(|(k, h)| {
                h.iter()
                    .zip(self.valid.range(k * PAR_CHUNK..k * PAR_CHUNK + h.len()))
                    .filter(|(_, v)| *v)
                    .fold(identity, |acc, (h, _)| fold(acc, *h))
            })
            .reduce(|| identity, merge)
    }

    /// Ground size of the grid in metres, sample centre to sample centre: (east-west, north-south).
    pub fn extent(&self) -> (f64, f64) {
        (
            (self.width.saturating_sub(1)) as f64 * self.cell_size[0],
            (self.height.saturating_sub(1)) as f64 * self.cell_size[1],
        )
    }
}

/// Metres per degree of latitude and of longitude at a latitude (WGS 84 ellipsoid series).
pub fn metres_per_degree(latitude_deg: f64) -> (f64, f64) {
    let phi = latitude_deg.to_radians();
    let lat = 111_132.92 - 559.82 * (2.0 * phi).cos() + 1.175 * (4.0 * phi).cos()
        - 0.0023 * (6.0 * phi).cos();
    let lon = 111_412.84 * phi.cos() - 93.5 * (3.0 * phi).cos() + 0.118 * (5.0 * phi).cos();
    (lat, lon.max(0.0))
}

/// Fills void cells smoothly from the valid ones by push-pull: average the valid cells into a
/// pyramid of coarser grids, then fill each void from the next coarser level, interpolated.
/// Far from the data this tends to the mean of the nearby valid heights; it never overshoots
/// the range of the valid heights, so voids can become neither spikes nor pits.
/// With no valid cell at all, every height becomes 0.
///
/// The pyramid costs 8 bytes per coarse cell, a third of the grid's own 4 bytes per cell
/// summed over the levels, so a large DEM stays within twice its float size while filled.
pub fn fill_voids(width: usize, height: usize, heights: &mut [f32], valid: &Mask) {
    let set = valid.count();
    if set == valid.len() {
        return;
    }
    if set == 0 {
        heights.par_iter_mut().for_each(|h| *h = 0.0);
        return;
    }
    // Push: level 1 from the grid itself, each further level from the one before.
    let mut levels = vec![PyramidLevel::coarser(width, height, |i| {
        (heights[i], u32::from(valid[i]))
    })];
    loop {
        let last = levels.last().expect("level 1 exists");
        if last.width == 1 && last.height == 1 {
            break;
        }
        let next =
            PyramidLevel::coarser(last.width, last.height, |i| (last.mean[i], last.weight[i]));
        levels.push(next);
    }
    // Pull: from coarse to fine, give cells without weight the bilinear value of the parent
    // level (whose cells all have values by then). The 1 x 1 top level has weight, as some
    // cell is valid.
    for level in (0..levels.len() - 1).rev() {
        let (fine, coarse) = levels.split_at_mut(level + 1);
        let fine = &mut fine[level];
        let parent = &coarse[0];
        let fine_width = fine.width;
        fine.mean
            .par_chunks_mut(fine_width)
            .zip(fine.weight.par_chunks(fine_width))
            .enumerate()
            .for_each(|(r, (means, weights))| {
                for (c, (m, w)) in means.iter_mut().zip(weights).enumerate() {
                    if *w == 0 {
                        *m = parent.interpolate(c, r);
                    }
                }
            });
    }
    heights
        .par_chunks_mut(width)
        .enumerate()
        .for_each(|(r, row)| {
            let valid = valid.range(r * width..(r + 1) * width);
            for (c, (h, v)) in row.iter_mut().zip(valid).enumerate() {
                if !v {
                    *h = levels[0].interpolate(c, r);
                }
            }
        });
}

/// One level of the void-filling pyramid: the weighted mean of the valid cells below each
/// cell, and how many valid cells that is.
struct PyramidLevel {
    width: usize,
    height: usize,
    mean: Vec<f32>,
    weight: Vec<u32>,
}

impl PyramidLevel {
    /// The level of half the size of a `width` x `height` grid whose cell `i` has the
    /// (mean, weight) `cell(i)`.
    fn coarser(
        width: usize,
        height: usize,
        cell: impl Fn(usize) -> (f32, u32) + Sync,
    ) -> PyramidLevel {
        let (cw, ch) = (width.div_ceil(2), height.div_ceil(2));
        let mut mean = vec![0.0f32; cw * ch];
        let mut weight = vec![0u32; cw * ch];
        mean.par_chunks_mut(cw)
            .zip(weight.par_chunks_mut(cw))
            .enumerate()
            .for_each(|(r, (means, weights))| {
                for (c, (mean, weight)) in means.iter_mut().zip(weights).enumerate() {
                    let (mut sum, mut count) = (0.0f64, 0u32);
                    for (cc, rr) in [
                        (2 * c, 2 * r),
                        (2 * c + 1, 2 * r),
                        (2 * c, 2 * r + 1),
                        (2 * c + 1, 2 * r + 1),
                    ] {
                        if cc < width && rr < height {
                            // Voids have no weight and may hold NaN, so they add nothing.
                            let (m, w) = cell(rr * width + cc);
                            if w > 0 {
                                sum += m as f64 * w as f64;
                                count += w;
                            }
                        }
                    }
                    *mean = if count > 0 {
                        (sum / count as f64) as f32
                    } else {
                        0.0
                    };
                    *weight = count;
                }
            });
        PyramidLevel {
            width: cw,
            height: ch,
            mean,
            weight,
        }
    }

    /// The bilinear value at cell (col, row) of the level twice as fine as this one.
    fn interpolate(&self, col: usize, row: usize) -> f32 {
        let (pw, ph) = (self.width, self.height);
        // This level's cell centres sit at (2k + 0.5) in the finer level's coordinates.
        let pc = ((col as f64 - 0.5) / 2.0).clamp(0.0, (pw - 1) as f64);
        let pr = ((row as f64 - 0.5) / 2.0).clamp(0.0, (ph - 1) as f64);
        let (c0, r0) = (pc.floor() as usize, pr.floor() as usize);
        let (c1, r1) = ((c0 + 1).min(pw - 1), (r0 + 1).min(ph - 1));
        let (fc, fr) = (pc - c0 as f64, pr - r0 as f64);
        let p = |cc: usize, rr: usize| self.mean[rr * pw + cc] as f64;
        ((p(c0, r0) * (1.0 - fc) + p(c1, r0) * fc) * (1.0 - fr)
            + (p(c0, r1) * (1.0 - fc) + p(c1, r1) * fc) * fr) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_decimated_copy_keeps_every_kth_sample_and_the_extent() {
        // 1001 x 601 samples at most 100 along the longer side: every 11th (1000 / 99 rounded
        // up), so 92 columns and 56 rows, spread from the first sample to the last.
        let (w, h) = (1001, 601);
        let heights = (0..w * h).map(|i| (i % w + 7 * (i / w)) as f32).collect();
        let mut dem = Dem::from_heights(w, h, heights, [30.0, 20.0]);
        dem.valid.set(3 * w + 1000, false);
        dem.georef = Some(GeoRef {
            crs: Crs::None,
            transform: [500.0, 30.0, 0.0, 9000.0, 0.0, -20.0],
            geo_keys: None,
            geotiff: None,
        });
        assert!(dem.decimated(1001).is_none(), "no larger than asked");
        let coarse = dem.decimated(100).unwrap();
        assert_eq!((coarse.width, coarse.height), (92, 56));
        let (cols, rows) = (spread(w, 11), spread(h, 11));
        assert_eq!((cols[91], rows[55]), (1000, 600));
        for (j, r) in rows.iter().enumerate() {
            for (i, c) in cols.iter().enumerate() {
                assert_eq!(coarse.at(i, j), dem.at(*c, *r));
                assert_eq!(coarse.valid[j * 92 + i], dem.valid[r * w + c]);
            }
        }
        // The same ground from the first to the last sample centre, so the same extent.
        let (ew, eh) = dem.extent();
        let (cw, ch) = coarse.extent();
        assert!((ew - cw).abs() < 1e-6 && (eh - ch).abs() < 1e-6);
        let [t, c] = [&dem, &coarse].map(|d| d.georef.as_ref().unwrap().transform);
        let centre =
            |t: [f64; 6], i: f64, j: f64| (t[0] + (i + 0.5) * t[1], t[3] + (j + 0.5) * t[5]);
        let (a, b) = (centre(t, 1000.0, 600.0), centre(c, 91.0, 55.0));
        assert!((a.0 - b.0).abs() < 1e-6 && (a.1 - b.1).abs() < 1e-6);
        assert_eq!(centre(t, 0.0, 0.0), centre(c, 0.0, 0.0));
    }

    #[test]
    fn a_window_keeps_every_kth_sample_its_place_and_the_whole_height_range() {
        let (w, h) = (50, 40);
        let heights = (0..w * h).map(|i| (i % w + 100 * (i / w)) as f32).collect();
        let mut dem = Dem::from_heights(w, h, heights, [30.0, 20.0]);
        dem.georef = Some(GeoRef {
            crs: Crs::None,
            transform: [500.0, 30.0, 0.0, 9000.0, 0.0, -20.0],
            geo_keys: None,
            geotiff: None,
        });
        // Columns 10, 13, ..., 22 and rows 5, 8, ..., 38 (the range's last row 39 is not on
        // the step); the far end clamped into the grid.
        let win = dem.window([10, 22], [5, 99], 3);
        assert_eq!((win.width, win.height), (5, 12));
        assert_eq!(win.at(0, 0), dem.at(10, 5));
        assert_eq!(win.at(4, 11), dem.at(22, 38));
        assert_eq!(win.cell_size, [90.0, 60.0]);
        let t = win.georef.as_ref().unwrap().transform;
        assert_eq!(
            t,
            [
                500.0 + 10.0 * 30.0,
                90.0,
                0.0,
                9000.0 - 5.0 * 20.0,
                0.0,
                -60.0
            ]
        );
        assert_eq!(win.height_range(), dem.height_range());
    }

    #[test]
    fn voids_are_filled_within_the_range_of_their_neighbours() {
        let (w, h) = (9, 7);
        let mut heights: Vec<f32> = (0..w * h).map(|i| 100.0 + (i % w) as f32).collect();
        for i in [10, 11, 12, 19, 20, 21, 30] {
            heights[i] = f32::NAN;
        }
        let dem = Dem::from_heights(w, h, heights, [30.0, 30.0]);
        assert_eq!(dem.void_count(), 7);
        for (i, v) in dem.valid.iter().enumerate() {
            if !v {
                assert!(
                    (100.0..=108.0).contains(&dem.heights[i]),
                    "filled {}",
                    dem.heights[i]
                );
            }
        }
    }

    #[test]
    fn an_all_void_grid_becomes_flat_zero() {
        let dem = Dem::from_heights(3, 3, vec![f32::NAN; 9], [1.0, 1.0]);
        assert!(dem.heights.iter().all(|h| *h == 0.0));
        assert_eq!(dem.height_range(), (0.0, 0.0));
    }

    #[test]
    fn a_degree_of_longitude_shrinks_with_latitude() {
        let (lat0, lon0) = metres_per_degree(0.0);
        let (_, lon60) = metres_per_degree(60.0);
        assert!((lat0 - 110_574.0).abs() < 2.0);
        assert!((lon0 - 111_320.0).abs() < 2.0);
        assert!((lon60 / lon0 - 0.5).abs() < 0.01);
    }
}
