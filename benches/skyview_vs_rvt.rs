//! demray's sky-view factor beside the Relief Visualization Toolbox's (rvt-py), with the
//! multidirectional hillshade beside `gdaldem hillshade -multidirectional` and a colour ramp
//! beside `gdaldem color-relief`, all in one run; writes `benches/results/skyview.md`.
//!
//! `cargo bench --bench skyview_vs_rvt`. Needs python3 with rvt-py (`pip install --no-deps
//! rvt-py`, `pip install scipy numpy`) and gdal-bin; a peer that is missing is skipped. Runs
//! on the bundled Pyrenees tile, and on Puget Sound (0.1 m per unit, 160 m cells) where
//! `../shared/dem` holds it.
//!
//! RVT takes one cell size: it is given the DEM's mean cell (the geometric mean of the two
//! sides), and its correlation is measured against demray on the same square cells. RVT
//! searches a radius in pixels; demray is given the same radius in metres. Correlations are
//! over valid cells at least a radius from the edge (RVT pads the edges by reflection).

mod provenance;

use std::fmt::Write as _;
use std::path::Path;
use std::process::Command;
use std::time::Instant;

use demray::Dem;
use demray::dem::format::{LoadOptions, load_with};
use demray::look::ramp::Ramp;
use demray::look::skyview::{SkyViewSettings, sky_view_factor};

const DEMRAY_RUNS: usize = 3;

fn main() {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("demray-skyview-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temporary directory");
    // The machine's load when the run started: these peers share it with everything else.
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().map(str::to_owned))
        .unwrap_or_else(|| "unknown".into());
    let build = if cfg!(debug_assertions) {
        "a build with debug assertions (the test profile)"
    } else {
        "a release build"
    };
    let mut report = format!(
        "# Sky-view factor, multidirectional hillshade and colour ramps against their peers\n\n\
         {}\n\n\
         One run of `benches/skyview_vs_rvt.rs` from {build}, on {} threads, load average \
         {load} at the start. 16 directions; demray's time is the best of 3 runs of the \
         library call, RVT's the `sky_view_factor` call alone (rvt-py 2.2, numpy, one \
         thread), gdaldem's the whole command.\n\n",
        provenance::line(),
        std::thread::available_parallelism().map_or(1, |n| n.get()),
    );
    let mut dems = vec![(
        "Pyrenees (N42E001, 1201 x 1201)",
        manifest.join("assets/N42E001.hgt"),
        LoadOptions::default(),
    )];
    let puget = manifest.join("../shared/dem/puget_sound_ps_height_1k.png");
    if puget.exists() {
        dems.push((
            "Puget Sound (1025 x 1025, 160 m)",
            puget,
            LoadOptions {
                heightmap: demray::dem::format::HeightmapScale {
                    metres_per_unit: 0.1,
                    metres_per_sample: 160.0,
                },
                ..LoadOptions::default()
            },
        ));
    }
    report.push_str(
        "| DEM | radius | RVT | demray, same radius | speed-up | demray, no radius | \
         correlation with RVT (same radius) | correlation, demray unbounded |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    let mut own_cells = String::new();
    for (name, path, options) in &dems {
        let dem = load_with(path, options).expect("DEM");
        let cell = (dem.cell_size[0] * dem.cell_size[1]).sqrt();
        // RVT's geometry: square cells of the mean size.
        let square = Dem::from_heights(
            dem.width,
            dem.height,
            dem.heights
                .iter()
                .zip(&dem.valid)
                .map(|(h, v)| if v { *h } else { f32::NAN })
                .collect(),
            [cell, cell],
        );
        let npy = dir.join("dem.npy");
        write_npy(&npy, &square);
        let (unbounded_ms, unbounded) = demray_svf(&square, None);
        for radius in [10usize, 100] {
            let (ms, ours) = demray_svf(&square, Some(radius as f64 * cell));
            let rvt = rvt_svf(&npy, cell, radius, &dir);
            let (rvt_s, r_same, r_unbounded) = match &rvt {
                Some((seconds, theirs)) => (
                    format!("{:.2} s", seconds),
                    correlation(&square, radius, &ours, theirs),
                    correlation(&square, radius, &unbounded, theirs),
                ),
                None => ("not installed".into(), f64::NAN, f64::NAN),
            };
            let speedup = rvt
                .as_ref()
                .map_or("-".into(), |(s, _)| format!("{:.0} x", s * 1e3 / ms));
            let line = format!(
                "| {name} | {radius} px ({:.0} m) | {rvt_s} | {ms:.0} ms | {speedup} | \
                 {unbounded_ms:.0} ms | {r_same:.4} | {r_unbounded:.4} |\n",
                radius as f64 * cell
            );
            eprint!("{line}");
            report.push_str(&line);
        }
        let (own_ms, _) = demray_svf(&dem, None);
        let _ = writeln!(
            own_cells,
            "- {name}: demray on the DEM's own cells ({:.1} x {:.1} m), no radius: {own_ms:.0} ms.",
            dem.cell_size[0], dem.cell_size[1]
        );
    }
    report.push('\n');
    report.push_str(&own_cells);
    report.push_str(&gdal_comparisons(manifest, &dir));
    let out = manifest.join("benches/results/skyview.md");
    std::fs::write(&out, &report).expect("write the results");
    println!("{report}");
    eprintln!("wrote {}", out.display());
}

