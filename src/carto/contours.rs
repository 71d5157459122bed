//! Contour lines of a DEM at an interval, by marching squares over its grid of samples.
//!
//! Each cell of four samples is cut where a level passes between its corners, the crossing
//! placed on the cell's edge by linear interpolation between the edge's two samples, as
//! `gdal_contour` places it. A sample at exactly a level counts as above it, so a line never
//! runs through a corner twice. A cell with a void corner is skipped: lines stop at the edge
//! of the data rather than cross heights the file never had (voids are filled for rendering,
//! [`crate::dem`], but a contour through a filled void would be made up). The saddle cells
//! (two diagonal corners above, two below) are split as the mean of the four corners says.
//!
//! Every segment runs with higher ground on its right (walking each cell's boundary
//! counter-clockwise, from where it enters the higher ground to where it leaves it), so the
//! crossings join into lines by the edges they lie on alone, each with one segment arriving
//! and one leaving, and every line keeps that direction: a closed line round a summit runs
//! clockwise. The `contour` crate was not used: it closes each ring along the grid's border
//! and knows no voids.
//!
//! Lines lie at whole multiples of the interval; every `index_every`-th multiple is an index
//! line (drawn thicker on maps). Coordinates are the DEM's CRS at the samples' centres (the
//! geotransform applied to (col + 0.5, row + 0.5)); a DEM without georeferencing gets metres
//! east and north of its north-west sample.

use std::collections::{HashMap, HashSet};

use crate::dem::{Crs, Dem};

/// The most levels one set of contours may have, checked before any is made: at a metre's
/// interval this spans every height on Earth with room to spare.
pub const MAX_LEVELS: u64 = 20_000;

/// What contours to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct ContourSettings {
    /// Metres between neighbouring levels; levels lie at its whole multiples. Default: 50.
    pub interval: f64,
    /// Every how many levels an index line comes (those at multiples of this many
    /// intervals). Default: 5.
    pub index_every: u32,
}

impl Default for ContourSettings {
    fn default() -> Self {
        ContourSettings {
            interval: 50.0,
            index_every: 5,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContourError {
    #[error("contours of {dem}: the interval must be a positive number of metres, got {interval}")]
    BadInterval { dem: String, interval: f64 },
    #[error("contours of {dem}: index lines must come every 1 or more levels, got 0")]
    BadIndexEvery { dem: String },
    #[error(
        "contours of {dem}: an interval of {interval} m over heights {low} to {high} m gives \
         {count} levels, more than the limit of {limit}"
    )]
    TooManyLevels {
        dem: String,
        interval: f64,
        low: f32,
        high: f32,
        count: f64,
        limit: u64,
    },
}

/// The lines of one level.
#[derive(Clone, Debug, PartialEq)]
pub struct Contour {
    /// Metres above the DEM's datum.
    pub height: f64,
    /// An index line: its height is a multiple of `index_every` intervals.
    pub index: bool,
    /// Each line's points in the DEM's CRS, higher ground on the right; a closed line ends
    /// where it starts.
    pub lines: Vec<Vec<[f64; 2]>>,
}

/// Every level's lines, lowest level first; levels no line crosses are left out.
#[derive(Clone, Debug, PartialEq)]
pub struct Contours {
    pub levels: Vec<Contour>,
    /// The coordinates' CRS (`None`: metres east and north of the north-west sample).
    pub crs: Option<Crs>,
}

impl Contours {
    /// Lines in all levels.
    pub fn line_count(&self) -> usize {
        self.levels.iter().map(|c| c.lines.len()).sum()
    }
}

/// An edge between two neighbouring samples: `2 * (row * width + col)` for the edge east of
/// sample (col, row), one more for the edge south of it.
type Edge = u64;

/// The contours of `dem` at `settings`' interval.
pub fn contours(dem: &Dem, settings: &ContourSettings) -> Result<Contours, ContourError> {
    let levels = levels(dem, settings)?;
    let grid = Grid { dem };
    let mut segments: Vec<Vec<(Edge, Edge)>> = vec![Vec::new(); levels.len()];
    for row in 0..dem.height.saturating_sub(1) {
        for col in 0..dem.width.saturating_sub(1) {
            grid.cut_cell(col, row, &levels, &mut segments);
        }
    }
    let mut found = Vec::new();
    for (level, segments) in levels.iter().zip(&segments) {
        let lines: Vec<_> = join(segments)
            .into_iter()
            .filter_map(|edges| grid.line(&edges, level.height))
            .collect();
        // A level that only touches samples leaves lines of one point, which are dropped.
        if lines.is_empty() {
            continue;
        }
        found.push(Contour {
            height: level.height,
            index: level.index,
            lines,
        });
    }
    Ok(Contours {
        levels: found,
        crs: dem.georef.as_ref().map(|g| g.crs.clone()),
    })
}

/// One level to cut at.
struct Level {
    height: f64,
    index: bool,
}

/// The levels within the DEM's valid heights, refused before any is made if the interval is
/// not a positive number or gives more than [`MAX_LEVELS`].
fn levels(dem: &Dem, settings: &ContourSettings) -> Result<Vec<Level>, ContourError> {
    let interval = settings.interval;
    if !(interval.is_finite() && interval > 0.0) {
        return Err(ContourError::BadInterval {
            dem: dem.source.clone(),
            interval,
        });
    }
    if settings.index_every == 0 {
        return Err(ContourError::BadIndexEvery {
            dem: dem.source.clone(),
        });
    }
    let (low, high) = dem.height_range();
    let (first, last) = (
        (low as f64 / interval).ceil(),
        (high as f64 / interval).floor(),
    );
    // In floats, so that a tiny interval's count cannot overflow an integer on its way to
    // the check.
    let count = (last - first + 1.0).max(0.0);
    if count > MAX_LEVELS as f64 {
        return Err(ContourError::TooManyLevels {
            dem: dem.source.clone(),
            interval,
            low,
            high,
            count,
            limit: MAX_LEVELS,
        });
    }
    let every = i64::from(settings.index_every);
    Ok((first as i64..=last as i64)
        .map(|k| Level {
            height: k as f64 * interval,
            index: k.rem_euclid(every) == 0,
        })
        .collect())
}

/// The DEM's samples as marching squares reads them.
struct Grid<'a> {
    dem: &'a Dem,
}

