//! The DEM's samples and the pyramid's maxima in the adapter's memory, and the dispatch of
//! `rays.wgsl`'s rays over them: the exact method's rays toward the sun
//! ([`super::shadow_rays`]) and from the eye ([`super::eye_rays`]) walk the same heights
//! with the same walk, in f32 relative to each ray's origin.

use std::sync::Arc;

use wgpu::util::DeviceExt;

use super::zbuffers::Stopwatch;
use super::{Gpu, GpuError};
use crate::accel::max_mipmap::MaxMipmap;
use crate::accel::sample_grid::Footprint;
use crate::dem::Dem;
use crate::pipeline::shadow::SUN_DISC_SAMPLES;

/// Invocations a workgroup (`rays.wgsl`).
const WORKGROUP: u32 = 64;
/// Rays a dispatch: the cancel is polled between dispatches, and a dispatch's buffers stay
/// small.
const RAYS_A_DISPATCH: usize = 1 << 20;
/// The levels the shader's table holds (`levels` of `rays.wgsl`).
const LEVEL_TABLE: usize = 32;
/// The most levels a walk goes through: the shader's stack holds two nodes a level and the
/// root (`STACK` of `rays.wgsl`), for grids of up to 2^18 cells a side.
const MOST_LEVELS: usize = 17;
/// A node's box padded by this many cells: the CPU's pad of 1e-9 is below f32's rounding
/// of a position within a grid of 2^16 samples (1 / 256 of a cell there); a wider box only
/// hands a crossing to both nodes that share it.
const BOX_PAD: f32 = 1.0 / 64.0;

/// A tile's side for grids beyond one storage binding (`TILE` of `rays.wgsl`): 2048
/// is within every adapter's textures.
const TILE: usize = 2048;

/// The DEM's samples and the pyramid's maxima in the adapter's memory, each less the
/// highest sample.
pub struct GpuHeights {
    pub(super) gpu: Arc<Gpu>,
    heights: wgpu::Buffer,
    maxima: wgpu::Buffer,
    /// The grids too large for one storage binding, tile by tile (one unused layer where
    /// none is).
    tiles: wgpu::Texture,
    /// 0 where the heights are in `heights`, else 1 + the first layer of their tiles.
    heights_at: u32,
    /// Nodes across, down, the first of each level's maxima in `maxima` or its first
    /// layer, and whether it is tiled; level 1 first.
    levels: Vec<[u32; 4]>,
    pub(super) size: [usize; 2],
    /// The highest sample, which every height here is less (before the exaggeration).
    pub(super) highest: f64,
}

/// Grids to be cut into [`TILE`] x [`TILE`] layers, row by row, each padded with zeros:
/// counted as they are added, made one layer at a time as they are written, so that the
/// host never holds more than one layer beside the grids themselves.
#[derive(Default)]
struct Tiles<'a> {
    /// Each grid and its samples a row.
    grids: Vec<(&'a [f32], usize)>,
    layers: usize,
}

impl<'a> Tiles<'a> {
    /// Adds `grid` (`width` samples a row): its first layer.
    fn add(&mut self, grid: &'a [f32], width: usize) -> u32 {
        let first = self.layers as u32;
        let height = grid.len() / width.max(1);
        self.grids.push((grid, width));
        self.layers += width.div_ceil(TILE) * height.div_ceil(TILE);
        first
    }

