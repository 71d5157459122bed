//! The exact reference: a ray tracer over the *same* triangles as the passes.
//!
//! The acceleration structure is a bounding volume hierarchy that follows the mesh's grid:
//! a quadtree whose node at level k covers 2^k x 2^k cells, with the cells' exact x, y extent
//! and the min / max height of its vertices (a maximum mipmap). Building it is one pass per
//! level; a ray visits the children nearest to its origin first and stops at the first hit
//! for shadow rays.

use glam::DVec3;
use rayon::prelude::*;

use crate::pipeline::camera::Ray;
use crate::pipeline::mesh::Mesh;

impl crate::stage::Bytes for Bvh {
    fn bytes(&self) -> usize {
        use crate::stage::bytes_of;
        let levels: usize = self.levels.iter().map(|l| bytes_of(&l.bounds)).sum();
        levels + bytes_of(&self.xs) + bytes_of(&self.ys)
    }
}

pub struct Bvh {
    /// One level per power of two, the cells' own (2^0) first, a single node last.
    levels: Vec<Level>,
    /// Grid-line coordinates: x of vertex column i, y of vertex row j.
    xs: Vec<f64>,
    ys: Vec<f64>,
}

/// The nodes of one level: (min z, max z) of the vertices under each, the four children of a
/// node side by side (see [`Level::slot`]), so that a ray tests them from one cache line.
struct Level {
    width: usize,
    height: usize,
    bounds: Vec<[f32; 2]>,
}

impl Level {
    /// Where node (i, j) is kept: its parent's index in the level above, times four, plus its
    /// place among its siblings. Slots past an odd width or height are never read.
    fn slot(width: usize, i: usize, j: usize) -> usize {
        4 * ((j >> 1) * width.div_ceil(2) + (i >> 1)) + 2 * (j & 1) + (i & 1)
    }

    /// The level of `width` x `height` nodes whose bounds `bound(i, j)` gives.
    fn build(
        width: usize,
        height: usize,
        bound: impl Fn(usize, usize) -> [f32; 2] + Sync,
    ) -> Level {
        let groups = width.div_ceil(2) * height.div_ceil(2);
        let bounds = (0..4 * groups)
            .into_par_iter()
            .map(|s| {
                let (group, sibling) = (s / 4, s % 4);
                let i = 2 * (group % width.div_ceil(2)) + (sibling & 1);
                let j = 2 * (group / width.div_ceil(2)) + (sibling >> 1);
                if i < width && j < height {
                    bound(i, j)
                } else {
                    [f32::INFINITY, f32::NEG_INFINITY]
                }
            })
            .collect();
        Level {
            width,
            height,
            bounds,
        }
    }

    fn get(&self, i: usize, j: usize) -> [f32; 2] {
        self.bounds[Level::slot(self.width, i, j)]
    }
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
        levels.push(Level::build(cw, ch, |i, j| {
            let a = j * mesh.cols + i;
            let z = [a, a + 1, a + mesh.cols, a + mesh.cols + 1].map(|v| mesh.positions[v].z);
            [
                z.iter().copied().fold(f32::INFINITY, f32::min),
                z.iter().copied().fold(f32::NEG_INFINITY, f32::max),
            ]
        }));
        loop {
            let below = levels.last().expect("the cells' level exists");
            if below.width == 1 && below.height == 1 {
                break;
            }
            let (w, h) = (below.width.div_ceil(2), below.height.div_ceil(2));
            // A node's children are the four slots from four times its index; slots past the
            // edge hold an empty range, which leaves the fold as it was.
            let next = Level::build(w, h, |i, j| {
                below.bounds[4 * (j * w + i)..][..4]
                    .iter()
                    .fold([f32::INFINITY, f32::NEG_INFINITY], |b, c| {
                        [b[0].min(c[0]), b[1].max(c[1])]
                    })
            });
            levels.push(next);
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
        let mut query = Closest {
            mesh,
            along: Along::new(ray, t_min),
            t_max,
            two_sided,
            best: None,
        };
        self.traverse((ray.dir.x, ray.dir.y), &mut query);
        query.best
    }

