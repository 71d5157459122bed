//! The memory budget and cancelled loads, checked by the memory the process actually takes:
//! a file over the budget is refused before its grid is allocated, and a cancelled load gives
//! back what it had allocated.

use std::path::{Path, PathBuf};

use demray::dem::format::{Cancel, LoadOptions, load_cancellable, load_with};
use demray::dem::{DemError, LOAD_BYTES_PER_CELL};

fn scratch(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("memory");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

/// A TIFF whose header announces `width` x `height` float32 cells, Deflate-compressed, in
/// one tile-less strip, with a few bytes of data: a header for a grid, without the grid.
fn header_only_tiff(width: u32, height: u32) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(b"II*\0");
    out.extend_from_slice(&8u32.to_le_bytes());
    let entries: [(u16, u16, u32); 9] = [
        (256, 4, width),  // ImageWidth
        (257, 4, height), // ImageLength
        (258, 3, 32),     // BitsPerSample
        (259, 3, 8),      // Compression: Deflate
        (262, 3, 1),      // Photometric: black is zero
        (273, 4, 200),    // StripOffsets
        (278, 4, height), // RowsPerStrip: one strip
        (279, 4, 16),     // StripByteCounts
        (339, 3, 3),      // SampleFormat: float
    ];
    out.extend_from_slice(&(entries.len() as u16).to_le_bytes());
    for (tag, kind, value) in entries {
        out.extend_from_slice(&tag.to_le_bytes());
        out.extend_from_slice(&kind.to_le_bytes());
        out.extend_from_slice(&1u32.to_le_bytes());
        out.extend_from_slice(&value.to_le_bytes());
    }
    out.extend_from_slice(&0u32.to_le_bytes());
    out.resize(216, 0);
    out
}

#[test]
fn the_budget_is_reported_with_its_numbers() {
    let path = scratch("20k.tif", &header_only_tiff(20_000, 20_000));
    let options = LoadOptions {
        memory_budget: Some(1 << 30),
        ..LoadOptions::default()
    };
    let e = load_with(&path, &options).unwrap_err();
    assert!(matches!(e, DemError::TooLarge { .. }), "{e}");
    let bytes = 20_000u64 * 20_000 * LOAD_BYTES_PER_CELL;
    let message = e.to_string();
    assert!(
        message.contains(&format!("takes {bytes} bytes (3.0 GiB"))
            && message.contains("memory budget of 1073741824 bytes (1.0 GiB)"),
        "{message}"
    );
}

#[cfg(feature = "cli")]
/// The peak resident memory of the children this process has waited for, in bytes.
#[cfg(target_os = "linux")]
fn children_peak_rss() -> u64 {
    // SAFETY: getrusage fills the struct it is given and touches nothing else.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        assert_eq!(libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage), 0);
        usage
    };
    usage.ru_maxrss as u64 * 1024 // kilobytes on Linux
}

/// `demray info` on a header announcing 200,000 x 200,000 cells (320 GB to load) says no
/// without ever taking more memory than a small process does.
#[cfg(target_os = "linux")]
#[cfg(feature = "cli")]
#[test]
fn a_file_over_the_budget_is_refused_before_allocating() {
    let path = scratch("200k.tif", &header_only_tiff(200_000, 200_000));
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_demray"))
        .arg("info")
        .arg(&path)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("200000 x 200000 cells is too large")
            && stderr.contains("over the memory budget"),
        "{stderr}"
    );
    // The binary, its libraries and a thread pool: tens of megabytes. One row of the grid's
    // heights alone would be 0.8 MB, the grid 160 GB.
    let peak = children_peak_rss();
    assert!(peak < 64 << 20, "the refused load peaked at {peak} bytes");
}

/// The resident memory of this process in bytes.
#[cfg(target_os = "linux")]
fn rss() -> u64 {
    let statm = std::fs::read_to_string("/proc/self/statm").unwrap();
    let pages: u64 = statm.split_whitespace().nth(1).unwrap().parse().unwrap();
    // SAFETY: sysconf only reads a system constant.
    pages * unsafe { libc::sysconf(libc::_SC_PAGESIZE) } as u64
}

/// An SRTM1 tile (3601 x 3601, 52 MB as heights) cancelled half way through: the load says
/// so, and the process's memory returns to what it was.
#[cfg(target_os = "linux")]
#[test]
fn a_cancelled_load_frees_its_memory() {
    let side = 3601usize;
    let bytes: Vec<u8> = (0..side * side)
        .flat_map(|i| (((i % side) + (i / side)) as i16 % 3000).to_be_bytes())
        .collect();
    let path = scratch("N46E008.hgt", &bytes);
    drop(bytes);
    let before = rss();
    let cancel = Cancel::new();
    let during = std::sync::Mutex::new(0u64);
    let result = load_cancellable(
        &path,
        &LoadOptions::default(),
        &|fraction| {
            if fraction > 0.5 && !cancel.is_cancelled() {
                *during.lock().unwrap() = rss();
                cancel.cancel();
            }
        },
        &cancel,
    );
    let after = rss();
    assert!(
        matches!(result, Err(DemError::Cancelled { .. })),
        "{:?}",
        result.map(|d| d.width)
    );
    let during = *during.lock().unwrap();
    let grid = (side * side * 4) as u64;
    assert!(
        during > before + grid / 2,
        "the load held {during} bytes, from {before}"
    );
    assert!(
        after < before + grid / 8,
        "after cancelling {after} bytes are held, from {before}"
    );
}

#[test]
fn a_cancelled_geotiff_load_stops() {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/n42_float32_deflate_tiled.tif");
    let cancel = Cancel::new();
    cancel.cancel();
    let e = load_cancellable(&path, &LoadOptions::default(), &|_| {}, &cancel).unwrap_err();
    assert!(e.to_string().contains("loading was cancelled"), "{e}");
}
