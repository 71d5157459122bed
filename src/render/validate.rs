//! The limits on a scene's settings, and the check of a scene against them before any work.

use crate::pipeline::camera::CameraError;
use crate::scene::Scene;
use crate::scene::{MAX_SAMPLES, MAX_SUN_RADIUS_DEG};

use super::RenderError;

/// The largest image side accepted, and the most pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;
pub const MAX_IMAGE_PIXELS: u64 = 8192 * 8192;
/// The largest light-buffer side.
pub const MAX_LIGHT_RESOLUTION: u32 = 16384;
pub(super) fn check_settings(scene: &Scene) -> Result<(), RenderError> {
    // Any finite precision above 0 is the most the mesh may take: a finer one than the
    // vertex budget holds is lowered to fit (`mesh::precision_within`).
    if !(scene.precision.is_finite() && scene.precision > 0.0) {
        return Err(RenderError::Settings(format!(
            "the precision must be a finite number of vertices per cell above 0, got {}",
            scene.precision
        )));
    }
    if !(1..=MAX_SAMPLES).contains(&scene.samples) {
        return Err(RenderError::Settings(format!(
            "samples per pixel must be 1 to {MAX_SAMPLES} along each side, got {}",
            scene.samples
        )));
    }
    if !(scene.sun_radius.is_finite() && (0.0..=MAX_SUN_RADIUS_DEG).contains(&scene.sun_radius)) {
        return Err(RenderError::Settings(format!(
            "the sun's radius must be 0 to {MAX_SUN_RADIUS_DEG} degrees, got {}",
            scene.sun_radius
        )));
    }
    if !(scene.haze.is_finite() && scene.haze >= 0.0) {
        return Err(RenderError::Settings(format!(
            "the haze's visibility must be 0 (none) or more kilometres, got {}",
            scene.haze
        )));
    }
    if !(scene.exposure.is_finite() && scene.exposure.abs() <= 32.0) {
        return Err(RenderError::Settings(format!(
            "the exposure must be -32 to 32 stops, got {}",
            scene.exposure
        )));
    }
    if scene.water_level.is_some_and(|h| !h.is_finite()) {
        return Err(RenderError::Settings(
            "the water level must be a finite height".into(),
        ));
    }
    let [w, h] = scene.size;
    if w == 0
        || h == 0
        || w > MAX_IMAGE_SIDE
        || h > MAX_IMAGE_SIDE
        || w as u64 * h as u64 > MAX_IMAGE_PIXELS
    {
        return Err(RenderError::Settings(format!(
            "an image of {w} x {h} pixels is outside 1 x 1 to {MAX_IMAGE_SIDE} x {MAX_IMAGE_SIDE} \
             ({MAX_IMAGE_PIXELS} pixels at most)"
        )));
    }
    if scene.light_resolution > MAX_LIGHT_RESOLUTION {
        return Err(RenderError::Settings(format!(
            "the light-buffer resolution {} is outside 0 (automatic) to {MAX_LIGHT_RESOLUTION}",
            scene.light_resolution
        )));
    }
    if !(scene.lod_error_px.is_finite() && scene.lod_error_px >= 0.0) {
        return Err(RenderError::Settings(format!(
            "the level of detail's error must be 0 pixels or more, got {}",
            scene.lod_error_px
        )));
    }
    if !scene.exaggeration.is_finite() {
        return Err(RenderError::Settings(
            "the vertical exaggeration must be a finite number".into(),
        ));
    }
    let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
    if !finite(&scene.world_offset) {
        return Err(RenderError::Settings(
            "the world offset must be finite".into(),
        ));
    }
    match scene.light {
        crate::scene::Light::Sun { azimuth, altitude }
            if !(azimuth.is_finite() && altitude.is_finite()) =>
        {
            return Err(RenderError::Settings(
                "the sun's azimuth and altitude must be finite".into(),
            ));
        }
        crate::scene::Light::Point { position } if !finite(&position) => {
            return Err(CameraError::NotFinite("light").into());
        }
        _ => {}
    }
    Ok(())
}
