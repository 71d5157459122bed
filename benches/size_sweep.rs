//! A 3-D frame's cost as the DEM grows: the bundled tile resampled through its surface to
//! 1201^2 (itself), 2402^2, 4804^2, 9608^2 and 20000^2, with fractal detail finer than its own
//! cells (`demray bench --upsample N`, made in memory, deterministically, nothing written),
//! each size a process of its own so that its peak memory is its own. The default view and
//! method at 1280 x 720, the median of three frames with the mesh built, and of frames after
//! a change of the sun, the eye or the material alone; against the exact method at the DEM's
//! own resolution (`--methods default,exact`), timed too.
//!
//! `cargo bench --bench size_sweep` writes `benches/results/size_sweep.md` and a log-log plot
//! of frame time and peak memory against cells, `benches/results/size_sweep.png`.

mod provenance;

use std::path::Path;
use std::process::Command;

use plotters::prelude::*;

const BUNDLED: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");
const SIDES: [usize; 5] = [1201, 2402, 4804, 9608, 20000];

/// One size's figures, from `demray bench --json`.
struct Measured {
    side: usize,
    made_s: f64,
    frame_ms: f64,
    light_ms: f64,
    eye_ms: f64,
    material_ms: f64,
    precision: f64,
    /// Against the exact method: the share of terrain pixels decided differently (%) and
    /// the intensity's RMSE; and the exact method's own frame.
    decisions_differ: f64,
    rmse: f64,
    /// The default's picture against the converged one (the exact method at up to 8 x 8
    /// samples a pixel), in grey levels.
    truth_rmse: f64,
    exact_ms: f64,
    /// The process's peak once the default's frames were made, and at the end (with the
    /// exact method's frames beside them).
    default_peak_gb: f64,
    peak_gb: f64,
}

fn main() {
    let results = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/results");
    let json = std::env::temp_dir().join(format!("demray-size-sweep-{}.json", std::process::id()));
    let mut measured = Vec::new();
    for side in SIDES {
        let size = side.to_string();
        let args = [
            "bench",
            BUNDLED,
            "--upsample",
            &size,
            "--methods",
            "default,exact",
            "--repeat",
            "3",
            "--truth-samples",
            "8",
            "--json",
        ];
        let status = Command::new(env!("CARGO_BIN_EXE_demray"))
            .args(args)
            .arg(&json)
            .status();
        if !status.is_ok_and(|s| s.success()) {
            eprintln!("demray bench failed at {side}^2: the sweep stops there");
            break;
        }
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).expect("the bench's JSON"))
                .expect("the bench's JSON parses");
        let (row, exact) = (&report["rows"][0], &report["rows"][1]);
        let number = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
        let moves = &report["moves"];
        measured.push(Measured {
            side,
            made_s: number(&report["made_ms"]) / 1e3,
            frame_ms: number(&row["ms"]),
            light_ms: number(&moves["light_change_ms"]),
            eye_ms: number(&moves["eye_change_ms"]),
            material_ms: number(&moves["material_change_ms"]),
            precision: number(&row["precision"]),
            decisions_differ: number(&row["decisions_differ_vs_exact"]) * 100.0,
            rmse: number(&row["intensity_vs_exact"]["rmse"]),
            truth_rmse: number(&row["picture"]["rmse"]),
            exact_ms: number(&exact["ms"]),
            default_peak_gb: number(&row["peak_memory_bytes"]) / 1e9,
            peak_gb: number(&report["peak_memory_bytes"]) / 1e9,
        });
    }
    let _ = std::fs::remove_file(&json);
    let mut table = String::from(
        "| DEM | made | mesh precision | frame | light move | eye move | material | vs exact: decisions differ | vs exact: intensity RMSE | vs the truth: RMSE | exact frame | peak memory, default | default's peak / heights | peak memory, with exact |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for m in &measured {
        let heights_gb = (m.side * m.side * 4) as f64 / 1e9;
        table.push_str(&format!(
            "| {0}^2 | {1:.1} s | {2:.2} | {3:.0} ms | {4:.0} ms | {5:.0} ms | {6:.0} ms | {7:.3} % | {8:.2} | {13:.2} | {9:.0} ms | {10:.2} GB | {11:.2} | {12:.2} GB |\n",
            m.side,
            m.made_s,
            m.precision,
            m.frame_ms,
            m.light_ms,
            m.eye_ms,
            m.material_ms,
            m.decisions_differ,
            m.rmse,
            m.exact_ms,
            m.default_peak_gb,
            m.default_peak_gb / heights_gb,
            m.peak_gb,
            m.truth_rmse,
        ));
    }
    print!("{table}");
    std::fs::write(
        results.join("size_sweep.md"),
        format!(
            "# A frame's cost against the DEM's size\n\n{}\n\n`cargo bench --bench size_sweep`: the bundled tile resampled through its surface with fractal detail finer than its cells (`demray bench --upsample N --methods default,exact --repeat 3 --truth-samples 8`), the default method's median frame at 1280 x 720 with the mesh built and its frames after one change, against the exact method at the DEM's own resolution (every sample, by rays through the maximum mipmap) and its picture against the converged one, and the process's peak memory once the default's frames were made and at the end, with the exact method's frames beside them (made in memory, the 1201^2 tile itself first). Where the DEM has more samples than the mesh's vertex budget, the default's rays from the eye and its rays where the sweep is unsure meet the samples themselves.\n\n{table}\n![Frame time and peak memory against cells, log-log](size_sweep.png)\n",
            provenance::line()
        ),
    )
    .expect("the results file");
    plot(&measured, &results.join("size_sweep.png"));
}

