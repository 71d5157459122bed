//! The viewer driven as a user drives it, through egui_kittest: the real app, the real worker
//! thread and renderer, on a crop of the Pyrenees tile (tests/data/pyrenees_crop.png, 200 x 200
//! SRTM samples read as a 16-bit PNG heightmap).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::ViewerApp;
use super::worker::MAP_SIDE;
use demray::render::BackendChoice;
use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn bundled() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/N42E001.hgt")
}

/// A fresh folder for one test's files, removed when the test ends, passed or failed.
fn scratch(test: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("demray-viewer-{test}-"))
        .tempdir()
        .unwrap()
}

/// The app in a window, opened on `dem`, with its first render shown.
fn open(dem: PathBuf) -> Harness<'static, ViewerApp> {
    open_in(dem, [1400.0, 900.0], Drawn::No)
}

/// Whether a test looks at the window's pixels, which needs a wgpu adapter (lavapipe where
/// there is no GPU); the app's state, its textures and its widgets need none.
#[derive(Clone, Copy, PartialEq)]
enum Drawn {
    No,
    OnTheDevice,
}

/// The app in a window of `size` points, opened on `dem`, with its first render shown. Its
/// view is not refined at rest (a test that wants it sets its samples at rest): what the
/// tests below look at is the one-sample render a change brings at once.
fn open_in(dem: PathBuf, size: [f32; 2], drawn: Drawn) -> Harness<'static, ViewerApp> {
    let mut builder = Harness::builder().with_size(size);
    if drawn == Drawn::OnTheDevice {
        builder = builder.wgpu();
    }
    let mut harness = builder.build_eframe(move |cc| {
        let mut app = ViewerApp::new(cc, vec![dem], bundled());
        app.samples_at_rest = 1;
        app
    });
    settle(&mut harness);
    assert_eq!(harness.state().error(), None);
    harness
}

/// Steps the UI until the worker has answered everything asked of it.
fn settle(harness: &mut Harness<'static, ViewerApp>) {
    let start = Instant::now();
    harness.step();
    while harness.state().is_busy() {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the viewer is still busy after two minutes"
        );
        std::thread::sleep(Duration::from_millis(5));
        harness.step();
    }
    harness.step();
}

/// The app in map view on a `w` x `h` 16-bit PNG heightmap of `height(x, y)`, written in `dir`,
/// with the device's textures at most `texture_side` on a side where that is given.
fn map_of_heightmap(
    dir: &std::path::Path,
    [w, h]: [u32; 2],
    texture_side: Option<usize>,
    drawn: Drawn,
    height: impl Fn(f64, f64) -> f64,
) -> Harness<'static, ViewerApp> {
    let path = dir.join("heights.png");
    let heights = image::ImageBuffer::from_fn(w, h, |x, y| {
        image::Luma([height(x as f64, y as f64) as u16])
    });
    image::DynamicImage::ImageLuma16(heights)
        .save(&path)
        .unwrap();
    let mut harness = open_in(path, [1400.0, 900.0], drawn);
    harness.input_mut().max_texture_side = texture_side;
    harness.get_by_label("Map").click();
    settle(&mut harness);
    harness
}

/// A pinch by `factor` over the middle of the window.
fn pinch(harness: &mut Harness<'static, ViewerApp>, factor: f32) {
    let centre = harness.ctx.content_rect().center();
    harness
        .input_mut()
        .events
        .push(egui::Event::PointerMoved(centre));
    harness.step();
    harness.input_mut().events.push(egui::Event::Zoom(factor));
    harness.step();
}

fn shown_pixels(harness: &Harness<'static, ViewerApp>) -> Vec<[u8; 4]> {
    harness
        .state()
        .shown()
        .expect("an image is shown")
        .0
        .pixels
        .clone()
}

fn ran(harness: &Harness<'static, ViewerApp>) -> Vec<&'static str> {
    harness.state().shown().expect("an image is shown").1.ran()
}

/// The share of pixels that differ between two images of the same size.
fn changed_share(a: &[[u8; 4]], b: &[[u8; 4]]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).filter(|(p, q)| p != q).count() as f64 / a.len() as f64
}

#[test]
fn the_map_switch_shows_the_dem_top_down_and_back_in_3d_reuses_the_render() {
    let mut harness = open(data("pyrenees_crop.png"));
    harness.get_by_label("Map").click();
    settle(&mut harness);
    assert_eq!(harness.state().mode(), super::ViewMode::Map);
    assert_eq!(
        harness.state().map_size(),
        Some([200, 200]),
        "one pixel per cell"
    );
    harness.get_by_label_contains("map 200 x 200");
    harness.get_by_label("3-D").click();
    settle(&mut harness);
    let (_, stats, _) = harness
        .state()
        .shown()
        .expect("the 3-D render is still there");
    assert!(!stats.ran().contains(&"mesh") && !stats.ran().contains(&"horizon"));
}

#[test]
fn a_dem_wider_than_the_map_is_mapped_from_every_kth_sample() {
    // 4201 x 40 samples: more than the map's 4096 pixels, so every second sample (4200 /
    // 4095 rounded up) of every second row is shaded, the first and last kept.
    let dir = scratch("wide-map");
    let harness = map_of_heightmap(dir.path(), [4201, 40], None, Drawn::No, |x, y| {
        1000.0 + 300.0 * (x / 150.0).sin() + y
    });
    let k = 4200usize.div_ceil(MAP_SIDE - 1);
    assert_eq!(k, 2);
    let [w, h] = harness.state().map_size().unwrap();
    assert_eq!(
        (w as usize, h as usize),
        (4200usize.div_ceil(k) + 1, 39usize.div_ceil(k) + 1)
    );
    harness.get_by_label_contains(&format!(
        "a pixel every {:.1} cells",
        4200.0 / (w - 1) as f64
    ));
}

