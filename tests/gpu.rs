//! The GPU back end against the CPU's, pixel by pixel: the same scene drawn by both must show
//! the same triangles, flag the same ones lit, and give the same picture within the bounds
//! the back ends are held to (at most 0.5 % of terrain pixels decided differently, at most 2
//! grey levels RMSE). On a machine without a GPU the adapter is Mesa's lavapipe.
#![cfg(feature = "gpu")]

use std::sync::{Arc, OnceLock};

use demray::dem::Dem;
use demray::measure::evaluate::{decision_error, picture_error};
use demray::pipeline::shadow::ShadowMethod;
use demray::render::{Backend, Gpu, GpuHandle, Renderer};
use demray::scene::{Light, Scene};
use demray::stage::Stage;

/// One device for every test here: opening one takes a while.
fn gpu_backend() -> Backend {
    static GPU: OnceLock<Arc<Gpu>> = OnceLock::new();
    let gpu = GPU.get_or_init(|| Gpu::open().expect("a GPU adapter (lavapipe at least)"));
    Backend::Gpu(GpuHandle(gpu.clone()))
}

fn bundled_tile() -> Arc<Dem> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/N42E001.hgt");
    Arc::new(demray::dem::format::load(&path).expect("the bundled tile loads"))
}

/// How far `scene` drawn by the GPU is from the CPU's: the share of terrain pixels decided
/// differently, the picture's RMSE and the share of pixels that show terrain in one alone.
struct Gap {
    decided: f64,
    rmse: f64,
    coverage: f64,
}

/// A frame of `scene` drawn by `backend`, the G-buffer and the shadow mask it was shaded by.
struct Drawn {
    frame: demray::render::Frame,
    gbuffer: Arc<demray::pipeline::eye_pass::GBuffer>,
    mask: Arc<demray::pipeline::shadow::ShadowMask>,
}

fn drawn_by(dem: &Arc<Dem>, scene: &Scene, backend: Backend) -> Drawn {
    drawn_within(
        dem,
        scene,
        backend,
        demray::pipeline::mesh::DEFAULT_VERTEX_BUDGET,
    )
}

