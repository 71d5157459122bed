//! ESRI shapefiles by the `shapefile` crate (`.shp` with its `.shx` and `.dbf`): polylines,
//! polygons and points (with or without M and Z), in the CRS of the `.prj` beside them.
//!
//! The records' lengths are walked first, each against what is left of the file, so that a
//! record claiming more bytes than the file holds is refused before anything is allocated.

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use shapefile::Shape;
use shapefile::record::traits::HasXY;

use super::{NamedPoint, SourceCrs, VectorError, VectorFile, Vectors};
use crate::dem::Crs;

/// A .shp file's header, before its first record.
const HEADER_BYTES: u64 = 100;
/// A record's number and content length.
const RECORD_HEADER_BYTES: u64 = 8;
/// The bytes of one x, y position in a record.
const POSITION_BYTES: u64 = 16;

pub(super) fn read(path: &Path, label: &str) -> Result<VectorFile, VectorError> {
    check_records(path)?;
    let crs = crs_of(path)?;
    let mut reader =
        shapefile::Reader::from_path(path).map_err(|e| VectorError::malformed(path, e))?;
    let mut vectors = Vectors::default();
    for item in reader.iter_shapes_and_records() {
        let (shape, record) = item.map_err(|e| VectorError::malformed(path, e))?;
        let name = match record.get(label) {
            Some(shapefile::dbase::FieldValue::Character(text)) => text.clone(),
            Some(value) => Some(value.to_string()),
            None => None,
        };
        add_shape(&mut vectors, shape, name);
    }
    super::drop_degenerate(&mut vectors);
    Ok(VectorFile { vectors, crs })
}

/// Walks the records' headers: each must fit in the file, and the positions they can hold
/// in all must be within [`super::MAX_VERTICES`].
fn check_records(path: &Path) -> Result<(), VectorError> {
    let mut file = std::fs::File::open(path).map_err(|e| VectorError::unreadable(path, e))?;
    let size = file
        .metadata()
        .map_err(|e| VectorError::unreadable(path, e))?
        .len();
    if size < HEADER_BYTES {
        return Err(VectorError::malformed(
            path,
            "it is shorter than a shapefile's header",
        ));
    }
    let (mut at, mut content) = (HEADER_BYTES, 0u64);
    let mut header = [0u8; RECORD_HEADER_BYTES as usize];
    while at + RECORD_HEADER_BYTES <= size {
        file.seek(SeekFrom::Start(at))
            .and_then(|_| file.read_exact(&mut header))
            .map_err(|e| VectorError::unreadable(path, e))?;
        // In 16-bit words, big-endian.
        let words = i32::from_be_bytes([header[4], header[5], header[6], header[7]]);
        let bytes = 2 * u64::try_from(words).map_err(|_| {
            VectorError::malformed(path, format!("a record at byte {at} has a negative length"))
        })?;
        if bytes > size - at - RECORD_HEADER_BYTES {
            return Err(VectorError::malformed(
                path,
                format!(
                    "a record at byte {at} claims {bytes} bytes, more than the {} left in the file",
                    size - at - RECORD_HEADER_BYTES
                ),
            ));
        }
        content += bytes;
        at += RECORD_HEADER_BYTES + bytes;
    }
    super::check_vertices(path, (content / POSITION_BYTES) as usize)
}

/// The CRS of the `.prj` beside `path`: its EPSG code where it names one, the ESRI names of
/// WGS 84 and its UTM zones where it does not; without a `.prj`, the DEM's.
fn crs_of(path: &Path) -> Result<SourceCrs, VectorError> {
    let prj = path.with_extension("prj");
    let wkt = match std::fs::read_to_string(&prj) {
        Ok(wkt) => wkt,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(SourceCrs::Dem),
        Err(e) => return Err(VectorError::unreadable(&prj, e)),
    };
    let unknown = || SourceCrs::UnknownWkt(wkt.trim().to_owned());
    let upper = wkt.to_ascii_uppercase().replace(' ', "_");
    Ok(match crate::dem::format::asc::crs_from_wkt(&wkt) {
        Some(Crs::Geographic { epsg: Some(4326) }) => SourceCrs::Wgs84,
        Some(
            Crs::Geographic { epsg: Some(code) }
            | Crs::Projected {
                epsg: Some(code), ..
            },
        ) => SourceCrs::Epsg(code),
        Some(Crs::Geographic { epsg: None }) if upper.contains("WGS_1984") => SourceCrs::Wgs84,
        Some(Crs::Projected { epsg: None, .. }) => esri_utm(&upper).unwrap_or_else(unknown),
        _ => unknown(),
    })
}

/// The EPSG code of an ESRI name `WGS_1984_UTM_Zone_11N` (as GDAL writes a UTM `.prj`).
fn esri_utm(upper: &str) -> Option<SourceCrs> {
    let name = upper.split('"').nth(1)?;
    let zone = name.strip_prefix("WGS_1984_UTM_ZONE_")?;
    let (number, hemisphere) = zone.split_at(zone.len().checked_sub(1)?);
    let number: u16 = number.parse().ok().filter(|z| (1..=60).contains(z))?;
    match hemisphere {
        "N" => Some(SourceCrs::Epsg(32600 + number)),
        "S" => Some(SourceCrs::Epsg(32700 + number)),
        _ => None,
    }
}

fn add_shape(vectors: &mut Vectors, shape: Shape, name: Option<String>) {
    fn xy(p: &impl HasXY) -> [f64; 2] {
        [p.x(), p.y()]
    }
    fn parts<P: HasXY>(parts: &[Vec<P>]) -> impl Iterator<Item = Vec<[f64; 2]>> + '_ {
        parts.iter().map(|part| part.iter().map(xy).collect())
    }
    fn rings<P: HasXY>(rings: &[shapefile::PolygonRing<P>]) -> Vec<Vec<[f64; 2]>> {
        rings
            .iter()
            .map(|r| r.points().iter().map(xy).collect())
            .collect()
    }
    let mut point = |at| {
        vectors.points.push(NamedPoint {
            at,
            name: name.clone(),
        })
    };
    match shape {
        Shape::NullShape | Shape::Multipatch(_) => {}
        Shape::Point(p) => point(xy(&p)),
        Shape::PointM(p) => point(xy(&p)),
        Shape::PointZ(p) => point(xy(&p)),
        Shape::Multipoint(m) => m.points().iter().for_each(|p| point(xy(p))),
        Shape::MultipointM(m) => m.points().iter().for_each(|p| point(xy(p))),
        Shape::MultipointZ(m) => m.points().iter().for_each(|p| point(xy(p))),
        Shape::Polyline(l) => vectors.lines.extend(parts(l.parts())),
        Shape::PolylineM(l) => vectors.lines.extend(parts(l.parts())),
        Shape::PolylineZ(l) => vectors.lines.extend(parts(l.parts())),
        Shape::Polygon(p) => vectors.polygons.push(rings(p.rings())),
        Shape::PolygonM(p) => vectors.polygons.push(rings(p.rings())),
        Shape::PolygonZ(p) => vectors.polygons.push(rings(p.rings())),
    }
}
