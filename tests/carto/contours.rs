//! `demray contours`: a cone's lines are circles of the right radii, the command writes
//! GeoJSON with heights and index lines in the DEM's CRS and refuses bad intervals naming
//! the file, and on real DEMs the lines lie within a cell of `gdal_contour`'s (gdal-bin).

use std::path::Path;
use std::process::Command;

use demray::Dem;
use demray::carto::contours::{ContourSettings, contours};

use super::{SAN_GABRIEL, demray, demray_ok, scratch};

/// A 200 x 200 crop of the Pyrenees tile in degrees, with 1507 voids as NaN.
const PYRENEES_VOIDS: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/tests/data/n42_float32_nan_nodata.tif"
);

#[test]
fn a_cones_lines_are_circles_of_its_radii() {
    // 1000 m at the centre sample, falling 0.5 m a metre: level L is a circle of radius
    // (1000 - L) / 0.5 m round the centre.
    let (side, cell) = (121, 10.0);
    let centre = [60.0 * cell, -60.0 * cell];
    let heights = (0..side * side)
        .map(|i| {
            let (c, r) = ((i % side) as f64, (i / side) as f64);
            (1000.0 - 0.5 * cell * (c - 60.0).hypot(r - 60.0)) as f32
        })
        .collect();
    let dem = Dem::from_heights(side, side, heights, [cell, cell]);
    let found = contours(&dem, &ContourSettings::default()).unwrap();
    let heights: Vec<f64> = found.levels.iter().map(|c| c.height).collect();
    // The grid's corners lie 849 m out, at 576 m.
    assert_eq!(
        heights,
        [600.0, 650.0, 700.0, 750.0, 800.0, 850.0, 900.0, 950.0]
    );
    for level in &found.levels {
        let radius = (1000.0 - level.height) / 0.5;
        let worst = level
            .lines
            .iter()
            .flatten()
            .map(|p| ((p[0] - centre[0]).hypot(p[1] - centre[1]) - radius).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.05 * cell,
            "{} m: a point {worst} m off the circle of {radius} m",
            level.height
        );
        // At 600 m and beyond the circle meets the grid's sides, and is cut there.
        if radius >= 600.0 {
            assert_eq!(
                level.lines.len(),
                4,
                "an arc in each corner at {} m",
                level.height
            );
            continue;
        }
        assert_eq!(level.lines.len(), 1, "one line at {} m", level.height);
        let line = &level.lines[0];
        assert_eq!(line.first(), line.last(), "closed at {} m", level.height);
        // Higher ground on the right: round a summit, clockwise.
        let area2: f64 = line
            .windows(2)
            .map(|w| w[0][0] * w[1][1] - w[1][0] * w[0][1])
            .sum();
        assert!(area2 < 0.0, "{} m runs counter-clockwise", level.height);
    }
    let index: Vec<f64> = found
        .levels
        .iter()
        .filter(|c| c.index)
        .map(|c| c.height)
        .collect();
    assert_eq!(index, [750.0], "every 5th multiple of 50 m");
}

#[test]
fn the_command_writes_geojson_in_the_dems_crs_and_refuses_bad_intervals_naming_the_file() {
    let dir = scratch();
    let out = dir.path().join("san_gabriel.geojson");
    std::fs::write(&out, "old").unwrap();
    demray_ok(&[
        "contours",
        SAN_GABRIEL,
        "-o",
        out.to_str().unwrap(),
        "--interval",
        "100",
        "--index-every",
        "4",
    ]);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(json["type"], "FeatureCollection");
    assert_eq!(
        json["crs"]["properties"]["name"],
        "urn:ogc:def:crs:EPSG::32611"
    );
    let features = json["features"].as_array().unwrap();
    // Heights 533 to 2014 m: levels 600 to 2000.
    let heights: Vec<f64> = features
        .iter()
        .map(|f| f["properties"]["height"].as_f64().unwrap())
        .collect();
    assert_eq!(
        heights,
        (6..=20).map(|k| k as f64 * 100.0).collect::<Vec<_>>()
    );
    for f in features {
        let height = f["properties"]["height"].as_f64().unwrap();
        assert_eq!(
            f["properties"]["index"].as_bool().unwrap(),
            height % 400.0 == 0.0
        );
        assert_eq!(f["geometry"]["type"], "MultiLineString");
        // Every point within the DEM's extent (UTM 11N metres, sample centres).
        for line in f["geometry"]["coordinates"].as_array().unwrap() {
            for p in line.as_array().unwrap() {
                let (x, y) = (p[0].as_f64().unwrap(), p[1].as_f64().unwrap());
                assert!((385_328.0..403_299.0).contains(&x), "{x}");
                assert!((3_792_932.0..3_804_903.0).contains(&y), "{y}");
            }
        }
    }
    let good = std::fs::read(&out).unwrap();
    for (interval, says) in [
        ("0", "positive number"),
        ("-50", "positive number"),
        ("0.00001", "more than the limit"),
    ] {
        let refused = demray(&[
            "contours",
            SAN_GABRIEL,
            "-o",
            out.to_str().unwrap(),
            "--interval",
            interval,
        ]);
        let stderr = String::from_utf8_lossy(&refused.stderr);
        assert!(!refused.status.success(), "--interval {interval} was taken");
        assert!(
            stderr.contains("bigtujunga_crop_utm11.tif") && stderr.contains(says),
            "--interval {interval}: {stderr}"
        );
        assert_eq!(std::fs::read(&out).unwrap(), good, "the old file is kept");
    }
    let names = std::fs::read_dir(dir.path()).unwrap().count();
    assert_eq!(names, 1, "no temporary file is left");
}

