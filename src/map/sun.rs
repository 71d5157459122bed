//! Where the sun stands for a date, time and place: NOAA's solar position formulas (after
//! Meeus, "Astronomical Algorithms"), good to about a hundredth of a degree for years 1800 to
//! 2100. The altitude is geometric: refraction, which lifts a low sun by up to half a degree,
//! is left out so that shadows follow the straight rays the renderer casts.

use crate::dem::{Crs, Dem};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SunError {
    #[error("{0:?} is not a date and time like 2026-06-21T09:00Z or 2026-06-21T11:00+02:00")]
    BadTime(String),
    #[error("the DEM does not say where it lies (give the place as latitude,longitude)")]
    NoPlace,
}

/// The sun as seen from a place: degrees clockwise from north, degrees above the horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolarPosition {
    pub azimuth: f64,
    pub altitude: f64,
    /// The sun's declination in degrees.
    pub declination: f64,
    /// Apparent minus mean solar time, in minutes.
    pub equation_of_time: f64,
}

/// Parses an ISO 8601 UTC or offset time (`2026-06-21T09:00Z`, `2026-06-21T09:00:30+02:00`)
/// into a Julian day.
pub fn julian_day(text: &str) -> Result<f64, SunError> {
    let bad = || SunError::BadTime(text.to_owned());
    let (date, rest) = text.trim().split_once(['T', 't', ' ']).ok_or_else(bad)?;
    let fields: Vec<&str> = date.split('-').collect();
    let [y, m, d] = fields.as_slice() else {
        return Err(bad());
    };
    let number = |s: &str| s.parse::<i64>().map_err(|_| bad());
    let (year, month, day) = (number(y)?, number(m)?, number(d)?);
    let (clock, offset_minutes) = if let Some(c) = rest.strip_suffix(['Z', 'z']) {
        (c, 0)
    } else if let Some(at) = rest.rfind(['+', '-']) {
        let (c, zone) = rest.split_at(at);
        let sign = if zone.starts_with('-') { -1 } else { 1 };
        let (hh, mm) = zone[1..].split_once(':').unwrap_or((&zone[1..], "0"));
        let (hh, mm) = (number(hh)?, number(mm)?);
        // Zones reach 14 hours from UTC; checked before the arithmetic, which a huge number
        // would overflow.
        if !((0..=14).contains(&hh) && (0..=59).contains(&mm)) {
            return Err(bad());
        }
        (c, sign * (hh * 60 + mm))
    } else {
        return Err(bad());
    };
    let parts: Vec<&str> = clock.split(':').collect();
    let (hour, minute, second) = match parts.as_slice() {
        [h, m] => (number(h)?, number(m)?, 0.0),
        [h, m, s] => (number(h)?, number(m)?, s.parse::<f64>().map_err(|_| bad())?),
        _ => return Err(bad()),
    };
    // Four-digit years, as ISO 8601 writes them without an agreement on more; the formulas
    // themselves are good from 1800 to 2100.
    let in_range = (1..=9999).contains(&year)
        && (1..=12).contains(&month)
        && (1..=days_in_month(year, month)).contains(&day)
        && (0..=23).contains(&hour)
        && (0..=59).contains(&minute)
        && (0.0..61.0).contains(&second);
    if !in_range {
        return Err(bad());
    }
    let minutes = (hour * 60 + minute - offset_minutes) as f64 + second / 60.0;
    Ok(days_from_civil(year, month, day) as f64 + 2_440_587.5 + minutes / 1440.0)
}

/// The days of `month` (1 to 12) in `year` of the Gregorian calendar.
fn days_in_month(year: i64, month: i64) -> i64 {
    let leap = year % 4 == 0 && (year % 100 != 0 || year % 400 == 0);
    match month {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    }
}

