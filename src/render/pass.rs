//! One render's pass through the stages, a function per group of them (the mesh, the eye's
//! stages, the colours, the shadows, shading), and the plan of how its rays and shadows go.

use std::convert::Infallible;

use glam::DVec3;

use crate::accel::max_mipmap::MaxMipmap;
use crate::accel::mean_normals::{FootprintNormal, MeanNormals};
use crate::accel::mesh_bvh::Bvh;
use crate::accel::sample_grid::{Footprint, SampleGrid};
use crate::accel::sun_sweep::{LineOrder, SunSweep, SweepGrid};
use crate::dem::Dem;
use crate::look::atmosphere::Atmosphere;
use crate::look::drape::Drape;
use crate::look::ramp::Ramp;
use crate::look::skyview::{SkyViewError, SkyViewFactor, SkyViewSettings, sky_view_factor};
use crate::pipeline::base::{BaseSettings, base_meets, with_base};
use crate::pipeline::camera::{Ray, View};
use crate::pipeline::eye_pass::{GBuffer, Visibility};
use crate::pipeline::footprint_shadows::{FootprintLight, sunlit_over_footprints};
use crate::pipeline::light_pass::{Focus, LightPass, LightSource};
use crate::pipeline::mesh::{Heights, Mesh};
use crate::pipeline::raster::Detail;
use crate::pipeline::shade::{
    AmbientShare, ColourSettings, Footprints, Lighting, Normals, Radiance, ShadeInputs, Texture,
    shade, surface_colours, through_air,
};
use crate::pipeline::shadow::{Samples, ShadowMask, ShadowMethod, SunDisc};
use crate::pipeline::silhouettes::{cover_outline, outline_pixels};
use crate::pipeline::surface::Surface;
use crate::scene::Scene;
use crate::stage::{Product, Run, Stage};
use crate::support::cancel::Cancel;

use super::RenderError;
use super::backend::{self, Backend, GpuMesh};
use super::keys::{
    DrapeFile, EyeRays, EyeSettings, FootprintSettings, LightPassSettings, LightViews,
    MeshSettings, NormalTableSettings, OutlineSettings, PyramidSettings, SampleRays,
    ShadowSettings, ShadowSource, SunRaySettings, SunSettings,
};

/// The normals' pyramid takes at most this share of the memory budget (beyond it,
/// it is made over blocks of cells).
const NORMAL_TABLE_SHARE: u64 = 8;

/// Light samples per mesh spacing that an automatic buffer gets for the indirect method.
const INDIRECT_SAMPLES_PER_SPACING: f64 = 4.0;

/// How a frame's rays and shadows go: decided from the scene and its mesh before the eye's
/// stages run.
pub(super) struct Plan {
    light: LightSource,
    /// The default method on a DEM over the vertex budget (see [`Pass::mesh`]).
    over_samples: bool,
    exact: bool,
    /// Whether the rays from the eye meet the DEM's own samples rather than the mesh.
    pub(super) rays_meet_samples: bool,
    /// False when the light is too high for any shadow: the shadow work is skipped.
    pub(super) shadows_possible: bool,
    /// The method run: the scene's, or none where no shadow is possible.
    method: ShadowMethod,
    /// The reference traces the eye's rays through the hierarchy too.
    traced: bool,
}