/// demray's sky-view factor: the best time of [`DEMRAY_RUNS`] in milliseconds, and values.
fn demray_svf(dem: &Dem, radius_m: Option<f64>) -> (f64, Vec<f32>) {
    let settings = SkyViewSettings {
        radius_m,
        ..SkyViewSettings::default()
    };
    let mut best = f64::INFINITY;
    let mut values = Vec::new();
    for _ in 0..DEMRAY_RUNS {
        let start = Instant::now();
        let svf =
            sky_view_factor(dem, &settings, &demray::Cancel::never()).expect("sky-view factor");
        best = best.min(start.elapsed().as_secs_f64() * 1e3);
        values = svf.values;
    }
    (best, values)
}

/// RVT's sky-view factor: seconds and values, or `None` where rvt-py is not installed.
fn rvt_svf(npy: &Path, cell: f64, radius: usize, dir: &Path) -> Option<(f64, Vec<f32>)> {
    let out = dir.join(format!("rvt-{radius}.npy"));
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/rvt_svf.py");
    let result = Command::new("python3")
        .arg(script)
        .arg(npy)
        .arg(cell.to_string())
        .arg(radius.to_string())
        .arg(&out)
        .output()
        .ok()?;
    if !result.status.success() {
        eprintln!("rvt-py: {}", String::from_utf8_lossy(&result.stderr));
        return None;
    }
    let seconds = String::from_utf8_lossy(&result.stdout)
        .trim()
        .parse()
        .ok()?;
    Some((seconds, read_npy(&out)))
}

/// Pearson correlation over valid cells at least `margin` cells from the edge where RVT has
/// a value.
fn correlation(dem: &Dem, margin: usize, a: &[f32], b: &[f32]) -> f64 {
    let (w, h) = (dem.width, dem.height);
    let pairs = (margin..h - margin)
        .flat_map(|r| (margin..w - margin).map(move |c| r * w + c))
        .filter(|i| dem.valid[*i] && b[*i].is_finite())
        .map(|i| (a[i] as f64, b[i] as f64));
    pearson(pairs)
}

fn pearson(pairs: impl Iterator<Item = (f64, f64)>) -> f64 {
    let (mut n, mut sa, mut sb, mut saa, mut sbb, mut sab) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (x, y) in pairs {
        n += 1.0;
        sa += x;
        sb += y;
        saa += x * x;
        sbb += y * y;
        sab += x * y;
    }
    let cov = sab / n - sa / n * (sb / n);
    cov / ((saa / n - (sa / n).powi(2)).sqrt() * (sbb / n - (sb / n).powi(2)).sqrt())
}

