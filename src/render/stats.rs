//! A render's statistics (what each stage took, the counts `--stats` prints) and what the
//! renderer holds against its memory budget, with their JSON.

use serde::Serialize;

use crate::pipeline::shadow::ShadowMethod;
use crate::stage::{Stage, StageTime};

#[derive(Clone, Debug, Default, Serialize)]
pub struct Stats {
    pub width: u32,
    pub height: u32,
    pub stages: Vec<StageTime>,
    pub total_ms: f64,
    /// The mesh's precision: the scene's, or lower where the DEM is too large for it.
    pub precision: f64,
    /// Whether the rays from the eye met the DEM's own samples rather than the mesh (the
    /// exact method, and the default beyond the vertex budget, whose mesh then serves the
    /// sun's sweep alone).
    pub rays_meet_samples: bool,
    pub triangles: usize,
    /// Triangles that own at least one pixel of the image.
    pub drawn: usize,
    /// Mesh cells in flat blocks, and blocks the eye pass drew coarser than the mesh.
    pub flat_cells: usize,
    pub coarse_blocks: usize,
    /// Triangles flagged lit by the light pass (0 when it did not run).
    pub lit: usize,
    /// Size of the (first) light buffer, [0, 0] when no light pass ran.
    pub light_buffer: [u32; 2],
    /// Samples in all the light buffers, and in the views they were cut from.
    pub light_samples: usize,
    pub light_samples_uncut: usize,
    /// Pixels that show terrain, and those of them the light reaches.
    pub terrain_pixels: usize,
    pub lit_pixels: usize,
    pub shadows: ShadowMethod,
    /// Exact shadow rays traced, and the pixels they decided (a sun's disc takes 1 to 7 rays
    /// a pixel outside the reference, which traces the disc's samples).
    pub shadow_rays: usize,
    pub ray_pixels: usize,
    /// Terrain pixels that see part of the sun's disc: its penumbrae.
    pub penumbra_pixels: usize,
    /// True when the light was too high for any shadow and the shadow work was skipped.
    pub shadows_skipped: bool,
    /// The sun's angular radius in degrees, and the rays an exact decision traces (1, or the
    /// samples of the sun's disc).
    pub sun_radius_deg: f64,
    pub rays_per_pixel: usize,
    /// Samples per pixel along each side (every pass ran once per sample).
    pub samples: u32,
    /// What drew the z-buffers ("CPU", or "GPU: " and the adapter).
    pub backend: String,
    /// The GPU's own milliseconds in the stages it drew this frame (timestamp queries, where
    /// the adapter has them): without the waits and copies the stages' times also count.
    pub gpu_ms: Vec<(Stage, f64)>,
    /// Why the GPU back end asked for left the frame to the CPU's, if it did.
    pub gpu_refused: Option<String>,
    /// The visibility through the haze in km (0: none).
    pub haze_km: f64,
    /// What the renderer holds after the frame, against the memory budget.
    pub memory: MemoryUse,
}

/// What the DEM and every stage's cached results hold (their buffers kept for reuse
/// included), against the memory budget a DEM's load is checked against
/// ([`crate::dem::default_memory_budget`]): `--stats` and the status bar show it.
#[derive(Clone, Debug, Default, Serialize)]
pub struct MemoryUse {
    pub budget: u64,
    pub dem: u64,
    pub stages: Vec<(Stage, u64)>,
    /// What the GPU back end holds in the adapter's memory between frames (the mesh), beside
    /// the host's: its targets live only while a pass draws.
    pub gpu: u64,
}

impl MemoryUse {
    pub fn total(&self) -> u64 {
        self.dem + self.stages.iter().map(|(_, bytes)| bytes).sum::<u64>()
    }
}

impl Stats {
    /// These statistics of one sample after `earlier`, those of the samples before it: the
    /// stages' times summed, the counts this sample's.
    pub(super) fn after(mut self, earlier: Stats) -> Stats {
        let mine = std::mem::replace(&mut self.stages, earlier.stages);
        self.add_times(&mine);
        for (stage, ms) in earlier.gpu_ms {
            match self.gpu_ms.iter_mut().find(|(s, _)| *s == stage) {
                Some((_, mine)) => *mine += ms,
                None => self.gpu_ms.push((stage, ms)),
            }
        }
        self
    }

    /// Adds `times` to the stages' times: a stage's milliseconds summed, run if it ran once.
    pub(super) fn add_times(&mut self, times: &[StageTime]) {
        for time in times {
            match self.stages.iter_mut().find(|s| s.stage == time.stage) {
                Some(s) => {
                    s.ms += time.ms;
                    s.ran |= time.ran;
                }
                None => self.stages.push(time.clone()),
            }
        }
    }

    /// The stages that ran, by name.
    pub fn ran(&self) -> Vec<&'static str> {
        self.stages
            .iter()
            .filter(|s| s.ran)
            .map(|s| s.stage.name())
            .collect()
    }

    /// One JSON object: milliseconds per stage, which ran, and the counts.
    pub fn to_json(&self) -> serde_json::Value {
        let ms: serde_json::Map<String, serde_json::Value> = self
            .stages
            .iter()
            .map(|s| (s.stage.name().to_owned(), (round3(s.ms)).into()))
            .collect();
        serde_json::json!({
            "width": self.width,
            "height": self.height,
            "ms": ms,
            "total_ms": round3(self.total_ms),
            "ran": self.ran(),
            "precision": self.precision,
            "rays_meet_samples": self.rays_meet_samples,
            "triangles": { "total": self.triangles, "drawn": self.drawn, "lit": self.lit },
            "flat_cells": self.flat_cells,
            "coarse_blocks": self.coarse_blocks,
            "light_buffer": self.light_buffer,
            "light_samples": { "drawn": self.light_samples, "uncut": self.light_samples_uncut },
            "terrain_pixels": self.terrain_pixels,
            "lit_pixels": self.lit_pixels,
            "shadows": self.shadows,
            "shadow_rays": self.shadow_rays,
            "ray_pixels": self.ray_pixels,
            "penumbra_pixels": self.penumbra_pixels,
            "shadows_skipped": self.shadows_skipped,
            "sun_radius_deg": self.sun_radius_deg,
            "rays_per_pixel": self.rays_per_pixel,
            "samples": self.samples,
            "backend": self.backend,
            "gpu_refused": self.gpu_refused,
            "gpu_ms": self.gpu_ms.iter()
                .map(|(stage, ms)| (stage.name().to_owned(), round3(*ms).into()))
                .collect::<serde_json::Map<String, serde_json::Value>>(),
            "haze_km": self.haze_km,
            "memory": {
                "budget": self.memory.budget,
                "total": self.memory.total(),
                "dem": self.memory.dem,
                "gpu": self.memory.gpu,
                "stages": self.memory.stages.iter()
                    .map(|(stage, bytes)| (stage.name().to_owned(), (*bytes).into()))
                    .collect::<serde_json::Map<String, serde_json::Value>>(),
            },
        })
    }
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}
