//! The converged picture: what a pixel shows is the mean of the terrain under it, so the
//! truth every method is measured against is the exact method (rays against every sample of
//! the DEM) with stratified, jittered samples a pixel, their number doubled along each side
//! until the picture stops moving.

use std::time::Instant;

use crate::pipeline::pixel_samples::Accumulation;
use crate::pipeline::shade::Image;
use crate::pipeline::shadow::ShadowMethod;
use crate::render::{RenderError, Renderer};
use crate::scene::{MAX_SAMPLES, Scene};
use crate::support::cancel::Cancel;

use super::evaluate::{PictureError, picture_error};

/// The change in grey levels (RMSE over terrain) between N x N and 2N x 2N samples under
/// which the picture counts as converged.
pub const CONVERGED_CHANGE: f64 = 0.5;

pub struct Converged {
    pub image: Image,
    /// The samples a pixel took along each side.
    pub per_side: u32,
    /// The change from the picture of half as many samples along each side.
    pub change: PictureError,
    /// Whether the change fell under [`CONVERGED_CHANGE`] (else `per_side` is the most allowed).
    pub converged: bool,
    /// The samples that met terrain, per pixel: the pixels an error is taken over.
    pub accumulation: Accumulation,
    pub ms: f64,
}

impl Converged {
    /// The error of `image` against this picture, over the pixels where it shows terrain.
    pub fn error_of(&self, image: &Image) -> PictureError {
        picture_error(image, &self.image, |i| self.accumulation.saw_terrain(i))
    }
}

/// The converged picture of `scene`: its exact method with 2 x 2, 4 x 4, ... samples a pixel
/// (each set the first of the next, see [`crate::pipeline::pixel_samples`]) until the
/// picture moves by less than [`CONVERGED_CHANGE`], or at `most_per_side` samples along each
/// side. `progress(samples taken, samples of the current N)` hears of each sample.
pub fn converged(
    renderer: &mut Renderer,
    scene: &Scene,
    most_per_side: u32,
    cancel: &Cancel,
    progress: &mut dyn FnMut(u32, u32),
) -> Result<Converged, RenderError> {
    let start = Instant::now();
    let most = most_per_side.clamp(2, MAX_SAMPLES);
    let scene = Scene {
        shadows: ShadowMethod::Exact,
        samples: most,
        ..scene.clone()
    };
    let mut accumulation = Accumulation::new(scene.size);
    let (mut per_side, mut taken) = (1, 0);
    let mut previous: Option<Image> = None;
    loop {
        while taken < per_side * per_side {
            progress(taken, per_side * per_side);
            renderer.render_sample(&scene, taken, &mut accumulation, cancel, &mut |_| {})?;
            taken += 1;
        }
        let image = accumulation.image(scene.exposure, scene.light_space);
        if let Some(before) = &previous {
            let change = picture_error(before, &image, |i| accumulation.saw_terrain(i));
            let converged = change.rmse < CONVERGED_CHANGE;
            if converged || per_side >= most {
                return Ok(Converged {
                    image,
                    per_side,
                    change,
                    converged,
                    accumulation,
                    ms: start.elapsed().as_secs_f64() * 1e3,
                });
            }
        }
        previous = Some(image);
        per_side *= 2;
    }
}
