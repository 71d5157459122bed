//! The map view: the DEM seen straight down, pixel-aligned with its grid, shaded like
//! `gdaldem hillshade` and with cast shadows from a sun.
//!
//! The map camera is orthographic and looks straight down, so it needs no rasteriser: pixel
//! (px, py) sees the surface point at sample coordinates `MapCamera::sample_at(px, py)`. At
//! one pixel per cell (the default) pixel centres are the DEM's samples and the image carries
//! the DEM's own geotransform, so an export lies exactly on the DEM in a GIS.
//!
//! Shadows are decided on the triangulated sample grid (the mesh at precision 1, whose
//! vertices are the samples): by one sweep away from the sun ([`shadows::sweep`], the
//! default), by the paper's indirect method (the light pass's z-buffer,
//! [`shadows::Indirect`]), or exactly, across that same triangle surface: two sweeps bounding
//! its shadow height decide every sample they can ([`shadows::certain`]) and a ray
//! ([`shadows::SampleGrid`]) the rest, and every pixel off the samples. [`render_map`] is the entry
//! point for the viewer and the command line alike; a [`MapWindow`] shades a part of a large
//! DEM as the whole map would.
//!
//! Two further lights, both off by default: gdaldem's multidirectional shading (four suns at
//! [`hillshade::MULTIDIRECTIONAL_AZIMUTHS`], the altitude of the settings, each casting its
//! own shadows over its own share of the shading), and sky light, a share of the shading
//! given by the sky-view factor ([`crate::look::skyview`]), which darkens valleys and pits that no
//! sun reaches. [`colour_map`] tints a map by a colour ramp.

pub mod export;
pub mod hillshade;
pub mod shadows;
pub mod sun;
mod window;

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::accel::sun_sweep::Certainty;
use crate::dem::{Dem, MAX_CELLS};
use crate::look::ramp::Ramp;
use crate::look::skyview::{SkyViewError, SkyViewFactor, SkyViewSettings, sky_view_factor};
use crate::pipeline::light_pass::{LightPass, LightSource, light_views};
use crate::pipeline::mesh::{Mesh, MeshError};
use crate::pipeline::shade::Image;
use crate::pipeline::surface::Surface;
use crate::scene::angles::direction as sun_direction;
use crate::support::cancel::{Cancel, Cancelled};
pub use window::{Highs, MapWindow};

/// How cast shadows are decided on the map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MapShadows {
    /// The paper's indirect method: a z-buffer from the sun over the mesh's triangles.
    Indirect,
    /// Exact for the same triangle surface: bounding sweeps where they are sure, a ray toward
    /// the sun from each pixel elsewhere.
    Exact,
    /// One O(cells) sweep across the grid away from the sun, at the DEM's samples.
    Sweep,
    /// No cast shadows: the plain hillshade.
    None,
}

impl MapShadows {
    pub const ALL: [MapShadows; 4] = [
        MapShadows::Indirect,
        MapShadows::Exact,
        MapShadows::Sweep,
        MapShadows::None,
    ];
}

/// Everything a map depends on besides the DEM.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MapSettings {
    /// Sun azimuth in degrees clockwise from north (gdaldem's -az). Default: 315.
    pub azimuth: f64,
    /// Sun altitude in degrees above the horizon (gdaldem's -alt). Default: 45.
    pub altitude: f64,
    /// Default: [`MapShadows::Indirect`].
    pub shadows: MapShadows,
    /// Scale applied to heights (gdaldem's -z). Default: 1.
    pub exaggeration: f64,
    /// Output pixels per DEM cell along each axis. Default: 1 (pixel centres on the samples).
    pub pixels_per_cell: f64,
    /// Light-buffer samples per DEM cell for the indirect method. Default:
    /// [`DEFAULT_LIGHT_SAMPLES_PER_CELL`].
    pub light_samples_per_cell: f64,
    /// Share of the hillshade kept where a cast shadow falls (0: black). Default: 0.45.
    pub shadow_brightness: f64,
    /// Shade as `gdaldem hillshade -multidirectional`: suns at 225, 270, 315 and 360 degrees
    /// at `altitude`, weighted by the slope's aspect; `azimuth` is not used. Default: false.
    pub multidirectional: bool,
    /// Share of the shading from the sky: the map's value is `(1 - w)` times the sun's
    /// shading plus `w` times the sky-view factor (16 azimuths, no radius). Default: 0.
    pub sky_light: f64,
}

