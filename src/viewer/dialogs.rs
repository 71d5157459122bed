//! File dialogs that never hold up the UI: each runs rfd's asynchronous dialog to its end on
//! a thread of its own, and the app picks the answer up on a later frame.

use std::path::PathBuf;
use std::sync::mpsc::{Receiver, TryRecvError, channel};

use eframe::egui;

/// A dialog open on its own thread.
pub struct PendingDialog<T> {
    answer: Receiver<Option<T>>,
}

impl<T: Send + 'static> PendingDialog<T> {
    fn spawn(
        dialog: impl Future<Output = Option<T>> + Send + 'static,
        wake: &egui::Context,
    ) -> PendingDialog<T> {
        let (tx, answer) = channel();
        let wake = wake.clone();
        std::thread::spawn(move || {
            let _ = tx.send(pollster::block_on(dialog));
            wake.request_repaint();
        });
        PendingDialog { answer }
    }

    /// `Some(choice)` once the dialog has closed (`Some(None)`: cancelled), None while it is
    /// open.
    pub fn answer(&self) -> Option<Option<T>> {
        match self.answer.try_recv() {
            Ok(choice) => Some(choice),
            Err(TryRecvError::Empty) => None,
            // The dialog's thread ended without an answer: as if cancelled.
            Err(TryRecvError::Disconnected) => Some(None),
        }
    }
}

impl PendingDialog<Vec<PathBuf>> {
    /// File > Open: one DEM file, or the tiles of a mosaic.
    pub fn open_dems(wake: &egui::Context) -> Self {
        let dialog = rfd::AsyncFileDialog::new()
            .add_filter("DEM", &["hgt", "png", "tif", "tiff", "asc"])
            .add_filter("All files", &["*"])
            .pick_files();
        PendingDialog::spawn(
            async move {
                let files = dialog.await?;
                Some(files.iter().map(|f| f.path().to_owned()).collect())
            },
            wake,
        )
    }
}

impl PendingDialog<PathBuf> {
    /// One file to open, of the kind `what` names, with its extensions.
    fn open_file(wake: &egui::Context, what: &str, extensions: &[&str]) -> Self {
        let dialog = rfd::AsyncFileDialog::new()
            .add_filter(what, extensions)
            .add_filter("All files", &["*"])
            .pick_file();
        PendingDialog::spawn(async move { Some(dialog.await?.path().to_owned()) }, wake)
    }

    /// The ramp picker's "File…": a `gdaldem color-relief` colour file.
    pub fn open_ramp(wake: &egui::Context) -> Self {
        PendingDialog::open_file(wake, "Colour file", &["txt", "clr", "csv"])
    }

    /// The drape's Choose button: a georeferenced image.
    pub fn open_drape(wake: &egui::Context) -> Self {
        PendingDialog::open_file(wake, "Image", &["tif", "tiff", "png", "jpg", "jpeg"])
    }

    /// The Overlays group's "Add file…": a vector file.
    pub fn open_overlay(wake: &egui::Context) -> Self {
        PendingDialog::open_file(wake, "Vector file", &demray::carto::vector::EXTENSIONS)
    }

    /// The export's Browse button.
    pub fn save_png(wake: &egui::Context) -> Self {
        let dialog = rfd::AsyncFileDialog::new()
            .add_filter("PNG", &["png"])
            .set_file_name("demray.png")
            .save_file();
        PendingDialog::spawn(async move { Some(dialog.await?.path().to_owned()) }, wake)
    }
}
