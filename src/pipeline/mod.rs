//! The paper's pipeline, a module per stage, in the order a render runs them:
//! [`surface`] (the DEM fitted by a bicubic B-spline) -> [`mesh`] (the surface cut into
//! triangles at a precision) -> [`eye_pass`] (the z-buffer from the eye and the G-buffer) ->
//! [`base`] (the solid base's walls, met by the eye's rays, where the scene has one) ->
//! [`light_pass`] (the z-buffer from the light and the lit flags), or another of the
//! [`shadow`] methods -> [`footprint_shadows`] (the share of each pixel the sun reaches
//! across a shadow's edge) -> [`shade`] (ambient + diffuse + specular) -> [`silhouettes`]
//! (the outline against the sky covered by its share of each pixel) -> [`pixel_samples`]
//! (the mean of a pixel's jittered samples) -> pixels.
//!
//! Beneath the passes: [`camera`] (the viewing transform T and the view distance f) and
//! [`raster`] (the one z-buffer scan-line rasteriser both passes draw with).

pub mod base;
pub mod camera;
pub mod eye_pass;
pub mod footprint_shadows;
pub mod light_pass;
pub mod mesh;
pub mod pixel_samples;
pub mod raster;
pub mod shade;
pub mod shadow;
pub mod silhouettes;
pub mod surface;
