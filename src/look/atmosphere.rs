//! The air: the sky's colour, the sunlight that reaches the ground, and aerial perspective
//! (the terrain fading into haze with distance), from one analytic model.
//!
//! The model is single scattering in an exponential atmosphere of two constituents:
//! - air molecules (Rayleigh): extinction at sea level 5.8, 13.5 and 33.1 per 1000 km in red,
//!   green and blue (the lambda^-4 law at 680, 550 and 440 nm), scale height 8 km;
//! - ozone, which absorbs without scattering (vertical depths 0.008, 0.024 and 0.001), in a
//!   thin shell at 25 km that a low sun's light crosses obliquely;
//! - aerosols (Mie): extinction at 550 nm from the visibility V by Koschmieder's law,
//!   3.912 / V less the air's own share, with an Angstrom exponent of 1.3 across the
//!   channels, scale height 1.2 km, and a Henyey-Greenstein phase function (g = 0.7) that
//!   brightens the haze toward the sun.
//!
//! Light crossing a path of optical depth tau keeps exp(-tau) of itself (per channel) and
//! gains the sunlight scattered into it, `E x (tau_R P_R + tau_M P_M) / tau x (1 - exp(-tau))`,
//! with E the sunlight where the air is and P the phase functions. The sky along a ray is that
//! in-scattering over the ray's whole path out of the atmosphere, so it grades from a deep
//! blue overhead (a thin path, blue scattered most) to a pale horizon (a long path, every
//! channel saturated). Terrain at distance d gets the same over the path from the eye to it, so
//! far ridges fade toward the horizon's colour. The sunlight itself crosses the air along the
//! sun's path: a low sun's long path takes out blue first, and its light turns warmer and
//! weaker. Path depths are closed forms: along a straight segment from height z1 to z2 the
//! mean density of a layer of scale height H is `H (exp(-z1/H) - exp(-z2/H)) / (z2 - z1)`, and
//! toward space at elevation e the air mass is `1 / (max(sin e, 0) + 1 / m0)`, where
//! `m0 = sqrt(pi R / 2H)` is the air mass at the horizon of an exponential layer over a
//! sphere of radius R.
//!
//! The model works in linear light; [`Atmosphere`] hands its colours to a display-space
//! shader sRGB-encoded (see [`crate::pipeline::shade::LightSpace`]). Heights are the scene's, with its
//! exaggeration: an exaggerated relief stands higher in the air, as it looks.

use glam::{DVec3, Vec3};

use crate::pipeline::shade::LightSpace;

/// Sea-level Rayleigh extinction per metre in red, green and blue.
pub(crate) const RAYLEIGH: DVec3 = DVec3::new(5.8e-6, 13.5e-6, 33.1e-6);
pub(crate) const RAYLEIGH_HEIGHT: f64 = 8000.0;
pub(crate) const MIE_HEIGHT: f64 = 1200.0;
/// Aerosol extinction in red, green and blue relative to 550 nm: (lambda / 550)^-1.3 at 680,
/// 550 and 440 nm.
const MIE_COLOUR: DVec3 = DVec3::new(0.759, 1.0, 1.336);
pub(crate) const MIE_ASYMMETRY: f64 = 0.7;
/// The ozone layer's vertical absorption depth in red, green and blue (its Chappuis band,
/// strongest in the green: what keeps a low sun's sky blue rather than yellow-green), a thin
/// shell at 25 km.
pub(crate) const OZONE: DVec3 = DVec3::new(0.0081, 0.0235, 0.0011);
pub(crate) const OZONE_HEIGHT: f64 = 25_000.0;
/// Koschmieder's constant: the visibility is where contrast falls to 2 %, ln(50) = 3.912.
const KOSCHMIEDER: f64 = 3.912;
pub(crate) const EARTH_RADIUS: f64 = 6.371e6;
/// Scales the sunlight that single scattering sends toward the eye so that the horizon's sky
/// (whose path saturates every channel) stays just below white with the sun behind the eye.
pub(crate) const SKY_BRIGHTNESS: f64 = 0.9;

