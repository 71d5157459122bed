//! A georeferenced image draped over the terrain: the paper's texture field, an orthophoto or
//! a scanned map whose colours the surface takes where the image covers it.
//!
//! Rules: the image is a GeoTIFF (its ModelTransformation or tie point and pixel scale), or
//! a PNG, JPEG or TIFF with a world file beside it (`.pgw`, `.jgw`, `.tfw`, or the extension
//! with `w` added, or `.wld`); 8- or 16-bit grey, grey and alpha, RGB or RGBA. It must be
//! in the DEM's CRS (nothing is reprojected): a GeoTIFF's keys, or a `.prj` beside a world
//! file, are compared with the DEM's as a mosaic's tiles are, and an image with no CRS of
//! its own is taken to be in the DEM's. An image that does not overlap the DEM is refused,
//! and one of more than [`MAX_DRAPE_PIXELS`] is refused before anything is allocated.
//!
//! Each surface point's map position is found from the DEM's geotransform, and the image is
//! sampled there bilinearly between pixel centres, colours weighted by their alpha (so a
//! transparent pixel lends no colour to its neighbours). Outside the image there is no
//! colour; the ramp's shows.

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::dem::format::asc::crs_from_prj;
use crate::dem::format::geotiff::georef_of;
use crate::dem::{Crs, Dem};

/// The most pixels a drape may have: 16384 x 16384, 1 GiB as RGBA and twice that at the
/// peak of decoding.
pub const MAX_DRAPE_PIXELS: u64 = 16384 * 16384;

/// Why an image cannot be draped. Every variant names the image's file.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DrapeError {
    #[error("drape {path}: {reason}")]
    Unreadable { path: PathBuf, reason: String },
    #[error(
        "drape {path}: {width} x {height} pixels is too large: a drape has at most \
         {MAX_DRAPE_PIXELS} pixels"
    )]
    TooLarge {
        path: PathBuf,
        width: u64,
        height: u64,
    },
    #[error(
        "drape {path}: no georeferencing: it needs GeoTIFF tags or a world file beside it \
         ({world_files})"
    )]
    NoGeoreferencing { path: PathBuf, world_files: String },
    #[error("drape {path}: the DEM ({dem}) has no georeferencing to place an image by")]
    DemNotGeoreferenced { path: PathBuf, dem: String },
    #[error(
        "drape {path}: its CRS is {drape:?} and the DEM's {dem:?}: the image must be in the \
         DEM's CRS (reproject it, e.g. gdalwarp -t_srs)"
    )]
    OtherCrs { path: PathBuf, drape: Crs, dem: Crs },
    #[error(
        "drape {path}: it does not overlap the DEM: it covers x {} to {}, y {} to {} in their \
         CRS, the DEM x {} to {}, y {} to {}",
        drape[0], drape[1], drape[2], drape[3], dem[0], dem[1], dem[2], dem[3]
    )]
    NoOverlap {
        path: PathBuf,
        /// West, east, south, north.
        drape: [f64; 4],
        dem: [f64; 4],
    },
}

impl crate::stage::Bytes for Drape {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.pixels)
    }
}

/// An image placed on a DEM.
#[derive(Debug)]
pub struct Drape {
    pub path: PathBuf,
    pub width: usize,
    pub height: usize,
    /// RGBA, rows from the top.
    pixels: Vec<[u8; 4]>,
    /// From the DEM's local frame (x, y in metres) to the image's pixel coordinates, pixel
    /// (i, j)'s centre at (i + 0.5, j + 0.5).
    to_pixel: Affine,
}

/// A 2-D affine map in GDAL's order: `(a + b x + c y, d + e x + f y)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Affine(pub(crate) [f64; 6]);

impl Affine {
    pub(crate) fn apply(&self, x: f64, y: f64) -> (f64, f64) {
        let t = &self.0;
        (t[0] + t[1] * x + t[2] * y, t[3] + t[4] * x + t[5] * y)
    }

    /// `self` after `inner`.
    pub(crate) fn after(&self, inner: &Affine) -> Affine {
        let (o, i) = (&self.0, &inner.0);
        let (a, d) = self.apply(i[0], i[3]);
        Affine([
            a,
            o[1] * i[1] + o[2] * i[4],
            o[1] * i[2] + o[2] * i[5],
            d,
            o[4] * i[1] + o[5] * i[4],
            o[4] * i[2] + o[5] * i[5],
        ])
    }

    pub(crate) fn inverse(&self) -> Option<Affine> {
        let t = &self.0;
        let det = t[1] * t[5] - t[2] * t[4];
        if !(det.is_finite() && det != 0.0) {
            return None;
        }
        let (b, c, e, f) = (t[5] / det, -t[2] / det, -t[4] / det, t[1] / det);
        Some(Affine([
            -(b * t[0] + c * t[3]),
            b,
            c,
            -(e * t[0] + f * t[3]),
            e,
            f,
        ]))
    }

