//! The exact reference: a ray tracer over the *same* triangles as the passes.
//!
//! The acceleration structure is a bounding volume hierarchy that follows the mesh's grid:
//! a quadtree whose node at level k covers 2^k x 2^k cells, with the cells' exact x, y extent
//! and the min / max height of its vertices (a maximum mipmap). Building it is one pass per
//! level; a ray visits the children nearest to its origin first and stops at the first hit
//! for shadow rays.

use glam::DVec3;
use rayon::prelude::*;

use crate::camera::Ray;
use crate::mesh::Mesh;

pub struct Bvh {
    /// levels[k][j * width_k + i] = (min z, max z) of node (i, j) at level k.
    levels: Vec<(usize, usize, Vec<[f32; 2]>)>,
    /// Grid-line coordinates: x of vertex column i, y of vertex row j.
    xs: Vec<f64>,
    ys: Vec<f64>,
}

/// A ray's hit: the triangle and the distance along the (unit) ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TraceHit {
    pub triangle: u32,
    pub t: f64,
}

impl Bvh {
    pub fn build(mesh: &Mesh) -> Bvh {
        let (cw, ch) = (mesh.cols.saturating_sub(1), mesh.rows.saturating_sub(1));
        let xs = (0..mesh.cols).map(|i| mesh.positions[i].x as f64).collect();
        let ys = (0..mesh.rows)
            .map(|j| mesh.positions[j * mesh.cols].y as f64)
            .collect();
        let mut levels = Vec::new();
        if cw == 0 || ch == 0 {
            return Bvh { levels, xs, ys };
        }
        let base: Vec<[f32; 2]> = (0..cw * ch)
            .into_par_iter()
            .map(|k| {
                let (i, j) = (k % cw, k / cw);
                let a = j * mesh.cols + i;
                let z = [a, a + 1, a + mesh.cols, a + mesh.cols + 1].map(|v| mesh.positions[v].z);
                [
                    z.iter().copied().fold(f32::INFINITY, f32::min),
                    z.iter().copied().fold(f32::NEG_INFINITY, f32::max),
                ]
            })
            .collect();
        levels.push((cw, ch, base));
        loop {
            let (w, h, prev) = levels.last().expect("the base level exists");
            if *w == 1 && *h == 1 {
                break;
            }
            let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
            let next: Vec<[f32; 2]> = (0..nw * nh)
                .into_par_iter()
                .map(|k| {
                    let (i, j) = (k % nw, k / nw);
                    let mut b = [f32::INFINITY, f32::NEG_INFINITY];
                    for (ci, cj) in [
                        (2 * i, 2 * j),
                        (2 * i + 1, 2 * j),
                        (2 * i, 2 * j + 1),
                        (2 * i + 1, 2 * j + 1),
                    ] {
                        if ci < *w && cj < *h {
                            let c = prev[cj * w + ci];
                            b = [b[0].min(c[0]), b[1].max(c[1])];
                        }
                    }
                    b
                })
                .collect();
            levels.push((nw, nh, next));
        }
        Bvh { levels, xs, ys }
    }

    /// The nearest front-facing hit with t in (t_min, t_max), or with any face if `two_sided`.
    pub fn closest(
        &self,
        mesh: &Mesh,
        ray: &Ray,
        t_min: f64,
        t_max: f64,
        two_sided: bool,
    ) -> Option<TraceHit> {
        let mut best: Option<TraceHit> = None;
        let mut t_max = t_max;
        self.traverse(ray, t_min, &mut t_max, |t, t_lo, t_hi| {
            let hit = intersect(mesh, t, ray, t_lo, *t_hi, two_sided)?;
            *t_hi = hit;
            best = Some(TraceHit {
                triangle: t as u32,
                t: hit,
            });
            Some(false)
        });
        best
    }

    /// Whether any triangle other than `skip` meets the ray with t in (t_min, t_max).
    pub fn occluded(&self, mesh: &Mesh, ray: &Ray, t_min: f64, t_max: f64, skip: u32) -> bool {
        let mut t_max = t_max;
        let mut found = false;
        self.traverse(ray, t_min, &mut t_max, |t, t_lo, t_hi| {
            if t as u32 == skip {
                return None;
            }
            intersect(mesh, t, ray, t_lo, *t_hi, true)?;
            found = true;
            Some(true)
        });
        found
    }

