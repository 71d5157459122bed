//! SRTM `.hgt` tiles: square grids of big-endian int16 heights, -32768 for voids, placed by
//! the file name alone (`N42E001` is the tile from 42 to 43 N and 1 to 2 E).

use std::path::Path;

use crate::dem::{Crs, Dem, DemError, GeoRef, metres_per_degree};

const VOID: i16 = -32768;

pub fn read(path: &Path, bytes: &[u8]) -> Result<Dem, DemError> {
    let side = match bytes.len() {
        n if n == 3601 * 3601 * 2 => 3601,
        n if n == 1201 * 1201 * 2 => 1201,
        0 => return Err(DemError::malformed(path, "the file is empty")),
        n => {
            return Err(DemError::malformed(
                path,
                format!(
                    "{n} bytes is neither an SRTM1 (3601 x 3601) nor an SRTM3 (1201 x 1201) tile"
                ),
            ));
        }
    };
    let (lat, lon) = tile_origin(path).ok_or_else(|| {
        DemError::malformed(
            path,
            "the name does not say where the tile lies (like N42E001.hgt)",
        )
    })?;
    let heights: Vec<f32> = bytes
        .chunks_exact(2)
        .map(|b| match i16::from_be_bytes([b[0], b[1]]) {
            VOID => f32::NAN,
            h => h as f32,
        })
        .collect();
    let step = 1.0 / (side - 1) as f64;
    let (m_lat, m_lon) = metres_per_degree(lat as f64 + 0.5);
    let mut dem = Dem::from_heights(side, side, heights, [step * m_lon, step * m_lat]);
    // Samples lie on the tile's edges, so the first cell's corner is half a step outside.
    dem.georef = Some(GeoRef {
        crs: Crs::Geographic { epsg: Some(4326) },
        transform: [
            lon as f64 - step / 2.0,
            step,
            0.0,
            lat as f64 + 1.0 + step / 2.0,
            0.0,
            -step,
        ],
        geo_keys: None,
    });
    dem.format = format!("SRTM{} hgt", if side == 3601 { 1 } else { 3 });
    Ok(dem)
}

/// The south-west corner (latitude, longitude) from a name like `N42E001` or `s05w071`.
fn tile_origin(path: &Path) -> Option<(i32, i32)> {
    let stem = path.file_stem()?.to_str()?.to_ascii_uppercase();
    let b = stem.as_bytes();
    if b.len() < 7 {
        return None;
    }
    let lat: i32 = stem.get(1..3)?.parse().ok()?;
    let lon: i32 = stem.get(4..7)?.parse().ok()?;
    let lat = match b[0] {
        b'N' => lat,
        b'S' => -lat,
        _ => return None,
    };
    let lon = match b[3] {
        b'E' => lon,
        b'W' => -lon,
        _ => return None,
    };
    ((-90..90).contains(&lat) && (-180..180).contains(&lon)).then_some((lat, lon))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_names_give_the_south_west_corner() {
        assert_eq!(tile_origin(Path::new("a/N42E001.hgt")), Some((42, 1)));
        assert_eq!(tile_origin(Path::new("s05w071.hgt")), Some((-5, -71)));
        assert_eq!(tile_origin(Path::new("X42E001.hgt")), None);
        assert_eq!(tile_origin(Path::new("tile.hgt")), None);
    }
}
