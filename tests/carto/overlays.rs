//! Vector overlays, labels and contours over stills: draped lines hidden where a hill of
//! known shape hides them, longitude and latitude placed on a UTM DEM as GDAL's
//! `gdaltransform` places them, a GPX track and a shapefile's polygons in 3-D and on the
//! map, contour lines on the cells `carto::contours` puts them, and bad files named.

use std::path::Path;
use std::sync::Arc;

use demray::carto::contours::{ContourSettings, contours};
use demray::carto::overlay::map_view::draw_on_map;
use demray::carto::overlay::prepare::OverlaySettings;
use demray::carto::overlay::{ContourOverlay, Overlay};
use demray::carto::vector::{self, VectorError, reproject};
use demray::dem::{Crs, GeoRef};
use demray::map::{MapCamera, MapSettings, render_map};
use demray::pipeline::camera::View;
use demray::pipeline::shade::{Image, Texture};
use demray::{Cancel, Dem, RenderError, Renderer, Scene};

use super::{SAN_GABRIEL, scratch};

fn data(name: &str) -> String {
    format!("{}/tests/data/overlay/{name}", env!("CARGO_MANIFEST_DIR"))
}

fn magenta(p: [u8; 4]) -> bool {
    p[0] > 200 && p[1] < 90 && p[2] > 200
}

/// Magenta over grey at any coverage: a thin line's edge pixels included.
fn tinted(p: [u8; 4]) -> bool {
    let [r, g, b] = [p[0], p[1], p[2]].map(i32::from);
    r - g > 40 && b - g > 40
}

/// Cells of 30 m in UTM 11N, sample (100, 100) at easting 500 000, northing 4 000 000.
const CELL: f64 = 30.0;
const HILL_SIDE: usize = 201;
const HILL_TOP: f64 = 800.0;
const HILL_SIGMA: f64 = 600.0;

fn hill_height(x: f64, y: f64) -> f64 {
    HILL_TOP * (-(x * x + y * y) / (2.0 * HILL_SIGMA * HILL_SIGMA)).exp()
}

/// An east-west ridge: a face rising to its crest at y = 0, a back slope seen nearly
/// edge-on from the eye above it, and a cliff down to a valley at y = 800.
fn ridge_height(_: f64, y: f64) -> f64 {
    if y < 0.0 {
        (600.0 + 0.3 * y).max(0.0)
    } else if y <= 800.0 {
        600.0 - 0.38 * y
    } else {
        0.0
    }
}

/// Terrain of `height` at (x, y) metres from the DEM's centre.
fn terrain(height: fn(f64, f64) -> f64) -> Dem {
    let half = (HILL_SIDE - 1) as f64 / 2.0;
    let heights = (0..HILL_SIDE * HILL_SIDE)
        .map(|i| {
            let (col, row) = ((i % HILL_SIDE) as f64, (i / HILL_SIDE) as f64);
            height((col - half) * CELL, (half - row) * CELL) as f32
        })
        .collect();
    let mut dem = Dem::from_heights(HILL_SIDE, HILL_SIDE, heights, [CELL; 2]);
    dem.georef = Some(GeoRef {
        crs: Crs::Projected {
            epsg: Some(32611),
            metres_per_unit: 1.0,
        },
        transform: [
            500_000.0 - (half + 0.5) * CELL,
            CELL,
            0.0,
            4_000_000.0 + (half + 0.5) * CELL,
            0.0,
            -CELL,
        ],
        geo_keys: None,
        geotiff: None,
    });
    dem
}

/// Lines in the hill DEM's local frame, written as GeoJSON in its UTM zone to `name` in `dir`.
fn geojson_lines(dir: &Path, name: &str, lines: &[Vec<[f64; 2]>]) -> std::path::PathBuf {
    let utm: Vec<Vec<[f64; 2]>> = lines
        .iter()
        .map(|l| {
            l.iter()
                .map(|p| [500_000.0 + p[0], 4_000_000.0 + p[1]])
                .collect()
        })
        .collect();
    let json = serde_json::json!({
        "type": "FeatureCollection",
        "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32611"}},
        "features": [{"type": "Feature", "properties": {},
            "geometry": {"type": "MultiLineString", "coordinates": utm}}],
    });
    let path = dir.join(name);
    std::fs::write(&path, json.to_string()).unwrap();
    path
}

