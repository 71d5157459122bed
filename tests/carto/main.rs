//! The cartographic products: `demray contours` (`contours.rs`), `demray mesh` (`mesh.rs`),
//! the overlays drawn over stills and maps (`overlays.rs`) and the map plate (`plate.rs`),
//! each against referees from outside where one is installed: GDAL's `gdal_contour` and
//! `gdaltransform` (gdal-bin), trimesh (PyPI) and Khronos's glTF-Validator (npm).
#![cfg(feature = "cli")]

mod contours;
mod mesh;
mod overlays;
mod plate;

use std::process::{Command, Output};

/// 600 x 400 samples of 30 m in UTM zone 11N, 533 to 2014 m.
const SAN_GABRIEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/bigtujunga_crop_utm11.tif"
);

/// A fresh folder for one test's files, removed when the test ends, passed or failed.
fn scratch() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("demray-carto-")
        .tempdir()
        .expect("temporary directory")
}

fn demray(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_demray"))
        .args(args)
        .output()
        .expect("demray runs")
}

/// `demray args`, which must succeed.
fn demray_ok(args: &[&str]) {
    let out = demray(args);
    assert!(
        out.status.success(),
        "demray {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}
