//! Drawing over a still: anti-aliased lines, filled shapes and text in a transparent layer
//! of the still's size, laid over it once complete. What a map shows on the terrain (vector
//! overlays, labels, contours) and around it (the map plate) is drawn here.
//!
//! Shapes are rasterised by `tiny-skia` (Skia's anti-aliased scan converter, strokes with
//! joins and caps, fills with holes), text by `ab_glyph` in the bundled DejaVu Sans, whose
//! licence is beside it in `assets/fonts`. Coordinates are pixels, x right, y down, the
//! image's top left corner at (0, 0).

use std::fmt;
use std::str::FromStr;

use ab_glyph::{Font as _, FontRef, PxScale, ScaleFont as _, point};
use serde::{Deserialize, Serialize};
use tiny_skia::{
    FillRule, LineCap, LineJoin, Paint, PathBuilder, Pixmap, PixmapPaint, Stroke, Transform,
};

use crate::pipeline::shade::Image;

/// A colour with its opacity, written `#rrggbb` or `#rrggbbaa` (as in CSS), and so in scene
/// files and on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Colour(pub [u8; 4]);

impl Colour {
    pub const BLACK: Colour = Colour([0, 0, 0, 255]);
    pub const WHITE: Colour = Colour([255, 255, 255, 255]);

    /// The same colour at `alpha` (0 to 255) times its own opacity.
    pub fn faded(self, alpha: u8) -> Colour {
        let [r, g, b, a] = self.0;
        Colour([r, g, b, (a as u16 * alpha as u16 / 255) as u8])
    }

    fn paint(self) -> Paint<'static> {
        let [r, g, b, a] = self.0;
        let mut paint = Paint::default();
        paint.set_color_rgba8(r, g, b, a);
        paint.anti_alias = true;
        paint
    }
}

impl FromStr for Colour {
    type Err = String;

    fn from_str(text: &str) -> Result<Colour, String> {
        let digits = text.strip_prefix('#').unwrap_or(text);
        let wrong = || format!("'{text}' is not a colour: write #rrggbb or #rrggbbaa");
        if !matches!(digits.len(), 6 | 8) || !digits.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(wrong());
        }
        let byte =
            |i: usize| u8::from_str_radix(&digits[2 * i..2 * i + 2], 16).map_err(|_| wrong());
        let alpha = if digits.len() == 8 { byte(3)? } else { 255 };
        Ok(Colour([byte(0)?, byte(1)?, byte(2)?, alpha]))
    }
}

impl TryFrom<String> for Colour {
    type Error = String;

    fn try_from(text: String) -> Result<Colour, String> {
        text.parse()
    }
}

impl From<Colour> for String {
    fn from(colour: Colour) -> String {
        colour.to_string()
    }
}

impl fmt::Display for Colour {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        let [r, g, b, a] = self.0;
        write!(f, "#{r:02x}{g:02x}{b:02x}")?;
        if a != 255 {
            write!(f, "{a:02x}")?;
        }
        Ok(())
    }
}

/// The bundled typeface.
#[derive(Clone)]
pub struct Font(FontRef<'static>);

impl Font {
    /// DejaVu Sans, compiled into the program.
    pub fn bundled() -> Font {
        static BYTES: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
        Font(FontRef::try_from_slice(BYTES).expect("the bundled font is a valid TrueType font"))
    }

    /// The width of `text` set at `size` pixels (the em's height), and the height of its
    /// line (ascent to descent).
    pub fn measure(&self, text: &str, size: f32) -> [f32; 2] {
        let font = self.0.as_scaled(PxScale::from(size));
        let mut width = 0.0;
        let mut previous = None;
        for c in text.chars() {
            let id = font.glyph_id(c);
            if let Some(before) = previous {
                width += font.kern(before, id);
            }
            width += font.h_advance(id);
            previous = Some(id);
        }
        [width, font.ascent() - font.descent()]
    }

    /// The height of the font's ascent above the baseline at `size` pixels: where a line's
    /// baseline lies below its top.
    pub fn ascent(&self, size: f32) -> f32 {
        self.0.as_scaled(PxScale::from(size)).ascent()
    }
}

/// How a line's corners and ends are drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LineStyle {
    pub colour: Colour,
    /// Width in pixels.
    pub width: f32,
}

