//! The numerical stress suite: random scenes over every extreme of eye, light, view distance
//! and terrain, checked against invariants that hold whatever the scene.
//!
//! The generator is seeded, so a failure reproduces; `DEMRAY_STRESS_CASES` scales the number
//! of cases of each property (the default keeps the file to a minute or two), and
//! `DEMRAY_STRESS_SEED` picks another seed to explore further. Failures found once are kept
//! below as plain regression tests.

use std::sync::Arc;

use demray::accel::max_mipmap::MaxMipmap;
use demray::accel::mesh_bvh::Bvh;
use demray::accel::sun_sweep::SunSweep;
use demray::dem::Dem;
use demray::pipeline::camera::{CameraError, Frame, View};
use demray::pipeline::eye_pass::{GBuffer, Visibility};
use demray::pipeline::light_pass::{Focus, LightPass, LightSource, light_views};
use demray::pipeline::mesh::Mesh;
use demray::pipeline::raster::Detail;
use demray::pipeline::shade::Normals;
use demray::pipeline::shadow::{Occluders, Samples, ShadowMask, ShadowMethod, SunDisc};
use demray::render::{RenderError, Renderer};
use demray::scene::{Light, Scene};
use glam::DVec3;
use proptest::prelude::*;
use proptest::test_runner::{Config, FileFailurePersistence, RngSeed};

/// Cases of the main property; the others take a share of it. Release builds run the full
/// suite (over 10,000 cases in all), the opt-level 1 dev profile a tenth.
fn cases(share: f64) -> u32 {
    let base: f64 = std::env::var("DEMRAY_STRESS_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if cfg!(debug_assertions) {
            1000.0
        } else {
            4000.0
        });
    ((base * share).round() as u32).max(1)
}

fn config(share: f64) -> Config {
    let seed = std::env::var("DEMRAY_STRESS_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0xde77_a15e_ed00);
    Config {
        cases: cases(share),
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: Some(Box::new(FileFailurePersistence::Direct(
            "tests/stress.proptest-regressions",
        ))),
        // Shrinking a render is slow; a failing case is already small.
        max_shrink_iters: 64,
        ..Config::default()
    }
}

// ---------------------------------------------------------------------------------------
// Terrains

/// The DEMs the suite draws from.
#[derive(Clone, Debug)]
enum Terrain {
    Flat {
        height: f32,
    },
    /// A plane z = height + gx * x + gy * y (x, y in metres from the DEM's centre).
    Tilted {
        height: f32,
        gx: f32,
        gy: f32,
    },
    /// Any heights at all.
    Rough {
        heights: Vec<f32>,
    },
    /// Flat with a few columns shooting up (or down).
    Spikes {
        base: f32,
        spikes: Vec<(usize, f32)>,
    },
    /// Terraces with vertical steps between them.
    Steps {
        base: f32,
        rise: f32,
        every: usize,
    },
    AllVoid,
    /// Only a few valid samples.
    MostlyVoid {
        keep: Vec<(usize, f32)>,
    },
}

#[derive(Clone, Debug)]
struct DemSpec {
    width: usize,
    height: usize,
    cell: [f64; 2],
    terrain: Terrain,
}

impl DemSpec {
    fn build(&self) -> Dem {
        let (w, h) = (self.width, self.height);
        let [cx, cy] = self.cell;
        let xy = |i: usize| {
            let (c, r) = ((i % w) as f64, (i / w) as f64);
            (
                (c - (w - 1) as f64 / 2.0) * cx,
                ((h - 1) as f64 / 2.0 - r) * cy,
            )
        };
        let n = w * h;
        let heights: Vec<f32> = match &self.terrain {
            Terrain::Flat { height } => vec![*height; n],
            Terrain::Tilted { height, gx, gy } => (0..n)
                .map(|i| {
                    let (x, y) = xy(i);
                    (*height as f64 + *gx as f64 * x + *gy as f64 * y) as f32
                })
                .collect(),
            Terrain::Rough { heights } => (0..n).map(|i| heights[i % heights.len()]).collect(),
            Terrain::Spikes { base, spikes } => {
                let mut v = vec![*base; n];
                for (at, rise) in spikes {
                    v[at % n] = base + rise;
                }
                v
            }
            Terrain::Steps { base, rise, every } => (0..n)
                .map(|i| base + rise * ((i % w) / every) as f32)
                .collect(),
            Terrain::AllVoid => vec![f32::NAN; n],
            Terrain::MostlyVoid { keep } => {
                let mut v = vec![f32::NAN; n];
                for (at, z) in keep {
                    v[at % n] = *z;
                }
                v
            }
        };
        Dem::from_heights(w, h, heights, self.cell)
    }
}

/// Heights up to +-1e4 m, often small.
fn height() -> impl Strategy<Value = f32> {
    prop_oneof![
        Just(0.0f32),
        -100.0f32..100.0,
        -1e4f32..1e4,
        Just(1e4f32),
        Just(-1e4f32)
    ]
}

/// Grid sizes from 1 x 1 to 49 x 49, with 1 x N, N x 1 and 2 x 2 often.
fn grid() -> impl Strategy<Value = (usize, usize)> {
    prop_oneof![
        Just((1, 1)),
        Just((2, 2)),
        (1usize..16).prop_map(|n| (1, n)),
        (1usize..16).prop_map(|n| (n, 1)),
        (2usize..17, 2usize..17),
        (2usize..17, 2usize..17),
        (2usize..17, 2usize..17),
        // Whole 16 x 16 blocks of cells, which the eye pass draws as fans where flat.
        (17usize..50, 17usize..50),
    ]
}

/// Cell sizes from 1 cm to 1 km, sometimes different along x and y.
fn cell() -> impl Strategy<Value = [f64; 2]> {
    prop_oneof![
        (-2.0f64..3.0).prop_map(|e| [10f64.powf(e); 2]),
        ((-2.0f64..3.0), (-2.0f64..3.0)).prop_map(|(a, b)| [10f64.powf(a), 10f64.powf(b)]),
    ]
}

fn terrain() -> impl Strategy<Value = Terrain> {
    prop_oneof![
        height().prop_map(|height| Terrain::Flat { height }),
        (height(), -2.0f32..2.0, -2.0f32..2.0).prop_map(|(height, gx, gy)| Terrain::Tilted {
            height,
            gx,
            gy
        }),
        prop::collection::vec(height(), 1..64).prop_map(|heights| Terrain::Rough { heights }),
        (
            height(),
            prop::collection::vec((0usize..256, -1e4f32..1e4), 1..4)
        )
            .prop_map(|(base, spikes)| Terrain::Spikes { base, spikes }),
        (height(), -1e4f32..1e4, 1usize..4).prop_map(|(base, rise, every)| Terrain::Steps {
            base,
            rise,
            every
        }),
        Just(Terrain::AllVoid),
        prop::collection::vec((0usize..256, height()), 0..3)
            .prop_map(|keep| Terrain::MostlyVoid { keep }),
    ]
}

fn dem_spec() -> impl Strategy<Value = DemSpec> {
    (grid(), cell(), terrain()).prop_map(|((width, height), cell, terrain)| DemSpec {
        width,
        height,
        cell,
        terrain,
    })
}

// ---------------------------------------------------------------------------------------
// Scenes

/// Where the eye is, relative to the DEM (local frame, before exaggeration of the terrain is
/// known, so heights are taken from the built mesh's bounds).
#[derive(Clone, Debug)]
enum EyePlace {
    /// Exactly above the target.
    Overhead { height: f64 },
    /// On the terrain's top or bottom bound, plus a hair.
    AtSurface { top: bool, hair: f64 },
    /// Below the lowest point of the terrain.
    Below { depth: f64 },
    /// Far away in some direction.
    Far { distance: f64, dir: [f64; 3] },
    /// Anywhere within a few extents.
    Around { at: [f64; 3] },
}

#[derive(Clone, Debug)]
enum LightPlace {
    Sun {
        azimuth: f64,
        altitude: f64,
    },
    /// A point light at a fraction of the terrain's bounds (inside it when z is low).
    PointInBounds {
        at: [f64; 3],
    },
    PointAtEye,
    PointFar {
        distance: f64,
        dir: [f64; 3],
    },
}

#[derive(Clone, Debug)]
struct SceneSpec {
    size: [u32; 2],
    eye: EyePlace,
    /// Target as a fraction of the terrain's bounds.
    target: [f64; 3],
    f: f64,
    light: LightPlace,
    exaggeration: f64,
    precision: f64,
    light_resolution: u32,
    shadows: ShadowMethod,
    normals: Normals,
    offset: [f64; 3],
}

fn unit() -> impl Strategy<Value = [f64; 3]> {
    (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
        .prop_map(|(x, y, z)| {
            let v = DVec3::new(x, y, z);
            if v.length() < 1e-3 {
                DVec3::Z
            } else {
                v.normalize()
            }
        })
        .prop_map(|v| v.to_array())
}

fn altitude() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.01),
        Just(-0.01),
        Just(0.0),
        Just(90.0),
        Just(-90.0),
        -90.0f64..90.0,
        0.01f64..5.0,
    ]
}

