//! The terrain as a solid block to print or share: its surface ([`super::tin`], within an
//! error bound), walls straight down from the surface's border to a flat bottom a chosen
//! thickness below the lowest point, and the bottom itself.
//!
//! The model is in millimetres, x east, y north, z up from the bottom, its longer horizontal
//! side as long as asked (sample centre to sample centre). The walls take every vertex of the
//! surface's border, and the bottom is a fan from its centre to every vertex of the walls'
//! foot, so the block is closed: each side of a triangle is a side of exactly one other, run
//! the other way, and every triangle faces out.

use super::tin::{Tin, TinError, triangulate};
use crate::dem::Dem;

/// The shape of the block.
#[derive(Clone, Debug, PartialEq)]
pub struct SolidSettings {
    /// The model's longer horizontal side, millimetres. Default: 150.
    pub size_mm: f64,
    /// Vertical exaggeration. Default: 1.
    pub exaggeration: f64,
    /// The bottom's depth below the terrain's lowest point, millimetres. Default: 5.
    pub base_mm: f64,
    /// The farthest any DEM sample may lie above or below the surface, in the terrain's
    /// metres (before the exaggeration). Default: 5, within the vertical error of the global
    /// DEMs of 30 to 90 m cells (SRTM's specification: 16 m at 90 %), and at 150 mm across
    /// such a tile a few thousandths of a millimetre.
    pub max_error_m: f64,
}

