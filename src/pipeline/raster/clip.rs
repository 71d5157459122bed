//! Clipping in clip space, before the perspective division: a triangle reaching behind the
//! near plane or outside the guard band is cut there, the intersection on a shared edge
//! computed from its inside end in both triangles, so clipped edges stay watertight.

use crate::pipeline::camera::ClipVertex;

use super::scan::{Fixed, Target};

/// Half-width in pixels of the region around the image centre where vertices are kept
/// unclipped. 2^15 keeps fixed-point coordinates within 2^24 so that edge equations
/// (products of two coordinates plus a sum) stay far below 2^63.
pub(super) const GUARD_BAND: f64 = 32768.0;

/// A vertex after projection: snapped to the sub-pixel grid when it needs no clipping.
#[derive(Clone, Copy)]
pub(super) struct Projected {
    pub fixed: Fixed,
    pub outcode: u8,
}

/// A placeholder for a vertex not projected (it is never read).
pub(super) const UNPROJECTED: Projected = Projected {
    fixed: Fixed {
        x: 0,
        y: 0,
        nearness: 0.0,
    },
    outcode: 0,
};

pub(super) fn outcode(c: &ClipVertex, near: f64) -> u8 {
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

impl Target<'_> {
    /// Clips against the near plane and the guard band, then draws the pieces.
    pub(super) fn clipped_triangle(&self, v: [ClipVertex; 3], id: u32, near: f64) -> bool {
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
}
