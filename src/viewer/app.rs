//! The app: its state, the menu bar, and what happens each frame. It never renders: it
//! posts each change of the scene to the [`worker`](super::worker) and draws whatever
//! finished image is newest, a full render's refinement at rest included. The panels live in
//! modules of their own.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use eframe::egui;
use serde::{Deserialize, Serialize};

use super::animation_panel::AnimationPanel;
use super::canvas::ImageView;
use super::controls::{self, DEFAULT_SAMPLES_AT_REST, FileWanted};
use super::dialogs::PendingDialog;
use super::export_dialog::ExportDialog;
use super::files::DemFiles;
use super::status_bar::FrameTimes;
use super::tiles::TiledTexture;
use super::worker::{MapView, Quality, Reply, Worker};
use demray::animation::Keyframe;
use demray::dem::Dem;
use demray::dem::format::{HeightmapScale, LoadOptions};
use demray::map::{MapSettings, MapShadows, MapWindow};
use demray::pipeline::shade::{Image, Texture};
use demray::render::{BackendChoice, Renderer, Stats};
use demray::scene::file::DemSource;
use demray::scene::{Light, MAX_SAMPLES, Scene, angles};
use demray::stage::Stage;

/// How many recently opened files the File menu lists.
const RECENT_FILES: usize = 8;

/// What is kept between runs.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
#[serde(default)]
struct Settings {
    /// The DEM open at exit (its file, or a mosaic's tiles) and the scene set for it.
    dem: Option<DemFiles>,
    heightmap: Option<HeightmapScale>,
    scene: Option<Scene>,
    recent: Vec<DemFiles>,
    export_size: Option<[u32; 2]>,
    export_path: Option<PathBuf>,
    keyframes: Vec<Keyframe>,
    animation_path: Option<PathBuf>,
    samples_at_rest: Option<u32>,
    backend: Option<BackendChoice>,
}

/// The newest render shown in the central panel.
pub(super) struct Shown {
    pub texture: TiledTexture,
    /// The pixels, for the tests to read; the window draws the texture.
    #[cfg(test)]
    pub image: Image,
    pub stats: Stats,
    pub quality: Quality,
    /// For a full render refined at rest, how far the refinement has come.
    pub refinement: Option<Refinement>,
}

/// How many of the jittered samples that refine a picture at rest it holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct Refinement {
    /// The samples in the picture: 0 while it is the one-sample render.
    pub samples: u32,
    /// The samples it converges at: N x N.
    pub of: u32,
}

impl Refinement {
    pub fn converged(self) -> bool {
        self.samples == self.of
    }
}

/// What the central panel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewMode {
    /// The perspective view of the scene.
    ThreeD,
    /// The map seen straight down, one pixel per cell, lit by the same sun.
    Map,
}

/// A map shown: its texture, size and how long it took, and its pixels' ground size; the
/// view it was made for, and for a window on it, where it lies (see [`Reply::Mapped`]).
pub(super) struct MapShown {
    pub texture: TiledTexture,
    pub image: Image,
    pub ms: f64,
    /// Metres on the ground per pixel (east, north): a lat/lon grid's cells are not square.
    pub pixel_size: [f64; 2],
    pub cells_per_pixel: f64,
    pub view: MapView,
    pub placed: Option<[f64; 4]>,
    /// The size of the DEM it was made of, whose samples `placed` counts.
    pub grid: [usize; 2],
}

