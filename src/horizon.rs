//! Shadow clearance on a height grid by one sweep away from a sun, O(cells).
//!
//! Each grid point's *shadow height* is the lowest height a sun ray there clears all terrain
//! toward the sun at, `S(p) = max(z(p), S(q) - drop)`, where q is one grid line nearer the sun
//! along the ray and `drop` what the ray climbs between them. The *clearance* `z(p) - (S(q) -
//! drop)` is how far the point stands above the shadow cast on it: negative in shadow. S at
//! q, which falls between grid points, is interpolated linearly along its line, so the sweep
//! follows the triangle surface only approximately: the map uses it as it is, the 3-D view
//! sends an exact ray wherever the clearance is too close to zero to trust.
//!
//! For a sun of finite size the sweep can also carry each point's *reach*: the ground
//! distance to the terrain that sets its shadow height. A clearance c at reach D turns into
//! the sun's angular *margin* above the horizon, `altitude - atan(tan(altitude) - c / D)`,
//! which against the disc's radius gives the share of the disc in view. The terrain that sets
//! the shadow height is the horizon for rays at the sun's own altitude, so the margin is exact
//! where it is zero and first-order accurate across a penumbra.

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
    sweep(cols, rows, cell_size, height, sun, false).0
}

/// The clearances as [`clearance`] gives them and, when `with_reach`, each point's reach: the
/// ground distance in metres to the terrain that sets its shadow height (interpolated along
/// the grid line as the shadow height is), infinite where nothing does.
fn sweep(
    cols: usize,
    rows: usize,
    cell_size: [f64; 2],
    height: impl Fn(usize) -> f64,
    sun: DVec3,
    with_reach: bool,
) -> (Vec<f32>, Vec<f32>) {
    let mut clear = vec![f32::INFINITY; cols * rows];
    let mut reach = if with_reach {
        vec![f32::INFINITY; cols * rows]
    } else {
        Vec::new()
    };
    let ground = sun.x.hypot(sun.y);
    if ground <= 1e-12 || cols == 0 || rows == 0 || cell_size.iter().any(|c| *c <= 0.0) {
        return (clear, reach); // the sun overhead casts no shadow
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
    let step = 1.0 / d_major.abs(); // the ground that step covers, in metres
    let index = |major: usize, minor: usize| {
        if u_major {
            minor * cols + major
        } else {
            major * cols + minor
        }
    };
    let mut upstream = vec![f64::NEG_INFINITY; minor_len];
    let mut current = vec![0.0; minor_len];
    // The reach of each shadow height on the line upstream, and on the line being swept.
    let mut upstream_reach = vec![f64::INFINITY; if with_reach { minor_len } else { 0 }];
    let mut current_reach = upstream_reach.clone();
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
            let inside = m >= 0.0 && m <= (minor_len - 1) as f64;
            let (m0, f) = if inside {
                let m0 = m.floor() as usize;
                (m0, m - m0 as f64)
            } else {
                (0, 0.0)
            };
            let interpolate = |line: &[f64]| {
                let a = line[m0];
                let b = if m0 + 1 < minor_len { line[m0 + 1] } else { a };
                if f == 0.0 || a == b {
                    a
                } else {
                    a + (b - a) * f
                }
            };
            let above = if inside {
                interpolate(&upstream)
            } else {
                f64::NEG_INFINITY // the ray leaves the grid: nothing beyond it
            } - drop;
            clear[i] = (z - above) as f32;
            *s = z.max(above);
            if with_reach {
                let upstream_distance = if inside {
                    interpolate(&upstream_reach) + step
                } else {
                    f64::INFINITY
                };
                reach[i] = upstream_distance as f32;
                current_reach[minor] = if z >= above { 0.0 } else { upstream_distance };
            }
        }
        std::mem::swap(&mut upstream, &mut current);
        std::mem::swap(&mut upstream_reach, &mut current_reach);
    }
    (clear, reach)
}

/// The share of a disc of angular radius `radius` that stands above a straight horizon
/// `margin` below its centre (both in radians): the area of a circular segment.
pub fn disc_share(margin: f64, radius: f64) -> f64 {
    if radius <= 0.0 {
        return if margin > 0.0 { 1.0 } else { 0.0 };
    }
    let x = (margin / radius).clamp(-1.0, 1.0);
    0.5 + (x * (1.0 - x * x).sqrt() + x.asin()) / std::f64::consts::PI
}

/// The clearance of a mesh's vertices under a sun, and what it takes to read it anywhere.
pub struct Horizon {
    cols: usize,
    rows: usize,
    clearance: Vec<f32>,
    /// Each vertex's reach (see the module's docs); empty unless asked for.
    reach: Vec<f32>,
    /// The sun's altitude in radians and its tangent.
    altitude: f64,
    tan_altitude: f64,
    /// How far a sun ray climbs across one mesh spacing (the larger one).
    pub climb_per_spacing: f64,
}

