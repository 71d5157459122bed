//! The pipeline as a list of stages: Dem -> Surface -> Mesh -> eye pass -> G-buffer ->
//! light pass (or a sun's sweep) -> shadow mask -> shading -> Image.
//!
//! Each stage runs through the [`stage`](crate::stage) graph, which caches its result under
//! a key made from what it consumed. A new scene reruns a stage only when that key changed,
//! so a material change only re-shades, a light move reruns the light pass (or the sweep),
//! the shadow decision and shading, and an eye move the eye pass onward (the light pass only
//! when the eye now sees points that fall on other parts of the light's view). The
//! statistics say which stages ran.

mod backend;
mod budget;
mod keys;
mod pass;
mod stats;
mod validate;

use std::convert::Infallible;
use std::sync::Arc;
use std::time::Instant;

use crate::accel::sample_grid::SampleGrid;
use crate::carto::draw::Layer;
use crate::carto::overlay::paint;
use crate::carto::overlay::perspective::Perspective;
use crate::carto::overlay::prepare::{OverlayError, prepare};
use crate::dem::Dem;
use crate::look::drape::DrapeError;
use crate::pipeline::camera::{CameraError, View};
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::mesh::{Mesh, MeshError};
use crate::pipeline::pixel_samples::{Accumulation, sample_position};
use crate::pipeline::shade::{Image, Radiance};
use crate::pipeline::shadow::ShadowMask;
use crate::pipeline::surface::Surface;
use crate::scene::Scene;
use crate::stage::{Cache, Product, Run, Stage, StageTime};
use crate::support::cancel::{Cancel, Cancelled};

