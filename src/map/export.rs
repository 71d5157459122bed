//! Writing maps: GeoTIFFs that carry the DEM's CRS and geotransform (so the map lies exactly
//! on the DEM in a GIS), or PNGs, chosen by the file's extension. Hillshades and shadow
//! masks are one 8-bit band, colour maps three, the sky-view factor one float32 band (0 to
//! 1, nodata -1 on voids; a PNG maps it to 1..255 with 0 on voids, as a hillshade).
//!
//! The GeoTIFF's georeferencing is written pixel-is-area from the GDAL geotransform (whose
//! origin is a cell's corner): ModelPixelScale and ModelTiepoint for a north-up grid,
//! ModelTransformation for a rotated one. The GeoKeys name the CRS by its EPSG code where it
//! is known (SRTM tiles are EPSG:4326) and otherwise keep the source's own inline keys.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use flate2::write::ZlibEncoder;
use rayon::prelude::*;
use tiff::encoder::colortype::{ColorType, Gray8, Gray32Float, RGB8};
use tiff::encoder::{DirectoryEncoder, TiffEncoder};
use tiff::tags::{CompressionMethod, Tag};

use super::{MASK_NODATA, MapImage, SHADE_NODATA};
use crate::dem::{Crs, Dem, GeoRef};
use crate::look::skyview::SkyViewFactor;
use crate::support::output::{WriteError, stage};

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

/// The sky-view factor's GeoTIFF nodata value, on voids.
pub const SKY_VIEW_NODATA: f32 = -1.0;

/// A raster to write: its pixels as the GeoTIFF holds them and as a PNG shows them.
enum Raster<'a> {
    /// One byte a pixel; the PNG shows `png` instead where it differs (a mask drawn visible).
    Gray8 {
        tiff: &'a [u8],
        png: Option<Vec<u8>>,
        nodata: u8,
    },
    Float32 {
        tiff: &'a [f32],
        png: Vec<u8>,
        nodata: f32,
    },
    Rgb8(&'a [u8]),
}

/// Where a raster lies: its size and geotransform, and the CRS of the DEM it came from.
struct Placement<'a> {
    width: u32,
    height: u32,
    geotransform: Option<[f64; 6]>,
    georef: Option<&'a GeoRef>,
}

/// Writes the map's hillshade to `path` (.tif / .tiff: GeoTIFF; .png: greyscale PNG).
pub fn write_hillshade(
    path: &Path,
    map: &MapImage,
    georef: Option<&GeoRef>,
) -> Result<(), ExportError> {
    let raster = Raster::Gray8 {
        tiff: &map.shade,
        png: None,
        nodata: SHADE_NODATA,
    };
    write_raster(path, &placement(map, georef), raster)
}

/// Writes the map's shadow mask to `path`: 1 in shadow, 0 lit, 255 on voids (a PNG shows
/// shadow white so the mask can be seen).
pub fn write_shadow_mask(
    path: &Path,
    map: &MapImage,
    georef: Option<&GeoRef>,
) -> Result<(), ExportError> {
    let mask = map.mask();
    let png = mask.iter().map(|v| if *v == 1 { 255 } else { 0 }).collect();
    let raster = Raster::Gray8 {
        tiff: &mask,
        png: Some(png),
        nodata: MASK_NODATA,
    };
    write_raster(path, &placement(map, georef), raster)
}

/// Writes a colour map (RGB, three bytes a pixel, as [`super::colour_map`] makes it) of the
/// map's size and place.
pub fn write_colour(
    path: &Path,
    map: &MapImage,
    rgb: &[u8],
    georef: Option<&GeoRef>,
) -> Result<(), ExportError> {
    write_raster(path, &placement(map, georef), Raster::Rgb8(rgb))
}

/// Writes the sky-view factor of `dem`: one value per sample, on the DEM's own grid.
pub fn write_sky_view(path: &Path, dem: &Dem, svf: &SkyViewFactor) -> Result<(), ExportError> {
    let values: Vec<f32> = svf
        .values
        .iter()
        .zip(dem.valid.iter())
        .map(|(v, valid)| if valid { *v } else { SKY_VIEW_NODATA })
        .collect();
    let png = svf
        .values
        .iter()
        .zip(dem.valid.iter())
        .map(|(v, valid)| {
            if valid {
                super::hillshade::shade_byte(*v as f64)
            } else {
                SHADE_NODATA
            }
        })
        .collect();
    let placement = Placement {
        width: svf.width as u32,
        height: svf.height as u32,
        geotransform: dem.georef.as_ref().map(|g| g.transform),
        georef: dem.georef.as_ref(),
    };
    let raster = Raster::Float32 {
        tiff: &values,
        png,
        nodata: SKY_VIEW_NODATA,
    };
    write_raster(path, &placement, raster)
}