/// What a line of the plot shows of each size.
type Figure = fn(&Measured) -> f64;

/// Frame time (ms) and peak memory (MB) against cells, both on log axes, in one chart.
fn plot(measured: &[Measured], path: &Path) {
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        include_bytes!("../assets/fonts/DejaVuSans.ttf"),
    )
    .map_err(|_| "font")
    .expect("the bundled plot font");
    let (w, h) = (900u32, 560u32);
    let mut buffer = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE).expect("a white plot");
        let cells = |m: &Measured| (m.side * m.side) as f64;
        let series: [(&str, RGBColor, Figure); 4] = [
            ("frame (ms)", BLUE, |m| m.frame_ms),
            ("light move (ms)", GREEN, |m| m.light_ms),
            ("exact frame (ms)", MAGENTA, |m| m.exact_ms),
            ("peak memory, default (MB)", RED, |m| {
                m.default_peak_gb * 1e3
            }),
        ];
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "demray: a frame at 1280 x 720 against the DEM's cells",
                ("sans-serif", 22),
            )
            .margin(16)
            .x_label_area_size(48)
            .y_label_area_size(64)
            .build_cartesian_2d((1e6..1e9).log_scale(), (10.0..2e4).log_scale())
            .expect("the chart");
        chart
            .configure_mesh()
            .x_desc("cells")
            .y_desc("ms, MB")
            .x_label_formatter(&|x| format!("{x:.0e}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .label_style(("sans-serif", 15))
            .draw()
            .expect("the axes");
        for (name, colour, value) in series {
            let points: Vec<(f64, f64)> = measured.iter().map(|m| (cells(m), value(m))).collect();
            chart
                .draw_series(std::iter::once(PathElement::new(
                    points.clone(),
                    colour.stroke_width(2),
                )))
                .expect("a line")
                .label(name)
                .legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
                });
            chart
                .draw_series(points.iter().map(|p| Circle::new(*p, 4, colour.filled())))
                .expect("the points");
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .border_style(BLACK)
            .background_style(WHITE)
            .label_font(("sans-serif", 15))
            .draw()
            .expect("the legend");
        root.present().expect("the plot drawn");
    }
    image::RgbImage::from_raw(w, h, buffer)
        .expect("the plot's pixels")
        .save(path)
        .expect("the plot written");
}