/// Light-buffer samples per DEM cell, chosen by measuring the indirect decision against the
/// exact one on the Pyrenees and San Gabriel DEMs (see the README's map section).
pub const DEFAULT_LIGHT_SAMPLES_PER_CELL: f64 = 2.0;

impl Default for MapSettings {
    fn default() -> Self {
        MapSettings {
            azimuth: 315.0,
            altitude: 45.0,
            shadows: MapShadows::Indirect,
            exaggeration: 1.0,
            pixels_per_cell: 1.0,
            light_samples_per_cell: DEFAULT_LIGHT_SAMPLES_PER_CELL,
            shadow_brightness: 0.45,
            multidirectional: false,
            sky_light: 0.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error("the sun's altitude must be from 0 to 90 degrees, got {0}")]
    BadAltitude(f64),
    #[error("the sun's azimuth must be a finite number of degrees, got {0}")]
    BadAzimuth(f64),
    #[error("the exaggeration must be a finite number, got {0}")]
    BadExaggeration(f64),
    #[error("pixels per cell must be a positive number, got {0}")]
    BadScale(f64),
    #[error("light samples per cell must be a positive number, got {0}")]
    BadLightSamples(f64),
    #[error("the shadow brightness must be from 0 to 1, got {0}")]
    BadShadowBrightness(f64),
    #[error("the sky light's share must be from 0 to 1, got {0}")]
    BadSkyLight(f64),
    #[error("the sky-view factor is {}x{} samples but the DEM {}x{}", .sky.0, .sky.1, .dem.0, .dem.1)]
    SkyViewSize {
        sky: (usize, usize),
        dem: (usize, usize),
    },
    #[error("{width} x {height} pixels is too large a map (limit {limit} pixels)")]
    TooLarge { width: u64, height: u64, limit: u64 },
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error(transparent)]
    SkyView(SkyViewError),
    #[error("cancelled")]
    Cancelled,
}

impl From<SkyViewError> for MapError {
    fn from(e: SkyViewError) -> Self {
        match e {
            SkyViewError::Cancelled => MapError::Cancelled,
            other => MapError::SkyView(other),
        }
    }
}

impl From<Cancelled> for MapError {
    fn from(_: Cancelled) -> Self {
        MapError::Cancelled
    }
}

impl MapSettings {
    fn check(&self) -> Result<(), MapError> {
        let Self {
            azimuth,
            altitude,
            shadows: _,
            exaggeration,
            pixels_per_cell,
            light_samples_per_cell,
            shadow_brightness,
            multidirectional: _,
            sky_light,
        } = *self;
        if !(0.0..=90.0).contains(&altitude) {
            return Err(MapError::BadAltitude(altitude));
        }
        if !azimuth.is_finite() {
            return Err(MapError::BadAzimuth(azimuth));
        }
        if !exaggeration.is_finite() {
            return Err(MapError::BadExaggeration(exaggeration));
        }
        if !(pixels_per_cell.is_finite() && pixels_per_cell > 0.0) {
            return Err(MapError::BadScale(pixels_per_cell));
        }
        if !(light_samples_per_cell.is_finite() && light_samples_per_cell > 0.0) {
            return Err(MapError::BadLightSamples(light_samples_per_cell));
        }
        if !(0.0..=1.0).contains(&shadow_brightness) {
            return Err(MapError::BadShadowBrightness(shadow_brightness));
        }
        if !(0.0..=1.0).contains(&sky_light) {
            return Err(MapError::BadSkyLight(sky_light));
        }
        Ok(())
    }

    /// The unit vector toward the sun, x east, y north, z up.
    pub fn sun_direction(&self) -> DVec3 {
        sun_direction(self.azimuth, self.altitude)
    }
}

/// The orthographic camera looking straight down on the DEM's grid.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapCamera {
    pub width: u32,
    pub height: u32,
    pub pixels_per_cell: f64,
}

impl MapCamera {
    /// The camera covering the whole DEM, each cell `pixels_per_cell` pixels wide; the size is
    /// checked before anything is allocated for it.
    pub fn covering(dem: &Dem, pixels_per_cell: f64) -> Result<MapCamera, MapError> {
        if !(pixels_per_cell.is_finite() && pixels_per_cell > 0.0) {
            return Err(MapError::BadScale(pixels_per_cell));
        }
        let side = |cells: usize| (cells as f64 * pixels_per_cell).round().max(1.0);
        let (w, h) = (side(dem.width), side(dem.height));
        if w * h > MAX_CELLS as f64 || w > u32::MAX as f64 || h > u32::MAX as f64 {
            return Err(MapError::TooLarge {
                width: w as u64,
                height: h as u64,
                limit: MAX_CELLS,
            });
        }
        Ok(MapCamera {
            width: w as u32,
            height: h as u32,
            pixels_per_cell,
        })
    }

