//! The sky-view factor: the share of the sky a DEM sample sees, from its horizon in a number
//! of azimuths. It lights relief by its openness instead of by one sun, so valleys, pits and
//! foot slopes darken whatever the light, and it is the ambient term's occlusion for shading.
//!
//! The definition is the Relief Visualization Toolbox's (Zakšek, Oštir and Kokalj 2011):
//! `SVF = 1 - mean over the azimuths of sin(max(horizon elevation angle, 0))`. A sample on a
//! plane sees all of the sky (1), one at the bottom of a pit whose rim stands g above it sees
//! `1 - sin g`. The physically exact share of a cosine-weighted hemisphere would use
//! `sin^2` instead; RVT's form is kept because it is what GIS users compare and blend with,
//! and both are monotone in the horizon, so a shading that blends by one looks like the other.
//!
//! The horizon is found without a search radius. For each azimuth the grid is cut into
//! *digital lines* in that direction: lines one cell apart that step one cell along the
//! direction's major grid axis and move across by a whole cell where the ideal line rounds
//! over, so every sample lies on exactly one line and every point of a line is a sample, with
//! its own height. A line is walked against the direction looked in, keeping the upper convex
//! hull of the profile behind the walker; the highest horizon seen from the next sample is the
//! hull's last vertex once the vertices under the line from it to the one before have been
//! dropped (they can never be a later sample's horizon either). Each sample is pushed once
//! and dropped at most once: O(cells) per azimuth, whatever the DEM's extent.
//!
//! Rules of the geometry:
//! - Distances are ground metres along the azimuth (a lat/lon DEM's cells are not square: the
//!   azimuths are uniform on the ground, and a line's slope in the grid follows from
//!   `dem.cell_size`). A line's samples stand up to a cell to the side of the ideal ray
//!   through any one of them; the profile is taken as straight, at their distances along the
//!   azimuth. Near the sample this can make the horizon steeper in azimuths off the grid's
//!   axes and diagonals: the nearest sample may stand a cell to the side of the ray at one
//!   cell along it (up to 8 % steeper at 22.5 degrees from an axis, 20 % at 11.25), and the
//!   effect fades as 1 / distance^2 beyond.
//! - The azimuths are `k * 360 / directions` degrees clockwise from north, k = 0, 1, ...
//!   An azimuth and its opposite share their lines: with an even number of azimuths each
//!   line is read once and walked both ways. The lines of one azimuth run in parallel, and
//!   `cancel` is asked between lines.
//! - With a radius, only samples at most that many metres away along the azimuth count,
//!   exactly as a search within the radius would find: the line is cut into pieces at most
//!   the radius long, the part of the window in the sample's own piece comes from a hull
//!   grown from the piece's start, and the part in the piece before from a hull grown from
//!   that piece's end backwards, searched by bisection (O(log radius) per sample).
//! - Beyond the DEM's edge the sky is open: an azimuth with no sample behind a point adds
//!   nothing to its horizon, as RVT takes its padding to be.
//! - Voids (cells that were nodata) take part with their filled heights, which are smooth and
//!   within the range of the heights around them, so a void neither blocks nor opens the sky
//!   of its neighbours; their own value is the filled surface's. Callers that must mark voids
//!   (a GeoTIFF's nodata) read `dem.valid`.
//! - The exaggeration scales heights before any angle is measured.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::dem::Dem;
use crate::support::cancel::Cancel;

/// What the sky-view factor depends on besides the DEM.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SkyViewSettings {
    /// Azimuths the horizon is found in. Default: 16 (RVT's default).
    pub directions: u32,
    /// The farthest a sample may be, in metres along the azimuth, to be part of a horizon.
    /// Default: `None` (no limit).
    pub radius_m: Option<f64>,
    /// Scale applied to heights. Default: 1.
    pub exaggeration: f64,
}

impl Default for SkyViewSettings {
    fn default() -> Self {
        SkyViewSettings {
            directions: 16,
            radius_m: None,
            exaggeration: 1.0,
        }
    }
}

