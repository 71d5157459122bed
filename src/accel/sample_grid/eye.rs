//! Rays from the eye: where one first meets the surface, walking the maximum mipmap nearest
//! block first, on coarser cells where its pixel covers them ([`Footprint`]).

use glam::DVec3;

use super::grid::{SampleGrid, beyond, cell_height, cell_under, corner_lines};
use crate::accel::max_mipmap::{Track, Visit};
use crate::accel::mesh_bvh::ray_triangle;
use crate::pipeline::camera::{Ray, View};

/// Enough coarser levels for any grid a `usize` can index.
const COARSE_LEVELS: usize = usize::BITS as usize;

/// How finely a ray from the eye needs the surface: where a cell of 2^k samples a side is at
/// most `max_error_px` pixels wide on the image, the triangles between every 2^k-th sample
/// stand in for the samples' own, and the ray walks no deeper into the maximum mipmap,
/// unless a sample between them stands higher than all of them by more than that many
/// pixels (a spike, a tower: detail narrower than a pixel but not lower). A point it meets
/// is within half a coarse cell, half that many pixels, of where the samples would put it,
/// and is moved onto them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Footprint {
    /// The depth (metres along the line of sight) from which cells of 2^k samples may
    /// stand in, for each k.
    pub(crate) depth_from: [f64; COARSE_LEVELS],
    pub(crate) forward: DVec3,
    /// A pixel's size in metres at depth d is `near + per_depth * d`.
    pub(crate) near: f64,
    pub(crate) per_depth: f64,
    pub(crate) max_error_px: f64,
}

impl Footprint {
    /// The footprint of `view`'s pixels over cells `cell_size` metres a side.
    pub fn of(view: &View, cell_size: [f64; 2], max_error_px: f64) -> Footprint {
        // A pixel's size in metres at depth d is near + per_depth * d.
        let near = view.footprint(0.0);
        let per_depth = view.footprint(1.0) - near;
        let cell = cell_size[0].abs().max(cell_size[1].abs());
        let mut depth_from = [f64::INFINITY; COARSE_LEVELS];
        let mut wide = cell / max_error_px.max(0.0);
        for from in &mut depth_from {
            let depth = if wide <= near {
                0.0
            } else {
                (wide - near) / per_depth
            };
            *from = if depth.is_nan() { f64::INFINITY } else { depth };
            wide *= 2.0;
        }
        Footprint {
            depth_from,
            forward: view.frame.forward,
            near,
            per_depth,
            max_error_px: max_error_px.max(0.0),
        }
    }

    /// The metres the error allowed spans at distance `t` along `ray`: how far coarser
    /// cells may cut a peak off.
    fn allowance(&self, ray: &Ray, t: f64) -> f64 {
        let depth = t * ray.dir.dot(self.forward).max(0.0);
        (self.near + self.per_depth * depth) * self.max_error_px
    }

    /// Along `ray`, the distance from which cells of 2^k samples may stand in, for the first
    /// `levels` k (written into `out`, which it returns).
    fn along<'o>(&self, ray: &Ray, levels: usize, out: &'o mut [f64; COARSE_LEVELS]) -> &'o [f64] {
        // Depth grows along the ray by its cosine with the line of sight; a ray that does
        // not go forward (or a NaN one) keeps every sample.
        let cosine = ray.dir.dot(self.forward);
        if cosine.is_nan() || cosine <= 0.0 {
            return &[];
        }
        let levels = levels.min(COARSE_LEVELS);
        for (from, depth) in out[..levels].iter_mut().zip(&self.depth_from) {
            *from = depth / cosine;
        }
        &out[..levels]
    }
}

/// Where a ray from the eye first meets a [`SampleGrid`], before a point met on coarser cells is
/// moved onto the samples ([`SampleGrid::settle`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Meeting {
    /// On the samples' own triangle.
    Samples(GridHit),
    /// On coarser cells, `t` along the (unit) ray at `point`.
    Coarse { t: f64, point: DVec3 },
    /// On triangle `half` of cell `cell`, about `t` along `ray`, as another walk (the GPU's,
    /// in f32) found it: [`SampleGrid::settle`] finds the point again.
    Found {
        ray: Ray,
        t: f64,
        cell: (usize, usize),
        half: usize,
    },
}