    /// The texture array of the layers, each value through `value`, written one at a time.
    fn upload(self, gpu: &Gpu, value: impl Fn(&f32) -> f32) -> wgpu::Texture {
        let side = if self.layers == 0 { 1 } else { TILE as u32 };
        let texture = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("height tiles"),
            size: wgpu::Extent3d {
                width: side,
                height: side,
                depth_or_array_layers: self.layers.max(1) as u32,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::R32Float,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let mut layer = vec![0.0f32; TILE * TILE];
        let mut z = 0;
        for (grid, width) in self.grids {
            let height = grid.len() / width.max(1);
            for (ty, tx) in (0..height.div_ceil(TILE))
                .flat_map(|ty| (0..width.div_ceil(TILE)).map(move |tx| (ty, tx)))
            {
                layer.fill(0.0);
                let (x0, y0) = (tx * TILE, ty * TILE);
                let cols = (width - x0).min(TILE);
                for y in 0..(height - y0).min(TILE) {
                    let row = &grid[(y0 + y) * width + x0..][..cols];
                    for (out, sample) in layer[y * TILE..][..cols].iter_mut().zip(row) {
                        *out = value(sample);
                    }
                }
                gpu.queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &texture,
                        mip_level: 0,
                        origin: wgpu::Origin3d { x: 0, y: 0, z },
                        aspect: wgpu::TextureAspect::All,
                    },
                    bytemuck::cast_slice(&layer),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(side * 4),
                        rows_per_image: Some(side),
                    },
                    wgpu::Extent3d {
                        width: side,
                        height: side,
                        depth_or_array_layers: 1,
                    },
                );
                // Each layer sent on its own, so that the staging memory stays one layer's.
                gpu.queue.submit([]);
                z += 1;
            }
        }
        texture
    }
}

impl crate::stage::Bytes for GpuHeights {
    fn bytes(&self) -> usize {
        0 // in the adapter's memory, not the host's
    }
}

/// The uniform `Grid` of `rays.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct GridUniform {
    width: u32,
    height: u32,
    levels: u32,
    rays: u32,
    scale: f32,
    graze: f32,
    directions: u32,
    pad: f32,
    row: u32,
    heights_at: u32,
    from_eye: u32,
    unused: u32,
}

/// Which of `rays.wgsl`'s entry points a dispatch runs, and what only it reads.
pub(super) enum Rays<'a> {
    /// Toward the sun along `directions` (`[du, dv, rise, 0]` each), passing within
    /// `graze` metres of the surface clearing it: one `u32` out a ray.
    TowardSun {
        directions: &'a [[f32; 4]],
        graze: f32,
    },
    /// Toward the sun across its disc, by bisection in its vertical `plane` (`[du, dv,
    /// top, bisections]`): two `f32` out a ray, the horizon's slope and the rays traced.
    Across {
        plane: &'a [[f32; 4]; 1],
        graze: f32,
    },
    /// From the eye over cells `cell_size` metres a side, meeting coarser cells where
    /// `footprint` lets them stand in: one `Hit` of `rays.wgsl` out a ray.
    FromEye {
        footprint: Option<&'a Footprint>,
        cell_size: [f64; 2],
    },
}

/// The uniform `Footprint` of `rays.wgsl` (all zero: none).
#[repr(C)]
#[derive(Clone, Copy, Default, bytemuck::Pod, bytemuck::Zeroable)]
struct FootprintUniform {
    near: f32,
    per_depth: f32,
    max_error_px: f32,
    levels: u32,
    forward: [f32; 4],
    depth_from: [f32; LEVEL_TABLE],
}

impl FootprintUniform {
    /// `footprint` over a grid of `levels` levels of cells `cell_size` metres a side.
    fn of(footprint: &Footprint, levels: usize, [cell_u, cell_v]: [f64; 2]) -> FootprintUniform {
        let forward = footprint.forward;
        let mut depth_from = [0.0; LEVEL_TABLE];
        for (out, depth) in depth_from.iter_mut().zip(&footprint.depth_from) {
            // An infinite depth is never reached: f32's largest stands in for it.
            *out = depth.min(f32::MAX as f64) as f32;
        }
        FootprintUniform {
            near: footprint.near as f32,
            per_depth: footprint.per_depth as f32,
            max_error_px: footprint.max_error_px as f32,
            levels: levels.min(LEVEL_TABLE) as u32,
            // A ray's (du, dv, rise) is (x / cell_u, -y / cell_v, z) per metre along it.
            forward: [
                (forward.x * cell_u) as f32,
                (-forward.y * cell_v) as f32,
                forward.z as f32,
                0.0,
            ],
            depth_from,
        }
    }
}

/// The entry points' pipelines.
pub(super) fn ray_pipelines(device: &wgpu::Device) -> [wgpu::ComputePipeline; 3] {
    let shader = || wgpu::include_wgsl!("rays.wgsl");
    [
        super::compute_pipeline(device, shader(), "shadow rays", "trace"),
        super::compute_pipeline(device, shader(), "eye rays", "meet"),
        super::compute_pipeline(device, shader(), "rays across the disc", "across"),
    ]
}