    /// Whether any triangle other than `skip` meets the ray with t in (t_min, t_max).
    pub fn occluded(&self, mesh: &Mesh, ray: &Ray, t_min: f64, t_max: f64, skip: u32) -> bool {
        let mut query = Occluded {
            mesh,
            along: Along::new(ray, t_min),
            t_max,
            skip,
            found: false,
        };
        self.traverse((ray.dir.x, ray.dir.y), &mut query);
        query.found
    }

    /// The horizon in the vertical plane of a sightline: the highest slope between its floor
    /// and its ceiling at which terrain other than triangle `skip` rises ahead of its origin.
    /// The floor where nothing rises above it, the ceiling as soon as something reaches it.
    /// On a height field every ray of the plane below that slope is blocked and every ray
    /// above it clear, so one walk answers what a bisection over rays would.
    pub fn horizon_slope(&self, mesh: &Mesh, sight: &Sightline, skip: u32) -> f64 {
        if sight.floor >= sight.ceiling {
            return sight.ceiling;
        }
        let mut query = Rising {
            mesh,
            sight,
            inv: (safe_inv(sight.toward.0), safe_inv(sight.toward.1)),
            skip,
            best: sight.floor,
        };
        self.traverse(sight.toward, &mut query);
        query.best
    }

    /// Walks down from the root into every node `query` enters, the nodes nearest along the
    /// horizontal direction `toward` first, and shows it the triangles of every cell reached.
    /// A node's children are tested together, from the one cache line that holds them, and
    /// only those entered are stacked, with their key, so that what a leaf finds meanwhile
    /// still prunes them.
    fn traverse(&self, toward: (f64, f64), query: &mut impl Query) {
        let Some(top) = self.levels.len().checked_sub(1) else {
            return;
        };
        // Columns grow eastward (+x), rows southward (-y): visit the near side first.
        let flip_i = usize::from(toward.0 < 0.0);
        let flip_j = usize::from(toward.1 > 0.0);
        let (cells_x, cells_y) = (self.levels[0].width, self.levels[0].height);
        // The key `query` enters node (i, j) of `level` with, whose heights span `z`.
        let enters = |query: &mut _, level: usize, i: usize, j: usize, [z0, z1]: [f32; 2]| {
            let span = 1usize << level;
            let (c0, r0) = (i * span, j * span);
            let (c1, r1) = (((i + 1) * span).min(cells_x), ((j + 1) * span).min(cells_y));
            let lo = DVec3::new(self.xs[c0], self.ys[r1], z0 as f64);
            let hi = DVec3::new(self.xs[c1], self.ys[r0], z1 as f64);
            Query::enters(query, lo, hi)
        };
        let mut stack: Vec<(usize, usize, usize, f64)> = Vec::with_capacity(4 * self.levels.len());
        if let Some(key) = enters(query, top, 0, 0, self.levels[top].get(0, 0)) {
            stack.push((top, 0, 0, key));
        }
        while let Some((level, i, j, key)) = stack.pop() {
            if !query.matters(key) {
                continue;
            }
            if level == 0 {
                let cell = j * cells_x + i;
                if query.leaf(2 * cell) || query.leaf(2 * cell + 1) {
                    return;
                }
                continue;
            }
            let below = &self.levels[level - 1];
            let siblings = &below.bounds[4 * (j * self.levels[level].width + i)..][..4];
            // Push far children first so that near ones pop first.
            for k in (0..4).rev() {
                let (di, dj) = ((k & 1) ^ flip_i, (k >> 1) ^ flip_j);
                let (ci, cj) = (2 * i + di, 2 * j + dj);
                if ci < below.width
                    && cj < below.height
                    && let Some(key) = enters(query, level - 1, ci, cj, siblings[2 * dj + di])
                {
                    if level > 1 {
                        let grandchildren = 4 * (cj * below.width + ci);
                        prefetch(&self.levels[level - 2].bounds[grandchildren]);
                    }
                    stack.push((level - 1, ci, cj, key));
                }
            }
        }
    }
}