/// The most azimuths accepted: far more than any picture can show (RVT's default is 16).
pub const MAX_DIRECTIONS: u32 = 1024;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SkyViewError {
    #[error("the number of directions must be from 1 to {MAX_DIRECTIONS}, got {0}")]
    BadDirections(u32),
    #[error("the radius must be a positive number of metres, got {0}")]
    BadRadius(f64),
    #[error("the exaggeration must be a finite number, got {0}")]
    BadExaggeration(f64),
    #[error("cancelled")]
    Cancelled,
}

impl SkyViewSettings {
    fn check(&self) -> Result<(), SkyViewError> {
        let Self {
            directions,
            radius_m,
            exaggeration,
        } = *self;
        if !(1..=MAX_DIRECTIONS).contains(&directions) {
            return Err(SkyViewError::BadDirections(directions));
        }
        if let Some(r) = radius_m
            && !(r.is_finite() && r > 0.0)
        {
            return Err(SkyViewError::BadRadius(r));
        }
        if !exaggeration.is_finite() {
            return Err(SkyViewError::BadExaggeration(exaggeration));
        }
        Ok(())
    }
}

impl crate::stage::Bytes for SkyViewFactor {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.values)
    }
}

/// The sky-view factor of every DEM sample, rows from the north like the DEM.
#[derive(Clone, Debug, PartialEq)]
pub struct SkyViewFactor {
    pub width: usize,
    pub height: usize,
    /// 0 (no sky) to 1 (all of it), row-major; never NaN.
    pub values: Vec<f32>,
}

impl SkyViewFactor {
    pub fn at(&self, col: usize, row: usize) -> f32 {
        self.values[row * self.width + col]
    }

    /// The factor between samples, at fractional grid coordinates (column `u`, row `v`),
    /// interpolated bilinearly; outside the grid, its edge's.
    pub fn bilinear(&self, u: f64, v: f64) -> f32 {
        if self.values.is_empty() {
            return 1.0;
        }
        let clamp = |x: f64, n: usize| x.clamp(0.0, (n - 1) as f64);
        let (u, v) = (clamp(u, self.width), clamp(v, self.height));
        let (c, r) = (u as usize, v as usize);
        let (c1, r1) = ((c + 1).min(self.width - 1), (r + 1).min(self.height - 1));
        let (fu, fv) = ((u - c as f64) as f32, (v - r as f64) as f32);
        let top = self.at(c, r) * (1.0 - fu) + self.at(c1, r) * fu;
        let bottom = self.at(c, r1) * (1.0 - fu) + self.at(c1, r1) * fu;
        top * (1.0 - fv) + bottom * fv
    }
}

/// The sky-view factor of every sample of `dem`. `cancel` is polled between lines.
pub fn sky_view_factor(
    dem: &Dem,
    settings: &SkyViewSettings,
    cancel: &Cancel,
) -> Result<SkyViewFactor, SkyViewError> {
    settings.check()?;
    let (w, h) = (dem.width, dem.height);
    // The sum over azimuths of sin(horizon), as f32 bits. Within one azimuth every sample is
    // on exactly one line, so each is read and written by one thread only; azimuths run one
    // after the other. Relaxed atomics make that sharing safe at the cost of plain loads.
    let blocked: Vec<AtomicU32> = (0..w * h).map(|_| AtomicU32::new(0)).collect();
    let z = |i: usize| dem.heights[i] as f64 * settings.exaggeration;
    for (azimuth, both_ways) in line_families(settings.directions) {
        let lines = DigitalLines::new(w, h, dem.cell_size, azimuth);
        (0..lines.count()).into_par_iter().try_for_each_init(
            LineBuffers::default,
            |buffers, line| {
                if cancel.is_cancelled() {
                    return Err(SkyViewError::Cancelled);
                }
                let LineBuffers {
                    samples,
                    profile,
                    tangents,
                    hull,
                    sines,
                } = buffers;
                lines.samples(line, samples);
                profile.clear();
                profile.extend(
                    samples
                        .iter()
                        .map(|(step, i)| (lines.distance[*step], z(*i))),
                );
                horizon_tangents(profile, settings.radius_m, hull, tangents);
                sines.clear();
                sines.extend(tangents.iter().map(|t| sine_of(*t)));
                if both_ways {
                    reverse_walk(profile);
                    horizon_tangents(profile, settings.radius_m, hull, tangents);
                    for (sine, t) in sines.iter_mut().zip(tangents.iter().rev()) {
                        *sine += sine_of(*t);
                    }
                }
                for ((_, i), sine) in samples.iter().zip(sines.iter()) {
                    if *sine > 0.0 {
                        let cell = &blocked[*i];
                        let sum = f32::from_bits(cell.load(Ordering::Relaxed)) + *sine as f32;
                        cell.store(sum.to_bits(), Ordering::Relaxed);
                    }
                }
                Ok(())
            },
        )?;
    }
    let n = settings.directions as f32;
    let values = blocked
        .into_iter()
        .map(|b| (1.0 - f32::from_bits(b.into_inner()) / n).clamp(0.0, 1.0))
        .collect();
    Ok(SkyViewFactor {
        width: w,
        height: h,
        values,
    })
}

