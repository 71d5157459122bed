//! Cast shadows across each pixel's footprint. Where a shadow's edge crosses a pixel, the eye
//! sees the mean of the terrain under it, part lit and part not: one point's yes or no at the
//! pixel's centre makes the edge a staircase and turns small shadows to grain. Here the share
//! of the footprint the sun reaches is read from the sun's sweep, whose clearances (under a
//! disc, its margins) are interpolated at 4 x 4 points spread over the footprint, the
//! parallelogram the pixel covers on the plane of the surface there.
//!
//! Only pixels beside a different decision or a face turned the other way, or in a
//! penumbra, are read again: elsewhere the whole footprint shares the centre's answer. The share counts the parts of the footprint
//! that face away from the sun as unlit, which they are; shading, whose clamped cosine over
//! the footprint's normals leaves them out already, divides by the share of them that faces
//! the sun.

use glam::DVec3;
use rayon::prelude::*;

use crate::accel::sun_sweep::{SunSweep, disc_share};
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::mesh::Mesh;
use crate::pipeline::shadow::{ShadowMask, SunDisc};

/// Points read across a footprint along each of its sides.
const POINTS_PER_SIDE: usize = 4;

/// A neighbour whose share of the light differs by more than this marks a shadow's edge.
const EDGE_STEP: f32 = 1.0 / 64.0;

/// The most mesh spacings a footprint's side is read over: one seen edge-on would reach
/// across the terrain, far beyond what the pixel shows of it.
const MOST_SPACINGS: f64 = 16.0;

/// How the footprints are read: `scale` pixels wide (1 / the samples along a pixel's side)
/// under the sun's `disc`; `converging` where several samples a pixel are averaged.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootprintLight {
    pub scale: f64,
    pub disc: SunDisc,
    pub converging: bool,
}

/// The share of each pixel's footprint that the sun reaches under `horizon` (the sweep over
/// `mesh`), where a shadow's edge may cross it; `mask.sunlit` elsewhere.
pub fn sunlit_over_footprints(
    gbuffer: &GBuffer,
    mask: &ShadowMask,
    mesh: &Mesh,
    horizon: &SunSweep,
    light: FootprintLight,
) -> Vec<f32> {
    let FootprintLight {
        scale,
        disc,
        converging,
    } = light;
    let w = gbuffer.width.max(1) as usize;
    let most = MOST_SPACINGS * mesh.spacing[0].max(mesh.spacing[1]);
    gbuffer
        .texels
        .par_iter()
        .enumerate()
        .map(|(i, texel)| {
            let Some(t) = texel else { return 0.0 };
            if t.wall || !beside_an_edge(gbuffer, mask, i) {
                return mask.sunlit[i];
            }
            let centre = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
            let sides =
                gbuffer
                    .view
                    .footprint_on_plane(centre, t.point, t.smooth_normal.as_dvec3(), scale);
            let [Some(a), Some(b)] = sides.map(|s| s.map(|s| s.clamp_length_max(most))) else {
                return mask.sunlit[i];
            };
            let mut sweep = SweepReader::new(horizon, mesh, disc);
            // The footprint's corners first: where they agree, so does all of it, but for
            // shadows too small to reach a corner.
            let corners = [(-0.5, -0.5), (0.5, -0.5), (-0.5, 0.5), (0.5, 0.5)]
                .map(|(s, r)| sweep.light_at(t.point + a * s + b * r));
            let share = match corners {
                [Some(c), ..]
                    if (c == 0.0 || c == 1.0) && corners.iter().all(|k| *k == Some(c)) =>
                {
                    c
                }
                _ => match share_over(&mut sweep, t.point, [a, b], POINTS_PER_SIDE) {
                    Some(share) => share,
                    None => return mask.sunlit[i],
                },
            };
            // The sweep's edge lies a little off the exact one. Where samples are to be
            // averaged, the share is moved by how far the sweep is off at the centre, where
            // the exact decision is known, so that their mean converges to the exact one
            // (a control variate); alone, the sweep's share is the nearer. (A face turned
            // away has no exact decision of its own.)
            let corrected = converging && !mask.faces_away[i];
            let off = match corrected.then(|| sweep.light_at(t.point)) {
                Some(Some(swept)) => mask.sunlit[i] as f64 - swept,
                _ => 0.0,
            };
            (share + off).clamp(0.0, 1.0) as f32
        })
        .collect()
}

