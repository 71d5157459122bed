//! What cartographers make of a DEM besides pictures: contour lines ([`contours`], written
//! as GeoJSON by [`geojson`]).

pub mod contours;
pub mod geojson;
