//! The paper's step 4: z-buffer the triangles from the light and flag every triangle that is
//! nearest to the light at one sample or more as lit.
//!
//! Faces turned away from the light are skipped: they are in their own shadow, and on a
//! height field every ray from the light meets a face turned toward it first.
//!
//! A sun is an orthographic view along its direction, fitted to the mesh's bounds. A point
//! light is a perspective view from its position fitted to the bounds when they all lie well
//! in front of it; otherwise (a light among the mountains) six 90-degree views, a cube map.
//!
//! Only terrain between a point the eye sees and the light can shadow that point, and it lies
//! where the point falls in the light's view. So once the eye pass has run, each view is cut
//! down to the window of its samples that the seen points fall on ([`Focus`]): the pass then
//! draws and clears only that, and a cube face that no seen point falls on is not drawn at all.

use std::sync::atomic::{AtomicBool, Ordering::Relaxed};

use glam::DVec3;

use rayon::prelude::*;

use crate::pipeline::camera::{Frame, Projection, View, box_corners};
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::mesh::Mesh;
use crate::pipeline::raster::{Cull, Detail, ZBuffer, rasterise};
use crate::support::cancel::{Cancel, Cancelled};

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

impl crate::stage::Bytes for LightPass {
    fn bytes(&self) -> usize {
        let buffers: usize = self.buffers.iter().map(crate::stage::Bytes::bytes).sum();
        buffers + crate::stage::bytes_of(&self.lit)
    }
}

impl crate::stage::Bytes for Focus {
    fn bytes(&self) -> usize {
        0 // a few windows
    }
}

/// The light's views of the mesh, their buffers, and the per-triangle lit flags.
pub struct LightPass {
    pub views: Vec<View>,
    pub buffers: Vec<ZBuffer>,
    /// The paper's `Index` flag of each triangle.
    pub lit: Vec<bool>,
    pub lit_count: usize,
    /// The GPU's own milliseconds drawing the pass (timestamp queries), where one drew it.
    pub gpu_ms: Option<f64>,
}

/// A point light this far inside the cone of its single view (half-angle) is fitted with one
/// perspective view; beyond it, a cube map.
const MAX_HALF_ANGLE_TAN: f64 = 2.5;

/// The largest side an automatic light buffer gets.
pub const MAX_AUTO_RESOLUTION: u32 = 8192;
/// The largest side of an automatic light buffer for a point light (each of a cube map's six).
pub const POINT_LIGHT_MAX_AUTO_RESOLUTION: u32 = 4096;
/// An automatic buffer puts this many samples in each mesh spacing: a sun's across the
/// terrain's diagonal on each side (each side is fitted on its own, so a low sun's
/// foreshortening is made up for along its axis), a point light's at the farthest corner of
/// the terrain's bounds: about one sample per cell, two triangles.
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
    let corners = box_corners(mesh.min, mesh.max);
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
                offset: [0.0; 2],
            }]
        }
        LightSource::Point { position } => {
            // Samples spread with distance from a point light: an automatic buffer puts as
            // many in each mesh spacing at the farthest corner of the bounds as a sun's does.
            let farthest = corners
                .iter()
                .map(|c| (*c - position).length())
                .fold(0.0, f64::max);
            let spacing = mesh.spacing[0].min(mesh.spacing[1]).max(1e-9);
            let fitted = |half_width_tan: f64| {
                if resolution != 0 {
                    return resolution;
                }
                let samples = 2.0 * half_width_tan * farthest / spacing * AUTO_SAMPLES_PER_SPACING;
                (samples.ceil().min(POINT_LIGHT_MAX_AUTO_RESOLUTION as f64) as u32)
                    .clamp(256, POINT_LIGHT_MAX_AUTO_RESOLUTION)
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
                    let half_width_tan = (max_tan * 1.01).max(1e-9);
                    let resolution = fitted(half_width_tan);
                    return vec![View {
                        origin: position,
                        frame,
                        projection: Projection::Perspective {
                            f: 0.5 / half_width_tan,
                            near,
                        },
                        width: resolution,
                        height: resolution,
                        offset: [0.0; 2],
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
            // f = 0.499: a hair wider than 90 degrees, so the faces overlap.
            let resolution = fitted(0.5 / 0.499);
            axes.iter()
                .map(|axis| View {
                    origin: position,
                    frame: Frame::looking_along(*axis).expect("axes are unit vectors"),
                    projection: Projection::Perspective { f: 0.499, near },
                    width: resolution,
                    height: resolution,
                    offset: [0.0; 2],
                })
                .collect()
        }
    }
}

/// The most views a light has (a cube map).
pub const MAX_VIEWS: usize = 6;
/// Samples kept beyond the seen points on each side: the shadow tests read the samples around
/// a point, and the paper's flags need the samples its triangle wins.
const FOCUS_MARGIN: f64 = 8.0;
/// Windows are cut at multiples of this many samples, so that a small eye move leaves them,
/// and the light pass with them, as they were.
const FOCUS_ALIGN: u32 = 64;

/// The windows of a light's views that the points the eye sees fall on: [x0, y0, x1, y1) in
/// samples, None for a view that no seen point falls on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Focus {
    windows: [Option<[u32; 4]>; MAX_VIEWS],
}

