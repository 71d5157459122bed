//! The map view against GDAL on real DEMs: exports open in `gdalinfo` with the DEM's CRS and
//! transform, the plain and the multidirectional hillshade correlate with `gdaldem
//! hillshade`, the indirect shadow decision agrees with the exact one, the exact one is a ray
//! at every sample although only the samples its bounding sweeps leave unsure cast one, the
//! sky-view factor's
//! GeoTIFF lies on the DEM's grid, and a colour file gives the colours of `gdaldem
//! color-relief`. Needs GDAL's command-line tools (gdal-bin).
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::Command;

use demray::dem::format::load;
use demray::look::ramp::Ramp;
use demray::map::{MapSettings, MapShadows, render_map};

const PYRENEES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");
const SAN_GABRIEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/bigtujunga_crop_utm11.tif"
);

/// A 200 x 200 crop of the Pyrenees tile with 1507 voids (see `tests/input.rs`).
const CROP: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/n42_int16_lzw.tif");

/// A fresh folder for one test's files, removed when the test ends, passed or failed.
fn scratch() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("demray-map-tests-")
        .tempdir()
        .expect("temporary directory")
}

fn run(program: &str, args: &[&str]) -> String {
    let out = Command::new(program)
        .args(args)
        .output()
        .unwrap_or_else(|e| {
            panic!("cannot run {program} (GDAL's tools come with apt's gdal-bin): {e}")
        });
    assert!(
        out.status.success(),
        "{program} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8 output")
}

fn demray(args: &[&str]) -> String {
    run(env!("CARGO_BIN_EXE_demray"), args)
}

fn gdalinfo(path: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["-json"];
    args.extend_from_slice(extra);
    args.push(path.to_str().unwrap());
    serde_json::from_str(&run("gdalinfo", &args)).expect("gdalinfo JSON")
}

/// `demray hillshade` without cast shadows, the sun at 315 / 45 degrees.
fn plain_hillshade_315_45(src: &str, out: &Path) {
    demray(&[
        "hillshade",
        src,
        "-o",
        out.to_str().unwrap(),
        "--shadows",
        "none",
        "--sun",
        "315,45",
    ]);
}

/// `gdaldem hillshade` with the sun at 315 / 45 degrees, and any further options.
fn gdaldem_hillshade_315_45(src: &str, dst: &str, extra: &[&str]) {
    let mut args = vec!["hillshade", "-q", "-az", "315", "-alt", "45"];
    args.extend_from_slice(extra);
    args.extend([src, dst]);
    run("gdaldem", &args);
}

fn decode(path: &Path) -> (u32, u32, tiff::decoder::DecodingResult) {
    let mut decoder = tiff::decoder::Decoder::new(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = decoder.dimensions().unwrap();
    (w, h, decoder.read_image().unwrap())
}

/// Reads a single-band 8-bit TIFF.
fn read_u8_tiff(path: &Path) -> (u32, u32, Vec<u8>) {
    match decode(path) {
        (w, h, tiff::decoder::DecodingResult::U8(v)) => (w, h, v),
        _ => panic!("{} is not 8-bit", path.display()),
    }
}

/// Pearson correlation over the pixels away from the border where both have data.
fn correlation(w: u32, a: &[u8], b: &[u8]) -> f64 {
    let w = w as usize;
    let h = a.len() / w;
    let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for r in 1..h - 1 {
        for c in 1..w - 1 {
            let (x, y) = (a[r * w + c] as f64, b[r * w + c] as f64);
            if x == 0.0 || y == 0.0 {
                continue;
            }
            n += 1.0;
            sa += x;
            sb += y;
            saa += x * x;
            sbb += y * y;
            sab += x * y;
        }
    }
    let cov = sab / n - sa / n * (sb / n);
    cov / ((saa / n - (sa / n).powi(2)).sqrt() * (sbb / n - (sb / n).powi(2)).sqrt())
}

fn assert_same_georeferencing(dem: &Path, map: &Path) {
    let (a, b) = (gdalinfo(dem, &[]), gdalinfo(map, &[]));
    assert_eq!(a["size"], b["size"], "{}", map.display());
    let (ta, tb) = (
        a["geoTransform"].as_array().unwrap(),
        b["geoTransform"].as_array().unwrap(),
    );
    for (x, y) in ta.iter().zip(tb) {
        let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
        assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(1.0),
            "transform {ta:?} vs {tb:?}"
        );
    }
    let wkt = |v: &serde_json::Value| {
        v["coordinateSystem"]["wkt"]
            .as_str()
            .unwrap_or_default()
            .to_owned()
    };
    let (wa, wb) = (wkt(&a), wkt(&b));
    let code = |wkt: &str| {
        wkt.rsplit("ID[\"EPSG\",")
            .next()
            .map(|s| s.trim_end_matches(']').to_owned())
    };
    assert!(!wb.is_empty(), "{} has no CRS", map.display());
    assert_eq!(code(&wa), code(&wb), "CRS of {}:\n{wb}", map.display());
}

