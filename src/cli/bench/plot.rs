//! The benchmark's plot: run time against error on log axes, one colour per method.

use std::path::Path;

use plotters::coord::combinators::WithKeyPoints;
use plotters::prelude::*;

use demray::pipeline::shadow::ShadowMethod;

use super::report::Report;
use crate::cli::CliResult;

/// Errors of exactly zero cannot sit on a log axis: they are drawn on this floor.
const ERROR_FLOOR: f64 = 1e-3;

/// The default method's stills of 2 x 2 and 4 x 4 samples a pixel.
const SAMPLES_SERIES: &str = "default, 2 x 2 and 4 x 4 samples";

pub fn time_against_error(report: &Report, path: &Path) -> CliResult {
    plotters::style::register_font(
        "sans-serif",
        FontStyle::Normal,
        include_bytes!("../../../assets/fonts/DejaVuSans.ttf"),
    )
    .map_err(|_| "the bundled plot font could not be read")?;
    let (w, h) = (1000u32, 640u32);
    let mut buffer = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buffer, (w, h)).into_drawing_area();
        root.fill(&WHITE)?;
        // The picture's error against the converged one where the bench made it, else the
        // share of decisions that differ from the exact reference.
        let against_truth = report.truth.is_some();
        let error_of = |r: &super::report::Row| match r.picture {
            Some(p) => p.rmse,
            None => r.decisions_differ_vs_finest * 100.0,
        };
        let mut points: Vec<(&str, f64, f64)> = report
            .rows
            .iter()
            .map(|r| (r.method, r.ms.max(1e-3), error_of(r).max(ERROR_FLOOR)))
            .collect();
        points.extend(report.samples.iter().filter(|s| s.per_side > 1).map(|s| {
            (
                SAMPLES_SERIES,
                s.ms.max(1e-3),
                s.picture.rmse.max(ERROR_FLOOR),
            )
        }));
        let (x0, x1) = points.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
            (lo.min(p.1), hi.max(p.1))
        });
        let y1 = points.iter().fold(ERROR_FLOOR * 10.0, |hi, p| hi.max(p.2));
        let y0 = points.iter().fold(y1, |lo, p| lo.min(p.2));
        let name = Path::new(&report.dem)
            .file_name()
            .map_or(report.dem.clone(), |n| n.to_string_lossy().into_owned());
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{name}, {} x {}: time against error",
                    report.width, report.height
                ),
                ("sans-serif", 22),
            )
            .margin(20)
            .x_label_area_size(50)
            .y_label_area_size(80)
            .build_cartesian_2d(log_axis(x0 / 1.5, x1 * 1.5), log_axis(y0 / 1.5, y1 * 2.0))?;
        chart
            .configure_mesh()
            .x_desc("milliseconds per frame (median)")
            .y_desc(if against_truth {
                "grey levels RMSE from the converged picture"
            } else {
                "terrain pixels lit/shadowed differently from the exact reference (%)"
            })
            .label_style(("sans-serif", 14))
            .x_label_formatter(&|ms| tick_label(*ms))
            .y_label_formatter(&|error| tick_label(*error))
            .draw()?;
        let methods = ShadowMethod::ALL.map(|m| m.name());
        let methods = methods.iter().copied().chain([SAMPLES_SERIES]);
        let colours = [
            RGBColor(230, 140, 0),
            RED,
            BLUE,
            RGBColor(0, 150, 0),
            BLACK,
            MAGENTA,
            RGBColor(0, 160, 170),
            RGBColor(120, 70, 20),
        ];
        for (method, colour) in methods.zip(colours) {
            let series: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.0 == method)
                .map(|p| (p.1, p.2))
                .collect();
            if series.is_empty() {
                continue;
            }
            chart
                .draw_series(
                    series
                        .iter()
                        .map(|(x, y)| Circle::new((*x, *y), 6, colour.filled())),
                )?
                .label(method)
                .legend(move |(x, y)| Circle::new((x, y), 6, colour.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .label_font(("sans-serif", 15))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()?;
        root.present()?;
    }
    let image = image::RgbImage::from_raw(w, h, buffer).ok_or("plot buffer size")?;
    demray::support::output::write_atomically(path, |out| {
        image
            .write_to(out, image::ImageFormat::Png)
            .map_err(|e| e.to_string())
    })?;
    Ok(())
}

/// A log axis over lo..hi labelled at 1, 2 and 5 times each power of ten, with a light line
/// at every other multiple: plotters' own log axis labels only the powers of ten, which left
/// a bench whose frames all take 100 to 999 ms with no label under them.
fn log_axis(lo: f64, hi: f64) -> WithKeyPoints<LogCoord<f64>> {
    let within = |multiples: &[f64]| -> Vec<f64> {
        let mut decade = 10f64.powf(lo.log10().floor());
        let mut points = Vec::new();
        // A decade of 0 (lo 0) or infinity would never pass hi, or never reach it.
        while decade.is_normal() && decade <= hi {
            points.extend(
                multiples
                    .iter()
                    .map(|m| m * decade)
                    .filter(|v| (lo..=hi).contains(v)),
            );
            decade *= 10.0;
        }
        points
    };
    (lo..hi)
        .log_scale()
        .with_key_points(within(&[1.0, 2.0, 5.0]))
        .with_light_points(within(&[3.0, 4.0, 6.0, 7.0, 8.0, 9.0]))
}

/// A tick's value without trailing zeros: 0.5, 2, 300.
fn tick_label(value: f64) -> String {
    let text = format!("{value:.3}");
    text.trim_end_matches('0').trim_end_matches('.').to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_log_axis_is_labelled_at_one_two_and_five() {
        let axis = log_axis(150.0, 4200.0);
        assert_eq!(axis.bold_points(), [200.0, 500.0, 1000.0, 2000.0]);
        assert!(log_axis(0.0, 10.0).bold_points().is_empty());
        assert_eq!(tick_label(0.5), "0.5");
        assert_eq!(tick_label(2000.0), "2000");
    }
}
