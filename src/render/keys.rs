//! The stages' own settings (each part of its stage's key) and what the shadow stage
//! consumes per method.

use std::path::{Path, PathBuf};
use std::time::SystemTime;

use glam::DVec3;

use crate::accel::max_mipmap::MaxMipmap;
use crate::accel::mesh_bvh::Bvh;
use crate::accel::sample_grid::Footprint;
use crate::accel::sun_sweep::{LineOrder, SunSweep};
use crate::dem::Dem;
use crate::look::skyview::SkyViewSettings;
use crate::pipeline::base::BaseSettings;
use crate::pipeline::camera::View;
use crate::pipeline::footprint_shadows::FootprintLight;
use crate::pipeline::light_pass::{Focus, LightPass, LightSource, light_views};
use crate::pipeline::mesh::Mesh;
use crate::pipeline::shade::ColourSettings;
use crate::pipeline::shadow::{Occluders, Samples, ShadowMethod, SunDisc};
use crate::stage::{Inputs, Key, Product, Settings};

use super::backend::SunShares;

impl Settings for SkyViewSettings {}

/// A drape's file, with its modification time and length: an edited file is read again, an
/// unchanged one never (a sun or eye move reuses it).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct DrapeFile {
    pub(super) path: PathBuf,
    stamp: Option<(SystemTime, u64)>,
}
impl Settings for DrapeFile {}
impl Settings for ColourSettings {}

impl DrapeFile {
    pub(super) fn of(path: &Path) -> DrapeFile {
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
pub(super) struct MeshSettings {
    pub(super) precision: f64,
    pub(super) exaggeration: f64,
    /// Through the DEM's samples rather than the surface: a mesh that only feeds the sun's
    /// sweep where rays meet the samples.
    pub(super) through_samples: bool,
}
impl Settings for MeshSettings {}

#[derive(Clone, Debug, PartialEq)]
pub(super) struct SunSettings {
    pub(super) direction: DVec3,
    /// The sun's angular radius in radians: a disc is swept along its lowest and highest rays.
    pub(super) radius: f64,
}
impl Settings for SunSettings {}
impl Settings for LineOrder {}

/// The maximum mipmap over the DEM's heights, built upright or, for a negative
/// exaggeration, upside down; any exaggeration of that sign reads it.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct PyramidSettings {
    pub(super) upside_down: bool,
}
impl Settings for PyramidSettings {}

impl PyramidSettings {
    pub(super) fn of(exaggeration: f64) -> PyramidSettings {
        PyramidSettings {
            upside_down: exaggeration < 0.0,
        }
    }
}
/// The pyramid of the normals, at the scene's exaggeration.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct NormalTableSettings {
    pub(super) exaggeration: f64,
    /// The table's share of the memory budget.
    pub(super) most_bytes: u64,
}
impl Settings for NormalTableSettings {}

/// The footprints the mean normals are read over: `scale` pixels wide (1 / the samples
/// along a pixel's side).
#[derive(Clone, Debug, PartialEq)]
pub(super) struct FootprintSettings {
    pub(super) scale: f64,
}
impl Settings for FootprintSettings {}

impl Settings for FootprintLight {}

/// The outline's pixels, `scale` pixels wide (1 / the samples along a pixel's side), found by
/// rays against the terrain at `exaggeration` and the solid base where the scene has one.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct OutlineSettings {
    pub(super) scale: f64,
    pub(super) exaggeration: f64,
    pub(super) base: Option<BaseSettings>,
}
impl Settings for OutlineSettings {}

/// Rays from the eye against the DEM's own samples.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct EyeRays {
    pub(super) view: View,
    pub(super) exaggeration: f64,
    /// The pixels' footprint, where coarser cells may stand in for the samples (none for
    /// the exact method).
    pub(super) footprint: Option<Footprint>,
}
impl Settings for EyeRays {}

#[derive(Clone, Debug, PartialEq)]
pub(super) struct EyeSettings {
    pub(super) view: View,
    pub(super) lod_error_px: f64,
}
impl Settings for EyeSettings {}

/// The light's views: a light and the samples along a buffer's side.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct LightViews {
    pub(super) light: LightSource,
    pub(super) resolution: u32,
}
impl Settings for LightViews {}

