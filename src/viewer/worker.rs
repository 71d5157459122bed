//! The render worker: one thread that owns the [`Renderer`] and does all DEM loading and
//! rendering, so the UI thread never waits.
//!
//! Rules of use: every request carries a generation number and a [`Cancel`]; posting a render
//! (or a map) cancels the render before it, and opening a file cancels the load and the render
//! before it. A file is read on a thread of its own, which hands the worker first a coarse
//! copy (when the file offers one quickly, [`load_coarse`]) and then the full grid, so the
//! worker renders the coarse copy while the rest is read. The worker skips cancelled requests it has not started, and running work polls
//! its flag between chunks, so an outdated render stops promptly and the newest request wins.
//! A full render at rest is then refined, as Blender's viewport refines its picture: the
//! worker adds the scene's jittered samples one at a time ([`Renderer::render_sample`]) and
//! sends the mean so far after each, looking at its queue between samples, so that any newer
//! request ends the refinement and starts again from one sample.
//! Replies arrive on a channel; the UI drains it each frame and is woken by `request_repaint`
//! whenever one is sent. Dropping the worker cancels everything and does not wait for the
//! thread, so quitting returns at once.

use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

use eframe::egui;

use demray::carto::overlay::map_view::draw_on_map;
use demray::carto::overlay::prepare::OverlaySettings;
use demray::carto::plate::draw_scene_plate;
use demray::dem::Dem;
use demray::dem::DemError;
use demray::dem::format::{LoadOptions, load_coarse, load_mosaic_cancellable};
use demray::look::ramp::Ramp;
use demray::map::{Highs, MapError, MapSettings, MapWindow, picture, render_map};
use demray::pipeline::pixel_samples::{Accumulation, worth_showing};
use demray::pipeline::shade::Image;
use demray::render::{Backend, BackendChoice, Frame, RenderError, Renderer};
use demray::scene::Scene;
use demray::stage::Stage;
use demray::support::cancel::Cancel;

use super::files::DemFiles;

/// How much detail a render request asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quality {
    /// A quick look while a control is being dragged: a quarter of the size in each direction.
    Preview,
    /// The scene as set.
    Full,
}

impl Quality {
    /// The scene actually rendered for `scene` at this quality: the interactive view takes
    /// one sample per pixel, so that its picture comes at once (the samples that refine it
    /// at rest follow).
    pub fn apply(self, scene: &Scene) -> Scene {
        match self {
            Quality::Full => Scene {
                samples: 1,
                ..scene.clone()
            },
            Quality::Preview => {
                let [w, h] = scene.size;
                Scene {
                    size: [(w / 4).max(16), (h / 4).max(16)],
                    samples: 1,
                    ..scene.clone()
                }
            }
        }
    }
}

/// The longer side of the coarse copy shown while a large file loads: its first render takes
/// a fraction of a second.
const COARSE_SIDE: usize = 512;

/// The longest a large file's full read waits for its coarse copy's first picture.
const FIRST_PICTURE_WAIT: std::time::Duration = std::time::Duration::from_secs(1);

/// The longest side of the map view's image (shown in tiles where the device's textures are
/// smaller): a larger DEM is mapped from a coarse copy of every k-th sample, shaded in a
/// moment.
pub const MAP_SIDE: usize = 4096;

/// What the map view shows: the shaded relief, coloured by a ramp (a preset's name or a
/// colour file's path) or grey; and, where the window shows a part of a large DEM magnified,
/// that part at the screen's resolution.
#[derive(Clone, Debug, PartialEq)]
pub struct MapView {
    pub settings: MapSettings,
    pub ramp: Option<String>,
    pub window: Option<MapWindow>,
    /// The vector files and contours drawn over the map, and whether they are labelled.
    pub overlays: OverlaySettings,
    pub labels: bool,
}

impl MapView {
    /// The view of the whole map, without its window.
    pub fn whole(&self) -> MapView {
        MapView {
            window: None,
            ..self.clone()
        }
    }
}