/// The azimuths whose digital lines are walked, and whether each is walked both ways (the
/// opposite azimuth's horizons lie on the same lines, walked backwards): all `directions`
/// azimuths `k * 360 / directions`, half of them from the other half when their number is
/// even.
fn line_families(directions: u32) -> Vec<(f64, bool)> {
    let both_ways = directions.is_multiple_of(2);
    let families = if both_ways {
        directions / 2
    } else {
        directions
    };
    (0..families)
        .map(|k| (360.0 * k as f64 / directions as f64, both_ways))
        .collect()
}

/// The profile walked from its other end: the same points, reversed, with distances from
/// the new start.
fn reverse_walk(profile: &mut [(f64, f64)]) {
    profile.reverse();
    let far = profile.first().map_or(0.0, |p| p.0);
    for p in profile.iter_mut() {
        p.0 = far - p.0;
    }
}

/// sin(atan(t)) for a horizon tangent t >= 0.
#[inline]
fn sine_of(t: f64) -> f64 {
    if t > 0.0 {
        t / (1.0 + t * t).sqrt()
    } else {
        0.0
    }
}

/// Scratch space reused from line to line by one thread.
#[derive(Default)]
struct LineBuffers {
    /// (step along the line, sample index) of each point of the line, in walking order.
    samples: Vec<(usize, usize)>,
    /// (distance along the walk in metres, exaggerated height) of each point.
    profile: Vec<(f64, f64)>,
    tangents: Vec<f64>,
    hull: Hull,
    /// The sum of sin(horizon) over the walks of the line, per point.
    sines: Vec<f64>,
}

/// The digital lines of one azimuth over a `width` x `height` grid.
///
/// A line steps one cell at a time along the *major* axis (columns where the azimuth runs
/// more east-west than north-south in grid cells, rows otherwise), in the direction opposite
/// to the azimuth, and sits at minor index `line_base + offset[step]` where `offset[step] =
/// floor(slope * step + 1/2)`. For a given step the bases of the lines differ by whole
/// cells, so every sample belongs to exactly one line.
struct DigitalLines {
    width: usize,
    columns_major: bool,
    /// Whether the walk goes toward increasing major index.
    forward: bool,
    major_len: usize,
    minor_len: usize,
    /// Minor index of each step relative to the line's base; monotone.
    offset: Vec<i64>,
    /// Ground metres along the walk of each step (the same for every line of the azimuth).
    distance: Vec<f64>,
    lowest_base: i64,
}

