//! The files a DEM is opened from: one, or the adjacent tiles of a mosaic, which open as one
//! DEM (dropped together, chosen together in File > Open, or named together on the command
//! line).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::app::file_name;
use demray::scene::file::DemSource;

/// At most this many tiles are named one by one in the window; more are counted.
const NAMED: usize = 4;

/// One or more files, never none.
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
#[serde(transparent)]
pub struct DemFiles(Vec<PathBuf>);

impl DemFiles {
    /// The files, `None` when there are none.
    pub fn new(paths: Vec<PathBuf>) -> Option<DemFiles> {
        (!paths.is_empty()).then_some(DemFiles(paths))
    }

    pub fn one(path: PathBuf) -> DemFiles {
        DemFiles(vec![path])
    }

    pub fn paths(&self) -> &[PathBuf] {
        &self.0
    }

    /// Whether every file is still there.
    pub fn exist(&self) -> bool {
        self.0.iter().all(|p| p.exists())
    }

    /// The files' names for the window: "a.hgt", "a.hgt + b.hgt", "a.hgt + b.hgt + 5 more".
    pub fn name(&self) -> String {
        self.listed(file_name)
    }

    /// As [`DemFiles::name`], with whole paths (the recent files' menu).
    pub fn full_name(&self) -> String {
        self.listed(|p| p.display().to_string())
    }

    fn listed(&self, each: impl Fn(&Path) -> String) -> String {
        let names = |paths: &[PathBuf]| {
            paths
                .iter()
                .map(|p| each(p))
                .collect::<Vec<_>>()
                .join(" + ")
        };
        if self.0.len() <= NAMED {
            names(&self.0)
        } else {
            format!("{} + {} more", names(&self.0[..2]), self.0.len() - 2)
        }
    }

    /// The source a scene file or a command line names these files by.
    pub fn source(&self, heightmap: Option<demray::dem::format::HeightmapScale>) -> DemSource {
        DemSource {
            paths: self.0.clone(),
            heightmap,
        }
    }
}

/// Earlier settings stored one path where these store a list: both read.
impl<'de> Deserialize<'de> for DemFiles {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Stored {
            One(PathBuf),
            Many(Vec<PathBuf>),
        }
        let paths = match Stored::deserialize(deserializer)? {
            Stored::One(path) => vec![path],
            Stored::Many(paths) => paths,
        };
        DemFiles::new(paths).ok_or_else(|| serde::de::Error::custom("no file named"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_path_or_a_list_reads_and_a_list_is_written() {
        let one: DemFiles = serde_json::from_str("\"/a/N42E001.hgt\"").unwrap();
        assert_eq!(one, DemFiles::one("/a/N42E001.hgt".into()));
        let many: DemFiles = serde_json::from_str("[\"a.tif\", \"b.tif\"]").unwrap();
        assert_eq!(many.paths().len(), 2);
        assert_eq!(
            serde_json::to_string(&many).unwrap(),
            "[\"a.tif\",\"b.tif\"]"
        );
        assert!(serde_json::from_str::<DemFiles>("[]").is_err());
    }

    #[test]
    fn names_list_a_few_tiles_and_count_the_rest() {
        let files = |n: usize| {
            DemFiles::new(
                (0..n)
                    .map(|k| PathBuf::from(format!("/d/t{k}.hgt")))
                    .collect(),
            )
            .unwrap()
        };
        assert_eq!(files(1).name(), "t0.hgt");
        assert_eq!(files(4).name(), "t0.hgt + t1.hgt + t2.hgt + t3.hgt");
        assert_eq!(files(6).name(), "t0.hgt + t1.hgt + 4 more");
    }
}
