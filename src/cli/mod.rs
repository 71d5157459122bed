//! Command-line parsing and the subcommands. Each is a thin user of the library.

mod animate;
mod bench;
mod contours;
mod hillshade;
mod mesh;
mod progress;
mod render;
mod scene_args;
mod skyview;

use std::path::{Path, PathBuf};

use clap::{Parser, Subcommand};
use demray::dem::format::HeightmapScale;
use demray::render::BackendChoice;
use demray::scene::file::DemSource;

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
    /// A DEM to open in the viewer, or the adjacent tiles of a mosaic.
    pub dem: Vec<PathBuf>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Render a still to a PNG file.
    Render(RenderArgs),
    /// Render an animation (keyframes, an orbit, a moving sun) to an MP4, an animated PNG or
    /// PNG frames.
    Animate(animate::AnimateArgs),
    /// Shade a map of the DEM seen straight down, with cast shadows, to a GeoTIFF or PNG.
    Hillshade(hillshade::HillshadeArgs),
    /// Write the sky-view factor (the share of the sky each sample sees) to a GeoTIFF or PNG.
    Skyview(skyview::SkyViewArgs),
    /// Write contour lines at an interval, every k-th an index line, to GeoJSON.
    Contours(contours::ContoursArgs),
    /// Write the terrain as a solid block (walls and a base) to an STL for printing or a
    /// textured glTF binary (.glb), its triangles set by an error bound.
    Mesh(mesh::MeshArgs),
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
        /// The DEM to open, or the adjacent tiles of a mosaic (default: the DEM of the last
        /// run, or the bundled Pyrenees tile).
        dem: Vec<PathBuf>,
        /// The scale of a file without one (default: as in the last run).
        #[command(flatten)]
        heightmap: HeightmapArgs,
        /// What draws the z-buffers, traces the exact method's shadow rays and shades
        /// (`auto`, `gpu` or `cpu`, as the Back end menu; default: as in the last run, first
        /// `auto`).
        #[arg(long, value_parser = choice(&BackendChoice::ALL))]
        backend: Option<BackendChoice>,
    },
}

pub type CliResult = Result<(), Box<dyn std::error::Error>>;

/// How to read files that carry no scale of their own.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct HeightmapArgs {
    /// Metres per raw unit of a greyscale PNG heightmap (default: 1).
    #[arg(long)]
    pub png_vertical_scale: Option<f64>,
    /// Metres between the samples of a file without georeferencing, PNG or plain TIFF
    /// (default: 30).
    #[arg(long)]
    pub png_cell_size: Option<f64>,
}

impl HeightmapArgs {
    /// The scale given, each part not given taken from `base`.
    pub fn over(&self, base: HeightmapScale) -> HeightmapScale {
        HeightmapScale {
            metres_per_unit: self.png_vertical_scale.unwrap_or(base.metres_per_unit),
            metres_per_sample: self.png_cell_size.unwrap_or(base.metres_per_sample),
        }
    }

    /// The scale given, if any part of it was.
    pub fn given(&self) -> Option<HeightmapScale> {
        (self.png_vertical_scale.is_some() || self.png_cell_size.is_some())
            .then(|| self.over(HeightmapScale::default()))
    }

    /// `path` read at the scale given.
    pub fn source(&self, path: &Path) -> DemSource {
        self.tiles(&[path.to_owned()])
    }

    /// `paths`, one DEM or the tiles of a mosaic, read at the scale given.
    pub fn tiles(&self, paths: &[PathBuf]) -> DemSource {
        DemSource {
            paths: paths.to_vec(),
            heightmap: Some(self.over(HeightmapScale::default())),
        }
    }
}

/// An image size, WIDTHxHEIGHT, checked as the scene's `--size` is.
pub fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let mut scene = demray::scene::Scene::default();
    let size = demray::scene::flags::flag("size").ok_or("no size flag")?;
    size.apply(&mut scene, s)?;
    Ok(scene.size)
}