/// A transparent picture of a still's size, drawn on and then laid over the still.
pub struct Layer {
    pixmap: Pixmap,
}

impl Layer {
    /// A clear layer of `width` x `height` pixels, or None for an empty one.
    pub fn new(width: u32, height: u32) -> Option<Layer> {
        Some(Layer {
            pixmap: Pixmap::new(width, height)?,
        })
    }

    pub fn width(&self) -> u32 {
        self.pixmap.width()
    }

    pub fn height(&self) -> u32 {
        self.pixmap.height()
    }

    /// A polyline through `points` (closed back to the first when `closed`), round joins and
    /// caps; fewer than two points draw nothing.
    pub fn stroke(&mut self, points: &[[f32; 2]], closed: bool, style: LineStyle) {
        let Some(path) = polyline(points, closed) else {
            return;
        };
        let stroke = Stroke {
            width: style.width.max(0.0),
            line_cap: LineCap::Round,
            line_join: LineJoin::Round,
            ..Stroke::default()
        };
        let paint = style.colour.paint();
        self.pixmap
            .stroke_path(&path, &paint, &stroke, Transform::identity(), None);
    }

    /// The area inside `rings` (an outer ring and its holes, or several parts) by the
    /// even-odd rule.
    pub fn fill(&mut self, rings: &[Vec<[f32; 2]>], colour: Colour) {
        let mut builder = PathBuilder::new();
        for ring in rings.iter().filter(|r| r.len() >= 3) {
            builder.move_to(ring[0][0], ring[0][1]);
            for p in &ring[1..] {
                builder.line_to(p[0], p[1]);
            }
            builder.close();
        }
        if let Some(path) = builder.finish() {
            let paint = colour.paint();
            self.pixmap.fill_path(
                &path,
                &paint,
                FillRule::EvenOdd,
                Transform::identity(),
                None,
            );
        }
    }

    /// A disc of `radius` pixels at `centre`, filled, with an outline of `outline` width.
    pub fn disc(&mut self, centre: [f32; 2], radius: f32, fill: Colour, outline: LineStyle) {
        let Some(path) = PathBuilder::from_circle(centre[0], centre[1], radius.max(0.1)) else {
            return;
        };
        let paint = fill.paint();
        self.pixmap.fill_path(
            &path,
            &paint,
            FillRule::Winding,
            Transform::identity(),
            None,
        );
        let stroke = Stroke {
            width: outline.width,
            ..Stroke::default()
        };
        self.pixmap.stroke_path(
            &path,
            &outline.colour.paint(),
            &stroke,
            Transform::identity(),
            None,
        );
    }

    /// `text` at `size` pixels with the left end of its baseline at `at`, in `colour`,
    /// ringed by a one-pixel `halo` where one is given so that it reads over any terrain.
    pub fn text(
        &mut self,
        font: &Font,
        at: [f32; 2],
        size: f32,
        text: &str,
        colour: Colour,
        halo: Option<Colour>,
    ) {
        if let Some(halo) = halo {
            for (dx, dy) in [
                (-1, -1),
                (0, -1),
                (1, -1),
                (-1, 0),
                (1, 0),
                (-1, 1),
                (0, 1),
                (1, 1),
            ] {
                self.glyphs(
                    font,
                    [at[0] + dx as f32, at[1] + dy as f32],
                    size,
                    text,
                    halo,
                );
            }
        }
        self.glyphs(font, at, size, text, colour);
    }

