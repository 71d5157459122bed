//! The terrain's surface as a triangulated irregular network whose triangle count is set by
//! a vertical error bound, not by the grid: no DEM sample lies further above or below the
//! triangles than the bound, and flat ground takes few triangles where rough ground takes many.
//!
//! The triangles are right-angled and isosceles, each split in two at the middle of its
//! longest side (a right-triangulated irregular network; Evans, Kirkpatrick and Townsend,
//! "Right-triangulated irregular networks", Algorithmica 2001, as Mapbox's Martini builds
//! it). The grid is cut into square tiles of power-of-two sides (at most [`TILE`] cells; the
//! east and south remainders into smaller squares), each starting as two triangles across its
//! diagonal. Every triangle of every level has an error: the most any sample in it lies off
//! its plane, measured over every sample. It is stored at the middle of the triangle's
//! longest side, as the larger of the two triangles' that share that side and of the
//! triangles split from them, so that
//! - two triangles that share a side are split together (one number decides both), and
//! - a triangle is split whenever one of the triangles inside it would be,
//!
//! which leaves no vertex in the middle of another triangle's side: the network has no
//! cracks. Each tile's corners count as infinitely wrong, so a tile beside smaller ones is
//! split down to their corners. A triangle is split while its error exceeds the bound; the
//! triangles kept are then each within it, measured.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;

use crate::dem::Dem;

/// The longest side of a tile in cells: a flat 256 x 256 cells takes two triangles.
pub const TILE: usize = 256;

/// The most samples a DEM meshed whole may have (8192^2): meshing takes eight bytes a sample
/// beside its height (its error and its vertex number), and even at a bound of zero the
/// triangles (two a cell, twelve bytes each) stay within a few gigabytes.
pub const MAX_SAMPLES: usize = 1 << 26;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TinError {
    #[error("meshing {dem}: the error bound must be zero or more metres, got {bound}")]
    BadBound { dem: String, bound: f64 },
    #[error("meshing {dem}: {width} x {height} samples is too small a DEM (at least 2 x 2)")]
    TooSmall {
        dem: String,
        width: usize,
        height: usize,
    },
    #[error(
        "meshing {dem}: {width} x {height} samples is more than the {limit} a mesh is made of; \
         crop or resample the DEM first"
    )]
    TooLarge {
        dem: String,
        width: usize,
        height: usize,
        limit: usize,
    },
}

/// The terrain's surface, triangulated.
#[derive(Clone, Debug, PartialEq)]
pub struct Tin {
    /// The DEM sample (column, row) under each vertex.
    pub vertices: Vec<[u32; 2]>,
    /// Vertex numbers, counter-clockwise seen from above with north up.
    pub triangles: Vec<[u32; 3]>,
    /// The farthest any sample lies above or below the triangles, in metres (measured).
    pub max_error_m: f64,
}

/// The surface of `dem` in as few of these triangles as keep every sample within
/// `max_error_m` metres of it, vertically.
pub fn triangulate(dem: &Dem, max_error_m: f64) -> Result<Tin, TinError> {
    if !(max_error_m >= 0.0 && max_error_m.is_finite()) {
        return Err(TinError::BadBound {
            dem: dem.source.clone(),
            bound: max_error_m,
        });
    }
    let (width, height) = (dem.width, dem.height);
    if width < 2 || height < 2 {
        return Err(TinError::TooSmall {
            dem: dem.source.clone(),
            width,
            height,
        });
    }
    if width.saturating_mul(height) > MAX_SAMPLES {
        return Err(TinError::TooLarge {
            dem: dem.source.clone(),
            width,
            height,
            limit: MAX_SAMPLES,
        });
    }
    let tiles = tiles(width - 1, height - 1);
    let errors = Errors::find(dem, &tiles);
    let mut tin = Tin {
        vertices: Vec::new(),
        triangles: Vec::new(),
        max_error_m: 0.0,
    };
    let mut vertex_of = vec![u32::MAX; width * height];
    for tile in &tiles {
        for top in tile.halves() {
            keep(top, &errors, width, max_error_m, &mut vertex_of, &mut tin);
        }
    }
    tin.max_error_m = tin
        .triangles
        .par_iter()
        .map(|t| plane_error(dem, t.map(|v| tin.vertices[v as usize])))
        .reduce(|| 0.0, f64::max);
    Ok(tin)
}

