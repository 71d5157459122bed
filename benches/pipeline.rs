//! Criterion benchmarks of each pipeline stage on the bundled Pyrenees tile, at 1280 x 720.
//! `demray bench` measures the same stages against the exact reference with their errors.

use std::sync::Arc;

use criterion::{Criterion, criterion_group, criterion_main};
use demray::dem::format::load;
use demray::renderer::Renderer;
use demray::scene::Scene;
use demray::shadow::ShadowMethod;

fn stages(c: &mut Criterion) {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");
    let dem = Arc::new(load(std::path::Path::new(path)).expect("the bundled DEM loads"));
    let scene = Scene::for_dem(&dem);
    let mut group = c.benchmark_group("pyrenees_1280x720");
    group.sample_size(10);
    group.bench_function("surface_fit", |b| {
        b.iter(|| demray::surface::Surface::fit(&dem))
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
            .render(&scene, &|| false, &mut |_| {})
            .expect("renders");
        group.bench_function(format!("full_frame_{}", method.name()), |b| {
            b.iter(|| {
                renderer.forget_frame();
                renderer
                    .render(&scene, &|| false, &mut |_| {})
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
                .render(&s, &|| false, &mut |_| {})
                .expect("renders")
        })
    });
    group.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
