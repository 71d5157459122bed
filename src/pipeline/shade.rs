//! The lighting model (the paper's Attribute): ambient + diffuse + specular (Phong, with the
//! gloss exponent) where the light reaches, ambient alone in shadow, a sky behind; then the
//! air (when there is haze) and the encoding of the result into 8-bit pixels.
//!
//! Two working spaces ([`LightSpace`]):
//! - `display` (the default, the paper's): colours are display values in 0..1 with no gamma
//!   curve, so a flat plane under a light at altitude a shades to exactly ambient + diffuse *
//!   sin(a) (+ the specular term), and a pixel is that value times 255;
//! - `linear`: colours (tints, the light's colour, the sky) are read as sRGB and decoded to
//!   linear light, the coefficients scale light as they are, and the result is encoded to
//!   sRGB. Light adds up as it does in the world, so shadows are not crushed nor highlights
//!   burnt.
//!
//! In both the exposure (in stops) multiplies the working values before encoding; 0 changes
//! nothing. A sun's partial light (its share of the disc in view, from the shadow mask) scales
//! the diffuse and specular terms. Below the water level the surface is shaded as flat water:
//! the sky reflected by Fresnel's law (Schlick's form, 2 % head-on), a dark body lit as the
//! terrain is, and the sun's glint, all dimmed in shadow as the land is.

use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::accel::mean_normals::FootprintNormal;
use crate::look::atmosphere::Atmosphere;
use crate::look::drape::Drape;
use crate::look::ramp::Tints;
use crate::pipeline::eye_pass::{GBuffer, Texel};
use crate::pipeline::light_pass::LightSource;
use crate::pipeline::shadow::ShadowMask;

/// The values that shading adds and multiplies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LightSpace {
    /// Display values, as in the paper (no gamma curve).
    #[default]
    Display,
    /// Linear light, encoded to sRGB on output.
    Linear,
}

/// sRGB's transfer function, from encoded values to linear light.
pub fn decode_srgb(c: Vec3) -> Vec3 {
    let f = |v: f32| {
        let v = v.max(0.0);
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    Vec3::new(f(c.x), f(c.y), f(c.z))
}

/// sRGB's transfer function, from linear light to encoded values.
pub fn encode_srgb(c: Vec3) -> Vec3 {
    let f = |v: f32| {
        let v = v.max(0.0);
        if v <= 0.003_130_8 {
            v * 12.92
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        }
    };
    Vec3::new(f(c.x), f(c.y), f(c.z))
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Texture {
    /// Plain: the coefficients alone give the colour.
    None,
    /// Coloured by height by the scene's ramp (by default hypsometric tints from the DEM's
    /// lowest to its highest point, water at or below 0 m).
    Elevation,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Normals {
    /// Per-pixel normals from the surface's derivatives.
    Smooth,
    /// The paper's one normal per triangle.
    Flat,
}

/// The paper's `Attribute`: one material for the whole terrain (its condition 2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    pub ambient: [f32; 3],
    pub diffuse: [f32; 3],
    pub specular: [f32; 3],
    pub gloss: f32,
    pub texture: Texture,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            ambient: [0.22, 0.24, 0.28],
            diffuse: [0.9, 0.88, 0.82],
            specular: [0.08, 0.08, 0.08],
            gloss: 24.0,
            texture: Texture::Elevation,
        }
    }
}

/// Everything shading needs beyond the G-buffer and the shadow mask.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    pub light: LightSource,
    pub colour: [f32; 3],
    pub intensity: f32,
    pub material: Material,
    pub normals: Normals,
    pub space: LightSpace,
    /// Stops of exposure: working values are multiplied by 2^exposure before encoding.
    pub exposure: f32,
    /// Below this DEM height (metres) the surface is water.
    pub water_level: Option<f32>,
    /// The air, when there is haze: it colours the sky and the light and veils the terrain.
    pub atmosphere: Option<Atmosphere>,
}

const VOID_TINT: Vec3 = Vec3::new(0.85, 0.35, 0.75);