/// The atmosphere of a scene: its constituents and the sun shining through it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Atmosphere {
    /// Sea-level aerosol extinction per metre, red, green and blue.
    pub(crate) mie: DVec3,
    /// Unit vector toward the sun.
    pub(crate) sun: DVec3,
    /// The sunlight above the atmosphere in linear light: the scene's light colour.
    pub(crate) sunlight: DVec3,
    /// The eye, in the scene's local frame.
    pub(crate) eye: DVec3,
    /// The height the sky is seen from and the air is lit at: the ground looked at. An eye
    /// high above a large DEM is near space, where the sky would be black; the sky behind
    /// the terrain is the one seen from the terrain, as in a photograph taken there.
    pub(crate) ground: f64,
    /// Whether colours are handed out sRGB-encoded.
    space: LightSpace,
}

impl Atmosphere {
    /// The air for a visibility of `visibility_km` (above 0) with a sun toward `sun` whose
    /// light above the atmosphere is `sunlight` (in `space`'s values), seen from `eye`
    /// looking at ground at height `ground`.
    pub fn new(
        visibility_km: f64,
        sun: DVec3,
        sunlight: Vec3,
        eye: DVec3,
        ground: f64,
        space: LightSpace,
    ) -> Atmosphere {
        let total = KOSCHMIEDER / (visibility_km.max(1e-3) * 1000.0);
        let mie = MIE_COLOUR * (total - RAYLEIGH.y).max(0.0);
        let sunlight = match space {
            LightSpace::Linear => sunlight.as_dvec3(),
            LightSpace::Display => crate::pipeline::shade::decode_srgb(sunlight).as_dvec3(),
        };
        Atmosphere {
            mie,
            sun: sun.normalize_or(DVec3::Z),
            sunlight,
            eye,
            ground,
            space,
        }
    }

    /// The optical depths (Rayleigh, Mie) from height `z` toward space at elevation sine `s`.
    fn depth_to_space(&self, z: f64, s: f64) -> (DVec3, DVec3) {
        let column = |height: f64| {
            let horizon_mass = (std::f64::consts::PI * EARTH_RADIUS / (2.0 * height)).sqrt();
            let mass = 1.0 / (s.max(0.0) + 1.0 / horizon_mass);
            height * (-z.max(0.0) / height).exp() * mass
        };
        (
            RAYLEIGH * column(RAYLEIGH_HEIGHT),
            self.mie * column(MIE_HEIGHT),
        )
    }

    /// The optical depths (Rayleigh, Mie) along the straight segment from `a` to `b`.
    fn depth_between(&self, a: DVec3, b: DVec3) -> (DVec3, DVec3) {
        let length = a.distance(b);
        let (z1, z2) = (a.z.max(0.0), b.z.max(0.0));
        let mean_density = |height: f64| {
            let dz = z2 - z1;
            if dz.abs() < 1e-3 * height {
                (-(z1 + z2) / (2.0 * height)).exp()
            } else {
                height * ((-z1 / height).exp() - (-z2 / height).exp()) / dz
            }
        };
        (
            RAYLEIGH * (mean_density(RAYLEIGH_HEIGHT) * length),
            self.mie * (mean_density(MIE_HEIGHT) * length),
        )
    }

    /// The share of light from above the atmosphere that reaches height `z` at elevation
    /// sine `s`: scattered out by the air, and absorbed by the ozone layer high above.
    fn transmittance_from_space(&self, z: f64, s: f64) -> DVec3 {
        let (r, m) = self.depth_to_space(z, s);
        let ozone_mass = 1.0 / (s.max(0.0).powi(2) + 2.0 * OZONE_HEIGHT / EARTH_RADIUS).sqrt();
        exp(-(r + m + OZONE * ozone_mass))
    }

    /// The share of the sunlight above the atmosphere that reaches height `z`.
    fn sun_transmittance(&self, z: f64) -> DVec3 {
        self.transmittance_from_space(z, self.sun.z)
    }

