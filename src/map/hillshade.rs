//! Hillshading as `gdaldem hillshade` does it: Horn's 3 x 3 gradient, Lambert's cosine with
//! the sun, mapped to 1..255 (1 where the face turns from the sun); or as
//! `gdaldem hillshade -multidirectional` does it: four suns, each weighted by how squarely
//! the slope's aspect faces it ([`multidirectional_shares`]).
//!
//! The gradient uses the DEM's cell size in metres along each axis, which for a lat/lon DEM
//! is what gdaldem's `-s` scale approximates with one number; at the grid's border the
//! nearest row or column is repeated (gdaldem's `-compute_edges` has the same intent).

use glam::DVec3;
use rayon::prelude::*;

use super::{Bilinear, MapCamera, SHADE_NODATA};
use crate::dem::Dem;

/// Per DEM cell: the cosine between the surface normal and the sun, clamped at 0.
pub fn horn_intensity(dem: &Dem, exaggeration: f64, sun: DVec3) -> Vec<f32> {
    per_cell(dem, exaggeration, |dz_east, dz_north| {
        let cosine = (sun.z - sun.x * dz_east - sun.y * dz_north)
            / (1.0 + dz_east * dz_east + dz_north * dz_north).sqrt();
        if cosine.is_finite() {
            cosine.max(0.0) as f32
        } else {
            0.0
        }
    })
}

/// The suns of gdaldem's multidirectional shading, degrees clockwise from north.
pub const MULTIDIRECTIONAL_AZIMUTHS: [f64; 4] = [225.0, 270.0, 315.0, 360.0];

/// Per DEM cell, each of the [`MULTIDIRECTIONAL_AZIMUTHS`] suns' share of gdaldem's
/// multidirectional shading at `altitude` degrees; the four add up to it (0..1).
///
/// GDAL's formula (after Mark 1992, USGS Open-File Report 92-422): with the gradient (x, y)
/// = (rise toward the west, rise toward the north), the sun at azimuth a is weighted by
/// sin^2(aspect - a) times the slope squared, which is 0.5 (x^2 + y^2) - xy for 225,
/// x^2 for 270, 0.5 (x^2 + y^2) + xy for 315 and y^2 for 360; each weight multiplies that
/// sun's unnormalised Lambert term (clamped at 0), and the sum is divided by the weights'
/// total, 2 (x^2 + y^2), and by the normal's length. Level ground takes sin(altitude), split
/// evenly so that cast shadows can still darken each sun's part.
pub fn multidirectional_shares(dem: &Dem, exaggeration: f64, altitude: f64) -> [Vec<f32>; 4] {
    let (sin_alt, cos_alt) = altitude.to_radians().sin_cos();
    let shares = |k: usize| {
        let (sin_az, cos_az) = MULTIDIRECTIONAL_AZIMUTHS[k].to_radians().sin_cos();
        per_cell(dem, exaggeration, move |dz_east, dz_north| {
            let (x, y) = (-dz_east, dz_north);
            let slope2 = x * x + y * y;
            if slope2 == 0.0 {
                return (sin_alt / 4.0) as f32;
            }
            let weight = match k {
                0 => 0.5 * slope2 - x * y,
                1 => x * x,
                2 => 0.5 * slope2 + x * y,
                _ => y * y,
            };
            let lambert = (sin_alt - cos_alt * (sin_az * dz_east + cos_az * dz_north)).max(0.0);
            let share = weight * lambert / (2.0 * slope2) / (1.0 + slope2).sqrt();
            if share.is_finite() { share as f32 } else { 0.0 }
        })
    };
    [shares(0), shares(1), shares(2), shares(3)]
}

/// `shading(dz_east, dz_north)` at every DEM cell, the gradient by Horn's 3 x 3 weights in
/// exaggerated metres per metre.
fn per_cell(dem: &Dem, exaggeration: f64, shading: impl Fn(f64, f64) -> f32 + Sync) -> Vec<f32> {
    let (w, h) = (dem.width, dem.height);
    let [cx, cy] = dem.cell_size;
    // Eight times the cell size: Horn's weights (1, 2, 1) on both sides sum to 8.
    let (kx, ky) = (exaggeration / (8.0 * cx), exaggeration / (8.0 * cy));
    let mut out = vec![0.0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(r, row)| {
        let line_of = |rr: usize| &dem.heights[rr * w..(rr + 1) * w];
        let (n, m, s) = (
            line_of(r.saturating_sub(1)),
            line_of(r),
            line_of((r + 1).min(h - 1)),
        );
        // Horn's sums in one order everywhere; the border repeats its nearest row or column,
        // and inside the row no index is clamped.
        let gradient = |west: usize, c: usize, east: usize| {
            let z = |line: &[f32], cc: usize| line[cc] as f64;
            let column = |cc: usize| z(n, cc) + 2.0 * z(m, cc) + z(s, cc);
            let line = |l: &[f32]| z(l, west) + 2.0 * z(l, c) + z(l, east);
            ((column(east) - column(west)) * kx, (line(n) - line(s)) * ky)
        };
        for c in [0, w - 1] {
            let (dz_east, dz_north) = gradient(c.saturating_sub(1), c, (c + 1).min(w - 1));
            row[c] = shading(dz_east, dz_north);
        }
        let inside = 1..w.saturating_sub(1);
        for (c, o) in inside.clone().zip(&mut row[inside]) {
            let (dz_east, dz_north) = gradient(c - 1, c, c + 1);
            *o = shading(dz_east, dz_north);
        }
    });
    out
}

