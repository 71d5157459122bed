//! The sun's disc: how much of it a vertex sees, read from the sweeps along the lowest and the
//! highest ray of its vertical diameter.
//!
//! A sun of finite size is swept twice, along the lowest and the highest ray of its disc (its
//! vertical diameter): a point whose lowest ray is clear sees the whole disc, one whose highest
//! ray is blocked none of it. Between, the sun's angular *margin* above the horizon gives the
//! share of the disc in view. Seen from a point, `F(t) = max over q (z(q) - z(p) - d(q) t)`,
//! for rays of slope t toward the sun at ground distance d, is convex and decreasing, and the
//! horizon's slope is its zero. Each sweep gives F at its ray's slope (minus the clearance)
//! and, as the *reach*, the distance d to the terrain that sets it: F's slope there. A tangent
//! of a convex function lies below it, so a Newton step from either ray bounds the horizon's
//! slope from below; the chord between the two rays lies above it and bounds it from above.
//! One ridge makes F straight and both bounds exact; where they part, the terrain's several
//! ridges compete and an exact ray decides.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use super::mesh::{CellPosition, SunSweep};
use super::sweep::Swept;

/// The share of a disc of angular radius `radius` that stands above a straight horizon
/// `margin` below its centre (both in radians): the area of a circular segment.
pub fn disc_share(margin: f64, radius: f64) -> f64 {
    if radius <= 0.0 {
        return if margin > 0.0 { 1.0 } else { 0.0 };
    }
    // Wholly above or below: most points, without the arc sine.
    if margin >= radius {
        return 1.0;
    }
    if margin <= -radius {
        return 0.0;
    }
    let x = margin / radius;
    0.5 + (x * (1.0 - x * x).sqrt() + x.asin()) / std::f64::consts::PI
}

/// A vertex's margin not worked out yet: a NaN that [`SunSweep::margin_estimate`] does not
/// give (were it given, the margin would only be worked out again).
const UNKNOWN: u32 = u32::MAX;

/// One vertex under a sun's disc: the clearance and reach along its lowest and highest ray.
#[derive(Clone, Copy, Debug)]
pub struct DiscCorner {
    pub low: f64,
    pub low_reach: f64,
    pub high: f64,
    pub high_reach: f64,
}

/// What the sweeps tell of a vertex's margin (radians, the sun's centre above the horizon):
/// its best estimate and the bounds it surely lies within.
#[derive(Clone, Copy, Debug)]
pub struct Margin {
    pub estimate: f64,
    pub least: f64,
    pub most: f64,
}

impl SunSweep {
    /// The corners of `cell` under a disc, or None for a point sun.
    pub fn disc_corners(&self, cell: CellPosition) -> Option<[DiscCorner; 4]> {
        let high = self.high.as_ref()?;
        Some(self.corner_indices(cell).map(|k| self.disc_corner(high, k)))
    }

    /// Vertex `k` (in the lines' order) under a disc swept along `high`.
    fn disc_corner(&self, high: &Swept, k: usize) -> DiscCorner {
        let (low, high) = (self.low.points[k], high.points[k]);
        DiscCorner {
            low: low.clearance as f64,
            low_reach: low.reach as f64,
            high: high.clearance as f64,
            high_reach: high.reach as f64,
        }
    }

    /// [`Margin::estimate`] at the corners of `cell`, or None for a point sun. Each vertex's
    /// is worked out the first time it is asked for, then kept in f32 (within 2e-7 radians,
    /// a twenty-thousandth of the default sun's radius): the footprints' shadows read them
    /// at many points of each pixel, sample after sample, and each costs an arc tangent,
    /// while most vertices lie where no footprint looks.
    pub fn margin_estimates(&self, cell: CellPosition) -> Option<[f64; 4]> {
        let high = self.high.as_ref()?;
        Some(self.corner_indices(cell).map(|k| {
            let kept = &self.margins[k];
            let bits = match kept.load(Ordering::Relaxed) {
                UNKNOWN => {
                    let margin = self.margin_estimate(self.disc_corner(high, k)) as f32;
                    kept.store(margin.to_bits(), Ordering::Relaxed);
                    margin.to_bits()
                }
                bits => bits,
            };
            f32::from_bits(bits) as f64
        }))
    }

