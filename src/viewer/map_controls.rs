//! The side panel's Overlays and Map plate groups: the vector files drawn over the terrain
//! (each shown or hidden, its colour, width and removal), labels and contours, the plate's
//! parts and the solid base. Like every control they edit the [`Scene`] in place, so they
//! are kept with the settings and written in scene files.

use eframe::egui::{self, Color32, DragValue, color_picker};

use super::app::file_name;
use super::controls::FileWanted;
use demray::carto::draw::Colour;
use demray::carto::overlay::ContourOverlay;
use demray::scene::Scene;

/// The overlays' list and what is drawn with them; says whether a file dialog to add one was
/// asked for.
pub fn overlays(ui: &mut egui::Ui, scene: &mut Scene) -> Option<FileWanted> {
    let mut wanted = None;
    let mut removed = None;
    for (i, overlay) in scene.overlays.iter_mut().enumerate() {
        ui.horizontal(|ui| {
            ui.checkbox(&mut overlay.shown, file_name(&overlay.path))
                .on_hover_text(overlay.path.display().to_string());
            colour_button(ui, &mut overlay.line);
            ui.add(
                DragValue::new(&mut overlay.width)
                    .range(0.5..=20.0)
                    .speed(0.1)
                    .suffix(" px"),
            )
            .on_hover_text("Lines' width");
            if ui.small_button("Remove").clicked() {
                removed = Some(i);
            }
        });
    }
    if let Some(i) = removed {
        scene.overlays.remove(i);
    }
    if ui
        .button("Add file…")
        .on_hover_text("A GeoJSON, GPX or shapefile (or drop one on the window)")
        .clicked()
    {
        wanted = Some(FileWanted::Overlay);
    }
    ui.checkbox(&mut scene.labels, "Labels")
        .on_hover_text("Points' names beside their markers, index contours' heights");
    let mut contours = scene.contours.is_some();
    if ui.checkbox(&mut contours, "Contours").changed() {
        scene.contours = contours.then(ContourOverlay::default);
    }
    if let Some(contours) = &mut scene.contours {
        ui.horizontal(|ui| {
            ui.add(
                DragValue::new(&mut contours.interval)
                    .range(0.1..=10_000.0)
                    .speed(1.0)
                    .prefix("every ")
                    .suffix(" m"),
            );
            ui.add(
                DragValue::new(&mut contours.index_every)
                    .range(1..=100)
                    .prefix("index every ")
                    .suffix(" lines"),
            );
            colour_button(ui, &mut contours.line);
        });
    }
    wanted
}

/// The map plate's parts over stills and exports, and the solid base under the terrain.
pub fn plate_and_base(ui: &mut egui::Ui, scene: &mut Scene) {
    let plate = &mut scene.plate;
    let mut titled = plate.title.is_some();
    ui.horizontal(|ui| {
        if ui.checkbox(&mut titled, "Title").changed() {
            plate.title = titled.then(String::new);
        }
        if let Some(title) = &mut plate.title {
            ui.text_edit_singleline(title);
        }
    });
    ui.checkbox(&mut plate.scale_bar, "Scale bar")
        .on_hover_text("In the view's metres at the target");
    ui.checkbox(&mut plate.north_arrow, "North arrow");
    ui.checkbox(&mut plate.legend, "Legend")
        .on_hover_text("The colour ramp with its heights");
    let base = &mut scene.base;
    let mut solid = base.depth.is_some();
    ui.horizontal(|ui| {
        if ui
            .checkbox(&mut solid, "Solid base")
            .on_hover_text("Walls down from the terrain's edge to a base below its lowest point")
            .changed()
        {
            base.depth = solid.then_some(DEFAULT_BASE_DEPTH_M);
        }
        if let Some(depth) = &mut base.depth {
            ui.add(
                DragValue::new(depth)
                    .range(1.0..=5000.0)
                    .speed(5.0)
                    .suffix(" m below the lowest point"),
            );
            color_picker::color_edit_button_rgb(ui, &mut base.colour);
        }
    });
    if base.depth.is_some() {
        ui.checkbox(&mut base.around_voids, "Holes at voids")
            .on_hover_text("Voids cut through the block, walled down to its bottom");
    }
}

/// The base's depth when it is first turned on.
const DEFAULT_BASE_DEPTH_M: f64 = 300.0;

/// A swatch that opens a colour picker with opacity.
fn colour_button(ui: &mut egui::Ui, colour: &mut Colour) {
    let [r, g, b, a] = colour.0;
    let mut shown = Color32::from_rgba_unmultiplied(r, g, b, a);
    if color_picker::color_edit_button_srgba(ui, &mut shown, color_picker::Alpha::OnlyBlend)
        .changed()
    {
        colour.0 = shown.to_srgba_unmultiplied();
    }
}
