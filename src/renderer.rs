//! The pipeline with its caches: Dem -> Surface -> Mesh -> visibility -> G-buffer -> light
//! pass -> shadow mask -> shading -> Image.
//!
//! Each stage's result is kept with the key of the inputs it was made from. A new scene
//! reruns a stage only when its key changed, so a material change only re-shades, a light
//! move reruns the light pass, the shadow decision and shading, and an eye move the eye pass
//! onward (the light pass only when the eye now sees points that fall on other parts of the
//! light's view). The statistics say which stages ran.

use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use crate::camera::{CameraError, View};
use crate::dem::Dem;
use crate::eye_pass::{GBuffer, Visibility};
use crate::horizon::Horizon;
use crate::light_pass::{Focus, LightPass, LightSource, light_views};
use crate::mesh::{Mesh, MeshError};
use crate::raster::{Cancelled, Detail};
use crate::reference::Bvh;
use crate::scene::Scene;
use crate::shade::{Image, Lighting, shade};
use crate::shadow::{ShadowInputs, ShadowMask, ShadowMethod};
use crate::surface::Surface;

/// The largest image side accepted, and the most pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;
pub const MAX_IMAGE_PIXELS: u64 = 8192 * 8192;
/// The largest light-buffer side.
pub const MAX_LIGHT_RESOLUTION: u32 = 16384;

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
}

impl From<Cancelled> for RenderError {
    fn from(_: Cancelled) -> Self {
        RenderError::Cancelled
    }
}

/// The pipeline's stages, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    Surface,
    Mesh,
    Bvh,
    Horizon,
    EyePass,
    GBuffer,
    LightPass,
    Shadows,
    Shading,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Surface => "surface",
            Stage::Mesh => "mesh",
            Stage::Bvh => "bvh",
            Stage::Horizon => "horizon",
            Stage::LightPass => "light_pass",
            Stage::EyePass => "eye_pass",
            Stage::GBuffer => "gbuffer",
            Stage::Shadows => "shadows",
            Stage::Shading => "shading",
        }
    }
}

