//! The maximum mipmap's shadow rays decide exactly as a walk across every cell does, on
//! random height fields, suns and starting points.

use demray::accel::max_mipmap::MaxMipmap;
use demray::dem::Dem;
use demray::map::shadows::SampleGrid;
use demray::scene::angles::direction as sun_direction;
use proptest::prelude::*;

fn field(w: usize, h: usize, seed: &[f32], roughness: f32) -> Vec<f32> {
    (0..w * h)
        .map(|i| {
            let (c, r) = ((i % w) as f32, (i / w) as f32);
            seed[i % seed.len()] * roughness + 40.0 * (c * 0.3).sin() * (r * 0.2).cos()
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn pyramid_rays_equal_the_cell_by_cell_walk(
        w in 2usize..48,
        h in 2usize..48,
        seed in prop::collection::vec(0.0f32..100.0, 1..64),
        roughness in 0.0f32..2.0,
        azimuth in 0.0f64..360.0,
        altitude in 0.5f64..70.0,
        exaggeration in prop::sample::select(vec![1.0, 2.5, 0.3]),
        cell in prop::sample::select(vec![[30.0, 30.0], [68.5, 92.6], [1.0, 3.0]]),
        offsets in prop::collection::vec((0.0f64..1.0, 0.0f64..1.0), 4),
    ) {
        let dem = Dem::from_heights(w, h, field(w, h, &seed, roughness), cell);
        let tin = SampleGrid::new(&dem, exaggeration);
        let sun = sun_direction(azimuth, altitude);
        for r in 0..h {
            for c in 0..w {
                // At the samples (where map pixels sit) and between them.
                let (fu, fv) = offsets[(r * w + c) % offsets.len()];
                for (u, v) in [(c as f64, r as f64), (c as f64 + fu, r as f64 + fv)] {
                    prop_assert_eq!(
                        tin.in_shadow(u, v, sun),
                        tin.in_shadow_cell_by_cell(u, v, sun),
                        "at ({}, {})", u, v
                    );
                }
            }
        }
    }
}

/// A third of the grid for the maxima (a quarter, a sixteenth, ...) and a 48th for the
/// lowest heights kept from nodes of 8 x 8 cells up.
#[test]
fn the_pyramid_is_a_third_of_the_grid_and_a_48th() {
    let (w, h) = (1201, 1201);
    let heights = vec![0.0f32; w * h];
    let pyramid = MaxMipmap::build(w, h, &heights, 1.0);
    let share = pyramid.bytes() as f64 / (heights.len() * 4) as f64;
    let expected = 1.0 / 3.0 + 1.0 / 48.0;
    assert!((share - expected).abs() < 0.005, "{share}");
}