enum Request {
    Open {
        files: DemFiles,
        options: LoadOptions,
        cancel: Cancel,
        /// Where the loading thread hands its DEMs back.
        back: Sender<Request>,
    },
    /// A DEM read by a loading thread: a coarse copy (the full grid follows) or the full one.
    Loaded {
        files: DemFiles,
        // Boxed: a DEM is large beside the other requests.
        dem: Result<Box<Dem>, DemError>,
        /// For a coarse copy (None: the full grid), told once its first picture is made: the
        /// loading thread waits for it (a moment at most) before reading the full grid on
        /// every core.
        pictured: Option<Sender<()>>,
        cancel: Cancel,
    },
    Map {
        generation: u64,
        view: MapView,
        cancel: Cancel,
    },
    Render {
        generation: u64,
        // Boxed: a scene is large beside the other requests.
        scene: Box<Scene>,
        quality: Quality,
        /// Samples a pixel along each side that refine a full render at rest (1: none).
        samples_at_rest: u32,
        cancel: Cancel,
    },
    /// Draw the z-buffers with this back end from the next render on.
    UseBackend {
        choice: BackendChoice,
        /// Never cancelled: a later choice simply follows it.
        cancel: Cancel,
    },
}

impl Request {
    fn cancel(&self) -> &Cancel {
        match self {
            Request::Open { cancel, .. }
            | Request::Loaded { cancel, .. }
            | Request::Map { cancel, .. }
            | Request::Render { cancel, .. }
            | Request::UseBackend { cancel, .. } => cancel,
        }
    }
}

/// What the worker reports back.
pub enum Reply {
    /// Work began on a stage of the request `generation` (0 for loading a file).
    Progress {
        generation: u64,
        stage: Stage,
    },
    /// The map view of the request `generation` (the whole map of `view`, or its window
    /// `placed` with its first and last pixels' centres on these samples of the DEM, [x0, y0,
    /// x1, y1]), made in `ms` milliseconds, each pixel `pixel_size` metres on the ground
    /// (east, north) and `cells_per_pixel` DEM cells wide.
    Mapped {
        generation: u64,
        view: MapView,
        placed: Option<[f64; 4]>,
        /// The size of the DEM whose samples `placed` counts.
        grid: [usize; 2],
        /// Whether this is the request's last reply (a window follows the whole map).
        last: bool,
        image: Image,
        ms: f64,
        pixel_size: [f64; 2],
        cells_per_pixel: f64,
    },
    /// Reading a file has got this far (0 to 1).
    Reading {
        fraction: f32,
    },
    /// A DEM was loaded and its surface fitted; the previous one is gone. A coarse copy
    /// (`coarse`) is followed by the full grid, over the same extent.
    Opened {
        dem: Arc<Dem>,
        files: DemFiles,
        coarse: bool,
        /// A renderer sharing this load, for exports (see [`Renderer::sharing_load`]).
        load: Box<Renderer>,
    },
    /// A DEM could not be loaded; the previous one stays.
    OpenFailed {
        files: DemFiles,
        message: String,
    },
    Rendered {
        generation: u64,
        quality: Quality,
        frame: Frame,
    },
    /// The full render of the request `generation` refined at rest: the mean of its first
    /// `samples` of `of` jittered samples a pixel.
    Accumulated {
        generation: u64,
        image: Image,
        samples: u32,
        of: u32,
    },
    RenderFailed {
        generation: u64,
        message: String,
    },
    /// The back end that draws from now on, and why it is not the one chosen where it is not.
    Backend {
        name: String,
        why_not: Option<String>,
    },
}

pub struct Worker {
    requests: Sender<Request>,
    replies: Receiver<Reply>,
    /// The newest generation posted.
    generation: u64,
    /// The flags of the load and of the render (or map) in flight.
    load: Cancel,
    render: Cancel,
}

