//! The Animation panel: keyframes taken from the current view and light, listed to jump to
//! or delete, a preview that plays the path at preview size, and an export that renders the
//! frames on a thread of its own, with progress, the time left and Cancel.
//!
//! The keyframes are kept with the settings, and an export writes them beside the video as
//! the keyframe file `demray animate --keyframes` reads.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};
use std::time::Instant;

use eframe::egui::{self, Color32};

use super::app::{ViewerApp, file_name};
use demray::animation::keyframes::{KEYFRAME_FILE_VERSION, KeyframeFile};
use demray::animation::{Animation, ExportProgress, ExportTarget, Keyframe, export};
use demray::render::Renderer;
use demray::scene::Light;
use demray::scene::file::DemSource;
use demray::support::cancel::Cancel;

/// What the panel keeps, between frames and (the keyframes and export settings) between runs.
pub(super) struct AnimationPanel {
    pub keyframes: Vec<Keyframe>,
    /// Seconds from one keyframe to the next one added.
    pub spacing_s: f64,
    pub path: String,
    pub size: [u32; 2],
    pub fps: f64,
    /// The path being played and when it started.
    playing: Option<(Animation, Instant)>,
    job: Option<AnimationJob>,
    /// The outcome of the last export, and whether it failed.
    message: Option<(String, bool)>,
}

/// Frames a second of the preview's clock (the renders come as fast as they can).
const PREVIEW_FRAMES: usize = 240;

impl AnimationPanel {
    pub fn new(keyframes: Vec<Keyframe>, path: String) -> AnimationPanel {
        AnimationPanel {
            keyframes,
            spacing_s: 2.0,
            path,
            size: [1280, 720],
            fps: 24.0,
            playing: None,
            job: None,
            message: None,
        }
    }

    /// Whether the preview is playing or an export runs.
    pub fn is_busy(&self) -> bool {
        self.playing.is_some() || self.job.is_some()
    }

    pub fn is_playing(&self) -> bool {
        self.playing.is_some()
    }

    /// The keyframes' animation at `size`, `frames` frames long.
    fn animation(&self, size: [u32; 2], frames: usize) -> Result<Animation, String> {
        let keyframes = self
            .keyframes
            .iter()
            .map(|k| Keyframe {
                time: k.time,
                scene: demray::scene::Scene {
                    size,
                    ..k.scene.clone()
                },
            })
            .collect();
        Animation::through(keyframes, frames).map_err(|e| e.to_string())
    }

    /// Seconds from the first keyframe to the last.
    fn duration_s(&self) -> f64 {
        match (self.keyframes.first(), self.keyframes.last()) {
            (Some(a), Some(b)) => b.time - a.time,
            _ => 0.0,
        }
    }
}

/// What an animation export reports.
enum JobEvent {
    Progress(ExportProgress),
    Finished(Result<String, String>),
}

/// An animation export running in the background.
struct AnimationJob {
    video: PathBuf,
    progress: Option<ExportProgress>,
    cancel: Cancel,
    events: Receiver<JobEvent>,
}

impl AnimationJob {
    /// Renders `animation` with `renderer`, which shares the viewer's load.
    fn start(
        mut renderer: Renderer,
        animation: Animation,
        target: ExportTarget,
        keyframes: KeyframeFile,
        wake: egui::Context,
    ) -> AnimationJob {
        let cancel = Cancel::new();
        let (tx, events) = channel();
        let video = target.video.clone().unwrap_or_default();
        let thread_cancel = cancel.clone();
        std::thread::spawn(move || {
            let send = |e: JobEvent| {
                let _ = tx.send(e);
                wake.request_repaint();
            };
            let result = export(
                &mut renderer,
                &animation,
                &target,
                &thread_cancel,
                &mut |p| send(JobEvent::Progress(*p)),
            )
            .map_err(|e| e.to_string())
            .and_then(|report| {
                let path = keyframe_path(target.video.as_deref().unwrap_or(Path::new("")));
                keyframes.write(&path).map_err(|e| e.to_string())?;
                Ok(format!(
                    "Wrote {} frames ({:.1} frames a second) and {}",
                    report.frames,
                    report.frames_per_second(),
                    path.display()
                ))
            });
            send(JobEvent::Finished(result));
        });
        AnimationJob {
            video,
            progress: None,
            cancel,
            events,
        }
    }
}

/// The keyframe file written beside `video`.
pub fn keyframe_path(video: &Path) -> PathBuf {
    video.with_extension("keyframes.json")
}

impl ViewerApp {
    /// Moves the scene along the path while the preview plays.
    pub(super) fn play_animation(&mut self) {
        let Some((animation, start)) = &self.animation.playing else {
            return;
        };
        let duration = self.animation.duration_s().max(1e-3);
        let fraction = start.elapsed().as_secs_f64() / duration;
        let size = self.scene.size;
        self.scene = demray::scene::Scene {
            size,
            ..animation.scene_at(fraction.min(1.0))
        };
        if fraction >= 1.0 {
            self.animation.playing = None;
        }
    }

