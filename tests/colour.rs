//! The surface's colour sources with answers computed by hand: a draped image and a ramp file
//! on a level plane lit from straight overhead, in display light space, where a pixel is
//! 255 x (ambient + diffuse) x its colour; and drapes that must be refused.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use demray::dem::{Crs, Dem, GeoRef};
use demray::pipeline::shade::{LightSpace, Material, Texture};
use demray::render::{RenderError, Renderer};
use demray::scene::{Light, Scene};

mod support;
use support::inside_the_outline;

/// A fresh folder for one test's files, removed when the test ends, passed or failed.
fn scratch(test: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("demray-colour-{test}-"))
        .tempdir()
        .unwrap()
}

/// The north-west corner of the test DEM in UTM zone 11 (metres), and its cell size.
const WEST: f64 = 500_000.0;
const NORTH: f64 = 4_000_000.0;
const CELL: f64 = 10.0;
const SIDE: usize = 32;

/// A level plane at `height` metres, 32 x 32 cells of 10 m, georeferenced in UTM 11N.
fn plane(height: f32) -> Dem {
    let mut dem = Dem::from_heights(SIDE, SIDE, vec![height; SIDE * SIDE], [CELL, CELL]);
    dem.georef = Some(GeoRef {
        crs: Crs::Projected {
            epsg: Some(32611),
            metres_per_unit: 1.0,
        },
        transform: [WEST, CELL, 0.0, NORTH, 0.0, -CELL],
        geo_keys: None,
        geotiff: None,
    });
    dem
}

/// A 4 x 4 PNG of one colour with a world file placing it `offset` metres east of the DEM,
/// covering as much ground as the DEM.
fn drape_png(dir: &Path, name: &str, rgba: [u8; 4], offset: f64) -> PathBuf {
    let path = dir.join(name);
    image::RgbaImage::from_pixel(4, 4, image::Rgba(rgba))
        .save(&path)
        .unwrap();
    let pixel = SIDE as f64 * CELL / 4.0;
    let world = format!(
        "{pixel}\n0\n0\n{}\n{}\n{}\n",
        -pixel,
        WEST + offset + pixel / 2.0,
        NORTH - pixel / 2.0
    );
    std::fs::write(path.with_extension("pgw"), world).unwrap();
    path
}

/// Ambient 0.2 and diffuse 0.6 of white, no specular, the sun straight overhead.
fn overhead(texture: Texture) -> Scene {
    Scene {
        size: [160, 90],
        eye: [-150.0, -400.0, 300.0],
        target: [0.0; 3],
        light: Light::Sun {
            azimuth: 0.0,
            altitude: 90.0,
        },
        light_colour: [1.0; 3],
        material: Material {
            ambient: [0.2; 3],
            diffuse: [0.6; 3],
            specular: [0.0; 3],
            gloss: 10.0,
            texture,
        },
        light_space: LightSpace::Display,
        ..Scene::default()
    }
}

/// The pixels that show terrain, inside the outline.
fn terrain_pixels(renderer: &Renderer, frame: &demray::Frame) -> Vec<[u8; 4]> {
    let (gbuffer, _) = renderer.last_mask().expect("a render");
    let pixels: Vec<[u8; 4]> = inside_the_outline(&gbuffer)
        .into_iter()
        .map(|i| frame.image.pixels[i])
        .collect();
    assert!(
        pixels.len() > 3000,
        "the plane fills too little of the image"
    );
    pixels
}

fn render(renderer: &mut Renderer, scene: &Scene) -> Result<demray::Frame, RenderError> {
    renderer.render(scene, &demray::Cancel::never(), &mut |_| {})
}

fn assert_all_near(pixels: &[[u8; 4]], expected: [u8; 3], what: &str) {
    for p in pixels {
        assert!(
            p.iter().zip(expected).all(|(c, e)| c.abs_diff(e) <= 1),
            "{what}: {p:?}, expected {expected:?}"
        );
    }
}

