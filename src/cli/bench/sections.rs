//! The sections after the bench's table: what each skipped stage saves, a frame after one
//! change, the light pass focused on the seen points, soft shadows, and samples a pixel.

use std::time::Instant;

use demray::measure::converged::Converged;
use demray::measure::evaluate::{decision_error, intensity_error, picture_error};
use demray::pipeline::camera::View;
use demray::pipeline::eye_pass::Visibility;
use demray::pipeline::pixel_samples::{Accumulation, worth_showing};
use demray::pipeline::raster::Detail;
use demray::pipeline::shadow::ShadowMethod;
use demray::render::{Backend, Renderer};
use demray::scene::{DEFAULT_LOD_ERROR_PX, Light, Scene};
use demray::stage::Stage;
use glam::DVec3;

use super::report::{
    BackendRow, FocusCase, FocusSaving, Moves, RestRow, SampleRow, Savings, SoftShadows,
};
use super::{median, time_frames, time_frames_in_turn};

/// What each skipped stage saves, on the default method.
pub(super) fn savings(
    r: &mut Renderer,
    base: &Scene,
    repeat: usize,
) -> Result<Savings, demray::RenderError> {
    let (full_frame_ms, frame) = time_frames(r, base, repeat)?;
    let reference = Scene {
        shadows: ShadowMethod::Reference,
        ..base.clone()
    };
    let [(alternating_default_ms, _), (alternating_reference_ms, _)] =
        time_frames_in_turn(r, [base, &reference], repeat)?;
    let shading = |r: &mut Renderer, specular: f32| -> Result<f64, demray::RenderError> {
        let mut scene = base.clone();
        scene.material.specular = [specular; 3];
        r.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
        let mut times = Vec::new();
        for k in 0..repeat.max(1) {
            scene.material.diffuse[1] = 0.8 + 0.01 * k as f32;
            let f = r.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
            times.push(
                f.stats
                    .stages
                    .iter()
                    .filter(|s| {
                        use demray::Stage::{Haze, Resolve, Shading};
                        matches!(s.stage, Shading | Haze | Resolve)
                    })
                    .map(|s| s.ms)
                    .sum(),
            );
        }
        Ok(median(times))
    };
    let shading_with_specular_ms = shading(r, 0.2)?;
    let shading_without_specular_ms = shading(r, 0.0)?;
    let high_sun = Scene {
        light: Light::Sun {
            azimuth: 315.0,
            altitude: 89.0,
        },
        ..base.clone()
    };
    let (high_sun_frame_ms, high) = time_frames(r, &high_sun, repeat)?;
    let mesh = r.mesh().expect("a render leaves its mesh");
    let [w, h] = base.size;
    let view = View::perspective(base.local_eye(), base.local_target(), base.f, 0.01, w, h)?;
    let eye_pass = |detail| -> Result<f64, demray::RenderError> {
        let mut times = Vec::new();
        for _ in 0..repeat.max(1) {
            let start = Instant::now();
            Visibility::rasterise(&mesh, &view, detail, None, &demray::Cancel::never())?;
            times.push(start.elapsed().as_secs_f64() * 1e3);
        }
        Ok(median(times))
    };
    Ok(Savings {
        alternating_default_ms,
        alternating_reference_ms,
        default_speed_up: alternating_reference_ms / alternating_default_ms,
        flat_cells: mesh.blocks().flat_cells(),
        eye_pass_lod_ms: eye_pass(Detail::Adaptive {
            max_error_px: DEFAULT_LOD_ERROR_PX,
        })?,
        eye_pass_flat_only_ms: eye_pass(Detail::Adaptive { max_error_px: 0.0 })?,
        eye_pass_every_triangle_ms: eye_pass(Detail::Triangles)?,
        full_frame_ms,
        shading_with_specular_ms,
        shading_without_specular_ms,
        high_sun_frame_ms,
        high_sun_shadows_skipped: high.stats.shadows_skipped,
        eye_pass_triangles_drawn: frame.stats.drawn,
        triangles: frame.stats.triangles,
    })
}