/// Where a terrain point's colour comes from, beside the material: a ramp's tints by height
/// (none: the coefficients alone), under a draped image where it covers the terrain.
#[derive(Default)]
pub struct Albedo<'a> {
    pub tints: Option<Tints>,
    pub drape: Option<&'a Drape>,
}

impl Albedo<'_> {
    /// The display colour at `point` (local frame) of `height`; `void` where the DEM had none.
    fn at(&self, point: DVec3, height: f32, void: bool) -> Vec3 {
        let over = |base: Vec3, [r, g, b, a]: [f32; 4]| base.lerp(Vec3::new(r, g, b), a);
        let mut c = match &self.tints {
            None => Vec3::ONE,
            Some(tints) => {
                let tint = match tints.nodata {
                    Some(nodata) if void => nodata,
                    _ => tints.colour(height),
                };
                // A stop's alpha lets the plain surface show through.
                if tint[3] >= 1.0 {
                    Vec3::new(tint[0], tint[1], tint[2])
                } else {
                    over(Vec3::ONE, tint)
                }
            }
        };
        if let Some(colour) = self.drape.and_then(|d| d.colour_at(point)) {
            c = over(c, colour);
        }
        c
    }
}

/// The plain sky's colours at the horizon and the zenith (display values).
pub(crate) const PLAIN_SKY: [Vec3; 2] = [Vec3::new(0.80, 0.86, 0.93), Vec3::new(0.36, 0.55, 0.84)];

/// The sky seen along a ray without an atmosphere: from a pale horizon to a deeper zenith.
fn plain_sky(dir: DVec3) -> Vec3 {
    let up = dir.z.clamp(0.0, 1.0) as f32;
    PLAIN_SKY[0].lerp(PLAIN_SKY[1], up.sqrt())
}

/// The light's direction `l` at a point, the mean of the normals under its footprint
/// (shorter than 1 where they vary), and n . l over them, spread as a normal distribution of
/// mean `mu` and standard deviation `sigma` (for one normal, its n . l alone), with what the
/// shading reads of that distribution: its share above 0 and its density at 0, which take
/// one exponential between them.
struct Incidence {
    l: Vec3,
    mean_normal: Vec3,
    mu: f32,
    sigma: f32,
    /// The share of the normals facing the light: Phi(mu / sigma).
    facing: f32,
    /// phi(mu / sigma).
    density: f32,
}

impl Incidence {
    fn new(normals: &FootprintNormal, l: Vec3) -> Incidence {
        let mu = normals.mean.dot(l);
        let sigma = normals.variance_along(l).sqrt();
        if sigma < 1e-4 {
            let facing = if mu > 0.0 { 1.0 } else { 0.0 };
            return Incidence {
                l,
                mean_normal: normals.mean,
                mu,
                sigma: 0.0,
                facing,
                density: 0.0,
            };
        }
        let x = mu / sigma;
        let gaussian = (-0.5 * x * x).exp();
        Incidence {
            l,
            mean_normal: normals.mean,
            mu,
            sigma,
            facing: normal_cdf(x, gaussian),
            density: gaussian / (2.0 * std::f32::consts::PI).sqrt(),
        }
    }

    /// The mean of max(0, n . l): for one normal n . l clamped; for several, the spread's
    /// mean clamped at 0, mu Phi(mu / sigma) + sigma phi(mu / sigma).
    fn clamped_cosine(&self) -> f32 {
        (self.mu * self.facing + self.sigma * self.density).max(0.0)
    }
}

/// The standard normal distribution's cumulative function at `x`, given `gaussian`, its
/// exp(-x^2 / 2) (Abramowitz and Stegun 7.1.26 for erf, within 1.5e-7).
fn normal_cdf(x: f32, gaussian: f32) -> f32 {
    let z = x.abs() / std::f32::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * z);
    let poly = t
        * (0.254_829_6
            + t * (-0.284_496_74 + t * (1.421_413_7 + t * (-1.453_152_1 + t * 1.061_405_4))));
    // exp(-z^2) is exp(-x^2 / 2).
    let erf = 1.0 - poly * gaussian;
    if x >= 0.0 {
        0.5 * (1.0 + erf)
    } else {
        0.5 * (1.0 - erf)
    }
}

