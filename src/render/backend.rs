//! Which back end draws the paper's z-buffers and traces the exact method's rays: the CPU,
//! or the GPU (with the `gpu` feature). Both make the same products, so every other stage
//! is shared, and the CPU stays the reference the GPU is compared with.
//!
//! Without the `gpu` feature the GPU's types are uninhabited: the render code names them
//! without a `cfg`, and their arms compile away.

use crate::accel::max_mipmap::MaxMipmap;
use crate::accel::mean_normals::MeanNormals;
#[cfg(not(feature = "gpu"))]
use crate::accel::sample_grid::Meeting;
use crate::accel::sample_grid::SampleGrid;
use crate::accel::sun_sweep::SunSweep;
use crate::dem::Dem;
#[cfg(not(feature = "gpu"))]
use crate::pipeline::camera::Ray;
use crate::pipeline::camera::View;
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::light_pass::LightPass;
use crate::pipeline::mesh::Mesh;
use crate::pipeline::raster::ZBuffer;
#[cfg(feature = "gpu")]
use crate::pipeline::shadow::ShadowMask;
use crate::stage::{Product, Run};
#[cfg(feature = "gpu")]
use crate::stage::{Settings, Stage};
use crate::support::cancel::Cancel;

use super::RenderError;
use super::keys::{EyeRays, SunRaySettings};

#[cfg(feature = "gpu")]
pub use crate::gpu::{Gpu, GpuError, GpuHandle};

#[cfg(feature = "gpu")]
pub(super) use crate::gpu::{EyeHits, GpuHeights, GpuMesh, GpuNormalTable, SunShares};

/// The mesh in a GPU's memory (none without the `gpu` feature).
#[cfg(not(feature = "gpu"))]
pub(super) enum GpuMesh {}

#[cfg(not(feature = "gpu"))]
impl crate::stage::Bytes for GpuMesh {
    fn bytes(&self) -> usize {
        match *self {}
    }
}

/// The exact method's shares of the sun traced by the GPU (none without the `gpu` feature).
#[cfg(not(feature = "gpu"))]
pub(super) enum SunShares {}

#[cfg(not(feature = "gpu"))]
impl SunShares {
    pub(super) fn shares(&self) -> &[f32] {
        match *self {}
    }

    pub(super) fn rays(&self) -> &[u8] {
        match *self {}
    }

    pub(super) fn gpu_ms(&self) -> Option<f64> {
        match *self {}
    }
}

#[cfg(not(feature = "gpu"))]
impl crate::stage::Bytes for SunShares {
    fn bytes(&self) -> usize {
        match *self {}
    }
}

/// The DEM's heights in a GPU's memory (none without the `gpu` feature).
#[cfg(not(feature = "gpu"))]
pub(super) enum GpuHeights {}

#[cfg(not(feature = "gpu"))]
impl crate::stage::Bytes for GpuHeights {
    fn bytes(&self) -> usize {
        match *self {}
    }
}

/// The normals' pyramid in a GPU's memory (none without the `gpu` feature).
#[cfg(not(feature = "gpu"))]
pub(super) enum GpuNormalTable {}

#[cfg(not(feature = "gpu"))]
impl crate::stage::Bytes for GpuNormalTable {
    fn bytes(&self) -> usize {
        match *self {}
    }
}

/// The exact method's rays from the eye traced by the GPU (none without the `gpu` feature).
#[cfg(not(feature = "gpu"))]
pub(super) enum EyeHits {}

#[cfg(not(feature = "gpu"))]
impl EyeHits {
    pub(super) fn gpu_ms(&self) -> Option<f64> {
        match *self {}
    }

    pub(super) fn meeting(&self, _: usize, _: &Ray, _: &SampleGrid) -> Option<Meeting> {
        match *self {}
    }
}

#[cfg(not(feature = "gpu"))]
impl crate::stage::Bytes for EyeHits {
    fn bytes(&self) -> usize {
        match *self {}
    }
}

/// What draws the eye's and the light's z-buffers.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Backend {
    /// The scan-line rasteriser on the CPU's threads (with the level of detail).
    #[default]
    Cpu,
    /// The GPU, every triangle at the mesh's precision.
    #[cfg(feature = "gpu")]
    Gpu(GpuHandle),
}

/// The back end a user asks for.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BackendChoice {
    /// The GPU where the adapter is a real GPU, the CPU where it is a software rasteriser
    /// or there is none.
    #[default]
    Auto,
    Gpu,
    Cpu,
}

impl BackendChoice {
    pub const ALL: [BackendChoice; 3] =
        [BackendChoice::Auto, BackendChoice::Gpu, BackendChoice::Cpu];