/// A parser for one of the core's enums by the names its files give its values, so that the
/// core needs no command-line library.
pub fn choice<T>(all: &'static [T]) -> impl clap::builder::TypedValueParser<Value = T>
where
    T: serde::Serialize + serde::de::DeserializeOwned + Clone + Send + Sync + 'static,
{
    let names: Vec<String> = all
        .iter()
        .filter_map(|v| serde_json::to_value(v).ok()?.as_str().map(str::to_owned))
        .collect();
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(names)
        .try_map(|name| serde_json::from_value(serde_json::Value::String(name)))
}

/// The DEM a subcommand reads, and the scale of a file without one.
#[derive(clap::Args, Debug, Clone)]
pub struct DemArgs {
    /// The DEM file, or the adjacent tiles of a mosaic.
    #[arg(required = true, num_args = 1..)]
    pub dem: Vec<PathBuf>,
    #[command(flatten)]
    pub heightmap: HeightmapArgs,
}

impl DemArgs {
    /// The DEM, read with a progress bar.
    pub fn load(&self) -> Result<demray::Dem, demray::dem::DemError> {
        progress::loading(&self.heightmap.tiles(&self.dem))
    }
}

/// What draws the eye's and the light's z-buffers.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct BackendArgs {
    /// What draws the z-buffers from the eye and the light and traces the rays that meet
    /// the DEM's samples (`--shadows exact`'s, and the default's beyond the vertex budget):
    /// `gpu` the graphics adapter (every triangle of the mesh), `cpu`
    /// the CPU's rasteriser (far blocks drawn coarser), `auto` the GPU where the adapter is
    /// a real GPU and the CPU where it is a software rasteriser or there is none. `gpu`
    /// shades on the adapter too, haze included; everything else runs on the CPU either
    /// way.
    #[arg(long, default_value = "auto", value_parser = choice(&BackendChoice::ALL))]
    pub backend: BackendChoice,
}

impl BackendArgs {
    /// A renderer of `dem` on the back end asked for, saying on stderr when it is not the
    /// one asked for and why.
    pub fn renderer(&self, dem: std::sync::Arc<demray::Dem>) -> demray::render::Renderer {
        let (backend, why_not) = self.backend.open();
        if let Some(why) = why_not {
            let asked = self.backend.name();
            eprintln!("demray: --backend {asked}: the CPU draws ({why})");
        }
        let mut renderer = demray::render::Renderer::new(dem);
        renderer.set_backend(backend);
        renderer
    }
}

/// Says which parts of `plate` were asked for but left out of the still.
pub fn say_left_out(drawn: &demray::carto::plate::Drawn, plate: &demray::carto::plate::Plate) {
    let left_out = drawn.left_out(plate);
    if !left_out.is_empty() {
        eprintln!(
            "demray: left out {}: no room in the image, or nothing to show",
            left_out.join(", ")
        );
    }
}

/// Two numbers, `a,b`.
pub fn parse_pair(s: &str, what: &str) -> Result<[f64; 2], String> {
    demray::scene::flags::numbers::<2>(s, ',', what)
}

pub fn run(args: Args) -> CliResult {
    match args.command {
        Some(Command::Render(r)) => render::run(r),
        Some(Command::Animate(a)) => animate::run(a),
        Some(Command::Hillshade(h)) => hillshade::run(h),
        Some(Command::Skyview(s)) => skyview::run(s),
        Some(Command::Contours(c)) => contours::run(c),
        Some(Command::Mesh(m)) => mesh::run(m),
        Some(Command::Info { dem, heightmap }) => info(&dem, &heightmap),
        Some(Command::Bench(b)) => bench::run(b),
        Some(Command::View {
            dem,
            heightmap,
            backend,
        }) => {
            let dem = if dem.is_empty() { args.dem } else { dem };
            view(dem, heightmap.given(), backend)
        }
        None => view(args.dem, None, None),
    }
}

fn info(paths: &[PathBuf], heightmap: &HeightmapArgs) -> CliResult {
    let dem = progress::loading(&heightmap.tiles(paths))?;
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

/// Opens the viewer on `dem` (one file or a mosaic's tiles), or on the DEM of the last run,
/// or on the bundled one.
#[cfg(feature = "viewer")]
fn view(
    dem: Vec<PathBuf>,
    heightmap: Option<HeightmapScale>,
    backend: Option<BackendChoice>,
) -> CliResult {
    crate::viewer::run(dem, heightmap, backend, PathBuf::from(BUNDLED_DEM))?;
    Ok(())
}

/// Built without the viewer, the default action renders the DEM to a PNG instead.
#[cfg(not(feature = "viewer"))]
fn view(
    dem: Vec<PathBuf>,
    heightmap: Option<HeightmapScale>,
    backend: Option<BackendChoice>,
) -> CliResult {
    let output = PathBuf::from("demray.png");
    let mut args = RenderArgs::for_file(dem, output.clone());
    if let Some(backend) = backend {
        args.backend = BackendArgs { backend };
    }
    if args.dem.is_empty() {
        args.dem.push(PathBuf::from(BUNDLED_DEM));
    }
    if let Some(scale) = heightmap {
        args.heightmap = HeightmapArgs {
            png_vertical_scale: Some(scale.metres_per_unit),
            png_cell_size: Some(scale.metres_per_sample),
        };
    }
    render::run(args)?;
    eprintln!(
        "demray: built without the viewer; wrote {}",
        output.display()
    );
    Ok(())
}
