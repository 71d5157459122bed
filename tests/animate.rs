//! `demray animate` and the animation library end to end on the bundled tile: the videos
//! that players read, the frames that remake the same stills, the stages reused between
//! frames, and bad input, a full disk and a cancelled export leaving no file behind.
//!
//! The MP4 checks read the video with `ffprobe` (Debian's `ffmpeg` package), the program
//! players are built on; demray itself does not need it.
#![cfg(all(feature = "cli", feature = "video"))]

use std::path::Path;
use std::process::{Command, Output};
use std::sync::Arc;

use demray::animation::keyframes::{KEYFRAME_FILE_VERSION, KeyframeFile};
use demray::animation::{Animation, ExportError, ExportTarget, Keyframe, export};
use demray::dem::format::{LoadOptions, load_with};
use demray::render::Renderer;
use demray::scene::Scene;
use demray::scene::file::{DemSource, SceneFile};
use demray::{Cancel, Stage};

const DEM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");

fn demray(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_demray"))
        .args(args)
        .output()
        .expect("the demray binary runs")
}

/// A fresh, empty folder for one test, removed when the test ends, passed or failed.
fn folder(test: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("demray-animate-{test}-"))
        .tempdir()
        .unwrap()
}

fn files_in(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .map(|d| {
            d.map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    names.sort();
    names
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn path(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// `demray animate` of the bundled tile to `video` with `flags` (split at spaces).
fn animate(video: &Path, flags: &str) -> Output {
    let mut args = vec!["animate", DEM, "-o", path(video)];
    args.extend(flags.split_whitespace());
    demray(&args)
}

#[test]
#[ignore = "needs ffmpeg (ffprobe)"]
fn an_orbit_of_48_frames_is_an_mp4_that_ffprobe_reads_as_2_s_of_640_x_360_h264() {
    let dir = folder("orbit");
    let video = dir.path().join("orbit.mp4");
    let run = animate(&video, "--orbit 360 --frames 48 --fps 24 --size 640x360");
    assert!(run.status.success(), "{}", stderr(&run));
    let probe = Command::new("ffprobe")
        .args([
            "-v",
            "error",
            "-select_streams",
            "v:0",
            "-count_frames",
            "-show_entries",
            "stream=codec_name,width,height,nb_read_frames,pix_fmt",
            "-show_entries",
            "format=duration",
            "-of",
            "default=nw=1",
        ])
        .arg(&video)
        .output()
        .expect("ffprobe (Debian's ffmpeg package) checks the video");
    let report = String::from_utf8_lossy(&probe.stdout);
    for line in [
        "codec_name=h264",
        "width=640",
        "height=360",
        "pix_fmt=yuv420p",
        "nb_read_frames=48",
        "duration=2.000000",
    ] {
        assert!(report.lines().any(|l| l == line), "{line} in:\n{report}");
    }
    assert_eq!(
        files_in(dir.path()),
        ["orbit.mp4"],
        "no temporary file is left"
    );
}

#[test]
fn a_short_loop_as_an_animated_png_holds_every_frame() {
    let dir = folder("apng");
    let video = dir.path().join("loop.png");
    let run = animate(&video, "--orbit 90 --frames 4 --fps 8 --size 161x91");
    assert!(run.status.success(), "{}", stderr(&run));
    let file = std::fs::File::open(&video).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let control = reader.info().animation_control.unwrap();
    assert_eq!((control.num_frames, control.num_plays), (4, 0));
    assert_eq!((reader.info().width, reader.info().height), (161, 91));
    let mut buffer = vec![0; reader.output_buffer_size().unwrap()];
    let mut frames = 0;
    while reader.next_frame(&mut buffer).is_ok() {
        frames += 1;
    }
    assert_eq!(frames, 4);
}

#[test]
fn the_first_and_last_frames_are_the_keyframes_stills_and_the_middle_one_is_halfway() {
    let dir = folder("frames");
    let dem = bundled_tile();
    let first = Scene {
        light: demray::Light::Sun {
            azimuth: 330.0,
            altitude: 30.0,
        },
        ..small_scene(&dem)
    };
    let second = Scene {
        eye: [
            first.eye[0] + 8000.0,
            first.eye[1] + 3000.0,
            first.eye[2] - 2000.0,
        ],
        target: [2000.0, 1000.0, first.target[2]],
        f: 1.4,
        light: demray::Light::Sun {
            azimuth: 50.0,
            altitude: 40.0,
        },
        ..first.clone()
    };
    let keyframes = KeyframeFile {
        version: KEYFRAME_FILE_VERSION,
        dem: DemSource::file(DEM, None),
        keyframes: [(0.0, first.clone()), (2.0, second.clone())]
            .map(|(time, scene)| Keyframe { time, scene })
            .to_vec(),
    };
    let file = dir.path().join("path.json");
    keyframes.write(&file).unwrap();
    let frames = dir.path().join("frames");
    let run = demray(&[
        "animate",
        "--keyframes",
        path(&file),
        "--frames",
        "5",
        "--frames-dir",
        path(&frames),
    ]);
    assert!(run.status.success(), "{}", stderr(&run));
    let frame = |k: usize| frames.join(format!("frame_{k:05}.png"));
    // `demray render` of a scene file, to compare with a frame byte for byte.
    let still = |scene: &Path, name: &str| {
        let out = dir.path().join(name);
        let render = demray(&["render", "--scene", path(scene), "-o", path(&out)]);
        assert!(render.status.success(), "{}", stderr(&render));
        std::fs::read(out).unwrap()
    };
    // The first and the last frame stand at the keyframes' times: their stills.
    for (k, key) in [(0, &first), (4, &second)] {
        let scene = dir.path().join(format!("key_{k}.json"));
        SceneFile::new(DemSource::file(DEM, None), key.clone())
            .write(&scene, Default::default())
            .unwrap();
        assert!(
            std::fs::read(frame(k)).unwrap() == still(&scene, &format!("key_{k}.png")),
            "frame {k} is not its keyframe's still"
        );
    }
    // Frame 2 of 5 stands halfway, at 1 s. Through two keyframes the eye and the target
    // go straight at constant speed, so they are at the midpoints; f goes linearly, to
    // (1 + 1.4) / 2; the altitude to (30 + 40) / 2; and the azimuth the shorter way from
    // 330 to 50, 80 degrees through north, so halfway it is 330 + 40 = 370, that is 10.
    let sidecar = frames.join("frame_00002.json");
    let middle = SceneFile::read(&sidecar).unwrap().scene;
    let midpoint = |a: [f64; 3], b: [f64; 3]| [0, 1, 2].map(|i| (a[i] + b[i]) / 2.0);
    let near = |got: [f64; 3], want: [f64; 3]| (0..3).all(|i| (got[i] - want[i]).abs() < 1e-6);
    let (eye, target) = (
        midpoint(first.eye, second.eye),
        midpoint(first.target, second.target),
    );
    assert!(near(middle.eye, eye), "eye {:?}, not {eye:?}", middle.eye);
    assert!(
        near(middle.target, target),
        "target {:?}, not {target:?}",
        middle.target
    );
    assert!((middle.f - 1.2).abs() < 1e-9, "f {}", middle.f);
    let demray::Light::Sun { azimuth, altitude } = middle.light else {
        panic!("a sun: {:?}", middle.light)
    };
    let turn = (azimuth - 10.0).rem_euclid(360.0);
    assert!(
        turn.min(360.0 - turn) < 1e-9 && (altitude - 35.0).abs() < 1e-9,
        "sun at {azimuth}, {altitude}"
    );
    // And the frame is the still of that scene.
    assert!(
        std::fs::read(frame(2)).unwrap() == still(&sidecar, "middle.png"),
        "frame 2 differs from the still of its scene"
    );
}

#[test]
fn bad_input_is_refused_naming_the_file_or_the_flag() {
    let dir = folder("bad");
    let video = dir.path().join("out.mp4");
    let keyframes = |name: &str, text: &str| {
        let file = dir.path().join(name);
        std::fs::write(&file, text).unwrap();
        file
    };
    let scene = r#"{ "size": [160, 90] }"#;
    let dem = r#""dem": { "paths": [] }"#;
    let garbage = keyframes("garbage.json", "{ \"version\": 1, \"keyframes\": [");
    let one = keyframes(
        "one.json",
        &format!(
            r#"{{ "version": 1, {dem}, "keyframes": [ {{ "time": 0, "scene": {scene} }} ] }}"#
        ),
    );
    let backwards = keyframes(
        "backwards.json",
        &format!(
            r#"{{ "version": 1, {dem}, "keyframes": [ {{ "time": 2, "scene": {scene} }},
                {{ "time": 1, "scene": {scene} }} ] }}"#
        ),
    );
    let cases: [(Vec<&str>, &[&str]); 6] = [
        (
            vec!["--keyframes", path(&garbage)],
            &["garbage.json", "not a keyframe file"],
        ),
        (
            vec!["--keyframes", path(&one)],
            &["one.json", "at least two keyframes"],
        ),
        (
            vec!["--keyframes", path(&backwards)],
            &["backwards.json", "does not come after"],
        ),
        (
            vec![
                "--when-from",
                "2026-06-21T20:00+02:00",
                "--when-to",
                "2026-06-21T06:00+02:00",
            ],
            &["--when-to", "--when-from", "runs backwards"],
        ),
        (
            vec!["--when-from", "noon", "--when-to", "2026-06-21T06:00+02:00"],
            &["--when-from", "noon"],
        ),
        (
            vec!["--size", "161x90"],
            &["out.mp4", "even width and height"],
        ),
    ];
    for (flags, wanted) in cases {
        let run = animate(&video, &format!("--frames 2 {}", flags.join(" ")));
        let message = stderr(&run);
        assert!(!run.status.success(), "{flags:?} was accepted");
        for want in wanted {
            assert!(
                message.contains(want),
                "{flags:?}: {want:?} not in {message}"
            );
        }
    }
    let names = files_in(dir.path());
    assert!(names.iter().all(|n| n.ends_with(".json")), "{names:?}");
}

#[test]
fn a_full_disk_leaves_no_partial_file() {
    // A file size limit makes writes fail as a full disk does (with SIGXFSZ ignored, which
    // an exec keeps): the video and the frames stop part-way.
    let dir = folder("full");
    let video = dir.path().join("day.mp4");
    let frames = dir.path().join("frames");
    let command = format!(
        "trap '' XFSZ; ulimit -f 24; exec {} animate {DEM} -o {} --frames-dir {} \
         --frames 12 --size 320x180 --sun-from 90,20 --sun-to 270,20",
        env!("CARGO_BIN_EXE_demray"),
        path(&video),
        path(&frames)
    );
    let run = Command::new("bash")
        .args(["-c", &command])
        .output()
        .unwrap();
    let message = stderr(&run);
    assert!(
        !run.status.success(),
        "the export cannot have fitted: {message}"
    );
    assert!(
        message.contains("cannot write") && message.contains(path(dir.path())),
        "{message}"
    );
    assert_eq!(files_in(dir.path()), ["frames"], "{message}");
    assert_eq!(files_in(&frames), Vec::<String>::new());
}

fn bundled_tile() -> Arc<demray::Dem> {
    Arc::new(load_with(Path::new(DEM), &LoadOptions::default()).unwrap())
}

fn small_scene(dem: &demray::Dem) -> Scene {
    Scene {
        size: [160, 90],
        ..Scene::for_dem(dem)
    }
}

#[test]
fn a_cancelled_export_leaves_no_partial_file() {
    let dir = folder("cancel");
    let dem = bundled_tile();
    let animation = Animation::of_scene(small_scene(&dem), 6)
        .unwrap()
        .with_orbit(60.0)
        .unwrap();
    let target = ExportTarget {
        video: Some(dir.path().join("orbit.mp4")),
        frames_dir: Some(dir.path().join("frames")),
        dem: DemSource::file(DEM, None),
        fps: 24.0,
    };
    let cancel = Cancel::new();
    let result = export(
        &mut Renderer::new(dem),
        &animation,
        &target,
        &cancel,
        &mut |progress| {
            if progress.rendered >= 3 {
                cancel.cancel();
            }
        },
    );
    assert!(matches!(result, Err(ExportError::Cancelled)), "{result:?}");
    assert_eq!(files_in(dir.path()), ["frames"]);
    assert_eq!(files_in(&dir.path().join("frames")), Vec::<String>::new());
}

/// Frames of a short orbit into `dir`, cancelled once `cancel_after` frames are rendered.
fn frames_into(dir: &Path, frames: usize, cancel_after: Option<usize>) -> Result<(), ExportError> {
    let dem = bundled_tile();
    let animation = Animation::of_scene(small_scene(&dem), frames)
        .unwrap()
        .with_orbit(60.0)
        .unwrap();
    let target = ExportTarget {
        video: None,
        frames_dir: Some(dir.to_owned()),
        dem: DemSource::file(DEM, None),
        fps: 24.0,
    };
    let cancel = Cancel::new();
    let progress = &mut |p: &demray::animation::ExportProgress| {
        if cancel_after.is_some_and(|k| p.rendered >= k) {
            cancel.cancel();
        }
    };
    export(
        &mut Renderer::new(dem),
        &animation,
        &target,
        &cancel,
        progress,
    )
    .map(|_| ())
}

#[test]
fn a_cancelled_run_leaves_the_earlier_frames_as_they_were() {
    let scratch = folder("earlier-frames");
    let dir = scratch.path().join("frames");
    frames_into(&dir, 4, None).unwrap();
    let earlier: Vec<Vec<u8>> = files_in(&dir)
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    assert_eq!(earlier.len(), 8, "four frames and their scene files");
    let cancelled = frames_into(&dir, 6, Some(2));
    assert!(
        matches!(cancelled, Err(ExportError::Cancelled)),
        "{cancelled:?}"
    );
    let after: Vec<Vec<u8>> = files_in(&dir)
        .iter()
        .map(|f| std::fs::read(dir.join(f)).unwrap())
        .collect();
    assert!(
        after == earlier,
        "the earlier frames are untouched, and nothing was added"
    );
}

#[test]
fn a_shorter_run_replaces_every_earlier_frame() {
    let scratch = folder("shorter-run");
    let dir = scratch.path().join("frames");
    frames_into(&dir, 5, None).unwrap();
    frames_into(&dir, 2, None).unwrap();
    assert_eq!(
        files_in(&dir),
        [
            "frame_00000.json",
            "frame_00000.png",
            "frame_00001.json",
            "frame_00001.png"
        ],
        "no frame of the longer run is left among the new ones"
    );
}

#[test]
fn a_folder_holding_other_files_is_not_a_frames_folder() {
    let dir = folder("not-frames");
    std::fs::write(dir.path().join("notes.txt"), "the user's").unwrap();
    let refused = frames_into(dir.path(), 2, None);
    match refused {
        Err(ExportError::NotAFramesFolder { file, .. }) => assert_eq!(file, "notes.txt"),
        other => panic!("{other:?}"),
    }
    assert_eq!(files_in(dir.path()), ["notes.txt"]);
    assert_eq!(
        std::fs::read_to_string(dir.path().join("notes.txt")).unwrap(),
        "the user's"
    );
}

#[test]
fn a_moving_sun_reuses_the_eye_pass_and_an_orbit_redraws_it_each_frame() {
    let dir = folder("reuse");
    let dem = bundled_tile();
    let mut renderer = Renderer::new(dem.clone());
    let frames = 4;
    let runs = |animation: &Animation, renderer: &mut Renderer, name: &str| {
        let target = ExportTarget {
            video: Some(dir.path().join(name)),
            frames_dir: None,
            dem: DemSource::file(DEM, None),
            fps: 24.0,
        };
        let report = export(renderer, animation, &target, &Cancel::never(), &mut |_| {}).unwrap();
        let ran = |stage| {
            report
                .stages
                .iter()
                .find(|s| s.stage == stage)
                .map_or(0, |s| s.ran)
        };
        (
            ran(Stage::EyePass),
            ran(Stage::Horizon),
            ran(Stage::Shading),
        )
    };
    let still = Animation::of_scene(small_scene(&dem), frames).unwrap();
    let sun = still
        .clone()
        .with_sun(demray::animation::SunMotion::Angles {
            from: [90.0, 20.0],
            to: [270.0, 20.0],
        })
        .unwrap();
    assert_eq!(runs(&sun, &mut renderer, "sun.mp4"), (1, 4, 4));
    let orbit = still.with_orbit(90.0).unwrap();
    // The first orbit frame is the sun animation's first view, lit as it was.
    assert_eq!(runs(&orbit, &mut renderer, "orbit.mp4").0, 3);
}
