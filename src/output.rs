//! Writing results to disk atomically: each file is written to a temporary name beside its
//! target and renamed over it only once complete, so a failed or interrupted write never
//! leaves a partial file where the user expects a finished one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::shade::Image;

/// Why a file could not be written; names the file.
#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {reason}")]
pub struct WriteError {
    pub path: PathBuf,
    pub reason: String,
}

/// Writes `path` through `write` into a temporary file, then renames it into place.
/// On any failure the temporary file is removed and `path` is left as it was.
pub fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut BufWriter<File>) -> Result<(), String>,
) -> Result<(), WriteError> {
    let fail = |reason: String| WriteError {
        path: path.to_owned(),
        reason,
    };
    let mut tmp_name = path
        .file_name()
        .ok_or_else(|| fail("the path names no file".into()))?
        .to_owned();
    tmp_name.push(".partial");
    let tmp = path.with_file_name(tmp_name);
    let result = (|| {
        let file = File::create(&tmp).map_err(|e| e.to_string())?;
        let mut out = BufWriter::new(file);
        write(&mut out)?;
        let file = out.into_inner().map_err(|e| e.error().to_string())?;
        file.sync_all().map_err(|e| e.to_string())?;
        std::fs::rename(&tmp, path).map_err(|e| e.to_string())
    })();
    result.map_err(|reason| {
        let _ = std::fs::remove_file(&tmp);
        fail(reason)
    })
}

/// Writes `image` as a PNG, atomically.
pub fn save_png(image: &Image, path: &Path) -> Result<(), WriteError> {
    use image::ImageEncoder;
    let rgba = image.to_rgba();
    write_atomically(path, |out| {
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
    write_atomically(path, |out| {
        out.write_all(text.as_bytes()).map_err(|e| e.to_string())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_leaves_nothing_behind() {
        let dir = std::env::temp_dir().join(format!("demray-output-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let target = dir.join("still.png");
        let err = write_atomically(&target, |out| {
            out.write_all(b"half a file").unwrap();
            Err("the disk is full".into())
        })
        .unwrap_err();
        assert!(
            err.to_string().contains("still.png") && err.to_string().contains("the disk is full")
        );
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            0,
            "no partial or temporary file remains"
        );
        save_text("{}", &target).unwrap();
        assert_eq!(std::fs::read_to_string(&target).unwrap(), "{}");
        std::fs::remove_dir_all(&dir).unwrap();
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