impl Meeting {
    /// Distance along the ray.
    pub fn t(&self) -> f64 {
        match self {
            Meeting::Samples(hit) => hit.t,
            Meeting::Coarse { t, .. } | Meeting::Found { t, .. } => *t,
        }
    }

    /// The point met: over the same ground as the hit it settles to (within f32's
    /// rounding, for a point found).
    pub fn point(&self) -> DVec3 {
        match self {
            Meeting::Samples(hit) => hit.point,
            Meeting::Coarse { point, .. } => *point,
            Meeting::Found { ray, t, .. } => ray.origin + ray.dir * *t,
        }
    }
}

/// Where a ray from the eye first meets a [`SampleGrid`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GridHit {
    /// Distance along the (unit) ray.
    pub t: f64,
    /// Where: on the ray, or straight below or above it on the samples' own triangle where
    /// the ray met coarser cells.
    pub point: DVec3,
    /// The cell's column and row, and which of its triangles: 0 for (i, j), (i, j + 1),
    /// (i + 1, j + 1), 1 for (i, j), (i + 1, j + 1), (i + 1, j), as [`crate::pipeline::mesh::Mesh`]
    /// numbers them.
    pub cell: (usize, usize),
    pub half: usize,
    /// The triangle's corners in the scene's local frame, counter-clockwise from above.
    pub corners: [DVec3; 3],
}

