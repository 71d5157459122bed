//! Everything that defines a still, in the world frame: metres, x east, y north, z up, the
//! origin at the centre of the DEM's extent (plus `world_offset`), z = 0 at the DEM's datum.

pub mod angles;
pub mod file;
pub mod flags;

use std::path::PathBuf;

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::carto::overlay::prepare::OverlaySettings;
use crate::carto::overlay::{ContourOverlay, Overlay};
use crate::carto::plate::Plate;
use crate::dem::Dem;
use crate::pipeline::base::SolidBase;
use crate::pipeline::light_pass::LightSource;
use crate::pipeline::shade::{LightSpace, Material, Normals};
use crate::pipeline::shadow::ShadowMethod;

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
    /// What shading adds and multiplies: display values (the paper's) or linear light.
    pub light_space: LightSpace,
    /// Stops of exposure (0: none).
    pub exposure: f32,
    /// The sun's angular radius in degrees, 0 to [`MAX_SUN_RADIUS_DEG`] (0: a point, hard
    /// shadows).
    pub sun_radius: f64,
    /// Visibility through the haze in kilometres (0: no air at all, the plain sky).
    pub haze: f64,
    /// How much of the ambient light is the sky a point sees (its sky-view factor): 0 none,
    /// as the paper's constant ambient, 1 all of it.
    pub sky_light: f64,
    /// Below this DEM height in metres the surface is water (None: no water).
    pub water_level: Option<f64>,
    /// Samples per pixel along each side, 1 to [`MAX_SAMPLES`]: the frame is rendered once
    /// per sample, jittered within each pixel, and each pixel is their mean (see
    /// [`crate::pipeline::pixel_samples`]).
    pub samples: u32,
    /// The colours by height (with the elevation texture): a preset's name
    /// ([`crate::look::ramp::PRESETS`]) or a `gdaldem color-relief` colour file's path.
    pub ramp: String,
    /// A georeferenced image in the DEM's CRS whose colours the terrain takes where it
    /// covers it, over the ramp's by its alpha (see [`crate::look::drape`]).
    pub drape: Option<PathBuf>,
    /// Vector files (GeoJSON, GPX, shapefiles) drawn over the terrain, each with its style
    /// (see [`crate::carto::overlay`]).
    pub overlays: Vec<Overlay>,
    /// Contour lines drawn over the terrain (None: none).
    pub contours: Option<ContourOverlay>,
    /// Whether points are labelled with their names and index contours with their heights.
    pub labels: bool,
    /// The map plate drawn over the still: title, scale bar, north arrow, legend (see
    /// [`crate::carto::plate`]).
    pub plate: Plate,
    /// The terrain as a solid block: walls down to a base (see [`crate::pipeline::base`]).
    pub base: SolidBase,
}

