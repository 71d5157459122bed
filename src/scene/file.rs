//! The scene file: a still's settings and the DEM they apply to, in JSON. The viewer's
//! export writes one beside each PNG (with the image's name, its command line and its
//! statistics added for the reader), `demray render --save-scene` writes one, and
//! `demray render --scene` reads either.
//!
//! Rules: `version` says which schema wrote the file; a file from a newer schema is refused
//! rather than half read. Fields a reader does not know (the sidecar's extras) are ignored,
//! and a scene field the file lacks takes its default, so files from older versions load.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::Scene;
use crate::dem::format::{HeightmapScale, LoadOptions, load_mosaic};
use crate::dem::{Dem, DemError};
use crate::support::output::{Staged, WriteError, stage_text};

/// The schema this build writes and the newest it reads.
pub const SCENE_FILE_VERSION: u32 = 1;

/// Where a scene's terrain comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DemSource {
    /// The DEM's files: one, or the tiles of a mosaic.
    pub paths: Vec<PathBuf>,
    /// The scale the files were read at, for files that carry none of their own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heightmap: Option<HeightmapScale>,
}

impl DemSource {
    /// One file, read at `heightmap` if it needs a scale.
    pub fn file(path: impl Into<PathBuf>, heightmap: Option<HeightmapScale>) -> DemSource {
        DemSource {
            paths: vec![path.into()],
            heightmap,
        }
    }

    /// The options that read these files as they were read when the scene was made.
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions {
            heightmap: self.heightmap.unwrap_or_default(),
            ..LoadOptions::default()
        }
    }

    /// Reads the DEM: one file, or the tiles of a mosaic as one grid.
    pub fn load(&self) -> Result<Dem, DemError> {
        load_mosaic(&self.paths, &self.load_options())
    }

    /// The source as a scene file stores it: absolute paths, so that the file renders the
    /// same from any folder.
    pub fn absolute(&self) -> DemSource {
        DemSource {
            paths: self
                .paths
                .iter()
                .map(|p| std::path::absolute(p).unwrap_or_else(|_| p.clone()))
                .collect(),
            heightmap: self.heightmap,
        }
    }
}

/// A scene and its DEM, as stored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneFile {
    pub version: u32,
    pub dem: DemSource,
    pub scene: Scene,
}

/// Why a scene file could not be read. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum SceneFileError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: not a demray scene file: {reason}")]
    Malformed { path: PathBuf, reason: String },
    #[error(
        "{path}: written by a newer demray (scene file version {version}; this one reads up to \
         {SCENE_FILE_VERSION})"
    )]
    Newer { path: PathBuf, version: u32 },
    #[error(
        "{path} exists and is not a scene file demray wrote ({reason}): it is left as it is; \
         choose another name"
    )]
    NotOurs { path: PathBuf, reason: String },
    #[error(transparent)]
    Write(#[from] WriteError),
}

impl SceneFile {
    pub fn new(dem: DemSource, scene: Scene) -> SceneFile {
        SceneFile {
            version: SCENE_FILE_VERSION,
            dem,
            scene,
        }
    }

