//! `demray render`: one still to a PNG, with the stage timings on request.

use std::path::PathBuf;

use clap::Args;
use demray::dem::format::load_with;
use demray::renderer::Renderer;
use demray::scene::{Light, Scene};
use demray::shade::{Normals, Texture};
use demray::shadow::ShadowMethod;

use super::{CliResult, HeightmapArgs};

#[derive(Args, Debug, Clone)]
pub struct RenderArgs {
    /// The DEM file.
    pub dem: PathBuf,
    #[command(flatten)]
    pub heightmap: HeightmapArgs,
    /// The PNG to write.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Image size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = parse_size)]
    pub size: [u32; 2],
    /// Eye position x,y,z in metres (default: south of the DEM, looking at all of it).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub eye: Option<[f64; 3]>,
    /// Point looked at, x,y,z in metres (default: the DEM's centre at its mean height).
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub target: Option<[f64; 3]>,
    /// A point light at x,y,z in metres.
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true, conflicts_with = "sun")]
    pub light: Option<[f64; 3]>,
    /// A sun at AZIMUTH,ALTITUDE in degrees (clockwise from north; above the horizon).
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    pub sun: Option<[f64; 2]>,
    /// View distance f in image widths (horizontal field of view 2 atan(1 / 2f)).
    #[arg(long, default_value_t = 1.0)]
    pub f: f64,
    /// Mesh vertices per DEM cell (1: one per sample, 0.25: every fourth, 2: subdivided).
    #[arg(long, default_value_t = 1.0)]
    pub precision: f64,
    /// Level of detail: the most pixels by which drawing part of the mesh with fewer
    /// triangles may move a point of the terrain (0: every triangle, but flat ground).
    #[arg(long, default_value_t = demray::scene::DEFAULT_LOD_ERROR_PX)]
    pub lod_error: f64,
    /// Light-buffer samples along its longer side (0: from the mesh's density).
    #[arg(long, default_value_t = 0)]
    pub light_res: u32,
    /// How cast shadows are decided.
    #[arg(long, value_enum, default_value_t = ShadowMethod::Horizon)]
    pub shadows: ShadowMethod,
    /// Ambient coefficients r,g,b (0 to 1).
    #[arg(long, value_parser = parse_rgb)]
    pub ambient: Option<[f32; 3]>,
    /// Diffuse coefficients r,g,b.
    #[arg(long, value_parser = parse_rgb)]
    pub diffuse: Option<[f32; 3]>,
    /// Specular coefficients r,g,b.
    #[arg(long, value_parser = parse_rgb)]
    pub specular: Option<[f32; 3]>,
    /// Gloss: the specular exponent.
    #[arg(long)]
    pub gloss: Option<f32>,
    /// Surface texture.
    #[arg(long, value_enum)]
    pub texture: Option<Texture>,
    /// Smooth (per-pixel surface normals) or the paper's flat per-triangle shading.
    #[arg(long, value_enum, default_value_t = Normals::Smooth)]
    pub normals: Normals,
    /// Vertical exaggeration.
    #[arg(long, default_value_t = 1.0)]
    pub exaggeration: f64,
    /// Tint cells that were voids in the file.
    #[arg(long)]
    pub show_voids: bool,
    /// Print one JSON object with the milliseconds per stage and the triangle counts.
    #[arg(long)]
    pub stats: bool,
}

impl RenderArgs {
    /// A render of `dem` to `output` with every default.
    #[allow(dead_code)]
    pub fn for_file(dem: PathBuf, output: PathBuf) -> RenderArgs {
        use clap::Parser;
        #[derive(Parser)]
        struct Wrapper {
            #[command(flatten)]
            args: RenderArgs,
        }
        let out = output.to_string_lossy().into_owned();
        let dem = dem.to_string_lossy().into_owned();
        Wrapper::parse_from(["render", dem.as_str(), "-o", out.as_str()]).args
    }

    /// The scene these arguments describe for `dem`.
    pub fn scene(&self, dem: &demray::Dem) -> Scene {
        let mut scene = Scene {
            exaggeration: self.exaggeration,
            f: self.f,
            ..Scene::default()
        };
        scene.aim_at(dem);
        scene.size = self.size;
        if let Some(eye) = self.eye {
            scene.eye = eye;
        }
        if let Some(target) = self.target {
            scene.target = target;
        }
        if let Some(p) = self.light {
            scene.light = Light::Point { position: p };
        }
        if let Some([azimuth, altitude]) = self.sun {
            scene.light = Light::Sun { azimuth, altitude };
        }
        scene.precision = self.precision;
        scene.lod_error_px = self.lod_error;
        scene.light_resolution = self.light_res;
        scene.shadows = self.shadows;
        let m = &mut scene.material;
        m.ambient = self.ambient.unwrap_or(m.ambient);
        m.diffuse = self.diffuse.unwrap_or(m.diffuse);
        m.specular = self.specular.unwrap_or(m.specular);
        m.gloss = self.gloss.unwrap_or(m.gloss);
        m.texture = self.texture.unwrap_or(m.texture);
        scene.normals = self.normals;
        scene.show_voids = self.show_voids;
        scene
    }
}

pub fn run(args: RenderArgs) -> CliResult {
    let dem = std::sync::Arc::new(load_with(&args.dem, &args.heightmap.load_options())?);
    let scene = args.scene(&dem);
    let mut renderer = Renderer::new(dem);
    let frame = renderer.render(&scene, &|| false, &mut |_| {})?;
    demray::output::save_png(&frame.image, &args.output)?;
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

fn parse_numbers<const N: usize>(s: &str, sep: char, what: &str) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(sep).map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {what}, got {s:?}"));
    }
    let mut out = [0.0; N];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .parse::<f64>()
            .map_err(|_| format!("{p:?} is not a number (expected {what})"))?;
        if !o.is_finite() {
            return Err(format!("{p:?} is not a finite number"));
        }
    }
    Ok(out)
}

fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    parse_numbers::<3>(s, ',', "x,y,z")
}

pub(super) fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    parse_numbers::<2>(s, ',', "azimuth,altitude")
}

fn parse_rgb(s: &str) -> Result<[f32; 3], String> {
    Ok(parse_numbers::<3>(s, ',', "r,g,b")?.map(|v| v as f32))
}

pub(crate) fn parse_size(s: &str) -> Result<[u32; 2], String> {
    let [w, h] = parse_numbers::<2>(&s.to_ascii_lowercase(), 'x', "WIDTHxHEIGHT")?;
    if w < 1.0 || h < 1.0 || w.fract() != 0.0 || h.fract() != 0.0 || w > 16384.0 || h > 16384.0 {
        return Err(format!(
            "{s:?}: width and height must be whole numbers from 1 to 16384"
        ));
    }
    Ok([w as u32, h as u32])
}
