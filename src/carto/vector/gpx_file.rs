//! GPX by the `gpx` crate: tracks (each segment a line), routes (lines) and waypoints
//! (points named by their `name`), in longitude and latitude on WGS 84.

use std::io::BufReader;
use std::path::Path;

use super::{NamedPoint, SourceCrs, VectorError, VectorFile, Vectors};

pub(super) fn read(path: &Path) -> Result<VectorFile, VectorError> {
    let file = std::fs::File::open(path).map_err(|e| VectorError::unreadable(path, e))?;
    let gpx = gpx::read(BufReader::new(file)).map_err(|e| VectorError::malformed(path, e))?;
    let xy = |w: &gpx::Waypoint| {
        let p = w.point();
        [p.x(), p.y()]
    };
    let mut vectors = Vectors::default();
    for track in &gpx.tracks {
        for segment in &track.segments {
            vectors.lines.push(segment.points.iter().map(xy).collect());
        }
    }
    for route in &gpx.routes {
        vectors.lines.push(route.points.iter().map(xy).collect());
    }
    vectors.points = gpx
        .waypoints
        .iter()
        .map(|w| NamedPoint {
            at: xy(w),
            name: w.name.clone(),
        })
        .collect();
    super::drop_degenerate(&mut vectors);
    Ok(VectorFile {
        vectors,
        crs: SourceCrs::Wgs84,
    })
}
