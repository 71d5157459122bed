//! The keyframe file: scenes in the sidecar's schema, each with a time in seconds.
//!
//! ```json
//! { "version": 1, "dem": { ... }, "keyframes": [ { "time": 0, "scene": { ... } }, ... ] }
//! ```
//!
//! `dem` is the sidecar's DEM source and `scene` the sidecar's scene, so that any exported
//! still's sidecar gives a keyframe by adding a time. A scene's missing settings take their
//! defaults, as in the sidecar. Reading checks the JSON, the version and that there are two
//! keyframes or more; [`super::Animation::through`] checks the times and sizes.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::timeline::Keyframe;
use crate::output::{WriteError, save_text};

/// The version this program writes and the newest it reads.
pub const KEYFRAME_FILE_VERSION: u32 = 1;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KeyframeFile {
    pub version: u32,
    /// The DEM the keyframes were made on, as the sidecar gives it.
    #[serde(default)]
    pub dem: Option<serde_json::Value>,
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
        let file: KeyframeFile =
            serde_json::from_str(&text).map_err(|e| fail(format!("not a keyframe file: {e}")))?;
        if file.version > KEYFRAME_FILE_VERSION {
            return Err(fail(format!(
                "version {} is newer than this program reads ({KEYFRAME_FILE_VERSION})",
                file.version
            )));
        }
        if file.keyframes.len() < 2 {
            return Err(fail(format!(
                "an animation needs at least two keyframes, the file has {}",
                file.keyframes.len()
            )));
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

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("demray-keyframes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn a_written_file_reads_back_the_same() {
        let file = KeyframeFile {
            version: KEYFRAME_FILE_VERSION,
            dem: None,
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
        let path = temp("roundtrip.json");
        file.write(&path).unwrap();
        assert_eq!(KeyframeFile::read(&path).unwrap(), file);
    }

    #[test]
    fn bad_files_are_refused_with_their_name() {
        let cases = [
            ("garbage.json", "{ not json", "not a keyframe file"),
            (
                "one.json",
                r#"{ "version": 1, "keyframes": [ { "time": 0, "scene": {} } ] }"#,
                "at least two keyframes",
            ),
            (
                "future.json",
                r#"{ "version": 9, "keyframes": [] }"#,
                "newer than this program",
            ),
        ];
        for (name, text, reason) in cases {
            let path = temp(name);
            std::fs::write(&path, text).unwrap();
            let message = KeyframeFile::read(&path).unwrap_err().to_string();
            assert!(
                message.contains(name) && message.contains(reason),
                "{message}"
            );
        }
    }
}