impl Grid<'_> {
    fn height(&self, col: usize, row: usize) -> f64 {
        f64::from(self.dem.at(col, row))
    }

    fn valid(&self, col: usize, row: usize) -> bool {
        self.dem.valid[row * self.dem.width + col]
    }

    /// Adds the segments every level cuts cell (col, row) into, the cell whose north-west
    /// corner is sample (col, row), to `segments` (one list a level).
    fn cut_cell(
        &self,
        col: usize,
        row: usize,
        levels: &[Level],
        segments: &mut [Vec<(Edge, Edge)>],
    ) {
        // Corners and edges counter-clockwise seen from above, north up: edge k runs from
        // corner k to corner k + 1 (south, east, north, west).
        let corners = [
            (col, row + 1),
            (col + 1, row + 1),
            (col + 1, row),
            (col, row),
        ];
        if !corners.iter().all(|&(c, r)| self.valid(c, r)) {
            return;
        }
        let heights = corners.map(|(c, r)| self.height(c, r));
        let width = self.dem.width as u64;
        let east_of = |c: usize, r: usize| 2 * (r as u64 * width + c as u64);
        let south_of = |c: usize, r: usize| east_of(c, r) + 1;
        let edges = [
            east_of(col, row + 1),
            south_of(col + 1, row),
            east_of(col, row),
            south_of(col, row),
        ];
        let low = heights.iter().copied().fold(f64::INFINITY, f64::min);
        let high = heights.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        // The levels some corner lies below and some at or above.
        let first = levels.partition_point(|l| l.height <= low);
        let last = levels.partition_point(|l| l.height <= high);
        for (k, level) in levels.iter().enumerate().take(last).skip(first) {
            let above = heights.map(|h| h >= level.height);
            let entering = |e: usize| !above[e] && above[(e + 1) % 4];
            let leaving = |e: usize| above[e] && !above[(e + 1) % 4];
            let saddle = above[0] == above[2] && above[1] == above[3];
            if !saddle {
                // One edge in and one out, as the level lies between the corners.
                let (Some(e), Some(out)) =
                    ((0..4).find(|&e| entering(e)), (0..4).find(|&e| leaving(e)))
                else {
                    continue;
                };
                segments[k].push((edges[e], edges[out]));
                continue;
            }
            // A saddle: the higher corners join across the middle when the mean is above,
            // and each segment then cuts off a lower corner (ending at the edge before);
            // otherwise each cuts off a higher one (ending at the edge after).
            let mean = heights.iter().sum::<f64>() / 4.0;
            let shift = if mean >= level.height { 3 } else { 1 };
            for e in (0..4).filter(|&e| entering(e)) {
                segments[k].push((edges[e], edges[(e + shift) % 4]));
            }
        }
    }

    /// Where `level` crosses `edge`, in sample coordinates (col, row), between its two
    /// samples in the order the edge names them, so that both cells beside it find one point.
    fn crossing(&self, edge: Edge, level: f64) -> [f64; 2] {
        let sample = (edge / 2) as usize;
        let (col, row) = (sample % self.dem.width, sample / self.dem.width);
        let (to_col, to_row) = if edge.is_multiple_of(2) {
            (col + 1, row)
        } else {
            (col, row + 1)
        };
        let (from, to) = (self.height(col, row), self.height(to_col, to_row));
        let t = (level - from) / (to - from);
        [
            col as f64 + t * (to_col - col) as f64,
            row as f64 + t * (to_row - row) as f64,
        ]
    }

    /// A line through the crossings of `edges` at `level` in the DEM's CRS, without repeated
    /// points (two crossings meet where a corner lies at the level); `None` when it shrinks
    /// to a point.
    fn line(&self, edges: &[Edge], level: f64) -> Option<Vec<[f64; 2]>> {
        let mut points: Vec<[f64; 2]> = Vec::with_capacity(edges.len());
        for edge in edges {
            let [col, row] = self.crossing(*edge, level);
            let point = self.place(col, row);
            if points.last() != Some(&point) {
                points.push(point);
            }
        }
        if points.len() < 2 {
            return None;
        }
        // A grid whose rows run north (a positive determinant) mirrors the map: turn the
        // line round so that higher ground stays on its right.
        if self.mirrored() {
            points.reverse();
        }
        Some(points)
    }

    /// The CRS position of sample coordinates (col, row): the geotransform at the cell's
    /// centre, or metres east and south of the north-west sample.
    fn place(&self, col: f64, row: f64) -> [f64; 2] {
        match &self.dem.georef {
            Some(g) => {
                let t = &g.transform;
                let (x, y) = (col + 0.5, row + 0.5);
                [t[0] + x * t[1] + y * t[2], t[3] + x * t[4] + y * t[5]]
            }
            None => [col * self.dem.cell_size[0], -row * self.dem.cell_size[1]],
        }
    }

    fn mirrored(&self) -> bool {
        self.dem.georef.as_ref().is_some_and(|g| {
            g.transform[1] * g.transform[5] - g.transform[2] * g.transform[4] > 0.0
        })
    }
}

