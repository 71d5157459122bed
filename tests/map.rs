//! The map view against GDAL on real DEMs: exports open in `gdalinfo` with the DEM's CRS and
//! transform, the plain hillshade correlates with `gdaldem hillshade`, and the indirect
//! shadow decision agrees with the exact one. Needs GDAL's command-line tools (gdal-bin).

use std::path::{Path, PathBuf};
use std::process::Command;

use demray::dem::format::load;
use demray::map::{MapSettings, MapShadows, render_map};

const PYRENEES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");
const SAN_GABRIEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/bigtujunga_crop_utm11.tif"
);

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("demray-map-tests-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    dir.join(name)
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

fn gdalinfo(path: &Path) -> serde_json::Value {
    serde_json::from_str(&run("gdalinfo", &["-json", path.to_str().unwrap()]))
        .expect("gdalinfo JSON")
}

/// Reads a single-band 8-bit TIFF.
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

fn read_u8_tiff(path: &Path) -> (u32, u32, Vec<u8>) {
    let mut decoder = tiff::decoder::Decoder::new(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = decoder.dimensions().unwrap();
    match decoder.read_image().unwrap() {
        tiff::decoder::DecodingResult::U8(v) => (w, h, v),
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
    let (a, b) = (gdalinfo(dem), gdalinfo(map));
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
fn srtm_exports_carry_the_tiles_crs_and_transform() {
    let (out, mask) = (scratch("pyrenees.tif"), scratch("pyrenees-mask.tif"));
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
    let info = gdalinfo(&mask);
    assert_eq!(info["bands"][0]["noDataValue"], 255.0);
    let (_, _, values) = read_u8_tiff(&mask);
    assert!(values.iter().all(|v| [0, 1, 255].contains(v)));
    let shadowed = values.iter().filter(|v| **v == 1).count() as f64 / values.len() as f64;
    // About a fifth of the tile lies in shadow under a low south-eastern sun.
    assert!((0.1..0.3).contains(&shadowed), "{shadowed}");
}

#[test]
fn the_plain_hillshade_correlates_with_gdaldems() {
    // gdaldem takes one scale for both axes of a lat/lon grid (-s 111120: metres per degree
    // of latitude), so east-west slopes at 42.5 N come out 1 / cos(42.5) too gentle; demray
    // uses each axis's own cell size. Compared on a copy whose transform is in metres, the
    // formulas must agree to rounding.
    let ours = scratch("pyrenees-plain.tif");
    plain_hillshade_315_45(PYRENEES, &ours);
    let (w, _, a) = read_u8_tiff(&ours);

    let scaled = scratch("pyrenees-gdaldem-s.tif");
    gdaldem_hillshade_315_45(PYRENEES, scaled.to_str().unwrap(), &["-s", "111120"]);
    let (_, _, b) = read_u8_tiff(&scaled);
    let r = correlation(w, &a, &b);
    eprintln!("correlation with gdaldem -s 111120: {r:.4}");
    assert!(r >= 0.98, "{r}");

    let dem = load(Path::new(PYRENEES)).unwrap();
    let [cx, cy] = dem.cell_size;
    let metric = scratch("pyrenees-metric.tif");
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
    let exact = scratch("pyrenees-gdaldem-metric.tif");
    gdaldem_hillshade_315_45(metric.to_str().unwrap(), exact.to_str().unwrap(), &[]);
    let (_, _, c) = read_u8_tiff(&exact);
    let r = correlation(w, &a, &c);
    eprintln!("correlation with gdaldem on metre cells: {r:.6}");
    assert!(r >= 0.9999, "{r}");
    // And pixel by pixel, off by at most rounding (gdaldem approximates 1 / sqrt).
    let w = w as usize;
    let worst = (1..dem.height - 1)
        .flat_map(|r| (1..w - 1).map(move |col| r * w + col))
        .filter(|i| a[*i] != 0 && c[*i] != 0)
        .map(|i| (a[i] as i32 - c[i] as i32).abs())
        .max()
        .unwrap();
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
fn san_gabriel_exports_match_gdal() {
    let dem = san_gabriel();
    let ours = scratch("san-gabriel.tif");
    plain_hillshade_315_45(SAN_GABRIEL, &ours);
    assert_same_georeferencing(Path::new(SAN_GABRIEL), &ours);
    let theirs = scratch("san-gabriel-gdaldem.tif");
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
    let out = scratch("pyrenees-morning.png");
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
