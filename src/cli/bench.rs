//! `demray bench`: run time against error for every shadow method, light-buffer size and
//! precision on one scene, the savings of each skipped stage, and the surface fit.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use clap::Args;
use demray::measure::evaluate::{
    FitError, IntensityError, decision_error, intensity_error, surface_fit_error,
};
use demray::pipeline::camera::View;
use demray::pipeline::eye_pass::Visibility;
use demray::pipeline::raster::Detail;
use demray::pipeline::shadow::ShadowMethod;
use demray::render::{Frame, Renderer};
use demray::scene::{DEFAULT_LOD_ERROR_PX, Light, Scene};
use demray::support::output::save_text;
use glam::DVec3;
use serde::Serialize;

use super::{CliResult, HeightmapArgs};

#[derive(Args, Debug, Clone)]
pub struct BenchArgs {
    /// The DEM file.
    pub dem: PathBuf,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = super::parse_size)]
    pub size: [u32; 2],
    /// Timed repetitions per case (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    #[command(flatten)]
    pub heightmap: HeightmapArgs,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write the table as CSV here.
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Draw time against error (log axes) into this PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Draw where the default method and the paper's method (at 8192 samples) decide
    /// differently from the reference into PNGs named from this path (`-default`, `-paper`):
    /// green wrongly lit, red wrongly shadowed.
    #[arg(long)]
    pub diff: Option<PathBuf>,
    /// Time only these shadow methods, comma-separated (default or horizon, hybrid,
    /// indirect, shadow-map, reference, none), at precision 1 and their default settings,
    /// each against the exact reference (rendered once for its errors where not chosen):
    /// the precision sweep, light-buffer sizes and the sections after the table are left out,
    /// so that the bench finishes on large DEMs.
    #[arg(long, value_delimiter = ',', value_parser = parse_method)]
    pub methods: Option<Vec<ShadowMethod>>,
    /// Bench on the DEM resampled through its surface to this many samples along its longer
    /// side, with deterministic fractal detail finer than its own cells: a size sweep made
    /// in memory from one tile (the time to make it is reported apart, as the load).
    #[arg(long)]
    pub upsample: Option<usize>,
    /// The fine detail's amplitude in metres at the source's cell size, halving in wavelength
    /// and shrinking by 2^-0.8 an octave down to two new cells (with --upsample).
    #[arg(long, default_value_t = 3.0)]
    pub fine_detail: f64,
}

fn parse_method(s: &str) -> Result<ShadowMethod, String> {
    let s = s.trim();
    if s == "default" {
        return Ok(ShadowMethod::default());
    }
    ShadowMethod::ALL
        .into_iter()
        .find(|m| m.name() == s)
        .ok_or_else(|| {
            let names: Vec<&str> = ShadowMethod::ALL.iter().map(|m| m.name()).collect();
            format!("{s:?} is not default or one of {}", names.join(", "))
        })
}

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
    pub triangles: usize,
    pub shadow_rays: usize,
    /// The process's peak memory once this row's frames were made: the first row's is its
    /// method's alone, a later one's the most of every row so far.
    pub peak_memory_bytes: Option<u64>,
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
    pub width: u32,
    pub height: u32,
    pub rows: Vec<Row>,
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
    /// The default method's frame against the same method's with a point sun.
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

struct Case {
    method: ShadowMethod,
    precision: f64,
    light_resolution: u32,
    lod_error_px: f64,
}

struct Measured {
    case: Case,
    ms: f64,
    /// The process's peak memory once this case's frames were made.
    peak_memory_bytes: Option<u64>,
    frame: Frame,
    gbuffer: Arc<demray::pipeline::eye_pass::GBuffer>,
    mask: Arc<demray::pipeline::shadow::ShadowMask>,
}

/// The process's peak resident set (VmHWM in /proc/self/status), in bytes.
fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// A precision as the tables print it: to a thousandth (a lowered one has many digits).
fn rounded(precision: f64) -> f64 {
    (precision * 1000.0).round() / 1000.0
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Renders once to build what is reusable, then times `repeat` full frames.
fn time_frames(
    r: &mut Renderer,
    scene: &Scene,
    repeat: usize,
) -> Result<(f64, Frame), demray::RenderError> {
    let mut frame = r.render(scene, &demray::Cancel::never(), &mut |_| {})?;
    let mut times = Vec::new();
    for _ in 0..repeat.max(1) {
        r.forget_frame();
        frame = r.render(scene, &demray::Cancel::never(), &mut |_| {})?;
        times.push(frame.stats.total_ms);
    }
    Ok((median(times), frame))
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_owned())
        })
        .unwrap_or_else(|| "unknown CPU".into());
    format!("{cpu}, {} threads", rayon::current_num_threads())
}

