//! Exporting an animation: its frames rendered in order by one [`Renderer`], written by a
//! thread of their own to a video, a folder of PNGs, or both.
//!
//! - One renderer renders every frame, so each frame reuses every stage whose inputs did not
//!   change since the frame before (a sun-only animation keeps the mesh, the eye pass and the
//!   G-buffer; an orbit redraws them each frame).
//! - While the renderer works on frame k + 1, the writer thread encodes frame k; a queue of
//!   [`FRAMES_IN_FLIGHT`] frames between them bounds the memory held.
//! - The video is written to `NAME.partial` beside its name and renamed once whole, and each
//!   frame's PNG likewise; a cancelled or failed export (a full disk, a render error)
//!   removes what it wrote, so it leaves no partial file behind.
//! - A frames folder holds `frame_00000.png`, ... and beside each its scene file
//!   (`frame_00000.json`), from which `demray render --scene` makes the same still. A folder
//!   holding any other file is refused. The new frames are written into a folder of their
//!   own inside it, and only once the last is written are an earlier run's frames removed
//!   and the new ones moved into place: a cancelled or failed run leaves them as they were.
//! - `cancel` is polled between frames and within each render; `progress` hears after every
//!   frame how far the export has come.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, sync_channel};
use std::time::{Duration, Instant};

use super::timeline::Animation;
use super::video::{FrameWriter, VideoFormat, open_writer};
use crate::pipeline::shade::Image;
use crate::render::{RenderError, Renderer};
use crate::scene::Scene;
use crate::scene::file::{DemSource, SceneFile, SceneFileError};
use crate::stage::{Stage, StageTime};
use crate::support::cancel::Cancel;
use crate::support::output::{WriteError, save_png, stage};

/// Frames rendered but not yet written that the export holds at most.
pub const FRAMES_IN_FLIGHT: usize = 2;

/// The fastest and slowest frame rates accepted.
pub const FPS_RANGE: (f64, f64) = (0.01, 1000.0);

/// Where an animation goes.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportTarget {
    /// The video to write: `.mp4` (H.264) or `.png` / `.apng` (an animated PNG).
    pub video: Option<PathBuf>,
    /// A folder to write each frame to as a PNG, with its scene file beside it.
    pub frames_dir: Option<PathBuf>,
    /// The DEM that the frames' scene files name.
    pub dem: DemSource,
    /// Frames a second of the video.
    pub fps: f64,
}

/// How far an export has come.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExportProgress {
    pub rendered: usize,
    pub written: usize,
    pub frames: usize,
    pub elapsed: Duration,
}

impl ExportProgress {
    /// The share of the frames written, 0 to 1.
    pub fn fraction(&self) -> f64 {
        self.written as f64 / self.frames.max(1) as f64
    }

    /// The time left at the pace so far, once a frame has been written.
    pub fn eta(&self) -> Option<Duration> {
        (self.written > 0).then(|| {
            self.elapsed
                .mul_f64((self.frames - self.written) as f64 / self.written as f64)
        })
    }
}

/// How often a stage ran over an export, and its time in all.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageRuns {
    pub stage: Stage,
    pub ran: usize,
    pub ms: f64,
}

/// What an export did.
#[derive(Clone, Debug, PartialEq)]
pub struct ExportReport {
    pub frames: usize,
    pub size: [u32; 2],
    pub fps: f64,
    pub elapsed: Duration,
    /// Time spent rendering, and the writer thread's time spent encoding and writing.
    pub render: Duration,
    pub write: Duration,
    pub stages: Vec<StageRuns>,
}

impl ExportReport {
    /// Frames exported per second of the export's time.
    pub fn frames_per_second(&self) -> f64 {
        self.frames as f64 / self.elapsed.as_secs_f64().max(1e-9)
    }

