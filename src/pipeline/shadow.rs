//! Which visible pixels the light reaches: the decision that separates the shadow methods.
//!
//! Every method first asks whether the triangle faces the light at all (a face turned away
//! is in its own shadow); they differ only in how they decide occlusion by other terrain.
//!
//! A sun is a disc ([`SunDisc`]), and the mask holds per pixel the share of it in view: 0 in
//! shadow, 1 lit, between in a penumbra. A disc of no size gives only 0 and 1, decided as for
//! a point. For a disc, the sweep (`horizon`) runs along the disc's lowest and highest rays:
//! a cell whose corners all clear the lowest is lit, one whose corners all lie under the
//! highest is dark, and in between the sun's angular margin above the horizon gives the share
//! of the disc where the cell's corners agree closely enough; the hierarchy decides the
//! rest, finding in one walk where the horizon in the sun's vertical plane crosses the disc
//! (taken as straight over its fraction of a degree). The reference
//! samples the disc at [`SUN_DISC_SAMPLES`] fixed directions for every pixel, assuming
//! nothing. The light-buffer methods (hybrid, indirect, shadow map) give hard shadows where
//! the buffer decides. A point light has no size: its shadows stay hard.

use glam::DVec3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::accel::max_mipmap::MaxMipmap;
use crate::accel::mesh_bvh::{Bvh, Sightline};
use crate::accel::sample_grid::SampleGrid;
use crate::accel::sun_sweep::{
    CellPosition, Certainty, HIGHEST_SWEPT_ALTITUDE, SunSweep, disc_share,
};
use crate::dem::Dem;
use crate::pipeline::base::{HoleExit, Holes};
use crate::pipeline::camera::{Ray, View};
use crate::pipeline::eye_pass::{GBuffer, Texel};
use crate::pipeline::light_pass::{LightPass, LightSource};
use crate::pipeline::mesh::Mesh;
use crate::pipeline::raster::ZBuffer;
use crate::support::cancel::{Cancel, Cancelled};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShadowMethod {
    /// A sweep away from the sun gives every vertex its clearance above the shadow; the
    /// corners of a pixel's cell decide where they agree, an exact shadow ray where they do
    /// not (a point light: as the hybrid).
    #[default]
    Horizon,
    /// The light buffer decides where it is clear; an exact shadow ray where it is not.
    Hybrid,
    /// The paper: a pixel is lit when its triangle won a light-buffer sample.
    Indirect,
    /// Classic shadow mapping: the pixel's depth from the light against the light buffer's,
    /// with a slope-scaled bias.
    ShadowMap,
    /// Exact: primary rays and a shadow ray per pixel through the reference's hierarchy.
    Reference,
    /// Exact at the DEM's own resolution whatever the precision: primary and shadow rays
    /// against the triangulated samples, through their maximum mipmap. The measure of the
    /// others on a DEM too large to mesh whole.
    Exact,
    /// No cast shadows (faces turned from the light are still dark).
    None,
}

impl ShadowMethod {
    pub const ALL: [ShadowMethod; 7] = [
        ShadowMethod::Horizon,
        ShadowMethod::Hybrid,
        ShadowMethod::Indirect,
        ShadowMethod::ShadowMap,
        ShadowMethod::Reference,
        ShadowMethod::Exact,
        ShadowMethod::None,
    ];

    pub fn needs_light_pass(self) -> bool {
        matches!(
            self,
            ShadowMethod::Indirect | ShadowMethod::ShadowMap | ShadowMethod::Hybrid
        )
    }

    pub fn needs_bvh(self) -> bool {
        matches!(
            self,
            ShadowMethod::Reference | ShadowMethod::Hybrid | ShadowMethod::Horizon
        )
    }

    pub fn name(self) -> &'static str {
        match self {
            ShadowMethod::Horizon => "horizon",
            ShadowMethod::Hybrid => "hybrid",
            ShadowMethod::Indirect => "indirect",
            ShadowMethod::ShadowMap => "shadow-map",
            ShadowMethod::Reference => "reference",
            ShadowMethod::Exact => "exact",
            ShadowMethod::None => "none",
        }
    }
}

impl crate::stage::Bytes for ShadowMask {
    fn bytes(&self) -> usize {
        crate::stage::bytes_of(&self.sunlit)
    }
}

