//! The central panel: the newest image fitted to the panel, with the pointer driving the eye
//! (drag orbits, scroll moves nearer or farther) or the picture (zoom and pan).

use eframe::egui::{self, Color32, Rect, Sense, Vec2};

use super::ViewMode;
use super::app::ViewerApp;
use super::worker::MAP_SIDE;
use demray::map::MapWindow;

/// Zoom and pan of the image in the central panel (a view of the picture, not of the scene).
#[derive(Clone, Copy, Debug)]
pub(super) struct ImageView {
    pub zoom: f32,
    pub pan: Vec2,
}

impl Default for ImageView {
    fn default() -> Self {
        ImageView {
            zoom: 1.0,
            pan: Vec2::ZERO,
        }
    }
}

impl ViewerApp {
    pub(super) fn image_panel(&mut self, ui: &mut egui::Ui) {
        if let Some(message) = self.error.clone() {
            ui.horizontal(|ui| {
                ui.colored_label(Color32::from_rgb(255, 120, 110), message.as_str());
                if ui.small_button("Dismiss").clicked() {
                    self.error = None;
                }
            });
        }
        let (rect, response) = ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        // The map is drawn at its true aspect: its pixels as wide and tall as their ground.
        let (texture, stretch) = match self.mode {
            ViewMode::ThreeD => (self.shown.as_ref().map(|s| &s.texture), 1.0),
            ViewMode::Map => {
                let map = self.map_shown.as_ref();
                let stretch = map.map_or(1.0, |m| {
                    let [east, north] = m.pixel_size;
                    let aspect = north / east;
                    if aspect.is_finite() && aspect > 0.0 {
                        aspect as f32
                    } else {
                        1.0
                    }
                });
                (map.map(|m| &m.texture), stretch)
            }
        };
        let Some(texture) = texture else {
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Rendering…",
                egui::FontId::proportional(18.0),
                ui.visuals().weak_text_color(),
            );
            return;
        };
        let image_size = texture.size_vec2() * Vec2::new(1.0, stretch);
        let mut view = self.views[self.mode as usize];
        let fit = (rect.width() / image_size.x).min(rect.height() / image_size.y);
        let dest = Rect::from_center_size(rect.center() + view.pan, image_size * fit * view.zoom);
        texture.paint(&ui.painter_at(rect), dest);
        if self.mode == ViewMode::Map {
            self.map_window(ui, rect, dest);
        }

        // Dragging orbits the eye, scrolling moves it nearer or farther; the sliders follow.
        if response.dragged_by(egui::PointerButton::Primary) {
            let d = response.drag_delta();
            match self.mode {
                ViewMode::ThreeD => self.scene.orbit(d.x as f64 * 0.3, d.y as f64 * 0.3, 1.0),
                ViewMode::Map => view.pan += d, // the map pans; the sun sliders act on it
            }
        }
        if response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
        {
            view.pan += response.drag_delta();
        }
        if response.hovered() {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            if scroll != 0.0 {
                match self.mode {
                    ViewMode::ThreeD => self.scene.orbit(0.0, 0.0, (-scroll as f64 * 0.002).exp()),
                    ViewMode::Map => {
                        view.zoom = (view.zoom * (scroll * 0.002).exp()).clamp(0.1, 40.0)
                    }
                }
            }
            if zoom != 1.0 {
                view.zoom = (view.zoom * zoom).clamp(0.1, 20.0);
            }
        }
        if response.double_clicked() {
            view = ImageView::default();
        }
        self.views[self.mode as usize] = view;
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
}

impl ViewerApp {
    /// Over the whole map drawn at `dest`, the window made on it where there is one; and the
    /// window the panel `rect` wants: where a map shaded from a coarse copy is magnified past
    /// its pixels, the part in view (and half as much again on every side, to pan into) at
    /// about a sample a screen pixel.
    fn map_window(&mut self, ui: &egui::Ui, rect: Rect, dest: Rect) {
        let Some(whole) = self.map_shown.as_ref() else {
            return;
        };
        let [w, h] = whole.grid;
        let s = whole.cells_per_pixel as f32;
        // The whole map's texture spans the grid's samples from -s/2 to the last plus s/2.
        let span = Vec2::new((w - 1) as f32 + s, (h - 1) as f32 + s);
        let to_screen = |x: f32, y: f32| {
            dest.min + Vec2::new((x + s / 2.0) / span.x, (y + s / 2.0) / span.y) * dest.size()
        };
        let to_sample = |p: egui::Pos2| {
            let d = (p - dest.min) / dest.size() * span;
            (d.x - s / 2.0, d.y - s / 2.0)
        };
        let made = self
            .map_detail
            .as_ref()
            .filter(|d| d.view == whole.view && d.grid == whole.grid);
        if let Some((detail, [x0, y0, x1, y1])) = made.and_then(|d| Some((d, d.placed?))) {
            let k = detail.cells_per_pixel as f32 / 2.0;
            let [x0, y0, x1, y1] = [x0, y0, x1, y1].map(|v| v as f32);
            let area = Rect::from_min_max(to_screen(x0 - k, y0 - k), to_screen(x1 + k, y1 + k));
            detail.texture.paint(&ui.painter_at(rect), area);
        }
        let pixels = ui.ctx().pixels_per_point();
        let current = self
            .dem
            .as_ref()
            .is_some_and(|(d, _)| [d.width, d.height] == whole.grid);
        let magnified = dest.width() * pixels > whole.texture.size()[0] as f32 * 1.25;
        let seen = rect.intersect(dest);
        if !(current && s > 1.0 && magnified && seen.width() >= 1.0 && seen.height() >= 1.0) {
            self.map_window = None;
            return;
        }
        let ((x0, y0), (x1, y1)) = (to_sample(seen.min), to_sample(seen.max));
        let [x0, x1] = [x0, x1].map(|x| x.clamp(0.0, (w - 1) as f32));
        let [y0, y1] = [y0, y1].map(|y| y.clamp(0.0, (h - 1) as f32));
        let per_pixel =
            ((x1 - x0) / (seen.width() * pixels)).max((y1 - y0) / (seen.height() * pixels));
        let mut step = (per_pixel.floor() as usize).max(1);
        if let Some(now) = self.map_window {
            let covers = now.cols[0] as f32 <= x0
                && now.cols[1] as f32 >= x1
                && now.rows[0] as f32 <= y0
                && now.rows[1] as f32 >= y1;
            if covers && now.step == step {
                return;
            }
        }
        let (mx, my) = ((x1 - x0) / 2.0, (y1 - y0) / 2.0);
        let cols = [
            (x0 - mx).max(0.0) as usize,
            ((x1 + mx).ceil() as usize).min(w - 1),
        ];
        let rows = [
            (y0 - my).max(0.0) as usize,
            ((y1 + my).ceil() as usize).min(h - 1),
        ];
        let longest = (cols[1] - cols[0]).max(rows[1] - rows[0]);
        while longest / step + 1 > MAP_SIDE {
            step += 1;
        }
        self.map_window = Some(MapWindow { cols, rows, step });
    }
}
