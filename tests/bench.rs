//! `demray bench --methods`: only the methods asked for are timed, each against the exact
//! reference, so that the bench finishes on DEMs too large for the whole sweep.
#![cfg(feature = "cli")]

use std::path::{Path, PathBuf};
use std::process::Output;

/// A fresh folder for one test's files, removed when the test ends, passed or failed.
fn folder(test: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("demray-bench-{test}-"))
        .tempdir()
        .unwrap()
}

/// `demray bench DEM` at 160 x 90, one frame a case, with `args`, writing its JSON to `json`.
fn bench(dem: &Path, args: &[&str], json: &Path) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_demray"))
        .args([
            "bench",
            dem.to_str().unwrap(),
            "--size",
            "160x90",
            "--repeat",
            "1",
        ])
        .args(args)
        .arg("--json")
        .arg(json)
        .output()
        .unwrap()
}

/// The JSON report of a run that must have succeeded.
fn json_report(out: &Output, json: &Path) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap()
}

#[test]
fn the_bench_times_only_the_methods_asked_for() {
    let dir = folder("test");
    let json = dir.path().join("bench.json");
    let dem = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/pyrenees_crop.png");
    let run = |methods: &str| bench(&dem, &["--methods", methods], &json);
    let report = |methods: &str| json_report(&run(methods), &json);
    let report_of_two = report("default,none");
    let rows = report_of_two["rows"].as_array().unwrap();
    let methods: Vec<&str> = rows.iter().map(|r| r["method"].as_str().unwrap()).collect();
    // The reference was rendered for the errors but, not asked for, is not timed.
    assert_eq!(methods, ["horizon", "none"]);
    for row in rows {
        assert_eq!(row["precision"], 1.0);
        assert!(row["ms"].as_f64().unwrap() > 0.0);
        let differ = row["decisions_differ"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&differ), "{differ}");
    }
    // No cast shadows decide some shaded pixels differently from the reference; the default
    // nearly none.
    assert!(
        rows[1]["decisions_differ"].as_f64().unwrap()
            > rows[0]["decisions_differ"].as_f64().unwrap()
    );
    assert!(report_of_two["savings"].is_null());
    assert!(report_of_two["soft_shadows"].as_array().unwrap().is_empty());

    let report_of_one = report("reference");
    let rows = report_of_one["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 1);
    assert_eq!(rows[0]["method"], "reference");
    assert_eq!(rows[0]["decisions_differ"], 0.0);

    let out = run("default,sideways");
    assert!(!out.status.success());
    let message = String::from_utf8_lossy(&out.stderr);
    assert!(
        message.contains("\"sideways\" is not default or one of horizon"),
        "{message}"
    );
}

#[test]
fn the_bench_upsamples_with_fine_detail_and_reports_the_making_and_the_memory() {
    let dir = folder("up");
    let json = dir.path().join("bench.json");
    let dem = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/pyrenees_crop.png");
    let upsampled = |side: usize| {
        let out = bench(
            &dem,
            &["--methods", "default", "--upsample", &side.to_string()],
            &json,
        );
        let report = json_report(&out, &json);
        let made = format!("with fine detail at {side} x {side}");
        assert!(String::from_utf8_lossy(&out.stdout).contains(&made));
        report
    };
    let small = upsampled(399);
    // 200 samples, 199 cells, become 398 cells: 399 samples a side.
    assert_eq!(small["dem_size"], serde_json::json!([399, 399]));
    assert!(small["made_ms"].as_f64().unwrap() > 0.0);
    if cfg!(target_os = "linux") {
        // The peak is the whole process's (its code, its threads, the 160 x 90 frame's
        // buffers, the same at any DEM size), so only what a larger DEM adds to it measures
        // the DEM's share: 1197 samples a side (three times 399) against 399.
        let large = upsampled(1197);
        assert_eq!(large["dem_size"], serde_json::json!([1197, 1197]));
        // The default method is measured at one mesh vertex a sample, as the lower bound
        // below takes.
        assert_eq!(large["rows"][0]["precision"], 1.0);
        let peak = |r: &serde_json::Value| r["peak_memory_bytes"].as_u64().unwrap() as f64;
        let added = peak(&large) - peak(&small);
        let heights = ((1197 * 1197 - 399 * 399) * 4) as f64;
        // At least the heights (f32) and the mesh's positions (three f32 a vertex), which
        // the renderer holds together while it renders: 4 heights' bytes a sample.
        // At most 50: the renderer's own account of what grows with the DEM is about 134
        // bytes a sample, 33.5 heights' worth: the heights 4, their validity 1, the
        // surface's net in f32 4 (half precision only from 8192^2), the maximum mipmap's
        // maxima and minima 1.4 (a third and a 48th of the heights), the mesh's 52 a vertex
        // across the stages it feeds (`MESH_BYTES_PER_VERTEX` in src/render), and the
        // normals' pyramid 48 a cell (`TABLE_CELL_BYTES`); 50 leaves half as much
        // again for the allocator and what making the DEM holds for a moment.
        assert!(
            (4.0 * heights..=50.0 * heights).contains(&added),
            "1197^2 samples against 399^2 add {added} bytes to the peak, {:.1} times the \
             {heights} bytes of the heights they add",
            added / heights
        );
    }
}
