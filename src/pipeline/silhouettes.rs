//! The terrain's outline against the sky, each pixel covered by its share of terrain. One
//! sample at a pixel's centre makes the outline a staircase between the terrain's colour and
//! the sky's, the largest errors of a picture against what the eye sees. At each pixel on
//! the outline, rays bisect the pixel along the outline's normal (from the terrain mask
//! around it) to place the outline within the pixel, and the pixel takes the terrain's and
//! the sky's colours in the shares of its square on either side of that line.

use glam::{DVec2, Vec3};
use rayon::prelude::*;

use crate::pipeline::camera::Ray;
use crate::pipeline::eye_pass::GBuffer;
use crate::pipeline::shade::Radiance;

/// Halvings of the interval along the normal that place the outline: to a sixteenth of the
/// pixel's width across it.
const BISECTIONS: usize = 3;

/// Whether a ray from the eye meets the terrain (or anything drawn in front of the sky).
pub type Meets<'a> = dyn Fn(&Ray) -> bool + Sync + 'a;

/// A pixel on the terrain's outline and how it is covered: `share` of its region is terrain,
/// the rest sky, each taking its colour from the pixel itself or from its neighbour `across`
/// the outline.
#[derive(Clone, Copy, Debug)]
pub struct OutlinePixel {
    pub pixel: u32,
    pub across: u32,
    /// Whether the pixel's own sample met terrain (then `across` gives the sky's colour).
    pub own_terrain: bool,
    pub share: f32,
}

/// The pixels of `gbuffer` (of its view) on the terrain's outline, each with the share of its
/// region, `scale` pixels wide about its sample point, that rays tested by `meets` find
/// terrain in. It depends on the view and the terrain alone, so that a change of the light or
/// the material covers the new colours without tracing again ([`cover_outline`]).
pub fn outline_pixels(gbuffer: &GBuffer, meets: &Meets, scale: f64) -> Vec<OutlinePixel> {
    let (w, h) = (gbuffer.width as usize, gbuffer.height as usize);
    let inside = |x: isize, y: isize| x >= 0 && y >= 0 && (x as usize) < w && (y as usize) < h;
    let seen: Vec<bool> = gbuffer.texels.par_iter().map(Option::is_some).collect();
    // Beyond the image's edge as sky.
    let terrain = |x: isize, y: isize| inside(x, y) && seen[y as usize * w + x as usize];
    // Only pixels beside one of the other kind: the outline crosses no others.
    (0..h)
        .into_par_iter()
        .flat_map_iter(|y| {
            let mixed = beside_the_other_kind(&seen, [w, h], y);
            (0..w).filter(move |&x| mixed[x]).map(move |x| y * w + x)
        })
        .filter_map(|i| {
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            let own = seen[i];
            // The gradient of the terrain mask over the 3 x 3 around: toward the terrain.
            let mut gradient = DVec2::ZERO;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let weight = if dx == 0 || dy == 0 { 2.0 } else { 1.0 };
                    if terrain(x + dx, y + dy) {
                        gradient += DVec2::new(dx as f64, dy as f64) * weight;
                    }
                }
            }
            let normal = gradient.try_normalize()?;
            let centre = DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            let at = |s: f64| {
                let p = centre + normal * s;
                meets(&gbuffer.view.ray(p.x, p.y))
            };
            // The square's half-extent along the normal.
            let reach = 0.5 * scale * (normal.x.abs() + normal.y.abs());
            // The outline lies between a point with terrain and one without, or not in the
            // pixel at all.
            let (mut sky, mut ground) = if own { (-reach, 0.0) } else { (0.0, reach) };
            if at(if own { sky } else { ground }) == own {
                return None;
            }
            for _ in 0..BISECTIONS {
                let mid = 0.5 * (sky + ground);
                if at(mid) {
                    ground = mid;
                } else {
                    sky = mid;
                }
            }
            let share = share_beyond(normal * scale, 0.5 * (sky + ground)) as f32;
            // The colour across the outline: of the neighbour there most nearly along the
            // normal, on the other side.
            let toward = if own { -normal } else { normal };
            let mut best: Option<(f64, usize)> = None;
            for dy in -1..=1isize {
                for dx in -1..=1isize {
                    let alignment = DVec2::new(dx as f64, dy as f64)
                        .normalize_or_zero()
                        .dot(toward);
                    if (dx, dy) != (0, 0)
                        && inside(x + dx, y + dy)
                        && terrain(x + dx, y + dy) != own
                        && best.is_none_or(|(b, _)| alignment > b)
                    {
                        best = Some((alignment, (y + dy) as usize * w + (x + dx) as usize));
                    }
                }
            }
            let (_, across) = best?;
            Some(OutlinePixel {
                pixel: i as u32,
                across: across as u32,
                own_terrain: own,
                share,
            })
        })
        .collect()
}

