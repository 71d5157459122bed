//! Shadow rays on the GPU over the DEM's own samples, walked through the maximum mipmap by
//! a compute shader, the same walk and the same line crossings as the CPU's
//! [`SampleGrid::blocked_toward`], in f32 relative to each ray's origin: the exact method's
//! rays toward the sun's disc (`rays.wgsl`'s `trace`), and the default method's where its
//! sweep over a coarser mesh is unsure (across the disc by bisection, `across`).
//!
//! A frame sends each pixel's origin and reads back one bit per ray. What decides the rest
//! of the shadow mask (the faces turned away, the base's walls) stays the CPU's.

use glam::DVec3;

use super::PassError;
use super::heights::{GpuHeights, Rays};
use crate::accel::sample_grid::{GRAZE, SampleGrid, SunTrack};
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::shadow::{SUN_DISC_SAMPLES, SunDisc, Unsure, disc_directions};
use crate::support::cancel::Cancel;

/// The shares of the sun each pixel's exact rays see, NaN where none was traced (the sky, a
/// wall of the base, a face turned away), and the adapter's own milliseconds.
pub struct SunShares {
    shares: Vec<f32>,
    /// The rays each pixel's share took, where they vary (across the disc by bisection);
    /// empty where each took the same.
    rays: Vec<u8>,
    gpu_ms: Option<f64>,
}

impl SunShares {
    pub fn shares(&self) -> &[f32] {
        &self.shares
    }

    pub fn rays(&self) -> &[u8] {
        &self.rays
    }

    pub fn gpu_ms(&self) -> Option<f64> {
        self.gpu_ms
    }
}

impl crate::stage::Bytes for SunShares {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.shares)
    }
}

/// A ray's origin, as `Start` of `rays.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct Start {
    i: u32,
    j: u32,
    fu: f32,
    fv: f32,
    facing: u32,
    floor: f32,
}

impl GpuHeights {
    /// The origin of rays from `p` on the surface of `grid`: the sample below it and its
    /// fraction from there, with the bits of the directions that leave its face (`trace`),
    /// or the slope of the lowest ray that does (`across`).
    fn start_at(&self, grid: &SampleGrid, p: DVec3, facing: u32, floor: f64) -> Start {
        let [width, height] = self.size;
        let (umax, vmax) = ((width - 1) as f64, (height - 1) as f64);
        let (u, v) = grid.sample_position(p);
        let (u, v) = (u.clamp(0.0, umax), v.clamp(0.0, vmax));
        let (i, j) = (
            (u.floor() as usize).min(width - 2),
            (v.floor() as usize).min(height - 2),
        );
        Start {
            i: i as u32,
            j: j as u32,
            fu: (u - i as f64) as f32,
            fv: (v - j as f64) as f32,
            facing,
            floor: floor as f32,
        }
    }

    /// The shares of the sun that the pixels of `unsure` (of a G-buffer of `pixels`) see
    /// over the surface of `grid` (these heights, at its exaggeration), NaN elsewhere, as the
    /// CPU's rays find them: across a disc, above their horizon in its vertical plane, found
    /// by bisection between each one's lowest ray and the disc's highest (`across`); toward
    /// a point, one ray (`trace`).
    pub fn unsure_shares(
        &self,
        pixels: usize,
        grid: &SampleGrid,
        unsure: &Unsure,
        cancel: &Cancel,
    ) -> Result<SunShares, PassError> {
        let across = unsure.across();
        let starts: Vec<Start> = (unsure.points.iter().zip(&unsure.floors))
            .map(|(p, floor)| self.start_at(grid, *p, 1, *floor))
            .collect();
        let [cell_u, cell_v] = grid.cell_size();
        let (east, north) = unsure.toward;
        // The plane's direction per metre of ground, the highest ray's slope, the bisections.
        let plane = [[
            (east / cell_u) as f32,
            (-north / cell_v) as f32,
            unsure.top as f32,
            unsure.bisections as f32,
        ]];
        let sun = [track_toward(unsure.sun, grid.cell_size())];
        let mut shares = vec![f32::NAN; pixels];
        let mut rays = vec![0u8; pixels];
        let mut gpu_ms = None;
        let per_dispatch = self.rays_a_dispatch(std::mem::size_of::<Start>());
        let batches = unsure
            .pixels
            .chunks(per_dispatch)
            .zip(starts.chunks(per_dispatch));
        for (indices, batch) in batches {
            cancel.check().map_err(|_| PassError::Cancelled)?;
            let graze = GRAZE as f32;
            let (answers, ms): (Vec<(f64, u8)>, _) = match across {
                true => {
                    let rays = Rays::Across {
                        plane: &plane,
                        graze,
                    };
                    let (horizons, ms) = self
                        .dispatch::<Start, [f32; 2]>(rays, batch, grid.exaggeration())
                        .map_err(PassError::Gpu)?;
                    let shares = horizons.iter();
                    let answers = shares.map(|&[h, n]| (unsure.share_under(h as f64), n as u8));
                    (answers.collect(), ms)
                }
                false => {
                    let rays = Rays::TowardSun {
                        directions: &sun,
                        graze,
                    };
                    let (clear, ms) = self
                        .dispatch::<Start, u32>(rays, batch, grid.exaggeration())
                        .map_err(PassError::Gpu)?;
                    (
                        clear.iter().map(|bits| ((bits & 1) as f64, 1)).collect(),
                        ms,
                    )
                }
            };
            if let Some(ms) = ms {
                *gpu_ms.get_or_insert(0.0) += ms;
            }
            for (index, (share, traced)) in indices.iter().zip(answers) {
                shares[*index] = share as f32;
                rays[*index] = traced;
            }
        }
        Ok(SunShares {
            shares,
            rays,
            gpu_ms,
        })
    }
}

