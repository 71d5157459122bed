//! The paper's z-buffers on the GPU: the mesh drawn with its triangle ids from the eye or the
//! light, read back into the CPU's [`ZBuffer`], and from the light the lit flags set by a
//! compute pass.
//!
//! A view is drawn in tiles of at most [`MAX_TILE`] samples a side (and the adapter's
//! largest texture), each a [`View::window`] of it: the same samples as one large target,
//! within every adapter's limits.

use std::sync::Arc;

use glam::{DVec3, DVec4};
use rayon::prelude::*;
use wgpu::util::DeviceExt;

use super::{DEPTH, DEPTHS, Gpu, GpuError, IDS};
use crate::pipeline::camera::{Projection, View};
use crate::pipeline::light_pass::LightPass;
use crate::pipeline::mesh::Mesh;
use crate::pipeline::raster::ZBuffer;
use crate::support::cancel::{Cancel, Cancelled};

/// The largest side of a tile drawn at once: a 4096^2 tile's ids and depths are 128 MiB.
const MAX_TILE: u32 = 4096;
/// The compute pass's workgroup side (`flags.wgsl`).
const WORKGROUP: u32 = 16;

impl crate::stage::Bytes for GpuMesh {
    fn bytes(&self) -> usize {
        0 // in the adapter's memory, not the host's
    }
}

/// The mesh's vertices in the adapter's memory.
pub struct GpuMesh {
    gpu: Arc<Gpu>,
    positions: wgpu::Buffer,
    cols: u32,
    triangles: u32,
}

/// A tile's ids (plus one) and depths read back, in rows of [`padded_row`] bytes, and the
/// factor from a depth to the CPU's nearness.
struct TileRead {
    ids: Vec<u32>,
    depths: Vec<f32>,
    depth_scale: f64,
}

/// The targets tiles are drawn into and read back through: kept by the device and grown to
/// the largest tile asked for, so that a frame does not make them again.
pub(super) struct Targets {
    extent: [u32; 2],
    ids: wgpu::Texture,
    /// The depth test's own target, and the depths kept as a colour for reading back.
    depth: wgpu::Texture,
    depths: wgpu::Texture,
    ids_out: wgpu::Buffer,
    depth_out: wgpu::Buffer,
}

impl Targets {
    fn new(device: &wgpu::Device, [width, height]: [u32; 2]) -> Targets {
        let target = |label, format, usage: wgpu::TextureUsages| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width,
                    height,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | usage,
                view_formats: &[],
            })
        };
        let read = wgpu::TextureUsages::COPY_SRC;
        let readback = |label| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: padded_row(width) as u64 * height as u64,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        };
        Targets {
            extent: [width, height],
            ids: target("ids", IDS, read | wgpu::TextureUsages::TEXTURE_BINDING),
            depth: target("depth", DEPTH, wgpu::TextureUsages::empty()),
            depths: target("depths", DEPTHS, read),
            ids_out: readback("ids read back"),
            depth_out: readback("depth read back"),
        }
    }
}

/// A tile drawn: what was read back of it, and the adapter's own time drawing it.
struct Tile {
    read: Option<TileRead>,
    gpu_ms: Option<f64>,
}

/// The adapter's clock at the start and end of a tile's render pass and of its compute pass
/// (where the adapter has timestamp queries): the GPU's own time, apart from the waits and
/// copies the host's clock also counts.
pub(super) struct Stopwatch {
    queries: wgpu::QuerySet,
    resolved: wgpu::Buffer,
}

impl Stopwatch {
    const QUERIES: u32 = 4;

