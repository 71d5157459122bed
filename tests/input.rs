//! Every DEM format demray reads, checked against GDAL.
//!
//! The expected values were read with GDAL 3.6 and are recorded here as fixtures:
//! - size, minimum, maximum and mean: `gdalinfo -stats FILE`;
//! - nodata counts: the nodata value counted with `awk` in `gdal_translate -of AAIGrid FILE`;
//! - cell sizes in metres of lat/lon grids: the distance between two corners one cell apart
//!   at the grid's centre latitude, both turned into geocentric coordinates with
//!   `gdaltransform -s_srs EPSG:4326 -t_srs EPSG:4978` (independent of demray's formula).
//!
//! The files in `tests/data/` are 200 x 200 crops (`gdal_translate -srcwin 650 950 200 200`
//! of `N42E001.hgt`, a window holding 1507 voids, `-srcwin 0 0 200 200` of the others), in
//! the formats and encodings named by their files, made with `gdal_translate` (`-ot`, `-co
//! COMPRESS=DEFLATE|LZW|PACKBITS`, `-co TILED=YES`, `-co ENDIANNESS=BIG`, `-of COG`, `-of
//! AAIGrid`) and `gdalwarp -dstnodata` for the other nodata values. The Terrain-RGB copy was
//! encoded from the ASCII grid with `awk` (voids transparent) and written by ImageMagick.
//! The full originals are checked from `../shared/dem` beside the project, in an ignored test.

use std::path::{Path, PathBuf};

use demray::Dem;
use demray::dem::Crs;
use demray::dem::format::{
    HeightmapScale, LoadOptions, PngEncoding, load, load_with, load_with_progress,
};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// What GDAL says about a file.
struct Gdal {
    width: usize,
    height: usize,
    min: f32,
    max: f32,
    mean: f64,
    voids: usize,
    cell_size_m: [f64; 2],
}

fn check(dem: &Dem, expected: &Gdal) {
    let name = &dem.source;
    assert_eq!(
        (dem.width, dem.height),
        (expected.width, expected.height),
        "{name}: size"
    );
    assert_eq!(
        dem.height_range(),
        (expected.min, expected.max),
        "{name}: height range"
    );
    assert!(
        (dem.mean_height() - expected.mean).abs() < 5e-3,
        "{name}: mean {}",
        dem.mean_height()
    );
    assert_eq!(dem.void_count(), expected.voids, "{name}: nodata count");
    for axis in 0..2 {
        let (got, want) = (dem.cell_size[axis], expected.cell_size_m[axis]);
        assert!(
            (got - want).abs() < 0.01,
            "{name}: cell size {axis}: {got} m, GDAL {want} m"
        );
    }
    assert!(
        dem.heights.iter().all(|h| h.is_finite()),
        "{name}: heights must be finite"
    );
    let (lo, hi) = dem.height_range();
    for (h, valid) in dem.heights.iter().zip(&dem.valid) {
        if !valid {
            assert!(
                (lo..=hi).contains(h),
                "{name}: a filled void at {h} m is a spike or a pit"
            );
        }
    }
}

/// The 200 x 200 Pyrenees crop, as GDAL reads it in every format.
const PYRENEES_CROP: Gdal = Gdal {
    width: 200,
    height: 200,
    min: 592.0,
    max: 2287.0,
    mean: 1194.203,
    voids: 1507,
    cell_size_m: [68.9066, 92.5631],
};

/// The copies every other format is compared with, cell by cell.
fn pyrenees_reference() -> Dem {
    load(&data("n42_int16_strips.tif")).expect("the int16 GeoTIFF loads")
}

fn assert_same_heights(reference: &Dem, other: &Dem, tolerance: f32) {
    assert_eq!(reference.valid, other.valid, "{}: void mask", other.source);
    for (i, (a, b)) in reference.heights.iter().zip(&other.heights).enumerate() {
        if reference.valid[i] {
            assert!(
                (a - b).abs() <= tolerance,
                "{}: cell {i}: {b} m, not {a} m",
                other.source
            );
        }
    }
}

