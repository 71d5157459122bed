//! Rays from the eye against the DEM's own samples on the GPU: every pixel's ray walked
//! through the maximum mipmap to the nearest front face by a compute shader (`rays.wgsl`'s
//! `meet`), the walk of the CPU's [`SampleGrid::meet`] in f32 relative to the eye: the
//! samples' own triangles for the exact method, coarser cells where the pixel covers them
//! for the default method over the samples.
//!
//! The GPU finds which triangle each ray meets, the search that costs; the CPU then finds
//! the point again in f64 on that one triangle, or moves a point on coarser cells onto the
//! samples ([`SampleGrid::settle`]), and makes the texel from the surface there, as for its
//! own rays.

use rayon::prelude::*;

use super::PassError;
use super::heights::{GpuHeights, Rays};
use crate::accel::sample_grid::{Footprint, Meeting, SampleGrid};
use crate::pipeline::camera::{Ray, View};
use crate::support::cancel::Cancel;

/// A ray from the eye, as `Ray` of `rays.wgsl`: a [`Track`](crate::accel::max_mipmap::Track)
/// relative to its origin's sample.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct EyeRay {
    i: i32,
    j: i32,
    fu: f32,
    fv: f32,
    z0: f32,
    du: f32,
    dv: f32,
    rise: f32,
    reach: f32,
}

/// Where a ray met the surface, as `Hit` of `rays.wgsl`: `i` is [`MISSED`] where it met none.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
struct Hit {
    t: f32,
    i: u32,
    j: u32,
    half: u32,
}

/// `MISSED` of `rays.wgsl`.
const MISSED: u32 = u32::MAX;
/// A hit's `half` on coarser cells (`COARSE` of `rays.wgsl`).
const COARSE: u32 = 2;

/// An origin this many samples from the grid or farther is not sent (an f32 fraction of it
/// would be meaningless): its ray is taken to miss.
const FARTHEST_ORIGIN: f64 = (1u64 << 30) as f64;

/// What each pixel's ray from the eye met, as the GPU found it, and the adapter's own
/// milliseconds.
pub struct EyeHits {
    hits: Vec<Hit>,
    gpu_ms: Option<f64>,
}

impl crate::stage::Bytes for EyeHits {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.hits)
    }
}

impl EyeHits {
    pub fn gpu_ms(&self) -> Option<f64> {
        self.gpu_ms
    }

    /// What the ray of `pixel`, `ray`, meets (the ray it was traced along): none where it
    /// met nothing, or where the GPU named no cell of `grid` (the grid it was traced over).
    pub fn meeting(&self, pixel: usize, ray: &Ray, grid: &SampleGrid) -> Option<Meeting> {
        let hit = self.hits.get(pixel)?;
        let [cols, rows] = grid.cells();
        let (i, j, t) = (hit.i as usize, hit.j as usize, hit.t as f64);
        if hit.i == MISSED || !(t >= 0.0 && t.is_finite()) {
            return None;
        }
        match hit.half {
            COARSE => Some(Meeting::Coarse {
                t,
                point: ray.origin + ray.dir * t,
            }),
            half @ (0 | 1) if i < cols && j < rows => Some(Meeting::Found {
                ray: *ray,
                t,
                cell: (i, j),
                half: half as usize,
            }),
            _ => None,
        }
    }
}

impl GpuHeights {
    /// Where each pixel's ray of `view` through its centre first meets `grid` (these
    /// heights, at its exaggeration) from the front, on coarser cells where `footprint`
    /// lets them stand in.
    pub fn eye_hits(
        &self,
        view: &View,
        grid: &SampleGrid,
        footprint: Option<&Footprint>,
        cancel: &Cancel,
    ) -> Result<EyeHits, PassError> {
        let (width, height) = (view.width as usize, view.height as usize);
        let base = self.highest * grid.exaggeration();
        let (sent, rays): (Vec<usize>, Vec<EyeRay>) = (0..width * height)
            .into_par_iter()
            .filter_map(|pixel| {
                let ray = view.ray((pixel % width) as f64 + 0.5, (pixel / width) as f64 + 0.5);
                let track = grid.track_of(&ray);
                let near = |x: f64| x.abs() < FARTHEST_ORIGIN;
                // Behind the eye, or NaN from a degenerate ray: nothing met.
                if !(near(track.u0) && near(track.v0) && track.reach >= 0.0) {
                    return None;
                }
                let (i, j) = (track.u0.floor(), track.v0.floor());
                let sent = EyeRay {
                    i: i as i32,
                    j: j as i32,
                    fu: (track.u0 - i) as f32,
                    fv: (track.v0 - j) as f32,
                    z0: (track.z0 - base) as f32,
                    du: track.du as f32,
                    dv: track.dv as f32,
                    rise: track.rise as f32,
                    reach: track.reach.min(f32::MAX as f64) as f32,
                };
                ray.dir.is_finite().then_some((pixel, sent))
            })
            .unzip();
        let missed = Hit {
            t: f32::INFINITY,
            i: MISSED,
            j: 0,
            half: 0,
        };
        let mut hits = vec![missed; width * height];
        let mut gpu_ms = None;
        let per_dispatch = self.rays_a_dispatch(std::mem::size_of::<EyeRay>());
        let walk = || Rays::FromEye {
            footprint,
            cell_size: grid.cell_size(),
        };
        for (pixels, batch) in sent.chunks(per_dispatch).zip(rays.chunks(per_dispatch)) {
            cancel.check().map_err(|_| PassError::Cancelled)?;
            let (met, ms) = self
                .dispatch::<EyeRay, Hit>(walk(), batch, grid.exaggeration())
                .map_err(PassError::Gpu)?;
            if let Some(ms) = ms {
                *gpu_ms.get_or_insert(0.0) += ms;
            }
            for (pixel, hit) in pixels.iter().zip(met) {
                hits[*pixel] = hit;
            }
        }
        Ok(EyeHits { hits, gpu_ms })
    }
}
