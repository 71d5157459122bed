//! Cast shadows on the map, decided on the triangulated sample grid ([`SampleGrid`]: exact, by rays
//! through the maximum mipmap).
//!
//! [`Indirect`] is the paper's method made per pixel: the light pass z-buffers the same
//! triangles from the sun, and a pixel is lit when the light-buffer sample at its own position
//! belongs to a triangle touching its point. The paper's per-triangle flag alone errs at a
//! shadow's edge (a triangle across it is all lit or all dark) and on triangles too small to
//! win a sample; testing at the pixel's own position in the light buffer removes both.

use glam::DVec3;

use crate::accel::mesh_bvh::ray_triangle;
pub use crate::accel::sample_grid::SampleGrid;
use crate::accel::sample_grid::{GRAZE, SunTrack};
use crate::accel::sun_sweep::{Certainty, HeightGrid};
use crate::dem::Dem;
use crate::pipeline::camera::Ray;
use crate::pipeline::light_pass::LightPass;
use crate::pipeline::mesh::Mesh;

/// Cells on each side of the light-buffer sample's triangle whose triangles the pixel's ray
/// is tested against (chosen by measuring against [`SampleGrid`]).
const CANDIDATE_RING: usize = 1;

/// The indirect decision over a light pass of the precision-1 mesh.
pub struct Indirect<'a> {
    mesh: &'a Mesh,
    pass: &'a LightPass,
    sun: DVec3,
    track: SunTrack,
    half: [f64; 2],
    cell_size: [f64; 2],
}

impl<'a> Indirect<'a> {
    /// `mesh` must have one vertex per DEM sample (precision 1) and `pass` be its light pass
    /// for a sun in direction `sun`.
    pub fn new(mesh: &'a Mesh, pass: &'a LightPass, sun: DVec3) -> Indirect<'a> {
        let cell_size = [
            (mesh.max.x - mesh.min.x) / (mesh.cols - 1).max(1) as f64,
            (mesh.max.y - mesh.min.y) / (mesh.rows - 1).max(1) as f64,
        ];
        Indirect {
            mesh,
            pass,
            sun,
            track: SunTrack::new(sun, cell_size),
            half: [(mesh.cols - 1) as f64 / 2.0, (mesh.rows - 1) as f64 / 2.0],
            cell_size,
        }
    }

    /// The triangle of grid cell (i, j) on the given side of its diagonal.
    #[inline]
    fn triangle(&self, i: usize, j: usize, upper: bool) -> usize {
        2 * (j * (self.mesh.cols - 1) + i) + upper as usize
    }

    /// The triangle containing (u, v) (clamped into the grid); on a shared edge, the one on
    /// the side where fv >= fu.
    fn triangle_at(&self, u: f64, v: f64) -> usize {
        let (cols, rows) = (self.mesh.cols, self.mesh.rows);
        let u = u.clamp(0.0, (cols - 1) as f64);
        let v = v.clamp(0.0, (rows - 1) as f64);
        let (i, j) = (
            (u.floor() as usize).min(cols - 2),
            (v.floor() as usize).min(rows - 2),
        );
        self.triangle(i, j, u - (i as f64) > v - (j as f64))
    }

    /// Whether triangle `t`'s closure contains (u, v).
    fn touches(&self, t: usize, u: f64, v: f64) -> bool {
        const EDGE: f64 = 1e-6;
        let cell = t / 2;
        let cols = self.mesh.cols - 1;
        let (fu, fv) = (u - (cell % cols) as f64, v - (cell / cols) as f64);
        let inside = (-EDGE..=1.0 + EDGE).contains(&fu) && (-EDGE..=1.0 + EDGE).contains(&fv);
        inside
            && if t.is_multiple_of(2) {
                fv >= fu - EDGE
            } else {
                fu >= fv - EDGE
            }
    }

    /// Whether the surface point at sample coordinates (u, v) is in shadow.
    pub fn in_shadow(&self, u: f64, v: f64) -> bool {
        // The triangle the point's ray toward the sun leaves through decides self-shadow:
        // the ray clears it exactly when it faces the sun.
        let ahead = 1e-4;
        let leaving = self.triangle_at(
            u + ahead * self.track.du * self.cell_size[0],
            v + ahead * self.track.dv * self.cell_size[1],
        );
        if self.mesh.flat_normal(leaving).dot(self.sun) <= 0.0 {
            return true;
        }
        let Some(view) = self.pass.views.first() else {
            return false;
        };
        let buffer = &self.pass.buffers[0];
        let p = self.point(u, v);
        let Some((sx, sy, _)) = view.project(p) else {
            return false;
        };
        // The four light-buffer samples around the pixel's position: the light saw these
        // triangles there, and the pixel's ray toward the sun is tested against them and
        // the triangles of the cells around them, which holds the occluder wherever one of
        // the samples fell on the occluding slope.
        let (x0, y0) = ((sx - 0.5).floor(), (sy - 0.5).floor());
        let (cols, rows) = (self.mesh.cols - 1, self.mesh.rows - 1);
        for (x, y) in [
            (x0, y0),
            (x0 + 1.0, y0),
            (x0, y0 + 1.0),
            (x0 + 1.0, y0 + 1.0),
        ] {
            if x < 0.0 || y < 0.0 || x >= buffer.width() as f64 || y >= buffer.height() as f64 {
                continue;
            }
            let Some(sample) = buffer.get(x as u32, y as u32) else {
                continue;
            };
            let cell = sample.id as usize / 2;
            let (ci, cj) = (cell % cols, cell / cols);
            for j in cj.saturating_sub(CANDIDATE_RING)..=(cj + CANDIDATE_RING).min(rows - 1) {
                for i in ci.saturating_sub(CANDIDATE_RING)..=(ci + CANDIDATE_RING).min(cols - 1) {
                    for t in [self.triangle(i, j, false), self.triangle(i, j, true)] {
                        if !self.touches(t, u, v)
                            // Beyond a millimetre, so the point's own neighbourhood does not
                            // shadow it.
                            && ray_triangle(
                                self.mesh.vertices(t),
                                &Ray { origin: p, dir: self.sun },
                                (GRAZE, f64::INFINITY),
                                true,
                            )
                            .is_some()
                        {
                            return true;
                        }
                    }
                }
            }
        }
        false
    }

    /// The surface point at (u, v) in the mesh's frame, on the plane of its triangle.
    fn point(&self, u: f64, v: f64) -> DVec3 {
        let t = self.triangle_at(u, v);
        let [a, b, c] = self.mesh.vertices(t);
        // Ground position, then the height on the triangle's plane there.
        let x = (u - self.half[0]) * self.cell_size[0];
        let y = (self.half[1] - v) * self.cell_size[1];
        let n = (b - a).cross(c - a);
        let z = if n.z.abs() > 1e-12 {
            a.z - (n.x * (x - a.x) + n.y * (y - a.y)) / n.z
        } else {
            a.z
        };
        DVec3::new(x, y, z)
    }
}