    /// Reads a scene file or an export's sidecar. A relative path (the DEM's, a ramp
    /// file's, a drape's) is taken from the scene file's folder.
    pub fn read(path: &Path) -> Result<SceneFile, SceneFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneFileError::Io {
            path: path.to_owned(),
            source,
        })?;
        let mut file = SceneFile::parse(path, &text)?;
        let folder = path.parent().unwrap_or(Path::new(""));
        for dem in &mut file.dem.paths {
            if dem.is_relative() {
                *dem = folder.join(&*dem);
            }
        }
        let scene = &mut file.scene;
        if let Some(drape) = scene.drape.as_mut().filter(|p| p.is_relative()) {
            *drape = folder.join(&*drape);
        }
        if !crate::look::ramp::PRESETS.contains(&scene.ramp.as_str())
            && Path::new(&scene.ramp).is_relative()
        {
            scene.ramp = folder.join(&scene.ramp).display().to_string();
        }
        Ok(file)
    }

    /// Parses the text of a scene file; `path` names it in messages.
    pub fn parse(path: &Path, text: &str) -> Result<SceneFile, SceneFileError> {
        let malformed = |reason: String| SceneFileError::Malformed {
            path: path.to_owned(),
            reason,
        };
        // The version first, so that a newer file is named as such rather than as malformed.
        #[derive(Deserialize)]
        struct Versioned {
            version: Option<u32>,
        }
        let versioned: Versioned =
            serde_json::from_str(text).map_err(|e| malformed(e.to_string()))?;
        match versioned.version {
            None => return Err(malformed("it has no \"version\" field".into())),
            Some(version) if version > SCENE_FILE_VERSION => {
                return Err(SceneFileError::Newer {
                    path: path.to_owned(),
                    version,
                });
            }
            Some(_) => {}
        }
        let file: SceneFile = serde_json::from_str(text).map_err(|e| malformed(e.to_string()))?;
        if file.dem.paths.is_empty() {
            return Err(malformed("\"dem\" names no file".into()));
        }
        Ok(file)
    }

    /// The file's JSON: this struct's fields, then `extra`'s (an export's image name, command
    /// line and statistics).
    pub fn to_json(&self, extra: serde_json::Map<String, serde_json::Value>) -> serde_json::Value {
        let mut value = serde_json::to_value(self).unwrap_or_default();
        if let serde_json::Value::Object(fields) = &mut value {
            fields.extend(extra);
        }
        value
    }

    /// Writes the file atomically (a temporary name, then a rename).
    pub fn write(
        &self,
        path: &Path,
        extra: serde_json::Map<String, serde_json::Value>,
    ) -> Result<(), SceneFileError> {
        Ok(self.stage(path, extra)?.commit()?)
    }

    /// Writes the file beside `path`, to be committed with the still it goes with.
    pub fn stage(
        &self,
        path: &Path,
        extra: serde_json::Map<String, serde_json::Value>,
    ) -> Result<Staged, SceneFileError> {
        let text = serde_json::to_string_pretty(&self.to_json(extra)).unwrap_or_default();
        Ok(stage_text(&(text + "\n"), path)?)
    }

    /// Whether a sidecar may be written at `path`: nothing is there, or a scene file that
    /// demray wrote (of any version). Any other file of that name is the user's, and kept.
    pub fn may_replace(path: &Path) -> Result<(), SceneFileError> {
        /// Larger than any scene file, so not read to find out.
        const LARGEST: u64 = 16 << 20;
        let not_ours = |reason: String| SceneFileError::NotOurs {
            path: path.to_owned(),
            reason,
        };
        let io = |source| SceneFileError::Io {
            path: path.to_owned(),
            source,
        };
        match std::fs::metadata(path) {
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
            Err(e) => return Err(io(e)),
            Ok(m) if !m.is_file() => return Err(not_ours("it is not a plain file".into())),
            Ok(m) if m.len() > LARGEST => return Err(not_ours(format!("{} bytes", m.len()))),
            Ok(_) => {}
        }
        let text = std::fs::read_to_string(path).map_err(io)?;
        match SceneFile::parse(path, &text) {
            Ok(_) | Err(SceneFileError::Newer { .. }) => Ok(()),
            Err(SceneFileError::Malformed { reason, .. }) => Err(not_ours(reason)),
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Light;
    use proptest::prelude::*;

    fn source() -> DemSource {
        DemSource::file(
            "/data/a.png",
            Some(HeightmapScale {
                metres_per_unit: 0.1,
                metres_per_sample: 160.0,
            }),
        )
    }

    proptest! {
        #[test]
        fn a_scene_survives_its_file(scene in crate::scene::arbitrary_scene()) {
            let file = SceneFile::new(source(), scene);
            let text = serde_json::to_string_pretty(&file.to_json(Default::default())).unwrap();
            let back = SceneFile::parse(Path::new("s.json"), &text).unwrap();
            prop_assert_eq!(back, file);
        }
    }

    #[test]
    fn bad_files_are_named_and_explained() {
        let path = Path::new("still.json");
        let err = |text: &str| SceneFile::parse(path, text).unwrap_err().to_string();
        assert!(err("{").starts_with("still.json: not a demray scene file"));
        assert!(err("{\"scene\": {}}").contains("no \"version\" field"));
        assert!(err("{\"version\": 7}").contains("newer demray (scene file version 7"));
        assert!(
            err(r#"{"version": 1, "dem": {"paths": []}, "scene": {}}"#).contains("names no file")
        );
        assert!(
            err(r#"{"version": 1, "dem": {"paths": ["a.hgt"]}, "scene": {"f": "far"}}"#)
                .contains("invalid type")
        );
    }

    #[test]
    fn a_scene_field_the_file_lacks_takes_its_default() {
        let text = r#"{"version": 1, "dem": {"paths": ["a.hgt"]},
                       "scene": {"light": {"sun": {"azimuth": 100.0, "altitude": 30.0}}},
                       "command_line": "ignored"}"#;
        let file = SceneFile::parse(Path::new("s.json"), text).unwrap();
        assert_eq!(
            file.scene,
            Scene {
                light: Light::Sun {
                    azimuth: 100.0,
                    altitude: 30.0
                },
                ..Scene::default()
            }
        );
        // A plate or base given in part takes the rest of its defaults.
        let text = r#"{"version": 1, "dem": {"paths": ["a.hgt"]},
                       "scene": {"plate": {"legend": true}, "base": {"depth": 250.0}}}"#;
        let scene = SceneFile::parse(Path::new("s.json"), text).unwrap().scene;
        let mut expected = Scene::default();
        expected.plate.legend = true;
        expected.base.depth = Some(250.0);
        assert_eq!(scene, expected);
    }
}
