//! The side panel: every setting of the scene as a slider with its unit and a typed value,
//! in groups that each have a reset, with ranges taken from the DEM's extent.
//!
//! The controls edit a [`Scene`] in place, and the samples that refine the view at rest; the
//! app compares them with what it last asked the worker for, so a control needs no callback of
//! its own.

use std::ops::RangeInclusive;
use std::path::Path;

use eframe::egui::{self, Slider, SliderClamping};
use glam::DVec3;

use super::app::file_name;
use super::map_controls;
use demray::carto::overlay::Overlay;
use demray::dem::Dem;
use demray::look::ramp::PRESETS;
use demray::pipeline::shade::{Material, Normals, Texture};
use demray::pipeline::shadow::ShadowMethod;
pub use demray::scene::DEFAULT_SAMPLES_AT_REST;
use demray::scene::{Light, MAX_SAMPLES, Scene};

/// Samples a pixel along each side, `n`, as "n x n".
pub fn samples_text(n: f64, _decimals: RangeInclusive<usize>) -> String {
    format!("{n} x {n}")
}

/// Samples along each side typed as "n" or "n x n".
pub fn parse_samples(text: &str) -> Option<f64> {
    text.split('x').next()?.trim().parse().ok()
}

/// A control for samples a pixel along each side, shown as "n x n".
pub fn samples_slider<'a>(samples: &'a mut u32, label: &str) -> Slider<'a> {
    Slider::new(samples, 1..=MAX_SAMPLES)
        .text(label)
        .custom_formatter(samples_text)
        .custom_parser(parse_samples)
}

/// Slider ranges that follow the DEM: positions reach a span and a half around it.
struct Ranges {
    x: RangeInclusive<f64>,
    y: RangeInclusive<f64>,
    z: RangeInclusive<f64>,
    target_x: RangeInclusive<f64>,
    target_y: RangeInclusive<f64>,
    target_z: RangeInclusive<f64>,
}

impl Ranges {
    fn for_dem(dem: &Dem, exaggeration: f64) -> Ranges {
        let (ex, ey) = dem.extent();
        let span = ex.max(ey).max(1.0);
        let (lo, hi) = dem.height_range();
        let (lo, hi) = (lo as f64 * exaggeration, hi as f64 * exaggeration);
        let reach = 1.5 * span;
        Ranges {
            x: -reach..=reach,
            y: -reach..=reach,
            z: lo.min(0.0)..=hi + 2.0 * span,
            target_x: -ex / 2.0..=ex / 2.0,
            target_y: -ey / 2.0..=ey / 2.0,
            target_z: lo.min(0.0)..=hi.max(lo + 1.0),
        }
    }
}

/// A slider for metres (or another unit); typed values outside the range are kept.
fn slider(
    ui: &mut egui::Ui,
    label: &str,
    value: &mut f64,
    range: RangeInclusive<f64>,
    unit: &str,
) -> egui::Response {
    ui.add(
        Slider::new(value, range)
            .text(label)
            .suffix(unit)
            .clamping(SliderClamping::Never)
            .max_decimals(1),
    )
}

fn position(ui: &mut egui::Ui, name: &str, p: &mut [f64; 3], ranges: [&RangeInclusive<f64>; 3]) {
    for ((axis, v), range) in ["x", "y", "z"].iter().zip(p.iter_mut()).zip(ranges) {
        slider(ui, &format!("{name} {axis}"), v, range.clone(), " m");
    }
}

fn group(ui: &mut egui::Ui, title: &str, add: impl FnOnce(&mut egui::Ui) -> bool) -> bool {
    egui::CollapsingHeader::new(title)
        .default_open(true)
        .show(ui, add)
        .body_returned
        .unwrap_or(false)
}

fn reset_button(ui: &mut egui::Ui, what: &str) -> bool {
    ui.button(format!("Reset {what}")).clicked()
}

/// A file a control asks the app to choose with a dialog.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileWanted {
    /// A colour file for the ramp.
    Ramp,
    /// An image to drape.
    Drape,
    /// A vector file to draw over the terrain.
    Overlay,
}

