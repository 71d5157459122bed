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

use std::sync::Arc;

use half::f16;
use rayon::prelude::*;

use crate::dem::Dem;

const POLE: f64 = -0.267_949_192_431_122_7; // sqrt(3) - 2

impl crate::stage::Bytes for Surface {
    fn bytes(&self) -> usize {
        match &self.net {
            Net::Full(control) => crate::stage::bytes_of(control),
            // The samples it reads are the DEM's, counted there.
            Net::OverSamples { residual, .. } => crate::stage::bytes_of(residual),
        }
    }
}

/// An interpolating bicubic B-spline over a DEM's (void-filled) heights.
#[derive(Clone, Debug)]
pub struct Surface {
    width: usize,
    height: usize,
    net: Net,
    /// Metres between samples: [x, y], copied from the DEM.
    pub cell_size: [f64; 2],
}

/// The control net, (width + 2) x (height + 2) coefficients.
#[derive(Clone, Debug)]
enum Net {
    /// Every coefficient in f32.
    Full(Vec<f32>),
    /// Each coefficient as its difference from the sample it sits on ([`predicted`]), in
    /// half precision: half the memory of a net in f32, which on a large DEM is the largest
    /// grid after the heights. The difference is about a sixth of the samples' second
    /// differences, a few metres on most terrain. Those of [`EXACT_FROM`] metres or more
    /// (cliffs, spikes) are NaN there and kept in `exact` instead, whole and in f32, so that
    /// half precision's rounding stays under 8 mm.
    OverSamples {
        dem: Arc<Dem>,
        residual: Vec<f16>,
        /// (index in the net, coefficient), by index.
        exact: Vec<(usize, f32)>,
    },
}

/// The smallest difference from its sample that a net over the samples keeps whole: half
/// precision rounds below it by at most 2^-11 of 32 m.
const EXACT_FROM: f64 = 32.0;

/// DEMs of this many samples or more get a net over their samples ([`Surface::fit_shared`]):
/// 8192^2, where a net in f32 takes 256 MB.
pub const COMPACT_FROM_SAMPLES: usize = 1 << 26;

/// Each band of the fit holds about this many bytes of coefficients at a time.
const BAND_BYTES: usize = 64 << 20;

/// Height and its partial derivatives per sample step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SurfacePoint {
    pub height: f64,
    pub d_du: f64,
    pub d_dv: f64,
}

impl Surface {
    /// The surface with its net in f32.
    pub fn fit(dem: &Dem) -> Surface {
        let (w, h) = (dem.width, dem.height);
        let mut control = vec![0f32; (w + 2) * (h + 2)];
        fit_bands(dem, band_rows(dem), |first, rows| {
            control[first * (w + 2)..][..rows.len()].copy_from_slice(rows);
            true
        });
        Surface {
            width: w,
            height: h,
            net: Net::Full(control),
            cell_size: dem.cell_size,
        }
    }

    /// The surface a renderer keeps: over a DEM of [`COMPACT_FROM_SAMPLES`] or more, its net
    /// held over the samples ([`Surface::fit_over_samples`]), otherwise in f32.
    pub fn fit_shared(dem: &Arc<Dem>) -> Surface {
        if dem.width * dem.height >= COMPACT_FROM_SAMPLES {
            Surface::fit_over_samples(dem)
        } else {
            Surface::fit(dem)
        }
    }