fn eye_place() -> impl Strategy<Value = EyePlace> {
    prop_oneof![
        (-3.0f64..4.0).prop_map(|e| EyePlace::Overhead {
            height: 10f64.powf(e)
        }),
        (any::<bool>(), -6.0f64..0.0).prop_map(|(top, e)| EyePlace::AtSurface {
            top,
            hair: 10f64.powf(e)
        }),
        (-2.0f64..4.0).prop_map(|e| EyePlace::Below {
            depth: 10f64.powf(e)
        }),
        ((4.0f64..16.0), unit()).prop_map(|(e, dir)| EyePlace::Far {
            distance: 10f64.powf(e),
            dir
        }),
        (-3.0f64..3.0, -3.0f64..3.0, -1.0f64..4.0)
            .prop_map(|(x, y, z)| EyePlace::Around { at: [x, y, z] }),
    ]
}

fn light_place() -> impl Strategy<Value = LightPlace> {
    prop_oneof![
        3 => (0.0f64..360.0, altitude())
            .prop_map(|(azimuth, altitude)| LightPlace::Sun { azimuth, altitude }),
        1 => (-1.5f64..1.5, -1.5f64..1.5, -0.5f64..2.0)
            .prop_map(|(x, y, z)| LightPlace::PointInBounds { at: [x, y, z] }),
        1 => Just(LightPlace::PointAtEye),
        1 => ((2.0f64..16.0), unit())
            .prop_map(|(e, dir)| LightPlace::PointFar { distance: 10f64.powf(e), dir }),
    ]
}

fn method() -> impl Strategy<Value = ShadowMethod> {
    prop::sample::select(ShadowMethod::ALL.to_vec())
}

fn offset() -> impl Strategy<Value = [f64; 3]> {
    prop_oneof![
        Just([0.0; 3]),
        (-1e7f64..1e7, -1e7f64..1e7, -1e4f64..1e4).prop_map(|(x, y, z)| [x, y, z]),
        Just([1e7, -1e7, 0.0]),
    ]
}