/// The default ramp: the renderer's elevation tints.
pub const DEFAULT_RAMP: &str = "elevation";
/// The largest sun radius accepted, in degrees: an overcast look.
pub const MAX_SUN_RADIUS_DEG: f64 = 10.0;
/// The most samples per pixel along a side: 256 renders of the frame.
pub const MAX_SAMPLES: u32 = 16;
/// Samples a pixel along each side that refine the viewer's view while it rests, until
/// changed (the bench measures the view at rest with as many).
pub const DEFAULT_SAMPLES_AT_REST: u32 = 4;
/// The sun's angular radius seen from the Earth, in degrees.
pub const SUN_RADIUS_DEG: f64 = 0.27;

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
            light_space: LightSpace::Display,
            exposure: 0.0,
            sun_radius: SUN_RADIUS_DEG,
            haze: 0.0,
            sky_light: 0.0,
            water_level: None,
            samples: 1,
            ramp: DEFAULT_RAMP.to_owned(),
            drape: None,
            overlays: Vec::new(),
            contours: None,
            labels: true,
            plate: Plate::default(),
            base: SolidBase::default(),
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
    /// The overlays drawn over this scene's frames: its shown files and its contours.
    pub fn overlay_settings(&self) -> OverlaySettings {
        OverlaySettings::shown(&self.overlays, self.contours.as_ref())
    }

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
        let eye = target
            + distance * angles::direction(DEFAULT_EYE_AZIMUTH_DEG, DEFAULT_EYE_ELEVATION_DEG);
        let offset = DVec3::from(self.world_offset);
        self.target = (target + offset).to_array();
        self.eye = (eye + offset).to_array();
    }

    /// The light in the DEM-centred local frame.
    pub fn local_light(&self) -> LightSource {
        match self.light {
            Light::Sun { azimuth, altitude } => LightSource::Sun {
                direction: angles::direction(azimuth, altitude),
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

    /// Moves the eye round the target: `d_azimuth` and `d_elevation` in degrees, the distance
    /// multiplied by `zoom`. The elevation stays between 1 and 89 degrees, the distance above
    /// 1 m.
    pub fn orbit(&mut self, d_azimuth: f64, d_elevation: f64, zoom: f64) {
        let target = DVec3::from(self.target);
        let offset = DVec3::from(self.eye) - target;
        let distance = offset.length().max(1.0);
        let (azimuth, elevation) = angles::angles(offset);
        let elevation = (elevation + d_elevation).clamp(1.0, 89.0);
        let distance = (distance * zoom).max(1.0);
        self.eye =
            (target + distance * angles::direction(azimuth + d_azimuth, elevation)).to_array();
    }
}

impl Light {
    /// The sun in the direction of `position` seen from `centre`, at least 0.5 degrees up.
    pub fn sun_toward(position: DVec3, centre: DVec3) -> Light {
        let (azimuth, altitude) = angles::angles(position - centre);
        Light::Sun {
            azimuth,
            altitude: altitude.clamp(0.5, 90.0),
        }
    }
}

/// Random scenes over every field, for the round-trip properties of the scene's file and
/// flags.
#[cfg(test)]
pub(crate) fn arbitrary_scene() -> impl proptest::strategy::Strategy<Value = Scene> {
    use crate::pipeline::shade::{Material, Normals, Texture};
    use proptest::prelude::*;
    let f64s = || -1e7..1e7f64;
    let point = move || [f64s(), f64s(), f64s()];
    let colour = || [0.0..1.0f32, 0.0..1.0f32, 0.0..1.0f32];
    let light = prop_oneof![
        (0.0..360.0f64, -90.0..90.0f64)
            .prop_map(|(azimuth, altitude)| Light::Sun { azimuth, altitude }),
        point().prop_map(|position| Light::Point { position }),
    ];
    let material = (colour(), colour(), colour(), 1.0..256.0f32, any::<bool>()).prop_map(
        |(ambient, diffuse, specular, gloss, tinted)| Material {
            ambient,
            diffuse,
            specular,
            gloss,
            texture: if tinted {
                Texture::Elevation
            } else {
                Texture::None
            },
        },
    );
    let look = (
        [1u32..8000, 1u32..8000],
        point(),
        point(),
        0.01..10.0f64,
        light,
        colour(),
        0.0..4.0f32,
    );
    let quality = (
        0.01..4.0f64,
        0.0..4.0f64,
        0u32..16384,
        proptest::sample::select(ShadowMethod::ALL.to_vec()),
        material,
        any::<bool>(),
        -10.0..10.0f64,
        any::<bool>(),
        point(),
    );
    let atmosphere = (
        any::<bool>(),
        -8.0..8.0f32,
        0.0..10.0f64,
        prop_oneof![Just(0.0), 0.1..500.0f64],
        (proptest::option::of(-500.0..9000.0f64), 0.0..=1.0f64),
        1u32..=8,
    );
    let colour_source = (
        prop_oneof![
            proptest::sample::select(crate::look::ramp::PRESETS.to_vec()).prop_map(str::to_owned),
            "/[a-z]{1,8}/[a-z ]{1,8}\\.txt",
        ],
        proptest::option::of("/[a-z]{1,8}/[a-z ]{1,8}\\.tif".prop_map(PathBuf::from)),
    );
    let rgba = || any::<[u8; 4]>().prop_map(crate::carto::draw::Colour);
    let overlay = (
        "/[a-z]{1,8}/[a-z :]{1,8}\\.(gpx|shp|geojson)",
        rgba(),
        0.0..20.0f32,
        proptest::option::of(rgba()),
        0.0..20.0f32,
        any::<bool>(),
        proptest::option::of("[a-z_]{1,8}"),
        any::<bool>(),
    )
        .prop_map(
            |(path, line, width, fill, marker, shaded, label, shown)| Overlay {
                path: PathBuf::from(path),
                shown,
                line,
                width,
                fill,
                marker,
                shaded,
                label,
            },
        );
    let contours = (0.01..1000.0f64, 1u32..10, rgba(), 0.0..10.0f32).prop_map(
        |(interval, index_every, line, width)| ContourOverlay {
            interval,
            index_every,
            line,
            width,
        },
    );
    let cartography = (
        proptest::collection::vec(overlay, 0..3),
        proptest::option::of(contours),
        any::<bool>(),
    );
    let plate = (
        proptest::option::of("[A-Za-z'][A-Za-z' ]{0,15}"),
        any::<[bool; 3]>(),
    )
        .prop_map(|(title, [scale_bar, north_arrow, legend])| Plate {
            title,
            scale_bar,
            north_arrow,
            legend,
        });
    let base = (
        proptest::option::of(0.0..5000.0f64),
        colour(),
        any::<bool>(),
    )
        .prop_map(|(depth, colour, around_voids)| SolidBase {
            depth,
            colour,
            around_voids,
        });
    (
        look,
        quality,
        atmosphere,
        colour_source,
        (cartography, plate, base),
    )
        .prop_map(
            |(
                (size, eye, target, f, light, light_colour, light_intensity),
                (
                    precision,
                    lod_error_px,
                    light_resolution,
                    shadows,
                    material,
                    flat,
                    exaggeration,
                    show_voids,
                    world_offset,
                ),
                (linear, exposure, sun_radius, haze, (water_level, sky_light), samples),
                (ramp, drape),
                ((overlays, contours, labels), plate, base),
            )| Scene {
                size,
                eye,
                target,
                f,
                light,
                light_colour,
                light_intensity,
                precision,
                lod_error_px,
                light_resolution,
                shadows,
                material,
                normals: if flat { Normals::Flat } else { Normals::Smooth },
                exaggeration,
                show_voids,
                world_offset,
                light_space: if linear {
                    LightSpace::Linear
                } else {
                    LightSpace::Display
                },
                exposure,
                sun_radius,
                haze,
                sky_light,
                water_level,
                samples,
                ramp,
                drape,
                overlays,
                contours,
                labels,
                plate,
                base,
            },
        )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orbiting_keeps_the_distance_and_zoom_scales_it() {
        let mut scene = Scene {
            target: [10.0, 20.0, 30.0],
            eye: [10.0, -980.0, 30.0 + 1000.0],
            ..Scene::default()
        };
        let before = DVec3::from(scene.eye).distance(DVec3::from(scene.target));
        scene.orbit(90.0, 0.0, 1.0);
        let after = DVec3::from(scene.eye) - DVec3::from(scene.target);
        assert!((after.length() - before).abs() < 1e-6);
        // From the south (azimuth 180) a quarter turn clockwise puts the eye in the west.
        assert!(after.x < -600.0 && after.y.abs() < 1e-6, "{after:?}");
        scene.orbit(0.0, 0.0, 0.5);
        assert!(
            (DVec3::from(scene.eye).distance(DVec3::from(scene.target)) - before / 2.0).abs()
                < 1e-6
        );
        scene.orbit(0.0, 120.0, 1.0);
        let up = DVec3::from(scene.eye) - DVec3::from(scene.target);
        assert!(
            (up.z / up.length() - 89f64.to_radians().sin()).abs() < 1e-9,
            "elevation stops short of overhead"
        );
    }

    #[test]
    fn a_point_light_turns_into_the_sun_in_its_direction() {
        let Light::Sun { azimuth, altitude } =
            Light::sun_toward(DVec3::new(-1000.0, 0.0, 1000.0), DVec3::ZERO)
        else {
            panic!()
        };
        assert!((azimuth - 270.0).abs() < 1e-9 && (altitude - 45.0).abs() < 1e-9);
    }
}
