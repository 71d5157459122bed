//! Scenes with answers computed by hand: a lit plane, a wall's shadow, the eye overhead.

use std::sync::Arc;

use demray::dem::Dem;
use demray::renderer::Renderer;
use demray::scene::{Light, Scene};
use demray::shade::{Material, Texture};
use demray::shadow::ShadowMethod;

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

fn render(dem: Dem, scene: &Scene) -> (demray::Frame, Renderer) {
    let mut r = Renderer::new(Arc::new(dem));
    let frame = r
        .render(scene, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    (frame, r)
}

#[test]
fn a_flat_plane_shades_to_ambient_plus_diffuse_times_sin_altitude_everywhere() {
    for method in ShadowMethod::ALL {
        for altitude in [5.0f64, 30.0, 71.0] {
            let scene = Scene {
                size: [160, 90],
                eye: [-150.0, -400.0, 300.0],
                target: [0.0; 3],
                light: Light::Sun {
                    azimuth: 135.0,
                    altitude,
                },
                light_colour: [1.0; 3],
                material: plain(0.1, 0.6, 0.0),
                shadows: method,
                ..Scene::default()
            };
            let (frame, _) = render(flat(64, 64, 10.0), &scene);
            let expected = (255.0 * (0.1 + 0.6 * altitude.to_radians().sin())).round() as u8;
            let terrain: Vec<_> = frame.image.pixels.iter().filter(|p| p[0] == p[2]).collect();
            assert!(
                terrain.len() > 5000,
                "{method:?}: the plane fills too little of the image"
            );
            for p in terrain {
                assert!(
                    p[0].abs_diff(expected) <= 1,
                    "{method:?} at {altitude} deg: {p:?}, expected {expected}"
                );
            }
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
        size: [101, 101],
        eye: eye.to_array(),
        target: [0.0; 3],
        light: Light::Sun {
            azimuth: 0.0,
            altitude: 30.0,
        },
        light_colour: [1.0; 3],
        material: plain(0.1, 0.6, 0.2),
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
    for altitude in [30.0f64, 45.0] {
        for method in [
            ShadowMethod::Horizon,
            ShadowMethod::Hybrid,
            ShadowMethod::Indirect,
            ShadowMethod::Reference,
        ] {
            let (dem, wall) = step(h, cell);
            // The top edge of the wall: the last column at full height.
            let top_x = (wall as f64 - 1.0 - (dem.width as f64 - 1.0) / 2.0) * cell;
            let scene = Scene {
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
                ..Scene::default()
            };
            let (_, renderer) = render(dem, &scene);
            let (gbuffer, mask) = renderer.last_mask().unwrap();
            // The farthest shadowed point on the low ground, along the sun's direction.
            let tip = gbuffer
                .texels
                .iter()
                .zip(&mask.lit)
                .filter_map(|(t, lit)| {
                    t.as_ref()
                        .filter(|t| !lit && t.height.abs() < 5.0)
                        .map(|t| gbuffer.point(t).x)
                })
                .fold(f64::NEG_INFINITY, f64::max);
            let expected = top_x + h as f64 / altitude.to_radians().tan();
            assert!(
                (tip - expected).abs() <= cell,
                "{method:?} at {altitude}: tip {tip:.1}, expected {expected:.1}"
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

#[test]
fn stages_are_reused_when_their_inputs_do_not_change() {
    let (dem, _) = step(50.0, 10.0);
    let scene = Scene {
        size: [120, 80],
        eye: [0.0, -900.0, 700.0],
        target: [0.0; 3],
        ..Scene::default()
    };
    let mut r = Renderer::new(Arc::new(dem));
    let first = r
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert!(first.stats.ran().contains(&"horizon"));
    let mut material = scene.clone();
    material.material.diffuse = [0.5; 3];
    let shaded = r
        .render(&material, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert_eq!(shaded.stats.ran(), vec!["shading"]);
    let mut light = material.clone();
    light.light = Light::Sun {
        azimuth: 100.0,
        altitude: 20.0,
    };
    let relit = r
        .render(&light, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert_eq!(relit.stats.ran(), vec!["horizon", "shadows", "shading"]);
    let mut moved = light.clone();
    moved.eye[0] += 10.0;
    let seen = r
        .render(&moved, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert_eq!(
        seen.stats.ran(),
        vec!["eye_pass", "gbuffer", "shadows", "shading"]
    );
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
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/N42E001.hgt");
    let dem = Arc::new(demray::dem::format::load(&path).expect("the bundled tile loads"));
    let mut renderer = Renderer::new(dem.clone());
    for altitude in [10.0, 25.0, 45.0] {
        let scene = Scene {
            size: [480, 270],
            light: Light::Sun {
                azimuth: 315.0,
                altitude,
            },
            ..Scene::for_dem(&dem)
        };
        assert_eq!(scene.shadows, ShadowMethod::Horizon);
        let mut decide = |shadows| {
            let frame = renderer
                .render(
                    &Scene {
                        shadows,
                        ..scene.clone()
                    },
                    &demray::Cancel::never(),
                    &mut |_| {},
                )
                .expect("renders");
            let (gbuffer, mask) = renderer.last_mask().unwrap();
            (frame.stats, gbuffer, mask)
        };
        let (stats, gbuffer, mask) = decide(scene.shadows);
        let (_, ref_gbuffer, ref_mask) = decide(ShadowMethod::Reference);
        let differ = demray::evaluate::decision_error((&gbuffer, &mask), (&ref_gbuffer, &ref_mask));
        eprintln!(
            "sun at {altitude}: {:.3} % differ, {} rays for {} pixels",
            differ * 100.0,
            stats.shadow_rays,
            stats.terrain_pixels
        );
        assert!(
            differ <= 0.005,
            "sun at {altitude}: {:.3} % of the terrain decided differently",
            differ * 100.0
        );
        // The sweep decides most pixels itself: exact rays only near shadow edges.
        assert!(
            stats.shadow_rays * 4 < stats.terrain_pixels,
            "sun at {altitude}: {} rays for {} pixels",
            stats.shadow_rays,
            stats.terrain_pixels
        );
    }
}

/// Only terrain between a seen point and the light can shadow it: the light pass draws just
/// the part of the light's view that the seen points fall on. On a close view of the bundled
/// tile that is a fraction of the samples, and every pixel is decided as with the whole view;
/// zooming in keeps to that part and reuses the pass; a point light's cube faces that no seen
/// point falls on are not drawn at all.
#[test]
fn the_light_pass_draws_only_what_the_eye_sees() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/N42E001.hgt");
    let dem = Arc::new(demray::dem::format::load(&path).expect("the bundled tile loads"));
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
            let differ =
                demray::evaluate::decision_error((&gbuffer, &mask), (&all_gbuffer, &all_mask));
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
        vec!["eye_pass", "gbuffer", "light_focus", "shadows", "shading"]
    );
}
