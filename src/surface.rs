//! The DEM fitted by a uniform bicubic B-spline that interpolates every sample (the paper's
//! theta(u, w) = sum B_ij N_i(u) N_j(w)).
//!
//! The control net comes from the standard recursive B-spline prefilter (Unser 1991) with
//! the pole sqrt(3) - 2, one causal and one anti-causal pass per row and per column. Beyond
//! the grid the samples are continued point-symmetrically about the edge sample
//! (`s[-k] = 2 s[0] - s[k]`), so the surface keeps its slope across the border and reproduces
//! planes exactly; the net keeps one coefficient beyond each edge, all that evaluation inside
//! the grid needs. Parameters are in samples: u along a row (east), v down the columns
//! (south); sample (col, row) sits at (u, v) = (col, row).

use rayon::prelude::*;

use crate::dem::Dem;

const POLE: f64 = -0.267_949_192_431_122_7; // sqrt(3) - 2

impl crate::stage::Bytes for Surface {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.control)
    }
}

/// An interpolating bicubic B-spline over a DEM's (void-filled) heights.
#[derive(Clone, Debug)]
pub struct Surface {
    width: usize,
    height: usize,
    control: Vec<f32>,
    /// Metres between samples: [x, y], copied from the DEM.
    pub cell_size: [f64; 2],
}

/// Height and its partial derivatives per sample step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SurfacePoint {
    pub height: f64,
    pub d_du: f64,
    pub d_dv: f64,
}