    /// The light's colour `colour` (working-space values) as it reaches height `z`: the
    /// sunlight there relative to an overhead sun's, so a high sun keeps the colour and a
    /// sinking one turns it warmer and weaker.
    pub fn tint_light(&self, colour: Vec3, z: f64) -> Vec3 {
        let tint = (self.sun_transmittance(z) / self.transmittance_from_space(z, 1.0)).as_vec3();
        match self.space {
            LightSpace::Linear => colour * tint,
            LightSpace::Display => crate::pipeline::shade::encode_srgb(
                crate::pipeline::shade::decode_srgb(colour) * tint,
            ),
        }
    }

    /// Sunlight scattered toward the eye over a path of depths (Rayleigh `r`, Mie `m`) seen
    /// along `view` (unit, from the eye), in linear light. Each constituent scatters the
    /// sunlight that reaches it at `heights` (Rayleigh, Mie): standing a scale height up,
    /// above most of the air a low sun crosses, they keep the sky blue while the light on
    /// the ground turns warm.
    fn in_scattered(&self, view: DVec3, (r, m): (DVec3, DVec3), heights: (f64, f64)) -> DVec3 {
        let cos_theta = view.dot(self.sun).clamp(-1.0, 1.0);
        let rayleigh_phase = 0.75 * (1.0 + cos_theta * cos_theta);
        let g = MIE_ASYMMETRY;
        let mie_phase = (1.0 - g * g) / (1.0 + g * g - 2.0 * g * cos_theta).powf(1.5);
        let total = r + m;
        let scattered = r * rayleigh_phase * self.sun_transmittance(heights.0)
            + m * mie_phase * self.sun_transmittance(heights.1);
        let weighted = scattered / total.max(DVec3::splat(1e-12));
        SKY_BRIGHTNESS * self.sunlight * weighted * (DVec3::ONE - exp(-total))
    }

    /// The sky seen along `view` (unit, from the eye), in the working space's values.
    pub fn sky(&self, view: DVec3) -> Vec3 {
        let depths = self.depth_to_space(self.ground, view.z);
        self.hand_out(self.in_scattered(view, depths, self.scattering_heights()))
    }

    /// Where the air's scatterers see the sun, Rayleigh and Mie: a scale height above the
    /// ground looked at, the mean height of a layer's air above it. The sky and the haze
    /// in front of the terrain take the same, so far terrain fades into the sky behind it.
    fn scattering_heights(&self) -> (f64, f64) {
        (self.ground + RAYLEIGH_HEIGHT, self.ground + MIE_HEIGHT)
    }

    /// Terrain of colour `surface` (working-space values) at `point`, seen through the air
    /// from the eye.
    pub fn through_air(&self, surface: Vec3, point: DVec3) -> Vec3 {
        let (r, m) = self.depth_between(self.eye, point);
        let view = (point - self.eye).normalize_or(DVec3::Z);
        let kept = exp(-(r + m));
        let added = self.in_scattered(view, (r, m), self.scattering_heights());
        let linear = match self.space {
            LightSpace::Linear => surface.as_dvec3(),
            LightSpace::Display => crate::pipeline::shade::decode_srgb(surface).as_dvec3(),
        };
        self.hand_out(linear * kept + added)
    }

    /// A linear colour in the working space's values.
    fn hand_out(&self, linear: DVec3) -> Vec3 {
        let c = linear.as_vec3();
        match self.space {
            LightSpace::Linear => c,
            LightSpace::Display => crate::pipeline::shade::encode_srgb(c),
        }
    }
}

