//! The map plate: a title, a scale bar, a north arrow and the colour ramp's legend, drawn
//! over a finished still at its own size, so that they are as crisp as its pixels.
//!
//! What the plate says about the terrain comes from the view that drew it, never from a
//! formula of its own: [`PlateGeometry::of_view`] projects ground points at the target
//! through the 3-D still's [`View`] (the scale bar's metres per pixel, the direction north
//! takes in the image), [`PlateGeometry::of_map`] reads the map's cell size and
//! geotransform. [`draw_plate`] draws what is asked; [`draw_scene_plate`] and
//! [`draw_map_plate`] are the entry points for a 3-D still and for the map view.
//!
//! Sizes scale with the image's shorter side. Each part sits on a light panel in a corner
//! (title top centre, north arrow top right, scale bar bottom left, legend bottom right); a
//! part that would leave the image or overlap one already placed is left out, as is one
//! whose text would be too small to read, or whose geometry is undefined (north along the
//! line of sight, a view with no ground scale).

use glam::DVec3;
use serde::{Deserialize, Serialize};

use super::draw::{Colour, Font, Layer, LineStyle};
use crate::dem::Dem;
use crate::look::ramp::{Ramp, RampError};
use crate::map::MapCamera;
use crate::pipeline::camera::View;
use crate::pipeline::shade::{Image, Texture};
use crate::scene::Scene;

/// Which parts of the plate a still carries. Default: none.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Plate {
    /// A title across the top (None: no title).
    pub title: Option<String>,
    /// A scale bar of a round length in the view's metres at the target.
    pub scale_bar: bool,
    /// An arrow pointing north as the image shows it.
    pub north_arrow: bool,
    /// The colour ramp as a bar, labelled with its heights in metres.
    pub legend: bool,
}

impl Plate {
    /// Whether any part is asked for.
    pub fn is_empty(&self) -> bool {
        *self == Plate::default()
    }
}

/// The colour ramp over the heights it spans in the still.
#[derive(Clone, Debug)]
pub struct Legend {
    pub ramp: Ramp,
    /// The lowest and highest height in metres the ramp's shares are resolved against.
    pub range: (f32, f32),
}

/// What the plate needs to know of the view that drew the still.
#[derive(Clone, Debug, Default)]
pub struct PlateGeometry {
    /// Ground metres that one pixel spans along the image's rows, where the view has a scale.
    pub metres_per_pixel: Option<f64>,
    /// The unit direction of north in the image (x right, y down), where north is not along
    /// the line of sight.
    pub north: Option<[f64; 2]>,
    /// The ramp the terrain is coloured with, where it is.
    pub legend: Option<Legend>,
}

/// Below this share of a sideways step's length in the image, a step north is taken as
/// along the line of sight (within about a degree of it), where no arrow can show north.
const NORTH_ALONG_SIGHT: f64 = 0.02;

impl PlateGeometry {
    /// The geometry of a perspective still at `target` (in the view's local frame): ground
    /// steps from the target, sideways (horizontal, along the image's rows) and north,
    /// projected through the view itself.
    pub fn of_view(view: &View, target: DVec3) -> PlateGeometry {
        // A step short enough that the view's curvature cannot matter, long enough that
        // f64 resolves it: a thousandth of the distance to the target.
        let step = 1e-3 * view.origin.distance(target);
        let sideways = DVec3::new(view.frame.right.x, view.frame.right.y, 0.0).normalize_or_zero();
        let image_step = |direction: DVec3| -> Option<[f64; 2]> {
            let (x0, y0, _) = view.project(target)?;
            let (x1, y1, _) = view.project(target + step * direction)?;
            let d = [x1 - x0, y1 - y0];
            d.iter().all(|v| v.is_finite()).then_some(d)
        };
        let across = (sideways != DVec3::ZERO)
            .then(|| image_step(sideways))
            .flatten()
            .map(|[dx, dy]| dx.hypot(dy))
            .filter(|&px| step > 0.0 && px > 0.0);
        let north = across.and_then(|px| {
            let [dx, dy] = image_step(DVec3::Y)?;
            let length = dx.hypot(dy);
            (length > NORTH_ALONG_SIGHT * px).then(|| [dx / length, dy / length])
        });
        PlateGeometry {
            metres_per_pixel: across.map(|px| step / px),
            north,
            legend: None,
        }
    }