impl DigitalLines {
    fn new(width: usize, height: usize, cell_size: [f64; 2], azimuth_deg: f64) -> DigitalLines {
        let [dx, dy] = cell_size;
        let (sin, cos) = azimuth_deg.to_radians().sin_cos();
        // The walk runs against the azimuth: (east, north) = -(sin, cos); in grid cells a
        // column step is dx metres east and a row step dy metres south.
        let (walk_east, walk_north) = (-sin, -cos);
        let (per_column, per_row) = (walk_east / dx, -walk_north / dy);
        let columns_major = per_column.abs() >= per_row.abs();
        let (major, minor) = if columns_major {
            (per_column, per_row)
        } else {
            (per_row, per_column)
        };
        let (major_len, minor_len) = if columns_major {
            (width, height)
        } else {
            (height, width)
        };
        let slope = minor / major.abs();
        let offset: Vec<i64> = (0..major_len)
            .map(|step| (slope * step as f64 + 0.5).floor() as i64)
            .collect();
        // A major step moves |major| / |major| = one cell, a minor step one cell; in metres
        // along the walk they add, as the line only moves across in the walk's own sense.
        let (major_metres, minor_metres) = if columns_major {
            (dx * walk_east.abs(), dy * walk_north.abs())
        } else {
            (dy * walk_north.abs(), dx * walk_east.abs())
        };
        let distance = offset
            .iter()
            .enumerate()
            .map(|(step, o)| step as f64 * major_metres + o.unsigned_abs() as f64 * minor_metres)
            .collect();
        let (first, last) = (
            offset.first().copied().unwrap_or(0),
            offset.last().copied().unwrap_or(0),
        );
        DigitalLines {
            width,
            columns_major,
            forward: major > 0.0,
            major_len,
            minor_len,
            lowest_base: -first.max(last),
            offset,
            distance,
        }
    }

    /// How many lines cover the grid.
    fn count(&self) -> usize {
        if self.major_len == 0 || self.minor_len == 0 {
            return 0;
        }
        let first = self.offset[0];
        let last = self.offset[self.major_len - 1];
        let highest_base = self.minor_len as i64 - 1 - first.min(last);
        (highest_base - self.lowest_base + 1) as usize
    }

    /// The points of line `line` in walking order: (step, sample index).
    fn samples(&self, line: usize, out: &mut Vec<(usize, usize)>) {
        out.clear();
        let base = self.lowest_base + line as i64;
        let minor_len = self.minor_len as i64;
        // The offsets are monotone, so the steps inside the grid are one run, found by
        // bisection at both ends.
        let rising = self.offset[self.major_len - 1] >= self.offset[0];
        let (start, end) = if rising {
            (
                self.offset.partition_point(|o| base + o < 0),
                self.offset.partition_point(|o| base + o < minor_len),
            )
        } else {
            (
                self.offset.partition_point(|o| base + o >= minor_len),
                self.offset.partition_point(|o| base + o >= 0),
            )
        };
        for step in start..end {
            let minor = (base + self.offset[step]) as usize;
            let major = if self.forward {
                step
            } else {
                self.major_len - 1 - step
            };
            let (col, row) = if self.columns_major {
                (major, minor)
            } else {
                (minor, major)
            };
            out.push((step, row * self.width + col));
        }
    }
}

/// For each point of a profile (distance along the walk, increasing; height), the tangent of
/// the highest elevation angle to a point before it, within `radius` metres if given, and 0
/// where that is below the level or no point is (the sky-view factor counts a horizon below
/// the level as level).
fn horizon_tangents(
    profile: &[(f64, f64)],
    radius: Option<f64>,
    hull: &mut Hull,
    tangents: &mut Vec<f64>,
) {
    tangents.clear();
    tangents.resize(profile.len(), 0.0);
    let Some(radius) = radius else {
        hull.clear(profile.len());
        for (p, t) in profile.iter().zip(tangents.iter_mut()) {
            *t = hull.push_and_see(*p).max(0.0);
        }
        return;
    };
    // Pieces: a piece starts at the first point more than `radius` beyond the previous
    // piece's start, so a piece spans at most `radius` and any point two pieces back is
    // farther than `radius` from every point of this one.
    let mut previous: Option<usize> = None;
    let mut start = 0;
    while start < profile.len() {
        let end = start + profile[start..].partition_point(|q| q.0 - profile[start].0 <= radius);
        hull.clear(profile.len());
        for k in start..end {
            tangents[k] = hull.push_and_see(profile[k]).max(0.0);
        }
        if let Some(before) = previous {
            // Walking this piece backwards, the window reaches ever further into the piece
            // before: grow a hull over it from its end toward its start. No point in the
            // window is higher than the highest added or nearer than the piece's last, which
            // bounds what the search could find: most searches are skipped.
            let nearest = profile[start - 1].0;
            let mut highest = f64::NEG_INFINITY;
            hull.clear(profile.len());
            let mut next = start;
            for k in (start..end).rev() {
                let p = profile[k];
                while next > before && p.0 - profile[next - 1].0 <= radius {
                    next -= 1;
                    highest = highest.max(profile[next].1);
                    hull.push_front(profile[next]);
                }
                if !hull.is_empty() && highest - p.1 > tangents[k] * (p.0 - nearest) {
                    tangents[k] = tangents[k].max(hull.highest_from(p));
                }
            }
        }
        previous = Some(start);
        start = end;
    }
}