fn scene_spec() -> impl Strategy<Value = SceneSpec> {
    (
        (
            prop_oneof![
                Just([1u32, 1u32]),
                (1u32..4, 1u32..64).prop_map(|(a, b)| [a, b]),
                (16u32..65, 16u32..49).prop_map(|(a, b)| [a, b]),
            ],
            eye_place(),
            (-0.6f64..0.6, -0.6f64..0.6, -0.2f64..1.2).prop_map(|(x, y, z)| [x, y, z]),
            (-2.0f64..2.0).prop_map(|e| 10f64.powf(e)),
            light_place(),
        ),
        (
            prop_oneof![Just(0.0), Just(1.0), 0.0f64..100.0, Just(100.0)],
            prop_oneof![Just(1.0), 0.25f64..2.0],
            prop_oneof![Just(1u32), 2u32..256],
            method(),
            prop_oneof![Just(Normals::Smooth), Just(Normals::Flat)],
            offset(),
        ),
    )
        .prop_map(
            |(
                (size, eye, target, f, light),
                (exaggeration, precision, light_resolution, shadows, normals, offset),
            )| SceneSpec {
                size,
                eye,
                target,
                f,
                light,
                exaggeration,
                precision,
                light_resolution,
                shadows,
                normals,
                offset,
            },
        )
}

/// The terrain's bounds in the local frame at an exaggeration (from the DEM's samples).
fn bounds(dem: &Dem, exaggeration: f64) -> (DVec3, DVec3) {
    let (ex, ey) = dem.extent();
    let (lo, hi) = dem
        .heights
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), h| {
            (lo.min(*h as f64), hi.max(*h as f64))
        });
    let (z0, z1) = (lo * exaggeration, hi * exaggeration);
    (
        DVec3::new(-ex / 2.0, -ey / 2.0, z0.min(z1)),
        DVec3::new(ex / 2.0, ey / 2.0, z0.max(z1)),
    )
}

impl SceneSpec {
    fn scene(&self, dem: &Dem) -> Scene {
        let (lo, hi) = bounds(dem, self.exaggeration);
        let size = (hi - lo).max(DVec3::splat(1.0));
        let at = |f: [f64; 3]| (lo + hi) / 2.0 + DVec3::from(f) * size;
        let target = at(self.target);
        let eye = match &self.eye {
            EyePlace::Overhead { height } => target + DVec3::Z * *height,
            EyePlace::AtSurface { top, hair } => {
                let z = if *top { hi.z + hair } else { lo.z - hair };
                DVec3::new(target.x + 0.3 * size.x, target.y - 0.2 * size.y, z)
            }
            EyePlace::Below { depth } => DVec3::new(target.x, target.y, lo.z - depth),
            EyePlace::Far { distance, dir } => target + DVec3::from(*dir) * *distance,
            EyePlace::Around { at: a } => at(*a),
        };
        let light = match &self.light {
            LightPlace::Sun { azimuth, altitude } => Light::Sun {
                azimuth: *azimuth,
                altitude: *altitude,
            },
            LightPlace::PointInBounds { at: a } => Light::Point {
                position: at(*a).to_array(),
            },
            LightPlace::PointAtEye => Light::Point {
                position: eye.to_array(),
            },
            LightPlace::PointFar { distance, dir } => Light::Point {
                position: (target + DVec3::from(*dir) * *distance).to_array(),
            },
        };
        let offset = DVec3::from(self.offset);
        let light = match light {
            Light::Point { position } => Light::Point {
                position: (DVec3::from(position) + offset).to_array(),
            },
            sun => sun,
        };
        Scene {
            size: self.size,
            eye: (eye + offset).to_array(),
            target: (target + offset).to_array(),
            f: self.f,
            light,
            precision: self.precision,
            light_resolution: self.light_resolution,
            shadows: self.shadows,
            normals: self.normals,
            exaggeration: self.exaggeration,
            world_offset: self.offset,
            ..Scene::default()
        }
    }
}

// ---------------------------------------------------------------------------------------
// Checks

fn finite(v: glam::Vec3) -> bool {
    v.is_finite()
}

/// No NaN or infinity anywhere in the G-buffer, a mask of the right size, lit only on terrain.
fn check_buffers(renderer: &Renderer, scene: &Scene) -> Result<(), TestCaseError> {
    let (gbuffer, mask) = renderer.last_mask().expect("a render leaves its buffers");
    let n = (scene.size[0] * scene.size[1]) as usize;
    prop_assert_eq!(gbuffer.texels.len(), n);
    prop_assert_eq!(mask.sunlit.len(), n);
    for (i, texel) in gbuffer.texels.iter().enumerate() {
        match texel {
            None => prop_assert!(
                mask.sunlit[i] == 0.0,
                "pixel {} is lit but shows the sky",
                i
            ),
            Some(t) => {
                let p = gbuffer.point(t);
                prop_assert!(p.is_finite(), "pixel {}: point {:?}", i, p);
                prop_assert!(
                    finite(t.smooth_normal) && finite(t.flat_normal) && t.height.is_finite(),
                    "pixel {}: {:?}",
                    i,
                    t
                );
                prop_assert!((t.smooth_normal.length() - 1.0).abs() < 1e-3);
                prop_assert!((t.flat_normal.length() - 1.0).abs() < 1e-3);
            }
        }
    }
    Ok(())
}

fn check_orthonormal(frame: &Frame) -> Result<(), TestCaseError> {
    let Frame { right, up, forward } = *frame;
    for (a, b) in [(right, up), (up, forward), (forward, right)] {
        prop_assert!(a.dot(b).abs() < 1e-9, "not orthogonal: {:?}", frame);
    }
    for v in [right, up, forward] {
        prop_assert!((v.length() - 1.0).abs() < 1e-9, "not unit: {:?}", frame);
    }
    prop_assert!(
        (right.cross(up) + forward).length() < 1e-9,
        "not left-handed: {:?}",
        frame
    );
    Ok(())
}