    /// The surface with each coefficient held as its difference from the sample under it, in
    /// half precision where that difference is under [`EXACT_FROM`] metres; in f32 where so
    /// many differences are larger that holding them whole would take more memory.
    pub fn fit_over_samples(dem: &Arc<Dem>) -> Surface {
        let (w, h) = (dem.width, dem.height);
        let mut residual = vec![f16::ZERO; (w + 2) * (h + 2)];
        let mut exact = Vec::new();
        // On terrain rough everywhere the coefficients kept whole would outgrow what half
        // precision saves: the net in f32 is smaller then, and the fit stops to make it.
        let outgrown = |exact: &Vec<(usize, f32)>, residual: &Vec<f16>| {
            std::mem::size_of_val(exact.as_slice()) >= std::mem::size_of_val(residual.as_slice())
        };
        fit_bands(dem, band_rows(dem), |first, rows| {
            let out = &mut residual[first * (w + 2)..][..rows.len()];
            let kept: Vec<Vec<(usize, f32)>> = out
                .par_chunks_mut(w + 2)
                .zip(rows.par_chunks(w + 2))
                .enumerate()
                .map_init(
                    || vec![0f64; w + 2],
                    |predicted, (k, (out, row))| {
                        let start = (first + k) * (w + 2);
                        predicted_row(dem, first + k, predicted);
                        let mut kept = Vec::new();
                        for (i, ((o, c), p)) in out.iter_mut().zip(row).zip(&*predicted).enumerate()
                        {
                            let difference = *c as f64 - p;
                            *o = if difference.abs() < EXACT_FROM {
                                f16::from_f64(difference)
                            } else {
                                kept.push((start + i, *c));
                                f16::NAN
                            };
                        }
                        kept
                    },
                )
                .collect();
            exact.extend(kept.into_iter().flatten());
            !outgrown(&exact, &residual)
        });
        if outgrown(&exact, &residual) {
            return Surface::fit(dem);
        }
        Surface {
            width: w,
            height: h,
            net: Net::OverSamples {
                dem: dem.clone(),
                residual,
                exact,
            },
            cell_size: dem.cell_size,
        }
    }

    /// The largest error the net's storage adds to a coefficient, in metres: f32 rounding,
    /// and half precision's rounding of the largest difference held in it.
    pub fn coefficient_error_bound(&self) -> f64 {
        let largest = |values: &mut dyn Iterator<Item = f64>| values.fold(0f64, f64::max);
        let f32_rounding = f32::EPSILON as f64 / 2.0;
        match &self.net {
            Net::Full(control) => {
                largest(&mut control.iter().map(|c| c.abs() as f64)) * f32_rounding
            }
            Net::OverSamples {
                residual, exact, ..
            } => {
                let held = residual.iter().filter(|d| !d.is_nan());
                largest(&mut held.map(|d| d.to_f64().abs())) * f16::EPSILON.to_f64() / 2.0
                    + largest(&mut exact.iter().map(|(_, c)| c.abs() as f64)) * f32_rounding
            }
        }
    }

    /// How many coefficients a net over the samples keeps whole (none for a net in f32).
    pub fn coefficients_kept_whole(&self) -> usize {
        match &self.net {
            Net::Full(_) => 0,
            Net::OverSamples { exact, .. } => exact.len(),
        }
    }

    /// The 4 x 4 coefficients from `iu` of net rows from `iv` (clamped to the net), by rows:
    /// straight from the arrays where all are inside, as nearly all are.
    fn patch(&self, iu: usize, iv: usize) -> [[f64; 4]; 4] {
        let (w, h) = (self.width, self.height);
        let mut patch = [[0.0; 4]; 4];
        match &self.net {
            Net::Full(control) if iu + 3 <= w + 1 && iv + 3 <= h + 1 => {
                for (j, row) in patch.iter_mut().enumerate() {
                    let net = &control[self.net_index(iu, iv + j)..][..4];
                    row.iter_mut().zip(net).for_each(|(c, n)| *c = *n as f64);
                }
            }
            // Coefficients on samples: net index k sits on sample k - 1.
            Net::OverSamples { dem, residual, .. }
                if iu >= 1 && iu + 3 <= w && iv >= 1 && iv + 3 <= h =>
            {
                for (j, row) in patch.iter_mut().enumerate() {
                    let net = &residual[self.net_index(iu, iv + j)..][..4];
                    let samples = &dem.heights[self.sample_under(iu, iv + j)..][..4];
                    for (i, (c, (d, z))) in row.iter_mut().zip(net.iter().zip(samples)).enumerate()
                    {
                        *c = if d.is_nan() {
                            self.coefficient(iu + i, iv + j)
                        } else {
                            *z as f64 + d.to_f64()
                        };
                    }
                }
            }
            _ => {
                for (j, row) in patch.iter_mut().enumerate() {
                    for (i, c) in row.iter_mut().enumerate() {
                        *c = self.coefficient((iu + i).min(w + 1), (iv + j).min(h + 1));
                    }
                }
            }
        }
        patch
    }

