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
//! the terrain looking at a far edge, it is not drawn (the terrain is the block's top).
//!
//! Around voids, as an option ([`SolidBase::around_voids`]), the block has holes: each void
//! sample's square of the grid is open from the bottom up ([`Holes`]). A pixel whose ray meets
//! the (filled) surface over a void walks on through the void squares to the wall of the
//! first square that is not void, below the surface's height there, or to the bottom; its
//! shadow ray walks out of the hole the same way before the samples decide the rest. A ray
//! that leaves a hole over its rim keeps the filled surface it met: the filled heights lie
//! within the rim's, so this is a glancing ray at the rim.

use glam::DVec3;
use serde::{Deserialize, Serialize};

use crate::dem::Dem;
use crate::map::Bilinear;
use crate::pipeline::camera::Ray;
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
    /// Holes through the block where the DEM has voids, walled down to the bottom. Default:
    /// false (voids are filled terrain).
    pub around_voids: bool,
}

/// A soil's brown.
pub const SOIL: [f32; 3] = [0.52, 0.38, 0.26];

impl Default for SolidBase {
    fn default() -> SolidBase {
        SolidBase {
            depth: None,
            colour: SOIL,
            around_voids: false,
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
    /// Holes where the DEM has voids.
    pub around_voids: bool,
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
            around_voids: base.around_voids,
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

impl Block<'_> {
    fn of<'a>(dem: &'a Dem, settings: &BaseSettings) -> Block<'a> {
        let (width, height) = dem.extent();
        Block {
            dem,
            half: [width / 2.0, height / 2.0],
            bottom: settings.bottom,
            exaggeration: settings.exaggeration,
        }
    }
}

/// Whether a ray meets an outer face of the block that `settings` stands under `dem`.
pub fn base_meets(dem: &Dem, settings: &BaseSettings, ray: &Ray) -> bool {
    Block::of(dem, settings).meet(ray.origin, ray.dir).is_some()
}

/// A face met: how far along the ray, where, and its outward normal.
pub struct Face {
    pub t: f64,
    pub point: DVec3,
    pub normal: DVec3,
}

/// Where a walk through the voids' holes ends.
pub enum HoleExit {
    /// The wall of a square that is not void, below the surface there (its normal into the
    /// hole).
    Wall(Face),
    /// The block's bottom.
    Bottom(Face),
    /// Over the rim of the hole: this point, above the surface at the square's edge.
    Rim(DVec3),
    /// Out of the grid still inside a hole.
    Out,
}

/// The DEM's voids as holes through the block, in the local frame: the square around each
/// void sample, one cell a side, open from the bottom up.
pub struct Holes<'a> {
    dem: &'a Dem,
    half: [f64; 2],
    exaggeration: f64,
}