    /// One JSON object: frames, size, the seconds spent, the frames per second, and each
    /// stage's runs and milliseconds.
    pub fn to_json(&self) -> serde_json::Value {
        let stages: serde_json::Map<String, serde_json::Value> = self
            .stages
            .iter()
            .map(|s| {
                let ms = (s.ms * 1000.0).round() / 1000.0;
                (
                    s.stage.name().to_owned(),
                    serde_json::json!({ "ran": s.ran, "ms": ms }),
                )
            })
            .collect();
        serde_json::json!({
            "frames": self.frames,
            "size": self.size,
            "fps": self.fps,
            "seconds": self.elapsed.as_secs_f64(),
            "frames_per_second": self.frames_per_second(),
            "render_seconds": self.render.as_secs_f64(),
            "write_seconds": self.write.as_secs_f64(),
            "stages": stages,
        })
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error("nothing to write: give a video file, a frames folder or both")]
    NothingToWrite,
    #[error("{0}: not a video this program writes (.mp4, or .png / .apng for an animated PNG)")]
    UnknownFormat(PathBuf),
    #[error("{path}: {problem}")]
    Unsupported { path: PathBuf, problem: String },
    #[error(
        "{dir} holds {file}, which is not a frame this program wrote: frames go into an empty \
         folder or one of earlier frames"
    )]
    NotAFramesFolder { dir: PathBuf, file: String },
    #[error("the frame rate must be from {} to {} frames a second, got {fps}", FPS_RANGE.0, FPS_RANGE.1)]
    FrameRate { fps: f64 },
    #[error("frame {frame}: {source}")]
    Render { frame: usize, source: RenderError },
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("the export was cancelled")]
    Cancelled,
}

/// The file name of frame `k` in a frames folder.
pub fn frame_file_name(k: usize) -> String {
    format!("frame_{k:05}.png")
}

/// Renders every frame of `animation` with `renderer` and writes them to `target`.
pub fn export(
    renderer: &mut Renderer,
    animation: &Animation,
    target: &ExportTarget,
    cancel: &Cancel,
    progress: &mut dyn FnMut(&ExportProgress),
) -> Result<ExportReport, ExportError> {
    let start = Instant::now();
    let plan = Plan::check(animation, target)?;
    let written = AtomicUsize::new(0);
    let (send, receive) = sync_channel::<RenderedFrame>(FRAMES_IN_FLIGHT);
    let mut render_time = Duration::ZERO;
    let mut stages: Vec<StageRuns> = Vec::new();
    let (rendered, write_result) = std::thread::scope(|scope| {
        let writer = scope.spawn(|| write_frames(receive, &plan, &written));
        let rendered = (|| {
            for index in 0..plan.frames {
                if cancel.is_cancelled() {
                    return Err(ExportError::Cancelled);
                }
                let scene = animation.scene_at_frame(index);
                let render_start = Instant::now();
                let frame = renderer
                    .render(&scene, cancel, &mut |_| {})
                    .map_err(|e| match e {
                        RenderError::Cancelled => ExportError::Cancelled,
                        source => ExportError::Render {
                            frame: index,
                            source,
                        },
                    })?;
                render_time += render_start.elapsed();
                count_stages(&mut stages, &frame.stats.stages);
                let image = frame.image;
                if send
                    .send(RenderedFrame {
                        index,
                        scene,
                        image,
                    })
                    .is_err()
                {
                    // The writer stopped: its error says why.
                    return Ok(());
                }
                progress(&ExportProgress {
                    rendered: index + 1,
                    written: written.load(Ordering::Relaxed),
                    frames: plan.frames,
                    elapsed: start.elapsed(),
                });
            }
            Ok(())
        })();
        drop(send);
        let write_result = writer
            .join()
            .unwrap_or_else(|panic| std::panic::resume_unwind(panic));
        (rendered, write_result)
    });
    rendered?;
    let write_time = write_result?;
    progress(&ExportProgress {
        rendered: plan.frames,
        written: plan.frames,
        frames: plan.frames,
        elapsed: start.elapsed(),
    });
    Ok(ExportReport {
        frames: plan.frames,
        size: animation.size(),
        fps: target.fps,
        elapsed: start.elapsed(),
        render: render_time,
        write: write_time,
        stages,
    })
}

fn count_stages(runs: &mut Vec<StageRuns>, frame: &[StageTime]) {
    for time in frame {
        let entry = match runs.iter_mut().position(|r| r.stage == time.stage) {
            Some(i) => &mut runs[i],
            None => {
                runs.push(StageRuns {
                    stage: time.stage,
                    ran: 0,
                    ms: 0.0,
                });
                runs.last_mut().expect("just pushed")
            }
        };
        entry.ran += time.ran as usize;
        entry.ms += time.ms;
    }
}