/// Splits `triangle` while its error is above `bound`, adding what is kept to `tin`.
fn keep(
    triangle: Triangle,
    errors: &Errors,
    width: usize,
    bound: f64,
    vertex_of: &mut [u32],
    tin: &mut Tin,
) {
    if let Some(children) = triangle.children()
        && f64::from(errors.get(triangle.middle(width))) > bound
    {
        for child in children {
            keep(child, errors, width, bound, vertex_of, tin);
        }
        return;
    }
    let mut vertex = |[col, row]: [u32; 2]| {
        let at = &mut vertex_of[row as usize * width + col as usize];
        if *at == u32::MAX {
            *at = tin.vertices.len() as u32;
            tin.vertices.push([col, row]);
        }
        *at
    };
    let [a, b, c] = counter_clockwise(triangle.corners());
    tin.triangles.push([vertex(a), vertex(b), vertex(c)]);
}

/// A square of `side` cells (a power of two) with its north-west corner at sample `origin`.
#[derive(Clone, Copy, Debug)]
struct Tile {
    origin: [u32; 2],
    side: u32,
}

impl Tile {
    /// The tile's two triangles, across its diagonal from north-west to south-east.
    fn halves(&self) -> [Triangle; 2] {
        let [c, r] = self.origin;
        let s = self.side;
        [
            Triangle {
                a: [c, r],
                b: [c + s, r + s],
                right: [c + s, r],
            },
            Triangle {
                a: [c + s, r + s],
                b: [c, r],
                right: [c, r + s],
            },
        ]
    }

    /// Calls `visit` on each triangle `depth` splits below the tile's halves.
    fn each_at(&self, depth: u32, visit: &mut impl FnMut(Triangle)) {
        fn descend(t: Triangle, depth: u32, visit: &mut impl FnMut(Triangle)) {
            match (depth, t.children()) {
                (0, _) => visit(t),
                (_, Some(children)) => children
                    .into_iter()
                    .for_each(|c| descend(c, depth - 1, visit)),
                (_, None) => {}
            }
        }
        for half in self.halves() {
            descend(half, depth, visit);
        }
    }

    /// How many splits take the tile's halves down to triangles whose legs are one cell.
    fn depth(&self) -> u32 {
        2 * self.side.trailing_zeros()
    }
}

/// The tiles of a grid of `cols` x `rows` cells: bands of the largest powers of two that
/// fit, up to [`TILE`], each crossing of two bands cut into squares of the narrower one.
fn tiles(cols: usize, rows: usize) -> Vec<Tile> {
    let bands = |mut n: usize| {
        let mut out = Vec::new();
        let mut start = 0;
        while n > 0 {
            let side = TILE.min(1 << n.ilog2());
            out.push((start as u32, side as u32));
            (start, n) = (start + side, n - side);
        }
        out
    };
    let mut tiles = Vec::new();
    for &(row, height) in &bands(rows) {
        for &(col, width) in &bands(cols) {
            let side = width.min(height);
            for j in (0..height).step_by(side as usize) {
                for i in (0..width).step_by(side as usize) {
                    tiles.push(Tile {
                        origin: [col + i, row + j],
                        side,
                    });
                }
            }
        }
    }
    tiles
}

/// Each sample's error as the middle of triangles' longest sides (see the module's doc);
/// zero for samples that are no such middle, infinite at the tiles' corners.
struct Errors {
    /// f32 bits: for numbers of zero or more their order is the numbers' order, so that the
    /// tiles, made on every thread, raise the errors of the sides they share by `fetch_max`.
    bits: Vec<AtomicU32>,
}

impl Errors {
    fn find(dem: &Dem, tiles: &[Tile]) -> Errors {
        let width = dem.width;
        let errors = Errors {
            bits: (0..dem.width * dem.height)
                .map(|_| AtomicU32::new(0))
                .collect(),
        };
        for tile in tiles {
            for t in tile.halves() {
                for [c, r] in [t.a, t.b, t.right] {
                    errors.raise(r as usize * width + c as usize, f32::INFINITY);
                }
            }
        }
        // Smallest triangles first, across all tiles at once: a triangle's error takes in its
        // children's, which must then already hold their neighbours'. Triangles of one size
        // lie at one depth below their tile's halves, counted from the tile's own depth.
        let deepest = tiles.iter().map(Tile::depth).max().unwrap_or(0);
        for from_bottom in 1..=deepest {
            tiles
                .par_iter()
                .filter(|tile| tile.depth() >= from_bottom)
                .for_each(|tile| {
                    tile.each_at(tile.depth() - from_bottom, &mut |t| {
                        let children = t.children().map_or(0.0, |children| {
                            children
                                .iter()
                                .filter(|c| c.children().is_some())
                                .map(|c| errors.get(c.middle(width)))
                                .fold(0.0, f32::max)
                        });
                        let own = rounded_up(plane_error(dem, t.corners()));
                        errors.raise(t.middle(width), own.max(children));
                    });
                });
        }
        errors
    }