/// Per pixel: the share of the light that reaches the visible point.
pub struct ShadowMask {
    /// 0 in shadow, 1 in full light, between in a penumbra; 0 where the pixel shows sky.
    pub sunlit: Vec<f32>,
    /// Where the point seen faces away from the light (its own shadow, 0 in `sunlit`, no
    /// cast shadow decided): shading over a footprint, part of which may face the light, takes
    /// the cast shadow of its neighbours instead.
    pub faces_away: Vec<bool>,
    /// Pixels that needed exact shadow rays (hybrid, horizon and reference).
    pub rays: usize,
    /// The exact shadow rays traced for them.
    pub traced: usize,
    /// Rays traced per such pixel by the reference: 1, or the disc's samples for a sun of
    /// finite size (the other methods find the horizon across the disc in one walk).
    pub rays_per_pixel: usize,
    /// Pixels [`ShadowMask::is_lit`] calls lit, and pixels in a penumbra (neither 0 nor 1).
    pub lit_pixels: usize,
    pub penumbra_pixels: usize,
}

/// The sun's apparent size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SunDisc {
    /// Angular radius in radians (0: a point).
    pub radius: f64,
}

impl SunDisc {
    pub const POINT: SunDisc = SunDisc { radius: 0.0 };

    /// The disc of angular radius `degrees`.
    pub fn degrees(degrees: f64) -> SunDisc {
        SunDisc {
            radius: degrees.to_radians(),
        }
    }
}

/// Directions at which exact rays sample a sun's disc: enough that a penumbra shows sixteen
/// steps, few enough that the reference stays within seconds on a large image.
pub const SUN_DISC_SAMPLES: usize = 16;

/// The golden angle, which spreads the samples of a Vogel spiral evenly round the disc.
const GOLDEN_ANGLE: f64 = 2.399_963_229_728_653;

/// Two unit vectors across the sun's direction `centre`: horizontal, and toward the zenith.
fn disc_axes(centre: DVec3) -> (DVec3, DVec3) {
    let across = centre.cross(DVec3::Z);
    let across = if across.length_squared() > 1e-18 {
        across.normalize()
    } else {
        DVec3::X // the sun overhead: any horizontal axis
    };
    (across, across.cross(centre).normalize())
}

/// [`SUN_DISC_SAMPLES`] unit directions spread evenly over the disc of angular radius
/// `radius` round `centre`: a Vogel spiral, each sample centred in an equal share of the
/// disc's area, so the pattern is fixed and its mean is the disc's centre.
pub fn disc_directions(centre: DVec3, radius: f64) -> Vec<DVec3> {
    let (across, up) = disc_axes(centre);
    (0..SUN_DISC_SAMPLES)
        .map(|k| {
            let rho = ((k as f64 + 0.5) / SUN_DISC_SAMPLES as f64).sqrt();
            let (sin_phi, cos_phi) = (k as f64 * GOLDEN_ANGLE).sin_cos();
            let (sin_t, cos_t) = (radius * rho).sin_cos();
            (centre * cos_t + (across * cos_phi + up * sin_phi) * sin_t).normalize()
        })
        .collect()
}

impl ShadowMask {
    /// Whether at least half of the light reaches pixel `i`: the lit-or-shadow decision that
    /// methods are compared by.
    pub fn is_lit(&self, i: usize) -> bool {
        self.sunlit[i] >= LIT_SHARE
    }
}

/// The share of the light from which a pixel counts as lit, in statistics and comparisons.
const LIT_SHARE: f32 = 0.5;

/// What a decision counts as it goes, for [`ShadowMask`]'s statistics.
#[derive(Default)]
struct Counts {
    rays: usize,
    traced: usize,
    lit_pixels: usize,
    penumbra_pixels: usize,
}

impl std::ops::Add for Counts {
    type Output = Counts;
    fn add(self, other: Counts) -> Counts {
        Counts {
            rays: self.rays + other.rays,
            traced: self.traced + other.traced,
            lit_pixels: self.lit_pixels + other.lit_pixels,
            penumbra_pixels: self.penumbra_pixels + other.penumbra_pixels,
        }
    }
}

/// Offset of a shadow ray's origin along the face normal, relative to the scene's size:
/// enough to leave the triangle's own plane in f64, far below a DEM cell.
const SHADOW_RAY_OFFSET: f64 = 1e-7;

/// Halvings of the disc's span of slopes that place the horizon against the samples: a
/// 64th of the disc's diameter, well inside a 16-sample pattern's resolution.
const HORIZON_BISECTIONS: usize = 6;

/// A face whose depth from the light changes by more than this many samples' widths across
/// one sample is too steep in the light's view for its buffer to resolve.
const MAX_DEPTH_STEP: f64 = 20.0;