#[test]
fn a_constant_red_drape_turns_every_terrain_pixel_red() {
    let dir = scratch("red");
    let red = drape_png(dir.path(), "red.png", [255, 0, 0, 255], 0.0);
    let mut renderer = Renderer::new(Arc::new(plane(100.0)));
    // Over the elevation tints and over the plain surface alike: 255 x (0.2 + 0.6) red.
    for texture in [Texture::Elevation, Texture::None] {
        let scene = Scene {
            drape: Some(red.clone()),
            ..overhead(texture)
        };
        let frame = render(&mut renderer, &scene).unwrap();
        assert_all_near(&terrain_pixels(&renderer, &frame), [204, 0, 0], "red drape");
    }
    // Half transparent over the plain (white) surface: red at alpha a, white at 1 - a.
    let half = drape_png(dir.path(), "half.png", [255, 0, 0, 128], 0.0);
    let scene = Scene {
        drape: Some(half),
        ..overhead(Texture::None)
    };
    let frame = render(&mut renderer, &scene).unwrap();
    let white_share = 1.0 - 128.0 / 255.0f64;
    let gb = (255.0 * 0.8 * white_share).round() as u8;
    assert_all_near(
        &terrain_pixels(&renderer, &frame),
        [204, gb, gb],
        "half red",
    );
    // The drape is a stage of its own: a sun move reuses it.
    let moved = Scene {
        light: Light::Sun {
            azimuth: 90.0,
            altitude: 60.0,
        },
        ..scene
    };
    let frame = render(&mut renderer, &moved).unwrap();
    assert!(
        !frame.stats.ran().contains(&"drape"),
        "{:?}",
        frame.stats.ran()
    );
}

/// An 8 x 8 PNG with a world file laying it exactly over the test DEM (as [`drape_png`]
/// does): its north-west quarter red, its north-east quarter green, its southern half blue.
/// Flipped north-south the red goes to the south-west, flipped east-west to the north-east,
/// and with rows and columns swapped the green goes to the south-west.
fn quarters_png(dir: &Path) -> PathBuf {
    let path = dir.join("quarters.png");
    image::RgbaImage::from_fn(8, 8, |column, row| match (row < 4, column < 4) {
        (true, true) => image::Rgba([255, 0, 0, 255]),
        (true, false) => image::Rgba([0, 255, 0, 255]),
        (false, _) => image::Rgba([0, 0, 255, 255]),
    })
    .save(&path)
    .unwrap();
    let pixel = SIDE as f64 * CELL / 8.0;
    let world = format!(
        "{pixel}\n0\n0\n{}\n{}\n{}\n",
        -pixel,
        WEST + pixel / 2.0,
        NORTH - pixel / 2.0
    );
    std::fs::write(path.with_extension("pgw"), world).unwrap();
    path
}

#[test]
fn a_drape_s_north_west_quarter_colours_the_terrain_s_north_west() {
    let dir = scratch("quarters");
    let drape = quarters_png(dir.path());
    let mut renderer = Renderer::new(Arc::new(plane(100.0)));
    let scene = Scene {
        drape: Some(drape),
        ..overhead(Texture::None)
    };
    let frame = render(&mut renderer, &scene).unwrap();
    let (gbuffer, _) = renderer.last_mask().expect("a render");
    // The local frame has its origin at the DEM's centre, x east and y north (as azimuths
    // turn from north toward east); the image covers the DEM exactly, so its quarters meet
    // at (0, 0). Colours blend between pixel centres, so only points more than one drape
    // pixel (40 m) from the lines between quarters are pure: there 255 x (0.2 + 0.6) of
    // their quarter's colour.
    let margin = SIDE as f64 * CELL / 8.0;
    let (mut north_west, mut north_east, mut south) = (Vec::new(), Vec::new(), Vec::new());
    for i in inside_the_outline(&gbuffer) {
        let (pixel, Some(texel)) = (&frame.image.pixels[i], &gbuffer.texels[i]) else {
            continue;
        };
        let (x, y) = (texel.point.x, texel.point.y);
        if y > margin && x < -margin {
            north_west.push(*pixel);
        } else if y > margin && x > margin {
            north_east.push(*pixel);
        } else if y < -margin {
            south.push(*pixel);
        }
    }
    for (pixels, colour, what) in [
        (&north_west, [204, 0, 0], "north-west: red"),
        (&north_east, [0, 204, 0], "north-east: green"),
        (&south, [0, 0, 204], "south: blue"),
    ] {
        assert!(pixels.len() > 100, "{what}: only {} pixels", pixels.len());
        assert_all_near(pixels, colour, what);
    }
}

