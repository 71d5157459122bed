//! Shadow clearance on a height grid by one sweep away from a sun, O(cells).
//!
//! Each grid point's *shadow height* is the lowest height a sun ray there clears all terrain
//! toward the sun at, `S(p) = max(z(p), S(q) - drop)`, where q is one grid line nearer the sun
//! along the ray and `drop` what the ray climbs between them. The *clearance* `z(p) - (S(q) -
//! drop)` is how far the point stands above the shadow cast on it: negative in shadow. S at
//! q, which falls between grid points, is interpolated linearly along its line, so the sweep
//! follows the triangle surface only approximately: the map uses it as it is, the 3-D view
//! sends an exact ray wherever the clearance is too close to zero to trust.

use glam::DVec3;

use crate::mesh::Mesh;

/// The clearance of every point of a `cols` x `rows` grid (row 0 north, `cell_size` metres
/// east and south between points) under a sun in `sun` (unit, x east, y north, z up).
/// Points with nothing between them and the sun get `f32::INFINITY`.
pub fn clearance(
    cols: usize,
    rows: usize,
    cell_size: [f64; 2],
    height: impl Fn(usize) -> f64,
    sun: DVec3,
) -> Vec<f32> {
    let mut clear = vec![f32::INFINITY; cols * rows];
    let ground = sun.x.hypot(sun.y);
    if ground <= 1e-12 || cols == 0 || rows == 0 || cell_size.iter().any(|c| *c <= 0.0) {
        return clear; // the sun overhead casts no shadow
    }
    // Grid steps per metre of ground toward the sun; rows run south.
    let (du, dv) = (
        sun.x / ground / cell_size[0],
        -sun.y / ground / cell_size[1],
    );
    let u_major = du.abs() >= dv.abs();
    let (major_len, minor_len, d_major, d_minor) = if u_major {
        (cols, rows, du, dv)
    } else {
        (rows, cols, dv, du)
    };
    let offset = d_minor / d_major.abs(); // minor-axis shift per major step toward the sun
    let drop = sun.z / ground / d_major.abs(); // how much the ray climbs over that step
    let index = |major: usize, minor: usize| {
        if u_major {
            minor * cols + major
        } else {
            major * cols + minor
        }
    };
    let mut upstream = vec![f64::NEG_INFINITY; minor_len];
    let mut current = vec![0.0; minor_len];
    let lines: Vec<usize> = if d_major > 0.0 {
        (0..major_len).rev().collect()
    } else {
        (0..major_len).collect()
    };
    for major in lines {
        for (minor, s) in current.iter_mut().enumerate() {
            let i = index(major, minor);
            let z = height(i);
            let m = minor as f64 + offset;
            let above = if m < 0.0 || m > (minor_len - 1) as f64 {
                f64::NEG_INFINITY // the ray leaves the grid: nothing beyond it
            } else {
                let m0 = m.floor() as usize;
                let f = m - m0 as f64;
                let a = upstream[m0];
                let b = if m0 + 1 < minor_len {
                    upstream[m0 + 1]
                } else {
                    a
                };
                if f == 0.0 || a == b {
                    a
                } else {
                    a + (b - a) * f
                }
            } - drop;
            clear[i] = (z - above) as f32;
            *s = z.max(above);
        }
        std::mem::swap(&mut upstream, &mut current);
    }
    clear
}

/// The clearance of a mesh's vertices under a sun, and what it takes to read it anywhere.
pub struct Horizon {
    cols: usize,
    rows: usize,
    clearance: Vec<f32>,
    /// How far a sun ray climbs across one mesh spacing (the larger one).
    pub climb_per_spacing: f64,
}

impl Horizon {
    pub fn of_mesh(mesh: &Mesh, sun: DVec3) -> Horizon {
        let clearance = clearance(
            mesh.cols,
            mesh.rows,
            mesh.spacing,
            |i| mesh.positions[i].z as f64,
            sun,
        );
        let ground = sun.x.hypot(sun.y);
        Horizon {
            cols: mesh.cols,
            rows: mesh.rows,
            clearance,
            climb_per_spacing: if ground > 1e-12 {
                sun.z / ground * mesh.spacing[0].max(mesh.spacing[1])
            } else {
                f64::INFINITY
            },
        }
    }

    /// The clearances at the four corners of the grid cell that holds grid position (u, v)
    /// (from [`Mesh::grid_position`]), or None off the grid.
    pub fn corners(&self, (u, v): (f64, f64)) -> Option<[f64; 4]> {
        if self.cols < 2 || self.rows < 2 {
            return None;
        }
        let (cols, rows) = ((self.cols - 1) as f64, (self.rows - 1) as f64);
        // Points on the last grid line belong to the last cell; NaN fails every comparison.
        if !(u >= 0.0 && v >= 0.0 && u <= cols && v <= rows) {
            return None;
        }
        let (i, j) = (
            (u as usize).min(self.cols - 2),
            (v as usize).min(self.rows - 2),
        );
        let c = |i: usize, j: usize| self.clearance[j * self.cols + i] as f64;
        Some([c(i, j), c(i + 1, j), c(i, j + 1), c(i + 1, j + 1)])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_wall_casts_its_shadow_and_the_clearance_grows_with_the_climb() {
        // A 100 m wall along column 2 of a 10 m grid, the sun due west 45 degrees up.
        let (cols, rows) = (20, 3);
        let height = |i: usize| if i % cols == 2 { 100.0 } else { 0.0 };
        let sun = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let c = clearance(cols, rows, [10.0, 10.0], height, sun);
        let at = |col: usize| c[cols + col];
        assert_eq!(at(0), f32::INFINITY); // nothing west of the first column
        for col in 3..=11 {
            let expected = -100.0 + 10.0 * (col - 2) as f32;
            assert!((at(col) - expected).abs() < 1e-3, "{col}: {}", at(col));
        }
        // Beyond the shadow (100 m at 45 degrees) the ray climbs freely above the ground.
        assert!(at(13) > 0.0);
    }

    #[test]
    fn an_overhead_sun_clears_everything() {
        let c = clearance(4, 4, [1.0, 1.0], |i| i as f64, DVec3::Z);
        assert!(c.iter().all(|c| *c == f32::INFINITY));
    }
}