/// Whether the DEM loader reads the San Gabriel GeoTIFF yet; says so when it does not.
/// The UTM GeoTIFF (bundled in tests/data, so it is always there: a load error fails).
fn san_gabriel() -> demray::Dem {
    load(Path::new(SAN_GABRIEL)).unwrap_or_else(|e| panic!("{SAN_GABRIEL} must load: {e}"))
}

#[test]
#[ignore = "needs gdal-bin (GDAL's command-line tools)"]
fn srtm_exports_carry_the_tiles_crs_and_transform() {
    let dir = scratch();
    let (out, mask) = (
        dir.path().join("pyrenees.tif"),
        dir.path().join("pyrenees-mask.tif"),
    );
    let (o, m) = (out.to_str().unwrap(), mask.to_str().unwrap());
    demray(&[
        "hillshade",
        PYRENEES,
        "-o",
        o,
        "--sun",
        "135,20",
        "--shadows",
        "exact",
        "--mask",
        m,
    ]);
    assert_same_georeferencing(Path::new(PYRENEES), &out);
    assert_same_georeferencing(Path::new(PYRENEES), &mask);
    let info = gdalinfo(&mask, &[]);
    assert_eq!(info["bands"][0]["noDataValue"], 255.0);
    let (_, _, values) = read_u8_tiff(&mask);
    assert!(values.iter().all(|v| [0, 1, 255].contains(v)));
    let shadowed = values.iter().filter(|v| **v == 1).count() as f64 / values.len() as f64;
    // About a fifth of the tile lies in shadow under a low south-eastern sun.
    assert!((0.1..0.3).contains(&shadowed), "{shadowed}");
}

/// The Pyrenees tile, and a copy of it whose transform is in metres (each axis's own cell
/// size), on which gdaldem's formulas need no `-s` scale, written to `name` in `dir`.
fn pyrenees_in_metres(dir: &Path, name: &str) -> (demray::Dem, PathBuf) {
    let dem = load(Path::new(PYRENEES)).unwrap();
    let [cx, cy] = dem.cell_size;
    let metric = dir.join(name);
    let (ex, ny) = (
        (dem.width as f64 * cx).to_string(),
        (dem.height as f64 * cy).to_string(),
    );
    run(
        "gdal_translate",
        &[
            "-q",
            "-a_ullr",
            "0",
            &ny,
            &ex,
            "0",
            "-a_srs",
            "EPSG:32631",
            PYRENEES,
            metric.to_str().unwrap(),
        ],
    );
    (dem, metric)
}

/// The largest difference between two hillshades away from the border where both have data.
fn largest_difference(dem: &demray::Dem, a: &[u8], b: &[u8]) -> i32 {
    let w = dem.width;
    (1..dem.height - 1)
        .flat_map(|r| (1..w - 1).map(move |col| r * w + col))
        .filter(|i| a[*i] != 0 && b[*i] != 0)
        .map(|i| (a[i] as i32 - b[i] as i32).abs())
        .max()
        .unwrap()
}