    fn glyphs(&mut self, font: &Font, at: [f32; 2], size: f32, text: &str, colour: Colour) {
        let scaled = font.0.as_scaled(PxScale::from(size));
        let (width, height) = (self.pixmap.width() as i32, self.pixmap.height() as i32);
        let data = self.pixmap.data_mut();
        let mut x = at[0];
        let mut previous = None;
        for c in text.chars() {
            let id = scaled.glyph_id(c);
            if let Some(before) = previous {
                x += scaled.kern(before, id);
            }
            let glyph = id.with_scale_and_position(size, point(x, at[1]));
            x += scaled.h_advance(id);
            previous = Some(id);
            let Some(outline) = font.0.outline_glyph(glyph) else {
                continue;
            };
            let bounds = outline.px_bounds();
            outline.draw(|gx, gy, coverage| {
                let px = bounds.min.x as i32 + gx as i32;
                let py = bounds.min.y as i32 + gy as i32;
                if (0..width).contains(&px) && (0..height).contains(&py) {
                    let i = 4 * (py as usize * width as usize + px as usize);
                    blend_premultiplied(&mut data[i..i + 4], colour, coverage);
                }
            });
        }
    }

    /// `text` at `size` pixels centred on `centre` and turned by `angle` radians (clockwise,
    /// as y runs down), with the halo of [`Layer::text`]: a label along a line.
    #[allow(clippy::too_many_arguments)]
    pub fn text_along(
        &mut self,
        font: &Font,
        centre: [f32; 2],
        angle: f32,
        size: f32,
        text: &str,
        colour: Colour,
        halo: Option<Colour>,
    ) {
        let [width, line] = font.measure(text, size);
        // A margin of two pixels holds the halo and the glyphs' overhang.
        let (w, h) = (width.ceil() + 4.0, line.ceil() + 4.0);
        let Some(mut label) = Layer::new(w as u32, h as u32) else {
            return;
        };
        let ascent = font.0.as_scaled(PxScale::from(size)).ascent();
        label.text(font, [2.0, 2.0 + ascent], size, text, colour, halo);
        let transform = Transform::from_translate(centre[0], centre[1])
            .pre_rotate(angle.to_degrees())
            .pre_translate(-w / 2.0, -h / 2.0);
        self.pixmap.draw_pixmap(
            0,
            0,
            label.pixmap.as_ref(),
            &PixmapPaint::default(),
            transform,
            None,
        );
    }

    /// `colour` at `coverage` (0 to 1) over pixel (x, y); nothing outside the layer.
    pub fn blend(&mut self, x: u32, y: u32, colour: Colour, coverage: f32) {
        if x < self.width() && y < self.height() {
            let i = 4 * (y as usize * self.width() as usize + x as usize);
            blend_premultiplied(&mut self.pixmap.data_mut()[i..i + 4], colour, coverage);
        }
    }

    /// Each pixel's opacity, 0 to 255, row by row.
    pub fn opacities(&self) -> Vec<u8> {
        self.pixmap.data().chunks_exact(4).map(|p| p[3]).collect()
    }

    /// Lays the layer over `image` (of the same size): each pixel is the layer's colour over
    /// the image's by the layer's opacity there.
    pub fn over(&self, image: &mut Image) {
        debug_assert_eq!([image.width, image.height], [self.width(), self.height()]);
        for (pixel, layer) in image
            .pixels
            .iter_mut()
            .zip(self.pixmap.data().chunks_exact(4))
        {
            let a = layer[3] as u32;
            if a == 0 {
                continue;
            }
            for c in 0..3 {
                pixel[c] =
                    (layer[c] as u32 + (pixel[c] as u32 * (255 - a) + 127) / 255).min(255) as u8;
            }
            pixel[3] = (a + (pixel[3] as u32 * (255 - a) + 127) / 255).min(255) as u8;
        }
    }
}

/// `colour` at `coverage` (0 to 1) over one premultiplied RGBA pixel.
fn blend_premultiplied(pixel: &mut [u8], colour: Colour, coverage: f32) {
    let a = colour.0[3] as f32 / 255.0 * coverage.clamp(0.0, 1.0);
    for (channel, &value) in pixel.iter_mut().zip(&colour.0[..3]) {
        *channel = (value as f32 * a + *channel as f32 * (1.0 - a)).round() as u8;
    }
    pixel[3] = (255.0 * a + pixel[3] as f32 * (1.0 - a)).round() as u8;
}

