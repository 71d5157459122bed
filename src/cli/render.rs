//! `demray render`: one still to a PNG, from a DEM's default scene or a scene file, with
//! each scene flag an override, and the map plate drawn over it; the stage timings on
//! request.

use std::path::PathBuf;

use clap::Args;
use demray::Cancel;
use demray::carto::plate::draw_scene_plate;
use demray::dem::format::HeightmapScale;
use demray::scene::file::{DemSource, SceneFile};
use demray::support::output::{commit_together, stage_png};

use super::scene_args::SceneArgs;
use super::{BackendArgs, CliResult, HeightmapArgs, progress};

#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// The DEM file, or the adjacent tiles of a mosaic (default: the one the scene file
    /// names).
    pub dem: Vec<PathBuf>,
    #[command(flatten)]
    pub heightmap: HeightmapArgs,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Start from this scene file: an export's sidecar, or one written by --save-scene.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Also write the scene rendered, with its DEM, to this JSON file.
    #[arg(long)]
    pub save_scene: Option<PathBuf>,
    #[command(flatten)]
    pub settings: SceneArgs,
    #[command(flatten)]
    pub backend: BackendArgs,
    /// Print one JSON object with the milliseconds per stage and the triangle counts.
    #[arg(long)]
    pub stats: bool,
}

impl RenderArgs {
    /// A render of `dem` (one file or a mosaic's tiles) to `output` with every default.
    #[cfg_attr(feature = "viewer", allow(dead_code))]
    pub fn for_file(dem: Vec<PathBuf>, output: PathBuf) -> RenderArgs {
        RenderArgs {
            dem,
            heightmap: HeightmapArgs::default(),
            output,
            scene: None,
            save_scene: None,
            settings: SceneArgs::default(),
            backend: BackendArgs::default(),
            stats: false,
        }
    }
}

pub fn run(args: RenderArgs) -> CliResult {
    let file = args.scene.as_deref().map(SceneFile::read).transpose()?;
    let from_file = file.as_ref().map(|f| &f.dem);
    let source = match (args.dem.is_empty(), from_file) {
        (false, _) => DemSource {
            paths: args.dem.clone(),
            heightmap: from_file.and_then(|d| d.heightmap),
        },
        (true, Some(dem)) => dem.clone(),
        (true, None) => return Err("name a DEM file, or a scene file with --scene".into()),
    };
    let scale = args.heightmap.over(source.heightmap.unwrap_or_default());
    let source = DemSource {
        heightmap: Some(scale),
        ..source
    };
    let dem = std::sync::Arc::new(progress::loading(&source)?);
    let scene = match file {
        Some(file) => {
            let mut scene = file.scene;
            args.settings.apply(&mut scene)?;
            scene
        }
        None => args.settings.scene_for(&dem)?,
    };
    let source = DemSource {
        heightmap: HeightmapScale::needed_by(&dem).then_some(scale),
        ..source
    };
    let mut renderer = args.backend.renderer(dem);
    let mut frame =
        progress::rendering(|progress| renderer.render(&scene, &Cancel::never(), progress))?;
    let drawn = draw_scene_plate(&mut frame.image, &scene, renderer.dem())?;
    super::say_left_out(&drawn, &scene.plate);
    // The still and its scene file are both written before either replaces a file.
    let mut files = vec![stage_png(&frame.image, &args.output)?];
    if let Some(path) = &args.save_scene {
        files.push(SceneFile::new(source.absolute(), scene).stage(path, Default::default())?);
    }
    commit_together(files)?;
    if args.stats {
        println!("{}", frame.stats.to_json());
    } else {
        eprintln!(
            "demray: wrote {} ({} x {})",
            args.output.display(),
            frame.image.width,
            frame.image.height
        );
    }
    Ok(())
}