impl Focus {
    /// The focus of `views` on the points the G-buffer holds. Each point counts in the first
    /// view whose image holds it, the view the shadow tests will look it up in.
    pub fn on(views: &[View], seen: &GBuffer) -> Focus {
        debug_assert!(views.len() <= MAX_VIEWS);
        // Per view, the least and greatest x and y of the points in it.
        type Bounds = [[f64; 4]; MAX_VIEWS];
        let none = || -> Bounds {
            [[
                f64::INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::NEG_INFINITY,
            ]; MAX_VIEWS]
        };
        let merge = |a: Bounds, b: Bounds| -> Bounds {
            std::array::from_fn(|k| {
                [
                    a[k][0].min(b[k][0]),
                    a[k][1].min(b[k][1]),
                    a[k][2].max(b[k][2]),
                    a[k][3].max(b[k][3]),
                ]
            })
        };
        let bounds = seen
            .texels
            .par_chunks(1 << 12)
            .map(|chunk| {
                let mut bounds = none();
                for texel in chunk.iter().flatten() {
                    let first = views.iter().enumerate().find_map(|(k, view)| {
                        let (x, y, _) = view.project_inside(texel.point)?;
                        Some((k, x, y))
                    });
                    if let Some((k, x, y)) = first {
                        let b = &mut bounds[k];
                        *b = [b[0].min(x), b[1].min(y), b[2].max(x), b[3].max(y)];
                    }
                }
                bounds
            })
            .reduce(none, merge);
        let mut windows = [None; MAX_VIEWS];
        for (k, view) in views.iter().enumerate() {
            let [x0, y0, x1, y1] = bounds[k];
            if x0 > x1 {
                continue;
            }
            // Points are inside the image, so these are finite and clamped into it.
            let down = |v: f64| (((v - FOCUS_MARGIN).max(0.0) as u32) / FOCUS_ALIGN) * FOCUS_ALIGN;
            let up = |v: f64, side: u32| {
                (((v + FOCUS_MARGIN).ceil().min(side as f64) as u32).next_multiple_of(FOCUS_ALIGN))
                    .min(side)
            };
            windows[k] = Some([down(x0), down(y0), up(x1, view.width), up(y1, view.height)]);
        }
        Focus { windows }
    }

    /// Whether the windows of `self` hold all of `other`'s: a pass drawn for `self` then has
    /// every sample that one for `other` would have, and the same.
    pub fn covers(&self, other: &Focus) -> bool {
        self.windows
            .iter()
            .zip(&other.windows)
            .all(|(mine, theirs)| match (mine, theirs) {
                (_, None) => true,
                (None, Some(_)) => false,
                (Some([x0, y0, x1, y1]), Some([a0, b0, a1, b1])) => {
                    x0 <= a0 && y0 <= b0 && x1 >= a1 && y1 >= b1
                }
            })
    }

    /// Every view whole: what the light pass draws when it is not focused.
    pub fn whole(views: &[View]) -> Focus {
        let mut windows = [None; MAX_VIEWS];
        for (window, view) in windows.iter_mut().zip(views) {
            *window = Some([0, 0, view.width, view.height]);
        }
        Focus { windows }
    }

    /// The views cut down to their windows, without those that see nothing.
    pub fn apply(&self, views: &[View]) -> Vec<View> {
        views
            .iter()
            .zip(&self.windows)
            .filter_map(|(view, window)| {
                let [x0, y0, x1, y1] = (*window)?;
                Some(view.window(x0, y0, x1 - x0, y1 - y0))
            })
            .collect()
    }
}

impl LightPass {
    /// Z-buffers `mesh` in each of `views` (from [`light_views`], perhaps focused) and flags
    /// the triangles that win a sample; `reuse` lends an old pass's buffers.
    pub fn run(
        mesh: &Mesh,
        views: Vec<View>,
        reuse: Option<LightPass>,
        cancel: &Cancel,
    ) -> Result<LightPass, Cancelled> {
        let lit: Vec<AtomicBool> = (0..mesh.triangle_count())
            .map(|_| AtomicBool::new(false))
            .collect();
        let buffers = LightPass::draw_buffers(&views, reuse, |view, buffer| {
            rasterise(
                view,
                mesh,
                Cull::BackFaces,
                Detail::Triangles,
                buffer,
                cancel,
            )?;
            (0..buffer.len()).into_par_iter().for_each(|i| {
                if let Some(s) = buffer.at(i) {
                    lit[s.id as usize].store(true, Relaxed);
                }
            });
            Ok(())
        })?;
        let lit = lit.into_iter().map(AtomicBool::into_inner).collect();
        Ok(LightPass::of(views, buffers, lit, None))
    }

    /// The pass of these views, buffers and flags (drawn in `gpu_ms` of a GPU's own time,
    /// where one drew it and could tell), its lit triangles counted.
    pub fn of(
        views: Vec<View>,
        buffers: Vec<ZBuffer>,
        lit: Vec<bool>,
        gpu_ms: Option<f64>,
    ) -> LightPass {
        let lit_count = lit.iter().filter(|l| **l).count();
        LightPass {
            views,
            buffers,
            lit,
            lit_count,
            gpu_ms,
        }
    }

    /// A buffer for each of `views`, made of `reuse`'s where it has them and cleared, each
    /// drawn by `draw`: what a light pass on any back end begins with.
    pub fn draw_buffers<E>(
        views: &[View],
        reuse: Option<LightPass>,
        mut draw: impl FnMut(&View, &ZBuffer) -> Result<(), E>,
    ) -> Result<Vec<ZBuffer>, E> {
        let mut old = reuse
            .map(|pass| pass.buffers)
            .unwrap_or_default()
            .into_iter();
        views
            .iter()
            .map(|view| {
                let buffer = ZBuffer::reused(old.next(), view.width, view.height);
                draw(view, &buffer)?;
                Ok(buffer)
            })
            .collect()
    }

    /// Samples in all the light's views (drawn, whether or not their buffers are kept).
    pub fn samples(&self) -> usize {
        self.views
            .iter()
            .map(|v| v.width as usize * v.height as usize)
            .sum()
    }
}
