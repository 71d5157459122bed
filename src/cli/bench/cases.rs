//! The cases the bench measures: the exact reference at each precision, then each method's
//! configurations, each compared with the references for a row of the table.

use std::path::Path;
use std::sync::Arc;

use demray::measure::converged::{Converged, converged};
use demray::measure::evaluate::{decision_error, intensity_error};
use demray::pipeline::eye_pass::GBuffer;
use demray::pipeline::shadow::{ShadowMask, ShadowMethod};
use demray::render::{Frame, Renderer};
use demray::scene::{DEFAULT_LOD_ERROR_PX, Scene};

use super::report::{Row, rounded};
use super::{peak_memory_bytes, time_frames};
use crate::cli::CliResult;
use crate::cli::progress::Progress;

pub(super) struct Case {
    method: ShadowMethod,
    precision: f64,
    light_resolution: u32,
    lod_error_px: f64,
}

pub(super) struct Measured {
    case: Case,
    ms: f64,
    /// The process's peak memory once this case's frames were made.
    peak_memory_bytes: Option<u64>,
    frame: Frame,
    gbuffer: Arc<GBuffer>,
    mask: Arc<ShadowMask>,
}

impl Measured {
    /// `case`'s frame, with the G-buffer and mask the render left and the peak memory so far.
    fn of(r: &Renderer, case: Case, ms: f64, frame: Frame) -> Measured {
        let (gbuffer, mask) = r.last_mask().expect("a render leaves its mask");
        Measured {
            case,
            ms,
            peak_memory_bytes: peak_memory_bytes(),
            frame,
            gbuffer,
            mask,
        }
    }
}

/// The exact reference at each of `precisions`: timed where `timed`, else rendered once for
/// the others' errors. The references are about a tenth of the measuring.
pub(super) fn references(
    r: &mut Renderer,
    base: &Scene,
    precisions: &[f64],
    timed: bool,
    repeat: usize,
    bar: &Progress,
) -> Result<Vec<Measured>, demray::RenderError> {
    let mut references = Vec::new();
    for (k, &precision) in precisions.iter().enumerate() {
        bar.set(0.1 * k as f32 / precisions.len() as f32, "the reference");
        let scene = Scene {
            shadows: ShadowMethod::Reference,
            precision,
            ..base.clone()
        };
        let (ms, frame) = if timed {
            time_frames(r, &scene, repeat)?
        } else {
            let frame = r.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
            (f64::NAN, frame)
        };
        let case = Case {
            method: ShadowMethod::Reference,
            precision,
            light_resolution: 0,
            lod_error_px: DEFAULT_LOD_ERROR_PX,
        };
        references.push(Measured::of(r, case, ms, frame));
    }
    Ok(references)
}

/// The converged picture of `base` (the exact method, up to `most` x `most` samples a
/// pixel) that every picture's error is taken against.
pub(super) fn truth(
    r: &mut Renderer,
    base: &Scene,
    most: u32,
    bar: &Progress,
) -> Result<Converged, demray::RenderError> {
    let truth = converged(r, base, most, &demray::Cancel::never(), &mut |k, n| {
        bar.set(1.0, &format!("the truth, sample {} of {n}", k + 1));
    })?;
    eprintln!(
        "  the truth: the exact method at {n} x {n} samples a pixel, {:.1} s, moving {:.2} grey levels from {h} x {h}",
        truth.ms / 1e3,
        truth.change.rmse,
        n = truth.per_side,
        h = truth.per_side / 2
    );
    Ok(truth)
}

/// The cases after the references: the methods in `chosen` at precision 1 and their default
/// settings, or every case of the full bench.
pub(super) fn cases(chosen: Option<&[ShadowMethod]>, precisions: &[f64]) -> Vec<Case> {
    match chosen {
        Some(methods) => methods
            .iter()
            .filter(|m| **m != ShadowMethod::Reference)
            .map(|&method| Case {
                method,
                precision: 1.0,
                light_resolution: 0,
                lod_error_px: DEFAULT_LOD_ERROR_PX,
            })
            .collect(),
        None => every_case(precisions),
    }
}

