//! Several tiles open as one DEM: the bundled tile cut into four quarters that share their
//! edge row and column, as SRTM tiles do, gives back the whole tile exactly, in the library
//! and on the command line (`demray render`, `demray hillshade`); tiles that do not fit
//! together are refused with a message naming them.

use std::path::{Path, PathBuf};

use demray::dem::format::{LoadOptions, load, load_mosaic};
use demray::dem::{Dem, DemError};
use demray::map::{MapSettings, MapShadows, render_map};
use tiff::encoder::{TiffEncoder, colortype};
use tiff::tags::Tag;

const BUNDLED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");
const SIDE: usize = 1201;
/// The quarters' side: 600 cells and the shared edge sample.
const QUARTER: usize = 601;
/// An SRTM3 sample step in degrees.
const STEP: f64 = 1.0 / 1200.0;

fn scratch_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("mosaic")
        .join(name);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The bundled tile's raw samples, row by row from the north.
fn bundled_samples() -> Vec<i16> {
    std::fs::read(BUNDLED)
        .unwrap()
        .chunks_exact(2)
        .map(|b| i16::from_be_bytes([b[0], b[1]]))
        .collect()
}

/// Writes an int16 GeoTIFF in EPSG:4326 holding `side` x `side` samples of the bundled tile
/// from (col0, row0), with GDAL's nodata tag, cells `step` degrees wide, its corner moved by
/// `shift` cells east: what `gdal_translate -srcwin col0 row0 side side` writes.
fn write_quarter(path: &Path, col0: usize, row0: usize, step: f64, shift: f64) {
    let samples = bundled_samples();
    let cut: Vec<i16> = (row0..row0 + QUARTER)
        .flat_map(|r| {
            samples[r * SIDE + col0..r * SIDE + col0 + QUARTER]
                .iter()
                .copied()
        })
        .collect();
    // The whole tile's corner is half a step west and north of its first sample at 1 E, 43 N.
    let west = 1.0 - STEP / 2.0 + (col0 as f64 + shift) * STEP;
    let north = 43.0 + STEP / 2.0 - row0 as f64 * STEP;
    let file = std::fs::File::create(path).unwrap();
    let mut encoder = TiffEncoder::new(file).unwrap();
    let mut image = encoder
        .new_image::<colortype::GrayI16>(QUARTER as u32, QUARTER as u32)
        .unwrap();
    let tags = image.encoder();
    tags.write_tag(Tag::ModelPixelScaleTag, &[step, step, 0.0][..])
        .unwrap();
    tags.write_tag(
        Tag::ModelTiepointTag,
        &[0.0, 0.0, 0.0, west, north, 0.0][..],
    )
    .unwrap();
    // Version 1.1.0, 3 keys: geographic model, pixel-is-area, WGS 84.
    let keys: [u16; 16] = [1, 1, 0, 3, 1024, 0, 1, 2, 1025, 0, 1, 1, 2048, 0, 1, 4326];
    tags.write_tag(Tag::GeoKeyDirectoryTag, &keys[..]).unwrap();
    tags.write_tag(Tag::GdalNodata, "-32768").unwrap();
    image.write_data(&cut).unwrap();
}

/// The four quarters, north-west, north-east, south-west, south-east.
fn quarters(dir: &Path) -> Vec<PathBuf> {
    let half = SIDE / 2;
    [
        ("nw", 0, 0),
        ("ne", half, 0),
        ("sw", 0, half),
        ("se", half, half),
    ]
    .iter()
    .map(|(name, col0, row0)| {
        let path = dir.join(format!("n42_{name}.tif"));
        write_quarter(&path, *col0, *row0, STEP, 0.0);
        path
    })
    .collect()
}

fn assert_same_grid(mosaic: &Dem, whole: &Dem) {
    assert_eq!((mosaic.width, mosaic.height), (whole.width, whole.height));
    assert_eq!(mosaic.valid, whole.valid, "the void masks differ");
    assert!(mosaic.heights == whole.heights, "the heights differ");
    assert_eq!(mosaic.cell_size, whole.cell_size);
    assert_eq!(
        mosaic.georef.as_ref().map(|g| g.transform),
        whole.georef.as_ref().map(|g| g.transform)
    );
}

