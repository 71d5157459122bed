//! The solid base: the terrain as a block, with walls straight down from the DEM's edges to
//! a base below its lowest point, and a bottom.
//!
//! The block is not meshed. After the G-buffer, each pixel's ray meets its five faces (four
//! walls and the bottom) exactly, in f64; where a face is nearer than the terrain, or the ray
//! missed the terrain, the pixel's texel becomes the face's: its exact point, its outward
//! normal, marked [`Texel::wall`], which gives it the soil's colour and a shadow decided by
//! an exact ray through the samples (`ShadowMask::decide`). Whatever drew the G-buffer (the
//! CPU's z-buffer, the GPU's, rays through the samples past the vertex budget), the walls
//! are the same.
//!
//! A wall's top follows the DEM's edge samples, straight between them: the edge of the
//! triangulated samples, and of the mesh at precision 1 (the surface passes through the
//! samples). A wall faces outward: seen from inside the block's outline, as from an eye over
//! the terrain looking at a far edge, it is not drawn (the terrain is the block's top). Walls
//! around voids are not made: a void is filled terrain (see [`crate::dem`]).

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::dem::Dem;
use crate::pipeline::eye_pass::{GBuffer, Texel};
use crate::support::cancel::{Cancel, Cancelled};

/// The solid base as a scene asks for it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SolidBase {
    /// How far below the DEM's lowest point the base lies, in the DEM's metres (scaled by
    /// the exaggeration with the heights); None: no base. Default: None.
    pub depth: Option<f64>,
    /// The walls' colour, 0 to 1 per channel, read as the ramp's colours are. Default:
    /// [`SOIL`].
    pub colour: [f32; 3],
}

/// A soil's brown.
pub const SOIL: [f32; 3] = [0.52, 0.38, 0.26];

impl Default for SolidBase {
    fn default() -> SolidBase {
        SolidBase {
            depth: None,
            colour: SOIL,
        }
    }
}

/// The base stage's settings: where the block's bottom lies in the local frame, and the
/// exaggeration its walls' tops are read at.
#[derive(Clone, Debug, PartialEq)]
pub struct BaseSettings {
    /// The bottom's height in the local frame (metres, exaggerated).
    pub bottom: f64,
    pub exaggeration: f64,
}
impl crate::stage::Settings for BaseSettings {}

impl BaseSettings {
    /// The settings of `base` under `dem` at `exaggeration`, where the scene has a base.
    pub fn of(base: &SolidBase, dem: &Dem, exaggeration: f64) -> Option<BaseSettings> {
        let depth = base.depth?;
        let lowest = dem.height_range().0 as f64;
        Some(BaseSettings {
            bottom: (lowest - depth) * exaggeration,
            exaggeration,
        })
    }
}

/// The block's outline and its edges' heights, in the local frame (origin at the grid's
/// centre, x east, y north, as the mesh's).
struct Block<'a> {
    dem: &'a Dem,
    /// Half the extent from the first to the last sample, east-west and north-south.
    half: [f64; 2],
    bottom: f64,
    exaggeration: f64,
}

/// A face met: how far along the ray, where, and its outward normal.
struct Face {
    t: f64,
    point: DVec3,
    normal: DVec3,
}

impl Block<'_> {
    /// The height of the DEM's edge where its wall `axis` (0: a west or east wall, a plane
    /// of constant x; 1: a south or north wall) on `side` (-1 or +1) is at `along` metres
    /// (y for axis 0, x for axis 1), straight between the edge's samples.
    fn top(&self, axis: usize, side: f64, along: f64) -> f64 {
        let dem = self.dem;
        let cell = dem.cell_size;
        let (count, position) = match axis {
            // Rows run from the north: row r lies at y = half - r cells.
            0 => (dem.height, (self.half[1] - along) / cell[1]),
            _ => (dem.width, (along + self.half[0]) / cell[0]),
        };
        let last = count.saturating_sub(1);
        let position = position.clamp(0.0, last as f64);
        let k = (position.floor() as usize).min(last.saturating_sub(1));
        let s = position - k as f64;
        let sample = |i: usize| -> f64 {
            let i = i.min(last);
            let (col, row) = match (axis, side > 0.0) {
                (0, false) => (0, i),
                (0, true) => (dem.width - 1, i),
                (_, false) => (i, dem.height - 1),
                (_, true) => (i, 0),
            };
            dem.at(col, row) as f64
        };
        (sample(k) * (1.0 - s) + sample(k + 1) * s) * self.exaggeration
    }

    /// The nearest face of the block in front of `origin` along `dir` that faces it.
    fn meet(&self, origin: DVec3, dir: DVec3) -> Option<Face> {
        let mut nearest: Option<Face> = None;
        let mut offer = |face: Face| {
            if face.t > 0.0 && nearest.as_ref().is_none_or(|n| face.t < n.t) {
                nearest = Some(face);
            }
        };
        for axis in 0..2 {
            for side in [-1.0, 1.0] {
                // Only a wall the ray enters through its outer face.
                if dir[axis] * side >= 0.0 {
                    continue;
                }
                let t = (side * self.half[axis] - origin[axis]) / dir[axis];
                let point = origin + t * dir;
                let along = point[1 - axis];
                if !t.is_finite() || along.abs() > self.half[1 - axis] {
                    continue;
                }
                let top = self.top(axis, side, along);
                let (low, high) = (self.bottom.min(top), self.bottom.max(top));
                if (low..=high).contains(&point.z) {
                    let mut normal = DVec3::ZERO;
                    normal[axis] = side;
                    offer(Face { t, point, normal });
                }
            }
        }
        // The bottom, seen from below it (from above, the terrain hides it).
        if dir.z > 0.0 {
            let t = (self.bottom - origin.z) / dir.z;
            let point = origin + t * dir;
            if t.is_finite() && point.x.abs() <= self.half[0] && point.y.abs() <= self.half[1] {
                offer(Face {
                    t,
                    point,
                    normal: DVec3::NEG_Z,
                });
            }
        }
        nearest
    }
}

