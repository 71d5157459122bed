//! Measuring approximations against exact answers: shadow decisions and shaded intensities
//! against the reference ray tracer, and the surface fit against held-out DEM samples.

use crate::dem::Dem;
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::shade::Image;
use crate::pipeline::shadow::ShadowMask;
use crate::pipeline::surface::Surface;

/// Differences of shaded intensity (the mean of R, G and B, 0 to 255) over all pixels.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct IntensityError {
    pub rmse: f64,
    pub max: f64,
}

pub fn intensity_error(a: &Image, b: &Image) -> IntensityError {
    assert_eq!(
        (a.width, a.height),
        (b.width, b.height),
        "images of different sizes"
    );
    let intensity = |p: &[u8; 4]| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0;
    let (mut sum, mut max) = (0.0, 0.0f64);
    for (pa, pb) in a.pixels.iter().zip(&b.pixels) {
        let d = (intensity(pa) - intensity(pb)).abs();
        sum += d * d;
        max = max.max(d);
    }
    let n = a.pixels.len().max(1) as f64;
    IntensityError {
        rmse: (sum / n).sqrt(),
        max,
    }
}

/// The share of pixels showing terrain in both renders whose lit-or-shadow decision differs.
pub fn decision_error(a: (&GBuffer, &ShadowMask), b: (&GBuffer, &ShadowMask)) -> f64 {
    let (mut both, mut differ) = (0usize, 0usize);
    for (i, (ta, tb)) in a.0.texels.iter().zip(&b.0.texels).enumerate() {
        if ta.is_some() && tb.is_some() {
            both += 1;
            differ += (a.1.is_lit(i) != b.1.is_lit(i)) as usize;
        }
    }
    if both == 0 {
        0.0
    } else {
        differ as f64 / both as f64
    }
}

/// How well a surface fitted to every `factor`-th sample predicts the samples in between.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FitError {
    pub factor: usize,
    pub held_out: usize,
    pub bspline_rmse_m: f64,
    pub bilinear_rmse_m: f64,
}

pub fn surface_fit_error(dem: &Dem, factor: usize) -> FitError {
    let factor = factor.max(2);
    let (w, h) = ((dem.width - 1) / factor + 1, (dem.height - 1) / factor + 1);
    let coarse: Vec<f32> = (0..w * h)
        .map(|k| dem.at((k % w) * factor, (k / w) * factor))
        .collect();
    let cell = [
        dem.cell_size[0] * factor as f64,
        dem.cell_size[1] * factor as f64,
    ];
    let coarse = Dem::from_heights(w, h, coarse, cell);
    let surface = Surface::fit(&coarse);
    let (mut held_out, mut spline, mut linear) = (0usize, 0.0, 0.0);
    for row in 0..=(h - 1) * factor {
        for col in 0..=(w - 1) * factor {
            if (row % factor == 0 && col % factor == 0) || !dem.valid[row * dem.width + col] {
                continue;
            }
            let (u, v) = (col as f64 / factor as f64, row as f64 / factor as f64);
            let truth = dem.at(col, row) as f64;
            spline += (surface.eval(u, v).height - truth).powi(2);
            linear += (bilinear(&coarse, u, v) - truth).powi(2);
            held_out += 1;
        }
    }
    let n = held_out.max(1) as f64;
    FitError {
        factor,
        held_out,
        bspline_rmse_m: (spline / n).sqrt(),
        bilinear_rmse_m: (linear / n).sqrt(),
    }
}

fn bilinear(dem: &Dem, u: f64, v: f64) -> f64 {
    let (c0, r0) = (
        (u.floor() as usize).min(dem.width - 2),
        (v.floor() as usize).min(dem.height - 2),
    );
    let (fu, fv) = (u - c0 as f64, v - r0 as f64);
    let at = |c: usize, r: usize| dem.at(c, r) as f64;
    (at(c0, r0) * (1.0 - fu) + at(c0 + 1, r0) * fu) * (1.0 - fv)
        + (at(c0, r0 + 1) * (1.0 - fu) + at(c0 + 1, r0 + 1) * fu) * fv
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_smooth_surface_is_fitted_better_by_the_spline_than_bilinearly() {
        let (w, h) = (81, 61);
        let heights = (0..w * h)
            .map(|k| ((k % w) as f32 * 0.08).sin() * 100.0 + ((k / w) as f32 * 0.05).cos() * 80.0)
            .collect();
        let fit = surface_fit_error(&Dem::from_heights(w, h, heights, [30.0, 30.0]), 4);
        assert_eq!(fit.held_out, 81 * 61 - 21 * 16);
        assert!(fit.bspline_rmse_m < fit.bilinear_rmse_m / 4.0, "{fit:?}");
    }

    #[test]
    fn identical_images_have_no_error() {
        let img = Image {
            width: 2,
            height: 1,
            pixels: vec![[10, 20, 30, 255], [0, 0, 0, 255]],
        };
        assert_eq!(
            intensity_error(&img, &img),
            IntensityError {
                rmse: 0.0,
                max: 0.0
            }
        );
        let mut other = img.clone();
        other.pixels[1] = [30, 30, 30, 255];
        let e = intensity_error(&img, &other);
        assert!((e.max - 30.0).abs() < 1e-12 && (e.rmse - (450.0f64).sqrt()).abs() < 1e-9);
    }
}