    /// Visits the triangles of every leaf cell the ray's box test passes, nearest node first.
    /// `leaf(triangle, t_min, &mut t_max)` returns Some(true) to stop.
    fn traverse(
        &self,
        ray: &Ray,
        t_min: f64,
        t_max: &mut f64,
        mut leaf: impl FnMut(usize, f64, &mut f64) -> Option<bool>,
    ) {
        let Some(top) = self.levels.len().checked_sub(1) else {
            return;
        };
        let inv = DVec3::new(
            safe_inv(ray.dir.x),
            safe_inv(ray.dir.y),
            safe_inv(ray.dir.z),
        );
        // Columns grow eastward (+x), rows southward (-y): visit the near side first.
        let flip_i = ray.dir.x < 0.0;
        let flip_j = ray.dir.y > 0.0;
        let mut stack: Vec<(usize, usize, usize)> = Vec::with_capacity(4 * self.levels.len());
        stack.push((top, 0, 0));
        let cells_x = self.levels[0].0;
        while let Some((level, i, j)) = stack.pop() {
            let (w, _, ref nodes) = self.levels[level];
            let [z0, z1] = nodes[j * w + i];
            let span = 1usize << level;
            let (c0, r0) = (i * span, j * span);
            let (c1, r1) = (
                ((i + 1) * span).min(cells_x),
                ((j + 1) * span).min(self.levels[0].1),
            );
            let lo = DVec3::new(self.xs[c0], self.ys[r1], z0 as f64);
            let hi = DVec3::new(self.xs[c1], self.ys[r0], z1 as f64);
            if !slab(ray, inv, lo, hi, t_min, *t_max) {
                continue;
            }
            if level == 0 {
                let cell = j * cells_x + i;
                for t in [2 * cell, 2 * cell + 1] {
                    if leaf(t, t_min, t_max) == Some(true) {
                        return;
                    }
                }
                continue;
            }
            let (cw, ch) = (self.levels[level - 1].0, self.levels[level - 1].1);
            // Push far children first so that near ones pop first.
            for k in (0..4).rev() {
                let (di, dj) = (k & 1, k >> 1);
                let ci = 2 * i + if flip_i { 1 - di } else { di };
                let cj = 2 * j + if flip_j { 1 - dj } else { dj };
                if ci < cw && cj < ch {
                    stack.push((level - 1, ci, cj));
                }
            }
        }
    }
}

fn safe_inv(d: f64) -> f64 {
    if d.abs() < 1e-300 {
        1e300_f64.copysign(d)
    } else {
        1.0 / d
    }
}

/// Slab test with a small relative pad, so that rays grazing a box face are not lost.
#[inline]
fn slab(ray: &Ray, inv: DVec3, lo: DVec3, hi: DVec3, t_min: f64, t_max: f64) -> bool {
    let pad = 1e-6 * (hi - lo).abs().max_element().max(1e-3);
    let (lo, hi) = (lo - pad, hi + pad);
    let a = (lo - ray.origin) * inv;
    let b = (hi - ray.origin) * inv;
    let near = a.min(b).max_element().max(t_min);
    let far = a.max(b).min_element().min(t_max);
    near <= far
}

/// Möller-Trumbore in f64: the distance to triangle t if the ray meets it in (t_lo, t_hi).
/// One-sided unless `two_sided`: a front face is one seen from above (counter-clockwise).
#[inline]
pub fn intersect(
    mesh: &Mesh,
    t: usize,
    ray: &Ray,
    t_lo: f64,
    t_hi: f64,
    two_sided: bool,
) -> Option<f64> {
    let [a, b, c] = mesh.vertices(t);
    let (e1, e2) = (b - a, c - a);
    let p = ray.dir.cross(e2);
    let det = e1.dot(p);
    // det = -dir . (e1 x e2): positive when the ray meets the face from its front.
    if det == 0.0 || (!two_sided && det < 0.0) || !det.is_finite() {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - a;
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.dir.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let dist = e2.dot(q) * inv;
    (dist > t_lo && dist < t_hi).then_some(dist)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::Dem;
    use crate::surface::Surface;

    fn mesh() -> Mesh {
        let (w, h) = (21, 17);
        let heights = (0..w * h)
            .map(|i| ((i % w) as f32 * 0.7).sin() * 20.0 + (i / w) as f32)
            .collect();
        Mesh::build(
            &Surface::fit(&Dem::from_heights(w, h, heights, [10.0, 12.0])),
            1.0,
            1.0,
        )
        .unwrap()
    }

    #[test]
    fn the_hierarchy_finds_the_same_hit_as_testing_every_triangle() {
        let m = mesh();
        let bvh = Bvh::build(&m);
        let mut hits = 0;
        for k in 0..200 {
            let a = k as f64 * 0.37;
            let ray = Ray {
                origin: DVec3::new(a.cos() * 150.0, a.sin() * 120.0, 80.0),
                dir: DVec3::new(
                    -a.cos() * 0.5 + (k as f64 * 0.1).sin() * 0.3,
                    -a.sin() * 0.6,
                    -0.7,
                )
                .normalize(),
            };
            let brute = (0..m.triangle_count())
                .filter_map(|t| intersect(&m, t, &ray, 0.0, f64::INFINITY, false).map(|d| (t, d)))
                .min_by(|x, y| x.1.total_cmp(&y.1));
            let fast = bvh.closest(&m, &ray, 0.0, f64::INFINITY, false);
            assert_eq!(
                brute.map(|b| b.0 as u32),
                fast.map(|f| f.triangle),
                "ray {k}"
            );
            hits += fast.is_some() as usize;
            let occluded = bvh.occluded(&m, &ray, 0.0, f64::INFINITY, u32::MAX);
            assert_eq!(
                occluded,
                brute.is_some()
                    || (0..m.triangle_count()).any(|t| intersect(
                        &m,
                        t,
                        &ray,
                        0.0,
                        f64::INFINITY,
                        true
                    )
                    .is_some())
            );
        }
        assert!(hits > 50, "too few rays hit: {hits}");
    }
}
