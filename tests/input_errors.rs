//! Bad files are refused with a typed error that names the file and says what is wrong;
//! none panics, and none allocates for an absurd header.

use std::path::{Path, PathBuf};

use demray::dem::DemError;
use demray::dem::format::{LoadOptions, PngEncoding, load, load_with};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Writes `bytes` to a scratch file called `name`.
fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("input_errors");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// Loads `path`, expecting a refusal whose message names the file and contains `reason`.
fn refused(path: &Path, options: &LoadOptions, reason: &str) -> DemError {
    let error = match load_with(path, options) {
        Ok(dem) => panic!(
            "{} loaded as a {} x {} DEM",
            path.display(),
            dem.width,
            dem.height
        ),
        Err(e) => e,
    };
    let message = error.to_string();
    assert!(
        message.starts_with(&path.display().to_string()),
        "does not name the file: {message}"
    );
    assert!(
        message.contains(reason),
        "{message:?} does not say {reason:?}"
    );
    error
}

fn refused_by_default(path: &Path, reason: &str) -> DemError {
    refused(path, &LoadOptions::default(), reason)
}

/// A small little-endian TIFF: `width` x `height` uint16 cells, one strip.
fn tiny_tiff(width: u32, height: u32) -> Vec<u8> {
    let mut bytes = std::io::Cursor::new(Vec::new());
    let mut encoder = tiff::encoder::TiffEncoder::new(&mut bytes).unwrap();
    let cells = vec![7u16; (width * height) as usize];
    encoder
        .write_image::<tiff::encoder::colortype::Gray16>(width, height, &cells)
        .unwrap();
    bytes.into_inner()
}

/// Rewrites the SHORT or LONG value of `tag` in the first IFD of a little-endian TIFF.
fn patch_tiff_tag(bytes: &mut [u8], tag: u16, value: u32) {
    let ifd = u32::from_le_bytes(bytes[4..8].try_into().unwrap()) as usize;
    let count = u16::from_le_bytes([bytes[ifd], bytes[ifd + 1]]) as usize;
    for e in 0..count {
        let at = ifd + 2 + 12 * e;
        if u16::from_le_bytes([bytes[at], bytes[at + 1]]) == tag {
            bytes[at + 2..at + 4].copy_from_slice(&4u16.to_le_bytes()); // LONG
            bytes[at + 4..at + 8].copy_from_slice(&1u32.to_le_bytes());
            bytes[at + 8..at + 12].copy_from_slice(&value.to_le_bytes());
            return;
        }
    }
    panic!("no tag {tag}");
}

#[test]
fn an_empty_file() {
    refused_by_default(&scratch("empty.tif", b""), "the file is empty");
    refused_by_default(&scratch("empty.hgt", b""), "the file is empty");
}

#[test]
fn truncated_files() {
    let tiff = std::fs::read(data("n42_float32_deflate_tiled.tif")).unwrap();
    refused_by_default(&scratch("cut.tif", &tiff[..tiff.len() / 2]), "truncated");
    let asc = std::fs::read(data("n42.asc")).unwrap();
    refused_by_default(&scratch("cut.asc", &asc[..asc.len() / 2]), "truncated");
    let png = std::fs::read(data("puget_16bit.png")).unwrap();
    refused_by_default(
        &scratch("cut.png", &png[..png.len() / 2]),
        "not a readable PNG",
    );
    let hgt = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt")).unwrap();
    refused_by_default(
        &scratch("N42E001.hgt", &hgt[..hgt.len() - 2]),
        "is neither an SRTM1 (3601 x 3601) nor an SRTM3 (1201 x 1201) tile",
    );
}

#[test]
fn wrong_magic_bytes() {
    refused_by_default(
        &scratch("dem.tif", b"hello, not a TIFF"),
        "does not start with a TIFF header",
    );
    refused_by_default(
        &scratch("dem.png", b"GIF89a....."),
        "a GIF image, not a DEM",
    );
    refused_by_default(
        &scratch("dem.dat", b"\x00\x01\x02\x03"),
        "not a DEM format demray reads",
    );
    refused_by_default(&scratch("dem.zip", b"PK\x03\x04rest"), "unzip it");
}

#[test]
fn a_mislabelled_file_loads_by_its_magic() {
    let asc = std::fs::read(data("n42.asc")).unwrap();
    let dem = load(&scratch("really_a_grid.tif", &asc)).unwrap();
    assert_eq!(dem.format, "ESRI ASCII grid");
}

