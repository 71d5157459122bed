//! Cast shadows on the map, decided on the triangulated sample grid: the mesh at precision 1,
//! each cell split along the same diagonal as [`Mesh`] (from sample (i, j) to (i + 1, j + 1)).
//!
//! [`Tin`] is exact for that surface: along the ground track of the ray toward the sun the
//! surface's height is linear between the places where the track crosses a column line, a row
//! line or a cell diagonal, so the ray clears the terrain if and only if it clears it at every
//! such crossing, up to where it leaves the grid or climbs above the highest sample. The ray
//! walks the DEM's maximum mipmap ([`crate::pyramid`]), skipping every node whose highest
//! sample it clears, and tests the crossings only inside the 2 x 2-cell blocks it cannot
//! skip: O(log cells) a ray over open terrain. [`Tin::in_shadow_cell_by_cell`] tests every
//! crossing in turn, the same crossings at the same ray parameters, and gives the same answer.
//!
//! [`Indirect`] is the paper's method made per pixel: the light pass z-buffers the same
//! triangles from the sun, and a pixel is lit when the light-buffer sample at its own position
//! belongs to a triangle touching its point. The paper's per-triangle flag alone errs at a
//! shadow's edge (a triangle across it is all lit or all dark) and on triangles too small to
//! win a sample; testing at the pixel's own position in the light buffer removes both.

use glam::DVec3;

use crate::dem::Dem;
use crate::horizon::{Certainty, HeightGrid};
use crate::light_pass::LightPass;
use crate::mesh::Mesh;
use crate::pyramid::{Block, MaxPyramid, Track};

/// A ray grazing the terrain within this many metres counts as passing (heights are stored in
/// f32, whose rounding at a few thousand metres is far smaller).
const GRAZE: f64 = 1e-3;

/// Cells on each side of the light-buffer sample's triangle whose triangles the pixel's ray
/// is tested against (chosen by measuring against [`Tin`]).
const CANDIDATE_RING: usize = 1;

/// The sun's ray across the grid: per metre of ground, the change of (u, v) and of height.
#[derive(Clone, Copy, Debug)]
struct SunTrack {
    du: f64,
    dv: f64,
    rise: f64,
}

impl SunTrack {
    fn new(sun: DVec3, cell_size: [f64; 2]) -> SunTrack {
        let ground = sun.x.hypot(sun.y);
        // Straight overhead nothing casts a shadow; any ground direction will do.
        let (east, north) = if ground > 1e-12 {
            (sun.x / ground, sun.y / ground)
        } else {
            (0.0, 1.0)
        };
        let rise = if ground > 1e-12 {
            sun.z / ground
        } else {
            f64::INFINITY
        };
        SunTrack {
            du: east / cell_size[0],
            dv: -north / cell_size[1],
            rise,
        }
    }
}

/// The triangle surface through the DEM's samples, heights exaggerated, with the maximum
/// mipmap its shadow rays walk.
pub struct Tin<'a> {
    width: usize,
    height: usize,
    heights: &'a [f32],
    exaggeration: f64,
    pyramid: MaxPyramid,
    cell_size: [f64; 2],
}

/// One family of lines the ray crosses, `coordinate = k` for whole k, met by `start + s *
/// rate` at s = (k - start) / rate: computed afresh for each line, never accumulated, so that
/// the walk cell by cell and the pyramid's walk meet every line at the same s.
struct Crossings {
    line: f64,
    start: f64,
    rate: f64,
    step: f64,
}

impl Crossings {
    fn new(start: f64, rate: f64) -> Crossings {
        let (line, step) = if rate > 0.0 {
            (start.floor() + 1.0, 1.0)
        } else {
            (start.ceil() - 1.0, -1.0)
        };
        Crossings {
            line,
            start,
            rate,
            step,
        }
    }

    /// The ray's parameter at the next line (infinite when it runs along the lines).
    fn next(&self) -> f64 {
        if self.rate == 0.0 {
            f64::INFINITY
        } else {
            (self.line - self.start) / self.rate
        }
    }

    fn advance(&mut self) {
        self.line += self.step;
    }
}