    /// The sample coordinates (u east along a row, v south down a column) seen at the centre
    /// of pixel (px, py). Cell k covers u in [k - 1/2, k + 1/2], as in GDAL's pixel-is-area
    /// view of a grid.
    #[inline]
    pub fn sample_at(&self, px: u32, py: u32) -> (f64, f64) {
        let s = self.pixels_per_cell;
        ((px as f64 + 0.5) / s - 0.5, (py as f64 + 0.5) / s - 0.5)
    }

    /// Whether pixel (px, py) sees exactly sample (px, py) of `dem`, so that per-sample
    /// values need no interpolation.
    pub fn is_one_pixel_per_sample(&self, dem: &Dem) -> bool {
        self.pixels_per_cell == 1.0
            && (self.width as usize, self.height as usize) == (dem.width, dem.height)
    }

    /// The image's GDAL geotransform from the DEM's: the same corner, pixels 1/s cells wide.
    pub fn geotransform(&self, dem_transform: &[f64; 6]) -> [f64; 6] {
        let t = dem_transform;
        let s = self.pixels_per_cell;
        [t[0], t[1] / s, t[2] / s, t[3], t[4] / s, t[5] / s]
    }
}

/// What a map render made: an 8-bit hillshade and the shadow decision per pixel.
#[derive(Clone, Debug, PartialEq)]
pub struct MapImage {
    pub camera: MapCamera,
    /// Hillshade, rows from the north: 1 to 255 like gdaldem's, 0 where the DEM had a void.
    pub shade: Vec<u8>,
    /// True where the pixel's point does not see the sun (cast or self shadow); all false
    /// when shadows are off.
    pub in_shadow: Vec<bool>,
    /// The image's GDAL geotransform, where the DEM has one.
    pub geotransform: Option<[f64; 6]>,
    /// Milliseconds spent on the light pass (indirect) or the rays (exact), for statistics.
    pub shadow_ms: f64,
}

/// The hillshade value marking a void cell (GDAL nodata).
pub const SHADE_NODATA: u8 = 0;
/// The shadow-mask value marking a void cell (GDAL nodata); 1 is shadow, 0 lit.
pub const MASK_NODATA: u8 = 255;

impl MapImage {
    pub fn width(&self) -> u32 {
        self.camera.width
    }

    pub fn height(&self) -> u32 {
        self.camera.height
    }

    /// The shadow mask: 1 in shadow, 0 lit, [`MASK_NODATA`] on voids.
    pub fn mask(&self) -> Vec<u8> {
        self.shade
            .iter()
            .zip(&self.in_shadow)
            .map(|(s, d)| {
                if *s == SHADE_NODATA {
                    MASK_NODATA
                } else {
                    *d as u8
                }
            })
            .collect()
    }

    /// Share of non-void pixels in shadow.
    pub fn shadow_share(&self) -> f64 {
        let (mut n, mut dark) = (0usize, 0usize);
        for (s, d) in self.shade.iter().zip(&self.in_shadow) {
            if *s != SHADE_NODATA {
                n += 1;
                dark += *d as usize;
            }
        }
        if n == 0 { 0.0 } else { dark as f64 / n as f64 }
    }

    /// A grey RGBA picture of the hillshade (voids drawn black), for display.
    pub fn to_rgba(&self) -> image::RgbaImage {
        let raw = self.shade.iter().flat_map(|s| [*s, *s, *s, 255]).collect();
        image::RgbaImage::from_raw(self.width(), self.height(), raw).expect("one byte per pixel")
    }
}

/// Renders the map of `dem` under `settings`: the viewer's map view and `demray hillshade`.
/// With sky light, the sky-view factor is computed here; a caller that keeps one passes it
/// to [`render_map_with_sky_view`].
pub fn render_map(
    dem: &Dem,
    settings: &MapSettings,
    cancel: &Cancel,
) -> Result<MapImage, MapError> {
    render_map_with_sky_view(dem, settings, None, cancel)
}