impl Plan {
    pub(super) fn of(scene: &Scene, light: LightSource, mesh: &Mesh, over_samples: bool) -> Plan {
        let exact = scene.shadows == ShadowMethod::Exact;
        let rays_meet_samples = exact || over_samples;
        // A sun steeper than every face can cast no shadow: skip the shadow work entirely
        // (not where rays meet the samples, which may be steeper than a coarser mesh).
        // The walls of the base's holes at voids stand vertical: any sun can be shadowed.
        let holes = scene.base.depth.is_some() && scene.base.around_voids;
        let shadows_possible = match light {
            LightSource::Sun { .. } if rays_meet_samples || holes => true,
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
        Plan {
            light,
            over_samples,
            exact,
            rays_meet_samples,
            shadows_possible,
            method,
            traced: scene.shadows == ShadowMethod::Reference,
        }
    }
}

/// What the eye's stages made.
pub(super) struct Eye {
    pub(super) view: View,
    /// Made wherever rays meet the samples, and for the solid base's shadow rays.
    pyramid: Option<Product<MaxMipmap>>,
    /// The eye pass over the mesh, where rays do not meet the samples.
    pub(super) visibility: Option<Product<Visibility>>,
    /// The rays from the eye against the samples, where the GPU traced them.
    pub(super) gpu_hits: Option<Product<backend::EyeHits>>,
    pub(super) gbuffer: Product<GBuffer>,
}

/// What shading reads over the pixels' footprints (see [`Pass::footprints`]).
pub(super) struct FootprintProducts {
    normals: FootprintNormals,
    sunlit: Option<Product<Vec<f32>>>,
}

/// The normals under the pixels' footprints: read by the CPU, or by the GPU as it shades,
/// from the pyramid in its memory over footprints `scale` pixels wide.
enum FootprintNormals {
    Read(Product<Vec<FootprintNormal>>),
    // Only the GPU back end makes it.
    #[cfg_attr(not(feature = "gpu"), expect(dead_code))]
    OnGpu {
        table: Product<backend::GpuNormalTable>,
        scale: f64,
    },
}

/// What the shadow stages made.
pub(super) struct Shadows {
    pub(super) views: LightViews,
    pub(super) source: ShadowSource,
    pub(super) mask: Product<ShadowMask>,
}

/// One render's pass through the stages: the graph, the DEM's load and the scene.
pub(super) struct Pass<'a> {
    pub(super) run: Run<'a>,
    pub(super) dem: &'a Product<Dem>,
    pub(super) surface: &'a Product<Surface>,
    pub(super) scene: &'a Scene,
    /// The renderer's memory budget.
    pub(super) memory_budget: u64,
    /// What draws the z-buffers.
    pub(super) backend: &'a Backend,
}

