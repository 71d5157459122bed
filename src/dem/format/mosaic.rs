//! Several adjacent tiles opened as one DEM: SRTM `.hgt` tiles, or GeoTIFFs (or ESRI grids)
//! that share a CRS and a cell size.
//!
//! The rules, checked before the mosaic's grid is allocated:
//! - Every tile is georeferenced (a PNG heightmap or a plain TIFF has no place to go) and not
//!   rotated.
//! - All tiles share the CRS (its kind, and its EPSG code where both files name one) and the
//!   cell size, to within a millionth of a cell; tiles are never resampled. Otherwise the load
//!   is refused with a message naming the first tile and the one that differs.
//! - Each tile's corner lies a whole number of cells (to within a thousandth) from the
//!   others', so that all samples fall on one grid; a tile off that grid is refused.
//! - Where tiles overlap (SRTM tiles share their edge row and column, which hold the same
//!   samples) the valid sample of the first tile named is kept; a void in one tile is taken
//!   from the next tile that has a height there.
//! - Cells no tile covers are voids, filled like any other void.
//!
//! The mosaic's origin is taken from the westernmost and the northernmost tile unchanged, so
//! a mosaic of the pieces of one DEM has that DEM's geotransform and grid exactly.
//!
//! Memory: the tiles are read one after the other and held until the grid is assembled, so
//! the peak is about twice the mosaic's grid; that total counts against the budget.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::{
    Cancel, Grid, LoadOptions, Monitor, check_size, finish, open, read_grid, turn_north_up,
};
use crate::dem::{Dem, DemError, GeoTiffTags, LOAD_BYTES_PER_CELL};

/// Cell sizes that differ by less than this share of a cell are the same (f64 rounding of
/// decimal degrees is 10^-13 of a cell; different products differ by far more).
const SAME_CELL_SIZE: f64 = 1e-6;

/// A corner within this share of a cell of a grid position is on it: GDAL writes corners in
/// decimal, which rounds far below this, and a misplaced tile is off by a large part of a cell.
const ON_THE_GRID: f64 = 1e-3;

/// Loads the tiles at `paths` as one DEM (see the module's rules). One path loads as
/// [`super::load_with`] would.
pub fn load_mosaic(paths: &[PathBuf], options: &LoadOptions) -> Result<Dem, DemError> {
    load_mosaic_cancellable(paths, options, &|_| {}, &Cancel::never())
}

/// [`load_mosaic`] with progress (0 to 1 over all tiles) and a cancel flag.
pub fn load_mosaic_cancellable(
    paths: &[PathBuf],
    options: &LoadOptions,
    progress: &dyn Fn(f32),
    cancel: &Cancel,
) -> Result<Dem, DemError> {
    let name = PathBuf::from(
        paths
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(" + "),
    );
    match paths {
        [] => {
            return Err(DemError::malformed(
                &name,
                "a mosaic needs at least one file",
            ));
        }
        [one] => return super::load_cancellable(one, options, progress, cancel),
        _ => {}
    }
    let n = paths.len() as f32;
    let mut tiles = Vec::with_capacity(paths.len());
    let mut held = 0u64;
    for (k, path) in paths.iter().enumerate() {
        let share = |f: f32| progress(0.8 * (k as f32 + f) / n);
        let monitor = Monitor::new(path, &share, cancel);
        // What the tiles read so far hold is not there for the next one.
        let remaining = LoadOptions {
            memory_budget: Some(options.budget().saturating_sub(held)),
            ..options.clone()
        };
        let tile = read_tile(path, &remaining, &monitor)?;
        held += tile.grid.heights.len() as u64 * 4;
        tiles.push(tile);
    }
    let layout = Layout::of(&tiles)?;
    let monitor = Monitor::new(&name, progress, cancel);
    monitor.check()?;
    let (width, height) = (layout.width as u64, layout.height as u64);
    check_size(&name, width, height, options.budget().saturating_sub(held))?;
    let cells = layout.width * layout.height;
    let mut heights = Vec::new();
    heights
        .try_reserve_exact(cells)
        .map_err(|_| DemError::OutOfMemory {
            path: name.clone(),
            bytes: cells as u64 * LOAD_BYTES_PER_CELL,
        })?;
    heights.par_extend(rayon::iter::repeat_n(f32::NAN, cells));
    let mut georef = tiles[0]
        .grid
        .georef
        .clone()
        .expect("every tile is georeferenced");
    let mut format = tiles[0].grid.format.clone();
    let first_cell_size = tiles[0].grid.cell_size;
    for (tile, (col0, row0)) in tiles.into_iter().zip(layout.corners) {
        let Tile { grid, .. } = tile;
        for (r, row) in grid.heights.chunks_exact(grid.width).enumerate() {
            let start = (row0 + r) * layout.width + col0;
            for (out, h) in heights[start..start + grid.width].iter_mut().zip(row) {
                if out.is_nan() {
                    *out = *h;
                }
            }
        }
    }
    georef.transform[0] = layout.west;
    georef.transform[3] = layout.north;
    let t = georef.transform;
    // The GeoTIFF tags kept for exports describe the mosaic, not its first tile.
    if let Some(tags) = georef.geotiff.as_mut() {
        *tags = GeoTiffTags {
            pixel_scale: vec![t[1], -t[5], 0.0],
            tiepoints: vec![0.0, 0.0, 0.0, t[0], t[3], 0.0],
            transformation: Vec::new(),
            ..std::mem::take(tags)
        };
    }
    format = format!("mosaic of {} {format} tiles", paths.len());
    monitor.report(0.9);
    let mut dem = finish(
        &name,
        Grid {
            width: layout.width,
            height: layout.height,
            heights,
            georef: Some(georef),
            cell_size: first_cell_size,
            format,
        },
    )?;
    dem.source = name.display().to_string();
    monitor.report(1.0);
    Ok(dem)
}