pub struct ViewerApp {
    pub(super) worker: Worker,
    pub(super) mode: ViewMode,
    pub(super) map_shown: Option<MapShown>,
    /// The newest window on it, at the screen's resolution where the map is magnified.
    pub(super) map_detail: Option<MapShown>,
    /// The window the map view wants, where it shows a large DEM magnified.
    pub(super) map_window: Option<MapWindow>,
    /// The map settings last asked for.
    pub(super) requested_map: Option<MapView>,
    /// Whether the map view is shaded by four suns, as gdaldem's -multidirectional.
    map_multidirectional: bool,
    pub(super) dem: Option<(Arc<Dem>, DemFiles)>,
    /// A renderer sharing the worker's load of that DEM (its surface and maximum mipmap),
    /// from which exports take theirs: a DEM is fitted once, whatever is exported.
    pub(super) load: Option<Renderer>,
    pub(super) scene: Scene,
    /// Samples a pixel along each side that refine the view while it rests (1: none).
    pub(super) samples_at_rest: u32,
    /// What the user chose to draw the z-buffers, and what draws them (the worker's answer:
    /// the back end's name, and why it is not the one chosen where it is not).
    pub(super) backend: BackendChoice,
    pub(super) backend_drawing: Option<(String, Option<String>)>,
    /// A scene kept from the last run, used when its DEM finishes loading.
    pub(super) restore: Option<(DemFiles, Scene)>,
    /// The files being loaded.
    pub(super) loading: Option<DemFiles>,
    /// Whether the DEM shown is a coarse copy, shown while its full grid loads.
    pub(super) coarse: bool,
    /// How much of the file being loaded has been read (0 to 1).
    pub(super) read_fraction: f32,
    /// The scene, quality and samples at rest last posted to the worker, and its generation.
    pub(super) requested: Option<(Scene, Quality, u32)>,
    pub(super) requested_generation: u64,
    /// A newly opened terrain is first rendered as a preview, which comes in a fraction of
    /// the full render's time: `Some(0)` until it is asked for, then its generation until it
    /// is answered.
    pub(super) first_preview: Option<u64>,
    /// The generation of the newest reply (image or failure) received.
    pub(super) answered_generation: u64,
    pub(super) stage: Option<Stage>,
    pub(super) shown: Option<Shown>,
    pub(super) error: Option<String>,
    pub(super) recent: Vec<DemFiles>,
    /// The zoom and pan of the 3-D picture and of the map: each view keeps its own.
    pub(super) views: [ImageView; 2],
    pub(super) export: ExportDialog,
    pub(super) animation: AnimationPanel,
    pub(super) frames: FrameTimes,
    /// The scale files without one of their own are read at, and the one being edited.
    pub(super) heightmap: HeightmapScale,
    pub(super) heightmap_edit: HeightmapScale,
    /// File > Open's dialog, while it is open.
    pub(super) open_dialog: Option<PendingDialog<Vec<PathBuf>>>,
    /// The ramp's or the drape's file dialog, while it is open.
    pub(super) colour_dialog: Option<(FileWanted, PendingDialog<PathBuf>)>,
    /// Whether the window is painted by a CPU (Mesa's lavapipe, say) rather than a GPU.
    pub(super) painted_on_cpu: bool,
}

impl ViewerApp {
    /// The app, with `dem` (a file or a mosaic's tiles; none: the DEM open at the last exit,
    /// or the bundled one) loading.
    #[cfg(test)]
    pub fn new(cc: &eframe::CreationContext<'_>, dem: Vec<PathBuf>, bundled: PathBuf) -> ViewerApp {
        ViewerApp::with_storage(cc, cc.storage, dem, None, bundled)
    }

