//! Animations: a scene for every frame, rendered in order and written to a video.
//!
//! - [`timeline`]: what each frame shows, from keyframed scenes, an orbit of the eye and a
//!   moving sun ([`Animation`]).
//! - [`spline`]: the smooth path the eye and the target follow through their keyframes.
//! - [`blend`]: every other setting between two keyframes.
//! - [`keyframes`]: the keyframe file, scenes in the sidecar's schema each with a time.
//! - [`video`]: the MP4 (H.264) and animated PNG writers.
//! - [`export`]: rendering the frames with one renderer while a thread of its own writes
//!   them, with progress and cancelling; what the command line and the viewer call.

pub mod blend;
pub mod export;
pub mod keyframes;
pub mod spline;
pub mod timeline;
pub mod video;

pub use export::{ExportError, ExportProgress, ExportReport, ExportTarget, export};
pub use timeline::{Animation, AnimationError, Keyframe, SunMotion};
pub use video::VideoFormat;