/// One tile as read, north up.
struct Tile {
    path: PathBuf,
    grid: Grid,
}

fn read_tile(path: &Path, options: &LoadOptions, monitor: &Monitor) -> Result<Tile, DemError> {
    let (format, reader, file_len) = open(path)?;
    let mut grid = read_grid(format, path, reader, file_len, options, monitor)?;
    let Some(georef) = grid.georef.as_mut() else {
        return Err(DemError::unsupported(
            path,
            "it has no georeferencing, so its place in a mosaic is unknown",
        ));
    };
    let t = &mut georef.transform;
    if t[2] != 0.0 || t[4] != 0.0 {
        return Err(DemError::unsupported(
            path,
            "its grid is rotated: mosaics are made of north-up tiles",
        ));
    }
    turn_north_up(grid.width, grid.height, &mut grid.heights, t);
    Ok(Tile {
        path: path.to_owned(),
        grid,
    })
}

/// The most cells a tile's corner may lie from the first tile's: no mosaic wider than this
/// fits in memory (2^32 cells on a side), and the integer arithmetic of the layout stays far
/// from overflowing.
const FARTHEST_TILE: f64 = (1u64 << 32) as f64;

/// Where the tiles go on the mosaic's grid.
struct Layout {
    width: usize,
    height: usize,
    /// Each tile's first column and row on the mosaic.
    corners: Vec<(usize, usize)>,
    /// The mosaic's west and north edges in the CRS.
    west: f64,
    north: f64,
}

impl Layout {
    fn of(tiles: &[Tile]) -> Result<Layout, DemError> {
        let first = &tiles[0];
        let georef = |tile: &Tile| {
            tile.grid
                .georef
                .clone()
                .expect("every tile is georeferenced")
        };
        let reference = georef(first);
        let (dx, dy) = (reference.transform[1], -reference.transform[5]);
        let mut positions = Vec::with_capacity(tiles.len());
        for tile in tiles {
            let g = georef(tile);
            let differ = |what: String| {
                DemError::unsupported(
                    &tile.path,
                    format!(
                        "it does not fit in a mosaic with {}: {what}",
                        first.path.display()
                    ),
                )
            };
            if !g.crs.same_as(&reference.crs) {
                return Err(differ(format!(
                    "its CRS is {:?}, the other's {:?}",
                    g.crs, reference.crs
                )));
            }
            let (tx, ty) = (g.transform[1], -g.transform[5]);
            if (tx - dx).abs() > SAME_CELL_SIZE * dx || (ty - dy).abs() > SAME_CELL_SIZE * dy {
                return Err(differ(format!(
                    "its cells are {tx} x {ty}, the other's {dx} x {dy} (tiles are not resampled)"
                )));
            }
            let col = (g.transform[0] - reference.transform[0]) / dx;
            let row = (reference.transform[3] - g.transform[3]) / dy;
            // Checked before the offsets become integers: a corner at 1e300 would saturate
            // them, and the mosaic's extent would overflow. NaN fails the test too.
            if !(col.abs() <= FARTHEST_TILE && row.abs() <= FARTHEST_TILE) {
                return Err(differ(format!(
                    "its corner lies {col:.4e} columns and {row:.4e} rows from the other's, \
                     farther than a mosaic can reach ({FARTHEST_TILE:e} cells)"
                )));
            }
            if (col - col.round()).abs() > ON_THE_GRID || (row - row.round()).abs() > ON_THE_GRID {
                return Err(differ(format!(
                    "its corner lies {col:.4} columns and {row:.4} rows from the other's, off \
                     the grid they would share"
                )));
            }
            positions.push((col.round() as i64, row.round() as i64, g.transform));
        }
        let west = positions.iter().map(|p| p.0).min().expect("tiles");
        let north = positions.iter().map(|p| p.1).min().expect("tiles");
        let east = positions
            .iter()
            .zip(tiles)
            .map(|(p, t)| p.0 + t.grid.width as i64)
            .max()
            .expect("tiles");
        let south = positions
            .iter()
            .zip(tiles)
            .map(|(p, t)| p.1 + t.grid.height as i64)
            .max()
            .expect("tiles");
        let west_edge = positions.iter().find(|p| p.0 == west).expect("tiles").2[0];
        let north_edge = positions.iter().find(|p| p.1 == north).expect("tiles").2[3];
        Ok(Layout {
            width: (east - west) as usize,
            height: (south - north) as usize,
            corners: positions
                .iter()
                .map(|p| ((p.0 - west) as usize, (p.1 - north) as usize))
                .collect(),
            west: west_edge,
            north: north_edge,
        })
    }
}