/// The segments of one level joined end to start into lines of edges: open lines (which end
/// at the grid's border or a void) from their first segment, then closed ones, which repeat
/// their first edge at the end. Each edge starts at most one segment and ends at most one,
/// as the orientation makes it.
fn join(segments: &[(Edge, Edge)]) -> Vec<Vec<Edge>> {
    let mut next: HashMap<Edge, Edge> = segments.iter().copied().collect();
    let ends: HashSet<Edge> = segments.iter().map(|s| s.1).collect();
    let mut lines = Vec::new();
    let follow = |start: Edge, next: &mut HashMap<Edge, Edge>| {
        let mut line = vec![start];
        let mut at = start;
        while let Some(to) = next.remove(&at) {
            line.push(to);
            at = to;
        }
        line
    };
    for &(start, _) in segments {
        if !ends.contains(&start) {
            lines.push(follow(start, &mut next));
        }
    }
    for &(start, _) in segments {
        if next.contains_key(&start) {
            lines.push(follow(start, &mut next));
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(width: usize, height: usize, h: impl Fn(usize, usize) -> f32) -> Dem {
        let heights = (0..width * height)
            .map(|i| h(i % width, i / width))
            .collect();
        Dem::from_heights(width, height, heights, [1.0, 1.0])
    }

    /// Twice the signed area of a closed line, positive counter-clockwise.
    fn area2(line: &[[f64; 2]]) -> f64 {
        line.windows(2)
            .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
            .sum()
    }

    #[test]
    fn a_ramp_gives_one_straight_line_a_level_with_higher_ground_on_its_right() {
        // Heights rise eastward by 10 m a sample: lines run north-south, going north.
        let dem = grid(6, 4, |c, _| 10.0 * c as f32);
        let settings = ContourSettings {
            interval: 15.0,
            index_every: 2,
        };
        let found = contours(&dem, &settings).unwrap();
        let heights: Vec<f64> = found.levels.iter().map(|c| c.height).collect();
        assert_eq!(heights, [15.0, 30.0, 45.0]);
        let index: Vec<bool> = found.levels.iter().map(|c| c.index).collect();
        assert_eq!(index, [false, true, false]);
        for level in &found.levels {
            assert_eq!(level.lines.len(), 1);
            let line = &level.lines[0];
            assert_eq!(line.len(), 4, "one point a row");
            let x = level.height / 10.0;
            assert!(line.iter().all(|p| (p[0] - x).abs() < 1e-12), "{line:?}");
            assert!(line.windows(2).all(|w| w[1][1] > w[0][1]), "northward");
        }
    }

    #[test]
    fn a_closed_line_round_a_summit_runs_clockwise_and_one_round_a_pit_counter_clockwise() {
        let bump = |sign: f32| move |c: usize, r: usize| if (c, r) == (2, 2) { sign } else { 0.0 };
        let settings = ContourSettings {
            interval: 0.5,
            index_every: 1,
        };
        let summit = contours(&grid(5, 5, bump(1.0)), &settings).unwrap();
        // The level at the summit's own height meets it in one point, and is left out.
        assert_eq!(summit.levels.len(), 1);
        let line = &summit.levels[0].lines[0];
        assert_eq!(summit.levels[0].height, 0.5);
        assert_eq!(line.first(), line.last(), "closed");
        assert_eq!(line.len(), 5);
        assert!(area2(line) < 0.0);
        let pit = contours(&grid(5, 5, bump(-1.0)), &settings).unwrap();
        let line = &pit.levels[0].lines[0];
        assert_eq!(pit.levels[0].height, -0.5);
        assert!(area2(line) > 0.0);
    }

    #[test]
    fn a_saddle_is_split_as_its_mean_says() {
        // NW and SE high; the mean decides whether they join across the middle.
        let saddle = |middle: f32| {
            move |c: usize, r: usize| match (c, r) {
                (0, 0) | (1, 1) => 1.0,
                _ => middle,
            }
        };
        let settings = ContourSettings {
            interval: 0.6,
            index_every: 1,
        };
        for (low, joined) in [(0.0, false), (0.4, true)] {
            let found = contours(&grid(2, 2, saddle(low)), &settings).unwrap();
            let lines = &found.levels[0].lines;
            assert_eq!(lines.len(), 2);
            // Joined, each line cuts off a low corner (NE or SW); apart, a high one.
            let cut_off_nw_or_se = lines.iter().all(|l| {
                let mid = [(l[0][0] + l[1][0]) / 2.0, (l[0][1] + l[1][1]) / 2.0];
                (mid[0] < 0.5) == (mid[1] > -0.5)
            });
            assert_eq!(cut_off_nw_or_se, !joined, "middle {low}: {lines:?}");
        }
    }

    #[test]
    fn lines_stop_at_voids() {
        // A ramp with a void in the middle of the line at x = 2.5.
        let mut heights: Vec<f32> = (0..36).map(|i| (i % 6) as f32).collect();
        heights[2 * 6 + 2] = f32::NAN;
        let dem = Dem::from_heights(6, 6, heights, [1.0, 1.0]);
        let settings = ContourSettings {
            interval: 2.5,
            index_every: 1,
        };
        let found = contours(&dem, &settings).unwrap();
        let level = found.levels.iter().find(|c| c.height == 2.5).unwrap();
        assert_eq!(level.lines.len(), 2, "cut in two by the void");
        let rows: Vec<f64> = level.lines.iter().flatten().map(|p| -p[1]).collect();
        assert!(!rows.contains(&2.0), "no point in the void's row: {rows:?}");
    }

    #[test]
    fn bad_intervals_and_too_many_levels_are_refused_naming_the_dem() {
        let mut dem = grid(3, 3, |c, r| (c * 1000 + r) as f32);
        dem.source = "ramp.tif".into();
        for interval in [0.0, -50.0, f64::NAN, f64::INFINITY] {
            let settings = ContourSettings {
                interval,
                index_every: 5,
            };
            let err = contours(&dem, &settings).unwrap_err();
            assert!(matches!(err, ContourError::BadInterval { .. }), "{err}");
            assert!(err.to_string().contains("ramp.tif"), "{err}");
        }
        let settings = ContourSettings {
            interval: 1e-3,
            index_every: 5,
        };
        let err = contours(&dem, &settings).unwrap_err();
        assert!(
            matches!(err, ContourError::TooManyLevels { count, .. } if count > 1e6),
            "{err}"
        );
        let settings = ContourSettings {
            interval: 1e-300,
            index_every: 5,
        };
        assert!(matches!(
            contours(&dem, &settings),
            Err(ContourError::TooManyLevels { .. })
        ));
        let settings = ContourSettings {
            interval: 10.0,
            index_every: 0,
        };
        assert!(matches!(
            contours(&dem, &settings),
            Err(ContourError::BadIndexEvery { .. })
        ));
    }
}