/// The default method's frame after a change of the material, the sun, or the eye alone,
/// each timed from a frame of the unchanged scene.
pub(super) fn moves(
    r: &mut Renderer,
    base: &Scene,
    repeat: usize,
) -> Result<Moves, demray::RenderError> {
    let mut timed = |change: &dyn Fn(&mut Scene, usize)| -> Result<f64, demray::RenderError> {
        let mut times = Vec::new();
        for k in 0..repeat.max(1) {
            let mut scene = base.clone();
            r.render(&scene, &demray::Cancel::never(), &mut |_| {})?;
            change(&mut scene, k);
            times.push(
                r.render(&scene, &demray::Cancel::never(), &mut |_| {})?
                    .stats
                    .total_ms,
            );
        }
        Ok(median(times))
    };
    let material_change_ms = timed(&|s, k| s.material.diffuse[0] *= 0.9 - 0.01 * k as f32)?;
    let light_change_ms = timed(&|s, k| {
        if let Light::Sun { azimuth, .. } = &mut s.light {
            *azimuth += 5.0 + k as f64;
        }
    })?;
    let eye_change_ms = timed(&|s, k| s.eye[0] += 50.0 + k as f64)?;
    Ok(Moves {
        material_change_ms,
        light_change_ms,
        eye_change_ms,
    })
}

/// What focusing the light pass on the seen points saves: on the default view, a close view
/// (the eye at a quarter of its distance) and a point light above the target, for the
/// hybrid and the paper's flags.
pub(super) fn light_focus(
    r: &mut Renderer,
    base: &Scene,
    repeat: usize,
) -> Result<Vec<FocusSaving>, demray::RenderError> {
    let target = DVec3::from(base.target);
    let close = Scene {
        eye: (target + (DVec3::from(base.eye) - target) * 0.25).to_array(),
        ..base.clone()
    };
    let (low, high) = r.dem().height_range();
    let above = (2.0 * (high - low) as f64).max(100.0);
    let point = Scene {
        light: Light::Point {
            position: (target + DVec3::Z * above).to_array(),
        },
        ..base.clone()
    };
    let mut out = Vec::new();
    for (name, scene) in [
        ("default view", base),
        ("close view", &close),
        ("point light", &point),
    ] {
        let reference = Scene {
            shadows: ShadowMethod::Reference,
            ..scene.clone()
        };
        time_frames(r, &reference, 0)?;
        let (ref_gbuffer, ref_mask) = r.last_mask().expect("a render leaves its mask");
        for method in [ShadowMethod::Hybrid, ShadowMethod::Indirect] {
            let scene = Scene {
                shadows: method,
                ..scene.clone()
            };
            let mut case = |focus: bool| -> Result<_, demray::RenderError> {
                r.set_light_focus(focus);
                let (frame_ms, frame) = time_frames(r, &scene, repeat)?;
                let (gbuffer, mask) = r.last_mask().expect("a render leaves its mask");
                let light_pass_ms = frame
                    .stats
                    .stages
                    .iter()
                    .find(|s| s.stage == demray::Stage::LightPass)
                    .map_or(0.0, |s| s.ms);
                let measured = FocusCase {
                    frame_ms,
                    light_pass_ms,
                    light_samples: frame.stats.light_samples,
                    decisions_differ: decision_error((&gbuffer, &mask), (&ref_gbuffer, &ref_mask)),
                };
                Ok((measured, gbuffer, mask))
            };
            let (whole, whole_gbuffer, whole_mask) = case(false)?;
            let (focused, gbuffer, mask) = case(true)?;
            eprintln!(
                "  light pass on the {name}, {}: whole {:.1} ms ({} samples), focused {:.1} ms ({})",
                method.name(),
                whole.light_pass_ms,
                whole.light_samples,
                focused.light_pass_ms,
                focused.light_samples
            );
            out.push(FocusSaving {
                scene: name,
                method: method.name(),
                decisions_differ_between: decision_error(
                    (&gbuffer, &mask),
                    (&whole_gbuffer, &whole_mask),
                ),
                whole,
                focused,
            });
        }
    }
    Ok(out)
}