/// gdaldem's byte for a cosine: 1 + 254 cos, rounded.
#[inline]
pub fn shade_byte(cosine: f64) -> u8 {
    // Adding a half and truncating rounds exactly as `round` does on 1..255 (a half is a
    // whole number of the value's last places there), without `round`'s library call, which
    // cost more than the shading itself on a grid of 10^8 cells.
    (1.0 + 254.0 * cosine.clamp(0.0, 1.0) + 0.5) as u8
}

/// One sun's part of the shading: its cosine term per DEM cell and whether each pixel of
/// the camera is in its cast shadow.
pub struct SunShading {
    pub intensity: Vec<f32>,
    pub in_shadow: Vec<bool>,
}

/// Light from the sky: the sky-view factor per DEM cell and its share of the shading.
#[derive(Clone, Copy)]
pub struct SkyLight<'a> {
    pub sky_view: &'a [f32],
    pub weight: f64,
}

/// The hillshade of every pixel of the camera: each sun's cosine interpolated bilinearly
/// between cells and scaled by `shadow_brightness` where the pixel is in its shadow, summed;
/// then, with sky light of weight W, `(1 - W)` of that plus W times the sky-view factor
/// (interpolated likewise); [`SHADE_NODATA`] where the nearest cell is a void.
pub fn to_bytes(
    dem: &Dem,
    camera: &MapCamera,
    suns: &[SunShading],
    shadow_brightness: f64,
    sky: Option<SkyLight>,
) -> Vec<u8> {
    let (w, h) = (dem.width, dem.height);
    let cw = camera.width as usize;
    let mut out = vec![0u8; cw * camera.height as usize];
    // Where pixels are samples, bilinear interpolation returns the sample's own value: it is
    // read directly, the same numbers for a fifth of the work.
    let direct = camera.is_one_pixel_per_sample(dem);
    out.par_chunks_mut(cw).enumerate().for_each(|(py, row)| {
        for (px, o) in row.iter_mut().enumerate() {
            let pixel = py * cw + px;
            let sample = |values: &[f32], bilinear: &Option<Bilinear>| match bilinear {
                Some(b) => b.of(values),
                None => values[pixel] as f64,
            };
            let (nearest, bilinear) = if direct {
                (pixel, None)
            } else {
                let (u, v) = camera.sample_at(px as u32, py as u32);
                let b = Bilinear::at(w, h, u, v);
                (b.nearest, Some(b))
            };
            if !dem.valid[nearest] {
                *o = SHADE_NODATA;
                continue;
            }
            let mut light = 0.0;
            for sun in suns {
                let cosine = sample(&sun.intensity, &bilinear);
                light += if sun.in_shadow[pixel] {
                    cosine * shadow_brightness
                } else {
                    cosine
                };
            }
            if let Some(sky) = sky {
                light = (1.0 - sky.weight) * light + sky.weight * sample(sky.sky_view, &bilinear);
            }
            *o = shade_byte(light);
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::angles::direction as sun_direction;

    #[test]
    fn a_flat_grid_shades_to_the_sine_of_the_altitude() {
        let dem = Dem::from_heights(5, 4, vec![100.0; 20], [30.0, 30.0]);
        let i = horn_intensity(&dem, 1.0, sun_direction(315.0, 30.0));
        assert!(i.iter().all(|c| (*c as f64 - 0.5).abs() < 1e-6));
        // 1 + 254 * 0.5 = 128; halves round up, as gdaldem's do.
        assert_eq!(shade_byte(0.5), 128);
        assert_eq!((shade_byte(-1.0), shade_byte(2.0)), (1, 255));
        // The same bytes as rounding, halves and their neighbours included.
        for k in 0..=254 * 64 {
            for c in [k as f64 / (254.0 * 64.0), (k as f64 + 0.5) / (254.0 * 64.0)] {
                for c in [c.next_down(), c, c.next_up()] {
                    let rounded = (1.0 + 254.0 * c.clamp(0.0, 1.0)).round() as u8;
                    assert_eq!(shade_byte(c), rounded, "{c}");
                }
            }
        }
    }

    #[test]
    fn a_slope_facing_the_sun_is_lit_by_the_cosine_of_its_angle() {
        // Heights rise 30 m per 30 m cell toward the west: a 45-degree face looking east.
        let dem = Dem::from_heights(
            4,
            4,
            (0..16).map(|i| -30.0 * (i % 4) as f32).collect(),
            [30.0, 30.0],
        );
        let sun_east_low = sun_direction(90.0, 45.0);
        let i = horn_intensity(&dem, 1.0, sun_east_low);
        // The normal is (1, 0, 1) / sqrt 2 and the sun (cos 45, 0, sin 45): they coincide.
        assert!((i[5] as f64 - 1.0).abs() < 1e-6, "{}", i[5]);
        let from_west = horn_intensity(&dem, 1.0, sun_direction(270.0, 45.0));
        assert_eq!(from_west[5], 0.0);
        // Exaggeration steepens it: tan = 2, cos(63.4 - 45) = 0.9487.
        let steeper = horn_intensity(&dem, 2.0, sun_east_low);
        assert!((steeper[5] as f64 - 3.0 / 10f64.sqrt()).abs() < 1e-6);
    }
}