    /// The bounding box (west, east, south, north) of the grid of `width` x `height` cells
    /// this transform places.
    fn bounds(&self, width: usize, height: usize) -> [f64; 4] {
        let corners = [(0.0, 0.0), (width as f64, 0.0), (0.0, height as f64)]
            .into_iter()
            .chain([(width as f64, height as f64)])
            .map(|(x, y)| self.apply(x, y));
        corners.fold(
            [
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ],
            |[w, e, s, n], (x, y)| [w.min(x), e.max(x), s.min(y), n.max(y)],
        )
    }
}

/// The map from the DEM's local frame (metres from its centre, x east, y north) to its CRS
/// by the geotransform `transform`: the one conversion between the two, which drapes and
/// vector overlays share.
pub(crate) fn local_to_crs(dem: &Dem, transform: &[f64; 6]) -> Affine {
    Affine(*transform).after(&local_to_cells(dem))
}

/// The map from the DEM's local frame to its grid's cell coordinates, in which cell (col,
/// row) spans [col, col + 1] x [row, row + 1] and its sample sits at the middle.
pub(crate) fn local_to_cells(dem: &Dem) -> Affine {
    // The local frame's (x, y) is sample (u, v) = (x / cx + (w - 1) / 2, (h - 1) / 2 -
    // y / cy), whose centre is the geotransform's cell corner plus a half.
    let [cx, cy] = dem.cell_size;
    let half = |n: usize| (n.max(1) - 1) as f64 / 2.0 + 0.5;
    Affine([
        half(dem.width),
        1.0 / cx,
        0.0,
        half(dem.height),
        0.0,
        -1.0 / cy,
    ])
}

/// An image file's kind, from its first bytes.
#[derive(Clone, Copy)]
enum Kind {
    Tiff,
    /// PNG or JPEG, which carry no georeferencing of their own.
    Picture,
}

/// What an image's header says: its size and the georeferencing it carries.
struct Header {
    width: usize,
    height: usize,
    /// From pixel corners to the CRS, and the CRS where the file says.
    transform: Option<[f64; 6]>,
    crs: Option<Crs>,
}

impl Drape {
    /// Reads the image at `path` and places it on `dem`.
    pub fn read(path: &Path, dem: &Dem) -> Result<Drape, DrapeError> {
        let unreadable = |reason: String| unreadable(path, reason);
        let Some(georef) = &dem.georef else {
            return Err(DrapeError::DemNotGeoreferenced {
                path: path.to_owned(),
                dem: dem.source.clone(),
            });
        };
        let mut head = [0u8; 4];
        File::open(path)
            .and_then(|mut f| f.read_exact(&mut head))
            .map_err(|e| unreadable(e.to_string()))?;
        let kind = if head.starts_with(b"II") || head.starts_with(b"MM") {
            Kind::Tiff
        } else if head.starts_with(b"\x89PNG") || head.starts_with(&[0xFF, 0xD8, 0xFF]) {
            Kind::Picture
        } else {
            return Err(unreadable("not a TIFF, PNG or JPEG image".into()));
        };
        // Everything that can refuse the image is checked before its pixels are decoded.
        let mut header = match kind {
            Kind::Tiff => tiff_header(path)?,
            Kind::Picture => picture_header(path)?,
        };
        check_size(path, header.width as u64, header.height as u64)?;
        if header.transform.is_none() {
            header.transform = world_file(path)?;
            header.crs = crs_from_prj(path);
        }
        let Some(transform) = header.transform else {
            return Err(DrapeError::NoGeoreferencing {
                path: path.to_owned(),
                world_files: world_file_names(path).join(", "),
            });
        };
        if let Some(crs) = header.crs.take()
            && !crs.same_as(&georef.crs)
        {
            return Err(DrapeError::OtherCrs {
                path: path.to_owned(),
                drape: crs,
                dem: georef.crs.clone(),
            });
        }
        let image_to_crs = Affine(transform);
        let dem_to_crs = Affine(georef.transform);
        let (drape_box, dem_box) = (
            image_to_crs.bounds(header.width, header.height),
            dem_to_crs.bounds(dem.width, dem.height),
        );
        let overlap = drape_box[0].max(dem_box[0]) < drape_box[1].min(dem_box[1])
            && drape_box[2].max(dem_box[2]) < drape_box[3].min(dem_box[3]);
        if !overlap {
            return Err(DrapeError::NoOverlap {
                path: path.to_owned(),
                drape: drape_box,
                dem: dem_box,
            });
        }
        let crs_to_image = image_to_crs
            .inverse()
            .ok_or_else(|| unreadable(format!("its geotransform {transform:?} is degenerate")))?;
        let pixels = match kind {
            Kind::Tiff => tiff_pixels(path)?,
            Kind::Picture => picture_pixels(path, &header)?,
        };
        if pixels.len() != header.width * header.height {
            return Err(unreadable(
                "the image holds fewer pixels than its size says".into(),
            ));
        }
        Ok(Drape {
            path: path.to_owned(),
            width: header.width,
            height: header.height,
            pixels,
            to_pixel: crs_to_image.after(&local_to_crs(dem, &georef.transform)),
        })
    }