    /// Where coefficient `i` of net row `j` is stored.
    fn net_index(&self, i: usize, j: usize) -> usize {
        j * (self.width + 2) + i
    }

    /// The sample coefficient (i, j) sits on (both at least 1): net index k sits on sample
    /// k - 1.
    fn sample_under(&self, i: usize, j: usize) -> usize {
        (j - 1) * self.width + i - 1
    }

    /// Coefficient `i` of net row `j`.
    fn coefficient(&self, i: usize, j: usize) -> f64 {
        let k = self.net_index(i, j);
        match &self.net {
            Net::Full(control) => control[k] as f64,
            Net::OverSamples {
                dem,
                residual,
                exact,
            } => match residual[k] {
                d if d.is_nan() => exact
                    .binary_search_by_key(&k, |(at, _)| *at)
                    .map_or(0.0, |found| exact[found].1 as f64),
                d => predicted(dem, i, j) + d.to_f64(),
            },
        }
    }

    /// Net row `j` into `out` (width + 2 values).
    fn net_row(&self, j: usize, out: &mut [f64]) {
        let stride = self.width + 2;
        match &self.net {
            Net::Full(control) => out
                .iter_mut()
                .zip(&control[j * stride..][..stride])
                .for_each(|(o, c)| *o = *c as f64),
            Net::OverSamples {
                dem,
                residual,
                exact,
            } => {
                let start = j * stride;
                predicted_row(dem, j, out);
                out.iter_mut()
                    .zip(&residual[start..][..stride])
                    .for_each(|(o, d)| *o += d.to_f64());
                let first = exact.partition_point(|(at, _)| *at < start);
                for (at, c) in exact[first..]
                    .iter()
                    .take_while(|(at, _)| *at < start + stride)
                {
                    out[at - start] = *c as f64;
                }
            }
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
        let (u, v, iu, iv) = self.patch_at(u, v);
        let (bu, du) = basis(u - iu as f64);
        let (bv, dv) = basis(v - iv as f64);
        let mut p = SurfacePoint {
            height: 0.0,
            d_du: 0.0,
            d_dv: 0.0,
        };
        let patch = self.patch(iu, iv);
        for (row, (bvj, dvj)) in patch.iter().zip(bv.iter().zip(&dv)) {
            let (mut s, mut su) = (0.0, 0.0);
            for (c, (bui, dui)) in row.iter().zip(bu.iter().zip(&du)) {
                s += bui * c;
                su += dui * c;
            }
            p.height += bvj * s;
            p.d_du += bvj * su;
            p.d_dv += dvj * s;
        }
        p
    }

    /// (u, v) clamped to the grid (NaN to 0), and the first net column and row of the 4 x 4
    /// coefficients that weigh there.
    fn patch_at(&self, u: f64, v: f64) -> (f64, f64, usize, usize) {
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
        (u, v, iu, iv)
    }

    /// Asks for what [`Surface::eval`] at (u, v) reads to be brought into the cache
    /// ([`crate::support::prefetch`]): each row of its coefficients, and of the samples under them.
    pub fn prefetch(&self, u: f64, v: f64) {
        if self.width == 0 || self.height == 0 {
            return;
        }
        let (_, _, iu, iv) = self.patch_at(u, v);
        for j in iv..iv + 4 {
            let net = self.net_index(iu, j)..self.net_index(iu + 4, j);
            match &self.net {
                Net::Full(control) => {
                    crate::support::prefetch::run(control.get(net).unwrap_or(&[]))
                }
                Net::OverSamples { dem, residual, .. } => {
                    crate::support::prefetch::run(residual.get(net).unwrap_or(&[]));
                    if iu >= 1 && j >= 1 {
                        let first = self.sample_under(iu, j);
                        crate::support::prefetch::run(
                            dem.heights.get(first..first + 4).unwrap_or(&[]),
                        );
                    }
                }
            }
        }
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

/// Sample rows per band of the fit: about [`BAND_BYTES`] of coefficients, and enough rows
/// for the padding of the next.
fn band_rows(dem: &Dem) -> usize {
    (BAND_BYTES / (4 * (dem.width + 2))).max(2 * PADDING)
}

/// Fits the net a band of `band` sample rows at a time and passes each band's coefficient rows
/// to `emit` with the first net row they fill, so that no second grid sits beside what
/// `emit` keeps; stops where `emit` returns false. The columns' recursions run over the band
/// and PADDING real samples beyond each side that is not the grid's edge, where they settle
/// to within z^PADDING (1e-9) of the whole columns'; the rows' recursions run over whole
/// rows.
fn fit_bands(dem: &Dem, band: usize, mut emit: impl FnMut(usize, &[f32]) -> bool) {
    let (w, h) = (dem.width, dem.height);
    let mut rows = Vec::new();
    let mut start = 0;
    while start < h && w > 0 {
        // A band ending too near the bottom for the padding takes the rest.
        let end = match (start + band).min(h) {
            end if h - end < PADDING => h,
            end => end,
        };
        // Net row r holds sample row r - 1; the first and last bands hold the edge rows too.
        let first = if start == 0 { 0 } else { start + 1 };
        let last = if end == h { h + 2 } else { end + 1 };
        rows.clear();
        rows.resize((last - first) * (w + 2), 0f32);
        band_coefficients(dem, start..end, first - start, &mut rows);
        if !emit(first, &rows) {
            return;
        }
        start = end;
    }
}

/// The net rows of sample rows `samples` into `out`, from the `skip`-th of the band's
/// coefficient rows (the band's own rows and one beyond each end) on.
fn band_coefficients(dem: &Dem, samples: std::ops::Range<usize>, skip: usize, out: &mut [f32]) {
    // Each pass runs LANES lines side by side (see `coefficients`), read into a buffer of its
    // own. Columns first: a block of columns per task, each block's coefficient rows copied
    // into the first w columns of `out`, which the rows' pass then fills in place.
    const LANES: usize = 16;
    let (w, h) = (dem.width, dem.height);
    let n = samples.len();
    let open = [samples.start > 0, samples.end < h];
    let from = samples.start - if open[0] { PADDING } else { 0 };
    let to = samples.end + if open[1] { PADDING } else { 0 };
    let blocks: Vec<_> = (0..w)
        .step_by(LANES)
        .map(|c| c..(c + LANES).min(w))
        .collect();
    let made: Vec<Vec<f32>> = blocks
        .par_iter()
        .map(|columns| {
            let lanes = columns.len();
            let mut line = vec![0f64; (n + 2 * PADDING) * lanes];
            for r in from..to {
                let at = (r + PADDING - samples.start) * lanes;
                let from = &dem.heights[r * w + columns.start..r * w + columns.end];
                line[at..at + lanes]
                    .iter_mut()
                    .zip(from)
                    .for_each(|(t, f)| *t = *f as f64);
            }
            let mut block = vec![0f32; (n + 2) * lanes];
            coefficients(&mut line, lanes, open, &mut block);
            block
        })
        .collect();
    out.par_chunks_mut(w + 2).enumerate().for_each(|(r, row)| {
        for (columns, block) in blocks.iter().zip(&made) {
            let lanes = columns.len();
            row[columns.clone()].copy_from_slice(&block[(skip + r) * lanes..][..lanes]);
        }
    });
    // Then each row of w values becomes a row of w + 2 coefficients.
    out.par_chunks_mut((w + 2) * LANES).for_each_init(
        || {
            (
                vec![0f64; (w + 2 * PADDING) * LANES],
                vec![0f32; (w + 2) * LANES],
            )
        },
        |(line, coefficients_out), rows| {
            let lanes = rows.len() / (w + 2);
            let line = &mut line[..(w + 2 * PADDING) * lanes];
            let made = &mut coefficients_out[..(w + 2) * lanes];
            for (i, row) in rows.chunks_exact(w + 2).enumerate() {
                for (k, v) in row[..w].iter().enumerate() {
                    line[(PADDING + k) * lanes + i] = *v as f64;
                }
            }
            coefficients(line, lanes, [false; 2], made);
            for (i, row) in rows.chunks_exact_mut(w + 2).enumerate() {
                row.iter_mut()
                    .zip(made[i..].iter().step_by(lanes))
                    .for_each(|(r, o)| *r = *o);
            }
        },
    );
}

/// The sample a coefficient sits on (coefficient i of net row j on sample (i - 1, j - 1)),
/// continued beyond the edges as the fit continues the samples: what a net over the samples
/// holds its differences from.
fn predicted(dem: &Dem, i: usize, j: usize) -> f64 {
    let (w, h) = (dem.width, dem.height);
    if (1..=w).contains(&i) && (1..=h).contains(&j) {
        return dem.heights[(j - 1) * w + i - 1] as f64;
    }
    let mut sum = 0.0;
    for (row, along_rows) in continued(j, h) {
        for (col, along_cols) in continued(i, w) {
            sum += along_rows * along_cols * dem.heights[row * w + col] as f64;
        }
    }
    sum
}

/// [`predicted`] for a whole net row (width + 2 values): a row of samples copied, between
/// its two continued ends.
fn predicted_row(dem: &Dem, j: usize, out: &mut [f64]) {
    let w = dem.width;
    if (1..=dem.height).contains(&j) {
        let samples = &dem.heights[(j - 1) * w..][..w];
        out[1..=w]
            .iter_mut()
            .zip(samples)
            .for_each(|(o, s)| *o = *s as f64);
        out[0] = predicted(dem, 0, j);
        out[w + 1] = predicted(dem, w + 1, j);
    } else {
        out.iter_mut()
            .enumerate()
            .for_each(|(i, o)| *o = predicted(dem, i, j));
    }
}

/// Net index k along an axis of n samples as samples and their weights: the sample k - 1
/// itself inside, and beyond an end twice the edge sample less its neighbour (the edge
/// sample alone on an axis of one).
fn continued(k: usize, n: usize) -> [(usize, f64); 2] {
    if k == 0 {
        [(0, 2.0), (1.min(n - 1), -1.0)]
    } else if k > n {
        [(n - 1, 2.0), (n.saturating_sub(2), -1.0)]
    } else {
        [(k - 1, 1.0), (k - 1, 0.0)]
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
        if w == 0 || h == 0 {
            out.fill(SurfacePoint::default());
            return;
        }
        let tap = &self.down[j];
        scratch.clear();
        scratch.resize(3 * stride, 0.0);
        let (line, rest) = scratch.split_at_mut(stride);
        let (line_dv, net) = rest.split_at_mut(stride);
        for r in 0..4 {
            s.net_row((tap.first + r).min(h + 1), net);
            let (b, d) = (tap.weights[r], tap.slopes[r]);
            if derivatives {
                for ((l, ldv), c) in line.iter_mut().zip(line_dv.iter_mut()).zip(net.iter()) {
                    *l += b * *c;
                    *ldv += d * *c;
                }
            } else {
                line.iter_mut()
                    .zip(net.iter())
                    .for_each(|(l, c)| *l += b * *c);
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
/// end: (n + 2) x lanes values. The lines are interleaved (sample k of line l at
/// `k * lanes + l`, in `out` alike) and held in `line` at rows `PADDING..PADDING + n`, whose
/// padding this fills. An end that is `open` is not the line's own: its padding holds the
/// real samples beyond it already, which settle the recursions to within z^PADDING there.
/// Running the lines side by side lets each step of the recursions work on a row of lanes
/// at once, where one line alone waits on its previous value at every step.
fn coefficients(line: &mut [f64], lanes: usize, open: [bool; 2], out: &mut [f32]) {
    let n = line.len() / lanes - 2 * PADDING;
    for l in 0..lanes {
        let at = |k: usize| PADDING * lanes + k * lanes + l;
        // Point-symmetric about the edge sample; lines too short for that continue linearly.
        // An open end's padding holds the samples beyond it already.
        let ends = [(0, 1isize), (n - 1, -1)];
        for (edge, inward) in ends
            .into_iter()
            .zip(open)
            .filter(|(_, o)| !o)
            .map(|(e, _)| e)
        {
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

    /// Rough heights: a hash of the position, hundreds of metres apart from one sample to
    /// the next (far rougher than any terrain, so the net's differences are large).
    fn rough(w: usize, h: usize) -> Dem {
        dem(w, h, |c, r| {
            ((c * 7919 + r * 104_729) % 1000) as f32 * 0.37 + 2000.0
        })
    }

    #[test]
    fn a_net_fitted_in_bands_is_the_whole_columns_net() {
        let d = rough(37, 300);
        let whole = Surface::fit(&d);
        let Net::Full(whole) = &whole.net else {
            unreachable!()
        };
        // Bands of 40 rows: the recursions start again every 40 rows, from 16 real samples.
        let mut banded = vec![f32::NAN; whole.len()];
        let mut bands = 0;
        fit_bands(&d, 40, |first, rows| {
            banded[first * 39..][..rows.len()].copy_from_slice(rows);
            bands += 1;
            true
        });
        assert_eq!(bands, 8, "seven of 40 rows and the last 20");
        for (k, (a, b)) in banded.iter().zip(whole).enumerate() {
            assert!(
                (a - b).abs() < 1e-3,
                "coefficient {k}: {a} banded, {b} whole"
            );
        }
    }

    #[test]
    fn a_net_over_the_samples_evaluates_as_the_net_in_f32_within_its_bound() {
        // Hills, and three spikes of 400 m whose coefficients differ from them by more than
        // 32 m.
        let d = Arc::new(dem(41, 29, |c, r| {
            let hills = 200.0 * (c as f32 * 0.3).sin() * (r as f32 * 0.2).cos();
            let spike = [(5, 7), (20, 14), (39, 27)].contains(&(c, r));
            2000.0 + hills + if spike { 400.0 } else { 0.0 }
        }));
        let (full, compact) = (Surface::fit(&d), Surface::fit_over_samples(&d));
        // Rough enough that some coefficients are kept whole, not all.
        let whole = compact.coefficients_kept_whole();
        assert!(whole > 0 && whole < 43 * 31 / 8, "{whole} kept whole");
        // The basis weights sum to one, and their derivatives' magnitudes to at most two.
        let bound = compact.coefficient_error_bound() + full.coefficient_error_bound();
        assert!(bound > 0.0 && bound < 1.0, "{bound}");
        for k in 0..500 {
            let (u, v) = ((k * 37 % 400) as f64 / 10.0, (k * 53 % 280) as f64 / 10.0);
            let (a, b) = (compact.eval(u, v), full.eval(u, v));
            assert!((a.height - b.height).abs() <= bound, "({u}, {v})");
            assert!((a.d_du - b.d_du).abs() <= 2.0 * bound);
            assert!((a.d_dv - b.d_dv).abs() <= 2.0 * bound);
        }
        let (mut scratch, mut points) = (Vec::new(), vec![SurfacePoint::default(); 81]);
        let grid = compact.grid(81, 57);
        for j in 0..57 {
            grid.row(j, true, &mut scratch, &mut points);
            for (i, p) in points.iter().enumerate() {
                let exact = full.eval(i as f64 / 2.0, j as f64 / 2.0);
                assert!((p.height - exact.height).abs() <= bound, "({i}, {j})");
            }
        }
        // Noise of hundreds of metres a sample: most coefficients would be kept whole, and
        // the net is held in f32 instead.
        let noise = Surface::fit_over_samples(&Arc::new(rough(41, 29)));
        assert!(matches!(noise.net, Net::Full(_)));
        // A plane's net is its samples, continued: no differences at all.
        let plane = Arc::new(dem(9, 7, |c, r| 2.0 * c as f32 - 3.0 * r as f32 + 100.0));
        assert!(Surface::fit_over_samples(&plane).coefficient_error_bound() < 1e-6);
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