/// Which pixels of row `y` of the `w` x `h` mask `terrain` have a pixel of the other kind
/// among their eight neighbours, beyond the image's edge counting as sky: the only ones
/// the outline may cross. Found from each column's three pixels, whether all or any are
/// terrain, rather than from each pixel's neighbours apart: most pixels are none of them.
fn beside_the_other_kind(terrain: &[bool], [w, h]: [usize; 2], y: usize) -> Vec<bool> {
    let at = |r: usize, x: usize| r < h && terrain[r * w + x];
    let columns: Vec<(bool, bool)> = (0..w)
        .map(|x| {
            let (up, here, down) = (y > 0 && at(y - 1, x), at(y, x), at(y + 1, x));
            (up && here && down, up || here || down)
        })
        .collect();
    (0..w)
        .map(|x| {
            let around = &columns[x.saturating_sub(1)..(x + 2).min(w)];
            match terrain[y * w + x] {
                true => x == 0 || x + 1 == w || !around.iter().all(|c| c.0),
                false => around.iter().any(|c| c.1),
            }
        })
        .collect()
}

/// Covers each pixel of `radiance` on the outline by its share of terrain: the terrain's
/// colour and the sky's, one the pixel's own, the other its neighbour's across the outline.
pub fn cover_outline(radiance: &mut Radiance, outline: &[OutlinePixel]) {
    // Every colour from the pixels as shaded, before any is covered.
    let covered: Vec<Vec3> = outline
        .par_iter()
        .map(|o| {
            let (here, there) = (
                radiance.pixels[o.pixel as usize],
                radiance.pixels[o.across as usize],
            );
            let (ground, sky) = if o.own_terrain {
                (here, there)
            } else {
                (there, here)
            };
            ground * o.share + sky * (1.0 - o.share)
        })
        .collect();
    for (o, colour) in outline.iter().zip(covered) {
        radiance.pixels[o.pixel as usize] = colour;
    }
}

/// The share of the unit square, centred on the origin and scaled along `n` (the normal
/// times the square's side), where n . q > d: the chance that n.x X + n.y Y exceeds d for X
/// and Y uniform over [-1/2, 1/2], one minus the distribution of a sum of two uniforms.
fn share_beyond(n: DVec2, d: f64) -> f64 {
    let (a, b) = (n.x.abs().max(n.y.abs()), n.x.abs().min(n.y.abs()));
    if a <= 0.0 {
        return if d < 0.0 { 1.0 } else { 0.0 };
    }
    // The sum's density is a trapezoid over [-(a + b)/2, (a + b)/2], flat over |s| < (a - b)/2.
    let below = |s: f64| -> f64 {
        let (lo, flat) = (-(a + b) / 2.0, (a - b) / 2.0);
        if s <= lo {
            0.0
        } else if s >= -lo {
            1.0
        } else if b <= 0.0 {
            (s - lo) / a
        } else if s < -flat {
            (s - lo).powi(2) / (2.0 * a * b)
        } else if s <= flat {
            (b / 2.0 + s + flat) / a
        } else {
            1.0 - (-lo - s).powi(2) / (2.0 * a * b)
        }
    };
    1.0 - below(d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against each pixel's eight neighbours looked at one by one, on a mask of blobs and
    /// lone pixels that touches the image's edges.
    #[test]
    fn the_pixels_beside_the_other_kind_are_found_from_columns() {
        let (w, h) = (23, 11);
        let terrain: Vec<bool> = (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f64, (i / w) as f64);
                (x * 0.7).sin() + (y * 1.3).cos() > 0.3 || (i * 7919) % 13 == 0
            })
            .collect();
        let kind = |x: isize, y: isize| {
            x >= 0
                && y >= 0
                && x < w as isize
                && y < h as isize
                && terrain[y as usize * w + x as usize]
        };
        for y in 0..h {
            let found = beside_the_other_kind(&terrain, [w, h], y);
            for (x, found) in found.into_iter().enumerate() {
                let (x, y) = (x as isize, y as isize);
                let own = kind(x, y);
                let beside = (-1..=1).any(|dy| (-1..=1).any(|dx| kind(x + dx, y + dy) != own));
                assert_eq!(found, beside, "pixel ({x}, {y}), terrain {own}");
            }
        }
        assert!(terrain.iter().any(|t| *t) && terrain.iter().any(|t| !*t));
    }

    #[test]
    fn a_line_cuts_the_square_in_the_share_of_its_area() {
        // Along an axis: the share beyond is the square's width beyond d.
        let x = DVec2::new(1.0, 0.0);
        for d in [-0.6f64, -0.5, -0.2, 0.0, 0.3, 0.5] {
            let expected = (0.5 - d).clamp(0.0, 1.0);
            assert!((share_beyond(x, d) - expected).abs() < 1e-12, "d {d}");
        }
        // A diagonal through a corner's neighbourhood: the corner triangle beyond
        // x + y > 1 - e, of area e^2 / 2, scaled by 1 / sqrt 2 along n.
        let diagonal = DVec2::new(1.0, 1.0).normalize();
        for e in [0.1, 0.4, 0.9] {
            let d = (1.0 - e) / 2f64.sqrt();
            assert!(
                (share_beyond(diagonal, d) - e * e / 2.0).abs() < 1e-12,
                "e {e}"
            );
        }
        // Symmetric: the share beyond -d is what is not beyond d.
        let n = DVec2::new(0.8, -0.6);
        for d in [0.05, 0.3, 0.65] {
            assert!((share_beyond(n, -d) - (1.0 - share_beyond(n, d))).abs() < 1e-12);
        }
    }
}
