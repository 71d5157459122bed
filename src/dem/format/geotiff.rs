//! GeoTIFF DEMs through the `tiff` crate: one band of 8- to 64-bit integers or 16- to
//! 64-bit floats, in strips or tiles, uncompressed, LZW, Deflate or PackBits, either byte
//! order, classic or BigTIFF. Of a Cloud-Optimized GeoTIFF (or any file with overviews) the
//! full-resolution image is read.
//!
//! Georeferencing comes from ModelTransformation, or ModelTiepoint with ModelPixelScale; the
//! GeoKeyDirectory says whether the CRS is geographic or projected and in which units; the
//! GDAL_NODATA tag gives the nodata value. All of these tags are kept in the
//! [`GeoRef`](crate::dem::GeoRef) so that an export can carry them unchanged.

use std::io::{Read, Seek};
use std::path::Path;

use tiff::decoder::{ChunkType, Decoder, DecodingResult, Limits};
use tiff::tags::{CompressionMethod, Tag};
use tiff::{ColorType, TiffError};

use super::{Grid, LoadOptions, Monitor, Nodata, allocate_grid, chunks, guess_crs};
use crate::dem::{Crs, DemError, GeoRef, GeoTiffTags, coarse_step, spread, stretch_to_coarse};

/// GeoKey ids (GeoTIFF 1.1, section 7).
const GT_MODEL_TYPE: u16 = 1024;
const GT_RASTER_TYPE: u16 = 1025;
const GEOGRAPHIC_TYPE: u16 = 2048;
const PROJECTED_CS_TYPE: u16 = 3072;
const PROJ_LINEAR_UNITS: u16 = 3076;
const PROJ_LINEAR_UNIT_SIZE: u16 = 3077;
const VERTICAL_UNITS: u16 = 4099;
/// The GeoKey value for "user-defined", which is no EPSG code.
const USER_DEFINED: u16 = 32767;
/// Band tops a coarse copy takes alone at fewest: a picture's worth of rows.
const FEWEST_BAND_TOPS: usize = 64;
/// NewSubfileType bits: a reduced-resolution copy (an overview), a transparency mask.
const REDUCED_RESOLUTION: u32 = 1;
const TRANSPARENCY_MASK: u32 = 4;

pub(super) fn read(
    path: &Path,
    reader: impl Read + Seek,
    file_len: u64,
    options: &LoadOptions,
    monitor: &Monitor,
) -> Result<Grid, DemError> {
    let tiff = |e: TiffError| tiff_error(path, e);
    let mut decoder = open_decoder(path, reader, options)?;
    skip_to_full_resolution(&mut decoder).map_err(tiff)?;
    let image = Image::of(path, &mut decoder)?;
    let heights = decode_current(path, &mut decoder, file_len, &image, options, monitor)?;
    let (width, height) = (image.width as usize, image.height as usize);
    Ok(image.grid(width, height, heights, options))
}