#[test]
#[ignore = "needs gdal-bin (GDAL's command-line tools)"]
fn the_plain_hillshade_correlates_with_gdaldems() {
    // gdaldem takes one scale for both axes of a lat/lon grid (-s 111120: metres per degree
    // of latitude), so east-west slopes at 42.5 N come out 1 / cos(42.5) too gentle; demray
    // uses each axis's own cell size. Compared on a copy whose transform is in metres, the
    // formulas must agree to rounding.
    let dir = scratch();
    let ours = dir.path().join("pyrenees-plain.tif");
    plain_hillshade_315_45(PYRENEES, &ours);
    let (w, _, a) = read_u8_tiff(&ours);

    let scaled = dir.path().join("pyrenees-gdaldem-s.tif");
    gdaldem_hillshade_315_45(PYRENEES, scaled.to_str().unwrap(), &["-s", "111120"]);
    let (_, _, b) = read_u8_tiff(&scaled);
    let r = correlation(w, &a, &b);
    eprintln!("correlation with gdaldem -s 111120: {r:.4}");
    assert!(r >= 0.98, "{r}");

    let (dem, metric) = pyrenees_in_metres(dir.path(), "pyrenees-metric.tif");
    let exact = dir.path().join("pyrenees-gdaldem-metric.tif");
    gdaldem_hillshade_315_45(metric.to_str().unwrap(), exact.to_str().unwrap(), &[]);
    let (_, _, c) = read_u8_tiff(&exact);
    let r = correlation(w, &a, &c);
    eprintln!("correlation with gdaldem on metre cells: {r:.6}");
    assert!(r >= 0.9999, "{r}");
    // And pixel by pixel, off by at most rounding (gdaldem approximates 1 / sqrt).
    let worst = largest_difference(&dem, &a, &c);
    assert!(worst <= 1, "largest difference {worst}");
}

#[test]
#[ignore = "needs gdal-bin (GDAL's command-line tools)"]
fn the_multidirectional_hillshade_correlates_with_gdaldems() {
    let dir = scratch();
    let ours = dir.path().join("pyrenees-multi.tif");
    demray(&[
        "hillshade",
        PYRENEES,
        "-o",
        ours.to_str().unwrap(),
        "--multidirectional",
        "--shadows",
        "none",
    ]);
    let (w, _, a) = read_u8_tiff(&ours);
    let gdaldem = |src: &str, dst: &Path, extra: &[&str]| {
        let mut args = vec!["hillshade", "-q", "-multidirectional"];
        args.extend_from_slice(extra);
        args.extend([src, dst.to_str().unwrap()]);
        run("gdaldem", &args);
        read_u8_tiff(dst).2
    };
    // gdaldem's one scale for both axes flattens east-west slopes, which moves the weights
    // of its four suns too.
    let b = gdaldem(
        PYRENEES,
        &dir.path().join("gdal-multi.tif"),
        &["-s", "111120"],
    );
    let r = correlation(w, &a, &b);
    eprintln!("multidirectional, correlation with gdaldem -s 111120: {r:.4}");
    assert!(r >= 0.98, "{r}");
    let (dem, metric) = pyrenees_in_metres(dir.path(), "pyrenees-metric-multi.tif");
    let c = gdaldem(
        metric.to_str().unwrap(),
        &dir.path().join("gdal-multi-metric.tif"),
        &[],
    );
    let r = correlation(w, &a, &c);
    eprintln!("multidirectional, correlation with gdaldem on metre cells: {r:.6}");
    assert!(r >= 0.9999, "{r}");
    let worst = largest_difference(&dem, &a, &c);
    assert!(worst <= 1, "largest difference {worst}");
}

/// Share of non-void cells where `method` and the exact decisions agree.
fn agreement(dem: &demray::Dem, method: MapShadows, azimuth: f64, altitude: f64) -> f64 {
    let settings = |shadows| MapSettings {
        azimuth,
        altitude,
        shadows,
        ..MapSettings::default()
    };
    let never = demray::Cancel::never();
    let indirect = render_map(dem, &settings(method), &never).unwrap();
    let exact = render_map(dem, &settings(MapShadows::Exact), &never).unwrap();
    let (mut n, mut same) = (0usize, 0usize);
    for i in 0..exact.in_shadow.len() {
        if dem.valid[i] {
            n += 1;
            same += (indirect.in_shadow[i] == exact.in_shadow[i]) as usize;
        }
    }
    same as f64 / n as f64
}

#[test]
fn indirect_shadows_agree_with_the_exact_rays_on_the_pyrenees() {
    let dem = load(Path::new(PYRENEES)).unwrap();
    for (azimuth, altitude) in [(315.0, 45.0), (135.0, 20.0), (260.0, 10.0)] {
        let a = agreement(&dem, MapShadows::Indirect, azimuth, altitude);
        eprintln!("sun {azimuth}/{altitude}: {:.3} % agree", 100.0 * a);
        assert!(a >= 0.995, "sun {azimuth}/{altitude}: {a}");
    }
}