fn render(renderer: &mut Renderer, scene: &Scene) -> Result<demray::Frame, RenderError> {
    renderer.render(scene, &demray::Cancel::never(), &mut |_| {})
}

/// Renders and checks every invariant that holds for any scene.
fn check_any_scene(dem: Dem, scene: &Scene) -> Result<(), TestCaseError> {
    let mut renderer = Renderer::new(Arc::new(dem));
    let view = View::perspective(
        scene.local_eye(),
        scene.local_target(),
        scene.f,
        0.01,
        scene.size[0],
        scene.size[1],
    );
    let frame = match render(&mut renderer, scene) {
        Ok(frame) => frame,
        Err(RenderError::Camera(CameraError::EyeAtTarget)) => {
            prop_assert!((scene.local_eye() - scene.local_target()).length() < 1e-6);
            return Ok(());
        }
        Err(e) => return Err(TestCaseError::fail(format!("render failed: {e}"))),
    };
    check_orthonormal(&view.expect("the renderer accepted this view").frame)?;
    let [w, h] = scene.size;
    prop_assert_eq!((frame.image.width, frame.image.height), (w, h));
    prop_assert_eq!(frame.image.pixels.len(), (w * h) as usize);
    prop_assert!(frame.image.pixels.iter().all(|p| p[3] == 255));
    check_buffers(&renderer, scene)
}

proptest! {
    #![proptest_config(config(1.0))]

    /// Any scene renders, with nothing non-finite anywhere, or fails with a clear error.
    #[test]
    fn any_scene_renders_with_finite_buffers(dem in dem_spec(), spec in scene_spec()) {
        let dem = dem.build();
        let scene = spec.scene(&dem);
        check_any_scene(dem, &scene)?;
    }
}

/// The G-buffer and one method's shadow mask for a scene, the method forced even where the
/// renderer would skip the shadow work (a sun higher than every slope).
fn decide(dem: &Dem, scene: &Scene, methods: &[ShadowMethod]) -> (GBuffer, Vec<ShadowMask>) {
    let never = demray::Cancel::never();
    let surface = demray::pipeline::surface::Surface::fit(dem);
    let mesh = Mesh::build(&surface, scene.precision, scene.exaggeration).expect("a mesh");
    let bvh = Bvh::build(&mesh);
    let pyramid = MaxMipmap::build(dem.width, dem.height, &dem.heights, scene.exaggeration);
    let samples = Samples {
        dem,
        pyramid: &pyramid,
        exaggeration: scene.exaggeration,
    };
    let light = scene.local_light();
    let horizon = match light {
        LightSource::Sun { direction } => Some(SunSweep::of_mesh(&mesh, direction)),
        LightSource::Point { .. } => None,
    };
    let view = View::perspective(
        scene.local_eye(),
        scene.local_target(),
        scene.f,
        0.01,
        scene.size[0],
        scene.size[1],
    )
    .expect("a view");
    let visibility = Visibility::rasterise(
        &mesh,
        &view,
        Detail::Adaptive {
            max_error_px: scene.lod_error_px,
        },
        None,
        &never,
    )
    .unwrap();
    let gbuffer = GBuffer::build(&visibility, &mesh, &surface, dem, None);
    // As the renderer does: the light's views cut down to what the eye sees.
    let views = light_views(&mesh, &light, scene.light_resolution);
    let focused = Focus::on(&views, &gbuffer).apply(&views);
    let light_pass = LightPass::run(&mesh, focused, None, &never).unwrap();
    let masks = methods
        .iter()
        .map(|method| {
            let occluders = match (method, &horizon) {
                (ShadowMethod::None, _) => Occluders::None,
                (ShadowMethod::Indirect, _) => Occluders::Indirect(&light_pass),
                (ShadowMethod::ShadowMap, _) => Occluders::ShadowMap(&light_pass),
                (ShadowMethod::Reference, _) => Occluders::Reference(&bvh),
                // Its rays start on the samples' own surface, under the mesh's point.
                (ShadowMethod::Exact, _) => Occluders::Exact(samples),
                (ShadowMethod::Horizon, Some(horizon)) => Occluders::Horizon { horizon, bvh: &bvh },
                (ShadowMethod::Horizon | ShadowMethod::Hybrid, _) => Occluders::Hybrid {
                    pass: &light_pass,
                    bvh: &bvh,
                },
            };
            ShadowMask::decide(
                &gbuffer,
                &mesh,
                &light,
                SunDisc::POINT,
                occluders,
                None,
                &never,
            )
            .unwrap()
        })
        .collect();
    (gbuffer, masks)
}

/// Whether every triangle is wide enough in the light buffer to hold a sample centre (its
/// inscribed circle is wider than a sample's diagonal): the paper's flags need that, since a
/// triangle that wins no sample is taken to be in shadow.
fn light_buffer_resolves_every_triangle(dem: &Dem, scene: &Scene) -> bool {
    let surface = demray::pipeline::surface::Surface::fit(dem);
    let mesh = Mesh::build(&surface, scene.precision, scene.exaggeration).expect("a mesh");
    let views = light_views(&mesh, &scene.local_light(), scene.light_resolution);
    let [view] = views.as_slice() else {
        return false;
    };
    (0..mesh.triangle_count()).all(|t| {
        let Some(p) = mesh
            .vertices(t)
            .map(|v| view.project(v).map(|(x, y, _)| glam::DVec2::new(x, y)))
            .into_iter()
            .collect::<Option<Vec<_>>>()
        else {
            return false;
        };
        let area = (p[1] - p[0]).perp_dot(p[2] - p[0]).abs() / 2.0;
        let perimeter = p[0].distance(p[1]) + p[1].distance(p[2]) + p[2].distance(p[0]);
        2.0 * area / perimeter >= 0.75
    })
}

