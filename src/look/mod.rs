//! The look: the sources of colour and light the shading takes beside the sun.
//!
//! - [`atmosphere`]: the sky's colour, the sunlight through the air, aerial perspective;
//! - [`ramp`]: colour ramps by height, presets and `gdaldem color-relief` files;
//! - [`drape`]: a georeferenced image whose colours the terrain takes;
//! - [`skyview`]: the sky-view factor, how much of the sky each sample sees.

pub mod atmosphere;
pub mod drape;
pub mod ramp;
pub mod skyview;
