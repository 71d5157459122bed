#![no_main]
//! Mosaic layouts: two to four small ESRI grids whose corners, cell sizes and extents come
//! from the input (any f64, 1e300 and NaN included), opened as one DEM. It is a DEM that keeps
//! the rules, or an error naming a tile; never a panic, an overflow or an unbounded grid.

use std::path::PathBuf;

libfuzzer_sys::fuzz_target!(|bytes: &[u8]| {
    let dir = std::env::temp_dir().join(format!("demray-fuzz-mosaic-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    // Each tile takes 26 bytes: its corner and cell size as three f64, its columns and rows.
    let tiles: Vec<PathBuf> = bytes
        .chunks_exact(26)
        .take(4)
        .enumerate()
        .map(|(k, b)| {
            let f = |i: usize| f64::from_le_bytes(b[i..i + 8].try_into().unwrap());
            let (cols, rows) = (2 + b[24] as usize % 6, 2 + b[25] as usize % 6);
            let mut text = format!(
                "ncols {cols}\nnrows {rows}\nxllcorner {:e}\nyllcorner {:e}\ncellsize {:e}\n\
                 NODATA_value -9999\n",
                f(0),
                f(8),
                f(16)
            );
            for r in 0..rows {
                let row: Vec<String> = (0..cols).map(|c| (r * cols + c).to_string()).collect();
                text += &(row.join(" ") + "\n");
            }
            let path = dir.join(format!("tile{k}.asc"));
            std::fs::write(&path, text).unwrap();
            path
        })
        .collect();
    if tiles.len() < 2 {
        return;
    }
    demray_fuzz::check_mosaic(&tiles);
});
