//! Vector data to draw over the terrain: the lines, polygons and named points of a GeoJSON,
//! GPX or ESRI shapefile, read in their own coordinates ([`read`]) and then carried into the
//! renderer's local frame ([`reproject`]).
//!
//! Each file's CRS is the one its format implies: GeoJSON and GPX are longitude and latitude
//! on WGS 84 (RFC 7946; a GeoJSON's older `crs` member naming an EPSG code is honoured, so
//! that `demray contours` output reads back), a shapefile is in the CRS of the `.prj`
//! beside it. A shapefile without a `.prj` is taken to be in the DEM's CRS, as GIS programs
//! take a layer of unknown CRS to be in the project's. Sizes are checked before anything is
//! read: files of more than [`MAX_FILE_BYTES`] and geometries of more than [`MAX_VERTICES`]
//! vertices in all are refused.

mod geojson_file;
mod gpx_file;
pub mod reproject;
mod shapefile_file;

use std::path::{Path, PathBuf};

/// The extensions of the files [`read`] reads, as file dialogs and drops offer them.
pub const EXTENSIONS: [&str; 4] = ["geojson", "json", "gpx", "shp"];

/// The largest vector file read, in bytes.
pub const MAX_FILE_BYTES: u64 = 1 << 30;
/// The most vertices (line, ring and point positions) one file may hold.
pub const MAX_VERTICES: usize = 20_000_000;

/// What a vector file holds, in some frame: the file's CRS as read, or the local frame once
/// reprojected. Positions are (x, y): easting and northing, or longitude and latitude.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Vectors {
    /// Polylines, each of two or more positions.
    pub lines: Vec<Vec<[f64; 2]>>,
    /// Polygons, each an outer ring and its holes (filled by the even-odd rule).
    pub polygons: Vec<Vec<Vec<[f64; 2]>>>,
    /// Points, with the name their labels show.
    pub points: Vec<NamedPoint>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct NamedPoint {
    pub at: [f64; 2],
    pub name: Option<String>,
}

impl Vectors {
    /// Every position, for counting and reprojecting.
    fn positions_mut(&mut self) -> impl Iterator<Item = &mut [f64; 2]> {
        let lines = self.lines.iter_mut().flatten();
        let rings = self.polygons.iter_mut().flatten().flatten();
        lines
            .chain(rings)
            .chain(self.points.iter_mut().map(|p| &mut p.at))
    }

    /// How many positions it holds.
    pub fn vertex_count(&self) -> usize {
        self.lines.iter().map(Vec::len).sum::<usize>()
            + self.polygons.iter().flatten().map(Vec::len).sum::<usize>()
            + self.points.len()
    }
}

/// The CRS a file's coordinates are in.
#[derive(Clone, Debug, PartialEq)]
pub enum SourceCrs {
    /// Longitude and latitude in degrees on WGS 84.
    Wgs84,
    /// An EPSG code.
    Epsg(u16),
    /// A `.prj`'s WKT that names no EPSG code demray knows: refused, by its text.
    UnknownWkt(String),
    /// No CRS given (a shapefile without a `.prj`): the DEM's.
    Dem,
}

/// A vector file as read.
#[derive(Clone, Debug, PartialEq)]
pub struct VectorFile {
    pub vectors: Vectors,
    pub crs: SourceCrs,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VectorError {
    #[error("cannot read {path}: {reason}")]
    Unreadable { path: PathBuf, reason: String },
    #[error("{path} is not a vector file demray reads: {reason}")]
    Malformed { path: PathBuf, reason: String },
    #[error("{path} is too large: {what} (the most accepted is {limit})")]
    TooLarge {
        path: PathBuf,
        what: String,
        limit: u64,
    },
    #[error("{path} is in a CRS demray cannot reproject: {crs}")]
    UnknownCrs { path: PathBuf, crs: String },
    #[error("{path} cannot be placed on the DEM: {reason}")]
    NotPlaceable { path: PathBuf, reason: String },
}

impl VectorError {
    fn malformed(path: &Path, reason: impl ToString) -> VectorError {
        VectorError::Malformed {
            path: path.to_owned(),
            reason: reason.to_string(),
        }
    }

    fn unreadable(path: &Path, reason: impl ToString) -> VectorError {
        VectorError::Unreadable {
            path: path.to_owned(),
            reason: reason.to_string(),
        }
    }

    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            VectorError::Unreadable { path, .. }
            | VectorError::Malformed { path, .. }
            | VectorError::TooLarge { path, .. }
            | VectorError::UnknownCrs { path, .. }
            | VectorError::NotPlaceable { path, .. } => path,
        }
    }
}

/// Reads the vector file at `path` by its extension (`.geojson` or `.json`, `.gpx`,
/// `.shp`). A point's name is its attribute `label` (GeoJSON properties, the shapefile's
/// `.dbf`; GPX waypoints have only their `name`), `name` where none is chosen.
pub fn read(path: &Path, label: Option<&str>) -> Result<VectorFile, VectorError> {
    let size = std::fs::metadata(path)
        .map_err(|e| VectorError::unreadable(path, e))?
        .len();
    if size > MAX_FILE_BYTES {
        return Err(VectorError::TooLarge {
            path: path.to_owned(),
            what: format!("{size} bytes"),
            limit: MAX_FILE_BYTES,
        });
    }
    let extension = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let label = label.unwrap_or("name");
    let file = match extension.as_str() {
        "geojson" | "json" => geojson_file::read(path, label)?,
        "gpx" => gpx_file::read(path)?,
        "shp" => shapefile_file::read(path, label)?,
        _ => {
            let known: Vec<String> = EXTENSIONS.iter().map(|e| format!(".{e}")).collect();
            return Err(VectorError::malformed(
                path,
                format!("its extension is none of {}", known.join(", ")),
            ));
        }
    };
    check_vertices(path, file.vectors.vertex_count())?;
    Ok(file)
}

/// Refuses more than [`MAX_VERTICES`] positions.
fn check_vertices(path: &Path, count: usize) -> Result<(), VectorError> {
    if count > MAX_VERTICES {
        return Err(VectorError::TooLarge {
            path: path.to_owned(),
            what: format!("{count} vertices"),
            limit: MAX_VERTICES as u64,
        });
    }
    Ok(())
}

/// Drops lines of fewer than two positions and rings of fewer than three, and polygons left
/// without an outer ring, so that what is drawn has no degenerate case.
fn drop_degenerate(vectors: &mut Vectors) {
    vectors.lines.retain(|l| l.len() >= 2);
    for polygon in &mut vectors.polygons {
        polygon.retain(|r| r.len() >= 3);
    }
    vectors.polygons.retain(|p| !p.is_empty());
    let finite = |p: &[f64; 2]| p[0].is_finite() && p[1].is_finite();
    vectors.lines.retain(|l| l.iter().all(finite));
    vectors.polygons.retain(|p| p.iter().flatten().all(finite));
    vectors.points.retain(|p| finite(&p.at));
}