    pub(super) fn new(gpu: &Gpu) -> Stopwatch {
        Stopwatch {
            queries: gpu.device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("pass times"),
                ty: wgpu::QueryType::Timestamp,
                count: Self::QUERIES,
            }),
            resolved: gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("pass times resolved"),
                size: 8 * Self::QUERIES as u64,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            }),
        }
    }

    fn render(&self) -> wgpu::RenderPassTimestampWrites<'_> {
        wgpu::RenderPassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: Some(1),
        }
    }

    pub(super) fn compute(&self) -> wgpu::ComputePassTimestampWrites<'_> {
        wgpu::ComputePassTimestampWrites {
            query_set: &self.queries,
            beginning_of_pass_write_index: Some(2),
            end_of_pass_write_index: Some(3),
        }
    }

    pub(super) fn resolve(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.resolve_query_set(&self.queries, 0..Self::QUERIES, &self.resolved, 0);
    }

    /// Milliseconds inside the passes that ran (a pass not run leaves its pair at zero).
    pub(super) fn read(&self, gpu: &Gpu) -> Result<f64, GpuError> {
        let bytes = gpu.read(&self.resolved, 8 * Self::QUERIES as u64)?;
        let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&bytes);
        let inside: u64 = ticks
            .chunks_exact(2)
            .map(|pair| pair[1].saturating_sub(pair[0]))
            .sum();
        Ok(inside as f64 * gpu.queue.get_timestamp_period() as f64 / 1e6)
    }
}

/// What drawing a tile failed of.
enum TileError {
    Cancelled,
    Gpu(GpuError),
}

impl From<GpuError> for TileError {
    fn from(e: GpuError) -> Self {
        TileError::Gpu(e)
    }
}

/// A GPU pass's failure: cancelled between tiles, or the device's error.
#[derive(Debug)]
pub enum PassError {
    Cancelled,
    Gpu(GpuError),
}

impl From<TileError> for PassError {
    fn from(e: TileError) -> Self {
        match e {
            TileError::Cancelled => PassError::Cancelled,
            TileError::Gpu(e) => PassError::Gpu(e),
        }
    }
}

impl From<Cancelled> for TileError {
    fn from(_: Cancelled) -> Self {
        TileError::Cancelled
    }
}

pub(super) fn id_pipeline(device: &wgpu::Device) -> wgpu::RenderPipeline {
    let module = device.create_shader_module(wgpu::include_wgsl!("ids.wgsl"));
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("triangle ids"),
        layout: None,
        vertex: wgpu::VertexState {
            module: &module,
            entry_point: Some("corner"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            // Counter-clockwise seen from above, as the mesh's triangles are: the faces seen
            // from below are skipped, as the CPU's rasteriser skips them.
            front_face: wgpu::FrontFace::Ccw,
            cull_mode: Some(wgpu::Face::Back),
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Greater),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: &module,
            entry_point: Some("id"),
            compilation_options: Default::default(),
            targets: &[Some(IDS.into()), Some(DEPTHS.into())],
        }),
        multiview_mask: None,
        cache: None,
    })
}

pub(super) fn flag_pipeline(device: &wgpu::Device) -> wgpu::ComputePipeline {
    super::compute_pipeline(
        device,
        wgpu::include_wgsl!("flags.wgsl"),
        "lit flags",
        "flag",
    )
}

/// The uniform `Camera` of `ids.wgsl` for `view`, and the factor from a stored depth to the
/// CPU's nearness. Clip space is the CPU's (`View::clip`) scaled to the GPU's: x and y to
/// -1..1 with y up, and the nearness d / w to a depth in 0..1 (near / Ze from the eye, half
/// the nearness from a light).
fn camera(view: &View, cols: u32) -> (Vec<u8>, f64) {
    let depth_scale = match view.projection {
        Projection::Perspective { near, .. } => near,
        Projection::Orthographic { .. } => 0.5,
    };
    let [half_w, half_h] = [view.width as f64 / 2.0, view.height as f64 / 2.0];
    let at = |q: DVec3| {
        let c = view.clip(view.frame.to_eye(q));
        DVec4::new(c.x / half_w, -c.y / half_h, depth_scale * c.d, c.w)
    };
    // The shader subtracts the origin rounded to f32; the map takes the rounding back.
    let origin = view.origin.as_vec3();
    let shift = origin.as_dvec3() - view.origin;
    let constant = at(shift);
    let columns = [
        at(shift + DVec3::X) - constant,
        at(shift + DVec3::Y) - constant,
        at(shift + DVec3::Z) - constant,
        constant,
    ];
    let mut bytes = Vec::with_capacity(96);
    for value in columns.iter().flat_map(|c| c.to_array()) {
        bytes.extend_from_slice(&(value as f32).to_le_bytes());
    }
    for value in [origin.x, origin.y, origin.z, 0.0] {
        bytes.extend_from_slice(&value.to_le_bytes());
    }
    for value in [cols, 0, 0, 0] {
        bytes.extend_from_slice(&value.to_le_bytes());
    }
    (bytes, depth_scale)
}