/// How far terrain rises above the line of sight from `eye` to `p`, at most, short of the
/// last 2 % before `p` (negative: the line of sight clears the hill everywhere).
fn rise_above_sight(height: &dyn Fn(f64, f64) -> f64, eye: [f64; 3], p: [f64; 3]) -> f64 {
    (0..=980)
        .map(|k| {
            let s = k as f64 / 1000.0;
            let q = [0, 1, 2].map(|a| eye[a] + s * (p[a] - eye[a]));
            height(q[0], q[1]) - q[2]
        })
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn a_line_behind_a_hill_shows_where_geometry_says_the_ridge_leaves_it_in_view() {
    // A hill whose face hides what is behind it, seen from below its top; from above, a
    // ridge whose back slope is seen nearly edge-on.
    let across = |y: f64| vec![[-2500.0, y], [2500.0, y]];
    let over: Vec<[f64; 2]> = vec![[300.0, -2500.0], [300.0, 2500.0]];
    let dir = scratch();
    for (height, eye, lines) in [
        (
            hill_height as fn(f64, f64) -> f64,
            [0.0, -6000.0, 450.0],
            [across(1500.0), over.clone()],
        ),
        (
            ridge_height,
            [0.0, -6000.0, 3800.0],
            [across(1300.0), over.clone()],
        ),
    ] {
        let scene = Scene {
            size: [640, 360],
            eye,
            target: [0.0, 0.0, 300.0],
            overlays: vec![Overlay {
                path: geojson_lines(dir.path(), "hill_lines.geojson", &lines),
                line: "#ff00ff".parse().unwrap(),
                width: 3.0,
                ..Overlay::default()
            }],
            ..Scene::default()
        };
        lines_show_where_seen(Arc::new(terrain(height)), &height, scene, &lines, 5.0);
    }
}

/// Renders `scene` of `dem`, whose overlay draws `lines` in magenta, and checks each point
/// of them against the line of sight over `height`: drawn where the terrain stays `margin`
/// metres below it, not drawn where the terrain rises `margin` above it.
fn lines_show_where_seen(
    dem: Arc<Dem>,
    height: &dyn Fn(f64, f64) -> f64,
    mut scene: Scene,
    lines: &[Vec<[f64; 2]>],
    margin: f64,
) {
    scene.material.texture = Texture::None;
    let eye = scene.eye;
    let mut renderer = Renderer::new(dem);
    let frame = renderer
        .render(&scene, &Cancel::never(), &mut |_| {})
        .unwrap();
    let [w, h] = scene.size;
    let view =
        View::perspective(scene.local_eye(), scene.local_target(), scene.f, 0.01, w, h).unwrap();
    // Each line sampled every few metres: where it projects and how far the hill rises
    // above the line of sight to it.
    let mut samples = Vec::new();
    for pair in lines.iter().flat_map(|l| l.windows(2)) {
        for k in 0..500 {
            let t = k as f64 / 500.0;
            let x = pair[0][0] + t * (pair[1][0] - pair[0][0]);
            let y = pair[0][1] + t * (pair[1][1] - pair[0][1]);
            let p = [x, y, height(x, y)];
            if let Some((px, py, _)) = view.project_inside(p.into()) {
                samples.push((p, [px, py], rise_above_sight(height, eye, p)));
            }
        }
    }
    // A pixel within a stroke's half width and its edge's smoothing of a part of the other
    // kind may show either.
    let near_other = |at: [f64; 2], seen: bool| {
        samples
            .iter()
            .any(|(_, q, rise)| (*rise < 0.0) != seen && (q[0] - at[0]).hypot(q[1] - at[1]) < 2.0)
    };
    let (mut shown, mut hidden, mut wrong) = (0, 0, Vec::new());
    for (p, [px, py], rise) in &samples {
        if *px < 3.0 || *py < 3.0 || *px > w as f64 - 3.0 || *py > h as f64 - 3.0 {
            continue;
        }
        let pixel = frame.image.pixels[*py as usize * w as usize + *px as usize];
        if *rise < -margin && !near_other([*px, *py], true) {
            shown += 1;
            if !magenta(pixel) {
                wrong.push((*p, "in view but not drawn", pixel));
            }
        } else if *rise > margin && !near_other([*px, *py], false) {
            hidden += 1;
            if magenta(pixel) {
                wrong.push((*p, "hidden but drawn", pixel));
            }
        }
    }
    assert!(
        shown > 100 && hidden > 50,
        "{shown} in view, {hidden} hidden"
    );
    assert!(
        wrong.is_empty(),
        "from {eye:?}, {} of {}: {:?}",
        wrong.len(),
        shown + hidden,
        &wrong[..wrong.len().min(5)]
    );
}

#[test]
#[ignore = "needs gdal-bin (gdaltransform)"]
fn longitude_and_latitude_land_on_the_cells_gdaltransform_gives() {
    let dem = demray::dem::format::load(Path::new(SAN_GABRIEL)).unwrap();
    let path = data("points.geojson");
    let file = vector::read(Path::new(&path), None).unwrap();
    let lon_lat: Vec<[f64; 2]> = file.vectors.points.iter().map(|p| p.at).collect();
    let local = reproject::to_local(file, &dem, Path::new(&path)).unwrap();
    let input: String = lon_lat
        .iter()
        .map(|[lon, lat]| format!("{lon} {lat}\n"))
        .collect();
    let mut child = std::process::Command::new("gdaltransform")
        .args(["-s_srs", "EPSG:4326", "-t_srs", "EPSG:32611", "-output_xy"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("gdaltransform (gdal-bin) is installed");
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success());
    let utm: Vec<[f64; 2]> = String::from_utf8(output.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let v: Vec<f64> = l.split_whitespace().map(|x| x.parse().unwrap()).collect();
            [v[0], v[1]]
        })
        .collect();
    assert_eq!(utm.len(), 3);
    let t = dem.georef.as_ref().unwrap().transform;
    let half = [(dem.width - 1) as f64 / 2.0, (dem.height - 1) as f64 / 2.0];
    for (point, [e, n]) in local.points.iter().zip(&utm) {
        // GDAL's cell coordinates of its easting and northing, and the overlay's own from
        // metres off the DEM's centre.
        let gdal = [(e - t[0]) / t[1] - 0.5, (n - t[3]) / t[5] - 0.5];
        let ours = [
            point.at[0] / dem.cell_size[0] + half[0],
            half[1] - point.at[1] / dem.cell_size[1],
        ];
        let off = (ours[0] - gdal[0]).hypot(ours[1] - gdal[1]);
        assert!(
            off < 0.5,
            "{:?}: cell {ours:?}, GDAL's {gdal:?}",
            point.name
        );
        assert!(off < 0.01, "proj4rs and GDAL differ by {off} cells");
    }
}

/// The San Gabriel crop with the track and the polygons: (scene, overlays).
fn track_and_polygons() -> Vec<Overlay> {
    vec![
        Overlay {
            path: data("trail.gpx").into(),
            line: "#ff00ff".parse().unwrap(),
            width: 3.0,
            ..Overlay::default()
        },
        Overlay {
            path: data("lakes.shp").into(),
            line: "#1d4f91".parse().unwrap(),
            fill: Some("#0000ffc0".parse().unwrap()),
            ..Overlay::default()
        },
    ]
}

fn bluish(p: [u8; 4]) -> bool {
    p[2] as i32 > p[0] as i32 + 60 && p[2] as i32 > p[1] as i32 + 60
}

#[test]
fn a_gpx_track_and_a_shapefiles_polygons_render_in_3d_and_on_the_map() {
    let dem = Arc::new(demray::dem::format::load(Path::new(SAN_GABRIEL)).unwrap());
    let overlays = track_and_polygons();
    let mut scene = Scene::for_dem(&dem);
    scene.size = [480, 270];
    scene.material.texture = Texture::None;
    let mut renderer = Renderer::new(dem.clone());
    let bare = renderer
        .render(&scene, &Cancel::never(), &mut |_| {})
        .unwrap();
    scene.overlays = overlays.clone();
    let drawn = renderer
        .render(&scene, &Cancel::never(), &mut |_| {})
        .unwrap();
    let count = |image: &Image, test: fn([u8; 4]) -> bool| {
        image.pixels.iter().filter(|p| test(**p)).count()
    };
    assert_eq!(count(&bare.image, magenta), 0);
    assert_eq!(count(&bare.image, bluish), 0);
    assert!(
        count(&drawn.image, magenta) > 200,
        "{}",
        count(&drawn.image, magenta)
    );
    assert!(
        count(&drawn.image, bluish) > 500,
        "{}",
        count(&drawn.image, bluish)
    );
    let ran = |stage: &str| {
        drawn
            .stats
            .stages
            .iter()
            .any(|t| t.stage.name() == stage && t.ran)
    };
    assert!(ran("overlays") && ran("draw_overlays"));
    // A new frame of the same overlays reads no file again.
    scene.sun_radius = 0.0;
    let again = renderer
        .render(&scene, &Cancel::never(), &mut |_| {})
        .unwrap();
    assert!(
        !again
            .stats
            .stages
            .iter()
            .any(|t| t.stage.name() == "overlays" && t.ran)
    );

    // The map: a pixel inside the southern triangle is tinted, one in the northern
    // polygon's hole and one outside are not. Positions from the shapefile's own UTM
    // coordinates through the DEM's geotransform.
    let map = render_map(&dem, &MapSettings::default(), &Cancel::never()).unwrap();
    let mut image = Image {
        width: map.width(),
        height: map.height(),
        pixels: map.shade.iter().map(|s| [*s, *s, *s, 255]).collect(),
    };
    let settings = OverlaySettings {
        files: overlays,
        contours: None,
    };
    draw_on_map(&dem, map.camera, &settings, true, &mut image).unwrap();
    let lakes = vector::read(Path::new(&data("lakes.shp")), None).unwrap();
    let t = dem.georef.as_ref().unwrap().transform;
    let pixel = |[e, n]: [f64; 2]| {
        let (px, py) = ((e - t[0]) / t[1], (n - t[3]) / t[5]);
        image.pixels[py as usize * image.width as usize + px as usize]
    };
    let mean = |ring: &[[f64; 2]]| {
        let n = (ring.len() - 1) as f64;
        let s = ring[..ring.len() - 1]
            .iter()
            .fold([0.0, 0.0], |a, p| [a[0] + p[0], a[1] + p[1]]);
        [s[0] / n, s[1] / n]
    };
    let [north, south] = [&lakes.vectors.polygons[0], &lakes.vectors.polygons[1]];
    assert!(
        bluish(pixel(mean(&south[0]))),
        "{:?}",
        pixel(mean(&south[0]))
    );
    assert!(
        !bluish(pixel(mean(&north[1]))),
        "the hole: {:?}",
        pixel(mean(&north[1]))
    );
    let outer = &north[0];
    let beside = [outer[0][0] - 300.0, outer[0][1] - 300.0];
    assert!(!bluish(pixel(beside)));
    let track = count(&image, magenta);
    // The track runs about 20 km over 30 m cells, 3 pixels wide.
    assert!((1000..4000).contains(&track), "{track} track pixels");
}

#[test]
fn contour_overlays_lie_on_the_cells_of_carto_contours_with_index_lines_thicker() {
    let dem = demray::dem::format::load(Path::new(SAN_GABRIEL)).unwrap();
    let scale = 3.0;
    let camera = MapCamera::covering(&dem, scale).unwrap();
    let (w, h) = (camera.width as usize, camera.height as usize);
    let mut image = Image {
        width: camera.width,
        height: camera.height,
        pixels: vec![[128, 128, 128, 255]; w * h],
    };
    let style: ContourOverlay = "100:index=5,line=#ff00ff,width=1".parse().unwrap();
    let settings = OverlaySettings {
        files: Vec::new(),
        contours: Some(style),
    };
    draw_on_map(&dem, camera, &settings, false, &mut image).unwrap();
    let found = contours(
        &dem,
        &ContourSettings {
            interval: 100.0,
            index_every: 5,
        },
    )
    .unwrap();
    let t = dem.georef.as_ref().unwrap().transform;
    let length = |line: &[[f64; 2]]| {
        line.windows(2)
            .map(|p| (p[1][0] - p[0][0]).hypot(p[1][1] - p[0][1]))
            .sum::<f64>()
    };
    let to_pixel = |[e, n]: [f64; 2]| [scale * (e - t[0]) / t[1], scale * (n - t[3]) / t[5]];
    // Every pixel within 2 px of a line, from its points every half pixel.
    let mut near_line = vec![false; w * h];
    let (mut index_ink, mut other_ink) = (Vec::new(), Vec::new());
    let ink_around = |p: [f64; 2], r: i64| {
        let mut n = 0;
        for dy in -r..=r {
            for dx in -r..=r {
                let (x, y) = (p[0] as i64 + dx, p[1] as i64 + dy);
                if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                    n += tinted(image.pixels[y as usize * w + x as usize]) as usize;
                }
            }
        }
        n
    };
    for level in &found.levels {
        for line in &level.lines {
            for pair in line.windows(2) {
                let (a, b) = (to_pixel(pair[0]), to_pixel(pair[1]));
                let steps = ((b[0] - a[0]).hypot(b[1] - a[1]) * 2.0).ceil() as usize;
                for k in 0..=steps {
                    let s = k as f64 / steps.max(1) as f64;
                    let p = [a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1])];
                    for dy in -2i64..=2 {
                        for dx in -2i64..=2 {
                            let (x, y) = (p[0] as i64 + dx, p[1] as i64 + dy);
                            if x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h {
                                near_line[y as usize * w + x as usize] = true;
                            }
                        }
                    }
                }
                // Each line's own ink about it, where it is off the image's edges and long
                // enough for a stroke to cover its pixels.
                let inside = length(line) > 6.0 / scale * t[1]
                    && a[0] > 4.0
                    && a[1] > 4.0
                    && a[0] < w as f64 - 4.0
                    && a[1] < h as f64 - 4.0;
                if inside {
                    let ink = ink_around(a, 1);
                    assert!(
                        ink > 0,
                        "no contour drawn at pixel {a:?} of level {}",
                        level.height
                    );
                    if level.index {
                        index_ink.push(ink_around(a, 2));
                    } else {
                        other_ink.push(ink_around(a, 2));
                    }
                }
            }
        }
    }
    let stray = (0..w * h)
        .filter(|&i| tinted(image.pixels[i]) && !near_line[i])
        .count();
    assert_eq!(stray, 0, "contour pixels off every line");
    let median = |mut v: Vec<usize>| {
        v.sort_unstable();
        v[v.len() / 2]
    };
    let (index, other) = (median(index_ink), median(other_ink));
    assert!(
        index as f64 >= 1.6 * other as f64,
        "index lines {index} pixels about a point, others {other}"
    );
}

