//! Reading a 9608 x 9608 float32 GeoTIFF: `demray info` (load, fill voids, statistics)
//! beside `gdal_translate -of ENVI` (decode and write raw) on the same file, for each layout
//! writers use, each a whole process, best of several runs taken in turn.
//!
//! `cargo bench --bench reading_vs_gdal` writes the table to `benches/results/reading.md`.
//! The files are made once in `DEMRAY_BENCH_DIR` (default `/tmp/demray-bench`).

mod generated;
mod provenance;

use generated::{best_s, folder, translate, upsampled};

/// Runs of each command; the best is kept (the machine is shared, the best is the least
/// disturbed).
const RUNS: usize = 3;

fn main() {
    let Some(deflate) = upsampled(800) else {
        eprintln!("gdal_translate is not installed (apt-get install gdal-bin)");
        return;
    };
    let dir = folder();
    let source = deflate.to_string_lossy().into_owned();
    let mut layouts = vec![("tiled 256 x 256, Deflate", deflate.clone())];
    for (name, file, options) in [
        (
            "tiled 256 x 256, LZW",
            "lzw_tiled",
            &["-co", "TILED=YES", "-co", "COMPRESS=LZW"][..],
        ),
        (
            "tiled 256 x 256, uncompressed",
            "none_tiled",
            &["-co", "TILED=YES"][..],
        ),
        (
            "strips, Deflate",
            "deflate_strips",
            &["-co", "COMPRESS=DEFLATE"][..],
        ),
        (
            "tiled, Deflate, floating-point predictor",
            "deflate_pred3_tiled",
            &[
                "-co",
                "TILED=YES",
                "-co",
                "COMPRESS=DEFLATE",
                "-co",
                "PREDICTOR=3",
            ][..],
        ),
    ] {
        let out = dir.join(format!("n42_x800_{file}.tif"));
        let mut args = options.to_vec();
        args.extend(["-co", "BIGTIFF=YES", source.as_str()]);
        if translate(&out, &args) {
            layouts.push((name, out));
        }
    }
    let raw = dir.join("gdal_out.raw").to_string_lossy().into_owned();
    let mut table = String::from(
        "| 9608 x 9608 float32 GeoTIFF | file | `gdal_translate -of ENVI` | `demray info` | demray / GDAL |\n|---|---|---|---|---|\n",
    );
    for (name, file) in &layouts {
        let f = file.to_string_lossy().into_owned();
        let mb = std::fs::metadata(file).map_or(0.0, |m| m.len() as f64 / 1e6);
        let (mut gdal, mut demray) = (f64::INFINITY, f64::INFINITY);
        // In turn, so both see the same load on the machine.
        for _ in 0..RUNS {
            gdal = gdal.min(
                best_s(1, "gdal_translate", &["-q", "-of", "ENVI", &f, &raw]).unwrap_or(f64::NAN),
            );
            demray = demray
                .min(best_s(1, env!("CARGO_BIN_EXE_demray"), &["info", &f]).unwrap_or(f64::NAN));
        }
        let row = format!(
            "| {name} | {mb:.0} MB | {gdal:.2} s | {demray:.2} s | {:.2} |\n",
            demray / gdal
        );
        print!("{row}");
        table.push_str(&row);
    }
    for leftover in ["gdal_out.raw", "gdal_out.hdr", "gdal_out.raw.aux.xml"] {
        let _ = std::fs::remove_file(dir.join(leftover));
    }
    let results = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/results/reading.md");
    let text = format!(
        "# Reading large GeoTIFFs: demray against GDAL\n\n{}\n\n`cargo bench --bench reading_vs_gdal`, \
         best of {RUNS} runs of each whole command, taken in turn, on {} threads.\n\n{table}",
        provenance::line(),
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    std::fs::write(results, text).expect("benches/results/reading.md");
}
