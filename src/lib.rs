//! demray: realistic rendering of digital elevation models with cast shadows, by the
//! *indirect ray tracing* of "An indirect ray tracing algorithm for geographic data".
//!
//! The folders follow the paper's pipeline, `Dem -> Surface -> Mesh -> light pass -> eye pass
//! -> shading -> Image`:
//! - [`dem`]: the input, a grid of heights with its ground scale and voids, and its readers;
//! - [`pipeline`]: the paper's stages in order, with the camera (T and f) and the one
//!   z-buffer rasteriser both passes draw with;
//! - [`accel`]: the structures that make the stages fast and the exact answers cheap (the
//!   mesh's bounding volume hierarchy, the maximum mipmap over the samples, rays through the
//!   sample grid, the sun's sweep, the level of detail);
//! - [`look`]: what colours the shading (the air, colour ramps, drapes, the sky-view factor);
//! - [`render`]: the renderer, running the [`stage`] graph and caching each stage's product
//!   by the inputs it used;
//! - products beside the 3-D still: [`map`] (the DEM seen straight down), [`animation`]
//!   (a scene per frame, to a video) and [`scene`] (a still's settings and their files);
//! - [`carto`]: contour lines as GeoJSON, and the terrain as a solid mesh (STL, glTF);
//! - [`measure`]: error against exact references, and terrain made for measuring;
//! - [`support`]: cancelling long work, atomic file writes, memory prefetch hints.
//!
//! The command line and the viewer are the binary's front ends; the library has no GUI.

pub mod accel;
pub mod animation;
pub mod carto;
pub mod dem;
#[cfg(feature = "gpu")]
pub mod gpu;
pub mod look;
pub mod map;
pub mod measure;
pub mod pipeline;
pub mod render;
pub mod scene;
pub mod stage;
pub mod support;

pub use dem::Dem;
pub use render::{Frame, RenderError, Renderer, Stats};
pub use scene::{Light, Scene};
pub use stage::Stage;
pub use support::cancel::{Cancel, Cancelled};
