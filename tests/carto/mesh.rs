//! `demray mesh`: the STL is a closed solid (every side of a triangle a side of exactly one
//! other, run the other way) of the size asked, the surface's triangle count falls as its
//! error bound loosens while every sample stays within it, and the glb holds the textured
//! surface and the base. Referees nobody here wrote, when their tools are installed:
//! trimesh (PyPI) finds the STL watertight and of the size asked, Khronos's glTF-Validator
//! (npm) finds no error in the glb.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;

use demray::carto::solid::{SolidSettings, solid};
use demray::dem::format::load;

use super::{SAN_GABRIEL, demray_ok, scratch};

/// The block `demray mesh` makes of the San Gabriel crop, 120 mm across, its heights times
/// 1.5, 4 mm of base, to `path`.
fn mesh_san_gabriel(path: &Path) {
    demray_ok(&[
        "mesh",
        SAN_GABRIEL,
        "-o",
        path.to_str().unwrap(),
        "--size-mm",
        "120",
        "--exaggeration",
        "1.5",
        "--base-mm",
        "4",
        "--max-error-m",
        "5",
    ]);
}

/// The size asked of [`mesh_san_gabriel`]'s block in millimetres: 599 x 399 cells of 30 m
/// with the longer side 120 mm, 4 mm below 1481 m of relief times 1.5.
fn asked_extent() -> [f64; 3] {
    let mm_per_metre = 120.0 / (599.0 * 30.0);
    [
        120.0,
        399.0 * 30.0 * mm_per_metre,
        4.0 + (2014.0 - 533.0) * 1.5 * mm_per_metre,
    ]
}

