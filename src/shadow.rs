//! Which visible pixels the light reaches: the decision that separates the shadow methods.
//!
//! Every method first asks whether the triangle faces the light at all (a face turned away
//! is in its own shadow); they differ only in how they decide occlusion by other terrain.

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::{Ray, View};
use crate::cancel::{Cancel, Cancelled};
use crate::eye_pass::{GBuffer, Texel};
use crate::horizon::Horizon;
use crate::light_pass::{LightPass, LightSource};
use crate::mesh::Mesh;
use crate::raster::ZBuffer;
use crate::reference::Bvh;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMethod {
    /// A sweep away from the sun gives every vertex its clearance above the shadow; the
    /// corners of a pixel's cell decide where they agree, an exact shadow ray where they do
    /// not (a point light: as the hybrid).
    #[default]
    Horizon,
    /// The light buffer decides where it is clear; an exact shadow ray where it is not.
    Hybrid,
    /// The paper: a pixel is lit when its triangle won a light-buffer sample.
    Indirect,
    /// Classic shadow mapping: the pixel's depth from the light against the light buffer's,
    /// with a slope-scaled bias.
    ShadowMap,
    /// Exact: primary rays and a shadow ray per pixel through the reference's hierarchy.
    Reference,
    /// No cast shadows (faces turned from the light are still dark).
    None,
}

impl ShadowMethod {
    pub const ALL: [ShadowMethod; 6] = [
        ShadowMethod::Horizon,
        ShadowMethod::Hybrid,
        ShadowMethod::Indirect,
        ShadowMethod::ShadowMap,
        ShadowMethod::Reference,
        ShadowMethod::None,
    ];

    pub fn needs_light_pass(self) -> bool {
        matches!(
            self,
            ShadowMethod::Indirect | ShadowMethod::ShadowMap | ShadowMethod::Hybrid
        )
    }

    pub fn needs_bvh(self) -> bool {
        matches!(
            self,
            ShadowMethod::Reference | ShadowMethod::Hybrid | ShadowMethod::Horizon
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            ShadowMethod::Horizon => "horizon",
            ShadowMethod::Hybrid => "hybrid",
            ShadowMethod::Indirect => "indirect",
            ShadowMethod::ShadowMap => "shadow-map",
            ShadowMethod::Reference => "reference",
            ShadowMethod::None => "none",
        }
    }
}

/// Per pixel: true where the light reaches the visible point.
pub struct ShadowMask {
    pub lit: Vec<bool>,
    /// Pixels that needed an exact shadow ray (hybrid and reference).
    pub rays: usize,
}

/// Offset of a shadow ray's origin along the face normal, relative to the scene's size:
/// enough to leave the triangle's own plane in f64, far below a DEM cell.
const SHADOW_RAY_OFFSET: f64 = 1e-7;

/// A face whose depth from the light changes by more than this many samples' widths across
/// one sample is too steep in the light's view for its buffer to resolve.
const MAX_DEPTH_STEP: f64 = 20.0;

/// The share of a cell's climb that a clearance must exceed to be trusted.
const HORIZON_TOLERANCE: f64 = 0.05;