#[test]
fn four_quarters_sharing_their_edges_are_the_whole_tile() {
    let whole = load(Path::new(BUNDLED)).unwrap();
    let parts = quarters(&scratch_dir("quarters"));
    let mosaic = load_mosaic(&parts, &LoadOptions::default()).unwrap();
    assert_same_grid(&mosaic, &whole);
    assert_eq!(mosaic.void_count(), 7652);
    assert!(
        mosaic.format.starts_with("mosaic of 4 GeoTIFF"),
        "{}",
        mosaic.format
    );
    // Named in another order, the same DEM.
    let shuffled = [&parts[3], &parts[0], &parts[2], &parts[1]].map(|p| p.to_path_buf());
    assert_same_grid(
        &load_mosaic(&shuffled, &LoadOptions::default()).unwrap(),
        &whole,
    );
    // So the map is the same, shading and cast shadows alike.
    let settings = MapSettings {
        shadows: MapShadows::Sweep,
        ..MapSettings::default()
    };
    let never = demray::Cancel::never();
    let (a, b) = (
        render_map(&mosaic, &settings, &never).unwrap(),
        render_map(&whole, &settings, &never).unwrap(),
    );
    assert!(a.shade == b.shade && a.in_shadow == b.in_shadow && a.geotransform == b.geotransform);
}

/// The bundled tile cut into its four quarters by `gdal_translate -srcwin` (Deflate, tiled).
fn quarters_cut_by_gdal(dir: &Path) -> Vec<PathBuf> {
    let half = SIDE / 2;
    let mut parts = Vec::new();
    for (name, col0, row0) in [
        ("nw", 0, 0),
        ("ne", half, 0),
        ("sw", 0, half),
        ("se", half, half),
    ] {
        let path = dir.join(format!("{name}.tif"));
        let cut = std::process::Command::new("gdal_translate")
            .args([
                "-q",
                "-co",
                "COMPRESS=DEFLATE",
                "-co",
                "TILED=YES",
                "-srcwin",
            ])
            .args([col0, row0, QUARTER, QUARTER].map(|v| v.to_string()))
            .arg(BUNDLED)
            .arg(&path)
            .status();
        assert!(
            cut.is_ok_and(|status| status.success()),
            "gdal_translate (apt's gdal-bin) must run"
        );
        parts.push(path);
    }
    parts
}

#[test]
#[ignore = "needs gdal-bin (gdal_translate)"]
fn quarters_cut_by_gdal_are_the_whole_tile() {
    let parts = quarters_cut_by_gdal(&scratch_dir("gdal"));
    let mosaic = load_mosaic(&parts, &LoadOptions::default()).unwrap();
    assert_same_grid(&mosaic, &load(Path::new(BUNDLED)).unwrap());
}

