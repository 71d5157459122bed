//! A window on a large DEM's map: the terrain around a part of the grid that shades it as
//! the whole map would, and the block highs that bound how far its shadows can come from.

use rayon::prelude::*;

use super::MapSettings;
use crate::dem::Dem;

/// A window on a DEM's map: samples `cols` x `rows` (inclusive) of the whole grid, every
/// `step`-th, shaded at that scale: the detail of a map too large to shade whole at once.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MapWindow {
    pub cols: [usize; 2],
    pub rows: [usize; 2],
    pub step: usize,
}

/// Window samples added around a window on every side, so that its gradients see their
/// neighbours.
const WINDOW_BORDER: usize = 2;

impl MapWindow {
    /// The whole grid's sample coordinates of the window's first and last samples, [x0, y0,
    /// x1, y1] (its ranges' far ends lowered to the step).
    pub fn placed(&self) -> [f64; 4] {
        let step = self.step.max(1);
        let last = |[from, to]: [usize; 2]| from + (to.max(from) - from) / step * step;
        [
            self.cols[0] as f64,
            self.rows[0] as f64,
            last(self.cols) as f64,
            last(self.rows) as f64,
        ]
    }

    /// Where the window's own pixels lie in the map of its terrain, whose first and last
    /// samples are `around` ([`Self::terrain`]): the first pixel and the size, (x, y) each.
    pub fn pixels_within(&self, around: [f64; 4]) -> ([u32; 2], [u32; 2]) {
        let (inside, step) = (self.placed(), self.step.max(1) as f64);
        let first = [0, 1].map(|a| ((inside[a] - around[a]) / step) as u32);
        let size = [0, 1].map(|a| ((inside[a + 2] - inside[a]) / step) as u32 + 1);
        (first, size)
    }

    /// The terrain the window's map is shaded from: its samples, two more on every side, and
    /// toward the sun as far as a shadow cast into the window can come from, so that the
    /// window's shading and shadows are those of the whole map at its scale. Returned with the
    /// whole grid's sample coordinates of its first and last samples, [x0, y0, x1, y1].
    ///
    /// A shadow falls on a window sample from at most (the highest height that can cast it
    /// less the window's lowest) over the sun's tangent away. The highest is first the DEM's,
    /// then, given `highs`, the highest in the terrain that far out, which can only bring it
    /// nearer: the cubic ringing of one peak, say, no longer widens every window.
    pub fn terrain(
        &self,
        dem: &Dem,
        settings: &MapSettings,
        highs: Option<&Highs>,
    ) -> (Dem, [f64; 4]) {
        let step = self.step.max(1);
        let (lo, hi) = dem.height_range();
        let exaggeration = settings.exaggeration;
        // Negative exaggeration turns the terrain over: the DEM's whole relief, then.
        let lowest = if exaggeration >= 0.0 {
            self.lowest(dem)
        } else {
            lo
        };
        let mut highest = hi;
        let mut around = self.around(dem, settings, (highest - lowest) as f64);
        if let Some(highs) = highs.filter(|_| exaggeration >= 0.0) {
            for _ in 0..3 {
                let nearer = highs.highest(around).min(highest);
                if nearer >= highest {
                    break;
                }
                highest = nearer;
                around = self.around(dem, settings, (highest - lowest) as f64);
            }
        }
        let [[c0, c1], [r0, r1]] = around;
        let terrain = dem.window([c0, c1], [r0, r1], step);
        let last = |first: usize, count: usize| (first + (count - 1) * step) as f64;
        let placed = [
            c0 as f64,
            r0 as f64,
            last(c0, terrain.width),
            last(r0, terrain.height),
        ];
        (terrain, placed)
    }

    /// The lowest height among the window's own samples.
    fn lowest(&self, dem: &Dem) -> f32 {
        let step = self.step.max(1);
        let last = [dem.width - 1, dem.height - 1];
        let rows = self.rows[0].min(last[1])..=self.rows[1].min(last[1]);
        let cols = self.cols[0].min(last[0])..=self.cols[1].min(last[0]);
        rows.step_by(step)
            .flat_map(|r| cols.clone().step_by(step).map(move |c| dem.at(c, r)))
            .fold(f32::INFINITY, f32::min)
    }