/// [`render_map`] with the DEM's sky-view factor given (used only with sky light; computed
/// when `None` and needed).
pub fn render_map_with_sky_view(
    dem: &Dem,
    settings: &MapSettings,
    sky_view: Option<&SkyViewFactor>,
    cancel: &Cancel,
) -> Result<MapImage, MapError> {
    render_map_reporting(dem, settings, sky_view, cancel, &|_, _| {})
}

/// [`render_map_with_sky_view`] telling `progress` the share of the work done (0 to 1) and
/// the step it is at ("shading", "shadows", "sky light", "bytes").
pub fn render_map_reporting(
    dem: &Dem,
    settings: &MapSettings,
    sky_view: Option<&SkyViewFactor>,
    cancel: &Cancel,
    progress: &dyn Fn(f32, &str),
) -> Result<MapImage, MapError> {
    settings.check()?;
    progress(0.0, "shading");
    let camera = MapCamera::covering(dem, settings.pixels_per_cell)?;
    let suns: Vec<(f64, Vec<f32>)> = if settings.multidirectional {
        let shares =
            hillshade::multidirectional_shares(dem, settings.exaggeration, settings.altitude);
        hillshade::MULTIDIRECTIONAL_AZIMUTHS
            .into_iter()
            .zip(shares)
            .collect()
    } else {
        let sun = settings.sun_direction();
        vec![(
            settings.azimuth,
            hillshade::horn_intensity(dem, settings.exaggeration, sun),
        )]
    };
    let start = std::time::Instant::now();
    let mut lit = Vec::with_capacity(suns.len());
    let sun_count = suns.len();
    for (k, (azimuth, intensity)) in suns.into_iter().enumerate() {
        progress(0.2 + 0.6 * k as f32 / sun_count as f32, "shadows");
        let in_shadow = cast_shadows(dem, &camera, settings, azimuth, cancel)?;
        lit.push(hillshade::SunShading {
            intensity,
            in_shadow,
        });
    }
    let shadow_ms = start.elapsed().as_secs_f64() * 1e3;
    let computed;
    let sky_view = match sky_view {
        _ if settings.sky_light == 0.0 => None,
        Some(given) => {
            if (given.width, given.height) != (dem.width, dem.height) {
                return Err(MapError::SkyViewSize {
                    sky: (given.width, given.height),
                    dem: (dem.width, dem.height),
                });
            }
            Some(given)
        }
        None => {
            progress(0.8, "sky light");
            let sky_settings = SkyViewSettings {
                exaggeration: settings.exaggeration,
                ..SkyViewSettings::default()
            };
            computed = sky_view_factor(dem, &sky_settings, cancel)?;
            Some(&computed)
        }
    };
    progress(0.9, "bytes");
    let shade = hillshade::to_bytes(
        dem,
        &camera,
        &lit,
        settings.shadow_brightness,
        sky_view.map(|s| hillshade::SkyLight {
            sky_view: &s.values,
            weight: settings.sky_light,
        }),
    );
    // With several suns, a pixel is in shadow where none of them reaches it.
    let mut suns = lit.into_iter();
    let mut in_shadow = suns.next().expect("at least one sun").in_shadow;
    for sun in suns {
        in_shadow
            .iter_mut()
            .zip(sun.in_shadow)
            .for_each(|(all, this)| *all &= this);
    }
    let geotransform = dem
        .georef
        .as_ref()
        .map(|g| camera.geotransform(&g.transform));
    Ok(MapImage {
        camera,
        shade,
        in_shadow,
        geotransform,
        shadow_ms,
    })
}