/// A float32 grid as a NumPy `.npy` file (voids NaN).
fn write_npy(path: &Path, dem: &Dem) {
    let mut header = format!(
        "{{'descr': '<f4', 'fortran_order': False, 'shape': ({}, {}), }}",
        dem.height, dem.width
    );
    // Magic (6) + version (2) + length (2) + header, padded to 64 bytes with a newline.
    while (10 + header.len() + 1) % 64 != 0 {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    for (h, valid) in dem.heights.iter().zip(&dem.valid) {
        let v = if valid { *h } else { f32::NAN };
        bytes.extend(v.to_le_bytes());
    }
    std::fs::write(path, bytes).expect("write .npy");
}

/// The values of a little-endian float32 `.npy` file written by [`write_npy`]'s reader.
fn read_npy(path: &Path) -> Vec<f32> {
    let bytes = std::fs::read(path).expect("read .npy");
    let header = u16::from_le_bytes([bytes[8], bytes[9]]) as usize;
    bytes[10 + header..]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// The multidirectional hillshade and a colour ramp against gdaldem, as markdown.
fn gdal_comparisons(manifest: &Path, dir: &Path) -> String {
    let dem_path = manifest.join("assets/N42E001.hgt");
    let d = dem_path.to_string_lossy().into_owned();
    let out = |name: &str| dir.join(name).to_string_lossy().into_owned();
    let timed = |program: &str, args: &[&str]| -> Option<f64> {
        let start = Instant::now();
        let status = Command::new(program).args(args).output().ok()?.status;
        status
            .success()
            .then(|| start.elapsed().as_secs_f64() * 1e3)
    };
    let demray = env!("CARGO_BIN_EXE_demray");
    let mut md = String::from(
        "\n## Multidirectional hillshade and colour ramps against gdaldem (Pyrenees)\n\n",
    );
    let ours = out("multi.tif");
    let demray_ms = timed(
        demray,
        &[
            "hillshade",
            &d,
            "-o",
            &ours,
            "--multidirectional",
            "--shadows",
            "none",
        ],
    );
    let theirs = out("gdal-multi.tif");
    let gdal_ms = timed(
        "gdaldem",
        &[
            "hillshade",
            "-q",
            "-multidirectional",
            "-s",
            "111120",
            &d,
            &theirs,
        ],
    );
    let (Some(demray_ms), Some(gdal_ms)) = (demray_ms, gdal_ms) else {
        md.push_str("gdaldem is not installed (apt-get install gdal-bin).\n");
        return md;
    };
    let (a, b) = (read_u8(Path::new(&ours)), read_u8(Path::new(&theirs)));
    let r = pearson(
        a.iter()
            .zip(&b)
            .filter(|(x, y)| **x != 0 && **y != 0)
            .map(|(x, y)| (*x as f64, *y as f64)),
    );
    let _ = writeln!(
        md,
        "| | time | agreement |\n|---|---|---|\n\
         | `gdaldem hillshade -multidirectional -s 111120` | {gdal_ms:.0} ms | |\n\
         | `demray hillshade --multidirectional --shadows none` | {demray_ms:.0} ms | \
         correlation {r:.4} (gdaldem's one scale flattens east-west slopes by cos 42.5; \
         on a copy in metres `tests/map.rs` finds 0.9999 or more, at most 1 apart) |"
    );
    let ramp_file = dir.join("ramp.txt");
    std::fs::write(
        &ramp_file,
        "nv 0 0 0 0\n0% 20 80 30\n400 60 140 60\n20% 160 170 90\n1500 170 120 70\n\
         70% 200 200 200\n100% 255 255 255\n",
    )
    .expect("write the ramp");
    // A copy, as gdaldem writes its statistics beside the source; an SRTM tile is placed by
    // its name.
    let source = dir.join("N42E001.hgt");
    std::fs::copy(&dem_path, &source).expect("copy the tile");
    let relief = out("relief.tif");
    let relief_ms = timed(
        "gdaldem",
        &[
            "color-relief",
            "-q",
            "-alpha",
            "-co",
            "INTERLEAVE=PIXEL",
            source.to_str().unwrap(),
            ramp_file.to_str().unwrap(),
            &relief,
        ],
    )
    .unwrap_or(f64::NAN);
    let dem = load_with(&source, &LoadOptions::default()).expect("DEM");
    let ramp = Ramp::from_file(&ramp_file).expect("ramp");
    let (lo, hi) = dem.height_range();
    let start = Instant::now();
    let colours: Vec<[u8; 4]> = dem
        .heights
        .iter()
        .zip(&dem.valid)
        .map(|(h, v)| {
            if v {
                ramp.colour(*h as f64, (lo as f64, hi as f64))
            } else {
                ramp.nodata.unwrap_or_default()
            }
        })
        .collect();
    let ours_ms = start.elapsed().as_secs_f64() * 1e3;
    let rgba = read_u8(Path::new(&relief));
    let same = colours
        .iter()
        .zip(rgba.chunks_exact(4))
        .filter(|(a, b)| a[..] == b[..])
        .count();
    let _ = writeln!(
        md,
        "| `gdaldem color-relief -alpha` (heights, percentages, nv) | {relief_ms:.0} ms | |\n\
         | demray's `Ramp::colour` on the same file, every cell | {ours_ms:.0} ms | \
         {same} of {} pixels identical ({:.3} %) |",
        colours.len(),
        100.0 * same as f64 / colours.len() as f64
    );
    md
}

fn read_u8(path: &Path) -> Vec<u8> {
    let mut decoder =
        tiff::decoder::Decoder::new(std::fs::File::open(path).expect("open")).expect("TIFF");
    match decoder.read_image().expect("decode") {
        tiff::decoder::DecodingResult::U8(v) => v,
        _ => panic!("{} is not 8-bit", path.display()),
    }
}
