//! The export window: a file, a size and samples a pixel (by default the view's samples at
//! rest, so that the still is the picture the view converges to), Export, Cancel and "Copy as
//! command line", with the job's progress and outcome. The file chooser runs off the UI thread.

use std::path::PathBuf;

use eframe::egui::{self, Color32};

use super::app::{ViewerApp, file_name};
use super::controls::samples_slider;
use super::dialogs::PendingDialog;
use super::export::{ExportEvent, ExportJob, MAX_EXPORT_SIZE};
use demray::scene::Scene;
use demray::scene::flags::command_line;
use demray::stage::Stage;

/// The export dialog's state.
pub(super) struct ExportDialog {
    pub open: bool,
    pub path: String,
    pub size: [u32; 2],
    /// Samples a pixel along each side, where set here (None: the view's samples at rest).
    pub samples: Option<u32>,
    pub job: Option<ExportJob>,
    /// The file chooser, while it is open.
    browsing: Option<PendingDialog<PathBuf>>,
    /// The outcome of the last export, and whether it failed.
    message: Option<(String, bool)>,
    /// An existing file the export would replace, while the user is asked about it.
    asking_to_replace: Option<PathBuf>,
}

impl ExportDialog {
    pub fn new(path: String, size: [u32; 2]) -> ExportDialog {
        ExportDialog {
            open: false,
            path,
            size,
            samples: None,
            job: None,
            browsing: None,
            message: None,
            asking_to_replace: None,
        }
    }
}

impl ViewerApp {
    pub(super) fn export_window(&mut self, ctx: &egui::Context) {
        if let Some(job) = &mut self.export.job {
            let events: Vec<ExportEvent> = job.events().collect();
            for event in events {
                match event {
                    ExportEvent::Stage(stage) => job.stage = Some(stage),
                    ExportEvent::Finished(result) => {
                        self.export.message = Some(match result {
                            Ok(done) => (
                                format!(
                                    "Wrote {} and {} in {:.1} s",
                                    done.png.display(),
                                    done.sidecar.display(),
                                    done.ms / 1e3
                                ),
                                false,
                            ),
                            Err(e) => (e, true),
                        });
                        self.export.job = None;
                        break;
                    }
                }
            }
        }
        let mut open = self.export.open;
        egui::Window::new("Export still")
            .open(&mut open)
            .resizable(false)
            .show(ctx, |ui| self.export_contents(ui));
        self.export.open &= open;
    }

    fn export_contents(&mut self, ui: &mut egui::Ui) {
        let (Some(load), Some(source)) = (self.load.as_ref(), self.dem_source()) else {
            return;
        };
        let dialog = &mut self.export;
        if let Some(answer) = dialog.browsing.as_ref().and_then(PendingDialog::answer) {
            dialog.browsing = None;
            if let Some(path) = answer {
                dialog.path = path.display().to_string();
            }
        }
        ui.horizontal(|ui| {
            let label = ui.label("PNG file");
            ui.add(egui::TextEdit::singleline(&mut dialog.path).desired_width(260.0))
                .labelled_by(label.id);
            if ui
                .add_enabled(dialog.browsing.is_none(), egui::Button::new("Browse…"))
                .clicked()
            {
                dialog.browsing = Some(PendingDialog::save_png(ui.ctx()));
            }
        });
        ui.horizontal(|ui| {
            ui.label("Size");
            ui.add(
                egui::DragValue::new(&mut dialog.size[0])
                    .range(16..=MAX_EXPORT_SIZE[0])
                    .suffix(" px"),
            );
            ui.label("x");
            ui.add(
                egui::DragValue::new(&mut dialog.size[1])
                    .range(16..=MAX_EXPORT_SIZE[1])
                    .suffix(" px"),
            );
        });
        ui.horizontal(|ui| {
            for size in [[1920, 1080], [3840, 2160], MAX_EXPORT_SIZE, self.scene.size] {
                if ui
                    .small_button(format!("{} x {}", size[0], size[1]))
                    .clicked()
                {
                    dialog.size = size;
                }
            }
        });
        let mut samples = dialog.samples.unwrap_or(self.samples_at_rest);
        if ui
            .add(samples_slider(&mut samples, "Samples a pixel"))
            .on_hover_text(
                "N x N renders of the whole frame, each shifted within every pixel, averaged; \
                 by default the view's samples at rest, whose picture this is once converged",
            )
            .changed()
        {
            dialog.samples = Some(samples);
        }
        let png = PathBuf::from(dialog.path.trim());
        let scene = Scene {
            size: dialog.size,
            samples,
            ..self.scene.clone()
        };
        let command = command_line(&source, &scene, &png);
        if dialog.asking_to_replace.as_ref().is_some_and(|p| *p != png) {
            dialog.asking_to_replace = None; // the path changed since the question
        }
        let mut start = false;
        ui.horizontal(|ui| {
            let running = dialog.job.is_some();
            if ui
                .add_enabled(
                    !running && !dialog.path.trim().is_empty(),
                    egui::Button::new("Export"),
                )
                .clicked()
            {
                dialog.message = None;
                if png.exists() {
                    dialog.asking_to_replace = Some(png.clone());
                } else {
                    start = true;
                }
            }
            if ui.button("Copy as command line").clicked() {
                ui.ctx().copy_text(command.clone());
            }
            if let Some(job) = &dialog.job
                && ui.button("Cancel").clicked()
            {
                job.cancel();
            }
        });
        if dialog.asking_to_replace.is_some() {
            ui.horizontal(|ui| {
                ui.label(format!("{} exists.", file_name(&png)));
                if ui.button("Replace it").clicked() {
                    start = true;
                }
                if ui.button("Keep it").clicked() {
                    dialog.asking_to_replace = None;
                }
            });
        }
        if start {
            dialog.asking_to_replace = None;
            let job = ExportJob::start(
                load.sharing_load(),
                source.clone(),
                scene.clone(),
                png.clone(),
                ui.ctx().clone(),
            );
            dialog.job = Some(job);
        }
        if let Some(job) = &dialog.job {
            let stage = job.stage.unwrap_or(Stage::Surface);
            ui.add(
                egui::ProgressBar::new(stage.fraction())
                    .text(format!("{}: {}", file_name(&job.png), stage.name()))
                    .animate(true),
            );
        }
        if let Some((message, failed)) = &dialog.message {
            let colour = if *failed {
                Color32::from_rgb(255, 120, 110)
            } else {
                ui.visuals().text_color()
            };
            ui.colored_label(colour, message);
        }
        ui.add(egui::Label::new(egui::RichText::new(command).monospace().small()).wrap());
    }
}