    /// The geometry of a map of `dem` seen by `camera`: its cells' ground size (already in
    /// metres for a DEM in degrees) over the pixels per cell, and north as its
    /// geotransform's grid has it (up where it has none: row 0 is the northern edge).
    pub fn of_map(dem: &Dem, camera: &MapCamera) -> PlateGeometry {
        let north = match &dem.georef {
            Some(georef) => {
                // The pixel step (columns, rows) that moves one unit north in the CRS.
                let t = &georef.transform;
                let det = t[1] * t[5] - t[2] * t[4];
                let (dc, dr) = (-t[2] / det, t[1] / det);
                let length = dc.hypot(dr);
                (length.is_finite() && length > 0.0).then(|| [dc / length, dr / length])
            }
            None => Some([0.0, -1.0]),
        };
        let metres = dem.cell_size[0] / camera.pixels_per_cell;
        PlateGeometry {
            metres_per_pixel: (metres.is_finite() && metres > 0.0).then_some(metres),
            north,
            legend: None,
        }
    }

    /// The same geometry with the ramp's legend.
    pub fn with_legend(self, legend: Option<Legend>) -> PlateGeometry {
        PlateGeometry { legend, ..self }
    }
}

/// What was drawn: a part asked for may be left out (see the module's rules).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Drawn {
    pub title: bool,
    /// The length the scale bar labels, in metres.
    pub scale_bar: Option<f64>,
    pub north_arrow: bool,
    /// The heights the legend labels, in metres, lowest first.
    pub legend: Option<Vec<f64>>,
}

impl Drawn {
    /// The names of the parts `plate` asks for that were left out.
    pub fn left_out(&self, plate: &Plate) -> Vec<&'static str> {
        [
            (plate.title.is_some(), self.title, "the title"),
            (plate.scale_bar, self.scale_bar.is_some(), "the scale bar"),
            (plate.north_arrow, self.north_arrow, "the north arrow"),
            (plate.legend, self.legend.is_some(), "the legend"),
        ]
        .into_iter()
        .filter(|&(asked, drawn, _)| asked && !drawn)
        .map(|(_, _, name)| name)
        .collect()
    }
}

/// Draws the plate of `scene` over `image`, a 3-D still of `scene` of `dem`: the viewer's
/// export and `demray render` call it with the finished still.
pub fn draw_scene_plate(image: &mut Image, scene: &Scene, dem: &Dem) -> Result<Drawn, RampError> {
    let plate = &scene.plate;
    if plate.is_empty() {
        return Ok(Drawn::default());
    }
    // The view of the still's pixels (their centres, unjittered).
    let geometry = match crate::render::eye_view(scene, image.width, image.height) {
        Ok(view) => PlateGeometry::of_view(&view, scene.local_target()),
        Err(_) => PlateGeometry::default(),
    };
    let legend = match (plate.legend, scene.material.texture) {
        (true, Texture::Elevation) => Some(Legend {
            ramp: Ramp::preset_or_file(&scene.ramp)?,
            range: dem.height_range(),
        }),
        _ => None,
    };
    Ok(draw_plate(image, plate, &geometry.with_legend(legend)))
}

/// Draws `plate` over `image`, a map of `dem` seen by `camera`, coloured by `ramp` if it is.
pub fn draw_map_plate(
    image: &mut Image,
    plate: &Plate,
    dem: &Dem,
    camera: &MapCamera,
    ramp: Option<&Ramp>,
) -> Drawn {
    let legend = ramp.filter(|_| plate.legend).map(|ramp| Legend {
        ramp: ramp.clone(),
        range: dem.height_range(),
    });
    draw_plate(
        image,
        plate,
        &PlateGeometry::of_map(dem, camera).with_legend(legend),
    )
}