/// [`drawn_by`] with a mesh of at most `vertices`: beyond them, the default method's rays
/// from the eye meet the samples.
fn drawn_within(dem: &Arc<Dem>, scene: &Scene, backend: Backend, vertices: usize) -> Drawn {
    let mut renderer = Renderer::new(dem.clone());
    renderer.set_backend(backend);
    renderer.set_vertex_budget(vertices);
    let frame = renderer
        .render(scene, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    assert_eq!(renderer.gpu_refused(), None);
    let (gbuffer, mask) = renderer.last_mask().expect("a render leaves its mask");
    Drawn {
        frame,
        gbuffer,
        mask,
    }
}

/// The device of [`gpu_backend`].
fn device() -> Arc<Gpu> {
    match gpu_backend() {
        Backend::Gpu(GpuHandle(device)) => device,
        Backend::Cpu => unreachable!("the GPU back end"),
    }
}

/// The mesh's passes drawn by the GPU against the CPU's.
fn gap(dem: &Arc<Dem>, scene: &Scene) -> Gap {
    let cpu = drawn_by(dem, scene, Backend::Cpu);
    let gpu = drawn_by(dem, scene, gpu_backend());
    let stats = &gpu.frame.stats;
    assert!(stats.backend.starts_with("GPU"), "{}", stats.backend);
    // The mesh held in the adapter's memory, three f32 a vertex (about half as many as
    // triangles); none by the CPU.
    let vertices = stats.triangles as u64 / 2;
    assert!(stats.memory.gpu >= 12 * vertices, "{}", stats.memory.gpu);
    assert_eq!(cpu.frame.stats.memory.gpu, 0);
    // The adapter's own time in the passes it drew, no longer than the stage took on the
    // host's clock; none on the CPU.
    if device().times_passes() {
        assert_own_time_within(stats, Stage::EyePass);
    }
    assert!(cpu.frame.stats.gpu_ms.is_empty());
    gap_between(&gpu, &cpu)
}

/// The adapter's own milliseconds in `stage` are above 0 and no more than the stage took
/// on the host's clock.
fn assert_own_time_within(stats: &demray::render::Stats, stage: Stage) {
    let own = stats.gpu_ms.iter().find(|(s, _)| *s == stage);
    let wall = stats.stages.iter().find(|s| s.stage == stage);
    let (Some((_, own)), Some(wall)) = (own, wall) else {
        panic!("{}'s GPU time: {:?}", stage.name(), stats.gpu_ms)
    };
    assert!(*own > 0.0 && *own <= wall.ms, "{own} of {} ms", wall.ms);
}

fn gap_between(gpu: &Drawn, cpu: &Drawn) -> Gap {
    let texels = |g: &demray::pipeline::eye_pass::GBuffer, i: usize| g.texels[i].is_some();
    let alone = (0..cpu.gbuffer.texels.len())
        .filter(|&i| texels(&cpu.gbuffer, i) != texels(&gpu.gbuffer, i))
        .count();
    let error = picture_error(&gpu.frame.image, &cpu.frame.image, |i| {
        texels(&cpu.gbuffer, i) || texels(&gpu.gbuffer, i)
    });
    Gap {
        decided: decision_error((&gpu.gbuffer, &gpu.mask), (&cpu.gbuffer, &cpu.mask)),
        rmse: error.rmse,
        coverage: alone as f64 / cpu.gbuffer.terrain_pixels.max(1) as f64,
    }
}

/// How far the points the GPU's rays from the eye met are from the CPU's: the share of the
/// CPU's terrain pixels that show another triangle or none, and the largest distance between
/// the points of a pixel that shows the same triangle, as a share of its distance from the
/// eye.
fn points_apart(gpu: &Drawn, cpu: &Drawn) -> (f64, f64) {
    let (mut other, mut farthest) = (0, 0.0f64);
    for (g, c) in gpu.gbuffer.texels.iter().zip(&cpu.gbuffer.texels) {
        match (g, c) {
            (Some(g), Some(c)) if g.triangle == c.triangle => {
                let depth = c.point.distance(cpu.gbuffer.eye);
                farthest = farthest.max(g.point.distance(c.point) / depth);
            }
            (None, None) => {}
            _ => other += 1,
        }
    }
    (
        other as f64 / cpu.gbuffer.terrain_pixels.max(1) as f64,
        farthest,
    )
}

/// The most grey levels RMSE between the exact method's frames of 640 x 360 drawn by the two
/// back ends: a few pixels against the sky, where a ray grazes the outline within f32's
/// rounding (each moves it by about 0.4), and nothing else.
const EXACT_RMSE: f64 = 1.0;

/// That the frame `name` was drawn on the GPU, which traced its rays from the eye and
/// toward the sun.
fn assert_traced_by_the_gpu(name: &str, gpu: &Drawn) {
    let stats = &gpu.frame.stats;
    assert!(stats.backend.starts_with("GPU"), "{}", stats.backend);
    let ran = |stage| stats.stages.iter().any(|s| s.stage == stage && s.ran);
    assert!(
        ran(Stage::GpuEyeRays),
        "{name}: the GPU traced no rays from the eye"
    );
    assert!(
        ran(Stage::GpuShadowRays),
        "{name}: the GPU traced no rays to the sun"
    );
}

/// That the GPU traced some rays toward the sun in `name`, as many as the CPU within
/// `share` of them.
fn assert_rays_within(name: &str, gpu: &Drawn, cpu: &Drawn, share: f64) {
    let rays = |d: &Drawn| d.frame.stats.shadow_rays as f64;
    assert!(rays(gpu) > 0.0, "{name}: no rays to the sun");
    assert!(
        (rays(gpu) - rays(cpu)).abs() <= share * rays(cpu),
        "{name}: {} rays against {}",
        rays(gpu),
        rays(cpu)
    );
}

/// The exact method's frame drawn by the GPU against the CPU's, named `name`: both its rays
/// from the eye and its rays toward the sun traced by the GPU, and the same points met.
fn exact_gap(name: &str, gpu: &Drawn, cpu: &Drawn) -> Gap {
    assert_traced_by_the_gpu(name, gpu);
    let (other, farthest) = points_apart(gpu, cpu);
    let gap = gap_between(gpu, cpu);
    let lit_share = |d: &Drawn| d.mask.lit_pixels as f64 / d.gbuffer.terrain_pixels as f64;
    eprintln!(
        "exact rays, {name}: another triangle {:.4} %, same triangle's points {farthest:.1e} \
         of their depth apart; decided {:.4} %, RMSE {:.3}, lit {:.2} % against {:.2} %",
        other * 100.0,
        gap.decided * 100.0,
        gap.rmse,
        lit_share(gpu) * 100.0,
        lit_share(cpu) * 100.0
    );
    // The GPU finds the triangle in f32 and the CPU the point on it in f64: only a ray
    // within f32's rounding of a triangle's edge may meet its neighbour.
    assert!(other <= 1e-4, "{name}: {other} met another triangle");
    assert!(
        farthest <= 1e-6,
        "{name}: points {farthest} of their depth apart"
    );
    // So nearly the same pixels traced toward the sun, with the same rays each.
    assert_rays_within(name, gpu, cpu, 1e-4);
    gap
}

fn pyrenees(method: ShadowMethod) -> (Arc<Dem>, Scene) {
    let dem = bundled_tile();
    let mut scene = Scene::for_dem(&dem);
    scene.size = [640, 360];
    scene.shadows = method;
    (dem, scene)
}

/// With the CPU's level of detail off, both back ends draw every triangle of the mesh: what
/// is left between them is where a pixel centre falls on an edge, decided at the GPU's
/// sub-pixel precision.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_paper_on_the_gpu_sees_and_flags_what_the_cpu_does() {
    let (dem, mut scene) = pyrenees(ShadowMethod::Indirect);
    scene.lod_error_px = 0.0;
    let gap = gap(&dem, &scene);
    eprintln!(
        "indirect, every triangle: decided {:.4} %, RMSE {:.3}, coverage {:.4} %",
        gap.decided * 100.0,
        gap.rmse,
        gap.coverage * 100.0
    );
    assert!(gap.decided <= 0.0005, "{} decided differently", gap.decided);
    assert!(gap.rmse <= 0.5, "RMSE {}", gap.rmse);
    assert!(gap.coverage <= 0.0001, "coverage {}", gap.coverage);
}