    /// The image's colour (0..1 RGBA) at the map position of `point`, a point in the DEM's
    /// local frame; None outside the image.
    pub fn colour_at(&self, point: DVec3) -> Option<[f32; 4]> {
        let (px, py) = self.to_pixel.apply(point.x, point.y);
        let (w, h) = (self.width as f64, self.height as f64);
        if !((0.0..=w).contains(&px) && (0.0..=h).contains(&py)) {
            return None;
        }
        let fx = (px - 0.5).clamp(0.0, w - 1.0);
        let fy = (py - 0.5).clamp(0.0, h - 1.0);
        let (x0, y0) = (fx as usize, fy as usize);
        let (x1, y1) = ((x0 + 1).min(self.width - 1), (y0 + 1).min(self.height - 1));
        let (tx, ty) = ((fx - x0 as f64) as f32, (fy - y0 as f64) as f32);
        let mut sum = [0.0f32; 4];
        for (x, y, weight) in [
            (x0, y0, (1.0 - tx) * (1.0 - ty)),
            (x1, y0, tx * (1.0 - ty)),
            (x0, y1, (1.0 - tx) * ty),
            (x1, y1, tx * ty),
        ] {
            let [r, g, b, a] = self.pixels[y * self.width + x].map(|c| c as f32 / 255.0);
            let weight = weight * a;
            sum[0] += weight * r;
            sum[1] += weight * g;
            sum[2] += weight * b;
            sum[3] += weight;
        }
        let alpha = sum[3];
        if alpha <= 0.0 {
            return Some([0.0; 4]);
        }
        Some([
            sum[0] / alpha,
            sum[1] / alpha,
            sum[2] / alpha,
            alpha.min(1.0),
        ])
    }
}

fn check_size(path: &Path, width: u64, height: u64) -> Result<(), DrapeError> {
    if width.saturating_mul(height) > MAX_DRAPE_PIXELS {
        return Err(DrapeError::TooLarge {
            path: path.to_owned(),
            width,
            height,
        });
    }
    if width == 0 || height == 0 {
        return Err(DrapeError::Unreadable {
            path: path.to_owned(),
            reason: "the image has no pixels".into(),
        });
    }
    Ok(())
}

fn unreadable(path: &Path, e: impl std::fmt::Display) -> DrapeError {
    DrapeError::Unreadable {
        path: path.to_owned(),
        reason: e.to_string(),
    }
}

fn tiff_decoder(path: &Path) -> Result<tiff::decoder::Decoder<BufReader<File>>, DrapeError> {
    let file = File::open(path).map_err(|e| unreadable(path, e))?;
    tiff::decoder::Decoder::new(BufReader::new(file)).map_err(|e| unreadable(path, e))
}

fn tiff_header(path: &Path) -> Result<Header, DrapeError> {
    let mut decoder = tiff_decoder(path)?;
    let (width, height) = decoder.dimensions().map_err(|e| unreadable(path, e))?;
    let georef = georef_of(&mut decoder).map_err(|e| unreadable(path, e))?;
    Ok(Header {
        width: width as usize,
        height: height as usize,
        crs: georef.as_ref().map(|g| g.crs.clone()),
        transform: georef.map(|g| g.transform),
    })
}