#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn a_map_larger_than_the_devices_textures_is_drawn_in_tiles_without_seams() {
    // A 2101 x 1201 map: in textures of at most 1024 on a side, 3 x 2 tiles. It looks as in
    // one texture of 4096 above the status bar (whose timings differ), fitted and magnified
    // four times over the seam at column 1022: no pixel more than a level apart (the two
    // textures' coordinates round differently), and few that far.
    let dir = scratch("tiled-map");
    let height = |x: f64, y: f64| 1000.0 + 300.0 * (x / 37.0).sin() * (y / 23.0).cos() + y;
    let mut tiled = map_of_heightmap(
        dir.path(),
        [2101, 1201],
        Some(1024),
        Drawn::OnTheDevice,
        height,
    );
    let mut whole = map_of_heightmap(
        dir.path(),
        [2101, 1201],
        Some(4096),
        Drawn::OnTheDevice,
        height,
    );
    assert_eq!(tiled.state().map_size(), Some([2101, 1201]));
    let textures = |h: &Harness<'static, ViewerApp>| h.ctx.tex_manager().read().num_allocated();
    assert_eq!(textures(&tiled), textures(&whole) + 5);
    let picture = |h: &mut Harness<'static, ViewerApp>| {
        let above = h.get_by_label_contains("ms a frame").rect().top() - 4.0;
        let image = h.render().unwrap();
        let rows = (above * h.ctx.pixels_per_point()) as u32;
        image::imageops::crop_imm(&image, 0, 0, image.width(), rows).to_image()
    };
    for zoom in [1.0, 4.0] {
        if zoom != 1.0 {
            pinch(&mut tiled, zoom);
            pinch(&mut whole, zoom);
        }
        let (a, b) = (picture(&mut tiled), picture(&mut whole));
        assert_eq!(a.dimensions(), b.dimensions());
        let apart = |p: &image::Rgba<u8>, q: &image::Rgba<u8>| {
            (0..3).map(|c| p[c].abs_diff(q[c])).max().unwrap()
        };
        let most = a.pixels().zip(b.pixels()).map(|(p, q)| apart(p, q)).max();
        let differ = a.pixels().zip(b.pixels()).filter(|(p, q)| p != q).count();
        let share = differ as f64 / (a.len() / 4) as f64;
        assert!(
            most <= Some(1) && share < 1e-3,
            "zoom {zoom}: {differ} pixels differ ({share:.5}), by {most:?} levels at most"
        );
    }
}

#[test]
fn zooming_into_a_map_shaded_from_every_kth_sample_shades_the_part_in_view_in_full() {
    // 4201 x 900 samples: mapped whole from every second sample (the map's 4096 pixels).
    let dir = scratch("zoomed-map");
    let mut harness = map_of_heightmap(dir.path(), [4201, 900], None, Drawn::No, |x, y| {
        1000.0 + 300.0 * (x / 37.0).sin() * (y / 23.0).cos() + y
    });
    let k = 4200usize.div_ceil(MAP_SIDE - 1) as f64;
    assert!(k > 1.0);
    assert!(
        harness.state().shown_map_window().is_none(),
        "fitted: the whole map suffices"
    );
    pinch(&mut harness, 12.0);
    settle(&mut harness);
    let (image, [x0, y0, x1, y1], spacing) = harness
        .state()
        .shown_map_window()
        .expect("zoomed in, the part in view is shaded at its own scale");
    assert!(
        spacing < k,
        "{spacing} cells a pixel against the whole map's {k}"
    );
    // The part in view: around the grid's middle, and a pixel a sample at that spacing.
    assert!(
        x0 < 2100.0 && x1 > 2100.0 && y0 < 450.0 && y1 > 450.0,
        "{x0} {y0} {x1} {y1}"
    );
    assert_eq!(image.width as f64, (x1 - x0) / spacing + 1.0);
    assert_eq!(image.height as f64, (y1 - y0) / spacing + 1.0);
    harness.get_by_label_contains("the part in view");
    // A sun move shades the whole map and the window again, both for the new sun.
    let whole_before = harness.state().shown_map().unwrap().pixels.clone();
    let window_before = image.pixels.clone();
    harness.state_mut().scene_mut().light = demray::scene::Light::Sun {
        azimuth: 100.0,
        altitude: 20.0,
    };
    harness.step();
    settle(&mut harness);
    assert!(
        harness.state().shown_map().unwrap().pixels != whole_before,
        "the whole map for the new sun"
    );
    let (image, ..) = harness
        .state()
        .shown_map_window()
        .expect("a window for the new sun");
    assert!(image.pixels != window_before, "the window for the new sun");
}

#[test]
fn the_map_and_the_3d_picture_keep_their_own_zoom() {
    let mut harness = open(data("pyrenees_crop.png"));
    harness.get_by_label("Map").click();
    settle(&mut harness);
    // A pinch over the map zooms it; the 3-D picture stays fitted, and the map's zoom waits.
    pinch(&mut harness, 2.0);
    assert_eq!(harness.state().zoom(), 2.0);
    harness.get_by_label("3-D").click();
    settle(&mut harness);
    assert_eq!(harness.state().zoom(), 1.0);
    harness.get_by_label("Map").click();
    settle(&mut harness);
    assert_eq!(harness.state().zoom(), 2.0);
}

#[test]
fn the_map_view_takes_the_scenes_ramp_and_sky_light_and_four_suns() {
    use demray::map::{MapSettings, MapShadows, colour_map, render_map};
    let mut harness = open(data("pyrenees_crop.png"));
    harness.get_by_label("Map").click();
    settle(&mut harness);
    let dem = harness.state().dem().unwrap().0.clone();
    // What `demray hillshade --ramp elevation --shadows sweep` makes of the same DEM and sun.
    let expected = |sky_light: f64, multidirectional: bool| -> Vec<[u8; 4]> {
        let settings = MapSettings {
            azimuth: 315.0,
            altitude: 25.0,
            shadows: MapShadows::Sweep,
            sky_light,
            multidirectional,
            ..MapSettings::default()
        };
        let map = render_map(&dem, &settings, &demray::support::cancel::Cancel::never()).unwrap();
        let ramp = demray::look::ramp::Ramp::preset("elevation").unwrap();
        colour_map(&dem, &map, &ramp)
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2], 255])
            .collect()
    };
    let shown = |harness: &Harness<'static, ViewerApp>| {
        harness
            .state()
            .shown_map()
            .expect("a map is shown")
            .pixels
            .clone()
    };
    assert_eq!(
        harness.state().scene().light,
        demray::scene::Light::Sun {
            azimuth: 315.0,
            altitude: 25.0
        }
    );
    assert!(
        shown(&harness) == expected(0.0, false),
        "the scene's ramp colours the map"
    );
    harness.state_mut().scene_mut().sky_light = 0.6;
    settle(&mut harness);
    assert!(
        shown(&harness) == expected(0.6, false),
        "with the scene's sky light"
    );
    harness.get_by_label("Multidirectional").click();
    settle(&mut harness);
    assert!(shown(&harness) == expected(0.6, true), "and four suns");
}

#[test]
fn the_ramp_picker_recolours_the_terrain_and_keeps_the_mesh() {
    // Tall enough for the side panel's Colour group to be in view.
    let mut harness = open_in(data("pyrenees_crop.png"), [1400.0, 1400.0], Drawn::No);
    let before = shown_pixels(&harness);
    harness.get_by_label("Ramp").click();
    settle(&mut harness);
    harness.get_by_label("greys").click();
    settle(&mut harness);
    assert_eq!(harness.state().scene().ramp, "greys");
    let grey = shown_pixels(&harness);
    assert!(
        changed_share(&before, &grey) > 0.5,
        "the terrain takes the new colours"
    );
    assert!(!ran(&harness).contains(&"mesh") && !ran(&harness).contains(&"shadows"));
}