/// What a walk down the hierarchy asks of the nodes and triangles it meets.
trait Query {
    /// The key with which the query enters a node spanning the box `lo..hi`, or None where
    /// it passes the node by.
    fn enters(&mut self, lo: DVec3, hi: DVec3) -> Option<f64>;
    /// Whether a node entered with `key` still matters after what the leaves found since.
    fn matters(&self, key: f64) -> bool;
    /// Tests triangle `t`; true ends the walk.
    fn leaf(&mut self, t: usize) -> bool;
}

/// A ray's box test: where it enters a box, from t_min on.
struct Along<'a> {
    ray: &'a Ray,
    inv: DVec3,
    t_min: f64,
}

impl<'a> Along<'a> {
    fn new(ray: &'a Ray, t_min: f64) -> Along<'a> {
        let inv = DVec3::new(
            safe_inv(ray.dir.x),
            safe_inv(ray.dir.y),
            safe_inv(ray.dir.z),
        );
        Along { ray, inv, t_min }
    }

    fn enters(&self, lo: DVec3, hi: DVec3, t_max: f64) -> Option<f64> {
        slab(self.ray, self.inv, lo, hi, self.t_min, t_max)
    }
}

/// The nearest hit along a ray.
struct Closest<'a> {
    mesh: &'a Mesh,
    along: Along<'a>,
    t_max: f64,
    two_sided: bool,
    best: Option<TraceHit>,
}

impl Query for Closest<'_> {
    fn enters(&mut self, lo: DVec3, hi: DVec3) -> Option<f64> {
        self.along.enters(lo, hi, self.t_max)
    }
    fn matters(&self, near: f64) -> bool {
        near <= self.t_max
    }
    fn leaf(&mut self, t: usize) -> bool {
        let a = &self.along;
        if let Some(hit) = intersect(self.mesh, t, a.ray, a.t_min, self.t_max, self.two_sided) {
            self.t_max = hit;
            self.best = Some(TraceHit {
                triangle: t as u32,
                t: hit,
            });
        }
        false
    }
}

/// Any hit along a ray, but with one triangle.
struct Occluded<'a> {
    mesh: &'a Mesh,
    along: Along<'a>,
    t_max: f64,
    skip: u32,
    found: bool,
}

impl Query for Occluded<'_> {
    fn enters(&mut self, lo: DVec3, hi: DVec3) -> Option<f64> {
        self.along.enters(lo, hi, self.t_max)
    }
    fn matters(&self, _near: f64) -> bool {
        true
    }
    fn leaf(&mut self, t: usize) -> bool {
        let a = &self.along;
        self.found = t as u32 != self.skip
            && intersect(self.mesh, t, a.ray, a.t_min, self.t_max, true).is_some();
        self.found
    }
}

/// A vertical plane from a point, and the slopes in it that a horizon is sought between.
#[derive(Clone, Copy, Debug)]
pub struct Sightline {
    pub origin: DVec3,
    /// The plane's horizontal direction, a unit vector (x, y).
    pub toward: (f64, f64),
    /// Rise over run below which nothing counts, and at which the search stops.
    pub floor: f64,
    pub ceiling: f64,
}

/// The highest slope of terrain in a sightline's plane, as found so far.
struct Rising<'a> {
    mesh: &'a Mesh,
    sight: &'a Sightline,
    inv: (f64, f64),
    skip: u32,
    best: f64,
}

