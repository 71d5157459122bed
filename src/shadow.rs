//! Which visible pixels the light reaches: the decision that separates the shadow methods.
//!
//! Every method first asks whether the triangle faces the light at all (a face turned away
//! is in its own shadow); they differ only in how they decide occlusion by other terrain.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::camera::Ray;
use crate::eye_pass::GBuffer;
use crate::light_pass::{LightPass, LightSource};
use crate::mesh::Mesh;
use crate::raster::Cancelled;
use crate::reference::Bvh;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ShadowMethod {
    /// The paper: a pixel is lit when its triangle won a light-buffer sample.
    Indirect,
    /// Exact: a shadow ray per pixel through the reference's hierarchy.
    Reference,
    /// No cast shadows (faces turned from the light are still dark).
    None,
}

impl ShadowMethod {
    pub fn needs_light_pass(self) -> bool {
        self == ShadowMethod::Indirect
    }
    pub fn needs_bvh(self) -> bool {
        self == ShadowMethod::Reference
    }
}

/// Per pixel: true where the light reaches the visible point.
pub struct ShadowMask {
    pub lit: Vec<bool>,
}

/// Offset of a shadow ray's origin along the face normal, relative to the scene's size:
/// enough to leave the triangle's own plane in f64, far below a DEM cell.
const SHADOW_RAY_OFFSET: f64 = 1e-7;

impl ShadowMask {
    pub fn decide(
        method: ShadowMethod,
        gbuffer: &GBuffer,
        mesh: &Mesh,
        light: &LightSource,
        light_pass: Option<&LightPass>,
        bvh: Option<&Bvh>,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Result<ShadowMask, Cancelled> {
        let (_, radius) = mesh.bounding_sphere();
        let offset = SHADOW_RAY_OFFSET * radius.max(1.0);
        let w = gbuffer.width as usize;
        let mut lit = vec![false; gbuffer.texels.len()];
        lit.par_chunks_mut(w.max(1)).enumerate().try_for_each(|(y, row)| {
            if cancelled() {
                return Err(Cancelled);
            }
            for (x, out) in row.iter_mut().enumerate() {
                let Some(texel) = &gbuffer.texels[y * w + x] else { continue };
                let p = gbuffer.point(texel);
                let to_light = light.toward(p);
                let n = texel.flat_normal.as_dvec3();
                if n.dot(to_light) <= 0.0 {
                    continue;
                }
                *out = match method {
                    ShadowMethod::None => true,
                    ShadowMethod::Indirect => {
                        light_pass.expect("the indirect method needs the light pass").lit[texel.triangle as usize]
                    }
                    ShadowMethod::Reference => {
                        let bvh = bvh.expect("the reference needs its hierarchy");
                        let ray = Ray { origin: p + n * offset, dir: to_light };
                        let dist = light.distance(p);
                        !bvh.occluded(mesh, &ray, 0.0, dist, texel.triangle)
                    }
                };
            }
            Ok(())
        })?;
        Ok(ShadowMask { lit })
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
    if terrain == 0 { 0.0 } else { differ as f64 / terrain as f64 }
}

