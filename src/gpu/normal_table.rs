//! The normals' pyramid in the adapter's memory, which `shade.wgsl` reads at each pixel's
//! footprint as [`MeanNormals::under_pixels`] does on the CPU: shading on the GPU then needs
//! no footprint normals from the host.

use glam::DVec3;

use super::{Gpu, GpuError};
use crate::accel::mean_normals::{MAX_PROBES, MeanNormals};
use crate::pipeline::camera::{Projection, View};

/// The most levels `Reading` of `shade.wgsl` holds: a pyramid over 2^31 texels a side.
const MOST_LEVELS: usize = 32;

/// The pyramid's levels, one after the other, in one storage buffer.
pub struct GpuNormalTable {
    texels: wgpu::Buffer,
    /// Each level's first value in `texels`, its columns and rows.
    levels: Vec<[u32; 4]>,
    finest_texel: f64,
    cell: [f64; 2],
    longest_footprint: f64,
    /// Where the local frame's origin lies in sample coordinates.
    origin: (f64, f64),
}

impl crate::stage::Bytes for GpuNormalTable {
    fn bytes(&self) -> usize {
        0 // in the adapter's memory, not the host's
    }
}

/// `Reading` of `shade.wgsl`: the eye's view and the pyramid's layout, for the footprints
/// read as the pixels are shaded (zeros where the host read them).
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(super) struct Reading {
    right: [f32; 4],
    up: [f32; 4],
    forward: [f32; 4],
    scale_and_size: [f32; 4],
    offset: [f32; 4],
    eye: [f32; 4],
    table: [f32; 4],
    level_count: u32,
    most_probes: u32,
    unused: [u32; 2],
    levels: [[u32; 4]; MOST_LEVELS],
}

impl Reading {
    /// Footprints read by the host.
    pub(super) fn off() -> Reading {
        bytemuck::Zeroable::zeroed()
    }
}

impl GpuNormalTable {
    /// Copies `table`'s levels to the adapter, all in one storage binding: a pyramid larger
    /// than the adapter binds is left to the CPU.
    pub fn upload(gpu: &Gpu, table: &MeanNormals) -> Result<GpuNormalTable, GpuError> {
        let values: usize = table.levels().iter().map(|l| 9 * l.texels.len()).sum();
        let needed = 4 * values as u64;
        if needed > gpu.largest_binding() || table.levels().len() > MOST_LEVELS {
            return Err(GpuError::TooLarge {
                adapter: gpu.adapter.name.clone(),
                needed,
                allowed: gpu.largest_binding(),
            });
        }
        let mut flat: Vec<f32> = Vec::with_capacity(values);
        let mut levels = Vec::with_capacity(table.levels().len());
        for level in table.levels() {
            levels.push([flat.len() as u32, level.cols as u32, level.rows as u32, 0]);
            flat.extend(level.texels.iter().flatten());
        }
        let texels = gpu.storage_buffer("normals' pyramid", &flat)?;
        Ok(GpuNormalTable {
            texels,
            levels,
            finest_texel: table.finest_texel(),
            cell: table.cell(),
            longest_footprint: table.longest_footprint(),
            origin: table.sample_coordinates(DVec3::ZERO),
        })
    }

    /// Bytes the pyramid holds in the adapter's memory.
    pub fn device_bytes(&self) -> u64 {
        self.texels.size()
    }

    pub(super) fn texels(&self) -> &wgpu::Buffer {
        &self.texels
    }

    /// What the shader reads footprints `scale` pixels wide of `view`, the G-buffer's, with,
    /// the pixels' points given less `eye`. The shader's rays leave the eye: an orthographic
    /// view (the eye's never is) is refused, and the CPU draws.
    pub(super) fn reading(
        &self,
        gpu: &Gpu,
        view: &View,
        eye: DVec3,
        scale: f64,
    ) -> Result<Reading, GpuError> {
        let Projection::Perspective { f, .. } = view.projection else {
            return Err(gpu.failure("the footprints' normals are read only in a perspective view"));
        };
        let pixels_per_unit = f * view.width as f64;
        let with = |v: DVec3| [v.x as f32, v.y as f32, v.z as f32, 0.0];
        // The eye in sample coordinates, from f64: the pixels' points are offsets from it.
        let eye = (
            self.origin.0 + eye.x / self.cell[0],
            self.origin.1 - eye.y / self.cell[1],
        );
        let mut levels = [[0; 4]; MOST_LEVELS];
        levels[..self.levels.len()].copy_from_slice(&self.levels);
        Ok(Reading {
            right: with(view.frame.right),
            up: with(view.frame.up),
            forward: with(view.frame.forward),
            scale_and_size: [
                pixels_per_unit as f32,
                pixels_per_unit as f32,
                view.width as f32,
                view.height as f32,
            ],
            offset: [
                view.offset[0] as f32,
                view.offset[1] as f32,
                scale as f32,
                self.cell[0].min(self.cell[1]) as f32,
            ],
            eye: [
                eye.0 as f32,
                eye.1 as f32,
                self.cell[0] as f32,
                self.cell[1] as f32,
            ],
            table: [
                self.finest_texel as f32,
                self.longest_footprint as f32,
                0.0,
                0.0,
            ],
            level_count: self.levels.len() as u32,
            most_probes: MAX_PROBES as u32,
            unused: [0; 2],
            levels,
        })
    }
}
