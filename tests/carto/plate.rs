//! The map plate, measured from the pixels it draws: on a flat DEM seen at known headings the
//! scale bar is as long as its label in the view's metres at the target (worked out here
//! from the distance and the field of view, not by the plate's code), the north arrow points
//! where a point north of the target projects; the map view's bar agrees with the cell size
//! of a DEM in degrees; the legend spans the ramp's heights.

use std::sync::Arc;

use demray::carto::plate::{Plate, draw_map_plate, draw_scene_plate};
use demray::dem::Dem;
use demray::map::{MapSettings, MapShadows, render_map};
use demray::pipeline::camera::View;
use demray::pipeline::shade::{Image, Material, Texture};
use demray::pipeline::shadow::ShadowMethod;
use demray::render::Renderer;
use demray::scene::angles::direction;
use demray::scene::{Light, Scene};
use demray::{Cancel, Frame};
use glam::DVec3;

use super::{demray_ok, scratch};

const BUNDLED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");

/// 601 x 601 samples 10 m apart, all at 500 m.
fn flat() -> Dem {
    Dem::from_heights(601, 601, vec![500.0; 601 * 601], [10.0, 10.0])
}

/// A bright, evenly lit view of `dem` from `distance` metres at `heading` (the eye's
/// azimuth seen from the target) and 45 degrees up, 800 x 600 pixels, f = 1.5.
fn scene_at(heading: f64, distance: f64, plate: Plate) -> Scene {
    let target = DVec3::new(0.0, 0.0, 500.0);
    let eye = target + distance * direction(heading, 45.0);
    Scene {
        size: [800, 600],
        eye: eye.to_array(),
        target: target.to_array(),
        f: 1.5,
        light: Light::Sun {
            azimuth: 315.0,
            altitude: 60.0,
        },
        light_colour: [1.0; 3],
        shadows: ShadowMethod::None,
        material: Material {
            ambient: [0.5; 3],
            diffuse: [0.4; 3],
            specular: [0.0; 3],
            texture: Texture::None,
            ..Material::default()
        },
        plate,
        ..Scene::default()
    }
}

fn render(dem: Dem, scene: &Scene) -> (Frame, Arc<Dem>) {
    let dem = Arc::new(dem);
    let mut renderer = Renderer::new(dem.clone());
    let frame = renderer
        .render(scene, &Cancel::never(), &mut |_| {})
        .unwrap();
    (frame, dem)
}

/// Whether the plate's ink covers a pixel more than half (ink is near black, the terrain and
/// the panels under it far brighter).
fn inked(p: [u8; 4]) -> bool {
    p[..3].iter().all(|&c| c < 100)
}

/// The scale bar's length in pixels, measured in the region `[x0, x1) x [y0, y1)` of
/// `image`: the row with the longest run of ink, its pixels' share of ink summed (so that
/// anti-aliased ends count by their coverage).
fn bar_length(image: &Image, [x0, x1, y0, y1]: [u32; 4]) -> f64 {
    let at = |x: u32, y: u32| image.pixels[(y * image.width + x) as usize];
    let run = |y: u32| {
        let xs: Vec<u32> = (x0..x1).filter(|&x| inked(at(x, y))).collect();
        match (xs.first(), xs.last()) {
            (Some(&a), Some(&b)) if (a..=b).all(|x| inked(at(x, y))) => (b - a + 1, a, b),
            _ => (0, 0, 0),
        }
    };
    let (longest, first, last) = (y0..y1).map(run).max().unwrap();
    assert!(longest > 20, "no scale bar found");
    let y = (y0..y1).find(|&y| run(y).0 == longest).unwrap();
    let panel = at(first - 4, y)[0] as f64;
    let ink = (first..=last).map(|x| at(x, y)[0]).min().unwrap() as f64;
    (first - 3..=last + 3)
        .map(|x| ((panel - at(x, y)[0] as f64) / (panel - ink)).clamp(0.0, 1.0))
        .sum()
}