/// The plate's ink and the panels under it.
const INK: Colour = Colour([0x1e, 0x1e, 0x1e, 255]);
const PANEL: Colour = Colour([255, 255, 255, 0xc8]);
/// Text smaller than this many pixels is not drawn: its part is left out.
const MIN_TEXT_PX: f32 = 8.0;

/// Sizes in pixels, from the image's shorter side.
struct Sizes {
    margin: f32,
    pad: f32,
    text: f32,
    title: f32,
}

impl Sizes {
    fn of(image: &Image) -> Sizes {
        let side = image.width.min(image.height) as f32;
        Sizes {
            margin: (0.025 * side).max(2.0),
            pad: (0.012 * side).max(1.0),
            text: 0.035 * side,
            title: 0.06 * side,
        }
    }
}

/// A rectangle in pixels: left, top, right, bottom.
#[derive(Clone, Copy, Debug)]
struct Rect([f32; 4]);

impl Rect {
    fn overlaps(&self, other: &Rect) -> bool {
        let ([l0, t0, r0, b0], [l1, t1, r1, b1]) = (self.0, other.0);
        l0 < r1 && l1 < r0 && t0 < b1 && t1 < b0
    }

    fn inside(&self, width: u32, height: u32) -> bool {
        let [l, t, r, b] = self.0;
        l >= 0.0 && t >= 0.0 && r <= width as f32 && b <= height as f32
    }

    fn corners(&self) -> Vec<[f32; 2]> {
        let [l, t, r, b] = self.0;
        vec![[l, t], [r, t], [r, b], [l, b]]
    }
}

/// The parts placed so far: a new one is drawn only where it fits beside them.
struct Placer {
    layer: Layer,
    placed: Vec<Rect>,
    width: u32,
    height: u32,
}

impl Placer {
    /// Lays a panel at `rect` if it fits, and says whether it did.
    fn place(&mut self, rect: Rect) -> bool {
        let fits =
            rect.inside(self.width, self.height) && !self.placed.iter().any(|p| p.overlaps(&rect));
        if fits {
            self.layer.fill(&[rect.corners()], PANEL);
            self.placed.push(rect);
        }
        fits
    }
}

/// Draws the parts of `plate` that `geometry` allows over `image`.
pub fn draw_plate(image: &mut Image, plate: &Plate, geometry: &PlateGeometry) -> Drawn {
    let mut drawn = Drawn::default();
    let sizes = Sizes::of(image);
    let Some(layer) = Layer::new(image.width, image.height) else {
        return drawn;
    };
    if plate.is_empty() || sizes.text < MIN_TEXT_PX {
        return drawn;
    }
    let font = Font::bundled();
    let mut placer = Placer {
        layer,
        placed: Vec::new(),
        width: image.width,
        height: image.height,
    };
    let mut top = sizes.margin;
    if let Some(title) = plate.title.as_deref().filter(|t| !t.trim().is_empty())
        && let Some(bottom) = draw_title(&mut placer, &font, &sizes, title)
    {
        drawn.title = true;
        top = bottom + sizes.margin;
    }
    if plate.scale_bar
        && let Some(metres) = geometry.metres_per_pixel
    {
        drawn.scale_bar = draw_scale_bar(&mut placer, &font, &sizes, metres);
    }
    if plate.north_arrow
        && let Some(north) = geometry.north
    {
        drawn.north_arrow = draw_north_arrow(&mut placer, &font, &sizes, north, top);
    }
    if plate.legend
        && let Some(legend) = &geometry.legend
    {
        drawn.legend = draw_legend(&mut placer, &font, &sizes, legend);
    }
    placer.layer.over(image);
    drawn
}