impl Query for Rising<'_> {
    /// The steepest slope at which the plane's part of the box can be seen: its top over
    /// the nearest run inside it (the farthest where the top lies below the origin).
    fn enters(&mut self, lo: DVec3, hi: DVec3) -> Option<f64> {
        let pad = 1e-6 * (hi - lo).abs().max_element().max(1e-3);
        let (lo, hi) = (lo - pad, hi + pad);
        let o = self.sight.origin;
        let run = |inv: f64, lo: f64, hi: f64, o: f64| {
            let (a, b) = ((lo - o) * inv, (hi - o) * inv);
            (a.min(b), a.max(b))
        };
        let (ax, bx) = run(self.inv.0, lo.x, hi.x, o.x);
        let (ay, by) = run(self.inv.1, lo.y, hi.y, o.y);
        let (near, far) = (ax.max(ay).max(0.0), bx.min(by));
        if near.is_nan() || far.is_nan() || near > far {
            return None;
        }
        // The top over the run, compared before it is divided: most nodes fail here.
        let top = hi.z - o.z;
        let run = if top < 0.0 { far } else { near };
        if run <= 0.0 {
            // The origin's own vertical: any slope, where the top stands over it.
            return (top >= 0.0).then_some(f64::INFINITY);
        }
        (top > self.best * run).then(|| top / run)
    }
    fn matters(&self, steepest: f64) -> bool {
        steepest > self.best
    }
    fn leaf(&mut self, t: usize) -> bool {
        if t as u32 != self.skip
            && let Some((lowest, highest)) = slopes_across(self.mesh.vertices(t), self.sight)
            && lowest <= self.sight.ceiling
            && highest > self.best
        {
            self.best = highest.min(self.sight.ceiling);
        }
        self.best >= self.sight.ceiling
    }
}

/// The lowest and highest slope, seen from the sightline's origin, of where its plane cuts
/// triangle `v` ahead of it (infinite where the cut reaches over or under the origin itself).
fn slopes_across(v: [DVec3; 3], sight: &Sightline) -> Option<(f64, f64)> {
    let (tx, ty) = sight.toward;
    // Each vertex as run ahead, offset across the plane, and rise.
    let local = v.map(|p| {
        let d = p - sight.origin;
        (d.x * tx + d.y * ty, d.y * tx - d.x * ty, d.z)
    });
    // Where the triangle's edges cross the plane: two points, or a vertex on it.
    let mut cut = [(0.0, 0.0); 4];
    let mut n = 0;
    for k in 0..3 {
        let (a, b) = (local[k], local[(k + 1) % 3]);
        if a.1 == 0.0 {
            cut[n] = (a.0, a.2);
            n += 1;
        } else if (a.1 < 0.0) != (b.1 < 0.0) && b.1 != 0.0 {
            let s = a.1 / (a.1 - b.1);
            cut[n] = (a.0 + (b.0 - a.0) * s, a.2 + (b.2 - a.2) * s);
            n += 1;
        }
    }
    let cut = &cut[..n];
    let ahead = |c: &&(f64, f64)| c.0 > 0.0;
    let &(r0, z0) = cut.iter().find(ahead)?;
    // The cut is a segment; its slope is monotone along it, so its extremes are at its ends,
    // or unbounded where it passes the origin's vertical.
    let (mut lowest, mut highest) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(run, rise) in cut.iter().filter(ahead) {
        lowest = lowest.min(rise / run);
        highest = highest.max(rise / run);
    }
    if let Some(&(r1, z1)) = cut.iter().find(|c| c.0 <= 0.0) {
        // The segment reaches the origin's vertical: the rise where it does.
        let rise = z0 + (z1 - z0) * (r0 / (r0 - r1));
        if rise >= 0.0 {
            highest = f64::INFINITY;
        }
        if rise <= 0.0 {
            lowest = f64::NEG_INFINITY;
        }
    }
    Some((lowest, highest))
}