/// An upper convex hull of profile points, kept as a stack in a buffer as long as the
/// profile, so that pushing and popping never allocate.
#[derive(Default)]
struct Hull {
    points: Vec<(f64, f64)>,
    len: usize,
}

impl Hull {
    /// Empties the hull, ready for a profile of `capacity` points.
    fn clear(&mut self, capacity: usize) {
        if self.points.len() < capacity {
            self.points.resize(capacity, (0.0, 0.0));
        }
        self.len = 0;
    }

    fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Adds `p`, beyond every vertex (vertices in increasing distance), and returns the
    /// tangent of the highest elevation angle from `p` to the hull (-inf when empty).
    #[inline]
    fn push_and_see(&mut self, p: (f64, f64)) -> f64 {
        match self.push(p, true) {
            Some(q) => (q.1 - p.1) / (p.0 - q.0),
            None => f64::NEG_INFINITY,
        }
    }

    /// Adds `a`, farther from the walker than every vertex (vertices in decreasing distance
    /// along the walk, so the farthest is last).
    #[inline]
    fn push_front(&mut self, a: (f64, f64)) {
        self.push(a, false);
    }

    /// Adds `x` at the end of the stack, beyond the last vertex in the stack's order
    /// (`increasing` distance or not), after dropping the vertices it hides, and returns its
    /// neighbour on the hull.
    #[inline]
    fn push(&mut self, x: (f64, f64), increasing: bool) -> Option<(f64, f64)> {
        let points = &mut self.points;
        let mut len = self.len;
        while len >= 2 {
            let (a, b) = (points[len - 2], points[len - 1]);
            let (before, after) = if increasing { (a, x) } else { (x, a) };
            // b on or under the chord between its neighbours: the one of them before b is
            // seen from the one after at least as high as b is, and so from anything
            // farther on: b is never a horizon again.
            if (b.1 - before.1) * (after.0 - before.0) <= (after.1 - before.1) * (b.0 - before.0) {
                len -= 1;
            } else {
                break;
            }
        }
        let neighbour = len.checked_sub(1).map(|k| points[k]);
        points[len] = x;
        self.len = len + 1;
        neighbour
    }