/// The tiles of a `width` x `height` view: [x0, y0, width, height] each.
fn tiles(width: u32, height: u32, most: u32) -> Vec<[u32; 4]> {
    let mut tiles = Vec::new();
    for y0 in (0..height).step_by(most as usize) {
        for x0 in (0..width).step_by(most as usize) {
            tiles.push([x0, y0, most.min(width - x0), most.min(height - y0)]);
        }
    }
    tiles
}

/// Bytes a row of a copy from a texture takes in a buffer: a multiple of 256.
fn padded_row(width: u32) -> u32 {
    (width * 4).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
}

impl GpuMesh {
    /// Copies `mesh`'s vertices to the adapter, after checking that they fit one buffer.
    pub fn upload(gpu: &Arc<Gpu>, mesh: &Mesh) -> Result<GpuMesh, GpuError> {
        let bytes = mesh.positions.len() as u64 * 12;
        let allowed = gpu.largest_binding();
        let triangle_corners = mesh.triangle_count() as u64 * 3;
        if bytes > allowed || triangle_corners > u32::MAX as u64 {
            return Err(GpuError::TooLarge {
                adapter: gpu.adapter.name.clone(),
                needed: bytes,
                allowed,
            });
        }
        let flat: Vec<f32> = mesh.positions.iter().flat_map(|p| p.to_array()).collect();
        let positions = gpu.storage_buffer("mesh positions", &flat)?;
        Ok(GpuMesh {
            gpu: gpu.clone(),
            positions,
            cols: mesh.cols as u32,
            triangles: mesh.triangle_count() as u32,
        })
    }

    /// Bytes this mesh holds in the adapter's memory.
    pub fn device_bytes(&self) -> u64 {
        self.positions.size()
    }

    /// The nearest triangle at each pixel of `view`, back faces skipped: the CPU
    /// rasteriser's [`ZBuffer`] with every triangle drawn at the mesh's own precision, and
    /// the adapter's own milliseconds where it has timestamp queries.
    pub fn draw_ids(
        &self,
        view: &View,
        reuse: Option<ZBuffer>,
        cancel: &Cancel,
    ) -> Result<(ZBuffer, Option<f64>), PassError> {
        let buffer = ZBuffer::reused(reuse, view.width, view.height);
        let gpu_ms = self.draw_view(view, Some(&buffer), None, cancel)?;
        Ok((buffer, gpu_ms))
    }