impl Pass<'_> {
    /// The ramp's tints and the drape: what the surface's colours are made of.
    pub(super) fn colour_sources(
        &mut self,
    ) -> Result<(ColourSettings, Option<Product<Drape>>), RenderError> {
        let scene = self.scene;
        let tints = match scene.material.texture {
            Texture::Elevation => Some(
                Ramp::preset_or_file(&scene.ramp)
                    .map_err(|e| RenderError::Settings(e.to_string()))?
                    .tints(self.dem.height_range()),
            ),
            Texture::None => None,
        };
        let drape = match &scene.drape {
            Some(path) => Some(self.run.run(
                Stage::Drape,
                self.dem,
                DrapeFile::of(path),
                |dem, file, _, _| Ok::<_, RenderError>(Drape::read(&file.path, dem)?),
            )?),
            None => None,
        };
        let colour_settings = ColourSettings {
            tints,
            space: scene.light_space,
            show_voids: scene.show_voids,
            wall: scene.base.colour,
        };
        Ok((colour_settings, drape))
    }

    /// The mesh at the scene's precision, or coarser where `vertices_allowed` holds fewer
    /// vertices, and whether the eye's rays meet the samples instead.
    pub(super) fn mesh(
        &mut self,
        light: LightSource,
        vertices_allowed: usize,
    ) -> Result<(Product<Mesh>, bool), RenderError> {
        let scene = self.scene;
        // The default method on a DEM over the vertex budget: its rays from the eye meet the
        // samples themselves, so every face seen (and turned from the sun) is the samples'
        // own; a sun's sweep over a coarser mesh decides where its cell's corners agree, and
        // rays against the samples where they do not.
        let meshed = crate::pipeline::mesh::precision_within(
            self.dem.width,
            self.dem.height,
            scene.precision,
            vertices_allowed,
        );
        let over_samples = scene.shadows == ShadowMethod::Horizon
            && matches!(light, LightSource::Sun { .. })
            && meshed < scene.precision.min(1.0);
        let mesh = self.run.run(
            Stage::Mesh,
            (self.surface, self.dem),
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
        Ok((mesh, over_samples))
    }

    /// The hierarchy where the plan needs it, then the G-buffer: traced against the samples
    /// (over their pyramid) where rays meet them, else from the eye pass over the mesh.
    pub(super) fn eye(
        &mut self,
        plan: &Plan,
        mesh: &Product<Mesh>,
        view: View,
    ) -> Result<Eye, RenderError> {
        let scene = self.scene;
        let hierarchy = if plan.traced || (plan.method.needs_bvh() && !plan.over_samples) {
            Some(bvh(&mut self.run, mesh)?)
        } else {
            None
        };
        // The base's faces take their shadows from rays through the samples.
        let base = BaseSettings::of(&scene.base, self.dem, scene.exaggeration);
        let pyramid = if plan.rays_meet_samples || base.is_some() {
            let Ok(built) = self.run.run(
                Stage::Pyramid,
                self.dem,
                PyramidSettings::of(scene.exaggeration),
                build_pyramid,
            );
            Some(built)
        } else {
            None
        };
        let mut gpu_hits = None;
        let eye_rays = EyeRays {
            view,
            exaggeration: scene.exaggeration,
            footprint: (!plan.exact)
                .then(|| Footprint::of(&view, self.dem.cell_size, scene.lod_error_px)),
        };
        let (visibility, gbuffer) = match pyramid.as_ref().filter(|_| plan.rays_meet_samples) {
            // The rays against the samples, where the GPU traces them.
            Some(pyramid)
                if let Some(hits) = backend::gpu_eye_hits(
                    &mut self.run,
                    self.backend,
                    (self.dem, pyramid),
                    eye_rays.clone(),
                )? =>
            {
                let gbuffer = self.run.run(
                    Stage::GBuffer,
                    (&hits, pyramid, self.surface, self.dem),
                    eye_rays,
                    |(hits, pyramid, surface, dem), s, old, cancel| {
                        let tin = SampleGrid::with_pyramid(dem, pyramid, s.exaggeration);
                        let meet = |pixel, ray: &Ray| hits.meeting(pixel, ray, &tin);
                        Ok::<_, RenderError>(GBuffer::trace_samples(
                            &tin, &s.view, surface, dem, meet, old, cancel,
                        )?)
                    },
                )?;
                gpu_hits = Some(hits);
                (None, gbuffer)
            }
            Some(pyramid) => {
                let gbuffer = self.run.run(
                    Stage::GBuffer,
                    (pyramid, self.surface, self.dem),
                    eye_rays,
                    |(pyramid, surface, dem), s, old, cancel| {
                        let tin = SampleGrid::with_pyramid(dem, pyramid, s.exaggeration);
                        let meet = |_, ray: &Ray| tin.meet(ray, s.footprint.as_ref());
                        Ok::<_, RenderError>(GBuffer::trace_samples(
                            &tin, &s.view, surface, dem, meet, old, cancel,
                        )?)
                    },
                )?;
                (None, gbuffer)
            }
            None => {
                let on_gpu = match plan.traced {
                    true => None,
                    false => backend::gpu_mesh(&mut self.run, self.backend, mesh)?,
                };
                let visibility = self.run.run(
                    Stage::EyePass,
                    (mesh, hierarchy.as_ref().filter(|_| plan.traced), on_gpu),
                    EyeSettings {
                        view,
                        lod_error_px: scene.lod_error_px,
                    },
                    |(mesh, traced, on_gpu), s, old, cancel| {
                        let buffer = old.map(|v: Visibility| v.buffer);
                        Ok::<_, RenderError>(match (traced, on_gpu) {
                            (Some(bvh), _) => {
                                Visibility::trace(mesh, bvh, &s.view, buffer, cancel)?
                            }
                            (None, Some(gpu)) => Visibility::drawn(
                                &s.view,
                                backend::draw_ids(gpu, &s.view, buffer, cancel)?,
                            ),
                            (None, None) => {
                                let detail = Detail::Adaptive {
                                    max_error_px: s.lod_error_px,
                                };
                                Visibility::rasterise(mesh, &s.view, detail, buffer, cancel)?
                            }
                        })
                    },
                )?;
                let gbuffer = self.run.run(
                    Stage::GBuffer,
                    (&visibility, mesh, self.surface, self.dem),
                    (),
                    |(visibility, mesh, surface, dem), _, old, _| {
                        Ok::<_, RenderError>(GBuffer::build(visibility, mesh, surface, dem, old))
                    },
                )?;
                (Some(visibility), gbuffer)
            }
        };
        // The solid base's faces, met by the same rays, where nearer than the terrain.
        let gbuffer = match base {
            Some(settings) => self.run.run(
                Stage::Base,
                (&gbuffer, self.dem),
                settings,
                |(gbuffer, dem), s, old, cancel| {
                    Ok::<_, RenderError>(with_base(gbuffer, dem, s, old, cancel)?)
                },
            )?,
            None => gbuffer,
        };
        Ok(Eye {
            view,
            pyramid,
            visibility,
            gpu_hits,
            gbuffer,
        })
    }

    /// The surface's colour under every pixel.
    pub(super) fn colours(
        &mut self,
        gbuffer: &Product<GBuffer>,
        drape: Option<&Product<Drape>>,
        settings: ColourSettings,
    ) -> Result<Product<Vec<glam::Vec3>>, RenderError> {
        self.run.run(
            Stage::Colours,
            (gbuffer, drape),
            settings,
            |(gbuffer, drape), s, old, _| {
                let rays = sky_rays(&gbuffer.view, gbuffer.width);
                Ok::<_, RenderError>(surface_colours(gbuffer, drape.map(|d| &**d), s, &rays, old))
            },
        )
    }

    /// What the plan's method consumes (a light pass, a sun's sweep, the hierarchy, rays
    /// against the samples), then the shadow decision per pixel. `cut`: whether the light
    /// pass draws only what the seen points need.
    pub(super) fn shadows(
        &mut self,
        plan: &Plan,
        mesh: &Product<Mesh>,
        eye: &Eye,
        cut: bool,
    ) -> Result<Shadows, RenderError> {
        let scene = self.scene;
        let (method, light) = (plan.method, plan.light);
        // The paper's flags need a triangle to win a whole sample, so on its own the
        // indirect method gets a buffer four times denser than the hybrid needs (and a point
        // light's densest).
        let resolution = match (scene.light_resolution, method, light) {
            (0, ShadowMethod::Indirect, LightSource::Sun { .. }) => {
                crate::pipeline::light_pass::sun_resolution(mesh, INDIRECT_SAMPLES_PER_SPACING)
            }
            (0, ShadowMethod::Indirect, LightSource::Point { .. }) => {
                crate::pipeline::light_pass::POINT_LIGHT_MAX_AUTO_RESOLUTION
            }
            (r, _, _) => r,
        };
        let views = LightViews { light, resolution };
        // A point light's default method is the hybrid, with a light pass.
        let draws_light_pass = method.needs_light_pass()
            || (method == ShadowMethod::Horizon && matches!(light, LightSource::Point { .. }));
        let on_gpu = match draws_light_pass {
            true => backend::gpu_mesh(&mut self.run, self.backend, mesh)?,
            false => None,
        };
        let (run, dem, gbuffer) = (&mut self.run, self.dem, &eye.gbuffer);
        let light_pass = |run: &mut Run, depths| {
            let drawn = LightDrawn {
                on_gpu: on_gpu.as_ref(),
                views: &views,
                cut,
                depths,
            };
            light_pass(run, mesh, gbuffer, drawn)
        };
        let sample_rays = || SampleRays {
            dem: dem.clone(),
            pyramid: match &eye.pyramid {
                Some(pyramid) => pyramid.clone(),
                None => unreachable!("the pyramid is made wherever rays meet the samples"),
            },
            exaggeration: scene.exaggeration,
        };
        let source = match (method, light) {
            (ShadowMethod::None, _) => ShadowSource::None,
            (ShadowMethod::Indirect, _) => ShadowSource::Indirect(light_pass(run, false)?),
            (ShadowMethod::ShadowMap, _) => ShadowSource::ShadowMap(light_pass(run, true)?),
            (ShadowMethod::Reference, _) => ShadowSource::Reference(bvh(run, mesh)?),
            (ShadowMethod::Exact, LightSource::Sun { direction }) => {
                let rays = SunRaySettings {
                    sun: direction,
                    disc: SunDisc::degrees(scene.sun_radius),
                    exaggeration: scene.exaggeration,
                };
                let samples = sample_rays();
                let pyramid = (&samples.dem, &samples.pyramid);
                match backend::gpu_sun_shares(run, self.backend, pyramid, gbuffer, None, rays)? {
                    Some(shares) => ShadowSource::Traced(shares),
                    None => ShadowSource::Exact(samples),
                }
            }
            (ShadowMethod::Exact, _) => ShadowSource::Exact(sample_rays()),
            (ShadowMethod::Horizon, LightSource::Sun { direction }) => {
                let horizon = sun_sweep(run, scene, mesh, direction)?;
                if plan.over_samples {
                    let samples = sample_rays();
                    let rays = SunRaySettings {
                        sun: direction,
                        disc: SunDisc::degrees(scene.sun_radius),
                        exaggeration: scene.exaggeration,
                    };
                    let traced = backend::gpu_sun_shares(
                        run,
                        self.backend,
                        (&samples.dem, &samples.pyramid),
                        gbuffer,
                        Some((mesh, &horizon)),
                        rays,
                    )?;
                    ShadowSource::HorizonOverSamples(horizon, samples, traced)
                } else {
                    ShadowSource::Horizon(horizon, bvh(run, mesh)?)
                }
            }
            // A point light's rays are not parallel: no sweep, the hybrid instead.
            (ShadowMethod::Horizon | ShadowMethod::Hybrid, _) => {
                ShadowSource::Hybrid(light_pass(run, true)?, bvh(run, mesh)?)
            }
        };
        // The base's faces are decided by rays through the samples, whatever the method.
        let walls = match (&eye.pyramid, scene.base.depth, method) {
            (Some(pyramid), Some(_), method) if method != ShadowMethod::None => {
                Some((dem, pyramid))
            }
            _ => None,
        };
        let mask = run.run(
            Stage::Shadows,
            (gbuffer, mesh, &source, walls),
            ShadowSettings {
                light,
                disc: SunDisc::degrees(scene.sun_radius),
                method,
                exaggeration: scene.exaggeration,
            },
            |(gbuffer, mesh, source, walls), s, _, cancel| {
                let walls = walls.map(|(dem, pyramid)| Samples {
                    dem,
                    pyramid,
                    exaggeration: s.exaggeration,
                });
                Ok::<_, RenderError>(ShadowMask::decide(
                    gbuffer,
                    mesh,
                    &s.light,
                    s.disc,
                    source.occluders(),
                    walls,
                    cancel,
                )?)
            },
        )?;
        Ok(Shadows {
            views,
            source,
            mask,
        })
    }

    /// What shading reads over each pixel's footprint, with smooth normals: the mean normal
    /// under it, what the pixel covers rather than the point at its sample, and under the
    /// default method's sweep the share of it the sun reaches. Not for the exact method and
    /// the reference, the exact answers that jittered samples converge to.
    pub(super) fn footprints(
        &mut self,
        plan: &Plan,
        mesh: &Product<Mesh>,
        eye: &Eye,
        shadows: &Shadows,
    ) -> Result<Option<FootprintProducts>, RenderError> {
        let scene = self.scene;
        if scene.normals != Normals::Smooth || plan.exact || plan.traced {
            return Ok(None);
        }
        let Ok(table) = self.run.run(
            Stage::NormalTable,
            (self.dem, self.surface),
            NormalTableSettings {
                exaggeration: scene.exaggeration,
                most_bytes: self.memory_budget / NORMAL_TABLE_SHARE,
            },
            |(dem, surface), s, _, _| {
                Ok::<_, Infallible>(MeanNormals::build(
                    dem,
                    surface,
                    s.exaggeration,
                    s.most_bytes,
                ))
            },
        );
        let scale = 1.0 / scene.samples.max(1) as f64;
        let normals = match backend::gpu_normal_table(&mut self.run, self.backend, &table)? {
            Some(table) => FootprintNormals::OnGpu { table, scale },
            None => {
                let Ok(normals) = self.run.run(
                    Stage::FootprintNormals,
                    (&eye.gbuffer, &table),
                    FootprintSettings { scale },
                    |(gbuffer, table), s, old, _| {
                        Ok::<_, Infallible>(table.under_pixels(gbuffer, s.scale, old))
                    },
                );
                FootprintNormals::Read(normals)
            }
        };
        let horizon = match &shadows.source {
            ShadowSource::Horizon(horizon, _) | ShadowSource::HorizonOverSamples(horizon, ..) => {
                Some(horizon)
            }
            _ => None,
        };
        let sunlit = horizon.map(|horizon| {
            let Ok(sunlit) = self.run.run(
                Stage::FootprintShadows,
                (&eye.gbuffer, &shadows.mask, mesh, horizon),
                FootprintLight {
                    scale,
                    disc: SunDisc::degrees(scene.sun_radius),
                    converging: scene.samples > 1,
                },
                |(gbuffer, mask, mesh, horizon), light, _, _| {
                    Ok::<_, Infallible>(sunlit_over_footprints(
                        gbuffer, mask, mesh, horizon, *light,
                    ))
                },
            );
            sunlit
        });
        Ok(Some(FootprintProducts { normals, sunlit }))
    }

    /// The sky light (when the scene has some), shading and the haze (both on the GPU
    /// where it draws): the sample's colours, and the adapter's milliseconds where it
    /// shaded and timed them.
    pub(super) fn shade(
        &mut self,
        light: LightSource,
        mesh: &Mesh,
        eye: &Eye,
        mask: &ShadowMask,
        colours: &[glam::Vec3],
        footprints: Option<FootprintProducts>,
    ) -> Result<(Radiance, Option<f64>), RenderError> {
        let scene = self.scene;
        let sky_view = self.sky_light()?;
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
        let rays = sky_rays(&eye.view, eye.view.width);
        let gbuffer = &eye.gbuffer;
        let backend = self.backend;
        // The pyramid on the GPU and the footprints' width, where the GPU reads them.
        #[cfg(feature = "gpu")]
        let read_on_gpu = footprints.as_ref().and_then(|f| match &f.normals {
            FootprintNormals::OnGpu { table, scale } => Some((&**table, *scale)),
            FootprintNormals::Read(_) => None,
        });
        let (mut radiance, gpu_ms, seen_through_air) = self.run.always(Stage::Shading, || {
            let footprints = footprints.as_ref().map(|f| Footprints {
                normals: match &f.normals {
                    FootprintNormals::Read(normals) => Some(normals.as_slice()),
                    FootprintNormals::OnGpu { .. } => None,
                },
                sunlit: f.sunlit.as_deref().map(|s| s.as_slice()),
            });
            let inputs = ShadeInputs {
                gbuffer,
                mask,
                lighting: &lighting,
                colours,
                footprints,
                rays: &rays,
                ambient_share,
            };
            match backend {
                // The GPU sees the terrain through the air as it shades.
                #[cfg(feature = "gpu")]
                Backend::Gpu(gpu) => (gpu.0.shade(&inputs, read_on_gpu))
                    .map(|(radiance, ms)| (radiance, ms, true))
                    .map_err(RenderError::Gpu),
                _ => Ok::<_, RenderError>((shade(&inputs), None, false)),
            }
        })?;
        if let Some(air) = &lighting.atmosphere
            && !seen_through_air
        {
            self.run
                .always(Stage::Haze, || through_air(&mut radiance, gbuffer, air));
        }
        Ok((radiance, gpu_ms))
    }

    /// The terrain's outline against the sky covered by its share of each pixel, tested
    /// by rays against what the eye's rays meet: the samples where they meet them, else the
    /// mesh (and the solid base). The pixels and their shares are the eye's alone, so a
    /// change of the light or the material reuses them. Not for the exact method and the
    /// reference, whose jittered samples converge to it.
    pub(super) fn outline(
        &mut self,
        plan: &Plan,
        mesh: &Product<Mesh>,
        eye: &Eye,
        radiance: &mut Radiance,
    ) -> Result<(), RenderError> {
        let scene = self.scene;
        if plan.exact || plan.traced {
            return Ok(());
        }
        let samples = eye.pyramid.as_ref().filter(|_| plan.rays_meet_samples);
        let hierarchy = match samples {
            Some(_) => None,
            None => Some(bvh(&mut self.run, mesh)?),
        };
        let settings = OutlineSettings {
            scale: 1.0 / scene.samples.max(1) as f64,
            exaggeration: scene.exaggeration,
            base: BaseSettings::of(&scene.base, self.dem, scene.exaggeration),
        };
        let Ok(outline) = self.run.run(
            Stage::Outline,
            (&eye.gbuffer, self.dem, mesh, samples, hierarchy),
            settings,
            |(gbuffer, dem, mesh, samples, hierarchy), s, _, _| {
                let tin = samples
                    .as_ref()
                    .map(|p| SampleGrid::with_pyramid(dem, p, s.exaggeration));
                let meets = |ray: &Ray| {
                    s.base.as_ref().is_some_and(|b| base_meets(dem, b, ray))
                        || match (&tin, hierarchy) {
                            (Some(tin), _) => tin.meet(ray, None).is_some(),
                            (None, Some(bvh)) => {
                                bvh.occluded(mesh, ray, 0.0, f64::INFINITY, u32::MAX)
                            }
                            (None, None) => false,
                        }
                };
                Ok::<_, Infallible>(outline_pixels(gbuffer, &meets, s.scale))
            },
        );
        cover_outline(radiance, &outline);
        Ok(())
    }

    /// The sky-view factor, with sky light: it depends on the DEM and the exaggeration
    /// alone, so neither a sun nor an eye move reruns it.
    fn sky_light(&mut self) -> Result<Option<Product<SkyViewFactor>>, RenderError> {
        if self.scene.sky_light > 0.0 {
            let settings = SkyViewSettings {
                exaggeration: self.scene.exaggeration,
                ..SkyViewSettings::default()
            };
            let sky_view =
                self.run
                    .run(Stage::SkyLight, self.dem, settings, |dem, s, _, cancel| {
                        sky_view_factor(dem, s, cancel).map_err(|e| match e {
                            SkyViewError::Cancelled => RenderError::Cancelled,
                            e => RenderError::Settings(e.to_string()),
                        })
                    })?;
            Ok(Some(sky_view))
        } else {
            Ok(None)
        }
    }
}