/// A line's points and the segments between them, for finding the nearest one.
struct Segments {
    /// Segments by the cell of a grid `cell` wide that their first point lies in.
    buckets: std::collections::HashMap<(i64, i64), Vec<[[f64; 2]; 2]>>,
    cell: f64,
}

impl Segments {
    /// The segments of `lines`, the longest no longer than `cell`.
    fn new(lines: &[Vec<[f64; 2]>], cell: f64) -> Segments {
        let mut buckets = std::collections::HashMap::<_, Vec<_>>::new();
        for line in lines {
            for w in line.windows(2) {
                let key = (
                    (w[0][0] / cell).floor() as i64,
                    (w[0][1] / cell).floor() as i64,
                );
                buckets.entry(key).or_default().push([w[0], w[1]]);
            }
        }
        Segments { buckets, cell }
    }

    /// The distance from `p` to the nearest segment, or infinity beyond two cells.
    fn distance(&self, p: [f64; 2]) -> f64 {
        let (i, j) = (
            (p[0] / self.cell).floor() as i64,
            (p[1] / self.cell).floor() as i64,
        );
        let mut best = f64::INFINITY;
        for di in -2..=2 {
            for dj in -2..=2 {
                for [a, b] in self.buckets.get(&(i + di, j + dj)).into_iter().flatten() {
                    best = best.min(to_segment(p, *a, *b));
                }
            }
        }
        best
    }
}

fn to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// The lines of a GeoJSON file by height: LineStrings and MultiLineStrings, the height in
/// property `key`.
fn lines_by_height(path: &Path, key: &str) -> std::collections::BTreeMap<i64, Vec<Vec<[f64; 2]>>> {
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mut by_height = std::collections::BTreeMap::<_, Vec<_>>::new();
    let point = |p: &serde_json::Value| [p[0].as_f64().unwrap(), p[1].as_f64().unwrap()];
    let line = |l: &serde_json::Value| l.as_array().unwrap().iter().map(point).collect();
    for f in json["features"].as_array().unwrap() {
        let height = f["properties"][key].as_f64().unwrap().round() as i64;
        let geometry = &f["geometry"];
        let coordinates = &geometry["coordinates"];
        let lines: Vec<Vec<[f64; 2]>> = match geometry["type"].as_str().unwrap() {
            "LineString" => vec![line(coordinates)],
            "MultiLineString" => coordinates.as_array().unwrap().iter().map(line).collect(),
            other => panic!("a {other} in {}", path.display()),
        };
        by_height.entry(height).or_default().extend(lines);
    }
    by_height
}

/// Whether CRS point `p` lies where `dem` has a field to contour: between the centres of four
/// valid samples. `gdal_contour` also draws lines in the half cell beyond the outer
/// samples' centres and across the cells beside voids, which demray leaves out.
fn between_valid_samples(dem: &Dem, p: [f64; 2]) -> bool {
    let t = dem.georef.as_ref().expect("a georeferenced DEM").transform;
    let (u, v) = ((p[0] - t[0]) / t[1] - 0.5, (p[1] - t[3]) / t[5] - 0.5);
    let last = [(dem.width - 1) as f64, (dem.height - 1) as f64];
    if !(0.0..=last[0]).contains(&u) || !(0.0..=last[1]).contains(&v) {
        return false;
    }
    let (c, r) = (
        (u as usize).min(dem.width - 2),
        (v as usize).min(dem.height - 2),
    );
    [(c, r), (c + 1, r), (c, r + 1), (c + 1, r + 1)]
        .iter()
        .all(|&(c, r)| dem.valid[r * dem.width + c])
}

type ByHeight = std::collections::BTreeMap<i64, Vec<Vec<[f64; 2]>>>;