/// The title centred at the top, shrunk to fit the width; the bottom of its panel.
fn draw_title(placer: &mut Placer, font: &Font, sizes: &Sizes, title: &str) -> Option<f32> {
    let room = placer.width as f32 - 2.0 * (sizes.margin + sizes.pad);
    let [wide, _] = font.measure(title, sizes.title);
    let size = if wide > room {
        sizes.title * room / wide
    } else {
        sizes.title
    };
    if size < MIN_TEXT_PX {
        return None;
    }
    let [width, line] = font.measure(title, size);
    let left = (placer.width as f32 - width) / 2.0;
    let panel = Rect([
        left - sizes.pad,
        sizes.margin,
        left + width + sizes.pad,
        sizes.margin + line + 2.0 * sizes.pad,
    ]);
    if !placer.place(panel) {
        return None;
    }
    let baseline = sizes.margin + sizes.pad + font.ascent(size);
    placer
        .layer
        .text(font, [left, baseline], size, title, INK, None);
    Some(panel.0[3])
}

/// The largest 1, 2 or 5 times a power of ten not above `limit` (positive).
pub fn round_length(limit: f64) -> f64 {
    let power = 10f64.powf(limit.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * power)
        .find(|&v| v <= limit * (1.0 + 1e-12))
        .unwrap_or(power)
}

/// A length as a scale bar labels it: metres below a kilometre, kilometres from one.
pub fn length_label(metres: f64) -> String {
    if metres >= 1000.0 {
        format!("{} km", metres / 1000.0)
    } else {
        format!("{metres} m")
    }
}

/// The scale bar at the bottom left: a bar of a round length, at most a third of the
/// image's width, labelled above its middle.
fn draw_scale_bar(
    placer: &mut Placer,
    font: &Font,
    sizes: &Sizes,
    metres_per_pixel: f64,
) -> Option<f64> {
    let most_px = placer.width as f64 / 3.0;
    let length = round_length(metres_per_pixel * most_px);
    let bar_px = (length / metres_per_pixel) as f32;
    let label = length_label(length);
    let [label_width, line] = font.measure(&label, sizes.text);
    let thickness = (0.3 * sizes.text).round().max(2.0);
    let width = bar_px.max(label_width);
    let left = sizes.margin;
    let bottom = placer.height as f32 - sizes.margin;
    let panel = Rect([
        left,
        bottom - 2.0 * sizes.pad - line - 0.3 * sizes.text - thickness,
        left + width + 2.0 * sizes.pad,
        bottom,
    ]);
    if !bar_px.is_finite() || !placer.place(panel) {
        return None;
    }
    // The bar starts on a pixel's edge, so that its left end is sharp.
    let x0 = (left + sizes.pad + (width - bar_px) / 2.0).round();
    let y1 = (bottom - sizes.pad).round();
    let bar = Rect([x0, y1 - thickness, x0 + bar_px, y1]);
    placer.layer.fill(&[bar.corners()], INK);
    let baseline = bar.0[1] - 0.3 * sizes.text - (line - font.ascent(sizes.text));
    let label_left = x0 + (bar_px - label_width) / 2.0;
    placer
        .layer
        .text(font, [label_left, baseline], sizes.text, &label, INK, None);
    Some(length)
}

/// The north arrow at the top right, below `top`: a dart along `north` (a unit vector in
/// the image) with an N beyond its tip.
fn draw_north_arrow(
    placer: &mut Placer,
    font: &Font,
    sizes: &Sizes,
    north: [f64; 2],
    top: f32,
) -> bool {
    let length = 2.2 * sizes.text;
    // The N may stand on any side, so the panel holds a circle round the arrow and its N.
    let reach = 0.5 * length + 1.2 * sizes.text;
    let centre = [
        placer.width as f32 - sizes.margin - sizes.pad - reach,
        top + sizes.pad + reach,
    ];
    let panel = Rect([
        centre[0] - reach - sizes.pad,
        centre[1] - reach - sizes.pad,
        centre[0] + reach + sizes.pad,
        centre[1] + reach + sizes.pad,
    ]);
    if !placer.place(panel) {
        return false;
    }
    let [nx, ny] = north.map(|v| v as f32);
    let (across_x, across_y) = (-ny, nx);
    let at = |along: f32, across: f32| {
        [
            centre[0] + along * nx + across * across_x,
            centre[1] + along * ny + across * across_y,
        ]
    };
    let half = 0.5 * length;
    let dart = vec![
        at(half, 0.0),
        at(-half, 0.3 * length),
        at(-0.25 * length, 0.0),
        at(-half, -0.3 * length),
    ];
    placer.layer.fill(std::slice::from_ref(&dart), INK);
    placer.layer.stroke(
        &dart,
        true,
        LineStyle {
            colour: INK,
            width: 1.0,
        },
    );
    let [n_width, line] = font.measure("N", sizes.text);
    let [cx, cy] = at(half + 0.7 * sizes.text, 0.0);
    let baseline = cy - line / 2.0 + font.ascent(sizes.text);
    placer.layer.text(
        font,
        [cx - n_width / 2.0, baseline],
        sizes.text,
        "N",
        INK,
        None,
    );
    true
}