/// Shows every control for `scene` of `dem` and for the samples that refine it at rest; says
/// which file dialog, if any, was asked for.
pub fn show(
    ui: &mut egui::Ui,
    scene: &mut Scene,
    samples_at_rest: &mut u32,
    dem: &Dem,
) -> Option<FileWanted> {
    let mut wanted = None;
    let ranges = Ranges::for_dem(dem, scene.exaggeration);
    let defaults = Scene::default();

    if group(ui, "Eye", |ui| {
        position(ui, "Eye", &mut scene.eye, [&ranges.x, &ranges.y, &ranges.z]);
        position(
            ui,
            "Target",
            &mut scene.target,
            [&ranges.target_x, &ranges.target_y, &ranges.target_z],
        );
        ui.add(
            Slider::new(&mut scene.f, 0.2..=5.0)
                .text("View distance f")
                .suffix(" widths")
                .logarithmic(true),
        );
        reset_button(ui, "eye")
    }) {
        scene.f = defaults.f;
        scene.aim_at(dem);
    }

    if group(ui, "Light", |ui| {
        light_controls(ui, scene, &ranges, dem);
        reset_button(ui, "light")
    }) {
        scene.light = defaults.light;
    }

    if group(ui, "Sky and atmosphere", |ui| {
        ui.add(Slider::new(&mut scene.sky_light, 0.0..=1.0).text("Sky light"));
        ui.add(
            Slider::new(&mut scene.sun_radius, 0.0..=10.0)
                .text("Sun radius")
                .suffix("°"),
        );
        ui.add(
            Slider::new(&mut scene.haze, 0.0..=300.0)
                .text("Haze visibility")
                .suffix(" km"),
        );
        reset_button(ui, "sky")
    }) {
        scene.sky_light = defaults.sky_light;
        scene.sun_radius = defaults.sun_radius;
        scene.haze = defaults.haze;
    }

    if group(ui, "Material", |ui| {
        material_controls(ui, &mut scene.material, &mut scene.normals);
        reset_button(ui, "material")
    }) {
        scene.material = Material::default();
        scene.normals = defaults.normals;
    }

    if group(ui, "Colour", |ui| {
        wanted = colour_controls(ui, scene);
        reset_button(ui, "colour")
    }) {
        scene.ramp = defaults.ramp.clone();
        scene.drape = None;
    }

    if group(ui, "Overlays", |ui| {
        wanted = wanted.or(map_controls::overlays(ui, scene));
        reset_button(ui, "overlays' styles")
    }) {
        for overlay in &mut scene.overlays {
            *overlay = Overlay {
                path: std::mem::take(&mut overlay.path),
                ..Overlay::default()
            };
        }
        scene.contours = defaults.contours.clone();
        scene.labels = defaults.labels;
    }

    if group(ui, "Map plate and base", |ui| {
        map_controls::plate_and_base(ui, scene);
        reset_button(ui, "plate")
    }) {
        scene.plate = defaults.plate.clone();
        scene.base = defaults.base;
    }

    if group(ui, "Quality", |ui| {
        ui.add(
            Slider::new(&mut scene.precision, 0.05..=2.0)
                .text("Precision")
                .suffix(" vertices/cell")
                .logarithmic(true),
        );
        ui.add(
            Slider::new(&mut scene.lod_error_px, 0.0..=4.0)
                .text("Level of detail")
                .suffix(" px error"),
        )
        .on_hover_text(
            "Blocks of the mesh too far off to resolve are drawn with fewer triangles, moving \
             no point of the terrain by more than this in the image (0: every triangle)",
        );
        let mut automatic = scene.light_resolution == 0;
        ui.horizontal(|ui| {
            if ui
                .checkbox(&mut automatic, "Automatic light buffer")
                .changed()
            {
                scene.light_resolution = if automatic { 0 } else { 2048 };
            }
        });
        if !automatic {
            ui.add(
                Slider::new(&mut scene.light_resolution, 128..=8192)
                    .text("Light buffer")
                    .suffix(" samples")
                    .logarithmic(true),
            );
        }
        choice(
            ui,
            "Shadows",
            &mut scene.shadows,
            &[
                (ShadowMethod::Horizon, "Horizon (sun sweep + exact rays)"),
                (ShadowMethod::Hybrid, "Hybrid (light buffer + exact rays)"),
                (
                    ShadowMethod::Indirect,
                    "Indirect (the paper's triangle flags)",
                ),
                (ShadowMethod::ShadowMap, "Shadow map (per-pixel depth test)"),
                (ShadowMethod::Reference, "Reference (ray traced)"),
                (ShadowMethod::Exact, "Exact (every sample, ray traced)"),
                (ShadowMethod::None, "None"),
            ],
        );
        ui.add(samples_slider(samples_at_rest, "Samples at rest"))
            .on_hover_text(
                "While the view rests, its picture is refined sample by sample, up to N x N \
                 renders of the whole frame, each shifted within every pixel, averaged: the \
                 still an export of N x N samples a pixel writes. Each sample costs as much as \
                 a full render; any change starts again from one sample (1: not refined)",
            );
        ui.horizontal(|ui| {
            ui.label("View image");
            ui.add(
                egui::DragValue::new(&mut scene.size[0])
                    .range(16..=3840)
                    .suffix(" px"),
            );
            ui.label("x");
            ui.add(
                egui::DragValue::new(&mut scene.size[1])
                    .range(16..=2160)
                    .suffix(" px"),
            );
        });
        reset_button(ui, "quality")
    }) {
        scene.precision = defaults.precision;
        scene.lod_error_px = defaults.lod_error_px;
        scene.light_resolution = defaults.light_resolution;
        scene.shadows = defaults.shadows;
        scene.size = defaults.size;
        *samples_at_rest = DEFAULT_SAMPLES_AT_REST;
    }

    if group(ui, "Terrain", |ui| {
        ui.add(
            Slider::new(&mut scene.exaggeration, 0.1..=10.0)
                .text("Exaggeration")
                .suffix(" x")
                .logarithmic(true),
        );
        ui.checkbox(&mut scene.show_voids, "Tint voids");
        reset_button(ui, "terrain")
    }) {
        scene.exaggeration = defaults.exaggeration;
        scene.show_voids = defaults.show_voids;
    }
    wanted
}