    /// The window's columns and rows (inclusive) with two samples more on every side and,
    /// toward the sun, those a shadow from terrain `relief` metres above the window's lowest
    /// sample could fall across.
    fn around(&self, dem: &Dem, settings: &MapSettings, relief: f64) -> [[usize; 2]; 2] {
        let step = self.step.max(1);
        let tan = settings.altitude.to_radians().tan();
        let reach = if tan > 0.0 {
            relief.max(0.0) * settings.exaggeration.abs() / tan
        } else {
            f64::INFINITY
        };
        // Samples of reach along each axis, toward the sun (east: +columns, north: -rows).
        let az = settings.azimuth.to_radians();
        let along = |share: f64, cell: f64, cap: usize| -> usize {
            let n = (reach * share.abs() / cell).ceil();
            if n.is_finite() {
                (n as usize).min(cap)
            } else {
                cap
            }
        };
        let (w, h) = (dem.width, dem.height);
        let [mut west, mut east, mut north, mut south] = [WINDOW_BORDER * step; 4];
        if settings.multidirectional {
            // Four suns from the south-west round to the north: every side, conservatively.
            let x = along(1.0, dem.cell_size[0], w);
            let y = along(1.0, dem.cell_size[1], h);
            (west, east, north, south) = (west + x, east + x, north + y, south + y);
        } else {
            let x = along(az.sin(), dem.cell_size[0], w);
            let y = along(az.cos(), dem.cell_size[1], h);
            if az.sin() > 0.0 {
                east += x
            } else {
                west += x
            }
            if az.cos() > 0.0 {
                north += y
            } else {
                south += y
            }
        }
        // Whole steps, so that the window's own samples stay on the step.
        let out = |n: usize, from: usize| {
            n.div_ceil(step)
                .saturating_mul(step)
                .min(from / step * step)
        };
        [
            [
                self.cols[0] - out(west, self.cols[0]),
                self.cols[1].saturating_add(east).min(w - 1),
            ],
            [
                self.rows[0] - out(north, self.rows[0]),
                self.rows[1].saturating_add(south).min(h - 1),
            ],
        ]
    }
}

/// The highest height in each block of [`Highs::BLOCK`] x [`Highs::BLOCK`] samples of a DEM,
/// made in one pass over the grid and 1/4096 of its size: what bounds how far a window's
/// shadows can come from.
pub struct Highs {
    cols: usize,
    highest: Vec<f32>,
}

impl Highs {
    pub const BLOCK: usize = 64;

    pub fn of(dem: &Dem) -> Highs {
        let b = Highs::BLOCK;
        let cols = dem.width.div_ceil(b);
        let highest = dem
            .heights
            .par_chunks(b * dem.width)
            .flat_map_iter(|band| {
                let mut high = vec![f32::NEG_INFINITY; cols];
                for row in band.chunks_exact(dem.width) {
                    for (block, heights) in high.iter_mut().zip(row.chunks(b)) {
                        *block = heights.iter().fold(*block, |m, h| m.max(*h));
                    }
                }
                high
            })
            .collect();
        Highs { cols, highest }
    }

    /// The highest height among samples `[cols, rows]` (inclusive ranges), or above it.
    fn highest(&self, [cols, rows]: [[usize; 2]; 2]) -> f32 {
        let b = Highs::BLOCK;
        (rows[0] / b..=rows[1] / b)
            .flat_map(|r| (cols[0] / b..=cols[1] / b).map(move |c| r * self.cols + c))
            .filter_map(|i| self.highest.get(i))
            .fold(f32::NEG_INFINITY, |m, h| m.max(*h))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::map::{MapShadows, render_map};
    use crate::support::cancel::Cancel;

    #[test]
    fn a_far_peak_does_not_widen_a_window_the_block_highs_keep_it_from() {
        // Low hills, and a 3000 m peak east of the window under a sun in the west 20 degrees
        // up: the DEM's relief would take in every column west of the window, the block
        // highs only the few a hill's shadow can cross. Both shade the window alike.
        let (w, h) = (400, 300);
        let heights = (0..w * h)
            .map(|i| {
                let (c, r) = ((i % w) as f32, (i / w) as f32);
                if (c - 380.0).hypot(r - 150.0) < 3.0 {
                    3000.0
                } else {
                    200.0 + 100.0 * (c / 3.0).sin() * (r / 7.0).cos()
                }
            })
            .collect();
        let dem = Dem::from_heights(w, h, heights, [30.0, 30.0]);
        let settings = MapSettings {
            azimuth: 270.0,
            altitude: 20.0,
            shadows: MapShadows::Exact,
            ..MapSettings::default()
        };
        let window = MapWindow {
            cols: [200, 260],
            rows: [120, 180],
            step: 1,
        };
        let never = Cancel::never();
        let whole = render_map(&dem, &settings, &never).unwrap();
        let (wide, wide_at) = window.terrain(&dem, &settings, None);
        let (near, near_at) = window.terrain(&dem, &settings, Some(&Highs::of(&dem)));
        assert_eq!(
            wide_at[0], 0.0,
            "the peak's relief reaches past the grid's west edge"
        );
        // 200 m of hills over tan 20 degrees: 550 m, 19 cells, and the two of the border.
        assert!(
            near_at[0] >= 200.0 - 21.0 && near.width < wide.width / 2,
            "{near_at:?}"
        );
        for (terrain, at) in [(&wide, wide_at), (&near, near_at)] {
            let map = render_map(terrain, &settings, &never).unwrap();
            for r in window.rows[0]..=window.rows[1] {
                for c in window.cols[0]..=window.cols[1] {
                    let i = (r - at[1] as usize) * terrain.width + (c - at[0] as usize);
                    assert_eq!(map.in_shadow[i], whole.in_shadow[r * w + c], "({c}, {r})");
                    assert_eq!(map.shade[i], whole.shade[r * w + c], "({c}, {r})");
                }
            }
        }
        let shadowed = (window.rows[0]..=window.rows[1])
            .flat_map(|r| (window.cols[0]..=window.cols[1]).map(move |c| r * w + c))
            .filter(|i| whole.in_shadow[*i])
            .count();
        assert!(shadowed > 100, "{shadowed} samples of the window in shadow");
    }
}
