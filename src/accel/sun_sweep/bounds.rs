//! Certain shadows at a grid's samples by two sweeps that bound the shadow height of the
//! triangulated grid from above and below, O(cells): where the bounds leave no doubt the
//! answer is exact, and only the other points need a ray.
//!
//! The surface is [`crate::map::shadows::SampleGrid`]'s: each cell split along the diagonal from
//! sample (i, j) to (i + 1, j + 1). Along a line of the walk, the shadow height `V(x)` is the
//! highest `terrain - climb` over the sun ray from position x (x itself included), and a point
//! is in shadow when that, over the ray beyond the point, exceeds its own height by more than
//! the graze. Between two lines every triangle has its corners on the lines, and `terrain -
//! climb` is linear on each triangle (the climb grows linearly from one line to the next), so
//! over the rays from a stretch of a line it peaks at a triangle corner, on the rays from the
//! stretch's ends, or on the upstream line. That makes both bounds exact recurrences from
//! line to line, kept per point and per segment between two points:
//! - above, a tent over each segment: linear from each point's bound to one kink, placed
//!   where the upstream bound, shifted along the rays, rises furthest above the chord (a
//!   ridge's shadow stays a sharp kink as it travels; a bound flat across the segment would
//!   widen it by a point a line);
//! - below, the chord of the points' bounds less a deficit: how far it rises above `max(height,
//!   upstream bound)` on the segment.
//!
//! A point is lit for certain where the upper bound beyond it stays under its height plus
//! the graze, and in shadow for certain where the lower bound rises over it; the margin
//! between is kept wide enough for the rounding of f64 across a whole grid.

use glam::DVec3;
use rayon::prelude::*;

use super::Certainty;
use super::lines::Walk;
use super::map::{HeightGrid, LineStepper, blockwise};
use super::sweep::UpstreamOf;

/// What a sweep's bounds must clear the graze by, in metres, before they decide: far more
/// than the rounding a bound gathers over tens of thousands of lines, far less than a
/// height's own.
fn margin(z: f64) -> f64 {
    1e-6 + 1e-9 * z.abs()
}

/// For every point of `grid`, whether a sun in `sun` surely lights it, surely leaves it more
/// than `graze` under the triangulated surface, or neither (see the module's docs).
pub fn certain(grid: &HeightGrid, sun: DVec3, graze: f64) -> Vec<Certainty> {
    let Some(walk) = grid.walk(sun) else {
        return vec![Certainty::Lit; grid.cols * grid.rows]; // the sun overhead
    };
    let bounds = Bounds::new(&walk, sun.z / sun.x.hypot(sun.y), graze);
    blockwise(&walk, grid.heights, grid.scale, bounds)
}

/// One line's bounds of the shadow height: per point from above and below; per segment to
/// the next point the upper tent's kink (where, as a share of the segment, and how high; NaN
/// where the bound is the chord) and the lower chord's deficit.
#[derive(Default)]
struct LineBounds {
    heights: Vec<f64>,
    upper: Vec<f64>,
    kink_at: Vec<f64>,
    kink: Vec<f64>,
    lower: Vec<f64>,
    deficit: Vec<f64>,
}

impl LineBounds {
    /// The line nearest the sun: its own heights, exactly.
    fn of_heights(&mut self, z_line: &[f64]) {
        let n = z_line.len();
        self.heights.clear();
        self.heights.extend_from_slice(z_line);
        self.upper.clone_from(&self.heights);
        self.lower.clone_from(&self.heights);
        self.kink_at.clear();
        self.kink_at.resize(n.saturating_sub(1), f64::NAN);
        self.kink.clone_from(&self.kink_at);
        self.deficit.clear();
        self.deficit.resize(n.saturating_sub(1), 0.0);
    }

