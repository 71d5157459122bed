//! Directions as angles, the way maps give them: an azimuth in degrees clockwise from north
//! (gdaldem's `-az`) and an altitude in degrees above the horizon (`-alt`). The sun, the
//! eye's place round its target and the map view's light all use this one pair of
//! conversions.

use glam::DVec3;

/// The unit vector at `azimuth` degrees clockwise from north and `altitude` degrees above
/// the horizon (x east, y north, z up).
pub fn direction(azimuth: f64, altitude: f64) -> DVec3 {
    let (az, alt) = (azimuth.to_radians(), altitude.to_radians());
    DVec3::new(az.sin() * alt.cos(), az.cos() * alt.cos(), alt.sin())
}

/// The azimuth (0 to 360) and altitude (-90 to 90) of `v`, in degrees: the inverse of
/// [`direction`] for any length. A vertical (or zero) vector has no azimuth: 0 is given.
pub fn angles(v: DVec3) -> (f64, f64) {
    let horizontal = v.truncate().length();
    let azimuth = if horizontal > 0.0 {
        v.x.atan2(v.y).to_degrees().rem_euclid(360.0)
    } else {
        0.0
    };
    let altitude = if v == DVec3::ZERO {
        90.0
    } else {
        v.z.atan2(horizontal).to_degrees()
    };
    (azimuth, altitude)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_undo_direction_and_name_the_compass() {
        let east = direction(90.0, 0.0);
        assert!((east - DVec3::X).length() < 1e-12);
        assert!((direction(0.0, 90.0) - DVec3::Z).length() < 1e-12);
        for (az, alt) in [(0.0, 10.0), (135.0, 45.0), (270.0, -30.0), (359.5, 89.0)] {
            let (a, b) = angles(3.0 * direction(az, alt));
            assert!(
                (a - az).abs() < 1e-9 && (b - alt).abs() < 1e-9,
                "{az} {alt}"
            );
        }
        assert_eq!(angles(DVec3::ZERO), (0.0, 90.0));
        assert_eq!(angles(DVec3::new(0.0, 0.0, -2.0)), (0.0, -90.0));
    }
}
