//! What overlays need that depends only on their files and the DEM, made once and cached
//! as the stage `overlays`: each file read and carried into the local frame, its polygons'
//! coverage of the DEM's grid (so that a fill is looked up under each pixel's point of
//! terrain and follows the relief), and the contour lines in the local frame.

use super::{ContourOverlay, Overlay};
use crate::carto::contours::{ContourError, ContourSettings, contours};
use crate::carto::draw::{Colour, Layer};
use crate::carto::vector::{self, VectorError, Vectors, reproject};
use crate::dem::Dem;
use crate::look::drape::{Affine, local_to_cells, local_to_crs};

/// The overlays of a scene: the stage's settings.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OverlaySettings {
    pub files: Vec<Overlay>,
    pub contours: Option<ContourOverlay>,
}

impl crate::stage::Settings for OverlaySettings {}

impl OverlaySettings {
    /// What is drawn of `files` (those shown) and `contours`.
    pub fn shown(files: &[Overlay], contours: Option<&ContourOverlay>) -> OverlaySettings {
        OverlaySettings {
            files: files.iter().filter(|f| f.shown).cloned().collect(),
            contours: contours.cloned(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.files.is_empty() && self.contours.is_none()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverlayError {
    #[error(transparent)]
    Vector(#[from] VectorError),
    #[error(transparent)]
    Contours(#[from] ContourError),
}

/// The most cells along a side of a polygon coverage grid: finer DEMs are covered coarser.
const MAX_COVERAGE_SIDE: usize = 4096;

/// Overlays ready to draw.
pub struct Prepared {
    pub files: Vec<PreparedFile>,
    pub contours: Option<PreparedContours>,
    /// From the local frame to the DEM's sample coordinates (u east, v south).
    pub(crate) to_samples: Affine,
    /// The DEM's samples across and down.
    pub grid: [usize; 2],
    /// Half the smaller cell side in metres: how finely lines are followed over the terrain.
    pub step: f64,
}

pub struct PreparedFile {
    pub style: Overlay,
    /// In the local frame.
    pub vectors: Vectors,
    /// The polygons' coverage, where there are polygons.
    pub coverage: Option<Coverage>,
}

/// A raster of polygons over the DEM's grid: each cell's share inside, 0 to 255.
pub struct Coverage {
    pub width: usize,
    pub height: usize,
    /// Coverage cells per DEM cell.
    pub scale: f64,
    pub share: Vec<u8>,
}

impl Coverage {
    /// The share inside (0 to 1) at sample coordinates (u, v), None off the grid.
    pub fn at(&self, [u, v]: [f64; 2]) -> Option<f32> {
        // Sample k's cell spans [k - 1/2, k + 1/2].
        let (x, y) = ((u + 0.5) * self.scale, (v + 0.5) * self.scale);
        let inside = x >= 0.0 && y >= 0.0 && x < self.width as f64 && y < self.height as f64;
        inside.then(|| self.share[y as usize * self.width + x as usize] as f32 / 255.0)
    }
}

pub struct PreparedContours {
    pub style: ContourOverlay,
    /// (height, whether an index line, the line in the local frame).
    pub lines: Vec<(f64, bool, Vec<[f64; 2]>)>,
}

impl crate::stage::Bytes for Prepared {
    fn bytes(&self) -> usize {
        let position = std::mem::size_of::<[f64; 2]>();
        let files: usize = self
            .files
            .iter()
            .map(|f| {
                f.vectors.vertex_count() * position
                    + f.coverage.as_ref().map_or(0, |c| c.share.len())
            })
            .sum();
        let contours: usize = self.contours.as_ref().map_or(0, |c| {
            c.lines.iter().map(|(_, _, l)| l.len() * position).sum()
        });
        files + contours
    }
}

/// Reads every file of `settings` and makes the contours, in `dem`'s local frame.
pub fn prepare(dem: &Dem, settings: &OverlaySettings) -> Result<Prepared, OverlayError> {
    // Sample coordinates are cell coordinates less a half.
    let to_samples = Affine([-0.5, 1.0, 0.0, -0.5, 0.0, 1.0]).after(&local_to_cells(dem));
    let files = settings
        .files
        .iter()
        .map(|style| {
            let file = vector::read(&style.path, style.label.as_deref())?;
            let vectors = reproject::to_local(file, dem, &style.path)?;
            let coverage = (!vectors.polygons.is_empty())
                .then(|| coverage(dem, &to_samples, &vectors.polygons));
            Ok(PreparedFile {
                style: style.clone(),
                vectors,
                coverage,
            })
        })
        .collect::<Result<Vec<_>, OverlayError>>()?;
    let contours = settings
        .contours
        .as_ref()
        .map(|style| contour_lines(dem, style))
        .transpose()?;
    Ok(Prepared {
        files,
        contours,
        to_samples,
        grid: [dem.width, dem.height],
        step: 0.5 * dem.cell_size[0].min(dem.cell_size[1]),
    })
}

/// The share of each cell of a grid over `dem` that `polygons` cover, by tiny-skia's
/// anti-aliased fill of their rings in cell coordinates.
fn coverage(dem: &Dem, to_samples: &Affine, polygons: &[Vec<Vec<[f64; 2]>>]) -> Coverage {
    let scale = (MAX_COVERAGE_SIDE as f64 / dem.width.max(dem.height) as f64).min(1.0);
    let side = |n: usize| ((n as f64 * scale).ceil() as usize).max(1);
    let (width, height) = (side(dem.width), side(dem.height));
    let mut layer = Layer::new(width as u32, height as u32).expect("a grid of one cell or more");
    for polygon in polygons {
        let rings: Vec<Vec<[f32; 2]>> = polygon
            .iter()
            .map(|ring| {
                ring.iter()
                    .map(|&[x, y]| {
                        let (u, v) = to_samples.apply(x, y);
                        [((u + 0.5) * scale) as f32, ((v + 0.5) * scale) as f32]
                    })
                    .collect()
            })
            .collect();
        layer.fill(&rings, Colour::WHITE);
    }
    Coverage {
        width,
        height,
        scale,
        share: layer.opacities(),
    }
}

/// The contours of `dem` in its local frame.
fn contour_lines(dem: &Dem, style: &ContourOverlay) -> Result<PreparedContours, OverlayError> {
    let found = contours(
        dem,
        &ContourSettings {
            interval: style.interval,
            index_every: style.index_every,
        },
    )?;
    // Contours are in the DEM's CRS, or without one in metres east and south of its
    // north-west sample.
    let [cx, cy] = dem.cell_size;
    let to_local = match &dem.georef {
        Some(georef) => local_to_crs(dem, &georef.transform).inverse(),
        None => Some(Affine([
            -0.5 * (dem.width.max(1) - 1) as f64 * cx,
            1.0,
            0.0,
            0.5 * (dem.height.max(1) - 1) as f64 * cy,
            0.0,
            1.0,
        ])),
    };
    let Some(to_local) = to_local else {
        return Ok(PreparedContours {
            style: style.clone(),
            lines: Vec::new(),
        });
    };
    let lines = found
        .levels
        .into_iter()
        .flat_map(|level| {
            let (height, index) = (level.height, level.index);
            level.lines.into_iter().map(move |line| {
                let local = line
                    .iter()
                    .map(|&[x, y]| {
                        let (lx, ly) = to_local.apply(x, y);
                        [lx, ly]
                    })
                    .collect();
                (height, index, local)
            })
        })
        .collect();
    Ok(PreparedContours {
        style: style.clone(),
        lines,
    })
}