#[test]
fn every_geotiff_encoding_loads_to_the_same_heights() {
    let reference = pyrenees_reference();
    check(&reference, &PYRENEES_CROP);
    assert_eq!(
        reference.georef.as_ref().unwrap().crs,
        Crs::Geographic { epsg: Some(4326) }
    );
    for file in [
        "n42_float32_deflate_tiled.tif",
        "n42_int16_lzw.tif",
        "n42_cog.tif",
        "n42_float64_bigendian_packbits.tif",
        "n42_int32_tiled.tif",
        "n42_float32_nan_nodata.tif",
        "n42_float32_max_nodata.tif",
        "n42_uint16_zero_nodata.tif",
        "n42_int16_positive_nodata.tif",
    ] {
        let dem = load(&data(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        assert!(
            dem.format.starts_with("GeoTIFF"),
            "{file}: format {}",
            dem.format
        );
        check(&dem, &PYRENEES_CROP);
        assert_same_heights(&reference, &dem, 0.0);
        let (t, want) = (
            dem.georef.unwrap().transform,
            reference.georef.as_ref().unwrap().transform,
        );
        assert!(
            t.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9),
            "{file}: transform {t:?}"
        );
    }
}

#[test]
fn the_ascii_grid_and_terrain_rgb_copies_load_to_the_same_heights() {
    let reference = pyrenees_reference();
    let asc = load(&data("n42.asc")).unwrap();
    assert_eq!(asc.format, "ESRI ASCII grid");
    // Its .prj says GEOGCS without an EPSG code.
    assert_eq!(
        asc.georef.as_ref().unwrap().crs,
        Crs::Geographic { epsg: None }
    );
    check(&asc, &PYRENEES_CROP);
    assert_same_heights(&reference, &asc, 0.0);

    // Terrain-RGB carries no ground scale: the user's cell size applies.
    let options = LoadOptions {
        heightmap: HeightmapScale {
            metres_per_sample: 90.0,
            ..HeightmapScale::default()
        },
        ..LoadOptions::default()
    };
    let rgb = load_with(&data("n42_terrain_rgb.png"), &options).unwrap();
    assert_eq!(rgb.format, "Terrain-RGB PNG");
    assert_eq!(rgb.cell_size, [90.0, 90.0]);
    check(
        &rgb,
        &Gdal {
            cell_size_m: [90.0, 90.0],
            ..PYRENEES_CROP
        },
    );
    // Heights are stored in 0.1 m steps.
    assert_same_heights(&reference, &rgb, 0.05);
    let forced = LoadOptions {
        png_encoding: PngEncoding::TerrainRgb,
        ..options
    };
    assert_eq!(
        load_with(&data("n42_terrain_rgb.png"), &forced)
            .unwrap()
            .heights,
        rgb.heights
    );
}

#[test]
fn a_projected_geotiff_keeps_its_crs_and_tags() {
    let dem = load(&data("bigtujunga_utm11_int16.tif")).unwrap();
    check(
        &dem,
        &Gdal {
            width: 200,
            height: 200,
            min: 738.0,
            max: 1483.0,
            mean: 1131.434,
            voids: 0,
            cell_size_m: [30.0, 30.0],
        },
    );
    let georef = dem.georef.unwrap();
    assert_eq!(
        georef.crs,
        Crs::Projected {
            epsg: Some(32611),
            metres_per_unit: 1.0
        }
    );
    // gdalinfo: Origin = (376313.655454263498541,3807917.827628375496715).
    assert!((georef.transform[0] - 376313.655454263).abs() < 1e-6);
    assert!((georef.transform[3] - 3807917.827628375).abs() < 1e-6);
    let keys = georef.geo_keys.expect("the GeoKeyDirectory is kept");
    assert!(keys.len() >= 8 && keys[0] == 1);
    let tags = georef.geotiff.expect("the GeoTIFF tags are kept");
    assert_eq!(tags.pixel_scale[..2], [30.0, 30.0]);
    assert_eq!(tags.tiepoints.len(), 6);
}

#[test]
fn an_ascii_grid_without_prj_in_degrees_is_geographic() {
    let dem = load(&data("front_range.asc")).unwrap();
    check(
        &dem,
        &Gdal {
            width: 200,
            height: 200,
            min: 2520.0,
            max: 4106.0,
            mean: 3357.483,
            voids: 0,
            cell_size_m: [70.7625, 92.5350],
        },
    );
    assert_eq!(dem.georef.unwrap().crs, Crs::Geographic { epsg: None });
}

#[test]
fn png_heightmaps_take_the_users_scale() {
    let options = LoadOptions {
        heightmap: HeightmapScale {
            metres_per_unit: 0.1,
            metres_per_sample: 160.0,
        },
        ..LoadOptions::default()
    };
    let dem = load_with(&data("puget_16bit.png"), &options).unwrap();
    assert_eq!(dem.format, "PNG heightmap (16-bit greyscale)");
    // gdalinfo -stats: raw 0 to 19673, mean 5222.564.
    check(
        &dem,
        &Gdal {
            width: 200,
            height: 200,
            min: 0.0,
            max: 1967.3,
            mean: 522.2564,
            voids: 0,
            cell_size_m: [160.0, 160.0],
        },
    );
    assert!(dem.georef.is_none());
    let defaults = load(&data("puget_8bit.png")).unwrap();
    // gdalinfo -stats: 0 to 115, mean 30.402; the defaults are 1 m per unit, 30 m cells.
    check(
        &defaults,
        &Gdal {
            width: 200,
            height: 200,
            min: 0.0,
            max: 115.0,
            mean: 30.402,
            voids: 0,
            cell_size_m: [30.0, 30.0],
        },
    );
}

#[test]
fn the_bundled_srtm3_tile_loads_placed_by_its_name() {
    let dem = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/N42E001.hgt")).unwrap();
    assert_eq!(dem.format, "SRTM3 hgt");
    check(&dem, &N42E001);
    // gdalinfo: Origin = (0.999583333333333,43.000416666666666).
    let t = dem.georef.unwrap().transform;
    assert!((t[0] - 0.999583333333333).abs() < 1e-12 && (t[3] - 43.000416666666666).abs() < 1e-12);
}

const N42E001: Gdal = Gdal {
    width: 1201,
    height: 1201,
    min: 349.0,
    max: 3100.0,
    mean: 1372.519,
    voids: 7652,
    cell_size_m: [68.4992, 92.5692],
};

#[test]
fn progress_rises_to_one() {
    let seen = std::sync::Mutex::new(Vec::new());
    for file in [
        "n42_float32_deflate_tiled.tif",
        "n42.asc",
        "puget_16bit.png",
    ] {
        seen.lock().unwrap().clear();
        load_with_progress(&data(file), &LoadOptions::default(), &|f| {
            seen.lock().unwrap().push(f)
        })
        .unwrap();
        let seen = seen.lock().unwrap();
        assert!(
            seen.windows(2).all(|w| w[0] <= w[1]),
            "{file}: progress {seen:?}"
        );
        assert_eq!(seen.last(), Some(&1.0), "{file}");
        assert!(
            seen.len() >= 3,
            "{file}: progress reported {} times",
            seen.len()
        );
    }
}

/// The real files, beside the project where this machine has them (a clone alone does not).
#[test]
#[ignore = "needs the full DEMs of ../shared/dem beside the project"]
fn every_shared_dem_loads_as_gdal_reads_it() {
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/dem");
    assert!(shared.exists(), "{} is not here", shared.display());
    let png = LoadOptions {
        heightmap: HeightmapScale {
            metres_per_unit: 0.1,
            metres_per_sample: 160.0,
        },
        ..LoadOptions::default()
    };
    let cases = [
        ("N42E001.hgt", "SRTM3 hgt", N42E001),
        (
            "N57E011.hgt",
            "SRTM3 hgt",
            Gdal {
                width: 1201,
                height: 1201,
                min: -6.0,
                max: 163.0,
                mean: 4.393,
                voids: 0,
                cell_size_m: [49.9624, 92.8073],
            },
        ),
        (
            "landlab_SRTMGL3_front_range_CO.asc",
            "ESRI ASCII grid",
            Gdal {
                width: 758,
                height: 758,
                min: 1547.0,
                max: 4320.0,
                mean: 2639.999,
                voids: 0,
                cell_size_m: [71.0052, 92.5313],
            },
        ),
        (
            "puget_sound_ps_height_1k.png",
            "PNG heightmap (16-bit greyscale)",
            Gdal {
                width: 1025,
                height: 1025,
                min: 0.0,
                max: 4379.8,
                mean: 553.3,
                voids: 0,
                cell_size_m: [160.0, 160.0],
            },
        ),
        (
            "topotoolbox_srtm_bigtujunga30m_utm11.tif",
            "GeoTIFF (16-bit integer)",
            Gdal {
                width: 1197,
                height: 643,
                min: 315.0,
                max: 2295.0,
                mean: 1226.631,
                voids: 0,
                cell_size_m: [30.0, 30.0],
            },
        ),
    ];
    for (file, format, expected) in cases {
        let dem = load_with(&shared.join(file), &png).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(dem.format, format, "{file}");
        check(&dem, &expected);
    }
}

#[cfg(feature = "cli")]
/// What `demray info FILE ARGS...` prints, as JSON.
fn demray_info(file: &str, args: &[&str]) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_demray"))
        .args(["info", data(file).to_str().unwrap()])
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[cfg(feature = "cli")]
#[test]
fn demray_info_names_format_crs_and_metres() {
    let info = demray_info("bigtujunga_utm11_int16.tif", &[]);
    assert_eq!(info["format"], "GeoTIFF (16-bit integer)");
    assert_eq!(info["cell_size_m"], serde_json::json!([30.0, 30.0]));
    assert_eq!(info["crs"]["Projected"]["epsg"], 32611);
}

#[cfg(feature = "cli")]
#[test]
fn the_command_line_takes_a_png_heightmaps_scale() {
    let raw = demray_info("puget_16bit.png", &[]);
    let scaled = demray_info(
        "puget_16bit.png",
        &["--png-vertical-scale", "0.1", "--png-cell-size", "160"],
    );
    assert_eq!(raw["cell_size_m"], serde_json::json!([30.0, 30.0]));
    assert_eq!(scaled["cell_size_m"], serde_json::json!([160.0, 160.0]));
    let top = |v: &serde_json::Value| v["height_range_m"][1].as_f64().unwrap();
    assert!((top(&scaled) - top(&raw) * 0.1).abs() < 1e-2 * top(&raw));
}

#[test]
fn an_ascii_grid_by_cell_centres_with_dx_and_dy() {
    let dem = load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds/asc/center_dxdy.asc"))
        .unwrap();
    // xllcenter 10, yllcenter 20, dx 0.5, dy 0.25, 3 x 2 cells: the north-west corner is half
    // a cell west of 10 and 2 - 0.5 cells north of 20.
    let georef = dem.georef.as_ref().unwrap();
    assert_eq!(georef.transform, [9.75, 0.5, 0.0, 20.375, 0.0, -0.25]);
    assert_eq!(dem.cell_size, [0.5, 0.25]);
    assert_eq!(
        dem.valid.iter().collect::<Vec<_>>(),
        [true, true, false, true, false, true]
    );
    assert_eq!(
        [dem.at(0, 0), dem.at(1, 0), dem.at(0, 1), dem.at(2, 1)],
        [1.0, 2.0, 4.0, 6.0]
    );
}

#[test]
fn an_srtm1_tile_has_one_arc_second_cells() {
    // Row r holds the height r; one void. Cell sizes: gdaltransform to EPSG:4978 at 45.5 N.
    let side = 3601usize;
    let mut bytes = Vec::with_capacity(side * side * 2);
    for r in 0..side {
        for c in 0..side {
            let h: i16 = if (r, c) == (7, 9) { -32768 } else { r as i16 };
            bytes.extend_from_slice(&h.to_be_bytes());
        }
    }
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("N45E006.hgt");
    std::fs::write(&path, bytes).unwrap();
    let dem = load(&path).unwrap();
    assert_eq!(dem.format, "SRTM1 hgt");
    check(
        &dem,
        &Gdal {
            width: side,
            height: side,
            min: 0.0,
            max: 3600.0,
            mean: 1800.0,
            voids: 1,
            cell_size_m: [21.7106, 30.8727],
        },
    );
    assert!(!dem.valid[7 * side + 9]);
}

#[test]
fn a_rotated_geotiff_reads_its_model_transformation() {
    // gdal_translate of a VRT with GeoTransform (376000, 30, 5, 3807000, 5, -30) over a
    // 40 x 30 window of the UTM crop: GDAL stores a rotation as ModelTransformationTag.
    let dem = load(&data("rotated_utm11.tif")).unwrap();
    let georef = dem.georef.as_ref().unwrap();
    assert_eq!(
        georef.transform,
        [376000.0, 30.0, 5.0, 3807000.0, 5.0, -30.0]
    );
    assert_eq!(georef.geotiff.as_ref().unwrap().transformation.len(), 16);
    let step = 30f64.hypot(5.0);
    check(
        &dem,
        &Gdal {
            width: 40,
            height: 30,
            min: 882.0,
            max: 1112.0,
            mean: 1011.726,
            voids: 0,
            cell_size_m: [step, step],
        },
    );
}
