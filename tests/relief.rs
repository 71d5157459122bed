//! The map's looks against GDAL: the sky-view factor's GeoTIFF reads back in GDAL on the
//! DEM's grid, and a colour file gives the colours `gdaldem color-relief` gives (the
//! multidirectional hillshade is checked with the other hillshades in `tests/map.rs`). Needs
//! GDAL's command-line tools (gdal-bin).

use std::path::{Path, PathBuf};
use std::process::Command;

use demray::dem::format::load;
use demray::map::{MapSettings, MapShadows, render_map};
use demray::ramp::Ramp;

/// A 200 x 200 crop of the Pyrenees tile with 1507 voids (see `tests/input.rs`).
const CROP: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/n42_int16_lzw.tif");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("demray-relief-tests-{}", std::process::id()));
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

fn gdalinfo(path: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["-json"];
    args.extend_from_slice(extra);
    args.push(path.to_str().unwrap());
    serde_json::from_str(&run("gdalinfo", &args)).expect("gdalinfo JSON")
}

fn decode(path: &Path) -> (u32, u32, tiff::decoder::DecodingResult) {
    let mut decoder = tiff::decoder::Decoder::new(std::fs::File::open(path).unwrap()).unwrap();
    let (w, h) = decoder.dimensions().unwrap();
    (w, h, decoder.read_image().unwrap())
}

fn read_u8_tiff(path: &Path) -> (u32, u32, Vec<u8>) {
    match decode(path) {
        (w, h, tiff::decoder::DecodingResult::U8(v)) => (w, h, v),
        _ => panic!("{} is not 8-bit", path.display()),
    }
}

#[test]
fn the_sky_view_geotiff_lies_on_the_dems_grid_with_values_from_0_to_1() {
    let out = scratch("crop-svf.tif");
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
        assert!(if *valid {
            (0.0..=1.0).contains(v)
        } else {
            *v == -1.0
        });
    }

    let png = scratch("crop-svf.png");
    demray(&["skyview", CROP, "-o", png.to_str().unwrap()]);
    let picture = image::open(&png).unwrap();
    assert_eq!((picture.width(), picture.height()), (200, 200));
}

#[test]
fn a_colour_file_gives_the_colours_of_gdaldem_color_relief() {
    // Every kind of line gdaldem reads: heights, percentages, nodata, RGB and RGBA, names,
    // each separator, comments, and stops out of order.
    let ramp_file = scratch("ramp.txt");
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
    let source = scratch("crop.tif");
    std::fs::copy(CROP, &source).unwrap();
    let theirs = scratch("crop-relief.tif");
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
