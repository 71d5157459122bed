//! The desktop viewer: an eframe (wgpu) window with the latest render in a central panel,
//! the scene's controls beside it, a status bar beneath, and File > Open / Export.
//!
//! The app never renders: it posts each change of the scene to the [`worker`] and draws
//! whatever finished image is newest. While a control or the image is being dragged it asks
//! for quick previews, and for the full render once the drag ends. Dropping a file anywhere
//! opens it; a file that cannot be opened is reported and the previous terrain stays.

pub mod controls;
pub mod export;
pub mod worker;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use eframe::egui::{self, Color32, Rect, Sense, TextureHandle, Vec2};
use serde::{Deserialize, Serialize};

use crate::dem::Dem;
use crate::dem::format::LoadOptions;
use crate::map::{MapSettings, MapShadows};
use crate::renderer::{Stage, Stats};
use crate::scene::{Light, Scene};
use crate::shade::Image;
use export::{DemFile, ExportEvent, ExportJob, MAX_EXPORT_SIZE};
use worker::{Quality, Reply, Worker};

/// How many recently opened files the File menu lists.
const RECENT_FILES: usize = 8;

/// What is kept between runs.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
struct Settings {
    /// The DEM open at exit and the scene set for it.
    dem: Option<PathBuf>,
    heightmap: Option<Heightmap>,
    scene: Option<Scene>,
    recent: Vec<PathBuf>,
    export_size: Option<[u32; 2]>,
    export_path: Option<PathBuf>,
}

/// The scale of a DEM file that has none of its own: a PNG heightmap, a plain TIFF.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Heightmap {
    /// Metres per raw unit of a greyscale PNG.
    pub metres_per_unit: f64,
    /// Metres between neighbouring samples.
    pub metres_per_sample: f64,
}

impl Default for Heightmap {
    fn default() -> Self {
        let options = LoadOptions::default();
        Heightmap {
            metres_per_unit: options.png_vertical_scale,
            metres_per_sample: options.png_cell_size,
        }
    }
}

impl Heightmap {
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions {
            png_vertical_scale: self.metres_per_unit,
            png_cell_size: self.metres_per_sample,
            ..LoadOptions::default()
        }
    }

    /// Whether `dem` was read at a heightmap scale: it came without one of its own.
    pub fn needed_by(dem: &Dem) -> bool {
        dem.format.starts_with("PNG") || (dem.georef.is_none() && dem.format.contains("TIFF"))
    }
}

/// Zoom and pan of the image in the central panel (a view of the picture, not of the scene).
#[derive(Clone, Copy, Debug)]
struct ImageView {
    zoom: f32,
    pan: Vec2,
}

impl Default for ImageView {
    fn default() -> Self {
        ImageView {
            zoom: 1.0,
            pan: Vec2::ZERO,
        }
    }
}

/// The export dialog's state.
struct ExportDialog {
    open: bool,
    path: String,
    size: [u32; 2],
    job: Option<ExportJob>,
    /// The outcome of the last export, and whether it failed.
    message: Option<(String, bool)>,
}

/// The newest render shown in the central panel.
struct Shown {
    texture: TextureHandle,
    image: Image,
    stats: Stats,
    quality: Quality,
}

/// What the central panel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewMode {
    /// The perspective view of the scene.
    ThreeD,
    /// The map seen straight down, one pixel per cell, lit by the same sun.
    Map,
}

/// The newest map shown: its texture, size and how long it took.
struct MapShown {
    texture: TextureHandle,
    size: [u32; 2],
    ms: f64,
}