pub fn run(args: BenchArgs) -> CliResult {
    let loaded = super::progress::loading(&args.heightmap.source(&args.dem))?;
    let (dem, made_ms) = match args.upsample {
        Some(side) => {
            let start = Instant::now();
            let made =
                demray::measure::synthetic::with_fine_detail(&loaded, side, args.fine_detail)?;
            (made, Some(start.elapsed().as_secs_f64() * 1e3))
        }
        None => (loaded, None),
    };
    let dem = Arc::new(dem);
    // A point sun: the tables compare the methods' decisions, which a penumbra would blur;
    // soft shadows are measured on their own below.
    let base = Scene {
        size: args.size,
        sun_radius: 0.0,
        ..Scene::for_dem(&dem)
    };
    let mut renderer = Renderer::new(dem.clone());
    eprintln!(
        "demray bench: {} ({} x {}) at {} x {} on {}",
        dem.source,
        dem.width,
        dem.height,
        args.size[0],
        args.size[1],
        machine()
    );

    // The exact reference at each precision first: every other case is compared with it.
    let chosen = args.methods.as_deref();
    let precisions: &[f64] = if chosen.is_some() {
        &[1.0]
    } else {
        &[0.25, 0.5, 1.0]
    };
    let timed_reference = chosen.is_none_or(|m| m.contains(&ShadowMethod::Reference));
    let mut references = Vec::new();
    let bar = super::progress::Progress::new("bench");
    for (k, &precision) in precisions.iter().enumerate() {
        // The references are about a tenth of the measuring.
        bar.set(0.1 * k as f32 / precisions.len() as f32, "the reference");
        let scene = Scene {
            shadows: ShadowMethod::Reference,
            precision,
            ..base.clone()
        };
        let (ms, frame) = if timed_reference {
            time_frames(&mut renderer, &scene, args.repeat)?
        } else {
            let frame = renderer.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
            (f64::NAN, frame)
        };
        let (gbuffer, mask) = renderer.last_mask().expect("a render leaves its mask");
        references.push(Measured {
            case: Case {
                method: ShadowMethod::Reference,
                precision,
                light_resolution: 0,
                lod_error_px: DEFAULT_LOD_ERROR_PX,
            },
            ms,
            peak_memory_bytes: peak_memory_bytes(),
            frame,
            gbuffer,
            mask,
        });
    }
    let cases = match chosen {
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
    };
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
        let (ms, frame) = time_frames(&mut renderer, &scene, args.repeat)?;
        let (gbuffer, mask) = renderer.last_mask().expect("a render leaves its mask");
        measured.push(Measured {
            case,
            ms,
            peak_memory_bytes: peak_memory_bytes(),
            frame,
            gbuffer,
            mask,
        });
    }
    drop(bar);
    let finest = references.last().expect("at least one precision");
    if let Some(path) = &args.diff {
        for (suffix, method, resolution) in [
            ("default", ShadowMethod::Horizon, 0),
            ("paper", ShadowMethod::Indirect, 8192),
        ] {
            // With `--methods` each is drawn at the light buffer measured, the automatic one.
            let Some(m) = measured.iter().find(|m| {
                m.case.method == method
                    && (m.case.light_resolution == resolution || chosen.is_some())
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
    }
    let exact = measured
        .iter()
        .find(|m| m.case.method == ShadowMethod::Exact);
    let timed_references = references.iter().filter(|_| timed_reference);
    let rows: Vec<Row> = timed_references
        .chain(&measured)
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
                triangles: m.frame.stats.triangles,
                shadow_rays: m.frame.stats.shadow_rays,
                peak_memory_bytes: m.peak_memory_bytes,
            };
            eprintln!(
                "  {:<10} p={:<5} R={:<5} lod={:<4} {:>9.1} ms  differ {:>7.3} %  rmse {:>6.2}  max {:>6.1}",
                row.method,
                rounded(row.precision),
                row.light_buffer,
                row.lod_error_px,
                row.ms,
                row.decisions_differ * 100.0,
                row.intensity.rmse,
                row.intensity.max
            );
            row
        })
        .collect();

    let moves = moves(&mut renderer, &base, args.repeat)?;
    let (savings, light_focus, soft_shadows, surface_fit) = if chosen.is_some() {
        (None, Vec::new(), Vec::new(), None)
    } else {
        (
            Some(savings(&mut renderer, &base, args.repeat)?),
            light_focus(&mut renderer, &base, args.repeat)?,
            [demray::scene::SUN_RADIUS_DEG, 2.0]
                .into_iter()
                .map(|radius| soft_shadows(&mut renderer, &base, radius, args.repeat))
                .collect::<Result<Vec<_>, _>>()?,
            Some(surface_fit_error(&dem, 4)),
        )
    };
    let report = Report {
        dem: dem.source.clone(),
        dem_size: [dem.width, dem.height],
        made_ms,
        peak_memory_bytes: peak_memory_bytes(),
        machine: machine(),
        width: args.size[0],
        height: args.size[1],
        rows,
        moves,
        savings,
        light_focus,
        soft_shadows,
        surface_fit,
    };
    print_table(&report);
    if let Some(path) = &args.json {
        save_text(&serde_json::to_string_pretty(&report)?, path)?;
    }
    if let Some(path) = &args.csv {
        save_text(&to_csv(&report), path)?;
    }
    if let Some(path) = &args.plot {
        super::plot::time_against_error(&report, path)?;
    }
    Ok(())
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