#[test]
fn the_sweep_agrees_with_the_exact_rays_on_the_pyrenees() {
    let dem = load(Path::new(PYRENEES)).unwrap();
    // The sweep interpolates shadow heights between samples, which blurs long shadows: it
    // holds 99.5 % from a sun 20 degrees up, and 98.5 % at 10 degrees.
    for (azimuth, altitude, least) in [
        (315.0, 45.0, 0.995),
        (135.0, 20.0, 0.995),
        (10.0, 30.0, 0.995),
        (260.0, 10.0, 0.985),
    ] {
        let a = agreement(&dem, MapShadows::Sweep, azimuth, altitude);
        eprintln!("sweep, sun {azimuth}/{altitude}: {:.3} % agree", 100.0 * a);
        assert!(a >= least, "sun {azimuth}/{altitude}: {a}");
    }
}

#[test]
#[ignore = "needs gdal-bin (GDAL's command-line tools)"]
fn san_gabriel_exports_match_gdal() {
    let dem = san_gabriel();
    let dir = scratch();
    let ours = dir.path().join("san-gabriel.tif");
    plain_hillshade_315_45(SAN_GABRIEL, &ours);
    assert_same_georeferencing(Path::new(SAN_GABRIEL), &ours);
    let theirs = dir.path().join("san-gabriel-gdaldem.tif");
    gdaldem_hillshade_315_45(SAN_GABRIEL, theirs.to_str().unwrap(), &[]);
    let (w, _, a) = read_u8_tiff(&ours);
    let (_, _, b) = read_u8_tiff(&theirs);
    let r = correlation(w, &a, &b);
    eprintln!("correlation with gdaldem: {r:.6}");
    assert!(r >= 0.9999, "{r}");
    for method in [MapShadows::Indirect, MapShadows::Sweep] {
        for (azimuth, altitude) in [(315.0, 45.0), (135.0, 20.0)] {
            let a = agreement(&dem, method, azimuth, altitude);
            eprintln!(
                "{method:?}, sun {azimuth}/{altitude}: {:.3} % agree",
                100.0 * a
            );
            assert!(a >= 0.995, "{method:?}, sun {azimuth}/{altitude}: {a}");
        }
    }
}

#[test]
fn the_sun_from_a_date_lights_the_tile_from_the_east_in_the_morning() {
    let dir = scratch();
    let out = dir.path().join("pyrenees-morning.png");
    let stats = demray(&[
        "hillshade",
        PYRENEES,
        "-o",
        out.to_str().unwrap(),
        "--when",
        "2026-06-21T07:00Z",
        "--stats",
    ]);
    let stats: serde_json::Value = serde_json::from_str(&stats).unwrap();
    let azimuth = stats["sun"]["azimuth"].as_f64().unwrap();
    assert!((60.0..100.0).contains(&azimuth), "{stats}");
    let picture = image::open(&out).unwrap();
    assert_eq!((picture.width(), picture.height()), (1201, 1201));
}

#[test]
#[ignore = "needs gdal-bin (GDAL's command-line tools)"]
fn the_sky_view_geotiff_lies_on_the_dems_grid_with_values_from_0_to_1() {
    let dir = scratch();
    let out = dir.path().join("crop-svf.tif");
    demray(&[
        "skyview",
        CROP,
        "-o",
        out.to_str().unwrap(),
        "--radius",
        "3000",
    ]);
    let (dem, svf) = (gdalinfo(Path::new(CROP), &[]), gdalinfo(&out, &["-stats"]));
    assert_eq!(dem["size"], svf["size"]);
    assert_eq!(dem["geoTransform"], svf["geoTransform"]);
    let band = &svf["bands"][0];
    assert_eq!(band["type"], "Float32");
    assert_eq!(band["noDataValue"], -1.0);
    let (min, max) = (
        band["minimum"].as_f64().unwrap(),
        band["maximum"].as_f64().unwrap(),
    );
    // Steep mountains: open summits near 1, deep valleys well below.
    assert!(
        (0.0..0.8).contains(&min) && max > 0.95 && max <= 1.0,
        "{min} .. {max}"
    );
    let code = |v: &serde_json::Value| v["coordinateSystem"]["wkt"].as_str().map(str::to_owned);
    assert!(code(&svf).unwrap().contains("WGS 84"), "{svf}");

    // The voids carry the nodata value, everything else 0..1.
    let loaded = load(Path::new(CROP)).unwrap();
    let (_, _, values) = decode(&out);
    let tiff::decoder::DecodingResult::F32(values) = values else {
        panic!("not float32")
    };
    for (v, valid) in values.iter().zip(&loaded.valid) {
        assert!(if valid {
            (0.0..=1.0).contains(v)
        } else {
            *v == -1.0
        });
    }

    let png = dir.path().join("crop-svf.png");
    demray(&["skyview", CROP, "-o", png.to_str().unwrap()]);
    let picture = image::open(&png).unwrap();
    assert_eq!((picture.width(), picture.height()), (200, 200));
}