/// The default scene, whose CPU eye pass draws far blocks coarser: within the bounds.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_paper_on_the_gpu_is_within_bounds_of_the_cpus_level_of_detail() {
    let (dem, scene) = pyrenees(ShadowMethod::Indirect);
    let gap = gap(&dem, &scene);
    eprintln!(
        "indirect: decided {:.4} %, RMSE {:.3}, coverage {:.4} %",
        gap.decided * 100.0,
        gap.rmse,
        gap.coverage * 100.0
    );
    assert!(gap.decided <= 0.005, "{} decided differently", gap.decided);
    assert!(gap.rmse <= 2.0, "RMSE {}", gap.rmse);
    assert!(gap.coverage <= 0.005, "coverage {}", gap.coverage);
}

#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn every_method_drawn_on_the_gpu_stays_within_bounds() {
    for method in [
        ShadowMethod::Horizon,
        ShadowMethod::Hybrid,
        ShadowMethod::ShadowMap,
    ] {
        let (dem, scene) = pyrenees(method);
        let gap = gap(&dem, &scene);
        eprintln!(
            "{}: decided {:.4} %, RMSE {:.3}, coverage {:.4} %",
            method.name(),
            gap.decided * 100.0,
            gap.rmse,
            gap.coverage * 100.0
        );
        assert!(gap.decided <= 0.005, "{}: {}", method.name(), gap.decided);
        assert!(gap.rmse <= 2.0, "{}: RMSE {}", method.name(), gap.rmse);
    }
}

#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn a_point_lights_pass_on_the_gpu_flags_what_the_cpus_does() {
    let (dem, mut scene) = pyrenees(ShadowMethod::Indirect);
    let target = scene.target;
    scene.light = Light::Point {
        position: [target[0] + 2000.0, target[1] + 1000.0, target[2] + 600.0],
    };
    let gap = gap(&dem, &scene);
    eprintln!(
        "point light: decided {:.4} %, RMSE {:.3}",
        gap.decided * 100.0,
        gap.rmse
    );
    assert!(gap.decided <= 0.005, "{}", gap.decided);
    assert!(gap.rmse <= 2.0, "RMSE {}", gap.rmse);
}

