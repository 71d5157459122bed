//! Files dropped on the window: the overlay while one hovers, and opening it once dropped.

use eframe::egui::{self, Color32};

use super::app::{ViewerApp, file_name};

impl ViewerApp {
    pub(super) fn handle_dropped_files(&mut self, ctx: &egui::Context) {
        let dropped = ctx.input(|i| i.raw.dropped_files.first().map(|f| f.path().to_owned()));
        if let Some(path) = dropped {
            self.open(path);
        }
    }

    pub(super) fn drop_overlay(&self, ctx: &egui::Context) {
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