#[test]
fn opens_with_a_full_render_of_the_terrain() {
    let harness = open(data("pyrenees_crop.png"));
    let app = harness.state();
    let (image, stats, preview) = app.shown().expect("the first render is shown");
    assert!(!preview);
    assert_eq!([image.width, image.height], app.scene().size);
    assert!(
        stats.terrain_pixels > image.pixels.len() / 4,
        "the terrain fills the view"
    );
    assert!(stats.ran().contains(&"mesh") && stats.ran().contains(&"horizon"));
    assert!(app.error().is_none());
    harness.get_by_label("pyrenees_crop.png");
    harness.get_by_label_contains("200 x 200 cells");
}

#[test]
fn moving_the_sun_renders_new_shadows_without_rebuilding_the_mesh() {
    let mut harness = open(data("pyrenees_crop.png"));
    let before = shown_pixels(&harness);
    let lit_before = harness.state().shown().unwrap().1.lit_pixels;
    harness
        .get_by_role_and_label(egui::accesskit::Role::Slider, "Azimuth")
        .set_value_accesskit(135.0);
    settle(&mut harness);
    assert_eq!(
        harness.state().scene().light,
        demray::Light::Sun {
            azimuth: 135.0,
            altitude: 25.0
        }
    );
    let ran = ran(&harness);
    assert!(
        ran.contains(&"horizon") && ran.contains(&"shadows"),
        "{ran:?}"
    );
    assert!(
        !ran.contains(&"mesh") && !ran.contains(&"eye_pass"),
        "{ran:?}"
    );
    let lit_after = harness.state().shown().unwrap().1.lit_pixels;
    assert_ne!(
        lit_before, lit_after,
        "a sun from the south-east lights another share of the terrain"
    );
    let share = changed_share(&before, &shown_pixels(&harness));
    assert!(share > 0.3, "only {share:.2} of the pixels changed");
}

#[test]
fn a_material_change_only_reshades() {
    let mut harness = open(data("pyrenees_crop.png"));
    let before = shown_pixels(&harness);
    harness
        .get_by_role_and_label(egui::accesskit::Role::Slider, "Diffuse red")
        .set_value_accesskit(0.3);
    settle(&mut harness);
    assert!((harness.state().scene().material.diffuse[0] - 0.3).abs() < 1e-6);
    assert_eq!(
        ran(&harness),
        ["shading", "resolve"],
        "the sweep, eye pass and shadows are reused"
    );
    let after = shown_pixels(&harness);
    let share = changed_share(&before, &after);
    assert!(share > 0.1, "only {share:.2} of the pixels changed");
    let red = |px: &[[u8; 4]]| px.iter().map(|p| p[0] as u64).sum::<u64>();
    assert!(
        red(&after) < red(&before),
        "less diffuse red makes the terrain less red"
    );
}

/// Compares the window with `tests/snapshots/NAME.png`, leaving out the status bar, whose
/// timings differ from run to run.
fn snapshot_without_timings(harness: &mut Harness<'static, ViewerApp>, name: &str) {
    let status_bar = harness.get_by_label_contains("ms a frame").rect();
    let size = harness.ctx.content_rect().size();
    harness.mask(egui::Rect::from_min_max(
        egui::pos2(0.0, status_bar.top() - 4.0),
        size.to_pos2(),
    ));
    harness.snapshot(name);
}

/// A file dropped on the window, as the windowing layer hands it over.
#[derive(Debug)]
struct DroppedPath(PathBuf);

impl egui::DroppedFile for DroppedPath {
    fn path(&self) -> &Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

/// Drops a file that is no DEM on the window. A fixed path: the message, path included, is
/// part of a snapshot. The file is removed once the drop is handled, and the tests that drop
/// it take turns, so that none removes it before another has read it.
fn drop_a_broken_file(harness: &mut Harness<'static, ViewerApp>) {
    static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _turn = TURN.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    let broken =
        tempfile::TempPath::try_from_path(std::env::temp_dir().join("demray-viewer-broken.hgt"))
            .unwrap();
    std::fs::write(&broken, vec![7u8; 1000]).unwrap(); // no SRTM tile has 1000 bytes
    harness
        .input_mut()
        .dropped_files
        .push(std::sync::Arc::new(DroppedPath(broken.to_path_buf())));
    settle(harness);
}

#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn a_broken_files_message_looks_as_in_its_snapshot() {
    let mut harness = open_in(
        data("pyrenees_crop.png"),
        [1400.0, 900.0],
        Drawn::OnTheDevice,
    );
    drop_a_broken_file(&mut harness);
    snapshot_without_timings(&mut harness, "drop_error");
}

#[test]
fn dropping_a_broken_file_shows_why_and_keeps_the_terrain() {
    let mut harness = open(data("pyrenees_crop.png"));
    let before = shown_pixels(&harness);
    drop_a_broken_file(&mut harness);
    let error = harness
        .state()
        .error()
        .expect("the failure is reported")
        .to_owned();
    assert!(error.contains("demray-viewer-broken.hgt"), "{error}");
    harness.get_by_label_contains("Could not open demray-viewer-broken.hgt");
    let (_, paths) = harness.state().dem().unwrap();
    assert!(
        paths[0].ends_with("pyrenees_crop.png"),
        "the old terrain stays"
    );
    assert_eq!(shown_pixels(&harness), before);

    // The app carries on: the next change renders as usual.
    harness
        .get_by_role_and_label(egui::accesskit::Role::Slider, "Altitude")
        .set_value_accesskit(40.0);
    settle(&mut harness);
    assert!(changed_share(&before, &shown_pixels(&harness)) > 0.1);
}

/// Cuts `cols` x `rows` samples from (`col0`, `row0`) of the bundled tile into `path` with
/// `gdal_translate -srcwin`.
fn cut_bundled(path: &Path, col0: usize, row0: usize, side: usize) {
    let cut = std::process::Command::new("gdal_translate")
        .args(["-q", "-srcwin"])
        .args([col0, row0, side, side].map(|v| v.to_string()))
        .arg(bundled())
        .arg(path)
        .status();
    assert!(
        cut.is_ok_and(|s| s.success()),
        "gdal_translate (apt's gdal-bin) must cut {}",
        path.display()
    );
}