/// The cast-shadow decision per pixel for a sun at `azimuth` and the settings' altitude.
fn cast_shadows(
    dem: &Dem,
    camera: &MapCamera,
    settings: &MapSettings,
    azimuth: f64,
    cancel: &Cancel,
) -> Result<Vec<bool>, MapError> {
    let sun = sun_direction(azimuth, settings.altitude);
    Ok(match settings.shadows {
        MapShadows::None => vec![false; camera.width as usize * camera.height as usize],
        MapShadows::Exact => {
            let tin = shadows::SampleGrid::new(dem, settings.exaggeration);
            if camera.is_one_pixel_per_sample(dem) {
                // Pixels on samples: a ray only where the bounding sweeps leave doubt.
                let known = shadows::certain(dem, settings.exaggeration, sun);
                let w = dem.width;
                per_pixel(camera, cancel, |u, v| {
                    match known[v as usize * w + u as usize] {
                        Certainty::Lit => false,
                        Certainty::Shadowed => true,
                        Certainty::Unsure => tin.in_shadow(u, v, sun),
                    }
                })?
            } else {
                per_pixel(camera, cancel, |u, v| tin.in_shadow(u, v, sun))?
            }
        }
        MapShadows::Sweep => {
            let at_samples = shadows::sweep(dem, settings.exaggeration, sun);
            if camera.is_one_pixel_per_sample(dem) {
                return Ok(at_samples);
            }
            let (w, h) = (dem.width, dem.height);
            per_pixel(camera, cancel, |u, v| {
                let (c, r) = (
                    (u.round() as usize).min(w - 1),
                    (v.round() as usize).min(h - 1),
                );
                at_samples[r * w + c]
            })?
        }
        MapShadows::Indirect => {
            // Scaling heights by k and the tangent of the sun's altitude by k leaves every
            // shadow where it was, and a sun raised this way sees the ground less
            // foreshortened, so the light buffer's samples land nearer the pixels they decide.
            let lift = (LIGHT_PASS_ALTITUDE.to_radians().tan()
                / settings.altitude.to_radians().tan())
            .max(1.0);
            let lifted_altitude = (lift * settings.altitude.to_radians().tan())
                .atan()
                .to_degrees();
            let lifted_sun = sun_direction(azimuth, lifted_altitude);
            let surface = Surface::fit(dem);
            let mesh = Mesh::build(&surface, 1.0, settings.exaggeration * lift)?;
            let resolution = light_resolution(dem, settings.light_samples_per_cell);
            let sun = LightSource::Sun {
                direction: lifted_sun,
            };
            // A map sees all of the terrain: the light's views stay whole.
            let pass = LightPass::run(&mesh, light_views(&mesh, &sun, resolution), None, cancel)?;
            let indirect = shadows::Indirect::new(&mesh, &pass, lifted_sun);
            per_pixel(camera, cancel, |u, v| indirect.in_shadow(u, v))?
        }
    })
}

/// The map's pixels tinted by `ramp`: the ramp's colour at the height under each pixel
/// (interpolated bilinearly between samples, the ramp's shares taken over the DEM's height
/// range) times the hillshade (255: the colour itself), RGB; voids take the ramp's nodata
/// colour, or black.
pub fn colour_map(dem: &Dem, map: &MapImage, ramp: &Ramp) -> Vec<u8> {
    let (w, h) = (dem.width, dem.height);
    let (lo, hi) = dem.height_range();
    let range = (lo as f64, hi as f64);
    let void = ramp.nodata.unwrap_or([0, 0, 0, 255]);
    let cw = map.width() as usize;
    let mut out = vec![0u8; 3 * map.shade.len()];
    out.par_chunks_mut(3 * cw)
        .enumerate()
        .for_each(|(py, row)| {
            for (px, rgb) in row.chunks_exact_mut(3).enumerate() {
                let shade = map.shade[py * cw + px];
                if shade == SHADE_NODATA {
                    rgb.copy_from_slice(&void[..3]);
                    continue;
                }
                let (u, v) = map.camera.sample_at(px as u32, py as u32);
                let height = Bilinear::at(w, h, u, v).of(&dem.heights);
                let colour = ramp.colour(height, range);
                for (out, c) in rgb.iter_mut().zip(colour) {
                    *out = (c as f64 * shade as f64 / 255.0).round() as u8;
                }
            }
        });
    out
}

/// The pixels of `map`, made of `dem`: coloured by `ramp` where one is given
/// ([`colour_map`]), else grey; what is drawn over a map (overlays, the plate) is drawn on
/// this.
pub fn picture(dem: &Dem, map: &MapImage, ramp: Option<&Ramp>) -> Image {
    let pixels = match ramp {
        Some(ramp) => colour_map(dem, map, ramp)
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2], 255])
            .collect(),
        None => map.shade.iter().map(|&s| [s, s, s, 255]).collect(),
    };
    Image {
        width: map.width(),
        height: map.height(),
        pixels,
    }
}

/// Bilinear interpolation between the four samples around sample coordinates (u, v), which
/// are clamped to the grid.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Bilinear {
    /// Row-major indices of the samples at (c0, r0), (c1, r0), (c0, r1), (c1, r1).
    corners: [usize; 4],
    fu: f64,
    fv: f64,
    /// The index of the sample nearest to (u, v).
    pub nearest: usize,
}

