//! The map view's [`Projector`]: the DEM seen straight down, a ground point at the pixel of
//! its sample coordinates ([`MapCamera::sample_at`] inverted), every point of the DEM seen.

use super::paint::{self, MARGIN_PX, Projector, Sight};
use super::prepare::{OverlayError, OverlaySettings, Prepared, prepare};
use crate::carto::draw::Layer;
use crate::dem::Dem;
use crate::look::drape::Affine;
use crate::map::MapCamera;
use crate::pipeline::shade::Image;

pub struct MapView {
    camera: MapCamera,
    to_samples: Affine,
    to_ground: Affine,
}

impl MapView {
    /// None where the DEM's cells are degenerate.
    pub fn new(prepared: &Prepared, camera: MapCamera) -> Option<MapView> {
        Some(MapView {
            camera,
            to_samples: prepared.to_samples,
            to_ground: prepared.to_samples.inverse()?,
        })
    }
}

impl Projector for MapView {
    fn size(&self) -> [u32; 2] {
        [self.camera.width, self.camera.height]
    }

    fn sight(&self, [x, y]: [f64; 2]) -> Sight {
        let (u, v) = self.to_samples.apply(x, y);
        // Sample k's cell spans pixels s k to s (k + 1).
        let s = self.camera.pixels_per_cell;
        let at = [(u + 0.5) * s, (v + 0.5) * s];
        let within = |p: f64, side: u32| p >= -MARGIN_PX && p <= side as f64 + MARGIN_PX;
        let shown = within(at[0], self.camera.width) && within(at[1], self.camera.height);
        Sight {
            at: shown.then_some(at),
            shown,
            shade: 1.0,
        }
    }

    fn ground_at(&self, px: u32, py: u32) -> Option<[f64; 2]> {
        let (u, v) = self.camera.sample_at(px, py);
        let (x, y) = self.to_ground.apply(u, v);
        Some([x, y])
    }
}

/// Draws the overlays of `settings` (labelled where `labels` is on) over `image`, the map
/// `camera` makes of `dem`: what `demray hillshade` and the viewer's map view lay over it.
pub fn draw_on_map(
    dem: &Dem,
    camera: MapCamera,
    settings: &OverlaySettings,
    labels: bool,
    image: &mut Image,
) -> Result<(), OverlayError> {
    if settings.is_empty() || [image.width, image.height] != [camera.width, camera.height] {
        return Ok(());
    }
    let prepared = prepare(dem, settings)?;
    let (Some(view), Some(mut layer)) = (
        MapView::new(&prepared, camera),
        Layer::new(image.width, image.height),
    ) else {
        return Ok(());
    };
    paint::draw(&prepared, &view, &mut layer, labels);
    layer.over(image);
    Ok(())
}
