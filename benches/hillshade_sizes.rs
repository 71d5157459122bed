//! `demray hillshade` against `gdaldem hillshade` as the DEM grows: the bundled tile
//! (1201^2) and the same upsampled to 4804^2 and 9608^2 (float32, tiled Deflate GeoTIFFs made
//! with GDAL when missing), each command a whole process from file to file, best of several
//! runs taken in turn.
//!
//! `cargo bench --bench hillshade_sizes` writes the table to `benches/results/hillshade.md`.

mod generated;
mod provenance;

use generated::{BUNDLED, best_s, folder, upsampled};

/// Runs of each command; the best is kept.
const RUNS: usize = 3;

fn main() {
    let mut dems = vec![("1201 x 1201", BUNDLED.to_string())];
    for (name, percent) in [("4804 x 4804", 400), ("9608 x 9608", 800)] {
        match upsampled(percent) {
            Some(p) => dems.push((name, p.to_string_lossy().into_owned())),
            None => {
                eprintln!("gdal_translate is not installed (apt-get install gdal-bin)");
                return;
            }
        }
    }
    let dir = folder();
    let out = |n: &str| dir.join(n).to_string_lossy().into_owned();
    let mut table = String::from(
        "| DEM | `gdaldem hillshade` (no cast shadows) | demray, none | demray, sweep (default) | demray, exact | sweep / gdaldem | exact / sweep | sun 8 degrees up: sweep | exact | exact / sweep |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    // Shadows under the table's sun (45 degrees up), then under a low sun, whose long
    // shadows leave the exact method's bounding sweeps more samples to send rays from.
    let runs = [
        ("none", "315,45"),
        ("sweep", "315,45"),
        ("exact", "315,45"),
        ("sweep", "270,8"),
        ("exact", "270,8"),
    ];
    for (name, dem) in &dems {
        // Lat/lon DEMs: gdaldem takes one horizontal scale, metres per degree.
        let gdal_out = out("gdaldem.tif");
        let gdal_args = [
            "hillshade",
            "-q",
            "-az",
            "315",
            "-alt",
            "45",
            "-s",
            "111120",
            dem,
            &gdal_out,
        ];
        let mut best = [f64::INFINITY; 6];
        for _ in 0..RUNS {
            best[0] = best[0].min(best_s(1, "gdaldem", &gdal_args).unwrap_or(f64::NAN));
            for (k, (shadows, sun)) in runs.iter().enumerate() {
                let o = out(&format!("demray-{shadows}.tif"));
                let args = [
                    "hillshade",
                    dem,
                    "-o",
                    &o,
                    "--sun",
                    sun,
                    "--shadows",
                    shadows,
                ];
                best[k + 1] = best[k + 1]
                    .min(best_s(1, env!("CARGO_BIN_EXE_demray"), &args).unwrap_or(f64::NAN));
            }
        }
        let [gdal, none, sweep, exact, low_sweep, low_exact] = best;
        let row = format!(
            "| {name} | {gdal:.2} s | {none:.2} s | {sweep:.2} s | {exact:.2} s | {:.2} | {:.2} | {low_sweep:.2} s | {low_exact:.2} s | {:.2} |\n",
            sweep / gdal,
            exact / sweep,
            low_exact / low_sweep,
        );
        print!("{row}");
        table.push_str(&row);
    }
    for leftover in [
        "gdaldem.tif",
        "demray-none.tif",
        "demray-sweep.tif",
        "demray-exact.tif",
    ] {
        let _ = std::fs::remove_file(dir.join(leftover));
    }
    let results = concat!(env!("CARGO_MANIFEST_DIR"), "/benches/results/hillshade.md");
    let text = format!(
        "# Hillshading large DEMs: demray against gdaldem\n\n{}\n\n`cargo bench --bench hillshade_sizes`, \
         sun at 315 / 45 degrees (and at 270 / 8 where said), best of {RUNS} runs of each whole command \
         (read, shade, write), taken in turn, on {} threads.\n\n{table}",
        provenance::line(),
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    std::fs::write(results, text).expect("benches/results/hillshade.md");
}
