//! Contours as GeoJSON: a FeatureCollection with one feature a level, its lines a
//! MultiLineString, its `height` in metres and `index` (whether it is an index line) as
//! properties, written atomically ([`crate::support::output`]).
//!
//! Coordinates are the DEM's CRS, as `gdal_contour` writes them. RFC 7946 reads GeoJSON as
//! longitude and latitude on WGS 84; any other CRS with an EPSG code is named in the older
//! `crs` member, which GDAL and QGIS read.

use std::io::Write;
use std::path::Path;

use serde_json::json;

use super::contours::Contours;
use crate::dem::Crs;
use crate::support::output::{WriteError, write_atomically};

/// Writes `contours` to `path` as GeoJSON, replacing it only once the new file is whole.
pub fn write_contours(path: &Path, contours: &Contours) -> Result<(), WriteError> {
    write_atomically(path, |out| {
        let fail = |e: std::io::Error| e.to_string();
        write!(out, "{{\"type\":\"FeatureCollection\",").map_err(fail)?;
        if let Some(crs) = crs_member(contours.crs.as_ref()) {
            write!(out, "\"crs\":{crs},").map_err(fail)?;
        }
        write!(out, "\"features\":[").map_err(fail)?;
        for (k, level) in contours.levels.iter().enumerate() {
            let feature = json!({
                "type": "Feature",
                "properties": {"height": level.height, "index": level.index},
                "geometry": {"type": "MultiLineString", "coordinates": level.lines},
            });
            let comma = if k == 0 { "" } else { "," };
            write!(out, "{comma}\n{feature}").map_err(fail)?;
        }
        writeln!(out, "\n]}}").map_err(fail)
    })
}

/// The `crs` member naming a CRS other than GeoJSON's own longitude and latitude.
fn crs_member(crs: Option<&Crs>) -> Option<serde_json::Value> {
    let epsg = match crs? {
        Crs::Geographic { epsg: Some(4326) } => return None,
        Crs::Geographic { epsg } | Crs::Projected { epsg, .. } => (*epsg)?,
        Crs::None => return None,
    };
    Some(json!({
        "type": "name",
        "properties": {"name": format!("urn:ogc:def:crs:EPSG::{epsg}")},
    }))
}
