//! Exporting stills: a PNG at a size of its own, rendered on a thread of its own (so the view
//! stays live while it runs), a JSON sidecar with every setting, and the `demray render`
//! command line that reproduces the same still.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::time::Instant;

use eframe::egui;

use crate::dem::Dem;
use crate::output::{WriteError, save_png, save_text};
use crate::renderer::{RenderError, Renderer, Stage};
use crate::scene::{Light, Scene};
use crate::viewer::Heightmap;

/// The largest export offered (8K UHD); the renderer's own limits are larger.
pub const MAX_EXPORT_SIZE: [u32; 2] = [7680, 4320];

/// The sidecar that goes with `png`: the same name with `.json`.
pub fn sidecar_path(png: &Path) -> PathBuf {
    png.with_extension("json")
}

/// A DEM file, and the scale it was read at where the file has none of its own.
#[derive(Clone, Debug, PartialEq)]
pub struct DemFile {
    pub path: PathBuf,
    pub heightmap: Option<Heightmap>,
}

/// The `demray render` command that renders `scene` of the DEM `dem` into `output`.
pub fn command_line(dem: &DemFile, scene: &Scene, output: &Path) -> String {
    let join = |v: &[f64]| v.iter().map(f64::to_string).collect::<Vec<_>>().join(",");
    let rgb = |v: [f32; 3]| v.map(|c| c.to_string()).join(",");
    let m = &scene.material;
    let mut words = vec![
        "demray".to_owned(),
        "render".to_owned(),
        shell_quote(&dem.path.display().to_string()),
        "-o".to_owned(),
        shell_quote(&output.display().to_string()),
        format!("--size={}x{}", scene.size[0], scene.size[1]),
        format!("--eye={}", join(&scene.eye)),
        format!("--target={}", join(&scene.target)),
        match scene.light {
            Light::Sun { azimuth, altitude } => format!("--sun={}", join(&[azimuth, altitude])),
            Light::Point { position } => format!("--light={}", join(&position)),
        },
        format!("--f={}", scene.f),
        format!("--precision={}", scene.precision),
        format!("--lod-error={}", scene.lod_error_px),
        format!("--light-res={}", scene.light_resolution),
        format!("--shadows={}", enum_name(&scene.shadows)),
        format!("--ambient={}", rgb(m.ambient)),
        format!("--diffuse={}", rgb(m.diffuse)),
        format!("--specular={}", rgb(m.specular)),
        format!("--gloss={}", m.gloss),
        format!("--texture={}", enum_name(&m.texture)),
        format!("--normals={}", enum_name(&scene.normals)),
        format!("--exaggeration={}", scene.exaggeration),
    ];
    if scene.show_voids {
        words.push("--show-voids".to_owned());
    }
    if let Some(h) = dem.heightmap {
        words.push(format!("--png-vertical-scale={}", h.metres_per_unit));
        words.push(format!("--png-cell-size={}", h.metres_per_sample));
    }
    words.join(" ")
}

/// The lowercase name serde gives a plain enum value, which is also its command-line name.
fn enum_name(value: &impl serde::Serialize) -> String {
    serde_json::to_value(value)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// `s` as one POSIX shell word.
fn shell_quote(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || "/._-+,:=@%".contains(c));
    if plain {
        s.to_owned()
    } else {
        format!("'{}'", s.replace('\'', r"'\''"))
    }
}

/// The sidecar's content: everything needed to make the still again.
pub fn sidecar_json(
    dem: &DemFile,
    scene: &Scene,
    png: &Path,
    stats: &crate::Stats,
) -> serde_json::Value {
    serde_json::json!({
        "dem": dem.path.display().to_string(),
        "heightmap": dem.heightmap,
        "image": png.display().to_string(),
        "scene": scene,
        "command_line": command_line(dem, scene, png),
        "stats": stats.to_json(),
    })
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
    cancel: Arc<AtomicBool>,
    events: Receiver<ExportEvent>,
}

impl ExportJob {
    /// Renders `scene` of `dem` (read from `file`) and writes the PNG and its sidecar.
    pub fn start(
        dem: Arc<Dem>,
        file: DemFile,
        scene: Scene,
        png: PathBuf,
        wake: egui::Context,
    ) -> ExportJob {
        let cancel = Arc::new(AtomicBool::new(false));
        let (tx, events) = channel();
        let (thread_cancel, thread_png) = (cancel.clone(), png.clone());
        std::thread::spawn(move || {
            let send = |e: ExportEvent| {
                let _ = tx.send(e);
                wake.request_repaint();
            };
            let result = export(dem, &file, &scene, &thread_png, &thread_cancel, &mut |s| {
                send(ExportEvent::Stage(s))
            });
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
        self.cancel.store(true, Ordering::SeqCst);
    }

    /// The events since the last call.
    pub fn events(&self) -> impl Iterator<Item = ExportEvent> + '_ {
        self.events.try_iter()
    }
}

fn export(
    dem: Arc<Dem>,
    file: &DemFile,
    scene: &Scene,
    png: &Path,
    cancel: &AtomicBool,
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
    progress(Stage::Surface);
    let mut renderer = Renderer::new(dem);
    let frame = renderer
        .render(scene, &|| cancel.load(Ordering::SeqCst), progress)
        .map_err(|e| match e {
            RenderError::Cancelled => "the export was cancelled".to_owned(),
            e => format!("cannot render {}: {e}", png.display()),
        })?;
    let sidecar = sidecar_path(png);
    let text = serde_json::to_string_pretty(&sidecar_json(file, scene, png, &frame.stats))
        .map_err(|e| e.to_string())?;
    save_png(&frame.image, png).map_err(|e: WriteError| e.to_string())?;
    if let Err(e) = save_text(&text, &sidecar) {
        let _ = std::fs::remove_file(png); // a still without its settings is half an export
        return Err(e.to_string());
    }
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
    fn words_the_shell_would_split_are_quoted() {
        assert_eq!(shell_quote("/data/N42E001.hgt"), "/data/N42E001.hgt");
        assert_eq!(shell_quote("my dem's.hgt"), r"'my dem'\''s.hgt'");
        assert_eq!(shell_quote(""), "''");
    }

    #[test]
    fn the_command_line_names_every_setting() {
        let scene = Scene {
            show_voids: true,
            ..Scene::default()
        };
        let file = DemFile {
            path: "a.png".into(),
            heightmap: Some(Heightmap {
                metres_per_unit: 0.1,
                metres_per_sample: 160.0,
            }),
        };
        let line = command_line(&file, &scene, Path::new("out.png"));
        assert!(
            line.starts_with("demray render a.png -o out.png --size=1280x720 --eye=0,-10000,8000")
        );
        for flag in [
            "--sun=315,25",
            "--lod-error=0.5",
            "--shadows=horizon",
            "--texture=elevation",
            "--normals=smooth",
            "--show-voids",
            "--png-vertical-scale=0.1",
            "--png-cell-size=160",
        ] {
            assert!(line.contains(flag), "{flag} missing from {line}");
        }
        assert_eq!(
            sidecar_path(Path::new("/x/still.png")),
            Path::new("/x/still.json")
        );
    }
}
