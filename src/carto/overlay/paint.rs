//! Drawing prepared overlays through a [`Projector`], the one code the 3-D view and the map
//! share: polygons filled per pixel from the coverage under the terrain each pixel shows,
//! lines followed over the ground and cut into the runs that are seen, markers, and labels
//! placed clear of one another.
//!
//! A line is sampled every half cell of the DEM; between two samples it is split again while
//! both are seen but lie more than a pixel apart (a close view), or while one is seen and
//! the other not, until the boundary (a ridge's silhouette, the near plane, the image's
//! margin) is found to within half a pixel. So runs end where the terrain hides them, not a
//! sample early.

use rayon::prelude::*;

use super::labels::{Placement, Rect};
use super::prepare::Prepared;
use crate::carto::draw::{Colour, Font, Layer, LineStyle};

/// How a point of the ground appears in an image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sight {
    /// Its position on the image in pixels, where it projects at all (in front of the eye,
    /// within the image's margin).
    pub at: Option<[f64; 2]>,
    /// Whether it is seen: it projects and no terrain stands in front of it.
    pub shown: bool,
    /// The light on the slope there, 0 to 1 (1 where nothing shades).
    pub shade: f32,
}

/// Where the local frame's ground points appear in one image.
pub trait Projector: Sync {
    /// The image's width and height in pixels.
    fn size(&self) -> [u32; 2];
    /// How the ground point (x, y) of the local frame appears.
    fn sight(&self, ground: [f64; 2]) -> Sight;
    /// The ground point (x, y) seen at the centre of pixel (px, py), if terrain is seen there.
    fn ground_at(&self, px: u32, py: u32) -> Option<[f64; 2]>;
}

/// Pixels beyond the image's edges within which lines are still followed, so that a line
/// leaving the image is drawn to its edge.
pub const MARGIN_PX: f64 = 32.0;

/// Splits of a step between two samples, at most (2^12 pieces).
const MAX_SPLITS: u32 = 12;

/// Text size of labels in pixels.
const LABEL_PX: f32 = 13.0;
/// The pixels along a contour line between its height labels.
const CONTOUR_LABEL_SPACING: f32 = 240.0;

/// A seen stretch of a line: image positions and the shade at each.
pub type Run = Vec<([f32; 2], f32)>;

/// The runs of the polyline `line` (closed back to its start when `closed`) that are seen,
/// following the ground every `step` metres.
pub fn trace(projector: &dyn Projector, line: &[[f64; 2]], closed: bool, step: f64) -> Vec<Run> {
    let mut tracer = Tracer {
        projector,
        runs: Vec::new(),
        current: Vec::new(),
    };
    let first = line.first().copied();
    let ends = line.iter().copied().chain(first.filter(|_| closed));
    let mut previous: Option<([f64; 2], Sight)> = None;
    for end in ends {
        let sight = projector.sight(end);
        match previous {
            None => {
                if sight.shown {
                    tracer.push(&sight);
                }
            }
            Some((start, start_sight)) => {
                let length = (end[0] - start[0]).hypot(end[1] - start[1]);
                let pieces = (length / step).ceil().clamp(1.0, 1e6) as usize;
                let mut a = (start, start_sight);
                for k in 1..=pieces {
                    let t = k as f64 / pieces as f64;
                    let g = lerp(start, end, t);
                    let b = (
                        g,
                        if k == pieces {
                            sight
                        } else {
                            projector.sight(g)
                        },
                    );
                    tracer.walk(a, b, 0);
                    a = b;
                }
            }
        }
        previous = Some((end, sight));
    }
    tracer.finish()
}

fn lerp(a: [f64; 2], b: [f64; 2], t: f64) -> [f64; 2] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
}

struct Tracer<'a> {
    projector: &'a dyn Projector,
    runs: Vec<Run>,
    current: Run,
}