pub struct ViewerApp {
    worker: Worker,
    mode: ViewMode,
    map_shown: Option<MapShown>,
    /// The map settings last asked for.
    requested_map: Option<MapSettings>,
    dem: Option<(Arc<Dem>, PathBuf)>,
    scene: Scene,
    /// A scene kept from the last run, used when its DEM finishes loading.
    restore: Option<(PathBuf, Scene)>,
    /// The file being loaded.
    loading: Option<PathBuf>,
    /// How much of the file being loaded has been read (0 to 1).
    read_fraction: f32,
    /// The scene and quality last posted to the worker, and its generation.
    requested: Option<(Scene, Quality)>,
    requested_generation: u64,
    /// The generation of the newest reply (image or failure) received.
    answered_generation: u64,
    stage: Option<Stage>,
    shown: Option<Shown>,
    error: Option<String>,
    recent: Vec<PathBuf>,
    view: ImageView,
    export: ExportDialog,
    frames: FrameTimes,
    /// The scale files without one of their own are read at, and the one being edited.
    heightmap: Heightmap,
    heightmap_edit: Heightmap,
    /// Whether the window is painted by a CPU (Mesa's lavapipe, say) rather than a GPU.
    painted_on_cpu: bool,
}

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

impl ViewerApp {
    /// The app, with `dem` (or the one open at the last exit, or the bundled DEM) loading.
    pub fn new(
        cc: &eframe::CreationContext<'_>,
        dem: Option<PathBuf>,
        bundled: PathBuf,
    ) -> ViewerApp {
        ViewerApp::with_storage(cc, cc.storage, dem, None, bundled)
    }

    /// As [`ViewerApp::new`], with the settings of the last exit read from `storage`, and
    /// files without a scale of their own read at `heightmap` (default: the last one used).
    pub fn with_storage(
        cc: &eframe::CreationContext<'_>,
        storage: Option<&dyn eframe::Storage>,
        dem: Option<PathBuf>,
        heightmap: Option<Heightmap>,
        bundled: PathBuf,
    ) -> ViewerApp {
        let settings: Settings = storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
            .unwrap_or_default();
        let heightmap = heightmap.or(settings.heightmap).unwrap_or_default();
        let path = dem
            .or_else(|| settings.dem.clone().filter(|p| p.exists()))
            .unwrap_or(bundled);
        let mut app = ViewerApp {
            worker: Worker::spawn(cc.egui_ctx.clone()),
            dem: None,
            scene: settings.scene.clone().unwrap_or_default(),
            restore: settings.dem.clone().zip(settings.scene.clone()),
            loading: None,
            read_fraction: 0.0,
            requested: None,
            requested_generation: 0,
            answered_generation: 0,
            stage: None,
            shown: None,
            mode: ViewMode::ThreeD,
            map_shown: None,
            requested_map: None,
            error: None,
            recent: settings.recent.clone(),
            view: ImageView::default(),
            export: ExportDialog {
                open: false,
                path: settings
                    .export_path
                    .map(|p| p.display().to_string())
                    .unwrap_or_else(|| "demray.png".into()),
                size: settings.export_size.unwrap_or([3840, 2160]),
                job: None,
                message: None,
            },
            frames: FrameTimes::default(),
            heightmap,
            heightmap_edit: heightmap,
            painted_on_cpu: cc
                .wgpu_render_state
                .as_ref()
                .is_none_or(|state| state.adapter.get_info().device_type == wgpu::DeviceType::Cpu),
        };
        app.open(path);
        app
    }

    /// Starts loading `path`; the current terrain stays until it has loaded.
    pub fn open(&mut self, path: PathBuf) {
        self.loading = Some(path.clone());
        self.read_fraction = 0.0;
        self.worker.open(path, self.heightmap.load_options());
    }

    /// The open DEM's file, with the scale it was read at if it has none of its own.
    fn dem_file(&self) -> Option<DemFile> {
        let (dem, path) = self.dem.as_ref()?;
        Some(DemFile {
            path: path.clone(),
            heightmap: Heightmap::needed_by(dem).then_some(self.heightmap),
        })
    }

