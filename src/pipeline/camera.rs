//! Views: the paper's viewing transform T and the projection to image coordinates.
//!
//! Eye space is left-handed, as in the paper's source (Rogers and Adams): Xe to the right,
//! Ye up, Ze along the line of sight. Everything is set up in f64 in the scene's local frame
//! (recentred on the DEM), so large world coordinates never reach the rasteriser.
//!
//! Image coordinates: for a perspective view x = f * Xe / Ze and y = f * Ye / Ze in units of
//! the image width, so the horizontal field of view is 2 atan(1 / (2 f)). Points with
//! Ze below the near distance are clipped before that division (see `raster`).

use glam::DVec3;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CameraError {
    #[error("the eye and the target are the same point: there is no line of sight")]
    EyeAtTarget,
    #[error("the {0} is not a finite position")]
    NotFinite(&'static str),
    #[error("the view distance f must be a positive number, got {0}")]
    BadViewDistance(f64),
}

/// An orthonormal eye frame: the rows of the rotation part of T.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    pub right: DVec3,
    pub up: DVec3,
    pub forward: DVec3,
}

/// Below this horizontal share of the line of sight, the frame's "up" turns smoothly from the
/// world's z toward north, where T's division by sqrt(a^2 + b^2) would blow up.
const ZENITH_BLEND: f64 = 0.01;

impl Frame {
    /// The frame looking along `forward` (need not be unit length), with world z up where
    /// the line of sight is not vertical.
    pub fn looking_along(forward: DVec3) -> Result<Frame, CameraError> {
        let length = forward.length();
        if !length.is_finite() {
            return Err(CameraError::NotFinite("line of sight"));
        }
        if length <= 1e-9 {
            return Err(CameraError::EyeAtTarget);
        }
        let forward = forward / length;
        let horizontal = forward.x.hypot(forward.y);
        let hint = if horizontal >= ZENITH_BLEND {
            DVec3::Z
        } else {
            let s = horizontal / ZENITH_BLEND;
            (DVec3::Z * s + DVec3::Y * (1.0 - s)).normalize()
        };
        // Inside the blend, one line of sight (0.57 degrees from the vertical, looking down
        // toward the south or up toward the north) is parallel to the hint, where up must turn
        // over: there the plain T (hint z, exact since its cross product just swaps
        // components) takes over instead of dividing by a vanishing length.
        let right = forward.cross(hint);
        let right = if right.length() > 1e-6 {
            right.normalize()
        } else {
            DVec3::new(forward.y, -forward.x, 0.0) / horizontal
        };
        let up = right.cross(forward);
        Ok(Frame { right, up, forward })
    }

    #[inline]
    pub fn to_eye(&self, v: DVec3) -> DVec3 {
        DVec3::new(self.right.dot(v), self.up.dot(v), self.forward.dot(v))
    }

    #[inline]
    pub fn to_world(&self, v: DVec3) -> DVec3 {
        self.right * v.x + self.up * v.y + self.forward * v.z
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// f: the view distance in image widths; near: the clipping distance in metres.
    Perspective { f: f64, near: f64 },
    /// `metres_per_pixel` across and down the image (they may differ, so that a view
    /// squeezed by a grazing light keeps its samples), centred on eye-space (x, y) =
    /// `centre`; depth is measured from the eye up to `far`.
    Orthographic {
        metres_per_pixel: [f64; 2],
        centre: [f64; 2],
        far: f64,
    },
}

/// A vertex in clip space: the screen position is (W/2 + x / w, H/2 + y / w) in pixels and
/// the nearness d / w (larger is nearer). All four are linear in eye space, so they can be
/// clipped by linear interpolation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClipVertex {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub d: f64,
}

/// A ray in the local frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: DVec3,
    pub dir: DVec3,
}

/// An eye (or a light) looking at the scene, and the image it makes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    pub origin: DVec3,
    pub frame: Frame,
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
    /// Pixels by which the line of sight's point on the image lies right of and below the
    /// image centre: zero but for a window cut from a larger view (see [`View::window`]).
    pub offset: [f64; 2],
}