/// Days from 1970-01-01 to a date of the proleptic Gregorian calendar (Hinnant's algorithm).
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (month + if month > 2 { -3 } else { 9 }) + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The sun's position at Julian day `jd` (UTC) seen from `latitude`, `longitude` (degrees,
/// east positive).
pub fn solar_position(jd: f64, latitude: f64, longitude: f64) -> SolarPosition {
    let t = (jd - 2_451_545.0) / 36_525.0;
    let mean_longitude = (280.466_46 + t * (36_000.769_83 + t * 0.000_303_2)).rem_euclid(360.0);
    let mean_anomaly = 357.529_11 + t * (35_999.050_29 - 0.000_153_7 * t);
    let eccentricity = 0.016_708_634 - t * (0.000_042_037 + 0.000_000_126_7 * t);
    let m = mean_anomaly.to_radians();
    let centre = m.sin() * (1.914_602 - t * (0.004_817 + 0.000_014 * t))
        + (2.0 * m).sin() * (0.019_993 - 0.000_101 * t)
        + (3.0 * m).sin() * 0.000_289;
    let omega = (125.04 - 1934.136 * t).to_radians();
    let apparent_longitude =
        (mean_longitude + centre - 0.005_69 - 0.004_78 * omega.sin()).to_radians();
    let mean_obliquity =
        23.0 + (26.0 + (21.448 - t * (46.815 + t * (0.000_59 - t * 0.001_813))) / 60.0) / 60.0;
    let obliquity = (mean_obliquity + 0.002_56 * omega.cos()).to_radians();
    let declination = (obliquity.sin() * apparent_longitude.sin()).asin();
    let y = (obliquity / 2.0).tan().powi(2);
    let l0 = mean_longitude.to_radians();
    let e = eccentricity;
    let equation_of_time = 4.0
        * (y * (2.0 * l0).sin() - 2.0 * e * m.sin() + 4.0 * e * y * m.sin() * (2.0 * l0).cos()
            - 0.5 * y * y * (4.0 * l0).sin()
            - 1.25 * e * e * (2.0 * m).sin())
        .to_degrees();
    let utc_minutes = (jd + 0.5).fract() * 1440.0;
    let true_solar_minutes = utc_minutes + equation_of_time + 4.0 * longitude;
    let hour_angle = (true_solar_minutes / 4.0 - 180.0).to_radians();
    let phi = latitude.to_radians();
    let cos_zenith = (phi.sin() * declination.sin()
        + phi.cos() * declination.cos() * hour_angle.cos())
    .clamp(-1.0, 1.0);
    let altitude = 90.0 - cos_zenith.acos().to_degrees();
    // Clockwise from north: atan2 of the east and north components of the sun's direction.
    let east = -declination.cos() * hour_angle.sin();
    let north = declination.sin() * phi.cos() - declination.cos() * phi.sin() * hour_angle.cos();
    let azimuth = east.atan2(north).to_degrees().rem_euclid(360.0);
    SolarPosition {
        azimuth,
        altitude,
        declination: declination.to_degrees(),
        equation_of_time,
    }
}

/// The (latitude, longitude) in degrees of the DEM's centre, where its georeferencing says:
/// geographic grids directly, UTM grids (EPSG 32601-32660 and 32701-32760) by inverting the
/// projection.
pub fn dem_location(dem: &Dem) -> Option<(f64, f64)> {
    let georef = dem.georef.as_ref()?;
    let (x, y) = georef.centre(dem.width, dem.height);
    match georef.crs {
        Crs::Geographic { .. } => Some((y, x)),
        Crs::Projected {
            epsg: Some(code),
            metres_per_unit,
        } => {
            let (zone, north) = match code {
                32601..=32660 => (code - 32600, true),
                32701..=32760 => (code - 32700, false),
                _ => return None,
            };
            Some(utm_to_geographic(
                x * metres_per_unit,
                y * metres_per_unit,
                zone,
                north,
            ))
        }
        _ => None,
    }
}