#[test]
fn absurd_header_sizes_are_refused_before_allocating() {
    let asc = scratch(
        "huge.asc",
        b"ncols 1000000\nnrows 1000000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3\n",
    );
    let e = refused_by_default(&asc, "1000000 x 1000000 cells is too large");
    assert!(matches!(e, DemError::TooLarge { .. }));

    let mut tiff = tiny_tiff(4, 4);
    patch_tiff_tag(&mut tiff, 256, 1_000_000);
    patch_tiff_tag(&mut tiff, 257, 1_000_000);
    patch_tiff_tag(&mut tiff, 278, 1_000_000); // RowsPerStrip: still one strip
    let e = refused_by_default(
        &scratch("huge.tif", &tiff),
        "1000000 x 1000000 cells is too large",
    );
    assert!(matches!(e, DemError::TooLarge { .. }));

    // Within the limit but far more cells than the file can hold.
    let asc = scratch(
        "short.asc",
        b"ncols 20000\nnrows 20000\nxllcorner 0\nyllcorner 0\ncellsize 1\n1\n",
    );
    refused_by_default(&asc, "cannot hold 20000 x 20000 cells");
    let mut tiff = tiny_tiff(4, 4);
    patch_tiff_tag(&mut tiff, 256, 20_000);
    patch_tiff_tag(&mut tiff, 257, 20_000);
    patch_tiff_tag(&mut tiff, 278, 20_000);
    refused_by_default(
        &scratch("short.tif", &tiff),
        "cannot hold 20000 x 20000 cells",
    );
}

#[test]
fn nan_and_infinite_heights() {
    let header = "ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 30\n";
    let e = refused_by_default(
        &scratch("nan.asc", format!("{header}nan nan\nNaN nan\n").as_bytes()),
        "every cell is nodata",
    );
    assert!(matches!(e, DemError::AllVoid { .. }));
    refused_by_default(
        &scratch("inf.asc", format!("{header}1 2\ninf 4\n").as_bytes()),
        "cell (0, 1) holds an infinite height",
    );
    // A NaN among heights is a void, declared or not.
    let dem = load(&scratch(
        "one_nan.asc",
        format!("{header}1 2\nnan 4\n").as_bytes(),
    ))
    .unwrap();
    assert_eq!(dem.void_count(), 1);
    // Every cell at the declared nodata.
    refused_by_default(
        &scratch(
            "all_nodata.asc",
            format!("{header}NODATA_value -9999\n-9999 -9999 -9999 -9999\n").as_bytes(),
        ),
        "every cell is nodata",
    );
}

#[test]
fn a_one_by_one_dem() {
    let asc = scratch(
        "one.asc",
        b"ncols 1\nnrows 1\nxllcorner 0\nyllcorner 0\ncellsize 30\n5\n",
    );
    let e = refused_by_default(&asc, "1 x 1 cells is too small");
    assert!(matches!(e, DemError::TooSmall { .. }));
    refused_by_default(
        &scratch("one.tif", &tiny_tiff(1, 1)),
        "1 x 1 cells is too small",
    );
}

#[test]
fn a_photo_instead_of_a_dem() {
    refused_by_default(&data("rose_photo.png"), "a colour picture, not a heightmap");
    refused_by_default(&data("rose_photo.jpg"), "a JPEG image: a photo, not a DEM");
    let greyscale_only = LoadOptions {
        png_encoding: PngEncoding::Greyscale,
        ..LoadOptions::default()
    };
    refused(
        &data("rose_photo.png"),
        &greyscale_only,
        "a colour PNG is not a greyscale heightmap",
    );
}

#[test]
fn a_bad_ascii_header() {
    refused_by_default(
        &scratch(
            "nocell.asc",
            b"ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\n1 2 3 4\n",
        ),
        "no cellsize",
    );
    refused_by_default(
        &scratch(
            "word.asc",
            b"ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 x 4\n",
        ),
        "\"x\" at cell (0, 1) is not a height",
    );
    refused_by_default(
        &scratch(
            "extra.asc",
            b"ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n1 2 3 4 5\n",
        ),
        "more than the 2 x 2 heights",
    );
}

/// A small ESRI grid of 3 x 3 metre cells with its lower-left corner at `x`, `y`.
fn grid_at(name: &str, x: &str, y: &str) -> PathBuf {
    let text = format!(
        "ncols 3\nnrows 3\nxllcorner {x}\nyllcorner {y}\ncellsize 30\nNODATA_value -9999\n\
         1 2 3\n4 5 6\n7 8 9\n"
    );
    scratch(name, text.as_bytes())
}