impl Worker {
    /// Starts the worker thread; `wake` is asked to repaint whenever a reply is sent.
    pub fn spawn(wake: egui::Context) -> Worker {
        let (request_tx, request_rx) = channel();
        let (reply_tx, reply_rx) = channel();
        std::thread::Builder::new()
            .name("demray render worker".into())
            .spawn(move || serve(request_rx, reply_tx, wake))
            .expect("the operating system refused a thread");
        Worker {
            requests: request_tx,
            replies: reply_rx,
            generation: 0,
            load: Cancel::new(),
            render: Cancel::new(),
        }
    }

    /// Asks for `files` (one DEM or a mosaic's tiles) to be loaded, cancelling the load and
    /// the render in progress.
    pub fn open(&mut self, files: DemFiles, options: LoadOptions) {
        self.load.cancel();
        self.load = Cancel::new();
        self.next_render();
        self.send(Request::Open {
            files,
            options,
            cancel: self.load.clone(),
            back: self.requests.clone(),
        });
    }

    /// Asks for the z-buffers to be drawn by `choice` from the next render on (opening a GPU
    /// takes a moment, on the worker's thread).
    pub fn use_backend(&mut self, choice: BackendChoice) {
        self.send(Request::UseBackend {
            choice,
            cancel: Cancel::new(),
        });
    }

    /// Stops the load in progress; it frees what it had read and sends no reply.
    pub fn cancel_load(&self) {
        self.load.cancel();
    }

    /// Asks for a render of `scene`, superseding every earlier render; returns its generation.
    /// A full render is then refined by `samples_at_rest` x `samples_at_rest` jittered samples
    /// a pixel until a newer request comes (1: not refined).
    pub fn render(&mut self, scene: &Scene, quality: Quality, samples_at_rest: u32) -> u64 {
        let generation = self.next_render();
        self.send(Request::Render {
            generation,
            scene: Box::new(quality.apply(scene)),
            quality,
            samples_at_rest,
            cancel: self.render.clone(),
        });
        generation
    }

    /// Asks for the map view `view`, superseding every earlier render.
    pub fn map(&mut self, view: &MapView) -> u64 {
        let generation = self.next_render();
        self.send(Request::Map {
            generation,
            view: view.clone(),
            cancel: self.render.clone(),
        });
        generation
    }

    /// Cancels the render in flight and numbers the next one.
    fn next_render(&mut self) -> u64 {
        self.render.cancel();
        self.render = Cancel::new();
        self.generation += 1;
        self.generation
    }

    fn send(&self, request: Request) {
        // The worker stops only when this sender is dropped, so sending cannot fail.
        let _ = self.requests.send(request);
    }

    /// The replies that arrived since the last call.
    pub fn replies(&self) -> impl Iterator<Item = Reply> + '_ {
        self.replies.try_iter()
    }
}

impl Drop for Worker {
    /// Cancels what runs; the thread ends by itself once it sees its channel closed.
    fn drop(&mut self) {
        self.load.cancel();
        self.render.cancel();
    }
}

/// A preview's mesh needs no more vertices than about four per preview pixel.
fn preview_mesh(scene: &Scene, dem: &demray::dem::Dem) -> Scene {
    let pixels = scene.size[0] as f64 * scene.size[1] as f64;
    let cells = (dem.width as f64 * dem.height as f64).max(1.0);
    let precision = scene.precision.min((4.0 * pixels / cells).sqrt().max(0.05));
    Scene {
        precision,
        ..scene.clone()
    }
}

/// A full render being refined at rest: `scene` (with its samples a pixel at rest), the
/// samples added so far, and the renderer that makes them.
struct Accumulating {
    renderer: Renderer,
    generation: u64,
    scene: Scene,
    accumulation: Accumulation,
    /// The change's own frame, shown with the samples until they are all in.
    change: Accumulation,
    cancel: Cancel,
}