/// The direction (x right, y down, unit length) the north arrow points, measured in the
/// region `[x0, x1) x [y0, y1)`: from the centre of its ink to the mean of the ink farthest
/// from it (the dart's tip and the N beyond it, both on its axis).
fn arrow_direction(image: &Image, [x0, x1, y0, y1]: [u32; 4]) -> [f64; 2] {
    let ink: Vec<[f64; 2]> = (y0..y1)
        .flat_map(|y| (x0..x1).map(move |x| (x, y)))
        .filter(|&(x, y)| inked(image.pixels[(y * image.width + x) as usize]))
        .map(|(x, y)| [x as f64, y as f64])
        .collect();
    assert!(ink.len() > 50, "no north arrow found");
    let mean = |points: &[[f64; 2]]| {
        let n = points.len() as f64;
        let sum = points
            .iter()
            .fold([0.0, 0.0], |s, p| [s[0] + p[0], s[1] + p[1]]);
        [sum[0] / n, sum[1] / n]
    };
    let centre = mean(&ink);
    let distance = |p: &[f64; 2]| (p[0] - centre[0]).hypot(p[1] - centre[1]);
    let farthest = ink.iter().map(distance).fold(0.0, f64::max);
    let far: Vec<[f64; 2]> = ink
        .iter()
        .filter(|p| distance(p) > 0.6 * farthest)
        .copied()
        .collect();
    let tip = mean(&far);
    let (dx, dy) = (tip[0] - centre[0], tip[1] - centre[1]);
    let length = dx.hypot(dy);
    [dx / length, dy / length]
}

fn angle_between(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] * b[0] + a[1] * b[1])
        .clamp(-1.0, 1.0)
        .acos()
        .to_degrees()
}

#[test]
fn the_scale_bar_is_as_long_as_its_label_in_metres_at_the_target() {
    for (heading, distance) in [(200.0, 3000.0), (120.0, 2000.0)] {
        let plate = Plate {
            scale_bar: true,
            ..Plate::default()
        };
        let scene = scene_at(heading, distance, plate);
        let (mut frame, dem) = render(flat(), &scene);
        let drawn = draw_scene_plate(&mut frame.image, &scene, &dem).unwrap();
        let labelled = drawn.scale_bar.expect("a scale bar");
        // At the target, distance metres from the eye, a pixel spans distance / (f W)
        // metres across the line of sight: x = f W X / Z.
        let metres_per_pixel = distance / (scene.f * scene.size[0] as f64);
        let measured = bar_length(&frame.image, [0, 400, 450, 600]) * metres_per_pixel;
        assert!(
            (measured - labelled).abs() < 0.02 * labelled,
            "heading {heading}: the bar spans {measured:.1} m, labelled {labelled} m"
        );
    }
}

#[test]
fn the_north_arrow_points_where_north_of_the_target_projects() {
    for heading in [200.0, 120.0, 300.0] {
        let plate = Plate {
            north_arrow: true,
            ..Plate::default()
        };
        let scene = scene_at(heading, 3000.0, plate);
        let (mut frame, dem) = render(flat(), &scene);
        let drawn = draw_scene_plate(&mut frame.image, &scene, &dem).unwrap();
        assert!(drawn.north_arrow);
        let (eye, target) = (DVec3::from(scene.eye), DVec3::from(scene.target));
        let view = View::perspective(eye, target, scene.f, 0.01, 800, 600).unwrap();
        let (x0, y0, _) = view.project(target).unwrap();
        let (x1, y1, _) = view.project(target + DVec3::new(0.0, 10.0, 0.0)).unwrap();
        let length = (x1 - x0).hypot(y1 - y0);
        let north = [(x1 - x0) / length, (y1 - y0) / length];
        let measured = arrow_direction(&frame.image, [500, 800, 0, 300]);
        let off = angle_between(measured, north);
        assert!(
            off < 3.0,
            "heading {heading}: the arrow points {measured:?}, north is {north:?} ({off:.1} degrees off)"
        );
    }
}

#[test]
fn looking_north_along_the_line_of_sight_leaves_the_arrow_out() {
    let plate = Plate {
        north_arrow: true,
        ..Plate::default()
    };
    // Level, from the south: north runs along the line of sight.
    let scene = Scene {
        eye: [0.0, -3000.0, 500.0],
        ..scene_at(180.0, 3000.0, plate)
    };
    let (mut frame, dem) = render(flat(), &scene);
    let drawn = draw_scene_plate(&mut frame.image, &scene, &dem).unwrap();
    assert!(!drawn.north_arrow);
}

