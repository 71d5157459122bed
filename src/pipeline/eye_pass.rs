//! The paper's step 5: what the eye sees. Visibility is a z-buffer of triangle ids, from the
//! rasteriser or (for the reference) from primary rays; the G-buffer then rebuilds, per
//! pixel, the exact point where the pixel's ray meets that triangle and the surface normal
//! there, so every shadow method and every material change reuses the same geometry.

use std::sync::OnceLock;

use glam::{DVec3, Vec3};
use rayon::prelude::*;

use crate::accel::lod::seen_point;
use crate::accel::mesh_bvh::Bvh;
use crate::accel::sample_grid::{GridHit, Meeting, SampleGrid};
use crate::dem::Dem;
use crate::pipeline::camera::{Ray, View};
use crate::pipeline::mesh::{Mesh, plane_normal};
use crate::pipeline::raster::{Cull, Detail, RasterStats, ZBuffer, rasterise};
use crate::pipeline::surface::Surface;
use crate::support::cancel::{Cancel, Cancelled};

impl crate::stage::Bytes for Visibility {
    fn bytes(&self) -> usize {
        self.buffer.bytes()
    }
}

impl crate::stage::Bytes for GBuffer {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.texels)
    }
}

/// The nearest triangle at each pixel of a view.
pub struct Visibility {
    pub view: View,
    pub buffer: ZBuffer,
    pub raster: RasterStats,
    /// The GPU's own milliseconds drawing it (timestamp queries), where one drew it.
    pub gpu_ms: Option<f64>,
    /// [`Visibility::drawn_triangles`], counted once: a sun move's statistics reuse it.
    drawn: OnceLock<usize>,
}

impl Visibility {
    /// Z-buffers the mesh from the eye, skipping back faces, with blocks drawn coarser where
    /// `detail` allows. `reuse` lends an old buffer's memory.
    pub fn rasterise(
        mesh: &Mesh,
        view: &View,
        detail: Detail,
        reuse: Option<ZBuffer>,
        cancel: &Cancel,
    ) -> Result<Visibility, Cancelled> {
        let buffer = ZBuffer::reused(reuse, view.width, view.height);
        let raster = rasterise(view, mesh, Cull::BackFaces, detail, &buffer, cancel)?;
        Ok(Visibility {
            view: *view,
            buffer,
            raster,
            gpu_ms: None,
            drawn: OnceLock::new(),
        })
    }

    /// The z-buffer of `view` drawn by another rasteriser (the GPU's, in `gpu_ms` of its own
    /// time where it could tell), every triangle at the mesh's precision.
    pub fn drawn(view: &View, (buffer, gpu_ms): (ZBuffer, Option<f64>)) -> Visibility {
        Visibility {
            view: *view,
            buffer,
            raster: RasterStats::default(),
            gpu_ms,
            drawn: OnceLock::new(),
        }
    }

    /// One primary ray per pixel centre through the reference's hierarchy.
    pub fn trace(
        mesh: &Mesh,
        bvh: &Bvh,
        view: &View,
        reuse: Option<ZBuffer>,
        cancel: &Cancel,
    ) -> Result<Visibility, Cancelled> {
        let buffer = ZBuffer::reused(reuse, view.width, view.height);
        let w = view.width as usize;
        (0..view.height as usize)
            .into_par_iter()
            .try_for_each(|y| {
                cancel.check()?;
                for x in 0..w {
                    let ray = view.ray(x as f64 + 0.5, y as f64 + 0.5);
                    if let Some(hit) = bvh.closest(mesh, &ray, 0.0, f64::INFINITY, false) {
                        let p = ray.origin + ray.dir * hit.t;
                        if let Some((_, _, nearness)) = view.project(p) {
                            buffer.offer(y * w + x, nearness as f32, hit.triangle);
                        }
                    }
                }
                Ok(())
            })?;
        Ok(Visibility {
            view: *view,
            buffer,
            raster: RasterStats::default(),
            gpu_ms: None,
            drawn: OnceLock::new(),
        })
    }

    /// How many distinct triangles (blocks' coarser triangles among them) own at least one
    /// pixel.
    pub fn drawn_triangles(&self, mesh: &Mesh) -> usize {
        *self.drawn.get_or_init(|| {
            let mut seen = vec![false; mesh.primitive_count()];
            for i in 0..self.buffer.len() {
                if let Some(s) = self.buffer.at(i) {
                    seen[s.id as usize] = true;
                }
            }
            seen.iter().filter(|s| **s).count()
        })
    }
}

