//! The last step: samples within each pixel and their mean in 8-bit pixels.
//!
//! A still of N x N samples a pixel renders the whole frame N^2 times, each time with the
//! view shifted by a sub-pixel offset (so that every stage that does not depend on the view,
//! the mesh, the sun's sweep, the sky light, is made once), and averages the working-space
//! colours. The offsets come from an Owen-scrambled Sobol sequence, whose two first
//! dimensions are a (0, 2)-sequence: for N a power of two the first N^2 put one sample in
//! each of the pixel's N x N sub-squares (stratified, each jittered within its square), and
//! the sets are nested, so the first N^2 samples of a 2N x 2N still are the N x N still's.
//! That is what lets the viewer accumulate a still sample by sample while the view rests,
//! and the converged picture grow by doubling N without starting again.
//!
//! The samples come in pairs mirrored about the pixel's centre, so that the mean of every
//! even number of them lies on the centre. Every pixel takes the same offsets, and a mean
//! off the centre shifts the whole picture: on the Pyrenees the error of k samples against
//! the truth followed their mean's distance from the centre (2.29 grey levels at 0.074 of a
//! pixel, 0.98 at 0.015). A pair's first sample is a point of the sequence pressed into the
//! pixel's left half, its mirror falls in the right half, and the first N^2 / 2 points of a
//! (0, 2)-sequence so pressed hold one in each of the half's N^2 / 2 squares, so pairs keep
//! the N x N stratification. An odd N^2's last sample, without a mirror, is the centre.

use glam::Vec3;
use rayon::prelude::*;

use crate::pipeline::shade::{Image, LightSpace, Radiance, encode_srgb, to_byte};

/// The scramble of the sequence: any fixed value gives the same stratification.
const SCRAMBLE: u32 = 0x5eed_d3a1;

/// The most samples a pixel takes (the sequence's length, 2^16).
pub const MAX_SAMPLES_PER_PIXEL: u32 = 1 << 16;

/// Where sample `k` of `per_side` x `per_side` falls in its pixel, in pixels from the pixel's
/// top-left corner. The last of an odd number, left without its mirror, is the pixel's
/// centre, so that every still's mean is centred: the one sample of a one-sample frame too.
pub fn sample_position(per_side: u32, k: u32) -> [f64; 2] {
    let count = per_side.saturating_mul(per_side);
    if per_side <= 1 || (count % 2 == 1 && k == count - 1) {
        return [0.5, 0.5];
    }
    let k = k % MAX_SAMPLES_PER_PIXEL;
    let [u, v] = [0, 1].map(|dimension| sobol_burley::sample(k / 2, dimension, SCRAMBLE) as f64);
    let first = [u * 0.5, v];
    match k % 2 {
        0 => first,
        _ => first.map(|c| 1.0 - c),
    }
}

/// Whether the picture after the first `samples` of `of` is worth showing while they
/// accumulate ([`Accumulation::image_at_rest`]): only pairs, whose mean lies on the pixels'
/// centres, and the last. On the Pyrenees, against the change's frame's 2.61 grey levels,
/// two stand at 2.31, three at 2.88, four at 1.53, five at 2.16
/// (benches/results/at_rest_pyrenees_1280x720.md).
pub fn worth_showing(samples: u32, of: u32) -> bool {
    samples == of || (samples >= 2 && samples.is_multiple_of(2))
}

/// The sum of the samples taken so far of every pixel, and how many of them met terrain.
pub struct Accumulation {
    pub width: u32,
    pub height: u32,
    sum: Vec<Vec3>,
    terrain: Vec<u16>,
    samples: u32,
}

impl Accumulation {
    pub fn new([width, height]: [u32; 2]) -> Accumulation {
        let n = width as usize * height as usize;
        Accumulation {
            width,
            height,
            sum: vec![Vec3::ZERO; n],
            terrain: vec![0; n],
            samples: 0,
        }
    }

    /// The samples added so far.
    pub fn samples(&self) -> u32 {
        self.samples
    }

    /// Adds one sample of every pixel; `is_terrain(pixel)` says whether it met terrain.
    pub fn add(&mut self, radiance: &Radiance, is_terrain: impl Fn(usize) -> bool + Sync) {
        assert_eq!(
            (radiance.width, radiance.height),
            (self.width, self.height),
            "a sample of another size"
        );
        self.sum
            .par_iter_mut()
            .zip(self.terrain.par_iter_mut())
            .zip(&radiance.pixels)
            .enumerate()
            .for_each(|(i, ((sum, terrain), c))| {
                // A sample that is not finite counts as black, not as a NaN pixel.
                *sum += if c.is_finite() { *c } else { Vec3::ZERO };
                *terrain = terrain.saturating_add(is_terrain(i) as u16);
            });
        self.samples += 1;
    }

    /// The share of pixel `i`'s samples that met terrain (0 before any sample).
    pub fn terrain_share(&self, i: usize) -> f32 {
        self.terrain[i] as f32 / self.samples.max(1) as f32
    }

    /// Whether any of pixel `i`'s samples met terrain.
    pub fn saw_terrain(&self, i: usize) -> bool {
        self.terrain[i] > 0
    }

    /// The mean of the samples so far, times 2^`exposure`, encoded for `space`.
    pub fn image(&self, exposure: f32, space: LightSpace) -> Image {
        let weight = 1.0 / self.samples.max(1) as f32;
        self.encode(exposure, space, |i| self.sum[i] * weight)
    }