#[cfg(feature = "cli")]
/// Runs the `demray` command; its stderr on failure.
fn demray(args: &[&std::ffi::OsStr]) -> Result<(), String> {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_demray"))
        .args(args)
        .output()
        .unwrap();
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

#[cfg(feature = "cli")]
/// `demray SUBCOMMAND DEM... -o OUT EXTRA...`, the output's bytes.
fn command_output(subcommand: &str, dems: &[PathBuf], out: &Path, extra: &[&str]) -> Vec<u8> {
    let mut args: Vec<&std::ffi::OsStr> = vec![subcommand.as_ref()];
    args.extend(dems.iter().map(|p| p.as_os_str()));
    args.extend(["-o".as_ref(), out.as_os_str()]);
    args.extend(extra.iter().map(std::ffi::OsStr::new));
    demray(&args).unwrap_or_else(|e| panic!("demray {subcommand} failed: {e}"));
    std::fs::read(out).unwrap()
}

#[cfg(feature = "cli")]
/// The quarters named on the command line render and hillshade to the same PNGs, byte for
/// byte, as the whole tile: a seam would change the pixels along the shared edges.
#[test]
fn the_quarters_named_on_the_command_line_render_and_shade_as_the_whole_tile() {
    let dir = scratch_dir("command_line");
    let parts = quarters(&dir);
    let whole = [PathBuf::from(BUNDLED)];
    for (subcommand, extra) in [
        ("render", &["--size", "480x270"][..]),
        ("hillshade", &["--sun", "315,30"][..]),
    ] {
        let a = command_output(
            subcommand,
            &whole,
            &dir.join(format!("{subcommand}_whole.png")),
            extra,
        );
        let b = command_output(
            subcommand,
            &parts,
            &dir.join(format!("{subcommand}_mosaic.png")),
            extra,
        );
        assert!(a.len() > 1000, "{subcommand} wrote an image");
        assert!(
            a == b,
            "{subcommand}: the mosaic's PNG differs from the whole tile's"
        );
    }
}

#[cfg(feature = "cli")]
#[test]
fn the_command_line_names_the_tiles_that_do_not_fit() {
    let dir = scratch_dir("command_line_misfit");
    let nw = dir.join("nw.tif");
    write_quarter(&nw, 0, 0, STEP, 0.0);
    let coarse = dir.join("coarse.tif");
    write_quarter(&coarse, 600, 0, 2.0 * STEP, 0.0);
    let out = dir.join("out.png");
    let message = demray(&[
        "render".as_ref(),
        nw.as_os_str(),
        coarse.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ])
    .expect_err("tiles of different cell sizes are refused");
    assert!(
        message.contains(&*coarse.to_string_lossy())
            && message.contains(&*nw.to_string_lossy())
            && message.contains("tiles are not resampled"),
        "{message}"
    );
    assert!(!out.exists(), "nothing is written");
}

#[test]
fn four_srtm_tiles_make_one_two_degree_dem() {
    let dir = scratch_dir("srtm");
    let bytes = std::fs::read(BUNDLED).unwrap();
    let names = ["N43E001.hgt", "N43E002.hgt", "N42E001.hgt", "N42E002.hgt"];
    let paths: Vec<PathBuf> = names
        .iter()
        .map(|n| {
            let p = dir.join(n);
            std::fs::write(&p, &bytes).unwrap();
            p
        })
        .collect();
    let mosaic = load_mosaic(&paths, &LoadOptions::default()).unwrap();
    // Each tile's edge row and column is its neighbour's: 2 x 1201 - 1 samples a side.
    assert_eq!((mosaic.width, mosaic.height), (2401, 2401));
    let t = mosaic.georef.as_ref().unwrap().transform;
    assert_eq!((t[0], t[3]), (1.0 - STEP / 2.0, 44.0 + STEP / 2.0));
    let tile = load(&paths[0]).unwrap();
    // The south-east tile's own samples, away from the edges the others came first on.
    for (r, c) in [(1, 1), (600, 900), (1199, 1199)] {
        let (mr, mc) = (1200 + r, 1200 + c);
        assert_eq!(mosaic.valid[mr * 2401 + mc], tile.valid[r * SIDE + c]);
        if tile.valid[r * SIDE + c] {
            assert_eq!(mosaic.heights[mr * 2401 + mc], tile.heights[r * SIDE + c]);
        }
    }
    // On the shared column the first tile named (the north-west one, its east edge) wins
    // wherever it has a height.
    for r in (1..1200).step_by(7) {
        if tile.valid[r * SIDE + 1200] {
            assert_eq!(
                mosaic.heights[r * 2401 + 1200],
                tile.heights[r * SIDE + 1200]
            );
        }
    }
}

#[test]
fn tiles_that_do_not_fit_together_are_refused_with_their_names() {
    let dir = scratch_dir("misfits");
    let nw = dir.join("nw.tif");
    write_quarter(&nw, 0, 0, STEP, 0.0);
    let message = |paths: &[PathBuf]| match load_mosaic(paths, &LoadOptions::default()) {
        Ok(_) => panic!("{paths:?} made a mosaic"),
        Err(e) => e.to_string(),
    };

    let coarse = dir.join("coarse.tif");
    write_quarter(&coarse, 600, 0, 2.0 * STEP, 0.0);
    let m = message(&[nw.clone(), coarse.clone()]);
    assert!(m.starts_with(&coarse.display().to_string()), "{m}");
    assert!(
        m.contains("nw.tif") && m.contains("tiles are not resampled"),
        "{m}"
    );

    let shifted = dir.join("shifted.tif");
    write_quarter(&shifted, 600, 0, STEP, 0.5);
    let m = message(&[nw.clone(), shifted]);
    assert!(m.contains("off the grid"), "{m}");

    let utm = data("bigtujunga_crop_utm11.tif");
    let m = message(&[nw.clone(), utm]);
    assert!(m.contains("its CRS is Projected"), "{m}");

    let png = data("puget_16bit.png");
    let m = message(&[nw.clone(), png]);
    assert!(m.contains("no georeferencing"), "{m}");

    assert!(matches!(
        load_mosaic(&[], &LoadOptions::default()),
        Err(DemError::Malformed { .. })
    ));
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}
