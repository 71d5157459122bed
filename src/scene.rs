//! Everything that defines a still, in the world frame: metres, x east, y north, z up, the
//! origin at the centre of the DEM's extent (plus `world_offset`), z = 0 at the DEM's datum.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::camera::sun_direction;
use crate::dem::Dem;
use crate::light_pass::LightSource;
use crate::shade::{Material, Normals};
use crate::shadow::ShadowMethod;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Light {
    /// Degrees clockwise from north, and degrees above the horizon.
    Sun { azimuth: f64, altitude: f64 },
    /// A point light at a world position.
    Point { position: [f64; 3] },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Scene {
    /// Image width and height in pixels.
    pub size: [u32; 2],
    pub eye: [f64; 3],
    pub target: [f64; 3],
    /// View distance in image widths (horizontal field of view 2 atan(1 / (2 f))).
    pub f: f64,
    pub light: Light,
    pub light_colour: [f32; 3],
    pub light_intensity: f32,
    /// Mesh vertices per DEM cell along each axis.
    pub precision: f64,
    /// Level of detail: the most pixels by which drawing a block of the mesh coarser may
    /// move a point of the terrain in the image (0: every triangle, but flat ground).
    pub lod_error_px: f64,
    /// Samples along each side of the light buffer; 0 chooses them from the mesh's density
    /// (about two per triangle).
    pub light_resolution: u32,
    pub shadows: ShadowMethod,
    pub material: Material,
    pub normals: Normals,
    /// Scale applied to heights.
    pub exaggeration: f64,
    /// Tint filled voids.
    pub show_voids: bool,
    /// World position of the DEM's centre (0 by default); eye, target and light are given
    /// in this frame and recentred on the DEM before any other work.
    pub world_offset: [f64; 3],
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            size: [1280, 720],
            eye: [0.0, -10_000.0, 8_000.0],
            target: [0.0; 3],
            f: 1.0,
            light: Light::Sun {
                azimuth: 315.0,
                altitude: 25.0,
            },
            light_colour: [1.0, 0.97, 0.92],
            light_intensity: 1.0,
            precision: 1.0,
            lod_error_px: DEFAULT_LOD_ERROR_PX,
            light_resolution: 0,
            shadows: ShadowMethod::Horizon,
            material: Material::default(),
            normals: Normals::Smooth,
            exaggeration: 1.0,
            show_voids: false,
            world_offset: [0.0; 3],
        }
    }
}

/// The level of detail's default error: half a pixel, as much as rounding a vertex to the
/// nearest pixel would move it.
pub const DEFAULT_LOD_ERROR_PX: f64 = 0.5;

/// The eye's default height above the target, as an angle of depression.
pub const DEFAULT_EYE_ELEVATION_DEG: f64 = 38.0;
/// The eye's default azimuth seen from the target (degrees clockwise from north): from the south.
pub const DEFAULT_EYE_AZIMUTH_DEG: f64 = 190.0;

impl Scene {
    /// A good first picture of any DEM: the whole extent in view from the south-south-west,
    /// lit from the north-west as on a map.
    pub fn for_dem(dem: &Dem) -> Scene {
        let mut scene = Scene::default();
        scene.aim_at(dem);
        scene
    }

    /// Places target and eye for `dem` at the current exaggeration and view distance.
    pub fn aim_at(&mut self, dem: &Dem) {
        let (ex, ey) = dem.extent();
        let span = ex.max(ey).max(1.0);
        let target = DVec3::new(0.0, 0.0, dem.mean_height() * self.exaggeration);
        let distance = span * (0.95 * self.f.clamp(0.3, 3.0) + 0.25);
        let (az, el) = (
            DEFAULT_EYE_AZIMUTH_DEG.to_radians(),
            DEFAULT_EYE_ELEVATION_DEG.to_radians(),
        );
        let eye =
            target + distance * DVec3::new(az.sin() * el.cos(), az.cos() * el.cos(), el.sin());
        let offset = DVec3::from(self.world_offset);
        self.target = (target + offset).to_array();
        self.eye = (eye + offset).to_array();
    }

    /// The light in the DEM-centred local frame.
    pub fn local_light(&self) -> LightSource {
        match self.light {
            Light::Sun { azimuth, altitude } => LightSource::Sun {
                direction: sun_direction(azimuth, altitude),
            },
            Light::Point { position } => LightSource::Point {
                position: DVec3::from(position) - DVec3::from(self.world_offset),
            },
        }
    }

    pub fn local_eye(&self) -> DVec3 {
        DVec3::from(self.eye) - DVec3::from(self.world_offset)
    }

    pub fn local_target(&self) -> DVec3 {
        DVec3::from(self.target) - DVec3::from(self.world_offset)
    }
}
