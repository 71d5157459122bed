//! `demray bench`: run time against error for every shadow method, light-buffer size and
//! precision on one scene, the savings of each skipped stage, and the surface fit.

mod cases;
mod plot;
mod report;
mod sections;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use clap::Args;
use demray::dem::Dem;
use demray::measure::evaluate::surface_fit_error;
use demray::pipeline::shadow::ShadowMethod;
use demray::render::{Frame, Renderer};
use demray::scene::{DEFAULT_SAMPLES_AT_REST, Scene};

use super::{CliResult, HeightmapArgs};
use report::Report;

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
    /// The most samples a pixel along each side for the converged picture every method's
    /// picture is measured against (the exact method, doubled from 2 x 2 until it moves by
    /// less than half a grey level); 0 leaves the picture's error out.
    #[arg(long, default_value_t = 16)]
    pub truth_samples: u32,
    /// The fine detail's amplitude in metres at the source's cell size, halving in wavelength
    /// and shrinking by 2^-0.8 an octave down to two new cells (with --upsample).
    #[arg(long, default_value_t = 3.0)]
    pub fine_detail: f64,
    #[command(flatten)]
    pub backend: super::BackendArgs,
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

/// The process's peak resident set (VmHWM in /proc/self/status), in bytes.
fn peak_memory_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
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
    let [timed] = time_frames_in_turn(r, [scene], repeat)?;
    Ok(timed)
}

/// Renders each of `scenes` once to build what is reusable, then times `repeat` full frames
/// of each in turn (the first's, the second's, ..., and again), so that the machine's drift
/// over the minutes of a bench meets them alike and their ratios hold. Each scene's median
/// and last frame; the last scene's frame is the renderer's last.
fn time_frames_in_turn<const N: usize>(
    r: &mut Renderer,
    scenes: [&Scene; N],
    repeat: usize,
) -> Result<[(f64, Frame); N], demray::RenderError> {
    let mut frames = Vec::with_capacity(N);
    for scene in scenes {
        frames.push(r.render(scene, &demray::Cancel::never(), &mut |_| {})?);
    }
    let mut times = [(); N].map(|_| Vec::new());
    for _ in 0..repeat.max(1) {
        for (k, scene) in scenes.into_iter().enumerate() {
            r.forget_frame();
            frames[k] = r.render(scene, &demray::Cancel::never(), &mut |_| {})?;
            times[k].push(frames[k].stats.total_ms);
        }
    }
    let mut frames = frames.into_iter();
    Ok(times.map(|times| {
        let frame = frames.next().expect("a frame of each scene");
        (median(times), frame)
    }))
}

/// The command as it was given, with `demray` for the program's path.
fn command_line() -> String {
    let args: Vec<String> = std::env::args().skip(1).collect();
    format!("demray {}", args.join(" "))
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
    let (dem, made_ms) = load(&args)?;
    // A point sun: the tables compare the methods' decisions, which a penumbra would blur;
    // soft shadows are measured on their own below.
    let base = Scene {
        size: args.size,
        sun_radius: 0.0,
        ..Scene::for_dem(&dem)
    };
    let mut renderer = args.backend.renderer(dem.clone());
    let backend = renderer.backend().name();
    eprintln!(
        "demray bench: {} ({} x {}) at {} x {} on {}, back end {backend}",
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
    let bar = super::progress::Progress::new("bench");
    let (r, repeat) = (&mut renderer, args.repeat);
    let references = cases::references(r, &base, precisions, timed_reference, repeat, &bar)?;
    let measured = cases::measure(r, &base, cases::cases(chosen, precisions), repeat, &bar)?;
    let truth = match args.truth_samples {
        0 => None,
        most => Some(cases::truth(r, &base, most, &bar)?),
    };
    let (samples, at_rest) = match &truth {
        Some(truth) => (
            sections::samples(r, &base, repeat, truth)?,
            sections::at_rest(r, &base, DEFAULT_SAMPLES_AT_REST, truth)?,
        ),
        None => (Vec::new(), Vec::new()),
    };
    drop(bar);
    if let Some(path) = &args.diff {
        let finest = references.last().expect("at least one precision");
        cases::draw_differences(path, &measured, finest, chosen.is_some())?;
    }
    let rows = cases::rows(&references, &measured, timed_reference, truth.as_ref());
    let compared: Vec<ShadowMethod> = match chosen {
        Some(methods) => methods.to_vec(),
        None => ShadowMethod::ALL.to_vec(),
    };
    let backends = sections::backends(r, &base, &compared, repeat)?;

    let moves = sections::moves(r, &base, repeat)?;
    let (savings, light_focus, soft_shadows, surface_fit) = if chosen.is_some() {
        (None, Vec::new(), Vec::new(), None)
    } else {
        (
            Some(sections::savings(r, &base, repeat)?),
            sections::light_focus(r, &base, repeat)?,
            [demray::scene::SUN_RADIUS_DEG, 2.0]
                .into_iter()
                .map(|radius| sections::soft_shadows(r, &base, radius, repeat))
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
        backend,
        date: humantime::format_rfc3339_seconds(std::time::SystemTime::now()).to_string(),
        command: command_line(),
        width: args.size[0],
        height: args.size[1],
        truth: truth.as_ref().map(report::Truth::of),
        rows,
        samples,
        at_rest,
        backends,
        moves,
        savings,
        light_focus,
        soft_shadows,
        surface_fit,
    };
    report::write(&report, &args)
}

/// The DEM benched: the file's, or with `--upsample` one made from it, and the milliseconds
/// that took.
fn load(args: &BenchArgs) -> Result<(Arc<Dem>, Option<f64>), Box<dyn std::error::Error>> {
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
    Ok((Arc::new(dem), made_ms))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames timed in turn come back each with its own scene's last frame, whatever their
    /// order: the sections name them by the scenes they passed.
    #[test]
    fn frames_timed_in_turn_are_each_their_own_scene_s() {
        let (w, h) = (65, 65);
        let heights = (0..w * h)
            .map(|i| ((i % w) as f32 * 0.3).sin() * 40.0 + (i / w) as f32)
            .collect();
        let dem = Dem::from_heights(w, h, heights, [30.0, 30.0]);
        let mut r = Renderer::new(Arc::new(dem));
        let point = Scene {
            size: [64, 36],
            sun_radius: 0.0,
            ..Scene::default()
        };
        let disc = Scene {
            sun_radius: 2.0,
            ..point.clone()
        };
        for (first, second) in [(&point, &disc), (&disc, &point)] {
            let [(first_ms, first_frame), (second_ms, second_frame)] =
                time_frames_in_turn(&mut r, [first, second], 3).unwrap();
            assert!(first_ms > 0.0 && second_ms > 0.0);
            assert_eq!(first_frame.stats.sun_radius_deg, first.sun_radius);
            assert_eq!(second_frame.stats.sun_radius_deg, second.sun_radius);
        }
    }
}