impl Tracer<'_> {
    fn push(&mut self, sight: &Sight) {
        if let Some([x, y]) = sight.at {
            self.current.push(([x as f32, y as f32], sight.shade));
        }
    }

    fn end_run(&mut self) {
        let run = std::mem::take(&mut self.current);
        if run.len() >= 2 {
            self.runs.push(run);
        }
    }

    /// Extends the runs from `a`, already handled, to `b`.
    fn walk(&mut self, a: ([f64; 2], Sight), b: ([f64; 2], Sight), splits: u32) {
        let apart = match (a.1.at, b.1.at) {
            (Some(p), Some(q)) => (p[0] - q[0]).hypot(p[1] - q[1]),
            _ => f64::INFINITY,
        };
        let split = if a.1.shown == b.1.shown {
            a.1.shown && apart > 1.0
        } else {
            apart > 0.5
        };
        if split && splits < MAX_SPLITS {
            let g = lerp(a.0, b.0, 0.5);
            let middle = (g, self.projector.sight(g));
            self.walk(a, middle, splits + 1);
            self.walk(middle, b, splits + 1);
            return;
        }
        match (a.1.shown, b.1.shown) {
            (_, true) => self.push(&b.1),
            (true, false) => self.end_run(),
            (false, false) => {}
        }
    }

    fn finish(mut self) -> Vec<Run> {
        self.end_run();
        self.runs
    }
}

/// Draws `prepared` into `layer` as `projector` sees it, with labels where `labels` is on.
pub fn draw(prepared: &Prepared, projector: &dyn Projector, layer: &mut Layer, labels: bool) {
    let [width, height] = projector.size();
    fill_polygons(prepared, projector, layer);
    let font = Font::bundled();
    let mut placement = Placement::new(width, height);
    let traced_contours: Vec<(f64, bool, Vec<Run>)> = prepared
        .contours
        .as_ref()
        .map(|c| {
            c.lines
                .par_iter()
                .map(|(h, index, line)| (*h, *index, trace(projector, line, false, prepared.step)))
                .collect()
        })
        .unwrap_or_default();
    let mut index_runs = Vec::new();
    if let Some(contours) = &prepared.contours {
        let style = &contours.style;
        // Index lines over the others.
        for want_index in [false, true] {
            for (h, index, runs) in traced_contours.iter().filter(|(_, i, _)| *i == want_index) {
                let width = if *index {
                    2.0 * style.width
                } else {
                    style.width
                };
                for run in runs {
                    stroke(layer, run, style.line, width, false);
                }
                if *index {
                    index_runs.extend(runs.iter().map(|r| (*h, r)));
                }
            }
        }
    }
    let mut names = Vec::new();
    for file in &prepared.files {
        let style = &file.style;
        let lines = file.vectors.lines.iter().map(|l| (l, false));
        let rings = file.vectors.polygons.iter().flatten().map(|r| (r, true));
        let lines: Vec<_> = lines.chain(rings).collect();
        let traced: Vec<Vec<Run>> = lines
            .par_iter()
            .map(|(line, closed)| trace(projector, line, *closed, prepared.step))
            .collect();
        for run in traced.iter().flatten() {
            stroke(layer, run, style.line, style.width, style.shaded);
        }
        for point in &file.vectors.points {
            let sight = projector.sight(point.at);
            let (true, Some([x, y])) = (sight.shown, sight.at) else {
                continue;
            };
            let centre = [x as f32, y as f32];
            let outline = LineStyle {
                colour: Colour::WHITE,
                width: 1.5,
            };
            layer.disc(centre, style.marker, style.line, outline);
            placement.reserve(Rect::around(centre, style.marker + 1.0));
            if let Some(name) = point.name.as_deref().filter(|n| !n.trim().is_empty()) {
                names.push((centre, style.marker, name));
            }
        }
    }
    if labels {
        for (centre, radius, name) in names {
            let [w, h] = font.measure(name, LABEL_PX);
            if let Some(rect) = placement.beside(centre, radius, [w, h]) {
                let ascent = 0.78 * h;
                layer.text(
                    &font,
                    [rect.min[0], rect.min[1] + ascent],
                    LABEL_PX,
                    name,
                    Colour::BLACK,
                    Some(Colour::WHITE),
                );
            }
        }
        if let Some(contours) = &prepared.contours {
            for (h, run) in index_runs {
                label_contour(layer, &font, &mut placement, run, h, contours.style.line);
            }
        }
    }
}

