//! Terrain made for measuring: a DEM resampled through its B-spline surface to any size, with
//! deterministic fractal detail added at the scales finer than its own samples, so that a
//! size sweep made from one tile has detail to render at every size (an upsampled tile alone
//! is smooth between its samples, and a level of detail would have nothing to leave out).

use std::path::Path;

use rayon::prelude::*;

use crate::dem::{Dem, DemError, check_size, default_memory_budget, stretch_to_coarse};
use crate::pipeline::surface::Surface;

/// The roughness exponent of the detail: each octave half the wavelength of the one before
/// and 2^-ROUGHNESS its amplitude, as fractional Brownian terrain (0.8 is typical of
/// mountains).
const ROUGHNESS: f64 = 0.8;

/// `dem` resampled to `side` samples along its longer side (the other in proportion, both
/// spanning the same first to last sample), with fractal value noise of `amplitude` metres at
/// the source's own cell size, down octave by octave to two new cells: the same for the same
/// arguments. A new sample is void where the source sample nearest it is. A grid over the
/// memory budget is refused before it is allocated.
pub fn with_fine_detail(dem: &Dem, side: usize, amplitude: f64) -> Result<Dem, DemError> {
    let longer = dem.width.max(dem.height).max(2);
    // Saturating, so that an absurd side is refused by the size check below, not overflowed.
    let across = |n: usize| {
        ((n as u64 - 1).saturating_mul(side.max(2) as u64 - 1))
            .div_ceil(longer as u64 - 1)
            .saturating_add(1)
    };
    let (cols, rows) = (across(dem.width.max(2)), across(dem.height.max(2)));
    check_size(Path::new(&dem.source), cols, rows, default_memory_budget())?;
    let (cols, rows) = (cols as usize, rows as usize);
    let mut heights = Surface::fit(dem).heights_on(cols, rows);
    // New cells per source cell: the octaves' wavelengths run from there down to two new
    // cells, the finest a grid shows (none where the grid is no finer than the source).
    let factor = (side.max(2) - 1) as f64 / (longer - 1) as f64;
    let octaves = factor.log2().floor().max(0.0) as u32;
    let octave: Vec<(f64, f64)> = (0..octaves)
        .map(|o| {
            let wavelength = factor / f64::from(1u32 << o);
            (
                1.0 / wavelength,
                amplitude * 2f64.powf(-ROUGHNESS * f64::from(o)),
            )
        })
        .collect();
    // The source sample nearest each new column and row, whose validity the new one takes.
    let nearest = |n: usize, of: usize| -> Vec<usize> {
        (0..n)
            .map(|k| (k as f64 * (of - 1) as f64 / (n - 1) as f64).round() as usize)
            .collect()
    };
    let (source_col, source_row) = (nearest(cols, dem.width), nearest(rows, dem.height));
    heights
        .par_chunks_mut(cols)
        .enumerate()
        .for_each(|(r, row)| {
            let source = source_row[r] * dem.width;
            for (c, h) in row.iter_mut().enumerate() {
                if !dem.valid[source + source_col[c]] {
                    *h = f32::NAN;
                    continue;
                }
                let detail: f64 = (0u32..)
                    .zip(&octave)
                    .map(|(o, (frequency, weight))| {
                        weight * value_noise(c as f64 * frequency, r as f64 * frequency, o)
                    })
                    .sum();
                *h += detail as f32;
            }
        });
    let mut detailed = Dem::from_heights(cols, rows, heights, dem.cell_size);
    detailed.georef = dem.georef.clone();
    stretch_to_coarse(
        &mut detailed.cell_size,
        detailed.georef.as_mut(),
        [dem.width, dem.height],
        [cols, rows],
    );
    detailed.source = format!("{} with fine detail at {cols} x {rows}", dem.source);
    detailed.format = dem.format.clone();
    Ok(detailed)
}

/// Smooth noise in [-1, 1] with a random value at every integer lattice point (one lattice
/// per `octave`), blended between them by smoothstep.
fn value_noise(x: f64, y: f64, octave: u32) -> f64 {
    let (x0, y0) = (x.floor(), y.floor());
    let (tx, ty) = (x - x0, y - y0);
    let smooth = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (smooth(tx), smooth(ty));
    let at = |dx: i64, dy: i64| lattice(x0 as i64 + dx, y0 as i64 + dy, octave);
    let top = at(0, 0) + (at(1, 0) - at(0, 0)) * sx;
    let bottom = at(0, 1) + (at(1, 1) - at(0, 1)) * sx;
    top + (bottom - top) * sy
}

/// A lattice point's value in [-1, 1]: SplitMix64 of its coordinates.
fn lattice(x: i64, y: i64, octave: u32) -> f64 {
    let mut z = (x as u64)
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F))
        .wrapping_add(u64::from(octave).wrapping_mul(0x1656_67B1_9E37_79F9));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_detail_keeps_the_extent_is_repeatable_and_as_rough_as_asked() {
        let flat = Dem::from_heights(11, 6, vec![100.0; 66], [30.0, 30.0]);
        let a = with_fine_detail(&flat, 41, 2.0).unwrap();
        // 10 cells become 40 (four new cells each), 5 become 20.
        assert_eq!((a.width, a.height), (41, 21));
        assert_eq!(a.cell_size, [7.5, 7.5]);
        assert_eq!(a.extent(), flat.extent());
        let b = with_fine_detail(&flat, 41, 2.0).unwrap();
        assert_eq!(a.heights, b.heights, "the same for the same arguments");
        // On flat ground, the detail alone: two octaves (4 and 2 cells), whose weights sum
        // to 2 x (1 + 2^-0.8) = 3.15 m at most.
        let bound = 2.0 * (1.0 + 2f64.powf(-0.8));
        let spread = a
            .heights
            .iter()
            .map(|h| (*h as f64 - 100.0).abs())
            .fold(0.0, f64::max);
        assert!(
            spread > 0.5 && spread <= bound + 1e-4,
            "{spread} against {bound}"
        );
        let none = with_fine_detail(&flat, 41, 0.0).unwrap();
        assert!(none.heights.iter().all(|h| (*h - 100.0).abs() < 1e-4));
        // No finer than the source: no octave to add.
        let same = with_fine_detail(&flat, 11, 2.0).unwrap();
        assert!(
            with_fine_detail(&flat, 1 << 24, 2.0).is_err(),
            "over any budget"
        );
        assert!(same.heights.iter().all(|h| (*h - 100.0).abs() < 1e-4));
    }

    #[test]
    fn a_void_stays_where_its_source_sample_was() {
        let mut heights = vec![50.0f32; 25];
        heights[12] = f32::NAN; // the centre of 5 x 5
        let dem = Dem::from_heights(5, 5, heights, [10.0, 10.0]);
        let fine = with_fine_detail(&dem, 9, 1.0).unwrap();
        let void: Vec<usize> = (0..81).filter(|&k| !fine.valid[k]).collect();
        // New samples nearest source (2, 2): columns and rows 3 to 5 (3.5 and 4.5 round away).
        let expected: Vec<usize> = (3..=5)
            .flat_map(|r| (3..=5).map(move |c| r * 9 + c))
            .filter(|k| {
                let (c, r) = (k % 9, k / 9);
                (
                    (c as f64 / 2.0).round() as usize,
                    (r as f64 / 2.0).round() as usize,
                ) == (2, 2)
            })
            .collect();
        assert_eq!(void, expected);
    }
}