    fn get(&self, sample: usize) -> f32 {
        f32::from_bits(self.bits[sample].load(Ordering::Relaxed))
    }

    fn raise(&self, sample: usize, error: f32) {
        self.bits[sample].fetch_max(error.to_bits(), Ordering::Relaxed);
    }
}

/// `e` as an f32 no smaller than it, so that a stored error never passes a bound the exact
/// one fails.
fn rounded_up(e: f64) -> f32 {
    let near = e as f32;
    if f64::from(near) < e {
        near.next_up()
    } else {
        near
    }
}

/// A right isosceles triangle of samples: `a` and `b` end its longest side, `right` is the
/// corner opposite.
#[derive(Clone, Copy, Debug)]
struct Triangle {
    a: [u32; 2],
    b: [u32; 2],
    right: [u32; 2],
}

impl Triangle {
    fn corners(&self) -> [[u32; 2]; 3] {
        [self.a, self.b, self.right]
    }

    /// The sample number of the middle of the longest side.
    fn middle(&self, width: usize) -> usize {
        let [c, r] = [(self.a[0] + self.b[0]) / 2, (self.a[1] + self.b[1]) / 2];
        r as usize * width + c as usize
    }

    /// The two halves either side of the line from `right` to the longest side's middle, or
    /// `None` for a triangle whose legs are one cell, which is a cell's half.
    fn children(&self) -> Option<[Triangle; 2]> {
        let leg = self.a[0].abs_diff(self.right[0]) + self.a[1].abs_diff(self.right[1]);
        if leg <= 1 {
            return None;
        }
        let middle = [(self.a[0] + self.b[0]) / 2, (self.a[1] + self.b[1]) / 2];
        Some([
            Triangle {
                a: self.right,
                b: self.a,
                right: middle,
            },
            Triangle {
                a: self.b,
                b: self.right,
                right: middle,
            },
        ])
    }
}

/// The farthest any sample in the triangle of samples `corners` (on its sides included)
/// lies above or below the plane through its corners, in metres.
fn plane_error(dem: &Dem, corners: [[u32; 2]; 3]) -> f64 {
    let [p, q, r] = counter_clockwise(corners);
    let area = twice_area(p, q, r) as f64;
    let height = |s: [u32; 2]| f64::from(dem.at(s[0] as usize, s[1] as usize));
    let (hp, hq, hr) = (height(p), height(q), height(r));
    let (lo, hi) = (
        [p[0].min(q[0]).min(r[0]), p[1].min(q[1]).min(r[1])],
        [p[0].max(q[0]).max(r[0]), p[1].max(q[1]).max(r[1])],
    );
    let mut worst = 0.0f64;
    for row in lo[1]..=hi[1] {
        for col in lo[0]..=hi[0] {
            let s = [col, row];
            // The corners' weights, exact in integers: all at least zero inside.
            let (wp, wq, wr) = (
                twice_area(q, r, s),
                twice_area(r, p, s),
                twice_area(p, q, s),
            );
            if wp < 0 || wq < 0 || wr < 0 {
                continue;
            }
            let plane = (wp as f64 * hp + wq as f64 * hq + wr as f64 * hr) / area;
            worst = worst.max((height(s) - plane).abs());
        }
    }
    worst
}

/// Three corners counter-clockwise seen from above with north up (rows run south).
fn counter_clockwise([p, q, r]: [[u32; 2]; 3]) -> [[u32; 2]; 3] {
    if twice_area(p, q, r) > 0 {
        [p, q, r]
    } else {
        [p, r, q]
    }
}

