//! The digital elevation model: a grid of heights with its ground scale and void mask.
//!
//! Rules of use: heights are always finite. Cells that were nodata in the file are marked
//! invalid in [`Dem::valid`] and hold heights filled from their surroundings (see
//! [`fill_voids`]), so every later stage can sample the grid without special cases, while the
//! viewer and the statistics can still tell data from fill.

pub mod format;

use std::path::{Path, PathBuf};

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
    #[error("{path}: {width} x {height} cells is too large (limit {limit} cells)")]
    TooLarge {
        path: PathBuf,
        width: u64,
        height: u64,
        limit: u64,
    },
    #[error("{path}: {width} x {height} cells is too small: a DEM needs at least 2 x 2 cells")]
    TooSmall {
        path: PathBuf,
        width: u64,
        height: u64,
    },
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

/// The most cells a DEM may have (32k x 32k): checked before any grid is allocated.
pub const MAX_CELLS: u64 = 32768 * 32768;

/// Checks a header's size against the limits before memory is allocated for it.
pub fn check_size(path: &Path, width: u64, height: u64) -> Result<(), DemError> {
    if width < 2 || height < 2 {
        return Err(DemError::TooSmall {
            path: path.to_owned(),
            width,
            height,
        });
    }
    match width.checked_mul(height) {
        Some(cells) if cells <= MAX_CELLS => Ok(()),
        _ => Err(DemError::TooLarge {
            path: path.to_owned(),
            width,
            height,
            limit: MAX_CELLS,
        }),
    }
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

/// Where the grid lies in its CRS, as GDAL's affine geotransform: the CRS position of the
/// top-left *corner* of cell (col, row) is
/// `(t[0] + col * t[1] + row * t[2], t[3] + col * t[4] + row * t[5])`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GeoRef {
    pub crs: Crs,
    pub transform: [f64; 6],
    /// The raw GeoKeyDirectory of a GeoTIFF, kept so that exports carry the same CRS.
    pub geo_keys: Option<Vec<u16>>,
}

impl GeoRef {
    /// The CRS position of the centre of the grid.
    pub fn centre(&self, width: usize, height: usize) -> (f64, f64) {
        let t = &self.transform;
        let (c, r) = (width as f64 / 2.0, height as f64 / 2.0);
        (t[0] + c * t[1] + r * t[2], t[3] + c * t[4] + r * t[5])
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
    pub valid: Vec<bool>,
    /// Ground distance between neighbouring samples in metres: [along x (east), along y (north)].
    pub cell_size: [f64; 2],
    pub georef: Option<GeoRef>,
    /// The file it came from, for messages and titles.
    pub source: String,
    /// The format it was read as ("SRTM hgt", "GeoTIFF", ...).
    pub format: String,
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
        let valid: Vec<bool> = heights.iter().map(|h| h.is_finite()).collect();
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
        }
    }

    pub fn at(&self, col: usize, row: usize) -> f32 {
        self.heights[row * self.width + col]
    }

    pub fn void_count(&self) -> usize {
        self.valid.iter().filter(|v| !**v).count()
    }

    /// (min, max) over valid cells; (0, 0) when every cell is void.
    pub fn height_range(&self) -> (f32, f32) {
        let mut range: Option<(f32, f32)> = None;
        for (h, _) in self.heights.iter().zip(&self.valid).filter(|(_, v)| **v) {
            range = Some(match range {
                None => (*h, *h),
                Some((lo, hi)) => (lo.min(*h), hi.max(*h)),
            });
        }
        range.unwrap_or((0.0, 0.0))
    }

    /// Mean over valid cells (0 when all are void).
    pub fn mean_height(&self) -> f64 {
        let (sum, n) = self
            .heights
            .iter()
            .zip(&self.valid)
            .filter(|(_, v)| **v)
            .fold((0.0f64, 0usize), |(s, n), (h, _)| (s + *h as f64, n + 1));
        if n == 0 { 0.0 } else { sum / n as f64 }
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
pub fn fill_voids(width: usize, height: usize, heights: &mut [f32], valid: &[bool]) {
    if valid.iter().all(|v| *v) {
        return;
    }
    if !valid.iter().any(|v| *v) {
        heights.iter_mut().for_each(|h| *h = 0.0);
        return;
    }
    // Level 0: weights are 1 on valid cells and 0 on voids.
    let mut levels: Vec<(usize, usize, Vec<f64>, Vec<f64>)> = Vec::new();
    let sums: Vec<f64> = heights
        .iter()
        .zip(valid)
        .map(|(h, v)| if *v { *h as f64 } else { 0.0 })
        .collect();
    let weights: Vec<f64> = valid.iter().map(|v| if *v { 1.0 } else { 0.0 }).collect();
    levels.push((width, height, sums, weights));
    // Push: halve until one cell is left.
    loop {
        let (w, h, s, wt) = levels.last().expect("level 0 exists");
        if *w == 1 && *h == 1 {
            break;
        }
        let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
        let mut ns = vec![0.0; nw * nh];
        let mut nwt = vec![0.0; nw * nh];
        for r in 0..*h {
            for c in 0..*w {
                let (i, j) = (r * w + c, (r / 2) * nw + c / 2);
                ns[j] += s[i];
                nwt[j] += wt[i];
            }
        }
        levels.push((nw, nh, ns, nwt));
    }
    // Pull: from coarse to fine, give cells without weight the bilinear value of the parent
    // level (whose cells all have values by then).
    let top = levels.len() - 1;
    let mut parent: Vec<f64> = {
        let (_, _, s, wt) = &levels[top];
        vec![s[0] / wt[0]]
    };
    for level in (0..top).rev() {
        let (w, h, s, wt) = &levels[level];
        let (pw, ph) = (levels[level + 1].0, levels[level + 1].1);
        let mut values = vec![0.0; w * h];
        for r in 0..*h {
            for c in 0..*w {
                let i = r * w + c;
                values[i] = if wt[i] > 0.0 {
                    s[i] / wt[i]
                } else {
                    // Parent cell centres sit at (2k + 0.5) in this level's coordinates.
                    let pc = ((c as f64 - 0.5) / 2.0).clamp(0.0, (pw - 1) as f64);
                    let pr = ((r as f64 - 0.5) / 2.0).clamp(0.0, (ph - 1) as f64);
                    let (c0, r0) = (pc.floor() as usize, pr.floor() as usize);
                    let (c1, r1) = ((c0 + 1).min(pw - 1), (r0 + 1).min(ph - 1));
                    let (fc, fr) = (pc - c0 as f64, pr - r0 as f64);
                    let p = |cc: usize, rr: usize| parent[rr * pw + cc];
                    (p(c0, r0) * (1.0 - fc) + p(c1, r0) * fc) * (1.0 - fr)
                        + (p(c0, r1) * (1.0 - fc) + p(c1, r1) * fc) * fr
                };
            }
        }
        parent = values;
    }
    for (i, h) in heights.iter_mut().enumerate() {
        if !valid[i] {
            *h = parent[i] as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