/// Builds the maximum mipmap (a stage).
pub(super) fn build_pyramid(
    dem: &&Product<Dem>,
    settings: &PyramidSettings,
    _: Option<MaxMipmap>,
    _: &Cancel,
) -> Result<MaxMipmap, Infallible> {
    let sign = if settings.upside_down { -1.0 } else { 1.0 };
    Ok(MaxMipmap::build(dem.width, dem.height, &dem.heights, sign))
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

/// How a light pass is drawn.
struct LightDrawn<'a> {
    /// The mesh on the GPU, where the GPU draws.
    on_gpu: Option<&'a Product<GpuMesh>>,
    views: &'a LightViews,
    /// Whether the views are cut to the windows the seen points fall on.
    cut: bool,
    /// Whether the shadow test reads the buffers' depths, not only the flags.
    depths: bool,
}

/// The light pass over the windows of the light's views that the G-buffer's points fall on
/// (or the whole views when `drawn.cut` is false).
fn light_pass(
    run: &mut Run,
    mesh: &Product<Mesh>,
    gbuffer: &Product<GBuffer>,
    drawn: LightDrawn,
) -> Result<Product<LightPass>, RenderError> {
    let LightDrawn {
        on_gpu,
        views,
        cut,
        depths,
    } = drawn;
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
        (mesh, on_gpu),
        LightPassSettings {
            views: views.clone(),
            focus,
            cut,
            // The CPU's pass keeps its buffers whatever the method.
            depths: depths || on_gpu.is_none(),
        },
        |(mesh, on_gpu), s, old, cancel| {
            let views = s.focus.apply(&s.views.of(mesh));
            match on_gpu {
                Some(gpu) => backend::light_pass(gpu, views, old, s.depths, cancel),
                None => Ok(LightPass::run(mesh, views, old, cancel)?),
            }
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

/// A sun's sweep over the mesh: its heights in the sweep's line order, then each vertex's
/// clearance above the shadow cast on it.
fn sun_sweep(
    run: &mut Run,
    scene: &Scene,
    mesh: &Product<Mesh>,
    direction: DVec3,
) -> Result<Product<SunSweep>, RenderError> {
    let grid = run.run(
        Stage::SweepGrid,
        mesh,
        LineOrder::of(mesh, direction),
        |mesh, order, _, _| Ok::<_, RenderError>(SweepGrid::of_mesh(mesh, *order)),
    )?;
    run.run(
        Stage::Horizon,
        (mesh, &grid),
        SunSettings {
            direction,
            radius: SunDisc::degrees(scene.sun_radius).radius,
        },
        |(mesh, grid), s, old, _| {
            Ok::<_, RenderError>(SunSweep::sweep_mesh(mesh, grid, s.direction, s.radius, old))
        },
    )
}
