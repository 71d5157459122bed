//! `demray skyview`: the sky-view factor of every DEM sample, to a float32 GeoTIFF (0 to 1,
//! with the DEM's CRS and geotransform, nodata -1 on voids) or a greyscale PNG.

use std::path::PathBuf;

use clap::Args;
use demray::look::skyview::{SkyViewSettings, sky_view_factor};
use demray::map::export;

use super::{CliResult, DemArgs};

#[derive(Args, Debug, Clone)]
pub struct SkyViewArgs {
    #[command(flatten)]
    pub input: DemArgs,
    /// The factor to write: .tif (float32 GeoTIFF with the DEM's CRS and transform) or .png.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Azimuths the horizon is searched in.
    #[arg(long, default_value_t = SkyViewSettings::default().directions)]
    pub directions: u32,
    /// The farthest a horizon may be, in metres (default: no limit).
    #[arg(long)]
    pub radius: Option<f64>,
    /// Vertical exaggeration.
    #[arg(long, default_value_t = 1.0)]
    pub exaggeration: f64,
}

pub fn run(args: SkyViewArgs) -> CliResult {
    let start = std::time::Instant::now();
    let dem = args.input.load()?;
    let settings = SkyViewSettings {
        directions: args.directions,
        radius_m: args.radius,
        exaggeration: args.exaggeration,
    };
    let svf = sky_view_factor(&dem, &settings, &demray::Cancel::never())?;
    export::write_sky_view(&args.output, &dem, &svf)?;
    eprintln!(
        "demray: wrote {} ({} x {}, {} azimuths, {:.2} s)",
        args.output.display(),
        svf.width,
        svf.height,
        settings.directions,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