/// What two sweeps bounding the shadow height of [`SampleGrid`]'s surface decide for certain at
/// every DEM sample (see [`crate::accel::sun_sweep::certain`]): [`SampleGrid::in_shadow`] gives the same answer
/// wherever they are sure, and only the samples left unsure need its ray.
pub fn certain(dem: &Dem, exaggeration: f64, sun: DVec3) -> Vec<Certainty> {
    crate::accel::sun_sweep::certain(&height_grid(dem, exaggeration), sun, GRAZE)
}

/// The DEM's heights as the sweeps read them.
fn height_grid(dem: &Dem, exaggeration: f64) -> HeightGrid<'_> {
    HeightGrid {
        cols: dem.width,
        rows: dem.height,
        cell_size: dem.cell_size,
        heights: &dem.heights,
        scale: exaggeration,
    }
}

/// Cast shadows at every DEM sample by one sweep across the grid away from the sun, O(cells)
/// (see [`crate::accel::sun_sweep`]): a sample is in shadow when its clearance is below zero. The sweep
/// follows the triangle surface only approximately; its agreement with [`SampleGrid`] is measured
/// in the tests.
///
/// Only a block of lines is held at a time ([`crate::accel::sun_sweep::shadowed`]): on a grid of
/// 10^8 samples, whole-grid copies of the heights and clearances took gigabytes of fresh
/// pages and most of the time.
pub fn sweep(dem: &Dem, exaggeration: f64, sun: DVec3) -> Vec<bool> {
    crate::accel::sun_sweep::shadowed(&height_grid(dem, exaggeration), sun, GRAZE)
}