/// What each skipped stage saves, on the default method.
fn savings(r: &mut Renderer, base: &Scene, repeat: usize) -> Result<Savings, demray::RenderError> {
    let (full_frame_ms, frame) = time_frames(r, base, repeat)?;
    let reference = Scene {
        shadows: ShadowMethod::Reference,
        ..base.clone()
    };
    time_frames(r, &reference, 0)?; // builds the hierarchy
    let (mut default_times, mut reference_times) = (Vec::new(), Vec::new());
    for _ in 0..repeat.max(1) {
        for (scene, times) in [
            (base, &mut default_times),
            (&reference, &mut reference_times),
        ] {
            r.forget_frame();
            times.push(
                r.render(scene, &demray::Cancel::never(), &mut |_| {})?
                    .stats
                    .total_ms,
            );
        }
    }
    let (alternating_default_ms, alternating_reference_ms) =
        (median(default_times), median(reference_times));
    let shading = |r: &mut Renderer, specular: f32| -> Result<f64, demray::RenderError> {
        let mut scene = base.clone();
        scene.material.specular = [specular; 3];
        r.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
        let mut times = Vec::new();
        for k in 0..repeat.max(1) {
            scene.material.diffuse[1] = 0.8 + 0.01 * k as f32;
            let f = r.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
            times.push(
                f.stats
                    .stages
                    .iter()
                    .filter(|s| {
                        use demray::Stage::{Haze, Resolve, Shading};
                        matches!(s.stage, Shading | Haze | Resolve)
                    })
                    .map(|s| s.ms)
                    .sum(),
            );
        }
        Ok(median(times))
    };
    let shading_with_specular_ms = shading(r, 0.2)?;
    let shading_without_specular_ms = shading(r, 0.0)?;
    let high_sun = Scene {
        light: Light::Sun {
            azimuth: 315.0,
            altitude: 89.0,
        },
        ..base.clone()
    };
    let (high_sun_frame_ms, high) = time_frames(r, &high_sun, repeat)?;
    let mesh = r.mesh().expect("a render leaves its mesh");
    let [w, h] = base.size;
    let view = View::perspective(base.local_eye(), base.local_target(), base.f, 0.01, w, h)?;
    let eye_pass = |detail| -> Result<f64, demray::RenderError> {
        let mut times = Vec::new();
        for _ in 0..repeat.max(1) {
            let start = Instant::now();
            Visibility::rasterise(&mesh, &view, detail, None, &demray::Cancel::never())?;
            times.push(start.elapsed().as_secs_f64() * 1e3);
        }
        Ok(median(times))
    };
    Ok(Savings {
        alternating_default_ms,
        alternating_reference_ms,
        default_speed_up: alternating_reference_ms / alternating_default_ms,
        flat_cells: mesh.blocks().flat_cells(),
        eye_pass_lod_ms: eye_pass(Detail::Adaptive {
            max_error_px: DEFAULT_LOD_ERROR_PX,
        })?,
        eye_pass_flat_only_ms: eye_pass(Detail::Adaptive { max_error_px: 0.0 })?,
        eye_pass_every_triangle_ms: eye_pass(Detail::Triangles)?,
        full_frame_ms,
        shading_with_specular_ms,
        shading_without_specular_ms,
        high_sun_frame_ms,
        high_sun_shadows_skipped: high.stats.shadows_skipped,
        eye_pass_triangles_drawn: frame.stats.drawn,
        triangles: frame.stats.triangles,
    })
}

