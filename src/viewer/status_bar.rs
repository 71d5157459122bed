//! The status bar: the open DEM, the newest render's stage times (or "reused"), how far it is
//! refined at rest, its counts, the interface's own frame time, and a progress bar while work
//! runs.

use std::time::Instant;

use eframe::egui;

use super::ViewMode;
use super::app::ViewerApp;
use super::worker::Quality;
use demray::stage::Stage;

/// How long the interface takes, to show that rendering never holds it up.
#[derive(Clone, Copy, Debug, Default)]
pub struct FrameTimes {
    /// Milliseconds of interface code in the last frame.
    pub ui_ms: f64,
    /// The most interface milliseconds in one frame since the newest request was posted.
    pub worst_ui_ms: f64,
    /// The longest wait between two frames while work was outstanding, since that request.
    pub worst_gap_ms: f64,
    last_frame: Option<Instant>,
    was_busy: bool,
}

impl FrameTimes {
    /// Records a frame that began at `start`; `busy` says whether work is outstanding.
    pub(super) fn record(&mut self, start: Instant, busy: bool) {
        self.ui_ms = start.elapsed().as_secs_f64() * 1e3;
        if busy {
            self.worst_ui_ms = self.worst_ui_ms.max(self.ui_ms);
            if let (Some(last), true) = (self.last_frame, self.was_busy) {
                self.worst_gap_ms = self.worst_gap_ms.max((start - last).as_secs_f64() * 1e3);
            }
        }
        self.last_frame = Some(start);
        self.was_busy = busy;
    }
}

impl ViewerApp {
    pub(super) fn status_bar(&mut self, ui: &mut egui::Ui) {
        // Each row on one line, scrolled sideways where it is longer than the window: rows
        // that wrapped would make the bar's height, and so the picture's place, depend on how
        // many digits the timings have.
        one_line(ui, "status: terrain", |ui| {
            match &self.dem {
                Some((dem, files)) => {
                    ui.strong(files.name());
                    ui.label(format!(
                        "{} x {} cells, cell {:.1} x {:.1} m",
                        dem.width, dem.height, dem.cell_size[0], dem.cell_size[1]
                    ));
                    if self.coarse {
                        ui.label("(a coarse copy: the full grid is not loaded)");
                    }
                }
                None => {
                    ui.label("No terrain");
                }
            }
            if let Some(files) = &self.loading {
                ui.separator();
                ui.spinner();
                ui.label(format!("opening {}", files.name()));
            }
            // What is under way and how far the picture at rest is refined come first, where
            // a narrow window still shows them.
            self.refinement_and_progress(ui);
            ui.separator();
            let f = &self.frames;
            let painter = if self.painted_on_cpu {
                " (painted by the CPU: ten frames a second while rendering)"
            } else {
                ""
            };
            ui.label(format!(
                "UI {:.1} ms a frame; while rendering at most {:.1} ms, {:.0} ms between \
                 frames{painter}",
                f.ui_ms, f.worst_ui_ms, f.worst_gap_ms
            ));
        });
        one_line(ui, "status: render", |ui| {
            if let (ViewMode::Map, Some(map)) = (self.mode, &self.map_shown) {
                let spacing = |cells: f64| {
                    if cells == 1.0 {
                        "one pixel per cell".to_string()
                    } else {
                        format!("a pixel every {cells:.1} cells")
                    }
                };
                ui.label(format!(
                    "map {} x {} ({}, cast shadows by the sun sweep) in {:.0} ms",
                    map.image.width,
                    map.image.height,
                    spacing(map.cells_per_pixel),
                    map.ms
                ));
                let window = self.map_detail.as_ref().filter(|d| d.view == map.view);
                if let Some(d) = window {
                    ui.label(format!(
                        "· the part in view {} x {} ({}) in {:.0} ms",
                        d.image.width,
                        d.image.height,
                        spacing(d.cells_per_pixel),
                        d.ms
                    ));
                }
            } else if let Some(shown) = &self.shown {
                let s = &shown.stats;
                let kind = if shown.quality == Quality::Preview {
                    "preview"
                } else {
                    "render"
                };
                let why_not = self
                    .backend_drawing
                    .as_ref()
                    .and_then(|(_, why)| why.clone());
                ui.label(format!(
                    "{kind} {} x {} in {:.0} ms on the {}:",
                    s.width, s.height, s.total_ms, s.backend
                ))
                .on_hover_text(why_not.map_or(String::new(), |why| format!("not the GPU: {why}")));
                for (stage, ms) in &s.gpu_ms {
                    ui.label(format!("({} {ms:.0} ms on the GPU's clock)", stage.name()))
                        .on_hover_text("The adapter's own time in the pass (timestamp queries)");
                }
                if let Some(why) = &s.gpu_refused {
                    ui.label(format!("(the GPU failed: {why})"));
                }
                for stage in &s.stages {
                    let text = if stage.ran {
                        egui::RichText::new(format!("{} {:.0} ms", stage.stage.name(), stage.ms))
                            .strong()
                    } else {
                        egui::RichText::new(format!("{} reused", stage.stage.name())).weak()
                    };
                    ui.label(text);
                }
                ui.separator();
                let flagged = if s.lit > 0 {
                    format!(", {} flagged lit", s.lit)
                } else {
                    String::new()
                };
                // A preview's precision is lowered on purpose; a full render's only to fit.
                let lowered = if s.rays_meet_samples {
                    format!(
                        " (the sun's sweep at precision {:.2}; rays from the eye meet the samples)",
                        s.precision
                    )
                } else if shown.quality == Quality::Full && s.precision < self.scene.precision {
                    format!(
                        " at precision {:.2} (the most the vertex budget allows)",
                        s.precision
                    )
                } else {
                    String::new()
                };
                // Rays from the eye draw no triangles.
                let drawn = if s.rays_meet_samples {
                    String::new()
                } else {
                    format!(", {} drawn", s.drawn)
                };
                ui.label(format!(
                    "{} triangles{lowered}{drawn}{flagged}; {:.0} % of the terrain in the light",
                    s.triangles,
                    100.0 * s.lit_pixels as f64 / s.terrain_pixels.max(1) as f64
                ));
                ui.separator();
                const GIB: f64 = (1u64 << 30) as f64;
                ui.label(format!(
                    "memory {:.2} of {:.1} GiB",
                    s.memory.total() as f64 / GIB,
                    s.memory.budget as f64 / GIB
                ))
                .on_hover_text(
                    "What the DEM and the cached stages hold (the surface, the mesh, the \
                     pyramid, the G-buffer, ...), against the memory budget a DEM's load is \
                     checked against: half the machine's memory",
                );
                if s.memory.gpu > 0 {
                    ui.label(format!("GPU {:.2} GiB", s.memory.gpu as f64 / GIB))
                        .on_hover_text("The mesh in the GPU's memory, kept between frames");
                }
            }
        });
    }

