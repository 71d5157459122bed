//! One z-buffer scan-line rasteriser for both passes (the paper's steps 4 and 5).
//!
//! Coverage: vertices are snapped to 1/256 pixel and every edge test is exact integer
//! arithmetic with the top-left rule, so the triangles of a closed mesh cover each pixel
//! centre exactly once (no cracks, no double hits). Each row's span is solved for directly
//! from the three edge equations, so only covered pixels are visited.
//!
//! Depth: the buffer keeps, per pixel, the *nearness* (1 / Ze for a perspective view, a
//! linear depth for an orthographic one; larger is nearer), which is linear in screen space,
//! packed above the triangle's id in one `u64`. Triangles are drawn in parallel and a pixel
//! is updated with an atomic maximum, so the result is the same whatever the thread order:
//! the nearest triangle wins, and on exact ties the lower id.
//!
//! Clipping: a triangle reaching behind the near plane or outside a guard band of
//! `GUARD_BAND` pixels is clipped in clip space before the perspective division; the
//! intersection on a shared edge is computed from its inside end in both triangles, so
//! clipped edges stay watertight too.
//!
//! The parts: [`zbuffer`] (the buffer and its atomic depth test), [`walk`] (which primitives
//! of the mesh are drawn, blocks at their level of detail), [`clip`] (near plane and guard
//! band) and [`scan`] (set-up and scan conversion of one triangle).

mod clip;
mod scan;
mod walk;
mod zbuffer;

use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};

use rayon::prelude::*;

use crate::accel::lod::{BLOCK, Levels};
use crate::pipeline::camera::View;
use crate::pipeline::mesh::Mesh;
use crate::support::cancel::{Cancel, Cancelled};
use clip::{Projected, UNPROJECTED, outcode};
use scan::{Fixed, Target};
use walk::for_each_primitive;
pub use zbuffer::{Sample, ZBuffer};

/// Triangles are handed to the threads in chunks of this many cells.
const CHUNK: usize = 1 << 14;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cull {
    /// Draw both sides (the light pass: any surface can cast a shadow).
    Nothing,
    /// Skip triangles seen from below (the eye pass: they are hidden or the terrain's underside).
    BackFaces,
}

/// What a rasterisation did, for statistics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RasterStats {
    /// Triangles that reached set-up (inside the view and facing it where culling is on).
    pub set_up: usize,
    /// Triangles that had to be clipped.
    pub clipped: usize,
    /// Cells in view tested one by one, and the triangles of blocks drawn coarser: the
    /// work of walking the mesh.
    pub walked: usize,
    /// Blocks drawn coarser than the mesh.
    pub coarse_blocks: usize,
}

/// What to draw of a mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Detail {
    /// Every triangle, with its own id (the light pass: its flags are per triangle).
    Triangles,
    /// Each block at the coarsest stride that moves none of its points by more than
    /// `max_error_px` pixels, flat blocks at stride 16, with ids after the mesh's (the eye
    /// pass; 0 coarsens flat blocks alone).
    Adaptive { max_error_px: f64 },
}

impl Detail {
    /// The level of each block of `mesh` in `view`, None where every triangle is drawn.
    fn levels(self, mesh: &Mesh, view: &View) -> Option<Levels> {
        match self {
            Detail::Triangles => None,
            Detail::Adaptive { max_error_px } => {
                Some(
                    mesh.blocks()
                        .levels(view, max_error_px, &mesh.positions, mesh.cols),
                )
            }
        }
    }
}

