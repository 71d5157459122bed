//! The lighting model (the paper's Attribute): ambient + diffuse + specular (Phong, with the
//! gloss exponent) where the light reaches, ambient alone in shadow, a sky behind.
//!
//! Colours are display values in 0..1 (no gamma curve), as in the paper, so a flat plane under
//! a light at altitude a shades to exactly ambient + diffuse * sin(a) (+ the specular term).

use glam::{DVec3, Vec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::eye_pass::GBuffer;
use crate::light_pass::LightSource;
use crate::shadow::ShadowMask;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Texture {
    /// Plain: the coefficients alone give the colour.
    None,
    /// Hypsometric tints from the DEM's lowest to its highest point, water at or below 0 m.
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
    /// Lowest and highest DEM height, for the elevation tints.
    pub height_range: (f32, f32),
    /// Tint voids (filled cells) so they can be told from data.
    pub show_voids: bool,
}

const VOID_TINT: Vec3 = Vec3::new(0.85, 0.35, 0.75);
const WATER: Vec3 = Vec3::new(0.30, 0.45, 0.62);
const RAMP: [(f32, Vec3); 5] = [
    (0.0, Vec3::new(0.36, 0.55, 0.33)),
    (0.25, Vec3::new(0.70, 0.70, 0.46)),
    (0.55, Vec3::new(0.62, 0.48, 0.34)),
    (0.8, Vec3::new(0.72, 0.69, 0.66)),
    (1.0, Vec3::new(0.98, 0.98, 0.98)),
];

fn elevation_tint(height: f32, (lo, hi): (f32, f32)) -> Vec3 {
    if height <= 0.0 && lo <= 0.0 {
        return WATER;
    }
    let s = if hi > lo {
        ((height - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.0
    };
    for pair in RAMP.windows(2) {
        let ((s0, c0), (s1, c1)) = (pair[0], pair[1]);
        if s <= s1 {
            return c0.lerp(c1, (s - s0) / (s1 - s0));
        }
    }
    RAMP[RAMP.len() - 1].1
}

/// The sky seen along a ray: from a pale horizon to a deeper zenith.
pub fn sky(dir: DVec3) -> Vec3 {
    let up = dir.z.clamp(0.0, 1.0) as f32;
    Vec3::new(0.80, 0.86, 0.93).lerp(Vec3::new(0.36, 0.55, 0.84), up.sqrt())
}

/// The colour of one terrain point. `lit` is the shadow decision; `to_eye` points at the eye.
pub fn shade_point(
    lighting: &Lighting,
    point: DVec3,
    normal: Vec3,
    to_eye: Vec3,
    height: f32,
    lit: bool,
    void: bool,
) -> Vec3 {
    let m = &lighting.material;
    let albedo = match m.texture {
        Texture::None => Vec3::ONE,
        Texture::Elevation => elevation_tint(height, lighting.height_range),
    };
    let albedo = if void && lighting.show_voids {
        albedo.lerp(VOID_TINT, 0.7)
    } else {
        albedo
    };
    let mut c = Vec3::from(m.ambient) * albedo;
    if lit {
        let l = lighting.light.toward(point).as_vec3();
        let light = Vec3::from(lighting.colour) * lighting.intensity;
        let n_dot_l = normal.dot(l).max(0.0);
        c += Vec3::from(m.diffuse) * albedo * light * n_dot_l;
        let ks = Vec3::from(m.specular);
        if ks != Vec3::ZERO && n_dot_l > 0.0 {
            let r = 2.0 * normal.dot(l) * normal - l;
            let r_dot_v = r.dot(to_eye);
            if r_dot_v > 0.0 {
                c += ks * light * r_dot_v.powf(m.gloss.max(0.0));
            }
        }
    }
    c
}

/// Display value of a colour channel, with anything not finite drawn black.
fn to_byte(v: f32) -> u8 {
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
    pub fn to_rgba(&self) -> image::RgbaImage {
        let raw = self.pixels.iter().flatten().copied().collect();
        image::RgbaImage::from_raw(self.width, self.height, raw)
            .expect("pixel count matches the size")
    }
}

/// Shades every pixel of the G-buffer.
pub fn shade(
    gbuffer: &GBuffer,
    mask: &ShadowMask,
    lighting: &Lighting,
    rays: &(dyn Fn(usize) -> DVec3 + Sync),
) -> Image {
    let pixels = gbuffer
        .texels
        .par_iter()
        .enumerate()
        .map(|(i, texel)| {
            let c = match texel {
                None => sky(rays(i)),
                Some(t) => {
                    let point = gbuffer.point(t);
                    let normal = match lighting.normals {
                        Normals::Smooth => t.smooth_normal,
                        Normals::Flat => t.flat_normal,
                    };
                    let to_eye = (gbuffer.eye - point).normalize_or(DVec3::Z).as_vec3();
                    shade_point(
                        lighting,
                        point,
                        normal,
                        to_eye,
                        t.height,
                        mask.lit[i],
                        t.void,
                    )
                }
            };
            [to_byte(c.x), to_byte(c.y), to_byte(c.z), 255]
        })
        .collect();
    Image {
        width: gbuffer.width,
        height: gbuffer.height,
        pixels,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tints_run_from_low_green_to_white_peaks() {
        let lo = elevation_tint(100.0, (100.0, 3000.0));
        let hi = elevation_tint(3000.0, (100.0, 3000.0));
        assert!(lo.y > lo.x && hi.min_element() > 0.95);
        assert_eq!(elevation_tint(0.0, (0.0, 100.0)), WATER);
        assert!(elevation_tint(f32::NAN, (0.0, 100.0)).is_finite());
    }

    #[test]
    fn nothing_not_finite_reaches_a_pixel() {
        assert_eq!(to_byte(f32::NAN), 0);
        assert_eq!(to_byte(f32::INFINITY), 0);
        assert_eq!(to_byte(2.0), 255);
    }
}