    /// The upper bound at share y of segment c.
    #[inline]
    fn tent(&self, c: usize, y: f64) -> f64 {
        let (at, kink) = (self.kink_at[c], self.kink[c]);
        let (w0, w1) = (self.upper[c], self.upper[c + 1]);
        if at.is_nan() {
            w0 + (w1 - w0) * y
        } else if y <= at {
            w0 + (kink - w0) * (y / at)
        } else {
            w1 + (kink - w1) * ((1.0 - y) / (1.0 - at))
        }
    }

    /// The lower bound at share y of segment c.
    #[inline]
    fn below(&self, c: usize, y: f64) -> f64 {
        self.lower[c] + (self.lower[c + 1] - self.lower[c]) * y - self.deficit[c]
    }

    /// The bounds of the shadow height at position c + f of the line (f in [0, 1)), the
    /// climb to it subtracted: (upper, lower).
    #[inline]
    fn between(&self, c: usize, f: f64, climb: f64) -> (f64, f64) {
        if f == 0.0 {
            (self.upper[c] - climb, self.lower[c] - climb)
        } else {
            (self.tent(c, f) - climb, self.below(c, f) - climb)
        }
    }
}

/// A line's heights and its points' bounds, as its segments' bounds are made from them.
struct Points<'a> {
    heights: &'a [f64],
    upper: &'a [f64],
    lower: &'a [f64],
}

/// The sweep of both bounds from one line to the next.
struct Bounds {
    upstream_of: UpstreamOf,
    /// The shift along a line per line toward the sun, and whether the sun lies toward
    /// higher lines: as the [`Walk`]'s.
    offset: f64,
    backward: bool,
    /// What the ray climbs from one line to the next.
    drop: f64,
    /// [`Self::band_peak`] at a point, the one crossing a ray from a point can have: at this
    /// share t of the way to the upstream line, on the diagonal from the upstream point at
    /// the same position (weight t) to this line's neighbour `side` points along.
    point_crossing: Option<(f64, isize)>,
    graze: f64,
    upstream: LineBounds,
    current: LineBounds,
}

impl Bounds {
    fn new(walk: &Walk, tan_altitude: f64, graze: f64) -> Bounds {
        let offset = walk.offset;
        let point_crossing = if walk.backward && offset < 0.0 {
            Some((1.0 / (1.0 - offset), -1))
        } else if !walk.backward && offset > 0.0 {
            Some((1.0 / (1.0 + offset), 1))
        } else {
            None
        };
        Bounds {
            point_crossing,
            upstream_of: UpstreamOf::new(walk.offset, walk.lines.shape().1),
            offset: walk.offset,
            backward: walk.backward,
            drop: tan_altitude * walk.step,
            graze,
            upstream: LineBounds::default(),
            current: LineBounds::default(),
        }
    }

    /// The highest `terrain - climb` where the ray from position p of the line with heights
    /// `z` crosses a triangle edge inside the band to the upstream line (heights `z_up`),
    /// its ends excluded; -inf where it crosses none.
    fn band_peak(&self, p: f64, z: &[f64], z_up: &[f64]) -> f64 {
        let (off, drop) = (self.offset, self.drop);
        let last = z.len() as isize - 1;
        let mut peak = f64::NEG_INFINITY;
        // A line across the lines, at a whole position between the ray's ends.
        if off != 0.0 {
            let m = if off > 0.0 {
                p.floor() + 1.0
            } else {
                p.ceil() - 1.0
            };
            let t = (m - p) / off;
            if t > 0.0 && t < 1.0 && (0..=last).contains(&(m as isize)) {
                let m = m as usize;
                peak = peak.max(z[m] + (z_up[m] - z[m]) * t - drop * t);
            }
        }
        // The diagonals run from (q, L) to (q + 1, L + 1) in (position, line) coordinates,
        // whichever the lines are: from this line to the upstream one when the sun lies
        // toward higher lines, from the upstream line to this one otherwise.
        let across = if self.backward { 1.0 - off } else { 1.0 + off };
        if across != 0.0 {
            let (lo, hi) = (
                p.min(p + off).floor() as isize,
                p.max(p + off).floor() as isize,
            );
            for q in (lo - 1).max(0)..=hi.min(last - 1) {
                let qf = q as f64;
                let t = if self.backward {
                    (p - qf) / across
                } else {
                    (qf + 1.0 - p) / across
                };
                if !(t > 0.0 && t < 1.0) {
                    continue;
                }
                let q = q as usize;
                // From (q, lower line) to (q + 1, higher line), at share tau.
                let (from, to, tau) = if self.backward {
                    (z[q], z_up[q + 1], t)
                } else {
                    (z_up[q], z[q + 1], 1.0 - t)
                };
                peak = peak.max(from + (to - from) * tau - drop * t);
            }
        }
        peak
    }
}

