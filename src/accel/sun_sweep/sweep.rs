//! The sweep's recurrence along a walk's lines: each point's clearance (and reach) from the
//! line swept before it, and the marks of the cells between two lines; the map's sweeps over
//! a height grid and the 3-D view's over the mesh both run it.

#[cfg(test)]
use glam::DVec3;

use super::lines::Walk;

/// One sweep's answer at a point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Cleared {
    pub(super) clearance: f32,
    /// The point's reach (see [`sweep`]); infinite unless asked for.
    pub(super) reach: f32,
}

impl Cleared {
    /// Nothing lies between the point and the sun.
    pub(super) const OPEN: Cleared = Cleared {
        clearance: f32::INFINITY,
        reach: f32::INFINITY,
    };
}

/// One sweep's answers, in the lines' order: each point's pair kept together, so that a
/// lookup touches one cache line where two arrays would touch two.
pub(super) struct Swept {
    pub(super) points: Vec<Cleared>,
    /// Per cell, in the lines' order (cell k between lines o and o + 1 is o * (n - 1) + k):
    /// [`CLEAR`] where all four corners clear the shadow by more than the marks' tolerance,
    /// [`DARK`] where all four lie deeper under it. Empty where not asked for.
    pub(super) cells: Vec<u8>,
}

/// A cell's marks: see [`Swept::cells`].
pub(super) const CLEAR: u8 = 1;
pub(super) const DARK: u8 = 2;

impl Swept {
    /// Nothing in the way anywhere: every point and every cell clear.
    pub(super) fn open(len: usize, cells: usize) -> Swept {
        Swept {
            points: vec![Cleared::OPEN; len],
            cells: vec![CLEAR; cells],
        }
    }
}

/// Which cells a sweep marks as it goes, while their corners are in the cache, and the
/// tolerance it marks them at.
#[derive(Clone, Copy)]
pub(super) struct Marks {
    pub(super) tolerance: f64,
    pub(super) clear: bool,
    pub(super) dark: bool,
}

impl Marks {
    #[cfg(test)]
    pub(super) const NONE: Marks = Marks {
        tolerance: 0.0,
        clear: false,
        dark: false,
    };
}

/// The clearance of every point of a `cols` x `rows` grid (row 0 north, `cell_size` metres
/// east and south between points) under a sun in `sun` (unit, x east, y north, z up).
/// Points with nothing between them and the sun get `f32::INFINITY`.
#[cfg(test)]
pub(super) fn clearance(
    cols: usize,
    rows: usize,
    cell_size: [f64; 2],
    height: impl Fn(usize) -> f64 + Sync,
    sun: DVec3,
) -> Vec<f32> {
    let Some(walk) = Walk::away_from(cols, rows, cell_size, sun) else {
        return vec![f32::INFINITY; cols * rows];
    };
    let heights = walk.lines.reorder(cols * rows, height, false);
    let swept = sweep(
        &walk,
        &heights,
        sun.z / sun.x.hypot(sun.y),
        false,
        Marks::NONE,
        None,
    );
    walk.lines
        .reorder(cols * rows, |i| swept.points[i].clearance, true)
}

/// The clearances along rays of slope `tan_altitude` (rise over ground), and when
/// `with_reach` each point's reach: the ground distance in metres to the terrain that sets
/// its shadow height (interpolated along the grid line as the shadow height is), infinite
/// where nothing does. `heights` are in the walk's line order, and so are the answers,
/// written into `old`'s buffers when given.
pub(super) fn sweep<H: Copy + Into<f64>>(
    walk: &Walk,
    heights: &[H],
    tan_altitude: f64,
    with_reach: bool,
    marks: Marks,
    old: Option<Swept>,
) -> Swept {
    let (line_count, n) = walk.lines.shape();
    let (mut points, mut cell_marks) = old.map_or_else(Default::default, |o| (o.points, o.cells));
    // Every point is written below; only a buffer of another size is filled first.
    if points.len() != heights.len() {
        points.clear();
        points.resize(heights.len(), Cleared::OPEN);
    }
    let cells = line_count.saturating_sub(1) * n.saturating_sub(1);
    cell_marks.clear();
    cell_marks.resize(if marks.clear || marks.dark { cells } else { 0 }, 0);
    let mut stepper = LineSweep::new(walk, tan_altitude, with_reach);
    for k in 0..line_count {
        let line = if walk.backward { line_count - 1 - k } else { k };
        let span = line * n..(line + 1) * n;
        stepper.line(k == 0, &heights[span.clone()], &mut points[span]);
        if k > 0 && n > 1 && (marks.clear || marks.dark) {
            let o = if walk.backward { line } else { line - 1 };
            let (a, b) = (
                &points[o * n..(o + 1) * n],
                &points[(o + 1) * n..(o + 2) * n],
            );
            let span = o * (n - 1)..(o + 1) * (n - 1);
            let corners = a.windows(2).zip(b.windows(2));
            let tolerance = marks.tolerance;
            for (mark, (a, b)) in cell_marks[span].iter_mut().zip(corners) {
                let c = [a[0], a[1], b[0], b[1]].map(|p| p.clearance);
                let lowest = c[0].min(c[1]).min(c[2]).min(c[3]) as f64;
                let highest = c[0].max(c[1]).max(c[2]).max(c[3]) as f64;
                *mark = (u8::from(marks.clear && lowest > tolerance) * CLEAR)
                    | (u8::from(marks.dark && highest < -tolerance) * DARK);
            }
        }
    }
    Swept {
        points,
        cells: cell_marks,
    }
}