/// Times each of `cases`, the rest of the progress after the references.
pub(super) fn measure(
    r: &mut Renderer,
    base: &Scene,
    cases: Vec<Case>,
    repeat: usize,
    bar: &Progress,
) -> Result<Vec<Measured>, demray::RenderError> {
    let mut measured = Vec::new();
    let count = cases.len();
    for (k, case) in cases.into_iter().enumerate() {
        let done = 0.1 + 0.9 * k as f32 / count as f32;
        bar.set(done, case.method.name());
        let scene = Scene {
            shadows: case.method,
            precision: case.precision,
            light_resolution: case.light_resolution,
            lod_error_px: case.lod_error_px,
            ..base.clone()
        };
        let (ms, frame) = time_frames(r, &scene, repeat)?;
        measured.push(Measured::of(r, case, ms, frame));
    }
    Ok(measured)
}

/// Every case of the full bench: both ray-assisted methods at each precision, the paper's
/// flags and shadow maps at several light-buffer sizes, the level of detail's error, and no
/// shadows.
fn every_case(precisions: &[f64]) -> Vec<Case> {
    let mut cases = Vec::new();
    for method in [ShadowMethod::Horizon, ShadowMethod::Hybrid] {
        for &precision in precisions {
            cases.push(Case {
                method,
                precision,
                light_resolution: 0,
                lod_error_px: DEFAULT_LOD_ERROR_PX,
            });
        }
    }
    for light_resolution in [0, 1024, 2048, 4096, 8192] {
        cases.push(Case {
            method: ShadowMethod::Indirect,
            precision: 1.0,
            light_resolution,
            lod_error_px: DEFAULT_LOD_ERROR_PX,
        });
    }
    for light_resolution in [1024, 2048, 4096] {
        cases.push(Case {
            method: ShadowMethod::ShadowMap,
            precision: 1.0,
            light_resolution,
            lod_error_px: DEFAULT_LOD_ERROR_PX,
        });
    }
    for light_resolution in [512, 1024, 2048, 4096] {
        cases.push(Case {
            method: ShadowMethod::Hybrid,
            precision: 1.0,
            light_resolution,
            lod_error_px: DEFAULT_LOD_ERROR_PX,
        });
    }
    // Level of detail: the default method with more and less error allowed than the default.
    for lod_error_px in [0.0, 0.25, 1.0, 2.0] {
        cases.push(Case {
            method: ShadowMethod::Horizon,
            precision: 1.0,
            light_resolution: 0,
            lod_error_px,
        });
    }
    cases.push(Case {
        method: ShadowMethod::None,
        precision: 1.0,
        light_resolution: 0,
        lod_error_px: DEFAULT_LOD_ERROR_PX,
    });
    cases
}

/// Draws where the default method and the paper's method (at 8192 samples) decide
/// differently from `finest` into PNGs named from `path`. `chosen`: only some methods were
/// measured, each at the automatic light buffer.
pub(super) fn draw_differences(
    path: &Path,
    measured: &[Measured],
    finest: &Measured,
    chosen: bool,
) -> CliResult {
    for (suffix, method, resolution) in [
        ("default", ShadowMethod::Horizon, 0),
        ("paper", ShadowMethod::Indirect, 8192),
    ] {
        // With `--methods` each is drawn at the light buffer measured, the automatic one.
        let Some(m) = measured.iter().find(|m| {
            m.case.method == method
                && (m.case.light_resolution == resolution || chosen)
                && m.case.precision == 1.0
                && m.case.lod_error_px == DEFAULT_LOD_ERROR_PX
        }) else {
            continue;
        };
        let stem = path
            .file_stem()
            .map_or("diff".into(), |s| s.to_string_lossy().into_owned());
        let out = path.with_file_name(format!("{stem}-{suffix}.png"));
        decision_image(m, finest).save(&out)?;
    }
    Ok(())
}