    /// The heightmap scale in use, and the controls that change it and read the file again.
    fn heightmap_controls(&mut self, ui: &mut egui::Ui, dem: &Dem) {
        if !Heightmap::needed_by(dem) {
            return;
        }
        egui::CollapsingHeader::new("Heightmap scale")
            .default_open(true)
            .show(ui, |ui| {
                ui.label("This file has no scale of its own.");
                let edit = &mut self.heightmap_edit;
                for (value, name, range, speed) in [
                    (
                        &mut edit.metres_per_unit,
                        "Metres per unit",
                        1e-6..=1e4,
                        0.01,
                    ),
                    (
                        &mut edit.metres_per_sample,
                        "Metres between samples",
                        1e-3..=1e6,
                        1.0,
                    ),
                ] {
                    ui.horizontal(|ui| {
                        let response = ui.add(
                            egui::DragValue::new(value)
                                .range(range)
                                .speed(speed)
                                .suffix(" m"),
                        );
                        // Named as the label beside it says, for screen readers.
                        let value = *value;
                        response.widget_info(|| egui::WidgetInfo {
                            label: Some(name.to_owned()),
                            ..egui::WidgetInfo::drag_value(true, value)
                        });
                        ui.label(name);
                    });
                }
                let changed = *edit != self.heightmap;
                ui.horizontal(|ui| {
                    if ui
                        .add_enabled(changed, egui::Button::new("Read again"))
                        .clicked()
                        && let Some((_, path)) = self.dem.clone()
                    {
                        self.heightmap = self.heightmap_edit;
                        self.open(path);
                    }
                    if ui.button("Reset").clicked() {
                        self.heightmap_edit = Heightmap::default();
                    }
                });
            });
    }

    /// True while a file loads, a render is outstanding, or an export runs.
    pub fn is_busy(&self) -> bool {
        self.loading.is_some()
            || self.export.job.is_some()
            || (self.dem.is_some()
                && (match self.mode {
                    ViewMode::ThreeD => self.requested.is_none(),
                    ViewMode::Map => self.requested_map.is_none(),
                } || self.answered_generation < self.requested_generation))
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn scene_mut(&mut self) -> &mut Scene {
        &mut self.scene
    }

    /// The DEM shown and the file it came from.
    pub fn dem(&self) -> Option<(&Arc<Dem>, &Path)> {
        self.dem.as_ref().map(|(d, p)| (d, p.as_path()))
    }

    /// What the central panel shows.
    pub fn mode(&self) -> ViewMode {
        self.mode
    }

    /// The size of the newest map shown.
    pub fn map_size(&self) -> Option<[u32; 2]> {
        self.map_shown.as_ref().map(|m| m.size)
    }

    /// The newest image shown, its statistics, and whether it was a preview.
    pub fn shown(&self) -> Option<(&Image, &Stats, bool)> {
        self.shown
            .as_ref()
            .map(|s| (&s.image, &s.stats, s.quality == Quality::Preview))
    }

    /// The error the window shows, if any.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    pub fn frame_times(&self) -> FrameTimes {
        self.frames
    }

    fn handle_replies(&mut self, ctx: &egui::Context) {
        let replies: Vec<Reply> = self.worker.replies().collect();
        for reply in replies {
            match reply {
                Reply::Progress { generation, stage } => {
                    if generation == 0 || generation == self.requested_generation {
                        self.stage = Some(stage);
                    }
                }
                Reply::Reading { fraction } => self.read_fraction = fraction,
                Reply::Mapped {
                    generation,
                    image,
                    ms,
                } => {
                    if generation < self.answered_generation {
                        continue;
                    }
                    self.answered_generation = generation;
                    self.stage = None;
                    let old = self.map_shown.take().map(|m| m.texture);
                    let texture = upload(ctx, old, "map", &image);
                    self.map_shown = Some(MapShown {
                        texture,
                        size: [image.width, image.height],
                        ms,
                    });
                }
                Reply::Opened { dem, path } => self.opened(dem, path),
                Reply::OpenFailed { path, message } => {
                    self.loading = None;
                    self.stage = None;
                    self.error = Some(format!("Could not open {}: {message}", file_name(&path)));
                    self.requested = None; // the load cancelled any render in progress: ask again
                }
                Reply::Rendered {
                    generation,
                    quality,
                    frame,
                } => {
                    if generation < self.answered_generation {
                        continue;
                    }
                    self.answered_generation = generation;
                    self.stage = None;
                    let old = self.shown.take().map(|s| s.texture);
                    let texture = upload(ctx, old, "render", &frame.image);
                    self.shown = Some(Shown {
                        texture,
                        image: frame.image,
                        stats: frame.stats,
                        quality,
                    });
                }
                Reply::RenderFailed {
                    generation,
                    message,
                } => {
                    self.answered_generation = self.answered_generation.max(generation);
                    self.stage = None;
                    self.error = Some(format!("Cannot render: {message}"));
                }
            }
        }
    }

