//! `demray contours`: contour lines of a DEM at an interval, every k-th an index line, to
//! GeoJSON in the DEM's CRS.

use std::path::PathBuf;

use clap::Args;
use demray::carto::contours::{ContourSettings, contours};
use demray::carto::geojson::write_contours;

use super::{CliResult, DemArgs};

#[derive(Args, Debug, Clone)]
pub struct ContoursArgs {
    #[command(flatten)]
    pub input: DemArgs,
    /// The GeoJSON file to write: one feature a level, with its `height` and `index`.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Metres between levels; lines lie at its whole multiples.
    #[arg(long, default_value_t = ContourSettings::default().interval, allow_hyphen_values = true)]
    pub interval: f64,
    /// Every how many levels an index line comes (at multiples of this many intervals).
    #[arg(long, default_value_t = ContourSettings::default().index_every)]
    pub index_every: u32,
}

pub fn run(args: ContoursArgs) -> CliResult {
    let start = std::time::Instant::now();
    let dem = args.input.load()?;
    let settings = ContourSettings {
        interval: args.interval,
        index_every: args.index_every,
    };
    let found = contours(&dem, &settings)?;
    write_contours(&args.output, &found)?;
    eprintln!(
        "demray: wrote {} ({} levels, {} lines, {} index levels, {:.2} s)",
        args.output.display(),
        found.levels.len(),
        found.line_count(),
        found.levels.iter().filter(|c| c.index).count(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
