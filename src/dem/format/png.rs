//! PNG heightmaps: 16- or 8-bit greyscale, scaled by the user's vertical scale and cell size.

use std::path::Path;

use super::LoadOptions;
use crate::dem::{Dem, DemError, check_size};

pub fn read(path: &Path, bytes: &[u8], options: &LoadOptions) -> Result<Dem, DemError> {
    let decoder =
        image::ImageReader::with_format(std::io::Cursor::new(bytes), image::ImageFormat::Png);
    let (w, h) = decoder
        .into_dimensions()
        .map_err(|e| DemError::malformed(path, format!("not a readable PNG: {e}")))?;
    check_size(path, w as u64, h as u64)?;
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| DemError::malformed(path, format!("not a readable PNG: {e}")))?;
    let scale = options.png_vertical_scale as f32;
    let heights: Vec<f32> = match img {
        image::DynamicImage::ImageLuma16(g) => {
            g.into_raw().iter().map(|v| *v as f32 * scale).collect()
        }
        image::DynamicImage::ImageLuma8(g) => {
            g.into_raw().iter().map(|v| *v as f32 * scale).collect()
        }
        other => {
            return Err(DemError::unsupported(
                path,
                format!(
                    "a {:?} PNG is a picture, not a greyscale heightmap",
                    other.color()
                ),
            ));
        }
    };
    let mut dem = Dem::from_heights(w as usize, h as usize, heights, [options.png_cell_size; 2]);
    dem.format = "PNG heightmap".into();
    Ok(dem)
}
