//! The pipeline as a list of stages: Dem -> Surface -> Mesh -> eye pass -> G-buffer ->
//! light pass (or a sun's sweep) -> shadow mask -> shading -> Image.
//!
//! Each stage runs through the [`stage`](crate::stage) graph, which caches its result under
//! a key made from what it consumed. A new scene reruns a stage only when that key changed,
//! so a material change only re-shades, a light move reruns the light pass (or the sweep),
//! the shadow decision and shading, and an eye move the eye pass onward (the light pass only
//! when the eye now sees points that fall on other parts of the light's view). The
//! statistics say which stages ran.

use std::convert::Infallible;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Instant, SystemTime};

use glam::DVec3;
use serde::Serialize;

use crate::accel::max_mipmap::MaxMipmap;
use crate::accel::mesh_bvh::Bvh;
use crate::accel::sample_grid::{Footprint, SampleGrid};
use crate::accel::sun_sweep::{LineOrder, SunSweep, SweepGrid};
use crate::dem::Dem;
use crate::look::atmosphere::Atmosphere;
use crate::look::drape::{Drape, DrapeError};
use crate::look::ramp::Ramp;
use crate::look::skyview::{SkyViewError, SkyViewSettings, sky_view_factor};
use crate::pipeline::camera::{CameraError, View};
use crate::pipeline::eye_pass::{GBuffer, Visibility};
use crate::pipeline::light_pass::{Focus, LightPass, LightSource, light_views};
use crate::pipeline::mesh::{Heights, Mesh, MeshError};
use crate::pipeline::raster::Detail;
use crate::pipeline::shade::{
    AmbientShare, ColourSettings, Image, Lighting, Texture, resolve, shade, surface_colours,
    through_air,
};
use crate::pipeline::shadow::{Occluders, Samples, ShadowMask, ShadowMethod, SunDisc};
use crate::pipeline::surface::Surface;
use crate::scene::Scene;
use crate::scene::{MAX_SAMPLES, MAX_SUN_RADIUS_DEG};
use crate::stage::{Bytes, Cache, Inputs, Key, Product, Run, Settings, Stage, StageTime};
use crate::support::cancel::{Cancel, Cancelled};

/// The largest image side accepted, and the most pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;
pub const MAX_IMAGE_PIXELS: u64 = 8192 * 8192;
/// The largest light-buffer side.
pub const MAX_LIGHT_RESOLUTION: u32 = 16384;
/// The most mesh vertices per DEM cell along each axis: a bicubic patch cut finer than 64 x 64
/// triangles is flat to well under a millimetre on any DEM.
pub const MAX_PRECISION: f64 = 64.0;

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
}

impl From<Cancelled> for RenderError {
    fn from(_: Cancelled) -> Self {
        RenderError::Cancelled
    }
}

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
    /// Samples per pixel along each side (the passes ran at this many times the size).
    pub samples: u32,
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
}

impl MemoryUse {
    pub fn total(&self) -> u64 {
        self.dem + self.stages.iter().map(|(_, bytes)| bytes).sum::<u64>()
    }
}

