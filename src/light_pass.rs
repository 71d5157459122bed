//! The paper's step 4: z-buffer the triangles from the light and flag every triangle that is
//! nearest to the light at one sample or more as lit.
//!
//! Faces turned away from the light are skipped: they are in their own shadow, and on a
//! height field every ray from the light meets a face turned toward it first.
//!
//! A sun is an orthographic view along its direction, fitted to the mesh's bounds. A point
//! light is a perspective view from its position fitted to the bounds when they all lie well
//! in front of it; otherwise (a light among the mountains) six 90-degree views, a cube map.

use glam::DVec3;

use crate::camera::{Frame, Projection, View};
use crate::mesh::Mesh;
use crate::raster::{Cancelled, Cull, ZBuffer, rasterise};

/// Where the light comes from, in the scene's local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LightSource {
    /// A directional light; `direction` points toward the sun (unit length).
    Sun { direction: DVec3 },
    /// A point light at a position.
    Point { position: DVec3 },
}

impl LightSource {
    /// Unit vector from `p` toward the light.
    #[inline]
    pub fn toward(&self, p: DVec3) -> DVec3 {
        match *self {
            LightSource::Sun { direction } => direction,
            LightSource::Point { position } => (position - p).normalize_or(DVec3::Z),
        }
    }

    /// Distance from `p` to the light (infinite for a sun).
    #[inline]
    pub fn distance(&self, p: DVec3) -> f64 {
        match *self {
            LightSource::Sun { .. } => f64::INFINITY,
            LightSource::Point { position } => (position - p).length(),
        }
    }
}

/// The light's views of the mesh, their buffers, and the per-triangle lit flags.
pub struct LightPass {
    pub views: Vec<View>,
    pub buffers: Vec<ZBuffer>,
    /// The paper's `Index` flag of each triangle.
    pub lit: Vec<bool>,
    pub lit_count: usize,
}

/// A point light this far inside the cone of its single view (half-angle) is fitted with one
/// perspective view; beyond it, a cube map.
const MAX_HALF_ANGLE_TAN: f64 = 2.5;

/// The largest side an automatic light buffer gets.
pub const MAX_AUTO_RESOLUTION: u32 = 8192;
/// The side of an automatic light buffer for a point light.
pub const POINT_LIGHT_AUTO_RESOLUTION: u32 = 4096;
/// An automatic sun buffer spaces its samples this fraction of the mesh's vertex spacing, so
/// that triangles seen face-on cover about two samples each.
const AUTO_SAMPLES_PER_SPACING: f64 = 0.6;

/// The views that see the whole mesh from `light`, `resolution` samples on their longer side
/// (0: chosen from the mesh's density).
pub fn light_views(mesh: &Mesh, light: &LightSource, resolution: u32) -> Vec<View> {
    let (centre, radius) = mesh.bounding_sphere();
    let corners: Vec<DVec3> = (0..8)
        .map(|k| {
            DVec3::new(
                if k & 1 == 0 { mesh.min.x } else { mesh.max.x },
                if k & 2 == 0 { mesh.min.y } else { mesh.max.y },
                if k & 4 == 0 { mesh.min.z } else { mesh.max.z },
            )
        })
        .collect();
    match *light {
        LightSource::Sun { direction } => {
            let frame = Frame::looking_along(-direction).expect("a sun direction is a unit vector");
            let origin = centre + direction * (2.0 * radius);
            let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
            for c in &corners {
                let e = frame.to_eye(*c - origin);
                lo = [lo[0].min(e.x), lo[1].min(e.y)];
                hi = [hi[0].max(e.x), hi[1].max(e.y)];
            }
            let span = [(hi[0] - lo[0]).max(1e-6), (hi[1] - lo[1]).max(1e-6)];
            let longest = span[0].max(span[1]);
            let mpp = if resolution == 0 {
                let spacing = mesh.spacing[0].min(mesh.spacing[1]).max(1e-6);
                (AUTO_SAMPLES_PER_SPACING * spacing).max(longest / MAX_AUTO_RESOLUTION as f64)
            } else {
                longest / resolution as f64
            };
            let cap = if resolution == 0 {
                MAX_AUTO_RESOLUTION
            } else {
                resolution
            };
            let size = |s: f64| ((s / mpp).ceil() as u32).clamp(1, cap);
            vec![View {
                origin,
                frame,
                projection: Projection::Orthographic {
                    metres_per_pixel: mpp,
                    centre: [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0],
                    far: 4.0 * radius,
                },
                width: size(span[0]),
                height: size(span[1]),
            }]
        }
        LightSource::Point { position } => {
            let resolution = if resolution == 0 {
                POINT_LIGHT_AUTO_RESOLUTION
            } else {
                resolution
            };
            let near = (radius * 1e-6).max(1e-3);
            if let Ok(frame) = Frame::looking_along(centre - position) {
                let mut max_tan: f64 = 0.0;
                let mut in_front = true;
                for c in &corners {
                    let e = frame.to_eye(*c - position);
                    if e.z <= near {
                        in_front = false;
                        break;
                    }
                    max_tan = max_tan.max(e.x.abs() / e.z).max(e.y.abs() / e.z);
                }
                if in_front && max_tan <= MAX_HALF_ANGLE_TAN {
                    let f = 0.5 / (max_tan * 1.01).max(1e-9);
                    return vec![View {
                        origin: position,
                        frame,
                        projection: Projection::Perspective { f, near },
                        width: resolution,
                        height: resolution,
                    }];
                }
            }
            let axes = [
                DVec3::X,
                -DVec3::X,
                DVec3::Y,
                -DVec3::Y,
                DVec3::Z,
                -DVec3::Z,
            ];
            axes.iter()
                .map(|axis| View {
                    origin: position,
                    frame: Frame::looking_along(*axis).expect("axes are unit vectors"),
                    // f = 0.5 is a 90-degree field; a hair wider so the faces overlap.
                    projection: Projection::Perspective { f: 0.499, near },
                    width: resolution,
                    height: resolution,
                })
                .collect()
        }
    }
}

impl LightPass {
    pub fn run(
        mesh: &Mesh,
        light: &LightSource,
        resolution: u32,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Result<LightPass, Cancelled> {
        let views = light_views(mesh, light, resolution);
        let mut lit = vec![false; mesh.triangle_count()];
        let mut buffers = Vec::with_capacity(views.len());
        for view in &views {
            let buffer = ZBuffer::new(view.width, view.height);
            rasterise(view, mesh, Cull::BackFaces, &buffer, cancelled)?;
            for i in 0..buffer.len() {
                if let Some(s) = buffer.at(i) {
                    lit[s.id as usize] = true;
                }
            }
            buffers.push(buffer);
        }
        let lit_count = lit.iter().filter(|l| **l).count();
        Ok(LightPass {
            views,
            buffers,
            lit,
            lit_count,
        })
    }
}