/// A plane (horizontal or tilted), a sun above it and an eye above it.
#[derive(Clone, Debug)]
struct PlaneCase {
    dem: DemSpec,
    /// Degrees above the plane.
    elevation: f64,
    azimuth: f64,
    eye: [f64; 3],
    size: [u32; 2],
    f: f64,
    light_resolution: u32,
    offset: [f64; 3],
}

fn plane_case(tilted: bool) -> impl Strategy<Value = PlaneCase> {
    let slope = if tilted { 1.5f32 } else { 0.0 };
    (
        (
            2usize..17,
            2usize..17,
            cell(),
            height(),
            -slope..=slope,
            -slope..=slope,
        ),
        prop_oneof![Just(0.01), 0.01f64..1.0, 0.01f64..90.0],
        0.0f64..360.0,
        (-1.5f64..1.5, -1.5f64..1.5, 0.05f64..3.0),
        (16u32..65, 16u32..49),
        (-1.0f64..1.0).prop_map(|e| 10f64.powf(e)),
        prop_oneof![Just(1u32), 16u32..256],
        offset(),
    )
        .prop_map(
            move |((w, h, cell, height, gx, gy), elevation, azimuth, eye, size, f, res, offset)| {
                PlaneCase {
                    dem: DemSpec {
                        width: w,
                        height: h,
                        cell,
                        terrain: Terrain::Tilted { height, gx, gy },
                    },
                    elevation,
                    azimuth,
                    eye: [eye.0, eye.1, eye.2],
                    size: [size.0, size.1],
                    f,
                    light_resolution: res,
                    offset,
                }
            },
        )
}

impl PlaneCase {
    /// The plane's unit normal.
    fn normal(&self) -> DVec3 {
        let Terrain::Tilted { gx, gy, .. } = self.dem.terrain else {
            unreachable!("plane cases are planes")
        };
        DVec3::new(-gx as f64, -gy as f64, 1.0).normalize()
    }

    /// The sun's angle above the plane. Heights are f32, so a tilted plane is only planar to
    /// half an ulp of its highest point: a sun must stand clear of those bumps.
    fn elevation(&self, dem: &Dem) -> f64 {
        let n = self.normal();
        if n.z == 1.0 {
            return self.elevation;
        }
        let top = dem.heights.iter().fold(1e-30f32, |m, h| m.max(h.abs()));
        let ulp = (f32::from_bits(top.to_bits() + 1) - top) as f64;
        let cell = self.dem.cell[0].min(self.dem.cell[1]);
        self.elevation.max((4.0 * ulp / cell).atan().to_degrees())
    }

    fn scene(&self, dem: &Dem) -> Scene {
        let n = self.normal();
        // A sun `elevation` degrees above the plane, toward `azimuth` in the plane's frame.
        let frame = Frame::looking_along(-n).expect("a normal is not zero");
        let (az, el) = (self.azimuth.to_radians(), self.elevation(dem).to_radians());
        let toward = n * el.sin() + (frame.right * az.sin() + frame.up * az.cos()) * el.cos();
        let (azimuth, altitude) = (
            toward.x.atan2(toward.y).to_degrees(),
            toward.z.clamp(-1.0, 1.0).asin().to_degrees(),
        );
        let (lo, hi) = bounds(dem, 1.0);
        let span = (hi - lo).truncate().max_element().max(1e-3);
        let centre = (lo + hi) / 2.0;
        let foot = DVec3::new(self.eye[0] * span, self.eye[1] * span, 0.0);
        // The plane's height under the eye, then the eye above the plane along its normal.
        let ground = centre.z + n.x / -n.z * foot.x + n.y / -n.z * foot.y;
        let eye = DVec3::new(foot.x, foot.y, ground) + n * (self.eye[2] * span);
        let offset = DVec3::from(self.offset);
        Scene {
            size: self.size,
            eye: (eye + offset).to_array(),
            target: (centre + offset).to_array(),
            f: self.f,
            light: Light::Sun { azimuth, altitude },
            light_resolution: self.light_resolution,
            world_offset: self.offset,
            ..Scene::default()
        }
    }
}

proptest! {
    #![proptest_config(config(0.5))]

    /// Flat ground under any sun above its horizon is lit everywhere, by every method.
    #[test]
    fn flat_ground_is_lit_everywhere(case in prop_oneof![plane_case(false), plane_case(true)]) {
        check_plane_is_lit(&case)?;
    }
}

/// Every terrain pixel of a plane case lit, by every method (the paper's flags only where
/// the light buffer resolves every triangle). Returns how many pixels show the plane.
fn check_plane_is_lit(case: &PlaneCase) -> Result<usize, TestCaseError> {
    let dem = case.dem.build();
    let scene = case.scene(&dem);
    let (gbuffer, masks) = decide(&dem, &scene, &ShadowMethod::ALL);
    let terrain = gbuffer.texels.iter().flatten().count();
    let resolved = light_buffer_resolves_every_triangle(&dem, &scene);
    for (method, mask) in ShadowMethod::ALL.iter().zip(&masks) {
        if *method == ShadowMethod::Indirect && !resolved {
            continue;
        }
        let dark: Vec<usize> = (0..mask.sunlit.len())
            .filter(|i| gbuffer.texels[*i].is_some() && !mask.is_lit(*i))
            .collect();
        prop_assert!(
            dark.is_empty(),
            "{:?}: {} of {} terrain pixels in shadow: {:?}",
            method,
            dark.len(),
            terrain,
            &dark[..dark.len().min(8)]
        );
    }
    Ok(terrain)
}

