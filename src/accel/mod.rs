//! Acceleration structures: what makes the stages fast and the exact answers cheap.
//!
//! - [`mesh_bvh`]: a bounding volume hierarchy over the mesh's triangles, following its grid;
//!   the exact rays of the `exact`, `hybrid` and `horizon` methods and the reference walk it.
//! - [`mean_normals`]: a pyramid (mipmap) of the terrain's normals' moments, read at each
//!   pixel's footprint so that one sample a pixel shades what the pixel covers.
//! - [`max_mipmap`]: the maximum (and minimum) mipmap over the DEM's samples, built once per
//!   DEM (Tevs et al. 2008).
//! - [`sample_grid`]: the triangulated grid of samples, whose rays from the eye and towards
//!   the sun walk the maximum mipmap, for DEMs too large to mesh whole and for the map view.
//! - [`sun_sweep`]: shadow clearance by one sweep of the grid away from the sun, O(cells).
//! - [`lod`]: blocks of the mesh drawn coarser where the image cannot resolve them.
//!
//! Two min/max quadtrees stand here side by side: the BVH bounds the mesh's triangles at its
//! precision, the mipmap the samples themselves, so neither can answer for the other.

pub mod lod;
pub mod max_mipmap;
pub mod mean_normals;
pub mod mesh_bvh;
pub mod sample_grid;
pub mod sun_sweep;