    /// How far the picture at rest is refined, and a progress bar while work runs.
    fn refinement_and_progress(&mut self, ui: &mut egui::Ui) {
        if let Some(r) = self
            .shown
            .as_ref()
            .and_then(|shown| shown.refinement)
            .filter(|r| r.samples > 0 && self.mode == ViewMode::ThreeD)
        {
            ui.separator();
            ui.label(if r.converged() {
                let n = r.of.isqrt();
                format!("converged, {n} x {n} samples")
            } else {
                format!("sample {} of {}", r.samples, r.of)
            });
        }
        if self.is_busy() {
            ui.separator();
            let stage = self.stage.unwrap_or(Stage::Surface);
            let refining = self.refining();
            let (label, fraction) = match (self.loading.as_ref(), self.stage, self.mode) {
                (Some(_), ..) if self.read_fraction < 1.0 => {
                    ("reading the file", self.read_fraction)
                }
                (Some(_), ..) => ("fitting the surface", 1.0),
                // The map reports no stages: it is shading until it is shown.
                (None, None, ViewMode::Map) => ("shading the map", 0.5),
                // Samples report no stages: the picture is refined until it converges.
                (None, None, ViewMode::ThreeD) if let Some(r) = refining => {
                    ("refining at rest", r.samples as f32 / r.of as f32)
                }
                (None, ..) => (stage.name(), stage.fraction()),
            };
            ui.add(
                egui::ProgressBar::new(fraction)
                    .desired_width(180.0)
                    .text(label)
                    .animate(true),
            );
            if self.loading.is_some() && ui.button("Cancel").clicked() {
                self.cancel_load();
            }
        }
    }
}

/// A row of the status bar: one line, scrolled sideways where it does not fit.
fn one_line(ui: &mut egui::Ui, id: &str, row: impl FnOnce(&mut egui::Ui)) {
    egui::ScrollArea::horizontal()
        .id_salt(id)
        .show(ui, |ui| ui.horizontal(row));
}