/// Lines of sight of every length, often within a hair of the vertical (where T divides by
/// the horizontal length) and around the ring where the blend toward north turns over.
fn line_of_sight() -> impl Strategy<Value = DVec3> {
    let near_vertical =
        (-12.0f64..-1.0, 0.0f64..std::f64::consts::TAU, any::<bool>()).prop_map(|(e, az, down)| {
            let h = 10f64.powf(e);
            DVec3::new(h * az.sin(), h * az.cos(), if down { -1.0 } else { 1.0 })
        });
    let ring = (
        0.0095f64..0.0105,
        0.0f64..std::f64::consts::TAU,
        any::<bool>(),
    )
        .prop_map(|(h, az, down)| {
            let z = (1.0 - h * h).sqrt();
            DVec3::new(h * az.sin(), h * az.cos(), if down { -z } else { z })
        });
    (
        prop_oneof![
            unit().prop_map(DVec3::from),
            near_vertical,
            ring,
            Just(DVec3::Z),
            Just(-DVec3::Z),
            // The line of sight where the blended up vector turns over, met exactly.
            (0.0099f64..0.00991, any::<bool>()).prop_map(|(h, down)| {
                let z = (1.0 - h * h).sqrt();
                if down {
                    DVec3::new(0.0, -h, -z)
                } else {
                    DVec3::new(0.0, h, z)
                }
            }),
        ],
        -8.0f64..12.0,
    )
        .prop_map(|(d, e)| d * 10f64.powf(e))
}

proptest! {
    #![proptest_config(config(0.5))]

    /// The paper's T made robust: orthonormal to 1e-9 for any line of sight.
    #[test]
    fn the_viewing_transform_stays_orthonormal(d in line_of_sight()) {
        check_orthonormal(&Frame::looking_along(d).expect("a line of sight"))?;
    }
}

/// A scene with shadows to decide: rough or stepped terrain, a sun or a point light, an eye
/// anywhere above or around it.
fn shadowed_scene() -> impl Strategy<Value = (DemSpec, SceneSpec)> {
    let terrain = prop_oneof![
        prop::collection::vec(-100.0f32..100.0, 4..64)
            .prop_map(|heights| Terrain::Rough { heights }),
        (
            height(),
            prop::collection::vec((0usize..256, 10.0f32..300.0), 1..4)
        )
            .prop_map(|(base, spikes)| Terrain::Spikes { base, spikes }),
        (height(), 5.0f32..100.0, 1usize..4).prop_map(|(base, rise, every)| Terrain::Steps {
            base,
            rise,
            every
        }),
    ];
    let dem = ((4usize..17, 4usize..17), terrain).prop_map(|((width, height), terrain)| DemSpec {
        width,
        height,
        cell: [10.0, 10.0],
        terrain,
    });
    let eye = prop_oneof![
        (10.0f64..1000.0).prop_map(|height| EyePlace::Overhead { height }),
        (-2.0f64..2.0, -2.0f64..2.0, 0.5f64..3.0)
            .prop_map(|(x, y, z)| EyePlace::Around { at: [x, y, z] }),
    ];
    let light = prop_oneof![
        (0.0f64..360.0, 2.0f64..60.0)
            .prop_map(|(azimuth, altitude)| LightPlace::Sun { azimuth, altitude }),
        (-1.5f64..1.5, -1.5f64..1.5, 1.5f64..4.0)
            .prop_map(|(x, y, z)| LightPlace::PointInBounds { at: [x, y, z] }),
    ];
    // The target off the DEM's centre: an eye exactly above the centre of a symmetric grid
    // puts whole lines of pixel centres exactly on triangle edges, where a terminator
    // (one face lit, its neighbour turned away) flips a line of pixels at any move at all.
    let target = (-0.4f64..0.4, -0.4f64..0.4).prop_map(|(x, y)| [x, y, 0.5]);
    (dem, eye, target, light, method(), 0.5f64..2.0, offset()).prop_map(
        |(dem, eye, target, light, shadows, f, offset)| {
            let spec = SceneSpec {
                size: [64, 48],
                eye,
                target,
                f,
                light,
                exaggeration: 1.0,
                precision: 1.0,
                light_resolution: 256,
                shadows,
                normals: Normals::Smooth,
                offset,
            };
            (dem, spec)
        },
    )
}

/// Pixels whose decision (terrain or sky, lit or not) differs between two renders.
fn changed_decisions(a: &Renderer, b: (&GBuffer, &ShadowMask)) -> usize {
    let (ga, ma) = a.last_mask().expect("a render");
    let (gb, mb) = b;
    (0..ma.sunlit.len())
        .filter(|i| {
            ga.texels[*i].is_some() != gb.texels[*i].is_some() || ma.is_lit(*i) != mb.is_lit(*i)
        })
        .count()
}

