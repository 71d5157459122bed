//! Which visible pixels the light reaches: the decision that separates the shadow methods.
//!
//! Every method first asks whether the triangle faces the light at all (a face turned away
//! is in its own shadow); they differ only in how they decide occlusion by other terrain.

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::{Ray, View};
use crate::eye_pass::{GBuffer, Texel};
use crate::light_pass::{LightPass, LightSource};
use crate::mesh::Mesh;
use crate::raster::{Cancelled, ZBuffer};
use crate::reference::Bvh;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMethod {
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
    pub const ALL: [ShadowMethod; 5] = [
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
        matches!(self, ShadowMethod::Reference | ShadowMethod::Hybrid)
    }

    pub fn name(self) -> &'static str {
        match self {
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

/// Below this cosine between normal and light the light buffer cannot resolve a face.
const GRAZING_COS: f64 = 0.05;

/// What the inputs of a decision are.
pub struct ShadowInputs<'a> {
    pub gbuffer: &'a GBuffer,
    pub mesh: &'a Mesh,
    pub light: &'a LightSource,
    pub light_pass: Option<&'a LightPass>,
    pub bvh: Option<&'a Bvh>,
}

/// The light buffer's answer for one point.
enum Verdict {
    Lit,
    Shadowed,
    Unsure,
}

impl ShadowInputs<'_> {
    fn exact(&self, texel: &Texel, p: DVec3, n: DVec3, to_light: DVec3) -> bool {
        let bvh = self.bvh.expect("exact shadow rays need the hierarchy");
        let (_, radius) = self.mesh.bounding_sphere();
        let ray = Ray {
            origin: p + n * (SHADOW_RAY_OFFSET * radius.max(1.0)),
            dir: to_light,
        };
        !bvh.occluded(self.mesh, &ray, 0.0, self.light.distance(p), texel.triangle)
    }

    /// Classic shadow mapping: the nearest light sample against the point's depth, with a
    /// bias of half a sample plus the depth the surface gains across one sample at its slope.
    fn shadow_map(&self, p: DVec3, cos: f64) -> bool {
        let pass = self
            .light_pass
            .expect("shadow mapping needs the light pass");
        let Some((view, buffer, sx, sy, depth)) = locate(pass, p) else {
            return true;
        };
        let bias = view.footprint(depth) * (tan_from_cos(cos) + 0.5);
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
    fn hybrid(&self, texel: &Texel, p: DVec3, cos: f64) -> Verdict {
        let pass = self.light_pass.expect("the hybrid needs the light pass");
        let Some((view, buffer, sx, sy, depth)) = locate(pass, p) else {
            return Verdict::Unsure;
        };
        if cos < GRAZING_COS {
            return Verdict::Unsure;
        }
        let footprint = view.footprint(depth);
        // Depth that fits the f32 nearness of the light buffer, whatever the scene's size.
        let epsilon = 1e-3 + depth.abs() * 1e-6;
        let slope_margin = footprint * (1.5 * tan_from_cos(cos) + 0.5);
        let near_cells = (1.5 * footprint
            / self.mesh.spacing[0].min(self.mesh.spacing[1]).max(1e-9))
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

fn tan_from_cos(cos: f64) -> f64 {
    (1.0 - cos * cos).max(0.0).sqrt() / cos.max(GRAZING_COS)
}

/// The light view whose buffer holds `p`, with p's position and depth in it.
fn locate(pass: &LightPass, p: DVec3) -> Option<(&View, &ZBuffer, f64, f64, f64)> {
    pass.views
        .iter()
        .zip(&pass.buffers)
        .find_map(|(view, buffer)| {
            let (sx, sy, nearness) = view.project(p)?;
            let inside =
                sx >= 0.0 && sy >= 0.0 && sx < view.width as f64 && sy < view.height as f64;
            inside.then(|| (view, buffer, sx, sy, view.depth_of_nearness(nearness)))
        })
}

impl ShadowMask {
    pub fn decide(
        method: ShadowMethod,
        inputs: &ShadowInputs,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Result<ShadowMask, Cancelled> {
        let gbuffer = inputs.gbuffer;
        let w = gbuffer.width as usize;
        let mut lit = vec![false; gbuffer.texels.len()];
        let rays: usize = lit
            .par_chunks_mut(w.max(1))
            .enumerate()
            .map(|(y, row)| {
                if cancelled() {
                    return Err(Cancelled);
                }
                let mut rays = 0;
                for (x, out) in row.iter_mut().enumerate() {
                    let Some(texel) = &gbuffer.texels[y * w + x] else {
                        continue;
                    };
                    let p = gbuffer.point(texel);
                    let to_light = inputs.light.toward(p);
                    let n = texel.flat_normal.as_dvec3();
                    let cos = n.dot(to_light);
                    if cos <= 0.0 {
                        continue;
                    }
                    *out = match method {
                        ShadowMethod::None => true,
                        ShadowMethod::Indirect => {
                            inputs
                                .light_pass
                                .expect("the indirect method needs the light pass")
                                .lit[texel.triangle as usize]
                        }
                        ShadowMethod::ShadowMap => inputs.shadow_map(p, cos),
                        ShadowMethod::Reference => {
                            rays += 1;
                            inputs.exact(texel, p, n, to_light)
                        }
                        ShadowMethod::Hybrid => match inputs.hybrid(texel, p, cos) {
                            Verdict::Lit => true,
                            Verdict::Shadowed => false,
                            Verdict::Unsure => {
                                rays += 1;
                                inputs.exact(texel, p, n, to_light)
                            }
                        },
                    };
                }
                Ok(rays)
            })
            .try_reduce(|| 0, |a, b| Ok(a + b))?;
        Ok(ShadowMask { lit, rays })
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