    /// The paper's light pass: the mesh z-buffered in each of `views` and every triangle
    /// that wins a sample flagged lit, by a compute pass over the ids drawn. The buffers
    /// are read back only with `depths` (for the shadow map and the hybrid): the paper's
    /// method reads the flags alone, and its buffers are left empty.
    pub fn light_pass(
        &self,
        views: Vec<View>,
        reuse: Option<LightPass>,
        depths: bool,
        cancel: &Cancel,
    ) -> Result<LightPass, PassError> {
        let gpu = &self.gpu;
        let flag_bytes = (self.triangles.max(1) as u64) * 4;
        let flags = gpu
            .checked(|| {
                gpu.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("lit flags"),
                    size: flag_bytes,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                    // wgpu zeroes a new buffer: no triangle is lit before a sample is drawn.
                    mapped_at_creation: false,
                })
            })
            .map_err(PassError::Gpu)?;
        let mut gpu_ms = None;
        let mut timed = |ms: Option<f64>| {
            if let Some(ms) = ms {
                *gpu_ms.get_or_insert(0.0) += ms;
            }
        };
        let buffers = match depths {
            true => LightPass::draw_buffers(&views, reuse, |view, buffer| {
                timed(self.draw_view(view, Some(buffer), Some(&flags), cancel)?);
                Ok::<_, TileError>(())
            })?,
            false => {
                for view in &views {
                    timed(self.draw_view(view, None, Some(&flags), cancel)?);
                }
                Vec::new()
            }
        };
        let words = gpu.read(&flags, flag_bytes).map_err(PassError::Gpu)?;
        let lit = words
            .chunks_exact(4)
            .take(self.triangles as usize)
            .map(|w| w != [0; 4])
            .collect();
        Ok(LightPass::of(views, buffers, lit, gpu_ms))
    }

    /// Draws `view` tile by tile, read back into `buffer` where there is one (and flags the
    /// winners in `flags`); the adapter's own milliseconds, where it has timestamp queries.
    fn draw_view(
        &self,
        view: &View,
        buffer: Option<&ZBuffer>,
        flags: Option<&wgpu::Buffer>,
        cancel: &Cancel,
    ) -> Result<Option<f64>, TileError> {
        let most = MAX_TILE.min(self.gpu.limits.max_texture_dimension_2d);
        let mut gpu_ms = None;
        for [x0, y0, width, height] in tiles(view.width, view.height, most) {
            cancel.check()?;
            let tile = view.window(x0, y0, width, height);
            let drawn = self.draw_tile(&tile, flags, buffer.is_some())?;
            if let Some(ms) = drawn.gpu_ms {
                *gpu_ms.get_or_insert(0.0) += ms;
            }
            let (Some(buffer), Some(read)) = (buffer, drawn.read) else {
                continue;
            };
            let TileRead {
                ids,
                depths,
                depth_scale,
            } = read;
            let full_width = view.width as usize;
            let row_words = padded_row(width) as usize / 4;
            (0..height as usize).into_par_iter().for_each(|y| {
                let row = y * row_words;
                for x in 0..width as usize {
                    let id = ids[row + x];
                    if id != 0 {
                        let nearness = depths[row + x] as f64 / depth_scale;
                        let index = (y0 as usize + y) * full_width + x0 as usize + x;
                        buffer.offer(index, nearness as f32, id - 1);
                    }
                }
            });
        }
        Ok(gpu_ms)
    }

    /// One tile drawn (its winners flagged in `flags`), and with `read_back` its ids and
    /// depths.
    fn draw_tile(
        &self,
        tile: &View,
        flags: Option<&wgpu::Buffer>,
        read_back: bool,
    ) -> Result<Tile, GpuError> {
        let gpu = &self.gpu;
        let device = &gpu.device;
        let (uniform, depth_scale) = camera(tile, self.cols);
        let size = wgpu::Extent3d {
            width: tile.width,
            height: tile.height,
            depth_or_array_layers: 1,
        };
        let row_bytes = padded_row(tile.width);
        let read_bytes = row_bytes as u64 * tile.height as u64;
        let mut kept = gpu
            .targets
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let needed = match kept.as_ref() {
            Some(t) => [t.extent[0].max(tile.width), t.extent[1].max(tile.height)],
            None => [tile.width, tile.height],
        };
        if kept.as_ref().is_none_or(|t| t.extent != needed) {
            *kept = None; // the old targets freed before the larger are made
            *kept = Some(gpu.checked(|| Targets::new(device, needed))?);
        }
        let Some(targets) = kept.as_ref() else {
            unreachable!("the targets are made above")
        };
        let (ids, depth, depths) = (&targets.ids, &targets.depth, &targets.depths);
        let submitted = gpu.checked(|| {
            let stopwatch = gpu.timestamps.then(|| Stopwatch::new(gpu));
            let camera = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("camera"),
                contents: &uniform,
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let draw_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("mesh and camera"),
                layout: &gpu.ids.get_bind_group_layout(0),
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: camera.as_entire_binding(),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: self.positions.as_entire_binding(),
                    },
                ],
            });
            let ids_view = ids.create_view(&Default::default());
            let depth_view = depth.create_view(&Default::default());
            let depths_view = depths.create_view(&Default::default());
            let cleared = |view| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                        store: wgpu::StoreOp::Store,
                    },
                })
            };
            let mut encoder = device.create_command_encoder(&Default::default());
            {
                let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("z-buffer"),
                    color_attachments: &[cleared(&ids_view), cleared(&depths_view)],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &depth_view,
                        depth_ops: Some(wgpu::Operations {
                            load: wgpu::LoadOp::Clear(0.0),
                            store: wgpu::StoreOp::Store,
                        }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: stopwatch.as_ref().map(Stopwatch::render),
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                // The tile's corner of targets that may be larger.
                let [w, h] = [tile.width as f32, tile.height as f32];
                pass.set_viewport(0.0, 0.0, w, h, 0.0, 1.0);
                pass.set_pipeline(&gpu.ids);
                pass.set_bind_group(0, &draw_group, &[]);
                pass.draw(0..3 * self.triangles, 0..1);
            }
            if let Some(flags) = flags {
                let flag_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("ids and flags"),
                    layout: &gpu.flags.get_bind_group_layout(0),
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: wgpu::BindingResource::TextureView(&ids_view),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: flags.as_entire_binding(),
                        },
                    ],
                });
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("lit flags"),
                    timestamp_writes: stopwatch.as_ref().map(Stopwatch::compute),
                });
                pass.set_pipeline(&gpu.flags);
                pass.set_bind_group(0, &flag_group, &[]);
                pass.dispatch_workgroups(
                    tile.width.div_ceil(WORKGROUP),
                    tile.height.div_ceil(WORKGROUP),
                    1,
                );
            }
            if let Some(stopwatch) = &stopwatch {
                stopwatch.resolve(&mut encoder);
            }
            if !read_back {
                gpu.queue.submit([encoder.finish()]);
                return (None, stopwatch);
            }
            for (texture, out) in [(ids, &targets.ids_out), (depths, &targets.depth_out)] {
                encoder.copy_texture_to_buffer(
                    wgpu::TexelCopyTextureInfo {
                        texture,
                        mip_level: 0,
                        origin: wgpu::Origin3d::ZERO,
                        aspect: wgpu::TextureAspect::All,
                    },
                    wgpu::TexelCopyBufferInfo {
                        buffer: out,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(row_bytes),
                            rows_per_image: Some(tile.height),
                        },
                    },
                    size,
                );
            }
            gpu.queue.submit([encoder.finish()]);
            (Some(()), stopwatch)
        })?;
        let (read_back, stopwatch) = submitted;
        let gpu_ms = stopwatch.map(|s| s.read(gpu)).transpose()?;
        if read_back.is_none() {
            return Ok(Tile { read: None, gpu_ms });
        }
        let ids = gpu.mapped(&targets.ids_out, read_bytes)?;
        let depths = gpu.mapped(&targets.depth_out, read_bytes)?;
        let read = TileRead {
            ids: bytemuck::pod_collect_to_vec(&ids),
            depths: bytemuck::pod_collect_to_vec(&depths),
            depth_scale,
        };
        Ok(Tile {
            read: Some(read),
            gpu_ms,
        })
    }
}