impl View {
    /// The paper's T from `eye` toward `target`, with image coordinates by the view distance f.
    pub fn perspective(
        eye: DVec3,
        target: DVec3,
        f: f64,
        near: f64,
        width: u32,
        height: u32,
    ) -> Result<View, CameraError> {
        if !eye.is_finite() {
            return Err(CameraError::NotFinite("eye"));
        }
        if !target.is_finite() {
            return Err(CameraError::NotFinite("target"));
        }
        if !(f.is_finite() && f > 0.0) {
            return Err(CameraError::BadViewDistance(f));
        }
        let frame = Frame::looking_along(target - eye)?;
        Ok(View {
            origin: eye,
            frame,
            projection: Projection::Perspective { f, near },
            width,
            height,
            offset: [0.0; 2],
        })
    }

    /// The part of this view's image from pixel column `x0` and row `y0`, `width` x `height`
    /// pixels: the same samples, in a smaller buffer.
    pub fn window(&self, x0: u32, y0: u32, width: u32, height: u32) -> View {
        let shift =
            |full: u32, start: u32, part: u32| full as f64 / 2.0 - start as f64 - part as f64 / 2.0;
        // f is in image widths: the same pixels per unit of x / z in a narrower image.
        let projection = match self.projection {
            Projection::Perspective { f, near } => Projection::Perspective {
                f: f * self.width as f64 / width.max(1) as f64,
                near,
            },
            orthographic => orthographic,
        };
        View {
            width,
            height,
            projection,
            offset: [
                self.offset[0] + shift(self.width, x0, width),
                self.offset[1] + shift(self.height, y0, height),
            ],
            ..*self
        }
    }

    /// This view with each pixel's ray through the point `[u, v]` of the pixel (in pixels
    /// from its top-left corner) rather than its centre: one of a pixel's samples.
    pub fn jittered(&self, [u, v]: [f64; 2]) -> View {
        View {
            offset: [self.offset[0] + 0.5 - u, self.offset[1] + 0.5 - v],
            ..*self
        }
    }

    /// Pixels per unit of x / z and y / z (perspective) or per metre (orthographic).
    #[inline]
    fn scale(&self) -> [f64; 2] {
        match self.projection {
            Projection::Perspective { f, .. } => [f * self.width as f64; 2],
            Projection::Orthographic {
                metres_per_pixel: [mx, my],
                ..
            } => [1.0 / mx, 1.0 / my],
        }
    }

    /// The smallest w a vertex may have (the near plane of a perspective view).
    pub fn near(&self) -> f64 {
        match self.projection {
            Projection::Perspective { near, .. } => near,
            Projection::Orthographic { .. } => 0.5,
        }
    }

    #[inline]
    pub fn to_eye(&self, p: DVec3) -> DVec3 {
        self.frame.to_eye(p - self.origin)
    }

    #[inline]
    pub fn clip(&self, e: DVec3) -> ClipVertex {
        let [sx, sy] = self.scale();
        let [ox, oy] = self.offset;
        match self.projection {
            Projection::Perspective { .. } => ClipVertex {
                x: sx * e.x + ox * e.z,
                y: -sy * e.y + oy * e.z,
                w: e.z,
                d: 1.0,
            },
            Projection::Orthographic { centre, far, .. } => ClipVertex {
                x: sx * (e.x - centre[0]) + ox,
                y: -sy * (e.y - centre[1]) + oy,
                w: 1.0,
                // Positive for every point in front of `far`, so the packed depth sorts right.
                d: 1.0 + (far - e.z) / far,
            },
        }
    }

    /// Screen position (pixels) and nearness of a local-frame point, if it is in front.
    pub fn project(&self, p: DVec3) -> Option<(f64, f64, f64)> {
        let c = self.clip(self.to_eye(p));
        (c.w >= self.near()).then(|| {
            (
                self.width as f64 / 2.0 + c.x / c.w,
                self.height as f64 / 2.0 + c.y / c.w,
                c.d / c.w,
            )
        })
    }

    /// As [`View::project`], for a point that falls on the image.
    pub fn project_inside(&self, p: DVec3) -> Option<(f64, f64, f64)> {
        let (x, y, nearness) = self.project(p)?;
        let inside = x >= 0.0 && y >= 0.0 && x < self.width as f64 && y < self.height as f64;
        inside.then_some((x, y, nearness))
    }

    /// Eye-space depth Ze in metres of a nearness stored in a z-buffer of this view.
    pub fn depth_of_nearness(&self, nearness: f64) -> f64 {
        match self.projection {
            Projection::Perspective { .. } => 1.0 / nearness,
            Projection::Orthographic { far, .. } => far * (2.0 - nearness),
        }
    }