    /// As [`ViewerApp::new`], with the settings of the last exit read from `storage`, and
    /// files without a scale of their own read at `heightmap` (default: the last one used).
    pub fn with_storage(
        cc: &eframe::CreationContext<'_>,
        storage: Option<&dyn eframe::Storage>,
        dem: Vec<PathBuf>,
        heightmap: Option<HeightmapScale>,
        bundled: PathBuf,
    ) -> ViewerApp {
        let settings: Settings = storage
            .and_then(|s| eframe::get_value(s, eframe::APP_KEY))
            .unwrap_or_default();
        let heightmap = heightmap.or(settings.heightmap).unwrap_or_default();
        let files = DemFiles::new(dem)
            .or_else(|| settings.dem.clone().filter(DemFiles::exist))
            .unwrap_or_else(|| DemFiles::one(bundled));
        let mut app = ViewerApp {
            worker: Worker::spawn(cc.egui_ctx.clone()),
            dem: None,
            load: None,
            scene: settings.scene.clone().unwrap_or_default(),
            samples_at_rest: settings
                .samples_at_rest
                .unwrap_or(DEFAULT_SAMPLES_AT_REST)
                .clamp(1, MAX_SAMPLES),
            backend: settings.backend.unwrap_or_default(),
            backend_drawing: None,
            restore: settings.dem.clone().zip(settings.scene.clone()),
            loading: None,
            coarse: false,
            read_fraction: 0.0,
            requested: None,
            requested_generation: 0,
            first_preview: None,
            answered_generation: 0,
            stage: None,
            shown: None,
            mode: ViewMode::ThreeD,
            map_shown: None,
            map_detail: None,
            map_window: None,
            requested_map: None,
            map_multidirectional: false,
            error: None,
            recent: settings.recent.clone(),
            views: [ImageView::default(); 2],
            export: ExportDialog::new(
                settings
                    .export_path
                    .map(|p| p.display().to_string())
                    .unwrap_or_else(|| "demray.png".into()),
                settings.export_size.unwrap_or([3840, 2160]),
            ),
            animation: AnimationPanel::new(
                settings.keyframes.clone(),
                settings
                    .animation_path
                    .map(|p| p.display().to_string())
                    .unwrap_or_else(|| "demray.mp4".into()),
            ),
            frames: FrameTimes::default(),
            heightmap,
            heightmap_edit: heightmap,
            open_dialog: None,
            colour_dialog: None,
            painted_on_cpu: cc
                .wgpu_render_state
                .as_ref()
                .is_none_or(|state| state.adapter.get_info().device_type == wgpu::DeviceType::Cpu),
        };
        app.use_backend(app.backend);
        app.open(files);
        app
    }

    /// Draws the z-buffers with `choice` from the next render on, and renders again. `auto`
    /// where the window itself is painted by a software rasteriser is the CPU, without
    /// opening a device to find the same.
    pub(super) fn use_backend(&mut self, choice: BackendChoice) {
        self.backend = choice;
        let software = choice == BackendChoice::Auto && self.painted_on_cpu;
        self.worker.use_backend(match software {
            true => BackendChoice::Cpu,
            false => choice,
        });
        self.backend_drawing = None;
        self.requested = None;
    }

    /// Starts loading `files` (one DEM, or adjacent tiles opened as one); the current
    /// terrain stays until they have loaded.
    pub fn open(&mut self, files: DemFiles) {
        self.loading = Some(files.clone());
        self.read_fraction = 0.0;
        let options = LoadOptions {
            heightmap: self.heightmap,
            ..LoadOptions::default()
        };
        self.worker.open(files, options);
    }

    /// Stops the load in progress: the terrain shown stays, and is rendered again (the load
    /// had superseded its render).
    pub(super) fn cancel_load(&mut self) {
        if self.loading.take().is_some() {
            self.worker.cancel_load();
            self.stage = None;
            self.requested = None;
            self.requested_map = None;
        }
    }

    /// The open DEM's files, with the scale they were read at if they have none of their own.
    pub(super) fn dem_source(&self) -> Option<DemSource> {
        let (dem, files) = self.dem.as_ref()?;
        Some(files.source(HeightmapScale::needed_by(dem).then_some(self.heightmap)))
    }

