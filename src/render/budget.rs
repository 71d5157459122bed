//! The memory budget: how many mesh vertices a frame may take, and what the renderer holds
//! against the budget.

use crate::stage::{Bytes, Stage};

use super::Renderer;
use super::stats::MemoryUse;

/// Bytes a mesh's vertex costs across the stages that grow with it: its position (12), the
/// sweep's heights and clearances (12 under a point sun, 20 and the margin 4 under a disc),
/// the hierarchy's bounds (about 11 over its levels) and the blocks' (under 1), and 4 to
/// spare.
const MESH_BYTES_PER_VERTEX: usize = 52;

/// Bytes a frame's pixel costs across the stages kept between frames: the eye pass's
/// z-buffer (8), the G-buffer's texel (64), its colour (12) and its share of light (4), a
/// light pass's buffer besides.
const FRAME_BYTES_PER_PIXEL: usize = 128;

impl Renderer {
    /// The most vertices a mesh may take ([`crate::pipeline::mesh::DEFAULT_VERTEX_BUDGET`] unless set):
    /// a scene's precision is the most vertices per cell, lowered where the DEM is too large
    /// for it to fit ([`Stats::precision`](super::Stats::precision) tells the precision used).
    pub fn set_vertex_budget(&mut self, vertices: usize) {
        self.vertex_budget = vertices.max(4);
    }

    /// Sets the memory the DEM and every cached stage may hold together (default: the load's
    /// budget, half the machine's memory).
    pub fn set_memory_budget(&mut self, bytes: u64) {
        self.memory_budget = bytes;
    }

    /// The most vertices a mesh may take for frames of `pixels`: the vertex budget, or
    /// fewer where the memory budget, less the DEM, its surface, the maximum mipmap and
    /// the frame's buffers, holds fewer.
    pub(super) fn vertices_allowed(&self, pixels: usize) -> usize {
        let held = self.dem.bytes() + self.surface.bytes();
        let pyramid = self.dem.width * self.dem.height * 4 / 3;
        let frame = pixels * FRAME_BYTES_PER_PIXEL;
        let left = (self.memory_budget as usize).saturating_sub(held + pyramid + frame);
        self.vertex_budget.min(left / MESH_BYTES_PER_VERTEX).max(4)
    }

    /// What the DEM and the cached stages hold now, against the memory budget.
    pub fn memory_use(&self) -> MemoryUse {
        self.memory_of(self.cache.bytes())
    }

    /// What this renderer and `other`, of the same DEM, hold together: the DEM and what
    /// both share (the load's products, from [`Renderer::sharing_load`]) counted once.
    pub fn memory_use_with(&self, other: &Renderer) -> MemoryUse {
        self.memory_of(self.cache.bytes_with(&other.cache))
    }

    /// What the GPU back end's cached mesh, heights, pyramid and normals' pyramid hold in
    /// the adapter's memory.
    fn gpu_bytes(&self) -> u64 {
        #[cfg(feature = "gpu")]
        {
            use super::GpuHandle;
            use super::backend::{GpuHeights, GpuMesh, GpuNormalTable};
            let cache = &self.cache;
            let mesh = cache.current::<GpuHandle, GpuMesh>(Stage::GpuMesh);
            let heights = cache.current::<GpuHandle, GpuHeights>(Stage::GpuHeights);
            let normals = cache.current::<GpuHandle, GpuNormalTable>(Stage::GpuNormalTable);
            mesh.map_or(0, |m| m.device_bytes())
                + heights.map_or(0, |h| h.device_bytes())
                + normals.map_or(0, |n| n.device_bytes())
        }
        #[cfg(not(feature = "gpu"))]
        0
    }

    fn memory_of(&self, stages: Vec<(Stage, usize)>) -> MemoryUse {
        MemoryUse {
            budget: self.memory_budget,
            dem: self.dem.bytes() as u64,
            stages: stages
                .into_iter()
                .map(|(stage, bytes)| (stage, bytes as u64))
                .collect(),
            gpu: self.gpu_bytes(),
        }
    }
}