/// What a method decides occlusion with: each variant holds exactly the inputs its method
/// needs, so a decision cannot start without them.
#[derive(Clone, Copy)]
pub enum Occluders<'a> {
    /// No cast shadows.
    None,
    /// The paper's lit flags.
    Indirect(&'a LightPass),
    /// Shadow mapping against the light buffer's depths.
    ShadowMap(&'a LightPass),
    /// The light buffer where it is clear, exact rays elsewhere.
    Hybrid { pass: &'a LightPass, bvh: &'a Bvh },
    /// A sun's sweep where the corners agree, exact rays elsewhere.
    Horizon { horizon: &'a Horizon, bvh: &'a Bvh },
    /// An exact shadow ray per pixel.
    Reference(&'a Bvh),
}

/// What a decision reads besides its occluders.
struct Decision<'a> {
    mesh: &'a Mesh,
    light: &'a LightSource,
}

/// The light buffer's answer for one point.
enum Verdict {
    Lit,
    Shadowed,
    Unsure,
}

impl Decision<'_> {
    fn exact(&self, bvh: &Bvh, texel: &Texel, p: DVec3, n: DVec3, to_light: DVec3) -> bool {
        let (_, radius) = self.mesh.bounding_sphere();
        let ray = Ray {
            origin: p + n * (SHADOW_RAY_OFFSET * radius.max(1.0)),
            dir: to_light,
        };
        !bvh.occluded(self.mesh, &ray, 0.0, self.light.distance(p), texel.triangle)
    }

    /// Classic shadow mapping: the nearest light sample against the point's depth, with a
    /// bias of half a sample plus the depth the surface's plane gains across one sample.
    /// A plane seen so edge-on that one sample spans many of its depths is called lit.
    fn shadow_map(&self, pass: &LightPass, p: DVec3, normal: DVec3) -> bool {
        let Some((view, buffer, sx, sy, depth)) = locate(pass, p) else {
            return true;
        };
        let (step, footprint) = (view.depth_step(p, normal), view.footprint(depth));
        if step > MAX_DEPTH_STEP * footprint {
            return true;
        }
        let bias = step + 0.5 * footprint;
        match buffer.get(sx as u32, sy as u32) {
            Some(s) => view.depth_of_nearness(s.nearness as f64) >= depth - bias,
            None => true,
        }
    }

    /// The hybrid's test of the 2 x 2 light samples whose centres surround the point. A sample votes lit
    /// when it sees the point's own triangle, nothing, or a surface no nearer the light than
    /// the point; it votes shadowed when it sees, nearer the light, a triangle farther from
    /// the point than the window spans. A nearer triangle close to the point is either the
    /// point's own slope or a small bump beside it: lit if within the slope's depth change
    /// across the window, unsure beyond. Only a unanimous vote decides.
    fn hybrid(&self, pass: &LightPass, texel: &Texel, p: DVec3, normal: DVec3) -> Verdict {
        let Some((view, buffer, sx, sy, depth)) = locate(pass, p) else {
            return Verdict::Unsure;
        };
        let (step, footprint) = (view.depth_step(p, normal), view.footprint(depth));
        if step > MAX_DEPTH_STEP * footprint {
            return Verdict::Unsure;
        }
        // Depth that fits the f32 nearness of the light buffer, whatever the scene's size.
        let epsilon = 1e-3 + depth.abs() * 1e-6;
        let slope_margin = step + 0.5 * footprint;
        let near_cells = (footprint / self.mesh.spacing[0].min(self.mesh.spacing[1]).max(1e-9))
            .ceil() as i64
            + 1;
        let own_cell = self.mesh.cell_of(texel.triangle as usize);
        let (cx, cy) = ((sx - 0.5).floor() as i64, (sy - 0.5).floor() as i64);
        let (mut lit, mut shadowed) = (0, 0);
        for y in cy..=cy + 1 {
            for x in cx..=cx + 1 {
                if x < 0 || y < 0 || x >= buffer.width() as i64 || y >= buffer.height() as i64 {
                    return Verdict::Unsure;
                }
                let Some(s) = buffer.get(x as u32, y as u32) else {
                    lit += 1;
                    continue;
                };
                let in_front = depth - view.depth_of_nearness(s.nearness as f64);
                if s.id == texel.triangle || in_front <= epsilon {
                    lit += 1;
                    continue;
                }
                let cell = self.mesh.cell_of(s.id as usize);
                let far = (cell.0 as i64 - own_cell.0 as i64)
                    .abs()
                    .max((cell.1 as i64 - own_cell.1 as i64).abs())
                    > near_cells;
                if far {
                    shadowed += 1;
                } else if in_front <= slope_margin {
                    lit += 1;
                } else {
                    return Verdict::Unsure;
                }
            }
        }
        match (lit, shadowed) {
            (_, 0) => Verdict::Lit,
            (0, _) => Verdict::Shadowed,
            _ => Verdict::Unsure,
        }
    }
}

