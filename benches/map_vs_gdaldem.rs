//! `demray hillshade` beside `gdaldem hillshade` (and SAGA's analytical hillshading with
//! shadows, where `saga_cmd` is installed) on the same DEM, each run as its own process from
//! file to file, best of several runs.
//!
//! `cargo bench --bench map_vs_gdaldem [-- DEM]` (default: the bundled Pyrenees tile).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

const RUNS: usize = 7;

/// The best wall time in milliseconds of `RUNS` runs of a command.
fn best_ms(program: &str, args: &[&str]) -> Option<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..RUNS {
        let start = Instant::now();
        let status = Command::new(program).args(args).output().ok()?.status;
        if !status.success() {
            eprintln!("{program} {args:?} failed");
            return None;
        }
        best = best.min(start.elapsed().as_secs_f64() * 1e3);
    }
    Some(best)
}

fn main() {
    let dem = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt"))
        });
    let dir = std::env::temp_dir().join(format!("demray-map-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    let out = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let d = dem.to_string_lossy().into_owned();
    let geographic = Path::new(&d)
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("hgt"));

    let mut gdal_args = vec!["hillshade", "-q", "-az", "315", "-alt", "45"];
    if geographic {
        gdal_args.extend(["-s", "111120"]);
    }
    let gdal_out = out("gdaldem.tif");
    gdal_args.extend([d.as_str(), gdal_out.as_str()]);
    let Some(gdal) = best_ms("gdaldem", &gdal_args) else {
        eprintln!("gdaldem is not installed (apt-get install gdal-bin)");
        return;
    };
    println!("{:<34} {:>9.1} ms", "gdaldem hillshade (no shadows)", gdal);
    for shadows in ["none", "sweep", "indirect", "exact"] {
        let o = out(&format!("demray-{shadows}.tif"));
        let args = [
            "hillshade",
            d.as_str(),
            "-o",
            o.as_str(),
            "--sun",
            "315,45",
            "--shadows",
            shadows,
        ];
        if let Some(ms) = best_ms(env!("CARGO_BIN_EXE_demray"), &args) {
            println!(
                "{:<34} {:>9.1} ms   {:.2} x gdaldem",
                format!("demray hillshade --shadows {shadows}"),
                ms,
                ms / gdal
            );
        }
    }
    // SAGA reads the DEM through GDAL; METHOD=2 is shading with cast shadows.
    let saga_out = out("saga.sg-grd-z");
    let (elevation, shade) = (format!("-ELEVATION={d}"), format!("-SHADE={saga_out}"));
    let saga_args = [
        "ta_lighting",
        "0",
        &elevation,
        &shade,
        "-METHOD=2",
        "-AZIMUTH=315",
        "-DECLINATION=45",
        "-UNIT=1",
    ];
    match best_ms("saga_cmd", &saga_args) {
        Some(ms) => println!(
            "{:<34} {:>9.1} ms   {:.2} x gdaldem",
            "saga ta_lighting (shadows)",
            ms,
            ms / gdal
        ),
        None => println!("saga_cmd not available (apt-get install saga): skipped"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
