//! Criterion benchmarks of each pipeline stage on the bundled Pyrenees tile, at 1280 x 720:
//! full frames, a material change, the eye pass at each level of detail and the light pass
//! whole against cut to what the eye sees. `demray bench` measures the same against the exact
//! reference with their errors.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use demray::dem::format::load;
use demray::pipeline::camera::View;
use demray::pipeline::eye_pass::Visibility;
use demray::pipeline::light_pass::{Focus, LightPass, light_views};
use demray::pipeline::raster::Detail;
use demray::pipeline::shadow::ShadowMethod;
use demray::render::Renderer;
use demray::scene::{DEFAULT_LOD_ERROR_PX, Scene};

fn stages(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");
    let dem = Arc::new(load(std::path::Path::new(path)).expect("the bundled DEM loads"));
    let scene = Scene::for_dem(&dem);
    let mut group = c.benchmark_group("pyrenees_1280x720");
    group.sample_size(10);
    group.bench_function("surface_fit", |b| {
        b.iter(|| demray::pipeline::surface::Surface::fit(&dem))
    });
    let mut renderer = Renderer::new(dem.clone());
    for method in [
        ShadowMethod::Horizon,
        ShadowMethod::Hybrid,
        ShadowMethod::Indirect,
        ShadowMethod::Reference,
    ] {
        let scene = Scene {
            shadows: method,
            ..scene.clone()
        };
        renderer
            .render(&scene, &demray::Cancel::never(), &mut |_| {})
            .expect("renders");
        group.bench_function(format!("full_frame_{}", method.name()), |b| {
            b.iter(|| {
                renderer.forget_frame();
                renderer
                    .render(&scene, &demray::Cancel::never(), &mut |_| {})
                    .expect("renders")
            })
        });
    }
    let mut k = 0.0f32;
    group.bench_function("material_change", |b| {
        b.iter(|| {
            k = (k + 0.01) % 0.5;
            let mut s = scene.clone();
            s.material.diffuse = [0.5 + k; 3];
            renderer
                .render(&s, &demray::Cancel::never(), &mut |_| {})
                .expect("renders")
        })
    });

    // The eye pass at each level of detail, into one reused buffer.
    let mesh = renderer.mesh().expect("a render leaves its mesh");
    let [w, h] = scene.size;
    let view = View::perspective(scene.local_eye(), scene.local_target(), scene.f, 0.01, w, h)
        .expect("the default view");
    for (name, detail) in [
        ("every_triangle", Detail::Triangles),
        (
            "flat_blocks_coarser",
            Detail::Adaptive { max_error_px: 0.0 },
        ),
        (
            "default_lod",
            Detail::Adaptive {
                max_error_px: DEFAULT_LOD_ERROR_PX,
            },
        ),
    ] {
        let mut buffer = None;
        group.bench_function(format!("eye_pass_{name}"), |b| {
            b.iter(|| {
                let pass = Visibility::rasterise(
                    &mesh,
                    &view,
                    detail,
                    buffer.take(),
                    &demray::Cancel::never(),
                )
                .expect("not cancelled");
                buffer = Some(pass.buffer);
            })
        });
    }

    // The hybrid's light pass on a close view: every light view whole, and cut to the part
    // that the seen points fall on.
    let target = glam::DVec3::from(scene.target);
    let close = Scene {
        eye: (target + (glam::DVec3::from(scene.eye) - target) * 0.25).to_array(),
        shadows: ShadowMethod::Hybrid,
        ..scene.clone()
    };
    renderer
        .render(&close, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    let (gbuffer, _) = renderer.last_mask().expect("a render leaves its G-buffer");
    let views = light_views(&mesh, &close.local_light(), 0);
    let focused = Focus::on(&views, &gbuffer).apply(&views);
    for (name, views) in [("whole", &views), ("focused", &focused)] {
        let mut old = None;
        group.bench_function(format!("close_view_light_pass_{name}"), |b| {
            b.iter(|| {
                let pass =
                    LightPass::run(&mesh, views.clone(), old.take(), &demray::Cancel::never())
                        .expect("not cancelled");
                old = Some(pass);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
