//! The 3-D view's [`Projector`]: a ground point is set on the surface (the B-spline's
//! height times the exaggeration), projected by the frame's view, and seen where the
//! terrain the G-buffer holds at its pixel is not nearer than the point itself by more than
//! two pixels' footprint (the G-buffer's hit is exact, but a pixel's centre sees a
//! neighbouring point of the same slope, and the mesh lies within its precision of the
//! surface). Where the terrain is nearer by more, but by no more than the depth a grazing
//! slope spans over two pixels, the G-buffer cannot tell a slope seen edge-on from a ridge
//! in front: an exact ray from the point to the eye through the samples' maximum mipmap
//! decides.

use glam::DVec3;

use super::paint::{MARGIN_PX, Projector, Sight};
use super::prepare::Prepared;
use crate::accel::sample_grid::SampleGrid;
use crate::look::drape::Affine;
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::light_pass::LightSource;
use crate::pipeline::surface::Surface;

/// The shade of a slope turned away from the light: lines stay legible in the dark.
const AMBIENT: f32 = 0.35;
/// Pixels of depth change allowed between a point and the terrain hit at its pixel.
const DEPTH_TOLERANCE_PX: f64 = 2.0;

pub struct Perspective<'a> {
    gbuffer: &'a GBuffer,
    samples: &'a SampleGrid<'a>,
    surface: &'a Surface,
    exaggeration: f64,
    light: LightSource,
    to_samples: Affine,
    grid: [usize; 2],
}

impl<'a> Perspective<'a> {
    pub fn new(
        prepared: &Prepared,
        gbuffer: &'a GBuffer,
        samples: &'a SampleGrid<'a>,
        surface: &'a Surface,
        exaggeration: f64,
        light: LightSource,
    ) -> Perspective<'a> {
        Perspective {
            gbuffer,
            samples,
            surface,
            exaggeration,
            light,
            to_samples: prepared.to_samples,
            grid: prepared.grid,
        }
    }

    /// The surface point over ground (x, y) and its normal, None off the DEM.
    fn on_surface(&self, [x, y]: [f64; 2]) -> Option<(DVec3, DVec3)> {
        let (u, v) = self.to_samples.apply(x, y);
        let [w, h] = self.grid.map(|n| n.saturating_sub(1) as f64);
        if !(u >= 0.0 && v >= 0.0 && u <= w && v <= h) {
            return None;
        }
        let (height, [gx, gy]) = self.surface.height_and_gradient(u, v);
        let e = self.exaggeration;
        let normal = DVec3::new(-e * gx, -e * gy, 1.0).normalize_or(DVec3::Z);
        Some((DVec3::new(x, y, e * height), normal))
    }
}

impl Perspective<'_> {
    /// Whether no terrain stands between `point` of the surface and the eye.
    fn clear_to_eye(&self, point: DVec3) -> bool {
        let to_eye = self.gbuffer.view.origin - point;
        let (u, v) = self.to_samples.apply(point.x, point.y);
        let distance = to_eye.length();
        distance > 0.0
            && !self
                .samples
                .blocked_toward(u, v, to_eye / distance, distance)
    }
}

impl Projector for Perspective<'_> {
    fn size(&self) -> [u32; 2] {
        [self.gbuffer.width, self.gbuffer.height]
    }

    fn sight(&self, ground: [f64; 2]) -> Sight {
        let away = Sight {
            at: None,
            shown: false,
            shade: 1.0,
        };
        let Some((point, normal)) = self.on_surface(ground) else {
            return away;
        };
        let view = &self.gbuffer.view;
        let Some((x, y, _)) = view.project(point) else {
            return away;
        };
        let [w, h] = [view.width as f64, view.height as f64];
        let within = |v: f64, side: f64| v >= -MARGIN_PX && v <= side + MARGIN_PX;
        if !(within(x, w) && within(y, h)) {
            return away;
        }
        let to_light = match self.light {
            LightSource::Sun { direction } => direction,
            LightSource::Point { position } => (position - point).normalize_or(DVec3::Z),
        };
        let shade = AMBIENT + (1.0 - AMBIENT) * normal.dot(to_light).max(0.0) as f32;
        let inside = x >= 0.0 && y >= 0.0 && x < w && y < h;
        let texel = inside
            .then(|| self.gbuffer.texels[y as usize * view.width as usize + x as usize])
            .flatten();
        let shown = match texel {
            // Sky (a silhouette's edge, a jittered sample's miss) or off the image: nothing
            // stands in front.
            None => true,
            Some(texel) => {
                let depth = view.to_eye(point).z;
                let terrain = view.to_eye(texel.point).z;
                let near = DEPTH_TOLERANCE_PX * view.footprint(depth);
                let normal = texel.smooth_normal.as_dvec3();
                let grazing = DEPTH_TOLERANCE_PX * view.depth_step(texel.point, normal);
                depth <= terrain + near
                    || (depth <= terrain + near + grazing && self.clear_to_eye(point))
            }
        };
        Sight {
            at: Some([x, y]),
            shown,
            shade,
        }
    }

    fn ground_at(&self, px: u32, py: u32) -> Option<[f64; 2]> {
        let i = py as usize * self.gbuffer.width as usize + px as usize;
        let texel = self.gbuffer.texels.get(i).copied().flatten()?;
        Some([texel.point.x, texel.point.y])
    }
}
