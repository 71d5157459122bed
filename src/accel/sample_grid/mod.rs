//! The triangle surface through a DEM's samples: the mesh at precision 1, each cell split
//! along the same diagonal as [`crate::pipeline::mesh::Mesh`] (from sample (i, j) to (i + 1, j + 1)),
//! with the maximum mipmap ([`crate::accel::max_mipmap`]) its rays walk.
//!
//! [`SampleGrid`] is exact for that surface: along the ground track of a ray the surface's height is
//! linear between the places where the track crosses a column line, a row line or a cell
//! diagonal, so a shadow ray clears the terrain if and only if it clears it at every such
//! crossing, up to where it leaves the grid or climbs above the highest sample. The ray
//! walks the maximum mipmap, skipping every node whose highest sample it clears, and tests
//! the crossings only inside the 2 x 2-cell blocks it cannot skip: O(log cells) a ray over
//! open terrain. [`SampleGrid::in_shadow_cell_by_cell`] tests every crossing in turn, the same
//! crossings at the same ray parameters, and gives the same answer. A ray from the eye
//! ([`SampleGrid::first_hit`]) walks the same way and meets the triangles of the first block that
//! holds any; with a [`Footprint`] it meets coarser cells where its pixel covers them.
//!
//! - `grid`: the grid of samples, its triangles' heights and the corners of its blocks.
//! - `eye`: rays from the eye, and the [`Footprint`] that lets coarser cells stand in.
//! - `shadow`: rays toward the sun or a point light, for the 3-D view and the map.

mod eye;
mod grid;
mod shadow;

pub use eye::{Footprint, GridHit, Meeting};
pub use grid::SampleGrid;
pub(crate) use shadow::{GRAZE, SunTrack};