/// The mean share of the sun at `per_side` x `per_side` points spread evenly over the
/// parallelogram with sides `a` and `b` centred on `centre`; None where none lies on the
/// mesh.
fn share_over(
    sweep: &mut SweepReader,
    centre: DVec3,
    [a, b]: [DVec3; 2],
    per_side: usize,
) -> Option<f64> {
    let n = per_side as f64;
    let (mut sum, mut read) = (0.0, 0);
    for r in 0..per_side {
        for s in 0..per_side {
            let q = centre + a * ((s as f64 + 0.5) / n - 0.5) + b * ((r as f64 + 0.5) / n - 0.5);
            if let Some(light) = sweep.light_at(q) {
                sum += light;
                read += 1;
            }
        }
    }
    (read > 0).then(|| sum / read as f64)
}

/// Whether pixel `i` or one of its eight neighbours lies in a penumbra, or beside a
/// different decision or a face turned the other way (the sky counts as a shadow).
fn beside_an_edge(gbuffer: &GBuffer, mask: &ShadowMask, i: usize) -> bool {
    let (w, h) = (gbuffer.width as usize, gbuffer.height as usize);
    let (x, y) = (i % w.max(1), i / w.max(1));
    let (own, away) = (mask.sunlit[i], mask.faces_away[i]);
    if own > 0.0 && own < 1.0 {
        return true;
    }
    for ny in y.saturating_sub(1)..(y + 2).min(h) {
        for nx in x.saturating_sub(1)..(x + 2).min(w) {
            let j = ny * w + nx;
            if (mask.sunlit[j] - own).abs() > EDGE_STEP || mask.faces_away[j] != away {
                return true;
            }
        }
    }
    false
}

/// Reads the sweep's share of the sun at points of one footprint, keeping the corner values of
/// the last cell read: a footprint's points fall in few cells.
struct SweepReader<'a> {
    horizon: &'a SunSweep,
    mesh: &'a Mesh,
    disc: SunDisc,
    last: Option<((usize, usize), Corners)>,
}

/// A cell's corners as the sweep reads them: the sun's margins above the horizon under a
/// disc, else the clearances.
#[derive(Clone, Copy)]
enum Corners {
    Margins([f64; 4]),
    Clearances([f64; 4]),
}

impl<'a> SweepReader<'a> {
    fn new(horizon: &'a SunSweep, mesh: &'a Mesh, disc: SunDisc) -> SweepReader<'a> {
        SweepReader {
            horizon,
            mesh,
            disc,
            last: None,
        }
    }

    /// The share of the sun the sweep gives point `q` (its clearances or margins
    /// interpolated across its cell), or None off the mesh.
    fn light_at(&mut self, q: DVec3) -> Option<f64> {
        let cell = self.horizon.cell(self.mesh.grid_position(q))?;
        let corners = match self.last {
            Some((at, corners)) if at == (cell.i, cell.j) => corners,
            _ => {
                let corners = match self.horizon.margin_estimates(cell) {
                    Some(margins) if self.disc.radius > 0.0 => Corners::Margins(margins),
                    _ => Corners::Clearances(self.horizon.corners(cell)),
                };
                self.last = Some(((cell.i, cell.j), corners));
                corners
            }
        };
        Some(match corners {
            Corners::Margins(m) => disc_share(cell.across(m), self.disc.radius),
            Corners::Clearances(c) => disc_share(cell.across(c), 0.0),
        })
    }
}
