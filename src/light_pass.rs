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
use crate::raster::{Cancelled, Cull, Detail, ZBuffer, rasterise};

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
/// An automatic sun buffer puts this many samples per mesh spacing across the terrain's
/// diagonal on each side (each side is fitted on its own, so a low sun's foreshortening is
/// made up for along its axis): about one sample per cell, two triangles.
const AUTO_SAMPLES_PER_SPACING: f64 = 1.0;

/// Samples per side of a sun's buffer that put `per_spacing` of them in each mesh spacing
/// across the terrain's diagonal (at most [`MAX_AUTO_RESOLUTION`]).
pub fn sun_resolution(mesh: &Mesh, per_spacing: f64) -> u32 {
    let spacing = mesh.spacing[0].min(mesh.spacing[1]).max(1e-9);
    let diagonal = (mesh.max - mesh.min).truncate().length();
    ((diagonal / spacing * per_spacing)
        .ceil()
        .min(MAX_AUTO_RESOLUTION as f64) as u32)
        .clamp(256, MAX_AUTO_RESOLUTION)
}

/// The views that see the whole mesh from `light`, `resolution` samples on each side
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
            let resolution = if resolution == 0 {
                sun_resolution(mesh, AUTO_SAMPLES_PER_SPACING)
            } else {
                resolution
            };
            // Each side is fitted on its own: a grazing sun squeezes the terrain into a thin
            // strip, and fitting that strip with square samples would leave most triangles
            // without one (the paper's flags would then call them shadowed). Only a side with
            // no extent at all (a line of samples seen edge-on) gets a single sample.
            let longer = (hi[0] - lo[0]).max(hi[1] - lo[1]).max(1e-6);
            let fit = |span: f64| {
                if span <= longer * 1e-9 {
                    (longer / resolution as f64, 1)
                } else {
                    (span / resolution as f64, resolution)
                }
            };
            let ((mx, width), (my, height)) = (fit(hi[0] - lo[0]), fit(hi[1] - lo[1]));
            vec![View {
                origin,
                frame,
                projection: Projection::Orthographic {
                    metres_per_pixel: [mx, my],
                    centre: [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0],
                    far: 4.0 * radius,
                },
                width,
                height,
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
    /// The light's views, buffers and flags; `reuse` lends an old pass's buffers.
    pub fn run(
        mesh: &Mesh,
        light: &LightSource,
        resolution: u32,
        reuse: Option<LightPass>,
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Result<LightPass, Cancelled> {
        let views = light_views(mesh, light, resolution);
        let mut lit = vec![false; mesh.triangle_count()];
        let mut old = reuse
            .map(|pass| pass.buffers)
            .unwrap_or_default()
            .into_iter();
        let mut buffers = Vec::with_capacity(views.len());
        for view in &views {
            let buffer = ZBuffer::reused(old.next(), view.width, view.height);
            rasterise(
                view,
                mesh,
                Cull::BackFaces,
                Detail::Triangles,
                &buffer,
                cancelled,
            )?;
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