impl Accumulating {
    /// Adds the next sample and sends the picture so far where it is worth showing; says whether
    /// samples remain.
    fn add_sample(&mut self, reply: &impl Fn(Reply)) -> bool {
        let k = self.accumulation.samples();
        let of = self.scene.samples * self.scene.samples;
        let added = self.renderer.render_sample(
            &self.scene,
            k,
            &mut self.accumulation,
            &self.cancel,
            &mut |_| {},
        );
        match added {
            Ok(_) => {
                // The mean is shown once it stands nearer the truth than the change's
                // own frame, and then where it lies on the pixels' centres.
                if worth_showing(k + 1, of) {
                    let mut image = self.accumulation.image_at_rest(
                        &self.change,
                        of,
                        self.scene.exposure,
                        self.scene.light_space,
                    );
                    let drawn = (self.renderer.draw_overlays(&self.scene, &mut image))
                        .map_err(|e| e.to_string())
                        .and_then(|_| {
                            let dem = self.renderer.dem();
                            draw_scene_plate(&mut image, &self.scene, dem)
                                .map_err(|e| e.to_string())
                        });
                    if let Err(message) = drawn {
                        reply(Reply::RenderFailed {
                            generation: self.generation,
                            message,
                        });
                        return false;
                    }
                    reply(Reply::Accumulated {
                        generation: self.generation,
                        image,
                        samples: k + 1,
                        of,
                    });
                }
                k + 1 < of
            }
            Err(RenderError::Cancelled) => false,
            Err(e) => {
                reply(Reply::RenderFailed {
                    generation: self.generation,
                    message: e.to_string(),
                });
                false
            }
        }
    }
}

