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
        let right = forward.cross(hint).normalize();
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
    /// `metres_per_pixel` across the image, centred on eye-space (x, y) = `centre`; depth is
    /// measured from the eye up to `far`.
    Orthographic {
        metres_per_pixel: f64,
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
        })
    }

    /// Pixels per unit of x / z (perspective) or per metre (orthographic).
    #[inline]
    fn scale(&self) -> f64 {
        match self.projection {
            Projection::Perspective { f, .. } => f * self.width as f64,
            Projection::Orthographic {
                metres_per_pixel, ..
            } => 1.0 / metres_per_pixel,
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
        let s = self.scale();
        match self.projection {
            Projection::Perspective { .. } => ClipVertex {
                x: s * e.x,
                y: -s * e.y,
                w: e.z,
                d: 1.0,
            },
            Projection::Orthographic { centre, far, .. } => ClipVertex {
                x: s * (e.x - centre[0]),
                y: -s * (e.y - centre[1]),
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

    /// Eye-space depth Ze in metres of a nearness stored in a z-buffer of this view.
    pub fn depth_of_nearness(&self, nearness: f64) -> f64 {
        match self.projection {
            Projection::Perspective { .. } => 1.0 / nearness,
            Projection::Orthographic { far, .. } => far * (2.0 - nearness),
        }
    }

    /// Ground size in metres of one pixel of this view at depth `depth`.
    pub fn footprint(&self, depth: f64) -> f64 {
        match self.projection {
            Projection::Perspective { .. } => depth.max(0.0) / self.scale(),
            Projection::Orthographic {
                metres_per_pixel, ..
            } => metres_per_pixel,
        }
    }

    /// The ray through a point of the image (in pixels; pixel centres at k + 0.5).
    pub fn ray(&self, sx: f64, sy: f64) -> Ray {
        let s = self.scale();
        let (dx, dy) = (sx - self.width as f64 / 2.0, self.height as f64 / 2.0 - sy);
        match self.projection {
            Projection::Perspective { .. } => Ray {
                origin: self.origin,
                dir: self
                    .frame
                    .to_world(DVec3::new(dx / s, dy / s, 1.0))
                    .normalize(),
            },
            Projection::Orthographic { centre, .. } => Ray {
                origin: self.origin
                    + self
                        .frame
                        .to_world(DVec3::new(centre[0] + dx / s, centre[1] + dy / s, 0.0)),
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

/// The unit vector toward a sun at `azimuth` degrees clockwise from north and `altitude`
/// degrees above the horizon (gdaldem's -az and -alt).
pub fn sun_direction(azimuth: f64, altitude: f64) -> DVec3 {
    let (az, alt) = (azimuth.to_radians(), altitude.to_radians());
    DVec3::new(az.sin() * alt.cos(), az.cos() * alt.cos(), alt.sin())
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

    #[test]
    fn projection_and_ray_agree() {
        let v = View::perspective(
            DVec3::new(0.0, -100.0, 50.0),
            DVec3::ZERO,
            0.8,
            0.1,
            640,
            480,
        )
        .unwrap();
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
    fn sun_azimuth_is_clockwise_from_north() {
        let east = sun_direction(90.0, 0.0);
        assert!((east - DVec3::X).length() < 1e-12);
        let high = sun_direction(0.0, 90.0);
        assert!((high - DVec3::Z).length() < 1e-12);
    }
}