#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    pub stage: Stage,
    pub ms: f64,
    /// False when the stage's cached result was reused.
    pub ran: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct Stats {
    pub width: u32,
    pub height: u32,
    pub stages: Vec<StageTime>,
    pub total_ms: f64,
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
    /// Exact shadow rays traced.
    pub shadow_rays: usize,
    /// True when the light was too high for any shadow and the shadow work was skipped.
    pub shadows_skipped: bool,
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
            "triangles": { "total": self.triangles, "drawn": self.drawn, "lit": self.lit },
            "flat_cells": self.flat_cells,
            "coarse_blocks": self.coarse_blocks,
            "light_buffer": self.light_buffer,
            "light_samples": { "drawn": self.light_samples, "uncut": self.light_samples_uncut },
            "terrain_pixels": self.terrain_pixels,
            "lit_pixels": self.lit_pixels,
            "shadows": self.shadows,
            "shadow_rays": self.shadow_rays,
            "shadows_skipped": self.shadows_skipped,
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

#[derive(Clone, Copy, Debug, PartialEq)]
struct MeshKey {
    precision: f64,
    exaggeration: f64,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct LightKey {
    mesh: MeshKey,
    light: LightSource,
    resolution: u32,
    focus: Focus,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct EyeKey {
    mesh: MeshKey,
    view: View,
    traced: bool,
    lod_error_px: f64,
}

/// What the window of the light's views that the seen points fall on depends on.
#[derive(Clone, Copy, Debug, PartialEq)]
struct FocusKey {
    eye: EyeKey,
    light: LightSource,
    resolution: u32,
}

#[derive(Clone, Copy, Debug, PartialEq)]
struct MaskKey {
    eye: EyeKey,
    light: LightSource,
    method: ShadowMethod,
    /// Only for the indirect method.
    resolution: u32,
}

/// A cached value with the key of the inputs it was made from (None once forgotten: the
/// value then stays only to lend its memory to the next one).
struct Slot<K, V> {
    key: Option<K>,
    value: Option<Arc<V>>,
}

impl<K: PartialEq + Copy, V> Slot<K, V> {
    fn new() -> Self {
        Slot {
            key: None,
            value: None,
        }
    }

    fn get(&self, key: &K) -> Option<Arc<V>> {
        self.value
            .clone()
            .filter(|_| self.key.as_ref() == Some(key))
    }

    fn forget(&mut self) {
        self.key = None;
    }

    /// The cached value for `key`, or a new one from `make`, timed into `stages`.
    fn get_or_make<E>(
        &mut self,
        key: K,
        stage: Stage,
        stages: &mut Vec<StageTime>,
        make: impl FnOnce() -> Result<V, E>,
    ) -> Result<Arc<V>, E> {
        self.get_or_remake(key, stage, stages, |old| {
            drop(old); // free the old value before making the new one
            make()
        })
    }

    /// The cached value for `key`, or a new one from `make`, untimed: a step within a stage.
    fn get_or_insert_with(&mut self, key: K, make: impl FnOnce() -> V) -> Arc<V> {
        if let Some(v) = self.get(&key) {
            return v;
        }
        let v = Arc::new(make());
        (self.key, self.value) = (Some(key), Some(v.clone()));
        v
    }

    /// As [`Slot::get_or_make`], but `make` gets the old value to reuse its buffers, when
    /// nothing else holds it: a fresh buffer of a frame's size costs its page faults again.
    fn get_or_remake<E>(
        &mut self,
        key: K,
        stage: Stage,
        stages: &mut Vec<StageTime>,
        make: impl FnOnce(Option<V>) -> Result<V, E>,
    ) -> Result<Arc<V>, E> {
        if let Some(v) = self.get(&key) {
            stages.push(StageTime {
                stage,
                ms: 0.0,
                ran: false,
            });
            return Ok(v);
        }
        self.key = None;
        let old = self.value.take().and_then(|v| Arc::try_unwrap(v).ok());
        let start = Instant::now();
        let v = Arc::new(make(old)?);
        stages.push(StageTime {
            stage,
            ms: start.elapsed().as_secs_f64() * 1e3,
            ran: true,
        });
        (self.key, self.value) = (Some(key), Some(v.clone()));
        Ok(v)
    }
}

/// Renders stills of one DEM, reusing whatever the previous still left valid.
pub struct Renderer {
    dem: Arc<Dem>,
    surface: Arc<Surface>,
    surface_ms: Option<f64>,
    mesh: Slot<MeshKey, Mesh>,
    bvh: Slot<MeshKey, Bvh>,
    horizon: Slot<(MeshKey, LightSource), Horizon>,
    focus: Slot<FocusKey, Focus>,
    light_pass: Slot<LightKey, LightPass>,
    visibility: Slot<EyeKey, Visibility>,
    gbuffer: Slot<EyeKey, GBuffer>,
    mask: Slot<MaskKey, ShadowMask>,
    /// Whether the light pass draws only what the seen points need (always, but for
    /// measuring what that saves).
    focus_light: bool,
}

/// The near clipping distance of the eye in metres. Depth is stored as 1 / Ze, whose
/// floating-point precision does not depend on the near distance, so it can be small.
const EYE_NEAR: f64 = 0.01;

/// Light samples per mesh spacing that an automatic buffer gets for the indirect method.
const INDIRECT_SAMPLES_PER_SPACING: f64 = 4.0;

impl Renderer {
    /// Fits the surface to `dem` (the one stage that depends on the DEM alone).
    pub fn new(dem: Arc<Dem>) -> Renderer {
        let start = Instant::now();
        let surface = Arc::new(Surface::fit(&dem));
        let ms = start.elapsed().as_secs_f64() * 1e3;
        Renderer::with_surface(dem, surface, Some(ms))
    }

    fn with_surface(dem: Arc<Dem>, surface: Arc<Surface>, surface_ms: Option<f64>) -> Renderer {
        Renderer {
            dem,
            surface,
            surface_ms,
            mesh: Slot::new(),
            bvh: Slot::new(),
            horizon: Slot::new(),
            focus: Slot::new(),
            light_pass: Slot::new(),
            visibility: Slot::new(),
            gbuffer: Slot::new(),
            mask: Slot::new(),
            focus_light: true,
        }
    }

    /// A renderer of the same DEM and surface with caches of its own (the viewer keeps one
    /// for previews, so that a preview's coarser mesh does not evict the full render's).
    pub fn sharing_surface(&self) -> Renderer {
        Renderer::with_surface(self.dem.clone(), self.surface.clone(), None)
    }

    /// Lets the light pass draw every light view whole (false) or only what the eye's points
    /// need (true, the default): the benchmark measures one against the other.
    pub fn set_light_focus(&mut self, on: bool) {
        if on != self.focus_light {
            // A whole pass covers every focus: it would be kept.
            self.light_pass.forget();
        }
        self.focus_light = on;
    }

    pub fn dem(&self) -> &Arc<Dem> {
        &self.dem
    }

    pub fn surface(&self) -> &Arc<Surface> {
        &self.surface
    }

    /// The mesh of the last render, if any.
    pub fn mesh(&self) -> Option<Arc<Mesh>> {
        self.mesh.value.clone()
    }

    /// Renders `scene`. `cancelled` is polled between chunks of work; `progress` hears of
    /// each stage as it starts.
    pub fn render(
        &mut self,
        scene: &Scene,
        cancelled: &(dyn Fn() -> bool + Sync),
        progress: &mut dyn FnMut(Stage),
    ) -> Result<Frame, RenderError> {
        let start = Instant::now();
        let [width, height] = scene.size;
        check_settings(scene)?;
        let mut stages = Vec::new();
        stages.push(StageTime {
            stage: Stage::Surface,
            ms: self.surface_ms.take().unwrap_or(0.0),
            ran: false,
        });
        stages[0].ran = stages[0].ms > 0.0;

        let mesh_key = MeshKey {
            precision: scene.precision,
            exaggeration: scene.exaggeration,
        };
        progress(Stage::Mesh);
        let surface = self.surface.clone();
        let mesh = self
            .mesh
            .get_or_make(mesh_key, Stage::Mesh, &mut stages, || {
                Mesh::build(&surface, scene.precision, scene.exaggeration)
            })?;

        let eye = scene.local_eye();
        let view = View::perspective(eye, scene.local_target(), scene.f, EYE_NEAR, width, height)?;
        let light = scene.local_light();
        // A sun steeper than every face can cast no shadow: skip the shadow work entirely.
        let shadows_possible = match light {
            LightSource::Sun { direction } => {
                direction.z <= direction.truncate().length() * mesh.max_slope
            }
            LightSource::Point { .. } => true,
        };
        let method = match (shadows_possible, scene.shadows, light) {
            (false, _, _) => ShadowMethod::None,
            // The sweep needs parallel rays.
            (true, ShadowMethod::Horizon, LightSource::Point { .. }) => ShadowMethod::Hybrid,
            (true, method, _) => method,
        };
        let traced = scene.shadows == ShadowMethod::Reference;

        let bvh = if traced || method.needs_bvh() {
            progress(Stage::Bvh);
            Some(
                self.bvh
                    .get_or_make(mesh_key, Stage::Bvh, &mut stages, || {
                        Ok::<_, RenderError>(Bvh::build(&mesh))
                    })?,
            )
        } else {
            None
        };

        // The paper's flags need a triangle to win a whole sample, so on its own the
        // indirect method gets a buffer four times denser than the hybrid needs (and a point
        // light's densest).
        let light_resolution = match (scene.light_resolution, method, light) {
            (0, ShadowMethod::Indirect, LightSource::Sun { .. }) => {
                crate::light_pass::sun_resolution(&mesh, INDIRECT_SAMPLES_PER_SPACING)
            }
            (0, ShadowMethod::Indirect, LightSource::Point { .. }) => {
                crate::light_pass::POINT_LIGHT_MAX_AUTO_RESOLUTION
            }
            (r, _, _) => r,
        };
        let horizon = match (method, light) {
            (ShadowMethod::Horizon, LightSource::Sun { direction }) => {
                progress(Stage::Horizon);
                Some(self.horizon.get_or_make(
                    (mesh_key, light),
                    Stage::Horizon,
                    &mut stages,
                    || Ok::<_, RenderError>(Horizon::of_mesh(&mesh, direction)),
                )?)
            }
            _ => None,
        };

        let eye_key = EyeKey {
            mesh: mesh_key,
            view,
            traced,
            lod_error_px: scene.lod_error_px,
        };
        progress(Stage::EyePass);
        let visibility =
            self.visibility
                .get_or_remake(eye_key, Stage::EyePass, &mut stages, |old| {
                    let buffer = old.map(|v| v.buffer);
                    match &bvh {
                        Some(bvh) if traced => {
                            Visibility::trace(&mesh, bvh, &view, buffer, cancelled)
                        }
                        _ => {
                            let detail = Detail::Adaptive {
                                max_error_px: scene.lod_error_px,
                            };
                            Visibility::rasterise(&mesh, &view, detail, buffer, cancelled)
                        }
                    }
                })?;
        progress(Stage::GBuffer);
        let dem = self.dem.clone();
        let gbuffer = self
            .gbuffer
            .get_or_remake(eye_key, Stage::GBuffer, &mut stages, |old| {
                Ok::<_, RenderError>(GBuffer::build(&visibility, &mesh, &surface, &dem, old))
            })?;

        // The light pass comes after the eye's: it draws only what the seen points need.
        let uncut = if method.needs_light_pass() {
            light_views(&mesh, &light, light_resolution)
        } else {
            Vec::new()
        };
        let light_pass = if !uncut.is_empty() {
            let views = &uncut;
            let light_key = LightKey {
                mesh: mesh_key,
                light,
                resolution: light_resolution,
                focus: if self.focus_light {
                    let key = FocusKey {
                        eye: eye_key,
                        light,
                        resolution: light_resolution,
                    };
                    *self
                        .focus
                        .get_or_insert_with(key, || Focus::on(views, &gbuffer))
                } else {
                    Focus::whole(views)
                },
            };
            // A pass drawn for a window that holds this one has all the samples it needs: an
            // eye move that sees no new part of the light's view (zooming in) keeps it.
            let light_key = match self.light_pass.key {
                Some(old)
                    if LightKey {
                        focus: old.focus,
                        ..light_key
                    } == old
                        && old.focus.covers(&light_key.focus) =>
                {
                    old
                }
                _ => light_key,
            };
            progress(Stage::LightPass);
            Some(self.light_pass.get_or_remake(
                light_key,
                Stage::LightPass,
                &mut stages,
                |old| LightPass::run(&mesh, light_key.focus.apply(views), old, cancelled),
            )?)
        } else {
            None
        };

        let mask_key = MaskKey {
            eye: eye_key,
            light,
            method,
            resolution: if method.needs_light_pass() {
                light_resolution
            } else {
                0
            },
        };
        progress(Stage::Shadows);
        let mask = self
            .mask
            .get_or_make(mask_key, Stage::Shadows, &mut stages, || {
                let inputs = ShadowInputs {
                    gbuffer: &gbuffer,
                    mesh: &mesh,
                    light: &light,
                    light_pass: light_pass.as_deref(),
                    bvh: bvh.as_deref(),
                    horizon: horizon.as_deref(),
                };
                ShadowMask::decide(method, &inputs, cancelled)
            })?;

        progress(Stage::Shading);
        let shading_start = Instant::now();
        let lighting = Lighting {
            light,
            colour: scene.light_colour,
            intensity: scene.light_intensity,
            material: scene.material,
            normals: scene.normals,
            height_range: self.dem.height_range(),
            show_voids: scene.show_voids,
        };
        let w = width as usize;
        let rays = |i: usize| view.ray((i % w) as f64 + 0.5, (i / w) as f64 + 0.5).dir;
        let image = shade(&gbuffer, &mask, &lighting, &rays);
        stages.push(StageTime {
            stage: Stage::Shading,
            ms: shading_start.elapsed().as_secs_f64() * 1e3,
            ran: true,
        });

        let stats = Stats {
            width,
            height,
            stages,
            total_ms: start.elapsed().as_secs_f64() * 1e3,
            triangles: mesh.triangle_count(),
            drawn: visibility.drawn_triangles(&mesh),
            flat_cells: mesh.blocks.flat_cells(),
            coarse_blocks: visibility.raster.coarse_blocks,
            lit: light_pass.as_ref().map_or(0, |l| l.lit_count),
            light_buffer: light_pass
                .as_ref()
                .and_then(|l| l.views.first())
                .map_or([0, 0], |v| [v.width, v.height]),
            light_samples: light_pass.as_ref().map_or(0, |l| l.samples()),
            light_samples_uncut: uncut
                .iter()
                .map(|v| v.width as usize * v.height as usize)
                .sum(),
            terrain_pixels: gbuffer.texels.iter().filter(|t| t.is_some()).count(),
            lit_pixels: mask.lit.iter().filter(|l| **l).count(),
            shadows: scene.shadows,
            shadows_skipped: !shadows_possible,
            shadow_rays: mask.rays,
        };
        Ok(Frame { image, stats })
    }

    /// Forgets every per-frame result (passes, G-buffer, shadows) but keeps the surface, the
    /// mesh and the hierarchy: the state a benchmark times a full frame from. The buffers stay
    /// to be reused, as they are when the eye or the light moves.
    pub fn forget_frame(&mut self) {
        self.focus.forget();
        self.light_pass.forget();
        self.horizon.forget();
        self.visibility.forget();
        self.gbuffer.forget();
        self.mask.forget();
    }

    /// The shadow mask and G-buffer of the last render (for comparing methods).
    pub fn last_mask(&self) -> Option<(Arc<GBuffer>, Arc<ShadowMask>)> {
        Some((self.gbuffer.value.clone()?, self.mask.value.clone()?))
    }
}

fn check_settings(scene: &Scene) -> Result<(), RenderError> {
    let [w, h] = scene.size;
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