/// Fills each file's polygons: every pixel that sees terrain takes the fill colour by the
/// coverage of the ground point it sees, so the fill follows the relief and is hidden with it.
fn fill_polygons(prepared: &Prepared, projector: &dyn Projector, layer: &mut Layer) {
    let filled: Vec<_> = prepared
        .files
        .iter()
        .filter_map(|f| Some((f.coverage.as_ref()?, f.style.fill_colour())))
        .collect();
    if filled.is_empty() {
        return;
    }
    let [width, height] = projector.size();
    let rows: Vec<Vec<(u32, usize, f32)>> = (0..height)
        .into_par_iter()
        .map(|py| {
            let mut row = Vec::new();
            for px in 0..width {
                let Some([x, y]) = projector.ground_at(px, py) else {
                    continue;
                };
                let (u, v) = prepared.to_samples.apply(x, y);
                for (k, (coverage, _)) in filled.iter().enumerate() {
                    if let Some(share) = coverage.at([u, v]).filter(|s| *s > 0.0) {
                        row.push((px, k, share));
                    }
                }
            }
            row
        })
        .collect();
    for (py, row) in rows.into_iter().enumerate() {
        for (px, k, share) in row {
            layer.blend(px, py as u32, filled[k].1, share);
        }
    }
}

/// Strokes a run in `colour`, or where `shaded` in pieces darkened by the shade along it
/// (in eighths, so that a run is a few strokes rather than one a segment).
fn stroke(layer: &mut Layer, run: &Run, colour: Colour, width: f32, shaded: bool) {
    let style = |shade: f32| {
        let [r, g, b, a] = colour.0;
        let dim = |c: u8| (c as f32 * shade).round() as u8;
        LineStyle {
            colour: Colour([dim(r), dim(g), dim(b), a]),
            width,
        }
    };
    if !shaded {
        let points: Vec<[f32; 2]> = run.iter().map(|(p, _)| *p).collect();
        layer.stroke(&points, false, style(1.0));
        return;
    }
    let level = |shade: f32| (shade.clamp(0.0, 1.0) * 8.0).round() / 8.0;
    let mut piece: Vec<[f32; 2]> = Vec::new();
    let mut piece_level = level(run[0].1);
    for &(p, shade) in run {
        piece.push(p);
        if level(shade) != piece_level {
            layer.stroke(&piece, false, style(piece_level));
            piece = vec![p];
            piece_level = level(shade);
        }
    }
    layer.stroke(&piece, false, style(piece_level));
}

/// Labels an index contour's run with its height, upright along the line, every
/// [`CONTOUR_LABEL_SPACING`] pixels where the line is straight enough and the label clear.
fn label_contour(
    layer: &mut Layer,
    font: &Font,
    placement: &mut Placement,
    run: &Run,
    height: f64,
    colour: Colour,
) {
    let text = format!("{height}");
    let [w, h] = font.measure(&text, LABEL_PX);
    let points: Vec<[f32; 2]> = run.iter().map(|(p, _)| *p).collect();
    let mut along = vec![0.0f32];
    for pair in points.windows(2) {
        let d = (pair[1][0] - pair[0][0]).hypot(pair[1][1] - pair[0][1]);
        along.push(along.last().copied().unwrap_or(0.0) + d);
    }
    let total = along.last().copied().unwrap_or(0.0);
    let half = 0.5 * w + 4.0;
    let at = |s: f32| {
        let k = along.partition_point(|a| *a < s).clamp(1, points.len() - 1);
        let (a, b) = (points[k - 1], points[k]);
        let t = ((s - along[k - 1]) / (along[k] - along[k - 1]).max(1e-6)).clamp(0.0, 1.0);
        [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
    };
    let mut s = 0.5 * CONTOUR_LABEL_SPACING.min(total);
    while s + half <= total && s >= half {
        let (a, b) = (at(s - half), at(s + half));
        let chord = (b[0] - a[0]).hypot(b[1] - a[1]);
        let mut angle = (b[1] - a[1]).atan2(b[0] - a[0]);
        // Upright: text never reads upside down.
        if angle > std::f32::consts::FRAC_PI_2 {
            angle -= std::f32::consts::PI;
        } else if angle < -std::f32::consts::FRAC_PI_2 {
            angle += std::f32::consts::PI;
        }
        let centre = at(s);
        let straight = chord >= 0.9 * 2.0 * half;
        if straight && placement.take(Rect::turned(centre, [w, h], angle)) {
            let [r, g, b, _] = colour.0;
            let opaque = Colour([r, g, b, 255]);
            layer.text_along(
                font,
                centre,
                angle,
                LABEL_PX,
                &text,
                opaque,
                Some(Colour::WHITE),
            );
            s += CONTOUR_LABEL_SPACING;
        } else {
            s += 0.25 * CONTOUR_LABEL_SPACING;
        }
    }
}