fn polyline(points: &[[f32; 2]], closed: bool) -> Option<tiny_skia::Path> {
    let (first, rest) = points.split_first()?;
    if rest.is_empty() {
        return None;
    }
    let mut builder = PathBuilder::new();
    builder.move_to(first[0], first[1]);
    for p in rest {
        builder.line_to(p[0], p[1]);
    }
    if closed {
        builder.close();
    }
    builder.finish()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grey(width: u32, height: u32) -> Image {
        Image {
            width,
            height,
            pixels: vec![[100, 100, 100, 255]; (width * height) as usize],
        }
    }

    #[test]
    fn colours_read_and_write_as_css_writes_them() {
        assert_eq!("#3b7dd880".parse(), Ok(Colour([0x3b, 0x7d, 0xd8, 0x80])));
        assert_eq!("1d4f91".parse(), Ok(Colour([0x1d, 0x4f, 0x91, 255])));
        assert_eq!(Colour([0x3b, 0x7d, 0xd8, 0x80]).to_string(), "#3b7dd880");
        assert_eq!(Colour([1, 2, 3, 255]).to_string(), "#010203");
        for bad in ["#12345", "#1234567", "red", "#ggffff"] {
            assert!(bad.parse::<Colour>().is_err(), "{bad}");
        }
    }

    #[test]
    fn a_horizontal_line_covers_its_width_and_no_more() {
        let mut layer = Layer::new(40, 20).unwrap();
        let style = LineStyle {
            colour: Colour([255, 0, 0, 255]),
            width: 4.0,
        };
        layer.stroke(&[[5.0, 10.0], [35.0, 10.0]], false, style);
        let mut image = grey(40, 20);
        layer.over(&mut image);
        let at = |x: u32, y: u32| image.pixels[(y * 40 + x) as usize];
        // Rows 8 and 9, 10 and 11 lie wholly within 2 px of y = 10.
        for y in 8..12 {
            assert_eq!(at(20, y), [255, 0, 0, 255], "row {y}");
        }
        assert_eq!(at(20, 6), [100, 100, 100, 255]);
        assert_eq!(at(20, 13), [100, 100, 100, 255]);
    }

    #[test]
    fn a_translucent_fill_mixes_with_the_terrain_and_spares_its_hole() {
        let mut layer = Layer::new(30, 30).unwrap();
        let square = |a: f32, b: f32| vec![[a, a], [b, a], [b, b], [a, b]];
        layer.fill(
            &[square(0.0, 30.0), square(10.0, 20.0)],
            Colour([0, 0, 255, 128]),
        );
        let mut image = grey(30, 30);
        layer.over(&mut image);
        let at = |x: u32, y: u32| image.pixels[(y * 30 + x) as usize];
        let [r, _, b, a] = at(5, 5);
        assert!(
            (r as i32 - 50).abs() <= 1 && (b as i32 - 178).abs() <= 1,
            "{:?}",
            at(5, 5)
        );
        assert_eq!(a, 255);
        assert_eq!(at(15, 15), [100, 100, 100, 255]);
    }

    #[test]
    fn text_is_as_wide_as_measured_and_drawn_where_asked() {
        let font = Font::bundled();
        let [width, line] = font.measure("Pic de Gallinero", 16.0);
        assert!((100.0..140.0).contains(&width), "{width}");
        assert!((16.0..21.0).contains(&line), "{line}");
        let mut layer = Layer::new(200, 40).unwrap();
        layer.text(
            &font,
            [10.0, 25.0],
            16.0,
            "Pic de Gallinero",
            Colour::BLACK,
            None,
        );
        let mut image = grey(200, 40);
        layer.over(&mut image);
        let inked: Vec<u32> = (0..200)
            .filter(|&x| (0..40).any(|y| image.pixels[(y * 200 + x) as usize][0] < 50))
            .collect();
        let (left, right) = (inked[0] as f32, *inked.last().unwrap() as f32);
        assert!((left - 10.0).abs() <= 2.0, "{left}");
        assert!(
            (right - (10.0 + width)).abs() <= 3.0,
            "{right} against {}",
            10.0 + width
        );
        // Nothing above the ascent or far below the baseline.
        assert!((0..200).all(|x| image.pixels[(3 * 200 + x) as usize][0] == 100));
    }
}