impl Surface {
    pub fn fit(dem: &Dem) -> Surface {
        let (w, h) = (dem.width, dem.height);
        if w == 0 || h == 0 {
            return Surface {
                width: w,
                height: h,
                control: Vec::new(),
                cell_size: dem.cell_size,
            };
        }
        // Each pass runs LANES lines side by side (see `coefficients`), read into a buffer of
        // its own, and writes the net in place: a second grid beside it took a third of a
        // large DEM's peak memory. Columns first: w columns of h samples become h + 2
        // coefficients each, a block of columns per task, a batch of blocks at a time,
        // each batch copied into the net's first w columns.
        const LANES: usize = 16;
        const BATCH: usize = 64;
        let mut control = vec![0f32; (w + 2) * (h + 2)];
        let blocks: Vec<_> = (0..w)
            .step_by(LANES)
            .map(|c| c..(c + LANES).min(w))
            .collect();
        for batch in blocks.chunks(BATCH) {
            let made: Vec<Vec<f32>> = batch
                .par_iter()
                .map(|columns| {
                    let lanes = columns.len();
                    let mut line = vec![0f64; (h + 2 * PADDING) * lanes];
                    let samples =
                        line[PADDING * lanes..(PADDING + h) * lanes].chunks_exact_mut(lanes);
                    for (r, to) in samples.enumerate() {
                        let from = &dem.heights[r * w + columns.start..r * w + columns.end];
                        to.iter_mut().zip(from).for_each(|(t, f)| *t = *f as f64);
                    }
                    let mut block = vec![0f32; (h + 2) * lanes];
                    coefficients(&mut line, lanes, &mut block);
                    block
                })
                .collect();
            control
                .par_chunks_mut(w + 2)
                .enumerate()
                .for_each(|(r, row)| {
                    for (columns, block) in batch.iter().zip(&made) {
                        let lanes = columns.len();
                        row[columns.clone()].copy_from_slice(&block[r * lanes..(r + 1) * lanes]);
                    }
                });
        }
        // Then the h + 2 rows of w values become the net's rows of w + 2 coefficients.
        control.par_chunks_mut((w + 2) * LANES).for_each_init(
            || {
                (
                    vec![0f64; (w + 2 * PADDING) * LANES],
                    vec![0f32; (w + 2) * LANES],
                )
            },
            |(line, out), rows| {
                let lanes = rows.len() / (w + 2);
                let line = &mut line[..(w + 2 * PADDING) * lanes];
                let out = &mut out[..(w + 2) * lanes];
                for (i, row) in rows.chunks_exact(w + 2).enumerate() {
                    for (k, v) in row[..w].iter().enumerate() {
                        line[(PADDING + k) * lanes + i] = *v as f64;
                    }
                }
                coefficients(line, lanes, out);
                for (i, row) in rows.chunks_exact_mut(w + 2).enumerate() {
                    row.iter_mut()
                        .zip(out[i..].iter().step_by(lanes))
                        .for_each(|(r, o)| *r = *o);
                }
            },
        );
        Surface {
            width: w,
            height: h,
            control,
            cell_size: dem.cell_size,
        }
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// The height and its derivatives at (u, v) in sample coordinates (clamped to the grid).
    pub fn eval(&self, u: f64, v: f64) -> SurfacePoint {
        if self.width == 0 || self.height == 0 {
            return SurfacePoint {
                height: 0.0,
                d_du: 0.0,
                d_dv: 0.0,
            };
        }
        let u = if u.is_finite() {
            u.clamp(0.0, (self.width - 1) as f64)
        } else {
            0.0
        };
        let v = if v.is_finite() {
            v.clamp(0.0, (self.height - 1) as f64)
        } else {
            0.0
        };
        // The net has one coefficient beyond each edge (sample k's is stored at k + 1), and
        // the last interval is evaluated from its left end so that sample k + 2 stays inside.
        // Both are clamped to zero or more, where truncation is the floor.
        let iu = (u as usize).min(self.width.saturating_sub(2));
        let iv = (v as usize).min(self.height.saturating_sub(2));
        let (bu, du) = basis(u - iu as f64);
        let (bv, dv) = basis(v - iv as f64);
        let stride = self.width + 2;
        let mut p = SurfacePoint {
            height: 0.0,
            d_du: 0.0,
            d_dv: 0.0,
        };
        for (j, (bvj, dvj)) in bv.iter().zip(&dv).enumerate() {
            let row = (iv + j).min(self.height + 1) * stride;
            let (mut s, mut su) = (0.0, 0.0);
            for (i, (bui, dui)) in bu.iter().zip(&du).enumerate() {
                let c = self.control[row + (iu + i).min(self.width + 1)] as f64;
                s += bui * c;
                su += dui * c;
            }
            p.height += bvj * s;
            p.d_du += bvj * su;
            p.d_dv += dvj * s;
        }
        p
    }

    /// The surface's heights on a `cols` x `rows` grid (both at least 2) spanning the same
    /// first to last sample, row-major: a resampling of the DEM through its spline.
    pub fn heights_on(&self, cols: usize, rows: usize) -> Vec<f32> {
        let grid = self.grid(cols, rows);
        let mut out = vec![0f32; cols * rows];
        out.par_chunks_mut(cols.max(1)).enumerate().for_each_init(
            || (Vec::new(), vec![SurfacePoint::default(); cols]),
            |(scratch, points), (j, row)| {
                grid.row(j, false, scratch, points);
                for (o, p) in row.iter_mut().zip(points.iter()) {
                    *o = p.height as f32;
                }
            },
        );
        out
    }

    /// The surface on a `cols` x `rows` grid (both at least 2) spanning the same first to
    /// last sample, a row at a time ([`Grid::row`]).
    pub fn grid(&self, cols: usize, rows: usize) -> Grid<'_> {
        // An axis's output positions: the interval each falls in and its four weights.
        let taps = |n: usize, samples: usize| -> Vec<Tap> {
            (0..n)
                .map(|k| {
                    let x = k as f64 * (samples.max(1) - 1) as f64 / (n - 1).max(1) as f64;
                    let first = (x as usize).min(samples.saturating_sub(2));
                    let (weights, slopes) = basis(x - first as f64);
                    Tap {
                        first,
                        weights,
                        slopes,
                    }
                })
                .collect()
        };
        Grid {
            surface: self,
            across: taps(cols, self.width),
            down: taps(rows, self.height),
        }
    }