    fn opened(&mut self, dem: Arc<Dem>, path: PathBuf) {
        self.loading = None;
        self.stage = None;
        self.error = None;
        self.scene = match self.restore.take() {
            Some((saved, scene)) if saved == path => scene,
            _ => scene_for_new_dem(&self.scene, &dem),
        };
        self.recent.retain(|p| p != &path);
        self.recent.insert(0, path.clone());
        self.recent.truncate(RECENT_FILES);
        self.dem = Some((dem, path));
        self.requested = None;
        self.view = ImageView::default();
    }

    /// Posts the scene to the worker when it differs from what was last asked for: a preview
    /// while anything is being dragged, the full render otherwise.
    fn post_render(&mut self, ctx: &egui::Context) {
        if self.dem.is_none() {
            return;
        }
        if self.mode == ViewMode::Map {
            let settings = map_settings(&self.scene);
            if self.requested_map.as_ref() != Some(&settings) {
                self.requested_generation = self.worker.map(&settings);
                self.requested_map = Some(settings);
                // Back in 3-D, the scene must be rendered again: this request superseded it.
                self.requested = None;
            }
            return;
        }
        if self.requested_map.take().is_some() {
            self.requested = None;
        }
        let dragging = ctx.dragged_id().is_some();
        let up_to_date = matches!(&self.requested,
            Some((scene, quality)) if *scene == self.scene && (*quality == Quality::Full || dragging));
        if !up_to_date {
            let quality = if dragging {
                Quality::Preview
            } else {
                Quality::Full
            };
            self.requested_generation = self.worker.render(&self.scene, quality);
            self.requested = Some((self.scene.clone(), quality));
            self.frames.worst_ui_ms = 0.0;
            self.frames.worst_gap_ms = 0.0;
        }
    }

    fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped = ctx.input(|i| i.raw.dropped_files.first().map(|f| f.path().to_owned()));
        if let Some(path) = dropped {
            self.open(path);
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.selectable_value(&mut self.mode, ViewMode::ThreeD, "3-D");
            ui.selectable_value(&mut self.mode, ViewMode::Map, "Map");
            ui.separator();
            ui.menu_button("File", |ui| {
                if ui.button("Open…").clicked() {
                    let dialog = rfd::FileDialog::new()
                        .add_filter("DEM", &["hgt", "png", "tif", "tiff", "asc"])
                        .add_filter("All files", &["*"]);
                    if let Some(path) = dialog.pick_file() {
                        self.open(path);
                    }
                }
                ui.menu_button("Open recent", |ui| {
                    if self.recent.is_empty() {
                        ui.label("No recent files");
                    }
                    for path in self.recent.clone() {
                        if ui.button(path.display().to_string()).clicked() {
                            self.open(path);
                        }
                    }
                });
                if ui
                    .add_enabled(self.dem.is_some(), egui::Button::new("Export…"))
                    .clicked()
                {
                    self.export.open = true;
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
        });
    }

    fn status_bar(&mut self, ui: &mut egui::Ui) {
        ui.horizontal_wrapped(|ui| {
            match &self.dem {
                Some((dem, path)) => {
                    ui.strong(file_name(path));
                    ui.label(format!(
                        "{} x {} cells, cell {:.1} x {:.1} m",
                        dem.width, dem.height, dem.cell_size[0], dem.cell_size[1]
                    ));
                }
                None => {
                    ui.label("No terrain");
                }
            }
            if let Some(path) = &self.loading {
                ui.separator();
                ui.spinner();
                ui.label(format!("opening {}", file_name(path)));
            }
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
        ui.horizontal_wrapped(|ui| {
            if let (ViewMode::Map, Some(map)) = (self.mode, &self.map_shown) {
                ui.label(format!(
                    "map {} x {} (one pixel per cell, cast shadows by the sun sweep) in {:.0} ms",
                    map.size[0], map.size[1], map.ms
                ));
            } else if let Some(shown) = &self.shown {
                let s = &shown.stats;
                let kind = if shown.quality == Quality::Preview {
                    "preview"
                } else {
                    "render"
                };
                ui.label(format!(
                    "{kind} {} x {} in {:.0} ms:",
                    s.width, s.height, s.total_ms
                ));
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
                ui.label(format!(
                    "{} triangles, {} drawn{flagged}; {:.0} % of the terrain in the light",
                    s.triangles,
                    s.drawn,
                    100.0 * s.lit_pixels as f64 / s.terrain_pixels.max(1) as f64
                ));
            }
            if self.is_busy() {
                ui.separator();
                let stage = self.stage.unwrap_or(Stage::Surface);
                let (label, fraction) = match self.loading {
                    Some(_) if self.read_fraction < 1.0 => ("reading the file", self.read_fraction),
                    Some(_) => ("fitting the surface", 1.0),
                    None => (stage.name(), stage_fraction(stage)),
                };
                ui.add(
                    egui::ProgressBar::new(fraction)
                        .desired_width(180.0)
                        .text(label)
                        .animate(true),
                );
            }
        });
    }

    fn image_panel(&mut self, ui: &mut egui::Ui) {
        if let Some(message) = self.error.clone() {
            ui.horizontal(|ui| {
                ui.colored_label(Color32::from_rgb(255, 120, 110), message.as_str());
                if ui.small_button("Dismiss").clicked() {
                    self.error = None;
                }
            });
        }
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        let texture = match self.mode {
            ViewMode::ThreeD => self.shown.as_ref().map(|s| &s.texture),
            ViewMode::Map => self.map_shown.as_ref().map(|m| &m.texture),
        };
        let Some(texture) = texture.cloned() else {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Rendering…",
                egui::FontId::proportional(18.0),
                ui.visuals().weak_text_color(),
            );
            return;
        };
        let image_size = texture.size_vec2();
        let fit = (rect.width() / image_size.x).min(rect.height() / image_size.y);
        let dest = Rect::from_center_size(
            rect.center() + self.view.pan,
            image_size * fit * self.view.zoom,
        );
        let uv = Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
        ui.painter_at(rect)
            .image(texture.id(), dest, uv, Color32::WHITE);

        // Dragging orbits the eye, scrolling moves it nearer or farther; the sliders follow.
        if response.dragged_by(egui::PointerButton::Primary) {
            let d = response.drag_delta();
            match self.mode {
                ViewMode::ThreeD => {
                    controls::orbit(&mut self.scene, d.x as f64 * 0.3, d.y as f64 * 0.3, 1.0)
                }
                ViewMode::Map => self.view.pan += d, // the map pans; the sun sliders act on it
            }
        }
        if response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
        {
            self.view.pan += response.drag_delta();
        }
        if response.hovered() {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            if scroll != 0.0 {
                match self.mode {
                    ViewMode::ThreeD => {
                        controls::orbit(&mut self.scene, 0.0, 0.0, (-scroll as f64 * 0.002).exp())
                    }
                    ViewMode::Map => {
                        self.view.zoom = (self.view.zoom * (scroll * 0.002).exp()).clamp(0.1, 40.0)
                    }
                }
            }
            if zoom != 1.0 {
                self.view.zoom = (self.view.zoom * zoom).clamp(0.1, 20.0);
            }
        }
        if response.double_clicked() {
            self.view = ImageView::default();
        }
        ui.painter().text(
            rect.left_bottom() + Vec2::new(4.0, -4.0),
            egui::Align2::LEFT_BOTTOM,
            match self.mode {
                ViewMode::ThreeD => "drag: orbit · scroll: nearer/farther · Ctrl+scroll: zoom · right-drag: pan · double-click: fit",
                ViewMode::Map => "drag: pan · scroll: zoom · double-click: fit · the Light sliders move the sun",
            },
            egui::FontId::proportional(11.0),
            ui.visuals().weak_text_color(),
        );
    }

    fn export_window(&mut self, ctx: &egui::Context) {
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
        let (Some((dem, _)), Some(file)) = (self.dem.clone(), self.dem_file()) else {
            return;
        };
        let dialog = &mut self.export;
        ui.horizontal(|ui| {
            let label = ui.label("PNG file");
            ui.add(egui::TextEdit::singleline(&mut dialog.path).desired_width(260.0))
                .labelled_by(label.id);
            if ui.button("Browse…").clicked()
                && let Some(path) = rfd::FileDialog::new()
                    .add_filter("PNG", &["png"])
                    .set_file_name("demray.png")
                    .save_file()
            {
                dialog.path = path.display().to_string();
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
        let png = PathBuf::from(dialog.path.trim());
        let scene = Scene {
            size: dialog.size,
            ..self.scene.clone()
        };
        let command = export::command_line(&file, &scene, &png);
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
                let job = ExportJob::start(
                    dem.clone(),
                    file.clone(),
                    scene.clone(),
                    png.clone(),
                    ui.ctx().clone(),
                );
                dialog.job = Some(job);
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
        if let Some(job) = &dialog.job {
            let stage = job.stage.unwrap_or(Stage::Surface);
            ui.add(
                egui::ProgressBar::new(stage_fraction(stage))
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

    fn drop_overlay(&self, ctx: &egui::Context) {
        let hovered = ctx.input(|i| i.raw.hovered_files.first().map(|f| f.path.clone()));
        let Some(path) = hovered else { return };
        let painter = ctx.layer_painter(egui::LayerId::new(
            egui::Order::Foreground,
            egui::Id::unique("drop overlay"),
        ));
        let screen = ctx.content_rect();
        painter.rect_filled(screen, 0.0, Color32::from_black_alpha(170));
        painter.rect_stroke(
            screen.shrink(12.0),
            12.0,
            egui::Stroke::new(3.0, Color32::from_rgb(120, 180, 255)),
            egui::StrokeKind::Inside,
        );
        let what = path
            .map(|p| file_name(&p))
            .unwrap_or_else(|| "the file".into());
        painter.text(
            screen.center(),
            egui::Align2::CENTER_CENTER,
            format!("Drop to open {what}"),
            egui::FontId::proportional(28.0),
            Color32::WHITE,
        );
    }
}

impl FrameTimes {
    /// Records a frame that began at `start`; `busy` says whether work is outstanding.
    fn record(&mut self, start: Instant, busy: bool) {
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

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let start = Instant::now();
        let ctx = ui.ctx().clone();
        self.handle_replies(&ctx);
        self.handle_dropped_files(&ctx);
        egui::Panel::top("menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        if let Some((dem, _)) = self.dem.clone() {
            egui::Panel::left("controls")
                .resizable(true)
                .default_size(330.0)
                .show(ui, |ui| {
                    egui::ScrollArea::vertical().show(ui, |ui| {
                        controls::show(ui, &mut self.scene, &dem);
                        self.heightmap_controls(ui, &dem);
                    });
                });
        }
        egui::CentralPanel::default().show(ui, |ui| self.image_panel(ui));
        self.export_window(&ctx);
        self.drop_overlay(&ctx);
        self.post_render(&ctx);
        let busy = self.is_busy();
        if busy {
            // Keep drawing while work runs, so the progress bar moves and the gap between
            // frames measures how responsive the window is: every frame on a GPU, ten times
            // a second where the window is painted on the cores the render needs.
            if self.painted_on_cpu {
                ctx.request_repaint_after(std::time::Duration::from_millis(100));
            } else {
                ctx.request_repaint();
            }
        }
        self.frames.record(start, busy);
    }

    fn save(&mut self, storage: &mut dyn eframe::Storage) {
        let settings = Settings {
            dem: self.dem.as_ref().map(|(_, p)| p.clone()),
            heightmap: Some(self.heightmap),
            scene: Some(self.scene.clone()),
            recent: self.recent.clone(),
            export_size: Some(self.export.size),
            export_path: Some(PathBuf::from(&self.export.path)),
        };
        eframe::set_value(storage, eframe::APP_KEY, &settings);
    }
}

/// The scene for a newly opened DEM: its own framing, the previous look (material, quality,
/// sun) kept. A point light belongs to the old terrain's frame, so it becomes the default sun.
fn scene_for_new_dem(previous: &Scene, dem: &Dem) -> Scene {
    let mut scene = Scene {
        light: match previous.light {
            Light::Sun { .. } => previous.light,
            Light::Point { .. } => Scene::default().light,
        },
        f: Scene::default().f,
        exaggeration: Scene::default().exaggeration,
        eye: Scene::default().eye,
        target: Scene::default().target,
        world_offset: [0.0; 3],
        ..previous.clone()
    };
    scene.aim_at(dem);
    scene
}

/// Puts `image` into `texture` (made anew, named `name`, when there is none yet).
fn upload(
    ctx: &egui::Context,
    texture: Option<TextureHandle>,
    name: &str,
    image: &Image,
) -> TextureHandle {
    let colour = egui::ColorImage::from_rgba_unmultiplied(
        [image.width as usize, image.height as usize],
        image.pixels.as_flattened(),
    );
    match texture {
        Some(mut texture) => {
            texture.set(colour, egui::TextureOptions::LINEAR);
            texture
        }
        None => ctx.load_texture(name, colour, egui::TextureOptions::LINEAR),
    }
}

/// The map view of `scene`: its sun (a point light is seen from the DEM's centre), its
/// exaggeration, and cast shadows by the sweep, which keeps up with the sliders.
fn map_settings(scene: &Scene) -> MapSettings {
    let (azimuth, altitude) = match scene.light {
        Light::Sun { azimuth, altitude } => (azimuth, altitude),
        Light::Point { .. } => {
            let d = scene
                .local_light()
                .toward(glam::DVec3::new(0.0, 0.0, scene.local_target().z));
            (
                d.x.atan2(d.y).to_degrees().rem_euclid(360.0),
                d.z.asin().to_degrees(),
            )
        }
    };
    MapSettings {
        azimuth,
        altitude: altitude.clamp(0.0, 90.0),
        shadows: MapShadows::Sweep,
        exaggeration: scene.exaggeration,
        ..MapSettings::default()
    }
}

/// A rough share of the work done once `stage` starts, for the progress bar.
fn stage_fraction(stage: Stage) -> f32 {
    let order = [
        Stage::Surface,
        Stage::Mesh,
        Stage::Bvh,
        Stage::Horizon,
        Stage::LightPass,
        Stage::EyePass,
        Stage::GBuffer,
        Stage::Shadows,
        Stage::Shading,
    ];
    let index = order.iter().position(|s| *s == stage).unwrap_or(0);
    (index as f32 + 0.5) / order.len() as f32
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// Opens the viewer window on `dem` (or the DEM of the last run, or `bundled`), reading files
/// without a scale of their own at `heightmap` (or the last run's).
pub fn run(
    dem: Option<PathBuf>,
    heightmap: Option<Heightmap>,
    bundled: PathBuf,
) -> Result<(), eframe::Error> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("demray")
            .with_app_id("demray")
            .with_inner_size([1500.0, 950.0])
            .with_drag_and_drop(true),
        renderer: eframe::Renderer::Wgpu,
        ..Default::default()
    };
    eframe::run_native(
        "demray",
        options,
        Box::new(|cc| {
            Ok(Box::new(ViewerApp::with_storage(
                cc, cc.storage, dem, heightmap, bundled,
            )))
        }),
    )
}