/// The sweep from one line to the next: the shadow heights (and reaches) of the line swept
/// last, which are all the next line needs.
pub(super) struct LineSweep {
    /// How much the ray climbs over one line's step, and the ground that step covers.
    drop: f64,
    step: f64,
    upstream_of: UpstreamOf,
    with_reach: bool,
    upstream: Vec<f64>,
    current: Vec<f64>,
    upstream_reach: Vec<f64>,
    current_reach: Vec<f64>,
}

impl LineSweep {
    pub(super) fn new(walk: &Walk, tan_altitude: f64, with_reach: bool) -> LineSweep {
        let (_, n) = walk.lines.shape();
        LineSweep {
            drop: tan_altitude * walk.step,
            step: walk.step,
            upstream_of: UpstreamOf::new(walk.offset, n),
            with_reach,
            upstream: vec![0.0; n],
            current: vec![0.0; n],
            upstream_reach: vec![0.0; if with_reach { n } else { 0 }],
            current_reach: vec![0.0; if with_reach { n } else { 0 }],
        }
    }

    /// Sweeps the next line, whose heights are `z_line` (`first`: the first line visited, the
    /// nearest the sun), writing its points' answers into `out`.
    #[inline]
    pub(super) fn line<H: Copy + Into<f64>>(
        &mut self,
        first: bool,
        z_line: &[H],
        out: &mut [Cleared],
    ) {
        let n = z_line.len();
        let (drop, step) = (self.drop, self.step);
        let (upstream, current) = (&self.upstream, &mut self.current);
        let (upstream_reach, current_reach) = (&self.upstream_reach, &mut self.current_reach);
        // Points whose ray leaves the grid before the upstream line (all of the first line)
        // have nothing beyond them toward the sun: each is its own shadow height.
        let inside = if first {
            0..0
        } else {
            self.upstream_of.inside.clone()
        };
        for minor in (0..inside.start).chain(inside.end..n) {
            current[minor] = z_line[minor].into();
            out[minor] = Cleared::OPEN;
        }
        if self.with_reach {
            current_reach[..inside.start].fill(0.0);
            current_reach[inside.end..].fill(0.0);
        }
        if !inside.is_empty() {
            // The ray crosses the upstream line between its points `minor + shift` and the
            // next (weight f): the same two neighbours for every point, so the loops run over
            // slices and vectorise.
            let f = self.upstream_of.fraction;
            let first = (inside.start as isize + self.upstream_of.shift) as usize;
            let interpolate = |a: f64, b: f64| a + (b - a) * f;
            let (near, far) = (first, first + self.upstream_of.next);
            let z_inside = &z_line[inside.clone()];
            let out = &mut out[inside.clone()];
            let lines = z_inside
                .iter()
                .zip(upstream[near..].iter().zip(&upstream[far..]))
                .zip(out.iter_mut().zip(&mut current[inside.clone()]));
            if self.with_reach {
                let reaches = upstream_reach[near..]
                    .iter()
                    .zip(&upstream_reach[far..])
                    .zip(&mut current_reach[inside.clone()]);
                for (((z, (a, b)), (out, shadow)), ((ra, rb), next)) in lines.zip(reaches) {
                    let z: f64 = (*z).into();
                    let above = interpolate(*a, *b) - drop;
                    let distance = interpolate(*ra, *rb) + step;
                    *out = Cleared {
                        clearance: (z - above) as f32,
                        reach: distance as f32,
                    };
                    *shadow = z.max(above);
                    *next = if z >= above { 0.0 } else { distance };
                }
            } else {
                for ((z, (a, b)), (out, shadow)) in lines {
                    let z: f64 = (*z).into();
                    let above = interpolate(*a, *b) - drop;
                    *out = Cleared {
                        clearance: (z - above) as f32,
                        reach: f32::INFINITY,
                    };
                    *shadow = z.max(above);
                }
            }
        }
        std::mem::swap(&mut self.upstream, &mut self.current);
        std::mem::swap(&mut self.upstream_reach, &mut self.current_reach);
    }
}

