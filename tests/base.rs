//! The solid base, from its pixels: a flat DEM's south wall seen level from the south fills
//! the rows its height puts it in, lit by the diffuse term of a sun at a known angle to its
//! normal; a wall turned from the sun is at ambient; and every shadow method, a DEM past the
//! vertex budget (whose eye rays meet the samples) and the GPU's z-buffer give the same wall.

use std::sync::Arc;

use demray::Cancel;
use demray::dem::Dem;
use demray::pipeline::base::SolidBase;
use demray::pipeline::shade::{Image, Material, Texture};
use demray::pipeline::shadow::ShadowMethod;
use demray::render::Renderer;
use demray::scene::{Light, Scene};

/// 101 x 101 samples 10 m apart at 100 m: a square kilometre, x and y from -500 to 500 m.
fn flat() -> Arc<Dem> {
    Arc::new(Dem::from_heights(
        101,
        101,
        vec![100.0; 101 * 101],
        [10.0, 10.0],
    ))
}

const AMBIENT: f32 = 0.2;
const DIFFUSE: f32 = 0.6;

/// A white base 200 m below the plane (its bottom at -100 m), seen level from 3 km south of
/// the DEM's middle at height 0, 800 x 600 pixels at f = 1, under a sun at `azimuth` and
/// 40 degrees up; no specular, no cast shadows but those `shadows` decides.
fn wall_scene(azimuth: f64, shadows: ShadowMethod) -> Scene {
    Scene {
        size: [800, 600],
        eye: [0.0, -3000.0, 0.0],
        target: [0.0, -500.0, 0.0],
        f: 1.0,
        light: Light::Sun {
            azimuth,
            altitude: 40.0,
        },
        light_colour: [1.0; 3],
        shadows,
        material: Material {
            ambient: [AMBIENT; 3],
            diffuse: [DIFFUSE; 3],
            specular: [0.0; 3],
            texture: Texture::None,
            ..Material::default()
        },
        base: SolidBase {
            depth: Some(200.0),
            colour: [1.0; 3],
            around_voids: false,
        },
        ..Scene::default()
    }
}

fn render(renderer: &mut Renderer, scene: &Scene) -> Image {
    renderer
        .render(scene, &Cancel::never(), &mut |_| {})
        .unwrap()
        .image
}

/// Whether `pixel` is the grey `value`, within a level (the sky is never grey).
fn is_grey(pixel: [u8; 4], value: u8) -> bool {
    pixel[..3].iter().all(|c| c.abs_diff(value) <= 1)
}

fn grey(image: &Image, x: u32, y: u32) -> u8 {
    let [r, g, b, _] = image.pixels[(y * image.width + x) as usize];
    assert!(r == g && g == b, "({x}, {y}) is not grey: {r} {g} {b}");
    r
}

/// The display value of `ambient + diffuse * cos`, as a byte.
fn shaded(cos: f64) -> u8 {
    ((AMBIENT as f64 + DIFFUSE as f64 * cos.max(0.0)) * 255.0).round() as u8
}

/// The rows of column `x` whose grey is `value` (within a level), first and last.
fn rows_of(image: &Image, x: u32, value: u8) -> (u32, u32) {
    let rows: Vec<u32> = (0..image.height)
        .filter(|&y| is_grey(image.pixels[(y * image.width + x) as usize], value))
        .collect();
    (rows[0], *rows.last().unwrap())
}

#[test]
fn the_south_wall_fills_its_rows_lit_by_the_sun_s_angle_to_it() {
    let mut renderer = Renderer::new(flat());
    let image = render(&mut renderer, &wall_scene(180.0, ShadowMethod::Horizon));
    // Its normal points south, the sun 40 degrees up in the south: cos 40 between them.
    let lit = shaded(40f64.to_radians().cos());
    // The wall is 2500 m from the eye, from -100 to 100 m: rows 300 -+ f W z / 2500.
    let (top, bottom) = rows_of(&image, 400, lit);
    let rows = |z: f64| 300.0 - 800.0 * z / 2500.0;
    assert!(
        (top as f64 - rows(100.0)).abs() <= 1.0
            && (bottom as f64 + 1.0 - rows(-100.0)).abs() <= 1.0,
        "the wall spans rows {top} to {bottom}, grey {lit}"
    );
    // And columns 400 -+ f W 500 / 2500.
    let wide: Vec<u32> = (0..800)
        .filter(|&x| is_grey(image.pixels[(300 * 800 + x) as usize], lit))
        .collect();
    assert!(
        (wide[0] as f64 - 240.0).abs() <= 1.0
            && (*wide.last().unwrap() as f64 - 559.0).abs() <= 1.0,
        "{:?}",
        (wide[0], wide.last())
    );
    // A sun in the north lights the wall's back: it is at ambient.
    let image = render(&mut renderer, &wall_scene(0.0, ShadowMethod::Horizon));
    assert_eq!(grey(&image, 400, 300), shaded(0.0));
}

#[test]
fn every_method_and_a_dem_past_the_vertex_budget_shade_the_wall_alike() {
    let lit = shaded(40f64.to_radians().cos());
    for method in ShadowMethod::ALL {
        let mut renderer = Renderer::new(flat());
        let image = render(&mut renderer, &wall_scene(180.0, method));
        assert_eq!(grey(&image, 400, 300), lit, "{method:?}");
        assert_eq!(grey(&image, 300, 320), lit, "{method:?}");
    }
    let mut renderer = Renderer::new(flat());
    renderer.set_vertex_budget(500);
    let frame = renderer
        .render(
            &wall_scene(180.0, ShadowMethod::Horizon),
            &Cancel::never(),
            &mut |_| {},
        )
        .unwrap();
    assert!(frame.stats.rays_meet_samples);
    assert_eq!(grey(&frame.image, 400, 300), lit);
}