    /// Size in metres of one pixel of this view at depth `depth` (the larger side).
    pub fn footprint(&self, depth: f64) -> f64 {
        match self.projection {
            Projection::Perspective { .. } => depth.max(0.0) / self.scale()[0],
            Projection::Orthographic {
                metres_per_pixel: [mx, my],
                ..
            } => mx.max(my),
        }
    }

    /// How much the depth of the plane through `p` with `normal` changes from one pixel to
    /// the next (first order, summed over both image axes): what a depth comparison against
    /// this view's buffer must allow for. Infinite for a plane seen edge-on.
    pub fn depth_step(&self, p: DVec3, normal: DVec3) -> f64 {
        let n = self.frame.to_eye(normal);
        let [sx, sy] = self.scale();
        let e = self.to_eye(p);
        // Along the ray through p, depth moves by (n.x dx + n.y dy) / (n . ray) per unit of
        // image-plane offset, where an image-plane unit at depth Ze is Ze / scale metres.
        let (along, per_x, per_y) = match self.projection {
            Projection::Perspective { .. } => (n.dot(e / e.z), e.z / sx, e.z / sy),
            Projection::Orthographic { .. } => (n.z, 1.0 / sx, 1.0 / sy),
        };
        let step = (n.x.abs() * per_x + n.y.abs() * per_y) / along.abs();
        if step.is_nan() { f64::INFINITY } else { step }
    }

    /// The bound of [`FootprintReach::at`] for regions `scale` pixels wide anywhere in the
    /// image: the rays leave the eye at most d = `scale` / (f W) radians from the ray through
    /// a region's centre, the same angle for every pixel, its sine and cosine taken once.
    pub fn footprint_reaches(&self, scale: f64) -> FootprintReach {
        let angle = match self.projection {
            Projection::Perspective { .. } => {
                let [scale_x, scale_y] = self.scale();
                Some((scale / scale_x.min(scale_y)).sin_cos())
            }
            Projection::Orthographic { .. } => None,
        };
        FootprintReach {
            eye: self.origin,
            angle,
        }
    }

    /// Where the rays `scale` pixels right of and below image point (sx, sy) meet the plane
    /// through `p` with `normal`, as offsets from `p` (ray differentials): the sides of the
    /// parallelogram that a region `scale` pixels wide there covers. None for a ray that runs
    /// along the plane or meets it behind the eye.
    pub fn footprint_on_plane(
        &self,
        (sx, sy): (f64, f64),
        p: DVec3,
        normal: DVec3,
        scale: f64,
    ) -> [Option<DVec3>; 2] {
        let offset = |dx: f64, dy: f64| {
            let ray = self.ray(sx + dx * scale, sy + dy * scale);
            let along = normal.dot(ray.dir);
            let t = normal.dot(p - ray.origin) / along;
            let d = ray.origin + ray.dir * t - p;
            (along.abs() >= 1e-9 && t > 0.0 && d.is_finite()).then_some(d)
        };
        [offset(1.0, 0.0), offset(0.0, 1.0)]
    }

    /// The ray through a point of the image (in pixels; pixel centres at k + 0.5).
    pub fn ray(&self, sx: f64, sy: f64) -> Ray {
        let [scale_x, scale_y] = self.scale();
        let (dx, dy) = (
            (sx - self.width as f64 / 2.0 - self.offset[0]) / scale_x,
            (self.height as f64 / 2.0 + self.offset[1] - sy) / scale_y,
        );
        match self.projection {
            Projection::Perspective { .. } => Ray {
                origin: self.origin,
                dir: self.frame.to_world(DVec3::new(dx, dy, 1.0)).normalize(),
            },
            Projection::Orthographic { centre, .. } => Ray {
                origin: self.origin
                    + self
                        .frame
                        .to_world(DVec3::new(centre[0] + dx, centre[1] + dy, 0.0)),
                dir: self.frame.forward,
            },
        }
    }

    /// Horizontal field of view in degrees (0 for orthographic views).
    pub fn horizontal_fov_degrees(&self) -> f64 {
        match self.projection {
            Projection::Perspective { f, .. } => 2.0 * (0.5 / f).atan().to_degrees(),
            Projection::Orthographic { .. } => 0.0,
        }
    }
}