fn placement<'a>(map: &MapImage, georef: Option<&'a GeoRef>) -> Placement<'a> {
    Placement {
        width: map.width(),
        height: map.height(),
        geotransform: map.geotransform,
        georef,
    }
}

fn write_raster(path: &Path, placement: &Placement, raster: Raster) -> Result<(), ExportError> {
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
    // The typed error of the encoder, kept beside the staged write's text.
    let mut failure = None;
    let io = |e: WriteError| ExportError::Io {
        path: path.to_owned(),
        source: std::io::Error::other(e.reason),
    };
    let staged = stage(path, |out| {
        let written = if is_png {
            write_png(out, path, placement, raster)
        } else {
            write_geotiff(out, path, placement, raster)
        };
        written.map_err(|e| {
            let reason = e.to_string();
            failure = Some(e);
            reason
        })
    });
    match staged {
        Ok(staged) => staged.commit().map_err(io),
        Err(e) => Err(failure.unwrap_or_else(|| io(e))),
    }
}

/// Where a raster's bytes go: the staged file of [`stage`].
type Out<'a> = &'a mut BufWriter<File>;

fn write_png(
    out: Out,
    path: &Path,
    placement: &Placement,
    raster: Raster,
) -> Result<(), ExportError> {
    let (w, h) = (placement.width, placement.height);
    let saved = match raster {
        Raster::Gray8 { tiff, png, .. } => {
            let pixels = png.unwrap_or_else(|| tiff.to_vec());
            image::GrayImage::from_raw(w, h, pixels)
                .expect("one byte per pixel")
                .write_to(out, image::ImageFormat::Png)
        }
        Raster::Float32 { png, .. } => image::GrayImage::from_raw(w, h, png)
            .expect("one byte per pixel")
            .write_to(out, image::ImageFormat::Png),
        Raster::Rgb8(rgb) => image::RgbImage::from_raw(w, h, rgb.to_vec())
            .expect("three bytes per pixel")
            .write_to(out, image::ImageFormat::Png),
    };
    saved.map_err(|source| ExportError::Png {
        path: path.to_owned(),
        source,
    })
}

fn write_geotiff(
    out: Out,
    path: &Path,
    placement: &Placement,
    raster: Raster,
) -> Result<(), ExportError> {
    match raster {
        Raster::Gray8 { tiff, nodata, .. } => {
            write_geotiff_of::<Gray8>(out, path, placement, tiff, Some(nodata.to_string()))
        }
        Raster::Float32 { tiff, nodata, .. } => {
            write_geotiff_of::<Gray32Float>(out, path, placement, tiff, Some(nodata.to_string()))
        }
        Raster::Rgb8(rgb) => write_geotiff_of::<RGB8>(out, path, placement, rgb, None),
    }
}

/// Rows per strip: strips of about a megabyte, as the `tiff` crate cuts them, so that every
/// thread has strips to compress.
const STRIP_BYTES: usize = 1 << 20;

