//! Hillshading as `gdaldem hillshade` does it: Horn's 3 x 3 gradient, Lambert's cosine with
//! the sun, mapped to 1..255 (1 where the face turns from the sun).
//!
//! The gradient uses the DEM's cell size in metres along each axis, which for a lat/lon DEM
//! is what gdaldem's `-s` scale approximates with one number; at the grid's border the
//! nearest row or column is repeated (gdaldem's `-compute_edges` has the same intent).

use glam::DVec3;
use rayon::prelude::*;

use super::{MapCamera, SHADE_NODATA};
use crate::dem::Dem;

/// Per DEM cell: the cosine between the surface normal and the sun, clamped at 0.
pub fn horn_intensity(dem: &Dem, exaggeration: f64, sun: DVec3) -> Vec<f32> {
    let (w, h) = (dem.width, dem.height);
    let [cx, cy] = dem.cell_size;
    // Eight times the cell size: Horn's weights (1, 2, 1) on both sides sum to 8.
    let (kx, ky) = (exaggeration / (8.0 * cx), exaggeration / (8.0 * cy));
    let mut out = vec![0.0f32; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(r, row)| {
        let (north, south) = (r.saturating_sub(1), (r + 1).min(h - 1));
        let z = |c: usize, rr: usize| dem.heights[rr * w + c] as f64;
        for (c, o) in row.iter_mut().enumerate() {
            let (west, east) = (c.saturating_sub(1), (c + 1).min(w - 1));
            let column = |cc: usize| z(cc, north) + 2.0 * z(cc, r) + z(cc, south);
            let line = |rr: usize| z(west, rr) + 2.0 * z(c, rr) + z(east, rr);
            let dz_east = (column(east) - column(west)) * kx;
            let dz_north = (line(north) - line(south)) * ky;
            let cosine = (sun.z - sun.x * dz_east - sun.y * dz_north)
                / (1.0 + dz_east * dz_east + dz_north * dz_north).sqrt();
            *o = if cosine.is_finite() {
                cosine.max(0.0) as f32
            } else {
                0.0
            };
        }
    });
    out
}

/// gdaldem's byte for a cosine: 1 + 254 cos, rounded.
#[inline]
pub fn shade_byte(cosine: f64) -> u8 {
    (1.0 + 254.0 * cosine.clamp(0.0, 1.0)).round() as u8
}

/// The hillshade of every pixel of the camera: the cosine interpolated bilinearly between
/// cells, scaled by `shadow_brightness` where the pixel is in shadow, and [`SHADE_NODATA`]
/// where the nearest cell is a void.
pub fn to_bytes(
    dem: &Dem,
    camera: &MapCamera,
    intensity: &[f32],
    in_shadow: &[bool],
    shadow_brightness: f64,
) -> Vec<u8> {
    let (w, h) = (dem.width, dem.height);
    let cw = camera.width as usize;
    let mut out = vec![0u8; cw * camera.height as usize];
    out.par_chunks_mut(cw).enumerate().for_each(|(py, row)| {
        for (px, o) in row.iter_mut().enumerate() {
            let (u, v) = camera.sample_at(px as u32, py as u32);
            let (u, v) = (u.clamp(0.0, (w - 1) as f64), v.clamp(0.0, (h - 1) as f64));
            let nearest = v.round() as usize * w + u.round() as usize;
            if !dem.valid[nearest] {
                *o = SHADE_NODATA;
                continue;
            }
            let (c0, r0) = (u.floor() as usize, v.floor() as usize);
            let (c1, r1) = ((c0 + 1).min(w - 1), (r0 + 1).min(h - 1));
            let (fu, fv) = (u - c0 as f64, v - r0 as f64);
            let at = |c: usize, r: usize| intensity[r * w + c] as f64;
            let cosine = (at(c0, r0) * (1.0 - fu) + at(c1, r0) * fu) * (1.0 - fv)
                + (at(c0, r1) * (1.0 - fu) + at(c1, r1) * fu) * fv;
            let shadowed = in_shadow[py * cw + px];
            *o = shade_byte(if shadowed {
                cosine * shadow_brightness
            } else {
                cosine
            });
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
        // 1 + 254 * 0.5 = 128.
        assert_eq!(shade_byte(0.5), 128);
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