/// What a method decides occlusion with: each variant holds exactly the inputs its method
/// needs, so a decision cannot start without them.
#[derive(Clone, Copy)]
pub enum Occluders<'a> {
    /// No cast shadows.
    None,
    /// The paper's lit flags.
    Indirect(&'a LightPass),
    /// Shadow mapping against the light buffer's depths.
    ShadowMap(&'a LightPass),
    /// The light buffer where it is clear, exact rays elsewhere.
    Hybrid { pass: &'a LightPass, bvh: &'a Bvh },
    /// A sun's sweep where the corners agree, exact rays elsewhere.
    Horizon { horizon: &'a SunSweep, bvh: &'a Bvh },
    /// An exact shadow ray per pixel.
    Reference(&'a Bvh),
    /// An exact shadow ray per pixel against the DEM's own samples.
    Exact(Samples<'a>),
    /// The exact method's shares of the light, one a pixel, traced elsewhere (by the GPU)
    /// for every pixel of the surface that faces the light.
    Traced(&'a [f32]),
    /// A sun's sweep over a mesh coarser than the samples where its corners agree, exact rays
    /// against the samples elsewhere (the points seen lie on the samples' surface).
    HorizonOverSamples {
        horizon: &'a SunSweep,
        samples: Samples<'a>,
        /// The shares across a sun's disc where the sweep is unsure, traced elsewhere (by
        /// the GPU, for [`ShadowMask::unsure_over_samples`]'s pixels), NaN where not, and the
        /// rays each took.
        traced: Option<(&'a [f32], &'a [u8])>,
    },
}

/// The pixels a sun's sweep over a coarser mesh leaves to rays against the samples
/// ([`Occluders::HorizonOverSamples`]), and what the rays need of each: its point and,
/// across a disc, the slope in the disc's vertical plane of the lowest ray that leaves its
/// face.
pub struct Unsure {
    pub pixels: Vec<usize>,
    pub points: Vec<DVec3>,
    pub floors: Vec<f64>,
    /// The sun's direction.
    pub sun: DVec3,
    /// The plane's horizontal direction toward the sun (a unit vector east, north).
    pub toward: (f64, f64),
    /// The slope of the disc's highest ray.
    pub top: f64,
    /// The bisections between the lowest ray and the highest.
    pub bisections: usize,
    plane: DiscPlane,
    disc: SunDisc,
}

impl Unsure {
    /// Whether the rays go across a disc (by bisection in its plane), not to a point.
    pub fn across(&self) -> bool {
        self.disc.radius > 0.0
    }

    /// The share of the disc above a horizon at slope `horizon`.
    pub fn share_under(&self, horizon: f64) -> f64 {
        self.plane.share_under(horizon, self.disc)
    }
}

/// The DEM's own samples as exact rays meet them, heights times `exaggeration`: through
/// `pyramid`, built from `dem`'s heights for the exaggeration's sign.
#[derive(Clone, Copy)]
pub struct Samples<'a> {
    pub dem: &'a Dem,
    pub pyramid: &'a MaxMipmap,
    pub exaggeration: f64,
}

/// What exact shadow rays are traced through.
#[derive(Clone, Copy)]
enum Rays<'a> {
    /// The mesh's triangles.
    Mesh(&'a Bvh),
    /// The DEM's own samples.
    Samples(&'a SampleGrid<'a>),
}

/// What a decision reads besides its occluders.
struct Decision<'a> {
    mesh: &'a Mesh,
    light: &'a LightSource,
    /// The sun's disc, and the directions that sample it (empty for a point or a point light).
    disc: SunDisc,
    disc_samples: Vec<DVec3>,
    /// The disc as its horizon walks see it.
    disc_plane: DiscPlane,
    /// How far above a point its exact rays start, along the face's normal.
    ray_offset: f64,
}

/// A sun's disc in its vertical plane: the plane's horizontal direction, the sun's altitude,
/// and the slopes of the disc's lowest and highest rays (the highest taken no higher than
/// [`HIGHEST_SWEPT_ALTITUDE`], above which the disc counts as clear).
#[derive(Clone, Copy)]
struct DiscPlane {
    toward: (f64, f64),
    altitude: f64,
    bottom: f64,
    top: f64,
}

impl DiscPlane {
    fn of(sun: DVec3, disc: SunDisc) -> DiscPlane {
        let (across, _) = disc_axes(sun);
        let altitude = sun.z.clamp(-1.0, 1.0).asin();
        DiscPlane {
            // The sun's azimuth as a horizontal unit vector, any direction for a sun overhead.
            toward: (-across.y, across.x),
            altitude,
            bottom: (altitude - disc.radius).tan(),
            top: (altitude + disc.radius).min(HIGHEST_SWEPT_ALTITUDE).tan(),
        }
    }
}

impl DiscPlane {
    /// The share of `disc` above a horizon at slope `horizon` in this plane.
    fn share_under(&self, horizon: f64, disc: SunDisc) -> f64 {
        if horizon <= self.bottom {
            1.0
        } else if horizon >= self.top {
            0.0
        } else {
            disc_share(self.altitude - horizon.atan(), disc.radius)
        }
    }

    /// The slope along the plane of a face with normal `n`: rays up to it go into the face.
    fn face_slope(&self, n: DVec3) -> f64 {
        if n.z > 0.0 {
            -(n.x * self.toward.0 + n.y * self.toward.1) / n.z
        } else {
            f64::INFINITY
        }
    }
}

/// A method's answer for one point.
enum Verdict {
    Lit,
    Shadowed,
    /// This share of a sun's disc is in view.
    Partly(f64),
    Unsure,
}

impl Decision<'_> {
    /// The share of the light that reaches `p` by exact rays: one toward a point (or a sun of
    /// no size), one per sample of a sun's disc. A sample below the face's own plane is hidden
    /// by the face itself.
    fn exact(&self, rays: Rays, texel: &Texel, p: DVec3, n: DVec3, to_light: DVec3) -> f64 {
        let origin = p + n * self.ray_offset;
        let distance = self.light.distance(p);
        let clear = |dir: DVec3| {
            n.dot(dir) > 0.0
                && match rays {
                    Rays::Mesh(bvh) => !bvh.occluded(
                        self.mesh,
                        &Ray { origin, dir },
                        0.0,
                        distance,
                        texel.triangle,
                    ),
                    // Its rays start on the surface and pass within a millimetre of it.
                    Rays::Samples(tin) => {
                        let (u, v) = tin.sample_position(p);
                        !tin.blocked_toward(u, v, dir, distance)
                    }
                }
        };
        self.share_clear(to_light, clear)
    }

    /// The share of the light toward `to_light` along whose rays `clear` holds: the one ray
    /// for a point, the disc's pattern for a sun of finite size.
    fn share_clear(&self, to_light: DVec3, clear: impl Fn(DVec3) -> bool) -> f64 {
        if self.disc_samples.is_empty() {
            return if clear(to_light) { 1.0 } else { 0.0 };
        }
        let seen = self.disc_samples.iter().filter(|d| clear(**d)).count();
        seen as f64 / self.disc_samples.len() as f64
    }

    /// The share of the light that reaches `p` on a face of the solid base (outward normal
    /// `n`), by exact rays through the samples from just off the face: the faces lie off the
    /// terrain's surface, where the sweeps, the light buffer and the mesh's rays know nothing.
    fn on_wall(
        &self,
        tin: &SampleGrid,
        holes: Option<&Holes>,
        p: DVec3,
        n: DVec3,
        to_light: DVec3,
    ) -> f64 {
        let origin = p + n * self.ray_offset;
        let distance = self.light.distance(p);
        let clear = |dir: DVec3| {
            // Out of a hole first: the rest of the way from over its rim.
            let from = match holes.map(|h| h.walk(origin, dir, 0.0, None)) {
                None => origin,
                Some(HoleExit::Rim(rim)) => rim + dir * self.ray_offset,
                Some(_) => return false,
            };
            n.dot(dir) > 0.0
                && tin
                    .meet(&Ray { origin: from, dir }, None)
                    .is_none_or(|m| m.point().distance(origin) > distance)
        };
        self.share_clear(to_light, clear)
    }

    /// The share of a sun's disc that reaches `p`, taking the horizon across the disc as
    /// straight, as it is over a fraction of a degree: one walk down the hierarchy finds the
    /// horizon in the vertical plane through the sun, between the disc's lowest and highest
    /// rays (the face's own plane is a horizon too).
    fn exact_across(&self, bvh: &Bvh, texel: &Texel, p: DVec3, n: DVec3) -> f64 {
        let plane = &self.disc_plane;
        let sight = Sightline {
            origin: p + n * self.ray_offset,
            toward: plane.toward,
            floor: plane.bottom.max(plane.face_slope(n)),
            ceiling: plane.top,
        };
        plane.share_under(
            bvh.horizon_slope(self.mesh, &sight, texel.triangle),
            self.disc,
        )
    }

    /// [`Self::exact_across`] against the DEM's own samples: the horizon in the sun's
    /// vertical plane by bisection between the disc's lowest and highest rays, each step an
    /// exact ray; a point clear below the disc or blocked above it takes one or two rays.
    /// Gives the share of the disc in view and the rays traced.
    fn across_samples(&self, tin: &SampleGrid, p: DVec3, n: DVec3) -> (f64, usize) {
        let plane = &self.disc_plane;
        let (toward, top) = (plane.toward, plane.top);
        let floor = plane.bottom.max(plane.face_slope(n));
        if floor >= top {
            return (0.0, 0);
        }
        let (u, v) = tin.sample_position(p);
        let blocked = |slope: f64| {
            let dir = DVec3::new(toward.0, toward.1, slope).normalize();
            tin.blocked_toward(u, v, dir, f64::INFINITY)
        };
        if !blocked(floor) {
            return (plane.share_under(floor, self.disc), 1);
        }
        if blocked(top) {
            return (0.0, 2);
        }
        let (mut lo, mut hi) = (floor, top);
        for _ in 0..HORIZON_BISECTIONS {
            let mid = 0.5 * (lo + hi);
            if blocked(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let horizon = 0.5 * (lo + hi);
        (
            plane.share_under(horizon, self.disc),
            2 + HORIZON_BISECTIONS,
        )
    }

    /// Classic shadow mapping: the nearest light sample against the point's depth, with a
    /// bias of half a sample plus the depth the surface's plane gains across one sample.
    /// A plane seen so edge-on that one sample spans many of its depths is called lit.
    fn shadow_map(&self, pass: &LightPass, p: DVec3, normal: DVec3) -> bool {
        let Some((view, buffer, sx, sy, depth)) = locate(pass, p) else {
            return true;
        };
        let (step, footprint) = (view.depth_step(p, normal), view.footprint(depth));
        if step > MAX_DEPTH_STEP * footprint {
            return true;
        }
        let bias = step + 0.5 * footprint;
        match buffer.get(sx as u32, sy as u32) {
            Some(s) => view.depth_of_nearness(s.nearness as f64) >= depth - bias,
            None => true,
        }
    }

    /// The hybrid's test of the 2 x 2 light samples whose centres surround the point. A sample votes lit
    /// when it sees the point's own triangle, nothing, or a surface no nearer the light than
    /// the point; it votes shadowed when it sees, nearer the light, a triangle farther from
    /// the point than the window spans. A nearer triangle close to the point is either the
    /// point's own slope or a small bump beside it: lit if within the slope's depth change
    /// across the window, unsure beyond. Only a unanimous vote decides.
    fn hybrid(&self, pass: &LightPass, texel: &Texel, p: DVec3, normal: DVec3) -> Verdict {
        let Some((view, buffer, sx, sy, depth)) = locate(pass, p) else {
            return Verdict::Unsure;
        };
        let (step, footprint) = (view.depth_step(p, normal), view.footprint(depth));
        if step > MAX_DEPTH_STEP * footprint {
            return Verdict::Unsure;
        }
        // Depth that fits the f32 nearness of the light buffer, whatever the scene's size.
        let epsilon = 1e-3 + depth.abs() * 1e-6;
        let slope_margin = step + 0.5 * footprint;
        let near_cells = (footprint / self.mesh.spacing[0].min(self.mesh.spacing[1]).max(1e-9))
            .ceil() as i64
            + 1;
        let own_cell = self.mesh.cell_of(texel.triangle as usize);
        let (cx, cy) = ((sx - 0.5).floor() as i64, (sy - 0.5).floor() as i64);
        let (mut lit, mut shadowed) = (0, 0);
        for y in cy..=cy + 1 {
            for x in cx..=cx + 1 {
                if x < 0 || y < 0 || x >= buffer.width() as i64 || y >= buffer.height() as i64 {
                    return Verdict::Unsure;
                }
                let Some(s) = buffer.get(x as u32, y as u32) else {
                    lit += 1;
                    continue;
                };
                let in_front = depth - view.depth_of_nearness(s.nearness as f64);
                if s.id == texel.triangle || in_front <= epsilon {
                    lit += 1;
                    continue;
                }
                let cell = self.mesh.cell_of(s.id as usize);
                let far = (cell.0 as i64 - own_cell.0 as i64)
                    .abs()
                    .max((cell.1 as i64 - own_cell.1 as i64).abs())
                    > near_cells;
                if far {
                    shadowed += 1;
                } else if in_front <= slope_margin {
                    lit += 1;
                } else {
                    return Verdict::Unsure;
                }
            }
        }
        match (lit, shadowed) {
            (_, 0) => Verdict::Lit,
            (0, _) => Verdict::Shadowed,
            _ => Verdict::Unsure,
        }
    }
}

impl Decision<'_> {
    /// The sweep's test for the light: a sun's disc or a point. A cell the sweep found
    /// wholly lit or wholly shadowed decides for both; an unknown cell leaves it to rays.
    fn swept(&self, horizon: &SunSweep, p: DVec3) -> Verdict {
        let Some(cell) = horizon.cell(self.mesh.grid_position(p)) else {
            return Verdict::Unsure;
        };
        match horizon.verdict(cell) {
            Certainty::Lit => Verdict::Lit,
            Certainty::Shadowed => Verdict::Shadowed,
            Certainty::Unsure if self.disc.radius > 0.0 => self.horizon_disc(horizon, cell, p),
            Certainty::Unsure => self.horizon(horizon, cell, p),
        }
    }

    /// The horizon's test: the clearances at the corners of the point's cell decide when
    /// they all stand clear of zero on the same side by a fraction of what the sun's ray
    /// climbs across a cell; a shadow edge through the cell, or a corner too close to call,
    /// leaves it to an exact ray.
    fn horizon(&self, horizon: &SunSweep, cell: CellPosition, p: DVec3) -> Verdict {
        let corners = horizon.corners(cell);
        let tolerance = horizon.tolerance(p.z);
        if corners.iter().all(|c| *c > tolerance) {
            Verdict::Lit
        } else if corners.iter().all(|c| *c < -tolerance) {
            Verdict::Shadowed
        } else {
            Verdict::Unsure
        }
    }

    /// The horizon's test for a sun's disc: full light where the lowest ray of the disc
    /// clears every corner of the cell by the tolerance, full shadow where its highest ray is
    /// blocked at every corner. Between, the share of the disc is read from the margin
    /// interpolated across the cell when the cell resolves the penumbra: its corners' margins
    /// differ by less than the disc's radius, and each is known to a quarter of it, within
    /// the disc. The hierarchy decides otherwise.
    fn horizon_disc(&self, horizon: &SunSweep, cell: CellPosition, p: DVec3) -> Verdict {
        let radius = self.disc.radius;
        let Some(corners) = horizon.disc_corners(cell) else {
            return Verdict::Unsure;
        };
        let tolerance = horizon.tolerance(p.z);
        if corners.iter().all(|c| c.low > tolerance) {
            return Verdict::Lit;
        }
        if corners.iter().all(|c| c.high < -tolerance) {
            return Verdict::Shadowed;
        }
        // A corner in full light beside one in full shadow: the penumbra is narrower than the
        // cell, and only rays can place it.
        if corners.iter().any(|c| c.low > tolerance) && corners.iter().any(|c| c.high < -tolerance)
        {
            return Verdict::Unsure;
        }
        let margins = corners.map(|c| horizon.margin(c, tolerance));
        let margin = cell.across(margins.map(|m| m.estimate));
        let within = |m: f64| m.clamp(-radius, radius);
        let known = margins
            .iter()
            .all(|m| within(m.most) - within(m.least) <= 0.25 * radius);
        let estimates = margins.map(|m| m.estimate);
        let spread = estimates.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - estimates.iter().copied().fold(f64::INFINITY, f64::min);
        if !(spread <= radius && known) {
            return Verdict::Unsure;
        }
        Verdict::Partly(disc_share(margin, radius))
    }
}

/// The light view whose buffer holds `p`, with p's position and depth in it.
fn locate(pass: &LightPass, p: DVec3) -> Option<(&View, &ZBuffer, f64, f64, f64)> {
    pass.views
        .iter()
        .zip(&pass.buffers)
        .find_map(|(view, buffer)| {
            let (sx, sy, nearness) = view.project_inside(p)?;
            Some((view, buffer, sx, sy, view.depth_of_nearness(nearness)))
        })
}

impl<'a> Decision<'a> {
    /// How shadows from `light` over `mesh` are decided: a sun's `disc` softens its
    /// shadows; a point light ignores it.
    fn new(mesh: &'a Mesh, light: &'a LightSource, disc: SunDisc) -> Decision<'a> {
        let (disc, disc_samples) = match light {
            LightSource::Sun { direction } if disc.radius > 0.0 => {
                (disc, disc_directions(*direction, disc.radius))
            }
            _ => (SunDisc::POINT, Vec::new()),
        };
        let sun = match light {
            LightSource::Sun { direction } => *direction,
            LightSource::Point { .. } => DVec3::Z,
        };
        let (_, radius) = mesh.bounding_sphere();
        Decision {
            mesh,
            light,
            disc,
            disc_samples,
            disc_plane: DiscPlane::of(sun, disc),
            ray_offset: SHADOW_RAY_OFFSET * radius.max(1.0),
        }
    }
}

impl ShadowMask {
    /// The pixels of `gbuffer` that [`ShadowMask::decide`] leaves to rays against the
    /// samples where the sweep `horizon` over `mesh` of a sun in `direction` is unsure (the
    /// default method over the samples), for another walk (the GPU's) to trace: the
    /// terrain that faces the sun, but for the base's walls, and across a disc where the
    /// disc is not wholly hidden by the face.
    pub fn unsure_over_samples(
        gbuffer: &GBuffer,
        mesh: &Mesh,
        direction: DVec3,
        disc: SunDisc,
        horizon: &SunSweep,
    ) -> Unsure {
        let light = LightSource::Sun { direction };
        let decision = Decision::new(mesh, &light, disc);
        let plane = decision.disc_plane;
        let across = decision.disc.radius > 0.0;
        // On every core, as `decide` reads the sweep.
        let found: Vec<(usize, DVec3, f64)> = gbuffer
            .texels
            .par_iter()
            .enumerate()
            .filter_map(|(i, texel)| {
                let texel = texel.filter(|t| !t.wall)?;
                let (p, n) = (gbuffer.point(&texel), texel.flat_normal.as_dvec3());
                let floor = plane.bottom.max(plane.face_slope(n));
                let unsure = matches!(decision.swept(horizon, p), Verdict::Unsure);
                (n.dot(direction) > 0.0 && unsure && (!across || floor < plane.top))
                    .then_some((i, p, floor))
            })
            .collect();
        let pixels = found.iter().map(|f| f.0).collect();
        let points = found.iter().map(|f| f.1).collect();
        let floors = found.iter().map(|f| f.2).collect();
        Unsure {
            pixels,
            points,
            floors,
            sun: direction,
            toward: plane.toward,
            top: plane.top,
            bisections: HORIZON_BISECTIONS,
            plane,
            disc: decision.disc,
        }
    }

    /// Decides, for every pixel of `gbuffer` that shows terrain, whether `light` reaches it.
    /// A sun's `disc` softens its shadows; a point light ignores it. The solid base's faces
    /// are decided by exact rays through `walls`, the samples, whatever the method.
    pub fn decide(
        gbuffer: &GBuffer,
        mesh: &Mesh,
        light: &LightSource,
        disc: SunDisc,
        occluders: Occluders,
        walls: Option<Samples>,
        cancel: &Cancel,
    ) -> Result<ShadowMask, Cancelled> {
        let decision = Decision::new(mesh, light, disc);
        let disc = decision.disc;
        // The references sample the disc's pattern; the other methods find the horizon
        // across it.
        let samples = match occluders {
            Occluders::Exact(samples) | Occluders::HorizonOverSamples { samples, .. } => {
                Some(samples)
            }
            _ => None,
        };
        let patterned = matches!(
            occluders,
            Occluders::Reference(_) | Occluders::Exact(_) | Occluders::Traced(_)
        );
        let tin = samples.map(|s| SampleGrid::with_pyramid(s.dem, s.pyramid, s.exaggeration));
        let walls = walls.map(|s| {
            let grid = SampleGrid::with_pyramid(s.dem, s.pyramid, s.exaggeration);
            (grid, Holes::new(s.dem, s.exaggeration))
        });
        let rays_per_pixel = if patterned {
            decision.disc_samples.len().max(1)
        } else {
            1
        };
        let w = gbuffer.width as usize;
        let mut sunlit = vec![0.0f32; gbuffer.texels.len()];
        let mut faces_away = vec![false; gbuffer.texels.len()];
        let counts = sunlit
            .par_chunks_mut(w.max(1))
            .zip(faces_away.par_chunks_mut(w.max(1)))
            .enumerate()
            .map(|(y, (row, away_row))| {
                cancel.check()?;
                let mut counts = Counts::default();
                for (x, (out, away)) in row.iter_mut().zip(away_row).enumerate() {
                    let Some(texel) = &gbuffer.texels[y * w + x] else {
                        continue;
                    };
                    let p = gbuffer.point(texel);
                    let to_light = light.toward(p);
                    let n = texel.flat_normal.as_dvec3();
                    if n.dot(to_light) <= 0.0 {
                        *away = true;
                        continue;
                    }
                    let share = if texel.wall {
                        match &walls {
                            Some((tin, holes)) => {
                                counts.rays += 1;
                                counts.traced += decision.disc_samples.len().max(1);
                                // A face inside a void's hole sees the light only over
                                // the hole's rim.
                                let holes = texel.void.then_some(holes);
                                decision.on_wall(tin, holes, p, n, to_light)
                            }
                            // No cast shadows asked for.
                            None => 1.0,
                        }
                    } else {
                        let (verdict, rays) = match occluders {
                            Occluders::None => (Verdict::Lit, None),
                            Occluders::Indirect(pass) => {
                                (Verdict::from(pass.lit[texel.triangle as usize]), None)
                            }
                            Occluders::ShadowMap(pass) => {
                                (Verdict::from(decision.shadow_map(pass, p, n)), None)
                            }
                            Occluders::Reference(bvh) => (Verdict::Unsure, Some(Rays::Mesh(bvh))),
                            Occluders::Exact(_) => {
                                (Verdict::Unsure, tin.as_ref().map(Rays::Samples))
                            }
                            Occluders::Traced(shares) => {
                                counts.rays += 1;
                                counts.traced += rays_per_pixel;
                                match shares[y * w + x] {
                                    share if share.is_finite() => {
                                        (Verdict::Partly(share as f64), None)
                                    }
                                    _ => (Verdict::Unsure, None),
                                }
                            }
                            Occluders::HorizonOverSamples {
                                horizon,
                                traced: Some((shares, rays)),
                                ..
                            } if shares[y * w + x].is_finite() => {
                                match decision.swept(horizon, p) {
                                    Verdict::Unsure => {
                                        counts.rays += 1;
                                        counts.traced += rays[y * w + x] as usize;
                                        (Verdict::Partly(shares[y * w + x] as f64), None)
                                    }
                                    verdict => (verdict, None),
                                }
                            }
                            Occluders::HorizonOverSamples { horizon, .. } => {
                                (decision.swept(horizon, p), tin.as_ref().map(Rays::Samples))
                            }
                            Occluders::Hybrid { pass, bvh } => {
                                (decision.hybrid(pass, texel, p, n), Some(Rays::Mesh(bvh)))
                            }
                            Occluders::Horizon { horizon, bvh } => {
                                (decision.swept(horizon, p), Some(Rays::Mesh(bvh)))
                            }
                        };
                        match (verdict, rays) {
                            (Verdict::Lit, _) => 1.0,
                            (Verdict::Shadowed, _) => 0.0,
                            (Verdict::Partly(share), _) => share,
                            // The other methods find the horizon across a disc: in one walk over the
                            // mesh, by bisection over the samples.
                            (Verdict::Unsure, Some(Rays::Mesh(bvh)))
                                if !patterned && disc.radius > 0.0 =>
                            {
                                counts.rays += 1;
                                counts.traced += 1;
                                decision.exact_across(bvh, texel, p, n)
                            }
                            (Verdict::Unsure, Some(Rays::Samples(tin)))
                                if !patterned && disc.radius > 0.0 =>
                            {
                                let (share, traced) = decision.across_samples(tin, p, n);
                                counts.rays += 1;
                                counts.traced += traced;
                                share
                            }
                            (Verdict::Unsure, Some(rays)) => {
                                counts.rays += 1;
                                counts.traced += rays_per_pixel;
                                decision.exact(rays, texel, p, n, to_light)
                            }
                            // Only the methods without rays are never unsure.
                            (Verdict::Unsure, None) => 1.0,
                        }
                    };
                    *out = share as f32;
                    counts.lit_pixels += usize::from(*out >= LIT_SHARE);
                    counts.penumbra_pixels += usize::from(*out > 0.0 && *out < 1.0);
                }
                Ok(counts)
            })
            .try_reduce(Counts::default, |a, b| Ok(a + b))?;
        Ok(ShadowMask {
            sunlit,
            faces_away,
            rays: counts.rays,
            traced: counts.traced,
            rays_per_pixel,
            lit_pixels: counts.lit_pixels,
            penumbra_pixels: counts.penumbra_pixels,
        })
    }
}

impl From<bool> for Verdict {
    fn from(lit: bool) -> Verdict {
        if lit { Verdict::Lit } else { Verdict::Shadowed }
    }
}

/// Share of terrain pixels whose decision differs between two masks of the same G-buffer.
pub fn disagreement(gbuffer: &GBuffer, a: &ShadowMask, b: &ShadowMask) -> f64 {
    let (mut terrain, mut differ) = (0usize, 0usize);
    for (i, t) in gbuffer.texels.iter().enumerate() {
        if t.is_some() {
            terrain += 1;
            differ += (a.is_lit(i) != b.is_lit(i)) as usize;
        }
    }
    if terrain == 0 {
        0.0
    } else {
        differ as f64 / terrain as f64
    }
}