/// The specular lobe of a mean normal `n` (shorter than 1 where the normals under it vary):
/// its direction, the gloss Toksvig's factor lowers it to, and the gain that keeps the
/// lobe's energy. A unit normal's lobe as it is.
fn widened_lobe(n: Vec3, gloss: f32) -> (Vec3, f32, f32) {
    let length = n.length();
    if length >= 0.9999 || length <= 0.0 {
        return (n, gloss, 1.0);
    }
    let toksvig = length / (length + gloss * (1.0 - length));
    let widened = toksvig * gloss;
    (n / length, widened, (1.0 + widened) / (1.0 + gloss))
}

/// Water's colour beneath its surface, as a display colour: a dark blue-green.
pub(crate) const WATER_BODY: Vec3 = Vec3::new(0.06, 0.14, 0.18);
/// Reflectance of water seen head-on (refractive index 1.33).
pub(crate) const WATER_F0: f32 = 0.02;
/// The sun's glint on water: the specular exponent of a calm surface.
pub(crate) const WATER_GLOSS: f32 = 400.0;

/// Lighting with its colours in the working space, made once per image.
struct Working<'a> {
    lighting: &'a Lighting,
    /// The share of the ambient light that reaches a point (its sky light), if not all.
    ambient_share: Option<&'a AmbientShare<'a>>,
    /// The light's colour times its intensity.
    light: Vec3,
    water_body: Vec3,
}

impl<'a> Working<'a> {
    fn new(lighting: &'a Lighting, ambient_share: Option<&'a AmbientShare<'a>>) -> Working<'a> {
        Working {
            lighting,
            ambient_share,
            light: lighting.working_light(),
            water_body: lighting.working_colour(WATER_BODY),
        }
    }

    fn sky(&self, dir: DVec3) -> Vec3 {
        match &self.lighting.atmosphere {
            Some(air) => air.sky(dir),
            None => self.lighting.working_colour(plain_sky(dir)),
        }
    }

    /// The colour of one terrain point of colour `albedo` (working values), flat water where
    /// `under_water`. `sunlit` is the share of the light that reaches it, `incidence` the
    /// light's direction there and n . l over its normals; `to_eye` points at the eye. The
    /// normals may be a footprint's, whose mean is shorter than 1: the diffuse term is then
    /// the footprint's mean, and the specular lobe is widened by Toksvig's factor.
    fn point(
        &self,
        point: DVec3,
        incidence: &Incidence,
        to_eye: Vec3,
        under_water: bool,
        sunlit: f32,
        albedo: Vec3,
    ) -> Vec3 {
        let lighting = self.lighting;
        if under_water {
            return self.water(incidence.l, to_eye, sunlit);
        }
        let m = &lighting.material;
        let mut c = Vec3::from(m.ambient) * albedo;
        if let Some(share) = self.ambient_share {
            c *= share(point);
        }
        if sunlit > 0.0 {
            let light = self.light * sunlit;
            let n_dot_l = incidence.clamped_cosine();
            let l = incidence.l;
            c += Vec3::from(m.diffuse) * albedo * light * n_dot_l;
            let ks = Vec3::from(m.specular);
            if ks != Vec3::ZERO && n_dot_l > 0.0 {
                let (normal, gloss, gain) = widened_lobe(incidence.mean_normal, m.gloss.max(0.0));
                let r = 2.0 * normal.dot(l) * normal - l;
                let r_dot_v = r.dot(to_eye);
                if r_dot_v > 0.0 {
                    c += ks * light * gain * r_dot_v.powf(gloss);
                }
            }
        }
        c
    }

    /// Flat water lit along `l`: its body lit as the terrain is, the sky it reflects, the glint.
    fn water(&self, l: Vec3, to_eye: Vec3, sunlit: f32) -> Vec3 {
        let m = &self.lighting.material;
        let cos_view = to_eye.z.clamp(0.0, 1.0);
        let fresnel = WATER_F0 + (1.0 - WATER_F0) * (1.0 - cos_view).powi(5);
        let reflected = Vec3::new(-to_eye.x, -to_eye.y, to_eye.z).as_dvec3();
        let mut body = Vec3::from(m.ambient) * self.water_body;
        let mut glint = Vec3::ZERO;
        if sunlit > 0.0 {
            let light = self.light * sunlit;
            body += Vec3::from(m.diffuse) * self.water_body * light * l.z.max(0.0);
            let r_dot_l = reflected.as_vec3().dot(l);
            if r_dot_l > 0.0 && l.z > 0.0 {
                glint = light * fresnel * r_dot_l.powf(WATER_GLOSS);
            }
        }
        body * (1.0 - fresnel) + self.sky(reflected) * fresnel + glint
    }
}

impl LightSpace {
    /// A colour given as a display (sRGB) value in this space.
    fn working_colour(self, c: Vec3) -> Vec3 {
        match self {
            LightSpace::Display => c,
            LightSpace::Linear => decode_srgb(c),
        }
    }
}

impl Lighting {
    /// A colour given as a display (sRGB) value in the working space.
    pub(crate) fn working_colour(&self, c: Vec3) -> Vec3 {
        self.space.working_colour(c)
    }

