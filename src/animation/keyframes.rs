//! The keyframe file: scenes in the sidecar's schema, each with a time in seconds.
//!
//! ```json
//! { "version": 1, "dem": { ... }, "keyframes": [ { "time": 0, "scene": { ... } }, ... ] }
//! ```
//!
//! `dem` is the scene file's DEM source and `scene` its scene ([`crate::scene::file`]), so
//! that any exported still's sidecar gives a keyframe by adding a time. A scene's missing
//! settings take their defaults, and a relative DEM path is taken from the file's folder, as
//! in a scene file. Reading checks the JSON, the version and that there are two keyframes or
//! more; [`super::Animation::through`] checks the times and sizes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::timeline::Keyframe;
use crate::scene::file::DemSource;
use crate::support::output::{WriteError, save_text};

/// The version this program writes and the newest it reads.
pub const KEYFRAME_FILE_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeyframeFile {
    pub version: u32,
    /// The DEM the keyframes were made on.
    pub dem: DemSource,
    pub keyframes: Vec<Keyframe>,
}

/// Why a keyframe file cannot be used; names the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct KeyframeFileError {
    pub path: PathBuf,
    pub reason: String,
}

impl KeyframeFile {
    pub fn read(path: &Path) -> Result<KeyframeFile, KeyframeFileError> {
        let fail = |reason: String| KeyframeFileError {
            path: path.to_owned(),
            reason,
        };
        let text = std::fs::read_to_string(path).map_err(|e| fail(e.to_string()))?;
        let malformed = |e: serde_json::Error| fail(format!("not a keyframe file: {e}"));
        let json: serde_json::Value = serde_json::from_str(&text).map_err(malformed)?;
        // The version first, so that a newer file is named as such rather than as malformed.
        if let Some(version) = json["version"].as_u64()
            && version > KEYFRAME_FILE_VERSION as u64
        {
            return Err(fail(format!(
                "version {version} is newer than this program reads ({KEYFRAME_FILE_VERSION})"
            )));
        }
        let mut file: KeyframeFile = serde_json::from_value(json).map_err(malformed)?;
        if file.keyframes.len() < 2 {
            return Err(fail(format!(
                "an animation needs at least two keyframes, the file has {}",
                file.keyframes.len()
            )));
        }
        let folder = path.parent().unwrap_or(Path::new(""));
        for dem in &mut file.dem.paths {
            if dem.is_relative() {
                *dem = folder.join(&*dem);
            }
        }
        Ok(file)
    }

    /// Writes the file as pretty JSON, atomically.
    pub fn write(&self, path: &Path) -> Result<(), WriteError> {
        let text = serde_json::to_string_pretty(self).expect("keyframes are plain data");
        save_text(&text, path)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    /// An empty folder, removed when the test ends, passed or failed.
    fn folder() -> tempfile::TempDir {
        tempfile::Builder::new()
            .prefix("demray-keyframes-")
            .tempdir()
            .unwrap()
    }

    #[test]
    fn a_written_file_reads_back_the_same() {
        let dir = folder();
        let file = KeyframeFile {
            version: KEYFRAME_FILE_VERSION,
            dem: DemSource::file(dir.path().join("a.hgt"), None),
            keyframes: vec![
                Keyframe {
                    time: 0.0,
                    scene: Scene::default(),
                },
                Keyframe {
                    time: 1.5,
                    scene: Scene {
                        f: 0.1 + 0.2,
                        ..Scene::default()
                    },
                },
            ],
        };
        let path = dir.path().join("roundtrip.json");
        file.write(&path).unwrap();
        assert_eq!(KeyframeFile::read(&path).unwrap(), file);
    }

    #[test]
    fn bad_files_are_refused_with_their_name() {
        let cases = [
            ("garbage.json", "{ not json", "not a keyframe file"),
            (
                "one.json",
                r#"{ "version": 1, "dem": { "paths": ["a.hgt"] },
                     "keyframes": [ { "time": 0, "scene": {} } ] }"#,
                "at least two keyframes",
            ),
            (
                "future.json",
                r#"{ "version": 9, "keyframes": [] }"#,
                "newer than this program",
            ),
        ];
        let dir = folder();
        for (name, text, reason) in cases {
            let path = dir.path().join(name);
            std::fs::write(&path, text).unwrap();
            let message = KeyframeFile::read(&path).unwrap_err().to_string();
            assert!(
                message.contains(name) && message.contains(reason),
                "{message}"
            );
        }
    }
}