/// The heights a legend labels between `lo` and `hi`: both ends, rounded to the metre, and
/// round heights between them no closer than `gap` metres to each other or the ends.
pub fn legend_heights(lo: f64, hi: f64, gap: f64) -> Vec<f64> {
    let (lo, hi) = (lo.round(), hi.round());
    let spaced = gap.is_finite() && gap > 0.0;
    if !spaced || hi - lo < gap {
        return if hi > lo { vec![lo, hi] } else { vec![lo] };
    }
    let power = 10f64.powf(gap.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * power)
        .find(|&s| s >= gap)
        .unwrap_or(10.0 * power);
    let mut heights = vec![lo];
    let mut h = (lo / step).floor() * step + step;
    while h <= hi - gap {
        if h - lo >= gap {
            heights.push(h);
        }
        h += step;
    }
    heights.push(hi);
    heights
}

/// The legend at the bottom right: the ramp from its lowest height (bottom) to its highest
/// (top), labelled in metres on its left.
fn draw_legend(
    placer: &mut Placer,
    font: &Font,
    sizes: &Sizes,
    legend: &Legend,
) -> Option<Vec<f64>> {
    let (lo, hi) = legend.range;
    let bar_height = (0.3 * placer.height as f32).round();
    let bar_width = (0.6 * sizes.text).round().max(2.0);
    let [_, line] = font.measure("0", sizes.text);
    let gap = if hi > lo {
        (hi - lo) as f64 * 1.4 * line as f64 / bar_height as f64
    } else {
        0.0
    };
    let heights = legend_heights(lo as f64, hi as f64, gap);
    let labels: Vec<String> = heights.iter().map(|h| format!("{h} m")).collect();
    let label_width = labels
        .iter()
        .map(|l| font.measure(l, sizes.text)[0])
        .fold(0.0, f32::max);
    let tick = 0.3 * sizes.text;
    let right = placer.width as f32 - sizes.margin;
    let bottom = placer.height as f32 - sizes.margin;
    let panel = Rect([
        right - 2.0 * sizes.pad - bar_width - tick - label_width - 0.2 * sizes.text,
        bottom - 2.0 * sizes.pad - bar_height - line,
        right,
        bottom,
    ]);
    if !placer.place(panel) {
        return None;
    }
    let bar_right = (right - sizes.pad).round();
    let bar_left = bar_right - bar_width;
    let bar_bottom = (bottom - sizes.pad - line / 2.0).round();
    let bar_top = bar_bottom - bar_height;
    // Row by row, each pixel row the colour of the height at its middle.
    for row in 0..bar_height as u32 {
        let y = bar_top + row as f32;
        let share = 1.0 - (row as f32 + 0.5) / bar_height;
        let height = lo + share * (hi - lo);
        let [r, g, b, _] = legend.ramp.colour_f32(height, legend.range);
        let byte = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
        let colour = Colour([byte(r), byte(g), byte(b), 255]);
        let strip = Rect([bar_left, y, bar_right, y + 1.0]);
        placer.layer.fill(&[strip.corners()], colour);
    }
    // Half a pixel outside, so that the outline covers no row of the ramp.
    let outline = Rect([
        bar_left - 0.5,
        bar_top - 0.5,
        bar_right + 0.5,
        bar_bottom + 0.5,
    ])
    .corners();
    let thin = LineStyle {
        colour: INK,
        width: 1.0,
    };
    placer.layer.stroke(&outline, true, thin);
    for (height, label) in heights.iter().zip(&labels) {
        let share = if hi > lo {
            ((*height as f32 - lo) / (hi - lo)).clamp(0.0, 1.0)
        } else {
            0.5
        };
        let y = bar_bottom - share * bar_height;
        placer
            .layer
            .stroke(&[[bar_left - tick, y], [bar_left, y]], false, thin);
        let [width, _] = font.measure(label, sizes.text);
        let baseline = y - line / 2.0 + font.ascent(sizes.text);
        let x = bar_left - tick - 0.2 * sizes.text - width;
        placer
            .layer
            .text(font, [x, baseline], sizes.text, label, INK, None);
    }
    Some(heights)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_lengths_are_one_two_or_five_times_a_power_of_ten() {
        for (limit, length) in [
            (1.0, 1.0),
            (1.9, 1.0),
            (2.0, 2.0),
            (4.99, 2.0),
            (7.0, 5.0),
            (999.0, 500.0),
            (1234.0, 1000.0),
            (0.03, 0.02),
        ] {
            assert_eq!(round_length(limit), length, "{limit}");
        }
        assert_eq!(length_label(2000.0), "2 km");
        assert_eq!(length_label(500.0), "500 m");
        assert_eq!(length_label(20_000.0), "20 km");
    }

    #[test]
    fn legend_labels_span_the_range_and_keep_apart() {
        let heights = legend_heights(412.4, 2913.6, 300.0);
        assert_eq!(heights.first(), Some(&412.0));
        assert_eq!(heights.last(), Some(&2914.0));
        for pair in heights.windows(2) {
            assert!(pair[1] - pair[0] >= 300.0, "{heights:?}");
        }
        assert!(heights.len() >= 4, "{heights:?}");
        assert_eq!(legend_heights(5.0, 5.0, 0.0), vec![5.0]);
        assert_eq!(legend_heights(0.0, 10.0, 50.0), vec![0.0, 10.0]);
    }

    #[test]
    fn a_map_without_georeferencing_has_north_up_and_its_cells_scale() {
        let dem = Dem::from_heights(10, 10, vec![0.0; 100], [30.0, 30.0]);
        let camera = MapCamera::covering(&dem, 2.0).unwrap();
        let geometry = PlateGeometry::of_map(&dem, &camera);
        assert_eq!(geometry.metres_per_pixel, Some(15.0));
        assert_eq!(geometry.north, Some([0.0, -1.0]));
    }

    #[test]
    fn a_plate_too_small_to_read_is_left_out_and_parts_do_not_overlap() {
        let plate = Plate {
            title: Some("Pyrenees".into()),
            scale_bar: true,
            north_arrow: true,
            legend: false,
        };
        let geometry = PlateGeometry {
            metres_per_pixel: Some(10.0),
            north: Some([0.0, -1.0]),
            legend: None,
        };
        let mut tiny = Image {
            width: 64,
            height: 48,
            pixels: vec![[90, 90, 90, 255]; 64 * 48],
        };
        assert_eq!(draw_plate(&mut tiny, &plate, &geometry), Drawn::default());
        assert!(tiny.pixels.iter().all(|p| *p == [90, 90, 90, 255]));
        let mut still = Image {
            width: 800,
            height: 500,
            pixels: vec![[90, 90, 90, 255]; 800 * 500],
        };
        let drawn = draw_plate(&mut still, &plate, &geometry);
        assert!(drawn.title && drawn.north_arrow, "{drawn:?}");
        assert_eq!(
            drawn.scale_bar,
            Some(2000.0),
            "a third of 800 px of 10 m, rounded down"
        );
        assert!(drawn.left_out(&plate).is_empty());
    }
}