    /// Room for every vertex's margin under a disc, none known yet (none under a point sun),
    /// in `reuse`'s memory.
    pub(super) fn unknown_margins(&self, mut reuse: Vec<AtomicU32>) -> Vec<AtomicU32> {
        let n = if self.high.is_some() {
            self.low.points.len()
        } else {
            0
        };
        reuse.truncate(n);
        reuse.par_iter_mut().for_each(|m| *m.get_mut() = UNKNOWN);
        reuse.resize_with(n, || AtomicU32::new(UNKNOWN));
        reuse
    }

    /// The sun's margin above the horizon at a vertex, each clearance known to within
    /// `tolerance` metres: the Newton steps from both rays bound the horizon's slope from
    /// below (the larger is the estimate), the chord between them from above (see the
    /// module's docs).
    pub fn margin(&self, c: DiscCorner, tolerance: f64) -> Margin {
        let (t_low, t_high) = self.slopes;
        let lowest = self.horizon_slope(DiscCorner {
            low: c.low + tolerance,
            high: c.high + tolerance,
            ..c
        });
        // F's largest values at the two rays: the chord through them crosses zero past the
        // horizon's slope, if it crosses at all.
        let (f_low, f_high) = (tolerance - c.low, tolerance - c.high);
        let highest = if f_low <= 0.0 {
            t_low
        } else if f_high < 0.0 {
            t_low + (t_high - t_low) * f_low / (f_low - f_high)
        } else {
            f64::INFINITY
        };
        let margin = |slope: f64| self.altitude - slope.atan();
        Margin {
            estimate: self.margin_estimate(c),
            least: margin(highest),
            most: margin(lowest),
        }
    }

    /// [`Margin::estimate`] alone, which no tolerance moves.
    fn margin_estimate(&self, c: DiscCorner) -> f64 {
        self.altitude - self.horizon_slope(c).atan()
    }

