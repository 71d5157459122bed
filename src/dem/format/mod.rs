//! Reading DEM files. [`load`] picks the reader from the file's magic bytes, then its
//! extension, and every reader ends in `finish`, which applies the rules of [`Dem`]: heights
//! finite, nodata marked void and filled, cell sizes in metres.
//!
//! Readers stream: they allocate the grid once, after its size has passed [`check_size`]
//! against the memory budget ([`LoadOptions::memory_budget`]), and convert the file's samples
//! into it piece by piece (strips, tiles, rows), so a DEM never needs its decoded file and
//! its float grid in memory at once. GeoTIFF strips and tiles are decoded on every thread.
//!
//! A load can be cancelled through a [`Cancel`] flag, which readers poll between pieces; a
//! cancelled load returns [`DemError::Cancelled`] and frees what it had allocated.

pub(crate) mod asc;
mod chunks;
pub(crate) mod geotiff;
mod hgt;
mod mosaic;
mod png;

pub use mosaic::{load_mosaic, load_mosaic_cancellable};

use std::fs::File;
use std::io::{BufRead, BufReader, Cursor, Read, Seek, SeekFrom};
use std::path::Path;

use rayon::prelude::*;

use super::{Crs, Dem, DemError, GeoRef, PAR_CHUNK, check_size, default_memory_budget};
pub use crate::support::cancel::Cancel;

/// The scale of a file that carries none of its own: a PNG heightmap, a plain TIFF.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeightmapScale {
    /// Metres per raw unit of a greyscale PNG. Default: 1.0.
    pub metres_per_unit: f64,
    /// Metres between the samples of files without georeferencing: PNGs (greyscale and
    /// Terrain-RGB alike) and plain TIFFs. Default: 30.0 (an SRTM 1-arc-second cell).
    pub metres_per_sample: f64,
}

impl Default for HeightmapScale {
    fn default() -> Self {
        HeightmapScale {
            metres_per_unit: 1.0,
            metres_per_sample: 30.0,
        }
    }
}

impl HeightmapScale {
    /// Whether `dem` was read at a heightmap scale: it came without one of its own.
    pub fn needed_by(dem: &Dem) -> bool {
        dem.format.starts_with("PNG") || (dem.georef.is_none() && dem.format.contains("TIFF"))
    }
}

/// Settings for formats that carry no scale of their own (PNG heightmaps), and limits.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LoadOptions {
    /// The scale of files without one of their own.
    pub heightmap: HeightmapScale,
    /// How a PNG's pixels encode heights. Default: [`PngEncoding::Auto`].
    pub png_encoding: PngEncoding,
    /// The most bytes a DEM may take while it loads ([`LOAD_BYTES_PER_CELL`](crate::dem::LOAD_BYTES_PER_CELL) a cell); larger
    /// files are refused before anything is allocated. Default: `None`, meaning
    /// [`default_memory_budget`] (half the machine's physical memory).
    pub memory_budget: Option<u64>,
}

impl LoadOptions {
    /// The memory budget in bytes that applies.
    pub fn budget(&self) -> u64 {
        self.memory_budget.unwrap_or_else(default_memory_budget)
    }
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            heightmap: HeightmapScale::default(),
            png_encoding: PngEncoding::Auto,
            memory_budget: None,
        }
    }
}

/// How a PNG heightmap stores its heights.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PngEncoding {
    /// Greyscale PNGs are [`Greyscale`](Self::Greyscale); colour ones are read as
    /// [`TerrainRgb`](Self::TerrainRgb) when every pixel decodes to an Earth height
    /// (-11 000 to 9 000 m), and refused as a picture otherwise.
    #[default]
    Auto,
    /// 8- or 16-bit grey values times [`HeightmapScale::metres_per_unit`].
    Greyscale,
    /// Mapbox Terrain-RGB: `h = -10000 + (R * 65536 + G * 256 + B) * 0.1` metres.
    TerrainRgb,
}

/// The file formats demray reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    GeoTiff,
    SrtmHgt,
    EsriAscii,
    Png,
}

/// Loads a DEM with the default options.
pub fn load(path: &Path) -> Result<Dem, DemError> {
    load_with(path, &LoadOptions::default())
}

/// Loads a DEM with the given options.
pub fn load_with(path: &Path, options: &LoadOptions) -> Result<Dem, DemError> {
    load_with_progress(path, options, &|_| {})
}

/// What a reader reports to and hears from its caller: the fraction done and the cancel flag.
pub struct Monitor<'a> {
    path: &'a Path,
    progress: &'a dyn Fn(f32),
    cancel: &'a Cancel,
}

