//! Shadow clearance on a height grid by one sweep away from a sun, O(cells).
//!
//! Each grid point's *shadow height* is the lowest height a sun ray there clears all terrain
//! toward the sun at, `S(p) = max(z(p), S(q) - drop)`, where q is one grid line nearer the sun
//! along the ray and `drop` what the ray climbs between them. The *clearance* `z(p) - (S(q) -
//! drop)` is how far the point stands above the shadow cast on it: negative in shadow. S at
//! q, which falls between grid points, is interpolated linearly along its line, so the sweep
//! follows the triangle surface only approximately: the map uses it as it is, the 3-D view
//! sends an exact ray wherever the clearance is too close to zero to trust.
//!
//! The grid is walked line by line across the axis nearer the sun's azimuth, and each line's
//! heights and answers are kept contiguous (a column-wise walk transposes the heights first),
//! so the inner loop reads memory in order.
//!
//! A sun of finite size is swept twice, along the lowest and the highest ray of its disc, and
//! what a point sees of the disc is read from both (`disc`).
//!
//! - `lines`: the order the grid's lines are kept and walked in, away from the sun.
//! - `sweep`: the recurrence along the lines, and the marks of whole cells.
//! - `map`: the map's sweeps over a height grid, a block of lines at a time.
//! - `bounds`: the map's certain shadows, by sweeps that bound the shadow height of the
//!   triangle surface from above and below.
//! - `mesh`: the 3-D view's sweeps over the mesh, and their readings cell by cell.
//! - `disc`: the share of the sun's disc a vertex sees.

mod bounds;
mod disc;
mod lines;
mod map;
mod mesh;
mod sweep;

pub use bounds::certain;
pub use disc::{DiscCorner, Margin, disc_share};
pub use lines::LineOrder;
pub use map::{HeightGrid, shadowed};
pub(crate) use mesh::HIGHEST_SWEPT_ALTITUDE;
pub use mesh::{CellPosition, Certainty, SunSweep, SweepGrid};