impl LineStepper for Bounds {
    type Answer = Certainty;

    fn line(&mut self, first: bool, z: &[f64], out: &mut [Certainty]) {
        let n = z.len();
        if first {
            // Nothing lies beyond the line nearest the sun.
            self.upstream.of_heights(z);
            out.fill(Certainty::Lit);
            return;
        }
        let mut cur = std::mem::take(&mut self.current);
        let up = &self.upstream;
        let UpstreamOf {
            shift,
            fraction: f,
            ref inside,
            ..
        } = self.upstream_of;
        let point = |g: usize| {
            let zg = z[g];
            let crossing = self.point_crossing.map_or(f64::NEG_INFINITY, |(t, side)| {
                let beside = g as isize + side;
                if (0..n as isize).contains(&beside) {
                    up.heights[g] * t + z[beside as usize] * (1.0 - t) - self.drop * t
                } else {
                    f64::NEG_INFINITY
                }
            });
            let (beyond_upper, beyond_lower) = if inside.contains(&g) {
                let (hi, lo) = up.between((g as isize + shift) as usize, f, self.drop);
                (hi.max(crossing), lo.max(crossing))
            } else {
                (crossing, crossing)
            };
            let (lit_below, dark_above) =
                (zg + self.graze - margin(zg), zg + self.graze + margin(zg));
            let certainty = if beyond_upper <= lit_below {
                Certainty::Lit
            } else if beyond_lower > dark_above {
                Certainty::Shadowed
            } else {
                Certainty::Unsure
            };
            (zg.max(beyond_upper), zg.max(beyond_lower), certainty)
        };
        cur.heights.clear();
        cur.heights.extend_from_slice(z);
        cur.upper.resize(n, 0.0);
        cur.lower.resize(n, 0.0);
        // A line's points, and then its segments, depend only on the upstream line: both
        // run on every core, in chunks large enough to outweigh handing them out.
        const CHUNK: usize = 1024;
        out.par_chunks_mut(CHUNK)
            .zip(cur.upper.par_chunks_mut(CHUNK))
            .zip(cur.lower.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(k, ((out, upper), lower))| {
                for (i, ((o, u), l)) in out.iter_mut().zip(upper).zip(lower).enumerate() {
                    (*u, *l, *o) = point(k * CHUNK + i);
                }
            });
        let segments = n.saturating_sub(1);
        cur.kink_at.resize(segments, f64::NAN);
        cur.kink.resize(segments, f64::NAN);
        cur.deficit.resize(segments, 0.0);
        let points = Points {
            heights: &cur.heights,
            upper: &cur.upper,
            lower: &cur.lower,
        };
        cur.kink_at
            .par_chunks_mut(CHUNK)
            .zip(cur.kink.par_chunks_mut(CHUNK))
            .zip(cur.deficit.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(k, ((kink_at, kink), deficit))| {
                let segments = kink_at.iter_mut().zip(kink).zip(deficit).enumerate();
                for (i, ((at, kink), deficit)) in segments {
                    ((*at, *kink), *deficit) = self.segment_bounds(&points, k * CHUNK + i);
                }
            });
        self.current = std::mem::replace(&mut self.upstream, cur);
    }
}