/// Moving the eye by a millimetre changes the decision of under 0.1 % of the pixels, over
/// the whole run. One case may flip a little more: one line of pixels, where a triangle
/// edge runs straight along a row or column of pixel centres (the eye overhead, north up,
/// over the grid) and the move carries it across them all at once.
#[test]
fn a_millimetre_changes_almost_no_decision() {
    let mut runner = proptest::test_runner::TestRunner::new(config(0.25));
    let (changed_in_all, pixels_in_all) = (
        std::sync::atomic::AtomicUsize::new(0),
        std::sync::atomic::AtomicUsize::new(0),
    );
    let order = std::sync::atomic::Ordering::Relaxed;
    runner
        .run(&(shadowed_scene(), unit()), |((dem, spec), dir)| {
            let dem = Arc::new(dem.build());
            let scene = spec.scene(&dem);
            let mut renderer = Renderer::new(dem.clone());
            render(&mut renderer, &scene).expect("renders");
            let (gbuffer, mask) = renderer.last_mask().expect("a render");
            let moved = Scene {
                eye: (DVec3::from(scene.eye) + DVec3::from(dir) * 1e-3).to_array(),
                ..scene.clone()
            };
            render(&mut renderer, &moved).expect("renders");
            let changed = changed_decisions(&renderer, (&gbuffer, &mask));
            let pixels = mask.sunlit.len();
            let line = scene.size[0].max(scene.size[1]) as usize;
            prop_assert!(
                changed * 1000 < pixels + 1000 * line,
                "{} of {} pixels changed",
                changed,
                pixels
            );
            changed_in_all.fetch_add(changed, order);
            pixels_in_all.fetch_add(pixels, order);
            Ok(())
        })
        .unwrap();
    let (changed, pixels) = (changed_in_all.load(order), pixels_in_all.load(order));
    assert!(
        changed * 1000 < pixels,
        "{changed} of {pixels} pixels changed"
    );
    eprintln!("a millimetre changed {changed} of {pixels} decisions");
}

proptest! {
    #![proptest_config(config(0.25))]

    /// Translating the whole scene by up to 1e7 m changes no decision.
    #[test]
    fn translating_by_ten_thousand_kilometres_changes_no_decision(
        (dem, spec) in shadowed_scene(),
        shift in (-1e7f64..1e7, -1e7f64..1e7, -1e7f64..1e7),
    ) {
        let dem = Arc::new(dem.build());
        let scene = spec.scene(&dem);
        let mut renderer = Renderer::new(dem.clone());
        render(&mut renderer, &scene).expect("renders");
        let (gbuffer, mask) = renderer.last_mask().expect("a render");
        let shift = DVec3::new(shift.0, shift.1, shift.2);
        let moved = |p: [f64; 3]| (DVec3::from(p) + shift).to_array();
        let translated = Scene {
            eye: moved(scene.eye),
            target: moved(scene.target),
            light: match scene.light {
                Light::Point { position } => Light::Point { position: moved(position) },
                sun => sun,
            },
            world_offset: moved(scene.world_offset),
            ..scene.clone()
        };
        let mut other = Renderer::new(dem);
        render(&mut other, &translated).expect("renders");
        prop_assert_eq!(changed_decisions(&other, (&gbuffer, &mask)), 0);
    }
}

/// Smooth terrain (a plane or gentle waves) under a sun higher than its steepest slope:
/// no cast shadow anywhere, so no shadow edge.
fn unshadowed_scene() -> impl Strategy<Value = (DemSpec, Scene)> {
    let terrain = prop_oneof![
        (height(), -0.3f32..0.3, -0.3f32..0.3).prop_map(|(height, gx, gy)| Terrain::Tilted {
            height,
            gx,
            gy
        }),
        (0.0f32..3.0).prop_map(|a| Terrain::Rough {
            heights: (0..16).map(|k| a * (k as f32 * 0.9).sin()).collect()
        }),
    ];
    (
        (2usize..13, 2usize..13, terrain),
        0.0f64..360.0,
        60.0f64..90.0,
        (-1.0f64..1.0, -1.0f64..1.0, 0.5f64..2.0),
    )
        .prop_map(|((w, h, terrain), azimuth, altitude, eye)| {
            let dem = DemSpec {
                width: w,
                height: h,
                cell: [10.0, 10.0],
                terrain,
            };
            let built = dem.build();
            let (lo, hi) = bounds(&built, 1.0);
            let span = (hi - lo).max_element().max(1.0);
            let centre = (lo + hi) / 2.0;
            let scene = Scene {
                size: [48, 32],
                eye: (centre + DVec3::new(eye.0, eye.1, eye.2) * span).to_array(),
                target: centre.to_array(),
                light: Light::Sun { azimuth, altitude },
                light_resolution: 256,
                ..Scene::default()
            };
            (dem, scene)
        })
}

proptest! {
    #![proptest_config(config(0.25))]

    /// The paper's flags and the exact rays agree wherever no shadow edge falls.
    #[test]
    fn indirect_and_reference_agree_without_shadow_edges((dem, scene) in unshadowed_scene()) {
        let dem = dem.build();
        let (gbuffer, masks) = decide(&dem, &scene, &[ShadowMethod::Indirect, ShadowMethod::Reference]);
        let differ: Vec<usize> = (0..masks[0].sunlit.len())
            .filter(|i| gbuffer.texels[*i].is_some() && masks[0].is_lit(*i) != masks[1].is_lit(*i))
            .collect();
        prop_assert!(differ.is_empty(), "{} pixels differ: {:?}", differ.len(), &differ[..differ.len().min(8)]);
    }
}

// ---------------------------------------------------------------------------------------
// Single extremes and regressions

fn small_dem() -> Arc<Dem> {
    let heights = (0..64).map(|i| ((i * 37 % 11) as f32) * 3.0).collect();
    Arc::new(Dem::from_heights(8, 8, heights, [10.0, 10.0]))
}

#[test]
fn an_eye_at_the_target_is_a_clear_error() {
    for offset in [[0.0; 3], [1e7, -1e7, 1e4]] {
        let at = [offset[0] + 5.0, offset[1] - 3.0, offset[2] + 20.0];
        let scene = Scene {
            size: [16, 16],
            eye: at,
            target: at,
            world_offset: offset,
            ..Scene::default()
        };
        let mut renderer = Renderer::new(small_dem());
        let error = render(&mut renderer, &scene)
            .err()
            .expect("no line of sight");
        assert_eq!(error, RenderError::Camera(CameraError::EyeAtTarget));
        assert!(
            error
                .to_string()
                .contains("the eye and the target are the same point")
        );
    }
}

