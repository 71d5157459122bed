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
    let (mut sum, mut max) = (0.0, 0.0f64);
    for (pa, pb) in a.pixels.iter().zip(&b.pixels) {
        let d = (grey(pa) - grey(pb)).abs();
        sum += d * d;
        max = max.max(d);
    }
    let n = a.pixels.len().max(1) as f64;
    IntensityError {
        rmse: (sum / n).sqrt(),
        max,
    }
}

/// A pixel's grey level: the mean of R, G and B, 0 to 255.
fn grey(p: &[u8; 4]) -> f64 {
    (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0
}

/// A picture's error against a truth in grey levels (the mean of R, G and B, 0 to 255), over
/// the pixels that show terrain.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PictureError {
    pub rmse: f64,
    /// The largest error but for the worst 1 % of pixels (the 99th percentile).
    pub p99: f64,
    /// The structural similarity (8 x 8 windows, 1 for the same picture), the mean of its
    /// map over the terrain.
    pub ssim: f64,
}

/// The error of `image` against `truth` over the pixels where `is_terrain(pixel)`.
pub fn picture_error(
    image: &Image,
    truth: &Image,
    is_terrain: impl Fn(usize) -> bool,
) -> PictureError {
    assert_eq!(
        (image.width, image.height),
        (truth.width, truth.height),
        "images of different sizes"
    );
    let mut errors: Vec<f64> = (0..image.pixels.len())
        .filter(|&i| is_terrain(i))
        .map(|i| (grey(&image.pixels[i]) - grey(&truth.pixels[i])).abs())
        .collect();
    if errors.is_empty() {
        return PictureError {
            rmse: 0.0,
            p99: 0.0,
            ssim: 1.0,
        };
    }
    let rmse = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let at = ((errors.len() - 1) as f64 * 0.99).round() as usize;
    let p99 = *errors.select_nth_unstable_by(at, f64::total_cmp).1;
    let luma = |img: &Image| {
        image::GrayImage::from_fn(img.width, img.height, |x, y| {
            let p = &img.pixels[(y * img.width + x) as usize];
            image::Luma([grey(p).round() as u8])
        })
    };
    let ssim = image_compare::gray_similarity_structure(
        &image_compare::Algorithm::MSSIMSimple,
        &luma(image),
        &luma(truth),
    )
    .map_or(f64::NAN, |similarity| {
        // The map, quantised to 1/255 (negative similarities as 0): its mean over terrain.
        let map = similarity.image.to_color_map().to_luma8();
        let (sum, n) = map
            .pixels()
            .enumerate()
            .filter(|(i, _)| is_terrain(*i))
            .fold((0.0, 0usize), |(s, n), (_, p)| (s + p.0[0] as f64, n + 1));
        sum / n.max(1) as f64 / 255.0
    });
    PictureError { rmse, p99, ssim }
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
    fn a_picture_error_counts_terrain_pixels_alone() {
        fn image(v: impl Fn(usize) -> u8) -> Image {
            Image {
                width: 16,
                height: 16,
                pixels: (0..256).map(|i| [v(i), v(i), v(i), 255]).collect(),
            }
        }
        let truth = image(|i| (i % 16 * 8) as u8);
        assert_eq!(
            picture_error(&truth, &truth, |_| true),
            PictureError {
                rmse: 0.0,
                p99: 0.0,
                ssim: 1.0
            }
        );
        // Ten pixels off by 40 among 100 terrain pixels; sky pixels off by far more.
        let off = image(|i| match i {
            0..10 => (i % 16 * 8 + 40) as u8,
            10..100 => (i % 16 * 8) as u8,
            _ => 255,
        });
        let e = picture_error(&off, &truth, |i| i < 100);
        assert!(
            (e.rmse - (10.0 * 1600.0 / 100.0f64).sqrt()).abs() < 1e-9,
            "{e:?}"
        );
        assert_eq!(e.p99, 40.0);
        assert!(e.ssim < 1.0 && e.ssim > 0.0, "{e:?}");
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