/// The exact method's shadow rays walked through the maximum mipmap by the GPU's compute
/// shader, in f32 from each ray's origin, against the CPU's walk in f64: on the bundled tile
/// under the sun's disc and under a point sun, and on a rough DEM of 2400^2 samples with
/// metre-high detail on every one, where rays graze the most.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_exact_methods_rays_traced_by_the_gpu_decide_as_the_cpus_do() {
    let tile = bundled_tile();
    let rough = Arc::new(
        demray::measure::synthetic::with_fine_detail(&tile, 2400, 1.5).expect("the rough DEM"),
    );
    for (name, dem, sun_radius) in [
        ("the tile, the sun's disc", &tile, None),
        ("the tile, a point sun", &tile, Some(0.0)),
        ("rough 2400^2", &rough, None),
    ] {
        let mut scene = Scene::for_dem(dem);
        scene.size = [640, 360];
        scene.shadows = ShadowMethod::Exact;
        if let Some(radius) = sun_radius {
            scene.sun_radius = radius;
        }
        let cpu = drawn_by(dem, &scene, Backend::Cpu);
        let gpu = drawn_by(dem, &scene, gpu_backend());
        let gap = exact_gap(name, &gpu, &cpu);
        let stats = &gpu.frame.stats;
        // The heights and the pyramid in the adapter's memory, 4 bytes a sample and more.
        assert!(
            stats.memory.gpu >= 4 * (dem.width * dem.height) as u64,
            "{name}"
        );
        if device().times_compute() {
            assert_own_time_within(stats, Stage::GpuEyeRays);
            assert_own_time_within(stats, Stage::GpuShadowRays);
        }
        // The same walk and the same crossings: far inside the back ends' bounds (0.5 %,
        // 2 grey levels). Leaving out the cells' diagonals alone moves 0.003 %. A pixel
        // that shows terrain in one picture alone moves the RMSE by about 0.4 at this size.
        assert!(
            gap.decided <= 1e-5,
            "{name}: {} decided differently",
            gap.decided
        );
        assert!(gap.rmse <= EXACT_RMSE, "{name}: RMSE {}", gap.rmse);
    }
}

/// The default method on a DEM beyond the mesh's vertex budget: its rays from the eye meet
/// the samples, on coarser cells where a pixel covers them, and the GPU walks them as the
/// CPU does. Where the two roundings decide a block's cells differently (coarse enough, or
/// not, for the pixel; a skirt met or not) a point moves by up to the half pixel allowed.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_default_methods_rays_over_the_samples_meet_on_the_gpu_what_they_meet_on_the_cpu() {
    let rough = Arc::new(
        demray::measure::synthetic::with_fine_detail(&bundled_tile(), 2400, 1.5)
            .expect("the rough DEM"),
    );
    for (name, sun_radius) in [("the sun's disc", None), ("a point sun", Some(0.0))] {
        let mut scene = Scene::for_dem(&rough);
        scene.size = [640, 360];
        if let Some(radius) = sun_radius {
            scene.sun_radius = radius;
        }
        over_the_samples(name, &rough, &scene);
    }
}

/// The default method's frame of `scene` over the samples of `dem`, named `name`, drawn by
/// the GPU against the CPU's.
fn over_the_samples(name: &str, rough: &Arc<Dem>, scene: &Scene) {
    let vertices = 600 * 600;
    let cpu = drawn_within(rough, scene, Backend::Cpu, vertices);
    let gpu = drawn_within(rough, scene, gpu_backend(), vertices);
    assert!(
        gpu.frame.stats.rays_meet_samples,
        "{name}: the rays met the mesh"
    );
    // The rays where the sweep is unsure too: across the disc by the same bisection, or one.
    assert_traced_by_the_gpu(name, &gpu);
    let rays = |d: &Drawn| d.frame.stats.shadow_rays as f64;
    let (other, farthest) = points_apart(&gpu, &cpu);
    let gap = gap_between(&gpu, &cpu);
    eprintln!(
        "default over the samples, {name}: another triangle {:.4} %, same triangle's points \
         {farthest:.1e} of their depth apart; decided {:.4} %, RMSE {:.3}; {} rays to the \
         sun against {}",
        other * 100.0,
        gap.decided * 100.0,
        gap.rmse,
        rays(&gpu),
        rays(&cpu),
    );
    // The shares of the sun each pixel sees, where both show terrain.
    let both = (0..cpu.mask.sunlit.len())
        .filter(|&i| cpu.gbuffer.texels[i].is_some() && gpu.gbuffer.texels[i].is_some());
    let (mut seen, mut apart) = (0, 0);
    for i in both {
        seen += 1;
        apart += usize::from((gpu.mask.sunlit[i] - cpu.mask.sunlit[i]).abs() > 1.0 / 16.0);
    }
    let apart = apart as f64 / seen.max(1) as f64;
    eprintln!(
        "{name}: shares of the sun more than 1/16 apart: {:.4} %",
        apart * 100.0
    );
    assert!(apart <= 5e-4, "{name}: {apart} of the shares apart");
    assert_rays_within(name, &gpu, &cpu, 0.01);
    assert!(other <= 0.002, "{name}: {other} met another triangle");
    assert!(
        gap.decided <= 0.005,
        "{name}: {} decided differently",
        gap.decided
    );
    assert!(gap.rmse <= 2.0, "{name}: RMSE {}", gap.rmse);
}

