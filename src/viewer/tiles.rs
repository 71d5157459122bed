//! An image shown as a grid of textures: a device limits a texture's side (egui refuses one
//! over it), not an image's, so a map or a render larger than the limit is cut into tiles.
//!
//! Each tile's texture holds a pixel of its neighbours on every inner side, and draws only its
//! own pixels from it, so linear filtering across a tile's edge blends the same pixels as one
//! texture would: the tiles show no seam.

use eframe::egui::{self, Color32, Rect, TextureHandle, Vec2, pos2};

use demray::pipeline::shade::Image;

/// One tile: its texture, and the image's pixels it draws and holds (`[x0, y0, x1, y1]`,
/// ends excluded; `held` is `drawn` and the bordering pixels).
struct Tile {
    texture: TextureHandle,
    drawn: [usize; 4],
    held: [usize; 4],
}

/// An image in textures no larger than the device allows.
pub(super) struct TiledTexture {
    size: [usize; 2],
    tiles: Vec<Tile>,
}

impl TiledTexture {
    /// Puts `image` into textures named after `name`, reusing `old`'s where the tiles are cut
    /// alike, with tiles at most the device's texture side.
    pub fn upload(
        ctx: &egui::Context,
        old: Option<TiledTexture>,
        name: &str,
        image: &Image,
    ) -> TiledTexture {
        let max_side = ctx.input(|i| i.max_texture_side);
        let size = [image.width as usize, image.height as usize];
        // A tile draws two pixels fewer than it holds where it has neighbours on both sides.
        let drawn_side = max_side.saturating_sub(2).max(1);
        let cuts = |n: usize| -> Vec<[usize; 2]> {
            if n <= max_side {
                return vec![[0, n]];
            }
            (0..n)
                .step_by(drawn_side)
                .map(|a| [a, (a + drawn_side).min(n)])
                .collect()
        };
        let spans: Vec<_> = cuts(size[1])
            .into_iter()
            .flat_map(|[y0, y1]| {
                cuts(size[0])
                    .into_iter()
                    .map(move |[x0, x1]| [x0, y0, x1, y1])
            })
            .collect();
        let mut old_textures = old
            .filter(|old| {
                old.size == size && old.tiles.iter().map(|t| t.drawn).eq(spans.iter().copied())
            })
            .map(|old| old.tiles.into_iter().map(|t| t.texture));
        let tiles = spans
            .into_iter()
            .enumerate()
            .map(|(k, drawn @ [x0, y0, x1, y1])| {
                let held = [
                    x0.saturating_sub(1),
                    y0.saturating_sub(1),
                    (x1 + 1).min(size[0]),
                    (y1 + 1).min(size[1]),
                ];
                let [hx0, hy0, hx1, hy1] = held;
                let pixels: Vec<[u8; 4]> = (hy0..hy1)
                    .flat_map(|y| image.pixels[y * size[0] + hx0..y * size[0] + hx1].iter())
                    .copied()
                    .collect();
                let colour = egui::ColorImage::from_rgba_unmultiplied(
                    [hx1 - hx0, hy1 - hy0],
                    pixels.as_flattened(),
                );
                let options = egui::TextureOptions::LINEAR;
                let texture = match old_textures.as_mut().and_then(Iterator::next) {
                    Some(mut texture) => {
                        texture.set(colour, options);
                        texture
                    }
                    None => ctx.load_texture(format!("{name} {k}"), colour, options),
                };
                Tile {
                    texture,
                    drawn,
                    held,
                }
            })
            .collect();
        TiledTexture { size, tiles }
    }

    /// The image's size in pixels.
    pub fn size(&self) -> [usize; 2] {
        self.size
    }

    pub fn size_vec2(&self) -> Vec2 {
        Vec2::new(self.size[0] as f32, self.size[1] as f32)
    }

    /// Paints the whole image into `dest`, clipped to what `painter` shows.
    pub fn paint(&self, painter: &egui::Painter, dest: Rect) {
        let [w, h] = self.size.map(|n| n as f32);
        let clip = painter.clip_rect();
        for tile in &self.tiles {
            let [x0, y0, x1, y1] = tile.drawn.map(|v| v as f32);
            let on_screen = |x: f32, y: f32| dest.min + Vec2::new(x / w, y / h) * dest.size();
            let area = Rect::from_min_max(on_screen(x0, y0), on_screen(x1, y1));
            if !area.intersects(clip) {
                continue;
            }
            let [hx0, hy0, hx1, hy1] = tile.held.map(|v| v as f32);
            let (tw, th) = (hx1 - hx0, hy1 - hy0);
            let uv = Rect::from_min_max(
                pos2((x0 - hx0) / tw, (y0 - hy0) / th),
                pos2((x1 - hx0) / tw, (y1 - hy0) / th),
            );
            painter.image(tile.texture.id(), area, uv, Color32::WHITE);
        }
    }
}