#[test]
#[ignore = "needs gdal-bin (gdal_translate)"]
fn dropping_four_tiles_together_opens_them_as_one_dem() {
    // A 201 x 201 piece of the Pyrenees, and its four quarters sharing their edge row and
    // column as SRTM tiles do.
    let dir = scratch("mosaic");
    let whole = dir.path().join("whole.tif");
    cut_bundled(&whole, 500, 500, 201);
    let quarters: Vec<PathBuf> = [(0, 0), (100, 0), (0, 100), (100, 100)]
        .iter()
        .map(|(c, r)| {
            let path = dir.path().join(format!("q{c}_{r}.tif"));
            cut_bundled(&path, 500 + c, 500 + r, 101);
            path
        })
        .collect();
    let mut harness = open(whole);
    let before = shown_pixels(&harness);
    let heights = harness.state().dem().unwrap().0.heights.clone();
    for path in &quarters {
        harness
            .input_mut()
            .dropped_files
            .push(std::sync::Arc::new(DroppedPath(path.clone())));
    }
    settle(&mut harness);
    assert_eq!(harness.state().error(), None);
    let (dem, paths) = harness.state().dem().unwrap();
    assert_eq!(paths, &quarters[..], "the four files are the open DEM");
    assert_eq!((dem.width, dem.height), (201, 201));
    assert!(
        dem.heights == heights,
        "the mosaic holds the whole piece's heights"
    );
    harness.get_by_label("q0_0.tif + q100_0.tif + q0_100.tif + q100_100.tif");
    assert_eq!(
        shown_pixels(&harness),
        before,
        "the same terrain renders the same, with no seam"
    );
}

/// The Pyrenees upsampled to `side` x `side` float32 cells in Deflate strips or 256 x 256
/// tiles, made once with gdal_translate and kept under one fixed name, so repeated runs
/// neither wait for it nor leave copies behind.
fn large_geotiff(side: usize, tiled: bool) -> PathBuf {
    static MADE: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());
    let layout = if tiled { "tiled" } else { "strips" };
    let path = std::env::temp_dir().join(format!("demray-viewer-large-{side}-{layout}.tif"));
    let mut made = MADE.lock().unwrap_or_else(|poisoned| poisoned.into_inner());
    if made.contains(&path) {
        return path;
    }
    // Written under a process's own name first, so a run stopped half way never leaves a
    // broken file to reuse.
    let partial = path.with_extension(format!("{}.tif", std::process::id()));
    let size = side.to_string();
    let ok = path.exists()
        || std::process::Command::new("gdal_translate")
            .args([
                "-q", "-ot", "Float32", "-outsize", &size, &size, "-r", "bilinear",
            ])
            .args(["-co", "COMPRESS=DEFLATE", "-co", "BIGTIFF=IF_SAFER"])
            .args(if tiled {
                &["-co", "TILED=YES"][..]
            } else {
                &[]
            })
            .arg(bundled())
            .arg(&partial)
            .status()
            .is_ok_and(|s| s.success())
            && std::fs::rename(&partial, &path).is_ok();
    assert!(
        ok,
        "gdal_translate (apt's gdal-bin) must make {}",
        path.display()
    );
    made.push(path.clone());
    path
}

#[test]
#[ignore = "needs gdal-bin (gdal_translate)"]
fn a_large_file_shows_a_coarse_picture_before_its_full_grid_has_loaded() {
    coarse_picture_before_full_grid(large_geotiff(9608, false), 9608);
}

/// The 20000 x 20000 float32 tiled GeoTIFF (1.6 GB of heights) that the large-file goals
/// are set on: a copy from its tiles' top rows first. About 4 GB at the peak, so left to
/// `cargo test -- --ignored` (`--nocapture` prints when each picture came).
#[test]
#[ignore = "needs gdal-bin and 4 GB of memory: a 20000^2 file of 1.6 GB"]
fn a_20000_square_tiled_file_shows_a_coarse_picture_before_its_full_grid_has_loaded() {
    coarse_picture_before_full_grid(large_geotiff(20000, true), 20000);
}

/// Drops `large` (`side` x `side` cells) on the viewer and follows the load: the coarse
/// copy's first picture comes before the full grid, which keeps the view set on the copy.
/// Prints when each came.
fn coarse_picture_before_full_grid(large: PathBuf, side: usize) {
    let mut harness = open(data("pyrenees_crop.png"));
    let old_triangles = harness.state().shown().unwrap().1.triangles;
    harness
        .input_mut()
        .dropped_files
        .push(std::sync::Arc::new(DroppedPath(large.clone())));
    let start = Instant::now();
    harness.step();
    let (mut coarse_open, mut coarse_shown, mut coarse_scene) = (None, None, None);
    let mut first_picture = None;
    while harness.state().is_loading() {
        assert!(start.elapsed() < Duration::from_secs(300), "still loading");
        harness.step();
        let app = harness.state();
        let on_coarse = app.is_coarse() && app.dem().is_some_and(|(_, p)| p[0] == large);
        // The coarse DEM's own render, not the old terrain's last one: first its preview,
        // then the full render.
        let pictured = app
            .shown()
            .is_some_and(|(_, stats, _)| stats.triangles != old_triangles);
        let rendered = pictured && app.shown().is_some_and(|(_, _, preview)| !preview);
        if first_picture.is_none() && on_coarse && pictured {
            first_picture = Some(start.elapsed());
        }
        if coarse_open.is_none() && on_coarse {
            coarse_open = Some(start.elapsed());
            coarse_scene = Some(app.scene().clone());
        }
        if coarse_shown.is_none() && on_coarse && rendered {
            coarse_shown = Some(start.elapsed());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let loaded = start.elapsed();
    let coarse_open = coarse_open.expect("the coarse copy was open while the file loaded");
    eprintln!(
        "coarse copy open after {coarse_open:?}, its preview shown after {first_picture:?} \
         and its full render after {coarse_shown:?}, full grid after {loaded:?}"
    );
    assert!(coarse_open < loaded);
    let app = harness.state();
    assert!(!app.is_coarse());
    let (dem, _) = app.dem().unwrap();
    assert_eq!((dem.width, dem.height), (side, side));
    let scene = coarse_scene.unwrap();
    assert_eq!(
        (app.scene().eye, app.scene().target),
        (scene.eye, scene.target),
        "the full grid keeps the view set on the coarse copy"
    );
}

#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn hovering_a_file_shows_the_drop_overlay() {
    let mut harness = open_in(
        data("pyrenees_crop.png"),
        [1400.0, 900.0],
        Drawn::OnTheDevice,
    );
    let plain = harness.render().unwrap();
    harness.input_mut().hovered_files.push(egui::HoveredFile {
        path: Some(bundled()),
        ..Default::default()
    });
    harness.step();
    let overlaid = harness.render().unwrap();
    let brightness = |img: &image::RgbaImage| {
        img.pixels().map(|p| p[1] as u64).sum::<u64>() / img.pixels().len() as u64
    };
    assert!(
        brightness(&overlaid) * 2 < brightness(&plain),
        "the overlay dims the window"
    );
    snapshot_without_timings(&mut harness, "drop_overlay");
}

/// File > Export…, the path typed over the default, the `size` preset, Export: the dialog
/// then asks whether to replace a file of that name, or starts the export.
fn click_export(harness: &mut Harness<'static, ViewerApp>, png: &Path, size: &str) {
    harness.get_by_label("File").click();
    harness.run();
    harness.get_by_label("Export…").click();
    harness.run();
    harness.get_by_label("PNG file").focus();
    harness.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    harness
        .get_by_label("PNG file")
        .type_text(&png.display().to_string());
    harness.run();
    harness.get_by_label(size).click();
    harness.run();
    harness.get_by_label("Export").click();
    // Stepped, not run: a started export keeps the window repainting its progress.
    harness.step();
    harness.step();
}

/// An export through the dialog, replacing a file of that name when asked.
fn export_through_the_dialog(harness: &mut Harness<'static, ViewerApp>, png: &Path, size: &str) {
    click_export(harness, png, size);
    if let Some(replace) = harness.query_by_label("Replace it") {
        replace.click();
    }
    settle(harness);
}

#[test]
fn export_writes_a_png_of_the_chosen_size_its_sidecar_and_a_command_that_remakes_it() {
    let mut harness = open(data("pyrenees_crop.png"));
    let dir = scratch("export");
    let png = dir.path().join("still.png");
    export_through_the_dialog(&mut harness, &png, "1920 x 1080");
    harness.get_by_label_contains("Wrote");

    let written = image::open(&png).expect("the still is a PNG");
    assert_eq!((written.width(), written.height()), (1920, 1080));
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("still.json")).unwrap())
            .unwrap();
    // The export rendered with the viewer's load: the surface and the mipmap were not made
    // again for it.
    let ran = sidecar["stats"]["ran"]
        .as_array()
        .expect("the stages that ran");
    assert!(ran.iter().any(|s| s == "mesh"), "{ran:?}");
    assert!(
        !ran.iter().any(|s| s == "surface" || s == "pyramid"),
        "the export fitted the DEM again: {ran:?}"
    );
    let scene: demray::Scene = serde_json::from_value(sidecar["scene"].clone()).unwrap();
    assert_eq!(
        scene,
        demray::Scene {
            size: [1920, 1080],
            ..harness.state().scene().clone()
        }
    );
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    assert_eq!(names.len(), 2, "no temporary file is left: {names:?}");
    let file = demray::scene::file::SceneFile::read(&dir.path().join("still.json")).unwrap();
    assert_eq!(file.scene, scene);
    assert_eq!(file.dem.paths, [data("pyrenees_crop.png")]);

    // The command line of the sidecar, run, writes the same pixels.
    let again = dir.path().join("again.png");
    let command = sidecar["command_line"].as_str().unwrap().replace(
        &format!("-o {}", png.display()),
        &format!("-o {}", again.display()),
    );
    run_command_line(&command);
    assert_eq!(image::open(&again).unwrap().to_rgba8(), written.to_rgba8());

    // The sidecar is a scene file: rendered from it, the same pixels again.
    let from_scene = dir.path().join("from-scene.png");
    run_command_line(&format!(
        "demray render --scene '{}' -o '{}'",
        dir.path().join("still.json").display(),
        from_scene.display()
    ));
    assert_eq!(
        image::open(&from_scene).unwrap().to_rgba8(),
        written.to_rgba8()
    );
}