#[test]
fn bad_vector_files_are_errors_naming_them() {
    let dir = scratch();
    let broken = dir.path().join("broken.geojson");
    std::fs::write(
        &broken,
        r#"{"type": "FeatureCollection", "features": [{"type": "Feat"#,
    )
    .unwrap();
    let err = vector::read(&broken, None).unwrap_err();
    assert!(matches!(err, VectorError::Malformed { .. }), "{err}");
    assert!(err.to_string().contains("broken.geojson"), "{err}");

    // The polygons again, with a .prj of a CRS no EPSG code names.
    for ext in ["shp", "shx", "dbf"] {
        std::fs::copy(
            data(&format!("lakes.{ext}")),
            dir.path().join(format!("mars.{ext}")),
        )
        .unwrap();
    }
    std::fs::write(
        dir.path().join("mars.prj"),
        r#"PROJCS["Mars_Equidistant_Cylindrical",GEOGCS["GCS_Mars_2000",DATUM["D_Mars_2000",SPHEROID["Mars_2000_IAU_IAG",3396190.0,169.89444722361]],PRIMEM["Reference_Meridian",0.0],UNIT["Degree",0.0174532925199433]],PROJECTION["Equidistant_Cylindrical"],UNIT["Meter",1.0]]"#,
    )
    .unwrap();
    let dem = Arc::new(demray::dem::format::load(Path::new(SAN_GABRIEL)).unwrap());
    let mut scene = Scene::for_dem(&dem);
    scene.size = [64, 36];
    scene.overlays = vec![Overlay {
        path: dir.path().join("mars.shp"),
        ..Overlay::default()
    }];
    let err = Renderer::new(dem.clone())
        .render(&scene, &Cancel::never(), &mut |_| {})
        .err()
        .expect("refused");
    assert!(matches!(err, RenderError::Overlay(_)), "{err}");
    let message = err.to_string();
    assert!(
        message.contains("mars.shp") && message.contains("Mars_Equidistant"),
        "{message}"
    );

    // A record claiming far more bytes than the file holds: refused before it is read.
    let mut shp = std::fs::read(data("lakes.shp")).unwrap();
    shp[100 + 4..100 + 8].copy_from_slice(&0x4000_0000i32.to_be_bytes());
    std::fs::write(dir.path().join("huge.shp"), &shp).unwrap();
    let err = vector::read(&dir.path().join("huge.shp"), None).unwrap_err();
    assert!(
        err.to_string().contains("huge.shp") && err.to_string().contains("claims"),
        "{err}"
    );

    // Longitude and latitude on a DEM without georeferencing.
    let bare = Dem::from_heights(3, 3, vec![0.0; 9], [10.0; 2]);
    let file = vector::read(Path::new(&data("trail.gpx")), None).unwrap();
    let err = reproject::to_local(file, &bare, Path::new("trail.gpx")).unwrap_err();
    assert!(
        err.to_string().contains("trail.gpx") && err.to_string().contains("no georeferencing"),
        "{err}"
    );

    let missing = vector::read(Path::new("/no/such/trail.gpx"), None).unwrap_err();
    assert!(
        missing.to_string().contains("/no/such/trail.gpx"),
        "{missing}"
    );
}
