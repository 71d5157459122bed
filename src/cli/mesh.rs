//! `demray mesh`: the terrain as a solid block, its surface's triangles set by an error
//! bound, to a binary STL (millimetres, for printing) or a glTF binary (textured with the
//! hillshade, for sharing), by the output's extension.

use std::path::PathBuf;

use clap::Args;
use demray::carto::glb::write_glb;
use demray::carto::solid::{SolidSettings, solid};
use demray::carto::stl::write_stl;

use super::{CliResult, DemArgs};

#[derive(Args, Debug, Clone)]
pub struct MeshArgs {
    #[command(flatten)]
    pub input: DemArgs,
    /// The mesh to write: .stl (binary STL in millimetres) or .glb (glTF 2.0 binary, in
    /// metres, the same model a thousandth the size).
    #[arg(short, long)]
    pub output: PathBuf,
    /// The model's longer horizontal side, millimetres.
    #[arg(long, default_value_t = SolidSettings::default().size_mm, allow_hyphen_values = true)]
    pub size_mm: f64,
    /// Vertical exaggeration.
    #[arg(long, default_value_t = SolidSettings::default().exaggeration, allow_hyphen_values = true)]
    pub exaggeration: f64,
    /// The base's thickness below the terrain's lowest point, millimetres.
    #[arg(long, default_value_t = SolidSettings::default().base_mm, allow_hyphen_values = true)]
    pub base_mm: f64,
    /// The farthest any DEM sample may lie above or below the surface, in the terrain's
    /// metres: sets how many triangles the surface takes.
    #[arg(long, default_value_t = SolidSettings::default().max_error_m, allow_hyphen_values = true)]
    pub max_error_m: f64,
}

/// The kinds of mesh file, by extension.
enum Kind {
    Stl,
    Glb,
}

pub fn run(args: MeshArgs) -> CliResult {
    let start = std::time::Instant::now();
    let extension = args
        .output
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let kind = match extension.as_deref() {
        Some("stl") => Kind::Stl,
        Some("glb") => Kind::Glb,
        _ => {
            return Err(format!(
                "{}: unknown kind of mesh file (use .stl or .glb)",
                args.output.display()
            )
            .into());
        }
    };
    let dem = args.input.load()?;
    let settings = SolidSettings {
        size_mm: args.size_mm,
        exaggeration: args.exaggeration,
        base_mm: args.base_mm,
        max_error_m: args.max_error_m,
    };
    let block = solid(&dem, &settings)?;
    match kind {
        Kind::Stl => write_stl(&args.output, &block)?,
        Kind::Glb => write_glb(&args.output, &block, &dem, settings.exaggeration)?,
    }
    let [x, y, z] = block.extent_mm;
    eprintln!(
        "demray: wrote {} ({} surface triangles of {} cells, within {:.3} m of every sample; \
         {x:.1} x {y:.1} x {z:.1} mm; {:.2} s)",
        args.output.display(),
        block.tin.triangles.len(),
        (dem.width - 1) * (dem.height - 1),
        block.tin.max_error_m,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
