//! The central panel: the newest image fitted to the panel, with the pointer driving the eye
//! (drag orbits, scroll moves nearer or farther) or the picture (zoom and pan).

use eframe::egui::{self, Color32, Rect, Sense, TextureHandle, Vec2};

use super::ViewMode;
use super::app::ViewerApp;
use crate::shade::Image;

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
        let image_size = texture.size_vec2() * Vec2::new(1.0, stretch);
        let mut view = self.views[self.mode as usize];
        let fit = (rect.width() / image_size.x).min(rect.height() / image_size.y);
        let dest = Rect::from_center_size(rect.center() + view.pan, image_size * fit * view.zoom);
        let uv = Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
        ui.painter_at(rect)
            .image(texture.id(), dest, uv, Color32::WHITE);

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

/// Puts `image` into `texture` (made anew, named `name`, when there is none yet). An image
/// larger than the device's textures (a render sized for an export, say) is shown from every
/// k-th pixel: egui refuses a texture over its limit.
pub(super) fn upload(
    ctx: &egui::Context,
    texture: Option<TextureHandle>,
    name: &str,
    image: &Image,
) -> TextureHandle {
    let (w, h) = (image.width as usize, image.height as usize);
    let max_side = ctx.input(|i| i.max_texture_side).max(1);
    let step = w.max(h).div_ceil(max_side);
    let colour = if step <= 1 {
        egui::ColorImage::from_rgba_unmultiplied([w, h], image.pixels.as_flattened())
    } else {
        let (sw, sh) = (w.div_ceil(step), h.div_ceil(step));
        let pixels: Vec<[u8; 4]> = (0..sh)
            .flat_map(|y| (0..sw).map(move |x| image.pixels[y * step * w + x * step]))
            .collect();
        egui::ColorImage::from_rgba_unmultiplied([sw, sh], pixels.as_flattened())
    };
    match texture {
        Some(mut texture) => {
            texture.set(colour, egui::TextureOptions::LINEAR);
            texture
        }
        None => ctx.load_texture(name, colour, egui::TextureOptions::LINEAR),
    }
}
