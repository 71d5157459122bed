//! `demray animate`: an animation of a DEM to an MP4 (H.264), an animated PNG, a folder of
//! PNG frames, or a video and its frames together.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;
use demray::Cancel;
use demray::animation::export::FPS_RANGE;
use demray::animation::keyframes::KeyframeFile;
use demray::animation::{Animation, ExportProgress, ExportTarget, Keyframe, SunMotion, export};
use demray::dem::format::HeightmapScale;
use demray::map::sun;
use demray::render::Renderer;
use demray::scene::Scene;
use demray::scene::file::{DemSource, SceneFile};

use super::progress::{self, Progress};
use super::scene_args::SceneArgs;
use super::{CliResult, HeightmapArgs, parse_pair};

/// The video's length when neither keyframes, --frames nor --seconds give one.
const DEFAULT_SECONDS: f64 = 4.0;

#[derive(Args, Debug, Clone)]
pub struct AnimateArgs {
    /// The DEM file, or the adjacent tiles of a mosaic (default: the one the scene or
    /// keyframe file names).
    pub dem: Vec<PathBuf>,
    #[command(flatten)]
    pub heightmap: HeightmapArgs,
    /// The video to write: .mp4 (H.264) or .png (an animated PNG, for short loops).
    #[arg(short, long, required_unless_present = "frames_dir")]
    pub output: Option<PathBuf>,
    /// The scene to start from: an export's sidecar, or one written by `render --save-scene`
    /// (default: the DEM's first picture).
    #[arg(long, conflicts_with = "keyframes")]
    pub scene: Option<PathBuf>,
    /// A keyframe file: scenes in the scene file's schema, each with a time in seconds. The
    /// eye and the target follow a smooth path through them; other settings interpolate
    /// linearly.
    #[arg(long)]
    pub keyframes: Option<PathBuf>,
    /// Turn the eye round the target by DEG degrees over the animation, clockwise seen from
    /// above, at constant height and distance. Whole turns loop without a repeated frame.
    #[arg(long, value_name = "DEG", allow_hyphen_values = true)]
    pub orbit: Option<f64>,
    /// The sun on the first frame, AZIMUTH,ALTITUDE in degrees (with --sun-to); each moves
    /// linearly, so 90 to 270 passes south and 90 to -90 north.
    #[arg(long, value_name = "AZ,ALT", value_parser = parse_sun, allow_hyphen_values = true,
          requires = "sun_to", conflicts_with_all = ["when_from", "when_to"])]
    pub sun_from: Option<[f64; 2]>,
    /// The sun on the last frame, AZIMUTH,ALTITUDE in degrees.
    #[arg(long, value_name = "AZ,ALT", value_parser = parse_sun, allow_hyphen_values = true,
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
    /// Also write each frame to this folder as frame_00000.png ..., each with its scene file
    /// beside it (frame_00000.json), from which `demray render --scene` makes the same still.
    #[arg(long, value_name = "DIR")]
    pub frames_dir: Option<PathBuf>,
    /// Each scene flag overrides its setting in every keyframe (or the starting scene).
    #[command(flatten)]
    pub settings: SceneArgs,
    /// Print one JSON object with the frames per second, the seconds spent rendering and
    /// encoding, and how often each stage ran.
    #[arg(long)]
    pub stats: bool,
}

fn parse_sun(s: &str) -> Result<[f64; 2], String> {
    parse_pair(s, "azimuth,altitude")
}

pub fn run(args: AnimateArgs) -> CliResult {
    if !(FPS_RANGE.0..=FPS_RANGE.1).contains(&args.fps) {
        let (lo, hi) = FPS_RANGE;
        return Err(format!("--fps {}: must be from {lo} to {hi}", args.fps).into());
    }
    let start = Start::read(&args)?;
    let source = match (args.dem.is_empty(), start.dem()) {
        (false, from_file) => DemSource {
            paths: args.dem.clone(),
            heightmap: from_file.and_then(|d| d.heightmap),
        },
        (true, Some(dem)) => dem.clone(),
        (true, None) => {
            return Err("name a DEM file, or a scene or keyframe file that names one".into());
        }
    };
    let scale = args.heightmap.over(source.heightmap.unwrap_or_default());
    let dem = Arc::new(progress::loading(&DemSource {
        heightmap: Some(scale),
        ..source.clone()
    })?);
    let animation = animation(&args, start, &dem)?;
    let target = ExportTarget {
        video: args.output.clone(),
        frames_dir: args.frames_dir.clone(),
        dem: DemSource {
            heightmap: HeightmapScale::needed_by(&dem).then_some(scale),
            ..source
        },
        fps: args.fps,
    };

    // Ctrl-C stops the export between two pieces of work, so that it removes what it wrote.
    let cancel = Cancel::new();
    let on_interrupt = cancel.clone();
    // Should a handler be set already, Ctrl-C ends the program as usual.
    let _ = ctrlc::set_handler(move || on_interrupt.cancel());
    let bar = Progress::new("animating");
    let mut report_progress = |p: &ExportProgress| {
        let left = p.eta().map_or(String::new(), |eta| {
            format!(", {:.0} s left", eta.as_secs_f64())
        });
        bar.set(
            p.fraction() as f32,
            &format!("frame {} of {}{left}", p.rendered, p.frames),
        );
    };
    let mut renderer = Renderer::new(dem);
    let result = export(
        &mut renderer,
        &animation,
        &target,
        &cancel,
        &mut report_progress,
    );
    drop(bar);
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

/// What the animation starts from: a keyframe file, a scene file, or the DEM's default.
enum Start {
    Keyframes(PathBuf, KeyframeFile),
    Scene(Box<SceneFile>),
    Default,
}

impl Start {
    fn read(args: &AnimateArgs) -> Result<Start, Box<dyn std::error::Error>> {
        Ok(match (&args.keyframes, &args.scene) {
            (Some(path), _) => Start::Keyframes(path.clone(), KeyframeFile::read(path)?),
            (None, Some(path)) => Start::Scene(Box::new(SceneFile::read(path)?)),
            (None, None) => Start::Default,
        })
    }

    /// The DEM the file names, if any.
    fn dem(&self) -> Option<&DemSource> {
        match self {
            Start::Keyframes(_, file) => Some(&file.dem),
            Start::Scene(file) => Some(&file.dem),
            Start::Default => None,
        }
        .filter(|dem| !dem.paths.is_empty())
    }
}

/// The animation the arguments describe on `dem`; errors name the file or the flag.
fn animation(args: &AnimateArgs, start: Start, dem: &demray::Dem) -> Result<Animation, String> {
    let span = match &start {
        Start::Keyframes(_, file) => {
            let k = &file.keyframes;
            Some(k[k.len() - 1].time - k[0].time)
        }
        _ => None,
    };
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
    let overridden = |mut scene: Scene| {
        args.settings.apply(&mut scene)?;
        Ok::<_, String>(scene)
    };
    let mut animation = match start {
        Start::Keyframes(path, file) => {
            let keyframes = file
                .keyframes
                .into_iter()
                .map(|k| {
                    Ok(Keyframe {
                        time: k.time,
                        scene: overridden(k.scene)?,
                    })
                })
                .collect::<Result<_, String>>()?;
            Animation::through(keyframes, frames).map_err(|e| format!("{}: {e}", path.display()))?
        }
        Start::Scene(file) => {
            Animation::of_scene(overridden(file.scene)?, frames).map_err(|e| e.to_string())?
        }
        Start::Default => {
            Animation::of_scene(args.settings.scene_for(dem)?, frames).map_err(|e| e.to_string())?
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