#[test]
#[ignore = "needs gdal-bin (GDAL's command-line tools)"]
fn a_colour_file_gives_the_colours_of_gdaldem_color_relief() {
    // Every kind of line gdaldem reads: heights, percentages, nodata, RGB and RGBA, names,
    // each separator, comments, and stops out of order.
    let dir = scratch();
    let ramp_file = dir.path().join("ramp.txt");
    std::fs::write(
        &ramp_file,
        "# heights and shares\n\
         600 10 60 20\n\
         25%,120,160,40\n\
         1200:200:180:90:230\n\
         / a comment\n\
         1800\t150 100 60\n\
         90% white\n\
         1500 brown 200\n\
         nv 255 0 255 0\n",
    )
    .unwrap();
    // gdaldem writes the source's statistics beside it: work on a copy.
    let source = dir.path().join("crop.tif");
    std::fs::copy(CROP, &source).unwrap();
    let theirs = dir.path().join("crop-relief.tif");
    run(
        "gdaldem",
        &[
            "color-relief",
            "-q",
            "-alpha",
            "-co",
            "INTERLEAVE=PIXEL",
            source.to_str().unwrap(),
            ramp_file.to_str().unwrap(),
            theirs.to_str().unwrap(),
        ],
    );
    let (_, _, rgba) = read_u8_tiff(&theirs);
    let dem = load(&source).unwrap();
    let ramp = Ramp::from_file(&ramp_file).unwrap();
    let (lo, hi) = dem.height_range();
    let mut differ = 0;
    for (i, theirs) in rgba.chunks_exact(4).enumerate() {
        let ours = if dem.valid[i] {
            ramp.colour(dem.heights[i] as f64, (lo as f64, hi as f64))
        } else {
            ramp.nodata.unwrap()
        };
        if ours != theirs {
            differ += 1;
            assert!(
                differ < 5,
                "cell {i} ({}): {ours:?} vs {theirs:?}",
                dem.heights[i]
            );
        }
    }
    assert_eq!(differ, 0);
}

#[test]
fn sky_light_and_a_ramp_leave_the_plain_hillshade_alone_when_off() {
    let dem = load(Path::new(CROP)).unwrap();
    let plain = MapSettings {
        shadows: MapShadows::Sweep,
        ..MapSettings::default()
    };
    let a = render_map(&dem, &plain, &demray::Cancel::never()).unwrap();
    let b = render_map(
        &dem,
        &MapSettings {
            sky_light: 0.0,
            multidirectional: false,
            ..plain.clone()
        },
        &demray::Cancel::never(),
    )
    .unwrap();
    assert_eq!(a.shade, b.shade);
    // All sky: the map is the sky-view factor's bytes, darker in valleys than on ridges.
    let sky = render_map(
        &dem,
        &MapSettings {
            sky_light: 1.0,
            ..plain
        },
        &demray::Cancel::never(),
    )
    .unwrap();
    assert_ne!(sky.shade, a.shade);
    // Greys times the shading: each channel is the grey of the height times the shade.
    let greys = Ramp::preset("greys").unwrap();
    let rgb = demray::map::colour_map(&dem, &a, &greys);
    let (lo, hi) = dem.height_range();
    for i in [0, 777, 20_000, 39_999] {
        let grey = greys.colour(dem.heights[i] as f64, (lo as f64, hi as f64))[0] as f64;
        let expected = if a.shade[i] == 0 {
            0
        } else {
            (grey * a.shade[i] as f64 / 255.0).round() as u8
        };
        assert_eq!(rgb[3 * i], expected, "pixel {i}");
    }
}