/// The ramp picker (presets, the colour file in use, "File…") and the drape's file.
fn colour_controls(ui: &mut egui::Ui, scene: &mut Scene) -> Option<FileWanted> {
    let mut wanted = None;
    let is_preset = PRESETS.contains(&scene.ramp.as_str());
    egui::ComboBox::from_label("Ramp")
        .selected_text(file_name(Path::new(&scene.ramp)))
        .show_ui(ui, |ui| {
            for preset in PRESETS {
                ui.selectable_value(&mut scene.ramp, preset.to_owned(), preset);
            }
            if !is_preset {
                let file = file_name(Path::new(&scene.ramp));
                ui.label(file);
            }
            if ui.selectable_label(false, "File…").clicked() {
                wanted = Some(FileWanted::Ramp);
            }
        })
        .response
        .on_hover_text(
            "Colours by height of the elevation texture: a preset or a gdaldem color-relief \
             colour file",
        );
    ui.horizontal(|ui| {
        ui.label("Drape");
        let name = scene
            .drape
            .as_ref()
            .map_or_else(|| "none".to_owned(), |p| file_name(p));
        ui.label(name);
        if ui.button("Choose…").clicked() {
            wanted = Some(FileWanted::Drape);
        }
        if ui
            .add_enabled(scene.drape.is_some(), egui::Button::new("Remove"))
            .clicked()
        {
            scene.drape = None;
        }
    })
    .response
    .on_hover_text(
        "A georeferenced image in the DEM's CRS (a GeoTIFF, or a PNG or JPEG with a world file)",
    );
    wanted
}

fn light_controls(ui: &mut egui::Ui, scene: &mut Scene, ranges: &Ranges, dem: &Dem) {
    let mut sun = matches!(scene.light, Light::Sun { .. });
    ui.horizontal(|ui| {
        ui.radio_value(&mut sun, true, "Sun");
        ui.radio_value(&mut sun, false, "Point light");
    });
    scene.light = match (scene.light, sun) {
        (Light::Point { position }, true) => Light::sun_toward(DVec3::from(position), DVec3::ZERO),
        (Light::Sun { azimuth, altitude }, false) => {
            let (ex, ey) = dem.extent();
            let distance = ex.max(ey);
            let dir = demray::scene::angles::direction(azimuth, altitude);
            let position =
                DVec3::new(0.0, 0.0, dem.mean_height() * scene.exaggeration) + distance * dir;
            Light::Point {
                position: position.to_array(),
            }
        }
        (light, _) => light,
    };
    match &mut scene.light {
        Light::Sun { azimuth, altitude } => {
            ui.add(
                Slider::new(azimuth, 0.0..=360.0)
                    .text("Azimuth")
                    .suffix("°")
                    .max_decimals(1),
            );
            ui.add(
                Slider::new(altitude, 0.5..=90.0)
                    .text("Altitude")
                    .suffix("°")
                    .max_decimals(1),
            );
        }
        Light::Point { position: p } => position(ui, "Light", p, [&ranges.x, &ranges.y, &ranges.z]),
    }
}

fn material_controls(ui: &mut egui::Ui, m: &mut Material, normals: &mut Normals) {
    for (name, rgb) in [
        ("Ambient", &mut m.ambient),
        ("Diffuse", &mut m.diffuse),
        ("Specular", &mut m.specular),
    ] {
        ui.horizontal(|ui| {
            ui.label(name);
            ui.color_edit_button_rgb(rgb);
        });
        for (channel, v) in ["red", "green", "blue"].iter().zip(rgb.iter_mut()) {
            ui.add(Slider::new(v, 0.0..=1.0).text(format!("{name} {channel}")));
        }
    }
    ui.add(
        Slider::new(&mut m.gloss, 1.0..=256.0)
            .text("Gloss")
            .suffix(" (exponent)")
            .logarithmic(true),
    );
    choice(
        ui,
        "Texture",
        &mut m.texture,
        &[
            (Texture::Elevation, "Elevation tints"),
            (Texture::None, "None"),
        ],
    );
    choice(
        ui,
        "Normals",
        normals,
        &[
            (Normals::Smooth, "Smooth"),
            (Normals::Flat, "Flat (per triangle)"),
        ],
    );
}

fn choice<T: PartialEq + Copy>(
    ui: &mut egui::Ui,
    label: &str,
    value: &mut T,
    options: &[(T, &str)],
) {
    let current = options
        .iter()
        .find(|(v, _)| v == value)
        .map_or("", |(_, name)| name);
    egui::ComboBox::from_label(label)
        .selected_text(current)
        .show_ui(ui, |ui| {
            for (v, name) in options {
                ui.selectable_value(value, *v, *name);
            }
        });
}