#[test]
fn a_mosaic_tile_whose_corner_is_absurdly_far_is_refused_naming_it() {
    let near = grid_at("near.asc", "500000", "4000000");
    for (name, x) in [("far.asc", "1e300"), ("farther.asc", "-1e308")] {
        let far = grid_at(name, x, "4000000");
        let error =
            demray::dem::format::load_mosaic(&[near.clone(), far.clone()], &LoadOptions::default())
                .map(|dem| (dem.width, dem.height));
        let message = match error {
            Ok(size) => panic!("{name}: a mosaic of {size:?}"),
            Err(e) => e.to_string(),
        };
        assert!(message.starts_with(&far.display().to_string()), "{message}");
        assert!(
            message.contains("farther than a mosaic can reach"),
            "{message}"
        );
    }
}

#[cfg(feature = "cli")]
mod on_the_command_line {
    use std::path::Path;
    use std::process::Output;

    fn demray(args: &[&str]) -> Output {
        std::process::Command::new(env!("CARGO_BIN_EXE_demray"))
            .args(args)
            .output()
            .unwrap()
    }

    /// Refused with a message that says `reason`, and without a panic.
    fn refused(args: &[&str], reason: &str) {
        let out = demray(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} succeeded");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(
            stderr.contains(reason),
            "{args:?}: {stderr:?} does not say {reason:?}"
        );
    }

    const DEM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");

    #[test]
    fn info_on_a_mosaic_with_a_tile_at_1e300_says_why() {
        let near = super::grid_at("cli-near.asc", "500000", "4000000");
        let far = super::grid_at("cli-far.asc", "1e300", "4000000");
        refused(
            &["info", near.to_str().unwrap(), far.to_str().unwrap()],
            "farther than a mosaic can reach",
        );
    }

    #[test]
    fn a_precision_that_is_no_number_of_vertices_is_refused_and_a_huge_one_lowered() {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("precision.png");
        let _ = std::fs::remove_file(&out); // an earlier run's
        let flags = |p: &'static str| {
            let path = out.to_str().unwrap();
            [
                "render",
                DEM,
                "-o",
                path,
                "--size",
                "64x36",
                "--precision",
                p,
            ]
            .map(str::to_owned)
        };
        for p in ["0", "-1", "NaN", "inf"] {
            let args = flags(p);
            refused(&args.each_ref().map(String::as_str), "precision");
        }
        assert!(!out.exists());
        // 1e16 vertices a cell overflowed the vertex count; it is the most the mesh may take,
        // lowered to what the vertex budget holds, as any precision finer than that is.
        let args = flags("1e16");
        let run = demray(&args.each_ref().map(String::as_str));
        assert!(
            run.status.success(),
            "{}",
            String::from_utf8_lossy(&run.stderr)
        );
        assert!(out.exists());
    }

    #[test]
    fn an_impossible_date_is_refused() {
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("feb31.png");
        for when in [
            "2026-02-31T06:00Z",
            "2026-02-29T06:00Z",
            "99999999999999999-01-01T06:00Z",
        ] {
            refused(
                &[
                    "animate",
                    DEM,
                    "-o",
                    out.to_str().unwrap(),
                    "--size",
                    "64x36",
                    "--frames",
                    "2",
                    "--when-from",
                    when,
                    "--when-to",
                    "2026-03-01T18:00Z",
                ],
                "is not a date and time",
            );
        }
    }

    #[test]
    fn a_huge_upsample_is_refused_before_any_allocation() {
        refused(
            &[
                "bench",
                DEM,
                "--upsample",
                "18446744073709551615",
                "--methods",
                "default",
            ],
            "too large",
        );
    }

    #[test]
    fn a_still_whose_scene_file_cannot_be_written_keeps_the_png_it_would_replace() {
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("save-scene");
        std::fs::create_dir_all(&dir).unwrap();
        let png = dir.join("a.png");
        std::fs::write(&png, "the user's picture").unwrap();
        let scene = dir.join("no/such/dir/s.json");
        refused(
            &[
                "render",
                DEM,
                "-o",
                png.to_str().unwrap(),
                "--size",
                "64x36",
                "--save-scene",
                scene.to_str().unwrap(),
            ],
            "s.json",
        );
        assert_eq!(std::fs::read_to_string(&png).unwrap(), "the user's picture");
        let names: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(names.len(), 1, "no temporary file is left: {names:?}");
    }
}
