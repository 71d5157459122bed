//! The desktop viewer: an eframe (wgpu) window with the latest render in a central panel,
//! the scene's controls beside it, a status bar beneath, and File > Open / Export.
//!
//! The app ([`app`]) never renders: it posts each change of the scene to the [`worker`] and
//! draws whatever finished image is newest. While a control or the image is being dragged it
//! asks for quick previews, and for the full render once the drag ends, refined by jittered
//! samples a pixel while the view rests. Dropping a file
//! anywhere opens it (several dropped together open as one mosaic, [`files`]); a file that
//! cannot be opened is reported and the previous terrain stays. Dialogs run off the UI thread ([`dialogs`]), so the window never waits.

mod animation_panel;
mod app;
mod canvas;
pub mod controls;
mod dialogs;
mod drop;
pub mod export;
mod export_dialog;
mod files;
mod map_controls;
mod status_bar;
mod tiles;
pub mod worker;

#[cfg(test)]
mod tests;

use std::path::PathBuf;

use eframe::egui;

pub use app::{ViewMode, ViewerApp};
use demray::dem::format::HeightmapScale;
use demray::render::BackendChoice;

/// Opens the viewer window on `dem` (a file, or the adjacent tiles of a mosaic; none: the DEM
/// of the last run, or `bundled`), reading files without a scale of their own at `heightmap`
/// (or the last run's).
pub fn run(
    dem: Vec<PathBuf>,
    heightmap: Option<HeightmapScale>,
    backend: Option<BackendChoice>,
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
            let mut app = ViewerApp::with_storage(cc, cc.storage, dem, heightmap, bundled);
            if let Some(choice) = backend {
                app.use_backend(choice);
            }
            Ok(Box::new(app))
        }),
    )
}