/// An export's outputs, checked before any frame is rendered.
struct Plan {
    video: Option<(PathBuf, VideoFormat)>,
    frames_dir: Option<PathBuf>,
    dem: DemSource,
    fps: f64,
    size: [u32; 2],
    frames: usize,
}

impl Plan {
    fn check(animation: &Animation, target: &ExportTarget) -> Result<Plan, ExportError> {
        if target.video.is_none() && target.frames_dir.is_none() {
            return Err(ExportError::NothingToWrite);
        }
        if !(FPS_RANGE.0..=FPS_RANGE.1).contains(&target.fps) {
            return Err(ExportError::FrameRate { fps: target.fps });
        }
        let size = animation.size();
        let video = match &target.video {
            None => None,
            Some(path) => {
                let format = VideoFormat::of_path(path)
                    .ok_or_else(|| ExportError::UnknownFormat(path.clone()))?;
                if let Some(problem) = format.size_problem(size) {
                    return Err(ExportError::Unsupported {
                        path: path.clone(),
                        problem,
                    });
                }
                Some((path.clone(), format))
            }
        };
        if let Some(dir) = &target.frames_dir {
            FrameSequence::check_folder(dir)?;
        }
        Ok(Plan {
            video,
            frames_dir: target.frames_dir.clone(),
            dem: target.dem.absolute(),
            fps: target.fps,
            size,
            frames: animation.frame_count(),
        })
    }
}

struct RenderedFrame {
    index: usize,
    scene: Scene,
    image: Image,
}

/// The writer thread: every frame to the video and the frames folder. Returns its busy time.
fn write_frames(
    frames: Receiver<RenderedFrame>,
    plan: &Plan,
    written: &AtomicUsize,
) -> Result<Duration, ExportError> {
    let sequence = match plan.frames_dir.as_deref() {
        Some(dir) => Some(FrameSequence::new(dir, &plan.dem)?),
        None => None,
    };
    let mut sink = Sink {
        frames,
        plan,
        written,
        sequence,
        frame_error: None,
        busy: Duration::ZERO,
    };
    let result = match &plan.video {
        Some((path, format)) => stage(path, |out| {
            let video = open_writer(*format, out, plan.size, plan.frames, plan.fps)?;
            sink.pump(Some(video))
        })
        .map(Some)
        .map_err(ExportError::Write),
        None => sink.pump(None).map(|()| None).map_err(|reason| {
            ExportError::Write(WriteError {
                path: plan.frames_dir.clone().unwrap_or_default(),
                reason,
            })
        }),
    };
    // A frame file's own error names that file, not the video.
    let video = sink.frame_error.take().map_or(result, Err)?;
    // Every frame is written: only now are earlier files replaced.
    if let Some(video) = video {
        video.commit()?;
    }
    if let Some(sequence) = sink.sequence.take() {
        sequence.put_in_place()?;
    }
    Ok(sink.busy)
}

struct Sink<'a> {
    frames: Receiver<RenderedFrame>,
    plan: &'a Plan,
    written: &'a AtomicUsize,
    sequence: Option<FrameSequence>,
    frame_error: Option<ExportError>,
    busy: Duration,
}

impl Sink<'_> {
    /// Writes every frame that arrives; an error if any write failed or the frames stopped
    /// before the last (a cancelled or failed render), so that nothing is kept.
    fn pump(&mut self, mut video: Option<Box<dyn FrameWriter + '_>>) -> Result<(), String> {
        let mut received = 0;
        for frame in self.frames.iter() {
            let start = Instant::now();
            if let Some(video) = &mut video {
                video.write_frame(&frame.image)?;
            }
            if let Some(sequence) = &mut self.sequence
                && let Err(e) = sequence.write(&frame)
            {
                let reason = e.to_string();
                self.frame_error = Some(e);
                return Err(reason);
            }
            self.busy += start.elapsed();
            received += 1;
            self.written.fetch_add(1, Ordering::Relaxed);
        }
        if received < self.plan.frames {
            return Err("the export stopped before its last frame".into());
        }
        let start = Instant::now();
        if let Some(video) = video {
            video.finish()?;
        }
        self.busy += start.elapsed();
        Ok(())
    }
}

