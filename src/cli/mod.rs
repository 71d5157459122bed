//! Command-line parsing and the subcommands. Each is a thin user of the library.

mod bench;
mod hillshade;
mod plot;
mod render;

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use demray::dem::format::{LoadOptions, load_mosaic};

pub use render::RenderArgs;

/// The DEM opened when none is named: bundled with the program.
pub const BUNDLED_DEM: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/N42E001.hgt");

/// Realistic shaded views of digital elevation models, with cast shadows, by indirect ray
/// tracing: the terrain is fitted with a bicubic B-spline, cut into triangles, z-buffered
/// from the light to flag the lit triangles, then z-buffered from the eye and shaded.
///
/// Coordinates are metres in a frame centred on the DEM: x east, y north, z up from the
/// DEM's datum. Without a subcommand, opens the viewer on the bundled DEM (or DEM).
#[derive(Parser, Debug)]
#[command(name = "demray", version, about, long_about)]
pub struct Args {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// A DEM to open in the viewer.
    pub dem: Option<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a still to a PNG file.
    Render(RenderArgs),
    /// Shade a map of the DEM seen straight down, with cast shadows, to a GeoTIFF or PNG.
    Hillshade(hillshade::HillshadeArgs),
    /// Print a DEM's size, cell size in metres, height range and nodata count as JSON.
    Info {
        /// The DEM file (GeoTIFF, SRTM .hgt, ESRI ASCII grid, PNG heightmap or Terrain-RGB);
        /// several adjacent tiles open as one mosaic.
        #[arg(required = true, num_args = 1..)]
        dem: Vec<PathBuf>,
        #[command(flatten)]
        heightmap: HeightmapArgs,
    },
    /// Measure run time against error for every shadow method, light-buffer size and
    /// precision, and what each skipped stage saves.
    Bench(bench::BenchArgs),
    /// Open the interactive viewer.
    View {
        /// The DEM to open (default: the bundled Pyrenees tile).
        dem: Option<PathBuf>,
        /// Metres per raw unit of a greyscale PNG heightmap (default: as in the last run).
        #[arg(long)]
        png_vertical_scale: Option<f64>,
        /// Metres between the samples of a file without georeferencing (default: as in the
        /// last run).
        #[arg(long)]
        png_cell_size: Option<f64>,
    },
}

pub type CliResult = Result<(), Box<dyn std::error::Error>>;

/// How to read files that carry no scale of their own.
#[derive(clap::Args, Debug, Clone)]
pub struct HeightmapArgs {
    /// Metres per raw unit of a greyscale PNG heightmap.
    #[arg(long, default_value_t = 1.0)]
    pub png_vertical_scale: f64,
    /// Metres between the samples of a file without georeferencing (PNG, plain TIFF).
    #[arg(long, default_value_t = 30.0)]
    pub png_cell_size: f64,
}

impl HeightmapArgs {
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions {
            png_vertical_scale: self.png_vertical_scale,
            png_cell_size: self.png_cell_size,
            ..LoadOptions::default()
        }
    }
}

pub fn run(args: Args) -> CliResult {
    match args.command {
        Some(Command::Render(r)) => render::run(r),
        Some(Command::Hillshade(h)) => hillshade::run(h),
        Some(Command::Info { dem, heightmap }) => info(&dem, &heightmap),
        Some(Command::Bench(b)) => bench::run(b),
        Some(Command::View {
            dem,
            png_vertical_scale,
            png_cell_size,
        }) => view(
            dem.or(args.dem),
            heightmap(png_vertical_scale, png_cell_size),
        ),
        None => view(args.dem, None),
    }
}

fn info(paths: &[PathBuf], heightmap: &HeightmapArgs) -> CliResult {
    let dem = load_mosaic(paths, &heightmap.load_options())?;
    println!("{}", serde_json::to_string_pretty(&info_json(&dem))?);
    Ok(())
}

pub fn info_json(dem: &demray::Dem) -> serde_json::Value {
    let (lo, hi) = dem.height_range();
    serde_json::json!({
        "file": dem.source,
        "format": dem.format,
        "width": dem.width,
        "height": dem.height,
        "cell_size_m": dem.cell_size,
        "extent_m": [dem.extent().0, dem.extent().1],
        "height_range_m": [lo, hi],
        "nodata_count": dem.void_count(),
        "crs": dem.georef.as_ref().map(|g| &g.crs),
    })
}

/// The heightmap scale given on the command line, if any part of it was.
fn heightmap(
    metres_per_unit: Option<f64>,
    metres_per_sample: Option<f64>,
) -> Option<HeightmapArgs> {
    let defaults = LoadOptions::default();
    (metres_per_unit.is_some() || metres_per_sample.is_some()).then(|| HeightmapArgs {
        png_vertical_scale: metres_per_unit.unwrap_or(defaults.png_vertical_scale),
        png_cell_size: metres_per_sample.unwrap_or(defaults.png_cell_size),
    })
}

/// Opens the viewer on `dem`, or on the DEM of the last run, or on the bundled one.
#[cfg(feature = "viewer")]
fn view(dem: Option<PathBuf>, heightmap: Option<HeightmapArgs>) -> CliResult {
    let heightmap = heightmap.map(|h| demray::viewer::Heightmap {
        metres_per_unit: h.png_vertical_scale,
        metres_per_sample: h.png_cell_size,
    });
    demray::viewer::run(dem, heightmap, PathBuf::from(BUNDLED_DEM))?;
    Ok(())
}

/// Built without the viewer, the default action renders the DEM to a PNG instead.
#[cfg(not(feature = "viewer"))]
fn view(dem: Option<PathBuf>, heightmap: Option<HeightmapArgs>) -> CliResult {
    let dem = dem.unwrap_or_else(|| PathBuf::from(BUNDLED_DEM));
    let output = PathBuf::from("demray.png");
    let mut args = RenderArgs::for_file(dem, output.clone());
    if let Some(heightmap) = heightmap {
        args.heightmap = heightmap;
    }
    render::run(args)?;
    eprintln!(
        "demray: built without the viewer; wrote {}",
        output.display()
    );
    Ok(())
}