    /// The ground gradient (dh/dx east, dh/dy north, in metres per metre) of a point.
    pub fn gradient(&self, p: &SurfacePoint) -> [f64; 2] {
        let per_metre = |d: f64, cell: f64| if cell > 0.0 { d / cell } else { 0.0 };
        [
            per_metre(p.d_du, self.cell_size[0]),
            -per_metre(p.d_dv, self.cell_size[1]),
        ]
    }

    /// Height and ground gradient (dh/dx east, dh/dy north, in metres per metre) at (u, v).
    pub fn height_and_gradient(&self, u: f64, v: f64) -> (f64, [f64; 2]) {
        let p = self.eval(u, v);
        (p.height, self.gradient(&p))
    }
}

/// One output position along an axis of a [`Grid`]: the first of the four net coefficients it
/// reads, their weights and the weights' derivatives.
struct Tap {
    first: usize,
    weights: [f64; 4],
    slopes: [f64; 4],
}

/// A [`Surface`] sampled on a regular grid, separably: each output row first combines four
/// rows of the net (and their derivatives across the rows), then each point four of those
/// values, so a point costs four products for its height and eight more for its derivatives,
/// rather than sixteen and thirty-two.
pub struct Grid<'a> {
    surface: &'a Surface,
    across: Vec<Tap>,
    down: Vec<Tap>,
}

impl Grid<'_> {
    /// Row `j`'s points into `out` (one per column): heights, and derivatives where
    /// `derivatives` (zero otherwise); `scratch` keeps its memory between calls.
    pub fn row(
        &self,
        j: usize,
        derivatives: bool,
        scratch: &mut Vec<f64>,
        out: &mut [SurfacePoint],
    ) {
        let s = self.surface;
        let (w, h, stride) = (s.width, s.height, s.width + 2);
        if s.control.is_empty() {
            out.fill(SurfacePoint::default());
            return;
        }
        let tap = &self.down[j];
        scratch.clear();
        scratch.resize(2 * stride, 0.0);
        let (line, line_dv) = scratch.split_at_mut(stride);
        for r in 0..4 {
            let net = &s.control[(tap.first + r).min(h + 1) * stride..][..stride];
            let (b, d) = (tap.weights[r], tap.slopes[r]);
            for ((l, ldv), c) in line.iter_mut().zip(line_dv.iter_mut()).zip(net) {
                *l += b * *c as f64;
                *ldv += d * *c as f64;
            }
        }
        for (o, t) in out.iter_mut().zip(&self.across) {
            let at = |i: usize| (t.first + i).min(w + 1);
            let mut p = SurfacePoint::default();
            for i in 0..4 {
                p.height += t.weights[i] * line[at(i)];
            }
            if derivatives {
                for i in 0..4 {
                    p.d_du += t.slopes[i] * line[at(i)];
                    p.d_dv += t.weights[i] * line_dv[at(i)];
                }
            }
            *o = p;
        }
    }
}