/// Draws what `detail` asks of `mesh` seen by `view` into `buffer` (which must match the
/// view's size and be cleared by the caller).
pub fn rasterise(
    view: &View,
    mesh: &Mesh,
    cull: Cull,
    detail: Detail,
    buffer: &ZBuffer,
    cancel: &Cancel,
) -> Result<RasterStats, Cancelled> {
    debug_assert_eq!((buffer.width(), buffer.height()), (view.width, view.height));
    let near = view.near();
    let target = Target::new(view, buffer, cull);
    let clip_of = |p: glam::Vec3| view.clip(view.to_eye(p.as_dvec3()));
    let project = |p: &glam::Vec3| {
        let clip = clip_of(*p);
        let outcode = outcode(&clip, near);
        let fixed = if outcode == 0 {
            target.snap(&clip)
        } else {
            Fixed {
                x: 0,
                y: 0,
                nearness: 0.0,
            }
        };
        Projected { fixed, outcode }
    };
    let set_up = AtomicUsize::new(0);
    let clipped = AtomicUsize::new(0);
    let walked = AtomicUsize::new(0);
    let triangles = mesh.triangle_count();
    let levels = detail.levels(mesh, view);
    // Walk the grid a band of cell rows per task: no index arithmetic per triangle beyond an
    // addition, and neighbouring triangles share their vertices in cache. Each vertex is
    // shared by up to six triangles, so a band projects and snaps its vertices once, into a
    // buffer small enough to stay in cache. Bands are whole rows of flat blocks, so a block's
    // fan finds all its vertices in its band.
    let (cells_x, cells_y) = (mesh.cols.saturating_sub(1), mesh.rows.saturating_sub(1));
    let band = (CHUNK / cells_x.max(1)).max(1).next_multiple_of(BLOCK);
    (0..cells_y.div_ceil(band))
        .into_par_iter()
        .try_for_each(|chunk| {
            if cancel.is_cancelled() {
                return Err(Cancelled);
            }
            let (mut local_set_up, mut local_clipped) = (0, 0);
            let local_walked = std::cell::Cell::new(0);
            let rows = chunk * band..((chunk + 1) * band).min(cells_y);
            let first = rows.start * mesh.cols;
            let mut projected = vec![UNPROJECTED; (rows.len() + 1) * mesh.cols];
            // A band is cut into blocks' widths of columns, and a piece whose bounding box lies
            // wholly outside the view is neither projected nor drawn: a close view, or a light
            // view cut down to what the eye sees, leaves most of the mesh outside.
            for i0 in (0..cells_x).step_by(BLOCK) {
                let columns = i0..(i0 + BLOCK).min(cells_x);
                let vertex_rows = || (rows.start..=rows.end).map(|j| j * mesh.cols);
                let (mut lo, mut hi) = (glam::Vec3::INFINITY, glam::Vec3::NEG_INFINITY);
                for row in vertex_rows() {
                    for p in &mesh.positions[row + columns.start..=row + columns.end] {
                        (lo, hi) = (lo.min(*p), hi.max(*p));
                    }
                }
                if target.misses_box(view, lo.as_dvec3(), hi.as_dvec3()) {
                    continue;
                }
                for row in vertex_rows() {
                    for k in row + columns.start..=row + columns.end {
                        projected[k - first] = project(&mesh.positions[k]);
                    }
                }
                let projected = &projected;
                // Far away most cells are smaller than a pixel: one test of their four corners
                // spares both triangles' set-up when no pixel centre falls inside.
                let skip_cell = |a: usize| {
                    local_walked.set(local_walked.get() + 1);
                    let a = a - first;
                    let corners =
                        [a, a + 1, a + mesh.cols, a + mesh.cols + 1].map(|k| projected[k]);
                    corners.iter().all(|c| c.outcode == 0)
                        && target.centres_within(corners.map(|c| c.fixed)).is_none()
                };
                for_each_primitive(
                    mesh,
                    rows.clone(),
                    columns,
                    levels.as_ref(),
                    skip_cell,
                    |indices, id| {
                        if id as usize >= triangles {
                            local_walked.set(local_walked.get() + 1);
                        }
                        let [a, b, c] = indices.map(|v| projected[v as usize - first]);
                        if a.outcode & b.outcode & c.outcode != 0 {
                            return; // wholly outside one plane
                        }
                        if a.outcode | b.outcode | c.outcode == 0 {
                            local_set_up +=
                                target.fixed_triangle([a.fixed, b.fixed, c.fixed], id) as usize;
                        } else {
                            local_clipped += 1;
                            let clip = indices.map(|v| clip_of(mesh.positions[v as usize]));
                            local_set_up += target.clipped_triangle(clip, id, near) as usize;
                        }
                    },
                );
            }
            set_up.fetch_add(local_set_up, Relaxed);
            clipped.fetch_add(local_clipped, Relaxed);
            walked.fetch_add(local_walked.get(), Relaxed);
            Ok(())
        })?;
    Ok(RasterStats {
        set_up: set_up.into_inner(),
        clipped: clipped.into_inner(),
        walked: walked.into_inner(),
        coarse_blocks: levels.as_ref().map_or(0, Levels::coarse),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::Dem;
    use crate::pipeline::surface::Surface;
    use glam::DVec3;

    /// Draws each primitive alone (through the clipper) and counts how often each pixel is hit.
    fn counts(view: &View, mesh: &Mesh, detail: Detail) -> Vec<u32> {
        let mut hits = vec![0u32; (view.width * view.height) as usize];
        let rows = 0..mesh.rows.saturating_sub(1);
        let levels = detail.levels(mesh, view);
        for_each_primitive(
            mesh,
            rows,
            0..mesh.cols.saturating_sub(1),
            levels.as_ref(),
            |_| false,
            |indices, id| {
                let single = ZBuffer::new(view.width, view.height);
                let v =
                    indices.map(|k| view.clip(view.to_eye(mesh.positions[k as usize].as_dvec3())));
                Target::new(view, &single, Cull::Nothing).clipped_triangle(v, id, view.near());
                for (i, h) in hits.iter_mut().enumerate() {
                    *h += single.at(i).is_some() as u32;
                }
            },
        );
        hits
    }

    fn plane(cols: usize, rows: usize) -> Mesh {
        let dem = Dem::from_heights(cols, rows, vec![0.0; cols * rows], [7.3, 5.9]);
        Mesh::build(&Surface::fit(&dem), 1.0, 1.0).unwrap()
    }

    #[test]
    fn a_plane_larger_than_the_view_covers_every_pixel_exactly_once() {
        // Seen from above at an odd angle with a wide field, so that edges cross pixel centres
        // at every slope.
        let view = View::perspective(
            DVec3::new(3.1, -2.7, 40.0),
            DVec3::new(1.3, 0.4, 0.0),
            0.35,
            0.5,
            37,
            29,
        )
        .unwrap();
        let mesh = plane(41, 37);
        assert_eq!(mesh.blocks().flat_count, 4, "2 x 2 whole blocks are flat");
        for detail in [Detail::Triangles, Detail::Adaptive { max_error_px: 0.0 }] {
            let hits = counts(&view, &mesh, detail);
            assert!(hits.iter().all(|h| *h == 1), "{detail:?}: {hits:?}");
        }
    }

    #[test]
    fn blocks_at_different_strides_leave_no_cracks() {
        // Ripples that grow from nothing in the west to 1.5 m in the east (never steep enough
        // to fold over in this view), seen obliquely: where a side had the coarser stride of
        // the two blocks it joins, the drop between them would show as a crack.
        let (cols, rows) = (5 * BLOCK + 1, 5 * BLOCK + 1);
        let heights = (0..cols * rows)
            .map(|k| {
                let (i, j) = ((k % cols) as f32, (k / cols) as f32);
                1.5 * (i / cols as f32).powi(2) * (i * 0.3).sin() * (j * 0.25).cos()
            })
            .collect();
        let dem = Dem::from_heights(cols, rows, heights, [1.0, 1.0]);
        let mesh = Mesh::build(&Surface::fit(&dem), 1.0, 1.0).unwrap();
        let view = View::perspective(
            DVec3::new(0.4, -45.0, 60.0),
            DVec3::new(0.0, -5.0, 0.0),
            1.6,
            0.5,
            121,
            105,
        )
        .unwrap();
        // More error than a render allows, so that most blocks are coarse.
        let max_error_px = 1.0;
        let levels = mesh
            .blocks()
            .levels(&view, max_error_px, &mesh.positions, mesh.cols);
        let strides: std::collections::BTreeSet<u8> = (0..mesh.blocks().count())
            .map(|b| levels.level(b))
            .collect();
        assert!(strides.len() >= 3, "levels {strides:?}");
        let hits = counts(&view, &mesh, Detail::Adaptive { max_error_px });
        assert!(hits.iter().all(|h| *h == 1), "{hits:?}");
        // And exactly, whatever the view: every edge inside the grid is drawn once each way.
        let mut edges = std::collections::HashMap::new();
        let (all_rows, all_columns) = (0..rows - 1, 0..cols - 1);
        for_each_primitive(
            &mesh,
            all_rows,
            all_columns,
            Some(&levels),
            |_| false,
            |t, _| {
                for k in 0..3 {
                    *edges.entry((t[k], t[(k + 1) % 3])).or_insert(0) += 1;
                }
            },
        );
        let on_rim = |v: u32| {
            let (i, j) = (v as usize % cols, v as usize / cols);
            [i == 0, j == 0, i == cols - 1, j == rows - 1]
        };
        for (&(a, b), &n) in &edges {
            let along_rim = on_rim(a).iter().zip(on_rim(b)).any(|(x, y)| *x && y);
            let back = edges.get(&(b, a)).copied().unwrap_or(0);
            assert!(
                n == 1 && (back == 1 || along_rim),
                "edge {a} -> {b}: {n} times, back {back} times"
            );
        }
    }

    #[test]
    fn clipping_at_the_near_plane_leaves_no_cracks() {
        // The eye 2 m above a plane that runs on behind it: the triangles under and behind the
        // eye are clipped, the rest reach the horizon in the middle of the image.
        let view = View::perspective(
            DVec3::new(0.3, -20.0, 2.0),
            DVec3::new(0.0, 100.0, 2.0),
            0.8,
            0.5,
            40,
            30,
        )
        .unwrap();
        for detail in [Detail::Triangles, Detail::Adaptive { max_error_px: 0.0 }] {
            let hits = counts(&view, &plane(61, 81), detail);
            assert!(hits.iter().all(|h| *h <= 1), "double coverage: {hits:?}");
            for y in 17..30 {
                for x in 0..40 {
                    assert_eq!(
                        hits[y * 40 + x],
                        1,
                        "{detail:?}: pixel ({x}, {y}) of the ground is not covered"
                    );
                }
            }
        }
    }

    #[test]
    fn nearer_triangles_win() {
        let dem = Dem::from_heights(2, 2, vec![0.0; 4], [10.0, 10.0]);
        let low = Mesh::build(&Surface::fit(&dem), 1.0, 1.0).unwrap();
        let mut high = low.clone();
        high.positions.iter_mut().for_each(|p| p.z += 5.0);
        let view =
            View::perspective(DVec3::new(0.0, 0.0, 50.0), DVec3::ZERO, 1.0, 0.1, 16, 16).unwrap();
        let buffer = ZBuffer::new(16, 16);
        let never = crate::support::cancel::Cancel::never();
        rasterise(
            &view,
            &low,
            Cull::BackFaces,
            Detail::Triangles,
            &buffer,
            &never,
        )
        .unwrap();
        let before = buffer.get(8, 8).unwrap().nearness;
        rasterise(
            &view,
            &high,
            Cull::BackFaces,
            Detail::Triangles,
            &buffer,
            &never,
        )
        .unwrap();
        let after = buffer.get(8, 8).unwrap().nearness;
        assert!((before - 1.0 / 50.0).abs() < 1e-6 && (after - 1.0 / 45.0).abs() < 1e-6);
    }
}
