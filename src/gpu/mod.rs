//! The GPU back end: the paper's two z-buffers drawn by a graphics adapter through wgpu.
//!
//! The eye pass and the light pass are what a GPU is built for: triangles drawn with their
//! ids into an integer target, the nearest kept by the depth test, and (from the light) a
//! compute pass setting the lit flag of every id that won a sample. [`Gpu`] is a headless
//! device (no window), [`GpuMesh`] the mesh in its memory, and [`GpuMesh::draw_ids`] and
//! [`GpuMesh::light_pass`] make the same products as the CPU's rasteriser
//! ([`ZBuffer`](crate::pipeline::raster::ZBuffer), [`LightPass`](crate::pipeline::light_pass::LightPass)),
//! so every later stage reads them unchanged and the two back ends can be compared pixel by
//! pixel. The exact method's rays walk the maximum mipmap over the DEM's samples in a
//! compute shader ([`GpuHeights`]): from the eye to the nearest face
//! ([`GpuHeights::eye_hits`]) and toward the sun ([`GpuHeights::sun_shares`]). Shading
//! ([`Gpu::shade`]) runs the CPU's formulas per pixel in a compute shader, on the
//! G-buffer, footprints' shares of the sun and colours the CPU made, reads the normals under
//! each footprint from the pyramid in the adapter's memory ([`GpuNormalTable`]), and sees
//! the terrain through the air.
//!
//! Only with the `gpu` feature; the core builds and renders without it.

mod eye_rays;
mod heights;
mod normal_table;
mod shading;
mod shadow_rays;
mod zbuffers;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

pub use eye_rays::EyeHits;
pub use heights::GpuHeights;
pub use normal_table::GpuNormalTable;
pub use shadow_rays::SunShares;
pub use zbuffers::{GpuMesh, PassError};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter was found ({0})")]
    NoAdapter(String),
    #[error("the GPU adapter {adapter} gave no device: {reason}")]
    NoDevice { adapter: String, reason: String },
    #[error("the mesh needs {needed} bytes in one GPU buffer, and {adapter} allows {allowed}")]
    TooLarge {
        adapter: String,
        needed: u64,
        allowed: u64,
    },
    #[error("the GPU ({adapter}) failed: {reason}")]
    Device { adapter: String, reason: String },
}

/// A headless wgpu device and the pipelines that draw the paper's z-buffers.
pub struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    adapter: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    ids: wgpu::RenderPipeline,
    flags: wgpu::ComputePipeline,
    /// The rays through the maximum mipmap: toward the sun, from the eye, across the
    /// sun's disc.
    rays: [wgpu::ComputePipeline; 3],
    /// The lighting model, a pixel an invocation.
    shading: wgpu::ComputePipeline,
    /// Whether the device times its passes (timestamp queries).
    timestamps: bool,
    /// The targets of the last tile drawn, for the next (one pass draws at a time).
    targets: std::sync::Mutex<Option<zbuffers::Targets>>,
    /// Unique within the process: a product made on one device is never taken for another's.
    instance: u64,
}

/// The depth target's format: f32, compared reversed (nearer is greater), as the CPU's
/// z-buffer keeps the greatest nearness.
const DEPTH: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The id target's format: the triangle's id plus one.
const IDS: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
/// The depth kept as a colour, the target read back.
const DEPTHS: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;

impl Gpu {
    /// The adapter wgpu prefers (a discrete GPU before an integrated one before a software
    /// rasteriser; `WGPU_BACKEND` and `WGPU_ADAPTER_NAME` choose another), without a window.
    pub fn open() -> Result<Arc<Gpu>, GpuError> {
        Gpu::open_within(None)
    }

