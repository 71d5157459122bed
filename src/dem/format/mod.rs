//! Reading DEM files. [`load`] picks the reader from the file's extension and magic bytes.

mod hgt;
mod png;

use std::path::Path;

use super::{Dem, DemError};

/// Settings for formats that carry no scale of their own (PNG heightmaps).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LoadOptions {
    /// Metres per raw PNG unit. Default: 1.0.
    pub png_vertical_scale: f64,
    /// Metres between PNG samples. Default: 30.0 (an SRTM 1-arc-second cell).
    pub png_cell_size: f64,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            png_vertical_scale: 1.0,
            png_cell_size: 30.0,
        }
    }
}

/// Loads a DEM with the default options.
pub fn load(path: &Path) -> Result<Dem, DemError> {
    load_with(path, &LoadOptions::default())
}

pub fn load_with(path: &Path, options: &LoadOptions) -> Result<Dem, DemError> {
    let bytes = std::fs::read(path).map_err(|e| DemError::io(path, e))?;
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase())
        .unwrap_or_default();
    let mut dem = if bytes.starts_with(b"\x89PNG") {
        png::read(path, &bytes, options)?
    } else if ext == "hgt" {
        hgt::read(path, &bytes)?
    } else if bytes.is_empty() {
        return Err(DemError::malformed(path, "the file is empty"));
    } else {
        return Err(DemError::unsupported(
            path,
            "not a DEM format demray reads (SRTM .hgt, PNG heightmap)",
        ));
    };
    dem.source = path.display().to_string();
    Ok(dem)
}
