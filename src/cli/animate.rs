//! `demray animate`: an animation of a DEM to an MP4 (H.264), an animated PNG, a folder of
//! PNG frames, or a video and its frames together.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Args;
use demray::animation::keyframes::KeyframeFile;
use demray::animation::{Animation, ExportProgress, ExportTarget, Keyframe, SunMotion, export};
use demray::dem::format::load_with;
use demray::map::sun;
use demray::renderer::Renderer;
use demray::scene::Scene;

use super::render::{parse_pair, parse_size};
use super::{CliResult, HeightmapArgs};

/// The video's length when neither keyframes, --frames nor --seconds give one.
const DEFAULT_SECONDS: f64 = 4.0;

#[derive(Args, Debug, Clone)]
pub struct AnimateArgs {
    /// The DEM file.
    pub dem: PathBuf,
    #[command(flatten)]
    pub heightmap: HeightmapArgs,
    /// The video to write: .mp4 (H.264) or .png (an animated PNG, for short loops).
    #[arg(short, long, required_unless_present = "frames_dir")]
    pub output: Option<PathBuf>,
    /// The scene to start from, a sidecar file (default: the DEM's first picture).
    #[arg(long, conflicts_with = "keyframes")]
    pub scene: Option<PathBuf>,
    /// A keyframe file: scenes in the sidecar's schema, each with a time in seconds. The eye
    /// and the target follow a smooth path through them; other settings interpolate linearly.
    #[arg(long)]
    pub keyframes: Option<PathBuf>,
    /// Turn the eye round the target by DEG degrees over the animation, clockwise seen from
    /// above, at constant height and distance. Whole turns loop without a repeated frame.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub orbit: Option<f64>,
    /// The sun on the first frame, AZIMUTH,ALTITUDE in degrees (with --sun-to); each moves
    /// linearly, so 90 to 270 passes south and 90 to -90 north.
    #[arg(long, value_name = "AZ,ALT", value_parser = parse_pair, allow_hyphen_values = true,
          requires = "sun_to", conflicts_with_all = ["when_from", "when_to"])]
    pub sun_from: Option<[f64; 2]>,
    /// The sun on the last frame, AZIMUTH,ALTITUDE in degrees.
    #[arg(long, value_name = "AZ,ALT", value_parser = parse_pair, allow_hyphen_values = true,
          requires = "sun_from")]
    pub sun_to: Option<[f64; 2]>,
    /// The time on the first frame, like 2026-06-21T06:00+02:00 (with --when-to): the sun
    /// stands where NOAA's formulas put it, seen from the DEM's centre (or --at).
    #[arg(long, value_name = "TIME", requires = "when_to")]
    pub when_from: Option<String>,
    /// The time on the last frame.
    #[arg(long, value_name = "TIME", requires = "when_from")]
    pub when_to: Option<String>,
    /// The place for --when-from and --when-to as LATITUDE,LONGITUDE in degrees, where the
    /// DEM does not say where it lies.
    #[arg(long, value_name = "LAT,LON", value_parser = super::hillshade::parse_place,
          allow_hyphen_values = true, requires = "when_from")]
    pub at: Option<[f64; 2]>,
    /// Frames in all.
    #[arg(long, conflicts_with = "seconds")]
    pub frames: Option<usize>,
    /// The video's length in seconds (default: the keyframes' span, or 4).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Frames a second.
    #[arg(long, default_value_t = 24.0)]
    pub fps: f64,
    /// Image size in pixels, WIDTHxHEIGHT (default: the scene's or the keyframes').
    #[arg(long, value_parser = parse_size)]
    pub size: Option<[u32; 2]>,
    /// Also write each frame to this folder as frame_00000.png ..., each with its scene
    /// beside it (frame_00000.json), which `demray render --scene` renders again.
    #[arg(long, value_name = "DIR")]
    pub frames_dir: Option<PathBuf>,
    /// Print one JSON object with the frames per second, the seconds spent rendering and
    /// encoding, and how often each stage ran.
    #[arg(long)]
    pub stats: bool,
}