/// Each vertex of `from` within `keep` measured to the nearest segment of `to` at the same
/// height: the shares nearer than a cell and than a hundredth of one, the farthest in cells,
/// and the vertices measured.
fn nearness(
    from: &ByHeight,
    to: &ByHeight,
    cell: f64,
    keep: impl Fn([f64; 2]) -> bool,
) -> Nearness {
    let (mut near, mut nearer, mut all, mut farthest) = (0usize, 0usize, 0usize, 0.0f64);
    for (height, lines) in from {
        let segments = Segments::new(&to[height], cell);
        for p in lines.iter().flatten().filter(|p| keep(**p)) {
            let d = segments.distance(*p);
            all += 1;
            near += usize::from(d < cell);
            nearer += usize::from(d < 0.01 * cell);
            farthest = farthest.max(d);
        }
    }
    Nearness {
        within_a_cell: near as f64 / all as f64,
        within_a_hundredth: nearer as f64 / all as f64,
        farthest_cells: farthest / cell,
        vertices: all,
    }
}

/// How near one set of lines comes to another.
struct Nearness {
    within_a_cell: f64,
    within_a_hundredth: f64,
    farthest_cells: f64,
    vertices: usize,
}

/// demray's lines and `gdal_contour`'s at 50 m on `dem`, each vertex of either measured to
/// the nearest segment of the other at the same height (GDAL's where demray has a field).
fn agreement_with_gdal(path: &str, cell: f64, name: &str) -> [Nearness; 2] {
    let dir = scratch();
    let ours = dir.path().join(format!("{name}_demray.geojson"));
    let theirs = dir.path().join(format!("{name}_gdal.geojson"));
    demray_ok(&[
        "contours",
        path,
        "-o",
        ours.to_str().unwrap(),
        "--interval",
        "50",
    ]);
    let gdal = Command::new("gdal_contour")
        .args(["-q", "-i", "50", "-a", "height", "-f", "GeoJSON", path])
        .arg(&theirs)
        .output()
        .unwrap_or_else(|e| panic!("cannot run gdal_contour (it comes with apt's gdal-bin): {e}"));
    assert!(
        gdal.status.success(),
        "{}",
        String::from_utf8_lossy(&gdal.stderr)
    );
    let (ours, theirs) = (
        lines_by_height(&ours, "height"),
        lines_by_height(&theirs, "height"),
    );
    assert_eq!(
        ours.keys().collect::<Vec<_>>(),
        theirs.keys().collect::<Vec<_>>(),
        "the same levels"
    );
    // A sample at exactly a level is nudged by GDAL, which then draws a loop a millionth of
    // a cell round it; demray's line there shrinks to the sample, and is dropped.
    let loops_round_a_sample = |lines: &mut Vec<Vec<[f64; 2]>>| {
        lines.retain(|line| {
            let spread = |k: usize| {
                let (lo, hi) = line
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
                        (lo.min(p[k]), hi.max(p[k]))
                    });
                hi - lo
            };
            spread(0).max(spread(1)) > 1e-3 * cell
        })
    };
    let mut theirs = theirs;
    theirs.values_mut().for_each(loops_round_a_sample);
    let dem = demray::dem::format::load(Path::new(path)).unwrap();
    [
        nearness(&ours, &theirs, cell, |_| true),
        nearness(&theirs, &ours, cell, |p| between_valid_samples(&dem, p)),
    ]
}

#[test]
#[ignore = "needs gdal-bin (gdal_contour)"]
fn the_lines_lie_within_a_cell_of_gdal_contours() {
    for (dem, cell, name) in [
        (SAN_GABRIEL, 30.0, "san_gabriel"),
        (PYRENEES_VOIDS, 1.0 / 1200.0, "pyrenees_voids"),
    ] {
        let [ours, theirs] = agreement_with_gdal(dem, cell, name);
        for (what, n) in [
            ("demray's vertices near GDAL's lines", &ours),
            ("GDAL's near demray's", &theirs),
        ] {
            eprintln!(
                "{name}: {what}: {:.4} % of {} within a cell, {:.4} % within a hundredth, the \
                 farthest {:.3} cells",
                100.0 * n.within_a_cell,
                n.vertices,
                100.0 * n.within_a_hundredth,
                n.farthest_cells
            );
            assert!(
                n.within_a_cell >= 0.999,
                "{name}: {what}: only {:.3} % within a cell",
                100.0 * n.within_a_cell
            );
            // Any point of a cell is within a cell of a line through it: a hundredth says
            // the crossings are placed alike.
            assert!(
                n.within_a_hundredth >= 0.999,
                "{name}: {what}: only {:.3} % within a hundredth of a cell",
                100.0 * n.within_a_hundredth
            );
        }
    }
}