impl Bounds {
    /// The upper tent's kink (share, height) and the lower deficit over segment [g, g + 1] of
    /// the line `cur`, whose points' bounds are set.
    fn segment_bounds(&self, cur: &Points, g: usize) -> ((f64, f64), f64) {
        let (up, drop) = (&self.upstream, self.drop);
        let UpstreamOf {
            shift, fraction: f, ..
        } = self.upstream_of;
        let n = cur.heights.len() as isize;
        let exists = |s: isize| s >= 0 && s + 1 < n;
        // The rays from x in [0, 1] along this segment meet the upstream line at g + shift +
        // f + x: in upstream segment `first` up to x = split, in the next one beyond.
        let first = g as isize + shift;
        let split = 1.0 - f;
        let (near, far) = (exists(first), f > 0.0 && exists(first + 1));
        // Where the upstream upper bound, less the climb, bends between this segment's ends
        // (its ends are the points' own bounds already): (x, height).
        let mut bends = [(f64::NAN, f64::NEG_INFINITY); 3];
        if near {
            let s = first as usize;
            if up.kink_at[s] > f {
                bends[0] = (up.kink_at[s] - f, up.kink[s] - drop);
            }
        }
        if far {
            let s = (first + 1) as usize;
            if up.kink_at[s] < f {
                bends[1] = (split + up.kink_at[s], up.kink[s] - drop);
            }
        }
        if f > 0.0 && (near || far) {
            // The upstream point the rays meet at the split.
            bends[2] = (split, up.upper[(first + 1) as usize] - drop);
        }
        let tent = self.tent_over(cur, g, &bends);
        let (lower, z) = (cur.lower, cur.heights);
        if lower[g] <= z[g] && lower[g + 1] <= z[g + 1] {
            // The chord of the lower bounds is the terrain's own, which V never goes below.
            return (tent, 0.0);
        }
        let chord = |v: &[f64], x: f64| v[g] + (v[g + 1] - v[g]) * x;
        let piece = |from: f64, to: f64, s: Option<(usize, f64)>| {
            // s: the upstream segment and its share at x = 0.
            let upstream = s.map(|(s, y0)| [from, to].map(|x| up.below(s, y0 + x) - drop));
            most_below(
                [chord(lower, from), chord(lower, to)],
                [chord(z, from), chord(z, to)],
                upstream,
            )
        };
        let deficit = if f == 0.0 {
            piece(0.0, 1.0, near.then_some((first as usize, 0.0)))
        } else {
            let a = piece(0.0, split, near.then_some((first as usize, f)));
            let b = piece(split, 1.0, far.then_some(((first + 1) as usize, -split)));
            a.max(b)
        };
        (tent, deficit)
    }

    /// The tent over segment g of `cur` that stays above every bend and above the band's
    /// crossings on the rays from its kink: the kink at the bend furthest above the chord,
    /// raised as far as the others need. No bend above the chord: the chord itself (NaN).
    fn tent_over(&self, cur: &Points, g: usize, bends: &[(f64, f64); 3]) -> (f64, f64) {
        let (w0, w1) = (cur.upper[g], cur.upper[g + 1]);
        let chord = |x: f64| w0 + (w1 - w0) * x;
        let Some(&(at, mut kink)) = bends
            .iter()
            .filter(|(x, v)| *x > 0.0 && *x < 1.0 && *v > chord(*x))
            .max_by(|a, b| (a.1 - chord(a.0)).total_cmp(&(b.1 - chord(b.0))))
        else {
            return (f64::NAN, f64::NAN);
        };
        for &(x, v) in bends {
            // The tent at x is w + (kink - w) * share: raise the kink until that reaches v.
            if x > 0.0 && x < at {
                kink = kink.max(w0 + (v - w0) * (at / x));
            } else if x > at && x < 1.0 {
                kink = kink.max(w1 + (v - w1) * ((1.0 - at) / (1.0 - x)));
            }
        }
        let up = &self.upstream;
        let from_kink = self.band_peak(g as f64 + at, cur.heights, &up.heights);
        (at, kink.max(from_kink))
    }
}