impl<'a> Tin<'a> {
    pub fn new(dem: &'a Dem, exaggeration: f64) -> Tin<'a> {
        Tin {
            width: dem.width,
            height: dem.height,
            heights: &dem.heights,
            exaggeration,
            pyramid: MaxPyramid::build(dem.width, dem.height, &dem.heights, exaggeration),
            cell_size: dem.cell_size,
        }
    }

    #[inline]
    fn at(&self, c: usize, r: usize) -> f64 {
        self.heights[r * self.width + c] as f64 * self.exaggeration
    }

    /// The surface's height at sample coordinates (u, v), clamped into the grid.
    pub fn height(&self, u: f64, v: f64) -> f64 {
        let u = u.clamp(0.0, (self.width - 1) as f64);
        let v = v.clamp(0.0, (self.height - 1) as f64);
        let (i, j) = (
            (u.floor() as usize).min(self.width - 2),
            (v.floor() as usize).min(self.height - 2),
        );
        let (fu, fv) = (u - i as f64, v - j as f64);
        let a = self.at(i, j);
        let c = self.at(i + 1, j + 1);
        if fv >= fu {
            // Triangle (a, d, c): below the diagonal in v-down coordinates.
            let d = self.at(i, j + 1);
            a + fv * (d - a) + fu * (c - d)
        } else {
            let b = self.at(i + 1, j);
            a + fu * (b - a) + fv * (c - b)
        }
    }

    /// Whether the ray from the surface point at (u, v) toward a sun in direction `sun` meets
    /// the surface again, by a walk through the maximum mipmap: O(log cells) where the
    /// terrain stays below the ray.
    pub fn in_shadow(&self, u: f64, v: f64, sun: DVec3) -> bool {
        let track = self.track(u, v, &SunTrack::new(sun, self.cell_size));
        self.pyramid
            .walk(&track, GRAZE, |block| self.blocked_in(&track, block))
    }

    /// [`Self::in_shadow`] by a walk across every cell the ray crosses until it leaves the
    /// grid or rises above the highest sample: the definition the pyramid's walk is checked
    /// against, its cost the shadow's reach in cells.
    pub fn in_shadow_cell_by_cell(&self, u: f64, v: f64, sun: DVec3) -> bool {
        let t = self.track(u, v, &SunTrack::new(sun, self.cell_size));
        let mut columns = Crossings::new(t.u0, t.du);
        let mut rows = Crossings::new(t.v0, t.dv);
        let mut diagonals = Crossings::new(t.u0 - t.v0, t.du - t.dv);
        loop {
            let (sc, sr, sd) = (columns.next(), rows.next(), diagonals.next());
            let s = sc.min(sr).min(sd);
            if s > t.reach {
                return false;
            }
            let (u, v) = (t.u0 + s * t.du, t.v0 + s * t.dv);
            let terrain = if s == sc {
                columns.advance();
                Some(self.on_column(u, v))
            } else if s == sr {
                rows.advance();
                Some(self.on_row(u, v))
            } else {
                diagonals.advance();
                self.on_diagonal(u, v)
            };
            if terrain.is_some_and(|z| z > t.z0 + s * t.rise + GRAZE) {
                return true;
            }
        }
    }

    /// The ray from the surface at (u, v) (clamped into the grid) along `sun`, to where it
    /// leaves the grid or rises above every sample.
    fn track(&self, u: f64, v: f64, t: &SunTrack) -> Track {
        let (umax, vmax) = ((self.width - 1) as f64, (self.height - 1) as f64);
        let (u0, v0) = (u.clamp(0.0, umax), v.clamp(0.0, vmax));
        let z0 = self.height(u0, v0);
        let exit = |p: f64, rate: f64, hi: f64| {
            if rate > 0.0 {
                (hi - p) / rate
            } else if rate < 0.0 {
                -p / rate
            } else {
                f64::INFINITY
            }
        };
        let above_all = if t.rise > 0.0 {
            (self.pyramid.highest() - z0) / t.rise
        } else {
            f64::INFINITY
        };
        Track {
            u0,
            v0,
            z0,
            du: t.du,
            dv: t.dv,
            rise: t.rise,
            reach: exit(u0, t.du, umax)
                .min(exit(v0, t.dv, vmax))
                .min(above_all),
        }
    }

    /// Whether the ray meets the surface at a line crossing inside `block`.
    fn blocked_in(&self, t: &Track, block: Block) -> bool {
        let counts = |s: f64| s > 0.0 && s <= t.reach && s >= block.s_in && s <= block.s_out;
        let above = |s: f64, z: f64| z > t.z0 + s * t.rise + GRAZE;
        if t.du != 0.0 {
            for k in block.cols.0..=block.cols.1 {
                let s = (k as f64 - t.u0) / t.du;
                if counts(s) && above(s, self.on_column(t.u0 + s * t.du, t.v0 + s * t.dv)) {
                    return true;
                }
            }
        }
        if t.dv != 0.0 {
            for k in block.rows.0..=block.rows.1 {
                let s = (k as f64 - t.v0) / t.dv;
                if counts(s) && above(s, self.on_row(t.u0 + s * t.du, t.v0 + s * t.dv)) {
                    return true;
                }
            }
        }
        let rate = t.du - t.dv;
        if rate != 0.0 {
            let (lo, hi) = (
                block.cols.0 as isize - block.rows.1 as isize,
                block.cols.1 as isize - block.rows.0 as isize,
            );
            for k in lo..=hi {
                let s = (k as f64 - (t.u0 - t.v0)) / rate;
                if counts(s)
                    && self
                        .on_diagonal(t.u0 + s * t.du, t.v0 + s * t.dv)
                        .is_some_and(|z| above(s, z))
                {
                    return true;
                }
            }
        }
        false
    }

    /// The surface's height where the ray crosses a column line at (u, v).
    #[inline]
    fn on_column(&self, u: f64, v: f64) -> f64 {
        let k = (u.round() as usize).min(self.width - 1);
        let j = (v.floor() as usize).min(self.height - 2);
        let f = (v - j as f64).clamp(0.0, 1.0);
        self.at(k, j) + f * (self.at(k, j + 1) - self.at(k, j))
    }

    /// The surface's height where the ray crosses a row line at (u, v).
    #[inline]
    fn on_row(&self, u: f64, v: f64) -> f64 {
        let k = (v.round() as usize).min(self.height - 1);
        let i = (u.floor() as usize).min(self.width - 2);
        let f = (u - i as f64).clamp(0.0, 1.0);
        self.at(i, k) + f * (self.at(i + 1, k) - self.at(i, k))
    }

    /// The surface's height where the ray crosses a cell diagonal at (u, v), on the diagonal
    /// u - v = k of cell (i, i - k); None where that line only touches the grid at a corner
    /// sample, which the column and row crossings see.
    #[inline]
    fn on_diagonal(&self, u: f64, v: f64) -> Option<f64> {
        let (w, h) = (self.width as isize, self.height as isize);
        let k = (u - v).round() as isize;
        let (lo, hi) = (k.max(0), (w - 2).min(h - 2 + k));
        if lo > hi {
            return None;
        }
        let i = (u.floor() as isize).clamp(lo, hi);
        let j = (i - k) as usize;
        let i = i as usize;
        let f = (u - i as f64).clamp(0.0, 1.0);
        Some(self.at(i, j) + f * (self.at(i + 1, j + 1) - self.at(i, j)))
    }
}

/// The indirect decision over a light pass of the precision-1 mesh.
pub struct Indirect<'a> {
    mesh: &'a Mesh,
    pass: &'a LightPass,
    sun: DVec3,
    track: SunTrack,
    half: [f64; 2],
    cell_size: [f64; 2],
}