    /// The heightmap scale in use, and the controls that change it and read the file again.
    fn heightmap_controls(&mut self, ui: &mut egui::Ui, dem: &Dem) {
        if !HeightmapScale::needed_by(dem) {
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
                        && let Some((_, files)) = self.dem.clone()
                    {
                        self.heightmap = self.heightmap_edit;
                        self.open(files);
                    }
                    if ui.button("Reset").clicked() {
                        self.heightmap_edit = HeightmapScale::default();
                    }
                });
            });
    }

    /// Opens the file dialog a control asked for, unless one is open already.
    fn open_colour_dialog(&mut self, ctx: &egui::Context, wanted: Option<FileWanted>) {
        if let Some(wanted) = wanted
            && self.colour_dialog.is_none()
        {
            let dialog = match wanted {
                FileWanted::Ramp => PendingDialog::open_ramp(ctx),
                FileWanted::Drape => PendingDialog::open_drape(ctx),
                FileWanted::Overlay => PendingDialog::open_overlay(ctx),
            };
            self.colour_dialog = Some((wanted, dialog));
        }
    }

    /// Takes the file chosen in the ramp's or the drape's dialog, once it has closed.
    fn take_colour_file(&mut self) {
        let Some((wanted, answer)) = self
            .colour_dialog
            .as_ref()
            .and_then(|(wanted, dialog)| Some((*wanted, dialog.answer()?)))
        else {
            return;
        };
        self.colour_dialog = None;
        match (wanted, answer) {
            (FileWanted::Ramp, Some(path)) => self.scene.ramp = path.display().to_string(),
            (FileWanted::Drape, Some(path)) => self.scene.drape = Some(path),
            (FileWanted::Overlay, Some(path)) => self.add_overlay(path),
            (_, None) => {}
        }
    }

    /// True while a file loads, a render is outstanding or refined at rest, or an export runs.
    pub fn is_busy(&self) -> bool {
        self.loading.is_some()
            || self.export.job.is_some()
            || self.animation.is_busy()
            || (self.dem.is_some()
                && (match self.mode {
                    ViewMode::ThreeD => self.requested.is_none() || self.refining().is_some(),
                    ViewMode::Map => self.requested_map.is_none(),
                } || self.answered_generation < self.requested_generation))
    }

    /// The refinement of the picture shown, while samples are still to come.
    pub(super) fn refining(&self) -> Option<Refinement> {
        let refinement = self.shown.as_ref()?.refinement?;
        (!refinement.converged()).then_some(refinement)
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
                    view,
                    placed,
                    grid,
                    last,
                    image,
                    ms,
                    pixel_size,
                    cells_per_pixel,
                } => {
                    if generation < self.answered_generation {
                        continue;
                    }
                    if last {
                        self.answered_generation = generation;
                        self.stage = None;
                    }
                    let (slot, name) = if placed.is_some() {
                        (&mut self.map_detail, "map window")
                    } else {
                        // A window on another map no longer fits this one.
                        if self.map_detail.as_ref().is_some_and(|d| d.view != view) {
                            self.map_detail = None;
                        }
                        (&mut self.map_shown, "map")
                    };
                    let old = slot.take().map(|m| m.texture);
                    let texture = TiledTexture::upload(ctx, old, name, &image);
                    *slot = Some(MapShown {
                        texture,
                        image,
                        ms,
                        pixel_size,
                        cells_per_pixel,
                        view,
                        placed,
                        grid,
                    });
                }
                Reply::Opened {
                    dem,
                    files,
                    coarse,
                    load,
                } => {
                    self.opened(dem, files, coarse);
                    self.load = Some(*load);
                }
                Reply::OpenFailed { files, message } => {
                    self.loading = None;
                    self.stage = None;
                    self.error = Some(format!("Could not open {}: {message}", files.name()));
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
                    let texture = TiledTexture::upload(ctx, old, "render", &frame.image);
                    // The newest full render is refined by the samples that follow it.
                    let refinement = match self.requested {
                        Some((_, Quality::Full, per_side))
                            if quality == Quality::Full
                                && generation == self.requested_generation
                                && per_side > 1 =>
                        {
                            Some(Refinement {
                                samples: 0,
                                of: per_side * per_side,
                            })
                        }
                        _ => None,
                    };
                    self.shown = Some(Shown {
                        texture,
                        #[cfg(test)]
                        image: frame.image,
                        stats: frame.stats,
                        quality,
                        refinement,
                    });
                }
                Reply::Accumulated {
                    generation,
                    image,
                    samples,
                    of,
                } => {
                    // The samples of a superseded request belong to another picture.
                    if generation != self.requested_generation {
                        continue;
                    }
                    let Some(mut shown) = self.shown.take() else {
                        continue;
                    };
                    shown.texture =
                        TiledTexture::upload(ctx, Some(shown.texture), "render", &image);
                    #[cfg(test)]
                    {
                        shown.image = image;
                    }
                    shown.refinement = Some(Refinement { samples, of });
                    self.shown = Some(shown);
                }
                Reply::Backend { name, why_not } => {
                    let software = self.backend == BackendChoice::Auto && self.painted_on_cpu;
                    let why_not = why_not.or_else(|| {
                        software.then(|| "the window's adapter is a software rasteriser".into())
                    });
                    self.backend_drawing = Some((name, why_not));
                }
                Reply::RenderFailed {
                    generation,
                    message,
                } => {
                    self.answered_generation = self.answered_generation.max(generation);
                    self.stage = None;
                    self.error = Some(format!("Cannot render: {message}"));
                    // A sample that failed ends the refinement.
                    if generation == self.requested_generation
                        && let Some(shown) = &mut self.shown
                    {
                        shown.refinement = None;
                    }
                }
            }
        }
    }

    /// Shows a DEM the worker has made its terrain: a coarse copy, or a full grid.
    fn opened(&mut self, dem: Arc<Dem>, files: DemFiles, coarse: bool) {
        // A reply for files since superseded: the worker turns to the newer ones next.
        if self.loading.as_ref().is_some_and(|l| *l != files) {
            return;
        }
        // The full grid after its coarse copy keeps the view as it was set on the copy: both
        // have one extent, so the eye and the target stand where they did.
        let refines = self.coarse && self.dem.as_ref().is_some_and(|(_, f)| *f == files);
        if !coarse {
            self.loading = None;
        }
        self.stage = None;
        self.error = None;
        if !refines {
            self.scene = match self.restore.take() {
                Some((saved, scene)) if saved == files => scene,
                _ => scene_for_new_dem(&self.scene, &dem),
            };
            self.recent.retain(|f| f != &files);
            self.recent.insert(0, files.clone());
            self.recent.truncate(RECENT_FILES);
            self.views = [ImageView::default(); 2];
        }
        self.coarse = coarse;
        self.dem = Some((dem, files));
        self.requested = None;
        self.requested_map = None;
        // A window counts the samples of the grid it was cut from.
        self.map_detail = None;
        self.map_window = None;
        self.first_preview = Some(0);
    }

    /// Posts the scene to the worker when it differs from what was last asked for: a preview
    /// while anything is being dragged, the full render otherwise.
    fn post_render(&mut self, ctx: &egui::Context) {
        if self.dem.is_none() {
            return;
        }
        if self.mode == ViewMode::Map {
            let view = MapView {
                window: self.map_window,
                ..map_view(&self.scene, self.map_multidirectional)
            };
            // Zoomed out, a window already made stays in place: only the whole map is needed.
            let wanted = match &self.requested_map {
                Some(asked) if view.window.is_none() => asked.whole() != view,
                asked => asked.as_ref() != Some(&view),
            };
            if wanted {
                self.requested_generation = self.worker.map(&view);
                self.requested_map = Some(view);
                // Back in 3-D, the scene must be rendered again: this request superseded it.
                self.requested = None;
            }
            return;
        }
        if self.requested_map.take().is_some() {
            self.requested = None;
        }
        let dragging = ctx.dragged_id().is_some() || self.animation.is_playing();
        // The first preview stands until it is shown; the full render follows it.
        if self
            .first_preview
            .is_some_and(|g| g > 0 && self.answered_generation >= g)
        {
            self.first_preview = None;
        }
        let previewing = dragging || self.first_preview.is_some();
        // A coarse copy is not refined: the full grid's read needs the cores.
        let samples_at_rest = if self.coarse { 1 } else { self.samples_at_rest };
        let up_to_date = matches!(&self.requested,
            Some((scene, quality, at_rest)) if *scene == self.scene
                && ((*quality == Quality::Full && *at_rest == samples_at_rest) || previewing));
        if !up_to_date {
            let quality = if previewing {
                Quality::Preview
            } else {
                Quality::Full
            };
            self.requested_generation = self.worker.render(&self.scene, quality, samples_at_rest);
            if self.first_preview.is_some() {
                self.first_preview = Some(self.requested_generation);
            }
            self.requested = Some((self.scene.clone(), quality, samples_at_rest));
            self.frames.worst_ui_ms = 0.0;
            self.frames.worst_gap_ms = 0.0;
        }
    }

    fn menu_bar(&mut self, ui: &mut egui::Ui) {
        egui::MenuBar::new().ui(ui, |ui| {
            ui.selectable_value(&mut self.mode, ViewMode::ThreeD, "3-D");
            ui.selectable_value(&mut self.mode, ViewMode::Map, "Map");
            if self.mode == ViewMode::Map {
                ui.checkbox(&mut self.map_multidirectional, "Multidirectional")
                    .on_hover_text("Four suns at 225, 270, 315 and 360 degrees, as gdaldem's");
            }
            ui.separator();
            ui.menu_button("File", |ui| {
                if ui
                    .add_enabled(self.open_dialog.is_none(), egui::Button::new("Open…"))
                    .clicked()
                {
                    self.open_dialog = Some(PendingDialog::open_dems(ui.ctx()));
                }
                ui.menu_button("Open recent", |ui| {
                    if self.recent.is_empty() {
                        ui.label("No recent files");
                    }
                    for files in self.recent.clone() {
                        if ui.button(files.full_name()).clicked() {
                            self.open(files);
                        }
                    }
                });
                if ui
                    // Not from a coarse copy: an export shows the file's full detail.
                    .add_enabled(
                        self.dem.is_some() && !self.coarse,
                        egui::Button::new("Export…"),
                    )
                    .clicked()
                {
                    self.export.open = true;
                }
                ui.separator();
                if ui.button("Quit").clicked() {
                    ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
                }
            });
            ui.menu_button("Back end", |ui| {
                for (choice, label) in [
                    (BackendChoice::Auto, "Auto: the GPU where it is a real GPU"),
                    (BackendChoice::Gpu, "GPU"),
                    (BackendChoice::Cpu, "CPU"),
                ] {
                    if ui.radio(self.backend == choice, label).clicked() {
                        self.use_backend(choice);
                    }
                }
                if let Some((name, why_not)) = &self.backend_drawing {
                    ui.separator();
                    ui.label(format!("Drawing: {name}"));
                    if let Some(why) = why_not {
                        ui.weak(format!("not the GPU: {why}"));
                    }
                }
            });
        });
    }
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let start = Instant::now();
        let ctx = ui.ctx().clone();
        self.handle_replies(&ctx);
        self.handle_dropped_files(&ctx);
        self.play_animation();
        self.take_colour_file();
        if let Some(answer) = self.open_dialog.as_ref().and_then(PendingDialog::answer) {
            self.open_dialog = None;
            // Several files chosen together are the tiles of one mosaic.
            if let Some(files) = answer.and_then(DemFiles::new) {
                self.open(files);
            }
        }
        egui::Panel::top("menu").show(ui, |ui| self.menu_bar(ui));
        egui::Panel::bottom("status").show(ui, |ui| self.status_bar(ui));
        if let Some((dem, _)) = self.dem.clone() {
            egui::Panel::left("controls")
                .resizable(true)
                .default_size(330.0)
                .show(ui, |ui| {
                    egui::ScrollArea::vertical().show(ui, |ui| {
                        let wanted =
                            controls::show(ui, &mut self.scene, &mut self.samples_at_rest, &dem);
                        self.open_colour_dialog(ui.ctx(), wanted);
                        self.heightmap_controls(ui, &dem);
                        self.animation_controls(ui);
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
            dem: self.dem.as_ref().map(|(_, f)| f.clone()),
            heightmap: Some(self.heightmap),
            scene: Some(self.scene.clone()),
            recent: self.recent.clone(),
            export_size: Some(self.export.size),
            export_path: Some(PathBuf::from(&self.export.path)),
            keyframes: self.animation.keyframes.clone(),
            animation_path: Some(PathBuf::from(&self.animation.path)),
            samples_at_rest: Some(self.samples_at_rest),
            backend: Some(self.backend),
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
        // An image, or a vector file, lies on the terrain it was placed on.
        drape: None,
        overlays: Vec::new(),
        ..previous.clone()
    };
    scene.aim_at(dem);
    scene
}

/// The map view of `scene`: its sun, sky light and exaggeration, in its ramp's colours when
/// it is coloured by height; `multidirectional` as `gdaldem hillshade -multidirectional`.
fn map_view(scene: &Scene, multidirectional: bool) -> MapView {
    let (azimuth, altitude) = match scene.light {
        Light::Sun { azimuth, altitude } => (azimuth, altitude),
        Light::Point { .. } => angles::angles(scene.local_light().toward(glam::DVec3::new(
            0.0,
            0.0,
            scene.local_target().z,
        ))),
    };
    MapView {
        settings: MapSettings {
            azimuth,
            altitude: altitude.clamp(0.0, 90.0),
            shadows: MapShadows::Sweep,
            exaggeration: scene.exaggeration,
            multidirectional,
            sky_light: scene.sky_light.clamp(0.0, 1.0),
            ..MapSettings::default()
        },
        ramp: (scene.material.texture == Texture::Elevation).then(|| scene.ramp.clone()),
        window: None,
        overlays: scene.overlay_settings(),
        labels: scene.labels,
    }
}

pub(super) fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// What the tests read of the app's state.
#[cfg(test)]
impl ViewerApp {
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn scene_mut(&mut self) -> &mut Scene {
        &mut self.scene
    }

    /// Whether the DEM shown is a coarse copy of a large file, shown while its full grid loads.
    pub fn is_coarse(&self) -> bool {
        self.coarse
    }

    /// Whether a file is being read.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    /// The DEM shown and the files it came from (one, or a mosaic's tiles).
    pub fn dem(&self) -> Option<(&Arc<Dem>, &[PathBuf])> {
        self.dem.as_ref().map(|(d, f)| (d, f.paths()))
    }

    /// What the central panel shows.
    pub fn mode(&self) -> ViewMode {
        self.mode
    }

    /// The newest map shown.
    pub fn shown_map(&self) -> Option<&Image> {
        self.map_shown.as_ref().map(|m| &m.image)
    }

    /// The newest window on the map shown over it, where its whole grid's samples from
    /// (x0, y0) to (x1, y1) lie, and its pixels' spacing in cells; None where there is none
    /// or it belongs to another map.
    pub fn shown_map_window(&self) -> Option<(&Image, [f64; 4], f64)> {
        let whole = self.map_shown.as_ref()?;
        let d = self.map_detail.as_ref().filter(|d| d.view == whole.view)?;
        Some((&d.image, d.placed?, d.cells_per_pixel))
    }

    /// The size of the newest map shown.
    pub fn map_size(&self) -> Option<[u32; 2]> {
        self.shown_map().map(|image| [image.width, image.height])
    }

    /// How far the picture of the current view (3-D or map) is zoomed in the panel (1: fitted).
    pub fn zoom(&self) -> f32 {
        self.views[self.mode as usize].zoom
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

    /// How far the picture shown is refined at rest: its samples and how many it takes.
    pub fn refinement(&self) -> Option<[u32; 2]> {
        let r = self.shown.as_ref()?.refinement?;
        Some([r.samples, r.of])
    }
}