/// Where a sun ray through a point of a line crosses the line one step toward the sun:
/// `offset` points along it (at most one either way), so between its points `minor + shift`
/// and `minor + shift + next`, weighted by `fraction`, the same for every point.
pub(super) struct UpstreamOf {
    pub(super) shift: isize,
    pub(super) fraction: f64,
    /// 1, or 0 where the crossing falls on a point (no neighbour needed).
    pub(super) next: usize,
    /// The points whose crossing lies on the upstream line.
    pub(super) inside: std::ops::Range<usize>,
}

impl UpstreamOf {
    pub(super) fn new(offset: f64, n: usize) -> UpstreamOf {
        let shift = offset.floor();
        let fraction = offset - shift;
        let shift = shift as isize;
        let next = usize::from(fraction > 0.0);
        // minor + shift >= 0 and minor + shift + next <= n - 1.
        let start = (-shift).max(0) as usize;
        let end = (n as isize - shift - next as isize).clamp(0, n as isize) as usize;
        UpstreamOf {
            shift,
            fraction,
            next,
            inside: start.min(end)..end,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::sun_sweep::lines::Lines;
    use proptest::prelude::*;

    #[test]
    fn a_wall_casts_its_shadow_and_the_clearance_grows_with_the_climb() {
        // A 100 m wall along column 2 of a 10 m grid, the sun due west 45 degrees up.
        let (cols, rows) = (20, 3);
        let height = |i: usize| if i % cols == 2 { 100.0 } else { 0.0 };
        let sun = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let c = clearance(cols, rows, [10.0, 10.0], height, sun);
        let at = |col: usize| c[cols + col];
        assert_eq!(at(0), f32::INFINITY); // nothing west of the first column
        for col in 3..=11 {
            let expected = -100.0 + 10.0 * (col - 2) as f32;
            assert!((at(col) - expected).abs() < 1e-3, "{col}: {}", at(col));
        }
        // Beyond the shadow (100 m at 45 degrees) the ray climbs freely above the ground.
        assert!(at(13) > 0.0);
    }

    /// The sweep's own order and answers for a grid under `sun`, with the reaches.
    fn swept(
        cols: usize,
        rows: usize,
        height: impl Fn(usize) -> f64 + Sync,
        sun: DVec3,
    ) -> (Lines, Swept) {
        let walk = Walk::away_from(cols, rows, [10.0, 10.0], sun).unwrap();
        let heights = walk.lines.reorder(cols * rows, height, false);
        (
            walk.lines,
            sweep(
                &walk,
                &heights,
                sun.z / sun.x.hypot(sun.y),
                true,
                Marks::NONE,
                None,
            ),
        )
    }

    #[test]
    fn the_reach_is_the_distance_to_the_wall() {
        // The same wall: east of it the horizon is the wall's top, 10 m a column away.
        let (cols, rows) = (20, 3);
        let height = |i: usize| if i % cols == 2 { 100.0 } else { 0.0 };
        let sun = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let (lines, swept) = swept(cols, rows, height, sun);
        let grid_order = lines.reorder(cols * rows, |i| swept.points[i].clearance, true);
        assert_eq!(grid_order, clearance(cols, rows, [10.0, 10.0], height, sun));
        for col in 3..=11 {
            let d = 10.0 * (col - 2) as f32;
            let reach = swept.points[lines.index(col, 1)].reach;
            assert!((reach - d).abs() < 1e-3, "{col}: {reach}");
        }
    }

    #[test]
    fn a_wall_across_the_rows_shadows_the_rows_away_from_the_sun() {
        // A 30 m wall along row 1, the sun due north 45 degrees up: rows 2 to 4 lie in shadow.
        let (cols, rows) = (4, 8);
        let height = |i: usize| if i / cols == 1 { 30.0 } else { 0.0 };
        let sun = DVec3::new(0.0, 1.0, 1.0).normalize();
        let c = clearance(cols, rows, [10.0, 10.0], height, sun);
        for row in 2..=4 {
            let expected = -30.0 + 10.0 * (row - 1) as f32;
            assert!(
                (c[row * cols + 2] - expected).abs() < 1e-3,
                "{row}: {}",
                c[row * cols + 2]
            );
        }
        assert!(c[5 * cols + 2] > 0.0);
    }

    #[test]
    fn an_overhead_sun_clears_everything() {
        let c = clearance(4, 4, [1.0, 1.0], |i| i as f64, DVec3::Z);
        assert!(c.iter().all(|c| *c == f32::INFINITY));
    }

    /// The sweep's recurrence point by point, each crossing placed from the point's own
    /// position: the definition the sliced loops are checked against.
    fn sweep_point_by_point(walk: &Walk, heights: &[f64], tan_altitude: f64) -> Swept {
        let (line_count, n) = walk.lines.shape();
        let mut points = vec![Cleared::OPEN; heights.len()];
        let mut shadow = vec![0.0f64; heights.len()];
        let mut distance = vec![0.0f64; heights.len()];
        for k in 0..line_count {
            let line = if walk.backward { line_count - 1 - k } else { k };
            let upstream = if walk.backward {
                line + 1
            } else {
                line.wrapping_sub(1)
            };
            for minor in 0..n {
                let here = line * n + minor;
                let (z, m) = (heights[here], minor as f64 + walk.offset);
                shadow[here] = z;
                distance[here] = 0.0;
                if k == 0 || !(m >= 0.0 && m <= (n - 1) as f64) {
                    continue;
                }
                let (m0, f) = (m.floor() as usize, m - m.floor());
                let m1 = (m0 + 1).min(n - 1);
                let at = |v: &[f64]| {
                    v[upstream * n + m0] + (v[upstream * n + m1] - v[upstream * n + m0]) * f
                };
                let above = at(&shadow) - tan_altitude * walk.step;
                let d = at(&distance) + walk.step;
                points[here] = Cleared {
                    clearance: (z - above) as f32,
                    reach: d as f32,
                };
                shadow[here] = z.max(above);
                distance[here] = if z >= above { 0.0 } else { d };
            }
        }
        Swept {
            points,
            cells: Vec::new(),
        }
    }

    proptest::proptest! {
        #[test]
        fn the_sweep_follows_its_recurrence_point_by_point(
            (cols, rows, heights) in (2usize..12, 2usize..12).prop_flat_map(|(c, r)| {
                (Just(c), Just(r), prop::collection::vec(0.0f64..50.0, c * r))
            }),
            azimuth in 0.0f64..360.0,
            altitude in 1.0f64..80.0,
            cell in (0.5f64..3.0, 0.5f64..3.0),
        ) {
            let (sin_alt, cos_alt) = altitude.to_radians().sin_cos();
            let (sin_az, cos_az) = azimuth.to_radians().sin_cos();
            let sun = DVec3::new(sin_az * cos_alt, cos_az * cos_alt, sin_alt);
            let walk = Walk::away_from(cols, rows, [cell.0, cell.1], sun).unwrap();
            let ordered = walk.lines.reorder(cols * rows, |i| heights[i], false);
            let slope = sin_alt / cos_alt;
            let marks = Marks { tolerance: 2.0, clear: true, dark: true };
            let fast = sweep(&walk, &ordered, slope, true, marks, None);
            let exact = sweep_point_by_point(&walk, &ordered, slope);
            let close = |a: f32, b: f32| a == b || (a - b).abs() <= 1e-4 * (1.0 + a.abs());
            for (k, (a, b)) in fast.points.iter().zip(&exact.points).enumerate() {
                prop_assert!(close(a.clearance, b.clearance) && close(a.reach, b.reach),
                    "point {k}: {a:?} against {b:?}");
            }
            // A cell's marks say what its four corners say, found here by grid position.
            let (lines, n) = walk.lines.shape();
            for o in 0..lines - 1 {
                for k in 0..n - 1 {
                    let corners = [(o, k), (o, k + 1), (o + 1, k), (o + 1, k + 1)]
                        .map(|(line, at)| fast.points[line * n + at].clearance as f64);
                    let cell = o * (n - 1) + k;
                    prop_assert_eq!(fast.cells[cell] & CLEAR != 0, corners.iter().all(|c| *c > 2.0));
                    prop_assert_eq!(fast.cells[cell] & DARK != 0, corners.iter().all(|c| *c < -2.0));
                }
            }
        }
    }
}