    /// The horizon's slope as the larger Newton step from the two rays gives it: a bound
    /// from below.
    fn horizon_slope(&self, c: DiscCorner) -> f64 {
        let (t_low, t_high) = self.slopes;
        let newton = |t: f64, clearance: f64, reach: f64| {
            if clearance.is_finite() && reach.is_finite() && reach > 0.0 {
                t - clearance / reach
            } else {
                f64::NEG_INFINITY // nothing toward the sun along this ray
            }
        };
        newton(t_low, c.low, c.low_reach).max(newton(t_high, c.high, c.high_reach))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A horizon that holds only what [`SunSweep::margin`] reads: a sun at `altitude` degrees
    /// with a disc of `radius` degrees.
    fn disc(altitude: f64, radius: f64) -> SunSweep {
        let (a, r) = (altitude.to_radians(), radius.to_radians());
        let none = || Swept::open(0, 0);
        SunSweep {
            cols: 0,
            rows: 0,
            lines: None,
            low: none(),
            high: None,
            altitude: a,
            slopes: ((a - r).tan(), (a + r).tan()),
            climb_per_spacing: 10.0,
            margins: Vec::new(),
        }
    }

    /// A vertex whose horizon is the highest of ridges `(height above it, distance)`, as the
    /// sweeps see it: at each ray, the ridge that stands highest above the ray.
    fn corner(h: &SunSweep, ridges: &[(f64, f64)]) -> DiscCorner {
        let along = |t: f64| {
            let (f, d) = ridges.iter().map(|(z, d)| (z - d * t, *d)).fold(
                (f64::NEG_INFINITY, 0.0),
                |a, b| if b.0 > a.0 { b } else { a },
            );
            (-f, d)
        };
        let ((low, low_reach), (high, high_reach)) = (along(h.slopes.0), along(h.slopes.1));
        DiscCorner {
            low,
            low_reach,
            high,
            high_reach,
        }
    }

    #[test]
    fn one_ridge_gives_the_margin_exactly_and_two_ridges_bound_it() {
        let h = disc(30.0, 3.0);
        // A wall 100 m up at 170 m: its top stands at atan(100 / 170) = 30.47 degrees.
        let m = h.margin(corner(&h, &[(100.0, 170.0)]), 0.0);
        let exact = h.altitude - (100.0f64 / 170.0).atan();
        for v in [m.estimate, m.least, m.most] {
            assert!((v - exact).abs() < 1e-9, "{m:?} against {exact}");
        }
        // A far ridge sets the shadow height along the lowest ray, a near one, higher in the
        // sky (31 degrees), along the highest: the bounds hold the true margin between them.
        let ridges = [(6.0, 10.0), (1000.0, 1732.0)];
        let m = h.margin(corner(&h, &ridges), 0.0);
        let horizon = ridges
            .iter()
            .map(|(z, d)| (z / d).atan())
            .fold(f64::MIN, f64::max);
        let exact = h.altitude - horizon;
        assert!(
            m.least <= exact + 1e-12 && exact <= m.most + 1e-12,
            "{m:?} against {exact}"
        );
        assert!((m.estimate - exact).abs() < 1e-9, "{m:?} against {exact}");
        // A tolerance widens the bounds.
        let loose = h.margin(corner(&h, &[(100.0, 170.0)]), 1.0);
        assert!(loose.least < loose.estimate && loose.estimate < loose.most);
    }

    /// The margins kept per vertex are each cell's corners' own, whichever way the lines
    /// run (a sun nearer east or west sweeps by columns, one nearer north or south by rows,
    /// each ordering the vertices its own way), read first or again, and a point sun keeps
    /// none.
    #[test]
    fn the_margins_kept_are_those_of_each_cell_s_corners() {
        use crate::accel::sun_sweep::lines::LineOrder;
        use crate::accel::sun_sweep::mesh::SweepGrid;
        use crate::dem::Dem;
        use crate::pipeline::{mesh::Mesh, surface::Surface};
        use glam::DVec3;

        let (w, h) = (23, 17);
        let heights = (0..w * h)
            .map(|i| ((i % w) as f32 * 0.9).sin() * 30.0 + ((i / w) as f32 * 0.6).cos() * 25.0)
            .collect();
        let dem = Dem::from_heights(w, h, heights, [10.0, 12.0]);
        let mesh = Mesh::build(&Surface::fit(&dem), 1.0, 1.0).unwrap();
        let mut orders = Vec::new();
        for azimuth in [20.0f64, 100.0, 200.0, 290.0] {
            let (a, alt) = (azimuth.to_radians(), 25.0f64.to_radians());
            let sun = DVec3::new(a.sin() * alt.cos(), a.cos() * alt.cos(), alt.sin());
            let order = LineOrder::of(&mesh, sun);
            orders.push(order.columns);
            let grid = SweepGrid::of_mesh(&mesh, order);
            let swept = SunSweep::sweep_mesh(&mesh, &grid, sun, 0.5f64.to_radians(), None);
            let at = |i, j| CellPosition {
                i,
                j,
                fu: 0.5,
                fv: 0.5,
            };
            let mut partly = 0;
            for (i, j) in (0..w - 1).flat_map(|i| (0..h - 1).map(move |j| (i, j))) {
                let cell = at(i, j);
                let corners = swept.disc_corners(cell).unwrap();
                let kept = corners.map(|c| swept.margin_estimate(c) as f32 as f64);
                for _ in 0..2 {
                    assert_eq!(
                        swept.margin_estimates(cell),
                        Some(kept),
                        "{azimuth}: {i}, {j}"
                    );
                }
                partly += kept.iter().any(|m| m.abs() < 0.3) as usize;
            }
            assert!(partly > 0, "{azimuth}: no cell near a shadow's edge");
            let point = SunSweep::sweep_mesh(&mesh, &grid, sun, 0.0, None);
            assert!(point.margin_estimates(at(0, 0)).is_none());
        }
        assert_eq!(
            orders,
            [false, true, false, true],
            "rows, then columns, by turns"
        );
    }

    #[test]
    fn the_disc_share_runs_from_none_to_all_across_its_diameter() {
        assert_eq!(disc_share(-0.01, 0.01), 0.0);
        assert_eq!(disc_share(0.0, 0.01), 0.5);
        assert_eq!(disc_share(0.01, 0.01), 1.0);
        assert!((disc_share(0.005, 0.01) - 0.8045).abs() < 1e-3);
        assert_eq!(disc_share(1e-9, 0.0), 1.0);
        assert_eq!(disc_share(0.0, 0.0), 0.0);
    }
}
