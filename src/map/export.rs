//! Writing maps: single-band 8-bit GeoTIFFs that carry the DEM's CRS and geotransform (so the
//! map lies exactly on the DEM in a GIS), or PNGs, chosen by the file's extension.
//!
//! The GeoTIFF's georeferencing is written pixel-is-area from the GDAL geotransform (whose
//! origin is a cell's corner): ModelPixelScale and ModelTiepoint for a north-up grid,
//! ModelTransformation for a rotated one. The GeoKeys name the CRS by its EPSG code where it
//! is known (SRTM tiles are EPSG:4326) and otherwise keep the source's own inline keys.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use tiff::encoder::{Compression, DeflateLevel, TiffEncoder, colortype::Gray8};
use tiff::tags::Tag;

use super::{MASK_NODATA, MapImage, SHADE_NODATA};
use crate::dem::{Crs, GeoRef};

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("cannot write {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot write {path}: {source}")]
    Tiff {
        path: PathBuf,
        source: tiff::TiffError,
    },
    #[error("cannot write {path}: {source}")]
    Png {
        path: PathBuf,
        source: image::ImageError,
    },
    #[error("{path}: unknown kind of image file (use .tif, .tiff or .png)")]
    UnknownExtension { path: PathBuf },
}

/// What a band holds, which decides its nodata value and how a PNG shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Band {
    Hillshade,
    /// 1 in shadow, 0 lit; a PNG shows shadow white (255) so the mask can be seen.
    ShadowMask,
}

/// Writes the map's hillshade to `path` (.tif / .tiff: GeoTIFF; .png: greyscale PNG).
pub fn write_hillshade(
    path: &Path,
    map: &MapImage,
    georef: Option<&GeoRef>,
) -> Result<(), ExportError> {
    write_band(path, map, &map.shade, Band::Hillshade, georef)
}

/// Writes the map's shadow mask to `path`: 1 in shadow, 0 lit, 255 on voids.
pub fn write_shadow_mask(
    path: &Path,
    map: &MapImage,
    georef: Option<&GeoRef>,
) -> Result<(), ExportError> {
    write_band(path, map, &map.mask(), Band::ShadowMask, georef)
}

fn write_band(
    path: &Path,
    map: &MapImage,
    data: &[u8],
    band: Band,
    georef: Option<&GeoRef>,
) -> Result<(), ExportError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let is_png = match ext.as_deref() {
        Some("tif" | "tiff") => false,
        Some("png") => true,
        _ => {
            return Err(ExportError::UnknownExtension {
                path: path.to_owned(),
            });
        }
    };
    // Written beside the target and renamed over it, so a failed write leaves no half file.
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    let result = if is_png {
        write_png(&tmp, path, map, data, band)
    } else {
        write_geotiff(&tmp, path, map, data, band, georef)
    };
    let result = result.and_then(|()| {
        std::fs::rename(&tmp, path).map_err(|source| ExportError::Io {
            path: path.to_owned(),
            source,
        })
    });
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

fn write_png(
    tmp: &Path,
    path: &Path,
    map: &MapImage,
    data: &[u8],
    band: Band,
) -> Result<(), ExportError> {
    let pixels: Vec<u8> = match band {
        Band::Hillshade => data.to_vec(),
        Band::ShadowMask => data.iter().map(|v| if *v == 1 { 255 } else { 0 }).collect(),
    };
    let picture =
        image::GrayImage::from_raw(map.width(), map.height(), pixels).expect("one byte per pixel");
    picture
        .save_with_format(tmp, image::ImageFormat::Png)
        .map_err(|source| ExportError::Png {
            path: path.to_owned(),
            source,
        })
}