/// Times the default method and the reference with a sun of angular radius `radius` (degrees)
/// and compares the share of the sun each sees.
pub(super) fn soft_shadows(
    r: &mut Renderer,
    base: &Scene,
    radius: f64,
    repeat: usize,
) -> Result<SoftShadows, demray::RenderError> {
    let soft = Scene {
        sun_radius: radius,
        ..base.clone()
    };
    // In turn: the disc's cost is the ratio of the two, which the machine's drift between
    // two blocks of frames would move by as much.
    let [(point_sun_ms, _), (default_ms, default_frame)] =
        time_frames_in_turn(r, [base, &soft], repeat)?;
    let (gbuffer, mask) = r.last_mask().expect("a render leaves its mask");
    let reference = Scene {
        shadows: ShadowMethod::Reference,
        ..soft.clone()
    };
    let (reference_ms, reference_frame) = time_frames(r, &reference, repeat)?;
    let (ref_gbuffer, ref_mask) = r.last_mask().expect("a render leaves its mask");
    let (mut sum, mut max, mut both) = (0.0f64, 0.0f64, 0usize);
    for (i, (a, b)) in gbuffer.texels.iter().zip(&ref_gbuffer.texels).enumerate() {
        if a.is_some() && b.is_some() {
            let d = (mask.sunlit[i] - ref_mask.sunlit[i]).abs() as f64;
            sum += d;
            max = max.max(d);
            both += 1;
        }
    }
    Ok(SoftShadows {
        sun_radius_deg: radius,
        default_ms,
        reference_ms,
        rays_per_pixel: reference_frame.stats.rays_per_pixel,
        default_rays: default_frame.stats.shadow_rays,
        share_mean_error: sum / both.max(1) as f64,
        share_max_error: max,
        intensity: intensity_error(&default_frame.image, &reference_frame.image),
        decisions_differ: decision_error((&gbuffer, &mask), (&ref_gbuffer, &ref_mask)),
        point_sun_ms,
    })
}

/// The default method at 1 x 1, 2 x 2 and 4 x 4 samples a pixel, each against `truth`.
pub(super) fn samples(
    r: &mut Renderer,
    base: &Scene,
    repeat: usize,
    truth: &Converged,
) -> Result<Vec<SampleRow>, demray::RenderError> {
    let mut rows: Vec<SampleRow> = Vec::new();
    for per_side in [1, 2, 4] {
        let scene = Scene {
            samples: per_side,
            ..base.clone()
        };
        let (ms, frame) = time_frames(r, &scene, repeat)?;
        let one_sample_ms = rows.first().map_or(ms, |first| first.ms);
        let row = SampleRow {
            method: base.shadows.name(),
            per_side,
            ms,
            frames: ms / one_sample_ms,
            picture: truth.error_of(&frame.image),
        };
        eprintln!(
            "  {} at {n} x {n} samples: {:.1} ms, {:.2} frames, {:.2} grey levels RMSE from the truth",
            row.method,
            row.ms,
            row.frames,
            row.picture.rmse,
            n = per_side
        );
        rows.push(row);
    }
    Ok(rows)
}

/// The view at rest as the viewer refines it: the one-sample frame of a change, then its
/// jittered samples one at a time on a renderer sharing what that frame made (the viewer's
/// Samples at rest, 4 x 4 by default), each picture the viewer would show
/// ([`Accumulation::image_at_rest`]) measured against the truth with the milliseconds since
/// the change. The clock runs only over the viewer's own work: the renders, and the mean of
/// the pictures it shows; the errors measured here, and the means of the samples it does not
/// show, are left out of it.
pub(super) fn at_rest(
    r: &mut Renderer,
    base: &Scene,
    per_side: u32,
    truth: &Converged,
) -> Result<Vec<RestRow>, demray::RenderError> {
    let never = demray::Cancel::never();
    r.forget_frame();
    let start = Instant::now();
    let frame = r.render(base, &never, &mut |_| {})?;
    let mut viewer_ms = start.elapsed().as_secs_f64() * 1e3;
    let mut rows = vec![RestRow {
        samples: 0,
        ms: viewer_ms,
        shown: true,
        picture: truth.error_of(&frame.image),
    }];
    let mut refining = r.sharing_everything();
    let scene = Scene {
        samples: per_side,
        ..base.clone()
    };
    let of = per_side * per_side;
    let mut accumulation = Accumulation::new(scene.size);
    for k in 0..of {
        let start = Instant::now();
        refining.render_sample(&scene, k, &mut accumulation, &never, &mut |_| {})?;
        let rendered = start.elapsed();
        let image =
            accumulation.image_at_rest(&frame.samples, of, scene.exposure, scene.light_space);
        let shown = worth_showing(k + 1, of);
        viewer_ms += if shown { start.elapsed() } else { rendered }.as_secs_f64() * 1e3;
        rows.push(RestRow {
            samples: k + 1,
            ms: viewer_ms,
            shown,
            picture: truth.error_of(&image),
        });
    }
    Ok(rows)
}