/// A TIFF's pixels as RGBA: 8- or 16-bit grey, grey and alpha, RGB or RGBA.
fn tiff_pixels(path: &Path) -> Result<Vec<[u8; 4]>, DrapeError> {
    use tiff::ColorType;
    use tiff::decoder::{DecodingResult, Limits};
    let mut decoder = tiff_decoder(path)?;
    let (width, height) = decoder.dimensions().map_err(|e| unreadable(path, e))?;
    let channels = match decoder.colortype().map_err(|e| unreadable(path, e))? {
        ColorType::Gray(8 | 16) => 1,
        ColorType::GrayA(8 | 16) => 2,
        ColorType::RGB(8 | 16) => 3,
        ColorType::RGBA(8 | 16) => 4,
        other => {
            return Err(unreadable(
                path,
                format!("a {other:?} TIFF: a drape is 8- or 16-bit grey, RGB or RGBA"),
            ));
        }
    };
    let mut limits = Limits::default();
    // The size was checked against the limit; the whole image may be one strip.
    limits.decoding_buffer_size = width as usize * height as usize * channels * 2;
    let mut decoder = decoder.with_limits(limits);
    let samples: Vec<u8> = match decoder.read_image().map_err(|e| unreadable(path, e))? {
        DecodingResult::U8(v) => v,
        DecodingResult::U16(v) => v.into_iter().map(|s| (s >> 8) as u8).collect(),
        _ => {
            return Err(unreadable(
                path,
                "signed or floating-point samples: a drape's are unsigned 8- or 16-bit colours",
            ));
        }
    };
    Ok(samples
        .chunks_exact(channels)
        .map(|p| match *p {
            [g] => [g, g, g, 255],
            [g, a] => [g, g, g, a],
            [r, g, b] => [r, g, b, 255],
            [r, g, b, a] => [r, g, b, a],
            _ => unreachable!("chunks of one to four samples"),
        })
        .collect())
}

fn picture_reader(path: &Path) -> Result<image::ImageReader<BufReader<File>>, DrapeError> {
    image::ImageReader::open(path)
        .and_then(|r| r.with_guessed_format())
        .map_err(|e| unreadable(path, e))
}

fn picture_header(path: &Path) -> Result<Header, DrapeError> {
    let (width, height) = picture_reader(path)?
        .into_dimensions()
        .map_err(|e| unreadable(path, e))?;
    Ok(Header {
        width: width as usize,
        height: height as usize,
        transform: None,
        crs: None,
    })
}

fn picture_pixels(path: &Path, header: &Header) -> Result<Vec<[u8; 4]>, DrapeError> {
    let mut reader = picture_reader(path)?;
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(header.width as u64 * header.height as u64 * 8);
    reader.limits(limits);
    let image = reader.decode().map_err(|e| unreadable(path, e))?;
    Ok(image.into_rgba8().pixels().map(|p| p.0).collect())
}

/// The world files that may stand beside `path`, in the order they are looked for.
fn world_file_names(path: &Path) -> Vec<String> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mut names = Vec::new();
    if let (Some(first), Some(last)) = (ext.chars().next(), ext.chars().last())
        && ext.len() >= 3
    {
        names.push(format!("{first}{last}w"));
    }
    if !ext.is_empty() {
        names.push(format!("{ext}w"));
    }
    names.push("wld".to_owned());
    names
        .into_iter()
        .map(|e| path.with_extension(e).display().to_string())
        .collect()
}

/// The geotransform of the world file beside `path`, if there is one: six lines, the pixel's
/// size along x, two rotation terms, its size along y, and the centre of the top-left pixel.
fn world_file(path: &Path) -> Result<Option<[f64; 6]>, DrapeError> {
    for name in world_file_names(path) {
        let Ok(text) = std::fs::read_to_string(&name) else {
            continue;
        };
        let values: Vec<f64> = text
            .split_whitespace()
            .map(str::parse)
            .collect::<Result<_, _>>()
            .ok()
            .filter(|v: &Vec<f64>| v.len() == 6 && v.iter().all(|x| x.is_finite()))
            .ok_or_else(|| DrapeError::Unreadable {
                path: path.to_owned(),
                reason: format!("world file {name}: not six numbers"),
            })?;
        let [a, d, b, e, c, f] = [0, 1, 2, 3, 4, 5].map(|i| values[i]);
        // The world file gives the top-left pixel's centre; GDAL's transform, its corner.
        return Ok(Some([
            c - 0.5 * a - 0.5 * b,
            a,
            b,
            f - 0.5 * d - 0.5 * e,
            d,
            e,
        ]));
    }
    Ok(None)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn composing_and_inverting_transforms_gives_the_identity_back() {
        let t = Affine([500_000.0, 30.0, 2.0, 4_000_000.0, 1.5, -30.0]);
        let inverse = t.inverse().unwrap();
        let (x, y) = inverse.after(&t).apply(123.0, -45.0);
        assert!((x - 123.0).abs() < 1e-9 && (y + 45.0).abs() < 1e-9);
        let (x, y) = t.after(&inverse).apply(500_100.0, 3_999_000.0);
        assert!((x - 500_100.0).abs() < 1e-6 && (y - 3_999_000.0).abs() < 1e-6);
        assert!(Affine([0.0, 1.0, 2.0, 0.0, 2.0, 4.0]).inverse().is_none());
    }

    #[test]
    fn world_files_are_looked_for_by_gdal_s_names() {
        let names = world_file_names(Path::new("/d/photo.jpg"));
        assert_eq!(names, ["/d/photo.jgw", "/d/photo.jpgw", "/d/photo.wld"]);
    }
}
