//! One z-buffer scan-line rasteriser for both passes (the paper's steps 4 and 5).
//!
//! Coverage: vertices are snapped to 1/256 pixel and every edge test is exact integer
//! arithmetic with the top-left rule, so the triangles of a closed mesh cover each pixel
//! centre exactly once (no cracks, no double hits). Each row's span is solved for directly
//! from the three edge equations, so only covered pixels are visited.
//!
//! Depth: the buffer keeps, per pixel, the *nearness* (1 / Ze for a perspective view, a
//! linear depth for an orthographic one; larger is nearer), which is linear in screen space,
//! packed above the triangle's id in one `u64`. Triangles are drawn in parallel and a pixel
//! is updated with an atomic maximum, so the result is the same whatever the thread order:
//! the nearest triangle wins, and on exact ties the lower id.
//!
//! Clipping: a triangle reaching behind the near plane or outside a guard band of
//! `GUARD_BAND` pixels is clipped in clip space before the perspective division; the
//! intersection on a shared edge is computed from its inside end in both triangles, so
//! clipped edges stay watertight too.

use std::ops::Range;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering::Relaxed};

use rayon::prelude::*;

use glam::DVec3;

use crate::camera::{ClipVertex, View, box_corners};
use crate::lod::{BLOCK, Levels};
use crate::mesh::Mesh;

/// Half-width in pixels of the region around the image centre where vertices are kept
/// unclipped. 2^15 keeps fixed-point coordinates within 2^24 so that edge equations
/// (products of two coordinates plus a sum) stay far below 2^63.
const GUARD_BAND: f64 = 32768.0;
const SUBPIXEL: f64 = 256.0;
const CHUNK: usize = 1 << 14;
/// Bounding boxes of at most this many pixels are tested pixel by pixel, not by spans.
const SMALL_BOX_PIXELS: i64 = 6;

/// The operation was cancelled by its caller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cancelled")]
pub struct Cancelled;

/// What a pixel of a z-buffer holds once something was drawn there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub nearness: f32,
    pub id: u32,
}

/// A depth buffer with the id of the nearest triangle at each pixel.
pub struct ZBuffer {
    width: u32,
    height: u32,
    texels: Vec<AtomicU64>,
}

impl ZBuffer {
    pub fn new(width: u32, height: u32) -> ZBuffer {
        let n = width as usize * height as usize;
        ZBuffer {
            width,
            height,
            texels: (0..n).map(|_| AtomicU64::new(0)).collect(),
        }
    }