/// A ray's direction toward `sun` per metre of ground over cells `cell_size` metres a side,
/// as `Direction` of `rays.wgsl` (straight up a ray clears everything at once: a rise f32
/// holds).
fn track_toward(sun: DVec3, cell_size: [f64; 2]) -> [f32; 4] {
    let track = SunTrack::new(sun, cell_size);
    [
        track.du as f32,
        track.dv as f32,
        track.rise.min(1e30) as f32,
        0.0,
    ]
}

impl GpuHeights {
    /// The share of the sun (in direction `sun`, of angular size `disc`) that reaches each
    /// pixel of `gbuffer` on the surface of `grid` (these heights, at its exaggeration):
    /// the exact method's rays, [`SUN_DISC_SAMPLES`] across a disc and one for a point,
    /// a ray into the pixel's own face blocked.
    pub fn sun_shares(
        &self,
        gbuffer: &GBuffer,
        grid: &SampleGrid,
        sun: DVec3,
        disc: SunDisc,
        cancel: &Cancel,
    ) -> Result<SunShares, PassError> {
        let directions = match disc.radius > 0.0 {
            true => disc_directions(sun, disc.radius),
            false => vec![sun],
        };
        debug_assert!(directions.len() <= SUN_DISC_SAMPLES);
        // The pixels whose rays are traced, and each one's origin.
        let mut traced = Vec::new();
        let mut starts = Vec::new();
        for (index, texel) in gbuffer.texels.iter().enumerate() {
            let Some(t) = texel else { continue };
            let n = t.flat_normal.as_dvec3();
            if t.wall || n.dot(sun) <= 0.0 {
                continue;
            }
            let facing = directions
                .iter()
                .enumerate()
                .filter(|(_, d)| n.dot(**d) > 0.0)
                .fold(0u32, |bits, (k, _)| bits | 1 << k);
            traced.push(index);
            starts.push(self.start_at(grid, gbuffer.point(t), facing, 0.0));
        }
        let tracks: Vec<[f32; 4]> = directions
            .iter()
            .map(|d| track_toward(*d, grid.cell_size()))
            .collect();
        let mut shares = vec![f32::NAN; gbuffer.texels.len()];
        let mut gpu_ms = None;
        let per_dispatch = self.rays_a_dispatch(std::mem::size_of::<Start>());
        for (indices, batch) in traced.chunks(per_dispatch).zip(starts.chunks(per_dispatch)) {
            cancel.check().map_err(|_| PassError::Cancelled)?;
            let toward = Rays::TowardSun {
                directions: &tracks,
                graze: GRAZE as f32,
            };
            let (clear, ms) = self
                .dispatch::<Start, u32>(toward, batch, grid.exaggeration())
                .map_err(PassError::Gpu)?;
            if let Some(ms) = ms {
                *gpu_ms.get_or_insert(0.0) += ms;
            }
            for (index, bits) in indices.iter().zip(clear) {
                shares[*index] = bits.count_ones() as f32 / directions.len() as f32;
            }
        }
        Ok(SunShares {
            shares,
            rays: Vec::new(),
            gpu_ms,
        })
    }
}