/// The largest still, through the dialog, of the whole Pyrenees tile: 33 million pixels and
/// about 3 GB at the peak, so left to `cargo test -- --ignored`.
#[test]
#[ignore = "needs 3 GB of memory: a still of 33 million pixels"]
fn export_of_the_largest_still_through_the_dialog() {
    let mut harness = open(bundled());
    let dir = scratch("largest");
    let png = dir.path().join("largest.png");
    let start = Instant::now();
    export_through_the_dialog(&mut harness, &png, "7680 x 4320");
    eprintln!(
        "7680 x 4320 exported in {:.1} s",
        start.elapsed().as_secs_f64()
    );
    harness.get_by_label_contains("Wrote");
    let written = image::open(&png).expect("the still is a PNG");
    assert_eq!((written.width(), written.height()), (7680, 4320));
    assert!(
        dir.path().join("largest.json").exists(),
        "the sidecar is written"
    );
}

#[test]
fn an_export_that_cannot_be_written_says_why_and_leaves_no_file() {
    let mut harness = open(data("pyrenees_crop.png"));
    // Where the still should go there is a folder of the user's: the rename onto it fails
    // after the image was written to a temporary file, which must not be left behind.
    let dir = scratch("unwritable");
    let png = dir.path().join("still.png");
    std::fs::create_dir(&png).unwrap();
    std::fs::write(png.join("keep.txt"), "the user's").unwrap();
    export_through_the_dialog(&mut harness, &png, "1920 x 1080");
    harness.get_by_label_contains("cannot write");
    let names = |dir: &Path| -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        names
    };
    assert_eq!(
        names(dir.path()),
        ["still.png"],
        "no temporary file, no sidecar"
    );
    assert_eq!(
        names(&png),
        ["keep.txt"],
        "the folder in the way is untouched"
    );

    // The sidecar's name is taken by something demray did not write: nothing is written.
    let dir = scratch("unwritable-sidecar");
    let png = dir.path().join("still.png");
    std::fs::create_dir(dir.path().join("still.json")).unwrap();
    export_through_the_dialog(&mut harness, &png, "1920 x 1080");
    harness.get_by_label_contains("is not a scene file demray wrote");
    assert_eq!(
        names(dir.path()),
        ["still.json"],
        "no still without its scene"
    );
}

#[test]
fn an_existing_png_and_json_survive_an_export_that_fails() {
    let mut harness = open(data("pyrenees_crop.png"));
    let dir = scratch("keep-old");
    let (png, json) = (dir.path().join("still.png"), dir.path().join("still.json"));
    std::fs::write(&png, "the user's picture").unwrap();
    std::fs::write(&json, r#"{"notes": "the user's"}"#).unwrap();
    // Asked first: keeping the file starts no export.
    click_export(&mut harness, &png, "1920 x 1080");
    harness.get_by_label("still.png exists.");
    harness.get_by_label("Keep it").click();
    settle(&mut harness);
    assert!(harness.query_by_label_contains("Wrote").is_none());
    // Replaced on request, the sidecar's name is the user's own JSON: refused, both kept.
    export_through_the_dialog(&mut harness, &png, "1920 x 1080");
    harness.get_by_label_contains("is not a scene file demray wrote");
    assert_eq!(std::fs::read_to_string(&png).unwrap(), "the user's picture");
    assert_eq!(
        std::fs::read_to_string(&json).unwrap(),
        r#"{"notes": "the user's"}"#
    );
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        2,
        "no temporary file is left"
    );
    // A sidecar demray wrote is replaced with its still.
    std::fs::remove_file(&json).unwrap();
    export_through_the_dialog(&mut harness, &png, "1920 x 1080");
    harness.get_by_label_contains("Wrote");
    let first = std::fs::read(&json).unwrap();
    export_through_the_dialog(&mut harness, &png, "3840 x 2160");
    harness.get_by_label_contains("Wrote");
    assert_ne!(std::fs::read(&json).unwrap(), first);
    assert_eq!(image::open(&png).unwrap().width(), 3840);
}

