//! Shadow rays: whether the surface stands between a point of it and the sun (or a point
//! light), by a walk through the maximum mipmap that tests a ray's line crossings only in the
//! blocks it cannot skip; the walk cell by cell is the definition it is checked against.

use glam::DVec3;

use super::grid::{SampleGrid, beyond, corner_lines};
use crate::accel::max_mipmap::{Block, Track};

/// A ray grazing the terrain within this many metres counts as passing (heights are stored in
/// f32, whose rounding at a few thousand metres is far smaller).
pub(crate) const GRAZE: f64 = 1e-3;

/// The sun's ray across the grid: per metre of ground, the change of (u, v) and of height.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SunTrack {
    pub(crate) du: f64,
    pub(crate) dv: f64,
    pub(crate) rise: f64,
}

impl SunTrack {
    pub(crate) fn new(sun: DVec3, cell_size: [f64; 2]) -> SunTrack {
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

impl SampleGrid<'_> {
    /// Whether the ray from the surface point at (u, v) toward a sun in direction `sun` meets
    /// the surface again, by a walk through the maximum mipmap: O(log cells) where the
    /// terrain stays below the ray.
    pub fn in_shadow(&self, u: f64, v: f64, sun: DVec3) -> bool {
        self.blocked_toward(u, v, sun, f64::INFINITY)
    }

    /// Whether the surface stands between the surface point at (u, v) and a light `distance`
    /// metres away in direction `dir` (a unit vector): [`Self::in_shadow`] for a point light.
    pub fn blocked_toward(&self, u: f64, v: f64, dir: DVec3, distance: f64) -> bool {
        let mut track = self.track(u, v, &SunTrack::new(dir, self.cell_size));
        // The track's parameter is metres of ground.
        track.reach = track.reach.min(distance * dir.x.hypot(dir.y));
        self.pyramid.walk(
            &track,
            GRAZE,
            false,
            |cols, rows, step| self.prefetch_corners(corner_lines(cols, rows, step)),
            |block| self.blocked_in(&track, block),
        )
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
            reach: beyond(u0, t.du, umax)
                .min(beyond(v0, t.dv, vmax))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::sample_grid::grid::tests::wall;
    use crate::dem::Dem;
    use crate::scene::angles::direction as sun_direction;

    #[test]
    fn a_wall_casts_a_shadow_as_long_as_its_height_over_the_tangent() {
        // A 35 m wall at column 10 and a sun in the east at 45 degrees: the shadow reaches
        // 35 m (3.5 cells) west of the wall's top, so u = 7, 8, 9 are dark and u = 6 is lit.
        let dem = wall(21, 5, 35.0);
        let tin = SampleGrid::new(&dem, 1.0);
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
        let tin = SampleGrid::new(&dem, 1.0);
        assert!(tin.in_shadow(4.5, 5.5, sun_direction(0.0, 5.0)));
        assert!(!tin.in_shadow(4.5, 5.5, sun_direction(0.0, 6.0)));
        // Facing away from a southern sun the slope is lit at any altitude.
        assert!(!tin.in_shadow(4.5, 5.5, sun_direction(180.0, 1.0)));
    }
}