impl Decision<'_> {
    /// The horizon's test: the clearances at the corners of the point's cell decide when
    /// they all stand clear of zero on the same side by a fraction of what the sun's ray
    /// climbs across a cell; a shadow edge through the cell, or a corner too close to call,
    /// leaves it to an exact ray.
    fn horizon(&self, horizon: &Horizon, p: DVec3) -> Verdict {
        let Some(corners) = horizon.corners(self.mesh.grid_position(p)) else {
            return Verdict::Unsure;
        };
        let tolerance = HORIZON_TOLERANCE * horizon.climb_per_spacing + 1e-3 + p.z.abs() * 1e-6;
        if corners.iter().all(|c| *c > tolerance) {
            Verdict::Lit
        } else if corners.iter().all(|c| *c < -tolerance) {
            Verdict::Shadowed
        } else {
            Verdict::Unsure
        }
    }
}

/// The light view whose buffer holds `p`, with p's position and depth in it.
fn locate(pass: &LightPass, p: DVec3) -> Option<(&View, &ZBuffer, f64, f64, f64)> {
    pass.views
        .iter()
        .zip(&pass.buffers)
        .find_map(|(view, buffer)| {
            let (sx, sy, nearness) = view.project_inside(p)?;
            Some((view, buffer, sx, sy, view.depth_of_nearness(nearness)))
        })
}

impl ShadowMask {
    /// Decides, for every pixel of `gbuffer` that shows terrain, whether `light` reaches it.
    pub fn decide(
        gbuffer: &GBuffer,
        mesh: &Mesh,
        light: &LightSource,
        occluders: Occluders,
        cancel: &Cancel,
    ) -> Result<ShadowMask, Cancelled> {
        let decision = Decision { mesh, light };
        let w = gbuffer.width as usize;
        let mut lit = vec![false; gbuffer.texels.len()];
        let rays: usize = lit
            .par_chunks_mut(w.max(1))
            .enumerate()
            .map(|(y, row)| {
                cancel.check()?;
                let mut rays = 0;
                for (x, out) in row.iter_mut().enumerate() {
                    let Some(texel) = &gbuffer.texels[y * w + x] else {
                        continue;
                    };
                    let p = gbuffer.point(texel);
                    let to_light = light.toward(p);
                    let n = texel.flat_normal.as_dvec3();
                    if n.dot(to_light) <= 0.0 {
                        continue;
                    }
                    let (verdict, bvh) = match occluders {
                        Occluders::None => (Verdict::Lit, None),
                        Occluders::Indirect(pass) => {
                            (Verdict::from(pass.lit[texel.triangle as usize]), None)
                        }
                        Occluders::ShadowMap(pass) => {
                            (Verdict::from(decision.shadow_map(pass, p, n)), None)
                        }
                        Occluders::Reference(bvh) => (Verdict::Unsure, Some(bvh)),
                        Occluders::Hybrid { pass, bvh } => {
                            (decision.hybrid(pass, texel, p, n), Some(bvh))
                        }
                        Occluders::Horizon { horizon, bvh } => {
                            (decision.horizon(horizon, p), Some(bvh))
                        }
                    };
                    *out = match (verdict, bvh) {
                        (Verdict::Lit, _) => true,
                        (Verdict::Shadowed, _) => false,
                        (Verdict::Unsure, Some(bvh)) => {
                            rays += 1;
                            decision.exact(bvh, texel, p, n, to_light)
                        }
                        // Only the methods without rays are never unsure.
                        (Verdict::Unsure, None) => true,
                    };
                }
                Ok(rays)
            })
            .try_reduce(|| 0, |a, b| Ok(a + b))?;
        Ok(ShadowMask { lit, rays })
    }
}

impl From<bool> for Verdict {
    fn from(lit: bool) -> Verdict {
        if lit { Verdict::Lit } else { Verdict::Shadowed }
    }
}

/// Share of terrain pixels whose decision differs between two masks of the same G-buffer.
pub fn disagreement(gbuffer: &GBuffer, a: &ShadowMask, b: &ShadowMask) -> f64 {
    let (mut terrain, mut differ) = (0usize, 0usize);
    for (i, t) in gbuffer.texels.iter().enumerate() {
        if t.is_some() {
            terrain += 1;
            differ += (a.lit[i] != b.lit[i]) as usize;
        }
    }
    if terrain == 0 {
        0.0
    } else {
        differ as f64 / terrain as f64
    }
}
