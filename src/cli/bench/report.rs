//! What the bench reports: the table's rows and the sections after it, printed as a
//! Markdown table and written as JSON, CSV and a plot.

use demray::measure::converged::Converged;
use demray::measure::evaluate::{FitError, IntensityError, PictureError};
use demray::scene::DEFAULT_LOD_ERROR_PX;
use demray::support::output::save_text;
use serde::Serialize;

use super::BenchArgs;
use crate::cli::CliResult;

/// One measured configuration.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub method: &'static str,
    /// The mesh's precision: the case's, or lower where the vertex budget required.
    pub precision: f64,
    /// Light-buffer samples on its longer side: "auto" from the mesh's density, "-" unused.
    pub light_buffer: String,
    /// The level of detail's error in pixels (0: every triangle but flat ground).
    pub lod_error_px: f64,
    /// Median milliseconds per frame with the mesh and hierarchy already built.
    pub ms: f64,
    /// Share of terrain pixels decided differently from the reference at the same precision.
    pub decisions_differ: f64,
    pub intensity: IntensityError,
    /// For the precision sweep: against the reference at the highest precision.
    pub decisions_differ_vs_finest: f64,
    pub intensity_vs_finest: IntensityError,
    /// With `exact` among `--methods`: against the exact method at the DEM's own resolution.
    pub decisions_differ_vs_exact: Option<f64>,
    pub intensity_vs_exact: Option<IntensityError>,
    /// The picture against the converged one (none with `--truth-samples 0`).
    pub picture: Option<PictureError>,
    pub triangles: usize,
    pub shadow_rays: usize,
    /// The process's peak memory once this row's frames were made: the first row's is its
    /// method's alone, a later one's the most of every row so far.
    pub peak_memory_bytes: Option<u64>,
}

/// The converged picture the rows' pictures are measured against.
#[derive(Clone, Debug, Serialize)]
pub struct Truth {
    /// Samples a pixel along each side, and whether the picture moved by less than half a
    /// grey level from half as many (else they are the most allowed).
    pub per_side: u32,
    pub converged: bool,
    pub change: PictureError,
    pub ms: f64,
}

impl Truth {
    pub(super) fn of(c: &Converged) -> Truth {
        Truth {
            per_side: c.per_side,
            converged: c.converged,
            change: c.change,
            ms: c.ms,
        }
    }
}

/// The default method at a number of samples a pixel, against the converged picture.
#[derive(Clone, Debug, Serialize)]
pub struct SampleRow {
    pub method: &'static str,
    pub per_side: u32,
    /// Median milliseconds per still, and how many one-sample frames that is.
    pub ms: f64,
    pub frames: f64,
    pub picture: PictureError,
}

/// The view at rest after `samples` of its refinement (0: the change's one-sample frame),
/// `ms` of the viewer's work after the change; `shown` where the viewer shows this picture.
#[derive(Clone, Debug, Serialize)]
pub struct RestRow {
    pub samples: u32,
    pub ms: f64,
    pub shown: bool,
    pub picture: PictureError,
}

/// A method on the GPU beside the CPU: the frames' medians timed in turn, the passes' own
/// times, and the GPU's decisions and picture against the CPU's.
#[derive(Clone, Debug, Serialize)]
pub struct BackendRow {
    pub method: &'static str,
    pub gpu_ms: f64,
    pub cpu_ms: f64,
    /// The eye pass, or where rays meet the samples the rays from the eye and the G-buffer.
    pub gpu_eye_ms: f64,
    pub cpu_eye_ms: f64,
    pub gpu_light_pass_ms: f64,
    pub cpu_light_pass_ms: f64,
    /// The shadow decisions, with the exact method's rays where the GPU traced them.
    pub gpu_shadows_ms: f64,
    pub cpu_shadows_ms: f64,
    pub decisions_differ: f64,
    pub picture: PictureError,
    /// The adapter's own milliseconds in the passes it drew (timestamp queries), where it
    /// has them.
    pub gpu_own_ms: Vec<(demray::stage::Stage, f64)>,
}