#[test]
fn exact_map_shadows_are_the_rays_of_every_sample_and_need_few_of_them() {
    use demray::accel::sun_sweep::Certainty;
    use demray::map::shadows::{SampleGrid, certain};
    use demray::scene::angles::direction;
    // Suns walking rows and columns, both ways, along an axis and a diagonal, high and low:
    // where the bounding sweeps decide, the ray must agree, and where they do not, the
    // map casts it.
    for (dem, name) in [
        (load(Path::new(PYRENEES)).unwrap(), "Pyrenees"),
        (san_gabriel(), "San Gabriel"),
    ] {
        for (azimuth, altitude) in [
            (315.0, 45.0),
            (135.0, 20.0),
            (0.0, 30.0),
            (270.0, 8.0),
            (45.0, 60.0),
        ] {
            let settings = MapSettings {
                azimuth,
                altitude,
                shadows: MapShadows::Exact,
                ..MapSettings::default()
            };
            let map = render_map(&dem, &settings, &demray::Cancel::never()).unwrap();
            let sun = direction(azimuth, altitude);
            let tin = SampleGrid::new(&dem, settings.exaggeration);
            let known = certain(&dem, settings.exaggeration, sun);
            let w = dem.width;
            let (mut unsure, mut dark_unsure) = (0, 0);
            for (i, k) in known.iter().enumerate() {
                let ray = tin.in_shadow((i % w) as f64, (i / w) as f64, sun);
                assert_eq!(map.in_shadow[i], ray, "{name} {azimuth}/{altitude} at {i}");
                match k {
                    Certainty::Lit => assert!(!ray, "{name} {azimuth}/{altitude}: lit at {i}"),
                    Certainty::Shadowed => assert!(ray, "{name} {azimuth}/{altitude}: dark at {i}"),
                    Certainty::Unsure => {
                        unsure += 1;
                        dark_unsure += ray as usize;
                    }
                }
            }
            let share = unsure as f64 / known.len() as f64;
            eprintln!(
                "{name}, sun {azimuth}/{altitude}: {:.3} % of samples need a ray, {dark_unsure} of \
                 them dark",
                100.0 * share
            );
            assert!(share < 0.05, "{name} {azimuth}/{altitude}: {share}");
        }
    }
}

#[test]
fn a_window_of_the_map_shades_and_shadows_as_the_whole_map_does() {
    use demray::map::{Highs, MapWindow};
    let dem = load(Path::new(PYRENEES)).unwrap();
    let never = demray::Cancel::never();
    // A low sun from the west and one from the north-east: the window must take in the
    // terrain whose shadows fall into it from beyond its edges.
    for (azimuth, altitude) in [(270.0, 8.0), (45.0, 30.0)] {
        let settings = MapSettings {
            azimuth,
            altitude,
            shadows: MapShadows::Exact,
            ..MapSettings::default()
        };
        for step in [1, 3] {
            let whole = dem.window([0, dem.width - 1], [0, dem.height - 1], step);
            let whole_map = render_map(&whole, &settings, &never).unwrap();
            let window = MapWindow {
                cols: [402, 702],
                rows: [300, 651],
                step,
            };
            let highs = Highs::of(&dem);
            let (wide, _) = window.terrain(&dem, &settings, None);
            let (terrain, placed) = window.terrain(&dem, &settings, Some(&highs));
            // The block highs can only bring the shadows' reach nearer.
            assert!(terrain.width * terrain.height <= wide.width * wide.height);
            eprintln!(
                "sun {azimuth}/{altitude}, step {step}: {} x {} samples shaded, {} x {} without \
                 the block highs",
                terrain.width, terrain.height, wide.width, wide.height
            );
            // Past the window toward the sun: west, or east and north.
            let toward_sun = if azimuth == 270.0 {
                402.0 - placed[0]
            } else {
                (placed[2] - 702.0).min(300.0 - placed[1])
            };
            assert!(toward_sun > 30.0, "{azimuth}/{altitude}: {placed:?}");
            let map = render_map(&terrain, &settings, &never).unwrap();
            let (mut compared, mut shadowed) = (0, 0);
            for r in (window.rows[0]..=window.rows[1]).step_by(step) {
                for c in (window.cols[0]..=window.cols[1]).step_by(step) {
                    let (i, j) = (
                        (c - placed[0] as usize) / step,
                        (r - placed[1] as usize) / step,
                    );
                    let at = j * terrain.width + i;
                    let whole_at = (r / step) * whole.width + c / step;
                    assert_eq!(
                        map.shade[at], whole_map.shade[whole_at],
                        "{azimuth}/{altitude}, step {step}, ({c}, {r})"
                    );
                    assert_eq!(
                        map.in_shadow[at], whole_map.in_shadow[whole_at],
                        "{azimuth}/{altitude}, step {step}, ({c}, {r})"
                    );
                    compared += 1;
                    shadowed += map.in_shadow[at] as usize;
                }
            }
            eprintln!(
                "sun {azimuth}/{altitude}, step {step}: {compared} samples alike, {shadowed} in shadow"
            );
            assert!(shadowed > 0);
        }
    }
}