/// The most that a line with end values `chord` rises above `max(z, lower)` between its ends
/// (z and lower linear too, lower absent where nothing is known), or 0: the difference is
/// concave, so it peaks at an end or where z and lower cross.
fn most_below(chord: [f64; 2], z: [f64; 2], lower: Option<[f64; 2]>) -> f64 {
    let floor = |k: usize| lower.map_or(z[k], |l| z[k].max(l[k]));
    let mut most = (chord[0] - floor(0)).max(chord[1] - floor(1));
    if let Some(l) = lower {
        let (a, b) = (z[0] - l[0], z[1] - l[1]);
        if (a < 0.0) != (b < 0.0) {
            let t = a / (a - b);
            most = most.max(chord[0] + (chord[1] - chord[0]) * t - (z[0] + (z[1] - z[0]) * t));
        }
    }
    most.max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::Dem;
    use crate::map::shadows::SampleGrid;
    use crate::scene::angles::direction;
    use proptest::prelude::*;

    /// Random heights with ridges and pits on unequal cells.
    fn field(cols: usize, rows: usize, seed: u32, roughness: f32) -> Vec<f32> {
        let mut state = seed | 1;
        (0..cols * rows)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                let (c, r) = ((i % cols) as f32, (i / cols) as f32);
                (state % 1000) as f32 / 10.0 * roughness + 40.0 * (c * 0.3).sin() * (r * 0.2).cos()
            })
            .collect()
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(96))]

        #[test]
        fn what_the_bounds_decide_a_ray_decides_alike(
            cols in 2usize..60,
            rows in 2usize..60,
            seed: u32,
            roughness in 0.0f32..2.0,
            azimuth in prop::sample::select(vec![0.0, 45.0, 90.0, 180.0, 270.0, 12.5, 101.0, 222.0, 300.0, 359.0]),
            altitude in 0.5f64..70.0,
            scale in prop::sample::select(vec![1.0, 2.5, 0.3]),
            cell in prop::sample::select(vec![[30.0, 30.0], [68.5, 92.6], [1.0, 3.0]]),
        ) {
            let heights = field(cols, rows, seed, roughness);
            let dem = Dem::from_heights(cols, rows, heights.clone(), cell);
            let tin = SampleGrid::new(&dem, scale);
            let sun = direction(azimuth, altitude);
            let grid = HeightGrid { cols, rows, cell_size: cell, heights: &heights, scale };
            let known = certain(&grid, sun, 1e-3);
            for (i, k) in known.iter().enumerate() {
                let (u, v) = ((i % cols) as f64, (i / cols) as f64);
                let dark = tin.in_shadow_cell_by_cell(u, v, sun);
                match k {
                    Certainty::Lit => prop_assert!(!dark, "lit at ({}, {}) is dark", u, v),
                    Certainty::Shadowed => prop_assert!(dark, "dark at ({}, {}) is lit", u, v),
                    Certainty::Unsure => {}
                }
            }
        }
    }

    #[test]
    fn a_wall_s_shadow_is_certain_but_for_its_edge() {
        // A 35 m wall at column 10 of a 10 m grid, the sun in the east at 45 degrees: u = 7, 8
        // and 9 are dark, u = 6 and the rest lit, with no doubt anywhere the wall's shadow
        // does not end exactly on a sample.
        let (cols, rows) = (21, 5);
        let heights: Vec<f32> = (0..cols * rows)
            .map(|i| if i % cols == 10 { 35.0 } else { 0.0 })
            .collect();
        let grid = HeightGrid {
            cols,
            rows,
            cell_size: [10.0, 10.0],
            heights: &heights,
            scale: 1.0,
        };
        let known = certain(&grid, direction(90.0, 45.0), 1e-3);
        let row: Vec<Certainty> = known[2 * cols..3 * cols].to_vec();
        use Certainty::{Lit, Shadowed};
        assert_eq!(
            &row[5..12],
            &[Lit, Lit, Shadowed, Shadowed, Shadowed, Lit, Lit]
        );
        assert!(row.iter().all(|c| *c != Certainty::Unsure), "{row:?}");
    }
}