/// Where a point falls in the grid: its cell's corner (i, j) and the fractions across it.
#[derive(Clone, Copy, Debug)]
pub struct CellPosition {
    pub i: usize,
    pub j: usize,
    pub fu: f64,
    pub fv: f64,
}

impl Horizon {
    /// The clearances alone: what a sun of no size needs.
    pub fn of_mesh(mesh: &Mesh, sun: DVec3) -> Horizon {
        Horizon::sweep_mesh(mesh, sun, false)
    }

    /// The clearances and the reaches: what a sun's disc needs for its penumbrae.
    pub fn of_mesh_with_reach(mesh: &Mesh, sun: DVec3) -> Horizon {
        Horizon::sweep_mesh(mesh, sun, true)
    }

    fn sweep_mesh(mesh: &Mesh, sun: DVec3, with_reach: bool) -> Horizon {
        let (clearance, reach) = sweep(
            mesh.cols,
            mesh.rows,
            mesh.spacing,
            |i| mesh.positions[i].z as f64,
            sun,
            with_reach,
        );
        let ground = sun.x.hypot(sun.y);
        let altitude = sun.z.atan2(ground);
        Horizon {
            cols: mesh.cols,
            rows: mesh.rows,
            clearance,
            reach,
            altitude,
            tan_altitude: altitude.tan(),
            climb_per_spacing: if ground > 1e-12 {
                sun.z / ground * mesh.spacing[0].max(mesh.spacing[1])
            } else {
                f64::INFINITY
            },
        }
    }

    /// The clearances at the four corners of the grid cell that holds grid position (u, v)
    /// (from [`Mesh::grid_position`]), or None off the grid.
    pub fn corners(&self, position: (f64, f64)) -> Option<[f64; 4]> {
        let cell = self.cell(position)?;
        Some(self.corner_indices(cell).map(|k| self.clearance[k] as f64))
    }

    /// The cell that holds grid position (u, v), or None off the grid.
    pub fn cell(&self, (u, v): (f64, f64)) -> Option<CellPosition> {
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
        Some(CellPosition {
            i,
            j,
            fu: u - i as f64,
            fv: v - j as f64,
        })
    }

    /// The vertex indices of a cell's corners: (i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1).
    fn corner_indices(&self, c: CellPosition) -> [usize; 4] {
        let a = c.j * self.cols + c.i;
        [a, a + 1, a + self.cols, a + self.cols + 1]
    }

    /// The sun's margin above the horizon (radians) at the corners of `cell`, each for its
    /// clearance moved by `shift` metres: infinite where nothing stands toward the sun. None
    /// unless the sweep kept the reaches.
    pub fn corner_margins(&self, cell: CellPosition, shift: f64) -> Option<[f64; 4]> {
        if self.reach.is_empty() {
            return None;
        }
        Some(self.corner_indices(cell).map(|k| {
            let (c, d) = (self.clearance[k] as f64 + shift, self.reach[k] as f64);
            if !c.is_finite() || !d.is_finite() || d <= 0.0 {
                return f64::INFINITY;
            }
            self.altitude - (self.tan_altitude - c / d).atan()
        }))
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
    fn the_reach_is_the_distance_to_the_wall_and_the_margin_its_angle() {
        // The same wall: east of it the horizon is the wall's top, 100 m up at 10 m per column.
        let (cols, rows) = (20, 3);
        let height = |i: usize| if i % cols == 2 { 100.0 } else { 0.0 };
        let sun = DVec3::new(-1.0, 0.0, 1.0).normalize();
        let (c, reach) = sweep(cols, rows, [10.0, 10.0], height, sun, true);
        assert_eq!(c, clearance(cols, rows, [10.0, 10.0], height, sun));
        for col in 3..=11 {
            let d = 10.0 * (col - 2) as f32;
            assert!(
                (reach[cols + col] - d).abs() < 1e-3,
                "{col}: {}",
                reach[cols + col]
            );
        }
        let mesh_like = Horizon {
            cols,
            rows,
            clearance: c,
            reach,
            altitude: std::f64::consts::FRAC_PI_4,
            tan_altitude: 1.0,
            climb_per_spacing: 10.0,
        };
        let cell = mesh_like.cell((6.0, 1.0)).unwrap();
        let margin = mesh_like.corner_margins(cell, 0.0).unwrap()[0];
        let horizon = (100.0f64 / 40.0).atan();
        assert!((margin - (std::f64::consts::FRAC_PI_4 - horizon)).abs() < 1e-6);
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

    #[test]
    fn an_overhead_sun_clears_everything() {
        let c = clearance(4, 4, [1.0, 1.0], |i| i as f64, DVec3::Z);
        assert!(c.iter().all(|c| *c == f32::INFINITY));
    }
}