/// A coarse copy of the image, about `side` samples along its longer side, for a first
/// picture while the whole grid loads: the smallest overview at least that large (a COG's,
/// or any file's), or else every k-th sample of every k-th row, reading only the strips (or
/// rows of tiles) that hold those rows, or else, where those rows would have every tile
/// inflated through, rows interpolated between the tiles' top rows. Its samples span the full image's first to last
/// sample centres, so that it lies where the full grid will. `None` where the image is no
/// larger than `side`, or is coded in a way only the `tiff` crate decodes.
pub(super) fn read_coarse(
    path: &Path,
    reader: impl Read + Seek,
    file_len: u64,
    options: &LoadOptions,
    side: usize,
    monitor: &Monitor,
) -> Result<Option<Grid>, DemError> {
    let tiff = |e: TiffError| tiff_error(path, e);
    let mut decoder = open_decoder(path, reader, options)?;
    // Every image in the file but masks: (index, width, height, is an overview).
    let mut images = Vec::new();
    for index in 0.. {
        let subfile = decoder
            .find_tag_unsigned::<u32>(Tag::NewSubfileType)
            .map_err(tiff)?
            .unwrap_or(0);
        if subfile & TRANSPARENCY_MASK == 0 {
            let (w, h) = decoder.dimensions().map_err(tiff)?;
            images.push((
                index,
                w as usize,
                h as usize,
                subfile & REDUCED_RESOLUTION != 0,
            ));
        }
        if !decoder.more_images() {
            break;
        }
        decoder.next_image().map_err(tiff)?;
    }
    let Some(&(full, width, height, _)) = images.iter().find(|i| !i.3) else {
        return Ok(None);
    };
    if width.max(height) <= side || width < 2 || height < 2 {
        return Ok(None);
    }
    decoder.seek_to_image(full).map_err(tiff)?;
    let image = Image::of(path, &mut decoder)?;
    let mut overviews: Vec<_> = images
        .iter()
        .filter(|i| i.3 && i.1 >= 2 && i.2 >= 2)
        .collect();
    overviews.sort_by_key(|i| i.1.max(i.2));
    let overview = overviews
        .iter()
        .find(|i| i.1.max(i.2) >= side)
        .or(overviews.last());
    let (cols, rows, heights) = match overview {
        Some(&&(index, w, h, _)) => {
            decoder.seek_to_image(index).map_err(tiff)?;
            let overview = Image::of(path, &mut decoder)?;
            if overview.bits != image.bits {
                return Ok(None);
            }
            // The full image's nodata (an overview need not repeat the tag).
            let overview = Image {
                nodata: image.nodata,
                ..overview
            };
            let heights =
                decode_current(path, &mut decoder, file_len, &overview, options, monitor)?;
            (w, h, heights)
        }
        None => {
            let Some(layout) = chunks::Layout::of(&mut decoder, image.bits).map_err(tiff)? else {
                return Ok(None);
            };
            // At most `side` samples along the longer side, its first and last included.
            let step = coarse_step(width, height, side);
            let mut decode = |rows: &[usize], cols: &[usize]| {
                let reader = decoder.inner();
                layout.decode_sampled(path, reader, file_len, rows, cols, image.nodata, monitor)
            };
            match layout.band_tops(step, FEWEST_BAND_TOPS) {
                // Every band would be inflated through for rows `step` apart: the rows are
                // spread as evenly from the tops, the tops' heights interpolated between.
                Some(tops) => {
                    let rows = (height - 1) / tops[1] + 1;
                    let spacing = (height - 1) as f64 / (rows - 1) as f64;
                    let cols = spread(width, spacing.round() as usize);
                    let heights = decode(&tops, &cols)?;
                    let at: Vec<f64> = (0..rows).map(|i| i as f64 * spacing).collect();
                    (
                        cols.len(),
                        rows,
                        rows_between(&tops, &heights, cols.len(), &at),
                    )
                }
                None => {
                    let (cols, rows) = (spread(width, step), spread(height, step));
                    (cols.len(), rows.len(), decode(&rows, &cols)?)
                }
            }
        }
    };
    let mut grid = image.grid(cols, rows, heights, options);
    stretch_to_coarse(
        &mut grid.cell_size,
        grid.georef.as_mut(),
        [width, height],
        [cols, rows],
    );
    Ok(Some(grid))
}

/// Rows at the fractional positions `at`, each interpolated linearly between the two of the
/// `read` rows (ascending, spanning `at`) around it, whose `width` samples are in `heights`.
/// A void on either side is a void (NaN stays NaN).
fn rows_between(read: &[usize], heights: &[f32], width: usize, at: &[f64]) -> Vec<f32> {
    let mut rows = Vec::with_capacity(at.len() * width);
    for &y in at {
        let upper = read
            .partition_point(|&r| (r as f64) <= y)
            .clamp(1, read.len() - 1);
        let (r0, r1) = (read[upper - 1], read[upper]);
        let t = ((y - r0 as f64) / (r1 - r0) as f64) as f32;
        let (a, b) = (
            &heights[(upper - 1) * width..][..width],
            &heights[upper * width..][..width],
        );
        rows.extend(a.iter().zip(b).map(|(a, b)| a + t * (b - a)));
    }
    rows
}