/// The four cubic B-spline weights and their derivatives for the samples at
/// floor(u) - 1 ..= floor(u) + 2, where t = u - floor(u).
fn basis(t: f64) -> ([f64; 4], [f64; 4]) {
    let s = 1.0 - t;
    let (t2, t3) = (t * t, t * t * t);
    (
        [
            s * s * s / 6.0,
            (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
            (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0,
            t3 / 6.0,
        ],
        [
            -0.5 * s * s,
            1.5 * t2 - 2.0 * t,
            -1.5 * t2 + t + 0.5,
            0.5 * t2,
        ],
    )
}

/// Samples continued beyond each end before filtering: z^PADDING < 1e-9, so the far ends'
/// boundary conditions do not reach the kept coefficients.
const PADDING: usize = 16;

/// The coefficients of `lanes` lines of n samples each into `out`, with one more beyond each
/// end: (n + 2) x lanes values. The lines are interleaved (sample k of line l at `k * lanes +
/// l`, in `out` alike) and held in `line` at rows `PADDING..PADDING + n`, whose padding this
/// fills. Running the lines side by side lets each step of the recursions work on a row of
/// lanes at once, where one line alone waits on its previous value at every step.
fn coefficients(line: &mut [f64], lanes: usize, out: &mut [f32]) {
    let n = line.len() / lanes - 2 * PADDING;
    for l in 0..lanes {
        let at = |k: usize| PADDING * lanes + k * lanes + l;
        // Point-symmetric about the edge sample; lines too short for that continue linearly.
        for (edge, inward) in [(0, 1isize), (n - 1, -1)] {
            let s0 = line[at(edge)];
            let step = if n >= 2 {
                line[at((edge as isize + inward) as usize)] - s0
            } else {
                0.0
            };
            for k in 1..=PADDING {
                let outward = (at(edge) as isize - inward * (k * lanes) as isize) as usize;
                line[outward] = if n > PADDING {
                    2.0 * s0 - line[at((edge as isize + inward * k as isize) as usize)]
                } else {
                    s0 - step * k as f64
                };
            }
        }
    }
    prefilter(line, lanes);
    let kept = &line[(PADDING - 1) * lanes..(PADDING + n + 1) * lanes];
    out.iter_mut().zip(kept).for_each(|(o, c)| *o = *c as f32);
}

/// Turns samples into cubic B-spline coefficients in place, with mirror boundaries: `lanes`
/// lines interleaved as in [`coefficients`].
fn prefilter(c: &mut [f64], lanes: usize) {
    let n = c.len() / lanes;
    if n < 2 {
        return;
    }
    let z = POLE;
    let lambda = (1.0 - z) * (1.0 - 1.0 / z);
    c.iter_mut().for_each(|v| *v *= lambda);
    for l in 0..lanes {
        c[l] = initial_causal(c, lanes, l, z);
    }
    for k in 1..n {
        let (before, here) = c[(k - 1) * lanes..(k + 1) * lanes].split_at_mut(lanes);
        here.iter_mut()
            .zip(before.iter())
            .for_each(|(h, b)| *h += z * b);
    }
    let (before, last) = c[(n - 2) * lanes..n * lanes].split_at_mut(lanes);
    last.iter_mut()
        .zip(before.iter())
        .for_each(|(v, b)| *v = (z / (z * z - 1.0)) * (z * b + *v));
    for k in (0..n - 1).rev() {
        let (here, after) = c[k * lanes..(k + 2) * lanes].split_at_mut(lanes);
        here.iter_mut()
            .zip(after.iter())
            .for_each(|(h, a)| *h = z * (a - *h));
    }
}

/// The causal recursion's first value for line `lane` of `lanes` interleaved in `c`.
fn initial_causal(c: &[f64], lanes: usize, lane: usize, z: f64) -> f64 {
    let n = c.len() / lanes;
    let v = |k: usize| c[k * lanes + lane];
    // z^horizon < 1e-16: the rest of the sum cannot change an f64.
    let horizon = (f64::EPSILON.ln() / z.abs().ln()).ceil() as usize;
    if horizon < n {
        let (mut zn, mut sum) = (z, v(0));
        for k in 1..horizon {
            sum += zn * v(k);
            zn *= z;
        }
        sum
    } else {
        let iz = 1.0 / z;
        let mut zn = z;
        let mut z2n = z.powi(n as i32 - 1);
        let mut sum = v(0) + z2n * v(n - 1);
        z2n = z2n * z2n * iz;
        for k in 1..n - 1 {
            sum += (zn + z2n) * v(k);
            zn *= z;
            z2n *= iz;
        }
        sum / (1.0 - zn * zn)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dem(w: usize, h: usize, f: impl Fn(usize, usize) -> f32) -> Dem {
        let heights = (0..w * h).map(|i| f(i % w, i / w)).collect();
        Dem::from_heights(w, h, heights, [10.0, 10.0])
    }

    #[test]
    fn passes_through_every_sample() {
        for (w, h) in [(2, 2), (3, 5), (17, 11), (64, 40)] {
            let d = dem(w, h, |c, r| ((c * 7919 + r * 104_729) % 1000) as f32 * 0.37);
            let s = Surface::fit(&d);
            for r in 0..h {
                for c in 0..w {
                    let got = s.eval(c as f64, r as f64).height;
                    assert!(
                        (got - d.at(c, r) as f64).abs() < 1e-3,
                        "{w}x{h} ({c},{r}): {got}"
                    );
                }
            }
        }
    }

    #[test]
    fn resampled_on_a_grid_it_passes_through_the_samples_and_keeps_a_plane() {
        let wavy = dem(9, 7, |c, r| ((c * 7 + r * 3) % 5) as f32 * 10.0);
        let s = Surface::fit(&wavy);
        let same = s.heights_on(9, 7);
        for (a, b) in same.iter().zip(&wavy.heights) {
            assert!((a - b).abs() < 1e-3, "{a} against the sample {b}");
        }
        // Three times as fine, everywhere as eval has it.
        let fine = s.heights_on(25, 19);
        for (k, h) in fine.iter().enumerate() {
            let (u, v) = ((k % 25) as f64 / 3.0, (k / 25) as f64 / 3.0);
            assert!((*h as f64 - s.eval(u, v).height).abs() < 1e-3, "({u}, {v})");
        }
        // Its derivatives too, row by row.
        let grid = s.grid(25, 19);
        let (mut scratch, mut points) = (Vec::new(), vec![SurfacePoint::default(); 25]);
        for j in 0..19 {
            grid.row(j, true, &mut scratch, &mut points);
            for (i, p) in points.iter().enumerate() {
                let exact = s.eval(i as f64 / 3.0, j as f64 / 3.0);
                for (a, b) in [
                    (p.height, exact.height),
                    (p.d_du, exact.d_du),
                    (p.d_dv, exact.d_dv),
                ] {
                    assert!((a - b).abs() < 1e-3, "({i}, {j}): {a} against {b}");
                }
            }
        }
        let plane = Surface::fit(&dem(6, 5, |c, r| 2.0 * c as f32 - 3.0 * r as f32 + 100.0));
        for (k, h) in plane.heights_on(11, 9).iter().enumerate() {
            let (u, v) = ((k % 11) as f32 / 2.0, (k / 11) as f32 / 2.0);
            assert!((h - (2.0 * u - 3.0 * v + 100.0)).abs() < 1e-3);
        }
    }

    #[test]
    fn reproduces_a_plane_and_its_slope_exactly() {
        let d = dem(20, 15, |c, r| 3.0 * c as f32 - 2.0 * r as f32 + 100.0);
        let s = Surface::fit(&d);
        for (u, v) in [
            (0.0, 0.0),
            (3.3, 4.7),
            (10.5, 2.25),
            (15.9, 12.1),
            (19.0, 14.0),
            (0.2, 13.9),
        ] {
            let p = s.eval(u, v);
            assert!((p.height - (3.0 * u - 2.0 * v + 100.0)).abs() < 1e-3);
            assert!((p.d_du - 3.0).abs() < 1e-3 && (p.d_dv + 2.0).abs() < 1e-3);
            let (_, g) = s.height_and_gradient(u, v);
            assert!((g[0] - 0.3).abs() < 1e-4 && (g[1] - 0.2).abs() < 1e-4);
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let d = dem(30, 30, |c, r| {
            (c as f32 * 0.4).sin() * 50.0 + (r as f32 * 0.3).cos() * 30.0
        });
        let s = Surface::fit(&d);
        let e = 1e-5;
        for (u, v) in [(5.3, 7.1), (12.8, 20.4)] {
            let p = s.eval(u, v);
            let du = (s.eval(u + e, v).height - s.eval(u - e, v).height) / (2.0 * e);
            let dv = (s.eval(u, v + e).height - s.eval(u, v - e).height) / (2.0 * e);
            assert!((p.d_du - du).abs() < 1e-4 && (p.d_dv - dv).abs() < 1e-4);
        }
    }
}