impl<'a> Holes<'a> {
    pub fn new(dem: &'a Dem, exaggeration: f64) -> Holes<'a> {
        let (width, height) = dem.extent();
        Holes {
            dem,
            half: [width / 2.0, height / 2.0],
            exaggeration,
        }
    }

    /// The grid's coordinates of a point: columns east, rows south, a sample at each whole
    /// number (its square half a cell around it).
    fn grid(&self, x: f64, y: f64) -> [f64; 2] {
        let cell = self.dem.cell_size;
        [(x + self.half[0]) / cell[0], (self.half[1] - y) / cell[1]]
    }

    fn is_void(&self, col: i64, row: i64) -> bool {
        !self
            .dem
            .valid
            .get(row as usize * self.dem.width + col as usize)
    }

    /// The surface's height at (x, y), bilinear between the samples, exaggerated.
    fn surface(&self, x: f64, y: f64) -> f64 {
        let dem = self.dem;
        let [u, v] = self.grid(x, y);
        Bilinear::at(dem.width, dem.height, u, v).of(&dem.heights) * self.exaggeration
    }

    /// Walks `origin + t dir` from `t0`, a point in a void's square, through the void squares
    /// to where it ends: a wall, the `bottom` (where one is given), over a rim, or out.
    pub fn walk(&self, origin: DVec3, dir: DVec3, t0: f64, bottom: Option<f64>) -> HoleExit {
        let dem = self.dem;
        let cell = dem.cell_size;
        let [u0, v0] = self.grid(origin.x, origin.y);
        // Squares are centred on the samples: their edges at half-integer grid coordinates.
        let (du, dv) = (dir.x / cell[0], -dir.y / cell[1]);
        let start = origin + t0 * dir;
        let [us, vs] = self.grid(start.x, start.y);
        let (mut col, mut row) = ((us + 0.5).floor() as i64, (vs + 0.5).floor() as i64);
        let inside = |c: i64, r: i64| {
            (0..dem.width as i64).contains(&c) && (0..dem.height as i64).contains(&r)
        };
        let next = |index: i64, rate: f64, from: f64| {
            let edge = if rate > 0.0 {
                index as f64 + 0.5
            } else {
                index as f64 - 0.5
            };
            if rate == 0.0 {
                f64::INFINITY
            } else {
                (edge - from) / rate
            }
        };
        for _ in 0..2 * (dem.width + dem.height) {
            if !inside(col, row) {
                return HoleExit::Out;
            }
            let (tu, tv) = (next(col, du, u0), next(row, dv, v0));
            let t_exit = tu.min(tv);
            if let Some(bottom) = bottom
                && dir.z < 0.0
            {
                let t = (bottom - origin.z) / dir.z;
                if t <= t_exit {
                    let point = origin + t * dir;
                    return HoleExit::Bottom(Face {
                        t,
                        point,
                        normal: DVec3::Z,
                    });
                }
            }
            if !t_exit.is_finite() {
                // Straight up or down: the bottom (below), or the open sky over the hole.
                return match dir.z > 0.0 {
                    true => {
                        let above = (dem.height_range().1 as f64 + 1.0) * self.exaggeration;
                        HoleExit::Rim(DVec3::new(start.x, start.y, above.max(start.z)))
                    }
                    false => HoleExit::Out,
                };
            }
            let mut normal = DVec3::ZERO;
            if tu < tv {
                col += du.signum() as i64;
                normal.x = -du.signum();
            } else {
                row += dv.signum() as i64;
                normal.y = dv.signum();
            }
            if !inside(col, row) {
                return HoleExit::Out;
            }
            if self.is_void(col, row) {
                continue;
            }
            let point = origin + t_exit * dir;
            if point.z <= self.surface(point.x, point.y) {
                return HoleExit::Wall(Face {
                    t: t_exit,
                    point,
                    normal,
                });
            }
            return HoleExit::Rim(point);
        }
        HoleExit::Out
    }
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
    let block = Block::of(dem, settings);
    let holes = settings
        .around_voids
        .then(|| Holes::new(dem, settings.exaggeration));
    let view = &gbuffer.view;
    let mut texels = reuse.map(|g| g.texels).unwrap_or_default();
    texels.clear();
    texels.extend_from_slice(&gbuffer.texels);
    GBuffer::of(view, texels, cancel, |y, row| {
        for (x, texel) in row.iter_mut().enumerate() {
            let ray = view.ray(x as f64 + 0.5, y as f64 + 0.5);
            let terrain_t = texel.map(|t| (t.point - ray.origin).dot(ray.dir));
            if let Some(face) = block.meet(ray.origin, ray.dir)
                && terrain_t.is_none_or(|t| face.t < t)
            {
                *texel = Some(wall_texel(&face, settings.exaggeration, false));
                continue;
            }
            let (Some(holes), Some(met), Some(t)) = (&holes, &texel, terrain_t) else {
                continue;
            };
            if !met.void {
                continue;
            }
            match holes.walk(ray.origin, ray.dir, t, Some(settings.bottom)) {
                HoleExit::Wall(face) | HoleExit::Bottom(face) => {
                    *texel = Some(wall_texel(&face, settings.exaggeration, true));
                }
                HoleExit::Rim(_) | HoleExit::Out => {}
            }
        }
    })
}

/// The texel of a face of the block (`in_hole`: of a void's hole, marked void as well).
fn wall_texel(face: &Face, exaggeration: f64, in_hole: bool) -> Texel {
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
        void: in_hole,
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

    /// [`ramp`] flat at 100 m with the 3 x 3 samples around its centre (x and y from -10 to
    /// 10 m) void: a hole 30 m square, from -15 to 15 m.
    fn holed() -> Dem {
        let heights = (0..121)
            .map(|i| {
                let (c, r) = (i % 11, i / 11);
                if (4..=6).contains(&c) && (4..=6).contains(&r) {
                    f32::NAN
                } else {
                    100.0
                }
            })
            .collect();
        Dem::from_heights(11, 11, heights, [10.0, 10.0])
    }

    #[test]
    fn a_ray_into_a_hole_meets_its_far_wall_its_bottom_or_leaves_over_its_rim() {
        let dem = holed();
        let holes = Holes::new(&dem, 1.0);
        // Straight down through the middle: the bottom.
        let down = holes.walk(DVec3::new(0.0, 0.0, 200.0), DVec3::NEG_Z, 100.0, Some(20.0));
        let HoleExit::Bottom(face) = down else {
            panic!("the bottom")
        };
        assert!((face.t - 180.0).abs() < 1e-9 && face.normal == DVec3::Z);
        // Eastward and down at 45 degrees from (0, 0, 100): the east wall at x = 15 m, 15 m
        // lower, facing west into the hole.
        let dir = DVec3::new(1.0, 0.0, -1.0).normalize();
        let HoleExit::Wall(face) = holes.walk(DVec3::new(0.0, 0.0, 100.0), dir, 0.0, Some(20.0))
        else {
            panic!("the east wall")
        };
        assert!((face.point - DVec3::new(15.0, 0.0, 85.0)).length() < 1e-9);
        assert_eq!(face.normal, DVec3::NEG_X);
        // Northward and down: the north wall, facing south.
        let dir = DVec3::new(0.0, 1.0, -1.0).normalize();
        let HoleExit::Wall(face) = holes.walk(DVec3::new(0.0, 0.0, 100.0), dir, 0.0, None) else {
            panic!("the north wall")
        };
        assert!((face.point.y - 15.0).abs() < 1e-9 && face.normal == DVec3::NEG_Y);
        // Up and out: over the rim, at the hole's edge.
        let up = DVec3::new(1.0, 0.0, 1.0).normalize();
        let HoleExit::Rim(p) = holes.walk(DVec3::new(0.0, 0.0, 90.0), up, 0.0, None) else {
            panic!("over the rim")
        };
        assert!((p - DVec3::new(15.0, 0.0, 105.0)).length() < 1e-9);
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