/// `gbuffer` with the block's faces where they are nearer than the terrain; `reuse` lends
/// an old product's memory.
pub fn with_base(
    gbuffer: &GBuffer,
    dem: &Dem,
    settings: &BaseSettings,
    reuse: Option<GBuffer>,
    cancel: &Cancel,
) -> Result<GBuffer, Cancelled> {
    let (width, height) = dem.extent();
    let block = Block {
        dem,
        half: [width / 2.0, height / 2.0],
        bottom: settings.bottom,
        exaggeration: settings.exaggeration,
    };
    let view = &gbuffer.view;
    let mut texels = reuse.map(|g| g.texels).unwrap_or_default();
    texels.clear();
    texels.extend_from_slice(&gbuffer.texels);
    GBuffer::of(view, texels, cancel, |y, row| {
        for (x, texel) in row.iter_mut().enumerate() {
            let ray = view.ray(x as f64 + 0.5, y as f64 + 0.5);
            let Some(face) = block.meet(ray.origin, ray.dir) else {
                continue;
            };
            let terrain_t = texel.map(|t| (t.point - ray.origin).dot(ray.dir));
            if terrain_t.is_none_or(|t| face.t < t) {
                *texel = Some(wall_texel(&face, settings.exaggeration));
            }
        }
    })
}

/// The texel of a face of the block.
fn wall_texel(face: &Face, exaggeration: f64) -> Texel {
    let normal = face.normal.as_vec3();
    let height = if exaggeration != 0.0 {
        face.point.z / exaggeration
    } else {
        0.0
    };
    Texel {
        // No triangle of the mesh: every stage that reads one asks `wall` first.
        triangle: 0,
        point: face.point,
        smooth_normal: normal,
        flat_normal: normal,
        height: height as f32,
        void: false,
        wall: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 11 x 11 grid 10 m apart rising 1 m a column eastward, from 100 m.
    fn ramp() -> Dem {
        let heights = (0..121).map(|i| 100.0 + (i % 11) as f32).collect();
        Dem::from_heights(11, 11, heights, [10.0, 10.0])
    }

    /// The block of [`ramp`] (100 m square) down to `bottom` at `exaggeration`.
    fn block(dem: &Dem, bottom: f64, exaggeration: f64) -> Block<'_> {
        Block {
            dem,
            half: [50.0, 50.0],
            bottom,
            exaggeration,
        }
    }

    #[test]
    fn a_wall_s_top_follows_the_edge_samples() {
        let dem = ramp();
        let block = block(&dem, 0.0, 2.0);
        // The south wall at x = -50 + 25 m: 2.5 columns in, 102.5 m, times 2.
        assert!((block.top(1, -1.0, -25.0) - 205.0).abs() < 1e-9);
        // The east wall is 110 m all along.
        assert!((block.top(0, 1.0, 13.0) - 220.0).abs() < 1e-9);
    }

    #[test]
    fn a_ray_from_the_south_meets_the_south_wall_between_bottom_and_top() {
        let dem = ramp();
        let block = block(&dem, 50.0, 1.0);
        let level = |z: f64| block.meet(DVec3::new(0.0, -200.0, z), DVec3::Y);
        let face = level(80.0).expect("the wall");
        assert!((face.t - 150.0).abs() < 1e-9 && face.normal == DVec3::NEG_Y);
        assert!(level(106.0).is_none(), "above the top (105 m at x = 0)");
        assert!(level(40.0).is_none(), "below the bottom");
        // From inside the outline no wall faces the eye.
        assert!(block.meet(DVec3::new(0.0, 0.0, 80.0), DVec3::Y).is_none());
        // From below, the bottom.
        let up = block.meet(DVec3::new(3.0, 4.0, 0.0), DVec3::Z).unwrap();
        assert!((up.t - 50.0).abs() < 1e-9 && up.normal == DVec3::NEG_Z);
    }
}
