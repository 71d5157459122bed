//! Level of detail: drawing flat blocks as fans must change nothing a user can see, on a real
//! coast (tests/data/n57_coast.tif, a 320 x 320 crop of the SRTM3 tile N57E011, sea at 0 m and
//! islands), and drawing rough blocks coarser far off must change very little; a DEM whose
//! whole-grid mesh the memory budget cannot hold is meshed coarser and still decided well.

use std::path::Path;

use demray::dem::format::load;
use demray::pipeline::camera::View;
use demray::pipeline::eye_pass::{GBuffer, Visibility};
use demray::pipeline::mesh::Mesh;
use demray::pipeline::raster::Detail;
use demray::pipeline::surface::Surface;
use demray::render::Renderer;
use demray::scene::{DEFAULT_LOD_ERROR_PX, Scene};

/// The bundled Pyrenees tile.
fn bundled_tile() -> std::sync::Arc<demray::dem::Dem> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/N42E001.hgt");
    std::sync::Arc::new(load(&path).expect("the bundled tile loads"))
}

#[test]
fn fans_on_flat_ground_draw_fewer_triangles_and_change_no_pixel() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/n57_coast.tif");
    let dem = load(&path).expect("the crop loads");
    let surface = Surface::fit(&dem);
    let mesh = Mesh::build(&surface, 1.0, 1.0).expect("a mesh");
    let flat_share = mesh.blocks().flat_cells() as f64 / (mesh.triangle_count() / 2) as f64;
    assert!(
        flat_share > 0.2,
        "only {flat_share:.2} of the cells are flat"
    );

    let scene = Scene {
        size: [640, 360],
        ..Scene::for_dem(&dem)
    };
    let view = View::perspective(
        scene.local_eye(),
        scene.local_target(),
        scene.f,
        0.01,
        640,
        360,
    )
    .unwrap();
    let never = demray::Cancel::never();
    let pass = |detail| Visibility::rasterise(&mesh, &view, detail, None, &never).unwrap();
    let (fine, fans) = (
        pass(Detail::Triangles),
        pass(Detail::Adaptive { max_error_px: 0.0 }),
    );
    // A block's 512 triangles become 62: at least half of the flat triangles are saved.
    assert!(
        fine.raster.set_up - fans.raster.set_up >= mesh.blocks().flat_cells(),
        "fans set up {} triangles, the mesh {}, for {} flat cells",
        fans.raster.set_up,
        fine.raster.set_up,
        mesh.blocks().flat_cells()
    );

    let (a, b) = (
        GBuffer::build(&fine, &mesh, &surface, &dem, None),
        GBuffer::build(&fans, &mesh, &surface, &dem, None),
    );
    let (mut terrain, mut other_triangle) = (0, 0);
    for (i, (x, y)) in a.texels.iter().zip(&b.texels).enumerate() {
        let (x, y) = match (x, y) {
            (Some(x), Some(y)) => (x, y),
            (None, None) => continue,
            _ => panic!("pixel {i} is terrain in one buffer only"),
        };
        terrain += 1;
        other_triangle += (x.triangle != y.triangle) as usize;
        // A pixel centre on a shared edge may go to either triangle; the point stays put, to
        // well within the pixel's own footprint.
        let distance = (x.point - a.eye).length();
        assert!(
            (x.point - y.point).length() <= 1e-4 * distance,
            "pixel {i}: {:?} against {:?}",
            x.point,
            y.point
        );
        assert!((x.smooth_normal - y.smooth_normal).length() < 1e-3 || x.triangle != y.triangle);
    }
    assert!(
        terrain > 640 * 360 / 4,
        "the crop fills only {terrain} pixels"
    );
    assert!(
        other_triangle * 100 < terrain,
        "{other_triangle} of {terrain} pixels on another triangle"
    );
}