/// What a frame costs when only part of the scene changed: medians, the default method.
#[derive(Clone, Debug, Serialize)]
pub struct Moves {
    pub material_change_ms: f64,
    pub light_change_ms: f64,
    pub eye_change_ms: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Savings {
    pub full_frame_ms: f64,
    /// The default method's and the exact reference's frames timed in turn, so that both
    /// meet the same load on a shared machine: medians, and how many times faster.
    pub alternating_default_ms: f64,
    pub alternating_reference_ms: f64,
    pub default_speed_up: f64,
    pub shading_with_specular_ms: f64,
    pub shading_without_specular_ms: f64,
    pub high_sun_frame_ms: f64,
    pub high_sun_shadows_skipped: bool,
    pub eye_pass_triangles_drawn: usize,
    pub triangles: usize,
    /// Cells of the mesh in flat blocks, and the eye pass's median time with the default level
    /// of detail, with flat blocks alone drawn coarser, and drawing every triangle.
    pub flat_cells: usize,
    pub eye_pass_lod_ms: f64,
    pub eye_pass_flat_only_ms: f64,
    pub eye_pass_every_triangle_ms: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub dem: String,
    pub dem_size: [usize; 2],
    /// With `--upsample`: milliseconds to make the DEM (the load of a file is not timed).
    pub made_ms: Option<f64>,
    /// The process's peak resident memory so far, where the system tells (Linux).
    pub peak_memory_bytes: Option<u64>,
    pub machine: String,
    /// What drew the z-buffers: the CPU, or the GPU's adapter.
    pub backend: String,
    /// When the bench ran (UTC, RFC 3339) and the command that ran it, so that a results
    /// file says how to make it again.
    pub date: String,
    pub command: String,
    pub width: u32,
    pub height: u32,
    pub truth: Option<Truth>,
    pub rows: Vec<Row>,
    pub samples: Vec<SampleRow>,
    /// The view at rest, refined sample by sample as the viewer does (with a truth).
    pub at_rest: Vec<RestRow>,
    /// With the GPU back end: each method on the GPU beside the CPU.
    pub backends: Vec<BackendRow>,
    pub moves: Moves,
    /// The sections after the table: absent when only some methods were asked for.
    pub savings: Option<Savings>,
    pub light_focus: Vec<FocusSaving>,
    pub soft_shadows: Vec<SoftShadows>,
    pub surface_fit: Option<FitError>,
}

/// The default method against the exact reference with a sun of finite size (every other
/// row has a point sun, so that it compares decisions alone).
#[derive(Clone, Debug, Serialize)]
pub struct SoftShadows {
    pub sun_radius_deg: f64,
    pub default_ms: f64,
    pub reference_ms: f64,
    /// Rays per exact decision: the samples of the disc.
    pub rays_per_pixel: usize,
    pub default_rays: usize,
    /// The share of the sun in view: mean and largest difference over the terrain pixels.
    pub share_mean_error: f64,
    pub share_max_error: f64,
    /// Shaded intensity against the reference's, and the share of terrain pixels decided
    /// differently (at least half the disc in view or not).
    pub intensity: IntensityError,
    pub decisions_differ: f64,
    /// The default method's frame against the same method's with a point sun, timed in turn.
    pub point_sun_ms: f64,
}

/// One method on one scene with the light pass drawing every light view whole, and drawing
/// only what the seen points need (as it does).
#[derive(Clone, Debug, Serialize)]
pub struct FocusSaving {
    pub scene: &'static str,
    pub method: &'static str,
    pub whole: FocusCase,
    pub focused: FocusCase,
    /// Share of terrain pixels the two decide differently.
    pub decisions_differ_between: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct FocusCase {
    /// Median of full frames, and the light pass's part of the last one.
    pub frame_ms: f64,
    pub light_pass_ms: f64,
    pub light_samples: usize,
    /// Against the exact reference on the same scene.
    pub decisions_differ: f64,
}

/// A precision as the tables print it: to a thousandth (a lowered one has many digits).
pub(super) fn rounded(precision: f64) -> f64 {
    (precision * 1000.0).round() / 1000.0
}

/// Prints the table, then writes what `args` asks for: the JSON, the CSV and the plot.
pub(super) fn write(report: &Report, args: &BenchArgs) -> CliResult {
    print_table(report);
    if let Some(path) = &args.json {
        save_text(&serde_json::to_string_pretty(report)?, path)?;
    }
    if let Some(path) = &args.csv {
        save_text(&to_csv(report), path)?;
    }
    if let Some(path) = &args.plot {
        super::plot::time_against_error(report, path)?;
    }
    Ok(())
}

fn print_table(report: &Report) {
    println!(
        "# {} at {} x {} on {}, back end {}",
        report.dem, report.width, report.height, report.machine, report.backend
    );
    println!("`{}`, {}", report.command, report.date);
    if let Some(ms) = report.made_ms {
        println!("made in {ms:.0} ms");
    }
    if let Some(bytes) = report.peak_memory_bytes {
        println!("peak memory {:.2} GB", bytes as f64 / 1e9);
    }
    if let Some(t) = &report.truth {
        println!(
            "the truth: the exact method at {n} x {n} samples a pixel ({:.1} s), {} {:.2} grey levels RMSE from {h} x {h}",
            t.ms / 1e3,
            if t.converged {
                "converged:"
            } else {
                "the most allowed, still"
            },
            t.change.rmse,
            n = t.per_side,
            h = t.per_side / 2
        );
    }
    println!(
        "| method | precision | light buffer | LOD error | ms/frame | vs truth: RMSE | p99 | SSIM | decisions differ | RMSE | max | vs finest: differ | vs exact: differ, RMSE | shadow rays |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &report.rows {
        let vs_exact = match (r.decisions_differ_vs_exact, &r.intensity_vs_exact) {
            (Some(differ), Some(intensity)) => {
                format!("{:.3} %, {:.2}", differ * 100.0, intensity.rmse)
            }
            _ => "-".to_string(),
        };
        println!(
            "| {} | {} | {} | {} px | {:.1} | {} | {:.3} % | {:.2} | {:.0} | {:.3} % | {vs_exact} | {} |",
            r.method,
            rounded(r.precision),
            r.light_buffer,
            r.lod_error_px,
            r.ms,
            r.picture.as_ref().map_or("- | - | -".into(), picture_cells),
            r.decisions_differ * 100.0,
            r.intensity.rmse,
            r.intensity.max,
            r.decisions_differ_vs_finest * 100.0,
            r.shadow_rays
        );
    }
    if !report.samples.is_empty() {
        println!(
            "\n| method | samples a pixel | ms/still | frames | vs truth: RMSE | p99 | SSIM |"
        );
        println!("|---|---|---|---|---|---|---|");
        for row in &report.samples {
            println!(
                "| {} | {n} x {n} | {:.1} | {:.2} | {} |",
                row.method,
                row.ms,
                row.frames,
                picture_cells(&row.picture),
                n = row.per_side
            );
        }
    }
    if !report.at_rest.is_empty() {
        println!(
            "\n| the view at rest | ms since the change | shown by the viewer | vs truth: RMSE | p99 | SSIM |"
        );
        println!("|---|---|---|---|---|---|");
        for row in &report.at_rest {
            let made = match row.samples {
                0 => "the change's frame".to_string(),
                k => format!("sample {k}"),
            };
            println!(
                "| {made} | {:.0} | {} | {} |",
                row.ms,
                if row.shown { "yes" } else { "no" },
                picture_cells(&row.picture)
            );
        }
    }
    if !report.backends.is_empty() {
        println!(
            "\n| method | GPU ms/frame | CPU ms/frame | eye pass or rays GPU / CPU ms | light pass GPU / CPU ms | shadows GPU / CPU ms | on the GPU's clock | GPU vs CPU: decisions differ | RMSE | p99 | SSIM |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|");
        for row in &report.backends {
            println!(
                "| {} | {:.1} | {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {:.1} / {:.1} | {} | {:.3} % | {} |",
                row.method,
                row.gpu_ms,
                row.cpu_ms,
                row.gpu_eye_ms,
                row.cpu_eye_ms,
                row.gpu_light_pass_ms,
                row.cpu_light_pass_ms,
                row.gpu_shadows_ms,
                row.cpu_shadows_ms,
                gpu_clock(&row.gpu_own_ms),
                row.decisions_differ * 100.0,
                picture_cells(&row.picture),
            );
        }
    }
    let m = &report.moves;
    println!(
        "\ndefault method, one change: material {:.1} ms, light {:.1} ms, eye {:.1} ms",
        m.material_change_ms, m.light_change_ms, m.eye_change_ms
    );
    let Some(s) = &report.savings else {
        return; // only the methods asked for were measured
    };
    println!();
    println!(
        "| sun radius | default ms | point sun ms | reference ms (rays per pixel) | share of the sun: mean / max error | RMSE | max | decisions differ |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for soft in &report.soft_shadows {
        println!(
            "| {} deg | {:.1} | {:.1} | {:.1} ({}) | {:.4} / {:.2} | {:.2} | {:.0} | {:.3} % |",
            soft.sun_radius_deg,
            soft.default_ms,
            soft.point_sun_ms,
            soft.reference_ms,
            soft.rays_per_pixel,
            soft.share_mean_error,
            soft.share_max_error,
            soft.intensity.rmse,
            soft.intensity.max,
            soft.decisions_differ * 100.0
        );
    }
    println!();
    println!("| change | ms | share of a full frame |");
    println!("|---|---|---|");
    for (what, ms) in [
        ("full frame (default method)", s.full_frame_ms),
        ("material only", m.material_change_ms),
        ("light only", m.light_change_ms),
        ("eye only", m.eye_change_ms),
        ("sun at 89 degrees (shadows skipped)", s.high_sun_frame_ms),
    ] {
        println!("| {what} | {ms:.1} | {:.2} |", ms / s.full_frame_ms);
    }
    println!(
        "\nshading: {:.1} ms with specular, {:.1} ms without; triangles drawn by the eye pass: {} of {}",
        s.shading_with_specular_ms,
        s.shading_without_specular_ms,
        s.eye_pass_triangles_drawn,
        s.triangles
    );
    println!(
        "level of detail: eye pass {:.1} ms at {DEFAULT_LOD_ERROR_PX} px, {:.1} ms with only the flat blocks ({} of {} cells) drawn coarser, {:.1} ms with every triangle",
        s.eye_pass_lod_ms,
        s.eye_pass_flat_only_ms,
        s.flat_cells,
        s.triangles / 2,
        s.eye_pass_every_triangle_ms
    );
    println!(
        "default against the exact reference, frames in turn: {:.1} ms and {:.1} ms, {:.2} times faster",
        s.alternating_default_ms, s.alternating_reference_ms, s.default_speed_up
    );
    println!(
        "\n| light pass on | method | whole: ms, samples, differ | focused: ms, samples, differ | frame whole / focused | decided differently between |"
    );
    println!("|---|---|---|---|---|---|");
    for f in &report.light_focus {
        println!(
            "| {} | {} | {:.1}, {}, {:.3} % | {:.1}, {}, {:.3} % | {:.1} / {:.1} ms | {:.4} % |",
            f.scene,
            f.method,
            f.whole.light_pass_ms,
            f.whole.light_samples,
            f.whole.decisions_differ * 100.0,
            f.focused.light_pass_ms,
            f.focused.light_samples,
            f.focused.decisions_differ * 100.0,
            f.whole.frame_ms,
            f.focused.frame_ms,
            f.decisions_differ_between * 100.0
        );
    }
    if let Some(f) = &report.surface_fit {
        println!(
            "surface fit, every {}th sample, {} held out: B-spline RMSE {:.2} m, bilinear {:.2} m",
            f.factor, f.held_out, f.bspline_rmse_m, f.bilinear_rmse_m
        );
    }
}

/// A picture's error as the tables print it: RMSE, 99th percentile and SSIM, a cell each.
/// The GPU's own times, "eye_pass 12.3 ms, light_pass 4.5 ms", or "-" without them.
fn gpu_clock(times: &[(demray::stage::Stage, f64)]) -> String {
    if times.is_empty() {
        return "-".into();
    }
    let each: Vec<String> = times
        .iter()
        .map(|(stage, ms)| format!("{} {ms:.1} ms", stage.name()))
        .collect();
    each.join(", ")
}

fn picture_cells(p: &PictureError) -> String {
    format!("{:.2} | {:.0} | {:.3}", p.rmse, p.p99, p.ssim)
}

fn to_csv(report: &Report) -> String {
    let mut out = String::from(
        "method,precision,light_buffer,lod_error_px,ms,picture_rmse,picture_p99,picture_ssim,decisions_differ,rmse,max,decisions_differ_vs_finest,rmse_vs_finest,triangles,shadow_rays\n",
    );
    for r in &report.rows {
        let picture = r.picture.map_or(",,".into(), |p| {
            format!("{:.4},{:.1},{:.4}", p.rmse, p.p99, p.ssim)
        });
        out += &format!(
            "{},{},{},{},{:.3},{picture},{:.6},{:.4},{:.1},{:.6},{:.4},{},{}\n",
            r.method,
            r.precision,
            r.light_buffer,
            r.lod_error_px,
            r.ms,
            r.decisions_differ,
            r.intensity.rmse,
            r.intensity.max,
            r.decisions_differ_vs_finest,
            r.intensity_vs_finest.rmse,
            r.triangles,
            r.shadow_rays
        );
    }
    out
}
