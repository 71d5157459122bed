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
#[derive(Clone, Copy, Debug, PartialEq)]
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
        // Rows first: h lines of w samples become h lines of w + 2 coefficients.
        let mut rows = vec![0f32; (w + 2) * h];
        rows.par_chunks_mut(w + 2).enumerate().for_each(|(r, out)| {
            let line: Vec<f64> = dem.heights[r * w..(r + 1) * w]
                .iter()
                .map(|v| *v as f64)
                .collect();
            out.iter_mut()
                .zip(coefficients(&line))
                .for_each(|(o, c)| *o = c as f32);
        });
        // Then columns, a block of them per task. A block's rows are read contiguously into a
        // buffer of its own, and its coefficients kept row by row, in f32 as they are stored:
        // strided reads of the whole grid, and all its columns held in f64 at once, took most
        // of the fit's time and twice the grid's memory on a DEM of 4 x 10^8 cells.
        const BLOCK: usize = 16;
        let blocks: Vec<Vec<f32>> = (0..(w + 2).div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let columns = b * BLOCK..((b + 1) * BLOCK).min(w + 2);
                let k_count = columns.len();
                let mut gathered = vec![0f64; h * k_count];
                for (r, to) in gathered.chunks_exact_mut(k_count).enumerate() {
                    let from = &rows[r * (w + 2) + columns.start..r * (w + 2) + columns.end];
                    to.iter_mut().zip(from).for_each(|(t, f)| *t = *f as f64);
                }
                let mut block = vec![0f32; (h + 2) * k_count];
                let mut line = vec![0f64; h];
                for k in 0..k_count {
                    line.iter_mut()
                        .zip(gathered.iter().skip(k).step_by(k_count))
                        .for_each(|(l, g)| *l = *g);
                    for (r, c) in coefficients(&line).into_iter().enumerate() {
                        block[r * k_count + k] = c as f32;
                    }
                }
                block
            })
            .collect();
        drop(rows);
        let mut control = vec![0f32; (w + 2) * (h + 2)];
        control
            .par_chunks_mut(w + 2)
            .enumerate()
            .for_each(|(r, row)| {
                for (b, block) in blocks.iter().enumerate() {
                    let k_count = ((b + 1) * BLOCK).min(w + 2) - b * BLOCK;
                    row[b * BLOCK..b * BLOCK + k_count]
                        .copy_from_slice(&block[r * k_count..(r + 1) * k_count]);
                }
            });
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

    /// Height and ground gradient (dh/dx east, dh/dy north, in metres per metre) at (u, v).
    pub fn height_and_gradient(&self, u: f64, v: f64) -> (f64, [f64; 2]) {
        let p = self.eval(u, v);
        let gx = if self.cell_size[0] > 0.0 {
            p.d_du / self.cell_size[0]
        } else {
            0.0
        };
        let gy = if self.cell_size[1] > 0.0 {
            -p.d_dv / self.cell_size[1]
        } else {
            0.0
        };
        (p.height, [gx, gy])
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

/// The coefficients of one line of n samples, with one more beyond each end (n + 2 values).
fn coefficients(samples: &[f64]) -> Vec<f64> {
    let n = samples.len();
    let outside = |k: isize| -> f64 {
        // Point-symmetric about the edge sample; lines too short for that continue linearly.
        let (edge, inward, k) = if k < 0 {
            (0, 1, (-k) as usize)
        } else {
            (n - 1, -1, k as usize - (n - 1))
        };
        let s0 = samples[edge];
        if n > PADDING {
            2.0 * s0 - samples[(edge as isize + inward * k as isize) as usize]
        } else if n >= 2 {
            s0 - (samples[(edge as isize + inward) as usize] - s0) * k as f64
        } else {
            s0
        }
    };
    let mut line: Vec<f64> = (-(PADDING as isize)..(n + PADDING) as isize)
        .map(|k| {
            if k >= 0 && (k as usize) < n {
                samples[k as usize]
            } else {
                outside(k)
            }
        })
        .collect();
    prefilter(&mut line);
    line[PADDING - 1..PADDING + n + 1].to_vec()
}

/// Turns samples into cubic B-spline coefficients in place, with mirror boundaries.
fn prefilter(c: &mut [f64]) {
    let n = c.len();
    if n < 2 {
        return;
    }
    let z = POLE;
    let lambda = (1.0 - z) * (1.0 - 1.0 / z);
    c.iter_mut().for_each(|v| *v *= lambda);
    c[0] = initial_causal(c, z);
    for k in 1..n {
        c[k] += z * c[k - 1];
    }
    c[n - 1] = (z / (z * z - 1.0)) * (z * c[n - 2] + c[n - 1]);
    for k in (0..n - 1).rev() {
        c[k] = z * (c[k + 1] - c[k]);
    }
}

fn initial_causal(c: &[f64], z: f64) -> f64 {
    let n = c.len();
    // z^horizon < 1e-16: the rest of the sum cannot change an f64.
    let horizon = (f64::EPSILON.ln() / z.abs().ln()).ceil() as usize;
    if horizon < n {
        let (mut zn, mut sum) = (z, c[0]);
        for v in &c[1..horizon] {
            sum += zn * v;
            zn *= z;
        }
        sum
    } else {
        let iz = 1.0 / z;
        let mut zn = z;
        let mut z2n = z.powi(n as i32 - 1);
        let mut sum = c[0] + z2n * c[n - 1];
        z2n = z2n * z2n * iz;
        for v in &c[1..n - 1] {
            sum += (zn + z2n) * v;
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