/// Storage as eframe's own file storage keeps it: strings by key, written to a file on flush
/// and read back from it at start-up.
struct FileStorage {
    path: PathBuf,
    values: std::collections::BTreeMap<String, String>,
}

impl FileStorage {
    fn open(path: PathBuf) -> FileStorage {
        let values = std::fs::read_to_string(&path)
            .map(|s| serde_json::from_str(&s).expect("the settings file parses"))
            .unwrap_or_default();
        FileStorage { path, values }
    }
}

impl eframe::Storage for FileStorage {
    fn get_string(&self, key: &str) -> Option<String> {
        self.values.get(key).cloned()
    }

    fn set_string(&mut self, key: &str, value: String) {
        self.values.insert(key.to_owned(), value);
    }

    fn remove_string(&mut self, key: &str) {
        self.values.remove(key);
    }

    fn flush(&mut self) {
        std::fs::write(&self.path, serde_json::to_string(&self.values).unwrap()).unwrap();
    }
}

#[test]
fn settings_persist_between_runs() {
    let dir = scratch("persist");
    let file = dir.path().join("app.json");
    let mut first = open(data("pyrenees_crop.png"));
    first
        .get_by_role_and_label(egui::accesskit::Role::Slider, "Azimuth")
        .set_value_accesskit(135.0);
    first
        .get_by_role_and_label(egui::accesskit::Role::Slider, "Diffuse red")
        .set_value_accesskit(0.3);
    set_samples_at_rest(&mut first, 2);
    settle(&mut first);
    let scene = first.state().scene().clone();
    let mut storage = FileStorage::open(file.clone());
    eframe::App::save(first.state_mut(), &mut storage);
    eframe::Storage::flush(&mut storage);
    drop(first);

    // A second run, started without a DEM: the last one opens with the last scene.
    let storage = FileStorage::open(file);
    let mut second = Harness::builder()
        .with_size([1400.0, 900.0])
        .wgpu()
        .build_eframe(move |cc| {
            ViewerApp::with_storage(cc, Some(&storage), Vec::new(), None, bundled())
        });
    settle(&mut second);
    assert_eq!(second.state().error(), None);
    second.get_by_label("pyrenees_crop.png");
    assert_eq!(second.state().scene(), &scene);
    assert_eq!(second.state().samples_at_rest, 2);
    assert!(
        second.state().shown().is_some(),
        "it renders the restored scene"
    );
}

#[test]
fn a_heightmap_is_read_again_at_the_scale_set_for_it() {
    let mut harness = open(data("puget_16bit.png"));
    harness.get_by_label_contains("cell 30.0 x 30.0 m");
    for (name, value) in [("Metres per unit", 0.1), ("Metres between samples", 160.0)] {
        harness
            .get_by_role_and_label(egui::accesskit::Role::SpinButton, name)
            .set_value_accesskit(value);
        harness.run();
    }
    // Below the fold of the side panel: pressed as a screen reader would.
    harness.get_by_label("Read again").click_accesskit();
    settle(&mut harness);
    assert_eq!(harness.state().error(), None);
    harness.get_by_label_contains("cell 160.0 x 160.0 m");

    // The export's command line reads the file at the same scale.
    let dir = scratch("heightmap");
    let png = dir.path().join("still.png");
    export_through_the_dialog(&mut harness, &png, "1920 x 1080");
    let sidecar: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(png.with_extension("json")).unwrap())
            .unwrap();
    let line = sidecar["command_line"].as_str().unwrap();
    assert!(
        line.contains("--png-vertical-scale=0.1") && line.contains("--png-cell-size=160"),
        "{line}"
    );
}

/// The process's resident memory in bytes (Linux).
fn resident_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .expect("VmRSS in /proc/self/status");
    let kb: u64 = line.split_whitespace().nth(1).unwrap().parse().unwrap();
    kb * 1024
}

/// Resident memory is the whole process's: this test runs itself again alone, in a child
/// process, so that other tests' memory does not count.
#[test]
fn a_thousand_slider_moves_show_the_newest_scene_and_give_the_memory_back() {
    const ALONE: &str = "DEMRAY_TEST_ALONE";
    if std::env::var_os(ALONE).is_none() {
        // The harness names a test by its path below the crate.
        let (_, module) = module_path!()
            .split_once("::")
            .expect("a module of the crate");
        let name = format!(
            "{module}::a_thousand_slider_moves_show_the_newest_scene_and_give_the_memory_back"
        );
        let run = std::process::Command::new(std::env::current_exe().unwrap())
            .args(["--exact", &name, "--nocapture"])
            .env(ALONE, "1")
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&run.stdout);
        assert!(
            run.status.success(),
            "the test failed when run alone: {stdout}{}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(
            stdout.contains("1 passed"),
            "{name} did not run alone: {stdout}"
        );
        return;
    }
    let mut harness = open(data("pyrenees_crop.png"));
    // One move first, so that every cache the moves use exists before measuring.
    harness
        .get_by_role_and_label(egui::accesskit::Role::Slider, "Azimuth")
        .set_value_accesskit(200.0);
    settle(&mut harness);
    let before = resident_bytes();
    for i in 0..1000 {
        let azimuth = 100.0 + (i as f64 * 7.3) % 200.0;
        harness
            .get_by_role_and_label(egui::accesskit::Role::Slider, "Azimuth")
            .set_value_accesskit(azimuth);
        harness.step();
    }
    settle(&mut harness);
    let after = resident_bytes();
    let app = harness.state();
    let newest = 100.0 + (999.0 * 7.3) % 200.0;
    assert!(
        matches!(app.scene().light, demray::scene::Light::Sun { azimuth, .. } if (azimuth - newest).abs() < 1e-9),
        "{:?}",
        app.scene().light
    );
    // What is shown is the full render of that newest scene.
    let (image, _, preview) = app.shown().expect("an image is shown");
    assert!(!preview);
    let (dem, _) = app.dem().unwrap();
    let mut renderer = demray::Renderer::new(dem.clone());
    let fresh = renderer
        .render(app.scene(), &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    assert!(
        fresh.image.pixels == image.pixels,
        "the newest scene is the one shown"
    );
    let growth = after as f64 / before as f64 - 1.0;
    eprintln!(
        "resident memory {:.1} MB before, {:.1} MB after: {:+.1} %",
        before as f64 / 1e6,
        after as f64 / 1e6,
        100.0 * growth
    );
    assert!(growth.abs() <= 0.10, "{:+.1} %", 100.0 * growth);
}