/// The frames of a run, written into a folder of their own inside the frames folder and put
/// in place by [`FrameSequence::put_in_place`]; dropped before that, they are removed and the
/// earlier run's frames stay as they were.
struct FrameSequence {
    dir: PathBuf,
    staging: PathBuf,
    dem: DemSource,
    placed: bool,
}

/// The prefix of the folder a run's frames are written into, inside the frames folder.
const STAGING_PREFIX: &str = ".demray-frames-";

/// Whether `name` is one of the files a frames folder holds: a frame, its scene file, or the
/// folder of a run that was stopped before it could clean up.
fn is_frames_folder_entry(name: &str) -> bool {
    let frame = name
        .strip_prefix("frame_")
        .and_then(|rest| {
            rest.strip_suffix(".png")
                .or_else(|| rest.strip_suffix(".json"))
        })
        .is_some_and(|k| !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()));
    frame || name.starts_with(STAGING_PREFIX)
}

impl FrameSequence {
    /// Refuses a folder that holds anything but frames; a folder not there yet is fine.
    fn check_folder(dir: &Path) -> Result<(), ExportError> {
        let entries = match std::fs::read_dir(dir) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(WriteError::new(dir, e).into()),
            Ok(entries) => entries,
        };
        for entry in entries {
            let name = entry.map_err(|e| WriteError::new(dir, e))?.file_name();
            let name = name.to_string_lossy();
            if !is_frames_folder_entry(&name) {
                return Err(ExportError::NotAFramesFolder {
                    dir: dir.to_owned(),
                    file: name.into_owned(),
                });
            }
        }
        Ok(())
    }

    fn new(dir: &Path, dem: &DemSource) -> Result<FrameSequence, ExportError> {
        let staging = dir.join(format!("{STAGING_PREFIX}{}", std::process::id()));
        std::fs::create_dir_all(&staging).map_err(|e| WriteError::new(&staging, e))?;
        Ok(FrameSequence {
            dir: dir.to_owned(),
            staging,
            dem: dem.clone(),
            placed: false,
        })
    }

    fn write(&mut self, frame: &RenderedFrame) -> Result<(), ExportError> {
        let name = frame_file_name(frame.index);
        let png = self.staging.join(&name);
        save_png(&frame.image, &png)?;
        let scene = png.with_extension("json");
        let file = SceneFile::new(self.dem.clone(), frame.scene.clone());
        let extra = [("image".to_owned(), serde_json::Value::from(name))];
        file.write(&scene, extra.into_iter().collect())
            .map_err(|e| match e {
                SceneFileError::Write(e) => ExportError::Write(e),
                other => ExportError::Write(WriteError {
                    path: scene.clone(),
                    reason: other.to_string(),
                }),
            })
    }

    /// Removes the earlier run's frames (and what stopped runs left), then moves this run's
    /// frames into the folder.
    fn put_in_place(mut self) -> Result<(), ExportError> {
        let failed = |path: &Path, e: std::io::Error| ExportError::from(WriteError::new(path, e));
        for entry in std::fs::read_dir(&self.dir).map_err(|e| failed(&self.dir, e))? {
            let path = entry.map_err(|e| failed(&self.dir, e))?.path();
            if path == self.staging {
                continue;
            }
            let removed = if path.is_dir() {
                std::fs::remove_dir_all(&path)
            } else {
                std::fs::remove_file(&path)
            };
            removed.map_err(|e| failed(&path, e))?;
        }
        for entry in std::fs::read_dir(&self.staging).map_err(|e| failed(&self.staging, e))? {
            let from = entry.map_err(|e| failed(&self.staging, e))?.path();
            let to = self
                .dir
                .join(from.file_name().expect("a folder entry has a name"));
            std::fs::rename(&from, &to).map_err(|e| failed(&to, e))?;
        }
        self.placed = true;
        std::fs::remove_dir(&self.staging).map_err(|e| failed(&self.staging, e))
    }
}

impl Drop for FrameSequence {
    fn drop(&mut self) {
        if !self.placed {
            let _ = std::fs::remove_dir_all(&self.staging);
        }
    }
}