    /// The light's colour times its intensity, in the working space.
    pub(crate) fn working_light(&self) -> Vec3 {
        self.working_colour(Vec3::from(self.colour)) * self.intensity
    }

    /// The normals that shade pixel `i`, texel `t`: with smooth normals, the footprint's
    /// where `footprints` gives them.
    pub(crate) fn normals_at(
        &self,
        footprints: Option<Footprints>,
        t: &Texel,
        i: usize,
    ) -> FootprintNormal {
        match (self.normals, footprints) {
            (
                Normals::Smooth,
                Some(Footprints {
                    normals: Some(under),
                    ..
                }),
            ) => under[i],
            (Normals::Smooth, _) => FootprintNormal::of(t.smooth_normal),
            (Normals::Flat, _) => FootprintNormal::of(t.flat_normal),
        }
    }

    /// Whether `t` is shaded as flat water: terrain below the water level.
    pub(crate) fn under_water(&self, t: &Texel) -> bool {
        !t.wall && self.water_level.is_some_and(|level| t.height < level)
    }
}

/// How the surface's colours are made, beside their sources: the ramp's tints (none: the
/// coefficients alone), the working space, and whether voids are tinted.
#[derive(Clone, Debug, PartialEq)]
pub struct ColourSettings {
    pub tints: Option<Tints>,
    pub space: LightSpace,
    /// Tint voids (filled cells) so they can be told from data.
    pub show_voids: bool,
    /// The solid base's colour (display values, as the ramp's).
    pub wall: [f32; 3],
}

/// The surface's colour under every pixel of `gbuffer` in the working space, from the ramp's
/// tints in `settings` under `drape`, and at sky pixels the plain sky's colour along
/// `rays(pixel)`: what shading multiplies or shows without the air, which neither a light
/// nor a material change alters, so it is made once per G-buffer. `reuse` lends an old
/// result's memory.
pub fn surface_colours(
    gbuffer: &GBuffer,
    drape: Option<&Drape>,
    settings: &ColourSettings,
    rays: &(dyn Fn(usize) -> DVec3 + Sync),
    reuse: Option<Vec<Vec3>>,
) -> Vec<Vec3> {
    let albedo = Albedo {
        tints: settings.tints.clone(),
        drape,
    };
    let plain = albedo.tints.is_none() && drape.is_none();
    let void_tint = settings.space.working_colour(VOID_TINT);
    let mut colours = reuse.unwrap_or_default();
    gbuffer
        .texels
        .par_iter()
        .enumerate()
        .map(|(i, texel)| match texel {
            None => settings.space.working_colour(plain_sky(rays(i))),
            Some(t) if t.wall => settings.space.working_colour(Vec3::from(settings.wall)),
            Some(t) => {
                let colour = if plain {
                    Vec3::ONE
                } else {
                    let at = albedo.at(gbuffer.point(t), t.height, t.void);
                    settings.space.working_colour(at)
                };
                if t.void && settings.show_voids {
                    colour.lerp(void_tint, 0.7)
                } else {
                    colour
                }
            }
        })
        .collect_into_vec(&mut colours);
    colours
}

/// Display value of a colour channel, with anything not finite drawn black.
pub(crate) fn to_byte(v: f32) -> u8 {
    if v.is_finite() {
        // Rounds half up: the value is not negative, and truncation is all `as` costs.
        (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
    } else {
        0
    }
}

/// An RGBA image, 8 bits per channel, rows from the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[u8; 4]>,
}

impl Image {
    /// The `width` x `height` pixels from (x, y) on, clamped into the image.
    pub fn crop(&self, x: u32, y: u32, width: u32, height: u32) -> Image {
        let (x, y) = (x.min(self.width), y.min(self.height));
        let (w, h) = (width.min(self.width - x), height.min(self.height - y));
        let pixels = (y..y + h)
            .flat_map(|row| {
                let start = (row * self.width + x) as usize;
                self.pixels[start..start + w as usize].iter().copied()
            })
            .collect();
        Image {
            width: w,
            height: h,
            pixels,
        }
    }