/// Level of detail on rough ground: at the default error, the eye pass draws far fewer
/// triangles on the bundled Pyrenees tile, and the image hardly changes: a silhouette moves by
/// less than half a pixel, so only a few pixels along one flip, and every other pixel still
/// sees the same point of the mesh.
#[test]
fn coarser_blocks_where_the_image_cannot_resolve_them_change_few_pixels() {
    let dem = bundled_tile();
    let mut renderer = Renderer::new(dem.clone());
    let base = Scene {
        size: [640, 360],
        ..Scene::for_dem(&dem)
    };
    let never = demray::Cancel::never();
    let mut render = |lod_error_px| {
        let scene = Scene {
            lod_error_px,
            ..base.clone()
        };
        let frame = renderer.render(&scene, &never, &mut |_| {}).unwrap();
        let (gbuffer, _) = renderer.last_mask().unwrap();
        (frame, gbuffer)
    };
    let (fine, fine_points) = render(0.0);
    let (coarse, coarse_points) = render(DEFAULT_LOD_ERROR_PX);
    // Fewer triangles: far off, most blocks are drawn coarser.
    let view = View::perspective(
        base.local_eye(),
        base.local_target(),
        base.f,
        0.01,
        640,
        360,
    )
    .unwrap();
    let mesh = renderer.mesh().expect("a render leaves its mesh");
    let walked = |max_error_px| {
        let detail = Detail::Adaptive { max_error_px };
        let pass = Visibility::rasterise(&mesh, &view, detail, None, &never).unwrap();
        (pass.raster.walked, pass.raster.set_up)
    };
    let ((all, all_set_up), (fewer, set_up)) = (walked(0.0), walked(DEFAULT_LOD_ERROR_PX));
    eprintln!("walked {fewer} of {all}, set up {set_up} of {all_set_up} triangles");
    assert!(
        fewer * 2 < all,
        "{fewer} of {all} cells and coarse triangles walked"
    );

    let pixels = fine_points.texels.len();
    let (mut flipped, mut moved, mut both) = (0, 0, 0);
    for (a, b) in fine_points.texels.iter().zip(&coarse_points.texels) {
        match (a, b) {
            (Some(a), Some(b)) => {
                both += 1;
                let distance = (a.point - fine_points.eye).length();
                moved += ((a.point - b.point).length() > 1e-3 * distance) as usize;
            }
            (None, None) => {}
            _ => flipped += 1,
        }
    }
    let changed = fine
        .image
        .pixels
        .iter()
        .zip(&coarse.image.pixels)
        .filter(|(a, b)| a.iter().zip(b.iter()).any(|(x, y)| x.abs_diff(*y) > 8))
        .count();
    eprintln!("{flipped} pixels flipped, {moved} of {both} moved, {changed} of {pixels} changed");
    assert!(
        flipped * 2000 < pixels,
        "{flipped} pixels between terrain and sky"
    );
    assert!(
        moved * 100 < both,
        "{moved} of {both} pixels see another point"
    );
    assert!(
        changed * 200 < pixels,
        "{changed} of {pixels} pixels changed"
    );
}