/// What shading needs at a pixel that sees terrain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Texel {
    pub triangle: u32,
    /// The point in the local frame, on the triangle's plane. In f64: an f32 offset from a
    /// distant eye would leave it centimetres off its own plane, shadowing itself.
    pub point: DVec3,
    /// Normal from the surface's derivatives at the point.
    pub smooth_normal: Vec3,
    /// The triangle's own normal (the paper's gradient normal).
    pub flat_normal: Vec3,
    /// Height above the datum in metres (not exaggerated).
    pub height: f32,
    /// Whether the nearest DEM sample was a void.
    pub void: bool,
    /// A face of the solid base rather than the terrain (see [`crate::pipeline::base`]): its
    /// colour the soil's, its shadow decided by an exact ray, `triangle` no triangle's.
    pub wall: bool,
}

/// Pixels whose hits [`GBuffer::trace_samples`] finds before it reads their texels' data.
const HIT_BATCH: usize = 32;

/// Steps from a coarse block's surface down to the mesh's own triangle under a pixel.
const REFINEMENTS: usize = 4;

pub struct GBuffer {
    /// The view it was made for.
    pub view: View,
    pub width: u32,
    pub height: u32,
    pub eye: DVec3,
    pub texels: Vec<Option<Texel>>,
    /// Texels that show terrain.
    pub terrain_pixels: usize,
}

