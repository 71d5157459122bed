//! PNG heightmaps: 8- or 16-bit greyscale scaled by the user's vertical scale, or Mapbox
//! Terrain-RGB tiles (`h = -10000 + (R * 65536 + G * 256 + B) * 0.1`). Neither carries a
//! ground scale, so the cell size is the user's ([`HeightmapScale::metres_per_sample`](super::HeightmapScale)). A pixel with
//! zero alpha (or the `tRNS` transparent grey) is a void.
//!
//! Rows are decoded one at a time straight into the height grid.

use std::io::{BufRead, Seek};
use std::path::Path;

use ::png::{BitDepth, ColorType, Transformations};

use super::{Grid, LoadOptions, Monitor, PngEncoding, allocate_grid};
use crate::dem::DemError;

/// Terrain-RGB heights of real terrain lie in this range (the Mariana Trench to above
/// Everest); a colour picture almost always has pixels outside it, as its red channel must
/// stay at 0 to 2 for them.
const EARTH_HEIGHTS: std::ops::RangeInclusive<f32> = -11_000.0..=9_000.0;

/// zlib cannot shrink data by more than about 1032 to 1.
const MAX_DEFLATE_RATIO: f64 = 1032.0;

pub(super) fn read<R: BufRead + Seek>(
    path: &Path,
    reader: R,
    file_len: u64,
    options: &LoadOptions,
    monitor: &Monitor,
) -> Result<Grid, DemError> {
    let not_png =
        |e: ::png::DecodingError| DemError::malformed(path, format!("not a readable PNG: {e}"));
    let mut decoder = ::png::Decoder::new_with_limits(reader, ::png::Limits { bytes: usize::MAX });
    decoder.set_transformations(Transformations::EXPAND);
    let header = decoder.read_header_info().map_err(not_png)?;
    let (width, height) = (header.width as u64, header.height as u64);
    let (colour, depth) = (header.color_type, header.bit_depth);
    let encoding = match (colour, options.png_encoding) {
        (ColorType::Indexed, _) => {
            return Err(DemError::unsupported(
                path,
                "a palette PNG is a picture, not a heightmap (heightmaps are greyscale or Terrain-RGB)",
            ));
        }
        (ColorType::Grayscale | ColorType::GrayscaleAlpha, PngEncoding::TerrainRgb) => {
            return Err(DemError::unsupported(
                path,
                "a greyscale PNG cannot be Terrain-RGB",
            ));
        }
        (ColorType::Grayscale | ColorType::GrayscaleAlpha, _) => PngEncoding::Greyscale,
        (ColorType::Rgb | ColorType::Rgba, PngEncoding::Greyscale) => {
            return Err(DemError::unsupported(
                path,
                "a colour PNG is not a greyscale heightmap (it may be Terrain-RGB)",
            ));
        }
        (ColorType::Rgb | ColorType::Rgba, _) if depth != BitDepth::Eight => {
            return Err(DemError::unsupported(
                path,
                "a 16-bit colour PNG is a picture: Terrain-RGB tiles have 8 bits per channel",
            ));
        }
        (ColorType::Rgb | ColorType::Rgba, encoding) => encoding,
    };
    let bits_per_cell = match encoding {
        PngEncoding::Greyscale => depth as u8 as f64,
        _ => 24.0,
    };
    let mut heights = allocate_grid(
        path,
        width,
        height,
        bits_per_cell / 8.0,
        file_len,
        MAX_DEFLATE_RATIO,
        options,
    )?;
    let mut reader = decoder.read_info().map_err(not_png)?;
    let (out_colour, out_depth) = reader.output_color_type();
    let samples = out_colour.samples();
    let bytes_per_sample = if out_depth == BitDepth::Sixteen { 2 } else { 1 };
    let has_alpha = matches!(out_colour, ColorType::GrayscaleAlpha | ColorType::Rgba);
    let scale = options.heightmap.metres_per_unit;
    let width = width as usize;
    let sample = |px: &[u8], k: usize| -> u32 {
        match bytes_per_sample {
            2 => u16::from_be_bytes([px[2 * k], px[2 * k + 1]]) as u32,
            _ => px[k] as u32,
        }
    };
    let decode_row = |row: &[u8], out: &mut [f32]| {
        for (h, px) in out
            .iter_mut()
            .zip(row.chunks_exact(samples * bytes_per_sample))
        {
            *h = if has_alpha && sample(px, samples - 1) == 0 {
                f32::NAN
            } else if encoding == PngEncoding::Greyscale {
                (sample(px, 0) as f64 * scale) as f32
            } else {
                let rgb = (sample(px, 0) << 16) | (sample(px, 1) << 8) | sample(px, 2);
                (-10_000.0 + rgb as f64 * 0.1) as f32
            };
        }
    };
    if reader.info().interlaced {
        // Adam7 rows arrive in passes: decode the whole frame (1 to 4 bytes per cell, less
        // than the grid itself), then convert.
        let mut frame = vec![0u8; reader.output_buffer_size().unwrap_or(0)];
        let info = reader.next_frame(&mut frame).map_err(not_png)?;
        for (row, out) in frame
            .chunks_exact(info.line_size)
            .zip(heights.chunks_exact_mut(width))
        {
            decode_row(row, out);
        }
    } else {
        for (r, out) in heights.chunks_exact_mut(width).enumerate() {
            let row = reader.next_row().map_err(not_png)?.ok_or_else(|| {
                DemError::malformed(path, format!("the image ends after {r} rows"))
            })?;
            decode_row(row.data(), out);
            if r % 64 == 0 {
                monitor.check()?;
                monitor.report(0.9 * r as f32 / height as f32);
            }
        }
    }
    let format = match encoding {
        PngEncoding::Greyscale => format!("PNG heightmap ({}-bit greyscale)", depth as u8),
        _ => {
            if options.png_encoding == PngEncoding::Auto
                && let Some(h) = heights
                    .iter()
                    .find(|h| !h.is_nan() && !EARTH_HEIGHTS.contains(*h))
            {
                return Err(DemError::unsupported(
                    path,
                    format!(
                        "a colour picture, not a heightmap: as Terrain-RGB a pixel would be \
                         {h:.0} m high (choose the Terrain-RGB encoding to read it anyway)"
                    ),
                ));
            }
            "Terrain-RGB PNG".to_string()
        }
    };
    Ok(Grid {
        width,
        height: height as usize,
        heights,
        georef: None,
        cell_size: [options.heightmap.metres_per_sample; 2],
        format,
    })
}