/// Where the eye pass drew a block coarser, the G-buffer finds the mesh's own triangle the
/// pixel's ray meets: on the bundled tile at the default level of detail, no point lies
/// farther from the ray through its pixel than the level of detail lets a point move (half
/// a pixel), and nearly all lie on it, even far off where the rays graze the ground (there
/// the planes of the triangles tried first can meet the ray kilometres away).
#[test]
fn a_point_seen_through_a_coarser_block_lies_on_its_pixels_ray() {
    let dem = bundled_tile();
    let mut renderer = Renderer::new(dem.clone());
    let scene = Scene {
        size: [1280, 720],
        ..Scene::for_dem(&dem)
    };
    renderer
        .render(&scene, &demray::Cancel::never(), &mut |_| {})
        .expect("renders");
    let (gbuffer, _) = renderer.last_mask().expect("a render leaves its buffers");
    let w = gbuffer.width as usize;
    let radians_per_pixel = 1.0 / (scene.f * f64::from(gbuffer.width));
    let (mut worst, mut off) = (0.0f64, 0);
    for (i, texel) in gbuffer.texels.iter().enumerate() {
        let Some(t) = texel.filter(|t| !t.wall) else {
            continue;
        };
        let ray = gbuffer.view.ray((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        let to = t.point - ray.origin;
        let pixels = (to - ray.dir * to.dot(ray.dir)).length() / (to.length() * radians_per_pixel);
        worst = worst.max(pixels);
        off += (pixels > 0.01) as usize;
    }
    eprintln!(
        "{off} points more than 0.01 of a pixel off their rays, the farthest {worst:.3} pixels"
    );
    assert!(
        worst <= scene.lod_error_px,
        "a point {worst} pixels off its pixel's ray"
    );
    assert!(
        off * 2000 < gbuffer.terrain_pixels,
        "{off} of {} points off their rays",
        gbuffer.terrain_pixels
    );
}

/// A 2402^2 DEM (the bundled tile resampled, with fine detail) rendered under a memory budget
/// that the whole grid's mesh alone would break: the mesh is made as large as what is left
/// of the budget allows, everything the renderer holds after the frame stays inside it, and
/// the frame decides as the exact method does within 0.5 % of the terrain.
#[test]
fn a_2402_square_frame_stays_inside_a_memory_budget_a_whole_grid_mesh_would_break() {
    use std::sync::Arc;

    use demray::pipeline::shadow::ShadowMethod;
    use demray::render::Renderer;
    use demray::scene::Scene;

    let tile = bundled_tile();
    let dem =
        Arc::new(demray::measure::synthetic::with_fine_detail(&tile, 2402, 3.0).expect("made"));
    let scene = Scene {
        size: [640, 360],
        ..Scene::for_dem(&dem)
    };
    let never = demray::Cancel::never();
    let mut whole = Renderer::new(dem.clone());
    let whole_frame = whole.render(&scene, &never, &mut |_| {}).expect("renders");
    assert_eq!(whole_frame.stats.precision, 1.0);
    let whole_held = whole_frame.stats.memory.total();
    let mesh_held = whole_frame
        .stats
        .memory
        .stages
        .iter()
        .find(|(stage, _)| *stage == demray::Stage::Mesh)
        .map_or(0, |(_, bytes)| *bytes);
    // The DEM, its surface and 60 MB: less than the whole grid's mesh alone needs.
    let cells = (dem.width * dem.height) as u64;
    let budget = 9 * cells + 60_000_000;
    assert!(
        mesh_held > 60_000_000 && whole_held > budget,
        "{mesh_held} {whole_held}"
    );

    let mut within = Renderer::new(dem.clone());
    within.set_memory_budget(budget);
    let frame = within.render(&scene, &never, &mut |_| {}).expect("renders");
    let (gbuffer, mask) = within.last_mask().expect("a mask");
    let held = frame.stats.memory.total();
    eprintln!(
        "whole grid: {:.0} MB held; within {:.0} MB: {:.0} MB held at precision {:.2}",
        whole_held as f64 / 1e6,
        budget as f64 / 1e6,
        held as f64 / 1e6,
        frame.stats.precision
    );
    assert!(
        held <= budget,
        "{held} bytes held, over the budget of {budget}"
    );
    assert!(frame.stats.precision < 0.9 && frame.stats.rays_meet_samples);

    whole
        .render(
            &Scene {
                shadows: ShadowMethod::Exact,
                ..scene.clone()
            },
            &never,
            &mut |_| {},
        )
        .expect("renders");
    let (exact_g, exact_mask) = whole.last_mask().expect("a mask");
    let differ =
        demray::measure::evaluate::decision_error((&gbuffer, &mask), (&exact_g, &exact_mask));
    eprintln!("{:.3} % decided differently", differ * 100.0);
    assert!(
        differ <= 5e-3,
        "{:.3} % decided differently",
        differ * 100.0
    );
}

#[test]
fn the_bundled_tiles_surface_held_over_its_samples_is_its_surface_within_a_centimetre() {
    let dem = bundled_tile();
    let (full, compact) = (Surface::fit(&dem), Surface::fit_over_samples(&dem));
    // Mountains at 3 arc-seconds: their net's differences from the samples reach hundreds of
    // metres on a few cliffs, kept whole, and a few metres elsewhere.
    let cells = (dem.width + 2) * (dem.height + 2);
    let whole = compact.coefficients_kept_whole();
    assert!(
        whole > 0 && whole * 50 < cells,
        "{whole} of {cells} kept whole"
    );
    let bound = compact.coefficient_error_bound() + full.coefficient_error_bound();
    assert!(bound < 0.02, "coefficients within {bound} m");
    let (mut worst_height, mut worst_slope) = (0f64, 0f64);
    for k in 0..20_000u64 {
        // A scatter over the tile, the same on every run.
        let (u, v) = (
            (k * 7919 % 12_000) as f64 / 10.0,
            (k * 104_729 % 12_000) as f64 / 10.0,
        );
        let (a, b) = (compact.eval(u, v), full.eval(u, v));
        worst_height = worst_height.max((a.height - b.height).abs());
        worst_slope = worst_slope.max((a.d_du - b.d_du).abs().max((a.d_dv - b.d_dv).abs()));
    }
    assert!(
        worst_height <= bound,
        "{worst_height} m against a bound of {bound}"
    );
    assert!(worst_slope <= 2.0 * bound, "{worst_slope} m a sample");
    assert!(
        worst_height > 0.0,
        "the net over the samples rounds somewhere"
    );
}