impl GBuffer {
    /// The G-buffer of `visibility`; `reuse` lends an old G-buffer's memory.
    pub fn build(
        visibility: &Visibility,
        mesh: &Mesh,
        surface: &Surface,
        dem: &Dem,
        reuse: Option<GBuffer>,
    ) -> GBuffer {
        let view = &visibility.view;
        let w = view.width as usize;
        let mut texels = reuse.map(|g| g.texels).unwrap_or_default();
        texels.resize(visibility.buffer.len(), None);
        let e = mesh.exaggeration;
        // Where pixel i's ray meets the mesh: the triangle, its corners, the point and its
        // sample coordinates.
        let hit_at = |i: usize| -> Option<MeshHit> {
            let sample = visibility.buffer.at(i)?;
            let ray = view.ray((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
            // A block drawn coarser: find the mesh's own triangle under the point seen, which
            // is then treated as if drawn itself.
            let t = match mesh.block_of_primitive(sample.id) {
                None => sample.id as usize,
                Some(block) if mesh.blocks().is_flat(block) => {
                    // Exactly on the block's plane, through three of its corners: the coarse
                    // triangle itself may be a sliver along a side, with no plane of its own.
                    let [a, b, c] = mesh
                        .blocks()
                        .corners(block, mesh.cols)
                        .map(|v| mesh.positions[v as usize].as_dvec3());
                    mesh.triangle_under(block, plane_hit(a, b, c, ray.origin, ray.dir))
                }
                Some(_) => {
                    // From the coarse surface down to the mesh: the triangle under the point
                    // seen, then the one under where the ray meets that one's plane, until
                    // it is the same (the ray meets it). At a grazing angle the planes' hits
                    // can stray far along the ray without settling: then the triangle kept
                    // is the one tried that is met nearest the ray.
                    let mut tried = [mesh.triangle_at(seen_point(view, &ray, sample.nearness));
                        REFINEMENTS + 1];
                    let mut settled = None;
                    for k in 0..REFINEMENTS {
                        let [a, b, c] = mesh.vertices(tried[k]);
                        let next = mesh.triangle_at(plane_hit(a, b, c, ray.origin, ray.dir));
                        if next == tried[k] {
                            settled = Some(next);
                            break;
                        }
                        tried[k + 1] = next;
                    }
                    settled.unwrap_or_else(|| {
                        let off = |t: &usize| off_ray(mesh.vertices(*t), &ray);
                        *tried
                            .iter()
                            .min_by(|a, b| off(a).total_cmp(&off(b)))
                            .unwrap_or(&tried[0])
                    })
                }
            };
            let corners = mesh.vertices(t);
            let [a, b, c] = corners;
            let bary = plane_barycentrics(a, b, c, ray.origin, ray.dir);
            let point = a * bary[0] + b * bary[1] + c * bary[2];
            let at = mesh.surface_param(t, bary);
            Some((t as u32, corners, point, at))
        };
        // A batch of pixels' hits first, then their texels, whose surface coefficients are
        // asked for as soon as the batch's hits are found, as the traced G-buffer does.
        let fill_row = |y: usize, row: &mut [Option<Texel>]| {
            for (batch, first) in row.chunks_mut(HIT_BATCH).zip((0..).step_by(HIT_BATCH)) {
                let mut hits = [None; HIT_BATCH];
                for (x, hit) in (first..).zip(&mut hits[..batch.len()]) {
                    *hit = hit_at(y * w + x);
                    if let Some((.., at)) = hit {
                        prefetch_texel(*at, surface, dem);
                    }
                }
                for (out, hit) in batch.iter_mut().zip(&hits) {
                    *out = hit.map(|(t, corners, point, at)| {
                        texel(t, corners, point, at, surface, dem, e)
                    });
                }
            }
        };
        match GBuffer::of(view, texels, &Cancel::never(), fill_row) {
            Ok(gbuffer) => gbuffer,
            Err(Cancelled) => unreachable!("nothing cancels a G-buffer from the eye pass"),
        }
    }

    /// The G-buffer of one primary ray per pixel centre against the DEM's own triangulated
    /// samples (`tin`), what `meet(pixel, ray)` says each ray meets: the walk through its
    /// maximum mipmap ([`SampleGrid::meet`]: the exact reference at full resolution, or
    /// with a footprint coarser cells where a pixel covers them), or the GPU's. Triangle ids
    /// number the cells of the sample grid as a mesh at precision 1 would.
    pub fn trace_samples(
        tin: &SampleGrid,
        view: &View,
        surface: &Surface,
        dem: &Dem,
        meet: impl Fn(usize, &Ray) -> Option<Meeting> + Sync,
        reuse: Option<GBuffer>,
        cancel: &Cancel,
    ) -> Result<GBuffer, Cancelled> {
        let (w, texels) = (view.width as usize, texels_for(view, reuse));
        let (cells, e) = (dem.width.saturating_sub(1), tin.exaggeration());
        // A batch of pixels' hits first, then their texels: the samples a point met settles
        // onto, and the coefficients and samples each texel reads, are asked for as soon
        // as every hit of the batch is found, so that their cache misses (one or more per
        // texel on a large DEM) overlap.
        let fill_row = |y: usize, row: &mut [Option<Texel>]| {
            for (batch, first) in row.chunks_mut(HIT_BATCH).zip((0..).step_by(HIT_BATCH)) {
                let mut met = [None; HIT_BATCH];
                for (x, meeting) in (first..).zip(&mut met[..batch.len()]) {
                    *meeting = meet(y * w + x, &view.ray(x as f64 + 0.5, y as f64 + 0.5));
                }
                // A point met on coarser cells settles onto the samples straight below it:
                // over the same sample position.
                let mut seen_at = [(0.0, 0.0); HIT_BATCH];
                for (meeting, at) in met.iter().zip(&mut seen_at) {
                    if let Some(meeting) = meeting {
                        *at = tin.sample_position(meeting.point());
                        tin.prefetch_cell(*at);
                        prefetch_texel(*at, surface, dem);
                    }
                }
                for ((out, meeting), &at) in batch.iter_mut().zip(&met).zip(&seen_at) {
                    *out = meeting.map(|meeting| {
                        let hit = tin.settle(meeting);
                        let at = match meeting {
                            // Found again on its triangle: a hair from where it was found.
                            Meeting::Found { .. } => tin.sample_position(hit.point),
                            _ => at,
                        };
                        grid_texel(&hit, at, cells, surface, dem, e)
                    });
                }
            }
        };
        GBuffer::of(view, texels, cancel, fill_row)
    }

    /// Fills `texels` a row at a time with `fill_row(y, row)`, rows in parallel, and counts
    /// the terrain; `cancel` is heard between rows.
    pub(crate) fn of(
        view: &View,
        mut texels: Vec<Option<Texel>>,
        cancel: &Cancel,
        fill_row: impl Fn(usize, &mut [Option<Texel>]) + Sync,
    ) -> Result<GBuffer, Cancelled> {
        let w = (view.width as usize).max(1);
        let terrain_pixels = texels
            .par_chunks_mut(w)
            .enumerate()
            .map(|(y, row)| {
                cancel.check()?;
                fill_row(y, row);
                Ok(row.iter().filter(|t| t.is_some()).count())
            })
            .try_reduce(|| 0, |a, b| Ok(a + b))?;
        Ok(GBuffer {
            view: *view,
            width: view.width,
            height: view.height,
            eye: view.origin,
            texels,
            terrain_pixels,
        })
    }

    pub fn point(&self, texel: &Texel) -> DVec3 {
        texel.point
    }
}

/// Room for a texel a pixel of `view`, in `reuse`'s memory where given.
fn texels_for(view: &View, reuse: Option<GBuffer>) -> Vec<Option<Texel>> {
    let mut texels = reuse.map(|g| g.texels).unwrap_or_default();
    texels.resize(view.width as usize * view.height as usize, None);
    texels
}

/// Where a ray meets the mesh: the triangle, its corners, the point, its sample coordinates.
type MeshHit = (u32, [DVec3; 3], DVec3, (f64, f64));

/// The texel of `hit` on the samples' triangles of a grid `cells` cells wide, its point over
/// DEM sample coordinates `at`.
fn grid_texel(
    hit: &GridHit,
    at: (f64, f64),
    cells: usize,
    surface: &Surface,
    dem: &Dem,
    exaggeration: f64,
) -> Texel {
    let id = 2 * (hit.cell.1 * cells + hit.cell.0) + hit.half;
    let id = u32::try_from(id).unwrap_or(u32::MAX);
    texel(id, hit.corners, hit.point, at, surface, dem, exaggeration)
}

/// The texel of triangle `id` with corners `corners` at `point`, which lies over DEM sample
/// coordinates `at`: the height and normal from the surface there.
fn texel(
    id: u32,
    corners: [DVec3; 3],
    point: DVec3,
    (u, v): (f64, f64),
    surface: &Surface,
    dem: &Dem,
    exaggeration: f64,
) -> Texel {
    let (h, [gx, gy]) = surface.height_and_gradient(u, v);
    let smooth = DVec3::new(-exaggeration * gx, -exaggeration * gy, 1.0).normalize_or(DVec3::Z);
    let sample = nearest_sample((u, v), dem);
    let void = sample < dem.valid.len() && !dem.valid[sample];
    Texel {
        triangle: id,
        point,
        smooth_normal: smooth.as_vec3(),
        flat_normal: plane_normal(corners).as_vec3(),
        height: h as f32,
        void,
        wall: false,
    }
}

/// Asks for what [`texel`] at sample coordinates `at` reads to be brought into the cache.
fn prefetch_texel(at: (f64, f64), surface: &Surface, dem: &Dem) {
    surface.prefetch(at.0, at.1);
    dem.valid.prefetch(nearest_sample(at, dem));
}

/// The index of the sample nearest sample coordinates (u, v), clamped into the grid (a point
/// may lie a hair outside).
fn nearest_sample((u, v): (f64, f64), dem: &Dem) -> usize {
    let nearest = |x: f64, n: usize| (x.max(0.0) + 0.5).min(n.saturating_sub(1) as f64) as usize;
    nearest(v, dem.height) * dem.width + nearest(u, dem.width)
}

/// How far from `ray` the point of triangle `corners` nearest where the ray meets its plane
/// lies: 0 where the ray passes through the triangle.
fn off_ray([a, b, c]: [DVec3; 3], ray: &Ray) -> f64 {
    let [wa, wb, wc] = plane_barycentrics(a, b, c, ray.origin, ray.dir);
    let to = a * wa + b * wb + c * wc - ray.origin;
    (to - ray.dir * to.dot(ray.dir)).length()
}

/// Where the ray meets the plane of (a, b, c); `a` for a ray along the plane.
fn plane_hit(a: DVec3, b: DVec3, c: DVec3, origin: DVec3, dir: DVec3) -> DVec3 {
    let n = (b - a).cross(c - a);
    let along = n.dot(dir);
    let t = n.dot(a - origin) / along;
    if t.is_finite() { origin + dir * t } else { a }
}

/// Barycentric weights of where the ray meets the plane of (a, b, c), clamped into the
/// triangle: a pixel centre on an edge may fall a hair outside after snapping, and a ray
/// parallel to the plane falls back to the centroid.
fn plane_barycentrics(a: DVec3, b: DVec3, c: DVec3, origin: DVec3, dir: DVec3) -> [f64; 3] {
    let (e1, e2) = (b - a, c - a);
    let p = dir.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 || !det.is_finite() {
        return [1.0 / 3.0; 3];
    }
    let s = origin - a;
    let u = s.dot(p) / det;
    let v = dir.dot(s.cross(e1)) / det;
    let mut bary = [1.0 - u - v, u, v].map(|x| if x.is_finite() { x.max(0.0) } else { 0.0 });
    let sum: f64 = bary.iter().sum();
    if sum <= 0.0 {
        return [1.0 / 3.0; 3];
    }
    bary.iter_mut().for_each(|x| *x /= sum);
    bary
}