    pub(super) fn animation_controls(&mut self, ui: &mut egui::Ui) {
        self.animation_events();
        let load = self.load.as_ref().map(Renderer::sharing_load);
        let source = self.dem_source();
        egui::CollapsingHeader::new("Animation")
            .default_open(false)
            .show(ui, |ui| {
                let panel = &mut self.animation;
                ui.horizontal(|ui| {
                    if ui.button("Add keyframe").clicked() {
                        let time = panel
                            .keyframes
                            .last()
                            .map_or(0.0, |k| k.time + panel.spacing_s);
                        panel.keyframes.push(Keyframe {
                            time,
                            scene: self.scene.clone(),
                        });
                    }
                    ui.add(
                        egui::DragValue::new(&mut panel.spacing_s)
                            .range(0.1..=600.0)
                            .speed(0.1)
                            .suffix(" s apart"),
                    );
                });
                let mut jump = None;
                let mut delete = None;
                for (k, key) in panel.keyframes.iter().enumerate() {
                    ui.horizontal(|ui| {
                        ui.label(format!(
                            "{}. {:.1} s, {}",
                            k + 1,
                            key.time,
                            light_text(&key.scene.light)
                        ));
                        if ui.small_button(format!("Go to {}", k + 1)).clicked() {
                            jump = Some(k);
                        }
                        if ui.small_button(format!("Delete {}", k + 1)).clicked() {
                            delete = Some(k);
                        }
                    });
                }
                if let Some(k) = jump {
                    self.scene = panel.keyframes[k].scene.clone();
                }
                if let Some(k) = delete {
                    panel.keyframes.remove(k);
                }
                let enough = panel.keyframes.len() >= 2;
                if panel.keyframes.is_empty() {
                    ui.label("Add keyframes from the view and light you set.");
                }
                ui.horizontal(|ui| {
                    if panel.playing.is_some() {
                        if ui.button("Stop").clicked() {
                            panel.playing = None;
                        }
                    } else if ui
                        .add_enabled(enough, egui::Button::new("Play preview"))
                        .clicked()
                    {
                        match panel.animation(self.scene.size, PREVIEW_FRAMES) {
                            Ok(animation) => panel.playing = Some((animation, Instant::now())),
                            Err(e) => panel.message = Some((e, true)),
                        }
                    }
                });
                ui.separator();
                ui.horizontal(|ui| {
                    let label = ui.label("Video file");
                    ui.add(egui::TextEdit::singleline(&mut panel.path).desired_width(180.0))
                        .labelled_by(label.id);
                });
                ui.horizontal(|ui| {
                    let label = ui.label("Video width");
                    ui.add(
                        egui::DragValue::new(&mut panel.size[0])
                            .range(16..=3840)
                            .suffix(" px"),
                    )
                    .labelled_by(label.id);
                    let label = ui.label("height");
                    ui.add(
                        egui::DragValue::new(&mut panel.size[1])
                            .range(16..=2160)
                            .suffix(" px"),
                    )
                    .labelled_by(label.id);
                });
                ui.horizontal(|ui| {
                    let label = ui.label("Frames a second");
                    ui.add(egui::DragValue::new(&mut panel.fps).range(1.0..=120.0))
                        .labelled_by(label.id);
                });
                let frames = (panel.duration_s() * panel.fps).round().max(1.0) as usize;
                ui.label(format!(
                    "{frames} frames, {:.1} s (.mp4: H.264; .png: an animated PNG)",
                    panel.duration_s()
                ));
                ui.horizontal(|ui| {
                    let running = panel.job.is_some();
                    if ui
                        .add_enabled(enough && !running, egui::Button::new("Export animation"))
                        .clicked()
                    {
                        panel.message = None;
                        let video = PathBuf::from(panel.path.trim());
                        match (panel.animation(panel.size, frames), source.clone(), load) {
                            (Ok(animation), Some(source), Some(renderer)) => {
                                let keyframes = KeyframeFile {
                                    version: KEYFRAME_FILE_VERSION,
                                    dem: source.absolute(),
                                    keyframes: panel.keyframes.clone(),
                                };
                                let target = ExportTarget {
                                    video: Some(video),
                                    frames_dir: None,
                                    dem: DemSource { ..source },
                                    fps: panel.fps,
                                };
                                panel.job = Some(AnimationJob::start(
                                    renderer,
                                    animation,
                                    target,
                                    keyframes,
                                    ui.ctx().clone(),
                                ));
                            }
                            (Err(e), _, _) => panel.message = Some((e, true)),
                            _ => {}
                        }
                    }
                    if let Some(job) = &panel.job
                        && ui.button("Cancel animation").clicked()
                    {
                        job.cancel.cancel();
                    }
                });
                if let Some(job) = &panel.job {
                    let (fraction, text) = match job.progress {
                        Some(p) => (
                            p.fraction() as f32,
                            match p.eta() {
                                Some(eta) => format!(
                                    "{}: frame {} of {}, {:.0} s left",
                                    file_name(&job.video),
                                    p.written,
                                    p.frames,
                                    eta.as_secs_f64()
                                ),
                                None => format!("{}: starting", file_name(&job.video)),
                            },
                        ),
                        None => (0.0, format!("{}: starting", file_name(&job.video))),
                    };
                    ui.add(egui::ProgressBar::new(fraction).text(text).animate(true));
                }
                if let Some((message, failed)) = &panel.message {
                    let colour = if *failed {
                        Color32::from_rgb(255, 120, 110)
                    } else {
                        ui.visuals().text_color()
                    };
                    ui.colored_label(colour, message);
                }
            });
    }

    /// Picks up what the export thread reported.
    fn animation_events(&mut self) {
        let panel = &mut self.animation;
        let Some(job) = &mut panel.job else { return };
        let events: Vec<JobEvent> = job.events.try_iter().collect();
        for event in events {
            match event {
                JobEvent::Progress(p) => job.progress = Some(p),
                JobEvent::Finished(result) => {
                    panel.message = Some(match result {
                        Ok(done) => (done, false),
                        Err(e) => (e, true),
                    });
                    panel.job = None;
                    return;
                }
            }
        }
    }
}

/// A keyframe's light, briefly.
fn light_text(light: &Light) -> String {
    match light {
        Light::Sun { azimuth, altitude } => format!("sun {azimuth:.0}°/{altitude:.0}°"),
        Light::Point { position } => format!(
            "light at {:.0}, {:.0}, {:.0} m",
            position[0], position[1], position[2]
        ),
    }
}