fn exp(v: DVec3) -> DVec3 {
    DVec3::new(v.x.exp(), v.y.exp(), v.z.exp())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn air(altitude_deg: f64) -> Atmosphere {
        let a = altitude_deg.to_radians();
        Atmosphere::new(
            30.0,
            DVec3::new(0.0, a.cos(), a.sin()),
            Vec3::ONE,
            DVec3::new(0.0, 0.0, 500.0),
            500.0,
            LightSpace::Linear,
        )
    }

    #[test]
    fn the_sky_is_bluer_overhead_and_paler_at_the_horizon() {
        let a = air(40.0);
        let (zenith, horizon) = (
            a.sky(DVec3::Z),
            a.sky(DVec3::new(0.0, -1.0, 0.02).normalize()),
        );
        assert!(zenith.z > zenith.x * 1.5, "zenith {zenith:?}");
        let saturation = |c: Vec3| c.max_element() / c.min_element().max(1e-6);
        assert!(
            saturation(horizon) < saturation(zenith),
            "{horizon:?} {zenith:?}"
        );
        assert!(horizon.min_element() > zenith.min_element());
    }

    #[test]
    fn a_low_sun_is_warmer_and_a_high_sun_unchanged() {
        let high = air(89.0).tint_light(Vec3::ONE, 500.0);
        assert!((high - Vec3::ONE).abs().max_element() < 0.01, "{high:?}");
        let low = air(4.0).tint_light(Vec3::ONE, 500.0);
        assert!(low.x > low.y && low.y > low.z, "{low:?}");
    }

    #[test]
    fn a_black_object_at_the_visibility_has_2_percent_contrast_against_the_horizon() {
        // Koschmieder: an object of luminance B0 at distance d in uniform air of extinction
        // sigma is seen at B0 exp(-sigma d) + Bh (1 - exp(-sigma d)), Bh the horizon's
        // luminance (the air light of an unbounded path through the same air), so a black
        // one has the contrast (Bh - B) / Bh = exp(-sigma d) whatever the sun, and the
        // visibility V is where that falls to 2 %: sigma = ln 50 / V. The visibility is the
        // meteorological one, at 550 nm (green) and at sea level, so the eye and the object
        // stand at height 0 on a level line.
        let visibility_km = 20.0;
        let v = visibility_km * 1000.0;
        // The sun behind the eye and ahead of it: the phase functions change the air light,
        // not the contrast.
        for sun in [DVec3::new(0.3, 0.8, 0.5), DVec3::new(0.3, -0.8, 0.5)] {
            let a = Atmosphere::new(
                visibility_km,
                sun,
                Vec3::ONE,
                DVec3::ZERO,
                0.0,
                LightSpace::Linear,
            );
            let black = Vec3::ZERO;
            let seen = a.through_air(black, DVec3::new(0.0, -v, 0.0));
            // The same air a hundred visibilities deep, of which exp(-391) of the far end
            // shows: the horizon's luminance along that line.
            let horizon = a.through_air(black, DVec3::new(0.0, -100.0 * v, 0.0));
            let contrast = (horizon - seen) / horizon;
            // exp(-3.912) = 0.0200004 (3.912 is ln 50 = 3.91202 rounded), and the colours'
            // f32 rounding moves the contrast by about 1e-7, so 1e-5 is ample; leaving the
            // air's own extinction (13.5e-6 per metre in green) out of the total would add
            // 0.27 to the optical depth and give 0.0153.
            assert!(
                (contrast.y - 0.02).abs() < 1e-5,
                "sun {sun}: green contrast {contrast:?}"
            );
            // Red sees farther through haze and air than green, blue less far.
            assert!(
                contrast.x > contrast.y && contrast.y > contrast.z,
                "sun {sun}: {contrast:?}"
            );
        }
    }

    #[test]
    fn far_terrain_fades_toward_the_sky_and_near_terrain_keeps_its_colour() {
        let a = air(30.0);
        let dark = Vec3::splat(0.02);
        // Looking away from the sun, where the haze scatters least.
        let near = a.through_air(dark, DVec3::new(0.0, -100.0, 500.0));
        assert!((near - dark).abs().max_element() < 0.01, "{near:?}");
        let far_point = DVec3::new(0.0, -200_000.0, 500.0);
        let far = a.through_air(dark, far_point);
        let sky = a.sky((far_point - a.eye).normalize());
        let from_sky = |c: Vec3| (c - sky).abs().max_element();
        assert!(from_sky(far) < 0.5 * from_sky(dark), "{far:?} {sky:?}");
        assert!(far.is_finite() && near.is_finite());
    }
}