impl GpuHeights {
    /// Copies `dem`'s heights and the maxima of `pyramid`, built from them, to the adapter.
    /// A grid that fits one storage binding goes in one, the pyramid's levels together
    /// while they fit; a larger one is cut into the layers of a texture array
    /// ([`TILE`] a side), within the adapter's layers. The pyramid must be the right way up
    /// (built for a positive exaggeration).
    pub fn upload(gpu: &Arc<Gpu>, dem: &Dem, pyramid: &MaxMipmap) -> Result<GpuHeights, GpuError> {
        let levels: Vec<([usize; 2], &[f32])> = pyramid.maxima().collect();
        let top = match levels.last() {
            Some(&(_, top)) if levels.len() <= MOST_LEVELS && pyramid.exaggeration() >= 0.0 => top,
            _ => {
                return Err(GpuError::Device {
                    adapter: gpu.adapter.name.clone(),
                    reason: "the pyramid is not one the shader reads (no cells, too many \
                             levels, or upside down)"
                        .into(),
                });
            }
        };
        let highest = top[0] as f64;
        // Less the highest sample, rounded once from f64.
        let relative = |z: &f32| (*z as f64 - highest) as f32;
        let binding = gpu.largest_binding() as usize / 4;
        let mut tiles = Tiles::default();
        let (heights, heights_at) = match dem.heights.len() <= binding {
            true => (dem.heights.iter().map(relative).collect(), 0),
            false => (vec![0.0], 1 + tiles.add(&dem.heights, dem.width)),
        };
        let mut table = Vec::with_capacity(levels.len());
        let mut maxima = Vec::new();
        for ([width, height], max) in &levels {
            let (offset, tiled) = match maxima.len() + max.len() <= binding {
                true => {
                    let offset = maxima.len() as u32;
                    maxima.extend(max.iter().map(relative));
                    (offset, 0)
                }
                false => (tiles.add(max, *width), 1),
            };
            table.push([*width as u32, *height as u32, offset, tiled]);
        }
        if maxima.is_empty() {
            maxima.push(0.0);
        }
        let most_layers = gpu.limits.max_texture_array_layers as usize;
        if tiles.layers > most_layers || TILE > gpu.limits.max_texture_dimension_2d as usize {
            let layer = (TILE * TILE * 4) as u64;
            return Err(GpuError::TooLarge {
                adapter: gpu.adapter.name.clone(),
                needed: tiles.layers as u64 * layer,
                allowed: most_layers as u64 * layer,
            });
        }
        let storage = |label, contents: &[f32]| {
            gpu.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: bytemuck::cast_slice(contents),
                    usage: wgpu::BufferUsages::STORAGE,
                })
        };
        let (heights, maxima, tiles) = gpu.checked(|| {
            (
                storage("heights", &heights),
                storage("pyramid maxima", &maxima),
                tiles.upload(gpu, relative),
            )
        })?;
        Ok(GpuHeights {
            gpu: gpu.clone(),
            heights,
            maxima,
            tiles,
            heights_at,
            levels: table,
            size: [dem.width, dem.height],
            highest,
        })
    }

    /// Bytes the heights and the pyramid hold in the adapter's memory.
    pub fn device_bytes(&self) -> u64 {
        let size = self.tiles.size();
        let tiles = size.width as u64 * size.height as u64 * size.depth_or_array_layers as u64;
        self.heights.size() + self.maxima.size() + 4 * tiles
    }

    /// How many rays of `bytes_a_ray` in and out one dispatch takes: no more than their
    /// buffers can bind.
    pub(super) fn rays_a_dispatch(&self, bytes_a_ray: usize) -> usize {
        let binding = self.gpu.largest_binding() as usize;
        RAYS_A_DISPATCH.min(binding / bytes_a_ray).max(1)
    }

    /// One dispatch of `rays` (at least one), each ray `input`'s next `T` in, the next
    /// `Out` out, over these heights at `exaggeration`: what the rays give, and the adapter's
    /// milliseconds where it times its passes.
    pub(super) fn dispatch<T: bytemuck::Pod, Out: bytemuck::Pod>(
        &self,
        rays: Rays,
        input: &[T],
        exaggeration: f64,
    ) -> Result<(Vec<Out>, Option<f64>), GpuError> {
        let gpu = &self.gpu;
        let count = input.len();
        let groups = (count as u32).div_ceil(WORKGROUP).max(1);
        let across = groups.min(gpu.limits.max_compute_workgroups_per_dimension);
        let down = groups.div_ceil(across);
        let mut directions = [[0.0f32; 4]; SUN_DISC_SAMPLES];
        let mut footprint_uniform = FootprintUniform::default();
        let (pipeline, in_binding, out_binding, graze, from_eye) = match rays {
            Rays::TowardSun {
                directions: toward,
                graze,
            } => {
                directions[..toward.len()].copy_from_slice(toward);
                (&gpu.rays[0], 5, 6, graze, 0)
            }
            Rays::Across { plane, graze } => {
                directions[0] = plane[0];
                (&gpu.rays[2], 5, 11, graze, 0)
            }
            Rays::FromEye {
                footprint,
                cell_size,
            } => {
                if let Some(footprint) = footprint {
                    footprint_uniform =
                        FootprintUniform::of(footprint, self.levels.len(), cell_size);
                }
                (&gpu.rays[1], 8, 9, 0.0, 1)
            }
        };
        let grid_uniform = GridUniform {
            width: self.size[0] as u32,
            height: self.size[1] as u32,
            levels: self.levels.len() as u32,
            rays: count as u32,
            scale: exaggeration as f32,
            graze,
            directions: match rays {
                Rays::TowardSun { directions, .. } => directions.len() as u32,
                Rays::Across { .. } => 1,
                Rays::FromEye { .. } => 0,
            },
            pad: BOX_PAD,
            row: across * WORKGROUP,
            heights_at: self.heights_at,
            from_eye,
            unused: 0,
        };
        let mut levels = [[0u32; 4]; LEVEL_TABLE];
        levels[..self.levels.len()].copy_from_slice(&self.levels);
        let out_bytes = (count * std::mem::size_of::<Out>()) as u64;
        let stopwatch = gpu.times_compute().then(|| Stopwatch::new(gpu));
        let out = gpu.checked(|| {
            let device = &gpu.device;
            let init = |label, contents: &[u8], usage| {
                device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents,
                    usage,
                })
            };
            let uniform = wgpu::BufferUsages::UNIFORM;
            let grid = init("ray grid", bytemuck::bytes_of(&grid_uniform), uniform);
            let levels = init("ray levels", bytemuck::cast_slice(&levels), uniform);
            let directions = init("ray directions", bytemuck::cast_slice(&directions), uniform);
            let footprint = init(
                "ray footprint",
                bytemuck::bytes_of(&footprint_uniform),
                uniform,
            );
            let input = init(
                "rays",
                bytemuck::cast_slice(input),
                wgpu::BufferUsages::STORAGE,
            );
            let out = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("rays out"),
                size: out_bytes,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let tiles = self.tiles.create_view(&wgpu::TextureViewDescriptor {
                dimension: Some(wgpu::TextureViewDimension::D2Array),
                ..Default::default()
            });
            fn buffer(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
                wgpu::BindGroupEntry {
                    binding,
                    resource: buffer.as_entire_binding(),
                }
            }
            let mut entries = vec![
                buffer(0, &grid),
                buffer(1, &levels),
                buffer(3, &self.heights),
                buffer(4, &self.maxima),
                buffer(in_binding, &input),
                buffer(out_binding, &out),
                buffer(10, &footprint),
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: wgpu::BindingResource::TextureView(&tiles),
                },
            ];
            if from_eye == 0 {
                entries.push(buffer(2, &directions));
            }
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("rays"),
                layout: &pipeline.get_bind_group_layout(0),
                entries: &entries,
            });
            gpu.submit_compute("rays", pipeline, &group, [across, down], stopwatch.as_ref());
            out
        })?;
        let bytes = gpu.read(&out, out_bytes)?;
        let ms = stopwatch.map(|s| s.read(gpu)).transpose()?;
        Ok((
            bytemuck::pod_collect_to_vec(&bytes[..out_bytes as usize]),
            ms,
        ))
    }
}
