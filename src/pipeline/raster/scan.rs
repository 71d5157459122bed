//! Set-up and scan conversion of one triangle: vertices snapped to 1/256 pixel, exact
//! integer edge equations with the top-left rule, and each row's span solved for directly.

use glam::DVec3;

use super::Cull;
use super::zbuffer::ZBuffer;
use crate::pipeline::camera::{ClipVertex, View, box_corners};

pub(super) const SUBPIXEL: f64 = 256.0;
/// Bounding boxes of at most this many pixels are tested pixel by pixel, not by spans.
const SMALL_BOX_PIXELS: i64 = 6;

/// A vertex snapped to the sub-pixel grid, with its nearness.
#[derive(Clone, Copy)]
pub(super) struct Fixed {
    pub x: i64,
    pub y: i64,
    pub nearness: f64,
}

pub(super) struct Target<'a> {
    buffer: &'a ZBuffer,
    half_width: f64,
    half_height: f64,
    cull: Cull,
}

impl<'a> Target<'a> {
    pub(super) fn new(view: &View, buffer: &'a ZBuffer, cull: Cull) -> Self {
        Target {
            buffer,
            half_width: view.width as f64 / 2.0,
            half_height: view.height as f64 / 2.0,
            cull,
        }
    }

    /// Whether the box from `lo` to `hi` lies wholly outside the image or before the near
    /// plane. Each side of the view is a half-space in eye space, so the box is outside when
    /// all eight of its corners are outside one of them.
    pub(super) fn misses_box(&self, view: &View, lo: DVec3, hi: DVec3) -> bool {
        let near = view.near();
        let corners = box_corners(lo, hi).map(|p| view.clip(view.to_eye(p)));
        let (hw, hh) = (self.half_width, self.half_height);
        let outside = |test: &dyn Fn(&ClipVertex) -> bool| corners.iter().all(test);
        outside(&|c| c.w < near)
            || outside(&|c| c.x < -hw * c.w)
            || outside(&|c| c.x > hw * c.w)
            || outside(&|c| c.y < -hh * c.w)
            || outside(&|c| c.y > hh * c.w)
    }

    pub(super) fn snap(&self, c: &ClipVertex) -> Fixed {
        let inv_w = 1.0 / c.w;
        Fixed {
            x: round_to_i64((self.half_width + c.x * inv_w) * SUBPIXEL),
            y: round_to_i64((self.half_height + c.y * inv_w) * SUBPIXEL),
            nearness: c.d * inv_w,
        }
    }

    /// The first and last columns and rows of the pixel centres inside the bounding box of
    /// `points` and on the image, or None when there is none.
    #[inline]
    pub(super) fn centres_within<const N: usize>(&self, points: [Fixed; N]) -> Option<[i64; 4]> {
        let (w, h) = (self.buffer.width() as i64, self.buffer.height() as i64);
        // Pixel (px, py) is sampled at its centre, (px + 0.5, py + 0.5) * SUBPIXEL. First
        // and last pixel centre at or after / before a sub-pixel coordinate; SUBPIXEL is 2^8,
        // so the rounding divisions are arithmetic shifts.
        let sub = SUBPIXEL as i64;
        let first = |lo: i64| -((sub / 2 - lo) >> 8);
        let last = |hi: i64| (hi - sub / 2) >> 8;
        let (mut lo, mut hi) = ([i64::MAX; 2], [i64::MIN; 2]);
        for p in points {
            lo = [lo[0].min(p.x), lo[1].min(p.y)];
            hi = [hi[0].max(p.x), hi[1].max(p.y)];
        }
        let (x0, x1) = (first(lo[0]).max(0), last(hi[0]).min(w - 1));
        let (y0, y1) = (first(lo[1]).max(0), last(hi[1]).min(h - 1));
        (x0 <= x1 && y0 <= y1).then_some([x0, x1, y0, y1])
    }

    /// Draws one triangle whose vertices lie in front of the near plane and inside the guard
    /// band. Returns whether it got past culling.
    pub(super) fn triangle(&self, v: [ClipVertex; 3], id: u32) -> bool {
        self.fixed_triangle(v.map(|c| self.snap(&c)), id)
    }