    /// `old`'s memory cleared for a `width` x `height` buffer (grown if it is too small), or
    /// a new buffer when there is none.
    pub fn reused(old: Option<ZBuffer>, width: u32, height: u32) -> ZBuffer {
        let Some(mut old) = old else {
            return ZBuffer::new(width, height);
        };
        let n = width as usize * height as usize;
        old.texels.truncate(n);
        old.clear();
        old.texels.resize_with(n, || AtomicU64::new(0));
        (old.width, old.height) = (width, height);
        old
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn len(&self) -> usize {
        self.texels.len()
    }

    pub fn is_empty(&self) -> bool {
        self.texels.is_empty()
    }

    pub fn clear(&mut self) {
        self.texels.par_iter_mut().for_each(|t| *t.get_mut() = 0);
    }

    #[inline]
    pub fn at(&self, index: usize) -> Option<Sample> {
        let v = self.texels[index].load(Relaxed);
        (v != 0).then(|| Sample {
            nearness: f32::from_bits((v >> 32) as u32),
            id: u32::MAX - v as u32,
        })
    }

    #[inline]
    pub fn get(&self, x: u32, y: u32) -> Option<Sample> {
        self.at(y as usize * self.width as usize + x as usize)
    }

    /// Keeps (nearness, id) at `index` if it is nearer than what is there.
    #[inline]
    pub fn offer(&self, index: usize, nearness: f32, id: u32) {
        let v = ((nearness.max(f32::MIN_POSITIVE).to_bits() as u64) << 32) | (u32::MAX - id) as u64;
        let slot = &self.texels[index];
        if slot.load(Relaxed) < v {
            slot.fetch_max(v, Relaxed);
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cull {
    /// Draw both sides (the light pass: any surface can cast a shadow).
    Nothing,
    /// Skip triangles seen from below (the eye pass: they are hidden or the terrain's underside).
    BackFaces,
}

/// What a rasterisation did, for statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RasterStats {
    /// Triangles that reached set-up (inside the view and facing it where culling is on).
    pub set_up: usize,
    /// Triangles that had to be clipped.
    pub clipped: usize,
    /// Cells in view tested one by one, and the triangles of blocks drawn coarser: the
    /// work of walking the mesh.
    pub walked: usize,
    /// Blocks drawn coarser than the mesh.
    pub coarse_blocks: usize,
}

/// A vertex after projection: snapped to the sub-pixel grid when it needs no clipping.
#[derive(Clone, Copy)]
struct Projected {
    fixed: Fixed,
    outcode: u8,
}

/// A placeholder for a vertex not projected (it is never read).
const UNPROJECTED: Projected = Projected {
    fixed: Fixed {
        x: 0,
        y: 0,
        nearness: 0.0,
    },
    outcode: 0,
};

fn outcode(c: &ClipVertex, near: f64) -> u8 {
    let g = GUARD_BAND * c.w;
    (c.w < near) as u8
        | ((c.x > g) as u8) << 1
        | ((c.x < -g) as u8) << 2
        | ((c.y > g) as u8) << 3
        | ((c.y < -g) as u8) << 4
}

/// Signed distance of `c` to clip plane `k` (inside when >= 0).
fn plane_distance(c: &ClipVertex, k: usize, near: f64) -> f64 {
    let g = GUARD_BAND * c.w;
    match k {
        0 => c.w - near,
        1 => g - c.x,
        2 => g + c.x,
        3 => g - c.y,
        _ => g + c.y,
    }
}

/// What to draw of a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Detail {
    /// Every triangle, with its own id (the light pass: its flags are per triangle).
    Triangles,
    /// Each block at the coarsest stride that moves none of its points by more than
    /// `max_error_px` pixels, flat blocks at stride 16, with ids after the mesh's (the eye
    /// pass; 0 coarsens flat blocks alone).
    Adaptive { max_error_px: f64 },
}

impl Detail {
    /// The level of each block of `mesh` in `view`, None where every triangle is drawn.
    fn levels(self, mesh: &Mesh, view: &View) -> Option<Levels> {
        match self {
            Detail::Triangles => None,
            Detail::Adaptive { max_error_px } => {
                Some(
                    mesh.blocks
                        .levels(view, max_error_px, &mesh.positions, mesh.cols),
                )
            }
        }
    }
}

/// Calls `draw(vertex indices, id)` for what is drawn of the cells in `rows` and `columns`
/// of the grid, row by row, so that neighbouring triangles share their vertices in cache:
/// blocks at their `levels` (every triangle without them), and a cell drawn whole for which
/// `skip_cell(its north-west vertex)` holds not at all. Column ranges must start on a block's
/// edge, so that each block is drawn once.
fn for_each_primitive(
    mesh: &Mesh,
    rows: Range<usize>,
    columns: Range<usize>,
    levels: Option<&Levels>,
    skip_cell: impl Fn(usize) -> bool,
    mut draw: impl FnMut([u32; 3], u32),
) {
    let cells_x = mesh.cols.saturating_sub(1);
    for j in rows {
        for i in columns.clone() {
            if let Some(levels) = levels
                && let Some(block) = mesh.blocks.block_of_cell(i, j)
                && levels.is_coarse(block)
            {
                if mesh.blocks.origin(block) == (i, j) {
                    for (k, t) in mesh.blocks.triangles(levels, block, mesh.cols).enumerate() {
                        draw(t, mesh.block_primitive_id(block, k));
                    }
                }
                continue;
            }
            if skip_cell(j * mesh.cols + i) {
                continue;
            }
            let first_id = 2 * (j * cells_x + i);
            for (k, indices) in mesh.cell_triangles(i, j).into_iter().enumerate() {
                draw(indices, (first_id + k) as u32);
            }
        }
    }
}

/// Draws what `detail` asks of `mesh` seen by `view` into `buffer` (which must match the
/// view's size and be cleared by the caller).
pub fn rasterise(
    view: &View,
    mesh: &Mesh,
    cull: Cull,
    detail: Detail,
    buffer: &ZBuffer,
    cancelled: &(dyn Fn() -> bool + Sync),
) -> Result<RasterStats, Cancelled> {
    debug_assert_eq!((buffer.width, buffer.height), (view.width, view.height));
    let near = view.near();
    let target = Target::new(view, buffer, cull);
    let clip_of = |p: glam::Vec3| view.clip(view.to_eye(p.as_dvec3()));
    let project = |p: &glam::Vec3| {
        let clip = clip_of(*p);
        let outcode = outcode(&clip, near);
        let fixed = if outcode == 0 {
            target.snap(&clip)
        } else {
            Fixed {
                x: 0,
                y: 0,
                nearness: 0.0,
            }
        };
        Projected { fixed, outcode }
    };
    let set_up = AtomicUsize::new(0);
    let clipped = AtomicUsize::new(0);
    let walked = AtomicUsize::new(0);
    let triangles = mesh.triangle_count();
    let levels = detail.levels(mesh, view);
    // Walk the grid a band of cell rows per task: no index arithmetic per triangle beyond an
    // addition, and neighbouring triangles share their vertices in cache. Each vertex is
    // shared by up to six triangles, so a band projects and snaps its vertices once, into a
    // buffer small enough to stay in cache. Bands are whole rows of flat blocks, so a block's
    // fan finds all its vertices in its band.
    let (cells_x, cells_y) = (mesh.cols.saturating_sub(1), mesh.rows.saturating_sub(1));
    let band = (CHUNK / cells_x.max(1)).max(1).next_multiple_of(BLOCK);
    (0..cells_y.div_ceil(band))
        .into_par_iter()
        .try_for_each(|chunk| {
            if cancelled() {
                return Err(Cancelled);
            }
            let (mut local_set_up, mut local_clipped) = (0, 0);
            let local_walked = std::cell::Cell::new(0);
            let rows = chunk * band..((chunk + 1) * band).min(cells_y);
            let first = rows.start * mesh.cols;
            let mut projected = vec![UNPROJECTED; (rows.len() + 1) * mesh.cols];
            // A band is cut into blocks' widths of columns, and a piece whose bounding box lies
            // wholly outside the view is neither projected nor drawn: a close view, or a light
            // view cut down to what the eye sees, leaves most of the mesh outside.
            for i0 in (0..cells_x).step_by(BLOCK) {
                let columns = i0..(i0 + BLOCK).min(cells_x);
                let vertex_rows = || (rows.start..=rows.end).map(|j| j * mesh.cols);
                let (mut lo, mut hi) = (glam::Vec3::INFINITY, glam::Vec3::NEG_INFINITY);
                for row in vertex_rows() {
                    for p in &mesh.positions[row + columns.start..=row + columns.end] {
                        (lo, hi) = (lo.min(*p), hi.max(*p));
                    }
                }
                if target.misses_box(view, lo.as_dvec3(), hi.as_dvec3()) {
                    continue;
                }
                for row in vertex_rows() {
                    for k in row + columns.start..=row + columns.end {
                        projected[k - first] = project(&mesh.positions[k]);
                    }
                }
                let projected = &projected;
                // Far away most cells are smaller than a pixel: one test of their four corners
                // spares both triangles' set-up when no pixel centre falls inside.
                let skip_cell = |a: usize| {
                    local_walked.set(local_walked.get() + 1);
                    let a = a - first;
                    let corners =
                        [a, a + 1, a + mesh.cols, a + mesh.cols + 1].map(|k| projected[k]);
                    corners.iter().all(|c| c.outcode == 0)
                        && target.centres_within(corners.map(|c| c.fixed)).is_none()
                };
                for_each_primitive(
                    mesh,
                    rows.clone(),
                    columns,
                    levels.as_ref(),
                    skip_cell,
                    |indices, id| {
                        if id as usize >= triangles {
                            local_walked.set(local_walked.get() + 1);
                        }
                        let [a, b, c] = indices.map(|v| projected[v as usize - first]);
                        if a.outcode & b.outcode & c.outcode != 0 {
                            return; // wholly outside one plane
                        }
                        if a.outcode | b.outcode | c.outcode == 0 {
                            local_set_up +=
                                target.fixed_triangle([a.fixed, b.fixed, c.fixed], id) as usize;
                        } else {
                            local_clipped += 1;
                            let clip = indices.map(|v| clip_of(mesh.positions[v as usize]));
                            local_set_up += target.clipped_triangle(clip, id, near) as usize;
                        }
                    },
                );
            }
            set_up.fetch_add(local_set_up, Relaxed);
            clipped.fetch_add(local_clipped, Relaxed);
            walked.fetch_add(local_walked.get(), Relaxed);
            Ok(())
        })?;
    Ok(RasterStats {
        set_up: set_up.into_inner(),
        clipped: clipped.into_inner(),
        walked: walked.into_inner(),
        coarse_blocks: levels.as_ref().map_or(0, Levels::coarse),
    })
}

/// A vertex snapped to the sub-pixel grid, with its nearness.
#[derive(Clone, Copy)]
struct Fixed {
    x: i64,
    y: i64,
    nearness: f64,
}

struct Target<'a> {
    buffer: &'a ZBuffer,
    half_width: f64,
    half_height: f64,
    cull: Cull,
}

impl<'a> Target<'a> {
    fn new(view: &View, buffer: &'a ZBuffer, cull: Cull) -> Self {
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
    fn misses_box(&self, view: &View, lo: DVec3, hi: DVec3) -> bool {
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

    fn snap(&self, c: &ClipVertex) -> Fixed {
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
    fn centres_within<const N: usize>(&self, points: [Fixed; N]) -> Option<[i64; 4]> {
        let (w, h) = (self.buffer.width as i64, self.buffer.height as i64);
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

    /// Clips against the near plane and the guard band, then draws the pieces.
    fn clipped_triangle(&self, v: [ClipVertex; 3], id: u32, near: f64) -> bool {
        let mut poly = [v[0]; 9];
        poly[1] = v[1];
        poly[2] = v[2];
        let mut len = 3;
        let mut next = [v[0]; 9];
        for k in 0..5 {
            let mut out = 0;
            for i in 0..len {
                let (p, q) = (poly[i], poly[(i + 1) % len]);
                let (dp, dq) = (plane_distance(&p, k, near), plane_distance(&q, k, near));
                if dp >= 0.0 {
                    next[out] = p;
                    out += 1;
                }
                if (dp >= 0.0) != (dq >= 0.0) {
                    // From the inside end, so both triangles on an edge get the same point.
                    let (inside, outside, di, d_o) = if dp >= 0.0 {
                        (p, q, dp, dq)
                    } else {
                        (q, p, dq, dp)
                    };
                    let s = di / (di - d_o);
                    next[out] = ClipVertex {
                        x: inside.x + s * (outside.x - inside.x),
                        y: inside.y + s * (outside.y - inside.y),
                        w: inside.w + s * (outside.w - inside.w),
                        d: inside.d + s * (outside.d - inside.d),
                    };
                    out += 1;
                }
            }
            std::mem::swap(&mut poly, &mut next);
            len = out;
            if len < 3 {
                return false;
            }
        }
        let mut any = false;
        for i in 1..len - 1 {
            any |= self.triangle([poly[0], poly[i], poly[i + 1]], id);
        }
        any
    }

    /// Draws one triangle whose vertices lie in front of the near plane and inside the guard
    /// band. Returns whether it got past culling.
    fn triangle(&self, v: [ClipVertex; 3], id: u32) -> bool {
        self.fixed_triangle(v.map(|c| self.snap(&c)), id)
    }

    fn fixed_triangle(&self, [a, mut b, mut c]: [Fixed; 3], id: u32) -> bool {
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
        let w = self.buffer.width as i64;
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
fn floor_div(n: i64, d: i64) -> i64 {
    let q = n / d;
    if n % d != 0 && ((n < 0) != (d < 0)) {
        q - 1
    } else {
        q
    }
}

#[inline]
fn ceil_div(n: i64, d: i64) -> i64 {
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
    use crate::dem::Dem;
    use crate::surface::Surface;
    use glam::DVec3;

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

    /// Draws each primitive alone (through the clipper) and counts how often each pixel is hit.
    fn counts(view: &View, mesh: &Mesh, detail: Detail) -> Vec<u32> {
        let mut hits = vec![0u32; (view.width * view.height) as usize];
        let rows = 0..mesh.rows.saturating_sub(1);
        let levels = detail.levels(mesh, view);
        for_each_primitive(
            mesh,
            rows,
            0..mesh.cols.saturating_sub(1),
            levels.as_ref(),
            |_| false,
            |indices, id| {
                let single = ZBuffer::new(view.width, view.height);
                let v =
                    indices.map(|k| view.clip(view.to_eye(mesh.positions[k as usize].as_dvec3())));
                Target::new(view, &single, Cull::Nothing).clipped_triangle(v, id, view.near());
                for (i, h) in hits.iter_mut().enumerate() {
                    *h += single.at(i).is_some() as u32;
                }
            },
        );
        hits
    }

    fn plane(cols: usize, rows: usize) -> Mesh {
        let dem = Dem::from_heights(cols, rows, vec![0.0; cols * rows], [7.3, 5.9]);
        Mesh::build(&Surface::fit(&dem), 1.0, 1.0).unwrap()
    }

    #[test]
    fn a_plane_larger_than_the_view_covers_every_pixel_exactly_once() {
        // Seen from above at an odd angle with a wide field, so that edges cross pixel centres
        // at every slope.
        let view = View::perspective(
            DVec3::new(3.1, -2.7, 40.0),
            DVec3::new(1.3, 0.4, 0.0),
            0.35,
            0.5,
            37,
            29,
        )
        .unwrap();
        let mesh = plane(41, 37);
        assert_eq!(mesh.blocks.flat_count, 4, "2 x 2 whole blocks are flat");
        for detail in [Detail::Triangles, Detail::Adaptive { max_error_px: 0.0 }] {
            let hits = counts(&view, &mesh, detail);
            assert!(hits.iter().all(|h| *h == 1), "{detail:?}: {hits:?}");
        }
    }

    #[test]
    fn blocks_at_different_strides_leave_no_cracks() {
        // Ripples that grow from nothing in the west to 1.5 m in the east (never steep enough
        // to fold over in this view), seen obliquely: where a side had the coarser stride of
        // the two blocks it joins, the drop between them would show as a crack.
        let (cols, rows) = (5 * BLOCK + 1, 5 * BLOCK + 1);
        let heights = (0..cols * rows)
            .map(|k| {
                let (i, j) = ((k % cols) as f32, (k / cols) as f32);
                1.5 * (i / cols as f32).powi(2) * (i * 0.3).sin() * (j * 0.25).cos()
            })
            .collect();
        let dem = Dem::from_heights(cols, rows, heights, [1.0, 1.0]);
        let mesh = Mesh::build(&Surface::fit(&dem), 1.0, 1.0).unwrap();
        let view = View::perspective(
            DVec3::new(0.4, -45.0, 60.0),
            DVec3::new(0.0, -5.0, 0.0),
            1.6,
            0.5,
            121,
            105,
        )
        .unwrap();
        // More error than a render allows, so that most blocks are coarse.
        let max_error_px = 1.0;
        let levels = mesh
            .blocks
            .levels(&view, max_error_px, &mesh.positions, mesh.cols);
        let strides: std::collections::BTreeSet<u8> =
            (0..mesh.blocks.count()).map(|b| levels.level(b)).collect();
        assert!(strides.len() >= 3, "levels {strides:?}");
        let hits = counts(&view, &mesh, Detail::Adaptive { max_error_px });
        assert!(hits.iter().all(|h| *h == 1), "{hits:?}");
        // And exactly, whatever the view: every edge inside the grid is drawn once each way.
        let mut edges = std::collections::HashMap::new();
        let (all_rows, all_columns) = (0..rows - 1, 0..cols - 1);
        for_each_primitive(
            &mesh,
            all_rows,
            all_columns,
            Some(&levels),
            |_| false,
            |t, _| {
                for k in 0..3 {
                    *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
                }
            },
        );
        let on_rim = |v: u32| {
            let (i, j) = (v as usize % cols, v as usize / cols);
            [i == 0, j == 0, i == cols - 1, j == rows - 1]
        };
        for (&(a, b), &n) in &edges {
            let along_rim = on_rim(a).iter().zip(on_rim(b)).any(|(x, y)| *x && y);
            let back = edges.get(&(b, a)).copied().unwrap_or(0);
            assert!(
                n == 1 && (back == 1 || along_rim),
                "edge {a} -> {b}: {n} times, back {back} times"
            );
        }
    }

    #[test]
    fn clipping_at_the_near_plane_leaves_no_cracks() {
        // The eye 2 m above a plane that runs on behind it: the triangles under and behind the
        // eye are clipped, the rest reach the horizon in the middle of the image.
        let view = View::perspective(
            DVec3::new(0.3, -20.0, 2.0),
            DVec3::new(0.0, 100.0, 2.0),
            0.8,
            0.5,
            40,
            30,
        )
        .unwrap();
        for detail in [Detail::Triangles, Detail::Adaptive { max_error_px: 0.0 }] {
            let hits = counts(&view, &plane(61, 81), detail);
            assert!(hits.iter().all(|h| *h <= 1), "double coverage: {hits:?}");
            for y in 17..30 {
                for x in 0..40 {
                    assert_eq!(
                        hits[y * 40 + x],
                        1,
                        "{detail:?}: pixel ({x}, {y}) of the ground is not covered"
                    );
                }
            }
        }
    }

    #[test]
    fn nearer_triangles_win() {
        let dem = Dem::from_heights(2, 2, vec![0.0; 4], [10.0, 10.0]);
        let low = Mesh::build(&Surface::fit(&dem), 1.0, 1.0).unwrap();
        let mut high = low.clone();
        high.positions.iter_mut().for_each(|p| p.z += 5.0);
        let view =
            View::perspective(DVec3::new(0.0, 0.0, 50.0), DVec3::ZERO, 1.0, 0.1, 16, 16).unwrap();
        let buffer = ZBuffer::new(16, 16);
        let never = || false;
        rasterise(
            &view,
            &low,
            Cull::BackFaces,
            Detail::Triangles,
            &buffer,
            &never,
        )
        .unwrap();
        let before = buffer.get(8, 8).unwrap().nearness;
        rasterise(
            &view,
            &high,
            Cull::BackFaces,
            Detail::Triangles,
            &buffer,
            &never,
        )
        .unwrap();
        let after = buffer.get(8, 8).unwrap().nearness;
        assert!((before - 1.0 / 50.0).abs() < 1e-6 && (after - 1.0 / 45.0).abs() < 1e-6);
    }
}