pub fn run(args: AnimateArgs) -> CliResult {
    if !(demray::animation::export::FPS_RANGE.0..=demray::animation::export::FPS_RANGE.1)
        .contains(&args.fps)
    {
        let (lo, hi) = demray::animation::export::FPS_RANGE;
        return Err(format!("--fps {}: must be from {lo} to {hi}", args.fps).into());
    }
    let dem = Arc::new(load_with(&args.dem, &args.heightmap.load_options())?);
    let animation = animation(&args, &dem)?;
    let target = ExportTarget {
        video: args.output.clone(),
        frames_dir: args.frames_dir.clone(),
        fps: args.fps,
    };

    // Ctrl-C stops the export between two pieces of work, so that it removes what it wrote.
    let stop = Arc::new(AtomicBool::new(false));
    let on_interrupt = stop.clone();
    // Should a handler be set already, Ctrl-C ends the program as usual.
    let _ = ctrlc::set_handler(move || on_interrupt.store(true, Ordering::Relaxed));
    let show_progress = std::io::stderr().is_terminal() && !args.stats;
    let mut report_progress = |p: &ExportProgress| {
        if show_progress {
            let left = p.eta().map_or(String::new(), |eta| {
                format!(", {:.0} s left", eta.as_secs_f64())
            });
            eprint!("\rdemray: frame {} of {}{left}   ", p.rendered, p.frames);
        }
    };
    let mut renderer = Renderer::new(dem);
    let result = export(
        &mut renderer,
        &animation,
        &target,
        &|| stop.load(Ordering::Relaxed),
        &mut report_progress,
    );
    if show_progress {
        eprintln!();
    }
    let report = result?;
    if args.stats {
        println!("{}", report.to_json());
    } else {
        let written: Vec<String> = [&args.output, &args.frames_dir]
            .into_iter()
            .flatten()
            .map(|p| p.display().to_string())
            .collect();
        eprintln!(
            "demray: wrote {} ({} frames of {} x {} at {} fps, {:.2} s) in {:.1} s: {:.2} frames a second \
             (rendering {:.1} s; encoding and writing {:.1} s on a thread of its own)",
            written.join(" and "),
            report.frames,
            report.size[0],
            report.size[1],
            args.fps,
            report.frames as f64 / args.fps,
            report.elapsed.as_secs_f64(),
            report.frames_per_second(),
            report.render.as_secs_f64(),
            report.write.as_secs_f64(),
        );
    }
    Ok(())
}

/// The animation the arguments describe on `dem`; errors name the file or the flag.
fn animation(args: &AnimateArgs, dem: &demray::Dem) -> Result<Animation, String> {
    let keyframes = match &args.keyframes {
        Some(path) => {
            let file = KeyframeFile::read(path).map_err(|e| e.to_string())?;
            Some((path, file.keyframes))
        }
        None => None,
    };
    let span = keyframes
        .as_ref()
        .map(|(_, k)| k[k.len() - 1].time - k[0].time);
    let frames = match (args.frames, args.seconds) {
        (Some(0), _) => return Err("--frames: an animation needs at least one frame".into()),
        (Some(n), _) => n,
        (None, Some(s)) if !(s.is_finite() && s > 0.0) => {
            return Err(format!("--seconds {s}: must be more than 0"));
        }
        (None, seconds) => {
            let seconds = seconds.or(span).unwrap_or(DEFAULT_SECONDS);
            (seconds * args.fps).round().max(1.0) as usize
        }
    };
    let sized = |mut scene: Scene| {
        if let Some(size) = args.size {
            scene.size = size;
        }
        scene
    };
    let mut animation = match keyframes {
        Some((path, keyframes)) => {
            let keyframes = keyframes
                .into_iter()
                .map(|k| Keyframe {
                    time: k.time,
                    scene: sized(k.scene),
                })
                .collect();
            Animation::through(keyframes, frames).map_err(|e| format!("{}: {e}", path.display()))?
        }
        None => {
            let scene = match &args.scene {
                Some(path) => read_scene(path)?,
                None => Scene::for_dem(dem),
            };
            Animation::of_scene(sized(scene), frames).map_err(|e| e.to_string())?
        }
    };
    if let Some(degrees) = args.orbit {
        animation = animation
            .with_orbit(degrees)
            .map_err(|e| format!("--orbit: {e}"))?;
    }
    if let (Some(from), Some(to)) = (args.sun_from, args.sun_to) {
        animation = animation
            .with_sun(SunMotion::Angles { from, to })
            .map_err(|e| format!("--sun-from, --sun-to: {e}"))?;
    }
    if let (Some(from_text), Some(to_text)) = (&args.when_from, &args.when_to) {
        let from = sun::julian_day(from_text).map_err(|e| format!("--when-from: {e}"))?;
        let to = sun::julian_day(to_text).map_err(|e| format!("--when-to: {e}"))?;
        if to < from {
            return Err(format!(
                "--when-to {to_text} is before --when-from {from_text}: the time range runs backwards"
            ));
        }
        let [latitude, longitude] = match args.at {
            Some(place) => place,
            None => {
                let (lat, lon) = sun::dem_location(dem)
                    .ok_or_else(|| format!("--when-from: {}", sun::SunError::NoPlace))?;
                [lat, lon]
            }
        };
        animation = animation
            .with_sun(SunMotion::Times {
                from,
                to,
                latitude,
                longitude,
            })
            .map_err(|e| format!("--when-from, --when-to: {e}"))?;
    }
    Ok(animation)
}

fn read_scene(path: &std::path::Path) -> Result<Scene, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: not a scene: {e}", path.display()))
}