#[test]
fn seen_from_above_the_sunny_wall_the_turned_wall_and_the_top_differ_as_their_normals() {
    let scene = Scene {
        eye: [-2500.0, -3000.0, 1800.0],
        target: [0.0, 0.0, 0.0],
        size: [640, 480],
        ..wall_scene(180.0, ShadowMethod::Horizon)
    };
    let image = render(&mut Renderer::new(flat()), &scene);
    let count = |value: u8| image.pixels.iter().filter(|p| is_grey(**p, value)).count();
    // South wall: cos 40; west wall: the sun is along it, ambient; the top: sin 40.
    let (south, west, top) = (
        count(shaded(40f64.to_radians().cos())),
        count(shaded(0.0)),
        count(shaded(40f64.to_radians().sin())),
    );
    assert!(
        south > 2000 && west > 2000 && top > 5000,
        "{south} {west} {top}"
    );
}

#[cfg(feature = "gpu")]
#[test]
fn the_gpu_s_z_buffer_gives_the_same_wall() {
    use demray::render::{Backend, Gpu, GpuHandle};
    let gpu = Gpu::open().expect("a GPU adapter (lavapipe at least)");
    let scene = Scene {
        eye: [-2500.0, -3000.0, 1800.0],
        target: [0.0, 0.0, 0.0],
        ..wall_scene(180.0, ShadowMethod::Hybrid)
    };
    let mut cpu = Renderer::new(flat());
    let mut on_gpu = Renderer::new(flat());
    on_gpu.set_backend(Backend::Gpu(GpuHandle(gpu)));
    let (a, b) = (render(&mut cpu, &scene), render(&mut on_gpu, &scene));
    assert_eq!(on_gpu.gpu_refused(), None);
    let differ = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .filter(|(p, q)| p != q)
        .count();
    assert!(differ < a.pixels.len() / 200, "{differ} pixels differ");
}

/// [`flat`] with the 21 x 21 samples around its centre void: a hole from -105 to 105 m in x
/// and y once the block has holes.
fn holed() -> Arc<Dem> {
    let heights = (0..101 * 101)
        .map(|i| {
            let (c, r) = (i % 101, i / 101);
            if (40..=60).contains(&c) && (40..=60).contains(&r) {
                f32::NAN
            } else {
                100.0
            }
        })
        .collect();
    Arc::new(Dem::from_heights(101, 101, heights, [10.0, 10.0]))
}

/// The hole of [`holed`] seen from 3 km above, a red block 200 m deep (its bottom at
/// -100 m), under a sun in the west `altitude` degrees up.
fn hole_scene(altitude: f64, around_voids: bool, shadows: ShadowMethod) -> Scene {
    Scene {
        eye: [0.0, -10.0, 3000.0],
        target: [0.0, 0.0, -100.0],
        light: Light::Sun {
            azimuth: 270.0,
            altitude,
        },
        base: SolidBase {
            depth: Some(200.0),
            colour: [1.0, 0.0, 0.0],
            around_voids,
        },
        ..wall_scene(270.0, shadows)
    }
}

#[test]
fn a_void_s_hole_reaches_the_bottom_whose_shadow_from_its_wall_is_h_over_tan_a() {
    // tan a = 2: the west wall, 200 m high, shades 100 m of the floor, from x = -105 to -5;
    // the 110 m beyond are lit.
    let altitude = 2f64.atan().to_degrees();
    let lit = shaded(altitude.to_radians().sin());
    for method in [ShadowMethod::Horizon, ShadowMethod::Indirect] {
        let mut renderer = Renderer::new(holed());
        let image = render(&mut renderer, &hole_scene(altitude, true, method));
        let row = |x: u32| image.pixels[(300 * 800 + x) as usize];
        let red = |p: [u8; 4], value: u8| p[0].abs_diff(value) <= 1 && p[1] == 0 && p[2] == 0;
        let floor_lit = (0..800).filter(|&x| red(row(x), lit)).count() as f64;
        let floor_dark = (0..800).filter(|&x| red(row(x), shaded(0.0))).count() as f64;
        assert!(
            floor_lit > 20.0 && floor_dark > 20.0,
            "{floor_lit} {floor_dark}"
        );
        let share = floor_lit / (floor_lit + floor_dark);
        assert!(
            (share - 110.0 / 210.0).abs() < 0.03,
            "{method:?}: {floor_lit} pixels lit and {floor_dark} in the wall's shadow"
        );
        // The shadow lies on the west side, next to the wall that casts it.
        let first_dark = (0..800).find(|&x| red(row(x), shaded(0.0))).unwrap();
        let first_lit = (0..800).find(|&x| red(row(x), lit)).unwrap();
        assert!(first_dark < first_lit, "{method:?}");
    }
    // Without holes the voids are filled ground: no floor.
    let mut renderer = Renderer::new(holed());
    let image = render(
        &mut renderer,
        &hole_scene(altitude, false, ShadowMethod::Horizon),
    );
    assert!(image.pixels.iter().all(|p| p[1] > 0 || p[0] == 0));
}