#[test]
fn the_animation_panel_adds_jumps_to_deletes_and_exports_keyframes() {
    use egui::accesskit::Role;
    let mut harness = open(data("pyrenees_crop.png"));
    // Below the fold of the side panel: pressed as a screen reader would.
    harness.get_by_label("Animation").click_accesskit();
    harness.run();
    harness.get_by_label("Add keyframe").click_accesskit();
    harness.run();
    let first = harness.state().scene().clone();
    harness
        .get_by_role_and_label(Role::Slider, "Azimuth")
        .set_value_accesskit(90.0);
    settle(&mut harness);
    for _ in 0..2 {
        harness.get_by_label("Add keyframe").click_accesskit();
        harness.run();
    }
    harness.get_by_label_contains("3. 4.0 s, sun 90°");
    harness.get_by_label("Delete 3").click_accesskit();
    harness.run();
    assert!(harness.query_by_label_contains("3. 4.0 s").is_none());
    harness.get_by_label("Go to 1").click_accesskit();
    settle(&mut harness);
    assert_eq!(harness.state().scene(), &first);

    // A small animated PNG: 4 frames a second over the 2 s between the keyframes.
    let dir = scratch("animation");
    let video = dir.path().join("sun.png");
    harness.get_by_label("Video file").focus();
    harness.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
    harness
        .get_by_label("Video file")
        .type_text(&video.display().to_string());
    for (name, value) in [
        ("Video width", 160.0),
        ("height", 90.0),
        ("Frames a second", 4.0),
    ] {
        harness
            .get_by_role_and_label(Role::SpinButton, name)
            .set_value_accesskit(value);
        harness.run();
    }
    harness.get_by_label("Export animation").click_accesskit();
    settle(&mut harness);
    harness.get_by_label_contains("Wrote 8 frames");
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&video).unwrap(),
    ));
    let reader = decoder.read_info().unwrap();
    let info = reader.info();
    assert_eq!((info.width, info.height), (160, 90));
    assert_eq!(info.animation_control().map(|a| a.num_frames), Some(8));
    // The keyframe file beside it is the one `demray animate --keyframes` reads.
    let keyframes =
        demray::animation::keyframes::KeyframeFile::read(&video.with_extension("keyframes.json"))
            .unwrap();
    assert_eq!(keyframes.keyframes.len(), 2);
    assert_eq!(keyframes.keyframes[0].scene, first);
}

/// Runs a command line as the shell would split it, through this binary's own command-line
/// front end (the test is part of the binary, so no second process is needed).
fn run_command_line(command: &str) {
    let split = std::process::Command::new("sh")
        .arg("-c")
        .arg(format!("set -- {command}; printf '%s\\0' \"$@\""))
        .output()
        .unwrap();
    assert!(split.status.success(), "sh could not split {command}");
    let words: Vec<String> = String::from_utf8(split.stdout)
        .unwrap()
        .split_terminator('\0')
        .map(str::to_owned)
        .collect();
    let args = <crate::cli::Args as clap::Parser>::try_parse_from(&words)
        .unwrap_or_else(|e| panic!("{command}: {e}"));
    crate::cli::run(args).unwrap_or_else(|e| panic!("{command}: {e}"));
}

/// Sets the Samples at rest slider to `n` (samples a pixel along each side).
fn set_samples_at_rest(harness: &mut Harness<'static, ViewerApp>, n: u32) {
    harness
        .get_by_role_and_label(egui::accesskit::Role::Slider, "Samples at rest")
        .set_value_accesskit(n as f64);
    harness.step();
}

/// `scene` rendered as `demray render --samples=N` renders it, on a renderer of its own.
fn still(dem: &std::sync::Arc<demray::dem::Dem>, scene: &demray::Scene, n: u32) -> Vec<[u8; 4]> {
    let scene = demray::Scene {
        samples: n,
        ..scene.clone()
    };
    let mut renderer = demray::Renderer::new(dem.clone());
    let frame = renderer
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .unwrap();
    frame.image.pixels
}

#[test]
fn the_view_at_rest_converges_to_the_still_of_as_many_samples() {
    let mut harness = open(data("pyrenees_crop.png"));
    harness.state_mut().scene_mut().size = [160, 90];
    set_samples_at_rest(&mut harness, 2);
    settle(&mut harness);
    let app = harness.state();
    assert_eq!(app.refinement(), Some([4, 4]), "all 2 x 2 samples are in");
    harness.get_by_label("converged, 2 x 2 samples");
    let (dem, _) = app.dem().unwrap();
    let (image, _, preview) = app.shown().unwrap();
    assert!(!preview);
    assert!(
        image.pixels == still(dem, app.scene(), 2),
        "the picture at rest is the still of 2 x 2 samples a pixel"
    );
    assert!(
        image.pixels != still(dem, app.scene(), 1),
        "and not the one-sample render"
    );
}

/// The refinement at rest renders its samples apart: a change after it finds the view's
/// own frame cached, as it would have without the refinement.
#[test]
fn after_a_rest_a_material_change_still_only_reshades() {
    use super::worker::{Quality, Reply};
    let (mut worker, _, mut scene) = worker_on_the_crop([160, 90]);
    let rested = worker.render(&scene, Quality::Full, 2);
    replies_until(
        &worker,
        |r| matches!(r, Reply::Accumulated { generation, samples: 4, .. } if *generation == rested),
    );
    scene.material.diffuse[0] = 0.3;
    let changed = worker.render(&scene, Quality::Full, 2);
    let replies = replies_until(
        &worker,
        |r| matches!(r, Reply::Rendered { generation, .. } if *generation == changed),
    );
    let Some(Reply::Rendered { frame, .. }) = replies.last() else {
        unreachable!()
    };
    assert_eq!(
        frame.stats.ran(),
        ["shading", "resolve"],
        "the sweep, eye pass and shadows of the view are reused"
    );
}

/// A worker with the Pyrenees crop open, the crop, and its default scene at `size`.
fn worker_on_the_crop(
    size: [u32; 2],
) -> (
    super::worker::Worker,
    std::sync::Arc<demray::dem::Dem>,
    demray::Scene,
) {
    use super::worker::{Reply, Worker};
    let mut worker = Worker::spawn(egui::Context::default());
    worker.open(
        super::files::DemFiles::one(data("pyrenees_crop.png")),
        Default::default(),
    );
    let opened = replies_until(&worker, |r| matches!(r, Reply::Opened { .. }));
    let Some(Reply::Opened { dem, .. }) = opened.into_iter().last() else {
        unreachable!()
    };
    let mut scene = demray::Scene {
        size,
        ..demray::Scene::default()
    };
    scene.aim_at(&dem);
    (worker, dem, scene)
}