    /// The picture shown while the view rests, `self` holding the first of `of` samples:
    /// their mean with the change's own frame `change` (a one-sample frame, its footprints
    /// whole) counted as one more sample, and from the last sample on their mean alone,
    /// the still of `of` samples. The frame's error is a bias where a few narrowed samples'
    /// is noise, so the two together stand nearer the truth than either until the samples
    /// are many (on the Pyrenees, eight 0.98 grey levels from it against 1.03 alone, four
    /// 1.48 against 1.70; sixteen alone 0.64 against 0.65).
    pub fn image_at_rest(
        &self,
        change: &Accumulation,
        of: u32,
        exposure: f32,
        space: LightSpace,
    ) -> Image {
        if self.samples >= of || change.samples == 0 || change.sum.len() != self.sum.len() {
            return self.image(exposure, space);
        }
        let change_weight = 1.0 / change.samples as f32;
        let weight = 1.0 / (self.samples + 1) as f32;
        self.encode(exposure, space, |i| {
            (self.sum[i] + change.sum[i] * change_weight) * weight
        })
    }

    /// The picture of `mean(pixel)` (working space), times 2^`exposure`, encoded for `space`.
    fn encode(
        &self,
        exposure: f32,
        space: LightSpace,
        mean: impl Fn(usize) -> Vec3 + Sync,
    ) -> Image {
        let gain = exposure.exp2();
        let pixels = (0..self.sum.len())
            .into_par_iter()
            .map(|i| {
                let c = mean(i) * gain;
                let c = match space {
                    LightSpace::Display => c,
                    LightSpace::Linear => encode_srgb(c),
                };
                [to_byte(c.x), to_byte(c.y), to_byte(c.z), 255]
            })
            .collect();
        Image {
            width: self.width,
            height: self.height,
            pixels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_sample_is_the_pixel_centre() {
        assert_eq!(sample_position(1, 0), [0.5, 0.5]);
    }

    /// For N a power of two the first N^2 samples put one in each of N x N sub-squares, and
    /// as the first N^2 of (2N)^2 they are the N x N set: stratified and nested.
    #[test]
    fn samples_are_stratified_at_every_power_of_two() {
        for n in [2u32, 4, 8, 16] {
            let mut seen = vec![false; (n * n) as usize];
            for k in 0..n * n {
                let [u, v] = sample_position(n, k);
                assert!((0.0..1.0).contains(&u) && (0.0..1.0).contains(&v));
                let cell = (v * n as f64) as u32 * n + (u * n as f64) as u32;
                assert!(
                    !seen[cell as usize],
                    "two samples in one of {n} x {n} squares"
                );
                seen[cell as usize] = true;
            }
            assert_eq!(sample_position(n, 3), sample_position(2 * n, 3));
        }
    }

    /// The mean of every even number of samples, and of every still's, is the pixel's
    /// centre, where the one sample of a one-sample frame lies: a mean elsewhere would shift
    /// the whole picture.
    #[test]
    fn every_pair_of_samples_and_every_still_is_centred_on_the_pixel() {
        let off = |per_side: u32, count: u32| {
            let sum = (0..count).fold([0.0; 2], |sum, k| {
                let [u, v] = sample_position(per_side, k);
                [sum[0] + u, sum[1] + v]
            });
            sum.map(|s| (s / count as f64 - 0.5).abs())
                .into_iter()
                .fold(0.0, f64::max)
        };
        for count in (2..=64).step_by(2) {
            assert!(off(8, count) < 1e-9, "the first {count} of 8 x 8");
        }
        for per_side in 1..=16 {
            assert!(
                off(per_side, per_side * per_side) < 1e-9,
                "{per_side} x {per_side}"
            );
        }
    }

    #[test]
    fn the_mean_of_samples_is_encoded_and_non_finite_samples_are_black() {
        let radiance = |c: Vec3| Radiance {
            width: 2,
            height: 1,
            pixels: vec![c, Vec3::splat(f32::NAN)],
        };
        let mut acc = Accumulation::new([2, 1]);
        acc.add(&radiance(Vec3::splat(0.2)), |i| i == 0);
        acc.add(&radiance(Vec3::splat(0.6)), |_| false);
        let image = acc.image(0.0, LightSpace::Display);
        // (0.2 + 0.6) / 2 * 255 = 102; the NaN pixel black.
        assert_eq!(image.pixels, vec![[102, 102, 102, 255], [0, 0, 0, 255]]);
        assert_eq!((acc.samples(), acc.terrain_share(0)), (2, 0.5));
        assert_eq!(
            acc.image(1.0, LightSpace::Display).pixels[0],
            [204, 204, 204, 255]
        );
        // 0.4 in linear light is sRGB's 0.665.
        assert_eq!(
            acc.image(0.0, LightSpace::Linear).pixels[0],
            [170, 170, 170, 255]
        );
    }

    /// At rest the change's frame counts as one more sample until the last is in, and
    /// then the picture is the still of that many samples alone.
    #[test]
    fn at_rest_the_changes_frame_counts_as_a_sample_until_the_last() {
        let grey = |v: f32| Radiance {
            width: 1,
            height: 1,
            pixels: vec![Vec3::splat(v)],
        };
        let mut change = Accumulation::new([1, 1]);
        change.add(&grey(0.8), |_| true);
        let mut samples = Accumulation::new([1, 1]);
        samples.add(&grey(0.2), |_| true);
        let shown = |samples: &Accumulation| {
            samples
                .image_at_rest(&change, 2, 0.0, LightSpace::Display)
                .pixels[0][0]
        };
        // (0.2 + 0.8) / 2 * 255 = 127.5, one of two samples in.
        assert_eq!(shown(&samples), 128);
        samples.add(&grey(0.4), |_| true);
        // (0.2 + 0.4) / 2 * 255 = 76.5: both in, the frame left out.
        assert_eq!(shown(&samples), 77);
        assert_eq!(
            shown(&samples),
            samples.image(0.0, LightSpace::Display).pixels[0][0]
        );
    }
}