fn serve(requests: Receiver<Request>, replies: Sender<Reply>, wake: egui::Context) {
    let reply = |r: Reply| {
        let _ = replies.send(r);
        wake.request_repaint();
    };
    // The full render's caches and the preview's, so that dragging a control does not
    // throw away the mesh and passes the full render will reuse on release.
    let mut renderers: Option<(Renderer, Renderer)> = None;
    // A DEM over the map's side is mapped whole from a copy of every k-th sample, made when
    // first mapped (`Some(None)`: the DEM fits).
    let mut map_copy: Option<Option<Dem>> = None;
    // The whole map last made, which a request for a window on it does not make again.
    let mut mapped: Option<MapView> = None;
    // The DEM's block highs, made for its first window.
    let mut highs: Option<Highs> = None;
    // Where to say that a coarse copy's first picture is made.
    let mut coarse_pictured: Option<Sender<()>> = None;
    // The full render being refined, until a newer request cancels it.
    let mut accumulating: Option<Accumulating> = None;
    // What draws the z-buffers of every renderer made.
    let mut backend = Backend::Cpu;
    loop {
        if accumulating
            .as_ref()
            .is_some_and(|a| a.cancel.is_cancelled())
        {
            accumulating = None;
        }
        let pending: Vec<Request> = if accumulating.is_some() {
            requests.try_iter().collect()
        } else {
            let Ok(first) = requests.recv() else {
                return; // the app has quit
            };
            std::iter::once(first).chain(requests.try_iter()).collect()
        };
        if pending.is_empty() {
            // Nothing newer asked for: one more sample of the picture at rest.
            let more = accumulating.as_mut().is_some_and(|a| a.add_sample(&reply));
            if !more {
                accumulating = None;
            }
            continue;
        }
        for request in pending {
            if request.cancel().is_cancelled() {
                continue; // superseded before it started
            }
            match request {
                Request::Open {
                    files,
                    options,
                    cancel,
                    back,
                } => {
                    let (replies, wake) = (replies.clone(), wake.clone());
                    std::thread::Builder::new()
                        .name("demray loader".into())
                        .spawn(move || load(files, &options, &cancel, &back, &replies, &wake))
                        .expect("the operating system refused a thread");
                }
                Request::Loaded {
                    files,
                    dem,
                    pictured,
                    ..
                } => match dem {
                    Ok(dem) => {
                        let coarse = pictured.is_some();
                        coarse_pictured = pictured;
                        let dem = Arc::new(*dem);
                        accumulating = None; // a picture of the old terrain
                        drop(renderers.take()); // free the old terrain's caches first
                        map_copy = None;
                        mapped = None;
                        highs = None;
                        let mut full = Renderer::new(dem.clone());
                        full.set_backend(backend.clone());
                        let preview = full.sharing_load();
                        let load = Box::new(full.sharing_load());
                        renderers = Some((full, preview));
                        reply(Reply::Opened {
                            dem,
                            files,
                            coarse,
                            load,
                        });
                    }
                    Err(e) => reply(Reply::OpenFailed {
                        files,
                        message: e.to_string(),
                    }),
                },
                Request::Map {
                    generation,
                    view,
                    cancel,
                } => {
                    let Some((full, _)) = renderers.as_ref() else {
                        continue;
                    };
                    // A bad ramp file is named before any shading is done.
                    let ramp = match view.ramp.as_deref().map(Ramp::preset_or_file).transpose() {
                        Ok(ramp) => ramp,
                        Err(e) => {
                            reply(Reply::RenderFailed {
                                generation,
                                message: e.to_string(),
                            });
                            continue;
                        }
                    };
                    let dem = full.dem();
                    let copy = map_copy
                        .get_or_insert_with(|| dem.decimated(MAP_SIDE))
                        .as_ref();
                    let whole = view.whole();
                    // `shown`: for a window, where it lies (see `Reply::Mapped`) and the part of
                    // the terrain's map to show, its first pixel and size.
                    type Shown = Option<([f64; 4], [u32; 2], [u32; 2])>;
                    let shade = |terrain: &Dem, shown: Shown, cells: f64, last: bool| {
                        let start = std::time::Instant::now();
                        match render_map(terrain, &view.settings, &cancel) {
                            Ok(map) => {
                                let mut image = picture(terrain, &map, ramp.as_ref());
                                let overlays = &view.overlays;
                                if let Err(e) = draw_on_map(
                                    terrain,
                                    map.camera,
                                    overlays,
                                    view.labels,
                                    &mut image,
                                ) {
                                    reply(Reply::RenderFailed {
                                        generation,
                                        message: e.to_string(),
                                    });
                                    return false;
                                }
                                let image = match shown {
                                    Some((_, [x, y], [w, h])) => image.crop(x, y, w, h),
                                    None => image,
                                };
                                reply(Reply::Mapped {
                                    generation,
                                    view: whole.clone(),
                                    placed: shown.map(|(placed, ..)| placed),
                                    grid: [dem.width, dem.height],
                                    last,
                                    image,
                                    ms: start.elapsed().as_secs_f64() * 1e3,
                                    pixel_size: terrain.cell_size,
                                    cells_per_pixel: cells,
                                });
                                true
                            }
                            Err(MapError::Cancelled) => false,
                            Err(e) => {
                                reply(Reply::RenderFailed {
                                    generation,
                                    message: e.to_string(),
                                });
                                false
                            }
                        }
                    };
                    // The whole map first (for a window, unless the one shown already is it),
                    // then the window.
                    if view.window.is_none() || mapped.as_ref() != Some(&whole) {
                        let terrain = copy.unwrap_or(dem);
                        let cells = (dem.width - 1) as f64 / (terrain.width - 1).max(1) as f64;
                        let last = view.window.is_none();
                        mapped = shade(terrain, None, cells, last).then_some(whole.clone());
                        if mapped.is_none() {
                            continue;
                        }
                        if let Some(pictured) = coarse_pictured.take() {
                            let _ = pictured.send(());
                        }
                    }
                    if let Some(window) = view.window {
                        // Shaded with the terrain beyond it, shown without.
                        let highs = highs.get_or_insert_with(|| Highs::of(dem));
                        let (terrain, around) = window.terrain(dem, &view.settings, Some(highs));
                        let (first, size) = window.pixels_within(around);
                        let shown = Some((window.placed(), first, size));
                        shade(&terrain, shown, window.step as f64, true);
                    }
                }
                Request::Render {
                    generation,
                    scene,
                    quality,
                    samples_at_rest,
                    cancel,
                } => {
                    let Some((full, preview)) = renderers.as_mut() else {
                        continue;
                    };
                    let (renderer, other, scene) = match quality {
                        Quality::Full => (full, &*preview, scene),
                        Quality::Preview => {
                            let scene = Box::new(preview_mesh(&scene, preview.dem()));
                            (preview, &*full, scene)
                        }
                    };
                    let mut progress = |stage| reply(Reply::Progress { generation, stage });
                    let rendered = renderer.render(&scene, &cancel, &mut progress);
                    let plated = rendered.and_then(|mut frame| {
                        draw_scene_plate(&mut frame.image, &scene, renderer.dem())
                            .map_err(|e| RenderError::Settings(e.to_string()))?;
                        Ok(frame)
                    });
                    match plated {
                        Ok(mut frame) => {
                            // What both renderers hold, the DEM and the load's products once.
                            frame.stats.memory = renderer.memory_use_with(other);
                            let change =
                                std::mem::replace(&mut frame.samples, Accumulation::new([0, 0]));
                            reply(Reply::Rendered {
                                generation,
                                quality,
                                frame,
                            });
                            if let Some(pictured) = coarse_pictured.take() {
                                let _ = pictured.send(());
                            }
                            // Refined by a renderer sharing what this one made, so that what
                            // does not depend on the view (the mesh, the sun's sweep) serves
                            // every sample and this one keeps its own frame for the next
                            // change.
                            if quality == Quality::Full && samples_at_rest > 1 {
                                accumulating = Some(Accumulating {
                                    renderer: renderer.sharing_everything(),
                                    generation,
                                    accumulation: Accumulation::new(scene.size),
                                    change,
                                    scene: Scene {
                                        samples: samples_at_rest,
                                        ..*scene
                                    },
                                    cancel,
                                });
                            }
                        }
                        Err(RenderError::Cancelled) => {}
                        Err(e) => reply(Reply::RenderFailed {
                            generation,
                            message: e.to_string(),
                        }),
                    }
                }
                Request::UseBackend { choice, .. } => {
                    let why_not;
                    (backend, why_not) = choice.open();
                    accumulating = None; // its samples would mix the two back ends
                    if let Some((full, preview)) = renderers.as_mut() {
                        full.set_backend(backend.clone());
                        preview.set_backend(backend.clone());
                    }
                    reply(Reply::Backend {
                        name: backend.name(),
                        why_not,
                    });
                }
            }
        }
    }
}