#[test]
fn a_drape_beside_the_dem_is_refused_naming_the_file() {
    let dir = scratch("beside");
    // Just east of the DEM, sharing only its edge.
    let east = drape_png(dir.path(), "east.png", [255, 0, 0, 255], SIDE as f64 * CELL);
    let mut renderer = Renderer::new(Arc::new(plane(100.0)));
    let scene = Scene {
        drape: Some(east.clone()),
        ..overhead(Texture::Elevation)
    };
    let message = render(&mut renderer, &scene).err().unwrap().to_string();
    assert!(
        message.contains(&east.display().to_string()) && message.contains("does not overlap"),
        "{message}"
    );
}

#[test]
fn a_drape_in_another_crs_is_refused_naming_the_file() {
    // A GeoTIFF in lon/lat (EPSG:4326) on a DEM in UTM 11N, by their GeoTIFF keys.
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let dem = demray::dem::format::load(&data.join("bigtujunga_crop_utm11.tif")).unwrap();
    let mut renderer = Renderer::new(Arc::new(dem));
    let lon_lat = data.join("red_wgs84.tif");
    let scene = Scene {
        drape: Some(lon_lat.clone()),
        size: [64, 36],
        ..Scene::default()
    };
    let message = render(&mut renderer, &scene).err().unwrap().to_string();
    assert!(
        message.contains(&lon_lat.display().to_string())
            && message.contains("Geographic")
            && message.contains("32611"),
        "{message}"
    );
    // A world file's image with a .prj in lon/lat beside it, on the projected plane.
    let dir = scratch("crs");
    let png = drape_png(dir.path(), "geographic.png", [255, 0, 0, 255], 0.0);
    std::fs::write(
        png.with_extension("prj"),
        r#"GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433],AUTHORITY["EPSG","4326"]]"#,
    )
    .unwrap();
    let mut renderer = Renderer::new(Arc::new(plane(100.0)));
    let scene = Scene {
        drape: Some(png.clone()),
        ..overhead(Texture::Elevation)
    };
    let message = render(&mut renderer, &scene).err().unwrap().to_string();
    assert!(
        message.contains(&png.display().to_string()) && message.contains("CRS"),
        "{message}"
    );
}

#[test]
fn a_ramp_file_colours_the_terrain_as_its_stops_say() {
    let dir = scratch("ramp");
    let ramp = dir.path().join("red to blue.txt");
    std::fs::write(&ramp, "0 255 0 0\n200 0 0 255\n").unwrap();
    // The plane at 50 m is a quarter of the way from red to blue: (0.75, 0, 0.25), times
    // 255 x (0.2 + 0.6).
    let mut renderer = Renderer::new(Arc::new(plane(50.0)));
    let scene = Scene {
        ramp: ramp.display().to_string(),
        ..overhead(Texture::Elevation)
    };
    let frame = render(&mut renderer, &scene).unwrap();
    assert_all_near(
        &terrain_pixels(&renderer, &frame),
        [153, 0, 51],
        "ramp file",
    );
    // A preset by name, and a missing file named in the error.
    let greys = Scene {
        ramp: "greys".into(),
        ..scene.clone()
    };
    let frame = render(&mut renderer, &greys).unwrap();
    // One height: the bottom of the range, black.
    assert_all_near(&terrain_pixels(&renderer, &frame), [0, 0, 0], "greys");
    let missing = dir.path().join("missing.txt");
    let gone = Scene {
        ramp: missing.display().to_string(),
        ..scene
    };
    let message = render(&mut renderer, &gone).err().unwrap().to_string();
    assert!(
        message.contains(&missing.display().to_string()),
        "{message}"
    );
}