impl Gpu {
    /// The first `bytes` of `buffer` (a storage buffer), copied back to the host.
    pub(super) fn read(&self, buffer: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>, GpuError> {
        let out = self.checked(|| {
            let out = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("read back"),
                size: bytes,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            });
            let mut encoder = self.device.create_command_encoder(&Default::default());
            encoder.copy_buffer_to_buffer(buffer, 0, &out, 0, bytes);
            self.queue.submit([encoder.finish()]);
            out
        })?;
        self.mapped(&out, bytes)
    }

    /// Waits for the work that writes `buffer` (a readable buffer) and copies its first
    /// `bytes` out.
    fn mapped(&self, buffer: &wgpu::Buffer, bytes: u64) -> Result<Vec<u8>, GpuError> {
        let slice = buffer.slice(..bytes);
        let (sender, receiver) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |done| {
            let _ = sender.send(done);
        });
        self.device
            .poll(wgpu::PollType::Wait {
                submission_index: None,
                timeout: None,
            })
            .map_err(|e| self.failure(e))?;
        match receiver.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(self.failure(e)),
            Err(e) => return Err(self.failure(e)),
        }
        let data = slice
            .get_mapped_range()
            .map_err(|e| self.failure(e))?
            .to_vec();
        buffer.unmap();
        Ok(data)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiles_cover_a_view_once() {
        let tiles = tiles(10_000, 5_000, 4096);
        assert_eq!(tiles.len(), 6);
        let area: u64 = tiles.iter().map(|t| t[2] as u64 * t[3] as u64).sum();
        assert_eq!(area, 10_000 * 5_000);
        assert_eq!(tiles[5], [8192, 4096, 1808, 904]);
    }
}
