//! A coarse copy of a large DEM for a first picture: from a COG's overviews, or from every
//! k-th sample of every k-th row; either way over exactly the full grid's extent, so that a
//! view set on the copy fits the full grid.

use std::path::{Path, PathBuf};

use demray::Cancel;
use demray::dem::Dem;
use demray::dem::format::{LoadOptions, load, load_coarse};
use tiff::encoder::{TiffEncoder, colortype::Gray32Float};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn coarse(path: &Path, side: usize) -> Option<Dem> {
    load_coarse(path, &LoadOptions::default(), side, &Cancel::never()).unwrap()
}

fn assert_same_extent(a: &Dem, b: &Dem) {
    let ((ax, ay), (bx, by)) = (a.extent(), b.extent());
    assert!(
        (ax - bx).abs() < 1e-6 && (ay - by).abs() < 1e-6,
        "extents differ: {ax} x {ay} m against {bx} x {by} m"
    );
}

#[test]
fn a_cog_gives_its_smallest_overview_at_least_as_large_as_asked() {
    // n42_cog.tif: 200 x 200 with overviews of 100 x 100 and 50 x 50.
    let path = data("n42_cog.tif");
    let full = load(&path).unwrap();
    let copy = coarse(&path, 60).unwrap();
    assert_eq!((copy.width, copy.height), (100, 100));
    assert!(copy.format.ends_with("a coarse copy"), "{}", copy.format);
    assert_same_extent(&copy, &full);
    // Its world frame is the full grid's: the same centre in the CRS.
    let centre = |d: &Dem| d.georef.as_ref().unwrap().centre(d.width, d.height);
    let (a, b) = (centre(&copy), centre(&full));
    assert!((a.0 - b.0).abs() < 1e-9 && (a.1 - b.1).abs() < 1e-9);
    assert_eq!(coarse(&path, 40).map(|d| d.width), Some(50));
    // None is as large as asked: the largest there is.
    assert_eq!(coarse(&path, 150).map(|d| d.width), Some(100));
    // A file no larger than asked has no coarse copy: it loads quickly as it is.
    assert!(coarse(&path, 200).is_none());
    assert!(coarse(&data("n42.asc"), 10).is_none(), "not a GeoTIFF");
}

#[test]
fn without_overviews_every_kth_sample_of_every_kth_row_is_read() {
    // 1001 x 601 samples, h = column + 1000 x row, in strips of 3 rows, no georeferencing.
    let (w, h) = (1001u32, 601u32);
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("coarse_strips.tif");
    let heights: Vec<f32> = (0..w * h)
        .map(|i| (i % w + 1000 * (i / w)) as f32)
        .collect();
    {
        let mut tiff = TiffEncoder::new(std::fs::File::create(&path).unwrap()).unwrap();
        let mut image = tiff.new_image::<Gray32Float>(w, h).unwrap();
        image.rows_per_strip(3).unwrap();
        image.write_data(&heights).unwrap();
    }
    let full = load(&path).unwrap();
    // The longer side 1001 over 100 samples: a step of 11 cells, so 1000 / 11 rounded up
    // plus one = 92 columns and 600 / 11 rounded up plus one = 56 rows, spread evenly from
    // the first sample to the last.
    let copy = coarse(&path, 100).unwrap();
    assert_eq!((copy.width, copy.height), (92, 56));
    for (i, j) in [(0, 0), (0, 91), (55, 0), (55, 91), (20, 33)] {
        let row = (i as f64 * 600.0 / 55.0).round();
        let col = (j as f64 * 1000.0 / 91.0).round();
        assert_eq!(
            copy.at(j, i) as f64,
            col + 1000.0 * row,
            "sample ({j}, {i})"
        );
    }
    assert_same_extent(&copy, &full);
}

#[test]
fn tiles_without_overviews_give_the_full_grids_samples() {
    let path = data("n42_float32_deflate_tiled.tif");
    let full = load(&path).unwrap();
    let copy = coarse(&path, 50).unwrap();
    assert_same_extent(&copy, &full);
    let (m, n) = (copy.width, full.width);
    for i in 0..copy.height {
        for j in 0..m {
            let row = (i as f64 * (full.height - 1) as f64 / (copy.height - 1) as f64).round();
            let col = (j as f64 * (n - 1) as f64 / (m - 1) as f64).round();
            let (row, col) = (row as usize, col as usize);
            if full.valid[row * n + col] {
                assert_eq!(copy.at(j, i), full.at(col, row), "sample ({j}, {i})");
            }
        }
    }
}

#[test]
#[ignore = "needs gdal-bin (gdal_translate)"]
fn deep_tiles_without_overviews_give_a_copy_from_their_top_rows() {
    // 1001 x 1210 samples in 16 x 16 tiles: a copy 13 cells apart would inflate every tile
    // through, so it takes the 76 tiles' top rows and the last row alone. Only those rows
    // hold h = column + 1000 x row; every other row holds 0, which no copy row may show.
    let (w, h) = (1001u32, 1210u32);
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let (plain, tiled) = (
        dir.join("coarse_tops_plain.tif"),
        dir.join("coarse_tops.tif"),
    );
    let height = |col: u32, row: u32| {
        if row.is_multiple_of(16) || row == h - 1 {
            (col + 1000 * row) as f32
        } else {
            0.0
        }
    };
    let heights: Vec<f32> = (0..w * h).map(|i| height(i % w, i / w)).collect();
    {
        let mut tiff = TiffEncoder::new(std::fs::File::create(&plain).unwrap()).unwrap();
        tiff.write_image::<Gray32Float>(w, h, &heights).unwrap();
    }
    let made = std::process::Command::new("gdal_translate")
        .args([
            "-q",
            "-co",
            "TILED=YES",
            "-co",
            "BLOCKXSIZE=16",
            "-co",
            "BLOCKYSIZE=16",
        ])
        .args(["-co", "COMPRESS=DEFLATE", "-co", "PREDICTOR=3"])
        .args([&plain, &tiled])
        .status();
    assert!(
        made.is_ok_and(|s| s.success()),
        "gdal_translate (apt's gdal-bin) must run"
    );
    let full = load(&tiled).unwrap();
    assert_eq!(full.at(0, 1), 0.0, "the rows between the tops hold 0");
    let copy = coarse(&tiled, 100).unwrap();
    // 1209 / 16 rounded down plus one rows, 1209 / 75 cells apart: between two tops each,
    // where the heights are linear in the row. Columns about as far apart: 16.
    assert_eq!((copy.width, copy.height), (64, 76));
    let spacing = 1209.0 / 75.0;
    for i in 0..copy.height {
        for j in 0..copy.width {
            let col = (j as f64 * 1000.0 / 63.0).round();
            let expected = col + 1000.0 * i as f64 * spacing;
            let got = copy.at(j, i) as f64;
            assert!(
                (got - expected).abs() < 0.5,
                "sample ({j}, {i}): {got} against {expected}"
            );
        }
    }
    assert_same_extent(&copy, &full);
}