/// With the GPU back end: each method that draws a z-buffer on the GPU and on the CPU, their
/// frames timed in turn (so that both meet the same load), and the GPU's picture and
/// decisions against the CPU's, the reference it mirrors.
pub(super) fn backends(
    r: &mut Renderer,
    base: &Scene,
    methods: &[ShadowMethod],
    repeat: usize,
) -> Result<Vec<BackendRow>, demray::RenderError> {
    if *r.backend() == Backend::Cpu {
        return Ok(Vec::new());
    }
    let mut cpu = r.sharing_load();
    cpu.set_backend(Backend::Cpu);
    let mut rows = Vec::new();
    for &method in methods {
        // The reference traces its rays over the mesh on the CPU whatever draws; the exact
        // method's rays are the GPU's.
        if method == ShadowMethod::Reference {
            continue;
        }
        let scene = Scene {
            shadows: method,
            ..base.clone()
        };
        let (mut gpu_times, mut cpu_times) = (Vec::new(), Vec::new());
        let (mut gpu_frame, mut cpu_frame) = (None, None);
        for _ in 0..repeat.max(1) {
            let (ms, frame) = time_frames(r, &scene, 0)?;
            gpu_times.push(ms);
            gpu_frame = Some(frame);
            let (ms, frame) = time_frames(&mut cpu, &scene, 0)?;
            cpu_times.push(ms);
            cpu_frame = Some(frame);
        }
        let (Some(gpu_frame), Some(cpu_frame)) = (gpu_frame, cpu_frame) else {
            unreachable!("at least one frame of each");
        };
        let (gpu_gbuffer, gpu_mask) = r.last_mask().expect("a render leaves its mask");
        let (cpu_gbuffer, cpu_mask) = cpu.last_mask().expect("a render leaves its mask");
        let terrain = |i: usize| gpu_gbuffer.texels[i].is_some() || cpu_gbuffer.texels[i].is_some();
        rows.push(BackendRow {
            method: method.name(),
            gpu_ms: median(gpu_times),
            cpu_ms: median(cpu_times),
            gpu_eye_ms: eye_ms(&gpu_frame),
            cpu_eye_ms: eye_ms(&cpu_frame),
            gpu_light_pass_ms: stage_ms(&gpu_frame, Stage::LightPass),
            cpu_light_pass_ms: stage_ms(&cpu_frame, Stage::LightPass),
            gpu_shadows_ms: stage_ms(&gpu_frame, Stage::GpuShadowRays)
                + stage_ms(&gpu_frame, Stage::Shadows),
            cpu_shadows_ms: stage_ms(&cpu_frame, Stage::Shadows),
            decisions_differ: decision_error((&gpu_gbuffer, &gpu_mask), (&cpu_gbuffer, &cpu_mask)),
            picture: picture_error(&gpu_frame.image, &cpu_frame.image, terrain),
            gpu_own_ms: gpu_frame.stats.gpu_ms.clone(),
        });
    }
    Ok(rows)
}
/// What finding the points seen took in `frame`: the eye pass over the mesh, or the rays
/// from the eye against the samples with the G-buffer they make.
fn eye_ms(frame: &demray::render::Frame) -> f64 {
    let traced = match frame.stats.rays_meet_samples {
        true => stage_ms(frame, Stage::GpuEyeRays) + stage_ms(frame, Stage::GBuffer),
        false => 0.0,
    };
    stage_ms(frame, Stage::EyePass) + traced
}

/// What `stage` took in `frame` (0 where it did not run).
fn stage_ms(frame: &demray::render::Frame, stage: Stage) -> f64 {
    frame
        .stats
        .stages
        .iter()
        .filter(|s| s.stage == stage && s.ran)
        .fold(0.0, |sum, s| sum + s.ms)
}
