//! demray: realistic rendering of digital elevation models with cast shadows, by the
//! *indirect ray tracing* of "An indirect ray tracing algorithm for geographic data".
//!
//! The pipeline, one module per stage:
//! [`dem`] -> [`surface`] (bicubic B-spline) -> [`mesh`] -> [`eye_pass`] (visibility and
//! G-buffer) -> [`light_pass`] (lit flags, for what the eye sees) or [`horizon`] (a sun's
//! sweep) -> [`shadow`] (the decision) -> [`shade`] -> image, with [`camera`] (the viewing
//! transform T and f) and [`raster`] (the one z-buffer scan-line rasteriser, drawing blocks
//! of the mesh coarser where the image cannot resolve them: [`lod`]) beneath the passes, [`reference`](mod@reference) (an exact ray tracer over the same triangles) beside
//! them, [`atmosphere`] (the sky, the sunlight through the air and aerial perspective) after
//! shading, [`renderer`] caching each stage by the inputs it used, and [`output`] writing
//! results atomically. Beside them: [`map`] (the DEM seen straight down, as GIS hillshades
//! are), [`skyview`] (the sky-view factor, how much of the sky each sample sees) and
//! [`ramp`] (colour ramps by height, and `gdaldem color-relief` files) and [`drape`] (a
//! georeferenced image whose colours the terrain takes), both the shading's colour sources.
//! [`animation`] renders a scene for each frame of an animation and writes them to a video;
//! [`synthetic`] makes terrain of any size, with fine detail, for measuring.

pub mod animation;
pub mod atmosphere;
pub mod camera;
pub mod cancel;
pub mod dem;
pub mod drape;
pub mod evaluate;
pub mod eye_pass;
pub mod horizon;
pub mod light_pass;
pub mod lod;
pub mod map;
pub mod mesh;
pub mod output;
mod prefetch;
pub mod pyramid;
pub mod ramp;
pub mod raster;
pub mod reference;
pub mod renderer;
pub mod scene;
pub mod shade;
pub mod shadow;
pub mod skyview;
pub mod stage;
pub mod surface;
pub mod synthetic;
pub mod tin;
#[cfg(feature = "viewer")]
pub mod viewer;

pub use cancel::{Cancel, Cancelled};
pub use dem::Dem;
pub use renderer::{Frame, RenderError, Renderer, Stats};
pub use scene::{Light, Scene};
pub use stage::Stage;