impl Default for SolidSettings {
    fn default() -> Self {
        SolidSettings {
            size_mm: 150.0,
            exaggeration: 1.0,
            base_mm: 5.0,
            max_error_m: 5.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolidError {
    #[error("meshing {dem}: the size must be a positive number of millimetres, got {size}")]
    BadSize { dem: String, size: f64 },
    #[error("meshing {dem}: the exaggeration must be a positive number, got {exaggeration}")]
    BadExaggeration { dem: String, exaggeration: f64 },
    #[error("meshing {dem}: the base must be a positive number of millimetres thick, got {base}")]
    BadBase { dem: String, base: f64 },
    #[error(transparent)]
    Tin(#[from] TinError),
}

/// The block: its surface's vertices placed in millimetres, with the surface's border.
#[derive(Clone, Debug, PartialEq)]
pub struct Solid {
    /// The surface: each vertex's sample, its triangles and the error measured.
    pub tin: Tin,
    /// Each of the surface's vertices in millimetres.
    pub top: Vec<[f64; 3]>,
    /// The surface's vertices round its border, counter-clockwise seen from above.
    pub rim: Vec<u32>,
    /// The block's size in millimetres: east-west, north-south, and bottom to highest point.
    pub extent_mm: [f64; 3],
    /// Millimetres a metre of the terrain takes, across (up, it is times the exaggeration).
    pub mm_per_metre: f64,
}

/// A closed triangle mesh: positions and their triangles, each facing out.
#[derive(Clone, Debug, PartialEq)]
pub struct ClosedMesh {
    pub positions: Vec<[f64; 3]>,
    pub triangles: Vec<[u32; 3]>,
}

/// The block of `dem` shaped by `settings`.
pub fn solid(dem: &Dem, settings: &SolidSettings) -> Result<Solid, SolidError> {
    let positive = |x: f64| x.is_finite() && x > 0.0;
    let name = || dem.source.clone();
    if !positive(settings.size_mm) {
        return Err(SolidError::BadSize {
            dem: name(),
            size: settings.size_mm,
        });
    }
    if !positive(settings.exaggeration) {
        return Err(SolidError::BadExaggeration {
            dem: name(),
            exaggeration: settings.exaggeration,
        });
    }
    if !positive(settings.base_mm) {
        return Err(SolidError::BadBase {
            dem: name(),
            base: settings.base_mm,
        });
    }
    let tin = triangulate(dem, settings.max_error_m)?;
    let (east, south) = dem.extent();
    let mm_per_metre = settings.size_mm / east.max(south);
    // Every height, filled voids included: fill stays within the valid heights.
    let lowest = dem.heights.iter().copied().fold(f32::INFINITY, f32::min);
    let up = settings.exaggeration * mm_per_metre;
    let last_row = (dem.height - 1) as f64;
    let top: Vec<[f64; 3]> = tin
        .vertices
        .iter()
        .map(|&[col, row]| {
            let h = f64::from(dem.at(col as usize, row as usize)) - f64::from(lowest);
            [
                f64::from(col) * dem.cell_size[0] * mm_per_metre,
                (last_row - f64::from(row)) * dem.cell_size[1] * mm_per_metre,
                settings.base_mm + h * up,
            ]
        })
        .collect();
    let rim = rim(&tin, dem.width as u32, dem.height as u32);
    let highest = top.iter().map(|p| p[2]).fold(settings.base_mm, f64::max);
    Ok(Solid {
        extent_mm: [east * mm_per_metre, south * mm_per_metre, highest],
        tin,
        top,
        rim,
        mm_per_metre,
    })
}

/// The vertices of the border of a `width` x `height` grid's surface in order, from the
/// south-west corner east, then north, west and south again.
fn rim(tin: &Tin, width: u32, height: u32) -> Vec<u32> {
    let (last_col, last_row) = (width - 1, height - 1);
    let on_border = |[c, r]: [u32; 2]| c == 0 || r == 0 || c == last_col || r == last_row;
    let mut at: std::collections::HashMap<[u32; 2], u32> = tin
        .vertices
        .iter()
        .enumerate()
        .filter(|(_, s)| on_border(**s))
        .map(|(v, s)| (*s, v as u32))
        .collect();
    let south = (0..last_col).map(|c| [c, last_row]);
    let east = (1..=last_row).rev().map(|r| [last_col, r]);
    let north = (1..=last_col).rev().map(|c| [c, 0]);
    let west = (0..last_row).map(|r| [0, r]);
    south
        .chain(east)
        .chain(north)
        .chain(west)
        .filter_map(|s| at.remove(&s))
        .collect()
}

impl Solid {
    /// The bottom's corner under rim vertex `v`.
    fn foot(&self, v: u32) -> [f64; 3] {
        let [x, y, _] = self.top[v as usize];
        [x, y, 0.0]
    }

    /// The rim's sides in order, each from a vertex to the next counter-clockwise.
    pub fn rim_sides(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        let n = self.rim.len();
        (0..n).map(move |k| (self.rim[k], self.rim[(k + 1) % n]))
    }

    /// The walls, each side of the rim down to the bottom: for each side, its top two
    /// corners and its foot's two, counter-clockwise seen from outside.
    pub fn walls(&self) -> impl Iterator<Item = [[f64; 3]; 4]> + '_ {
        self.rim_sides().map(|(p, q)| {
            [
                self.top[q as usize],
                self.top[p as usize],
                self.foot(p),
                self.foot(q),
            ]
        })
    }

    /// The centre of the bottom, the fan's hub.
    pub fn bottom_centre(&self) -> [f64; 3] {
        [self.extent_mm[0] / 2.0, self.extent_mm[1] / 2.0, 0.0]
    }

    /// The whole block as one closed mesh: the surface, then the walls, then the bottom.
    pub fn closed(&self) -> ClosedMesh {
        let mut positions = self.top.clone();
        let feet = positions.len() as u32;
        positions.extend(self.rim.iter().map(|v| self.foot(*v)));
        let hub = positions.len() as u32;
        positions.push(self.bottom_centre());
        let mut triangles = self.tin.triangles.clone();
        let n = self.rim.len() as u32;
        for (k, (p, q)) in self.rim_sides().enumerate() {
            let k = k as u32;
            let (p_foot, q_foot) = (feet + k, feet + (k + 1) % n);
            // The surface runs p to q along this side; the wall runs it back, then down.
            triangles.push([q, p, p_foot]);
            triangles.push([q, p_foot, q_foot]);
            // Seen from below, the bottom runs q's foot back to p's.
            triangles.push([hub, q_foot, p_foot]);
        }
        ClosedMesh {
            positions,
            triangles,
        }
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    fn hill(width: usize, height: usize) -> Dem {
        let heights = (0..width * height)
            .map(|i| {
                let (c, r) = ((i % width) as f64 - 20.0, (i / width) as f64 - 12.0);
                (400.0 + 300.0 * (-(c * c + r * r) / 150.0).exp()) as f32
            })
            .collect();
        Dem::from_heights(width, height, heights, [30.0, 20.0])
    }

    fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }

    fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    }

    #[test]
    fn the_block_is_closed_faces_out_and_has_the_size_asked() {
        let dem = hill(41, 25);
        let settings = SolidSettings {
            size_mm: 120.0,
            exaggeration: 2.0,
            base_mm: 4.0,
            max_error_m: 3.0,
        };
        let solid = solid(&dem, &settings).unwrap();
        let mesh = solid.closed();
        let mut sides: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &mesh.triangles {
            for k in 0..3 {
                *sides.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(p, q), &n) in &sides {
            assert_eq!(n, 1, "side {p}-{q} run twice one way");
            assert_eq!(
                sides.get(&(q, p)),
                Some(&1),
                "side {p}-{q} has one triangle"
            );
        }
        // The volume by the divergence theorem is positive when the triangles face out, and
        // lies between the base's slab and the block up to the highest point.
        let volume: f64 = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
                let n = cross(sub(b, a), sub(c, a));
                (a[0] * n[0] + a[1] * n[1] + a[2] * n[2]) / 6.0
            })
            .sum();
        let [x, y, z] = solid.extent_mm;
        assert!(
            volume > x * y * settings.base_mm && volume < x * y * z,
            "{volume}"
        );
        assert!((x - 120.0).abs() < 1e-9 && (y - 120.0 * 24.0 * 20.0 / (40.0 * 30.0)).abs() < 1e-9);
        // The summit may be cut by up to the error allowed, no more.
        let relief = 300.0 * (1.0 - (-(20.0f64 * 20.0 + 12.0 * 12.0) / 150.0).exp());
        let up = 2.0 * solid.mm_per_metre;
        let expected_z = 4.0 + relief * up;
        // (Heights are f32: a millionth more.)
        assert!(
            z <= expected_z * (1.0 + 1e-6) && z >= expected_z - 3.0 * up,
            "{z} against {expected_z}"
        );
    }

    #[test]
    fn bad_shapes_are_refused_naming_the_dem() {
        let mut dem = hill(9, 9);
        dem.source = "hill.tif".into();
        let refused = |change: fn(&mut SolidSettings)| {
            let mut settings = SolidSettings::default();
            change(&mut settings);
            let err = solid(&dem, &settings).unwrap_err();
            assert!(err.to_string().contains("hill.tif"), "{err}");
            err
        };
        assert!(matches!(
            refused(|s| s.size_mm = 0.0),
            SolidError::BadSize { .. }
        ));
        assert!(matches!(
            refused(|s| s.exaggeration = -1.0),
            SolidError::BadExaggeration { .. }
        ));
        assert!(matches!(
            refused(|s| s.base_mm = f64::NAN),
            SolidError::BadBase { .. }
        ));
        assert!(matches!(
            refused(|s| s.max_error_m = -1.0),
            SolidError::Tin(_)
        ));
    }
}