/// The default method's frame after a change of the material, the sun, or the eye alone,
/// each timed from a frame of the unchanged scene.
fn moves(r: &mut Renderer, base: &Scene, repeat: usize) -> Result<Moves, demray::RenderError> {
    let mut timed = |change: &dyn Fn(&mut Scene, usize)| -> Result<f64, demray::RenderError> {
        let mut times = Vec::new();
        for k in 0..repeat.max(1) {
            let mut scene = base.clone();
            r.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
            change(&mut scene, k);
            times.push(
                r.render(&scene, &demray::Cancel::never(), &mut |_| {})?
                    .stats
                    .total_ms,
            );
        }
        Ok(median(times))
    };
    let material_change_ms = timed(&|s, k| s.material.diffuse[0] *= 0.9 - 0.01 * k as f32)?;
    let light_change_ms = timed(&|s, k| {
        if let Light::Sun { azimuth, .. } = &mut s.light {
            *azimuth += 5.0 + k as f64;
        }
    })?;
    let eye_change_ms = timed(&|s, k| s.eye[0] += 50.0 + k as f64)?;
    Ok(Moves {
        material_change_ms,
        light_change_ms,
        eye_change_ms,
    })
}

/// What focusing the light pass on the seen points saves: on the default view, a close view
/// (the eye at a quarter of its distance) and a point light above the target, for the
/// hybrid and the paper's flags.
fn light_focus(
    r: &mut Renderer,
    base: &Scene,
    repeat: usize,
) -> Result<Vec<FocusSaving>, demray::RenderError> {
    let target = DVec3::from(base.target);
    let close = Scene {
        eye: (target + (DVec3::from(base.eye) - target) * 0.25).to_array(),
        ..base.clone()
    };
    let (low, high) = r.dem().height_range();
    let above = (2.0 * (high - low) as f64).max(100.0);
    let point = Scene {
        light: Light::Point {
            position: (target + DVec3::Z * above).to_array(),
        },
        ..base.clone()
    };
    let mut out = Vec::new();
    for (name, scene) in [
        ("default view", base),
        ("close view", &close),
        ("point light", &point),
    ] {
        let reference = Scene {
            shadows: ShadowMethod::Reference,
            ..scene.clone()
        };
        time_frames(r, &reference, 0)?;
        let (ref_gbuffer, ref_mask) = r.last_mask().expect("a render leaves its mask");
        for method in [ShadowMethod::Hybrid, ShadowMethod::Indirect] {
            let scene = Scene {
                shadows: method,
                ..scene.clone()
            };
            let mut case = |focus: bool| -> Result<_, demray::RenderError> {
                r.set_light_focus(focus);
                let (frame_ms, frame) = time_frames(r, &scene, repeat)?;
                let (gbuffer, mask) = r.last_mask().expect("a render leaves its mask");
                let light_pass_ms = frame
                    .stats
                    .stages
                    .iter()
                    .find(|s| s.stage == demray::Stage::LightPass)
                    .map_or(0.0, |s| s.ms);
                let measured = FocusCase {
                    frame_ms,
                    light_pass_ms,
                    light_samples: frame.stats.light_samples,
                    decisions_differ: decision_error((&gbuffer, &mask), (&ref_gbuffer, &ref_mask)),
                };
                Ok((measured, gbuffer, mask))
            };
            let (whole, whole_gbuffer, whole_mask) = case(false)?;
            let (focused, gbuffer, mask) = case(true)?;
            eprintln!(
                "  light pass on the {name}, {}: whole {:.1} ms ({} samples), focused {:.1} ms ({})",
                method.name(),
                whole.light_pass_ms,
                whole.light_samples,
                focused.light_pass_ms,
                focused.light_samples
            );
            out.push(FocusSaving {
                scene: name,
                method: method.name(),
                decisions_differ_between: decision_error(
                    (&gbuffer, &mask),
                    (&whole_gbuffer, &whole_mask),
                ),
                whole,
                focused,
            });
        }
    }
    Ok(out)
}