/// Inverse transverse Mercator on WGS 84 for a UTM zone (Snyder, "Map Projections: A Working
/// Manual", eqs. 8-17 to 8-25): (easting, northing) in metres to (latitude, longitude).
pub fn utm_to_geographic(easting: f64, northing: f64, zone: u16, north: bool) -> (f64, f64) {
    const A: f64 = 6_378_137.0;
    const F: f64 = 1.0 / 298.257_223_563;
    const K0: f64 = 0.9996;
    let e2 = F * (2.0 - F);
    let ep2 = e2 / (1.0 - e2);
    let x = easting - 500_000.0;
    let y = if north {
        northing
    } else {
        northing - 10_000_000.0
    };
    let mu = y / K0 / (A * (1.0 - e2 / 4.0 - 3.0 * e2 * e2 / 64.0 - 5.0 * e2 * e2 * e2 / 256.0));
    let e1 = (1.0 - (1.0 - e2).sqrt()) / (1.0 + (1.0 - e2).sqrt());
    let phi1 = mu
        + (1.5 * e1 - 27.0 / 32.0 * e1.powi(3)) * (2.0 * mu).sin()
        + (21.0 / 16.0 * e1 * e1 - 55.0 / 32.0 * e1.powi(4)) * (4.0 * mu).sin()
        + (151.0 / 96.0 * e1.powi(3)) * (6.0 * mu).sin()
        + (1097.0 / 512.0 * e1.powi(4)) * (8.0 * mu).sin();
    let (sin1, cos1, tan1) = (phi1.sin(), phi1.cos(), phi1.tan());
    let c1 = ep2 * cos1 * cos1;
    let t1 = tan1 * tan1;
    let n1 = A / (1.0 - e2 * sin1 * sin1).sqrt();
    let r1 = A * (1.0 - e2) / (1.0 - e2 * sin1 * sin1).powf(1.5);
    let d = x / (n1 * K0);
    let latitude = phi1
        - n1 * tan1 / r1
            * (d * d / 2.0
                - (5.0 + 3.0 * t1 + 10.0 * c1 - 4.0 * c1 * c1 - 9.0 * ep2) * d.powi(4) / 24.0
                + (61.0 + 90.0 * t1 + 298.0 * c1 + 45.0 * t1 * t1 - 252.0 * ep2 - 3.0 * c1 * c1)
                    * d.powi(6)
                    / 720.0);
    let central = (zone as f64 - 1.0) * 6.0 - 180.0 + 3.0;
    let longitude = central
        + ((d - (1.0 + 2.0 * t1 + c1) * d.powi(3) / 6.0
            + (5.0 - 2.0 * c1 + 28.0 * t1 - 3.0 * c1 * c1 + 8.0 * ep2 + 24.0 * t1 * t1)
                * d.powi(5)
                / 120.0)
            / cos1)
            .to_degrees();
    (latitude.to_degrees(), longitude)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn times_become_julian_days() {
        // J2000.0 is JD 2451545.0 by definition: 2000-01-01 12:00 (TT; UTC here).
        assert_eq!(julian_day("2000-01-01T12:00Z").unwrap(), 2_451_545.0);
        assert_eq!(julian_day("2000-01-01T14:00+02:00").unwrap(), 2_451_545.0);
        assert_eq!(
            julian_day("2000-01-01T06:30:00-05:30").unwrap(),
            2_451_545.0
        );
        assert!(julian_day("2000-13-01T12:00Z").is_err());
        // Days a month does not have, once taken as the next month's first days.
        assert!(julian_day("2026-02-31T06:00Z").is_err());
        assert!(julian_day("2026-02-29T06:00Z").is_err());
        assert!(julian_day("2026-04-31T06:00Z").is_err());
        assert_eq!(
            julian_day("2024-02-29T12:00Z").unwrap() + 1.0,
            julian_day("2024-03-01T12:00Z").unwrap()
        );
        assert!(julian_day("2000-02-29T12:00Z").is_ok());
        assert!(julian_day("1900-02-29T12:00Z").is_err());
        // Numbers that once overflowed the arithmetic.
        assert!(julian_day("99999999999999999-01-01T12:00Z").is_err());
        assert!(julian_day("2026-01-01T12:00+9999999999999999:00").is_err());
        assert!(julian_day("2026-01-01T12:00+15:00").is_err());
        assert!(julian_day("noon").is_err());
        assert!(
            julian_day("2000-01-01T12:00").is_err(),
            "a time without its zone is ambiguous"
        );
    }

    #[test]
    fn the_sun_at_j2000_from_the_equator_and_greenwich() {
        // By hand from the same series at T = 0: mean longitude 280.46646, anomaly 357.52911,
        // centre -0.08430, apparent longitude 280.37255, obliquity 23.43782, so the
        // declination is asin(sin 23.43782 sin 280.37255) = -23.0325 degrees (the almanac
        // gives -23 01.9' = -23.032). The equation of time comes to -3.301 minutes, the hour
        // angle to -0.825 degrees; from (0, 0) the sun stands at acos(cos 23.0325 cos 0.825)
        // = 66.954 degrees above the horizon, 1.94 degrees east of south.
        let sun = solar_position(2_451_545.0, 0.0, 0.0);
        assert!((sun.declination + 23.0325).abs() < 1e-3, "{sun:?}");
        assert!((sun.equation_of_time + 3.30).abs() < 0.02, "{sun:?}");
        assert!((sun.altitude - 66.954).abs() < 2e-3, "{sun:?}");
        assert!((sun.azimuth - 178.06).abs() < 0.01, "{sun:?}");
    }

    #[test]
    fn the_morning_sun_stands_in_the_east_and_the_noon_sun_at_its_highest() {
        // Andorra on the June solstice: solar noon is near 11:57 UTC; the noon altitude is
        // 90 - 42.5 + 23.44 = 70.94 degrees.
        let noon = solar_position(julian_day("2026-06-21T11:57Z").unwrap(), 42.5, 1.5);
        assert!(
            (noon.altitude - 70.94).abs() < 0.05 && (noon.azimuth - 180.0).abs() < 1.0,
            "{noon:?}"
        );
        let morning = solar_position(julian_day("2026-06-21T07:00Z").unwrap(), 42.5, 1.5);
        assert!(
            morning.azimuth > 60.0 && morning.azimuth < 100.0 && morning.altitude > 10.0,
            "{morning:?}"
        );
    }

    #[test]
    fn utm_inverts_to_the_place_gdal_gives() {
        // gdalinfo on the Big Tujunga DEM: centre (394268.655, 3798272.828) in UTM 11N is
        // 118d 8'57.22"W, 34d19'13.20"N.
        let (lat, lon) = utm_to_geographic(394_268.655, 3_798_272.828, 11, true);
        let (want_lat, want_lon) = (
            34.0 + 19.0 / 60.0 + 13.20 / 3600.0,
            -(118.0 + 8.0 / 60.0 + 57.22 / 3600.0),
        );
        assert!(
            (lat - want_lat).abs() < 1e-5 && (lon - want_lon).abs() < 1e-5,
            "{lat} {lon}"
        );
    }
}