fn write_geotiff_of<C: ColorType>(
    out: Out,
    path: &Path,
    placement: &Placement,
    data: &[C::Inner],
    nodata: Option<String>,
) -> Result<(), ExportError>
where
    C::Inner: Sample,
{
    let tiff_error = |source| ExportError::Tiff {
        path: path.to_owned(),
        source,
    };
    let samples_per_pixel = C::BITS_PER_SAMPLE.len();
    let row_samples = placement.width as usize * samples_per_pixel;
    let row_bytes = row_samples * size_of::<C::Inner>();
    let rows_per_strip = STRIP_BYTES.div_ceil(row_bytes).max(1);
    // The strips are compressed on every thread (one thread took longer than the whole map
    // on a grid of 10^8 cells), then written in order.
    let strips: Vec<Vec<u8>> = data[..row_samples * placement.height as usize]
        .par_chunks(rows_per_strip * row_samples)
        .map(|strip| C::Inner::compress(strip, row_samples, samples_per_pixel))
        .collect::<std::io::Result<_>>()
        .map_err(|source| ExportError::Io {
            path: path.to_owned(),
            source,
        })?;
    let mut encoder = TiffEncoder::new(out).map_err(tiff_error)?;
    let mut tags = encoder.image_directory().map_err(tiff_error)?;
    let write = |tags: &mut DirectoryEncoder<_, _>| -> tiff::TiffResult<()> {
        tags.write_tag(Tag::ImageWidth, placement.width)?;
        tags.write_tag(Tag::ImageLength, placement.height)?;
        tags.write_tag(Tag::Compression, CompressionMethod::Deflate.to_u16())?;
        tags.write_tag(Tag::Predictor, C::Inner::PREDICTOR)?;
        tags.write_tag(Tag::PhotometricInterpretation, C::TIFF_VALUE.to_u16())?;
        tags.write_tag(Tag::SamplesPerPixel, samples_per_pixel as u16)?;
        tags.write_tag(Tag::BitsPerSample, C::BITS_PER_SAMPLE)?;
        let formats: Vec<u16> = C::SAMPLE_FORMAT.iter().map(|f| f.to_u16()).collect();
        tags.write_tag(Tag::SampleFormat, &formats[..])?;
        tags.write_tag(Tag::RowsPerStrip, rows_per_strip as u32)?;
        let (mut offsets, mut counts) = (Vec::new(), Vec::new());
        for strip in &strips {
            offsets.push(u32::try_from(tags.write_data(&strip[..])?)?);
            counts.push(u32::try_from(strip.len())?);
        }
        tags.write_tag(Tag::StripOffsets, &offsets[..])?;
        tags.write_tag(Tag::StripByteCounts, &counts[..])?;
        if let (Some(georef), Some(t)) = (placement.georef, placement.geotransform) {
            if t[2] == 0.0 && t[4] == 0.0 {
                tags.write_tag(Tag::ModelPixelScaleTag, &[t[1], -t[5], 0.0][..])?;
                tags.write_tag(Tag::ModelTiepointTag, &[0.0, 0.0, 0.0, t[0], t[3], 0.0][..])?;
            } else {
                let matrix = [
                    t[1], t[2], 0.0, t[0], t[4], t[5], 0.0, t[3], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                    0.0, 1.0,
                ];
                tags.write_tag(Tag::ModelTransformationTag, &matrix[..])?;
            }
            if let Some(keys) = geo_keys(georef) {
                tags.write_tag(Tag::GeoKeyDirectoryTag, &keys[..])?;
            }
        }
        if let Some(nodata) = &nodata {
            tags.write_tag(Tag::GdalNodata, nodata.as_str())?;
        }
        Ok(())
    };
    write(&mut tags).map_err(tiff_error)?;
    tags.finish().map_err(tiff_error)
}

/// A sample type of the rasters written: its Deflate coding of a strip (in this machine's byte
/// order, which the TIFF header declares), and the TIFF predictor it is coded with.
trait Sample: Copy + Sync {
    const PREDICTOR: u16;
    fn compress(
        strip: &[Self],
        row_samples: usize,
        samples_per_pixel: usize,
    ) -> std::io::Result<Vec<u8>>;
}

/// Bytes are coded as differences from the same channel of the pixel before (TIFF's
/// horizontal predictor), which shaded relief keeps near zero, by `fdeflate`: a fixed code
/// made for such differences, several times faster than zlib's fastest level.
impl Sample for u8 {
    const PREDICTOR: u16 = 2;
    fn compress(
        strip: &[u8],
        row_samples: usize,
        samples_per_pixel: usize,
    ) -> std::io::Result<Vec<u8>> {
        let mut differences = strip.to_vec();
        for row in differences.chunks_exact_mut(row_samples) {
            for i in (samples_per_pixel..row.len()).rev() {
                row[i] = row[i].wrapping_sub(row[i - samples_per_pixel]);
            }
        }
        Ok(fdeflate::compress_to_vec(&differences))
    }
}

impl Sample for f32 {
    const PREDICTOR: u16 = 1;
    fn compress(strip: &[f32], _: usize, _: usize) -> std::io::Result<Vec<u8>> {
        let bytes: Vec<u8> = strip.iter().flat_map(|v| v.to_ne_bytes()).collect();
        let mut zlib = ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        zlib.write_all(&bytes)?;
        zlib.finish()
    }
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