    /// The tangent of the highest elevation angle from `p`, beyond every vertex, to a hull
    /// grown by [`Hull::push_front`] (nearest vertex first). Along the hull from there the
    /// angle rises to the tangent point and then falls (a convex chain seen from outside),
    /// so the first vertex whose farther neighbour is no higher is found by bisection.
    fn highest_from(&self, p: (f64, f64)) -> f64 {
        let hull = &self.points[..self.len];
        // Every vertex lies before p, so angles compare by cross-multiplying, without division.
        let higher =
            |a: (f64, f64), b: (f64, f64)| (a.1 - p.1) * (p.0 - b.0) > (b.1 - p.1) * (p.0 - a.0);
        let (mut lo, mut hi) = (0, hull.len() - 1);
        while lo < hi {
            let mid = (lo + hi) / 2;
            if higher(hull[mid + 1], hull[mid]) {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        let q = hull[lo];
        (q.1 - p.1) / (p.0 - q.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const NEVER: Cancel = Cancel::never();

    fn cancelled() -> Cancel {
        let cancel = Cancel::new();
        cancel.cancel();
        cancel
    }

    /// The horizon tangents (at least 0) by trying every earlier point.
    fn brute_tangents(profile: &[(f64, f64)], radius: Option<f64>) -> Vec<f64> {
        (0..profile.len())
            .map(|k| {
                let p = profile[k];
                profile[..k]
                    .iter()
                    .filter(|q| radius.is_none_or(|r| p.0 - q.0 <= r))
                    .map(|q| (q.1 - p.1) / (p.0 - q.0))
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    /// The sky-view factor by a search of every sample on each sample's line, both ways.
    fn brute_sky_view(dem: &Dem, settings: &SkyViewSettings) -> Vec<f32> {
        let (w, h) = (dem.width, dem.height);
        let mut blocked = vec![0.0f64; w * h];
        for (azimuth, both_ways) in line_families(settings.directions) {
            let lines = DigitalLines::new(w, h, dem.cell_size, azimuth);
            let mut samples = Vec::new();
            for line in 0..lines.count() {
                lines.samples(line, &mut samples);
                let z = |i: usize| dem.heights[i] as f64 * settings.exaggeration;
                let profile: Vec<(f64, f64)> = samples
                    .iter()
                    .map(|(s, i)| (lines.distance[*s], z(*i)))
                    .collect();
                for ((_, i), t) in samples
                    .iter()
                    .zip(brute_tangents(&profile, settings.radius_m))
                {
                    blocked[*i] += t.atan().sin();
                }
                if both_ways {
                    let mut backwards = profile.clone();
                    reverse_walk(&mut backwards);
                    let tangents = brute_tangents(&backwards, settings.radius_m);
                    for ((_, i), t) in samples.iter().zip(tangents.iter().rev()) {
                        blocked[*i] += t.atan().sin();
                    }
                }
            }
        }
        blocked
            .iter()
            .map(|b| (1.0 - b / settings.directions as f64) as f32)
            .collect()
    }

    #[test]
    fn every_sample_lies_on_exactly_one_line_of_each_azimuth() {
        for (w, h, cell) in [
            (7, 5, [30.0, 30.0]),
            (5, 9, [20.0, 31.0]),
            (1, 4, [1.0, 1.0]),
        ] {
            for k in 0..32 {
                let lines = DigitalLines::new(w, h, cell, k as f64 * 11.25);
                let mut seen = vec![0; w * h];
                let mut samples = Vec::new();
                for line in 0..lines.count() {
                    lines.samples(line, &mut samples);
                    for (_, i) in &samples {
                        seen[*i] += 1;
                    }
                    // Distances along a line increase.
                    assert!(
                        samples
                            .windows(2)
                            .all(|p| { lines.distance[p[1].0] > lines.distance[p[0].0] })
                    );
                }
                assert!(
                    seen.iter().all(|n| *n == 1),
                    "{w} x {h}, azimuth {k}: {seen:?}"
                );
            }
        }
    }

    #[test]
    fn a_line_walks_against_the_azimuth() {
        // Looking north, a line walks south, so the horizon behind a sample lies north of it:
        // the first point of a column's line is row 0.
        let lines = DigitalLines::new(3, 4, [10.0, 10.0], 0.0);
        let mut samples = Vec::new();
        lines.samples(0, &mut samples);
        let rows: Vec<usize> = samples.iter().map(|(_, i)| i / 3).collect();
        assert_eq!(rows, [0, 1, 2, 3]);
        // Looking east, a line walks west: it starts in the last column.
        let lines = DigitalLines::new(3, 4, [10.0, 10.0], 90.0);
        lines.samples(0, &mut samples);
        let columns: Vec<usize> = samples.iter().map(|(_, i)| i % 3).collect();
        assert_eq!(columns, [2, 1, 0]);
    }

    #[test]
    fn a_plane_sees_all_of_the_sky() {
        let dem = Dem::from_heights(20, 13, vec![250.0; 260], [30.0, 40.0]);
        let svf = sky_view_factor(&dem, &SkyViewSettings::default(), &NEVER).unwrap();
        assert!(svf.values.iter().all(|v| *v == 1.0));
        // A tilted plane: what rises in one azimuth falls in the opposite one, and a
        // horizon below 0 counts as 0. Along the grid's axes a line is a row or a column,
        // so from the west edge the four azimuths see exactly 0.1 rise per metre to the
        // east and level ground or a fall elsewhere.
        let tilted: Vec<f32> = (0..260).map(|i| (i % 20) as f32 * 3.0).collect();
        let dem = Dem::from_heights(20, 13, tilted, [30.0, 40.0]);
        let four = SkyViewSettings {
            directions: 4,
            ..SkyViewSettings::default()
        };
        let svf = sky_view_factor(&dem, &four, &NEVER).unwrap();
        let expected = 1.0 - 0.1f64.atan().sin() / 4.0;
        let v = svf.at(0, 6) as f64;
        assert!((v - expected).abs() < 1e-6, "{v} vs {expected}");
        // The east edge has nothing behind it to the east: all of the sky.
        assert_eq!(svf.at(19, 6), 1.0);
    }

    /// A conical pit: height rises at `tan g` from the centre out to the rim, flat beyond.
    fn pit(side: usize, cell: [f64; 2], rim_angle_deg: f64, rim_cells: f64) -> Dem {
        let c = (side / 2) as f64;
        let rise = rim_angle_deg.to_radians().tan();
        let heights = (0..side * side)
            .map(|i| {
                let (x, y) = (
                    ((i % side) as f64 - c) * cell[0],
                    ((i / side) as f64 - c) * cell[1],
                );
                let rho = x.hypot(y).min(rim_cells * cell[0].min(cell[1]));
                (rise * rho) as f32
            })
            .collect();
        Dem::from_heights(side, side, heights, cell)
    }

    #[test]
    fn the_bottom_of_a_conical_pit_sees_one_minus_the_sine_of_its_rim() {
        // Every point of the cone stands at elevation angle g from the centre, so the horizon
        // is g in every azimuth and SVF = 1 - sin g. A line's samples stand off the ideal ray
        // through the centre (see the module's rules), where the cone is higher than on the
        // ray: a sample (k, m) cells away (k along the major axis, m across) at angle t from
        // the axis rises sqrt(k^2 + m^2) / (k cos t + m sin t) times as steeply as the ray.
        // The worst is the first step, m = 0 or 1 (whichever the line's rounding gives):
        // max(1 / cos t, 1 / cos(45 - t)) with t folded into 0..45 degrees, which bounds the
        // value from below; axes and diagonals (t = 0 or 45) are exact.
        let worst_factor = |azimuth: f64| {
            let t = (azimuth % 90.0).min(90.0 - azimuth % 90.0).to_radians();
            (1.0 / t.cos()).max(1.0 / (std::f64::consts::FRAC_PI_4 - t).cos())
        };
        for g in [10.0f64, 30.0, 50.0] {
            let dem = pit(41, [30.0, 30.0], g, 15.0);
            let expected = 1.0 - g.to_radians().sin();
            for directions in [4, 8, 16, 32] {
                let settings = SkyViewSettings {
                    directions,
                    ..SkyViewSettings::default()
                };
                let v = sky_view_factor(&dem, &settings, &NEVER).unwrap().at(20, 20) as f64;
                let lowest = 1.0
                    - (0..directions)
                        .map(|k| {
                            let azimuth = 360.0 * k as f64 / directions as f64;
                            (worst_factor(azimuth) * g.to_radians().tan()).atan().sin()
                        })
                        .sum::<f64>()
                        / directions as f64;
                assert!(
                    lowest - 1e-6 <= v && v <= expected + 1e-6,
                    "g {g}, {directions} azimuths: {v}, expected {expected}, at least {lowest}"
                );
                if directions <= 8 {
                    assert!((v - expected).abs() < 1e-6, "{v} vs {expected}");
                }
            }
            // Cells that are not square: the four axes are still exact.
            let dem = pit(41, [23.0, 31.0], g, 15.0);
            let four = SkyViewSettings {
                directions: 4,
                ..SkyViewSettings::default()
            };
            let v = sky_view_factor(&dem, &four, &NEVER).unwrap().at(20, 20) as f64;
            assert!((v - expected).abs() < 1e-6, "{v} vs {expected}");
        }
    }

    #[test]
    fn a_radius_shorter_than_the_pit_sees_only_the_cone_within_it() {
        // Within the radius the cone still rises at g; the rim is farther and not seen.
        let dem = pit(41, [30.0, 30.0], 30.0, 15.0);
        let settings = SkyViewSettings {
            directions: 4,
            radius_m: Some(90.0),
            ..SkyViewSettings::default()
        };
        let v = sky_view_factor(&dem, &settings, &NEVER).unwrap().at(20, 20) as f64;
        assert!((v - 0.5).abs() < 1e-6, "{v}");
        // From just outside the rim, looking in, the pit is below: only the outward-facing
        // flat ground and the rim's edge count, all at 0.
        let v = sky_view_factor(&dem, &settings, &NEVER).unwrap().at(20, 2) as f64;
        assert!((v - 1.0).abs() < 1e-6, "{v}");
    }

    #[test]
    fn exaggeration_steepens_the_horizon() {
        let dem = pit(21, [30.0, 30.0], 30.0, 8.0);
        let settings = |exaggeration| SkyViewSettings {
            directions: 4,
            exaggeration,
            ..SkyViewSettings::default()
        };
        let v = sky_view_factor(&dem, &settings(3.0), &NEVER)
            .unwrap()
            .at(10, 10) as f64;
        let steeper = (3.0 * 30f64.to_radians().tan()).atan();
        assert!((v - (1.0 - steeper.sin())).abs() < 1e-6, "{v}");
        let flat = sky_view_factor(&dem, &settings(0.0), &NEVER).unwrap();
        assert!(flat.values.iter().all(|v| *v == 1.0));
    }

    #[test]
    fn bad_settings_and_cancelling_are_errors() {
        let dem = Dem::from_heights(3, 3, vec![0.0; 9], [1.0, 1.0]);
        let bad = |s: SkyViewSettings| sky_view_factor(&dem, &s, &NEVER).unwrap_err();
        let d = SkyViewSettings::default();
        assert_eq!(
            bad(SkyViewSettings { directions: 0, ..d }),
            SkyViewError::BadDirections(0)
        );
        assert_eq!(
            bad(SkyViewSettings {
                radius_m: Some(-1.0),
                ..d
            }),
            SkyViewError::BadRadius(-1.0)
        );
        assert!(matches!(
            bad(SkyViewSettings {
                exaggeration: f64::NAN,
                ..d
            }),
            SkyViewError::BadExaggeration(_)
        ));
        assert_eq!(
            sky_view_factor(&dem, &d, &cancelled()).unwrap_err(),
            SkyViewError::Cancelled
        );
    }

    #[test]
    fn an_empty_grid_gives_an_empty_factor() {
        let dem = Dem::from_heights(0, 0, vec![], [1.0, 1.0]);
        let svf = sky_view_factor(&dem, &SkyViewSettings::default(), &NEVER).unwrap();
        assert!(svf.values.is_empty());
    }

    proptest! {
        #[test]
        fn hull_tangents_equal_a_search_of_every_point(
            steps in prop::collection::vec((0.01f64..3.0, -50.0f64..50.0), 1..60),
            radius in prop::option::of(0.05f64..20.0),
        ) {
            let mut s = 0.0;
            let profile: Vec<(f64, f64)> = steps.iter().map(|(ds, z)| { s += ds; (s, *z) }).collect();
            let (mut hull, mut tangents) = (Hull::default(), Vec::new());
            horizon_tangents(&profile, radius, &mut hull, &mut tangents);
            for (k, (a, b)) in tangents.iter().zip(brute_tangents(&profile, radius)).enumerate() {
                prop_assert!(
                    a == &b || (a - b).abs() <= 1e-9 * b.abs().max(1.0),
                    "point {k}: {a} vs {b}"
                );
            }
        }

        #[test]
        fn the_sweep_equals_a_search_of_every_sample(
            w in 2usize..14,
            h in 2usize..14,
            seed in prop::collection::vec(-40.0f32..40.0, 196),
            cell in (5.0f64..40.0, 5.0f64..40.0),
            directions in 1u32..20,
            radius in prop::option::of(1.0f64..300.0),
        ) {
            let dem = Dem::from_heights(w, h, seed[..w * h].to_vec(), [cell.0, cell.1]);
            let settings = SkyViewSettings { directions, radius_m: radius, exaggeration: 1.5 };
            let svf = sky_view_factor(&dem, &settings, &NEVER).unwrap();
            for (i, (a, b)) in svf.values.iter().zip(brute_sky_view(&dem, &settings)).enumerate() {
                prop_assert!((0.0..=1.0).contains(a));
                prop_assert!((a - b).abs() < 1e-5, "sample {i}: {a} vs {b}");
            }
        }
    }
}
