//! SRTM `.hgt` tiles: square grids of big-endian int16 heights, -32768 for voids, placed by
//! the file name alone (`N42E001` is the tile from 42 to 43 N and 1 to 2 E).

use std::io::Read;
use std::path::Path;

use super::{Grid, LoadOptions, Monitor, Nodata, allocate_grid};
use crate::dem::{Crs, DemError, GeoRef};

const VOID: f64 = -32768.0;

pub(super) fn read(
    path: &Path,
    mut reader: impl Read,
    file_len: u64,
    options: &LoadOptions,
    monitor: &Monitor,
) -> Result<Grid, DemError> {
    let side = match file_len {
        n if n == 3601 * 3601 * 2 => 3601,
        n if n == 1201 * 1201 * 2 => 1201,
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
    let mut heights = allocate_grid(path, side as u64, side as u64, 2.0, file_len, 1.0, options)?;
    let nodata = Nodata(Some(VOID as f32));
    let mut row = vec![0u8; side * 2];
    for (r, out) in heights.chunks_exact_mut(side).enumerate() {
        reader
            .read_exact(&mut row)
            .map_err(|e| DemError::io(path, e))?;
        for (h, b) in out.iter_mut().zip(row.chunks_exact(2)) {
            *h = nodata.height(i16::from_be_bytes([b[0], b[1]]) as f64);
        }
        if r % 64 == 0 {
            monitor.check()?;
            monitor.report(0.9 * r as f32 / side as f32);
        }
    }
    let step = 1.0 / (side - 1) as f64;
    // Samples lie on the tile's edges, so the first cell's corner is half a step outside.
    let georef = GeoRef {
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
        geotiff: None,
    };
    Ok(Grid {
        width: side,
        height: side,
        heights,
        georef: Some(georef),
        cell_size: [0.0; 2],
        format: format!("SRTM{} hgt", if side == 3601 { 1 } else { 3 }),
    })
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