impl<'a> Monitor<'a> {
    pub fn new(path: &'a Path, progress: &'a dyn Fn(f32), cancel: &'a Cancel) -> Monitor<'a> {
        Monitor {
            path,
            progress,
            cancel,
        }
    }

    /// Reports the fraction done (0 to 1).
    pub fn report(&self, fraction: f32) {
        (self.progress)(fraction);
    }

    /// `Err(Cancelled)`, naming the file, once the load has been cancelled.
    pub fn check(&self) -> Result<(), DemError> {
        if self.cancel.is_cancelled() {
            return Err(DemError::Cancelled {
                path: self.path.to_owned(),
            });
        }
        Ok(())
    }
}

/// Loads a DEM, calling `progress` with the fraction done (0 to 1) as it reads.
pub fn load_with_progress(
    path: &Path,
    options: &LoadOptions,
    progress: &dyn Fn(f32),
) -> Result<Dem, DemError> {
    load_cancellable(path, options, progress, &Cancel::never())
}

/// Loads a DEM, calling `progress` with the fraction done as it reads, and stopping with
/// [`DemError::Cancelled`] soon after `cancel` is set (between strips, tiles or rows).
pub fn load_cancellable(
    path: &Path,
    options: &LoadOptions,
    progress: &dyn Fn(f32),
    cancel: &Cancel,
) -> Result<Dem, DemError> {
    let (format, reader, file_len) = open(path)?;
    let monitor = Monitor::new(path, progress, cancel);
    let mut dem = read(format, path, reader, file_len, options, &monitor)?;
    dem.source = path.display().to_string();
    Ok(dem)
}

/// A coarse copy of a large DEM, about `side` samples along its longer side, for a picture in
/// a moment while [`load_cancellable`] reads the whole grid: from a GeoTIFF's overviews where
/// it has them, or from every k-th sample of every k-th row, reading only what holds them
/// (the strips of those rows; where every tile would be inflated through, its top rows
/// alone, rows between them interpolated). Its extent is
/// the full grid's to the metre, so a view set on it fits the full grid unchanged. `None`
/// where the file is no larger than `side` or is not a GeoTIFF: it loads quickly anyway, or
/// has no cheap way to a coarse copy.
pub fn load_coarse(
    path: &Path,
    options: &LoadOptions,
    side: usize,
    cancel: &Cancel,
) -> Result<Option<Dem>, DemError> {
    let (format, reader, file_len) = open(path)?;
    if format != Format::GeoTiff {
        return Ok(None);
    }
    let monitor = Monitor::new(path, &|_| {}, cancel);
    let Some(grid) = geotiff::read_coarse(path, reader, file_len, options, side, &monitor)? else {
        return Ok(None);
    };
    let mut dem = finish(path, grid)?;
    dem.source = path.display().to_string();
    dem.format = format!("{}, a coarse copy", dem.format);
    Ok(Some(dem))
}

/// Opens a DEM file: its format (from its first bytes, then its name), a reader at its
/// start, and its length.
fn open(path: &Path) -> Result<(Format, BufReader<File>, u64), DemError> {
    let io = |e| DemError::io(path, e);
    let file = File::open(path).map_err(io)?;
    let file_len = file.metadata().map_err(io)?.len();
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let mut head = Vec::with_capacity(64);
    (&mut reader).take(64).read_to_end(&mut head).map_err(io)?;
    reader.seek(SeekFrom::Start(0)).map_err(io)?;
    Ok((detect(path, &head, file_len)?, reader, file_len))
}

/// Reads a DEM from bytes in memory; `path` names it in messages and places SRTM tiles.
pub fn load_bytes(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Dem, DemError> {
    let format = detect(path, bytes, bytes.len() as u64)?;
    let cancel = Cancel::never();
    read(
        format,
        path,
        Cursor::new(bytes),
        bytes.len() as u64,
        options,
        &Monitor::new(path, &|_| {}, &cancel),
    )
}

/// Reads a DEM in a known format from `reader`, which holds `file_len` bytes.
pub fn read<R: BufRead + Seek>(
    format: Format,
    path: &Path,
    reader: R,
    file_len: u64,
    options: &LoadOptions,
    monitor: &Monitor,
) -> Result<Dem, DemError> {
    let grid = read_grid(format, path, reader, file_len, options, monitor)?;
    monitor.check()?;
    let dem = finish(path, grid)?;
    monitor.report(1.0);
    Ok(dem)
}

/// Reads the grid as the file stores it, voids NaN, before [`finish`].
fn read_grid<R: BufRead + Seek>(
    format: Format,
    path: &Path,
    reader: R,
    file_len: u64,
    options: &LoadOptions,
    monitor: &Monitor,
) -> Result<Grid, DemError> {
    if file_len == 0 {
        return Err(DemError::malformed(path, "the file is empty"));
    }
    match format {
        Format::GeoTiff => geotiff::read(path, reader, file_len, options, monitor),
        Format::SrtmHgt => hgt::read(path, reader, file_len, options, monitor),
        Format::EsriAscii => asc::read(path, reader, file_len, options, monitor),
        Format::Png => png::read(path, reader, file_len, options, monitor),
    }
}

const TIFF_MAGICS: [&[u8]; 4] = [b"II*\0", b"MM\0*", b"II+\0", b"MM\0+"];
const PNG_MAGIC: &[u8] = b"\x89PNG\r\n\x1a\n";

/// Picks the reader: magic bytes first (a mislabelled file still loads), then the extension.
/// Files that are recognisably something else get a reason naming what they are.
pub fn detect(path: &Path, head: &[u8], file_len: u64) -> Result<Format, DemError> {
    if file_len == 0 {
        return Err(DemError::malformed(path, "the file is empty"));
    }
    if TIFF_MAGICS.iter().any(|m| head.starts_with(m)) {
        return Ok(Format::GeoTiff);
    }
    if head.starts_with(PNG_MAGIC) {
        return Ok(Format::Png);
    }
    if asc::looks_like_header(head) {
        return Ok(Format::EsriAscii);
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    if ext == "hgt" {
        return Ok(Format::SrtmHgt);
    }
    const OTHERS: [(&[u8], &str); 9] = [
        (b"\xff\xd8\xff", "a JPEG image: a photo, not a DEM"),
        (b"GIF8", "a GIF image, not a DEM"),
        (b"BM", "a BMP image, not a DEM"),
        (b"RIFF", "a RIFF (WebP, WAV or AVI) file, not a DEM"),
        (
            b"PK\x03\x04",
            "a ZIP archive: unzip it and open the DEM inside",
        ),
        (
            b"\x1f\x8b",
            "a gzip archive: unpack it and open the DEM inside",
        ),
        (b"%PDF", "a PDF document, not a DEM"),
        (
            b"CDF",
            "NetCDF is not read: convert it with gdal_translate -of GTiff",
        ),
        (
            b"\x89HDF",
            "HDF5 is not read: convert it with gdal_translate -of GTiff",
        ),
    ];
    if let Some((_, what)) = OTHERS.iter().find(|(magic, _)| head.starts_with(magic)) {
        return Err(DemError::unsupported(path, *what));
    }
    let reason = match ext.as_str() {
        "tif" | "tiff" | "gtiff" => "it is named like a TIFF but does not start with a TIFF header",
        "png" => "it is named like a PNG but does not start with the PNG signature",
        "asc" => "it is named like an ESRI ASCII grid but does not start with ncols/nrows",
        _ => {
            return Err(DemError::unsupported(
                path,
                "not a DEM format demray reads (GeoTIFF, SRTM .hgt, ESRI ASCII grid .asc, \
                 PNG heightmap or Terrain-RGB)",
            ));
        }
    };
    Err(DemError::malformed(path, reason))
}

/// What a reader hands over: the grid as the file stores it, with nodata already NaN.
struct Grid {
    width: usize,
    height: usize,
    heights: Vec<f32>,
    georef: Option<GeoRef>,
    /// The cell size for files without a CRS, in metres.
    cell_size: [f64; 2],
    format: String,
}

/// Turns a grid into a [`Dem`]: refuses infinite heights and all-void grids, turns it
/// north-up, takes the cell size in metres from the CRS and fills the voids.
fn finish(path: &Path, grid: Grid) -> Result<Dem, DemError> {
    let Grid {
        width,
        height,
        mut heights,
        mut georef,
        cell_size,
        format,
    } = grid;
    let infinite = heights
        .par_chunks(PAR_CHUNK)
        .any(|c| c.iter().any(|h| h.is_infinite()));
    if let Some(i) = infinite
        .then(|| heights.iter().position(|h| h.is_infinite()))
        .flatten()
    {
        return Err(DemError::malformed(
            path,
            format!(
                "cell ({}, {}) holds an infinite height",
                i % width,
                i / width
            ),
        ));
    }
    if heights
        .par_chunks(PAR_CHUNK)
        .all(|c| c.iter().all(|h| h.is_nan()))
    {
        return Err(DemError::AllVoid {
            path: path.to_owned(),
        });
    }
    if let Some(g) = georef.as_mut() {
        turn_north_up(width, height, &mut heights, &mut g.transform);
    }
    let cell_size = georef
        .as_ref()
        .and_then(|g| g.cell_size_metres(width, height))
        .unwrap_or(cell_size);
    if !cell_size.iter().all(|s| s.is_finite() && *s > 0.0) {
        return Err(DemError::malformed(
            path,
            format!(
                "the cell size {} x {} m is not a positive size",
                cell_size[0], cell_size[1]
            ),
        ));
    }
    let mut dem = Dem::from_heights(width, height, heights, cell_size);
    dem.georef = georef;
    dem.format = format;
    Ok(dem)
}

/// Flips a grid stored south-up or east-to-west (as an axis-aligned transform with a
/// positive row step or a negative column step says) so that row 0 is north and column 0
/// west, as [`Dem`] promises; the transform follows.
fn turn_north_up(width: usize, height: usize, heights: &mut [f32], t: &mut [f64; 6]) {
    if t[2] != 0.0 || t[4] != 0.0 {
        return; // Rotated grids are kept as stored.
    }
    if t[5] > 0.0 {
        for r in 0..height / 2 {
            let (top, bottom) = heights.split_at_mut((height - 1 - r) * width);
            top[r * width..(r + 1) * width].swap_with_slice(&mut bottom[..width]);
        }
        t[3] += height as f64 * t[5];
        t[5] = -t[5];
    }
    if t[1] < 0.0 {
        heights
            .chunks_exact_mut(width)
            .for_each(|row| row.reverse());
        t[0] += width as f64 * t[1];
        t[1] = -t[1];
    }
}

/// Allocates a `width` x `height` grid after checking its size, and that a file of
/// `file_len` bytes can hold it when its data shrink by at most `max_compression`.
fn allocate_grid(
    path: &Path,
    width: u64,
    height: u64,
    bytes_per_cell: f64,
    file_len: u64,
    max_compression: f64,
    options: &LoadOptions,
) -> Result<Vec<f32>, DemError> {
    check_size(path, width, height, options.budget())?;
    let cells = width * height;
    let least_bytes = cells as f64 * bytes_per_cell / max_compression;
    if (file_len as f64) < least_bytes {
        return Err(DemError::malformed(
            path,
            format!(
                "{file_len} bytes cannot hold {width} x {height} cells (at least {} bytes): \
                 the file is truncated or its header is wrong",
                least_bytes.ceil() as u64
            ),
        ));
    }
    let mut heights = Vec::new();
    heights
        .try_reserve_exact(cells as usize)
        .map_err(|_| DemError::OutOfMemory {
            path: path.to_owned(),
            bytes: cells * 4,
        })?;
    // Filled on every thread: the first touch of each page is a fault, and those are many.
    heights.par_extend(rayon::iter::repeat_n(f32::NAN, cells as usize));
    Ok(heights)
}

/// A file's nodata value: samples equal to it (compared as f32, the type of the grid) are
/// voids. NaN is a void whatever the file declares: it is never a height.
#[derive(Clone, Copy, Debug)]
struct Nodata(Option<f32>);

impl Nodata {
    fn height(self, sample: f64) -> f32 {
        let h = sample as f32;
        if Some(h) == self.0 { f32::NAN } else { h }
    }
}

/// Guesses the CRS of a grid whose file does not say: cells under 0.01 units wide within
/// longitude and latitude bounds are degrees (no projected grid has centimetre cells spanning
/// so little), anything else is taken to be in metres.
fn guess_crs(transform: &[f64; 6], width: usize, height: usize) -> Crs {
    let t = transform;
    let (x0, y0) = (t[0], t[3]);
    let (x1, y1) = (t[0] + width as f64 * t[1], t[3] + height as f64 * t[5]);
    let in_degrees = t[1].abs() < 0.01
        && t[5].abs() < 0.01
        && [x0, x1].iter().all(|x| x.abs() <= 180.0)
        && [y0, y1].iter().all(|y| y.abs() <= 90.0);
    if in_degrees {
        Crs::Geographic { epsg: None }
    } else {
        Crs::Projected {
            epsg: None,
            metres_per_unit: 1.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_south_up_grid_is_turned_north_up() {
        let mut heights = vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut t = [10.0, 1.0, 0.0, 20.0, 0.0, 2.0];
        turn_north_up(2, 3, &mut heights, &mut t);
        assert_eq!(heights, vec![5.0, 6.0, 3.0, 4.0, 1.0, 2.0]);
        assert_eq!(t, [10.0, 1.0, 0.0, 26.0, 0.0, -2.0]);
        let mut t = [10.0, -1.0, 0.0, 20.0, 0.0, -2.0];
        turn_north_up(2, 3, &mut heights, &mut t);
        assert_eq!(heights, vec![6.0, 5.0, 4.0, 3.0, 2.0, 1.0]);
        assert_eq!(t[0], 8.0);
    }

    #[test]
    fn small_cells_within_lon_lat_bounds_are_degrees() {
        let srtm = [-105.8, 0.000833, 0.0, 40.5, 0.0, -0.000833];
        assert_eq!(guess_crs(&srtm, 758, 758), Crs::Geographic { epsg: None });
        let utm = [376313.0, 30.0, 0.0, 3807917.0, 0.0, -30.0];
        assert!(matches!(guess_crs(&utm, 100, 100), Crs::Projected { .. }));
    }
}