    pub fn to_rgba(&self) -> image::RgbaImage {
        let raw = self.pixels.iter().flatten().copied().collect();
        image::RgbaImage::from_raw(self.width, self.height, raw)
            .expect("pixel count matches the size")
    }
}

/// Working-space colours per pixel, rows from the top: what shading and the air make and
/// [`Accumulation`](crate::pipeline::pixel_samples::Accumulation) averages and encodes.
pub struct Radiance {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<Vec3>,
}

/// The share of the ambient light reaching a terrain point (in the local frame), 0 to 1.
pub type AmbientShare<'a> = dyn Fn(DVec3) -> f32 + Sync + 'a;

/// What shading reads over each pixel's footprint rather than at its centre.
#[derive(Clone, Copy)]
pub struct Footprints<'a> {
    /// The normals under each pixel (used with smooth normals); none where the GPU reads
    /// them as it shades, and the surface's own normal elsewhere.
    pub normals: Option<&'a [FootprintNormal]>,
    /// The share of each pixel's footprint the light reaches, faces turned from it counted
    /// unlit (see [`crate::pipeline::footprint_shadows`]); none: the mask's decision, a face
    /// turned away taking its neighbours' cast light.
    pub sunlit: Option<&'a [f32]>,
}

/// What shading reads, made by the stages before it.
#[derive(Clone, Copy)]
pub struct ShadeInputs<'a> {
    pub gbuffer: &'a GBuffer,
    pub mask: &'a ShadowMask,
    pub lighting: &'a Lighting,
    /// Each pixel's colour: the surface's, or the plain sky's.
    pub colours: &'a [Vec3],
    /// Where given, smooth normals and the light are taken over the pixels' footprints.
    pub footprints: Option<Footprints<'a>>,
    /// The eye's ray through each pixel, along which the air's sky is seen.
    pub rays: &'a (dyn Fn(usize) -> DVec3 + Sync),
    /// Where given, scales each point's ambient term.
    pub ambient_share: Option<&'a AmbientShare<'a>>,
}

