//! Files dropped on the window: the overlay while they hover, and opening them once dropped.
//! Vector files (GeoJSON, GPX, shapefiles with the files beside them) are drawn over the
//! terrain; the other files dropped together are the tiles of one DEM.

use std::path::{Path, PathBuf};

use eframe::egui::{self, Color32};

use super::app::{ViewerApp, file_name};
use super::files::DemFiles;
use demray::carto::overlay::Overlay;
use demray::carto::vector;

/// The files a shapefile's `.shp` keeps beside it, dropped with it but not drawn themselves.
const SHAPEFILE_PARTS: [&str; 4] = ["shx", "dbf", "prj", "cpg"];

fn extension_in(path: &Path, extensions: &[&str]) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| extensions.iter().any(|x| x.eq_ignore_ascii_case(e)))
}

impl ViewerApp {
    pub(super) fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_owned())
                .collect()
        });
        let (vectors, dems): (Vec<_>, Vec<_>) = dropped.into_iter().partition(|path| {
            extension_in(path, &vector::EXTENSIONS) || extension_in(path, &SHAPEFILE_PARTS)
        });
        for path in vectors {
            if extension_in(&path, &vector::EXTENSIONS) {
                self.add_overlay(path);
            }
        }
        if let Some(files) = DemFiles::new(dems) {
            self.open(files);
        }
    }

    /// Draws the vector file at `path` over the terrain, in the overlays' default style.
    pub(super) fn add_overlay(&mut self, path: PathBuf) {
        self.scene.overlays.push(Overlay {
            path,
            ..Overlay::default()
        });
    }

    pub(super) fn drop_overlay(&self, ctx: &egui::Context) {
        let (count, first) = ctx.input(|i| {
            let files = &i.raw.hovered_files;
            (files.len(), files.first().and_then(|f| f.path.clone()))
        });
        if count == 0 {
            return;
        }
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
        let what = match (count, first) {
            (1, Some(path)) if extension_in(&path, &vector::EXTENSIONS) => {
                format!("draw {} over the terrain", file_name(&path))
            }
            (1, Some(path)) => format!("open {}", file_name(&path)),
            (1, None) => "open the file".into(),
            (n, _) => format!("open {n} tiles as one DEM"),
        };
        painter.text(
            screen.center(),
            egui::Align2::CENTER_CENTER,
            format!("Drop to {what}"),
            egui::FontId::proportional(28.0),
            Color32::WHITE,
        );
    }
}