/// Reads `files` on the calling thread: a coarse copy first where one is quick to read, then
/// the full grid, each handed `back` to the worker; the reading's progress goes to the UI.
fn load(
    files: DemFiles,
    options: &LoadOptions,
    cancel: &Cancel,
    back: &Sender<Request>,
    replies: &Sender<Reply>,
    wake: &egui::Context,
) {
    let reply = |r: Reply| {
        let _ = replies.send(r);
        wake.request_repaint();
    };
    reply(Reply::Progress {
        generation: 0,
        stage: Stage::Surface,
    });
    let loaded = |dem, pictured: Option<Sender<()>>| {
        // The worker is gone only when the app has quit: nothing is waiting then.
        let _ = back.send(Request::Loaded {
            files: files.clone(),
            dem,
            pictured,
            cancel: cancel.clone(),
        });
    };
    // A failed coarse read is no news: the full read reports what is wrong with the file.
    if let [path] = files.paths()
        && let Ok(Some(coarse)) = load_coarse(path, options, COARSE_SIDE, cancel)
    {
        // The full grid's read takes both cores: its first picture is made before it starts.
        let (pictured, made) = channel();
        loaded(Ok(Box::new(coarse)), Some(pictured));
        let _ = made.recv_timeout(FIRST_PICTURE_WAIT);
    }
    // Every hundredth of the file at most, so a large one does not flood the UI.
    let reported = std::cell::Cell::new(0.0f32);
    let progress = |fraction: f32| {
        if fraction - reported.get() >= 0.01 || fraction >= 1.0 {
            reported.set(fraction);
            reply(Reply::Reading { fraction });
        }
    };
    loaded(
        load_mosaic_cancellable(files.paths(), options, &progress, cancel).map(Box::new),
        None,
    );
}