/// The eight corners of the box from `lo` to `hi`: corner k takes `hi`'s x, y or z where its
/// bit 0, 1 or 2 is set.
pub fn box_corners(lo: DVec3, hi: DVec3) -> [DVec3; 8] {
    std::array::from_fn(|k| {
        let pick = |bit: usize, a: f64, b: f64| if k & bit == 0 { a } else { b };
        DVec3::new(
            pick(1, lo.x, hi.x),
            pick(2, lo.y, hi.y),
            pick(4, lo.z, hi.z),
        )
    })
}

/// How far the sides of [`View::footprint_on_plane`]'s parallelogram can reach, for regions
/// of one size: the eye, and the sine and cosine of the largest angle d between the rays
/// that bound a region and the ray through its centre (None for an orthographic view).
#[derive(Clone, Copy, Debug)]
pub struct FootprintReach {
    eye: DVec3,
    angle: Option<(f64, f64)>,
}

impl FootprintReach {
    /// The most metres that either side of the parallelogram at `p` on the plane with unit
    /// `normal` can span, without tracing its rays: infinite where the plane is seen within
    /// the rays' angle of edge-on, or the view is orthographic. The ray through `p` meets the
    /// plane at the grazing angle b; by the law of sines a side is then at most
    /// D sin(d) / sin(b - d) long, D the distance to `p`.
    pub fn at(&self, p: DVec3, normal: DVec3) -> f64 {
        let Some((sin_d, cos_d)) = self.angle else {
            return f64::INFINITY;
        };
        let to_p = p - self.eye;
        let distance = to_p.length();
        // sin(b - d) from sin b, with no angle taken: it is positive where b > d.
        let sin_b = (normal.dot(to_p).abs() / distance).min(1.0);
        let sin_b_less_d = sin_b * cos_d - (1.0 - sin_b * sin_b).sqrt() * sin_d;
        if !(sin_b_less_d > 0.0 && distance > 0.0) {
            return f64::INFINITY;
        }
        distance * sin_d / sin_b_less_d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn assert_orthonormal(f: &Frame) {
        for (a, b) in [(f.right, f.up), (f.up, f.forward), (f.forward, f.right)] {
            assert!(a.dot(b).abs() < 1e-12);
        }
        for v in [f.right, f.up, f.forward] {
            assert!((v.length() - 1.0).abs() < 1e-12);
        }
        // Left-handed eye space: right x up = -forward... in a right-handed world.
        assert!((f.right.cross(f.up) + f.forward).length() < 1e-12);
    }

    #[test]
    fn looking_north_puts_east_to_the_right() {
        let f = Frame::looking_along(DVec3::new(0.0, 10.0, -1.0)).unwrap();
        assert_orthonormal(&f);
        assert!(f.right.x > 0.99 && f.up.z > 0.9);
    }

    #[test]
    fn straight_down_is_north_up_and_continuous() {
        let f = Frame::looking_along(DVec3::new(0.0, 0.0, -5.0)).unwrap();
        assert_orthonormal(&f);
        assert!((f.up - DVec3::Y).length() < 1e-12 && (f.right - DVec3::X).length() < 1e-12);
        let g = Frame::looking_along(DVec3::new(1e-7, 1e-7, -5.0)).unwrap();
        assert_orthonormal(&g);
        assert!((g.up - f.up).length() < 1e-6);
    }

    #[test]
    fn eye_at_target_is_an_error() {
        assert_eq!(
            Frame::looking_along(DVec3::ZERO),
            Err(CameraError::EyeAtTarget)
        );
        let e = View::perspective(DVec3::ONE, DVec3::ONE, 1.0, 0.1, 10, 10);
        assert_eq!(e, Err(CameraError::EyeAtTarget));
    }

    /// A 640 x 480 view from the south and above.
    fn oblique() -> View {
        View::perspective(
            DVec3::new(0.0, -100.0, 50.0),
            DVec3::ZERO,
            0.8,
            0.1,
            640,
            480,
        )
        .unwrap()
    }

    #[test]
    fn projection_and_ray_agree() {
        let v = oblique();
        assert!((v.horizontal_fov_degrees() - 2.0 * (0.625f64).atan().to_degrees()).abs() < 1e-9);
        let p = DVec3::new(12.0, 7.0, 3.0);
        let (sx, sy, _) = v.project(p).unwrap();
        let r = v.ray(sx, sy);
        let to_p = (p - r.origin).normalize();
        assert!((to_p - r.dir).length() < 1e-9);
        // The target is in the middle of the image.
        let (cx, cy, _) = v.project(DVec3::ZERO).unwrap();
        assert!((cx - 320.0).abs() < 1e-9 && (cy - 240.0).abs() < 1e-9);
    }

    #[test]
    fn a_footprints_reach_bounds_its_traced_sides() {
        let v = oblique().jittered([0.3, 0.7]);
        let (mut tightest, mut grazing_seen) = (f64::INFINITY, false);
        // Pixels across the image, planes from facing the eye to nearly edge-on.
        for (k, (sx, sy)) in [(0.5, 0.5), (320.5, 240.5), (639.5, 100.5), (20.5, 479.5)]
            .into_iter()
            .enumerate()
        {
            let ray = v.ray(sx, sy);
            let p = ray.origin + ray.dir * (60.0 + 40.0 * k as f64);
            for tilt in [0.0f64, 0.5, 1.0, 1.3, 1.5, 1.565, 1.5705] {
                for turn in [0.0f64, 1.0, 2.5, 4.0] {
                    // A normal `tilt` radians from the ray back toward the eye.
                    let side = ray.dir.any_orthonormal_pair();
                    let across = side.0 * turn.cos() + side.1 * turn.sin();
                    let normal = -ray.dir * tilt.cos() + across * tilt.sin();
                    for scale in [1.0, 0.25] {
                        let reach = v.footprint_reaches(scale).at(p, normal);
                        let sides = v.footprint_on_plane((sx, sy), p, normal, scale);
                        let longest = sides
                            .iter()
                            .map(|s| s.map_or(f64::INFINITY, |s| s.length()))
                            .fold(0.0, f64::max);
                        assert!(longest <= reach, "{longest} > {reach} at tilt {tilt}");
                        if tilt <= 1.3 {
                            tightest = tightest.min(longest / reach);
                        }
                        grazing_seen |= reach.is_infinite();
                    }
                }
            }
        }
        // A bound that is useful: at most twice the longer side for planes up to 75 degrees
        // from facing the eye; within the rays' angle of edge-on there is none.
        assert!(tightest > 0.5 && grazing_seen, "{tightest}");
    }

    #[test]
    fn a_jittered_pixel_centre_sees_its_sample_point() {
        let v = oblique();
        let jittered = v.jittered([0.125, 0.875]);
        let (a, b) = (jittered.ray(100.5, 40.5), v.ray(100.125, 40.875));
        assert!((a.dir - b.dir).length() < 1e-12 && a.origin == b.origin);
        // And a point projects that much nearer the pixel's centre.
        let (x, y, _) = v.project(DVec3::new(12.0, 7.0, 3.0)).unwrap();
        let (jx, jy, _) = jittered.project(DVec3::new(12.0, 7.0, 3.0)).unwrap();
        assert!((jx - x - 0.375).abs() < 1e-9 && (jy - y + 0.375).abs() < 1e-9);
    }

    #[test]
    fn a_window_keeps_the_views_samples() {
        let perspective = oblique();
        let orthographic = View {
            projection: Projection::Orthographic {
                metres_per_pixel: [0.5, 0.25],
                centre: [3.0, -2.0],
                far: 1000.0,
            },
            ..perspective
        };
        let p = DVec3::new(12.0, 7.0, 3.0);
        for full in [perspective, orthographic] {
            let part = full.window(100, 40, 300, 200);
            let (fx, fy, fd) = full.project(p).unwrap();
            let (px, py, pd) = part.project(p).unwrap();
            assert!((px - (fx - 100.0)).abs() < 1e-9 && (py - (fy - 40.0)).abs() < 1e-9);
            assert!((pd - fd).abs() < 1e-12);
            let (a, b) = (full.ray(fx, fy), part.ray(px, py));
            assert!((a.dir - b.dir).length() < 1e-9 && (a.origin - b.origin).length() < 1e-9);
            // Windows of windows add up.
            let nested = part.window(50, 10, 20, 20).project(p).unwrap();
            assert!((nested.0 - (fx - 150.0)).abs() < 1e-9);
        }
    }

    #[test]
    fn sun_azimuth_is_clockwise_from_north() {
        let east = crate::scene::angles::direction(90.0, 0.0);
        assert!((east - DVec3::X).length() < 1e-12);
        let high = crate::scene::angles::direction(0.0, 90.0);
        assert!((high - DVec3::Z).length() < 1e-12);
    }
}