    pub(super) fn fixed_triangle(&self, [a, mut b, mut c]: [Fixed; 3], id: u32) -> bool {
        let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        if area == 0 {
            return false;
        }
        // A counter-clockwise triangle seen from above has a negative area in y-down pixels.
        if area > 0 && self.cull == Cull::BackFaces {
            return false;
        }
        if area < 0 {
            std::mem::swap(&mut b, &mut c);
        }
        let area = area.abs();
        let w = self.buffer.width() as i64;
        let sub = SUBPIXEL as i64;
        let Some([x0, x1, y0, y1]) = self.centres_within([a, b, c]) else {
            return true;
        };
        let edges = [Edge::new(&a, &b), Edge::new(&b, &c), Edge::new(&c, &a)];
        // Nearness as a plane over the screen, in pixel units.
        let s = 1.0 / SUBPIXEL;
        let (ax, ay) = (a.x as f64 * s, a.y as f64 * s);
        let (bx, by, cx, cy) = (
            b.x as f64 * s - ax,
            b.y as f64 * s - ay,
            c.x as f64 * s - ax,
            c.y as f64 * s - ay,
        );
        let (dn1, dn2) = (b.nearness - a.nearness, c.nearness - a.nearness);
        let inv = 1.0 / (area as f64 * s * s);
        let gx = (dn1 * cy - dn2 * by) * inv;
        let gy = (dn2 * bx - dn1 * cx) * inv;
        let lo = a.nearness.min(b.nearness).min(c.nearness);
        let hi = a.nearness.max(b.nearness).max(c.nearness);
        // Most triangles of a dense mesh span a pixel or two: test those pixel centres
        // directly, with the same integer condition the spans solve for.
        if (x1 - x0 + 1) * (y1 - y0 + 1) <= SMALL_BOX_PIXELS {
            for py in y0..=y1 {
                let yc = py * sub + sub / 2;
                for px in x0..=x1 {
                    let xc = px * sub + sub / 2;
                    if edges.iter().all(|e| e.ax * xc + e.ay * yc + e.c >= e.bias) {
                        let n =
                            a.nearness + gx * (px as f64 + 0.5 - ax) + gy * (py as f64 + 0.5 - ay);
                        self.buffer.offer(
                            py as usize * w as usize + px as usize,
                            n.clamp(lo, hi) as f32,
                            id,
                        );
                    }
                }
            }
            return true;
        }
        for py in y0..=y1 {
            let yc = py * sub + sub / 2;
            let (mut from, mut to) = (x0, x1);
            for e in &edges {
                match e.span(yc) {
                    Span::All => {}
                    Span::None => {
                        from = 1;
                        to = 0;
                    }
                    Span::From(x) => from = from.max(x),
                    Span::To(x) => to = to.min(x),
                }
            }
            if from > to {
                continue;
            }
            let row = py as usize * w as usize;
            let n_row = a.nearness + gy * (py as f64 + 0.5 - ay) - gx * ax;
            for px in from..=to {
                let n = (n_row + gx * (px as f64 + 0.5)).clamp(lo, hi);
                self.buffer.offer(row + px as usize, n as f32, id);
            }
        }
        true
    }
}

/// One edge equation E(x, y) = ax * x + ay * y + c, positive inside, in sub-pixel units.
struct Edge {
    ax: i64,
    ay: i64,
    c: i64,
    /// 0 on top and left edges (a pixel centre exactly on them is inside), 1 elsewhere.
    bias: i64,
}

enum Span {
    All,
    None,
    From(i64),
    To(i64),
}

impl Edge {
    fn new(a: &Fixed, b: &Fixed) -> Edge {
        let (ax, ay) = (-(b.y - a.y), b.x - a.x);
        let top_left = b.y < a.y || (b.y == a.y && b.x > a.x);
        Edge {
            ax,
            ay,
            c: -(ax * a.x + ay * a.y),
            bias: if top_left { 0 } else { 1 },
        }
    }

    /// The pixel columns on the inside of this edge for the row sampled at `yc`.
    #[inline]
    fn span(&self, yc: i64) -> Span {
        let sub = SUBPIXEL as i64;
        let b = self.ay * yc + self.c;
        // ax * (sub * px + sub / 2) + b >= bias  <=>  sub * ax * px >= k
        let k = self.bias - b - self.ax * (sub / 2);
        match self.ax.signum() {
            0 => {
                if b >= self.bias {
                    Span::All
                } else {
                    Span::None
                }
            }
            1 => Span::From(ceil_div(k, sub * self.ax)),
            _ => Span::To(floor_div(k, sub * self.ax)),
        }
    }
}

/// `v` rounded half up, for values inside the guard band: without SSE4.1, `f64::round` is a
/// library call, and every vertex of both passes is snapped.
#[inline]
fn round_to_i64(v: f64) -> i64 {
    let t = v + 0.5;
    let i = t as i64; // toward zero
    i - (t < i as f64) as i64
}

#[inline]
pub(super) fn floor_div(n: i64, d: i64) -> i64 {
    let q = n / d;
    if n % d != 0 && ((n < 0) != (d < 0)) {
        q - 1
    } else {
        q
    }
}

#[inline]
pub(super) fn ceil_div(n: i64, d: i64) -> i64 {
    let q = n / d;
    if n % d != 0 && ((n < 0) == (d < 0)) {
        q + 1
    } else {
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_division_rounds_the_right_way() {
        assert_eq!(
            (
                floor_div(7, 2),
                floor_div(-7, 2),
                floor_div(7, -2),
                floor_div(-6, 2)
            ),
            (3, -4, -4, -3)
        );
        assert_eq!(
            (
                ceil_div(7, 2),
                ceil_div(-7, 2),
                ceil_div(7, -2),
                ceil_div(6, 2)
            ),
            (4, -3, -3, 3)
        );
    }
}
