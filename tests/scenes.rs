//! Scenes with answers computed by hand: a lit plane, a wall's shadow, the eye overhead.

use std::sync::Arc;

use demray::dem::Dem;
use demray::pipeline::eye_pass::GBuffer;
use demray::pipeline::pixel_samples::sample_position;
use demray::pipeline::shade::{LightSpace, Material, Texture};
use demray::pipeline::shadow::{ShadowMask, ShadowMethod};
use demray::render::Renderer;
use demray::scene::{Light, Scene};

mod support;

fn flat(w: usize, h: usize, cell: f64) -> Dem {
    Dem::from_heights(w, h, vec![0.0; w * h], [cell, cell])
}

fn plain(ambient: f32, diffuse: f32, specular: f32) -> Material {
    Material {
        ambient: [ambient; 3],
        diffuse: [diffuse; 3],
        specular: [specular; 3],
        gloss: 10.0,
        texture: Texture::None,
    }
}

fn bundled_tile() -> Arc<Dem> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/N42E001.hgt");
    Arc::new(demray::dem::format::load(&path).expect("the bundled tile loads"))
}

/// A frame of `scene`, with the G-buffer and shadow mask it left.
fn render_decided(
    renderer: &mut Renderer,
    scene: &Scene,
) -> (demray::Frame, Arc<GBuffer>, Arc<ShadowMask>) {
    let frame = renderer
        .render(scene, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    let (gbuffer, mask) = renderer.last_mask().expect("a render leaves its mask");
    (frame, gbuffer, mask)
}

fn render(dem: Dem, scene: &Scene) -> (demray::Frame, Renderer) {
    let mut r = Renderer::new(Arc::new(dem));
    let frame = r
        .render(scene, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    (frame, r)
}

/// The pixels that show terrain all round them: the outline's take a share of the sky.
fn terrain_inside_the_outline(frame: &demray::Frame, renderer: &Renderer) -> Vec<[u8; 4]> {
    let (gbuffer, _) = renderer.last_mask().expect("a render leaves its mask");
    support::inside_the_outline(&gbuffer)
        .into_iter()
        .map(|i| frame.image.pixels[i])
        .collect()
}

/// A view of a level plane under a white point sun at `altitude` degrees, with ambient 0.1
/// and diffuse 0.6: its pixels are 0.1 + 0.6 sin(altitude), by hand.
fn lit_plane_view(altitude: f64) -> Scene {
    Scene {
        sun_radius: 0.0,
        size: [160, 90],
        eye: [-150.0, -400.0, 300.0],
        target: [0.0; 3],
        light: Light::Sun {
            azimuth: 135.0,
            altitude,
        },
        light_colour: [1.0; 3],
        material: plain(0.1, 0.6, 0.0),
        ..Scene::default()
    }
}

#[test]
fn a_flat_plane_shades_to_ambient_plus_diffuse_times_sin_altitude_everywhere() {
    for method in ShadowMethod::ALL {
        for (altitude, samples) in [(5.0f64, 1), (30.0, 1), (71.0, 1), (30.0, 2), (5.0, 3)] {
            let scene = Scene {
                shadows: method,
                light_space: LightSpace::Display,
                samples,
                ..lit_plane_view(altitude)
            };
            let (frame, renderer) = render(flat(64, 64, 10.0), &scene);
            let expected = (255.0 * (0.1 + 0.6 * altitude.to_radians().sin())).round() as u8;
            let terrain = terrain_inside_the_outline(&frame, &renderer);
            assert!(
                terrain.len() > 5000,
                "{method:?}: the plane fills too little of the image"
            );
            for p in terrain {
                assert!(
                    p[0].abs_diff(expected) <= 1,
                    "{method:?} at {altitude} deg, {samples} x {samples} samples: {p:?}, \
                     expected {expected}"
                );
            }
        }
    }
}

/// Slopes finer than a pixel: facets rising and falling by 0.3 of a cell in turn along both
/// axes, seen from straight above at 8 cells a pixel under a sun from the east at 60 degrees
/// (steeper than every facet: no cast shadow). A pixel shows the mean of the shading under
/// it, which is found here by integrating the surface's own normals over whole periods.
#[test]
fn slopes_finer_than_a_pixel_shade_to_their_mean_in_one_sample() {
    let (side, cell) = (129usize, 10.0);
    let heights = (0..side * side)
        .map(|i| 3.0 * ((i % side % 2) + (i / side % 2)) as f32)
        .collect();
    let dem = Dem::from_heights(side, side, heights, [cell, cell]);
    let altitude = 60f64.to_radians();
    let l = glam::DVec3::new(altitude.cos(), 0.0, altitude.sin());
    let surface = demray::pipeline::surface::Surface::fit(&dem);
    let steps = 64;
    let mut mean_cosine = 0.0;
    for j in 0..steps {
        for i in 0..steps {
            // Two periods around the centre, away from the fit's edges.
            let (u, v) = (
                62.0 + 4.0 * (i as f64 + 0.5) / steps as f64,
                62.0 + 4.0 * (j as f64 + 0.5) / steps as f64,
            );
            let (_, [gx, gy]) = surface.height_and_gradient(u, v);
            let n = glam::DVec3::new(-gx, -gy, 1.0).normalize();
            mean_cosine += n.dot(l).max(0.0) / (steps * steps) as f64;
        }
    }
    let expected = 255.0 * (0.1 + 0.8 * mean_cosine);
    let scene = Scene {
        sun_radius: 0.0,
        size: [32, 32],
        eye: [0.0, 0.0, 2560.0],
        target: [0.0; 3],
        light: Light::Sun {
            azimuth: 90.0,
            altitude: 60.0,
        },
        light_colour: [1.0; 3],
        material: plain(0.1, 0.8, 0.0),
        ..Scene::default()
    };
    let (frame, _) = render(dem.clone(), &scene);
    // The DEM spans the middle 16 x 16 pixels: its inner 12 x 12.
    let inner = |image: &demray::pipeline::shade::Image| -> Vec<f64> {
        (10..22)
            .flat_map(|y| (10..22).map(move |x| (x, y)))
            .map(|(x, y)| image.pixels[y * 32 + x][0] as f64)
            .collect()
    };
    for p in inner(&frame.image) {
        assert!(
            (p - expected).abs() <= 2.0,
            "a pixel of {p} where the slopes' mean shading is {expected:.1}"
        );
    }
    // One exact sample a pixel is a random draw from the facets instead.
    let exact = Scene {
        shadows: ShadowMethod::Exact,
        ..scene
    };
    let (point_sampled, _) = render(dem, &exact);
    let worst = inner(&point_sampled.image)
        .into_iter()
        .map(|p| (p - expected).abs())
        .fold(0.0, f64::max);
    assert!(
        worst > 10.0,
        "the point samples are within {worst} of the mean"
    );
}

#[test]
fn a_dem_too_large_for_the_vertex_budget_is_meshed_coarser_and_shades_the_same() {
    // A plane tilted 1 in 10 toward the east, 257 x 257 samples: 66,049 vertices at precision
    // 1 (or at 1e5, which alone would be refused) against a budget of 10,000.
    let (w, h) = (257, 257);
    let heights = (0..w * h).map(|i| -((i % w) as f32)).collect();
    let dem = Dem::from_heights(w, h, heights, [10.0, 10.0]);
    let scene = Scene {
        light_space: LightSpace::Display,
        ..lit_plane_view(30.0)
    };
    let mut r = Renderer::new(Arc::new(dem));
    r.set_vertex_budget(10_000);
    for precision in [1.0, 1e5] {
        let frame = r
            .render(
                &Scene {
                    precision,
                    ..scene.clone()
                },
                &demray::Cancel::never(),
                &mut |_| {},
            )
            .expect("renders within the budget");
        // At most 100 vertices a side: 99 x 99 cells of two triangles.
        let p = frame.stats.precision;
        assert!(p > 0.38 && p < 99.5 / 256.0, "precision {p}");
        assert_eq!(frame.stats.triangles, 2 * 99 * 99);
        // The plane's normal (0.1, 0, 1) / |.|; the sun at 135 / 30 degrees.
        let sun = glam::DVec3::new(
            135f64.to_radians().sin() * 30f64.to_radians().cos(),
            135f64.to_radians().cos() * 30f64.to_radians().cos(),
            30f64.to_radians().sin(),
        );
        let cosine = glam::DVec3::new(0.1, 0.0, 1.0).normalize().dot(sun);
        let expected = (255.0 * (0.1 + 0.6 * cosine)).round() as u8;
        let terrain: Vec<_> = frame.image.pixels.iter().filter(|p| p[0] == p[2]).collect();
        assert!(
            terrain.len() > 5000,
            "the plane fills too little of the image"
        );
        for px in terrain {
            assert!(px[0].abs_diff(expected) <= 1, "{px:?}, expected {expected}");
        }
    }
}

#[test]
fn specular_peaks_at_the_mirror_direction() {
    // Sun due north at 30 degrees; the eye sits on the reflected ray through the target, so
    // the centre pixel sees R . V = 1: ambient 0.1 + diffuse 0.6 * sin 30 + specular 0.2.
    let l = glam::DVec3::new(0.0, 30f64.to_radians().cos(), 30f64.to_radians().sin());
    let eye = glam::DVec3::new(0.0, -l.y, l.z) * 300.0;
    let scene = Scene {
        sun_radius: 0.0,
        size: [101, 101],
        eye: eye.to_array(),
        target: [0.0; 3],
        light: Light::Sun {
            azimuth: 0.0,
            altitude: 30.0,
        },
        light_colour: [1.0; 3],
        material: plain(0.1, 0.6, 0.2),
        light_space: LightSpace::Display,
        ..Scene::default()
    };
    let (frame, _) = render(flat(64, 64, 10.0), &scene);
    let centre = frame.image.pixels[50 * 101 + 50];
    assert!(centre[0].abs_diff(153) <= 1, "centre {centre:?}");
    let corner = frame.image.pixels[100 * 101 + 100];
    assert!(
        corner[0] < centre[0],
        "specular does not fall off: {corner:?}"
    );
}

/// A wall of height `h` along a north-south line, low ground to its east.
fn step(h: f32, cell: f64) -> (Dem, usize) {
    let (w, rows, wall) = (120, 40, 40);
    let heights = (0..w * rows)
        .map(|i| if i % w < wall { h } else { 0.0 })
        .collect();
    (Dem::from_heights(w, rows, heights, [cell, cell]), wall)
}

#[test]
fn a_step_casts_a_shadow_of_length_h_over_tan_altitude() {
    let (h, cell) = (100.0f32, 10.0);
    let methods = [
        ShadowMethod::Horizon,
        ShadowMethod::Hybrid,
        ShadowMethod::Indirect,
        ShadowMethod::Reference,
    ];
    // Every method at one sample a pixel, and the default at more: each sample, jittered
    // within its pixel, casts the same shadow (the last one's G-buffer and mask are read).
    let cases = [30.0f64, 45.0]
        .into_iter()
        .flat_map(|altitude| methods.map(|method| (altitude, method, 1)))
        .chain([
            (30.0, ShadowMethod::Horizon, 2),
            (45.0, ShadowMethod::Horizon, 3),
        ]);
    for (altitude, method, samples) in cases {
        let (dem, wall) = step(h, cell);
        // The top edge of the wall: the last column at full height.
        let top_x = (wall as f64 - 1.0 - (dem.width as f64 - 1.0) / 2.0) * cell;
        let scene = Scene {
            sun_radius: 0.0,
            size: [400, 200],
            eye: [0.0, 0.0, 2500.0],
            target: [0.0; 3],
            light: Light::Sun {
                azimuth: 270.0,
                altitude,
            },
            light_resolution: 4096,
            material: plain(0.1, 0.8, 0.0),
            shadows: method,
            samples,
            ..Scene::default()
        };
        let (_, renderer) = render(dem, &scene);
        let (gbuffer, mask) = renderer.last_mask().unwrap();
        // The farthest shadowed point on the low ground, along the sun's direction.
        let tip = gbuffer
            .texels
            .iter()
            .zip(&mask.sunlit)
            .filter_map(|(t, sunlit)| {
                t.as_ref()
                    .filter(|t| *sunlit < 0.5 && t.height.abs() < 5.0)
                    .map(|t| gbuffer.point(t).x)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let expected = top_x + h as f64 / altitude.to_radians().tan();
        assert!(
            (tip - expected).abs() <= cell,
            "{method:?} at {altitude}, {samples} x {samples}: tip {tip:.1}, expected \
                 {expected:.1}"
        );
    }
}

/// Seen from above at 1.25 cells a pixel, the shadow's tip crosses a row of pixels: each
/// pixel's grey says the share of it the sun reaches, which is the share of its width beyond
/// h / tan(a), wherever the tip falls within it; at 2 x 2, the mean of the shares of the
/// samples' regions. One exact sample at its centre says 0 or 1.
#[test]
fn a_shadow_s_edge_covers_its_pixels_by_their_share() {
    let (h, cell, altitude) = (100.0f32, 10.0, 45.0f64);
    let (dark, lit) = (
        0.1 * 255.0,
        (0.1 + 0.8 * altitude.to_radians().sin()) * 255.0,
    );
    let (dem, wall) = step(h, cell);
    let top_x = (wall as f64 - 1.0 - (dem.width as f64 - 1.0) / 2.0) * cell;
    let tip = top_x + h as f64 / altitude.to_radians().tan();
    // The default at one sample and at 2 x 2 must give the shares; the exact point sample
    // is there to show that it does not.
    let cases = [
        (ShadowMethod::Horizon, 1),
        (ShadowMethod::Horizon, 2),
        (ShadowMethod::Exact, 1),
    ];
    let mut worst = [0.0f64; 3];
    // Eye positions a fraction of a pixel apart, so that the tip falls across a pixel.
    for (k, offset) in [0.0, 3.1, 6.3, 9.4].into_iter().enumerate() {
        let eye_x = tip + offset;
        for (case, (method, samples)) in cases.into_iter().enumerate() {
            let scene = Scene {
                sun_radius: 0.0,
                size: [200, 100],
                eye: [eye_x, 0.0, 2500.0],
                target: [eye_x, 0.0, 0.0],
                light: Light::Sun {
                    azimuth: 270.0,
                    altitude,
                },
                light_colour: [1.0; 3],
                material: plain(0.1, 0.8, 0.0),
                shadows: method,
                samples,
                ..Scene::default()
            };
            let (frame, _) = render(dem.clone(), &scene);
            // 2500 m across 200 pixels, north up: the middle row, on the low ground from two
            // cells past the wall's foot.
            let width = 2500.0 / 200.0;
            let y = 50;
            for x in 0..200 {
                let centre = eye_x + (x as f64 + 0.5 - 100.0) * width;
                if centre - width / 2.0 < top_x + 2.0 * cell || centre > tip + 3.0 * width {
                    continue;
                }
                let share = (frame.image.pixels[y * 200 + x][0] as f64 - dark) / (lit - dark);
                // The mean over the samples of the share of each one's region, 1 / N of a
                // pixel wide about it, beyond the tip.
                let n = samples as f64;
                let expected = (0..samples * samples)
                    .map(|j| {
                        let u = sample_position(samples, j)[0];
                        let right = centre + (u - 0.5 + 0.5 / n) * width;
                        ((right - tip) / (width / n)).clamp(0.0, 1.0)
                    })
                    .sum::<f64>()
                    / (n * n);
                worst[case] = worst[case].max((share - expected).abs());
                assert!(
                    method == ShadowMethod::Exact || (share - expected).abs() <= 0.1,
                    "eye {k}, {samples} x {samples}: the pixel at {centre:.1} m takes \
                     {share:.2} of the sun, {expected:.2} of it lies beyond the tip at {tip:.1} m"
                );
            }
        }
    }
    assert!(worst[2] > 0.3, "worst errors {worst:?}");
}

/// A level plain's far edge seen against the sky lies across a row of pixels: each pixel
/// of that row is the terrain's colour and the sky's in the shares of it below and above the
/// edge, placed by projecting the edge through the view, at one sample a pixel and at 2 x 2.
#[test]
fn the_terrain_s_outline_covers_its_pixels_by_their_share() {
    let dem = flat(400, 100, 10.0);
    let far_edge = (dem.height as f64 - 1.0) / 2.0 * 10.0;
    let eyes = [40.0, 43.0, 46.5, 50.0].into_iter().enumerate();
    for ((k, eye_z), samples) in eyes.flat_map(|eye| [(eye, 1), (eye, 2)]) {
        let scene = Scene {
            samples,
            sun_radius: 0.0,
            size: [160, 90],
            eye: [0.0, -600.0, eye_z],
            // Short of the edge, which then lies above the image's centre.
            target: [0.0, far_edge - 300.0, 0.0],
            light: Light::Sun {
                azimuth: 180.0,
                altitude: 40.0,
            },
            light_colour: [1.0; 3],
            material: plain(0.1, 0.8, 0.0),
            ..Scene::default()
        };
        let view = demray::render::eye_view(&scene, 160, 90).unwrap();
        let (frame, _) = render(dem.clone(), &scene);
        let green = |x: usize, y: usize| frame.image.pixels[y * 160 + x][1] as f64;
        // The edge runs level across the image, square to the line of sight.
        let (_, edge_y, _) = view.project(glam::DVec3::new(0.0, far_edge, 0.0)).unwrap();
        for x in [40, 80, 120] {
            let row = edge_y.floor() as usize;
            let expected = row as f64 + 1.0 - edge_y;
            let (sky, ground) = (green(x, row - 2), green(x, row + 2));
            let share = (green(x, row) - sky) / (ground - sky);
            assert!(
                (share - expected).abs() <= 0.1,
                "eye {k}, {samples} x {samples}, column {x}: the edge at row {edge_y:.2} leaves {expected:.2} of \
                 pixel row {row} to the terrain; it shows {share:.2} ({sky} sky, {ground} ground)"
            );
        }
    }
}

#[test]
fn the_eye_straight_above_the_target_renders_north_up() {
    // A ramp rising to the north: seen from straight above, the top of the image is higher.
    let (w, h) = (50, 50);
    let heights = (0..w * h).map(|i| ((h - i / w) * 4) as f32).collect();
    let dem = Dem::from_heights(w, h, heights, [10.0, 10.0]);
    let scene = Scene {
        size: [64, 64],
        eye: [0.0, 0.0, 700.0],
        target: [0.0, 0.0, 100.0],
        shadows: ShadowMethod::None,
        ..Scene::default()
    };
    let (frame, renderer) = render(dem, &scene);
    assert!(frame.stats.terrain_pixels > 1000);
    let (gbuffer, _) = renderer.last_mask().unwrap();
    let height_at = |x: usize, y: usize| gbuffer.texels[y * 64 + x].unwrap().height;
    assert!(height_at(32, 10) > height_at(32, 54) + 20.0);
}

/// The step of `step(50.0, 10.0)` and a small view of it from the south.
fn step_in_view() -> (Dem, Scene) {
    let (dem, _) = step(50.0, 10.0);
    let scene = Scene {
        size: [120, 80],
        eye: [0.0, -900.0, 700.0],
        target: [0.0; 3],
        ..Scene::default()
    };
    (dem, scene)
}

#[test]
fn stages_are_reused_when_their_inputs_do_not_change() {
    let (dem, scene) = step_in_view();
    let mut r = Renderer::new(Arc::new(dem));
    let first = r
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert!(first.stats.ran().contains(&"horizon"));
    // The stages run in the order the progress bars take them in.
    let order: Vec<usize> = first
        .stats
        .stages
        .iter()
        .map(|t| {
            demray::Stage::ALL
                .iter()
                .position(|s| *s == t.stage)
                .unwrap()
        })
        .collect();
    assert!(order.is_sorted(), "{:?}", first.stats.stages);
    let mut material = scene.clone();
    material.material.diffuse = [0.5; 3];
    let shaded = r
        .render(&material, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert_eq!(shaded.stats.ran(), vec!["shading", "resolve"]);
    let mut light = material.clone();
    light.light = Light::Sun {
        azimuth: 100.0,
        altitude: 20.0,
    };
    let relit = r
        .render(&light, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert_eq!(
        relit.stats.ran(),
        vec![
            "horizon",
            "shadows",
            "footprint_shadows",
            "shading",
            "resolve"
        ]
    );
    let mut moved = light.clone();
    moved.eye[0] += 10.0;
    let seen = r
        .render(&moved, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert_eq!(
        seen.stats.ran(),
        vec![
            "eye_pass",
            "gbuffer",
            "colours",
            "shadows",
            "footprint_normals",
            "footprint_shadows",
            "shading",
            "outline",
            "resolve"
        ]
    );
    // A benchmark's full frame reruns every stage that a move of the eye or the light does.
    r.forget_frame();
    let full = r
        .render(&moved, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    for stage in seen.stats.ran().into_iter().chain(relit.stats.ran()) {
        assert!(
            full.stats.ran().contains(&stage),
            "{stage} after forget_frame"
        );
    }
    // What was reused makes the pictures of a renderer that saw none of the scenes before.
    for (scene, frame) in [(&light, &relit), (&moved, &seen)] {
        let fresh = Renderer::new(r.dem().clone())
            .render(scene, &demray::Cancel::never(), &mut |_| {})
            .unwrap();
        assert_eq!(frame.image.pixels, fresh.image.pixels);
    }
}

#[test]
fn the_maximum_mipmap_is_made_at_load_and_read_at_any_exaggeration_of_its_sign() {
    let (dem, scene) = step_in_view();
    let dem = Arc::new(dem);
    let scene = Scene {
        shadows: ShadowMethod::Exact,
        ..scene
    };
    let never = demray::Cancel::never();
    let mut r = Renderer::new(dem.clone());
    let first = r.render(&scene, &never, &mut |_| {}).unwrap();
    assert!(first.stats.ran().starts_with(&["surface", "pyramid"]));
    let taller = Scene {
        exaggeration: 2.5,
        ..scene.clone()
    };
    let frame = r.render(&taller, &never, &mut |_| {}).unwrap();
    assert!(!frame.stats.ran().contains(&"pyramid"));
    // The same picture as a renderer that never saw the first exaggeration.
    let fresh = Renderer::new(dem.clone())
        .render(&taller, &never, &mut |_| {})
        .unwrap();
    assert_eq!(frame.image.pixels, fresh.image.pixels);
    assert_ne!(frame.image.pixels, first.image.pixels);
    // Upside down, the highest samples are the lowest: a pyramid of its own.
    let inverted = Scene {
        exaggeration: -1.0,
        ..scene.clone()
    };
    let frame = r.render(&inverted, &never, &mut |_| {}).unwrap();
    assert!(frame.stats.ran().contains(&"pyramid"));
}

#[test]
fn renderers_sharing_a_load_count_its_products_once() {
    let (dem, scene) = step_in_view();
    let never = demray::Cancel::never();
    let mut full = Renderer::new(Arc::new(dem));
    let mut preview = full.sharing_load();
    full.render(&scene, &never, &mut |_| {}).unwrap();
    let coarse = Scene {
        precision: 0.5,
        ..scene.clone()
    };
    preview.render(&coarse, &never, &mut |_| {}).unwrap();
    let bytes = |m: &demray::render::MemoryUse, stage: demray::Stage| {
        m.stages
            .iter()
            .find(|(s, _)| *s == stage)
            .map_or(0, |s| s.1)
    };
    let (own, theirs, both) = (
        full.memory_use(),
        preview.memory_use(),
        full.memory_use_with(&preview),
    );
    for stage in [demray::Stage::Surface, demray::Stage::Pyramid] {
        assert!(bytes(&own, stage) > 0);
        assert_eq!(bytes(&both, stage), bytes(&own, stage), "{stage:?}");
    }
    // Each made its own mesh.
    let mesh = demray::Stage::Mesh;
    assert_eq!(bytes(&both, mesh), bytes(&own, mesh) + bytes(&theirs, mesh));
    assert!(bytes(&theirs, mesh) > 0);
}

#[test]
fn cancelling_stops_a_render() {
    let (dem, _) = step(50.0, 10.0);
    let mut r = Renderer::new(Arc::new(dem));
    let cancel = demray::Cancel::new();
    cancel.cancel();
    let err = r.render(&Scene::default(), &cancel, &mut |_| {}).err();
    assert_eq!(err, Some(demray::RenderError::Cancelled));
}

#[test]
fn the_default_decides_like_the_exact_reference_on_the_bundled_tile() {
    let dem = bundled_tile();
    let mut renderer = Renderer::new(dem.clone());
    for altitude in [10.0, 25.0, 45.0] {
        let scene = Scene {
            sun_radius: 0.0,
            size: [480, 270],
            light: Light::Sun {
                azimuth: 315.0,
                altitude,
            },
            ..Scene::for_dem(&dem)
        };
        assert_eq!(scene.shadows, ShadowMethod::Horizon);
        let mut decide = |shadows| {
            let (frame, gbuffer, mask) = render_decided(
                &mut renderer,
                &Scene {
                    shadows,
                    ..scene.clone()
                },
            );
            (frame.stats, gbuffer, mask)
        };
        let (stats, gbuffer, mask) = decide(scene.shadows);
        let (_, ref_gbuffer, ref_mask) = decide(ShadowMethod::Reference);
        let differ =
            demray::measure::evaluate::decision_error((&gbuffer, &mask), (&ref_gbuffer, &ref_mask));
        eprintln!(
            "sun at {altitude}: {:.3} % differ, {} pixels decided by rays of {}",
            differ * 100.0,
            stats.ray_pixels,
            stats.terrain_pixels
        );
        assert!(
            differ <= 0.005,
            "sun at {altitude}: {:.3} % of the terrain decided differently",
            differ * 100.0
        );
        // The sweep decides most pixels itself: exact rays only near shadow edges.
        assert!(
            stats.ray_pixels * 4 < stats.terrain_pixels,
            "sun at {altitude}: {} pixels decided by rays of {}",
            stats.ray_pixels,
            stats.terrain_pixels
        );
    }
}

/// The exact method casts its rays against the DEM's own samples: where the mesh holds every
/// sample it sees and decides as the reference over that mesh, for a sun, a sun's disc and
/// a point light; where the mesh is coarser its picture does not change.
#[test]
fn the_exact_method_is_the_reference_at_the_dems_own_resolution() {
    let dem = bundled_tile();
    let base = Scene {
        size: [320, 180],
        ..Scene::for_dem(&dem)
    };
    let lights = [
        (0.0, base.light),
        (0.27, base.light),
        (
            0.0,
            Light::Point {
                position: [base.target[0], base.target[1], 6000.0],
            },
        ),
    ];
    let mut renderer = Renderer::new(dem.clone());
    for (sun_radius, light) in lights {
        let scene = Scene {
            sun_radius,
            light,
            ..base.clone()
        };
        let exact = Scene {
            shadows: ShadowMethod::Exact,
            ..scene.clone()
        };
        let reference = Scene {
            shadows: ShadowMethod::Reference,
            ..scene.clone()
        };
        let (exact_frame, exact_g, exact_mask) = render_decided(&mut renderer, &exact);
        let (ref_frame, ref_g, ref_mask) = render_decided(&mut renderer, &reference);
        assert_eq!(exact_frame.stats.precision, 1.0);
        let seen_by_one = exact_g
            .texels
            .iter()
            .zip(&ref_g.texels)
            .filter(|(a, b)| a.is_some() != b.is_some())
            .count();
        let differ =
            demray::measure::evaluate::decision_error((&exact_g, &exact_mask), (&ref_g, &ref_mask));
        let pixels = exact_g.texels.len();
        eprintln!(
            "{:?}, sun radius {sun_radius}: {seen_by_one} pixels seen by one, {:.4} % decided differently",
            scene.light,
            differ * 100.0
        );
        assert!(exact_g.terrain_pixels > pixels / 2);
        assert!(seen_by_one * 10_000 <= pixels, "{seen_by_one} of {pixels}");
        assert!(differ <= 1e-3, "{:.4} %", differ * 100.0);
        let changed = exact_frame
            .image
            .pixels
            .iter()
            .zip(&ref_frame.image.pixels)
            .filter(|(a, b)| a.iter().zip(*b).any(|(x, y)| x.abs_diff(*y) > 2))
            .count();
        assert!(
            changed * 1000 <= pixels,
            "{changed} of {pixels} pixels changed"
        );
    }

    // A mesh of a tenth of the samples on a side moves the reference, not the exact method.
    let mut coarse = Renderer::new(dem.clone());
    coarse.set_vertex_budget(120 * 120);
    let exact = Scene {
        shadows: ShadowMethod::Exact,
        ..base.clone()
    };
    let reference = Scene {
        shadows: ShadowMethod::Reference,
        ..base.clone()
    };
    let (fine_frame, ..) = render_decided(&mut renderer, &exact);
    let (coarse_frame, ..) = render_decided(&mut coarse, &exact);
    let (coarse_ref, ..) = render_decided(&mut coarse, &reference);
    assert!(coarse_ref.stats.precision < 0.11);
    assert!(fine_frame.image.pixels == coarse_frame.image.pixels);
    assert!(coarse_ref.image.pixels != coarse_frame.image.pixels);
}

/// The default method on a DEM over the vertex budget: its rays from the eye meet the
/// samples, a sweep over the coarser mesh decides where a cell's corners agree, and rays
/// against the samples where they do not (a sun's disc by bisection of its horizon). Under a
/// point sun and the real one it sees what the exact method sees and decides within 0.5 %
/// as it does, with a sweep over half the samples on a side: the shadows of the detail the
/// mesh leaves out are what it misses.
#[test]
fn beyond_the_vertex_budget_the_default_decides_as_the_exact_method() {
    let dem = bundled_tile();
    let mut renderer = Renderer::new(dem.clone());
    // Half the samples on a side: the sweep's mesh at precision 0.5.
    renderer.set_vertex_budget(600 * 600);
    for sun_radius in [0.0, 0.27] {
        let scene = Scene {
            size: [640, 360],
            sun_radius,
            ..Scene::for_dem(&dem)
        };
        let mut render = |shadows| {
            let (frame, gbuffer, mask) = render_decided(
                &mut renderer,
                &Scene {
                    shadows,
                    ..scene.clone()
                },
            );
            (frame.stats, gbuffer, mask)
        };
        let (stats, gbuffer, mask) = render(ShadowMethod::Horizon);
        let (_, exact_g, exact_mask) = render(ShadowMethod::Exact);
        assert!(
            stats.rays_meet_samples && stats.precision <= 0.5,
            "{stats:?}"
        );
        // The same points seen: the rays from the eye are the exact method's own.
        assert!(gbuffer.texels == exact_g.texels);
        let differ =
            demray::measure::evaluate::decision_error((&gbuffer, &mask), (&exact_g, &exact_mask));
        let share_error = mask
            .sunlit
            .iter()
            .zip(&exact_mask.sunlit)
            .map(|(a, b)| (a - b).abs() as f64)
            .sum::<f64>()
            / gbuffer.terrain_pixels as f64;
        eprintln!(
            "sun radius {sun_radius}: {:.4} % decided differently, mean share error {share_error:.5}, {} of {} pixels by rays",
            differ * 100.0,
            stats.ray_pixels,
            stats.terrain_pixels
        );
        assert!(differ <= 5e-3, "{:.4} %", differ * 100.0);
        assert!(share_error <= 5e-3, "{share_error}");
        assert!(stats.ray_pixels * 5 < stats.terrain_pixels);
    }
}

/// Only terrain between a seen point and the light can shadow it: the light pass draws just
/// the part of the light's view that the seen points fall on. On a close view of the bundled
/// tile that is a fraction of the samples, and every pixel is decided as with the whole view;
/// zooming in keeps to that part and reuses the pass; a point light's cube faces that no seen
/// point falls on are not drawn at all.
#[test]
fn the_light_pass_draws_only_what_the_eye_sees() {
    let dem = bundled_tile();
    let mut renderer = Renderer::new(dem.clone());
    let whole = Scene {
        size: [320, 180],
        ..Scene::for_dem(&dem)
    };
    let target = glam::DVec3::from(whole.target);
    let close = Scene {
        eye: (target + (glam::DVec3::from(whole.eye) - target) * 0.25).to_array(),
        ..whole.clone()
    };
    let above = Scene {
        light: Light::Point {
            position: (target + glam::DVec3::Z * 3000.0).to_array(),
        },
        ..close.clone()
    };
    for (name, scene) in [("close view", &close), ("point light", &above)] {
        for shadows in [ShadowMethod::Hybrid, ShadowMethod::Indirect] {
            let scene = Scene {
                shadows,
                ..scene.clone()
            };
            let mut decide = |focus| {
                renderer.set_light_focus(focus);
                let frame = renderer
                    .render(&scene, &demray::Cancel::never(), &mut |_| {})
                    .unwrap();
                let (gbuffer, mask) = renderer.last_mask().unwrap();
                (frame.stats, gbuffer, mask)
            };
            let (all, all_gbuffer, all_mask) = decide(false);
            let (cut, gbuffer, mask) = decide(true);
            let differ = demray::measure::evaluate::decision_error(
                (&gbuffer, &mask),
                (&all_gbuffer, &all_mask),
            );
            eprintln!(
                "{name}, {shadows:?}: {} of {} samples, {:.4} % differ",
                cut.light_samples,
                all.light_samples,
                differ * 100.0
            );
            assert_eq!(all.light_samples, cut.light_samples_uncut);
            assert!(
                cut.light_samples * 3 < all.light_samples * 2,
                "{name}, {shadows:?}: {} of {} samples drawn",
                cut.light_samples,
                all.light_samples
            );
            assert!(
                differ < 1e-4,
                "{name}, {shadows:?}: {:.4} % differ",
                differ * 100.0
            );
        }
    }
    renderer.set_light_focus(true);
    let hybrid = Scene {
        shadows: ShadowMethod::Hybrid,
        ..close.clone()
    };
    renderer
        .render(&hybrid, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    // Zooming in from the same eye sees a part of what was seen.
    let zoomed = Scene {
        f: hybrid.f * 1.3,
        ..hybrid.clone()
    };
    let frame = renderer
        .render(&zoomed, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    // The windows are found again; the pass drawn for the wider view holds them and is kept.
    assert_eq!(
        frame.stats.ran(),
        vec![
            "eye_pass",
            "gbuffer",
            "colours",
            "light_focus",
            "shadows",
            "footprint_normals",
            "shading",
            "outline",
            "resolve"
        ]
    );
}

#[test]
fn in_linear_light_a_flat_plane_encodes_ambient_plus_diffuse_times_sin_altitude_as_srgb() {
    let altitude = 30.0f64;
    for (exposure, samples) in [(0.0f32, 1), (-1.0, 2)] {
        let scene = Scene {
            light_space: LightSpace::Linear,
            exposure,
            samples,
            ..lit_plane_view(altitude)
        };
        let (frame, _) = render(flat(64, 64, 10.0), &scene);
        assert_eq!((frame.image.width, frame.image.height), (160, 90));
        let linear = (0.1 + 0.6 * altitude.to_radians().sin()) * 2f64.powf(exposure as f64);
        let expected = (255.0 * (1.055 * linear.powf(1.0 / 2.4) - 0.055)).round() as u8;
        let terrain: Vec<_> = frame.image.pixels.iter().filter(|p| p[0] == p[2]).collect();
        assert!(terrain.len() > 5000);
        for p in terrain {
            assert!(
                p[0].abs_diff(expected) <= 1,
                "exposure {exposure}, {samples} samples: {p:?}, expected {expected}"
            );
        }
    }
}

/// The share of the sun in view along the low ground east of a 100 m step on a 5 m grid,
/// by ground distance from the step's top edge, seen from straight above the penumbra at
/// under a metre a pixel, away from the grid's north and south edges (where a ray across the
/// disc can leave the grid sideways and see nothing).
fn penumbra(method: ShadowMethod, altitude: f64, radius: f64) -> (f64, f64, Vec<(f64, f32)>) {
    let (h, cell) = (100.0f32, 5.0);
    let (dem, wall) = step(h, cell);
    let top_x = (wall as f64 - 1.0 - (dem.width as f64 - 1.0) / 2.0) * cell;
    let scene = Scene {
        size: [400, 200],
        eye: [top_x + 150.0, 0.0, 300.0],
        target: [top_x + 150.0, 0.0, 0.0],
        light: Light::Sun {
            azimuth: 270.0,
            altitude,
        },
        sun_radius: radius,
        material: plain(0.1, 0.8, 0.0),
        shadows: method,
        ..Scene::default()
    };
    let (_, renderer) = render(dem, &scene);
    let (gbuffer, mask) = renderer.last_mask().unwrap();
    let ground = gbuffer
        .texels
        .iter()
        .zip(&mask.sunlit)
        .filter_map(|(t, share)| {
            let t = t.as_ref().filter(|t| t.height.abs() < 1.0)?;
            let p = gbuffer.point(t);
            (p.x > top_x + 2.0 * cell && p.y.abs() < 60.0).then_some((p.x - top_x, *share))
        })
        .collect();
    (h as f64, cell, ground)
}

/// Where a penumbra's light arrives across the ground: the mean and standard deviation of the
/// distribution whose cumulative share is the mean share of the sun in view, by metre.
fn arrival(ground: &[(f64, f32)]) -> (f64, f64) {
    let end = ground.iter().map(|g| g.0).fold(0.0, f64::max).ceil() as usize;
    let mut bins = vec![(0.0f64, 0usize); end + 1];
    for (x, share) in ground {
        let bin = &mut bins[*x as usize];
        *bin = (bin.0 + *share as f64, bin.1 + 1);
    }
    let cumulative: Vec<(f64, f64)> = bins
        .iter()
        .enumerate()
        .filter(|(_, b)| b.1 > 0)
        .map(|(x, b)| (x as f64 + 0.5, b.0 / b.1 as f64))
        .collect();
    let density: Vec<(f64, f64)> = cumulative
        .windows(2)
        .map(|w| (0.5 * (w[0].0 + w[1].0), w[1].1 - w[0].1))
        .collect();
    let total: f64 = density.iter().map(|d| d.1).sum();
    let mean = density.iter().map(|(x, p)| x * p).sum::<f64>() / total;
    let variance = density
        .iter()
        .map(|(x, p)| (x - mean).powi(2) * p)
        .sum::<f64>()
        / total;
    (mean, variance.sqrt())
}

/// A sun of angular radius r at altitude a over a step of height h: the disc's horizon (the
/// step's top edge) sweeps across it from h / tan(a + r) to h / tan(a - r) from the top, a
/// penumbra about h x 2r / sin^2(a) wide, centred where a point sun's shadow ends, h / tan(a).
/// A straight horizon crossing a disc at a steady pace lets its light arrive as a semicircle
/// is spread, whose standard deviation is a quarter of its width. Both methods must give
/// these within a cell; the sweep, whose share is the disc's exact segment, must also start
/// and end the penumbra within a cell of where the disc's edges meet the step's top.
#[test]
fn a_soft_sun_s_penumbra_is_h_times_its_diameter_over_sin_squared_altitude_wide() {
    let radius = 3.0f64;
    for altitude in [30.0f64, 45.0] {
        for method in [ShadowMethod::Horizon, ShadowMethod::Reference] {
            let (h, cell, ground) = penumbra(method, altitude, radius);
            let (a, r) = (altitude.to_radians(), radius.to_radians());
            let width = h * 2.0 * r / a.sin().powi(2);
            let (mean, sd) = arrival(&ground);
            let partly = ground.iter().filter(|(_, s)| *s > 0.0 && *s < 1.0);
            let (start, end) = partly.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), g| {
                (lo.min(g.0), hi.max(g.0))
            });
            eprintln!(
                "{method:?} at {altitude}: penumbra {start:.1} to {end:.1} m; light arriving \
                 {mean:.1} m +- {sd:.1} m, 4 sd = {:.1} m wide; h x diameter / sin^2(altitude) \
                 {width:.1} m centred at {:.1} m",
                4.0 * sd,
                h / a.tan()
            );
            assert!(
                (4.0 * sd - width).abs() <= cell,
                "{method:?} at {altitude}: {:.1} m wide, expected {width:.1}",
                4.0 * sd
            );
            assert!(
                (mean - h / a.tan()).abs() <= cell,
                "{method:?} at {altitude}: centred at {mean:.1} m, expected {:.1}",
                h / a.tan()
            );
            if method == ShadowMethod::Horizon {
                let (first, last) = (h / (a + r).tan(), h / (a - r).tan());
                assert!(
                    (start - first).abs() <= cell && (end - last).abs() <= cell,
                    "{method:?} at {altitude}: {start:.1} to {end:.1} m, expected {first:.1} to \
                     {last:.1}"
                );
            }
            assert!(ground.iter().all(|(_, s)| (0.0..=1.0).contains(s)));
        }
    }
}

#[test]
fn a_point_sun_casts_only_full_light_and_full_shadow() {
    for method in [ShadowMethod::Horizon, ShadowMethod::Reference] {
        let (_, _, ground) = penumbra(method, 30.0, 0.0);
        assert!(
            ground.iter().all(|(_, s)| *s == 0.0 || *s == 1.0),
            "{method:?}"
        );
        assert!(ground.iter().any(|(_, s)| *s == 0.0) && ground.iter().any(|(_, s)| *s == 1.0));
    }
}

#[test]
fn no_haze_runs_no_air_and_haze_taken_away_gives_the_same_pixels_back() {
    let (dem, scene) = step_in_view();
    let mut r = Renderer::new(Arc::new(dem));
    let mut draw = |scene: &Scene| {
        r.render(scene, &demray::Cancel::never(), &mut |_| {})
            .unwrap()
    };
    let clear = draw(&scene);
    assert!(!clear.stats.ran().contains(&"haze"));
    let hazy = draw(&Scene {
        haze: 5.0,
        ..scene.clone()
    });
    assert_eq!(hazy.stats.ran(), vec!["shading", "haze", "resolve"]);
    assert_ne!(hazy.image, clear.image);
    assert!(hazy.image.pixels.iter().all(|p| p[3] == 255));
    assert_eq!(draw(&scene).image, clear.image);
}

#[test]
fn haze_veils_far_terrain_toward_the_sky_and_a_low_sun_warms_the_light() {
    let dem = flat(400, 400, 100.0);
    let scene = Scene {
        size: [200, 120],
        eye: [0.0, -20_000.0, 300.0],
        target: [0.0, 0.0, 0.0],
        material: plain(0.1, 0.6, 0.0),
        light_colour: [1.0; 3],
        shadows: ShadowMethod::None,
        haze: 10.0,
        ..Scene::default()
    };
    let (frame, renderer) = render(dem, &scene);
    let (gbuffer, _) = renderer.last_mask().unwrap();
    let w = 200;
    // Near the bottom of the image the ground is close; up toward the horizon it is far.
    let column: Vec<(usize, [u8; 4])> = (0..120)
        .filter(|y| gbuffer.texels[y * w + 100].is_some())
        .map(|y| (y, frame.image.pixels[y * w + 100]))
        .collect();
    let (near, far) = (column.last().unwrap().1, column.first().unwrap().1);
    let sky = frame.image.pixels[100];
    let distance = |a: [u8; 4], b: [u8; 4]| (0..3).map(|k| a[k].abs_diff(b[k]) as u32).sum::<u32>();
    assert!(
        distance(far, sky) < distance(near, sky),
        "far {far:?}, near {near:?}, sky {sky:?}"
    );
    let low = Scene {
        light: Light::Sun {
            azimuth: 0.0,
            altitude: 3.0,
        },
        eye: [0.0, -2_000.0, 300.0],
        ..scene.clone()
    };
    let (frame, _) = render(flat(400, 400, 100.0), &low);
    let ground = frame.image.pixels[119 * w + 100];
    assert!(
        ground[0] > ground[2],
        "a low sun lights the ground warm: {ground:?}"
    );
}

#[test]
fn water_reflects_more_of_the_sky_at_grazing_angles() {
    let scene = Scene {
        size: [160, 120],
        eye: [0.0, -500.0, 200.0],
        target: [0.0; 3],
        water_level: Some(1.0),
        shadows: ShadowMethod::None,
        ..Scene::default()
    };
    let (frame, renderer) = render(flat(100, 100, 10.0), &scene);
    let (gbuffer, _) = renderer.last_mask().unwrap();
    let brightness = |y: usize| {
        let p = frame.image.pixels[y * 160 + 80];
        p[0] as u32 + p[1] as u32 + p[2] as u32
    };
    let rows: Vec<usize> = (0..120)
        .filter(|y| gbuffer.texels[y * 160 + 80].is_some())
        .collect();
    let (far, near) = (rows[0], rows[rows.len() - 1]);
    assert!(
        brightness(far) > brightness(near) + 30,
        "far {} near {}",
        brightness(far),
        brightness(near)
    );
    let dry = render(
        flat(100, 100, 10.0),
        &Scene {
            water_level: Some(-1.0),
            ..scene.clone()
        },
    )
    .0;
    assert_ne!(dry.image, frame.image, "ground above the level is land");
}

#[test]
fn more_samples_than_allowed_are_refused_with_the_reason_and_many_cost_no_larger_image() {
    let mut r = Renderer::new(Arc::new(flat(8, 8, 10.0)));
    let scene = Scene {
        size: [64, 36],
        samples: demray::scene::MAX_SAMPLES + 1,
        ..Scene::default()
    };
    let err = r
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("1 to 16 along each side"), "{err}");
    // The samples are rendered one after another at the image's size: the G-buffer is the
    // image's, however many a pixel takes.
    let frame = r
        .render(
            &Scene {
                samples: 3,
                ..scene
            },
            &demray::Cancel::never(),
            &mut |_| {},
        )
        .unwrap();
    let (gbuffer, _) = r.last_mask().unwrap();
    assert_eq!((gbuffer.width, gbuffer.height), (64, 36));
    assert_eq!((frame.stats.width, frame.stats.samples), (64, 3));
}

#[test]
fn sky_light_leaves_an_open_plane_as_it_was_and_darkens_the_foot_of_a_wall() {
    // A plane sees the whole sky (a sky-view factor of 1), so sky light changes nothing.
    let plane = Scene {
        size: [160, 90],
        eye: [-150.0, -400.0, 300.0],
        target: [0.0; 3],
        material: plain(0.3, 0.5, 0.0),
        ..Scene::default()
    };
    let (open, _) = render(flat(64, 64, 10.0), &plane);
    let (lit_by_sky, _) = render(
        flat(64, 64, 10.0),
        &Scene {
            sky_light: 1.0,
            ..plane.clone()
        },
    );
    assert!(open.image.pixels == lit_by_sky.image.pixels);

    // Beside a 100 m wall, the ground sees less of the sky: its ambient light drops, never
    // rises, and the sun's part is unchanged where the wall casts no shadow.
    let (dem, _) = step(100.0, 10.0);
    let scene = Scene {
        size: [240, 120],
        eye: [300.0, -900.0, 600.0],
        target: [0.0; 3],
        light: Light::Sun {
            azimuth: 90.0,
            altitude: 30.0,
        },
        material: plain(0.4, 0.4, 0.0),
        ..Scene::default()
    };
    let mut renderer = Renderer::new(Arc::new(dem));
    let never = demray::Cancel::never();
    let without = renderer.render(&scene, &never, &mut |_| {}).unwrap();
    let with_sky = Scene {
        sky_light: 1.0,
        ..scene.clone()
    };
    let with = renderer.render(&with_sky, &never, &mut |_| {}).unwrap();
    assert!(with.stats.ran().contains(&"sky_light"));
    let (mut darker, mut brighter) = (0, 0);
    for (a, b) in without.image.pixels.iter().zip(&with.image.pixels) {
        darker += (b[0] < a[0]) as usize;
        brighter += (b[0] > a[0]) as usize;
    }
    assert!(darker > 1000, "{darker} pixels darker");
    assert_eq!(brighter, 0);
    // The sky-view factor depends on the DEM alone: a sun move reuses it.
    let moved = Scene {
        light: Light::Sun {
            azimuth: 100.0,
            altitude: 30.0,
        },
        ..with_sky
    };
    let frame = renderer.render(&moved, &never, &mut |_| {}).unwrap();
    assert!(!frame.stats.ran().contains(&"sky_light"));
}