/// The table's rows: the references where they were timed, then every case measured, each
/// against the reference at its precision, the finest reference and the exact method.
pub(super) fn rows(
    references: &[Measured],
    measured: &[Measured],
    timed_reference: bool,
    truth: Option<&Converged>,
) -> Vec<Row> {
    let finest = references.last().expect("at least one precision");
    let exact = measured
        .iter()
        .find(|m| m.case.method == ShadowMethod::Exact);
    let timed_references = references.iter().filter(|_| timed_reference);
    timed_references
        .chain(measured)
        .map(|m| {
            let same = references
                .iter()
                .find(|r| r.case.precision == m.case.precision)
                .expect("a reference per precision");
            let row = Row {
                method: m.case.method.name(),
                // The mesh's: lower than the case's where the DEM is too large for it; the
                // exact method's rays meet every sample.
                precision: match m.case.method {
                    ShadowMethod::Exact => 1.0,
                    _ => m.frame.stats.precision,
                },
                light_buffer: match (m.case.method.needs_light_pass(), m.case.light_resolution) {
                    (false, _) => "-".to_string(),
                    (true, 0) => "auto".to_string(),
                    (true, r) => r.to_string(),
                },
                lod_error_px: m.case.lod_error_px,
                ms: m.ms,
                decisions_differ: decision_error(
                    (&m.gbuffer, &m.mask),
                    (&same.gbuffer, &same.mask),
                ),
                intensity: intensity_error(&m.frame.image, &same.frame.image),
                decisions_differ_vs_finest: decision_error(
                    (&m.gbuffer, &m.mask),
                    (&finest.gbuffer, &finest.mask),
                ),
                intensity_vs_finest: intensity_error(&m.frame.image, &finest.frame.image),
                decisions_differ_vs_exact: exact
                    .map(|e| decision_error((&m.gbuffer, &m.mask), (&e.gbuffer, &e.mask))),
                intensity_vs_exact: exact.map(|e| intensity_error(&m.frame.image, &e.frame.image)),
                picture: truth.map(|t| t.error_of(&m.frame.image)),
                triangles: m.frame.stats.triangles,
                shadow_rays: m.frame.stats.shadow_rays,
                peak_memory_bytes: m.peak_memory_bytes,
            };
            eprintln!(
                "  {:<10} p={:<5} R={:<5} lod={:<4} {:>9.1} ms  differ {:>7.3} %  rmse {:>6.2}  max {:>6.1}  vs truth {}",
                row.method,
                rounded(row.precision),
                row.light_buffer,
                row.lod_error_px,
                row.ms,
                row.decisions_differ * 100.0,
                row.intensity.rmse,
                row.intensity.max,
                row.picture.map_or("-".into(), |p| format!("{:.2}", p.rmse))
            );
            row
        })
        .collect()
}

/// Terrain lit (grey) and shadowed (dark) as the reference decides, with the pixels `m`
/// decides differently marked: green where it wrongly lights, red where it wrongly shadows.
fn decision_image(m: &Measured, reference: &Measured) -> image::RgbImage {
    let (w, h) = (reference.gbuffer.width, reference.gbuffer.height);
    image::RgbImage::from_fn(w, h, |x, y| {
        let i = (y * w + x) as usize;
        let colour = match (&reference.gbuffer.texels[i], &m.gbuffer.texels[i]) {
            (Some(_), Some(_)) => match (reference.mask.is_lit(i), m.mask.is_lit(i)) {
                (false, true) => [40, 220, 40],
                (true, false) => [230, 40, 40],
                (true, true) => [150, 150, 150],
                (false, false) => [60, 60, 60],
            },
            _ => [205, 220, 238],
        };
        image::Rgb(colour)
    })
}