/// Twice the signed area of triangle p q r of samples, positive counter-clockwise seen from
/// above with north up (columns east, rows south).
fn twice_area(p: [u32; 2], q: [u32; 2], r: [u32; 2]) -> i64 {
    let (px, py) = (i64::from(p[0]), -i64::from(p[1]));
    let (qx, qy) = (i64::from(q[0]), -i64::from(q[1]));
    let (rx, ry) = (i64::from(r[0]), -i64::from(r[1]));
    (qx - px) * (ry - py) - (qy - py) * (rx - px)
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::*;

    /// Bumpy ground of `width` x `height` samples with a flat plain in its west half.
    fn terrain(width: usize, height: usize) -> Dem {
        let heights = (0..width * height)
            .map(|i| {
                let (c, r) = ((i % width) as f64, (i / width) as f64);
                if c < width as f64 / 2.0 {
                    100.0
                } else {
                    (100.0
                        + 30.0 * (c * 0.21).sin() * (r * 0.17).cos()
                        + 7.0 * (c * r * 0.05).sin()) as f32
                }
            })
            .collect();
        Dem::from_heights(width, height, heights, [30.0, 30.0])
    }

    /// Every side of every triangle is a side of exactly one other, run the other way: the
    /// surface has no crack and one orientation, and only the grid's border is left open.
    fn assert_crack_free(tin: &Tin, width: usize, height: usize) {
        let mut sides: HashMap<(u32, u32), usize> = HashMap::new();
        for t in &tin.triangles {
            for k in 0..3 {
                *sides.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(p, q), &n) in &sides {
            assert_eq!(n, 1, "side {p}-{q} twice one way");
            if sides.contains_key(&(q, p)) {
                continue;
            }
            let ([pc, pr], [qc, qr]) = (tin.vertices[p as usize], tin.vertices[q as usize]);
            let on_border = |c: u32, r: u32| {
                c == 0 || r == 0 || c as usize == width - 1 || r as usize == height - 1
            };
            assert!(
                on_border(pc, pr) && on_border(qc, qr) && (pc == qc || pr == qr),
                "side {:?}-{:?} has one triangle, inside the grid",
                [pc, pr],
                [qc, qr]
            );
        }
        let area: i64 = tin
            .triangles
            .iter()
            .map(|t| {
                twice_area(
                    tin.vertices[t[0] as usize],
                    tin.vertices[t[1] as usize],
                    tin.vertices[t[2] as usize],
                )
            })
            .inspect(|a| assert!(*a > 0, "a triangle clockwise or of no area"))
            .sum();
        assert_eq!(
            area,
            2 * ((width - 1) * (height - 1)) as i64,
            "covers the grid once"
        );
    }

    #[test]
    fn the_network_has_no_crack_and_keeps_within_its_bound_at_every_size() {
        // Tiles of many sizes: 300 cells are 256 + 32 + 8 + 4, 77 are 64 + 8 + 4 + 1.
        for (width, height) in [(301, 78), (78, 301), (2, 2), (3, 9), (65, 65)] {
            let dem = terrain(width, height);
            for bound in [0.0, 0.5, 4.0, 1e9] {
                let tin = triangulate(&dem, bound).unwrap();
                assert_crack_free(&tin, width, height);
                assert!(
                    tin.max_error_m <= bound,
                    "{width} x {height} at {bound}: {}",
                    tin.max_error_m
                );
            }
        }
    }

    #[test]
    fn a_looser_bound_takes_fewer_triangles_and_a_plane_takes_two() {
        let dem = terrain(257, 257);
        let counts: Vec<usize> = [0.0, 1.0, 5.0, 20.0]
            .iter()
            .map(|b| triangulate(&dem, *b).unwrap().triangles.len())
            .collect();
        assert!(counts.windows(2).all(|w| w[1] < w[0]), "{counts:?}");
        let slope = (0..257 * 257)
            .map(|i| ((i % 257) as f32) * 0.5 - (i / 257) as f32)
            .collect();
        let plane = Dem::from_heights(257, 257, slope, [30.0, 30.0]);
        // A hair above zero: the plane's heights between its corners are found by division.
        let tin = triangulate(&plane, 1e-9).unwrap();
        assert_eq!(tin.triangles.len(), 2);
        assert!(tin.max_error_m <= 1e-9);
    }

    #[test]
    fn bad_bounds_and_sizes_are_refused_naming_the_dem() {
        let mut dem = terrain(5, 5);
        dem.source = "bumps.tif".into();
        for bound in [-1.0, f64::NAN, f64::INFINITY] {
            let err = triangulate(&dem, bound).unwrap_err();
            assert!(
                matches!(err, TinError::BadBound { .. }) && err.to_string().contains("bumps.tif")
            );
        }
        let line = Dem::from_heights(5, 1, vec![0.0; 5], [1.0, 1.0]);
        assert!(matches!(
            triangulate(&line, 1.0),
            Err(TinError::TooSmall { .. })
        ));
    }
}