/// The same rays with the heights and the pyramid's finer levels cut into the layers of a
/// texture array, as on a DEM beyond one storage binding: a device whose bindings are held
/// to 1 MiB, on a rough DEM of 2400^2 samples (its heights 2 x 2 tiles of 2048^2).
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_exact_methods_rays_read_heights_cut_into_tiles_as_whole_ones() {
    let rough = Arc::new(
        demray::measure::synthetic::with_fine_detail(&bundled_tile(), 2400, 1.5)
            .expect("the rough DEM"),
    );
    let small = Gpu::open_within(Some(1 << 20)).expect("a GPU adapter (lavapipe at least)");
    let mut scene = Scene::for_dem(&rough);
    scene.size = [640, 360];
    scene.shadows = ShadowMethod::Exact;
    let cpu = drawn_by(&rough, &scene, Backend::Cpu);
    let gpu = drawn_by(&rough, &scene, Backend::Gpu(GpuHandle(small)));
    let gap = exact_gap("over tiles", &gpu, &cpu);
    let stats = &gpu.frame.stats;
    // The heights' four tiles, and at least one of the pyramid's: 16 MiB each.
    assert!(
        stats.memory.gpu >= 5 * (2048 * 2048 * 4),
        "{}",
        stats.memory.gpu
    );
    assert!(gap.decided <= 1e-5, "{} decided differently", gap.decided);
    assert!(gap.rmse <= EXACT_RMSE, "RMSE {}", gap.rmse);
}

/// `demray render --backend gpu` against `--backend cpu`: the stills of the same scene, as a
/// user makes them, within the bounds, and each says which back end drew it.
#[cfg(feature = "cli")]
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_command_lines_back_ends_make_the_same_still() {
    let dir = tempfile::Builder::new()
        .prefix("demray-gpu-")
        .tempdir()
        .unwrap();
    let still = |backend: &str| {
        let path = dir.path().join(format!("{backend}.png"));
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_demray"))
            .args([
                "render",
                "assets/N42E001.hgt",
                "--size",
                "640x360",
                "--stats",
            ])
            .args(["--backend", backend, "-o"])
            .arg(&path)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("demray runs");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stats: serde_json::Value = serde_json::from_slice(&out.stdout).expect("--stats");
        let image = image::open(&path).expect("a PNG").to_rgb8();
        (stats["backend"].as_str().unwrap_or("").to_owned(), image)
    };
    let (gpu_name, gpu) = still("gpu");
    let (cpu_name, cpu) = still("cpu");
    assert!(gpu_name.starts_with("GPU: "), "{gpu_name}");
    assert_eq!(cpu_name, "CPU");
    let squares: f64 = gpu
        .as_raw()
        .iter()
        .zip(cpu.as_raw())
        .map(|(a, b)| (*a as f64 - *b as f64).powi(2))
        .sum();
    let rmse = (squares / gpu.as_raw().len() as f64).sqrt();
    eprintln!("the two stills differ by {rmse:.3} RMSE");
    assert!(rmse <= 2.0, "RMSE {rmse}");
}

/// A mesh larger than the GPU's buffers is refused before anything is allocated on the
/// device: the CPU draws the frame, and the renderer and the frame say why.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn a_mesh_larger_than_the_gpus_buffers_is_drawn_by_the_cpu_which_says_why() {
    let (dem, scene) = pyrenees(ShadowMethod::Horizon);
    let small = Gpu::open_within(Some(1 << 20)).expect("a GPU adapter (lavapipe at least)");
    let mut renderer = Renderer::new(dem.clone());
    renderer.set_backend(Backend::Gpu(GpuHandle(small)));
    let frame = renderer
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .expect("the CPU draws what the GPU cannot");
    let why = renderer.gpu_refused().expect("the GPU's refusal is kept");
    assert!(why.contains("1048576"), "{why}");
    assert_eq!(frame.stats.backend, "CPU");
    assert_eq!(frame.stats.gpu_refused.as_deref(), Some(why));
    assert_eq!(*renderer.backend(), Backend::Cpu);
    // The same picture as the CPU's own.
    let mut cpu = Renderer::new(dem);
    let own = cpu
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    assert!(frame.image.pixels == own.image.pixels);
}

