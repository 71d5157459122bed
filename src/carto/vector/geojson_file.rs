//! GeoJSON (RFC 7946) by the `geojson` crate: every geometry of a feature collection, a
//! feature or a bare geometry, nested collections included.

use std::path::Path;

use geojson::{GeoJson, Geometry, GeometryValue, JsonObject, Position};

use super::{NamedPoint, SourceCrs, VectorError, VectorFile, Vectors};

pub(super) fn read(path: &Path, label: &str) -> Result<VectorFile, VectorError> {
    let text = std::fs::read_to_string(path).map_err(|e| VectorError::unreadable(path, e))?;
    let json: GeoJson = text
        .parse()
        .map_err(|e: geojson::Error| VectorError::malformed(path, e))?;
    let mut vectors = Vectors::default();
    let crs = match json {
        GeoJson::Geometry(geometry) => {
            add_geometry(&mut vectors, &geometry, None);
            SourceCrs::Wgs84
        }
        GeoJson::Feature(feature) => {
            let name = name_of(feature.properties.as_ref(), label);
            if let Some(geometry) = &feature.geometry {
                add_geometry(&mut vectors, geometry, name);
            }
            crs_member(path, feature.foreign_members.as_ref())?
        }
        GeoJson::FeatureCollection(collection) => {
            for feature in &collection.features {
                let name = name_of(feature.properties.as_ref(), label);
                if let Some(geometry) = &feature.geometry {
                    add_geometry(&mut vectors, geometry, name);
                }
            }
            crs_member(path, collection.foreign_members.as_ref())?
        }
    };
    super::drop_degenerate(&mut vectors);
    Ok(VectorFile { vectors, crs })
}

/// The property `label` as text (a string as it is, a number as JSON writes it).
fn name_of(properties: Option<&JsonObject>, label: &str) -> Option<String> {
    match properties?.get(label)? {
        serde_json::Value::String(s) => Some(s.clone()),
        serde_json::Value::Null => None,
        other => Some(other.to_string()),
    }
}

/// The older `crs` member's EPSG code (`urn:ogc:def:crs:EPSG::32611`, `EPSG:32611`), or
/// GeoJSON's own longitude and latitude where there is none.
fn crs_member(path: &Path, members: Option<&JsonObject>) -> Result<SourceCrs, VectorError> {
    let Some(crs) = members.and_then(|m| m.get("crs")) else {
        return Ok(SourceCrs::Wgs84);
    };
    let name = crs
        .pointer("/properties/name")
        .and_then(|n| n.as_str())
        .unwrap_or_default();
    if name.ends_with("CRS84") {
        return Ok(SourceCrs::Wgs84);
    }
    let code = name
        .rsplit(':')
        .next()
        .and_then(|code| code.parse::<u16>().ok());
    match code {
        Some(4326) => Ok(SourceCrs::Wgs84),
        Some(code) if name.to_ascii_uppercase().contains("EPSG") => Ok(SourceCrs::Epsg(code)),
        _ => Err(VectorError::UnknownCrs {
            path: path.to_owned(),
            crs: format!("the crs member {crs}"),
        }),
    }
}

fn add_geometry(vectors: &mut Vectors, geometry: &Geometry, name: Option<String>) {
    let xy = |p: &Position| {
        let s = p.as_slice();
        [
            s.first().copied().unwrap_or(f64::NAN),
            s.get(1).copied().unwrap_or(f64::NAN),
        ]
    };
    let line = |l: &[Position]| l.iter().map(xy).collect::<Vec<_>>();
    let polygon = |rings: &[Vec<Position>]| rings.iter().map(|r| line(r)).collect();
    match &geometry.value {
        GeometryValue::Point { coordinates } => vectors.points.push(NamedPoint {
            at: xy(coordinates),
            name,
        }),
        GeometryValue::MultiPoint { coordinates } => {
            vectors
                .points
                .extend(coordinates.iter().map(|p| NamedPoint {
                    at: xy(p),
                    name: name.clone(),
                }))
        }
        GeometryValue::LineString { coordinates } => vectors.lines.push(line(coordinates)),
        GeometryValue::MultiLineString { coordinates } => {
            vectors.lines.extend(coordinates.iter().map(|l| line(l)))
        }
        GeometryValue::Polygon { coordinates } => vectors.polygons.push(polygon(coordinates)),
        GeometryValue::MultiPolygon { coordinates } => vectors
            .polygons
            .extend(coordinates.iter().map(|p| polygon(p))),
        GeometryValue::GeometryCollection { geometries } => {
            for g in geometries {
                add_geometry(vectors, g, name.clone());
            }
        }
    }
}
