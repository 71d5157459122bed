//! Large DEMs for the benchmarks, made from the bundled tile with GDAL when missing, in a
//! folder outside the project (`DEMRAY_BENCH_DIR`, default `/tmp/demray-bench`): upsampled
//! with cubic interpolation (deterministic), float32, in the layouts GeoTIFF writers use.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

pub const BUNDLED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");

pub fn folder() -> PathBuf {
    let dir = std::env::var_os("DEMRAY_BENCH_DIR")
        .map_or_else(|| PathBuf::from("/tmp/demray-bench"), PathBuf::from);
    std::fs::create_dir_all(&dir).expect("the benchmark folder");
    dir
}

/// Runs `gdal_translate` with `args` to make `out` unless it exists; false if GDAL is missing
/// or fails.
pub fn translate(out: &Path, args: &[&str]) -> bool {
    if out.exists() {
        return true;
    }
    let partial = out.with_extension("partial.tif");
    let ok = Command::new("gdal_translate")
        .arg("-q")
        .args(args)
        .arg(&partial)
        .status()
        .is_ok_and(|s| s.success());
    ok && std::fs::rename(&partial, out).is_ok()
}

/// The bundled tile upsampled `percent` % (400: 4804^2, 800: 9608^2), float32, tiled,
/// Deflate: the issue's `gdal_translate -ot Float32 -outsize 800% 800% -r cubic`.
pub fn upsampled(percent: u32) -> Option<PathBuf> {
    let out = folder().join(format!("n42_x{percent}_deflate_tiled.tif"));
    let size = format!("{percent}%");
    let args = [
        "-ot",
        "Float32",
        "-outsize",
        &size,
        &size,
        "-r",
        "cubic",
        "-co",
        "TILED=YES",
        "-co",
        "COMPRESS=DEFLATE",
        "-co",
        "BIGTIFF=YES",
        BUNDLED,
    ];
    translate(&out, &args).then_some(out)
}

/// The best wall time in seconds of `runs` runs of a command, or None if it fails.
pub fn best_s(runs: usize, program: &str, args: &[&str]) -> Option<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let start = Instant::now();
        let output = Command::new(program).args(args).output().ok()?;
        if !output.status.success() {
            eprintln!(
                "{program} {args:?} failed: {}",
                String::from_utf8_lossy(&output.stderr)
            );
            return None;
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    Some(best)
}