impl<'a> Indirect<'a> {
    /// `mesh` must have one vertex per DEM sample (precision 1) and `pass` be its light pass
    /// for a sun in direction `sun`.
    pub fn new(mesh: &'a Mesh, pass: &'a LightPass, sun: DVec3) -> Indirect<'a> {
        let cell_size = [
            (mesh.max.x - mesh.min.x) / (mesh.cols - 1).max(1) as f64,
            (mesh.max.y - mesh.min.y) / (mesh.rows - 1).max(1) as f64,
        ];
        Indirect {
            mesh,
            pass,
            sun,
            track: SunTrack::new(sun, cell_size),
            half: [(mesh.cols - 1) as f64 / 2.0, (mesh.rows - 1) as f64 / 2.0],
            cell_size,
        }
    }

    /// The triangle of grid cell (i, j) on the given side of its diagonal.
    #[inline]
    fn triangle(&self, i: usize, j: usize, upper: bool) -> usize {
        2 * (j * (self.mesh.cols - 1) + i) + upper as usize
    }

    /// The triangle containing (u, v) (clamped into the grid); on a shared edge, the one on
    /// the side where fv >= fu.
    fn triangle_at(&self, u: f64, v: f64) -> usize {
        let (cols, rows) = (self.mesh.cols, self.mesh.rows);
        let u = u.clamp(0.0, (cols - 1) as f64);
        let v = v.clamp(0.0, (rows - 1) as f64);
        let (i, j) = (
            (u.floor() as usize).min(cols - 2),
            (v.floor() as usize).min(rows - 2),
        );
        self.triangle(i, j, u - (i as f64) > v - (j as f64))
    }

    /// Whether triangle `t`'s closure contains (u, v).
    fn touches(&self, t: usize, u: f64, v: f64) -> bool {
        const EDGE: f64 = 1e-6;
        let cell = t / 2;
        let cols = self.mesh.cols - 1;
        let (fu, fv) = (u - (cell % cols) as f64, v - (cell / cols) as f64);
        let inside = (-EDGE..=1.0 + EDGE).contains(&fu) && (-EDGE..=1.0 + EDGE).contains(&fv);
        inside
            && if t.is_multiple_of(2) {
                fv >= fu - EDGE
            } else {
                fu >= fv - EDGE
            }
    }

    /// Whether the surface point at sample coordinates (u, v) is in shadow.
    pub fn in_shadow(&self, u: f64, v: f64) -> bool {
        // The triangle the point's ray toward the sun leaves through decides self-shadow:
        // the ray clears it exactly when it faces the sun.
        let ahead = 1e-4;
        let leaving = self.triangle_at(
            u + ahead * self.track.du * self.cell_size[0],
            v + ahead * self.track.dv * self.cell_size[1],
        );
        if self.mesh.flat_normal(leaving).dot(self.sun) <= 0.0 {
            return true;
        }
        let Some(view) = self.pass.views.first() else {
            return false;
        };
        let buffer = &self.pass.buffers[0];
        let p = self.point(u, v);
        let Some((sx, sy, _)) = view.project(p) else {
            return false;
        };
        // The four light-buffer samples around the pixel's position: the light saw these
        // triangles there, and the pixel's ray toward the sun is tested against them and
        // the triangles of the cells around them, which holds the occluder wherever one of
        // the samples fell on the occluding slope.
        let (x0, y0) = ((sx - 0.5).floor(), (sy - 0.5).floor());
        let (cols, rows) = (self.mesh.cols - 1, self.mesh.rows - 1);
        for (x, y) in [
            (x0, y0),
            (x0 + 1.0, y0),
            (x0, y0 + 1.0),
            (x0 + 1.0, y0 + 1.0),
        ] {
            if x < 0.0 || y < 0.0 || x >= buffer.width() as f64 || y >= buffer.height() as f64 {
                continue;
            }
            let Some(sample) = buffer.get(x as u32, y as u32) else {
                continue;
            };
            let cell = sample.id as usize / 2;
            let (ci, cj) = (cell % cols, cell / cols);
            for j in cj.saturating_sub(CANDIDATE_RING)..=(cj + CANDIDATE_RING).min(rows - 1) {
                for i in ci.saturating_sub(CANDIDATE_RING)..=(ci + CANDIDATE_RING).min(cols - 1) {
                    for t in [self.triangle(i, j, false), self.triangle(i, j, true)] {
                        if !self.touches(t, u, v) && hits(self.mesh.vertices(t), p, self.sun) {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// The surface point at (u, v) in the mesh's frame, on the plane of its triangle.
    fn point(&self, u: f64, v: f64) -> DVec3 {
        let t = self.triangle_at(u, v);
        let [a, b, c] = self.mesh.vertices(t);
        // Ground position, then the height on the triangle's plane there.
        let x = (u - self.half[0]) * self.cell_size[0];
        let y = (self.half[1] - v) * self.cell_size[1];
        let n = (b - a).cross(c - a);
        let z = if n.z.abs() > 1e-12 {
            a.z - (n.x * (x - a.x) + n.y * (y - a.y)) / n.z
        } else {
            a.z
        };
        DVec3::new(x, y, z)
    }
}

/// Whether the ray from `origin` along `dir` meets the triangle at a positive distance
/// (Moller and Trumbore's test, both faces).
fn hits([a, b, c]: [DVec3; 3], origin: DVec3, dir: DVec3) -> bool {
    let (e1, e2) = (b - a, c - a);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return false;
    }
    let inv = 1.0 / det;
    let s = origin - a;
    let bu = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&bu) {
        return false;
    }
    let q = s.cross(e1);
    let bv = dir.dot(q) * inv;
    if bv < 0.0 || bu + bv > 1.0 {
        return false;
    }
    // Beyond a millimetre, so the pixel's own neighbourhood does not shadow itself.
    e2.dot(q) * inv > GRAZE
}

/// What two sweeps bounding the shadow height of [`Tin`]'s surface decide for certain at
/// every DEM sample (see [`crate::horizon::certain`]): [`Tin::in_shadow`] gives the same answer
/// wherever they are sure, and only the samples left unsure need its ray.
pub fn certain(dem: &Dem, exaggeration: f64, sun: DVec3) -> Vec<Certainty> {
    crate::horizon::certain(&height_grid(dem, exaggeration), sun, GRAZE)
}

/// The DEM's heights as the sweeps read them.
fn height_grid(dem: &Dem, exaggeration: f64) -> HeightGrid<'_> {
    HeightGrid {
        cols: dem.width,
        rows: dem.height,
        cell_size: dem.cell_size,
        heights: &dem.heights,
        scale: exaggeration,
    }
}

/// Cast shadows at every DEM sample by one sweep across the grid away from the sun, O(cells)
/// (see [`crate::horizon`]): a sample is in shadow when its clearance is below zero. The sweep
/// follows the triangle surface only approximately; its agreement with [`Tin`] is measured
/// in the tests.
///
/// Only a block of lines is held at a time ([`crate::horizon::shadowed`]): on a grid of
/// 10^8 samples, whole-grid copies of the heights and clearances took gigabytes of fresh
/// pages and most of the time.
pub fn sweep(dem: &Dem, exaggeration: f64, sun: DVec3) -> Vec<bool> {
    crate::horizon::shadowed(&height_grid(dem, exaggeration), sun, GRAZE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::angles::direction as sun_direction;

    /// A wall one cell thick across the middle of a flat grid, `high` metres tall.
    fn wall(w: usize, h: usize, high: f32) -> Dem {
        let heights = (0..w * h)
            .map(|i| if i % w == w / 2 { high } else { 0.0 })
            .collect();
        Dem::from_heights(w, h, heights, [10.0, 10.0])
    }

    #[test]
    fn a_wall_casts_a_shadow_as_long_as_its_height_over_the_tangent() {
        // A 35 m wall at column 10 and a sun in the east at 45 degrees: the shadow reaches
        // 35 m (3.5 cells) west of the wall's top, so u = 7, 8, 9 are dark and u = 6 is lit.
        let dem = wall(21, 5, 35.0);
        let tin = Tin::new(&dem, 1.0);
        let sun = sun_direction(90.0, 45.0);
        let dark: Vec<bool> = (0..21).map(|u| tin.in_shadow(u as f64, 2.0, sun)).collect();
        assert_eq!(
            &dark[5..12],
            &[false, false, true, true, true, false, false]
        );
        // East of the wall, facing the sun, everything is lit.
        assert!(!dark[11..].iter().any(|d| *d));
        // At 60 degrees it reaches 35 / tan 60 = 20.2 m: from u = 7.98 to the wall.
        let high_sun = sun_direction(90.0, 60.0);
        assert!(tin.in_shadow(8.0, 2.0, high_sun) && !tin.in_shadow(7.95, 2.0, high_sun));
    }

    #[test]
    fn a_slope_steeper_than_the_sun_shades_itself() {
        // A plane rising 1 m per 10 m cell toward the north: 5.7 degrees.
        let heights = (0..100).map(|i| (9 - i / 10) as f32).collect();
        let dem = Dem::from_heights(10, 10, heights, [10.0, 10.0]);
        let tin = Tin::new(&dem, 1.0);
        assert!(tin.in_shadow(4.5, 5.5, sun_direction(0.0, 5.0)));
        assert!(!tin.in_shadow(4.5, 5.5, sun_direction(0.0, 6.0)));
        // Facing away from a southern sun the slope is lit at any altitude.
        assert!(!tin.in_shadow(4.5, 5.5, sun_direction(180.0, 1.0)));
    }

    #[test]
    fn the_surface_passes_through_the_samples_and_splits_cells_on_the_diagonal() {
        let dem = Dem::from_heights(2, 2, vec![0.0, 10.0, 20.0, 40.0], [1.0, 1.0]);
        let tin = Tin::new(&dem, 1.0);
        assert_eq!((tin.height(0.0, 0.0), tin.height(1.0, 1.0)), (0.0, 40.0));
        // On the diagonal: the mean of its ends, not of all four corners.
        assert_eq!(tin.height(0.5, 0.5), 20.0);
        assert_eq!(tin.height(0.75, 0.25), 0.75 * 10.0 + 0.25 * 30.0);
    }
}
