//! Exporting stills: a PNG at a size of its own, rendered on a thread of its own (so the view
//! stays live while it runs), and beside it the scene file that renders it again
//! (`demray render --scene`), with the equivalent command line.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, channel};
use std::time::Instant;

use eframe::egui;

use demray::carto::plate::draw_scene_plate;
use demray::render::{RenderError, Renderer};
use demray::scene::Scene;
use demray::scene::file::{DemSource, SceneFile};
use demray::scene::flags::command_line;
use demray::stage::Stage;
use demray::support::cancel::Cancel;
use demray::support::output::{commit_together, stage_png};

/// The largest export offered (8K UHD); the renderer's own limits are larger.
pub const MAX_EXPORT_SIZE: [u32; 2] = [7680, 4320];

/// The sidecar that goes with `png`: the same name with `.json`.
pub fn sidecar_path(png: &Path) -> PathBuf {
    png.with_extension("json")
}

/// The sidecar's extra fields for the reader: the image, its command line, the render's
/// statistics. `demray render --scene` ignores them.
fn sidecar_extras(
    dem: &DemSource,
    scene: &Scene,
    png: &Path,
    stats: &demray::Stats,
) -> serde_json::Map<String, serde_json::Value> {
    let mut extras = serde_json::Map::new();
    extras.insert("image".into(), png.display().to_string().into());
    extras.insert("command_line".into(), command_line(dem, scene, png).into());
    extras.insert("stats".into(), stats.to_json());
    extras
}

/// What an export job reports.
pub enum ExportEvent {
    Stage(Stage),
    Finished(Result<ExportDone, String>),
}

pub struct ExportDone {
    pub png: PathBuf,
    pub sidecar: PathBuf,
    pub ms: f64,
}

/// An export running in the background.
pub struct ExportJob {
    pub png: PathBuf,
    pub stage: Option<Stage>,
    cancel: Cancel,
    events: Receiver<ExportEvent>,
}

impl ExportJob {
    /// Renders `scene` with `renderer` (one sharing the viewer's load: the DEM, its surface
    /// and mipmap are not made again) and writes the PNG and its sidecar.
    pub fn start(
        renderer: Renderer,
        source: DemSource,
        scene: Scene,
        png: PathBuf,
        wake: egui::Context,
    ) -> ExportJob {
        let cancel = Cancel::new();
        let (tx, events) = channel();
        let (thread_cancel, thread_png) = (cancel.clone(), png.clone());
        std::thread::spawn(move || {
            let send = |e: ExportEvent| {
                let _ = tx.send(e);
                wake.request_repaint();
            };
            let result = export(
                renderer,
                &source,
                &scene,
                &thread_png,
                &thread_cancel,
                &mut |s| send(ExportEvent::Stage(s)),
            );
            send(ExportEvent::Finished(result));
        });
        ExportJob {
            png,
            stage: None,
            cancel,
            events,
        }
    }

    pub fn cancel(&self) {
        self.cancel.cancel();
    }

    /// The events since the last call.
    pub fn events(&self) -> impl Iterator<Item = ExportEvent> + '_ {
        self.events.try_iter()
    }
}

fn export(
    mut renderer: Renderer,
    source: &DemSource,
    scene: &Scene,
    png: &Path,
    cancel: &Cancel,
    progress: &mut dyn FnMut(Stage),
) -> Result<ExportDone, String> {
    let start = Instant::now();
    let [w, h] = scene.size;
    if w > MAX_EXPORT_SIZE[0] || h > MAX_EXPORT_SIZE[1] {
        return Err(format!(
            "{w} x {h} is larger than the largest export, {} x {}",
            MAX_EXPORT_SIZE[0], MAX_EXPORT_SIZE[1]
        ));
    }
    // Refused before the render, not after it: another file of the sidecar's name is kept.
    SceneFile::may_replace(&sidecar_path(png)).map_err(|e| e.to_string())?;
    let mut frame = renderer
        .render(scene, cancel, progress)
        .map_err(|e| match e {
            RenderError::Cancelled => "the export was cancelled".to_owned(),
            e => format!("cannot render {}: {e}", png.display()),
        })?;
    draw_scene_plate(&mut frame.image, scene, renderer.dem()).map_err(|e| e.to_string())?;
    let sidecar = sidecar_path(png);
    // The still and its settings are both written in full before either replaces a file: a
    // failure leaves an older still and its sidecar as they were.
    let still = stage_png(&frame.image, png).map_err(|e| e.to_string())?;
    let file = SceneFile::new(source.absolute(), scene.clone());
    let settings = file
        .stage(&sidecar, sidecar_extras(source, scene, png, &frame.stats))
        .map_err(|e| e.to_string())?;
    commit_together(vec![still, settings]).map_err(|e| e.to_string())?;
    Ok(ExportDone {
        png: png.to_owned(),
        sidecar,
        ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sidecar_is_a_scene_file_with_the_command_line() {
        let dem = DemSource::file("/data/a.hgt", None);
        let scene = Scene::default();
        let stats = demray::Stats::default();
        let file = SceneFile::new(dem.clone(), scene.clone());
        let json = file.to_json(sidecar_extras(
            &dem,
            &scene,
            Path::new("/x/still.png"),
            &stats,
        ));
        let text = serde_json::to_string(&json).unwrap();
        let back = SceneFile::parse(Path::new("/x/still.json"), &text).unwrap();
        assert_eq!(back, file);
        assert!(
            json["command_line"]
                .as_str()
                .unwrap()
                .starts_with("demray render /data/a.hgt -o /x/still.png --size=1280x720")
        );
        assert_eq!(
            sidecar_path(Path::new("/x/still.png")),
            Path::new("/x/still.json")
        );
    }
}
