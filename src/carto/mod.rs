//! What cartographers make of a DEM besides pictures: contour lines ([`contours`], written
//! as GeoJSON by [`geojson`]), what is drawn over a still ([`draw`]: lines, fills and text),
//! the map plate over a still ([`plate`]: title, scale bar, north arrow, legend),
//! and the terrain as a solid block to print or share
//! ([`solid`], its surface a triangulated irregular network within an error bound, [`tin`]),
//! written as STL ([`stl`]) or as glTF binary with the hillshade as its texture ([`glb`]).

pub mod contours;
pub mod draw;
pub mod geojson;
pub mod glb;
pub mod overlay;
pub mod plate;
pub mod solid;
pub mod stl;
pub mod tin;
pub mod vector;