/// Times the default method and the reference with a sun of angular radius `radius` (degrees)
/// and compares the share of the sun each sees.
fn soft_shadows(
    r: &mut Renderer,
    base: &Scene,
    radius: f64,
    repeat: usize,
) -> Result<SoftShadows, demray::RenderError> {
    let (point_sun_ms, _) = time_frames(r, base, repeat)?;
    let soft = Scene {
        sun_radius: radius,
        ..base.clone()
    };
    let (default_ms, default_frame) = time_frames(r, &soft, repeat)?;
    let (gbuffer, mask) = r.last_mask().expect("a render leaves its mask");
    let reference = Scene {
        shadows: ShadowMethod::Reference,
        ..soft.clone()
    };
    let (reference_ms, reference_frame) = time_frames(r, &reference, repeat)?;
    let (ref_gbuffer, ref_mask) = r.last_mask().expect("a render leaves its mask");
    let (mut sum, mut max, mut both) = (0.0f64, 0.0f64, 0usize);
    for (i, (a, b)) in gbuffer.texels.iter().zip(&ref_gbuffer.texels).enumerate() {
        if a.is_some() && b.is_some() {
            let d = (mask.sunlit[i] - ref_mask.sunlit[i]).abs() as f64;
            sum += d;
            max = max.max(d);
            both += 1;
        }
    }
    Ok(SoftShadows {
        sun_radius_deg: radius,
        default_ms,
        reference_ms,
        rays_per_pixel: reference_frame.stats.rays_per_pixel,
        default_rays: default_frame.stats.shadow_rays,
        share_mean_error: sum / both.max(1) as f64,
        share_max_error: max,
        intensity: intensity_error(&default_frame.image, &reference_frame.image),
        decisions_differ: decision_error((&gbuffer, &mask), (&ref_gbuffer, &ref_mask)),
        point_sun_ms,
    })
}

fn print_table(report: &Report) {
    println!(
        "# {} at {} x {} on {}",
        report.dem, report.width, report.height, report.machine
    );
    if let Some(ms) = report.made_ms {
        println!("made in {ms:.0} ms");
    }
    if let Some(bytes) = report.peak_memory_bytes {
        println!("peak memory {:.2} GB", bytes as f64 / 1e9);
    }
    println!(
        "| method | precision | light buffer | LOD error | ms/frame | decisions differ | RMSE | max | vs finest: differ | vs exact: differ, RMSE | shadow rays |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for r in &report.rows {
        let vs_exact = match (r.decisions_differ_vs_exact, &r.intensity_vs_exact) {
            (Some(differ), Some(intensity)) => {
                format!("{:.3} %, {:.2}", differ * 100.0, intensity.rmse)
            }
            _ => "-".to_string(),
        };
        println!(
            "| {} | {} | {} | {} px | {:.1} | {:.3} % | {:.2} | {:.0} | {:.3} % | {vs_exact} | {} |",
            r.method,
            rounded(r.precision),
            r.light_buffer,
            r.lod_error_px,
            r.ms,
            r.decisions_differ * 100.0,
            r.intensity.rmse,
            r.intensity.max,
            r.decisions_differ_vs_finest * 100.0,
            r.shadow_rays
        );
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

fn to_csv(report: &Report) -> String {
    let mut out = String::from(
        "method,precision,light_buffer,lod_error_px,ms,decisions_differ,rmse,max,decisions_differ_vs_finest,rmse_vs_finest,triangles,shadow_rays\n",
    );
    for r in &report.rows {
        out += &format!(
            "{},{},{},{},{:.3},{:.6},{:.4},{:.1},{:.6},{:.4},{},{}\n",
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