#[test]
fn the_largest_image_renders() {
    // 8192 x 8192, the most pixels accepted, once: the eye above a small DEM that fills a
    // good part of the view.
    let scene = Scene {
        size: [8192, 8192],
        eye: [0.0, -150.0, 220.0],
        target: [0.0; 3],
        light_resolution: 512,
        shadows: ShadowMethod::Hybrid,
        ..Scene::default()
    };
    let mut renderer = Renderer::new(small_dem());
    let frame = render(&mut renderer, &scene).expect("renders");
    assert_eq!(frame.image.pixels.len(), 8192 * 8192);
    assert!(
        frame.stats.terrain_pixels > 8192 * 8192 / 32,
        "{}",
        frame.stats.terrain_pixels
    );
    let (gbuffer, _) = renderer.last_mask().unwrap();
    assert!(gbuffer.texels.iter().flatten().all(|t| t.point.is_finite()));
    let too_big = Scene {
        size: [8193, 8192],
        ..scene
    };
    assert!(matches!(
        render(&mut renderer, &too_big),
        Err(RenderError::Settings(_))
    ));
}

/// A plane through z = 0 at the DEM's centre with gradient [gx, gy].
fn plane(width: usize, height: usize, cell: [f64; 2], [gx, gy]: [f32; 2]) -> DemSpec {
    DemSpec {
        width,
        height,
        cell,
        terrain: Terrain::Tilted {
            height: 0.0,
            gx,
            gy,
        },
    }
}

/// Found: a sun 0.01 degrees up squeezed the flat ground into one row of the square-sampled
/// light buffer, so the paper's flags left a third of the triangles "in shadow". Fixed by
/// fitting each side of the light buffer on its own.
#[test]
fn regression_a_grazing_sun_lights_every_triangle_of_flat_ground() {
    let case = PlaneCase {
        dem: plane(2, 4, [1.0, 1.0], [0.0, 0.0]),
        elevation: 0.01,
        azimuth: 0.0,
        eye: [0.0, 0.0, 1.307],
        size: [16, 22],
        f: 4.06,
        light_resolution: 106,
        offset: [1e7, -1e7, 0.0],
    };
    assert!(light_buffer_resolves_every_triangle(
        &case.dem.build(),
        &case.scene(&case.dem.build())
    ));
    assert!(check_plane_is_lit(&case).unwrap() > 0);
}

/// Found: with the eye 1.9 km above flat ground, G-buffer points kept as f32 offsets from
/// the eye sank 0.1 mm below their triangle, and an exact shadow ray at 0.01 degrees hit the
/// neighbouring triangle. Fixed by keeping the points in f64.
#[test]
fn regression_a_distant_eye_does_not_sink_points_below_their_plane() {
    let case = PlaneCase {
        dem: plane(9, 10, [94.127, 0.2424], [0.0, 0.0]),
        elevation: 0.01,
        azimuth: 0.0,
        eye: [1.3268, -0.6516, 2.5414],
        size: [22, 16],
        f: 5.19,
        light_resolution: 1,
        offset: [0.0; 3],
    };
    assert!(check_plane_is_lit(&case).unwrap() > 0);
}

/// Found: shadow mapping's bias allowed for the depth slope only down to a cosine of 0.05,
/// so a plane lit half a degree above its surface fell in its own shadow. Fixed by taking
/// the bias from the plane's depth step in the light's view (which the per-side fit keeps
/// bounded).
#[test]
fn regression_shadow_mapping_has_no_acne_at_half_a_degree() {
    let case = PlaneCase {
        dem: plane(6, 3, [1.0, 1.0], [0.390_108_2, -0.264_775_66]),
        elevation: 0.489,
        azimuth: 0.0,
        eye: [0.356, 0.332, 0.05],
        size: [16, 16],
        f: 1.0,
        light_resolution: 96,
        offset: [0.0; 3],
    };
    assert!(check_plane_is_lit(&case).unwrap() > 0);
}

/// Found by reading T with the suite in mind: the up vector blended toward north is
/// parallel to the line of sight 0.57 degrees from the nadir looking south; there the frame
/// now falls back to the plain T instead of normalising a null vector.
#[test]
fn regression_the_frame_where_the_blended_up_turns_over() {
    let mut h: f64 = 0.0099;
    while h < 0.00991 {
        for down in [true, false] {
            let z = (1.0 - h * h).sqrt();
            let d = if down {
                DVec3::new(0.0, -h, -z)
            } else {
                DVec3::new(0.0, h, z)
            };
            check_orthonormal(&Frame::looking_along(d).unwrap()).unwrap();
        }
        h += 1e-9;
    }
}

/// The eye below the terrain: triangles seen from below are culled, so it sees the sky
/// through the terrain's underside (rasterised and traced alike), with nothing lit.
#[test]
fn an_eye_below_the_terrain_sees_the_sky_through_it() {
    let flat = Arc::new(Dem::from_heights(8, 8, vec![20.0; 64], [10.0, 10.0]));
    for shadows in [ShadowMethod::Hybrid, ShadowMethod::Reference] {
        let scene = Scene {
            size: [32, 24],
            eye: [3.0, -20.0, -50.0],
            target: [0.0, 0.0, 10.0],
            shadows,
            ..Scene::default()
        };
        let mut renderer = Renderer::new(flat.clone());
        let frame = render(&mut renderer, &scene).unwrap();
        assert_eq!(frame.stats.terrain_pixels, 0, "{shadows:?}");
        check_buffers(&renderer, &scene).unwrap();
        // From above, the same terrain fills the view.
        let above = Scene {
            eye: [3.0, -20.0, 90.0],
            ..scene
        };
        assert!(render(&mut renderer, &above).unwrap().stats.terrain_pixels > 300);
    }
}