impl SampleGrid<'_> {
    /// The nearest front face the ray from the eye meets, walking the maximum mipmap: the
    /// blocks come nearest first, so the first block with a hit holds the nearest. With a
    /// `footprint`, the ray meets coarser cells where its pixel covers them (see
    /// [`Footprint`]); without, the samples' own triangles everywhere.
    pub fn first_hit(&self, ray: &Ray, footprint: Option<&Footprint>) -> Option<GridHit> {
        self.meet(ray, footprint)
            .map(|meeting| self.settle(meeting))
    }

    /// [`SampleGrid::first_hit`] up to where a point met on coarser cells is still to be moved onto
    /// the samples, whose heights there are then a cache miss of their own on a large DEM:
    /// [`SampleGrid::prefetch_cell`] asks for them, and [`SampleGrid::settle`] moves it.
    pub fn meet(&self, ray: &Ray, footprint: Option<&Footprint>) -> Option<Meeting> {
        if self.width < 2 || self.height < 2 {
            return None;
        }
        let track = self.track_of(ray);
        // Behind the eye, or NaN from a degenerate ray.
        if track.reach.is_nan() || track.reach < 0.0 {
            return None;
        }
        let mut coarse_from = [f64::INFINITY; COARSE_LEVELS];
        let coarse_from = match footprint {
            Some(footprint) => footprint.along(ray, self.pyramid.levels(), &mut coarse_from),
            None => &[],
        };
        let mut nearest: Option<Meeting> = None;
        let mut last_step = None;
        self.pyramid.walk_coarsening(
            &track,
            0.0,
            true,
            coarse_from,
            |cols, rows, step| self.prefetch_corners(corner_lines(cols, rows, step)),
            |block| {
                let step = block.step;
                let corners = self.block_corners(&block);
                if step > 1
                    && let Some(footprint) = footprint
                    && block.highest - corners.highest() > footprint.allowance(ray, block.s_in)
                {
                    return Visit::Finer;
                }
                // A ray that leaves cells of one size above them and enters cells of
                // another below their surface has met the step between the two: a skirt,
                // as chunked terrain hangs at its seams, so that no ray slips through
                // (from finer to coarser cells, or from coarser to finer, whose samples
                // between the coarser corners may stand higher).
                if last_step.is_some_and(|last| last != step) {
                    let s = block.s_in;
                    let (u, v) = (track.u0 + s * track.du, track.v0 + s * track.dv);
                    if track.z0 + s * track.rise < self.block_height(&block, u, v) {
                        let point = ray.origin + ray.dir * s;
                        nearest = Some(Meeting::Coarse { t: s, point });
                        return Visit::Stop;
                    }
                }
                last_step = Some(step);
                for (cols, rows, [a, b, c, d]) in corners.cells() {
                    // Indexed, not an array's iterator, which copies both triangles first.
                    for half in 0..2 {
                        let corners = if half == 0 { [a, d, c] } else { [a, c, b] };
                        let Some(t) = ray_triangle(corners, ray, (0.0, f64::INFINITY), false)
                        else {
                            continue;
                        };
                        if nearest.is_none_or(|n| t < n.t()) {
                            let point = ray.origin + ray.dir * t;
                            nearest = Some(match step {
                                1 => Meeting::Samples(GridHit {
                                    t,
                                    point,
                                    cell: (cols.0, rows.0),
                                    half,
                                    corners,
                                }),
                                _ => Meeting::Coarse { t, point },
                            });
                        }
                    }
                }
                match nearest {
                    Some(_) => Visit::Stop,
                    None => Visit::Next,
                }
            },
        );
        nearest
    }

    /// A ray from the eye over the grid (at least 2 x 2 samples): from its origin's sample
    /// position, in samples east and south and metres up per metre along it, up to where it
    /// leaves the grid or climbs above every sample, past which nothing more can be met.
    pub fn track_of(&self, ray: &Ray) -> Track {
        let (u0, v0) = self.sample_position(ray.origin);
        let (du, dv, rise) = (
            ray.dir.x / self.cell_size[0],
            -ray.dir.y / self.cell_size[1],
            ray.dir.z,
        );
        let (umax, vmax) = ((self.width - 1) as f64, (self.height - 1) as f64);
        // Where the ray runs along a grid line the box's slabs decide.
        let above_all = if rise > 0.0 {
            (self.pyramid.highest() - ray.origin.z) / rise
        } else {
            f64::INFINITY
        };
        Track {
            u0,
            v0,
            z0: ray.origin.z,
            du,
            dv,
            rise,
            reach: beyond(u0, du, umax)
                .min(beyond(v0, dv, vmax))
                .min(above_all),
        }
    }

    /// The hit a [`Meeting`] stands for: a point met on coarser cells moved onto the
    /// samples, a point found elsewhere found again.
    pub fn settle(&self, meeting: Meeting) -> GridHit {
        match meeting {
            Meeting::Samples(hit) => hit,
            Meeting::Coarse { t, point } => self.onto_samples(t, point),
            Meeting::Found { ray, t, cell, half } => self.hit_on(&ray, cell, half, t),
        }
    }

    /// Asks for the heights of the cell under sample position (u, v) to be brought into the
    /// cache: what [`SampleGrid::settle`] reads there.
    pub fn prefetch_cell(&self, (u, v): (f64, f64)) {
        if self.width < 2 || self.height < 2 {
            return;
        }
        let ((i, _), (j, _), _, _) = cell_under(self.width, self.height, u, v);
        for r in [j, j + 1] {
            let first = r * self.width + i;
            crate::support::prefetch::run(&self.heights[first..first + 2]);
        }
    }

    /// The hit at distance `t` of a ray that met coarser cells at `point`, moved straight
    /// down (or up) onto the samples' own triangle there: the point whose shadow and facing
    /// the samples decide.
    fn onto_samples(&self, t: f64, point: DVec3) -> GridHit {
        let (u, v) = self.sample_position(point);
        let (cols, rows, u, v) = cell_under(self.width, self.height, u, v);
        let (i, j) = (cols.0, rows.0);
        let half = usize::from(v - (j as f64) < u - (i as f64));
        let height = cell_height(|c, r| self.at(c, r), cols, rows, u, v);
        GridHit {
            t,
            point: DVec3::new(point.x, point.y, height),
            cell: (i, j),
            half,
            corners: self.triangle((i, j), half),
        }
    }

    /// The hit of `ray` on triangle `half` of cell `cell`, which another walk (the GPU's,
    /// in f32) found it to meet first, `t` along it ([`Meeting::Found`]): the distance
    /// found again in f64 on that triangle. Where rounding had put the ray just outside it, the nearest triangle
    /// of the cells around that the ray meets in f64 (`t` on the first where none does).
    fn hit_on(&self, ray: &Ray, cell: (usize, usize), half: usize, t: f64) -> GridHit {
        let meets =
            |cell, half| ray_triangle(self.triangle(cell, half), ray, (0.0, f64::INFINITY), false);
        let (t, cell, half) = match meets(cell, half) {
            Some(t) => (t, cell, half),
            None => {
                let [cols, rows] = self.cells();
                let around = |k: usize, n: usize| k.saturating_sub(1)..(k + 2).min(n);
                around(cell.1, rows)
                    .flat_map(|j| around(cell.0, cols).map(move |i| (i, j)))
                    .flat_map(|cell| [(cell, 0), (cell, 1)])
                    .filter_map(|(cell, half)| Some((meets(cell, half)?, cell, half)))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .unwrap_or((t, cell, half))
            }
        };
        GridHit {
            t,
            point: ray.origin + ray.dir * t,
            cell,
            half,
            corners: self.triangle(cell, half),
        }
    }

    /// The corners of triangle `half` of cell (i, j), as [`GridHit::corners`] names them.
    fn triangle(&self, (i, j): (usize, usize), half: usize) -> [DVec3; 3] {
        let [a, b, c, d] =
            [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)].map(|(c, r)| self.corner(c, r));
        if half == 0 { [a, d, c] } else { [a, c, b] }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::sample_grid::grid::tests::wall;
    use crate::dem::Dem;

    /// Every front face the ray meets, nearest first: the definition [`SampleGrid::first_hit`]'s
    /// walk is checked against.
    fn brute_force(tin: &SampleGrid, ray: &Ray) -> Option<f64> {
        let mut nearest: Option<f64> = None;
        for j in 0..tin.height - 1 {
            for i in 0..tin.width - 1 {
                let [a, b, c, d] =
                    [(i, j), (i + 1, j), (i + 1, j + 1), (i, j + 1)].map(|(c, r)| tin.corner(c, r));
                for corners in [[a, d, c], [a, c, b]] {
                    if let Some(t) = ray_triangle(corners, ray, (0.0, f64::INFINITY), false) {
                        nearest = Some(nearest.map_or(t, |n: f64| n.min(t)));
                    }
                }
            }
        }
        nearest
    }

    /// Random heights of 0 to 100 m.
    fn random_heights(n: usize, seed: u32) -> Vec<f32> {
        let mut state = seed;
        (0..n)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 17;
                state ^= state << 5;
                (state % 10_000) as f32 / 100.0
            })
            .collect()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]

        #[test]
        fn the_pyramids_first_hit_is_the_nearest_of_every_triangle(
            cols in 2usize..40,
            rows in 2usize..40,
            seed in 1u32..u32::MAX,
            eye in (-1.5f64..1.5, -1.5f64..1.5, 0.0f64..3.0),
            look in (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..0.3),
            cell in proptest::sample::select(vec![[30.0, 30.0], [68.5, 92.6], [1.0, 3.0]]),
            scale in proptest::sample::select(vec![1.0, 2.5, 0.3]),
        ) {
            let dem = Dem::from_heights(cols, rows, random_heights(cols * rows, seed), cell);
            let tin = SampleGrid::new(&dem, scale);
            // The eye anywhere over the grid and a little beyond it, up to three times the
            // grid's width above it.
            let (half_w, half_h) = (cols as f64 * cell[0] / 2.0, rows as f64 * cell[1] / 2.0);
            let origin = DVec3::new(eye.0 * half_w, eye.1 * half_h, eye.2 * 2.0 * half_w.max(half_h));
            let dir = DVec3::new(look.0, look.1, look.2).normalize_or(DVec3::NEG_Z);
            let ray = Ray { origin, dir };
            let walked = tin.first_hit(&ray, None).map(|h| h.t);
            let every = brute_force(&tin, &ray);
            match (walked, every) {
                (Some(a), Some(b)) => proptest::prop_assert!((a - b).abs() <= 1e-9 * b.max(1.0), "{a} {b}"),
                (a, b) => proptest::prop_assert_eq!(a, b),
            }
            if let Some(hit) = tin.first_hit(&ray, None) {
                // The hit lies on its own triangle, over the cell it names.
                let p = origin + dir * hit.t;
                let (u, v) = tin.sample_position(p);
                proptest::prop_assert!((u - hit.cell.0 as f64) > -1e-6 && (u - hit.cell.0 as f64) < 1.0 + 1e-6);
                proptest::prop_assert!((v - hit.cell.1 as f64) > -1e-6 && (v - hit.cell.1 as f64) < 1.0 + 1e-6);
                proptest::prop_assert!((tin.height(u, v) - p.z).abs() < 1e-6 * p.z.abs().max(1.0));
            }
        }

        /// Watertight at every level: coarser cells stand in for the samples at random
        /// distances, and a ray from above every sample (over the grid) toward a point below
        /// every sample cannot pass through the seams between levels without meeting the
        /// surface.
        #[test]
        fn a_ray_into_the_ground_meets_it_at_any_footprint(
            cols in 2usize..48,
            rows in 2usize..48,
            seed in 1u32..u32::MAX,
            eye in (-0.99f64..0.99, -0.99f64..0.99, 0.2f64..3.0),
            target in (0.0f64..1.0, 0.0f64..1.0),
            error_px in 0.05f64..50.0,
            cell in proptest::sample::select(vec![[30.0, 30.0], [68.5, 92.6], [1.0, 3.0]]),
        ) {
            let dem = Dem::from_heights(cols, rows, random_heights(cols * rows, seed), cell);
            let tin = SampleGrid::new(&dem, 1.0);
            // The samples span half_u cells either side of the centre.
            let (half_u, half_v) = ((cols - 1) as f64 / 2.0, (rows - 1) as f64 / 2.0);
            let (half_w, half_h) = (half_u * cell[0], half_v * cell[1]);
            let origin = DVec3::new(
                eye.0 * half_w,
                eye.1 * half_h,
                100.0 + eye.2 * 2.0 * half_w.max(half_h),
            );
            let view = View::perspective(origin, DVec3::new(0.0, 0.0, 50.0), 1.0, 0.01, 64, 64)
                .expect("a view");
            let footprint = Footprint::of(&view, cell, error_px);
            let (u, v) = (target.0 * (cols - 1) as f64, target.1 * (rows - 1) as f64);
            let below = DVec3::new((u - half_u) * cell[0], (half_v - v) * cell[1], -1.0);
            let ray = Ray { origin, dir: (below - origin).normalize() };
            let hit = tin.first_hit(&ray, Some(&footprint));
            proptest::prop_assert!(hit.is_some(), "slipped through");
            let hit = hit.unwrap();
            proptest::prop_assert!(hit.t <= (below - origin).length() + 1e-6);
            // The point is on the samples' own surface, straight under or over the ray.
            let on_ray = origin + ray.dir * hit.t;
            proptest::prop_assert!(on_ray.truncate().distance(hit.point.truncate()) < 1e-6 * hit.t.max(1.0));
            let (hu, hv) = tin.sample_position(hit.point);
            proptest::prop_assert!((tin.height(hu, hv) - hit.point.z).abs() < 1e-6 * hit.point.z.abs().max(1.0));
        }
    }

    /// Samples a side of the grids seen from afar: 257, of 10 m.
    const FAR_GRID: usize = 257;

    /// A grid of [`FAR_GRID`]^2 samples 10 m apart, sample k (row-major) at `height(k)`.
    fn far_grid(height: impl Fn(usize) -> f32) -> Dem {
        let heights = (0..FAR_GRID * FAR_GRID).map(height).collect();
        Dem::from_heights(FAR_GRID, FAR_GRID, heights, [10.0, 10.0])
    }

    /// An 80 x 60 view at f = 1 from `eye` toward the grid's centre at height `z`.
    fn far_view(eye: DVec3, z: f64) -> View {
        View::perspective(eye, DVec3::new(0.0, 0.0, z), 1.0, 0.01, 80, 60).expect("a view")
    }

    #[test]
    fn coarser_cells_of_a_plane_are_the_plane() {
        // z = 0.3 u - 0.2 v + 40 on a 257 x 257 grid of 10 m cells, seen from 4 to 8 km, where
        // cells of 2 and 4 samples stand in: every hit is where the samples' own triangles
        // put it.
        let w = FAR_GRID;
        let dem = far_grid(|i| 0.3 * (i % w) as f32 - 0.2 * (i / w) as f32 + 40.0);
        let tin = SampleGrid::new(&dem, 1.0);
        let view = far_view(DVec3::new(-4000.0, -3000.0, 2500.0), 40.0);
        let footprint = Footprint::of(&view, dem.cell_size, 0.5);
        let (mut seen, mut farthest) = (0, 0.0f64);
        for y in 0..60 {
            for x in 0..80 {
                let ray = view.ray(x as f64 + 0.5, y as f64 + 0.5);
                let exact = tin.first_hit(&ray, None);
                let stood_in = tin.first_hit(&ray, Some(&footprint));
                match (exact, stood_in) {
                    (Some(a), Some(b)) => {
                        assert!(a.point.distance(b.point) < 1e-3, "{x} {y}: {a:?} {b:?}");
                        seen += 1;
                        farthest = farthest.max(a.t);
                    }
                    (a, b) => assert_eq!(a, b, "{x} {y}"),
                }
            }
        }
        assert!(farthest > footprint.depth_from[2], "{farthest}");
        assert!(seen > 500, "{seen}");
    }

    #[test]
    fn a_wall_narrower_than_a_pixel_stays_in_view() {
        // A wall one sample thick and 600 m tall on flat ground (257 x 257 samples of 10 m),
        // seen broadside from 5 to 6 km, where a pixel spans 60 m and cells of 2 samples
        // would stand in: it stands on an odd column, between their corners, so they alone
        // would cut it off.
        let w = FAR_GRID;
        let wall = |k: usize| k % w == 127 && (78..178).contains(&(k / w));
        let dem = far_grid(|k| if wall(k) { 600.0 } else { 0.0 });
        let tin = SampleGrid::new(&dem, 1.0);
        let view = far_view(DVec3::new(-5500.0, 0.0, 2500.0), 300.0);
        let footprint = Footprint::of(&view, dem.cell_size, 0.5);
        assert!(footprint.depth_from[1] < 5000.0);
        let on_wall = |footprint: Option<&Footprint>| {
            let mut seen = 0;
            for y in 0..60 {
                for x in 0..80 {
                    let ray = view.ray(x as f64 + 0.5, y as f64 + 0.5);
                    let hit = tin.first_hit(&ray, footprint);
                    seen += usize::from(hit.is_some_and(|hit| hit.point.z > 10.0));
                }
            }
            seen
        };
        let (exact, stood_in) = (on_wall(None), on_wall(Some(&footprint)));
        assert!(exact > 20, "{exact}");
        assert!(stood_in * 10 >= exact * 9, "{stood_in} of {exact}");
    }

    #[test]
    fn a_pixel_covers_a_cell_of_2_to_the_k_samples_from_a_depth_that_doubles_with_k() {
        // 1000 pixels across at f = 1: a pixel spans depth / 1000 metres. Cells of 20 m (the
        // larger side) at most half a pixel wide: from 40 km on.
        let view = View::perspective(DVec3::ZERO, DVec3::X, 1.0, 0.01, 1000, 500).expect("a view");
        let footprint = Footprint::of(&view, [10.0, 20.0], 0.5);
        assert!((footprint.depth_from[0] - 40e3).abs() < 1e-6);
        assert!((footprint.depth_from[3] - 320e3).abs() < 1e-6);
        // Along a ray 60 degrees off the line of sight, depth grows half as fast.
        let ray = Ray {
            origin: DVec3::ZERO,
            dir: DVec3::new(0.5, 0.75f64.sqrt(), 0.0),
        };
        let mut out = [0.0; COARSE_LEVELS];
        let along = footprint.along(&ray, 2, &mut out);
        assert_eq!(along.len(), 2);
        assert!((along[1] - 160e3).abs() < 1e-6);
    }

    #[test]
    fn a_ray_straight_down_meets_the_surface_at_its_height() {
        let dem = wall(21, 5, 35.0);
        let tin = SampleGrid::new(&dem, 2.0);
        // Over the wall's top (column 10, x = 0) and beside it.
        for (x, z) in [(0.0, 70.0), (-25.0, 0.0), (5.0, 35.0)] {
            let ray = Ray {
                origin: DVec3::new(x, 0.0, 500.0),
                dir: DVec3::NEG_Z,
            };
            let hit = tin.first_hit(&ray, None).expect("the surface is below");
            assert!((500.0 - hit.t - z).abs() < 1e-9, "{x}: {}", 500.0 - hit.t);
        }
        // Looking up, or from beyond the grid away from it, nothing.
        let up = Ray {
            origin: DVec3::new(0.0, 0.0, 500.0),
            dir: DVec3::Z,
        };
        assert_eq!(tin.first_hit(&up, None), None);
        let away = Ray {
            origin: DVec3::new(500.0, 0.0, 10.0),
            dir: DVec3::X,
        };
        assert_eq!(tin.first_hit(&away, None), None);
    }
}