    pub fn name(self) -> &'static str {
        match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Gpu => "gpu",
            BackendChoice::Cpu => "cpu",
        }
    }

    /// The back end chosen, and why it is not the one asked for where it is not: `gpu`
    /// without an adapter, or `auto` on a software rasteriser, is the CPU.
    pub fn open(self) -> (Backend, Option<String>) {
        match self {
            BackendChoice::Cpu => (Backend::Cpu, None),
            #[cfg(feature = "gpu")]
            // A driver that panics while opening leaves the CPU to draw, as one that refuses.
            BackendChoice::Auto | BackendChoice::Gpu => match std::panic::catch_unwind(Gpu::open)
                .unwrap_or_else(|_| Err(GpuError::NoAdapter("the driver failed".into())))
            {
                Ok(gpu) if self == BackendChoice::Auto && gpu.is_software() => (
                    Backend::Cpu,
                    Some(format!("{} is a software rasteriser", gpu.name())),
                ),
                Ok(gpu) => (Backend::Gpu(GpuHandle(gpu)), None),
                Err(e) => (Backend::Cpu, Some(e.to_string())),
            },
            #[cfg(not(feature = "gpu"))]
            BackendChoice::Auto | BackendChoice::Gpu => (
                Backend::Cpu,
                Some("this build has no GPU back end (the `gpu` feature)".into()),
            ),
        }
    }
}

impl Backend {
    /// The back end's name in the statistics, the status bar and the bench.
    pub fn name(&self) -> String {
        match self {
            Backend::Cpu => "CPU".into(),
            #[cfg(feature = "gpu")]
            Backend::Gpu(gpu) => format!("GPU: {}", gpu.0.name()),
        }
    }
}

#[cfg(feature = "gpu")]
impl Settings for GpuHandle {}

/// The mesh copied to the GPU, where the back end is one.
#[cfg_attr(not(feature = "gpu"), expect(unused_variables))]
pub(super) fn gpu_mesh(
    run: &mut Run,
    backend: &Backend,
    mesh: &Product<Mesh>,
) -> Result<Option<Product<GpuMesh>>, RenderError> {
    match backend {
        Backend::Cpu => Ok(None),
        #[cfg(feature = "gpu")]
        Backend::Gpu(gpu) => {
            let uploaded = run.run(Stage::GpuMesh, mesh, gpu.clone(), |mesh, gpu, _, _| {
                GpuMesh::upload(&gpu.0, mesh).map_err(RenderError::Gpu)
            })?;
            Ok(Some(uploaded))
        }
    }
}

/// The eye's z-buffer drawn by the GPU, and the GPU's own milliseconds where it can tell.
#[cfg_attr(not(feature = "gpu"), expect(unused_variables))]
pub(super) fn draw_ids(
    mesh: &GpuMesh,
    view: &View,
    reuse: Option<ZBuffer>,
    cancel: &Cancel,
) -> Result<(ZBuffer, Option<f64>), RenderError> {
    #[cfg(feature = "gpu")]
    return mesh
        .draw_ids(view, reuse, cancel)
        .map_err(RenderError::from);
    #[cfg(not(feature = "gpu"))]
    match *mesh {}
}

/// The paper's light pass drawn by the GPU; its buffers are read back only with `depths`.
#[cfg_attr(not(feature = "gpu"), expect(unused_variables))]
pub(super) fn light_pass(
    mesh: &GpuMesh,
    views: Vec<View>,
    reuse: Option<LightPass>,
    depths: bool,
    cancel: &Cancel,
) -> Result<LightPass, RenderError> {
    #[cfg(feature = "gpu")]
    return mesh
        .light_pass(views, reuse, depths, cancel)
        .map_err(RenderError::from);
    #[cfg(not(feature = "gpu"))]
    match *mesh {}
}

#[cfg(feature = "gpu")]
impl From<crate::gpu::PassError> for RenderError {
    fn from(e: crate::gpu::PassError) -> Self {
        match e {
            crate::gpu::PassError::Cancelled => RenderError::Cancelled,
            crate::gpu::PassError::Gpu(e) => RenderError::Gpu(e),
        }
    }
}