/// A normals' pyramid beyond the GPU's largest binding is read by the CPU while the GPU
/// draws the rest; where it fits, the GPU reads the footprints itself as it shades, and the
/// two pictures agree within a tenth of a grey level.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn a_normals_pyramid_beyond_the_gpus_binding_is_read_by_the_cpu() {
    let (dem, scene) = pyrenees(ShadowMethod::Horizon);
    let drawn_on = |gpu: Arc<Gpu>| {
        let mut renderer = Renderer::new(dem.clone());
        renderer.set_backend(Backend::Gpu(GpuHandle(gpu)));
        let frame = renderer
            .render(&scene, &demray::Cancel::never(), &mut |_| {})
            .expect("renders");
        assert!(
            frame.stats.backend.starts_with("GPU: "),
            "{}",
            frame.stats.backend
        );
        let ran = frame.stats.ran();
        let read_here = ran.contains(&"gpu_normal_table");
        assert_ne!(read_here, ran.contains(&"footprint_normals"), "{ran:?}");
        (frame.image, read_here)
    };
    // Buffers of 40 MB: the mesh's 17 MB fit, the tile's pyramid (69 MB) does not.
    let (by_the_cpu, read_on_gpu) =
        drawn_on(Gpu::open_within(Some(40 << 20)).expect("a GPU adapter (lavapipe at least)"));
    assert!(!read_on_gpu, "the pyramid is beyond the binding");
    let (by_the_gpu, read_on_gpu) = drawn_on(device());
    assert!(read_on_gpu, "the pyramid fits the device");
    let error = picture_error(&by_the_gpu, &by_the_cpu, |_| true);
    eprintln!("the footprints read by the GPU against the CPU's: {error:?}");
    assert!(error.rmse < 0.1, "{error:?}");
}

/// The view at rest refined on the GPU back end: each jittered sample drawn by the GPU, and
/// their mean within the bounds of the CPU's still of as many samples a pixel.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn samples_at_rest_drawn_by_the_gpu_reach_the_cpus_still() {
    use demray::pipeline::pixel_samples::Accumulation;
    let (dem, frame_scene) = pyrenees(ShadowMethod::Horizon);
    let scene = Scene {
        samples: 2,
        ..frame_scene.clone()
    };
    let never = demray::Cancel::never();
    let mut gpu = Renderer::new(dem.clone());
    gpu.set_backend(gpu_backend());
    gpu.render(&frame_scene, &never, &mut |_| {})
        .expect("the change's frame");
    let mut refining = gpu.sharing_everything();
    let mut accumulation = Accumulation::new(scene.size);
    for k in 0..4 {
        let stats = refining
            .render_sample(&scene, k, &mut accumulation, &never, &mut |_| {})
            .expect("a sample");
        assert!(
            stats.backend.starts_with("GPU: "),
            "sample {k}: {}",
            stats.backend
        );
        assert!(
            stats
                .gpu_ms
                .iter()
                .any(|(stage, _)| *stage == Stage::EyePass),
            "sample {k}'s eye pass drawn by the GPU"
        );
    }
    let at_rest = accumulation.image(scene.exposure, scene.light_space);
    let mut cpu = Renderer::new(dem);
    cpu.set_backend(Backend::Cpu);
    let still = cpu.render(&scene, &never, &mut |_| {}).expect("the still");
    let error = picture_error(&at_rest, &still.image, |i| accumulation.saw_terrain(i));
    eprintln!(
        "2 x 2 at rest on the GPU against the CPU's still: RMSE {:.3}",
        error.rmse
    );
    assert!(error.rmse <= 2.0, "RMSE {}", error.rmse);
}

