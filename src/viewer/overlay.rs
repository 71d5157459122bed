//! Files dropped on the window: the overlay while they hover, and opening them once dropped.
//! Several files dropped together are the tiles of one mosaic.

use eframe::egui::{self, Color32};

use super::app::{ViewerApp, file_name};
use super::files::DemFiles;

impl ViewerApp {
    pub(super) fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_owned())
                .collect()
        });
        if let Some(files) = DemFiles::new(dropped) {
            self.open(files);
        }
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
            (1, Some(path)) => file_name(&path),
            (1, None) => "the file".into(),
            (n, _) => format!("{n} tiles as one DEM"),
        };
        painter.text(
            screen.center(),
            egui::Align2::CENTER_CENTER,
            format!("Drop to open {what}"),
            egui::FontId::proportional(28.0),
            Color32::WHITE,
        );
    }
}
