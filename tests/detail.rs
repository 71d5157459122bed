//! Level of detail on flat ground: drawing flat blocks as fans must change nothing a user can
//! see, on a real coast (tests/data/n57_coast.tif, a 320 x 320 crop of the SRTM3 tile N57E011,
//! sea at 0 m and islands).

use std::path::Path;

use demray::camera::View;
use demray::dem::format::load;
use demray::eye_pass::{GBuffer, Visibility};
use demray::mesh::Mesh;
use demray::raster::Detail;
use demray::scene::Scene;
use demray::surface::Surface;

#[test]
fn fans_on_flat_ground_draw_fewer_triangles_and_change_no_pixel() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/n57_coast.tif");
    let dem = load(&path).expect("the crop loads");
    let surface = Surface::fit(&dem);
    let mesh = Mesh::build(&surface, 1.0, 1.0).expect("a mesh");
    let flat_share = mesh.blocks.flat_cells() as f64 / (mesh.triangle_count() / 2) as f64;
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
    let never = || false;
    let pass = |detail| Visibility::rasterise(&mesh, &view, detail, None, &never).unwrap();
    let (fine, fans) = (
        pass(Detail::Triangles),
        pass(Detail::Adaptive { max_error_px: 0.0 }),
    );
    // A block's 512 triangles become 62: at least half of the flat triangles are saved.
    assert!(
        fine.raster.set_up - fans.raster.set_up >= mesh.blocks.flat_cells(),
        "fans set up {} triangles, the mesh {}, for {} flat cells",
        fans.raster.set_up,
        fine.raster.set_up,
        mesh.blocks.flat_cells()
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