impl Bilinear {
    pub fn at(w: usize, h: usize, u: f64, v: f64) -> Bilinear {
        let (u, v) = (u.clamp(0.0, (w - 1) as f64), v.clamp(0.0, (h - 1) as f64));
        let (c0, r0) = (u.floor() as usize, v.floor() as usize);
        let (c1, r1) = ((c0 + 1).min(w - 1), (r0 + 1).min(h - 1));
        Bilinear {
            corners: [r0 * w + c0, r0 * w + c1, r1 * w + c0, r1 * w + c1],
            fu: u - c0 as f64,
            fv: v - r0 as f64,
            nearest: v.round() as usize * w + u.round() as usize,
        }
    }

    pub fn of(&self, values: &[f32]) -> f64 {
        let [a, b, c, d] = self.corners.map(|i| values[i] as f64);
        let (fu, fv) = (self.fu, self.fv);
        (a * (1.0 - fu) + b * fu) * (1.0 - fv) + (c * (1.0 - fu) + d * fu) * fv
    }
}

/// The lowest sun the light pass is run for: lower suns are raised to it with heights
/// scaled to match (see [`render_map`]).
pub const LIGHT_PASS_ALTITUDE: f64 = 45.0;

/// Light-buffer resolution (samples on its longer side) giving about `per_cell` samples per
/// DEM cell along the grid's longer side, capped at 16384 (a 2 GiB buffer).
pub fn light_resolution(dem: &Dem, per_cell: f64) -> u32 {
    let cells = dem.width.max(dem.height) as f64;
    (cells * per_cell).round().clamp(1.0, 16384.0) as u32
}

/// Evaluates `decide` at every pixel's sample coordinates, rows in parallel.
fn per_pixel(
    camera: &MapCamera,
    cancel: &Cancel,
    decide: impl Fn(f64, f64) -> bool + Sync,
) -> Result<Vec<bool>, Cancelled> {
    let w = camera.width as usize;
    let mut out = vec![false; w * camera.height as usize];
    out.par_chunks_mut(w)
        .enumerate()
        .try_for_each(|(py, row)| {
            if cancel.is_cancelled() {
                return Err(Cancelled);
            }
            for (px, o) in row.iter_mut().enumerate() {
                let (u, v) = camera.sample_at(px as u32, py as u32);
                *o = decide(u, v);
            }
            Ok(())
        })?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_pixel_per_cell_puts_pixel_centres_on_samples() {
        let dem = Dem::from_heights(4, 3, vec![0.0; 12], [30.0, 30.0]);
        let cam = MapCamera::covering(&dem, 1.0).unwrap();
        assert_eq!((cam.width, cam.height), (4, 3));
        assert_eq!(cam.sample_at(0, 0), (0.0, 0.0));
        assert_eq!(cam.sample_at(3, 2), (3.0, 2.0));
        let t = [100.0, 30.0, 0.0, 500.0, 0.0, -30.0];
        assert_eq!(cam.geotransform(&t), t);
    }

    #[test]
    fn a_finer_scale_keeps_the_corner_and_splits_the_cells() {
        let dem = Dem::from_heights(4, 3, vec![0.0; 12], [30.0, 30.0]);
        let cam = MapCamera::covering(&dem, 2.0).unwrap();
        assert_eq!((cam.width, cam.height), (8, 6));
        // The first pixel's centre is a quarter cell from the corner: half a cell west of
        // the first sample plus a quarter.
        assert_eq!(cam.sample_at(0, 0), (-0.25, -0.25));
        let t = cam.geotransform(&[100.0, 30.0, 0.0, 500.0, 0.0, -30.0]);
        assert_eq!(t, [100.0, 15.0, 0.0, 500.0, 0.0, -15.0]);
    }

    #[test]
    fn bad_settings_are_refused_with_their_value() {
        let dem = Dem::from_heights(3, 3, vec![0.0; 9], [30.0, 30.0]);
        let never = crate::support::cancel::Cancel::never();
        let bad = MapSettings {
            altitude: -5.0,
            ..MapSettings::default()
        };
        assert_eq!(
            render_map(&dem, &bad, &never).unwrap_err(),
            MapError::BadAltitude(-5.0)
        );
        let bad = MapSettings {
            pixels_per_cell: 0.0,
            ..MapSettings::default()
        };
        assert_eq!(
            render_map(&dem, &bad, &never).unwrap_err(),
            MapError::BadScale(0.0)
        );
        let huge = MapSettings {
            pixels_per_cell: 1e6,
            ..MapSettings::default()
        };
        assert!(matches!(
            render_map(&dem, &huge, &never),
            Err(MapError::TooLarge { .. })
        ));
    }
}