pub use backend::{Backend, BackendChoice};
#[cfg(feature = "gpu")]
pub use backend::{Gpu, GpuError, GpuHandle};
use keys::{EyeRays, MeshSettings, PyramidSettings, ShadowSettings};
use pass::{Eye, Pass, Plan, Shadows, build_pyramid};
pub use stats::{MemoryUse, Stats};
use validate::check_settings;
pub use validate::{MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE, MAX_LIGHT_RESOLUTION};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    #[error(transparent)]
    Camera(#[from] CameraError),
    #[error(transparent)]
    Mesh(#[from] MeshError),
    #[error("the render was cancelled")]
    Cancelled,
    #[error("{0}")]
    Settings(String),
    #[error(transparent)]
    Drape(#[from] DrapeError),
    #[error(transparent)]
    Overlay(#[from] OverlayError),
    #[cfg(feature = "gpu")]
    #[error(transparent)]
    Gpu(backend::GpuError),
}

impl From<Cancelled> for RenderError {
    fn from(_: Cancelled) -> Self {
        RenderError::Cancelled
    }
}

/// A finished still.
pub struct Frame {
    pub image: Image,
    pub stats: Stats,
    /// Its samples in the working space, before the overlays: what the viewer's refinement
    /// at rest leans on until its own samples are all in.
    pub samples: Accumulation,
}

/// Renders stills of one DEM, reusing whatever the previous still left valid.
pub struct Renderer {
    dem: Product<Dem>,
    surface: Product<Surface>,
    /// The load's stages (the surface's fit, the pyramid's build), reported with the first
    /// render.
    load_times: Vec<StageTime>,
    cache: Cache,
    /// Whether the light pass draws only what the seen points need (always, but for
    /// measuring what that saves).
    focus_light: bool,
    /// The most vertices a mesh takes: a finer precision is lowered to fit.
    vertex_budget: usize,
    /// The memory the DEM and every cached stage may hold together: the mesh is made no
    /// larger than what is left of it.
    memory_budget: u64,
    /// What draws the z-buffers.
    backend: Backend,
    /// Why the GPU back end was left for the CPU's, once it failed.
    gpu_refused: Option<String>,
}

/// The near clipping distance of the eye in metres. Depth is stored as 1 / Ze, whose
/// floating-point precision does not depend on the near distance, so it can be small.
const EYE_NEAR: f64 = 0.01;

/// The eye's view of `scene` in an image of `width` x `height` pixels, each pixel's ray
/// through its centre: what the renderer draws (each sample jittered from it), and what the
/// map plate measures the still with.
pub fn eye_view(scene: &Scene, width: u32, height: u32) -> Result<View, CameraError> {
    View::perspective(
        scene.local_eye(),
        scene.local_target(),
        scene.f,
        EYE_NEAR,
        width,
        height,
    )
}

/// The stages that depend on the view or the light: what [`Renderer::forget_frame`] drops.
const PER_FRAME: [Stage; 14] = [
    Stage::EyePass,
    Stage::GpuEyeRays,
    Stage::GBuffer,
    Stage::Base,
    Stage::Colours,
    Stage::FootprintNormals,
    Stage::FootprintShadows,
    Stage::SweepGrid,
    Stage::Horizon,
    Stage::LightFocus,
    Stage::LightPass,
    Stage::GpuShadowRays,
    Stage::Shadows,
    Stage::Outline,
];

impl Renderer {
    /// Fits the surface to `dem` and builds the maximum mipmap over its heights: the stages
    /// that depend on the DEM alone, made once for every scene.
    pub fn new(dem: Arc<Dem>) -> Renderer {
        let dem = Product::source(dem);
        let mut cache = Cache::default();
        let (never, mut quiet) = (Cancel::never(), |_| {});
        let mut run = Run::new(&mut cache, &never, &mut quiet);
        let Ok(surface) = run.run(Stage::Surface, &dem, (), |dem, _, _, _| {
            Ok::<_, Infallible>(Surface::fit_shared(dem.arc()))
        });
        let Ok(_) = run.run(
            Stage::Pyramid,
            &dem,
            PyramidSettings::of(1.0),
            build_pyramid,
        );
        let load_times = std::mem::take(&mut run.times);
        // Found once, with the load: every frame's colour ramp spans it.
        dem.height_range();
        Renderer {
            dem,
            surface,
            load_times,
            cache,
            focus_light: true,
            vertex_budget: crate::pipeline::mesh::DEFAULT_VERTEX_BUDGET,
            memory_budget: crate::dem::default_memory_budget(),
            backend: Backend::Cpu,
            gpu_refused: None,
        }
    }

    /// A renderer of the same DEM, sharing what its load made (the surface, the pyramid),
    /// with caches of its own: the viewer keeps one for previews, so that a preview's
    /// coarser mesh does not evict the full render's.
    pub fn sharing_load(&self) -> Renderer {
        Renderer {
            dem: self.dem.clone(),
            surface: self.surface.clone(),
            load_times: Vec::new(),
            cache: self.cache.sharing(&[Stage::Surface, Stage::Pyramid]),
            focus_light: self.focus_light,
            vertex_budget: self.vertex_budget,
            memory_budget: self.memory_budget,
            backend: self.backend.clone(),
            gpu_refused: self.gpu_refused.clone(),
        }
    }

    /// A renderer of the same DEM holding, shared, everything this one's caches hold, but
    /// making its own from here on: the viewer refines a view at rest with one, so that the
    /// jittered samples leave this renderer's own frame cached for the next change.
    pub fn sharing_everything(&self) -> Renderer {
        Renderer {
            load_times: Vec::new(),
            cache: self.cache.sharing(Stage::ALL),
            ..self.sharing_load()
        }
    }

    /// Draws the z-buffers with `backend` from the next render on.
    pub fn set_backend(&mut self, backend: Backend) {
        self.backend = backend;
        self.gpu_refused = None;
    }

    /// What draws the z-buffers now.
    pub fn backend(&self) -> &Backend {
        &self.backend
    }

    /// Why the GPU back end asked for draws nothing: it failed on a render (a mesh larger
    /// than its buffers, a lost device), and the CPU's draws instead.
    pub fn gpu_refused(&self) -> Option<&str> {
        self.gpu_refused.as_deref()
    }

    /// Lets the light pass draw every light view whole (false) or only what the eye's points
    /// need (true, the default): the benchmark measures one against the other.
    pub fn set_light_focus(&mut self, on: bool) {
        self.focus_light = on;
    }

    pub fn dem(&self) -> &Arc<Dem> {
        self.dem.arc()
    }

    pub fn surface(&self) -> &Arc<Surface> {
        self.surface.arc()
    }

    /// The mesh of the last render, if any.
    pub fn mesh(&self) -> Option<Arc<Mesh>> {
        let mesh = self.cache.current::<MeshSettings, Mesh>(Stage::Mesh)?;
        Some(mesh.arc().clone())
    }

    /// Renders `scene`: each of its samples a pixel in turn, averaged. `cancel` is polled
    /// between chunks of work; `progress` hears of each stage as it starts.
    pub fn render(
        &mut self,
        scene: &Scene,
        cancel: &Cancel,
        progress: &mut dyn FnMut(Stage),
    ) -> Result<Frame, RenderError> {
        let start = Instant::now();
        check_settings(scene)?;
        let mut accumulation = Accumulation::new(scene.size);
        let mut stats = Stats::default();
        for k in 0..scene.samples * scene.samples {
            let sample = self.render_sample(scene, k, &mut accumulation, cancel, progress)?;
            stats = sample.after(stats);
        }
        progress(Stage::Resolve);
        let resolving = Instant::now();
        let mut image = accumulation.image(scene.exposure, scene.light_space);
        stats.add_times(&[StageTime {
            stage: Stage::Resolve,
            ms: resolving.elapsed().as_secs_f64() * 1e3,
            ran: true,
        }]);
        stats.add_times(&self.draw_overlays(scene, &mut image)?);
        stats.total_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(Frame {
            image,
            stats,
            samples: accumulation,
        })
    }

    /// Renders sample `k` of the `scene.samples` x `scene.samples` a pixel takes (see
    /// [`sample_position`]) and adds it to `accumulation`, an accumulation of the scene's
    /// size: what the viewer calls, one sample at a time, while the view rests.
    pub fn render_sample(
        &mut self,
        scene: &Scene,
        k: u32,
        accumulation: &mut Accumulation,
        cancel: &Cancel,
        progress: &mut dyn FnMut(Stage),
    ) -> Result<Stats, RenderError> {
        let start = Instant::now();
        check_settings(scene)?;
        let [width, height] = scene.size;
        if [accumulation.width, accumulation.height] != scene.size {
            return Err(RenderError::Settings(format!(
                "a sample of {width} x {height} pixels added to an accumulation of {} x {}",
                accumulation.width, accumulation.height
            )));
        }
        let (radiance, gbuffer, stats) = match self.sample(scene, k, start, cancel, progress) {
            // The GPU failed: the CPU draws this sample, and the next.
            #[cfg(feature = "gpu")]
            Err(RenderError::Gpu(e)) => {
                self.gpu_refused = Some(e.to_string());
                self.backend = Backend::Cpu;
                self.sample(scene, k, start, cancel, progress)
            }
            drawn => drawn,
        }?;
        accumulation.add(&radiance, |i| gbuffer.texels[i].is_some());
        self.load_times.clear();
        Ok(stats)
    }

    /// Sample `k` of `scene` (its settings checked) begun at `start`: its colours, the
    /// G-buffer saying which pixels show terrain, and its statistics.
    fn sample(
        &mut self,
        scene: &Scene,
        k: u32,
        start: Instant,
        cancel: &Cancel,
        progress: &mut dyn FnMut(Stage),
    ) -> Result<(Radiance, Product<GBuffer>, Stats), RenderError> {
        let [width, height] = scene.size;
        let vertices_allowed = self.vertices_allowed(width as usize * height as usize);
        let mut pass = Pass {
            run: Run::new(&mut self.cache, cancel, progress),
            dem: &self.dem,
            surface: &self.surface,
            scene,
            memory_budget: self.memory_budget,
            backend: &self.backend,
        };
        // Reported with the first sample drawn (kept through one the GPU failed).
        for time in &self.load_times {
            pass.run.record(time.stage, time.ms, time.ran);
        }
        // The colour sources first, so that a bad ramp or drape is reported before any work.
        let (colour_settings, drape) = pass.colour_sources()?;
        let light = scene.local_light();
        let (mesh, over_samples) = pass.mesh(light, vertices_allowed)?;
        let view = eye_view(scene, width, height)?.jittered(sample_position(scene.samples, k));
        let plan = Plan::of(scene, light, &mesh, over_samples);
        let eye = pass.eye(&plan, &mesh, view)?;
        let colours = pass.colours(&eye.gbuffer, drape.as_ref(), colour_settings)?;
        let shadows = pass.shadows(&plan, &mesh, &eye, self.focus_light)?;
        let footprints = pass.footprints(&plan, &mesh, &eye, &shadows)?;
        let (mut radiance, shading_gpu_ms) =
            pass.shade(light, &mesh, &eye, &shadows.mask, &colours, footprints)?;
        pass.outline(&plan, &mesh, &eye, &mut radiance)?;
        // The cache is free again once the stage times are taken: what it holds goes in the
        // statistics.
        let stages = std::mem::take(&mut pass.run.times);
        drop(pass);
        let counts = Counts {
            plan: &plan,
            mesh: &mesh,
            eye: &eye,
            shadows: &shadows,
            shading_gpu_ms,
        };
        let stats = self.stats(scene, stages, start, counts);
        Ok((radiance, eye.gbuffer.clone(), stats))
    }

    /// The statistics of a frame whose stages took `stages`.
    fn stats(&self, scene: &Scene, stages: Vec<StageTime>, start: Instant, made: Counts) -> Stats {
        let Counts {
            plan,
            mesh,
            eye,
            shadows,
            shading_gpu_ms,
        } = made;
        let Shadows {
            views,
            source,
            mask,
        } = shadows;
        let pass = source.light_pass();
        let ran = |stage| stages.iter().any(|t| t.stage == stage && t.ran);
        let eye_gpu_ms = eye.visibility.as_ref().and_then(|v| v.gpu_ms);
        let gpu_ms = [
            (Stage::EyePass, eye_gpu_ms),
            (
                Stage::GpuEyeRays,
                eye.gpu_hits.as_ref().and_then(|h| h.gpu_ms()),
            ),
            (Stage::LightPass, pass.and_then(|l| l.gpu_ms)),
            (Stage::GpuShadowRays, source.rays_gpu_ms()),
            (Stage::Shading, shading_gpu_ms),
        ]
        .into_iter()
        .filter_map(|(stage, ms)| Some((stage, ms.filter(|_| ran(stage))?)))
        .collect();
        Stats {
            width: eye.view.width,
            height: eye.view.height,
            stages,
            total_ms: start.elapsed().as_secs_f64() * 1e3,
            precision: mesh.precision,
            rays_meet_samples: plan.rays_meet_samples,
            triangles: mesh.triangle_count(),
            drawn: eye
                .visibility
                .as_ref()
                .map_or(0, |v| v.drawn_triangles(mesh)),
            flat_cells: mesh.found_blocks().map_or(0, |b| b.flat_cells()),
            coarse_blocks: eye
                .visibility
                .as_ref()
                .map_or(0, |v| v.raster.coarse_blocks),
            lit: pass.map_or(0, |l| l.lit_count),
            light_buffer: pass
                .and_then(|l| l.views.first())
                .map_or([0, 0], |v| [v.width, v.height]),
            light_samples: pass.map_or(0, |l| l.samples()),
            light_samples_uncut: if pass.is_some() {
                views
                    .of(mesh)
                    .iter()
                    .map(|v| v.width as usize * v.height as usize)
                    .sum()
            } else {
                0
            },
            terrain_pixels: eye.gbuffer.terrain_pixels,
            lit_pixels: mask.lit_pixels,
            shadows: scene.shadows,
            shadows_skipped: !plan.shadows_possible,
            shadow_rays: mask.traced,
            ray_pixels: mask.rays,
            penumbra_pixels: mask.penumbra_pixels,
            sun_radius_deg: scene.sun_radius,
            rays_per_pixel: mask.rays_per_pixel,
            samples: scene.samples,
            backend: self.backend.name(),
            gpu_ms,
            gpu_refused: self.gpu_refused.clone(),
            haze_km: scene.haze,
            memory: self.memory_use(),
        }
    }

    /// Forgets every per-frame result (passes, G-buffer, shadows) but keeps the surface, the
    /// mesh and the hierarchy: the state a benchmark times a full frame from. The buffers stay
    /// to be reused, as they are when the eye or the light moves.
    pub fn forget_frame(&mut self) {
        self.cache.forget(&PER_FRAME);
    }

    /// The shadow mask and G-buffer of the last render (for comparing methods).
    pub fn last_mask(&self) -> Option<(Arc<GBuffer>, Arc<ShadowMask>)> {
        let mask = self
            .cache
            .current::<ShadowSettings, ShadowMask>(Stage::Shadows)?;
        Some((self.last_gbuffer()?, mask.arc().clone()))
    }

    /// The G-buffer of the last sample rendered.
    fn last_gbuffer(&self) -> Option<Arc<GBuffer>> {
        // Made from the eye pass, or by the exact method's rays.
        let gbuffer = self
            .cache
            .current::<(), GBuffer>(Stage::GBuffer)
            .or_else(|| self.cache.current::<EyeRays, GBuffer>(Stage::GBuffer))?;
        Some(gbuffer.arc().clone())
    }

    /// Draws `scene`'s overlays (its vector files, contours and labels) over `image`, the
    /// resolved frame of `scene` this renderer rendered last, hidden where the terrain of
    /// that frame stands in front: what [`Renderer::render`] does once it has resolved the
    /// frame, and what a caller resolving its own accumulation does after. The files are
    /// read once and kept while the scene's overlays and the DEM stay the same. Returns the
    /// stages' times.
    pub fn draw_overlays(
        &mut self,
        scene: &Scene,
        image: &mut Image,
    ) -> Result<Vec<StageTime>, RenderError> {
        let settings = scene.overlay_settings();
        if settings.is_empty() {
            return Ok(Vec::new());
        }
        let gbuffer = self.last_gbuffer().ok_or_else(|| {
            RenderError::Settings("overlays are drawn over a rendered frame: none yet".into())
        })?;
        if [gbuffer.width, gbuffer.height] != [image.width, image.height] {
            return Err(RenderError::Settings(format!(
                "overlays of a {} x {} frame asked for over an image of {} x {}",
                gbuffer.width, gbuffer.height, image.width, image.height
            )));
        }
        let (never, mut quiet) = (Cancel::never(), |_| {});
        let mut run = Run::new(&mut self.cache, &never, &mut quiet);
        let prepared = run.run(Stage::Overlays, &self.dem, settings, |dem, s, _, _| {
            prepare(dem, s)
        })?;
        let Ok(pyramid) = run.run(
            Stage::Pyramid,
            &self.dem,
            PyramidSettings::of(scene.exaggeration),
            build_pyramid,
        );
        let (dem, surface) = (&self.dem, &self.surface);
        run.always(Stage::DrawOverlays, || {
            let Some(mut layer) = Layer::new(image.width, image.height) else {
                return;
            };
            let grid = SampleGrid::with_pyramid(dem, &pyramid, scene.exaggeration);
            let light = scene.local_light();
            let projector = Perspective::new(
                &prepared,
                &gbuffer,
                &grid,
                surface,
                scene.exaggeration,
                light,
            );
            paint::draw(&prepared, &projector, &mut layer, scene.labels);
            layer.over(image);
        });
        Ok(run.times)
    }
}

/// What a frame's statistics count.
struct Counts<'a> {
    plan: &'a Plan,
    mesh: &'a Mesh,
    eye: &'a Eye,
    shadows: &'a Shadows,
    /// The adapter's own milliseconds for shading, where it shaded and timed them.
    shading_gpu_ms: Option<f64>,
}