/// The lighting model shaded by the GPU against the CPU's, on the same inputs: the bundled
/// tile's G-buffer and shadow mask from the CPU, its footprints' normals and shares of the
/// sun, shaded under lights and materials that take every branch of `shade.wgsl` (display
/// and linear light, water, a point light, flat normals, faces turned away taking their
/// neighbours' light, sky light), colour for colour; and with the footprints' normals read
/// by the GPU from the pyramid as it shades.
#[test]
#[ignore = "needs a Vulkan driver (mesa-vulkan-drivers)"]
fn the_gpus_shading_gives_the_cpus_colours() {
    use demray::accel::mean_normals::MeanNormals;
    use demray::accel::sun_sweep::SunSweep;
    use demray::gpu::GpuNormalTable;
    use demray::look::atmosphere::Atmosphere;
    use demray::pipeline::footprint_shadows::{FootprintLight, sunlit_over_footprints};
    use demray::pipeline::light_pass::LightSource;
    use demray::pipeline::shade::{
        ColourSettings, Footprints, LightSpace, Lighting, Material, Normals, ShadeInputs, shade,
        surface_colours, through_air,
    };
    use demray::pipeline::shadow::SunDisc;
    use glam::DVec3;

    let dem = bundled_tile();
    let mut scene = Scene::for_dem(&dem);
    scene.size = [640, 360];
    scene.sun_radius = 0.0;
    let mut renderer = Renderer::new(dem.clone());
    renderer.set_backend(Backend::Cpu);
    renderer
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    let (gbuffer, mask) = renderer.last_mask().expect("a render leaves its mask");
    let mesh = renderer.mesh().expect("a render leaves its mesh");
    let sun = scene.local_light();
    let LightSource::Sun { direction } = sun else {
        panic!("the default light is a sun")
    };
    let rays = |i: usize| {
        let w = gbuffer.width as usize;
        let ray = gbuffer.view.ray((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        ray.dir
    };
    let ramp = demray::look::ramp::Ramp::parse(
        "500 40 110 60\n1500 200 170 120\n2900 250 250 250\n",
        std::path::Path::new("ramp.txt"),
    )
    .expect("a ramp");
    let table = MeanNormals::build(&dem, renderer.surface(), 1.0, u64::MAX);
    let normals = table.under_pixels(&gbuffer, 1.0, None);
    // Over blocks of 16 x 16 cells: a pyramid small enough for the device of a few rows.
    let small_table = MeanNormals::build(&dem, renderer.surface(), 1.0, 400_000);
    let light = FootprintLight {
        scale: 1.0,
        disc: SunDisc::degrees(0.0),
        converging: false,
    };
    let shares = sunlit_over_footprints(
        &gbuffer,
        &mask,
        &mesh,
        &SunSweep::of_mesh(&mesh, direction),
        light,
    );
    let sky_light = |p: DVec3| (0.6 + 0.4 * (p.x / 700.0).sin() * (p.y / 900.0).cos()) as f32;
    let median = {
        let mut heights: Vec<f32> = gbuffer.texels.iter().flatten().map(|t| t.height).collect();
        heights.sort_by(f32::total_cmp);
        heights[heights.len() / 2]
    };
    let lighting = |space, normals, light, water_level| Lighting {
        light,
        colour: [1.0, 0.97, 0.92],
        intensity: 1.0,
        material: Material {
            specular: [0.3, 0.3, 0.3],
            ..Material::default()
        },
        normals,
        space,
        exposure: 0.0,
        water_level,
        atmosphere: None,
    };
    let above = LightSource::Point {
        position: DVec3::new(2000.0, -3000.0, 6000.0),
    };
    // Haze of 20 km seen from the view's eye, as a scene of that haze has it.
    let hazy = |lighting: Lighting| Lighting {
        atmosphere: Some(Atmosphere::new(
            20.0,
            direction,
            glam::Vec3::from(lighting.colour),
            gbuffer.eye,
            median as f64,
            lighting.space,
        )),
        ..lighting
    };
    let footprints = |shared: bool| Footprints {
        normals: Some(&normals),
        sunlit: shared.then_some(shares.as_slice()),
    };
    let cases = [
        (
            "display light, footprints' normals and shares",
            lighting(LightSpace::Display, Normals::Smooth, sun, None),
            Some(footprints(true)),
            false,
        ),
        (
            "linear light, water, faces turned away, sky light",
            lighting(LightSpace::Linear, Normals::Smooth, sun, Some(median)),
            Some(footprints(false)),
            true,
        ),
        (
            "a point light, flat normals",
            lighting(LightSpace::Display, Normals::Flat, above, None),
            None,
            false,
        ),
        (
            "a point light, the texels' own normals, water",
            lighting(LightSpace::Linear, Normals::Smooth, above, Some(median)),
            None,
            true,
        ),
        (
            "haze in display light, footprints' normals and shares",
            hazy(lighting(LightSpace::Display, Normals::Smooth, sun, None)),
            Some(footprints(true)),
            false,
        ),
        (
            "haze in linear light, water, sky light",
            hazy(lighting(
                LightSpace::Linear,
                Normals::Smooth,
                sun,
                Some(median),
            )),
            Some(footprints(false)),
            true,
        ),
    ];
    let gpu = device();
    // A device whose buffers hold ten rows of pixels shades eight a dispatch, with the rows
    // either side that a face turned away reads its neighbours' light from.
    let few_rows = Gpu::open_within(Some(96 * 640 * 10)).expect("a device with small buffers");
    let on_gpu = GpuNormalTable::upload(&gpu, &table).expect("the pyramid fits the device");
    let small_on = |gpu: &Gpu| GpuNormalTable::upload(gpu, &small_table).expect("it fits");
    let (small_on_gpu, small_on_few_rows) = (small_on(&gpu), small_on(&few_rows));
    let apart_by = |a: &[glam::Vec3], b: &[glam::Vec3]| -> Vec<f32> {
        a.iter()
            .zip(b)
            .map(|(g, c)| (*g - *c).abs().max_element())
            .collect()
    };
    for (name, lighting, footprints, with_sky_light) in cases {
        let settings = ColourSettings {
            tints: Some(ramp.tints((500.0, 2900.0))),
            space: lighting.space,
            show_voids: false,
            wall: [0.5, 0.4, 0.3],
        };
        let colours = surface_colours(&gbuffer, None, &settings, &rays, None);
        let sky_light =
            with_sky_light.then_some(&sky_light as &demray::pipeline::shade::AmbientShare);
        let inputs = ShadeInputs {
            gbuffer: &gbuffer,
            mask: &mask,
            lighting: &lighting,
            colours: &colours,
            footprints,
            rays: &rays,
            ambient_share: sky_light,
        };
        let mut cpu = shade(&inputs);
        if let Some(air) = &lighting.atmosphere {
            through_air(&mut cpu, &gbuffer, air);
        }
        let (shaded, _) = gpu.shade(&inputs, None).expect("the GPU shades");
        assert_eq!(shaded.pixels.len(), cpu.pixels.len());
        let apart = apart_by(&shaded.pixels, &cpu.pixels);
        assert!(
            shaded.pixels.iter().all(|c| c.is_finite()),
            "{name}: a colour not finite"
        );
        let largest = apart.iter().copied().fold(0.0, f32::max);
        // A fortieth of a grey level; a pixel at a branch's threshold may take the other.
        let off = apart.iter().filter(|d| **d > 1e-4).count();
        let water = gbuffer
            .texels
            .iter()
            .flatten()
            .filter(|t| lighting.water_level.is_some_and(|l| t.height < l))
            .count();
        eprintln!(
            "{name}: {off} of {} pixels more than 1e-4 apart, the most {largest:.2e}; {water} under water",
            apart.len()
        );
        assert!(
            off * 10_000 <= apart.len(),
            "{name}: {off} pixels apart, the most {largest}"
        );
        // The water cases shade water.
        assert_eq!(water > 0, lighting.water_level.is_some(), "{name}");
        let (in_rows, _) =
            (few_rows.shade(&inputs, None)).expect("the GPU shades a few rows at a time");
        assert!(in_rows.pixels == shaded.pixels, "{name}: shaded in rows");
        // The footprints' normals read by the GPU from the pyramid as it shades, in f32:
        // the CPU's colours, but where a footprint's f32 sides round to another probe or
        // level; and the same pixels in rows.
        let Some(given) = footprints else { continue };
        let read_here = ShadeInputs {
            footprints: Some(Footprints {
                normals: None,
                ..given
            }),
            ..inputs
        };
        let (read, _) = gpu
            .shade(&read_here, Some((&on_gpu, 1.0)))
            .expect("the GPU reads");
        let apart = apart_by(&read.pixels, &cpu.pixels);
        let largest = apart.iter().copied().fold(0.0, f32::max);
        let off = apart.iter().filter(|d| **d > 1e-3).count();
        let rms = (apart.iter().map(|d| d * d).sum::<f32>() / apart.len() as f32).sqrt();
        eprintln!(
            "{name}, the footprints read by the GPU: {off} pixels more than 1e-3 apart, the \
             most {largest:.2e}, RMS {rms:.2e}"
        );
        assert!(
            read.pixels.iter().all(|c| c.is_finite()),
            "{name}: not finite"
        );
        assert!(
            off * 10_000 <= apart.len() && rms < 5e-4,
            "{name}, the footprints read by the GPU: {off} pixels apart, RMS {rms}"
        );
        let small = |gpu: &Gpu, table| gpu.shade(&read_here, Some((table, 1.0))).map(|r| r.0);
        let whole = small(&gpu, &small_on_gpu).expect("the GPU reads a small pyramid");
        let in_rows = small(&few_rows, &small_on_few_rows).expect("and a few rows at a time");
        assert!(in_rows.pixels == whole.pixels, "{name}: read in rows");
    }
}
