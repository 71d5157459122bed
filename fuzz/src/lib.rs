//! What every fuzz target checks: a parser given any bytes returns a DEM that keeps the
//! rules of `Dem`, or an error that names the file; it never panics or allocates without
//! bound.

use std::io::Cursor;
use std::path::Path;

use demray::dem::LOAD_BYTES_PER_CELL;
use demray::dem::format::{self, Cancel, Format, LoadOptions, Monitor};

/// The name the inputs go by: a valid SRTM tile name, so that the hgt reader gets past it.
const NAME: &str = "N42E001.hgt";

/// Small enough that libFuzzer's memory limit is never the finding.
const MAX_CELLS: u64 = 1 << 22;

fn options() -> LoadOptions {
    LoadOptions {
        memory_budget: Some(MAX_CELLS * LOAD_BYTES_PER_CELL),
        ..LoadOptions::default()
    }
}

/// Opens `tiles` as one mosaic: a DEM that keeps the rules, or an error naming a tile.
pub fn check_mosaic(tiles: &[std::path::PathBuf]) {
    match format::load_mosaic(tiles, &options()) {
        Ok(dem) => keeps_the_rules(&dem),
        Err(e) => {
            let message = e.to_string();
            assert!(
                tiles.iter().any(|t| message.starts_with(&t.display().to_string())),
                "{message}"
            );
        }
    }
}

fn keeps_the_rules(dem: &demray::Dem) {
    assert_eq!(dem.heights.len(), dem.width * dem.height);
    assert_eq!(dem.valid.len(), dem.heights.len());
    assert!(dem.width >= 2 && dem.height >= 2);
    assert!(dem.heights.iter().all(|h| h.is_finite()));
    assert!(dem.cell_size.iter().all(|s| s.is_finite() && *s > 0.0));
}

/// Runs one reader (or, with `None`, format detection and then the reader) on `bytes`.
pub fn check(format: Option<Format>, bytes: &[u8]) {
    let path = Path::new(NAME);
    let result = match format {
        Some(f) => format::read(
            f,
            path,
            Cursor::new(bytes),
            bytes.len() as u64,
            &options(),
            &Monitor::new(path, &|_| {}, &Cancel::new()),
        ),
        None => format::load_bytes(path, bytes, &options()),
    };
    match result {
        Ok(dem) => keeps_the_rules(&dem),
        Err(e) => assert!(e.to_string().starts_with(NAME), "{e}"),
    }
}