/// The replies of `worker` until `last` says one is the last wanted, in order.
fn replies_until(
    worker: &super::worker::Worker,
    mut last: impl FnMut(&super::worker::Reply) -> bool,
) -> Vec<super::worker::Reply> {
    let start = Instant::now();
    let mut replies = Vec::new();
    loop {
        for reply in worker.replies() {
            let done = last(&reply);
            replies.push(reply);
            if done {
                return replies;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the worker has not answered in two minutes"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The worker's replies are read one by one here, none drained unseen as the app drains them
/// between frames.
#[test]
fn a_change_while_the_view_rests_starts_its_samples_again() {
    use super::worker::{Quality, Reply};
    let (mut worker, dem, mut scene) = worker_on_the_crop([320, 180]);
    let sampled = |replies: &[Reply], generation: u64| -> Vec<u32> {
        replies
            .iter()
            .filter_map(|r| match r {
                Reply::Accumulated {
                    generation: g,
                    samples,
                    of: 16,
                    ..
                } if *g == generation => Some(*samples),
                _ => None,
            })
            .collect()
    };

    let first = worker.render(&scene, Quality::Full, 4);
    let before = replies_until(
        &worker,
        |r| matches!(r, Reply::Accumulated { generation, samples: 4, .. } if *generation == first),
    );
    // Pairs only, whose mean lies on the pixels' centres.
    assert_eq!(sampled(&before, first), [2, 4]);
    // The sun moves while the first scene's samples are being added.
    scene.light = demray::Light::Sun {
        azimuth: 135.0,
        altitude: 25.0,
    };
    let second = worker.render(&scene, Quality::Full, 4);
    let after = replies_until(
        &worker,
        |r| matches!(r, Reply::Accumulated { generation, samples: 16, .. } if *generation == second),
    );
    let starts = after
        .iter()
        .position(|r| matches!(r, Reply::Rendered { generation, .. } if *generation == second))
        .expect("the new scene's one-sample render");
    assert!(
        sampled(&after[starts..], first).is_empty(),
        "the first scene's samples stop once the sun moves"
    );
    assert_eq!(
        sampled(&after, second),
        (2..=16).step_by(2).collect::<Vec<_>>(),
        "counted again from the start"
    );
    let Some(Reply::Accumulated { image, .. }) = after.last() else {
        unreachable!()
    };
    assert!(
        image.pixels == still(&dem, &scene, 4),
        "the new scene's samples alone: the still of 4 x 4 samples a pixel"
    );
}

#[test]
fn an_export_takes_the_samples_at_rest_and_writes_the_converged_picture() {
    let mut harness = open(data("pyrenees_crop.png"));
    harness.state_mut().scene_mut().size = [160, 90];
    set_samples_at_rest(&mut harness, 3);
    settle(&mut harness);
    assert_eq!(harness.state().refinement(), Some([9, 9]));
    let converged = shown_pixels(&harness);
    let dir = scratch("converged");
    let png = dir.path().join("still.png");
    export_through_the_dialog(&mut harness, &png, "160 x 90");
    harness.get_by_label_contains("Wrote");
    harness.get_by_label_contains("--samples=3");
    let file = demray::scene::file::SceneFile::read(&png.with_extension("json")).unwrap();
    assert_eq!(file.scene.samples, 3, "the view's samples at rest");
    let written = image::open(&png).unwrap().to_rgba8();
    assert_eq!((written.width(), written.height()), (160, 90));
    let written: Vec<[u8; 4]> = written.pixels().map(|p| p.0).collect();
    assert!(written == converged, "the still is the converged view");
}

/// The Back end menu: each choice draws the next frame, and the status bar names what drew
/// it. The GPU here is Mesa's lavapipe, which `auto` leaves for the CPU.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_back_end_menu_switches_what_draws_and_the_status_bar_names_it() {
    let mut harness = open_in(bundled(), [1400.0, 900.0], Drawn::No);
    harness.get_by_label_contains("ms on the CPU");
    for (choice, named) in [("GPU", "ms on the GPU: "), ("CPU", "ms on the CPU")] {
        harness.get_by_label("Back end").click();
        harness.run();
        harness.get_by_label(choice).click();
        settle(&mut harness);
        harness.get_by_label_contains(named);
        assert_eq!(harness.state().error(), None);
    }
    assert_eq!(harness.state().backend, BackendChoice::Cpu);
}

/// Drops `paths` on the window together.
fn drop_files(harness: &mut Harness<'static, ViewerApp>, paths: &[PathBuf]) {
    for path in paths {
        harness
            .input_mut()
            .dropped_files
            .push(std::sync::Arc::new(DroppedPath(path.clone())));
    }
    settle(harness);
}

#[test]
fn dropped_vector_files_are_drawn_over_the_terrain_listed_and_hidden_at_will() {
    let dem = data("bigtujunga_crop_utm11.tif");
    let mut harness = open(dem.clone());
    let bare = shown_pixels(&harness);
    // A GPX track and a shapefile with the files it keeps beside it, dropped together.
    let overlay = |name: &str| data("overlay").join(name);
    let dropped = [
        "trail.gpx",
        "lakes.shp",
        "lakes.shx",
        "lakes.dbf",
        "lakes.prj",
    ]
    .map(overlay);
    drop_files(&mut harness, &dropped);
    assert_eq!(harness.state().error(), None);
    let listed: Vec<PathBuf> = (harness.state().scene().overlays.iter())
        .map(|o| o.path.clone())
        .collect();
    assert_eq!(listed, [overlay("trail.gpx"), overlay("lakes.shp")]);
    let (_, paths) = harness.state().dem().unwrap();
    assert_eq!(paths, [dem], "the DEM stays open");
    let drawn = shown_pixels(&harness);
    let trail_red = |p: &[u8; 4]| p[0] > 150 && p[1] < 90 && p[2] < 90;
    let red = |pixels: &[[u8; 4]]| pixels.iter().filter(|p| trail_red(p)).count();
    assert_eq!(red(&bare), 0, "the bare terrain has no trail's red");
    assert!(
        red(&drawn) > 200,
        "the trail is drawn: {} red pixels",
        red(&drawn)
    );
    assert!(changed_share(&bare, &drawn) > 0.01, "the lakes are filled");

    // Unticked in the Overlays group, both leave the picture as it was.
    for name in ["trail.gpx", "lakes.shp"] {
        // By its accessibility action: the group lies below the panel's fold.
        harness.get_by_label(name).click_accesskit();
        harness.step();
    }
    settle(&mut harness);
    assert!(harness.state().scene().overlays.iter().all(|o| !o.shown));
    let hidden = shown_pixels(&harness);
    assert!(
        hidden == bare,
        "{} of the pixels differ",
        changed_share(&bare, &hidden)
    );
}