/// The DEM's heights and the pyramid in the GPU's memory, copied once per DEM, which the
/// exact method's rays walk there; none on the CPU, and for a negative exaggeration, whose
/// pyramid is upside down (the CPU traces it).
#[cfg_attr(not(feature = "gpu"), expect(unused_variables))]
fn gpu_heights(
    run: &mut Run,
    backend: &Backend,
    samples: (&Product<Dem>, &Product<MaxMipmap>),
    exaggeration: f64,
) -> Result<Option<Product<GpuHeights>>, RenderError> {
    match backend {
        Backend::Cpu => Ok(None),
        #[cfg(feature = "gpu")]
        Backend::Gpu(_) if exaggeration < 0.0 => Ok(None),
        #[cfg(feature = "gpu")]
        Backend::Gpu(gpu) => {
            let heights = run.run(
                Stage::GpuHeights,
                samples,
                gpu.clone(),
                |(dem, pyramid), gpu, _, _| {
                    GpuHeights::upload(&gpu.0, dem, pyramid).map_err(RenderError::Gpu)
                },
            )?;
            Ok(Some(heights))
        }
    }
}

/// The normals' pyramid in the GPU's memory, copied once per pyramid, which shading reads
/// each pixel's footprint from there; none on the CPU, and where the pyramid is larger than
/// the adapter binds (the CPU reads the footprints then).
#[cfg_attr(not(feature = "gpu"), expect(unused_variables))]
pub(super) fn gpu_normal_table(
    run: &mut Run,
    backend: &Backend,
    table: &Product<MeanNormals>,
) -> Result<Option<Product<GpuNormalTable>>, RenderError> {
    match backend {
        Backend::Cpu => Ok(None),
        #[cfg(feature = "gpu")]
        Backend::Gpu(gpu) => {
            let copied = run.run(
                Stage::GpuNormalTable,
                table,
                gpu.clone(),
                |table, gpu, _, _| GpuNormalTable::upload(&gpu.0, table),
            );
            match copied {
                Ok(copied) => Ok(Some(copied)),
                Err(GpuError::TooLarge { .. }) => Ok(None),
                Err(e) => Err(RenderError::Gpu(e)),
            }
        }
    }
}

/// The rays from the eye against the samples, traced by the GPU where the back end is one
/// (see [`gpu_heights`]): what each pixel's ray meets first.
pub(super) fn gpu_eye_hits(
    run: &mut Run,
    backend: &Backend,
    samples: (&Product<Dem>, &Product<MaxMipmap>),
    rays: EyeRays,
) -> Result<Option<Product<EyeHits>>, RenderError> {
    let Some(heights) = gpu_heights(run, backend, samples, rays.exaggeration)? else {
        return Ok(None);
    };
    #[cfg(feature = "gpu")]
    return run
        .run(
            Stage::GpuEyeRays,
            (&heights, samples.0, samples.1),
            rays,
            |(heights, dem, pyramid), s, _, cancel| {
                let grid = SampleGrid::with_pyramid(dem, pyramid, s.exaggeration);
                heights
                    .eye_hits(&s.view, &grid, s.footprint.as_ref(), cancel)
                    .map_err(RenderError::from)
            },
        )
        .map(Some);
    #[cfg(not(feature = "gpu"))]
    match *heights {}
}

/// Shadow rays under a sun, traced by the GPU where the back end is one (see
/// [`gpu_heights`]): without `swept`, the exact method's, each pixel's share of the sun;
/// with the default method's sweep over a mesh coarser than the samples, its rays where the
/// sweep is unsure, those pixels' shares (NaN elsewhere).
#[cfg_attr(not(feature = "gpu"), expect(unused_variables))]
pub(super) fn gpu_sun_shares(
    run: &mut Run,
    backend: &Backend,
    samples: (&Product<Dem>, &Product<MaxMipmap>),
    gbuffer: &Product<GBuffer>,
    swept: Option<(&Product<Mesh>, &Product<SunSweep>)>,
    rays: SunRaySettings,
) -> Result<Option<Product<SunShares>>, RenderError> {
    let Some(heights) = gpu_heights(run, backend, samples, rays.exaggeration)? else {
        return Ok(None);
    };
    #[cfg(feature = "gpu")]
    return run
        .run(
            Stage::GpuShadowRays,
            (gbuffer, &heights, samples, swept),
            rays,
            |(gbuffer, heights, (dem, pyramid), swept), s, _, cancel| {
                let grid = SampleGrid::with_pyramid(dem, pyramid, s.exaggeration);
                let traced = match swept {
                    None => heights.sun_shares(gbuffer, &grid, s.sun, s.disc, cancel),
                    Some((mesh, horizon)) => {
                        let unsure =
                            ShadowMask::unsure_over_samples(gbuffer, mesh, s.sun, s.disc, horizon);
                        heights.unsure_shares(gbuffer.texels.len(), &grid, &unsure, cancel)
                    }
                };
                traced.map_err(RenderError::from)
            },
        )
        .map(Some);
    #[cfg(not(feature = "gpu"))]
    match *heights {}
}