impl LightViews {
    pub(super) fn of(&self, mesh: &Mesh) -> Vec<View> {
        light_views(mesh, &self.light, self.resolution)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub(super) struct LightPassSettings {
    pub(super) views: LightViews,
    /// The windows of the views drawn, and whether they were cut to what the eye sees.
    pub(super) focus: Focus,
    pub(super) cut: bool,
    /// Whether the shadow test reads the buffers' depths (the shadow map, the hybrid) or
    /// the flags alone (the paper's method, whose GPU pass then reads nothing else back).
    pub(super) depths: bool,
}

impl Settings for LightPassSettings {
    /// A pass drawn for a window that holds the one wanted has all the samples it needs: an
    /// eye move that sees no new part of the light's view (zooming in) keeps it.
    fn serves(&self, wanted: &Self) -> bool {
        self.views == wanted.views
            && self.cut == wanted.cut
            && self.focus.covers(&wanted.focus)
            && (self.depths || !wanted.depths)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub(super) struct ShadowSettings {
    pub(super) light: LightSource,
    pub(super) disc: SunDisc,
    pub(super) method: ShadowMethod,
    /// What rays against the samples read the pyramid at.
    pub(super) exaggeration: f64,
}
impl Settings for ShadowSettings {}

/// The exact method's rays toward a sun in `direction` of size `disc`, over the samples at
/// `exaggeration`, traced by the GPU.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct SunRaySettings {
    pub(super) sun: DVec3,
    pub(super) disc: SunDisc,
    pub(super) exaggeration: f64,
}
impl Settings for SunRaySettings {}

/// What a shadow method consumes, as products: exactly the inputs of its
/// [`Occluders`] variant.
pub(super) enum ShadowSource {
    None,
    Indirect(Product<LightPass>),
    ShadowMap(Product<LightPass>),
    Hybrid(Product<LightPass>, Product<Bvh>),
    Horizon(Product<SunSweep>, Product<Bvh>),
    Reference(Product<Bvh>),
    Exact(SampleRays),
    /// The exact method's rays traced by the GPU.
    Traced(Product<SunShares>),
    /// The sweep, the samples, and the shares across the disc where the sweep is unsure
    /// where the GPU traced them.
    HorizonOverSamples(Product<SunSweep>, SampleRays, Option<Product<SunShares>>),
}

/// What exact rays against the DEM's own samples read.
pub(super) struct SampleRays {
    pub(super) dem: Product<Dem>,
    pub(super) pyramid: Product<MaxMipmap>,
    pub(super) exaggeration: f64,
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
            ShadowSource::Traced(shares) => shares.keys(out),
            ShadowSource::HorizonOverSamples(horizon, rays, traced) => {
                (horizon, &rays.pyramid, traced.as_ref()).keys(out)
            }
        }
    }
}

impl ShadowSource {
    pub(super) fn occluders(&self) -> Occluders<'_> {
        match self {
            ShadowSource::None => Occluders::None,
            ShadowSource::Indirect(pass) => Occluders::Indirect(pass),
            ShadowSource::ShadowMap(pass) => Occluders::ShadowMap(pass),
            ShadowSource::Hybrid(pass, bvh) => Occluders::Hybrid { pass, bvh },
            ShadowSource::Horizon(horizon, bvh) => Occluders::Horizon { horizon, bvh },
            ShadowSource::Reference(bvh) => Occluders::Reference(bvh),
            ShadowSource::Exact(rays) => Occluders::Exact(rays.samples()),
            ShadowSource::Traced(shares) => Occluders::Traced(shares.shares()),
            ShadowSource::HorizonOverSamples(horizon, rays, traced) => {
                Occluders::HorizonOverSamples {
                    horizon,
                    samples: rays.samples(),
                    traced: traced.as_ref().map(|t| (t.shares(), t.rays())),
                }
            }
        }
    }

    /// The adapter's own milliseconds in the GPU's shadow rays, where it traced them.
    pub(super) fn rays_gpu_ms(&self) -> Option<f64> {
        match self {
            ShadowSource::Traced(shares) | ShadowSource::HorizonOverSamples(_, _, Some(shares)) => {
                shares.gpu_ms()
            }
            _ => None,
        }
    }

    pub(super) fn light_pass(&self) -> Option<&LightPass> {
        match self {
            ShadowSource::Indirect(pass)
            | ShadowSource::ShadowMap(pass)
            | ShadowSource::Hybrid(pass, _) => Some(pass),
            _ => None,
        }
    }
}