#[test]
fn the_stl_is_a_closed_solid_of_the_size_asked() {
    let dir = scratch();
    let path = dir.path().join("closed.stl");
    mesh_san_gabriel(&path);
    let mut file = std::fs::File::open(&path).unwrap();
    // Corners that are one point in the file are one vertex here (stl_io merges them).
    let mesh = stl_io::read_stl(&mut file).unwrap();
    let mut sides: HashMap<(usize, usize), usize> = HashMap::new();
    for face in &mesh.faces {
        let v = face.vertices;
        for k in 0..3 {
            *sides.entry((v[k], v[(k + 1) % 3])).or_default() += 1;
        }
    }
    for (&(p, q), &n) in &sides {
        assert_eq!(n, 1, "side {p}-{q} is run twice the same way");
        assert_eq!(sides.get(&(q, p)), Some(&1), "side {p}-{q} has one face");
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for v in &mesh.vertices {
        for k in 0..3 {
            (lo[k], hi[k]) = (lo[k].min(f64::from(v.0[k])), hi[k].max(f64::from(v.0[k])));
        }
    }
    assert_eq!(lo, [0.0; 3]);
    for (k, asked) in asked_extent().into_iter().enumerate() {
        let got = hi[k] - lo[k];
        assert!(
            (got - asked).abs() <= 0.005 * asked,
            "axis {k}: {got} mm, asked {asked}"
        );
    }
    eprintln!(
        "{} faces, {} vertices, {:?} mm",
        mesh.faces.len(),
        mesh.vertices.len(),
        hi
    );
}

#[test]
fn a_looser_bound_takes_fewer_triangles_and_every_sample_stays_within_it() {
    let dem = load(Path::new(SAN_GABRIEL)).unwrap();
    let mut last = usize::MAX;
    for bound in [0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0] {
        let settings = SolidSettings {
            max_error_m: bound,
            ..SolidSettings::default()
        };
        let block = solid(&dem, &settings).unwrap();
        let triangles = block.tin.triangles.len();
        eprintln!(
            "bound {bound} m: {triangles} surface triangles ({:.2} % of the grid's {}), \
             farthest sample {:.3} m",
            100.0 * triangles as f64 / (2.0 * 599.0 * 399.0),
            2 * 599 * 399,
            block.tin.max_error_m
        );
        assert!(block.tin.max_error_m <= bound);
        assert!(
            triangles < last,
            "{bound} m takes {triangles}, no fewer than {last}"
        );
        last = triangles;
    }
}

/// The JSON chunk of a glb and its binary chunk, the header checked.
fn glb_chunks(bytes: &[u8]) -> (serde_json::Value, &[u8]) {
    let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
    assert_eq!(&bytes[0..4], b"glTF");
    assert_eq!(word(4), 2, "glTF 2");
    assert_eq!(word(8), bytes.len(), "the header's length is the file's");
    let json_length = word(12);
    assert_eq!(&bytes[16..20], b"JSON");
    let json = serde_json::from_slice(&bytes[20..20 + json_length]).unwrap();
    let bin = 20 + json_length;
    assert_eq!(&bytes[bin + 4..bin + 8], b"BIN\0");
    (json, &bytes[bin + 8..bin + 8 + word(bin)])
}

#[test]
fn the_glb_holds_the_textured_surface_and_the_base() {
    let dir = scratch();
    let path = dir.path().join("terrain.glb");
    mesh_san_gabriel(&path);
    let bytes = std::fs::read(&path).unwrap();
    let (json, bin) = glb_chunks(&bytes);
    let primitives = json["meshes"][0]["primitives"].as_array().unwrap();
    assert_eq!(primitives.len(), 2, "the surface and the base");
    let surface = &primitives[0]["attributes"];
    for attribute in ["POSITION", "NORMAL", "TEXCOORD_0"] {
        assert!(surface[attribute].is_u64(), "the surface lacks {attribute}");
    }
    // The texture is the hillshade, a pixel a sample.
    let view = &json["bufferViews"][json["images"][0]["bufferView"].as_u64().unwrap() as usize];
    let at = view["byteOffset"].as_u64().unwrap() as usize;
    let png = &bin[at..at + view["byteLength"].as_u64().unwrap() as usize];
    let texture = image::load_from_memory(png).unwrap();
    assert_eq!((texture.width(), texture.height()), (600, 400));
    // Positions in metres, a thousandth of the STL's millimetres, about the centre.
    let position = &json["accessors"][surface["POSITION"].as_u64().unwrap() as usize];
    let (min, max) = (&position["min"], &position["max"]);
    let [across, down, up] = asked_extent();
    let size = |k: usize| max[k].as_f64().unwrap() - min[k].as_f64().unwrap();
    assert!((size(0) - across / 1000.0).abs() < 1e-6, "{}", size(0));
    assert!((size(2) - down / 1000.0).abs() < 1e-6, "{}", size(2));
    assert!(max[1].as_f64().unwrap() <= up / 1000.0 + 1e-6);
}

/// What a referee's script prints as JSON about `file`: `program` runs `script` with
/// `args` and the file after them. A referee that is missing or fails fails the test, as in
/// CI, rather than passing untested; `install` says how to get it.
fn referee_report(program: &str, script: &[&str], file: &Path, install: &str) -> serde_json::Value {
    let out = Command::new(program)
        .args(script)
        .arg(file)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {program}: {e} ({install})"));
    assert!(
        out.status.success(),
        "{program}: {} ({install})",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("the referee's JSON")
}

#[test]
#[ignore = "needs trimesh (PyPI)"]
fn trimesh_finds_the_stl_watertight_and_of_the_size_asked() {
    let dir = scratch();
    let path = dir.path().join("trimesh.stl");
    mesh_san_gabriel(&path);
    let python = std::env::var("DEMRAY_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = "import json, sys, trimesh\n\
                  m = trimesh.load(sys.argv[1])\n\
                  print(json.dumps({'watertight': bool(m.is_watertight), \
                  'winding': bool(m.is_winding_consistent), 'volume': float(m.volume), \
                  'extents': [float(e) for e in m.extents]}))";
    let install = "pip install trimesh, or set DEMRAY_PYTHON to a python that has it";
    let report = referee_report(&python, &["-c", script], &path, install);
    eprintln!("trimesh: {report}");
    assert_eq!(report["watertight"], true);
    assert_eq!(report["winding"], true);
    assert!(report["volume"].as_f64().unwrap() > 0.0, "faces point out");
    for (k, asked) in asked_extent().into_iter().enumerate() {
        let got = report["extents"][k].as_f64().unwrap();
        assert!(
            (got - asked).abs() <= 0.005 * asked,
            "axis {k}: {got} mm, asked {asked}"
        );
    }
}

#[test]
#[ignore = "needs gltf-validator (npm)"]
fn the_khronos_validator_finds_no_error_in_the_glb() {
    let dir = scratch();
    let path = dir.path().join("validated.glb");
    mesh_san_gabriel(&path);
    // The package's folder, as `npm install gltf-validator` leaves it under node_modules.
    let validator =
        std::env::var("DEMRAY_GLTF_VALIDATOR").unwrap_or_else(|_| "gltf-validator".into());
    let script = "const v = require(process.argv[1]);\n\
                  const bytes = new Uint8Array(require('fs').readFileSync(process.argv[2]));\n\
                  v.validateBytes(bytes).then(r => console.log(JSON.stringify(r.issues)),\n\
                  e => { console.error(e); process.exit(1); });";
    let install = "npm install gltf-validator, and set DEMRAY_GLTF_VALIDATOR to its folder";
    let issues = referee_report("node", &["-e", script, &validator], &path, install);
    eprintln!(
        "gltf-validator: {} errors, {} warnings, {} infos, {} hints: {}",
        issues["numErrors"],
        issues["numWarnings"],
        issues["numInfos"],
        issues["numHints"],
        issues["messages"]
    );
    assert_eq!(issues["numErrors"], 0, "{}", issues["messages"]);
}