/// Shades every pixel of the G-buffer: terrain by the lighting model in the pixel's colour,
/// the rest as sky: the air's along the pixel's ray under haze, else the plain sky the
/// colours hold. The air in front of the terrain is [`through_air`]'s.
pub fn shade(inputs: &ShadeInputs) -> Radiance {
    let ShadeInputs {
        gbuffer,
        mask,
        lighting,
        colours,
        footprints,
        rays,
        ambient_share,
    } = *inputs;
    let working = Working::new(lighting, ambient_share);
    let pixels = gbuffer
        .texels
        .par_iter()
        .enumerate()
        .map(|(i, texel)| match texel {
            None => match &lighting.atmosphere {
                Some(air) => air.sky(rays(i)),
                None => colours[i],
            },
            Some(t) => {
                let point = gbuffer.point(t);
                let normal = lighting.normals_at(footprints, t, i);
                let to_eye = (gbuffer.eye - point).normalize_or(DVec3::Z).as_vec3();
                let incidence = Incidence::new(&normal, lighting.light.toward(point).as_vec3());
                let sunlit = match footprints.map(|f| f.sunlit) {
                    // The clamped cosine leaves out the faces turned away already.
                    Some(Some(share)) if incidence.facing > 1e-3 => {
                        (share[i] / incidence.facing).min(1.0)
                    }
                    Some(Some(share)) => share[i],
                    Some(None) if mask.faces_away[i] => neighbours_cast_light(gbuffer, mask, i),
                    _ => mask.sunlit[i],
                };
                let under_water = lighting.under_water(t);
                working.point(point, &incidence, to_eye, under_water, sunlit, colours[i])
            }
        })
        .collect();
    Radiance {
        width: gbuffer.width,
        height: gbuffer.height,
        pixels,
    }
}

/// The light that cast shadows leave a pixel whose own point faces away from it, for the
/// part of its footprint that faces the light: the mean over its eight neighbours that face
/// the light (none: in shadow).
fn neighbours_cast_light(gbuffer: &GBuffer, mask: &ShadowMask, i: usize) -> f32 {
    let (w, h) = (gbuffer.width as usize, gbuffer.height as usize);
    let (x, y) = (i % w.max(1), i / w.max(1));
    let (mut sum, mut n) = (0.0, 0);
    for ny in y.saturating_sub(1)..(y + 2).min(h) {
        for nx in x.saturating_sub(1)..(x + 2).min(w) {
            let j = ny * w + nx;
            if !mask.faces_away[j] && gbuffer.texels[j].is_some() {
                sum += mask.sunlit[j];
                n += 1;
            }
        }
    }
    if n == 0 { 0.0 } else { sum / n as f32 }
}

/// Veils every terrain pixel by the air between it and the eye (the sky is already the air's).
pub fn through_air(radiance: &mut Radiance, gbuffer: &GBuffer, air: &Atmosphere) {
    radiance
        .pixels
        .par_iter_mut()
        .zip(&gbuffer.texels)
        .for_each(|(c, texel)| {
            if let Some(t) = texel {
                *c = air.through_air(*c, gbuffer.point(t));
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_stop_s_alpha_shows_the_plain_surface_and_a_ramp_s_nodata_paints_voids() {
        let ramp = crate::look::ramp::Ramp::parse(
            "0 255 0 0 0\n100 255 0 0 255\nnv 0 0 255\n",
            std::path::Path::new("r.txt"),
        )
        .unwrap();
        let albedo = Albedo {
            tints: Some(ramp.tints((0.0, 100.0))),
            drape: None,
        };
        // Halfway: red at alpha 0.5 over white.
        assert_eq!(
            albedo.at(DVec3::ZERO, 50.0, false),
            Vec3::new(1.0, 0.5, 0.5)
        );
        assert_eq!(albedo.at(DVec3::ZERO, 50.0, true), Vec3::new(0.0, 0.0, 1.0));
        assert_eq!(Albedo::default().at(DVec3::ZERO, 50.0, true), Vec3::ONE);
    }

    #[test]
    fn srgb_decoding_undoes_encoding() {
        for v in [0.0f32, 0.002, 0.04, 0.2, 0.5, 0.9, 1.0] {
            let back = decode_srgb(encode_srgb(Vec3::splat(v)));
            assert!((back.x - v).abs() < 1e-5, "{v}: {back}");
        }
        assert!((encode_srgb(Vec3::splat(0.18)).x - 0.4614).abs() < 1e-3);
    }

    #[test]
    fn nothing_not_finite_reaches_a_pixel() {
        assert_eq!(to_byte(f32::NAN), 0);
        assert_eq!(to_byte(f32::INFINITY), 0);
        assert_eq!(to_byte(2.0), 255);
    }
}