/// Starts loading the cache line of `value`: a stacked node's children are read only when it
/// pops, after the walks of its nearer siblings, and would otherwise wait for memory then.
#[inline(always)]
fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE is part of every x86_64 processor, and a prefetch only hints the cache: it
    // reads nothing into the program and cannot fault, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(
            (value as *const T).cast(),
        );
    }
}

fn safe_inv(d: f64) -> f64 {
    if d.abs() < 1e-300 {
        1e300_f64.copysign(d)
    } else {
        1.0 / d
    }
}

/// Slab test with a small relative pad, so that rays grazing a box face are not lost: where
/// the ray enters the box, if it meets it within (t_min, t_max).
#[inline]
fn slab(ray: &Ray, inv: DVec3, lo: DVec3, hi: DVec3, t_min: f64, t_max: f64) -> Option<f64> {
    let pad = 1e-6 * (hi - lo).abs().max_element().max(1e-3);
    let (lo, hi) = (lo - pad, hi + pad);
    let a = (lo - ray.origin) * inv;
    let b = (hi - ray.origin) * inv;
    let near = a.min(b).max_element().max(t_min);
    let far = a.max(b).min_element().min(t_max);
    (near <= far).then_some(near)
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
    ray_triangle(mesh.vertices(t), ray, (t_lo, t_hi), two_sided)
}

/// Möller-Trumbore in f64: the distance to the triangle (a, b, c) if the ray meets it within
/// the open interval `within`; one-sided (from the counter-clockwise side) unless
/// `two_sided`.
#[inline]
pub fn ray_triangle(
    [a, b, c]: [DVec3; 3],
    ray: &Ray,
    within: (f64, f64),
    two_sided: bool,
) -> Option<f64> {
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
    (dist > within.0 && dist < within.1).then_some(dist)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::Dem;
    use crate::pipeline::surface::Surface;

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

    #[test]
    fn the_horizon_walk_finds_the_slope_where_rays_turn_from_blocked_to_clear() {
        let m = mesh();
        let bvh = Bvh::build(&m);
        let (mut inside, mut blocked) = (0, 0);
        for k in 0..300 {
            // A point just above a triangle, looking along a direction that turns with k.
            let t = (k * 37) % m.triangle_count();
            let [a, b, c] = m.vertices(t);
            let origin = (a + b + c) / 3.0 + DVec3::Z * 1e-3;
            let angle = k as f64 * 0.61;
            let toward = (angle.cos(), angle.sin());
            let (floor, ceiling) = (-0.2 + (k % 5) as f64 * 0.1, 0.6 + (k % 3) as f64 * 0.2);
            let sight = Sightline {
                origin,
                toward,
                floor,
                ceiling,
            };
            let slope = bvh.horizon_slope(&m, &sight, t as u32);
            // Every triangle's cut, tested one by one.
            let brute = (0..m.triangle_count())
                .filter(|&u| u != t)
                .filter_map(|u| slopes_across(m.vertices(u), &sight))
                .filter(|&(lowest, _)| lowest <= ceiling)
                .fold(floor, |best, (_, highest)| best.max(highest.min(ceiling)));
            assert_eq!(slope, brute.clamp(floor, ceiling), "sightline {k}");
            let ray = |s: f64| Ray {
                origin,
                dir: DVec3::new(toward.0, toward.1, s).normalize(),
            };
            let occluded = |s: f64| bvh.occluded(&m, &ray(s), 0.0, f64::INFINITY, t as u32);
            if slope < ceiling {
                assert!(
                    !occluded(slope + 1e-6),
                    "sightline {k}: clear above {slope}"
                );
            }
            if slope > floor && slope < ceiling {
                inside += 1;
                assert!(
                    occluded(slope - 1e-6),
                    "sightline {k}: blocked below {slope}"
                );
            }
            blocked += usize::from(slope >= ceiling);
        }
        assert!(
            inside > 20 && blocked > 20,
            "{inside} inside, {blocked} blocked"
        );
    }
}