#[test]
fn the_map_s_scale_bar_spans_the_cells_of_a_dem_in_degrees_as_metres() {
    let mut dem = demray::dem::format::load(std::path::Path::new(BUNDLED)).unwrap();
    // Flat and whole, so that the hillshade under the plate is even (voids are black); its
    // cells stay 3" of arc.
    dem.heights.iter_mut().for_each(|h| *h = 1000.0);
    dem.valid = demray::dem::Mask::from_fn(dem.heights.len(), |_| true);
    let settings = MapSettings {
        pixels_per_cell: 0.5,
        shadows: MapShadows::None,
        ..MapSettings::default()
    };
    let map = render_map(&dem, &settings, &Cancel::never()).unwrap();
    let mut image = Image {
        width: map.width(),
        height: map.height(),
        pixels: map.shade.iter().map(|&s| [s, s, s, 255]).collect(),
    };
    let plate = Plate {
        scale_bar: true,
        ..Plate::default()
    };
    let drawn = draw_map_plate(&mut image, &plate, &dem, &map.camera, None);
    let labelled = drawn.scale_bar.expect("a scale bar");
    // 3" of longitude at the tile's middle, 42.5 degrees north, on a sphere of the Earth's
    // mean radius (the ellipsoid differs by 0.3 % there), two cells a pixel.
    let metres_per_cell = 6_371_008.8 * (3.0 / 3600.0f64).to_radians() * 42.5f64.to_radians().cos();
    let metres_per_pixel = 2.0 * metres_per_cell;
    let (w, h) = (image.width, image.height);
    let measured = bar_length(&image, [3, w / 2, h * 3 / 4, h - 3]) * metres_per_pixel;
    assert!(
        (measured - labelled).abs() < 0.02 * labelled,
        "the bar spans {measured:.0} m, labelled {labelled} m"
    );
    // And north is up: the tile has no rotation.
    let plate = Plate {
        north_arrow: true,
        ..Plate::default()
    };
    let mut image = Image {
        width: w,
        height: h,
        pixels: map.shade.iter().map(|&s| [s, s, s, 255]).collect(),
    };
    assert!(draw_map_plate(&mut image, &plate, &dem, &map.camera, None).north_arrow);
    let measured = arrow_direction(&image, [w / 2, w - 3, 3, h / 3]);
    assert!(angle_between(measured, [0.0, -1.0]) < 3.0, "{measured:?}");
}

#[test]
fn the_legend_spans_the_ramp_s_heights() {
    // A plane rising from 100 m in the south to 900 m in the north.
    let (w, h) = (201usize, 201usize);
    let heights = (0..w * h)
        .map(|i| 900.0 - 800.0 * (i / w) as f32 / (h - 1) as f32)
        .collect();
    let dem = Dem::from_heights(w, h, heights, [10.0, 10.0]);
    let plate = Plate {
        legend: true,
        ..Plate::default()
    };
    let mut scene = scene_at(200.0, 3000.0, plate);
    scene.material.texture = Texture::Elevation;
    scene.ramp = "viridis".to_owned();
    let (mut frame, dem) = render(dem, &scene);
    let drawn = draw_scene_plate(&mut frame.image, &scene, &dem).unwrap();
    let labels = drawn.legend.expect("a legend");
    assert_eq!(labels.first(), Some(&100.0), "{labels:?}");
    assert_eq!(labels.last(), Some(&900.0), "{labels:?}");
    assert!(labels.windows(2).all(|p| p[0] < p[1]), "{labels:?}");
    // The bar's ends are viridis's ends: yellow at the top (900 m), purple at the bottom.
    let image = &frame.image;
    // Within a pixel's step of the ramp: the bar's end rows are half a row from its ends.
    let near = |p: [u8; 4], c: [u8; 3]| (0..3).all(|k| (p[k] as i32 - c[k] as i32).abs() <= 8);
    let column = (400..800u32).find_map(|x| {
        let rows = |c: [u8; 3]| {
            (300..600u32).filter(move |&y| near(image.pixels[(y * 800 + x) as usize], c))
        };
        Some((
            rows([0xfd, 0xe7, 0x25]).min()?,
            rows([0x44, 0x01, 0x54]).max()?,
        ))
    });
    let (top, bottom) = column.expect("the legend's bar");
    assert!(
        (bottom as f64 - top as f64 - 0.3 * 600.0).abs() <= 3.0,
        "the bar runs from row {top} to {bottom}"
    );
}

#[test]
fn demray_hillshade_draws_the_plate_on_the_map() {
    let dir = scratch();
    let out = dir.path().join("plate_map.png");
    demray_ok(&[
        "hillshade",
        BUNDLED,
        "-o",
        out.to_str().unwrap(),
        "--scale",
        "0.5",
        "--ramp",
        "atlas",
        "--title",
        "Pyrenees",
        "--scale-bar",
        "--north-arrow",
        "--legend",
    ]);
    let png = image::open(&out).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (601, 601));
    // The title's ink at the top centre.
    let inked_top = (0..60)
        .flat_map(|y| (200..400).map(move |x| (x, y)))
        .filter(|&(x, y)| png.get_pixel(x, y).0.iter().all(|&c| c < 100))
        .count();
    assert!(inked_top > 100, "{inked_top} pixels of title");
}