/// Allocates the grid of the decoder's current image (described by `image`) and decodes the
/// image into it.
fn decode_current<R: Read + Seek>(
    path: &Path,
    decoder: &mut Decoder<R>,
    file_len: u64,
    image: &Image,
    options: &LoadOptions,
    monitor: &Monitor,
) -> Result<Vec<f32>, DemError> {
    let tiff = |e: TiffError| tiff_error(path, e);
    let (width, height) = (image.width, image.height);
    let mut heights = allocate_grid(
        path,
        width as u64,
        height as u64,
        image.bits as f64 / 8.0,
        file_len,
        largest_compression(decoder).map_err(tiff)?,
        options,
    )?;
    match chunks::Layout::of(decoder, image.bits).map_err(tiff)? {
        Some(layout) => layout.decode_into(
            path,
            decoder.inner(),
            file_len,
            &mut heights,
            image.nodata,
            monitor,
        )?,
        None => read_chunk_by_chunk(
            path,
            decoder,
            width,
            height,
            &mut heights,
            image.nodata,
            monitor,
        )?,
    }
    Ok(heights)
}

fn open_decoder<R: Read + Seek>(
    path: &Path,
    reader: R,
    options: &LoadOptions,
) -> Result<Decoder<R>, DemError> {
    let mut limits = Limits::default();
    // A chunk may be as large as the whole grid (a one-strip file); the grid's own size has
    // been checked against the budget by then, so allow as much as the budget.
    limits.decoding_buffer_size = usize::try_from(options.budget()).unwrap_or(usize::MAX);
    Ok(Decoder::new(reader)
        .map_err(|e| tiff_error(path, e))?
        .with_limits(limits))
}

/// The most the current image's compression can shrink its data.
fn largest_compression<R: Read + Seek>(decoder: &mut Decoder<R>) -> Result<f64, TiffError> {
    let compression = decoder.find_tag_unsigned::<u16>(Tag::Compression)?.map_or(
        CompressionMethod::None,
        CompressionMethod::from_u16_exhaustive,
    );
    Ok(match compression {
        CompressionMethod::None => 1.0,
        CompressionMethod::PackBits => 64.0,
        // A 12-bit LZW code stands for at most 4096 bytes; zlib tops out near 1032 to 1.
        CompressionMethod::LZW => 2731.0,
        _ => 1032.0,
    })
}

/// What the decoder's current image is: its size, sample bits, georeferencing and nodata.
struct Image {
    width: u32,
    height: u32,
    bits: u8,
    georef: Option<GeoRef>,
    nodata: Nodata,
    vertical_scale: f64,
    format: String,
}

impl Image {
    fn of<R: Read + Seek>(path: &Path, decoder: &mut Decoder<R>) -> Result<Image, DemError> {
        let tiff = |e: TiffError| tiff_error(path, e);
        let (width, height) = decoder.dimensions().map_err(tiff)?;
        let bits = match decoder.colortype().map_err(tiff)? {
            ColorType::Gray(bits) => bits,
            ColorType::Multiband { num_samples, .. } => {
                return Err(DemError::unsupported(
                    path,
                    format!("{num_samples} bands: demray reads single-band DEMs"),
                ));
            }
            other => {
                return Err(DemError::unsupported(
                    path,
                    format!("a {other:?} image is a picture, not a single band of heights"),
                ));
            }
        };
        let tags = read_geotiff_tags(decoder).map_err(tiff)?;
        let nodata = Nodata(
            decoder
                .find_tag(Tag::GdalNodata)
                .map_err(tiff)?
                .and_then(|v| v.into_string().ok())
                .and_then(|s| parse_nodata(&s)),
        );
        Ok(Image {
            width,
            height,
            bits,
            georef: georef_from_tags(&tags, width as usize, height as usize),
            nodata,
            vertical_scale: geo_key(&tags, VERTICAL_UNITS)
                .and_then(unit_in_metres)
                .unwrap_or(1.0),
            format: format!("GeoTIFF ({bits}-bit {})", sample_kind(decoder)),
        })
    }