    /// As [`Gpu::open`], with no buffer larger than `most_buffer_bytes` where it is given (a
    /// GPU shared with other work): a mesh that needs more is left to the CPU.
    pub fn open_within(most_buffer_bytes: Option<u64>) -> Result<Arc<Gpu>, GpuError> {
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        // A downlevel adapter (OpenGL's, where no Vulkan driver is installed) cannot render
        // into the f32 target the eye's depth is read back from, among others: it is
        // refused here, with its name, rather than failing in the first pass.
        if !adapter.get_downlevel_capabilities().is_webgpu_compliant() {
            return Err(GpuError::NoDevice {
                adapter: format!("{} ({})", info.name, info.backend),
                reason: "it lacks what WebGPU requires of an adapter (a Vulkan, Metal or \
                         DX12 driver has it)"
                    .to_owned(),
            });
        }
        // The adapter's own limits: a light buffer of 8192^2 samples and a mesh of 2^23
        // vertices need more than the defaults every adapter has.
        let mut limits = adapter.limits();
        if let Some(most) = most_buffer_bytes {
            limits.max_buffer_size = limits.max_buffer_size.min(most);
            limits.max_storage_buffer_binding_size =
                limits.max_storage_buffer_binding_size.min(most);
        }
        // The passes are timed where the adapter can.
        let timing = adapter.features() & wgpu::Features::TIMESTAMP_QUERY;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("demray"),
            required_features: timing,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::NoDevice {
            adapter: info.name.clone(),
            reason: e.to_string(),
        })?;
        // Errors are caught in scopes around each pass; one that escapes them is reported,
        // never a panic.
        device.on_uncaptured_error(Arc::new(|e| eprintln!("demray: GPU error: {e}")));
        let ids = zbuffers::id_pipeline(&device);
        let flags = zbuffers::flag_pipeline(&device);
        let rays = heights::ray_pipelines(&device);
        let shading = shading::shading_pipeline(&device);
        static NEXT: AtomicU64 = AtomicU64::new(1);
        Ok(Arc::new(Gpu {
            device,
            queue,
            adapter: info,
            limits,
            ids,
            flags,
            rays,
            shading,
            timestamps: !timing.is_empty(),
            targets: std::sync::Mutex::new(None),
            instance: NEXT.fetch_add(1, Relaxed),
        }))
    }

    /// The adapter's name and its graphics API, as the status bar and the bench name it.
    pub fn name(&self) -> String {
        let info = &self.adapter;
        format!("{} ({})", info.name, info.backend)
    }

    /// Whether the adapter is a rasteriser on the CPU (lavapipe, llvmpipe, WARP): it runs
    /// the GPU code correctly but no faster than the CPU back end.
    pub fn is_software(&self) -> bool {
        self.adapter.device_type == wgpu::DeviceType::Cpu
    }

    /// Whether the device times its own passes (timestamp queries): `Stats::gpu_ms`.
    pub fn times_passes(&self) -> bool {
        self.timestamps
    }

    /// Whether the device also times the rays' compute passes. Not on a software
    /// rasteriser: Mesa's lavapipe's times for them do not hold (the exact method's rays
    /// on the bundled tile took 0.9 ms by its clock against 1485 ms by the host's, where
    /// at 20000^2 they took 2519 against 2948), and a time shown would mislead.
    pub fn times_compute(&self) -> bool {
        self.timestamps && !self.is_software()
    }

    /// The most bytes one storage buffer may bind on this device.
    fn largest_binding(&self) -> u64 {
        let limits = &self.limits;
        limits
            .max_storage_buffer_binding_size
            .min(limits.max_buffer_size)
    }

    /// A storage buffer holding `contents`, made with the device's errors caught.
    fn storage_buffer(&self, label: &str, contents: &[f32]) -> Result<wgpu::Buffer, GpuError> {
        use wgpu::util::DeviceExt;
        self.checked(|| {
            self.device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some(label),
                    contents: bytemuck::cast_slice(contents),
                    usage: wgpu::BufferUsages::STORAGE,
                })
        })
    }

    /// Runs `work` with the device's validation and memory errors caught, naming the adapter.
    fn checked<T>(&self, work: impl FnOnce() -> T) -> Result<T, GpuError> {
        let memory = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let done = work();
        let failed = pollster::block_on(validation.pop()).or(pollster::block_on(memory.pop()));
        match failed {
            None => Ok(done),
            Some(e) => Err(self.failure(e)),
        }
    }

    /// Submits one dispatch of `pipeline` over `[across, down]` workgroups with `group`
    /// bound, timed by `stopwatch` where given.
    fn submit_compute(
        &self,
        label: &str,
        pipeline: &wgpu::ComputePipeline,
        group: &wgpu::BindGroup,
        [across, down]: [u32; 2],
        stopwatch: Option<&zbuffers::Stopwatch>,
    ) {
        let mut encoder = self.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some(label),
                timestamp_writes: stopwatch.map(|s| s.compute()),
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, group, &[]);
            pass.dispatch_workgroups(across, down, 1);
        }
        if let Some(stopwatch) = stopwatch {
            stopwatch.resolve(&mut encoder);
        }
        self.queue.submit([encoder.finish()]);
    }

    fn failure(&self, reason: impl std::fmt::Display) -> GpuError {
        GpuError::Device {
            adapter: self.adapter.name.clone(),
            reason: reason.to_string(),
        }
    }
}

/// The compute pipeline of `entry` in `shader`, its layout the shader's own.
fn compute_pipeline(
    device: &wgpu::Device,
    shader: wgpu::ShaderModuleDescriptor,
    label: &str,
    entry: &str,
) -> wgpu::ComputePipeline {
    let module = device.create_shader_module(shader);
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: None,
        module: &module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// A shared device, as a stage's settings hold it: compared by identity, and named in the
/// key by its adapter and instance, so that products of different devices never mix.
#[derive(Clone)]
pub struct GpuHandle(pub Arc<Gpu>);

impl std::fmt::Debug for GpuHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Gpu({} #{})", self.0.adapter.name, self.0.instance)
    }
}

impl PartialEq for GpuHandle {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}
