//! A 16k x 16k float32 GeoTIFF loads within twice its size as floats (2 GiB), voids and all.
//! It writes a 1 GiB file and takes about a minute, so it runs on request:
//! `cargo test --release --test input_large -- --ignored`.

use std::path::Path;

use tiff::encoder::{TiffEncoder, colortype::Gray32Float};

const SIDE: u32 = 16384;

/// The most memory this process has held, from the kernel's high-water mark.
fn peak_resident_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap();
    let line = status.lines().find(|l| l.starts_with("VmHWM:")).unwrap();
    line.split_whitespace()
        .nth(1)
        .unwrap()
        .parse::<u64>()
        .unwrap()
        * 1024
}

#[test]
#[ignore = "writes a 1 GiB file; run with --ignored"]
fn a_16k_dem_loads_in_twice_its_float_size() {
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dem_16k.tif");
    {
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut tiff = TiffEncoder::new_big(file).unwrap();
        let mut image = tiff.new_image::<Gray32Float>(SIDE, SIDE).unwrap();
        image.rows_per_strip(16).unwrap();
        let mut strip = vec![0f32; (SIDE * 16) as usize];
        for s in 0..SIDE / 16 {
            for (i, h) in strip.iter_mut().enumerate() {
                let (c, r) = (i as u32 % SIDE, s * 16 + i as u32 / SIDE);
                // A slope with a void every 97th cell.
                *h = if (c + r) % 97 == 0 {
                    f32::NAN
                } else {
                    (c + 2 * r) as f32 * 0.01
                };
            }
            image.write_strip(&strip).unwrap();
        }
        image.finish().unwrap();
    }
    let before = peak_resident_bytes();
    let dem = demray::dem::format::load(&path).unwrap();
    let peak = peak_resident_bytes();
    std::fs::remove_file(&path).unwrap();
    assert_eq!((dem.width, dem.height), (SIDE as usize, SIDE as usize));
    assert!(dem.void_count() > 2_000_000);
    let float_size = SIDE as u64 * SIDE as u64 * 4;
    eprintln!(
        "peak {} MiB before loading, {} MiB after",
        before >> 20,
        peak >> 20
    );
    assert!(
        peak <= 2 * float_size,
        "peak {peak} bytes over {} bytes",
        2 * float_size
    );
}