fn write_geotiff(
    tmp: &Path,
    path: &Path,
    map: &MapImage,
    data: &[u8],
    band: Band,
    georef: Option<&GeoRef>,
) -> Result<(), ExportError> {
    let tiff_error = |source| ExportError::Tiff {
        path: path.to_owned(),
        source,
    };
    let file = File::create(tmp).map_err(|source| ExportError::Io {
        path: path.to_owned(),
        source,
    })?;
    let mut encoder = TiffEncoder::new(BufWriter::new(file))
        .map_err(tiff_error)?
        .with_compression(Compression::Deflate(DeflateLevel::Fast));
    let mut image = encoder
        .new_image::<Gray8>(map.width(), map.height())
        .map_err(tiff_error)?;
    let tags = image.encoder();
    if let (Some(georef), Some(t)) = (georef, map.geotransform) {
        if t[2] == 0.0 && t[4] == 0.0 {
            tags.write_tag(Tag::ModelPixelScaleTag, &[t[1], -t[5], 0.0][..])
                .map_err(tiff_error)?;
            tags.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, t[0], t[3], 0.0][..])
                .map_err(tiff_error)?;
        } else {
            let matrix = [
                t[1], t[2], 0.0, t[0], t[4], t[5], 0.0, t[3], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                1.0,
            ];
            tags.write_tag(Tag::ModelTransformationTag, &matrix[..])
                .map_err(tiff_error)?;
        }
        if let Some(keys) = geo_keys(georef) {
            tags.write_tag(Tag::GeoKeyDirectoryTag, &keys[..])
                .map_err(tiff_error)?;
        }
    }
    let nodata = match band {
        Band::Hillshade => SHADE_NODATA,
        Band::ShadowMask => MASK_NODATA,
    };
    tags.write_tag(Tag::GdalNodata, nodata.to_string().as_str())
        .map_err(tiff_error)?;
    image.write_data(data).map_err(tiff_error)
}

const GT_MODEL_TYPE: u16 = 1024;
const GT_RASTER_TYPE: u16 = 1025;
const GEOGRAPHIC_TYPE: u16 = 2048;
const PROJECTED_CS_TYPE: u16 = 3072;
const RASTER_PIXEL_IS_AREA: u16 = 1;

/// The GeoKeyDirectory for a CRS: model and raster type, then the EPSG code, or else the
/// source's inline keys (those that need no GeoDouble or GeoAscii parameters).
pub fn geo_keys(georef: &GeoRef) -> Option<Vec<u16>> {
    let (model, epsg_key, epsg) = match georef.crs {
        Crs::Projected { epsg, .. } => (1, PROJECTED_CS_TYPE, epsg),
        Crs::Geographic { epsg } => (2, GEOGRAPHIC_TYPE, epsg),
        Crs::None => return None,
    };
    let mut keys: Vec<[u16; 4]> = vec![
        [GT_MODEL_TYPE, 0, 1, model],
        [GT_RASTER_TYPE, 0, 1, RASTER_PIXEL_IS_AREA],
    ];
    match (epsg, &georef.geo_keys) {
        (Some(code), _) => keys.push([epsg_key, 0, 1, code]),
        (None, Some(raw)) if raw.len() >= 4 => {
            let inline = raw[4..]
                .chunks_exact(4)
                .filter(|k| k[1] == 0 && k[0] != GT_MODEL_TYPE && k[0] != GT_RASTER_TYPE)
                .map(|k| [k[0], k[1], k[2], k[3]]);
            keys.extend(inline);
        }
        _ => {}
    }
    keys.sort_by_key(|k| k[0]);
    let mut directory = vec![1, 1, 0, keys.len() as u16];
    directory.extend(keys.iter().flatten());
    Some(directory)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_srtm_tile_gets_geographic_wgs84_keys() {
        let georef = GeoRef {
            crs: Crs::Geographic { epsg: Some(4326) },
            transform: [0.0; 6],
            geo_keys: None,
            geotiff: None,
        };
        assert_eq!(
            geo_keys(&georef).unwrap(),
            vec![1, 1, 0, 3, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326]
        );
    }

    #[test]
    fn without_a_code_the_inline_keys_are_kept_and_the_raster_type_becomes_area() {
        // A source with pixel-is-point (1025 = 2), a projected citation in GeoAscii (kept
        // out: its text is not carried) and a user-defined linear unit inline.
        let raw = vec![
            1, 1, 0, 3, 1025, 0, 1, 2, 3073, 34737, 10, 0, 3076, 0, 1, 9001,
        ];
        let georef = GeoRef {
            crs: Crs::Projected {
                epsg: None,
                metres_per_unit: 1.0,
            },
            transform: [0.0; 6],
            geo_keys: Some(raw),
            geotiff: None,
        };
        let keys = geo_keys(&georef).unwrap();
        assert_eq!(
            keys,
            vec![1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3076, 0, 1, 9001]
        );
    }
}