impl Stats {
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
            "haze_km": self.haze_km,
            "memory": {
                "budget": self.memory.budget,
                "total": self.memory.total(),
                "dem": self.memory.dem,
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

/// A finished still.
pub struct Frame {
    pub image: Image,
    pub stats: Stats,
}

impl Settings for SkyViewSettings {}

/// A drape's file, with its modification time and length: an edited file is read again, an
/// unchanged one never (a sun or eye move reuses it).
#[derive(Clone, Debug, PartialEq)]
struct DrapeFile {
    path: PathBuf,
    stamp: Option<(SystemTime, u64)>,
}
impl Settings for DrapeFile {}
impl Settings for ColourSettings {}

impl DrapeFile {
    fn of(path: &Path) -> DrapeFile {
        let stamp = std::fs::metadata(path)
            .ok()
            .and_then(|m| Some((m.modified().ok()?, m.len())));
        DrapeFile {
            path: path.to_owned(),
            stamp,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
struct MeshSettings {
    precision: f64,
    exaggeration: f64,
    /// Through the DEM's samples rather than the surface: a mesh that only feeds the sun's
    /// sweep where rays meet the samples.
    through_samples: bool,
}
impl Settings for MeshSettings {}

#[derive(Clone, Debug, PartialEq)]
struct SunSettings {
    direction: DVec3,
    /// The sun's angular radius in radians: a disc is swept along its lowest and highest rays.
    radius: f64,
}
impl Settings for SunSettings {}
impl Settings for LineOrder {}

/// The maximum mipmap over the DEM's heights, built upright or, for a negative
/// exaggeration, upside down; any exaggeration of that sign reads it.
#[derive(Clone, Debug, PartialEq)]
struct PyramidSettings {
    upside_down: bool,
}
impl Settings for PyramidSettings {}

impl PyramidSettings {
    fn of(exaggeration: f64) -> PyramidSettings {
        PyramidSettings {
            upside_down: exaggeration < 0.0,
        }
    }
}

/// Builds the maximum mipmap (a stage).
fn build_pyramid(
    dem: &&Product<Dem>,
    settings: &PyramidSettings,
    _: Option<MaxMipmap>,
    _: &Cancel,
) -> Result<MaxMipmap, Infallible> {
    let sign = if settings.upside_down { -1.0 } else { 1.0 };
    Ok(MaxMipmap::build(dem.width, dem.height, &dem.heights, sign))
}

/// Rays from the eye against the DEM's own samples.
#[derive(Clone, Debug, PartialEq)]
struct EyeRays {
    view: View,
    exaggeration: f64,
    /// The pixels' footprint, where coarser cells may stand in for the samples (none for
    /// the exact method).
    footprint: Option<Footprint>,
}
impl Settings for EyeRays {}

#[derive(Clone, Debug, PartialEq)]
struct EyeSettings {
    view: View,
    lod_error_px: f64,
}
impl Settings for EyeSettings {}

/// The light's views: a light and the samples along a buffer's side.
#[derive(Clone, Debug, PartialEq)]
struct LightViews {
    light: LightSource,
    resolution: u32,
}
impl Settings for LightViews {}

impl LightViews {
    fn of(&self, mesh: &Mesh) -> Vec<View> {
        light_views(mesh, &self.light, self.resolution)
    }
}

#[derive(Clone, Debug, PartialEq)]
struct LightPassSettings {
    views: LightViews,
    /// The windows of the views drawn, and whether they were cut to what the eye sees.
    focus: Focus,
    cut: bool,
}

impl Settings for LightPassSettings {
    /// A pass drawn for a window that holds the one wanted has all the samples it needs: an
    /// eye move that sees no new part of the light's view (zooming in) keeps it.
    fn serves(&self, wanted: &Self) -> bool {
        self.views == wanted.views && self.cut == wanted.cut && self.focus.covers(&wanted.focus)
    }
}

#[derive(Clone, Debug, PartialEq)]
struct ShadowSettings {
    light: LightSource,
    disc: SunDisc,
    method: ShadowMethod,
    /// What rays against the samples read the pyramid at.
    exaggeration: f64,
}
impl Settings for ShadowSettings {}

/// What a shadow method consumes, as products: exactly the inputs of its
/// [`Occluders`] variant.
enum ShadowSource {
    None,
    Indirect(Product<LightPass>),
    ShadowMap(Product<LightPass>),
    Hybrid(Product<LightPass>, Product<Bvh>),
    Horizon(Product<SunSweep>, Product<Bvh>),
    Reference(Product<Bvh>),
    Exact(SampleRays),
    HorizonOverSamples(Product<SunSweep>, SampleRays),
}

/// What exact rays against the DEM's own samples read.
struct SampleRays {
    dem: Product<Dem>,
    pyramid: Product<MaxMipmap>,
    exaggeration: f64,
}

impl SampleRays {
    fn samples(&self) -> Samples<'_> {
        Samples {
            dem: &self.dem,
            pyramid: &self.pyramid,
            exaggeration: self.exaggeration,
        }
    }
}

impl Inputs for ShadowSource {
    fn keys(&self, out: &mut Vec<Key>) {
        match self {
            ShadowSource::None => {}
            ShadowSource::Indirect(pass) | ShadowSource::ShadowMap(pass) => pass.keys(out),
            ShadowSource::Hybrid(pass, bvh) => (pass, bvh).keys(out),
            ShadowSource::Horizon(horizon, bvh) => (horizon, bvh).keys(out),
            ShadowSource::Reference(bvh) => bvh.keys(out),
            // The pyramid's key holds the DEM's; the exaggeration is the shadows' setting.
            ShadowSource::Exact(rays) => rays.pyramid.keys(out),
            ShadowSource::HorizonOverSamples(horizon, rays) => (horizon, &rays.pyramid).keys(out),
        }
    }
}

impl ShadowSource {
    fn occluders(&self) -> Occluders<'_> {
        match self {
            ShadowSource::None => Occluders::None,
            ShadowSource::Indirect(pass) => Occluders::Indirect(pass),
            ShadowSource::ShadowMap(pass) => Occluders::ShadowMap(pass),
            ShadowSource::Hybrid(pass, bvh) => Occluders::Hybrid { pass, bvh },
            ShadowSource::Horizon(horizon, bvh) => Occluders::Horizon { horizon, bvh },
            ShadowSource::Reference(bvh) => Occluders::Reference(bvh),
            ShadowSource::Exact(rays) => Occluders::Exact(rays.samples()),
            ShadowSource::HorizonOverSamples(horizon, rays) => Occluders::HorizonOverSamples {
                horizon,
                samples: rays.samples(),
            },
        }
    }

    fn light_pass(&self) -> Option<&LightPass> {
        match self {
            ShadowSource::Indirect(pass)
            | ShadowSource::ShadowMap(pass)
            | ShadowSource::Hybrid(pass, _) => Some(pass),
            _ => None,
        }
    }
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
}

/// Bytes a mesh's vertex costs across the stages that grow with it: its position (12), the
/// sweep's heights and clearances (12 under a point sun, 20 under a disc), the hierarchy's
/// bounds (about 11 over its levels) and the blocks' (under 1), and 8 to spare.
const MESH_BYTES_PER_VERTEX: usize = 52;

/// Bytes a frame's pixel costs across the stages kept between frames: the eye pass's
/// z-buffer (8), the G-buffer's texel (64), its colour (12) and its share of light (4), a
/// light pass's buffer besides.
const FRAME_BYTES_PER_PIXEL: usize = 128;

/// The near clipping distance of the eye in metres. Depth is stored as 1 / Ze, whose
/// floating-point precision does not depend on the near distance, so it can be small.
const EYE_NEAR: f64 = 0.01;

/// Light samples per mesh spacing that an automatic buffer gets for the indirect method.
const INDIRECT_SAMPLES_PER_SPACING: f64 = 4.0;

/// The stages that depend on the view or the light: what [`Renderer::forget_frame`] drops.
const PER_FRAME: [Stage; 8] = [
    Stage::EyePass,
    Stage::GBuffer,
    Stage::Colours,
    Stage::SweepGrid,
    Stage::Horizon,
    Stage::LightFocus,
    Stage::LightPass,
    Stage::Shadows,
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
        }
    }

    /// The most vertices a mesh may take ([`crate::pipeline::mesh::DEFAULT_VERTEX_BUDGET`] unless set):
    /// a scene's precision is the most vertices per cell, lowered where the DEM is too large
    /// for it to fit ([`Stats::precision`] tells the precision used).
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
    fn vertices_allowed(&self, pixels: usize) -> usize {
        let held = self.dem.bytes() + self.surface.bytes();
        let pyramid = self.dem.width * self.dem.height * 4 / 3;
        let frame = pixels * FRAME_BYTES_PER_PIXEL;
        let left = (self.memory_budget as usize).saturating_sub(held + pyramid + frame);
        self.vertex_budget.min(left / MESH_BYTES_PER_VERTEX).max(4)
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

    /// Renders `scene`. `cancel` is polled between chunks of work; `progress` hears of each
    /// stage as it starts.
    pub fn render(
        &mut self,
        scene: &Scene,
        cancel: &Cancel,
        progress: &mut dyn FnMut(Stage),
    ) -> Result<Frame, RenderError> {
        let start = Instant::now();
        check_settings(scene)?;
        // Several samples per pixel: every pass runs at that many times the size, and the
        // resolve averages each block (see `shade::resolve`).
        let [width, height] = scene.size.map(|side| side * scene.samples);
        let vertices_allowed = self.vertices_allowed(width as usize * height as usize);
        let mut run = Run::new(&mut self.cache, cancel, progress);
        for time in std::mem::take(&mut self.load_times) {
            run.record(time.stage, time.ms, time.ran);
        }
        // The colour sources first, so that a bad ramp or drape is reported before any work.
        let tints = match scene.material.texture {
            Texture::Elevation => Some(
                Ramp::preset_or_file(&scene.ramp)
                    .map_err(|e| RenderError::Settings(e.to_string()))?
                    .tints(self.dem.height_range()),
            ),
            Texture::None => None,
        };
        let drape = match &scene.drape {
            Some(path) => Some(run.run(
                Stage::Drape,
                &self.dem,
                DrapeFile::of(path),
                |dem, file, _, _| Ok::<_, RenderError>(Drape::read(&file.path, dem)?),
            )?),
            None => None,
        };
        let colour_settings = ColourSettings {
            tints,
            space: scene.light_space,
            show_voids: scene.show_voids,
        };

        // The default method on a DEM over the vertex budget: its rays from the eye meet the
        // samples themselves, so every face seen (and turned from the sun) is the samples'
        // own; a sun's sweep over a coarser mesh decides where its cell's corners agree, and
        // rays against the samples where they do not.
        let light = scene.local_light();
        let meshed = crate::pipeline::mesh::precision_within(
            self.dem.width,
            self.dem.height,
            scene.precision,
            vertices_allowed,
        );
        let over_samples = scene.shadows == ShadowMethod::Horizon
            && matches!(light, LightSource::Sun { .. })
            && meshed < scene.precision.min(1.0);
        let mesh = run.run(
            Stage::Mesh,
            (&self.surface, &self.dem),
            MeshSettings {
                precision: meshed,
                exaggeration: scene.exaggeration,
                through_samples: over_samples,
            },
            |(surface, dem), s, _, _| {
                let heights = if s.through_samples {
                    Heights::Samples(dem)
                } else {
                    Heights::Surface(surface)
                };
                Ok::<_, RenderError>(Mesh::of(heights, s.precision, s.exaggeration)?)
            },
        )?;

        let view = View::perspective(
            scene.local_eye(),
            scene.local_target(),
            scene.f,
            EYE_NEAR,
            width,
            height,
        )?;
        let exact = scene.shadows == ShadowMethod::Exact;
        let rays_meet_samples = exact || over_samples;
        // A sun steeper than every face can cast no shadow: skip the shadow work entirely
        // (not where rays meet the samples, which may be steeper than a coarser mesh).
        let shadows_possible = match light {
            LightSource::Sun { .. } if rays_meet_samples => true,
            LightSource::Sun { direction } => {
                let ground = direction.truncate().length();
                match SunDisc::degrees(scene.sun_radius).radius {
                    0.0 => direction.z <= ground * mesh.max_slope,
                    // A disc's lowest ray is the one that can still be shadowed.
                    radius => (direction.z.atan2(ground) - radius).tan() <= mesh.max_slope,
                }
            }
            LightSource::Point { .. } => true,
        };
        let method = if shadows_possible {
            scene.shadows
        } else {
            ShadowMethod::None
        };
        let traced = scene.shadows == ShadowMethod::Reference;
        let hierarchy = if traced || (method.needs_bvh() && !over_samples) {
            Some(bvh(&mut run, &mesh)?)
        } else {
            None
        };

        let pyramid = if rays_meet_samples {
            let Ok(built) = run.run(
                Stage::Pyramid,
                &self.dem,
                PyramidSettings::of(scene.exaggeration),
                build_pyramid,
            );
            Some(built)
        } else {
            None
        };
        let (visibility, gbuffer) = match &pyramid {
            Some(pyramid) => {
                let gbuffer = run.run(
                    Stage::GBuffer,
                    (pyramid, &self.surface, &self.dem),
                    EyeRays {
                        view,
                        exaggeration: scene.exaggeration,
                        footprint: (!exact)
                            .then(|| Footprint::of(&view, self.dem.cell_size, scene.lod_error_px)),
                    },
                    |(pyramid, surface, dem), s, old, cancel| {
                        let tin = SampleGrid::with_pyramid(dem, pyramid, s.exaggeration);
                        Ok::<_, RenderError>(GBuffer::trace_samples(
                            &tin,
                            &s.view,
                            surface,
                            dem,
                            s.footprint.as_ref(),
                            old,
                            cancel,
                        )?)
                    },
                )?;
                (None, gbuffer)
            }
            None => {
                let visibility = run.run(
                    Stage::EyePass,
                    (&mesh, hierarchy.as_ref().filter(|_| traced)),
                    EyeSettings {
                        view,
                        lod_error_px: scene.lod_error_px,
                    },
                    |(mesh, traced), s, old, cancel| {
                        let buffer = old.map(|v: Visibility| v.buffer);
                        Ok::<_, RenderError>(match traced {
                            Some(bvh) => Visibility::trace(mesh, bvh, &s.view, buffer, cancel)?,
                            None => {
                                let detail = Detail::Adaptive {
                                    max_error_px: s.lod_error_px,
                                };
                                Visibility::rasterise(mesh, &s.view, detail, buffer, cancel)?
                            }
                        })
                    },
                )?;
                let gbuffer = run.run(
                    Stage::GBuffer,
                    (&visibility, &mesh, &self.surface, &self.dem),
                    (),
                    |(visibility, mesh, surface, dem), _, old, _| {
                        Ok::<_, RenderError>(GBuffer::build(visibility, mesh, surface, dem, old))
                    },
                )?;
                (Some(visibility), gbuffer)
            }
        };
        let colours = run.run(
            Stage::Colours,
            (&gbuffer, drape.as_ref()),
            colour_settings,
            |(gbuffer, drape), s, old, _| {
                let rays = sky_rays(&gbuffer.view, gbuffer.width);
                Ok::<_, RenderError>(surface_colours(gbuffer, drape.map(|d| &**d), s, &rays, old))
            },
        )?;

        // The paper's flags need a triangle to win a whole sample, so on its own the
        // indirect method gets a buffer four times denser than the hybrid needs (and a point
        // light's densest).
        let resolution = match (scene.light_resolution, method, light) {
            (0, ShadowMethod::Indirect, LightSource::Sun { .. }) => {
                crate::pipeline::light_pass::sun_resolution(&mesh, INDIRECT_SAMPLES_PER_SPACING)
            }
            (0, ShadowMethod::Indirect, LightSource::Point { .. }) => {
                crate::pipeline::light_pass::POINT_LIGHT_MAX_AUTO_RESOLUTION
            }
            (r, _, _) => r,
        };
        let views = LightViews { light, resolution };
        let cut = self.focus_light;
        let sample_rays = || SampleRays {
            dem: self.dem.clone(),
            pyramid: match &pyramid {
                Some(pyramid) => pyramid.clone(),
                None => unreachable!("the pyramid is made wherever rays meet the samples"),
            },
            exaggeration: scene.exaggeration,
        };
        let source = match (method, light) {
            (ShadowMethod::None, _) => ShadowSource::None,
            (ShadowMethod::Indirect, _) => {
                ShadowSource::Indirect(light_pass(&mut run, &mesh, &gbuffer, &views, cut)?)
            }
            (ShadowMethod::ShadowMap, _) => {
                ShadowSource::ShadowMap(light_pass(&mut run, &mesh, &gbuffer, &views, cut)?)
            }
            (ShadowMethod::Reference, _) => ShadowSource::Reference(bvh(&mut run, &mesh)?),
            (ShadowMethod::Exact, _) => ShadowSource::Exact(sample_rays()),
            (ShadowMethod::Horizon, LightSource::Sun { direction }) => {
                let grid = run.run(
                    Stage::SweepGrid,
                    &mesh,
                    LineOrder::of(&mesh, direction),
                    |mesh, order, _, _| Ok::<_, RenderError>(SweepGrid::of_mesh(mesh, *order)),
                )?;
                let horizon = run.run(
                    Stage::Horizon,
                    (&mesh, &grid),
                    SunSettings {
                        direction,
                        radius: SunDisc::degrees(scene.sun_radius).radius,
                    },
                    |(mesh, grid), s, old, _| {
                        Ok::<_, RenderError>(SunSweep::sweep_mesh(
                            mesh,
                            grid,
                            s.direction,
                            s.radius,
                            old,
                        ))
                    },
                )?;
                if over_samples {
                    ShadowSource::HorizonOverSamples(horizon, sample_rays())
                } else {
                    ShadowSource::Horizon(horizon, bvh(&mut run, &mesh)?)
                }
            }
            // A point light's rays are not parallel: no sweep, the hybrid instead.
            (ShadowMethod::Horizon | ShadowMethod::Hybrid, _) => ShadowSource::Hybrid(
                light_pass(&mut run, &mesh, &gbuffer, &views, cut)?,
                bvh(&mut run, &mesh)?,
            ),
        };
        let mask = run.run(
            Stage::Shadows,
            (&gbuffer, &mesh, &source),
            ShadowSettings {
                light,
                disc: SunDisc::degrees(scene.sun_radius),
                method,
                exaggeration: scene.exaggeration,
            },
            |(gbuffer, mesh, source), s, _, cancel| {
                Ok::<_, RenderError>(ShadowMask::decide(
                    gbuffer,
                    mesh,
                    &s.light,
                    s.disc,
                    source.occluders(),
                    cancel,
                )?)
            },
        )?;

        // Sky light: depends on the DEM and the exaggeration alone, so neither a sun nor an
        // eye move reruns it.
        let sky_view = if scene.sky_light > 0.0 {
            let settings = SkyViewSettings {
                exaggeration: scene.exaggeration,
                ..SkyViewSettings::default()
            };
            Some(
                run.run(Stage::SkyLight, &self.dem, settings, |dem, s, _, cancel| {
                    sky_view_factor(dem, s, cancel).map_err(|e| match e {
                        SkyViewError::Cancelled => RenderError::Cancelled,
                        e => RenderError::Settings(e.to_string()),
                    })
                })?,
            )
        } else {
            None
        };
        let corner = mesh.positions.first().map_or(DVec3::ZERO, |v| v.as_dvec3());
        let cell = self.dem.cell_size;
        let weight = scene.sky_light as f32;
        let ambient_share = sky_view.as_deref().map(|svf| {
            move |p: DVec3| {
                let u = (p.x - corner.x) / cell[0];
                let v = (corner.y - p.y) / cell[1];
                1.0 - weight + weight * svf.bilinear(u, v)
            }
        });
        let ambient_share = ambient_share.as_ref().map(|share| share as &AmbientShare);
        let lighting = lighting(scene, light);
        let rays = sky_rays(&view, width);
        let mut radiance = run.always(Stage::Shading, || {
            shade(&gbuffer, &mask, &lighting, &colours, &rays, ambient_share)
        });
        if let Some(air) = &lighting.atmosphere {
            run.always(Stage::Haze, || through_air(&mut radiance, &gbuffer, air));
        }
        let image = run.always(Stage::Resolve, || {
            resolve(&radiance, scene.samples, scene.exposure, scene.light_space)
        });

        let pass = source.light_pass();
        // The cache is free again once the stage times are taken: what it holds goes in the
        // statistics.
        let stages = std::mem::take(&mut run.times);
        drop(run);
        let stats = Stats {
            width,
            height,
            stages,
            total_ms: start.elapsed().as_secs_f64() * 1e3,
            precision: mesh.precision,
            rays_meet_samples,
            triangles: mesh.triangle_count(),
            drawn: visibility.as_ref().map_or(0, |v| v.drawn_triangles(&mesh)),
            flat_cells: mesh.found_blocks().map_or(0, |b| b.flat_cells()),
            coarse_blocks: visibility.as_ref().map_or(0, |v| v.raster.coarse_blocks),
            lit: pass.map_or(0, |l| l.lit_count),
            light_buffer: pass
                .and_then(|l| l.views.first())
                .map_or([0, 0], |v| [v.width, v.height]),
            light_samples: pass.map_or(0, |l| l.samples()),
            light_samples_uncut: if pass.is_some() {
                views
                    .of(&mesh)
                    .iter()
                    .map(|v| v.width as usize * v.height as usize)
                    .sum()
            } else {
                0
            },
            terrain_pixels: gbuffer.terrain_pixels,
            lit_pixels: mask.lit_pixels,
            shadows: scene.shadows,
            shadows_skipped: !shadows_possible,
            shadow_rays: mask.traced,
            ray_pixels: mask.rays,
            penumbra_pixels: mask.penumbra_pixels,
            sun_radius_deg: scene.sun_radius,
            rays_per_pixel: mask.rays_per_pixel,
            samples: scene.samples,
            haze_km: scene.haze,
            memory: self.memory_use(),
        };
        Ok(Frame { image, stats })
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

    fn memory_of(&self, stages: Vec<(Stage, usize)>) -> MemoryUse {
        MemoryUse {
            budget: self.memory_budget,
            dem: self.dem.bytes() as u64,
            stages: stages
                .into_iter()
                .map(|(stage, bytes)| (stage, bytes as u64))
                .collect(),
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
        // Made from the eye pass, or by the exact method's rays.
        let gbuffer = self
            .cache
            .current::<(), GBuffer>(Stage::GBuffer)
            .or_else(|| self.cache.current::<EyeRays, GBuffer>(Stage::GBuffer))?;
        let mask = self
            .cache
            .current::<ShadowSettings, ShadowMask>(Stage::Shadows)?;
        Some((gbuffer.arc().clone(), mask.arc().clone()))
    }
}

/// The direction of the ray through the centre of each pixel of `view`, an image `width`
/// pixels wide, by index.
fn sky_rays(view: &View, width: u32) -> impl Fn(usize) -> DVec3 + Sync + '_ {
    let w = width.max(1) as usize;
    move |i| view.ray((i % w) as f64 + 0.5, (i / w) as f64 + 0.5).dir
}

fn bvh(run: &mut Run, mesh: &Product<Mesh>) -> Result<Product<Bvh>, RenderError> {
    run.run(Stage::Bvh, mesh, (), |mesh, _, _, _| {
        Ok::<_, RenderError>(Bvh::build(mesh))
    })
}

/// The light pass over the windows of the light's views that the G-buffer's points fall on
/// (or the whole views when `cut` is false).
fn light_pass(
    run: &mut Run,
    mesh: &Product<Mesh>,
    gbuffer: &Product<GBuffer>,
    views: &LightViews,
    cut: bool,
) -> Result<Product<LightPass>, RenderError> {
    let focus = if cut {
        *run.run(
            Stage::LightFocus,
            (gbuffer, mesh),
            views.clone(),
            |(gbuffer, mesh), views, _, _| {
                Ok::<_, RenderError>(Focus::on(&views.of(mesh), gbuffer))
            },
        )?
    } else {
        Focus::whole(&views.of(mesh))
    };
    run.run(
        Stage::LightPass,
        mesh,
        LightPassSettings {
            views: views.clone(),
            focus,
            cut,
        },
        |mesh, s, old, cancel| {
            let views = s.focus.apply(&s.views.of(mesh));
            Ok::<_, RenderError>(LightPass::run(mesh, views, old, cancel)?)
        },
    )
}

/// What shading needs of `scene`: the material and light, and the air when there is haze.
fn lighting(scene: &Scene, light: LightSource) -> Lighting {
    let colour = glam::Vec3::from(scene.light_colour);
    let atmosphere = (scene.haze > 0.0).then(|| {
        let toward_light = light.toward(scene.local_target());
        Atmosphere::new(
            scene.haze,
            toward_light,
            colour * scene.light_intensity,
            scene.local_eye(),
            scene.local_target().z,
            scene.light_space,
        )
    });
    // The sun shines through the air to the ground; a point light is in it already.
    let colour = match (&atmosphere, light) {
        (Some(air), LightSource::Sun { .. }) => air.tint_light(colour, scene.local_target().z),
        _ => colour,
    };
    Lighting {
        light,
        colour: colour.to_array(),
        intensity: scene.light_intensity,
        material: scene.material,
        normals: scene.normals,
        space: scene.light_space,
        exposure: scene.exposure,
        water_level: scene.water_level.map(|h| h as f32),
        atmosphere,
    }
}

fn check_settings(scene: &Scene) -> Result<(), RenderError> {
    if !(scene.precision.is_finite() && scene.precision > 0.0 && scene.precision <= MAX_PRECISION) {
        return Err(RenderError::Settings(format!(
            "the precision must be above 0 and at most {MAX_PRECISION} vertices per cell, got {}",
            scene.precision
        )));
    }
    if !(1..=MAX_SAMPLES).contains(&scene.samples) {
        return Err(RenderError::Settings(format!(
            "samples per pixel must be 1 to {MAX_SAMPLES} along each side, got {}",
            scene.samples
        )));
    }
    if !(scene.sun_radius.is_finite() && (0.0..=MAX_SUN_RADIUS_DEG).contains(&scene.sun_radius)) {
        return Err(RenderError::Settings(format!(
            "the sun's radius must be 0 to {MAX_SUN_RADIUS_DEG} degrees, got {}",
            scene.sun_radius
        )));
    }
    if !(scene.haze.is_finite() && scene.haze >= 0.0) {
        return Err(RenderError::Settings(format!(
            "the haze's visibility must be 0 (none) or more kilometres, got {}",
            scene.haze
        )));
    }
    if !(scene.exposure.is_finite() && scene.exposure.abs() <= 32.0) {
        return Err(RenderError::Settings(format!(
            "the exposure must be -32 to 32 stops, got {}",
            scene.exposure
        )));
    }
    if scene.water_level.is_some_and(|h| !h.is_finite()) {
        return Err(RenderError::Settings(
            "the water level must be a finite height".into(),
        ));
    }
    let [w, h] = scene.size;
    if scene.samples > 1 {
        let [sw, sh] = [
            w as u64 * scene.samples as u64,
            h as u64 * scene.samples as u64,
        ];
        if sw > MAX_IMAGE_SIDE as u64 || sh > MAX_IMAGE_SIDE as u64 || sw * sh > MAX_IMAGE_PIXELS {
            return Err(RenderError::Settings(format!(
                "{w} x {h} pixels at {n} x {n} samples each renders {sw} x {sh}, outside \
                 {MAX_IMAGE_SIDE} x {MAX_IMAGE_SIDE} ({MAX_IMAGE_PIXELS} pixels at most): \
                 take fewer samples or a smaller image",
                n = scene.samples
            )));
        }
    }
    if w == 0
        || h == 0
        || w > MAX_IMAGE_SIDE
        || h > MAX_IMAGE_SIDE
        || w as u64 * h as u64 > MAX_IMAGE_PIXELS
    {
        return Err(RenderError::Settings(format!(
            "an image of {w} x {h} pixels is outside 1 x 1 to {MAX_IMAGE_SIDE} x {MAX_IMAGE_SIDE} \
             ({MAX_IMAGE_PIXELS} pixels at most)"
        )));
    }
    if scene.light_resolution > MAX_LIGHT_RESOLUTION {
        return Err(RenderError::Settings(format!(
            "the light-buffer resolution {} is outside 0 (automatic) to {MAX_LIGHT_RESOLUTION}",
            scene.light_resolution
        )));
    }
    if !(scene.lod_error_px.is_finite() && scene.lod_error_px >= 0.0) {
        return Err(RenderError::Settings(format!(
            "the level of detail's error must be 0 pixels or more, got {}",
            scene.lod_error_px
        )));
    }
    if !scene.exaggeration.is_finite() {
        return Err(RenderError::Settings(
            "the vertical exaggeration must be a finite number".into(),
        ));
    }
    let finite = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
    if !finite(&scene.world_offset) {
        return Err(RenderError::Settings(
            "the world offset must be finite".into(),
        ));
    }
    match scene.light {
        crate::scene::Light::Sun { azimuth, altitude }
            if !(azimuth.is_finite() && altitude.is_finite()) =>
        {
            return Err(RenderError::Settings(
                "the sun's azimuth and altitude must be finite".into(),
            ));
        }
        crate::scene::Light::Point { position } if !finite(&position) => {
            return Err(CameraError::NotFinite("light").into());
        }
        _ => {}
    }
    Ok(())
}
