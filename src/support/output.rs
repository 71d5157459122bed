//! Writing results to disk atomically: each file is written to a temporary name beside its
//! target and renamed over it only once complete, so a failed or interrupted write never
//! leaves a partial file where the user expects a finished one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use crate::pipeline::shade::Image;

/// Why a file could not be written; names the file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {reason}")]
pub struct WriteError {
    pub path: PathBuf,
    pub reason: String,
}

impl WriteError {
    pub fn new(path: &Path, reason: impl ToString) -> WriteError {
        WriteError {
            path: path.to_owned(),
            reason: reason.to_string(),
        }
    }
}

/// A file written in full and synced under a temporary name beside its target, not yet in
/// place. [`Staged::commit`] renames it over the target; dropped uncommitted, it is removed,
/// so a file that existed is replaced only once its replacement is whole.
#[must_use = "a staged file is removed unless committed"]
pub struct Staged {
    temporary: PathBuf,
    path: PathBuf,
    committed: bool,
}

/// Temporary names are unique within the process, so that two writers of one name (an
/// export beside a render) never write into each other's file.
static STAGED: AtomicUsize = AtomicUsize::new(0);

/// Writes `path`'s new content through `write` into a temporary file beside it and syncs it
/// to disk; `path` itself is untouched until [`Staged::commit`].
pub fn stage(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), String>,
) -> Result<Staged, WriteError> {
    let mut name = path
        .file_name()
        .ok_or_else(|| WriteError::new(path, "the path names no file"))?
        .to_owned();
    let n = STAGED.fetch_add(1, Ordering::Relaxed);
    name.push(format!(".{}-{n}.partial", std::process::id()));
    let staged = Staged {
        temporary: path.with_file_name(name),
        path: path.to_owned(),
        committed: false,
    };
    let written = (|| {
        let file = File::create(&staged.temporary).map_err(|e| e.to_string())?;
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        let file = out.into_inner().map_err(|e| e.error().to_string())?;
        file.sync_all().map_err(|e| e.to_string())
    })();
    written.map_err(|reason| WriteError::new(path, reason))?;
    Ok(staged)
}

impl Staged {
    /// The file this one replaces once committed.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the file into place, and syncs its folder so that the rename itself lasts.
    pub fn commit(mut self) -> Result<(), WriteError> {
        std::fs::rename(&self.temporary, &self.path).map_err(|e| WriteError::new(&self.path, e))?;
        self.committed = true;
        let folder = match self.path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        // A folder that cannot be opened for syncing (some file systems) still has the file.
        if let Ok(folder) = File::open(folder) {
            let _ = folder.sync_all();
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_file(&self.temporary);
        }
    }
}

/// Puts files that belong together in place (a still and its scene file): all of them are
/// written before any is renamed, so a failure of one leaves every old file as it was.
pub fn commit_together(files: Vec<Staged>) -> Result<(), WriteError> {
    files.into_iter().try_for_each(Staged::commit)
}

/// Writes `path` through `write` into a temporary file, then renames it into place.
/// On any failure the temporary file is removed and `path` is left as it was.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), String>,
) -> Result<(), WriteError> {
    stage(path, write)?.commit()
}

/// Writes `image` as a PNG, atomically.
pub fn save_png(image: &Image, path: &Path) -> Result<(), WriteError> {
    stage_png(image, path)?.commit()
}

/// Writes `image` as a PNG beside `path`, to be committed with the files that go with it.
pub fn stage_png(image: &Image, path: &Path) -> Result<Staged, WriteError> {
    use image::ImageEncoder;
    let rgba = image.to_rgba();
    stage(path, |out| {
        image::codecs::png::PngEncoder::new(out)
            .write_image(
                &rgba,
                image.width,
                image.height,
                image::ExtendedColorType::Rgba8,
            )
            .map_err(|e| e.to_string())
    })
}

/// Writes `text` to `path`, atomically.
pub fn save_text(text: &str, path: &Path) -> Result<(), WriteError> {
    stage_text(text, path)?.commit()
}

/// Writes `text` beside `path`, to be committed with the files that go with it.
pub fn stage_text(text: &str, path: &Path) -> Result<Staged, WriteError> {
    stage(path, |out| {
        out.write_all(text.as_bytes()).map_err(|e| e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An empty folder, removed when the test ends, passed or failed.
    fn folder(prefix: &str) -> tempfile::TempDir {
        tempfile::Builder::new().prefix(prefix).tempdir().unwrap()
    }

    #[test]
    fn a_failed_write_leaves_nothing_behind() {
        let dir = folder("demray-output-");
        let target = dir.path().join("still.png");
        let err = write_atomically(&target, |out| {
            out.write_all(b"half a file").unwrap();
            Err("the disk is full".into())
        })
        .unwrap_err();
        assert!(
            err.to_string().contains("still.png") && err.to_string().contains("the disk is full")
        );
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            0,
            "no partial or temporary file remains"
        );
        save_text("{}", &target).unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "{}");
    }

    #[test]
    fn files_that_belong_together_replace_the_old_ones_only_once_all_are_written() {
        let dir = folder("demray-together-");
        let (png, json) = (dir.path().join("still.png"), dir.path().join("still.json"));
        std::fs::write(&png, "old picture").unwrap();
        std::fs::write(&json, "old settings").unwrap();
        let picture = stage_text("new picture", &png).unwrap();
        assert_eq!(std::fs::read_to_string(&png).unwrap(), "old picture");
        let failed = stage(&json, |_| Err("the disk is full".into()));
        assert!(failed.is_err());
        drop(picture); // the caller gives up: nothing was replaced
        assert_eq!(std::fs::read_to_string(&png).unwrap(), "old picture");
        assert_eq!(std::fs::read_to_string(&json).unwrap(), "old settings");
        let names = |d: &Path| std::fs::read_dir(d).unwrap().count();
        assert_eq!(names(dir.path()), 2, "no temporary file remains");
        commit_together(vec![
            stage_text("new picture", &png).unwrap(),
            stage_text("new settings", &json).unwrap(),
        ])
        .unwrap();
        assert_eq!(std::fs::read_to_string(&png).unwrap(), "new picture");
        assert_eq!(std::fs::read_to_string(&json).unwrap(), "new settings");
        assert_eq!(names(dir.path()), 2);
    }

    #[test]
    fn a_missing_folder_is_reported_with_the_path() {
        let target = Path::new("/nonexistent-folder-for-demray/still.png");
        let image = Image {
            width: 1,
            height: 1,
            pixels: vec![[0, 0, 0, 255]],
        };
        let err = save_png(&image, target).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("cannot write /nonexistent-folder-for-demray/still.png")
        );
    }
}
