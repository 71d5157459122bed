//! Progress bars on stderr for work that takes longer than a second: loading a file, a
//! render, a map, the bench. A bar appears only once its work has run for a second and only
//! when stderr is a terminal, so quick commands and scripts see nothing extra.

use std::io::IsTerminal;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use demray::Cancel;
use demray::Dem;
use demray::dem::DemError;
use demray::dem::format::load_mosaic_cancellable;
use demray::scene::file::DemSource;
use demray::stage::Stage;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How long work runs before its bar is shown.
const QUIET_FOR: Duration = Duration::from_secs(1);
/// The bar's steps: fractions are shown to a tenth of a percent.
const STEPS: u64 = 1000;

/// One bar, hidden until its work has taken [`QUIET_FOR`].
pub struct Progress {
    bar: ProgressBar,
    start: Instant,
    shown: Mutex<bool>,
}

impl Progress {
    pub fn new(what: &str) -> Progress {
        let bar = ProgressBar::with_draw_target(Some(STEPS), ProgressDrawTarget::hidden());
        if let Ok(style) =
            ProgressStyle::with_template("{prefix} {msg:<12} [{bar:32}] {percent:>3} % {elapsed}")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(what.to_owned());
        Progress {
            bar,
            start: Instant::now(),
            shown: Mutex::new(false),
        }
    }

    /// Reports `fraction` (0 to 1) of the work done, at `step`.
    pub fn set(&self, fraction: f32, step: &str) {
        if let Ok(mut shown) = self.shown.lock()
            && !*shown
            && self.start.elapsed() >= QUIET_FOR
            && std::io::stderr().is_terminal()
        {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            *shown = true;
        }
        self.bar.set_message(step.to_owned());
        self.bar
            .set_position((fraction.clamp(0.0, 1.0) * STEPS as f32) as u64);
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// Reads `source`'s DEM (one file or a mosaic's tiles) with a bar.
pub fn loading(source: &DemSource) -> Result<Dem, DemError> {
    let bar = Progress::new("reading");
    let step = if source.paths.len() == 1 {
        "the file"
    } else {
        "the tiles"
    };
    load_mosaic_cancellable(
        &source.paths,
        &source.load_options(),
        &|f| bar.set(f, step),
        &Cancel::never(),
    )
}

/// Runs a render that reports its stages, with a bar.
pub fn rendering<T>(work: impl FnOnce(&mut dyn FnMut(Stage)) -> T) -> T {
    let bar = Progress::new("rendering");
    work(&mut |stage| bar.set(stage.fraction(), stage.name()))
}