    /// The grid of `heights`, `width` x `height` samples read from this image.
    fn grid(
        self,
        width: usize,
        height: usize,
        mut heights: Vec<f32>,
        options: &LoadOptions,
    ) -> Grid {
        if self.vertical_scale != 1.0 {
            heights
                .iter_mut()
                .for_each(|h| *h *= self.vertical_scale as f32);
        }
        Grid {
            width,
            height,
            heights,
            georef: self.georef,
            // Without georeferencing a TIFF has no ground scale: the user's, as for PNGs.
            cell_size: [options.heightmap.metres_per_sample; 2],
            format: self.format,
        }
    }
}

/// Decodes the image one chunk at a time through the `tiff` crate: the formats the parallel
/// path leaves to it (PackBits, 16-bit floats, other codecs).
fn read_chunk_by_chunk<R: Read + Seek>(
    path: &Path,
    decoder: &mut Decoder<R>,
    width: u32,
    height: u32,
    heights: &mut [f32],
    nodata: Nodata,
    monitor: &Monitor,
) -> Result<(), DemError> {
    let tiff = |e: TiffError| tiff_error(path, e);
    let (chunk_w, chunk_h) = decoder.chunk_dimensions();
    let chunks_across = width.div_ceil(chunk_w.max(1));
    let chunk_count = match decoder.get_chunk_type() {
        ChunkType::Strip => decoder.strip_count().map_err(tiff)?,
        ChunkType::Tile => decoder.tile_count().map_err(tiff)?,
    };
    let is_tiled = decoder.get_chunk_type() == ChunkType::Tile;
    // In u64: tiles of one cell over a grid of 2^16 x 2^16 already overflow a u32 count, and
    // a file saying fewer chunks than that is malformed, not a wrapped product.
    let expected_chunks = u64::from(height.div_ceil(chunk_h.max(1)))
        * u64::from(if is_tiled { chunks_across } else { 1 });
    if u64::from(chunk_count) < expected_chunks {
        return Err(DemError::malformed(
            path,
            format!(
                "{chunk_count} data chunks where {width} x {height} cells need {expected_chunks}"
            ),
        ));
    }
    // At most `chunk_count`, a u32, from here on.
    let expected_chunks = expected_chunks as u32;
    for index in 0..expected_chunks {
        let (col0, row0) = if is_tiled {
            (
                (index % chunks_across) * chunk_w,
                (index / chunks_across) * chunk_h,
            )
        } else {
            (0, index * chunk_h)
        };
        let (data_w, data_h) = decoder.chunk_data_dimensions(index);
        let chunk = decoder.read_chunk(index).map_err(tiff)?;
        let place = Placement {
            width: width as usize,
            height: height as usize,
            col0,
            row0,
            data_w,
            data_h,
        };
        match chunk {
            DecodingResult::U8(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::I8(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::U16(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::I16(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::U32(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::I32(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::U64(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::I64(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::F16(v) => place.copy(&v, heights, nodata, f64::from),
            DecodingResult::F32(v) => place.copy(&v, heights, nodata, |s| s as f64),
            DecodingResult::F64(v) => place.copy(&v, heights, nodata, |s| s),
        }
        monitor.check()?;
        monitor.report(0.9 * (index + 1) as f32 / expected_chunks as f32);
    }
    Ok(())
}

/// Where a decoded chunk's `data_w` x `data_h` samples go in the grid.
struct Placement {
    width: usize,
    height: usize,
    col0: u32,
    row0: u32,
    data_w: u32,
    data_h: u32,
}

impl Placement {
    fn copy<T: Copy>(
        &self,
        chunk: &[T],
        heights: &mut [f32],
        nodata: Nodata,
        to_f64: impl Fn(T) -> f64,
    ) {
        let (w, col0, row0) = (self.data_w as usize, self.col0 as usize, self.row0 as usize);
        // The decoder's chunk sizes are the file's word: keep them inside the grid.
        let rows = (self.data_h as usize).min(self.height.saturating_sub(row0));
        let cols = w.min(self.width.saturating_sub(col0));
        for (r, src) in chunk.chunks_exact(w.max(1)).take(rows).enumerate() {
            let start = (row0 + r) * self.width + col0;
            for (h, s) in heights[start..start + cols].iter_mut().zip(src) {
                *h = nodata.height(to_f64(*s));
            }
        }
    }
}

/// Moves past overviews and masks to the first full-resolution image; in a COG that is the
/// first one, but other writers put overviews first.
fn skip_to_full_resolution<R: Read + Seek>(decoder: &mut Decoder<R>) -> Result<(), TiffError> {
    loop {
        let subfile = decoder
            .find_tag_unsigned::<u32>(Tag::NewSubfileType)?
            .unwrap_or(0);
        if subfile & (REDUCED_RESOLUTION | TRANSPARENCY_MASK) == 0 || !decoder.more_images() {
            return Ok(());
        }
        decoder.next_image()?;
    }
}

fn sample_kind<R: Read + Seek>(decoder: &mut Decoder<R>) -> &'static str {
    match decoder.find_tag_unsigned::<u16>(Tag::SampleFormat) {
        Ok(Some(2)) => "integer",
        Ok(Some(3)) => "float",
        _ => "unsigned integer",
    }
}

/// The georeferencing tags of the current image, as stored.
struct FileTags {
    key_directory: Vec<u16>,
    other: GeoTiffTags,
}

fn read_geotiff_tags<R: Read + Seek>(decoder: &mut Decoder<R>) -> Result<FileTags, TiffError> {
    let mut f64s = |tag| -> Result<Vec<f64>, TiffError> {
        decoder
            .find_tag(tag)?
            .map_or(Ok(Vec::new()), |v| v.into_f64_vec())
    };
    let pixel_scale = f64s(Tag::ModelPixelScaleTag)?;
    let tiepoints = f64s(Tag::ModelTiepointTag)?;
    let transformation = f64s(Tag::ModelTransformationTag)?;
    let double_params = f64s(Tag::GeoDoubleParamsTag)?;
    let key_directory = decoder
        .find_tag(Tag::GeoKeyDirectoryTag)?
        .map_or(Ok(Vec::new()), |v| v.into_u16_vec())?;
    let ascii_params = decoder
        .find_tag(Tag::GeoAsciiParamsTag)?
        .map_or(Ok(String::new()), |v| v.into_string())?;
    Ok(FileTags {
        key_directory,
        other: GeoTiffTags {
            double_params,
            ascii_params,
            pixel_scale,
            tiepoints,
            transformation,
        },
    })
}

/// A GeoKey's value: a short stored in the directory, or the first of its doubles.
fn geo_key(tags: &FileTags, key: u16) -> Option<f64> {
    let entries = tags.key_directory.get(4..)?;
    let entry = entries.chunks_exact(4).find(|e| e[0] == key)?;
    match entry[1] {
        0 => Some(entry[3] as f64),
        34736 => tags.other.double_params.get(entry[3] as usize).copied(),
        _ => None,
    }
}

/// An EPSG unit of length in metres.
fn unit_in_metres(code: f64) -> Option<f64> {
    match code as u32 {
        9001 => Some(1.0),
        9002 => Some(0.3048),
        9003 => Some(1200.0 / 3937.0),
        9036 => Some(1000.0),
        _ => None,
    }
}

fn georef_from_tags(tags: &FileTags, width: usize, height: usize) -> Option<GeoRef> {
    let m = &tags.other.transformation;
    let mut transform = if m.len() >= 8 {
        [m[3], m[0], m[1], m[7], m[4], m[5]]
    } else if tags.other.pixel_scale.len() >= 2 && tags.other.tiepoints.len() >= 6 {
        let (s, t) = (&tags.other.pixel_scale, &tags.other.tiepoints);
        [
            t[3] - t[0] * s[0],
            s[0],
            0.0,
            t[4] + t[1] * s[1],
            0.0,
            -s[1],
        ]
    } else {
        return None;
    };
    if !transform.iter().all(|v| v.is_finite()) {
        return None;
    }
    // PixelIsPoint: the tie point is a cell's centre; GDAL's transform is of its corner.
    if geo_key(tags, GT_RASTER_TYPE) == Some(2.0) {
        transform[0] -= 0.5 * (transform[1] + transform[2]);
        transform[3] -= 0.5 * (transform[4] + transform[5]);
    }
    let epsg = |key| {
        geo_key(tags, key)
            .map(|c| c as u16)
            .filter(|c| *c != USER_DEFINED && *c != 0)
    };
    let crs = match geo_key(tags, GT_MODEL_TYPE) {
        Some(1.0) => {
            let metres_per_unit = match geo_key(tags, PROJ_LINEAR_UNITS) {
                Some(c) if c as u16 == USER_DEFINED => geo_key(tags, PROJ_LINEAR_UNIT_SIZE),
                Some(c) => unit_in_metres(c),
                None => None,
            };
            Crs::Projected {
                epsg: epsg(PROJECTED_CS_TYPE),
                metres_per_unit: metres_per_unit.unwrap_or(1.0),
            }
        }
        Some(2.0) => Crs::Geographic {
            epsg: epsg(GEOGRAPHIC_TYPE),
        },
        _ => guess_crs(&transform, width, height),
    };
    Some(GeoRef {
        crs,
        transform,
        geo_keys: Some(tags.key_directory.clone()).filter(|k| !k.is_empty()),
        geotiff: Some(tags.other.clone()),
    })
}

/// The georeferencing of the image `decoder` stands on, if it has any (for images other than
/// DEMs: a drape).
pub(crate) fn georef_of<R: Read + Seek>(
    decoder: &mut Decoder<R>,
) -> Result<Option<GeoRef>, TiffError> {
    let (width, height) = decoder.dimensions()?;
    let tags = read_geotiff_tags(decoder)?;
    Ok(georef_from_tags(&tags, width as usize, height as usize))
}

/// GDAL writes the nodata value as text: "-32768", "nan", "-3.4028234663852886e+38".
fn parse_nodata(text: &str) -> Option<f32> {
    let text = text.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    text.parse::<f64>().ok().map(|v| v as f32)
}

fn tiff_error(path: &Path, e: TiffError) -> DemError {
    match e {
        TiffError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            DemError::malformed(path, "the TIFF ends early (truncated?)")
        }
        TiffError::IoError(io) => DemError::io(path, io),
        TiffError::UnsupportedError(u) => {
            DemError::unsupported(path, format!("TIFF feature not read: {u}"))
        }
        TiffError::LimitsExceeded => {
            DemError::malformed(path, "the TIFF asks for more memory than its size allows")
        }
        other => DemError::malformed(path, format!("not a readable TIFF: {other}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nodata_text_as_gdal_writes_it() {
        assert_eq!(parse_nodata("-32768"), Some(-32768.0));
        assert!(parse_nodata("nan").unwrap().is_nan());
        assert_eq!(parse_nodata("3.40282346638529e+38\0"), Some(f32::MAX));
        assert_eq!(parse_nodata("-3.4028234663852886e+38"), Some(f32::MIN));
        assert_eq!(parse_nodata("none"), None);
    }
}
